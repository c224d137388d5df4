"""Sweeps: many seeds (or scenarios) of :func:`mfid.simulation.collect` on the streaming executors, each
run written to its own file atomically (:meth:`mfid.io.Dataset.write`: a temporary file moved into place).

    paths = collect_sweep(range(100), "logs/", robot="panda", duration=20, noise_tau=0.05, workers=2)
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from mfid.errors import MfidError
from mfid.streaming.executors import executor_for

__all__ = ["collect_sweep", "parse_seeds", "SweepTask", "run_sweep_task"]


def parse_seeds(text: str) -> list[int]:
    """Seeds of ``--seeds``: ``"A:B"`` (A..B-1), ``"A:B:STEP"`` or a comma list ``"1,5,9"``.

    Parameters
    ----------
    text : the option's value.

    Raises MfidError for anything else or an empty range.
    """
    try:
        if ":" in text:
            parts = [int(x) for x in text.split(":")]
            if len(parts) not in (2, 3):
                raise ValueError
            seeds = list(range(*parts))
        else:
            seeds = [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise MfidError(f"--seeds {text!r}: expected START:STOP, START:STOP:STEP or a comma list of integers") from None
    if not seeds:
        raise MfidError(f"--seeds {text!r} gives no seed: STOP must exceed START")
    return seeds


@dataclass(frozen=True)
class SweepTask:
    """One collect run: its seed, the output file and the options of :func:`mfid.simulation.collect`.

    seed : the run's random seed.  path : the file to write (.parquet, .csv or .csv.gz).
    options : sorted (name, value) pairs of collect's keyword arguments (hashable, picklable)."""

    seed: int
    path: Path
    options: tuple  # sorted (name, value) pairs


def run_sweep_task(task: SweepTask) -> Path:
    """Collect one seed and write its file atomically; returns the path.

    ``task``: the run's :class:`SweepTask`. Raises collect's errors and DatasetError when the file cannot be
    written."""
    from mfid.simulation import collect  # lazy: the simulators load only in sweeps, not in every streamed fit

    ds, _ = collect(seed=task.seed, **dict(task.options))
    return ds.write(task.path)


def collect_sweep(seeds, out_dir, *, pattern: str = "seed{seed:04d}.parquet", workers: int | None = None,
                  scheduler: str | None = None, client=None, executor=None, progress=None, **collect_options):
    """Run :func:`mfid.simulation.collect` for every seed; each Dataset written to ``out_dir / pattern``.

    Parameters
    ----------
    seeds : iterable of int (e.g. :func:`parse_seeds` of ``--seeds 0:100``).
    out_dir : folder (created).  pattern : file name with ``{seed}`` (suffix .parquet, .csv or .csv.gz).
    workers, scheduler, client, executor : where runs go (:func:`mfid.streaming.executor_for`).
    progress : callable receiving :class:`mfid.streaming.Progress` after each run.
    collect_options : keyword arguments of collect (robot, controller, duration, noise_tau, ...).

    Returns the written paths in seed order.  A failed run raises (files already written stay: each is
    complete).  Raises MfidError for a pattern without ``{seed}``, and collect's errors.
    """
    if "{seed" not in pattern:
        raise MfidError(f"pattern {pattern!r} must contain {{seed}} so that every run gets its own file")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    opts = tuple(sorted(collect_options.items()))
    tasks = [SweepTask(int(s), out / pattern.format(seed=int(s)), opts) for s in seeds]
    ex = executor if executor is not None else executor_for(workers, scheduler, client)
    try:
        return ex.run(run_sweep_task, tasks, [f"seed {t.seed}" for t in tasks], progress, "collect")
    finally:
        if executor is None and hasattr(ex, "close"):
            ex.close()
