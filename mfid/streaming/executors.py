"""Where per-file tasks run: serially, on local processes, or on a Dask distributed cluster.

Every executor has one method, ``run(fn, items, labels, progress=None, stage=..., meanwhile=None) -> list``
(results in the order of ``items``; ``meanwhile()``, when given, runs in this process while the tasks run
elsewhere: the parent's own work overlaps the workers'), and the same failure contract: the first task that raises makes the whole run raise (no
partial result is ever returned), an :class:`~mfid.errors.MfidError` from a task is re-raised as is (it
names the file), and a worker that dies raises MfidError naming the task's label.  Retries of lost
workers are Dask's (``retries=``); the local process pool does not retry.

Tasks and their arguments must be picklable module-level functions and values (a robot is passed by
name or URDF path and rebuilt in the worker, once per worker process: the task modules cache it).

Start-up of local workers: a worker that imports mfid, Pinocchio and numba afresh spends seconds of CPU
before its first task, which is what made ``spawn`` workers slower than one process on a few files.
:class:`ProcessExecutor` therefore *forks* its workers from the parent (which has imported everything
and built the regressor: copy-on-write, no start-up) when the parent runs a single Python thread, and
otherwise starts them from a ``forkserver`` that has imported the task modules once (forking a threaded
parent can deadlock on a lock another thread held).  The pool lives for all passes of one fit.

Every executor records the CPU time its tasks used per worker process (``worker_cpu_s``: {worker: s}),
the figure to read beside the wall time on a shared machine.
"""

from __future__ import annotations

import multiprocessing
import os
import threading
import time
from concurrent.futures import FIRST_EXCEPTION, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from functools import partial

from mfid.errors import MfidError

__all__ = ["Progress", "SerialExecutor", "ProcessExecutor", "DaskExecutor", "executor_for", "WorkerError",
           "START_METHODS", "PRELOAD_MODULES"]

#: start methods of ProcessExecutor (None: fork when the parent is single-threaded, else forkserver)
START_METHODS = (None, "fork", "forkserver", "spawn")
#: modules a forkserver imports once before forking workers
PRELOAD_MODULES = ["mfid.streaming.tasks", "mfid.streaming.validation", "mfid.streaming.sweeps"]


class WorkerError(MfidError, RuntimeError):
    """A worker process died or the cluster lost a task (exit status 1 at the CLI: not bad input)."""


@dataclass(frozen=True)
class Progress:
    """Progress of a streamed pass, given to the ``progress`` callback after every finished file.

    stage : "count", "statistics" or "collect"; files_done, files_total : finished and all files; samples_done : prepared
    samples of the finished files; elapsed_s [s]; samples_per_s : samples_done / elapsed_s.
    """

    stage: str
    files_done: int
    files_total: int
    samples_done: int
    elapsed_s: float

    @property
    def samples_per_s(self) -> float:
        return self.samples_done / self.elapsed_s if self.elapsed_s > 0 else 0.0


def _timed(fn, item):
    """Run ``fn(item)`` in a worker: (result, worker label, CPU seconds of the task)."""
    t0 = time.process_time()
    out = fn(item)
    return out, f"{os.uname().nodename}:{os.getpid()}", time.process_time() - t0


class _Reporter:
    def __init__(self, stage, total, progress, usage):
        self.stage, self.total, self.progress, self.usage = stage, total, progress, usage
        self.done, self.samples, self.t0 = 0, 0, time.perf_counter()

    def __call__(self, timed):
        """Account one finished ``_timed`` triple; returns its result."""
        result, worker, cpu = timed
        self.usage[worker] = self.usage.get(worker, 0.0) + cpu
        self.done += 1
        self.samples += int(getattr(result, "samples", 0))
        if self.progress is not None:
            self.progress(Progress(self.stage, self.done, self.total, self.samples, time.perf_counter() - self.t0))
        return result


class _Usage:
    """``worker_cpu_s``: CPU seconds of the tasks per worker process, summed over the executor's runs."""

    def _reporter(self, stage, total, progress):
        if not hasattr(self, "worker_cpu_s"):
            self.worker_cpu_s = {}
        return _Reporter(stage, total, progress, self.worker_cpu_s)


class SerialExecutor(_Usage):
    """Run tasks one after the other in this process."""

    workers = 1

    def run(self, fn, items, labels, progress=None, stage="statistics", meanwhile=None):
        """Results of ``fn(item)`` in order; progress(Progress) after each (see the module docstring)."""
        report = self._reporter(stage, len(items), progress)
        if meanwhile is not None:
            meanwhile()
        return [report(_timed(fn, item)) for item in items]


def start_method(requested: str | None = None) -> str:
    """The multiprocessing start method of :class:`ProcessExecutor` (module docstring): ``requested``, or
    ``fork`` when available and this process runs one Python thread, else ``forkserver`` (or ``spawn``)."""
    if requested is not None:
        return requested
    available = multiprocessing.get_all_start_methods()
    if "fork" in available and threading.active_count() == 1:
        return "fork"
    return "forkserver" if "forkserver" in available else "spawn"


