"""Automatic weight of the log-det prior toward the reference (URDF) inertials, from held-out data.

For each weight gamma_k of a log-spaced grid, the physically consistent fit on the training
statistics gives pi_k; its held-out error is the whitened mean squared residual of the validation
statistics (a later, contiguous part of the log)::

    e_k = sum_j RSS_j^val(K pi_k) / s_j^2 / N_val          (s_j: the training fit's noise levels)

The chosen weight is the LARGEST gamma_k with ``e_k <= (1 + tolerance) min_k e_k``: as much of
the reference as the data allow, so that directions the data cannot see stay at the URDF while the
held-out accuracy is kept (within ``tolerance``, default 1 % of the mean squared error, 0.5 % of
its root).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from mfid.errors import ModelError
from mfid.estimators.least_squares import prepare_problem

__all__ = ["PriorWeightSelection", "select_prior_weight", "DEFAULT_PRIOR_GRID", "DEFAULT_PRIOR_TOLERANCE"]

#: Default grid of prior weights (the data term is the whitened RSS / N, about n per sample).
DEFAULT_PRIOR_GRID = tuple(float(g) for g in np.logspace(-7, 1, 17))
#: Default relative tolerance on the held-out error.
DEFAULT_PRIOR_TOLERANCE = 0.01


@dataclasses.dataclass
class PriorWeightSelection:
    """Result of :func:`select_prior_weight`.

    weight : chosen gamma.  grid : (G,) weights tried.  validation_error : (G,) whitened held-out
    mean squared residual e_k (about n for a fit at the noise level).  validation_rmse : (G, n)
    held-out per-joint torque RMSE [N m].  best_weight : the grid weight of min e_k.  tolerance :
    relative tolerance used.  n_train, n_validation : samples.  status : solver status per grid point.
    """

    weight: float
    grid: np.ndarray
    validation_error: np.ndarray
    validation_rmse: np.ndarray
    best_weight: float
    tolerance: float
    n_train: int
    n_validation: int
    status: list = dataclasses.field(default_factory=list)

    def to_dict(self) -> dict:
        """Plain-Python dict (JSON-able)."""
        return {
            "weight": float(self.weight),
            "best_weight": float(self.best_weight),
            "tolerance": float(self.tolerance),
            "grid": np.asarray(self.grid).tolist(),
            "validation_error": np.asarray(self.validation_error).tolist(),
            "validation_rmse": np.asarray(self.validation_rmse).tolist(),
            "n_train": int(self.n_train),
            "n_validation": int(self.n_validation),
            "status": list(self.status),
            "rule": "largest weight whose held-out whitened error is within tolerance of the best",
        }


def select_prior_weight(estimator, train_equations, validation_equations, base, *, grid=DEFAULT_PRIOR_GRID,
                        tolerance: float = DEFAULT_PRIOR_TOLERANCE) -> PriorWeightSelection:
    """Choose the prior weight of ``estimator`` (a PhysicallyConsistentLeastSquares with ``prior``).

    train_equations / validation_equations : per-joint NormalEquations of the training part and of
    the held-out part (same regressor).  base : the base projection.  grid : weights > 0.
    tolerance : >= 0.  Returns a PriorWeightSelection; ``estimator`` is left fitted on the training
    part at the last grid weight it solved (a weight where every solver fails is skipped: its
    ``status`` entry says why).  Raises ModelError for a bad grid or tolerance, and what the
    estimator's fit raises (SolverError when no weight is solved).
    """
    g = np.unique(np.asarray(grid, dtype=float).ravel())
    if g.size == 0 or not (np.isfinite(g).all() and (g > 0).all()):
        raise ModelError(f"prior weight grid must be finite weights > 0, got {list(np.ravel(grid))}")
    tol = float(tolerance)
    if not tol >= 0:
        raise ModelError(f"prior tolerance must be >= 0, got {tolerance!r}")
    path = estimator.fit_path(train_equations, base, g)
    w = estimator.weights_
    val = prepare_problem(validation_equations, base)
    if val.A.shape[0] != w.size:
        raise ModelError(f"validation statistics have {val.A.shape[0]} joints, training {w.size}")
    rss = np.array([val.rss(val.K @ pi) if pi is not None else np.full(w.size, np.inf) for pi in path])  # (G, n)
    err = rss @ w / max(val.N, 1)  # a weight the solvers failed at has err = inf: never chosen
    best = float(err.min())
    ok = np.flatnonzero(err <= (1.0 + tol) * best)
    k = int(ok.max())
    return PriorWeightSelection(
        weight=float(g[k]), grid=g, validation_error=err, validation_rmse=np.sqrt(rss / val.rows[None, :]),
        best_weight=float(g[int(np.argmin(err))]), tolerance=tol, n_train=int(estimator.n_samples_),
        n_validation=int(val.N), status=list(estimator.path_status_),
    )
