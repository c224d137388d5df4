"""The hostile-input corpus of issue 11 (validation/_hostile_cases.py) runs in the suite: every case is
made in a fresh folder and handled (library: an MfidError for bad input, the promise kept under a fault;
CLI in-process through mfid.cli.main, a few in a fresh interpreter: exit 2 with one stderr line, a
warning where due, only standard JSON with --json).  The faults that need several processes and a
numba compile (cache, signals, two writers) run in their own test files, named by each case's ``suite``."""

import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "validation" / "hostile_inputs.py"
_spec = importlib.util.spec_from_file_location("_validation_hostile_inputs", SCRIPT)
corpus = importlib.util.module_from_spec(_spec)
sys.modules[_spec.name] = corpus  # dataclasses look their module up
_spec.loader.exec_module(corpus)

ALL = corpus.cases()
CASES = [c for c in ALL if c.suite is None]


@pytest.mark.parametrize("case", CASES, ids=[f"{c.klass}: {c.name}" for c in CASES])
def test_case_is_handled(tmp_path, case):
    row = corpus.run_case(case, tmp_path)
    assert row["handled"] == "yes", row


def test_every_class_is_tried_and_every_case_runs_in_the_suite():
    assert {c.klass.split()[0] for c in ALL} == set(corpus.CLASSES)
    assert {c.klass.split()[0] for c in CASES} >= set(corpus.CLASSES) - {"numba", "signals"}
    for case in ALL:
        assert case.suite is None or (ROOT / case.suite).is_file(), case.suite
    assert len({(c.klass, c.name) for c in ALL}) == len(ALL)


def test_table_has_a_class_summary_and_every_row():
    rows = [{"class": "units", "case": "x", "command": "mfid inspect a|b", "expected": "error", "library": "ok",
             "cli": "-", "handled": "no", "seconds": 0.5},
            {"class": "units", "case": "y", "command": "-", "expected": "ok", "library": "ok", "cli": "-",
             "handled": "yes", "seconds": 0.5}]
    text = corpus.table(rows)
    assert "1 of 2 cases handled" in text and "| units | 2 | 1 |" in text and "a/b" in text
