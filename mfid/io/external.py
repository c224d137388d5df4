"""Import of external logs with a column mapping: someone else's CSV/Parquet into a Dataset.

    ds = import_table("robot_log.csv", columns={"t": "time_ms", "q_1": "pos0", "qd_1": "vel0", "tau_1": "eff0"},
                      scale={"t": 1e-3}, meta={"robot": "ur5", "source": "real"})

`columns` maps mfid column names (design.md, section 4) to the file's column names; a block may also be
given as a prefix pattern, e.g. {"q": "pos{j}"} with j = 0, 1, ... (or "pos{j1}" for 1, 2, ...).
`scale` multiplies a column or a whole block (degrees -> radians: {"q": pi/180}).  The result goes
through the same schema checks as `read_dataset`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from mfid.errors import DatasetError
from mfid.io.dataset import BLOCKS, Dataset

__all__ = ["import_table"]


def _read_any(path: Path) -> pd.DataFrame:
    if not path.is_file():
        raise DatasetError(f"{path}: file not found; check the path")
    try:
        if path.suffix == ".parquet":
            return pd.read_parquet(path)
        return pd.read_csv(path, sep=None, engine="python") if path.suffix in (".txt", ".tsv") else pd.read_csv(path)
    except (ValueError, UnicodeDecodeError, pd.errors.ParserError, OSError) as exc:
        raise DatasetError(f"{path}: cannot read this file as a table ({' '.join(str(exc).split())[:160]})") from exc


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
    """Read an external table, rename and scale its columns, and return a checked Dataset."""
    path = Path(path)
    frame = _read_any(path)
    mapping = _expand(columns, frame, path)
    data = {}
    for ours, theirs in mapping.items():
        values = pd.to_numeric(frame[theirs], errors="coerce").to_numpy(dtype=float)
        factor = 1.0
        if scale:
            block = ours.rsplit("_", 1)[0] if ours[-1].isdigit() else ours
            factor = scale.get(ours, scale.get(block, 1.0))
        data[ours] = values * factor
    out = pd.DataFrame(data)
    return Dataset(out, dict(meta or {}, imported_from=str(path), column_mapping=mapping), source=str(path))
