"""Compiled engine of :class:`~mfid.estimators.rls.RecursiveLeastSquares` (numba, ``mfid._jit.njit``).

One exponentially weighted RLS sample in Kalman form (:func:`rls_step`), a replay of a whole log
(:func:`rls_fit`), and the pieces they are built from, each written once: the Cholesky of the
innovation covariance S (:func:`rls_innovation`), the adaptive-recall test (:func:`recall_gate`), the
information-floor step (:func:`floor_step`), the symmetric downdate (:func:`sym_downdate`), and two small products (:func:`matvec`,
:func:`matmul_nt`, also used by :mod:`mfid.control._kernels`).  Arrays are float64, outputs are passed
in, and the state lives in three arrays owned by the estimator (see :func:`rls_step`), so a fused
kernel (the model-free CTC's learning step) runs the same sample without Python in between.

Compiled with :data:`mfid._jit.njit`, whose cache is keyed by the sources of all kernel modules; the two
loops over P_s (:func:`sym_downdate`, :func:`_y_times_p`) with the same cache and fused multiply-adds.
"""

from __future__ import annotations

import math

import numpy as np
from mfid._jit import njit  # first: sets numba's cache folder, keyed by the sources of all kernel modules

from mfid.errors import ModelError

#: the two hot loops over P_s also fuse multiply-adds (FMA; no reassociation: every sum keeps its order,
#: so the downdate stays exactly symmetric)
njit_fma = njit(fastmath={"contract"})

