"""Payload identification and run-disagreement detection on a simulated UR5 (and the real Panda log as a
false-alarm check).

a. Payload recovery: a 2 kg body with a full inertia, its centre of mass 5.5 cm from the ``tool0`` origin,
   fixed to ``tool0`` of the UR5 (:func:`mfid.identification.payload.robot_with_payload`), identified with
   :func:`mfid.identification.payload.identify_payload` (the URDF's torque subtracted; weighted least squares,
   then the pseudo-inertia LMI fit).  Cases: exact states of a Fourier excitation (noise-free and, over
   seeds, with torque noise: the empirical spread beside the reported standard errors); the black-box plant
   tracking an excitation with a joint PID (noise-free, then with measurement noise on q, qd and tau); and on
   a physical model identified first from an unloaded plant log (``--base-model``).  Figures: the payload's
   mass, centre of mass and inertia errors, the largest |error| / standard error, the plausibility line.
b. Run disagreement (:mod:`mfid.identification.run_agreement`): multi-run logs through ``mfid.identify(...,
   "wls")`` (runs that disagree are refused unless ``accept_run_disagreement=True``): payload changes between
   runs must be flagged with the right runs; runs of one payload (torque noise only, over seeds) must not
   be; neither must the real Panda log cut into 4, 8 and 16 runs (one robot, but an imperfect model).  The
   physical pipeline tests changes of the last link's inertial parameters between runs (a payload or tool);
   the table also shows the same logs tested in every base direction (separate fits per run), the test's
   first version, which mistook the real log's model error for a change.

Run:  python3 validation/payload.py [--quick] [--write] [--data-dir DIR]
Only --write rewrites validation/results/payload.md (payload_quick.md with --quick).
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np
import pandas as pd
import pinocchio as pin

import mfid
from mfid.control.excitation import random_fourier_trajectory
from mfid.identification.payload import identify_payload, robot_with_payload
from mfid.identification.physical import check_runs, physical_regressor_for
from mfid.identification.run_agreement import check_run_agreement, equations_by_run, run_bounds, run_labels
from mfid.io import Dataset
from mfid.regressors import PhysicalRegressor, base_parameters
from mfid.regressors.friction import DEFAULT_FRICTION_SPEC
from mfid.robots import load_robot
from mfid.signals.preprocess import prepare_rows
from mfid.simulation import collect

from _common import add_output_arguments, markdown_table, parse_args, publish, shared

FRAME = "tool0"
PANDA_FILE = "panda_gaz2019_exciting.csv.gz"
NOISE_TAU = 0.3  # N m, exact-state cases
PLANT_NOISE = {"noise_q": 1e-5, "noise_qd": 1e-4, "noise_tau": 0.2}  # rad, rad/s, N m
RECOVERY_TARGET = 1e-6  # noise-free payload parameters, absolute


def true_payload() -> np.ndarray:
    inertia = np.array([[0.012, 0.001, 0.0], [0.001, 0.02, 0.002], [0.0, 0.002, 0.015]])
    return np.asarray(pin.Inertia(2.0, np.array([0.01, 0.02, 0.05]), inertia).toDynamicParameters()).ravel()


def fourier_log(base, robots, seconds: float, seed: int, noise: float = 0.0, rate: float = 100.0) -> Dataset:
    """One run per robot (labels 1..K): exact q, qd, qdd of a random Fourier excitation of ``base``'s limits,
    tau from that robot plus Gaussian torque noise [N m]."""
    rng = np.random.default_rng(seed)
    frames = []
    t = np.arange(int(seconds * rate)) / rate
    for k, rob in enumerate(robots):
        traj = random_fourier_trajectory(base.lower, base.upper, np.minimum(base.velocity_limit, 2.0), rng=rng)
        q, qd, qdd = traj.evaluate(t)
        tau = rob.inverse_dynamics(q, qd, qdd) + noise * rng.standard_normal(q.shape)
        frames.append(Dataset.from_arrays(q=q, qd=qd, qdd=qdd, tau=tau, t=t).frame.assign(trajectory=k + 1))
    return Dataset(pd.concat(frames, ignore_index=True), {"robot": base.name, "source": "simulated"})


def joined(datasets) -> Dataset:
    """Datasets as the runs 1..K of one log (``trajectory`` column), the first one's metadata."""
    frames = [d.frame.assign(trajectory=k + 1) for k, d in enumerate(datasets)]
    return Dataset(pd.concat(frames, ignore_index=True), datasets[0].meta)


