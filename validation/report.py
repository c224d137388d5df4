"""Validation report: every identification method on simulated arms at two noise levels.

{planar2, ur5, panda, z1} x {OLS, WLS, physically consistent, kinematics-free RLS (linear basis),
kinematics-free batch (linear basis; trig:2 for planar2)} x {low, high} noise.  For each robot and noise
level one excitation log is simulated on the black-box plant (Fourier excitation under joint PID, 1 kHz,
noisy q, qd and torque; qdd differentiated from the noisy qd after a 20 Hz zero-phase filter), every
method is fitted on the first 70 % and scored on the last 30 % with `mfid.evaluation.validate` against
the Pinocchio ground truth:

- torque NRMSE (RMSE / RMS of the measured torque, mean over joints) on the held-out part;
- base-parameter error against the URDF's true base parameters and NEES (physical methods);
- relative errors of M, C qd and G against Pinocchio at the held-out true states;
- fraction of held-out states with M positive definite; pseudo-inertia consistency (physical methods);
- fit time (wall clock of `identify`).

One line is printed per finished case with the elapsed time.  Logs are 15 s (planar2 20 s); z1's plant
integrates its stiff URDF friction with an implicit step (compiled: ~0.07 ms per simulated step).

Run:  python validation/report.py [--quick] [--robots planar2,ur5,...]
      (with --write: rewrites validation/results/report.md and report_*.png; --quick: planar2 only, 3 s logs, *_quick.*)
"""

from __future__ import annotations

import argparse
import time
import traceback

import numpy as np

from mfid.errors import MfidError
from mfid.evaluation import validate
from mfid.identification import identify
from mfid.robots import load_robot
from mfid.simulation import collect

from _common import (parse_args, Progress, add_output_arguments, bar_chart, blas_threads, figure_path, markdown_table,
                     output_name, write_result)

ROBOTS = ("planar2", "ur5", "panda", "z1")
#: log length per robot [s]
DURATIONS = {"planar2": 20.0, "ur5": 15.0, "panda": 15.0, "z1": 15.0}
#: noise std: q [rad], qd [rad/s], tau [N m] (the torque noise is scaled per robot by TAU_SCALE)
LEVELS = {"low": (1e-5, 1e-4, 0.01), "high": (1e-4, 1e-3, 0.1)}
TAU_SCALE = {"planar2": 1.0, "ur5": 5.0, "panda": 2.0, "z1": 1.0}
FRICTION = "viscous,coulomb,offset"
#: closed-loop bandwidth of the excitation PID [Hz] (collect()'s default; 4 Hz made the Panda and Kinova
#: loops chatter at 1 kHz, with 25 % of the steps torque-saturated).
EXCITATION_BANDWIDTH_HZ = 2.0
METHODS = ("OLS", "WLS", "physical", "RLS", "batch")
PHYSICAL = ("OLS", "WLS", "physical")


def _method_kwargs(label: str, robot_name: str, robot) -> tuple[str, dict]:
    if label in PHYSICAL:
        return label.lower(), {"robot": robot, "friction": FRICTION}
    basis = "trig:2" if (label == "batch" and robot_name == "planar2") else "linear"
    return label.lower(), {"basis": basis}


