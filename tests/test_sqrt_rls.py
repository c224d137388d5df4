"""The square-root information form of RecursiveLeastSquares (QR-RLS, form="sqrt"): its blocked update
against a literal one-reflection-at-a-time Householder update, and the a-priori errors that fit() takes
from the update itself against the residual of the estimate before each sample."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mfid.estimators import RecursiveLeastSquares, exponentially_weighted_lstsq

SEQUENTIAL_RTOL = 1e-12  # blocked update vs one reflection at a time, well-conditioned problems (measured 2e-15)
APRIORI_RTOL = 1e-11  # |e_fit - (tau - Y theta_before)| / (|Y| |theta_before| + |tau|) per sample (measured 3e-13)
BATCH_RTOL = 1e-10  # theta vs the batch QR minimiser


def householder_rls(Y, tau, lam, alpha):
    """Literal QR-RLS, one Householder reflection per column (the update of sqrt_info_step written out):
    returns (theta, P) after the log."""
    N, n, p = Y.shape
    R, z, sig = np.eye(p) / math.sqrt(alpha), np.zeros(p), 1.0
    for k in range(N):
        sig /= lam
        g = math.sqrt(sig)
        w, wt = g * Y[k], g * tau[k]
        for j in range(p):
            sq = w[:, j] @ w[:, j]
            if sq == 0.0:
                continue
            a = R[j, j]
            beta = -math.copysign(math.sqrt(a * a + sq), a)
            h, v = (beta - a) / beta, w[:, j] / (a - beta)
            s = h * (R[j, j + 1:] + v @ w[:, j + 1:])
            R[j, j + 1:] -= s
            w[:, j + 1:] -= np.outer(v, s)
            sz = h * (z[j] + v @ wt)
            z[j] -= sz
            wt = wt - v * sz
            R[j, j] = beta
        if sig > 1e8:
            R, z, sig = R / math.sqrt(sig), z / math.sqrt(sig), 1.0
    Rinv = np.linalg.inv(R)
    return Rinv @ z, sig * Rinv @ Rinv.T


def _problem(N, n, p, seed, zero_columns=0):
    """Y (N, n, p) normal, with the first `zero_columns` columns zero in the first half of the samples (whole
    blocks of identity reflections), tau = Y theta + noise."""
    rng = np.random.default_rng(seed)
    Y = rng.normal(size=(N, n, p))
    Y[: N // 2, :, :zero_columns] = 0.0
    tau = Y @ rng.normal(size=p) + 0.1 * rng.normal(size=(N, n))
    return Y, tau


def _rel(a, b):
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


@pytest.mark.parametrize("n, p", [(7, 23), (3, 10), (1, 6), (5, 4), (9, 14)])
@pytest.mark.parametrize("lam", [1.0, 0.9])
def test_blocked_update_equals_one_reflection_at_a_time(n, p, lam):
    """Four reflections per pass (n <= 7) and the one-at-a-time path (n > 7) give the literal update's theta
    and P; lam = 0.9 over 200 samples folds sigma (> 1e8) into R and z."""
    Y, tau = _problem(N=200, n=n, p=p, seed=60 + n + p, zero_columns=min(p, 5))
    theta_ref, P_ref = householder_rls(Y, tau, lam, alpha=1e4)
    rls = RecursiveLeastSquares(lam, p_max=np.inf, form="sqrt").fit(Y, tau)
    assert _rel(rls.theta_, theta_ref) < SEQUENTIAL_RTOL
    assert _rel(rls.P_, P_ref) < SEQUENTIAL_RTOL
    batch, _ = exponentially_weighted_lstsq(Y, tau, lam, P0=1e4 * np.eye(p))
    assert _rel(rls.theta_, batch) < BATCH_RTOL


@pytest.mark.parametrize("n, p", [(7, 37), (2, 9), (9, 13)])
def test_fit_apriori_errors_are_the_residuals_before_each_update(n, p):
    """fit() solves theta once, at the end: its a-priori error of sample k, taken from the update, equals
    tau_k - Y_k theta_(k-1) with theta_(k-1) from update() (which solves theta every sample) to the rounding
    of that residual; both paths end on the same estimate (bitwise)."""
    Y, tau = _problem(N=120, n=n, p=p, seed=70 + n, zero_columns=6)
    rls = RecursiveLeastSquares(form="sqrt").fit(Y, tau)
    online = RecursiveLeastSquares(form="sqrt")
    theta = np.zeros(p)
    for k in range(len(Y)):
        e = tau[k] - Y[k] @ theta
        scale = np.abs(Y[k]) @ np.abs(theta) + np.abs(tau[k])
        assert np.all(np.abs(rls.apriori_error_[k] - e) <= APRIORI_RTOL * scale), k
        online.update(Y[k], tau[k])
        theta = online.theta_
    assert np.array_equal(online.theta_, rls.theta_)
    chunked = RecursiveLeastSquares(form="sqrt").partial_fit(Y[:50], tau[:50]).partial_fit(Y[50:], tau[50:])
    assert np.array_equal(chunked.theta_, rls.theta_)
    assert np.array_equal(np.concatenate([RecursiveLeastSquares(form="sqrt").fit(Y[:50], tau[:50]).apriori_error_,
                                          chunked.apriori_error_]), rls.apriori_error_)
