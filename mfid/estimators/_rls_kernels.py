"""Compiled numerics of :class:`~mfid.estimators.forgetting_rls.ForgettingRLS` (numba, ``mfid._jit.njit``: cached, keyed by all kernel sources).

One exponentially weighted RLS sample in Kalman form on the full (p, p) matrix (:func:`rls_update_small`),
its Cholesky innovation step (:func:`rls_innovation`, also used by the BLAS path for large p) and the
adaptive-recall test (:func:`recall_gate`), plus the two small products they are built from
(:func:`matvec`, :func:`matmul_nt`).  Each is the one implementation of its equation:
:mod:`mfid.control._kernels` builds the model-free CTC's fused learning step and its own kernels on
these (control may import estimators, never the reverse).  Arrays are float64; outputs are passed in.
A size that does not match the state raises :class:`~mfid.errors.ModelError`.

Compiled with :data:`mfid._jit.njit`, whose cache is keyed by the sources of all kernel modules (numba
itself tracks no cross-file dependencies), so editing this file recompiles its callers too.
"""

from __future__ import annotations

import math

import numpy as np
from mfid._jit import njit

from mfid.errors import ModelError

__all__ = ["RLS_SETTINGS", "matvec", "matmul_nt", "recall_gate", "rls_innovation", "rls_update_small"]

#: rls_update_small: the entries of ``settings``
RLS_SETTINGS = ("lam", "recall", "threshold", "max_interval", "uncertainty")


# ----------------------------------------------------------------------------- small products
@njit
def matvec(A, x, out, trans):
    """out = A x (trans False: A (r, c), x (c,), out (r,)) or A^T x (trans True: x (r,), out (c,))."""
    r, c = A.shape
    for i in range(c if trans else r):
        s = 0.0
        for j in range(r if trans else c):
            s += (A[j, i] if trans else A[i, j]) * x[j]
        out[i] = s


@njit
def matmul_nt(A, B, out):
    """out = A B^T (r, c): out[i, j] = sum_k A[i, k] B[j, k] (rows against rows, contiguous)."""
    for i in range(out.shape[0]):
        for j in range(out.shape[1]):
            s = 0.0
            for k in range(A.shape[1]):
                s += A[i, k] * B[j, k]
            out[i, j] = s


# ----------------------------------------------------------------------------- RLS
@njit
def recall_gate(stat, trace_s, n, lam, threshold, max_interval, uncertainty, since):
    """Adaptive recall: returns (skip, since).  since += 1; the sample is skipped if
    ``stat <= threshold``, ``since < max_interval`` (inf: no limit) and ``trace_s <= uncertainty n lam``
    (uncertainty < 0: no such condition); otherwise since = 0 and it updates."""
    since += 1
    if stat <= threshold and since < max_interval:
        if uncertainty < 0 or trace_s <= uncertainty * n * lam:
            return True, since
    return False, 0


@njit
def rls_innovation(S_s, e, lam, sig, Linv, z):
    """With S = lam I + sig S_s = L L^T (Cholesky; S_s (n, n) read from its lower triangle):
    Linv = L^-1 (n, n), z = L^-1 e (n,); returns the statistic z^T z = e^T S^-1 e."""
    n = e.shape[0]
    L = np.zeros((n, n))
    for i in range(n):
        for j in range(i + 1):
            s = sig * S_s[i, j] + (lam if i == j else 0.0)
            for k in range(j):
                s -= L[i, k] * L[j, k]
            if i == j:
                L[i, i] = math.sqrt(s)
            else:
                L[i, j] = s / L[j, j]
    for i in range(n):
        Linv[i, i] = 1.0 / L[i, i]
        for j in range(i):
            s = 0.0
            for k in range(j, i):
                s += L[i, k] * Linv[k, j]
            Linv[i, j] = -s * Linv[i, i]
        for j in range(i + 1, n):
            Linv[i, j] = 0.0
    matvec(Linv, e, z, False)
    stat = 0.0
    for i in range(n):
        stat += z[i] * z[i]
    return stat


@njit
def rls_update_small(Ps, theta, Y, tau, settings, sig, since):
    """One exponentially weighted RLS sample (Kalman form, P = sig P_s) on the full P_s (p, p)::

        A = P_s Y^T,  S = lam I + sig Y A = L L^T,  e = tau - Y theta,  z = L^-1 e
        (skip if recall is on and :func:`recall_gate` says so)
        theta += sig A L^-T z;   P_s -= sig B^T B,  B = L^-1 A^T;   sig /= lam
        (sig > 1e8: P_s *= sig, sig = 1)

    Y (n, p), tau (n,), theta (p,); settings = RLS_SETTINGS (lam, recall (0/1), threshold,
    max_interval, uncertainty) as in :func:`recall_gate`.  Returns (updated, sig, since)."""
    n, p = Y.shape
    if Ps.shape[0] != p or theta.shape[0] != p or tau.shape[0] != n:
        raise ModelError("RLS: Y, tau do not match the sizes of the first sample")
    lam = settings[0]
    A = np.empty((p, n))
    matmul_nt(Ps, Y, A)
    S_s = np.empty((n, n))
    matmul_nt(Y, np.ascontiguousarray(A.T), S_s)
    e = np.empty(n)
    matvec(Y, theta, e, False)
    for a in range(n):
        e[a] = tau[a] - e[a]
    Linv = np.empty((n, n))
    z = np.empty(n)
    stat = rls_innovation(S_s, e, lam, sig, Linv, z)
    if settings[1] != 0:
        tr = 0.0
        for a in range(n):
            tr += S_s[a, a]
        skip, since = recall_gate(stat, sig * tr, n, lam, settings[2], settings[3], settings[4], since)
        if skip:
            return False, sig, since
    v = np.empty(n)  # L^-T z
    matvec(Linv, z, v, True)
    dtheta = np.empty(p)
    matvec(A, v, dtheta, False)
    for i in range(p):
        theta[i] += dtheta[i] * sig
    B = np.empty((n, p))
    matmul_nt(Linv, A, B)
    for i in range(p):  # P_s - sig B^T B, symmetric: upper triangle mirrored
        for j in range(i, p):
            s = 0.0
            for k in range(n):
                s += B[k, i] * B[k, j]
            s *= sig
            Ps[i, j] -= s
            if j != i:
                Ps[j, i] -= s
    sig /= lam
    if sig > 1e8:
        for i in range(p):
            for j in range(p):
                Ps[i, j] *= sig
        sig = 1.0
    return True, sig, since
