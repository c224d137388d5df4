"""`mfid collect`: simulate a robot under a controller and turn the run into a :class:`~mfid.io.Dataset`.

Logged channels are what a real robot gives: measured q, qd, the applied torque tau (with noise), the
end-effector position x, and qdd from central differences of the measured qd (low-pass filtered when
q or qd is noisy); the simulator's true values go to ``true_`` columns, for analysis only.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mfid._version import __version__
from mfid.control.scenarios import CONTROLLER_KINDS, get_scenario, scenario_names
from mfid.errors import ControlError, MfidError
from mfid.io import Dataset
from mfid.io.dataset import TAU_HOLD_META
from mfid.plant import Noise
from mfid.robots import Robot, load_robot
from mfid.signals import accelerations
from mfid.control.excite_task import FAMILY
from mfid.simulation.excite import resolve_scenario
from mfid.simulation.runs import check_positive, run_excitation, run_scenario, scenario_description

__all__ = ["collect", "Collection", "CONTROLLERS", "DEFAULT_SCENARIO", "NOISY_QDD_CUTOFF_HZ"]

#: every controller `collect` runs: the excitation, then the closed-loop kinds of mfid.control.scenarios
CONTROLLERS = ("excite",) + CONTROLLER_KINDS
#: Scenario used by `collect` for a closed-loop controller when none is named, per robot.
DEFAULT_SCENARIO = {"planar2": "paper-b", "ur5": "ur5-task", "panda": "panda-task"}
#: qdd cutoff used when q or qd is noisy [Hz]: 40x the highest harmonic of the default excitation (the
#: closed loop moves faster than the reference; validation/exact_recovery.py shows the effect of the cutoff)
NOISY_QDD_CUTOFF_HZ = 20.0


@dataclass
class Collection:
    """Summary of one :func:`collect` run (``mfid collect``; ``to_dict()`` is what ``--json`` prints).

    Parameters
    ----------
    robot : the robot's reload name.
    controller : the controller kind.
    n : joints.
    samples : samples logged.
    duration : seconds logged [s].
    tracking_rmse : per joint (excitation) or task axis RMS tracking error [rad or m].
    tracking_max_error : largest tracking error [rad or m].
    tau_rms : per-joint RMS of the applied torque [N m].
    saturated_fraction : fraction of steps with a joint at its torque limit.
    seconds_per_step : controller plus plant time per step [s].
    real_time_factor : dt / seconds_per_step.
    qdd : how the logged qdd was computed.
    units : ``"rad"`` or ``"m"`` (the tracking error's unit).
    q_range : (min (n,), max (n,)) of the true q [rad] (excitation).
    excitation_design : the excitation optimiser's report, or None.
    scenario : the closed-loop run's summary (:func:`~mfid.simulation.runs.run_scenario`), or None.
    out : the file written, once the caller wrote the dataset.
    """

    robot: str
    controller: str
    n: int
    samples: int
    duration: float
    tracking_rmse: list
    tracking_max_error: float
    tau_rms: list
    saturated_fraction: float
    seconds_per_step: float
    real_time_factor: float
    qdd: str
    units: str = "rad"
    q_range: list | None = None
    excitation_design: dict | None = None
    scenario: dict | None = field(default=None)
    out: str | None = None

    @property
    def status(self) -> str:
        """``"diverged"`` when the closed loop diverged, else ``"ok"``."""
        return "diverged" if self.scenario and self.scenario.get("diverged") else "ok"

    def to_dict(self) -> dict[str, Any]:
        """Flat JSON-able dict: these fields (None ones left out), then the closed-loop summary's keys."""
        out = {k: v for k, v in dataclasses.asdict(self).items() if v is not None and k != "scenario"}
        if self.scenario:
            out = {**self.scenario, **out}
        return out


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
) -> tuple[Dataset, Collection]:
    """Simulate `robot` under `controller`; returns (Dataset, :class:`Collection`).

    Parameters
    ----------
    robot : name, URDF path or :class:`~mfid.robots.Robot`.
    controller : ``"excite"`` (Fourier excitation tracked by a joint PID) or a closed-loop kind of
        ``CONTROLLER_KINDS`` ("pid", "pid-jac", "mfctc", "ctc", "adaptive") run on ``scenario``.
    scenario : a name of :mod:`mfid.control.scenarios` (default ``DEFAULT_SCENARIO[robot]``).
    duration : seconds to simulate [s].
    dt : control and logging step [s].
    noise_q, noise_qd, noise_tau, noise_x : measurement noise std [rad, rad/s, N m, m].
    seed : random seed.
    qdd_cutoff_hz : qdd from the measured qd by plain central differences when q and qd are
        noise-free, else after a zero-phase Butterworth at this cutoff [Hz] ("auto": ``NOISY_QDD_CUTOFF_HZ``).
    optimize : excite: optimise the Fourier coefficients for the base regressor's condition number.
    excitation_kwargs : keyword arguments of :func:`~mfid.simulation.runs.run_excitation` (``excite``
        only; unknown ones raise TypeError).

    Raises MfidError for bad settings, an unknown controller or scenario, or a closed loop that
    diverged within 10 steps.
    """
    if controller not in CONTROLLERS:
        raise MfidError(f"unknown controller '{controller}': expected one of {', '.join(CONTROLLERS)}")
    check_positive("duration", duration)
    check_positive("dt", dt)
    if duration < 10 * dt:
        raise MfidError(f"--duration {duration} s is shorter than 10 steps of --dt {dt} s")
    noise = Noise(q=noise_q, qd=noise_qd, tau=noise_tau, x=noise_x)
    if controller != "excite":
        if excitation_kwargs:
            raise TypeError(f"collect() got unexpected keyword arguments {sorted(excitation_kwargs)} "
                            f"for controller '{controller}'")
        return _collect_closed_loop(robot, controller, scenario, duration, dt, noise, seed, qdd_cutoff_hz)
    if scenario is not None:
        raise MfidError(f"--scenario {scenario} needs a closed-loop controller ({', '.join(CONTROLLER_KINDS)}); "
                        "'excite' tracks a random Fourier trajectory")
    rob = robot if isinstance(robot, Robot) else load_robot(robot)
    design = None
    if optimize:
        from mfid.excitation_design import optimize_excitation  # lazy (start-up): the regressors and SLSQP

        traj, design = optimize_excitation(rob, seed=seed, starts=2, max_iter=30)
        excitation_kwargs["trajectory"] = traj
    run = run_excitation(rob, duration=duration, dt=dt, noise=noise, seed=seed, **excitation_kwargs)
    log = run.log
    meta = {"closed_loop": True, "trajectory": run.trajectory.to_dict(), "gains": {k: v.tolist() for k, v in run.gains.items()}}
    if design is not None:
        meta["excitation_design"] = {k: v for k, v in design.items() if k != "runs"}
    extra = {f"{block}_{j + 1}": log[block][:, j]
             for block in ("true_q", "true_qd", "true_qdd", "true_tau") for j in range(rob.n)}
    ds, qdd_method = _dataset(rob, controller, log, dt, noise, seed, qdd_cutoff_hz, extra, meta,
                              {"q_des": log["q_des"]})
    err = log["q_des"] - log["true_q"]
    summary = Collection(
        robot=rob.reload_name, controller=controller, n=rob.n, samples=run.steps, duration=run.steps * dt,
        tracking_rmse=np.sqrt(np.mean(err**2, axis=0)).tolist(),
        tracking_max_error=float(np.max(np.abs(err))),
        tau_rms=np.sqrt(np.mean(log["true_tau"] ** 2, axis=0)).tolist(),
        saturated_fraction=float(np.mean(np.any(np.isclose(np.abs(log["true_tau"]), rob.effort_limit), axis=1))),
        q_range=[log["true_q"].min(axis=0).tolist(), log["true_q"].max(axis=0).tolist()],
        seconds_per_step=run.seconds_per_step, real_time_factor=dt / run.seconds_per_step, qdd=qdd_method,
        excitation_design=design)
    return ds, summary


