"""Monte Carlo efficiency of base-parameter estimators against the Cramér-Rao bound."""

from __future__ import annotations

import dataclasses

import numpy as np

from mfid.errors import ModelError
from mfid.estimators.least_squares import OrdinaryLeastSquares, WeightedLeastSquares, base_arrays, check_sigma
from mfid.regressors.dynamics_informed import NormalEquations

__all__ = ["MonteCarloResult", "monte_carlo_efficiency"]


@dataclasses.dataclass
class MonteCarloResult:
    """Efficiency of one estimator against the Cramér-Rao bound.

    estimates : (T, r) base-parameter estimates of the T trials.
    mse : (r,) mean squared error about the truth.  crb : (r, r) Cramér-Rao bound
    ``(sum_j A_j / sigma_j^2)^-1`` with the true noise.  efficiency : (r,) ``crb_ii / mse_i``.
    median_efficiency, min_efficiency, trace_ratio (``tr(crb) / sum(mse)``),
    mean_nees (mean of ``e^T crb^-1 e``; ~ r for an efficient unbiased estimator).
    """

    estimates: np.ndarray
    mse: np.ndarray
    crb: np.ndarray
    efficiency: np.ndarray
    median_efficiency: float
    min_efficiency: float
    trace_ratio: float
    mean_nees: float


def monte_carlo_efficiency(
    Y,
    tau,
    sigma,
    truth,
    *,
    base=None,
    estimators=None,
    n_trials: int = 100,
    seed=0,
) -> dict:
    """Monte Carlo efficiency of estimators under per-joint Gaussian torque noise.

    Y : (N, n, p) regressor at fixed states (p columns; restricted by ``base`` if given, else
        taken as the base regressor).  tau : (N, n) noise-free torques (N m).
    sigma : (n,) noise std per joint (N m).  truth : (r,) true base parameters.
    base : None or the base projection (``base_indices``, ``K``, as from
        :func:`mfid.regressors.physical.base_parameters`) whose columns of Y are fitted.
    estimators : dict name -> estimator with ``fit(equations, base)`` (default OLS and WLS).
    n_trials : number of noise draws T.  seed : int or numpy Generator for the noise.
    Each trial adds ``sigma_j * N(0, 1)`` to tau_j, forms per-joint normal equations (the fixed
    A_j are computed once) and fits every estimator.  Returns dict name -> MonteCarloResult.
    Raises ModelError for mismatched shapes or a ``truth`` of the wrong length.
    """
    Y = np.asarray(Y, dtype=float)
    tau = np.asarray(tau, dtype=float)
    if Y.ndim != 3 or tau.shape != Y.shape[:2]:
        raise ModelError(f"expected Y (N, n, p) and tau (N, n), got {Y.shape} and {tau.shape}")
    N, n, p = Y.shape
    sigma = check_sigma(sigma, n)
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    if estimators is None:
        estimators = {"ols": OrdinaryLeastSquares(), "wls": WeightedLeastSquares()}
    idx, K, _ = base_arrays(base, p)
    truth = np.asarray(truth, dtype=float)
    if truth.shape != (idx.size,):
        raise ModelError(f"truth has shape {truth.shape}, expected ({idx.size},) base parameters")
    Yj = np.ascontiguousarray(Y.transpose(1, 0, 2))  # (n, N, p)
    A = np.einsum("jkp,jkq->jpq", Yj, Yj, optimize=True)
    Ab = A[:, idx][:, :, idx]
    crb = np.linalg.inv(np.einsum("j,jab->ab", 1.0 / sigma**2, Ab))
    crb = 0.5 * (crb + crb.T)
    est = {k: np.empty((n_trials, idx.size)) for k in estimators}
    for t in range(int(n_trials)):
        tn = tau + rng.standard_normal(tau.shape) * sigma
        b = np.einsum("jkp,kj->jp", Yj, tn)
        c = np.einsum("kj,kj->j", tn, tn)
        eqs = [NormalEquations(A[j], b[j], float(c[j]), N, 1) for j in range(n)]
        for k, e in estimators.items():
            est[k][t] = e.fit(eqs, base).base_parameters_
    out = {}
    crb_inv = np.linalg.inv(crb)
    for k, E in est.items():
        err = E - truth
        mse = np.mean(err**2, axis=0)
        eff = np.diag(crb) / mse
        nees = float(np.mean(np.einsum("ta,ab,tb->t", err, crb_inv, err)))
        out[k] = MonteCarloResult(
            E, mse, crb, eff, float(np.median(eff)), float(eff.min()), float(np.trace(crb) / mse.sum()), nees
        )
    return out
