"""PNG figures for ``mfid validate --plot``, ``mfid inspect --plot`` and ``mfid collect --plot`` (matplotlib, Agg
backend: nothing is shown, nothing needs a display).

- :func:`validation_figures`: measured vs predicted torque per joint, residual histograms per joint, the
  smallest and largest eigenvalue of M along the trajectory, and (physical models) each link's mass and
  principal moments as ratios to the URDF's;
- :func:`dataset_figures`: the signals (q, qd, tau, and qdd where present) over time, and per joint ranges;
- :func:`tracking_figure`: tracking of a closed-loop log, q vs q_des or x vs x_des.

Each returns the paths written; files go through :func:`mfid.io.files.staged_write` (umask, atomic).
Raises DatasetError when the output folder cannot be made or written, or a log has no target to plot.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from mfid.errors import DatasetError
from mfid.io.files import staged_write
from mfid.models import ExtrapolationWarning
from mfid.text import DATASET_UNITS

__all__ = ["validation_figures", "dataset_figures", "tracking_figure", "DPI"]

DPI = 100
#: samples drawn per curve at most (evenly spaced)
MAX_POINTS = 4000


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _folder(out_dir) -> Path:
    folder = Path(out_dir)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise DatasetError(f"--plot {folder}: cannot create the folder ({exc.strerror or exc})") from None
    return folder


def _save(fig, path: Path) -> Path:
    plt = _plt()
    try:
        with staged_write(path) as (tmp,):
            fig.savefig(tmp, format="png", dpi=DPI)
    except OSError as exc:
        raise DatasetError(f"cannot write {path}: {exc.strerror or exc}") from None
    finally:
        plt.close(fig)
    return path


def _grid(k: int, title: str, width: float = 9.0, row: float = 1.6):
    plt = _plt()
    fig, axes = plt.subplots(k, 1, figsize=(width, max(2.5, row * k + 0.8)), sharex=True, squeeze=False)
    fig.suptitle(title)
    return fig, axes[:, 0]


def _thin(N: int) -> np.ndarray:
    return np.linspace(0, N - 1, min(N, MAX_POINTS)).round().astype(int)


def _time(t, N: int):
    return (np.arange(N), "sample") if t is None else (np.asarray(t), "t [s]")


def validation_figures(out_dir, validation, model) -> list[Path]:
    """Figures of a validation (:func:`mfid.evaluation.evaluate` with ``keep_series=True``) in ``out_dir``:
    ``torque.png``, ``residuals.png``, ``mass_matrix_eigenvalues.png`` and, for physical models,
    ``plausibility.png``.  Returns the paths.

    ``out_dir``: the folder (created if needed); ``validation``: the ValidationResult, whose ``series`` hold
    t (N,) [s], tau and predicted (N, n) [N m] and q_states (K, n) [rad], and whose verdict's plausibility
    report gives plausibility.png; ``model``: the validated model (its M(q) [kg m^2] at q_states)."""
    s = validation.series
    folder = _folder(out_dir)
    tau, pred = s["tau"], s["predicted"]
    N, n = tau.shape
    x, xlabel = _time(s["t"], N)
    idx = _thin(N)
    paths = []
    fig, axes = _grid(n, "measured vs predicted torque")
    for j, ax in enumerate(axes):
        ax.plot(x[idx], tau[idx, j], lw=0.8, label="measured")
        ax.plot(x[idx], pred[idx, j], lw=0.8, label="predicted")
        ax.set_ylabel(f"tau_{j + 1} [N m]", fontsize=8)
        ax.set_title(f"NRMSE {validation.torque_nrmse[j]:.3g}", fontsize=8, loc="right")
    axes[0].legend(fontsize=7, loc="upper left")
    axes[-1].set_xlabel(xlabel)
    fig.tight_layout()
    paths.append(_save(fig, folder / "torque.png"))
    plt = _plt()
    cols = min(n, 4)
    rows = int(np.ceil(n / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(2.6 * cols + 1, 2.2 * rows + 0.8), squeeze=False)
    fig.suptitle("torque residuals (measured - predicted)")
    for j, ax in enumerate(axes.flat):
        if j >= n:
            ax.axis("off")
            continue
        ax.hist(tau[:, j] - pred[:, j], bins=50)
        ax.set_xlabel(f"joint {j + 1} [N m]", fontsize=8)
    fig.tight_layout()
    paths.append(_save(fig, folder / "residuals.png"))
    qs = s["q_states"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ExtrapolationWarning)
        M = model.mass_matrix(qs)
    eig = np.linalg.eigvalsh(0.5 * (M + np.swapaxes(M, 1, 2)))
    fig, ax = plt.subplots(figsize=(9, 3.2))
    ax.plot(eig[:, 0], lw=0.9, label="smallest")
    ax.plot(eig[:, -1], lw=0.9, label="largest")
    ax.axhline(0.0, color="k", lw=0.6)
    ax.set_yscale("symlog", linthresh=max(1e-6, float(np.min(np.abs(eig[:, 0]))) or 1e-6))
    ax.set_xlabel("state along the trajectory")
    ax.set_ylabel("eigenvalue of M [kg m^2]")
    ax.set_title(f"M positive definite at {100 * np.mean(eig[:, 0] > 0):.1f} % of the states")
    ax.legend(fontsize=8)
    fig.tight_layout()
    paths.append(_save(fig, folder / "mass_matrix_eigenvalues.png"))
    report = None if validation.verdict is None else validation.verdict.plausibility
    if report is not None:
        paths.append(_plausibility_figure(folder / "plausibility.png", report))
    return paths


def _plausibility_figure(path: Path, report: dict) -> Path:
    plt = _plt()
    links = report["links"]
    k = np.arange(len(links))
    fig, ax = plt.subplots(figsize=(max(6.0, 0.8 * len(links) + 2), 3.6))
    mass = [np.nan if ln["mass_ratio"] is None else max(ln["mass_ratio"], 1e-6) for ln in links]
    ax.bar(k - 0.2, mass, 0.4, label="mass / URDF mass")
    mom = [np.nanmax(np.abs([np.nan if r is None else np.log10(max(r, 1e-6)) for r in ln["moment_ratios"]]))
           for ln in links]
    ax.bar(k + 0.2, [10 ** m for m in mom], 0.4, label="worst principal moment ratio (max |log|)")
    lo, hi = report["thresholds"]["mass_ratio"]
    for v in (lo, hi):
        ax.axhline(v, color="r", lw=0.8, ls="--")
    ax.set_yscale("log")
    ax.set_xticks(k)
    ax.set_xticklabels([f"{ln['link']}{'*' if ln['flags'] else ''}" for ln in links])
    ax.set_xlabel("link (* flagged)")
    ax.set_title(f"plausibility against the {report['reference']}", fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    return _save(fig, path)


def dataset_figures(out_dir, ds) -> list[Path]:
    """``signals.png`` (q, qd, qdd where present, tau over time) and ``ranges.png`` (min..max per joint of each
    block) of dataset ``ds`` in ``out_dir``.  Returns the paths."""
    folder = _folder(out_dir)
    blocks = [b for b in ("q", "qd", "qdd", "tau") if getattr(ds, b) is not None]
    x, xlabel = _time(ds.t, ds.N)
    idx = _thin(ds.N)
    fig, axes = _grid(len(blocks), f"{ds.path.name if ds.path else 'dataset'}: signals", row=2.0)
    data = {b: getattr(ds, b) for b in blocks}
    for ax, b in zip(axes, blocks):
        for j in range(ds.n):
            ax.plot(x[idx], data[b][idx, j], lw=0.7, label=f"{j + 1}")
        ax.set_ylabel(f"{b} [{DATASET_UNITS[b]}]", fontsize=8)
    axes[0].legend(fontsize=6, ncol=min(ds.n, 8), title="joint", title_fontsize=6, loc="upper right")
    axes[-1].set_xlabel(xlabel)
    fig.tight_layout()
    paths = [_save(fig, folder / "signals.png")]
    plt = _plt()
    fig, axes = plt.subplots(1, len(blocks), figsize=(3.0 * len(blocks) + 1, 3.2), squeeze=False)
    fig.suptitle("ranges per joint (min .. max)")
    for ax, b in zip(axes[0], blocks):
        lo, hi = data[b].min(axis=0), data[b].max(axis=0)
        ax.bar(np.arange(1, ds.n + 1), hi - lo, bottom=lo)
        ax.set_xlabel("joint", fontsize=8)
        ax.set_title(f"{b} [{DATASET_UNITS[b]}]", fontsize=9)
    fig.tight_layout()
    paths.append(_save(fig, folder / "ranges.png"))
    return paths


def tracking_figure(out_dir, ds) -> list[Path]:
    """``tracking.png``: x vs x_des (task-space logs) or q vs q_des, and the error, over time.  Returns [path].

    ``out_dir``: the folder (created if needed); ``ds``: the :class:`mfid.io.Dataset` of a closed-loop or
    excitation run (x, x_des (N, m) [m] or q, q_des (N, n) [rad]).

    Raises DatasetError when the log has neither target.
    """
    folder = _folder(out_dir)
    if ds.x is not None and ds.x_des is not None:
        y, ref, name, unit = ds.x, ds.x_des, "x", "m"
    elif ds.q_des is not None:
        y, ref, name, unit = ds.q, ds.q_des, "q", "rad"
    else:
        raise DatasetError("collect --plot: the log has no target (x_des or q_des) to plot tracking against")
    k = y.shape[1]
    x, xlabel = _time(ds.t, ds.N)
    idx = _thin(ds.N)
    fig, axes = _grid(k + 1, f"tracking: {name} vs {name}_des")
    for j in range(k):
        axes[j].plot(x[idx], ref[idx, j], lw=0.9, ls="--", label=f"{name}_des")
        axes[j].plot(x[idx], y[idx, j], lw=0.8, label=name)
        axes[j].set_ylabel(f"{name}_{j + 1} [{unit}]", fontsize=8)
    axes[0].legend(fontsize=7, loc="upper right")
    axes[k].plot(x[idx], np.linalg.norm(y - ref, axis=1)[idx], lw=0.8, color="C3")
    axes[k].set_ylabel(f"|e| [{unit}]", fontsize=8)
    axes[k].set_xlabel(xlabel)
    fig.tight_layout()
    return [_save(fig, folder / "tracking.png")]
