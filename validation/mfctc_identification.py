"""Identification from the model-free controller's logs vs from joint-PID excitation logs (issue 13).

For planar2, ur5 and panda: a 30 s MF-CTC ``excite-task`` log (tracking RMSE, the controller's Jacobian
error and the joint range printed, limits checked) and a joint-PID Fourier excitation log (``collect``
controller ``excite``) of the same length and noise; every method (physical, batch, rls) is fitted on
each and scored on two common held-out logs (another excite-task run and another PID excitation run,
other seeds, 10 s each): torque RMSE (over all joints), parameter error (base-parameter error for
physical, best-in-class error for batch/rls: :func:`mfid.best_in_class.parameter_error`), M/C/G errors
(:func:`mfid.evaluation.evaluate` with the robot, on the PID test log), the plausibility of the physical
fits against the URDF (link masses / URDF masses, centres of mass inside their boxes), and the condition
number of the physical base regressor on each training log.  Target: the MF-CTC-log fit within 2x the
PID-log fit's held-out torque error, for physical and batch.

The physical fits use a fixed small prior (``prior_weight=1e-4``, centre-of-mass box bounds; one solve, not
the auto weight's grid): the simulation's URDF is its truth, so a strong prior toward it would hide what the
log leaves undetermined, and none at all leaves those directions implausible.  Fits and scores after
parallel filtering and decimation (``decimate="auto"``), as the pipelines do; the robots run in parallel
processes (``--workers``).  The physical pipeline's default ``filtering="auto"`` takes the MF-CTC logs
(controller ``mfctc``) at the regressor level (``mfid identify --filtering regressor``: the zero-order-hold
equations from the raw samples, the regressor and the torque filtered together,
:mod:`mfid.identification.regressor_filtering`) and the PID logs as filtered states; the row ``physical-states``
is the same pipeline with ``filtering="states"`` on both: the estimated-Jacobian controller's
torque chatters at the Nyquist rate in a few per cent of the steps, and filtering q, qd and tau before building
the (nonlinear) regressor leaves an equation error that biases the pipeline's fit (printed per log: the chatter
fraction and the true parameters' RMSE after the table's preprocessing, the floor of every fit on that log).

planar2's MF-CTC logs run an elbow-crossing variant of its excite-task path (:func:`elbow_crossing_scenario`):
the family's path stays on one elbow branch, where the kinematics-free basis, fitted there, extrapolates on the
PID test log that covers both.

Run: ``python3 validation/mfctc_identification.py [--quick] [--write] [--workers N] [--robots R1,R2]
[--methods M1,M2] [--noise-free] [--cache DIR]`` (``--quick``: planar2 only, 5 s training and 2 s test logs;
``--write`` rewrites validation/results/mfctc_identification.md, or ``mfctc_identification_noise_free.md`` with
``--noise-free``: logs without measurement noise, to separate the noise's bias from the deterministic one;
``--methods`` also takes ``iv`` and ``didim`` (:mod:`mfid.identification.closed_loop`); ``--cache DIR`` keeps
the simulated logs between runs while iterating).
"""

from __future__ import annotations

import argparse
import pickle
import sys
import time
from pathlib import Path
from concurrent.futures import ProcessPoolExecutor

import numpy as np
from _common import add_output_arguments, footer, markdown_table, parse_args, publish

import mfid
from mfid.best_in_class import parameter_error
from mfid.evaluation import evaluate
from mfid.io.files import staged_write
from mfid.regressors import PhysicalRegressor, base_parameters
from mfid.signals import prepare
from mfid.control.excite_task import MultiSine
from mfid.simulation import collect
from mfid.simulation.excite import JointPathReference, excite_task_scenario

