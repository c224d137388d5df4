"""Validation of identified models on held-out data, and against URDF ground truth where known.

`evaluate(model, ds, robot=None)` returns a :class:`Validation` (``validate`` the same as a dict, the
``--json`` output of ``mfid validate``):
- torque RMSE and normalized RMSE (RMSE / RMS of the measured torque) per joint on the dataset;
- consistency of the model at the dataset's states: max asymmetry of M, fraction of states with M
  positive definite, relative skew residual ||N + N^T|| / ||dM/dt|| of N = dM/dt - 2C (dM/dt by
  central differences along qd);
- with a robot (Pinocchio ground truth): relative errors of M, C qd and G at the states, the
  torque RMSE of the robot's own model (the URDF/CAD reference) on the same data, and the parameter
  error: base-parameter error for physical models, for kinematics-free models on simulated logs (true_
  columns) the best-in-class error ``||P (theta - theta*)|| / ||theta*||`` with theta* the projection of
  the true dynamics onto the model's basis over the scored log's true states
  (:func:`mfid.best_in_class.parameter_error`; on the training log this is the training-states theta*).
States are the dataset's true_ columns when present (simulated logs), else the measured ones.
"""

from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass, field

import numpy as np

from mfid.best_in_class import parameter_error
from mfid.errors import ModelError
from mfid.io import Dataset
from mfid.models import ExtrapolationWarning, PhysicalModel
from mfid.models.base import RANGE_PADDING
from mfid.models.driven import TransmissionPhysicalModel
from mfid.regressors import PhysicalRegressor
from mfid.regressors.friction import DEFAULT_FRICTION
from mfid.plausibility import plausibility_report
from mfid.robots.transmission import load_transmission
from mfid.io.units_check import require_units
from mfid.signals import QDD_CUTOFF_HZ, prepare_rows

__all__ = ["validate", "evaluate", "Validation", "Consistency", "GroundTruthErrors", "PhysicalChecks", "Verdict",
           "consistency", "ground_truth_errors", "physical_checks", "torque_rmse", "extrapolation_share", "verdict",
           "MAX_STATES"]

#: states used for matrix-valued checks (evenly spaced over the log)
MAX_STATES = 2000
FD_STEP = 1e-6  # rad, for dM/dt


@dataclass
class Consistency:
    """Structure of a model at states.

    Parameters
    ----------
    M_max_asymmetry : max |M - M^T| [kg m^2].
    M_positive_definite_fraction : fraction of states with M positive definite.
    M_min_eigenvalue : smallest eigenvalue of sym(M) [kg m^2].
    skew_residual : ||N + N^T|| / ||dM/dt|| with N = dM/dt - 2C.
    """

    M_max_asymmetry: float
    M_positive_definite_fraction: float
    M_min_eigenvalue: float
    skew_residual: float


@dataclass
class GroundTruthErrors:
    """Relative errors against Pinocchio's model of the true robot.

    Parameters
    ----------
    M_error, Cqd_error, G_error : ||model - true|| / ||true|| of M, C qd and G over the states.
    note : what the comparison leaves out (a motor-side model against a robot without its transmission:
        M_error is then of the rigid-body part, M - N^T diag(I_a) N), or None.
    """

    M_error: float
    Cqd_error: float
    G_error: float
    note: str | None = None


@dataclass
class PhysicalChecks:
    """Physical consistency of a physical model, and its base parameters against the URDF's.

    Parameters
    ----------
    pseudo_inertia_min_eigenvalue : smallest pseudo-inertia eigenvalue over the links.
    links_physically_consistent : links whose pseudo-inertia is positive semidefinite (to -1e-9).
    links : number of links.
    base_parameter_error : ||beta - beta_true|| / ||beta_true|| (with the true robot), or None.
    nees : e^T Sigma^-1 e / r (with the true robot; NaN when Sigma is singular), or None.
    nees_note : why the NEES is undefined, or None.
    relative_std_percent_median : median %sigma of the base parameters, or None.
    """

    pseudo_inertia_min_eigenvalue: float
    links_physically_consistent: int
    links: int
    base_parameter_error: float | None = None
    nees: float | None = None
    nees_note: str | None = None
    relative_std_percent_median: float | None = None


def _without_none(obj) -> dict:
    return {k: v for k, v in dataclasses.asdict(obj).items() if v is not None}


