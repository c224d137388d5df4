"""BLAS threading for hot loops of small matrix products.

The normal equations (per-chunk p x p Gram updates) are sequences of small BLAS calls, which threaded
OpenBLAS makes several times slower on a machine with few cores (the comparison is
validation/benchmark_identification.py).  :func:`single_threaded_blas` runs a function with BLAS limited
to one thread (threadpoolctl) and restores the previous setting afterwards.  The recursive least squares
needs neither: its engine is compiled (:mod:`mfid.estimators._rls_kernels`) and calls no BLAS.
"""

from __future__ import annotations

from functools import wraps

from threadpoolctl import threadpool_limits

__all__ = ["single_threaded_blas"]


def single_threaded_blas(fn):
    """Decorator: call fn with BLAS limited to one thread."""

    @wraps(fn)
    def wrapper(*args, **kwargs):
        with threadpool_limits(limits=1, user_api="blas"):
            return fn(*args, **kwargs)

    return wrapper
