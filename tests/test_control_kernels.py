"""The compiled per-step kernels of the controllers (mfid/control/_kernels.py) against a
straightforward numpy evaluation of the equation each implements, through the public classes
where they are reached from there, and the size checks that keep them from writing out of bounds."""

import numpy as np
import pytest

from mfid.control import (
    ControlError,
    FastRegressor,
    ModelFreeCTC,
    PerturbationTorque,
    TaskSpacePID,
    WindowedJacobianEstimator,
    _kernels,
)
from mfid.control.jacobian import inv_spd, linear_weights
from mfid.errors import ModelError
from mfid.estimators import RecursiveLeastSquares
from mfid.plant import Measurement
from mfid.regressors.dynamics_informed import DynamicsInformedRegressor

CLOSED_FORM_TOL = 1e-10  # relative: one window step vs (mu J_prev + DX^T W DQ)(mu I + DQ^T W DQ)^-1
INVERSE_TOL = 1e-12  # relative: small SPD inverse / right solve vs numpy (well-conditioned matrices)
FORMULA_TOL = 1e-12  # relative: kernels vs the written equations evaluated with numpy
FUSED_TOL = 1e-13  # relative: one-call learning step vs midpoint + regressor + RLS update


def _rel(a, b):
    return np.max(np.abs(np.asarray(a) - b)) / np.max(np.abs(b))


def _meas(t, q, qd, x, tau=None):
    q, qd, x = (np.asarray(v, dtype=float) for v in (q, qd, x))
    return Measurement(t=t, q=q, qd=qd, tau=np.zeros(q.size) if tau is None else np.asarray(tau, float), x=x)


# ----------------------------------------------------------------------------- linear algebra
@pytest.mark.parametrize("k", [1, 2, 3, 5, 7])
def test_spd_inverse_and_right_solve_equal_numpy(k):
    rng = np.random.default_rng(k)
    X = rng.standard_normal((k, k))
    A = X @ X.T + k * np.eye(k)
    B = rng.standard_normal((4, k))
    assert _rel(inv_spd(A), np.linalg.inv(A)) < INVERSE_TOL
    out, scratch = np.empty((4, k)), np.empty((k, k))
    _kernels.spd_solve_right(A, B, out, scratch)
    assert _rel(out, B @ np.linalg.inv(A)) < INVERSE_TOL


def test_right_solve_falls_back_to_lu_when_not_positive_definite():
    A = np.diag([1.0, 2.0, -0.5, 3.0, 4.0])  # indefinite (over-compensated bias): Cholesky fails
    B = np.arange(10.0).reshape(2, 5)
    out = np.empty((2, 5))
    _kernels.spd_solve_right(A, B, out, np.empty((5, 5)))
    assert _rel(out, B @ np.linalg.inv(A)) < INVERSE_TOL


# ----------------------------------------------------------------------------- Jacobian window
@pytest.mark.parametrize("m, n, lag, q_noise", [(2, 2, 1, 0.0), (3, 3, 2, 0.0), (3, 7, 1, 0.0), (2, 6, 3, 1e-4)])
def test_window_step_equals_the_closed_form(m, n, lag, q_noise):
    """J_k = (mu J_(k-1) + DX^T W DQ)(mu I - 2 q_noise^2 sum(w) I + DQ^T W DQ)^-1 over the last W
    pairs (q_k - q_(k-lag), x_k - x_(k-lag)), oldest first."""
    rng = np.random.default_rng(n + lag)
    W, mu = 8, 1e-3
    est = WindowedJacobianEstimator(m, n, window=W, mu=mu, lag=lag, q_noise=q_noise, J0=rng.standard_normal((m, n)))
    qs = np.cumsum(0.1 * rng.standard_normal((W + lag + 5, n)), axis=0)
    xs = rng.standard_normal((len(qs), m))
    w = linear_weights(W)
    for k, (q, x) in enumerate(zip(qs, xs)):
        J_prev = est.J.copy()
        J = est.update(q, x)
        if k >= W + lag - 1:  # window full: W pairs (k - W + 1 .. k)
            ks = np.arange(k - W + 1, k + 1)
            DQ, DX = qs[ks] - qs[ks - lag], xs[ks] - xs[ks - lag]
            A = DQ.T @ (w[:, None] * DQ) + (mu - 2 * q_noise**2 * w.sum()) * np.eye(n)
            B = DX.T @ (w[:, None] * DQ) + mu * J_prev
            assert _rel(J, B @ np.linalg.inv(A)) < CLOSED_FORM_TOL
    assert est.n_updates == len(qs) - 1


def test_window_update_with_a_wrong_size_raises():
    est = WindowedJacobianEstimator(2, 3)
    est.update(np.zeros(3), np.zeros(2))
    with pytest.raises(ControlError, match="wrong size"):
        est.update(np.zeros(4), np.zeros(2))  # after the first call the kernel checks the sizes


