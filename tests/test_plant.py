"""The black-box plant: energy conservation, dissipation, saturation, noise, disturbance, payload."""

import dataclasses

import numpy as np
import pytest

import mfid
from mfid.plant import Measurement, Noise, Plant
from mfid.robots import load_robot

ENERGY_DRIFT_TOL = 1e-6  # relative drift over 10 s at dt = 1 ms (RK4)
ID_TOL = 1e-9


@pytest.fixture(scope="module")
def planar2():
    return load_robot("planar2")


def test_energy_conserved_without_damping_friction_torque(planar2):
    plant = Plant(planar2, q0=np.array([0.4, -0.8]), qd0=np.array([1.0, -0.5]), damping=False, coulomb=False,
                  torque_limit=None)
    E0 = plant.energy()
    energies = [E0]
    for _ in range(10_000):
        plant.step(np.zeros(2))
        energies.append(plant.energy())
    energies = np.array(energies)
    scale = max(abs(E0), np.ptp(energies), 1.0)
    assert np.max(np.abs(energies - E0)) / scale < ENERGY_DRIFT_TOL
    assert plant.t == pytest.approx(10.0)


def test_energy_decreases_monotonically_with_damping(planar2):
    plant = Plant(planar2, q0=np.array([1.0, 0.5]), qd0=np.array([2.0, -3.0]))
    energies = [plant.energy()]
    for _ in range(3000):
        plant.step(np.zeros(2))
        energies.append(plant.energy())
    assert np.all(np.diff(energies) < 0)
    assert energies[-1] < 0.5 * energies[0] or energies[0] - energies[-1] > 1.0


def test_ground_truth_acceleration_satisfies_inverse_dynamics():
    robot = load_robot("z1")  # URDF damping and Coulomb friction
    rng = np.random.default_rng(0)
    plant = Plant(robot, q0=np.full(robot.n, 0.2), tau_dist=lambda t: np.full(robot.n, 0.1 * np.sin(t)))
    gt = plant.ground_truth
    for _ in range(20):
        q, qd = gt.q.copy(), gt.qd.copy()
        plant.step(rng.normal(0, 2, robot.n))
        tau = robot.inverse_dynamics(q, qd, gt.qdd)
        assert np.linalg.norm(tau - gt.tau_applied - gt.tau_dist) < ID_TOL * max(1, np.linalg.norm(tau))


def test_torque_saturation(planar2):
    plant = Plant(planar2)
    meas = plant.step(np.array([100.0, -50.0]))
    assert np.array_equal(meas.tau, [18.0, -18.0])
    assert np.array_equal(plant.ground_truth.tau_applied, [18.0, -18.0])


def test_measurement_noise_is_seeded(planar2):
    noise = Noise(q=1e-3, qd=1e-2, tau=0.1, x=1e-3)
    a = [Plant(planar2, noise=noise, seed=5).step(np.ones(2)) for _ in range(2)]
    b = Plant(planar2, noise=noise, seed=6).step(np.ones(2))
    assert np.array_equal(a[0].q, a[1].q) and np.array_equal(a[0].x, a[1].x)
    assert not np.array_equal(a[0].q, b.q)
    truth = Plant(planar2).step(np.ones(2))
    assert 0 < np.abs(a[0].tau - truth.tau).max() < 1.0


def test_noise_statistics(planar2):
    plant = Plant(planar2, noise=Noise(q=0.01), seed=1, q0=np.array([0.1, 0.2]))
    errs = np.array([plant.measure().q - plant.ground_truth.q for _ in range(4000)])
    assert np.std(errs) == pytest.approx(0.01, rel=0.05)


def test_controller_sees_measurements_only(planar2):
    fields = {f.name for f in dataclasses.fields(Measurement)}
    assert fields == {"t", "q", "qd", "tau", "x"}
    plant = Plant(planar2)
    public = {name for name in vars(plant) if not name.startswith("_")}
    assert "robot" not in public and "model" not in public
    assert plant.ground_truth.robot is planar2  # reachable only under the explicit name


