"""Recursive least squares for ``tau_k = Y_k theta + v_k`` (the paper's Kalman form).

Per sample ``Y_k`` is ``(n, p)`` (n outputs, e.g. joint torques in N m; p parameters) and
``tau_k`` is ``(n,)``.  One update with forgetting factor ``lam`` in (0, 1]::

    S = lam I_n + Y P Y^T        e = tau - Y theta        (a-priori error)
    K = P Y^T S^-1               theta <- theta + K e     P <- (P - K Y P) / lam

Started from ``theta_0`` (zero or a warm start) and ``P_0 = alpha I`` this is exactly the minimiser
of ``sum_i lam^(k-i) ||tau_i - Y_i theta||^2 + lam^k (theta - theta_0)^T P_0^-1 (theta - theta_0)``
(see :func:`exponentially_weighted_lstsq`), with ``P_k`` the inverse of the weighted information
matrix.  Memory: ``1 / (1 - lam)`` samples, ``dt / (1 - lam)`` seconds.

Numerical safeguards (both on by default, both can be switched off to reproduce the textbook
failure):

* **Symmetry.**  The downdate is computed as ``P - A^T A`` with ``A = L^-1 Y P`` and
  ``S = L L^T``, a symmetric rank-n product, so P stays *exactly* symmetric every step (no drift
  to be repaired afterwards).  ``symmetrize=False`` uses the literal ``P - K (Y P)``.
* **Bounded covariance (information floor).**  Without excitation ``P`` grows like ``lam^-k``
  (at lam = 0.95 and 1 kHz it overflows in about 14 s).  When the step ``P <- P / lam`` would take
  ``trace(P)`` above ``p_max`` the step is replaced by the information-floor step of
  Salgado, Goodwin and Middleton (1988)::

      H <- lam H + (1 - lam) I / p_max + Y^T Y,   i.e.   P <- P' (lam I + (1 - lam) P' / p_max)^-1

  with ``P' = P - K Y P``.  It acts direction by direction: unexcited directions settle at
  ``p_max`` while excited ones keep forgetting at ``lam`` (a scalar trace bound would instead stop
  forgetting everywhere).  Every eigenvalue of P then stays below ``max(lambda_max(P_0), p_max)``.
  While the data excite, ``trace(P)`` stays far below the default ``p_max = trace(P_0)`` and the
  recursion is exactly the exponentially weighted one (``n_bounded_`` counts the floor steps).

Adaptive recall (event-triggered RLS): with ``recall_threshold = r`` a sample updates only if
the normalized innovation ``e^T S^-1 e`` exceeds ``r`` (a chi-square test: ``e^T S^-1 e`` is in
(units of tau)^2 and about ``sigma^2 chi2(n)`` for noise std ``sigma``, so
``r = sigma**2 * scipy.stats.chi2.ppf(q, n)`` updates on roughly a fraction ``1 - q`` of the
samples once converged), or if ``recall_max_interval`` samples have passed since the last update
(forced refresh), or -- ``recall_uncertainty = u``, default 1 -- while the parameter uncertainty
dominates the innovation covariance, ``tr(Y P Y^T) > u n lam``.  The last trigger matters at
start-up: with ``P_0 = 1e4 I`` every innovation is consistent with the prior, so the pure gate
(``recall_uncertainty=None``) learns only at the forced refreshes (measured, n = 2, p = 8,
20 000 samples: a-priori RMSE 2.6x that of always updating; with the trigger within 1 % at
1.5-10 % updates).  Skipped samples change nothing (no forgetting either), so with a gate the
memory counts updates, not samples.

Speed (per-step cost is dominated by numpy call overhead for these tiny arrays): the state is
stored as ``Z = [[P_s, theta], [0, 1]]`` with ``P = sigma P_s``, so that one product
``[Y, -tau] Z`` gives ``[Y P_s, -e]`` and forgetting is a scalar multiply of ``sigma``; the
``n x n`` Cholesky factor of ``S`` is computed in plain Python floats for n <= 3; the symmetric
downdate is one ``syrk``; small-array ``ndarray.dot(b, out)`` avoids ``np.dot`` dispatch; and
``trace(P)`` is evaluated only when the bound could be reached (it grows at most by ``1/lam`` per
update).  Per updating step (n <= 3): four small BLAS products and one in-place subtraction
(``fit``: ~9 us for n = 2, p = 6 on the 2-core test machine, where one numpy call costs
~0.7 us).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..errors import DatasetError, ExcitationError, ModelError, SolverError
from .._blas import single_threaded_blas

__all__ = [
    "RecursiveLeastSquares",
    "exponentially_weighted_lstsq",
    "memory_to_lam",
    "lam_to_memory",
]

_DEFAULT_ALPHA = 1e4
_PY_CHOL_MAX_N = 3  # n x n Cholesky of S in Python floats up to this n, LAPACK above
_BLOCK = 4096  # samples per vectorized regressor preparation in partial_fit
_FOLD = 1e8  # fold the scalar factor sigma (>= 1, grows by 1/lam per update) into P_s above this


# --------------------------------------------------------------------------------------------
# forgetting factor <-> memory
# --------------------------------------------------------------------------------------------


def memory_to_lam(memory: float, dt: float) -> float:
    """Forgetting factor for a memory time: ``lam = 1 - dt / memory``.

    ``memory`` and ``dt`` in seconds (or both in samples with ``dt = 1``); ``memory = inf``
    gives ``lam = 1``.  Raises :class:`ModelError` unless ``memory > dt > 0``.
    """
    dt = _positive_float(dt, "dt")
    try:
        memory = float(memory)
    except (TypeError, ValueError):
        raise ModelError(f"memory must be a number of seconds, got {memory!r}") from None
    if not memory > dt:  # also rejects NaN
        raise ModelError(
            f"memory must be longer than the sample time dt = {dt:g} s (lam = 1 - dt/memory "
            f"must lie in (0, 1]), got memory = {memory!r}"
        )
    return 1.0 if math.isinf(memory) else 1.0 - dt / memory


def lam_to_memory(lam: float, dt: float = 1.0) -> float:
    """Memory of a forgetting factor: ``dt / (1 - lam)`` (seconds; samples with ``dt = 1``).

    ``lam = 1`` gives ``inf``.  Raises :class:`ModelError` unless ``0 < lam <= 1`` and ``dt > 0``.
    """
    lam = _check_lam(lam)
    dt = _positive_float(dt, "dt")
    return math.inf if lam == 1.0 else dt / (1.0 - lam)


# --------------------------------------------------------------------------------------------
# batch reference
# --------------------------------------------------------------------------------------------


def exponentially_weighted_lstsq(
    Y: Any,
    tau: Any,
    lam: float = 1.0,
    P0: Any = None,
    theta0: Any = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Batch minimiser of the exponentially weighted cost that RLS minimises recursively.

    Minimises ``sum_{i=1..k} lam^(k-i) ||tau_i - Y_i theta||^2
    + lam^k (theta - theta0)^T P0^-1 (theta - theta0)`` over ``theta`` (k = N samples).

    Parameters
    ----------
    Y : (N, n, p) regressors.  tau : (N, n) outputs (e.g. N m).
    lam : forgetting factor in (0, 1].
    P0 : None (no prior; the data alone must determine theta), a scalar ``alpha`` (``alpha I``)
        or a (p, p) symmetric positive definite matrix.
    theta0 : (p,) prior mean, zero by default.

    Returns
    -------
    theta : (p,) minimiser.
    P : (p, p) inverse of the weighted information matrix
        ``H = sum_i lam^(k-i) Y_i^T Y_i + lam^k P0^-1`` (what RLS reports as ``P``).

    Solved by a QR factorization of the square-root-weighted stacked rows (no normal equations).
    Raises :class:`ModelError` for bad shapes or settings, :class:`ExcitationError` if ``H`` is
    singular (no prior and rank-deficient data).
    """
    Y, tau = _check_batch(Y, tau)
    N, n, p = Y.shape
    lam = _check_lam(lam)
    theta0 = np.zeros(p) if theta0 is None else _check_theta0(theta0, p)
    # weights lam^(N-1-i) for the 0-based sample i, computed in logs (no overflow, clean underflow)
    exponents = np.arange(N - 1, -1, -1, dtype=float)
    sqrt_w = np.exp(0.5 * exponents * math.log(lam)) if lam < 1.0 else np.ones(N)
    rows = [(Y * sqrt_w[:, None, None]).reshape(N * n, p)]
    rhs = [(tau * sqrt_w[:, None]).reshape(N * n)]
    if P0 is not None:
        P0 = _check_P0(P0, p)
        # R0^T R0 = P0^-1 with R0 = L^-1, P0 = L L^T
        L = np.linalg.cholesky(P0)
        R0 = np.linalg.solve(L, np.eye(p))
        sqrt_prior = math.exp(0.5 * N * math.log(lam)) if lam < 1.0 else 1.0
        rows.append(sqrt_prior * R0)
        rhs.append(sqrt_prior * (R0 @ theta0))
    A = np.concatenate(rows)
    b = np.concatenate(rhs)
    if A.shape[0] < p:
        raise ExcitationError(
            f"{A.shape[0]} equations for p = {p} parameters and no prior: pass P0 or more samples"
        )
    Q, R = np.linalg.qr(A, mode="reduced")
    d = np.abs(np.diag(R))
    if not d.min() > max(A.shape) * np.finfo(float).eps * d.max():
        raise ExcitationError(
            "the weighted regressor is rank deficient (smallest/largest |R_ii| = "
            f"{d.min() / d.max():.1e}): the data do not excite every parameter; pass a prior P0"
        )
    Rinv = np.linalg.solve(R, np.eye(p))  # R is p x p upper triangular, well conditioned enough
    theta = Rinv @ (Q.T @ b)
    P = Rinv @ Rinv.T
    return theta, 0.5 * (P + P.T)


