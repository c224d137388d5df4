"""Smoke test of validation/mfctc_identification.py --quick: the tables come out, with the Jacobian error of the
MF-CTC log, the plausibility of the physical fits and a ratio per method and test log."""

from __future__ import annotations

import importlib.util
from pathlib import Path

VALIDATION_DIR = Path(__file__).resolve().parents[1] / "validation"


def test_quick_run_prints_the_comparison(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(VALIDATION_DIR))
    spec = importlib.util.spec_from_file_location("_validation_mfctc_identification",
                                                  VALIDATION_DIR / "mfctc_identification.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    text = module.main(["--quick", "--out", str(tmp_path)])
    assert (tmp_path / "mfctc_identification_quick.md").read_text().strip() == text.strip()
    assert "controller's Jacobian error" in text and "inside the joint limits: yes" in text
    rows = [line for line in text.splitlines() if line.startswith("| MF-CTC | physical") or
            line.startswith("| PID | physical")]
    assert len(rows) == 2 and all("masses x" in r and "URDF" in r for r in rows)
    ratios = [line for line in text.splitlines() if line.startswith("| planar2 |")]
    assert len(ratios) == 6  # 3 methods x 2 test logs
    assert all(float(r.split("|")[4]) > 0 for r in ratios)