def test_disturbance_moves_the_arm(planar2):
    still = Plant(planar2, q0=np.zeros(2), damping=False)
    pushed = Plant(planar2, q0=np.zeros(2), damping=False, tau_dist=lambda t: np.array([0.0, 1.0]))
    for _ in range(100):
        still.step(np.zeros(2))
        pushed.step(np.zeros(2))
    assert pushed.ground_truth.q[1] - still.ground_truth.q[1] > 1e-4
    # the measured torque is the commanded one: the disturbance is not measured
    assert np.array_equal(pushed.measure().tau, np.zeros(2))


def test_payload_change_mid_run(planar2):
    plant = Plant(planar2, payload=(0.05, 0.5))
    hold = planar2.gravity(np.zeros(2))
    for _ in range(40):
        plant.step(hold)
    assert not plant.ground_truth.payload_added
    for _ in range(20):
        plant.step(hold)
    assert plant.ground_truth.payload_added
    assert plant.ground_truth.robot.inertial_parameters()[10] == pytest.approx(1.5)
    assert plant.ground_truth.qd[1] < -1e-3  # the extra mass pulls the tip down


def test_continuous_joint_robot_runs():
    kinova = load_robot("kinova")
    plant = Plant(kinova, q0=np.array([0.0, 3.0, 3.0, 0.0, 3.0, 0.0]))
    for _ in range(20):
        meas = plant.step(np.zeros(6))
    assert meas.q.shape == (6,) and np.all(np.isfinite(meas.q))


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"dt": 0.0}, "dt must be > 0"),
        ({"q0": np.zeros(3)}, "initial state"),
        ({"stiffness": np.ones(3)}, "stiffness"),
        ({"noise": None, "seed": 0, "substeps": 0}, "substeps"),
    ],
)
def test_bad_plant_settings(planar2, kwargs, match):
    with pytest.raises(mfid.MfidError, match=match):
        Plant(planar2, **kwargs)


def test_bad_noise_and_torque(planar2):
    with pytest.raises(mfid.MfidError, match="noise on q"):
        Noise(q=-1.0)
    with pytest.raises(mfid.MfidError, match="finite array of shape"):
        Plant(planar2).step(np.array([np.nan, 0.0]))


def test_stiffness_is_a_spring(planar2):
    plant = Plant(planar2, q0=np.array([0.1, 0.0]), stiffness=[100.0, 100.0], damping=False, torque_limit=None)
    hold = planar2.gravity(np.zeros(2))  # cancel gravity at the rest point
    qs = []
    for _ in range(500):
        plant.step(hold)
        qs.append(plant.ground_truth.q[0])
    assert min(qs) < 0  # oscillates through the rest position


def test_implicit_friction_step_converges_near_stiction():
    """A z1 state from an excitation log where the damped Newton solve of the backward-Euler friction
    step needed 31-40 iterations (wrist joints near zero velocity, width 0.02 rad/s): it converges and
    the result is stationary for Phi (the step's optimality condition)."""
    z1 = load_robot("z1")
    plant = Plant(z1)
    q = np.array([0.5773639318435234, 0.7324513563143271, -0.3035264159736521, -0.629507136165526,
                  -0.4685990930470078, -0.31465704089632346])
    qd = np.array([0.383917742075845, 0.3717205024912089, -0.5732278023744567, -0.000783241303609477,
                   -0.07239367101378434, -0.00988532798634917])
    h = 5e-4
    v = plant._friction_flow(q, qd, h)
    M = z1.mass_matrix(q)
    grad = M @ (v - qd) + h * (z1.damping * v + z1.coulomb * np.tanh(v / z1.coulomb_width))
    assert np.max(np.abs(grad)) < ID_TOL * (1 + np.max(np.abs(M @ qd)))
