"""Transmissions and drives: a coupled-wrist arm identified with motor-side friction and rotor inertia, and drive
gains identified from motor currents, each beside the joint-side-only model.

The arm is the UR5 behind gearboxes (ratios 100, 100, 100, 80, 80, 60) whose wrist is coupled: motor 6 drives
joints 5 and 6, qm_6 = 60 (q_5 + q_6), so its friction and rotor inertia act in joint 5's equation through
tau = N^T tau_motor, and the rotor inertia adds N^T diag(I_a) N (with an off-diagonal (5, 6) term) to the mass
matrix.  The plant (``mfid.plant.Plant(..., transmission=...)``) simulates exactly that; the logs are noise-free
(true q, qd, qdd and the held torque, ``mfid.simulation.drives.simulate_drive_log``: computed-torque tracking of
a random Fourier trajectory), one for training and one (another trajectory) held out.

1. Coupled wrist: OLS with the transmission (friction viscous + Coulomb and rotor inertia on the motor side)
   and the physically consistent fit, against the joint-side-only model (the same terms per joint): base-parameter error (max relative, grouped
   by what the base parameter contains), mass-matrix error at random states, held-out torque RMSE per joint
   beside predicting zero.
2. Drive gains: the log holds motor currents i = diag(K_true)^-1 N^-T tau, with nominal gains off the true ones
   by -20 % .. +20 % (motor 1's nominal is right: its gain is the one held fixed, which removes the scale
   ambiguity of tau = N^T diag(K) i).  The gains are estimated with the dynamics (OLS and the physically
   consistent fit); beside them, the joint-side model fitted to torques computed with the nominal gains.

Run:  python validation/transmissions.py [--quick] [--write] [--out DIR]
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

import mfid
from mfid.errors import SolverError
from mfid.regressors import PhysicalRegressor, base_parameters
from mfid.robots.transmission import Transmission
from mfid.simulation.drives import currents_from_torques, simulate_drive_log

from _common import add_output_arguments, markdown_table, parse_args, publish

NAME = "transmissions"
TARGET = 1e-6  # the noise-free recovery figure
FRICTION = "viscous,coulomb,armature"
GAIN_FACTORS = np.array([1.0, 1.2, 0.8, 1.1, 0.9, 1.15])  # true / nominal (motor 1 fixed, hence exact)
STATES = 100  # random states of the mass-matrix comparison
FALLBACK_WEIGHT = 1e-3  # prior weight of the physical fit when the automatic choice fails


def coupled_ur5() -> Transmission:
    """The coupled-wrist transmission of the module docstring (nominal drive gains)."""
    N = np.diag([100.0, 100, 100, 80, 80, 60])
    N[5, 4] = 60.0
    return Transmission(N, drive_gains=[0.1, 0.1, 0.1, 0.08, 0.08, 0.06], rotor_inertia=[3e-5] * 3 + [1e-5] * 3,
                        viscous=[2e-4] * 6, coulomb=[5e-3] * 6, coulomb_width=2.0, source="coupled UR5 wrist")


def grouped_base_errors(model, robot, tr) -> dict:
    """Max relative error of the base parameters, by group: rows with rotor inertia, rows with friction, the
    purely inertial rest (relative to max(|truth|, 1e-3 max |truth|): structural zeros are not divided by 0)."""
    reg = PhysicalRegressor(robot, friction="viscous,coulomb", armature=True, transmission=tr)
    base = base_parameters(reg)
    truth = base.to_base(reg.true_parameters())
    err = np.abs(base.to_base(model.parameters) - truth) / np.maximum(np.abs(truth), 1e-3 * np.abs(truth).max())
    K = base.K
    rotor = np.any(K[:, reg.blocks["armature"]] != 0, axis=1)
    friction = np.any(K[:, reg.blocks["viscous"].start:reg.blocks["coulomb"].stop] != 0, axis=1) & ~rotor
    inertial = ~rotor & ~friction
    return {"inertial": (int(inertial.sum()), float(err[inertial].max())),
            "motor friction": (int(friction.sum()), float(err[friction].max())),
            "rotor inertia": (int(rotor.sum()), float(err[rotor].max())), "all": float(err.max())}


def rmse(a, b) -> np.ndarray:
    return np.sqrt(np.mean((np.asarray(a) - b) ** 2, axis=0))


def main(argv=None) -> str:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=None, help="seconds per log (default 6, quick 1.6)")
    add_output_arguments(parser)
    args = parse_args(parser, argv)
    duration = args.duration or (1.6 if args.quick else 6.0)
    robot, tr = mfid.load_robot("ur5"), coupled_ur5()
    sim = dict(duration=duration, dt=4e-3, engine="pinocchio" if args.quick else "auto")
    train = simulate_drive_log(robot, tr, seed=3, **sim)
    test = simulate_drive_log(robot, tr, seed=11, **sim)
    q, qd, qdd, tau = test.q, test.qd, test.qdd, test.tau
    zero = rmse(0.0, tau)

    # 1. coupled wrist: transmission model vs joint-side model
    motor = mfid.identify(train, method="ols", robot=robot, transmission=tr, friction=FRICTION)
    lmi = mfid.identify(train, method="physical", robot=robot, transmission=tr, friction=FRICTION)
    joint = mfid.identify(train, method="ols", robot=robot, friction=FRICTION)
    models = {"transmission (motor side), OLS": motor,
              f"transmission (motor side), physical LMI fit (prior weight {lmi.info['prior_weight']:.3g}, auto)": lmi,
              "joint side only, OLS": joint}
    qs, _, _ = robot.random_states(STATES, np.random.default_rng(0))
    M_true = robot.mass_matrix(qs) + tr.reflected_inertia()
    rows1, held = [], {}
    for label, m in models.items():
        m_err = float(np.max(np.linalg.norm(m.mass_matrix(qs) - M_true, axis=(1, 2)) / np.linalg.norm(M_true, axis=(1, 2))))
        held[label] = rmse(m.inverse_dynamics(q, qd, qdd), tau)
        if m is joint:
            rows1.append([label, m.info["rank"], "cannot express N^T I_a N, N^T f(N qd)", "-", "-", m_err])
            continue
        g = grouped_base_errors(m, robot, tr)
        rows1.append([label, m.info["rank"], *(f"{g[k][1]:.2g} ({g[k][0]})" for k in ("inertial", "motor friction",
                                                                                 "rotor inertia")), m_err])
    labels = list(models)
    held_rows = [[f"{j + 1}", *(float(held[k][j]) for k in labels), float(zero[j]),
                  "yes" if held[labels[2]][j] > zero[j] else "no"] for j in range(robot.n)]
    worst = max(grouped_base_errors(motor, robot, tr)["all"], float(rows1[0][-1]))

    # 2. drive gains from currents
    true_gains = tr.drive_gains * GAIN_FACTORS
    currents = train.with_columns(current=currents_from_torques(tr, train.tau, true_gains), tau=None)
    gains_rows, fits = [], {}
    fits["ols"] = mfid.identify(currents, method="ols", robot=robot, transmission=tr, friction=FRICTION)
    physical_label = "physical LMI fit, prior weight auto"
    try:
        fits["physical"] = mfid.identify(currents, method="physical", robot=robot, transmission=tr, friction=FRICTION)
    except SolverError as exc:  # said in the table: the automatic weight choice needs every grid weight to solve
        physical_label = f"physical LMI fit, prior weight {FALLBACK_WEIGHT:g} (auto failed: {str(exc)[:60]}...)"
        fits["physical"] = mfid.identify(currents, method="physical", robot=robot, transmission=tr, friction=FRICTION,
                                         prior_weight=FALLBACK_WEIGHT)
    nominal_tau = tr.joint_torque(tr.motor_torque(currents_from_torques(tr, train.tau, true_gains)))
    naive = mfid.identify(train.with_columns(tau=nominal_tau), method="ols", robot=robot, friction=FRICTION)
    est = {k: np.asarray(m.info["drive_gains"]["values"]) for k, m in fits.items()}
    for k in range(robot.n):
        gains_rows.append([f"{k + 1}" + (" (fixed)" if k == 0 else ""), float(tr.drive_gains[k]), float(true_gains[k]),
                           float(est["ols"][k]), float(abs(est["ols"][k] / true_gains[k] - 1)),
                           float(abs(est["physical"][k] / true_gains[k] - 1))])
    gain_err = {k: float(np.max(np.abs(v / true_gains - 1))) for k, v in est.items()}
    held_g = {k: rmse(m.inverse_dynamics(q, qd, qdd), tau) for k, m in fits.items()}
    held_naive = rmse(naive.inverse_dynamics(q, qd, qdd), tau)
    summary_rows = [
        ["currents, gains estimated, transmission (OLS)", gain_err["ols"],
         grouped_base_errors(fits["ols"], robot, tr)["all"], float(held_g["ols"].max()), float(held_g["ols"][4])],
        [f"currents, gains estimated, transmission ({physical_label})", gain_err["physical"],
         grouped_base_errors(fits["physical"], robot, tr)["all"], float(held_g["physical"].max()),
         float(held_g["physical"][4])],
        ["currents x nominal gains, joint side only (OLS)", float(np.max(np.abs(1 / GAIN_FACTORS - 1))), "-",
         float(held_naive.max()), float(held_naive[4])],
    ]
    ok = max(worst, gain_err["ols"]) < TARGET
    masses = np.asarray(lmi.link_parameters[:, 0])
    urdf_masses = robot.inertial_parameters()[0::10]
    text = "\n".join([
        "# Transmissions and drives: coupled wrist and drive gains",
        "",
        f"UR5 behind gearboxes 100/100/100/80/80/60 with a coupled wrist (motor 6: qm_6 = 60 (q_5 + q_6)); motor-side "
        f"rotor inertia 3e-5/1e-5 kg m^2, viscous 2e-4 N m s/rad, Coulomb 5e-3 N m (width 2 rad/s). Noise-free "
        f"plant logs of {duration:g} s at 250 Hz ({train.N} samples each; training seed 3, held-out seed 11). "
        f"Target {TARGET:g}.",
        "",
        "## 1. Coupled wrist: transmission model vs joint-side model",
        "",
        "Base-parameter error: max relative error, grouped by what the base parameter holds (count in brackets). "
        f"Mass-matrix error: max over {STATES} random states of ||M_model - M_true||_F / ||M_true||_F, "
        "M_true = M_rigid + N^T diag(I_a) N.",
        "",
        markdown_table(["model", "rank", "inertial", "motor friction", "rotor inertia", "mass-matrix error"], rows1),
        "",
        "Held-out torque RMSE per joint [N m] (the other trajectory):",
        "",
        markdown_table(["joint", "transmission, OLS", "transmission, physical", "joint side only", "predicting zero",
                        "joint side worse than zero"], held_rows),
        "",
        f"Plausibility (physical fit): link masses {np.array2string(masses, precision=4)} kg, URDF "
        f"{np.array2string(urdf_masses, precision=4)} kg; plausibility report: "
        f"{'plausible' if lmi.info['plausible'] else 'implausible'} (the URDF is this simulation's truth).",
        "",
        "## 2. Drive gains from motor currents (nominal gains off by -20 % .. +20 %)",
        "",
        markdown_table(["motor", "nominal [N m/A]", "true [N m/A]", "estimated (OLS)", "relative error (OLS)",
                        "relative error (physical)"], gains_rows),
        "",
        markdown_table(["fit", "max gain error (relative)", "max base-parameter error", "held-out torque RMSE max [N m]",
                        "held-out joint 5 [N m]"], summary_rows),
        "",
        f"Scale: {fits['ols'].info['drive_gains']['scale']}. The joint-side row converts the currents with the "
        "nominal gains (what a user without gain estimation does): its gain error is the nominal one.",
        "The physically consistent fit is Clarabel's interior-point solution at its default tolerances (about "
        "1e-8), which caps its accuracy near 1e-8 relative; OLS reaches round-off.",
        "",
        ("Every recovery meets the target." if ok else "Short of the target: see the tables."),
        "",
        f"Reproduce: `python validation/transmissions.py{' --quick' if args.quick else ''}`.",
    ])
    publish(NAME, text, args)
    return text


if __name__ == "__main__":
    main(sys.argv[1:])