NOISE = dict(noise_q=1e-5, noise_qd=1e-4, noise_tau=0.01)
#: kinematics-free basis per robot (trig:2 represents planar2 exactly)
BASIS = {"planar2": "trig:2", "ur5": "linear", "panda": "linear"}
METHODS = ("physical", "physical-states", "batch", "rls")
#: options of each method's fit (physical: a fixed small log-det prior toward the URDF, one solve instead of the
#: auto weight's grid; it settles the directions the log leaves undetermined and moves the base parameters little)
FIT_OPTIONS = {"physical": {"prior_weight": 1e-4}, "batch": {}, "rls": {}}
#: extra physical rows (``--methods``): the closed-loop estimators of :mod:`mfid.identification.closed_loop`
#: (they replay the log's experiment; their own zero-phase qdd filter, no decimation)
EXTRA_METHODS = {"iv": {}, "didim": {}}
#: the physical pipeline with ``filtering="states"`` (q, qd and tau filtered before the regressor is built) on every
#: log, beside the default "auto" (regressor-level filtering for the MF-CTC logs), in the default set
STATES_FILTERED = "physical-states"
#: parallel filtering and decimation for every fit and score (both kinds of log): the MF-CTC torques carry
#: the controller's high-frequency Jacobian-probing perturbation, which a low-passed qdd cannot follow
DECIMATE = "auto"
TEST_SECONDS = 10.0
#: a torque step above this fraction of the effort limit counts as chatter (:func:`chatter_fraction`)
CHATTER_STEP = 0.05
#: planar2's MF-CTC logs: the joint multi-sine's elbow centre and radius [rad] of the elbow-crossing variant
#: (q2 = 0.35 +- 1.45 rad, the velocity cap's radius: the reference's end-effector path passes through the
#: workspace boundary and the arm's elbow changes branch, so the log covers both branches as the PID log does)
ELBOW_CROSSING = {"planar2": (0.35, 1.45)}


def elbow_crossing_scenario(rob, duration: float, seed: int):
    """planar2's excite-task scenario with its joint multi-sine's elbow centred at ``ELBOW_CROSSING`` (q2 changes
    sign: the end-effector path touches the workspace boundary at every crossing).  The family's path check refuses
    such paths (the position Jacobian is singular at q2 = 0); this variant skips it: the task-space controller
    ``J^T F`` does not invert J, and the elbow's momentum carries it over (the branch is not the reference's: the
    task does not define it)."""
    base = excite_task_scenario(rob, duration=duration, seed=seed)
    ms = base.reference.joints
    centre, r2 = ELBOW_CROSSING[rob.reload_name]
    q0 = np.array([ms.centre[0], centre])
    radii = ms.radii.copy()
    radii[1] = r2
    joints = MultiSine.random(q0, radii, harmonics=len(ms.amplitudes), f_base=ms.f_base,
                              rng=np.random.default_rng(seed))
    x = rob.end_effector(joints(np.arange(0.0, duration, 0.02))[0])
    text = (f"{rob.name}: task reference = end-effector path of a band-limited joint multi-sine whose elbow changes "
            f"sign ({len(ms.amplitudes)} harmonics of {ms.f_base:g} Hz, joint centre {np.round(q0, 2).tolist()} rad, "
            f"radii {np.round(joints.radii, 2).tolist()} rad, |qd| <= {joints.rate_bounds.max():.2f} rad/s, ramped in "
            f"over {joints.ramp:g} s; task extent {np.round(np.ptp(x, axis=0), 2).tolist()} m; the family's singular "
            "path check skipped), no disturbance, no payload change")
    return base.replace(reference=JointPathReference(rob, joints), q0=tuple(q0.tolist()), description=text,
                        check={"ok": True, "reason": "singular path check skipped (elbow-crossing variant)"})


def condition_number(robot, ds) -> float:
    """cond of the column-normalised physical base regressor on the log's measured states."""
    reg = PhysicalRegressor(robot)
    base = base_parameters(reg)
    q, qd, qdd = prepare(ds, decimate=DECIMATE)[:3]
    idx = np.linspace(0, q.shape[0] - 1, min(q.shape[0], 3000)).round().astype(int)
    W = base.restrict(reg.regressor(q[idx], qd[idx], qdd[idx])).reshape(-1, base.rank)
    W = W / np.maximum(np.linalg.norm(W, axis=0), 1e-300)
    return float(np.linalg.cond(W))


def chatter_fraction(rob, ds) -> float:
    """Fraction of the log's steps whose measured torque changes by more than ``CHATTER_STEP`` of the effort limit
    on some joint (the estimated-Jacobian controllers' Nyquist-rate bursts; a smooth excitation has none)."""
    return float(np.mean(np.any(np.abs(np.diff(ds.tau, axis=0)) > CHATTER_STEP * rob.effort_limit, axis=1)))


