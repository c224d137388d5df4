"""The reference logs shipped in datasets/ load and satisfy the true dynamics."""

from pathlib import Path

import numpy as np
import pytest

from mfid.io import read_dataset
from mfid.robots import load_robot

ID_TOL = 1e-9  # relative
DATASETS = Path(__file__).resolve().parents[1] / "datasets"
FILES = ["planar2_excite.parquet", "planar2_excite_noisy.csv.gz", "ur5_excite_noisy.parquet"]


@pytest.mark.parametrize("name", FILES)
def test_reference_log(name):
    ds = read_dataset(DATASETS / name)
    robot = load_robot(ds.meta["robot"])
    assert ds.n == robot.n and ds.meta["source"] == "simulated"
    tau = robot.inverse_dynamics(ds.true("q"), ds.true("qd"), ds.true("qdd"))
    assert np.linalg.norm(tau - ds.true("tau")) < ID_TOL * np.linalg.norm(tau)
    assert name in (DATASETS / "README.md").read_text()
