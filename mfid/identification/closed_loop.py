"""Closed-loop (errors-in-variables) identification with known kinematics: IDIM-IV and DIDIM.

On a closed-loop log with noisy positions, least squares on ``tau = W(q, qd, qdd) beta`` is biased:
the noise sits in W (errors in variables) and the controller feeds it back into tau.  Both methods
here replay the experiment on a model (:class:`ExperimentReplay`: the robot carrying the current base
parameters and friction, the log's controller and reference, no noise) and use the noise-free
simulated regressor ``W_s``:

- ``"iv"`` (IDIM-IV, Janot, Vandanjon, Gautier 2014): ``beta = (W_s^T W)^-1 W_s^T tau``, iterated
  from the weighted least-squares estimate (:class:`mfid.estimators.instrumental.InstrumentalVariables`);
- ``"didim"`` (Gautier, Janot, Vandanjon 2013): Gauss-Newton on the torque error ``tau - tau_s(beta)``
  (:class:`mfid.estimators.didim.DirectInverseDynamics`).

Both covariances are the spectral sandwich by default (honest on filtered logs, where the textbook
formula is pessimistic; see :mod:`mfid.estimators.instrumental`).  Data and simulation pass the same preprocessing: qdd from qd
through the zero-phase filter at ``qdd_cutoff_hz`` (the log's qdd columns are not used: the simulated
log must be processed as the data are), or qd and qdd from q with ``derive="q"``.

The experiment is read from the log's metadata (as ``mfid collect`` writes it): a joint PID (``gains``
kp, kd, ki) tracking a Fourier ``trajectory`` (``controller = "excite"``), or a closed-loop
``scenario`` run by ``controller`` (``mfid.simulation.run_scenario`` with the log's ``seed``, the
scenario's own disturbance and payload change: known in simulation, not on a real robot); an ``excite-task``
scenario is rebuilt from the log's ``scenario_settings`` (its joint multi-sine, posture, start posture).
"""

from __future__ import annotations

import copy
import time
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from mfid.control import JointPID
from mfid.control.excitation import FourierTrajectory
from mfid.control.excite_task import MultiSine
from mfid.control.scenarios import get_scenario
from mfid.errors import DatasetError, MfidError, ModelError, SolverError
from mfid.estimators import WeightedLeastSquares
from mfid.estimators.didim import JACOBIANS, DirectInverseDynamics
from mfid.estimators.instrumental import InstrumentalVariables
from mfid.evaluation import torque_rmse
from mfid.identification import CLOSED_LOOP_METHODS  # the registry's names (the package defines them)
from mfid.identification.physical import (
    anchored_standard_parameters,
    fit_record,
    physical_regressor_for,
    reference_role,
    robot_for,
    with_plausibility,
)
from mfid.io import Dataset
from mfid.io.units_check import check_units, raise_on_unit_findings
from mfid.models.physical import PhysicalModel
from mfid.plant import Plant
from mfid.regressors import base_parameters
from mfid.regressors.friction import parse_friction
from mfid.robots import Robot
from mfid.robots.geometry import link_regions
from mfid.signals import prepare_rows
from mfid.signals.preprocess import QDD_CUTOFF_HZ, TRIM_TIME_CONSTANTS, derive_setting
from mfid.simulation import run_scenario, simulate
from mfid.simulation.excite import JointPathReference, resolve_scenario
from mfid.io.excitation_check import require_excitation

__all__ = ["IV_RESIDUAL_GROWTH", "CLOSED_LOOP_METHODS", "identify_closed_loop", "fit_closed_loop", "ClosedLoopFit", "ExperimentReplay", "CLOSED_LOOP_FRICTION",
           "PID_INTEGRAL_LIMIT", "DEFAULT_IV_ITERATIONS"]

