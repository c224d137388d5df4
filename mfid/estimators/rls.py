"""Recursive least squares for ``tau_k = Y_k theta + v_k`` (the paper's Kalman form), one class.

Per sample ``Y_k`` is ``(n, p)`` (n outputs, e.g. joint torques in N m; p parameters) and
``tau_k`` is ``(n,)``.  One update with forgetting factor ``lam`` in (0, 1]::

    S = lam I + Y P Y^T        e = tau - Y theta        (a-priori error)
    K = P Y^T S^-1               theta <- theta + K e     P <- (P - K Y P) / lam

Started from ``theta_0`` (zero or a warm start) and ``P_0 = alpha I`` this is exactly the minimiser
of ``sum_i lam^(k-i) ||tau_i - Y_i theta||^2 + lam^k (theta - theta_0)^T P_0^-1 (theta - theta_0)``
(see :func:`exponentially_weighted_lstsq`), with ``P_k`` the inverse of the weighted information
matrix.  Memory: ``1 / (1 - lam)`` samples, ``dt / (1 - lam)`` seconds.

Engine.  Every sample is one call of the compiled :func:`mfid.estimators._rls_kernels.rls_step`
(a log replay, one call of :func:`~mfid.estimators._rls_kernels.rls_fit`).  The state is
``P = sigma P_s`` (forgetting is a scalar division of sigma, folded into ``P_s`` above 1e8) and the
downdate is the symmetric rank-n product ``P_s - B^T B`` with ``B = sqrt(sigma) L^-1 Y P_s``,
``S = L L^T``: P stays exactly symmetric every step.  ``Y P_s`` uses only the non-zero entries of Y
(the dynamics-informed regressor is about two-thirds zeros), so a sample costs about
``2 nnz(Y) p + 2 n p^2`` flops; the downdate of one sample is deferred to the start of the next (one
call runs the downdate, two rows of P_s at a time, then ``Y P_s``, and the rest of the update is
O((n + nnz(Y)) p)).  Storage of P_s: with one equation per update (n = 1, the model-free controller's
default) the upper triangle packed by rows, and one pass over it both applies the pending downdate and
forms ``y P_s`` (the dot product of each new row with y, and y_i times the row for the column part): half
the bytes of the full matrix, read and written once (p = 308: 380 KB instead of 759 KB written and 227 KB
read again; about 0.7x the time of the full kernels, ``validation/bench_mfctc.py``).  With more equations
the full matrix stays, its ``Y P_s`` over the non-zero entries of Y only, which the packed dot products
would not exploit (packed: 0.99x at n = 2, 1.3x at n = 7).

Bounded covariance (information floor).  Without excitation ``P`` grows like ``lam^-k`` (at lam = 0.95
and 1 kHz it overflows in about 14 s).  The floor of Salgado, Goodwin and Middleton (1988) keeps
``H = P^-1 >= I / p_max`` direction by direction (unexcited directions settle near ``p_max``, excited
ones keep forgetting at lam), default ``p_max = trace(P_0)``.  ``floor_every`` chooses when it acts:

* ``None``: whenever the step ``P <- P' / lam`` would take ``trace(P)`` above ``p_max``, it is replaced
  by ``H <- lam H + (1 - lam) I / p_max + Y^T Y``, i.e. ``P <- P' (lam I + (1 - lam) P' / p_max)^-1``.
  Every eigenvalue of P stays below ``max(lambda_max(P_0), p_max)``; until the bound is reached the
  recursion is exactly the exponentially weighted one.  Once unexcited directions reach it (at
  lam = 0.98 within a few hundred samples of poor excitation) each step costs an O(p^3) solve.
* ``K`` (integer): every K updates the catch-up floor ``H <- H + (1 - lam^K) I / p_max``
  (``P <- P (I + (1 - lam^K) P / p_max)^-1``), O(p^3) / K per update; eigenvalues stay below about
  ``lam^-K p_max``.
* ``"auto"``: K = :func:`floor_period` (at lam = 0.98: 50 below 150 parameters, else 100; other lam scale K
  to the same growth bound lam^-K).
* ``"spread"``: the catch-up floor spread over every update, without an O(p^3) step: each update also
  carries ``m = max(1, floor(p / K))`` floor rows ``w e_i^T`` (K = :func:`floor_period`,
  :func:`spread_floor_rows`) with zero innovation (``H <- lam H + Y^T Y + w^2 sum_i e_i e_i^T``), the
  coordinate directions i taken in turn, so that every direction receives ``w^2 = (1 - lam^C) / p_max``
  once per cycle of ``C = ceil(p / m)`` updates (``K <= C < 2 K`` for p >= K, C = p below): the bound
  of the periodic floor of period C, eigenvalues below about ``lam^-C p_max`` (p = 308: m = 3, C = 103,
  8.0x at lam = 0.98, against 7.5x for the period K = 100), at the cost of ``m`` more rows in each
  update (cost per update even, for a control loop).  Fewer rows make the cycle longer and the bound
  weaker in proportion in the exponent (m = 1 at p = 308: C = 308, 504x); slower forgetting needs fewer rows
  for the same bound (K scales with 1 / ln lam: lam = 0.98^(1/7) at p = 308, m = 1, C = 308, 2.4x).

Both need ``lam < 1`` and a finite ``p_max``; ``n_bounded_`` counts the floor steps.

Square-root information form (``form``).  The same estimate propagated as ``R theta = z`` with ``R^T R``
the weighted information matrix (times sigma): each sample is one QR update of ``[R; sqrt(sigma) Y]`` by
Householder reflections (:func:`mfid.estimators._rls_kernels.sqrt_info_step`, about (n + 5/4) p^2
multiply-adds, four reflections per pass over R for n <= 7) and a back-substitution for theta (per sample
in ``update``; once per call in ``fit``/``partial_fit``, which take each a-priori error from the update
itself, :func:`mfid.estimators._rls_kernels.sqrt_info_apriori`).  It is backward stable: on an
ill-conditioned problem its estimate keeps the accuracy of a batch QR solve, where the Kalman covariance
update loses up to cond(P) eps
(validation/bench_rls.py measures both against the exact minimiser).  It carries neither the information
floor nor adaptive recall (both need P), so ``form="auto"`` uses it only without them (lam = 1, the
identification default, or ``p_max=inf``); ``P_`` is then formed on demand, ``R^-1 R^-T`` (O(p^3)).

Adaptive recall (event-triggered RLS): with ``recall_threshold = r`` a sample updates only if
the normalized innovation ``e^T S^-1 e`` exceeds ``r`` (a chi-square test: ``e^T S^-1 e`` is in
(units of tau)^2 and about ``sigma^2 chi2(n)`` for noise std ``sigma``, so
``r = sigma**2 * scipy.stats.chi2.ppf(q, n)`` updates on roughly a fraction ``1 - q`` of the
samples once converged), or if ``recall_max_interval`` samples have passed since the last update
(forced refresh), or -- ``recall_uncertainty = u``, default 1 -- while the parameter uncertainty
dominates the innovation covariance, ``tr(Y P Y^T) > u n lam``.  The last trigger matters at
start-up: with ``P_0 = 1e4 I`` every innovation is consistent with the prior, so the pure gate
(``recall_uncertainty=None``) learns only at the forced refreshes.  Skipped samples change nothing
(no forgetting either), so with a gate the memory counts updates, not samples.

Fused use (the model-free controller).  :meth:`RecursiveLeastSquares.kernel_state` returns the live
state arrays; a compiled caller passes them to ``rls_step`` together with its own Y and tau, which is
exactly :meth:`RecursiveLeastSquares.update` without the Python call.
"""