def _row(case, res, truth, samples=None):
    err = res.parameters - truth
    return [case, samples or res.samples, f"{res.mass:.6g} +- {res.mass_std:.2g}",
            f"{1000 * np.linalg.norm(res.com - truth[1:4] / truth[0]):.3g}",
            float(np.abs(err).max()), float(np.abs(err / res.std).max()),
            "plausible" if res.plausible else "IMPLAUSIBLE: " + "; ".join(res.plausibility["flags"])]


def recovery_part(quick: bool):
    ur5 = load_robot("ur5")
    truth = true_payload()
    loaded = robot_with_payload(ur5, FRAME, truth)
    seconds, plant_s, seeds = (5.0, 3.0, 5) if quick else (20.0, 10.0, 30)
    rows, logs = [], {}
    res = identify_payload(fourier_log(ur5, [loaded], seconds, seed=1), ur5, frame=FRAME)
    rows.append(_row("exact states, noise-free", res, truth))
    exact_err = float(np.abs(res.parameters - truth).max())
    z, errs, stds = [], [], []
    for s in range(seeds):
        r = identify_payload(fourier_log(ur5, [loaded], seconds, seed=100 + s, noise=NOISE_TAU), ur5, frame=FRAME)
        errs.append(r.parameters - truth)
        stds.append(r.std)
        z.append(float((r.parameters - truth) @ np.linalg.solve(r.covariance, r.parameters - truth)))
    rows.append(_row(f"exact states, torque noise {NOISE_TAU} N m (seed 100 of {seeds})", identify_payload(
        fourier_log(ur5, [loaded], seconds, seed=100, noise=NOISE_TAU), ur5, frame=FRAME), truth))
    logs["plant_loaded"], _ = collect(loaded, duration=plant_s, seed=3)
    res = identify_payload(logs["plant_loaded"], ur5, frame=FRAME)
    rows.append(_row("plant + joint PID, noise-free (ZOH, central-difference qdd)", res, truth))
    plant_err = float(np.abs(res.parameters - truth).max())
    logs["plant_loaded_noisy"], _ = collect(loaded, duration=plant_s, seed=4, **PLANT_NOISE)
    rows.append(_row("plant, noise q 1e-5 rad, qd 1e-4 rad/s, tau 0.2 N m", identify_payload(
        logs["plant_loaded_noisy"], ur5, frame=FRAME), truth))
    rows.append(_row("plant, noisy, parallel filtering and decimation (decimate='auto')", identify_payload(
        logs["plant_loaded_noisy"], ur5, frame=FRAME, decimate="auto"), truth))
    logs["plant_empty_noisy"], _ = collect(ur5, duration=plant_s, seed=5, **PLANT_NOISE)
    base = mfid.identify(logs["plant_empty_noisy"], "physical", robot=ur5)
    res = identify_payload(logs["plant_loaded_noisy"], base, frame=FRAME)
    rows.append(_row("plant, noisy, on a physical model identified from an unloaded noisy plant log", res, truth))
    errs, stds = np.array(errs), np.array(stds)
    lines = ["## a. Payload recovery on a simulated UR5 (2 kg on tool0)", "",
             f"True payload (tool0 frame): mass 2 kg, centre of mass [10, 20, 50] mm, inertia about it "
             f"[Ixx, Ixy, Iyy, Ixz, Iyz, Izz] = [0.012, 0.001, 0.02, 0, 0.002, 0.015] kg m^2.  Exact-state logs: "
             f"{seconds:g} s at 100 Hz of a random 5-harmonic Fourier excitation; plant logs: {plant_s:g} s at 1 kHz.", "",
             markdown_table(["case", "samples", "mass [kg] +- std", "CoM error [mm]", "max |param error|",
                             "max |error| / std", "plausibility"], rows), "",
             f"Noise-free targets: exact states {exact_err:.2g}, plant {plant_err:.2g} (target <= {RECOVERY_TARGET:g}): "
             + ("met" if max(exact_err, plant_err) <= RECOVERY_TARGET else "NOT met") + ".", "",
             f"Covariance check over {seeds} seeds (exact states, torque noise {NOISE_TAU} N m): empirical std / "
             f"reported std per parameter, median {np.median(errs.std(0) / stds.mean(0)):.3g} (min "
             f"{np.min(errs.std(0) / stds.mean(0)):.3g}, max {np.max(errs.std(0) / stds.mean(0)):.3g}); mean NEES "
             f"{np.mean(z):.3g} (10 expected); mass error {np.mean(errs[:, 0]):+.2g} +- {np.std(errs[:, 0]):.2g} kg "
             f"(reported std {np.mean(stds[:, 0]):.2g} kg).  The base-model row's std leaves out the base model's "
             "own uncertainty (its torque is taken as exact).  On noise-free rows the std only reflects round-off "
             "and differentiation residuals, so |error| / std there is no noise statistic; on the noisy plant log "
             "without decimation the filtered residuals are correlated and the std is optimistic.", ""]
    return lines, logs


