"""The dataset type: a validated log of robot samples with its metadata.

The file contract (columns, units, metadata keys) is checked by :mod:`mfid.io.schema`; files
are read and written by :mod:`mfid.io.formats` (CSV with a JSON sidecar, or Parquet).  Every
problem raises :class:`mfid.errors.DatasetError` with a one-line message naming the file, the
column and the 0-based row (the CSV header is not a row), what was expected and how to fix it.
"""

from __future__ import annotations

import copy
import os
import re
from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping

import numpy as np

from mfid._version import __version__
from mfid.errors import DatasetError
from mfid.io.files import json_text
from mfid.io.formats import SUFFIXES, file_format, read_table, sidecar_path, write_table
from mfid.io.schema import (
    BLOCK_RE,
    BLOCKS,
    REQUIRED_BLOCKS,
    SEGMENT_COLUMN,
    TAU_HOLD_META,
    check_meta,
    clean_meta,
    layout,
    to_float,
    validate,
    validate_columns,
    validate_frame,
)

if TYPE_CHECKING:  # pandas is imported when a table needs it: from_arrays and write to Parquet do not
    import pandas as pd

__all__ = [
    "BLOCKS",
    "REQUIRED_BLOCKS",
    "SEGMENT_COLUMN",
    "TAU_HOLD_META",
    "SUFFIXES",
    "MIN_FILE_ROWS",
    "DERIVE_META",
    "DERIVE_VALUES",
    "Dataset",
    "read_dataset",
    "validate_frame",
    "sidecar_path",
]

#: metadata key of a log whose velocities are to be derived from q (``read_dataset(path, derive="q")``)
DERIVE_META = "derive"
#: the derivations :func:`read_dataset` and the preprocessing (``mfid.signals.preprocess``) know
DERIVE_VALUES = ("q",)

#: fewest rows a dataset file may hold (a one-row file is not a log: no step, no derivative)
MIN_FILE_ROWS = 2


def _column_block(name: str, values: Any, N: int | None, source: str) -> dict[str, np.ndarray]:
    """``name=(N,)`` -> one column ``name``; ``name=(N, k)`` -> columns ``name_1..name_k``."""
    arr = np.asarray(values)
    if arr.ndim not in (1, 2) or (N is not None and arr.shape[0] != N):
        want = f"({N},) or ({N}, k)" if N is not None else "(N,) or (N, k)"
        raise DatasetError(f"{source}: {name} must have shape {want}, got {arr.shape}")
    if arr.ndim == 1:
        return {name: arr}
    return {f"{name}_{j + 1}": arr[:, j] for j in range(arr.shape[1])}


