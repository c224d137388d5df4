"""Estimators: arrays in, parameters out (no Pinocchio, no files)."""

from .batch import LMI, ConstrainedLeastSquares, least_squares
from .forgetting_rls import ForgettingRLS
from .rls import (
    RecursiveLeastSquares,
    RLSKernelState,
    exponentially_weighted_lstsq,
    floor_period,
    lam_to_memory,
    memory_to_lam,
)
from .physical import OrdinaryLeastSquares, PhysicallyConsistentLeastSquares, WeightedLeastSquares, monte_carlo_efficiency, pseudo_inertia_eigenvalues

__all__ = [
    "LMI",
    "ConstrainedLeastSquares",
    "least_squares",
    "RecursiveLeastSquares",
    "RLSKernelState",
    "ForgettingRLS",
    "exponentially_weighted_lstsq",
    "floor_period",
    "lam_to_memory",
    "memory_to_lam",
    "OrdinaryLeastSquares",
    "WeightedLeastSquares",
    "PhysicallyConsistentLeastSquares",
    "monte_carlo_efficiency",
    "pseudo_inertia_eigenvalues",
]
