"""`mfid demo`: the pipeline on the built-in planar2 arm, end to end, with a printed summary.

1. control: the paper's model-free computed-torque controller (online Jacobian estimate, task-space
   PID, RLS-learned dynamics) on scenario paper-b, beside PID with the estimated Jacobian;
2. collect the identification log: MF-CTC drives the black-box plant along the ``excite-task``
   reference (a band-limited multi-sine inside the workspace; no disturbance, no payload change),
   with measurement noise: a closed-loop log;
3. identify from that log (kinematics-free RLS and constrained batch; physical with the known
   kinematics) after parallel filtering and decimation (``DECIMATE``), validate on the held-out
   last 30 % against Pinocchio's ground truth, with the parameter error of every model (:func:`mfid.best_in_class.parameter_error`: base-parameter error
   for the physical model, best-in-class error for the kinematics-free ones), export the models;
4. a summary table and figures (XY path of the controllers, held-out torques).

Per-step compute figures leave out the first step, which compiles (or loads) the numba kernels;
its time is reported apart (``first_step_seconds``).
"""

from __future__ import annotations

import time
import warnings
from pathlib import Path

import numpy as np

from mfid.best_in_class import parameter_error
from mfid.evaluation import evaluate
from mfid.export import export_urdf
from mfid.identification import FitInfo, identify
from mfid.models import ExtrapolationWarning
from mfid.robots import load_robot
from mfid.signals import prepare_rows
from mfid.simulation import collect, run_scenario
from mfid.text import format_demo

__all__ = ["run_demo", "DEMO_FITS"]

#: (label, method, basis) of the fits the demo compares
DEMO_FITS = (
    ("paper: RLS, linear basis", "rls", "linear"),
    ("constrained batch, linear", "batch", "linear"),
    ("RLS, trig:2 basis", "rls", "trig:2"),
    ("constrained batch, trig:2", "batch", "trig:2"),
    ("physical (LMI), known URDF", "physical", None),
)
#: preprocessing of the fits and scores: parallel filtering and decimation by this factor (q, qd and tau
#: through one zero-phase low-pass, then every 5th sample kept: 200 Hz, well above 2.5x the cutoff), which
#: removes from the torques the MF-CTC's high-frequency Jacobian-probing perturbation that the low-passed
#: qdd cannot follow
DECIMATE = 5
#: controllers compared on paper-b
DEMO_CONTROLLERS = (("PID, estimated Jacobian", "pid-jac"), ("model-free CTC (paper)", "mfctc"))


def _path_figure(path: Path, runs: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    first = next(iter(runs.values()))
    ax.plot(first.log["target"][:, 0], first.log["target"][:, 1], "k--", lw=1.5, label="target")
    for label, run in runs.items():
        ax.plot(run.log["true_x"][:, 0], run.log["true_x"][:, 1], lw=1, label=label)
        ax2.semilogy(run.log["t"], np.linalg.norm(run.log["error"], axis=1) + 1e-12, lw=1, label=label)
    ax.set_xlabel("x [m]"), ax.set_ylabel("y [m]"), ax.axis("equal"), ax.legend(fontsize=8)
    ax2.set_xlabel("t [s]"), ax2.set_ylabel("|x_des - x| [m]"), ax2.legend(fontsize=8)
    fig.suptitle("planar2, scenario paper-b (disturbance from t = 5 s)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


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


def _closing_lines(physical_info: dict, control: dict, collection) -> str:
    """The physical model's plausibility against the URDF, the identification log's nature and the first-step
    (compile) times of the closed loops."""
    rep = physical_info.get("plausibility") or {}
    links = rep.get("links", [])
    masses = ", ".join(f"{ln['mass']:.3g} kg (URDF {ln['reference_mass']:.3g})" for ln in links)
    inside = sum(bool(ln["com_inside"]) for ln in links)
    lines = ["", f"physical model plausibility vs the URDF: link masses {masses}; centres of mass inside their boxes "
             f"{inside}/{len(links)}; " + ("plausible" if rep.get("plausible") else
                                           "IMPLAUSIBLE: " + "; ".join(rep.get("flags", [])))]
    sc = collection.scenario
    jerr = sc.get("jacobian_error_median_after_warmup")
    lines.append(f"identification log: closed loop (MF-CTC on scenario '{sc['scenario']}', tracking RMSE after warm-up "
                 f"{1e3 * sc['tracking_rmse_total_after_warmup']:.2f} mm"
                 + ("" if jerr is None else f", controller's Jacobian error median {100 * jerr:.1f} %") + ")")
    first = [f"{label} {sm['first_step_seconds']:.2f} s" for label, sm in control.items()]
    first.append(f"excite-task log {sc['first_step_seconds']:.2f} s")
    lines.append("steps that compiled or loaded kernels (numba; not in the per-step figures): " + ", ".join(first))
    return "\n".join(lines)


def run_demo(out_dir="mfid-demo", seed: int = 0, duration: float = 30.0) -> dict:
    """Run the pipeline; write the dataset, models and a figure to out_dir; return a summary dict
    (key "text" holds the printable report).

    ``out_dir``: the folder (created if needed); ``seed``: the random seed of the controller runs and of the
    measurement noise; ``duration``: seconds of identification log to collect [s] (70 % train, 30 % test)."""
    t_start = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    robot = load_robot("planar2")
    runs = {label: run_scenario("paper-b", kind, seed=seed) for label, kind in DEMO_CONTROLLERS}
    path_fig = out / "demo_paper_b.png"
    _path_figure(path_fig, runs)
    ds, summary = collect(robot, "mfctc", scenario="excite-task", duration=duration, seed=seed, noise_q=1e-5,
                          noise_qd=1e-4, noise_tau=0.01)
    summary.out = str(ds.write(out / "planar2_mfctc_excite_task.parquet"))
    train, test = ds.split(0.7)
    preds, fits, scores, perr = {}, {}, {}, {}
    q, qd, qdd, tau, _, rows = prepare_rows(test, decimate=DECIMATE)
    for label, method, basis in DEMO_FITS:
        kw = {"basis": basis} if basis else {"robot": robot}
        model = identify(train, method, decimate=DECIMATE, **kw)
        stem = f"model_{method}" + (f"_{basis.replace(':', '')}" if basis else "")
        path = model.save(out / f"{stem}.json")
        if method == "physical":
            export_urdf(model, out / "planar2_identified.urdf")
        v = evaluate(model, test, robot, decimate=DECIMATE)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ExtrapolationWarning)
            preds[label] = model.inverse_dynamics(q, qd, qdd)
        perr[label] = parameter_error(model, train, robot)
        fits[label] = {"model": str(path), "validation": v.to_dict(), "info": model.info,
                       "parameter_error": perr[label].to_dict()}
        scores[label] = (FitInfo.from_dict(model.info), v)
    fig = out / "demo_torques.png"
    _figure(fig, test.t[rows], tau, preds)
    control = {label: run.summary for label, run in runs.items()}
    text = format_demo(control, summary, scores, train.N, test.N, [path_fig, fig], out, time.perf_counter() - t_start,
                       parameter_errors=perr)
    text += "\n" + _closing_lines(next(fits[label]["info"] for label, method, _ in DEMO_FITS if method == "physical"),
                                  control, summary)
    return {"control": {label: run.summary for label, run in runs.items()}, "collect": summary.to_dict(), "fits": fits,
            "figures": [str(path_fig), str(fig)], "text": text}
