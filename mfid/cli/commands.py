"""The small ``mfid`` subcommands: robots, inspect, split, collect, export and demo (arguments and command
each; the work is done by the library)."""

from __future__ import annotations

import sys

from mfid.cli.options import json_flag, plot_arg, quiet_flag, add_split_arguments
from mfid.cli.output import emit, print_json, progress_for
from mfid.cli.streamed import add_sweep_arguments, cmd_collect_sweep, refuse_sweep_options
from mfid.errors import DatasetError

__all__ = ["cmd_robots", "cmd_inspect", "cmd_split", "cmd_collect", "cmd_export", "cmd_demo", "args_robots",
           "args_inspect", "args_split", "args_collect", "args_export", "args_demo"]


def cmd_robots(args) -> int:
    """``mfid robots``: the catalogue robots (name, dof, end effector, description).

    ``args``: the parsed command line (argparse.Namespace from :func:`mfid.cli.build_parser`); returns 0."""
    from mfid.robots import CATALOG, load_robot
    from mfid.text import format_robots

    rows = []
    for name, spec in CATALOG.items():
        robot = load_robot(name)
        rows.append({"name": name, "dof": robot.n, "end_effector": robot.end_effector_frame,
                     "description": spec.description})
    return emit(args, {"robots": rows}, lambda r: format_robots(r["robots"]))


def cmd_inspect(args) -> int:
    """``mfid inspect``: a dataset's summary and unit warnings, figures with --plot.

    ``args``: the parsed command line (argparse.Namespace from :func:`mfid.cli.build_parser`); returns 0; raises
    DatasetError for an unreadable or malformed file."""
    from mfid.io import read_dataset, summarize
    from mfid.io.units_check import check_units
    from mfid.text import format_summary

    ds = read_dataset(args.dataset)
    summary = summarize(ds)
    summary["unit_warnings"] = [str(w) for w in check_units(ds)]  # identify and validate refuse these
    for finding in summary["unit_warnings"]:
        print(f"mfid: warning: units: {finding} (identify and validate refuse this log)", file=sys.stderr)
    if args.plot:
        from mfid.plots import dataset_figures

        summary["figures"] = [str(p) for p in dataset_figures(args.plot, ds)]
    return emit(args, summary, format_summary)


def cmd_split(args) -> int:
    """``mfid split``: write the training and test parts of a dataset (split in each run).

    ``args``: the parsed command line (argparse.Namespace from :func:`mfid.cli.build_parser`); returns 0; raises
    DatasetError for an unsupported --out-train / --out-test suffix or a bad split."""
    from mfid.io import SUFFIXES, read_dataset
    from mfid.split import split_dataset

    for flag, out in (("--out-train", args.out_train), ("--out-test", args.out_test)):
        if not out.lower().endswith(SUFFIXES):
            raise DatasetError(f"{flag} {out}: unsupported file suffix; expected one of {', '.join(SUFFIXES)}")
    ds = read_dataset(args.dataset)
    train, test = split_dataset(ds, args.train_fraction, args.time_window)
    result = {"train": str(train.write(args.out_train)), "test": str(test.write(args.out_test)),
              "train_samples": train.N, "test_samples": test.N, "runs": len(ds.segments())}
    return emit(args, result, lambda r: (f"wrote {r['train']} ({r['train_samples']} samples) and {r['test']} "
                                          f"({r['test_samples']} samples), split in each of {r['runs']} run(s)"))


def cmd_collect(args) -> int:
    """``mfid collect``: simulate a robot under a controller and write the log (figures with --plot).

    ``args``: the parsed command line (argparse.Namespace from :func:`mfid.cli.build_parser`); returns 0; raises
    MfidError for an unknown robot, controller or scenario, or a duration under 10 steps."""
    from mfid.simulation import collect
    from mfid.text import format_collect_summary

    if args.seeds is not None:
        return cmd_collect_sweep(args)
    refuse_sweep_options(args)
    with progress_for(args).stage(f"simulate {args.robot} under {args.controller}"):
        ds, summary = collect(
            robot=args.robot, controller=args.controller, duration=args.duration, dt=args.dt, noise_q=args.noise_q,
            noise_qd=args.noise_qd, noise_tau=args.noise_tau, noise_x=args.noise_x, scenario=args.scenario,
            seed=args.seed, **({"optimize": True} if args.optimize else {}))
    summary.out = str(ds.write(args.out))
    if args.plot:
        from mfid.plots import tracking_figure

        paths = tracking_figure(args.plot, ds)
        if args.json:
            print_json(dict(summary.to_dict(), figures=[str(p) for p in paths]))
            return 0
        print(format_collect_summary(summary) + "\n" + "\n".join(f"  wrote {p}" for p in paths))
        return 0
    return emit(args, summary, format_collect_summary)


