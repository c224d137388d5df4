"""Column maps for importing other people's tables: which source column becomes which mfid column.

A column map runs in the same direction as ``pandas.DataFrame.rename``: **source name -> mfid
name**.  Entries are of four kinds:

==============================  =====================================================================
entry                           meaning
==============================  =====================================================================
``"time_ms": "t"``              one column renamed
``"position_{i}": "q_{i}"``     an integer pattern: ``{i}`` matches digits in the source name and is
                                substituted in the target; the target may shift it, ``"pos{i}":
                                "q_{i+1}"`` for sources numbered from 0 (mfid numbers joints from 1)
``"{name}/position": "q_{name}"``  a joint-name pattern: ``{name}`` matches any text; the target's
                                joint number is the name's place in the selected joints (``joints=`` /
                                ``robot=``, else the order in which names first appear)
``"position": "q"``             a list-valued column (one list per row, e.g. ROS 2 ``position``,
                                ``velocity``, ``effort``) expanded to ``q_1..q_n``; ``"names": "name"``
                                marks the column holding each row's list of joint names
==============================  =====================================================================

Targets are ``t``, ``trajectory`` (a run label), ``name``, a block (``q``, ``qd``, ``qdd``, ``tau``,
``q_des``) for a list-valued column, ``<block>_<k>`` for one joint, or any other name (kept as an
extra column).  Source columns the map does not name are kept under their own names, as with
``rename``.  A map naming columns the file does not have raises :class:`DatasetError` listing them.

In text (the CLI's ``--map``) a map is ``SRC=OURS[,SRC=OURS...]``.  A headerless file names its
columns by 0-based index (``0=t,1=q_1``) or through a layout, ``t,q:7,qd:7,tau:7``: one entry per
column in file order, ``NAME`` for one column, ``BLOCK:K`` for ``BLOCK_1..BLOCK_K``, ``_`` to skip one.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Mapping, Sequence

from mfid.errors import DatasetError

__all__ = ["LIST_BLOCKS", "ResolvedMap", "parse_map", "parse_layout", "layout_map", "resolve_map"]

#: blocks a list-valued column can fill (one value per joint and row)
LIST_BLOCKS = ("q", "qd", "qdd", "tau", "q_des")
_SHIFT_RE = re.compile(r"\{i([+-]\d+)?\}")


@dataclass
class ResolvedMap:
    """A column map applied to one table's header.

    ``rename`` maps source column -> mfid column (scalar columns); ``lists`` maps a source column
    holding a list per row -> its block; ``names_column`` is the source column of per-row joint-name
    lists (or None); ``by_name`` maps block -> {joint name: source column} from ``{name}`` patterns.
    """

    rename: dict[str, str] = field(default_factory=dict)
    lists: dict[str, str] = field(default_factory=dict)
    names_column: str | None = None
    by_name: dict[str, dict[str, str]] = field(default_factory=dict)

    def consumed(self) -> set[str]:
        """Source columns this map turns into mfid columns."""
        named = {c for cols in self.by_name.values() for c in cols.values()}
        return set(self.rename) | set(self.lists) | named | ({self.names_column} - {None})


def parse_map(text: str | Sequence[str] | None) -> dict[str, str]:
    """``"a=b,c=d"`` (or a list of such strings) -> ``{"a": "b", "c": "d"}``, in order.

    ``text``: ``SRC=OURS`` items separated by commas, a sequence of such strings (one per --map), or None
    (-> ``{}``); a source may carry ``{i}`` patterns, e.g. ``position_{i}=q_{i}``.

    Raises DatasetError for an item without ``=`` or with an empty side, or a source given twice.
    """
    if text is None:
        return {}
    items = [text] if isinstance(text, str) else list(text)
    out: dict[str, str] = {}
    for item in (part for chunk in items for part in chunk.split(",")):
        if not item.strip():
            continue
        source, sep, ours = item.rpartition("=")
        source, ours = source.strip(), ours.strip()
        if not sep or not source or not ours:
            raise DatasetError(f"column map entry {item.strip()!r}: expected SRC=OURS, e.g. "
                               f"position_{{i}}=q_{{i}} or time_ms=t")
        if source in out:
            raise DatasetError(f"column map names source column {source!r} twice; expected each once")
        out[source] = ours
    return out


def parse_layout(text: str) -> list[str | None]:
    """Layout ``"t,q:7,qd:7,tau:7"`` -> one mfid name per column (``None`` for ``_``, skipped).

    ``text``: comma-separated entries, ``NAME`` for one column or ``BLOCK:K`` for ``BLOCK_1..BLOCK_K``.

    Raises DatasetError for an empty entry, a count that is not a positive integer, or a name given twice.
    """
    names: list[str | None] = []
    for entry in (e.strip() for e in text.split(",")):
        name, sep, count = entry.partition(":")
        if not name:
            raise DatasetError(f"layout {text!r}: empty entry; expected NAME or BLOCK:K per column, "
                               f"e.g. t,q:7,qd:7,tau:7")
        if not sep:
            names.append(None if name == "_" else name)
            continue
        if not count.isdigit() or int(count) < 1:
            raise DatasetError(f"layout {text!r}: entry {entry!r} needs a positive column count, e.g. q:7")
        names.extend(f"{name}_{k}" for k in range(1, int(count) + 1))
    given = [n for n in names if n is not None]
    dups = sorted({n for n in given if given.count(n) > 1})
    if dups:
        raise DatasetError(f"layout {text!r} names column {dups[0]} twice; expected each once")
    return names


def layout_map(layout: str, n_columns: int, source: str) -> dict[str, str]:
    """Map from 0-based column index (as text) to mfid name for a headerless table of
    ``n_columns`` columns.  Raises DatasetError when the layout does not cover exactly that many.

    ``layout``: the --layout text (:func:`parse_layout`); ``source``: the file's name, for messages."""
    names = parse_layout(layout)
    if len(names) != n_columns:
        raise DatasetError(f"{source}: layout {layout!r} describes {len(names)} column(s) but the file "
                           f"has {n_columns}; expected one entry per column (_ skips one)")
    return {str(k): name for k, name in enumerate(names) if name is not None}


