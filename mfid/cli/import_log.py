"""``mfid import``: real logs (tables, ROS 1/2 bags, MCAP files) into a dataset file.

Registered in the ``mfid`` parser by ``add_import_parser(subparsers)``; the command itself is
:func:`cmd_import`, a thin layer over :func:`mfid.io.importers.import_log`.  Bad input raises
:class:`mfid.errors.MfidError`, which the ``mfid`` entry point turns into exit 2 and one line.
"""

from __future__ import annotations

import argparse

__all__ = ["add_import_parser", "add_import_arguments", "cmd_import", "format_import_summary", "HELP", "DESCRIPTION"]

_DESCRIPTION = """\
Import real logs into one dataset file (source "real"), with t [s], q [rad], qd [rad/s], tau [N m].

sources
  tables     .csv, .csv.gz, .tsv, .txt (separator sniffed), .parquet
  ROS bags   ROS 1 .bag files, ROS 2 bag folders (metadata.yaml; sqlite3 or mcap storage), .mcap files:
             one sample per sensor_msgs/JointState message on --topic, t from the header stamps
             (t = (stamp - first stamp) / 1e9; needs: pip install 'mfid[ros]')
  Several SRC files become runs: the trajectory column holds one label per file (its name without
  suffixes); string run labels are kept as strings.

column map (tables; --map SRC=OURS[,SRC=OURS...], repeatable; source -> mfid, like pandas rename)
  time_ms=t                  one column
  position_{i}=q_{i}         integer pattern; pos{i}=q_{i+1} for sources numbered from 0
  {name}/position=q_{name}   joint-name pattern: joint number = place of the name in --joints/--robot
  position=q,name=name       list-valued columns ("[0.1, 0.2]" or lists) expanded per joint, ordered
                             by the name column; ROS 2 style position, velocity, effort and name
                             columns are used this way unless the map sends others to q, qd, tau
  Columns not named are kept as they are (files already in mfid names need no map).
  Headerless files (--no-header): --map by 0-based column index (0=t,1=q_1,...) or
  --layout t,q:7,qd:7,tau:7 (one entry per column: NAME, BLOCK:K for BLOCK_1..BLOCK_K, _ to skip).

joints
  --joints a,b,c or --robot R selects and orders joints by name wherever the log has names (JointState
  messages, a name column, {name} patterns): other joints (gripper fingers) are dropped, rows or
  messages carrying none of them are skipped, missing names are an error.

example
  mfid import panda.bag --robot panda --out panda.parquet
  mfid import run1.csv run2.csv --map 'time_ms=t,pos{i}=q_{i+1},vel{i}=qd_{i+1},eff{i}=tau_{i+1}' \\
      --time-unit ms --angle-unit deg --out runs.parquet
"""


HELP = "import real logs (CSV/Parquet tables, ROS 1/2 bags, MCAP) as a dataset"
DESCRIPTION = _DESCRIPTION


def add_import_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``import`` subcommand to an ``argparse`` subparsers object; returns its parser."""
    p = subparsers.add_parser("import", help=HELP, description=_DESCRIPTION,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    add_import_arguments(p)
    return p


def add_import_arguments(p: argparse.ArgumentParser) -> None:
    """The arguments of ``mfid import`` on parser ``p`` (its handler: :func:`cmd_import`)."""
    p.add_argument("sources", nargs="+", metavar="SRC", help="log files (several become runs)")
    p.add_argument("--out", required=True, metavar="DST", help="dataset file to write (.csv, .csv.gz, .parquet)")
    p.add_argument("--topic", default=None,
                   help="bags: sensor_msgs/JointState topic (default: /joint_states)")
    p.add_argument("--stamp", default=None, metavar="header|log",
                   help="bags: time from the message header stamps or the recording times (default: header)")
    # --joints and --robot exclude each other; import_log says so in one line (argparse would print usage too)
    p.add_argument("--joints", default=None, metavar="NAME,NAME,...",
                   help="joints to keep, in this order (default: all joints of the first message/row with the most)")
    p.add_argument("--robot", default=None,
                   help="robot name or URDF path: its joint names select the joints (not with --joints); "
                        "recorded in the metadata")
    p.add_argument("--map", action="append", default=None, metavar="SRC=OURS,...",
                   help="tables: column map, source -> mfid (see above; default: none)")
    p.add_argument("--layout", default=None, metavar="SPEC",
                   help="headerless tables: columns in order, e.g. t,q:7,qd:7,tau:7 (default: none)")
    p.add_argument("--no-header", action="store_true", help="tables: the file has no header row")
    p.add_argument("--time-unit", default=None, metavar="s|ms|us|ns", help="tables: unit of t (default: s)")
    p.add_argument("--angle-unit", default="rad", metavar="rad|deg",
                   help="unit of q, qd, qdd, q_des; deg is converted to rad (default: rad)")
    p.add_argument("--run-column", default=None, metavar="COL",
                   help="tables: column of run labels, kept as the trajectory column (default: none)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_import)


def format_import_summary(summary: dict) -> str:
    """The text ``mfid import`` prints: what was written and what was converted or dropped.

    ``summary``: the dict :func:`cmd_import` builds (out, samples, joints, runs, duration [s] or None, files,
    format, joint_names, converted, dropped_joints)."""
    span = f", {summary['duration']:.6g} s" if summary.get("duration") is not None else ""
    lines = [f"wrote {summary['out']}: {summary['samples']} samples of {summary['joints']} joints, "
             f"{summary['runs']} run(s){span} from {len(summary['files'])} file(s) ({summary['format']})"]
    if summary.get("joint_names"):
        lines.append(f"joints: {', '.join(summary['joint_names'])}")
    for key, label in (("converted", "converted"), ("dropped_joints", "dropped joints")):
        if summary.get(key):
            lines.append(f"{label}: {'; '.join(summary[key])}")
    return "\n".join(lines)


def cmd_import(args) -> int:
    """Run ``mfid import`` on parsed arguments; prints a summary (``--json``: one JSON object).

    ``args``: the parsed command line (argparse.Namespace from :func:`mfid.cli.build_parser`); returns 0; raises
    DatasetError for an unsupported --out suffix or an unreadable log."""
    from mfid.errors import DatasetError
    from mfid.io.column_map import parse_map
    from mfid.io.dataset import SUFFIXES
    from mfid.io.files import json_text
    from mfid.io.importers import import_log

    if not args.out.lower().endswith(SUFFIXES):  # say so before reading a large log
        raise DatasetError(f"--out {args.out}: unsupported file suffix; expected one of {', '.join(SUFFIXES)}")
    ds = import_log(args.sources, topic=args.topic, joints=args.joints, robot=args.robot,
                    columns=parse_map(args.map) if args.map else None, header=not args.no_header,
                    layout=args.layout, time_unit=args.time_unit, angle_unit=args.angle_unit,
                    run_column=args.run_column, stamp=args.stamp)
    path = ds.write(args.out)
    record = ds.meta["import"]
    per_file = record.get("per_file", [record])
    dropped = sorted({j for info in per_file for j in info.get("dropped_joints", ())})
    t = ds.t
    summary = {"out": str(path), "samples": ds.N, "joints": ds.n, "runs": len(ds.segments()),
               "duration": None if t is None else float(sum(t[b - 1] - t[a] for a, b in ds.segments())),
               "files": record["files"], "format": record["format"], "joint_names": ds.meta.get("joint_names"),
               "converted": record["converted"], "dropped_joints": dropped}
    print(json_text(summary) if args.json else format_import_summary(summary))
    return 0
