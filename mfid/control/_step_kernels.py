"""The controllers' steps as one compiled call each (numba, ``mfid._jit.njit``): :func:`pid_step` for
:class:`mfid.control.task_pid.TaskSpacePID` and :func:`mfctc_step` for :class:`mfid.control.mfctc.ModelFreeCTC`,
composed of the kernels of :mod:`mfid.control._kernels` on the controller's whole state, one float64 buffer F and
one int64 array I (:func:`pid_views`, :func:`mfctc_views`; the layout constants I_*, MF_*, MP_*, V_* are in
:mod:`mfid.control._kernels`): few arguments, since at these sizes each argument of a compiled call costs about
as much as a small product.
"""

from __future__ import annotations

import numpy as np
from mfid._jit import njit  # first: sets numba's cache folder, keyed by the sources of all kernel modules

from mfid.control._kernels import (
    finish_torque,
    lowpass_rows,
    midpoint_sample,
    model_feedforward,
    pid_work_size,
    regression_step,
    task_pid_law,
    windowed_jacobian_update,
    INTEGRAL_HOLD,
    INTEGRAL_NONE,
    INTEGRAL_RUN,
    I_INTEGRAL,
    I_LIMITED,
    I_M,
    I_N,
    I_P,
    I_PERT,
    I_R,
    I_SATURATED,
    I_SAT_KIND,
    I_SIZE,
    MF_ACC,
    MF_FILTERED,
    MF_JDOT,
    MF_JDOT_STARTED,
    MF_N_UPDATES,
    MF_PREV,
    MF_STARTED,
    MF_UPDATED,
    MP_C_NEW,
    MP_C_OLD,
    MP_D2,
    MP_INV_DT,
    MP_KD_ACC,
    MP_KP_ACC,
    MP_LOWPASS,
    MP_SIZE,
    PID_SCALARS,
    V_FILTERED,
    V_MID,
    V_PREV,
    V_QDD_REF,
    V_ROWS,
    V_TAU_MODEL,
    V_TAU_ROWS,
)
from mfid.errors import ControlError

__all__ = ["pid_size", "pid_views", "mfctc_size", "mfctc_views", "pid_step", "mfctc_step"]


@njit
def pid_size(I):
    """Length of the task-space PID's F: P (8 m + len(PID_SCALARS)), S (5, m), T (5, n), work."""
    n, m = I[I_N], I[I_M]
    return 8 * m + len(PID_SCALARS) + 5 * m + 5 * n + pid_work_size(m, n)


@njit
def pid_views(F, I):
    """(P, S, T, work) views of F: P the settings of :func:`task_pid_law`, S (5, m) rows e, ed, z, F and
    the model-free CTC's target acceleration, T (5, n) rows limit, 1 / limit, omega, phase, amplitude (of a
    :class:`~mfid.control.jacobian.PerturbationTorque`), work the scratch of :func:`task_pid_law`."""
    n, m = I[I_N], I[I_M]
    if F.shape[0] < pid_size(I) or I.shape[0] != I_SIZE:
        raise ControlError("controller step: the state buffers do not match the sizes")
    o1 = 8 * m + len(PID_SCALARS)
    o2 = o1 + 5 * m
    o3 = o2 + 5 * n
    return F[:o1], F[o1:o2].reshape((5, m)), F[o2:o3].reshape((5, n)), F[o3:o3 + pid_work_size(m, n)]


@njit
def mfctc_size(I):
    """Length of the model-free CTC's F: :func:`pid_size`, mpar (MP_SIZE), V (V_ROWS, n), JJ (2, m, n),
    Yr (r, p)."""
    n, m = I[I_N], I[I_M]
    return pid_size(I) + MP_SIZE + V_ROWS * n + 2 * m * n + I[I_R] * I[I_P]


@njit
def mfctc_views(F, I):
    """(P, S, T, work, mpar, V, JJ, Yr) views of F (:func:`pid_views`, then mpar (MP_SIZE,), V (V_ROWS, n),
    JJ (2, m, n) = [J_prev, Jdot], Yr (r, p) the learned rows of a sample)."""
    n, m, p, r = I[I_N], I[I_M], I[I_P], I[I_R]
    if F.shape[0] != mfctc_size(I):
        raise ControlError("model-free CTC step: the state buffer does not match the sizes")
    P, S, T, W = pid_views(F, I)
    o1 = pid_size(I) + MP_SIZE
    o2 = o1 + V_ROWS * n
    o3 = o2 + 2 * m * n
    return P, S, T, W, F[o1 - MP_SIZE:o1], F[o1:o2].reshape((V_ROWS, n)), F[o2:o3].reshape((2, m, n)), \
        F[o3:].reshape((r, p))


@njit
def _pid_part(q, qd, x, x_des, xd_des, q_null, J, wbuf, wcount, P, S, W, I, tau):
    """The windowed Jacobian update (if wbuf is not empty) and :func:`task_pid_law` (integral held while
    I[I_SATURATED]), written to tau."""
    if wbuf.shape[0] > 0:
        windowed_jacobian_update(wbuf, wcount, q, x)
    integral = (INTEGRAL_NONE if I[I_INTEGRAL] == 0 else
                INTEGRAL_HOLD if I[I_SATURATED] != 0 else INTEGRAL_RUN)
    task_pid_law(J, q, qd, x, x_des, xd_des, q_null, P, S[:4], integral, tau, W)


