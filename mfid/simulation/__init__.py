"""Simulation harness: controllers against the black-box plant, logged as datasets.

- :mod:`mfid.simulation.loop`: the one logging loop (:func:`simulate`) of every run;
- :mod:`mfid.simulation.runs`: excitation tracked by a joint PID (:func:`run_excitation`) and closed-loop
  scenarios (:func:`run_scenario`);
- :mod:`mfid.simulation.kinematics`: inverse kinematics for start postures;
- :mod:`mfid.simulation.datasets`: :func:`collect` (``mfid collect``): a run turned into a Dataset;
- :mod:`mfid.simulation.benchmarks`: seed sweeps and closed-loop timing of the validation scripts.

The names below are imported on first use (:mod:`mfid._lazy`).
"""

from mfid._lazy import lazy_attributes

__all__ = [
    "collect",
    "Collection",
    "run_excitation",
    "ExcitationRun",
    "run_scenario",
    "ScenarioRun",
    "simulate",
    "LoopRun",
    "seed_sweep",
    "benchmark_closed_loop",
    "inverse_kinematics",
    "CONTROLLERS",
    "DEFAULT_SCENARIO",
    "DIVERGED_ERROR",
    "NOISY",
    "NOISY_MFCTC_OPTIONS",
]

__getattr__, __dir__ = lazy_attributes(__name__, {
    "benchmarks": ("NOISY", "NOISY_MFCTC_OPTIONS", "benchmark_closed_loop", "seed_sweep"),
    "datasets": ("CONTROLLERS", "DEFAULT_SCENARIO", "Collection", "collect"),
    "kinematics": ("inverse_kinematics",),
    "loop": ("LoopRun", "simulate"),
    "runs": ("DIVERGED_ERROR", "ExcitationRun", "ScenarioRun", "run_excitation", "run_scenario"),
})
