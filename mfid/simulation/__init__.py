"""Simulation harness: controllers against the black-box plant, logged as datasets.

- :mod:`mfid.simulation.loop`: the one logging loop (:func:`simulate`) of every run;
- :mod:`mfid.simulation.runs`: excitation tracked by a joint PID (:func:`run_excitation`) and closed-loop
  scenarios (:func:`run_scenario`);
- :mod:`mfid.simulation.kinematics`: inverse kinematics for start postures;
- :mod:`mfid.simulation.datasets`: :func:`collect` (``mfid collect``): a run turned into a Dataset;
- :mod:`mfid.simulation.benchmarks`: seed sweeps and closed-loop timing of the validation scripts.
"""

from mfid.simulation.benchmarks import NOISY, NOISY_MFCTC_OPTIONS, benchmark_closed_loop, seed_sweep
from mfid.simulation.datasets import CONTROLLERS, DEFAULT_SCENARIO, Collection, collect
from mfid.simulation.kinematics import inverse_kinematics
from mfid.simulation.loop import LoopRun, simulate
from mfid.simulation.runs import DIVERGED_ERROR, ExcitationRun, ScenarioRun, run_excitation, run_scenario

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
