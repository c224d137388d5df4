"""Online Jacobian estimation: exact recovery of linear maps, the closed form of eqs. 3-4,
Broyden's secant condition, bad settings, and the paper-b closed loop (must-show: median
relative Frobenius error at most 5 %)."""

import numpy as np
import pytest

from mfid.simulation import run_scenario
from mfid.control import (
    BroydenJacobianEstimator,
    ControlError,
    PerturbationTorque,
    WindowedJacobianEstimator,
    jacobian_relative_error,
)
from mfid.control.jacobian import inv_spd, linear_weights

EXACT_TOL = 1e-9  # relative: recovery of a constant linear map from exciting pairs
CLOSED_FORM_TOL = 1e-10  # relative: one window step vs the stacked least-squares solution
PAPER_B_MEDIAN_TOL = 0.05  # must-show: median relative Jacobian error during paper-b


def _linear_map_run(est, J_true, steps, rng, scale=1e-3):
    q = rng.standard_normal(J_true.shape[1])
    x0 = rng.standard_normal(J_true.shape[0])
    for _ in range(steps):
        q = q + scale * rng.standard_normal(q.size)
        est.update(q, J_true @ q + x0)
    return est.J


@pytest.mark.parametrize("m, n, lag", [(2, 2, 1), (3, 7, 1), (3, 6, 5)])
def test_windowed_recovers_a_linear_map(m, n, lag):
    rng = np.random.default_rng(1)
    J_true = rng.standard_normal((m, n))
    est = WindowedJacobianEstimator(m, n, window=max(8, n + 1), lag=lag, mu=1e-14)
    J = _linear_map_run(est, J_true, 60, rng)
    assert jacobian_relative_error(J, J_true) < EXACT_TOL


def test_window_step_equals_stacked_tikhonov_least_squares():
    rng = np.random.default_rng(2)
    m, n, W, mu = 2, 3, 8, 1e-3
    J_prev = rng.standard_normal((m, n))
    est = WindowedJacobianEstimator(m, n, window=W, mu=mu, J0=J_prev)
    qs = rng.standard_normal((W + 1, n))
    xs = rng.standard_normal((W + 1, m))
    Js = [J_prev.copy()]
    for q, x in zip(qs, xs):
        Js.append(est.update(q, x).copy())
    # the last step: argmin sum w_i |dx_i - J dq_i|^2 + mu |J - J_(k-1)|^2 by stacking rows
    w = linear_weights(W)
    dq, dx = np.diff(qs, axis=0), np.diff(xs, axis=0)
    A = np.vstack([np.sqrt(w)[:, None] * dq, np.sqrt(mu) * np.eye(n)])
    B = np.vstack([np.sqrt(w)[:, None] * dx, np.sqrt(mu) * Js[-2].T])
    J_ref = np.linalg.lstsq(A, B, rcond=None)[0].T
    assert jacobian_relative_error(Js[-1], J_ref) < CLOSED_FORM_TOL


def test_weights_rise_linearly_from_half_to_one_and_a_half():
    w = linear_weights(8)
    assert w[0] == 0.5 and w[-1] == 1.5 and np.allclose(np.diff(w), 1.0 / 7)
    est = WindowedJacobianEstimator(2, 2)
    assert est.window == 8 and np.array_equal(est.weights, w)


def test_unexcited_direction_keeps_the_previous_estimate():
    J0 = np.array([[1.0, 2.0], [3.0, 4.0]])
    J_true = np.array([[0.5, -1.0], [0.2, 0.7]])
    est = WindowedJacobianEstimator(2, 2, J0=J0, mu=1e-12)
    q = np.zeros(2)
    for k in range(30):  # joint 2 never moves
        q = q + np.array([1e-3, 0.0])
        est.update(q, J_true @ q)
    assert np.allclose(est.J[:, 0], J_true[:, 0], rtol=1e-8)
    assert np.allclose(est.J[:, 1], J0[:, 1], rtol=1e-12)


def test_broyden_matches_the_latest_secant():
    rng = np.random.default_rng(3)
    J_true = rng.standard_normal((3, 4))
    est = BroydenJacobianEstimator(3, 4, mu=1e-30)
    q = rng.standard_normal(4)
    est.update(q, J_true @ q)
    dq = 1e-3 * rng.standard_normal(4)
    J = est.update(q + dq, J_true @ (q + dq))
    assert np.allclose(J @ dq, J_true @ dq, rtol=1e-10)
    # with rich excitation it converges to the map
    J = _linear_map_run(est, J_true, 400, rng)
    assert jacobian_relative_error(J, J_true) < 1e-6


def test_inv_spd_small_closed_forms():
    rng = np.random.default_rng(4)
    for n in (1, 2, 3, 5):
        X = rng.standard_normal((n, n))
        A = X @ X.T + n * np.eye(n)
        assert np.allclose(inv_spd(A) @ A, np.eye(n), atol=1e-12)


def test_perturbation_torque_bounded_and_distinct_frequencies():
    p = PerturbationTorque(3, [0.5, 0.2, 0.1], seed=1)
    t = np.arange(0, 1, 1e-3)
    tau = np.array([p(tk) for tk in t])
    assert np.all(np.abs(tau) <= np.array([0.5, 0.2, 0.1]) + 1e-15)
    assert len(set(np.round(p.frequencies, 6))) == 3 and np.all((p.frequencies > 40) & (p.frequencies < 90))
    assert np.array_equal(PerturbationTorque(3, 0.1, seed=1).phases, p.phases)


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: WindowedJacobianEstimator(2, 2, window=0), "window must be an integer >= 1"),
        (lambda: WindowedJacobianEstimator(2, 2, mu=0.0), "mu"),
        (lambda: WindowedJacobianEstimator(2, 2, weights=[1.0, 2.0]), "weights"),
        (lambda: WindowedJacobianEstimator(2, 2, J0=np.zeros((3, 2))), r"J0 must be a finite \(2, 2\)"),
        (lambda: WindowedJacobianEstimator(2, 2, lag=0), "lag"),
        (lambda: BroydenJacobianEstimator(2, 2, gain=2.5), "gain must lie in"),
        (lambda: PerturbationTorque(2, -1.0), "amplitude"),
        (lambda: PerturbationTorque(2, 1.0, band=(0.0, 10.0)), "band"),
    ],
)
def test_bad_settings_raise(make, match):
    with pytest.raises(ControlError, match=match):
        make()


def test_wrong_measurement_shape_raises():
    est = WindowedJacobianEstimator(2, 3)
    with pytest.raises(ControlError, match=r"q of shape \(3,\)"):
        est.update(np.zeros(2), np.zeros(2))


@pytest.mark.parametrize("controller", ["pid-jac", "mfctc"])
def test_paper_b_median_jacobian_error_within_5_percent(controller):
    run = run_scenario("paper-b", controller)
    s = run.summary
    assert not s["diverged"]
    assert s["jacobian_error_median"] <= PAPER_B_MEDIAN_TOL
    # the estimator only sees measured q and x: the error is computed by the harness
    assert run.log["true_J_err"].shape == (run.summary["samples"],)