# --------------------------------------------------------------------------------------------
# recursive estimator
# --------------------------------------------------------------------------------------------


class _ReplayedRLS:
    """What the recursive estimators share: ``fit`` (reset, then :meth:`partial_fit`), ``predict``,
    the fitted attributes and ``summary``.

    A subclass provides ``reset``, ``partial_fit`` (ending in :meth:`_store_replay`), ``theta``,
    ``P``, ``_n_params()`` (p, or None while unknown), ``_live_theta()`` (the state's (p,) estimate,
    not a copy), the settings ``lam``, ``dt``,
    ``recall_threshold``, ``recall_max_interval`` and the state ``_n`` (outputs or None),
    ``_p_max``, ``_n_seen``, ``_n_updates``, ``_n_bounded``, ``_sse``, ``_n_replayed`` (reset to
    None / 0 by ``reset``).
    """

    def fit(self, Y: Any, tau: Any):
        """Replay a log from the prior: ``Y`` (N, n, p), ``tau`` (N, n).  Returns self.

        Sets ``apriori_error_`` (N, n): ``tau_k - Y_k theta_(k-1)``, the one-step-ahead error
        before each update, and ``updated_`` (N,) bool.  Raises :class:`ModelError` for bad
        shapes, :class:`~mfid.errors.DatasetError` for NaN/inf.
        """
        self.reset()
        return self.partial_fit(Y, tau)

    def _store_replay(self, err: np.ndarray, flags: np.ndarray):
        """End of a replay: a-priori errors (N, n) and update flags (N,) kept; returns self."""
        self.apriori_error_ = err
        self.updated_ = flags
        sse = np.einsum("ij,ij->j", err, err)
        self._sse = sse if self._sse is None else self._sse + sse
        self._n_replayed += err.shape[0]
        return self

    def predict(self, Y: Any) -> np.ndarray:
        """``Y @ theta``: ``Y`` (..., n, p) -> (..., n), e.g. predicted torques in N m (zeros
        while p is unknown).  Raises :class:`ModelError` for a last axis other than p."""
        Y = np.asarray(Y, dtype=float)
        p = self._n_params()
        if p is None:
            if Y.ndim < 1:
                raise ModelError(f"predict expects Y of shape (..., n, p), got {Y.shape}")
            return np.zeros(Y.shape[:-1])
        if Y.ndim < 1 or Y.shape[-1] != p:
            raise ModelError(
                f"predict expects Y of shape (..., n, p) with p = {p}, got {Y.shape}"
            )
        return Y @ self._live_theta()

    def _require_fitted(self, name: str) -> None:
        if self._n_seen == 0:
            raise AttributeError(
                f"{name} is not available before the first sample (call fit or update)"
            )

    @property
    def theta_(self) -> np.ndarray:
        """Estimate after the last sample, (p,)."""
        self._require_fitted("theta_")
        return self.theta

    @property
    def P_(self) -> np.ndarray:
        """Covariance factor after the last sample, (p, p)."""
        self._require_fitted("P_")
        return self.P

    @property
    def n_samples_(self) -> int:
        """Samples processed since the last reset/fit."""
        self._require_fitted("n_samples_")
        return self._n_seen

    @property
    def n_updates_(self) -> int:
        """Samples that updated theta and P."""
        self._require_fitted("n_updates_")
        return self._n_updates

    @property
    def update_fraction_(self) -> float:
        """``n_updates_ / n_samples_`` (1 without a recall threshold)."""
        self._require_fitted("update_fraction_")
        return self._n_updates / self._n_seen

    @property
    def n_bounded_(self) -> int:
        """Updates in which the information floor (``p_max``) acted."""
        self._require_fitted("n_bounded_")
        return self._n_bounded

    def summary(self) -> dict:
        """Plain dict of settings and diagnostics (JSON-serialisable).

        Keys: ``lam``, ``memory_samples`` (``1/(1-lam)``), ``memory_seconds`` (needs ``dt``),
        ``n_outputs``, ``n_params``, ``n_samples``, ``n_updates``, ``update_fraction``,
        ``n_bounded``, ``p_max``, ``trace_P``, ``cond_P``, ``apriori_rmse`` (per output, over the
        samples replayed by fit/partial_fit since the last reset; None if none).
        """
        lam = self.lam
        out: dict[str, Any] = {
            "lam": lam,
            "memory_samples": lam_to_memory(lam),
            "memory_seconds": None if self.dt is None else lam_to_memory(lam, self.dt),
            "recall_threshold": self.recall_threshold,
            "recall_max_interval": self.recall_max_interval,
            "n_outputs": self._n,
            "n_params": self._n_params(),
            "n_samples": self._n_seen,
            "n_updates": self._n_updates,
            "update_fraction": self._n_updates / self._n_seen if self._n_seen else None,
            "n_bounded": self._n_bounded,
            "p_max": None if self._n_params() is None else self._p_max,
            "trace_P": None,
            "cond_P": None,
            "apriori_rmse": None,
        }
        if self._n_params() is not None:
            P = self.P
            out["trace_P"] = float(np.trace(P))
            out["cond_P"] = float(np.linalg.cond(P)) if np.isfinite(P).all() else math.inf
        if self._n_replayed:
            out["apriori_rmse"] = np.sqrt(self._sse / self._n_replayed).tolist()
        return out