class ProcessExecutor(_Usage):
    """Run tasks on ``workers`` local processes, started by :func:`start_method` (module docstring).

    workers : number of processes (>= 1).  start : None (automatic), "fork", "forkserver" or "spawn".
    Raises MfidError for a bad count or start method.
    """

    def __init__(self, workers: int, start: str | None = None):
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise MfidError(f"workers must be a positive integer, got {workers!r}")
        if start not in START_METHODS or (start and start not in multiprocessing.get_all_start_methods()):
            raise MfidError(f"start method {start!r} is not available here: expected one of "
                            f"{', '.join(multiprocessing.get_all_start_methods())} or None")
        self.workers, self.start = workers, start
        self._pool = None

    def _open(self):
        method = start_method(self.start)
        ctx = multiprocessing.get_context(method)
        if method == "forkserver":
            ctx.set_forkserver_preload(PRELOAD_MODULES)
        self.start_method_ = method
        return ProcessPoolExecutor(max_workers=self.workers, mp_context=ctx)

    def run(self, fn, items, labels, progress=None, stage="statistics", meanwhile=None):
        """Results of ``fn(item)`` in order; the first failure cancels the rest and is raised.  The pool is
        started on the first run and kept for the next ones (a fit's passes) until :meth:`close`."""
        report = self._reporter(stage, len(items), progress)
        if self._pool is None:
            self._pool = self._open()
        out = [None] * len(items)
        futures = {self._pool.submit(_timed, fn, item): i for i, item in enumerate(items)}
        pending = set(futures)
        try:
            if meanwhile is not None:
                meanwhile()
            while pending:
                done, pending = wait(pending, return_when=FIRST_EXCEPTION)
                for f in sorted(done, key=futures.get):
                    i = futures[f]
                    try:
                        out[i] = f.result()
                    except BrokenProcessPool as exc:
                        self.close()
                        raise WorkerError(f"a worker process died while processing {labels[i]} ({exc}); "
                                          "no model was fitted: rerun, with fewer workers if memory ran out") from None
                    out[i] = report(out[i])
        except BaseException:
            for f in pending:
                f.cancel()
            raise
        return out

    def close(self):
        """Shut the worker processes down."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None


class DaskExecutor(_Usage):
    """Run tasks on a Dask distributed cluster: a ``dask.distributed.Client`` or a scheduler address.

    client : a Client, or None to connect to ``scheduler`` ("tcp://host:8786").  retries : Dask's
    retries of a task whose worker was lost.  Raises MfidError when dask is not installed or the
    scheduler cannot be reached.
    """

    def __init__(self, client=None, scheduler: str | None = None, retries: int = 0):
        try:
            from dask.distributed import Client
        except ImportError:
            raise MfidError("Dask is not installed: pip install 'mfid[dask]' (dask[distributed]) to use "
                            "--scheduler or a dask Client") from None
        if client is None:
            if not scheduler:
                raise MfidError("DaskExecutor needs a dask.distributed.Client or a scheduler address")
            try:
                client = Client(scheduler, timeout="10s")
            except (OSError, TimeoutError) as exc:
                raise MfidError(f"cannot connect to the Dask scheduler {scheduler}: {exc}") from None
            self._owned = True
        else:
            self._owned = False
        self.client, self.retries = client, int(retries)
        self.workers = max(1, len(client.scheduler_info().get("workers", {})))

    def run(self, fn, items, labels, progress=None, stage="statistics", meanwhile=None):
        """Results of ``fn(item)`` in order; a task error or a lost worker cancels the rest and is raised."""
        from dask.distributed import as_completed

        report = self._reporter(stage, len(items), progress)
        futures = self.client.map(partial(_timed, fn), items, key=[f"mfid-{stage}-{os.getpid()}-{time.time_ns()}-{i}"
                                                  for i in range(len(items))],
                                  retries=self.retries, pure=False)
        index = {f.key: i for i, f in enumerate(futures)}
        out = [None] * len(items)
        try:
            if meanwhile is not None:
                meanwhile()
            for f in as_completed(futures):
                i = index[f.key]
                try:
                    out[i] = f.result()
                except MfidError:
                    raise
                except Exception as exc:  # KilledWorker, CommClosedError, ...: the cluster failed the task
                    raise WorkerError(f"the Dask cluster failed the task of {labels[i]}: {type(exc).__name__}: "
                                      f"{exc}; no model was fitted") from None
                out[i] = report(out[i])
        finally:
            self.client.cancel([f for f in futures if not f.done()])
        return out

    def close(self):
        """Close the client when this executor opened it."""
        if self._owned:
            self.client.close()


def executor_for(workers: int | None = None, scheduler: str | None = None, client=None):
    """The executor of the CLI options: a Dask client or ``--scheduler ADDRESS`` (Dask), ``--workers N``
    (N > 1: local processes) or serial.

    Parameters
    ----------
    workers : local processes (None or 1: serial).  scheduler : Dask scheduler address.
    client : a dask.distributed.Client (wins over scheduler).

    Raises MfidError when both workers > 1 and a scheduler or client are given.
    """
    if (client is not None or scheduler) and workers not in (None, 1):
        raise MfidError("give either --workers (local processes) or --scheduler (Dask), not both")
    if client is not None or scheduler:
        return DaskExecutor(client=client, scheduler=scheduler)
    if workers is None or workers == 1:
        return SerialExecutor()
    return ProcessExecutor(workers)
