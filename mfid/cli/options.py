"""Argument parsing pieces shared by the ``mfid`` subcommands: the parser class (one-line errors, exit 2),
the help formatter, argparse types ("auto" or a value, LO:HI ranges, fractions, time windows) and the
flags several subcommands take (--json, --quiet, --plot, the split and preprocessing options)."""

from __future__ import annotations

import argparse

from mfid.errors import DatasetError

__all__ = ["Parser", "HelpFormatter", "StoreGiven", "was_given", "auto_or", "auto_or_count", "prior_weight_arg",
           "mass_bounds_arg", "range_arg", "time_window_arg", "fraction_arg", "add_split_arguments", "json_flag", "quiet_flag",
           "plot_arg", "add_preprocessing_arguments"]


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors: ``mfid COMMAND: error: MESSAGE (see --help)`` on stderr, exit 2.

    Constructor parameters: those of argparse.ArgumentParser, unchanged."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {' '.join(message.split())} (see {self.prog} --help)\n")


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Descriptions kept as written; every option's help ends with its default (flags: off).

    Constructor parameters: those of argparse.RawDescriptionHelpFormatter, unchanged (argparse passes them)."""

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


class StoreGiven(argparse._StoreAction):
    """Store action that also records, in ``namespace._given``, that the user typed the option (for options whose
    default must stay visible as the registry's value, e.g. --friction).

    Constructor parameters: those of argparse's store action, unchanged (``p.add_argument(..., action=StoreGiven)``
    passes them); the options it tracks are listed in ``TRACKED``."""

    def __call__(self, parser, namespace, values, option_string=None):
        super().__call__(parser, namespace, values, option_string)
        namespace._given = set(getattr(namespace, "_given", ())) | {self.dest}


def was_given(args, dest: str) -> bool:
    """True when the user gave option ``dest`` (a None / False sentinel default, or recorded by StoreGiven).

    ``args``: the parsed command line (argparse.Namespace); ``dest``: the option's destination name, e.g.
    ``"qdd_cutoff"`` for --qdd-cutoff. Raises AttributeError when ``args`` has no such option."""
    if dest in TRACKED:
        return dest in getattr(args, "_given", ())
    value = getattr(args, dest)
    return value is not None and value is not False


#: options with a real default whose "given" state StoreGiven records
TRACKED = {"friction", "qdd_cutoff"}


def json_flag(p) -> None:
    """Add --json (print one JSON object instead of text) to ``p``, a subcommand's argparse parser."""
    p.add_argument("--json", action="store_true", help="print one standard JSON object (NaN and infinity as null)")


def auto_or(convert, valid, expected: str):
    """An argparse type: the text "auto", or ``convert(text)`` when ``valid`` holds (else ``expected`` is said).

    ``convert``: text -> value (e.g. ``int``; a ValueError it raises counts as invalid); ``valid``: value -> bool;
    ``expected``: what a valid value is, for the error message. Returns the type function ``parse(text)``."""
    def parse(text: str):
        """``text``: the option's value as typed; returns "auto" or the converted value; raises
        argparse.ArgumentTypeError (a one-line usage error, exit 2) naming what was expected."""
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
auto_or_count = auto_or(int, lambda r: r >= 1, "an integer >= 1")
prior_weight_arg = auto_or(float, lambda w: 0 <= w < float("inf"), "a finite number >= 0")


def range_arg(text: str) -> tuple[float, float]:
    """argparse type for LO:HI: ``text`` such as ``"0.33:3"`` -> (lo, hi) as floats; raises
    argparse.ArgumentTypeError unless it is two numbers joined by a colon."""
    try:
        lo, hi = (float(v) for v in text.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LO:HI (two numbers), got {text!r}") from None
    return lo, hi


def mass_bounds_arg(text: str) -> list[tuple[float, float]]:
    """argparse type for --mass-bounds: ``text`` such as ``"0.5:10"`` (every link) or ``"2:8,0.3:1.5,..."`` (one
    LO:HI per link) [kg]; an empty side is open (``"0.5:"``, nan).  Returns the (lo, hi) pairs; raises
    argparse.ArgumentTypeError unless every item is LO:HI with numbers or empty sides."""
    pairs = []
    for item in text.split(","):
        parts = item.split(":")
        try:
            if len(parts) != 2:
                raise ValueError
            pairs.append(tuple(float(v) if v.strip() else float("nan") for v in parts))
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected LO:HI [kg] or one LO:HI per link separated by commas "
                                             f"(an empty side is open), got {item!r} in {text!r}") from None
    return pairs


