"""Kinematics-free identification against Pinocchio ground truth: exact recovery, constraints, models."""

import json
import subprocess
import sys
import warnings

import numpy as np
import pytest

from mfid.errors import MfidError

import mfid
from mfid.estimators.batch import ConstrainedLeastSquares, least_squares
from mfid.identification import identify
from mfid.identification.kinematics_free import _lmis, constraint_states
from mfid.io import Dataset
from mfid.models import ExtrapolationWarning, load_model
from mfid.regressors import DynamicsInformedRegressor
from mfid.regressors.free_coriolis import FreeCoriolisRegressor
from mfid.robots import load_robot

RECOVERY_TOL = 1e-6  # relative: M, C, G of trig:2 fitted to noise-free planar2 data vs Pinocchio
RLS_VS_BATCH_TOL = 1e-3  # relative parameter difference: RLS (lam = 1, P0 = 1e4 I) vs least squares
ZOH_ALIGNED_TOL = 5e-5  # base-parameter error, noise-free planar2 log with zero-order-hold torques, aligned
NEES_HONEST_MAX = 3.0  # decimated WLS: NEES about 1 (0.9-1.4 seen on 15 s logs), slack for a short log


def _rel(a, b):
    return np.linalg.norm(a - b) / np.linalg.norm(b)


@pytest.fixture(scope="module")
def planar2():
    return load_robot("planar2")


def _random_dataset(robot, N, seed, noise_tau=0.0):
    rng = np.random.default_rng(seed)
    q, qd, qdd = robot.random_states(N, rng)
    tau = robot.inverse_dynamics(q, qd, qdd) + noise_tau * rng.standard_normal((N, robot.n))
    return Dataset.from_arrays(q=q, qd=qd, qdd=qdd, tau=tau, t=np.arange(N) * 1e-3,
                               meta={"robot": robot.name, "source": "simulated"})


@pytest.fixture(scope="module")
def heldout(planar2):
    return planar2.random_states(300, np.random.default_rng(99))


@pytest.mark.parametrize("method", ["batch", "rls"])
def test_trig2_recovers_pinocchio_M_C_G(planar2, heldout, method):
    ds = _random_dataset(planar2, 3000, seed=1)
    model = identify(ds, method, basis="trig:2")
    q, qd, _ = heldout
    assert _rel(model.mass_matrix(q), planar2.mass_matrix(q)) < RECOVERY_TOL
    assert _rel(model.coriolis_matrix(q, qd), planar2.coriolis_matrix(q, qd)) < RECOVERY_TOL
    assert _rel(model.gravity(q), planar2.gravity(q)) < RECOVERY_TOL
    assert _rel(model.damping_matrix(), np.diag(planar2.damping)) < RECOVERY_TOL
    assert np.abs(model.stiffness_matrix()).max() < 1e-5  # the arm has no stiffness


def test_rls_equals_least_squares_without_forgetting(planar2):
    ds = _random_dataset(planar2, 2000, seed=2, noise_tau=0.01)
    reg = DynamicsInformedRegressor(2, "trig:1")
    stats = reg.normal_equations(ds.q, ds.qd, ds.qdd, ds.tau)
    theta_ls = least_squares(stats)
    model = identify(ds, "rls", basis="trig:1")
    assert _rel(model.theta, theta_ls) < RLS_VS_BATCH_TOL
    assert model.info["update_fraction"] == 1.0
    assert len(model.info["apriori_rmse"]) == 2


