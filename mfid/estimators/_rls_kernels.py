"""Compiled engine of :class:`~mfid.estimators.rls.RecursiveLeastSquares` (numba, ``mfid._jit.njit``).

One exponentially weighted RLS sample in Kalman form (:func:`rls_step`), a replay of a whole log
(:func:`rls_fit`), and the pieces they are built from, each written once: the Cholesky of the
innovation covariance S (:func:`rls_innovation`), the adaptive-recall test (:func:`recall_gate`), the
information-floor step (:func:`floor_step`), the symmetric downdate and product ``Y P_s`` on either storage of
P_s (:func:`cov_pass`: full (p, p), or the upper triangle packed by rows), and two small products (:func:`matvec`,
:func:`matmul_nt`, also used by :mod:`mfid.control._kernels`).  Arrays are float64, outputs are passed
in, and the state lives in three arrays owned by the estimator (see :func:`rls_step`), so a fused
kernel (the model-free CTC's learning step) runs the same sample without Python in between.

The square-root information form (QR-RLS, the default of identification): one sample :func:`sqrt_info_step`
and a replay :func:`sqrt_info_fit` over the blocked Householder update :func:`sqrt_info_update` (four
reflections per pass over R), the a-priori error taken from the update (:func:`sqrt_info_apriori`, from the
block (Q^T)_22, so a replay solves theta once, :func:`sqrt_info_theta`) and the scratch shape
:func:`sqrt_info_work`.

Compiled with :data:`mfid._jit.njit`, whose cache is keyed by the sources of all kernel modules; the
loops over the full P_s (:func:`sym_downdate`, :func:`_y_times_p`) with the same cache and fused multiply-adds,
those over the packed P_s (:func:`_packed_one_equation`, :func:`_packed_rows`) also reassociating sums, with
uint64 indices (no negative-index test: a loop from the row's diagonal still vectorizes).
"""

from __future__ import annotations

import math

import numpy as np
from mfid._jit import njit, uint64  # first: sets numba's cache folder, keyed by the sources of all kernel modules

from mfid.errors import ModelError

#: the two hot loops over P_s also fuse multiply-adds (FMA; no reassociation: every sum keeps its order,
#: so the downdate stays exactly symmetric)
njit_fma = njit(fastmath={"contract"})

__all__ = [
    "RLS_SETTINGS", "RLS_COUNTERS", "FLOOR_OFF", "FLOOR_WHEN_REACHED", "FLOOR_PERIODIC", "FLOOR_SPREAD",
    "STEP_SKIPPED", "STEP_UPDATED", "STEP_NON_FINITE", "STEP_NOT_PD",
    "matvec", "matmul_nt", "finite_sample", "recall_gate", "rls_innovation", "sym_downdate", "is_packed", "cov_pass", "cov_row",
    "cov_diag", "cov_full", "floor_step", "spread_rows", "rls_step", "rls_flush",
    "rls_fit", "sqrt_info_step", "sqrt_info_fit", "sqrt_info_work", "sqrt_info_update", "sqrt_info_apriori",
    "sqrt_info_theta",
]

#: rls_step: the entries of ``settings`` (max_interval inf: none; uncertainty < 0: none)
RLS_SETTINGS = ("lam", "recall", "threshold", "max_interval", "uncertainty", "floor", "period", "p_max")
#: rls_step: the entries of ``counters`` (written in place)
RLS_COUNTERS = ("sigma", "since", "n_seen", "n_updates", "n_bounded", "pending", "cycle")
#: floor policies (settings entry "floor"): none, the floor step whenever trace(P / lam) would pass
#: p_max, the catch-up floor every ``period`` updates, the same floor spread over the updates (``period``
#: = K: each update carries it in m coordinate directions, :func:`mfid.estimators.rls.spread_floor_rows`)
FLOOR_OFF, FLOOR_WHEN_REACHED, FLOOR_PERIODIC, FLOOR_SPREAD = 0, 1, 2, 3
#: rls_step return codes
STEP_SKIPPED, STEP_UPDATED, STEP_NON_FINITE, STEP_NOT_PD = 0, 1, -1, -2
_FOLD = 1e8  # fold the scalar factor sigma (grows by 1/lam per update) into P_s above this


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


# ----------------------------------------------------------------------------- RLS pieces
@njit
def finite_sample(Y, tau):
    """True when every entry of Y (n, p) and tau (n,) is finite (a sample an update may use)."""
    n, p = Y.shape
    for a in range(n):
        if not math.isfinite(tau[a]):
            return False
        for j in range(p):
            if not math.isfinite(Y[a, j]):
                return False
    return True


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
def rls_innovation(S_s, e, lam, sig, Linv, z, m):
    """With S = lam I + sig S_s = L L^T (Cholesky; S_s (r, r) read from its lower triangle):
    Linv = L^-1 (r, r), z = L^-1 e (r,); returns the statistic z[:m]^T z[:m], i.e. e[:m]^T S11^-1 e[:m]
    with S11 the leading (m, m) block (NaN if S is not positive definite)."""
    n = e.shape[0]
    L = np.zeros((n, n))
    for i in range(n):
        for j in range(i + 1):
            s = sig * S_s[i, j] + (lam if i == j else 0.0)
            for k in range(j):
                s -= L[i, k] * L[j, k]
            if i == j:
                if not s > 0.0:
                    return math.nan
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
    for i in range(m):
        stat += z[i] * z[i]
    return stat


