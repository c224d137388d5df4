"""Compiled RK4 step of the plant (one call per control step), on the kernel of
:mod:`mfid.robots.kernel`.

    qdd = ABA(q, qd, u - D qd - F_c tanh(qd / w) - K (q - q_rest))        u = sat(tau) + tau_dist

With a transmission (qm = N q; motor friction f_m, reflected rotor inertia A = N^T I_a N), as in the plant::

    a0 = ABA(q, qd, u - ... - N^T (f_v qm_d + f_c tanh(qm_d / w_m))),    qdd = (M + A)^-1 M a0

Classical RK4 over ``substeps`` steps of h; the disturbance is sampled at t + j h / 2,
j = 0 .. 2 substeps (rows of ``dist``).  With ``split`` (stiff friction), Strang splitting as in
:class:`mfid.plant.Plant`: a backward-Euler half step of the friction flow M qdd = -f(qd), solved by
damped Newton on its convex potential (:func:`friction_flow`), RK4 of the rest, another half step.
Same arithmetic, in the same order, as the plant's Pinocchio path (:meth:`mfid.plant.Plant._rk4`,
:meth:`~mfid.plant.Plant._friction_flow`), so the two agree to rounding.
"""

from __future__ import annotations

import numpy as np
from mfid._jit import njit

from mfid.robots.kernel import aba, crba, frame_position

__all__ = ["rk4_steps", "friction_flow", "friction_flow_inertia", "NEWTON_TOL", "NEWTON_ITER"]

NEWTON_TOL = 1e-13  # relative, on the velocity of the implicit friction step
NEWTON_ITER = 200  # damped Newton on the log-cosh friction potential: usually < 10, seen 31-40 (z1 near stiction)
_LOG2 = 0.6931471805599453


@njit
def _phi(v, qd, M, h, D, F, w):
    """Phi(v) = 1/2 (v - qd)^T M (v - qd) + h sum_j [D_j v_j^2 / 2 + F_j w log cosh(v_j / w)]."""
    n = v.shape[0]
    quad, fric = 0.0, 0.0
    for i in range(n):
        row = 0.0
        for j in range(n):
            row += M[i, j] * (v[j] - qd[j])
        quad += (v[i] - qd[i]) * row
        a = abs(v[i] / w)
        fric += 0.5 * D[i] * v[i] * v[i] + F[i] * w * (a + np.log1p(np.exp(-2.0 * a)) - _LOG2)
    return 0.5 * quad + h * fric


@njit
def friction_flow(q, qd, h, friction, width, model, out):
    """Backward Euler on M(q) qdd = -D qd - F tanh(qd / w) over h: out (n,) = the v minimizing the strictly
    convex Phi (:func:`_phi`), by Newton's method with backtracking on Phi.  Returns False if it did not
    converge in NEWTON_ITER iterations."""
    n = q.shape[0]
    return friction_flow_inertia(q, qd, h, friction, width, model, np.zeros((n, n)), out)