def test_unconstrained_fit_is_not_positive_definite_and_the_constrained_one_is(planar2):
    """A short, noisy, narrow-range log: plain least squares gives an M that is indefinite on
    held-out states of the same region; the LMI-constrained batch fit is positive definite there."""
    rng = np.random.default_rng(0)
    N = 300
    q = np.column_stack([rng.uniform(-0.3, 0.3, N), rng.uniform(2.6, 3.0, N)])  # elbow folded: M small
    qd = rng.uniform(-0.5, 0.5, (N, 2))
    qdd = rng.uniform(-0.3, 0.3, (N, 2))  # little acceleration: M poorly excited
    tau = planar2.inverse_dynamics(q, qd, qdd) + 0.5 * rng.standard_normal((N, 2))
    ds = Dataset.from_arrays(q=q, qd=qd, qdd=qdd, tau=tau, t=np.arange(N) * 1e-3)
    reg = DynamicsInformedRegressor(2, "linear")
    theta_ls = least_squares(reg.normal_equations(q, qd, qdd, tau))
    q_test = np.column_stack([rng.uniform(-0.3, 0.3, 500), rng.uniform(2.6, 3.0, 500)])
    eig_ls = np.linalg.eigvalsh(reg.mass_matrix(theta_ls, q_test))[:, 0]
    assert np.mean(eig_ls <= 0) > 0.5, "the example should break plain least squares"
    model = identify(ds, "batch", basis="linear", eps=1e-4)
    eig = np.linalg.eigvalsh(model.mass_matrix(q_test))[:, 0]
    assert np.all(eig > 0)
    assert model.info["min_eig_M_training"] >= 1e-4 * (1 - 1e-6)
    assert model.info["status"] == "optimal"


def test_free_c_with_skew_constraints_recovers_christoffel_C(planar2, heldout):
    ds = _random_dataset(planar2, 2000, seed=4)
    model = identify(ds, "batch-free-c", basis="trig:2", n_constraint_states=40)
    q, qd, _ = heldout
    assert isinstance(model.regressor, FreeCoriolisRegressor) and model.variant == "free-c"
    assert _rel(model.coriolis_matrix(q, qd), planar2.coriolis_matrix(q, qd)) < RECOVERY_TOL
    M = model.mass_matrix(q)
    assert np.abs(M - np.swapaxes(M, 1, 2)).max() < 1e-9
    assert model.info["equality_residual"] < 1e-9


def _skew_residual(reg, theta, q, qd):
    Mdot = np.einsum("nijk,nk->nij", reg.dmass_dq(theta, q), qd)
    N = Mdot - 2 * reg.coriolis_matrix(theta, q, qd)
    return np.linalg.norm(N + np.swapaxes(N, 1, 2)) / np.linalg.norm(Mdot)


def test_what_the_structure_buys_on_noisy_data(planar2, heldout):
    """Noisy torques: the free-C fit without skew constraints breaks dM/dt - 2C skew-symmetry on
    held-out states and has the largest C error; the skew constraints restore the property; the
    Christoffel regressor (fewest parameters) has the smallest C error."""
    ds = _random_dataset(planar2, 2000, seed=4, noise_tau=0.05)
    q, qd, _ = heldout
    C_true = planar2.coriolis_matrix(q, qd)
    christoffel = identify(ds, "batch", basis="trig:2")
    skew_c = identify(ds, "batch-free-c", basis="trig:2", n_constraint_states=40)
    reg = FreeCoriolisRegressor(2, "trig:2")
    stats = reg.normal_equations(ds.q, ds.qd, ds.qdd, ds.tau)
    idx = constraint_states(ds.q, 40)
    free = ConstrainedLeastSquares().fit(stats, _lmis(reg, ds.q[idx], 1e-6), reg.symmetry_constraints())
    assert _skew_residual(reg, free.theta_, q, qd) > 1e-2
    assert _skew_residual(skew_c.regressor, skew_c.theta, q, qd) < 1e-9
    assert _skew_residual(christoffel.regressor, christoffel.theta, q, qd) < 1e-12
    err = {name: _rel(m_C, C_true) for name, m_C in [
        ("christoffel", christoffel.coriolis_matrix(q, qd)), ("skew", skew_c.coriolis_matrix(q, qd)),
        ("free", reg.coriolis_matrix(free.theta_, q, qd))]}
    assert err["christoffel"] < err["skew"] < err["free"]


def test_linear_basis_reports_dropped_stiffness(planar2):
    model = identify(_random_dataset(planar2, 500, seed=5), "batch", basis="linear")
    blocks = [d["block"] for d in model.info["dropped_blocks"]]
    assert "K" in blocks and "K" not in model.parameters
    assert np.all(model.stiffness_matrix() == 0)


