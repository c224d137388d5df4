"""The faults of the hostile-input corpus that need other processes or threads: a planted and a damaged
numba cache, writers and a reader beside them, signals during a write (validation/_hostile_cases.py holds
the inputs and the corpus; these cases join it through :func:`cache_cases` and :func:`process_cases`)."""

from __future__ import annotations

import os
import pickle
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Callable

import numpy as np

from _hostile_cases import ROOT, SUBPROCESS_TIMEOUT, Case, physical_model_file, zero_model

from mfid import _jit
from mfid.io import Dataset, read_dataset
from mfid.io.files import is_temporary
from mfid.models import load_model

__all__ = ["cache_cases", "process_cases"]


# ----------------------------------------------------------------------------- numba cache
_KERNEL_SCRIPT = """
import numpy as np
from mfid import _jit
from mfid.robots.kernel import _cross_motion
out = np.zeros(6); _cross_motion(np.ones(6), np.arange(6.0), out)
print(_jit.cache_dir())
"""


class _Planted:
    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def _jit_env(folder: Path) -> dict:
    unsafe = folder / "unsafe"
    unsafe.mkdir(exist_ok=True)
    os.chmod(unsafe, 0o777)
    (folder / "tmp").mkdir(exist_ok=True)
    return dict(os.environ, NUMBA_CACHE_DIR=str(unsafe), TMPDIR=str(folder / "tmp"), PYTHONPATH=str(ROOT))


def _kernel_run(env) -> Callable[[], str]:
    def run():
        res = subprocess.run([sys.executable, "-c", _KERNEL_SCRIPT], env=env, capture_output=True, text=True,
                             timeout=SUBPROCESS_TIMEOUT)
        if res.returncode != 0:
            raise RuntimeError(res.stderr.strip().splitlines()[-1])
        return res.stdout.strip()

    return run


def _cache_files(folder: Path):
    return (folder / "tmp" / f"mfid-numba-{os.getuid()}" / _jit._digest()).rglob("*")


def _planted_cache(folder: Path):
    env = _jit_env(folder)
    _kernel_run(env)()  # a legitimate run writes the cache: learn its file names, then plant them
    fallback = folder / "tmp" / f"mfid-numba-{os.getuid()}" / _jit._digest()
    for p in _cache_files(folder):
        if p.is_file():
            p.write_bytes(pickle.dumps(_Planted(folder / "PWNED")))
    for p in [fallback.parent, fallback, *(q for q in fallback.rglob("*") if q.is_dir())]:
        os.chmod(p, 0o777)
    return _kernel_run(env), None


