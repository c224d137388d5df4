"""The dataset type and its files: CSV (``.csv``, ``.csv.gz``) or Parquet (``.parquet``).

One row per sample.  Columns (design.md, section 4, a contract):

=============  ========  =========  ==========================================
column         shape     unit       notes
=============  ========  =========  ==========================================
``t``          (N,)      s          optional; strictly increasing
``q_1..q_n``   (N, n)    rad        required (m for prismatic joints)
``qd_i``       (N, n)    rad/s      required
``qdd_i``      (N, n)    rad/s^2    optional (derive it from ``q``/``qd``)
``tau_i``      (N, n)    N m        required
``x_1..x_m``   (N, m)    m          optional task-space position
``x_des_i``    (N, m)    m          optional task-space target
``q_des_i``    (N, n)    rad        optional joint target
``true_*``     any       SI         ground truth for analysis only
=============  ========  =========  ==========================================

Joints are numbered from 1 in columns and from 0 in arrays; arrays are time-major.
Only ``<block>_<integer>`` names belong to a block (``tau_inertial_1`` is an extra
column).  Any other column is kept and ignored.  A log made of several runs may carry a
``trajectory`` column (a run label); ``t`` may then restart where the label changes.

Metadata is one JSON object: in the Parquet key-value metadata under the key ``mfid``,
or in a sidecar ``<file>.meta.json`` next to a CSV file (``log.csv.gz.meta.json``).
Reading never invents metadata: a CSV without a sidecar has ``meta == {}``.

Every problem with a file or an array raises :class:`mfid.errors.DatasetError` with a
one-line message naming the file, the column and the 0-based row (the CSV header is
not a row), what was expected and how to fix it.
"""

from __future__ import annotations

import copy
import csv
import gzip
import json
import os
import re
import secrets
import warnings
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from mfid._version import __version__
from mfid.errors import DatasetError

__all__ = [
    "BLOCKS",
    "REQUIRED_BLOCKS",
    "SEGMENT_COLUMN",
    "TAU_HOLD_META",
    "SUFFIXES",
    "Dataset",
    "read_dataset",
    "validate_frame",
    "sidecar_path",
]

BLOCKS = ("q", "qd", "qdd", "tau", "x", "x_des", "q_des")
"""Column blocks in canonical order; each is ``<block>_1..<block>_k``."""
REQUIRED_BLOCKS = ("q", "qd", "tau")
JOINT_BLOCKS = ("q", "qd", "qdd", "tau", "q_des")  # n columns each
TASK_BLOCKS = ("x", "x_des")  # m columns each
SEGMENT_COLUMN = "trajectory"
#: metadata key saying how the logged torque relates to time: "zoh" means tau_k was held constant
#: over [t_k, t_k + dt) (a simulated digital controller); absent for measured torques
TAU_HOLD_META = "tau_hold"
"""Optional run label: ``t`` may restart only where this column changes value."""
SUFFIXES = (".csv", ".csv.gz", ".parquet")
META_KEY = b"mfid"

_BLOCK_RE = re.compile(r"^(q_des|x_des|qdd|qd|q|tau|x)_(\d+)$")
_EXPECTED = "expected q_1..q_n, qd_1..qd_n, tau_1..tau_n"


def sidecar_path(path: str | os.PathLike) -> Path:
    """Metadata sidecar of a CSV file: ``<file>.meta.json`` in the same directory."""
    path = Path(path)
    return path.with_name(path.name + ".meta.json")


def _format(path: Path) -> str:
    name = path.name.lower()
    for suffix, kind in ((".csv.gz", "csv"), (".csv", "csv"), (".parquet", "parquet")):
        if name.endswith(suffix):
            return kind
    raise DatasetError(
        f"{path}: unsupported file suffix {''.join(path.suffixes) or '(none)'!r}; "
        f"expected one of {', '.join(SUFFIXES)}"
    )