class RecursiveLeastSquares(_ReplayedRLS):
    """Exponentially weighted recursive least squares, online (``update``) or replayed (``fit``).

    Model: ``tau_k = Y_k theta + v_k``, ``Y_k`` (n, p), ``tau_k`` (n,).  See the module docstring
    for the equations, the covariance bound and adaptive recall.

    Parameters (all keyword-only except ``lam``)
    ----------
    lam : forgetting factor in (0, 1]; default 1 (no forgetting).  Give ``lam`` or ``memory``.
    memory : memory time in seconds, with ``dt``: ``lam = 1 - dt / memory`` (``inf`` -> 1).
    dt : sample time in seconds (needed with ``memory``; otherwise only used by ``summary``).
    alpha : initial covariance ``P_0 = alpha I`` (default 1e4 when ``P0`` is not given).
    theta0 : (p,) initial estimate (warm start); zero by default.
    P0 : (p, p) symmetric positive definite initial covariance, instead of ``alpha``.
    p_max : bound for P (information floor ``I / p_max``, see the module docstring); default
        ``trace(P_0)`` (= ``p alpha``); ``numpy.inf`` disables the bound.
    symmetrize : keep P exactly symmetric (symmetric downdate).  False gives the literal
        textbook update ``P - K (Y P)`` -- only for demonstrating why the remedies exist.
    recall_threshold : None (update on every sample) or ``r >= 0``: update only if
        ``e^T S^-1 e > r`` (units of tau squared) or at the forced refresh.
    recall_max_interval : with a threshold, force an update when this many samples have passed
        since the last one (default 100); None never forces.
    recall_uncertainty : with a threshold, also update while the parameter uncertainty
        dominates the predicted innovation, ``tr(Y P Y^T) > recall_uncertainty * n * lam``
        (default 1: uncertainty share above the noise share).  This keeps the start-up (large
        ``P_0``: every innovation looks consistent with the prior) from waiting for forced
        refreshes.  None gives the paper's pure innovation gate.

    State and results: ``theta`` (p,) and ``P`` (p, p) (copies of the live state), ``theta_``,
    ``P_``, ``n_samples_``, ``n_updates_``, ``update_fraction_``, ``n_bounded_`` (live, after the
    first sample); ``apriori_error_`` (N, n) and ``updated_`` (N,) of the last ``fit`` /
    ``partial_fit`` call.  Raises :class:`ModelError` for bad settings or shapes,
    :class:`~mfid.errors.DatasetError` for non-finite data, :class:`SolverError` if the state
    stops being finite / positive definite (only possible with the safeguards disabled).
    """

    def __init__(
        self,
        lam: float | None = None,
        *,
        memory: float | None = None,
        dt: float | None = None,
        alpha: float | None = None,
        theta0: Any = None,
        P0: Any = None,
        p_max: float | None = None,
        symmetrize: bool = True,
        recall_threshold: float | None = None,
        recall_max_interval: int | None = 100,
        recall_uncertainty: float | None = 1.0,
    ) -> None:
        self.lam, self.dt = _check_lam_memory(lam, memory, dt)
        self.memory = memory
        if alpha is not None and P0 is not None:
            raise ModelError("give either alpha (P0 = alpha I) or an explicit P0, not both")
        if alpha is not None:
            alpha = _check_alpha(alpha)
        elif P0 is None:
            alpha = _DEFAULT_ALPHA
        self.alpha = alpha
        self.theta0 = None if theta0 is None else _check_theta0(theta0, None)
        p0 = None if self.theta0 is None else self.theta0.size
        self.P0 = None if P0 is None else _check_P0(P0, p0)
        if p_max is not None:
            p_max = _positive_float(p_max, "p_max")
        self.p_max = p_max
        if not isinstance(symmetrize, (bool, np.bool_)):
            raise ModelError(f"symmetrize must be True or False, got {symmetrize!r}")
        self.symmetrize = bool(symmetrize)
        self.recall_threshold, self.recall_max_interval, self.recall_uncertainty = _check_recall(
            recall_threshold, recall_max_interval, recall_uncertainty
        )
        self.reset()

    # ---------------------------------------------------------------- state management

    def reset(self) -> RecursiveLeastSquares:
        """Return to the prior (``theta0``, ``P0``); forget all data and counters.  Returns self."""
        self._n = None  # outputs, known after the first sample
        self._Z = None  # (p+1, p+1): [[P_s, theta], [0, 1]], P_s exactly symmetric
        self._buf = None
        self._floor_buf = None
        self._sigma = 1.0  # P = sigma * P_s
        self._countdown = 0  # updates until trace(P) must be checked again
        self._since = 0  # samples since the last update
        self._n_seen = 0
        self._n_updates = 0
        self._n_bounded = 0
        self._sse = None  # sum of squared a-priori errors per output over replays
        self._n_replayed = 0
        self.apriori_error_ = None
        self.updated_ = None
        p = None
        if self.theta0 is not None:
            p = self.theta0.size
        elif self.P0 is not None:
            p = self.P0.shape[0]
        if p is not None:
            self._init_params(p)
        return self

    def _init_params(self, p: int) -> None:
        Z = np.zeros((p + 1, p + 1))
        P0 = self.P0 if self.P0 is not None else self.alpha * np.eye(p)
        Z[:p, :p] = P0
        if self.theta0 is not None:
            Z[:p, p] = self.theta0
        Z[p, p] = 1.0  # last row [0 ... 0 1]: [Y, -tau] @ Z = [Y P_s, Y theta - tau]
        self._Z = Z
        self._p = p
        self._p_max = float(np.trace(P0)) if self.p_max is None else self.p_max
        # the bound can only matter with forgetting and a finite p_max
        self._bounded = self.lam < 1.0 and math.isfinite(self._p_max)
        self._log_inv_lam = -math.log(self.lam) if self.lam < 1.0 else 0.0

    def _init_outputs(self, n: int) -> None:
        p = self._p
        W = np.empty((n, p + 1))
        A = np.empty((n, p + 1))
        AtA = np.empty((p + 1, p + 1))
        Y0 = np.zeros((n, p + 1))
        self._buf = (
            self._Z,
            self._Z[:p, :],  # top rows [P_s, theta]
            W,  # [Y P_s, Y theta - tau]
            W[:, p],  # Y theta - tau = -e
            np.empty((n, n)),  # S_s = Y P_s Y^T
            np.zeros((n, n)),  # R = sqrt(sigma) L^-1, lower triangular
            A,  # R W
            A.T,
            AtA,  # A^T A
            AtA[:p, :],
            n,
        )
        self._Rflat = self._buf[5].reshape(-1)
        self._Y0 = Y0  # [Y, 0] for online updates
        self._Y0T = Y0.T
        self._Y0P = Y0[:, :p]
        self._n = n
        self._lamI = self.lam * np.eye(n)

    def _ensure_shapes(self, n: int, p: int) -> None:
        if self._Z is None:
            self._init_params(p)
        elif p != self._p:
            raise ModelError(
                f"regressor has p = {p} columns but the estimator has {self._p} parameters "
                "(from theta0/P0 or earlier data); call reset() or use a new estimator"
            )
        if self._n is None:
            self._init_outputs(n)
        elif n != self._n:
            raise ModelError(
                f"regressor has n = {n} rows (outputs) but earlier data had {self._n}; call reset()"
            )

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        for key in ("_buf", "_floor_buf", "_Rflat", "_Y0", "_Y0T", "_Y0P"):
            state[key] = None  # buffers and views into _Z: rebuilt on unpickling
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        if self._n is not None:
            self._init_outputs(self._n)

    # ---------------------------------------------------------------- one step

    def _step(self, Yw: np.ndarray, Y0T: np.ndarray, tau: np.ndarray | None) -> tuple[bool, list]:
        """One sample; returns (updated, -e as a list).  Shapes already checked.

        ``Yw`` (n, p+1) is ``[Y, -tau]`` (then ``tau`` is None) or ``[Y, 0]``; ``Y0T`` is
        ``[Y, 0]^T``.  Small-array ``ndarray.dot`` with ``out`` is used throughout: it skips the
        ``np.dot`` dispatch and works on contiguous buffers (about 0.7 us per call here).
        """
        Z, Ztop, W, wl, S, R, A, At, AtA, AtAtop, n = self._buf
        Yw.dot(Z, W)  # [Y P_s, Y theta - tau]  (or [Y P_s, Y theta])
        if tau is not None:
            np.subtract(wl, tau, wl)  # -e
        W.dot(Y0T, S)  # Y P_s Y^T
        sig = self._sigma
        lam = self.lam
        s = S.ravel().tolist()
        w = wl.tolist()
        # Cholesky S = lam I + sig S_s = L L^T in floats; stat = |L^-1 w|^2 = e^T S^-1 e
        if n == 2:
            a = lam + sig * s[0]
            if not a > 0.0:
                self._raise_state(Yw, tau)
            l11 = math.sqrt(a)
            l21 = sig * s[1] / l11
            q = lam + sig * s[3] - l21 * l21
            if not q > 0.0:
                self._raise_state(Yw, tau)
            i11 = 1.0 / l11
            i22 = 1.0 / math.sqrt(q)
            i21 = -l21 * i11 * i22
            z0 = i11 * w[0]
            z1 = i21 * w[0] + i22 * w[1]
            stat = z0 * z0 + z1 * z1
        elif n == 1:
            a = lam + sig * s[0]
            if not a > 0.0:
                self._raise_state(Yw, tau)
            i11 = 1.0 / math.sqrt(a)
            stat = w[0] * w[0] * i11 * i11
        elif n <= _PY_CHOL_MAX_N:
            Linv = _chol_inv_lower(s, n, lam, sig)
            if Linv is None:
                self._raise_state(Yw, tau)
            stat = 0.0
            for i in range(n):
                zi = 0.0
                ii = i * n
                for j in range(i + 1):
                    zi += Linv[ii + j] * w[j]
                stat += zi * zi
        else:  # LAPACK is cheaper than Python loops from n = 4 on
            np.multiply(S, sig, S)
            np.add(S, self._lamI, S)
            try:
                Linv = np.linalg.inv(np.linalg.cholesky(S))
            except np.linalg.LinAlgError:
                self._raise_state(Yw, tau)
            z = Linv.dot(wl)
            stat = float(z.dot(z))
        if not math.isfinite(stat):
            self._raise_state(Yw, tau)
        self._n_seen += 1
        r = self.recall_threshold
        if r is not None:
            self._since += 1
            m = self.recall_max_interval
            if stat <= r and (m is None or self._since < m):
                u = self.recall_uncertainty  # uncertainty trigger: tr(Y P Y^T) > u n lam
                if u is None or sig * sum(s[:: n + 1]) <= u * n * lam:
                    return False, w
            self._since = 0
        self._n_updates += 1
        sq = math.sqrt(sig)
        if n == 2:
            R[0, 0] = sq * i11
            R[1, 0] = sq * i21
            R[1, 1] = sq * i22
        elif n == 1:
            R[0, 0] = sq * i11
        elif n <= _PY_CHOL_MAX_N:
            self._Rflat[:] = Linv
            R *= sq
        else:
            np.multiply(Linv, sq, R)
        R.dot(W, A)
        At.dot(A, AtA)  # symmetric rank-n product (BLAS syrk): exactly symmetric
        np.subtract(Ztop, AtAtop, Ztop)  # [P_s - (Y P_s)^T sig S^-1 (Y P_s), theta + K e]
        if lam < 1.0:
            # forgetting P <- P'/lam as a scalar on P = sig P_s, unless the bound may be reached
            if self._bounded:
                self._countdown -= 1
                if self._countdown <= 0 and self._check_bound():
                    return True, w
            sig /= lam
            if sig > _FOLD:
                self._fold(sig)
            else:
                self._sigma = sig
        return True, w

    def _check_bound(self) -> bool:
        """Before forgetting: apply the floor step if trace(P'/lam) > p_max (returns True);
        otherwise schedule the next check (trace grows at most by 1/lam per update)."""
        p = self._p
        trace = self._sigma * sum(self._Z.ravel()[:: p + 2][:p].tolist())
        if not trace > 0.0:
            raise SolverError(
                f"RLS covariance lost positive definiteness (trace(P) = {trace!r}) after "
                f"sample {self._n_seen - 1}"
            )
        if trace > self.lam * self._p_max:
            self._floor_step()
            self._countdown = 1
            return True
        steps = math.log(self._p_max / trace) / self._log_inv_lam
        self._countdown = max(1, int(steps * (1.0 - 1e-9)))
        return False

    def _fold(self, sig: float) -> None:
        """Move the scalar factor into the stored matrix: P_s <- sig P_s, sig <- 1."""
        p = self._p
        Pv = self._Z[:p, :p]
        np.multiply(Pv, sig, out=Pv)
        self._sigma = 1.0

    def _floor_step(self) -> None:
        """P <- P' (lam I + (1 - lam) P' / p_max)^-1  (information floor I / p_max)."""
        p = self._p
        lam = self.lam
        if self._floor_buf is None:
            self._floor_buf = (np.empty((p, p)), np.empty((p, p)), lam * np.eye(p))
        Pp, A, lamI = self._floor_buf
        Pv = self._Z[:p, :p]
        np.multiply(Pv, self._sigma, out=Pp)
        np.multiply(Pp, (1.0 - lam) / self._p_max, out=A)
        np.add(A, lamI, out=A)
        Pn = np.linalg.solve(A, Pp)
        np.add(Pn, Pn.T, out=Pv)
        np.multiply(Pv, 0.5, out=Pv)
        self._sigma = 1.0
        self._n_bounded += 1

    def _step_textbook(self, Y: np.ndarray, tau: np.ndarray) -> tuple[bool, list]:
        """Literal textbook update (no symmetrization): the reference for what goes wrong."""
        p, lam = self._p, self.lam
        Z = self._Z
        P = Z[:p, :p]
        theta = Z[:p, p]
        PYt = P @ Y.T
        S = Y @ PYt
        S.flat[:: self._n + 1] += lam
        e = tau - Y @ theta
        w = (-e).tolist()
        try:
            Sinv = np.linalg.inv(S)
        except np.linalg.LinAlgError:
            self._raise_state(Y, tau)
        stat = float(e @ Sinv @ e)
        if not math.isfinite(stat):
            self._raise_state(Y, tau)
        self._n_seen += 1
        r = self.recall_threshold
        if r is not None:
            self._since += 1
            m = self.recall_max_interval
            if stat <= r and (m is None or self._since < m):
                u = self.recall_uncertainty
                if u is None or float(np.trace(S)) - self._n * lam <= u * self._n * lam:
                    return False, w
            self._since = 0
        self._n_updates += 1
        K = PYt @ Sinv
        theta += K @ e
        P -= K @ (Y @ P)
        if lam < 1.0:
            if self._bounded and float(np.trace(P)) > lam * self._p_max:
                self._floor_step()
            else:
                P /= lam
        return True, w

    def _raise_state(self, Y: np.ndarray, tau: np.ndarray | None) -> None:
        if not (np.isfinite(Y).all() and (tau is None or np.isfinite(tau).all())):
            raise DatasetError(
                f"sample {self._n_seen}: Y or tau contains NaN or inf; drop or interpolate "
                "such samples"
            )
        raise SolverError(
            f"RLS state is no longer finite / positive definite at sample {self._n_seen} "
            f"(lam = {self.lam:g}, symmetrize = {self.symmetrize}, p_max = {self._p_max:g}); "
            "keep symmetrize=True and a finite p_max"
        )

    # ---------------------------------------------------------------- online API

    def update(self, Y: Any, tau: Any) -> bool:
        """Process one sample: ``Y`` (n, p), ``tau`` (n,).  Returns whether theta/P were updated.

        Without ``recall_threshold`` every sample updates.  Raises :class:`ModelError` for
        shapes that differ from earlier samples, :class:`~mfid.errors.DatasetError` for NaN/inf
        (the state is left untouched).
        """
        Y = np.asarray(Y, dtype=float)
        tau = np.asarray(tau, dtype=float)
        if Y.ndim != 2 or tau.shape != Y.shape[:1]:
            raise ModelError(
                f"update expects Y of shape (n, p) and tau of shape (n,), got {Y.shape} and "
                f"{tau.shape}; use fit/partial_fit for (N, n, p) arrays"
            )
        if self._n is None or Y.shape != (self._n, self._p):
            self._ensure_shapes(*Y.shape)  # initializes, or raises with a precise message
        if not self.symmetrize:
            with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
                return self._step_textbook(Y, tau)[0]
        self._Y0P[...] = Y
        return self._step(self._Y0, self._Y0T, tau)[0]

    @property
    def theta(self) -> np.ndarray:
        """Current estimate, (p,) (a copy)."""
        self._require_params()
        return self._Z[: self._p, self._p].copy()

    @property
    def P(self) -> np.ndarray:
        """Current covariance factor, (p, p) (a copy; ``sigma^2 P`` is the parameter covariance
        for noise std ``sigma`` when lam = 1)."""
        self._require_params()
        return self._sigma * self._Z[: self._p, : self._p]

    def _require_params(self) -> None:
        if self._Z is None:
            raise ModelError(
                "the number of parameters is not known yet: pass theta0 or P0, or call "
                "update/fit first"
            )

    # ---------------------------------------------------------------- offline API

    @single_threaded_blas
    def partial_fit(self, Y: Any, tau: Any) -> RecursiveLeastSquares:
        """Like :meth:`fit` but continue from the current state (chunked logs).  Returns self."""
        Y, tau = _check_batch(Y, tau)
        N, n, p = Y.shape
        self._ensure_shapes(n, p)
        flags: list[bool] = []
        errs: list[list] = []
        add_flag = flags.append
        add_err = errs.append
        if not self.symmetrize:
            # the textbook mode may overflow on purpose: it ends in SolverError, not warnings
            step_tb = self._step_textbook
            with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
                for Yk, tauk in zip(Y, tau):
                    u, w = step_tb(Yk, tauk)
                    add_flag(u)
                    add_err(w)
        else:
            step = self._step
            for b0 in range(0, N, _BLOCK):
                Yb = Y[b0 : b0 + _BLOCK]
                Yw = np.empty(Yb.shape[:2] + (p + 1,))  # [Y, -tau] per sample
                Yw[..., :p] = Yb
                np.negative(tau[b0 : b0 + _BLOCK], out=Yw[..., p])
                Y0 = np.zeros_like(Yw)  # [Y, 0]
                Y0[..., :p] = Yb
                for Ywk, Y0Tk in zip(Yw, Y0.transpose(0, 2, 1)):
                    u, w = step(Ywk, Y0Tk, None)
                    add_flag(u)
                    add_err(w)
        err = np.array(errs, dtype=float).reshape(N, n)
        np.negative(err, out=err)
        return self._store_replay(err, np.array(flags, dtype=bool))

    def _n_params(self) -> int | None:
        return None if self._Z is None else self._p

    def _live_theta(self) -> np.ndarray:
        return self._Z[: self._p, self._p]

    def __repr__(self) -> str:
        return (
            f"RecursiveLeastSquares(lam={self.lam:g}, p_max={self.p_max!r}, "
            f"recall_threshold={self.recall_threshold!r})"
        )


# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------


def _chol_inv_lower(s: list, n: int, lam: float, sig: float) -> list | None:
    """``L^-1`` (row-major flat list) for ``S = lam I + sig S_s = L L^T``, ``S_s`` row-major flat.

    Plain-Python Cholesky for small n (no LAPACK call overhead); None if S is not positive definite.
    """
    L = [0.0] * (n * n)
    for i in range(n):
        ii = i * n
        for j in range(i + 1):
            jj = j * n
            acc = sig * s[ii + j]
            for k in range(j):
                acc -= L[ii + k] * L[jj + k]
            if i == j:
                acc += lam
                if not acc > 0.0:
                    return None
                L[ii + i] = math.sqrt(acc)
            else:
                L[ii + j] = acc / L[jj + j]
    X = [0.0] * (n * n)
    for i in range(n):
        ii = i * n
        d = 1.0 / L[ii + i]
        X[ii + i] = d
        for j in range(i):
            acc = 0.0
            for k in range(j, i):
                acc -= L[ii + k] * X[k * n + j]
            X[ii + j] = acc * d
    return X


def _positive_float(x: Any, name: str) -> float:
    try:
        v = float(x)
    except (TypeError, ValueError):
        raise ModelError(f"{name} must be a positive number, got {x!r}") from None
    if not v > 0.0:  # rejects NaN too
        raise ModelError(f"{name} must be > 0, got {x!r}")
    return v


