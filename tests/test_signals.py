"""Signal processing and import: filters, derivatives, decimation, external tables (unit checks:
tests/test_units_check.py)."""

import numpy as np
import pandas as pd
import pytest

import mfid
from mfid.io import import_table
from mfid.signals import accelerations, decimate, differentiate, lowpass

DERIV_TOL = 1e-5  # relative, central differences of a smooth signal at 1 kHz
FILTER_TOL = 1e-3  # relative, zero-phase low-pass of a signal far below the cutoff
DECIMATE_TOL = 2e-2  # relative: scipy's order-8 Chebyshev I has a 0.05 dB (0.6 %) passband ripple


def _signal(N=5000, dt=1e-3):
    t = np.arange(N) * dt
    return t, np.column_stack([np.sin(2 * t), np.cos(0.7 * t)])


def test_differentiate_and_zero_phase_lowpass():
    t, x = _signal()
    dx = np.column_stack([2 * np.cos(2 * t), -0.7 * np.sin(0.7 * t)])
    assert np.linalg.norm(differentiate(x, t) - dx) / np.linalg.norm(dx) < DERIV_TOL
    assert np.linalg.norm(differentiate(x, 1e-3) - dx) / np.linalg.norm(dx) < DERIV_TOL
    y = lowpass(x, 1e-3, 10.0)
    inner = slice(500, -500)  # edge transients
    assert np.linalg.norm(y[inner] - x[inner]) / np.linalg.norm(x[inner]) < FILTER_TOL  # no lag: zero phase
    rng = np.random.default_rng(0)
    noisy = x + 0.01 * rng.standard_normal(x.shape)
    assert np.std(lowpass(noisy, 1e-3, 10.0)[inner] - x[inner]) < 0.002


def test_accelerations_state_the_filter():
    t, x = _signal()
    qdd, how = accelerations(x, t, cutoff_hz=10.0)
    assert "Butterworth" in how and "10 Hz" in how
    assert accelerations(x, t)[1] == "central differences of qd"


def test_decimate():
    t, x = _signal(6000)
    y = decimate(x, 5)
    assert y.shape == (1200, 2)
    assert np.linalg.norm(y[50:-50] - x[::5][50:-50]) / np.linalg.norm(x[::5][50:-50]) < DECIMATE_TOL
    with pytest.raises(mfid.DatasetError, match="factor"):
        decimate(x, 0)


def test_bad_filter_settings():
    t, x = _signal()
    with pytest.raises(mfid.DatasetError, match="Nyquist"):
        lowpass(x, 1e-3, 600.0)
    with pytest.raises(mfid.DatasetError, match="need more than"):
        lowpass(x[:10], 1e-3, 10.0)


def test_import_table_with_mapping_and_scale(tmp_path):
    t, q = _signal(200)
    frame = pd.DataFrame({"time_ms": t * 1000, "pos0": np.degrees(q[:, 0]), "pos1": np.degrees(q[:, 1]),
                          "vel0": q[:, 0], "vel1": q[:, 1], "eff0": q[:, 0], "eff1": q[:, 1]})
    path = tmp_path / "ext.csv"
    frame.to_csv(path, index=False)
    ds = import_table(path, {"t": "time_ms", "q": "pos{j}", "qd": "vel{j}", "tau": "eff{j}"},
                      scale={"t": 1e-3, "q": np.pi / 180}, meta={"source": "real"})
    assert ds.n == 2 and np.allclose(ds.q, q) and np.allclose(ds.t, t)
    assert ds.meta["source"] == "real" and ds.meta["column_mapping"]["q_1"] == "pos0"
    with pytest.raises(mfid.DatasetError, match="not found"):
        import_table(path, {"q_1": "nosuch", "qd_1": "vel0", "tau_1": "eff0"})
