"""Estimators: arrays in, parameters out (no Pinocchio, no files)."""

from .rls import (
    RecursiveLeastSquares,
    exponentially_weighted_lstsq,
    lam_to_memory,
    memory_to_lam,
)

__all__ = [
    "RecursiveLeastSquares",
    "exponentially_weighted_lstsq",
    "lam_to_memory",
    "memory_to_lam",
]
