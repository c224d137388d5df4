"""Streamed validation: per-joint torque errors of a model over many held-out files, merged exactly.

Per file (a run prepared whole, as in :mod:`mfid.streaming.sources`) and chunk, the sums
``sum e^2``, ``sum tau``, ``sum tau^2`` and the count, with ``e = tau - model.inverse_dynamics(q, qd, qdd)``;
they add across files, so

    rmse_j = sqrt(sum e_j^2 / N),   nrmse_j = rmse_j / std(tau_j)   (std over all files' samples)

equal the figures of the concatenated log.  The model travels to workers as its file path.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mfid.models import load_model
from mfid.streaming.executors import executor_for
from mfid.streaming.sources import chunk_slices, check_agreement, expand_inputs, prepare_run, reference_of

__all__ = ["validate_streamed", "ValidationTask", "ErrorSums", "file_errors"]


@dataclass(frozen=True)
class ValidationTask:
    """One held-out file: the model file, the preprocessing options, the first file's (meta, n), chunk rows.

    model_path : the model file (.json).  path : the dataset file.  prep : keyword options of
    :func:`mfid.streaming.sources.prepare_run`.  reference : (metadata, n) of the first file, which every
    file must agree with.  chunk_rows : prepared rows per chunk."""

    model_path: Path
    path: Path
    prep: dict
    reference: tuple
    chunk_rows: int


@dataclass
class ErrorSums:
    """Per-joint sums over one or more files: samples, e2 = sum e^2, t1 = sum tau, t2 = sum tau^2 (n,)."""

    samples: int
    e2: np.ndarray
    t1: np.ndarray
    t2: np.ndarray

    def merge(self, other: "ErrorSums") -> "ErrorSums":
        """Sums of both."""
        return ErrorSums(self.samples + other.samples, self.e2 + other.e2, self.t1 + other.t1, self.t2 + other.t2)


_MODELS: dict = {}


def file_errors(task: ValidationTask) -> ErrorSums:
    """Error sums of one file (the model loaded once per process).

    ``task``: the file's :class:`ValidationTask`. Raises ModelError for a bad model file, DatasetError for
    an unreadable file or one that disagrees with the first file."""
    key = str(task.model_path)
    if key not in _MODELS:
        _MODELS[key] = load_model(task.model_path)
    model = _MODELS[key]
    run = prepare_run(task.path, **task.prep)
    check_agreement(task.reference[0], task.reference[1], task.path, run.meta, run.n)
    e2, t1, t2 = np.zeros(run.n), np.zeros(run.n), np.zeros(run.n)
    for s in chunk_slices(run.N, task.chunk_rows):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # extrapolation warnings: validation reports the errors
            e = run.tau[s] - model.inverse_dynamics(run.q[s], run.qd[s], run.qdd[s])
        e2 += np.sum(e**2, axis=0)
        t1 += np.sum(run.tau[s], axis=0)
        t2 += np.sum(run.tau[s] ** 2, axis=0)
    return ErrorSums(run.N, e2, t1, t2)


def validate_streamed(model_path, inputs, *, workers: int | None = None, scheduler: str | None = None, client=None,
                      executor=None, chunk_rows: int = 8192, progress=None, qdd_cutoff_hz: float | None = None,
                      dt: float | None = None, decimate=None) -> dict:
    """Per-joint torque RMSE [N m] and NRMSE of the model file ``model_path`` over the files of ``inputs``.

    Parameters
    ----------
    model_path : a model file written by ``mfid identify`` / ``model.save``.
    inputs : files, globs, directories (:func:`mfid.streaming.expand_inputs`).
    workers, scheduler, client, executor : where files are processed (:func:`mfid.streaming.executor_for`).
    chunk_rows : prepared samples per chunk.  progress : callable receiving Progress after each file.
    qdd_cutoff_hz, dt, decimate : preprocessing (default cutoff: :data:`mfid.signals.QDD_CUTOFF_HZ`).

    Returns {"files", "samples", "rmse", "nrmse"}.  Raises DatasetError naming a bad file, WorkerError,
    MfidError for an unreadable model file.
    """
    from mfid.signals import QDD_CUTOFF_HZ

    load_model(model_path)  # fail early, here, on a bad model file
    files = expand_inputs(inputs)
    prep = dict(qdd_cutoff_hz=QDD_CUTOFF_HZ if qdd_cutoff_hz is None else qdd_cutoff_hz, dt=dt, decimate=decimate)
    first = reference_of(files[0])
    tasks = [ValidationTask(Path(model_path), p, prep, (first.meta, first.n), int(chunk_rows)) for p in files]
    ex = executor if executor is not None else executor_for(workers, scheduler, client)
    try:
        parts = ex.run(file_errors, tasks, [str(p) for p in files], progress, "validate")
    finally:
        if executor is None and hasattr(ex, "close"):
            ex.close()
    total = parts[0]
    for p in parts[1:]:
        total = total.merge(p)
    N = total.samples
    rmse = np.sqrt(total.e2 / N)
    std = np.sqrt(np.maximum(total.t2 / N - (total.t1 / N) ** 2, 0.0))
    return {"files": [str(p) for p in files], "samples": int(N), "rmse": rmse.tolist(),
            "nrmse": (rmse / np.where(std > 0, std, np.nan)).tolist()}
