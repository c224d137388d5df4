"""Log preprocessing: a :class:`~mfid.io.Dataset` in, the arrays (q, qd, qdd, tau) identification and
validation use out.

- accelerations: the dataset's qdd columns, or qd differentiated after a zero-phase Butterworth at
  ``QDD_CUTOFF_HZ`` (the one default cutoff of the toolkit), edge transients trimmed;
- the zero-order-hold alignment of held torques with central-difference accelerations
  (:func:`align_zero_order_hold`);
- parallel filtering and decimation (Gautier), :func:`decimation_factor`;
- position-only logs (``derive="q"``, asked for explicitly, or a dataset read with
  ``read_dataset(path, derive="q")``): q through the same zero-phase Butterworth at the cutoff, qd and
  qdd its central differences (:func:`derive_from_positions`).

Runs labelled by a ``trajectory`` column are processed one by one (no filter or difference crosses a
label change).
"""

from __future__ import annotations

import numpy as np

from mfid.errors import DatasetError, MfidError
from mfid.io.dataset import DERIVE_META, DERIVE_VALUES, TAU_HOLD_META, Dataset
from mfid.signals.filters import accelerations, differentiate, lowpass

__all__ = ["QDD_CUTOFF_HZ", "TRIM_TIME_CONSTANTS", "DECIMATION_BANDWIDTHS", "prepare", "prepare_rows",
           "decimation_factor", "align_zero_order_hold", "sample_time", "derive_from_positions", "DERIVE_VALUES",
           "derive_setting"]

#: default low-pass cutoff for accelerations of logs without qdd, and of parallel filtering [Hz]
QDD_CUTOFF_HZ = 10.0
#: trim this many filter time constants (1 / cutoff) at each end after filtering
TRIM_TIME_CONSTANTS = 4.0
#: decimate="auto" keeps a sample rate of this many times the filter cutoff
DECIMATION_BANDWIDTHS = 2.5

ZOH_NOTE = "zero-order-hold torque aligned with the central-difference qdd: (tau_(k-1) + tau_k) / 2"


def sample_time(ds: Dataset, dt: float | None = None) -> tuple[np.ndarray | None, float | None]:
    """(t, step): the dataset's time stamps t (N,) [s] or None, and the sample time [s].

    Parameters
    ----------
    ds : the dataset.
    dt : sample time [s] used when ds has no t (default: the metadata's ``dt``).

    The step is the median positive step of t (a trajectory label change may restart t), else ``dt``,
    else the metadata's ``dt``, else None.
    """
    if ds.t is not None:
        steps = np.diff(ds.t)
        steps = steps[steps > 0]
        return ds.t, float(np.median(steps)) if steps.size else None
    if dt is None:
        dt = ds.meta.get("dt")
    return None, None if dt is None else float(dt)


def derive_setting(ds: Dataset, derive=None) -> str | None:
    """The derivation asked for: ``derive`` if given, else the dataset's metadata ``derive`` (set by
    ``read_dataset(path, derive="q")`` for a position-only file), else None.

    Parameters
    ----------
    ds : the dataset.
    derive : None or one of ``DERIVE_VALUES`` (``"q"``).

    Raises DatasetError for another value.
    """
    if derive is None:
        derive = ds.meta.get(DERIVE_META)
    if derive is not None and derive not in DERIVE_VALUES:
        raise DatasetError(f"derive must be None or one of {', '.join(map(repr, DERIVE_VALUES))} (qd and qdd "
                           f"from q), got {derive!r}")
    return derive


def derive_from_positions(q, spacing, cutoff_hz: float):
    """(q_f, qd, qdd, description) from positions alone.

    Parameters
    ----------
    q : positions (N, n) [rad] of one run.
    spacing : time stamps (N,) [s] or the constant step [s].
    cutoff_hz : zero-phase Butterworth cutoff [Hz] (order 4; the same filter as qdd from qd).

    ``q_f = lowpass(q)``, ``qd = d q_f / dt`` and ``qdd = d qd / dt`` by central differences.  Raises
    DatasetError for a cutoff above Nyquist or a run too short to filter.
    """
    step = float(np.median(np.diff(spacing))) if np.ndim(spacing) else float(spacing)
    qf = lowpass(q, step, cutoff_hz)
    qd = differentiate(qf, spacing)
    return qf, qd, differentiate(qd, spacing), (
        f"qd and qdd derived from q: zero-phase Butterworth low-pass, order 4, {cutoff_hz:g} Hz, then central "
        "differences (the log's qd and qdd columns, if any, are not used)")