def run_case(robot_name: str, level: str, duration: float, f_base: float, seed: int, progress: Progress):
    """Simulate one log and score every method on it; returns a list of result dicts."""
    robot = load_robot(robot_name)
    nq, nqd, ntau = LEVELS[level]
    t0 = time.perf_counter()
    log, summary = collect(robot_name, duration=duration, noise_q=nq, noise_qd=nqd,
                           noise_tau=ntau * TAU_SCALE[robot_name], seed=seed, f_base=f_base,
                           bandwidth_hz=EXCITATION_BANDWIDTH_HZ)
    sim_s = time.perf_counter() - t0
    train, test = log.split(0.7)
    progress.note(f"{robot_name} {level}: simulated {duration:g} s log in {sim_s:.1f} s "
                  f"({1e3 * summary.seconds_per_step:.2f} ms per step, torque saturated at "
                  f"{100 * summary.saturated_fraction:.1f} % of the steps)")
    results = []
    for label in METHODS:
        method, kw = _method_kwargs(label, robot_name, robot)
        res = {"robot": robot_name, "noise": level, "method": label,
               "detail": kw.get("basis", FRICTION if label in PHYSICAL else ""), "sim_s": sim_s,
               "duration": duration, "saturated": summary.saturated_fraction,
               "tracking": float(np.max(summary.tracking_rmse))}
        t0 = time.perf_counter()
        try:
            model = identify(train, method, **kw)
            res["fit_s"] = time.perf_counter() - t0
            v = validate(model, test, robot)
        except MfidError as exc:  # an unexcited log or a failed solver: reported, not hidden
            res["fit_s"] = time.perf_counter() - t0
            res["error"] = f"{type(exc).__name__}: {' '.join(str(exc).split())[:160]}".replace("|", "/")
            results.append(res)
            progress.step(f"{robot_name} {level} {label}: FAILED {res['error']}")
            continue
        except Exception:  # noqa: BLE001 - a crash of one case must not lose the others
            res["fit_s"] = time.perf_counter() - t0
            res["error"] = "crash: " + traceback.format_exc(limit=1).splitlines()[-1][:160].replace("|", "/")
            results.append(res)
            progress.step(f"{robot_name} {level} {label}: CRASHED {res['error']}")
            continue
        g, c = v["ground_truth"], v["consistency"]
        rmse, rms, urdf = (np.asarray(v[k]) for k in ("torque_rmse", "torque_rms", "urdf_torque_rmse"))
        res.update({"nrmse": float(np.mean(v["torque_nrmse"])), "urdf_nrmse": float(np.mean(urdf / rms)),
            "pooled": float(np.linalg.norm(rmse) / np.linalg.norm(rms)),
            "urdf_pooled": float(np.linalg.norm(urdf) / np.linalg.norm(rms)),
            "M": g["M_error"], "Cqd": g["Cqd_error"], "G": g["G_error"],
            "pd": c["M_positive_definite_fraction"], "rank": model.info.get("rank"),
            "p": model.info.get("parameters")})
        if "physical" in v:
            p = v["physical"]
            res.update({"base_err": p.get("base_parameter_error"), "nees": p.get("nees"),
                        "links": f"{p['links_physically_consistent']}/{p['links']}"})
        results.append(res)
        progress.step(f"{robot_name} {level} {label}: NRMSE {res['nrmse']:.3g}, M err {res['M']:.3g}, "
                      f"fit {res['fit_s']:.1f} s")
    return results


class _Progress(Progress):
    def note(self, text: str) -> None:
        print(f"[{'':>{2 * len(str(self.total)) + 1}} {self.elapsed():7.1f} s] {text}", file=self.stream, flush=True)


def _fmt(x, spec=".3g"):
    return "-" if x is None else format(x, spec)


def tables(results) -> tuple[str, str]:
    header = ["robot", "noise", "method", "basis / friction", "rank/p", "torque NRMSE", "pooled NRMSE",
              "base-param error",
              "NEES", "M error", "C qd error", "G error", "M PD fraction", "PSD pseudo-inertias", "fit [s]"]
    rows = []
    for r in results:
        if "error" in r:
            rows.append([r["robot"], r["noise"], r["method"], r["detail"], "-", r["error"], "-", "-", "-", "-", "-",
                         "-", "-", "-", r["fit_s"]])
            continue
        rows.append([r["robot"], r["noise"], r["method"], r["detail"], f"{r['rank']}/{r['p']}", r["nrmse"],
                     r["pooled"], r.get("base_err", "-"), r.get("nees", "-"), r["M"], r["Cqd"], r["G"], r["pd"],
                     r.get("links", "-"), r["fit_s"]])
    # pivot: NRMSE per case (rows) and method (columns), with the true model's NRMSE on the same data
    cases = list(dict.fromkeys((r["robot"], r["noise"]) for r in results))
    piv_header = ["robot", "noise"] + [f"{m} NRMSE" for m in METHODS] + ["true model NRMSE (same data)",
                                                                           "true model pooled NRMSE"]
    piv = []
    for rob, lev in cases:
        sel = {r["method"]: r for r in results if (r["robot"], r["noise"]) == (rob, lev)}
        ok = [r for r in sel.values() if "urdf_nrmse" in r]
        piv.append([rob, lev] + [sel[m]["nrmse"] if m in sel and "nrmse" in sel[m] else "failed" for m in METHODS]
                   + ([ok[0]["urdf_nrmse"], ok[0]["urdf_pooled"]] if ok else ["-", "-"]))
    return markdown_table(header, rows), markdown_table(piv_header, piv)


def figures(results, name, folder):
    cases = list(dict.fromkeys((r["robot"], r["noise"]) for r in results))
    labels = [f"{rob} {lev}" for rob, lev in cases]

    def series(key):
        out = {}
        for m in METHODS:
            vals = []
            for case in cases:
                r = next((r for r in results if (r["robot"], r["noise"]) == case and r["method"] == m), None)
                vals.append(np.nan if r is None or key not in r or r[key] is None else r[key])
            out[m] = vals
        return out

    paths = []
    for key, ylabel, title in [("nrmse", "torque NRMSE (held out)", "Held-out torque NRMSE"),
                               ("M", "relative M error", "Mass matrix error vs Pinocchio"),
                               ("G", "relative G error", "Gravity error vs Pinocchio"),
                               ("fit_s", "fit time [s]", "Fit time")]:
        paths.append(bar_chart(figure_path(f"{name}_{key}", folder), labels, series(key), ylabel=ylabel,
                               title=title, log=True))
    return paths


