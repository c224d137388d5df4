"""``mfid inspect DATASET [--json]`` through the command line (design.md, section 4, CLI).

Contract: exit 0 and a summary on stdout (one JSON object, ``summarize(ds)``, with
``--json``); on bad input exit 2 with ONE line on stderr starting ``mfid: error: `` that
names the problem, and no traceback.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from mfid.io import Dataset

TIMEOUT = 60  # s per CLI call; a normal call takes well under a second

HEADER = "t,q_1,q_2,qd_1,qd_2,tau_1,tau_2\n"
ROWS = ["0.0,0.1,0.2,0,0,1,2\n", "0.1,0.1,0.2,0,0,1,2\n", "0.2,0.1,0.2,0,0,1,2\n"]

# One file per bad-input class; each CLI call starts Python (~1 s), so the finer cases
# (0-byte file, one column of junk, inf, Parquet junk ...) are tested in test_dataset.py.
# (file name, content, regex the one-line message must match, case-insensitive)
BAD_FILES = [
    ("header_only.csv", HEADER, r"empty|no data rows"),
    ("binary.csv", bytes(range(256)) * 8, r"not a table"),
    ("object.csv", '{"q_1": [1, 2], "qd_1": [0, 0], "tau_1": [3, 4]}\n', r"not a table"),
    ("no_tau2.csv", "t,q_1,q_2,qd_1,qd_2,tau_1\n0,1,2,3,4,5\n", r"missing column tau_2"),
    ("q2_tau3.csv", "q_1,q_2,qd_1,qd_2,tau_1,tau_2,tau_3\n" + "0," * 6 + "0\n", r"tau_3"),
    ("gap.csv", "q_1,q_3,qd_1,qd_2,tau_1,tau_2\n0,0,0,0,0,0\n", r"q_2"),
    ("dup.csv", HEADER.replace("qd_2", "qd_1") + ROWS[0], r"duplicate column qd_1"),
    ("nan.csv", HEADER + ROWS[0] + "0.1,0.1,0.2,0,,1,2\n", r"qd_2.*NaN.*row 1"),
    ("text.csv", HEADER + ROWS[0] + "0.1,abc,0.2,0,0,1,2\n", r"q_1.*non-numeric.*row 1"),
    ("repeat.csv", HEADER + ROWS[0] + ROWS[1] + ROWS[1], r"\bt\b.*monotonic.*row 2"),
    ("backwards.csv", HEADER + ROWS[0] + ROWS[2] + ROWS[1], r"\bt\b.*monotonic.*row 2"),
    ("log.xlsx", b"PK", r"unsupported file suffix"),
]


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "mfid", *args], capture_output=True,
                          text=True, timeout=TIMEOUT)


@pytest.fixture(scope="module")
def results(tmp_path_factory) -> dict[str, subprocess.CompletedProcess]:
    """Every CLI call of this module, run in parallel once (each call starts Python)."""
    folder = tmp_path_factory.mktemp("inspect")
    commands = {}
    for name, content, _ in BAD_FILES:
        path = folder / name
        path.write_bytes(content.encode() if isinstance(content, str) else content)
        commands[name] = ["inspect", str(path)]
    commands["missing"] = ["inspect", str(folder / "nope.csv"), "--json"]
    N, n = 25, 3
    rng = np.random.default_rng(0)
    good = Dataset.from_arrays(q=rng.standard_normal((N, n)), qd=rng.standard_normal((N, n)),
                               tau=rng.standard_normal((N, n)), t=np.arange(N) * 1e-3,
                               meta={"robot": "planar3", "source": "simulated"})
    good_path = good.write(folder / "good.csv.gz")
    commands["good"] = ["inspect", str(good_path)]
    commands["good --json"] = ["inspect", str(good_path), "--json"]
    with ThreadPoolExecutor(max_workers=max(2, os.cpu_count() or 2)) as pool:
        futures = {key: pool.submit(run, *argv) for key, argv in commands.items()}
    return {key: future.result() for key, future in futures.items()}


def assert_bad_input(result: subprocess.CompletedProcess, match: str) -> str:
    """Exit 2, one ``mfid: error:`` line on stderr matching ``match``, no traceback."""
    lines = result.stderr.strip().splitlines()
    assert result.returncode == 2, (result.returncode, result.stderr)
    assert len(lines) == 1 and lines[0].startswith("mfid: error: "), result.stderr
    assert "Traceback" not in result.stderr
    assert re.search(match, lines[0], flags=re.IGNORECASE), lines[0]
    return lines[0]


@pytest.mark.parametrize("name, match", [(b[0], b[2]) for b in BAD_FILES], ids=[b[0] for b in BAD_FILES])
def test_bad_file_exits_2_with_one_line(results, name, match):
    line = assert_bad_input(results[name], match)
    assert name in line  # the message names the file


def test_missing_file_exits_2(results):
    assert "nope.csv" in assert_bad_input(results["missing"], r"not found")


def test_good_file_human_summary(results):
    result = results["good"]
    assert result.returncode == 0, result.stderr
    assert "3 joints" in result.stdout and "25 samples" in result.stdout
    assert result.stderr == ""


def test_good_file_json(results):
    result = results["good --json"]
    assert result.returncode == 0, result.stderr
    summary = json.loads(result.stdout)  # exactly one JSON object on stdout
    assert (summary["joints"], summary["samples"]) == (3, 25)
    assert summary["sampling"]["rate_hz"] == pytest.approx(1e3)
    assert summary["meta"]["robot"] == "planar3"


def test_inspect_warns_on_units_and_keeps_them_in_the_summary(tmp_path, capsys):
    """In-process: velocities in deg/s are a warning line on stderr (identify and validate refuse them)."""
    from mfid.cli import main

    t = np.arange(2000) * 1e-3
    q = np.sin(np.outer(t, [2.0, 3.0]))
    qd = np.degrees(np.cos(np.outer(t, [2.0, 3.0])) * [2.0, 3.0])
    path = Dataset.from_arrays(q=q, qd=qd, tau=q, t=t).write(tmp_path / "deg.csv")
    assert main(["inspect", str(path), "--json"]) == 0
    out, err = capsys.readouterr()
    warnings = [ln for ln in err.splitlines() if ln]
    assert len(warnings) == 2 and all(re.match(r"mfid: warning: units: qd_\d: .*deg/s.*refuse", w) for w in warnings)
    assert [w.split(":")[0] for w in json.loads(out)["unit_warnings"]] == ["qd_1", "qd_2"]
