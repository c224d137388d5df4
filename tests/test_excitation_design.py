"""Optimal excitation: the optimised Fourier series conditions the base regressor better, within limits."""

import numpy as np
import pytest

import mfid
from mfid.excitation_design import excitation_criterion, optimize_excitation
from mfid.robots import load_robot


def test_optimised_excitation_is_better_conditioned_and_feasible():
    robot = load_robot("planar2")
    traj, report = optimize_excitation(robot, harmonics=3, samples=40, grid=200, starts=1, max_iter=15, seed=1)
    run = report["runs"][0]
    assert run["optimised"] < run["initial"]  # cond(W_b) went down
    assert report["limits_ok_on_10x_grid"]
    q, qd, qdd = traj.evaluate(np.linspace(0, traj.period, 4000))
    assert np.all(np.abs(qd) <= 2.0 + 1e-9) and np.all(np.abs(qdd) <= 5.0 + 1e-9)
    assert np.all(q >= robot.lower) and np.all(q <= robot.upper)


def test_criteria():
    rng = np.random.default_rng(0)
    W = rng.standard_normal((50, 4))
    assert np.exp(excitation_criterion(W, "cond")) == pytest.approx(np.linalg.cond(W))
    assert excitation_criterion(W, "logdet") == pytest.approx(-np.linalg.slogdet(W.T @ W / 50)[1])
    with pytest.raises(mfid.MfidError, match="criterion"):
        excitation_criterion(W, "nope")


def test_collect_with_optimised_excitation():
    from mfid.simulation import collect

    ds, summary = collect("planar2", duration=1.0, optimize=True, seed=2)
    design = summary.excitation_design
    assert design["best"] < min(r["initial"] for r in design["runs"])
    assert ds.meta["excitation_design"]["base_rank"] == design["base_rank"]
