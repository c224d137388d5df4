"""Compiled rigid-body dynamics of a Pinocchio model, for per-step simulation of small arms.

Pinocchio stays the ground truth: :class:`CompiledDynamics` reads the model's kinematic tree,
joint placements, axes, inertias, armature and gravity, and evaluates with numba the same
articulated-body algorithm (Featherstone's ABA) and end-effector kinematics.  It exists because
for a small arm an RK4 step built from Python-level calls (Pinocchio's or numpy's) costs far more in
call overhead than in arithmetic (validation/closed_loop_robustness.py times both plant engines per step:
validation/results/closed_loop_robustness.md).  The construction checks
the kernel against ``pin.aba`` and ``pin.framesForwardKinematics`` on random states and refuses
(:class:`KernelUnsupported`) a model it cannot reproduce to ``_CHECK_TOL``.

Conventions (Pinocchio's): spatial motion v = (v_lin, omega), force f = (f_lin, n), each in the
body's joint frame; placement ^(parent)M_(child) = (R, p) maps child coordinates to parent ones;
joint i moves as ^(parent)M_i(q_i) = placement_i * exp(S_i q_i) with S_i = (0, a_i) (revolute
about the unit axis a_i) or (a_i, 0) (prismatic).  Supported joints: revolute about x, y, z or an
unaligned axis, continuous (unbounded revolute, parametrized by its angle here) and prismatic;
one degree of freedom each, any tree.

    aba(q, qd, tau) = M(q)^-1 (tau - C(q, qd) qd - G(q))          [rad/s^2, m/s^2]  (n,)

with the armature added to the joint-space inertia as Pinocchio does.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from mfid._jit import njit

from mfid.errors import MfidError

__all__ = ["CompiledDynamics", "KernelUnsupported", "aba", "crba", "frame_position"]

_CHECK_TOL = 1e-9  # relative agreement with Pinocchio required at construction
_REVOLUTE = {"JointModelRX": 0, "JointModelRY": 1, "JointModelRZ": 2,
             "JointModelRUBX": 0, "JointModelRUBY": 1, "JointModelRUBZ": 2}
_PRISMATIC = {"JointModelPX": 0, "JointModelPY": 1, "JointModelPZ": 2}


class KernelUnsupported(MfidError):
    """The model has a joint or structure the compiled kernel does not reproduce."""


# ---------------------------------------------------------------------------------- kernels
# Model layout, per body k (topological order, parent[k] < k, -1 for the world):
#   body_f[k] = [rot0 (9, row-major) | pos0 (3) | axis (3) | spatial inertia (36) | armature]
#   body_i[k] = [parent, prismatic]
# Workspace ws (n + 1, WS): row k holds body k's intermediate quantities, row n the scratch.
F_ROT, F_POS, F_AXIS, F_INERTIA, F_ARMATURE, F_SIZE = 0, 9, 12, 15, 51, 52
_R, _P, _X, _S, _V, _C, _IA, _PA, _U, _A, _D, _UU = 0, 9, 12, 48, 54, 60, 66, 102, 108, 114, 120, 121
WS = 128


@njit
def _placement(q, body_f, body_i, k, R, p):
    """Parent-from-child placement of body k at q[k]: R (9,) row-major, p (3,)."""
    b = body_f[k]
    ax, ay, az = b[F_AXIS], b[F_AXIS + 1], b[F_AXIS + 2]
    if body_i[k, 1]:  # prismatic: translate along R0 a
        for i in range(3):
            for j in range(3):
                R[3 * i + j] = b[3 * i + j]
            p[i] = b[F_POS + i] + q[k] * (b[3 * i] * ax + b[3 * i + 1] * ay + b[3 * i + 2] * az)
        return
    c, s = np.cos(q[k]), np.sin(q[k])
    t = 1.0 - c
    e00, e01, e02 = c + t * ax * ax, t * ax * ay - s * az, t * ax * az + s * ay
    e10, e11, e12 = t * ax * ay + s * az, c + t * ay * ay, t * ay * az - s * ax
    e20, e21, e22 = t * ax * az - s * ay, t * ay * az + s * ax, c + t * az * az
    for i in range(3):
        r0, r1, r2 = b[3 * i], b[3 * i + 1], b[3 * i + 2]
        R[3 * i] = r0 * e00 + r1 * e10 + r2 * e20
        R[3 * i + 1] = r0 * e01 + r1 * e11 + r2 * e21
        R[3 * i + 2] = r0 * e02 + r1 * e12 + r2 * e22
        p[i] = b[F_POS + i]


@njit
def _motion_transform(R, p, X):
    """X (36,) row-major mapping parent motion to child coordinates: [[R^T, -R^T [p]x], [0, R^T]]."""
    for i in range(36):
        X[i] = 0.0
    for i in range(3):
        r0, r1, r2 = R[i], R[3 + i], R[6 + i]  # row i of R^T
        X[6 * i + 0] = r0
        X[6 * i + 1] = r1
        X[6 * i + 2] = r2
        X[6 * (3 + i) + 3] = r0
        X[6 * (3 + i) + 4] = r1
        X[6 * (3 + i) + 5] = r2
        # row i of -R^T [p]x: -(r x-products) = (r x p)... [p]x columns: e_j -> p x e_j
        X[6 * i + 3] = -(r1 * p[2] - r2 * p[1])
        X[6 * i + 4] = -(r2 * p[0] - r0 * p[2])
        X[6 * i + 5] = -(r0 * p[1] - r1 * p[0])


@njit
def _cross_motion(v, u, out):
    """out = v x u for motions v, u (6,) (lin, ang)."""
    out[0] = v[4] * u[2] - v[5] * u[1] + v[1] * u[5] - v[2] * u[4]
    out[1] = v[5] * u[0] - v[3] * u[2] + v[2] * u[3] - v[0] * u[5]
    out[2] = v[3] * u[1] - v[4] * u[0] + v[0] * u[4] - v[1] * u[3]
    out[3] = v[4] * u[5] - v[5] * u[4]
    out[4] = v[5] * u[3] - v[3] * u[5]
    out[5] = v[3] * u[4] - v[4] * u[3]


@njit
def _cross_force(v, f, out):
    """out = v x* f for a motion v and a force f (6,) (lin, ang)."""
    out[0] = v[4] * f[2] - v[5] * f[1]
    out[1] = v[5] * f[0] - v[3] * f[2]
    out[2] = v[3] * f[1] - v[4] * f[0]
    out[3] = v[4] * f[5] - v[5] * f[4] + v[1] * f[2] - v[2] * f[1]
    out[4] = v[5] * f[3] - v[3] * f[5] + v[2] * f[0] - v[0] * f[2]
    out[5] = v[3] * f[4] - v[4] * f[3] + v[0] * f[1] - v[1] * f[0]


@njit
def _matvec6(A, x, out):
    """out = A x, A (36,) row-major."""
    for i in range(6):
        acc = 0.0
        for j in range(6):
            acc += A[6 * i + j] * x[j]
        out[i] = acc


@njit
def _body_frame(q, body_f, body_i, ws, k):
    """Row k of the workspace: placement R, p, motion transform X and motion subspace S of body k at q."""
    w = ws[k]
    R, p, X, S = w[_R:_P], w[_P:_X], w[_X:_S], w[_S:_V]
    _placement(q, body_f, body_i, k, R, p)
    _motion_transform(R, p, X)
    off = 0 if body_i[k, 1] else 3
    for i in range(6):
        S[i] = 0.0
    for i in range(3):
        S[off + i] = body_f[k, F_AXIS + i]


@njit
def _add_congruence(X, A, out, XtA):
    """out += X^T A X for 6x6 row-major X, A (36,); XtA (36,) scratch."""
    for i in range(6):
        for j in range(6):
            acc = 0.0
            for l in range(6):
                acc += X[6 * l + i] * A[6 * l + j]
            XtA[6 * i + j] = acc
    for i in range(6):
        for j in range(6):
            acc = 0.0
            for l in range(6):
                acc += XtA[6 * i + l] * X[6 * l + j]
            out[6 * i + j] += acc


@njit
def aba(q, qd, tau, body_f, body_i, gravity, ws, out):
    """Articulated-body forward dynamics: out (n,) = M^-1 (tau - C qd - G) (module docstring).

    q, qd, tau (n,); body_f (n, F_SIZE), body_i (n, 2): the model (layout above); gravity (3,)
    [m/s^2]; ws (n + 1, WS): workspace.
    """
    n = q.shape[0]
    scratch = ws[n]
    Sq, tmp, Ia, pa, XtI = scratch[0:6], scratch[6:12], scratch[12:48], scratch[48:54], scratch[54:90]
    for k in range(n):
        w = ws[k]
        X, S, v, c = w[_X:_S], w[_S:_V], w[_V:_C], w[_C:_IA]
        IA, pA = w[_IA:_PA], w[_PA:_U]
        _body_frame(q, body_f, body_i, ws, k)
        for i in range(6):
            Sq[i] = S[i] * qd[k]
        j0 = body_i[k, 0]
        if j0 >= 0:
            _matvec6(X, ws[j0, _V:_C], v)
            for i in range(6):
                v[i] += Sq[i]
        else:
            for i in range(6):
                v[i] = Sq[i]
        _cross_motion(v, Sq, c)
        for i in range(36):
            IA[i] = body_f[k, F_INERTIA + i]
        _matvec6(IA, v, tmp)
        _cross_force(v, tmp, pA)
    for k in range(n - 1, -1, -1):
        w = ws[k]
        X, S, c, IA, pA, U = w[_X:_S], w[_S:_V], w[_C:_IA], w[_IA:_PA], w[_PA:_U], w[_U:_A]
        _matvec6(IA, S, U)
        d = body_f[k, F_ARMATURE]
        sp = 0.0
        for i in range(6):
            d += S[i] * U[i]
            sp += S[i] * pA[i]
        dinv = 1.0 / d
        uk = tau[k] - sp
        w[_D] = dinv
        w[_UU] = uk
        j0 = body_i[k, 0]
        if j0 >= 0:
            for i in range(6):
                for j in range(6):
                    Ia[6 * i + j] = IA[6 * i + j] - U[i] * U[j] * dinv
            _matvec6(Ia, c, pa)
            for i in range(6):
                pa[i] += pA[i] + U[i] * dinv * uk
            IAp, pAp = ws[j0, _IA:_PA], ws[j0, _PA:_U]
            _add_congruence(X, Ia, IAp, XtI)
            for i in range(6):
                acc = 0.0
                for l in range(6):
                    acc += X[6 * l + i] * pa[l]
                pAp[i] += acc
    a0 = tmp
    for i in range(3):
        a0[i] = -gravity[i]  # the base accelerates upward: gravity without external forces
        a0[3 + i] = 0.0
    for k in range(n):
        w = ws[k]
        X, S, c, U, a = w[_X:_S], w[_S:_V], w[_C:_IA], w[_U:_A], w[_A:_D]
        j0 = body_i[k, 0]
        _matvec6(X, ws[j0, _A:_D] if j0 >= 0 else a0, a)
        su = 0.0
        for i in range(6):
            a[i] += c[i]
            su += U[i] * a[i]
        out[k] = (w[_UU] - su) * w[_D]
        for i in range(6):
            a[i] += S[i] * out[k]
    return out


@njit
def crba(q, body_f, body_i, ws, M):
    """Joint-space inertia matrix M(q) (n, n), armature on the diagonal, by the composite-rigid-body
    algorithm (same model arrays and workspace as :func:`aba`)."""
    n = q.shape[0]
    scratch = ws[n]
    F, tmp, XtI = scratch[0:6], scratch[6:12], scratch[54:90]
    for k in range(n):
        _body_frame(q, body_f, body_i, ws, k)
        Ic = ws[k, _IA:_PA]
        for i in range(36):
            Ic[i] = body_f[k, F_INERTIA + i]
    for k in range(n - 1, -1, -1):  # composite inertias: Ic_parent += X^T Ic X
        j0 = body_i[k, 0]
        if j0 >= 0:
            _add_congruence(ws[k, _X:_S], ws[k, _IA:_PA], ws[j0, _IA:_PA], XtI)
    for k in range(n):
        _matvec6(ws[k, _IA:_PA], ws[k, _S:_V], F)  # F = Ic_k S_k, a force in frame k
        S = ws[k, _S:_V]
        d = body_f[k, F_ARMATURE]
        for i in range(6):
            d += S[i] * F[i]
        M[k, k] = d
        j = k
        while body_i[j, 0] >= 0:
            X = ws[j, _X:_S]
            for i in range(6):  # F <- X_j^T F: the force in the parent's frame
                acc = 0.0
                for l in range(6):
                    acc += X[6 * l + i] * F[l]
                tmp[i] = acc
            for i in range(6):
                F[i] = tmp[i]
            j = body_i[j, 0]
            Sj = ws[j, _S:_V]
            acc = 0.0
            for i in range(6):
                acc += Sj[i] * F[i]
            M[j, k] = acc
            M[k, j] = acc
    return M


@njit
def frame_position(q, body_f, body_i, ee_f, ee_i, ws, out):
    """Task-space position of the end effector: out (m,) = (oM_body(q) * offset)[axes], with
    ee_f = offset (3,) in the joint frame of body ee_i[0], ee_i[1:] = axes."""
    R, p = ws[0, 0:9], ws[0, 9:12]
    x = ws[0, 12:15]
    y = ws[0, 15:18]
    for i in range(3):
        x[i] = ee_f[i]
    k = ee_i[0]
    while k >= 0:
        _placement(q, body_f, body_i, k, R, p)
        for i in range(3):
            y[i] = R[3 * i] * x[0] + R[3 * i + 1] * x[1] + R[3 * i + 2] * x[2] + p[i]
        for i in range(3):
            x[i] = y[i]
        k = body_i[k, 0]
    for i in range(ee_i.shape[0] - 1):
        out[i] = x[ee_i[1 + i]]
    return out


# ---------------------------------------------------------------------------------- wrapper
def _spatial_inertia(inertia: pin.Inertia) -> np.ndarray:
    """6x6 spatial inertia (lin, ang) about the joint origin: [[m I, -m [c]x], [m [c]x, Ic - m [c]x^2]]."""
    m, c, Ic = float(inertia.mass), np.array(inertia.lever), np.array(inertia.inertia)
    cx = pin.skew(c)
    out = np.zeros((6, 6))
    out[:3, :3] = m * np.eye(3)
    out[:3, 3:] = -m * cx
    out[3:, :3] = m * cx
    out[3:, 3:] = Ic - m * cx @ cx
    return out


class CompiledDynamics:
    """Kernel arrays of a :class:`~mfid.robots.Robot` (or its Pinocchio model) and checked calls.

    ``robot``: the :class:`~mfid.robots.Robot` (one degree of freedom per joint); ``check``: keyword-only,
    compare the kernels with Pinocchio once at construction.

    ``aba(q, qd, tau)`` (n,) and ``end_effector(q)`` (m,) take joint coordinates q (n,) (angles
    for continuous joints, as :class:`~mfid.robots.Robot` does).  ``args`` = (body_f, body_i,
    gravity, ws): the model arrays :func:`aba` takes after (q, qd, tau); ``ee`` = (ee_f, ee_i) of
    :func:`frame_position`.  Raises :class:`KernelUnsupported` for other joints or when the
    self-check against Pinocchio fails.
    """

    def __init__(self, robot, *, check: bool = True):
        model = robot.model
        nb = model.njoints - 1
        if nb != model.nv or nb != robot.n:
            raise KernelUnsupported(f"{robot.name}: compiled kernel needs one degree of freedom per joint "
                                    f"(nv = {model.nv}, joints = {nb})")
        body_f = np.zeros((nb, F_SIZE))
        body_i = np.zeros((nb, 2), dtype=np.int64)
        for k in range(nb):
            jm = model.joints[k + 1]
            kind = jm.shortname()
            if jm.idx_v != k:
                raise KernelUnsupported(f"{robot.name}: joint {k + 1} has velocity index {jm.idx_v}, expected {k}")
            axis = np.zeros(3)
            if kind in _REVOLUTE:
                axis[_REVOLUTE[kind]] = 1.0
            elif kind in _PRISMATIC:
                axis[_PRISMATIC[kind]] = 1.0
                body_i[k, 1] = 1
            elif kind in ("JointModelRevoluteUnaligned", "JointModelPrismaticUnaligned"):
                axis = np.array(jm.extract().axis, dtype=float)
                axis /= np.linalg.norm(axis)
                body_i[k, 1] = int(kind == "JointModelPrismaticUnaligned")
            else:
                raise KernelUnsupported(f"{robot.name}: joint {model.names[k + 1]!r} of type {kind} is not "
                                        "supported by the compiled kernel")
            body_i[k, 0] = model.parents[k + 1] - 1
            M = model.jointPlacements[k + 1]
            body_f[k, F_ROT:F_POS] = np.asarray(M.rotation).reshape(-1)
            body_f[k, F_POS:F_AXIS] = M.translation
            body_f[k, F_AXIS:F_INERTIA] = axis
            body_f[k, F_INERTIA:F_ARMATURE] = _spatial_inertia(model.inertias[k + 1]).reshape(-1)
            body_f[k, F_ARMATURE] = model.armature[k]
        self.n, self.m = nb, robot.m
        self.args = (body_f, body_i, np.array(model.gravity.linear, dtype=float), np.zeros((nb + 1, WS)))
        frame = model.frames[robot._ee_id]
        self.ee = (np.array(frame.placement.translation, dtype=float),
                   np.array([int(frame.parentJoint) - 1, *robot.task_axes], dtype=np.int64))
        if check:
            self._self_check(robot)

    def aba(self, q, qd, tau) -> np.ndarray:
        """Forward dynamics (n,) [rad/s^2] at q, qd (n,) under joint torques tau (n,) (a new array)."""
        return aba(np.asarray(q, float), np.asarray(qd, float), np.asarray(tau, float), *self.args, np.empty(self.n))

    def mass_matrix(self, q) -> np.ndarray:
        """Joint-space inertia M(q) (n, n) [kg m^2] at q (n,), armature included (a new array)."""
        return crba(np.asarray(q, float), self.args[0], self.args[1], self.args[3], np.zeros((self.n, self.n)))

    def end_effector(self, q) -> np.ndarray:
        """End-effector position on the task axes (m,) [m] at q (n,) (a new array)."""
        return frame_position(np.asarray(q, float), self.args[0], self.args[1], *self.ee, self.args[3],
                              np.empty(self.m))

    def _self_check(self, robot):
        rng = np.random.default_rng(12345)
        model, data = robot.model, robot.model.createData()
        for _ in range(3):
            q = rng.uniform(-np.pi, np.pi, self.n)
            qd = rng.uniform(-2.0, 2.0, self.n)
            tau = rng.uniform(-1.0, 1.0, self.n) * (1.0 + np.abs(robot.gravity(q)))
            cfg = robot.configuration(q)
            ref = pin.aba(model, data, cfg, qd, tau).copy()
            got = self.aba(q, qd, tau)
            err = np.max(np.abs(got - ref)) / (1.0 + np.max(np.abs(ref)))
            pin.framesForwardKinematics(model, data, cfg)
            x_ref = data.oMf[robot._ee_id].translation[list(robot.task_axes)]
            x_err = np.max(np.abs(self.end_effector(q) - x_ref)) / (1.0 + np.max(np.abs(x_ref)))
            if not (err <= _CHECK_TOL and x_err <= _CHECK_TOL):
                raise KernelUnsupported(f"{robot.name}: compiled kernel disagrees with Pinocchio (forward dynamics "
                                        f"{err:.1e}, end effector {x_err:.1e} relative): using Pinocchio")
