"""Per-row joint states with names (ROS ``sensor_msgs/JointState`` style) -> ``(N, n)`` arrays.

A joint-state record is one row (a table row or a bag message) carrying a list of joint names and,
per field (``q``, ``qd``, ``tau``, ...), one value per name in the same order.  The order of names
may change from row to row; rows may carry joints the caller does not want (gripper fingers).
:func:`stack_by_name` selects and orders the joints by name; :func:`stack_unnamed` stacks rows
without names (every row the same length).  :func:`parse_cells` reads list-valued table cells
(Python lists, numpy arrays, or text such as ``"[0.1, 0.2]"``, ``"(0.1 0.2)"``, ``"['j1', 'j2']"``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

from mfid.errors import DatasetError

__all__ = ["Stacked", "parse_cells", "stack_by_name", "stack_unnamed"]


@dataclass
class Stacked:
    """Result of stacking joint-state records.

    ``blocks`` maps a field to its ``(N_kept, n)`` float64 array (joints in ``joint_names`` order);
    ``keep`` is the boolean mask ``(N,)`` of the input rows used (rows carrying none of the selected
    joints are left out); ``dropped`` lists joint names present in the rows but not selected.
    """

    blocks: dict[str, np.ndarray]
    joint_names: list[str] | None
    keep: np.ndarray
    dropped: list[str]


def _split_text(text: str) -> list[str]:
    body = text.strip()
    if body[:1] in "[(" and body[-1:] in "])":
        body = body[1:-1]
    parts = body.split(",") if "," in body else body.split()
    return [p.strip().strip("'\"") for p in parts if p.strip()]


def parse_cells(values: Sequence[Any], column: str, source: str, *, names: bool = False,
                what: str = "row") -> list[Any]:
    """List-valued cells -> one list per row: float64 arrays, or tuples of str when ``names``.

    ``values``: the cells, one per row: sequences, or text such as ``"[0.1, 0.2]"`` or ``"0.1 0.2"``;
    ``column``, ``source``: the column's and the log's names, for messages; ``what``: keyword-only, what a
    row is called in messages ("row", "message").

    Raises DatasetError naming the column and the 0-based row of an empty cell or a value that is
    not a number (or not a list).
    """
    out: list[Any] = []
    for row, cell in enumerate(values):
        if cell is None or (isinstance(cell, float) and math.isnan(cell)):
            raise DatasetError(f"{source}: column {column} is empty at {what} {row} (0-based); expected a "
                               f"list of {'joint names' if names else 'numbers'} such as [0.1, 0.2]")
        items = _split_text(cell) if isinstance(cell, str) else cell
        if names:
            out.append(tuple(str(x) for x in items))
            continue
        try:
            out.append(np.asarray(items, dtype=np.float64).reshape(-1))
        except (TypeError, ValueError):
            raise DatasetError(f"{source}: column {column} at {what} {row} (0-based) holds {str(cell)[:60]!r}; "
                               f"expected a list of numbers such as [0.1, 0.2]") from None
    return out


def _ragged(field: str, row: int, got: int, want: int, source: str, what: str, why: str) -> DatasetError:
    return DatasetError(f"{source}: ragged lists: {field} has {got} value(s) at {what} {row} (0-based) but "
                        f"{want} {why}; expected one value per joint in every {what}")


def stack_unnamed(fields: Mapping[str, Sequence[np.ndarray]], source: str, *, what: str = "row") -> Stacked:
    """Rows without joint names: every list of every field must have the first row's length ``n``.

    ``fields``: per field (``"q"``, ``"qd"``, ``"tau"``, ...), one ``(n,)`` array per row; ``source``: the log's
    name and ``what`` (keyword-only) what a row is called, for messages. Returns a :class:`Stacked` with
    ``(N, n)`` blocks, no joint names and every row kept.

    Raises DatasetError (ragged lists) naming the field and the first row of another length.
    """
    n = None
    blocks = {}
    for field, rows in fields.items():
        lengths = np.fromiter((len(r) for r in rows), dtype=np.int64, count=len(rows))
        n = int(lengths[0]) if n is None else n
        bad = np.flatnonzero(lengths != n)
        if bad.size:
            raise _ragged(field, int(bad[0]), int(lengths[bad[0]]), n, source, what,
                          f"at {what} 0 (the joint count)")
        blocks[field] = np.vstack(rows) if len(rows) else np.empty((0, n or 0))
    N = len(next(iter(fields.values())))
    return Stacked(blocks, None, np.ones(N, dtype=bool), [])


def stack_by_name(names: Sequence[tuple[str, ...]], fields: Mapping[str, Sequence[np.ndarray]], source: str,
                  *, joints: Sequence[str] | None = None, what: str = "row") -> Stacked:
    """Select and order joints by name, row by row.

    Parameters
    ----------
    names : per row, the joint names in the order of that row's values.
    fields : per field, one ``(len(names[r]),)`` array per row.
    source : the log's name, for messages.
    joints : the joints wanted, in order; default: the names of the first row with the most names.
    what : keyword-only; what a row is called in messages ("row", "message").

    Rows that carry none of ``joints`` are left out (``keep``); a row carrying some but not all,
    a row naming a joint twice, a value list whose length differs from its row's names (ragged),
    or no row carrying any of ``joints`` raise DatasetError naming the row and the joints.
    """
    groups: dict[tuple[str, ...], list[int]] = {}
    for row, tup in enumerate(names):
        groups.setdefault(tup, []).append(row)
    if joints is None:
        joints = list(max(groups, key=len))  # max keeps the first of equal length
    joints = list(joints)
    index = {name: k for k, name in enumerate(joints)}
    N, n = len(names), len(joints)
    keep = np.zeros(N, dtype=bool)
    blocks = {field: np.empty((N, n)) for field in fields}
    seen: set[str] = set()
    for tup, rows in groups.items():
        if len(set(tup)) != len(tup):
            dup = next(x for x in tup if tup.count(x) > 1)
            raise DatasetError(f"{source}: joint {dup!r} appears twice in the names at {what} {rows[0]} "
                               f"(0-based); expected each joint once per {what}")
        seen.update(tup)
        have = [j for j in joints if j in tup]
        if not have:
            continue
        if len(have) < n:
            missing = [j for j in joints if j not in tup]
            raise DatasetError(f"{source}: joint name(s) missing at {what} {rows[0]} (0-based): "
                               f"{', '.join(missing)}; that {what} has {', '.join(tup)}; check --joints / "
                               f"--robot or the recorded names")
        where = [tup.index(j) for j in joints]
        idx = np.asarray(rows)
        for field, values in fields.items():
            for row in rows:
                if len(values[row]) != len(tup):
                    raise _ragged(field, row, len(values[row]), len(tup), source, what,
                                  f"names at that {what}")
            blocks[field][idx] = np.vstack([values[r] for r in rows])[:, where]
        keep[idx] = True
    if not keep.any():
        raise DatasetError(f"{source}: joint name(s) missing: no {what} carries any of {', '.join(joints)}; "
                           f"the names present are {', '.join(sorted(seen))}")
    return Stacked({f: b[keep] for f, b in blocks.items()}, joints, keep,
                   sorted(seen - set(index)))
