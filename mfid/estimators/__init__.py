"""Estimators: arrays in, parameters out (no Pinocchio, no files).

The recursive estimators (:mod:`mfid.estimators.rls`, compiled with numba) are imported on first use
(PEP 562), so that the batch and physical fits do not pay for loading numba.
"""

from importlib import import_module

from .batch import LMI, ConstrainedLeastSquares, least_squares
from .didim import DirectInverseDynamics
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

#: names served on first use, and the submodule that holds each
_LAZY = {"ForgettingRLS": "forgetting_rls", **{name: "rls" for name in (
    "RecursiveLeastSquares", "RLSKernelState", "exponentially_weighted_lstsq", "floor_period", "lam_to_memory",
    "memory_to_lam")}}


def __getattr__(name):
    if name in _LAZY:
        value = getattr(import_module(f"{__name__}.{_LAZY[name]}"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_LAZY))
