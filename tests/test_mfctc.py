"""Model-free CTC: the fast regressor equals the library regressor, the controller's RLS equals
the library RLS where they must agree and stays bounded where the library would pay an O(p^3)
step, and the must-show comparisons on paper-b (vs PID with the estimated Jacobian) and paper-c
(vs analytic CTC)."""

import numpy as np
import pytest

from mfid.simulation import run_scenario
from mfid.control import ControlError, FastRegressor, ForgettingRLS, ModelFreeCTC
from mfid.control.scenarios import paper_c_reference
from mfid.errors import ModelError
from mfid.estimators.rls import RecursiveLeastSquares
from mfid.regressors.dynamics_informed import DynamicsInformedRegressor

REGRESSOR_TOL = 1e-13  # relative (max abs over max abs): fast single-state path vs library
RLS_TOL = 1e-9  # relative: controller RLS vs library RLS without the floor
FLOOR_GROWTH = 0.98 ** -50 * (1 + 1e-9)  # P <= lam^-K p_max between floor steps (K = 50)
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


@pytest.mark.parametrize("n, p, lam", [(2, 12, 1.0), (2, 12, 0.95), (3, 12, 0.98), (7, 12, 0.99), (7, 80, 0.99)])
def test_forgetting_rls_equals_library_rls_without_floor(n, p, lam):
    rng = np.random.default_rng(7)
    N = 300  # p = 80 exercises the BLAS upper-triangle path (p >= 64)
    Y = rng.standard_normal((N, n, p))
    tau = Y @ rng.standard_normal(p) + 0.01 * rng.standard_normal((N, n))
    ours = ForgettingRLS(lam, floor_every=10**9)
    ref = RecursiveLeastSquares(lam, p_max=np.inf)
    for Yk, tk in zip(Y, tau):
        ours.update(Yk, tk)
        ref.update(Yk, tk)
    assert np.max(np.abs(ours.theta - ref.theta)) <= RLS_TOL * np.max(np.abs(ref.theta))
    assert np.max(np.abs(ours.P - ref.P)) <= RLS_TOL * np.max(np.abs(ref.P))


@pytest.mark.parametrize("p", [18, 70])
def test_forgetting_rls_stays_bounded_without_excitation(p):
    rng = np.random.default_rng(8)
    n = 2
    Y0 = rng.standard_normal((n, p))  # the same two directions forever: p - 2 are never excited
    rls = ForgettingRLS(0.98, alpha=1.0)
    for k in range(3000):
        rls.update(Y0, np.ones(n))
    eig = np.linalg.eigvalsh(rls.P)
    assert eig.max() <= FLOOR_GROWTH * p * 1.0 and eig.min() > 0
    assert rls.n_floor_ == 3000 // 50
    assert np.allclose(Y0 @ rls.theta, 1.0, atol=1e-6)


def test_forgetting_rls_adaptive_recall_skips_consistent_samples():
    rng = np.random.default_rng(9)
    p, n = 6, 2
    theta = rng.standard_normal(p)
    rls = ForgettingRLS(0.99, recall_threshold=1e-4, recall_max_interval=50)
    for k in range(2000):
        Y = rng.standard_normal((n, p))
        rls.update(Y, Y @ theta)
    assert rls.update_fraction_ < 0.2
    assert np.allclose(rls.theta, theta, atol=1e-6)


def test_bad_settings_raise():
    ref = paper_c_reference
    with pytest.raises(ControlError, match="unknown rls"):
        ModelFreeCTC(ref, 50, 10, dt=1e-3, n=2, space="joint", rls="kalman")
    with pytest.raises(ControlError, match="kp_acc"):
        ModelFreeCTC(ref, 50, 10, dt=1e-3, n=2, space="joint", kp_acc=-1.0)
    with pytest.raises(ControlError, match="regression_cutoff_hz"):
        ModelFreeCTC(ref, 50, 10, dt=1e-3, n=2, space="joint", regression_cutoff_hz=900.0)
    with pytest.raises(ModelError, match="lam"):  # the estimator (mfid.estimators) raises ModelError
        ForgettingRLS(1.5)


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


def test_library_rls_option_runs():
    s = run_scenario("paper-c", "mfctc", duration=0.5, controller_options={"rls": "floor"}).summary
    assert not s["diverged"] and s["tracking_max_error"] < 0.1