def _check_lam(lam: Any) -> float:
    try:
        v = float(lam)
    except (TypeError, ValueError):
        raise ModelError(
            f"lam (forgetting factor) must be a number in (0, 1], got {lam!r}"
        ) from None
    if not 0.0 < v <= 1.0:
        raise ModelError(
            f"lam (forgetting factor) must lie in (0, 1], got {lam!r}; for a memory time use "
            "memory=..., dt=... (lam = 1 - dt/memory)"
        )
    return v


def _check_lam_memory(lam: Any, memory: Any, dt: Any) -> tuple[float, float | None]:
    """(lam, dt) from ``lam`` or ``memory`` [s] with ``dt`` [s]; neither gives lam = 1."""
    if dt is not None:
        dt = _positive_float(dt, "dt")
    if memory is not None:
        if lam is not None:
            raise ModelError(
                f"give either lam or memory, not both (got lam = {lam!r}, memory = {memory!r})"
            )
        if dt is None:
            raise ModelError(
                "memory is in seconds and needs the sample time dt (lam = 1 - dt/memory)"
            )
        lam = memory_to_lam(memory, dt)
    return (1.0 if lam is None else _check_lam(lam)), dt


def _check_alpha(alpha: Any) -> float:
    alpha = _positive_float(alpha, "alpha")
    if math.isinf(alpha):
        raise ModelError("alpha must be finite (P0 = alpha I), got inf")
    return alpha


