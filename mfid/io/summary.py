"""Summary of a dataset, as used by ``mfid inspect``.

:func:`summarize` returns a JSON-serialisable dict (what ``mfid inspect --json`` prints);
:func:`mfid.text.format_summary` renders the same dict as text for people.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mfid.io.dataset import BLOCKS, REQUIRED_BLOCKS, Dataset

__all__ = ["summarize"]

OPTIONAL_BLOCKS = ("t",) + tuple(b for b in BLOCKS if b not in REQUIRED_BLOCKS)


def summarize(ds: Dataset) -> dict[str, Any]:
    """Summary of ``ds`` as plain JSON types.

    Keys: ``path`` (str or None), ``joints`` (n), ``samples`` (N), ``task_dim`` (m),
    ``segments`` (runs labelled by a ``trajectory`` column, else 1), ``duration`` [s]
    (sum over runs of last minus first ``t``; None without ``t``), ``sampling``
    (None without ``t`` or with fewer than two samples per run, else ``t_start``,
    ``t_end``, ``dt_mean``, ``dt_std``, ``dt_min``, ``dt_max`` [s] within runs and
    ``rate_hz = 1 / dt_mean``), ``present`` (optional block -> bool), ``ranges``
    (block -> ``{"min": [...], "max": [...]}``, one entry per column, joint 1 first),
    ``ground_truth`` and ``extra_columns`` (column names), ``meta``.
    """
    starts = np.array([a for a, _ in ds.segments()])
    t = ds.t
    duration = sampling = None
    if t is not None:
        ends = np.append(starts[1:], ds.N) - 1
        duration = float(np.sum(t[ends] - t[starts]))
        inside = np.ones(ds.N - 1, dtype=bool)
        inside[starts[1:] - 1] = False  # drop the jumps between runs
        dt = np.diff(t)[inside]
        if dt.size:
            sampling = {"t_start": float(t[0]), "t_end": float(t[-1]),
                        "dt_mean": float(dt.mean()), "dt_std": float(dt.std()),
                        "dt_min": float(dt.min()), "dt_max": float(dt.max()),
                        "rate_hz": float(1.0 / dt.mean())}
    ranges = {}
    for block in BLOCKS:
        values = getattr(ds, block)
        if values is not None:
            ranges[block] = {"min": values.min(axis=0).tolist(), "max": values.max(axis=0).tolist()}
    standard = {c for cols in ds._layout.values() for c in cols}  # t and block columns
    truth = [c for c in ds.columns if c.startswith("true_")]
    return {
        "path": str(ds.path) if ds.path is not None else None,
        "joints": ds.n,
        "samples": ds.N,
        "task_dim": ds.m,
        "segments": int(starts.size),
        "duration": duration,
        "sampling": sampling,
        "present": {b: b in ds._layout for b in OPTIONAL_BLOCKS},
        "ranges": ranges,
        "ground_truth": truth,
        "extra_columns": [c for c in ds.columns if c not in standard and c not in truth],
        "meta": ds.meta,
    }