def align_zero_order_hold(tau: np.ndarray, runs) -> np.ndarray:
    """Torques held over each step, aligned with central-difference accelerations.

    Parameters
    ----------
    tau : torques (N, n) [N m], tau_k applied over [t_k, t_k + dt).
    runs : row ranges (a, b) of the runs (:meth:`mfid.io.Dataset.segments`).

    tau_k acts over [t_k, t_k + dt) while the central-difference qdd_k is the mean acceleration over
    [t_(k-1), t_(k+1)]: within each run (a, b) of ``runs``, tau_k is replaced by (tau_(k-1) + tau_k) / 2
    for k > a (row a has no predecessor and is left as is: callers drop it).  Returns a new array.
    """
    out = np.array(tau, dtype=float, copy=True)
    for a, b in runs:
        out[a + 1:b] = 0.5 * (tau[a:b - 1] + tau[a + 1:b])
    return out


def prepare(ds: Dataset, *, qdd_cutoff_hz: float = QDD_CUTOFF_HZ, dt: float | None = None, decimate=None,
            derive=None):
    """Arrays (q, qd, qdd, tau) (N, n) [rad, rad/s, rad/s^2, N m] for identification, and notes (dict)
    saying how qdd was got.  Parameters as :func:`prepare_rows`, which also returns the dataset rows kept.

    Parameters
    ----------
    ds : the dataset.
    qdd_cutoff_hz : Butterworth cutoff [Hz] (default ``QDD_CUTOFF_HZ``).
    dt : sample time [s] for logs without t.
    decimate : None, ``"auto"`` or an integer r (see :func:`prepare_rows`).
    derive : None or ``"q"``: qd and qdd derived from q (see :func:`prepare_rows`).
    """
    return prepare_rows(ds, qdd_cutoff_hz=qdd_cutoff_hz, dt=dt, decimate=decimate, derive=derive)[:5]


def decimation_factor(decimate, step: float, cutoff_hz: float) -> int:
    """Samples per kept sample.

    Parameters
    ----------
    decimate : ``"auto"`` = floor(f_s / (DECIMATION_BANDWIDTHS cutoff)), at least 1 (the kept rate stays
        above 2.5x the cutoff, so the filtered signals are not aliased); or the integer r >= 1 given.
    step : sample time [s].
    cutoff_hz : filter cutoff [Hz].

    Raises MfidError for anything else.
    """
    if isinstance(decimate, str) and decimate == "auto":
        return max(1, int(1.0 / (step * DECIMATION_BANDWIDTHS * cutoff_hz) + 1e-9))  # 1e-9: t's rounding
    if isinstance(decimate, bool) or not isinstance(decimate, (int, np.integer)) or decimate < 1:
        raise MfidError(f"decimate must be None, 'auto' or an integer >= 1, got {decimate!r}")
    return int(decimate)


