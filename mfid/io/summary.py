"""Summary of a dataset, as used by ``mfid inspect``.

:func:`summarize` returns a JSON-serialisable dict (what ``mfid inspect --json`` prints);
:func:`format_summary` renders the same dict as text for people.
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from mfid.io.dataset import BLOCKS, REQUIRED_BLOCKS, Dataset

__all__ = ["summarize", "format_summary", "UNITS"]

UNITS = {"t": "s", "q": "rad", "qd": "rad/s", "qdd": "rad/s^2", "tau": "N m",
         "x": "m", "x_des": "m", "q_des": "rad"}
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


def _names(names: list[str], limit: int = 8) -> str:
    more = f", ... ({len(names)} in all)" if len(names) > limit else ""
    return ", ".join(names[:limit]) + more if names else "none"


def format_summary(summary: dict[str, Any]) -> str:
    """Human-readable text of a :func:`summarize` dict (no trailing newline)."""
    s = summary
    lines = [f"dataset     {s['path'] or '(in memory)'}",
             f"size        {s['joints']} joints, {s['samples']} samples"
             + (f", task dimension {s['task_dim']}" if s["task_dim"] else "")
             + (f", {s['segments']} trajectories" if s["segments"] > 1 else "")]
    sp = s["sampling"]
    if s["duration"] is None:
        lines.append("time        no t column")
    elif s["segments"] > 1 or sp is None:
        lines.append(f"time        duration {s['duration']:.6g} s"
                     + (" in total; t restarts in each trajectory" if s["segments"] > 1 else ""))
    else:
        lines.append(f"time        t = {sp['t_start']:.6g} .. {sp['t_end']:.6g} s, "
                     f"duration {s['duration']:.6g} s")
    if sp is not None:
        lines.append(f"sampling    dt mean {sp['dt_mean'] * 1e3:.4g} ms, std {sp['dt_std'] * 1e3:.3g} ms, "
                     f"min {sp['dt_min'] * 1e3:.4g} ms, max {sp['dt_max'] * 1e3:.4g} ms "
                     f"({sp['rate_hz']:.5g} Hz)")
    present = [b for b, p in s["present"].items() if p]
    absent = [b for b, p in s["present"].items() if not p]
    lines.append(f"optional    present: {' '.join(present) or 'none'}; absent: {' '.join(absent) or 'none'}")
    lines.append(f"truth       {_names(s['ground_truth'])}")
    lines.append(f"extra       {_names(s['extra_columns'])} (kept, ignored)")
    if s["meta"]:
        lines.append("meta")
        for key, value in s["meta"].items():
            text = json.dumps(value)
            lines.append(f"  {key:<10} {text if len(text) <= 70 else text[:67] + '...'}")
    else:
        lines.append("meta        none")
    for kind, width, label in (("joint", s["joints"], "joint"), ("task", s["task_dim"], "axis")):
        blocks = [b for b in s["ranges"] if len(s["ranges"][b]["min"]) == width
                  and (b in ("x", "x_des")) == (kind == "task")]
        if not blocks or not width:
            continue
        cells = [[f"{s['ranges'][b]['min'][j]:.4g} .. {s['ranges'][b]['max'][j]:.4g}"
                  for b in blocks] for j in range(width)]
        heads = [f"{b} [{UNITS[b]}]" for b in blocks]
        widths = [max(len(h), *(len(row[i]) for row in cells)) for i, h in enumerate(heads)]
        lines.append(f"ranges ({kind} space, min .. max)")
        lines.append(f"  {label:<5}  " + "  ".join(h.rjust(w) for h, w in zip(heads, widths)))
        for j, row in enumerate(cells):
            lines.append(f"  {j + 1:<5}  " + "  ".join(c.rjust(w) for c, w in zip(row, widths)))
    return "\n".join(lines)
