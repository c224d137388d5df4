"""Import real logs into a :class:`~mfid.io.dataset.Dataset`: tables (CSV, TSV, Parquet), ROS bags, MCAP.

    ds = import_log("panda.bag", robot="panda")                         # /joint_states, by name
    ds = import_log(["run1.csv", "run2.csv"], columns={"time_ms": "t", "pos{i}": "q_{i+1}",
                    "vel{i}": "qd_{i+1}", "eff{i}": "tau_{i+1}"}, time_unit="ms", angle_unit="deg")
    ds = import_log("log.csv", header=False, layout="t,q:7,qd:7,tau:7")

Tables go through a column map (source -> mfid name, the direction of ``pandas.rename``; entries and
patterns in :mod:`mfid.io.column_map`).  Columns already named as in the dataset contract need no
map, and ROS 2 style list-valued ``position``/``velocity``/``effort`` columns (with a ``name`` column
of joint names) are expanded per joint unless the map sends them, or another column, to those blocks.  Bags and MCAP files give one
sample per ``sensor_msgs/JointState`` message (:mod:`mfid.io.rosbag`), ``t`` from the header stamps.

Joints are selected and ordered by name (``joints=`` or the robot's ``joint_names``) wherever the log
carries names: joints not selected (gripper fingers) are dropped, rows or messages carrying none of the
selected joints (a gripper publishing alone on the topic) are skipped, and a row carrying only some of
them raises.  Units are declared, never guessed: ``time_unit`` ``s|ms|us|ns`` divides ``t`` by
1, 1e3, 1e6 or 1e9; ``angle_unit="deg"`` multiplies ``q, qd, qdd, q_des`` by pi/180 (every joint is
taken as revolute).  Bag time stamps are integer nanoseconds: ``t = (stamp - stamp_0) / 1e9`` [s] with
``stamp_0`` the first message's, kept in the metadata as ``time_origin_ns``.

Several sources become runs of one dataset: the ``trajectory`` column holds one label per file (the
file name without its suffixes), combined with the file's own run labels (``run_column=`` or a
``trajectory`` column) as ``<file>/<label>``; string labels stay strings.  The metadata records
``source: real``, the files, formats, topic, declared units and the conversions applied.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import pandas as pd

from mfid.errors import DatasetError
from mfid.io.column_map import LIST_BLOCKS, ResolvedMap, layout_map, resolve_map
from mfid.io.dataset import SEGMENT_COLUMN, Dataset, validate_frame
from mfid.io.joint_states import Stacked, parse_cells, stack_by_name, stack_unnamed
from mfid.io.rosbag import FIELDS, bag_format, read_joint_states

__all__ = ["ANGLE_UNITS", "TIME_UNITS", "TABLE_SUFFIXES", "DEFAULT_TOPIC", "import_log", "read_table"]

TIME_UNITS = {"s": 1.0, "ms": 1e3, "us": 1e6, "ns": 1e9}
"""Declared time unit -> divisor giving seconds."""
ANGLE_UNITS = ("rad", "deg")
ANGLE_BLOCKS = ("q", "qd", "qdd", "q_des")
TABLE_SUFFIXES = (".csv", ".csv.gz", ".tsv", ".txt", ".parquet")
DEFAULT_TOPIC = "/joint_states"
#: ROS 2 JointState field names used as list-valued columns when no map is given
DEFAULT_LIST_COLUMNS = {**FIELDS, "name": "name"}


def _is_table(path: Path) -> bool:
    return path.name.lower().endswith(TABLE_SUFFIXES)


def read_table(path: str | os.PathLike, *, header: bool = True, text: Sequence[str] = ()) -> pd.DataFrame:
    """A CSV (``.csv``, ``.csv.gz``), TSV/whitespace text (``.tsv``, ``.txt``; separator sniffed) or
    Parquet file as a DataFrame; with ``header=False`` the columns are named ``"0", "1", ...``.
    Text columns named in ``text`` are read as strings (run labels such as ``001`` stay ``"001"``).

    ``path``: the file (str or path-like); ``header``: keyword-only, the first row names the columns
    (False is refused for Parquet, whose columns are always named); ``text``: keyword-only column names.

    Raises DatasetError when the file is missing or cannot be read as a table.
    """
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"{path}: file not found; check the path")
    name = path.name.lower()
    try:
        if name.endswith(".parquet"):
            frame = pd.read_parquet(path)
            if not header:
                raise DatasetError(f"{path}: --no-header applies to text tables; Parquet files always "
                                   f"name their columns")
        else:
            dtype = {c: str for c in text} if header else None  # pandas ignores absent names
            sniff = {"sep": None, "engine": "python"} if name.endswith((".tsv", ".txt")) else {}
            frame = pd.read_csv(path, header=0 if header else None, dtype=dtype, **sniff)
    except DatasetError:
        raise
    except (ValueError, UnicodeDecodeError, pd.errors.ParserError, OSError, EOFError) as exc:
        reason = " ".join(str(exc).split())[:160] or type(exc).__name__
        raise DatasetError(f"{path}: cannot read this file as a table ({reason}); expected comma-separated "
                           f"text with a header row (or --no-header) or Parquet") from None
    if len(frame) == 0:
        raise DatasetError(f"{path}: no data rows; expected one row per sample")
    frame.columns = [str(c) for c in frame.columns]
    return frame


# ----------------------------------------------------------------------------- one table
def _table_map(frame: pd.DataFrame, columns: Mapping[str, str] | None, header: bool, layout: str | None,
               run_column: str | None, source: str) -> dict[str, str]:
    if layout is not None:
        if header:
            raise DatasetError(f"{source}: a layout names the columns of a headerless file; add --no-header "
                               f"(header=False) or use a column map")
        if columns:
            raise DatasetError(f"{source}: give a layout or a column map for a headerless file, not both")
        mapping = layout_map(layout, frame.shape[1], source)
    elif not header and not columns:
        raise DatasetError(f"{source}: a headerless file needs a layout such as t,q:7,qd:7,tau:7 or a map by "
                           f"0-based column index such as 0=t,1=q_1")
    else:
        mapping = dict(columns or {})
        targets = set(mapping.values())
        for col, ours in DEFAULT_LIST_COLUMNS.items():  # ROS 2 JointState field names, unless mapped
            taken = ours in targets or any(t.startswith(f"{ours}_") for t in targets)
            if col == "name" and not set(mapping.values()) & set(LIST_BLOCKS):
                continue  # a name column only matters next to list-valued columns
            if col in frame.columns and col not in mapping and not taken and f"{ours}_1" not in frame.columns:
                mapping[col] = ours
    if run_column is not None:
        if run_column not in frame.columns:
            raise DatasetError(f"{source}: run column {run_column!r} not found; the file has "
                               f"{', '.join(list(frame.columns)[:20])}")
        mapping[run_column] = SEGMENT_COLUMN
    return mapping


def _by_name(resolved: ResolvedMap, frame: pd.DataFrame, joints: Sequence[str] | None, source: str) -> Stacked:
    """Columns matched by ``{name}`` patterns -> blocks ordered by ``joints`` (or first appearance)."""
    found = list(dict.fromkeys(name for cols in resolved.by_name.values() for name in cols))
    chosen = list(joints) if joints is not None else found
    for block, cols in resolved.by_name.items():
        missing = [j for j in chosen if j not in cols]
        if missing:
            raise DatasetError(f"{source}: joint name(s) missing from the {block} columns: {', '.join(missing)}; "
                               f"the file has {block} columns for {', '.join(cols)}")
    # raw values: validate_frame converts them to float and names a bad row
    blocks = {block: np.column_stack([frame[cols[j]].to_numpy() for j in chosen])
              for block, cols in resolved.by_name.items()}
    return Stacked(blocks, chosen, np.ones(len(frame), dtype=bool), sorted(set(found) - set(chosen)))


def _lists(resolved: ResolvedMap, frame: pd.DataFrame, joints: Sequence[str] | None, source: str) -> Stacked:
    """List-valued columns -> blocks; by the ``name`` column when there is one."""
    fields = {col: parse_cells(frame[col].tolist(), col, source) for col in resolved.lists}
    if resolved.names_column is None:
        stacked = stack_unnamed(fields, source)
    else:
        names = parse_cells(frame[resolved.names_column].tolist(), resolved.names_column, source, names=True)
        stacked = stack_by_name(names, fields, source, joints=joints)
    stacked.blocks = {resolved.lists[col]: values for col, values in stacked.blocks.items()}
    return stacked


def _table_part(path: Path, *, columns, header, layout, run_column, joints, source) -> tuple[pd.DataFrame, dict]:
    frame = read_table(path, header=header, text=[SEGMENT_COLUMN, *([run_column] if run_column else [])])
    mapping = _table_map(frame, columns, header, layout, run_column, source)
    resolved = resolve_map(list(frame.columns), mapping, source)
    if resolved.names_column is not None and not resolved.lists:
        raise DatasetError(f"{source}: column {resolved.names_column} holds joint names but no list-valued "
                           f"column is mapped to a block (e.g. position=q)")
    if resolved.lists and resolved.by_name:
        raise DatasetError(f"{source}: a map mixing list-valued columns and {{name}} patterns is not supported; "
                           f"use one of them")
    stacked = None
    if resolved.lists:
        stacked = _lists(resolved, frame, joints, source)
    elif resolved.by_name:
        stacked = _by_name(resolved, frame, joints, source)
    keep = stacked.keep if stacked is not None else np.ones(len(frame), dtype=bool)
    kept = frame.loc[keep].reset_index(drop=True)
    pieces = {}
    for block, values in (stacked.blocks.items() if stacked is not None else ()):
        pieces.update({f"{block}_{k + 1}": values[:, k] for k in range(values.shape[1])})
    out = pd.DataFrame(pieces)
    renamed = kept[list(resolved.rename)].rename(columns=resolved.rename)
    untouched = [] if not header else [c for c in kept.columns if c not in resolved.consumed()]
    out = pd.concat([out, renamed, kept[untouched]], axis=1)
    kind = "parquet" if path.name.lower().endswith(".parquet") else "csv" if ".csv" in path.name.lower() else "text"
    info = {"format": kind, "column_map": {**resolved.rename, **resolved.lists,
                           **({resolved.names_column: "name"} if resolved.names_column else {}),
                           **{c: f"{b}_{stacked.joint_names.index(j) + 1}" for b, cols in resolved.by_name.items()
                              for j, c in cols.items() if j in stacked.joint_names}}}
    if stacked is not None and stacked.dropped:
        info["dropped_joints"] = stacked.dropped
    if stacked is not None and not stacked.keep.all():
        info["skipped_rows"] = int((~stacked.keep).sum())
    names = stacked.joint_names if stacked is not None else None
    return out, {"info": info, "joint_names": names}


# ----------------------------------------------------------------------------- one bag
def _bag_part(path: Path, *, topic, stamp, joints, source) -> tuple[pd.DataFrame, dict]:
    msgs = read_joint_states(path, topic, stamp=stamp)
    stacked = stack_by_name(msgs.names, msgs.fields, source, joints=joints, what="message")
    ns = msgs.stamps_ns[stacked.keep]
    bad = np.flatnonzero(np.diff(ns) <= 0)
    if bad.size:
        at = int(np.flatnonzero(stacked.keep)[bad[0] + 1])
        raise DatasetError(f"{source}: {stamp} stamps on {topic} are not strictly increasing at message {at} "
                           f"(0-based): {int(ns[bad[0] + 1])} ns after {int(ns[bad[0]])} ns; "
                           f"{'try --stamp log, or ' if stamp == 'header' else ''}drop the repeated messages")
    columns = {"t": (ns - ns[0]) / 1e9}
    for field, block in FIELDS.items():
        values = stacked.blocks[field]
        columns.update({f"{block}_{k + 1}": values[:, k] for k in range(values.shape[1])})
    info: dict[str, Any] = {"format": msgs.format, "topic": topic, "stamp": stamp,
                            "time_origin_ns": int(ns[0]), "messages": len(msgs.names)}
    if stacked.dropped:
        info["dropped_joints"] = stacked.dropped
    if not stacked.keep.all():
        info["skipped_messages"] = int((~stacked.keep).sum())
    return pd.DataFrame(columns), {"info": info, "joint_names": stacked.joint_names}


# ----------------------------------------------------------------------------- runs and units
def _labels(paths: list[Path]) -> list[str]:
    stems = []
    for p in paths:
        name = p.name
        for suffix in sorted((*TABLE_SUFFIXES, ".bag", ".mcap", ".db3"), key=len, reverse=True):
            if name.lower().endswith(suffix):
                name = name[: -len(suffix)]
                break
        stems.append(name)
    return stems if len(set(stems)) == len(stems) else [str(p) for p in paths]


def _run_labels(frame: pd.DataFrame, label: str | None, source: str) -> pd.DataFrame:
    """Put the file's label (and its own run labels) in the ``trajectory`` column."""
    if SEGMENT_COLUMN in frame.columns:
        own = frame[SEGMENT_COLUMN]
        if own.isna().any():
            row = int(np.flatnonzero(own.isna().to_numpy())[0])
            raise DatasetError(f"{source}: run label column is empty at row {row} (0-based); expected a label "
                               f"on every row")
        if label is not None:
            frame = frame.assign(**{SEGMENT_COLUMN: label + "/" + own.astype(str)})
    elif label is not None:
        frame = frame.assign(**{SEGMENT_COLUMN: label})
    return frame


