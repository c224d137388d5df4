"""The `mfid` command line: argument parsing and printing only.

Exit status: 0 on success, 2 on bad input (one line on stderr naming the problem), 1 on an
internal failure.  Subcommands that report numbers take `--json` and then print one standard JSON object
(non-finite numbers as null) and nothing else on stdout: what native libraries print is captured and
reported as ``mfid: warning:`` lines on stderr.
Layout: ``options`` (parser, argument types, shared flags), ``output`` (JSON/text, warnings, model files),
``fit`` (identify, validate), ``commands`` (the other subcommands), ``import_log`` (import); this module holds
the command table and the entry point.
"""

from __future__ import annotations

import argparse
import gc
import os
import sys
import traceback

from mfid._version import __version__
from mfid.cli import commands, fit, import_log
from mfid.cli.fit import KINEMATICS_FREE_OPTIONS, PHYSICAL_OPTIONS
from mfid.cli.options import HelpFormatter, Parser
from mfid.cli.output import one_line_warnings
from mfid.errors import MfidError

__all__ = ["main", "build_parser", "COMMANDS", "KINEMATICS_FREE_OPTIONS", "PHYSICAL_OPTIONS"]

#: subcommand -> (help, arguments, handler[, long description shown verbatim]); each subcommand's arguments (and the registries they read)
#: are built only when that subcommand runs, so that `mfid inspect` does not import the solvers
COMMANDS = {
    "robots": ("list the built-in robots with their DoF", commands.args_robots, commands.cmd_robots),
    "inspect": ("summarize a dataset (joints, samples, rate, ranges)", commands.args_inspect, commands.cmd_inspect),
    "import": (import_log.HELP, import_log.add_import_arguments, import_log.cmd_import, import_log.DESCRIPTION),
    "split": ("split a dataset by time into a training and a test file (per run)", commands.args_split, commands.cmd_split),
    "collect": ("simulate a robot under a controller and log a dataset", commands.args_collect, commands.cmd_collect),
    "identify": ("identify a model from a dataset and write it as JSON", fit.args_identify, fit.cmd_identify),
    "validate": ("score a model on a dataset (and against a URDF's ground truth)", fit.args_validate, fit.cmd_validate),
    "export": ("write a model as JSON, or a physical model as URDF for model-based control", commands.args_export,
               commands.cmd_export),
    "demo": ("run the pipeline on the built-in planar2 arm and print a summary", commands.args_demo, commands.cmd_demo),
}


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The argument parser; with ``command``, only that subcommand's arguments are built (all without)."""
    parser = Parser(prog="mfid", description="Identify the dynamics of rigid robot arms (Pinocchio ground truth).",
                     formatter_class=HelpFormatter)
    parser.add_argument("--version", action="version", version=f"mfid {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name, (text, arguments, handler, *long) in COMMANDS.items():
        p = sub.add_parser(name, help=text, description=long[0] if long else text, formatter_class=HelpFormatter)
        if command is None or command == name:
            arguments(p)
        p.set_defaults(func=handler, _parser=p)
    return parser


def _run(args) -> int:
    """Run the subcommand with native output captured (:mod:`mfid._native`): a solver's or urdfdom's own
    prints never reach stdout (``--json`` prints only the JSON) and come out as ``mfid: warning:`` lines, as
    do library warnings (:func:`mfid.cli.output.one_line_warnings`, for every subcommand)."""
    from mfid._native import native_lines, quiet_native_output

    native: list[str] = []
    try:
        with one_line_warnings(), quiet_native_output() as native:
            return int(args.func(args) or 0)
    finally:
        for line in native_lines(native):
            print(f"mfid: warning: native library output: {line}", file=sys.stderr)


def main(argv=None) -> int:
    """Run ``mfid`` on ``argv`` (the arguments after the program name; None: ``sys.argv[1:]``). Returns the
    exit status: 0 done, 2 a user error (MfidError, one line on stderr; argparse usage errors exit 2 too),
    130 interrupted, 1 an internal error (traceback with MFID_DEBUG=1).

    Called as the program (``argv`` None: the ``mfid`` script, ``python -m mfid``), the objects that exist once
    the command's modules are imported, and those left at the end, are frozen out of the garbage collector
    (``gc.freeze``): modules, numba's and Pinocchio's types are never garbage, and the collections that
    would scan them again (the last one at exit among them) are a large part of a short command's run time
    (validation/bench_cli.py)."""
    from mfid.io.files import install_signal_cleanup

    program = argv is None
    install_signal_cleanup()  # SIGTERM runs the finally blocks: no temporary file left behind
    argv = sys.argv[1:] if argv is None else list(argv)
    command = next((a for a in argv if not a.startswith("-")), "")
    args = build_parser(command).parse_args(argv)
    if program:
        gc.freeze()
    try:
        return _exit_status(args)
    finally:
        if program:
            gc.freeze()


def _exit_status(args) -> int:
    """The exit status of the parsed command line ``args`` (:func:`main`): errors become one line on stderr."""
    try:
        return _run(args)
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
