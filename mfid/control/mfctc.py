"""Model-free computed-torque control (the seed paper's eq. 11) with an online-learned model.

    tau = M(q) qdd_ref + C(q, qd) qd + D qd + K q + G(q) + J^T F            [N m]
        = Y(q, qd, qdd_ref) theta + J^T F

with the kinematics-free dynamics-informed regressor Y (M symmetric, C from M by Christoffel
symbols, constant D and K, G on a basis; :mod:`mfid.regressors.dynamics_informed`), theta
learned online by recursive least squares (forgetting factor lam, default 0.98 as in the paper;
optional adaptive recall), and J^T F the task-space PID of :mod:`mfid.control.task_pid` with the
same gains as the PID baselines.

The RLS is :class:`~mfid.estimators.rls.RecursiveLeastSquares` (exponential forgetting with the
information floor of Salgado, Goodwin and Middleton); the controller's default ``floor_every="spread"``
carries the floor of a cycle of C updates (K <= C < 2 K) in a few coordinate directions of every update
(:func:`~mfid.estimators.rls.spread_floor_rows`; the same cost every step, no O(p^3) step), ``"auto"`` applies it as one O(p^3) step every K updates, ``floor_every=None`` on every
step once reached (an O(p^3) solve per step at lam = 0.98; :mod:`mfid.estimators.rls`).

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
Every per-step numeric is compiled (:mod:`mfid.control._kernels`), and with the linear basis and the
library RLS one ``command()`` is one compiled call (:func:`mfid.control._step_kernels.mfctc_step`: the
regression low-pass, the midpoint sample, the regressor with the RLS sample
(:func:`~mfid.control._kernels.regression_step` on the estimator's
:meth:`~mfid.estimators.rls.RecursiveLeastSquares.kernel_state` and the regressor's
:attr:`FastRegressor.kernel_args`), the Jacobian window, the PID law, the feed-forward and the torque finish
on preallocated buffers); Python evaluates the reference and passes the arrays.  :meth:`ModelFreeCTC.command_composed`
runs the same kernels one by one (the readable reference; other bases and custom estimators take it).

``learn_rows = r`` gives the RLS r of a sample's n equations per update, the joints in turn, forgetting
lam^(r / n) per update; the default "auto" does so with r = 1 from 150 learned parameters on (6- and 7-DoF
arms, p = 210 and 308: a 1 kHz step), and keeps the paper's whole-sample update below (class docstring).
"""

from __future__ import annotations

import math

import numpy as np

from mfid.control import _kernels, _step_kernels
from mfid.control.jacobian import ControlError
from mfid.control.task_pid import TaskSpacePID
from mfid.estimators.forgetting_rls import ForgettingRLS  # noqa: F401  (deprecated re-export for old callers)
from mfid.estimators.rls import RecursiveLeastSquares
from mfid.plant import Measurement
from mfid.regressors.dynamics_informed import DynamicsInformedRegressor

__all__ = ["FastRegressor", "ModelFreeCTC", "LEARN_ROWS_AUTO_P"]

#: learn_rows="auto": one equation per update from this many learned parameters on (below: the whole sample)
LEARN_ROWS_AUTO_P = 150
_EMPTY, _EMPTY2 = np.zeros(0), np.zeros((0, 0))  # "absent" array arguments of the kernels


