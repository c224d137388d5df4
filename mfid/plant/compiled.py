"""Compiled RK4 step of the plant (one call per control step), on the kernel of
:mod:`mfid.robots.kernel`.

    qdd = ABA(q, qd, u - D qd - F_c tanh(qd / w) - K (q - q_rest))        u = sat(tau) + tau_dist

Classical RK4 over ``substeps`` steps of h; the disturbance is sampled at t + j h / 2,
j = 0 .. 2 substeps (rows of ``dist``).  Same arithmetic, in the same order, as the plant's
Pinocchio path (:meth:`mfid.plant.Plant._rk4`), so the two agree to rounding.
"""

from __future__ import annotations

import numpy as np
from mfid._jit import njit

from mfid.robots.kernel import aba, frame_position

__all__ = ["rk4_steps"]


@njit
def _accel(q, qd, u, friction, width, has_coulomb, K, q_rest, has_K, model, net, out):
    """out = ABA(q, qd, u - friction(qd) - K (q - q_rest)); net (n,) scratch."""
    n = q.shape[0]
    for i in range(n):
        f = friction[0, i] * qd[i]
        if has_coulomb:
            f += friction[1, i] * np.tanh(qd[i] / width)
        if has_K:
            for j in range(n):
                f += K[i, j] * (q[j] - q_rest[j])
        net[i] = u[i] - f
    body_f, body_i, gravity, ws = model
    aba(q, qd, net, body_f, body_i, gravity, ws, out)


@njit
def rk4_steps(q0, qd0, tau, limit, dist, h, substeps, friction, width, has_coulomb, K, q_rest, has_K, model, ee,
              out, x):
    """``substeps`` RK4 steps of h [s] from (q0, qd0) (n,) under the held torque
    applied = clip(tau, -limit, limit) (n,) plus ``dist`` (2 substeps + 1, n).  Writes out (8, n)
    = [q, qd, qdd0, applied, q, qd, applied, dist[0]] (the new state, the acceleration at the
    start, the applied torque, copies of q, qd, applied for the measurement, the disturbance at
    the start) and x (m,), the new
    end-effector position.  model = (body_f, body_i, gravity, ws) and ee = (ee_f, ee_i) as in
    :mod:`mfid.robots.kernel`; friction (2, n): viscous D and Coulomb F_c; K (n, n), q_rest (n,).
    Returns 0, or 1 (tau not finite), 2 (the state became non-finite) or 3 (dist not finite)."""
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
    q, qd = out[0], out[1]
    q[:] = q0
    qd[:] = qd0
    for s in range(substeps):
        for i in range(n):
            u0[i] = applied[i] + dist[2 * s, i]
            um[i] = applied[i] + dist[2 * s + 1, i]
            u1[i] = applied[i] + dist[2 * s + 2, i]
        _accel(q, qd, u0, friction, width, has_coulomb, K, q_rest, has_K, model, net, k1v)
        if s == 0:
            out[2] = k1v
        for i in range(n):
            k2q[i] = qd[i] + (0.5 * h) * k1v[i]
            qs[i] = q[i] + (0.5 * h) * qd[i]
        _accel(qs, k2q, um, friction, width, has_coulomb, K, q_rest, has_K, model, net, k2v)
        for i in range(n):
            k3q[i] = qd[i] + (0.5 * h) * k2v[i]
            qs[i] = q[i] + (0.5 * h) * k2q[i]
        _accel(qs, k3q, um, friction, width, has_coulomb, K, q_rest, has_K, model, net, k3v)
        for i in range(n):
            k4q[i] = qd[i] + h * k3v[i]
            qs[i] = q[i] + h * k3q[i]
        _accel(qs, k4q, u1, friction, width, has_coulomb, K, q_rest, has_K, model, net, k4v)
        for i in range(n):
            q[i] = q[i] + (h / 6) * (qd[i] + 2 * (k2q[i] + k3q[i]) + k4q[i])
            qd[i] = qd[i] + (h / 6) * (k1v[i] + 2 * (k2v[i] + k3v[i]) + k4v[i])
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