__all__ = [
    "RLS_SETTINGS", "RLS_COUNTERS", "FLOOR_OFF", "FLOOR_WHEN_REACHED", "FLOOR_PERIODIC", "FLOOR_SPREAD",
    "STEP_SKIPPED", "STEP_UPDATED", "STEP_NON_FINITE", "STEP_NOT_PD",
    "matvec", "matmul_nt", "finite_sample", "recall_gate", "rls_innovation", "sym_downdate", "floor_step", "spread_rows", "rls_step", "rls_flush",
    "rls_fit", "sqrt_info_step", "sqrt_info_fit",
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
def floor_step(Ps, sig, a, c):
    """Information floor on P = sig P_s (p, p), in place (then sig = 1)::

        P_s <- sym( (a I + c P)^-1 P )

    a = lam, c = (1 - lam) / p_max: the floor step of Salgado, Goodwin and Middleton
    (``H <- lam H + (1 - lam) I / p_max``, replacing the division by lam); a = 1,
    c = (1 - lam^K) / p_max: the catch-up floor of K updates.  O(p^3) (LAPACK solve)."""
    p = Ps.shape[0]
    P = Ps * sig
    A = P * c
    for i in range(p):
        A[i, i] += a
    Pn = np.linalg.solve(A, P)
    for i in range(p):
        for j in range(i, p):
            v = 0.5 * (Pn[i, j] + Pn[j, i])
            Ps[i, j] = v
            Ps[j, i] = v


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

    Deferring the downdate lets one call finish the last update and start this one.  Ps (p, p) symmetric,
    theta (p,), Y (n, p), tau (n,), e (n,), pending (n, p) = B_p; settings = RLS_SETTINGS, counters = RLS_COUNTERS (written; "pending" is 1 while
    B_p is pending, see :func:`rls_flush`).  Floor policies: FLOOR_WHEN_REACHED replaces the division
    by lam with the floor step whenever trace(P / lam) would exceed p_max; FLOOR_PERIODIC applies the
    catch-up floor every ``period`` updates.  Returns STEP_UPDATED, STEP_SKIPPED, STEP_NON_FINITE (Y or
    tau holds NaN or inf: nothing changes) or STEP_NOT_PD (S is not positive definite: only the pending
    downdate is applied).  Sizes that do not match the state raise ModelError."""
    n, p = Y.shape
    nr = pending.shape[0]  # n, plus the m floor rows of FLOOR_SPREAD
    if (Ps.shape[0] != p or Ps.shape[1] != p or theta.shape[0] != p or tau.shape[0] != n or e.shape[0] != n
            or nr < n or pending.shape[1] != p or (nr > n and settings[5] != FLOOR_SPREAD)):
        raise ModelError("RLS: Y (n, p) or tau (n,) do not match the sizes of the estimator's state")
    if not finite_sample(Y, tau):
        return STEP_NON_FINITE
    lam, sig = settings[0], counters[0]
    At = np.zeros((nr, p))  # rows: Y P_s, then the floor rows w e_i^T P_s
    if counters[5] != 0:
        sym_downdate(Ps, pending, Y, At[:n])
        counters[5] = 0
    else:
        _y_times_p(Ps, Y, At[:n])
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
            for j in range(p):
                At[n + r, j] = w * Ps[i, j]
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
        for i in range(p):
            d = Ps[i, i]
            for k in range(n):
                d -= B[k, i] * B[k, i]
            tr += d
        if sig * tr > lam * settings[7]:
            sym_downdate(Ps, B, none, none)
            floor_step(Ps, sig, lam, (1.0 - lam) / settings[7])
            counters[4] += 1
            counters[0] = 1.0
            return STEP_UPDATED
    sig /= lam
    fold = sig > _FOLD
    periodic = floor == FLOOR_PERIODIC and counters[3] % settings[6] == 0
    if fold or periodic:
        sym_downdate(Ps, B, none, none)
        if fold:
            for i in range(p):
                for j in range(p):
                    Ps[i, j] *= sig
            sig = 1.0
        if periodic:
            floor_step(Ps, sig, 1.0, (1.0 - lam ** settings[6]) / settings[7])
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
        none = np.empty((0, Ps.shape[0]))
        sym_downdate(Ps, pending, none, none)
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
def sqrt_info_step(R, z, theta, Y, tau, settings, counters, e, W):
    """One exponentially weighted RLS sample in square-root information form (QR-RLS)::

        e = tau - Y theta                                    (the a-priori error, written to e)
        sigma <- sigma / lam;   [R; 0] <- Q^T [R; sqrt(sigma) Y],   [z; .] <- Q^T [z; sqrt(sigma) tau]
        theta = R^-1 z

    The information matrix is H = R^T R / sigma (P = sigma R^-1 R^-T, never formed here) and R theta = z, so
    theta minimises the weighted cost exactly as the Kalman form does; Q is a product of one Householder
    reflection per column (the n + 1 entries R[j, j], sqrt(sigma) Y[:, j]), which makes the update
    backward stable (the QR factorization of the weighted stacked rows, one sample at a time: its error is
    bounded like a batch QR solve, not by cond(P) eps as the Kalman covariance update).  sigma > 1e8 is
    folded into R and z.  R (p, p) upper triangular (the strict lower triangle stays zero), z, theta (p,),
    Y (n, p), tau, e (n,), W (n + 2, p) scratch; settings, counters as :func:`rls_step` (lam only; no floor, no
    recall).  (n + 1) p^2 multiply-adds, on the upper triangle of R.  Returns STEP_UPDATED or
    STEP_NON_FINITE (nothing changes)."""
    n, p = Y.shape
    if (R.shape[0] != p or R.shape[1] != p or z.shape[0] != p or theta.shape[0] != p or tau.shape[0] != n
            or e.shape[0] != n or W.shape[0] != n + 2 or W.shape[1] != p):
        raise ModelError("RLS: Y (n, p) or tau (n,) do not match the sizes of the estimator's state")
    if not finite_sample(Y, tau):
        return STEP_NON_FINITE
    for k in range(n):
        s = 0.0
        for j in range(p):
            s += Y[k, j] * theta[j]
        e[k] = tau[k] - s
    sig = counters[0] / settings[0]
    g = math.sqrt(sig)
    w = W[:n]  # the weighted rows sqrt(sigma) Y, eliminated column by column
    sv = W[n]  # the reflection's row products
    wt = W[n + 1]  # the weighted right-hand side (first n entries)
    for k in range(n):
        for j in range(p):
            w[k, j] = g * Y[k, j]
        wt[k] = g * tau[k]
    v = np.empty(n)
    for j in range(p):
        sq = 0.0
        for k in range(n):
            sq += w[k, j] * w[k, j]
        if sq == 0.0:
            continue
        a = R[j, j]
        beta = -math.copysign(math.sqrt(a * a + sq), a)
        d = a - beta
        th = (beta - a) / beta  # H = I - th u u^T, u = [1, w[:, j] / d]
        for k in range(n):
            v[k] = w[k, j] / d
        m = p - j - 1
        c = j + 1
        for t in range(m):
            sv[t] = R[j, c + t]
        k = 0  # sv += w[:, c:]^T v, rows four (then two, one) at a time
        while k + 4 <= n:
            v0, v1, v2, v3 = v[k], v[k + 1], v[k + 2], v[k + 3]
            for t in range(m):
                sv[t] += v0 * w[k, c + t] + v1 * w[k + 1, c + t] + v2 * w[k + 2, c + t] + v3 * w[k + 3, c + t]
            k += 4
        if k + 2 <= n:
            v0, v1 = v[k], v[k + 1]
            for t in range(m):
                sv[t] += v0 * w[k, c + t] + v1 * w[k + 1, c + t]
            k += 2
        if k < n:
            v0 = v[k]
            for t in range(m):
                sv[t] += v0 * w[k, c + t]
        for t in range(m):
            sv[t] *= th
            R[j, c + t] -= sv[t]
        for k in range(n):
            vk = v[k]
            if vk != 0.0:
                for t in range(m):
                    w[k, c + t] -= vk * sv[t]
            w[k, j] = 0.0
        s = z[j]
        for k in range(n):
            s += v[k] * wt[k]
        z[j] -= th * s
        for k in range(n):
            wt[k] -= th * v[k] * s
        R[j, j] = beta
    if sig > _FOLD:
        f = 1.0 / math.sqrt(sig)
        for i in range(p):
            z[i] *= f
            for t in range(p - i):
                R[i, i + t] *= f
        sig = 1.0
    counters[0] = sig
    for i in range(p - 1, -1, -1):  # theta = R^-1 z, four partial sums per row
        s0 = s1 = s2 = s3 = 0.0
        m = p - i - 1
        t = 0
        while t + 4 <= m:
            c = i + 1 + t
            s0 += R[i, c] * theta[c]
            s1 += R[i, c + 1] * theta[c + 1]
            s2 += R[i, c + 2] * theta[c + 2]
            s3 += R[i, c + 3] * theta[c + 3]
            t += 4
        while t < m:
            c = i + 1 + t
            s0 += R[i, c] * theta[c]
            t += 1
        theta[i] = (z[i] - ((s0 + s1) + (s2 + s3))) / R[i, i]
    counters[2] += 1
    counters[3] += 1
    return STEP_UPDATED


@njit
def sqrt_info_fit(R, z, theta, Y, tau, settings, counters, err, flags, W):
    """:func:`sqrt_info_step` over a log: Y (N, n, p), tau (N, n); err (N, n) a-priori errors, flags (N,) True.
    Returns (code, k) as :func:`rls_fit`."""
    for k in range(Y.shape[0]):
        code = sqrt_info_step(R, z, theta, Y[k], tau[k], settings, counters, err[k], W)
        if code < 0:
            return code, k
        flags[k] = True
    return STEP_UPDATED, Y.shape[0]
