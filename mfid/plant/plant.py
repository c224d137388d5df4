"""The black-box plant: a simulated arm that a controller can only measure and push.

State x = (q, qd) integrated with the torque held over each step (zero-order hold, as a digital
controller applies it):

    M(q) qdd + C(q, qd) qd + G(q) + D qd + F_c tanh(qd / w) + K (q - q_rest) = sat(tau) + tau_dist(t)

sat() clips to the torque limit.  With a transmission (:class:`mfid.robots.transmission.Transmission`,
qm = N q) the motors' rotor inertia and friction act through it::

    (M(q) + N^T I_a N) qdd + C qd + G + D qd + F_c tanh(qd / w) + N^T (f_v qm_d + f_c tanh(qm_d / w_m)) + ...
        = sat(tau) + tau_dist(t),        qm_d = N qd

(solved as qdd = (M + N^T I_a N)^-1 M a0 with a0 = ABA(tau - friction): M a0 = tau - friction - C qd - G).
The motor friction stays explicit in the RK4 stages; a step too coarse for it (h lambda > 0.5) is refused.

Integration: classical RK4.  When joint friction is stiff
(friction slope over the smallest inertia, h * lam > 0.5: small wrist inertias with URDF damping
and Coulomb friction, as on z1 and xarm7), Strang splitting instead: a backward-Euler half step
of the friction flow M qdd = -f(qd) (L-stable, solved by Newton), an RK4 step of the rest, and
another friction half step.  Without friction both reduce to RK4.

Engines: ``"compiled"`` runs the whole RK4 step in one numba call on the articulated-body
kernel of :mod:`mfid.robots.kernel` (read from the Pinocchio model and checked against it at
construction; faster than the Pinocchio path for small arms (validation/closed_loop_robustness.py
compares them), equal to rounding);
``"pinocchio"`` evaluates ``pin.aba`` per RK4 stage (and ``pin.crba`` in the split friction
step); ``"auto"`` (default) takes the compiled one where the model's joints allow it.  Measurements are q, qd, tau (the applied, saturated torque)
and the end-effector position x, each with seeded Gaussian noise.  The controller sees only
`Measurement`s; ground truth (true state, true robot, disturbance) lives in `plant.ground_truth`,
which exists for analysis and logging harnesses, never for controllers.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import pinocchio as pin

from mfid.errors import MfidError
from mfid.plant.compiled import NEWTON_ITER as _NEWTON_ITER
from mfid.plant.compiled import NEWTON_TOL as _NEWTON_TOL
from mfid.plant.compiled import rk4_steps
from mfid.robots import Robot
from mfid.robots.kernel import CompiledDynamics, KernelUnsupported

__all__ = ["Plant", "Measurement", "Noise", "GroundTruth", "ENGINES"]

ENGINES = ("auto", "compiled", "pinocchio")



@dataclass(frozen=True)
class Noise:
    """Standard deviations of the measurement noise: q [rad], qd [rad/s], tau [N m], x [m]."""

    q: float = 0.0
    qd: float = 0.0
    tau: float = 0.0
    x: float = 0.0

    def __post_init__(self):
        for name in ("q", "qd", "tau", "x"):
            v = getattr(self, name)
            if not np.isfinite(v) or v < 0:
                raise MfidError(f"noise on {name} must be a finite standard deviation >= 0, got {v}")


@dataclass(slots=True)
class Measurement:
    """What the controller gets at time t [s]: q (n,), qd (n,), tau (n,) applied at the last step, x (m,).
    Read-only by convention (not frozen: a frozen dataclass adds a cost to every step)."""

    t: float
    q: np.ndarray
    qd: np.ndarray
    tau: np.ndarray
    x: np.ndarray


@dataclass
class GroundTruth:
    """Simulator internals, for analysis only.

    robot: the true robot (payload included once added); q, qd: the current true state;
    tau_applied: saturated torque applied during the last step; tau_dist: disturbance at its start;
    qdd: true acceleration at the start of the last step (at the state before it, under
    tau_applied + tau_dist), so that inverse_dynamics(q_prev, qd_prev, qdd) = tau_applied + tau_dist.
    payload_added: whether the scheduled payload change has happened; history: a dict the plant never
    writes, free for analysis harnesses (empty by default); transmission: the plant's Transmission or None.
    """

    robot: Robot
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau_applied: np.ndarray
    tau_dist: np.ndarray
    payload_added: bool = False
    history: dict = field(default_factory=dict)
    transmission: object = None

    def inverse_dynamics(self, q, qd, qdd) -> np.ndarray:
        """The true torque (n,) or (N, n) [N m] that gives qdd at (q, qd): the robot's own dynamics (joint
        friction included) plus the transmission's rotor inertia and motor friction (none without one)."""
        tau = self.robot.inverse_dynamics(q, qd, qdd)
        return tau if self.transmission is None else tau + self.transmission.motor_terms(qd, qdd)


