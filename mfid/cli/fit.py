"""``mfid identify`` and ``mfid validate``: their arguments, the option checks (options that do not apply
to the method are one-line errors) and the commands, thin layers over :func:`mfid.identification.identify`
and :func:`mfid.evaluation.evaluate`."""

from __future__ import annotations

import sys

from mfid.cli.options import (StoreGiven, add_preprocessing_arguments, add_split_arguments, auto_or_count,
                              json_flag, mass_bounds_arg, plot_arg, prior_weight_arg, quiet_flag, range_arg,
                              was_given)
from mfid.cli.output import emit, one_line_warnings, print_json, progress_for, save_model
from mfid.cli.streamed import add_stream_arguments, cmd_identify_streamed, cmd_validate_streamed, is_streamed
from mfid.errors import DatasetError

__all__ = ["KINEMATICS_FREE_OPTIONS", "PHYSICAL_OPTIONS", "check_identify_options", "method_options",
           "payload_options", "read_for_fit", "cmd_identify",
           "cmd_validate", "args_identify", "args_validate"]

#: identify options that only kinematics-free methods take (argument dest -> the option as typed)
KINEMATICS_FREE_OPTIONS = {"basis": "--basis", "forgetting": "--forgetting", "memory": "--memory",
                           "recall": "--recall", "floor_every": "--floor-every", "eps": "--eps",
                           "coulomb": "--coulomb", "no_damping": "--no-damping", "no_stiffness": "--no-stiffness"}
#: identify options that only methods with the robot's kinematics take
PHYSICAL_OPTIONS = {"robot": "--robot", "friction": "--friction", "prior_weight": "--prior-weight",
                    "mass_ratio": "--mass-ratio", "com_bounds": "--com-bounds", "transmission": "--transmission",
                    "fixed_gain": "--fixed-gain", "nominal_gains": "--nominal-gains", "mass_bounds": "--mass-bounds",
                    "prior_tolerance": "--prior-tolerance", "frame": "--frame", "base_model": "--base-model",
                    "accept_run_disagreement": "--accept-run-disagreement", "filtering": "--filtering"}
#: options of one method only (dest -> methods)
_ONLY_FOR = {"forgetting": ("rls",), "memory": ("rls",), "recall": ("rls",), "floor_every": ("rls",),
             "eps": ("batch", "batch-free-c"), "prior_weight": ("physical",), "mass_ratio": ("physical",),
             "com_bounds": ("physical",), "prior_tolerance": ("physical",), "filtering": ("ols", "wls", "physical"), "mass_bounds": ("physical", "payload"),
             "frame": ("payload",), "base_model": ("payload",), "friction": ("ols", "wls", "physical", "iv", "didim"),
             **{d: ("ols", "wls", "physical") for d in ("transmission", "fixed_gain", "nominal_gains")}}


def check_identify_options(args, parser) -> None:
    """Options that do not apply to the method are errors (one line, exit 2); fills the defaults.

    ``args``: the parsed command line (argparse.Namespace from :func:`mfid.cli.build_parser`), changed in place
    (method, basis, eps, prior_weight, com_bounds defaults); ``parser``: the subcommand's parser, whose
    ``error`` exits with status 2."""
    from mfid.identification import METHODS

    if args.method is None:
        args.method = "payload" if args.frame is not None else "physical" if args.robot is not None else "rls"
    given = lambda dest: was_given(args, dest)  # noqa: E731
    physical = METHODS[args.method].needs_robot
    wrong = KINEMATICS_FREE_OPTIONS if physical else PHYSICAL_OPTIONS
    for dest, flag in wrong.items():
        if given(dest):
            kind = "methods with the robot's kinematics" if physical else "kinematics-free methods"
            other = ("a kinematics-free method (rls, batch, batch-free-c)" if physical
                     else "ols, wls, physical, iv, didim or payload")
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


def read_for_fit(args, progress, what: str):
    """Read the dataset, check --qdd-cutoff against it, and cut the --train-fraction / --time-window part
    (``what``: "train" or "test"); returns (dataset, split record or None).

    ``args``: the parsed command line (argparse.Namespace from :func:`mfid.cli.build_parser`); ``progress``: the stderr
    progress display (:func:`mfid.cli.output.progress_for`). Raises DatasetError for an unreadable dataset,
    a bad split, or --qdd-cutoff on a log that has qdd."""
    from mfid.io import read_dataset
    from mfid.split import split_dataset, split_description

    with progress.stage(f"read {args.dataset}"):
        ds = read_dataset(args.dataset, derive=args.derive)
    closed_loop = getattr(args, "method", None) in ("iv", "didim")  # these re-derive qdd: the cutoff applies
    if was_given(args, "qdd_cutoff") and ds.has("qdd") and args.decimate is None and args.derive is None \
            and not closed_loop:
        raise DatasetError(f"--qdd-cutoff: {args.dataset} has qdd columns, which are used as they are; leave "
                           "--qdd-cutoff out, or add --decimate to filter q, qd, tau and re-derive qdd")
    split = None
    if args.train_fraction is not None or args.time_window is not None:
        train, test = split_dataset(ds, args.train_fraction, args.time_window)
        ds = train if what == "train" else test
        split = split_description(args.train_fraction, args.time_window)
    return ds, split


