"""The `mfid` command line: argument parsing and printing only.

Exit status: 0 on success, 2 on bad input (one line on stderr naming the problem), 1 on an
internal failure.  Subcommands that report numbers take `--json` and then print one JSON object.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
import traceback
import warnings

from mfid import cli_import
from mfid._version import __version__
from mfid.errors import DatasetError, MfidError

__all__ = ["main", "build_parser", "COMMANDS", "KINEMATICS_FREE_OPTIONS", "PHYSICAL_OPTIONS"]

#: identify options that only kinematics-free methods take (argument dest -> the option as typed)
KINEMATICS_FREE_OPTIONS = {"basis": "--basis", "forgetting": "--forgetting", "memory": "--memory",
                           "recall": "--recall", "floor_every": "--floor-every", "eps": "--eps",
                           "coulomb": "--coulomb", "no_damping": "--no-damping", "no_stiffness": "--no-stiffness"}
#: identify options that only methods with the robot's kinematics take
PHYSICAL_OPTIONS = {"robot": "--robot", "friction": "--friction", "prior_weight": "--prior-weight",
                    "mass_ratio": "--mass-ratio", "com_bounds": "--com-bounds"}
#: options of one method only (dest -> methods)
_ONLY_FOR = {"forgetting": ("rls",), "memory": ("rls",), "recall": ("rls",), "floor_every": ("rls",),
             "eps": ("batch", "batch-free-c"), "prior_weight": ("physical",), "mass_ratio": ("physical",),
             "com_bounds": ("physical",)}


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors: ``mfid COMMAND: error: MESSAGE (see --help)`` on stderr, exit 2."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {' '.join(message.split())} (see {self.prog} --help)\n")


class _HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Descriptions kept as written; every option's help ends with its default (flags: off)."""

    def _get_help_string(self, action):
        text = action.help or ""
        if ("default" in text or not action.option_strings or action.default is argparse.SUPPRESS
                or action.required):
            return text
        if isinstance(action, (argparse._StoreTrueAction,)):
            return text + " (default: off)"
        if action.default is None:
            return text + " (default: none)"
        return text + " (default: %(default)s)"


class _StoreGiven(argparse._StoreAction):
    """Store action that also records, in ``namespace._given``, that the user typed the option (for options whose
    default must stay visible as the registry's value, e.g. --friction)."""

    def __call__(self, parser, namespace, values, option_string=None):
        super().__call__(parser, namespace, values, option_string)
        namespace._given = set(getattr(namespace, "_given", ())) | {self.dest}


def _given(args, dest: str) -> bool:
    """True when the user gave option ``dest`` (a None / False sentinel default, or recorded by _StoreGiven)."""
    if dest in _TRACKED:
        return dest in getattr(args, "_given", ())
    value = getattr(args, dest)
    return value is not None and value is not False


#: options with a real default whose "given" state _StoreGiven records
_TRACKED = {"friction", "qdd_cutoff"}