# ----------------------------------------------------------------------------- checks
def _layout(columns: list[str], source: str) -> dict[str, list[str]]:
    """Map ``"t"`` and each present block to its column names, ordered by joint."""
    found: dict[str, dict[int, str]] = {}
    for col in columns:
        match = _BLOCK_RE.match(col)
        if match:
            block, index = match[1], int(match[2])
            if index in found.setdefault(block, {}):
                raise DatasetError(
                    f"{source}: duplicate column for {block}_{index}: {found[block][index]!r} "
                    f"and {col!r}; expected each column once"
                )
            found[block][index] = col
    if not found:
        shown = ", ".join(repr(c) for c in columns[:3]) + (", ..." if len(columns) > 3 else "")
        raise DatasetError(
            f"{source}: not a table of robot samples: no q_/qd_/tau_ columns among "
            f"{len(columns)} column(s) ({shown}); {_EXPECTED} in a header row (comma-separated)"
        )
    for block, cols in found.items():
        if 0 in cols:
            raise DatasetError(
                f"{source}: column {cols[0]}: joints are numbered from 1 in files; "
                f"expected {block}_1..{block}_k"
            )
        gaps = sorted(set(range(1, max(cols) + 1)) - set(cols))
        if gaps:
            have = ", ".join(cols[i] for i in sorted(cols))
            raise DatasetError(
                f"{source}: missing column {block}_{gaps[0]}: {block} has {have}; "
                f"expected {block}_1..{block}_{max(cols)} without gaps"
            )
    for block in REQUIRED_BLOCKS:
        if block not in found:
            raise DatasetError(f"{source}: missing column {block}_1: {_EXPECTED}")
    n = len(found["q"])
    for block in JOINT_BLOCKS:
        k = len(found.get(block, ()))
        if block in found and k < n:
            raise DatasetError(
                f"{source}: missing column {block}_{k + 1}: {_EXPECTED} with one n; "
                f"q has n = {n} (q_1..q_{n}) but {block} has {k} column(s)"
            )
        if k > n:
            raise DatasetError(
                f"{source}: inconsistent joint count: column {block}_{k} has no q_{k}; "
                f"q has n = {n} (q_1..q_{n}) but {block} has {k} columns; every joint block needs n"
            )
    if "x" in found and "x_des" in found and len(found["x"]) != len(found["x_des"]):
        raise DatasetError(
            f"{source}: inconsistent task dimension: x has m = {len(found['x'])} columns but "
            f"x_des has {len(found['x_des'])}; expected x_des_1..x_des_{len(found['x'])}"
        )
    layout = {"t": ["t"]} if "t" in columns else {}
    for block in BLOCKS:
        if block in found:
            layout[block] = [found[block][i] for i in sorted(found[block])]
    return layout


def _to_float(col: pd.Series, name: str, source: str, finite: bool = True) -> np.ndarray:
    """Column as float64 ``(N,)``; raise naming the first non-numeric (or non-finite) row."""
    if pd.api.types.is_bool_dtype(col) or pd.api.types.is_complex_dtype(col):
        raise DatasetError(f"{source}: column {name} has dtype {col.dtype}; expected real numbers")
    if not pd.api.types.is_numeric_dtype(col):
        numeric = pd.to_numeric(col, errors="coerce")
        bad = np.flatnonzero((numeric.isna() & col.notna()).to_numpy())
        if bad.size:
            i = int(bad[0])
            raise DatasetError(
                f"{source}: column {name} has a non-numeric value {col.iloc[i]!r} at row {i} "
                f"(0-based); expected numbers only: fix or drop that row"
            )
        col = numeric
    values = col.to_numpy(dtype=np.float64, na_value=np.nan, copy=True)
    if finite:
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            i = int(bad[0])
            what = "NaN (or an empty cell)" if np.isnan(values[i]) else f"{values[i]}"
            raise DatasetError(
                f"{source}: column {name} has {what} at row {i} (0-based); "
                f"expected finite numbers: fill or drop the bad rows"
            )
    return values


def _check_time(t: np.ndarray, frame: pd.DataFrame, source: str) -> None:
    """``t`` strictly increasing, except where the ``trajectory`` label changes."""
    dt = np.diff(t)
    bad = dt <= 0
    if SEGMENT_COLUMN in frame.columns:
        label = frame[SEGMENT_COLUMN]
        bad &= ~label.ne(label.shift()).to_numpy()[1:]
    rows = np.flatnonzero(bad)
    if rows.size:
        i = int(rows[0]) + 1
        how = "repeats" if t[i] == t[i - 1] else "is less than"
        raise DatasetError(
            f"{source}: column t is not strictly monotonic at row {i} (0-based): "
            f"t = {float(t[i])!r} {how} the previous {float(t[i - 1])!r}; expected strictly increasing "
            f"time stamps: sort the rows and drop repeats"
        )


