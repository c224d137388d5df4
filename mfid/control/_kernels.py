"""Compiled per-step numerics of the model-free controllers (numba, ``mfid._jit.njit``: cached, keyed by all kernel sources).

Each kernel is the one implementation of its equation: the classes of :mod:`mfid.control.jacobian`,
:mod:`mfid.control.task_pid` and :mod:`mfid.control.mfctc` keep their settings, checks and logged
attributes and call these on preallocated float64 buffers (at these sizes the fixed cost of each
Python-level call and of allocating a returned array outweighs the arithmetic, so outputs are passed
in; validation/bench_mfctc.py times the step, results in validation/results/bench_mfctc.md).  The arithmetic is that of the numpy code they replaced, in the
same order up to the summation order of matrix products, so results agree with it to rounding.
Sizes are checked against the buffers (``ControlError``): a wrong-sized input raises instead of
writing out of bounds.

The fused steps of :mod:`mfid.control._step_kernels` (``pid_step``, ``mfctc_step``) run a whole ``command()``
in one call on the controller's state packed as one float64 buffer F and one int64 array I (its layout: the
I_*, MF_*, MP_*, V_* constants here) and the windowed Jacobian estimator's one buffer (:func:`window_views`):
each argument of a compiled call costs a fixed unboxing time, so few arguments and no Python between the
pieces.  They call these kernels in the order of the classes' composed paths (``fused=False``), so both give
the same results bitwise.

The RLS sample and the two small products (A x, A B^T) come from
:mod:`mfid.estimators._rls_kernels` (the engine of :class:`~mfid.estimators.RecursiveLeastSquares`;
:func:`regression_step` fuses that sample with the regressor); a sample whose size does not
match the RLS state raises ``ModelError`` there.

Saturation codes (``SATURATION_CODES``): 0 none, 1 "tanh", 2 "clip", 3 "soft".
"""

from __future__ import annotations

import math

import numpy as np
from mfid._jit import njit

from mfid.errors import ControlError
from mfid.estimators._rls_kernels import STEP_NON_FINITE, STEP_NOT_PD, STEP_UPDATED, rls_step
from mfid.estimators._rls_kernels import matmul_nt as _matmul_nt
from mfid.estimators._rls_kernels import matvec as _matvec

__all__ = [
    "SATURATION_CODES", "SOFT_KNEE", "spd_inverse", "spd_solve_right", "damped_gram_inverse", "pid_work_size", "windowed_jacobian_step", "windowed_jacobian_update", "window_size", "window_views", "add_sinusoids", "saturate_inplace", "finish_torque", "task_pid_law", "reference_acceleration", "midpoint_sample", "dynamics_regressor", "regression_step", "model_feedforward", "lowpass_rows", "select_rows",
]

SATURATION_CODES = {None: 0, "tanh": 1, "clip": 2, "soft": 3}
#: "soft" saturation: identity below this fraction of the limit, tanh to the limit beyond.
SOFT_KNEE = 0.8

#: task_pid_law: mapping modes (settings entry) and integral codes (argument)
PID_JOINT, PID_TRANSPOSE, PID_PINV = 0, 1, 2
INTEGRAL_NONE, INTEGRAL_HOLD, INTEGRAL_RUN = 0, 1, 2
#: task_pid_law: the scalar settings after the 8 m per-axis ones, in this order
PID_SCALARS = ("dt", "d2", "null_kp", "null_kd", "mode", "scheduled", "clamp", "null")


