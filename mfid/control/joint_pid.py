"""Joint-space PID tracking of a reference trajectory (the excitation controller).

    e = q_des - q,  ed = qd_des - qd,  z += e dt (clamped to +-z_max: anti-windup)
    tau = Kp e + Kd ed + Ki z        (Kp, Kd, Ki diagonal, (n,) each)

Model-free: it sees measurements only.  `gains_from_inertia` turns a nominal inertia diagonal
into gains with a chosen bandwidth, as an engineer tunes from a data sheet.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from mfid.errors import MfidError
from mfid.plant import Measurement

__all__ = ["JointPID", "gains_from_inertia"]


def gains_from_inertia(inertia_diag, bandwidth_hz: float = 4.0, zeta: float = 1.0, integral_rate: float = 2.0):
    """PID gains (kp, kd, ki) (n,) each for a unit-inertia-normalised second-order loop:
    kp = w^2 I, kd = 2 zeta w I, ki = integral_rate kp, with w = 2 pi bandwidth_hz [rad/s].

    inertia_diag : (n,) joint-space inertia diagonal I [kg m^2].  bandwidth_hz : loop bandwidth [Hz].
    zeta : damping ratio.  integral_rate : ki / kp [1/s]."""
    inertia = np.asarray(inertia_diag, dtype=float)
    w = 2 * np.pi * bandwidth_hz
    kp = w**2 * inertia
    return kp, 2 * zeta * w * inertia, integral_rate * kp


class JointPID:
    """PID tracking of `reference(t) -> (q_des, qd_des, qdd_des)`; `command(meas)` returns tau (n,) [N m].

    reference : callable t [s] -> (q_des, qd_des, qdd_des), each (n,).  dt : control period [s] (integral step).
    kp [N m/rad], kd [N m s/rad], ki [N m/(rad s)]: (n,) or scalars; z_max (n,) [rad s] clamps the integral;
    torque_limit (n,) [N m] clips the command (None: no clipping).  Raises MfidError for negative gains.
    """

    def __init__(self, reference: Callable, kp, kd, ki=0.0, *, dt: float, z_max=None, torque_limit=None):
        self.reference = reference
        self.kp, self.kd, self.ki = (np.asarray(g, dtype=float) for g in (kp, kd, ki))
        if np.any(self.kp < 0) or np.any(self.kd < 0) or np.any(self.ki < 0):
            raise MfidError("PID gains must be >= 0")
        self.dt = float(dt)
        self.z_max = None if z_max is None else np.asarray(z_max, dtype=float)
        self.torque_limit = None if torque_limit is None else np.asarray(torque_limit, dtype=float)
        self.z = None
        self.q_des = None

    def command(self, meas: Measurement) -> np.ndarray:
        q_des, qd_des, _ = self.reference(meas.t)
        e = q_des - meas.q
        if self.z is None:
            self.z = np.zeros_like(e)
        self.z = self.z + e * self.dt
        if self.z_max is not None:
            self.z = np.clip(self.z, -self.z_max, self.z_max)
        tau = self.kp * e + self.kd * (qd_des - meas.qd) + self.ki * self.z
        if self.torque_limit is not None:
            tau = np.clip(tau, -self.torque_limit, self.torque_limit)
        self.q_des = q_des
        return tau
