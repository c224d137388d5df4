"""Baselines for the model-free controllers, on the same plant, gains and seeds.

- :func:`basic_adaptive_pid`: the task-space PID of eqs. 5-7 with an identity Jacobian
  (tau = F; the paper's "basic adaptive PID", adaptive meaning tanh gain scheduling).
- :func:`estimated_jacobian_pid`: the same PID with J^T F through the online Jacobian estimate.
- :class:`AnalyticCTC`: computed-torque control with the true model, which the harness passes in
  explicitly (``robot``: a :class:`~mfid.robots.Robot`; Pinocchio ground truth, including the
  joint friction that the plant simulates)::

      joint space:  qdd_ref = qdd_des + Kd (qd_des - qd) + Kp (q_des - q)
      task space:   qdd_ref = J^+ (xdd_des + Kd (xd_des - J qd) + Kp (x_des - x) - Jdot qd)
                              + N (Kp_null (q_null - q) - Kd_null qd),      N = I - J^+ J
      tau = M(q) qdd_ref + C(q, qd) qd + G(q) + D qd + F_c tanh(qd / w)     (one RNEA call)

  Kp [1/s^2], Kd [1/s] are acceleration gains (the classical CTC outer loop).
- :class:`SlotineLiAdaptive`: Slotine and Li's adaptive controller with the *true physical
  regressor* (``pin.computeJointTorqueRegressor``, 10 inertial parameters per link, plus one
  viscous-friction parameter per joint) and adapted parameters::

      qr_d = qd_des + Lambda (q_des - q)        qr_dd = qdd_des + Lambda (qd_des - qd)
      s = qd - qr_d          tau = Y(q, qd, qr_d, qr_dd) theta_hat - K_D s
      d theta_hat / dt = -Gamma Y^T s                 (explicit Euler, step dt)

  ``Y theta = M qr_dd + C(q, qd) qr_d + G + D qr_d`` with the Christoffel C.  Pinocchio's RNEA
  regressor R(q, v, a) gives ``M a + C(q, v) v + G``; C(q, a) b is symmetric in (a, b), so
  by polarization ``Y = R(q, 0, qr_dd) + 1/2 [R(q, qd + qr_d, 0) - R(q, qd, 0) - R(q, qr_d, 0)
  + R(q, 0, 0)]`` (+ diag(qr_d) for D).  In task space the reference velocity comes through the
  true kinematics: ``qr_d = J^+ (xd_des + Lambda (x_des - x))``,
  ``qr_dd = J^+ (xdd_des + Lambda (xd_des - J qd) - Jdot qr_d)``.  Armature is not in the
  regressor (zero on the built-in arms).

Both model-based classes take the Pinocchio model from ``robot`` once; they never read the
plant.  Interface: ``command(meas) -> tau`` (n,) [N m] and the logged attributes ``x_des``,
``e``, ``J``.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np
import pinocchio as pin

from mfid.control.jacobian import ControlError, inv_spd
from mfid.control.task_pid import TaskSpacePID, saturate
from mfid.plant import Measurement

__all__ = ["basic_adaptive_pid", "estimated_jacobian_pid", "AnalyticCTC", "SlotineLiAdaptive"]


def basic_adaptive_pid(reference: Callable, kp, kd, ki=0.0, **options) -> TaskSpacePID:
    """Task-space PID with J = I (tau = F): the paper's basic adaptive PID.  Needs m == n.

    reference, kp, kd, ki : as in :class:`~mfid.control.task_pid.TaskSpacePID`.  options : its other
    keyword arguments (``perturbation`` defaults to None: no excitation is needed without an estimate)."""
    options.setdefault("perturbation", None)
    return TaskSpacePID(reference, kp, kd, ki, jacobian="identity", **options)


def estimated_jacobian_pid(reference: Callable, kp, kd, ki=0.0, *, jacobian="estimate", **options) -> TaskSpacePID:
    """Task-space PID with tau = J^T F through the online estimate (default windowed LS).

    reference, kp, kd, ki, jacobian : as in :class:`~mfid.control.task_pid.TaskSpacePID` (``jacobian``
    default "estimate").  options : its other keyword arguments."""
    return TaskSpacePID(reference, kp, kd, ki, jacobian=jacobian, **options)


class _ModelBased:
    """Shared set-up of the controllers that are given the true robot."""

    def __init__(self, robot, reference, *, dt, space, torque_limit, saturation, null_kp, null_kd, q_null,
                 pinv_damping):
        if not callable(reference):
            raise ControlError("reference must be a callable t -> (target, velocity, acceleration)")
        if space not in ("task", "joint"):
            raise ControlError(f"space must be 'task' or 'joint', got {space!r}")
        if not (math.isfinite(dt) and dt > 0):
            raise ControlError(f"dt must be > 0 s, got {dt!r}")
        self.robot = robot
        self.model = robot.model
        self.data = robot.model.createData()
        self._fid = robot._ee_id
        self._axes = list(robot.task_axes)
        self._plain = not robot._cont_q
        self.n, self.m = robot.n, (robot.m if space == "task" else robot.n)
        self.reference = reference
        self.space = space
        self.dt = float(dt)
        self.saturation = saturation
        self.torque_limit = None if torque_limit is None else \
            np.broadcast_to(np.asarray(torque_limit, float), (self.n,)).copy()
        if self.torque_limit is not None and not np.isfinite(self.torque_limit).all():
            self.saturation = "clip"
        self.null_kp, self.null_kd = float(null_kp), float(null_kd)
        self.q_null = None if q_null is None else np.asarray(q_null, float).copy()
        self.pinv_damping = float(pinv_damping)
        self._friction = robot.friction_torque
        self.x_des = None
        self.e = np.zeros(self.m)
        self.J = np.eye(self.m, self.n)

    def _cfg(self, q):
        return q if self._plain else self.robot.configuration(q)

    def _kinematics(self, q, qd):
        """x (m,), J (m, n), Jdot (m, n) at (q, qd) from Pinocchio."""
        m, d = self.model, self.data
        pin.computeJointJacobiansTimeVariation(m, d, self._cfg(q), qd)
        pin.updateFramePlacement(m, d, self._fid)
        x = d.oMf[self._fid].translation[self._axes]
        J = pin.getFrameJacobian(m, d, self._fid, pin.LOCAL_WORLD_ALIGNED)[self._axes]
        dJ = pin.getFrameJacobianTimeVariation(m, d, self._fid, pin.LOCAL_WORLD_ALIGNED)[self._axes]
        return x, J, dJ

    def _pinv(self, J):
        JJt = J.dot(J.T)
        JJt.flat[:: self.m + 1] += self.pinv_damping**2
        return J.T.dot(inv_spd(JJt))

    def _null(self, J, Jp, q, qd):
        if self.n <= self.m or not (self.null_kp or self.null_kd):
            return 0.0
        if self.q_null is None:
            self.q_null = np.array(q, dtype=float)
        u = self.null_kp * (self.q_null - q) - self.null_kd * qd
        return u - Jp.dot(J.dot(u))

    def _tracking(self, meas):
        """The reference at ``meas.t`` and the tracking error in the controller's space:
        ``(q, qd, target, vel, acc, e, kin)`` with ``e = target - q`` (joint space, ``kin`` None) or
        ``e = target - x`` and ``kin = (J, Jdot, J^+)`` from :meth:`_kinematics` (task space)."""
        q, qd = meas.q, meas.qd
        target, vel, acc = self.reference(meas.t)
        if self.space == "joint":
            return q, qd, target, vel, acc, target - q, None
        x, J, dJ = self._kinematics(q, qd)
        return q, qd, target, vel, acc, target - x, (J, dJ, self._pinv(J))

    def _saturate(self, tau):
        if self.torque_limit is None or self.saturation is None:
            return tau
        return saturate(tau, self.torque_limit, self.saturation)


class AnalyticCTC(_ModelBased):
    """Computed-torque control with the true model (module docstring).

    robot : the true :class:`~mfid.robots.Robot` (passed in explicitly by the harness).
    reference : t -> (target, velocity, acceleration), task (m,) or joint (n,) per ``space``.
    kp [1/s^2], kd [1/s] : outer-loop gains (scalars or per axis).  dt : control period [s].
    space : "task" (default) or "joint".  torque_limit, saturation : as in the PID (default "clip").
    null_kp [1/s^2], null_kd [1/s] : null-space posture (n > m); q_null : (n,) posture [rad]
    (None, and after ``reset()``: the first measured q).  pinv_damping : damping rho of ``J^+ = J^T (J J^T + rho^2 I)^-1``.
    Raises ControlError for a non-callable reference, an unknown space, dt <= 0 or negative gains.
    """

    def __init__(self, robot, reference, kp, kd, *, dt: float, space: str = "task", torque_limit=None,
                 saturation: str | None = "clip", null_kp: float = 0.0, null_kd: float = 0.0, q_null=None,
                 pinv_damping: float = 1e-4):
        super().__init__(robot, reference, dt=dt, space=space, torque_limit=torque_limit, saturation=saturation,
                         null_kp=null_kp, null_kd=null_kd, q_null=q_null, pinv_damping=pinv_damping)
        self.kp = np.broadcast_to(np.asarray(kp, float), (self.m,)).copy()
        self.kd = np.broadcast_to(np.asarray(kd, float), (self.m,)).copy()
        if np.any(self.kp < 0) or np.any(self.kd < 0):
            raise ControlError("CTC gains must be >= 0")

    def reset(self):
        self.q_null = None
        return self

    def command(self, meas: Measurement) -> np.ndarray:
        """tau = RNEA(q, qd, qdd_ref) + friction(qd), saturated: (n,) [N m]."""
        q, qd, target, vel, acc, e, kin = self._tracking(meas)
        if kin is None:
            qdd_ref = acc + self.kd * (vel - qd) + self.kp * e
        else:
            J, dJ, Jp = kin
            qdd_ref = Jp.dot(acc + self.kd * (vel - J.dot(qd)) + self.kp * e - dJ.dot(qd))
            qdd_ref = qdd_ref + self._null(J, Jp, q, qd)
            self.J = J
        tau = pin.rnea(self.model, self.data, self._cfg(q), qd, qdd_ref) + self._friction(qd)
        self.x_des, self.e = target, e
        return self._saturate(tau)


class SlotineLiAdaptive(_ModelBased):
    """Slotine-Li adaptive control with the true regressor structure (module docstring).

    robot : true Robot (kinematics and regressor structure; the parameters are adapted).
    reference : t -> (target, velocity, acceleration), task (m,) or joint (n,) per ``space``.
    dt : control period [s] (the Euler step of the adaptation).  torque_limit, saturation : as in
    the PID (default "clip").  pinv_damping : as in :class:`AnalyticCTC`.  q_null : accepted for the
    common interface, but ``reset()`` (run by the constructor) clears it: the posture is the first
    measured q.
    lam : Lambda [1/s] (scalar).  kd : K_D [N m s/rad] (scalar or (n,)).  gamma : adaptation gain,
    scalar or (p,) diagonal of Gamma (p = 11 n: 10 inertial + 1 viscous per joint).
    theta0 : initial estimate (p,): "zero" (default), "true" (URDF values, for reference) or an
    array.  null_kp, null_kd : null-space terms of qr_d [1/s] (n > m; acceleration-free posture
    velocity ``N (null_kp (q_null - q))``).  ``theta`` holds the current estimate.
    Raises ControlError for bad settings (Lambda <= 0, negative gains, a theta0 of the wrong shape).
    """

    def __init__(self, robot, reference, *, lam: float, kd, gamma=1.0, dt: float, space: str = "task",
                 theta0="zero", torque_limit=None, saturation: str | None = "clip", null_kp: float = 0.0,
                 null_kd: float = 0.0, q_null=None, pinv_damping: float = 1e-4):
        super().__init__(robot, reference, dt=dt, space=space, torque_limit=torque_limit, saturation=saturation,
                         null_kp=null_kp, null_kd=null_kd, q_null=q_null, pinv_damping=pinv_damping)
        if not (math.isfinite(lam) and lam > 0):
            raise ControlError(f"Slotine-Li Lambda must be > 0 1/s, got {lam!r}")
        self.lam = float(lam)
        self.kd = np.broadcast_to(np.asarray(kd, float), (self.n,)).copy()
        n = self.n
        self.p = 11 * n
        self.gamma = np.broadcast_to(np.asarray(gamma, float), (self.p,)).copy()
        if np.any(self.kd < 0) or np.any(self.gamma < 0):
            raise ControlError("Slotine-Li K_D and Gamma must be >= 0")
        if isinstance(theta0, str):
            if theta0 == "zero":
                theta0 = np.zeros(self.p)
            elif theta0 == "true":
                theta0 = np.concatenate([robot.inertial_parameters(), robot.damping])
            else:
                raise ControlError(f"theta0 must be 'zero', 'true' or an array, got {theta0!r}")
        self.theta0 = np.asarray(theta0, float).copy()
        if self.theta0.shape != (self.p,):
            raise ControlError(f"theta0 must have shape ({self.p},), got {self.theta0.shape}")
        self._zero = np.zeros(n)
        self._Y = np.empty((n, self.p))
        self.reset()

    def reset(self):
        self.theta = self.theta0.copy()
        self.q_null = None
        return self

    def regressor(self, q, qd, qr_d, qr_dd) -> np.ndarray:
        """Y (n, 11 n) with Y theta = M qr_dd + C(q, qd) qr_d + G + D qr_d (the live buffer)."""
        m, d, cfg, z = self.model, self.data, self._cfg(q), self._zero
        R = pin.computeJointTorqueRegressor
        n = self.n
        Y = self._Y
        Y[:, : 10 * n] = R(m, d, cfg, z, qr_dd)
        half = 0.5 * (R(m, d, cfg, qd + qr_d, z) - R(m, d, cfg, qd, z) - R(m, d, cfg, qr_d, z) + R(m, d, cfg, z, z))
        Y[:, : 10 * n] += half
        Y[:, 10 * n:] = np.diag(qr_d)
        return Y

    def command(self, meas: Measurement) -> np.ndarray:
        """tau = Y theta_hat - K_D s; then theta_hat -= Gamma Y^T s dt.  (n,) [N m]."""
        q, qd, target, vel, acc, e, kin = self._tracking(meas)
        if kin is None:
            qr_d = vel + self.lam * e
            qr_dd = acc + self.lam * (vel - qd)
        else:
            J, dJ, Jp = kin
            qr_d = Jp.dot(vel + self.lam * e)
            if self.n > self.m and self.null_kp:
                if self.q_null is None:
                    self.q_null = np.array(q, dtype=float)
                u = self.null_kp * (self.q_null - q)
                qr_d = qr_d + u - Jp.dot(J.dot(u))
            qr_dd = Jp.dot(acc + self.lam * (vel - J.dot(qd)) - dJ.dot(qr_d))
            self.J = J
        s = qd - qr_d
        Y = self.regressor(q, qd, qr_d, qr_dd)
        tau = Y.dot(self.theta) - self.kd * s
        self.theta -= self.dt * self.gamma * Y.T.dot(s)
        self.x_des, self.e = target, e
        return self._saturate(tau)
