"""RLS speed on the shared real Panda log: the library's compiled RLS beside two references, one run.

The regressor is the one identification uses for ``mfid identify --method rls`` (7 joints,
:class:`mfid.regressors.DynamicsInformedRegressor` with the linear basis, D kept, K dropped: p = 308),
built from q, qd of ``panda_gaz2019_exciting.csv.gz`` and qdd from central differences of qd after the
10 Hz zero-phase low-pass.  Printed side by side, single-threaded BLAS (threadpoolctl), CPU time of
this thread (robust against other processes on a shared machine), median over interleaved repeats:

* ``RecursiveLeastSquares.partial_fit`` (lam = 1, the identify default, in square-root information form:
  four Householder reflections per pass over R, theta = R^-1 z solved once at the end, each a-priori error
  taken from the update itself; and lam = 0.98 with each floor policy: ``floor_every="spread"``, ``"auto"``
  and ``None``, where the floor acts on every step once reached),
* ``RecursiveLeastSquares.update`` called per sample from Python (lam = 1, square-root form: theta solved
  every sample),
* a plain numpy implementation of the paper's pseudocode (Kalman form, written below),
* one ``dgemm`` of the same flop count as a rank-n covariance update, ``2 n p^2``
  ((p, n) x (n, p), accumulated into a (p, p) matrix),

and the accuracy of the estimates against the exact answer, and of the a-priori errors ``partial_fit`` takes
from the update against ``tau_k - Y_k theta_(k-1)`` with the per-sample estimates of ``update``.  At lam = 1 from ``P0 = alpha I`` the RLS estimate
is, by definition, the minimiser of ``||b - A theta||`` with A the stacked regressor rows above the prior rows
``I / sqrt(alpha)`` (:func:`mfid.estimators.exponentially_weighted_lstsq`).  Two implementations in double
precision can differ from each other by their rounding alone, so the reference is that minimiser computed
beyond double precision: the QR solution refined with residuals ``A^T (b - A theta)`` summed in
``numpy.longdouble`` (iterative refinement; it converges to the long-double solution, here to about 5e-15).
Each estimate's error is printed beside the forward-error bound of a backward-stable least-squares solver,
``eps (kappa + kappa^2 rho)`` (kappa = cond(A) = sqrt(cond(P)), rho = ||r|| / (||A|| ||theta||), Higham,
*Accuracy and Stability*, thm. 20.1), and beside ``cond(P) eps``, the bound of the Kalman-form covariance
update.  Targets (issue 15): <= 0.3x the numpy pseudocode, within 3x of the dgemm, estimates equal to 1e-10.

Run: ``python3 validation/bench_rls.py [--quick] [--write] [--data-dir DIR]``; ``--write`` rewrites
``validation/results/bench_rls.md``.  The data folder defaults to ``$MFID_DATA_DIR`` or
``../shared/data`` beside the repository.
"""

from __future__ import annotations

import math
import os
import platform
import statistics
import time
from pathlib import Path

import numpy as np
from scipy.linalg import solve_triangular
from scipy.linalg.blas import dgemm
from threadpoolctl import threadpool_limits

import mfid
from mfid.estimators import RecursiveLeastSquares, exponentially_weighted_lstsq
from mfid.regressors import DynamicsInformedRegressor
from mfid.signals import accelerations

from _bench import bench_main  # noqa: E402  (validation/ helper, the script's folder)

LOG = "panda_gaz2019_exciting.csv.gz"
QDD_CUTOFF_HZ = 10.0  # identification's qdd low-pass
ALPHA = 1e4  # P0 = alpha I, the library default
TOL = 1e-10  # agreement asked for by the issue


def panda_problem(folder: Path, samples: int):
    """(Y (N, 7, p), tau (N, 7)) of the first `samples` rows of the Panda log."""
    ds = mfid.read_dataset(folder / LOG)
    qdd, _ = accelerations(ds.qd, ds.t, QDD_CUTOFF_HZ)
    reg = DynamicsInformedRegressor(ds.n, "linear")
    sl = slice(0, samples)
    return reg.regressor(ds.q[sl], ds.qd[sl], qdd[sl]), np.ascontiguousarray(ds.tau[sl]), reg


