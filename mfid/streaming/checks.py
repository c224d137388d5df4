"""Checks of a streamed log as a whole, from merged per-file statistics (no second read of the data).

- Excitation (:func:`mfid.io.excitation_check.require_excitation`, as the in-memory path): per file the
  moments of the raw q (mean, scatter: Chan's merge gives the whole log's std exactly), the extremes of q
  and qd and the first row; :class:`LogSummary` stands in for the concatenated Dataset, so the very same
  function decides and words the refusal.
- Run agreement (:func:`mfid.identification.physical.check_runs`, as the in-memory multi-run physical fits):
  per run (each file, or each ``trajectory`` run inside a file) its per-joint square-root statistics, turned
  into normal equations here.  The test's cost grows steeply with the number of runs K (agglomerative
  grouping, each merge a joint fit of all runs), so it is run for K <= :data:`RUN_AGREEMENT_MAX_RUNS`; a
  larger fleet is fitted with ``info["run_agreement"]`` saying it was not tested and why.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mfid.io.excitation_check import require_excitation
from mfid.streaming.statistics import StateMoments

__all__ = ["RawSummary", "LogSummary", "require_streamed_excitation", "RUN_AGREEMENT_MAX_RUNS"]

#: the run-agreement test runs for at most this many runs (its cost grows faster than K^3)
RUN_AGREEMENT_MAX_RUNS = 8


@dataclass
class RawSummary:
    """What the excitation check reads of one file's raw (unprepared) q and qd.

    q : moments of q (StateMoments).  qd_lower, qd_upper : the extremes of qd (n,) [rad/s].  q_first, qd_first :
    the first rows of q [rad] and qd [rad/s]."""

    q: StateMoments
    qd_lower: np.ndarray
    qd_upper: np.ndarray
    q_first: np.ndarray
    qd_first: np.ndarray

    @classmethod
    def of(cls, ds) -> "RawSummary":
        """The summary of the Dataset ``ds``."""
        return cls(StateMoments.of(ds.q), ds.qd.min(axis=0), ds.qd.max(axis=0), ds.q[0].copy(), ds.qd[0].copy())

    def merge(self, other: "RawSummary") -> "RawSummary":
        """The summary of both logs, this one first."""
        return RawSummary(self.q.merge(other.q), np.minimum(self.qd_lower, other.qd_lower),
                          np.maximum(self.qd_upper, other.qd_upper), self.q_first, self.qd_first)


class _Columns:
    """An (N, n) log array known by its reductions along axis 0 (mean, std with ddof 0, min, max) and its
    first row; ``x[:, j]`` is joint j's column (reductions with axis None), ``x[0, j]`` its first value.
    numpy's np.std / np.ptp / np.mean / np.min / np.max dispatch here (``__array_function__``)."""

    def __init__(self, mean, std, lower, upper, first):
        self._m, self._s, self._lo, self._hi, self._first = (np.asarray(v, dtype=float) for v in
                                                              (mean, std, lower, upper, first))

    def _reduce(self, values, axis):
        if axis not in (None, 0):
            raise ValueError("a streamed log summary reduces along axis 0 only")
        return values.copy() if values.ndim else float(values)

    def mean(self, axis=None, **_):
        return self._reduce(self._m, axis)

    def std(self, axis=None, **_):
        return self._reduce(self._s, axis)

    def min(self, axis=None, **_):
        return self._reduce(self._lo, axis)

    def max(self, axis=None, **_):
        return self._reduce(self._hi, axis)

    def ptp(self, axis=None, **_):
        return self._reduce(self._hi - self._lo, axis)

    _NUMPY = {np.mean: "mean", np.std: "std", np.min: "min", np.max: "max", np.amin: "min", np.amax: "max",
              np.ptp: "ptp"}

    def __array_function__(self, func, types, args, kwargs):
        name = self._NUMPY.get(func)
        if name is None:
            return NotImplemented
        axis = kwargs.get("axis", args[1] if len(args) > 1 else None)
        return getattr(self, name)(axis=axis)

    def __getitem__(self, idx):
        rows, col = idx
        if isinstance(rows, slice) and rows == slice(None):
            return _Columns(self._m[col], self._s[col], self._lo[col], self._hi[col], self._first[col])
        if rows == 0:
            return float(self._first[col])
        raise IndexError("a streamed log summary knows only its first row and whole columns")


class LogSummary:
    """The concatenated log as the excitation check sees it: ``q``, ``qd`` (:class:`_Columns`), ``meta``, ``n``,
    ``path`` (the label used in messages: the first file, or "<k> files").

    raw : the merged RawSummary of the files.  meta : the first file's metadata.  path : the label."""

    def __init__(self, raw: RawSummary, meta: dict, path):
        m = raw.q
        std = np.sqrt(np.maximum(np.diag(m.scatter) / max(m.N, 1), 0.0))
        self.q = _Columns(m.mean, std, m.lower, m.upper, raw.q_first)
        self.qd = _Columns(np.full(m.mean.shape, np.nan), np.full(m.mean.shape, np.nan), raw.qd_lower, raw.qd_upper,
                           raw.qd_first)
        self.meta, self.n, self.path = meta, int(m.mean.size), path


def require_streamed_excitation(raws, meta: dict, files, what: str) -> None:
    """:func:`~mfid.io.excitation_check.require_excitation` of the concatenated log of ``files`` from the files'
    :class:`RawSummary` ``raws`` (in file order); ``meta`` the first file's metadata, ``what`` the fit named in
    the message.  Raises ExcitationError naming every joint that does not move."""
    total = raws[0]
    for r in raws[1:]:
        total = total.merge(r)
    label = str(files[0]) if len(files) == 1 else f"{len(files)} files ({files[0]}, ...)"
    require_excitation(LogSummary(total, meta, label), what)
