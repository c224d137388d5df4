"""Closed-loop robustness and speed of the model-free CTC (issue 5 must-shows).

- 50 seeds of paper-b with measurement noise (q 1e-5 rad, qd 1e-3 rad/s, tau 0.01 N m, x 1e-5 m), and the
  same with a +50 % payload (0.5 kg) on the last link from t = 5 s: divergences and tracking RMSE.
- Speed of the closed loops (plant included) against PID in the same run, and against the same loop on the
  Pinocchio plant engine (the reference: the compiled engine must equal it and be faster): real-time factor
  at dt = 1 ms.

The seeds run on the sweep executor of :mod:`mfid.streaming` (``--workers N``: N local processes; each seed the
same run as in one process).

Run:  python validation/closed_loop_robustness.py [--quick] [--workers N]   (with --write: rewrites validation/results/closed_loop_robustness.md)
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from mfid.simulation import benchmark_closed_loop, seed_sweep
from mfid.streaming import executor_for

from _common import add_output_arguments, markdown_table, output_name, parse_args, write_result


def _one_seed(task):
    """One seed of paper-b under MF-CTC (a sweep task: module level, picklable): seed_sweep's lists for it."""
    seed, options = task
    return seed_sweep("paper-b", "mfctc", seeds=[seed], **dict(options))


def sweep(seeds, workers=None, **options) -> dict:
    """seed_sweep("paper-b", "mfctc", seeds, **options) with the seeds on :func:`mfid.streaming.executor_for`'s
    executor: {"seeds", "diverged", "rmse_after_warmup", "max_error", "n_diverged", "median_rmse_after_warmup",
    "worst_rmse_after_warmup"}."""
    ex = executor_for(workers)
    try:
        parts = ex.run(_one_seed, [(int(s), tuple(options.items())) for s in seeds], [f"seed {s}" for s in seeds],
                       stage="seeds")
    finally:
        getattr(ex, "close", lambda: None)()
    out = {k: [v for part in parts for v in part[k]] for k in ("seeds", "diverged", "rmse_after_warmup", "max_error")}
    ok = [r for r, d in zip(out["rmse_after_warmup"], out["diverged"]) if not d and r is not None]
    return dict(out, n_diverged=int(sum(out["diverged"])), median_rmse_after_warmup=float(np.median(ok)) if ok else None,
                worst_rmse_after_warmup=max(ok) if ok else None)


def main(argv=None) -> str:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=None, help="run the seeds on N local processes (default 1)")
    add_output_arguments(parser)  # --quick: 3 seeds, 1 s benchmark runs
    args = parse_args(parser, argv)
    seeds = range(3) if args.quick else range(50)
    t0 = time.perf_counter()
    rows = []
    for label, opts in (("noise", {}), ("noise + 50 % payload at 5 s", {"payload": (5.0, 0.5)})):
        s = sweep(seeds, args.workers, **opts)
        rows.append([label, len(s["seeds"]), s["n_diverged"], 1e3 * s["median_rmse_after_warmup"],
                     1e3 * s["worst_rmse_after_warmup"], 1e3 * max(s["max_error"])])
        print(rows[-1], flush=True)
    bench = benchmark_closed_loop((("paper-b", "pid"), ("paper-b", "pid-jac"), ("paper-b", "mfctc"),
                                   ("paper-b", "mfctc", "pinocchio"), ("panda-task", "pid-jac"),
                                   ("panda-task", "mfctc"), ("panda-task", "mfctc", "pinocchio")),
                                  duration=1.0 if args.quick else 2.0, repeats=1 if args.quick else 3)
    brows = [[b["scenario"], b["robot"], b["controller"], b["engine"], b["controller_ms_per_step"],
              b["plant_ms_per_step"],
              b["total_ms_per_step"], b["real_time_factor"]] for b in bench]
    text = "\n".join([
        "# Model-free CTC: robustness over seeds and closed-loop speed",
        "",
        "## paper-b with measurement noise (MF-CTC, default settings)",
        "",
        markdown_table(["case", "seeds", "diverged", "median RMSE after 1 s [mm]", "worst RMSE after 1 s [mm]",
                        "max error [mm]"], rows),
        "",
        "## Speed at dt = 1 ms (best of repeats, thread CPU time; targets: planar2 MF-CTC >= 10x, Panda >= 1x)",
        "",
        markdown_table(["scenario", "robot", "controller", "plant engine", "controller [ms/step]", "plant [ms/step]",
                        "total [ms/step]", "real-time factor"], brows),
        "",
        f"Run time {time.perf_counter() - t0:.0f} s. Reproduce: `python validation/closed_loop_robustness.py"
        f"{' --quick' if args.quick else ''}`.",
    ])
    print(text)
    print(f"\nwrote {write_result(output_name('closed_loop_robustness', args.quick), text, args.out)}")
    return text


if __name__ == "__main__":
    main()
