"""Simulated logs of an arm with a transmission: joint torques or motor currents, for identification checks.

The plant (:class:`mfid.plant.Plant` with the transmission) is driven along a random Fourier trajectory by
computed-torque control on the true dynamics (this harness is given the truth explicitly)::

    tau_k = ID_true(q_k, qd_k, qdd_ref + K_p (q_ref - q_k) + K_d (qd_ref - qd_k)),    ID_true = GroundTruth.inverse_dynamics

Each row holds the state before step k, the true acceleration at its start and the torque held over it, so
``ID_true(q_k, qd_k, qdd_k) = tau_k`` holds to rounding (noise-free identification recovers the truth).  Motor
currents are ``i = diag(K_true)^-1 N^-T tau`` (tau = N^T diag(K_true) i), with the true gains given.
"""

from __future__ import annotations

import numpy as np

from mfid.control.excitation import random_fourier_trajectory
from mfid.errors import MfidError
from mfid.io import Dataset
from mfid.plant import Plant

__all__ = ["simulate_drive_log", "currents_from_torques"]


def currents_from_torques(transmission, tau, gains) -> np.ndarray:
    """Motor currents (N, n) [A] that give the joint torques tau (N, n) [N m] through ``transmission`` (its N) and
    drive ``gains`` (n,) [N m/A]: i = (tau N^-1) / K, the inverse of tau = N^T diag(K) i."""
    motor = np.linalg.solve(transmission.motor_from_joint.T, np.asarray(tau, dtype=float).T).T
    return motor / np.asarray(gains, dtype=float)


def simulate_drive_log(robot, transmission, *, duration: float = 4.0, dt: float = 2e-3, seed: int = 0,
                       true_gains=None, currents: bool = False, harmonics: int = 4, f_base: float = 0.25,
                       margin: float = 0.5, engine: str = "auto", substeps: int = 4) -> Dataset:
    """A noise-free log (columns t, q, qd, qdd and tau, or current) of ``robot`` behind ``transmission``.

    Parameters
    ----------
    robot : the Robot; transmission : its Transmission (rotor inertia and motor friction are simulated).
    duration : [s]; dt : control and log step [s]; seed : draws the Fourier trajectory.
    true_gains : (n,) true drive gains [N m/A] for the currents (default the transmission's drive_gains).
    currents : log motor currents ``current_1..current_n`` instead of the torques.
    harmonics, f_base [Hz], margin : the trajectory (:func:`mfid.control.excitation.random_fourier_trajectory`).
    engine : the plant engine; substeps : plant integration steps per log step.

    Raises MfidError for a non-positive duration or currents without gains.
    """
    if not (np.isfinite(duration) and duration > 0):
        raise MfidError(f"duration must be > 0 s, got {duration}")
    rng = np.random.default_rng(seed)
    traj = random_fourier_trajectory(robot.lower, robot.upper, robot.velocity_limit, rng=rng, harmonics=harmonics,
                                     f_base=f_base, margin=margin)
    steps = int(round(duration / dt))
    t = dt * np.arange(steps)
    q_ref, qd_ref, qdd_ref = traj.evaluate(t)
    plant = Plant(robot, dt=dt, q0=q_ref[0], qd0=qd_ref[0], transmission=transmission, torque_limit=None,
                  engine=engine, substeps=substeps)
    gt = plant.ground_truth
    wn = 2 * np.pi * 4.0  # tracking bandwidth of the computed-torque loop [rad/s]
    Q, QD, QDD, TAU = (np.empty((steps, robot.n)) for _ in range(4))
    for k in range(steps):
        Q[k], QD[k] = gt.q, gt.qd
        command = qdd_ref[k] + wn * wn * (q_ref[k] - gt.q) + 2 * wn * (qd_ref[k] - gt.qd)
        plant.step(gt.inverse_dynamics(gt.q, gt.qd, command))
        QDD[k], TAU[k] = gt.qdd, gt.tau_applied
    meta = {"source": "simulated", "robot": robot.reload_name, "dt": dt, "seed": seed,
            "transmission": transmission.to_dict(), "controller": "computed torque on the true dynamics"}
    ds = Dataset.from_arrays(Q, QD, TAU, t=t, qdd=QDD, meta=meta)
    if not currents:
        return ds
    gains = transmission.drive_gains if true_gains is None else true_gains
    if gains is None:
        raise MfidError("currents need drive gains: give true_gains or a transmission with drive_gains")
    return ds.with_columns(current=currents_from_torques(transmission, TAU, gains), tau=None)
