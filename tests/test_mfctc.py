"""Model-free CTC: the fast regressor equals the library regressor, the fused compiled learning step
equals the estimator's own update, both floor policies run, and the must-show comparisons on paper-b
(vs PID with the estimated Jacobian) and paper-c (vs analytic CTC).  The RLS itself is tested in
tests/test_rls.py and tests/test_forgetting_rls.py."""

import numpy as np
import pytest

from mfid.simulation import run_scenario
from mfid.control import ControlError, FastRegressor, ModelFreeCTC
from mfid.control.scenarios import paper_c_reference
from mfid.errors import ModelError
from mfid.estimators.rls import RecursiveLeastSquares
from mfid.plant import Measurement
from mfid.regressors.dynamics_informed import DynamicsInformedRegressor

REGRESSOR_TOL = 1e-13  # relative (max abs over max abs): fast single-state path vs library
PAPER_B_RATIO = 0.5  # must-show: MF-CTC RMSE after 1 s <= 0.5 x PID with the estimated Jacobian
PAPER_C_RATIO = 2.0  # must-show: MF-CTC RMSE within 2 x analytic CTC


_CASES = [("linear", {}), ("linear", dict(damping=False, coulomb=True, offset=True)),
          ("poly:2", dict(stiffness=True)), ("trig:2", dict(coulomb=True, offset=True))]


# large non-linear bases (n >= 6) are slow to build and covered by n <= 3
@pytest.mark.parametrize("n, basis, flags", [(n, b, f) for n in (1, 2, 3, 6, 7) for b, f in _CASES
                                              if n < 6 or b == "linear"])
def test_fast_regressor_equals_library_regressor(n, basis, flags):
    reg = DynamicsInformedRegressor(n, basis, **flags)
    fast = FastRegressor(reg)
    rng = np.random.default_rng(n)
    for _ in range(4):
        q, qd, qdd = rng.standard_normal((3, n))
        Y = reg.regressor(q, qd, qdd)
        Yf = fast(q, qd, qdd)
        assert Yf.shape == (n, reg.p)
        assert np.max(np.abs(Yf - Y)) <= REGRESSOR_TOL * np.max(np.abs(Y))


def test_fast_regressor_rejects_other_regressors():
    with pytest.raises(ControlError, match="DynamicsInformedRegressor"):
        FastRegressor(object())


class _Wrapped:
    """An estimator without kernel_state: the controller takes its Python path (update, theta_)."""

    def __init__(self, rls):
        self.rls = rls

    def reset(self):
        self.rls.reset()

    def update(self, Y, tau):
        return self.rls.update(Y, tau)

    @property
    def theta_(self):
        return self.rls.theta_


@pytest.mark.parametrize("floor_every", ["auto", None])
def test_fused_learning_step_equals_the_estimator_update(floor_every):
    """The compiled learning step on kernel_state() and the Python path through update() are the same
    controller, bitwise, under both floor policies."""
    opts = dict(duration=0.3, jacobian_error=False)
    fused = run_scenario("paper-b", "mfctc", controller_options={"floor_every": floor_every}, **opts).log
    python = run_scenario("paper-b", "mfctc", controller_options={
        "estimator": _Wrapped(RecursiveLeastSquares(0.98, floor_every=floor_every))}, **opts).log
    assert np.array_equal(fused["tau"], python["tau"]) and np.array_equal(fused["tau_model"], python["tau_model"])
    assert fused["rls_updated"][1:].all()


def test_non_finite_measurement_is_refused_before_the_rls_changes():
    ctrl = ModelFreeCTC(paper_c_reference, 50, 10, dt=1e-3, n=2, space="joint")
    q, qd, tau = np.array([0.1, 0.2]), np.zeros(2), np.ones(2)
    ctrl.command(Measurement(t=0.0, q=q, qd=qd, tau=tau, x=np.zeros(2)))
    ctrl.command(Measurement(t=1e-3, q=q + 1e-4, qd=qd + 0.1, tau=tau, x=np.zeros(2)))
    theta, P = ctrl.rls.theta_, ctrl.rls.P_
    with pytest.raises(ControlError, match="NaN or inf"):
        ctrl.command(Measurement(t=2e-3, q=q, qd=np.array([np.nan, 0.0]), tau=tau, x=np.zeros(2)))
    assert np.array_equal(ctrl.rls.theta_, theta) and np.array_equal(ctrl.rls.P_, P)
    assert ctrl.rls.n_samples_ == 1


def test_bad_settings_raise():
    ref = paper_c_reference
    with pytest.raises(ModelError, match="floor_every must be"):
        ModelFreeCTC(ref, 50, 10, dt=1e-3, n=2, space="joint", floor_every=0)
    with pytest.raises(ControlError, match="theta_ attribute"):
        ModelFreeCTC(ref, 50, 10, dt=1e-3, n=2, space="joint", estimator=object())
    with pytest.raises(ControlError, match="kp_acc"):
        ModelFreeCTC(ref, 50, 10, dt=1e-3, n=2, space="joint", kp_acc=-1.0)
    with pytest.raises(ControlError, match="regression_cutoff_hz"):
        ModelFreeCTC(ref, 50, 10, dt=1e-3, n=2, space="joint", regression_cutoff_hz=900.0)
    with pytest.raises(ModelError, match="lam"):  # the estimator (mfid.estimators) raises ModelError
        ModelFreeCTC(ref, 50, 10, dt=1e-3, n=2, space="joint", lam=1.5)


def test_paper_b_mfctc_beats_pid_with_estimated_jacobian():
    pid = run_scenario("paper-b", "pid-jac", jacobian_error=False).summary
    mf = run_scenario("paper-b", "mfctc", jacobian_error=False).summary
    assert not pid["diverged"] and not mf["diverged"]
    assert mf["warmup"] == 1.0
    assert mf["tracking_rmse_total_after_warmup"] <= PAPER_B_RATIO * pid["tracking_rmse_total_after_warmup"]
    assert mf["rls_update_fraction"] > 0.99  # no recall by default: every step updates


def test_paper_c_mfctc_within_twice_analytic_ctc():
    ctc = run_scenario("paper-c", "ctc").summary
    run = run_scenario("paper-c", "mfctc")
    mf = run.summary
    assert not mf["diverged"]
    assert mf["tracking_rmse_total"] <= PAPER_C_RATIO * ctc["tracking_rmse_total"]
    # the learned model does the work: the model torque dominates the applied torque after warm-up
    warm = run.log["t"] > 1.0
    model, applied = run.log["tau_model"][warm], run.log["true_tau"][warm]
    assert np.sqrt(np.mean((applied - model) ** 2)) < 0.2 * np.sqrt(np.mean(applied**2))


def test_floor_when_reached_option_runs():
    s = run_scenario("paper-c", "mfctc", duration=0.5, controller_options={"floor_every": None}).summary
    assert not s["diverged"] and s["tracking_max_error"] < 0.1