#: friction terms the replayed plant can carry (viscous and Coulomb in the plant, the offset as a constant torque)
CLOSED_LOOP_FRICTION = ("viscous", "coulomb", "offset")
#: the integral clamp [rad s] of the excitation's joint PID (as :func:`mfid.simulation.run_excitation` sets it)
PID_INTEGRAL_LIMIT = 0.5
#: an IDIM-IV iteration whose torque residual RMS grows by more than this factor is discarded (and the iterations stop)
IV_RESIDUAL_GROWTH = 2.0
#: IDIM-IV iterations (simulation, instruments, IV fit) after the least-squares start
DEFAULT_IV_ITERATIONS = 3


class ExperimentReplay:
    """The experiment of a log replayed on a model: ``replay(beta) -> (q, qd, qdd, tau)`` on the data's rows.

    Parameters
    ----------
    ds : the log (its metadata describes the controller, module docstring).
    robot : the Robot of the log (kinematics and URDF inertials).
    reg : its PhysicalRegressor; base : the base-parameter reduction.
    prepare_options : keyword arguments of :func:`mfid.signals.prepare_rows`, as used on the data.

    ``model_robot(beta)`` is a copy of the robot whose standard parameters are the URDF's moved the least
    to reproduce beta (:func:`mfid.identification.physical.anchored_standard_parameters`), with the
    estimated viscous and Coulomb friction (not clipped at 0: the simulated torque must stay differentiable in
    beta, and a small negative estimate of a zero friction is harmless under feedback); the offset is a
    constant torque.  The replayed
    log is processed as the data (same preprocessing, same rows); None when the simulation failed.

    Raises DatasetError when the metadata describes no replayable experiment or the log holds several runs,
    ModelError for friction terms outside ``CLOSED_LOOP_FRICTION``.
    """

    def __init__(self, ds: Dataset, robot: Robot, reg, base, prepare_options: dict):
        bad = [k for k in reg.blocks if k not in ("inertial", *CLOSED_LOOP_FRICTION)]
        if bad:
            raise ModelError(f"friction term(s) {', '.join(bad)} cannot be simulated in the closed-loop replay: "
                             f"use terms of {', '.join(CLOSED_LOOP_FRICTION)}")
        meta = ds.meta
        self.ds, self.robot, self.reg, self.base = ds, robot, reg, base
        self.prepare_options = prepare_options
        self.reference_parameters = reg.true_parameters()
        self.steps = ds.N
        self.dt = meta.get("dt") or (float(np.median(np.diff(ds.t))) if ds.t is not None else None)
        if "gains" in meta and "trajectory" in meta:
            self.kind = "joint PID (the log's gains) on its Fourier trajectory"
            self._trajectory = FourierTrajectory.from_dict(meta["trajectory"])
            self._gains = [np.asarray(meta["gains"][k], dtype=float) for k in ("kp", "kd", "ki")]
            self._table = None
        elif "scenario" in meta and meta.get("controller"):
            self.kind = f"scenario {meta['scenario']} under {meta['controller']}"
            self._trajectory = None
        else:
            raise DatasetError(f"{ds.path or 'dataset'}: methods iv and didim replay the experiment, but the metadata "
                               "has neither gains + trajectory (mfid collect, controller excite) nor scenario + "
                               "controller: record the log with mfid collect, or use --method wls")
        if self.dt is None:
            raise DatasetError(f"{ds.path or 'dataset'}: no sample time (t or metadata dt) to replay the experiment")
        if len(ds.segments()) > 1:
            raise DatasetError(f"{ds.path or 'dataset'}: {len(ds.segments())} runs (trajectory column): methods iv and "
                               "didim replay one experiment; identify each run on its own, or use --method wls")
        self.simulations = 0
        self._scenario = None

    def _reference(self, t):
        """The trajectory at t [s], looked up on the plant's clock (sample k at round(t / dt)) once tabulated."""
        if self._table is None:
            self._table = self._trajectory.evaluate(np.cumsum(np.r_[0.0, np.full(self.steps, self.dt)]))
        k = int(round(t / self.dt))
        if 0 <= k <= self.steps:
            return self._table[0][k], self._table[1][k], self._table[2][k]
        return self._trajectory.evaluate(t)

    def model_robot(self, beta) -> tuple[Robot, np.ndarray]:
        """(robot copy carrying beta, offset torques (n,) [N m]) (class docstring).

        Parameters
        ----------
        beta : (r,) base parameters.
        """
        rob = copy.deepcopy(self.robot)
        pi = anchored_standard_parameters(self.base.K, beta, self.reference_parameters)
        for j in range(self.reg.n_links):
            rob.model.inertias[j + 1] = pin.Inertia.FromDynamicParameters(pi[10 * j: 10 * j + 10])
        blocks = self.reg.blocks
        rob.damping = pi[blocks["viscous"]].copy() if "viscous" in blocks else np.zeros(rob.n)
        rob.coulomb = pi[blocks["coulomb"]].copy() if "coulomb" in blocks else np.zeros(rob.n)
        offset = pi[blocks["offset"]] if "offset" in blocks else np.zeros(rob.n)
        return rob, offset

    def _log(self, beta):
        rob, offset = self.model_robot(beta)
        dist = (lambda t: -offset) if np.any(offset) else None  # M qdd + ... + f_0 = tau
        if self._trajectory is not None:
            q0, qd0, _ = self._trajectory.evaluate(0.0)
            plant = Plant(rob, dt=self.dt, q0=q0, qd0=qd0, tau_dist=dist)
            kp, kd, ki = self._gains
            ctrl = JointPID(self._reference, kp, kd, ki, dt=self.dt, z_max=np.full(rob.n, PID_INTEGRAL_LIMIT))
            run = simulate(plant, ctrl, self.steps, target=("q_des", rob.n), clock="wall")
            return None if run.error is not None or run.steps < self.steps else run.log
        meta = self.ds.meta
        if self._scenario is None:
            self._scenario = self.scenario()
        sc = self._scenario
        if dist is not None and sc.disturbance is not None:  # the scenario's known disturbance, plus the offset
            dist = (lambda t, d=sc.disturbance: np.asarray(d(t), dtype=float) - offset)
        run = run_scenario(sc, meta["controller"], seed=int(meta.get("seed", 0)),
                           duration=self.steps * self.dt, noise=None, jacobian_error=False, plant_robot=rob,
                           disturbance=dist if dist is not None else "scenario")
        return None if run.summary["diverged"] or run.log["t"].size < self.steps else run.log

    def scenario(self):
        """The log's scenario: a catalogue name (:func:`~mfid.control.scenarios.get_scenario`), or an ``excite-task``
        scenario rebuilt from the log's ``scenario_settings`` (its joint multi-sine, posture and start posture: the
        reference depends on the log's duration and seed, and a log may carry a variant of the family's path).

        Raises ControlError (an MfidError) for an unknown scenario or an unreadable multi-sine description."""
        meta = self.ds.meta
        settings = meta.get("scenario_settings") or {}
        ref = settings.get("reference")
        if not (isinstance(ref, dict) and ref.get("kind") == "joint-path"):
            return get_scenario(meta["scenario"])
        sc = resolve_scenario(meta["scenario"], self.robot, duration=float(settings.get("duration", self.steps * self.dt)),
                              seed=int(meta.get("seed", 0)))
        posture = settings.get("posture")
        return sc.replace(reference=JointPathReference(self.robot, MultiSine.from_dict(ref["joints"])),
                          posture=None if posture is None else MultiSine.from_dict(posture),
                          q0=tuple(float(v) for v in settings.get("q0", sc.q0)))

    def __call__(self, beta):
        """(q, qd, qdd, tau) (N, n) of the replay with base parameters ``beta`` (r,), on the data's rows, or None.

        Parameters
        ----------
        beta : (r,) base parameters.
        """
        self.simulations += 1
        try:
            log = self._log(np.asarray(beta, dtype=float))
        except (MfidError, np.linalg.LinAlgError):  # a controller's estimator failing numerically: a failed replay
            return None
        if log is None or not np.isfinite(log["tau"]).all():
            return None
        meta = {k: v for k, v in self.ds.meta.items() if k in ("dt", "tau_hold", "derive")}
        sim = Dataset.from_arrays(log["q"], log["qd"], log["tau"], t=self.ds.t if self.ds.t is not None else log["t"],
                                  meta=meta)
        q, qd, qdd, tau, _, _ = prepare_rows(sim, **self.prepare_options)
        return q, qd, qdd, tau


