"""mfid.io.units_check (the one unit check): degrees, deg/s, milliseconds and torque scales are found with
and without time stamps; the pipelines and evaluate refuse them, inspect warns."""

import numpy as np
import pytest

from mfid.errors import DatasetError
from mfid.io import Dataset
from mfid.io.units_check import check_units, raise_on_unit_findings
from mfid.robots import load_robot

DT = 1e-3  # s
DEG = 180 / np.pi


def _log(amplitude=1.0, q_scale=1.0, qd_scale=1.0, t_scale=1.0, with_t=True, meta=None, tau_scale=1.0, N=4000):
    """Two joints in sinusoidal motion q = a sin(w t + phase) [rad], qd its exact derivative."""
    t = np.arange(N) * DT
    w = np.array([2.0, 3.0])
    q = amplitude * np.sin(np.outer(t, w) + [0.3, 1.1])
    qd = amplitude * w * np.cos(np.outer(t, w) + [0.3, 1.1])
    tau = tau_scale * np.column_stack([np.cos(t), np.sin(t)])
    return Dataset.from_arrays(q=q * q_scale, qd=qd * qd_scale, tau=tau, t=t * t_scale if with_t else None,
                               meta=meta)


def _columns(findings):
    return sorted(f.column for f in findings)


def test_si_log_has_no_findings():
    assert check_units(_log()) == []
    assert check_units(_log(with_t=False)) == []
    assert check_units(_log(), load_robot("planar2")) == []


def test_velocities_in_deg_per_s_with_t():
    found = check_units(_log(qd_scale=DEG))
    assert _columns(found) == ["qd_1", "qd_2"]
    assert "deg/s" in found[0].message


def test_small_positions_in_degrees_with_t():
    found = check_units(_log(amplitude=0.1, q_scale=DEG))  # 5.7 deg: no range test can see it
    assert _columns(found) == ["qd_1", "qd_2"] and "q looks like degrees" in found[0].message


def test_velocities_in_deg_per_s_without_t_use_metadata_dt():
    found = check_units(_log(qd_scale=DEG, with_t=False, meta={"dt": DT}))
    assert _columns(found) == ["qd_1", "qd_2"] and "deg/s" in found[0].message


def test_degrees_and_deg_per_s_without_any_time_step():
    found = check_units(_log(q_scale=DEG, qd_scale=DEG, with_t=False))
    assert _columns(found) == ["q_1", "q_2", "qd_1", "qd_2"]
    assert "degrees" in found[0].message and "deg/s" in found[2].message


def test_time_in_milliseconds():
    found = check_units(_log(t_scale=1000.0))
    assert _columns(found) == ["qd_1", "qd_2"] and "milliseconds" in found[0].message


def test_torque_scale_against_the_effort_limit():
    robot = load_robot("planar2")  # |tau| <= 18 N m
    assert _columns(check_units(_log(tau_scale=1000.0), robot)) == ["tau_1", "tau_2"]
    assert check_units(_log(tau_scale=1000.0)) == []  # no limit known without the robot


def test_large_positions_in_degrees_with_t():
    # was tests/test_signals.py::test_unit_checks (the array API): 10 rad amplitude in degrees is 573 "rad"
    found = check_units(_log(amplitude=10.0, q_scale=DEG, qd_scale=DEG))
    assert _columns(found) == ["q_1", "q_2"] and "degrees" in found[0].message


def test_raise_lists_every_finding():
    with pytest.raises(DatasetError, match=r"log\.csv: units look wrong .*qd_1: .*deg/s.*; qd_2: "):
        raise_on_unit_findings(check_units(_log(qd_scale=DEG)), "log.csv")
    raise_on_unit_findings([], "log.csv")


@pytest.mark.parametrize("method", ["rls", "batch", "ols", "physical"])
@pytest.mark.parametrize("what", ["q", "qd"])
def test_identify_refuses_degrees_and_deg_per_s(method, what):
    import mfid
    from mfid.identification import METHODS

    ds = _log(amplitude=0.1, **{f"{what}_scale": DEG})  # small motion: only the q/qd consistency can see it
    ds = Dataset.from_arrays(q=ds.q, qd=ds.qd, tau=load_robot("planar2").inverse_dynamics(ds.q, ds.qd, 0 * ds.q),
                             t=ds.t)
    options = {"robot": "planar2"} if METHODS[method].needs_robot else {}
    with pytest.raises(DatasetError, match=r"units look wrong .*qd_1: .*" + ("q looks like degrees" if what == "q"
                                                                              else "deg/s")):
        mfid.identify(ds, method, **options)


@pytest.mark.parametrize("what", ["q", "qd"])
def test_validate_refuses_degrees_and_deg_per_s(what):
    import mfid
    from mfid.models import DynamicsInformedModel
    from mfid.regressors import DynamicsInformedRegressor

    reg = DynamicsInformedRegressor(2, "linear")
    model = DynamicsInformedModel(reg, np.zeros(reg.p))
    mfid.validate(model, _log())  # SI units: scored
    with pytest.raises(DatasetError, match="units look wrong"):
        mfid.validate(model, _log(**{f"{what}_scale": DEG}))
