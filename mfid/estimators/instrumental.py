"""Instrumental-variable least squares (IDIM-IV; Janot, Vandanjon, Gautier 2014).

In closed loop the measurement noise enters the torques through the controller and the regressor
through the noisy q, qd, qdd, so ordinary least squares on ``tau = W theta + e`` is biased
(``E[W^T e] != 0``).  IDIM-IV replaces the noisy observation matrix in the normal equations by an
instrument matrix ``Z`` built from noise-free simulated states: ``Z = W(q_s, qd_s, qdd_s)`` where
``(q_s, qd_s, qdd_s)`` come from simulating the previous estimate's model along the same reference
with the same controller; the estimate and the simulation are iterated.

Estimate and covariance (``Z`` and ``W`` (r, p), ``tau`` (r,), r stacked rows)::

    theta_IV = (Z^T W)^-1 Z^T tau
    sigma^2  = ||tau - W theta_IV||^2 / (r - p)
    Cov      = sigma^2 (Z^T W)^-1 (Z^T Z) (W^T Z)^-1

Arrays in, parameters out: building Z (simulation, regressor) is the caller's job.
"""

from __future__ import annotations

import numpy as np

from mfid.errors import DatasetError, ExcitationError

__all__ = ["InstrumentalVariables"]


class InstrumentalVariables:
    """IV estimator ``theta = (Z^T W)^-1 Z^T tau`` (module docstring); scikit-learn style.

    Parameters
    ----------
    max_condition : largest accepted condition number of ``Z^T W`` (else ExcitationError).

    Fitted attributes: ``theta_`` (p,), ``covariance_`` (p, p), ``sigma_`` (residual std, unit of tau),
    ``condition_`` (cond(Z^T W)), ``residual_rms_``.
    """

    def __init__(self, *, max_condition: float = 1e12):
        if not (np.isfinite(max_condition) and max_condition > 1):
            raise ValueError(f"max_condition must be a finite number > 1, got {max_condition!r}")
        self.max_condition = float(max_condition)

    def fit(self, W, tau, Z) -> "InstrumentalVariables":
        """Fit on observation matrix W (r, p), torques tau (r,) and instruments Z (r, p).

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
        cond = float(np.linalg.cond(A))
        if not np.isfinite(cond) or cond > self.max_condition:
            raise ExcitationError(f"instrumental variables: cond(Z^T W) = {cond:.3g} > {self.max_condition:.3g}: "
                                  "the instruments do not excite every parameter (use base parameters)")
        theta = np.linalg.solve(A, Z.T @ tau)
        res = tau - W @ theta
        sigma2 = float(res @ res) / (r - p)
        Ainv = np.linalg.inv(A)
        cov = sigma2 * Ainv @ (Z.T @ Z) @ Ainv.T
        self.theta_, self.covariance_ = theta, 0.5 * (cov + cov.T)
        self.sigma_, self.condition_ = float(np.sqrt(sigma2)), cond
        self.residual_rms_ = float(np.sqrt(np.mean(res**2)))
        return self
