"""Model-free computed-torque control (the seed paper's eq. 11) with an online-learned model.

    tau = M(q) qdd_ref + C(q, qd) qd + D qd + K q + G(q) + J^T F            [N m]
        = Y(q, qd, qdd_ref) theta + J^T F

with the kinematics-free dynamics-informed regressor Y (M symmetric, C from M by Christoffel
symbols, constant D and K, G on a basis; :mod:`mfid.regressors.dynamics_informed`), theta
learned online by recursive least squares (forgetting factor lam, default 0.98 as in the paper;
optional adaptive recall), and J^T F the task-space PID of :mod:`mfid.control.task_pid` with the
same gains as the PID baselines.

The RLS is exponential forgetting with the information floor of
:class:`~mfid.estimators.rls.RecursiveLeastSquares` (``rls="floor"`` uses that class itself).
The default :class:`ForgettingRLS` applies the floor every K updates instead of every step: at
lam = 0.98 (50 ms of memory) most of the p directions are unexcited, so the library's floor step
(an O(p^3) solve) runs on every step and costs 124 ms per step for a 7-DoF arm (p = 308) with
two BLAS threads on this machine.  Directional forgetting (O(n p^2), tried) keeps stale
information in directions excited earlier and tracks the *local* linear-basis model about 8x
worse on paper-b.

Regression data (what a real robot has): at step k the plant reports q_k, qd_k and the torque
tau_(k-1) applied (zero-order hold) over [t_(k-1), t_k).  The RLS gets

    Y(q_mid, qd_mid, (qd_k - qd_(k-1)) / dt) theta = tau_(k-1),   q_mid = (q_k + q_(k-1)) / 2, ...

(mid-interval state, mean acceleration: consistent to O(dt^2)).  With noisy measurements the
signals q, qd, tau may first pass the same causal first-order low-pass (``regression_cutoff_hz``),
which keeps the regression consistent while cutting the noise of the differentiated qd.

Desired joint acceleration.  Joint space: ``qdd_ref = qdd_des + kp_acc e + kd_acc ed``.  Task space,
through the estimated Jacobian J (damped pseudo-inverse J^+)::

    qdd_ref = J^+ (xdd_des + kp_acc e + kd_acc ed - Jdot qd)

with Jdot from the finite difference of successive estimates, low-passed at ``jdot_cutoff_hz``.
The default ``kp_acc = kd_acc = 0`` makes the model term a pure feedforward (the paper's eq. 11:
the feedback is J^T F alone, so "same P and D gains" compares like with like); positive values
give the classical CTC outer loop on top.

:class:`FastRegressor` reproduces ``DynamicsInformedRegressor.regressor(q, qd, qdd)`` for one
state by one compiled gather/scatter from precomputed index arrays; no per-call allocation of Y.
The per-step numerics (Jacobian window, PID law, regressor, small-p RLS, qdd_ref) are compiled
kernels of :mod:`mfid.control._kernels`.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg.blas import dsymm as _dsymm
from scipy.linalg.blas import dsyrk as _dsyrk

from mfid.control import _kernels
from mfid.control.jacobian import ControlError
from mfid.control.task_pid import TaskSpacePID
from mfid.estimators.rls import RecursiveLeastSquares
from mfid.plant import Measurement
from mfid.regressors.dynamics_informed import DynamicsInformedRegressor

__all__ = ["FastRegressor", "ModelFreeCTC", "ForgettingRLS", "RLS_KINDS"]

RLS_KINDS = ("periodic-floor", "floor")

_EMPTY, _EMPTY2 = np.zeros(0), np.zeros((0, 0))  # "absent" array arguments of the kernels
_BLAS_MIN_P = 64  # ForgettingRLS: BLAS symmetric (upper-triangle) path from this many parameters


_THREAD_SETTERS = None


def _blas_thread_setters() -> list:
    """``openblas_set_num_threads_local`` of the OpenBLAS builds bundled with numpy and scipy
    (found once; empty if absent).  The setting is per calling thread and is restored after use."""
    global _THREAD_SETTERS
    if _THREAD_SETTERS is None:
        import ctypes
        from pathlib import Path

        import scipy

        found = []
        for mod, folder in ((np, "numpy.libs"), (scipy, "scipy.libs")):
            for lib in sorted((Path(mod.__file__).parent.parent / folder).glob("*openblas*.so*")):
                try:
                    f = ctypes.CDLL(str(lib)).openblas_set_num_threads_local
                except (OSError, AttributeError):
                    continue
                f.restype, f.argtypes = ctypes.c_int, [ctypes.c_int]
                found.append(f)
        _THREAD_SETTERS = found
    return _THREAD_SETTERS


def _sym_upper(A: np.ndarray) -> np.ndarray:
    """Symmetric matrix from the upper triangle of A."""
    U = np.triu(A)
    return U + np.triu(A, 1).T


class FastRegressor:
    """Single-state evaluation of a :class:`DynamicsInformedRegressor`, equal to its
    ``regressor(q, qd, qdd)`` (n, p) to rounding.

    ``__call__(q, qd, qdd)`` returns the live (n, p) buffer (overwritten by the next call: copy
    it to keep it).  One compiled gather/scatter (:func:`mfid.control._kernels.dynamics_regressor`)
    from precomputed index arrays; the linear basis ``[1, q]`` has constant dphi, other bases
    evaluate phi and dphi through the basis (one batched numpy call) first.  Inputs: float64
    arrays of shape (n,) (a wrong size raises ControlError; no other checks, hot path).
    """

    def __init__(self, regressor: DynamicsInformedRegressor):
        if not isinstance(regressor, DynamicsInformedRegressor):
            raise ControlError(f"FastRegressor needs a DynamicsInformedRegressor, got {type(regressor).__name__}")
        self.reg = regressor
        n, pb, p = regressor.n, regressor.basis.p, regressor.p
        self.n, self.p, self.pb = n, p, pb
        ia, ib, off = regressor._ia, regressor._ib, regressor._off
        nu = ia.size
        self.linear = regressor.basis.spec == "linear"
        blocks = regressor.blocks
        self._Y = np.zeros((n, p))
        # source vector layout: [U (n*pb) | -w/2 (nu) | qd (n) | q (n) | phi (pb) | tanh (n) | 1]
        o_U, o_w = 0, n * pb
        o_qd = o_w + nu
        o_q = o_qd + n
        o_phi = o_q + n
        o_th = o_phi + pb
        o_one = o_th + n
        self._src = np.zeros(o_one + 1)
        self._src[o_one] = 1.0
        tgt1, src1 = [], []  # assigned
        tgt2, src2 = [], []  # added on top (overlaps)
        if "M" in blocks:
            c0 = blocks["M"].start
            for u in range(nu):
                a, b = ia[u], ib[u]
                for k in range(pb):
                    col = c0 + u * pb + k
                    tgt1.append(a * p + col)
                    src1.append(o_U + b * pb + k)
                    if off[u]:
                        tgt1.append(b * p + col)
                        src1.append(o_U + a * pb + k)
            if self.linear:  # -1/2 w_u dphi[k, i], dphi[k, i] = 1 iff k == i + 1
                assigned = set(tgt1)
                for i in range(n):
                    for u in range(nu):
                        t = i * p + c0 + u * pb + (i + 1)
                        (tgt2 if t in assigned else tgt1).append(t)
                        (src2 if t in assigned else src1).append(o_w + u)
        for name, o in (("D", o_qd), ("K", o_q)):
            if name in blocks:
                c0 = blocks[name].start
                for u in range(nu):
                    tgt1.append(ia[u] * p + c0 + u)
                    src1.append(o + ib[u])
                    if off[u]:
                        tgt1.append(ib[u] * p + c0 + u)
                        src1.append(o + ia[u])
        if "G" in blocks:
            c0 = blocks["G"].start
            for i in range(n):
                for k in range(pb):
                    tgt1.append(i * p + c0 + i * pb + k)
                    src1.append(o_phi + k)
        if "coulomb" in blocks:
            c0 = blocks["coulomb"].start
            for i in range(n):
                tgt1.append(i * p + c0 + i)
                src1.append(o_th + i)
        if "offset" in blocks:
            c0 = blocks["offset"].start
            for i in range(n):
                tgt1.append(i * p + c0 + i)
                src1.append(o_one)
        if len(set(tgt1)) != len(tgt1) or len(set(tgt2)) != len(tgt2):  # pragma: no cover - construction bug
            raise RuntimeError("FastRegressor: overlapping scatter targets")
        self._t1, self._s1 = np.array(tgt1, dtype=np.int64), np.array(src1, dtype=np.int64)
        self._t2, self._s2 = np.array(tgt2, dtype=np.int64), np.array(src2, dtype=np.int64)
        has_m = "M" in blocks
        m0, m1 = (blocks["M"].start, blocks["M"].stop) if has_m else (0, 0)
        header = np.zeros(_kernels.REG_HEADER, dtype=np.int64)
        header[[_kernels.REG_N, _kernels.REG_PB, _kernels.REG_NU, _kernels.REG_N1, _kernels.REG_N2, _kernels.REG_M0,
                _kernels.REG_M1, _kernels.REG_LINEAR, _kernels.REG_COULOMB]] = (
            n, pb, nu, self._t1.size, self._t2.size, m0, m1, self.linear, "coulomb" in blocks)
        self._idx = np.concatenate([header, np.asarray(ia, dtype=np.int64), np.asarray(ib, dtype=np.int64),
                                    self._t1, self._s1, self._t2, self._s2])
        self._width = float(regressor.coulomb_width)
        self._q2 = np.empty((1, n))

    def __call__(self, q, qd, qdd) -> np.ndarray:
        """Y(q, qd, qdd) (n, p) for one state (rad, rad/s, rad/s^2): the live buffer."""
        phi, dphi = self._basis(q)
        _kernels.dynamics_regressor(q, qd, qdd, phi, dphi, self._idx, self._src, self._Y, self._width, _EMPTY, _EMPTY)
        return self._Y

    def _basis(self, q):
        """(phi (pb,), dphi (pb, n)) at q for the kernel; empty for the linear basis (built there)."""
        if self.linear:
            return _EMPTY, _EMPTY2
        self._q2[0] = q
        phi_b, dphi_b = self.reg.basis._phi_dphi_batch(self._q2)
        return phi_b[0], dphi_b[0]


class ForgettingRLS:
    """Exponentially weighted RLS (the library's Kalman form) with the information floor applied
    in catch-up form every ``floor_every`` updates instead of on every step.

    Per sample ``Y`` (n, p), ``tau`` (n,), with ``S = lam I + Y P Y^T`` and ``e = tau - Y theta``::

        theta <- theta + P Y^T S^-1 e          P <- (P - P Y^T S^-1 Y P) / lam

    and every K = ``floor_every`` updates ``H <- H + (1 - lam^K) I / p_max``, i.e.
    ``P <- P (I + (1 - lam^K) P / p_max)^-1`` (Salgado, Goodwin and Middleton's floor
    ``H <- lam H + (1 - lam) I / p_max + Y^T Y`` summed over K steps).  Unexcited directions grow at
    most by lam^-K between floors (K = 50, lam = 0.98: 2.7x), so every eigenvalue of P stays below
    about ``lam^-K p_max``.  :class:`~mfid.estimators.rls.RecursiveLeastSquares` applies the floor
    step exactly on every step once the bound is reached, which costs an O(p^3) solve per step
    (it always is reached at lam = 0.98: the local data excite few of the p directions); here it
    costs O(p^3) / K.  The downdate is the symmetric ``P - B^T B`` with ``B = L^-1 Y P`` and
    ``S = L L^T``; ``P = sigma P_s`` makes forgetting a scalar multiply.

    lam in (0, 1]; alpha : P0 = alpha I; p_max : floor level (default trace(P0) = p alpha, as in
    the library); floor_every : K >= 1, or "auto" (default): 50 below 150 parameters, else 100
    (lam = 0.98: growth bound 2.7x and 7.5x; the 7-DoF floor solve takes about 7 ms).  Adaptive recall as in the library: with
    ``recall_threshold = r`` a sample updates only if ``e^T S^-1 e > r``, after
    ``recall_max_interval`` skipped samples, or while ``tr(Y P Y^T) > recall_uncertainty n lam``;
    skipped samples change nothing.  ``update(Y, tau) -> bool``, ``theta``, ``P`` (copies),
    ``predict(Y)``, ``reset()``, ``n_samples_``, ``n_updates_``, ``n_floor_``.
    Below 64 parameters a sample is one compiled call (:func:`mfid.control._kernels.rls_update_small`,
    the full P_s); from 64 on, BLAS on the upper triangle.  After the first sample Y and tau must
    be float64 arrays (hot path; a size other than the first sample's raises ControlError).
    """

    def __init__(self, lam: float = 0.98, *, alpha: float = 1e4, p_max: float | None = None, floor_every="auto",
                 theta0=None, recall_threshold=None, recall_max_interval: int | None = 100,
                 recall_uncertainty: float | None = 1.0):
        if not (isinstance(lam, (int, float)) and 0.0 < lam <= 1.0):
            raise ControlError(f"lam (forgetting factor) must lie in (0, 1], got {lam!r}")
        if not (math.isfinite(alpha) and alpha > 0):
            raise ControlError(f"alpha (initial covariance alpha I) must be > 0, got {alpha!r}")
        if p_max is not None and not (p_max > 0):
            raise ControlError(f"p_max must be > 0 (or None for trace(P0)), got {p_max!r}")
        if not (isinstance(floor_every, str) and floor_every == "auto") and (
                isinstance(floor_every, bool) or not isinstance(floor_every, (int, np.integer)) or floor_every < 1):
            raise ControlError(f"floor_every must be 'auto' or an integer >= 1, got {floor_every!r}")
        if recall_threshold is not None and not (math.isfinite(recall_threshold) and recall_threshold >= 0):
            raise ControlError(f"recall_threshold must be None or >= 0, got {recall_threshold!r}")
        self.lam, self.alpha, self.p_max = float(lam), float(alpha), p_max
        self._floor_setting = floor_every
        self.floor_every = 50 if floor_every == "auto" else int(floor_every)
        self.theta0 = None if theta0 is None else np.asarray(theta0, dtype=float).copy()
        self.recall_threshold = recall_threshold
        self.recall_max_interval = recall_max_interval
        self.recall_uncertainty = recall_uncertainty
        self.reset()

    def reset(self):
        """Back to the prior (theta0 or zeros, P = alpha I); shapes are fixed by the first sample."""
        self._Ps = None
        self._theta = None if self.theta0 is None else self.theta0.copy()
        self._sigma = 1.0
        self.n_samples_ = 0
        self.n_updates_ = 0
        self.n_floor_ = 0
        self._since = 0
        return self

    def _init(self, n: int, p: int):
        # large p: P_s Fortran-ordered with only its upper triangle maintained (BLAS dsymm / dsyrk:
        # half the downdate flops, in place); small p: plain numpy on the full matrix
        self._blas = p >= _BLAS_MIN_P
        self._Ps = np.asfortranarray(self.alpha * np.eye(p)) if self._blas else self.alpha * np.eye(p)
        if self._theta is None:
            self._theta = np.zeros(p)
        elif self._theta.shape != (p,):
            raise ControlError(f"theta0 has shape {self._theta.shape}, the regressor has p = {p} columns")
        self._pmax = self.p_max if self.p_max is not None else p * self.alpha
        if self._floor_setting == "auto":  # the floor's O(p^3) solve every K updates: K grows with p
            self.floor_every = 50 if p < 150 else 100
        self._B = np.empty((n, p))
        self._Linv = np.zeros((n, n))
        self._z = np.empty(n)
        self._eye_p = np.eye(p)
        # settings of the kernels (_kernels.RLS_SETTINGS): lam, adaptive recall on/off, threshold,
        # max interval (inf: none), uncertainty (-1: none)
        self._settings = np.array([
            self.lam, self.recall_threshold is not None,
            0.0 if self.recall_threshold is None else self.recall_threshold,
            np.inf if self.recall_max_interval is None else self.recall_max_interval,
            -1.0 if self.recall_uncertainty is None else self.recall_uncertainty,
        ], dtype=float)

    @property
    def theta(self) -> np.ndarray:
        """Current estimate (p,) (a copy; empty before the first sample unless theta0 was given)."""
        return np.zeros(0) if self._theta is None else self._theta.copy()

    @property
    def P(self) -> np.ndarray | None:
        """Current covariance factor (p, p) (a copy)."""
        if self._Ps is None:
            return None
        return self._sigma * (_sym_upper(self._Ps) if self._blas else self._Ps)

    @property
    def update_fraction_(self) -> float:
        """n_updates_ / n_samples_ (1 without recall)."""
        return self.n_updates_ / max(self.n_samples_, 1)

    def predict(self, Y) -> np.ndarray:
        """Y theta: (..., n, p) -> (..., n)."""
        return np.asarray(Y, dtype=float) @ self._theta

    def update(self, Y: np.ndarray, tau: np.ndarray) -> bool:
        """One sample Y (n, p), tau (n,); returns whether theta and P changed.

        For p >= 64 the BLAS calls run single-threaded (OpenBLAS's per-thread setting, restored
        afterwards): with two threads on a busy 2-core machine a 7-DoF update took 33 ms
        instead of 0.6 ms."""
        if self._Ps is None:
            Y, tau = np.asarray(Y, dtype=float), np.asarray(tau, dtype=float)
            if Y.ndim != 2:
                raise ControlError(f"update expects Y of shape (n, p), got {Y.shape}")
            self._init(*Y.shape)
        if not self._blas:
            return self._update(Y, tau)
        setters = _blas_thread_setters()
        old = [f(1) for f in setters]
        try:
            return self._update(Y, tau)
        finally:
            for f, o in zip(setters, old):
                f(o)

    def _update(self, Y: np.ndarray, tau: np.ndarray) -> bool:
        if not self._blas:  # one compiled call on the full P_s
            return self._record(*_kernels.rls_update_small(self._Ps, self._theta, Y, tau, self._settings,
                                                           self._sigma, self._since))
        Ps, lam, sig = self._Ps, self.lam, self._sigma
        A = _dsymm(1.0, Ps, Y.T, side=0, lower=0)  # P_s Y^T from the upper triangle   (P = sig P_s)
        S_s = Y.dot(A)
        e = tau - Y.dot(self._theta)
        n = S_s.shape[0]
        self.n_samples_ += 1
        # S = lam I + sig S_s = L L^T; R = sqrt(sig) L^-1 so that B = R (Y P_s) gives P_s - B^T B
        Linv, z = self._Linv, self._z
        stat = _kernels.rls_innovation(S_s, e, lam, sig, Linv, z)
        if self.recall_threshold is not None and self._gate(stat, sig * float(np.trace(S_s)), n):
            return False
        # theta += P Y^T S^-1 e = sig A L^-T L^-1 e
        self._theta += A.dot(Linv.T.dot(z)) * sig
        Linv.dot(A.T, out=self._B)  # L^-1 Y P_s
        _dsyrk(-sig, self._B.T, beta=1.0, c=Ps, trans=0, lower=0, overwrite_c=1)  # upper triangle of P_s - sig B^T B
        sig /= lam
        if sig > 1e8:
            Ps *= sig
            sig = 1.0
        self._sigma = sig
        return self._updated()

    def _updated(self) -> bool:
        """Count an update; apply the floor every ``floor_every`` of them."""
        self.n_updates_ += 1
        if self.lam < 1.0 and self.n_updates_ % self.floor_every == 0:
            self._floor()
        return True

    def _record(self, updated: bool, sigma: float, since: int) -> bool:
        """Book-keeping after a compiled sample (:func:`mfid.control._kernels.rls_update_small`)."""
        self.n_samples_ += 1
        self._sigma, self._since = sigma, since
        return self._updated() if updated else False

    def _floor(self):
        """P <- P (I + g P)^-1, g = (1 - lam^K) / p_max, symmetrized."""
        g = (1.0 - self.lam ** self.floor_every) / self._pmax
        P = (_sym_upper(self._Ps) if self._blas else self._Ps) * self._sigma
        Pn = np.linalg.solve(self._eye_p + g * P, P)
        Pn = 0.5 * (Pn + Pn.T)
        self._Ps = np.asfortranarray(Pn) if self._blas else Pn
        self._sigma = 1.0
        self.n_floor_ += 1

    def _gate(self, stat: float, trace_s: float, n: int) -> bool:
        """True if the sample is skipped by adaptive recall (:func:`mfid.control._kernels.recall_gate`)."""
        _, _, thr, max_interval, uncertainty = self._settings
        skip, self._since = _kernels.recall_gate(stat, trace_s, n, self.lam, thr, max_interval, uncertainty,
                                                 self._since)
        return skip


class _LowPass:
    """Causal first-order low-pass y += a (x - y), a = dt / (dt + 1 / (2 pi fc)); y starts at x."""

    def __init__(self, dt: float, cutoff_hz: float | None):
        self.a = 1.0 if cutoff_hz is None else dt / (dt + 1.0 / (2 * math.pi * cutoff_hz))
        self.y = None

    def __call__(self, x: np.ndarray) -> np.ndarray:
        if self.y is None:
            self.y = np.array(x, dtype=float)
        elif self.a == 1.0:
            self.y[...] = x
        else:
            self.y += self.a * (x - self.y)
        return self.y


class ModelFreeCTC(TaskSpacePID):
    """Model-free CTC (eq. 11); see the module docstring.  ``command(meas) -> tau`` (n,) [N m].

    Takes every :class:`~mfid.control.task_pid.TaskSpacePID` argument (reference, kp, kd, ki, dt,
    n, m, space, jacobian, alpha, eps, torque_limit, perturbation, ...) for the J^T F term, plus:

    lam : RLS forgetting factor in (0, 1] (default 0.98: memory dt / (1 - lam) = 50 ms at 1 kHz).
    basis, damping, stiffness, coulomb : the dynamics-informed regressor (default "linear" with D).
    rls : "periodic-floor" (default: :class:`ForgettingRLS`, the information floor applied every
        ``floor_every`` updates) or "floor" (:class:`~mfid.estimators.rls.RecursiveLeastSquares`,
        the floor step on every step: an O(p^3) solve per step once unexcited directions reach
        p_max, which at lam = 0.98 they do within a few steps; measured single-threaded 13 us vs
        6 us per update for planar2 (p = 18, the compiled kernel), 6.5 ms vs 0.42 ms for a 7-DoF arm
        (p = 308)).
    alpha_rls : initial covariance P0 = alpha_rls I.  p_max : floor level (default trace(P0)).
    recall_threshold, recall_max_interval : adaptive recall (event-triggered updates); None
        updates every step.
    kp_acc, kd_acc : outer-loop gains of qdd_ref [1/s^2], [1/s] (default 0: feedforward only).
    jdot_cutoff_hz : low-pass of the Jdot estimate (None: drop the Jdot qd term).
    regression_cutoff_hz : common low-pass of the regression signals (None: raw).
    estimator : an object with ``update(Y, tau) -> bool`` and ``theta`` to use instead of the RLS.
    saturation : default "soft" (identity below 80 % of the limit, so the learned torque is applied
        undistorted; "tanh" is available as in the PID).

    Logged attributes after each step (besides the PID's): ``rls_updated`` (bool), ``tau_model``
    (n,) [N m], ``qdd_ref`` (n,) [rad/s^2]; ``rls`` is the estimator, ``regressor`` the
    DynamicsInformedRegressor.
    """

    def __init__(
        self,
        reference,
        kp,
        kd,
        ki=0.0,
        *,
        dt: float,
        n: int,
        lam: float = 0.98,
        basis="linear",
        damping: bool = True,
        stiffness: bool = True,
        coulomb: bool = False,
        alpha_rls: float = 1e4,
        p_max: float | None = None,
        recall_threshold: float | None = None,
        recall_max_interval: int | None = 100,
        kp_acc: float = 0.0,
        kd_acc: float = 0.0,
        jdot_cutoff_hz: float | None = 20.0,
        regression_cutoff_hz: float | None = None,
        rls: str = "periodic-floor",
        floor_every="auto",
        estimator=None,
        saturation: str | None = "soft",
        **pid_options,
    ):
        self.regressor = DynamicsInformedRegressor(n, basis, damping=damping, stiffness=stiffness, coulomb=coulomb)
        self.fast = FastRegressor(self.regressor)
        for name, v in (("kp_acc", kp_acc), ("kd_acc", kd_acc)):
            if not (math.isfinite(v) and v >= 0):
                raise ControlError(f"{name} must be a finite number >= 0, got {v!r}")
        self.kp_acc, self.kd_acc = float(kp_acc), float(kd_acc)
        for name, v in (("jdot_cutoff_hz", jdot_cutoff_hz), ("regression_cutoff_hz", regression_cutoff_hz)):
            if v is not None and not (math.isfinite(v) and 0 < v < 0.5 / dt):
                raise ControlError(f"{name} must be None or in (0, {0.5 / dt:g}) Hz (Nyquist), got {v!r}")
        self.jdot_cutoff_hz = jdot_cutoff_hz
        self.regression_cutoff_hz = regression_cutoff_hz
        self.rls_kind = rls if estimator is None else type(estimator).__name__
        if estimator is None:
            if rls == "periodic-floor":
                estimator = ForgettingRLS(lam, alpha=alpha_rls, p_max=p_max, floor_every=floor_every,
                                          recall_threshold=recall_threshold, recall_max_interval=recall_max_interval)
            elif rls == "floor":
                estimator = RecursiveLeastSquares(
                    lam, alpha=alpha_rls, p_max=p_max, recall_threshold=recall_threshold,
                    recall_max_interval=recall_max_interval, dt=dt,
                )
            else:
                raise ControlError(f"unknown rls {rls!r}: expected one of {RLS_KINDS} or an estimator object")
        elif not (hasattr(estimator, "update") and hasattr(estimator, "theta")):
            raise ControlError("estimator must have update(Y, tau) -> bool and a theta attribute")
        self.rls = estimator
        super().__init__(reference, kp, kd, ki, dt=dt, n=n, saturation=saturation, **pid_options)

    def reset(self):
        super().reset()
        n, p = self.n, self.regressor.p
        if hasattr(self.rls, "reset"):
            self.rls.reset()
        self._theta = np.zeros(p)
        self._prev = None  # (2, n): [q, qd] (filtered) of the previous step
        self._mid = np.zeros((3, n))  # regression sample: mid-interval q, qd and mean qdd
        self._mq, self._mqd, self._mqdd = self._mid
        self._filtered = self.regression_cutoff_hz is not None
        self._inv_dt = 1.0 / self.dt
        self._lp_q = _LowPass(self.dt, self.regression_cutoff_hz)
        self._lp_qd = _LowPass(self.dt, self.regression_cutoff_hz)
        self._lp_tau = _LowPass(self.dt, self.regression_cutoff_hz)
        self._J_prev = np.zeros((self.m, n))
        self._jdot_started = False
        self._Jdot = np.zeros((self.m, n))
        self._a_jdot = None if self.jdot_cutoff_hz is None else \
            self.dt / (self.dt + 1.0 / (2 * math.pi * self.jdot_cutoff_hz))
        a_f = 0.0 if self._a_jdot is None else self._a_jdot  # Jdot <- (1 - a_f) Jdot + a_f / dt (J - J_prev)
        self._c_new, self._c_old, self._d2 = a_f / self.dt, 1.0 - a_f, self.pinv_damping**2
        self.rls_updated = False
        self.tau_model = np.zeros(n)
        self.qdd_ref = np.zeros(n)
        self.n_rls_updates = 0
        return self

    @property
    def theta(self) -> np.ndarray:
        """Current model parameters (p,) (a copy)."""
        return self._theta.copy()

    # ---------------------------------------------------------------- learning
    def _learn(self, meas: Measurement):
        """One RLS sample from the interval just ended (module docstring)."""
        if self._filtered:
            q, qd, tau = self._lp_q(meas.q), self._lp_qd(meas.qd), self._lp_tau(meas.tau)
        else:
            q, qd, tau = meas.q, meas.qd, meas.tau
        if self._prev is None:
            self._prev = np.array([q, qd], dtype=float)
            self.rls_updated = False
            return
        rls, fast = self.rls, self.fast
        if fast.linear and type(rls) is ForgettingRLS and rls._Ps is not None and not rls._blas:
            # the same three steps as below, in one compiled call
            self.rls_updated = rls._record(*_kernels.regression_step(
                self._prev, q, qd, tau, self._inv_dt, self._mid, _EMPTY, _EMPTY2, fast._idx, fast._src, fast._Y,
                fast._width, rls._Ps, rls._theta, rls._settings, rls._sigma, rls._since))
        else:
            _kernels.midpoint_sample(self._prev, q, qd, self._mid, self._inv_dt)
            Y = fast(self._mq, self._mqd, self._mqdd)  # mid-interval state, mean acceleration
            self.rls_updated = bool(rls.update(Y, tau))
        if self.rls_updated:
            self.n_rls_updates += 1
            # the live estimate of ForgettingRLS (changed only by its updates) spares a copy per step
            self._theta = self.rls._theta if type(self.rls) is ForgettingRLS else np.asarray(self.rls.theta, float)

    # ---------------------------------------------------------------- control
    def command(self, meas: Measurement) -> np.ndarray:
        """tau = Y(q, qd, qdd_ref) theta + J^T F (+ perturbation), saturated: (n,) [N m]."""
        self._learn(meas)
        tau, J, ref, e, ed = self._feedback(meas)
        a = ref[2]
        if self.kp_acc or self.kd_acc:
            a = a + self.kp_acc * e + self.kd_acc * ed
        if self.space == "joint":
            mode = -1
        elif self._a_jdot is None:
            mode = 0
        elif self._jdot_started:
            mode = 2
        else:
            mode, self._jdot_started = 1, True
        fast = self.fast
        phi, dphi = fast._basis(meas.q)
        qdd_ref, tau_model = np.empty(self.n), np.empty(self.n)
        _kernels.model_feedforward(J, self._J_prev, self._Jdot, meas.q, meas.qd, a, mode, self._c_new, self._c_old,
                                   self._d2, phi, dphi, fast._idx, fast._src, fast._Y, fast._width, self._theta,
                                   qdd_ref, tau_model, tau)
        self.tau_model, self.qdd_ref = tau_model, qdd_ref
        return self._finish(tau, meas.t)