def time_window_arg(text: str):
    """argparse type for --time-window A:B [s]: ``text`` -> (a, b) through :func:`mfid.split.parse_time_window`
    (an open end is -inf / inf); its DatasetError becomes argparse.ArgumentTypeError."""
    from mfid.split import parse_time_window

    try:
        return parse_time_window(text)
    except DatasetError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def fraction_arg(text: str) -> float:
    """argparse type for --train-fraction: ``text`` -> a float in the open interval (0, 1); raises
    argparse.ArgumentTypeError otherwise (including nan and non-numbers)."""
    try:
        f = float(text)
    except ValueError:
        f = float("nan")
    if not 0 < f < 1:
        raise argparse.ArgumentTypeError(f"expected a number in (0, 1), e.g. 0.7, got {text!r}")
    return f


def add_split_arguments(p, required: bool = False, role: str = "") -> None:
    """--train-fraction F | --time-window A:B (mfid.split.split_dataset); ``role`` says which part is used.

    ``p``: the subcommand's argparse parser; ``required``: one of the two must be given (``mfid split``);
    ``role``: text appended to both helps. Returns the mutually exclusive group (more options can join it)."""
    g = p.add_mutually_exclusive_group(required=required)
    g.add_argument("--train-fraction", type=fraction_arg, default=None, metavar="F",
                   help=f"training part: the first F of each run's samples (runs: the trajectory column){role} "
                        "(default: none, the whole log)")
    g.add_argument("--time-window", type=time_window_arg, default=None, metavar="A:B",
                   help=f"training part: samples with A <= t < B [s] in each run (A: or :B open-ended){role} "
                        "(default: none)")
    return g


def quiet_flag(p) -> None:
    """Add --quiet (no progress on stderr) to ``p``, a subcommand's argparse parser."""
    p.add_argument("--quiet", action="store_true", help="no progress on stderr (progress is shown on a terminal "
                   "only; MFID_PROGRESS=1 forces it on, 0 off)")


def plot_arg(p, what: str) -> None:
    """Add --plot DIR to ``p``, a subcommand's argparse parser; ``what``: the figures written, for the help."""
    p.add_argument("--plot", default=None, metavar="DIR", help=f"write PNG figures ({what}) to DIR (default: none)")


def add_preprocessing_arguments(p) -> None:
    """--qdd-cutoff, --dt, --decimate and --derive: how a log becomes (q, qd, qdd, tau) (identify and validate).

    ``p``: the subcommand's argparse parser; --qdd-cutoff is recorded by StoreGiven (see ``was_given``)."""
    from mfid.signals import QDD_CUTOFF_HZ

    p.add_argument("--qdd-cutoff", type=float, default=QDD_CUTOFF_HZ, metavar="HZ", action=StoreGiven,
                   help="logs without qdd: zero-phase Butterworth cutoff before differentiating qd [Hz]; an error "
                        "for logs with qdd unless --decimate")
    p.add_argument("--dt", type=float, default=None, help="sample time for logs without t [s]")
    p.add_argument("--decimate", type=auto_or_count, default=None, metavar="auto|R",
                   help="parallel filtering: q, qd, tau through the --qdd-cutoff filter, qdd from the filtered qd, "
                        "every R-th sample kept ('auto': 2.5x the cutoff); makes the covariance honest "
                        "(default: none)")
    p.add_argument("--derive", default=None, choices=["q"],
                   help="position-only logs: 'q' derives qd and qdd from q through the --qdd-cutoff zero-phase "
                        "filter (the log's qd and qdd columns, if any, are not used; the output says so) "
                        "(default: none, qd columns required)")
