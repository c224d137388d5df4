"""Equations filtered at the regressor level: the regressor and the torque pass the same zero-phase filter.

The pipelines' default ("states") filters q, qd and tau, differentiates the filtered qd for qdd and builds
the regressor from the filtered states.  That is exact only while Y(q, qd, qdd) is near linear over the
signals' high-frequency content; torque chatter at the Nyquist rate (an estimated-Jacobian controller in
closed loop) breaks it and biases the fit, noise-free logs included.  Here ("regressor") the equation of
each sample is built from the raw samples first and then filtered as a whole: with F the zero-phase
Butterworth (order 4, forward-backward), tau = Y pi gives F(tau) = F(Y) pi exactly, whatever the torque does.

* zero-order-hold logs (metadata ``tau_hold = "zoh"``: tau_k applied over [t_k, t_(k+1)]): the equation of
  interval k is ``tau_k = Y((q_k + q_(k+1)) / 2, (qd_k + qd_(k+1)) / 2, (qd_(k+1) - qd_k) / dt) pi``
  (O(dt^2) whatever the torque does between samples);
* other logs: ``tau_k = Y(q_k, qd_k, qdd_k) pi`` with qdd_k the log's own qdd when it has one, else the
  central difference of the raw qd.

Then, per run, TRIM_TIME_CONSTANTS / cutoff seconds are dropped at both ends and every r-th row is kept
(:func:`mfid.signals.preprocess.decimation_factor`, "auto": the kept rate is 2.5x the cutoff).  Runs are
processed in blocks of BLOCK_ROWS rows with an overlap of OVERLAP_TIME_CONSTANTS / cutoff seconds on each
side, so memory is bounded by the block (about BLOCK_ROWS n p 8 bytes), not by the log.  Across the overlap
the forward-backward filter's start-up transient at a block edge decays below 1e-10 of the signal (about 1e-4
across the 4 time constants trimmed at the ends of a run), so the blocks give the rows of one block to rounding.
"""

from __future__ import annotations

import numpy as np

from mfid.errors import DatasetError, MfidError
from mfid.io import Dataset
from mfid.signals import QDD_CUTOFF_HZ
from mfid.signals.filters import differentiate, lowpass
from mfid.io.dataset import TAU_HOLD_META
from mfid.signals.preprocess import TRIM_TIME_CONSTANTS, decimation_factor, sample_time

__all__ = ["FILTERING", "BLOCK_ROWS", "ESTIMATED_JACOBIAN_CONTROLLERS", "resolve_filtering", "regressor_filtered_rows"]

#: the filtering modes of the physical pipeline: "auto" (:func:`resolve_filtering`), filter the states, or the
#: regressor and torque together
FILTERING = ("auto", "states", "regressor")
#: controllers (metadata ``controller`` of ``mfid collect`` logs) whose torque chatters: the task-space laws on an
#: estimated Jacobian
ESTIMATED_JACOBIAN_CONTROLLERS = ("mfctc", "pid-jac")
#: rows per block of the blockwise filter (plus the overlap on each side)
BLOCK_ROWS = 20000
#: overlap of the blocks on each side, in time constants 1 / cutoff
OVERLAP_TIME_CONSTANTS = 16.0


def resolve_filtering(ds: Dataset, filtering: str, uses_currents: bool = False) -> tuple[str, str | None]:
    """(mode, reason): "auto" is "regressor" for a zero-order-hold torque log of an estimated-Jacobian controller
    (metadata ``controller`` in ESTIMATED_JACOBIAN_CONTROLLERS and ``tau_hold = "zoh"``: its torque chatters, which
    biases the states-filtered fit), else "states"; a given mode is returned as is.  ds : the dataset.  filtering :
    one of FILTERING.  uses_currents : the fit uses motor currents (then "auto" is "states").  Raises MfidError for
    another mode, or "regressor" with currents."""
    if filtering not in FILTERING:
        raise MfidError(f"unknown filtering {filtering!r}: expected one of {', '.join(FILTERING)}")
    if filtering == "regressor" and uses_currents:
        raise MfidError("filtering='regressor' fits torque logs; this log gives motor currents: use filtering='states'")
    if filtering != "auto":
        return filtering, None
    ctrl = ds.meta.get("controller")
    if not uses_currents and ctrl in ESTIMATED_JACOBIAN_CONTROLLERS and ds.meta.get(TAU_HOLD_META) == "zoh":
        return "regressor", (f"filtering='auto': regressor-level, the log's controller {ctrl!r} (estimated Jacobian) "
                             "makes the torque chatter, which biases a fit on filtered states")
    return "states", None


