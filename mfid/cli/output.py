"""What the ``mfid`` subcommands print and write: one JSON object (``--json``) or text, library warnings
as one line each, progress on stderr, model files written atomically."""

from __future__ import annotations

import contextlib
import sys
import warnings

from mfid.errors import DatasetError

__all__ = ["one_line_warnings", "progress_for", "save_model", "print_json", "emit"]


@contextlib.contextmanager
def one_line_warnings():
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


def progress_for(args):
    """The stderr progress display for ``args``: off with --json or --quiet, else shown on a terminal."""
    from mfid.progress import Progress

    return Progress(enabled=False if (getattr(args, "json", False) or getattr(args, "quiet", False)) else None)


def save_model(model, path):
    """Write the model file through staged_write (umask, atomic), the same JSON as ``model.save``.

    ``model``: a fitted :class:`mfid.models.Model` (or PhysicalModel); ``path``: the file to write (.json).
    Returns the path; raises DatasetError naming --out when the file cannot be written."""
    from pathlib import Path

    from mfid.io.files import json_text, staged_write

    path = Path(path)
    try:
        with staged_write(path) as (tmp,):
            tmp.write_text(json_text(model.to_dict(), indent=1))
    except OSError as exc:
        raise DatasetError(f"--out {path}: cannot write the model file ({exc.strerror or exc})") from None
    return path


def print_json(obj) -> None:
    """One standard JSON object on stdout (non-finite numbers as null).

    ``obj``: dicts, lists, numbers, strings, numpy arrays and scalars (through :func:`mfid.io.files.json_text`)."""
    from mfid.io.files import json_text

    print(json_text(obj))


def emit(args, result, formatter, **text_options) -> int:
    """Print ``result`` as one JSON object (``--json``; dataclasses through their ``to_dict()``) or as
    ``formatter(result, **text_options)``; exit status 0.

    ``args``: the parsed command line (its ``json`` flag is read); ``result``: a dict or a result dataclass;
    ``formatter``: result -> text; ``text_options``: keyword arguments passed on to ``formatter`` only."""
    if args.json:
        print_json(result.to_dict() if hasattr(result, "to_dict") else result)
    else:
        print(formatter(result, **text_options))
    return 0
