"""Payload identification and the multi-run agreement check: identities against Pinocchio, exact recovery
from noise-free data, errors within the reported standard errors, runs that disagree named, no false alarm."""

import numpy as np
import pinocchio as pin
import pytest

import mfid
from mfid.identification import METHODS, identify
from mfid.identification.payload import (
    PayloadRegressor,
    identify_payload,
    payload_transform,
    robot_with_payload,
)
from mfid.identification.run_agreement import check_run_agreement
from mfid.io import Dataset
from mfid.export import export_model
from mfid.models import DynamicsInformedModel, PhysicalModel, load_model
from mfid.regressors import DynamicsInformedRegressor, PhysicalRegressor
from mfid.regressors.dynamics_informed import NormalEquations
from mfid.robots import load_robot

IDENTITY_TOL = 1e-10  # regressor x parameters vs Pinocchio (relative)
RECOVERY_TOL = 1e-6  # payload parameters from noise-free data (absolute, kg / kg m / kg m^2)
Z_MAX = 5.0  # |error| / reported standard error on one noisy log
FRAME = "tool0"


@pytest.fixture(scope="module")
def ur5():
    return load_robot("ur5")


@pytest.fixture(scope="module")
def payload():
    """A 2 kg body off the frame's origin with a full (non-diagonal) inertia, in the tool0 frame."""
    inertia = np.array([[0.012, 0.001, 0.0], [0.001, 0.02, 0.002], [0.0, 0.002, 0.015]])
    return np.asarray(pin.Inertia(2.0, np.array([0.01, 0.02, 0.05]), inertia).toDynamicParameters()).ravel()


def _log(robots, base, N, seed, noise=0.0, labels=None):
    """Random states of ``base``'s limits; tau from each robot in turn (one run each, labelled)."""
    rng = np.random.default_rng(seed)
    parts = []
    for k, rob in enumerate(robots):
        q, qd, qdd = base.random_states(N, rng)
        tau = rob.inverse_dynamics(q, qd, qdd) + noise * rng.standard_normal((N, base.n))
        parts.append((q, qd, qdd, tau, np.full(N, (labels or [f"run{i + 1}" for i in range(len(robots))])[k])))
    q, qd, qdd, tau, lab = (np.concatenate(x) for x in zip(*parts))
    extra = {"trajectory": lab} if len(robots) > 1 else None
    return Dataset.from_arrays(q=q, qd=qd, qdd=qdd, tau=tau, t=np.arange(q.shape[0]) * 1e-3, extra=extra,
                               meta={"robot": base.name})


def test_transform_is_pinocchios_frame_change(payload):
    X = pin.SE3(pin.rpy.rpyToMatrix(0.3, -0.2, 0.5), np.array([0.02, -0.05, 0.1]))
    expected = X.act(pin.Inertia.FromDynamicParameters(payload)).toDynamicParameters()
    assert np.abs(payload_transform(X) @ payload - expected).max() < IDENTITY_TOL


def test_payload_regressor_times_parameters_is_the_extra_torque(ur5, payload):
    loaded = robot_with_payload(ur5, FRAME, payload)
    q, qd, qdd = ur5.random_states(20, np.random.default_rng(1))
    extra = loaded.inverse_dynamics(q, qd, qdd) - ur5.inverse_dynamics(q, qd, qdd)
    got = PayloadRegressor(ur5, FRAME).regressor(q, qd, qdd) @ payload
    assert np.abs(got - extra).max() < IDENTITY_TOL * np.abs(extra).max()


def test_noise_free_recovery_of_a_2kg_payload(ur5, payload):
    res = identify_payload(_log([robot_with_payload(ur5, FRAME, payload)], ur5, 200, seed=2), ur5, frame=FRAME)
    assert res.consistent and res.status == "optimal"
    assert np.abs(res.parameters - payload).max() < RECOVERY_TOL
    assert abs(res.mass - 2.0) < RECOVERY_TOL and np.abs(res.com - [0.01, 0.02, 0.05]).max() < RECOVERY_TOL
    assert res.plausible and "plausible" in res.plausibility["line"]
    # the model is the loaded robot: its torques are the truth's
    q, qd, qdd = ur5.random_states(10, np.random.default_rng(3))
    truth = robot_with_payload(ur5, FRAME, payload).inverse_dynamics(q, qd, qdd)
    assert np.abs(res.model.inverse_dynamics(q, qd, qdd) - truth).max() < 1e-6 * np.abs(truth).max()


