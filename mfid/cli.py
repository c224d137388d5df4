"""The `mfid` command line: argument parsing and printing only.

Exit status: 0 on success, 2 on bad input (one line on stderr naming the problem), 1 on an
internal failure.  Subcommands that report numbers take `--json` and then print one JSON object.
"""

from __future__ import annotations

import argparse
import os
import sys
import traceback

from mfid import cli_import
from mfid._version import __version__
from mfid.errors import MfidError

__all__ = ["main", "build_parser", "COMMANDS"]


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
    from mfid.text import format_summary

    return _emit(args, summarize(read_dataset(args.dataset)), format_summary)


def _cmd_collect(args) -> int:
    from mfid.simulation import collect
    from mfid.text import format_collect_summary

    ds, summary = collect(
        robot=args.robot,
        controller=args.controller,
        duration=args.duration,
        dt=args.dt,
        noise_q=args.noise_q,
        noise_qd=args.noise_qd,
        noise_tau=args.noise_tau,
        noise_x=args.noise_x,
        scenario=args.scenario,
        seed=args.seed,
        **({"optimize": True} if args.optimize else {}),
    )
    summary.out = str(ds.write(args.out))
    return _emit(args, summary, format_collect_summary)


def _cmd_identify(args) -> int:
    from mfid.identification import METHODS, FitInfo, identify
    from mfid.io import read_dataset
    from mfid.text import format_identify_summary

    ds = read_dataset(args.dataset)
    preprocessing = dict(qdd_cutoff_hz=args.qdd_cutoff, dt=args.dt, decimate=args.decimate)
    if METHODS[args.method].needs_robot:
        kwargs = dict(robot=args.robot, friction=args.friction, prior_weight=args.prior_weight)
        if args.method == "physical":
            kwargs.update(mass_ratio=args.mass_ratio, com_bounds=None if args.com_bounds == "none" else args.com_bounds)
    else:
        kwargs = dict(basis=args.basis, damping=not args.no_damping, stiffness=not args.no_stiffness,
                      coulomb=args.coulomb, forgetting=args.forgetting, memory=args.memory, recall=args.recall,
                      floor_every=args.floor_every, eps=args.eps)
    model = identify(ds, args.method, **kwargs, **preprocessing)
    path = model.save(args.out)
    if args.json:
        _print_json(dict(model.info, out=str(path), kind=model.kind))
        return 0
    return _emit(args, FitInfo.from_dict(model.info), format_identify_summary, kind=model.kind, out=path)


def _cmd_validate(args) -> int:
    from mfid.evaluation import evaluate
    from mfid.io import read_dataset
    from mfid.models import load_model
    from mfid.robots import load_robot
    from mfid.text import format_validation

    model = load_model(args.model)
    ds = read_dataset(args.dataset)
    robot = load_robot(args.robot) if args.robot else None
    result = evaluate(model, ds, robot, qdd_cutoff_hz=args.qdd_cutoff, dt=args.dt, decimate=args.decimate)
    return _emit(args, result, format_validation)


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


def _auto_or_count(text: str):
    if text == "auto":
        return text
    try:
        r = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected 'auto' or an integer >= 1, got {text!r}") from None
    if r < 1:
        raise argparse.ArgumentTypeError(f"expected 'auto' or an integer >= 1, got {text!r}")
    return r


def _prior_weight_arg(text: str):
    if text == "auto":
        return text
    try:
        w = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected 'auto' or a number >= 0, got {text!r}") from None
    if not w >= 0 or w == float("inf"):
        raise argparse.ArgumentTypeError(f"expected 'auto' or a finite number >= 0, got {text!r}")
    return w


def _range_arg(text: str) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in text.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LO:HI (two numbers), got {text!r}") from None
    return lo, hi


def _add_preprocessing_arguments(p) -> None:
    """--qdd-cutoff, --dt and --decimate: how a log becomes (q, qd, qdd, tau) (identify and validate)."""
    from mfid.signals import QDD_CUTOFF_HZ

    p.add_argument("--qdd-cutoff", type=float, default=QDD_CUTOFF_HZ, metavar="HZ",
                   help="logs without qdd: zero-phase Butterworth cutoff before differentiating qd [Hz] "
                        f"(default {QDD_CUTOFF_HZ:g})")
    p.add_argument("--dt", type=float, default=None, help="sample time for logs without t [s]")
    p.add_argument("--decimate", type=_auto_or_count, default=None, metavar="auto|R",
                   help="parallel filtering: q, qd, tau through the --qdd-cutoff filter, qdd from the filtered qd, "
                        "every R-th sample kept ('auto': 2.5x the cutoff); makes the covariance honest")


def _args_robots(p) -> None:
    _json_flag(p)


