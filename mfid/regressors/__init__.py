"""Regressors: linear-in-parameters models ``tau = Y(q, qd, qdd) theta``.

- :mod:`mfid.regressors.bases`: basis functions phi(q) (``linear``, ``poly:D``, ``trig:D``)
  with analytic gradients.
- :mod:`mfid.regressors.dynamics_informed`: the seed paper's kinematics-free regressor
  (symmetric M on a basis, C from M by Christoffel symbols, constant D and K, G on the basis,
  optional Coulomb friction and offset), normal equations for long logs, collinearity check.

Pure numpy: nothing here solves, reads files or imports Pinocchio.  The names below are imported on
first use (:mod:`mfid._lazy`).
"""

from mfid._lazy import lazy_attributes

__all__ = [
    "BASIS_FAMILIES",
    "BLOCK_ORDER",
    "Basis",
    "LinearBasis",
    "PolynomialBasis",
    "TrigonometricBasis",
    "make_basis",
    "DynamicsInformedRegressor",
    "NormalEquations",
    "collinear_blocks",
    "PhysicalRegressor",
    "BaseProjection",
    "base_parameters",
]

__getattr__, __dir__ = lazy_attributes(__name__, {
    "bases": ("BASIS_FAMILIES", "Basis", "LinearBasis", "PolynomialBasis", "TrigonometricBasis", "make_basis"),
    "dynamics_informed": ("BLOCK_ORDER", "DynamicsInformedRegressor", "NormalEquations", "collinear_blocks"),
    "physical": ("BaseProjection", "PhysicalRegressor", "base_parameters"),
})