# ----------------------------------------------------------------------------- Dataset
class Dataset:
    """A validated log of ``N`` samples of an ``n``-joint arm.

    Build one with :meth:`from_arrays` or :func:`read_dataset`; ``Dataset(frame, meta)``
    validates a DataFrame.  A dataset built from numeric arrays keeps them as columns and builds its
    DataFrame (``frame``, importing pandas) only when first needed.  Array properties return fresh float64 copies, time-major:
    ``t`` ``(N,)`` [s]; ``q``, ``q_des`` ``(N, n)`` [rad]; ``qd`` [rad/s]; ``qdd``
    [rad/s^2]; ``tau`` [N m]; ``x``, ``x_des`` ``(N, m)`` [m].  Optional ones are
    ``None`` when absent.  Column ``q_1`` is array column ``q[:, 0]``.

    Parameters
    ----------
    frame : pandas DataFrame, one row per sample, columns ``t``, ``q_1..q_n``, ``qd_1..qd_n``,
        ``tau_1..tau_n`` and the optional blocks (checked by :func:`mfid.io.schema.validate_frame`).
    meta : JSON-like mapping of metadata (``dt`` [s], ``tau_hold``, ``n``, ``joint_names``, ...),
        or None for ``{}``; deep-copied as plain JSON types.
    path : keyword-only; the file the table was read from (``Dataset.path``), or None.
    source : keyword-only; how error messages name the table (default: the path, else "dataset").
    _resampled : keyword-only, internal: set by :meth:`select` for rows picked apart, which skips the
        check of metadata ``dt`` against the median step of ``t`` (checked again at write).

    Raises
    ------
    DatasetError : the table breaks the contract (see :func:`mfid.io.schema.validate_frame`) or the
        metadata is not JSON or contradicts the table (:func:`mfid.io.schema.check_meta`).
    """

    def __init__(
        self,
        frame: pd.DataFrame,
        meta: Mapping[str, Any] | None = None,
        *,
        path: str | os.PathLike | None = None,
        source: str | None = None,
        _resampled: bool = False,
    ):
        self._path = Path(path) if path is not None else None
        self._source = source or (str(self._path) if self._path else "dataset")
        self._table, self._layout = validate(frame, self._source)
        self._arrays = None
        self._set_meta(meta, _resampled)

    def _set_meta(self, meta, resampled: bool) -> None:
        self._meta = clean_meta(meta, self._source)
        check_meta(self._meta, self._source, n=self.n, t=None if resampled else self.t)

    @property
    def _frame(self) -> pd.DataFrame:
        """The validated table (not a copy), built from the numeric columns on first use."""
        if self._table is None:
            import pandas as pd  # lazy (start-up)

            self._table = pd.DataFrame(self._arrays)
        return self._table

    @classmethod
    def from_arrays(
        cls,
        q: Any,
        qd: Any,
        tau: Any,
        *,
        t: Any = None,
        qdd: Any = None,
        x: Any = None,
        x_des: Any = None,
        q_des: Any = None,
        extra: Mapping[str, Any] | None = None,
        meta: Mapping[str, Any] | None = None,
    ) -> "Dataset":
        """Dataset from arrays: ``q, qd, tau, qdd, q_des`` ``(N, n)``; ``x, x_des`` ``(N, m)``;
        ``t`` ``(N,)`` [s]; ``extra`` maps a column name to ``(N,)`` (one column) or
        ``(N, k)`` (columns ``<name>_1..<name>_k``), e.g. ``{"true_qdd": QDD}``.

        Raises DatasetError on wrong shapes, inconsistent n, NaN/inf, non-increasing ``t``.
        """
        source = "Dataset.from_arrays"
        q = np.asarray(q)
        if q.ndim != 2:
            raise DatasetError(
                f"{source}: q must be a 2-D (N, n) array, got shape {q.shape}; "
                f"for one joint use q[:, None]"
            )
        N = q.shape[0]
        blocks = {"q": q, "qd": qd, "qdd": qdd, "tau": tau, "x": x, "x_des": x_des, "q_des": q_des}
        columns: dict[str, np.ndarray] = {}
        if t is not None:
            t = np.asarray(t)
            if t.shape != (N,):
                raise DatasetError(f"{source}: t must have shape ({N},), got {t.shape}")
            columns["t"] = t
        for name, values in blocks.items():
            if values is None:
                continue
            arr = np.asarray(values)
            if arr.ndim != 2 or arr.shape[0] != N:
                raise DatasetError(
                    f"{source}: {name} must be a 2-D ({N}, k) array like q, got shape {arr.shape}"
                )
            columns.update(_column_block(name, arr, N, source))
        for name, values in (extra or {}).items():
            if name in ("t", *blocks) or BLOCK_RE.match(name):
                raise DatasetError(f"{source}: extra column {name!r} is a standard column; "
                                   f"pass it as its own argument")
            columns.update(_column_block(name, values, N, source))
        checked = validate_columns(columns, source)
        if checked is None:  # text, object or label columns: pandas' checks
            import pandas as pd  # lazy (start-up)

            return cls(pd.DataFrame(columns), meta, source=source)
        ds = cls.__new__(cls)
        ds._path, ds._source, ds._table = None, source, None
        ds._arrays, ds._layout = checked
        ds._set_meta(meta, False)
        return ds

    # -- sizes and metadata
    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self._layout["q"])

    @property
    def N(self) -> int:
        """Number of samples."""
        return len(self._table) if self._arrays is None else len(self._arrays[next(iter(self._arrays))])

    @property
    def m(self) -> int:
        """Task-space dimension (columns of ``x`` or ``x_des``), 0 if absent."""
        return len(self._layout.get("x", self._layout.get("x_des", ())))

    def __len__(self) -> int:
        return self.N

    @property
    def columns(self) -> list[str]:
        """All column names, in file order."""
        return list(self._table.columns) if self._arrays is None else list(self._arrays)

    @property
    def meta(self) -> dict[str, Any]:
        """Metadata (a deep copy: editing it does not change the dataset)."""
        return copy.deepcopy(self._meta)

    @property
    def frame(self) -> pd.DataFrame:
        """The whole table (a copy)."""
        return self._frame.copy()

    @property
    def path(self) -> Path | None:
        """File this dataset was read from, or None."""
        return self._path

    def __repr__(self) -> str:
        blocks = ",".join(self._layout)
        where = f", path={str(self._path)!r}" if self._path else ""
        return f"Dataset(n={self.n}, N={self.N}, blocks={blocks}{where})"

    # -- blocks
    def _block(self, name: str) -> np.ndarray | None:
        cols = self._layout.get(name)
        if cols is None:
            return None
        if self._arrays is not None:
            return np.column_stack([self._arrays[c] for c in cols])
        return self._frame[cols].to_numpy(dtype=np.float64, copy=True)

    @property
    def t(self) -> np.ndarray | None:
        """Time stamps ``(N,)`` [s], or None."""
        if "t" not in self._layout:
            return None
        if self._arrays is not None:
            return self._arrays["t"].copy()
        return self._frame["t"].to_numpy(dtype=np.float64, copy=True)

    q = property(lambda self: self._block("q"), doc="Joint positions (N, n) [rad].")
    qd = property(lambda self: self._block("qd"), doc="Joint velocities (N, n) [rad/s].")
    qdd = property(lambda self: self._block("qdd"), doc="Joint accelerations (N, n) [rad/s^2], or None.")
    tau = property(lambda self: self._block("tau"), doc="Joint torques (N, n) [N m].")
    x = property(lambda self: self._block("x"), doc="Task-space position (N, m) [m], or None.")
    x_des = property(lambda self: self._block("x_des"), doc="Task-space target (N, m) [m], or None.")
    q_des = property(lambda self: self._block("q_des"), doc="Joint target (N, n) [rad], or None.")

    def segments(self) -> list[tuple[int, int]]:
        """Row ranges [start, stop) of the runs of the ``trajectory`` label (in file order), or the
        whole log as one run when the column is absent."""
        if SEGMENT_COLUMN not in self.columns:
            return [(0, self.N)]
        label = self._frame[SEGMENT_COLUMN]
        starts = np.flatnonzero(label.ne(label.shift()).to_numpy())
        starts[0] = 0
        stops = np.append(starts[1:], self.N)
        return list(zip(starts.tolist(), stops.tolist()))

    def has(self, name: str) -> bool:
        """True if block ``name`` (``"t"``, ``"qdd"``, ``"x"``, ...) is present; for any other
        name, True if a column of that name is present (``"true_J_err"``, ``"trajectory"``)."""
        if name == "t" or name in BLOCKS:
            return name in self._layout
        return name in self.columns

    def true(self, name: str) -> np.ndarray:
        """Ground truth ``true_<name>_1..k`` as ``(N, k)``, or the single column
        ``true_<name>`` as ``(N,)``, float64 (NaN allowed).  Raises DatasetError if absent."""
        pattern = re.compile(rf"^true_{re.escape(name)}_(\d+)$")
        found = sorted((int(m[1]), c) for c in self._frame.columns if (m := pattern.match(c)))
        if found:
            cols = [c for _, c in found]
            return np.column_stack([to_float(self._frame[c], c, self._source, False) for c in cols])
        col = f"true_{name}"
        if col in self._frame.columns:
            return to_float(self._frame[col], col, self._source, finite=False)
        have = [c for c in self._frame.columns if c.startswith("true_")]
        raise DatasetError(
            f"{self._source}: no ground-truth column {col} or {col}_1..k; "
            f"available: {', '.join(have) if have else 'none'}"
        )

    # -- derived datasets (meta copied, path dropped)
    def slice(self, start: int | None = None, stop: int | None = None) -> "Dataset":
        """Samples ``start:stop`` (Python slice semantics) as a new Dataset."""
        return Dataset(self._frame.iloc[start:stop], self._meta, source=self._source)

    def select(self, rows) -> "Dataset":
        """Rows chosen by a boolean mask (N,) or integer indices, in their order, as a new Dataset."""
        rows = np.asarray(rows)
        if rows.dtype == bool and rows.shape != (self.N,):
            raise DatasetError(f"{self._source}: a row mask must have shape ({self.N},), got {rows.shape}")
        index = np.flatnonzero(rows) if rows.dtype == bool else rows
        # rows picked apart may change the time step: metadata dt is then checked at write
        return Dataset(self._frame.iloc[index], self._meta, source=self._source, _resampled=True)

    def split(self, fraction: float) -> tuple["Dataset", "Dataset"]:
        """``(first, rest)``: the first ``round(fraction * N)`` samples and the others.

        Raises DatasetError unless both parts are non-empty.
        """
        k = int(round(float(fraction) * self.N))
        if not 0 < k < self.N:
            raise DatasetError(
                f"{self._source}: split fraction {fraction} leaves an empty part of "
                f"{self.N} samples; expected 0 < fraction < 1 with at least one sample each side"
            )
        return self.slice(0, k), self.slice(k, None)

    def with_columns(self, **blocks: Any) -> "Dataset":
        """New Dataset with blocks added or replaced, e.g. ``ds.with_columns(qdd=QDD)``.

        A value ``(N, k)`` becomes columns ``<name>_1..<name>_k`` (any old ``<name>_i``
        are dropped); ``(N,)`` becomes the single column ``<name>`` (use this for ``t``);
        ``None`` removes the block.  Columns come out in canonical order
        (``t``, ``q``, ``qd``, ``qdd``, ``tau``, ``x``, ``x_des``, ``q_des``, then the others).
        """
        frame = self._frame
        for name, values in blocks.items():
            old = [c for c in frame.columns if c == name or re.fullmatch(rf"{re.escape(name)}_\d+", c)]
            frame = frame.drop(columns=old)
            if values is not None and (name in BLOCKS or name == "t"):
                ndim = 1 if name == "t" else 2
                if np.ndim(values) != ndim:
                    want = f"({self.N},)" if ndim == 1 else f"({self.N}, k)"
                    raise DatasetError(f"{self._source}: {name} must have shape {want}, "
                                       f"got {np.shape(values)}")
            if values is not None:
                new = _column_block(name, values, self.N, self._source)
                frame = frame.assign(**new)
        found = layout([str(c) for c in frame.columns], self._source)
        standard = [c for cols in found.values() for c in cols]
        order = standard + [c for c in frame.columns if c not in set(standard)]
        return Dataset(frame[order], self._meta, source=self._source)

    # -- files
    def write(self, path: str | os.PathLike) -> Path:
        """Write to ``path`` (format from the suffix); atomic; returns the Path.

        CSV floats are written in shortest round-trip form (reading gives bit-identical
        values); metadata goes to ``<file>.meta.json`` (CSV, renamed into place before the
        data file, both under a folder lock: see :mod:`mfid.io.formats`) or the Parquet key
        ``mfid`` (pages with CRC checksums), with ``mfid_version`` added when absent.  On any
        failure or interruption the existing files are unchanged and no temporary file is left.

        Raises DatasetError when the folder is missing or not writable, ``path`` is a folder,
        or the metadata contradicts the table (``dt`` vs ``t``).
        """
        path = Path(path)
        file_format(path)
        check_meta(self._meta, str(path), n=self.n, t=self.t)
        if path.is_dir():
            raise DatasetError(f"cannot write {path}: it is a folder; expected a dataset file name "
                               f"({', '.join(SUFFIXES)})")
        meta = {**self._meta}
        meta.setdefault("mfid_version", __version__)
        try:
            table = self._frame if self._arrays is None else self._arrays
            write_table(table, json_text(meta, indent=2) + "\n", path)
        except OSError as exc:
            raise DatasetError(f"cannot write {path}: {exc.strerror or exc}") from None
        return path


