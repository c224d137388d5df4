"""The excite-task family: the multi-sine's derivatives, the joint-path task reference (its derivatives and
its bounds from the joint and velocity limits), the path check, the estimator settings the scenario hands
the controllers, the posture schedule, and the metadata of a collected MF-CTC excite-task log."""

from __future__ import annotations

import numpy as np
import pytest

from mfid.control.excite_task import MFCTC_OPTIONS, PID_OPTIONS, MultiSine
from mfid.errors import ControlError
from mfid.robots import load_robot
from mfid.simulation import collect, run_scenario
from mfid.simulation.excite import JointPathReference, check_joint_path, excite_task_scenario, joint_radii, \
    resolve_scenario

FD_TOL = 1e-6  # relative, central differences with h = 1e-5 s
TAB_TOL = 1e-12  # the tabulated reference equals the direct evaluation on the grid


def test_multisine_derivatives_rest_start_and_bound():
    ref = MultiSine.random([0.1, -0.5, 0.3], 0.2, harmonics=4, f_base=0.2, ramp=0.7, rng=3)
    t, h = np.linspace(0.05, 12.0, 97), 1e-5
    y, v, a = ref(t)
    yp, vp, _ = ref(t + h)
    ym, vm, _ = ref(t - h)
    assert np.allclose(v, (yp - ym) / (2 * h), rtol=FD_TOL, atol=FD_TOL)
    assert np.allclose(a, (vp - vm) / (2 * h), rtol=FD_TOL, atol=1e-5)
    y0, v0, a0 = ref(0.0)
    assert np.allclose(y0, [0.1, -0.5, 0.3]) and np.allclose(v0, 0) and np.allclose(a0, 0)
    assert np.all(np.abs(y - np.array([0.1, -0.5, 0.3])) <= 0.2 + 1e-12)
    assert ref.scaled(0.5).radius == pytest.approx(0.1)
    assert np.all(np.abs(v[t > 0.7]) <= ref.rate_bounds + 1e-12)


@pytest.mark.parametrize("name", ["planar2", "ur5"])
def test_joint_path_reference_is_the_end_effector_path(name):
    rob = load_robot(name)
    sc = excite_task_scenario(rob, duration=10.0, seed=1)
    ref = sc.reference
    t, h = np.linspace(0.3, 9.5, 23), 1e-5
    x, xd, xdd = ref(t)
    assert np.allclose(x, rob.end_effector(ref.joints(t)[0]), atol=1e-12)
    xp, xdp, _ = ref(t + h)
    xm, xdm, _ = ref(t - h)
    assert np.allclose(xd, (xp - xm) / (2 * h), rtol=FD_TOL, atol=FD_TOL)
    assert np.allclose(xdd, (xdp - xdm) / (2 * h), rtol=FD_TOL, atol=1e-5)
    x0, xd0, _ = ref(0.0)
    assert np.allclose(x0, rob.end_effector(np.array(sc.q0))) and np.allclose(xd0, 0)


def test_joint_radii_respect_the_limits_and_the_velocity_cap():
    rob = load_robot("panda")
    q0 = np.array(excite_task_scenario(rob, duration=1.0).q0)
    r = joint_radii(rob, q0, 1.2, 1.0, harmonics=5, f_base=0.1, margin=0.05)
    span = rob.upper - rob.lower
    assert np.all(q0 - r >= rob.lower + 0.05 * span - 1e-12) and np.all(q0 + r <= rob.upper - 0.05 * span + 1e-12)
    ms = MultiSine.random(q0, r, f_base=0.1, rng=0)
    assert np.all(ms.rate_bounds <= 1.0 + 1e-12) and np.all(r <= 1.2)
    with pytest.raises(ControlError, match="outside its limits"):
        joint_radii(rob, np.where(np.arange(rob.n) == 3, 0.0, q0), 1.0, 1.0, harmonics=5, f_base=0.1)