def _dataset(rob, controller, log, dt, noise, seed, qdd_cutoff_hz, extra, meta, targets) -> tuple[Dataset, str]:
    """The run's Dataset (qdd from the measured qd) and how qdd was computed."""
    noisy = noise.q > 0 or noise.qd > 0
    cutoff = (NOISY_QDD_CUTOFF_HZ if noisy else None) if qdd_cutoff_hz == "auto" else qdd_cutoff_hz
    qdd, qdd_method = accelerations(log["qd"], log["t"], cutoff_hz=cutoff)
    meta = {
        "robot": rob.reload_name,
        "n": rob.n,
        "joint_names": rob.joint_names,
        "dt": dt,
        "source": "simulated",
        "controller": controller,
        "noise": {"q": noise.q, "qd": noise.qd, "tau": noise.tau, "x": noise.x},
        "seed": seed,
        "qdd": qdd_method,
        TAU_HOLD_META: "zoh",
        **meta,
        "mfid_version": __version__,
    }
    ds = Dataset.from_arrays(t=log["t"], q=log["q"], qd=log["qd"], qdd=qdd, tau=log["tau"], x=log["x"],
                             extra=extra, meta=meta, **targets)
    return ds, qdd_method


def _collect_closed_loop(robot, controller, scenario, duration, dt, noise, seed, qdd_cutoff_hz):
    name = robot.name if isinstance(robot, Robot) else str(robot)
    if scenario is None:
        if name not in DEFAULT_SCENARIO:
            raise MfidError(f"robot {name} has no default scenario for controller '{controller}': pass --scenario "
                            f"(one of {', '.join(scenario_names())})")
        scenario = DEFAULT_SCENARIO[name]
    try:
        sc = resolve_scenario(scenario, robot, duration=duration, seed=seed) if str(scenario).endswith(FAMILY) \
            else get_scenario(scenario)
    except ControlError as exc:
        raise MfidError(str(exc)) from None
    if sc.robot != name and not (isinstance(robot, Robot) and sc.robot == robot.source):
        raise MfidError(f"--scenario {sc.name} is for robot {sc.robot}, not {name}")
    if dt != sc.dt:
        sc = sc.replace(dt=float(dt))
    run = run_scenario(sc, controller, seed=seed, duration=duration, noise=noise)
    log, rob, s = run.log, load_robot(sc.robot), run.summary
    if s["samples"] < 10:
        raise MfidError(f"controller '{controller}' diverged on {sc.name} within {s['samples']} steps "
                        f"({s['failure']})")
    extra = {block: log[block] for block in ("true_q", "true_qd", "true_qdd", "true_tau", "true_x")}
    if "true_J_err" in log:
        extra["true_J_err"] = log["true_J_err"]
    if "rls_updated" in log:
        extra["rls_updated"] = log["rls_updated"].astype(float)
        extra["tau_model"] = log["tau_model"]
    targets = {"x_des": log["target"]} if sc.space == "task" else {"q_des": log["target"]}
    meta = {"closed_loop": True, "scenario": sc.name, "scenario_description": scenario_description(sc),
            "scenario_settings": sc.describe(), "diverged": s["diverged"]}
    if "rls_parameters" in s:  # how the model-free controller learned (its log depends on it)
        meta["rls"] = {"parameters": s["rls_parameters"], "learn_rows": s.get("learn_rows"),
                       "lam_per_update": s.get("rls_lam_per_update")}
    ds, qdd_method = _dataset(rob, controller, log, sc.dt, noise, seed, qdd_cutoff_hz, extra, meta, targets)
    summary = Collection(
        robot=s["robot"], controller=controller, n=s["n"], samples=s["samples"], duration=s["duration"],
        tracking_rmse=s["tracking_rmse"], tracking_max_error=s["tracking_max_error"], tau_rms=s["tau_rms"],
        saturated_fraction=s["saturated_fraction"], seconds_per_step=s["seconds_per_step"],
        real_time_factor=s["real_time_factor"], qdd=qdd_method, units=s["units"], scenario=dict(s, qdd=qdd_method))
    return ds, summary
