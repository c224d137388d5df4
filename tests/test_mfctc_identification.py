"""Smoke test of validation/mfctc_identification.py --quick: the tables come out, with the Jacobian error of the
MF-CTC log, the plausibility of the physical fits and a ratio per method and test log."""

from __future__ import annotations

import importlib.util
from pathlib import Path

VALIDATION_DIR = Path(__file__).resolve().parents[1] / "validation"


def _script(monkeypatch):
    """The validation script as a module (its folder on sys.path for _common)."""
    monkeypatch.syspath_prepend(str(VALIDATION_DIR))
    spec = importlib.util.spec_from_file_location("_validation_mfctc_identification",
                                                  VALIDATION_DIR / "mfctc_identification.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_quick_run_prints_the_comparison(tmp_path, monkeypatch):
    module = _script(monkeypatch)
    text = module.main(["--quick", "--out", str(tmp_path)])
    assert (tmp_path / "mfctc_identification_quick.md").read_text().strip() == text.strip()
    assert "controller's Jacobian error" in text and "inside the joint limits: yes" in text
    rows = [line for line in text.splitlines() if line.startswith(("| MF-CTC | physical", "| PID | physical"))]
    assert len(rows) == 4 and all("masses x" in r and "URDF" in r for r in rows)  # physical, physical-states
    assert "elbow changes sign" in text and "Floor (the true parameters'" in text
    ratios = [line for line in text.splitlines() if line.startswith("| planar2 |")]
    assert len(ratios) == 8  # 4 methods x 2 test logs
    assert all(float(r.split("|")[4]) > 0 for r in ratios)


RF_TOL = 1e-4  # relative base-parameter error of the regressor-filtered fit on a noise-free log


def test_regressor_filtered_fit_recovers_the_truth_from_a_chattering_mfctc_log(monkeypatch):
    """Noise-free MF-CTC log: the per-sample zero-order-hold equations filtered at the regressor level give the
    true base parameters (the pipeline's q/qd/tau filtering leaves a floor on such a log: its chatter is
    nonzero)."""
    module = _script(monkeypatch)
    import mfid
    from mfid.best_in_class import parameter_error
    from mfid.simulation import collect

    rob = mfid.load_robot("planar2")
    ds, _ = collect("planar2", "mfctc", scenario="excite-task", duration=4.0, seed=1)
    assert module.chatter_fraction(rob, ds) > 0
    model = module.fit(ds, "physical", rob, "planar2")  # the pipeline: filtering="auto" is "regressor" here
    assert model.info["filtering"].startswith("regressor")
    assert parameter_error(model, ds, rob).relative_error < RF_TOL
    assert model.info["plausibility"]["plausible"]
