"""Instrumental-variable least squares (IDIM-IV; Janot, Vandanjon, Gautier 2014) and the sandwich
covariance shared with DIDIM (:mod:`mfid.estimators.didim`).

In closed loop the measurement noise enters the torques through the controller and the regressor
through the noisy q, qd, qdd, so ordinary least squares on ``tau = W theta + e`` is biased
(``E[W^T e] != 0``).  IDIM-IV replaces the noisy observation matrix in the normal equations by an
instrument matrix ``Z`` built from noise-free simulated states: ``Z = W(q_s, qd_s, qdd_s)`` where
``(q_s, qd_s, qdd_s)`` come from simulating the previous estimate's model along the same reference
with the same controller; the estimate and the simulation are iterated.

Estimate (``Z`` and ``W`` (r, p), ``tau`` (r,), r = N n stacked rows, time-major: row ``k n + j`` is
joint j at sample k)::

    theta_IV = (Z^T W)^-1 Z^T tau,      e = tau - W theta_IV

Covariance (the sandwich ``A^-1 S A^-T`` with ``A = Z^T W`` and ``S`` the covariance of the score
``Z^T e = sum_k g_k``, ``g_k = sum_j Z_kj^T e_kj`` (p,))::

    "white":   S = sigma^2 Z^T Z,  sigma^2 = ||e||^2 / (r - p)       (the textbook formula)
    "joint":   S = sum_j sigma_j^2 Z_j^T Z_j                       (per-joint variances)
    "window":  S = N / (N - b + 1) / b  sum_k G_k G_k^T,  G_k = g_k + ... + g_(k+b-1)
    "spectral": S = (1/N) sum_f Re(conj(Z_j(f)) S_jl(f) Z_l(f)^T)   (frequency domain, below)

"spectral" is the one that holds on filtered logs: the equation error of a log whose qdd was
differentiated through a low-pass filter is coloured noise concentrated near the cutoff, while the
instruments are smooth (the excitation band), so ``Z^T e`` is much smaller than the white formulas
assume (they are pessimistic; see validation/results/errors_in_variables.md).  It weighs the residuals' (cross-)periodogram, lightly smoothed, by the
instruments' spectrum: the exact variance for stationary residuals independent of the instruments.
"window" (overlapping batch means, about a Bartlett-kernel long-run covariance with b lags) is its
time-domain counterpart; it is biased upward for residuals whose spectrum vanishes at low frequency
(differentiated noise) unless b is long, and with b = 1 it is the heteroscedasticity-robust (White)
sandwich.

Arrays in, parameters out: building Z (simulation, regressor) is the caller's job.
"""

from __future__ import annotations

import numpy as np

from mfid.errors import DatasetError, ExcitationError

__all__ = ["InstrumentalVariables", "COVARIANCE_KINDS", "SPECTRAL_BINS", "score_covariance", "spectral_score_covariance",
           "sandwich"]

#: the covariance formulas of :class:`InstrumentalVariables` and DIDIM (module docstring)
COVARIANCE_KINDS = ("white", "joint", "window", "spectral")
#: "spectral": half-width (frequency bins of the whole log) of the Daniell smoothing of the residual periodogram
SPECTRAL_BINS = 2