# ----------------------------------------------------------------------------- small linear algebra
# (_matvec, _matmul_nt: from mfid.estimators._rls_kernels)
@njit
def spd_inverse(A, out):
    """out = A^-1 (k, k) for a symmetric positive definite A (k, k): closed form (from the upper
    triangle) for k <= 3, LAPACK LU inverse above."""
    k = A.shape[0]
    if k == 1:
        out[0, 0] = 1.0 / A[0, 0]
    elif k == 2:
        a, b, d = A[0, 0], A[0, 1], A[1, 1]
        det = a * d - b * b
        out[0, 0] = d / det
        out[0, 1] = -b / det
        out[1, 0] = -b / det
        out[1, 1] = a / det
    elif k == 3:
        a, b, c, d, e, f = A[0, 0], A[0, 1], A[0, 2], A[1, 1], A[1, 2], A[2, 2]
        A00, A01, A02 = d * f - e * e, c * e - b * f, b * e - c * d
        A11, A12, A22 = a * f - c * c, b * c - a * e, a * d - b * b
        det = a * A00 + b * A01 + c * A02
        out[0, 0], out[0, 1], out[0, 2] = A00 / det, A01 / det, A02 / det
        out[1, 0], out[1, 1], out[1, 2] = A01 / det, A11 / det, A12 / det
        out[2, 0], out[2, 1], out[2, 2] = A02 / det, A12 / det, A22 / det
    else:
        out[:, :] = np.linalg.inv(A)


@njit
def spd_solve_right(A, B, out, scratch):
    """out = B A^-1 (r, k) for a symmetric positive definite A (k, k) and B (r, k): through the
    closed-form inverse (:func:`spd_inverse`) for k <= 3, else by Cholesky A = L L^T and two
    triangular solves per row (backward stable; the explicit inverse times B loses digits to
    cancellation when A is ill-conditioned), falling back to the LU inverse if A is not positive
    definite.  scratch (k, k) is overwritten."""
    k = A.shape[0]
    if k <= 3:
        spd_inverse(A, scratch)
        _matmul_nt(B, np.ascontiguousarray(scratch.T), out)
        return
    L = scratch
    for i in range(k):
        for j in range(i + 1):
            s = A[j, i]  # upper triangle, as the closed forms
            for c in range(j):
                s -= L[i, c] * L[j, c]
            if i == j:
                if not s > 0.0:
                    _matmul_nt(B, np.ascontiguousarray(np.linalg.inv(A).T), out)
                    return
                L[i, i] = math.sqrt(s)
            else:
                L[i, j] = s / L[j, j]
    for r in range(B.shape[0]):
        y = out[r]
        for i in range(k):  # L y = b
            s = B[r, i]
            for c in range(i):
                s -= L[i, c] * y[c]
            y[i] = s / L[i, i]
        for i in range(k - 1, -1, -1):  # L^T out = y
            s = y[i]
            for c in range(i + 1, k):
                s -= L[c, i] * y[c]
            y[i] = s / L[i, i]


@njit
def damped_gram_inverse(J, d2, out, G):
    """out = (J J^T + d2 I)^-1 (m, m) for J (m, n); d2 = damping^2 [m^2]; G (m, m) scratch."""
    m = J.shape[0]
    _matmul_nt(J, J, G)
    for i in range(m):
        G[i, i] += d2
    spd_inverse(G, out)


# ----------------------------------------------------------------------------- Jacobian estimator
@njit
def windowed_jacobian_step(D, w, Qh, Xh, slot, q, x, diag, mu, J, work):
    """One step of the windowed weighted Tikhonov least squares (eqs. 3-4)::

        D <- [D[1:]; dq, dx],   dq = q - Qh[slot],  dx = x - Xh[slot];   Qh[slot], Xh[slot] <- q, x
        J <- (mu J + DX^T W DQ) (diag I + DQ^T W DQ)^-1                                  (m, n)

    D (W, n + m): pairs [dq, dx] per row, oldest first; w (W,) weights; Qh (lag, n), Xh (lag, m):
    ring of past measurements; q (n,) [rad], x (m,) [m]; diag = mu - bias compensation [rad^2];
    J (m, n) updated in place (:func:`spd_solve_right`); work (2 n + m, n) scratch."""
    W = D.shape[0]
    m, n = J.shape
    if q.shape[0] != n or x.shape[0] != m:
        raise ControlError("windowed Jacobian estimator: q or x has the wrong size")
    for r in range(W - 1):
        D[r] = D[r + 1]
    last = W - 1
    for c in range(n):
        D[last, c] = q[c] - Qh[slot, c]
        Qh[slot, c] = q[c]
    for c in range(m):
        D[last, n + c] = x[c] - Xh[slot, c]
        Xh[slot, c] = x[c]
    A = work[:n]
    B = work[n:n + m]
    for i in range(n + m):  # rows [DQ^T W DQ; DX^T W DQ] (upper triangle of the first n, mirrored)
        for j in range(i if i < n else 0, n):
            s = 0.0
            for r in range(W):
                s += D[r, i] * w[r] * D[r, j]
            if i < n:
                A[i, j] = s
                A[j, i] = s
            else:
                B[i - n, j] = s + J[i - n, j] * mu
    for i in range(n):
        A[i, i] += diag
    spd_solve_right(A, B, J, work[n + m:])


