"""Deprecated alias: ``ForgettingRLS(...)`` is ``RecursiveLeastSquares(..., floor_every="auto")``."""

from __future__ import annotations

import warnings

from .rls import RecursiveLeastSquares

__all__ = ["ForgettingRLS"]


class ForgettingRLS(RecursiveLeastSquares):
    """Deprecated: use :class:`~mfid.estimators.rls.RecursiveLeastSquares` with ``floor_every="auto"``
    (this alias's default; every other argument is passed on).  Emits a DeprecationWarning.

    lam : forgetting factor, as in RecursiveLeastSquares.  floor_every : floor policy (default "auto").
    kwargs : the other keyword arguments of RecursiveLeastSquares."""

    def __init__(self, lam=None, *, floor_every="auto", **kwargs):
        warnings.warn('ForgettingRLS is deprecated: use RecursiveLeastSquares(..., floor_every="auto")',
                      DeprecationWarning, stacklevel=2)
        super().__init__(lam, floor_every=floor_every, **kwargs)