def main(argv=None) -> str:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", default=",".join(ROBOTS), help="comma list (default planar2,ur5,panda,z1)")
    parser.add_argument("--seed", type=int, default=21)
    add_output_arguments(parser)
    args = parse_args(parser, argv)
    name = output_name("report", args.quick)
    robots = ["planar2"] if args.quick else [r.strip() for r in args.robots.split(",") if r.strip()]
    unknown = [r for r in robots if r not in DURATIONS]
    if unknown:
        parser.error(f"unknown robot(s) {unknown}: expected some of {', '.join(ROBOTS)}")
    durations = {r: 3.0 for r in robots} if args.quick else {r: DURATIONS[r] for r in robots}
    f_base = 0.5 if args.quick else 0.1
    progress = _Progress(len(robots) * len(LEVELS) * len(METHODS))
    results = []
    with blas_threads(1):
        for rob in robots:
            for level in LEVELS:
                results += run_case(rob, level, durations[rob], f_base, args.seed, progress)
    full_table, pivot = tables(results)
    figs = figures(results, name, args.out)
    failed = [f"{r['robot']} {r['noise']} {r['method']}" for r in results if "error" in r]
    sim = {(r["robot"], r["noise"]): (r["sim_s"], r["saturated"], r["tracking"]) for r in results}
    text = "\n".join([
        "# Validation report: identification methods on simulated arms" + (" (QUICK)" if args.quick else ""),
        "",
        "Excitation logs on the black-box plant (Fourier series, 5 harmonics, base frequency "
        f"{f_base:g} Hz, joint PID with a {EXCITATION_BANDWIDTH_HZ:g} Hz closed-loop bandwidth, 1 kHz, seed {args.seed}): "
        + ", ".join(f"{r} {durations[r]:g} s" for r in robots)
        + ". Noise std (q [rad], qd [rad/s], tau [N m] x robot scale "
        + ", ".join(f"{r} {TAU_SCALE[r]:g}" for r in robots) + "): "
        + ", ".join(f"{k} = {v}" for k, v in LEVELS.items())
        + ". qdd: central differences of the noisy qd after a 20 Hz zero-phase Butterworth. Trained on the first "
        "70 %, scored on the last 30 %. Physical methods: URDF kinematics, friction " + FRICTION
        + "; RLS: linear basis, lam = 1; batch: linear basis (trig:2 on planar2), M(q) >= 1e-6 I on the training "
        "states. Errors relative (Frobenius / 2-norm over up to 2000 held-out true states). NRMSE = RMSE / RMS of "
        "the measured torque, mean over joints (dominated by the light wrist joints, whose torques are close to the "
        "noise); pooled NRMSE = ||RMSE|| / ||RMS|| over the joints (dominated by the heavy ones). The true model "
        "evaluated on the same measured data shows what the noise and the differentiated qd allow: a fit can go "
        "slightly below it by absorbing part of the qdd filter's bias. NEES = e^T Sigma^-1 e / r with the fit's own "
        "covariance: about 1 when the Cramér-Rao bound describes the error; far above 1 the error is a bias (here "
        "mostly from qdd differentiated from the noisy qd: errors in the variables, which the torque-noise CRB does "
        "not cover).",
        "",
        "## Held-out torque NRMSE per method",
        "",
        pivot,
        "",
        "## All metrics",
        "",
        full_table,
        "",
        ("Every case ran." if not failed else "Failed cases (reported, not hidden): " + ", ".join(failed) + "."),
        "",
        "Logs (simulation time; fraction of torque-saturated steps; worst joint's PID tracking RMSE): "
        + ", ".join(f"{r} {lev} {s:.0f} s, {100 * sat:.1f} %, {trk:.3g} rad" for (r, lev), (s, sat, trk) in sim.items())
        + f". Total {progress.elapsed():.0f} s."
        + (" On z1 the last joint (inertia ~1e-3 kg m^2 against its URDF Coulomb friction) sticks and slips under the "
           "PID: the worst tracking RMSE is that joint's. Its stick-slip within a 1 ms sample is not what the "
           "sampled regressor (friction at qd_k) describes, so no pairing of the logged columns identifies z1's "
           "OLS/WLS base parameters, with or without the zero-order-hold alignment (tau_(k-1) + tau_k) / 2 that the "
           "other arms need (noise-free table in exact_recovery.md); the physically consistent fit is the usable "
           "one there, and from the ground-truth columns every method reaches 1e-10." if "z1" in robots
           else ""),
        "",
        "Figures: " + ", ".join(f"`{p.name}`" for p in figs) + ".",
        "",
        f"Reproduce: `python validation/report.py{' --quick' if args.quick else ''}`.",
    ])
    print(f"wrote {write_result(name, text, args.out)}")
    return text


if __name__ == "__main__":
    print(main())