#: windowed_jacobian_update: entries of the estimator's int64 ``count``
WIN_SEEN, WIN_UPDATES, WIN_W, WIN_LAG, WIN_M, WIN_N, WIN_COUNT = range(7)


@njit
def window_size(count):
    """Length of the windowed estimator's float64 buffer (:func:`window_views`) for count = [seen, updates,
    W, lag, m, n]."""
    W, lag, m, n = count[WIN_W], count[WIN_LAG], count[WIN_M], count[WIN_N]
    return W * (n + m) + W + lag * (n + m) + 2 + m * n + (2 * n + m) * n


@njit
def window_views(buf, count):
    """Views of the windowed Jacobian estimator's buffer, in this order: D (W, n + m) pairs [dq, dx], w (W,)
    weights, Qh (lag, n), Xh (lag, m) rings of past measurements, par (2,) = [diag, mu], J (m, n), work
    (2 n + m, n) scratch; sizes from count (:func:`window_size`)."""
    W, lag, m, n = count[WIN_W], count[WIN_LAG], count[WIN_M], count[WIN_N]
    if buf.shape[0] != window_size(count):
        raise ControlError("windowed Jacobian estimator: the state buffer does not match its sizes")
    o1 = W * (n + m)
    o2 = o1 + W
    o3 = o2 + lag * n
    o4 = o3 + lag * m
    o5 = o4 + 2
    o6 = o5 + m * n
    return (buf[:o1].reshape((W, n + m)), buf[o1:o2], buf[o2:o3].reshape((lag, n)), buf[o3:o4].reshape((lag, m)),
            buf[o4:o5], buf[o5:o6].reshape((m, n)), buf[o6:].reshape((2 * n + m, n)))


@njit
def windowed_jacobian_update(buf, count, q, x):
    """One call of :meth:`mfid.control.jacobian.WindowedJacobianEstimator.update` on its state (buf,
    count) (:func:`window_views`): on the first call (count[WIN_SEEN] = 0) fill the rings Qh, Xh with q
    (n,) [rad], x (m,) [m] (J unchanged); else :func:`windowed_jacobian_step` with slot = seen mod lag and
    count[WIN_UPDATES] += 1.  count[WIN_SEEN] += 1."""
    D, w, Qh, Xh, par, J, work = window_views(buf, count)
    if q.shape[0] != Qh.shape[1] or x.shape[0] != Xh.shape[1]:
        raise ControlError("windowed Jacobian estimator: q or x has the wrong size")
    if count[WIN_SEEN] == 0:
        for r in range(Qh.shape[0]):
            Qh[r] = q
            Xh[r] = x
    else:
        windowed_jacobian_step(D, w, Qh, Xh, count[WIN_SEEN] % Qh.shape[0], q, x, par[0], par[1], J, work)
        count[WIN_UPDATES] += 1
    count[WIN_SEEN] += 1


# ----------------------------------------------------------------------------- torque finishing
@njit
def add_sinusoids(tau, omega, phase, amplitude, t):
    """tau_j += a_j sin(omega_j t + phi_j) [N m] in place; tau, omega [rad/s], phase [rad],
    amplitude [N m] all (n,)."""
    for j in range(tau.shape[0]):
        tau[j] += amplitude[j] * math.sin(omega[j] * t + phase[j])


