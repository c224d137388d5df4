"""Physical identification with known kinematics: a Dataset and a robot (URDF) in, a PhysicalModel out.

    tau = Y(q, qd, qdd) pi,   Y = [Pinocchio joint-torque regressor | friction columns]

Methods: "ols" (base parameters, ordinary least squares), "wls" (Gautier's per-joint weighting; its
covariance is the Cramér-Rao bound), "physical" (standard parameters under per-link pseudo-inertia
LMIs and non-negative friction, with a log-det prior toward the URDF's inertials whose weight is
chosen from held-out data by default, and optional mass and centre-of-mass bounds).  Base parameters
come from a pivoted QR of the regressor at random states (`base_parameters`).

The URDF is a *reference* (CAD values), not ground truth: for a log whose metadata says
``source = real`` the model info says so; only simulated logs have a truth to compare against.
Every model's info carries its plausibility report against the URDF (:mod:`mfid.plausibility`):
``info["plausible"]`` and ``info["plausibility"]``.
"""

from __future__ import annotations

import time

import numpy as np

from mfid.errors import ExcitationError, MfidError, ModelError
from mfid.estimators import (
    OrdinaryLeastSquares,
    PhysicallyConsistentLeastSquares,
    WeightedLeastSquares,
    ellipsoid_matrix,
    pseudo_inertia,
    select_prior_weight,
)
from mfid.estimators.lmi import check_prior_weight
from mfid.estimators.prior_weight import DEFAULT_PRIOR_GRID, DEFAULT_PRIOR_TOLERANCE
from mfid.evaluation import torque_rmse
from mfid.identification.drives import drive_setup
from mfid.identification.regressor_filtering import regressor_filtered_rows, resolve_filtering
from mfid.io import Dataset
from mfid.models.physical import PhysicalModel
from mfid.plausibility import plausibility_report
from mfid.regressors import PhysicalRegressor, base_parameters
from mfid.regressors.physical import joint_equations
from mfid.regressors.friction import DEFAULT_FRICTION_SPEC, parse_friction
from mfid.robots import Robot, load_robot
from mfid.robots.geometry import link_regions
from mfid.io.excitation_check import require_excitation
from mfid.io.units_check import check_units, raise_on_unit_findings
from mfid.signals import QDD_CUTOFF_HZ
from mfid.signals.preprocess import prepare_rows
from mfid.identification.run_agreement import (
    enforce_agreement,
    run_bounds,
    run_labels,
    split_bounds,
    sum_equations,
)

__all__ = ["identify_physical", "PHYSICAL_METHODS", "parse_friction", "physical_regressor_for",
           "anchored_standard_parameters", "mass_bounds_for", "robot_for", "com_regions_for", "reference_role",
           "COM_BOUND_KINDS", "PRIOR_VALIDATION_FRACTION", "FALLBACK_PRIOR_WEIGHT", "fit_record",
           "with_plausibility", "check_runs"]

#: centre-of-mass bounds: the link's bounding box (h between m lower and m upper) or its ellipsoid (tr(Q J) >= 0)
COM_BOUND_KINDS = ("box", "ellipsoid")
#: an ellipsoid region enlarged to hold the URDF body gets this much more (relative)
ELLIPSOID_MARGIN = 1.01
#: prior_weight="auto": the last fraction of the (prepared) training samples is held out to choose the weight
PRIOR_VALIDATION_FRACTION = 0.25
#: prior_weight="auto" on a log whose first part alone does not excite the parameters (no held-out choice)
FALLBACK_PRIOR_WEIGHT = 1e-3

PHYSICAL_METHODS = ("ols", "wls", "physical")


def physical_regressor_for(robot: Robot, friction, **drive) -> PhysicalRegressor:
    """The :class:`PhysicalRegressor` of ``robot`` with the friction columns of ``friction`` (any spelling
    :func:`mfid.regressors.friction.parse_friction` accepts, e.g. ``"viscous,coulomb,offset,armature"``);
    drive : its ``transmission``, ``estimate_gains``, ``fixed_gain`` (:meth:`DriveSetup.regressor_options`).
    Raises ModelError for an unknown friction term."""
    terms, armature = parse_friction(friction)
    return PhysicalRegressor(robot, friction=terms, armature=armature, **drive)