def test_model_round_trip_and_validity_warning(planar2, tmp_path):
    ds = _random_dataset(planar2, 500, seed=6)
    model = identify(ds, "rls", basis="trig:2")
    path = model.save(tmp_path / "m.json")
    again = load_model(path)
    q, qd, qdd = planar2.random_states(20, np.random.default_rng(7))
    assert np.array_equal(again.inverse_dynamics(q, qd, qdd), model.inverse_dynamics(q, qd, qdd))
    assert again.info["training_rmse"] == model.info["training_rmse"]
    d = json.loads(path.read_text())
    assert d["kind"] == "dynamics-informed" and d["schema_version"] == 1 and "M" in d["parameters"]
    with pytest.warns(ExtrapolationWarning, match="outside the training region"):
        model.mass_matrix(np.array([10.0, -10.0]))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        model.mass_matrix(q[:3] * 0.5)  # inside: no warning


def test_model_file_errors(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(mfid.ModelError, match="not a JSON model file"):
        load_model(bad)
    bad.write_text(json.dumps({"schema_version": 1, "kind": "nonsense"}))
    with pytest.raises(mfid.ModelError, match="unknown model kind"):
        load_model(bad)
    with pytest.raises(mfid.ModelError, match="not found"):
        load_model(tmp_path / "missing.json")


def test_dataset_without_qdd_is_differentiated(planar2):
    t = np.arange(4000) * 1e-3
    q = np.column_stack([0.5 * np.sin(2 * t), 0.4 * np.cos(3 * t)])
    qd = np.column_stack([1.0 * np.cos(2 * t), -1.2 * np.sin(3 * t)])
    qdd = np.column_stack([-2.0 * np.sin(2 * t), -3.6 * np.cos(3 * t)])
    tau = planar2.inverse_dynamics(q, qd, qdd)
    model = identify(Dataset.from_arrays(q=q, qd=qd, tau=tau, t=t), "batch", basis="linear")
    assert "Butterworth" in model.info["qdd"] and model.info["trimmed_samples"] == 2 * 401
    with pytest.raises(mfid.DatasetError, match="--dt"):
        identify(Dataset.from_arrays(q=q, qd=qd, tau=tau), "batch")


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "mfid", *args], capture_output=True, text=True, timeout=300)


def test_cli_identify(tmp_path, planar2):
    data = tmp_path / "d.parquet"
    _random_dataset(planar2, 1000, seed=8, noise_tau=0.01).write(data)
    for method in ("rls", "batch"):
        out = tmp_path / f"{method}.json"
        r = _cli("identify", str(data), "--method", method, "--basis", "trig:2", "--out", str(out), "--json")
        assert r.returncode == 0, r.stderr
        s = json.loads(r.stdout)
        assert len(s["training_rmse"]) == 2 and s["rank"] <= s["parameters"]
        assert max(s["training_rmse"]) < 0.02  # noise 0.01 N m
        if method == "rls":
            assert "apriori_rmse" in s and s["update_fraction"] == 1.0
        else:
            assert s["constraint_margins"]["M(q) >= eps I"] >= 0
        assert load_model(out).n == 2
    r = _cli("identify", str(data), "--method", "rls", "--basis", "nosuch", "--out", str(tmp_path / "x.json"))
    assert r.returncode == 2 and "unknown basis" in r.stderr
    assert not (tmp_path / "x.json").exists()
    r = _cli("identify", str(data), "--method", "rls", "--forgetting", "1.5", "--out", str(tmp_path / "x.json"))
    assert r.returncode == 2 and "forgetting" in r.stderr


