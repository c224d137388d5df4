"""BLAS threading for hot loops of small matrix products.

The normal equations (per-chunk p x p Gram updates) and the RLS recursion (p x p updates per sample)
are sequences of small BLAS calls, which threaded OpenBLAS slows down on a small machine
(validation/benchmark_identification.py measures it).  `single_threaded_blas` runs a function with BLAS
limited to one thread (threadpoolctl) and restores the previous setting afterwards.  A per-sample hot
path uses `openblas_thread_setters` instead: entering threadpoolctl's context costs far more than a
set-and-restore through the OpenBLAS per-thread setters.
"""

from __future__ import annotations

from functools import wraps

from threadpoolctl import threadpool_limits

__all__ = ["single_threaded_blas", "openblas_thread_setters"]


def single_threaded_blas(fn):
    """Decorator: call fn with BLAS limited to one thread."""

    @wraps(fn)
    def wrapper(*args, **kwargs):
        with threadpool_limits(limits=1, user_api="blas"):
            return fn(*args, **kwargs)

    return wrapper


_THREAD_SETTERS = None


def openblas_thread_setters() -> list:
    """``openblas_set_num_threads_local`` of the OpenBLAS builds bundled with numpy and scipy
    (found once; empty if absent).  Each call ``f(k)`` sets the calling thread's BLAS threads and
    returns the previous setting (restore it after use)."""
    global _THREAD_SETTERS
    if _THREAD_SETTERS is None:
        import ctypes
        from pathlib import Path

        import numpy as np
        import scipy

        found = []
        for mod, folder in ((np, "numpy.libs"), (scipy, "scipy.libs")):
            for lib in sorted((Path(mod.__file__).parent.parent / folder).glob("*openblas*.so*")):
                try:
                    f = ctypes.CDLL(str(lib)).openblas_set_num_threads_local
                except (OSError, AttributeError):
                    continue
                f.restype, f.argtypes = ctypes.c_int, [ctypes.c_int]
                found.append(f)
        _THREAD_SETTERS = found
    return _THREAD_SETTERS
