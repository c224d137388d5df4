"""Data collection harness: run a controller against the black-box plant and log a Dataset.

The harness (not the controller) owns ground truth: it tunes the excitation controller's gains from
the URDF's nominal inertia at the start state, as an engineer would from a data sheet, solves the
start posture of task-space scenarios by inverse kinematics on the URDF, hands the true robot to
the model-based baselines ("ctc", "adaptive") only, and writes the simulator's true values into
`true_` columns for analysis.  Logged channels are what a real robot gives: measured q, qd, the
applied torque tau (with noise), the end-effector position x, and qdd from central differences of
the measured qd (low-pass filtered when qd is noisy).

Closed-loop scenarios (:mod:`mfid.control.scenarios`) run through :func:`run_scenario`, which
returns the log arrays and a summary (tracking RMSE over the whole run and after the warm-up,
maximum error, torque RMS, Jacobian-estimate error against the truth, RLS update fraction, and
compute time per control step for the controller alone, the plant alone, and both).
:func:`seed_sweep` and :func:`benchmark_closed_loop` are the long runs of the validation scripts.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import numpy as np

from mfid._version import __version__
from mfid.control import JointPID, gains_from_inertia, random_fourier_trajectory
from mfid.control.jacobian import ControlError
from mfid.control.scenarios import CONTROLLER_KINDS, Scenario, get_scenario, make_controller
from mfid.errors import MfidError
from mfid.io import Dataset
from mfid.io.dataset import TAU_HOLD_META
from mfid.plant import Noise, Plant
from mfid.robots import Robot, load_robot
from mfid.signals import accelerations

__all__ = [
    "collect",
    "run_excitation",
    "run_scenario",
    "ScenarioRun",
    "seed_sweep",
    "benchmark_closed_loop",
    "inverse_kinematics",
    "format_collect_summary",
    "CONTROLLERS",
    "DEFAULT_SCENARIO",
    "NOISY",
    "NOISY_MFCTC_OPTIONS",
]

CONTROLLERS = ("excite",) + CONTROLLER_KINDS
#: Scenario used by `collect` for a closed-loop controller when none is named, per robot.
DEFAULT_SCENARIO = {"planar2": "paper-b", "ur5": "ur5-task", "panda": "panda-task"}
#: Measurement noise of the "noisy" runs (seed sweeps): q [rad], qd [rad/s], tau [N m], x [m].
NOISY = Noise(q=1e-5, qd=1e-3, tau=0.01, x=1e-5)
#: MF-CTC settings for noisy measurements (measured on 10 seeds of paper-b with NOISY: median RMSE
#: after warm-up 0.44 mm instead of 4.6 mm with the paper's consecutive pairs): Jacobian pairs 10
#: steps apart with a matching Tikhonov weight, regression signals low-passed at 50 Hz.
NOISY_MFCTC_OPTIONS = {"jacobian_options": {"lag": 10, "mu": 1e-7}, "regression_cutoff_hz": 50.0}
#: A run counts as diverged when the tracking error exceeds this (task [m] or joint [rad]).
DIVERGED_ERROR = 0.5
#: qdd cutoff used when q or qd is noisy [Hz]: 40x the highest harmonic of the default excitation (the
#: closed loop moves faster than the reference: at 5 Hz the fitted parameters were 20x worse on planar2)
NOISY_QDD_CUTOFF_HZ = 20.0


def _check_positive(name, value):
    if not (np.isfinite(value) and value > 0):
        raise MfidError(f"--{name} must be a positive number, got {value}")


class _Tabulated:
    """A reference t -> (q, qd, qdd) evaluated once, vectorized, on the plant's clock (t_0 = 0,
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
):
    """Track a Fourier excitation (random, or the given `trajectory`) with joint PID on the plant.

    max_velocity [rad/s] caps the URDF velocity limits for the random excitation.
    Returns a dict of arrays: t (N,), q, qd, tau (measured), q_des, x, and true_q, true_qd,
    true_qdd, true_tau (applied torque) (N, n); plus the trajectory and the gains.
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
    n, m = robot.n, robot.m
    log = {k: np.empty((N, n)) for k in ("q", "qd", "tau", "q_des", "true_q", "true_qd", "true_qdd", "true_tau")}
    log["x"] = np.empty((N, m))
    log["t"] = np.arange(N) * dt
    meas = plant.measure()
    gt = plant.ground_truth
    t0 = time.perf_counter()
    for k in range(N):
        # sample k: the state measured at t_k and the torque applied over [t_k, t_k + dt)
        log["q"][k], log["qd"][k], log["x"][k] = meas.q, meas.qd, meas.x
        log["true_q"][k], log["true_qd"][k] = gt.q, gt.qd
        tau = ctrl.command(meas)
        log["q_des"][k] = ctrl.q_des
        meas = plant.step(tau)
        log["tau"][k] = meas.tau
        log["true_tau"][k] = gt.tau_applied
        log["true_qdd"][k] = gt.qdd
    elapsed = time.perf_counter() - t0
    return {"log": log, "trajectory": traj, "gains": {"kp": kp, "kd": kd, "ki": ki},
            "seconds_per_step": elapsed / N, "steps": N}



def inverse_kinematics(robot: Robot, x_target, q_guess=None, *, tol: float = 1e-10, max_iter: int = 200) -> np.ndarray:
    """Joint position (n,) [rad] with ``robot.end_effector(q) = x_target`` (m,) [m], by damped
    Newton steps from ``q_guess`` (default zeros) on the URDF kinematics (harness side: uses the
    robot model).  Raises ControlError if the target is not reached within ``tol`` [m]."""
    x_target = np.asarray(x_target, dtype=float)
    q = np.zeros(robot.n) if q_guess is None else np.array(q_guess, dtype=float)
    if x_target.shape != (robot.m,) or q.shape != (robot.n,):
        raise ControlError(f"inverse_kinematics: target must be ({robot.m},) and q_guess ({robot.n},), "
                           f"got {x_target.shape} and {q.shape}")
    err = np.inf
    for _ in range(max_iter):
        e = x_target - robot.end_effector(q)
        err = float(np.linalg.norm(e))
        if err < tol:
            return q
        J = robot.jacobian(q)
        q = q + J.T @ np.linalg.solve(J @ J.T + 1e-8 * np.eye(robot.m), e)
    raise ControlError(f"inverse_kinematics: {robot.name} cannot reach {x_target.tolist()} from {q_guess} "
                       f"(remaining error {err:.3g} m): the target is outside the workspace or q_guess is poor")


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
) -> ScenarioRun:
    """Run one closed-loop scenario (name or :class:`~mfid.control.scenarios.Scenario`).

    controller : one of ``CONTROLLER_KINDS`` ("pid", "pid-jac", "mfctc", "ctc", "adaptive").
    seed : seeds the measurement noise and the controller's perturbation phases / torque noise.
    duration [s] : default the scenario's.  noise : :class:`~mfid.plant.Noise` (default none).
    payload : "scenario", None (no change) or (t_change [s], mass [kg]).  disturbance :
    "scenario", None or a callable t -> (n,) [N m].  gains : gain-set name or (kp, ki, kd).
    controller_options : extra keyword arguments of the controller.
    jacobian_error : compute ``true_J_err`` (relative Frobenius error of the controller's J against
    the true J at the true q) after the run.
    engine : the plant's integration engine (:data:`mfid.plant.ENGINES`; default "auto").

    The tracking error is measured against the *true* position (no measurement noise).  A run
    that makes the plant state non-finite, or whose error exceeds ``DIVERGED_ERROR``, is
    reported with ``summary["diverged"] = True`` (the log is cut where the plant failed).
    Timing: ``controller_seconds_per_step`` (command() alone), ``plant_seconds_per_step``
    (plant.step alone) and their sum ``seconds_per_step``; logging is excluded.  ``clock="cpu"``
    (default) measures this thread's CPU time (``time.thread_time``, about 1 us per reading, so
    other processes on a shared machine do not inflate the figures); ``"wall"`` uses
    ``time.perf_counter``.
    """
    if clock not in ("cpu", "wall"):
        raise ControlError(f"clock must be 'cpu' or 'wall', got {clock!r}")
    sc = get_scenario(scenario)
    if duration is not None:
        _check_positive("duration", duration)
        sc = sc.replace(duration=float(duration))
    rob = load_robot(sc.robot)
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
    ctrl = make_controller(controller, sc, robot=rob, reference=ref, x0=x0, seed=ctrl_seed, gains=gains,
                           truth=rob, **(controller_options or {}))
    N = int(round(sc.duration / sc.dt))
    log = {k: np.zeros((N, n)) for k in ("q", "qd", "tau", "true_q", "true_qd", "true_qdd", "true_tau")}
    log["x"] = np.zeros((N, rob.m))
    log["target"] = np.zeros((N, m))
    has_J = getattr(ctrl, "estimator", None) is not None
    is_mfctc = hasattr(ctrl, "rls_updated")
    Js = np.zeros((N, rob.m, n)) if has_J and jacobian_error else None
    if is_mfctc:
        log["rls_updated"] = np.zeros(N, dtype=bool)
        log["tau_model"] = np.zeros((N, n))
    gt = plant.ground_truth
    meas = plant.measure()
    pc = time.thread_time if clock == "cpu" else time.perf_counter
    t_ctrl = t_plant = 0.0
    steps, failure = N, None
    for k in range(N):
        # sample k: the state measured at t_k and the torque applied over [t_k, t_k + dt)
        log["q"][k], log["qd"][k], log["x"][k] = meas.q, meas.qd, meas.x
        log["true_q"][k], log["true_qd"][k] = gt.q, gt.qd
        a = pc()
        tau = ctrl.command(meas)
        b = pc()
        try:
            meas = plant.step(tau)
        except MfidError as exc:
            steps, failure = k, str(exc)
            break
        t_plant += pc() - b
        t_ctrl += b - a
        log["target"][k] = ctrl.x_des
        log["tau"][k] = meas.tau
        log["true_tau"][k] = gt.tau_applied
        log["true_qdd"][k] = gt.qdd
        if Js is not None:
            Js[k] = ctrl.J
        if is_mfctc:
            log["rls_updated"][k] = ctrl.rls_updated
            log["tau_model"][k] = ctrl.tau_model
        if k % 100 == 0 and not np.all(np.abs(ctrl.e) < 10 * DIVERGED_ERROR):
            steps, failure = k + 1, f"tracking error above {10 * DIVERGED_ERROR} at t = {k * sc.dt:.3f} s"
            break
    if steps < N:
        log = {key: v[:steps] for key, v in log.items()}
        Js = None if Js is None else Js[:steps]
    log["t"] = np.arange(steps) * sc.dt
    log["true_x"] = rob.end_effector(log["true_q"]) if steps else np.zeros((0, rob.m))
    log["error"] = log["target"] - (log["true_x"] if sc.space == "task" else log["true_q"])
    if Js is not None and steps:
        J_true = rob.jacobian(log["true_q"])
        log["true_J_err"] = np.linalg.norm(Js - J_true, axis=(1, 2)) / np.linalg.norm(J_true, axis=(1, 2))
    summary = _scenario_summary(sc, controller, log, rob, steps, N, t_ctrl, t_plant, failure, seed, noise, pay,
                                ctrl)
    summary["timing_clock"] = "thread CPU time" if clock == "cpu" else "wall time"
    summary["plant_engine"] = plant.engine
    return ScenarioRun(sc, controller, log, summary, ctrl, plant)


def _scenario_summary(sc, kind, log, rob, steps, N, t_ctrl, t_plant, failure, seed, noise, payload, ctrl) -> dict:
    err = log["error"]
    e_norm = np.linalg.norm(err, axis=1)
    warm = log["t"] >= sc.warmup
    steps_timed = max(steps, 1)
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
    return s


def seed_sweep(scenario="paper-b", controller: str = "mfctc", seeds=range(50), *, noise: Noise | None = NOISY,
               **run_options) -> dict:
    """Run ``scenario`` for every seed (with measurement ``noise``, default ``NOISY``) and collect
    the divergence flags and tracking RMSEs.  ``run_options`` go to :func:`run_scenario` (e.g.
    ``payload=(5.0, 0.5)``, ``controller_options=NOISY_MFCTC_OPTIONS``).  Returns {"seeds",
    "diverged" (list of bool), "rmse_after_warmup" (list), "max_error" (list), "n_diverged",
    "worst_rmse_after_warmup", "median_rmse_after_warmup"}: the long run of the validation
    scripts (50 seeds of paper-b with MF-CTC: 207 s on this machine)."""
    out = {"scenario": get_scenario(scenario).name, "controller": controller, "seeds": [], "diverged": [],
           "rmse_after_warmup": [], "max_error": []}
    for sd in seeds:
        run = run_scenario(scenario, controller, seed=int(sd), noise=noise, jacobian_error=False, **run_options)
        sm = run.summary
        out["seeds"].append(int(sd))
        out["diverged"].append(sm["diverged"])
        out["rmse_after_warmup"].append(sm["tracking_rmse_total_after_warmup"])
        out["max_error"].append(sm["tracking_max_error"])
    ok = [r for r, d in zip(out["rmse_after_warmup"], out["diverged"]) if not d and r is not None]
    out["n_diverged"] = int(sum(out["diverged"]))
    out["worst_rmse_after_warmup"] = max(ok) if ok else None
    out["median_rmse_after_warmup"] = float(np.median(ok)) if ok else None
    return out


def benchmark_closed_loop(cases=(("paper-b", "pid-jac"), ("paper-b", "mfctc"), ("panda-task", "pid-jac"),
                                 ("panda-task", "mfctc")), *, duration: float = 2.0, repeats: int = 3,
                          seed: int = 0, clock: str = "cpu") -> list[dict]:
    """Time closed loops: per case (scenario, controller[, plant engine]) the best of ``repeats`` runs
    of ``duration`` seconds.  Returns rows {scenario, robot, controller, engine, controller_ms_per_step,
    plant_ms_per_step, total_ms_per_step, real_time_factor, controller_real_time_factor}
    (milliseconds per 1 ms control step).  Each case first runs 50 ms untimed (compilation).
    (The MF-CTC's RLS runs its BLAS calls single-threaded by itself; ``OPENBLAS_NUM_THREADS=1``
    changes nothing else measurable here.)"""
    rows = []
    for case in cases:
        name, kind, engine = (*case, "auto") if len(case) == 2 else case
        # warm-up: compiled kernels are compiled (or loaded from the cache) on their first call
        run_scenario(name, kind, seed=seed, duration=0.05, jacobian_error=False, engine=engine)
        best = None
        for _ in range(repeats):
            sm = run_scenario(name, kind, seed=seed, duration=duration, jacobian_error=False, clock=clock,
                              engine=engine).summary
            if best is None or sm["seconds_per_step"] < best["seconds_per_step"]:
                best = sm
        rows.append({
            "scenario": best["scenario"], "robot": best["robot"], "controller": kind,
            "engine": best["plant_engine"],
            "controller_ms_per_step": 1e3 * best["controller_seconds_per_step"],
            "plant_ms_per_step": 1e3 * best["plant_seconds_per_step"],
            "total_ms_per_step": 1e3 * best["seconds_per_step"],
            "real_time_factor": best["real_time_factor"],
            "controller_real_time_factor": best["controller_real_time_factor"],
        })
    return rows


def collect(
    robot="planar2",
    controller: str = "excite",
    *,
    scenario=None,
    duration: float = 10.0,
    dt: float = 1e-3,
    noise_q: float = 0.0,
    noise_qd: float = 0.0,
    noise_tau: float = 0.0,
    noise_x: float = 0.0,
    seed: int = 0,
    qdd_cutoff_hz: float | None = "auto",
    optimize: bool = False,
    **excitation_kwargs,
):
    """Simulate `robot` (name, URDF path or Robot) under `controller` and return (Dataset, summary).

    controller : "excite" (Fourier excitation tracked by a joint PID) or a closed-loop kind of
    ``CONTROLLER_KINDS`` ("pid", "pid-jac", "mfctc", "ctc", "adaptive") run on ``scenario`` (a
    name of :mod:`mfid.control.scenarios`; default ``DEFAULT_SCENARIO[robot]``).
    qdd is differentiated from the measured qd: plain central differences when q and qd are
    noise-free, else after a zero-phase Butterworth at `qdd_cutoff_hz` ("auto": 20 Hz).
    The summary holds tracking RMSE per joint (or task axis), the maximum error, torque RMS and
    compute time; closed-loop runs add the keys of :func:`run_scenario`.
    Extra keyword arguments go to the excitation (``excite`` only; unknown ones raise TypeError).
    """
    if controller not in CONTROLLERS:
        raise MfidError(f"unknown controller '{controller}': expected one of {', '.join(CONTROLLERS)}")
    _check_positive("duration", duration)
    _check_positive("dt", dt)
    if duration < 10 * dt:
        raise MfidError(f"--duration {duration} s is shorter than 10 steps of --dt {dt} s")
    if controller != "excite":
        if excitation_kwargs:
            raise TypeError(f"collect() got unexpected keyword arguments {sorted(excitation_kwargs)} "
                            f"for controller '{controller}'")
        return _collect_closed_loop(robot, controller, scenario, duration, dt, noise_q, noise_qd, noise_tau,
                                    noise_x, seed, qdd_cutoff_hz)
    if scenario is not None:
        raise MfidError(f"--scenario {scenario} needs a closed-loop controller ({', '.join(CONTROLLER_KINDS)}); "
                        "'excite' tracks a random Fourier trajectory")
    rob = robot if isinstance(robot, Robot) else load_robot(robot)
    noise = Noise(q=noise_q, qd=noise_qd, tau=noise_tau, x=noise_x)
    design = None
    if optimize:
        from mfid.excitation_design import optimize_excitation

        traj, design = optimize_excitation(rob, seed=seed, starts=2, max_iter=30)
        excitation_kwargs["trajectory"] = traj
    run = run_excitation(rob, duration=duration, dt=dt, noise=noise, seed=seed, **excitation_kwargs)
    log = run["log"]
    qdd, qdd_method = _qdd(log, noise_q, noise_qd, qdd_cutoff_hz)
    extra = {}
    for block in ("true_q", "true_qd", "true_qdd", "true_tau"):
        for j in range(rob.n):
            extra[f"{block}_{j + 1}"] = log[block][:, j]
    meta = {
        "robot": rob.reload_name,
        "n": rob.n,
        "joint_names": rob.joint_names,
        "dt": dt,
        "source": "simulated",
        "controller": controller,
        "noise": {"q": noise_q, "qd": noise_qd, "tau": noise_tau, "x": noise_x},
        "seed": seed,
        "qdd": qdd_method,
        TAU_HOLD_META: "zoh",
        "trajectory": run["trajectory"].to_dict(),
        "gains": {k: v.tolist() for k, v in run["gains"].items()},
        "mfid_version": __version__,
    }
    if design is not None:
        meta["excitation_design"] = {k: v for k, v in design.items() if k != "runs"}
    ds = Dataset.from_arrays(t=log["t"], q=log["q"], qd=log["qd"], qdd=qdd, tau=log["tau"], x=log["x"],
                             q_des=log["q_des"], extra=extra, meta=meta)
    err = log["q_des"] - log["true_q"]
    summary = {
        "robot": meta["robot"],
        "controller": controller,
        "n": rob.n,
        "samples": run["steps"],
        "duration": run["steps"] * dt,
        "tracking_rmse": np.sqrt(np.mean(err**2, axis=0)).tolist(),
        "tracking_max_error": float(np.max(np.abs(err))),
        "tau_rms": np.sqrt(np.mean(log["true_tau"] ** 2, axis=0)).tolist(),
        "saturated_fraction": float(np.mean(np.any(
            np.isclose(np.abs(log["true_tau"]), rob.effort_limit), axis=1))),
        "q_range": [log["true_q"].min(axis=0).tolist(), log["true_q"].max(axis=0).tolist()],
        "seconds_per_step": run["seconds_per_step"],
        "real_time_factor": dt / run["seconds_per_step"],
        "qdd": qdd_method,
    }
    if design is not None:
        summary["excitation_design"] = design
    return ds, summary


def _qdd(log, noise_q, noise_qd, qdd_cutoff_hz):
    noisy = noise_q > 0 or noise_qd > 0
    cutoff = (NOISY_QDD_CUTOFF_HZ if noisy else None) if qdd_cutoff_hz == "auto" else qdd_cutoff_hz
    return accelerations(log["qd"], log["t"], cutoff_hz=cutoff)


def _collect_closed_loop(robot, controller, scenario, duration, dt, noise_q, noise_qd, noise_tau, noise_x, seed,
                         qdd_cutoff_hz):
    name = robot.name if isinstance(robot, Robot) else str(robot)
    if scenario is None:
        if name not in DEFAULT_SCENARIO:
            raise MfidError(f"robot {name} has no default scenario for controller '{controller}': pass --scenario "
                            f"(one of {', '.join(_scenario_list())})")
        scenario = DEFAULT_SCENARIO[name]
    try:
        sc = get_scenario(scenario)
    except ControlError as exc:
        raise MfidError(str(exc)) from None
    if sc.robot != name:
        raise MfidError(f"--scenario {sc.name} is for robot {sc.robot}, not {name}")
    if dt != sc.dt:
        sc = sc.replace(dt=float(dt))
    noise = Noise(q=noise_q, qd=noise_qd, tau=noise_tau, x=noise_x)
    run = run_scenario(sc, controller, seed=seed, duration=duration, noise=noise)
    log, rob = run.log, load_robot(sc.robot)
    if run.summary["samples"] < 10:
        raise MfidError(f"controller '{controller}' diverged on {sc.name} within {run.summary['samples']} steps "
                        f"({run.summary['failure']})")
    qdd, qdd_method = _qdd(log, noise_q, noise_qd, qdd_cutoff_hz)
    extra = {}
    for block in ("true_q", "true_qd", "true_qdd", "true_tau", "true_x"):
        extra[block] = log[block]
    if "true_J_err" in log:
        extra["true_J_err"] = log["true_J_err"]
    if "rls_updated" in log:
        extra["rls_updated"] = log["rls_updated"].astype(float)
        extra["tau_model"] = log["tau_model"]
    targets = {"x_des": log["target"]} if sc.space == "task" else {"q_des": log["target"]}
    meta = {
        "robot": rob.reload_name,
        "n": rob.n,
        "joint_names": rob.joint_names,
        "dt": sc.dt,
        "source": "simulated",
        "controller": controller,
        "scenario": sc.name,
        "scenario_settings": sc.describe(),
        "noise": {"q": noise_q, "qd": noise_qd, "tau": noise_tau, "x": noise_x},
        "seed": seed,
        "qdd": qdd_method,
        TAU_HOLD_META: "zoh",
        "diverged": run.summary["diverged"],
        "mfid_version": __version__,
    }
    ds = Dataset.from_arrays(t=log["t"], q=log["q"], qd=log["qd"], qdd=qdd, tau=log["tau"], x=log["x"],
                             extra=extra, meta=meta, **targets)
    summary = dict(run.summary)
    summary["qdd"] = qdd_method
    return ds, summary


def _scenario_list():
    from mfid.control.scenarios import scenario_names

    return scenario_names()


def format_collect_summary(s: dict) -> str:
    """Human-readable lines for a `collect` summary."""
    fmt = lambda v: "[" + ", ".join(f"{x:.3g}" for x in v) + "]"  # noqa: E731
    unit = s.get("units", "rad")
    what = "task axis" if unit == "m" else "joint"
    where = f" on scenario '{s['scenario']}'" if s.get("scenario") else ""
    lines = [
        f"collected {s['samples']} samples ({s['duration']:.3g} s) of {s['robot']} (n = {s['n']}) "
        f"under '{s['controller']}'{where}",
        f"  tracking RMSE per {what} [{unit}]: {fmt(s['tracking_rmse'])}  max |e| {s['tracking_max_error']:.3g} {unit}",
    ]
    if s.get("tracking_rmse_total_after_warmup") is not None:
        lines.append(f"  tracking RMSE |e| [{unit}]: {s['tracking_rmse_total']:.3g} whole run, "
                     f"{s['tracking_rmse_total_after_warmup']:.3g} after {s['warmup']:g} s"
                     + ("  DIVERGED" if s.get("diverged") else ""))
    lines.append(f"  torque RMS per joint [N m]:    {fmt(s['tau_rms'])}  saturated {100 * s['saturated_fraction']:.1f} % of steps")
    if s.get("excitation_design"):
        d = s["excitation_design"]
        starts = ", ".join(f"{r['initial']:.3g} -> {r['optimised']:.3g}" for r in d["runs"])
        lines.append(f"  optimised excitation: cond(W_b) {starts} (base rank {d['base_rank']}, {d['seconds']:.0f} s)")
    if s.get("jacobian_error_median") is not None:
        lines.append(f"  Jacobian estimate error: median {100 * s['jacobian_error_median']:.2g} %, "
                     f"90th percentile {100 * s['jacobian_error_p90']:.2g} %")
    if s.get("rls_update_fraction") is not None:
        lines.append(f"  RLS: {s['rls_parameters']} parameters, updated on {100 * s['rls_update_fraction']:.1f} % of steps")
    if "controller_seconds_per_step" in s:
        lines.append(f"  compute: controller {1e6 * s['controller_seconds_per_step']:.0f} us + plant "
                     f"{1e6 * s['plant_seconds_per_step']:.0f} us per step ({s['real_time_factor']:.1f}x real time)")
    else:
        lines.append(f"  compute: {1e6 * s['seconds_per_step']:.0f} us per step ({s['real_time_factor']:.1f}x real time)")
    lines.append(f"  qdd: {s['qdd']}")
    if "out" in s:
        lines.append(f"  wrote {s['out']}")
    return "\n".join(lines)