def identify_closed_loop(
    ds: Dataset,
    method: str = "iv",
    *,
    robot=None,
    friction="viscous,coulomb,offset",
    qdd_cutoff_hz: float = QDD_CUTOFF_HZ,
    dt: float | None = None,
    derive=None,
    iterations: int = DEFAULT_IV_ITERATIONS,
    jacobian: str = "regressor",
    max_iterations: int = 8,
    covariance: str = "spectral",
    base_states: int = 500,
    seed: int = 0,
    check_units_against_limits: bool = True,
) -> PhysicalModel:
    """Identify the base parameters of ``robot`` from a closed-loop log by IDIM-IV or DIDIM (module docstring).

    Parameters
    ----------
    ds : the log (metadata with the experiment's controller and reference).
    method : ``"iv"`` or ``"didim"``.
    robot : name, URDF path or Robot (default ``ds.meta["robot"]``).
    friction : friction columns, terms of ``CLOSED_LOOP_FRICTION``.
    qdd_cutoff_hz : zero-phase filter cutoff [Hz] for qdd (or for q with ``derive="q"``), data and replay alike.
    dt : sample time [s] for logs without t.
    derive : None or ``"q"`` (qd and qdd from q: position-only logs; :func:`mfid.signals.prepare_rows`).
    iterations : IDIM-IV iterations after the weighted least-squares start.
    jacobian : DIDIM's Jacobian, one of ``mfid.estimators.didim.JACOBIANS``.
    max_iterations : DIDIM's Gauss-Newton iterations at most.
    covariance : ``"spectral"`` (default, honest on filtered logs), ``"window"`` (spanning
        TRIM_TIME_CONSTANTS / qdd_cutoff_hz seconds), ``"joint"`` or ``"white"`` (:mod:`mfid.estimators.instrumental`).
    base_states, seed : the base-parameter QR's random states.
    check_units_against_limits : refuse logs whose units look wrong against the URDF (False skips).

    Returns a PhysicalModel (standard parameters anchored to the URDF, the base block with the estimator's
    covariance) whose info holds ``closed_loop`` (the replay, iterations, simulations, the start's estimate).

    Raises MfidError for an unknown method or a missing robot, DatasetError for a log without a replayable
    experiment, ModelError for unsupported friction, SolverError when the replay of the start fails,
    ExcitationError for unexcited parameters.
    """
    if method not in CLOSED_LOOP_METHODS:
        raise MfidError(f"unknown closed-loop method {method!r}: expected one of {', '.join(CLOSED_LOOP_METHODS)}")
    if jacobian not in JACOBIANS:
        raise MfidError(f"unknown DIDIM jacobian {jacobian!r}: expected one of {', '.join(JACOBIANS)}")
    if isinstance(iterations, bool) or not isinstance(iterations, (int, np.integer)) or iterations < 1:
        raise MfidError(f"iterations must be an integer >= 1, got {iterations!r}")
    rob = robot_for(robot, ds.meta, method)
    if rob.n != ds.n:
        raise MfidError(f"robot {rob.name} has {rob.n} joints but the dataset has {ds.n}")
    derive = derive_setting(ds, derive)
    require_excitation(ds, f"method {method}")
    if check_units_against_limits:
        raise_on_unit_findings(check_units(ds, rob), str(ds.path or "dataset"))
    t0 = time.perf_counter()
    reg = physical_regressor_for(rob, friction)
    base = base_parameters(reg, n_states=base_states, seed=seed)
    fit = fit_closed_loop(ds, method, rob, reg, base, qdd_cutoff_hz=qdd_cutoff_hz, dt=dt, derive=derive,
                          iterations=iterations, jacobian=jacobian, max_iterations=max_iterations,
                          covariance=covariance)
    est, replay, (q, qd, qdd, tau), notes, W = fit.estimator, fit.replay, fit.arrays, fit.notes, fit.W
    beta0, window, r = fit.start, fit.window, base.rank
    est.condition_number_ = float(np.linalg.cond(W))
    est.condition_number_normalized_ = float(np.linalg.cond(W / np.maximum(np.linalg.norm(W, axis=0), 1e-300)))
    pi = anchored_standard_parameters(base.K, est.base_parameters_, replay.reference_parameters)
    info = {
        "method": method,
        "robot": rob.name,
        "friction": list(parse_friction(friction)[0]),
        "samples": int(q.shape[0]),
        "parameters": reg.p,
        "rank": r,
        "condition_number": est.condition_number_,
        "condition_number_normalized": est.condition_number_normalized_,
        "residual_rms": est.residual_rms_.tolist(),
        "noise_sigma": est.sigma_.tolist(),
        "unmodelled_terms": reg.unmodelled_terms(),
        "dataset": None if ds.path is None else str(ds.path),
        "source": ds.meta.get("source"),
        "urdf_role": reference_role(ds),
        "closed_loop": {
            "replay": replay.kind, "simulations": replay.simulations, "start": "weighted least squares",
            "start_base_parameters": beta0.tolist(), "covariance": covariance, "covariance_window_samples": window,
            **({"iterations": fit.iterations} if method == "iv" else
               {"iterations": est.iterations_, "converged": est.converged_, "jacobian": jacobian,
                "cost_history": est.cost_history_}),
        },
        **notes,
    }
    if method == "iv" and fit.iterations < iterations:
        info["closed_loop"]["stopped"] = (f"iteration {fit.iterations + 1} failed (its replay diverged or its torque "
                                          f"residual grew more than {IV_RESIDUAL_GROWTH:g}x): the estimate of "
                                          f"iteration {fit.iterations} is kept")
    elif method == "didim" and not est.converged_:
        info["closed_loop"]["stopped"] = f"not converged within {max_iterations} Gauss-Newton iterations"
    info["fit_time_s"] = time.perf_counter() - t0
    if ds.qdd is not None:
        info["qdd"] = f"{notes.get('qdd')} (the log's qdd columns are not used: the replay is processed the same way)"
    base_info = fit_record(info, est, base, physical=False, prior_weight=None, prior_note=None, options=None,
                           com_bounds=None, selection=None)
    model = PhysicalModel(rob, pi, reg.parameter_names,
                          robot_spec={"name": rob.reload_name, "end_effector": rob.end_effector_frame},
                          base=base_info, consistent=False, info=info)
    return with_plausibility(model, torque_rmse(model, q, qd, qdd, tau), link_regions(rob))


