"""Named closed-loop scenarios (the seed paper's experiments and 3-D tasks) and controller factories.

A :class:`Scenario` is a frozen description: robot, duration, reference, gains, disturbance,
payload change, start posture.  It holds no plant and no ground truth; the harness
(:func:`mfid.collect.run_scenario`) builds the plant, computes the start posture from the
URDF kinematics, and passes the true robot explicitly to the model-based baselines only.

Scenarios (``SCENARIOS``):

``paper-a``  Table I: the 2 x 0.5 m, 1 kg planar arm (damping 3 N m s/rad, 18 N m limit),
    task-space tracking of the eq. 22 path (no disturbance), 10 s.  Table I lists two PID gain
    sets, P/I/D = 400/20/20 and 200/60/30; the issue text does not say whether they are two
    alternatives or the x and y axes, so ``gain_sets`` offers ``"A1"`` (400/20/20 on both
    axes, the default), ``"A2"`` (200/60/30 on both) and ``"axes"`` (x: 400/20/20,
    y: 200/60/30).
``paper-b``  eq. 22: ``x_des(t) = [0.05 + t/15, sin(t/10) - 0.9]`` [m], disturbance
    ``[0.5 sin 2t, 0.3 cos 3t]`` N m from t = 5 s, PID Kp = 70 N/m, Kd = 10 N s/m, Ki = 5, 10 s.
``paper-c``  Table II: joint space, ``q_des = [sin 0.5t, sin 0.8t]`` rad, Kp = 50, Kd = 10, 10 s,
    starting at rest at q_des(0).
``ur5-task``, ``panda-task``  3-D position tracking: a circle of radius 0.1 m in the world y-z
    plane through the start position, period 4 s (0.16 m/s), from a standard home posture at
    rest; a 1 kg payload is attached to the last link at half time.

Gain scheduling (eq. 5) uses alpha = 1, eps = 1 cm (1e-2 rad in joint space) throughout.  The
model-based baselines get ``ctc_gains`` (outer-loop Kp [1/s^2], Kd [1/s]; by default the same
numbers as the PID, as in the paper) and ``slotine`` settings.

Controller kinds (``CONTROLLER_KINDS``): ``"pid"`` (identity Jacobian, the paper's basic adaptive
PID), ``"pid-jac"`` (estimated Jacobian), ``"mfctc"``, ``"ctc"`` (analytic, true model),
``"adaptive"`` (Slotine-Li, true regressor).  :func:`make_controller` builds one.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from mfid.control.baselines import AnalyticCTC, SlotineLiAdaptive, basic_adaptive_pid, estimated_jacobian_pid
from mfid.control.jacobian import ControlError
from mfid.control.mfctc import ModelFreeCTC

__all__ = [
    "Scenario",
    "SCENARIOS",
    "CONTROLLER_KINDS",
    "get_scenario",
    "scenario_names",
    "make_controller",
    "paper_b_reference",
    "paper_b_disturbance",
    "paper_c_reference",
    "circle_reference",
]

CONTROLLER_KINDS = ("pid", "pid-jac", "mfctc", "ctc", "adaptive")


# ----------------------------------------------------------------------------- references
def paper_b_reference(t: float):
    """Eq. 22 at time t [s]: x_des = [0.05 + t/15, sin(t/10) - 0.9] [m], with velocity and acceleration (2,) each."""
    s, c = math.sin(0.1 * t), math.cos(0.1 * t)
    return (np.array([0.05 + t / 15.0, s - 0.9]), np.array([1.0 / 15.0, 0.1 * c]), np.array([0.0, -0.01 * s]))


def paper_b_disturbance(t: float, t_start: float = 5.0) -> np.ndarray:
    """Joint disturbance [0.5 sin 2t, 0.3 cos 3t] N m from t_start [s] on (zero before)."""
    if t < t_start:
        return np.zeros(2)
    return np.array([0.5 * math.sin(2.0 * t), 0.3 * math.cos(3.0 * t)])


def paper_c_reference(t: float):
    """Table II at time t [s]: q_des = [sin 0.5t, sin 0.8t] [rad], with velocity and acceleration (2,) each."""
    s1, c1, s2, c2 = math.sin(0.5 * t), math.cos(0.5 * t), math.sin(0.8 * t), math.cos(0.8 * t)
    return (np.array([s1, s2]), np.array([0.5 * c1, 0.8 * c2]), np.array([-0.25 * s1, -0.64 * s2]))


def circle_reference(center, radius: float = 0.1, period: float = 4.0, axes=(1, 2)) -> Callable:
    """Circle through ``center`` (m,) [m] in the plane of ``axes``: x = center + r [sin wt, 1 - cos wt].

    radius : r [m].  period : [s] (w = 2 pi / period).  axes : the two task axes of the plane.
    Returns the callable t [s] -> (x_des, xd_des, xdd_des), each (m,)."""
    center = np.asarray(center, dtype=float).copy()
    w = 2 * math.pi / period
    a, b = axes

    def reference(t: float):
        s, c = math.sin(w * t), math.cos(w * t)
        x, v, acc = center.copy(), np.zeros(center.size), np.zeros(center.size)
        x[a] += radius * s
        x[b] += radius * (1.0 - c)
        v[a], v[b] = radius * w * c, radius * w * s
        acc[a], acc[b] = -radius * w * w * s, radius * w * w * c
        return x, v, acc

    return reference


# ----------------------------------------------------------------------------- scenarios
@dataclass(frozen=True)
class Scenario:
    """One closed-loop experiment (module docstring).

    name : the key in ``SCENARIOS``.  robot : robot name.  description : one line for listings.
    space : "task" or "joint".  duration, dt : [s].
    reference : t -> (target, velocity, acceleration), or None for ``reference_factory``.
    reference_factory : x0 (m,) -> reference, for targets defined relative to the start position.
    kp, kd, ki : PID gains (scalars or per axis).  alpha, eps : eq. 5 gain scheduling.
    gain_sets : named alternative (kp, ki, kd) for ``make_controller(..., gains=NAME)``.
    q0 : start posture (n,) [rad] at rest, or None: solve IK for reference(0) from ``q_guess``.
    disturbance : t -> (n,) joint disturbance [N m] or None.  payload : (t_change [s], mass [kg]).
    torque_limit : [N m] (None: the URDF effort limits).  warmup : [s] excluded from the
    "after warm-up" RMSE.  null_kp, null_kd : posture gains of the PID/MF-CTC torque [N m/rad,
    N m s/rad] (redundant arms).  ctc_gains : (kp [1/s^2], kd [1/s]) for the analytic CTC;
    ctc_null : (kp, kd) of its null-space posture.  slotine : keyword arguments of
    :class:`~mfid.control.baselines.SlotineLiAdaptive`.  mfctc : extra keyword arguments of
    :class:`~mfid.control.mfctc.ModelFreeCTC` (e.g. ``learn_rows``: recorded with the scenario's settings
    in a collected log's metadata).  pid : extra keyword arguments of the PIDs.
    """

    name: str
    robot: str
    description: str
    space: str
    duration: float
    kp: object
    kd: object
    ki: object = 0.0
    dt: float = 1e-3
    reference: Callable | None = None
    reference_factory: Callable | None = None
    alpha: float = 1.0
    eps: float = 0.01
    gain_sets: dict = field(default_factory=dict)
    q0: tuple | None = None
    q_guess: tuple | None = None
    disturbance: Callable | None = None
    payload: tuple | None = None
    torque_limit: object = None
    warmup: float = 1.0
    null_kp: float = 0.0
    null_kd: float = 0.0
    ctc_gains: tuple | None = None
    ctc_null: tuple = (0.0, 0.0)
    slotine: dict = field(default_factory=dict)
    mfctc: dict = field(default_factory=dict)
    pid: dict = field(default_factory=dict)

    def make_reference(self, x0=None) -> Callable:
        """The reference callable; ``x0`` (start position, m) is needed for ``reference_factory``."""
        if self.reference is not None:
            return self.reference
        if x0 is None:
            raise ControlError(f"scenario {self.name}: its reference is relative to the start position: pass x0")
        return self.reference_factory(np.asarray(x0, dtype=float))

    def replace(self, **changes) -> "Scenario":
        """A copy with some fields changed (unknown names raise TypeError)."""
        return dataclasses.replace(self, **changes)

    def describe(self) -> dict:
        """JSON-able summary of the settings."""
        def plain(v):
            if isinstance(v, np.ndarray):
                return v.tolist()
            if isinstance(v, (tuple, list)):
                return [plain(x) for x in v]
            if isinstance(v, dict):
                return {k: plain(x) for k, x in v.items()}
            if callable(v):
                return getattr(v, "__name__", "callable")
            return v

        return {f.name: plain(getattr(self, f.name)) for f in dataclasses.fields(self)}


def _planar_task(name, description, kp, kd, ki, **kw) -> Scenario:
    return Scenario(name=name, robot="planar2", description=description, space="task", duration=10.0,
                    kp=kp, kd=kd, ki=ki, reference=paper_b_reference, q_guess=(-1.2, 0.8),
                    torque_limit=18.0, slotine=dict(lam=5.0, kd=5.0, gamma=5.0), **kw)


def _arm_circle(name, robot, label, home, *, null, slotine_kd) -> Scenario:
    """The redundant-arm task: a 0.1 m circle (:func:`circle_reference` about the start position) with
    a 1 kg payload from t = 5 s; per arm the home posture, the null-space gains and Slotine-Li's K_D."""
    return Scenario(
        name=name, robot=robot, description=f"{label}: 0.1 m circle in the y-z plane, 4 s period, 1 kg payload at t = 5 s",
        space="task", duration=10.0, kp=2000.0, kd=200.0, ki=500.0, q0=home,
        reference_factory=lambda x0: circle_reference(x0), payload=(5.0, 1.0),
        null_kp=null[0], null_kd=null[1], ctc_gains=(100.0, 20.0), ctc_null=(25.0, 10.0),
        slotine=dict(lam=10.0, kd=slotine_kd, gamma=1.0, null_kp=5.0),
    )


_UR5_HOME = (0.0, -1.2, 1.6, -1.97, -1.571, 0.0)
_PANDA_HOME = (0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785)

SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in [
        _planar_task(
            "paper-a", "Table I arm, eq. 22 path without disturbance; PID gain sets of Table I",
            400.0, 20.0, 20.0,
            gain_sets={"A1": (400.0, 20.0, 20.0), "A2": (200.0, 60.0, 30.0),
                       "axes": ((400.0, 200.0), (20.0, 60.0), (20.0, 30.0))},
        ),
        _planar_task(
            "paper-b", "eq. 22 path, disturbance [0.5 sin 2t, 0.3 cos 3t] N m from t = 5 s",
            70.0, 10.0, 5.0, disturbance=paper_b_disturbance,
        ),
        Scenario(
            name="paper-c", robot="planar2", description="Table II: joint space q_des = [sin 0.5t, sin 0.8t]",
            space="joint", duration=10.0, kp=50.0, kd=10.0, ki=0.0, reference=paper_c_reference, q0=(0.0, 0.0),
            torque_limit=18.0, slotine=dict(lam=5.0, kd=10.0, gamma=5.0),
        ),
        _arm_circle("ur5-task", "ur5", "UR5", _UR5_HOME, null=(50.0, 10.0), slotine_kd=20.0),
        _arm_circle("panda-task", "panda", "Panda", _PANDA_HOME, null=(20.0, 5.0), slotine_kd=10.0),
    ]
}


