"""Filtering and numerical differentiation of logs (no robot model here).

- `lowpass`: zero-phase Butterworth (:mod:`mfid.signals.butterworth`: scipy.signal's butter + sosfiltfilt in
  numpy), order 4 by default: the magnitude response is squared, the phase is zero.
- `decimate`: anti-aliasing filter and downsampling, the same for torques and regressor columns.
- `differentiate`: central differences d x / d t (second order inside, one-sided at the ends),
  on uniform or non-uniform time stamps (numpy.gradient).
"""

from __future__ import annotations

import numpy as np

from mfid.errors import DatasetError
from mfid.signals.butterworth import butter_lowpass_sos, sosfiltfilt

__all__ = ["lowpass", "differentiate", "accelerations", "decimate"]


def lowpass(x, dt: float, cutoff_hz: float, order: int = 4) -> np.ndarray:
    """Zero-phase Butterworth low-pass along time (forward-backward, second-order sections).

    Parameters
    ----------
    x : signal (N,) or (N, k).
    dt : sample time [s].
    cutoff_hz : cutoff in (0, Nyquist) [Hz].
    order : Butterworth order (the zero-phase result has twice the attenuation).

    Raises DatasetError for a cutoff outside (0, 0.5 / dt).
    """
    x = np.asarray(x, dtype=float)
    nyquist = 0.5 / dt
    if not 0 < cutoff_hz < nyquist:
        raise DatasetError(f"filter cutoff must be in (0, {nyquist:g}) Hz (the Nyquist rate), got {cutoff_hz} Hz")
    sos = butter_lowpass_sos(order, cutoff_hz / nyquist)
    padlen = 3 * (2 * len(sos) + 1)
    if x.shape[0] <= padlen:
        raise DatasetError(f"cannot filter {x.shape[0]} samples: need more than {padlen}")
    return sosfiltfilt(sos, x)


def differentiate(x, t) -> np.ndarray:
    """Central-difference derivative dx/dt (second-order one-sided at the ends), same shape as x.

    Parameters
    ----------
    x : signal (N,) or (N, k), N >= 3.
    t : time stamps (N,) [s] or a constant step dt [s].

    Raises DatasetError for fewer than 3 samples.
    """
    x = np.asarray(x, dtype=float)
    if x.shape[0] < 3:
        raise DatasetError(f"cannot differentiate {x.shape[0]} samples: need at least 3")
    spacing = t if np.ndim(t) == 0 else np.asarray(t, dtype=float)
    return np.gradient(x, spacing, axis=0, edge_order=2)


def accelerations(qd, t, cutoff_hz: float | None = None, order: int = 4):
    """qdd from qd: optional zero-phase Butterworth at cutoff_hz, then central differences.

    Parameters
    ----------
    qd : joint velocities (N, n) [rad/s].
    t : time stamps (N,) [s] or a constant step [s].
    cutoff_hz : Butterworth cutoff [Hz], or None for plain central differences.
    order : Butterworth order.

    Returns (qdd (N, n) [rad/s^2], description of the method as a string for metadata)."""
    qd = np.asarray(qd, dtype=float)
    t_arr = np.asarray(t, dtype=float)
    if cutoff_hz is None:
        return differentiate(qd, t_arr), "central differences of qd"
    dt = float(np.median(np.diff(t_arr))) if t_arr.ndim else float(t_arr)
    smooth = lowpass(qd, dt, cutoff_hz, order)
    return (differentiate(smooth, t_arr),
            f"central differences of qd after a zero-phase Butterworth low-pass, order {order}, {cutoff_hz:g} Hz")


def decimate(x, factor: int) -> np.ndarray:
    """Low-pass (order-8 Chebyshev type I, zero phase) and keep every `factor`-th sample of x (N, ...).

    Parameters
    ----------
    x : signal (N, ...).
    factor : integer >= 1 (1 returns x unchanged).

    Raises DatasetError for a bad factor.  Apply the same call to tau and to every regressor column (or to q, qd, qdd before building the
    regressor) so that both sides of tau = Y theta see the same filter (Gautier's parallel filtering)."""
    x = np.asarray(x, dtype=float)
    if not isinstance(factor, (int, np.integer)) or factor < 1:
        raise DatasetError(f"decimation factor must be an integer >= 1, got {factor!r}")
    if factor == 1:
        return x.copy()
    if x.shape[0] < 27 * factor:
        raise DatasetError(f"cannot decimate {x.shape[0]} samples by {factor}: need at least {27 * factor}")
    from scipy import signal  # lazy: importing scipy.signal costs more than filtering a long log

    return signal.decimate(x, int(factor), axis=0, zero_phase=True)