def score_covariance(G, window: int) -> np.ndarray:
    """Long-run covariance ``S`` (p, p) of the sum of a score series by overlapping batch means.

    Parameters
    ----------
    G : (N, p) per-sample scores g_k (for IV ``g_k = sum_j Z_kj^T e_kj``), time-ordered.
    window : batch length b in samples (1 <= b <= N / 2); b = 1 gives ``sum_k g_k g_k^T``.

    Returns ``N / (N - b + 1) / b * sum_k G_k G_k^T`` with ``G_k`` the sum of b consecutive scores,
    centred on the mean score (the estimate of Var(sum_k g_k) for a stationary series whose correlation
    dies out within b samples).  Raises DatasetError for a window outside 1..N/2.
    """
    G = np.asarray(G, dtype=float)
    N = G.shape[0]
    b = int(window)
    if not 1 <= b <= max(N // 2, 1):
        raise DatasetError(f"covariance window {window!r} must be an integer in 1..{N // 2} (half the {N} samples)")
    G = G - G.mean(axis=0)
    if b == 1:
        return G.T @ G
    C = np.vstack([np.zeros((1, G.shape[1])), np.cumsum(G, axis=0)])
    B = C[b:] - C[:-b]  # (N - b + 1, p) sums over the windows
    return (N / (N - b + 1) / b) * (B.T @ B)


def spectral_score_covariance(Z, e, bins: int = SPECTRAL_BINS) -> np.ndarray:
    """Covariance (p, p) of ``sum_k sum_j Z_kj e_kj`` for a stationary residual e independent of Z, in frequency.

    Parameters
    ----------
    Z : (N, n, p) instruments per sample and joint.
    e : (N, n) residuals [N m].
    bins : half-width of the Daniell (moving-average) smoothing of the residual cross-periodogram, in
        frequency bins of the whole log (1 / (N dt)).

    ``Var = (1/N) sum_f Re(conj(Z_j(f)) S_jl(f) Z_l(f)^T)`` over the DFT frequencies f, with ``Z_j(f)`` the DFT of
    instrument rows of joint j and ``S_jl(f)`` the smoothed cross-periodogram ``E_j(f) conj(E_l(f)) / N`` of the
    residuals: the exact variance when e is stationary with that spectrum, whatever its colour (the time-domain
    window estimators are biased for residuals whose spectrum vanishes in the instruments' band, such as
    differentiated noise).
    """
    N = Z.shape[0]
    Zf = np.fft.rfft(Z, axis=0)  # (F, n, p)
    Ef = np.fft.rfft(e, axis=0)  # (F, n)
    P = Ef[:, :, None] * np.conj(Ef[:, None, :]) / N  # (F, n, n)
    b = int(bins)
    if b > 0:
        pad = np.concatenate([np.conj(P[b:0:-1]), P, np.conj(P[-2:-b - 2:-1])], axis=0)  # mirrored (real signals)
        C = np.concatenate([np.zeros((1,) + P.shape[1:]), np.cumsum(pad, axis=0)], axis=0)
        P = (C[2 * b + 1:] - C[:-2 * b - 1]) / (2 * b + 1)
    w = np.full(Zf.shape[0], 2.0)  # one-sided sum: interior frequencies count twice
    w[0] = 1.0
    if N % 2 == 0:
        w[-1] = 1.0
    S = np.einsum("f,fja,fjl,flb->ab", w, np.conj(Zf), P, Zf, optimize=True).real / N
    return 0.5 * (S + S.T)


def sandwich(A, Z, e, joints: int, kind: str, window: int = 1, dof: int = 0) -> np.ndarray:
    """Covariance ``A^-1 S A^-T`` (p, p) of an estimate solving ``Z^T (tau - ...) = 0`` (module docstring).

    Parameters
    ----------
    A : (p, p) the linearised normal matrix (``Z^T W`` for IV, ``J^T J`` for Gauss-Newton).
    Z : (r, p) instruments (or the Jacobian), rows time-major with ``joints`` rows per sample.
    e : (r,) residuals [N m].
    joints : rows per sample n.
    kind : one of ``COVARIANCE_KINDS``.
    window : batch length b in samples for ``"window"``.
    dof : parameters p subtracted from the row count in the variance estimates of "white" and "joint".

    Raises DatasetError for an unknown kind or rows not a multiple of ``joints``.
    """
    if kind not in COVARIANCE_KINDS:
        raise DatasetError(f"unknown covariance {kind!r}: expected one of {', '.join(COVARIANCE_KINDS)}")
    r, p = Z.shape
    if joints < 1 or r % joints:
        raise DatasetError(f"{r} rows are not a whole number of samples of {joints} joints")
    N = r // joints
    if kind == "white":
        S = float(e @ e) / max(r - dof, 1) * (Z.T @ Z)
    elif kind == "joint":
        Zj, ej = Z.reshape(N, joints, p), e.reshape(N, joints)
        s2 = np.sum(ej**2, axis=0) / max(N - dof / joints, 1)
        S = np.einsum("j,kja,kjb->ab", s2, Zj, Zj, optimize=True)
    elif kind == "window":
        G = np.einsum("kja,kj->ka", Z.reshape(N, joints, p), e.reshape(N, joints), optimize=True)
        S = score_covariance(G, window)
    else:
        S = spectral_score_covariance(Z.reshape(N, joints, p), e.reshape(N, joints))
    Ainv = np.linalg.inv(A)
    cov = Ainv @ S @ Ainv.T
    return 0.5 * (cov + cov.T)


class InstrumentalVariables:
    """IV estimator ``theta = (Z^T W)^-1 Z^T tau`` (module docstring); scikit-learn style.

    Parameters
    ----------
    max_condition : largest accepted condition number of ``Z^T W`` with columns scaled to unit norm (else
        ExcitationError).
    covariance : one of ``COVARIANCE_KINDS`` (module docstring); default ``"white"`` (the textbook formula;
        the pipelines use ``"window"``, the honest one on filtered logs).
    window : batch length b [samples] of the ``"window"`` covariance (a few times the correlation time
        of the equation error: about 4 / (cutoff [Hz] * dt [s]) on a log whose qdd was filtered).

    Fitted attributes: ``theta_`` (p,) (also ``base_parameters_``), ``covariance_`` (p, p), ``std_`` (p,),
    ``relative_std_`` (p,) [%], ``sigma_`` (n,) per-joint residual std [N m], ``condition_`` (cond(Z^T W) with columns scaled to unit norm),
    ``residual_rms_`` (n,) [N m].
    """

    def __init__(self, *, max_condition: float = 1e12, covariance: str = "white", window: int = 100):
        if not (np.isfinite(max_condition) and max_condition > 1):
            raise ValueError(f"max_condition must be a finite number > 1, got {max_condition!r}")
        if covariance not in COVARIANCE_KINDS:
            raise ValueError(f"covariance must be one of {', '.join(COVARIANCE_KINDS)}, got {covariance!r}")
        if isinstance(window, bool) or not isinstance(window, (int, np.integer)) or window < 1:
            raise ValueError(f"window must be an integer >= 1 (samples), got {window!r}")
        self.max_condition = float(max_condition)
        self.covariance, self.window = covariance, int(window)

    def fit(self, W, tau, Z, *, joints: int = 1) -> "InstrumentalVariables":
        """Fit on observation matrix W (r, p), torques tau (r,) [N m] and instruments Z (r, p).

        joints : rows per sample n (rows time-major: row ``k n + j`` is joint j of sample k); used by the
        per-joint and windowed covariances (with 1, every row is its own sample).

        Raises DatasetError for mismatched shapes or non-finite values, ExcitationError when
        ``Z^T W`` is singular or worse conditioned than ``max_condition``.
        """
        W, Z, tau = (np.asarray(a, dtype=float) for a in (W, Z, tau))
        if W.ndim != 2 or Z.shape != W.shape or tau.shape != (W.shape[0],):
            raise DatasetError(f"instrumental variables: W (r, p), Z (r, p) and tau (r,) expected, got W {W.shape}, "
                               f"Z {Z.shape}, tau {tau.shape}")
        if not (np.isfinite(W).all() and np.isfinite(Z).all() and np.isfinite(tau).all()):
            raise DatasetError("instrumental variables: W, Z and tau must be finite (drop NaN rows first)")
        r, p = W.shape
        if r <= p:
            raise DatasetError(f"instrumental variables: {r} rows for {p} parameters: need more rows than parameters")
        A = Z.T @ W
        norms = np.sqrt(np.linalg.norm(W, axis=0) * np.linalg.norm(Z, axis=0))
        scale = 1.0 / np.where(norms > 0, norms, 1.0)
        cond = float(np.linalg.cond(A * np.outer(scale, scale)))  # column-scaled: units do not count
        if not np.isfinite(cond) or cond > self.max_condition:
            raise ExcitationError(f"instrumental variables: cond(Z^T W) = {cond:.3g} > {self.max_condition:.3g}: "
                                  "the instruments do not excite every parameter (use base parameters)")
        theta = np.linalg.solve(A, Z.T @ tau)
        res = tau - W @ theta
        window = min(self.window, max(r // joints // 2, 1))
        cov = sandwich(A, Z, res, joints, self.covariance, window, dof=p)
        set_fit_attributes(self, theta, cov, res, joints)
        self.condition_ = cond
        return self


def set_fit_attributes(est, theta: np.ndarray, cov: np.ndarray, res: np.ndarray, joints: int) -> None:
    """Set the fitted attributes shared by the IV and DIDIM estimators (their docstrings) on ``est``.

    Parameters
    ----------
    est : the estimator.
    theta : (p,) estimate.  cov : (p, p) its covariance.  res : (r,) residuals [N m].
    joints : rows per sample n.
    """
    std = np.sqrt(np.maximum(np.diag(cov), 0.0))
    ej = res.reshape(-1, joints)
    est.theta_ = est.base_parameters_ = theta
    est.covariance_, est.std_ = cov, std
    with np.errstate(divide="ignore"):
        est.relative_std_ = 100.0 * std / np.abs(theta)
    est.residual_rms_ = np.sqrt(np.mean(ej**2, axis=0))
    est.sigma_ = np.sqrt(np.sum(ej**2, axis=0) / max(ej.shape[0] - theta.size / joints, 1))