def anchored_standard_parameters(K, beta, reference) -> np.ndarray:
    """Standard parameters that reproduce the base parameters beta = K pi exactly, closest (minimum-norm
    correction) to the reference (URDF) values: pi = pi_ref + K^+ (beta - K pi_ref).  Keeps every link
    mass near its CAD value so Pinocchio can evaluate M, C, G (it cannot hold a zero-mass link with a
    non-zero first moment, which the textbook choice "dependent parameters = 0" often produces)."""
    K = np.asarray(K, dtype=float)
    return reference + np.linalg.pinv(K) @ (np.asarray(beta, float) - K @ reference)


def mass_bounds_for(reference_masses, mass_bounds=None, mass_ratio=None) -> np.ndarray | None:
    """Per-link mass bounds (n_links, 2) [kg] from absolute bounds and/or ratios to the URDF masses.

    reference_masses : (n_links,) URDF masses [kg].  mass_bounds : None, one (lo, hi) pair for every
    link, or n_links pairs [kg] (None / nan on one side: no bound there).  mass_ratio : None or
    (lo, hi) fractions of each link's URDF mass (e.g. (1/3, 3)).  Given both, the tighter of each is
    used.  Returns None when neither is given.  Raises MfidError (ValueError) for malformed bounds
    and for bounds that exclude a URDF mass (the reference must be feasible).
    """
    m0 = np.asarray(reference_masses, dtype=float).ravel()
    L = m0.size
    if mass_bounds is None and mass_ratio is None:
        return None
    out = np.tile([-np.inf, np.inf], (L, 1))
    if mass_bounds is not None:
        b = _pairs(mass_bounds, L, "mass_bounds", "kg")
        out[:, 0], out[:, 1] = np.fmax(out[:, 0], b[:, 0]), np.fmin(out[:, 1], b[:, 1])
    if mass_ratio is not None:
        r = _pairs(mass_ratio, 1, "mass_ratio", "fractions of the URDF mass")[0]
        if not (r[0] <= 1.0 <= r[1]) or (r < 0).any():
            raise ModelError(f"mass_ratio {tuple(r)} must be (lo, hi) with 0 <= lo <= 1 <= hi, so that the URDF "
                             "masses stay feasible (e.g. 0.33,3)")
        out[:, 0], out[:, 1] = np.fmax(out[:, 0], r[0] * m0), np.fmin(out[:, 1], r[1] * m0)
    tol = 1e-9 * np.maximum(np.abs(m0), 1.0)
    bad = np.flatnonzero(~((out[:, 0] - tol <= m0) & (m0 <= out[:, 1] + tol)))
    if bad.size:
        i = int(bad[0])
        raise ModelError(f"mass bounds of link {i + 1} [{out[i, 0]:g}, {out[i, 1]:g}] kg exclude its URDF mass "
                         f"{m0[i]:.4g} kg: widen them (the reference must be feasible)")
    return out


def _pairs(value, L: int, name: str, unit: str) -> np.ndarray:
    """(L, 2) floats from one (lo, hi) pair or L pairs; None entries become nan.  Raises ModelError."""
    try:
        a = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ModelError(f"{name} must be a (lo, hi) pair or one pair per link [{unit}], got {value!r}") from None
    if a.shape == (2,):
        a = np.tile(a, (L, 1))
    if a.shape != (L, 2):
        raise ModelError(f"{name} must be a (lo, hi) pair or {L} pairs [{unit}], got shape {a.shape}")
    lo = np.where(np.isnan(a[:, 0]), -np.inf, a[:, 0])
    hi = np.where(np.isnan(a[:, 1]), np.inf, a[:, 1])
    if not np.all(lo <= hi):
        i = int(np.flatnonzero(~(lo <= hi))[0])
        raise ModelError(f"{name} of link {i + 1}: lower {lo[i]:g} > upper {hi[i]:g} [{unit}]")
    return np.column_stack([lo, hi])