def test_noisy_recovery_is_within_the_reported_standard_errors(ur5, payload):
    ds = _log([robot_with_payload(ur5, FRAME, payload)], ur5, 300, seed=4, noise=0.3)
    res = identify_payload(ds, ur5, frame=FRAME)
    z = (res.parameters - payload) / res.std
    assert np.abs(z).max() < Z_MAX, z
    assert abs(res.mass - 2.0) < Z_MAX * res.mass_std and res.mass_std < 0.05
    assert np.all(res.com_std > 0) and np.all(res.inertia_com_std > 0)
    assert np.all(np.linalg.eigvalsh(res.covariance) > 0)


def test_payload_on_an_identified_model_file(ur5, payload, tmp_path):
    reg = PhysicalRegressor(ur5, friction=())
    base = PhysicalModel(ur5, reg.true_parameters(), reg.parameter_names, robot_spec={"name": "ur5"},
                         consistent=True)
    path = base.save(tmp_path / "base.json")
    ds = _log([robot_with_payload(ur5, FRAME, payload)], ur5, 200, seed=5)
    model = identify(ds, "payload", frame=FRAME, base_model=str(path))
    assert isinstance(model, PhysicalModel) and model.info["method"] == "payload"
    got = np.asarray(model.info["payload"]["parameters"])
    assert np.abs(got - payload).max() < RECOVERY_TOL
    again = load_model(model.save(tmp_path / "loaded.json"))
    assert np.allclose(again.parameters, model.parameters)
    # export checks the arm without the payload against the URDF, and the payload by its own check: a 2 kg payload
    # on the 0.19 kg wrist link is not an implausible link (it was refused as 11.6x the URDF's mass)
    urdf = export_model(again, tmp_path / "loaded.urdf", "urdf")
    assert np.isclose(mfid.load_robot(str(urdf)).inertial_parameters()[50], model.parameters[50])  # payload included
    again.info["payload"]["plausibility"] = {"plausible": False, "flags": {"com_far": "planted"}}
    with pytest.raises(mfid.ModelError, match="payload is implausible .*planted"):
        export_model(again, tmp_path / "bad.urdf", "urdf")


def test_bad_payload_inputs_raise(ur5, tmp_path):
    ds = _log([ur5], ur5, 50, seed=6)
    with pytest.raises(mfid.RobotError, match="unknown payload frame 'gripper'"):
        identify_payload(ds, ur5, frame="gripper")
    with pytest.raises(mfid.RobotError, match="fixed to the base"):
        identify_payload(ds, ur5, frame="base_link")
    path = DynamicsInformedModel(DynamicsInformedRegressor(6), np.zeros(DynamicsInformedRegressor(6).p)).save(
        tmp_path / "kf.json")
    with pytest.raises(mfid.ModelError, match="kinematics"):
        identify_payload(ds, str(path), frame=FRAME)
    with pytest.raises(mfid.MfidError, match="--frame"):
        identify(ds, "payload", robot="ur5")
    with pytest.raises(mfid.ModelError, match="mass_range"):
        identify_payload(ds, ur5, frame=FRAME, mass_range=(3, 1))
    assert "payload" in METHODS and METHODS["payload"].needs_robot


def test_two_payload_log_is_refused_naming_the_runs(ur5, payload):
    loaded = robot_with_payload(ur5, FRAME, payload)
    ds = _log([ur5, loaded, ur5, loaded], ur5, 150, seed=8, noise=0.2, labels=["a", "b", "c", "d"])
    with pytest.raises(mfid.DatasetError, match=r"runs 'b', 'd' and runs 'a', 'c' do not fit one model"):
        identify_payload(ds, ur5, frame=FRAME)
    with pytest.warns(UserWarning, match="runs disagree"):
        res = identify_payload(ds, ur5, frame=FRAME, accept_run_disagreement=True)
    assert res.run_agreement["groups"] == [["a", "c"], ["b", "d"]]


