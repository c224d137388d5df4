"""Online Jacobian estimation under measurement noise: error and tracking against window and lag.

The paper's estimator (window W = 8 consecutive pairs, lag 1) is exact on noise-free data, but a pair
(dq, dx) over one 1 ms step carries joint displacements of ~1e-5 rad, so measurement noise of the same
size swamps it.  This script runs the PID with the estimated Jacobian on paper-b (5 s, the paper's gains)
for q and x noise levels 0 .. 1e-4 (rad, m) and estimator settings (windowed LS with W, lag L; Broyden),
and reports the relative Frobenius error of J against Pinocchio's at the true state (median and 90th
percentile after the 1 s warm-up) and the task-space tracking RMSE; the identity-Jacobian PID is the
reference run in the same process.

Run:  python validation/jacobian_noise.py [--quick]   (with --write: rewrites validation/results/jacobian_noise.md)
"""

from __future__ import annotations

import argparse
import time

from mfid.plant import Noise
from mfid.simulation import run_scenario

from _common import parse_args, add_output_arguments, footer, markdown_table, output_name, write_result

NOISE_LEVELS = (0.0, 1e-6, 1e-5, 1e-4)  # std of q [rad] and of x [m]; qd gets 100x, tau 0.01 N m if > 0
SETTINGS = (
    ("windowed W = 8, lag 1 (paper default)", "estimate", {}),
    ("windowed W = 8, lag 10", "estimate", {"lag": 10}),
    ("windowed W = 32, lag 5", "estimate", {"window": 32, "lag": 5}),
    ("windowed W = 64, lag 10", "estimate", {"window": 64, "lag": 10}),
    ("Broyden, lag 1", "broyden", {}),
)


def _noise(level: float) -> Noise | None:
    return None if level == 0 else Noise(q=level, qd=100 * level, tau=0.01, x=level)


def main(argv=None) -> str:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_output_arguments(parser)
    args = parse_args(parser, argv)
    duration = 1.5 if args.quick else 5.0
    levels = NOISE_LEVELS[::2] if args.quick else NOISE_LEVELS
    settings = SETTINGS[:2] if args.quick else SETTINGS
    t0 = time.perf_counter()
    rows = []
    for level in levels:
        ref = run_scenario("paper-b", "pid", noise=_noise(level), duration=duration).summary
        rows.append([f"{level:g}", "identity J (reference)", "-", "-",
                     1e3 * ref["tracking_rmse_total_after_warmup"], "no" if not ref["diverged"] else "**yes**"])
        for label, kind, options in settings:
            s = run_scenario("paper-b", "pid-jac", noise=_noise(level), duration=duration,
                             controller_options={"jacobian": kind, "jacobian_options": options}).summary
            rows.append([f"{level:g}", label, s["jacobian_error_median_after_warmup"],
                         s["jacobian_error_p90"], 1e3 * s["tracking_rmse_total_after_warmup"],
                         "no" if not s["diverged"] else "**yes**"])
            print(rows[-1], flush=True)
    text = "\n".join([
        "# Online Jacobian estimation under measurement noise (paper-b, PID with the estimated Jacobian)",
        "",
        f"paper-b, {duration:g} s, seed 0, paper gains (Kp 70, Kd 10, Ki 5). Noise: q and x std as listed, "
        "qd 100x that, tau 0.01 N m (none at level 0). J error: ||J_est - J_true||_F / ||J_true||_F at the "
        "true state, after the 1 s warm-up (p90 over the whole run).",
        "",
        markdown_table(["q, x noise std", "estimator", "median J error", "p90 J error", "tracking RMSE after 1 s [mm]",
                        "diverged"], rows),
        "",
        "Reading: with noise the per-step pairs (|dq| ~ 1e-5 rad at 1 ms) are as small as the noise, so the "
        "paper's consecutive-pair window loses the Jacobian; a longer lag raises the signal of each pair "
        "and a longer window averages the noise (W = 64, lag 10 keeps the median error near 5 % up to "
        "1e-5 noise, at a slightly larger error on clean signals, where the window spans more of the path). "
        "Broyden's rank-one update converges offline (tests) but not in this closed loop: its secant pairs are "
        "dominated by the path direction, so the other direction is rarely corrected. On this path the "
        "tracking RMSE hardly follows the J error, and the identity Jacobian tracks better than any estimate "
        "(the paper reports the opposite; see paper_reproduction.md). Set `jacobian_options={'window': 64, "
        "'lag': 10}` (or lag 10) when q and x are noisy; keep the default on clean signals.",
        "",
        footer("jacobian_noise", args.quick, t0),
    ])
    write_result(output_name("jacobian_noise", args.quick), text, args.out)
    return text


if __name__ == "__main__":
    print(main())