@njit
def saturate_inplace(tau, limit, kind):
    """tau (k,) <- sat(tau) within +-limit (k,) [N m]: kind 0 none, 1 L tanh(tau / L), 2 clip,
    3 soft (identity up to SOFT_KNEE L, then knee + span tanh((|tau| - knee) / span), C1)."""
    if tau.shape[0] != limit.shape[0]:
        raise ControlError("saturation: tau and limit differ in size")
    for j in range(tau.shape[0]):
        L = limit[j]
        v = tau[j]
        if kind == 1:
            tau[j] = L * math.tanh(v / L)
        elif kind == 2:
            tau[j] = min(max(v, -L), L)
        elif kind == 3:
            knee = SOFT_KNEE * L
            over = abs(v) - knee
            if over > 0:
                span = L - knee
                tau[j] = np.sign(v) * (knee + span * math.tanh(over / span))


@njit
def finish_torque(tau, omega, phase, amplitude, t, noise, limit, inv_limit, kind):
    """Last stage of the PID command, in place on tau (n,) [N m]::

        tau += a sin(omega t + phi) (if amplitude has n entries) + noise (if it has n entries)
        peak = max_j |tau_j / L_j|;  tau <- sat(tau) if kind is tanh or peak > SOFT_KNEE

    limit, inv_limit (n,) or empty (no saturation).  Returns peak > 0.9 (the anti-windup flag)."""
    n = tau.shape[0]
    if amplitude.shape[0] == n:
        add_sinusoids(tau, omega, phase, amplitude, t)
    if noise.shape[0] == n:
        for j in range(n):
            tau[j] += noise[j]
    if limit.shape[0] == 0:
        return False
    if limit.shape[0] != n:
        raise ControlError("torque limit and torque differ in size")
    peak = 0.0
    for j in range(n):
        peak = max(peak, abs(tau[j] * inv_limit[j]))
    if kind == 1 or peak > SOFT_KNEE:
        saturate_inplace(tau, limit, kind)
    return peak > 0.9


# ----------------------------------------------------------------------------- task-space PID
@njit
def pid_work_size(m, n):
    """Length of the scratch of :func:`task_pid_law` and :func:`reference_acceleration` for J (m, n)."""
    return 2 * m * m + n * m + 2 * n + 2 * m


