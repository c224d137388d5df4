"""The one-call controller steps (mfid.control._step_kernels.pid_step / mfctc_step) against the composition of
the separate kernels (``fused=False``, the readable reference) in short closed loops, and the MF-CTC's
``learn_rows`` option against a replay of RecursiveLeastSquares.update on exactly the learned rows."""

import numpy as np
import pytest

from mfid.control import ControlError, FastRegressor, ModelFreeCTC
from mfid.control.mfctc import LEARN_ROWS_AUTO_P
from mfid.control.jacobian import WindowedJacobianEstimator
from mfid.control.scenarios import get_scenario, make_controller
from mfid.estimators.rls import RecursiveLeastSquares
from mfid.plant import Measurement
from mfid.regressors.dynamics_informed import DynamicsInformedRegressor
from mfid.robots import load_robot
from mfid.simulation import run_scenario

FUSED_LOOP_TOL = 1e-12  # relative (max abs over max abs): one-call step vs the composed kernels, whole log
REPLAY_TOL = 1e-12  # relative: theta, P of the controller vs a replay of update() on the chosen rows of the same
# regressor (FastRegressor, equal to the library's to 1e-13: tests/test_mfctc.py) at the logged samples


def _rel(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


class _Recorder:
    """A custom (non-fused) estimator: RecursiveLeastSquares.update, keeping the samples it was given."""

    def __init__(self, lam=0.98):
        self.rls, self.samples = RecursiveLeastSquares(lam, floor_every="spread"), []

    def update(self, Y, tau):
        self.samples.append((np.array(Y), np.array(tau)))
        return self.rls.update(Y, tau)

    @property
    def theta_(self):
        return self.rls.theta_


def _runs(scenario, kind, steps, **options):
    sc = get_scenario(scenario)
    runs = [run_scenario(sc, kind, duration=steps * sc.dt, controller_options=dict(options, fused=f)) for f in
            (True, False)]
    return runs


_LOOPS = [
    ("paper-b", "pid-jac", 300, {}),
    ("paper-b", "pid", 300, dict(saturation="tanh", z_max=0.01)),
    ("paper-b", "mfctc", 300, {}),
    ("paper-b", "mfctc", 300, dict(regression_cutoff_hz=50.0, kp_acc=20.0, kd_acc=5.0, torque_noise=1e-3)),
    ("paper-b", "mfctc", 300, dict(jacobian="broyden", perturbation=lambda t: [0.01 * np.sin(300 * t), 0.0])),
    ("paper-b", "mfctc", 300, dict(learn_rows=1)),
    ("paper-c", "mfctc", 300, {}),
    ("panda-task", "pid-jac", 150, {}),
    ("panda-task", "mfctc", 150, {}),
    ("panda-task", "mfctc", 150, dict(mapping="pinv", jdot_cutoff_hz=None, recall_threshold=0.01, learn_rows=3)),
]


@pytest.mark.parametrize("scenario, kind, steps, options", _LOOPS)
def test_one_call_step_equals_the_composed_kernels(scenario, kind, steps, options):
    fused, composed = _runs(scenario, kind, steps, **options)
    assert fused.controller.fused and not composed.controller.fused
    if kind == "mfctc":
        assert fused.controller._one_call and not composed.controller._one_call
    assert fused.summary["samples"] == composed.summary["samples"] == steps
    for key in ("tau", "q", "target", "error", "tau_model", "rls_updated"):
        if key in fused.log:
            assert _rel(fused.log[key], composed.log[key]) <= FUSED_LOOP_TOL, key
    a, b = fused.controller, composed.controller
    assert _rel(a.J, b.J) <= FUSED_LOOP_TOL and _rel(a.z, b.z) <= FUSED_LOOP_TOL and a._saturated == b._saturated
    if a.estimator is not None:  # joint space: J = I
        assert a.estimator.n_updates == b.estimator.n_updates == steps - 1
    if kind == "mfctc":
        assert _rel(a.theta, b.theta) <= FUSED_LOOP_TOL and _rel(a.rls.P_, b.rls.P_) <= FUSED_LOOP_TOL
        assert a.n_rls_updates == b.n_rls_updates > 0 and a.n_rls_samples == b.n_rls_samples == steps - 1


def test_one_call_step_equals_the_composed_kernels_with_a_custom_estimator():
    """Redundant arm with a custom estimator (not fused: the composed learning step in both), pinv mapping."""
    sc = get_scenario("panda-task")
    fused, composed = (run_scenario(sc, "mfctc", duration=60 * sc.dt, controller_options=dict(
        estimator=_Recorder(), mapping="pinv", fused=f)) for f in (True, False))
    assert not fused.controller._one_call
    assert _rel(fused.log["tau"], composed.log["tau"]) <= FUSED_LOOP_TOL


# ----------------------------------------------------------------------------- learn_rows
@pytest.mark.parametrize("scenario, steps, r", [("paper-b", 400, 1), ("panda-task", 80, 2), ("panda-task", 40, 7)])
def test_learn_rows_passes_the_joints_rows_in_turn(scenario, steps, r):
    """Sample s gives rows (s r + t) mod n, t < r, to one RLS update: the controller's theta and P equal a
    replay of RecursiveLeastSquares.update on those rows of the regressor at the logged samples, with the
    forgetting factor lam^(r / n) per update (r of a sample's n equations)."""
    sc = get_scenario(scenario)
    run = run_scenario(sc, "mfctc", duration=steps * sc.dt, controller_options=dict(learn_rows=r))
    ctrl, log = run.controller, run.log
    n = log["q"].shape[1]
    assert ctrl.learn_rows == r and ctrl.n_rls_samples == steps - 1
    reg = FastRegressor(DynamicsInformedRegressor(n, "linear"))
    replay = RecursiveLeastSquares(0.98 ** (r / n), floor_every="spread")
    assert ctrl.rls.lam == (0.98 if r == n else 0.98 ** (r / n))
    q, qd, tau = log["q"], log["qd"], log["tau"]  # tau[k] is applied over [t_k, t_k+1)
    for s in range(steps - 1):
        Y = reg((q[s] + q[s + 1]) * 0.5, (qd[s] + qd[s + 1]) * 0.5, (qd[s + 1] - qd[s]) * (1.0 / sc.dt))
        rows = (s * r + np.arange(r)) % n
        replay.update(Y[rows], tau[s][rows])
    np.testing.assert_allclose(ctrl.theta, replay.theta_, rtol=0, atol=REPLAY_TOL * np.max(np.abs(replay.theta_)))
    np.testing.assert_allclose(ctrl.rls.P_, replay.P_, rtol=0, atol=REPLAY_TOL * np.max(np.abs(replay.P_)))
    assert ctrl.rls.n_samples_ == steps - 1


def test_learn_rows_with_a_custom_estimator_gets_r_row_samples():
    sc = get_scenario("panda-task")
    steps, r = 40, 3
    rec = _Recorder(0.98 ** (r / 7))  # a given estimator keeps its own lam: the one the controller would build
    run = run_scenario(sc, "mfctc", duration=steps * sc.dt, controller_options=dict(learn_rows=r, estimator=rec))
    fused = run_scenario(sc, "mfctc", duration=steps * sc.dt, controller_options=dict(learn_rows=r))
    assert len(rec.samples) == steps - 1 and all(Y.shape == (r, 308) and t.shape == (r,) for Y, t in rec.samples)
    # the same rls_step on the same samples: the closed loops agree
    assert _rel(run.log["tau"], fused.log["tau"]) <= FUSED_LOOP_TOL
    assert _rel(rec.theta_, fused.controller.theta) <= FUSED_LOOP_TOL


def test_learn_rows_n_is_the_full_update():
    sc = get_scenario("paper-b")
    full = run_scenario(sc, "mfctc", duration=0.2)
    rows = run_scenario(sc, "mfctc", duration=0.2, controller_options=dict(learn_rows=2))
    assert np.array_equal(full.log["tau"], rows.log["tau"])
    assert get_scenario("paper-b").mfctc == {}  # no scenario default changed


@pytest.mark.parametrize("scenario, p, rows", [("paper-b", 18, None), ("ur5-task", 210, 1), ("panda-task", 308, 1)])
def test_learn_rows_auto_is_one_equation_per_update_from_150_parameters(scenario, p, rows):
    """The default "auto": the whole sample below LEARN_ROWS_AUTO_P = 150 learned parameters (the paper's arm),
    one equation per update above it, with lam^(1/n) and the floor rows of that lam (one at p = 231, 308)."""
    sc = get_scenario(scenario)
    ctrl = run_scenario(sc, "mfctc", duration=3 * sc.dt).controller
    n = ctrl.n
    assert LEARN_ROWS_AUTO_P == 150 and ctrl.regressor.p == p and ctrl.learn_rows == rows
    assert ctrl.rls.lam == (0.98 if rows is None else 0.98 ** (1 / n))
    assert ctrl._rls_state.pending.shape[0] == (n + 1 if rows is None else 2)  # data rows + floor rows


@pytest.mark.parametrize("bad", [0, 3, -1, 1.0, True, "1"])
def test_bad_learn_rows_raise(bad):
    ref = lambda t: (np.zeros(2), np.zeros(2), np.zeros(2))  # noqa: E731
    with pytest.raises(ControlError, match=r"learn_rows must be 'auto', None .* 1 <= r <= n = 2"):
        ModelFreeCTC(ref, 50.0, 10.0, dt=1e-3, n=2, space="joint", learn_rows=bad)
    with pytest.raises(ControlError, match=r"learn_rows must be 'auto', None"):
        ModelFreeCTC(ref, 50.0, 10.0, dt=1e-3, n=2, space="joint", learn_rows=bad, estimator=_Recorder())


def test_fused_step_checks_sizes():
    ref = lambda t: (np.zeros(2), np.zeros(2), np.zeros(2))  # noqa: E731
    ctrl = ModelFreeCTC(ref, 50.0, 10.0, dt=1e-3, n=2, space="joint")
    with pytest.raises(ControlError, match="n entries"):
        ctrl.command(Measurement(0.0, np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3)))
    with pytest.raises(ControlError, match="fused must be True or False"):
        ModelFreeCTC(ref, 50.0, 10.0, dt=1e-3, n=2, space="joint", fused="yes")


