"""Harness side of the ``excite-task`` family (:mod:`mfid.control.excite_task`): the exciting task-space
reference of an arm, built from its kinematics (controllers never see them), its check, and the scenario.

**Joint-path design.**  A task-space multi-sine covers little joint range: a Cartesian excursion of
0.2-0.35 m moves a shoulder by a fraction of a radian, and an identifier that learned from it
extrapolates on any other motion.  The family therefore designs the motion in joint space, where the
limits are, and hands the controller its image in task space::

    q_ref(t) = q_0 + s(t) sum_k B_kj sin(2 pi k f_0 t + psi_kj)          (a joint MultiSine, (n,))
    x_des(t) = FK(q_ref(t)),   xd_des = J(q_ref) qd_ref,   xdd_des = J(q_ref) qdd_ref + Jdot(q_ref, qd_ref) qd_ref

(Pinocchio's frame placement, velocity and classical acceleration of the end-effector frame).  The
per-joint radius ``r_j = sum_k |B_kj|`` is chosen from the joint limits and velocity limits
(:func:`joint_radii`): ``r_j = min(radius, room_j, v_j / rate)`` with ``room_j`` the distance from
``q_0j`` to the limits shrunk by ``margin`` of their range, ``v_j = min(velocity limit, max_velocity)``
and ``rate = 2 pi f_0 K / sum_k (1/k)`` (the velocity bound of a unit-radius multi-sine with weights
1/k).  Redundant arms (n > m) get ``q_ref(t)`` as their null-space posture target, so the whole joint
path is excited, not only the task's three directions.  :func:`check_joint_path` checks the path every
``check_dt`` seconds: inside the joint limits and the position Jacobian's smallest singular value above
``min_singular``; amplitudes are shrunk by 0.8 until it passes.

:func:`register_excite_task` adds ``<robot>-excite-task`` for planar2, ur5 and panda to
:data:`mfid.control.scenarios.SCENARIOS`; :func:`resolve_scenario` turns the family name
``"excite-task"`` into the scenario for any robot.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from mfid.control.excite_task import FAMILY, MFCTC_OPTIONS, PID_OPTIONS, SETTINGS, ExciteTaskScenario, MultiSine, \
    family_name
from mfid.control.scenarios import SCENARIOS, get_scenario
from mfid.errors import ControlError
from mfid.robots import Robot, load_robot

__all__ = ["JointPathReference", "check_joint_path", "joint_radii", "excite_task_scenario", "register_excite_task",
           "resolve_scenario"]


class JointPathReference:
    """Task-space reference ``t -> (x_des, xd_des, xdd_des)`` (each (m,) [m, m/s, m/s^2], or (N, m) for
    an (N,) array of times): the end-effector path of the joint MultiSine ``joints`` (module docstring).

    robot : the arm whose kinematics map the joint path (the harness's, not the controller's).
    joints : a :class:`~mfid.control.excite_task.MultiSine` in joint space (centre (n,) [rad]).
    """

    vectorized = True

    def __init__(self, robot: Robot, joints: MultiSine):
        self.robot, self.joints = robot, joints

    def __call__(self, t):
        q, qd, qdd = self.joints(t)
        single = np.ndim(t) == 0
        q, qd, qdd = np.atleast_2d(q), np.atleast_2d(qd), np.atleast_2d(qdd)
        rob = self.robot
        model, data, axes = rob.model, rob.model.createData(), list(rob.task_axes)
        fid, frame = rob._ee_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED  # the end-effector frame of Robot.end_effector
        out = np.empty((3, q.shape[0], rob.m))
        for i in range(q.shape[0]):
            pin.forwardKinematics(model, data, rob.configuration(q[i]), qd[i], qdd[i])
            pin.updateFramePlacement(model, data, fid)
            out[0, i] = data.oMf[fid].translation[axes]
            out[1, i] = pin.getFrameVelocity(model, data, fid, frame).linear[axes]
            out[2, i] = pin.getFrameClassicalAcceleration(model, data, fid, frame).linear[axes]
        return (out[0, 0], out[1, 0], out[2, 0]) if single else (out[0], out[1], out[2])

    def scaled(self, factor: float) -> "JointPathReference":
        """The path of the joint multi-sine with its amplitudes times ``factor``."""
        return JointPathReference(self.robot, self.joints.scaled(factor))

    def to_dict(self) -> dict:
        """JSON-able description: the joint multi-sine and the mapping."""
        return {"kind": "joint-path", "mapping": "end-effector position of the joint multi-sine (forward kinematics)",
                "joints": self.joints.to_dict(), "joint_radii_rad": self.joints.radii.tolist(),
                "joint_rate_bounds_rad_s": self.joints.rate_bounds.tolist()}


def joint_radii(robot, q0, radius, max_velocity: float, *, harmonics: int, f_base: float,
                margin: float = 0.05) -> np.ndarray:
    """Per-joint excursion radius (n,) [rad] of the joint multi-sine (module docstring):
    ``min(radius, room_j, v_j / rate)``.

    robot : the arm (limits).  q0 (n,) [rad] : the centre.  radius : cap [rad] (scalar or (n,)).
    max_velocity : cap on the URDF velocity limits [rad/s].  harmonics, f_base [Hz] : the multi-sine.
    margin : fraction of each joint's range kept free at both ends.
    Raises ControlError when q0 is outside the limits shrunk by the margin."""
    lo, hi = np.asarray(robot.lower, float), np.asarray(robot.upper, float)
    span = np.where(np.isfinite(hi - lo), hi - lo, 0.0)
    room = np.minimum(q0 - (lo + margin * span), (hi - margin * span) - q0)
    if np.any(room <= 0):
        j = int(np.flatnonzero(room <= 0)[0])
        raise ControlError(f"excite-task for {robot.name}: the centre posture q0 has joint {j + 1} at "
                           f"{q0[j]:.3g} rad, outside its limits [{lo[j]:.3g}, {hi[j]:.3g}] shrunk by {margin} of the "
                           "range: pass another q0")
    w = 1.0 / np.arange(1, harmonics + 1)
    rate = 2 * math.pi * f_base * np.sum(np.arange(1, harmonics + 1) * w) / w.sum()
    vel = np.minimum(np.asarray(robot.velocity_limit, float), max_velocity)
    return np.minimum(np.minimum(np.broadcast_to(np.asarray(radius, float), q0.shape), room), vel / rate)


def check_joint_path(robot, joints: MultiSine, duration: float, *, check_dt: float = 0.02,
                     min_singular: float = 0.02) -> dict:
    """Check the joint path ``joints`` every ``check_dt`` [s] over ``duration`` [s]: inside the joint
    limits and the position Jacobian's smallest singular value above ``min_singular`` [m/rad].
    robot : the arm (limits, end effector, Jacobian).

    Returns {"ok", "reason" (None when ok), "q_min", "q_max" (n,) [rad], "x_min", "x_max" (m,) [m],
    "qd_max" (n,) [rad/s], "min_singular", "samples", "check_dt"}."""
    lo, hi = np.asarray(robot.lower, float), np.asarray(robot.upper, float)
    ts = np.arange(0.0, duration + 1e-12, check_dt)
    q, qd, _ = joints(ts)
    x = robot.end_effector(q)
    smin = float(np.linalg.svd(robot.jacobian(q), compute_uv=False).min())
    out = {"q_min": q.min(axis=0).tolist(), "q_max": q.max(axis=0).tolist(), "x_min": x.min(axis=0).tolist(),
           "x_max": x.max(axis=0).tolist(), "qd_max": np.abs(qd).max(axis=0).tolist(), "min_singular": smin,
           "samples": int(ts.size), "check_dt": check_dt}
    bad = np.flatnonzero((q.min(axis=0) < lo) | (q.max(axis=0) > hi))
    if bad.size:
        return {**out, "ok": False, "reason": f"joint {int(bad[0]) + 1} leaves its limits"}
    if smin < min_singular:
        return {**out, "ok": False, "reason": f"near a singularity (sigma_min {smin:.3g} < {min_singular})"}
    return {**out, "ok": True, "reason": None}


def excite_task_scenario(robot, *, duration: float = 30.0, seed: int = 0, radius=None, max_velocity=None,
                         harmonics: int = 5, f_base: float = 0.1, q0=None, gains=None, null_gains=None,
                         disturbance=None, payload=None, shrink_tries: int = 8, margin: float = 0.05,
                         controller_options: dict | None = None) -> ExciteTaskScenario:
    """The ``excite-task`` scenario for ``robot`` (a :class:`~mfid.robots.Robot`; module docstring).

    duration [s]; seed : phases of the joint multi-sine; radius [rad] : cap on each joint's excursion
    (default per robot, else 1.0); max_velocity [rad/s] : cap on the URDF velocity limits (default per
    robot, else 2.0); harmonics, f_base [Hz] : the multi-sine; q0 (n,) [rad] : centre and start posture
    at rest (default per robot, else mid-range); gains (kp, kd, ki) and null_gains (kp, kd): default per
    robot, else the UR5's; disturbance (t -> (n,) [N m]) and payload ((t_change [s], mass [kg])): none
    unless given; margin : fraction of each joint range kept free; controller_options : keyword
    arguments of the estimated-Jacobian controllers on top of ``PID_OPTIONS`` / ``MFCTC_OPTIONS``.
    Raises ControlError when q0 is outside the limits or no amplitude down to 0.8^shrink_tries x the
    first passes :func:`check_joint_path`.
    """
    cfg = SETTINGS.get(robot.reload_name, SETTINGS["ur5"] if robot.n > robot.m else SETTINGS["planar2"])
    known = robot.reload_name in SETTINGS
    if q0 is None:
        if known:
            q0 = cfg["q0"]
        else:
            lo, hi = np.clip(robot.lower, -np.pi, np.pi), np.clip(robot.upper, -np.pi, np.pi)
            q0 = 0.5 * (lo + hi)
    q0 = np.asarray(q0, dtype=float)
    if q0.shape != (robot.n,):
        raise ControlError(f"excite-task: q0 must have shape ({robot.n},), got {q0.shape}")
    r = radius if radius is not None else (cfg["radius"] if known else 1.0)
    vmax = float(max_velocity if max_velocity is not None else (cfg["max_velocity"] if known else 2.0))
    radii = joint_radii(robot, q0, r, vmax, harmonics=harmonics, f_base=f_base, margin=margin)
    joints = MultiSine.random(q0, radii, harmonics=harmonics, f_base=f_base, rng=np.random.default_rng(seed))
    report = {}
    for _ in range(shrink_tries + 1):
        report = check_joint_path(robot, joints, duration)
        if report["ok"]:
            break
        joints = joints.scaled(0.8)
    else:
        raise ControlError(f"excite-task for {robot.name}: no joint path down to {joints.radius:.3g} rad stays inside "
                           f"the joint limits away from singularities ({report['reason']}): pass a smaller radius "
                           "or another q0")
    redundant = robot.n > robot.m
    kp, kd, ki = gains if gains is not None else cfg["gains"]
    nkp, nkd = null_gains if null_gains is not None else (cfg["null"] if redundant else (0.0, 0.0))
    ext = np.subtract(report["x_max"], report["x_min"])
    text = (f"{robot.name}: task reference = end-effector path of a band-limited joint multi-sine ({harmonics} "
            f"harmonics of {f_base:g} Hz, joint radii {np.round(joints.radii, 2).tolist()} rad inside the limits, "
            f"|qd| <= {np.round(joints.rate_bounds.max(), 2)} rad/s, ramped in over {joints.ramp:g} s; task extent "
            f"{np.round(ext, 2).tolist()} m)"
            + (", the same joint path as null-space posture target" if redundant else "")
            + (", disturbance " + getattr(disturbance, "__name__", "callable") if disturbance is not None
               else ", no disturbance")
            + (f", payload {payload[1]:g} kg at t = {payload[0]:g} s" if payload is not None else ", no payload change"))
    return ExciteTaskScenario(
        name=family_name(robot.reload_name), robot=robot.reload_name, description=text,
        space="task", duration=float(duration), kp=kp, kd=kd, ki=ki, reference=JointPathReference(robot, joints),
        q0=tuple(q0.tolist()), disturbance=disturbance, payload=payload,
        torque_limit=cfg.get("torque_limit") if known else None, null_kp=nkp, null_kd=nkd,
        posture=joints if redundant else None, check=report, pid={**PID_OPTIONS, **(controller_options or {})},
        mfctc=dict(MFCTC_OPTIONS))


def register_excite_task(robots=("planar2", "ur5", "panda"), **options) -> list[str]:
    """Add ``<robot>-excite-task`` to :data:`~mfid.control.scenarios.SCENARIOS` for each robot name
    (keyword arguments of :func:`excite_task_scenario`); returns the names added.

    ``robots``: catalogue names or URDF paths; ``options``: passed to :func:`excite_task_scenario` for each
    (e.g. ``duration``, ``seed``). Raises ControlError when a robot's reference fails the workspace check."""
    names = []
    for name in robots:
        sc = excite_task_scenario(load_robot(name), **options)
        SCENARIOS[sc.name] = sc
        names.append(sc.name)
    return names


def resolve_scenario(scenario, robot=None, **changes):
    """``scenario`` as a Scenario: the family name ``"excite-task"`` (or ``"<robot>-excite-task"``) builds
    :func:`excite_task_scenario` for ``robot`` (name, URDF path or Robot; keyword ``duration``/``seed`` go
    to it), any other name or Scenario goes through :func:`~mfid.control.scenarios.get_scenario`
    (``changes`` applied).  Raises ControlError for an unknown name, or "excite-task" without a robot."""
    if isinstance(scenario, str) and scenario.endswith(FAMILY) and scenario not in SCENARIOS:
        named = scenario[: -len(FAMILY) - 1] if scenario != FAMILY else None
        robot = robot if named is None else named
        if robot is None:
            raise ControlError(f"scenario {FAMILY} is a family: name the robot")
        rob = robot if isinstance(robot, Robot) else load_robot(robot)
        return excite_task_scenario(rob, **changes)
    return get_scenario(scenario, **changes)
