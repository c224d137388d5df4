"""Benchmark: physical identification of 10^5 samples of a 7-DoF arm (Panda), against a plain Pinocchio loop.

Timed (wall clock, best of --repeats):

- mfid: `PhysicalRegressor.joint_normal_equations` (the Pinocchio joint-torque regressor plus friction
  columns, chunked, accumulated into per-joint normal equations), the base projection
  (`base_parameters`, 500 random states) and the fits from the normal equations: OLS, WLS, and the
  physically consistent LMI fit (its cost does not grow with the samples);
- the reference, measured in the same run: a plain Python loop calling `pin.computeJointTorqueRegressor`
  once per sample (the bare regressor evaluation that any Pinocchio-based identification pays,
  without friction columns, storage or any fit).

The ratio mfid / reference says what the whole pipeline costs on top of the bare Pinocchio calls.
Data: random states (q uniform in the limits, qd and qdd uniform in +-pi), torques from the URDF
(with its damping) plus Gaussian noise of 0.1 N m.  BLAS is limited to one thread (shared 2-core
machine; see _common.blas_threads).

Run:  python validation/benchmark_identification.py [--quick] [--samples N] [--repeats R]
      (with --write: rewrites validation/results/benchmark_identification.md; --quick: 10^4 samples, *_quick.md)
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np
import pinocchio as pin

from mfid.estimators import OrdinaryLeastSquares, PhysicallyConsistentLeastSquares, WeightedLeastSquares
from mfid.regressors import PhysicalRegressor, base_parameters
from mfid.regressors.friction import DEFAULT_FRICTION
from mfid.robots import load_robot

from _common import parse_args, add_output_arguments, blas_threads, markdown_table, output_name, write_result

NOISE_TAU = 0.1  # N m
try:  # does the library limit BLAS threads around its hot loops itself?
    import mfid._blas  # noqa: F401

    _LIBRARY_LIMITS_BLAS = True
except ImportError:  # pragma: no cover - older mfid
    _LIBRARY_LIMITS_BLAS = False


def reference_loop(robot, q, qd, qdd) -> float:
    """Seconds for one pin.computeJointTorqueRegressor call per sample (plain Python loop)."""
    model, data = robot.model, robot.data
    compute = pin.computeJointTorqueRegressor
    t0 = time.perf_counter()
    for k in range(q.shape[0]):
        compute(model, data, q[k], qd[k], qdd[k])
    return time.perf_counter() - t0


def mfid_pipeline(reg, q, qd, qdd, tau) -> dict:
    """Seconds per stage of the mfid pipeline, and the fitted estimators."""
    out = {}
    t0 = time.perf_counter()
    eqs = reg.joint_normal_equations(q, qd, qdd, tau)
    out["regressor + normal equations"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    base = base_parameters(reg, n_states=500, seed=0)
    out["base parameters (500 random states)"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    ols = OrdinaryLeastSquares().fit(eqs, base)
    out["OLS fit"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    wls = WeightedLeastSquares().fit(eqs, base)
    out["WLS fit"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    phys = PhysicallyConsistentLeastSquares(reg.n_links, nonnegative=reg.nonnegative_indices).fit(eqs, base)
    out["physically consistent fit (LMI)"] = time.perf_counter() - t0
    return {"times": out, "base": base, "ols": ols, "wls": wls, "physical": phys}


def main(argv=None) -> str:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=100_000, help="samples (default 10^5)")
    parser.add_argument("--repeats", type=int, default=2, help="timing repeats, best kept (default 2)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-threaded", action="store_true",
                        help="skip the extra run of the normal equations with OpenBLAS's default thread count")
    add_output_arguments(parser)
    args = parse_args(parser, argv)
    name = output_name("benchmark_identification", args.quick)
    N = 10_000 if args.quick else args.samples
    repeats = 1 if args.quick else max(1, args.repeats)
    robot = load_robot("panda")
    reg = PhysicalRegressor(robot, friction=DEFAULT_FRICTION)
    rng = np.random.default_rng(args.seed)
    q, qd, qdd = robot.random_states(N, rng)
    tau = robot.inverse_dynamics(q, qd, qdd) + NOISE_TAU * rng.standard_normal((N, robot.n))
    ref_times, runs = [], []
    with blas_threads(1):
        for r in range(repeats):
            ref_times.append(reference_loop(robot, q, qd, qdd))
            print(f"[repeat {r + 1}/{repeats}] reference loop over pin.computeJointTorqueRegressor: "
                  f"{ref_times[-1]:.2f} s", flush=True)
            runs.append(mfid_pipeline(reg, q, qd, qdd, tau))
            print(f"[repeat {r + 1}/{repeats}] mfid: " + ", ".join(f"{k} {v:.2f} s" for k, v in runs[-1]["times"].items()),
                  flush=True)
    threaded = None
    if not args.quick and not args.no_threaded:
        # the same normal equations outside this script's blas_threads(1): the library's own BLAS policy
        # (since mfid._blas it limits BLAS to one thread itself; before, threaded OpenBLAS ran here)
        t0 = time.perf_counter()
        reg.joint_normal_equations(q, qd, qdd, tau)
        threaded = time.perf_counter() - t0
        print(f"mfid regressor + normal equations, without the script's BLAS limit: {threaded:.2f} s", flush=True)
    stages = list(runs[0]["times"])
    best = {k: min(run["times"][k] for run in runs) for k in stages}
    ref = min(ref_times)
    build_fit = best["regressor + normal equations"] + best["base parameters (500 random states)"] + best["WLS fit"]
    build_ols = best["regressor + normal equations"] + best["OLS fit"]
    total = sum(best.values())
    last = runs[-1]
    truth = last["base"].to_base(reg.true_parameters())
    err = {k: float(np.linalg.norm(last[k].base_parameters_ - truth) / np.linalg.norm(truth))
           for k in ("ols", "wls", "physical")}
    rows = [["reference: plain loop of pin.computeJointTorqueRegressor", ref, 1e6 * ref / N, 1.0]]
    rows += [[f"mfid: {k}", v, 1e6 * v / N, v / ref] for k, v in best.items()]
    rows += [["mfid: regressor + normal equations + OLS", build_ols, 1e6 * build_ols / N, build_ols / ref],
             ["mfid: regressor + normal equations + base parameters + WLS", build_fit, 1e6 * build_fit / N,
              build_fit / ref],
             ["mfid: everything above, including the LMI fit", total, 1e6 * total / N, total / ref]]
    if threaded is not None:
        rows.append(["mfid: regressor + normal equations, without the script's BLAS limit (library default)",
                     threaded, 1e6 * threaded / N, threaded / ref])
    header = ["stage", "time [s]", "per sample [us]", "ratio to the reference loop"]
    text = "\n".join([
        "# Benchmark: identification of a 7-DoF arm (Panda) from 10^5 samples" if not args.quick else
        "# Benchmark (QUICK: 10^4 samples): identification of a 7-DoF arm (Panda)",
        "",
        f"{N} random states of the Panda (7 joints; regressor with viscous, Coulomb and offset friction: p = {reg.p}, "
        f"{last['base'].rank} base parameters), torques from the URDF plus {NOISE_TAU:g} N m noise. Wall-clock time, "
        f"best of {repeats} interleaved repeat(s), BLAS on one thread; Python {platform.python_version()}, "
        f"Pinocchio {pin.__version__}, {platform.machine()}. Machine shared with other jobs: absolute times vary, the "
        "ratio to the reference measured in the same run is the figure to read.",
        "",
        markdown_table(header, rows),
        "",
        f"Reference loop times of the repeats: {', '.join(f'{t:.2f} s' for t in ref_times)}. "
        f"Regressor build plus WLS fit: {build_fit:.2f} s = {build_fit / ref:.2f}x the bare Pinocchio loop "
        f"({N / build_fit:,.0f} samples/s).",
        "",
        "Where the time above the bare loop goes: the regressor's per-sample Python loop also converts q to a "
        "Pinocchio configuration and copies each 7 x 70 block into the friction-augmented (N, 7, p) chunk; then "
        "each chunk is transposed and seven per-joint Gram matrices (p x p) are accumulated. The first physically consistent fit of a process also pays cvxpy's import and "
        "problem compilation (about 2 s); the best-of-repeats time is the steady state."
        + ("" if threaded is None else
           f" Called without this script's one-thread limit, the normal equations took {threaded:.1f} s, "
           f"{threaded / best['regressor + normal equations']:.1f}x the limited time"
           + (": the library limits BLAS to one thread itself (mfid._blas, threadpoolctl). Before it did, "
              "threaded OpenBLAS made them about 9x slower on this shared 2-core machine (19.1 s against 2.1 s "
              "for these 10^5 samples): many small per-chunk products." if _LIBRARY_LIMITS_BLAS else
              " (threaded OpenBLAS on many small per-chunk products).")),
        "",
        "Sanity of the fits (relative base-parameter error against the URDF): "
        + ", ".join(f"{k.upper() if k != 'physical' else 'physical'} {v:.2e}" for k, v in err.items()) + ".",
        "",
        f"Reproduce: `python validation/benchmark_identification.py{' --quick' if args.quick else ''}`.",
    ])
    print(f"wrote {write_result(name, text, args.out)}")
    return text


if __name__ == "__main__":
    print(main())
