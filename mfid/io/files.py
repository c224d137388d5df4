"""Writing files safely, and the one JSON conversion every writer and ``--json`` uses.

Every file mfid writes (datasets, sidecars, model files, exports) goes through
:func:`staged_write`: each target gets a new temporary file with a unique name in its own
folder (created exclusively, so it follows the umask like any other file), the caller writes
the temporary files, and only when all of them are complete are they renamed into place,
in the order given (put a sidecar before its data file).  On any exception, including
``SystemExit`` and ``KeyboardInterrupt``, the temporary files are removed and the targets
are left as they were.

JSON is standard: :func:`jsonable` turns numpy scalars and arrays, paths and sets into plain
types and non-finite floats into ``null`` (JSON has no NaN or infinity).
"""

from __future__ import annotations

import json
import math
import os
import secrets
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["jsonable", "json_text", "staged_write", "temporary_name"]


def jsonable(obj: Any) -> Any:
    """``obj`` as plain JSON types; non-finite floats become ``None``.

    dicts (keys as strings), lists, tuples, sets (sorted), numpy arrays and scalars, paths,
    bools, ints, floats and strings are converted recursively; anything else raises TypeError.
    """
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, (set, frozenset)):
        return sorted(jsonable(v) for v in obj)
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return jsonable(obj.item())
    if isinstance(obj, (bool, int, str)) or obj is None:
        return obj
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    raise TypeError(f"{type(obj).__name__} is not JSON-serialisable")


def json_text(obj: Any, *, indent: int | None = None) -> str:
    """Standard JSON text of ``obj`` after :func:`jsonable` (never ``NaN`` or ``Infinity``)."""
    return json.dumps(jsonable(obj), indent=indent, allow_nan=False)


def temporary_name(target: Path) -> Path:
    """A fresh hidden name next to ``target``: ``.<name>.<random>.tmp``."""
    return target.with_name(f".{target.name}.{secrets.token_hex(6)}.tmp")


@contextmanager
def staged_write(*targets: str | os.PathLike) -> Iterator[list[Path]]:
    """Yield one temporary path per target; rename them all into place on success.

    The temporary files are created empty and exclusively (mode from the umask) in each
    target's folder, so the final rename is atomic on that file system.  On success they are
    renamed in the order of ``targets``; on any exception every temporary file still present
    is removed and the exception propagates.  Raises OSError when a folder is missing or not
    writable (callers turn it into their own MfidError).
    """
    paths = [Path(t) for t in targets]
    staged: list[Path] = []
    try:
        for target in paths:
            tmp = temporary_name(target)
            open(tmp, "xb").close()
            staged.append(tmp)
        yield list(staged)
        for tmp, target in zip(staged, paths):
            os.replace(tmp, target)
    finally:
        for tmp in staged:
            tmp.unlink(missing_ok=True)
