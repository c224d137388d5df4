"""Regressor-level filtering (mfid.identification.regressor_filtering, identify(..., filtering="regressor")):
the equations of the raw samples (zero-order-hold intervals) filtered as a whole are exact for any torque, so a
noise-free closed-loop MF-CTC log with torque chatter gives the true base parameters; blockwise filtering equals
one block; bad input raises."""

import numpy as np
import pytest

import mfid
from mfid.errors import MfidError
from mfid.evaluation import physical_checks
from mfid.identification import regressor_filtering as rf
from mfid.regressors import PhysicalRegressor
from mfid.simulation import collect

RF_TOL = 1e-4  # base-parameter error of the regressor-filtered fit on a noise-free MF-CTC log (measured ~5e-6)
STATES_MIN = 5e-4  # the states-filtered fit of the same log is biased by more (measured 1e-3 on 6 s, 3e-3 on 10 s)
BLOCK_RTOL = 1e-8  # blockwise (overlap 16 time constants) vs one block, relative to max |Y| (measured 5e-14)


@pytest.fixture(scope="module")
def log():
    ds, _ = collect("planar2", "mfctc", scenario="excite-task", duration=6.0, seed=1)
    return ds


def test_regressor_filtering_removes_the_closed_loop_chatter_bias(log):
    rob = mfid.load_robot("planar2")
    errs = {}
    for filtering in ("states", "regressor"):
        model = mfid.identify(log, "physical", robot=rob, prior_weight=1e-4, filtering=filtering)
        errs[filtering] = physical_checks(model, rob).base_parameter_error
        assert model.info["plausibility"]["plausible"]
    assert errs["regressor"] < RF_TOL < STATES_MIN < errs["states"], errs


def test_blockwise_filtering_equals_one_block(log, monkeypatch):
    reg = PhysicalRegressor(mfid.load_robot("planar2"))
    Y1, t1, r1, _ = rf.regressor_filtered_rows(log, reg.regressor)
    monkeypatch.setattr(rf, "BLOCK_ROWS", 700)
    Y2, t2, r2, notes = rf.regressor_filtered_rows(log, reg.regressor)
    assert np.array_equal(r1, r2) and notes["filtering"] == "regressor"
    assert np.abs(Y2 - Y1).max() < BLOCK_RTOL * np.abs(Y1).max()
    assert np.abs(t2 - t1).max() < BLOCK_RTOL * np.abs(t1).max()


def test_bad_filtering_inputs_raise(log):
    with pytest.raises(MfidError, match="unknown filtering 'median'"):
        mfid.identify(log, "physical", robot="planar2", filtering="median")
    short = mfid.Dataset.from_arrays(q=log.q[:300], qd=log.qd[:300], tau=log.tau[:300], t=log.t[:300],
                                     meta=dict(log.meta))
    with pytest.raises(MfidError, match="too short for filtering='regressor'"):
        mfid.identify(short, "physical", robot="planar2", filtering="regressor")


def test_a_log_without_zero_order_hold_uses_its_own_accelerations():
    """A torque log that is not zero-order hold (a simulated drive log with a coupled-wrist transmission and exact
    qdd columns): the sample equations use the log's qdd, and the regressor-filtered fit recovers the motor-side
    model as the states-filtered one does (central differences of qd at 2 ms would leave a 0.5 % equation error)."""
    from test_transmissions import FRICTION, _base_error, coupled_wrist

    from mfid.simulation.drives import simulate_drive_log

    ur5, tr = mfid.load_robot("ur5"), coupled_wrist()
    log = simulate_drive_log(ur5, tr, duration=4.0, dt=2e-3, seed=3)
    assert log.meta.get("tau_hold") != "zoh" and log.qdd is not None
    model = mfid.identify(log, method="ols", robot=ur5, transmission=tr, friction=FRICTION, filtering="regressor")
    assert model.info["filtering"] == "regressor"
    assert _base_error(model, tr, ur5) < RF_TOL