@dataclass
class Validation:
    """Scores of a model on a dataset (:func:`evaluate`); ``to_dict()`` is :func:`validate`'s dict.

    Parameters
    ----------
    samples : samples scored.
    states : ``"true"`` (the dataset's true_ columns) or ``"measured"``: states of the matrix checks.
    torque_rmse : per-joint torque RMSE [N m].
    torque_nrmse : torque RMSE / RMS of the measured torque, per joint.
    torque_rms : per-joint RMS of the measured torque [N m].
    extrapolating : some states lie outside the model's training region.
    qdd : how qdd was obtained.
    consistency : :class:`Consistency` at the states.
    ground_truth : :class:`GroundTruthErrors` (with a robot), or None.
    urdf_torque_rmse : per-joint torque RMSE of the robot's own model (with a robot) [N m], or None.
    physical : :class:`PhysicalChecks` (physical models), or None.
    extrapolation_share : per joint, fraction of samples outside the model's padded training range (None when
        the model records no validity region).
    verdict : :class:`Verdict` (what to trust), or None.
    parameter_error : :meth:`mfid.best_in_class.ParameterError.to_dict` of a kinematics-free model (with a
        robot, on a simulated log): best-in-class error over the scored log's true states, or None.
    """

    samples: int
    states: str
    torque_rmse: list = field(metadata={"unit": "N m"})
    torque_nrmse: list = field(metadata={"unit": "1"})
    torque_rms: list = field(metadata={"unit": "N m"})
    extrapolating: bool
    qdd: str
    consistency: Consistency
    ground_truth: GroundTruthErrors | None = None
    urdf_torque_rmse: list | None = field(default=None, metadata={"unit": "N m"})
    physical: PhysicalChecks | None = None
    extrapolation_share: list | None = None
    verdict: "Verdict | None" = None
    parameter_error: dict | None = None

    @property
    def status(self) -> str:
        """``"extrapolating"`` when states leave the training region, else ``"ok"``."""
        return "extrapolating" if self.extrapolating else "ok"

    def to_dict(self) -> dict:
        """Plain dict (JSON-able): these fields, nested blocks as dicts, None ones left out."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if getattr(self, f.name) is not None}
        for name in ("consistency", "ground_truth", "physical"):
            if name in out:
                out[name] = _without_none(out[name])
        if "verdict" in out:
            out["verdict"] = self.verdict.to_dict()
        return out


@dataclass
class Verdict:
    """What to trust in a validation, as findings.

    Parameters
    ----------
    worse_than_zero : joints (numbered from 1) whose torque NRMSE exceeds 1 (worse than predicting zero).
    extrapolation_share : per joint, fraction of samples outside the training range (or None).
    M_positive_definite_fraction, M_min_eigenvalue : from :class:`Consistency` [1, kg m^2].
    solver, solver_status : the fit's solver and its status (from the model's info), or None.
    unit_warnings : :func:`mfid.io.units_check.check_units` findings on the scored data (empty from
        :func:`evaluate`, which refuses data with findings).
    plausibility : :meth:`mfid.plausibility.PlausibilityReport.to_dict` (physical models), or None.
    reference : how the URDF relates to the log ("reference" for real logs), or None.
    """

    worse_than_zero: list
    extrapolation_share: list | None
    M_positive_definite_fraction: float
    M_min_eigenvalue: float
    solver: str | None
    solver_status: str | None
    unit_warnings: list
    plausibility: dict | None = None
    reference: str | None = None

    @property
    def problems(self) -> list[str]:
        """One sentence per finding that should stop a user from trusting the model as it is."""
        out = [f"joint {j}: NRMSE above 1, worse than predicting zero torque" for j in self.worse_than_zero]
        if self.extrapolation_share is not None:
            out += [f"joint {j + 1}: {100 * s:.0f} % of the samples outside the training range"
                    for j, s in enumerate(self.extrapolation_share) if s > 0.05]
        if self.M_positive_definite_fraction < 1:
            out.append(f"M positive definite at only {100 * self.M_positive_definite_fraction:.1f} % of the states "
                       f"(min eigenvalue {self.M_min_eigenvalue:.3g} kg m^2)")
        if self.solver_status is not None and self.solver_status != "optimal":
            out.append(f"solver {self.solver} ended with status {self.solver_status!r}")
        out += [f"units: {w}" for w in self.unit_warnings]
        if self.plausibility is not None and not self.plausibility["plausible"]:
            out += [f"implausible: {f}" for f in self.plausibility["flags"]]
        return out

    @property
    def ok(self) -> bool:
        """True when there is no problem."""
        return not self.problems

    def to_dict(self) -> dict:
        """Plain dict (JSON-able) with ``ok`` and ``problems``."""
        return {**dataclasses.asdict(self), "ok": self.ok, "problems": self.problems}


def extrapolation_share(model, q) -> list | None:
    """Per joint, the fraction of states whose q_j leaves the model's padded training range
    [q_min - pad, q_max + pad] (pad = RANGE_PADDING x range, as the model's own check); None without a region.

    Parameters
    ----------
    model : an identified model.
    q : states (N, n) [rad].
    """
    region = getattr(model, "validity", None)
    if region is None:
        return None
    q = np.atleast_2d(np.asarray(q, dtype=float))
    pad = RANGE_PADDING * np.maximum(region.q_max - region.q_min, 1e-3)
    return np.mean((q < region.q_min - pad) | (q > region.q_max + pad), axis=0).tolist()


def verdict(model, v: "Validation", unit_warnings=(), plausibility=None, reference=None) -> Verdict:
    """The :class:`Verdict` of validation ``v`` of ``model``.

    Parameters
    ----------
    model : the model scored (its info gives the solver status).
    v : the :class:`Validation`.
    unit_warnings : unit findings (strings) on the scored data.
    plausibility : plausibility report dict (physical models), or None.
    reference : how the URDF relates to the log, or None.
    """
    info = model.info
    return Verdict(
        worse_than_zero=[j + 1 for j, e in enumerate(v.torque_nrmse) if e > 1.0],
        extrapolation_share=v.extrapolation_share,
        M_positive_definite_fraction=v.consistency.M_positive_definite_fraction,
        M_min_eigenvalue=v.consistency.M_min_eigenvalue,
        solver=info.get("solver"), solver_status=info.get("status"), unit_warnings=[str(w) for w in unit_warnings],
        plausibility=plausibility, reference=reference)


def torque_rmse(model, q, qd, qdd, tau) -> np.ndarray:
    """Per-joint RMS of tau - model.inverse_dynamics(q, qd, qdd) (n,) [N m] (extrapolation warnings silenced).

    Parameters
    ----------
    model : an identified model.
    q, qd, qdd : states (N, n) [rad, rad/s, rad/s^2].
    tau : measured torques (N, n) [N m].
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        err = tau - model.inverse_dynamics(q, qd, qdd)
    return np.sqrt(np.mean(err**2, axis=0))


def _rel(a, b) -> float:
    nb = np.linalg.norm(b)
    return float(np.linalg.norm(a - b) / nb) if nb > 0 else float(np.linalg.norm(a))


def consistency(model, q, qd) -> Consistency:
    """Symmetry, positive definiteness and the skew property of the model at states.

    Parameters
    ----------
    model : an identified model.
    q, qd : states (N, n) [rad, rad/s]; dM/dt by central differences along qd.
    """
    M = model.mass_matrix(q)
    asym = float(np.max(np.abs(M - np.swapaxes(M, 1, 2))))
    eig = np.linalg.eigvalsh(0.5 * (M + np.swapaxes(M, 1, 2)))[:, 0]
    Mdot = (model.mass_matrix(q + FD_STEP * qd) - model.mass_matrix(q - FD_STEP * qd)) / (2 * FD_STEP)
    N = Mdot - 2 * model.coriolis_matrix(q, qd)
    return Consistency(
        M_max_asymmetry=asym,
        M_positive_definite_fraction=float(np.mean(eig > 0)),
        M_min_eigenvalue=float(eig.min()),
        skew_residual=_rel(N + np.swapaxes(N, 1, 2), np.zeros_like(N)) / max(np.linalg.norm(Mdot), 1e-300),
    )


def ground_truth_errors(model, robot, q, qd, transmission=None) -> GroundTruthErrors:
    """Relative errors of M, C qd and G against the robot's Pinocchio model at states.

    For a motor-side model (:class:`~mfid.models.driven.TransmissionPhysicalModel`) the true M is
    M_robot + N^T diag(I_a) N of the true ``transmission``; without one, the model's rigid-body part
    (its M minus its own reflected rotor inertia) is compared with the robot's and ``note`` says so.

    Parameters
    ----------
    model : an identified model.
    robot : the true robot (:func:`mfid.load_robot`).
    q, qd : states (N, n) [rad, rad/s].
    transmission : the true Transmission behind the robot's joints, or None.
    """
    Cqd = np.einsum("nij,nj->ni", model.coriolis_matrix(q, qd), qd)
    Cqd_true = np.einsum("nij,nj->ni", robot.coriolis_matrix(q, qd), qd)
    M, M_true, note = model.mass_matrix(q), robot.mass_matrix(q), None
    if isinstance(model, TransmissionPhysicalModel):
        if transmission is not None:
            M_true = M_true + transmission.reflected_inertia()
        else:
            M = M - model.reflected_inertia()
            note = ("rigid-body part of M only (the model's M minus its reflected rotor inertia N^T I_a N): the robot "
                    "carries no transmission; pass the true one (transmission=, --transmission) for the whole M")
    return GroundTruthErrors(
        M_error=_rel(M, M_true),
        Cqd_error=_rel(Cqd, Cqd_true),
        G_error=_rel(model.gravity(q), robot.gravity(q)),
        note=note,
    )


def physical_checks(model, robot=None, transmission=None) -> PhysicalChecks:
    """Pseudo-inertia eigenvalues per link; with the true robot: base-parameter error against the URDF's
    true base parameters and the normalized estimation error squared e^T Sigma^-1 e / r (about 1 when the
    Cramér-Rao bound describes the error; Sigma is the fit's covariance).

    Parameters
    ----------
    model : a :class:`~mfid.models.PhysicalModel`.
    robot : the true robot, or None (pseudo-inertias only).
    transmission : for a motor-side model, the true Transmission (its motor friction and rotor inertia are
        part of the true base parameters); without one the base-parameter error and the NEES are left out
        (``nees_note`` says why).

    Raises ModelError when the model's parameters do not match the robot's regressor.
    """
    eig = model.pseudo_inertia_eigenvalues()
    out = PhysicalChecks(pseudo_inertia_min_eigenvalue=float(eig.min()),
                         links_physically_consistent=int(np.sum(eig.min(axis=1) >= -1e-9)), links=int(eig.shape[0]))
    if robot is not None and model.base is not None and isinstance(model, TransmissionPhysicalModel) and transmission is None:
        out.nees_note = ("no base-parameter error or NEES: the model's base parameters include motor friction and rotor "
                         "inertia, which the robot without a transmission does not have; pass the true transmission")
    elif robot is not None and model.base is not None:
        drive = {"transmission": transmission} if isinstance(model, TransmissionPhysicalModel) else {}
        reg = PhysicalRegressor(robot, friction=model.info.get("friction", DEFAULT_FRICTION), **drive)
        if reg.parameter_names != model.parameter_names:
            raise ModelError("the model's parameters do not match the robot's regressor: different robot or friction")
        K = np.asarray(model.base["K"], dtype=float)
        beta_true = K @ reg.true_parameters()
        beta = np.asarray(model.base["base_parameters"], dtype=float)
        e = beta - beta_true
        cov = np.asarray(model.base["covariance"], dtype=float)
        out.base_parameter_error = float(np.linalg.norm(e) / np.linalg.norm(beta_true))
        try:  # a noise-free OLS fit has RSS = 0 and so a zero covariance: no NEES then
            chol = np.linalg.cholesky(cov)
            z = np.linalg.solve(chol, e)
            out.nees = float(z @ z / e.size)
        except np.linalg.LinAlgError:
            out.nees = float("nan")
            out.nees_note = "covariance not positive definite (zero residual, e.g. noise-free data): NEES undefined"
        rel = np.asarray(model.base.get("relative_std_percent", []), dtype=float)
        if rel.size:
            out.relative_std_percent_median = float(np.median(rel[np.isfinite(rel)]))
    return out


def validate(model, ds: Dataset, robot=None, *, qdd_cutoff_hz: float = QDD_CUTOFF_HZ, dt: float | None = None,
             decimate=None, transmission=None) -> dict:
    """Score `model` on `ds` (module docstring); returns :func:`evaluate`'s result as a plain dict (JSON-able).

    Parameters model, ds, robot, qdd_cutoff_hz, dt, decimate, transmission and errors as :func:`evaluate`.
    """
    return evaluate(model, ds, robot, qdd_cutoff_hz=qdd_cutoff_hz, dt=dt, decimate=decimate,
                    transmission=transmission).to_dict()


def evaluate(model, ds: Dataset, robot=None, *, qdd_cutoff_hz: float = QDD_CUTOFF_HZ, dt: float | None = None,
             decimate=None, keep_series: bool = False, transmission=None) -> Validation:
    """Score `model` on `ds` (module docstring); returns a :class:`Validation`.

    Parameters
    ----------
    model : an identified model (:func:`mfid.identify`, :func:`mfid.load_model`).
    ds : held-out dataset.
    robot : the true robot for the ground-truth comparison, or None.
    qdd_cutoff_hz, dt, decimate : preprocessing (:func:`mfid.signals.prepare_rows`).
    transmission : the true transmission behind ``robot``'s joints, for a motor-side model's ground-truth
        comparison (a Transmission or what :func:`mfid.robots.transmission.load_transmission` takes, "urdf" for
        the robot URDF's ``<transmission>`` elements); without one M is compared on its rigid-body part and
        the base-parameter error is left out (:func:`ground_truth_errors`, :func:`physical_checks`).
    keep_series : keep the scored arrays as ``result.series`` (a dict, not in ``to_dict()``: t (N,) or None,
        q, qd, qdd, tau, predicted (N, n), the matrix-check states q_states (S, n)) for plots.

    The result's ``verdict`` (:class:`Verdict`) gathers joints worse than zero prediction, the
    extrapolation share per joint, M's positive definiteness, the fit's solver status, the unit check
    (passed: wrong units raise first) and, for physical models, the plausibility report against the URDF
    (named a reference, not ground truth, for logs with ``source = real``).

    Raises ModelError if the joint counts differ, DatasetError when the units look wrong
    (:func:`mfid.io.units_check.require_units`, with the robot's or the model's limits).
    """
    if model.n != ds.n:
        raise ModelError(f"the model has {model.n} joints but the dataset has {ds.n}")
    if robot is not None and isinstance(model, TransmissionPhysicalModel) and transmission is not None:
        transmission = load_transmission(transmission, robot)
    else:
        transmission = None
    require_units(ds, robot if robot is not None else getattr(model, "robot", None))
    q, qd, qdd, tau, notes, rows = prepare_rows(ds, qdd_cutoff_hz=qdd_cutoff_hz, dt=dt, decimate=decimate)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ExtrapolationWarning)
        pred = model.inverse_dynamics(q, qd, qdd)
    err = tau - pred
    rms = np.sqrt(np.mean(tau**2, axis=0))
    if robot is not None and robot.n != ds.n:
        raise ModelError(f"robot {robot.name} has {robot.n} joints but the dataset has {ds.n}")
    idx = np.linspace(0, q.shape[0] - 1, min(q.shape[0], MAX_STATES)).round().astype(int)
    if ds.has("true_q_1") and ds.has("true_qd_1"):
        qs = ds.true("q")[rows[idx]]
        qds = ds.true("qd")[rows[idx]]
        states = "true"
    else:
        qs, qds = q[idx], qd[idx]
        states = "measured"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ExtrapolationWarning)
        out = Validation(
            samples=int(q.shape[0]), states=states,
            torque_rmse=np.sqrt(np.mean(err**2, axis=0)).tolist(),
            torque_nrmse=(np.sqrt(np.mean(err**2, axis=0)) / np.where(rms > 0, rms, 1.0)).tolist(),
            torque_rms=rms.tolist(),
            extrapolating=any(issubclass(w.category, ExtrapolationWarning) for w in caught),
            qdd=notes["qdd"], consistency=consistency(model, qs, qds),
            physical=physical_checks(model, robot, transmission) if isinstance(model, PhysicalModel) else None)
        if robot is not None:
            out.ground_truth = ground_truth_errors(model, robot, qs, qds, transmission)
            ref = robot.inverse_dynamics(q, qd, qdd)
            out.urdf_torque_rmse = np.sqrt(np.mean((tau - ref) ** 2, axis=0)).tolist()
            if not isinstance(model, PhysicalModel) and ds.has("true_qdd_1"):
                out.parameter_error = parameter_error(model, ds, robot).to_dict()
        out.extrapolation_share = extrapolation_share(model, q)
    t = None if ds.t is None else ds.t[rows]
    report, reference = None, None
    if isinstance(model, PhysicalModel):
        reference = {"real": "URDF (reference: CAD values, not ground truth for a real robot)",
                     "simulated": "URDF (reference; ground truth only if the log was simulated from it)"}.get(
            ds.meta.get("source"), "URDF (reference; the log does not say whether it is real or simulated)")
        report = plausibility_report(model, reference=reference).to_dict()
    out.verdict = verdict(model, out, (), report, reference)
    if keep_series:
        out.series = {"t": t, "q": q, "qd": qd, "qdd": qdd, "tau": tau, "predicted": pred, "q_states": qs}
    return out
