"""The C99 header export: compiled with cc, called through ctypes, compared with the Python model."""

import ctypes
import shutil
import subprocess

import numpy as np
import pytest

import mfid
from mfid.export import export_model
from mfid.models import DynamicsInformedModel, PhysicalModel
from mfid.models.physical import FRICTION_BLOCKS
from mfid.regressors import DynamicsInformedRegressor
from mfid.regressors.free_coriolis import FreeCoriolisRegressor
from mfid.regressors.physical import INERTIAL_NAMES

C_TOL = 1e-12  # relative (2-norm over the batch): compiled header vs the Python model, rounding only
CFLAGS = ["-std=c99", "-O2", "-Wall", "-Werror", "-pedantic"]
N_STATES = 25

pytestmark = pytest.mark.skipif(shutil.which("cc") is None, reason="needs a C compiler (cc)")


def physical_model(name, seed=0):
    """A physical model of `name`: URDF inertials scaled by 1 +- 20 % (so the header must use the model's
    parameters, not the URDF's) and random friction and armature."""
    robot = mfid.load_robot(name)
    rng = np.random.default_rng(seed)
    n = robot.n
    names = [f"link{i + 1}.{k}" for i in range(n) for k in INERTIAL_NAMES]
    names += [f"{b}[{j + 1}]" for b in FRICTION_BLOCKS for j in range(n)]
    inertial = robot.inertial_parameters() * rng.uniform(0.8, 1.2, 10 * n)
    friction = np.concatenate([rng.uniform(0.1, 1, n), rng.uniform(0.1, 1, n), rng.uniform(-1, 1, n),
                               rng.uniform(0.01, 0.1, n)])
    return PhysicalModel(robot, np.concatenate([inertial, friction]), names)


def dynamics_informed_model(basis, n=3, seed=0, free_c=False):
    cls = FreeCoriolisRegressor if free_c else DynamicsInformedRegressor
    reg = cls(n, basis, coulomb=True, offset=True)
    theta = np.random.default_rng(seed).standard_normal(reg.p)
    return DynamicsInformedModel(reg, theta)


class Compiled:
    """The exported header built into a shared library, its four functions wrapped for numpy."""

    def __init__(self, model, folder):
        header = export_model(model, folder / "model.h", "c")
        src = folder / "lib.c"
        src.write_text('#define MFID_API\n#include "model.h"\n')
        lib = folder / "libmodel.so"
        r = subprocess.run(["cc", *CFLAGS, "-fPIC", "-shared", "-o", str(lib), str(src), "-lm"], capture_output=True,
                           text=True, cwd=folder)
        assert r.returncode == 0, r.stderr
        # the default (static inline) header compiles warning-free too, unused functions included
        main = folder / "main.c"
        main.write_text('#include "model.h"\nint main(void) { return MFID_N > 0 ? 0 : 1; }\n')
        r = subprocess.run(["cc", *CFLAGS, "-o", str(folder / "main"), str(main), "-lm"], capture_output=True,
                           text=True, cwd=folder)
        assert r.returncode == 0, r.stderr
        assert "#define MFID_N" in header.read_text()
        self.n = model.n
        self.lib = ctypes.CDLL(str(lib))

    def _call(self, name, *arrays, out_size):
        args = [np.ascontiguousarray(a, dtype=float) for a in arrays]
        out = np.zeros(out_size)
        ptr = ctypes.POINTER(ctypes.c_double)
        getattr(self.lib, name)(*(a.ctypes.data_as(ptr) for a in args), out.ctypes.data_as(ptr))
        return out

    def batch(self, name, *arrays, shape):
        return np.stack([self._call(name, *row, out_size=int(np.prod(shape))).reshape(shape)
                         for row in zip(*arrays)])


def _rel(a, b):
    return np.linalg.norm(a - b) / np.linalg.norm(b)


def _compare(model, lib, q, qd, qdd):
    n = model.n
    errs = {
        "tau": _rel(lib.batch("mfid_inverse_dynamics", q, qd, qdd, shape=(n,)), model.inverse_dynamics(q, qd, qdd)),
        "M": _rel(lib.batch("mfid_mass_matrix", q, shape=(n, n)), model.mass_matrix(q)),
        "c": _rel(lib.batch("mfid_coriolis", q, qd, shape=(n,)),
                  np.einsum("nij,nj->ni", model.coriolis_matrix(q, qd), qd)),
        "g": _rel(lib.batch("mfid_gravity", q, shape=(n,)), model.gravity(q)),
    }
    assert max(errs.values()) < C_TOL, errs


@pytest.mark.parametrize("name", ["planar2", "ur5"])
def test_physical_header_matches_the_model(name, tmp_path):
    model = physical_model(name)
    lib = Compiled(model, tmp_path)
    q, qd, qdd = model.robot.random_states(N_STATES, np.random.default_rng(1))
    _compare(model, lib, q, qd, qdd)


@pytest.mark.parametrize("basis", ["linear", "poly:2", "poly:3", "trig:2"])
def test_dynamics_informed_header_matches_the_model(basis, tmp_path):
    model = dynamics_informed_model(basis)
    lib = Compiled(model, tmp_path)
    rng = np.random.default_rng(2)
    q, qd, qdd = (rng.uniform(-2, 2, (N_STATES, model.n)) for _ in range(3))
    _compare(model, lib, q, qd, qdd)


def test_free_coriolis_header_matches_the_model(tmp_path):
    model = dynamics_informed_model("trig:1", n=2, free_c=True)
    lib = Compiled(model, tmp_path)
    rng = np.random.default_rng(3)
    q, qd, qdd = (rng.uniform(-2, 2, (N_STATES, model.n)) for _ in range(3))
    _compare(model, lib, q, qd, qdd)


def test_identified_rls_model_header(tmp_path):
    """A model as `identify` writes it (linear basis, K dropped), through a saved and loaded model file."""
    robot = mfid.load_robot("planar2")
    rng = np.random.default_rng(4)
    q, qd, qdd = robot.random_states(300, rng, qd_scale=1.0, qdd_scale=1.0)
    ds = mfid.Dataset.from_arrays(q=q, qd=qd, qdd=qdd, tau=robot.inverse_dynamics(q, qd, qdd),
                                  t=np.arange(300) * 1e-3)
    model = mfid.load_model(mfid.identify(ds, "batch").save(tmp_path / "m.json"))
    assert "K" not in model.parameters  # dropped: in the span of G for the linear basis
    lib = Compiled(model, tmp_path)
    _compare(model, lib, q[:N_STATES], qd[:N_STATES], qdd[:N_STATES])