def scenario_names() -> list[str]:
    """Names accepted by :func:`get_scenario`."""
    return list(SCENARIOS)


def get_scenario(name, **changes) -> Scenario:
    """The named scenario (or a Scenario, returned as is), with optional field changes.

    name : a key of ``SCENARIOS`` or a Scenario.  changes : field name -> value (as ``Scenario.replace``).
    Raises ControlError for an unknown name; unknown field names raise TypeError.
    """
    if isinstance(name, Scenario):
        sc = name
    else:
        if name not in SCENARIOS:
            raise ControlError(f"unknown scenario {name!r}: expected one of {', '.join(SCENARIOS)}")
        sc = SCENARIOS[name]
    return sc.replace(**changes) if changes else sc


def _gains(scenario: Scenario, gains):
    if gains is None:
        return scenario.kp, scenario.ki, scenario.kd
    if isinstance(gains, str):
        if gains not in scenario.gain_sets:
            known = ", ".join(scenario.gain_sets) or "none"
            raise ControlError(f"scenario {scenario.name} has no gain set {gains!r} (gain sets: {known})")
        return scenario.gain_sets[gains]
    try:
        kp, ki, kd = gains
    except (TypeError, ValueError):
        raise ControlError(f"gains must be a gain-set name or (kp, ki, kd), got {gains!r}") from None
    return kp, ki, kd