@njit
def task_pid_law(J, q, qd, x, x_des, xd_des, q_null, P, S, integral, tau, work):
    """PID force and joint torque of eqs. 5-7, written to tau (n,) [N m]::

        e = x_des - x, ed = xd_des - J qd        (mode 0, joint space: e = x_des - q, ed = xd_des - qd)
        [Kp e, Kd ed] = (K0 alpha tanh(|E| / eps) + K0) E,   E = [e, ed]   (K0 E if not scheduled)
        z <- clip(z + e dt, -z_max, z_max)  (integral 2; clip if clamp);  F = Kp e + Kd ed + Ki z
        tau = F (mode 0), J^T F (mode 1) or J^+ F (mode 2);  J^+ = J^T (J J^T + d^2 I)^-1
        tau += u - J^T (J^+^T u),  u = Kn (q_null - q) - Dn qd    (if null)

    J (m, n); q, qd (n,); x, x_des, xd_des (m,); q_null (n,) (read if null); P: settings
    [K0 (2m) | K0 alpha (2m) | 1/eps (2m) | Ki (m) | z_max (m) | PID_SCALARS]; S (4, m): rows
    e, ed, z, F, written (z also read).  integral 0: none, 1: F += Ki z with z held (saturated).
    work: scratch of :func:`pid_work_size` (m, n) entries (no allocation)."""
    m, n = J.shape
    o = 8 * m
    if (S.shape[1] != m or P.shape[0] != o + len(PID_SCALARS) or tau.shape[0] != n
            or work.shape[0] < pid_work_size(m, n)):
        raise ControlError("task-space PID: the Jacobian has the wrong shape")
    dt, d2, null_kp, null_kd = P[o], P[o + 1], P[o + 2], P[o + 3]
    mode, scheduled, clamp, null = int(P[o + 4]), P[o + 5] != 0, P[o + 6] != 0, P[o + 7] != 0
    if q.shape[0] != n or qd.shape[0] != n or x_des.shape[0] != m or xd_des.shape[0] != m:
        raise ControlError("task-space PID: q, qd (n,) or x_des, xd_des (m,) have the wrong size")
    if null and q_null.shape[0] != n:
        raise ControlError("task-space PID: q_null must have n entries")
    e, ed, z, F = S[0], S[1], S[2], S[3]
    if mode == PID_JOINT:
        for i in range(m):
            e[i] = x_des[i] - q[i]
            ed[i] = xd_des[i] - qd[i]
    else:
        if x.shape[0] != m:
            raise ControlError("task-space PID: x has the wrong size")
        _matvec(J, qd, ed, False)
        for i in range(m):
            e[i] = x_des[i] - x[i]
            ed[i] = xd_des[i] - ed[i]
    for i in range(m):
        if scheduled:
            gp = (math.tanh(abs(e[i]) * P[4 * m + i]) * P[2 * m + i] + P[i]) * e[i]
            gd = (math.tanh(abs(ed[i]) * P[5 * m + i]) * P[3 * m + i] + P[m + i]) * ed[i]
        else:
            gp = P[i] * e[i]
            gd = P[m + i] * ed[i]
        F[i] = gp + gd
    if integral != INTEGRAL_NONE:
        for i in range(m):
            if integral == INTEGRAL_RUN:
                z[i] += e[i] * dt
                if clamp:
                    z[i] = min(max(z[i], -P[7 * m + i]), P[7 * m + i])
            F[i] += P[6 * m + i] * z[i]
    if mode == PID_JOINT:
        tau[:] = F
        return
    if mode == PID_TRANSPOSE and not null:
        _matvec(J, F, tau, True)
        return
    mm, nm = m * m, n * m
    G = work[:mm].reshape((m, m))
    damped_gram_inverse(J, d2, G, work[mm:2 * mm].reshape((m, m)))
    Jp = work[2 * mm:2 * mm + nm].reshape((n, m))  # J^+ = J^T G: Jp[j, i] = sum_k J[k, j] G[k, i]
    for j in range(n):
        for i in range(m):
            acc = 0.0
            for k in range(m):
                acc += J[k, j] * G[k, i]
            Jp[j, i] = acc
    if mode == PID_TRANSPOSE:
        _matvec(J, F, tau, True)
    else:
        _matvec(Jp, F, tau, False)
    if null:
        o2 = 2 * mm + nm
        u, v, Jtv = work[o2:o2 + n], work[o2 + n:o2 + n + m], work[o2 + n + m:o2 + 2 * n + m]
        for j in range(n):
            u[j] = null_kp * (q_null[j] - q[j]) - null_kd * qd[j]
        _matvec(Jp, u, v, True)
        _matvec(J, v, Jtv, True)
        for j in range(n):
            tau[j] += u[j] - Jtv[j]


# ----------------------------------------------------------------------------- model-free CTC
@njit
def reference_acceleration(J, J_prev, Jdot, qd, a, jdot_mode, c_new, c_old, d2, out, work):
    """Desired joint acceleration through the estimated Jacobian, written to out (n,) [rad/s^2]::

        Jdot <- c_old Jdot + c_new (J - J_prev),  J_prev <- J      (jdot_mode 2; c_new = a_f / dt,
                                                                    c_old = 1 - a_f)
        J_prev <- J                                                 (jdot_mode 1: first step)
        qdd_ref = J^T (J J^T + d2 I)^-1 (a - Jdot qd)               (without Jdot qd if jdot_mode 0)

    J, J_prev, Jdot (m, n); qd (n,) [rad/s]; a (m,) [m/s^2]; work: scratch of :func:`pid_work_size` entries."""
    m, n = J.shape
    if J_prev.shape != J.shape or Jdot.shape != J.shape or out.shape[0] != n or work.shape[0] < pid_work_size(m, n):
        raise ControlError("reference acceleration: the Jacobian changed shape")
    if qd.shape[0] != n or a.shape[0] != m:
        raise ControlError("reference acceleration: qd (n,) or the target acceleration (m,) has the wrong size")
    if jdot_mode == 2:
        for i in range(m):
            for j in range(n):
                Jdot[i, j] = Jdot[i, j] * c_old + (J[i, j] - J_prev[i, j]) * c_new
    mm = m * m
    G, b, y = work[:mm].reshape((m, m)), work[2 * mm:2 * mm + m], work[2 * mm + m:2 * mm + 2 * m]
    b[:] = 0.0
    if jdot_mode >= 1:
        J_prev[:, :] = J
        _matvec(Jdot, qd, b, False)
    for i in range(m):
        b[i] = a[i] - b[i]
    damped_gram_inverse(J, d2, G, work[mm:2 * mm].reshape((m, m)))
    _matvec(G, b, y, False)
    _matvec(J, y, out, True)


