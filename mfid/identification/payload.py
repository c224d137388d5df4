"""Payload identification: the 10 inertial parameters of a payload on a known (or identified) robot.

The robot's own dynamics are known, either its URDF (a :class:`~mfid.robots.Robot`, with its joint
damping and friction) or a physical model identified earlier (a :class:`~mfid.models.PhysicalModel` from
``mfid identify --method physical``); the payload is a rigid body fixed to frame F of the Pinocchio model
(a link or any frame), whose parent joint j carries it.  With

    phi = [m, h_x, h_y, h_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz]   (kg, kg m, kg m^2; h = m c)

expressed in F (centre of mass c and inertia about F's origin, in F's axes), the payload adds
``T(X_jF) phi`` to link j's standard parameters (X_jF = (R, p): F's placement in joint j's frame)::

    m' = m,   h' = R h + m p,
    I'_o = R I_o R^T + 2 (p . R h) 1 - (R h) p^T - p (R h)^T + m (|p|^2 1 - p p^T),

so the torque it needs is ``Y_j(q, qd, qdd) T phi``, with Y_j the 10 columns of link j in Pinocchio's
joint-torque regressor, and the payload is fitted to the torque the known robot does not explain::

    tau - tau_known(q, qd, qdd) = Y_j(q, qd, qdd) T phi + noise.

Fit: Gautier's weighted least squares (per-joint noise from the OLS residuals; covariance
``(Y^T Sigma^-1 Y)^-1``, the Cramér-Rao bound), then by default the physically consistent fit of
:class:`mfid.estimators.PhysicallyConsistentLeastSquares` (pseudo-inertia >= eps I: mass > 0, triangle
inequalities).  Standard errors of the centre of mass and of the inertia about it follow from the
covariance by the delta method.  A multi-run log is first checked for runs that disagree
(:mod:`mfid.identification.run_agreement`, on the payload's 10 columns): two payloads in one log are
refused unless accepted.

:func:`identify_payload` returns a :class:`PayloadResult`; :func:`identify_payload_model` is the
``METHODS["payload"]`` pipeline (the PhysicalModel of robot + payload, the result in ``info["payload"]``);
:func:`robot_with_payload` builds the true arm carrying a payload (for simulation).
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

from mfid.errors import MfidError, ModelError, RobotError
from mfid.estimators import PhysicallyConsistentLeastSquares, WeightedLeastSquares, pseudo_inertia
from mfid.identification.run_agreement import (
    enforce_agreement,
    equations_by_run,
    run_bounds,
    run_labels,
    sum_equations,
)
from mfid.io import Dataset
from mfid.io.excitation_check import require_excitation
from mfid.io.units_check import check_units, raise_on_unit_findings
from mfid.models.physical import PhysicalModel
from mfid.regressors import PhysicalRegressor
from mfid.regressors.physical import INERTIAL_NAMES
from mfid.robots import Robot, load_robot
from mfid.signals import QDD_CUTOFF_HZ
from mfid.signals.preprocess import prepare_rows

__all__ = ["identify_payload", "identify_payload_model", "PayloadResult", "format_payload", "PayloadRegressor", "payload_frame",
           "payload_transform", "robot_with_payload", "PAYLOAD_NAMES", "MAX_COM_DISTANCE", "MAX_GYRATION_RADIUS",
           "MAX_MASS_RELATIVE_STD"]

#: names of the payload's parameters (Pinocchio order, in the payload frame)
PAYLOAD_NAMES = tuple(f"payload.{k}" for k in INERTIAL_NAMES)
#: plausibility: centre of mass at most this far from the frame origin [m]
MAX_COM_DISTANCE = 1.0
#: plausibility: radius of gyration sqrt(tr(I_c) / (2 m)) at most this [m]
MAX_GYRATION_RADIUS = 0.5
#: plausibility: mass standard error at most this fraction of the mass (else the log does not pin it down)
MAX_MASS_RELATIVE_STD = 0.2


# ---------------------------------------------------------------------------------------------
# geometry
# ---------------------------------------------------------------------------------------------

def payload_frame(robot: Robot, frame: str) -> tuple[int, pin.SE3, str]:
    """(joint j (1..n), placement X_jF of the frame in joint j's frame, frame name) of ``frame`` on ``robot``
    (a :class:`~mfid.robots.Robot`): a frame name of the Pinocchio model (link/body, joint or operational frame; a body frame preferred when several
    share the name) or a joint name.  Raises RobotError for an unknown frame or one fixed to the base."""
    model = robot.model
    ids = [i for i, f in enumerate(model.frames) if f.name == frame]
    if not ids:
        names = [f.name for f in model.frames if f.parentJoint > 0 and f.name != "mfid_end_effector"]
        shown = ", ".join(names[-12:])
        raise RobotError(f"unknown payload frame {frame!r} of robot {robot.name}: expected a frame or link name, "
                         f"e.g. {shown}")
    bodies = [i for i in ids if model.frames[i].type == pin.FrameType.BODY]
    f = model.frames[(bodies or ids)[-1]]
    if f.parentJoint == 0:
        raise RobotError(f"payload frame {frame!r} of robot {robot.name} is fixed to the base: a payload there "
                         "does not move and exerts no joint torque; give a frame on a moving link")
    return int(f.parentJoint), pin.SE3(f.placement), frame


def _transform_vector(phi, R, p) -> np.ndarray:
    """Link-frame parameters of a body phi (10,) given in a frame at (R, p) (module docstring); linear in phi."""
    m, h = phi[0], R @ phi[1:4]
    I = np.array([[phi[4], phi[5], phi[7]], [phi[5], phi[6], phi[8]], [phi[7], phi[8], phi[9]]])
    Io = R @ I @ R.T + 2.0 * (p @ h) * np.eye(3) - np.outer(h, p) - np.outer(p, h) + m * ((p @ p) * np.eye(3)
                                                                                          - np.outer(p, p))
    return np.array([m, *(h + m * p), Io[0, 0], Io[0, 1], Io[1, 1], Io[0, 2], Io[1, 2], Io[2, 2]])


def payload_transform(placement: pin.SE3) -> np.ndarray:
    """T (10, 10) with ``pi_j = T phi``: a body's parameters phi in frame F -> in its joint's frame, F placed
    at ``placement`` (X_jF) in the joint frame (the module docstring's equations)."""
    R, p = np.asarray(placement.rotation), np.asarray(placement.translation)
    return np.column_stack([_transform_vector(e, R, p) for e in np.eye(10)])


def robot_with_payload(robot: Robot, frame: str, parameters) -> Robot:
    """A copy of ``robot`` carrying the payload ``parameters`` (10,) (payload-frame, Pinocchio order) fixed to
    ``frame``: the true arm of a simulation.  Raises RobotError (frame) or ModelError (not a physical body)."""
    j, X, _ = payload_frame(robot, frame)
    phi = _check_parameters(parameters)
    model = pin.Model(robot.model)
    model.inertias[j] = model.inertias[j] + pin.Inertia.FromDynamicParameters(payload_transform(X) @ phi)
    out = Robot.__new__(Robot)
    out.__dict__.update(robot.__dict__)
    out.model, out.data = model, model.createData()
    return out


def _check_parameters(parameters) -> np.ndarray:
    phi = np.asarray(parameters, dtype=float).ravel()
    if phi.shape != (10,) or not np.isfinite(phi).all():
        raise ModelError(f"payload parameters must be 10 finite numbers [m, mc_x, mc_y, mc_z, Ixx, Ixy, Iyy, Ixz, "
                         f"Iyz, Izz], got shape {phi.shape}")
    if not np.linalg.eigvalsh(pseudo_inertia(phi))[0] > 0 or not phi[0] > 0:
        raise ModelError("payload parameters are not a physical body (mass > 0 and pseudo-inertia positive "
                         "definite needed)")
    return phi


class PayloadRegressor(PhysicalRegressor):
    """``tau = Y_j(q, qd, qdd) T phi``: the 10 columns of a payload on ``frame`` (module docstring).

    Parameters
    ----------
    robot : the robot (kinematics).  frame : the payload frame (:func:`payload_frame`).

    A :class:`~mfid.regressors.PhysicalRegressor` with p = 10 (no friction): ``regressor`` (N, n, 10) and
    ``joint_normal_equations`` as there.  Attributes ``joint`` (j, 1..n), ``placement`` (X_jF), ``T`` (10, 10).
    """

    def __init__(self, robot: Robot, frame: str):
        super().__init__(robot, friction=())
        self.joint, self.placement, self.frame = payload_frame(robot, frame)
        self.T = payload_transform(self.placement)
        self.p = 10
        self.blocks = {"inertial": slice(0, 10)}
        self.parameter_names = list(PAYLOAD_NAMES)
        self.nonnegative_indices = np.zeros(0, dtype=int)

    def _regressor_batch(self, q, qd, qdd, currents=None) -> np.ndarray:
        """(N, n, 10) payload columns at the (N, n) states; ``currents`` is unused (no drive-gain columns)."""
        robot, model, data = self.robot, self.robot.model, self.robot.data
        cols = slice(10 * (self.joint - 1), 10 * self.joint)
        Y = np.empty((q.shape[0], self.n, 10))
        for k in range(q.shape[0]):
            Y[k] = pin.computeJointTorqueRegressor(model, data, robot.configuration(q[k]), qd[k], qdd[k])[:, cols]
        return Y @ self.T


# ---------------------------------------------------------------------------------------------
# result
# ---------------------------------------------------------------------------------------------

def _body(phi):
    """(mass, centre of mass (3,), inertia about it (6,) [Ixx, Ixy, Iyy, Ixz, Iyz, Izz]) of 10 parameters."""
    m = phi[0]
    c = phi[1:4] / m
    Io = np.array([[phi[4], phi[5], phi[7]], [phi[5], phi[6], phi[8]], [phi[7], phi[8], phi[9]]])
    Ic = Io - m * ((c @ c) * np.eye(3) - np.outer(c, c))
    return m, c, Ic[[0, 0, 1, 0, 1, 2], [0, 1, 1, 2, 2, 2]]


def _delta_std(phi, cov) -> np.ndarray:
    """Standard errors (10,) of [m, c (3), I_c (6)] from cov (10, 10) of phi (delta method, central differences)."""
    def g(x):
        m, c, Ic = _body(x)
        return np.concatenate([[m], c, Ic])

    step = 1e-6 * np.maximum(np.abs(phi), 1e-6 * max(abs(phi[0]), 1e-3))
    G = np.column_stack([(g(phi + s * e) - g(phi - s * e)) / (2 * s) for s, e in zip(step, np.eye(10))])
    return np.sqrt(np.maximum(np.diag(G @ cov @ G.T), 0.0))


@dataclasses.dataclass
class PayloadResult:
    """A payload identified on frame ``frame`` (parent joint ``joint``), in the payload frame's axes.

    parameters : (10,) phi [kg, kg m, kg m^2] (:data:`PAYLOAD_NAMES`).  covariance : (10, 10) the
    unconstrained Cramér-Rao bound ``(Y^T Sigma^-1 Y)^-1``; std : (10,) its square-rooted diagonal.
    mass, mass_std [kg]; com, com_std (3,) [m] (centre of mass in the frame); inertia_com, inertia_com_std (6,)
    [Ixx, Ixy, Iyy, Ixz, Iyz, Izz] about the centre of mass [kg m^2]; principal_moments (3,) ascending.
    least_squares : (10,) the weighted least-squares estimate (equal to ``parameters`` when no constraint acts).
    consistent : the LMI fit was used; solver, status : its solver.  min_pseudo_inertia_eigenvalue : smallest
    eigenvalue of the payload's pseudo-inertia (> 0: a physical body).
    residual_rms, noise_sigma : (n,) per-joint residual RMS and noise std [N m].
    condition_number : of the column-normalised payload regressor.  samples : samples fitted.
    base : what the known torque came from.  plausibility : {"plausible", "flags" {code: sentence}, "line"}.
    run_agreement : the multi-run test (dict) or None.  model : the PhysicalModel of robot + payload.
    The standard errors take the known robot's torque as exact (a base model's own uncertainty is not in them).
    """

    frame: str
    joint: int
    parameters: np.ndarray
    covariance: np.ndarray
    std: np.ndarray
    mass: float
    mass_std: float
    com: np.ndarray
    com_std: np.ndarray
    inertia_com: np.ndarray
    inertia_com_std: np.ndarray
    principal_moments: np.ndarray
    least_squares: np.ndarray
    consistent: bool
    solver: str | None
    status: str | None
    min_pseudo_inertia_eigenvalue: float
    residual_rms: np.ndarray
    noise_sigma: np.ndarray
    condition_number: float
    samples: int
    base: str
    plausibility: dict
    run_agreement: dict | None
    model: PhysicalModel | None = dataclasses.field(default=None, repr=False)

    @property
    def plausible(self) -> bool:
        """True when the plausibility check raised no flag."""
        return bool(self.plausibility["plausible"])

    def to_dict(self) -> dict:
        """JSON-able dict (everything but the model)."""
        from mfid.io.files import jsonable

        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "model"}
        d["parameter_names"] = list(PAYLOAD_NAMES)
        return jsonable(d)

    def format(self) -> str:
        """Text for the CLI (:func:`format_payload` of :meth:`to_dict`)."""
        return format_payload(self.to_dict())


def format_payload(d: dict) -> str:
    """Text of a payload result dict (:meth:`PayloadResult.to_dict`, a model's ``info["payload"]``): the payload's
    figures with standard errors, the fit and the plausibility line."""
    def pm(v, s, digits=4):
        return ", ".join(f"{_num(a, digits)} +- {_num(b, 2)}" for a, b in zip(np.atleast_1d(v), np.atleast_1d(s)))

    fit = (f"pseudo-inertia LMI ({d['solver']}, {d['status']})" if d["consistent"] else "weighted least squares")
    lines = [f"payload on frame {d['frame']!r} (joint {d['joint']}), {d['samples']} samples, known torque from "
             f"{d['base']}",
             f"  mass            {pm(d['mass'], d['mass_std'])} kg",
             f"  centre of mass  [{pm(d['com'], d['com_std'])}] m (frame axes)",
             f"  inertia at CoM  [{pm(d['inertia_com'], d['inertia_com_std'], 3)}] kg m^2 (Ixx, Ixy, Iyy, Ixz, Iyz, Izz)",
             f"  fit: {fit}, condition number {d['condition_number']:.3g}, residual RMS per joint [N m] "
             + " ".join(_num(v, 3) for v in d["residual_rms"]),
             f"  {d['plausibility']['line']}"]
    if d.get("run_agreement") is not None:
        lines.append(f"  runs: {d['run_agreement']['message']}")
    return "\n".join(lines)


def _num(x, digits: int) -> str:
    return "nan" if x is None else f"{x:.{digits}g}"


def _plausibility(frame, m, m_std, c, Ic, eig_min, mass_range) -> dict:
    flags = {}
    if not m > 0:
        flags["mass_not_positive"] = f"mass {m:.3g} kg is not positive"
    elif m_std > MAX_MASS_RELATIVE_STD * m:
        flags["mass_uncertain"] = (f"mass standard error {m_std:.2g} kg is over {100 * MAX_MASS_RELATIVE_STD:.0f} % of "
                                   f"the mass {m:.3g} kg: the log does not pin it down (excite more)")
    if mass_range is not None and not mass_range[0] <= m <= mass_range[1]:
        flags["mass_range"] = f"mass {m:.3g} kg is outside the expected {mass_range[0]:g}..{mass_range[1]:g} kg"
    if not eig_min >= -1e-9 * max(abs(m), 1.0):
        flags["not_physical"] = f"pseudo-inertia has a negative eigenvalue {eig_min:.3g}: no physical body"
    dist = float(np.linalg.norm(c)) if m > 0 else float("nan")
    radius = float(np.sqrt(max(Ic[0] + Ic[2] + Ic[5], 0.0) / (2 * m))) if m > 0 else float("nan")
    if m > 0 and dist > MAX_COM_DISTANCE:
        flags["com_far"] = f"centre of mass {dist:.3g} m from frame {frame!r} (plausible <= {MAX_COM_DISTANCE:g} m)"
    if m > 0 and radius > MAX_GYRATION_RADIUS:
        flags["gyration_radius"] = (f"radius of gyration {radius:.3g} m (plausible <= {MAX_GYRATION_RADIUS:g} m): "
                                    "inertia too large for the mass")
    head = "plausible" if not flags else "IMPLAUSIBLE: " + "; ".join(flags.values())
    line = (f"plausibility: {head} (mass {m:.4g} +- {m_std:.2g} kg, centre of mass {dist:.3g} m from the frame "
            f"origin, radius of gyration {radius:.3g} m, min pseudo-inertia eigenvalue {eig_min:.3g})")
    return {"plausible": not flags, "flags": flags, "line": line, "com_distance": dist, "gyration_radius": radius}


# ---------------------------------------------------------------------------------------------
# identification
# ---------------------------------------------------------------------------------------------

def _known(robot_or_model):
    """(robot, torque function, base model or None, description) of a Robot, robot name / URDF path, a
    PhysicalModel or a physical model file (.json)."""
    from mfid.models import load_model

    if isinstance(robot_or_model, PhysicalModel):
        return robot_or_model.robot, robot_or_model.inverse_dynamics, robot_or_model, "an identified physical model"
    if isinstance(robot_or_model, Robot):
        return robot_or_model, robot_or_model.inverse_dynamics, None, f"the URDF of {robot_or_model.name}"
    if isinstance(robot_or_model, (str, Path)) and str(robot_or_model).endswith(".json"):
        model = load_model(robot_or_model)
        if not isinstance(model, PhysicalModel):
            raise ModelError(f"{robot_or_model}: a payload needs a model with the robot's kinematics (a physical "
                             f"model from `mfid identify --method physical`), not a {model.kind} model")
        return model.robot, model.inverse_dynamics, model, f"model {robot_or_model}"
    if isinstance(robot_or_model, (str, Path)):
        rob = load_robot(str(robot_or_model))
        return rob, rob.inverse_dynamics, None, f"the URDF of {rob.name}"
    raise ModelError(f"a payload needs the known robot: a Robot, robot name, URDF path or physical model, got "
                     f"{type(robot_or_model).__name__} (a kinematics-free model has no frames to attach it to)")


def identify_payload(
    ds: Dataset,
    robot_or_model,
    *,
    frame: str,
    consistent: bool = True,
    mass_range=None,
    qdd_cutoff_hz: float = QDD_CUTOFF_HZ,
    dt: float | None = None,
    decimate=None,
    eps: float = 1e-8,
    solver_options: dict | None = None,
    accept_run_disagreement: bool = False,
    check_units_against_limits: bool = True,
) -> PayloadResult:
    """Identify the payload fixed to ``frame`` from the torque the known robot does not explain.

    Parameters
    ----------
    ds : the dataset (the arm carrying the payload).
    robot_or_model : the known robot: a :class:`~mfid.robots.Robot`, robot name or URDF path (its URDF
        inertials, damping and friction are the known torque), or a :class:`~mfid.models.PhysicalModel` or
        its file (.json; an identified robot, friction included).
    frame : the payload frame: a frame or link name of the Pinocchio model (:func:`payload_frame`).
    consistent : True (default): the physically consistent fit (pseudo-inertia >= eps I, so mass > 0);
        False: weighted least squares only.
    mass_range : optional (lo, hi) [kg]: mass bounds of the consistent fit (and a plausibility flag).
    qdd_cutoff_hz, dt, decimate : preprocessing (:func:`mfid.signals.prepare_rows`).
    eps : LMI margin [kg, kg m^2].  solver_options : cvxpy options per solver.
    accept_run_disagreement : fit a multi-run log whose runs disagree anyway (warning) instead of raising.
    check_units_against_limits : refuse logs whose units look wrong against the URDF limits.

    Returns a :class:`PayloadResult` (``result.model``: the PhysicalModel of robot + payload).

    Raises RobotError (unknown frame, frame on the base), ModelError (a model without kinematics, bad
    mass_range), DatasetError (bad data, runs that disagree), ExcitationError (the log does not excite the
    payload's parameters), SolverError (the LMI fit failed).
    """
    rob, known, base_model, described = _known(robot_or_model)
    if rob.n != ds.n:
        raise MfidError(f"robot {rob.name} has {rob.n} joints but the dataset has {ds.n}")
    reg = PayloadRegressor(rob, frame)
    bounds_m = None
    if mass_range is not None:
        lo, hi = (float(v) for v in mass_range)
        if not 0 <= lo < hi:
            raise ModelError(f"payload mass_range must be (lo, hi) with 0 <= lo < hi [kg], got {mass_range!r}")
        bounds_m = np.array([[lo, hi]])
    require_excitation(ds, "method payload")
    q, qd, qdd, tau, notes, rows = prepare_rows(ds, qdd_cutoff_hz=qdd_cutoff_hz, dt=dt, decimate=decimate)
    if check_units_against_limits:
        raise_on_unit_findings(check_units(ds, rob), str(ds.path or "dataset"))
    t0 = time.perf_counter()
    residual = tau - known(q, qd, qdd)
    run_eqs = equations_by_run(reg, q, qd, qdd, residual, run_bounds(ds, rows))
    agreement = enforce_agreement(run_eqs, run_labels(ds), accept_run_disagreement, str(ds.path or "dataset"))
    eqs = sum_equations(run_eqs)
    names = {"base_indices": np.arange(10), "K": np.eye(10), "names": list(PAYLOAD_NAMES)}
    wls = WeightedLeastSquares().fit(eqs, names)
    est = wls
    if consistent:
        est = PhysicallyConsistentLeastSquares(1, eps=eps, mass_bounds=bounds_m, solver_options=solver_options,
                                               weighting=wls.sigma_).fit(eqs, names)
        phi = est.parameters_
    else:
        phi = wls.base_parameters_
    cov = wls.covariance_
    m, c, Ic = _body(phi) if phi[0] != 0 else (phi[0], np.full(3, np.nan), np.full(6, np.nan))
    dstd = _delta_std(phi, cov) if phi[0] > 0 else np.full(10, np.nan)
    eig_min = float(np.linalg.eigvalsh(pseudo_inertia(phi))[0])
    Icm = np.array([[Ic[0], Ic[1], Ic[3]], [Ic[1], Ic[2], Ic[4]], [Ic[3], Ic[4], Ic[5]]])
    result = PayloadResult(
        frame=reg.frame, joint=reg.joint, parameters=phi, covariance=cov, std=np.sqrt(np.diag(cov)),
        mass=float(m), mass_std=float(np.sqrt(cov[0, 0])), com=c, com_std=dstd[1:4], inertia_com=Ic,
        inertia_com_std=dstd[4:], principal_moments=np.linalg.eigvalsh(Icm), least_squares=wls.base_parameters_,
        consistent=bool(consistent), solver=getattr(est, "solver_", None), status=getattr(est, "status_", None),
        min_pseudo_inertia_eigenvalue=eig_min, residual_rms=np.asarray(est.residual_rms_),
        noise_sigma=np.asarray(wls.sigma_), condition_number=float(wls.condition_number_normalized_),
        samples=int(q.shape[0]), base=described,
        plausibility=_plausibility(reg.frame, m, float(np.sqrt(cov[0, 0])), c, Ic, eig_min, mass_range),
        run_agreement=None if agreement is None else agreement.to_dict())
    fit_s = time.perf_counter() - t0
    result.model = _payload_model(rob, base_model, reg, phi, result, notes, ds, fit_s)
    return result


def _payload_model(rob, base_model, reg, phi, result, notes, ds, fit_s) -> PhysicalModel:
    """The PhysicalModel of the known robot plus the payload (link j += T phi); its robot carries the payload
    (so plausibility against it judges the base, and the payload by its own check)."""
    sl = slice(10 * (reg.joint - 1), 10 * reg.joint)
    if base_model is not None:
        pi, names = base_model.parameters.copy(), list(base_model.parameter_names)
        spec, consistent = base_model.robot_spec, base_model.consistent
    else:
        terms = [t for t, v in (("viscous", rob.damping), ("coulomb", rob.coulomb)) if np.any(v != 0)]
        full = PhysicalRegressor(rob, friction=terms, armature=bool(np.any(rob.armature != 0)))
        pi, names = full.true_parameters(), list(full.parameter_names)
        spec, consistent = {"name": rob.reload_name, "end_effector": rob.end_effector_frame}, True
    pi[sl] += reg.T @ phi
    carrier = robot_with_payload(rob, reg.frame, phi) if phi[0] > 0 and result.min_pseudo_inertia_eigenvalue > 0 else rob
    info = {"method": "payload", "robot": rob.name, "samples": result.samples, "parameters": 10, "rank": 10,
            "condition_number": result.condition_number, "residual_rms": result.residual_rms.tolist(),
            "noise_sigma": result.noise_sigma.tolist(), "fit_time_s": fit_s,
            "dataset": None if ds.path is None else str(ds.path), "source": ds.meta.get("source"),
            "training_rmse": result.residual_rms.tolist(), "payload": result.to_dict(),
            "plausible": result.plausible, **notes}
    if result.run_agreement is not None:
        info["run_agreement"] = result.run_agreement
    return PhysicalModel(carrier, pi, names, robot_spec=spec, base=None, consistent=consistent and result.consistent,
                         coulomb_width=None if base_model is None else base_model.coulomb_width, info=info)


def identify_payload_model(ds: Dataset, method: str = "payload", *, frame: str | None = None, robot=None,
                           base_model=None, **options) -> PhysicalModel:
    """The ``METHODS["payload"]`` pipeline: :func:`identify_payload` of the dataset ``ds`` on ``base_model`` (a
    PhysicalModel or its file) or else ``robot`` (default ``ds.meta["robot"]``), with the payload on ``frame``
    and the other keyword ``options`` of :func:`identify_payload`; ``method`` must be "payload".  Returns
    ``result.model`` (robot + payload, the result in ``info["payload"]``).  Raises MfidError without a frame, with both robot and base_model, or
    without either; otherwise as :func:`identify_payload`."""
    if method != "payload":
        raise MfidError(f"unknown payload method {method!r}: expected 'payload'")
    if frame is None:
        raise MfidError("method 'payload' needs the payload's frame: give --frame NAME (a link or frame of the robot)")
    if robot is not None and base_model is not None:
        raise MfidError("method 'payload': give the known robot (--robot) or an identified model (--base-model), "
                        "not both")
    known = base_model if base_model is not None else (robot if robot is not None else ds.meta.get("robot"))
    if known is None:
        raise MfidError("method 'payload' needs the known robot: give --robot NAME, a URDF path, or --base-model "
                        "M.json (a model from `mfid identify --method physical`)")
    return identify_payload(ds, known, frame=frame, **options).model