def true_model_rmse(rob, ds) -> float:
    """RMSE over all joints [N m] of the true robot's inverse dynamics on ``ds`` after the table's preprocessing
    (``prepare(ds, decimate=DECIMATE)``): the floor every fit meets on that log."""
    q, qd, qdd, tau = prepare(ds, decimate=DECIMATE)[:4]
    pred = np.array([rob.inverse_dynamics(a, b, c) for a, b, c in zip(q, qd, qdd)])
    return float(np.sqrt(np.mean((tau - pred) ** 2)))


def plausibility_cell(model) -> str:
    """'masses x0.52-1.19 URDF, CoM 7/7 in box, plausible' from a physical model's plausibility report."""
    rep = model.info.get("plausibility")
    if not rep:
        return "-"
    ratios = [ln["mass_ratio"] for ln in rep["links"] if ln["mass_ratio"] is not None]
    inside = [ln["com_inside"] for ln in rep["links"] if ln["com_inside"] is not None]
    return (f"masses x{min(ratios):.3g}-{max(ratios):.3g} URDF, CoM {sum(inside)}/{len(inside)} in box, "
            f"{'plausible' if rep['plausible'] else 'IMPLAUSIBLE (' + str(len(rep['flags'])) + ' flags)'}")


#: how to read the tables (printed after the verdicts; the figures it points at are the tables' own)
READING = [
    "## Reading",
    "",
    "- planar2: the MF-CTC logs run the elbow-crossing variant of the excite-task path (its description above): "
    "the family's own path stays on one elbow branch (the path check refuses q2 = 0), and the kinematics-free basis "
    "fitted there extrapolated on the PID test log, which covers both branches (batch ratio 19 on the PID test "
    "before). The J^T F controller does not invert J: the arm carries over q2 = 0 (the elbow's branch is not the "
    "reference's, the task does not define it; tracking RMSE above).",
    "- The MF-CTC test column: every fit, the true parameters included ('Floor'), meets the same floor on the MF-CTC "
    "test log, so its ratios are near 1 by construction; the PID test column is the one that tells fits apart.",
    "- physical vs physical-states: the estimated-Jacobian controller's torque chatters at the Nyquist rate in a few per "
    "cent of the steps ('Torque chatter' above; none on the PID logs). Through the nonlinear regressor, filtering "
    "q, qd and tau before building it (the pipelines' parallel filtering, also decimate=None with central "
    "differences) leaves an equation error correlated with the regressor: the 'Floor' on the MF-CTC training log, "
    "far above the PID log's. That error biases the states-filtered physical fit; it is deterministic (it stays without "
    "noise: mfctc_identification_noise_free.md), so it is not the closed-loop noise feedback an instrumental-variable "
    "estimator removes. The pipeline's default filtering='auto' (regressor level for logs of an estimated-Jacobian "
    "controller: the per-sample zero-order-hold equations from the raw samples, regressor and torque filtered "
    "together) removes it: the physical rows.",
    "- ur5: its excite-task radii were raised to 1.8 rad at 2.5 rad/s (from 1.5 rad at 2 rad/s: batch ratio 2.03 on the "
    "PID test, physical 1.14): the wider joint range brings the kinematics-free fit within 2x, while the larger "
    "motion makes the controller chatter more, so physical-states is biased as on panda and physical is not.",
    "- iv / didim (--methods iv,didim): their replay runs the log's controller on the model; on the panda MF-CTC log "
    "the replay of the least-squares start fails (SolverError), so they are not in the default set.",
]


def mfctc_scenario(name: str, duration: float, seed: int):
    """The MF-CTC logs' scenario: the excite-task family's, planar2's elbow-crossing variant (``ELBOW_CROSSING``)."""
    if name in ELBOW_CROSSING:
        return elbow_crossing_scenario(mfid.load_robot(name), duration, seed)
    return "excite-task"


def cached(cache, key: str, make):
    """``make()``, or its pickle under the folder ``cache`` (None: no cache) when written by an earlier run."""
    if cache is None:
        return make()
    path = Path(cache) / f"{key}.pkl"
    if path.is_file():
        return pickle.loads(path.read_bytes())
    value = make()
    path.parent.mkdir(parents=True, exist_ok=True)
    with staged_write(path) as (tmp,):
        tmp.write_bytes(pickle.dumps(value))
    return value


