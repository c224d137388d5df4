"""The logging loop times a step that compiles (or loads) a numba kernel apart from the per-step figures, not
only the first step: a code path first taken late must not show as per-step cost (mfid demo on a cold cache)."""

from __future__ import annotations

import numba
import numpy as np

from mfid._jit import compile_seconds
from mfid.plant import Plant
from mfid.robots import load_robot
from mfid.simulation.loop import simulate


class _LateCompile:
    """Zero torque; at step ``at`` it calls a kernel that was never compiled (numba compiles it then)."""

    def __init__(self, n: int, at: int):
        self.n, self.at, self.k, self.q_des = n, at, 0, np.zeros(n)

        @numba.njit
        def late(x):  # a fresh function: never in any cache
            return x * 2.0 + 1.0

        self.late = late

    def command(self, meas):
        if self.k == self.at:
            self.late(np.ones(3))
        self.k += 1
        return np.zeros(self.n)


def test_a_late_compiling_step_is_timed_apart():
    rob = load_robot("planar2")
    plant = Plant(rob, dt=1e-3, q0=np.array([0.3, -0.2]))
    ctrl = _LateCompile(rob.n, at=40)
    before = compile_seconds()
    run = simulate(plant, ctrl, 100, target=("q_des", rob.n), clock="wall")
    compiling = compile_seconds() - before
    assert compiling > 0.01  # numba compiled the late kernel (tens of milliseconds at least)
    assert run.compile_steps == 2 and run.timed_steps == 98
    assert run.first_step_seconds >= compiling  # the compiling step's time is there ...
    assert run.controller_seconds < 0.5 * compiling  # ... and not in the per-step figures


def test_steady_loop_times_only_the_first_step_apart():
    rob = load_robot("planar2")
    plant = Plant(rob, dt=1e-3, q0=np.array([0.3, -0.2]))
    ctrl = _LateCompile(rob.n, at=-1)  # never compiles
    run = simulate(plant, ctrl, 50, target=("q_des", rob.n))
    assert run.compile_steps == 1 and run.timed_steps == 49 and run.steps == 50