def _check_recall(
    recall_threshold: Any, recall_max_interval: Any, recall_uncertainty: Any
) -> tuple[float | None, int | None, float | None]:
    """The adaptive-recall settings, checked: (threshold, max_interval, uncertainty)."""
    if recall_threshold is not None:
        try:
            r = float(recall_threshold)
        except (TypeError, ValueError):
            r = math.nan
        if not r >= 0.0:
            raise ModelError(
                "recall_threshold must be None or a number >= 0 (a bound on e^T S^-1 e in "
                f"units of tau squared), got {recall_threshold!r}"
            )
        recall_threshold = r
    if recall_max_interval is not None:
        if (
            isinstance(recall_max_interval, (bool, np.bool_))
            or not isinstance(recall_max_interval, (int, np.integer))
            or recall_max_interval < 1
        ):
            raise ModelError(
                "recall_max_interval must be None or an integer number of samples >= 1, "
                f"got {recall_max_interval!r}"
            )
        recall_max_interval = int(recall_max_interval)
    if recall_uncertainty is not None:
        try:
            u = float(recall_uncertainty)
        except (TypeError, ValueError):
            u = math.nan
        if not u > 0.0:
            raise ModelError(
                "recall_uncertainty must be None or a number > 0 (update while "
                f"tr(Y P Y^T) > recall_uncertainty * n * lam), got {recall_uncertainty!r}"
            )
        recall_uncertainty = u
    return recall_threshold, recall_max_interval, recall_uncertainty


