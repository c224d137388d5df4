"""Physical identification with known kinematics: a Dataset and a robot (URDF) in, a PhysicalModel out.

    tau = Y(q, qd, qdd) pi,   Y = [Pinocchio joint-torque regressor | friction columns]

Methods: "ols" (base parameters, ordinary least squares), "wls" (Gautier's per-joint weighting; its
covariance is the Cramér-Rao bound), "physical" (standard parameters under per-link pseudo-inertia
LMIs and non-negative friction, optional log-det prior toward the URDF's inertials).  Base parameters
come from a pivoted QR of the regressor at random states (`base_parameters`).
"""

from __future__ import annotations

import time

import numpy as np

from mfid.errors import MfidError
from mfid.estimators import (
    OrdinaryLeastSquares,
    PhysicallyConsistentLeastSquares,
    WeightedLeastSquares,
)
from mfid.identify import prepare, torque_rmse
from mfid.io import Dataset
from mfid.models.physical import PhysicalModel
from mfid.regressors import PhysicalRegressor, base_parameters
from mfid.robots import Robot, load_robot
from mfid.signals import check_units, raise_on_unit_issues

__all__ = ["identify_physical", "PHYSICAL_METHODS", "parse_friction", "physical_regressor_for",
           "anchored_standard_parameters"]

PHYSICAL_METHODS = ("ols", "wls", "physical")
FRICTION_TERMS = ("viscous", "coulomb", "offset", "armature")


def parse_friction(friction) -> tuple[tuple[str, ...], bool]:
    """("viscous", "coulomb", "offset") and armature flag from a comma string or a sequence."""
    if friction is None:
        terms = ()
    elif isinstance(friction, str):
        terms = tuple(t.strip() for t in friction.split(",") if t.strip() and t.strip() != "none")
    else:
        terms = tuple(friction)
    unknown = [t for t in terms if t not in FRICTION_TERMS]
    if unknown:
        raise MfidError(f"unknown friction term(s) {unknown}: expected a comma list of {', '.join(FRICTION_TERMS)}")
    return tuple(t for t in terms if t != "armature"), "armature" in terms


def physical_regressor_for(robot: Robot, friction) -> PhysicalRegressor:
    terms, armature = parse_friction(friction)
    return PhysicalRegressor(robot, friction=terms, armature=armature)


def anchored_standard_parameters(K, beta, reference) -> np.ndarray:
    """Standard parameters that reproduce the base parameters beta = K pi exactly, closest (minimum-norm
    correction) to the reference (URDF) values: pi = pi_ref + K^+ (beta - K pi_ref).  Keeps every link
    mass near its CAD value so Pinocchio can evaluate M, C, G (it cannot hold a zero-mass link with a
    non-zero first moment, which the textbook choice "dependent parameters = 0" often produces)."""
    K = np.asarray(K, dtype=float)
    return reference + np.linalg.pinv(K) @ (np.asarray(beta, float) - K @ reference)


def identify_physical(
    ds: Dataset,
    method: str = "physical",
    *,
    robot=None,
    friction="viscous,coulomb,offset",
    prior_weight: float | None = None,
    qdd_cutoff_hz: float = 10.0,
    dt: float | None = None,
    decimate=None,
    base_states: int = 500,
    seed: int = 0,
    eps: float = 1e-8,
    solver_options: dict | None = None,
    check_units_against_limits: bool = True,
) -> PhysicalModel:
    """Identify inertial and friction parameters of `robot` (name, URDF path or Robot) from `ds`.

    solver_options: per-solver cvxpy options of the "physical" fit, e.g. {"CLARABEL": {"tol_gap_abs": 1e-11,
    "tol_gap_rel": 1e-11, "tol_feas": 1e-11}} (Clarabel's defaults cap the accuracy near 1e-9 relative).
    decimate: None, "auto" or r: parallel filtering and decimation (:func:`mfid.identify.prepare_rows`);
    "auto" makes the covariance (and %sigma, NEES) honest on filtered logs.

    Raises DatasetError (bad data, implausible units), ExcitationError (unexcited base parameters,
    naming them), SolverError (the LMI fit failed).
    """
    if method not in PHYSICAL_METHODS:
        raise MfidError(f"unknown physical method {method!r}: expected one of {', '.join(PHYSICAL_METHODS)}")
    if robot is None:
        robot = ds.meta.get("robot")
        if robot is None:
            raise MfidError(f"method {method!r} needs the robot's kinematics: give --robot NAME or a URDF path")
    rob = robot if isinstance(robot, Robot) else load_robot(robot)
    if rob.n != ds.n:
        raise MfidError(f"robot {rob.name} has {rob.n} joints but the dataset has {ds.n}")
    q, qd, qdd, tau, notes = prepare(ds, qdd_cutoff_hz=qdd_cutoff_hz, dt=dt, decimate=decimate)
    if check_units_against_limits:
        raise_on_unit_issues(check_units(q, qd, tau, None, rob.effort_limit), str(ds.path or "dataset"))
    t0 = time.perf_counter()
    reg = physical_regressor_for(rob, friction)
    eqs = reg.joint_normal_equations(q, qd, qdd, tau)
    base = base_parameters(reg, n_states=base_states, seed=seed)
    if method in ("ols", "wls"):
        est = (OrdinaryLeastSquares() if method == "ols" else WeightedLeastSquares()).fit(eqs, base)
        pi = anchored_standard_parameters(base.K, est.base_parameters_, reg.true_parameters())
    else:
        est = PhysicallyConsistentLeastSquares(
            reg.n_links, nonnegative=reg.nonnegative_indices, eps=eps,
            prior=None if prior_weight is None else reg.true_parameters(), prior_weight=prior_weight,
            solver_options=solver_options,
        ).fit(eqs, base)
        pi = est.parameters_
    fit_s = time.perf_counter() - t0
    info = {
        "method": method,
        "robot": rob.name,
        "friction": list(parse_friction(friction)[0]) + (["armature"] if parse_friction(friction)[1] else []),
        "samples": int(q.shape[0]),
        "parameters": reg.p,
        "rank": base.rank,
        "condition_number": est.condition_number_,
        "condition_number_normalized": est.condition_number_normalized_,
        "residual_rms": np.asarray(est.residual_rms_).tolist(),
        "noise_sigma": np.asarray(est.sigma_).tolist(),
        "unmodelled_terms": reg.unmodelled_terms(),
        "fit_time_s": fit_s,
        "dataset": None if ds.path is None else str(ds.path),
        **notes,
    }
    if method == "physical":
        info.update({"solver": est.solver_, "status": est.status_, "solve_time_s": est.solve_time_,
                     "prior_weight": prior_weight,
                     "min_pseudo_inertia_eigenvalue": float(np.min(est.pseudo_inertia_eigenvalues_))})
    base_info = {
        "rank": base.rank,
        "names": list(base.names),
        "base_indices": np.asarray(base.base_indices).tolist(),
        "K": np.asarray(base.K).tolist(),
        "base_parameters": np.asarray(est.base_parameters_).tolist(),
        "covariance": np.asarray(est.covariance_).tolist(),
        "std": np.asarray(est.std_).tolist(),
        "relative_std_percent": np.asarray(est.relative_std_).tolist(),
    }
    model = PhysicalModel(rob, pi, reg.parameter_names, robot_spec={"name": rob.reload_name, "end_effector": rob.end_effector_frame}, base=base_info,
                          consistent=method == "physical", info=info)
    model.info["training_rmse"] = torque_rmse(model, q, qd, qdd, tau).tolist()
    return model