@njit
def _finish_part(tau, t, extra, noise, T, I):
    """tau += extra (if it has n entries), then :func:`finish_torque` with the rows of T; I[I_SATURATED]
    <- its flag."""
    n = tau.shape[0]
    if extra.shape[0] == n:
        for j in range(n):
            tau[j] += extra[j]
    k = n if I[I_PERT] != 0 else 0
    L = n if I[I_LIMITED] != 0 else 0
    sat = finish_torque(tau, T[2, :k], T[3, :k], T[4, :k], t, noise, T[0, :L], T[1, :L], I[I_SAT_KIND])
    I[I_SATURATED] = 1 if sat else 0


@njit
def pid_step(q, qd, x, t, x_des, xd_des, q_null, J, extra, noise, tau, F, I, wbuf, wcount):
    """One step of :class:`mfid.control.task_pid.TaskSpacePID` in one call, written to tau (n,) [N m]::

        J <- windowed_jacobian_update(wbuf, wcount; q, x)   (the estimator's state; none if wbuf is empty)
        tau = task_pid_law(J, q, qd, x, x_des, xd_des, q_null; P, S)        (S rows e, ed, z, F written)
        tau += extra (a callable perturbation's torque, if n entries);  finish_torque(...)   (I written)

    F, I: the controller's state (:func:`pid_views`, I_* entries); J (m, n) the Jacobian used (a view of
    wbuf for the windowed estimator); q_null (n,) or empty; extra, noise (n,) or empty; t [s]."""
    P, S, T, W = pid_views(F, I)
    _pid_part(q, qd, x, x_des, xd_des, q_null, J, wbuf, wcount, P, S, W, I, tau)
    _finish_part(tau, t, extra, noise, T, I)


@njit
def mfctc_step(q, qd, x, tau_meas, t, x_des, xd_des, xdd_des, q_null, J, extra, noise, tau, F, I, wbuf, wcount,
               idx, src, Y, width, Ps, theta, settings, counters, err, pending):
    """One step of :class:`mfid.control.mfctc.ModelFreeCTC` (linear basis, a fused RLS) in one call::

        learning (I[MF_PREV] set: a previous sample exists):
            [q, qd, tau_meas] -> :func:`lowpass_rows` (V rows 0-2, if I[MF_FILTERED])
            :func:`midpoint_sample` (V rows 3-4 previous, 5-7 mid);  :func:`regression_step` (Yr, V row 10)
        tau = the PID of :func:`pid_step` (Jacobian update, task_pid_law)
        a = xdd_des (+ kp_acc e + kd_acc ed if I[MF_ACC]) -> S[4]
        :func:`model_feedforward` (JJ = [J_prev, Jdot]; qdd_ref, tau_model = V rows 8, 9);  tau += tau_model
        finish as in :func:`pid_step`

    F, I: the controller's state (:func:`mfctc_views`; mpar = [1/dt, low-pass a, c_new, c_old, d2, kp_acc,
    kd_acc]); idx, src, Y, width: the regressor (:func:`dynamics_regressor`); the RLS state last
    (:func:`rls_step`).  The other arguments as in :func:`pid_step`; tau_meas (n,) the torque applied over
    the interval just ended [N m], xdd_des (m,)."""
    P, S, T, W, mpar, V, JJ, Yr = mfctc_views(F, I)
    e1, e2 = np.empty(0), np.empty((0, 0))  # the linear basis: no phi, dphi
    n = tau.shape[0]
    if q.shape[0] != n or qd.shape[0] != n or tau_meas.shape[0] != n or V.shape[1] != n:
        raise ControlError("model-free CTC: q, qd and the applied torque must have n entries")
    # ---- learning from the interval just ended
    if I[MF_FILTERED] != 0:
        Vf = V[V_FILTERED:V_FILTERED + 3]
        lowpass_rows(Vf, q, qd, tau_meas, mpar[MP_LOWPASS], I[MF_STARTED] != 0)
        I[MF_STARTED] = 1
        ql, qdl, taul = Vf[0], Vf[1], Vf[2]
    else:
        ql, qdl, taul = q, qd, tau_meas
    prev = V[V_PREV:V_PREV + 2]
    if I[MF_PREV] == 0:
        for j in range(n):
            prev[0, j] = ql[j]
            prev[1, j] = qdl[j]
        I[MF_PREV] = 1
        I[MF_UPDATED] = 0
    else:
        mid = V[V_MID:V_MID + 3]
        midpoint_sample(prev, ql, qdl, mid, mpar[MP_INV_DT])
        up = regression_step(mid, taul, e1, e2, idx, src, Y, width, Yr, V[V_TAU_ROWS, :Yr.shape[0]], I,
                             Ps, theta, settings, counters, err, pending)
        I[MF_UPDATED] = 1 if up else 0
        if up:
            I[MF_N_UPDATES] += 1
    # ---- PID
    _pid_part(q, qd, x, x_des, xd_des, q_null, J, wbuf, wcount, P, S, W, I, tau)
    # ---- model feed-forward
    m = S.shape[1]
    a = S[4]
    if xdd_des.shape[0] != m:
        raise ControlError("model-free CTC: the target acceleration has the wrong size")
    if I[MF_ACC] != 0:
        for i in range(m):
            a[i] = xdd_des[i] + mpar[MP_KP_ACC] * S[0, i] + mpar[MP_KD_ACC] * S[1, i]
    else:
        for i in range(m):
            a[i] = xdd_des[i]
    mode = I[MF_JDOT]
    if mode == 1:
        if I[MF_JDOT_STARTED] != 0:
            mode = 2
        I[MF_JDOT_STARTED] = 1
    model_feedforward(J, JJ[0], JJ[1], q, qd, a, mode, mpar[MP_C_NEW], mpar[MP_C_OLD], mpar[MP_D2], e1, e2, idx, src,
                      Y, width, theta, V[V_QDD_REF], V[V_TAU_MODEL], tau, W)
    _finish_part(tau, t, extra, noise, T, I)
