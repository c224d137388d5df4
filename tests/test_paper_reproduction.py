"""Smoke test of validation/paper_reproduction.py: `main(["--quick", "--out", tmp])` writes the quick result and
figures, and the claims table has its rows (about 25 s on a loaded 2-core machine)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

VALIDATION_DIR = Path(__file__).resolve().parents[1] / "validation"
if str(VALIDATION_DIR) not in sys.path:
    sys.path.insert(0, str(VALIDATION_DIR))  # the script imports _common from its folder


def _load():
    spec = importlib.util.spec_from_file_location("_validation_paper_reproduction",
                                                  VALIDATION_DIR / "paper_reproduction.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _claims_rows(text: str) -> list[list[str]]:
    lines = text.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("| claim (paper)"))
    header = [c.strip() for c in lines[start].strip().strip("|").split("|")]
    assert header == ["claim (paper)", "our measurement", "agree?"]
    rows = []
    for line in lines[start + 2:]:
        if not line.startswith("|"):
            break
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        assert len(cells) == 3, cells
        rows.append(cells)
    return rows


def test_paper_reproduction_quick(tmp_path):
    text = _load().main(["--quick", "--out", str(tmp_path)])
    assert text.startswith("# ")
    assert (tmp_path / "paper_reproduction_quick.md").read_text().strip() == text.strip()
    for fig in ("paper_a_quick.png", "paper_b_quick.png", "paper_c_quick.png", "paper_cost_quick.png"):
        assert (tmp_path / fig).stat().st_size > 1000, fig
    rows = _claims_rows(text)
    claims = [r[0] for r in rows]
    for needle in ("paper-a A1", "paper-a A2", "paper-b: PID with the estimated Jacobian",
                   "MF-CTC beats PID with the estimated Jacobian", "paper-b: analytic CTC beats MF-CTC",
                   "paper-c: analytic CTC beats MF-CTC", "PID arithmetic cost O(n)", "CTC arithmetic cost O(n^2)",
                   "RLS arithmetic cost O(p^2)", "paper-b: adaptive recall", "panda-task: adaptive recall"):
        assert sum(needle in c for c in claims) == 1, needle
    assert all(r[1] and "nan" not in r[1] for r in rows)
    assert all(r[2] for r in rows)
    # the cost table has one row per arm: 2, 4, 6 and 7 DoF
    cost = [line for line in text.splitlines() if line.startswith(("| planar2 |", "| panda, 4 joints |", "| ur5 |",
                                                                   "| panda |"))]
    assert len(cost) == 4
