"""Task-space virtual spring-damper PID with tanh gain scheduling (the seed paper's eqs. 5-7).

With the task error ``e = x_des - x`` [m] and ``ed = xd_des - J qd`` [m/s] (J the estimated
Jacobian, so no kinematic model is needed)::

    Kp(e) = Kp0 (1 + alpha tanh(|e| / eps))        Kd(ed) = Kd0 (1 + alpha_d tanh(|ed| / eps_d))
    z    <- clip(z + e dt, -z_max, z_max)           (frozen while the torque saturates: anti-windup)
    F     = Kp(e) e + Kd(ed) ed + Ki z              [N]
    tau   = J^T F   (or J^+ F)  [+ N^T (Kp_null (q_null - q) - Kd_null qd) when n > m]
    tau   = sat(tau + tau_p(t) + noise)             [N m]

Gains act per task axis (``|e|`` is taken elementwise).  ``sat`` is ``L tanh(tau / L)`` (the
paper's, ``saturation="tanh"``), ``"soft"`` (identity up to 80 % of L, tanh beyond: no distortion
of moderate torques), ``"clip"`` or None.  ``tau_p`` is the perturbation that feeds the Jacobian
estimator; the optional noise is uniform in +-``torque_noise`` [N m] (the paper's 0.001 N m).
``N = I - J^+ J`` is the task null-space projector (redundant arms, n > m).

In joint space (``space="joint"``, the paper's Table II) the "task" is q itself, J = I, and the
gains are in N m/rad, N m s/rad, N m/(rad s).

Controller interface (as :class:`~mfid.control.joint_pid.JointPID`): ``command(meas) -> tau``;
after each call the attributes ``x_des`` (target), ``e``, ``J`` (the Jacobian used, live array),
``F``, ``z`` and ``tau_command`` hold the values of that step for logging.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

from mfid.control import _kernels, _step_kernels
from mfid.control.jacobian import (
    BroydenJacobianEstimator,
    ControlError,
    PerturbationTorque,
    WindowedJacobianEstimator,
)
from mfid.plant import Measurement

__all__ = ["TaskSpacePID", "saturate", "SATURATIONS", "MAPPINGS", "PERTURBATION_FRACTION"]

SATURATIONS = ("tanh", "soft", "clip", None)
MAPPINGS = ("transpose", "pinv")
_EMPTY = np.zeros(0)  # "absent" array argument of the kernels
#: Default perturbation amplitude with an estimated Jacobian, as a fraction of the torque limit.
PERTURBATION_FRACTION = 0.03


def saturate(tau: np.ndarray, limit: np.ndarray, kind: str | None) -> np.ndarray:
    """Saturate tau (n,) to +-limit (n,) [N m]: "tanh" L tanh(tau/L), "soft" (identity up to
    0.8 L, then tanh to L; C1), "clip", or None (unchanged): the ``kind``.  Returns a new array
    (:func:`mfid.control._kernels.saturate_inplace`).  Raises ControlError for an unknown kind."""
    if not (kind is None or isinstance(kind, str)) or kind not in _kernels.SATURATION_CODES:
        raise ControlError(f"unknown saturation {kind!r}: expected one of {SATURATIONS}")
    out = np.array(tau, dtype=float)
    if kind is None:
        return out
    L = limit
    if not (type(L) is np.ndarray and L.dtype == np.float64 and L.shape == out.shape and L.flags.c_contiguous):
        L = np.ascontiguousarray(np.broadcast_to(np.asarray(limit, dtype=float), out.shape))
    if out.ndim == 1:
        _kernels.saturate_inplace(out, L, _kernels.SATURATION_CODES[kind])
    else:
        _kernels.saturate_inplace(out.reshape(-1), L.reshape(-1), _kernels.SATURATION_CODES[kind])
    return out


def _gain(value, size: int, name: str) -> np.ndarray:
    try:
        g = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ControlError(f"{name} must be a number or an array of numbers, got {value!r}") from None
    if g.ndim == 0:
        g = np.full(size, float(g))
    if g.shape != (size,):
        raise ControlError(f"{name} must be a scalar or ({size},), got shape {g.shape}")
    if not np.isfinite(g).all() or np.any(g < 0):
        raise ControlError(f"{name} must be finite and >= 0, got {value!r}")
    return g


class TaskSpacePID:
    """Task-space (or joint-space) PID of eqs. 5-7; see the module docstring.

    Parameters
    ----------
    reference : callable t -> (x_des, xd_des, xdd_des), each (m,) [m, m/s, m/s^2]
        (joint space: (q_des, qd_des, qdd_des), each (n,)).
    kp, kd, ki : base gains Kp0 [N/m], Kd0 [N s/m], Ki [N/(m s)], scalar or (m,).
    dt : control period [s].  n : joints.  m : task dimension (ignored in joint space).
    space : "task" or "joint".
    jacobian : "estimate" (default: :class:`WindowedJacobianEstimator` with ``jacobian_options``),
        "broyden", "identity" (J = I, the paper's basic adaptive PID; needs m == n), an estimator
        object with ``update(q, x) -> J``, or a callable ``q -> J`` (for analysis with a known J).
    mapping : "transpose" (J^T F) or "pinv" (damped J^+ F, damping ``pinv_damping`` [m]).
    alpha, eps : Kp scheduling, eps in task units (> 0).  alpha_d, eps_d : Kd scheduling
        (default alpha_d = alpha, eps_d = 10 eps per second).
    z_max : (m,) or scalar clamp of the integral [m s] (default inf).
    torque_limit : (n,) or scalar [N m] for ``saturation`` (None: no saturation).
    perturbation : None, a callable t -> (n,) [N m], or a scalar/(n,) amplitude [N m] for a
        :class:`PerturbationTorque` (default "auto": 3 % of the torque limit with an estimated
        Jacobian, none otherwise).
    torque_noise : uniform noise amplitude [N m] added to the command (default 0).
    null_kp, null_kd : null-space posture gains [N m/rad], [N m s/rad] (n > m only); q_null (n,)
        posture (default: the first measured q).
    seed : seed of the torque noise and of the perturbation phases.
    fused : True (default): each step is one compiled call (:func:`mfid.control._step_kernels.pid_step`:
        the windowed Jacobian update, the PID law and the torque finish); False: the same kernels called
        one by one from Python (:meth:`command_composed`, the readable reference; same results).
    Raises ControlError for bad settings.

    The settings and the step's buffers are packed by the constructor and by :meth:`reset`: after
    changing a gain, limit, ``dt``, ``perturbation`` or ``estimator`` attribute, call ``reset()``.
    Measurements: float64 arrays (sizes checked).  Other Jacobian sources than the windowed estimator
    ("broyden", an estimator object, a callable) and a callable perturbation run in Python before the call.
    """

    def __init__(
        self,
        reference: Callable,
        kp,
        kd,
        ki=0.0,
        *,
        dt: float,
        n: int,
        m: int | None = None,
        space: str = "task",
        jacobian="estimate",
        jacobian_options: dict | None = None,
        mapping: str = "transpose",
        pinv_damping: float = 1e-3,
        alpha: float = 0.0,
        eps: float = 0.01,
        alpha_d: float | None = None,
        eps_d: float | None = None,
        z_max=np.inf,
        torque_limit=None,
        saturation: str | None = "tanh",
        perturbation="auto",
        torque_noise: float = 0.0,
        null_kp: float = 0.0,
        null_kd: float = 0.0,
        q_null=None,
        seed: int = 0,
        fused: bool = True,
    ):
        if not callable(reference):
            raise ControlError("reference must be a callable t -> (x_des, xd_des, xdd_des)")
        if space not in ("task", "joint"):
            raise ControlError(f"space must be 'task' or 'joint', got {space!r}")
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
            raise ControlError(f"dt must be a positive number of seconds, got {dt!r}")
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ControlError(f"n must be a positive integer, got {n!r}")
        self.reference = reference
        self.space = space
        self.dt = float(dt)
        self.n = int(n)
        self.m = self.n if space == "joint" else (self.n if m is None else int(m))
        m = self.m
        self.kp, self.kd, self.ki = (_gain(g, m, name) for g, name in ((kp, "kp"), (kd, "kd"), (ki, "ki")))
        for name, v in (("alpha", alpha), ("eps", eps), ("pinv_damping", pinv_damping)):
            if not (math.isfinite(v) and v >= 0) or (name == "eps" and v == 0):
                raise ControlError(f"{name} must be a finite number {'>' if name == 'eps' else '>='} 0, got {v!r}")
        self.alpha, self.eps = float(alpha), float(eps)
        self.alpha_d = self.alpha if alpha_d is None else float(alpha_d)
        self.eps_d = 10.0 * self.eps if eps_d is None else float(eps_d)
        if not (self.alpha_d >= 0 and self.eps_d > 0):
            raise ControlError(f"alpha_d must be >= 0 and eps_d > 0, got {alpha_d!r}, {eps_d!r}")
        self.z_max = np.broadcast_to(np.asarray(z_max, dtype=float), (m,)).copy()
        if np.any(self.z_max < 0):
            raise ControlError(f"z_max must be >= 0, got {z_max!r}")
        if mapping not in MAPPINGS:
            raise ControlError(f"unknown mapping {mapping!r}: expected one of {MAPPINGS}")
        self.mapping = mapping
        self.pinv_damping = float(pinv_damping)
        if saturation not in SATURATIONS:
            raise ControlError(f"unknown saturation {saturation!r}: expected one of {SATURATIONS}")
        self.saturation = saturation
        if torque_limit is None:
            self.torque_limit = None
            self.saturation = None
        else:
            L = np.broadcast_to(np.asarray(torque_limit, dtype=float), (self.n,)).copy()
            if np.any(~(L > 0)):
                raise ControlError(f"torque_limit must be > 0 N m, got {torque_limit!r}")
            self.torque_limit = L
            if not np.isfinite(L).all():
                self.saturation = "clip" if saturation is not None else None
        if not (math.isfinite(torque_noise) and torque_noise >= 0):
            raise ControlError(f"torque_noise must be >= 0 N m, got {torque_noise!r}")
        self.torque_noise = float(torque_noise)
        self.null_kp, self.null_kd = float(null_kp), float(null_kd)
        if self.null_kp < 0 or self.null_kd < 0:
            raise ControlError("null-space gains must be >= 0")
        self.q_null = None if q_null is None else np.asarray(q_null, dtype=float).copy()
        self.seed = int(seed)
        if not isinstance(fused, (bool, np.bool_)):
            raise ControlError(f"fused must be True or False, got {fused!r}")
        self.fused = bool(fused)
        self._setup_jacobian(jacobian, jacobian_options or {})
        self._setup_perturbation(perturbation)
        self._rng = np.random.default_rng(seed)
        self.reset()

    # ---------------------------------------------------------------- set-up
    def _setup_jacobian(self, jacobian, options):
        n, m = self.n, self.m
        self.estimator = None
        self._jac_fn = None
        if self.space == "joint":
            if jacobian not in ("estimate", "identity", None):
                raise ControlError("in joint space the Jacobian is the identity: leave jacobian at its default")
            self.jacobian_kind = "identity"
        elif isinstance(jacobian, str):
            if jacobian == "identity":
                if m != n:
                    raise ControlError(f"jacobian='identity' needs m == n, got m = {m}, n = {n}")
            elif jacobian == "estimate":
                self.estimator = WindowedJacobianEstimator(m, n, **options)
            elif jacobian == "broyden":
                self.estimator = BroydenJacobianEstimator(m, n, **options)
            else:
                raise ControlError(f"unknown jacobian {jacobian!r}: expected 'estimate', 'broyden', 'identity', "
                                   "an estimator object or a callable q -> J")
            self.jacobian_kind = jacobian
        elif hasattr(jacobian, "update"):
            self.estimator = jacobian
            self.jacobian_kind = type(jacobian).__name__
        elif callable(jacobian):
            self._jac_fn = jacobian
            self.jacobian_kind = "callable"
        else:
            raise ControlError(f"jacobian must be a string, an estimator or a callable, got {jacobian!r}")

    def _setup_perturbation(self, perturbation):
        if isinstance(perturbation, str):
            if perturbation != "auto":
                raise ControlError(f"perturbation must be 'auto', None, a callable or an amplitude, got {perturbation!r}")
            if self.estimator is None:
                perturbation = None
            else:
                L = self.torque_limit if self.torque_limit is not None else np.ones(self.n)
                perturbation = PERTURBATION_FRACTION * np.where(np.isfinite(L), L, 1.0)
        if perturbation is None or callable(perturbation):
            self.perturbation = perturbation
        else:
            self.perturbation = PerturbationTorque(self.n, perturbation, seed=self.seed)

    def _pack_settings(self) -> np.ndarray:
        """The settings P of the compiled PID law (:func:`mfid.control._kernels.task_pid_law`), read
        from the attributes (by the constructor and by :meth:`reset`)."""
        m = self.m
        self._has_integral = bool(np.any(self.ki > 0))
        self._null = self.n > self.m and (self.null_kp > 0 or self.null_kd > 0)
        scalars = dict(
            dt=self.dt, d2=self.pinv_damping**2, null_kp=self.null_kp, null_kd=self.null_kd,
            mode=(_kernels.PID_JOINT if self.space == "joint" else
                  _kernels.PID_TRANSPOSE if self.mapping == "transpose" else _kernels.PID_PINV),
            scheduled=bool(self.alpha or self.alpha_d), clamp=bool(np.isfinite(self.z_max).any()), null=self._null,
        )
        self._sat_code = _kernels.SATURATION_CODES[self.saturation]
        return np.concatenate([
            self.kp, self.kd, self.kp * self.alpha, self.kd * self.alpha_d,
            np.full(m, 1.0 / self.eps), np.full(m, 1.0 / self.eps_d), self.ki, self.z_max,
            [float(scalars[k]) for k in _kernels.PID_SCALARS],
        ])

    def _model_size(self) -> tuple[int, int]:
        """(p, r) of the state layout (:func:`mfid.control._step_kernels.mfctc_size`): none for the PID."""
        return 0, 0

    def _state_size(self, I: np.ndarray) -> int:
        return int(_step_kernels.pid_size(I))

    def reset(self):
        """Clear the integral, the estimator and the step attributes (and re-read the settings)."""
        K, m, n = _kernels, self.m, self.n
        P = self._pack_settings()
        # the whole state of a fused step: one float64 buffer F and one int64 array I (kernels' pid_views)
        I = self._I = np.zeros(K.I_SIZE, dtype=np.int64)
        I[[K.I_N, K.I_M, K.I_P, K.I_R]] = (n, m, *self._model_size())
        self._F = np.zeros(self._state_size(I))
        # S: rows e, ed, z, F (and the MF-CTC's acceleration); T: limits and perturbation; work: kernel scratch
        self._P, self._S, T, self._work = _step_kernels.pid_views(self._F, I)
        self._P[:] = P
        self._Ev, self._EDv = self._S[0], self._S[1]
        if self.torque_limit is None:
            self._limit = self._inv_limit = _EMPTY
        else:
            T[0], T[1] = self.torque_limit, 1.0 / self.torque_limit
            self._limit, self._inv_limit = T[0], T[1]
        p = self.perturbation
        if type(p) is PerturbationTorque:  # its arrays as they are now (reset re-reads them)
            T[2], T[3], T[4] = p._omega, p.phases, p.amplitude
        I[[K.I_INTEGRAL, K.I_SAT_KIND, K.I_LIMITED, K.I_PERT]] = (
            self._has_integral, self._sat_code, self.torque_limit is not None, type(p) is PerturbationTorque)
        self._pert_call = p is not None and type(p) is not PerturbationTorque
        self._ref_checked = False
        self._ref_coerce = False
        self.x_des = None
        self.tau_command = np.zeros(n)
        if self.estimator is not None:
            self.estimator.reset()
            self.J = self.estimator.J
        else:
            self.J = np.eye(m, n)
        if type(self.estimator) is WindowedJacobianEstimator:
            self._window, self._jac_python = self.estimator.kernel_args, False
        else:
            self._window = (_EMPTY, np.zeros(K.WIN_COUNT, dtype=np.int64))
            self._jac_python = self.estimator is not None or self._jac_fn is not None
        self._pid_args = (self._F, I, *self._window)
        return self

    @property
    def _saturated(self) -> bool:
        """Whether the last command was beyond 90 % of a torque limit (the anti-windup flag)."""
        return bool(self._I[_kernels.I_SATURATED])

    @property
    def e(self) -> np.ndarray:
        """Task error x_des - x of the last step (m,) [m] (joint space: [rad]), measured."""
        return self._Ev

    @property
    def F(self) -> np.ndarray:
        """Task-space PID force of the last step (m,) [N] (joint space: torque [N m])."""
        return self._S[3].copy()

    @property
    def z(self) -> np.ndarray:
        """Integral of the task error (m,) [m s] (the live array; assigning copies into it)."""
        return self._S[2]

    @z.setter
    def z(self, value):
        self._S[2] = value

    # ---------------------------------------------------------------- one step
    def _update_jacobian(self, meas: Measurement) -> np.ndarray:
        if self.estimator is not None:
            self.J = self.estimator.update(meas.q, meas.x)
        elif self._jac_fn is not None:
            self.J = np.ascontiguousarray(self._jac_fn(meas.q), dtype=float)
        return self.J

    def _reference(self, t: float):
        """The reference (x_des, xd_des, xdd_des) at t.  The first call checks that it returns
        three (m,) arrays; array-likes that are not float64 (m,) arrays (lists, scalars that
        broadcast) are converted on every step from then on."""
        ref = self.reference(t)
        if self._ref_checked and not self._ref_coerce:
            return ref
        m = self.m
        try:
            if len(ref) != 3:
                raise TypeError
            conv = tuple(np.array(np.broadcast_to(np.asarray(r, dtype=float), (m,))) for r in ref)
        except (TypeError, ValueError):
            raise ControlError(f"reference(t) must return (x_des, xd_des, xdd_des), three ({m},) arrays; "
                               f"got {ref!r}") from None
        if not self._ref_checked:
            self._ref_checked = True
            self._ref_coerce = not all(type(r) is np.ndarray and r.dtype == np.float64 and r.shape == (m,)
                                       and r.flags.c_contiguous for r in ref)
        return conv if self._ref_coerce else ref

    def _feedback(self, meas: Measurement):
        """PID force, its joint torque and the step's reference; sets the logged attributes."""
        J = self._update_jacobian(meas)
        ref = self._reference(meas.t)
        x_des = ref[0]
        integral = (_kernels.INTEGRAL_NONE if not self._has_integral else
                    _kernels.INTEGRAL_HOLD if self._saturated else _kernels.INTEGRAL_RUN)
        tau = np.empty(self.n)
        _kernels.task_pid_law(J, meas.q, meas.qd, meas.x, x_des, ref[1], self._posture(meas), self._P, self._S[:4],
                              integral, tau, self._work)
        self.x_des = x_des
        return tau, J, ref, self._Ev, self._EDv

    def _finish(self, tau: np.ndarray, t: float) -> np.ndarray:
        """Add perturbation and noise, saturate (in place on tau, a float64 (n,) array); record
        saturation for the anti-windup."""
        p = self.perturbation
        if type(p) is PerturbationTorque:
            omega, phase, amp = p._omega, p.phases, p.amplitude
        else:
            omega = phase = amp = _EMPTY
            if p is not None:
                tau += p(t)
        noise = self._rng.uniform(-self.torque_noise, self.torque_noise, self.n) if self.torque_noise else _EMPTY
        self._I[_kernels.I_SATURATED] = _kernels.finish_torque(tau, omega, phase, amp, float(t), noise,
                                                                      self._limit, self._inv_limit, self._sat_code)
        self.tau_command = tau
        return tau

    def _posture(self, meas: Measurement) -> np.ndarray:
        """The null-space posture q_null (n,) (the first measured q unless set), empty without null space."""
        if not self._null:
            return _EMPTY
        if self.q_null is None:
            self.q_null = np.array(meas.q, dtype=float)
        return self.q_null

    def _edges(self, meas: Measurement):
        """The Python part of a fused step: (t, reference, J, perturbation torque, noise), in this order of
        evaluation (the Jacobian only when it does not come from the windowed estimator)."""
        J = self._update_jacobian(meas) if self._jac_python else self.J
        t = float(meas.t)
        ref = self._reference(t)
        if self._pert_call:
            extra = np.ascontiguousarray(np.broadcast_to(np.asarray(self.perturbation(t), dtype=float), (self.n,)))
        else:
            extra = _EMPTY
        noise = self._rng.uniform(-self.torque_noise, self.torque_noise, self.n) if self.torque_noise else _EMPTY
        return t, ref, J, extra, noise

    def command(self, meas: Measurement) -> np.ndarray:
        """Torque (n,) [N m] for the measurement (q, qd, x at t); see the module docstring."""
        if not self.fused:
            return self.command_composed(meas)
        t, ref, J, extra, noise = self._edges(meas)
        tau = np.empty(self.n)
        _step_kernels.pid_step(meas.q, meas.qd, meas.x, t, ref[0], ref[1], self._posture(meas), J, extra, noise, tau,
                          *self._pid_args)
        self.x_des = ref[0]
        self.tau_command = tau
        return tau

    def command_composed(self, meas: Measurement) -> np.ndarray:
        """:meth:`command` as a composition of the separate kernels (the Jacobian estimator's update,
        :func:`~mfid.control._kernels.task_pid_law`, :func:`~mfid.control._kernels.finish_torque`): the
        readable reference of the fused step, on the same state."""
        tau, _, _, _, _ = self._feedback(meas)
        return self._finish(tau, meas.t)

