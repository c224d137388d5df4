"""Transmissions and drives: motor-side friction and rotor inertia through qm = N q, tau = N^T tau_motor,
drive gains from currents, the plant with a transmission (both engines), export, and bad input."""

import json
import re

import numpy as np
import pytest

import mfid
from mfid.errors import DatasetError, MfidError, RobotError
from mfid.identification.drives import dataset_currents
from mfid.plant import Plant
from mfid.regressors import PhysicalRegressor, base_parameters
from mfid.robots.transmission import Transmission, load_transmission, urdf_transmission
from mfid.simulation.drives import currents_from_torques, simulate_drive_log

IDENTITY_TOL = 1e-10  # relative: regressor x truth vs the plant's inverse dynamics (rounding of ~100 N m sums)
ENGINE_TOL = 1e-12  # plant engines: the same arithmetic, Pinocchio's vs the compiled kernel's recursions
RECOVERY_TOL = 1e-6  # noise-free recovery (the figure); measured 1e-12 .. 1e-10
GAIN_OFFSETS = np.array([1.0, 1.2, 0.8, 1.1, 0.9, 1.15])  # true / nominal drive gains (motor 1 fixed)
FRICTION = "viscous,coulomb,armature"


@pytest.fixture(scope="module")
def ur5():
    return mfid.load_robot("ur5")


def coupled_wrist(**changes) -> Transmission:
    """UR5 drives: gear ratios 100/80/60, motor 6 moves joints 5 and 6 (qm_6 = 60 (q_5 + q_6))."""
    N = np.diag([100.0, 100, 100, 80, 80, 60])
    N[5, 4] = 60.0
    spec = dict(drive_gains=[0.1, 0.1, 0.1, 0.08, 0.08, 0.06], rotor_inertia=[3e-5] * 3 + [1e-5] * 3,
                viscous=[2e-4] * 6, coulomb=[5e-3] * 6, coulomb_width=2.0)
    spec.update(changes)
    return Transmission(N, **spec)


@pytest.fixture(scope="module")
def log(ur5):
    return simulate_drive_log(ur5, coupled_wrist(), duration=1.6, dt=4e-3, seed=3, engine="pinocchio")


def _rel(a, b):
    return float(np.max(np.abs(np.asarray(a) - b)) / np.max(np.abs(b)))


def test_regressor_times_truth_is_the_plant_inverse_dynamics(ur5):
    tr = coupled_wrist()
    reg = PhysicalRegressor(ur5, friction="viscous,coulomb,offset", armature=True, transmission=tr)
    q, qd, qdd = ur5.random_states(40, np.random.default_rng(0))
    plant = Plant(ur5, transmission=tr, engine="pinocchio")
    truth = plant.ground_truth.inverse_dynamics(q, qd, qdd)
    assert _rel(reg.regressor(q, qd, qdd) @ reg.true_parameters(), truth) < IDENTITY_TOL
    # motor 6's friction and rotor inertia act in joint 5's row (the coupling), N^T e_6 = 60 (e_5 + e_6)
    Y = reg.regressor(q[0], qd[0], qdd[0])
    for block in ("viscous", "coulomb", "armature"):
        column = Y[:, reg.blocks[block].start + 5]
        assert column[4] != 0 and column[4] == column[5]
    # rotor inertia in the mass matrix: N^T diag(I_a) N, off-diagonal (5, 6) = 60^2 I_a6
    assert tr.reflected_inertia()[4, 5] == pytest.approx(3600 * 1e-5)


def test_plant_accelerations_are_exact_and_engines_agree(ur5):
    tr = coupled_wrist()
    runs = {}
    for engine in ("pinocchio", "compiled"):
        plant = Plant(ur5, dt=2e-3, transmission=tr, torque_limit=None, engine=engine, substeps=2)
        gt = plant.ground_truth
        states = []
        for k in range(60):
            q, qd = gt.q.copy(), gt.qd.copy()
            plant.step(10 * np.sin(0.1 * k + np.arange(6)))
            assert _rel(gt.inverse_dynamics(q, qd, gt.qdd), gt.tau_applied) < IDENTITY_TOL
            states.append(np.concatenate([gt.q, gt.qd]))
        runs[plant.engine] = np.array(states)
    assert set(runs) == {"pinocchio", "compiled"}
    assert _rel(runs["compiled"], runs["pinocchio"]) < ENGINE_TOL


def test_stiff_motor_friction_is_refused(ur5):
    with pytest.raises(MfidError, match="motor friction through the transmission is stiff.*substeps >= "):
        Plant(ur5, dt=1e-2, transmission=coupled_wrist(coulomb_width=0.02))