def logs(name: str, duration: float, test_duration: float, noise: dict = NOISE, cache=None):
    """(train logs {"MF-CTC": ds, "PID": ds}, test logs {...}, summary of the MF-CTC training log)."""
    def mf(d, seed):
        return collect(name, "mfctc", scenario=mfctc_scenario(name, d, seed), duration=d, seed=seed, **noise)

    def pid(d, seed):
        return collect(name, "excite", duration=d, seed=seed, **noise)

    tag = f"{name}_{duration:g}_{test_duration:g}_{'noisy' if any(noise.values()) else 'clean'}"
    (mf_ds, mf_sum), (pid_ds, _), (test_mf, _), (test_pid, _) = (
        cached(cache, f"{tag}_{k}", f) for k, f in
        (("mf", lambda: mf(duration, 0)), ("pid", lambda: pid(duration, 0)),
         ("test_mf", lambda: mf(test_duration, 7)), ("test_pid", lambda: pid(test_duration, 7))))
    return {"MF-CTC": mf_ds, "PID": pid_ds}, {"MF-CTC test": test_mf, "PID test": test_pid}, mf_sum


def fit(ds, method: str, rob, name: str):
    """The model of ``method`` (``METHODS``, ``STATES_FILTERED`` or ``EXTRA_METHODS``) fitted on ``ds``."""
    if method == STATES_FILTERED:  # the physical pipeline on filtered states, whatever the controller
        return mfid.identify(ds, "physical", robot=rob, filtering="states", decimate=DECIMATE, **FIT_OPTIONS["physical"])
    if method in EXTRA_METHODS:
        return mfid.identify(ds, method, robot=rob, **EXTRA_METHODS[method])
    kw = {"robot": rob} if method == "physical" else {"basis": BASIS[name]}
    return mfid.identify(ds, method, decimate=DECIMATE, **kw, **FIT_OPTIONS[method])


def robot_case(name: str, duration: float, test_duration: float, methods=METHODS, noise: dict = NOISE,
               cache=None) -> dict:
    """Every fit and score for one robot: {"lines" (markdown), "ratios" [(method, test, ratio)], "seconds"}."""
    t0 = time.perf_counter()
    rob = mfid.load_robot(name)
    train, tests, s = logs(name, duration, test_duration, noise, cache)
    t_logs = time.perf_counter() - t0
    q_true = train["MF-CTC"].true("q")
    inside = bool(np.all(q_true >= rob.lower) and np.all(q_true <= rob.upper))
    sc = s.scenario
    lines = [f"## {name}", "",
             f"MF-CTC excite-task ({sc['scenario_description']['text']}): tracking RMSE after warm-up "
             f"{sc['tracking_rmse_total_after_warmup']:.3g} m, max error {s.tracking_max_error:.3g} m, saturated "
             f"{100 * s.saturated_fraction:.1f} % of steps; controller's Jacobian error (relative Frobenius, vs the "
             f"true J) median {sc['jacobian_error_median_after_warmup']:.3g} after warm-up, p90 "
             f"{sc['jacobian_error_p90']:.3g}; joint range {np.round(q_true.max(0) - q_true.min(0), 2).tolist()} rad "
             f"(PID log: {np.round(np.ptp(train['PID'].true('q'), axis=0), 2).tolist()} rad), inside the joint "
             f"limits: {'yes' if inside else 'NO'}.", "",
             "Floor (the true parameters' torque RMSE over all joints after the table's preprocessing, decimate='auto'): "
             + ", ".join(f"{test} {true_model_rmse(rob, t):.3g}" for test, t in tests.items())
             + f" N m; on the training logs: " + ", ".join(f"{k} {true_model_rmse(rob, t):.3g}" for k, t in train.items())
             + f" N m. Torque chatter (steps changing by more than {100 * CHATTER_STEP:g} % of the effort limit): "
             + ", ".join(f"{k} {100 * chatter_fraction(rob, t):.2g} %" for k, t in train.items()) + ".", ""]
    rows, rmse = [], {}
    for log_name, ds in train.items():
        cond = condition_number(rob, ds)
        for method in methods:
            model = fit(ds, method, rob, name)
            perr = parameter_error(model, ds, rob)
            scores = {test: evaluate(model, t, rob if test == "PID test" else None, decimate=DECIMATE)
                      for test, t in tests.items()}
            tot = [float(np.sqrt(np.mean(np.square(v.torque_rmse)))) for v in scores.values()]
            gt = scores["PID test"].ground_truth
            rmse[(log_name, method)] = tot
            rows.append([log_name, method, f"{cond:.3g}", f"{perr.relative_error:.3g} ({perr.kind})",
                         plausibility_cell(model) if method not in ("batch", "rls") else "-", f"{tot[0]:.4g}", f"{tot[1]:.4g}",
                         f"{gt.M_error:.3g}", f"{gt.Cqd_error:.3g}", f"{gt.G_error:.3g}"])
    lines += [markdown_table(["train log", "method", "cond(W_b)", "parameter error", "plausibility (physical)",
                              "RMSE on MF-CTC test", "RMSE on PID test", "M error", "C qd error", "G error"], rows), ""]
    ratios = [(method, test, rmse[("MF-CTC", method)][k] / rmse[("PID", method)][k])
              for method in methods for k, test in enumerate(tests)]
    return {"name": name, "lines": lines, "ratios": ratios, "log_seconds": t_logs,
            "seconds": time.perf_counter() - t0}


