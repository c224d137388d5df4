"""The C99 header export: compiled with cc, called through ctypes, compared with the Python model."""

import ctypes
import shutil
import subprocess

import numpy as np
import pytest

import mfid
from _export_models import dynamics_informed_model, identify, physical_model, prismatic_urdf, rel
from mfid.export import export_model

C_TOL = 1e-12  # relative (2-norm over the batch): compiled header vs the Python model, rounding only
CFLAGS = ["-std=c99", "-O2", "-Wall", "-Werror", "-pedantic"]
N_STATES = 25

pytestmark = pytest.mark.skipif(shutil.which("cc") is None, reason="needs a C compiler (cc)")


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


def _compare(model, lib, q, qd, qdd):
    n = model.n
    errs = {
        "tau": rel(lib.batch("mfid_inverse_dynamics", q, qd, qdd, shape=(n,)), model.inverse_dynamics(q, qd, qdd)),
        "M": rel(lib.batch("mfid_mass_matrix", q, shape=(n, n)), model.mass_matrix(q)),
        "c": rel(lib.batch("mfid_coriolis", q, qd, shape=(n,)),
                  np.einsum("nij,nj->ni", model.coriolis_matrix(q, qd), qd)),
        "g": rel(lib.batch("mfid_gravity", q, shape=(n,)), model.gravity(q)),
    }
    assert max(errs.values()) < C_TOL, errs


@pytest.mark.parametrize("name", ["planar2", "ur5", "kinova", "panda"])  # kinova: continuous joints
def test_physical_header_matches_the_model(name, tmp_path):
    model = physical_model(name)
    lib = Compiled(model, tmp_path)
    q, qd, qdd = model.robot.random_states(N_STATES, np.random.default_rng(1))
    _compare(model, lib, q, qd, qdd)


def test_prismatic_joint_header(tmp_path):
    model = physical_model("slider", robot=prismatic_urdf(tmp_path))
    lib = Compiled(model, tmp_path)
    q, qd, qdd = model.robot.random_states(N_STATES, np.random.default_rng(8))
    _compare(model, lib, q, qd, qdd)


def test_inconsistent_physical_model_header(tmp_path):
    """The header reproduces whatever parameters the model holds: an OLS-like fit with a negative mass
    (no URDF or MJCF for it) still gets an exact C header."""
    model = physical_model("ur5")
    p = model.parameters.copy()
    p[10:20] *= -0.5  # link 2: negative mass
    bad = mfid.models.PhysicalModel(model.robot, p, model.parameter_names)
    assert bad.pseudo_inertia_eigenvalues().min() < 0
    lib = Compiled(bad, tmp_path)
    q, qd, qdd = model.robot.random_states(N_STATES, np.random.default_rng(6))
    _compare(bad, lib, q, qd, qdd)


@pytest.mark.parametrize("basis", ["linear", "poly:2", "poly:3", "trig:2"])
def test_dynamics_informed_header_matches_the_model(basis, tmp_path):
    model = dynamics_informed_model(basis)
    lib = Compiled(model, tmp_path)
    rng = np.random.default_rng(2)
    q, qd, qdd = (rng.uniform(-2, 2, (N_STATES, model.n)) for _ in range(3))
    _compare(model, lib, q, qd, qdd)


def test_header_with_every_block(tmp_path):
    """drop_collinear=False keeps K and the offset beside a basis holding q_j and 1: every block is written."""
    model = dynamics_informed_model("poly:2", drop_collinear=False)
    assert set(model.parameters) == {"M", "D", "K", "G", "coulomb", "offset"}
    lib = Compiled(model, tmp_path)
    rng = np.random.default_rng(5)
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
    model = mfid.load_model(identify(ds, "batch").save(tmp_path / "m.json"))
    assert "K" not in model.parameters  # dropped: in the span of G for the linear basis
    model.info["dataset"] = "/logs/*/run.csv"  # a comment end in the provenance must not break the header
    lib = Compiled(model, tmp_path)
    _compare(model, lib, q[:N_STATES], qd[:N_STATES], qdd[:N_STATES])


@pytest.mark.parametrize("with_validity", [True, False])
def test_extrapolating_is_the_validity_region_test(with_validity, tmp_path):
    model = dynamics_informed_model("linear", n=3)
    rng = np.random.default_rng(7)
    if with_validity:
        train = rng.multivariate_normal([0.2, -0.1, 0.5], [[0.1, 0.05, 0], [0.05, 0.1, 0], [0, 0, 0.02]], 500)
        model.validity = mfid.models.ValidityRegion.from_states(train)
    lib = Compiled(model, tmp_path)
    lib.lib.mfid_extrapolating.restype = ctypes.c_int
    q = rng.uniform(-1.5, 1.5, (400, 3))
    got = np.array([lib.lib.mfid_extrapolating(np.ascontiguousarray(x).ctypes.data_as(ctypes.POINTER(ctypes.c_double)))
                    for x in q])
    expected = model.validity.outside(q).astype(int) if with_validity else np.zeros(len(q), int)
    assert np.array_equal(got, expected)
    if with_validity:
        assert 0 < expected.sum() < len(q)  # both kinds of states were tried


@pytest.mark.skipif(shutil.which("c++") is None, reason="needs a C++ compiler (c++)")
@pytest.mark.parametrize("kind", ["physical", "dynamics-informed"])
def test_header_compiles_as_cpp(kind, tmp_path):
    """Controllers are often C++ (ROS): the header compiles warning-free as C++11 too, -Wextra included."""
    model = physical_model("ur5") if kind == "physical" else dynamics_informed_model("trig:2")
    export_model(model, tmp_path / "model.h", "c")
    src = tmp_path / "main.cpp"
    src.write_text('#include "model.h"\n#include <cstdio>\n'
                   "int main() { double q[MFID_N] = {0}, M[MFID_N * MFID_N];\n"
                   '  mfid_mass_matrix(q, M); std::printf("%.17g\\n", M[0]); return mfid_extrapolating(q); }\n')
    r = subprocess.run(["c++", "-std=c++11", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic", "-o", "main",
                        str(src)], capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    run = subprocess.run([str(tmp_path / "main")], capture_output=True, text=True)
    assert run.returncode == 0  # no validity region: never extrapolating
    expected = model.mass_matrix(np.zeros(model.n))[0, 0]
    assert abs(float(run.stdout) - expected) <= C_TOL * abs(expected)