def _base_error(model, tr, robot, friction=FRICTION):
    reg = PhysicalRegressor(robot, friction="viscous,coulomb", armature=True, transmission=tr)
    base = base_parameters(reg)
    truth = base.to_base(reg.true_parameters())
    return np.max(np.abs(base.to_base(model.parameters) - truth) / np.maximum(np.abs(truth), 1e-3 * np.abs(truth).max()))


def test_coupled_wrist_noise_free_recovery(ur5, log):
    tr = coupled_wrist()
    model = mfid.identify(log, method="ols", robot=ur5, transmission=tr, friction=FRICTION)
    assert type(model).__name__ == "TransmissionPhysicalModel"
    assert _base_error(model, tr, ur5) < RECOVERY_TOL
    assert max(model.info["training_rmse"]) < RECOVERY_TOL
    assert model.info["transmission"]["coupled"] and model.info["transmission"]["friction_side"] == "motor"
    q, _, _ = ur5.random_states(5, np.random.default_rng(2))
    M_true = ur5.mass_matrix(q) + tr.reflected_inertia()
    assert _rel(model.mass_matrix(q), M_true) < RECOVERY_TOL
    # the joint-side model cannot express the coupling: joint 5 keeps a residual orders of magnitude larger
    joint_side = mfid.identify(log, method="ols", robot=ur5, friction=FRICTION)
    assert joint_side.info["training_rmse"][4] > 1e4 * max(model.info["training_rmse"])


def test_drive_gains_from_currents(ur5, log):
    nominal = coupled_wrist()
    true_gains = nominal.drive_gains * GAIN_OFFSETS
    # the drive logs i = diag(K_true)^-1 N^-T tau of the same motion
    ds = log.with_columns(current=currents_from_torques(nominal, log.tau, true_gains), tau=None)
    assert not ds.has("tau") and dataset_currents(ds).shape == (ds.N, 6)
    model = mfid.identify(ds, method="ols", robot=ur5, transmission=nominal, friction=FRICTION)
    gains = model.info["drive_gains"]
    assert gains["fixed_motor"] == 1 and "held at its nominal" in gains["scale"]
    assert np.max(np.abs(np.array(gains["values"]) / true_gains - 1)) < RECOVERY_TOL
    assert _base_error(model, nominal, ur5) < RECOVERY_TOL
    # fixing another motor's (correct) gain gives the same answer
    fixed6 = mfid.identify(ds, method="ols", robot=ur5, transmission=nominal.replace(drive_gains=true_gains),
                           friction=FRICTION, fixed_gain=6)
    assert np.max(np.abs(fixed6.drive_gains / true_gains - 1)) < RECOVERY_TOL


def test_gain_and_current_errors(ur5, log):
    tr = coupled_wrist()
    with pytest.raises(DatasetError, match="estimating drive gains needs motor currents"):
        mfid.identify(log, method="ols", robot=ur5, transmission=tr, estimate_gains=True)
    currents = log.with_columns(current=currents_from_torques(tr, log.tau, tr.drive_gains), tau=None)
    with pytest.raises(DatasetError, match="motor currents .* no transmission was given"):
        mfid.identify(currents, method="ols", robot=ur5)
    with pytest.raises(DatasetError, match="currents need drive gains"):
        mfid.identify(currents, method="ols", robot=ur5, transmission=tr.replace(drive_gains=None))
    with pytest.raises(RobotError, match="fixed_gain = 7"):
        mfid.identify(currents, method="ols", robot=ur5, transmission=tr, fixed_gain=7)
    with pytest.raises(RobotError, match="estimate_gains = 'yes'"):
        mfid.identify(currents, method="ols", robot=ur5, transmission=tr, estimate_gains="yes")


@pytest.mark.parametrize("spec, match", [
    ({"motor_from_joint": np.eye(3)[:2]}, r"shape \(2, 3\), expected a square"),
    ({"motor_from_joint": [[1, 2], [2, 4]]}, "singular"),
    ({"gear_ratios": [100, 0]}, r"gear_ratios\[2\] = 0; expected values > 0"),
    ({"gear_ratios": [100, 50], "drive_gains": [0.1, -1]}, r"drive_gains\[2\] = -1"),
    ({"gear_ratios": [100, 50], "rotor_inertia": [1e-5, -1e-5]}, r"rotor_inertia\[2\].*>= 0"),
    ({"gear_ratios": [100, 50], "coupling": [[1, 0]]}, r"coupling has shape \(1, 2\)"),
    ({"gear_ratios": [100, 50], "ratio": 3}, r"unknown key\(s\) \['ratio'\]"),
    ({"drive_gains": [1, 1]}, "no motor_from_joint and no gear_ratios"),
])
def test_bad_transmission_descriptions(spec, match):
    with pytest.raises(RobotError, match=match):
        load_transmission(spec)


