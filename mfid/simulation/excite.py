"""Harness side of the ``excite-task`` family (:mod:`mfid.control.excite_task`): the workspace check
and the scenario for an arm, which use the robot's kinematics (controllers never see them).

The workspace check solves inverse kinematics along the reference on a fine grid (warm-started,
every ``check_dt`` seconds) and requires every solution within the joint limits shrunk by ``margin``
of their range and the position Jacobian's smallest singular value above ``min_singular``; the
reference radius is shrunk by 0.8 until it passes.  :func:`register_excite_task` adds
``<robot>-excite-task`` for planar2, ur5 and panda to :data:`mfid.control.scenarios.SCENARIOS`;
:func:`resolve_scenario` turns the family name ``"excite-task"`` into the scenario for any robot.
"""

from __future__ import annotations

import numpy as np

from mfid.control.excite_task import FAMILY, SETTINGS, ExciteTaskScenario, MultiSine, family_name
from mfid.control.scenarios import SCENARIOS, get_scenario
from mfid.errors import ControlError
from mfid.robots import Robot, load_robot
from mfid.simulation.kinematics import inverse_kinematics

__all__ = ["check_reference", "excite_task_scenario", "register_excite_task", "resolve_scenario"]


def check_reference(robot, reference: MultiSine, q0, duration: float, *, check_dt: float = 0.02,
                    margin: float = 0.05, min_singular: float = 0.02) -> dict:
    """Inverse kinematics along ``reference`` every ``check_dt`` [s] over ``duration``, warm-started from
    ``q0`` (n,) [rad] on ``robot`` (a :class:`~mfid.robots.Robot`; its limits and position Jacobian are
    used).  Returns {"ok", "reason", "q_min", "q_max" (n,), "min_singular", "samples"}:
    ok when every solution is inside the joint limits shrunk by ``margin`` x range and the smallest
    singular value of the position Jacobian stays above ``min_singular`` [m/rad]."""
    lo, hi = np.asarray(robot.lower, float), np.asarray(robot.upper, float)
    span = hi - lo
    lo_m, hi_m = lo + margin * span, hi - margin * span
    ts = np.arange(0.0, duration + 1e-12, check_dt)
    xs = reference(ts)[0]
    q = np.asarray(q0, dtype=float)
    qs, smin = np.empty((ts.size, robot.n)), np.inf
    for i, x in enumerate(xs):
        try:
            q = inverse_kinematics(robot, x, q, tol=1e-8, max_iter=50)
        except ControlError:
            return {"ok": False, "reason": f"unreachable at t = {ts[i]:.2f} s", "samples": i}
        qs[i] = q
        smin = min(smin, float(np.linalg.svd(robot.jacobian(q), compute_uv=False).min()))
    out = {"q_min": qs.min(axis=0).tolist(), "q_max": qs.max(axis=0).tolist(), "min_singular": smin,
           "samples": int(ts.size), "check_dt": check_dt, "margin": margin}
    bad = np.flatnonzero((qs.min(axis=0) < lo_m) | (qs.max(axis=0) > hi_m))
    if bad.size:
        return {**out, "ok": False, "reason": f"joint {int(bad[0]) + 1} leaves its limits (margin {margin})"}
    if smin < min_singular:
        return {**out, "ok": False, "reason": f"near a singularity (sigma_min {smin:.3g} < {min_singular})"}
    return {**out, "ok": True, "reason": None}


def excite_task_scenario(robot, *, duration: float = 30.0, seed: int = 0, radius: float | None = None,
                         null_radius: float | None = None, harmonics: int = 5, f_base: float = 0.1,
                         q0=None, gains=None, null_gains=None, disturbance=None, payload=None,
                         shrink_tries: int = 8) -> ExciteTaskScenario:
    """The ``excite-task`` scenario for ``robot`` (a :class:`~mfid.robots.Robot`; module docstring).

    harmonics : K, the number of harmonics; f_base : f_0 [Hz], the base frequency.
    duration [s]; seed : phases of the reference and posture; radius [m] / null_radius [rad] : the
    excursion bounds (default per robot, else 0.1 m and 0.3 rad); q0 (n,) [rad] : start posture at rest
    (default per robot, else mid-range); gains (kp, kd, ki) and null_gains (kp, kd): default per robot,
    else the UR5's; disturbance (t -> (n,) [N m]) and payload ((t_change [s], mass [kg])): none unless
    given.  Raises ControlError when no radius down to 0.8^shrink_tries x the first passes the check.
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
    r = float(radius if radius is not None else (cfg["radius"] if known else 0.1))
    rn = float(null_radius if null_radius is not None else (cfg["null_radius"] if known else 0.3))
    rng_ref, rng_null = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(2))
    ref = MultiSine.random(robot.end_effector(q0), r, harmonics=harmonics, f_base=f_base, rng=rng_ref)
    redundant = robot.n > robot.m
    posture = MultiSine.random(q0, rn, harmonics=harmonics, f_base=f_base, rng=rng_null) if redundant and rn > 0 \
        else None
    report = {}
    for _ in range(shrink_tries + 1):
        report = check_reference(robot, ref, q0, duration)
        if report["ok"]:
            break
        ref = ref.scaled(0.8)
    else:
        raise ControlError(f"excite-task for {robot.name}: no reference radius down to {ref.radius:.3g} m stays "
                           f"inside the workspace and joint limits ({report['reason']}): pass a smaller radius "
                           "or another q0")
    kp, kd, ki = gains if gains is not None else cfg["gains"]
    nkp, nkd = null_gains if null_gains is not None else (cfg["null"] if redundant else (0.0, 0.0))
    text = (f"{robot.name}: band-limited multi-sine task reference ({harmonics} harmonics of {f_base:g} Hz, "
            f"radius {ref.radius:.3g} m, ramped in over {ref.ramp:g} s)"
            + (f", null-space posture multi-sine of radius {rn:g} rad" if posture is not None else "")
            + (", disturbance " + getattr(disturbance, "__name__", "callable") if disturbance is not None
               else ", no disturbance")
            + (f", payload {payload[1]:g} kg at t = {payload[0]:g} s" if payload is not None else ", no payload change"))
    return ExciteTaskScenario(
        name=family_name(robot.reload_name), robot=robot.reload_name, description=text,
        space="task", duration=float(duration), kp=kp, kd=kd, ki=ki, reference=ref, q0=tuple(q0.tolist()),
        disturbance=disturbance, payload=payload, torque_limit=cfg.get("torque_limit") if known else None,
        null_kp=nkp, null_kd=nkd, posture=posture, check=report)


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
    """``scenario`` as a Scenario: the family name ``"excite-task"`` (or ``"<robot>-excite-task"``) builds :func:`excite_task_scenario`
    for ``robot`` (name, URDF path or Robot; keyword ``duration``/``seed`` go to it), any other name or
    Scenario goes through :func:`~mfid.control.scenarios.get_scenario` (``changes`` applied).
    Raises ControlError for an unknown name, or "excite-task" without a robot."""
    if isinstance(scenario, str) and scenario.endswith(FAMILY) and scenario not in SCENARIOS:
        named = scenario[: -len(FAMILY) - 1] if scenario != FAMILY else None
        robot = robot if named is None else named
        if robot is None:
            raise ControlError(f"scenario {FAMILY} is a family: name the robot")
        rob = robot if isinstance(robot, Robot) else load_robot(robot)
        return excite_task_scenario(rob, **changes)
    return get_scenario(scenario, **changes)