def numpy_pseudocode(Y, tau, lam=1.0, alpha=ALPHA, symmetrize=True):
    """The paper's RLS in Kalman form: S = lam I + Y P Y^T, K = P Y^T S^-1, theta += K (tau - Y theta),
    P = (P - K Y P) / lam, then (symmetrize) P = (P + P^T) / 2, the remedy design.md asks for: without it
    the literal recursion loses positive definiteness on this log and diverges (theta overflows)."""
    N, n, p = Y.shape
    P = alpha * np.eye(p)
    theta = np.zeros(p)
    lamI = lam * np.eye(n)
    for k in range(N):
        Yk = Y[k]
        PYt = P @ Yk.T
        S = lamI + Yk @ PYt
        K = np.linalg.solve(S, PYt.T).T
        theta = theta + K @ (tau[k] - Yk @ theta)
        P = (P - K @ PYt.T) / lam
        if symmetrize:
            P = 0.5 * (P + P.T)
    return theta, P


def exact_minimiser(Y, tau, alpha=ALPHA, iterations=3):
    """The lam = 1 RLS target, argmin ||tau - Y theta||^2 + ||theta||^2 / alpha, beyond double precision.

    QR of A = [Y rows; I / sqrt(alpha)] (b = [tau; 0]), then ``iterations`` refinement steps theta += R^-1 R^-T
    A^T (b - A theta) with the residual and A^T r summed in numpy.longdouble (theta kept in long double).
    Returns (theta (p,), H = A^T A (p, p), kappa = cond(A), rho = ||r|| / (||A|| ||theta||), last step size
    max |d theta| / max |theta|)."""
    N, n, p = Y.shape
    A = np.concatenate([Y.reshape(N * n, p), np.eye(p) / math.sqrt(alpha)])
    b = np.concatenate([tau.reshape(N * n), np.zeros(p)])
    Q, R = np.linalg.qr(A)
    x = solve_triangular(R, Q.T @ b)
    A_l, b_l, x_l = A.astype(np.longdouble), b.astype(np.longdouble), x.astype(np.longdouble)
    step = math.inf
    for _ in range(iterations):
        g = (A_l.T @ (b_l - A_l @ x_l)).astype(float)
        dx = solve_triangular(R, solve_triangular(R, g, trans="T"))
        x_l = x_l + dx.astype(np.longdouble)
        step = float(np.abs(dx).max() / np.abs(x).max())
    theta = x_l.astype(float)
    H = A.T @ A
    ev = np.linalg.eigvalsh(H)
    kappa = math.sqrt(ev[-1] / ev[0])
    rho = float(np.linalg.norm(b - A @ theta) / (math.sqrt(ev[-1]) * np.linalg.norm(theta)))
    return theta, H, kappa, rho, step


def online(Y, tau):
    """RecursiveLeastSquares (lam = 1, square-root form) fed one sample at a time through ``update``."""
    rls = RecursiveLeastSquares(1.0, alpha=ALPHA)
    for Yk, tk in zip(Y, tau):
        rls.update(Yk, tk)
    return rls


def apriori_gap(Y, tau, err):
    """max over samples and outputs of |err_k - (tau_k - Y_k theta_(k-1))| / (|Y_k| |theta_(k-1)| + |tau_k|),
    theta_(k-1) the estimate of ``update`` before sample k (theta_(-1) = 0, the prior mean)."""
    rls = RecursiveLeastSquares(1.0, alpha=ALPHA)
    theta, gap = np.zeros(Y.shape[2]), 0.0
    for Yk, tk, ek in zip(Y, tau, err):
        scale = np.abs(Yk) @ np.abs(theta) + np.abs(tk)
        gap = max(gap, float(np.max(np.abs(ek - (tk - Yk @ theta)) / scale)))
        rls.update(Yk, tk)
        theta = rls.theta_
    return gap


def _cpu(fn):
    a = time.thread_time()
    out = fn()
    return time.thread_time() - a, out


