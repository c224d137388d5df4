"""The first table importer, :func:`import_table`, kept for its callers.

New code should use :func:`mfid.io.importers.import_log` (``mfid import`` on the command line): its
column map runs source -> mfid like ``pandas.rename``, and it also reads headerless files,
list-valued columns, joint names, ROS bags and MCAP files, and declared units.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from mfid.errors import DatasetError
from mfid.io.dataset import BLOCKS, SEGMENT_COLUMN, Dataset, validate_frame
from mfid.io.importers import read_table

__all__ = ["import_table"]


def _expand(columns: dict, frame: pd.DataFrame, path: Path) -> dict[str, str]:
    out = {}
    for ours, theirs in columns.items():
        if ours in BLOCKS and ("{j}" in theirs or "{j1}" in theirs):
            j = 0
            while True:
                name = theirs.format(j=j, j1=j + 1)
                if name not in frame.columns:
                    break
                out[f"{ours}_{j + 1}"] = name
                j += 1
            if j == 0:
                raise DatasetError(f"{path}: no column matches the pattern {theirs!r} for block {ours}")
        else:
            out[ours] = theirs
    missing = [theirs for theirs in out.values() if theirs not in frame.columns]
    if missing:
        raise DatasetError(f"{path}: column(s) {', '.join(missing)} not found; the file has "
                           f"{', '.join(map(str, frame.columns[:20]))}")
    return out


def import_table(path, columns: dict, *, scale: dict | None = None, meta: dict | None = None) -> Dataset:
    """Read an external table, rename and scale its columns, and return a checked Dataset.

    ``ds = import_table("log.csv", {"t": "time_ms", "q": "pos{j}", "qd": "vel{j}", "tau": "eff{j}"},
    scale={"t": 1e-3, "q": math.pi / 180}, meta={"robot": "ur5"})``

    Parameters
    ----------
    path : a CSV (``.csv``, ``.csv.gz``), TSV/text (``.tsv``, ``.txt``, separator sniffed) or
        Parquet file with a header row.
    columns : **mfid name -> source name** (the opposite direction of ``pandas.rename`` and of
        :func:`mfid.io.importers.import_log`).  A key is a column (``"t"``, ``"q_1"``,
        ``"trajectory"``) or a block (``"q"``, ``"qd"``, ``"qdd"``, ``"tau"``, ``"x"``, ``"x_des"``,
        ``"q_des"``) whose value is a pattern: ``"pos{j}"`` takes ``pos0, pos1, ...`` as joints
        1, 2, ... and ``"pos{j1}"`` takes ``pos1, pos2, ...``; a pattern stops at the first missing number.
        Only mapped columns are kept.
    scale : factor per mfid column or block, applied after reading: ``{"t": 1e-3}`` for ms,
        ``{"q": math.pi / 180}`` for degrees.  Unscaled columns are taken as SI.
    meta : metadata for the dataset; ``imported_from`` and ``column_mapping`` are added.

    Returns
    -------
    A Dataset, checked like :func:`mfid.io.dataset.read_dataset`; a ``trajectory`` column keeps its
    labels (strings stay strings).

    Raises
    ------
    DatasetError : missing or unreadable file, a pattern matching no column, absent source columns
        (listing the file's), or any schema violation (non-numeric, NaN, non-increasing ``t``, ...).
    """
    path = Path(path)
    frame = read_table(path)
    mapping = _expand(columns, frame, path)
    out = validate_frame(pd.DataFrame({ours: frame[theirs].to_numpy() for ours, theirs in mapping.items()}),
                         str(path))  # numbers checked (naming the row) before scaling; labels untouched
    for ours in mapping:
        if scale and ours != SEGMENT_COLUMN:
            block = ours.rsplit("_", 1)[0] if ours[-1].isdigit() else ours
            out[ours] = out[ours] * scale.get(ours, scale.get(block, 1.0))
    return Dataset(out, dict(meta or {}, imported_from=str(path), column_mapping=mapping), source=str(path))
