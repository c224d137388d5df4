"""Smoke tests of the validation scripts: each runs its `main(["--quick", "--out", tmp])` and the tables come out
with the expected rows and columns (the full runs and their figures live in validation/results/).

The quick modes are sized so that this whole file stays around a minute on a loaded 2-core machine.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

VALIDATION_DIR = Path(__file__).resolve().parents[1] / "validation"
SHARED_DATA = (VALIDATION_DIR.parent / ".." / "shared" / "data").resolve()
if str(VALIDATION_DIR) not in sys.path:
    sys.path.insert(0, str(VALIDATION_DIR))  # the scripts import _common from their folder


def _load(name: str):
    """Import validation/<name>.py under a private module name (no clash with mfid modules of the same name)."""
    spec = importlib.util.spec_from_file_location(f"_validation_{name}", VALIDATION_DIR / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _tables(text: str) -> list[tuple[list[str], list[list[str]]]]:
    """Markdown tables of `text` as (header, rows) of stripped cells; checks each row's width."""
    tables, block = [], []
    for line in text.splitlines() + [""]:
        if line.startswith("|"):
            block.append(line)
            continue
        if block:
            cells = [[c.strip() for c in row.strip().strip("|").split("|")] for row in block]
            header, sep, rows = cells[0], cells[1], cells[2:]
            assert all(set(c) <= set("-") for c in sep), f"bad separator row {block[1]!r}"
            for row in rows:
                assert len(row) == len(header), f"row {row} has {len(row)} cells, header {len(header)}"
            tables.append((header, rows))
            block = []
    return tables


def _table_with(text: str, column: str):
    found = [t for t in _tables(text) if column in t[0]]
    assert found, f"no table with a column {column!r}"
    return found[0]


def _run(name: str, tmp_path: Path, *extra: str) -> str:
    text = _load(name).main(["--quick", "--out", str(tmp_path), *extra])
    assert isinstance(text, str) and text.startswith("# ")
    assert (tmp_path / f"{name}_quick.md").read_text().strip() == text.strip()
    return text


def _pngs(tmp_path: Path) -> list[str]:
    return sorted(p.name for p in tmp_path.glob("*.png"))


def _float(cell: str) -> float:
    return float(cell)


def test_monte_carlo_crb(tmp_path):
    text = _run("monte_carlo_crb", tmp_path)
    header, rows = _table_with(text, "median efficiency")
    assert header[:5] == ["estimator", "median efficiency", "min efficiency", "trace ratio tr(CRB)/sum MSE",
                          "mean NEES / r"]
    assert [r[0] for r in rows] == ["OLS", "WLS (noise from OLS residuals)", "WLS, true noise levels (oracle)"]
    eff = {r[0]: _float(r[1]) for r in rows}
    assert eff["WLS (noise from OLS residuals)"] > eff["OLS"]  # tenfold heteroscedastic noise
    assert _pngs(tmp_path) == ["monte_carlo_crb_quick.png"]


def test_exact_recovery(tmp_path):
    text = _run("exact_recovery", tmp_path)
    header, rows = _table_with(text, "base-parameter error")
    assert {"robot", "method", "held-out torque error", "exported URDF vs model"} <= set(header)
    col = {h: i for i, h in enumerate(header)}
    methods = ["ols", "wls", "physical", "physical, Clarabel tol 1e-11"]
    assert [(r[col["robot"]], r[col["method"]]) for r in rows] == [
        (robot, m) for robot in ("ur5", "kinova") for m in methods]
    for r in rows:
        assert _float(r[col["held-out torque error"]]) < 1e-6  # quick logs: 2 s, still near exact
        if r[col["method"]] == "physical":
            assert _float(r[col["exported URDF vs model"]]) < 1e-9
            assert _float(r[col["min pseudo-inertia eigenvalue"]]) >= 0
    assert _pngs(tmp_path) == ["exact_recovery_quick.png"]
    header, rows = _table_with(text, "torque paired with qdd_k")
    err = {(r[0], r[1].startswith("(tau_(k-1)")): _float(r[2]) for r in rows}
    for robot in ("planar2", "ur5"):  # the ZOH alignment removes the half-step timing bias
        assert err[robot, True] < 0.1 * err[robot, False]