def test_prepare_differentiates_each_trajectory_on_its_own():
    """Two runs in one file, t restarting: qdd from qd per run (no difference across the label
    change), each run trimmed at both ends; too-short runs are dropped and counted."""
    from mfid.signals import prepare_rows
    from mfid.io import Dataset

    dt, w = 1e-3, 2 * np.pi * 0.5
    t1 = np.arange(0, 2.0, dt)
    runs = [(t1, 0.3 * np.sin(w * t1)), (t1, -0.5 + 0.2 * np.cos(w * t1)), (t1[:20], np.zeros(20))]
    t = np.concatenate([r[0] for r in runs])
    q = np.concatenate([r[1] for r in runs])[:, None]
    qd = np.concatenate([np.gradient(r[1], dt) if r[1].size > 1 else r[1] for r in runs])[:, None]
    ds = Dataset.from_arrays(q=q, qd=qd, tau=q, t=t, extra={"trajectory": np.repeat([1, 2, 3], [2000, 2000, 20])})
    assert ds.segments() == [(0, 2000), (2000, 4000), (4000, 4020)]
    q_, qd_, qdd_, tau_, notes, rows = prepare_rows(ds, qdd_cutoff_hz=10.0)
    assert notes["trajectories"] == 3 and notes["trajectories_dropped_too_short"] == 1
    assert np.array_equal(q_[:, 0], q[rows, 0])
    assert rows.min() > 0 and rows.max() < 4000 and np.all(np.diff(rows) > 0)
    # exact qdd of each sinusoid: a difference across the jump from run 1 to run 2 would be ~1e3 rad/s^2
    qdd_true = np.where(rows < 2000, -0.3 * w**2 * np.sin(w * t[rows]), -0.2 * w**2 * np.cos(w * t[rows]))
    assert np.max(np.abs(qdd_[:, 0] - qdd_true)) < 1e-2 * 0.3 * w**2


def test_zero_order_hold_torque_aligned_with_central_difference_qdd():
    """A simulated log (tau held over [t_k, t_k + dt), metadata tau_hold = zoh): the physical fit on the
    differentiated qd recovers the base parameters to 1e-4 once tau is averaged over consecutive samples;
    the same data without the metadata key keep the half-step timing bias (~1e-3)."""
    from mfid.simulation import collect
    from mfid.signals import prepare
    from mfid.io import Dataset
    from mfid.robots import load_robot
    from mfid.evaluation import validate

    robot = load_robot("planar2")
    ds, _ = collect("planar2", duration=8.0, seed=21)
    assert ds.meta["tau_hold"] == "zoh"
    notes = prepare(ds)[4]
    assert "aligned" in notes["tau"] and notes["trimmed_samples"] == 1
    plain = Dataset.from_arrays(t=ds.t, q=ds.q, qd=ds.qd, qdd=ds.qdd, tau=ds.tau,
                                meta={k: v for k, v in ds.meta.items() if k != "tau_hold"})
    errors = []
    for data in (ds, plain):
        train, test = data.split(0.7)
        model = identify(train, "wls", robot=robot)
        errors.append(validate(model, test, robot)["physical"]["base_parameter_error"])
    assert errors[0] < ZOH_ALIGNED_TOL < 1e-4 < errors[1]


def test_parallel_filtering_and_decimation_make_the_covariance_honest():
    """Noisy UR5 log: with the default preprocessing the filtered residuals are correlated and the WLS
    covariance is too optimistic (NEES >> 1); parallel filtering + decimation ("auto") brings NEES to
    about 1 without a larger base-parameter error."""
    from mfid.simulation import collect
    from mfid.signals import decimation_factor, prepare_rows
    from mfid.robots import load_robot
    from mfid.evaluation import validate

    robot = load_robot("ur5")
    ds, _ = collect("ur5", duration=8.0, seed=21, noise_q=1e-5, noise_qd=1e-4, noise_tau=0.05)
    q, qd, qdd, tau, notes, rows = prepare_rows(ds, qdd_cutoff_hz=20.0, decimate="auto")
    assert decimation_factor("auto", 1e-3, 20.0) == 20 and np.all(np.diff(rows) == 20)
    assert "every 20-th sample" in notes["decimation"] and q.shape[0] == rows.size
    train, test = ds.split(0.7)
    out = {}
    for decimate in (None, "auto"):
        model = identify(train, "wls", robot=robot, qdd_cutoff_hz=20.0, decimate=decimate)
        out[decimate] = validate(model, test, robot, qdd_cutoff_hz=20.0, decimate=decimate)["physical"]
    assert out[None]["nees"] > 5 and 0.3 < out["auto"]["nees"] < NEES_HONEST_MAX
    assert out["auto"]["base_parameter_error"] < 1.5 * out[None]["base_parameter_error"]
    with pytest.raises(MfidError, match="decimate must be"):
        prepare_rows(ds, decimate=0)
