"""Identification over fleets of logs: streamed statistics, merged exactly, on one machine or a Dask cluster.

- :mod:`mfid.streaming.sources`: files, globs and directories; each file a run prepared whole.
- :mod:`mfid.streaming.statistics`: per-chunk TSQR factors of the scaled augmented data, merged associatively.
- :mod:`mfid.streaming.executors`: serial, local processes (``workers=N``), Dask (``scheduler=`` / ``client=``).
- :mod:`mfid.streaming.tasks`: the per-file tasks; :mod:`mfid.streaming.fit`: OLS, WLS, physical and
  kinematics-free batch fits from the merged statistics; :mod:`mfid.streaming.sweeps`: many seeds of
  ``collect``, each written atomically.
"""

from mfid.streaming.executors import DaskExecutor, ProcessExecutor, Progress, SerialExecutor, WorkerError, executor_for
from mfid.streaming.fit import DEFAULT_CHUNK_ROWS, STREAMED_METHODS, identify_streamed
from mfid.streaming.sources import concatenate_runs, expand_inputs
from mfid.streaming.validation import validate_streamed
from mfid.streaming.sweeps import collect_sweep, parse_seeds
from mfid.streaming.statistics import SquareRootStatistics, StateMoments, chunk_statistics, merge_all, probe_scales

__all__ = ["identify_streamed", "STREAMED_METHODS", "DEFAULT_CHUNK_ROWS", "expand_inputs", "concatenate_runs",
           "SquareRootStatistics", "StateMoments", "chunk_statistics", "merge_all", "probe_scales",
           "validate_streamed", "collect_sweep", "parse_seeds", "Progress", "SerialExecutor", "ProcessExecutor", "DaskExecutor", "WorkerError", "executor_for"]