def com_regions_for(robot: Robot, kind: str | None, regions=None) -> list | None:
    """Centre-of-mass constraints for the LMI fit: None, or per link a box (lower, upper) [m] or an
    ellipsoid matrix Q (4, 4), from :func:`mfid.robots.geometry.link_regions` of ``robot`` (or the
    ``regions`` given).  kind : None / "none", "box" or "ellipsoid".  An ellipsoid is enlarged (axes scaled by the
    smallest factor >= 1, times ELLIPSOID_MARGIN) until it holds the URDF body itself (tr(Q J0) >= 0):
    some URDF inertias (the UR5's wrists) spread beyond their meshes.  Raises ModelError for another kind."""
    if kind is None or kind == "none":
        return None
    if kind not in COM_BOUND_KINDS:
        raise ModelError(f"unknown centre-of-mass bound {kind!r}: expected one of {', '.join(COM_BOUND_KINDS)}")
    regions = link_regions(robot) if regions is None else regions
    if kind == "box":
        return [None if g is None else g.box() for g in regions]
    J0 = pseudo_inertia(robot.inertial_parameters())
    out = []
    for g, J in zip(regions, J0):
        if g is None:
            out.append(None)
            continue
        center, axes, R = g.ellipsoid()
        # tr(Q J0) = m0 - T / s^2 for axes scaled by s: the smallest s >= 1 that keeps the URDF body inside
        T = J[3, 3] - float(np.sum(ellipsoid_matrix(center, axes, R) * J))
        s = max(1.0, ELLIPSOID_MARGIN * np.sqrt(T / J[3, 3])) if J[3, 3] > 0 else 1.0
        out.append(ellipsoid_matrix(center, s * axes, R))
    return out


def robot_for(robot, meta: dict, method: str) -> Robot:
    """The Robot of ``robot`` (a Robot, a catalog name or a URDF path) or, when it is None, of the log's
    metadata key ``robot`` (``meta``: the dataset's metadata).  Raises MfidError naming ``method`` when there
    is neither, RobotError for a robot that does not load."""
    if robot is None:
        robot = meta.get("robot")
        if robot is None:
            raise MfidError(f"method {method!r} needs the robot's kinematics: give --robot NAME or a URDF path")
    return robot if isinstance(robot, Robot) else load_robot(robot)


def reference_role(ds: Dataset) -> str:
    """How the URDF relates to the log: only a simulated log can have it as ground truth.

    ds : the Dataset; its ``meta["source"]`` ("real", "simulated" or absent) decides the wording."""
    source = ds.meta.get("source")
    if source == "real":
        return "reference (CAD values; not ground truth for a real robot)"
    if source == "simulated":
        return "reference (ground truth only if the log was simulated from this URDF)"
    return "reference (source of the log not stated)"


