"""Per-file tasks of a streamed fit (module-level, picklable: they run on any executor).

:func:`count_file` prepares a file and returns its prepared row count (the first pass, when a fit needs
global row positions); :func:`file_statistics` prepares a file, cuts its prepared rows into chunks and
returns the merged :class:`~mfid.streaming.statistics.SquareRootStatistics` of the file (split at a
global row for a held-out part when asked), the moments of q, and the states at requested global rows.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mfid._blas import single_threaded_blas
from mfid.errors import MfidError
from mfid.identification.physical import physical_regressor_for
from mfid.io import Dataset
from mfid.io.units_check import require_units
from mfid.regressors import DynamicsInformedRegressor
from mfid.regressors.free_coriolis import FreeCoriolisRegressor
from mfid.robots import load_robot
from mfid.identification.run_agreement import split_bounds
from mfid.streaming.checks import RawSummary
from mfid.streaming.sources import chunk_slices, check_agreement, prepare_run
from mfid.robots.geometry import link_regions
from mfid.streaming.statistics import StateMoments, chunk_statistics, merge_all, probe_scales

__all__ = ["RegressorSpec", "FileTask", "FileCount", "FileResult", "count_file", "file_statistics",
           "regressor_of", "PROBE_ROWS"]

#: prepared rows at the start of each file whose regressor fixes that file's column scales
PROBE_ROWS = 512


@dataclass(frozen=True)
class RegressorSpec:
    """A regressor rebuilt in each worker: kind "physical" (robot name or URDF path, friction spec) or
    "batch" / "batch-free-c" (joints n, basis spec and block flags of the dynamics-informed regressor)."""

    kind: str
    robot: str | None = None
    friction: object = None
    n: int = 0
    basis: str = "linear"
    flags: tuple = (True, True, False, False)  # damping, stiffness, coulomb, offset


_CACHE: dict = {}


def regressor_of(spec: RegressorSpec):
    """The regressor of ``spec`` (cached per process).  Raises MfidError for an unknown kind."""
    if spec not in _CACHE:
        if spec.kind == "physical":
            _CACHE[spec] = physical_regressor_for(load_robot(spec.robot), spec.friction)
        elif spec.kind in ("batch", "batch-free-c"):
            cls = FreeCoriolisRegressor if spec.kind == "batch-free-c" else DynamicsInformedRegressor
            damping, stiffness, coulomb, offset = spec.flags
            _CACHE[spec] = cls(spec.n, spec.basis, damping=damping, stiffness=stiffness, coulomb=coulomb,
                               offset=offset)
        else:
            raise MfidError(f"unknown regressor kind {spec.kind!r}")
    return _CACHE[spec]


def regressor_rows(reg, q, qd, qdd) -> np.ndarray:
    """Regressor (N, n, p) of checked float arrays (N, n) (physical or dynamics-informed)."""
    batch = getattr(reg, "regressor_batch", None)
    return batch(q, qd, qdd) if batch is not None else reg.regressor(q, qd, qdd)


@dataclass(frozen=True)
class FileTask:
    """One file's work.  path : the dataset file.  spec : the :class:`RegressorSpec` rebuilt in the worker.
    chunk_rows : prepared rows per chunk of statistics.  prep : preprocessing options of
    :func:`mfid.signals.prepare`; reference :
    (metadata, n) of the first file; scale : column scales (p,), or None: the file's own, from its first
    PROBE_ROWS rows (the merge reconciles power-of-two scales exactly); offset : global index of the file's
    first prepared row (None when unknown); split_at : global row where the held-out part starts (or
    None); gather : sorted global rows whose (q, qd) are returned; units : check units against the
    robot's effort limits (physical fits); geometry : also return the robot's link regions
    (:func:`mfid.robots.geometry.link_regions`, read from its meshes: done on a worker, beside the files);
    per_run : also return the statistics of every run (the run-agreement test)."""

    path: Path
    spec: RegressorSpec
    prep: dict
    reference: tuple
    chunk_rows: int
    scale: np.ndarray | None = None
    offset: int | None = None
    split_at: int | None = None
    gather: np.ndarray | None = None
    units: bool = False
    geometry: bool = False
    per_run: bool = False


@dataclass
class FileCount:
    """Prepared rows of one file (``samples``), its notes and number of runs.

    path : the dataset file.  samples : prepared row count.  notes : the preprocessing notes (dict).
    runs : number of runs (trajectories) in the file.  raw : the file's RawSummary for the excitation check, or
    None."""

    path: Path
    samples: int
    notes: dict
    runs: int
    raw: RawSummary | None = None


@dataclass
class FileResult:
    """Statistics of one file: ``train`` (rows before split_at, or all), ``held`` (rows from split_at, or
    None), q moments, notes, runs, gathered rows {global index: (q, qd)} and per-joint extremes
    (value, global index) of q for the constraint states.

    path : the dataset file.  samples : prepared row count.  train, held : SquareRootStatistics (or None
    for an empty part).  moments : StateMoments of q.  notes : preprocessing notes.  runs : number of runs.
    gathered : {global row: (q (n,) [rad], qd (n,) [rad/s])}.  q_min, q_max : per joint j, the tuple
    (q_j [rad], global row, q (n,) [rad], qd (n,) [rad/s]) at that joint's smallest / largest position.
    regions : the robot's link regions when ``task.geometry`` (else None).  raw : the RawSummary of the raw q, qd.
    run_stats : with ``task.per_run``, per run of the file (label, SquareRootStatistics or None for a run with no
    prepared row), the run-agreement test's input; else None."""

    path: Path
    samples: int
    train: object
    held: object
    moments: StateMoments
    notes: dict
    runs: int
    gathered: dict = field(default_factory=dict)
    q_min: tuple = ()
    q_max: tuple = ()
    regions: list | None = None
    raw: RawSummary | None = None
    run_stats: list | None = None


