"""Monte Carlo check of the weighted least-squares estimator against the Cramér-Rao bound (UR5).

Fixed random states of the UR5 (q uniform in the limits, qd, qdd uniform in +-pi), the physical
regressor with viscous, Coulomb and offset friction restricted to its base parameters, and
noise-free torques from the URDF's true parameters.  Every trial adds Gaussian torque noise whose
standard deviation differs tenfold between joints (1.0 N m on the shoulder joints, 0.1 N m on the
wrist) and fits the base parameters with

- OLS (one pooled noise level: inefficient under heteroscedastic noise),
- WLS (Gautier: per-joint noise estimated from the OLS residuals, then weighted), the estimator
  under test, target efficiency >= 0.9,
- WLS with the true noise levels (the efficient estimator: shows the Monte Carlo noise floor).

Efficiency of parameter i = CRB_ii / empirical MSE_i, with CRB = (sum_j A_j / sigma_j^2)^-1 at the
true noise levels; the table gives its median and minimum over the base parameters, the trace ratio
tr(CRB) / sum_i MSE_i, and the mean NEES e^T CRB^-1 e / r (1 for an efficient unbiased estimator).
With T trials an empirical variance has a relative standard error of sqrt(2 / T), so the minimum over
r parameters sits below the median even for an efficient estimator (see the oracle row).

Run:  python validation/monte_carlo_crb.py [--quick] [--states N] [--trials T]
      (with --write: rewrites validation/results/monte_carlo_crb.md and monte_carlo_crb.png; --quick: *_quick.*)
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from mfid.estimators import OrdinaryLeastSquares, WeightedLeastSquares, monte_carlo_efficiency
from mfid.regressors import PhysicalRegressor, base_parameters
from mfid.regressors.friction import DEFAULT_FRICTION
from mfid.robots import load_robot

from _common import parse_args, add_output_arguments, blas_threads, figure_path, markdown_table, output_name, write_result

#: per-joint torque noise std [N m]: tenfold between the shoulder/elbow and the wrist
SIGMA = np.array([1.0, 1.0, 1.0, 0.1, 0.1, 0.1])
TARGET_EFFICIENCY = 0.9


def run(n_states: int, n_trials: int, seed: int = 0) -> dict:
    robot = load_robot("ur5")
    reg = PhysicalRegressor(robot, friction=DEFAULT_FRICTION)
    base = base_parameters(reg, n_states=500, seed=seed)
    q, qd, qdd = robot.random_states(n_states, np.random.default_rng(seed + 1))
    Y = reg.regressor(q, qd, qdd)
    pi = reg.true_parameters()
    tau = Y @ pi
    truth = base.to_base(pi)
    estimators = {"OLS": OrdinaryLeastSquares(), "WLS (noise from OLS residuals)": WeightedLeastSquares(),
                  "WLS, true noise levels (oracle)": WeightedLeastSquares(sigma=SIGMA)}
    t0 = time.perf_counter()
    res = monte_carlo_efficiency(Y, tau, SIGMA, truth, base=base, estimators=estimators, n_trials=n_trials,
                                 seed=seed + 2)
    return {"results": res, "rank": base.rank, "p": reg.p, "tau_rms": np.sqrt(np.mean(tau**2, axis=0)),
            "seconds": time.perf_counter() - t0, "truth": truth}


def _figure(results, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 3.8))
    order = np.argsort(results["WLS (noise from OLS residuals)"].efficiency)
    for label, r in results.items():
        ax.plot(np.arange(order.size), r.efficiency[order], marker="o", ms=3, lw=1, label=label)
    ax.axhline(TARGET_EFFICIENCY, color="k", ls="--", lw=0.8, label=f"target {TARGET_EFFICIENCY}")
    ax.set_yscale("log")
    ax.set_xlabel("base parameter (sorted by WLS efficiency)")
    ax.set_ylabel("CRB_ii / MSE_i")
    ax.set_title("UR5 Monte Carlo: efficiency per base parameter")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main(argv=None) -> str:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--states", type=int, default=500, help="random states (samples) per trial")
    parser.add_argument("--trials", type=int, default=1000, help="Monte Carlo trials")
    parser.add_argument("--seed", type=int, default=0)
    add_output_arguments(parser)  # --quick: 100 states x 40 trials; --out FOLDER
    args = parse_args(parser, argv)
    name = output_name("monte_carlo_crb", args.quick)
    n_states, n_trials = (100, 40) if args.quick else (args.states, args.trials)
    with blas_threads(1):
        out = run(n_states, n_trials, args.seed)
    res = out["results"]
    rows = []
    for label, r in res.items():
        rows.append([label, r.median_efficiency, r.min_efficiency, r.trace_ratio, r.mean_nees / out["rank"],
                     "yes" if r.median_efficiency >= TARGET_EFFICIENCY else "no"])
    header = ["estimator", "median efficiency", "min efficiency", "trace ratio tr(CRB)/sum MSE",
              "mean NEES / r", f"median >= {TARGET_EFFICIENCY}"]
    wls = res["WLS (noise from OLS residuals)"]
    oracle = res["WLS, true noise levels (oracle)"]
    floor = np.sqrt(2.0 / n_trials)
    verdict = (
        f"WLS: median efficiency {wls.median_efficiency:.3f}, trace ratio {wls.trace_ratio:.3f} "
        f"(target >= {TARGET_EFFICIENCY}: {'met' if min(wls.median_efficiency, wls.trace_ratio) >= TARGET_EFFICIENCY else 'NOT met'}); "
        f"OLS: median {res['OLS'].median_efficiency:.3f}, trace ratio {res['OLS'].trace_ratio:.3f}. "
        f"The minimum over the {out['rank']} parameters ({wls.min_efficiency:.3f} for WLS) is limited by the Monte Carlo "
        f"noise: each empirical variance has a relative standard error sqrt(2/T) = {floor:.3f} with T = {n_trials}, "
        f"and the efficient oracle's minimum is {oracle.min_efficiency:.3f}. The trace ratio is dominated by the few "
        "parameters with the largest variances; "
        f"the whitened mean NEES / r ({res['OLS'].mean_nees / out['rank']:.2f} for OLS, "
        f"{wls.mean_nees / out['rank']:.2f} for WLS) shows OLS's excess error over all directions."
    )
    _figure(res, figure_path(name, args.out))
    text = "\n".join([
        "# Monte Carlo: WLS and OLS base-parameter errors against the Cramér-Rao bound (UR5)",
        "",
        f"UR5, physical regressor with viscous, Coulomb and offset friction (p = {out['p']}, {out['rank']} base "
        f"parameters), {n_states} fixed random states (q uniform in the limits, qd and qdd uniform in +-pi), "
        f"{n_trials} trials of Gaussian torque noise with per-joint std {SIGMA.tolist()} N m (tenfold between "
        f"joints 1-3 and 4-6; noise-free torque RMS per joint {np.round(out['tau_rms'], 2).tolist()} N m). "
        "Efficiency = CRB_ii / MSE_i with the CRB at the true noise levels; NEES = e^T CRB^-1 e "
        f"(divided by r = {out['rank']}: about 1 for an efficient unbiased estimator).",
        "",
        markdown_table(header, rows),
        "",
        verdict,
        "",
        f"Monte Carlo time: {out['seconds']:.1f} s. Figure: `{name}.png` (efficiency per base parameter).",
        "",
        f"Reproduce: `python validation/monte_carlo_crb.py{' --quick' if args.quick else ''}`.",
    ])
    print(f"wrote {write_result(name, text, args.out)}")
    return text


if __name__ == "__main__":
    print(main())
