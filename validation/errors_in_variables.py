"""Errors-in-variables Monte Carlo: OLS, WLS, IDIM-IV and DIDIM on closed-loop logs with position noise.

A joint PID tracks one fixed Fourier excitation (``mfid collect``'s excite controller, gains from the URDF)
on the simulated arm; every run draws new measurement noise on q, qd (fed back by the controller) and tau.
The logs are fitted with the physical base regressor (viscous, Coulomb, offset friction), qdd from qd
through the zero-phase filter at QDD_CUTOFF_HZ for every estimator:

- OLS and WLS (:class:`mfid.estimators.OrdinaryLeastSquares`, :class:`~mfid.estimators.WeightedLeastSquares`),
  WLS on parallel-filtered, decimated rows (``decimate="auto"``, the toolkit's honest-covariance option), and
  WLS with qd and qdd derived from q alone (``derive="q"``, the position-only path: the noisy logged qd unused);
- IDIM-IV and DIDIM (:func:`mfid.identification.closed_loop.fit_closed_loop`: the log's experiment replayed
  on the current model, from the WLS estimate).

Per estimator over the runs: relative base-parameter error, bias (||mean error|| / ||beta||, and the median
over parameters of |mean error_i| / MC std_i), efficiency CRB_ii / MSE_i (median and minimum over the base
parameters, MSE about the truth, so bias counts), and covariance honesty: the median over parameters of
(mean predicted std_i) / (Monte Carlo std_i), for the IV and DIDIM with each covariance formula of
:data:`mfid.estimators.instrumental.COVARIANCE_KINDS`.

The reference bound: CRB = (sum_j W_j^T W_j / sigma_tau_j^2)^-1 with W at the *true* states of each run
(averaged over runs): the Cramer-Rao bound of the torque-noise model with exact states.  Position noise
only removes information, so this is a lower bound of the errors-in-variables bound; an efficiency near 1
means the position noise costs (almost) nothing.

The noisy logs are collected by :func:`mfid.streaming.collect_sweep` (one Parquet file per seed, written
atomically; ``--workers N`` runs them on N local processes), then read back and fitted.

Run: ``python3 validation/errors_in_variables.py [--quick] [--runs N] [--arm ur5] [--workers N] [--write]``
(``--write`` rewrites validation/results/errors_in_variables.md).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time

import numpy as np
from _common import add_output_arguments, blas_threads, footer, markdown_table, parse_args, publish

from mfid.control.excitation import FourierTrajectory
from mfid.estimators import OrdinaryLeastSquares, WeightedLeastSquares
from mfid.estimators.instrumental import COVARIANCE_KINDS, sandwich
from mfid.identification.closed_loop import fit_closed_loop
from mfid.identification.physical import physical_regressor_for
from mfid.regressors import base_parameters
from mfid.robots import load_robot
from mfid.signals import prepare_rows
from mfid.io import read_dataset
from mfid.simulation import collect
from mfid.streaming import collect_sweep

FRICTION = "viscous,coulomb,offset"
#: measurement noise std: q [rad], qd [rad/s] (both fed back by the PID), tau [N m] (per robot)
NOISE_Q, NOISE_QD = 2e-4, 2e-2
NOISE_TAU = {"planar2": 0.05, "ur5": 0.2}
QDD_CUTOFF = 10.0
#: (duration [s], runs) per robot for the default and --quick runs
SETTINGS = {"planar2": (8.0, 12), "ur5": (6.0, 5)}
QUICK = (5.0, 3)
ESTIMATOR_TEXT = ("OLS, WLS (also on parallel-filtered, decimated rows: decimate='auto'; and from q alone, "
                  "derive='q': the position-only path, the logged qd unused), IDIM-IV and DIDIM (the "
                  "log's experiment replayed on the current model, from the WLS estimate; default spectral covariance).")
#: the windowed covariance is also shown with this many times the default window (sensitivity to the window)
LONG_WINDOW = 4
ESTIMATORS = ("OLS", "WLS", "WLS, parallel filtering + decimation", "WLS, qd and qdd derived from q", "IDIM-IV",
              "DIDIM")


def one_run(rob, reg, base, ds) -> dict:
    """Fit one noisy log ``ds`` by every estimator: name -> (beta (r,), {covariance kind: predicted std (r,)},
    seconds)."""
    data = ds.with_columns(qdd=None)
    out = {}
    q, qd, qdd, tau, _, rows = prepare_rows(data, qdd_cutoff_hz=QDD_CUTOFF)
    eqs = reg.joint_normal_equations(q, qd, qdd, tau)
    for name, est in (("OLS", OrdinaryLeastSquares()), ("WLS", WeightedLeastSquares())):
        t0 = time.perf_counter()
        est.fit(eqs, base)
        out[name] = (np.asarray(est.base_parameters_), {"formula": np.asarray(est.std_)}, time.perf_counter() - t0)
    t0 = time.perf_counter()
    dq = prepare_rows(data, qdd_cutoff_hz=QDD_CUTOFF, decimate="auto")
    est = WeightedLeastSquares().fit(reg.joint_normal_equations(*dq[:4]), base)
    out[ESTIMATORS[2]] = (np.asarray(est.base_parameters_), {"formula": np.asarray(est.std_)}, time.perf_counter() - t0)
    t0 = time.perf_counter()
    dq = prepare_rows(data, qdd_cutoff_hz=QDD_CUTOFF, derive="q")  # position-only: the logged qd not used
    est = WeightedLeastSquares().fit(reg.joint_normal_equations(*dq[:4]), base)
    out[ESTIMATORS[3]] = (np.asarray(est.base_parameters_), {"formula": np.asarray(est.std_)}, time.perf_counter() - t0)
    for name, method in (("IDIM-IV", "iv"), ("DIDIM", "didim")):
        t0 = time.perf_counter()
        fit = fit_closed_loop(ds, method, rob, reg, base, qdd_cutoff_hz=QDD_CUTOFF)
        seconds = time.perf_counter() - t0
        e = fit.estimator
        if method == "iv":
            Z, res = e.instruments_, tau.ravel() - fit.W @ e.theta_
            A, score = Z.T @ fit.W, Z
        else:
            score, res = e.jacobian_ * e.weights_[:, None], e.weights_ * e.residual_
            A = score.T @ score
        stds = {k: np.sqrt(np.diag(sandwich(A, score, res, rob.n, k, fit.window, dof=base.rank)))
                for k in COVARIANCE_KINDS}
        stds[f"window x{LONG_WINDOW}"] = np.sqrt(np.diag(sandwich(A, score, res, rob.n, "window",
                                                                  LONG_WINDOW * fit.window, dof=base.rank)))
        out[name] = (np.asarray(e.theta_), stds, seconds, fit.replay.simulations)
    Wt = base.restrict(reg.regressor(ds.true("q")[rows], ds.true("qd")[rows], ds.true("qdd")[rows]))
    info = np.einsum("j,kja,kjb->ab", 1.0 / np.full(rob.n, NOISE_TAU[rob.name]) ** 2, Wt, Wt, optimize=True)
    out["crb"] = np.linalg.inv(info)
    return out


def study(name: str, duration: float, runs: int, workers: int | None = None) -> dict:
    rob = load_robot(name)
    reg = physical_regressor_for(rob, FRICTION)
    base = base_parameters(reg, n_states=500, seed=0)
    truth = base.to_base(reg.true_parameters())
    ds0, first = collect(rob, duration=duration, seed=1000)  # the fixed excitation, drawn once (noise-free run)
    traj = FourierTrajectory.from_dict(ds0.meta["trajectory"])
    res, crbs, sims = {k: [] for k in ESTIMATORS}, [], {"IDIM-IV": [], "DIDIM": []}
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as folder:  # the noisy runs, one file per seed (the sweep executor)
        paths = collect_sweep(range(runs), folder, workers=workers, robot=rob.reload_name, duration=duration,
                              noise_q=NOISE_Q, noise_qd=NOISE_QD, noise_tau=NOISE_TAU[rob.name], trajectory=traj)
        logs = [read_dataset(p) for p in paths]
    collect_s = time.perf_counter() - t0
    for seed, ds in enumerate(logs):
        out = one_run(rob, reg, base, ds)
        crbs.append(out.pop("crb"))
        for k, v in out.items():
            res[k].append(v)
            if len(v) > 3:
                sims[k].append(v[3])
        print(f"[{name} {seed + 1}/{runs} {time.perf_counter() - t0:6.1f} s] "
              + ", ".join(f"{k} {np.linalg.norm(v[0] - truth) / np.linalg.norm(truth):.2e}" for k, v in out.items()),
              flush=True)
    return {"robot": rob, "base": base, "truth": truth, "res": res, "crb": np.mean(crbs, axis=0), "sims": sims,
            "duration": duration, "runs": runs, "seconds": time.perf_counter() - t0, "tracking": first.tracking_rmse,
            "collect_s": collect_s, "workers": workers or 1}


def summarize(s: dict) -> list[str]:
    truth, crb = s["truth"], s["crb"]
    rows, honesty_rows = [], []
    crb_std = np.sqrt(np.diag(crb))
    for k, vals in s["res"].items():
        B = np.array([v[0] for v in vals])
        err = B - truth
        mc_std = B.std(axis=0, ddof=1)
        mse = np.mean(err**2, axis=0)
        eff = np.diag(crb) / mse
        rel = np.linalg.norm(err, axis=1) / np.linalg.norm(truth)
        bias_t = np.abs(err.mean(axis=0)) / mc_std
        secs = np.mean([v[2] for v in vals])
        rows.append([k, float(rel.mean()), float(np.linalg.norm(err.mean(axis=0)) / np.linalg.norm(truth)),
                     float(np.median(bias_t)), float(np.median(eff)), float(eff.min()),
                     float(np.trace(crb) / mse.sum()), f"{secs:.2f}"])
        for kind in vals[0][1]:
            pred = np.mean([v[1][kind] for v in vals], axis=0)
            ratio = pred / mc_std
            honesty_rows.append([k, kind, float(np.median(ratio)), float(ratio.min()), float(ratio.max())])
    rob = s["robot"]
    names = list(s["base"].names)
    by = {r[0]: r for r in rows}
    honest = {(r[0], r[1]): r[2] for r in honesty_rows}
    verdict = (f"Bias ||mean error|| / ||beta||: WLS {by['WLS'][2]:.2g}, IDIM-IV {by['IDIM-IV'][2]:.2g}, DIDIM "
               f"{by['DIDIM'][2]:.2g}; median efficiency WLS {by['WLS'][4]:.2g}, IDIM-IV {by['IDIM-IV'][4]:.2g}, DIDIM "
               f"{by['DIDIM'][4]:.2g}. Predicted / Monte Carlo std (median): IDIM-IV textbook (white) "
               f"{honest[('IDIM-IV', 'white')]:.2f}, spectral (the default) {honest[('IDIM-IV', 'spectral')]:.2f}; DIDIM "
               f"white {honest[('DIDIM', 'white')]:.2f}, spectral {honest[('DIDIM', 'spectral')]:.2f}. With R = "
               f"{s['runs']} runs a Monte Carlo std has a relative standard error of about 1/sqrt(2(R-1)) = "
               f"{1 / np.sqrt(2 * (s['runs'] - 1)):.2f}.")
    per = []
    for i in range(truth.size):
        cells = [names[i], float(truth[i]), float(crb_std[i])]
        for k in ("WLS", "IDIM-IV", "DIDIM"):
            B = np.array([v[0][i] for v in s["res"][k]])
            cells += [float(B.mean() - truth[i]), float(B.std(ddof=1))]
        per.append(cells)
    sims = {k: float(np.mean(v)) for k, v in s["sims"].items()}
    text = [f"## {rob.name}: {s['runs']} runs of {s['duration']:g} s", "",
            f"Noise: q {NOISE_Q} rad, qd {NOISE_QD} rad/s (fed back by the joint PID), tau {NOISE_TAU[rob.name]} N m; "
            f"{s['base'].rank} base parameters; qdd through a {QDD_CUTOFF:g} Hz zero-phase filter; one fixed excitation "
            f"(PID tracking RMSE of the noise-free run {np.round(s['tracking'], 4).tolist()} rad). Simulations per fit: "
            f"IDIM-IV {sims['IDIM-IV']:.1f}, DIDIM {sims['DIDIM']:.1f}. Study time {s['seconds']:.0f} s (collecting the "
            f"runs through mfid.streaming.collect_sweep on {s['workers']} worker(s): {s['collect_s']:.0f} s).", "",
            markdown_table(["estimator", "mean rel. error", "||mean error|| / ||beta|| (bias)",
                            "median |bias_i| / std_i", "median efficiency CRB_ii/MSE_i", "min efficiency",
                            "trace ratio tr(CRB)/sum MSE", "fit time [s]"], rows), "",
            "Covariance honesty: predicted std / Monte Carlo std (median, min, max over the base parameters; 1 is honest; "
            "'formula' is the estimator's own covariance):", "",
            markdown_table(["estimator", "covariance", "median ratio", "min", "max"], honesty_rows), "", verdict, ""]
    if truth.size <= 16:
        head = ["base parameter", "truth", "CRB std"] + [f"{k} {w}" for k in ("WLS", "IV", "DIDIM") for w in ("bias", "std")]
        text += ["Per base parameter (bias = mean error over the runs):", "", markdown_table(head, per), ""]
    return text


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=None, help="Monte Carlo runs per robot (default per robot)")
    parser.add_argument("--arm", choices=("none", "ur5"), default="none",
                        help="also run the study on a 6-DoF arm (slow: several minutes)")
    parser.add_argument("--workers", type=int, default=None, help="collect the runs on N local processes (default 1)")
    add_output_arguments(parser)
    args = parse_args(parser, argv)
    t0 = time.perf_counter()
    robots = ["planar2"] + ([] if args.arm == "none" else [args.arm])
    lines = ["# Errors in variables: OLS, WLS, IDIM-IV and DIDIM on closed-loop logs with position noise", "",
             __doc__.split("\n\n")[1].replace("\n", " ") + " " + ESTIMATOR_TEXT, "",
             "CRB: the Cramer-Rao bound of the torque-noise model with exact states (a lower bound of the "
             "errors-in-variables bound: efficiency <= 1 is expected, near 1 means the position noise costs "
             "nothing).", ""]
    with blas_threads(1):
        for name in robots:
            duration, runs = QUICK if args.quick else SETTINGS[name]
            lines += summarize(study(name, duration, args.runs or runs, args.workers))
    end = footer("errors_in_variables", args.quick, t0)
    if args.arm != "none":
        end = end.replace(".py", f".py --arm {args.arm}", 1)
    lines += [end]
    publish("errors_in_variables", "\n".join(lines) + "\n", args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
