"""Exponentially weighted RLS with the information floor applied every K updates (periodic floor).

Per sample ``Y`` (n, p), ``tau`` (n,) (e.g. N m), with ``S = lam I + Y P Y^T`` and
``e = tau - Y theta``, the Kalman form of :mod:`mfid.estimators.rls`::

    theta <- theta + P Y^T S^-1 e          P <- (P - P Y^T S^-1 Y P) / lam

and every K = ``floor_every`` updates the information floor in catch-up form::

    H <- H + (1 - lam^K) I / p_max,   i.e.   P <- P (I + (1 - lam^K) P / p_max)^-1

(Salgado, Goodwin and Middleton's floor ``H <- lam H + (1 - lam) I / p_max + Y^T Y`` summed over K
steps).  Unexcited directions grow at most by lam^-K between floors (K = 50, lam = 0.98: 2.7x), so
every eigenvalue of P stays below about ``lam^-K p_max``.  Between floors the recursion is exactly
the exponentially weighted one: with lam = 1 (no floor) or a p_max far above the data's covariance
it minimises ``sum_i lam^(k-i) ||tau_i - Y_i theta||^2 + lam^k (theta - theta_0)^T P_0^-1 (theta -
theta_0)`` (:func:`~mfid.estimators.rls.exponentially_weighted_lstsq`).

Why not the floor on every step.  :class:`~mfid.estimators.rls.RecursiveLeastSquares` applies the
floor step exactly on every step once ``trace(P)`` reaches p_max, an O(p^3) solve per step.  At
lam = 0.98 (50 ms of memory at 1 kHz, the model-free controller's setting) the local data excite few
of the p directions, so the bound is reached within a few steps and the solve runs on every step:
124 ms per step for a 7-DoF arm (p = 308) with two BLAS threads on the 2-core test machine.  Here it
costs O(p^3) / K.  Directional forgetting (O(n p^2), tried) keeps stale information in directions
excited earlier and tracks the *local* linear-basis model about 8x worse on paper-b.

Implementation.  ``P = sigma P_s`` makes forgetting a scalar multiply (folded into P_s above 1e8).
The downdate is the symmetric ``P_s - sigma B^T B`` with ``B = L^-1 Y P_s`` and ``S = L L^T``.  Below
``BLAS_MIN_P`` = 64 parameters a sample is one compiled call
(:func:`mfid.estimators._rls_kernels.rls_update_small`, the full P_s); from 64 on, BLAS ``dsymm`` /
``dsyrk`` on the upper triangle of a Fortran-ordered P_s, single-threaded.

Adaptive recall as in :class:`~mfid.estimators.rls.RecursiveLeastSquares`: with
``recall_threshold = r`` a sample updates only if ``e^T S^-1 e > r``, after ``recall_max_interval``
skipped samples, or while ``tr(Y P Y^T) > recall_uncertainty n lam``; skipped samples change nothing.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy.linalg.blas import dsymm as _dsymm
from scipy.linalg.blas import dsyrk as _dsyrk

from .._blas import openblas_thread_setters, single_threaded_blas
from ..errors import ModelError
from . import _rls_kernels
from .rls import (
    _DEFAULT_ALPHA,
    _FOLD,
    _check_alpha,
    _check_batch,
    _check_lam_memory,
    _check_recall,
    _check_theta0,
    _positive_float,
    _ReplayedRLS,
)

__all__ = ["ForgettingRLS", "BLAS_MIN_P", "floor_period"]

#: ForgettingRLS: BLAS symmetric (upper-triangle) path from this many parameters
BLAS_MIN_P = 64


def floor_period(p: int) -> int:
    """The floor period K of ``floor_every="auto"``: 50 below 150 parameters, else 100 (the floor's
    O(p^3) solve every K updates; at lam = 0.98 growth bounds 2.7x and 7.5x; the 7-DoF floor solve,
    p = 308, takes about 7 ms)."""
    return 50 if p < 150 else 100


def _sym_upper(A: np.ndarray) -> np.ndarray:
    """Symmetric matrix from the upper triangle of A."""
    U = np.triu(A)
    return U + np.triu(A, 1).T


class ForgettingRLS(_ReplayedRLS):
    """Exponentially weighted RLS with the periodic information floor; see the module docstring.

    Online ``update(Y, tau) -> bool`` (one sample, Y (n, p), tau (n,)) or replayed
    ``fit(Y, tau)`` / ``partial_fit(Y, tau)`` (Y (N, n, p), tau (N, n); return self).

    Parameters (all keyword-only except ``lam``)
    ----------
    lam : forgetting factor in (0, 1]; default None: 1 (no forgetting, no floor), as
        :class:`~mfid.estimators.rls.RecursiveLeastSquares`.  Give ``lam`` or ``memory``.
    memory : memory time in seconds, with ``dt``: ``lam = 1 - dt / memory`` (``inf`` -> 1).
    dt : sample time in seconds (needed with ``memory``; otherwise only used by ``summary``).
    alpha : initial covariance ``P_0 = alpha I`` (default 1e4).
    theta0 : (p,) initial estimate (warm start); zero by default.
    p_max : floor level (information floor ``I / p_max``); default ``trace(P_0)`` = ``p alpha``,
        as the library RLS; ``numpy.inf`` disables the floor.
    floor_every : K >= 1 updates between floor steps, or "auto" (default): :func:`floor_period`.
    recall_threshold, recall_max_interval, recall_uncertainty : adaptive recall, as in
        :class:`~mfid.estimators.rls.RecursiveLeastSquares` (None: update on every sample).

    State and results: ``theta`` (p,) and ``P`` (p, p) (copies of the live state), ``predict(Y)``,
    ``reset()``; after the first sample ``theta_``, ``P_``, ``n_samples_``, ``n_updates_``,
    ``update_fraction_``, ``n_floor_`` (floor steps; also ``n_bounded_``, the library's name),
    ``floor_every_`` (the K in use); ``apriori_error_`` (N, n) and ``updated_`` (N,) of the last
    ``fit`` / ``partial_fit``; ``summary()``.

    Raises :class:`~mfid.errors.ModelError` for bad settings and shapes and
    :class:`~mfid.errors.DatasetError` for NaN/inf in ``fit`` / ``partial_fit`` (checked).  ``update``
    is the hot path: after the first sample it takes float64 arrays unchecked except for their
    sizes (a size other than the first sample's raises ModelError) and for NaN/inf (ModelError, before
    any state changes; the fused kernel path of the model-free CTC skips this check).
    """

    def __init__(
        self,
        lam: float | None = None,
        *,
        memory: float | None = None,
        dt: float | None = None,
        alpha: float = _DEFAULT_ALPHA,
        theta0: Any = None,
        p_max: float | None = None,
        floor_every: int | str = "auto",
        recall_threshold: float | None = None,
        recall_max_interval: int | None = 100,
        recall_uncertainty: float | None = 1.0,
    ) -> None:
        self.lam, self.dt = _check_lam_memory(lam, memory, dt)
        self.memory = memory
        self.alpha = _check_alpha(alpha)
        self.theta0 = None if theta0 is None else _check_theta0(theta0, None)
        self.p_max = None if p_max is None else _positive_float(p_max, "p_max")
        if not (isinstance(floor_every, str) and floor_every == "auto") and (
            isinstance(floor_every, (bool, np.bool_))
            or not isinstance(floor_every, (int, np.integer))
            or floor_every < 1
        ):
            raise ModelError(
                f"floor_every must be 'auto' or an integer number of updates >= 1, got {floor_every!r}"
            )
        self.floor_every = floor_every if isinstance(floor_every, str) else int(floor_every)
        self.recall_threshold, self.recall_max_interval, self.recall_uncertainty = _check_recall(
            recall_threshold, recall_max_interval, recall_uncertainty
        )
        self.reset()

    # ---------------------------------------------------------------- state management

    def reset(self) -> ForgettingRLS:
        """Back to the prior (theta0 or zeros, P = alpha I), all counters zero; shapes are fixed
        again by the next sample.  Returns self."""
        self._Ps = None
        self._theta = None if self.theta0 is None else self.theta0.copy()
        self._sigma = 1.0
        self._n = None
        self._since = 0
        self._n_seen = 0
        self._n_updates = 0
        self._n_bounded = 0
        self._sse = None
        self._n_replayed = 0
        self.apriori_error_ = None
        self.updated_ = None
        return self

    def _init(self, n: int, p: int) -> None:
        # large p: P_s Fortran-ordered with only its upper triangle maintained (BLAS dsymm / dsyrk:
        # half the downdate flops, in place); small p: the compiled kernel on the full matrix
        if self._theta is None:
            self._theta = np.zeros(p)
        elif self._theta.shape != (p,):
            raise ModelError(
                f"theta0 has {self._theta.size} entries but the regressor has p = {p} columns"
            )
        self._blas = p >= BLAS_MIN_P
        self._Ps = np.asfortranarray(self.alpha * np.eye(p)) if self._blas else self.alpha * np.eye(p)
        self._n, self._p = n, p
        self._p_max = self.p_max if self.p_max is not None else p * self.alpha
        self._K = floor_period(p) if self.floor_every == "auto" else self.floor_every
        self._floor_on = self.lam < 1.0 and math.isfinite(self._p_max)
        self._B = np.empty((n, p))
        self._Linv = np.zeros((n, n))
        self._z = np.empty(n)
        self._eye_p = np.eye(p)
        # settings of the kernels (_rls_kernels.RLS_SETTINGS): lam, adaptive recall on/off,
        # threshold, max interval (inf: none), uncertainty (-1: none)
        self._settings = np.array([
            self.lam, self.recall_threshold is not None,
            0.0 if self.recall_threshold is None else self.recall_threshold,
            np.inf if self.recall_max_interval is None else self.recall_max_interval,
            -1.0 if self.recall_uncertainty is None else self.recall_uncertainty,
        ], dtype=float)

    def _ensure_shapes(self, n: int, p: int) -> None:
        if self._Ps is None:
            self._init(n, p)
        elif (n, p) != (self._n, self._p):
            raise ModelError(
                f"regressor has (n, p) = {(n, p)} (outputs, parameters) but the estimator has "
                f"{(self._n, self._p)} from earlier data; call reset() or use a new estimator"
            )

    # ---------------------------------------------------------------- state

    def _n_params(self) -> int | None:
        return None if self._theta is None else self._theta.shape[0]

    def _live_theta(self) -> np.ndarray:
        return self._theta

    def _require_params(self) -> None:
        if self._theta is None:
            raise ModelError(
                "the number of parameters is not known yet: pass theta0, or call update/fit first"
            )

    @property
    def theta(self) -> np.ndarray:
        """Current estimate (p,) (a copy)."""
        self._require_params()
        return self._theta.copy()

    @property
    def P(self) -> np.ndarray:
        """Current covariance factor (p, p) (a copy; alpha I before the first sample)."""
        self._require_params()
        if self._Ps is None:
            return self.alpha * np.eye(self._theta.shape[0])
        return self._sigma * (_sym_upper(self._Ps) if self._blas else self._Ps)

    @property
    def n_floor_(self) -> int:
        """Floor steps applied (every ``floor_every_`` updates with lam < 1); = ``n_bounded_``."""
        return self.n_bounded_

    @property
    def floor_every_(self) -> int:
        """The floor period K in use (``floor_every``, or :func:`floor_period` for "auto")."""
        self._require_fitted("floor_every_")
        return self._K

    # ---------------------------------------------------------------- online API

    def update(self, Y: np.ndarray, tau: np.ndarray) -> bool:
        """One sample Y (n, p), tau (n,); returns whether theta and P changed.

        The first sample fixes n and p (Y must be 2-D and tau (n,), else ModelError).  For
        p >= 64 the BLAS calls run single-threaded (OpenBLAS's per-thread setting, restored
        afterwards): with two threads on a busy 2-core machine a 7-DoF update took 33 ms instead
        of 0.6 ms."""
        if self._Ps is None:
            Y, tau = np.asarray(Y, dtype=float), np.asarray(tau, dtype=float)
            if Y.ndim != 2 or tau.shape != Y.shape[:1]:
                raise ModelError(
                    f"update expects Y of shape (n, p) and tau of shape (n,), got {Y.shape} and "
                    f"{tau.shape}; use fit/partial_fit for (N, n, p) arrays"
                )
            self._init(*Y.shape)
        if not math.isfinite(float(tau.sum()) + float(Y.sum())):  # nothing is changed by a bad sample
            raise ModelError("RLS update: Y or tau contains NaN or inf (check the measurements of this sample)")
        if not self._blas:
            return self._update(Y, tau)
        setters = openblas_thread_setters()
        old = [f(1) for f in setters]
        try:
            return self._update(Y, tau)
        finally:
            for f, o in zip(setters, old):
                f(o)

    def _update(self, Y: np.ndarray, tau: np.ndarray) -> bool:
        if not self._blas:  # one compiled call on the full P_s
            return self._record(*_rls_kernels.rls_update_small(self._Ps, self._theta, Y, tau, self._settings,
                                                               self._sigma, self._since))
        if Y.shape != self._B.shape or tau.shape[0] != self._n:
            raise ModelError("RLS: Y, tau do not match the sizes of the first sample")
        Ps, lam, sig = self._Ps, self.lam, self._sigma
        A = _dsymm(1.0, Ps, Y.T, side=0, lower=0)  # P_s Y^T from the upper triangle   (P = sig P_s)
        S_s = Y.dot(A)
        e = tau - Y.dot(self._theta)
        n = S_s.shape[0]
        self._n_seen += 1
        # S = lam I + sig S_s = L L^T; R = sqrt(sig) L^-1 so that B = R (Y P_s) gives P_s - B^T B
        Linv, z = self._Linv, self._z
        stat = _rls_kernels.rls_innovation(S_s, e, lam, sig, Linv, z)
        if self.recall_threshold is not None and self._gate(stat, sig * float(np.trace(S_s)), n):
            return False
        # theta += P Y^T S^-1 e = sig A L^-T L^-1 e
        self._theta += A.dot(Linv.T.dot(z)) * sig
        Linv.dot(A.T, out=self._B)  # L^-1 Y P_s
        _dsyrk(-sig, self._B.T, beta=1.0, c=Ps, trans=0, lower=0, overwrite_c=1)  # upper triangle of P_s - sig B^T B
        sig /= lam
        if sig > _FOLD:
            Ps *= sig
            sig = 1.0
        self._sigma = sig
        return self._updated()

    def _updated(self) -> bool:
        """Count an update; apply the floor every ``floor_every_`` of them."""
        self._n_updates += 1
        if self._floor_on and self._n_updates % self._K == 0:
            self._floor()
        return True

    def kernel_state(self):
        """The live arrays and scalars of the compiled small-p update, for a fused kernel that runs it
        inside a larger step (:func:`mfid.control._kernels.regression_step`, used by the model-free CTC):
        ``(P_s (p, p), theta (p,), settings, sigma, since)``, written in place by the kernel; the caller
        must then pass the kernel's ``(updated, sigma, since)`` to :meth:`record_kernel_step`.  None
        before the first sample or on the BLAS path (p >= BLAS_MIN_P): use :meth:`update` then."""
        if self._Ps is None or self._blas:
            return None
        return self._Ps, self._theta, self._settings, self._sigma, self._since

    def record_kernel_step(self, updated: bool, sigma: float, since: int) -> bool:
        """Book-keeping after a fused kernel ran the update on :meth:`kernel_state`; returns ``updated``
        (after the periodic floor, when due)."""
        return self._record(updated, sigma, since)

    def _record(self, updated: bool, sigma: float, since: int) -> bool:
        """Book-keeping after a compiled sample (:func:`mfid.estimators._rls_kernels.rls_update_small`,
        or a fused kernel through :meth:`record_kernel_step`)."""
        self._n_seen += 1
        self._sigma, self._since = sigma, since
        return self._updated() if updated else False

    def _floor(self) -> None:
        """P <- P (I + g P)^-1, g = (1 - lam^K) / p_max, symmetrized."""
        g = (1.0 - self.lam ** self._K) / self._p_max
        P = (_sym_upper(self._Ps) if self._blas else self._Ps) * self._sigma
        Pn = np.linalg.solve(self._eye_p + g * P, P)
        Pn = 0.5 * (Pn + Pn.T)
        self._Ps = np.asfortranarray(Pn) if self._blas else Pn
        self._sigma = 1.0
        self._n_bounded += 1

    def _gate(self, stat: float, trace_s: float, n: int) -> bool:
        """True if the sample is skipped by adaptive recall (:func:`mfid.estimators._rls_kernels.recall_gate`)."""
        _, _, thr, max_interval, uncertainty = self._settings
        skip, self._since = _rls_kernels.recall_gate(stat, trace_s, n, self.lam, thr, max_interval, uncertainty,
                                                     self._since)
        return skip

    # ---------------------------------------------------------------- offline API

    @single_threaded_blas
    def partial_fit(self, Y: Any, tau: Any) -> ForgettingRLS:
        """Like :meth:`fit` but continue from the current state (chunked logs): Y (N, n, p),
        tau (N, n).  Returns self; sets ``apriori_error_`` (N, n), ``tau_k - Y_k theta_(k-1)``,
        and ``updated_`` (N,).  Raises ModelError for bad shapes or a mismatch with earlier data,
        DatasetError for NaN/inf (the state is left untouched)."""
        Y, tau = _check_batch(Y, tau)
        N, n, p = Y.shape
        self._ensure_shapes(n, p)
        err = np.empty((N, n))
        flags = np.empty(N, dtype=bool)
        step, theta = self._update, self._theta  # theta is updated in place
        for k in range(N):
            Yk, tk = Y[k], tau[k]
            np.subtract(tk, Yk.dot(theta), out=err[k])
            flags[k] = step(Yk, tk)
        return self._store_replay(err, flags)

    def summary(self) -> dict:
        """:meth:`RecursiveLeastSquares.summary <mfid.estimators.rls.RecursiveLeastSquares.summary>`'s
        keys (``n_bounded``: floor steps) plus ``floor_every`` (the K in use, or the setting before
        the first sample)."""
        out = super().summary()
        out["floor_every"] = self.floor_every if self._Ps is None else self._K
        return out

    def __repr__(self) -> str:
        return (
            f"ForgettingRLS(lam={self.lam:g}, p_max={self.p_max!r}, floor_every={self.floor_every!r}, "
            f"recall_threshold={self.recall_threshold!r})"
        )
