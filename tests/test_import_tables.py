"""``import_log`` / ``mfid import`` of tables: headerless CSV, list-valued (ROS 2 style) columns, column
maps and patterns, joint names, declared units, run labels; and ``import_table`` for old callers.

The source is a smooth Panda trajectory with ``tau = robot.inverse_dynamics(q, qd, qdd)``; every
import must give back its t, q, qd, tau to TOL (CSV floats are written in round-trip form, so only
declared unit conversions can round).
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

import mfid
from mfid.io import Dataset, import_table, read_dataset
from mfid.io.importers import import_log
from test_import_cli import TOL, assert_same, panda_source, run_import

N = 50
ARM = [f"panda_joint{k}" for k in range(1, 8)]
FINGERS = ["panda_finger_joint2", "panda_finger_joint1"]


@pytest.fixture(scope="module")
def source():
    assert list(mfid.load_robot("panda").joint_names) == ARM
    return panda_source(N)


def ros2_frame(ds: Dataset, seed: int = 0, text: bool = True) -> pd.DataFrame:
    """One row per sample: name, position, velocity, effort lists (fingers added, order shuffled per row)."""
    rng = np.random.default_rng(seed)
    rows = []
    names = np.array(ARM + FINGERS)
    q, qd, tau, t = ds.q, ds.qd, ds.tau, ds.t
    for k in range(ds.N):
        values = [np.append(q[k], [0.04, 0.04]), np.append(qd[k], [0, 0]), np.append(tau[k], [1, 1])]
        order = rng.permutation(9)
        cells = [names[order].tolist()] + [v[order].tolist() for v in values]
        if text:  # as a CSV export writes them: "[a, b]" and "['j1', 'j2']"
            cells = [str(c) for c in cells]
        rows.append(dict(zip(["name", "position", "velocity", "effort"], cells), stamp=t[k]))
    return pd.DataFrame(rows)


def test_headerless_csv_with_layout_and_with_an_index_map(source, tmp_path):
    path = tmp_path / "raw.csv"
    frame = source.frame[["t", *(f"{b}_{j}" for b in ("q", "qd", "tau") for j in range(1, 8))]]
    frame.insert(1, "counter", np.arange(N))
    frame.to_csv(path, index=False, header=False)
    out = tmp_path / "out.parquet"
    assert run_import([str(path), "--no-header", "--layout", "t,_,q:7,qd:7,tau:7", "--out", str(out)]) == 0
    ds = read_dataset(out)
    assert_same(ds, source)
    assert ds.columns[:2] == ["t", "q_1"] and "0" not in ds.columns  # skipped and unnamed columns dropped
    by_index = {"0": "t", **{str(2 + 7 * b + j): f"{name}_{j + 1}"
                             for b, name in enumerate(("q", "qd", "tau")) for j in range(7)}}
    assert_same(import_log(path, header=False, columns=by_index), source)


def test_list_valued_csv_selects_and_orders_joints_by_name(source, tmp_path):
    path = tmp_path / "ros2.csv"
    ros2_frame(source).to_csv(path, index=False)
    out = tmp_path / "out.csv"
    assert run_import([str(path), "--robot", "panda", "--map", "stamp=t", "--out", str(out)]) == 0
    ds = read_dataset(out)
    assert_same(ds, source)
    assert ds.meta["import"]["dropped_joints"] == sorted(FINGERS) and ds.meta["joint_names"] == ARM
    assert not {"name", "position", "velocity", "effort"} & set(ds.columns)  # consumed, not kept


def test_list_valued_parquet_and_explicit_list_map(source, tmp_path):
    frame = ros2_frame(source, text=False).rename(columns={"position": "pos", "name": "joints"})
    path = tmp_path / "ros2.parquet"
    frame.to_parquet(path)
    ds = import_log(path, robot="panda",
                    columns={"stamp": "t", "joints": "name", "pos": "q", "velocity": "qd", "effort": "tau"})
    assert_same(ds, source)


def test_list_valued_without_names_and_ragged_rows(source, tmp_path):
    frame = pd.DataFrame({"t": source.t, **{c: [str(r.tolist()) for r in getattr(source, b)]
                                            for c, b in (("position", "q"), ("velocity", "qd"), ("effort", "tau"))}})
    path = tmp_path / "lists.csv"
    frame.to_csv(path, index=False)
    assert_same(import_log(path), source)
    frame.loc[7, "effort"] = "[1.0, 2.0]"
    frame.to_csv(path, index=False)
    with pytest.raises(mfid.DatasetError, match=r"ragged lists: effort has 2 value\(s\) at row 7 .* but 7"):
        import_log(path)
    frame.loc[7, "effort"] = "[1.0, oops]"
    frame.to_csv(path, index=False)
    with pytest.raises(mfid.DatasetError, match=r"column effort at row 7 .*expected a list of numbers"):
        import_log(path)


def test_patterns_units_and_kept_columns(source, tmp_path):
    """Degrees and milliseconds declared, 0-based integer pattern, joint-name pattern, extra column kept."""
    frame = pd.DataFrame({"time_ms": source.t * 1000, "temperature": 30.0})
    for j, name in enumerate(ARM):
        frame[f"pos{j}"] = np.degrees(source.q[:, j])
        frame[f"velocity_{j + 1}"] = np.degrees(source.qd[:, j])
        frame[f"{name}/effort"] = source.tau[:, j]
    frame["panda_finger_joint1/effort"] = 3.0
    path = tmp_path / "wide.csv"
    frame.to_csv(path, index=False)
    out = tmp_path / "out.parquet"
    assert run_import([str(path), "--map", "time_ms=t,pos{i}=q_{i+1}", "--map", "velocity_{i}=qd_{i}",
                       "--map", "{name}/effort=tau_{name}", "--robot", "panda", "--time-unit", "ms",
                       "--angle-unit", "deg", "--out", str(out)]) == 0
    ds = read_dataset(out)
    assert_same(ds, source)
    assert ds.frame["temperature"].eq(30.0).all()
    record = ds.meta["import"]
    assert record["converted"] == ["t: ms -> s (divided by 1000)", "q, qd: deg -> rad (times pi/180)"]
    assert record["units"] == {"time": "ms", "angle": "deg"} and record["dropped_joints"] == ["panda_finger_joint1"]
    assert record["column_map"]["pos0"] == "q_1" and record["column_map"]["panda_joint7/effort"] == "tau_7"


def test_string_run_labels_kept_and_combined_with_files(source, tmp_path):
    labels = np.where(np.arange(N) < 20, "warm-up", "007")  # "007" stays a string, not the number 7
    frame = source.frame.assign(run=labels, t=np.r_[source.t[:20], source.t[20:] - source.t[20]])
    a, b = tmp_path / "day1.csv", tmp_path / "day2.csv"
    frame.to_csv(a, index=False)
    frame.to_csv(b, index=False)
    out = tmp_path / "runs.csv"
    assert run_import([str(a), "--run-column", "run", "--out", str(out)]) == 0
    ds = read_dataset(out)
    assert ds.frame["trajectory"].tolist() == labels.tolist() and ds.segments() == [(0, 20), (20, N)]
    both = import_log([a, b], run_column="run")
    assert list(both.frame["trajectory"].unique()) == ["day1/warm-up", "day1/007", "day2/warm-up", "day2/007"]
    frame.rename(columns={"run": "trajectory"}).to_csv(a, index=False)  # a trajectory column is kept as is
    assert import_log(a).frame["trajectory"].tolist() == labels.tolist()
    numeric = np.where(np.arange(N) < 20, "001", "002")  # labels that look like numbers stay strings
    frame.assign(run=numeric).to_csv(a, index=False)
    assert import_log(a, run_column="run").frame["trajectory"].tolist() == numeric.tolist()


def test_bad_maps_and_options(tmp_path):
    path = tmp_path / "log.csv"
    pd.DataFrame({"t": [0.0, 1.0], "a": [1.0, 2.0], "b": [0.0, 0.0], "c": [1.0, 1.0], "d": [2.0, 2.0]}).to_csv(
        path, index=False)
    base = {"b": "qd_1", "c": "tau_1"}
    with pytest.raises(mfid.DatasetError, match=r"sends a, d all to q_1"):
        import_log(path, columns={**base, "a": "q_1", "d": "q_1"})
    with pytest.raises(mfid.DatasetError, match=r"absent from the file: pos\{i\}"):
        import_log(path, columns={**base, "pos{i}": "q_{i}"})
    with pytest.raises(mfid.DatasetError, match=r"2 joint names given .* selected by name only"):
        import_log(path, columns={**base, "a": "q_1"}, joints="j1,j2")
    with pytest.raises(mfid.DatasetError, match=r"expected SRC=OURS"):
        run_import([str(path), "--map", "a", "--out", str(tmp_path / "x.csv")])
    with pytest.raises(mfid.DatasetError, match=r"layout names the columns of a headerless file"):
        import_log(path, layout="t,q:1,qd:1,tau:1,_")
    with pytest.raises(mfid.DatasetError, match=r"unknown kind of log"):
        import_log(tmp_path)
    with pytest.raises(mfid.DatasetError, match=r"nosuch.csv: file not found"):
        import_log(tmp_path / "nosuch.csv")
    ds = import_log(path, columns={**base, "a": "q_1"}, meta={"controller": "teleop"})
    assert ds.meta["controller"] == "teleop" and ds.meta["source"] == "real" and "d" in ds.columns
    wide = pd.read_csv(path).assign(name="arm 1")  # a scalar name column beside numbered columns is kept
    wide.to_csv(path, index=False)
    assert import_log(path, columns={**base, "a": "q_1"}).frame["name"].eq("arm 1").all()


def test_import_table_keeps_string_labels_and_names_bad_rows(tmp_path):
    path = tmp_path / "old.csv"
    frame = pd.DataFrame({"time_ms": [0.0, 1.0, 0.0], "pos0": [0.0, 90.0, 180.0], "vel0": 0.0, "eff0": 1.0,
                          "run": ["a", "a", "b"]})
    frame.to_csv(path, index=False)
    ds = import_table(path, {"t": "time_ms", "q": "pos{j}", "qd": "vel{j}", "tau": "eff{j}", "trajectory": "run"},
                      scale={"t": 1e-3, "q": math.pi / 180})
    assert ds.frame["trajectory"].tolist() == ["a", "a", "b"] and len(ds.segments()) == 2
    np.testing.assert_allclose(ds.q[:, 0], [0, math.pi / 2, math.pi], rtol=0, atol=TOL)
    frame["pos0"] = frame["pos0"].astype(object)
    frame.loc[1, "pos0"] = "ninety"
    frame.to_csv(path, index=False)
    with pytest.raises(mfid.DatasetError, match=r"q_1 has a non-numeric value 'ninety' at row 1"):
        import_table(path, {"q": "pos{j}", "qd": "vel{j}", "tau": "eff{j}"})
