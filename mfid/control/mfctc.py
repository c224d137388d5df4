"""Model-free computed-torque control (the seed paper's eq. 11) with an online-learned model.

    tau = M(q) qdd_ref + C(q, qd) qd + D qd + K q + G(q) + J^T F            [N m]
        = Y(q, qd, qdd_ref) theta + J^T F

with the kinematics-free dynamics-informed regressor Y (M symmetric, C from M by Christoffel
symbols, constant D and K, G on a basis; :mod:`mfid.regressors.dynamics_informed`), theta
learned online by recursive least squares (forgetting factor lam, default 0.98 as in the paper;
optional adaptive recall), and J^T F the task-space PID of :mod:`mfid.control.task_pid` with the
same gains as the PID baselines.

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
state with precomputed index arrays (about 15 numpy calls, no per-call allocation of Y).
"""

from __future__ import annotations

import math

import numpy as np

from mfid.control.jacobian import ControlError
from mfid.control.task_pid import TaskSpacePID
from mfid.estimators.rls import RecursiveLeastSquares
from mfid.plant import Measurement
from mfid.regressors.dynamics_informed import DynamicsInformedRegressor

__all__ = ["FastRegressor", "ModelFreeCTC"]

_BILINEAR_MAX_ENTRIES = 20_000  # dense bilinear path of FastRegressor up to this size of B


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
    alpha_rls : initial covariance P0 = alpha_rls I.  p_max : RLS covariance bound (see
        :class:`~mfid.estimators.rls.RecursiveLeastSquares`).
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
        if estimator is None:
            estimator = RecursiveLeastSquares(
                lam, alpha=alpha_rls, p_max=p_max, recall_threshold=recall_threshold,
                recall_max_interval=recall_max_interval, dt=dt,
            )
        elif not (hasattr(estimator, "update") and hasattr(estimator, "theta")):
            raise ControlError("estimator must have update(Y, tau) -> bool and a theta attribute")
        self._rls_settings = dict(lam=lam, alpha_rls=alpha_rls, p_max=p_max, recall_threshold=recall_threshold,
                                  recall_max_interval=recall_max_interval)
        self.rls = estimator
        super().__init__(reference, kp, kd, ki, dt=dt, n=n, saturation=saturation, **pid_options)

    def reset(self):
        super().reset()
        n, p = self.n, self.regressor.p
        if hasattr(self.rls, "reset"):
            self.rls.reset()
        self._theta = np.zeros(p)
        self._prev = None  # (q, qd) filtered, of the previous step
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
        q = self._lp_q(meas.q)
        qd = self._lp_qd(meas.qd)
        tau = self._lp_tau(meas.tau)
        prev = self._prev
        if prev is None:
            self._prev = (q.copy(), qd.copy())
            self.rls_updated = False
            return
        q0, qd0 = prev
        inv_dt = 1.0 / self.dt
        qdd = self._qdd_meas
        np.subtract(qd, qd0, out=qdd)
        qdd *= inv_dt
        Y = self.fast(0.5 * (q + q0), 0.5 * (qd + qd0), qdd)
        self.rls_updated = bool(self.rls.update(Y, tau))
        if self.rls_updated:
            self.n_rls_updates += 1
            self._theta = np.asarray(self.rls.theta, dtype=float)
        q0[...] = q
        qd0[...] = qd

    # ---------------------------------------------------------------- control
    def _reference_acceleration(self, meas, J, ref, e, ed) -> np.ndarray:
        _, _, xdd_des = ref
        if self.space == "joint":
            a = xdd_des
            if self.kp_acc or self.kd_acc:
                a = a + self.kp_acc * e + self.kd_acc * ed
            return a
        a = xdd_des
        if self.kp_acc or self.kd_acc:
            a = a + self.kp_acc * e + self.kd_acc * ed
        if self._a_jdot is not None:
            if self._J_prev is None:
                self._J_prev = J.copy()
            else:
                self._Jdot += self._a_jdot * ((J - self._J_prev) / self.dt - self._Jdot)
                self._J_prev[...] = J
            a = a - self._Jdot @ meas.qd
        return self._pinv(J) @ a

    def command(self, meas: Measurement) -> np.ndarray:
        """tau = Y(q, qd, qdd_ref) theta + J^T F (+ perturbation), saturated: (n,) [N m]."""
        self._learn(meas)
        tau, J, ref, e, ed = self._feedback(meas)
        qdd_ref = self._reference_acceleration(meas, J, ref, e, ed)
        Y = self.fast(meas.q, meas.qd, qdd_ref)
        tau_model = Y @ self._theta
        self.tau_model, self.qdd_ref = tau_model, qdd_ref
        return self._finish(tau + tau_model, meas.t)