def raise_replay_failed(replay: ExperimentReplay):
    """Raise SolverError: the replay of the start estimate failed.

    Parameters
    ----------
    replay : the experiment replay.
    """
    raise SolverError(f"the closed-loop replay ({replay.kind}) of the least-squares estimate failed (diverged): "
                      "the start is too far from the truth for this controller; use --method wls")


@dataclass
class ClosedLoopFit:
    """What :func:`fit_closed_loop` returns.

    Parameters
    ----------
    estimator : the fitted InstrumentalVariables or DirectInverseDynamics (base parameters ``theta_``).
    start : (r,) the weighted least-squares start; start_estimator : the WLS fit itself.
    replay : the ExperimentReplay (``replay.simulations`` counts the simulations).
    arrays : (q, qd, qdd, tau) (N, n) of the data as fitted; notes : the preprocessing notes.
    W : (N n, r) base regressor of the data; window : the covariance window [samples].
    iterations : IV iterations done (DIDIM: the estimator's ``iterations_``).
    """

    estimator: object
    start: np.ndarray
    start_estimator: object
    replay: ExperimentReplay
    arrays: tuple
    notes: dict
    W: np.ndarray
    window: int
    iterations: int


def fit_closed_loop(ds: Dataset, method: str, rob: Robot, reg, base, *, qdd_cutoff_hz: float = QDD_CUTOFF_HZ,
                    dt: float | None = None, derive=None, iterations: int = DEFAULT_IV_ITERATIONS,
                    jacobian: str = "regressor", max_iterations: int = 8, covariance: str = "window") -> ClosedLoopFit:
    """The fit of :func:`identify_closed_loop` on a given regressor and base reduction (for studies fitting many
    logs of one robot); parameters as there (``reg`` the PhysicalRegressor, ``base`` its base reduction).

    Parameters
    ----------
    ds, method, rob, reg, base, qdd_cutoff_hz, dt, derive, iterations, jacobian, max_iterations, covariance :
        see :func:`identify_closed_loop`.

    Raises as :func:`identify_closed_loop`.
    """
    data = ds.with_columns(qdd=None) if ds.qdd is not None else ds  # replay and data: one preprocessing
    options = {"qdd_cutoff_hz": qdd_cutoff_hz, "dt": dt, "derive": derive}
    q, qd, qdd, tau, notes, _ = prepare_rows(data, **options)
    replay = ExperimentReplay(ds, rob, reg, base, options)
    n, r = rob.n, base.rank

    def regressor(a, b, c):
        return base.restrict(reg.regressor(a, b, c)).reshape(-1, r)

    W, y = regressor(q, qd, qdd), tau.ravel()
    start = WeightedLeastSquares().fit(reg.joint_normal_equations(q, qd, qdd, tau), base)
    beta0 = np.asarray(start.base_parameters_, dtype=float)
    step = float(np.median(np.diff(ds.t))) if ds.t is not None else replay.dt
    window = max(1, int(np.ceil(TRIM_TIME_CONSTANTS / qdd_cutoff_hz / step)))
    done = 0
    if method == "iv":
        beta, est = beta0, None
        for _ in range(int(iterations)):
            sim = replay(beta)
            if sim is None:
                if est is None:
                    raise_replay_failed(replay)
                break
            Z = regressor(*sim[:3])
            new = InstrumentalVariables(covariance=covariance, window=window).fit(W, y, Z, joints=n)
            rms = float(np.sqrt(np.mean(new.residual_rms_**2)))
            previous = start if est is None else est
            if rms > IV_RESIDUAL_GROWTH * float(np.sqrt(np.mean(np.square(previous.residual_rms_)))):
                if est is None:
                    raise SolverError(f"IDIM-IV ran away from the least-squares start (torque residual RMS {rms:.3g} N m, "
                                      f"more than {IV_RESIDUAL_GROWTH:g}x the start's): the log does not excite the "
                                      "parameters enough for the closed-loop replay; use --method wls")
                break  # the iteration runs away (a poor start on a weakly exciting log): keep the last estimate
            est, est.instruments_ = new, Z
            beta, done = est.theta_, done + 1
    else:
        def simulate_torques(theta):
            sim = replay(theta)
            return None if sim is None else (sim[3].ravel(), regressor(*sim[:3]))

        est = DirectInverseDynamics(jacobian=jacobian, max_iterations=max_iterations, covariance=covariance,
                                    window=window).fit(y, simulate_torques, beta0, joints=n)
        done = est.iterations_
    return ClosedLoopFit(est, beta0, start, replay, (q, qd, qdd, tau), notes, W, window, done)