def method_options(args) -> dict:
    """The keyword options of :func:`mfid.identify` for ``args.method`` (``args``: the parsed command line, options
    checked already); the
    transmission keywords only with --transmission, accept_run_disagreement only when given (a streamed fit
    refuses every keyword it does not take)."""
    from mfid.identification import CLOSED_LOOP_METHODS, METHODS

    if args.method == "payload":
        return payload_options(args)
    if METHODS[args.method].needs_robot:
        kwargs = dict(robot=args.robot, friction=args.friction)
        if args.method not in CLOSED_LOOP_METHODS:
            if args.transmission is not None:
                kwargs.update(transmission=args.transmission,
                              fixed_gain=1 if args.fixed_gain is None else args.fixed_gain,
                              estimate_gains=False if args.nominal_gains else "auto")
            if args.accept_run_disagreement:
                kwargs["accept_run_disagreement"] = True
            if args.filtering is not None:
                kwargs["filtering"] = args.filtering
        if args.method == "physical":
            pairs = args.mass_bounds
            kwargs.update(prior_weight=args.prior_weight, mass_ratio=args.mass_ratio,
                          com_bounds=None if args.com_bounds == "none" else args.com_bounds)
            if pairs is not None:
                kwargs["mass_bounds"] = pairs[0] if len(pairs) == 1 else pairs
            if args.prior_tolerance is not None:
                kwargs["prior_tolerance"] = args.prior_tolerance
        return kwargs
    return dict(basis=args.basis, damping=not args.no_damping, stiffness=not args.no_stiffness,
                coulomb=args.coulomb, forgetting=args.forgetting, memory=args.memory, recall=args.recall,
                floor_every=args.floor_every, eps=args.eps)


def cmd_identify(args) -> int:
    """``mfid identify``: fit a model on the (training part of the) dataset and write the model file.
    ``args``: the parsed command line (argparse.Namespace from :func:`mfid.cli.build_parser`); returns 0; raises
    DatasetError / ModelError / RobotError / SolverError from the fit, and exits 2 for options that do not
    apply to the method."""
    from mfid.identification import METHODS, FitInfo, identify
    from mfid.identification import CLOSED_LOOP_METHODS
    from mfid.text import format_identify_summary

    from mfid.models.base import check_model_target

    check_identify_options(args, args._parser)
    kwargs = method_options(args)
    if is_streamed(args):  # it refuses every given keyword a streamed fit does not take
        return cmd_identify_streamed(args, kwargs)
    args.dataset = args.dataset[0]
    check_model_target(args.out)  # before the fit: a model never overwrites its input or a non-model file
    progress = progress_for(args)
    ds, split = read_for_fit(args, progress, "train")
    if not ds.has("tau") and not (METHODS[args.method].needs_robot and args.transmission):
        raise DatasetError(f"{args.dataset}: no torque columns tau_1..tau_n (the log has motor currents): give "
                           "--robot and --transmission FILE with drive gains to fit currents (ols, wls, physical)")
    preprocessing = dict(qdd_cutoff_hz=args.qdd_cutoff, dt=args.dt, decimate=args.decimate)
    if args.method in CLOSED_LOOP_METHODS:  # the replay and the data pass one filter: no decimation
        if args.decimate is not None:
            args._parser.error(f"--decimate does not apply to --method {args.method} (the closed-loop replay is "
                               "processed as the data, without decimation); leave it out")
        del preprocessing["decimate"]
    stage = f"fit ({args.method}" + (", prior weight chosen on a grid" if args.prior_weight == "auto"
                                     and args.method == "physical" else "") + f", {ds.N} samples)"
    with one_line_warnings(), progress.stage(stage):
        model = identify(ds, args.method, **kwargs, **preprocessing)
    if split is not None:
        model.info["split"] = split
    if ds.meta.get("closed_loop") and args.method not in CLOSED_LOOP_METHODS:
        changes = (ds.meta.get("scenario_description") or {}).get("payload_changes") or []
        print(f"mfid: note: closed-loop log (controller {ds.meta.get('controller')}, scenario "
              f"{ds.meta.get('scenario')}): least squares is biased by measurement noise fed back through the "
              "controller; --method iv or didim removes it (validation/errors_in_variables.py)" + (f"; payload changes {changes}" if changes else ""),
              file=sys.stderr)
    path = save_model(model, args.out)
    if args.json:
        print_json(dict(model.info, out=str(path), kind=model.kind))
        return 0
    if args.method == "payload":
        from mfid.identification.payload import format_payload

        print(format_identify_summary(FitInfo.from_dict(model.info), kind=model.kind, out=path) + "\n"
              + format_payload(model.info["payload"]))
        return 0
    code = emit(args, FitInfo.from_dict(model.info), format_identify_summary, kind=model.kind, out=path)
    if "drive_gains" in model.info:
        gains = model.info["drive_gains"]
        print(f"  drive gains [N m/A]: {', '.join(f'{g:.6g}' for g in gains['values'])} (nominal "
              f"{', '.join(f'{g:.6g}' for g in gains['nominal'])}); scale: {gains['scale']}")
    return code


