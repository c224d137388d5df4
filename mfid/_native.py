"""Capturing what native code (solvers, urdfdom, BLAS) writes straight to file descriptors 1 and 2.

C and C++ libraries print with ``printf``/``std::cerr`` on the process's descriptors, bypassing
``sys.stdout``: a solver's banner would land in the middle of ``mfid ... --json`` output, a urdfdom
parse message on stderr beside mfid's one-line error.  :func:`quiet_native_output` points
descriptors 1 and 2 at a temporary file for the duration of a block and hands back the captured
lines.  Python-level output keeps going where it went: a ``sys.stdout``/``sys.stderr`` that writes
to descriptor 1/2 is replaced, for the block, by a stream on a copy of the original descriptor
(so ``print`` still reaches the terminal or the pipe, in order); any other stream object (a test's
capture, a StringIO) is left alone.  :func:`native_lines` turns captured text into at most
``MAX_NATIVE_LINES`` distinct one-line notes.
"""

from __future__ import annotations

import os
import sys
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager

__all__ = ["quiet_native_output", "native_lines", "MAX_NATIVE_LINES"]

#: distinct native lines reported after a captured block (the rest are counted)
MAX_NATIVE_LINES = 5


def _flush(stream) -> None:
    try:
        stream.flush()
    except (AttributeError, ValueError, OSError):
        pass


def _on_descriptor(stream, fd: int) -> bool:
    try:
        return stream.fileno() == fd
    except (AttributeError, ValueError, OSError):
        return False


@contextmanager
def quiet_native_output() -> Iterator[list[str]]:
    """Capture native writes on descriptors 1 and 2 for the block (module docstring).

    Yields a list that receives the captured text, one stripped non-empty line per entry, when the
    block ends (also on an exception).  Where the descriptors cannot be duplicated (an embedded
    interpreter) the block runs unchanged and the list stays empty.
    """
    captured: list[str] = []
    for stream in (sys.stdout, sys.stderr):
        _flush(stream)
    saved: dict[int, int] = {}
    try:
        sink = tempfile.TemporaryFile()
        for fd in (1, 2):
            saved[fd] = os.dup(fd)
    except OSError:
        for copy in saved.values():
            os.close(copy)
        yield captured
        return
    swapped = []
    try:
        for name, fd in (("stdout", 1), ("stderr", 2)):
            stream = getattr(sys, name)
            if _on_descriptor(stream, fd):
                replacement = os.fdopen(os.dup(saved[fd]), "w", buffering=1 if fd == 2 or getattr(stream, "line_buffering", False) else -1,
                                        encoding=getattr(stream, "encoding", None) or "utf-8",
                                        errors=getattr(stream, "errors", None) or "strict")
                swapped.append((name, stream, replacement))
                setattr(sys, name, replacement)
        for fd in (1, 2):
            os.dup2(sink.fileno(), fd)
        yield captured
    finally:
        for name, original, replacement in swapped:
            _flush(replacement)
            setattr(sys, name, original)
            try:
                replacement.close()
            except OSError:  # a closed pipe: nothing more can reach it
                pass
        for fd, copy in saved.items():
            os.dup2(copy, fd)
            os.close(copy)
        sink.seek(0)
        text = sink.read().decode("utf-8", "replace")
        sink.close()
        captured.extend(line.strip() for line in text.splitlines() if line.strip())


def native_lines(captured: list[str], limit: int = MAX_NATIVE_LINES) -> list[str]:
    """The distinct lines of ``captured`` (first ``limit``, in order, repeats counted), plus one line
    counting the rest."""
    counts: dict[str, int] = {}
    for line in captured:
        counts[line[:300]] = counts.get(line[:300], 0) + 1
    lines = [line + (f" ({n} times)" if n > 1 else "") for line, n in list(counts.items())[:limit]]
    if len(counts) > limit:
        lines.append(f"... and {len(counts) - limit} more distinct lines")
    return lines
