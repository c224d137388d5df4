"""Dataset files on disk: CSV (``.csv``, ``.csv.gz``) with a JSON sidecar, or Parquet (``.parquet``).

Metadata is one JSON object: in the Parquet key-value metadata under the key ``mfid``, or in a
sidecar ``<file>.meta.json`` next to a CSV file (``log.csv.gz.meta.json``).

Writing (:func:`write_table`) goes through :func:`mfid.io.files.staged_write`: the data file and
its sidecar are written to hidden temporary files in the target folder, then renamed, sidecar
first, under an exclusive lock of the folder; readers (:func:`read_table`) open both files under
a shared lock of the folder.  So two writers of one path and a reader beside them never produce
or see the data of one write with the sidecar of another, and an interrupted write (an error,
SIGINT, SIGTERM with :func:`~mfid.io.files.install_signal_cleanup`) leaves the old pair intact and
no temporary file.  A SIGKILL between the two renames (microseconds) can leave the new sidecar
beside the old data; a SIGKILL before them leaves a hidden ``.<name>.<random>.tmp`` file, which
no reader opens (names ending in ``.tmp`` are not dataset files).

Parquet files are written with data-page CRC checksums and read with their verification, so a
damaged page is an error, not silently different numbers.  Every reading problem raises
:class:`mfid.errors.DatasetError` naming the file.
"""

from __future__ import annotations

import csv
import gzip
import io
import json
import os
import warnings
import zlib
from pathlib import Path
from typing import TYPE_CHECKING, Any, BinaryIO, Mapping

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from mfid.errors import DatasetError
from mfid.io.files import folder_lock, staged_write
from mfid.io.schema import EXPECTED, SEGMENT_COLUMN

if TYPE_CHECKING:  # pandas is imported where a table needs it: Parquet from numeric columns does not
    import pandas as pd

__all__ = ["SUFFIXES", "META_KEY", "file_format", "sidecar_path", "write_table", "read_table"]

SUFFIXES = (".csv", ".csv.gz", ".parquet")
META_KEY = b"mfid"
#: cells read as missing in numeric columns (pandas' defaults); a run label is missing only when empty,
#: so labels such as "NA" or "None" are kept as text
MISSING_CELLS = ("", "#N/A", "#N/A N/A", "#NA", "-1.#IND", "-1.#QNAN", "-NaN", "-nan", "1.#IND", "1.#QNAN",
                 "<NA>", "N/A", "NA", "NULL", "NaN", "None", "n/a", "nan", "null")


def sidecar_path(path: str | os.PathLike) -> Path:
    """Metadata sidecar of a CSV file: ``<file>.meta.json`` in the same directory.

    ``path``: the CSV file (str or path-like; the file need not exist). Returns a Path."""
    path = Path(path)
    return path.with_name(path.name + ".meta.json")


def file_format(path: Path) -> str:
    """``"csv"`` or ``"parquet"`` from the suffix; DatasetError for anything else.

    ``path``: the dataset file (a Path; ``.csv`` and ``.csv.gz`` are csv, case-insensitive)."""
    name = path.name.lower()
    for suffix, kind in ((".csv.gz", "csv"), (".csv", "csv"), (".parquet", "parquet")):
        if name.endswith(suffix):
            return kind
    raise DatasetError(
        f"{path}: unsupported file suffix {''.join(path.suffixes) or '(none)'!r}; "
        f"expected one of {', '.join(SUFFIXES)}"
    )


# ----------------------------------------------------------------------------- writing
def _write_sidecar(tmp: Path, text: str) -> None:
    with open(tmp, "w", encoding="utf-8") as f:
        f.write(text)


def _pandas_version() -> str:
    from importlib.metadata import version

    return version("pandas")


def _arrow_array(values: np.ndarray) -> pa.Array:
    """A contiguous native-order numeric numpy column as an Arrow array, built from its buffer (``pa.array``
    would import pandas to check the argument's type)."""
    if values.dtype.kind == "b":
        return pa.Array.from_buffers(pa.bool_(), len(values), [None, pa.py_buffer(np.packbits(values, bitorder="little"))])
    return pa.Array.from_buffers(pa.from_numpy_dtype(values.dtype), len(values), [None, pa.py_buffer(values)])