def _prepared(task: FileTask):
    run = prepare_run(task.path, **task.prep)
    check_agreement(task.reference[0], task.reference[1], task.path, run.meta, run.n)
    if task.units:
        reg = regressor_of(task.spec)
        require_units(Dataset.from_arrays(run.q, run.qd, run.tau), reg.robot, str(task.path))
    return run


def count_file(task: FileTask) -> FileCount:
    """First pass: prepare the file and count its rows (checks agreement and units).

    ``task``: the file's :class:`FileTask`. Raises DatasetError for an unreadable file, metadata or joint
    count that disagrees with the first file's, or (``task.units``) implausible units."""
    run = _prepared(task)
    return FileCount(task.path, run.N, run.notes, run.runs, run.raw)


@single_threaded_blas
def file_statistics(task: FileTask) -> FileResult:
    """Second pass: statistics of the file's prepared rows, chunk by chunk (module docstring).

    ``task``: the file's :class:`FileTask` (run with single-threaded BLAS). Raises as :func:`count_file`."""
    run = _prepared(task)
    reg = regressor_of(task.spec)
    N = run.N
    offset = 0 if task.offset is None else task.offset
    if task.offset is not None and task.split_at is not None:
        cut = int(np.clip(task.split_at - offset, 0, N))
    else:
        cut = N
    scale = task.scale
    if scale is None:
        k = min(N, PROBE_ROWS)
        scale = probe_scales(regressor_rows(reg, run.q[:k], run.qd[:k], run.qdd[:k]))
    pieces, owner = split_bounds(run.bounds, cut)  # runs cut at the held-out row: chunks never straddle either
    parts, per_run = ([], []), [[] for _ in run.bounds]
    for (a, b), r in zip(pieces, owner):
        stats = [chunk_statistics(regressor_rows(reg, run.q[s], run.qd[s], run.qdd[s]), run.tau[s], scale)
                 for s in (slice(a + sl.start, a + sl.stop) for sl in chunk_slices(b - a, task.chunk_rows))]
        piece = merge_all(stats)
        parts[0 if a < cut else 1].append(piece)
        per_run[r].append(piece)
    runs = [(label, merge_all(st) if st else None) for label, st in zip(run.labels, per_run)] if task.per_run else None
    gathered = {}
    if task.gather is not None and task.offset is not None:
        local = task.gather[(task.gather >= offset) & (task.gather < offset + N)] - offset
        gathered = {int(i + offset): (run.q[i].copy(), run.qd[i].copy()) for i in local}
    lo, hi = np.argmin(run.q, axis=0), np.argmax(run.q, axis=0)
    cols = np.arange(run.n)
    extremes = [tuple((float(run.q[k, j]), int(k + offset), run.q[k].copy(), run.qd[k].copy())
                      for j, k in zip(cols, ks)) for ks in (lo, hi)]
    return FileResult(task.path, N, merge_all(parts[0]) if parts[0] else None,
                      merge_all(parts[1]) if parts[1] else None, StateMoments.of(run.q), run.notes, run.runs,
                      gathered, extremes[0], extremes[1], link_regions(reg.robot) if task.geometry else None,
                      run.raw, runs)
