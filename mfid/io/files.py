"""Writing files safely, and the one JSON conversion every writer and ``--json`` uses.

Every file mfid writes (datasets, sidecars, model files, exports) goes through
:func:`staged_write`: each target gets a new temporary file with a unique name in its own
folder (created exclusively, so it follows the umask like any other file), the caller writes
the temporary files, and only when all of them are complete are they renamed into place,
in the order given (put a sidecar before its data file).  On any exception, including
``SystemExit`` and ``KeyboardInterrupt``, the temporary files are removed and the targets
are left as they were.  :func:`install_signal_cleanup` makes SIGTERM such an exception.

Several files written together (a CSV and its sidecar) are renamed while holding an exclusive
``flock`` on their folder, and :func:`folder_lock` with ``shared=True`` lets a reader open
them all between two such groups of renames: two writers and a reader beside them never mix
the files of different writes.  A writer killed by SIGKILL can leave its hidden temporary
file ``.<name>.<random>.tmp`` (:func:`is_temporary`); no reader opens such names.

JSON is standard: :func:`jsonable` turns numpy scalars and arrays, paths and sets into plain
types and non-finite floats into ``null`` (JSON has no NaN or infinity).
"""

from __future__ import annotations

import json
import math
import os
import re
import secrets
import signal
import threading
from collections.abc import Iterator
from contextlib import ExitStack, contextmanager
from pathlib import Path
from typing import Any

import numpy as np

try:  # POSIX advisory locks; elsewhere folder_lock does nothing
    import fcntl
except ImportError:  # pragma: no cover - Windows
    fcntl = None

__all__ = ["jsonable", "json_text", "staged_write", "temporary_name", "is_temporary", "folder_lock",
           "install_signal_cleanup"]

_TEMPORARY_RE = re.compile(r"^\..+\.[0-9a-f]{12}\.tmp$")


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
    """Standard JSON text of ``obj`` after :func:`jsonable` (never ``NaN`` or ``Infinity``).

    ``indent``: keyword-only, spaces per nesting level (None: one line). Raises TypeError for a value
    :func:`jsonable` cannot convert."""
    return json.dumps(jsonable(obj), indent=indent, allow_nan=False)


def temporary_name(target: Path) -> Path:
    """A fresh hidden name next to ``target``: ``.<name>.<random>.tmp``."""
    return target.with_name(f".{target.name}.{secrets.token_hex(6)}.tmp")


def is_temporary(path: str | os.PathLike) -> bool:
    """True for a name made by :func:`temporary_name` (a write in progress, or left by a kill -9).

    ``path``: a file name or path (only its last component is looked at; the file need not exist)."""
    return bool(_TEMPORARY_RE.match(Path(path).name))


@contextmanager
def folder_lock(folder: str | os.PathLike, *, shared: bool = False) -> Iterator[None]:
    """Hold an advisory ``flock`` on a folder (exclusive, or shared for readers).

    Writers of several related files rename them under the exclusive lock; a reader opens
    them under the shared lock.  Does nothing where the folder cannot be opened or locking
    is not supported (the lock only orders mfid's own readers and writers).
    """
    fd = None
    if fcntl is not None:
        try:
            fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
            fcntl.flock(fd, fcntl.LOCK_SH if shared else fcntl.LOCK_EX)
        except OSError:
            if fd is not None:
                os.close(fd)
            fd = None
    try:
        yield
    finally:
        if fd is not None:
            os.close(fd)  # closing releases the lock


def _terminate(signum, frame):
    raise SystemExit(128 + signum)


def install_signal_cleanup() -> bool:
    """Make SIGTERM raise ``SystemExit(143)`` so ``finally`` blocks (temporary-file cleanup) run.

    SIGINT already raises KeyboardInterrupt.  Call once from the main thread of a program (the
    CLI's ``main``); returns False (and does nothing) outside the main thread or when SIGTERM
    already has a handler other than the default (ignored, or the host program's own).
    """
    if threading.current_thread() is not threading.main_thread():
        return False
    if signal.getsignal(signal.SIGTERM) not in (signal.SIG_DFL, _terminate):
        return False
    signal.signal(signal.SIGTERM, _terminate)
    return True


@contextmanager
def staged_write(*targets: str | os.PathLike) -> Iterator[list[Path]]:
    """Yield one temporary path per target; rename them all into place on success.

    The temporary files are created empty and exclusively (mode from the umask) in each
    target's folder, so the final rename is atomic on that file system.  On success they are
    renamed in the order of ``targets``; on any exception every temporary file still present
    is removed and the exception propagates.  The renames happen under an exclusive
    :func:`folder_lock` of every target folder.  Raises OSError when a folder is missing or not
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
        with ExitStack() as locks:
            for folder in sorted({os.path.abspath(p.parent) for p in paths}):
                locks.enter_context(folder_lock(folder))
            for tmp, target in zip(staged, paths):
                os.replace(tmp, target)
    finally:
        for tmp in staged:
            tmp.unlink(missing_ok=True)
