"""Inputs of a streamed fit: files, globs and directories expanded to runs, each run prepared whole.

Preprocessing choice (documented contract of :mod:`mfid.streaming`): **each file is one run and is
prepared whole** by :func:`mfid.signals.prepare` (zero-phase Butterworth, differentiation, trimming,
zero-order-hold alignment, decimation), exactly as the in-memory path prepares that run inside a
concatenated multi-run dataset; the *prepared rows* are then cut into chunks of ``chunk_rows``.  No
overlap or settling length is needed, and a streamed fit gives the rows of the in-memory fit.  Peak
memory is therefore bounded by the largest file (plus one chunk's regressor), not by the number of
files: split a very long single log into files (runs) first.

A file's own ``trajectory`` labels are kept (several runs in one file are prepared run by run, as
in memory).  Every file must agree with the first one on the joint count, the robot named in the
metadata and the torque hold (``tau_hold``); otherwise a DatasetError names the file.
"""

from __future__ import annotations

import glob
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from mfid.errors import DatasetError
from mfid.io import SEGMENT_COLUMN, SUFFIXES, Dataset, read_dataset
from mfid.identification.run_agreement import run_bounds, run_labels
from mfid.signals import prepare_rows
from mfid.streaming.checks import RawSummary

__all__ = ["expand_inputs", "PreparedRun", "prepare_run", "check_agreement", "concatenate_runs",
           "AGREEMENT_KEYS", "chunk_slices", "Reference", "reference_of"]

#: metadata keys every file of one fit must agree on (when a file states them)
AGREEMENT_KEYS = ("robot", "tau_hold", "units")
_GLOB_CHARS = set("*?[")


def _is_dataset(path: Path) -> bool:
    return path.is_file() and path.name.lower().endswith(SUFFIXES)


def expand_inputs(inputs) -> list[Path]:
    """Dataset files of ``inputs`` in order: each entry a file, a glob pattern (``*``, ``?``, ``[``,
    ``**`` recursive; matches sorted) or a directory (its dataset files, recursively, sorted).

    Parameters
    ----------
    inputs : a path or pattern (str / PathLike) or a sequence of them.

    Returns the files (duplicates dropped, first occurrence kept).  Raises DatasetError naming the
    entry for a missing file, a pattern or directory without dataset files (``SUFFIXES``), or no input.
    """
    if isinstance(inputs, (str, os.PathLike)):
        inputs = [inputs]
    out: list[Path] = []
    for item in inputs:
        text = os.fspath(item)
        if _GLOB_CHARS & set(text):
            found = [Path(p) for p in sorted(glob.glob(text, recursive=True)) if _is_dataset(Path(p))]
            what = "pattern"
        elif Path(text).is_dir():
            found = sorted(p for p in Path(text).rglob("*") if _is_dataset(p))
            what = "directory"
        elif Path(text).exists():
            found, what = [Path(text)], "file"
        else:
            raise DatasetError(f"{text}: dataset file not found; check the path (or quote a glob pattern)")
        if not found:
            raise DatasetError(f"{text}: {what} matches no dataset file; expected files ending in "
                               f"{', '.join(SUFFIXES)}")
        out.extend(found)
    if not out:
        raise DatasetError("no input files given: name files, glob patterns or directories")
    seen: set[Path] = set()
    return [p for p in out if not (p.resolve() in seen or seen.add(p.resolve()))]


@dataclass
class PreparedRun:
    """One file prepared whole: arrays (N, n) [rad, rad/s, rad/s^2, N m], the preprocessing notes,
    the raw row count, the metadata and the number of runs (trajectories) in the file.

    path : the dataset file.  q, qd, qdd, tau : (N, n) prepared arrays [rad, rad/s, rad/s^2, N m].
    notes : preprocessing notes (dict).  raw_samples : rows in the file before preprocessing.
    meta : the file's metadata.  runs : number of runs (trajectories).  raw : the
    :class:`~mfid.streaming.checks.RawSummary` of the raw q and qd (the excitation check).  bounds : per run, the
    range [a, b) of its prepared rows; labels : the runs' labels (:func:`mfid.identification.run_agreement.run_labels`)."""

    path: Path
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau: np.ndarray
    notes: dict
    raw_samples: int
    meta: dict = field(default_factory=dict)
    runs: int = 1
    raw: RawSummary | None = None
    bounds: list = field(default_factory=list)
    labels: list = field(default_factory=list)

    @property
    def N(self) -> int:
        return int(self.q.shape[0])

    @property
    def n(self) -> int:
        return int(self.q.shape[1])