def _joint_list(joints: str | Sequence[str] | None, robot: Any) -> list[str] | None:
    if joints is not None and robot is not None:
        raise DatasetError("give joints or robot, not both: the robot's joint_names are the joints")
    if robot is not None:
        from mfid.robots import load_robot  # lazy: Pinocchio only when a robot is named

        return list((load_robot(robot) if isinstance(robot, (str, os.PathLike)) else robot).joint_names)
    if isinstance(joints, str):
        joints = [j.strip() for j in joints.split(",") if j.strip()]
    if joints is not None and (not joints or len(set(joints)) != len(joints)):
        raise DatasetError(f"joints {list(joints)}: expected a non-empty list of distinct joint names")
    return None if joints is None else list(joints)


def _convert_units(frame: pd.DataFrame, time_unit: str, angle_unit: str) -> list[str]:
    done = []
    if TIME_UNITS[time_unit] != 1.0 and "t" in frame.columns:
        frame["t"] = frame["t"] / TIME_UNITS[time_unit]
        done.append(f"t: {time_unit} -> s (divided by {TIME_UNITS[time_unit]:g})")
    if angle_unit == "deg":
        cols = [c for c in frame.columns if c.rsplit("_", 1)[0] in ANGLE_BLOCKS and c.rsplit("_", 1)[-1].isdigit()]
        for c in cols:
            frame[c] = frame[c] * (math.pi / 180.0)
        blocks = sorted({c.rsplit("_", 1)[0] for c in cols}, key=ANGLE_BLOCKS.index)
        done.append(f"{', '.join(blocks)}: deg -> rad (times pi/180)")
    return done


