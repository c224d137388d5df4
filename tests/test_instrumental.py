"""IDIM-IV estimator: identities against OLS and exact answers, consistency with noisy regressors, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from mfid.errors import DatasetError, ExcitationError
from mfid.estimators.instrumental import InstrumentalVariables

EXACT_TOL = 1e-10


def _problem(rng, r=4000, p=5):
    Z = rng.normal(size=(r, p))  # noise-free "simulated" regressor
    theta = rng.normal(size=p)
    return Z, theta


def test_instruments_equal_to_regressor_give_ols_and_its_covariance():
    rng = np.random.default_rng(0)
    W, theta = _problem(rng)
    tau = W @ theta + 0.1 * rng.normal(size=W.shape[0])
    iv = InstrumentalVariables().fit(W, tau, W)
    ols, *_ = np.linalg.lstsq(W, tau, rcond=None)
    assert np.allclose(iv.theta_, ols, atol=EXACT_TOL)
    s2 = np.sum((tau - W @ ols) ** 2) / (W.shape[0] - W.shape[1])
    assert np.allclose(iv.covariance_, s2 * np.linalg.inv(W.T @ W), rtol=1e-8)


def test_noise_free_recovery_and_bias_removal():
    rng = np.random.default_rng(1)
    Z, theta = _problem(rng, r=20000)
    assert np.allclose(InstrumentalVariables().fit(Z, Z @ theta, Z).theta_, theta, atol=EXACT_TOL)
    W = Z + 0.5 * rng.normal(size=Z.shape)  # errors in variables: OLS is biased toward zero
    tau = Z @ theta
    ols, *_ = np.linalg.lstsq(W, tau, rcond=None)
    iv = InstrumentalVariables().fit(W, tau, Z)
    assert np.linalg.norm(ols - theta) > 5 * np.linalg.norm(iv.theta_ - theta)
    assert np.all(np.abs(iv.theta_ - theta) < 5 * np.sqrt(np.diag(iv.covariance_)) + 1e-12)


def test_bad_input():
    rng = np.random.default_rng(2)
    W, _ = _problem(rng, r=50, p=3)
    with pytest.raises(DatasetError, match="expected"):
        InstrumentalVariables().fit(W, np.zeros(49), W)
    with pytest.raises(DatasetError, match="finite"):
        InstrumentalVariables().fit(W, np.full(50, np.nan), W)
    Z = W.copy()
    Z[:, 2] = 0.0
    with pytest.raises(ExcitationError, match="cond"):
        InstrumentalVariables().fit(W, np.zeros(50), Z)
    with pytest.raises(ValueError, match="max_condition"):
        InstrumentalVariables(max_condition=0.5)
