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
state: for the linear basis and small n every entry is a bilinear form in
v = [1, q, qd, qdd, tanh(qd/w)], so vec(Y) = B (v kron v) is one dense product (6 us for
planar2); otherwise precomputed gather/scatter index arrays (about 15 numpy calls, 25 us for
n = 7); no per-call allocation of Y.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg.blas import dsymm as _dsymm
from scipy.linalg.blas import dsyrk as _dsyrk

from mfid.control.jacobian import ControlError, inv_spd
from mfid.control.task_pid import TaskSpacePID
from mfid.estimators.rls import RecursiveLeastSquares
from mfid.plant import Measurement
from mfid.regressors.dynamics_informed import DynamicsInformedRegressor

__all__ = ["FastRegressor", "ModelFreeCTC", "ForgettingRLS", "RLS_KINDS"]

RLS_KINDS = ("periodic-floor", "floor")

_BILINEAR_MAX_ENTRIES = 20_000  # dense bilinear path of FastRegressor up to this size of B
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
    it to keep it).  The linear basis ``[1, q]`` has constant dphi and uses a pure gather/scatter
    path; other bases evaluate phi and dphi through the basis (one batched call) first.
    No input checks (hot path): shapes must be (n,).
    """

    def __init__(self, regressor: DynamicsInformedRegressor):
        if not isinstance(regressor, DynamicsInformedRegressor):
            raise ControlError(f"FastRegressor needs a DynamicsInformedRegressor, got {type(regressor).__name__}")
        self.reg = regressor
        n, pb, p = regressor.n, regressor.basis.p, regressor.p
        self.n, self.p, self.pb = n, p, pb
        ia, ib, off = regressor._ia, regressor._ib, regressor._off
        nu = ia.size
        self._ia, self._ib = ia, ib
        self._fac = np.where(off, 2.0, 1.0)
        self.linear = regressor.basis.spec == "linear"
        blocks = regressor.blocks
        self._Y = np.zeros((n, p))
        self._Yf = self._Y.reshape(-1)
        # source vector layout: [U (n*pb) | -w/2 (nu) | qd (n) | q (n) | phi (pb) | tanh (n) | 1]
        o_U, o_w = 0, n * pb
        o_qd = o_w + nu
        o_q = o_qd + n
        o_phi = o_q + n
        o_th = o_phi + pb
        o_one = o_th + n
        self._src = np.zeros(o_one + 1)
        self._src[o_one] = 1.0
        self._o = dict(U=o_U, w=o_w, qd=o_qd, q=o_q, phi=o_phi, th=o_th, one=o_one)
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
        self._t1, self._s1 = np.array(tgt1, dtype=np.intp), np.array(src1, dtype=np.intp)
        self._t2, self._s2 = np.array(tgt2, dtype=np.intp), np.array(src2, dtype=np.intp)
        self._U = self._src[o_U:o_w].reshape(n, pb)
        self._mw = self._src[o_w:o_qd]
        self._sqd = self._src[o_qd:o_q]
        self._sq = self._src[o_q:o_phi]
        self._sphi = self._src[o_phi:o_th]
        self._sth = self._src[o_th:o_one]
        self._has_coulomb = "coulomb" in blocks
        self._width = regressor.coulomb_width
        self._wbuf = np.empty(nu)
        self._tmp = np.empty((n, pb))
        if not self.linear and "M" in blocks:
            self._M0, self._M1 = blocks["M"].start, blocks["M"].stop
        self._q2 = np.empty((1, n))
        self._bilinear = None
        if self.linear:
            self._setup_bilinear()

    def _setup_bilinear(self):
        """Linear basis: every entry of Y is a bilinear form in v = [1, q, qd, qdd, tanh(qd/w)],
        so ``vec(Y) = B (v kron v)``; for small problems one dense product (B (n p, L^2)) beats
        the scatter path."""
        n, p, o = self.n, self.p, self._o
        L = 1 + 3 * n + (n if self._has_coulomb else 0)
        if n * p * L * L > _BILINEAR_MAX_ENTRIES:
            return
        iq, iqd, iqdd, ith = 1, 1 + n, 1 + 2 * n, 1 + 3 * n

        def phi_index(k):
            return 0 if k == 0 else iq + k - 1

        terms = {}  # src index -> [(i1, i2, coef)]
        for j in range(n):
            for k in range(self.pb):
                t = [(iqdd + j, phi_index(k), 1.0)]
                if k >= 1:
                    t.append((iqd + j, iqd + k - 1, 1.0))
                terms[o["U"] + j * self.pb + k] = t
        for u, (a, b) in enumerate(zip(self._ia, self._ib)):
            terms[o["w"] + u] = [(iqd + a, iqd + b, -0.5 * self._fac[u])]
        for j in range(n):
            terms[o["qd"] + j] = [(0, iqd + j, 1.0)]
            terms[o["q"] + j] = [(0, iq + j, 1.0)]
            terms[o["th"] + j] = [(0, ith + j, 1.0)]
        for k in range(self.pb):
            terms[o["phi"] + k] = [(0, phi_index(k), 1.0)]
        terms[o["one"]] = [(0, 0, 1.0)]
        B = np.zeros((n * p, L * L))
        for tgt, src in ((self._t1, self._s1), (self._t2, self._s2)):
            for t, s_ in zip(tgt.tolist(), src.tolist()):
                for i1, i2, c in terms[s_]:
                    B[t, i1 * L + i2] += c
        self._bilinear = B
        self._v = np.zeros(L)
        self._v[0] = 1.0
        self._vv = np.empty((L, L))
        self._vvf = self._vv.reshape(-1)
        self._vq = self._v[iq:iqd]
        self._vqd = self._v[iqd:iqdd]
        self._vqdd = self._v[iqdd:ith]
        self._vth = self._v[ith:]

    def __call__(self, q, qd, qdd) -> np.ndarray:
        """Y(q, qd, qdd) (n, p) for one state (rad, rad/s, rad/s^2): the live buffer."""
        if self._bilinear is not None:
            self._vq[:] = q
            self._vqd[:] = qd
            self._vqdd[:] = qdd
            if self._has_coulomb:
                np.tanh(qd / self._width, out=self._vth)
            np.multiply.outer(self._v, self._v, out=self._vv)
            self._bilinear.dot(self._vvf, out=self._Yf)
            return self._Y
        src, n = self._src, self.n
        if self.linear:
            phi = self._sphi
            phi[0] = 1.0
            phi[1:] = q
            U = self._U  # U[j, k] = qdd_j phi_k + qd_j s_k, s = dphi qd = [0, qd]
            np.multiply.outer(qdd, phi, out=U)
            np.multiply.outer(qd, qd, out=self._tmp[:, :n])
            U[:, 1:] += self._tmp[:, :n]
        else:
            self._q2[0] = q
            phi_b, dphi_b = self.reg.basis._phi_dphi_batch(self._q2)
            phi, dphi = phi_b[0], dphi_b[0]  # (pb,), (pb, n)
            self._sphi[:] = phi
            s = dphi @ qd
            U = self._U
            np.multiply.outer(qdd, phi, out=U)
            np.multiply.outer(qd, s, out=self._tmp)
            U += self._tmp
        w = self._wbuf
        np.multiply(qd[self._ia], qd[self._ib], out=w)
        np.multiply(w, self._fac, out=w)
        np.multiply(w, -0.5, out=self._mw)
        self._sqd[:] = qd
        self._sq[:] = q
        if self._has_coulomb:
            np.tanh(qd / self._width, out=self._sth)
        Yf = self._Yf
        if not self.linear and "M" in self.reg.blocks:
            self._Y[:, self._M0:self._M1] = 0.0  # the dense term below is added, not assigned
        Yf[self._t1] = src[self._s1]
        if self._t2.size:
            Yf[self._t2] += src[self._s2]
        if not self.linear and "M" in self.reg.blocks:
            # -1/2 w_u dphi[k, i] on every (i, u, k) of the M block (dense for non-linear bases)
            nu, pb = w.size, self.pb
            YM = self._Y[:, self._M0:self._M1].reshape(n, nu, pb)
            YM += self._mw[None, :, None] * dphi.T[:, None, :]
        return self._Y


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
    Per-sample shapes are not checked (hot path).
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
        self._A = np.empty((p, n))
        self._B = np.empty((n, p))
        self._BtB = np.empty((p, p))
        self._Linv = np.zeros((n, n))
        self._z = np.empty(n)
        self._eye_p = np.eye(p)
        self._lamI = self.lam * np.eye(n)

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
            Y = np.asarray(Y, dtype=float)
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
        Ps, lam, sig = self._Ps, self.lam, self._sigma
        if self._blas:
            A = _dsymm(1.0, Ps, Y.T, side=0, lower=0)  # P_s Y^T from the upper triangle
        else:
            A = self._A
            Ps.dot(Y.T, out=A)  # P_s Y^T   (P = sig P_s)
        S_s = Y.dot(A)
        e = tau - Y.dot(self._theta)
        n = S_s.shape[0]
        self.n_samples_ += 1
        # S = lam I + sig S_s = L L^T; R = sqrt(sig) L^-1 so that B = R (Y P_s) gives P_s - B^T B
        if n == 2:
            (a, b), (_, d) = S_s.tolist()
            l11 = math.sqrt(lam + sig * a)
            l21 = sig * b / l11
            l22 = math.sqrt(lam + sig * d - l21 * l21)
            i11, i22 = 1.0 / l11, 1.0 / l22
            i21 = -l21 * i11 * i22
            e0, e1 = e.tolist()
            z0, z1 = i11 * e0, i21 * e0 + i22 * e1
            stat = z0 * z0 + z1 * z1
            if self.recall_threshold is not None and self._gate(stat, sig * (a + d), n):
                return False
            Linv = self._Linv
            Linv[0, 0], Linv[1, 0], Linv[1, 1] = i11, i21, i22
            z = self._z
            z[0], z[1] = z0, z1
        else:
            L = np.linalg.cholesky(self._lamI + sig * S_s)
            Linv = np.linalg.inv(L)
            z = Linv.dot(e)
            if self.recall_threshold is not None and self._gate(float(z.dot(z)), sig * float(np.trace(S_s)), n):
                return False
        # theta += P Y^T S^-1 e = sig A L^-T L^-1 e
        self._theta += A.dot(Linv.T.dot(z)) * sig
        Linv.dot(A.T, out=self._B)  # L^-1 Y P_s
        B = self._B
        if self._blas:  # upper triangle of P_s - sig B^T B, in place
            _dsyrk(-sig, B.T, beta=1.0, c=Ps, trans=0, lower=0, overwrite_c=1)
        else:
            np.dot(B.T, B, out=self._BtB)  # symmetric rank-n product
            self._BtB *= sig
            Ps -= self._BtB
        sig /= lam
        if sig > 1e8:
            Ps *= sig
            sig = 1.0
        self._sigma = sig
        self.n_updates_ += 1
        if lam < 1.0 and self.n_updates_ % self.floor_every == 0:
            self._floor()
        return True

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
        """True if the sample is skipped by adaptive recall."""
        self._since += 1
        m = self.recall_max_interval
        if stat <= self.recall_threshold and (m is None or self._since < m):
            u = self.recall_uncertainty
            if u is None or trace_s <= u * n * self.lam:
                return True
        self._since = 0
        return False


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
        p_max, which at lam = 0.98 they do within a few steps; measured single-threaded 74 us vs
        16 us per update for planar2 (p = 18), 6.5 ms vs 0.42 ms for a 7-DoF arm (p = 308)).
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
        self._prev = None  # (q, qd) filtered, of the previous step
        self._filtered = self.regression_cutoff_hz is not None
        self._inv_dt = 1.0 / self.dt
        self._lp_q = _LowPass(self.dt, self.regression_cutoff_hz)
        self._lp_qd = _LowPass(self.dt, self.regression_cutoff_hz)
        self._lp_tau = _LowPass(self.dt, self.regression_cutoff_hz)
        self._J_prev = None
        self._Jdot = np.zeros((self.m, n))
        self._a_jdot = None if self.jdot_cutoff_hz is None else \
            self.dt / (self.dt + 1.0 / (2 * math.pi * self.jdot_cutoff_hz))
        self.rls_updated = False
        self.tau_model = np.zeros(n)
        self.qdd_ref = np.zeros(n)
        self.n_rls_updates = 0
        self._qdd_meas = np.zeros(n)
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
            self._prev = (np.array(q, dtype=float), np.array(qd, dtype=float))
            self.rls_updated = False
            return
        q0, qd0 = self._prev
        qdd = self._qdd_meas
        np.subtract(qd, qd0, out=qdd)
        qdd *= self._inv_dt
        q0 += q
        q0 *= 0.5
        qd0 += qd
        qd0 *= 0.5
        Y = self.fast(q0, qd0, qdd)  # mid-interval state, mean acceleration
        self.rls_updated = bool(self.rls.update(Y, tau))
        if self.rls_updated:
            self.n_rls_updates += 1
            self._theta = self.rls.theta
        q0[...] = q
        qd0[...] = qd

    # ---------------------------------------------------------------- control
    def _reference_acceleration(self, meas, J, ref, e, ed) -> np.ndarray:
        a = ref[2]
        if self.kp_acc or self.kd_acc:
            a = a + self.kp_acc * e + self.kd_acc * ed
        if self.space == "joint":
            return a
        if self._a_jdot is not None:
            if self._J_prev is None:
                self._J_prev = J.copy()
                self._dJ = np.empty_like(J)
            else:  # Jdot <- Jdot + a_f ((J - J_prev) / dt - Jdot)
                dJ = self._dJ
                np.subtract(J, self._J_prev, out=dJ)
                dJ *= self._a_jdot / self.dt
                self._Jdot *= 1.0 - self._a_jdot
                self._Jdot += dJ
                self._J_prev[...] = J
            a = a - self._Jdot.dot(meas.qd)
        # damped pseudo-inverse applied to a: J^T (J J^T + d^2 I)^-1 a
        JJt = J.dot(J.T)
        JJt.flat[:: self.m + 1] += self.pinv_damping**2
        return J.T.dot(inv_spd(JJt).dot(a))

    def command(self, meas: Measurement) -> np.ndarray:
        """tau = Y(q, qd, qdd_ref) theta + J^T F (+ perturbation), saturated: (n,) [N m]."""
        self._learn(meas)
        tau, J, ref, e, ed = self._feedback(meas)
        qdd_ref = self._reference_acceleration(meas, J, ref, e, ed)
        Y = self.fast(meas.q, meas.qd, qdd_ref)
        tau_model = Y @ self._theta
        self.tau_model, self.qdd_ref = tau_model, qdd_ref
        return self._finish(tau + tau_model, meas.t)