def test_physical_fit_checks_the_runs(ur5, payload):
    loaded = robot_with_payload(ur5, FRAME, payload)
    with pytest.raises(mfid.DatasetError, match=r"runs 'run3', 'run4' and runs 'run1', 'run2' do not fit"):
        identify(_log([ur5, ur5, loaded, loaded], ur5, 150, seed=9, noise=0.2), "wls", robot="ur5", base_states=100)
    model = identify(_log([loaded] * 3, ur5, 150, seed=10, noise=0.2), "wls", robot="ur5", base_states=100)
    assert model.info["run_agreement"]["agree"]


def _synthetic_runs(shifts, N, seed, p=8, n=3):
    """Per-run per-joint normal equations of a random linear model tau = Y theta_r + noise (std 0.5, 1, 2)."""
    rng = np.random.default_rng(seed)
    theta = rng.normal(size=p)
    out = []
    for shift in shifts:
        eqs = []
        for j, s in enumerate((0.5, 1.0, 2.0)[:n]):
            Y = rng.normal(size=(N, p))
            tau = Y @ (theta + shift) + s * rng.standard_normal(N)
            eqs.append(NormalEquations(Y.T @ Y, Y.T @ tau, float(tau @ tau), N, 1))
        out.append(eqs)
    return out


def test_no_false_alarm_on_noise_and_groups_found():
    for seed in range(20):
        agreement = check_run_agreement(_synthetic_runs([0.0] * 5, 200, seed))
        assert agreement.agree, (seed, agreement.message())
    shift = np.zeros(8)
    shift[0] = 1.5
    agreement = check_run_agreement(_synthetic_runs([0, shift, 0, shift, 0], 200, 0), list("ABCDE"))
    assert [sorted(agreement.labels[i] for i in g) for g in agreement.groups] == [["A", "C", "E"], ["B", "D"]]
    assert agreement.disagreeing_runs == ["B", "D"]


def test_run_agreement_rejects_bad_input():
    with pytest.raises(mfid.ModelError, match="at least two runs"):
        check_run_agreement(_synthetic_runs([0.0], 50, 0))
    with pytest.raises(mfid.ModelError, match="alpha"):
        check_run_agreement(_synthetic_runs([0.0, 0.0], 50, 0), alpha=2.0)


def test_cli_payload_and_bounds_options(ur5, payload, tmp_path, capsys):
    from mfid.cli import main

    loaded = tmp_path / "loaded.csv"
    _log([robot_with_payload(ur5, FRAME, payload)], ur5, 150, seed=11).write(loaded)
    two = tmp_path / "two.csv"
    _log([ur5, robot_with_payload(ur5, FRAME, payload)], ur5, 120, seed=12, noise=0.2).write(two)
    out = tmp_path / "p.json"
    assert main(["identify", str(loaded), "--frame", FRAME, "--robot", "ur5", "--out", str(out), "--quiet"]) == 0
    assert "plausibility: plausible" in capsys.readouterr().out
    assert abs(load_model(out).info["payload"]["mass"] - 2.0) < RECOVERY_TOL
    cases = [  # (arguments, what the one-line error names)
        (["--frame", "gripper", "--robot", "ur5"], "unknown payload frame 'gripper'"),
        (["--frame", FRAME, "--base-model", str(tmp_path / "none.json")], "model file not found"),
        (["--method", "physical", "--robot", "ur5", "--mass-bounds", "50:60"], "exclude its URDF mass"),
        (["--method", "physical", "--robot", "ur5", "--mass-bounds", "1:2:3"], "--mass-bounds"),
        (["--frame", FRAME, "--robot", "ur5", "--mass-bounds", "1:3,1:3"], "one LO:HI pair"),
        (["--method", "rls", "--frame", FRAME], "--frame does not apply"),
        (["--method", "wls", "--robot", "ur5", "--prior-tolerance", "0.1"], "--prior-tolerance applies only"),
    ]
    for argv, message in cases:
        try:  # MfidError -> 2 from main; usage errors -> SystemExit(2) from argparse
            code = main(["identify", str(loaded), "--out", str(tmp_path / "x.json"), "--quiet", *argv])
        except SystemExit as exc:
            code = exc.code
        err = capsys.readouterr().err.strip()
        assert code == 2 and message in err and len(err.splitlines()) == 1, (argv, err)
    assert main(["identify", str(two), "--method", "wls", "--robot", "ur5", "--out", str(tmp_path / "w.json"),
                 "--quiet"]) == 2
    assert "run 'run2' and run 'run1' do not fit one model" in capsys.readouterr().err