def _check_theta0(theta0: Any, p: int | None) -> np.ndarray:
    try:
        t = np.array(theta0, dtype=float)
    except (TypeError, ValueError):
        raise ModelError(f"theta0 must be a 1-D array of numbers, got {theta0!r}") from None
    if t.ndim != 1 or t.size == 0:
        raise ModelError(f"theta0 must have shape (p,), got {t.shape}")
    if p is not None and t.size != p:
        raise ModelError(f"theta0 has {t.size} entries but the problem has p = {p} parameters")
    if not np.isfinite(t).all():
        raise ModelError("theta0 contains NaN or inf")
    return t


def _check_P0(P0: Any, p: int | None) -> np.ndarray:
    if np.ndim(P0) == 0:
        if p is None:
            raise ModelError("a scalar P0 needs the number of parameters: pass a (p, p) matrix")
        return _positive_float(P0, "P0") * np.eye(p)
    try:
        M = np.array(P0, dtype=float)
    except (TypeError, ValueError):
        raise ModelError(f"P0 must be a (p, p) matrix, got {P0!r}") from None
    if M.ndim != 2 or M.shape[0] != M.shape[1] or M.shape[0] == 0:
        raise ModelError(f"P0 must be a square (p, p) matrix, got shape {M.shape}")
    if p is not None and M.shape[0] != p:
        raise ModelError(f"P0 is {M.shape} but theta0 has p = {p} entries")
    if not np.isfinite(M).all():
        raise ModelError("P0 contains NaN or inf")
    if not np.allclose(M, M.T, rtol=1e-10, atol=0.0):
        raise ModelError("P0 must be symmetric")
    M = 0.5 * (M + M.T)
    try:
        np.linalg.cholesky(M)
    except np.linalg.LinAlgError:
        raise ModelError("P0 must be positive definite (Cholesky failed)") from None
    return M


def _check_batch(Y: Any, tau: Any) -> tuple[np.ndarray, np.ndarray]:
    Y = np.ascontiguousarray(Y, dtype=float)
    tau = np.ascontiguousarray(tau, dtype=float)
    if Y.ndim != 3:
        raise ModelError(
            f"Y must have shape (N, n, p) (samples, outputs, parameters), got {Y.shape}; "
            "for one output use Y[:, None, :]"
        )
    N, n, p = Y.shape
    if N == 0 or n == 0 or p == 0:
        raise ModelError(f"Y must be non-empty, got shape {Y.shape}")
    if tau.shape != (N, n):
        raise ModelError(
            f"tau must have shape (N, n) = {(N, n)} to match Y {Y.shape}, got {tau.shape}"
        )
    if not (np.isfinite(Y).all() and np.isfinite(tau).all()):
        bad = np.flatnonzero(~(np.isfinite(Y).all(axis=(1, 2)) & np.isfinite(tau).all(axis=1)))
        raise DatasetError(
            f"Y or tau contains NaN or inf at {bad.size} samples (first: {bad[0]}); "
            "drop or interpolate them first"
        )
    return Y, tau
