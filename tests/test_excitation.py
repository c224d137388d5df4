"""Fourier-series excitation: derivatives, limits, and the joint PID that tracks it."""

import numpy as np
import pytest

import mfid
from mfid.control import FourierTrajectory, random_fourier_trajectory
from mfid.robots import load_robot

FD_TOL = 1e-6  # relative: analytic derivatives vs central differences
FINE_GRID = 20_000  # 10x the design grid: limits are checked off the design points


@pytest.mark.parametrize("name", ["planar2", "ur5", "panda", "kinova"])
def test_limits_respected_on_a_fine_grid(name):
    robot = load_robot(name)
    vel = np.minimum(robot.velocity_limit, 2.0)
    traj = random_fourier_trajectory(robot.lower, robot.upper, vel, rng=np.random.default_rng(3),
                                     acceleration_limit=np.full(robot.n, 5.0))
    q, qd, qdd = traj.evaluate(np.linspace(0, traj.period, FINE_GRID))
    assert np.all(q >= robot.lower) and np.all(q <= robot.upper)
    assert np.all(np.abs(qd) <= vel * 0.801)
    assert np.all(np.abs(qdd) <= 5.0 * 0.801)
    # every joint moves (excitation is not degenerate)
    assert np.all(np.ptp(q, axis=0) > 0.05)


def test_derivatives_match_finite_differences():
    traj = random_fourier_trajectory([-1, -2], [1, 2], [1, 1], rng=np.random.default_rng(0))
    t = np.linspace(0.3, 9.0, 50)
    h = 1e-5
    q_p, qd_p, _ = traj.evaluate(t + h)
    q_m, qd_m, _ = traj.evaluate(t - h)
    _, qd, qdd = traj.evaluate(t)
    assert np.linalg.norm((q_p - q_m) / (2 * h) - qd) < FD_TOL * np.linalg.norm(qd)
    assert np.linalg.norm((qd_p - qd_m) / (2 * h) - qdd) < FD_TOL * np.linalg.norm(qdd)


def test_periodic_and_round_trips():
    traj = random_fourier_trajectory([-1, -1, -1], [1, 1, 1], [2, 2, 2], rng=np.random.default_rng(1), f_base=0.2)
    assert traj.period == pytest.approx(5.0)
    q0, _, _ = traj.evaluate(0.0)
    q1, _, _ = traj.evaluate(traj.period)
    assert np.allclose(q0, q1, atol=1e-12)
    again = FourierTrajectory.from_dict(traj.to_dict())
    assert np.array_equal(again.evaluate(1.234)[0], traj.evaluate(1.234)[0])


def test_bad_limits():
    with pytest.raises(mfid.MfidError, match="upper limit must exceed"):
        random_fourier_trajectory([1.0], [0.0], [1.0], rng=np.random.default_rng(0))
    with pytest.raises(mfid.MfidError, match="harmonics"):
        random_fourier_trajectory([0.0], [1.0], [1.0], rng=np.random.default_rng(0), harmonics=0)
