"""Shared helpers of the validation scripts: locating the shared data, writing Markdown tables."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SHARED_DATA = (ROOT / ".." / "shared" / "data").resolve()
RESULTS = ROOT / "validation" / "results"


def shared(name: str) -> Path:
    """Path of a file in ../shared/data (raises FileNotFoundError with a hint if absent)."""
    path = SHARED_DATA / name
    if not path.is_file():
        raise FileNotFoundError(f"{path} not found: the shared datasets live in ../shared/data beside the project")
    return path


def markdown_table(header: list[str], rows: list[list]) -> str:
    """A GitHub Markdown table; floats in 4 significant digits."""
    def cell(x):
        if isinstance(x, float):
            return f"{x:.4g}"
        return str(x)

    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(cell(x) for x in row) + " |" for row in rows]
    return "\n".join(lines)


def write_result(name: str, text: str, folder=None) -> Path:
    """Write validation/results/<name>.md (or <folder>/<name>.md) and return its path."""
    folder = RESULTS if folder is None else Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}.md"
    path.write_text(text if text.endswith("\n") else text + "\n")
    return path


# ---------------------------------------------------------------------------------------------
# helpers added for the physical-identification scripts (real_logs, monte_carlo_crb, report, ...)
# ---------------------------------------------------------------------------------------------

import re  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

def blas_threads(n: int = 1):
    """Context manager: BLAS (numpy's and scipy's) limited to n threads inside the block (threadpoolctl).

    Why: the identifiers do many small (100-1000)^2 matrix products; on a 2-core machine threaded
    OpenBLAS made them several times slower.  The library limits its own hot loops (mfid/_blas.py);
    the scripts also wrap their other small-matrix work."""
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=int(n), user_api="blas")


class Progress:
    """Prints one line per finished case with the elapsed wall time: `[ 3/24  12.3 s] text`."""

    def __init__(self, total: int, stream=None):
        self.total, self.done, self.t0 = int(total), 0, time.perf_counter()
        self.stream = stream or sys.stdout

    def elapsed(self) -> float:
        return time.perf_counter() - self.t0

    def step(self, text: str) -> None:
        self.done += 1
        width = len(str(self.total))
        print(f"[{self.done:>{width}}/{self.total} {self.elapsed():7.1f} s] {text}", file=self.stream, flush=True)


def vec(x, digits: int = 3) -> str:
    """A vector as `[a, b, c]` with `digits` significant digits (Markdown cell)."""
    return "[" + ", ".join(f"{float(v):.{digits}g}" for v in x) + "]"


def bar_chart(path, categories, series: dict, *, ylabel: str, title: str, log: bool = False) -> Path:
    """Grouped bar chart (matplotlib, Agg backend, nothing shown) written as PNG; returns the path.

    categories: the x labels (k,); series: legend label -> k values (NaN: no bar)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    categories = list(categories)
    k, s = len(categories), max(len(series), 1)
    width = 0.8 / s
    fig, ax = plt.subplots(figsize=(max(6.0, 0.9 * k + 2.0), 3.8))
    x = np.arange(k)
    for i, (label, values) in enumerate(series.items()):
        ax.bar(x + (i - (s - 1) / 2) * width, np.asarray(values, dtype=float), width, label=label)
    ax.set_xticks(x)
    ax.set_xticklabels(categories, rotation=30 if k > 6 else 0, ha="right" if k > 6 else "center")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    if log:
        ax.set_yscale("log")
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize=8, ncol=min(s, 3))
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def figure_path(name: str, folder=None) -> Path:
    """validation/results/<name>.png, or <folder>/<name>.png (folder created)."""
    folder = RESULTS if folder is None else Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    return folder / f"{name}.png"


def add_output_arguments(parser) -> None:
    """--quick and --out FOLDER, shared by the scripts that write a result file and figures."""
    parser.add_argument("--quick", action="store_true", help="small fast run (smoke test); results go to "
                        "<name>_quick.md / .png so that a smoke run never overwrites the full results")
    parser.add_argument("--out", type=Path, default=RESULTS, help="folder for the result file and figures "
                        "(default validation/results)")


def output_name(name: str, quick: bool) -> str:
    """`name`, or `name_quick` for --quick runs."""
    return f"{name}_quick" if quick else name


def load_exported_urdf(path):
    """An exported identified URDF loaded back as a Robot, with its friction sidecar.

    Returns (robot, sidecar): robot.inverse_dynamics gives M qdd + C qd + G + damping qd +
    friction tanh(qd / w) from the URDF alone; the sidecar's "offset" (and "armature", zero unless
    identified) must be added by the user: see `exported_inverse_dynamics`."""
    from mfid.export import load_friction_sidecar
    from mfid.robots import load_robot

    side = load_friction_sidecar(path)
    robot = load_robot(str(path), end_effector=side["end_effector"], gravity=side["gravity"])
    # URDF has no Coulomb smoothing width: the sidecar holds it (Robot's default is the same 0.02 rad/s)
    robot.coulomb_width = float(side.get("coulomb_width", robot.coulomb_width))
    return robot, side


def exported_inverse_dynamics(robot, side, q, qd, qdd):
    """Torques (N, n) of an exported URDF plus its sidecar: URDF dynamics + offset + armature qdd."""
    import numpy as np

    tau = robot.inverse_dynamics(q, qd, qdd) + np.asarray(side.get("offset", 0.0))
    arm = np.asarray(side.get("armature", np.zeros(robot.n)), dtype=float)
    return tau + arm * np.asarray(qdd)


def footer(script: str, quick: bool, t0: float) -> str:
    """The closing line of a result file: run time since t0 (perf_counter) and the command to reproduce it."""
    return (f"Run time {time.perf_counter() - t0:.0f} s. Reproduce: `python validation/{script}.py"
            f"{' --quick' if quick else ''}`.")


def emit(text: str, path: Path, write: bool) -> int:
    """Print a script's report; with ``write`` (the script's --write flag) also replace ``path`` atomically
    (:func:`mfid.io.files.staged_write`).  Returns 0 (the script's exit status)."""
    from mfid.io.files import staged_write

    print(text)
    if write:
        with staged_write(path) as (tmp,):
            Path(tmp).write_text(text)
    return 0