def cmd_export(args) -> int:
    """``mfid export``: write a model file in another format (plus the URDF's friction sidecar).

    ``args``: the parsed command line (argparse.Namespace from :func:`mfid.cli.build_parser`); returns 0; raises
    ModelError when the model fails the export checks without --force."""
    from mfid.export import export_model, friction_sidecar_path
    from mfid.models import load_model
    from mfid.text import format_export

    path = export_model(load_model(args.model), args.out, args.format, force=args.force)
    sidecar = friction_sidecar_path(path) if args.format == "urdf" else None
    files = [str(path)] + ([str(sidecar)] if sidecar else [])
    result = {"out": str(path), "format": args.format, "files": files, "sidecar": sidecar and str(sidecar)}
    return emit(args, result, format_export)


def cmd_demo(args) -> int:
    """``mfid demo``: collect, identify and validate in one folder (:func:`mfid.demo.run_demo`).

    ``args``: the parsed command line (argparse.Namespace from :func:`mfid.cli.build_parser`); returns 0."""
    from mfid.demo import run_demo

    summary = run_demo(out_dir=args.out_dir, seed=args.seed, duration=args.duration)
    return emit(args, summary, lambda s: s["text"])


def args_robots(p) -> None:
    """The arguments of ``mfid robots`` added to ``p``, its argparse parser."""
    json_flag(p)


def args_inspect(p) -> None:
    """The arguments of ``mfid inspect`` added to ``p``, its argparse parser."""
    p.add_argument("dataset", metavar="DATASET", help="CSV (.csv, .csv.gz) or Parquet file")
    plot_arg(p, "signals.png: q, qd, qdd, tau over time; ranges.png: min..max per joint")
    json_flag(p)


def args_split(p) -> None:
    """The arguments of ``mfid split`` added to ``p``, its argparse parser."""
    p.add_argument("dataset", metavar="DATASET", help="CSV (.csv, .csv.gz) or Parquet file")
    add_split_arguments(p, required=True)
    p.add_argument("--out-train", required=True, metavar="FILE", help="training part (.csv, .csv.gz, .parquet)")
    p.add_argument("--out-test", required=True, metavar="FILE", help="the complementary test part")
    json_flag(p)


def args_collect(p) -> None:
    """The arguments of ``mfid collect`` added to ``p``, its argparse parser (controllers and scenarios read
    from their registries)."""
    from mfid.control.scenarios import scenario_names
    from mfid.simulation import CONTROLLERS, DEFAULT_SCENARIO

    defaults = ", ".join(f"{r} {s}" for r, s in DEFAULT_SCENARIO.items())
    p.add_argument("--robot", default="planar2", help="robot name (see `mfid robots`) or URDF path")
    p.add_argument("--controller", default="excite", choices=CONTROLLERS,
                   help="excite: Fourier excitation tracked by a joint PID; pid (identity Jacobian), pid-jac "
                        "(estimated Jacobian), mfctc (model-free CTC), ctc (analytic CTC, ground truth), "
                        "adaptive (Slotine-Li): closed-loop runs of --scenario")
    p.add_argument("--scenario", default=None,
                   help=f"closed-loop scenario: {', '.join(scenario_names())}, or excite-task (any robot: the "
                        "end-effector path of a band-limited joint multi-sine inside the limits, the identification "
                        f"experiment for MF-CTC) (default per robot: {defaults})")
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
    add_sweep_arguments(p)
    p.add_argument("--out", required=True, help="output file (.csv, .csv.gz or .parquet); with --seeds a folder or "
                   "a file name with {seed}")
    plot_arg(p, "tracking.png: x vs x_des, or q vs q_des")
    quiet_flag(p)
    json_flag(p)


def args_export(p) -> None:
    """The arguments of ``mfid export`` added to ``p``, its argparse parser (formats from mfid.export.FORMATS)."""
    from mfid.export import FORMATS

    p.add_argument("model", metavar="MODEL", help="model file written by `mfid identify` (.json)")
    p.add_argument("--format", default="json", choices=list(FORMATS),
                   help="; ".join(f"{name}: {text}" for name, text in FORMATS.items()) + " (default: json)")
    p.add_argument("--out", required=True, help="file to write")
    p.add_argument("--force", action="store_true",
                   help="export even a model that fails the export checks (non-finite or implausible parameters)")
    json_flag(p)


def args_demo(p) -> None:
    """The arguments of ``mfid demo`` added to ``p``, its argparse parser."""
    p.add_argument("--out-dir", default="mfid-demo", help="folder for the dataset, models and figures")
    p.add_argument("--duration", type=float, default=30.0, help="seconds of data to collect [s]")
    p.add_argument("--seed", type=int, default=0, help="random seed")
    json_flag(p)