def main(argv=None) -> str:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_output_arguments(parser)
    parser.add_argument("--workers", type=int, default=3, help="robots run in parallel processes (default 3)")
    parser.add_argument("--robots", default=None, help="comma-separated subset of planar2,ur5,panda")
    parser.add_argument("--methods", default=",".join(METHODS),
                        help=f"comma-separated methods (default {','.join(METHODS)}; extra: {','.join(EXTRA_METHODS)})")
    parser.add_argument("--noise-free", action="store_true", help="logs without measurement noise (bias study)")
    parser.add_argument("--cache", default=None, help="folder to keep the simulated logs in between runs")
    args = parse_args(parser, argv)
    robots, duration, test_duration = (("planar2",), 5.0, 2.0) if args.quick else \
        (("planar2", "ur5", "panda"), 30.0, TEST_SECONDS)
    if args.robots:
        robots = tuple(args.robots.split(","))
    methods = tuple(args.methods.split(","))
    noise = {k: 0.0 for k in NOISE} if args.noise_free else NOISE
    t0 = time.perf_counter()
    jobs = [(name, duration, test_duration, methods, noise, args.cache) for name in robots]
    if args.workers > 1 and len(robots) > 1:
        with ProcessPoolExecutor(max_workers=min(args.workers, len(robots))) as pool:
            cases = list(pool.map(robot_case, *zip(*jobs)))
    else:
        cases = [robot_case(*job) for job in jobs]
    out = [f"# Identification from MF-CTC excite-task logs vs joint-PID excitation logs ({duration:g} s each)", "",
           f"Noise: q {noise['noise_q']} rad, qd {noise['noise_qd']} rad/s, tau {noise['noise_tau']} N m. Held-out "
           f"torque RMSE over all joints [N m] on two common test logs (other seeds, {test_duration:g} s); parameter "
           "error: base parameters (physical), best-in-class (batch, rls) over the training log's true states; "
           "M/C/G errors on the PID test log. Physical fits: LMI with a log-det prior toward the URDF of fixed weight 1e-4, CoM box bounds. Fits "
           "and scores after parallel filtering and decimation (decimate='auto').", ""]
    if args.noise_free:
        out += ["Noise-free logs (the bias study): what remains is deterministic. The ratios divide by the PID fits' "
                "near-zero errors (down to ~1e-5 N m): read the parameter errors and the plausibility.",
                ""]
    verdicts = []
    for case in cases:
        out += case["lines"]
        verdicts += [[case["name"], m, t, f"{x:.3g}", "yes" if x <= 2 else "no"] for m, t, x in case["ratios"]]
    out += ["## Target: MF-CTC-log RMSE / PID-log RMSE <= 2 (physical and batch)", "",
            markdown_table(["robot", "method", "test log", "ratio", "within 2x"], verdicts), "",
            *READING, "",
            "Wall time per robot (logs / total): " + ", ".join(
                f"{c['name']} {c['log_seconds']:.0f} / {c['seconds']:.0f} s" for c in cases) + ".", "",
            footer("mfctc_identification", args.quick, t0).replace(".py", ".py --noise-free" if args.noise_free else ".py")]
    text = "\n".join(out) + "\n"
    publish("mfctc_identification" + ("_noise_free" if args.noise_free else ""), text, args)
    return text


if __name__ == "__main__":
    main()
    sys.exit(0)
