"""The ``excite-task`` scenario family: exciting task-space references for the model-free controller.

Identification data from MF-CTC (issue 13): the controller tracks a task-space reference, ramped in
from rest, that is the end-effector path of a band-limited joint multi-sine kept inside the joint
limits (the harness builds it from the arm's kinematics: :mod:`mfid.simulation.excite`); redundant arms
(n > m) also get the joint multi-sine itself as their null-space posture target (the posture term
``N^T (Kp_null (q_null(t) - q) - Kd_null qd)`` of the task PID, with a time-varying ``q_null``).  No
disturbance and no payload change unless asked.

Multi-sine (per axis a, harmonics k = 1..K of the base frequency f_0)::

    y_a(t) = c_a + s(t) sum_k A_ka sin(2 pi k f_0 t + phi_ka)
    s(t)   = 10 u^3 - 15 u^4 + 6 u^5,  u = min(t / T_ramp, 1)     (rest at t = 0)

with amplitudes ``A_ka = r_a w_k / sum_k w_k``, ``w_k = 1 / k`` (so |y_a - c_a| <= r_a).

This module holds what the controller sees (the multi-sine, the gains per robot and the estimator
settings for noisy measurements: ``PID_OPTIONS``, ``MFCTC_OPTIONS``); the harness side, which uses the
robot's kinematics (the joint path's image in task space, its check, building and registering the
scenario for an arm), is :mod:`mfid.simulation.excite`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, ClassVar

import numpy as np

from mfid.control.jacobian import ControlError
from mfid.control.scenarios import SCENARIOS, Scenario

__all__ = [
    "FAMILY",
    "MultiSine",
    "ExciteTaskScenario",
    "SETTINGS",
    "PID_OPTIONS",
    "MFCTC_OPTIONS",
    "family_name",
]

#: the family's name (``collect --scenario excite-task`` resolves it per robot)
FAMILY = "excite-task"

#: per-robot settings (read by :func:`mfid.simulation.excite.excite_task_scenario`): centre and start posture q0
#: [rad], cap on each joint's excursion radius [rad], cap on the joint speed [rad/s], (kp, kd, ki) of the task
#: PID, null-space (kp, kd) [N m/rad, N m s/rad], torque limit [N m] (None: the URDF's)
SETTINGS = {
    "planar2": dict(q0=(-0.9, 1.6), radius=(1.6, 1.3), max_velocity=2.0, gains=(400.0, 40.0, 20.0), null=(0.0, 0.0),
                    torque_limit=18.0),
    # radii up to 1.8 rad at up to 2.5 rad/s: the joint range the kinematics-free basis needs to generalise to a
    # joint-PID excitation log (validation/mfctc_identification.py)
    "ur5": dict(q0=SCENARIOS["ur5-task"].q0, radius=1.8, max_velocity=2.5, gains=(2000.0, 200.0, 500.0),
                null=(50.0, 10.0)),
    # centred in the joint ranges (the home posture has joints 2 and 4 near their limits)
    "panda": dict(q0=(0.0, 0.0, 0.0, -1.57, 0.0, 1.87, 0.785), radius=1.5, max_velocity=2.0,
                  gains=(2000.0, 200.0, 500.0), null=(20.0, 5.0)),
}
#: Jacobian estimator of the estimated-Jacobian controllers ("pid-jac", "mfctc") on this family, for
#: measurement noise: pairs ``lag`` steps apart (signal x lag at the same noise), a window of 64 pairs, a
#: Tikhonov weight matching the noise (:class:`~mfid.control.jacobian.WindowedJacobianEstimator`)
PID_OPTIONS = {"jacobian_options": {"lag": 10, "window": 64, "mu": 1e-7}}
#: MF-CTC's regression signals low-passed at 50 Hz (as ``mfid.simulation.NOISY_MFCTC_OPTIONS``)
MFCTC_OPTIONS = {"regression_cutoff_hz": 50.0}


def _ramp(t, T: float):
    """Quintic smoothstep s(t) and its first two time derivatives (arrays shaped like t)."""
    u = np.clip(np.asarray(t, dtype=float) / T, 0.0, 1.0)
    inside = (u > 0) & (u < 1)
    s = u**3 * (10 - 15 * u + 6 * u**2)
    ds = np.where(inside, 30 * u**2 * (1 - u) ** 2 / T, 0.0)
    dds = np.where(inside, 60 * u * (1 - u) * (1 - 2 * u) / T**2, 0.0)
    return s, ds, dds


@dataclass(frozen=True)
class MultiSine:
    """Ramped multi-sine ``y(t) = centre + s(t) sum_k A_k sin(2 pi k f_0 t + phi_k)`` (module docstring).

    centre : (m,).  amplitudes, phases : (K, m) [unit of y, rad].  f_base : f_0 [Hz].  ramp : T_ramp [s].
    Calling it with a time t [s] (scalar or (N,)) returns (y, dy/dt, d2y/dt2), each (m,) or (N, m).
    """

    centre: tuple
    amplitudes: tuple
    phases: tuple
    f_base: float
    ramp: float = 1.0
    #: calls with an array of times are vectorised (the harness tabulates it on the control grid once)
    vectorized: ClassVar[bool] = True

    @classmethod
    def random(cls, centre, radius: float, *, harmonics: int = 5, f_base: float = 0.1, ramp: float = 1.0,
               rng=None) -> "MultiSine":
        """Amplitudes ``radius_a w_k / sum w``, ``w_k = 1/k``, per axis a (``radius``: scalar or (m,)); random
        phases from ``rng``."""
        centre = np.asarray(centre, dtype=float)
        rng = np.random.default_rng(rng)
        w = 1.0 / np.arange(1, harmonics + 1)
        amp = np.outer(w / w.sum(), np.broadcast_to(np.asarray(radius, dtype=float), centre.shape))
        ph = rng.uniform(0, 2 * np.pi, size=amp.shape)
        return cls(tuple(centre), tuple(map(tuple, amp)), tuple(map(tuple, ph)), float(f_base), float(ramp))

    @classmethod
    def from_dict(cls, d: dict) -> "MultiSine":
        """The MultiSine of a :meth:`to_dict` description (a log's ``scenario_settings``).

        Raises ControlError when ``d`` is not a multi-sine description (kind, centre, amplitudes, phases)."""
        try:
            if d["kind"] != "multisine":
                raise KeyError("kind")
            return cls(tuple(float(c) for c in d["centre"]), tuple(tuple(map(float, a)) for a in d["amplitudes"]),
                       tuple(tuple(map(float, p)) for p in d["phases"]), float(d["f_base_hz"]), float(d["ramp_s"]))
        except (KeyError, TypeError, ValueError) as exc:
            raise ControlError(f"not a multi-sine description (missing or bad {exc}): expected the dict of "
                               "MultiSine.to_dict (kind 'multisine', centre, amplitudes, phases, f_base_hz, ramp_s)") \
                from None

    def scaled(self, factor: float) -> "MultiSine":
        """The same reference with its amplitudes times ``factor``."""
        amp = np.asarray(self.amplitudes) * factor
        return MultiSine(self.centre, tuple(map(tuple, amp)), self.phases, self.f_base, self.ramp)

    @property
    def radius(self) -> float:
        """Largest excursion bound sum_k |A_ka| over the axes."""
        return float(np.abs(np.asarray(self.amplitudes)).sum(axis=0).max())

    @property
    def radii(self) -> np.ndarray:
        """Excursion bound per axis, sum_k |A_ka| (m,)."""
        return np.abs(np.asarray(self.amplitudes)).sum(axis=0)

    @property
    def rate_bounds(self) -> np.ndarray:
        """Bound per axis of |dy/dt| once ramped in, sum_k 2 pi k f_0 |A_ka| (m,) [unit of y per s]."""
        k = np.arange(1, len(self.amplitudes) + 1)[:, None]
        return (2 * math.pi * self.f_base * k * np.abs(np.asarray(self.amplitudes))).sum(axis=0)

    def __call__(self, t):
        t_arr = np.asarray(t, dtype=float)
        single = t_arr.ndim == 0
        tt = np.atleast_1d(t_arr)[:, None, None]  # (N, 1, 1)
        amp, ph = np.asarray(self.amplitudes), np.asarray(self.phases)  # (K, m)
        w = 2 * math.pi * self.f_base * np.arange(1, amp.shape[0] + 1)[:, None]  # (K, 1)
        arg = w * tt + ph
        sn, cs = np.sin(arg), np.cos(arg)
        d = np.sum(amp * sn, axis=1)
        dd = np.sum(amp * w * cs, axis=1)
        ddd = -np.sum(amp * w * w * sn, axis=1)
        s, ds, dds = (a[:, None] for a in _ramp(np.atleast_1d(t_arr), self.ramp))
        y = np.asarray(self.centre) + s * d
        v = ds * d + s * dd
        a = dds * d + 2 * ds * dd + s * ddd
        return (y[0], v[0], a[0]) if single else (y, v, a)

    def to_dict(self) -> dict:
        """JSON-able description."""
        return {"kind": "multisine", "centre": list(self.centre), "amplitudes": [list(a) for a in self.amplitudes],
                "phases": [list(p) for p in self.phases], "f_base_hz": self.f_base,
                "harmonics": len(self.amplitudes), "ramp_s": self.ramp}


@dataclass(frozen=True)
class ExciteTaskScenario(Scenario):
    """A :class:`~mfid.control.scenarios.Scenario` whose ``reference`` is a task-space callable with a
    ``to_dict()`` (the joint path's image, :class:`mfid.simulation.excite.JointPathReference`) and whose
    ``posture`` (a :class:`MultiSine` in joint space, or None) drives the null-space posture target;
    ``check`` is the path check's report (:func:`mfid.simulation.excite.check_joint_path`).

    Fields (built by :func:`mfid.simulation.excite.excite_task_scenario`; the inherited ones mean what they
    mean in :class:`~mfid.control.scenarios.Scenario`):

    name : ``"<robot>-excite-task"``.  robot : the robot's reload name.  description : one line
    (harmonics, radius, ramp, posture, disturbance, payload).  space : "task".  duration, dt : [s].
    reference : the task-space reference t -> x_des [m] (:class:`mfid.simulation.excite.JointPathReference`);
    reference_factory : None.
    kp, kd, ki : task PID gains (scalars or per axis).  alpha, eps : eq. 5 gain scheduling.
    gain_sets : named alternative (kp, ki, kd).  q0 : (n,) start posture at rest [rad]; q_guess : None.
    disturbance : t -> (n,) [N m] or None.  payload : (t_change [s], mass [kg]) or None.
    torque_limit : [N m] (None: the URDF effort limits).  warmup : [s] left out of the after-warm-up RMSE.
    null_kp, null_kd : posture gains [N m/rad, N m s/rad] (redundant arms; 0 otherwise).
    ctc_gains, ctc_null, slotine, mfctc, pid : the baselines' settings, as in Scenario.
    posture : the joint-space :class:`MultiSine` q_null(t) (n,) [rad], or None.
    check : the path check's dict (:func:`mfid.simulation.excite.check_joint_path`).
    """

    posture: Callable | None = None
    check: dict = field(default_factory=dict)

    def describe(self) -> dict:
        """The settings (as :meth:`Scenario.describe`) with the reference and posture spelled out."""
        d = super().describe()
        d["reference"] = self.reference.to_dict()
        d["posture"] = None if self.posture is None else self.posture.to_dict()
        return d


def family_name(robot_name: str) -> str:
    """Registered name of the family's scenario for ``robot_name``: ``"<robot>-excite-task"``."""
    return f"{robot_name}-{FAMILY}"
