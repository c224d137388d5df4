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


def test_validate_reports_the_best_in_class_error_of_kinematics_free_models(planar_log):
    """``mfid validate`` (evaluate, its dict, --json, the text) carries the best-in-class error on simulated logs
    with the robot; not without the robot, not on a log without ground truth, not for physical models."""
    from mfid.evaluation import evaluate
    from mfid.io.files import json_text
    from mfid.text import format_validation

    rob = load_robot("planar2")
    model = identify(planar_log, "batch", basis="trig:2")
    v = evaluate(model, planar_log, rob)
    direct = parameter_error(model, planar_log, rob)
    assert v.parameter_error["kind"] == "best-in-class"
    assert v.parameter_error["relative_error"] == pytest.approx(direct.relative_error, rel=1e-12)
    assert '"parameter_error"' in json_text(v.to_dict())
    assert "parameter error vs best-in-class" in format_validation(v)
    assert evaluate(model, planar_log).parameter_error is None
    f = planar_log.frame
    bare = Dataset.from_arrays(t=planar_log.t, **{k: f[[f"{k}_{j}" for j in (1, 2)]].to_numpy()
                                                  for k in ("q", "qd", "qdd", "tau")})
    assert evaluate(model, bare, rob).parameter_error is None
    physical = identify(planar_log, "physical", robot=rob, prior_weight=1e-4)
    assert evaluate(physical, planar_log, rob).parameter_error is None  # its base-parameter error is under physical


def test_demo_table_has_the_parameter_error_column(planar_log):
    from mfid.evaluation import evaluate
    from mfid.identification import FitInfo
    from mfid.text import format_demo

    rob = load_robot("planar2")
    model = identify(planar_log, "batch", basis="linear")
    e = parameter_error(model, planar_log, rob)
    summary = collect("planar2", "excite", duration=0.05)[1]
    text = format_demo({}, summary, {"batch": (FitInfo.from_dict(model.info), evaluate(model, planar_log, rob))},
                       10, 5, [], "out", 1.0, parameter_errors={"batch": e})
    header = next(line for line in text.splitlines() if line.startswith("model"))
    row = next(line for line in text.splitlines() if line.startswith("batch "))
    assert "param err" in header and f"{e.relative_error:.4f}" in row