@njit
def midpoint_sample(prev, q, qd, mid, inv_dt):
    """Regression sample of the interval just ended::

        mid = [(q_prev + q) / 2, (qd_prev + qd) / 2, (qd - qd_prev) / dt];   prev <- [q, qd]

    prev (2, n) = [q_prev, qd_prev]; q (n,) [rad], qd (n,) [rad/s]; mid (3, n); inv_dt [1/s]."""
    n = prev.shape[1]
    if q.shape[0] != n or qd.shape[0] != n:
        raise ControlError("regression sample: q or qd has the wrong size")
    for i in range(n):
        mid[2, i] = (qd[i] - prev[1, i]) * inv_dt
        mid[0, i] = (prev[0, i] + q[i]) * 0.5
        mid[1, i] = (prev[1, i] + qd[i]) * 0.5
        prev[0, i] = q[i]
        prev[1, i] = qd[i]


@njit(fastmath={"contract", "reassoc"})
def _rows_dot(Y, theta, out):
    """out (n,) = Y theta for Y (n, p): one dot product per row, summed in any order (vectorized)."""
    for i in range(Y.shape[0]):
        yi = Y[i]
        s = 0.0
        for j in range(Y.shape[1]):
            s += yi[j] * theta[j]
        out[i] = s


#: dynamics_regressor: positions in the header of ``idx``
REG_N, REG_PB, REG_NU, REG_N1, REG_N2, REG_M0, REG_M1, REG_LINEAR, REG_COULOMB, REG_HEADER = range(10)


