"""The one logging loop of the simulations: a controller against the black-box plant, sample by sample.

Sample k holds the state measured at t_k and the torque applied over [t_k, t_k + dt) (zero-order hold):
q, qd, x (measured), tau (measured applied torque), true_q, true_qd, true_qdd, true_tau (ground truth)
``true_x`` when x is measured without noise, and ``target`` (the controller's reference at t_k: ``q_des`` for joint control, ``x_des`` in task space).
Controller and plant time are measured apart (logging excluded); the first step, which compiles or
loads the compiled kernels, and any later step during which numba compiled or loaded a kernel (a code path
first taken there: :func:`mfid._jit.compile_seconds` advanced) are timed apart (``first_step_seconds``,
``compile_steps``) and left out of the per-step figures.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from mfid._jit import compile_seconds
from mfid.errors import MfidError
from mfid.plant import Plant

__all__ = ["simulate", "LoopRun", "CLOCKS", "BASE_CHANNELS"]

#: clock name -> reading function; "cpu" is this thread's CPU time (other processes do not inflate it)
CLOCKS = {"cpu": time.thread_time, "wall": time.perf_counter}
#: channels every run logs (N, n), besides x (N, m) and target (N, width)
BASE_CHANNELS = ("q", "qd", "tau", "true_q", "true_qd", "true_qdd", "true_tau")


@dataclass
class LoopRun:
    """What :func:`simulate` returns.

    Parameters
    ----------
    log : channel -> array (steps, ...), time-major, plus ``t`` (steps,) [s].
    steps : samples logged (fewer than asked when the run stopped early).
    failure : why the run stopped early, or None.
    error : the MfidError the plant raised, or None.
    controller_seconds, plant_seconds : time in ``controller.command`` and ``plant.step`` [s] over the
        steps after the first that compiled nothing.
    first_step_seconds : controller plus plant time [s] of the first step and of the later steps during which
        numba compiled or loaded a kernel (compilation or cache loading).
    compile_steps : how many steps ``first_step_seconds`` holds (1 when only the first step compiled; 0 for a
        run of no step).
    """

    log: dict
    steps: int
    failure: str | None
    error: MfidError | None
    controller_seconds: float
    plant_seconds: float
    first_step_seconds: float = 0.0
    compile_steps: int = 1

    @property
    def timed_steps(self) -> int:
        """Steps in ``controller_seconds`` and ``plant_seconds`` (all but the first and the compiling ones)."""
        return max(self.steps - self.compile_steps, 0)


def simulate(plant: Plant, controller, steps: int, *, target: tuple[str, int], probes: dict | None = None,
             stop: Callable | None = None, clock: str = "cpu") -> LoopRun:
    """Run ``steps`` control steps of ``controller`` on ``plant`` and log them (module docstring).

    Parameters
    ----------
    plant : the black-box plant, at its start state.
    controller : has ``command(measurement) -> tau (n,)`` and the attribute named by ``target``.
    steps : number of control steps N.
    target : (attribute, width): the controller's attribute logged as ``target`` (steps, width) after each
        command (``("q_des", n)`` for joint control, ``("x_des", m)`` in task space).
    probes : name -> (shape of one sample, function controller -> value) logged after each step.
    stop : called every 100 steps as ``stop(k, controller)``; a string return stops the run (the reason).
    clock : ``"cpu"`` or ``"wall"`` (``CLOCKS``).  The per-step split is always read from the cheap
        wall clock (``time.perf_counter``); with ``"cpu"`` the thread CPU time of the whole loop (read
        twice: the thread CPU clock costs a system call per read) is attributed to the controller and
        the plant in proportion to their wall times, so that other processes on a shared machine do
        not inflate the figures and the clock does not dominate a 1 kHz loop.

    A plant failure (MfidError from ``plant.step``, e.g. a non-finite state) stops the run; it is
    returned in ``error`` and ``failure``, and the log is cut there.
    """
    n, m = plant.n, plant.m
    log = {k: np.zeros((steps, n)) for k in BASE_CHANNELS}
    log["x"] = np.zeros((steps, m))
    aim, width = target
    log["target"] = np.zeros((steps, width))
    probes = probes or {}
    for name, (shape, _) in probes.items():
        log[name] = np.zeros((steps, *shape))
    pc = time.perf_counter
    cpu_start, wall_start = CLOCKS[clock](), pc()
    gt = plant.ground_truth
    meas = plant.measure()
    t_ctrl = t_plant = t_first = 0.0
    done, failure, error = steps, None, None
    # the logs as local names: a row copy per channel and step, no dictionary look-up in the loop
    q_log, qd_log, x_log, tq_log, tqd_log = (log[c] for c in ("q", "qd", "x", "true_q", "true_qd"))
    target_log, tau_log, ttau_log, tqdd_log = (log[c] for c in ("target", "tau", "true_tau", "true_qdd"))
    probe_logs = [(log[name], fn) for name, (_, fn) in probes.items()]
    command = controller.command
    compiled, compiling = compile_seconds(), 0
    for k in range(steps):
        q_log[k], qd_log[k], x_log[k] = meas.q, meas.qd, meas.x
        tq_log[k], tqd_log[k] = gt.q, gt.qd
        a = pc()
        tau = command(meas)
        b = pc()
        try:
            meas = plant.step(tau)
        except MfidError as exc:
            done, failure, error = k, str(exc), exc
            break
        c = pc()
        if k == 0 or compile_seconds() != compiled:  # compiled or loaded a kernel: timed apart
            t_first += c - a
            compiled, compiling = compile_seconds(), compiling + 1
        else:
            t_plant += c - b
            t_ctrl += b - a
        target_log[k] = getattr(controller, aim)
        tau_log[k] = meas.tau
        ttau_log[k] = gt.tau_applied
        tqdd_log[k] = gt.qdd
        for values, fn in probe_logs:
            values[k] = fn(controller)
        if stop is not None and k % 100 == 0:
            reason = stop(k, controller)
            if reason:
                done, failure = k + 1, reason
                break
    if clock != "wall":  # attribute the loop's CPU time in proportion to the wall times
        scale = (CLOCKS[clock]() - cpu_start) / max(pc() - wall_start, 1e-12)
        t_ctrl, t_plant, t_first = t_ctrl * scale, t_plant * scale, t_first * scale
    if done < steps:
        log = {key: v[:done] for key, v in log.items()}
    if not plant.noise.x:  # the measured x is the true one: log it as true_x (no kinematics afterwards)
        log["true_x"] = log["x"].copy()
    log["t"] = np.arange(done) * plant.dt
    return LoopRun(log, done, failure, error, t_ctrl, t_plant, t_first, compiling)
