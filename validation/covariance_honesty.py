"""Is the reported uncertainty honest?  NEES of physical fits with and without parallel decimation.

A fit's covariance (Cramér-Rao bound with the estimated per-joint noise) is honest when the actual
error e = beta - beta_true has e^T Sigma^-1 e / r about 1 (NEES).  On logs whose qdd comes from a
low-passed qd, neighbouring residuals are correlated and the covariance of a fit on every sample is
too optimistic.  Parallel filtering and decimation (Gautier: q, qd and tau through the same
zero-phase filter, every r-th sample kept, ``identify(..., decimate="auto")``) makes the residuals
nearly white.  For planar2, ur5 and panda excitation logs on the plant at two noise levels, this
script fits WLS and the physically consistent LMI model both ways (same log, same cutoff) and reports
base-parameter error against the URDF, NEES and the median relative standard deviation %sigma.

Run:  python validation/covariance_honesty.py [--quick]   (with --write: rewrites validation/results/covariance_honesty.md)
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from mfid.evaluation import validate
from mfid.identification import identify
from mfid.robots import load_robot
from mfid.simulation import collect

from _common import parse_args, add_output_arguments, footer, blas_threads, markdown_table, output_name, write_result

ROBOTS = {"planar2": 1.0, "ur5": 5.0, "panda": 2.0}  # robot -> torque-noise scale
LEVELS = {"low": (1e-5, 1e-4, 0.01), "high": (1e-4, 1e-3, 0.1)}  # q [rad], qd [rad/s], tau [N m] (x scale)
CUTOFF_HZ = 20.0
METHODS = ("wls", "physical")


def main(argv=None) -> str:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_output_arguments(parser)
    args = parse_args(parser, argv)
    duration = 6.0 if args.quick else 15.0
    robots = {"ur5": 5.0} if args.quick else ROBOTS
    levels = {"low": LEVELS["low"]} if args.quick else LEVELS
    t0 = time.perf_counter()
    rows = []
    with blas_threads(1):
        for name, scale in robots.items():
            robot = load_robot(name)
            for level, (nq, nqd, ntau) in levels.items():
                log, _ = collect(name, duration=duration, seed=21, noise_q=nq, noise_qd=nqd, noise_tau=ntau * scale,
                                 f_base=0.1, bandwidth_hz=2.0)
                train, test = log.split(0.7)
                for method in METHODS:
                    for decimate in (None, "auto"):
                        # the reported covariance is the unconstrained Cramer-Rao bound: no prior, no bounds
                        extra = dict(prior_weight=None, com_bounds=None) if method == "physical" else {}
                        model = identify(train, method, robot=robot, qdd_cutoff_hz=CUTOFF_HZ, decimate=decimate,
                                         **extra)
                        v = validate(model, test, robot, qdd_cutoff_hz=CUTOFF_HZ, decimate=decimate)["physical"]
                        rows.append([name, level, method, "every sample" if decimate is None else
                                     model.info["decimation"].split(", ")[-1].replace(" kept", ""),
                                     model.info["samples"], v["base_parameter_error"], v["nees"],
                                     v.get("relative_std_percent_median", float("nan"))])
                        print(rows[-1], flush=True)
    nees = {d: [r[6] for r in rows if (r[3] == "every sample") == (d is None)] for d in (None, "auto")}
    text = "\n".join([
        "# Honest uncertainty: NEES with and without parallel decimation",
        "",
        f"Excitation logs on the plant ({duration:g} s, Fourier, 0.1 Hz base, seed 21; noise std q, qd, tau: "
        + ", ".join(f"{k} = {v}" for k, v in levels.items())
        + ", tau scaled per robot " + ", ".join(f"{r} {s:g}" for r, s in robots.items())
        + f"), trained on the first 70 %, scored on the last 30 %; qdd from qd low-passed at {CUTOFF_HZ:g} Hz; "
        "friction viscous + Coulomb + offset. NEES = e^T Sigma^-1 e / r with the fit's own covariance (about 1: "
        "the reported uncertainty describes the error). %sigma: median relative standard deviation of the base "
        "parameters.",
        "",
        markdown_table(["robot", "noise", "method", "samples used", "fitted samples", "base-parameter error", "NEES",
                        "median %sigma"], rows),
        "",
        f"NEES over the cases: every sample median {np.median(nees[None]):.3g} (range {min(nees[None]):.3g}-"
        f"{max(nees[None]):.3g}), decimated median {np.median(nees['auto']):.3g} (range {min(nees['auto']):.3g}-"
        f"{max(nees['auto']):.3g}). On every sample the reported uncertainty is too small (NEES > 1: neighbouring "
        "residuals of the filtered qdd are correlated, so N samples carry fewer than N independent errors, and at "
        "low noise the remaining bias of the differentiated qd dominates); decimated to 2.5x the cutoff the "
        "residuals are nearly white and the NEES is near 1, with a larger but truthful %sigma. The base-parameter "
        "error itself is lower with decimation at low noise (filtered tau matches the filtered qdd) and similar "
        "or somewhat higher at high noise. Use `decimate='auto'` (CLI `--decimate auto`) when the %sigma or "
        "the covariance matters.",
        "",
        footer("covariance_honesty", args.quick, t0),
    ])
    write_result(output_name("covariance_honesty", args.quick), text, args.out)
    return text


if __name__ == "__main__":
    print(main())
