"""Progress on stderr for the command line: stage names with their elapsed time, a bar where the count is known.

    progress = Progress(enabled=None)           # None: on when stderr is a terminal (or MFID_PROGRESS=1)
    with progress.stage("fit (physical)"):      # "mfid: fit (physical) ... 12 s" ticking, then "... done 42.1 s"
        ...
    for item in progress.bar("plots", items):   # "mfid: plots [#####-----] 3/6 1.2 s"
        ...

Off (silent) when ``enabled`` is False, e.g. with ``--json`` or ``--quiet``; with ``enabled=None`` it
is on when stderr is a terminal, or when the environment variable ``MFID_PROGRESS`` is ``1``
(``0`` turns it off everywhere).  On a terminal a line is redrawn in place (``\\r``) and a background
thread keeps the elapsed time of a long stage ticking; elsewhere each stage prints one line when done.
"""

from __future__ import annotations

import contextlib
import os
import sys
import threading
import time

__all__ = ["Progress", "progress_enabled", "ENV"]

#: environment variable forcing progress on (1) or off (0)
ENV = "MFID_PROGRESS"
#: seconds between redraws of a ticking stage
TICK_S = 0.5
BAR_WIDTH = 24


def progress_enabled(stream=None, enabled: bool | None = None) -> bool:
    """Whether progress is shown: ``enabled`` when given, else $MFID_PROGRESS (1/0), else stream.isatty().

    ``stream``: where progress would be written (default: sys.stderr; an object without isatty counts as
    not a terminal)."""
    if enabled is not None:
        return bool(enabled)
    env = os.environ.get(ENV)
    if env in ("0", "1"):
        return env == "1"
    stream = sys.stderr if stream is None else stream
    return bool(getattr(stream, "isatty", lambda: False)())


class Progress:
    """Stages and bars on ``stream`` (default stderr); a no-op when not enabled (:func:`progress_enabled`).

    Parameters
    ----------
    enabled : True, False, or None (decide from $MFID_PROGRESS and whether the stream is a terminal).
    stream : a text stream (default sys.stderr).
    live : redraw in place and tick long stages from a thread (default: the stream is a terminal).
    """

    def __init__(self, enabled: bool | None = None, stream=None, live: bool | None = None):
        self.stream = sys.stderr if stream is None else stream
        self.enabled = progress_enabled(self.stream, enabled)
        self.live = bool(getattr(self.stream, "isatty", lambda: False)()) if live is None else bool(live)
        self.t0 = time.perf_counter()
        self._lock = threading.Lock()

    def _write(self, text: str, final: bool) -> None:
        with self._lock:
            if self.live:
                self.stream.write("\r\033[K" + text + ("\n" if final else ""))
            elif final:
                self.stream.write(text + "\n")
            self.stream.flush()

    @contextlib.contextmanager
    def stage(self, name: str):
        """Context manager: ``mfid: NAME ...`` while the block runs (ticking when live), ``done T s`` after."""
        if not self.enabled:
            yield
            return
        start = time.perf_counter()
        stop = threading.Event()

        def tick():
            while not stop.wait(TICK_S):
                self._write(f"mfid: {name} ... {time.perf_counter() - start:.0f} s", False)

        thread = None
        if self.live:
            self._write(f"mfid: {name} ...", False)
            thread = threading.Thread(target=tick, daemon=True)
            thread.start()
        ok = False
        try:
            yield
            ok = True
        finally:
            stop.set()
            if thread is not None:
                thread.join()
            self._write(f"mfid: {name} ... {'done' if ok else 'stopped'} {time.perf_counter() - start:.1f} s", True)

    def bar(self, name: str, items, total: int | None = None):
        """Iterate over ``items``, drawing ``mfid: NAME [###---] k/total T s`` (one final line when not live)."""
        items = list(items) if total is None else items
        total = len(items) if total is None else int(total)
        if not self.enabled:
            yield from items
            return
        start = time.perf_counter()
        done = 0

        def line() -> str:
            filled = int(round(BAR_WIDTH * done / total)) if total else BAR_WIDTH
            return (f"mfid: {name} [{'#' * filled}{'-' * (BAR_WIDTH - filled)}] {min(done, total)}/{total} "
                    f"{time.perf_counter() - start:.1f} s")

        for item in items:
            if self.live:
                self._write(line(), False)
            yield item
            done += 1
        self._write(line(), True)