def run(quick: bool, folder: Path) -> str:
    N = 300 if quick else 2000
    repeats = 2 if quick else 3
    Y, tau, reg = panda_problem(folder, N)
    _, n, p = Y.shape
    nnz = float(np.mean(Y != 0))
    flops = 2 * n * p * p
    A, B = np.asfortranarray(np.random.default_rng(0).random((p, n))), np.asfortranarray(
        np.random.default_rng(1).random((n, p)))
    C = np.asfortranarray(np.zeros((p, p)))
    RecursiveLeastSquares().fit(Y[:3], tau[:3])  # compile / load the cached kernels outside the timing
    variants = {
        "RecursiveLeastSquares, lam = 1 (square-root form, the default)": dict(lam=1.0),
        'RecursiveLeastSquares, lam = 1, form="kalman"': dict(lam=1.0, form="kalman"),
        'RecursiveLeastSquares, lam = 0.98, floor_every="spread"': dict(lam=0.98, floor_every="spread"),
        'RecursiveLeastSquares, lam = 0.98, floor_every="auto"': dict(lam=0.98, floor_every="auto"),
        "RecursiveLeastSquares, lam = 0.98, floor_every=None": dict(lam=0.98, floor_every=None),
    }
    ONLINE = "RecursiveLeastSquares.update per sample, lam = 1 (square-root form, theta every sample)"
    times = {k: [] for k in (*variants, ONLINE, "numpy pseudocode (Kalman form), lam = 1", "dgemm 2 n p^2")}
    est, loads = {}, []
    with threadpool_limits(limits=1, user_api="blas"):
        for _ in range(repeats):
            loads.append(os.getloadavg()[0])
            for name, kw in variants.items():
                sec, r = _cpu(lambda: RecursiveLeastSquares(kw["lam"], alpha=ALPHA, floor_every=kw.get("floor_every"),
                                                            form=kw.get("form", "auto")).fit(Y, tau))
                times[name].append(sec / N)
                est[name] = r
            sec, _ = _cpu(lambda: online(Y, tau))
            times[ONLINE].append(sec / N)
            sec, ref = _cpu(lambda: numpy_pseudocode(Y, tau))
            times["numpy pseudocode (Kalman form), lam = 1"].append(sec / N)
            sec, _ = _cpu(lambda: [dgemm(1.0, A, B, beta=1.0, c=C, overwrite_c=1) for _ in range(N)])
            times["dgemm 2 n p^2"].append(sec / N)
    med = {k: statistics.median(v) for k, v in times.items()}
    t_np, t_gemm = med["numpy pseudocode (Kalman form), lam = 1"], med["dgemm 2 n p^2"]
    ours = est["RecursiveLeastSquares, lam = 1 (square-root form, the default)"]
    gap = apriori_gap(Y, tau, ours.apriori_error_)
    kalman = est['RecursiveLeastSquares, lam = 1, form="kalman"']
    theta_np, P_np = ref
    theta_qr, P_qr = exponentially_weighted_lstsq(Y, tau, 1.0, P0=ALPHA * np.eye(p))  # QR in double precision
    theta_x, H, kappa, rho, step = exact_minimiser(Y, tau)
    eps = float(np.finfo(float).eps)
    bound_stable = eps * (kappa + kappa**2 * rho)
    bound_kalman = eps * kappa**2
    cases = {"RecursiveLeastSquares (square-root form, the lam = 1 default)": ours.theta_,
             "RecursiveLeastSquares, form=\"kalman\" (compiled)": kalman.theta_,
             "numpy pseudocode (Kalman form)": theta_np,
             "QR minimiser in double (exponentially_weighted_lstsq)": theta_qr}
    acc_rows, errs = [], {}
    for name, th in cases.items():
        d = th - theta_x
        errs[name] = (float(np.abs(d).max() / np.abs(theta_x).max()),
                      float(np.sqrt(d @ H @ d / (theta_x @ H @ theta_x))))
        acc_rows.append(f"| {name} | {errs[name][0]:.1e} | {errs[name][1]:.1e} | {errs[name][0] / bound_stable:.2g} | "
                        f"{errs[name][0] / bound_kalman:.1e} |")
    d_lib = errs["RecursiveLeastSquares (square-root form, the lam = 1 default)"][0]
    d_kal = errs["RecursiveLeastSquares, form=\"kalman\" (compiled)"][0]
    d_np = errs["numpy pseudocode (Kalman form)"][0]
    d_qr = errs["QR minimiser in double (exponentially_weighted_lstsq)"][0]
    d_P = float(np.max(np.abs(ours.P_ - P_qr)) / np.max(np.abs(P_qr)))
    P = ours.P_
    spd = bool(np.array_equal(P, P.T) and np.linalg.eigvalsh(P)[0] > 0)
    rows = [f"| {k} | {1e6 * v:.1f} | {v / t_np:.3f} | {v / t_gemm:.2f} |" for k, v in med.items()]
    t_lib = med["RecursiveLeastSquares, lam = 1 (square-root form, the default)"]
    speed_ok = t_lib <= 0.3 * t_np and t_lib <= 3 * t_gemm
    verdict = (f"lam = 1: {t_lib / t_np:.3f}x the numpy pseudocode (target <= 0.3), {t_lib / t_gemm:.2f}x the "
               f"dgemm (target <= 3): {'met' if speed_ok else 'NOT met'}")
    lines = [
        "# RLS speed on the real Panda log",
        "",
        f"`python3 validation/bench_rls.py{' --quick' if quick else ''}`: {N} samples of `{LOG}`, n = {n}, "
        f"p = {p} (linear basis, identification's regressor; {100 * nnz:.0f} % of Y non-zero), one BLAS thread, "
        f"CPU time of the thread per sample, median of {repeats} interleaved repeats (load average, 1 min, before each: "
        f"{', '.join(f'{x:.1f}' for x in loads)}).  "
        f"{platform.machine()}, {os.cpu_count()} cores, numpy {np.__version__}.",
        "",
        "| implementation | us / sample | / numpy pseudocode | / dgemm |",
        "|---|---|---|---|",
        *rows,
        "",
        f"dgemm: one ({p}, {n}) x ({n}, {p}) product accumulated into ({p}, {p}), {flops / 1e6:.2f} Mflop "
        f"= 2 n p^2, the flops of one dense rank-n covariance update.",
        "",
        f"Speed (the default square-root form): {verdict}.",
        "",
        f"Estimates after {N} samples (lam = 1, P0 = {ALPHA:g} I) against the exact minimiser (QR refined with "
        f"long-double residuals; last refinement step {step:.0e}): theta error max|d theta_i| / max|theta_i|, and in "
        "the information norm sqrt(d^T H d / theta^T H theta) (the torque predictions over the log and prior, H = A^T A), "
        f"each divided by the backward-stable bound eps (kappa + kappa^2 rho) = {bound_stable:.1e} (kappa = {kappa:.3g}, "
        f"rho = {rho:.1e}) and by cond(P) eps = {bound_kalman:.1e}:",
        "",
        "| estimate | theta error | H-norm error | / stable bound | / cond(P) eps |",
        "|---|---|---|---|---|",
        *acc_rows,
        "",
        f"Accuracy: the library's estimate (square-root information form) is {d_lib:.1e} from the exact minimiser "
        f"(target <= {TOL:g}: {'met' if d_lib <= TOL else 'NOT met'}; {d_lib / bound_stable:.2g}x the backward-stable "
        f"bound), like the batch QR minimiser ({d_qr:.1e}).  The Kalman-form covariance update, compiled ({d_kal:.1e}) "
        f"or as the numpy pseudocode ({d_np:.1e}), is not backward stable: {d_kal / bound_stable:.0f}x the stable bound "
        f"(within its own bound cond(P) eps, {d_kal / bound_kalman:.0e}x).  The library's P equals the QR minimiser's "
        f"to {d_P:.1e} (max |d P_ij| / max |P_ij|); exactly symmetric and positive definite: {spd}.",
        "",
        f"A-priori errors: partial_fit takes each from the update (theta is solved once, after the log); they equal "
        f"tau_k - Y_k theta_(k-1), with theta_(k-1) from update() per sample, to {gap:.1e} of |Y_k| |theta_(k-1)| + "
        "|tau_k| (the rounding of that residual) at worst over the log.",
    ]
    return "\n".join(lines) + "\n"


def main(argv=None) -> str:
    return bench_main(argv, __doc__, "bench_rls", run, needs=LOG)


if __name__ == "__main__":
    main()
