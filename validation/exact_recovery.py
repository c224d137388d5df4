"""Exact recovery from noise-free simulated logs: base parameters and held-out torques to 1e-8.

For ur5, panda, kinova (three continuous joints) and z1 (URDF damping and Coulomb friction), an
excitation log is simulated on the black-box plant (Fourier excitation under joint PID, 1 kHz) and
its ground-truth columns (true q, qd, qdd and applied torque: noise-free) are identified on the
first 70 % with OLS, WLS and the physically consistent fit (viscous + Coulomb + offset friction).
Scored against the URDF's true parameters:

- base-parameter error ||beta - K pi_true|| / ||K pi_true||;
- held-out torque error ||tau_model - tau_true|| / ||tau_true|| on the last 30 % of the log;
- for the physical fit: the smallest pseudo-inertia eigenvalue (>= 0: physically consistent) and the
  URDF round trip: the exported URDF (+ friction sidecar) loaded back by Pinocchio against the
  model's own torques at the held-out states (target 1e-9).

Target: 1e-8 for the base parameters and the torques.

Run:  python validation/exact_recovery.py [--quick] [--duration S]
      (with --write: rewrites validation/results/exact_recovery.md and exact_recovery.png; --quick: *_quick.*)
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from mfid.estimators import PhysicallyConsistentLeastSquares
from mfid.evaluation import validate
from mfid.export import export_urdf
from mfid.identification import identify
from mfid.io import Dataset
from mfid.regressors import PhysicalRegressor, base_parameters
from mfid.robots import load_robot
from mfid.simulation import collect

from _common import (parse_args, Progress, add_output_arguments, bar_chart, blas_threads, exported_inverse_dynamics,
                     figure_path, load_exported_urdf, markdown_table, output_name,
                     write_result)

ROBOTS = ("ur5", "panda", "kinova", "z1")
QUICK_ROBOTS = ("ur5", "kinova")
METHODS = ("ols", "wls", "physical")
ZOH_ROBOTS = ("planar2", "ur5", "z1")  # the logged-columns comparison
TARGET = 1e-8
URDF_TARGET = 1e-9
FRICTION = "viscous,coulomb,offset"
#: PID bandwidth of the excitation [Hz]: collect()'s default (4 Hz made the Panda and Kinova loops chatter)
#: (torque saturation, qdd ~1e3 rad/s^2); the ground-truth columns would still be exact, but 2 Hz gives the
#: smooth excitation an identification experiment would use
EXCITATION_BANDWIDTH_HZ = 2.0
#: Clarabel settings for the tight physical fit (defaults are about 1e-8)
#: (1e-12 made Clarabel stop "optimal_inaccurate" on kinova, and the SCS fallback is less accurate)
TIGHT_CLARABEL = {"tol_gap_abs": 1e-11, "tol_gap_rel": 1e-11, "tol_feas": 1e-11}


def _rel(a, b) -> float:
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


def noise_free_log(name: str, duration: float, seed: int, f_base: float) -> tuple[Dataset, dict]:
    """Ground-truth columns of a simulated excitation log as a Dataset (q, qd, qdd, tau exact)."""
    log, summary = collect(name, duration=duration, seed=seed, f_base=f_base, bandwidth_hz=EXCITATION_BANDWIDTH_HZ)
    ds = Dataset.from_arrays(q=log.true("q"), qd=log.true("qd"), qdd=log.true("qdd"), tau=log.true("tau"), t=log.t,
                             meta={"robot": name, "source": "simulated, ground-truth columns"})
    return ds, summary


def run(robots, duration: float, f_base: float, seed: int, progress: Progress, tmp: Path):
    rows = []
    for name in robots:
        robot = load_robot(name)
        t0 = time.perf_counter()
        ds, summary = noise_free_log(name, duration, seed, f_base)
        sim_s = time.perf_counter() - t0
        train, test = ds.split(0.7)
        friction = ("damping + Coulomb" if np.any(robot.damping) and np.any(robot.coulomb) else
                    "damping" if np.any(robot.damping) else "Coulomb" if np.any(robot.coulomb) else "none")
        for method in METHODS:
            t0 = time.perf_counter()
            # check_units_against_limits=False: the unit sanity check (|tau| < 1e-3 of the effort limit looks
            # like a wrong scale) fires on kinova's simulated joint 6, whose torques stay below 2.2e-3 N m
            # (20 N m limit): a tiny last-link inertia, not a unit error
            model = identify(train, method, robot=robot, friction=FRICTION, check_units_against_limits=False)
            fit_s = time.perf_counter() - t0
            v = validate(model, test, robot)
            pred = model.inverse_dynamics(test.q, test.qd, test.qdd)
            e_tau = _rel(pred, test.tau)
            e_base = v["physical"]["base_parameter_error"]
            min_eig = v["physical"]["pseudo_inertia_min_eigenvalue"]
            e_urdf = float("nan")
            if method == "physical":
                path = export_urdf(model, tmp / f"{name}_identified.urdf")
                loaded, side = load_exported_urdf(path)
                e_urdf = _rel(exported_inverse_dynamics(loaded, side, test.q, test.qd, test.qdd), pred)
            ok = e_base <= TARGET and e_tau <= TARGET and (method != "physical" or (e_urdf <= URDF_TARGET
                                                                                     and min_eig >= 0))
            solver = (f"{model.info['solver']} {model.info['status']}" if method == "physical" else "closed form")
            rows.append([name, friction, f"{train.N}/{test.N}", method, f"{model.info['rank']}/{model.info['parameters']}",
                         model.info["condition_number_normalized"], solver, e_base, e_tau, min_eig,
                         e_urdf if method == "physical" else "-", fit_s, "yes" if ok else "NO"])
            progress.step(f"{name} {method}: base error {e_base:.2e}, held-out torque error {e_tau:.2e}"
                          + (f", URDF round trip {e_urdf:.2e}" if method == "physical" else "")
                          + f" (simulated {duration:g} s in {sim_s:.1f} s, fit {fit_s:.1f} s)")
        rows.append(_tight_physical(robot, name, friction, train, test))
        progress.step(f"{name} {rows[-1][3]}: base error {rows[-1][7]:.2e}, held-out torque error {rows[-1][8]:.2e}")
    return rows


def _tight_physical(robot, name, friction, train, test):
    """The physically consistent fit through the estimator API with Clarabel tolerances 1e-11.

    identify() solves with Clarabel's default tolerances (about 1e-8) and has no argument to pass
    solver options; on an ill-conditioned log (kinova, cond ~ 6e4) that tolerance shows in the
    base parameters.  Same regressor, base projection (500 random states, seed 0) and friction."""
    reg = PhysicalRegressor(robot, friction=tuple(FRICTION.split(",")))
    base = base_parameters(reg, n_states=500, seed=0)
    t0 = time.perf_counter()
    eqs = reg.joint_normal_equations(train.q, train.qd, train.qdd, train.tau)
    est = PhysicallyConsistentLeastSquares(reg.n_links, nonnegative=reg.nonnegative_indices,
                                           solver_options={"CLARABEL": TIGHT_CLARABEL}).fit(eqs, base)
    fit_s = time.perf_counter() - t0
    truth = base.to_base(reg.true_parameters())
    e_base = _rel(est.base_parameters_, truth)
    e_tau = _rel(reg.regressor(test.q, test.qd, test.qdd) @ est.parameters_, test.tau)
    min_eig = float(est.pseudo_inertia_eigenvalues_.min())
    ok = e_base <= TARGET and e_tau <= TARGET and min_eig >= 0
    return [name, friction, f"{train.N}/{test.N}", "physical, Clarabel tol 1e-11", f"{base.rank}/{reg.p}",
            est.condition_number_normalized_, " then ".join(f"{a} {b}" for a, b in est.attempts_), e_base, e_tau,
            min_eig, "-", fit_s, "yes" if ok else "NO"]


def zoh_rows(duration: float, f_base: float, seed: int, progress: Progress, robots=ZOH_ROBOTS) -> list[list]:
    """Noise-free logs identified from their *logged* columns (qd differentiated by central differences,
    tau held over [t_k, t_k + dt)): WLS base-parameter error with and without the zero-order-hold
    alignment of `prepare` ((tau_(k-1) + tau_k) / 2, selected by the metadata key tau_hold = zoh)."""
    rows = []
    for name in robots:
        robot = load_robot(name)
        log, _ = collect(name, duration=duration, seed=seed, f_base=f_base, bandwidth_hz=EXCITATION_BANDWIDTH_HZ)
        plain = Dataset.from_arrays(t=log.t, q=log.q, qd=log.qd, qdd=log.qdd, tau=log.tau,
                                    meta={k: v for k, v in log.meta.items() if k != "tau_hold"})
        for label, ds in (("(tau_(k-1) + tau_k) / 2 (tau_hold = zoh)", log), ("tau_k (no tau_hold key)", plain)):
            train, test = ds.split(0.7)
            model = identify(train, "wls", robot=robot, friction=FRICTION)
            v = validate(model, test, robot)
            rows.append([name, label, v["physical"]["base_parameter_error"], float(np.mean(v["torque_nrmse"]))])
            progress.step(f"{name} logged columns, torque {label}: base-parameter error {rows[-1][2]:.2e}")
    return rows


def main(argv=None) -> str:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=10.0, help="seconds per simulated log (default 10)")
    parser.add_argument("--seed", type=int, default=1)
    add_output_arguments(parser)
    args = parse_args(parser, argv)
    name = output_name("exact_recovery", args.quick)
    # quick: 2 s logs with a 5x faster excitation
    # quick (the test suite's run): ur5 and kinova (continuous joints, the ill-conditioned log) only
    robots = QUICK_ROBOTS if args.quick else ROBOTS
    durations = {r: 2.0 for r in robots} if args.quick else {r: args.duration for r in robots}
    f_base = 0.5 if args.quick else 0.1
    zoh = ZOH_ROBOTS[:2] if args.quick else ZOH_ROBOTS
    progress = Progress(len(robots) * (len(METHODS) + 1) + 2 * len(zoh))
    rows = []
    with blas_threads(1), tempfile.TemporaryDirectory() as tmp:
        for r in robots:
            rows += run([r], durations[r], f_base, args.seed, progress, Path(tmp))
        zrows = zoh_rows(durations["ur5"], f_base, args.seed, progress, zoh)
    header = ["robot", "URDF friction", "train/test samples", "method", "rank/p", "cond (normalized)", "solver",
              "base-parameter error", "held-out torque error", "min pseudo-inertia eigenvalue",
              "exported URDF vs model", "fit [s]", f"all <= {TARGET:g}"]
    failed = [f"{r[0]} {r[3]}" for r in rows if r[-1] != "yes"]
    labels = [f"{r[0]}\n{r[3].replace(', Clarabel tol 1e-11', ' (tol 1e-11)')}" for r in rows]
    bar_chart(figure_path(name, args.out), labels,
              {"base parameters": [r[7] for r in rows], "held-out torques": [r[8] for r in rows],
               "exported URDF vs model": [r[10] if r[3] == "physical" else np.nan for r in rows]},
              ylabel="relative error", title="Exact recovery from noise-free logs", log=True)
    text = "\n".join([
        "# Exact recovery from noise-free simulated logs",
        "",
        "Excitation logs on the black-box plant (Fourier series, 5 harmonics, base frequency "
        f"{f_base:g} Hz, joint PID with a {EXCITATION_BANDWIDTH_HZ:g} Hz bandwidth, 1 kHz, seed {args.seed}), durations "
        + ", ".join(f"{r} {durations[r]:g} s" for r in robots)
        + "; identified from the ground-truth columns (true q, qd, qdd and applied torque) of the first 70 %, "
        f"scored on the last 30 %. Friction model {FRICTION} (the true offsets are zero). Errors are relative "
        "(2-norms); base parameters against K pi_true of the URDF. The exported URDF column compares the "
        "identified URDF loaded back by Pinocchio (plus the sidecar's offsets) with the model's own torques "
        f"(target {URDF_TARGET:g}). min pseudo-inertia eigenvalue: over all links of the fitted standard "
        "parameters (OLS/WLS give the standard vector closest to the URDF that reproduces the base parameters).",
        "",
        markdown_table(header, rows),
        "",
        ("Every case meets the targets." if not failed else "Short of the target: " + ", ".join(failed) + "."),
        "",
        "The physically consistent fit is an interior-point (Clarabel) solution: `identify(..., 'physical')` "
        "uses Clarabel's default tolerances (about 1e-8), which cap its accuracy at about 1e-9 to 1e-8 relative "
        "and more on ill-conditioned logs (`identify(..., solver_options=...)` tightens them). The row 'physical, "
        "Clarabel tol 1e-11' is the same estimator called through `PhysicallyConsistentLeastSquares` with "
        f"solver_options {TIGHT_CLARABEL}: the remaining error is then the round-off of the normal equations "
        "(about machine epsilon times the squared condition number).",
        "",
        "## From the logged columns: zero-order-hold timing",
        "",
        "The same kind of noise-free logs, identified (WLS) from what a robot logs instead of the ground truth: "
        "qdd by central differences of the sampled qd, and the torque that the digital controller held over "
        "[t_k, t_k + dt). The central difference is the mean acceleration over [t_(k-1), t_(k+1)], under "
        "tau_(k-1) then tau_k: pairing it with tau_k alone is a half-step timing error. z1 is the exception: "
        "its wrist sticks and slips within a sample, which no pairing of sampled columns describes: its "
        "OLS/WLS fits from the logged columns are unusable either way (the physically consistent fit copes "
        "better, report.md).",
        "",
        markdown_table(["robot", "torque paired with qdd_k", "base-parameter error", "held-out torque NRMSE (mean)"],
                       zrows),
        "",
        f"Figure: `{name}.png`. Reproduce: `python validation/exact_recovery.py{' --quick' if args.quick else ''}`.",
    ])
    print(f"wrote {write_result(name, text, args.out)}")
    return text


if __name__ == "__main__":
    print(main())
