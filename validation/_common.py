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

import contextlib  # noqa: E402
import ctypes  # noqa: E402
import re  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

_SET_THREADS = ("scipy_openblas_set_num_threads64_", "scipy_openblas_set_num_threads", "openblas_set_num_threads64_",
                "openblas_set_num_threads")
_GET_THREADS = ("scipy_openblas_get_num_threads64_", "scipy_openblas_get_num_threads", "openblas_get_num_threads64_",
                "openblas_get_num_threads")


def _openblas_libraries():
    """ctypes handles of the OpenBLAS libraries loaded in this process (Linux; [] elsewhere)."""
    try:
        maps = Path("/proc/self/maps").read_text()
    except OSError:
        return []
    libs = []
    for path in sorted(set(re.findall(r"(/\S*openblas\S*\.so\S*)", maps))):
        try:
            libs.append(ctypes.CDLL(path))
        except OSError:
            pass
    return libs


def _symbol(lib, names):
    for name in names:
        fn = getattr(lib, name, None)
        if fn is not None:
            return fn
    return None


@contextlib.contextmanager
def blas_threads(n: int = 1):
    """Limit OpenBLAS (numpy's and scipy's) to n threads inside the block, restoring the previous count.

    Why: the identifiers do many small (100-1000)^2 matrix products (RLS updates, 70-column normal
    equations).  On this 2-core machine shared with other jobs, threaded OpenBLAS made the RLS 5x
    slower (2.8 s vs 0.55 s for 1000 samples of a 308-parameter model).  A no-op where OpenBLAS is
    not found (other BLAS, other OS); the environment variable OPENBLAS_NUM_THREADS does the same
    but only before numpy is imported.
    """
    saved = []
    for lib in _openblas_libraries():
        set_fn, get_fn = _symbol(lib, _SET_THREADS), _symbol(lib, _GET_THREADS)
        if set_fn is None or get_fn is None:
            continue
        saved.append((set_fn, int(get_fn())))
        set_fn(int(n))
    try:
        yield
    finally:
        for set_fn, k in saved:
            set_fn(k)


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


@contextlib.contextmanager
def robust_friction_flow():
    """WORKAROUND for a library bug (reported, not fixed here): mfid/plant/plant.py,
    Plant._friction_flow (the implicit friction half-step used on z1 and xarm7) raises
    "implicit friction step did not converge ... reduce dt" although Newton has converged: near
    the minimum, the Armijo test compares changes of Phi (~1e-3) of order 1e-22, below round-off,
    so the backtracking shrinks alpha at random and the damped step alpha * step never gets under
    the 1e-13 relative tolerance within 30 iterations (|grad| ~ 1e-14 by then).  collect("z1", ...)
    failed this way for seeds 0, 2, 3, 5, 6, 7, 11 within 10 s.

    Inside this block Plant._friction_flow is the same Newton iteration except that, when the
    predicted decrease grad . step is below the round-off of Phi, the full Newton step is taken
    (quadratic convergence region) instead of a line search.  Results are unchanged where the
    library's iteration converges (the final iterates differ at round-off level)."""
    import numpy as np
    import pinocchio as pin

    from mfid.errors import MfidError
    from mfid.plant import plant as plant_module

    original = plant_module.Plant._friction_flow
    tol, iters = plant_module._NEWTON_TOL, plant_module._NEWTON_ITER
    eps = np.finfo(float).eps

    def friction_flow(self, q, qd, h):
        cfg = q if self._plain else self._config(q)
        M = pin.crba(self._model, self._data, cfg)
        M = np.triu(M) + np.triu(M, 1).T
        D, F, w = self._damping, self._coulomb if self._has_coulomb else np.zeros(self.n), self._width

        def phi(v):
            dv = v - qd
            logcosh = np.logaddexp(v / w, -v / w) - np.log(2.0)
            return 0.5 * dv @ M @ dv + h * np.sum(0.5 * D * v * v + F * w * logcosh)

        v = qd.copy()
        value = phi(v)
        for _ in range(iters):
            grad = M @ (v - qd) + h * (D * v + F * np.tanh(v / w))
            hess = M + h * np.diag(D + F / w / np.cosh(v / w) ** 2)
            step = np.linalg.solve(hess, grad)
            alpha = 1.0
            if grad @ step <= 64 * eps * (abs(value) + 1e-300):
                trial = v - step  # decrease below round-off: plain Newton step
                trial_value = phi(trial)
            else:
                while True:
                    trial = v - alpha * step
                    trial_value = phi(trial)
                    if trial_value <= value - 0.25 * alpha * (grad @ step) or alpha < 1e-8:
                        break
                    alpha *= 0.5
            v, value = trial, trial_value
            if np.max(np.abs(alpha * step)) <= tol * (1.0 + np.max(np.abs(v))):
                return v
        raise MfidError(f"plant: implicit friction step did not converge at t = {self.t:.4f} s: reduce dt")

    plant_module.Plant._friction_flow = friction_flow
    try:
        yield
    finally:
        plant_module.Plant._friction_flow = original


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
