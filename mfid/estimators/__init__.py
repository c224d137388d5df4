"""Estimators: arrays in, parameters out (no Pinocchio, no files)."""

from .batch import LMI, ConstrainedLeastSquares, least_squares
from .didim import DirectInverseDynamics
from .forgetting_rls import ForgettingRLS
from .rls import (
    RecursiveLeastSquares,
    RLSKernelState,
    exponentially_weighted_lstsq,
    floor_period,
    lam_to_memory,
    memory_to_lam,
)
from .instrumental import InstrumentalVariables
from .least_squares import OrdinaryLeastSquares, WeightedLeastSquares
from .lmi import PhysicallyConsistentLeastSquares
from .monte_carlo import MonteCarloResult, monte_carlo_efficiency
from .prior_weight import PriorWeightSelection, select_prior_weight
from .pseudo_inertia import (
    ellipsoid_matrix,
    logdet_divergence,
    parameters_from_pseudo_inertia,
    pseudo_inertia,
    pseudo_inertia_eigenvalues,
)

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
    "InstrumentalVariables",
    "DirectInverseDynamics",
    "WeightedLeastSquares",
    "PhysicallyConsistentLeastSquares",
    "monte_carlo_efficiency",
    "MonteCarloResult",
    "PriorWeightSelection",
    "select_prior_weight",
    "pseudo_inertia",
    "pseudo_inertia_eigenvalues",
    "parameters_from_pseudo_inertia",
    "logdet_divergence",
    "ellipsoid_matrix",
]