def prepare_run(path, *, qdd_cutoff_hz: float, dt: float | None = None, decimate=None) -> PreparedRun:
    """Read ``path`` and prepare it whole (:func:`mfid.signals.prepare_rows`, same options; ``rows`` the dataset
    row of each prepared sample).

    Parameters
    ----------
    path : a dataset file.
    qdd_cutoff_hz, dt, decimate : preprocessing options of :func:`mfid.signals.prepare_rows`.

    Raises DatasetError naming the file (unreadable, corrupt, too short, no sample time).
    """
    path = Path(path)
    ds = read_dataset(path)
    try:
        q, qd, qdd, tau, notes, rows = prepare_rows(ds, qdd_cutoff_hz=qdd_cutoff_hz, dt=dt, decimate=decimate)
    except DatasetError as exc:
        text = str(exc)
        raise DatasetError(text if str(path) in text else f"{path}: {text}") from None
    return PreparedRun(path, q, qd, qdd, tau, notes, ds.N, dict(ds.meta), len(ds.segments()), RawSummary.of(ds),
                       run_bounds(ds, rows), run_labels(ds))


@dataclass(frozen=True)
class Reference:
    """What every file of a fit is checked against: the first file's metadata ``meta`` and joint count ``n``."""

    meta: dict
    n: int


def reference_of(path) -> Reference:
    """The :class:`Reference` of the dataset file ``path`` (read, not prepared).  Raises DatasetError naming
    the file when it cannot be read."""
    ds = read_dataset(path)
    return Reference(dict(ds.meta), ds.n)


def check_agreement(reference: dict, n_reference: int, path, meta: dict, n: int) -> None:
    """Raise DatasetError naming ``path`` when its joint count or an ``AGREEMENT_KEYS`` entry of its
    metadata differs from the first file's.

    Parameters
    ----------
    reference : the first file's metadata; n_reference : its joint count.
    path : the file checked; meta : its metadata; n : its joint count.
    """
    if n != n_reference:
        raise DatasetError(f"{path}: {n} joints, but the first file has {n_reference}: every file of one fit "
                           "must log the same arm (remove the file or fit it separately)")
    for key in AGREEMENT_KEYS:
        a, b = reference.get(key), meta.get(key)
        if a is not None and b is not None and a != b:
            raise DatasetError(f"{path}: metadata {key} = {b!r}, but the first file has {a!r}: every file of one "
                               "fit must agree on it")


def concatenate_runs(paths) -> Dataset:
    """The in-memory reference: every file of ``paths`` read and concatenated into one Dataset whose
    ``trajectory`` column labels the file (``"<index>"``, or ``"<index>:<label>"`` for a file with its
    own trajectory labels); metadata of the first file.  Memory grows with the total length.

    Parameters
    ----------
    paths : files, globs or directories (:func:`expand_inputs`).

    Raises DatasetError as :func:`expand_inputs`, :func:`mfid.read_dataset` and :func:`check_agreement`.
    """
    files = expand_inputs(paths)
    frames, first = [], None
    for i, path in enumerate(files):
        ds = read_dataset(path)
        if first is None:
            first = ds
        check_agreement(first.meta, first.n, path, ds.meta, ds.n)
        frame = ds.frame.copy()
        own = frame[SEGMENT_COLUMN].astype(str) if SEGMENT_COLUMN in frame else None
        frame[SEGMENT_COLUMN] = f"{i}" if own is None else f"{i}:" + own
        frames.append(frame)
    frame = pd.concat(frames, ignore_index=True, sort=False)
    return Dataset(frame, dict(first.meta))


def chunk_slices(N: int, chunk_rows: int) -> list[slice]:
    """Row slices of ``chunk_rows`` (the last one shorter) covering ``range(N)``.

    Parameters
    ----------
    N : rows; chunk_rows : rows per chunk (>= 1).
    """
    return [slice(s, min(N, s + chunk_rows)) for s in range(0, N, chunk_rows)]
