"""CLI wall time beside the work it does: `mfid collect` and `mfid identify` against `mfid robots`, one run.

Each command runs as its own interpreter (``python3 -m mfid ...``, the installed entry point's code path), so
the times include start-up: the interpreter, imports and loading the cached compiled kernels.  Printed side
by side, with ``os.getloadavg()`` beside every timing (the machine is shared), repeated with the commands
interleaved, median and minimum:

* ``mfid robots`` -- the lightest command (start-up and the catalogue): the start-up reference;
* ``mfid collect --robot planar2 --controller mfctc --scenario paper-b --duration 10 --out F.parquet`` -- wall
  time and its control loop (controller + plant per step, as collect reports it, times the 10,000 steps);
  the same with ``--out c.csv`` (pandas writes the CSV) beside it;
* ``mfid identify <shared Panda log> --robot panda`` (physical, the default with ``--robot``) -- wall time
  and its fit time.  Fit time is what the model file records, ``training.fit_time_s``: the wall clock of
  :func:`mfid.identification.physical.identify_physical` from the end of the preprocessing and unit check to
  the fitted parameters (physical regressor, base parameters, link regions, the held-out choice of the prior
  weight, the final LMI fit).  Outside it: interpreter start-up and imports, reading the CSV.gz, the
  excitation check, preprocessing (filter, qdd), the unit check, the fit record and plausibility, writing the
  model file and the summary.

Wall is ``time.perf_counter`` around the child; CPU is the child's user + system time (``RUSAGE_CHILDREN``),
which is what the wall time would be on an idle machine for these single-threaded commands.  The children run
as an installed package does: Python's bytecode cache on (in a temporary ``PYTHONPYCACHEPREFIX``, filled by
the untimed first runs; pip compiles it at install), whatever ``PYTHONDONTWRITEBYTECODE`` says; one collect
with the caller's environment unchanged (bytecode compiled afresh when it is set) is timed beside it.  One
``-X importtime`` run of collect lists where its start-up goes (cumulative import time of the heaviest
top-level packages).  Targets (issue 15): collect wall <= 2 s including start-up; identify wall <= 1.5x its
fit time.

Run: ``python3 validation/bench_cli.py [--quick] [--write] [--data-dir DIR]``; ``--write`` rewrites
``validation/results/bench_cli.md``.  ``--quick`` runs each command once and identifies on the first 30 % of
the log (``--time-window``), a smoke test.
"""

from __future__ import annotations

import json
import os
import re
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _bench import bench_main  # noqa: E402  (validation/ helper, the script's folder)

LOG = "panda_gaz2019_exciting.csv.gz"
COLLECT = ["collect", "--robot", "planar2", "--controller", "mfctc", "--scenario", "paper-b", "--duration", "10"]
COLLECT_OUT = "F.parquet"
TARGET_COLLECT_S = 2.0
TARGET_IDENTIFY_RATIO = 1.5
HEAVY = ("pandas", "pyarrow", "pyarrow.parquet", "pinocchio", "numba", "scipy", "scipy.linalg", "scipy.signal",
         "scipy.stats", "scipy.optimize", "cvxpy", "matplotlib", "mfid.io.dataset", "mfid.robots.robot",
         "mfid.control.scenarios", "mfid.plant.plant", "mfid.simulation.datasets")
ROOT = Path(__file__).resolve().parents[1]