class Plant:
    """Simulated arm behind a measurement-only interface.

    Parameters
    ----------
    robot : the true arm (its damping and Coulomb friction are used unless disabled).
    dt : step [s]; substeps : integration steps per control step (default 1).
    q0, qd0 : initial state (n,) (default zeros).
    damping, coulomb : include the robot's viscous / Coulomb friction (bool).
    stiffness : joint stiffness K, (n,) diagonal or (n, n) [N m/rad], about q_rest (n,).
    torque_limit : (n,) or scalar [N m]; default the URDF effort limits; None disables.
    noise : Noise; seed : int for the measurement noise generator.
    tau_dist : callable t -> (n,) unmeasured disturbance torque [N m].
    payload : (t_change [s], mass [kg]) extra point mass on the last link from t_change on.
    engine : "auto" (default), "compiled" or "pinocchio" (module docstring); ``plant.engine``
    tells which one runs.
    transmission : None or a :class:`~mfid.robots.transmission.Transmission` of the robot's motors: its
    rotor inertia and motor-side viscous and Coulomb friction act through it (module docstring).
    Raises MfidError for bad settings, a transmission that does not fit the robot, or motor friction too
    stiff for the step.
    """

    def __init__(
        self,
        robot: Robot,
        *,
        dt: float = 1e-3,
        substeps: int = 1,
        q0=None,
        qd0=None,
        damping: bool = True,
        coulomb: bool = True,
        stiffness=None,
        q_rest=None,
        torque_limit="urdf",
        noise: Noise | None = None,
        seed: int = 0,
        tau_dist: Callable[[float], np.ndarray] | None = None,
        payload: tuple[float, float] | None = None,
        engine: str = "auto",
        transmission=None,
    ):
        if not (np.isfinite(dt) and dt > 0):
            raise MfidError(f"plant step dt must be > 0 s, got {dt}")
        if engine not in ENGINES:
            raise MfidError(f"unknown plant engine {engine!r}: expected one of {', '.join(ENGINES)}")
        if not isinstance(substeps, (int, np.integer)) or substeps < 1:
            raise MfidError(f"substeps must be an integer >= 1, got {substeps!r}")
        n = robot.n
        self.n, self.m = n, robot.m
        self.dt = float(dt)
        self._robot = robot
        self._damping = robot.damping.copy() if damping else np.zeros(n)
        self._coulomb = robot.coulomb.copy() if coulomb else np.zeros(n)
        self._width = robot.coulomb_width
        self._has_coulomb = bool(np.any(self._coulomb))
        if stiffness is None:
            self._K = None
        else:
            K = np.asarray(stiffness, dtype=float)
            self._K = np.diag(K) if K.ndim == 1 else K
            if self._K.shape != (n, n):
                raise MfidError(f"stiffness must be (n,) or (n, n) with n = {n}, got {K.shape}")
        self._q_rest = np.zeros(n) if q_rest is None else np.asarray(q_rest, float).copy()
        if isinstance(torque_limit, str) and torque_limit == "urdf":
            self.torque_limit = robot.effort_limit.copy()
        elif torque_limit is None:
            self.torque_limit = np.full(n, np.inf)
        else:
            self.torque_limit = np.broadcast_to(np.asarray(torque_limit, float), (n,)).copy()
        self.noise = noise or Noise()
        self._rng = np.random.default_rng(seed)
        self._tau_dist = tau_dist
        self._payload = payload
        self.t = 0.0
        q = np.zeros(n) if q0 is None else np.asarray(q0, dtype=float).copy()
        qd = np.zeros(n) if qd0 is None else np.asarray(qd0, dtype=float).copy()
        if q.shape != (n,) or qd.shape != (n,):
            raise MfidError(f"initial state must have shape ({n},), got q0 {q.shape}, qd0 {qd.shape}")
        self._set_transmission(transmission, robot)
        self.ground_truth = GroundTruth(robot=robot, q=q, qd=qd, qdd=np.zeros(n), tau_applied=np.zeros(n),
                                        tau_dist=np.zeros(n), transmission=transmission)
        self.substeps = int(substeps)
        self.split_friction = self._friction_is_stiff(q)
        self._check_motor_friction(q)
        self._engine_setting = engine
        self._friction2 = np.vstack([self._damping, self._coulomb])
        self._Kk = np.zeros((n, n)) if self._K is None else self._K
        self._state = np.empty((2, n))
        self._dist = np.zeros((2 * self.substeps + 1, n))
        self._dist_end = None  # time of dist[-1], the disturbance at the last step's end
        self._bind(robot)

    def _set_transmission(self, transmission, robot):
        n = robot.n
        self._has_motor = transmission is not None and bool(np.any(transmission.viscous) or np.any(transmission.coulomb))
        self._has_rotor = transmission is not None and bool(np.any(transmission.rotor_inertia))
        if transmission is None:
            self._Nm, self._fm, self._wm, self._A = np.eye(n), np.zeros((2, n)), 1.0, np.zeros((n, n))
            return
        if not hasattr(transmission, "motor_from_joint") or transmission.n != n:
            raise MfidError(f"plant: transmission must be a Transmission of the robot's {n} motors, got {transmission!r}")
        transmission.check_robot(robot)
        self._Nm = transmission.N
        self._fm = np.vstack([transmission.viscous, transmission.coulomb])
        self._wm = transmission.coulomb_width
        self._A = transmission.reflected_inertia()

    def _check_motor_friction(self, q):
        """Motor friction is explicit in RK4: refuse h * lambda > 0.5, lambda the largest generalised eigenvalue
        of (N^T diag(f_v + f_c / w_m) N, M(q0) + N^T I_a N) (the friction's fastest linearised rate)."""
        if not self._has_motor:
            return
        S = self._Nm.T @ ((self._fm[0] + self._fm[1] / self._wm)[:, None] * self._Nm)
        import scipy.linalg  # lazy: scipy.linalg's import costs a collect run's start-up

        lam = float(np.max(scipy.linalg.eigh(S, self._robot.mass_matrix(q) + self._A, eigvals_only=True)))
        h = self.dt / self.substeps
        if h * lam > 0.5:
            need = int(np.ceil(self.dt * lam / 0.5))
            raise MfidError(f"plant: the motor friction through the transmission is stiff for the step (h lambda = "
                            f"{h * lam:.3g} > 0.5): use substeps >= {need}, a smaller dt or a wider coulomb_width")

    def _friction_is_stiff(self, q) -> bool:
        """h * max friction slope / smallest eigenvalue of M(q0) > 0.5 (RK4 is stable to 2.78)."""
        slope = np.max(self._damping + (self._coulomb / self._width if self._has_coulomb else 0.0))
        lam = slope / np.min(np.linalg.eigvalsh(self._robot.mass_matrix(q)))
        return bool(self.dt / self.substeps * lam > 0.5)

    # ------------------------------------------------------------------ internals
    def _bind(self, robot: Robot):
        self._model = robot.model
        self._data = robot.model.createData()
        self._config = robot.configuration
        self._plain = not robot._cont_q  # configuration == q: skip the conversion
        self._ee_id = robot._ee_id
        self._axes = list(robot.task_axes)
        self._kernel = None
        if self._engine_setting != "pinocchio":
            try:
                self._kernel = CompiledDynamics(robot)
            except KernelUnsupported:
                if self._engine_setting == "compiled":
                    raise
        self.engine = "pinocchio" if self._kernel is None else "compiled"

    def _friction(self, qd):
        f = self._damping * qd
        if self._has_coulomb:
            f += self._coulomb * np.tanh(qd / self._width)
        return f

    def _qdd(self, q, qd, tau, friction=True):
        """Forward dynamics including (optionally) friction, and stiffness [rad/s^2]."""
        f = self._friction(qd) if friction else np.zeros(self.n)
        if self._K is not None:
            f += self._K @ (q - self._q_rest)
        if self._has_motor:  # N^T (f_v qm_d + f_c tanh(qm_d / w_m)), explicit also with split friction
            vm = self._Nm @ qd
            f = f + (self._fm[0] * vm + self._fm[1] * np.tanh(vm / self._wm)) @ self._Nm
        cfg = q if self._plain else self._config(q)
        # pin.aba returns a view of data.ddq, which the next call overwrites: copy it
        a = pin.aba(self._model, self._data, cfg, qd, tau - f).copy()
        if not self._has_rotor:
            return a
        M = pin.crba(self._model, self._data, cfg)
        M = np.triu(M) + np.triu(M, 1).T
        return np.linalg.solve(M + self._A, M @ a)  # (M + N^T I_a N) qdd = M a0

    def _friction_flow(self, q, qd, h):
        """Backward Euler on M(q) qdd = -f(qd) over h: v minimizes the strictly convex
        Phi(v) = 1/2 (v - qd)^T M (v - qd) + h sum_j [D_j v_j^2 / 2 + F_j w log cosh(v_j / w)],
        found by Newton's method with backtracking on Phi (global convergence)."""
        cfg = q if self._plain else self._config(q)
        M = pin.crba(self._model, self._data, cfg)
        M = np.triu(M) + np.triu(M, 1).T + self._A
        D, F, w = self._damping, self._coulomb if self._has_coulomb else np.zeros(self.n), self._width

        def phi(v):
            dv = v - qd
            logcosh = np.logaddexp(v / w, -v / w) - np.log(2.0)
            return 0.5 * dv @ M @ dv + h * np.sum(0.5 * D * v * v + F * w * logcosh)

        v = qd.copy()
        value = phi(v)
        scale = 1.0 + np.max(np.abs(M @ qd)) + h * np.max(D + F)
        for _ in range(_NEWTON_ITER):
            grad = M @ (v - qd) + h * (D * v + F * np.tanh(v / w))
            if np.max(np.abs(grad)) <= 1e-14 * scale:  # stationary to round-off
                return v
            hess = M + h * np.diag(D + F / w * (1.0 - np.tanh(v / w) ** 2))  # sech^2 without cosh overflow
            step = np.linalg.solve(hess, grad)
            alpha = 1.0
            while True:
                trial = v - alpha * step
                trial_value = phi(trial)
                if trial_value <= value - 0.25 * alpha * (grad @ step) or alpha < 1e-8:
                    break
                alpha *= 0.5
            if alpha < 1e-8:  # no decrease representable: Phi is flat to round-off here
                return v if np.max(np.abs(step)) <= 1e-9 * (1.0 + np.max(np.abs(v))) else trial
            v, value = trial, trial_value
            if np.max(np.abs(alpha * step)) <= _NEWTON_TOL * (1.0 + np.max(np.abs(v))):
                return v
        raise MfidError(f"plant: implicit friction step did not converge at t = {self.t:.4f} s: reduce dt")

    def _rk4(self, q, qd, t, h, applied, friction, k1v=None):
        """One classical RK4 step of (q, qd) over h (k1v: the acceleration at the start, if known)."""
        timevarying = self._tau_dist is not None
        u0 = applied + self._disturbance(t) if timevarying else applied
        um = applied + self._disturbance(t + 0.5 * h) if timevarying else applied
        u1 = applied + self._disturbance(t + h) if timevarying else applied
        if k1v is None:
            k1v = self._qdd(q, qd, u0, friction)
        k2q = qd + (0.5 * h) * k1v
        k2v = self._qdd(q + (0.5 * h) * qd, k2q, um, friction)
        k3q = qd + (0.5 * h) * k2v
        k3v = self._qdd(q + (0.5 * h) * k2q, k3q, um, friction)
        k4q = qd + h * k3v
        k4v = self._qdd(q + h * k3q, k4q, u1, friction)
        q = q + (h / 6) * (qd + 2 * (k2q + k3q) + k4q)
        qd = qd + (h / 6) * (k1v + 2 * (k2v + k3v) + k4v)
        return q, qd

    def _disturbance(self, t, check_finite: bool = True):
        if self._tau_dist is None:
            return 0.0
        d = self._tau_dist(t)
        if type(d) is not np.ndarray or d.dtype != np.float64:
            d = np.asarray(d, dtype=float)
        if d.shape != (self.n,) or (check_finite and not np.isfinite(d.sum())):
            self._bad_disturbance(d)
        return d

    def _bad_disturbance(self, d):
        raise MfidError(f"tau_dist(t) must return a finite array of shape ({self.n},), got {d}")

    def _measure(self, x=None) -> Measurement:
        gt, nz, rng = self.ground_truth, self.noise, self._rng
        if x is None:
            x = self._robot_x(gt.q)
        return Measurement(
            t=self.t,
            q=gt.q + nz.q * rng.standard_normal(self.n) if nz.q else gt.q.copy(),
            qd=gt.qd + nz.qd * rng.standard_normal(self.n) if nz.qd else gt.qd.copy(),
            tau=gt.tau_applied + nz.tau * rng.standard_normal(self.n) if nz.tau else gt.tau_applied.copy(),
            x=x + nz.x * rng.standard_normal(self.m) if nz.x else x,
        )

    def _robot_x(self, q):
        cfg = q if self._plain else self._config(q)
        pin.framesForwardKinematics(self._model, self._data, cfg)
        return self._data.oMf[self._ee_id].translation[self._axes]

    # ------------------------------------------------------------------ interface
    def measure(self) -> Measurement:
        """Current (noisy) measurement, without advancing time."""
        return self._measure()

    def step(self, tau) -> Measurement:
        """Apply torque tau (n,) [N m] (saturated) for one step dt; return the new measurement."""
        tau = np.asarray(tau, dtype=float)
        gt = self.ground_truth
        if self._payload is not None and not gt.payload_added and self.t >= self._payload[0] - 1e-12:
            gt.robot = self._robot.with_payload(self._payload[1])
            gt.payload_added = True
            self._bind(gt.robot)
        if self._kernel is not None and tau.shape == (self.n,):
            return self._step_compiled(tau)
        if tau.shape != (self.n,) or not np.isfinite(tau.sum()):
            self._bad_torque(tau)
        applied = np.minimum(np.maximum(tau, -self.torque_limit), self.torque_limit)
        h = self.dt / self.substeps
        q, qd, t = gt.q, gt.qd, self.t
        gt.tau_dist = self._disturbance(t) + np.zeros(self.n)
        gt.qdd = self._qdd(q, qd, applied + gt.tau_dist)
        for i in range(self.substeps):
            if self.split_friction:
                qd = self._friction_flow(q, qd, 0.5 * h)
                q, qd = self._rk4(q, qd, t, h, applied, friction=False)
                qd = self._friction_flow(q, qd, 0.5 * h)
            else:
                q, qd = self._rk4(q, qd, t, h, applied, friction=True, k1v=gt.qdd if i == 0 else None)
            t += h
        if not np.isfinite(q.sum() + qd.sum()):
            raise MfidError(f"plant diverged at t = {self.t:.4f} s (state not finite): reduce gains or dt")
        self.t = self.t + self.dt
        gt.q, gt.qd = q, qd
        gt.tau_applied = applied
        return self._measure()

    def _bad_torque(self, tau):
        raise MfidError(f"plant.step: torque must be a finite array of shape ({self.n},), got {tau}")

    def _step_compiled(self, tau) -> Measurement:
        """:meth:`step` in one call of :func:`mfid.plant.compiled.rk4_steps`."""
        gt, n, t = self.ground_truth, self.n, self.t
        h = self.dt / self.substeps
        dist = self._dist
        if self._tau_dist is not None:  # finite: checked by the kernel
            if self._dist_end != t:
                dist[-1] = self._disturbance(t, False)
            dist[0] = dist[-1]  # the last step's end is this one's start
            for j in range(1, dist.shape[0]):
                dist[j] = self._disturbance(t + 0.5 * j * h, False)
            self._dist_end = t + self.dt
        out, x = np.empty((8, n)), np.empty(self.m)
        status = rk4_steps(gt.q, gt.qd, tau, self.torque_limit, dist, h, self.substeps, self._friction2, self._width,
                           self._has_coulomb, self._Kk, self._q_rest, self._K is not None, self._kernel.args,
                           self._kernel.ee, self.split_friction, out, x, self._Nm, self._fm, self._wm, self._A,
                           self._has_motor, self._has_rotor)
        if status:
            if status == 2:
                raise MfidError(f"plant diverged at t = {t:.4f} s (state not finite): reduce gains or dt")
            if status == 4:
                raise MfidError(f"plant: implicit friction step did not converge at t = {t:.4f} s: reduce dt")
            self._bad_torque(tau) if status == 1 else self._bad_disturbance(dist)
        self.t = t + self.dt
        gt.q, gt.qd, gt.qdd, gt.tau_applied, gt.tau_dist = out[0], out[1], out[2], out[3], out[7]
        nz = self.noise
        if nz.q or nz.qd or nz.tau or nz.x:
            return self._measure(x)
        return Measurement(t=self.t, q=out[4], qd=out[5], tau=out[6], x=x)

    def energy(self) -> float:
        """True mechanical energy (kinetic + gravity potential + spring) [J], for analysis."""
        gt = self.ground_truth
        e = float(gt.robot.energy(gt.q, gt.qd))
        if self._K is not None:
            dq = gt.q - self._q_rest
            e += 0.5 * float(dq @ self._K @ dq)
        return e
