"""Scenarios and the harness: references and their derivatives, the baselines' use of the true
model (Slotine-Li regressor identity, task-space CTC), robustness (noisy seeds of paper-b, a
+50 % payload, the 6- and 7-DoF tasks with a payload change), and `collect` for closed loops."""

import numpy as np
import pytest

import mfid
from mfid.simulation import NOISY, collect, inverse_kinematics, run_scenario, seed_sweep
from mfid.control import ControlError, SlotineLiAdaptive, get_scenario, make_controller, scenario_names
from mfid.control.scenarios import circle_reference, paper_b_disturbance, paper_b_reference, paper_c_reference
from mfid.robots import load_robot

FD_TOL = 1e-6  # relative: reference derivatives vs central differences
ID_TOL = 1e-9  # relative: Slotine-Li regressor times true parameters vs M, C, G, D
NOISY_SEEDS = range(4)  # a handful here; validation runs seed_sweep(seeds=range(50))
NOISY_RMSE_MAX = 0.01  # m: MF-CTC on paper-b with NOISY measurements, after warm-up (measured ~4 mm)
PAYLOAD_RMSE_MAX = 0.002  # m: MF-CTC on paper-b with +50 % mass on the last link at t = 5 s
TASK3D_RMSE_MAX = 0.005  # m: MF-CTC on the 6- and 7-DoF circles with a 1 kg payload mid-run


@pytest.mark.parametrize("ref", [paper_b_reference, paper_c_reference, circle_reference(np.array([0.3, 0.1, 0.5]))])
def test_reference_derivatives(ref):
    h = 1e-5
    for t in (0.3, 2.0, 7.7):
        x, v, a = ref(t)
        xp, vp, _ = ref(t + h)
        xm, vm, _ = ref(t - h)
        assert np.allclose((xp - xm) / (2 * h), v, rtol=FD_TOL, atol=FD_TOL)
        assert np.allclose((vp - vm) / (2 * h), a, rtol=FD_TOL, atol=FD_TOL)


def test_paper_definitions():
    x, _, _ = paper_b_reference(3.0)
    assert np.allclose(x, [0.05 + 3 / 15, np.sin(0.3) - 0.9])
    assert np.array_equal(paper_b_disturbance(4.999), [0.0, 0.0])
    assert np.allclose(paper_b_disturbance(6.0), [0.5 * np.sin(12.0), 0.3 * np.cos(18.0)])
    b, c, a = get_scenario("paper-b"), get_scenario("paper-c"), get_scenario("paper-a")
    assert (b.kp, b.kd, b.ki, b.duration, b.torque_limit) == (70.0, 10.0, 5.0, 10.0, 18.0)
    assert (c.kp, c.kd, c.space) == (50.0, 10.0, "joint")
    assert a.gain_sets["A1"] == (400.0, 20.0, 20.0) and a.gain_sets["A2"] == (200.0, 60.0, 30.0)
    assert set(scenario_names()) >= {"paper-a", "paper-b", "paper-c", "ur5-task", "panda-task"}


def test_scenario_and_controller_errors():
    with pytest.raises(ControlError, match="unknown scenario 'nosuch'"):
        get_scenario("nosuch")
    with pytest.raises(TypeError):
        get_scenario("paper-b", nosuch=1)
    panda = load_robot("panda")
    with pytest.raises(ControlError, match="identity Jacobian"):
        make_controller("pid", "panda-task", robot=panda, x0=np.zeros(3))
    with pytest.raises(ControlError, match="unknown controller"):
        make_controller("lqr", "paper-b", robot=load_robot("planar2"))
    with pytest.raises(ControlError, match="no gain set 'B7'"):
        make_controller("pid", "paper-a", robot=load_robot("planar2"), gains="B7")
    with pytest.raises(ControlError, match="cannot reach"):
        inverse_kinematics(load_robot("planar2"), [2.0, 0.0], [0.1, 0.1])


