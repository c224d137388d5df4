"""Kinematics on the URDF for the harness (it uses the robot model, which controllers never see): inverse
kinematics for the start posture of task-space scenarios, and the end-effector position and Jacobian of a
whole logged run at once (ground-truth post-processing)."""

from __future__ import annotations

import numpy as np

from mfid.errors import ControlError
from mfid.robots import Robot
from mfid.robots.kernel import F_AXIS, F_INERTIA, F_POS, F_ROT, CompiledDynamics, KernelUnsupported

__all__ = ["inverse_kinematics", "end_effector_jacobians"]


def end_effector_jacobians(robot: Robot, q) -> tuple[np.ndarray, np.ndarray]:
    """End-effector positions x (N, m) [m] and position Jacobians J = dx/dq (N, m, n) [m/rad] of ``robot`` at
    every row of q (N, n) [rad], vectorised over the rows: ``robot.end_effector(q)`` and ``robot.jacobian(q)`` (Pinocchio,
    LOCAL_WORLD_ALIGNED) to round-off.

    World placement of body k with parent p: R_k = R_p R0_k E_k(q_k), o_k = o_p + R_p t0_k (plus z_k q_k for a
    prismatic joint), with E_k the rotation about the joint axis a_k by q_k (Rodrigues) and z_k = R_p R0_k a_k the
    axis in the world; column k of J is z_k x (x - o_k) for a revolute and z_k for a prismatic joint on the
    end effector's chain, 0 elsewhere.  Models the compiled kernel does not read
    (:class:`~mfid.robots.kernel.KernelUnsupported`) are evaluated row by row with Pinocchio.

    Raises RobotError for q of the wrong shape.
    """
    (q,), _ = robot._states(q)
    try:
        kernel = CompiledDynamics(robot, check=False)
    except KernelUnsupported:
        return robot.end_effector(q).reshape(-1, robot.m), robot.jacobian(q).reshape(-1, robot.m, robot.n)
    body_f, body_i = kernel.args[0], kernel.args[1]
    offset, (ee_body, *axes) = kernel.ee
    N, n = q.shape
    rot = np.empty((n, N, 3, 3))
    origin, axis, pos = np.empty((n, N, 3)), np.empty((n, N, 3)), np.empty((n, N, 3))

    def times(R, M):  # R (N, 3, 3) times a constant M (3, 3) or (3,), as one matrix product (no per-row BLAS call)
        return (R.reshape(3 * N, 3) @ M).reshape(N, 3, *M.shape[1:])

    for k in range(n):
        b, parent = body_f[k], body_i[k, 0]
        R0, t0, a = b[F_ROT:F_POS].reshape(3, 3), b[F_POS:F_AXIS], b[F_AXIS:F_INERTIA]
        Rp0 = np.broadcast_to(R0, (N, 3, 3)) if parent < 0 else times(rot[parent], R0)
        origin[k] = t0 if parent < 0 else pos[parent] + times(rot[parent], t0)
        axis[k] = times(Rp0, a)
        if body_i[k, 1]:  # prismatic: the frame translates along the axis
            rot[k] = Rp0
            pos[k] = origin[k] + axis[k] * q[:, k, None]
            continue
        # R_p R0 E = c R_p R0 + (1 - c) z a^T + s R_p R0 [a]x
        c, s = np.cos(q[:, k])[:, None, None], np.sin(q[:, k])[:, None, None]
        skew = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
        rot[k] = c * Rp0 + (1.0 - c) * axis[k][:, :, None] * a + s * times(np.ascontiguousarray(Rp0), skew)
        pos[k] = origin[k]
    x = pos[ee_body] + times(rot[ee_body], offset)
    J = np.zeros((N, 3, n))
    k = ee_body
    while k >= 0:
        J[:, :, k] = axis[k] if body_i[k, 1] else np.cross(axis[k], x - origin[k])
        k = body_i[k, 0]
    return x[:, axes], J[:, axes, :]


def inverse_kinematics(robot: Robot, x_target, q_guess=None, *, tol: float = 1e-10, max_iter: int = 200) -> np.ndarray:
    """Joint position (n,) [rad] with ``robot.end_effector(q) = x_target`` by damped Newton steps
    q <- q + J^T (J J^T + 1e-8 I)^-1 (x_target - x(q)).

    Parameters
    ----------
    robot : the arm (its URDF kinematics).
    x_target : end-effector position (m,) [m].
    q_guess : start (n,) [rad] (default zeros).
    tol : position tolerance [m].
    max_iter : Newton steps at most.

    Raises ControlError for wrong shapes, or if the target is not reached within ``tol``.
    """
    x_target = np.asarray(x_target, dtype=float)
    q = np.zeros(robot.n) if q_guess is None else np.array(q_guess, dtype=float)
    if x_target.shape != (robot.m,) or q.shape != (robot.n,):
        raise ControlError(f"inverse_kinematics: target must be ({robot.m},) and q_guess ({robot.n},), "
                           f"got {x_target.shape} and {q.shape}")
    err = np.inf
    for _ in range(max_iter):
        e = x_target - robot.end_effector(q)
        err = float(np.linalg.norm(e))
        if err < tol:
            return q
        J = robot.jacobian(q)
        q = q + J.T @ np.linalg.solve(J @ J.T + 1e-8 * np.eye(robot.m), e)
    raise ControlError(f"inverse_kinematics: {robot.name} cannot reach {x_target.tolist()} from {q_guess} "
                       f"(remaining error {err:.3g} m): the target is outside the workspace or q_guess is poor")