def _table_of_columns(columns: Mapping[str, np.ndarray]) -> pa.Table:
    """The Arrow table ``pa.Table.from_pandas(pandas.DataFrame(columns), preserve_index=False)`` makes, schema
    metadata ``pandas`` included, for numeric 1-D numpy columns (:func:`mfid.io.schema.validate_columns`),
    without pandas."""
    arrays = [_arrow_array(values) for values in columns.values()]
    table = pa.Table.from_arrays(arrays, names=list(columns))
    described = [{"name": name, "field_name": name, "pandas_type": str(values.dtype), "numpy_type": str(values.dtype),
                  "metadata": None} for name, values in columns.items()]
    pandas_meta = {"index_columns": [], "column_indexes": [], "columns": described, "attributes": {},
                   "creator": {"library": "pyarrow", "version": pa.__version__}, "pandas_version": _pandas_version()}
    return table.replace_schema_metadata({b"pandas": json.dumps(pandas_meta).encode("utf8")})


def write_table(frame: pd.DataFrame | Mapping[str, np.ndarray], meta_text: str, path: Path) -> None:
    """Write ``frame`` and its metadata JSON text to ``path`` (format from the suffix).

    ``frame``: a pandas DataFrame, or the numeric columns of a dataset built from arrays (name -> ``(N,)``
    numpy array, checked by :func:`mfid.io.schema.validate_columns`): the same file either way.
    ``meta_text``: the metadata as JSON text, written to the CSV sidecar (:func:`sidecar_path`) or to the
    Parquet schema key ``mfid``; both files of a CSV are replaced together (staged_write).
    Raises DatasetError when Parquet cannot hold a column (mixed value types in it).

    Raises OSError from the file system (the caller names the file in its own error).
    """
    columns = frame if isinstance(frame, Mapping) else None
    if file_format(path) == "csv":
        if columns is not None:
            import pandas as pd  # lazy (start-up): pandas writes the shortest round-trip floats

            frame = pd.DataFrame(columns)
        compression = "gzip" if path.name.lower().endswith(".gz") else None
        meta_path = sidecar_path(path)
        with staged_write(meta_path, path) as (tmp_meta, tmp_data):
            _write_sidecar(tmp_meta, meta_text)
            frame.to_csv(tmp_data, index=False, compression=compression)
        return
    try:
        table = _table_of_columns(columns) if columns is not None else pa.Table.from_pandas(frame, preserve_index=False)
    except (pa.ArrowInvalid, pa.ArrowTypeError) as exc:
        raise DatasetError(f"cannot write {path}: {_first_line(exc)}; Parquet holds one value type per column: "
                           f"make that column all strings or all numbers, or write CSV") from None
    table = table.replace_schema_metadata({**(table.schema.metadata or {}), META_KEY: meta_text.encode()})
    with staged_write(path) as (tmp,):
        pq.write_table(table, tmp, write_page_checksum=True)


# ----------------------------------------------------------------------------- reading
def _first_line(reason: Exception | str) -> str:
    text = str(reason).strip()
    return text.splitlines()[0] if text else type(reason).__name__


def _csv_text(path: Path, raw: bytes) -> str:
    """The file's text: gunzipped when ``.gz``, decoded as UTF-8."""
    if path.name.lower().endswith(".gz"):
        try:
            raw = gzip.decompress(raw)
        except gzip.BadGzipFile:
            raise DatasetError(
                f"{path}: not a table: not a gzip file, although the name ends in .gz; {EXPECTED} "
                f"in gzip-compressed CSV text, or rename it to .csv"
            ) from None
        except (EOFError, zlib.error) as exc:
            raise DatasetError(
                f"{path}: damaged or truncated gzip file ({_first_line(exc)}); expected a complete "
                f".csv.gz file: copy it again"
            ) from None
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError:
        raise DatasetError(
            f"{path}: not a table: cannot read it as UTF-8 CSV text; {EXPECTED} in a comma-separated header row"
        ) from None


