"""Closed-loop bias of least squares and its removal by IDIM-IV, on MF-CTC excite-task logs.

MF-CTC drives planar2 along its ``excite-task`` reference with position noise; the physical base
regressor (:class:`mfid.regressors.PhysicalRegressor`, :func:`mfid.regressors.base_parameters`) is
fitted by OLS (:class:`mfid.estimators.OrdinaryLeastSquares`) and by IDIM-IV
(:class:`mfid.estimators.instrumental.InstrumentalVariables`): instruments ``Z = W_b(q_s, qd_s, qdd_s)``
from the noise-free states of the previous estimate's model (a copy of the arm carrying the estimated
base parameters and friction) simulated along the same reference by the same controller, iterated
``ITERATIONS`` times from the OLS estimate.  Printed per estimator over the seeds: the relative
base-parameter error's mean (bias) and std, the norm of the mean error vector relative to
||beta_true|| (the bias proper) and the mean predicted std (covariance) against the empirical one: the IV's
spectral sandwich (:mod:`mfid.estimators.instrumental`, the default of ``mfid identify --method iv``) and,
beside it, the textbook ``sigma^2 (Z^T W)^-1 Z^T Z (W^T Z)^-1``, pessimistic here because the equation
error (qdd differentiated from the noisy qd) is coloured while the instruments are smooth.

Run: ``python3 validation/closed_loop_iv.py [--quick] [--write]`` (``--write`` rewrites
validation/results/closed_loop_iv.md).
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np
from _common import add_output_arguments, footer, parse_args, publish
import pinocchio as pin

from mfid.estimators import OrdinaryLeastSquares
from mfid.estimators.instrumental import InstrumentalVariables
from mfid.plant import Noise
from mfid.regressors import PhysicalRegressor, base_parameters
from mfid.robots import load_robot
from mfid.signals import accelerations
from mfid.simulation import NOISY_MFCTC_OPTIONS, run_scenario
from mfid.simulation.excite import excite_task_scenario

ITERATIONS = 2
NOISE = Noise(q=1e-4, qd=1e-2, tau=0.0, x=1e-4)
QDD_CUTOFF_HZ = 20.0


def model_robot(name: str, reg: PhysicalRegressor, base, beta: np.ndarray):
    """A fresh copy of the arm whose base parameters are ``beta`` (dependent directions as the URDF's) and
    whose viscous / Coulomb friction are the estimated ones."""
    rob = load_robot(name)
    pi_urdf = reg.true_parameters()
    pi = pi_urdf + np.linalg.pinv(base.K) @ (beta - base.K @ pi_urdf)
    for j in range(rob.n):
        rob.model.inertias[j + 1] = pin.Inertia.FromDynamicParameters(pi[10 * j: 10 * j + 10])
    rob.damping = np.maximum(pi[reg.blocks["viscous"]], 0.0)
    rob.coulomb = np.maximum(pi[reg.blocks["coulomb"]], 0.0)
    return rob


def observation(reg, base, q, qd, qdd):
    """Base regressor W_b (N n, r)."""
    return base.restrict(reg.regressor(q, qd, qdd)).reshape(-1, base.rank)


def one_seed(sc, reg, base, seed: int, dt: float, noise=NOISE):
    run = run_scenario(sc, "mfctc", seed=seed, noise=noise, jacobian_error=False,
                       controller_options=NOISY_MFCTC_OPTIONS)
    log = run.log
    qdd, _ = accelerations(log["qd"], log["t"], cutoff_hz=QDD_CUTOFF_HZ)
    keep = slice(200, -200)  # filter edges
    q, qd, qdd = log["q"][keep], log["qd"][keep], qdd[keep]
    tau = 0.5 * (log["tau"][:-1] + log["tau"][1:])[keep.start - 1: keep.stop]  # zero-order hold pairing
    W = observation(reg, base, q, qd, qdd)
    y = tau.ravel()
    ols = OrdinaryLeastSquares().fit(reg.joint_normal_equations(q, qd, qdd, tau), base)
    beta = np.asarray(ols.base_parameters_, dtype=float)
    out = {"OLS": (beta, (np.sqrt(np.diag(ols.covariance_)),) * 2)}
    for it in range(ITERATIONS):
        sim = run_scenario(sc, "mfctc", seed=seed, noise=None, jacobian_error=False,
                           controller_options=NOISY_MFCTC_OPTIONS,
                           plant_robot=model_robot(sc.robot, reg, base, beta)).log
        if sim["t"].size < log["t"].size:  # the estimated model's closed loop failed: keep the last estimate
            out[f"IV (iteration {it + 1})"] = out[list(out)[-1]]
            continue
        qdd_s, _ = accelerations(sim["qd"], sim["t"], cutoff_hz=QDD_CUTOFF_HZ)  # processed as the data are
        Z = observation(reg, base, sim["q"][keep], sim["qd"][keep], qdd_s[keep])
        iv = InstrumentalVariables(covariance="spectral").fit(W, y, Z, joints=reg.n)
        beta = iv.theta_
        white = InstrumentalVariables(covariance="white").fit(W, y, Z, joints=reg.n)
        out[f"IV (iteration {it + 1})"] = (beta, (iv.std_, white.std_))
    out["tracking_rmse"] = run.summary["tracking_rmse_total_after_warmup"]
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_output_arguments(parser)
    args = parse_args(parser, argv)
    seeds, duration = (range(2), 6.0) if args.quick else (range(6), 10.0)
    t0 = time.perf_counter()
    rob = load_robot("planar2")
    reg = PhysicalRegressor(rob)
    base = base_parameters(reg)
    beta_true = base.to_base(reg.true_parameters())
    sc = excite_task_scenario(rob, duration=duration)
    errs, vecs, stds, track = {}, {}, {}, []
    for sd in seeds:
        res = one_seed(sc, reg, base, int(sd), sc.dt)
        track.append(res.pop("tracking_rmse"))
        for name, (beta, std) in res.items():
            errs.setdefault(name, []).append(np.linalg.norm(beta - beta_true) / np.linalg.norm(beta_true))
            vecs.setdefault(name, []).append(beta - beta_true)
            stds.setdefault(name, []).append(std)
    clean = one_seed(sc, reg, base, 0, sc.dt, noise=None)  # the deterministic part of the error (no noise)
    clean_err = {k: np.linalg.norm(v[0] - beta_true) / np.linalg.norm(beta_true) for k, v in clean.items()
                 if k != "tracking_rmse"}
    lines = [f"# Closed-loop IV vs OLS (planar2, MF-CTC excite-task, {duration:g} s, {len(seeds)} seeds)", "",
             f"Noise: q {NOISE.q} rad, qd {NOISE.qd} rad/s (fed back by the controller); qdd from qd through a "
             f"{QDD_CUTOFF_HZ:g} Hz zero-phase filter; {base.rank} base parameters; IV iterations: {ITERATIONS}; "
             f"MF-CTC with NOISY_MFCTC_OPTIONS, tracking RMSE after warm-up median {np.median(track):.3g} m.", "",
             "| estimator | mean rel. error | std rel. error | ||mean error|| / ||beta_true|| (bias) | "
             "median predicted std / empirical std | same, textbook IV covariance |", "|---|---|---|---|---|---|"]
    for name in errs:
        e, v, s = np.array(errs[name]), np.array(vecs[name]), np.array(stds[name])
        emp = v.std(axis=0, ddof=1) if len(v) > 1 else np.full(v.shape[1], np.nan)
        ratio, white = (float(np.median(s[:, i].mean(axis=0) / emp)) for i in (0, 1))
        lines.append(f"| {name} | {e.mean():.4f} | {e.std(ddof=1) if e.size > 1 else float('nan'):.4f} | "
                     f"{np.linalg.norm(v.mean(axis=0)) / np.linalg.norm(beta_true):.4f} | {ratio:.2f} | {white:.2f} |")
    lines += ["", "Noise-free log (seed 0), relative error: " + ", ".join(f"{k} {v:.4f}" for k, v in clean_err.items())
              + ". This deterministic error (preprocessing and zero-order-hold model error of the MF-CTC log, the same "
              "in every seed) is in the residuals the covariance is estimated from but not in the Monte Carlo spread: "
              "it is the likely cause of what remains of the predicted / empirical std ratio above 1 (not separated here).",
              "", footer("closed_loop_iv", args.quick, t0)]
    publish("closed_loop_iv", "\n".join(lines) + "\n", args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
