"""The dataset contract as checks: column layout, values, time stamps, run labels and metadata.

One row per sample.  Columns (design.md, section 4, a contract):

=============  ========  =========  ==========================================
column         shape     unit       notes
=============  ========  =========  ==========================================
``t``          (N,)      s          optional; strictly increasing
``q_1..q_n``   (N, n)    rad        required (m for prismatic joints)
``qd_i``       (N, n)    rad/s      required
``qdd_i``      (N, n)    rad/s^2    optional (derive it from ``q``/``qd``)
``tau_i``      (N, n)    N m        required, unless ``current_i`` is given
``current_k``  (N, n)    A          optional motor currents (motor k), for drive-gain fits
``x_1..x_m``   (N, m)    m          optional task-space position
``x_des_i``    (N, m)    m          optional task-space target
``q_des_i``    (N, n)    rad        optional joint target
``true_*``     any       SI         ground truth for analysis only
=============  ========  =========  ==========================================

Joints are numbered from 1 in columns and from 0 in arrays; arrays are time-major.
Only ``<block>_<integer>`` names belong to a block (``tau_inertial_1`` is an extra
column).  Any other column is kept and ignored.  A log made of several runs may carry a
``trajectory`` column (a run label, string or integer, never empty); ``t`` may then restart
where the label changes.  Every value of ``t`` and of the blocks is finite and at most
:data:`MAX_MAGNITUDE` in magnitude (SI values of an arm never come near it; products of
larger ones overflow).

Metadata is one JSON object.  Keys mfid reads are checked: ``dt`` a positive finite number
of seconds that agrees with the steps of ``t`` (within :data:`DT_TOLERANCE`), ``tau_hold``
one of :data:`TAU_HOLD_VALUES`, ``n`` the joint count of the columns.

Every violation raises :class:`mfid.errors.DatasetError` with a one-line message naming the
source, the column (or metadata key) and the 0-based row, what was expected and how to fix it.
"""

from __future__ import annotations

import json
import math
import re
from typing import TYPE_CHECKING, Any, Mapping

import numpy as np

from mfid.errors import DatasetError
from mfid.io.files import jsonable

if TYPE_CHECKING:  # pandas is imported where a table needs it (CLI start-up: collect writes arrays)
    import pandas as pd

__all__ = [
    "BLOCKS",
    "REQUIRED_BLOCKS",
    "JOINT_BLOCKS",
    "TASK_BLOCKS",
    "SEGMENT_COLUMN",
    "CURRENT_BLOCK",
    "TAU_HOLD_META",
    "TAU_HOLD_VALUES",
    "MAX_MAGNITUDE",
    "DT_TOLERANCE",
    "BLOCK_RE",
    "EXPECTED",
    "layout",
    "to_float",
    "validate",
    "validate_frame",
    "validate_columns",
    "clean_meta",
    "check_meta",
]

BLOCKS = ("q", "qd", "qdd", "tau", "x", "x_des", "q_des")
"""Column blocks in canonical order; each is ``<block>_1..<block>_k`` (Dataset has one property per block)."""
REQUIRED_BLOCKS = ("q", "qd", "tau")
#: motor currents [A], one column per motor (as many motors as joints); a log may give them instead of tau.
#: Checked and laid out like a block (``layout(...)["current"]``), but not in BLOCKS (no Dataset property):
#: read them with :func:`mfid.identification.drives.dataset_currents`
CURRENT_BLOCK = "current"
JOINT_BLOCKS = ("q", "qd", "qdd", "tau", "current", "q_des")  # n columns each
TASK_BLOCKS = ("x", "x_des")  # m columns each
SEGMENT_COLUMN = "trajectory"
"""Optional run label: ``t`` may restart only where this column changes value."""
#: metadata key saying how the logged torque relates to time: "zoh" means tau_k was held constant
#: over [t_k, t_k + dt) (a simulated digital controller); absent for measured torques
TAU_HOLD_META = "tau_hold"
TAU_HOLD_VALUES = ("zoh",)
#: largest magnitude accepted in t and the blocks (SI units)
MAX_MAGNITUDE = 1e12
#: relative disagreement allowed between metadata dt and the median step of t
DT_TOLERANCE = 0.01

BLOCK_RE = re.compile(r"^(q_des|x_des|qdd|qd|q|tau|current|x)_(\d+)$")
EXPECTED = "expected q_1..q_n, qd_1..qd_n, tau_1..tau_n"


