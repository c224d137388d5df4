"""The excite-task family: the multi-sine reference's derivatives, the workspace check, the posture
schedule, and the metadata of a collected MF-CTC excite-task log."""

from __future__ import annotations

import numpy as np
import pytest

from mfid.control.excite_task import MultiSine
from mfid.errors import ControlError
from mfid.robots import load_robot
from mfid.simulation import collect, run_scenario
from mfid.simulation.excite import check_reference, excite_task_scenario, resolve_scenario

FD_TOL = 1e-6  # relative, central differences with h = 1e-5 s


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


@pytest.mark.parametrize("name", ["planar2", "panda"])
def test_excite_task_scenario_stays_inside_limits(name):
    rob = load_robot(name)
    sc = excite_task_scenario(rob, duration=10.0)
    assert sc.check["ok"] and sc.payload is None and sc.disturbance is None
    assert np.all(np.array(sc.check["q_min"]) >= rob.lower) and np.all(np.array(sc.check["q_max"]) <= rob.upper)
    assert (sc.posture is not None) == (rob.n > rob.m)
    d = sc.describe()
    assert d["reference"]["kind"] == "multisine" and d["name"] == f"{name}-excite-task"


def test_unreachable_reference_is_refused():
    rob = load_robot("planar2")
    far = MultiSine.random(rob.end_effector(np.array([0.0, 0.3])), 0.5, rng=0)
    assert not check_reference(rob, far, [0.0, 0.3], 10.0)["ok"]
    with pytest.raises(ControlError, match="no reference radius"):
        excite_task_scenario(rob, q0=(0.0, 0.05), radius=0.9, shrink_tries=1)
    with pytest.raises(ControlError, match="is a family"):
        resolve_scenario("excite-task")


def test_posture_schedule_sets_the_null_space_target():
    sc = excite_task_scenario(load_robot("ur5"), duration=0.3)
    run = run_scenario(sc, "mfctc", jacobian_error=False)
    assert np.allclose(run.controller.q_null, sc.posture(run.log["t"][-1])[0])
    assert run.summary["scenario_description"]["posture_excitation"] is True


def test_collect_excite_task_metadata():
    ds, summary = collect("planar2", "mfctc", scenario="excite-task", duration=1.0)
    meta = ds.meta
    assert meta["closed_loop"] is True and meta["controller"] == "mfctc"
    desc = meta["scenario_description"]
    assert desc["payload_changes"] == [] and desc["disturbance"] is None and desc["reference"]["kind"] == "multisine"
    assert summary.scenario["tracking_rmse_total"] < 0.01
    _, s2 = collect("ur5", "mfctc", scenario="ur5-task", duration=0.1)
    assert s2.scenario["scenario_description"]["payload_changes"] == [{"t": 5.0, "mass": 1.0}]