def read_dataset(path: str | os.PathLike, *, derive: str | None = None) -> Dataset:
    """Read and validate a dataset file (``.csv``, ``.csv.gz`` or ``.parquet``).

    ``path``: the file (str or path-like); its suffix picks the format.

    Metadata comes from the Parquet key ``mfid`` or the CSV sidecar
    ``<file>.meta.json``; ``{}`` when there is none.

    derive : None (default: qd_1..qd_n are required) or ``"q"``, chosen explicitly for a position-only
    log: the file needs q and tau only; the metadata key ``derive`` is set to ``"q"``, so that
    identification and validation derive qd and qdd from q through the zero-phase filter
    (:func:`mfid.signals.preprocess.prepare_rows`), and a file without qd columns gets placeholder
    columns qd_i = central differences of the raw q (per run; needs t or the metadata dt), said in the
    metadata key ``qd``.

    Raises
    ------
    DatasetError : file not found, unsupported suffix, not a table, damaged (truncated gzip,
        a Parquet page failing its checksum), fewer than :data:`MIN_FILE_ROWS` rows, any
        violation listed in :func:`validate_frame`, or metadata that contradicts the table
        (:func:`mfid.io.schema.check_meta`); the message names the file.
    """
    path = Path(path)
    if derive is not None and derive not in DERIVE_VALUES:
        raise DatasetError(f"{path}: derive must be None or one of {', '.join(map(repr, DERIVE_VALUES))} "
                           f"(qd and qdd from q), got {derive!r}")
    frame, meta = read_table(path)
    if derive is not None:
        frame, meta = _position_only(frame, meta, str(path))
    try:
        ds = Dataset(frame, meta, path=path)
    except DatasetError as exc:
        if derive is None and "missing column qd_1:" in str(exc):
            raise DatasetError(f"{exc}; for a position-only log (q and tau) read it with derive='q' (--derive q) "
                               "to derive qd and qdd from q") from None
        raise
    if ds.N < MIN_FILE_ROWS:
        raise DatasetError(
            f"{path}: only {ds.N} data row; a log needs at least {MIN_FILE_ROWS} samples "
            f"(identification needs many more): record a longer log"
        )
    return ds


