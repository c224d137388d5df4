"""Simulated runs on the black-box plant: excitation tracked by a joint PID (:func:`run_excitation`) and
closed-loop scenarios (:func:`run_scenario`), both through the one logging loop
(:func:`mfid.simulation.loop.simulate`).

The harness (not the controller) owns ground truth: it tunes the excitation controller's gains from
the URDF's nominal inertia at the start state, as an engineer would from a data sheet, solves the
start posture of task-space scenarios by inverse kinematics on the URDF, hands the true robot to
the model-based baselines ("ctc", "adaptive") only, and logs the simulator's true values as ``true_``
channels for analysis.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from mfid.control import JointPID, gains_from_inertia, random_fourier_trajectory
from mfid.control.excitation import FourierTrajectory
from mfid.control.scenarios import Scenario, get_scenario, make_controller
from mfid.errors import ControlError, MfidError
from mfid.plant import Noise, Plant
from mfid.robots import Robot, load_robot
from mfid.simulation.kinematics import end_effector_jacobians, inverse_kinematics
from mfid.simulation.loop import CLOCKS, simulate

__all__ = ["run_excitation", "ExcitationRun", "run_scenario", "ScenarioRun", "PostureSchedule", "scenario_description", "DIVERGED_ERROR", "check_positive"]

#: A run counts as diverged when the tracking error exceeds this (task [m] or joint [rad]).
DIVERGED_ERROR = 0.5


def check_positive(name, value):
    """Raise MfidError unless ``value`` is a finite positive number (``name``: the option, for the message).

    Parameters
    ----------
    name : the option's name (``"duration"`` -> ``--duration``).
    value : the number.
    """
    if not (np.isfinite(value) and value > 0):
        raise MfidError(f"--{name} must be a positive number, got {value}")


class _Tabulated:
    """A reference t -> (y, yd, ydd) (references whose ``vectorized`` attribute is true, and the
    excitation's Fourier series) evaluated once, vectorized, on the plant's clock (t_0 = 0,
    t_(k+1) = t_k + dt, accumulated as the plant does) and looked up there; other times are evaluated."""

    def __init__(self, reference, N: int, dt: float):
        grid, t = np.empty(N), 0.0
        for k in range(N):
            grid[k] = t
            t = t + dt
        self._ref, self._dt, self._grid = reference, dt, grid
        self._table = reference(grid)

    def __call__(self, t):
        k = int(round(t / self._dt))
        if 0 <= k < self._grid.size and self._grid[k] == t:
            return self._table[0][k], self._table[1][k], self._table[2][k]
        return self._ref(t)


@dataclass
class ExcitationRun:
    """Result of :func:`run_excitation`.

    Parameters
    ----------
    log : t (N,) [s]; q, qd, tau (measured), q_des (the reference), true_q, true_qd, true_qdd, true_tau
        (the applied torque) (N, n); x (N, m) (measured).
    trajectory : the tracked Fourier trajectory.
    gains : {"kp", "kd", "ki"}: the joint PID's gains, arrays (n,).
    steps : samples N.
    seconds_per_step : controller plus plant time per step [s] (wall clock, logging excluded).
    """

    log: dict
    trajectory: FourierTrajectory
    gains: dict
    steps: int
    seconds_per_step: float


def run_excitation(
    robot: Robot,
    *,
    duration: float,
    dt: float = 1e-3,
    noise: Noise | None = None,
    seed: int = 0,
    harmonics: int = 5,
    f_base: float = 0.1,
    max_velocity: float = 2.0,
    bandwidth_hz: float = 2.0,
    plant_kwargs: dict | None = None,
    trajectory=None,
) -> ExcitationRun:
    """Track a Fourier excitation (random, or the given `trajectory`) with a joint PID on the plant.

    Parameters
    ----------
    robot : the true arm.
    duration : seconds to simulate [s].
    dt : control and logging step [s].
    noise : measurement noise (default none).
    seed : seeds the random trajectory and the plant's noise.
    harmonics, f_base : harmonics and base frequency [Hz] of the random Fourier series.
    max_velocity : cap [rad/s] on the URDF velocity limits for the random excitation.
    bandwidth_hz : closed-loop bandwidth of the PID gains tuned from the URDF inertia [Hz].
    plant_kwargs : extra keyword arguments of :class:`~mfid.plant.Plant`.
    trajectory : a :class:`~mfid.control.excitation.FourierTrajectory` to track instead.

    Raises the plant's MfidError if the simulation fails.
    """
    rng_traj, _ = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(2))
    vel = np.minimum(robot.velocity_limit, max_velocity)
    traj = trajectory if trajectory is not None else random_fourier_trajectory(
        robot.lower, robot.upper, vel, rng=rng_traj, harmonics=harmonics, f_base=f_base)
    q0, qd0, _ = traj.evaluate(0.0)
    kp, kd, ki = gains_from_inertia(np.diag(robot.mass_matrix(q0)), bandwidth_hz=bandwidth_hz)
    plant = Plant(robot, dt=dt, q0=q0, qd0=qd0, noise=noise, seed=seed + 1, **(plant_kwargs or {}))
    N = int(round(duration / dt))
    ctrl = JointPID(_Tabulated(traj.evaluate, N, dt), kp, kd, ki, dt=dt, z_max=np.full(robot.n, 0.5))
    run = simulate(plant, ctrl, N, target=("q_des", robot.n), clock="wall")
    if run.error is not None:
        raise run.error
    log = run.log
    log["q_des"] = log.pop("target")
    return ExcitationRun(log, traj, {"kp": kp, "kd": kd, "ki": ki}, N,
                         (run.controller_seconds + run.plant_seconds) / max(run.timed_steps, 1))


class PostureSchedule:
    """A task-space controller whose null-space posture target follows ``posture(t)`` (t -> (q (n,), ...)):
    sets ``controller.q_null`` before each command; every other attribute is the controller's."""

    def __init__(self, controller, posture):
        self.__dict__["_inner"], self.__dict__["_posture"] = controller, posture

    def command(self, meas):
        self._inner.q_null = np.asarray(self._posture(meas.t)[0], dtype=float)
        return self._inner.command(meas)

    def __getattr__(self, name):
        return getattr(self._inner, name)


@dataclass
class ScenarioRun:
    """Result of :func:`run_scenario`: the scenario, the controller kind, ``log`` (dict of arrays,
    time-major: t (N,), q, qd, tau, true_q, true_qd, true_qdd, true_tau (N, n), x, true_x (N, m),
    target (N, m) = x_des or q_des, error (N, m) = target - true position, true_J_err (N,) when the
    controller estimates a Jacobian, rls_updated (N,) bool and tau_model (N, n) for MF-CTC),
    ``summary`` (dict, JSON-able), the controller and the plant (for inspection)."""

    scenario: Scenario
    kind: str
    log: dict
    summary: dict
    controller: object
    plant: Plant


def scenario_description(sc: Scenario) -> dict:
    """What a log's reader needs about its scenario: {"name", "robot", "text" (the description),
    "space", "duration" [s], "disturbance" (the callable's name or None), "payload_changes"
    ([{"t" [s], "mass" [kg]}]), "posture_excitation" (bool), "reference" (its ``to_dict()`` when it has one)}.

    ``sc``: the :class:`~mfid.control.scenarios.Scenario` the log was run under (an ExciteTaskScenario's
    posture sets "posture_excitation")."""
    ref = sc.reference if sc.reference is not None else sc.reference_factory
    return {
        "name": sc.name, "robot": sc.robot, "text": sc.description, "space": sc.space, "duration": sc.duration,
        "disturbance": None if sc.disturbance is None else getattr(sc.disturbance, "__name__", "callable"),
        "payload_changes": [] if sc.payload is None else [{"t": float(sc.payload[0]), "mass": float(sc.payload[1])}],
        "posture_excitation": getattr(sc, "posture", None) is not None,
        "reference": ref.to_dict() if hasattr(ref, "to_dict") else getattr(ref, "__name__", "callable"),
    }


def _rms(a, axis=0):
    return np.sqrt(np.mean(np.square(a), axis=axis))


def run_scenario(
    scenario,
    controller: str = "mfctc",
    *,
    seed: int = 0,
    duration: float | None = None,
    noise: Noise | None = None,
    payload="scenario",
    disturbance="scenario",
    gains=None,
    controller_options: dict | None = None,
    jacobian_error: bool = True,
    clock: str = "cpu",
    engine: str = "auto",
    plant_robot: Robot | None = None,
) -> ScenarioRun:
    """Run one closed-loop scenario.

    scenario : name or :class:`~mfid.control.scenarios.Scenario`.
    controller : one of ``CONTROLLER_KINDS`` ("pid", "pid-jac", "mfctc", "ctc", "adaptive").
    seed : seeds the measurement noise and the controller's perturbation phases / torque noise.
    duration [s] : default the scenario's.  noise : :class:`~mfid.plant.Noise` (default none).
    payload : "scenario", None (no change) or (t_change [s], mass [kg]).  disturbance :
    "scenario", None or a callable t -> (n,) [N m].  gains : gain-set name or (kp, ki, kd).
    controller_options : extra keyword arguments of the controller.
    clock : "cpu" or "wall" (below).
    jacobian_error : compute ``true_J_err`` (relative Frobenius error of the controller's J against
    the true J at the true q) after the run.
    engine : the plant's integration engine (:data:`mfid.plant.ENGINES`; default "auto").
    plant_robot : the arm the plant simulates (default the scenario's robot): e.g. an identified model
    as a Robot, to simulate it along the same reference (instruments of :mod:`mfid.estimators.instrumental`).

    A scenario with a ``posture`` schedule (:class:`~mfid.control.excite_task.ExciteTaskScenario`)
    sets the controller's null-space posture target ``q_null = posture(t)`` before every command.
    References and postures with a true ``vectorized`` attribute are evaluated once on the control grid.

    The tracking error is measured against the *true* position (no measurement noise).  A run
    that makes the plant state non-finite, or whose error exceeds ``DIVERGED_ERROR``, is
    reported with ``summary["diverged"] = True`` (the log is cut where the plant failed).
    Timing: ``controller_seconds_per_step`` (command() alone), ``plant_seconds_per_step``
    (plant.step alone) and their sum ``seconds_per_step``, over the steps after the first that compiled
    nothing; the first step and any later one during which numba compiled or loaded a kernel (a code path first
    taken there) are ``first_step_seconds`` (``compile_steps`` of them); logging is excluded.  ``clock="cpu"``
    (default) measures this thread's CPU time (``time.thread_time``, so
    other processes on a shared machine do not inflate the figures); ``"wall"`` uses
    ``time.perf_counter``.
    """
    if clock not in CLOCKS:
        raise ControlError(f"clock must be 'cpu' or 'wall', got {clock!r}")
    sc = get_scenario(scenario)
    if duration is not None:
        check_positive("duration", duration)
        sc = sc.replace(duration=float(duration))
    rob = load_robot(sc.robot) if plant_robot is None else plant_robot
    n, m = rob.n, (rob.m if sc.space == "task" else rob.n)
    if sc.q0 is not None:
        q0 = np.asarray(sc.q0, dtype=float)
        ref = sc.make_reference(rob.end_effector(q0))
    else:
        ref = sc.make_reference(None)
        q0 = inverse_kinematics(rob, ref(0.0)[0], sc.q_guess)
    x0 = rob.end_effector(q0)
    ctrl_seed, plant_seed = (int(s.generate_state(1)[0]) for s in np.random.SeedSequence(seed).spawn(2))
    pay = sc.payload if isinstance(payload, str) and payload == "scenario" else payload
    dist = sc.disturbance if isinstance(disturbance, str) and disturbance == "scenario" else disturbance
    limit = sc.torque_limit if sc.torque_limit is not None else "urdf"
    plant = Plant(rob, dt=sc.dt, q0=q0, noise=noise, seed=plant_seed, tau_dist=dist, payload=pay,
                  torque_limit=limit, engine=engine)
    N = int(round(sc.duration / sc.dt))
    if getattr(ref, "vectorized", False):
        ref = _Tabulated(ref, N + 1, sc.dt)
    ctrl = make_controller(controller, sc, robot=rob, reference=ref, x0=x0, seed=ctrl_seed, gains=gains,
                           truth=rob, **(controller_options or {}))
    if getattr(sc, "posture", None) is not None:
        posture = _Tabulated(sc.posture, N + 1, sc.dt) if getattr(sc.posture, "vectorized", False) else sc.posture
        ctrl = PostureSchedule(ctrl, posture)
    probes = {}
    if getattr(ctrl, "estimator", None) is not None and jacobian_error:
        probes["J"] = ((rob.m, n), lambda c: c.J)
    if hasattr(ctrl, "rls_updated"):
        probes["rls_updated"] = ((), lambda c: c.rls_updated)
        probes["tau_model"] = ((n,), lambda c: c.tau_model)

    def stop(k, c):
        if not np.all(np.abs(c.e) < 10 * DIVERGED_ERROR):
            return f"tracking error above {10 * DIVERGED_ERROR} at t = {k * sc.dt:.3f} s"
        return None

    run = simulate(plant, ctrl, N, target=("x_des", m), probes=probes, stop=stop, clock=clock)
    log, steps = run.log, run.steps
    Js = log.pop("J", None)
    if "rls_updated" in log:
        log["rls_updated"] = log["rls_updated"].astype(bool)
    if steps and ("true_x" not in log or Js is not None):  # ground truth of the whole run at once
        x_true, J_true = end_effector_jacobians(rob, log["true_q"])
        log.setdefault("true_x", x_true)
    if "true_x" not in log:
        log["true_x"] = np.zeros((0, rob.m))
    log["error"] = log["target"] - (log["true_x"] if sc.space == "task" else log["true_q"])
    if Js is not None and steps:
        log["true_J_err"] = np.linalg.norm(Js - J_true, axis=(1, 2)) / np.linalg.norm(J_true, axis=(1, 2))
    summary = _scenario_summary(sc, controller, log, rob, steps, run.timed_steps, run.controller_seconds,
                                run.plant_seconds, run.failure, seed, noise, pay, ctrl)
    summary["scenario_description"] = scenario_description(sc.replace(payload=pay, disturbance=dist))
    summary["first_step_seconds"] = run.first_step_seconds
    summary["compile_steps"] = run.compile_steps
    summary["timing_clock"] = "thread CPU time" if clock == "cpu" else "wall time"
    summary["plant_engine"] = plant.engine
    return ScenarioRun(sc, controller, log, summary, ctrl, plant)


def _scenario_summary(sc, kind, log, rob, steps, timed, t_ctrl, t_plant, failure, seed, noise, payload, ctrl) -> dict:
    err = log["error"]
    e_norm = np.linalg.norm(err, axis=1)
    warm = log["t"] >= sc.warmup
    steps_timed = max(timed, 1)  # the first step and any compiling one are timed apart
    diverged = failure is not None or (steps > 0 and float(e_norm.max()) > DIVERGED_ERROR)
    limit = np.broadcast_to(np.asarray(sc.torque_limit if sc.torque_limit is not None else rob.effort_limit,
                                       float), (rob.n,))
    s = {
        "scenario": sc.name,
        "robot": rob.name,
        "controller": kind,
        "space": sc.space,
        "units": "m" if sc.space == "task" else "rad",
        "n": rob.n,
        "seed": seed,
        "samples": steps,
        "duration": steps * sc.dt,
        "dt": sc.dt,
        "warmup": sc.warmup,
        "noise": None if noise is None else dataclasses.asdict(noise),
        "payload": None if payload is None else list(payload),
        "diverged": bool(diverged),
        "failure": failure,
        "tracking_rmse": _rms(err).tolist() if steps else None,
        "tracking_rmse_total": float(_rms(e_norm)) if steps else None,
        "tracking_rmse_after_warmup": _rms(err[warm]).tolist() if warm.any() else None,
        "tracking_rmse_total_after_warmup": float(_rms(e_norm[warm])) if warm.any() else None,
        "tracking_max_error": float(e_norm.max()) if steps else None,
        "tracking_max_error_after_warmup": float(e_norm[warm].max()) if warm.any() else None,
        "tau_rms": _rms(log["true_tau"]).tolist() if steps else None,
        "saturated_fraction": float(np.mean(np.any(np.abs(log["true_tau"]) >= limit * (1 - 1e-9), axis=1)))
        if steps else None,
        "controller_seconds_per_step": t_ctrl / steps_timed,
        "plant_seconds_per_step": t_plant / steps_timed,
        "seconds_per_step": (t_ctrl + t_plant) / steps_timed,
        "real_time_factor": sc.dt * steps_timed / max(t_ctrl + t_plant, 1e-12),
        "controller_real_time_factor": sc.dt * steps_timed / max(t_ctrl, 1e-12),
        "qdd": None,
    }
    if "true_J_err" in log and steps:
        je = log["true_J_err"]
        s["jacobian_error_median"] = float(np.median(je))
        s["jacobian_error_p90"] = float(np.percentile(je, 90))
        s["jacobian_error_median_after_warmup"] = float(np.median(je[warm])) if warm.any() else None
    if "rls_updated" in log:
        s["rls_update_fraction"] = float(np.mean(log["rls_updated"])) if steps else None
        s["rls_parameters"] = int(ctrl.regressor.p)
        s["learn_rows"] = getattr(ctrl, "learn_rows", None)  # equations per RLS update (None: the whole sample)
        rls = getattr(ctrl, "rls", None)
        if isinstance(getattr(rls, "lam", None), float):
            s["rls_lam_per_update"] = rls.lam
    return s


