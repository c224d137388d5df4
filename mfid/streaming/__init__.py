"""Identification over fleets of logs: streamed statistics, merged exactly, on one machine or a Dask cluster.

- :mod:`mfid.streaming.sources`: files, globs and directories; each file a run prepared whole.
- :mod:`mfid.streaming.statistics`: per-chunk TSQR factors of the scaled augmented data, merged associatively.
- :mod:`mfid.streaming.executors`: serial, local processes (``workers=N``), Dask (``scheduler=`` / ``client=``).
- :mod:`mfid.streaming.tasks`: the per-file tasks; :mod:`mfid.streaming.fit`: OLS, WLS, physical and
  kinematics-free batch fits from the merged statistics; :mod:`mfid.streaming.sweeps`: many seeds of
  ``collect``, each written atomically.

The names below are imported on first use (:mod:`mfid._lazy`): the fits do not load the simulator.
"""

from mfid._lazy import lazy_attributes

__all__ = ["identify_streamed", "STREAMED_METHODS", "DEFAULT_CHUNK_ROWS", "expand_inputs", "concatenate_runs",
           "SquareRootStatistics", "StateMoments", "chunk_statistics", "merge_all", "probe_scales",
           "validate_streamed", "collect_sweep", "parse_seeds", "Progress", "SerialExecutor", "ProcessExecutor", "DaskExecutor", "WorkerError", "executor_for"]

__getattr__, __dir__ = lazy_attributes(__name__, {
    "executors": ("DaskExecutor", "ProcessExecutor", "Progress", "SerialExecutor", "WorkerError", "executor_for"),
    "fit": ("DEFAULT_CHUNK_ROWS", "STREAMED_METHODS", "identify_streamed"),
    "sources": ("concatenate_runs", "expand_inputs"),
    "validation": ("validate_streamed",),
    "sweeps": ("collect_sweep", "parse_seeds"),
    "statistics": ("SquareRootStatistics", "StateMoments", "chunk_statistics", "merge_all", "probe_scales"),
})
