"""RLS speed on the shared real Panda log: the library's compiled RLS beside two references, one run.

The regressor is the one identification uses for ``mfid identify --method rls`` (7 joints,
:class:`mfid.regressors.DynamicsInformedRegressor` with the linear basis, D kept, K dropped: p = 308),
built from q, qd of ``panda_gaz2019_exciting.csv.gz`` and qdd from central differences of qd after the
10 Hz zero-phase low-pass.  Printed side by side, single-threaded BLAS (threadpoolctl), CPU time of
this thread (robust against other processes on a shared machine), median over interleaved repeats:

* ``RecursiveLeastSquares.partial_fit`` (lam = 1, the identify default; and lam = 0.98 with each floor
  policy: ``floor_every="auto"`` and ``floor_every=None``, where the floor acts on every step once
  reached),
* a plain numpy implementation of the paper's pseudocode (Kalman form, written below),
* one ``dgemm`` of the same flop count as a rank-n covariance update, ``2 n p^2``
  ((p, n) x (n, p), accumulated into a (p, p) matrix),

and the largest relative differences of theta and P from the numpy reference (theta: max |d theta_i|
/ max |theta_ref,i|; P: max |d P_ij| / max |P_ref,ij|).  Targets (issue 15): <= 0.3x the numpy
pseudocode, within 3x of the dgemm, estimates equal to 1e-10.

Run: ``python3 validation/bench_rls.py [--quick] [--write] [--data-dir DIR]``; ``--write`` rewrites
``validation/results/bench_rls.md``.  The data folder defaults to ``$MFID_DATA_DIR`` or
``../shared/data`` beside the repository.
"""

from __future__ import annotations

import os
import platform
import statistics
import time
from pathlib import Path

import numpy as np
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
        "RecursiveLeastSquares, lam = 1": dict(lam=1.0),
        'RecursiveLeastSquares, lam = 0.98, floor_every="auto"': dict(lam=0.98, floor_every="auto"),
        "RecursiveLeastSquares, lam = 0.98, floor_every=None": dict(lam=0.98, floor_every=None),
    }
    times = {k: [] for k in (*variants, "numpy pseudocode (Kalman form), lam = 1", "dgemm 2 n p^2")}
    est = {}
    with threadpool_limits(limits=1, user_api="blas"):
        for _ in range(repeats):
            for name, kw in variants.items():
                sec, r = _cpu(lambda: RecursiveLeastSquares(kw["lam"], alpha=ALPHA,
                                                            floor_every=kw.get("floor_every")).fit(Y, tau))
                times[name].append(sec / N)
                est[name] = r
            sec, ref = _cpu(lambda: numpy_pseudocode(Y, tau))
            times["numpy pseudocode (Kalman form), lam = 1"].append(sec / N)
            sec, _ = _cpu(lambda: [dgemm(1.0, A, B, beta=1.0, c=C, overwrite_c=1) for _ in range(N)])
            times["dgemm 2 n p^2"].append(sec / N)
    med = {k: statistics.median(v) for k, v in times.items()}
    t_np, t_gemm = med["numpy pseudocode (Kalman form), lam = 1"], med["dgemm 2 n p^2"]
    ours = est["RecursiveLeastSquares, lam = 1"]
    theta_np, P_np = ref
    theta_qr, P_qr = exponentially_weighted_lstsq(Y, tau, 1.0, P0=ALPHA * np.eye(p))  # the exact minimiser
    H = np.einsum("kij,kil->jl", Y, Y) + np.eye(p) / ALPHA  # weighted information matrix (lam = 1)
    pairs = {"library vs numpy pseudocode": (ours.theta_, ours.P_, theta_np, P_np),
             "library vs QR minimiser": (ours.theta_, ours.P_, theta_qr, P_qr),
             "numpy pseudocode vs QR minimiser": (theta_np, P_np, theta_qr, P_qr)}
    acc_rows, diffs = [], {}
    for name, (th, P, th_ref, P_ref) in pairs.items():
        d = th - th_ref
        diffs[name] = (float(np.max(np.abs(d)) / np.max(np.abs(th_ref))),
                       float(np.max(np.abs(P - P_ref)) / np.max(np.abs(P_ref))),
                       float(np.sqrt(d @ H @ d / (th_ref @ H @ th_ref))))
        acc_rows.append(f"| {name} | {diffs[name][0]:.1e} | {diffs[name][1]:.1e} | {diffs[name][2]:.1e} |")
    d_theta, d_P, d_H = diffs["library vs numpy pseudocode"]
    P = ours.P_
    spd = bool(np.array_equal(P, P.T) and np.linalg.eigvalsh(P)[0] > 0)
    rows = [f"| {k} | {1e6 * v:.1f} | {v / t_np:.3f} | {v / t_gemm:.2f} |" for k, v in med.items()]
    t_lib = med["RecursiveLeastSquares, lam = 1"]
    speed_ok = t_lib <= 0.3 * t_np and t_lib <= 3 * t_gemm
    verdict = (f"lam = 1: {t_lib / t_np:.3f}x the numpy pseudocode (target <= 0.3), {t_lib / t_gemm:.2f}x the "
               f"dgemm (target <= 3): {'met' if speed_ok else 'NOT met'}")
    lines = [
        "# RLS speed on the real Panda log",
        "",
        f"`python3 validation/bench_rls.py{' --quick' if quick else ''}`: {N} samples of `{LOG}`, n = {n}, "
        f"p = {p} (linear basis, identification's regressor; {100 * nnz:.0f} % of Y non-zero), one BLAS thread, "
        f"CPU time of the thread per sample, median of {repeats} interleaved repeats.  "
        f"{platform.machine()}, {os.cpu_count()} cores, numpy {np.__version__}.",
        "",
        "| implementation | us / sample | / numpy pseudocode | / dgemm |",
        "|---|---|---|---|",
        *rows,
        "",
        f"dgemm: one ({p}, {n}) x ({n}, {p}) product accumulated into ({p}, {p}), {flops / 1e6:.2f} Mflop "
        f"= 2 n p^2, the flops of one dense rank-n covariance update.",
        "",
        f"Speed: {verdict}.",
        "",
        f"Estimates after {N} samples (lam = 1, P0 = {ALPHA:g} I), max relative differences: theta "
        "max|d theta_i| / max|theta_i|, P max|d P_ij| / max|P_ij|, and theta in the information norm "
        "sqrt(d^T H d / theta^T H theta), H the weighted information matrix (the directions the data determine):",
        "",
        "| pair | theta | P | theta, H-norm |",
        "|---|---|---|---|",
        *acc_rows,
        "",
        f"Against the numpy pseudocode: theta {d_theta:.1e}, P {d_P:.1e}, H-norm {d_H:.1e} (target <= {TOL:g}: "
        f"{'met' if max(d_theta, d_P) <= TOL else 'NOT met'}).  The condition number of P is "
        f"{np.linalg.cond(P_qr):.1e}: the numpy pseudocode and the exact QR minimiser differ by as much as the "
        f"library and either of them, so differences of this size are the rounding floor of the problem, not of "
        f"one implementation.  Library P exactly symmetric and positive definite: {spd}.",
    ]
    return "\n".join(lines) + "\n"


def main(argv=None) -> str:
    return bench_main(argv, __doc__, "bench_rls", run, needs=LOG)


if __name__ == "__main__":
    main()
