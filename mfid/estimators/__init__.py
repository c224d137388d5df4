"""Estimators: arrays in, parameters out (no Pinocchio, no files).

The names below are imported on first use (:mod:`mfid._lazy`), so that the batch and physical fits do
not pay for loading numba (the recursive estimators of :mod:`mfid.estimators.rls`) and a compiled kernel
module such as :mod:`mfid.estimators._rls_kernels` does not load cvxpy.
"""

from mfid._lazy import lazy_attributes
from mfid.estimators import pseudo_inertia as _pseudo_inertia_module  # noqa: F401  (the submodule, bound first,
from mfid.estimators.pseudo_inertia import pseudo_inertia  # so that the function keeps the name, as it always had)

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

__getattr__, __dir__ = lazy_attributes(__name__, {
    # "least_squares" of __all__ is the submodule mfid.estimators.least_squares, which shadows the function
    # mfid.estimators.batch.least_squares (as it always did): import the function from batch
    "batch": ("LMI", "ConstrainedLeastSquares"),
    "didim": ("DirectInverseDynamics",),
    "instrumental": ("InstrumentalVariables",),
    "least_squares": ("OrdinaryLeastSquares", "WeightedLeastSquares"),
    "lmi": ("PhysicallyConsistentLeastSquares",),
    "monte_carlo": ("MonteCarloResult", "monte_carlo_efficiency"),
    "prior_weight": ("PriorWeightSelection", "select_prior_weight"),
    "pseudo_inertia": ("ellipsoid_matrix", "logdet_divergence", "parameters_from_pseudo_inertia",
                       "pseudo_inertia_eigenvalues"),
    "forgetting_rls": ("ForgettingRLS",),
    "rls": ("RecursiveLeastSquares", "RLSKernelState", "exponentially_weighted_lstsq", "floor_period", "lam_to_memory",
            "memory_to_lam"),
})