def _equation_states(q, qd, qdd, t, zoh: bool, step: float):
    """(q, qd, qdd) (M, n) of the M equations of one run and the rows of tau they pair with (qdd: the log's, or
    None)."""
    if zoh:
        qdd = np.diff(qd, axis=0) / np.diff(t)[:, None] if t is not None else np.diff(qd, axis=0) / step
        return 0.5 * (q[1:] + q[:-1]), 0.5 * (qd[1:] + qd[:-1]), qdd, slice(0, q.shape[0] - 1)
    if qdd is None:
        qdd = differentiate(qd, t if t is not None else np.arange(q.shape[0]) * step)
    return q, qd, qdd, slice(0, q.shape[0])


def regressor_filtered_rows(ds: Dataset, regressor, *, cutoff_hz: float = QDD_CUTOFF_HZ, dt: float | None = None,
                            decimate="auto"):
    """(Y (N, n, p), tau (N, n), rows (N,), notes): the kept rows of the regressor-level filtered equations.

    ds : the dataset (q, qd and tau needed; t or a sample time).  regressor : callable (q, qd, qdd) -> Y
    (M, n, p), e.g. :meth:`mfid.regressors.PhysicalRegressor.regressor`.  cutoff_hz : the Butterworth cutoff
    [Hz].  dt : sample time [s] for logs without t.  decimate : "auto" or an integer r >= 1.  rows are the
    dataset rows of the kept equations (interval starts for zero-order-hold logs).

    Raises DatasetError without velocities or a sample time, or when every run is too short to filter and trim.
    """
    if ds.qd is None:
        raise DatasetError("filtering='regressor' needs measured velocities qd_1..qd_n: use the default "
                           "filtering='states' (with derive='q' for position-only logs)")
    t, step = sample_time(ds, dt)
    if step is None:
        raise DatasetError("filtering='regressor' needs time stamps t or a sample time (dt argument or metadata)")
    zoh = ds.meta.get(TAU_HOLD_META) == "zoh"
    trim = int(np.ceil(TRIM_TIME_CONSTANTS / cutoff_hz / step))
    overlap = int(np.ceil(OVERLAP_TIME_CONSTANTS / cutoff_hz / step))
    r = decimation_factor(decimate, step, cutoff_hz)
    out_Y, out_tau, out_rows, dropped = [], [], [], 0
    for a, b in ds.segments():
        q, qd, tau = ds.q[a:b], ds.qd[a:b], ds.tau[a:b]
        qdd = None if ds.qdd is None else ds.qdd[a:b]
        tt = None if t is None else t[a:b]
        M = b - a - (1 if zoh else 0)
        keep = np.arange(trim, M - trim, r)  # equation indices kept in this run
        if keep.size == 0:
            dropped += 1
            continue
        for s in range(0, M, BLOCK_ROWS):
            want = keep[(keep >= s) & (keep < s + BLOCK_ROWS)]
            if want.size == 0:
                continue
            lo, hi = max(0, s - overlap), min(M, s + BLOCK_ROWS + overlap)
            hi_sample = hi + (1 if zoh else 0)
            qs, qds, qdds, pair = _equation_states(q[lo:hi_sample], qd[lo:hi_sample],
                                                   None if qdd is None else qdd[lo:hi_sample],
                                                   None if tt is None else tt[lo:hi_sample], zoh, step)
            Y = regressor(qs, qds, qdds)  # (m, n, p)
            m = Y.shape[0]
            Yf = lowpass(Y.reshape(m, -1), step, cutoff_hz).reshape(Y.shape)
            tf = lowpass(tau[lo:hi_sample][pair], step, cutoff_hz)
            out_Y.append(Yf[want - lo])
            out_tau.append(tf[want - lo])
            out_rows.append(a + want)
    if not out_Y:
        raise DatasetError(f"every run is too short for filtering='regressor' at {cutoff_hz:g} Hz: a run needs more "
                           f"than {2 * trim} samples ({2 * trim * step:g} s) to filter and trim")
    unit = ("hold interval (zero-order hold)" if zoh else
            "sample (qdd: the log's)" if ds.qdd is not None else "sample (qdd: central differences of qd)")
    notes = {"filtering": "regressor",
             "qdd": (f"regressor-level filtering: the equation of each {unit} "
                     f"from the raw samples, regressor and torque through one zero-phase Butterworth at "
                     f"{cutoff_hz:g} Hz, {TRIM_TIME_CONSTANTS:g} time constants trimmed per run, every {r}th row kept"),
             "decimation": f"regressor-level filtering, every {r}th row kept", "trimmed_samples": ds.N - sum(map(len, out_rows))}
    if dropped:
        notes["trajectories_dropped_too_short"] = dropped
    return np.concatenate(out_Y), np.concatenate(out_tau), np.concatenate(out_rows), notes