def test_transmission_files_and_robot_checks(ur5, tmp_path):
    tr = coupled_wrist()
    path = tmp_path / "drives.json"
    path.write_text(json.dumps(tr.to_dict()))
    back = load_transmission(path, ur5)
    assert np.array_equal(back.motor_from_joint, tr.motor_from_joint) and np.array_equal(back.drive_gains, tr.drive_gains)
    coupled = load_transmission({"gear_ratios": [100, 100, 100, 80, 80, 60],
                                 "coupling": np.eye(6) + np.eye(6, k=-1) * (np.arange(6) == 4)[None, :]})
    assert np.array_equal(coupled.motor_from_joint, tr.motor_from_joint)
    with pytest.raises(RobotError, match=r"6 x 6 .* robot planar2 with n = 2"):
        load_transmission(path, mfid.load_robot("planar2"))
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(RobotError, match="not a readable JSON transmission"):
        load_transmission(tmp_path / "bad.json")
    with pytest.raises(RobotError, match="does not exist"):
        load_transmission(tmp_path / "missing.json")


def test_urdf_transmissions(tmp_path):
    z1 = mfid.load_robot("z1")  # six SimpleTransmissions (reduction 1); the locked gripper's is skipped
    tr = load_transmission("urdf", z1)
    assert np.array_equal(tr.motor_from_joint, np.eye(6)) and tr.motors[0] == "Actuator1"
    urdf = tmp_path / "diff.urdf"
    joints = "".join(
        f'<joint name="j{i}" type="revolute"><parent link="l{i - 1}"/><child link="l{i}"/><axis xyz="0 0 1"/>'
        f'<limit lower="-3" upper="3" effort="10" velocity="3"/></joint>' for i in (1, 2, 3))
    links = "".join(f'<link name="l{i}"><inertial><mass value="1"/><inertia ixx="0.1" iyy="0.1" izz="0.1" '
                    'ixy="0" ixz="0" iyz="0"/></inertial></link>' for i in range(4))
    trans = ('<transmission name="t1"><type>transmission_interface/SimpleTransmission</type><joint name="j1"/>'
             '<actuator name="m1"><mechanicalReduction>50</mechanicalReduction></actuator></transmission>'
             '<transmission name="wrist"><type>transmission_interface/DifferentialTransmission</type>'
             '<joint name="j2"/><joint name="j3"/><actuator name="m2"><mechanicalReduction>20</mechanicalReduction>'
             '</actuator><actuator name="m3"><mechanicalReduction>30</mechanicalReduction></actuator></transmission>')
    urdf.write_text(f'<robot name="diff">{links}{joints}{trans}</robot>')
    tr = urdf_transmission(urdf, ["j1", "j2", "j3"])
    assert np.array_equal(tr.motor_from_joint, [[50, 0, 0], [0, 20, 20], [0, 30, -30]])
    assert tr.is_coupled and tr.motors == ("m1", "m2", "m3")
    urdf.write_text(urdf.read_text().replace("DifferentialTransmission", "FourBarLinkageTransmission"))
    with pytest.raises(RobotError, match="type 'FourBarLinkageTransmission'; supported"):
        urdf_transmission(urdf, ["j1", "j2", "j3"])


def test_mjcf_motor_tendons_carry_the_coupled_rotor_inertia(ur5, log, tmp_path):
    mujoco = pytest.importorskip("mujoco")
    from mfid.export import export_model

    tr = coupled_wrist()
    model = mfid.identify(log, method="ols", robot=ur5, transmission=tr, friction=FRICTION)
    model.drive_gains = tr.drive_gains
    m = mujoco.MjModel.from_xml_path(str(export_model(model, tmp_path / "ur5.xml", "mjcf")))
    d = mujoco.MjData(m)
    m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONSTRAINT  # frictionloss is a constraint in MuJoCo
    q, qd, qdd = ur5.random_states(5, np.random.default_rng(5))
    f = model.friction
    coulomb = tr.joint_torque(f["fc"] * np.tanh(tr.motor_velocity(qd) / tr.coulomb_width))
    for k in range(5):
        d.qpos[:], d.qvel[:], d.qacc[:] = q[k], qd[k], qdd[k]
        mujoco.mj_inverse(m, d)
        M = np.zeros((6, 6))
        mujoco.mj_fullM(m, d, M)
        assert _rel(M, model.mass_matrix(q[k])) < IDENTITY_TOL
        expected = model.inverse_dynamics(q[k], qd[k], qdd[k]) - coulomb[k] - tr.joint_torque(f["offset"])
        assert _rel(d.qfrc_inverse, expected) < IDENTITY_TOL
    d.ctrl[:] = np.arange(1.0, 7.0)  # currents [A] -> joint torques N^T K i
    mujoco.mj_forward(m, d)
    assert _rel(d.qfrc_actuator, tr.joint_torque(tr.drive_gains * d.ctrl)) < IDENTITY_TOL


