"""numba compilation of the per-step kernels, with a private on-disk cache keyed by all kernel sources.

``njit`` compiles like ``numba.njit(cache=True)``.  numba invalidates a cached function only when
its own file changes, not when a kernel it calls in another file does (``mfid.plant.compiled``
inlines ``mfid.robots.kernel.aba``; ``mfid.control._kernels`` calls ``mfid.estimators._rls_kernels``),
so a stale machine-code cache could silently run old code.  The cache therefore lives in a folder
named by a hash of every kernel module's source and the numba version.  The modules below must
import ``njit`` from here.

Safety.  numba unpickles the index and data files it finds in the cache folder, so whoever can
write that folder can run code as the user who loads it.  A folder is used only if every
component mfid creates (``mfid-numba``, ``mfid-numba-<uid>``, ``<hash>``) is, by ``lstat`` (no
symlink followed), a real directory owned by the current user with no group/other write bit,
and its parent is not writable by others unless sticky (``/tmp``).  Components are created
with mode 0700.  Candidates, in order:

1. ``$NUMBA_CACHE_DIR`` (else ``$XDG_CACHE_HOME``, else ``~/.cache``) ``/mfid-numba/<hash>``;
2. ``<tempdir>/mfid-numba-<uid>/<hash>``;
3. a fresh private ``tempfile.mkdtemp()`` (0700; compiled code is then not reused by the next
   process);
4. no on-disk cache at all.

A damaged cache (truncated or garbage index or data files) is not an error: the kernel is
compiled again and the cache entry rewritten.

:func:`compile_seconds` is a clock of the time numba has spent compiling kernels or loading them from the
cache in this process, so that timings of compiled loops can leave those steps out.
"""

from __future__ import annotations

import functools
import hashlib
import os
import stat
import tempfile
import time
import warnings
from pathlib import Path

import numba
from numba.core import event
from numba.core.caching import FunctionCache

__all__ = ["njit", "uint64", "KERNEL_MODULES", "cache_dir", "trusted_folder", "compile_seconds"]

#: unsigned index type for kernel loops: an index that numba knows is not negative skips the wraparound
#: test, so a loop from a run-time start still vectorizes
uint64 = numba.uint64

_ROOT = Path(__file__).resolve().parent
#: every module that defines numba kernels (paths relative to the package)
KERNEL_MODULES = ("robots/kernel.py", "plant/compiled.py", "estimators/_rls_kernels.py", "control/_kernels.py",
                  "control/_step_kernels.py")


def _digest() -> str:
    h = hashlib.sha256(numba.__version__.encode())
    for rel in KERNEL_MODULES:
        h.update(rel.encode())
        h.update((_ROOT / rel).read_bytes())
    return h.hexdigest()[:16]


def _owner_only(st: os.stat_result, uid: int) -> bool:
    """A real directory owned by ``uid`` that nobody else can write."""
    return stat.S_ISDIR(st.st_mode) and st.st_uid == uid and not st.st_mode & (stat.S_IWGRP | stat.S_IWOTH)


def _safe_parent(folder: Path, uid: int) -> bool:
    """The folder we create our component in: others cannot swap the component out of it."""
    try:
        st = os.stat(folder)  # the user's own base may be reached through a symlink (~/.cache)
    except OSError:
        return False
    if not stat.S_ISDIR(st.st_mode) or st.st_uid not in (uid, 0):
        return False
    return not st.st_mode & (stat.S_IWGRP | stat.S_IWOTH) or bool(st.st_mode & stat.S_ISVTX)