def _env(bytecode: Path | None) -> dict:
    """The children's environment: this repository first on PYTHONPATH; with ``bytecode``, Python's bytecode
    cache kept in that folder (as an installed package has it)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    env.pop("MFID_PROGRESS", None)
    if bytecode is not None:
        env.pop("PYTHONDONTWRITEBYTECODE", None)
        env["PYTHONPYCACHEPREFIX"] = str(bytecode)
    return env


def run_command(args: list[str], cwd: Path, extra: tuple = (), bytecode: Path | None = None) -> dict:
    """Run ``python3 [extra] -m mfid args`` in cwd (bytecode cache in ``bytecode``, or the caller's environment
    unchanged when None): wall [s], CPU (user + sys) [s], load before, stdout, stderr."""
    load = os.getloadavg()[0]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, *extra, "-m", "mfid", *args], cwd=cwd, env=_env(bytecode),
                          capture_output=True, text=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise SystemExit(f"bench_cli.py: `mfid {' '.join(args)}` failed (exit {proc.returncode}): "
                         f"{proc.stderr.strip()[-500:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return dict(wall=wall, cpu=cpu, load=load, out=proc.stdout, err=proc.stderr)


def collect_loop_s(text: str, steps: int) -> float:
    """The control loop time [s] that collect reports: 'compute: controller X us + plant Y us per step'."""
    m = re.search(r"controller ([\d.]+) us \+ plant ([\d.]+) us per step", text)
    if m is None:
        raise SystemExit("bench_cli.py: collect did not report its per-step compute time")
    return steps * (float(m.group(1)) + float(m.group(2))) * 1e-6


def import_breakdown(cwd: Path, bytecode: Path) -> list[tuple[str, float | None]]:
    """Cumulative import time [ms] of the HEAVY packages in one ``-X importtime`` run of collect (first import;
    None for those it does not import), heaviest first."""
    r = run_command([*COLLECT, "--out", "importtime.parquet"], cwd, extra=("-X", "importtime"), bytecode=bytecode)
    seen = {}
    for line in r["err"].splitlines():
        m = re.match(r"import time:\s+\d+ \|\s+(\d+) \|\s*(\S+)$", line)
        if m and m.group(2) in HEAVY and m.group(2) not in seen:
            seen[m.group(2)] = int(m.group(1)) * 1e-3
    return sorted(seen.items(), key=lambda kv: -kv[1]) + [(name, None) for name in HEAVY if name not in seen]


def _stats(values: list[float]) -> str:
    return f"{statistics.median(values):.2f} / {min(values):.2f}"


def run(quick: bool, folder: Path) -> str:
    repeats = 1 if quick else 3
    log = folder / LOG
    identify = ["identify", str(log), "--robot", "panda", "--out", "panda.json"] + (
        ["--time-window", "0:6"] if quick else [])
    rec = {k: [] for k in ("robots", "collect", "collect (--out c.csv)", "collect, no bytecode cache", "identify")}
    with tempfile.TemporaryDirectory(prefix="mfid-bench-cli-") as tmp:
        cwd, pyc = Path(tmp), Path(tmp) / "pycache"
        # untimed: load (or compile) the numba cache, write the bytecode cache of every module the commands import
        run_command([*COLLECT, "--out", "warm.parquet"], cwd, bytecode=pyc)
        run_command([*COLLECT, "--out", "warm.csv"], cwd, bytecode=pyc)
        run_command(["robots"], cwd, bytecode=pyc)
        run_command([*identify[:-2], "--out", "warm.json", "--time-window", "0:6"], cwd, bytecode=pyc)
        for _ in range(repeats):
            rec["robots"].append(run_command(["robots"], cwd, bytecode=pyc))
            for name, out, code in (("collect", COLLECT_OUT, pyc), ("collect (--out c.csv)", "c.csv", pyc),
                                    ("collect, no bytecode cache", COLLECT_OUT, None)):
                r = run_command([*COLLECT, "--out", out], cwd, bytecode=code)
                r["loop"] = collect_loop_s(r["out"] + r["err"], 10_000)
                rec[name].append(r)
            r = run_command(identify, cwd, bytecode=pyc)
            r["fit"] = float(json.loads((cwd / "panda.json").read_text())["training"]["fit_time_s"])
            rec["identify"].append(r)
        imports = import_breakdown(cwd, pyc)
    rows = []
    for name, rs in rec.items():
        extra = ""
        if name.startswith("collect"):
            extra = f"loop {_stats([r['loop'] for r in rs])}"
        elif name == "identify":
            extra = f"fit {_stats([r['fit'] for r in rs])}"
        loads = ", ".join(f"{r['load']:.1f}" for r in rs)
        rows.append(f"| mfid {name} | {_stats([r['wall'] for r in rs])} | {_stats([r['cpu'] for r in rs])} | "
                    f"{extra} | {loads} |")
    c_wall = [r["wall"] for r in rec["collect"]]
    c_cpu = [r["cpu"] for r in rec["collect"]]
    robots_wall = [r["wall"] for r in rec["robots"]]
    ratio_i = [r["wall"] / r["fit"] for r in rec["identify"]]
    outside = [r["wall"] - r["fit"] for r in rec["identify"]]
    per_run = ", ".join(f"{r['wall']:.2f} / {r['fit']:.2f} = {q:.2f}" for r, q in zip(rec["identify"], ratio_i))
    startup = [r["wall"] - r["loop"] for r in rec["collect"]]
    ok_c = min(c_wall) <= TARGET_COLLECT_S
    ok_i = statistics.median(ratio_i) <= TARGET_IDENTIFY_RATIO
    load = os.getloadavg()
    lines = [
        "# CLI wall time beside the work",
        "",
        f"`python3 validation/bench_cli.py{' --quick' if quick else ''}`: each command a fresh `python3 -m mfid` "
        f"process, {repeats} interleaved repeats after untimed runs (numba cache loaded, bytecode cache written), "
        f"median / minimum; bytecode cache on except in the row that says otherwise.  "
        f"Load average (1 min) before each run in the last column; {os.cpu_count()} cores shared with other jobs.",
        "",
        "| command | wall [s] median / min | CPU user+sys [s] median / min | work [s] median / min | load |",
        "|---|---|---|---|---|",
        *rows,
        "",
        f"- collect: wall {statistics.median(c_wall):.2f} s median, {min(c_wall):.2f} s minimum (target <= "
        f"{TARGET_COLLECT_S:g} s: {'met' if ok_c else 'NOT met'}); CPU {statistics.median(c_cpu):.2f} s; "
        f"`mfid robots` (start-up reference) {statistics.median(robots_wall):.2f} s wall in the same run; "
        f"wall outside the control loop {statistics.median(startup):.2f} s median.",
        f"- identify (physical, {'the first 6 s of ' if quick else ''}the shared Panda log): wall / fit time "
        f"{statistics.median(ratio_i):.2f} median, {min(ratio_i):.2f} minimum (target <= {TARGET_IDENTIFY_RATIO:g}: "
        f"{'met' if ok_i else 'NOT met'}); wall outside the fit {statistics.median(outside):.2f} s median; per run "
        f"(wall / fit [s] = ratio): {per_run}.  Fit time: "
        f"the model's `training.fit_time_s` (wall clock of the fit, from the end of preprocessing and the unit "
        f"check to the fitted parameters); everything else the command does is outside it.",
        f"- load average at the end: {load[0]:.1f}, {load[1]:.1f}, {load[2]:.1f} (1, 5, 15 min).",
        "",
        "Where collect's start-up goes (`python3 -X importtime -m mfid collect ...`, cumulative import time of the "
        "heaviest packages, first import, one run, load "
        f"{load[0]:.1f}):",
        "",
        "| package | import [ms] |",
        "|---|---|",
        *[f"| {name} | {'not imported' if ms is None else f'{ms:.0f}'} |" for name, ms in imports],
    ]
    return "\n".join(lines) + "\n"


def main(argv=None) -> str:
    return bench_main(argv, __doc__, "bench_cli", run, needs=LOG)


if __name__ == "__main__":
    main()