@pytest.mark.parametrize("name", ["planar2", "panda"])
def test_excite_task_scenario_stays_inside_limits(name):
    rob = load_robot(name)
    sc = excite_task_scenario(rob, duration=10.0)
    assert sc.check["ok"] and sc.payload is None and sc.disturbance is None
    assert np.all(np.array(sc.check["q_min"]) >= rob.lower) and np.all(np.array(sc.check["q_max"]) <= rob.upper)
    assert (sc.posture is not None) == (rob.n > rob.m)
    d = sc.describe()
    assert d["reference"]["kind"] == "joint-path" and d["name"] == f"{name}-excite-task"
    assert sc.pid == PID_OPTIONS and sc.mfctc == MFCTC_OPTIONS


def test_singular_path_is_shrunk_or_refused():
    rob = load_robot("planar2")
    through_zero = MultiSine.random([0.0, 0.3], [0.5, 0.6], rng=0)  # the elbow crosses q2 = 0 (singular)
    report = check_joint_path(rob, through_zero, 10.0)
    assert not report["ok"] and "singularity" in report["reason"]
    with pytest.raises(ControlError, match="no joint path"):
        excite_task_scenario(rob, q0=(0.0, 0.05), radius=1.0, shrink_tries=1)
    with pytest.raises(ControlError, match="is a family"):
        resolve_scenario("excite-task")


def test_controllers_get_the_noisy_estimator_settings_and_the_tabulated_reference():
    sc = excite_task_scenario(load_robot("ur5"), duration=0.3)
    run = run_scenario(sc, "mfctc", jacobian_error=False)
    est = run.controller.estimator
    assert (est.lag, est.window, est.mu) == (10, 64, 1e-7)
    assert run.controller.regression_cutoff_hz == MFCTC_OPTIONS["regression_cutoff_hz"]
    assert np.allclose(run.controller.q_null, sc.posture(run.log["t"][-1])[0], atol=TAB_TOL)
    assert np.allclose(run.log["target"], sc.reference(run.log["t"])[0], atol=TAB_TOL)
    assert run.summary["scenario_description"]["posture_excitation"] is True


def test_collect_excite_task_metadata():
    ds, summary = collect("planar2", "mfctc", scenario="excite-task", duration=1.0)
    meta = ds.meta
    assert meta["closed_loop"] is True and meta["controller"] == "mfctc"
    desc = meta["scenario_description"]
    assert desc["payload_changes"] == [] and desc["disturbance"] is None and desc["reference"]["kind"] == "joint-path"
    assert summary.scenario["tracking_rmse_total"] < 0.01
    _, s2 = collect("ur5", "mfctc", scenario="ur5-task", duration=0.1)
    assert s2.scenario["scenario_description"]["payload_changes"] == [{"t": 5.0, "mass": 1.0}]


def test_multisine_round_trips_through_its_description():
    ref = MultiSine.random([0.1, -0.5], [0.2, 0.3], harmonics=3, f_base=0.2, ramp=0.5, rng=4)
    again = MultiSine.from_dict(ref.to_dict())
    t = np.linspace(0.0, 6.0, 31)
    assert all(np.allclose(a, b, atol=TAB_TOL) for a, b in zip(ref(t), again(t)))
    with pytest.raises(ControlError, match="not a multi-sine description"):
        MultiSine.from_dict({"kind": "joint-path"})


def test_closed_loop_replay_rebuilds_the_logged_excite_task_reference():
    """The IV / DIDIM replay of an excite-task log runs the log's own joint path (here a variant with another
    centre, which the family would not rebuild from its name, duration and seed alone)."""
    from mfid.identification.closed_loop import ExperimentReplay
    from mfid.regressors import PhysicalRegressor, base_parameters

    rob = load_robot("planar2")
    base = excite_task_scenario(rob, duration=0.5, seed=3)
    joints = MultiSine.random([-0.7, 1.2], [0.3, 0.2], rng=5)
    sc = base.replace(reference=JointPathReference(rob, joints), q0=(-0.7, 1.2))
    ds, _ = collect("planar2", "mfctc", scenario=sc, duration=0.5, seed=3)
    reg = PhysicalRegressor(rob)
    replay = ExperimentReplay(ds, rob, reg, base_parameters(reg), {})
    rebuilt = replay.scenario()
    assert rebuilt.q0 == (-0.7, 1.2)
    assert np.allclose(rebuilt.reference(ds.t)[0], ds.x_des, atol=TAB_TOL)
