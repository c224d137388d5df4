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

import time

import numpy as np

from mfid._version import __version__
from mfid.control import JointPID, gains_from_inertia, random_fourier_trajectory
from mfid.control.jacobian import ControlError
from mfid.control.scenarios import CONTROLLER_KINDS, Scenario, get_scenario, make_controller
from mfid.errors import MfidError
from mfid.io import Dataset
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
]

CONTROLLERS = ("excite",) + CONTROLLER_KINDS
#: Scenario used by `collect` for a closed-loop controller when none is named, per robot.
DEFAULT_SCENARIO = {"planar2": "paper-b", "ur5": "ur5-task", "panda": "panda-task"}
#: Measurement noise of the "noisy" runs (seed sweeps): q [rad], qd [rad/s], tau [N m], x [m].
NOISY = Noise(q=1e-5, qd=1e-3, tau=0.01, x=1e-5)
#: A run counts as diverged when the tracking error exceeds this (task [m] or joint [rad]).
DIVERGED_ERROR = 0.5
#: qdd cutoff used when q or qd is noisy [Hz]: 40x the highest harmonic of the default excitation (the
#: closed loop moves faster than the reference: at 5 Hz the fitted parameters were 20x worse on planar2)
NOISY_QDD_CUTOFF_HZ = 20.0


def _check_positive(name, value):
    if not (np.isfinite(value) and value > 0):
        raise MfidError(f"--{name} must be a positive number, got {value}")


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
    bandwidth_hz: float = 4.0,
    plant_kwargs: dict | None = None,
):
    """Track a random Fourier excitation with joint PID on the plant.

    max_velocity [rad/s] caps the URDF velocity limits for the excitation.
    Returns a dict of arrays: t (N,), q, qd, tau (measured), q_des, x, and true_q, true_qd,
    true_qdd, true_tau (applied torque) (N, n); plus the trajectory and the gains.
    """
    rng_traj, _ = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(2))
    vel = np.minimum(robot.velocity_limit, max_velocity)
    traj = random_fourier_trajectory(robot.lower, robot.upper, vel, rng=rng_traj, harmonics=harmonics,
                                     f_base=f_base)
    q0, qd0, _ = traj.evaluate(0.0)
    kp, kd, ki = gains_from_inertia(np.diag(robot.mass_matrix(q0)), bandwidth_hz=bandwidth_hz)
    plant = Plant(robot, dt=dt, q0=q0, qd0=qd0, noise=noise, seed=seed + 1, **(plant_kwargs or {}))
    ctrl = JointPID(traj.evaluate, kp, kd, ki, dt=dt, z_max=np.full(robot.n, 0.5))
    N = int(round(duration / dt))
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


def collect(
    robot="planar2",
    controller: str = "excite",
    *,
    duration: float = 10.0,
    dt: float = 1e-3,
    noise_q: float = 0.0,
    noise_qd: float = 0.0,
    noise_tau: float = 0.0,
    noise_x: float = 0.0,
    seed: int = 0,
    qdd_cutoff_hz: float | None = "auto",
    **excitation_kwargs,
):
    """Simulate `robot` (name, URDF path or Robot) under `controller` and return (Dataset, summary).

    qdd is differentiated from the measured qd: plain central differences when q and qd are
    noise-free, else after a zero-phase Butterworth at `qdd_cutoff_hz` ("auto": 20 Hz).
    The summary holds tracking RMSE per joint, the maximum error, torque RMS and compute time.
    """
    if controller not in CONTROLLERS:
        raise MfidError(f"unknown controller '{controller}': expected one of {', '.join(CONTROLLERS)}")
    _check_positive("duration", duration)
    _check_positive("dt", dt)
    if duration < 10 * dt:
        raise MfidError(f"--duration {duration} s is shorter than 10 steps of --dt {dt} s")
    rob = robot if isinstance(robot, Robot) else load_robot(robot)
    noise = Noise(q=noise_q, qd=noise_qd, tau=noise_tau, x=noise_x)
    run = run_excitation(rob, duration=duration, dt=dt, noise=noise, seed=seed, **excitation_kwargs)
    log = run["log"]
    noisy = noise_q > 0 or noise_qd > 0
    cutoff = (NOISY_QDD_CUTOFF_HZ if noisy else None) if qdd_cutoff_hz == "auto" else qdd_cutoff_hz
    qdd, qdd_method = accelerations(log["qd"], log["t"], cutoff_hz=cutoff)
    extra = {}
    for block in ("true_q", "true_qd", "true_qdd", "true_tau"):
        for j in range(rob.n):
            extra[f"{block}_{j + 1}"] = log[block][:, j]
    meta = {
        "robot": rob.name if rob.source is None or rob.name in _catalog_names() else rob.source,
        "n": rob.n,
        "joint_names": rob.joint_names,
        "dt": dt,
        "source": "simulated",
        "controller": controller,
        "noise": {"q": noise_q, "qd": noise_qd, "tau": noise_tau, "x": noise_x},
        "seed": seed,
        "qdd": qdd_method,
        "trajectory": run["trajectory"].to_dict(),
        "gains": {k: v.tolist() for k, v in run["gains"].items()},
        "mfid_version": __version__,
    }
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
    return ds, summary


def _catalog_names():
    from mfid.robots import robot_names

    return robot_names()


def format_collect_summary(s: dict) -> str:
    """Human-readable lines for a `collect` summary."""
    fmt = lambda v: "[" + ", ".join(f"{x:.3g}" for x in v) + "]"  # noqa: E731
    lines = [
        f"collected {s['samples']} samples ({s['duration']:.3g} s) of {s['robot']} (n = {s['n']}) "
        f"under '{s['controller']}'",
        f"  tracking RMSE per joint [rad]: {fmt(s['tracking_rmse'])}  max |e| {s['tracking_max_error']:.3g} rad",
        f"  torque RMS per joint [N m]:    {fmt(s['tau_rms'])}  saturated {100 * s['saturated_fraction']:.1f} % of steps",
        f"  compute: {1e6 * s['seconds_per_step']:.0f} us per step ({s['real_time_factor']:.1f}x real time)",
        f"  qdd: {s['qdd']}",
    ]
    if "out" in s:
        lines.append(f"  wrote {s['out']}")
    return "\n".join(lines)
