"""Inverse kinematics on the URDF, for the start posture of task-space scenarios (harness side: it uses
the robot model, which controllers never see)."""

from __future__ import annotations

import numpy as np

from mfid.errors import ControlError
from mfid.robots import Robot

__all__ = ["inverse_kinematics"]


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