def _parse_csv(path: Path, text: str) -> pd.DataFrame:
    import pandas as pd  # lazy (start-up)

    header: list[str] = []
    for line in io.StringIO(text, newline=""):
        if line.strip():
            try:
                header = next(csv.reader([line]))
            except csv.Error as exc:
                raise DatasetError(f"{path}: not a table: bad header row ({exc}); {EXPECTED}") from None
            break
    if not header:
        raise DatasetError(f"{path}: empty file: no header and no rows; {EXPECTED} "
                           f"in a header row, then one row per sample")
    dups = sorted({c for c in header if header.count(c) > 1})
    if dups:
        raise DatasetError(f"{path}: duplicate column {dups[0]} in the header; expected each "
                           f"column once: rename or drop the copies")
    try:
        with warnings.catch_warnings():  # too many fields in a row: refuse, do not drop data
            warnings.simplefilter("error", pd.errors.ParserWarning)
            missing = {c: (list(MISSING_CELLS) if c != SEGMENT_COLUMN else [""]) for c in header}
            return pd.read_csv(io.StringIO(text), index_col=False, keep_default_na=False, na_values=missing)
    except pd.errors.EmptyDataError:
        raise DatasetError(f"{path}: empty file; expected a header row and one row per sample") from None
    except (pd.errors.ParserError, pd.errors.ParserWarning, ValueError, OverflowError) as exc:
        reason = _first_line(exc)
        if isinstance(exc, pd.errors.ParserWarning):
            reason = "data rows have more fields than the header"
        raise DatasetError(f"{path}: not a table: {reason}; expected comma-separated rows with "
                           f"as many fields as the header") from None


def _sidecar(meta_path: Path, f: BinaryIO | None) -> Any:
    if f is None:
        return {}
    try:
        return json.loads(f.read().decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DatasetError(f"{meta_path}: invalid JSON metadata ({exc}); expected one JSON "
                           f"object, or delete the sidecar") from None


def _read_csv(path: Path) -> tuple[pd.DataFrame, Any]:
    meta_path = sidecar_path(path)
    with folder_lock(path.parent, shared=True):  # both files of one write, never a mix
        data = open(path, "rb")
        try:
            side = open(meta_path, "rb") if meta_path.is_file() else None
        except FileNotFoundError:
            side = None
    with data:
        raw = data.read()
    if side is not None:
        with side:
            meta = _sidecar(meta_path, side)
    else:
        meta = {}
    return _parse_csv(path, _csv_text(path, raw)), meta


def _read_parquet(path: Path) -> tuple[pd.DataFrame, Any]:
    try:
        with pq.ParquetFile(path, page_checksum_verification=True) as parquet:
            names = parquet.schema_arrow.names
            dups = sorted({c for c in names if names.count(c) > 1})
            if dups:
                raise DatasetError(f"{path}: duplicate column {dups[0]}; expected each column "
                                   f"once: rename or drop the copies")
            table = parquet.read()
    except PermissionError:
        raise
    except (pa.ArrowException, OSError) as exc:
        reason = _first_line(exc)
        if "checksum" in reason.lower() or "crc" in reason.lower():
            raise DatasetError(f"{path}: damaged Parquet file: a data page fails its checksum ({reason}); "
                               f"the file changed after it was written: copy it again") from None
        raise DatasetError(f"{path}: not a table: cannot read it as Parquet ({reason}); "
                           f"expected a Parquet file written by mfid or pandas") from None
    raw = (table.schema.metadata or {}).get(META_KEY)
    meta: Any = {}
    if raw is not None:
        try:
            meta = json.loads(raw)
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise DatasetError(f"{path}: invalid JSON in Parquet metadata key 'mfid' ({exc}); "
                               f"expected one JSON object") from None
    return table.to_pandas(), meta


def read_table(path: Path) -> tuple[pd.DataFrame, dict[str, Any]]:
    """``(frame, meta)`` of a dataset file, unchecked beyond the file format.

    ``path``: the file (a Path; ``.csv``, ``.csv.gz`` or ``.parquet``); ``meta`` is ``{}`` without metadata.

    Raises DatasetError (not found, not a file, unsupported suffix, permission denied, damaged
    gzip or Parquet page, not a table, metadata not a JSON object), naming the file.
    """
    kind = file_format(path)
    if not path.exists():
        raise DatasetError(f"{path}: dataset file not found; check the path")
    if not path.is_file():
        raise DatasetError(f"{path}: is not a file; expected a dataset file ({', '.join(SUFFIXES)})")
    try:
        frame, meta = _read_csv(path) if kind == "csv" else _read_parquet(path)
    except PermissionError:
        raise DatasetError(f"{path}: permission denied; make the file readable") from None
    except IsADirectoryError:
        raise DatasetError(f"{sidecar_path(path)}: the sidecar is a folder; expected a JSON file") from None
    if not isinstance(meta, dict):
        raise DatasetError(f"{path}: metadata is a JSON {type(meta).__name__}; expected a JSON object")
    return frame, meta
