"""``mfid import`` through the ``mfid`` entry point: exit 0 and a summary, or exit 2 and ONE line.

Until ``mfid.cli`` registers the command itself, :func:`run_main` (and SHIM, calling it) add it with
``add_import_parser`` to the real ``mfid.cli.build_parser`` and call the real ``mfid.cli.main``, so
its error handling is what is tested.  Each subprocess starts Python (seconds on a loaded machine):
the real process exit status is checked on a few cases, the rest run ``mfid.cli.main`` in-process.
Helpers here are shared by the other ``test_import_*`` files.
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

import mfid
import mfid.cli as cli
from mfid.cli.import_log import add_import_parser
from mfid.io import Dataset, read_dataset

TIMEOUT = 120  # s per subprocess (Python start-up and imports on a shared machine)
TOL = 1e-12  # imported vs source: float64 round trips, or one multiplication by pi/180 or 1/1000



def run_import(argv: list[str]) -> int:
    """``mfid import ARGV`` in-process: the command's own parser and command function."""
    parser = argparse.ArgumentParser(prog="mfid")
    add_import_parser(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["import", *argv])
    return args.func(args)


def run_cli(argv: list[str]) -> subprocess.CompletedProcess:
    """``mfid import ARGV`` through the ``mfid`` entry point in a fresh Python process."""
    return subprocess.run([sys.executable, "-m", "mfid", "import", *argv], capture_output=True, text=True,
                          timeout=TIMEOUT)


def run_main(argv: list[str]) -> int:
    """``mfid import ARGV`` through ``mfid.cli.main`` in this process (read stderr with capsys)."""
    return cli.main(["import", *argv])


def one_line_error(stderr: str, pattern: str) -> str:
    """The single stderr line, checked to be an mfid error matching ``pattern``."""
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, stderr
    assert lines[0].startswith("mfid: error: ") and re.search(pattern, lines[0]), lines[0]
    return lines[0]


def panda_source(N: int) -> Dataset:
    """N samples at 1 kHz of a smooth Panda trajectory, ``tau = robot.inverse_dynamics(q, qd, qdd)``."""
    robot = mfid.load_robot("panda")
    t = np.arange(N) / 1000.0
    k = np.arange(1, robot.n + 1)
    w = 2 * np.pi * (0.5 + 0.1 * k)
    q = 0.3 * np.sin(np.outer(t, w) + k)
    qd = 0.3 * w * np.cos(np.outer(t, w) + k)
    qdd = -0.3 * w**2 * np.sin(np.outer(t, w) + k)
    return Dataset.from_arrays(q, qd, robot.inverse_dynamics(q, qd, qdd), t=t)


def assert_same(got: Dataset, want: Dataset) -> None:
    """Same shape and t, q, qd, tau to TOL."""
    assert (got.n, got.N) == (want.n, want.N)
    for block in ("t", "q", "qd", "tau"):
        np.testing.assert_allclose(getattr(got, block), getattr(want, block), rtol=0, atol=TOL, err_msg=block)


def wide_csv(path, n=2, N=20, **extra):
    """A small table in mfid names (t, q_i, qd_i, tau_i) plus ``extra`` columns."""
    t = np.arange(N) / 100.0
    frame = pd.DataFrame({"t": t, **{f"q_{j}": np.sin(t + j) for j in range(1, n + 1)},
                          **{f"qd_{j}": np.cos(t + j) for j in range(1, n + 1)},
                          **{f"tau_{j}": t * j for j in range(1, n + 1)}, **extra})
    frame.to_csv(path, index=False)
    return frame


# (file content, argv after the file, regex of the one-line message)
BAD_TABLES = [
    ("pos0,vel0,eff0\n1,2,3\n", ["--map", "pos0=q_1,vel0=qd_1,eff9=tau_1,nosuch=t"],
     r"column map names column\(s\) absent from the file: eff9, nosuch; the file has pos0, vel0, eff0"),
    ("t,q_1,qd_1,tau_1\n0,1,2,3\n", ["--time-unit", "minutes"], r"unknown time unit 'minutes'; expected one of s, ms"),
    ('t,position,velocity,effort\n0,"[1, 2]","[1, 2]","[1, 2]"\n1,"[1, 2]","[1]","[1, 2]"\n', [],
     r"ragged lists: velocity has 1 value\(s\) at row 1"),
    ('t,name,position,velocity,effort\n0,"[a, b]","[1, 2]","[1, 2]","[1, 2]"\n', ["--joints", "a,c"],
     r"joint name\(s\) missing at row 0 \(0-based\): c; that row has a, b"),
    ("0,1,2,3\n", ["--no-header"], r"headerless file needs a layout"),
    ("0,1,2,3\n", ["--no-header", "--layout", "t,q:2"], r"layout 't,q:2' describes 3 column\(s\) but the file has 4"),
    ("0,1,2,3\n", ["--no-header", "--layout", "t,q:x,qd,tau"], r"entry 'q:x' needs a positive column count"),
    ("t,q_1,qd_1,tau_1\n0,1,2,3\n", ["--topic", "/joint_states"], r"topic or stamp applies to ROS bags"),
    ("t,q_1,qd_1,tau_1\n0,1,2,3\n", ["--out", "x.xlsx"], r"--out x.xlsx: unsupported file suffix"),
]


def test_import_exits_0_and_2_through_the_process(tmp_path):
    good = tmp_path / "good.csv"
    wide_csv(good)
    out = tmp_path / "out.parquet"
    proc = run_cli([str(good), "--out", str(out), "--json"])
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    assert summary["samples"] == 20 and summary["joints"] == 2 and read_dataset(out).meta["source"] == "real"
    bad = tmp_path / "bad.csv"
    bad.write_text(BAD_TABLES[0][0])
    proc = run_cli([str(bad), *BAD_TABLES[0][1], "--out", str(tmp_path / "x.csv")])
    assert proc.returncode == 2
    one_line_error(proc.stderr, BAD_TABLES[0][2])
    assert "Traceback" not in proc.stderr and not (tmp_path / "x.csv").exists()


@pytest.mark.parametrize("case", range(len(BAD_TABLES)))
def test_bad_table_input_exits_2_with_one_line(case, tmp_path, capsys):
    content, argv, pattern = BAD_TABLES[case]
    path = tmp_path / "log.csv"
    path.write_text(content)
    assert run_main([str(path), "--out", str(tmp_path / "x.csv"), *argv]) == 2  # a case may set --out
    one_line_error(capsys.readouterr().err, pattern)
    assert not (tmp_path / "x.csv").exists()


def test_text_summary_names_conversions_and_runs(tmp_path, capsys):
    a, b = tmp_path / "run_a.csv", tmp_path / "run_b.csv"
    wide_csv(a)
    wide_csv(b, N=10)
    out = tmp_path / "runs.csv"
    assert run_import([str(a), str(b), "--angle-unit", "deg", "--time-unit", "ms", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert f"wrote {out}: 30 samples of 2 joints, 2 run(s)" in text
    assert "t: ms -> s" in text and "q, qd: deg -> rad" in text
    ds = read_dataset(out)
    assert list(ds.frame["trajectory"].unique()) == ["run_a", "run_b"]