def payload_options(args) -> dict:
    """Keyword arguments of the payload pipeline from ``args`` (the parsed command line); --mass-bounds is one
    LO:HI pair here (open sides: 0 and inf).  Exits 2 (the parser's error) for several pairs."""
    kwargs = dict(frame=args.frame, robot=args.robot, base_model=args.base_model,
                  accept_run_disagreement=args.accept_run_disagreement)
    if args.mass_bounds is not None:
        if len(args.mass_bounds) != 1:
            args._parser.error("--mass-bounds for --method payload is one LO:HI pair (the payload's mass) [kg]")
        lo, hi = args.mass_bounds[0]
        kwargs["mass_range"] = (0.0 if lo != lo else lo, float("inf") if hi != hi else hi)
    return kwargs


def cmd_validate(args) -> int:
    """``mfid validate``: score a model file on a dataset (its held-out part with --held-out), figures with
    --plot.

    ``args``: the parsed command line (argparse.Namespace from :func:`mfid.cli.build_parser`); returns 0; raises
    DatasetError when --held-out finds no recorded split."""
    from mfid.evaluation import evaluate
    from mfid.models import load_model
    from mfid.robots import load_robot
    from mfid.text import format_validation

    if is_streamed(args):
        return cmd_validate_streamed(args)
    args.dataset = args.dataset[0]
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
    progress = progress_for(args)
    ds, _ = read_for_fit(args, progress, "test")
    robot = load_robot(args.robot) if args.robot else None
    with one_line_warnings(), progress.stage(f"score on {ds.N} samples"):
        result = evaluate(model, ds, robot, qdd_cutoff_hz=args.qdd_cutoff, dt=args.dt, decimate=args.decimate,
                          keep_series=bool(args.plot))
    figures = []
    if args.plot:
        from mfid.plots import validation_figures

        with one_line_warnings(), progress.stage(f"plots in {args.plot}"):
            figures = [str(p) for p in validation_figures(args.plot, result, model)]
    if args.json:
        print_json(dict(result.to_dict(), **({"figures": figures} if figures else {})))
        return 0
    print(format_validation(result) + "".join(f"\n  wrote {p}" for p in figures))
    return 0