@njit_fma
def _downdate_pair(r0, r1, B, c, d):
    """r0 (p,) -= B[:, c]^T B and r1 (p,) -= B[:, d]^T B, rows of B (n, p) four (then two, one) at a time:
    each load of B[k, j] serves both rows.  Entry j of r0 sums B[k, c] B[k, j] over k in the order of the
    groups, so the row c and column c of a symmetric matrix receive the same sums (exact symmetry)."""
    n, p = B.shape
    k = 0
    while k + 4 <= n:
        b0, b1, b2, b3 = B[k], B[k + 1], B[k + 2], B[k + 3]
        c0, c1, c2, c3 = b0[c], b1[c], b2[c], b3[c]
        d0, d1, d2, d3 = b0[d], b1[d], b2[d], b3[d]
        for j in range(p):
            x0, x1, x2, x3 = b0[j], b1[j], b2[j], b3[j]
            r0[j] -= c0 * x0 + c1 * x1 + c2 * x2 + c3 * x3
            r1[j] -= d0 * x0 + d1 * x1 + d2 * x2 + d3 * x3
        k += 4
    if k + 2 <= n:
        b0, b1 = B[k], B[k + 1]
        c0, c1, d0, d1 = b0[c], b1[c], b0[d], b1[d]
        for j in range(p):
            x0, x1 = b0[j], b1[j]
            r0[j] -= c0 * x0 + c1 * x1
            r1[j] -= d0 * x0 + d1 * x1
        k += 2
    if k < n:
        b0 = B[k]
        c0, d0 = b0[c], b0[d]
        for j in range(p):
            r0[j] -= c0 * b0[j]
            r1[j] -= d0 * b0[j]


@njit_fma
def sym_downdate(Ps, B, Yn, An):
    """P_s (p, p) -= B^T B for B (n, p): rows of P_s two at a time (:func:`_downdate_pair`, one pass over
    both rows per group of four rows of B).  Entry (i, j) and entry (j, i) sum the same products in the same
    order, so a symmetric P_s stays exactly symmetric.  With Yn (m, p), m > 0 (the next sample), then
    An (m, p) = Yn P_s' (:func:`_y_times_p`; a second pass: fused into the downdate's pass, the rows of B,
    An and P_s together overflow the L1 cache).  B is not changed."""
    n, p = B.shape
    i = 0
    while i + 2 <= p:
        _downdate_pair(Ps[i], Ps[i + 1], B, i, i + 1)
        i += 2
    if i < p:  # odd p: the last row, paired with a scratch row
        _downdate_pair(Ps[i], np.empty(p), B, i, i)
    if Yn.shape[0] > 0:
        _y_times_p(Ps, Yn, An)


@njit_fma
def _y_times_p(Ps, Y, At):
    """At (n, p) = Y P_s for a symmetric P_s (row j = column j), over the non-zero entries of Y only:
    row k of At sums y_j P_s[j] for the non-zero y_j = Y[k, j], four rows of P_s at a time (one load and
    store of At[k] per four rows; j ascending, the four summed pairwise before they are added)."""
    n, p = Y.shape
    nz = np.empty(p, dtype=np.int64)
    for k in range(n):
        yk = Y[k]
        m = 0
        for j in range(p):  # the non-zero columns, without a branch per entry
            nz[m] = j
            m += yk[j] != 0.0
        a = At[k]
        a[:] = 0.0
        g = 0
        while g + 4 <= m:
            j0, j1, j2, j3 = nz[g], nz[g + 1], nz[g + 2], nz[g + 3]
            y0, y1, y2, y3 = yk[j0], yk[j1], yk[j2], yk[j3]
            r0, r1, r2, r3 = Ps[j0], Ps[j1], Ps[j2], Ps[j3]
            for i in range(p):
                a[i] += (y0 * r0[i] + y1 * r1[i]) + (y2 * r2[i] + y3 * r3[i])
            g += 4
        while g < m:
            j0 = nz[g]
            y0, r0 = yk[j0], Ps[j0]
            for i in range(p):
                a[i] += y0 * r0[i]
            g += 1


#: P_s in packed storage: the upper triangle by rows, entry (i, j >= i) at i p - i (i - 1) / 2 + j - i; the
#: loops over it also reassociate sums (one stored copy of each entry, so symmetry holds by construction)
njit_packed = njit(fastmath={"contract", "reassoc"})


@njit
def is_packed(Ps, p):
    """Whether the covariance buffer Ps holds P_s packed (p (p + 1) / 2 entries) rather than as a full (p, p)
    matrix (p = 1: the two are the same)."""
    return Ps.size != p * p


@njit_packed
def _packed_one_equation(Pk, B, y, a):
    """The packed pass for one equation y (p,) and at most two pending rows B (nb <= 2, p): P_s -= B^T B and
    a (p,) = y P_s' in one loop per row of the triangle (downdate, then the dot product of the new row with
    y; entry (i, j > i) also adds y_i P_s[i, j] to a_j)."""
    nb, p = B.shape
    for j in range(p):
        a[j] = 0.0
    b0 = B[0] if nb > 0 else a
    b1 = B[1] if nb > 1 else a
    up, one = uint64(p), uint64(1)
    off = uint64(0)
    for ii in range(p):
        i = uint64(ii)
        base = off - i  # Pk[base + j] = P_s[i, j], j >= i
        acc = 0.0
        if nb == 2:
            c0, c1 = b0[i], b1[i]
            for j in range(i, up):
                x = Pk[base + j] - (c0 * b0[j] + c1 * b1[j])
                Pk[base + j] = x
                acc += x * y[j]
        elif nb == 1:
            c0 = b0[i]
            for j in range(i, up):
                x = Pk[base + j] - c0 * b0[j]
                Pk[base + j] = x
                acc += x * y[j]
        else:
            for j in range(i, up):
                acc += Pk[base + j] * y[j]
        a[i] += acc
        yi = y[i]
        if yi != 0.0:
            for j in range(i + one, up):
                a[j] += yi * Pk[base + j]
        off += up - i


