"""A model-based controller on an exported identified model: computed-torque tracking on the UR5 plant.

The plant is a UR5 carrying an unknown 2 kg point mass at the tool (`load_robot("ur5").with_payload(2.0)`),
behind the measurement-only interface (`mfid.plant.Plant`: noisy q, qd; the controller never sees ground
truth).  Steps:

1. collect an excitation log on that plant (Fourier excitation under joint PID, noisy measurements);
2. identify it with the physically consistent fit (URDF kinematics of the UR5, viscous + Coulomb + offset
   friction), export it to URDF (+ friction sidecar) and load the URDF back with `load_robot`;
   check that the loaded URDF reproduces the identified model's torques (target 1e-9);
3. track another joint trajectory with computed torque

       tau = M(q) (qdd_d + Kp e + Kd ed) + C(q, qd) qd + G(q) + friction(qd)

   evaluated (as one inverse-dynamics call at the commanded acceleration) with (a) the CAD URDF (no payload),
   (b) the exported identified URDF plus its sidecar offsets, (c) the true model (payload included);
   report the tracking RMSE per joint of the true joint angles against the reference.

Run:  python validation/computed_torque_exported.py [--quick]
      (with --write: rewrites validation/results/computed_torque_exported.md and .png; --quick: *_quick.*)
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from mfid.control import random_fourier_trajectory
from mfid.evaluation import validate
from mfid.export import export_urdf
from mfid.identification import identify
from mfid.plant import Noise, Plant
from mfid.robots import load_robot
from mfid.signals import prepare
from mfid.simulation import collect

from _common import (parse_args, Progress, add_output_arguments, bar_chart, blas_threads, exported_inverse_dynamics,
                     figure_path, load_exported_urdf, markdown_table, output_name, vec, write_result)

PAYLOAD_KG = 2.0
FRICTION = "viscous,coulomb,offset"
#: measurement noise of the plant: q [rad], qd [rad/s], tau [N m] (logged torque only)
NOISE = Noise(q=1e-5, qd=1e-4, tau=0.05)
#: closed-loop bandwidth of the computed-torque error dynamics e'' + Kd e' + Kp e = 0 [Hz]
BANDWIDTH_HZ = 2.0
URDF_TARGET = 1e-9


def track(plant_robot, controller_fn, traj, duration: float, dt: float, seed: int):
    """Computed-torque tracking of traj on a fresh plant of plant_robot; returns (errors (N, n), max |tau|)."""
    q0, qd0, _ = traj.evaluate(0.0)
    plant = Plant(plant_robot, dt=dt, q0=q0, qd0=qd0, noise=Noise(q=NOISE.q, qd=NOISE.qd), seed=seed)
    w = 2 * np.pi * BANDWIDTH_HZ
    kp, kd = w**2, 2 * w
    N = int(round(duration / dt))
    err = np.empty((N, plant_robot.n))
    tau_max = np.zeros(plant_robot.n)
    meas = plant.measure()
    for k in range(N):
        q_d, qd_d, qdd_d = traj.evaluate(meas.t)
        a = qdd_d + kp * (q_d - meas.q) + kd * (qd_d - meas.qd)
        tau = controller_fn(meas.q, meas.qd, a)
        tau_max = np.maximum(tau_max, np.abs(tau))
        meas = plant.step(tau)
        err[k] = traj.evaluate(meas.t)[0] - plant.ground_truth.q  # analysis only: the true angles
    return err, tau_max


def main(argv=None) -> str:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--excitation", type=float, default=30.0, help="excitation log length [s] (default 30)")
    parser.add_argument("--duration", type=float, default=20.0, help="tracking run length [s] (default 20)")
    parser.add_argument("--seed", type=int, default=5)
    add_output_arguments(parser)
    args = parse_args(parser, argv)
    name = output_name("computed_torque_exported", args.quick)
    excite_s, track_s = (4.0, 2.0) if args.quick else (args.excitation, args.duration)
    f_base = 0.3 if args.quick else 0.1  # quick: a faster excitation so that 4 s excite every base parameter
    dt = 1e-3
    true_robot = load_robot("ur5").with_payload(PAYLOAD_KG)
    cad = load_robot("ur5")
    progress = Progress(6)
    with blas_threads(1), tempfile.TemporaryDirectory() as tmp:
        log, summary = collect(true_robot, duration=excite_s, dt=dt, noise_q=NOISE.q, noise_qd=NOISE.qd,
                               noise_tau=NOISE.tau, seed=args.seed, f_base=f_base)
        progress.step(f"excitation log: {log.N} samples on the UR5 + {PAYLOAD_KG:g} kg plant "
                      f"(tracking RMSE of the PID {vec(summary.tracking_rmse)} rad)")
        train, test = log.split(0.8)
        t0 = time.perf_counter()
        model = identify(train, "physical", robot=cad, friction=FRICTION)
        fit_s = time.perf_counter() - t0
        v = validate(model, test, true_robot)  # its urdf_torque_rmse is the true model's (noise floor)
        tq, tqd, tqdd, ttau, _ = prepare(test)
        cad_rmse = np.sqrt(np.mean((ttau - cad.inverse_dynamics(tq, tqd, tqdd)) ** 2, axis=0))
        progress.step(f"identified (physically consistent, {fit_s:.1f} s): held-out torque RMSE "
                      f"{vec(v['torque_rmse'])} N m; CAD {vec(cad_rmse)} N m; true model {vec(v['urdf_torque_rmse'])} N m")
        path = export_urdf(model, Path(tmp) / "ur5_payload_identified.urdf")
        loaded, side = load_exported_urdf(path)
        q, qd, qdd = test.true("q"), test.true("qd"), test.true("qdd")
        ref = model.inverse_dynamics(q, qd, qdd)
        urdf_err = float(np.linalg.norm(exported_inverse_dynamics(loaded, side, q, qd, qdd) - ref)
                         / np.linalg.norm(ref))
        payload_mass = float(loaded.model.inertias[loaded.model.njoints - 1].mass
                             - cad.model.inertias[cad.model.njoints - 1].mass)
        progress.step(f"exported URDF loaded back: relative torque difference to the model {urdf_err:.2e}")

        rng = np.random.default_rng(args.seed + 100)
        traj = random_fourier_trajectory(cad.lower, cad.upper, np.minimum(cad.velocity_limit, 1.0), rng=rng,
                                         harmonics=5, f_base=0.2, margin=0.6)
        controllers = {
            "(a) CAD URDF (no payload)": lambda q_, qd_, a: cad.inverse_dynamics(q_, qd_, a),
            "(b) exported identified URDF + sidecar": lambda q_, qd_, a: exported_inverse_dynamics(
                loaded, side, q_, qd_, a),
            "(c) true model (payload included)": lambda q_, qd_, a: true_robot.inverse_dynamics(q_, qd_, a),
        }
        rows, rmse_all = [], {}
        for label, fn in controllers.items():
            t0 = time.perf_counter()
            err, tau_max = track(true_robot, fn, traj, track_s, dt, seed=args.seed + 200)
            rmse = np.sqrt(np.mean(err**2, axis=0))
            rmse_all[label] = rmse
            rows.append([label, *(1e3 * rmse), 1e3 * float(np.sqrt(np.mean(err**2))), 1e3 * float(np.abs(err).max())])
            progress.step(f"CTC with {label}: tracking RMSE {vec(1e3 * rmse)} mrad ({time.perf_counter() - t0:.1f} s)")
    n = cad.n
    header = ["model in the controller"] + [f"joint {j + 1} [mrad]" for j in range(n)] + ["all joints [mrad]",
                                                                                         "max abs error [mrad]"]
    a, b, c = (rows[i][-2] for i in range(3))
    bar_chart(figure_path(name, args.out), [f"j{j + 1}" for j in range(n)],
              {k: 1e3 * v for k, v in rmse_all.items()}, ylabel="tracking RMSE [mrad]",
              title=f"Computed torque on UR5 + {PAYLOAD_KG:g} kg", log=True)
    text = "\n".join([
        "# Computed-torque control with an exported identified URDF (UR5 + unknown 2 kg payload)",
        "",
        f"Plant: UR5 with a {PAYLOAD_KG:g} kg point mass at the tool, 1 kHz, RK4, measurement noise q {NOISE.q:g} rad, "
        f"qd {NOISE.qd:g} rad/s (the logged torque also {NOISE.tau:g} N m). Excitation log: {excite_s:g} s "
        f"(Fourier, base frequency {f_base:g} Hz, seed {args.seed}); identified on the first 80 %, "
        f"physically consistent, friction {FRICTION} ({fit_s:.1f} s; {excite_s * (1 - 0.8):g} s held out). Held-out torque "
        f"RMSE against the measured torques [N m]: identified {vec(v['torque_rmse'])}, CAD URDF {vec(cad_rmse)}, true "
        f"model {vec(v['urdf_torque_rmse'])} (the floor set by the torque noise and by qdd differentiated from the "
        f"noisy qd); {v['physical']['links_physically_consistent']}/{v['physical']['links']} links physically "
        f"consistent; PID saturated {100 * summary.saturated_fraction:.1f} % of the excitation steps.",
        "",
        f"Exported URDF loaded back with `load_robot(path, end_effector=..., gravity=sidecar['gravity'])`: relative "
        f"torque difference to the identified model {urdf_err:.2e} (target {URDF_TARGET:g}: "
        f"{'met' if urdf_err <= URDF_TARGET else 'NOT met'}). Its last link weighs {payload_mass:+.3f} kg more than "
        f"the CAD link (the payload is {PAYLOAD_KG:g} kg; the mass of the last link alone is not a base parameter, "
        "so this is indicative).",
        "",
        f"Tracking: {track_s:g} s of a new Fourier trajectory (base frequency 0.2 Hz, velocities up to 1 rad/s) with "
        f"computed torque, Kp = w^2, Kd = 2 w, w = 2 pi {BANDWIDTH_HZ:g} Hz, from measured (noisy) q and qd; errors "
        "of the true joint angles:",
        "",
        markdown_table(header, rows),
        "",
        f"The exported identified model tracks {a / b:.1f}x better than the CAD URDF (all-joint RMSE) and is within "
        f"{b / c:.2f}x of the true model.",
        "",
        f"Figure: `{name}.png`. Reproduce: `python validation/computed_torque_exported.py{' --quick' if args.quick else ''}`.",
    ])
    print(f"wrote {write_result(name, text, args.out)}")
    return text


if __name__ == "__main__":
    print(main())
