"""A representative part of the hostile-input corpus (validation/hostile_inputs.py) runs in the suite:
every library case of the dataset, model-file, URDF and output-path classes is handled, plus one case
through the CLI (exit 2, one stderr line)."""

import importlib.util
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "validation" / "hostile_inputs.py"
_spec = importlib.util.spec_from_file_location("_validation_hostile_inputs", SCRIPT)
corpus = importlib.util.module_from_spec(_spec)
sys.modules[_spec.name] = corpus  # dataclasses look their module up
_spec.loader.exec_module(corpus)

LIBRARY_CLASSES = ("dataset file", "model file", "URDF", "output path")
CASES = [c for c in corpus.cases() if c.klass in LIBRARY_CLASSES and c.owner == corpus.MINE]


@pytest.mark.parametrize("case", CASES, ids=[f"{c.klass}: {c.name}" for c in CASES])
def test_library_handles_the_case(tmp_path, case):
    row = corpus.run_case(case, tmp_path, cli=False)
    assert row["handled"] == "yes", row


def test_cli_exits_2_with_one_line(tmp_path):
    case = next(c for c in corpus.cases() if c.name == "metadata dt = \"1ms\" (text)")
    row = corpus.run_case(case, tmp_path)
    assert row["handled"] == "yes" and row["cli"].startswith("exit 2, 1 stderr line(s)"), row


def test_table_lists_every_row():
    rows = [{"class": "c", "case": "x", "command": "mfid inspect a|b", "expected": "error", "library": "ok",
             "cli": "-", "handled": "no", "fix in": "cli.py"}]
    text = corpus.table(rows)
    assert "0 of 1 cases handled" in text and "a/b" in text
