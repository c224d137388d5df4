"""BLAS threading for hot loops of small matrix products.

The normal equations (per-chunk p x p Gram updates) and the RLS recursion (p x p updates per sample)
are sequences of small BLAS calls; threaded OpenBLAS makes them several times slower on a 2-core
machine (measured: normal equations of 10^5 Panda samples 19.1 s threaded vs 2.1 s single-threaded,
validation/benchmark_identification.py).  `single_threaded_blas` runs a function with BLAS limited to
one thread (threadpoolctl) and restores the previous setting afterwards.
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