@pytest.mark.parametrize("name", ["planar2", "ur5"])
def test_slotine_li_regressor_reproduces_the_true_dynamics(name):
    robot = load_robot(name)
    ctrl = SlotineLiAdaptive(robot, paper_c_reference, lam=5.0, kd=1.0, dt=1e-3, space="joint", theta0="true")
    rng = np.random.default_rng(0)
    for _ in range(3):
        q, qd, qr_d, qr_dd = rng.uniform(-1, 1, (4, robot.n))
        Y = ctrl.regressor(q, qd, qr_d, qr_dd)
        ref = (robot.mass_matrix(q) @ qr_dd + robot.coriolis_matrix(q, qd) @ qr_d + robot.gravity(q)
               + robot.damping * qr_d)
        assert np.linalg.norm(Y @ ctrl.theta - ref) <= ID_TOL * np.linalg.norm(ref)


def test_model_based_baselines_track_with_the_true_model():
    ctc = run_scenario("ur5-task", "ctc", duration=2.0, payload=None).summary
    assert not ctc["diverged"] and ctc["tracking_rmse_total_after_warmup"] < 1e-3
    sl = run_scenario("paper-c", "adaptive").summary
    assert not sl["diverged"] and sl["tracking_rmse_total_after_warmup"] < 0.01


def test_noisy_seeds_of_paper_b_do_not_diverge():
    out = seed_sweep("paper-b", "mfctc", NOISY_SEEDS, noise=NOISY)
    assert out["n_diverged"] == 0
    assert out["worst_rmse_after_warmup"] < NOISY_RMSE_MAX


def test_paper_b_with_fifty_percent_payload_mid_run():
    s = run_scenario("paper-b", "mfctc", payload=(5.0, 0.5)).summary
    assert not s["diverged"] and s["payload"] == [5.0, 0.5]
    assert s["tracking_rmse_total_after_warmup"] < PAYLOAD_RMSE_MAX


@pytest.mark.parametrize("name", ["ur5-task", "panda-task"])
def test_redundant_arms_with_payload_change(name):
    run = run_scenario(name, "mfctc", duration=3.0, payload=(1.5, 1.0))
    s = run.summary
    assert not s["diverged"]
    assert s["tracking_rmse_total_after_warmup"] < TASK3D_RMSE_MAX
    assert run.plant.ground_truth.payload_added


def test_collect_closed_loop_dataset(tmp_path):
    ds, s = collect("planar2", "mfctc", scenario="paper-b", duration=1.0, noise_q=1e-5, noise_qd=1e-3, seed=3)
    assert ds.N == 1000 and s.samples == 1000 and s.scenario["scenario"] == "paper-b"
    assert ds.x_des is not None and ds.x_des.shape == (1000, 2)
    for col in ("true_J_err", "rls_updated", "true_qdd_1", "true_x_1", "tau_model_2"):
        assert col in ds.columns
    assert not np.array_equal(ds.qdd, ds.true("qdd"))  # qdd is differentiated from measured qd
    assert "Butterworth" in ds.meta["qdd"] and ds.meta["controller"] == "mfctc"
    for key in ("tracking_rmse", "tracking_rmse_after_warmup", "tracking_max_error", "tau_rms",
                "controller_seconds_per_step", "seconds_per_step", "rls_update_fraction"):
        assert key in s.to_dict()
    path = ds.write(tmp_path / "b.parquet")
    assert mfid.io.read_dataset(path).meta["scenario"] == "paper-b"
    ds, s = collect("planar2", "ctc", scenario="paper-c", duration=0.5)
    assert ds.q_des is not None and s.units == "rad"


def test_collect_closed_loop_bad_input():
    with pytest.raises(mfid.MfidError, match="is for robot planar2, not ur5"):
        collect("ur5", "mfctc", scenario="paper-b", duration=0.5)
    with pytest.raises(mfid.MfidError, match="unknown scenario"):
        collect("planar2", "mfctc", scenario="nosuch", duration=0.5)
    with pytest.raises(mfid.MfidError, match="needs a closed-loop controller"):
        collect("planar2", "excite", scenario="paper-b", duration=0.5)
    with pytest.raises(mfid.MfidError, match="no default scenario"):
        collect("z1", "mfctc", duration=0.5)