def layout(columns: list[str], source: str) -> dict[str, list[str]]:
    """Map ``"t"`` and each present block to its column names, ordered by joint.

    ``columns``: the table's column names, in file order; ``source``: how messages name the table.
    Raises DatasetError for no q_/qd_/tau_ columns, a duplicated joint column, joints numbered from 0,
    gaps in a block, a missing required block (q, qd, tau) or a block with fewer joints than q."""
    found: dict[str, dict[int, str]] = {}
    for col in columns:
        match = BLOCK_RE.match(col)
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
            f"{len(columns)} column(s) ({shown}); {EXPECTED} in a header row (comma-separated)"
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
        if block not in found and not (block == "tau" and CURRENT_BLOCK in found):
            raise DatasetError(f"{source}: missing column {block}_1: {EXPECTED}")
    n = len(found["q"])
    for block in JOINT_BLOCKS:
        k = len(found.get(block, ()))
        if block in found and k < n:
            raise DatasetError(
                f"{source}: missing column {block}_{k + 1}: {EXPECTED} with one n; "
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
    out = {"t": ["t"]} if "t" in columns else {}
    for block in BLOCKS + (CURRENT_BLOCK,):
        if block in found:
            out[block] = [found[block][i] for i in sorted(found[block])]
    return out


def to_float(col: pd.Series, name: str, source: str, finite: bool = True) -> np.ndarray:
    """Column as float64 ``(N,)``; raise naming the first non-numeric, non-finite or (with
    ``finite``) out-of-range row (``|value| > MAX_MAGNITUDE``).

    ``col``: the column, any dtype (text is parsed as numbers); ``name``: the column name and ``source``
    the table's name, both for messages. Raises DatasetError for bool or complex dtypes, a non-numeric
    cell, and (``finite=True``) NaN, an empty cell, inf or a magnitude above MAX_MAGNITUDE."""
    import pandas as pd  # lazy (start-up)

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
        _check_finite(values, name, source)
    return values


def _check_finite(values: np.ndarray, name: str, source: str) -> None:
    """Raise naming the first NaN, inf or out-of-range (``|value| > MAX_MAGNITUDE``) row of a float column."""
    bad = np.flatnonzero(~(np.abs(values) <= MAX_MAGNITUDE))
    if not bad.size:
        return
    i = int(bad[0])
    if np.isnan(values[i]):
        what, fix = "NaN (or an empty cell)", "fill or drop the bad rows"
    elif np.isinf(values[i]):
        what, fix = f"{values[i]}", "fill or drop the bad rows"
    else:
        what = f"{values[i]:.6g}, beyond +-{MAX_MAGNITUDE:g}"
        fix = "no arm reaches such a value in SI units: fix the units or drop the row"
    raise DatasetError(
        f"{source}: column {name} has {what} at row {i} (0-based); "
        f"expected finite numbers: {fix}"
    )


def _check_time(t: np.ndarray, frame: pd.DataFrame | None, source: str) -> None:
    """``t`` strictly increasing, except where the ``trajectory`` label of ``frame`` changes (None: no label)."""
    dt = np.diff(t)
    bad = dt <= 0
    if frame is not None and SEGMENT_COLUMN in frame.columns:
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


def _check_labels(frame: pd.DataFrame, source: str) -> None:
    """The run label column: no empty labels (each would silently start its own run)."""
    if SEGMENT_COLUMN not in frame.columns:
        return
    missing = np.flatnonzero(frame[SEGMENT_COLUMN].isna().to_numpy())
    if missing.size:
        raise DatasetError(
            f"{source}: column {SEGMENT_COLUMN} has an empty label at row {int(missing[0])} (0-based); "
            f"expected a run label (string or integer) on every row: fill it or drop the column"
        )


def validate(frame: Any, source: str) -> tuple[pd.DataFrame, dict[str, list[str]]]:
    """``(checked copy, layout)`` of a table; see :func:`validate_frame`.

    ``frame``: a pandas DataFrame (anything else raises DatasetError); ``source``: how messages name it.
    The layout maps ``"t"`` and each block to its columns (:func:`layout`). Raises DatasetError as
    listed in :func:`validate_frame`."""
    import pandas as pd  # lazy (start-up)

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
    found = layout(columns, source)
    if len(frame) == 0:
        raise DatasetError(
            f"{source}: empty table: a header but no data rows; expected one row per sample"
        )
    out = frame.copy()
    out.columns = columns
    out = out.reset_index(drop=True)
    for cols in found.values():
        for col in cols:
            out[col] = to_float(out[col], col, source)
    _check_labels(out, source)
    if "t" in found:
        _check_time(out["t"].to_numpy(), out, source)
    return out, found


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
        (joint count, gaps), no rows, non-numeric, NaN, inf or out-of-range values, ``t`` not
        strictly increasing, an empty ``trajectory`` label.
    """
    return validate(frame, source)[0]


def validate_columns(columns: Mapping[str, np.ndarray], source: str) -> tuple[dict, dict] | None:
    """``(checked columns, layout)`` of a table given as numeric numpy columns, the checks of :func:`validate`
    without pandas; None when the table needs pandas' checks (then call :func:`validate` on a DataFrame).

    ``columns``: column name -> ``(N,)`` array, in table order; ``source``: how messages name the table.
    Only tables of real, integer or boolean 1-D numpy arrays of one length, without a run label column, and
    with real-valued block columns, are checked here.  The checked copy has ``t`` and every block column
    as contiguous float64 and the other columns as contiguous native-order copies of their own dtype (the
    values ``validate(pandas.DataFrame(columns))`` holds).  Raises DatasetError as listed in :func:`validate_frame`.
    """
    arrays = list(columns.values())
    if (not arrays or SEGMENT_COLUMN in columns or any(not isinstance(a, np.ndarray) or a.ndim != 1
                                                       or a.dtype.kind not in "fiub" for a in arrays)
            or len({a.shape[0] for a in arrays}) != 1):
        return None
    names = [str(c) for c in columns]
    found = layout(names, source)
    if any(columns[c].dtype.kind == "b" for cols in found.values() for c in cols):
        return None  # validate names the bool block column
    if arrays[0].shape[0] == 0:
        raise DatasetError(
            f"{source}: empty table: a header but no data rows; expected one row per sample"
        )
    standard = {c for cols in found.values() for c in cols}
    out = {name: np.array(values, dtype=np.float64 if name in standard else values.dtype.newbyteorder("="), order="C")
           for name, values in zip(names, arrays)}
    for cols in found.values():  # in validate's order: the same column is named first
        for col in cols:
            _check_finite(out[col], col, source)
    if "t" in found:
        _check_time(out["t"], None, source)
    return out, found


def clean_meta(meta: Mapping[str, Any] | None, source: str) -> dict[str, Any]:
    """Deep copy of ``meta`` as plain JSON types (numpy values, paths and sets converted by
    :func:`mfid.io.files.jsonable`).  Raises DatasetError for a non-mapping, a NaN or infinite
    float, or a value JSON cannot hold.  ``meta``: a mapping or None (-> ``{}``); ``source``: how
    messages name the table."""
    if meta is None:
        return {}
    if not isinstance(meta, Mapping):
        raise DatasetError(f"{source}: meta must be a dict, got {type(meta).__name__}")
    try:
        return json.loads(json.dumps(dict(meta), default=jsonable, allow_nan=False))
    except (TypeError, ValueError) as exc:
        raise DatasetError(
            f"{source}: metadata must be JSON-serialisable (finite numbers, strings, lists, "
            f"dicts): {exc}"
        ) from None


def _median_step(t: np.ndarray) -> float | None:
    steps = np.diff(t)
    steps = steps[steps > 0]  # a run label change may restart t
    return float(np.median(steps)) if steps.size else None


def check_meta(meta: Mapping[str, Any], source: str, *, n: int | None = None, t: np.ndarray | None = None) -> None:
    """Check the metadata keys mfid reads (``dt``, ``tau_hold``, ``n``) against the table.

    ``meta``: the cleaned metadata (:func:`clean_meta`); ``source``: how messages name the table;
    ``n`` is the column joint count and ``t`` ``(N,)`` [s] the time stamps, when known.
    Raises DatasetError naming the key: ``dt`` not a number, not finite, <= 0, or more than
    :data:`DT_TOLERANCE` (relative) away from the median step of ``t``; ``tau_hold`` not one of
    :data:`TAU_HOLD_VALUES`; ``n`` not the number of q columns.
    """
    if "dt" in meta and meta["dt"] is not None:
        dt = meta["dt"]
        if isinstance(dt, bool) or not isinstance(dt, (int, float)):
            raise DatasetError(
                f"{source}: metadata dt is {dt!r} ({type(dt).__name__}); expected the sample time as "
                f"a positive JSON number of seconds, e.g. 0.001"
            )
        if not (math.isfinite(dt) and dt > 0):
            raise DatasetError(
                f"{source}: metadata dt = {dt!r}; expected the sample time as a positive finite number "
                f"of seconds, e.g. 0.001: fix the sidecar or Parquet metadata"
            )
        step = None if t is None else _median_step(t)
        if step is not None and abs(step - dt) > DT_TOLERANCE * dt:
            raise DatasetError(
                f"{source}: metadata dt = {dt!r} s contradicts column t, whose median step is {step:.6g} s; "
                f"expected them to agree within {100 * DT_TOLERANCE:g} %: correct dt or remove it"
            )
    if TAU_HOLD_META in meta and meta[TAU_HOLD_META] is not None:
        value = meta[TAU_HOLD_META]
        if value not in TAU_HOLD_VALUES:
            raise DatasetError(
                f"{source}: metadata {TAU_HOLD_META} = {value!r} is unknown; expected "
                f"{' or '.join(repr(v) for v in TAU_HOLD_VALUES)} (torque held over each step) or no key"
            )
    if n is not None and "n" in meta and meta["n"] is not None:
        if isinstance(meta["n"], bool) or not isinstance(meta["n"], int) or meta["n"] != n:
            raise DatasetError(
                f"{source}: metadata n = {meta['n']!r} but the columns describe n = {n} joints "
                f"(q_1..q_{n}); fix or remove the metadata key n"
            )