def identify_physical(
    ds: Dataset,
    method: str = "physical",
    *,
    robot=None,
    friction=DEFAULT_FRICTION_SPEC,
    prior_weight="auto",
    prior_grid=DEFAULT_PRIOR_GRID,
    prior_tolerance: float = DEFAULT_PRIOR_TOLERANCE,
    mass_bounds=None,
    mass_ratio=None,
    com_bounds: str | None = "box",
    qdd_cutoff_hz: float = QDD_CUTOFF_HZ,
    dt: float | None = None,
    decimate=None,
    base_states: int = 500,
    seed: int = 0,
    eps: float = 1e-8,
    solver_options: dict | None = None,
    check_units_against_limits: bool = True,
    transmission=None,
    estimate_gains="auto",
    fixed_gain: int = 1,
    accept_run_disagreement: bool = False,
    filtering: str = "auto",
) -> PhysicalModel:
    """Identify inertial and friction parameters of ``robot`` from the Dataset ``ds``.

    method : one of ``PHYSICAL_METHODS``: "ols" / "wls" (base parameters by (weighted) least squares,
    then the standard parameters closest to the URDF's, :func:`anchored_standard_parameters`) or
    "physical" (the LMI fit of :class:`mfid.estimators.PhysicallyConsistentLeastSquares`).
    robot : name, URDF path or Robot (default ``ds.meta["robot"]``); its n must equal the dataset's.
    friction : the friction and armature columns (:func:`mfid.regressors.friction.parse_friction`).
    qdd_cutoff_hz : cutoff [Hz] of the low-pass differentiation for qdd; dt : sample time [s] for
    logs without t (:func:`mfid.signals.prepare`).
    base_states : random states of the base-parameter QR (:func:`mfid.regressors.physical.base_parameters`),
    drawn with ``seed``.  eps : LMI margin of the "physical" fit (kg, kg m^2).
    check_units_against_limits : refuse logs whose q, qd, tau look like wrong units against the URDF
    limits (DatasetError); False skips the check.
    prior_weight ("physical" only): "auto" (default): the weight gamma of the log-det prior toward
    the URDF's inertials is chosen from held-out data (:func:`mfid.estimators.select_prior_weight`:
    the last PRIOR_VALIDATION_FRACTION of the samples held out, the largest weight of ``prior_grid``
    whose held-out error is within ``prior_tolerance`` of the best), then the fit is redone on all
    samples with it (FALLBACK_PRIOR_WEIGHT, said in the info, when the first part alone does not excite
    the parameters); or a number >= 0 (0 or None: no prior).  "auto" falls back to no prior (and says
    so in the info) when a URDF link is not a physical body (pseudo-inertia not positive definite).
    com_bounds ("physical" only): "box" (default: each link's centre of mass inside the box around its
    URDF collision/visual geometry, else around its CAD-inertia ellipsoid; the box always contains the
    URDF's own centre of mass), "ellipsoid" (the whole mass inside the circumscribed ellipsoid, the LMI
    tr(Q J) >= 0) or None / "none"; see :func:`com_regions_for`.
    mass_bounds / mass_ratio ("physical" only): optional, see :func:`mass_bounds_for` (absolute kg,
    or fractions of the URDF mass).
    solver_options: per-solver cvxpy options of the "physical" fit, e.g. {"CLARABEL": {"tol_gap_abs": 1e-11,
    "tol_gap_rel": 1e-11, "tol_feas": 1e-11}} (Clarabel's defaults cap the accuracy near 1e-9 relative).
    decimate: None, "auto" or r: parallel filtering and decimation (:func:`mfid.signals.prepare_rows`);
    "auto" makes the covariance (and %sigma, NEES) honest on filtered logs.
    transmission: None, or a transmission (:func:`mfid.robots.transmission.load_transmission`: a Transmission,
    dict, JSON or URDF path, "urdf"): friction and armature then act on the motor side and the model is a
    :class:`mfid.models.driven.TransmissionPhysicalModel`.  A log with motor currents (``current_k`` [A]) and no
    torques is fitted through the transmission's drive gains; estimate_gains ("auto": when currents are used,
    True, False) makes them parameters, with motor ``fixed_gain``'s gain held nominal to fix the scale
    (:mod:`mfid.identification.drives`; stated in ``info["drive_gains"]``).
    filtering: "auto" (default: "regressor" for the zero-order-hold logs of an estimated-Jacobian controller, whose
    torque chatters, else "states": :func:`~mfid.identification.regressor_filtering.resolve_filtering`, the choice
    in ``info["filtering"]``), "states" (q, qd, tau filtered, qdd differentiated, the regressor built from the
    filtered states, :func:`mfid.signals.prepare_rows`) or "regressor" (each sample's or hold interval's equation built
    from the raw samples, then the regressor and the torque filtered together at ``qdd_cutoff_hz`` and
    decimated, ``decimate`` default "auto": exact for any torque, e.g. the chatter of a closed loop with an
    estimated Jacobian, :mod:`mfid.identification.regressor_filtering`; torque logs only).
    accept_run_disagreement: a log with several runs (``trajectory`` column) is first checked for runs that do
    not fit one model (:func:`mfid.identification.run_agreement.check_run_agreement`: per-run fits of the base
    parameters against the pooled fit); ``info["run_agreement"]`` records the test.  Disagreeing runs (a
    payload or tool change) raise DatasetError naming them, unless True: then one pooled model is fitted
    and a warning names them.

    Raises DatasetError (bad data, implausible units, runs that disagree), ExcitationError (unexcited base parameters,
    naming them), SolverError (the LMI fit failed), ModelError (malformed bounds, bounds that exclude
    the URDF, a bad prior weight).
    """
    if method not in PHYSICAL_METHODS:
        raise MfidError(f"unknown physical method {method!r}: expected one of {', '.join(PHYSICAL_METHODS)}")
    rob = robot_for(robot, ds.meta, method)
    if rob.n != ds.n:
        raise MfidError(f"robot {rob.name} has {rob.n} joints but the dataset has {ds.n}")
    if not (isinstance(prior_weight, str) and prior_weight == "auto"):
        prior_weight = check_prior_weight(prior_weight)
    require_excitation(ds, f"method {method}")
    drive = drive_setup(ds, rob, transmission, estimate_gains, fixed_gain)
    filtering, filtering_note = resolve_filtering(ds, filtering, drive.uses_currents)
    by_regressor = filtering == "regressor"
    reg = physical_regressor_for(rob, friction, **drive.regressor_options())
    if by_regressor:
        Yf, tau, rows, notes = regressor_filtered_rows(drive.dataset, reg.regressor, cutoff_hz=qdd_cutoff_hz, dt=dt,
                                                       decimate="auto" if decimate is None else decimate)
        q = drive.dataset.q[rows]  # the states of the kept equations, for the validity range
    else:
        q, qd, qdd, tau, notes, rows = prepare_rows(drive.dataset, qdd_cutoff_hz=qdd_cutoff_hz, dt=dt,
                                                    decimate=decimate)
    if check_units_against_limits:
        raise_on_unit_findings(check_units(drive.dataset, rob), str(ds.path or "dataset"))
    t0 = time.perf_counter()
    tau, cur = drive.targets(tau)

    def equations(rows):  # per-joint statistics of torques, or of currents when the gains are estimated
        if by_regressor:
            return joint_equations(Yf[rows], tau[rows])
        return reg.joint_normal_equations(q[rows], qd[rows], qdd[rows], None if tau is None else tau[rows],
                                          currents=None if cur is None else cur[rows])

    reference = reg.true_parameters()
    physical = method == "physical"
    mass_limits = mass_bounds_for(reference[0: 10 * reg.n_links: 10], mass_bounds, mass_ratio) if physical else None
    base = base_parameters(reg, n_states=base_states, seed=seed)
    regions = link_regions(rob)
    auto = physical and isinstance(prior_weight, str)
    selection, prior_note = None, None
    if auto and np.min(np.linalg.eigvalsh(pseudo_inertia(reference[: 10 * reg.n_links]))) <= 0:
        auto, prior_weight = False, None
        prior_note = "no prior: a URDF link has no physical inertia (pseudo-inertia not positive definite)"
    # statistics per run (cut at the held-out boundary k for prior_weight="auto"): the run check and the fit
    # share the regressor evaluations
    k = int(round(q.shape[0] * (1.0 - PRIOR_VALIDATION_FRACTION))) if auto else q.shape[0]
    bounds = run_bounds(ds, rows)
    pieces, owner = split_bounds(bounds, k)
    piece_eqs = [equations(slice(a, b)) if b > a else None for a, b in pieces]
    run_eqs = [sum_equations([e for e, o in zip(piece_eqs, owner) if o == r]) for r in range(len(bounds))]
    agreement = check_runs(run_eqs, base, run_labels(ds), accept_run_disagreement, str(ds.path or "dataset"),
                           vary=np.arange(10 * (reg.n_links - 1), 10 * reg.n_links))
    eqs = sum_equations(piece_eqs)
    if auto:
        train = sum_equations([e for e, (a, _) in zip(piece_eqs, pieces) if a < k])
        held = sum_equations([e for e, (a, _) in zip(piece_eqs, pieces) if a >= k])
    if not physical:
        est = (OrdinaryLeastSquares() if method == "ols" else WeightedLeastSquares()).fit(eqs, base)
        pi = anchored_standard_parameters(base.K, est.base_parameters_, reference)
    else:
        options = dict(
            nonnegative=reg.nonnegative_indices, eps=eps, prior=reference, solver_options=solver_options,
            mass_bounds=mass_limits,
            com_regions=com_regions_for(rob, com_bounds, regions),
        )
        if auto:
            try:
                selection = select_prior_weight(PhysicallyConsistentLeastSquares(reg.n_links, **options), train,
                                                held, base, grid=prior_grid, tolerance=prior_tolerance)
                prior_weight = selection.weight
            except ExcitationError as exc:  # the training part alone is too short: no held-out choice
                prior_weight = FALLBACK_PRIOR_WEIGHT
                prior_note = (f"fixed weight {FALLBACK_PRIOR_WEIGHT:g}: the first {100 - 100 * PRIOR_VALIDATION_FRACTION:.0f} % "
                              f"of the samples alone cannot choose it ({str(exc)[:160]}...)")
        est = PhysicallyConsistentLeastSquares(reg.n_links, prior_weight=prior_weight, **options).fit(eqs, base)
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
        "source": ds.meta.get("source"),
        "urdf_role": reference_role(ds),
        **notes,
        "filtering": filtering if filtering_note is None else f"{filtering} ({filtering_note})",
    }
    if agreement is not None:
        info["run_agreement"] = agreement.to_dict()
    base_info = fit_record(info, est, base, physical=physical, prior_weight=prior_weight, prior_note=prior_note,
                           options=options if physical else None, com_bounds=com_bounds, selection=selection)
    model = drive.model(rob, pi, reg, base_info, info, consistent=physical,
                        robot_spec={"name": rob.reload_name, "end_effector": rob.end_effector_frame})
    if by_regressor:  # the training residual of the filtered equations (there are no filtered states)
        rmse = np.sqrt(np.mean((tau - np.einsum("knp,p->kn", Yf, pi)) ** 2, axis=0))
        return with_plausibility(model, rmse, regions)
    tau = drive.joint_torques(tau, cur, getattr(model, "drive_gains", None))
    return with_plausibility(model, torque_rmse(model, q, qd, qdd, tau), regions)