def _pattern_regex(pattern: str, token: str, body: str) -> re.Pattern:
    head, _, tail = pattern.partition(token)
    return re.compile(f"^{re.escape(head)}({body}){re.escape(tail)}$")


def _integer_target(target: str, index: int, source: str) -> str:
    def shifted(match: re.Match) -> str:
        value = index + int(match[1] or 0)
        if value < 0:
            raise DatasetError(f"column {source}: the map's target {target!r} gives joint number {value}; "
                               f"expected a positive number")
        return str(value)

    return _SHIFT_RE.sub(shifted, target)


def resolve_map(columns: Sequence[str], column_map: Mapping[str, str], source: str) -> ResolvedMap:
    """Apply ``column_map`` (source -> mfid, module docstring) to a table's ``columns``.

    Returns a :class:`ResolvedMap`.  Raises DatasetError listing every exact source absent from
    ``columns`` and every pattern that matches none, with the columns the file has.
    """
    present = list(columns)
    out = ResolvedMap()
    absent: list[str] = []
    for src, ours in column_map.items():
        if not isinstance(src, str) or not isinstance(ours, str):
            raise DatasetError(f"{source}: column map entries must be strings, got {src!r}: {ours!r}")
        if "{name}" in src:
            block = ours.replace("_{name}", "")
            if block not in LIST_BLOCKS or ours != f"{block}_{{name}}":
                raise DatasetError(f"{source}: pattern {src!r} maps to {ours!r}; expected BLOCK_{{name}} "
                                   f"with BLOCK one of {', '.join(LIST_BLOCKS)}")
            regex = _pattern_regex(src, "{name}", ".+")
            hits = {m[1]: c for c in present if (m := regex.match(c))}
            out.by_name.setdefault(block, {}).update(hits)
            absent += [] if hits else [src]
        elif "{i}" in src:
            regex = _pattern_regex(src, "{i}", r"\d+")
            hits = [(int(m[1]), c) for c in present if (m := regex.match(c))]
            for index, col in sorted(hits):
                out.rename[col] = _integer_target(ours, index, col)
            absent += [] if hits else [src]
        elif src not in present:
            absent.append(src)
        elif ours in LIST_BLOCKS:
            out.lists[src] = ours
        elif ours == "name":
            out.names_column = src
        else:
            out.rename[src] = ours
    targets = list(out.rename.values()) + list(out.lists.values())
    dups = sorted({t for t in targets if targets.count(t) > 1})
    if dups:
        which = [s for s, t in {**out.rename, **out.lists}.items() if t == dups[0]]
        raise DatasetError(f"{source}: column map sends {', '.join(which)} all to {dups[0]}; expected one "
                           f"source per mfid column (a pattern's target needs {{i}})")
    if absent:
        shown = ", ".join(present[:20]) + (", ..." if len(present) > 20 else "")
        raise DatasetError(f"{source}: column map names column(s) absent from the file: "
                           f"{', '.join(absent)}; the file has {shown}")
    return out
