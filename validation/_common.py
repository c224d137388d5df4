"""Shared helpers of the validation scripts: their common arguments, locating the shared data, writing results.

Every script takes (``add_output_arguments`` + ``parse_args``):
  --quick            a small fast run (smoke test); its files are named <name>_quick
  --write            rewrite the committed results in validation/results (never without it)
  --out FOLDER       write the result file and figures to FOLDER instead (default: a new temporary folder,
                     printed, when neither --write nor --out is given)
  --data-dir DIR     the shared datasets (default: $MFID_DATA_DIR, else ../shared/data beside the repository);
                     a missing file is a one-line error, exit 2
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

from mfid.io.files import staged_write

ROOT = Path(__file__).resolve().parents[1]
DATA_ENV = "MFID_DATA_DIR"
SHARED_DATA = (ROOT / ".." / "shared" / "data").resolve()
RESULTS = ROOT / "validation" / "results"
_data = {"dir": None}


def data_dir(arg=None) -> Path:
    """--data-dir ``arg``, else $MFID_DATA_DIR, else ../shared/data beside the repository."""
    return Path(arg or os.environ.get(DATA_ENV) or SHARED_DATA).expanduser()


def shared(name: str) -> Path:
    """Path of a file of the shared data folder (:func:`data_dir`, or the script's --data-dir); when absent, one
    line on stderr naming the file and how to point elsewhere, and exit status 2."""
    path = (_data["dir"] or data_dir()) / name
    if not path.is_file():
        print(f"{Path(sys.argv[0]).name}: error: {path} not found: give --data-dir DIR (or set {DATA_ENV}) to the "
              "folder holding the shared datasets", file=sys.stderr)
        raise SystemExit(2)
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


def publish(name: str, text: str, args) -> Path:
    """Print a script's report and write it as <name>.md (or <name>_quick.md for --quick) in ``args.out``."""
    print(text)
    return write_result(output_name(name, args.quick), text, args.out)


def write_result(name: str, text: str, folder=None) -> Path:
    """Write validation/results/<name>.md (or <folder>/<name>.md) and return its path."""
    folder = RESULTS if folder is None else Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}.md"
    with staged_write(path) as (tmp,):
        tmp.write_text(text if text.endswith("\n") else text + "\n")
    return path


# ---------------------------------------------------------------------------------------------
# helpers added for the physical-identification scripts (real_logs, monte_carlo_crb, report, ...)
# ---------------------------------------------------------------------------------------------

import re  # noqa: E402,F401
import time  # noqa: E402

def blas_threads(n: int = 1):
    """Context manager: BLAS (numpy's and scipy's) limited to n threads inside the block (threadpoolctl).

    Why: the identifiers do many small (100-1000)^2 matrix products; on a 2-core machine threaded
    OpenBLAS made them several times slower.  The library limits its own hot loops (mfid/_blas.py);
    the scripts also wrap their other small-matrix work."""
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=int(n), user_api="blas")


class Progress:
    """Prints one line per finished case with the elapsed wall time: `[ 3/24  12.3 s] text`; a step past the
    announced total raises the total (the counter never reads 10/9)."""

    def __init__(self, total: int, stream=None):
        self.total, self.done, self.t0 = int(total), 0, time.perf_counter()
        self.stream = stream or sys.stdout

    def elapsed(self) -> float:
        return time.perf_counter() - self.t0

    def step(self, text: str) -> None:
        self.done += 1
        self.total = max(self.total, self.done)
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


def add_output_arguments(parser, data: bool = False) -> None:
    """--quick, --write, --out FOLDER (and --data-dir DIR when ``data``): the module docstring."""
    parser.add_argument("--quick", action="store_true", help="small fast run (smoke test); results go to "
                        "<name>_quick.md / .png so that a smoke run never overwrites the full results")
    parser.add_argument("--write", action="store_true", help="rewrite the committed results in validation/results")
    parser.add_argument("--out", type=Path, default=None, help="folder for the result file and figures (default: "
                        "validation/results with --write, else a new temporary folder)")
    if data:
        parser.add_argument("--data-dir", type=Path, default=None, help=f"folder of the shared datasets (default: "
                            f"${DATA_ENV}, else ../shared/data beside the repository)")


def parse_args(parser, argv):
    """``parser.parse_args(argv)`` with ``args.out`` resolved (--out, else validation/results with --write, else a
    new temporary folder) and the shared-data folder set from --data-dir."""
    args = parser.parse_args(argv)
    if args.out is None:
        args.out = RESULTS if args.write else Path(tempfile.mkdtemp(prefix="mfid-validation-"))
    if getattr(args, "data_dir", None) is not None:
        _data["dir"] = data_dir(args.data_dir)
    return args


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
