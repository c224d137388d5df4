"""Identification from the model-free controller's logs vs from joint-PID excitation logs (issue 13).

For planar2, ur5 and panda: a 30 s MF-CTC ``excite-task`` log (tracking RMSE and joint range printed,
limits checked) and a joint-PID Fourier excitation log (``collect`` controller ``excite``) of the same
length and noise; every method (physical, batch, rls) is fitted on each and scored on two common
held-out logs (another excite-task run and another PID excitation run, other seeds): torque RMSE
(over all joints), parameter error (base-parameter error for physical, best-in-class error for
batch/rls: :func:`mfid.best_in_class.parameter_error`), M/C/G errors (:func:`mfid.validate` with the
robot), and the condition number of the physical base regressor on each training log.  Target: the
MF-CTC-log fit within 2x the PID-log fit's held-out torque error, for physical and batch.

Run: ``python3 validation/mfctc_identification.py [--quick] [--write]`` (``--quick``: planar2 only,
10 s logs; ``--write`` rewrites validation/results/mfctc_identification.md).
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np
from _common import add_output_arguments, footer, parse_args, publish

import mfid
from mfid.best_in_class import parameter_error
from mfid.regressors import PhysicalRegressor, base_parameters
from mfid.signals import prepare
from mfid.simulation import collect

NOISE = dict(noise_q=1e-5, noise_qd=1e-4, noise_tau=0.01)
#: kinematics-free basis per robot (trig:2 represents planar2 exactly)
BASIS = {"planar2": "trig:2", "ur5": "linear", "panda": "linear"}
METHODS = ("physical", "batch", "rls")
#: parallel filtering and decimation for every fit and score (both kinds of log): the MF-CTC torques carry
#: the controller's high-frequency Jacobian-probing perturbation, which a low-passed qdd cannot follow
DECIMATE = "auto"


def condition_number(robot, ds) -> float:
    """cond of the column-normalised physical base regressor on the log's measured states."""
    reg = PhysicalRegressor(robot)
    base = base_parameters(reg)
    q, qd, qdd = prepare(ds, decimate=DECIMATE)[:3]
    idx = np.linspace(0, q.shape[0] - 1, min(q.shape[0], 3000)).round().astype(int)
    W = base.restrict(reg.regressor(q[idx], qd[idx], qdd[idx])).reshape(-1, base.rank)
    W = W / np.maximum(np.linalg.norm(W, axis=0), 1e-300)
    return float(np.linalg.cond(W))


def logs(name: str, duration: float):
    """(train logs {"MF-CTC": ds, "PID": ds}, test logs {...}, tracking summary of the MF-CTC log)."""
    mf, mf_sum = collect(name, "mfctc", scenario="excite-task", duration=duration, seed=0, **NOISE)
    pid, _ = collect(name, "excite", duration=duration, seed=0, **NOISE)
    test_mf, _ = collect(name, "mfctc", scenario="excite-task", duration=duration / 3, seed=7, **NOISE)
    test_pid, _ = collect(name, "excite", duration=duration / 3, seed=7, **NOISE)
    return {"MF-CTC": mf, "PID": pid}, {"MF-CTC test": test_mf, "PID test": test_pid}, mf_sum


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_output_arguments(parser)
    args = parse_args(parser, argv)
    robots, duration = (("planar2",), 10.0) if args.quick else (("planar2", "ur5", "panda"), 30.0)
    t0 = time.perf_counter()
    out = [f"# Identification from MF-CTC excite-task logs vs joint-PID excitation logs ({duration:g} s each)", "",
           f"Noise: q {NOISE['noise_q']} rad, qd {NOISE['noise_qd']} rad/s, tau {NOISE['noise_tau']} N m. "
           "Held-out torque RMSE over all joints [N m] on two common test logs (other seeds, a third of the "
           "length); parameter error: base parameters (physical), best-in-class (batch, rls). Fits and scores after "
           "parallel filtering and decimation (decimate='auto').", ""]
    verdicts = []
    for name in robots:
        rob = mfid.load_robot(name)
        train, tests, s = logs(name, duration)
        q_true = train["MF-CTC"].true("q")
        inside = bool(np.all(q_true >= rob.lower) and np.all(q_true <= rob.upper))
        out += [f"## {name}", "",
                f"MF-CTC excite-task: tracking RMSE after warm-up {s.scenario['tracking_rmse_total_after_warmup']:.3g} m, "
                f"max error {s.tracking_max_error:.3g} m, saturated {100 * s.saturated_fraction:.1f} % of steps, "
                f"joint range {np.round(q_true.max(0) - q_true.min(0), 2).tolist()} rad, inside the joint limits: "
                f"{'yes' if inside else 'NO'}.", "",
                "| train log | method | cond(W_b) | parameter error | RMSE on MF-CTC test | RMSE on PID test | "
                "M error | C qd error | G error |", "|---|---|---|---|---|---|---|---|---|"]
        rmse = {}
        for log_name, ds in train.items():
            cond = condition_number(rob, ds)
            for method in METHODS:
                kw = {"robot": rob} if method == "physical" else {"basis": BASIS[name]}
                model = mfid.identify(ds, method, decimate=DECIMATE, **kw)
                perr = parameter_error(model, ds, rob).relative_error
                scores = [mfid.validate(model, t, rob, decimate=DECIMATE) for t in tests.values()]
                tot = [float(np.sqrt(np.mean(np.square(v["torque_rmse"])))) for v in scores]
                gt = scores[0]["ground_truth"]
                rmse[(log_name, method)] = tot
                out.append(f"| {log_name} | {method} | {cond:.3g} | {perr:.3g} | {tot[0]:.4g} | {tot[1]:.4g} | "
                           f"{gt['M_error']:.3g} | {gt['Cqd_error']:.3g} | {gt['G_error']:.3g} |")
        out.append("")
        for method in METHODS:
            for k, test_name in enumerate(tests):
                ratio = rmse[("MF-CTC", method)][k] / rmse[("PID", method)][k]
                verdicts.append([name, method, test_name, ratio])
    out += ["## Target: MF-CTC-log RMSE / PID-log RMSE <= 2 (physical and batch)", "",
            "| robot | method | test log | ratio | within 2x |", "|---|---|---|---|---|"]
    out += [f"| {r} | {m} | {t} | {x:.3g} | {'yes' if x <= 2 else 'no'} |" for r, m, t, x in verdicts]
    out += ["", footer("mfctc_identification", args.quick, t0)]
    publish("mfctc_identification", "\n".join(out) + "\n", args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