def make_controller(kind: str, scenario, *, robot, reference=None, x0=None, seed: int = 0, gains=None,
                    torque_limit=None, truth=None, **options):
    """Build a controller of ``kind`` (``CONTROLLER_KINDS``) for ``scenario``.

    robot : the nominal Robot (its n, m and effort limits only, for the model-free kinds).
    truth : the Robot handed to the model-based kinds ("ctc", "adaptive"); default ``robot``.
    reference : override of the scenario reference (default ``scenario.make_reference(x0)``).
    x0 : start end-effector position (m,) [m] for references relative to it.  seed : seed of the
    model-free kinds' torque noise and perturbation phases (unused by "ctc" and "adaptive").
    gains : gain-set name or (kp, ki, kd).  torque_limit : default the scenario's, else the URDF's.
    options : extra keyword arguments for the controller class (after the scenario's ``pid`` and, for
    "mfctc", ``mfctc`` ones: e.g. ``learn_rows=r`` for the model-free CTC).
    Raises ControlError for an unknown kind or a bad combination (identity Jacobian with m != n).
    """
    sc = get_scenario(scenario)
    if kind not in CONTROLLER_KINDS:
        raise ControlError(f"unknown controller {kind!r}: expected one of {', '.join(CONTROLLER_KINDS)}")
    ref = reference if reference is not None else sc.make_reference(x0)
    if torque_limit is None:
        torque_limit = sc.torque_limit if sc.torque_limit is not None else robot.effort_limit
    kp, ki, kd = _gains(sc, gains)
    n, m = robot.n, (robot.m if sc.space == "task" else robot.n)
    if kind in ("pid", "pid-jac", "mfctc"):
        common = dict(dt=sc.dt, n=n, m=m, space=sc.space, alpha=sc.alpha, eps=sc.eps, torque_limit=torque_limit,
                      null_kp=sc.null_kp, null_kd=sc.null_kd, seed=seed)
        common.update(sc.pid)
        if kind == "mfctc":
            common.update(sc.mfctc)
        common.update(options)
        if kind == "pid":
            if sc.space == "task" and m != n:
                raise ControlError(f"controller 'pid' (identity Jacobian) needs as many joints as task axes; "
                                   f"{robot.name} has n = {n}, m = {m}: use 'pid-jac'")
            return basic_adaptive_pid(ref, kp, kd, ki, **common)
        if kind == "pid-jac":
            return estimated_jacobian_pid(ref, kp, kd, ki, **common)
        return ModelFreeCTC(ref, kp, kd, ki, **common)
    truth = robot if truth is None else truth
    if kind == "ctc":
        ckp, ckd = sc.ctc_gains if sc.ctc_gains is not None else (kp, kd)
        opts = dict(dt=sc.dt, space=sc.space, torque_limit=torque_limit, null_kp=sc.ctc_null[0],
                    null_kd=sc.ctc_null[1])
        opts.update(options)
        return AnalyticCTC(truth, ref, ckp, ckd, **opts)
    opts = dict(dt=sc.dt, space=sc.space, torque_limit=torque_limit)
    opts.update(sc.slotine)
    opts.update(options)
    return SlotineLiAdaptive(truth, ref, **opts)