class FastRegressor:
    """Single-state evaluation of a :class:`DynamicsInformedRegressor`, equal to its
    ``regressor(q, qd, qdd)`` (n, p) to rounding.

    ``__call__(q, qd, qdd)`` returns the live (n, p) buffer (overwritten by the next call: copy
    it to keep it).  One compiled gather/scatter (:func:`mfid.control._kernels.dynamics_regressor`)
    from precomputed index arrays; the linear basis ``[1, q]`` has constant dphi, other bases
    evaluate phi and dphi through the basis (one numpy call) first.  Inputs: float64
    arrays of shape (n,) (a wrong size raises ControlError; no other checks, hot path).

    Built from the regressor's documented layout only (:mod:`mfid.regressors.dynamics_informed`:
    blocks M, D, K with one parameter row per upper-triangle pair (a <= b, row-major), G joint-major,
    coulomb, offset), checked against its ``regressor`` in the tests.  For a fused compiled caller:
    :attr:`kernel_args` and :meth:`basis_at` are the arguments of
    :func:`mfid.control._kernels.dynamics_regressor` after the state.
    """

    def __init__(self, regressor: DynamicsInformedRegressor):
        if not isinstance(regressor, DynamicsInformedRegressor):
            raise ControlError(f"FastRegressor needs a DynamicsInformedRegressor, got {type(regressor).__name__}")
        self.reg = regressor
        n, pb, p = regressor.n, regressor.basis.p, regressor.p
        self.n, self.p, self.pb = n, p, pb
        ia, ib = np.triu_indices(n)  # the regressor's pair order (a <= b, row-major)
        off = ia != ib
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

    def __call__(self, q, qd, qdd) -> np.ndarray:
        """Y(q, qd, qdd) (n, p) for one state (rad, rad/s, rad/s^2): the live buffer."""
        phi, dphi = self.basis_at(q)
        _kernels.dynamics_regressor(q, qd, qdd, phi, dphi, *self.kernel_args, _EMPTY, _EMPTY)
        return self._Y

    @property
    def kernel_args(self) -> tuple:
        """``(idx, src, Y, width)`` of :func:`mfid.control._kernels.dynamics_regressor`: the int64 index
        array, the float64 source buffer, the live (n, p) output Y and the Coulomb width [rad/s]."""
        return self._idx, self._src, self._Y, self._width

    def basis_at(self, q) -> tuple[np.ndarray, np.ndarray]:
        """(phi (pb,), dphi (pb, n)) at q (n,) [rad] for the kernel; empty arrays for the linear basis
        (built inside the kernel)."""
        if self.linear:
            return _EMPTY, _EMPTY2
        return self.reg.basis.phi_dphi(q)