def _args_inspect(p) -> None:
    p.add_argument("dataset", metavar="DATASET", help="CSV (.csv, .csv.gz) or Parquet file")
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
    _json_flag(p)


def _args_identify(p) -> None:
    from mfid.identification import METHODS
    from mfid.regressors.friction import DEFAULT_FRICTION_SPEC, FRICTION_TERMS

    p.add_argument("dataset", metavar="DATASET", help="CSV (.csv, .csv.gz) or Parquet file")
    p.add_argument("--method", default="rls", choices=list(METHODS),
                   help="; ".join(f"{m.name}: {m.description}" + (" (needs --robot)" if m.needs_robot else "")
                                  for m in METHODS.values()))
    p.add_argument("--basis", default="linear", help="kinematics-free basis: linear | poly:D | trig:D")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--forgetting", type=float, default=None, metavar="LAM", help="RLS forgetting factor in (0, 1]")
    g.add_argument("--memory", type=float, default=None, metavar="SECONDS", help="RLS memory dt / (1 - lam) [s]")
    p.add_argument("--recall", type=float, default=None, metavar="THRESHOLD",
                   help="adaptive recall: update only when e^T S^-1 e exceeds THRESHOLD [N^2 m^2]")
    p.add_argument("--floor-every", type=_auto_or_count, default=None, metavar="K|auto",
                   help="RLS with forgetting: apply the information floor every K updates (an O(p^3) solve per K "
                        "samples; 'auto': K from the parameter count) instead of whenever trace(P) would pass its "
                        "bound (default)")
    p.add_argument("--coulomb", action="store_true", help="add smoothed Coulomb friction per joint")
    p.add_argument("--no-damping", action="store_true", help="leave out the constant damping matrix D")
    p.add_argument("--no-stiffness", action="store_true", help="leave out the constant stiffness matrix K")
    p.add_argument("--eps", type=float, default=1e-6, help="batch: M(q) >= eps I at constraint states [kg m^2]")
    p.add_argument("--robot", default=None, help="physical methods: robot name or URDF path")
    p.add_argument("--friction", default=DEFAULT_FRICTION_SPEC,
                   help=f"physical methods: friction columns (comma list of {', '.join(FRICTION_TERMS)}, or none)")
    p.add_argument("--prior-weight", type=_prior_weight_arg, default="auto", metavar="auto|W",
                   help="physical: weight of the log-det prior toward the URDF inertials; 'auto' chooses it from "
                        "held-out data (the largest weight whose held-out error is within the tolerance of the "
                        "best); 0: no prior (default: auto)")
    p.add_argument("--mass-ratio", type=_range_arg, default=None, metavar="LO:HI",
                   help="physical: each link's mass within LO..HI times its URDF mass, e.g. 0.33:3 (default: none)")
    p.add_argument("--com-bounds", default="box", choices=["box", "ellipsoid", "none"],
                   help="physical: each centre of mass inside its link's URDF-geometry box or ellipsoid (default: box)")
    _add_preprocessing_arguments(p)
    p.add_argument("--out", required=True, help="model file to write (.json)")
    _json_flag(p)


def _args_validate(p) -> None:
    p.add_argument("model", metavar="MODEL", help="model file written by `mfid identify` (.json)")
    p.add_argument("dataset", metavar="DATASET", help="held-out dataset (.csv, .csv.gz, .parquet)")
    p.add_argument("--robot", default=None, help="robot name or URDF path: compare M, C, G with Pinocchio")
    _add_preprocessing_arguments(p)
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
    "collect": ("simulate a robot under a controller and log a dataset", _args_collect, _cmd_collect),
    "identify": ("identify a model from a dataset and write it as JSON", _args_identify, _cmd_identify),
    "validate": ("score a model on a dataset (and against a URDF's ground truth)", _args_validate, _cmd_validate),
    "export": ("write a model as JSON, or a physical model as URDF for model-based control", _args_export,
               _cmd_export),
    "demo": ("run the pipeline on the built-in planar2 arm and print a summary", _args_demo, _cmd_demo),
}


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The argument parser; with ``command``, only that subcommand's arguments are built (all without)."""
    parser = argparse.ArgumentParser(
        prog="mfid", description="Identify the dynamics of rigid robot arms (Pinocchio ground truth)."
    )
    parser.add_argument("--version", action="version", version=f"mfid {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name, (text, arguments, handler, *long) in COMMANDS.items():
        if long:
            p = sub.add_parser(name, help=text, description=long[0], formatter_class=argparse.RawDescriptionHelpFormatter)
        else:
            p = sub.add_parser(name, help=text, description=text)
        if command is None or command == name:
            arguments(p)
        p.set_defaults(func=handler)
    return parser


def main(argv=None) -> int:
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