def _check_options(kind: str, *, topic, stamp, columns, header, layout, run_column, time_unit, angle_unit) -> None:
    if time_unit is not None and time_unit not in TIME_UNITS:
        raise DatasetError(f"unknown time unit {time_unit!r}; expected one of {', '.join(TIME_UNITS)}")
    if angle_unit not in ANGLE_UNITS:
        raise DatasetError(f"unknown angle unit {angle_unit!r}; expected one of {', '.join(ANGLE_UNITS)}")
    if kind == "bag":
        given = [name for name, value in (("a column map", columns), ("a layout", layout),
                                          ("no header", not header), ("a run column", run_column),
                                          ("a time unit", time_unit)) if value]
        if given:
            raise DatasetError(f"{', '.join(given)} applies to tables only; ROS bags and MCAP files carry "
                               f"JointState messages with stamps in ns (leave it out)")
    elif topic is not None or stamp is not None:
        raise DatasetError("a topic or stamp applies to ROS bags and MCAP files only; tables take a column map")


# ----------------------------------------------------------------------------- entry point
def import_log(
    sources: str | os.PathLike | Sequence[str | os.PathLike],
    *,
    topic: str | None = None,
    joints: str | Sequence[str] | None = None,
    robot: Any = None,
    columns: Mapping[str, str] | None = None,
    header: bool = True,
    layout: str | None = None,
    time_unit: str | None = None,
    angle_unit: str = "rad",
    run_column: str | None = None,
    stamp: str | None = None,
    meta: Mapping[str, Any] | None = None,
) -> Dataset:
    """Import one or several real logs as one Dataset (see the module docstring for the rules).

    Parameters
    ----------
    sources : a path or a list of paths: tables (``.csv``, ``.csv.gz``, ``.tsv``, ``.txt``,
        ``.parquet``), or ROS 1 bags (``.bag``), ROS 2 bag folders (``metadata.yaml``, sqlite3 or MCAP
        storage) and ``.mcap`` files; all of one kind.  Several sources become runs (``trajectory``).
    topic : bags: the ``sensor_msgs/JointState`` topic (default ``/joint_states``).
    joints : joint names to keep, in order (a list or ``"a,b,c"``); default: all joints of the first
        message / row with the most names.  For numbered columns without names, only checked against n.
    robot : a robot name, URDF path or Robot: its ``joint_names`` are the joints, and its name goes in
        the metadata (``robot``); excludes ``joints``.
    columns : tables: column map, source -> mfid (:mod:`mfid.io.column_map`), e.g.
        ``{"time_ms": "t", "position_{i}": "q_{i}", "pos{i}": "q_{i+1}", "{name}/position": "q_{name}",
        "position": "q", "name": "name"}``.  Unnamed source columns are kept (headerless files: dropped).
    header : tables: False for a file without a header row (then ``layout`` or a map by column index).
    layout : headerless tables: ``"t,q:7,qd:7,tau:7"``, one entry per column (``_`` skips one).
    time_unit : tables: unit of ``t``: ``s`` (default), ``ms``, ``us``, ``ns``.
    angle_unit : ``rad`` (default) or ``deg`` for ``q, qd, qdd, q_des`` [deg, deg/s, deg/s^2].
    run_column : tables: the source column holding run labels (becomes ``trajectory``).
    stamp : bags: ``header`` (default, ``header.stamp``) or ``log`` (recording time).
    meta : extra metadata, merged under the import's own keys.

    Returns
    -------
    Dataset with ``t`` [s] (when the log has time), ``q, qd, tau`` (and any ``qdd``/``q_des`` mapped)
    ``(N, n)`` in SI units, ``trajectory`` for several runs, and metadata ``source: "real"``,
    ``joint_names``, ``robot`` (when given) and ``import`` (files, format, topic, units, conversions,
    column map, dropped joints, skipped rows/messages, time origins).

    Raises
    ------
    DatasetError : missing file or unknown kind, sources of mixed kinds, an option that does not apply
        to the kind, unknown unit, a map naming absent columns, a bad layout, ragged lists, missing joint
        names, unknown topic (listing the topics present), differing joints between sources, and every
        schema violation of :func:`mfid.io.dataset.validate_frame` (naming the file and row).
    RobotError : unknown robot.
    """
    paths = [Path(sources)] if isinstance(sources, (str, os.PathLike)) else [Path(s) for s in sources]
    if not paths:
        raise DatasetError("no source given; expected one or more log files")
    kinds = []
    for p in paths:
        if not p.exists():
            raise DatasetError(f"{p}: file not found; check the path")
        kinds.append("table" if _is_table(p) else "bag" if bag_format(p) else None)
        if kinds[-1] is None:
            raise DatasetError(f"{p}: unknown kind of log; expected a table ({', '.join(TABLE_SUFFIXES)}), "
                               f"a ROS 1 .bag, a ROS 2 bag folder or a .mcap file")
    if len(set(kinds)) > 1:
        raise DatasetError("sources mix tables and bags; import them separately")
    kind = kinds[0]
    _check_options(kind, topic=topic, stamp=stamp, columns=columns, header=header, layout=layout,
                   run_column=run_column, time_unit=time_unit, angle_unit=angle_unit)
    wanted = _joint_list(joints, robot)
    labels = _labels(paths) if len(paths) > 1 else [None]
    parts, infos, names = [], [], None
    for path, label in zip(paths, labels):
        source = str(path)
        if kind == "bag":
            part, extra = _bag_part(path, topic=topic or DEFAULT_TOPIC, stamp=stamp or "header",
                                    joints=wanted, source=source)
        else:
            part, extra = _table_part(path, columns=columns, header=header, layout=layout,
                                      run_column=run_column, joints=wanted, source=source)
        part = validate_frame(_run_labels(part, label, source), source)
        n = sum(1 for c in part.columns if c.startswith("q_") and c[2:].isdigit())
        file_names = extra["joint_names"] or wanted
        if file_names is not None and len(file_names) != n:
            raise DatasetError(f"{source}: {n} joints in the file (q_1..q_{n}) but {len(file_names)} joint "
                               f"names given ({', '.join(file_names)}); joints can be selected by name only "
                               f"from name lists, JointState messages or {{name}} patterns")
        if parts and (n, file_names) != (infos[0]["n"], names):
            raise DatasetError(f"{source}: joints differ from {paths[0]}: {file_names or n} vs {names or infos[0]['n']}; "
                               f"expected the same joints in every source")
        names = file_names if not parts else names
        parts.append(part)
        infos.append({"file": source, "n": n, **extra["info"]})
    frame = pd.concat(parts, ignore_index=True) if len(parts) > 1 else parts[0]
    converted = _convert_units(frame, time_unit or "s", angle_unit)
    record: dict[str, Any] = {"files": [i["file"] for i in infos],
                              "format": ", ".join(dict.fromkeys(i["format"] for i in infos)),
                              "units": {"time": "ns" if kind == "bag" else (time_unit or "s"), "angle": angle_unit},
                              "converted": converted}
    per_file = [{k: v for k, v in i.items() if k not in ("file", "n", "format")} for i in infos]
    record.update({"per_file": per_file} if len(infos) > 1 else per_file[0])
    out_meta = {**(meta or {}), "source": "real", "import": record}
    if names is not None:
        out_meta["joint_names"] = list(names)
    if robot is not None:
        out_meta["robot"] = os.fspath(robot) if isinstance(robot, (str, os.PathLike)) else robot.reload_name
    return Dataset(frame, out_meta, source=str(paths[0]) if len(paths) == 1 else f"{len(paths)} files")
