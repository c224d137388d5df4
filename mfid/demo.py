"""`mfid demo`: the pipeline on the built-in planar2 arm, end to end, with a printed summary.

collect (excitation on the black-box plant) -> identify (kinematics-free RLS and constrained batch)
-> validate on the held-out last 30 % against Pinocchio's ground truth -> export model files -> a
summary table and a figure of the held-out torques.
"""

from __future__ import annotations

import time
import warnings
from pathlib import Path

import numpy as np

from mfid.collect import collect, format_collect_summary
from mfid.identify import identify, prepare
from mfid.models import ExtrapolationWarning
from mfid.robots import load_robot
from mfid.validation import validate

__all__ = ["run_demo", "DEMO_FITS"]

#: (label, method, basis) of the fits the demo compares
DEMO_FITS = (
    ("paper: RLS, linear basis", "rls", "linear"),
    ("constrained batch, linear", "batch", "linear"),
    ("RLS, trig:2 basis", "rls", "trig:2"),
    ("constrained batch, trig:2", "batch", "trig:2"),
)


def _figure(path: Path, t, tau, preds: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(tau.shape[1], 1, figsize=(8, 5), sharex=True)
    for j, ax in enumerate(np.atleast_1d(axes)):
        ax.plot(t, tau[:, j], "k", lw=1.5, label="measured")
        for label, p in preds.items():
            ax.plot(t, p[:, j], lw=1, label=label)
        ax.set_ylabel(f"tau_{j + 1} [N m]")
    axes[-1].set_xlabel("t [s]")
    axes[0].legend(fontsize=7, loc="upper right")
    fig.suptitle("planar2: held-out torques (last 30 % of the log)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run_demo(out_dir="mfid-demo", seed: int = 0, duration: float = 30.0) -> dict:
    """Run the pipeline; write the dataset, models and a figure to out_dir; return a summary dict
    (key "text" holds the printable report)."""
    t_start = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    robot = load_robot("planar2")
    ds, summary = collect(robot, "excite", duration=duration, seed=seed, noise_q=1e-5, noise_qd=1e-4,
                          noise_tau=0.01)
    summary["out"] = str(ds.write(out / "planar2_excite.parquet"))
    train, test = ds.split(0.7)
    rows, preds, fits = [], {}, {}
    q, qd, qdd, tau = prepare(test)[:4]
    for label, method, basis in DEMO_FITS:
        model = identify(train, method, basis=basis)
        path = model.save(out / f"model_{method}_{basis.replace(':', '')}.json")
        v = validate(model, test, robot)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ExtrapolationWarning)
            preds[label] = model.inverse_dynamics(q, qd, qdd)
        fits[label] = {"model": str(path), "validation": v, "info": model.info}
        rows.append((label, model.regressor.p, v["torque_nrmse"], v["ground_truth"], v["consistency"],
                     model.info["fit_time_s"]))
    fig = out / "demo_torques.png"
    _figure(fig, test.t[: q.shape[0]], tau, preds)
    lines = ["mfid demo: planar2, the paper's 2-link arm (Table I)", "", "1. collect", format_collect_summary(summary),
             "", f"2. identify on the first 70 % ({train.N} samples), validate on the last 30 % ({test.N} samples)",
             "", f"{'model':<28} {'p':>3}  {'held-out NRMSE':>16}  {'M err':>7} {'C qd err':>8} {'G err':>7}"
             f"  {'M > 0':>6}  {'skew':>8}  {'fit [s]':>7}"]
    for label, p, nrmse, gt, cons, fit_s in rows:
        lines.append(f"{label:<28} {p:>3}  {'/'.join(f'{x:.3f}' for x in nrmse):>16}  {gt['M_error']:>7.3f} "
                     f"{gt['Cqd_error']:>8.3f} {gt['G_error']:>7.3f}  {100 * cons['M_positive_definite_fraction']:>5.0f}%"
                     f"  {cons['skew_residual']:>8.1e}  {fit_s:>7.2f}")
    lines += ["", "NRMSE: torque RMSE / RMS per joint; errors of M, C qd, G relative to Pinocchio's at the held-out "
              "states;", "M > 0: held-out states with M positive definite; skew: ||N + N^T|| / ||dM/dt||, N = dM/dt - 2C.",
              "", f"3. wrote models, the dataset and {fig} to {out}/",
              f"done in {time.perf_counter() - t_start:.1f} s"]
    return {"collect": summary, "fits": fits, "figure": str(fig), "text": "\n".join(lines)}