def _position_only(frame: pd.DataFrame, meta: Mapping[str, Any] | None, source: str):
    """(frame, meta) of a log read with ``derive="q"``: metadata ``derive = "q"``; placeholder qd columns
    (central differences of the raw q, run by run) when the file has none.  Raises DatasetError when
    there are no q columns, or no qd columns and neither t nor a metadata dt."""
    meta = dict(meta or {})
    meta[DERIVE_META] = "q"
    columns = [str(c) for c in frame.columns]
    q_cols = sorted(((int(m[2]), c) for c in columns if (m := BLOCK_RE.match(c)) and m[1] == "q"))
    if any((m := BLOCK_RE.match(c)) and m[1] == "qd" for c in columns) or not q_cols:
        return frame, meta  # qd present (kept, not used), or no q: the schema check names what is missing
    q = np.column_stack([to_float(frame[c], c, source) for _, c in q_cols])
    if "t" in columns:
        t = to_float(frame["t"], "t", source)
        steps = np.diff(t)
        steps = steps[steps > 0]
        step = float(np.median(steps)) if steps.size else None
    else:
        step = meta.get("dt")
    if not isinstance(step, (int, float)) or isinstance(step, bool) or not step > 0:
        raise DatasetError(f"{source}: a position-only log (derive='q') needs time stamps t or the metadata dt to "
                           "derive qd from q: add a t column or a dt to the metadata")
    starts = [0, len(frame)]
    if SEGMENT_COLUMN in frame.columns:
        label = frame[SEGMENT_COLUMN]
        starts = sorted({0, len(frame), *np.flatnonzero(label.ne(label.shift()).to_numpy()).tolist()})
    qd = np.zeros_like(q)
    for a, b in zip(starts[:-1], starts[1:]):
        if b - a >= 2:
            qd[a:b] = np.gradient(q[a:b], float(step), axis=0)
    frame = frame.assign(**{f"qd_{j}": qd[:, i] for i, (j, _) in enumerate(q_cols)})
    meta["qd"] = ("placeholder: central differences of the raw q (derive='q': identification derives qd and qdd "
                  "from the filtered q)")
    return frame, meta
