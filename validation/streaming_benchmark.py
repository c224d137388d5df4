"""Streamed identification over many files (mfid.streaming), side by side with the in-memory fit.

Logs: smooth random trajectories (sums of sines per joint, inside the joint limits) through the robot's
inverse dynamics (``robot.inverse_dynamics``: rigid body, armature and the URDF friction), plus Gaussian
torque noise, one Parquet file per run (t, q, qd, tau; qdd is differentiated after the zero-phase filter,
so the per-run preprocessing is exercised), written to a temporary folder.

Measured in one run:

1. equality: streamed OLS / WLS / physical (planar arm and 7-DoF) and kinematics-free batch against
   ``mfid.identify`` on the concatenated dataset; one file in many chunks against one chunk;
2. scale: ``--files`` files of ``--samples`` samples of the 7-DoF Panda identified by WLS, peak RSS of a
   fresh process (``resource.getrusage``) and samples per second, beside the in-memory fit's peak RSS on
   the largest log it takes (``--memory-files`` files), as bytes per sample;
3. executors: ``workers=2`` against ``workers=1`` (speed-up, with the load average: other processes on
   the machine depress it) and a ``dask.distributed.LocalCluster`` with 2 worker processes against serial.

Run:  python3 validation/streaming_benchmark.py            (10^7 samples: 100 files of 10^5)
      python3 validation/streaming_benchmark.py --quick    (a few files, seconds)
Output: validation/results/streaming_benchmark.md (or --out DIR).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import mfid
from mfid.io import Dataset
from mfid.io.files import staged_write

RESULTS = Path(__file__).resolve().parent / "results"
ROOT = Path(__file__).resolve().parents[1]
DT = 1e-3
NOISE_TAU = 0.05  # N m


def synthetic_log(robot, samples: int, seed: int, *, dt: float = DT, noise_tau: float = NOISE_TAU,
                  harmonics: int = 4) -> Dataset:
    """One run: q_j(t) = c_j + sum_k a_jk sin(2 pi f_jk t + p_jk) inside the limits (rad), qd, qdd analytic,
    tau = robot.inverse_dynamics(q, qd, qdd) + N(0, noise_tau^2) [N m]; columns t, q, qd, tau (no qdd)."""
    rng = np.random.default_rng(seed)
    n = robot.n
    lo = np.where(np.isfinite(robot.lower), robot.lower, -np.pi)
    hi = np.where(np.isfinite(robot.upper), robot.upper, np.pi)
    c, half = 0.5 * (lo + hi), 0.35 * (hi - lo)
    t = np.arange(samples) * dt
    f = rng.uniform(0.05, 0.6, size=(n, harmonics))
    a = rng.uniform(0.2, 1.0, size=(n, harmonics))
    a *= (half / a.sum(axis=1))[:, None]
    ph = rng.uniform(0, 2 * np.pi, size=(n, harmonics))
    w = 2 * np.pi * f
    arg = w[None] * t[:, None, None] + ph[None]
    q = c + np.einsum("jk,tjk->tj", a, np.sin(arg))
    qd = np.einsum("jk,tjk->tj", a * w, np.cos(arg))
    qdd = -np.einsum("jk,tjk->tj", a * w**2, np.sin(arg))
    tau = robot.inverse_dynamics(q, qd, qdd) + rng.normal(0.0, noise_tau, size=q.shape)
    meta = {"robot": robot.reload_name, "dt": dt, "source": "simulated", "seed": seed, "noise_tau": noise_tau}
    return Dataset.from_arrays(q=q, qd=qd, tau=tau, t=t, meta=meta)


def write_logs(robot, folder, files: int, samples: int, seed: int = 0) -> list[Path]:
    """``files`` synthetic runs of ``samples`` each as Parquet in ``folder`` (seeds seed..seed+files-1)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    return [synthetic_log(robot, samples, seed + i).write(folder / f"run{seed + i:04d}.parquet") for i in range(files)]


def relative(a, b) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.linalg.norm(a - b) / max(np.linalg.norm(b), 1e-300))


def _params(model):
    if hasattr(model, "parameters") and not callable(model.parameters):
        return np.asarray(model.parameters)
    return np.asarray(getattr(model, "theta"))