def _damaged_cache(folder: Path):
    env = _jit_env(folder)
    _kernel_run(env)()
    for i, p in enumerate(sorted(q for q in _cache_files(folder) if q.suffix.startswith(".nb"))):
        data = p.read_bytes()
        p.write_bytes([data[: len(data) // 2], b"\x80\x05garbage"][i % 2])
    return _kernel_run(env), None


# ----------------------------------------------------------------------------- concurrency
_WRITER = """
import sys
import numpy as np
from mfid.io import Dataset
path, writer = sys.argv[1], int(sys.argv[2])
for k in range(25):
    z = np.full((300, 2), 1000.0 * writer + k)
    Dataset.from_arrays(q=z, qd=z, tau=z, t=np.arange(300) * 1e-3, meta={"writer": writer, "write": k}).write(path)
"""


def _two_writers_and_a_reader(folder: Path):
    path = folder / "shared.csv"

    def run():
        procs = [subprocess.Popen([sys.executable, "-c", _WRITER, str(path), str(w)],
                                  env=dict(os.environ, PYTHONPATH=str(ROOT))) for w in (1, 2)]
        reads, mixed = 0, 0
        while any(p.poll() is None for p in procs):
            if path.exists():
                ds = read_dataset(path)
                stamp = 1000.0 * ds.meta["writer"] + ds.meta["write"]
                mixed += int(ds.N != 300 or not np.all(ds.q == stamp))
                reads += 1
        if any(p.returncode for p in procs):
            raise RuntimeError("a writer failed")
        if mixed:
            raise RuntimeError(f"{mixed} of {reads} reads mixed two writes")
        return f"{reads} reads, none mixed"

    return run, None


def _threads_and_a_reader(write, read, target: Path) -> Callable[[], str]:
    """Two threads calling ``write()`` 8 times each while this thread calls ``read()`` whenever ``target``
    exists: every read must succeed (a complete file, never a partial or mixed one)."""
    errors = []

    def writer():
        try:
            for _ in range(8):
                write()
        except Exception as exc:  # noqa: BLE001 - any failure is the finding
            errors.append(repr(exc))

    def run():
        threads = [threading.Thread(target=writer) for _ in range(2)]
        for th in threads:
            th.start()
        reads = 0
        while any(th.is_alive() for th in threads):
            if target.exists():
                read()
                reads += 1
        for th in threads:
            th.join()
        if errors:
            raise RuntimeError(errors[0])
        return f"{reads} complete reads"

    return run


def _concurrent_exports(folder: Path):
    from mfid.export import export_model
    from mfid.export.urdf import load_urdf

    model = load_model(physical_model_file(folder))
    target = folder / "shared.urdf"
    return _threads_and_a_reader(lambda: export_model(model, target, "urdf"), lambda: load_urdf(target), target), None


def _concurrent_model_saves(folder: Path):
    model, target = zero_model(), folder / "shared.json"
    return _threads_and_a_reader(lambda: model.save(target), lambda: load_model(target), target), None


# ----------------------------------------------------------------------------- signals
_BIG_WRITER = """
import signal, sys
import numpy as np
from mfid.io import Dataset
from mfid.io.files import install_signal_cleanup
install_signal_cleanup()
signal.signal(signal.SIGINT, signal.default_int_handler)
z = np.random.default_rng(1).standard_normal((300000, 3))
ds = Dataset.from_arrays(q=z, qd=z, tau=z, t=np.arange(300000) * 1e-3, meta={"version": "new"})
print("ready", flush=True)
ds.write(sys.argv[1])
"""


#: attempts of a signal case: the signal is sent once the temporary file has data, but a fast machine can finish
#: the write before it lands (exit 0, the new file in place: nothing was interrupted); the case is then run again
SIGNAL_ATTEMPTS = 5


def _signal_case(sig) -> Case:
    def old_file(folder):
        return Dataset.from_arrays(q=np.ones((10, 1)), qd=np.ones((10, 1)), tau=np.ones((10, 1)),
                                   meta={"version": "old"}).write(folder / "log.csv")

    def make(folder):
        path = old_file(folder)

        def run():
            for attempt in range(1, SIGNAL_ATTEMPTS + 1):
                if attempt > 1:
                    old_file(folder)  # the last attempt's write completed: the old pair again
                proc = subprocess.Popen([sys.executable, "-c", _BIG_WRITER, str(path)],
                                        env=dict(os.environ, PYTHONPATH=str(ROOT)), stdout=subprocess.PIPE,
                                        stderr=subprocess.PIPE, text=True)
                proc.stdout.readline()
                deadline = time.monotonic() + 60
                while not any(is_temporary(p) and p.name.startswith(".log.csv.") and p.stat().st_size > 0
                              for p in folder.iterdir()) and time.monotonic() < deadline and proc.poll() is None:
                    time.sleep(0.002)
                proc.send_signal(sig)
                proc.communicate(timeout=60)
                if proc.returncode != 0:  # the signal interrupted the write
                    break
            return f"exit {proc.returncode}" + (f" (attempt {attempt})" if attempt > 1 else "")

        return run, None

    def check(folder):
        if read_dataset(folder / "log.csv").meta.get("version") != "old":
            return "old file replaced or lost"
        left = [p.name for p in folder.iterdir() if is_temporary(p)]
        return f"temporary left: {left}" if left and sig != signal.SIGKILL else None

    name = {signal.SIGTERM: "SIGTERM", signal.SIGINT: "SIGINT", signal.SIGKILL: "SIGKILL"}[sig]
    promise = "old pair intact" + ("" if sig == signal.SIGKILL else ", no .tmp left")
    return Case("signals", f"{name} during a 300k-row Dataset.write", promise, make, check,
                suite="tests/test_dataset_concurrency.py")


def cache_cases() -> list[Case]:
    """The numba-cache faults (run in the suite by tests/test_jit_cache.py)."""
    return [
        Case("numba cache", "planted code-running pickle at the fallback path (world-writable)", "not loaded",
             _planted_cache, lambda f: "planted pickle ran" if (f / "PWNED").exists() else None,
             suite="tests/test_jit_cache.py"),
        Case("numba cache", "truncated / garbage index and data files", "recompiles", _damaged_cache,
             suite="tests/test_jit_cache.py"),
    ]


def process_cases() -> list[Case]:
    """Concurrency and signal faults."""
    return [
        Case("concurrency", "two writer processes and a reader on one CSV path", "never mixed",
             _two_writers_and_a_reader, suite="tests/test_dataset_concurrency.py"),
        Case("concurrency", "two URDF exporters and a reader on one target", "always complete",
             _concurrent_exports),
        Case("concurrency", "two model writers and a reader on one model file", "always complete",
             _concurrent_model_saves),
        _signal_case(signal.SIGTERM),
        _signal_case(signal.SIGINT),
        _signal_case(signal.SIGKILL),
    ]