class ModelFreeCTC(TaskSpacePID):
    """Model-free CTC (eq. 11); see the module docstring.  ``command(meas) -> tau`` (n,) [N m].

    Takes every :class:`~mfid.control.task_pid.TaskSpacePID` argument (reference, kp, kd, ki, dt,
    n, and as ``pid_options`` m, space, jacobian, alpha, eps, torque_limit, perturbation, ...) for the
    J^T F term, plus:

    lam : RLS forgetting factor per learning sample (n equations), in (0, 1] (default 0.98: memory
        dt / (1 - lam) = 50 ms at 1 kHz when every update is a whole sample; see ``learn_rows``).
    basis, damping, stiffness, coulomb : the dynamics-informed regressor (default "linear" with the
        damping and stiffness blocks, no Coulomb block).
    floor_every : the RLS floor policy (:class:`~mfid.estimators.rls.RecursiveLeastSquares`): "spread"
        (default: the floor of a cycle of about K updates, K from the size, carried in a few coordinate
        directions by every update, so every step costs the same), "auto" (the same floor as one O(p^3) step every K updates),
        an integer K, or None (the floor step on every step once unexcited directions reach p_max: an
        O(p^3) solve per step at lam = 0.98); validation/bench_mfctc.py measures them.
    alpha_rls : initial covariance P0 = alpha_rls I.  p_max : floor level (default trace(P0)).
    recall_threshold, recall_max_interval : adaptive recall (event-triggered updates); None
        updates every step.
    kp_acc, kd_acc : outer-loop gains of qdd_ref [1/s^2], [1/s] (default 0: feedforward only).
    jdot_cutoff_hz : low-pass of the Jdot estimate (None: drop the Jdot qd term).
    regression_cutoff_hz : common low-pass of the regression signals (None: raw).
    estimator : instead of the RLS, a :class:`~mfid.estimators.rls.RecursiveLeastSquares` (run fused
        through its ``kernel_state``) or any object with ``update(Y, tau) -> bool`` and ``theta_``.
    learn_rows : "auto" (default: None below ``LEARN_ROWS_AUTO_P`` = 150 learned parameters, e.g. the paper's
        2-link arm, else 1: a 6- or 7-DoF arm's p = 210 or 308), None (a learning sample's n equations are one
        rank-n RLS update, the paper's), or an integer r in [1, n]: learning sample number s (counting the
        samples given to the estimator) passes only its rows j_t = (s r + t) mod n, t = 0..r-1, as one rank-r
        update (Y (r, p), tau (r,); the fused estimator's state is ``kernel_state(r, p)``).  The joints are
        taken in turn, each joint's equation once per n / r samples.  An update carries r / n of a sample, so
        the RLS built here forgets ``lam^(r / n)`` per update: its memory holds the same n / (1 - lam)
        equations as the full update (over n / r times as many seconds), and its spread floor needs fewer
        rows for the same bound (:func:`~mfid.estimators.rls.spread_floor_rows`: p = 308, r = 1: one row).
        The update costs about (r + m) p^2 instead of (n + m) p^2 (m floor rows), for a 1 kHz loop on a
        7-DoF arm, at the price of less information per second (validation/bench_mfctc.py prints the
        tracking error of each beside its step time).  A given ``estimator`` keeps its own lam.
    saturation : default "soft" (identity below 80 % of the limit, so the learned torque is applied
        undistorted; "tanh" is available as in the PID).

    Logged attributes after each step (besides the PID's): ``rls_updated`` (bool), ``tau_model``
    (n,) [N m], ``qdd_ref`` (n,) [rad/s^2] (live arrays, overwritten by the next step); counters
    ``n_rls_updates``, ``n_rls_samples``; ``rls`` is the estimator, ``regressor`` the
    DynamicsInformedRegressor.  ``fused`` (a TaskSpacePID argument): True runs each step as one compiled call
    (:func:`mfid.control._step_kernels.mfctc_step`) when the basis is linear and the estimator is fused, else the
    composed kernels (:meth:`command_composed`, the same results).  Raises ControlError for bad settings
    (``learn_rows`` outside [1, n], gains, cut-offs).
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
        floor_every="spread",
        estimator=None,
        learn_rows: int | str | None = "auto",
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
        self.learn_rows = _check_learn_rows(learn_rows, self.regressor.n, self.regressor.p)
        if estimator is None:
            r = self.regressor.n if self.learn_rows is None else self.learn_rows
            lam_update = lam if r == self.regressor.n else lam ** (r / self.regressor.n)
            estimator = RecursiveLeastSquares(lam_update, alpha=alpha_rls, p_max=p_max, floor_every=floor_every,
                                              recall_threshold=recall_threshold,
                                              recall_max_interval=recall_max_interval, dt=dt)
        elif not (hasattr(estimator, "update") and "theta_" in dir(estimator)):
            raise ControlError("estimator must have update(Y, tau) -> bool and a theta_ attribute")
        # fused compiled learning step for estimators with the documented kernel_state(n, p)
        self._fused = callable(getattr(estimator, "kernel_state", None))
        self.rls = estimator
        super().__init__(reference, kp, kd, ki, dt=dt, n=n, saturation=saturation, **pid_options)

    def _model_size(self) -> tuple[int, int]:
        rows = self.n if self.learn_rows is None else self.learn_rows
        return self.regressor.p, (rows if rows < self.n else 0)

    def _state_size(self, I: np.ndarray) -> int:
        return int(_step_kernels.mfctc_size(I))

    def reset(self):
        super().reset()
        K, n, p = _kernels, self.n, self.regressor.p
        rows = n if self.learn_rows is None else self.learn_rows  # outputs of one RLS update
        if hasattr(self.rls, "reset"):
            self.rls.reset()
        self._rls_state = self.rls.kernel_state(rows, p) if self._fused else None
        # the estimate used by the feed-forward: the live state of a fused estimator (changed in place)
        self._theta = self._rls_state.theta if self._fused else np.zeros(p)
        # views of the state buffer (kernels' mfctc_views): scalars, the step's (n,) vectors (rows V_*),
        # [J_prev, Jdot], the learned rows of a sample (none: all of them)
        _, _, _, _, mpar, self._V, self._JJ, self._Yr = _step_kernels.mfctc_views(self._F, self._I)
        self._prev = self._V[K.V_PREV:K.V_PREV + 2]  # [q, qd] (filtered) of the previous step
        self._mid = self._V[K.V_MID:K.V_MID + 3]  # regression sample: mid-interval q, qd and mean qdd
        self._mq, self._mqd, self._mqdd = self._mid
        self._taur = self._V[K.V_TAU_ROWS, :self._Yr.shape[0]]
        self._J_prev, self._Jdot = self._JJ
        a_jdot = None if self.jdot_cutoff_hz is None else \
            self.dt / (self.dt + 1.0 / (2 * math.pi * self.jdot_cutoff_hz))
        a_f = 0.0 if a_jdot is None else a_jdot  # Jdot <- (1 - a_f) Jdot + a_f / dt (J - J_prev)
        fc = self.regression_cutoff_hz
        mpar[[K.MP_INV_DT, K.MP_LOWPASS, K.MP_C_NEW, K.MP_C_OLD, K.MP_D2, K.MP_KP_ACC, K.MP_KD_ACC]] = (
            1.0 / self.dt, 1.0 if fc is None else self.dt / (self.dt + 1.0 / (2 * math.pi * fc)), a_f / self.dt,
            1.0 - a_f, self.pinv_damping**2, self.kp_acc, self.kd_acc)
        self._mpar = mpar
        self._I[[K.MF_FILTERED, K.MF_JDOT, K.MF_ACC]] = (
            fc is not None, -1 if self.space == "joint" else (0 if a_jdot is None else 1),
            bool(self.kp_acc or self.kd_acc))
        # one compiled call per step: linear basis (no basis evaluation in Python) and a fused estimator
        self._one_call = self.fused and self._fused and self.fast.linear
        self._mf_args = (*self._pid_args, *self.fast.kernel_args, *self._rls_state) if self._one_call else None
        return self

    @property
    def rls_updated(self) -> bool:
        """Whether the last step's learning sample updated the model."""
        return bool(self._I[_kernels.MF_UPDATED])

    @property
    def n_rls_updates(self) -> int:
        """Model updates so far."""
        return int(self._I[_kernels.MF_N_UPDATES])

    @property
    def n_rls_samples(self) -> int:
        """Learning samples given to the estimator so far (s of ``learn_rows``)."""
        return int(self._I[_kernels.MF_SAMPLES])

    @property
    def tau_model(self) -> np.ndarray:
        """Model torque Y(q, qd, qdd_ref) theta of the last step (n,) [N m] (the live array)."""
        return self._V[_kernels.V_TAU_MODEL]

    @property
    def qdd_ref(self) -> np.ndarray:
        """Desired joint acceleration of the last step (n,) [rad/s^2] (the live array)."""
        return self._V[_kernels.V_QDD_REF]

    @property
    def theta(self) -> np.ndarray:
        """Current model parameters (p,) (a copy)."""
        return self._theta.copy()

    # ---------------------------------------------------------------- learning
    def _learn(self, meas: Measurement):
        """One RLS sample from the interval just ended (module docstring), as separate kernels."""
        K, ms = _kernels, self._I
        if ms[K.MF_FILTERED]:
            Vf = self._V[K.V_FILTERED:K.V_FILTERED + 3]
            K.lowpass_rows(Vf, meas.q, meas.qd, meas.tau, self._mpar[K.MP_LOWPASS], bool(ms[K.MF_STARTED]))
            ms[K.MF_STARTED] = 1
            q, qd, tau = Vf
        else:
            q, qd, tau = meas.q, meas.qd, meas.tau
        if not ms[K.MF_PREV]:
            self._prev[0], self._prev[1] = q, qd
            ms[K.MF_PREV], ms[K.MF_UPDATED] = 1, 0
            return
        fast = self.fast
        K.midpoint_sample(self._prev, q, qd, self._mid, self._mpar[K.MP_INV_DT])  # mid-interval state, mean qdd
        if self._fused:
            phi, dphi = fast.basis_at(self._mq)
            updated = K.regression_step(self._mid, tau, phi, dphi, *fast.kernel_args, self._Yr, self._taur, ms,
                                        *self._rls_state)
        else:
            Y = fast(self._mq, self._mqd, self._mqdd)
            if self._Yr.shape[0]:
                K.select_rows(Y, tau, ms[K.MF_SAMPLES], self._Yr, self._taur)
                Y, tau = self._Yr, self._taur
            updated = bool(self.rls.update(Y, tau))
            ms[K.MF_SAMPLES] += 1
            if updated:
                self._theta = np.asarray(self.rls.theta_, dtype=float)
        ms[K.MF_UPDATED] = updated
        if updated:
            ms[K.MF_N_UPDATES] += 1

    # ---------------------------------------------------------------- control
    def command(self, meas: Measurement) -> np.ndarray:
        """tau = Y(q, qd, qdd_ref) theta + J^T F (+ perturbation), saturated: (n,) [N m].  One compiled
        call (:func:`mfid.control._step_kernels.mfctc_step`) for the linear basis with a fused estimator
        (unless ``fused=False``); else :meth:`command_composed`."""
        if not self._one_call:
            return self.command_composed(meas)
        t, ref, J, extra, noise = self._edges(meas)
        tau = np.empty(self.n)
        _step_kernels.mfctc_step(meas.q, meas.qd, meas.x, meas.tau, t, ref[0], ref[1], ref[2], self._posture(meas), J,
                            extra, noise, tau, *self._mf_args)
        self.x_des = ref[0]
        self.tau_command = tau
        return tau

    def command_composed(self, meas: Measurement) -> np.ndarray:
        """:meth:`command` as a composition of the separate kernels (learning, PID, model feed-forward,
        finish): the readable reference of the fused step, on the same state."""
        K, ms = _kernels, self._I
        self._learn(meas)
        tau, J, ref, e, ed = self._feedback(meas)
        a = self._S[4]
        if ms[K.MF_ACC]:
            a[:] = ref[2] + self.kp_acc * e + self.kd_acc * ed
        else:
            a[:] = ref[2]
        mode = int(ms[K.MF_JDOT])
        if mode == 1:
            mode = 2 if ms[K.MF_JDOT_STARTED] else 1
            ms[K.MF_JDOT_STARTED] = 1
        fast = self.fast
        phi, dphi = fast.basis_at(meas.q)
        p = self._mpar
        K.model_feedforward(J, self._J_prev, self._Jdot, meas.q, meas.qd, a, mode, p[K.MP_C_NEW], p[K.MP_C_OLD],
                            p[K.MP_D2], phi, dphi, *fast.kernel_args, self._theta, self.qdd_ref, self.tau_model, tau,
                            self._work)
        return self._finish(tau, meas.t)


def _check_learn_rows(learn_rows, n: int, p: int) -> int | None:
    """None, or the number r of a sample's n equations given to the RLS per update (1 <= r <= n)."""
    if isinstance(learn_rows, str) and learn_rows == "auto":
        return None if p < LEARN_ROWS_AUTO_P else 1
    if learn_rows is None:
        return None
    if isinstance(learn_rows, bool) or not isinstance(learn_rows, (int, np.integer)) or not 1 <= learn_rows <= n:
        raise ControlError(f"learn_rows must be 'auto', None (all {n} equations of a sample in one update) or an integer "
                           f"r with 1 <= r <= n = {n} (r equations per update, the joints in turn), got {learn_rows!r}")
    return int(learn_rows)
