"""Many logs in one command: ``mfid identify DATASET...`` and ``mfid validate MODEL DATASET...`` streamed
(:mod:`mfid.streaming`: several files, glob patterns and directories, each file a run; ``--workers N`` local
processes or ``--scheduler ADDRESS`` a Dask cluster; ``--chunk-rows``), and ``mfid collect --seeds A:B`` (one
file per seed, each written atomically).  Progress (files done / total, samples per second) goes to stderr.

A call with one plain file and none of ``--workers``, ``--scheduler``, ``--chunk-rows`` is not streamed: it keeps
the in-memory path and its output.  A dead worker or a lost Dask task is an internal failure (exit 1, one line);
bad input (a file of another arm, a corrupt file) exits 2 naming the file; no model file is written then.
"""

from __future__ import annotations

import glob
import math
import os
import sys
import time

from mfid.cli.options import was_given
from mfid.cli.output import one_line_warnings, print_json, save_model

__all__ = ["add_stream_arguments", "is_streamed", "StreamProgress", "cmd_identify_streamed", "cmd_validate_streamed",
           "add_sweep_arguments", "cmd_collect_sweep", "refuse_sweep_options", "STREAM_OPTIONS"]

#: options that make a call streamed (argument dest -> the option as typed)
STREAM_OPTIONS = {"workers": "--workers", "scheduler": "--scheduler", "chunk_rows": "--chunk-rows"}
#: identify keywords a streamed fit takes (mfid.streaming.identify_streamed); others must be unset
STREAMED_KEYWORDS = frozenset({"robot", "friction", "prior_weight", "mass_ratio", "com_bounds", "mass_bounds",
                               "prior_tolerance", "basis", "damping", "stiffness", "coulomb", "eps",
                               "accept_run_disagreement"})
#: at most this many progress lines per pass when stderr is not a terminal
PROGRESS_LINES = 20


def _positive_int(text: str) -> int:
    import argparse

    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}")
    return value


def _executor_arguments(p) -> None:
    p.add_argument("--workers", type=_positive_int, default=None, metavar="N",
                   help="process the files on N local worker processes (default: 1, in this process)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="process the files on a Dask distributed cluster, e.g. tcp://host:8786 (needs "
                        "mfid[dask]) (default: none)")


def add_stream_arguments(p) -> None:
    """--workers, --scheduler and --chunk-rows of identify and validate, added to ``p`` (their argparse parser)."""
    from mfid.streaming.fit import DEFAULT_CHUNK_ROWS

    _executor_arguments(p)
    p.add_argument("--chunk-rows", type=_positive_int, default=None, metavar="ROWS",
                   help=f"several files: prepared samples per chunk; bounds the memory per worker "
                        f"(default: {DEFAULT_CHUNK_ROWS})")


def is_streamed(args) -> bool:
    """Whether the call (``args``, the parsed command line) is streamed: several DATASET entries, a directory or glob pattern, or a streaming option."""
    if len(args.dataset) > 1 or any(was_given(args, d) for d in STREAM_OPTIONS):
        return True
    entry = args.dataset[0]
    return os.path.isdir(entry) or (glob.has_magic(entry) and not os.path.exists(entry))


def _refuse(args, options: dict, what: str) -> None:
    for dest, flag in options.items():
        if was_given(args, dest):
            args._parser.error(f"{flag} does not apply to several files ({what}); run it on one file, or split each "
                               "file first with `mfid split`")


class StreamProgress:
    """Progress callback of :mod:`mfid.streaming`: ``mfid: statistics 3/100 files, 300000 samples, 1.2e+04
    samples/s`` on stderr, redrawn in place on a terminal, else at most PROGRESS_LINES lines per pass.

    enabled : show it (``mfid.progress`` rules: off with --json / --quiet, on on a terminal or MFID_PROGRESS=1).
    stream : the text stream written to (default: sys.stderr).
    """

    def __init__(self, enabled: bool, stream=None):
        self.enabled, self.stream = enabled, sys.stderr if stream is None else stream
        self.live = bool(getattr(self.stream, "isatty", lambda: False)())

    def __call__(self, p) -> None:
        if not self.enabled:
            return
        every = max(1, math.ceil(p.files_total / PROGRESS_LINES))
        last = p.files_done == p.files_total
        if not (self.live or last or p.files_done % every == 0):
            return
        text = (f"mfid: {p.stage} {p.files_done}/{p.files_total} files, {p.samples_done} samples, "
                f"{p.samples_per_s:.3g} samples/s, {p.elapsed_s:.1f} s")
        self.stream.write(("\r" + text + ("\n" if last else "")) if self.live else text + "\n")
        self.stream.flush()


def _progress(args) -> StreamProgress:
    from mfid.progress import progress_enabled

    quiet = getattr(args, "json", False) or getattr(args, "quiet", False)
    return StreamProgress(False if quiet else progress_enabled())


def _executor_options(args) -> dict:
    from mfid.streaming import DEFAULT_CHUNK_ROWS

    return dict(workers=args.workers, scheduler=args.scheduler,
                chunk_rows=DEFAULT_CHUNK_ROWS if args.chunk_rows is None else args.chunk_rows)