def _groups(agreement) -> str:
    return " ".join("{" + ",".join(agreement.labels[i] for i in g) + "}" for g in agreement.groups)


def _disagreement_row(case, expected, ds, robot):
    """The run check of ``ds`` as ``mfid.identify(ds, "wls")`` runs it (the last link's inertial parameters may
    differ between runs), and the same runs tested in every base direction (separate fits per run)."""
    q, qd, qdd, tau, _, rows = prepare_rows(ds)
    reg = physical_regressor_for(robot, DEFAULT_FRICTION_SPEC)
    base = base_parameters(reg, n_states=300, seed=0)
    eqs = equations_by_run(reg, q, qd, qdd, tau, run_bounds(ds, rows))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        a = check_runs(eqs, base, run_labels(ds), True, "log", vary=np.arange(10 * (reg.n_links - 1), 10 * reg.n_links))
    alt = check_run_agreement([[base.restrict_equations(x) for x in e] for e in eqs], run_labels(ds))
    ok = _groups(a) == expected if expected != "one group" else a.agree
    alt_text = ("flagged " + _groups(alt) if not alt.agree else "not flagged") + f" (excess {alt.excess:.3g})"
    return [case, "flagged" if not a.agree else "not flagged", _groups(a), f"{a.statistic:.3g}", f"{a.p_value:.2g}",
            float(a.excess), f"{max(a.pooled_ratio):.3g}", expected, "ok" if ok else "WRONG", alt_text]


def false_alarm_rate(seeds: int, runs: int = 4, N: int = 150) -> tuple[int, float]:
    """Flagged logs among ``seeds`` single-payload multi-run logs (random states, torque noise), the check
    exactly as identify runs it (:func:`mfid.identification.physical.check_runs`, the last link's parameters);
    and the largest excess seen."""
    ur5 = load_robot("ur5")
    loaded = robot_with_payload(ur5, FRAME, true_payload())
    reg = PhysicalRegressor(loaded)
    base = base_parameters(reg, n_states=300, seed=0)
    flagged, worst = 0, 0.0
    for s in range(seeds):
        rng = np.random.default_rng(1000 + s)
        eqs = []
        for _ in range(runs):
            q, qd, qdd = ur5.random_states(N, rng)
            tau = loaded.inverse_dynamics(q, qd, qdd) + NOISE_TAU * rng.standard_normal((N, 6))
            eqs.append(reg.joint_normal_equations(q, qd, qdd, tau))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            a = check_runs(eqs, base, [str(r + 1) for r in range(runs)], True, "log", vary=np.arange(50, 60))
        flagged += not a.agree
        worst = max(worst, a.excess)
    return flagged, worst


