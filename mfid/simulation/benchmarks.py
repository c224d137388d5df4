"""Long closed-loop runs of the validation scripts: seed sweeps and timing of closed loops."""

from __future__ import annotations

import numpy as np

from mfid.control.scenarios import get_scenario
from mfid.plant import Noise
from mfid.simulation.runs import run_scenario

__all__ = ["seed_sweep", "benchmark_closed_loop", "NOISY", "NOISY_MFCTC_OPTIONS"]

#: Measurement noise of the "noisy" runs (seed sweeps): q [rad], qd [rad/s], tau [N m], x [m].
NOISY = Noise(q=1e-5, qd=1e-3, tau=0.01, x=1e-5)
#: MF-CTC settings for noisy measurements (validation/closed_loop_robustness.py compares them with the
#: paper's consecutive pairs): Jacobian pairs 10 steps apart with a matching Tikhonov weight, regression
#: signals low-passed at 50 Hz.
NOISY_MFCTC_OPTIONS = {"jacobian_options": {"lag": 10, "mu": 1e-7}, "regression_cutoff_hz": 50.0}


def seed_sweep(scenario="paper-b", controller: str = "mfctc", seeds=range(50), *, noise: Noise | None = NOISY,
               **run_options) -> dict:
    """Run ``scenario`` for every seed (with measurement ``noise``, default ``NOISY``) and collect
    the divergence flags and tracking RMSEs.  ``run_options`` go to :func:`run_scenario` (e.g.
    ``payload=(5.0, 0.5)``, ``controller_options=NOISY_MFCTC_OPTIONS``).  Returns {"seeds",
    "diverged" (list of bool), "rmse_after_warmup" (list), "max_error" (list), "n_diverged",
    "worst_rmse_after_warmup", "median_rmse_after_warmup"}: the long run of the validation
    scripts.

    Parameters
    ----------
    scenario : scenario name or :class:`~mfid.control.scenarios.Scenario`.
    controller : controller kind.
    seeds : the seeds.
    noise : measurement noise of every run.
    run_options : keyword arguments of :func:`~mfid.simulation.runs.run_scenario`.
    """
    out = {"scenario": get_scenario(scenario).name, "controller": controller, "seeds": [], "diverged": [],
           "rmse_after_warmup": [], "max_error": []}
    for sd in seeds:
        run = run_scenario(scenario, controller, seed=int(sd), noise=noise, jacobian_error=False, **run_options)
        sm = run.summary
        out["seeds"].append(int(sd))
        out["diverged"].append(sm["diverged"])
        out["rmse_after_warmup"].append(sm["tracking_rmse_total_after_warmup"])
        out["max_error"].append(sm["tracking_max_error"])
    ok = [r for r, d in zip(out["rmse_after_warmup"], out["diverged"]) if not d and r is not None]
    out["n_diverged"] = int(sum(out["diverged"]))
    out["worst_rmse_after_warmup"] = max(ok) if ok else None
    out["median_rmse_after_warmup"] = float(np.median(ok)) if ok else None
    return out


def benchmark_closed_loop(cases=(("paper-b", "pid-jac"), ("paper-b", "mfctc"), ("panda-task", "pid-jac"),
                                 ("panda-task", "mfctc")), *, duration: float = 2.0, repeats: int = 3,
                          seed: int = 0, clock: str = "cpu") -> list[dict]:
    """Time closed loops: per case (scenario, controller[, plant engine]) the best of ``repeats`` runs
    of ``duration`` seconds.  Returns rows {scenario, robot, controller, engine, controller_ms_per_step,
    plant_ms_per_step, total_ms_per_step, real_time_factor, controller_real_time_factor}
    (milliseconds per 1 ms control step).  Each case first runs 50 ms untimed (compilation).

    Parameters
    ----------
    cases : (scenario, controller) or (scenario, controller, plant engine) tuples.
    duration : seconds per timed run [s].
    repeats : timed runs per case (the fastest is kept).
    seed : seed of every run.
    clock : ``"cpu"`` or ``"wall"``.
    """
    rows = []
    for case in cases:
        name, kind, engine = (*case, "auto") if len(case) == 2 else case
        # warm-up: compiled kernels are compiled (or loaded from the cache) on their first call
        run_scenario(name, kind, seed=seed, duration=0.05, jacobian_error=False, engine=engine)
        best = None
        for _ in range(repeats):
            sm = run_scenario(name, kind, seed=seed, duration=duration, jacobian_error=False, clock=clock,
                              engine=engine).summary
            if best is None or sm["seconds_per_step"] < best["seconds_per_step"]:
                best = sm
        rows.append({
            "scenario": best["scenario"], "robot": best["robot"], "controller": kind,
            "engine": best["plant_engine"],
            "controller_ms_per_step": 1e3 * best["controller_seconds_per_step"],
            "plant_ms_per_step": 1e3 * best["plant_seconds_per_step"],
            "total_ms_per_step": 1e3 * best["seconds_per_step"],
            "real_time_factor": best["real_time_factor"],
            "controller_real_time_factor": best["controller_real_time_factor"],
        })
    return rows