def test_model_file_round_trip_and_old_readers_refuse(ur5, log, tmp_path):
    from mfid.models.driven import TransmissionPhysicalModel

    model = mfid.identify(log, method="ols", robot=ur5, transmission=coupled_wrist(), friction=FRICTION)
    path = model.save(tmp_path / "m.json")
    d = json.loads(path.read_text())
    assert d["friction_side"] == "motor" and "motor_armature[6]" in d["parameter_names"]
    back = TransmissionPhysicalModel.from_dict(d)
    q, qd, qdd = ur5.random_states(4, np.random.default_rng(7))
    assert np.array_equal(back.inverse_dynamics(q, qd, qdd), model.inverse_dynamics(q, qd, qdd))
    # load_model reads it back as a transmission model (motor friction never read as joint friction)
    loaded = mfid.load_model(path)
    assert isinstance(loaded, TransmissionPhysicalModel)
    assert np.array_equal(loaded.inverse_dynamics(q, qd, qdd), model.inverse_dynamics(q, qd, qdd))
    # a joint-side reader's view: without friction_side, the motor_ names are refused
    d.pop("friction_side")
    with pytest.raises(mfid.errors.ModelError, match="motor_fv"):
        mfid.models.model_from_dict(d)


@pytest.mark.parametrize("case, extra, match", [
    ("singular", ["--transmission", "tr.json"], "motor_from_joint is singular"),
    ("shape", ["--transmission", "tr.json"], r"a 2 x 2 motor_from_joint matrix for robot ur5"),
    ("no transmission", [], "no torque columns .* --transmission FILE"),
    ("fixed gain", ["--transmission", "tr.json", "--fixed-gain", "9"], "fixed_gain = 9"),
    ("kinematics-free", ["--method", "rls"], "no torque columns tau_1..tau_n"),
])
def test_cli_bad_drive_inputs_exit_2_with_one_line(case, extra, match, log, tmp_path, capsys, monkeypatch):
    from mfid.cli import main

    tr = coupled_wrist()
    currents = log.slice(0, 60).with_columns(current=currents_from_torques(tr, log.tau[:60], tr.drive_gains), tau=None)
    currents.write(tmp_path / "currents.csv")
    spec = {"singular": dict(tr.to_dict(), motor_from_joint=np.ones((6, 6)).tolist()),
            "shape": {"gear_ratios": [100, 100], "drive_gains": [0.1, 0.1]}}.get(case, tr.to_dict())
    (tmp_path / "tr.json").write_text(json.dumps(spec))
    monkeypatch.chdir(tmp_path)
    robot = [] if case == "kinematics-free" else ["--robot", "ur5", "--method", "ols"]
    assert main(["identify", "currents.csv", "--out", "m.json", *robot, *extra]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and re.search(match, err[0]), err


@pytest.mark.parametrize("fmt, suffix", [("urdf", ".urdf"), ("c", ".h"), ("json", ".json")])
def test_joint_side_exports_refuse_a_motor_side_model(fmt, suffix, ur5, log, tmp_path):
    """URDF, C and JSON carry joint-side friction only: a transmission model is refused (even with force),
    nothing is written; MJCF (tendons) takes it."""
    from mfid.export import export_model

    model = mfid.identify(log, method="ols", robot=ur5, transmission=coupled_wrist(), friction=FRICTION)
    with pytest.raises(mfid.errors.ModelError, match="motor side.*--format mjcf"):
        export_model(model, tmp_path / f"m{suffix}", fmt, force=True)
    assert not list(tmp_path.iterdir())


def test_validate_a_motor_side_model_against_the_robot_with_and_without_its_transmission(ur5, log):
    """With the true transmission, M (rotor inertia included) and the base parameters match to rounding on
    noise-free data; without it, M is compared on its rigid-body part and the base-parameter error is left out
    (they would compare the rotor inertia and motor friction with a robot that has none), each with a note."""
    tr = coupled_wrist()
    model = mfid.identify(log, method="ols", robot=ur5, transmission=tr, friction=FRICTION)
    held = simulate_drive_log(ur5, tr, duration=0.8, dt=4e-3, seed=4, engine="pinocchio")
    full = mfid.validate(model, held, ur5, transmission=tr)
    assert full["ground_truth"]["M_error"] < RECOVERY_TOL and full["ground_truth"].get("note") is None
    assert full["physical"]["base_parameter_error"] < RECOVERY_TOL
    rigid = mfid.validate(model, held, ur5)
    assert rigid["ground_truth"]["M_error"] < RECOVERY_TOL and "rigid-body part" in rigid["ground_truth"]["note"]
    assert rigid["physical"].get("base_parameter_error") is None and "rotor inertia" in rigid["physical"]["nees_note"]
    assert mfid.validate(model, held, ur5, transmission="urdf")["ground_truth"]["M_error"] > 1e-2  # URDF: no rotor inertia