def disagreement_part(quick: bool, logs: dict):
    ur5 = load_robot("ur5")
    truth = true_payload()
    one_kg = truth.copy()
    one_kg[:4] *= 0.5
    small = truth * 0.1
    loaded, half, light = (robot_with_payload(ur5, FRAME, p) for p in (truth, one_kg, small))
    seconds = 3.0 if quick else 6.0
    rows = [
        _disagreement_row("4 runs: 0, 2, 0, 2 kg (exact states, tau noise 0.3 N m)", "{1,3} {2,4}",
                          fourier_log(ur5, [ur5, loaded, ur5, loaded], seconds, seed=7, noise=NOISE_TAU), ur5),
        _disagreement_row("6 runs: 0, 1, 2, 0, 1, 2 kg tools", "{1,4} {2,5} {3,6}",
                          fourier_log(ur5, [ur5, half, loaded] * 2, seconds, seed=8, noise=NOISE_TAU), ur5),
        _disagreement_row("3 runs: 0, 0.2, 0.2 kg (small payload)", "{2,3} {1}",
                          fourier_log(ur5, [ur5, light, light], seconds, seed=9, noise=NOISE_TAU), ur5),
        _disagreement_row("4 runs, one 2 kg payload (tau noise 0.3 N m)", "one group",
                          fourier_log(ur5, [loaded] * 4, seconds, seed=10, noise=NOISE_TAU), ur5),
        _disagreement_row("plant: unloaded run, then 2 kg run (noisy)", "{1} {2}",
                          joined([logs["plant_empty_noisy"], logs["plant_loaded_noisy"]]), ur5),
    ]
    if not quick:
        panda = mfid.read_dataset(shared(PANDA_FILE))
        panda_robot = load_robot("panda")
        for k in (4, 8, 16):
            label = np.repeat(np.arange(1, k + 1), int(np.ceil(panda.N / k)))[:panda.N]
            rows.append(_disagreement_row(f"real Panda log cut into {k} runs (one robot)", "one group",
                                          panda.with_columns(trajectory=label), panda_robot))
    seeds = 5 if quick else 40
    flagged, worst = false_alarm_rate(seeds)
    lines = ["## b. Run disagreement (the check `mfid.identify(..., \"wls\")` runs; accepted here to see the groups)",
             "",
             markdown_table(["log", "result", "groups found", "F", "p", "excess [noise var.]",
                             "max pooled RMS / noise", "expected", "verdict",
                             "every base direction (separate fits)"], rows), "",
             "Groups are listed largest first (ties: first run first); a refused fit names the runs outside the "
             "largest group.  Flagged = F test p < 1e-3 AND excess > 0.25 (the pooled fit's extra mean squared "
             "residual in units of the within-run noise variance); F, p and excess are those of all runs pooled "
             "against every run with its own deviation.", "",
             f"False alarms: {flagged} of {seeds} single-payload logs (4 runs of 150 random states, torque noise "
             f"{NOISE_TAU} N m) flagged; largest excess {worst:.3g}.", ""]
    return lines


def main(argv=None) -> str:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_output_arguments(parser, data=True)
    args = parse_args(parser, argv)
    t0 = time.perf_counter()
    lines = ["# Payload identification and run disagreement" + (" (quick run)" if args.quick else ""), "",
             f"mfid {mfid.__version__}; command: `python3 validation/payload.py" + (" --quick" if args.quick else "")
             + "`.", ""]
    part, logs = recovery_part(args.quick)
    lines += part
    lines += disagreement_part(args.quick, logs)
    lines += [f"Total run time {time.perf_counter() - t0:.0f} s."]
    text = "\n".join(lines) + "\n"
    publish("payload", text, args)
    return text


if __name__ == "__main__":
    main()
