"""Held-out splits of a log by time: one function for ``mfid split``, ``identify`` and ``validate``.

``split_dataset(ds, train_fraction=F)`` or ``split_dataset(ds, time_window=(A, B))`` returns
``(train, test)``, the two complementary parts of ``ds``:

- ``train_fraction`` F in (0, 1): in each run (each label of the ``trajectory`` column, or the whole
  log when there is none) the first ``round(F * N_run)`` samples are training, the others test.
  Runs are cut in their own sample order, so every run contributes to both parts and a run's test
  samples always follow its training samples in time.
- ``time_window`` (A, B) [s]: training samples are those with ``A <= t < B``, test the others; ``t``
  is each run's own time (it may restart at every run), so the window applies to every run.  When
  the window cuts a run into two test pieces (before A and after B), the test part labels them as
  separate runs (``trajectory`` = ``"<run>/before"``, ``"<run>/after"``; ``"before"``/``"after"``
  for a log without runs) so that filtering and differentiation never span the gap.

Raises DatasetError when a part comes out empty, the fraction is outside (0, 1), the window is
empty or reversed, or a time window is asked of a log without ``t``.
"""

from __future__ import annotations

import numpy as np

from mfid.errors import DatasetError
from mfid.io import SEGMENT_COLUMN, Dataset

__all__ = ["split_dataset", "split_description", "parse_time_window"]


def parse_time_window(text: str) -> tuple[float, float]:
    """``"A:B"`` -> (A, B) [s]; an empty side means the start or the end of the log (``":5"``, ``"10:"``).

    ``text``: the --time-window value, two numbers of seconds around one colon (either may be empty).
    Raises DatasetError unless it has that form and A < B.
    """
    parts = str(text).split(":")
    try:
        if len(parts) != 2:
            raise ValueError
        lo = float(parts[0]) if parts[0].strip() else -np.inf
        hi = float(parts[1]) if parts[1].strip() else np.inf
    except ValueError:
        raise DatasetError(f"time window {text!r}: expected A:B in seconds (e.g. 0:20, or 20: for t >= 20)") from None
    if not lo < hi:
        raise DatasetError(f"time window {text!r}: expected A < B")
    return lo, hi


def split_description(train_fraction=None, time_window=None) -> dict:
    """The split as a JSON-able record (stored in a model's info under ``"split"``).

    ``train_fraction``: the training fraction of each run, in (0, 1); else ``time_window``: (A, B) [s], an
    infinite end stored as None. One of the two must be given. Returns ``{"train_fraction": f, "per": "run"}``
    or ``{"time_window": [A, B], "per": "run"}``."""
    if train_fraction is not None:
        return {"train_fraction": float(train_fraction), "per": "run"}
    lo, hi = time_window
    return {"time_window": [None if not np.isfinite(lo) else float(lo), None if not np.isfinite(hi) else float(hi)],
            "per": "run"}


def _train_mask(ds: Dataset, train_fraction, time_window) -> np.ndarray:
    mask = np.zeros(ds.N, dtype=bool)
    if train_fraction is not None:
        f = float(train_fraction)
        if not 0.0 < f < 1.0:
            raise DatasetError(f"train fraction {train_fraction}: expected a number in (0, 1), e.g. 0.7")
        for a, b in ds.segments():
            mask[a: a + int(round(f * (b - a)))] = True
        return mask
    if ds.t is None:
        raise DatasetError(f"{ds.path or 'dataset'}: a time window needs a t column; use a train fraction instead")
    lo, hi = (float(v) for v in time_window)
    t = ds.t
    return (t >= lo) & (t < hi)


def _label_pieces(ds: Dataset, mask: np.ndarray) -> Dataset:
    """Test part of a time-window split: pieces of one run on both sides of the window become runs."""
    labels = ds.frame[SEGMENT_COLUMN].to_numpy() if ds.has(SEGMENT_COLUMN) else None
    out = np.empty(ds.N, dtype=object)
    cut = False
    for a, b in ds.segments():
        rows = np.flatnonzero(mask[a:b]) + a
        gaps = np.flatnonzero(np.diff(rows) > 1)
        base = "" if labels is None else f"{labels[a]}/"
        if gaps.size:
            cut = True
            out[rows[: gaps[0] + 1]] = f"{base}before"
            out[rows[gaps[0] + 1:]] = f"{base}after"
        else:
            out[rows] = labels[a] if labels is not None else "whole"
    part = ds.select(mask)
    if not cut:
        return part
    frame = part.frame.copy()
    frame[SEGMENT_COLUMN] = [str(v) for v in out[mask]]
    return Dataset(frame, part.meta, source=str(ds.path or "dataset"))


def split_dataset(ds: Dataset, train_fraction: float | None = None, time_window=None) -> tuple[Dataset, Dataset]:
    """``(train, test)``: complementary parts of ``ds`` by time (module docstring); exactly one of
    ``train_fraction`` (in (0, 1)) and ``time_window`` ((A, B) in seconds, or ``"A:B"``) is given.

    Raises DatasetError for a bad fraction or window, a window on a log without t, or an empty part.
    """
    if (train_fraction is None) == (time_window is None):
        raise DatasetError("split: give exactly one of a train fraction and a time window")
    if isinstance(time_window, str):
        time_window = parse_time_window(time_window)
    mask = _train_mask(ds, train_fraction, time_window)
    what = (f"train fraction {train_fraction}" if train_fraction is not None
            else f"time window {time_window[0]:g}:{time_window[1]:g} s")
    for name, m in (("training", mask), ("test", ~mask)):
        if not m.any():
            raise DatasetError(f"{ds.path or 'dataset'}: {what} leaves the {name} part empty ({ds.N} samples"
                               + (f", t = {np.nanmin(ds.t):g} .. {np.nanmax(ds.t):g} s" if ds.t is not None else "")
                               + ")")
    test = ds.select(~mask) if train_fraction is not None else _label_pieces(ds, ~mask)
    return ds.select(mask), test
