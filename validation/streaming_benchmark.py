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

from _common import add_output_arguments, parse_args  # noqa: E402  (validation/ helper, the script's folder)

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


def _child(argv) -> dict:
    """In a fresh process (clean peak RSS): fit, then report seconds, samples and peak RSS [bytes]."""
    kind, folder, files, workers = argv[0], Path(argv[1]), int(argv[2]), int(argv[3])
    paths = sorted(folder.glob("run*.parquet"))[:files]
    rob = mfid.load_robot("panda")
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
    own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    kids = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss * 1024
    return {"kind": kind, "files": len(paths), "samples": model.info["samples"], "seconds": seconds,
            "rss_self": own, "rss_children_max": kids, "parameters": model.parameters.tolist(),
            "masses": model.parameters[: 10 * rob.n: 10].tolist(), "urdf_masses": rob.inertial_parameters()[::10].tolist()}


def _run_child(*args) -> dict:
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    out = subprocess.run([sys.executable, __file__, "--child", *map(str, args)], capture_output=True, text=True,
                         env=env, check=False)
    if out.returncode:
        raise RuntimeError(f"child {args} failed: {out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def _load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def equality_rows(tmp: Path, quick: bool) -> list[list]:
    """Streamed against in-memory on multi-file logs, per method (relative differences)."""
    from mfid.streaming import concatenate_runs, identify_streamed

    rows = []
    cases = [("planar2", 3, 2500), ("panda", 3, 3000 if quick else 6000)]
    for name, files, samples in cases:
        rob = mfid.load_robot(name)
        paths = write_logs(rob, tmp / f"eq-{name}", files, samples)
        ds = concatenate_runs(paths)
        methods = [("ols", {}), ("wls", {}), ("physical", {"prior_weight": 1e-3})]
        if name == "planar2":
            methods.append(("batch", {}))
        for method, extra in methods:
            kw = dict(extra, robot=rob) if method != "batch" else extra
            ref = mfid.identify(ds, method, **kw)
            got = identify_streamed(paths, method, chunk_rows=997, **kw)
            one = identify_streamed(paths[:1], method, chunk_rows=10**7, **kw)
            many = identify_streamed(paths[:1], method, chunk_rows=101, **kw)
            if method == "batch":
                p, q, p1, pm = ref.theta, got.theta, one.theta, many.theta
            else:
                K = np.asarray(ref.base["K"]) if method == "physical" else np.eye(ref.parameters.size)
                p, q, p1, pm = (K @ m.parameters for m in (ref, got, one, many))
            rows.append([name, method, f"{files} x {samples}", relative(q, p),
                         relative(got.info["training_rmse"], ref.info["training_rmse"]), relative(pm, p1),
                         "base parameters K pi (conic solver)" if method == "physical" else
                         ("theta (conic solver)" if method == "batch" else "standard parameters")])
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


def _executors_only(args, markdown_table, lines) -> Path:
    with tempfile.TemporaryDirectory() as td:
        folder = Path(td) / "fleet"
        write_logs(mfid.load_robot("panda"), folder, args.speedup_files, args.samples)
        rows = []
        for attempt in (1, 2):
            load = _load()
            w1 = _run_child("streamed", folder, args.speedup_files, 1)
            w2 = _run_child("streamed", folder, args.speedup_files, 2)
            rows.append([attempt, load, _load(), w1["seconds"], w2["seconds"], w1["seconds"] / w2["seconds"],
                         relative(w2["parameters"], w1["parameters"])])
    lines += [f"## workers=2 against workers=1, {args.speedup_files} files of {args.samples} samples (Panda, WLS)", "",
              markdown_table(["attempt", "load before", "load after", "workers=1 [s]", "workers=2 [s]", "speed-up",
                              "rel. diff parameters"], rows), ""]
    target = args.out / "streaming_benchmark_executors.md"
    with staged_write(target) as (tmpfile,):
        tmpfile.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return target


def main(argv=None) -> Path:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_output_arguments(parser)  # --quick (a few small files), --write, --out
    parser.add_argument("--files", type=int, default=100)
    parser.add_argument("--samples", type=int, default=100_000)
    parser.add_argument("--memory-files", type=int, default=10, help="files of the in-memory reference fit")
    parser.add_argument("--speedup-files", type=int, default=8, help="files of the workers=1 / 2 comparison")
    parser.add_argument("--executors-only", action="store_true",
                    help="only workers=1 against workers=2 on --speedup-files files (re-measure when the load is lower)")
    parser.add_argument("--child", nargs=4, help=argparse.SUPPRESS)
    args = parse_args(parser, argv)
    if args.child:
        print(json.dumps(_child(args.child)))
        return None
    if args.quick:
        args.files, args.samples, args.memory_files, args.speedup_files = 4, 5000, 2, 4
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from _common import markdown_table

    lines = [f"# Streamed identification (mfid.streaming){' (quick)' if args.quick else ''}", "",
             f"Load average at start (1, 5, 15 min; the machine has {os.cpu_count()} cores): {_load()}", ""]
    if args.executors_only:
        return _executors_only(args, markdown_table, lines)
    with tempfile.TemporaryDirectory() as td:
        tmp = Path(td)
        t = time.perf_counter()
        eq = equality_rows(tmp, args.quick)
        lines += ["## Streamed vs in-memory (mfid.identify on the concatenated runs)", "",
                  "Each file a run, prepared whole (zero-phase filter, trim); chunks of 997 prepared rows. "
                  "Last column: one file in chunks of 101 rows against one chunk.", "",
                  markdown_table(["robot", "method", "files x samples", "rel. diff parameters",
                                  "rel. diff training RMSE", "101-row chunks vs 1 chunk", "compared"], eq),
                  "", f"({time.perf_counter() - t:.0f} s)", ""]
        rob = mfid.load_robot("panda")
        t = time.perf_counter()
        folder = tmp / "fleet"
        write_logs(rob, folder, args.files, args.samples)
        gen_s = time.perf_counter() - t
        load0 = _load()
        base = _run_child("baseline", folder, 0, 1)
        small = _run_child("streamed", folder, max(1, args.files // 4), 2)
        big = _run_child("streamed", folder, args.files, 2)
        mem = _run_child("memory", folder, args.memory_files, 1)
        sub = min(args.speedup_files, args.files)
        load1 = _load()
        w1 = _run_child("streamed", folder, sub, 1)
        w2 = _run_child("streamed", folder, sub, 2)
        load2 = _load()
        try:
            dk = _run_child("dask", folder, sub, 2)
        except RuntimeError as exc:
            dk = {"error": str(exc)[-300:]}
        rss = lambda r: max(r["rss_self"], r["rss_children_max"])  # noqa: E731
        lines += [f"## Scale: Panda (7 DoF), WLS, {args.files} files of {args.samples} samples", "",
                  f"Generated in {gen_s:.0f} s. Peak RSS = max(process, largest worker) from getrusage in a "
                  f"fresh process; importing mfid and loading the robot alone peaks at {base['rss_self'] / 2**20:.0f} MB. "
                  f"Load average before: {load0}.", "",
                  markdown_table(["fit", "samples", "seconds", "samples/s", "peak RSS [MB]",
                                  "bytes / sample"],
                                 [[f"streamed, workers=2, {r['files']} files", r["samples"], r["seconds"],
                                   r["samples"] / r["seconds"], rss(r) / 2**20, rss(r) / r["samples"]]
                                  for r in (small, big)] +
                                 [
                                  [f"in memory, {mem['files']} files concatenated", mem["samples"], mem["seconds"],
                                   mem["samples"] / mem["seconds"], rss(mem) / 2**20, rss(mem) / mem["samples"]]]),
                  "", f"Streamed parameters vs in-memory ({mem['files']} files) are on different logs; masses "
                  f"(kg) streamed: {np.round(big['masses'], 3).tolist()}, URDF: "
                  f"{np.round(big['urdf_masses'], 3).tolist()}.", ""]
        same_dask = relative(dk["parameters"], w1["parameters"]) if "parameters" in dk else dk.get("error")
        lines += [f"## Executors on {sub} files of {args.samples} samples", "",
                  f"Load average before/after: {load1} / {load2} (other agents share the 2 cores: a load "
                  "above 2 depresses the speed-up).", "",
                  markdown_table(["executor", "seconds", "samples/s", "speed-up vs workers=1",
                                  "rel. diff parameters vs serial"],
                                 [["workers=1 (serial)", w1["seconds"], w1["samples"] / w1["seconds"], 1.0, 0.0],
                                  ["workers=2 (processes)", w2["seconds"], w2["samples"] / w2["seconds"],
                                   w1["seconds"] / w2["seconds"], relative(w2["parameters"], w1["parameters"])],
                                  ["Dask LocalCluster, 2 processes", dk.get("seconds", float("nan")),
                                   dk["samples"] / dk["seconds"] if "seconds" in dk else float("nan"),
                                   w1["seconds"] / dk["seconds"] if "seconds" in dk else float("nan"), same_dask]]),
                  ""]
        lines += ["## Bad input", "", markdown_table(["input", "error", "message"], bad_input_rows(tmp)), ""]
    args.out.mkdir(parents=True, exist_ok=True)
    target = args.out / ("streaming_benchmark_quick.md" if args.quick else "streaming_benchmark.md")
    with staged_write(target) as (tmpfile,):
        tmpfile.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return target


if __name__ == "__main__":
    main()