def test_computed_torque_exported(tmp_path):
    text = _run("computed_torque_exported", tmp_path)
    header, rows = _table_with(text, "all joints [mrad]")
    assert header[0] == "model in the controller" and len(header) == 1 + 6 + 2
    assert [r[0] for r in rows] == ["(a) CAD URDF (no payload)", "(b) exported identified URDF + sidecar",
                                    "(c) true model (payload included)"]
    rmse = [_float(r[-2]) for r in rows]
    assert rmse[2] < rmse[0]  # the true model tracks better than the CAD model
    assert "(target 1e-09: met)" in text  # the exported URDF reproduces the identified model's torques
    assert _pngs(tmp_path) == ["computed_torque_exported_quick.png"]


def test_benchmark_identification(tmp_path):
    text = _run("benchmark_identification", tmp_path)
    header, rows = _table_with(text, "ratio to the reference loop")
    assert header == ["stage", "time [s]", "per sample [us]", "ratio to the reference loop"]
    stages = [r[0] for r in rows]
    assert stages[0] == "reference: plain loop of pin.computeJointTorqueRegressor" and _float(rows[0][3]) == 1.0
    assert "mfid: regressor + normal equations + base parameters + WLS" in stages
    assert all(_float(r[1]) >= 0 for r in rows)
    assert "10000 random states" in text


def test_report(tmp_path):
    text = _run("report", tmp_path)
    header, rows = _table_with(text, "true model NRMSE (same data)")
    assert header == ["robot", "noise", "OLS NRMSE", "WLS NRMSE", "physical NRMSE", "RLS NRMSE", "batch NRMSE",
                      "true model NRMSE (same data)", "true model pooled NRMSE"]
    assert [r[:2] for r in rows] == [["planar2", "low"], ["planar2", "high"]]
    assert all(cell != "failed" for r in rows for cell in r)
    header, rows = _table_with(text, "M PD fraction")
    assert {"torque NRMSE", "pooled NRMSE", "base-param error", "M error", "C qd error", "G error",
            "fit [s]"} <= set(header)
    assert [(r[1], r[2]) for r in rows] == [(lev, m) for lev in ("low", "high")
                                           for m in ("OLS", "WLS", "physical", "RLS", "batch")]
    assert _pngs(tmp_path) == [f"report_quick_{k}.png" for k in ("G", "M", "fit_s", "nrmse")]


@pytest.mark.skipif(not (SHARED_DATA / "panda_gaz2019_exciting.csv.gz").is_file(),
                    reason="the shared real logs (../shared/data) are not present beside the project")
def test_real_logs(tmp_path):
    text = _run("real_logs", tmp_path)
    tables = _tables(text)
    panda = _table_with(text, "joint 7")
    labels = [r[0] for r in panda[1]]
    for needed in ("CAD (URDF inertials, no friction)", "mfid OLS", "mfid WLS", "mfid physically consistent",
                   "published, same log, last 30 % (Gaz et al. released model)",
                   "published, Table IV, 10 other validation trajectories",
                   "physically consistent beats the published same-data model?"):
        assert needed in labels, needed
    assert panda[0] == ["model"] + [f"joint {j}" for j in range(1, 8)] + ["mean"]
    ur10 = next(t for t in tables if t[0][:2] == ["model", "quantity"])
    assert len(ur10[0]) == 2 + 6
    assert {"CAD (URDF inertials, no payload, no friction)", "mfid physically consistent"} <= {r[0] for r in ur10[1]}
    assert "variance explained (test)" in {r[1] for r in ur10[1]}
    sarcos = _table_with(text, "joint-1 SMSE")
    assert "GPML Table 2.1: linear regression" in [r[0] for r in sarcos[1]]
    assert _pngs(tmp_path) == [f"real_logs_quick_{k}.png" for k in ("panda", "sarcos", "ur10")]


@pytest.mark.skipif(not SHARED_DATA.is_dir(), reason="../shared/data (the DeLaN data set) is not present")
def test_delan_2link(tmp_path):
    text = _run("delan_2link", tmp_path)
    header, rows = _table_with(text, "torque MSE")
    assert any(r[0] == "mfid batch trig:2" for r in rows) and any("DeLaN" in r[0] for r in rows)
    batch = next(r for r in rows if r[0] == "mfid batch trig:2")
    assert float(batch[header.index("torque MSE")]) < 4.327e-4  # better than the published DeLaN figure


