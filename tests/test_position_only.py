"""Position-only logs: qd and qdd derived from q through the zero-phase filter, chosen explicitly
(``read_dataset(path, derive="q")``, ``mfid identify/validate --derive q``)."""

from __future__ import annotations

import json

import numpy as np
import pytest

import mfid
from mfid.cli import main
from mfid.errors import DatasetError
from mfid.io import Dataset, read_dataset
from mfid.signals import prepare
from mfid.simulation import collect

#: noise-free planar2 log: relative difference of the base parameters fitted from q alone and from the full log
POSITION_ONLY_TOL = 1e-4
#: filtered-and-differentiated qd against the true qd away from the trimmed ends [rad/s]
QD_TOL = 1e-4


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    """(full Dataset, path of the same log as a CSV with q, tau, t only)."""
    ds, _ = collect("planar2", duration=6.0, seed=2)
    folder = tmp_path_factory.mktemp("position_only")
    keep = [c for c in ds.frame.columns if not c.startswith(("qd_", "qdd_"))]
    path = folder / "positions.csv"
    ds.frame[keep].to_csv(path, index=False)
    (folder / "positions.csv.meta.json").write_text(json.dumps(ds.meta))
    return ds, path


def test_a_position_only_file_needs_the_explicit_choice(logs):
    _, path = logs
    with pytest.raises(DatasetError, match="missing column qd_1.*derive='q'"):
        read_dataset(path)
    with pytest.raises(DatasetError, match="derive must be"):
        read_dataset(path, derive="qd")
    ds = read_dataset(path, derive="q")
    assert ds.meta["derive"] == "q" and "placeholder" in ds.meta["qd"]


def test_derived_velocities_match_the_truth(logs):
    full, path = logs
    q, qd, qdd, tau, notes = prepare(read_dataset(path, derive="q"))
    assert "derived from q" in notes["qd"] and "derived from q" in notes["qdd"]
    _, _, _, _, _, rows = mfid.signals.prepare_rows(read_dataset(path, derive="q"))
    assert np.max(np.abs(qd - full.true("qd")[rows])) < QD_TOL


def test_position_only_identifies_as_the_full_log(logs):
    full, path = logs
    beta_full = np.asarray(mfid.identify(full, method="wls", robot="planar2").base["base_parameters"])
    model = mfid.identify(read_dataset(path, derive="q"), method="wls", robot="planar2")
    beta = np.asarray(model.base["base_parameters"])
    assert np.linalg.norm(beta - beta_full) / np.linalg.norm(beta_full) < POSITION_ONLY_TOL
    assert "derived from q" in model.info["qd"]


def test_in_memory_dataset_through_the_metadata(logs):
    full, _ = logs
    marked = Dataset(full.frame, {**full.meta, "derive": "q"})
    notes = prepare(marked)[4]
    assert "derived from q" in notes["qd"]
    with pytest.raises(DatasetError, match="derive must be"):
        prepare(full, derive="x")


def test_no_time_and_no_dt_is_one_error(tmp_path, logs):
    full, _ = logs
    keep = [c for c in full.frame.columns if c.startswith(("q_", "tau_"))]
    path = tmp_path / "no_time.csv"
    full.frame[keep].to_csv(path, index=False)
    with pytest.raises(DatasetError, match="needs time stamps t or the metadata dt"):
        read_dataset(path, derive="q")


def test_cli_derive_option(logs, tmp_path, capsys):
    _, path = logs
    out = tmp_path / "model.json"
    assert main(["identify", str(path), "--robot", "planar2", "--method", "wls", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--derive q" in err[0]
    assert main(["identify", str(path), "--robot", "planar2", "--method", "wls", "--derive", "q",
                 "--out", str(out)]) == 0
    assert "derived from q" in capsys.readouterr().out
    assert main(["validate", str(out), str(path), "--derive", "q", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)