@njit
def friction_flow_inertia(q, qd, h, friction, width, model, A, out):
    """:func:`friction_flow` with the inertia M(q) + A (A (n, n): the transmission's reflected rotor
    inertia, zeros without one)."""
    n = q.shape[0]
    body_f, body_i, gravity, ws = model
    M = np.zeros((n, n))
    crba(q, body_f, body_i, ws, M)
    for i in range(n):
        for j in range(n):
            M[i, j] += A[i, j]
    D, F, w = friction[0], friction[1], width
    v = qd.copy()
    value = _phi(v, qd, M, h, D, F, w)
    mq, dmax = 0.0, 0.0
    for i in range(n):
        row = 0.0
        for j in range(n):
            row += M[i, j] * qd[j]
        mq = max(mq, abs(row))
        dmax = max(dmax, D[i] + F[i])
    scale = 1.0 + mq + h * dmax
    grad, hess, trial = np.empty(n), np.empty((n, n)), np.empty(n)
    for _ in range(NEWTON_ITER):
        gmax, vmax = 0.0, 0.0
        for i in range(n):
            row = 0.0
            for j in range(n):
                row += M[i, j] * (v[j] - qd[j])
                hess[i, j] = M[i, j]
            th = np.tanh(v[i] / w)
            grad[i] = row + h * (D[i] * v[i] + F[i] * th)
            hess[i, i] += h * (D[i] + F[i] / w * (1.0 - th * th))
            gmax = max(gmax, abs(grad[i]))
            vmax = max(vmax, abs(v[i]))
        if gmax <= 1e-14 * scale:  # stationary to round-off
            out[:] = v
            return True
        step = np.linalg.solve(hess, grad)
        slope = 0.0
        for i in range(n):
            slope += grad[i] * step[i]
        alpha = 1.0
        while True:
            for i in range(n):
                trial[i] = v[i] - alpha * step[i]
            trial_value = _phi(trial, qd, M, h, D, F, w)
            if trial_value <= value - 0.25 * alpha * slope or alpha < 1e-8:
                break
            alpha *= 0.5
        smax, tmax = 0.0, 0.0
        for i in range(n):
            smax = max(smax, abs(step[i]))
            tmax = max(tmax, abs(trial[i]))
        if alpha < 1e-8:  # no decrease representable: Phi is flat to round-off here
            out[:] = v if smax <= 1e-9 * (1.0 + vmax) else trial
            return True
        v[:] = trial
        value = trial_value
        if alpha * smax <= NEWTON_TOL * (1.0 + tmax):
            out[:] = v
            return True
    return False


@njit
def _accel(q, qd, u, friction, width, has_coulomb, K, q_rest, has_K, model, net, out, motor, has_motor, has_rotor):
    """out = ABA(q, qd, u - friction(qd) - K (q - q_rest) - N^T f_m(N qd)), then (M + A)^-1 M out with a
    rotor inertia; net (n,) scratch; motor = (N, f_m (2, n), w_m (1,), A) (module docstring)."""
    n = q.shape[0]
    for i in range(n):
        f = friction[0, i] * qd[i]
        if has_coulomb:
            f += friction[1, i] * np.tanh(qd[i] / width)
        if has_K:
            for j in range(n):
                f += K[i, j] * (q[j] - q_rest[j])
        net[i] = u[i] - f
    Nm, fm, wm, A = motor
    if has_motor:
        for k in range(n):
            vm = 0.0
            for j in range(n):
                vm += Nm[k, j] * qd[j]
            tm = fm[0, k] * vm + fm[1, k] * np.tanh(vm / wm[0])
            for i in range(n):
                net[i] -= Nm[k, i] * tm
    body_f, body_i, gravity, ws = model
    aba(q, qd, net, body_f, body_i, gravity, ws, out)
    if has_rotor:
        M = np.zeros((n, n))
        crba(q, body_f, body_i, ws, M)
        rhs = M @ out
        out[:] = np.linalg.solve(M + A, rhs)