def _run(work):
    """``work()``; a dead worker or lost task becomes one line on stderr and exit status 1 (None returned)."""
    from mfid.streaming import WorkerError

    try:
        return work(), 0
    except WorkerError as exc:
        print(f"mfid: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return None, 1


def cmd_identify_streamed(args, options: dict) -> int:
    """``mfid identify`` over several files (``args``: the parsed command line); ``options``: the method's keywords (``mfid.cli.fit.method_options``)."""
    from mfid.identification import FitInfo
    from mfid.models.base import check_model_target
    from mfid.streaming import identify_streamed
    from mfid.text import format_identify_summary

    _refuse(args, {"train_fraction": "--train-fraction", "time_window": "--time-window"},
            "every file is a whole training run")
    unsupported = {k: v for k, v in options.items() if k not in STREAMED_KEYWORDS}
    given = [k for k, v in unsupported.items() if v is not None and v is not False]
    if given:
        args._parser.error(f"--{given[0].replace('_', '-')} does not apply to several files (streamed fits take "
                           f"{', '.join(sorted(STREAMED_KEYWORDS))}); run it on one file")
    options = {k: v for k, v in options.items() if k in STREAMED_KEYWORDS}
    check_model_target(args.out)
    with one_line_warnings():
        model, status = _run(lambda: identify_streamed(
            args.dataset, args.method, progress=_progress(args), qdd_cutoff_hz=args.qdd_cutoff, dt=args.dt,
            decimate=args.decimate, **_executor_options(args), **options))
    if status:
        return status
    path = save_model(model, args.out)
    if args.json:
        print_json(dict(model.info, out=str(path), kind=model.kind))
        return 0
    files = model.info["streaming"]["files"]
    print(format_identify_summary(FitInfo.from_dict(model.info), kind=model.kind, out=path)
          + f"\n  streamed over {len(files)} files, {model.info['streaming']['samples_per_s']:.3g} samples/s")
    return 0


def cmd_validate_streamed(args) -> int:
    """``mfid validate MODEL DATASET...``: per-joint torque RMSE and NRMSE over several files (``args``: the parsed
    command line); returns the exit status."""
    from mfid.streaming import validate_streamed

    _refuse(args, {"train_fraction": "--train-fraction", "time_window": "--time-window", "held_out": "--held-out",
                   "robot": "--robot", "plot": "--plot"}, "several files are scored by their torque errors only")
    t0 = time.perf_counter()
    result, status = _run(lambda: validate_streamed(
        args.model, args.dataset, progress=_progress(args), qdd_cutoff_hz=args.qdd_cutoff, dt=args.dt,
        decimate=args.decimate, **_executor_options(args)))
    if status:
        return status
    if args.json:
        print_json(result)
        return 0
    lines = [f"validated {args.model} on {len(result['files'])} files, {result['samples']} samples "
             f"({time.perf_counter() - t0:.1f} s)", "  joint  torque RMSE [N m]  NRMSE"]
    lines += [f"  {j + 1:5d}  {r:17.4g}  {e:.4g}" for j, (r, e) in enumerate(zip(result["rmse"], result["nrmse"]))]
    print("\n".join(lines))
    return 0


def add_sweep_arguments(p) -> None:
    """--seeds and its executors, added to ``p`` (the collect parser)."""
    p.add_argument("--seeds", default=None, metavar="A:B",
                   help="run every seed of A:B (A..B-1), A:B:STEP or a comma list, each to its own file: --out is "
                        "then a folder, or a file name with {seed} (e.g. logs/run{seed:03d}.parquet) (default: none, "
                        "one run of --seed)")
    _executor_arguments(p)


def refuse_sweep_options(args) -> None:
    """For ``args`` (the parsed collect command line): --workers / --scheduler without --seeds are one-line errors (a single run has nothing to distribute)."""
    for dest in ("workers", "scheduler"):
        if was_given(args, dest):
            args._parser.error(f"{STREAM_OPTIONS[dest]} applies only with --seeds (a single run is not distributed)")


def cmd_collect_sweep(args) -> int:
    """``mfid collect --seeds A:B``: :func:`mfid.streaming.collect_sweep`, one file per seed (``args``: the parsed
    command line); returns the exit status."""
    from pathlib import Path

    from mfid.streaming import collect_sweep, parse_seeds

    for dest, flag in (("plot", "--plot"),):
        if was_given(args, dest):
            args._parser.error(f"{flag} does not apply to --seeds; plot one run's file instead")
    if args.seed != 0:
        args._parser.error("give either --seed or --seeds, not both")
    seeds = parse_seeds(args.seeds)
    out = Path(args.out)
    folder, pattern = (out.parent, out.name) if "{seed" in out.name else (out, "seed{seed:04d}.parquet")
    options = dict(robot=args.robot, controller=args.controller, duration=args.duration, dt=args.dt,
                   noise_q=args.noise_q, noise_qd=args.noise_qd, noise_tau=args.noise_tau, noise_x=args.noise_x,
                   scenario=args.scenario, **({"optimize": True} if args.optimize else {}))
    t0 = time.perf_counter()
    paths, status = _run(lambda: collect_sweep(seeds, folder, pattern=pattern, workers=args.workers,
                                               scheduler=args.scheduler, progress=_progress(args), **options))
    if status:
        return status
    result = {"seeds": seeds, "files": [str(p) for p in paths], "seconds": time.perf_counter() - t0}
    if args.json:
        print_json(result)
        return 0
    print(f"collected {len(paths)} runs of {args.robot} under {args.controller} into {folder} "
          f"({result['seconds']:.1f} s)")
    return 0