@njit
def dynamics_regressor(q, qd, qdd, phi, dphi, idx, src, Y, width, theta, out):
    """Dynamics-informed regressor Y(q, qd, qdd) (n, p) for one state, written to Y; and
    out = Y theta (n,) if theta has p entries.

    The source vector src = [U (n pb) | -w/2 (nu) | qd (n) | q (n) | phi (pb) | tanh(qd / width) (n)
    | 1] holds every distinct entry::

        U[j, k] = qdd_j phi_k + qd_j s_k,  s = dphi qd;   w_u = f_u qd_a qd_b  (f_u = 2 if a != b)

    and vec(Y) is a gather/scatter of it: ``Y.flat[t1] = src[s1]; Y.flat[t2] += src[s2]``; for a
    non-linear basis the Christoffel term ``Y[i, M0 + u pb + k] += -w_u / 2 dphi[k, i]`` is added
    densely (M block zeroed first).  Linear basis (header flag): phi = [1, q], s = [0, qd], built
    here, and the dphi term is part of the scatter (phi, dphi unused).  idx (int64) = [header
    (REG_*) | ia (nu) | ib (nu) | t1 | s1 | t2 | s2]; phi (pb,), dphi (pb, n) for the other bases."""
    n, pb, nu, n1, n2 = idx[REG_N], idx[REG_PB], idx[REG_NU], idx[REG_N1], idx[REG_N2]
    m0, m1, linear, coulomb = idx[REG_M0], idx[REG_M1], idx[REG_LINEAR], idx[REG_COULOMB]
    p = Y.shape[1]
    if q.shape[0] != n or qd.shape[0] != n or qdd.shape[0] != n:
        raise ControlError("regressor: q, qd, qdd must have n entries")
    o_w = n * pb
    o_qd = o_w + nu
    o_q = o_qd + n
    o_phi = o_q + n
    o_th = o_phi + pb
    ia = idx[REG_HEADER:REG_HEADER + nu]
    ib = idx[REG_HEADER + nu:REG_HEADER + 2 * nu]
    o1 = REG_HEADER + 2 * nu
    o2 = o1 + 2 * n1
    if linear:
        src[o_phi] = 1.0
        for j in range(n):
            src[o_phi + 1 + j] = q[j]
        for j in range(n):
            src[j * pb] = qdd[j] * src[o_phi]
            for k in range(1, pb):
                src[j * pb + k] = qdd[j] * src[o_phi + k] + qd[j] * qd[k - 1]
    else:
        s = np.empty(pb)
        _matvec(dphi, qd, s, False)
        for k in range(pb):
            src[o_phi + k] = phi[k]
        for j in range(n):
            for k in range(pb):
                src[j * pb + k] = qdd[j] * phi[k] + qd[j] * s[k]
    for u in range(nu):
        a, b = ia[u], ib[u]
        f = 2.0 if a != b else 1.0
        src[o_w + u] = qd[a] * qd[b] * f * -0.5
    for j in range(n):
        src[o_qd + j] = qd[j]
        src[o_q + j] = q[j]
        if coulomb:
            src[o_th + j] = math.tanh(qd[j] / width)
    Yf = Y.reshape(n * p)
    dense_m = not linear and m1 > m0
    if dense_m:
        Y[:, m0:m1] = 0.0
    for r in range(n1):
        Yf[idx[o1 + r]] = src[idx[o1 + n1 + r]]
    for r in range(n2):
        Yf[idx[o2 + r]] += src[idx[o2 + n2 + r]]
    if dense_m:
        for i in range(n):
            for u in range(nu):
                for k in range(pb):
                    Y[i, m0 + u * pb + k] += src[o_w + u] * dphi[k, i]
    if theta.shape[0] == p:
        _rows_dot(Y, theta, out)


@njit
def select_rows(Y, tau, s, Yr, taur):
    """Rows j_t = (s r + t) mod n, t = 0..r-1, of the sample: Yr (r, p) = Y[j], taur (r,) = tau[j]
    for Y (n, p), tau (n,) and the sample number s (the joints in turn: each row once per n / r samples)."""
    n, r = Y.shape[0], Yr.shape[0]
    if Yr.shape[1] != Y.shape[1] or taur.shape[0] != r or tau.shape[0] != n or r > n:
        raise ControlError("learning rows: Yr (r, p) and taur (r,) must match the sample (n, p), r <= n")
    for t in range(r):
        j = (s * r + t) % n
        Yr[t] = Y[j]
        taur[t] = tau[j]


@njit
def regression_step(mid, tau, phi, dphi, idx, src, Y, width, Yr, taur, state, Ps, theta, settings, counters, err,
                    pending):
    """The model-free CTC's learning step in one call: the regressor Y(mid) (:func:`dynamics_regressor`,
    written to Y; mid (3, n) = [q, qd, qdd] of :func:`midpoint_sample`) and the RLS sample (Y, tau) on the
    estimator's state ``Ps, theta, settings, counters, err, pending``
    (:meth:`mfid.estimators.rls.RecursiveLeastSquares.kernel_state`, :func:`rls_step`).  With r = Yr.shape[0]
    > 0 learning rows the sample passed is (Yr, taur) of :func:`select_rows` at s = state[MF_SAMPLES]
    (the RLS state is then built for r outputs).  state[MF_SAMPLES] += 1 (samples given to the RLS).  Returns
    whether the RLS updated.  Raises ControlError for a non-finite sample (the RLS state is left unchanged)
    or an innovation covariance that is not positive definite."""
    dynamics_regressor(mid[0], mid[1], mid[2], phi, dphi, idx, src, Y, width, theta[:0], theta[:0])
    if Yr.shape[0] > 0:
        select_rows(Y, tau, state[MF_SAMPLES], Yr, taur)
        code = rls_step(Ps, theta, Yr, taur, settings, counters, err, pending)
    else:
        code = rls_step(Ps, theta, Y, tau, settings, counters, err, pending)
    if code == STEP_NON_FINITE:
        raise ControlError("model-free CTC: the regression sample (q, qd or the applied torque) contains NaN or inf")
    if code == STEP_NOT_PD:
        raise ControlError("model-free CTC: the RLS innovation covariance is not positive definite (corrupted state)")
    state[MF_SAMPLES] += 1
    return code == STEP_UPDATED


