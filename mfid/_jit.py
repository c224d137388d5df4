"""numba compilation of the per-step kernels, with an on-disk cache keyed by all kernel sources.

``njit`` is ``numba.njit(cache=True)``.  numba invalidates a cached function only when its own
file changes, not when a kernel it calls in another file does (``mfid.plant.compiled`` inlines
``mfid.robots.kernel.aba``; ``mfid.control._kernels`` calls ``mfid.estimators._rls_kernels``), so a
stale machine-code cache could silently run old code.  The cache therefore lives in a folder
named by a hash of every kernel module's source and the numba version:
``$NUMBA_CACHE_DIR`` (else ``$XDG_CACHE_HOME`` or ``~/.cache``) ``/mfid-numba/<hash>``, or the
temporary folder when that is not writable.  The modules below must import ``njit`` from here.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from pathlib import Path

import numba

__all__ = ["njit", "KERNEL_MODULES", "cache_dir"]

_ROOT = Path(__file__).resolve().parent
#: every module that defines numba kernels (paths relative to the package)
KERNEL_MODULES = ("robots/kernel.py", "plant/compiled.py", "estimators/_rls_kernels.py", "control/_kernels.py")


def _digest() -> str:
    h = hashlib.sha256(numba.__version__.encode())
    for rel in KERNEL_MODULES:
        h.update(rel.encode())
        h.update((_ROOT / rel).read_bytes())
    return h.hexdigest()[:16]


def _writable(folder: Path) -> bool:
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / f".probe-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
        return True
    except OSError:
        return False


def cache_dir() -> Path:
    """The folder of the compiled kernels for the current sources."""
    base = os.environ.get("NUMBA_CACHE_DIR") or os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    folder = Path(base) / "mfid-numba" / _digest()
    return folder if _writable(folder) else Path(tempfile.gettempdir()) / "mfid-numba" / _digest()


numba.config.CACHE_DIR = str(cache_dir())  # read by numba when each cached dispatcher is created
njit = numba.njit(cache=True)