# ----------------------------------------------------------------------------- RLS (the estimator's kernel)
def test_rls_step_checks_sizes_and_refuses_non_finite_samples():
    """rls_step (mfid.estimators._rls_kernels), as the fused step calls it: a wrong size raises the
    estimator's ModelError, a NaN/inf sample returns STEP_NON_FINITE with the state untouched.  Its
    numerics are tested against the textbook update in tests/test_rls.py."""
    from mfid.estimators import _rls_kernels as rk

    st = RecursiveLeastSquares(0.98, floor_every="auto").kernel_state(2, 5)
    assert rk.rls_step(st.P_s, st.theta, np.ones((2, 5)), np.ones(2), st.settings, st.counters, st.error, st.pending) == 1
    before = [a.copy() for a in st]
    with pytest.raises(ModelError, match="do not match the sizes"):
        rk.rls_step(st.P_s, st.theta, np.ones((2, 6)), np.ones(2), st.settings, st.counters, st.error, st.pending)
    Y = np.ones((2, 5))
    Y[1, 4] = np.nan
    assert rk.rls_step(st.P_s, st.theta, Y, np.ones(2), st.settings, st.counters, st.error, st.pending) == rk.STEP_NON_FINITE
    assert all(np.array_equal(a, b, equal_nan=True) for a, b in zip(st[:4], before[:4]))


# ----------------------------------------------------------------------------- task-space PID
def _pid_reference(J, e, ed_meas, settings, z, saturated, F_mode, q, qd, q_null):
    """Eqs. 5-7 with numpy: (tau, F, z) for J (m, n), e = x_des - x, ed_meas = xd_des - J qd."""
    kp, kd, ki, alpha, alpha_d, eps, eps_d, dt, z_max, d, null_kp, null_kd = settings
    Kp = kp * (1 + alpha * np.tanh(np.abs(e) / eps))
    Kd = kd * (1 + alpha_d * np.tanh(np.abs(ed_meas) / eps_d))
    z = z if saturated else np.clip(z + e * dt, -z_max, z_max)
    F = Kp * e + Kd * ed_meas + ki * z
    Jp = J.T @ np.linalg.inv(J @ J.T + d**2 * np.eye(J.shape[0]))
    tau = J.T @ F if F_mode == "transpose" else Jp @ F
    u = null_kp * (q_null - q) - null_kd * qd
    return tau + (np.eye(J.shape[1]) - Jp @ J).T @ u, F, z


@pytest.mark.parametrize("mapping", ["transpose", "pinv"])
def test_pid_law_equals_the_written_equations(mapping):
    rng = np.random.default_rng(6)
    m, n = 3, 7
    J = rng.standard_normal((m, n))
    x_des, xd_des = rng.standard_normal((2, m))
    kp, kd, ki, alpha, alpha_d, eps, eps_d, dt, z_max, d = 70.0, 10.0, 5.0, 1.5, 0.5, 0.01, 0.2, 0.1, 0.15, 1e-2
    q_null = rng.standard_normal(n)
    ctrl = TaskSpacePID(lambda t: (x_des, xd_des, np.zeros(m)), kp, kd, ki, dt=dt, n=n, m=m, jacobian=lambda q: J,
                        mapping=mapping, alpha=alpha, eps=eps, alpha_d=alpha_d, eps_d=eps_d, z_max=z_max,
                        pinv_damping=d, null_kp=20.0, null_kd=5.0, q_null=q_null, perturbation=None)
    settings = (kp, kd, ki, alpha, alpha_d, eps, eps_d, dt, z_max, d, 20.0, 5.0)
    z = np.zeros(m)
    for k in range(4):  # the integral grows into the clamp
        q, qd, x = rng.standard_normal(n), rng.standard_normal(n), rng.standard_normal(m)
        tau = ctrl.command(_meas(0.1 * k, q, qd, x))
        tau_ref, F_ref, z = _pid_reference(J, x_des - x, xd_des - J @ qd, settings, z, False, mapping, q, qd, q_null)
        assert _rel(tau, tau_ref) < FORMULA_TOL and _rel(ctrl.F, F_ref) < FORMULA_TOL
        assert _rel(ctrl.z, z) < FORMULA_TOL
    assert np.all(np.abs(ctrl.z) <= z_max) and np.any(np.abs(ctrl.z) == z_max)


def test_finish_adds_perturbation_and_saturates_like_numpy():
    n, L = 3, np.array([1.0, 2.0, 0.5])
    pert = PerturbationTorque(n, [0.01, 0.02, 0.01], seed=2)
    # F = 2 (0 - q): peak |tau / L| beyond the limit, between the soft knee (0.8) and the
    # anti-windup threshold (0.9), and inside the knee
    postures = ([-0.6, 0.1, -0.5], [-0.425, 0.1, -0.1], [-0.2, 0.3, 0.1])
    for kind in ("tanh", "soft", "clip"):
        ctrl = TaskSpacePID(lambda t: (np.zeros(n), np.zeros(n), np.zeros(n)), 2.0, 0.0, dt=1e-3, n=n,
                            space="joint", torque_limit=L, saturation=kind, perturbation=pert)
        for t, q in zip((0.0, 0.013, 0.2), np.array(postures)):
            tau = ctrl.command(_meas(t, q, np.zeros(n), np.zeros(n)))
            raw = -2.0 * q + pert.amplitude * np.sin(2 * np.pi * pert.frequencies * t + pert.phases)
            if kind == "tanh":
                ref = L * np.tanh(raw / L)
            elif kind == "clip":
                ref = np.clip(raw, -L, L)
            else:  # identity up to 0.8 L, tanh beyond
                knee, span = 0.8 * L, 0.2 * L
                over = np.abs(raw) - knee
                ref = np.where(over > 0, np.sign(raw) * (knee + span * np.tanh(np.maximum(over, 0) / span)), raw)
            assert _rel(tau, ref) < FORMULA_TOL
            assert ctrl._saturated == (np.max(np.abs(raw / L)) > 0.9)


