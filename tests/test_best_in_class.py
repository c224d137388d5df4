"""Best-in-class parameter error: zero for theta*, the base-parameter error for physical models,
refusal without ground truth."""

from __future__ import annotations

import numpy as np
import pytest

from mfid.best_in_class import best_in_class, parameter_error
from mfid.errors import DatasetError
from mfid.evaluation import physical_checks
from mfid.identification import identify
from mfid.io import Dataset
from mfid.models import DynamicsInformedModel
from mfid.robots import load_robot
from mfid.simulation import collect

EXACT_TOL = 1e-8  # trig:2 spans planar2's dynamics exactly (noise-free residual ~1e-14)


@pytest.fixture(scope="module")
def planar_log():
    ds, _ = collect("planar2", "excite", duration=4.0, seed=2)
    return ds


def test_theta_star_has_zero_error_and_spans_the_dynamics(planar_log):
    rob = load_robot("planar2")
    model = identify(planar_log, "batch", basis="trig:2")
    theta_star, P, rank, resid, _ = best_in_class(model, planar_log, rob)
    assert resid < EXACT_TOL
    exact = DynamicsInformedModel(model.regressor, theta_star)
    assert parameter_error(exact, planar_log, rob).relative_error < EXACT_TOL
    e = parameter_error(model, planar_log, rob)
    assert e.kind == "best-in-class" and e.rank == rank <= e.p
    # off the identifiable subspace nothing counts
    null = (np.eye(P.shape[0]) - P) @ np.random.default_rng(0).normal(size=P.shape[0])
    shifted = DynamicsInformedModel(model.regressor, theta_star + null)
    assert parameter_error(shifted, planar_log, rob).relative_error < EXACT_TOL


def test_physical_model_reports_its_base_parameter_error(planar_log):
    rob = load_robot("planar2")
    model = identify(planar_log, "physical", robot=rob)
    e = parameter_error(model, planar_log, rob)
    assert e.kind == "base-parameters"
    assert e.relative_error == pytest.approx(physical_checks(model, rob).base_parameter_error)


def test_real_log_without_truth_is_refused(planar_log):
    rob = load_robot("planar2")
    model = identify(planar_log, "batch", basis="linear")
    f = planar_log.frame
    block = {k: f[[f"{k}_{j}" for j in (1, 2)]].to_numpy() for k in ("q", "qd", "tau")}
    bare = Dataset.from_arrays(t=planar_log.t, **block)
    with pytest.raises(DatasetError, match="true_q"):
        parameter_error(model, bare, rob)
