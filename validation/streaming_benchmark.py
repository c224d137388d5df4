"""Streamed identification over many files (mfid.streaming), side by side with the in-memory fit.

Logs: smooth random trajectories (sums of sines per joint, inside the joint limits) through the robot's
inverse dynamics (``robot.inverse_dynamics``: rigid body, armature and the URDF friction), plus Gaussian
torque noise, one Parquet file per run (t, q, qd, tau; qdd is differentiated after the zero-phase filter,
so the per-run preprocessing is exercised), written to a temporary folder.

Measured in one run:

1. equality: streamed OLS / WLS / physical (planar arm and 7-DoF) and kinematics-free batch against
   ``mfid.identify`` on the concatenated dataset; one file in many chunks against one chunk;
2. scale: ``--files`` files of ``--samples`` samples of the 7-DoF Panda identified by WLS, peak RSS of a
   fresh process (``resource.getrusage``) and samples per second, beside the in-memory fit's peak RSS on
   the largest log it takes (``--memory-files`` files), as bytes per sample;
3. executors: ``workers=2`` against ``workers=1`` (speed-up, with the load average: other processes on
   the machine depress it) and a ``dask.distributed.LocalCluster`` with 2 worker processes against serial.

Run:  python3 validation/streaming_benchmark.py            (10^7 samples: 100 files of 10^5)
      python3 validation/streaming_benchmark.py --quick    (a few files, seconds)
Output: validation/results/streaming_benchmark.md (or --out DIR).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import mfid
from mfid.io import Dataset
from mfid.io.files import staged_write

sys.path.insert(0, str(Path(__file__).resolve().parent))  # validation/_common, also when loaded by the tests
from _common import add_output_arguments, markdown_table, parse_args  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
DT = 1e-3
NOISE_TAU = 0.05  # N m


def synthetic_log(robot, samples: int, seed: int, *, dt: float = DT, noise_tau: float = NOISE_TAU,
                  harmonics: int = 4) -> Dataset:
    """One run: q_j(t) = c_j + sum_k a_jk sin(2 pi f_jk t + p_jk) inside the limits (rad), qd, qdd analytic,
    tau = robot.inverse_dynamics(q, qd, qdd) + N(0, noise_tau^2) [N m]; columns t, q, qd, tau (no qdd)."""
    rng = np.random.default_rng(seed)
    n = robot.n
    lo = np.where(np.isfinite(robot.lower), robot.lower, -np.pi)
    hi = np.where(np.isfinite(robot.upper), robot.upper, np.pi)
    c, half = 0.5 * (lo + hi), 0.35 * (hi - lo)
    t = np.arange(samples) * dt
    f = rng.uniform(0.05, 0.6, size=(n, harmonics))
    a = rng.uniform(0.2, 1.0, size=(n, harmonics))
    a *= (half / a.sum(axis=1))[:, None]
    ph = rng.uniform(0, 2 * np.pi, size=(n, harmonics))
    w = 2 * np.pi * f
    arg = w[None] * t[:, None, None] + ph[None]
    q = c + np.einsum("jk,tjk->tj", a, np.sin(arg))
    qd = np.einsum("jk,tjk->tj", a * w, np.cos(arg))
    qdd = -np.einsum("jk,tjk->tj", a * w**2, np.sin(arg))
    tau = robot.inverse_dynamics(q, qd, qdd) + rng.normal(0.0, noise_tau, size=q.shape)
    meta = {"robot": robot.reload_name, "dt": dt, "source": "simulated", "seed": seed, "noise_tau": noise_tau}
    return Dataset.from_arrays(q=q, qd=qd, tau=tau, t=t, meta=meta)


def write_logs(robot, folder, files: int, samples: int, seed: int = 0) -> list[Path]:
    """``files`` synthetic runs of ``samples`` each as Parquet in ``folder`` (seeds seed..seed+files-1)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    return [synthetic_log(robot, samples, seed + i).write(folder / f"run{seed + i:04d}.parquet") for i in range(files)]


