"""Physical identification end to end: identify, validate against the URDF, export to URDF and back."""

import json
import subprocess
from pathlib import Path
import sys

import numpy as np
import pytest

import mfid
from mfid.export import export_urdf, load_friction_sidecar
from mfid.identification import identify
from mfid.io import Dataset
from mfid.models import PhysicalModel, load_model
from mfid.robots import load_robot
from mfid.evaluation import validate

RECOVERY_TOL = 1e-8  # relative: base parameters and held-out torques from noise-free data
EXPORT_TOL = 1e-9  # relative: exported URDF (+ sidecar offsets) vs the model's torques


def _dataset(robot, N, seed, noise=0.0):
    rng = np.random.default_rng(seed)
    q, qd, qdd = robot.random_states(N, rng)
    tau = robot.inverse_dynamics(q, qd, qdd) + noise * rng.standard_normal((N, robot.n))
    return Dataset.from_arrays(q=q, qd=qd, qdd=qdd, tau=tau, t=np.arange(N) * 1e-3, meta={"robot": robot.name})


@pytest.mark.parametrize("name", ["ur5", "z1"])
@pytest.mark.parametrize("method", ["ols", "wls"])
def test_noise_free_exact_recovery(name, method):
    robot = load_robot(name)
    model = identify(_dataset(robot, 400, seed=1), method, robot=name)
    v = validate(model, _dataset(robot, 200, seed=2), robot)
    assert v["physical"]["base_parameter_error"] < RECOVERY_TOL
    assert max(v["torque_nrmse"]) < RECOVERY_TOL
    assert v["ground_truth"]["M_error"] < RECOVERY_TOL and v["ground_truth"]["G_error"] < RECOVERY_TOL


def test_physically_consistent_fit_exports_to_an_equivalent_urdf(tmp_path):
    robot = load_robot("panda")
    model = identify(_dataset(robot, 600, seed=3, noise=0.05), "physical", robot="panda", prior_weight=1e-3)
    assert model.consistent and model.info["status"] == "optimal"
    assert np.all(model.pseudo_inertia_eigenvalues() >= -1e-9)
    path = export_urdf(model, tmp_path / "panda_identified.urdf")
    side = load_friction_sidecar(path)
    again = load_robot(str(path), end_effector=robot.end_effector_frame, gravity=side["gravity"])
    assert again.n == 7  # the locked finger joints became fixed joints
    q, qd, qdd = robot.random_states(30, np.random.default_rng(4))
    expected = model.inverse_dynamics(q, qd, qdd)
    got = again.inverse_dynamics(q, qd, qdd) + side["offset"]
    assert np.linalg.norm(got - expected) < EXPORT_TOL * np.linalg.norm(expected)
    # the model file round-trips too
    m2 = load_model(model.save(tmp_path / "m.json"))
    assert isinstance(m2, PhysicalModel)
    assert np.array_equal(m2.inverse_dynamics(q, qd, qdd), expected)


def test_ols_model_is_not_exported_to_urdf_when_inconsistent(tmp_path):
    robot = load_robot("ur5")
    model = identify(_dataset(robot, 300, seed=5, noise=0.5), "ols", robot="ur5")
    if np.all(model.pseudo_inertia_eigenvalues() >= -1e-9):
        pytest.skip("this OLS fit happens to be physically consistent")
    with pytest.raises(mfid.ModelError, match="--method physical"):
        export_urdf(model, tmp_path / "x.urdf")


def test_unexcited_data_names_the_directions():
    robot = load_robot("ur5")
    rng = np.random.default_rng(6)
    q, qd, qdd = robot.random_states(300, rng)
    q[:, 0], qd[:, 0], qdd[:, 0] = 0.0, 0.0, 0.0  # joint 1 never moves
    tau = robot.inverse_dynamics(q, qd, qdd)
    with pytest.raises(mfid.ExcitationError, match=r"unexcited: joint 1 \(q_1 constant at 0\)"):
        identify(Dataset.from_arrays(q=q, qd=qd, qdd=qdd, tau=tau), "ols", robot="ur5")


def test_degrees_are_caught():
    robot = load_robot("ur5")
    ds = _dataset(robot, 200, seed=7)
    bad = ds.with_columns(q=np.degrees(ds.q) * 3)
    with pytest.raises(mfid.DatasetError, match="degrees"):
        identify(bad, "ols", robot="ur5")


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "mfid", *args], capture_output=True, text=True, timeout=300)


def test_cli_identify_validate_export(tmp_path):
    robot = load_robot("ur5")
    train, test = tmp_path / "train.parquet", tmp_path / "test.parquet"
    _dataset(robot, 400, seed=8, noise=0.02).write(train)
    _dataset(robot, 200, seed=9, noise=0.02).write(test)
    model = tmp_path / "m.json"
    r = _cli("identify", str(train), "--method", "physical", "--robot", "ur5", "--out", str(model), "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["status"] == "optimal"
    r = _cli("validate", str(model), str(test), "--robot", "ur5", "--json")
    assert r.returncode == 0, r.stderr
    v = json.loads(r.stdout)
    assert v["physical"]["links_physically_consistent"] == 6 and max(v["torque_rmse"]) < 0.05
    r = _cli("export", str(model), "--format", "urdf", "--out", str(tmp_path / "ur5_id.urdf"))
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "ur5_id.urdf.friction.json").exists()
    r = _cli("identify", str(train), "--method", "physical", "--out", str(tmp_path / "x.json"))
    assert r.returncode == 0  # the robot comes from the dataset's metadata
    r = _cli("identify", str(train), "--method", "ols", "--robot", "panda", "--out", str(tmp_path / "y.json"))
    assert r.returncode == 2 and "7 joints" in r.stderr
    kf = tmp_path / "kf.json"
    assert _cli("identify", str(train), "--method", "rls", "--out", str(kf)).returncode == 0
    r = _cli("export", str(kf), "--format", "urdf", "--out", str(tmp_path / "kf.urdf"))
    assert r.returncode == 2 and "only physical models" in r.stderr


def test_cli_decimate_option(tmp_path):
    ref = Path(__file__).resolve().parents[1] / "datasets" / "ur5_excite_noisy.parquet"
    out = tmp_path / "d.json"
    r = _cli("identify", str(ref), "--method", "wls", "--robot", "ur5", "--friction", "viscous", "--decimate", "auto",
             "--out", str(out), "--json")  # a 2 s log: Coulomb and offset are not separable on it
    assert r.returncode == 0, r.stderr
    assert "every 40-th sample" in json.loads(r.stdout)["decimation"]  # 10 Hz default cutoff at 1 kHz
    r = _cli("validate", str(out), str(ref), "--robot", "ur5", "--decimate", "40", "--json")
    assert r.returncode == 0, r.stderr
    r = _cli("identify", str(ref), "--method", "wls", "--decimate", "0", "--out", str(out))
    assert r.returncode == 2 and "--decimate" in r.stderr


def test_solver_options_tighten_the_physical_fit():
    """Noise-free log: the default fit is exact (the interior-point point refined to the KKT point of the
    active constraints) and tighter Clarabel tolerances are taken and stay exact."""
    robot = load_robot("ur5")
    ds = _dataset(robot, 400, seed=10)
    tight = {"CLARABEL": {"tol_gap_abs": 1e-11, "tol_gap_rel": 1e-11, "tol_feas": 1e-11}}
    errs = [validate(identify(ds, "physical", robot="ur5", solver_options=so), ds, robot)["physical"]
            ["base_parameter_error"] for so in (None, tight)]
    assert errs[0] < 1e-10 and errs[1] < 1e-10