@njit
def rk4_steps(q0, qd0, tau, limit, dist, h, substeps, friction, width, has_coulomb, K, q_rest, has_K, model, ee,
              split, out, x, Nm, fm, wm, A, has_motor, has_rotor):
    """``substeps`` RK4 steps of h [s] from (q0, qd0) (n,) under the held torque
    applied = clip(tau, -limit, limit) (n,) plus ``dist`` (2 substeps + 1, n).  Writes out (8, n)
    = [q, qd, qdd0, applied, q, qd, applied, dist[0]] (the new state, the acceleration at the
    start, the applied torque, copies of q, qd, applied for the measurement, the disturbance at
    the start) and x (m,), the new
    end-effector position.  model = (body_f, body_i, gravity, ws) and ee = (ee_f, ee_i) as in
    :mod:`mfid.robots.kernel`; friction (2, n): viscous D and Coulomb F_c; K (n, n), q_rest (n,).
    split: Strang splitting of the friction (module docstring).  Nm (n, n), fm (2, n), wm [rad/s], A (n, n):
    the transmission's motor-from-joint matrix, motor viscous and Coulomb friction, its width and the
    reflected rotor inertia N^T I_a N, used when has_motor / has_rotor (identity and zeros without one).
    Returns 0, or 1 (tau not finite), 2 (the state became non-finite), 3 (dist not finite) or 4 (the
    implicit friction step did not converge)."""
    n = q0.shape[0]
    applied = out[3]
    for i in range(n):
        if not np.isfinite(tau[i]):
            return 1
        applied[i] = min(max(tau[i], -limit[i]), limit[i])
    for j in range(dist.shape[0]):
        for i in range(n):
            if not np.isfinite(dist[j, i]):
                return 3
    buf = np.empty((12, n))
    u0, um, u1, k1v, k2v, k3v, k4v, k2q, k3q, k4q, qs, net = (buf[0], buf[1], buf[2], buf[3], buf[4], buf[5],
                                                            buf[6], buf[7], buf[8], buf[9], buf[10], buf[11])
    motor = (Nm, fm, np.full(1, wm), A)
    q, qd = out[0], out[1]
    q[:] = q0
    qd[:] = qd0
    rk_friction, rk_coulomb = friction, has_coulomb
    if split:  # the RK4 stages see no friction; qdd0 is the full acceleration at the start
        for i in range(n):
            u0[i] = applied[i] + dist[0, i]
        _accel(q, qd, u0, friction, width, has_coulomb, K, q_rest, has_K, model, net, k1v, motor, has_motor, has_rotor)
        out[2] = k1v
        rk_friction, rk_coulomb = np.zeros_like(friction), False
    for s in range(substeps):
        if split:
            if not friction_flow_inertia(q, qd, 0.5 * h, friction, width, model, A, k1v):
                return 4
            qd[:] = k1v
        for i in range(n):
            u0[i] = applied[i] + dist[2 * s, i]
            um[i] = applied[i] + dist[2 * s + 1, i]
            u1[i] = applied[i] + dist[2 * s + 2, i]
        _accel(q, qd, u0, rk_friction, width, rk_coulomb, K, q_rest, has_K, model, net, k1v, motor, has_motor, has_rotor)
        if s == 0 and not split:
            out[2] = k1v
        for i in range(n):
            k2q[i] = qd[i] + (0.5 * h) * k1v[i]
            qs[i] = q[i] + (0.5 * h) * qd[i]
        _accel(qs, k2q, um, rk_friction, width, rk_coulomb, K, q_rest, has_K, model, net, k2v, motor, has_motor, has_rotor)
        for i in range(n):
            k3q[i] = qd[i] + (0.5 * h) * k2v[i]
            qs[i] = q[i] + (0.5 * h) * k2q[i]
        _accel(qs, k3q, um, rk_friction, width, rk_coulomb, K, q_rest, has_K, model, net, k3v, motor, has_motor, has_rotor)
        for i in range(n):
            k4q[i] = qd[i] + h * k3v[i]
            qs[i] = q[i] + h * k3q[i]
        _accel(qs, k4q, u1, rk_friction, width, rk_coulomb, K, q_rest, has_K, model, net, k4v, motor, has_motor, has_rotor)
        for i in range(n):
            q[i] = q[i] + (h / 6) * (qd[i] + 2 * (k2q[i] + k3q[i]) + k4q[i])
            qd[i] = qd[i] + (h / 6) * (k1v[i] + 2 * (k2v[i] + k3v[i]) + k4v[i])
        if split:
            if not friction_flow_inertia(q, qd, 0.5 * h, friction, width, model, A, k1v):
                return 4
            qd[:] = k1v
    for i in range(n):
        if not (np.isfinite(q[i]) and np.isfinite(qd[i])):
            return 2
    out[4] = q
    out[5] = qd
    out[6] = applied
    out[7] = dist[0]
    body_f, body_i, gravity, ws = model
    frame_position(q, body_f, body_i, ee[0], ee[1], ws, x)
    return 0