@njit_packed
def _packed_rows(Pk, B, Y, At):
    """The packed pass for any nb pending rows B (nb, p) and n equations Y (n, p): P_s -= B^T B (four, two,
    one rows of B per loop), then At (n, p) = Y P_s' (dot products four rows of Y per loop; entry (i, j > i)
    also adds Y[r, i] P_s[i, j] to At[r, j]).  Indices are uint64 (no negative-index test in the loops)."""
    nb, p = B.shape
    n = Y.shape[0]
    for r in range(n):
        for j in range(p):
            At[r, j] = 0.0
    unb, un = uint64(nb), uint64(n)
    up, one, two, three, four = uint64(p), uint64(1), uint64(2), uint64(3), uint64(4)
    off = uint64(0)
    for ii in range(p):
        i = uint64(ii)
        base = off - i
        k = uint64(0)
        while k + four <= unb:
            c0, c1, c2, c3 = B[k, i], B[k + one, i], B[k + two, i], B[k + three, i]
            for j in range(i, up):
                Pk[base + j] -= (c0 * B[k, j] + c1 * B[k + one, j]) + (c2 * B[k + two, j] + c3 * B[k + three, j])
            k += four
        if k + two <= unb:
            c0, c1 = B[k, i], B[k + one, i]
            for j in range(i, up):
                Pk[base + j] -= c0 * B[k, j] + c1 * B[k + one, j]
            k += two
        if k < unb:
            c0 = B[k, i]
            for j in range(i, up):
                Pk[base + j] -= c0 * B[k, j]
        r = uint64(0)
        while r + four <= un:
            s0 = s1 = s2 = s3 = 0.0
            for j in range(i, up):
                x = Pk[base + j]
                s0 += x * Y[r, j]
                s1 += x * Y[r + one, j]
                s2 += x * Y[r + two, j]
                s3 += x * Y[r + three, j]
            At[r, i] += s0
            At[r + one, i] += s1
            At[r + two, i] += s2
            At[r + three, i] += s3
            r += four
        while r < un:
            s0 = 0.0
            for j in range(i, up):
                s0 += Pk[base + j] * Y[r, j]
            At[r, i] += s0
            r += one
        for r in range(un):
            yi = Y[r, i]
            if yi != 0.0:
                for j in range(i + one, up):
                    At[r, j] += yi * Pk[base + j]
        off += up - i


@njit
def cov_pass(Ps, B, Y, At):
    """P_s <- P_s - B^T B (B (nb, p), nb may be 0), then At[:n] = Y P_s' (Y (n, p), n may be 0), for either
    storage of P_s: full (p, p) (:func:`sym_downdate`, :func:`_y_times_p`) or packed (:func:`is_packed`: one
    pass over the triangle, :func:`_packed_one_equation` for n <= 1 and nb <= 2, so that a flush makes the sums of the
    next sample's pass, else :func:`_packed_rows`)."""
    nb, p = B.shape
    n = Y.shape[0]
    if not is_packed(Ps, p):
        P = Ps.reshape((p, p))
        if nb > 0:
            sym_downdate(P, B, Y, At)
        elif n > 0:
            _y_times_p(P, Y, At)
        return
    Pk = Ps.reshape(Ps.size)
    if n == 1 and nb <= 2:
        _packed_one_equation(Pk, B, Y[0], At[0])
    elif n == 0 and 0 < nb <= 2:  # a flush: the same loop as the next sample's, so the same sums (y = 0 here)
        _packed_one_equation(Pk, B, np.zeros(p), np.empty(p))
    elif nb > 0 or n > 0:
        _packed_rows(Pk, B, Y, At[:n])


@njit
def cov_row(Ps, p, i, w, out):
    """out (p,) = w P_s[i] (row i, = column i) of either storage."""
    if not is_packed(Ps, p):
        P = Ps.reshape((p, p))
        for j in range(p):
            out[j] = w * P[i, j]
        return
    Pk = Ps.reshape(Ps.size)
    off = 0  # start of row j of the triangle
    for j in range(i):
        out[j] = w * Pk[off + i - j]
        off += p - j
    for j in range(i, p):
        out[j] = w * Pk[off + j - i]


@njit
def cov_diag(Ps, p, out):
    """out (p,) = the diagonal of P_s, either storage."""
    Pf = Ps.reshape(Ps.size)
    if not is_packed(Ps, p):
        for i in range(p):
            out[i] = Pf[i * p + i]
        return
    off = 0
    for i in range(p):
        out[i] = Pf[off]
        off += p - i


@njit
def cov_full(Ps, p):
    """P_s as a new full symmetric (p, p) matrix, from either storage."""
    if not is_packed(Ps, p):
        return Ps.reshape((p, p)).copy()
    Pk = Ps.reshape(Ps.size)
    P = np.empty((p, p))
    off = 0
    for i in range(p):
        for j in range(i, p):
            v = Pk[off + j - i]
            P[i, j] = v
            P[j, i] = v
        off += p - i
    return P


@njit_fma
def _add_combination(c, At, r, out):
    """out (p,) += sum_{m < r} c[m] At[m] (At (>= r, p)), four rows of At at a time (summed pairwise)."""
    p = out.shape[0]
    m = 0
    while m + 4 <= r:
        c0, c1, c2, c3 = c[m], c[m + 1], c[m + 2], c[m + 3]
        a0, a1, a2, a3 = At[m], At[m + 1], At[m + 2], At[m + 3]
        for i in range(p):
            out[i] += (c0 * a0[i] + c1 * a1[i]) + (c2 * a2[i] + c3 * a3[i])
        m += 4
    while m < r:
        cm, am = c[m], At[m]
        for i in range(p):
            out[i] += cm * am[i]
        m += 1


@njit(fastmath={"contract", "reassoc"})
def _sample_products(Y, At, theta, S_s, yt):
    """yt (n,) = Y theta and the lower triangle of S_s[:n, :n] = Y At[:n]^T (Y (n, p), At (>= n, p)): dense
    dot products, summed in any order (vectorized; the entries are read once, by the Cholesky of S)."""
    n, p = Y.shape
    for k in range(n):
        yk = Y[k]
        s = 0.0
        for j in range(p):
            s += yk[j] * theta[j]
        yt[k] = s
        for m in range(k + 1):
            am = At[m]
            s = 0.0
            for j in range(p):
                s += yk[j] * am[j]
            S_s[k, m] = s


@njit
def floor_step(Ps, p, sig, a, c):
    """Information floor on P = sig P_s (p, p), in place, either storage of Ps (then sig = 1)::

        P_s <- sym( (a I + c P)^-1 P )

    a = lam, c = (1 - lam) / p_max: the floor step of Salgado, Goodwin and Middleton
    (``H <- lam H + (1 - lam) I / p_max``, replacing the division by lam); a = 1,
    c = (1 - lam^K) / p_max: the catch-up floor of K updates.  O(p^3) (LAPACK solve)."""
    P = cov_full(Ps, p) * sig
    A = P * c
    for i in range(p):
        A[i, i] += a
    Pn = np.linalg.solve(A, P)
    Pf = Ps.reshape(Ps.size)
    packed = is_packed(Ps, p)
    off = 0
    for i in range(p):
        for j in range(i, p):
            v = 0.5 * (Pn[i, j] + Pn[j, i])
            if packed:
                Pf[off + j - i] = v
            else:
                Pf[i * p + j] = v
                Pf[j * p + i] = v
        off += p - i