def test_reference_outputs_are_checked_and_converted():
    n = 2
    lists = TaskSpacePID(lambda t: ([0.1, 0.2], [0.0, 0.0], [0, 0]), 10.0, 1.0, dt=1e-3, n=n, space="joint")
    arrays = TaskSpacePID(lambda t: (np.array([0.1, 0.2]), np.zeros(2), np.zeros(2)), 10.0, 1.0, dt=1e-3, n=n,
                          space="joint")
    m = _meas(0.0, [0.0, 0.1], [0.0, 0.0], [0.0, 0.0])
    for _ in range(3):
        assert np.array_equal(lists.command(m), arrays.command(m))
    bad = TaskSpacePID(lambda t: (np.zeros(3), np.zeros(3), np.zeros(3)), 1.0, 1.0, dt=1e-3, n=n, space="joint")
    with pytest.raises(ControlError, match=r"three \(2,\) arrays"):
        bad.command(m)


# ----------------------------------------------------------------------------- model-free CTC
def test_model_feedforward_equals_the_written_equations():
    """qdd_ref = J^T (J J^T + d^2 I)^-1 (a - Jdot qd), Jdot <- (1 - a_f) Jdot + a_f (J - J_prev) / dt;
    tau_model = Y(q, qd, qdd_ref) theta; tau += tau_model."""
    rng = np.random.default_rng(8)
    m, n, d2, a_f, dt = 3, 7, 1e-6, 0.1, 1e-3
    reg = DynamicsInformedRegressor(n, "linear", damping=True, stiffness=True)
    fast = FastRegressor(reg)
    J, J_prev, Jdot = rng.standard_normal((3, m, n))
    q, qd, tau0 = rng.standard_normal((3, n))
    a, theta = rng.standard_normal(m), rng.standard_normal(reg.p)
    Jdot_ref = (1 - a_f) * Jdot + a_f * (J - J_prev) / dt
    qdd_ref = J.T @ np.linalg.solve(J @ J.T + d2 * np.eye(m), a - Jdot_ref @ qd)
    tau_model_ref = reg.regressor(q, qd, qdd_ref) @ theta
    qdd, tau_model, tau = np.empty(n), np.empty(n), tau0.copy()
    _kernels.model_feedforward(J, J_prev, Jdot, q, qd, a, 2, a_f / dt, 1 - a_f, d2, np.zeros(0), np.zeros((0, 0)),
                               *fast.kernel_args, theta, qdd, tau_model, tau, np.empty(_kernels.pid_work_size(m, n)))
    assert _rel(Jdot, Jdot_ref) < FORMULA_TOL and np.array_equal(J_prev, J)
    assert _rel(qdd, qdd_ref) < FORMULA_TOL and _rel(tau_model, tau_model_ref) < FORMULA_TOL
    assert _rel(tau, tau0 + tau_model_ref) < FORMULA_TOL


def test_fused_learning_step_equals_its_three_parts():
    """regression_step = midpoint sample + FastRegressor + RecursiveLeastSquares.update, sample by sample."""
    rng = np.random.default_rng(9)
    n, dt = 2, 1e-3
    ref = lambda t: (np.sin([t, 2 * t]), np.cos([t, 2 * t]), -np.sin([t, 2 * t]))  # noqa: E731
    ctrl = ModelFreeCTC(ref, 50.0, 10.0, dt=dt, n=n, space="joint")
    reg = ctrl.regressor
    fast, rls = FastRegressor(reg), RecursiveLeastSquares(0.98, floor_every="spread")  # the controller's default
    prev = None
    for k in range(300):
        q, qd, tau = rng.standard_normal((3, n))
        ctrl._learn(_meas(k * dt, q, qd, [0.0, 0.0], tau))
        if prev is not None:
            Y = fast((prev[0] + q) * 0.5, (prev[1] + qd) * 0.5, (qd - prev[1]) * (1.0 / dt))
            assert ctrl.rls_updated == rls.update(Y, tau)
            assert _rel(ctrl.theta, rls.theta_) < FUSED_TOL
        prev = (q, qd)
    assert rls.n_bounded_ == ctrl.rls.n_bounded_ > 0 and rls.n_samples_ == ctrl.rls.n_samples_ == 299
    assert _rel(ctrl.rls.P_, rls.P_) < FUSED_TOL