from __future__ import annotations

import math
import warnings
from typing import Any, NamedTuple

import numpy as np

from ..errors import DatasetError, ExcitationError, ModelError, SolverError
from . import _rls_kernels as _k

__all__ = [
    "RecursiveLeastSquares",
    "RLSKernelState",
    "RLSSqrtState",
    "exponentially_weighted_lstsq",
    "floor_period",
    "spread_floor_rows",
    "memory_to_lam",
    "lam_to_memory",
]

_DEFAULT_ALPHA = 1e4


def floor_period(p: int, lam: float = 0.98) -> int:
    """The floor period K of ``floor_every="auto"`` for p parameters and forgetting factor lam: at lam = 0.98,
    50 below 150 parameters, else 100 (the floor's O(p^3) solve every K updates bounds the growth between
    floors by lam^-K = 2.7x and 7.5x); other lam scale K to the same bound, ``K(lam) = round(K(0.98) ln 0.98 /
    ln lam)`` (e.g. 700 at lam = 0.98^(1/7); lam = 1: no forgetting, no floor, K(0.98))."""
    K = 50 if p < 150 else 100
    if not 0.0 < lam < 1.0 or lam == 0.98:
        return K
    return max(1, int(round(K * math.log(0.98) / math.log(lam))))


def spread_floor_rows(p: int, lam: float = 0.98) -> int:
    """The floor rows m per update of ``floor_every="spread"`` for p parameters and forgetting factor ``lam``:
    ``max(1, p // K)``, K = :func:`floor_period` (p, lam): p // K rather than ceil(p / K), i.e. fewer rows
    per update (p = 308: 3, not 4) for a cycle of C = ceil(p / m) updates with K <= C < 2 K (p >= K) instead
    of C <= K, and one row when K >= p (C = p: slower forgetting needs fewer floor rows for the same bound);
    module docstring."""
    return max(1, p // floor_period(p, lam))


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


class RLSKernelState(NamedTuple):
    """The live state of a :class:`RecursiveLeastSquares`, the arguments of
    :func:`mfid.estimators._rls_kernels.rls_step` after ``(Y, tau)``; all float64, written in place.

    P_s : symmetric, ``P = sigma P_s``: the full (p, p) matrix, or for one equation per update (n = 1) its
        upper triangle packed by rows, (p (p + 1) / 2,) (``_rls_kernels.is_packed``, ``cov_full`` unpacks it).
    theta : (p,) the estimate.
    settings : (8,) the entries ``_rls_kernels.RLS_SETTINGS`` (read only).
    counters : (6,) the entries ``_rls_kernels.RLS_COUNTERS`` (sigma, samples since the last update,
        samples, updates, floor steps, whether a downdate is pending).
    error : (n,) buffer for the a-priori error of the sample.
    pending : (n, p) the pending downdate B_p: while counters[5] = 1, ``P = sigma (P_s - B_p^T B_p)``.
    """

    P_s: np.ndarray
    theta: np.ndarray
    settings: np.ndarray
    counters: np.ndarray
    error: np.ndarray
    pending: np.ndarray


class RLSSqrtState(NamedTuple):
    """The state of the square-root information form (:func:`mfid.estimators._rls_kernels.sqrt_info_step`):
    R (p, p) upper triangular with ``R^T R = sigma H`` (H the weighted information matrix, P = sigma R^-1 R^-T),
    z (p,) = R theta, theta (p,), settings and counters as :class:`RLSKernelState`, error (n,), work (scratch,
    shape :func:`mfid.estimators._rls_kernels.sqrt_info_work`)."""

    R: np.ndarray
    z: np.ndarray
    theta: np.ndarray
    settings: np.ndarray
    counters: np.ndarray
    error: np.ndarray
    work: np.ndarray


def _covariance(st) -> np.ndarray:
    """P (p, p), exactly symmetric, of either state (pending Kalman downdate applied; R^-1 R^-T for the root)."""
    if isinstance(st, RLSSqrtState):
        Rinv = np.linalg.solve(st.R, np.eye(st.R.shape[0]))  # solve_triangular would need scipy.linalg
        P = st.counters[0] * (Rinv @ Rinv.T)
        return 0.5 * (P + P.T)
    _k.rls_flush(st.P_s, st.counters, st.pending)
    return st.counters[0] * _k.cov_full(st.P_s, st.theta.shape[0])


class RecursiveLeastSquares:
    """Exponentially weighted recursive least squares, online (``update``) or replayed (``fit``).

    Model: ``tau_k = Y_k theta + v_k``, ``Y_k`` (n, p), ``tau_k`` (n,).  See the module docstring
    for the equations, the covariance floor and adaptive recall.  scikit-learn contract: settings
    here, data in ``fit`` / ``partial_fit`` (both return self), fitted attributes end in ``_``.

    Parameters (all keyword-only except ``lam``)
    ----------
    lam : forgetting factor in (0, 1]; default 1 (no forgetting).  Give ``lam`` or ``memory``.
    memory : memory time in seconds, with ``dt``: ``lam = 1 - dt / memory`` (``inf`` -> 1).
    dt : sample time in seconds (needed with ``memory``; otherwise only used by ``summary``).
    alpha : initial covariance ``P_0 = alpha I`` (default 1e4 when ``P0`` is not given).
    theta0 : (p,) initial estimate (warm start); zero by default.
    P0 : (p, p) symmetric positive definite initial covariance, instead of ``alpha``.
    p_max : floor level (information floor ``I / p_max``); default ``trace(P_0)`` (= ``p alpha``);
        ``numpy.inf`` disables the floor.
    floor_every : when the floor acts: None (default: whenever the bound would be passed), an
        integer K >= 1 (every K updates), "auto" (:func:`floor_period`) or "spread" (the floor of "auto"
        spread over the updates); module docstring.
    recall_threshold : None (update on every sample) or ``r >= 0``: update only if
        ``e^T S^-1 e > r`` (units of tau squared) or at the forced refresh.
    recall_max_interval : with a threshold, force an update when this many samples have passed
        since the last one (default 100); None never forces.
    recall_uncertainty : with a threshold, also update while the parameter uncertainty
        dominates the predicted innovation, ``tr(Y P Y^T) > recall_uncertainty * n * lam``
        (default 1).  None gives the paper's pure innovation gate.
    form : "auto" (default: "sqrt" when there is neither a floor nor recall, e.g. lam = 1; else "kalman"),
        "kalman" (the covariance form above, the state of :meth:`kernel_state`) or "sqrt" (the square-root
        information form; module docstring).

    Fitted attributes (after the first sample; AttributeError before): ``theta_`` (p,), ``P_`` (p, p)
    (copies), ``n_samples_``, ``n_updates_``, ``update_fraction_``, ``n_bounded_`` (floor steps),
    ``floor_every_`` (the K in use, None for the floor when reached or without a floor);
    ``apriori_error_`` (N, n) and ``updated_`` (N,) of the last ``fit`` / ``partial_fit`` call.

    Raises :class:`ModelError` for bad settings or shapes, :class:`~mfid.errors.DatasetError` for
    NaN/inf samples (refused before any state changes), :class:`SolverError` if S stops being positive
    definite (a corrupted state).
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
        floor_every: int | str | None = None,
        recall_threshold: float | None = None,
        recall_max_interval: int | None = 100,
        recall_uncertainty: float | None = 1.0,
        form: str = "auto",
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
        self.floor_every = _check_floor_every(floor_every)
        self.recall_threshold, self.recall_max_interval, self.recall_uncertainty = _check_recall(
            recall_threshold, recall_max_interval, recall_uncertainty
        )
        if form not in ("auto", "kalman", "sqrt"):
            raise ModelError(f"form must be 'auto', 'kalman' or 'sqrt', got {form!r}")
        self.form = form
        if form == "sqrt" and not self._sqrt_form_possible():
            raise ModelError(
                "form='sqrt' (square-root information form) has no information floor and no adaptive recall: use "
                "lam = 1 or p_max=numpy.inf, recall_threshold=None, or form='kalman'"
            )
        self.reset()

    def _sqrt_form_possible(self) -> bool:
        floor = self.lam < 1.0 and (self.p_max is None or math.isfinite(self.p_max))
        return self.recall_threshold is None and not floor

    # ---------------------------------------------------------------- state management

    def reset(self) -> RecursiveLeastSquares:
        """Return to the prior (``theta0``, ``P0``); forget all data and counters.  Returns self."""
        self._state: RLSKernelState | None = None
        self._sse = None  # sum of squared a-priori errors per output over replays
        self._n_replayed = 0
        self.apriori_error_ = None
        self.updated_ = None
        return self

    def _prior_size(self) -> int | None:
        if self.theta0 is not None:
            return self.theta0.size
        return None if self.P0 is None else self.P0.shape[0]

    def kernel_state(self, n: int, p: int) -> RLSKernelState:
        """The live state for samples Y (n, p), tau (n,) (created from the prior on the first call).

        A compiled caller runs one sample as ``rls_step(P_s, theta, Y, tau, settings, counters, error,
        pending)`` (:func:`mfid.estimators._rls_kernels.rls_step`, the fields of :class:`RLSKernelState`
        in order), exactly what :meth:`update` does; the arrays stay valid until :meth:`reset` or
        :meth:`fit`.  This is the Kalman-form state: called first, it fixes that form.  Raises
        :class:`ModelError` if (n, p) differ from the prior or from earlier samples, or if the estimator
        runs in square-root form (``form="sqrt"``, or "auto" after samples that chose it)."""
        if isinstance(self._state, RLSSqrtState) or (self._state is None and self.form == "sqrt"):
            raise ModelError(
                "kernel_state() is the Kalman-form state, but this estimator runs in square-root form: build it "
                "with form='kalman' for a compiled caller"
            )
        return self._get_state(n, p, sqrt=False)

    def _get_state(self, n: int, p: int, sqrt: bool):
        """The state for (n, p), created from the prior (square-root form if ``sqrt``) on the first call."""
        st = self._state
        if st is not None:
            if (st.error.shape[0], st.theta.shape[0]) != (n, p):
                raise ModelError(
                    f"regressor has (n, p) = {(n, p)} (outputs, parameters) but the estimator has "
                    f"{(st.error.shape[0], st.theta.shape[0])} from earlier data; call reset() or use a new "
                    "estimator"
                )
            return st
        p0 = self._prior_size()
        if p0 is not None and p0 != p:
            raise ModelError(
                f"regressor has p = {p} columns but the prior (theta0/P0) has {p0} parameters"
            )
        P = self.P0 if self.P0 is not None else self.alpha * np.eye(p)
        p_max = float(np.trace(P)) if self.p_max is None else self.p_max
        if not (self.lam < 1.0 and math.isfinite(p_max)):
            floor, period = _k.FLOOR_OFF, 0
        elif self.floor_every is None:
            floor, period = _k.FLOOR_WHEN_REACHED, 0
        elif self.floor_every == "spread":
            floor, period = _k.FLOOR_SPREAD, floor_period(p, self.lam)
        else:
            floor = _k.FLOOR_PERIODIC
            period = floor_period(p, self.lam) if self.floor_every == "auto" else self.floor_every
        rows = n + (spread_floor_rows(p, self.lam) if floor == _k.FLOOR_SPREAD else 0)
        settings = np.array([
            self.lam, self.recall_threshold is not None,
            0.0 if self.recall_threshold is None else self.recall_threshold,
            math.inf if self.recall_max_interval is None else self.recall_max_interval,
            -1.0 if self.recall_uncertainty is None else self.recall_uncertainty,
            floor, period, p_max,
        ], dtype=float)
        theta = np.zeros(p) if self.theta0 is None else self.theta0.copy()
        counters = np.zeros(len(_k.RLS_COUNTERS))
        counters[0] = 1.0  # sigma
        if sqrt:
            # R^T R = P0^-1 (upper Cholesky factor of the prior information), z = R theta0
            R = np.linalg.cholesky(np.linalg.inv(P)).T if self.P0 is not None else np.eye(p) / math.sqrt(self.alpha)
            R = np.ascontiguousarray(np.triu(R))
            self._state = RLSSqrtState(R, R @ theta, theta, settings, counters, np.empty(n),
                                       np.zeros(_k.sqrt_info_work(n, p)))
        else:
            P = np.array(P, dtype=float)
            P_s = np.ascontiguousarray(P[np.triu_indices(p)]) if n == 1 else P  # packed for one equation per update
            self._state = RLSKernelState(P_s, theta, settings, counters, np.empty(n), np.zeros((rows, p)))
        return self._state

    def _sqrt_form(self) -> bool:
        """Whether a new state is created in square-root form (``form``; "auto": no floor, no recall)."""
        return self.form == "sqrt" or (self.form == "auto" and self._sqrt_form_possible())

    # ---------------------------------------------------------------- online API

    def update(self, Y: Any, tau: Any) -> bool:
        """Process one sample: ``Y`` (n, p), ``tau`` (n,).  Returns whether theta_/P_ were updated.

        Without ``recall_threshold`` every sample updates.  Raises :class:`ModelError` for
        shapes that differ from earlier samples, :class:`~mfid.errors.DatasetError` for NaN/inf
        (the state is left untouched)."""
        Y = np.asarray(Y, dtype=float)
        tau = np.asarray(tau, dtype=float)
        if Y.ndim != 2 or tau.shape != Y.shape[:1]:
            raise ModelError(
                f"update expects Y of shape (n, p) and tau of shape (n,), got {Y.shape} and "
                f"{tau.shape}; use fit/partial_fit for (N, n, p) arrays"
            )
        st = self._state
        if st is None or Y.shape != (st.error.shape[0], st.theta.shape[0]):
            st = self._get_state(*Y.shape, sqrt=self._sqrt_form())  # creates the state, or raises with the sizes
        if isinstance(st, RLSSqrtState):
            code = _k.sqrt_info_step(st.R, st.z, st.theta, Y, tau, st.settings, st.counters, st.error, st.work,
                                      False)
        else:
            code = _k.rls_step(st.P_s, st.theta, Y, tau, st.settings, st.counters, st.error, st.pending)
        if code < 0:
            self._raise(code, int(st.counters[2]), Y.shape)
        return code == _k.STEP_UPDATED

    def _raise(self, code: int, k: int, shape: tuple) -> None:
        if code == _k.STEP_NON_FINITE:
            raise DatasetError(f"sample {k}: Y or tau contains NaN or inf; drop or interpolate such samples")
        raise SolverError(
            f"RLS innovation covariance S is not positive definite at sample {k} (Y {shape}, lam = "
            f"{self.lam:g}): the state is corrupted; reset() the estimator"
        )

    # ---------------------------------------------------------------- offline API

    def fit(self, Y: Any, tau: Any) -> RecursiveLeastSquares:
        """Replay a log from the prior: ``Y`` (N, n, p), ``tau`` (N, n).  Returns self.

        Sets ``apriori_error_`` (N, n): ``tau_k - Y_k theta_(k-1)``, the one-step-ahead error
        before each update, and ``updated_`` (N,) bool.  Raises :class:`ModelError` for bad
        shapes, :class:`~mfid.errors.DatasetError` for NaN/inf."""
        self.reset()
        return self.partial_fit(Y, tau)

    def partial_fit(self, Y: Any, tau: Any) -> RecursiveLeastSquares:
        """Like :meth:`fit` but continue from the current state (chunked logs).  Returns self.

        Raises :class:`ModelError` for bad shapes or a mismatch with earlier data,
        :class:`~mfid.errors.DatasetError` for NaN/inf (checked before any state changes)."""
        Y, tau = _check_batch(Y, tau)
        N, n, p = Y.shape
        st = self._get_state(n, p, sqrt=self._sqrt_form())
        err = np.empty((N, n))
        flags = np.zeros(N, dtype=np.bool_)
        if isinstance(st, RLSSqrtState):
            code, k = _k.sqrt_info_fit(st.R, st.z, st.theta, Y, tau, st.settings, st.counters, err, flags, st.work)
        else:
            code, k = _k.rls_fit(st.P_s, st.theta, Y, tau, st.settings, st.counters, err, flags, st.pending)
        if code < 0:
            self._raise(code, k, Y.shape[1:])
        self.apriori_error_ = err
        self.updated_ = flags
        sse = np.einsum("ij,ij->j", err, err)
        self._sse = sse if self._sse is None else self._sse + sse
        self._n_replayed += N
        return self

    def predict(self, Y: Any) -> np.ndarray:
        """``Y @ theta_``: ``Y`` (..., n, p) -> (..., n), e.g. predicted torques in N m (the prior
        mean before the first sample, zeros while p is unknown).  Raises :class:`ModelError` for a
        last axis other than p."""
        Y = np.asarray(Y, dtype=float)
        if Y.ndim < 1:
            raise ModelError(f"predict expects Y of shape (..., n, p), got {Y.shape}")
        p = self._prior_size() if self._state is None else self._state.theta.shape[0]
        if p is None:
            return np.zeros(Y.shape[:-1])
        if Y.shape[-1] != p:
            raise ModelError(f"predict expects Y of shape (..., n, p) with p = {p}, got {Y.shape}")
        if self._state is not None:
            return Y @ self._state.theta
        return Y @ (np.zeros(p) if self.theta0 is None else self.theta0)

    # ---------------------------------------------------------------- fitted attributes

    def _fitted(self, name: str) -> RLSKernelState:
        st = self._state
        if st is None or st.counters[2] == 0:
            raise AttributeError(f"{name} is not available before the first sample (call fit or update)")
        return st

    @property
    def theta_(self) -> np.ndarray:
        """Estimate after the last sample, (p,) (a copy)."""
        return self._fitted("theta_").theta.copy()

    @property
    def P_(self) -> np.ndarray:
        """Covariance factor after the last sample, (p, p) (``sigma_v^2 P_`` is the parameter
        covariance for noise std sigma_v when lam = 1)."""
        return _covariance(self._fitted("P_"))

    @property
    def n_samples_(self) -> int:
        """Samples processed since the last reset/fit."""
        return int(self._fitted("n_samples_").counters[2])

    @property
    def n_updates_(self) -> int:
        """Samples that updated theta_ and P_."""
        return int(self._fitted("n_updates_").counters[3])

    @property
    def update_fraction_(self) -> float:
        """``n_updates_ / n_samples_`` (1 without a recall threshold)."""
        c = self._fitted("update_fraction_").counters
        return float(c[3] / c[2])

    @property
    def n_bounded_(self) -> int:
        """Floor steps applied."""
        return int(self._fitted("n_bounded_").counters[4])

    @property
    def floor_every_(self) -> int | None:
        """The floor period K in use; None for the floor when reached, or without a floor."""
        s = self._fitted("floor_every_").settings
        return int(s[6]) if s[5] in (_k.FLOOR_PERIODIC, _k.FLOOR_SPREAD) else None

    @property
    def theta(self) -> np.ndarray:
        """Deprecated spelling of :attr:`theta_` (DeprecationWarning)."""
        warnings.warn("RecursiveLeastSquares.theta is deprecated: use theta_", DeprecationWarning, stacklevel=2)
        return self.theta_

    @property
    def P(self) -> np.ndarray:
        """Deprecated spelling of :attr:`P_` (DeprecationWarning)."""
        warnings.warn("RecursiveLeastSquares.P is deprecated: use P_", DeprecationWarning, stacklevel=2)
        return self.P_

    def summary(self) -> dict:
        """Plain dict of settings and diagnostics (JSON-serialisable).

        Keys: ``lam``, ``memory_samples`` (``1/(1-lam)``), ``memory_seconds`` (needs ``dt``),
        ``recall_threshold``, ``recall_max_interval``, ``floor_every`` (the setting, or the K in use),
        ``n_outputs``, ``n_params``, ``n_samples``, ``n_updates``, ``update_fraction``, ``n_bounded``,
        ``p_max``, ``trace_P``, ``cond_P``, ``apriori_rmse`` (per output, over the samples replayed by
        fit/partial_fit since the last reset; None if none).
        """
        lam, st = self.lam, self._state
        seen = 0 if st is None else int(st.counters[2])
        out: dict[str, Any] = {
            "lam": lam,
            "memory_samples": lam_to_memory(lam),
            "memory_seconds": None if self.dt is None else lam_to_memory(lam, self.dt),
            "recall_threshold": self.recall_threshold,
            "recall_max_interval": self.recall_max_interval,
            "floor_every": self.floor_every if not seen else self.floor_every_,
            "n_outputs": None if st is None else int(st.error.shape[0]),
            "n_params": self._prior_size() if st is None else int(st.theta.shape[0]),
            "n_samples": seen,
            "n_updates": 0 if st is None else int(st.counters[3]),
            "update_fraction": float(st.counters[3] / seen) if seen else None,
            "n_bounded": 0 if st is None else int(st.counters[4]),
            "p_max": None if st is None else float(st.settings[7]),
            "trace_P": None,
            "cond_P": None,
            "apriori_rmse": None,
        }
        if st is not None:
            P = _covariance(st)
            out["trace_P"] = float(np.trace(P))
            out["cond_P"] = float(np.linalg.cond(P)) if np.isfinite(P).all() else math.inf
        if self._n_replayed:
            out["apriori_rmse"] = np.sqrt(self._sse / self._n_replayed).tolist()
        return out

    def __repr__(self) -> str:
        return (
            f"RecursiveLeastSquares(lam={self.lam:g}, p_max={self.p_max!r}, floor_every={self.floor_every!r}, "
            f"recall_threshold={self.recall_threshold!r})"
        )


# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------


def _check_floor_every(floor_every: Any) -> int | str | None:
    if floor_every is None or (isinstance(floor_every, str) and floor_every in ("auto", "spread")):
        return floor_every
    if (isinstance(floor_every, (bool, np.bool_)) or not isinstance(floor_every, (int, np.integer))
            or floor_every < 1):
        raise ModelError(
            f"floor_every must be None, 'auto', 'spread' or an integer number of updates >= 1, got {floor_every!r}"
        )
    return int(floor_every)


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