def _validate(frame: Any, source: str) -> tuple[pd.DataFrame, dict[str, list[str]]]:
    if not isinstance(frame, pd.DataFrame):
        raise DatasetError(f"{source}: expected a pandas DataFrame, got {type(frame).__name__}")
    columns = [str(c) for c in frame.columns]
    names = pd.Index(columns)
    if names.has_duplicates:
        dup = names[names.duplicated()][0]
        raise DatasetError(
            f"{source}: duplicate column {dup} (appears {columns.count(dup)} times); "
            f"expected each column once: rename or drop the copies"
        )
    layout = _layout(columns, source)
    if len(frame) == 0:
        raise DatasetError(
            f"{source}: empty table: a header but no data rows; expected one row per sample"
        )
    out = frame.copy()
    out.columns = columns
    out = out.reset_index(drop=True)
    for cols in layout.values():
        for col in cols:
            out[col] = _to_float(out[col], col, source)
    if "t" in layout:
        _check_time(out["t"].to_numpy(), out, source)
    return out, layout


def validate_frame(frame: pd.DataFrame, source: str = "frame") -> pd.DataFrame:
    """Check a table of samples against the dataset contract.

    Parameters
    ----------
    frame : one row per sample, columns as in the module docstring.
    source : how messages name the table (a file path when reading).

    Returns
    -------
    A copy with a fresh ``RangeIndex`` and ``t`` and every block column as float64;
    other columns unchanged.

    Raises
    ------
    DatasetError : not a table of samples, duplicated, missing or inconsistent columns
        (joint count, gaps), no rows, non-numeric, NaN or inf values, ``t`` not strictly
        increasing.
    """
    return _validate(frame, source)[0]