@njit
def model_feedforward(J, J_prev, Jdot, q, qd, a, jdot_mode, c_new, c_old, d2, phi, dphi, idx, src, Y, width, theta,
                      qdd_ref, tau_model, tau, work):
    """The model-free CTC's model term in one call::

        qdd_ref = a (jdot_mode -1, joint space), else :func:`reference_acceleration`
        tau_model = Y(q, qd, qdd_ref) theta   (:func:`dynamics_regressor`, Y left in Y);  tau += tau_model

    qdd_ref, tau_model, tau (n,) written; work the scratch of :func:`reference_acceleration`; the other
    arguments as in the two kernels."""
    if jdot_mode < 0:
        if a.shape[0] != qdd_ref.shape[0]:
            raise ControlError("model feedforward: the target acceleration must have n entries")
        qdd_ref[:] = a
    else:
        reference_acceleration(J, J_prev, Jdot, qd, a, jdot_mode, c_new, c_old, d2, qdd_ref, work)
    if theta.shape[0] != Y.shape[1] or tau.shape[0] != tau_model.shape[0]:
        raise ControlError("model feedforward: theta must have p entries")
    dynamics_regressor(q, qd, qdd_ref, phi, dphi, idx, src, Y, width, theta, tau_model)
    for i in range(tau.shape[0]):
        tau[i] += tau_model[i]


@njit
def lowpass_rows(Yf, x0, x1, x2, a, started):
    """Causal first-order low-pass of three signals, rows of Yf (3, n): on the first call (started False)
    Yf[k] = x_k; then Yf[k] += a (x_k - Yf[k]) (Yf[k] = x_k if a == 1); x0, x1, x2 (n,)."""
    n = Yf.shape[1]
    if x0.shape[0] != n or x1.shape[0] != n or x2.shape[0] != n:
        raise ControlError("regression low-pass: q, qd and tau must have n entries")
    for k in range(3):
        x = x0 if k == 0 else (x1 if k == 1 else x2)
        y = Yf[k]
        if not started or a == 1.0:
            for j in range(n):
                y[j] = x[j]
        else:
            for j in range(n):
                y[j] += a * (x[j] - y[j])


# ----------------------------------------------------------------------------- fused steps
# A fused step takes the controller's whole state as one float64 buffer F and one int64 array I (few
# arguments: at these sizes each argument of a compiled call costs about as much as a small product).
#: entries of I: PID flags (saturated, integral on, saturation code, limited, sinusoidal perturbation), the
#: sizes n, m, p (learned parameters) and r (rows of Yr, 0: all), then the model-free CTC's flags and counters
(I_SATURATED, I_INTEGRAL, I_SAT_KIND, I_LIMITED, I_PERT, I_N, I_M, I_P, I_R,
 MF_PREV, MF_STARTED, MF_FILTERED, MF_JDOT, MF_JDOT_STARTED, MF_UPDATED, MF_N_UPDATES, MF_SAMPLES, MF_ACC,
 I_SIZE) = range(19)
#: entries of the model-free CTC's scalars ``mpar`` (a segment of F)
MP_INV_DT, MP_LOWPASS, MP_C_NEW, MP_C_OLD, MP_D2, MP_KP_ACC, MP_KD_ACC, MP_SIZE = range(8)
#: rows of the model-free CTC's (V_ROWS, n) vectors ``V`` (a segment of F): low-passed q, qd, tau; previous
#: q, qd; mid-interval q, qd, qdd; qdd_ref; tau_model; the learned rows' torques
V_FILTERED, V_PREV, V_MID, V_QDD_REF, V_TAU_MODEL, V_TAU_ROWS, V_ROWS = 0, 3, 5, 8, 9, 10, 11