def prepare_rows(ds: Dataset, *, qdd_cutoff_hz: float = QDD_CUTOFF_HZ, dt: float | None = None, decimate=None,
                 derive=None):
    """(q, qd, qdd, tau, notes, rows): :func:`prepare`'s arrays and the indices (N,) of the dataset
    rows they come from.

    Uses the dataset's qdd when present.  Otherwise qdd is differentiated from qd after a zero-phase
    Butterworth (order 4) at qdd_cutoff_hz, and TRIM_TIME_CONSTANTS / cutoff seconds are dropped at
    both ends, run by run when a ``trajectory`` column labels several runs (runs too short to filter
    are dropped and counted in the notes).  Needs time stamps `t`, or dt (argument or metadata) for
    logs without them.

    Zero-order-hold torques (metadata ``tau_hold = "zoh"``, written by ``mfid collect``) are aligned by
    :func:`align_zero_order_hold` and each run's first row dropped; without it the timing offset biases
    the fit.

    Parameters
    ----------
    ds : the dataset.
    qdd_cutoff_hz : Butterworth cutoff [Hz] (default ``QDD_CUTOFF_HZ``).
    dt : sample time [s] for logs without t (default: the metadata's ``dt``).
    decimate : None (default: as above), ``"auto"`` or an integer r: parallel filtering and decimation
        (Gautier): q, qd and tau all pass the same zero-phase Butterworth, qdd is differentiated from
        the filtered qd (the dataset's qdd columns are not used), and every r-th sample is kept
        ("auto": the kept rate is 2.5x the cutoff).  The filtered residuals of neighbouring samples
        are correlated, so without decimation the covariance of a fit is too optimistic.
    derive : None (default: the dataset's metadata ``derive``, set when a position-only file was read with
        ``read_dataset(path, derive="q")``) or ``"q"``: qd and qdd come from q alone
        (:func:`derive_from_positions`: q through the zero-phase Butterworth at qdd_cutoff_hz, then
        central differences; the filtered q is returned), the dataset's qd and qdd columns are not used,
        and ``notes["qd"]`` says so.  With decimation tau passes the same filter and every r-th sample is kept.

    Raises DatasetError when qdd must be differentiated and there is no sample time, when every run
    is too short to filter and trim, or for an unknown ``derive``.
    """
    derive = derive_setting(ds, derive)
    zoh = ds.meta.get(TAU_HOLD_META) == "zoh"
    q, qd, tau = ds.q, ds.qd, ds.tau
    runs = ds.segments()
    if zoh:
        tau = align_zero_order_hold(tau, runs)
    if ds.qdd is not None and decimate is None and derive is None:
        rows = np.concatenate([np.arange(a + 1 if zoh else a, b) for a, b in runs])
        notes = {"qdd": ds.meta.get("qdd", "from the dataset's qdd columns"), "trimmed_samples": ds.N - rows.size}
        return (*(x[rows] for x in (q, qd, ds.qdd, tau)), _tau_note(notes, zoh), rows)
    t, step = sample_time(ds, dt)
    if step is None:
        raise DatasetError(
            f"{ds.path or 'dataset'}: no {'qdd columns and no ' if ds.qdd is None else ''}time stamps: give the "
            "sample time (--dt SECONDS) so that qdd can be differentiated from qd"
        )
    r = 1 if decimate is None else decimation_factor(decimate, step, qdd_cutoff_hz)
    trim = int(np.ceil(TRIM_TIME_CONSTANTS / qdd_cutoff_hz / step))  # >= 1: row a (no tau_(a-1)) is dropped
    parts, rows, dropped, how = [], [], 0, None
    for a, b in runs:
        if b - a <= 2 * trim + 10:
            dropped += 1
            continue
        spacing = t[a:b] if t is not None else step
        seg = np.arange(trim, b - a - trim, r)
        if derive is not None:
            qf, vel, acc, how = derive_from_positions(q[a:b], spacing, qdd_cutoff_hz)
            taus = tau[a:b] if decimate is None else lowpass(tau[a:b], step, qdd_cutoff_hz)
            parts.append((qf[seg], vel[seg], acc[seg], taus[seg]))
            rows.append(a + seg)
            continue
        acc, how = accelerations(qd[a:b], spacing, cutoff_hz=qdd_cutoff_hz)
        if decimate is None:
            parts.append((q[a:b][seg], qd[a:b][seg], acc[seg], tau[a:b][seg]))
        else:
            filt = [lowpass(x[a:b], step, qdd_cutoff_hz)[seg] for x in (q, qd, tau)]
            parts.append((filt[0], filt[1], acc[seg], filt[2]))
        rows.append(a + seg)
    if not parts:
        what = f"{ds.N} samples are" if len(runs) == 1 else f"all {len(runs)} trajectories are"
        raise DatasetError(f"{ds.path or 'dataset'}: {what} too few to filter and trim {trim} samples at each "
                           "end: record a longer log or raise the cutoff")
    q, qd, qdd, tau = (np.concatenate(x) for x in zip(*parts))
    rows = np.concatenate(rows)
    spanned = sum(b - a - 2 * trim for a, b in runs if b - a > 2 * trim + 10)  # kept runs, before decimation
    notes = {"qdd": how, "trimmed_samples": ds.N - spanned}
    if derive is not None:
        notes["qd"] = how
    if decimate is not None:
        notes["decimation"] = (f"parallel filtering: q, qd and tau through the same zero-phase Butterworth at "
                               f"{qdd_cutoff_hz:g} Hz, every {r}-th sample kept")
    if len(runs) > 1:
        notes["trajectories"] = len(runs)
        notes["trajectories_dropped_too_short"] = dropped
    return q, qd, qdd, tau, _tau_note(notes, zoh), rows


def _tau_note(notes: dict, zoh: bool) -> dict:
    if zoh:
        notes["tau"] = ZOH_NOTE
    return notes
