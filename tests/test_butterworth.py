"""The numpy Butterworth low-pass (mfid.signals.butterworth) against scipy.signal: the same sections, the same
zero-phase filtering to round-off, for every order and cutoff the CLI can ask."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from mfid.signals import lowpass
from mfid.signals.butterworth import butter_lowpass_sos, pad_length, sosfiltfilt

FILTER_TOL = 1e-12  # relative to the signal's range: round-off of the block products against the recursion


@pytest.mark.parametrize("order", range(1, 11))
def test_sections_are_scipys(order):
    for wn in (1e-3, 0.02, 0.1, 0.3, 0.5, 0.7, 0.9, 0.999):
        assert np.array_equal(butter_lowpass_sos(order, wn), signal.butter(order, wn, output="sos"))


@pytest.mark.parametrize("order, wn, shape", [(4, 0.02, (20544, 7)), (1, 0.1, (300,)), (3, 0.05, (1000, 2)),
                                              (6, 0.4, (97, 3)), (2, 0.9, (5000, 1))])
def test_filtering_is_scipys(order, wn, shape):
    rng = np.random.default_rng(order)
    x = np.cumsum(rng.normal(size=shape), axis=0) + 5.0
    sos = signal.butter(order, wn, output="sos")
    ref = signal.sosfiltfilt(sos, x, axis=0)
    got = sosfiltfilt(sos, x)
    assert got.shape == x.shape
    assert np.max(np.abs(got - ref)) <= FILTER_TOL * np.max(np.abs(ref))


def test_pad_length_and_short_signals():
    assert pad_length(signal.butter(4, 0.1, output="sos")) == 15
    assert pad_length(signal.butter(3, 0.1, output="sos")) == 12  # a first-order section needs fewer
    sos = butter_lowpass_sos(4, 0.1)
    with pytest.raises(ValueError, match="greater than the pad length, which is 15"):
        sosfiltfilt(sos, np.ones(15))
    with pytest.raises(ValueError, match="order >= 1 and 0 < wn < 1"):
        butter_lowpass_sos(4, 1.0)


def test_lowpass_passes_dc_and_a_slow_sine_and_stops_a_fast_one():
    t = np.arange(4000) * 1e-3
    slow, fast = np.sin(2 * np.pi * 0.5 * t), np.sin(2 * np.pi * 200 * t)
    y = lowpass(np.column_stack([slow + fast, np.full_like(t, 3.0)]), 1e-3, 10.0)
    inner = slice(200, -200)
    assert np.max(np.abs(y[inner, 0] - slow[inner])) < 1e-3
    assert np.max(np.abs(y[:, 1] - 3.0)) < 1e-12  # steady-state start: a constant stays constant