def _jsonable(meta: Mapping[str, Any] | None, source: str) -> dict[str, Any]:
    """Deep copy of ``meta`` as plain JSON types (numpy scalars/arrays and paths converted)."""
    if meta is None:
        return {}
    if not isinstance(meta, Mapping):
        raise DatasetError(f"{source}: meta must be a dict, got {type(meta).__name__}")

    def default(obj: Any) -> Any:
        if isinstance(obj, np.generic):
            return obj.item()
        if isinstance(obj, np.ndarray):
            return obj.tolist()
        if isinstance(obj, (Path, os.PathLike)):
            return os.fspath(obj)
        if isinstance(obj, (set, frozenset)):
            return sorted(obj)
        raise TypeError(f"{type(obj).__name__} is not JSON-serialisable")

    try:
        return json.loads(json.dumps(dict(meta), default=default, allow_nan=False))
    except (TypeError, ValueError) as exc:
        raise DatasetError(
            f"{source}: metadata must be JSON-serialisable (finite numbers, strings, lists, "
            f"dicts): {exc}"
        ) from None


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
    validates a DataFrame.  Array properties return fresh float64 copies, time-major:
    ``t`` ``(N,)`` [s]; ``q``, ``q_des`` ``(N, n)`` [rad]; ``qd`` [rad/s]; ``qdd``
    [rad/s^2]; ``tau`` [N m]; ``x``, ``x_des`` ``(N, m)`` [m].  Optional ones are
    ``None`` when absent.  Column ``q_1`` is array column ``q[:, 0]``.
    """

    def __init__(
        self,
        frame: pd.DataFrame,
        meta: Mapping[str, Any] | None = None,
        *,
        path: str | os.PathLike | None = None,
        source: str | None = None,
    ):
        self._path = Path(path) if path is not None else None
        self._source = source or (str(self._path) if self._path else "dataset")
        self._frame, self._layout = _validate(frame, self._source)
        self._meta = _jsonable(meta, self._source)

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
            if name in ("t", *blocks) or _BLOCK_RE.match(name):
                raise DatasetError(f"{source}: extra column {name!r} is a standard column; "
                                   f"pass it as its own argument")
            columns.update(_column_block(name, values, N, source))
        return cls(pd.DataFrame(columns), meta, source=source)

    # -- sizes and metadata
    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self._layout["q"])

    @property
    def N(self) -> int:
        """Number of samples."""
        return len(self._frame)

    @property
    def m(self) -> int:
        """Task-space dimension (columns of ``x`` or ``x_des``), 0 if absent."""
        return len(self._layout.get("x", self._layout.get("x_des", ())))

    def __len__(self) -> int:
        return self.N

    @property
    def columns(self) -> list[str]:
        """All column names, in file order."""
        return list(self._frame.columns)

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
        return self._frame[cols].to_numpy(dtype=np.float64, copy=True)

    @property
    def t(self) -> np.ndarray | None:
        """Time stamps ``(N,)`` [s], or None."""
        return self._frame["t"].to_numpy(dtype=np.float64, copy=True) if "t" in self._layout else None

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
        if SEGMENT_COLUMN not in self._frame.columns:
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
        return name in self._frame.columns

    def true(self, name: str) -> np.ndarray:
        """Ground truth ``true_<name>_1..k`` as ``(N, k)``, or the single column
        ``true_<name>`` as ``(N,)``, float64 (NaN allowed).  Raises DatasetError if absent."""
        pattern = re.compile(rf"^true_{re.escape(name)}_(\d+)$")
        found = sorted((int(m[1]), c) for c in self._frame.columns if (m := pattern.match(c)))
        if found:
            cols = [c for _, c in found]
            return np.column_stack([_to_float(self._frame[c], c, self._source, False) for c in cols])
        col = f"true_{name}"
        if col in self._frame.columns:
            return _to_float(self._frame[col], col, self._source, finite=False)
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
        return Dataset(self._frame.iloc[np.flatnonzero(rows) if rows.dtype == bool else rows], self._meta,
                       source=self._source)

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
        layout = _layout([str(c) for c in frame.columns], self._source)
        standard = [c for cols in layout.values() for c in cols]
        order = standard + [c for c in frame.columns if c not in set(standard)]
        return Dataset(frame[order], self._meta, source=self._source)

    # -- files
    def write(self, path: str | os.PathLike) -> Path:
        """Write to ``path`` (format from the suffix); atomic; returns the Path.

        CSV floats are written in shortest round-trip form (reading gives bit-identical
        values); metadata goes to ``<file>.meta.json`` (CSV) or the Parquet key ``mfid``,
        with ``mfid_version`` added when absent.  Each file is written to a temporary
        file in the same directory and moved into place with ``os.replace``: on failure
        no partial file is left and an existing target is unchanged.
        """
        path = Path(path)
        kind = _format(path)
        meta = {**self._meta}
        meta.setdefault("mfid_version", __version__)
        text = json.dumps(meta, indent=2) + "\n"
        staged: list[tuple[Path, Path]] = []
        try:
            if kind == "csv":
                compression = "gzip" if path.name.lower().endswith(".gz") else None
                staged.append((_stage(path, lambda tmp: self._frame.to_csv(
                    tmp, index=False, compression=compression)), path))
                meta_path = sidecar_path(path)
                staged.append((_stage(meta_path, lambda tmp: _write_sidecar(tmp, text)), meta_path))
            else:
                table = pa.Table.from_pandas(self._frame, preserve_index=False)
                table = table.replace_schema_metadata(
                    {**(table.schema.metadata or {}), META_KEY: text.encode()})
                staged.append((_stage(path, lambda tmp: pq.write_table(table, tmp)), path))
            for tmp, target in staged:
                os.replace(tmp, target)
        except OSError as exc:
            raise DatasetError(f"cannot write {path}: {exc.strerror or exc}") from None
        finally:
            for tmp, _ in staged:
                tmp.unlink(missing_ok=True)
        return path


def _write_sidecar(tmp: Path, text: str) -> None:
    with open(tmp, "w", encoding="utf-8") as f:
        f.write(text)


def _stage(target: Path, writer: Callable[[Path], Any]) -> Path:
    """Run ``writer`` on a new temporary file next to ``target``; return its path.

    The temporary file is removed if ``writer`` raises.
    """
    tmp = target.with_name(f".{target.name}.{secrets.token_hex(4)}.tmp")
    open(tmp, "xb").close()  # exclusive create; honours the umask (unlike mkstemp)
    try:
        writer(tmp)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return tmp


# ----------------------------------------------------------------------------- reading
def _csv_header(path: Path) -> list[str]:
    """The raw header row (pandas renames duplicated names, so read it ourselves)."""
    opener = gzip.open if path.name.lower().endswith(".gz") else open
    with opener(path, "rt", encoding="utf-8", newline="") as f:
        for line in f:
            if line.strip():
                return next(csv.reader([line]))
    return []


def _read_csv(path: Path) -> tuple[pd.DataFrame, dict[str, Any]]:
    try:
        header = _csv_header(path)
    except (UnicodeDecodeError, gzip.BadGzipFile, EOFError, csv.Error) as exc:
        raise DatasetError(
            f"{path}: not a table: cannot read it as UTF-8 CSV text ({type(exc).__name__}); "
            f"{_EXPECTED} in a comma-separated header row"
        ) from None
    if not header:
        raise DatasetError(f"{path}: empty file: no header and no rows; {_EXPECTED} "
                           f"in a header row, then one row per sample")
    dups = sorted({c for c in header if header.count(c) > 1})
    if dups:
        raise DatasetError(f"{path}: duplicate column {dups[0]} in the header; expected each "
                           f"column once: rename or drop the copies")
    try:
        with warnings.catch_warnings():  # too many fields in a row: refuse, do not drop data
            warnings.simplefilter("error", pd.errors.ParserWarning)
            frame = pd.read_csv(path, index_col=False)
    except pd.errors.EmptyDataError:
        raise DatasetError(f"{path}: empty file; expected a header row and one row per sample") from None
    except (pd.errors.ParserError, pd.errors.ParserWarning, UnicodeDecodeError, ValueError) as exc:
        reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        if isinstance(exc, pd.errors.ParserWarning):
            reason = "data rows have more fields than the header"
        raise DatasetError(f"{path}: not a table: {reason}; expected comma-separated rows with "
                           f"as many fields as the header") from None
    meta_path = sidecar_path(path)
    meta: dict[str, Any] = {}
    if meta_path.is_file():
        try:
            meta = json.loads(meta_path.read_text(encoding="utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise DatasetError(f"{meta_path}: invalid JSON metadata ({exc}); expected one JSON "
                               f"object, or delete the sidecar") from None
    return frame, meta


def _read_parquet(path: Path) -> tuple[pd.DataFrame, dict[str, Any]]:
    try:
        with pq.ParquetFile(path) as parquet:
            names = parquet.schema_arrow.names
            dups = sorted({c for c in names if names.count(c) > 1})
            if dups:
                raise DatasetError(f"{path}: duplicate column {dups[0]}; expected each column "
                                   f"once: rename or drop the copies")
            table = parquet.read()
    except PermissionError:
        raise
    except (pa.ArrowException, OSError) as exc:
        reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise DatasetError(f"{path}: not a table: cannot read it as Parquet ({reason}); "
                           f"expected a Parquet file written by mfid or pandas") from None
    raw = (table.schema.metadata or {}).get(META_KEY)
    meta: dict[str, Any] = {}
    if raw is not None:
        try:
            meta = json.loads(raw)
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise DatasetError(f"{path}: invalid JSON in Parquet metadata key 'mfid' ({exc}); "
                               f"expected one JSON object") from None
    return table.to_pandas(), meta


def read_dataset(path: str | os.PathLike) -> Dataset:
    """Read and validate a dataset file (``.csv``, ``.csv.gz`` or ``.parquet``).

    Metadata comes from the Parquet key ``mfid`` or the CSV sidecar
    ``<file>.meta.json``; ``{}`` when there is none.

    Raises
    ------
    DatasetError : file not found, unsupported suffix, not a table, empty, or any
        violation listed in :func:`validate_frame`; the message names the file.
    """
    path = Path(path)
    kind = _format(path)
    if not path.exists():
        raise DatasetError(f"{path}: dataset file not found; check the path")
    if not path.is_file():
        raise DatasetError(f"{path}: is not a file; expected a dataset file ({', '.join(SUFFIXES)})")
    try:
        frame, meta = _read_csv(path) if kind == "csv" else _read_parquet(path)
    except PermissionError:
        raise DatasetError(f"{path}: permission denied; make the file readable") from None
    if not isinstance(meta, dict):
        raise DatasetError(f"{path}: metadata is a JSON {type(meta).__name__}; expected a JSON object")
    return Dataset(frame, meta, path=path)