def args_identify(p) -> None:
    """The arguments of ``mfid identify`` added to ``p``, its argparse parser (methods and friction terms read
    from their registries)."""
    from mfid.estimators.prior_weight import DEFAULT_PRIOR_TOLERANCE
    from mfid.identification import METHODS
    from mfid.regressors.friction import DEFAULT_FRICTION_SPEC, FRICTION_TERMS

    p.add_argument("dataset", metavar="DATASET", nargs="+",
                   help="CSV (.csv, .csv.gz) or Parquet file; several files, glob patterns or directories are "
                        "streamed, each file a run (ols, wls, physical, batch, batch-free-c)")
    p.add_argument("--method", default=None, choices=list(METHODS),
                   help="; ".join(f"{m.name}: {m.description}" + ((" (needs --robot or --base-model)"
                                                                     if m.name == "payload" else " (needs --robot)")
                                                                    if m.needs_robot else "")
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
    p.add_argument("--floor-every", type=auto_or_count, default=None, metavar="K|auto",
                   help="rls only, with forgetting: apply the information floor every K updates (an O(p^3) solve "
                        "per K samples; 'auto': K from the parameter count) (default: whenever trace(P) would pass "
                        "its bound)")
    p.add_argument("--coulomb", action="store_true", help=kf + "add smoothed Coulomb friction per joint")
    p.add_argument("--no-damping", action="store_true", help=kf + "leave out the constant damping matrix D")
    p.add_argument("--no-stiffness", action="store_true", help=kf + "leave out the constant stiffness matrix K")
    p.add_argument("--eps", type=float, default=None,
                   help="batch, batch-free-c only: M(q) >= eps I at constraint states [kg m^2] (default: 1e-06)")
    p.add_argument("--robot", default=None,
                   help="ols, wls, physical, iv, didim, payload: robot name or URDF path (default: none; with it "
                        "--method defaults to physical)")
    p.add_argument("--friction", default=DEFAULT_FRICTION_SPEC, action=StoreGiven,
                   help=f"ols, wls, physical, iv, didim: friction columns (comma list of {', '.join(FRICTION_TERMS)}, or none)")
    p.add_argument("--prior-weight", type=prior_weight_arg, default=None, metavar="auto|W",
                   help="physical only: weight of the log-det prior toward the URDF inertials; 'auto' chooses it "
                        "from held-out data (the largest weight whose held-out error is within the tolerance of "
                        "the best); 0: no prior (default: auto)")
    p.add_argument("--mass-ratio", type=range_arg, default=None, metavar="LO:HI",
                   help="physical only: each link's mass within LO..HI times its URDF mass, e.g. 0.33:3 "
                        "(default: none)")
    p.add_argument("--com-bounds", default=None, choices=["box", "ellipsoid", "none"],
                   help="physical only: each centre of mass inside its link's URDF-geometry box or ellipsoid "
                        "(default: box)")
    p.add_argument("--transmission", default=None, metavar="FILE|urdf",
                   help="ols, wls, physical: motors behind the joints (JSON: gear_ratios + coupling or "
                        "motor_from_joint, drive_gains, rotor_inertia, ...; or a URDF / 'urdf' for its <transmission> "
                        "elements): friction and armature on the motor side; a log with current_1..current_n "
                        "columns and no tau is fitted through the drive gains, estimated (default: none)")
    p.add_argument("--fixed-gain", type=int, default=None, metavar="K",
                   help="ols, wls, physical, currents: motor K's drive gain stays nominal and sets the torque scale; "
                        "the others are estimated (default: 1)")
    p.add_argument("--nominal-gains", action="store_true",
                   help="ols, wls, physical, currents: take the transmission's drive gains as known (no estimate)")
    p.add_argument("--mass-bounds", type=mass_bounds_arg, default=None, metavar="LO:HI[,LO:HI...]",
                   help="physical: each link's mass within LO..HI kg (one pair for every link, or one per link; an "
                        "empty side is open, e.g. 0.1:); payload: the payload's mass range (default: none)")
    p.add_argument("--prior-tolerance", type=float, default=None, metavar="TOL",
                   help="physical only, --prior-weight auto: the chosen weight is the largest whose held-out error "
                        f"is within (1 + TOL) of the best (default: {DEFAULT_PRIOR_TOLERANCE:g})")
    p.add_argument("--frame", default=None, metavar="NAME",
                   help="payload only: the frame or link the payload is fixed to (with it --method defaults to "
                        "payload)")
    p.add_argument("--base-model", default=None, metavar="M.json",
                   help="payload only: the known robot as a model from `mfid identify --method physical` "
                        "(default: the URDF of --robot)")
    p.add_argument("--filtering", choices=("auto", "states", "regressor"), default=None,
                   help="ols, wls, physical: 'states' filters q, qd, tau and builds the regressor from "
                        "them; 'auto' (default) is 'regressor' for mfid logs of mfctc or pid-jac; 'regressor' builds each sample's (hold interval's) equation from the raw samples and "
                        "filters regressor and torque together, exact for any torque (closed-loop logs with torque "
                        "chatter, e.g. MF-CTC with an estimated Jacobian); decimated ('auto') unless --decimate")
    p.add_argument("--accept-run-disagreement", action="store_true",
                   help="ols, wls, physical, payload: fit one model to a multi-run log whose runs disagree (a "
                        "payload or tool change) instead of refusing it; a warning names the runs")
    add_split_arguments(p, role=", the rest left for validate")
    add_preprocessing_arguments(p)
    add_stream_arguments(p)
    p.add_argument("--out", required=True, help="model file to write (.json)")
    quiet_flag(p)
    json_flag(p)


def args_validate(p) -> None:
    """The arguments of ``mfid validate`` added to ``p``, its argparse parser."""
    p.add_argument("model", metavar="MODEL", help="model file written by `mfid identify` (.json)")
    p.add_argument("dataset", metavar="DATASET", nargs="+",
                   help="held-out dataset (.csv, .csv.gz, .parquet); several files, glob patterns or directories "
                        "are streamed (torque RMSE and NRMSE over all of them)")
    p.add_argument("--robot", default=None, help="robot name or URDF path: compare M, C, G with Pinocchio")
    g = add_split_arguments(p, role="; validate scores the complementary part (the same split as identify's)")
    g.add_argument("--held-out", action="store_true",
                   help="score the part the model was not trained on (the split recorded by identify)")
    add_preprocessing_arguments(p)
    plot_arg(p, "torque.png, residuals.png, mass_matrix_eigenvalues.png, plausibility.png for physical models")
    add_stream_arguments(p)
    quiet_flag(p)
    json_flag(p)