def test_closed_loop_robustness_quick(tmp_path):
    text = _run("closed_loop_robustness", tmp_path)
    header, rows = _table_with(text, "diverged")
    assert len(rows) == 2 and all(r[header.index("diverged")] == "0" for r in rows)
    header, rows = _table_with(text, "real-time factor")
    assert {r[2] for r in rows} == {"pid", "pid-jac", "mfctc"}


def test_jacobian_noise(tmp_path):
    text = _run("jacobian_noise", tmp_path)
    header, rows = _table_with(text, "median J error")
    assert {r[0] for r in rows} == {"0", "1e-05"}
    paper = {r[0]: float(r[2]) for r in rows if r[1].startswith("windowed W = 8, lag 1")}
    assert paper["0"] < 0.05 < paper["1e-05"]  # exact on clean signals, lost in 1e-5 noise
    assert all(r[-1] == "no" for r in rows)


def test_covariance_honesty(tmp_path):
    text = _run("covariance_honesty", tmp_path)
    header, rows = _table_with(text, "NEES")
    assert len(rows) == 4 and {r[0] for r in rows} == {"ur5"}
    nees = {(r[2], r[3] == "every sample"): _float(r[6]) for r in rows}
    for method in ("wls", "physical"):
        assert nees[method, False] < 3.0 < nees[method, True]  # decimated: honest; every sample: optimistic


SCRIPTS = sorted(p.stem for p in VALIDATION_DIR.glob("*.py") if not p.stem.startswith("_"))
DATA_SCRIPTS = ("delan_2link", "plausible_physical", "real_logs")


def _cli(*args, env=None):
    import os
    import subprocess

    return subprocess.run([sys.executable, *args], cwd=VALIDATION_DIR, capture_output=True, text=True, timeout=120,
                          env=dict(os.environ, **(env or {})))


def test_every_script_takes_the_common_arguments():
    """--quick, --write and --out everywhere (committed results are rewritten only with --write), --data-dir
    where the shared data is read; --bogus is refused (exit 2) instead of running the benchmark."""
    for name in SCRIPTS:
        parser_text = (VALIDATION_DIR / f"{name}.py").read_text()
        shared_flags = "add_output_arguments(parser" in parser_text and "parse_args(parser, argv)" in parser_text
        assert shared_flags or "bench_main(argv" in parser_text, name  # _bench.bench_main uses the same two
    r = _cli("delan_2link.py", "--bogus")
    assert r.returncode == 2 and "unrecognized arguments: --bogus" in r.stderr


@pytest.mark.parametrize("name", DATA_SCRIPTS)
def test_missing_shared_data_is_one_line_exit_2(name, tmp_path):
    before = {p.name: p.stat().st_mtime_ns for p in (VALIDATION_DIR / "results").iterdir()}
    r = _cli(f"{name}.py", "--quick", env={"MFID_DATA_DIR": str(tmp_path / "absent")})
    assert r.returncode == 2, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "--data-dir" in r.stderr and "Traceback" not in r.stderr
    r = _cli(f"{name}.py", "--quick", "--data-dir", str(tmp_path / "also_absent"))
    assert r.returncode == 2 and str(tmp_path / "also_absent") in r.stderr
    assert {p.name: p.stat().st_mtime_ns for p in (VALIDATION_DIR / "results").iterdir()} == before


def test_results_are_written_only_with_write_or_out(tmp_path):
    common = _load("_common")
    import argparse

    parser = argparse.ArgumentParser()
    common.add_output_arguments(parser, data=True)
    assert common.parse_args(parser, ["--write"]).out == common.RESULTS
    assert common.parse_args(parser, ["--out", str(tmp_path)]).out == tmp_path
    scratch = common.parse_args(parser, ["--quick"]).out
    assert scratch != common.RESULTS and scratch.is_dir() and common.RESULTS not in scratch.parents


def test_progress_counter_never_overruns(capsys):
    common = _load("_common")
    progress = common.Progress(2)
    for _ in range(3):
        progress.step("case")
    lines = capsys.readouterr().out.splitlines()
    assert [ln.split()[0] for ln in lines] == ["[1/2", "[2/2", "[3/3"]