def trusted_folder(base: str | os.PathLike, parts: tuple[str, ...], uid: int | None = None) -> Path | None:
    """``base/parts[0]/.../parts[-1]``, created 0700 as needed, if every part is safe; else None.

    ``parts``: the folder names below ``base``, outermost first, e.g. ``("mfid", "numba")``.
    ``base`` must exist, be owned by ``uid`` (default: the current user) or root, and be
    writable by nobody else unless sticky.  Each part is created with ``mkdir(mode=0o700)``
    and then checked with ``lstat`` (a symlink, a file, another owner or a group/other write
    bit makes the whole path untrusted; nothing is followed or repaired).
    """
    uid = os.getuid() if uid is None else uid
    folder = Path(base)
    if not _safe_parent(folder, uid):
        return None
    for part in parts:
        folder = folder / part
        try:
            os.mkdir(folder, 0o700)
        except FileExistsError:
            pass
        except OSError:
            return None
        try:
            st = os.lstat(folder)
        except OSError:
            return None
        if not _owner_only(st, uid):
            return None
    return folder


@functools.cache
def cache_dir() -> Path | None:
    """The folder of the compiled kernels for the current sources (see the module docstring).

    None when no safe folder could be made (kernels are then compiled in every process).
    """
    digest = _digest()
    base = os.environ.get("NUMBA_CACHE_DIR") or os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    try:
        Path(base).mkdir(parents=True, exist_ok=True, mode=0o700)
    except OSError:
        pass
    for root, parts in ((base, ("mfid-numba", digest)), (tempfile.gettempdir(), (f"mfid-numba-{os.getuid()}", digest))):
        folder = trusted_folder(root, parts)
        if folder is not None and os.access(folder, os.W_OK | os.X_OK):
            return folder
    try:
        return Path(tempfile.mkdtemp(prefix="mfid-numba-"))
    except OSError:
        return None


class _RecoveringCache(FunctionCache):
    """numba's per-function cache, except that an unreadable entry means "compile again".

    A truncated or garbage index or data file makes numba's loader raise (pickle, EOF or
    rebuild errors); here the index is reset to empty instead, so the compiled result is
    saved afresh over the damaged files.
    """

    def load_overload(self, sig, target_context):
        try:
            return super().load_overload(sig, target_context)
        except Exception as exc:  # any unpickling/rebuild failure of a damaged file
            warnings.warn(f"mfid: damaged numba cache entry in {self._cache_path} ({type(exc).__name__}); "
                          "compiling again", RuntimeWarning, stacklevel=2)
            try:
                self._cache_file.flush()
            except OSError:
                self.disable()
            return None


class _CompileClock(event.Listener):
    """Total wall time [s] numba holds its global compiler lock (nested holds counted once): every compilation
    and every load of a kernel from the cache takes it; calling a kernel already loaded does not."""

    def __init__(self):
        self.depth, self.since, self.total = 0, 0.0, 0.0

    def on_start(self, ev):
        if self.depth == 0:
            self.since = time.perf_counter()
        self.depth += 1

    def on_end(self, ev):
        self.depth -= 1
        if self.depth == 0:
            self.total += time.perf_counter() - self.since


_COMPILE_CLOCK = _CompileClock()
event.register("numba:compiler_lock", _COMPILE_CLOCK)


def compile_seconds() -> float:
    """Seconds numba has spent in this process so far compiling kernels or loading them from the cache (wall
    time of its compiler lock).  Unchanged across a call that compiled nothing: a timing loop reads it around
    a step to tell a compiling step from a steady one."""
    return _COMPILE_CLOCK.total


_CACHE = cache_dir()
if _CACHE is not None:
    numba.config.CACHE_DIR = str(_CACHE)  # read by numba when each cached dispatcher is created


def njit(fn=None, **options):
    """``numba.njit`` with the private, self-repairing on-disk cache (plain ``numba.njit`` when
    no safe cache folder exists).  Use as ``@njit`` or ``@njit(fastmath=...)``.

    ``fn``: the Python function to compile (None when called with options only: returns the decorator);
    ``options``: keyword arguments for ``numba.njit`` (``cache`` is set here: do not pass it)."""
    if fn is None:
        return functools.partial(njit, **options)
    if _CACHE is None:
        return numba.njit(**options)(fn)
    dispatcher = numba.njit(cache=True, **options)(fn)
    dispatcher._cache = _RecoveringCache(dispatcher.py_func)
    return dispatcher
