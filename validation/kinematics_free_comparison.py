"""RLS and constrained batch fits of the same logs, side by side, against ground truth.

For planar2 and ur5 at two noise levels: an excitation log (training) and a second one with another
seed (held out) are collected on the black-box plant.  Each kinematics-free fit is scored by
- parameter error ||theta - theta*|| / ||theta*|| against the best-in-class parameters theta*: the same
  basis fitted (plain least squares) to the noise-free torques at the same true states;
- M, C qd and G against Pinocchio at the held-out true states (relative Frobenius / 2-norm errors);
- torque-prediction NRMSE on the last 30 % of the log and on a log of another trajectory.

Run:  python validation/kinematics_free_comparison.py [--quick]   (with --write: rewrites validation/results/kinematics_free_comparison.md)
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np

from mfid.estimators.batch import least_squares
from mfid.identification import identify
from mfid.models import ExtrapolationWarning
from mfid.regressors import DynamicsInformedRegressor
from mfid.robots import load_robot
from mfid.signals import prepare
from mfid.simulation import collect

from _common import add_output_arguments, markdown_table, output_name, parse_args, write_result

# noise std per level: q [rad], qd [rad/s], tau [N m] (tau scaled per robot below)
LEVELS = {"low": (1e-5, 1e-4, 0.01), "high": (1e-4, 1e-3, 0.1)}
CASES = [("planar2", 1.0, ["trig:2", "linear"]), ("ur5", 5.0, ["linear"])]


def _rel(a, b):
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


def run(duration: float, quick: bool):
    rows = []
    for name, tau_scale, bases in CASES:
        robot = load_robot(name)
        for level, (nq, nqd, ntau) in LEVELS.items():
            kw = dict(duration=duration, noise_q=nq, noise_qd=nqd, noise_tau=ntau * tau_scale)
            log, _ = collect(name, seed=11, **kw)
            train, later = log.split(0.7)
            other, _ = collect(name, seed=12, **kw)
            for basis in bases:
                reg = DynamicsInformedRegressor(robot.n, basis)
                stats = reg.normal_equations(train.true("q"), train.true("qd"), train.true("qdd"), train.true("tau"))
                best = least_squares(stats)
                # the identifiable subspace: eigenvectors of A with eigenvalue > 1e-10 of the largest
                lam, V = np.linalg.eigh(stats.A)
                Vi = V[:, lam > 1e-10 * lam.max()]
                for method in ("rls", "batch"):
                    t0 = time.perf_counter()
                    model = identify(train, method, basis=basis)
                    fit_s = time.perf_counter() - t0
                    scores = []
                    for test in (later, other):
                        tq, tqd, tqdd, ttau = (test.true(k) for k in ("q", "qd", "qdd", "tau"))
                        with warnings.catch_warnings():
                            warnings.simplefilter("ignore", ExtrapolationWarning)
                            q_m, qd_m, qdd_m, tau_m = prepare(test)[:4]
                            pred_meas = model.inverse_dynamics(q_m, qd_m, qdd_m)
                            eM = _rel(model.mass_matrix(tq), robot.mass_matrix(tq))
                            Cqd = np.einsum("nij,nj->ni", model.coriolis_matrix(tq, tqd), tqd)
                            eC = _rel(Cqd, np.einsum("nij,nj->ni", robot.coriolis_matrix(tq, tqd), tqd))
                            eG = _rel(model.gravity(tq), robot.gravity(tq))
                        rmse = np.sqrt(np.mean((pred_meas - tau_m) ** 2, axis=0))
                        scores.append((eM, eC, eG, float(np.mean(rmse / np.sqrt(np.mean(ttau**2, axis=0))))))
                    (eM, eC, eG, nrmse), (_, _, _, nrmse_other) = scores
                    rows.append([name, level, basis, method, f"{model.info['rank']}/{model.regressor.p}",
                                 model.info["condition_number"], _rel(model.theta, best),
                                 _rel(Vi.T @ model.theta, Vi.T @ best), eM, eC, eG,
                                 nrmse, nrmse_other, model.info.get("min_eig_M_training", float("nan")), fit_s])
                    print(" | ".join(str(x if not isinstance(x, float) else f"{x:.3g}") for x in rows[-1]), flush=True)
    return rows


def main(argv=None) -> str:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=20.0, help="seconds per log")
    add_output_arguments(parser)  # --quick: 2 s logs
    args = parse_args(parser, argv)
    duration = 2.0 if args.quick else args.duration
    rows = run(duration, args.quick)
    header = ["robot", "noise", "basis", "method", "rank/p", "cond(Y)", "param err vs best-in-class",
              "same, identifiable subspace", "M err", "C qd err", "G err",
              "held-out NRMSE (last 30 %)", "NRMSE on a new trajectory", "min eig M (training)", "fit [s]"]
    text = "\n".join([
        "# Kinematics-free identification: RLS vs constrained batch",
        "",
        f"Excitation logs of {duration:g} s at 1 kHz (Fourier series, 5 harmonics, 0.1 Hz, seed 11): trained on the "
        "first 70 %, scored on the last 30 % (M, C qd, G errors there) and on a new trajectory (seed 12). "
        "NRMSE: torque-prediction RMSE against the measured torques over the RMS of the true torques, mean over "
        "joints. Noise std (q [rad], qd [rad/s], tau [N m], tau scaled x5 for ur5): "
        + ", ".join(f"{k} = {v}" for k, v in LEVELS.items())
        + ". RLS: lam = 1, P0 = 1e4 I. Batch: M(q) >= 1e-6 I at states covering the log (cutting planes), D, K >= 0. "
        "Errors are relative (Frobenius / 2-norm over the held-out states); M, C qd, G against Pinocchio. "
        "Where the log does not excite every parameter (rank < p) the best-in-class fit is the minimum-norm one and "
        "the parameter error is also given in the identifiable subspace (eigenvectors of Y^T Y above 1e-10 of the "
        "largest eigenvalue).",
        "",
        markdown_table(header, rows),
        "",
        f"Reproduce: `python validation/kinematics_free_comparison.py{' --quick' if args.quick else ''}`.",
    ])
    print(text)
    print(f"\nwrote {write_result(output_name('kinematics_free_comparison', args.quick), text, args.out)}")
    return text


if __name__ == "__main__":
    main()