def test_learn_rows_through_the_scenario_and_make_controller():
    sc = get_scenario("panda-task")
    rob = load_robot(sc.robot)
    x0 = rob.end_effector(np.asarray(sc.q0))
    by_scenario = make_controller("mfctc", sc.replace(mfctc={"learn_rows": 2}), robot=rob, x0=x0)
    by_option = make_controller("mfctc", sc, robot=rob, x0=x0, learn_rows=1)
    assert by_scenario.learn_rows == 2 and by_scenario.rls.kernel_state(2, 308).pending.shape[0] >= 2
    assert by_option.learn_rows == 1 and make_controller("mfctc", sc, robot=rob, x0=x0).learn_rows == 1  # auto
    assert make_controller("mfctc", sc, robot=rob, x0=x0, learn_rows=None).learn_rows is None
    assert sc.replace(mfctc={"learn_rows": 2}).describe()["mfctc"] == {"learn_rows": 2}


def test_windowed_estimator_state_is_one_buffer_refilled_in_place():
    """The fused step holds the estimator's (buffer, count): reset refills them, so the holder stays valid."""
    rng = np.random.default_rng(3)
    J0 = rng.standard_normal((3, 7))
    est = WindowedJacobianEstimator(3, 7, J0=J0)
    buf, count = est.kernel_args
    assert np.shares_memory(est.J, buf) and np.shares_memory(est.weights, buf)
    for _ in range(5):
        est.update(rng.standard_normal(7), rng.standard_normal(3))
    assert est.n_updates == 4 and not np.array_equal(est.J, J0)
    est.reset()
    assert est.kernel_args[0] is buf and est.kernel_args[1] is count and np.shares_memory(est.J, buf)
    assert np.array_equal(est.J, J0) and est.n_updates == 0 and est._seen == 0