def check_runs(run_eqs, base, labels, accept: bool, what: str, vary=None):
    """The run-agreement test of a multi-run log on the base parameters, or None for fewer than two runs.

    run_eqs : per run, its per-joint NormalEquations of the full regressor (None: a run dropped).
    base : the base projection (:func:`mfid.regressors.base_parameters`).  labels : the run names.
    accept : fit anyway (a UserWarning names the runs) instead of raising.  what : the log's name in messages.
    vary : None (runs may differ in every base parameter) or the standard-parameter indices whose change between
        runs is tested (identify_physical: the last link's 10 inertial parameters, where a payload or tool sits;
        their base directions ``K[:, vary]``).

    Raises DatasetError naming the runs that disagree (:func:`~mfid.identification.run_agreement.check_run_agreement`)
    unless ``accept``."""
    subspace, name = None, "all base parameters"
    if vary is not None:
        u, sv, _ = np.linalg.svd(np.asarray(base.K, dtype=float)[:, vary], full_matrices=False)
        subspace = u[:, sv > 1e-9 * max(sv.max(initial=0.0), 1e-300)]
        name = f"the last link's inertial parameters ({subspace.shape[1]} base directions)"
    return enforce_agreement([None if e is None else [base.restrict_equations(x) for x in e] for e in run_eqs],
                             labels, accept, what, subspace=subspace, subspace_name=name)