@njit
def spread_rows(p, m, cycle, out):
    """The coordinate directions of the spread floor at position ``cycle`` of its cycle: out (m,) int64 =
    cycle m + r for r < m (-1 past p).  The cycle has C = ceil(p / m) updates; every direction is visited
    once per cycle."""
    for r in range(m):
        i = cycle * m + r
        out[r] = i if i < p else -1


@njit
def rls_step(Ps, theta, Y, tau, settings, counters, e, pending):
    """One exponentially weighted RLS sample, Kalman form, on the state P = sigma (P_s - B_p^T B_p)::

        P_s <- P_s - B_p^T B_p   (the previous update's downdate, if pending), then
        A^T = Y P_s (n, p; only the non-zero entries of Y are used)
        S = lam I + sigma Y A = L L^T,  e = tau - Y theta   (written to e, (n,): the a-priori error)
        skip if adaptive recall is on and :func:`recall_gate` says so (nothing else changes)
        theta += sigma A L^-T L^-1 e
        B_p = sqrt(sigma) L^-1 A^T  (pending: P_s - B_p^T B_p is the downdated P_s, :func:`sym_downdate`,
        applied at the start of the next sample, or now if a floor step or a fold is due)
        sigma /= lam, or the floor step (:func:`floor_step`) per the floor policy; sigma > 1e8 is folded
        into P_s

    FLOOR_SPREAD (pending has n + m rows): the sample carries m floor rows ``w e_i^T`` with zero innovation
    (information ``w^2 e_i e_i^T`` added at the current estimate, Salgado, Goodwin and Middleton), the
    directions i of :func:`spread_rows` at the position counters "cycle" of a cycle of C = ceil(p / m)
    updates, ``w^2 = (1 - lam^C) / p_max``: per cycle every direction receives the catch-up floor of C
    updates, at the cost of m more rows in the same update (no O(p^3) step).  S, L, B and the theta update
    run over all n + m rows; the recall statistic uses the n rows of the sample only.

    Deferring the downdate lets one call finish the last update and start this one.  Ps: P_s, full (p, p) or packed
    (:func:`is_packed`; the upper triangle by rows, (p (p + 1) / 2,)),
    theta (p,), Y (n, p), tau (n,), e (n,), pending (n, p) = B_p; settings = RLS_SETTINGS, counters = RLS_COUNTERS (written; "pending" is 1 while
    B_p is pending, see :func:`rls_flush`).  Floor policies: FLOOR_WHEN_REACHED replaces the division
    by lam with the floor step whenever trace(P / lam) would exceed p_max; FLOOR_PERIODIC applies the
    catch-up floor every ``period`` updates.  Returns STEP_UPDATED, STEP_SKIPPED, STEP_NON_FINITE (Y or
    tau holds NaN or inf: nothing changes) or STEP_NOT_PD (S is not positive definite: only the pending
    downdate is applied).  Sizes that do not match the state raise ModelError."""
    n, p = Y.shape
    nr = pending.shape[0]  # n, plus the m floor rows of FLOOR_SPREAD
    if ((Ps.size != p * p and Ps.size != p * (p + 1) // 2) or theta.shape[0] != p or tau.shape[0] != n or e.shape[0] != n
            or nr < n or pending.shape[1] != p or (nr > n and settings[5] != FLOOR_SPREAD)):
        raise ModelError("RLS: Y (n, p) or tau (n,) do not match the sizes of the estimator's state")
    if not finite_sample(Y, tau):
        return STEP_NON_FINITE
    lam, sig = settings[0], counters[0]
    At = np.zeros((nr, p))  # rows: Y P_s, then the floor rows w e_i^T P_s
    if counters[5] != 0:
        pend = pending
    elif is_packed(Ps, p):  # zero rows: the same loop as with a pending downdate, so the same sums (x - 0 = x)
        pend = np.zeros_like(pending)
    else:
        pend = pending[:0]
    cov_pass(Ps, pend, Y, At[:n])
    counters[5] = 0
    S_s = np.zeros((nr, nr))  # lower triangle of Y P_s Y^T, then the floor rows'
    yt = np.empty(n)
    _sample_products(Y, At, theta, S_s, yt)
    for k in range(n):
        e[k] = tau[k] - yt[k]
    ea = np.zeros(nr)  # the floor rows' innovation is zero: they add information at the current estimate
    ea[:n] = e
    if nr > n:  # floor rows w e_i^T, w^2 = (1 - lam^C) / p_max: their rows of A are w P_s[i]
        m = nr - n
        rows = np.empty(m, dtype=np.int64)
        spread_rows(p, m, int(counters[6]), rows)
        C = (p + m - 1) // m
        w = math.sqrt((1.0 - lam ** C) / settings[7])
        for r in range(m):
            i = rows[r]
            if i < 0:
                continue
            cov_row(Ps, p, i, w, At[n + r])
            for k in range(n):
                S_s[n + r, k] = w * At[k, i]
            for r2 in range(r + 1):
                if rows[r2] >= 0:
                    S_s[n + r, n + r2] = w * At[n + r2, i]
    Linv = np.empty((nr, nr))
    z = np.empty(nr)
    stat = rls_innovation(S_s, ea, lam, sig, Linv, z, n)
    if not math.isfinite(stat):
        return STEP_NOT_PD
    counters[2] += 1
    if settings[1] != 0:
        tr = 0.0
        for k in range(n):
            tr += S_s[k, k]
        skip, since = recall_gate(stat, sig * tr, n, lam, settings[2], settings[3], settings[4], int(counters[1]))
        counters[1] = since
        if skip:
            return STEP_SKIPPED
    v = np.empty(nr)  # L^-T z
    matvec(Linv, z, v, True)
    _add_combination(sig * v, At, nr, theta)
    B = pending
    B[:, :] = 0.0
    Ls = math.sqrt(sig) * Linv
    for k in range(nr):
        _add_combination(Ls[k], At, k + 1, B[k])
    counters[3] += 1
    floor = settings[5]
    if nr > n:
        cyc = int(counters[6]) + 1
        if cyc * (nr - n) >= p:  # a whole cycle: every direction received the floor once
            cyc = 0
            counters[4] += 1
        counters[6] = cyc
    none = np.empty((0, p))
    if floor == FLOOR_WHEN_REACHED:
        tr = 0.0  # trace(P_s - B^T B)
        diag = np.empty(p)
        cov_diag(Ps, p, diag)
        for i in range(p):
            d = diag[i]
            for k in range(n):
                d -= B[k, i] * B[k, i]
            tr += d
        if sig * tr > lam * settings[7]:
            cov_pass(Ps, B, none, none)
            floor_step(Ps, p, sig, lam, (1.0 - lam) / settings[7])
            counters[4] += 1
            counters[0] = 1.0
            return STEP_UPDATED
    sig /= lam
    fold = sig > _FOLD
    periodic = floor == FLOOR_PERIODIC and counters[3] % settings[6] == 0
    if fold or periodic:
        cov_pass(Ps, B, none, none)
        if fold:
            Pf = Ps.reshape(Ps.size)
            for t in range(Pf.shape[0]):
                Pf[t] *= sig
            sig = 1.0
        if periodic:
            floor_step(Ps, p, sig, 1.0, (1.0 - lam ** settings[6]) / settings[7])
            counters[4] += 1
            sig = 1.0
    else:
        counters[5] = 1
    counters[0] = sig
    return STEP_UPDATED


@njit
def rls_flush(Ps, counters, pending):
    """Apply a pending downdate (:func:`rls_step`): P_s <- P_s - B_p^T B_p, counters "pending" <- 0.  The
    same sums as applying it in the next sample, so results do not depend on when it is flushed."""
    if counters[5] != 0:
        none = np.empty((0, pending.shape[1]))
        cov_pass(Ps, pending, none, none)
        counters[5] = 0


@njit
def rls_fit(Ps, theta, Y, tau, settings, counters, err, flags, pending):
    """:func:`rls_step` over a log: Y (N, n, p), tau (N, n); writes the a-priori errors err (N, n) and
    flags (N,) (True where the sample updated).  Returns (code, k): (STEP_UPDATED, N) after the last
    sample, or the failing code of :func:`rls_step` and the index of the sample that caused it (it and
    the later samples are not processed)."""
    for k in range(Y.shape[0]):
        code = rls_step(Ps, theta, Y[k], tau[k], settings, counters, err[k], pending)
        if code < 0:
            return code, k
        flags[k] = code == STEP_UPDATED
    return STEP_UPDATED, Y.shape[0]


# ----------------------------------------------------------------------------- square-root information form
@njit_fma
def sqrt_info_step(R, z, theta, Y, tau, settings, counters, e, W, replay):
    """One exponentially weighted RLS sample in square-root information form (QR-RLS)::

        e = tau - Y theta                                    (the a-priori error, written to e)
        sigma <- sigma / lam;   [R; 0] <- Q^T [R; sqrt(sigma) Y],   [z; .] <- Q^T [z; sqrt(sigma) tau]
        theta = R^-1 z                                       (not with replay)

    The information matrix is H = R^T R / sigma (P = sigma R^-1 R^-T, never formed here) and R theta = z, so
    theta minimises the weighted cost exactly as the Kalman form does; Q is a product of one Householder
    reflection per column (the n + 1 entries R[j, j], sqrt(sigma) Y[:, j]), which makes the update
    backward stable (the QR factorization of the weighted stacked rows, one sample at a time: its error is
    bounded like a batch QR solve, not by cond(P) eps as the Kalman covariance update).  For n <= 7 the
    reflections are applied four at a time (:func:`sqrt_info_update`).  sigma > 1e8 is folded into R and z.

    ``replay`` (a log, :func:`sqrt_info_fit`): theta is neither read nor solved (the caller solves it with
    :func:`sqrt_info_theta` when it is needed) and e comes from the update itself
    (:func:`sqrt_info_apriori`): the same a-priori error, up to the rounding of the residual.

    R (p, p) upper triangular (the strict lower triangle stays zero), z, theta (p,), Y (n, p), tau, e (n,),
    W scratch of shape :func:`sqrt_info_work`; settings, counters as :func:`rls_step` (lam only; no floor,
    no recall).  About (max(n, 7) + 5/4) p^2 multiply-adds on the upper triangle of R (n <= 7: the weighted
    rows are padded to 7), and p^2 / 2 for theta.  Returns STEP_UPDATED or STEP_NON_FINITE (nothing
    changes).  Sizes that do not match raise ModelError."""
    n, p = Y.shape
    if (R.shape[0] != p or R.shape[1] != p or z.shape[0] != p or theta.shape[0] != p or tau.shape[0] != n
            or e.shape[0] != n or W.shape[0] < max(n + 2, _SQ_ROWS + 5) or W.shape[1] < max(p + 1 + n, 96)):
        raise ModelError("RLS: Y (n, p) or tau (n,) do not match the sizes of the estimator's state")
    if not finite_sample(Y, tau):
        return STEP_NON_FINITE
    if not replay:
        for k in range(n):
            s = 0.0
            for j in range(p):
                s += Y[k, j] * theta[j]
            e[k] = tau[k] - s
    sig = counters[0] / settings[0]
    g = math.sqrt(sig)
    sqrt_info_update(R, z, Y, tau, g, W, replay)
    if replay:
        sqrt_info_apriori(W, n, p, g, e)
    if sig > _FOLD:
        f = 1.0 / math.sqrt(sig)
        for i in range(p):
            z[i] *= f
            for t in range(p - i):
                R[i, i + t] *= f
        sig = 1.0
    counters[0] = sig
    counters[2] += 1
    counters[3] += 1
    if not replay:
        sqrt_info_theta(R, z, theta)
    return STEP_UPDATED


@njit
def sqrt_info_fit(R, z, theta, Y, tau, settings, counters, err, flags, W):
    """:func:`sqrt_info_step` (replay) over a log: Y (N, n, p), tau (N, n); err (N, n) a-priori errors
    ``tau_k - Y_k theta_(k-1)`` (taken from each update, to the rounding of that residual), flags (N,) True.
    theta = R^-1 z is solved once, after the last sample (or before returning at a bad sample).  Returns
    (code, k) as :func:`rls_fit`."""
    replay = Y.shape[0] >= 0  # True, as a run-time bool (not a literal): update() calls this same compiled step
    for k in range(Y.shape[0]):
        code = sqrt_info_step(R, z, theta, Y[k], tau[k], settings, counters, err[k], W, replay)
        if code < 0:
            sqrt_info_theta(R, z, theta)
            return code, k
        flags[k] = True
    sqrt_info_theta(R, z, theta)
    return STEP_UPDATED, Y.shape[0]


#: rows of the register-blocked update (n <= _SQ_ROWS: the weighted rows padded with zero rows), and the
#: reflections per block
_SQ_ROWS, _SQ_BLOCK = 7, 4
_SQ_TOP = _SQ_ROWS  # work rows _SQ_TOP.._SQ_TOP + 3: a block's top rows over the extra columns
_SQ_CONST = _SQ_ROWS + 4  # work row of a block's constants: V (4, 8) at 0, V Tm^T (4, 8) at 32, Tm at 64, h at 80


def sqrt_info_work(n: int, p: int) -> tuple:
    """Shape of the scratch W of :func:`sqrt_info_step` / :func:`sqrt_info_fit` for Y (n, p): the weighted rows
    (columns :p), the right-hand side (column p), the (n, n) block (Q^T)_22 (columns p + 1 : p + 1 + n), and
    the block rows and constants of :func:`sqrt_info_update` (or, for n > 7, two rows of
    :func:`_sqrt_columns`)."""
    return (max(n + 2, _SQ_ROWS + 5), max(p + 1 + n, 96))


@njit_fma
def sqrt_info_update(R, z, Y, tau, g, W, track):
    """[R; 0] <- Q^T [R; g Y] and [z; xi] <- Q^T [z; g tau] (Householder reflections, one per column of R).

    W (:func:`sqrt_info_work`) is written: W[:n, p] = xi (n,) and, with ``track``, W[:n, p + 1:p + 1 + n] =
    (Q^T)_22, the (n, n) lower-right block of Q^T (Q^T applied to [0; I_n]).  For n <= 7 the weighted rows are
    padded to 7 with zero rows, the reflections are formed four columns at a time (:func:`_sqrt_panel`) and
    applied to the remaining columns of R, and to the right-hand side and (Q^T)_22, as one block
    I - U Tm^T U^T (compact WY, :func:`_sqrt_block_factor`, :func:`_sqrt_apply_block`: the 7 weighted rows of
    each column stay in registers while four reflections act on them).  For n > 7 one reflection at a time
    (:func:`_sqrt_columns`).  R (p, p) upper triangular, z (p,), Y (n, p), tau (n,), g = sqrt(sigma)."""
    n, p = Y.shape
    rows = max(n, _SQ_ROWS)
    ext = 1 + n if track else 1  # extra columns: the right-hand side, then (Q^T)_22
    for k in range(rows):
        if k < n:
            for j in range(p):
                W[k, j] = g * Y[k, j]
            W[k, p] = g * tau[k]
        else:
            for j in range(p + 1):
                W[k, j] = 0.0
        for c in range(1, ext):
            W[k, p + c] = 1.0 if c == k + 1 else 0.0
    if n > _SQ_ROWS:
        _sqrt_columns(R, z, W, n, p, ext)
        return
    C = W[_SQ_CONST]
    for j0 in range(0, p, _SQ_BLOCK):
        j1 = min(j0 + _SQ_BLOCK, p)
        if not _sqrt_panel(R, W, j0, j1, C):
            continue  # four identity reflections (the weighted rows are zero in these columns)
        _sqrt_block_factor(C)
        for i in range(_SQ_BLOCK):  # top rows over the extra columns: z[j0 + i], then zeros ((Q^T)_12)
            W[_SQ_TOP + i, 0] = z[j0 + i] if j0 + i < p else 0.0
            for c in range(1, ext):
                W[_SQ_TOP + i, c] = 0.0
        _sqrt_apply_block(R, j0, W, p, ext, C)
        for i in range(j1 - j0):
            z[j0 + i] = W[_SQ_TOP + i, 0]


@njit_fma
def _sqrt_panel(R, W, j0, j1, C):
    """The reflections of columns j0..j1 - 1 (j1 - j0 <= 4) of [R; W[:7]], each applied to the later columns of
    the panel: reflection i (column j = j0 + i) is H = I - h u u^T, u = [1; v] on the entries R[j, j], W[:7, j],
    with beta = -sign(a) sqrt(a^2 + |w|^2) (a = R[j, j]), v = w / (a - beta), h = (beta - a) / beta; R[j, j] =
    beta.  Stores v in C[8 i : 8 i + 7] and h in C[80 + i] (zeros where the weighted column is zero or
    j >= j1: the identity).  W[:7, j] is left as it was (not read again).  Returns whether any reflection
    is not the identity."""
    hit = False
    for i in range(_SQ_BLOCK):
        ci = 8 * i
        j = j0 + i
        s0 = s1 = 0.0
        if j < j1:
            for k in range(0, _SQ_ROWS - 1, 2):
                s0 += W[k, j] * W[k, j]
                s1 += W[k + 1, j] * W[k + 1, j]
            s0 += W[_SQ_ROWS - 1, j] * W[_SQ_ROWS - 1, j]
        sq = s0 + s1
        if sq == 0.0:
            for k in range(8):
                C[ci + k] = 0.0
            C[80 + i] = 0.0
            continue
        hit = True
        a = R[j, j]
        beta = -math.copysign(math.sqrt(a * a + sq), a)
        d = a - beta
        r = 1.0 / d
        for k in range(_SQ_ROWS):
            C[ci + k] = W[k, j] * r
        C[ci + 7] = 0.0
        h = d / -beta
        C[80 + i] = h
        R[j, j] = beta
        for t in range(j + 1, j1):
            s0 = R[j, t]
            s1 = 0.0
            for k in range(0, _SQ_ROWS - 1, 2):
                s0 += C[ci + k] * W[k, t]
                s1 += C[ci + k + 1] * W[k + 1, t]
            s = h * (s0 + s1 + C[ci + _SQ_ROWS - 1] * W[_SQ_ROWS - 1, t])
            R[j, t] -= s
            for k in range(_SQ_ROWS):
                W[k, t] -= C[ci + k] * s
    return hit


@njit_fma
def _sqrt_block_factor(C):
    """The block form of the panel's four reflections (C as :func:`_sqrt_panel` left it): H_0 H_1 H_2 H_3 =
    I - U Tm U^T with U = [I_4; V] (the reflections' unit top entries sit on four different rows) and Tm (4, 4)
    upper triangular (LAPACK dlarft, forward: Tm[i, i] = h_i, Tm[:i, i] = -h_i Tm[:i, :i] V_:i^T v_i),
    written to C[64:80]; and V Tm^T, its column i at C[32 + 8 i : 32 + 8 i + 7]."""
    g01 = g02 = g03 = g12 = g13 = g23 = 0.0
    for k in range(_SQ_ROWS):
        v0, v1, v2, v3 = C[k], C[8 + k], C[16 + k], C[24 + k]
        g01 += v0 * v1
        g02 += v0 * v2
        g03 += v0 * v3
        g12 += v1 * v2
        g13 += v1 * v3
        g23 += v2 * v3
    h0, h1, h2, h3 = C[80], C[81], C[82], C[83]
    t01 = -h1 * (h0 * g01)
    t12 = -h2 * (h1 * g12)
    t02 = -h2 * (h0 * g02 + t01 * g12)
    t23 = -h3 * (h2 * g23)
    t13 = -h3 * (h1 * g13 + t12 * g23)
    t03 = -h3 * (h0 * g03 + t01 * g13 + t02 * g23)
    tm = (h0, t01, t02, t03, 0.0, h1, t12, t13, 0.0, 0.0, h2, t23, 0.0, 0.0, 0.0, h3)
    for k in range(16):
        C[64 + k] = tm[k]
    for k in range(8):
        v0, v1, v2, v3 = C[k], C[8 + k], C[16 + k], C[24 + k]
        C[32 + k] = v0 * h0 + v1 * t01 + v2 * t02 + v3 * t03
        C[40 + k] = v1 * h1 + v2 * t12 + v3 * t13
        C[48 + k] = v2 * h2 + v3 * t23
        C[56 + k] = v3 * h3


@njit_fma
def _sqrt_apply_block(R, j0, W, p, ext, C):
    """x <- (I - U Tm^T U^T) x with the constants of :func:`_sqrt_block_factor`, for the columns x = [T; w] of
    two segments: R[j0:j0 + 4, c] over W[:7, c] for j0 + 4 <= c < p, then the block's top rows
    W[7:11, c] over W[:7, p + c] for c < ext (the extra columns of :func:`sqrt_info_update`)::

        a = T + V^T w        T -= Tm^T a        w -= (V Tm^T) a

    (the four reflections H_3 H_2 H_1 H_0 in one pass; the 7 entries of w are held in registers, the loop
    over columns is vectorized)."""
    v00, v01, v02, v03, v04, v05, v06 = C[0], C[1], C[2], C[3], C[4], C[5], C[6]
    v10, v11, v12, v13, v14, v15, v16 = C[8], C[9], C[10], C[11], C[12], C[13], C[14]
    v20, v21, v22, v23, v24, v25, v26 = C[16], C[17], C[18], C[19], C[20], C[21], C[22]
    v30, v31, v32, v33, v34, v35, v36 = C[24], C[25], C[26], C[27], C[28], C[29], C[30]
    q00, q01, q02, q03, q04, q05, q06 = C[32], C[33], C[34], C[35], C[36], C[37], C[38]
    q10, q11, q12, q13, q14, q15, q16 = C[40], C[41], C[42], C[43], C[44], C[45], C[46]
    q20, q21, q22, q23, q24, q25, q26 = C[48], C[49], C[50], C[51], C[52], C[53], C[54]
    q30, q31, q32, q33, q34, q35, q36 = C[56], C[57], C[58], C[59], C[60], C[61], C[62]
    t00, t01, t02, t03, t11, t12, t13 = C[64], C[65], C[66], C[67], C[69], C[70], C[71]
    t22, t23, t33 = C[74], C[75], C[79]
    for seg in range(2):
        if seg == 0:
            T, r0, tc0, wc0, m = R, j0, j0 + _SQ_BLOCK, j0 + _SQ_BLOCK, max(p - j0 - _SQ_BLOCK, 0)
        else:
            T, r0, tc0, wc0, m = W, _SQ_TOP, 0, p, ext
        T0, T1, T2, T3 = T[r0, tc0:tc0 + m], T[r0 + 1, tc0:tc0 + m], T[r0 + 2, tc0:tc0 + m], T[r0 + 3, tc0:tc0 + m]
        W0, W1, W2, W3 = W[0, wc0:wc0 + m], W[1, wc0:wc0 + m], W[2, wc0:wc0 + m], W[3, wc0:wc0 + m]
        W4, W5, W6 = W[4, wc0:wc0 + m], W[5, wc0:wc0 + m], W[6, wc0:wc0 + m]
        for t in range(m):
            w0, w1, w2, w3, w4, w5, w6 = W0[t], W1[t], W2[t], W3[t], W4[t], W5[t], W6[t]
            a0 = (T0[t] + v00 * w0 + v01 * w1 + v02 * w2) + (v03 * w3 + v04 * w4 + v05 * w5 + v06 * w6)
            a1 = (T1[t] + v10 * w0 + v11 * w1 + v12 * w2) + (v13 * w3 + v14 * w4 + v15 * w5 + v16 * w6)
            a2 = (T2[t] + v20 * w0 + v21 * w1 + v22 * w2) + (v23 * w3 + v24 * w4 + v25 * w5 + v26 * w6)
            a3 = (T3[t] + v30 * w0 + v31 * w1 + v32 * w2) + (v33 * w3 + v34 * w4 + v35 * w5 + v36 * w6)
            T0[t] -= t00 * a0
            T1[t] -= t01 * a0 + t11 * a1
            T2[t] -= t02 * a0 + t12 * a1 + t22 * a2
            T3[t] -= t03 * a0 + t13 * a1 + t23 * a2 + t33 * a3
            W0[t] = w0 - q00 * a0 - q10 * a1 - q20 * a2 - q30 * a3
            W1[t] = w1 - q01 * a0 - q11 * a1 - q21 * a2 - q31 * a3
            W2[t] = w2 - q02 * a0 - q12 * a1 - q22 * a2 - q32 * a3
            W3[t] = w3 - q03 * a0 - q13 * a1 - q23 * a2 - q33 * a3
            W4[t] = w4 - q04 * a0 - q14 * a1 - q24 * a2 - q34 * a3
            W5[t] = w5 - q05 * a0 - q15 * a1 - q25 * a2 - q35 * a3
            W6[t] = w6 - q06 * a0 - q16 * a1 - q26 * a2 - q36 * a3


@njit_fma
def _sqrt_columns(R, z, W, n, p, ext):
    """:func:`sqrt_info_update` for any n, one reflection at a time: column j's reflection (as
    :func:`_sqrt_panel`) applied to R[j, j + 1:] over W[:n, j + 1:p], then to the ``ext`` extra columns
    W[:n, p:p + ext] with the top entries z[j], 0, ... (W row n + 1)."""
    v = np.empty(n)
    top = W[n + 1]
    for j in range(p):
        sq = 0.0
        for k in range(n):
            sq += W[k, j] * W[k, j]
        if sq == 0.0:
            continue
        a = R[j, j]
        beta = -math.copysign(math.sqrt(a * a + sq), a)
        d = a - beta
        h = (beta - a) / beta
        for k in range(n):
            v[k] = W[k, j] / d
        _sqrt_reflect(R, j, j + 1, W, j + 1, p - j - 1, v, h, W[n])
        top[0] = z[j]
        for c in range(1, ext):
            top[c] = 0.0
        _sqrt_reflect(W, n + 1, 0, W, p, ext, v, h, W[n])
        z[j] = top[0]
        R[j, j] = beta


@njit_fma
def _sqrt_reflect(T, r, tc0, W, wc0, m, v, h, sv):
    """x <- (I - h u u^T) x, u = [1; v], for the m columns x = [T[r, tc0 + t]; W[:n, wc0 + t]] (t < m): sv = h (T
    row + W^T v) (sv (m,) scratch, summed row by row), T row -= sv, W rows -= v sv."""
    Tr = T[r, tc0:tc0 + m]
    for t in range(m):
        sv[t] = Tr[t]
    for k in range(v.shape[0]):
        vk = v[k]
        Ak = W[k, wc0:wc0 + m]
        for t in range(m):
            sv[t] += vk * Ak[t]
    for t in range(m):
        sv[t] *= h
        Tr[t] -= sv[t]
    for k in range(v.shape[0]):
        vk = v[k]
        if vk != 0.0:
            Ak = W[k, wc0:wc0 + m]
            for t in range(m):
                Ak[t] -= vk * sv[t]


@njit_fma
def sqrt_info_apriori(W, n, p, g, e):
    """The a-priori error of the sample :func:`sqrt_info_update` (track) just took, from the update itself.

    With Q^T [R z; g Y g tau] = [R' z'; 0 xi] and M = (Q^T)_22 (both in W), ``xi = g M e`` for the error
    ``e = tau - Y theta`` of the estimate before the sample (theta = R^-1 z; M = Q_22^T is invertible when R is),
    so ``e = M^-1 xi / g``: Gaussian elimination with partial pivoting on W[:n, p:p + 1 + n] (overwritten).
    e (n,) is written."""
    for c in range(n):
        piv = c
        for r in range(c + 1, n):
            if abs(W[r, p + 1 + c]) > abs(W[piv, p + 1 + c]):
                piv = r
        if piv != c:
            for cc in range(p, p + 1 + n):
                W[c, cc], W[piv, cc] = W[piv, cc], W[c, cc]
        d = W[c, p + 1 + c]
        for r in range(c + 1, n):
            f = W[r, p + 1 + c] / d
            W[r, p] -= f * W[c, p]
            for cc in range(p + 2 + c, p + 1 + n):
                W[r, cc] -= f * W[c, cc]
    for c in range(n - 1, -1, -1):
        s = W[c, p]
        for cc in range(c + 1, n):
            s -= W[c, p + 1 + cc] * e[cc]
        e[c] = s / W[c, p + 1 + c]
    for c in range(n):
        e[c] /= g


@njit_fma
def sqrt_info_theta(R, z, theta):
    """theta = R^-1 z (R (p, p) upper triangular, z, theta (p,)), eight rows at a time from the bottom: the
    block's triangle by back substitution, then its eight columns leave the right-hand side of every row above
    (theta[:i0] sees z[:i0] - R[:i0, i0:i0 + 8] theta[i0:i0 + 8]; one pass over each row of R, no dependent
    sum along a row).  theta holds the updated right-hand side until each entry is solved."""
    p = R.shape[0]
    for r in range(p):
        theta[r] = z[r]
    i1 = p
    while i1 > 0:
        i0 = max(i1 - 8, 0)
        for i in range(i1 - 1, i0 - 1, -1):
            s = theta[i]
            for c in range(i + 1, i1):
                s -= R[i, c] * theta[c]
            theta[i] = s / R[i, i]
        if i1 - i0 == 8:
            t0, t1, t2, t3 = theta[i0], theta[i0 + 1], theta[i0 + 2], theta[i0 + 3]
            t4, t5, t6, t7 = theta[i0 + 4], theta[i0 + 5], theta[i0 + 6], theta[i0 + 7]
            for r in range(i0):
                a = R[r, i0:i1]
                theta[r] -= (((a[0] * t0 + a[1] * t1) + (a[2] * t2 + a[3] * t3))
                             + ((a[4] * t4 + a[5] * t5) + (a[6] * t6 + a[7] * t7)))
        i1 = i0