def relative(a, b) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.linalg.norm(a - b) / max(np.linalg.norm(b), 1e-300))


def _params(model):
    if hasattr(model, "parameters") and not callable(model.parameters):
        return np.asarray(model.parameters)
    return np.asarray(getattr(model, "theta"))


def replicate_logs(robot, folder, files: int, samples: int, trajectories: int, seed: int = 0) -> list[Path]:
    """``files`` runs made cheaply: ``trajectories`` noise-free synthetic runs (inverse dynamics evaluated once
    each), file i = run ``i % trajectories`` plus its own N(0, NOISE_TAU^2) torque noise (seed 10000 + i)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    base = [synthetic_log(robot, samples, seed + k, noise_tau=0.0) for k in range(trajectories)]
    out = []
    for i in range(files):
        ds = base[i % trajectories]
        tau = ds.tau + np.random.default_rng(10_000 + seed + i).normal(0.0, NOISE_TAU, size=ds.tau.shape)
        meta = dict(ds.meta, seed=seed + i, noise_tau=NOISE_TAU, trajectory_seed=seed + i % trajectories)
        out.append(Dataset.from_arrays(q=ds.q, qd=ds.qd, tau=tau, t=ds.t, meta=meta).write(folder / f"run{i:04d}.parquet"))
    return out


def _child(argv) -> dict:
    """In a fresh process (clean peak RSS): fit, then report seconds, samples, CPU and peak RSS [bytes]."""
    kind, folder, files, workers = argv[0], Path(argv[1]), int(argv[2]), int(argv[3])
    paths = sorted(folder.glob("run*.parquet"))[:files]
    rob = mfid.load_robot("panda")
    cpu0 = os.times()
    t0 = time.perf_counter()
    if kind == "baseline":  # imports and the robot only
        from mfid import streaming  # noqa: F401
        own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
        return {"kind": kind, "rss_self": own, "rss_children_max": 0}
    if kind == "streamed":
        from mfid.streaming import identify_streamed
        model = identify_streamed(paths, "wls", robot=rob, workers=workers)
    elif kind == "dask":
        from dask.distributed import Client, LocalCluster

        from mfid.streaming import identify_streamed
        with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                          dashboard_address=None) as cluster, Client(cluster) as client:
            t0 = time.perf_counter()
            model = identify_streamed(paths, "wls", robot=rob, client=client)
    else:
        from mfid.streaming import concatenate_runs
        model = mfid.identify(concatenate_runs(paths), "wls", robot=rob)
    seconds = time.perf_counter() - t0
    cpu1 = os.times()
    own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    kids = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss * 1024
    info = model.info.get("streaming", {})
    return {"kind": kind, "files": len(paths), "samples": model.info["samples"], "seconds": seconds,
            "cpu_self": (cpu1.user - cpu0.user) + (cpu1.system - cpu0.system),
            "worker_cpu_s": info.get("worker_cpu_s", {}), "start_method": info.get("start_method"),
            "rss_self": own, "rss_children_max": kids, "parameters": model.parameters.tolist(),
            "masses": model.parameters[: 10 * rob.n: 10].tolist(), "urdf_masses": rob.inertial_parameters()[::10].tolist(),
            "coms": _coms(model.parameters, rob.n), "urdf_coms": _coms(rob.inertial_parameters(), rob.n)}


def _coms(pi, n):
    pi = np.asarray(pi, float)[: 10 * n].reshape(n, 10)
    return (pi[:, 1:4] / pi[:, :1]).tolist()


def _run_child(*args) -> dict:
    """Run ``_child(args)`` in a fresh interpreter; beside its own figures, the peak total proportional set size
    (PSS: shared pages counted once) of its process tree, sampled every 0.5 s with psutil when installed."""
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    proc = subprocess.Popen([sys.executable, __file__, "--child", *map(str, args)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)
    peak_pss = None
    try:
        import psutil

        top, peak_pss = psutil.Process(proc.pid), 0
        while proc.poll() is None:
            total = 0
            try:
                for p in [top, *top.children(recursive=True)]:
                    total += p.memory_full_info().pss
            except (psutil.NoSuchProcess, psutil.AccessDenied, psutil.ZombieProcess):
                pass
            peak_pss = max(peak_pss, total)
            time.sleep(0.5)
    except ImportError:
        pass
    out, err = proc.communicate()
    if proc.returncode:
        raise RuntimeError(f"child {args} failed: {err[-2000:]}")
    result = json.loads(out.strip().splitlines()[-1])
    result["pss_tree_peak"] = peak_pss
    return result


def _load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


EQUALITY_NOTE = (
    "The physical (LMI) and batch fits are conic programs: their interior-point points are refined to the exact "
    "optimum (Newton on the KKT system of the active constraints, mfid.estimators.lmi / batch), so both paths "
    "solve the same problem to round-off. Physical fits are compared on the base parameters K pi: the data fix "
    "only those; the standard parameters along the directions only the weak prior (1e-3) fixes have a Hessian "
    "condition number near 1e11 and move by round-off times that (column 'standard / theta'). Chunking is compared "
    "on the same quantity and on the predicted torques over the file. One 2.5-s planar2 run leaves directions "
    "excited at 5e-10 of the strongest eigenvalue of Y^T Y (cond(Y) 4e4): through the normal equations (eigen-"
    "decomposition of A = Y^T Y, cond(Y)^2) round-off moved the batch theta by 1e-8 between chunkings. The streamed "
    "batch fits therefore start from the square root (SVD of the merged TSQR factor: eps cond(Y)) and refine in "
    "least-squares form (mfid.estimators.batch.SquareRootNormalEquations); theta itself is compared. Last column: "
    "the in-memory batch fit of that one file (it still forms A = Y^T Y) against the one-chunk square-root fit: "
    "the in-memory path's own round-off on the weak directions, not a difference of the problems.")


def equality_rows(tmp: Path, quick: bool) -> list[list]:
    """Streamed against in-memory on multi-file logs, per method (relative differences)."""
    from mfid.signals import prepare
    from mfid.streaming import concatenate_runs, identify_streamed

    rows = []
    cases = [("planar2", 3, 2500), ("panda", 3, 3000 if quick else 6000)]
    for name, files, samples in cases:
        rob = mfid.load_robot(name)
        paths = write_logs(rob, tmp / f"eq-{name}", files, samples)
        ds = concatenate_runs(paths)
        q1, qd1, qdd1, _, _ = prepare(concatenate_runs(paths[:1]))
        methods = [("ols", {}), ("wls", {}), ("physical", {"prior_weight": 1e-3})]
        if name == "planar2":
            methods += [("batch", {}), ("batch-free-c", {})]
        for method, extra in methods:
            batch = method.startswith("batch")
            kw = extra if batch else dict(extra, robot=rob)
            ref = mfid.identify(ds, method, **kw)
            got = identify_streamed(paths, method, chunk_rows=997, **kw)
            one = identify_streamed(paths[:1], method, chunk_rows=10**7, **kw)
            many = identify_streamed(paths[:1], method, chunk_rows=101, **kw)
            full = [m.theta if batch else m.parameters for m in (ref, got, one, many)]
            K = np.asarray(ref.base["K"]) if method == "physical" else np.eye(full[0].size)
            p, q, p1, pm = (K @ x for x in full)
            torque = relative(many.inverse_dynamics(q1, qd1, qdd1), one.inverse_dynamics(q1, qd1, qdd1))
            memory_one = relative(mfid.identify(concatenate_runs(paths[:1]), method, **kw).theta, one.theta) if batch else ""
            rows.append([name, method, f"{files} x {samples}", relative(q, p), relative(full[1], full[0]),
                         relative(got.info["training_rmse"], ref.info["training_rmse"]), relative(pm, p1), torque,
                         "base parameters K pi" if method == "physical" else ("theta" if batch else "standard parameters"),
                         memory_one])
    return rows


def bad_input_rows(tmp: Path) -> list[list]:
    """The error of each bad input (one line)."""
    from mfid.errors import MfidError
    from mfid.streaming import ProcessExecutor, identify_streamed

    rob = mfid.load_robot("planar2")
    paths = write_logs(rob, tmp / "bad", 3, 1500)
    other = synthetic_log(mfid.load_robot("ur5"), 1500, 9).write(tmp / "bad" / "other_arm.parquet")
    corrupt = tmp / "bad" / "corrupt.parquet"
    corrupt.write_bytes(b"PAR1 not parquet")
    rows = []
    for what, inputs, kw in (("another joint count", [*paths, other], {}),
                             ("corrupt file among many", [*paths, corrupt], {}),
                             ("killed worker", paths, {"executor": ProcessExecutor(2), "chunk_rows": -1})):
        try:
            if what == "killed worker":
                ProcessExecutor(1).run(os._exit, [3], [str(paths[0])])
            else:
                identify_streamed(inputs, "wls", robot=rob, **kw)
            rows.append([what, "no error (bug)", ""])
        except MfidError as exc:
            rows.append([what, type(exc).__name__, str(exc).splitlines()[0][:160]])
    return rows


def _autogroup() -> str:
    try:
        return Path("/proc/sys/kernel/sched_autogroup_enabled").read_text().strip()
    except OSError:
        return "unknown"


def _rss(r) -> float:
    return max(r["rss_self"], r["rss_children_max"])


def executor_section(folder: Path, files: int, samples: int, repeats: int, markdown_table) -> list[str]:
    """workers=1 against workers=2 (fresh processes, alternated ``repeats`` times), with the CPU of every worker,
    then a Dask LocalCluster with 2 worker processes against serial."""
    rows, cpu_rows, w1 = [], [], None
    for attempt in range(1, repeats + 1):
        load = _load()
        w1 = _run_child("streamed", folder, files, 1)
        w2 = _run_child("streamed", folder, files, 2)
        workers = sorted(w2["worker_cpu_s"].values())
        critical = w2["cpu_self"] + (workers[-1] if workers else 0.0)
        # the same tasks cost more CPU seconds on a loaded machine (shared caches and cores): scale the busiest
        # worker by serial task CPU / the 2 workers' task CPU
        inflation = sum(workers) / max(sum(w1["worker_cpu_s"].values()), 1e-9)
        normalized = w2["cpu_self"] + (workers[-1] / inflation if workers else 0.0)
        rows.append([attempt, load, _load(), w1["seconds"], w2["seconds"], w1["seconds"] / w2["seconds"],
                     w1["cpu_self"] / critical, inflation, w1["cpu_self"] / normalized,
                     relative(w2["parameters"], w1["parameters"])])
        cpu_rows.append([attempt, w1["cpu_self"], sum(w1["worker_cpu_s"].values()), w2["cpu_self"],
                         " / ".join(f"{c:.1f}" for c in workers), w2["start_method"]])
    try:
        dk = _run_child("dask", folder, files, 2)
        dask_row = [dk["seconds"], w1["seconds"] / dk["seconds"], relative(dk["parameters"], w1["parameters"]),
                    " / ".join(f"{c:.1f}" for c in sorted(dk["worker_cpu_s"].values()))]
    except RuntimeError as exc:
        dask_row = ["failed", str(exc).splitlines()[-1][:120], "", ""]
    return [
        f"## Executors: {files} files of {samples} samples (Panda, WLS), workers=1 against workers=2", "",
        f"Each fit in a fresh process, alternated. The machine has {os.cpu_count()} cores shared with other agents; "
        f"the kernel's autogroup scheduling is {'on' if _autogroup() == '1' else 'off (' + _autogroup() + ')'}: "
        "under contention every session (each agent, and this script) gets one fair share of the CPUs however many "
        "processes it runs, so the wall-clock speed-up tends to 1 when the load average is well above 2. The "
        "CPU-bound speed-up is what the wall speed-up is on 2 free cores: serial CPU / (parent CPU + the busiest "
        "worker's CPU) of the 2-worker fit. On a loaded machine the same per-file tasks also cost more CPU seconds in "
        "the 2 workers than in the serial run (other agents share the caches and cores; on an idle machine the ratio "
        "at load about 1, in the previous committed run, it was 0.95 and 1.09): 'task CPU ratio' is the 2 workers' task CPU over the serial run's, and the normalized "
        "speed-up divides the busiest worker's CPU by it.", "",
        markdown_table(["attempt", "load before", "load after", "workers=1 [s]", "workers=2 [s]", "wall speed-up",
                        "CPU-bound speed-up", "task CPU ratio (2 workers / serial)", "CPU-bound, normalized",
                        "rel. diff parameters"], rows), "",
        "CPU seconds per process (tasks: CPU of the per-file tasks, measured in the process that ran them; parent: "
        "the whole fitting process, for workers=1 tasks included):", "",
        markdown_table(["attempt", "workers=1 process", "workers=1 tasks", "workers=2 parent", "workers=2 workers (tasks)",
                        "start method"], cpu_rows), "",
        markdown_table(["Dask LocalCluster, 2 worker processes (loopback)", "seconds", "wall speed-up vs workers=1",
                        "rel. diff parameters vs serial", "worker CPU [s]"],
                       [["WLS through the Client", *dask_row]]), ""]


def large_section(folder: Path, args, markdown_table) -> list[str]:
    """--large: ``args.files`` files of ``args.samples`` (10^7 samples) by WLS, streamed, with peak memory, beside the
    in-memory fit on the largest log it takes."""
    rob = mfid.load_robot("panda")
    t = time.perf_counter()
    replicate_logs(rob, folder, args.files, args.samples, args.trajectories)
    gen_s = time.perf_counter() - t
    load0 = _load()
    base = _run_child("baseline", folder, 0, 1)
    quarter = _run_child("streamed", folder, max(1, args.files // 10), 2)
    big = _run_child("streamed", folder, args.files, 2)
    mem = _run_child("memory", folder, args.memory_files, 1)
    load1 = _load()
    mb = lambda x: float("nan") if x is None else x / 2**20  # noqa: E731

    def row(name, r):
        return [name, r["samples"], r["seconds"], r["samples"] / r["seconds"], mb(r["rss_self"]),
                mb(r["rss_children_max"]), mb(r["pss_tree_peak"]), _rss(r) / r["samples"]]

    over = (_rss(mem) - base["rss_self"]) / mem["samples"]
    budget = (1.5 * 2**30 - base["rss_self"]) / over
    masses, urdf = np.asarray(big["masses"]), np.asarray(big["urdf_masses"])
    com_err = np.abs(np.asarray(big["coms"]) - np.asarray(big["urdf_coms"])).max()
    return [
        f"## Scale: Panda (7 DoF), WLS, {args.files} files of {args.samples} samples", "",
        f"Logs made cheaply: {args.trajectories} synthetic trajectories (sums of sines, inverse dynamics of the URDF "
        f"model with its friction), each replicated with its own torque noise (N(0, {NOISE_TAU}^2) N m, a seed per "
        f"file) into {args.files} Parquet files: {gen_s:.0f} s. Each fit runs in a fresh process; peak RSS from "
        "getrusage (the process, and the largest worker), and the peak total PSS of the process tree (shared pages "
        "counted once, psutil, sampled every 0.5 s). Importing mfid and loading the robot alone peaks at "
        f"{mb(base['rss_self']):.0f} MB. Load average before / after: {load0} / {load1}.", "",
        markdown_table(["fit", "samples", "seconds", "samples/s", "peak RSS process [MB]", "peak RSS largest worker [MB]",
                        "peak PSS tree [MB]", "bytes / sample (peak RSS)"],
                       [row(f"streamed, workers=2, {quarter['files']} files", quarter),
                        row(f"streamed, workers=2, {big['files']} files", big),
                        row(f"in memory, {mem['files']} files concatenated", mem)]), "",
        f"In memory the peak grows by {over:.0f} bytes per sample over the import baseline, so the largest log it "
        f"takes within 1.5 GB is about {budget:.3g} samples (extrapolated from the {mem['samples']}-sample run); "
        "streamed, the peak does not grow with the number of files.", "",
        f"Plausibility of the streamed fit (simulated from the URDF, so the URDF is the truth): masses {np.round(masses, 3).tolist()} "
        f"kg against the URDF's {np.round(urdf, 3).tolist()} (largest relative difference "
        f"{np.max(np.abs(masses - urdf) / urdf):.2g}); centres of mass within {com_err:.2g} m of the URDF's.", ""]


def main(argv=None) -> Path:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_output_arguments(parser)  # --quick (a few small files), --write, --out
    parser.add_argument("--large", action="store_true",
                        help="only the scale run: --files files of --samples samples (10^7) by WLS, peak memory")
    parser.add_argument("--files", type=int, default=100, help="--large: files")
    parser.add_argument("--samples", type=int, default=100_000, help="--large: samples per file")
    parser.add_argument("--trajectories", type=int, default=10, help="--large: distinct trajectories replicated")
    parser.add_argument("--memory-files", type=int, default=10, help="--large: files of the in-memory reference fit")
    parser.add_argument("--speedup-files", type=int, default=100, help="files of the workers=1 / 2 comparison")
    parser.add_argument("--speedup-samples", type=int, default=10_000, help="samples per file of that comparison")
    parser.add_argument("--repeats", type=int, default=2, help="alternations of workers=1 / workers=2")
    parser.add_argument("--executors-only", action="store_true",
                        help="only workers=1 against workers=2 (re-measure when the load is lower)")
    parser.add_argument("--child", nargs=4, help=argparse.SUPPRESS)
    args = parse_args(parser, argv)
    if args.child:
        print(json.dumps(_child(args.child)))
        return None
    if args.quick:
        args.files, args.samples, args.trajectories, args.memory_files = 4, 5000, 2, 2
        args.speedup_files, args.speedup_samples, args.repeats = 4, 3000, 1
    name = "streaming_benchmark" + ("_large" if args.large else "_executors" if args.executors_only else "")
    lines = [f"# Streamed identification (mfid.streaming){' (quick)' if args.quick else ''}", "",
             f"Load average at start (1, 5, 15 min; the machine has {os.cpu_count()} cores): {_load()}", ""]
    with tempfile.TemporaryDirectory() as td:
        tmp = Path(td)
        if args.large:
            lines += large_section(tmp / "large", args, markdown_table)
        else:
            if not args.executors_only:
                t = time.perf_counter()
                eq = equality_rows(tmp, args.quick)
                lines += ["## Streamed vs in-memory (mfid.identify on the concatenated runs)", "",
                          "Each file a run, prepared whole (zero-phase filter, trim); chunks of 997 prepared rows. "
                          "Last column: one file in chunks of 101 rows against one chunk. " + EQUALITY_NOTE, "",
                          markdown_table(["robot", "method", "files x samples", "rel. diff (compared)",
                                          "rel. diff standard / theta", "rel. diff training RMSE",
                                          "101-row chunks vs 1 chunk (compared)", "101 vs 1: predicted torques",
                                          "compared", "1 file: in memory (normal equations) vs 1 chunk"], eq),
                          "", f"({time.perf_counter() - t:.0f} s)", ""]
            write_logs(mfid.load_robot("panda"), tmp / "fleet", args.speedup_files, args.speedup_samples)
            lines += executor_section(tmp / "fleet", args.speedup_files, args.speedup_samples, args.repeats,
                                      markdown_table)
            if not args.executors_only:
                lines += ["## Bad input", "", markdown_table(["input", "error", "message"], bad_input_rows(tmp)), ""]
    args.out.mkdir(parents=True, exist_ok=True)
    target = args.out / (f"{name}_quick.md" if args.quick else f"{name}.md")
    with staged_write(target) as (tmpfile,):
        tmpfile.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return target


if __name__ == "__main__":
    main()