@contextlib.contextmanager
def _one_line_warnings():
    """Library warnings (cvxpy UserWarning, numpy RuntimeWarning, ...) become one ``mfid: warning:`` line each
    on stderr (repeats counted), never the raw warning with its source path."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            yield
        finally:
            seen: dict[str, int] = {}
            for w in caught:
                text = " ".join(str(w.message).split())
                key = f"{w.category.__name__}: {text[:300]}"
                seen[key] = seen.get(key, 0) + 1
            for key, count in seen.items():
                print(f"mfid: warning: {key}" + (f" ({count} times)" if count > 1 else ""), file=sys.stderr)


def _progress(args):
    from mfid.progress import Progress

    return Progress(enabled=False if (getattr(args, "json", False) or getattr(args, "quiet", False)) else None)


def _save_model(model, path):
    """Write the model file through staged_write (umask, atomic), the same JSON as ``model.save``."""
    from pathlib import Path

    from mfid.io.files import json_text, staged_write

    path = Path(path)
    try:
        with staged_write(path) as (tmp,):
            tmp.write_text(json_text(model.to_dict(), indent=1))
    except OSError as exc:
        raise DatasetError(f"--out {path}: cannot write the model file ({exc.strerror or exc})") from None
    return path


def _print_json(obj) -> None:
    """One standard JSON object on stdout (non-finite numbers as null)."""
    from mfid.io.files import json_text

    print(json_text(obj))


def _emit(args, result, formatter, **text_options) -> int:
    """Print ``result`` as one JSON object (``--json``; dataclasses through their ``to_dict()``) or as
    ``formatter(result, **text_options)``; exit status 0."""
    if args.json:
        _print_json(result.to_dict() if hasattr(result, "to_dict") else result)
    else:
        print(formatter(result, **text_options))
    return 0


# ---------------------------------------------------------------------- subcommands
def _cmd_robots(args) -> int:
    from mfid.robots import CATALOG, load_robot
    from mfid.text import format_robots

    rows = []
    for name, spec in CATALOG.items():
        robot = load_robot(name)
        rows.append({"name": name, "dof": robot.n, "end_effector": robot.end_effector_frame,
                     "description": spec.description})
    return _emit(args, {"robots": rows}, lambda r: format_robots(r["robots"]))


def _cmd_inspect(args) -> int:
    from mfid.io import read_dataset, summarize
    from mfid.signals import check_units
    from mfid.text import format_summary

    ds = read_dataset(args.dataset)
    summary = summarize(ds)
    summary["unit_warnings"] = [str(w) for w in check_units(ds.q, ds.qd, ds.tau, ds.t)]
    if args.plot:
        from mfid.plots import dataset_figures

        summary["figures"] = [str(p) for p in dataset_figures(args.plot, ds)]
    return _emit(args, summary, format_summary)


def _cmd_split(args) -> int:
    from mfid.io import SUFFIXES, read_dataset
    from mfid.split import split_dataset

    for flag, out in (("--out-train", args.out_train), ("--out-test", args.out_test)):
        if not out.lower().endswith(SUFFIXES):
            raise DatasetError(f"{flag} {out}: unsupported file suffix; expected one of {', '.join(SUFFIXES)}")
    ds = read_dataset(args.dataset)
    train, test = split_dataset(ds, args.train_fraction, args.time_window)
    result = {"train": str(train.write(args.out_train)), "test": str(test.write(args.out_test)),
              "train_samples": train.N, "test_samples": test.N, "runs": len(ds.segments())}
    return _emit(args, result, lambda r: (f"wrote {r['train']} ({r['train_samples']} samples) and {r['test']} "
                                          f"({r['test_samples']} samples), split in each of {r['runs']} run(s)"))


def _cmd_collect(args) -> int:
    from mfid.simulation import collect
    from mfid.text import format_collect_summary

    with _progress(args).stage(f"simulate {args.robot} under {args.controller}"):
        ds, summary = collect(
            robot=args.robot, controller=args.controller, duration=args.duration, dt=args.dt, noise_q=args.noise_q,
            noise_qd=args.noise_qd, noise_tau=args.noise_tau, noise_x=args.noise_x, scenario=args.scenario,
            seed=args.seed, **({"optimize": True} if args.optimize else {}))
    summary.out = str(ds.write(args.out))
    if args.plot:
        from mfid.plots import tracking_figure

        paths = tracking_figure(args.plot, ds)
        if args.json:
            _print_json(dict(summary.to_dict(), figures=[str(p) for p in paths]))
            return 0
        print(format_collect_summary(summary) + "\n" + "\n".join(f"  wrote {p}" for p in paths))
        return 0
    return _emit(args, summary, format_collect_summary)


def _check_identify_options(args, parser) -> None:
    """Options that do not apply to the method are errors (one line, exit 2); fills the defaults."""
    from mfid.identification import METHODS

    if args.method is None:
        args.method = "physical" if args.robot is not None else "rls"
    given = lambda dest: _given(args, dest)  # noqa: E731
    physical = METHODS[args.method].needs_robot
    wrong = KINEMATICS_FREE_OPTIONS if physical else PHYSICAL_OPTIONS
    for dest, flag in wrong.items():
        if given(dest):
            kind = "methods with the robot's kinematics" if physical else "kinematics-free methods"
            other = "a kinematics-free method (rls, batch, batch-free-c)" if physical else "ols, wls or physical"
            parser.error(f"{flag} does not apply to --method {args.method} ({kind} do not take it); "
                         f"leave it out or use {other}")
    for dest, methods in _ONLY_FOR.items():
        if given(dest) and args.method not in methods:
            flag = {**KINEMATICS_FREE_OPTIONS, **PHYSICAL_OPTIONS}[dest]
            parser.error(f"{flag} applies only to --method {' or '.join(methods)}, not {args.method}")
    defaults = {"basis": "linear", "eps": 1e-6, "prior_weight": "auto", "com_bounds": "box"}
    for dest, value in defaults.items():
        if getattr(args, dest) is None:
            setattr(args, dest, value)


def _read_for_fit(args, progress, what: str):
    """Read the dataset, check --qdd-cutoff against it, and cut the --train-fraction / --time-window part
    (``what``: "train" or "test"); returns (dataset, split record or None)."""
    from mfid.io import read_dataset
    from mfid.split import split_dataset, split_description

    with progress.stage(f"read {args.dataset}"):
        ds = read_dataset(args.dataset)
    if _given(args, "qdd_cutoff") and ds.has("qdd") and args.decimate is None:
        raise DatasetError(f"--qdd-cutoff: {args.dataset} has qdd columns, which are used as they are; leave "
                           "--qdd-cutoff out, or add --decimate to filter q, qd, tau and re-derive qdd")
    split = None
    if args.train_fraction is not None or args.time_window is not None:
        train, test = split_dataset(ds, args.train_fraction, args.time_window)
        ds = train if what == "train" else test
        split = split_description(args.train_fraction, args.time_window)
    return ds, split


def _cmd_identify(args) -> int:
    from mfid.identification import METHODS, FitInfo, identify
    from mfid.text import format_identify_summary

    from mfid.models.base import check_model_target

    _check_identify_options(args, args._parser)
    check_model_target(args.out)  # before the fit: a model never overwrites its input or a non-model file
    progress = _progress(args)
    ds, split = _read_for_fit(args, progress, "train")
    preprocessing = dict(qdd_cutoff_hz=args.qdd_cutoff, dt=args.dt, decimate=args.decimate)
    if METHODS[args.method].needs_robot:
        kwargs = dict(robot=args.robot, friction=args.friction)
        if args.method == "physical":
            kwargs.update(prior_weight=args.prior_weight, mass_ratio=args.mass_ratio,
                          com_bounds=None if args.com_bounds == "none" else args.com_bounds)
    else:
        kwargs = dict(basis=args.basis, damping=not args.no_damping, stiffness=not args.no_stiffness,
                      coulomb=args.coulomb, forgetting=args.forgetting, memory=args.memory, recall=args.recall,
                      floor_every=args.floor_every, eps=args.eps)
    stage = f"fit ({args.method}" + (", prior weight chosen on a grid" if args.prior_weight == "auto"
                                     and args.method == "physical" else "") + f", {ds.N} samples)"
    with _one_line_warnings(), progress.stage(stage):
        model = identify(ds, args.method, **kwargs, **preprocessing)
    if split is not None:
        model.info["split"] = split
    if ds.meta.get("closed_loop"):
        changes = (ds.meta.get("scenario_description") or {}).get("payload_changes") or []
        print(f"mfid: note: closed-loop log (controller {ds.meta.get('controller')}, scenario "
              f"{ds.meta.get('scenario')}): least squares is biased by measurement noise fed back through the "
              "controller; see validation/closed_loop_iv.py" + (f"; payload changes {changes}" if changes else ""),
              file=sys.stderr)
    path = _save_model(model, args.out)
    if args.json:
        _print_json(dict(model.info, out=str(path), kind=model.kind))
        return 0
    return _emit(args, FitInfo.from_dict(model.info), format_identify_summary, kind=model.kind, out=path)


def _cmd_validate(args) -> int:
    from mfid.evaluation import evaluate
    from mfid.models import load_model
    from mfid.robots import load_robot
    from mfid.text import format_validation

    model = load_model(args.model)
    if args.held_out:
        if args.train_fraction is not None or args.time_window is not None:
            args._parser.error("--held-out takes the split from the model file: leave out --train-fraction/--time-window")
        split = model.info.get("split")
        if not split:
            raise DatasetError(f"--held-out: {args.model} records no training split (identify it with "
                               "--train-fraction or --time-window, or give them here)")
        if "train_fraction" in split:
            args.train_fraction = split["train_fraction"]
        else:
            lo, hi = split["time_window"]
            args.time_window = (float("-inf") if lo is None else lo, float("inf") if hi is None else hi)
    progress = _progress(args)
    ds, _ = _read_for_fit(args, progress, "test")
    robot = load_robot(args.robot) if args.robot else None
    with _one_line_warnings(), progress.stage(f"score on {ds.N} samples"):
        result = evaluate(model, ds, robot, qdd_cutoff_hz=args.qdd_cutoff, dt=args.dt, decimate=args.decimate,
                          keep_series=bool(args.plot))
    figures = []
    if args.plot:
        from mfid.plots import validation_figures

        with _one_line_warnings(), progress.stage(f"plots in {args.plot}"):
            figures = [str(p) for p in validation_figures(args.plot, result, model)]
    if args.json:
        _print_json(dict(result.to_dict(), **({"figures": figures} if figures else {})))
        return 0
    print(format_validation(result) + "".join(f"\n  wrote {p}" for p in figures))
    return 0


def _cmd_export(args) -> int:
    from mfid.export import export_model, friction_sidecar_path
    from mfid.models import load_model
    from mfid.text import format_export

    path = export_model(load_model(args.model), args.out, args.format, force=args.force)
    sidecar = friction_sidecar_path(path) if args.format == "urdf" else None
    files = [str(path)] + ([str(sidecar)] if sidecar else [])
    result = {"out": str(path), "format": args.format, "files": files, "sidecar": sidecar and str(sidecar)}
    return _emit(args, result, format_export)


def _cmd_demo(args) -> int:
    from mfid.demo import run_demo

    summary = run_demo(out_dir=args.out_dir, seed=args.seed, duration=args.duration)
    return _emit(args, summary, lambda s: s["text"])


# ---------------------------------------------------------------------- parser
def _json_flag(p) -> None:
    p.add_argument("--json", action="store_true", help="print one JSON object")


def _auto_or(convert, valid, expected: str):
    """An argparse type: the text "auto", or ``convert(text)`` when ``valid`` holds (else ``expected`` is said)."""
    def parse(text: str):
        if text == "auto":
            return text
        try:
            value = convert(text)
        except ValueError:
            value = None
        if value is None or not valid(value):
            raise argparse.ArgumentTypeError(f"expected 'auto' or {expected}, got {text!r}")
        return value
    return parse


#: --decimate, --floor-every: "auto" or a count >= 1; --prior-weight: "auto" or a finite weight >= 0
_auto_or_count = _auto_or(int, lambda r: r >= 1, "an integer >= 1")
_prior_weight_arg = _auto_or(float, lambda w: 0 <= w < float("inf"), "a finite number >= 0")


def _range_arg(text: str) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in text.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LO:HI (two numbers), got {text!r}") from None
    return lo, hi


def _time_window_arg(text: str):
    from mfid.split import parse_time_window

    try:
        return parse_time_window(text)
    except DatasetError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _fraction_arg(text: str) -> float:
    try:
        f = float(text)
    except ValueError:
        f = float("nan")
    if not 0 < f < 1:
        raise argparse.ArgumentTypeError(f"expected a number in (0, 1), e.g. 0.7, got {text!r}")
    return f


def _add_split_arguments(p, required: bool = False, role: str = "") -> None:
    """--train-fraction F | --time-window A:B (mfid.split.split_dataset); ``role`` says which part is used."""
    g = p.add_mutually_exclusive_group(required=required)
    g.add_argument("--train-fraction", type=_fraction_arg, default=None, metavar="F",
                   help=f"training part: the first F of each run's samples (runs: the trajectory column){role} "
                        "(default: none, the whole log)")
    g.add_argument("--time-window", type=_time_window_arg, default=None, metavar="A:B",
                   help=f"training part: samples with A <= t < B [s] in each run (A: or :B open-ended){role} "
                        "(default: none)")
    return g


def _quiet_flag(p) -> None:
    p.add_argument("--quiet", action="store_true", help="no progress on stderr (progress is shown on a terminal "
                   "only; MFID_PROGRESS=1 forces it on, 0 off)")


def _plot_arg(p, what: str) -> None:
    p.add_argument("--plot", default=None, metavar="DIR", help=f"write PNG figures ({what}) to DIR (default: none)")


def _add_preprocessing_arguments(p) -> None:
    """--qdd-cutoff, --dt and --decimate: how a log becomes (q, qd, qdd, tau) (identify and validate)."""
    from mfid.signals import QDD_CUTOFF_HZ

    p.add_argument("--qdd-cutoff", type=float, default=QDD_CUTOFF_HZ, metavar="HZ", action=_StoreGiven,
                   help="logs without qdd: zero-phase Butterworth cutoff before differentiating qd [Hz]; an error "
                        "for logs with qdd unless --decimate")
    p.add_argument("--dt", type=float, default=None, help="sample time for logs without t [s]")
    p.add_argument("--decimate", type=_auto_or_count, default=None, metavar="auto|R",
                   help="parallel filtering: q, qd, tau through the --qdd-cutoff filter, qdd from the filtered qd, "
                        "every R-th sample kept ('auto': 2.5x the cutoff); makes the covariance honest "
                        "(default: none)")


def _args_robots(p) -> None:
    _json_flag(p)


def _args_inspect(p) -> None:
    p.add_argument("dataset", metavar="DATASET", help="CSV (.csv, .csv.gz) or Parquet file")
    _plot_arg(p, "signals.png: q, qd, qdd, tau over time; ranges.png: min..max per joint")
    _json_flag(p)


def _args_split(p) -> None:
    p.add_argument("dataset", metavar="DATASET", help="CSV (.csv, .csv.gz) or Parquet file")
    _add_split_arguments(p, required=True)
    p.add_argument("--out-train", required=True, metavar="FILE", help="training part (.csv, .csv.gz, .parquet)")
    p.add_argument("--out-test", required=True, metavar="FILE", help="the complementary test part")
    _json_flag(p)


def _args_collect(p) -> None:
    from mfid.control.scenarios import scenario_names
    from mfid.simulation import CONTROLLERS, DEFAULT_SCENARIO

    defaults = ", ".join(f"{r} {s}" for r, s in DEFAULT_SCENARIO.items())
    p.add_argument("--robot", default="planar2", help="robot name (see `mfid robots`) or URDF path")
    p.add_argument("--controller", default="excite", choices=CONTROLLERS,
                   help="excite: Fourier excitation tracked by a joint PID; pid (identity Jacobian), pid-jac "
                        "(estimated Jacobian), mfctc (model-free CTC), ctc (analytic CTC, ground truth), "
                        "adaptive (Slotine-Li): closed-loop runs of --scenario")
    p.add_argument("--scenario", default=None,
                   help=f"closed-loop scenario: {', '.join(scenario_names())} (default per robot: {defaults})")
    p.add_argument("--duration", type=float, default=10.0, help="seconds to simulate [s]")
    p.add_argument("--dt", type=float, default=1e-3, help="integration and logging step [s]")
    p.add_argument("--noise-q", type=float, default=0.0, help="std of position noise [rad]")
    p.add_argument("--noise-qd", type=float, default=0.0, help="std of velocity noise [rad/s]")
    p.add_argument("--noise-tau", type=float, default=0.0, help="std of torque noise [N m]")
    p.add_argument("--noise-x", type=float, default=0.0, help="std of end-effector position noise [m]")
    p.add_argument("--optimize", action="store_true",
                   help="excite: optimise the Fourier coefficients for the condition number of the base "
                        "regressor (SLSQP, 2 starts)")
    p.add_argument("--seed", type=int, default=0, help="random seed")
    p.add_argument("--out", required=True, help="output file (.csv, .csv.gz or .parquet)")
    _plot_arg(p, "tracking.png: x vs x_des, or q vs q_des")
    _quiet_flag(p)
    _json_flag(p)


def _args_identify(p) -> None:
    from mfid.identification import METHODS
    from mfid.regressors.friction import DEFAULT_FRICTION_SPEC, FRICTION_TERMS

    p.add_argument("dataset", metavar="DATASET", help="CSV (.csv, .csv.gz) or Parquet file")
    p.add_argument("--method", default=None, choices=list(METHODS),
                   help="; ".join(f"{m.name}: {m.description}" + (" (needs --robot)" if m.needs_robot else "")
                                  for m in METHODS.values()) + " (default: physical with --robot, else rls)")
    kf = "kinematics-free methods only: "
    p.add_argument("--basis", default=None, help=kf + "basis linear | poly:D | trig:D (default: linear)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--forgetting", type=float, default=None, metavar="LAM",
                   help="rls only: forgetting factor in (0, 1] (default: 1, no forgetting)")
    g.add_argument("--memory", type=float, default=None, metavar="SECONDS",
                   help="rls only: memory dt / (1 - lam) [s] (default: infinite)")
    p.add_argument("--recall", type=float, default=None, metavar="THRESHOLD",
                   help="rls only: adaptive recall, update only when e^T S^-1 e exceeds THRESHOLD [N^2 m^2] "
                        "(default: every sample)")
    p.add_argument("--floor-every", type=_auto_or_count, default=None, metavar="K|auto",
                   help="rls only, with forgetting: apply the information floor every K updates (an O(p^3) solve "
                        "per K samples; 'auto': K from the parameter count) (default: whenever trace(P) would pass "
                        "its bound)")
    p.add_argument("--coulomb", action="store_true", help=kf + "add smoothed Coulomb friction per joint")
    p.add_argument("--no-damping", action="store_true", help=kf + "leave out the constant damping matrix D")
    p.add_argument("--no-stiffness", action="store_true", help=kf + "leave out the constant stiffness matrix K")
    p.add_argument("--eps", type=float, default=None,
                   help="batch, batch-free-c only: M(q) >= eps I at constraint states [kg m^2] (default: 1e-06)")
    p.add_argument("--robot", default=None,
                   help="ols, wls, physical: robot name or URDF path (default: none; with it --method defaults "
                        "to physical)")
    p.add_argument("--friction", default=DEFAULT_FRICTION_SPEC, action=_StoreGiven,
                   help=f"ols, wls, physical: friction columns (comma list of {', '.join(FRICTION_TERMS)}, or none)")
    p.add_argument("--prior-weight", type=_prior_weight_arg, default=None, metavar="auto|W",
                   help="physical only: weight of the log-det prior toward the URDF inertials; 'auto' chooses it "
                        "from held-out data (the largest weight whose held-out error is within the tolerance of "
                        "the best); 0: no prior (default: auto)")
    p.add_argument("--mass-ratio", type=_range_arg, default=None, metavar="LO:HI",
                   help="physical only: each link's mass within LO..HI times its URDF mass, e.g. 0.33:3 "
                        "(default: none)")
    p.add_argument("--com-bounds", default=None, choices=["box", "ellipsoid", "none"],
                   help="physical only: each centre of mass inside its link's URDF-geometry box or ellipsoid "
                        "(default: box)")
    _add_split_arguments(p, role=", the rest left for validate")
    _add_preprocessing_arguments(p)
    p.add_argument("--out", required=True, help="model file to write (.json)")
    _quiet_flag(p)
    _json_flag(p)


def _args_validate(p) -> None:
    p.add_argument("model", metavar="MODEL", help="model file written by `mfid identify` (.json)")
    p.add_argument("dataset", metavar="DATASET", help="held-out dataset (.csv, .csv.gz, .parquet)")
    p.add_argument("--robot", default=None, help="robot name or URDF path: compare M, C, G with Pinocchio")
    g = _add_split_arguments(p, role="; validate scores the complementary part (the same split as identify's)")
    g.add_argument("--held-out", action="store_true",
                   help="score the part the model was not trained on (the split recorded by identify)")
    _add_preprocessing_arguments(p)
    _plot_arg(p, "torque.png, residuals.png, mass_matrix_eigenvalues.png, plausibility.png for physical models")
    _quiet_flag(p)
    _json_flag(p)


def _args_export(p) -> None:
    from mfid.export import FORMATS

    p.add_argument("model", metavar="MODEL", help="model file written by `mfid identify` (.json)")
    p.add_argument("--format", default="json", choices=list(FORMATS),
                   help="; ".join(f"{name}: {text}" for name, text in FORMATS.items()) + " (default: json)")
    p.add_argument("--out", required=True, help="file to write")
    p.add_argument("--force", action="store_true",
                   help="export even a model that fails the export checks (non-finite or implausible parameters)")
    _json_flag(p)


def _args_demo(p) -> None:
    p.add_argument("--out-dir", default="mfid-demo", help="folder for the dataset, models and figures")
    p.add_argument("--duration", type=float, default=30.0, help="seconds of data to collect [s]")
    p.add_argument("--seed", type=int, default=0, help="random seed")
    _json_flag(p)


#: subcommand -> (help, arguments, handler[, long description shown verbatim]); each subcommand's arguments (and the registries they read)
#: are built only when that subcommand runs, so that `mfid inspect` does not import the solvers
COMMANDS = {
    "robots": ("list the built-in robots with their DoF", _args_robots, _cmd_robots),
    "inspect": ("summarize a dataset (joints, samples, rate, ranges)", _args_inspect, _cmd_inspect),
    "import": (cli_import.HELP, cli_import.add_import_arguments, cli_import.cmd_import, cli_import.DESCRIPTION),
    "split": ("split a dataset by time into a training and a test file (per run)", _args_split, _cmd_split),
    "collect": ("simulate a robot under a controller and log a dataset", _args_collect, _cmd_collect),
    "identify": ("identify a model from a dataset and write it as JSON", _args_identify, _cmd_identify),
    "validate": ("score a model on a dataset (and against a URDF's ground truth)", _args_validate, _cmd_validate),
    "export": ("write a model as JSON, or a physical model as URDF for model-based control", _args_export,
               _cmd_export),
    "demo": ("run the pipeline on the built-in planar2 arm and print a summary", _args_demo, _cmd_demo),
}


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The argument parser; with ``command``, only that subcommand's arguments are built (all without)."""
    parser = _Parser(prog="mfid", description="Identify the dynamics of rigid robot arms (Pinocchio ground truth).",
                     formatter_class=_HelpFormatter)
    parser.add_argument("--version", action="version", version=f"mfid {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name, (text, arguments, handler, *long) in COMMANDS.items():
        p = sub.add_parser(name, help=text, description=long[0] if long else text, formatter_class=_HelpFormatter)
        if command is None or command == name:
            arguments(p)
        p.set_defaults(func=handler, _parser=p)
    return parser


def main(argv=None) -> int:
    from mfid.io.files import install_signal_cleanup

    install_signal_cleanup()  # SIGTERM runs the finally blocks: no temporary file left behind
    argv = sys.argv[1:] if argv is None else list(argv)
    command = next((a for a in argv if not a.startswith("-")), "")
    args = build_parser(command).parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except MfidError as exc:
        msg = " ".join(str(exc).split())
        print(f"mfid: error: {msg}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # e.g. `mfid inspect x --json | head`
        sys.stdout = open(os.devnull, "w")
        return 0
    except KeyboardInterrupt:
        print("mfid: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # internal failure: say so, traceback on request
        if os.environ.get("MFID_DEBUG"):
            traceback.print_exc()
        print(f"mfid: internal error: {type(exc).__name__}: {exc} (set MFID_DEBUG=1 for a traceback)",
              file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
