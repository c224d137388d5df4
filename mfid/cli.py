"""The `mfid` command line: argument parsing and printing only.

Exit status: 0 on success, 2 on bad input (one line on stderr naming the problem), 1 on an
internal failure.  Subcommands that report numbers take `--json` and then print one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import traceback

import numpy as np

from mfid._version import __version__
from mfid.errors import MfidError

__all__ = ["main", "build_parser"]


def _json_default(obj):
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    return str(obj)


def _print_json(obj) -> None:
    print(json.dumps(obj, default=_json_default, allow_nan=True))


# ---------------------------------------------------------------------- subcommands
def _cmd_robots(args) -> int:
    from mfid.robots import CATALOG, load_robot

    rows = []
    for name, spec in CATALOG.items():
        robot = load_robot(name)
        rows.append({"name": name, "dof": robot.n, "end_effector": robot.end_effector_frame,
                     "description": spec.description})
    if args.json:
        _print_json({"robots": rows})
    else:
        width = max(len(r["name"]) for r in rows)
        print(f"{'name':<{width}}  dof  description")
        for r in rows:
            print(f"{r['name']:<{width}}  {r['dof']:>3}  {r['description']}")
    return 0


def _cmd_inspect(args) -> int:
    from mfid.io import format_summary, read_dataset, summarize

    summary = summarize(read_dataset(args.dataset))
    return _emit(args, summary, format_summary)


def _cmd_collect(args) -> int:
    from mfid.collect import collect, format_collect_summary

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
    path = ds.write(args.out)
    summary["out"] = str(path)
    return _emit(args, summary, format_collect_summary)


def _decimate_arg(text: str):
    if text == "auto":
        return text
    try:
        r = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected 'auto' or an integer >= 1, got {text!r}") from None
    if r < 1:
        raise argparse.ArgumentTypeError(f"expected 'auto' or an integer >= 1, got {text!r}")
    return r


def _add_preprocessing_arguments(p) -> None:
    """--qdd-cutoff, --dt and --decimate: how a log becomes (q, qd, qdd, tau) (identify and validate)."""
    p.add_argument("--qdd-cutoff", type=float, default=10.0, metavar="HZ",
                   help="logs without qdd: zero-phase Butterworth cutoff before differentiating qd [Hz]")
    p.add_argument("--dt", type=float, default=None, help="sample time for logs without t [s]")
    p.add_argument("--decimate", type=_decimate_arg, default=None, metavar="auto|R",
                   help="parallel filtering: q, qd, tau through the --qdd-cutoff filter, qdd from the filtered qd, "
                        "every R-th sample kept ('auto': 2.5x the cutoff); makes the covariance honest")


def _emit(args, result: dict, formatter) -> int:
    """Print ``result`` as one JSON object (``--json``) or as ``formatter(result)``; exit status 0."""
    if args.json:
        _print_json(result)
    else:
        print(formatter(result))
    return 0


def _cmd_identify(args) -> int:
    from mfid.identify import identify
    from mfid.io import read_dataset
    from mfid.report import format_identify_summary

    ds = read_dataset(args.dataset)
    kwargs = dict(basis=args.basis, damping=not args.no_damping, stiffness=not args.no_stiffness,
                  coulomb=args.coulomb, forgetting=args.forgetting, memory=args.memory, recall=args.recall,
                  floor_every=args.floor_every, eps=args.eps, qdd_cutoff_hz=args.qdd_cutoff, dt=args.dt,
                  decimate=args.decimate)
    if args.method not in ("rls", "batch", "batch-free-c"):
        kwargs = dict(robot=args.robot, friction=args.friction, prior_weight=args.prior_weight,
                      qdd_cutoff_hz=args.qdd_cutoff, dt=args.dt, decimate=args.decimate)
    model = identify(ds, args.method, **kwargs)
    path = model.save(args.out)
    summary = dict(model.info, out=str(path), kind=model.kind)
    return _emit(args, summary, format_identify_summary)


def _cmd_validate(args) -> int:
    from mfid.io import read_dataset
    from mfid.models import load_model
    from mfid.robots import load_robot
    from mfid.validation import format_validation, validate

    model = load_model(args.model)
    ds = read_dataset(args.dataset)
    robot = load_robot(args.robot) if args.robot else None
    result = validate(model, ds, robot, qdd_cutoff_hz=args.qdd_cutoff, dt=args.dt, decimate=args.decimate)
    return _emit(args, result, format_validation)


def _cmd_export(args) -> int:
    from mfid.export import export_model
    from mfid.models import load_model

    path = export_model(load_model(args.model), args.out, args.format)
    if args.json:
        _print_json({"out": str(path), "format": args.format})
    else:
        print(f"wrote {path}")
        if args.format == "urdf":
            print(f"wrote {path}.friction.json (offsets, armature, Coulomb width, gravity: URDF has no place for them)")
    return 0


def _cmd_demo(args) -> int:
    from mfid.demo import run_demo

    summary = run_demo(out_dir=args.out_dir, seed=args.seed, duration=args.duration)
    if args.json:
        _print_json(summary)
    else:
        print(summary["text"])
    return 0


# ---------------------------------------------------------------------- parser
def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mfid", description="Identify the dynamics of rigid robot arms (Pinocchio ground truth)."
    )
    parser.add_argument("--version", action="version", version=f"mfid {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    p = sub.add_parser("robots", help="list the built-in robots with their DoF")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_cmd_robots)

    p = sub.add_parser("inspect", help="summarize a dataset (joints, samples, rate, ranges)")
    p.add_argument("dataset", metavar="DATASET", help="CSV (.csv, .csv.gz) or Parquet file")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_cmd_inspect)

    p = sub.add_parser("collect", help="simulate a robot under a controller and log a dataset")
    p.add_argument("--robot", default="planar2", help="robot name (see `mfid robots`) or URDF path")
    p.add_argument("--controller", default="excite", choices=["excite", "pid", "pid-jac", "mfctc", "ctc", "adaptive"],
                   help="excite: Fourier excitation tracked by a joint PID; pid (identity Jacobian), pid-jac "
                        "(estimated Jacobian), mfctc (model-free CTC), ctc (analytic CTC, ground truth), "
                        "adaptive (Slotine-Li): closed-loop runs of --scenario")
    p.add_argument("--scenario", default=None,
                   help="closed-loop scenario: paper-a, paper-b, paper-c, ur5-task, panda-task "
                        "(default per robot: planar2 paper-b, ur5 ur5-task, panda panda-task)")
    p.add_argument("--duration", type=float, default=10.0, help="seconds to simulate [s]")
    p.add_argument("--dt", type=float, default=1e-3, help="integration and logging step [s]")
    p.add_argument("--noise-q", type=float, default=0.0, help="std of position noise [rad]")
    p.add_argument("--noise-qd", type=float, default=0.0, help="std of velocity noise [rad/s]")
    p.add_argument("--noise-tau", type=float, default=0.0, help="std of torque noise [N m]")
    p.add_argument("--noise-x", type=float, default=0.0, help="std of end-effector position noise [m]")
    p.add_argument("--optimize", action="store_true",
                   help="excite: optimise the Fourier coefficients for the condition number of the base "
                        "regressor (SLSQP, 2 starts; about a minute for planar2, a few for 6-7 DoF)")
    p.add_argument("--seed", type=int, default=0, help="random seed")
    p.add_argument("--out", required=True, help="output file (.csv, .csv.gz or .parquet)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_cmd_collect)

    p = sub.add_parser("identify", help="identify a model from a dataset and write it as JSON")
    p.add_argument("dataset", metavar="DATASET", help="CSV (.csv, .csv.gz) or Parquet file")
    p.add_argument("--method", default="rls", choices=["rls", "batch", "batch-free-c", "ols", "wls", "physical"],
                   help="rls | batch (constrained LS) | batch-free-c (kinematics-free); ols | wls | physical "
                        "(need --robot)")
    p.add_argument("--basis", default="linear", help="kinematics-free basis: linear | poly:D | trig:D")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--forgetting", type=float, default=None, metavar="LAM", help="RLS forgetting factor in (0, 1]")
    g.add_argument("--memory", type=float, default=None, metavar="SECONDS", help="RLS memory dt / (1 - lam) [s]")
    p.add_argument("--recall", type=float, default=None, metavar="THRESHOLD",
                   help="adaptive recall: update only when e^T S^-1 e exceeds THRESHOLD [N^2 m^2]")
    p.add_argument("--floor-every", type=int, default=None, metavar="K",
                   help="RLS with forgetting: apply the covariance floor every K updates (ForgettingRLS, an O(p^3) "
                        "solve per K samples) instead of on every step once reached (default)")
    p.add_argument("--coulomb", action="store_true", help="add smoothed Coulomb friction per joint")
    p.add_argument("--no-damping", action="store_true", help="leave out the constant damping matrix D")
    p.add_argument("--no-stiffness", action="store_true", help="leave out the constant stiffness matrix K")
    p.add_argument("--eps", type=float, default=1e-6, help="batch: M(q) >= eps I at constraint states [kg m^2]")
    p.add_argument("--robot", default=None, help="physical methods: robot name or URDF path")
    p.add_argument("--friction", default="viscous,coulomb,offset",
                   help="physical methods: friction columns (comma list of viscous, coulomb, offset, armature)")
    p.add_argument("--prior-weight", type=float, default=None, help="physical: weight of the log-det prior "
                   "toward the URDF inertials")
    _add_preprocessing_arguments(p)
    p.add_argument("--out", required=True, help="model file to write (.json)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_cmd_identify)

    p = sub.add_parser("validate", help="score a model on a dataset (and against a URDF's ground truth)")
    p.add_argument("model", metavar="MODEL", help="model file written by `mfid identify` (.json)")
    p.add_argument("dataset", metavar="DATASET", help="held-out dataset (.csv, .csv.gz, .parquet)")
    p.add_argument("--robot", default=None, help="robot name or URDF path: compare M, C, G with Pinocchio")
    _add_preprocessing_arguments(p)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_cmd_validate)

    p = sub.add_parser("export", help="write a model as JSON, or a physical model as URDF for model-based control")
    p.add_argument("model", metavar="MODEL", help="model file written by `mfid identify` (.json)")
    p.add_argument("--format", default="json", choices=["json", "urdf"], help="json (any model) or urdf (physical)")
    p.add_argument("--out", required=True, help="file to write")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_cmd_export)

    p = sub.add_parser("demo", help="run the pipeline on the built-in planar2 arm and print a summary")
    p.add_argument("--out-dir", default="mfid-demo", help="folder for the dataset, models and figures")
    p.add_argument("--duration", type=float, default=30.0, help="seconds of data to collect [s]")
    p.add_argument("--seed", type=int, default=0, help="random seed")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_cmd_demo)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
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
