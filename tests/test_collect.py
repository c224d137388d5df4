"""`mfid collect` and `mfid demo`: logged data satisfy the true dynamics; the CLI behaves."""

import json
import subprocess
import sys

import numpy as np
import pytest

import mfid
from mfid.simulation import collect
from mfid.io import read_dataset
from mfid.robots import load_robot

ID_TOL = 1e-9  # relative: true columns vs inverse dynamics
QDD_FD_TOL = 0.1  # relative RMS: central differences of noise-free qd vs true qdd (the torque is a
# zero-order hold, so qdd jumps at every step and planar2's damping mode has a 20 ms time constant)


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "mfid", *args], capture_output=True, text=True, timeout=300)


@pytest.mark.parametrize("name", ["planar2", "z1"])
def test_true_columns_satisfy_inverse_dynamics(name):
    ds, summary = collect(name, duration=1.0, seed=2)
    robot = load_robot(name)
    tau = robot.inverse_dynamics(ds.true("q"), ds.true("qd"), ds.true("qdd"))
    assert np.linalg.norm(tau - ds.true("tau")) < ID_TOL * np.linalg.norm(tau)
    assert ds.meta["robot"] == name and ds.meta["source"] == "simulated"
    assert summary.samples == ds.N == 1000
    # noise-free: the logged channels equal the truth, and qdd is a good derivative
    assert np.array_equal(ds.q, ds.true("q")) and np.array_equal(ds.tau, ds.true("tau"))
    if name == "z1":
        return  # stiff wrist friction: qdd jumps within a step, central differences are not meant to match
    inner = slice(50, -5)  # skip the start-up transient of the PID
    err = ds.qdd[inner] - ds.true("qdd")[inner]
    assert np.sqrt(np.mean(err**2)) < QDD_FD_TOL * np.sqrt(np.mean(ds.true("qdd")[inner] ** 2))


def test_noise_levels_and_seed():
    a, _ = collect("planar2", duration=0.5, noise_q=1e-3, noise_tau=0.1, seed=4)
    b, _ = collect("planar2", duration=0.5, noise_q=1e-3, noise_tau=0.1, seed=4)
    assert np.array_equal(a.q, b.q)
    assert np.std(a.q - a.true("q")) == pytest.approx(1e-3, rel=0.1)
    assert np.std(a.tau - a.true("tau")) == pytest.approx(0.1, rel=0.1)
    assert "Butterworth" in a.meta["qdd"]


def test_cli_collect_then_inspect(tmp_path):
    out = tmp_path / "log.csv.gz"
    r = _cli("collect", "--robot", "planar2", "--controller", "excite", "--duration", "0.5", "--dt", "0.001",
             "--noise-q", "1e-4", "--noise-qd", "1e-3", "--noise-tau", "0.01", "--seed", "3", "--out", str(out),
             "--json")
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout)
    assert summary["samples"] == 500 and len(summary["tracking_rmse"]) == 2
    ds = read_dataset(out)
    assert ds.meta["seed"] == 3 and ds.meta["noise"]["q"] == 1e-4
    r = _cli("inspect", str(out), "--json")
    assert r.returncode == 0 and json.loads(r.stdout)["samples"] == 500


@pytest.mark.parametrize(
    "args, match",
    [
        (["--robot", "nosuch"], "unknown robot 'nosuch'"),
        (["--duration", "-1"], "--duration"),
        (["--dt", "0"], "--dt"),
        (["--noise-q", "-1"], "noise on q"),
        (["--out", "/tmp/x.txt"], "suffix"),
    ],
)
def test_cli_collect_bad_input(tmp_path, args, match):
    base = {"--robot": "planar2", "--duration": "0.1", "--out": str(tmp_path / "o.parquet")}
    for k, v in zip(args[::2], args[1::2]):
        base[k] = v
    argv = ["collect"] + [x for kv in base.items() for x in kv]
    r = _cli(*argv)
    assert r.returncode == 2, r.stderr
    assert match in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert not list(tmp_path.iterdir())  # nothing half-written


def test_cli_robots():
    r = _cli("robots", "--json")
    assert r.returncode == 0
    names = {row["name"]: row["dof"] for row in json.loads(r.stdout)["robots"]}
    assert names["planar2"] == 2 and names["panda"] == 7 and names["ur5"] == 6
    r = _cli("robots")
    assert "planar2" in r.stdout and "kinova" in r.stdout


def test_demo_runs(tmp_path):
    r = _cli("demo", "--out-dir", str(tmp_path), "--duration", "4")
    assert r.returncode == 0, r.stderr
    assert "planar2" in r.stdout
    assert (tmp_path / "planar2_mfctc_excite_task.parquet").exists()
    assert "parameter error" in r.stdout and "closed loop" in r.stdout


def test_unknown_keyword_raises_type_error():
    with pytest.raises(TypeError):
        collect("planar2", duration=1.0, nosuch=1)
    with pytest.raises(mfid.MfidError, match="unknown controller"):
        collect("planar2", "nosuch", duration=1.0)


@pytest.mark.parametrize("robot, scenario, rows", [("planar2", "paper-b", None), ("panda", "panda-task", 1)])
def test_mfctc_log_records_how_the_controller_learned(robot, scenario, rows):
    """A closed-loop MF-CTC log says how its RLS learned (the log depends on it): the learned parameters, the
    equations per update (learn_rows="auto": the whole sample on planar2, one of 7 on the Panda) and the
    forgetting factor per update (lam^(1/n) with one equation)."""
    ds, summary = collect(robot, "mfctc", scenario=scenario, duration=0.05, seed=0)
    rls = ds.meta["rls"]
    n = ds.n
    assert rls["learn_rows"] == rows and rls["parameters"] == {"planar2": 18, "panda": 308}[robot]
    assert rls["lam_per_update"] == pytest.approx(0.98 if rows is None else 0.98 ** (1 / n), rel=1e-15)
    assert summary.scenario["learn_rows"] == rows