def fit_record(info: dict, est, base, *, physical: bool, prior_weight, prior_note, options: dict, com_bounds,
               selection) -> dict:
    """Add the fit's solver, prior and bounds to ``info`` (physically consistent fits) and return the base block.

    Parameters
    ----------
    info : the model's info dict, updated in place.
    est : the fitted estimator (OLS, WLS or PhysicallyConsistentLeastSquares).
    base : the base-parameter reduction (:func:`mfid.regressors.base_parameters`).
    physical : True for the physically consistent fit.
    prior_weight : the log-det prior weight used (None or 0: none).
    prior_note : a note on how the weight was chosen, or None.
    options : the consistent fit's keyword arguments (``mass_bounds``, ``com_regions``); None otherwise.
    com_bounds : the centre-of-mass bound kind recorded.
    selection : the held-out weight selection (``select_prior_weight``) or None.

    Returns the model file's ``base`` block: rank, names, indices, K, base parameters, covariance, std.
    """
    if physical:
        info.update({"solver": est.solver_, "status": est.status_, "solve_time_s": est.solve_time_,
                     "prior_weight": prior_weight,
                     "prior": ("log-det divergence toward the URDF inertials (a reference)"
                               + (f"; {prior_note}" if prior_note else "") if prior_weight else prior_note or "none"),
                     "min_pseudo_inertia_eigenvalue": float(np.min(est.pseudo_inertia_eigenvalues_)),
                     "bounds": {"mass": None if options["mass_bounds"] is None else options["mass_bounds"].tolist(),
                                "com": None if options["com_regions"] is None else com_bounds}})
        if selection is not None:
            info["prior_selection"] = selection.to_dict()
    return {
        "rank": base.rank,
        "names": list(base.names),
        "base_indices": np.asarray(base.base_indices).tolist(),
        "K": np.asarray(base.K).tolist(),
        "base_parameters": np.asarray(est.base_parameters_).tolist(),
        "covariance": np.asarray(est.covariance_).tolist(),
        "std": np.asarray(est.std_).tolist(),
        "relative_std_percent": np.asarray(est.relative_std_).tolist(),
    }


def with_plausibility(model: PhysicalModel, training_rmse, regions) -> PhysicalModel:
    """Record the training RMSE (n,) [N m] and the plausibility report against the URDF in ``model.info``.

    Parameters
    ----------
    model : the identified physical model (its info holds ``urdf_role``).
    training_rmse : per-joint torque RMSE on the training rows [N m].
    regions : the links' bounding regions (:func:`mfid.robots.geometry.link_regions`), or None.
    """
    model.info["training_rmse"] = np.asarray(training_rmse, dtype=float).tolist()
    report = plausibility_report(model, regions=regions, reference=f"URDF {model.info['urdf_role']}")
    model.info["plausible"] = report.plausible
    model.info["plausibility"] = report.to_dict()
    return model
