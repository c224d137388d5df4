"""Zero-phase Butterworth low-pass in numpy: the filter design of ``scipy.signal.butter(order, wn,
output="sos")`` and the forward-backward filtering of ``scipy.signal.sosfiltfilt(sos, x, axis=0)`` (odd
extension, steady-state initial conditions), the same filter to round-off without importing scipy.signal
(whose import costs more than filtering a long log).

Design (digital, normalised cutoff ``wn`` = cutoff / Nyquist in (0, 1)): analog prototype poles
p_k = -exp(i pi (2k - N + 1) / (2N)), k = 0..N-1, scaled by the pre-warped cutoff w = 4 tan(pi wn / 2), mapped
by the bilinear transform z = (4 + s) / (4 - s) (all N zeros at z = -1, gain w^N / prod(4 - p_k)); second-order
sections b = (1, 2, 1), a = (1, -2 Re p, |p|^2) per conjugate pair (b = (1, 1, 0), a = (1, -p, 0) for the
real pole of an odd order), ordered by the pole's distance to the unit circle, farthest first, the gain on the
first section (scipy's ``zpk2sos`` order).

Filtering: each section is direct form II transposed; the cascade is one linear system with state s (2 per
section), y_k = C s_k + D x_k, s_(k+1) = A s_k + B x_k, run over blocks of L samples as matrix products,
Y = O s_0 + T X and s_L = A^L s_0 + G X (O = [C A^l], T the lower-triangular Toeplitz matrix of the impulse
response h_0 = D, h_l = C A^(l-1) B, G = [A^(L-1-l) B]), all channels at once.
"""

from __future__ import annotations

import numpy as np

__all__ = ["butter_lowpass_sos", "sosfiltfilt", "pad_length"]

#: samples per block of the state-space filtering
BLOCK = 64


def butter_lowpass_sos(order: int, wn: float) -> np.ndarray:
    """Second-order sections (S, 6) ``[b0, b1, b2, 1, a1, a2]`` of the digital Butterworth low-pass of
    ``order`` >= 1 at the normalised cutoff ``wn`` in (0, 1) (a fraction of the Nyquist rate), S = ceil(order / 2).
    Raises ValueError for an order below 1 or a cutoff outside (0, 1)."""
    order = int(order)
    if order < 1 or not 0.0 < wn < 1.0:
        raise ValueError(f"Butterworth low-pass needs order >= 1 and 0 < wn < 1, got order {order}, wn {wn}")
    warped = 2 * 2.0 * np.tan(np.pi * wn / 2.0)
    analog = warped * -np.exp(1j * np.pi * np.arange(-order + 1, order, 2) / (2 * order))
    gain = warped**order * np.real(1.0 / np.prod(4.0 - analog))
    digital = (4.0 + analog) / (4.0 - analog)
    poles = [complex(p) for p in digital if p.imag > 1e-12 * abs(p)]  # one of each conjugate pair
    poles += [p.real for p in digital if abs(p.imag) <= 1e-12 * abs(p)] + [0.0] * (order % 2)
    zeros = [-1.0] * order + [0.0] * (order % 2)
    sos = []
    while poles:  # scipy's zpk2sos "nearest" pairing; the pole nearest the unit circle goes last
        p1 = poles.pop(int(np.argmin([abs(1.0 - abs(p)) for p in poles])))
        reals = [p for p in poles if isinstance(p, float)]
        if isinstance(p1, float):  # a real pole pairs with the real pole nearest the unit circle
            p2 = poles.pop(poles.index(min(reals, key=lambda p: abs(1.0 - abs(p))))) if reals else 0.0
            a = [1.0, -(p1 + p2), p1 * p2]
        else:
            a = [1.0, -(p1 + p1.conjugate()).real, (p1 * p1.conjugate()).real]
        z1 = zeros.pop(int(np.argmin([abs(z - p1) for z in zeros])))
        z2 = zeros.pop(int(np.argmin([abs(z - p1) for z in zeros]))) if reals or not isinstance(p1, float) else 0.0
        sos.insert(0, [1.0, -(z1 + z2), z1 * z2, *a])
    sos = np.array(sos)
    sos[0, :3] *= gain
    return sos


def pad_length(sos: np.ndarray) -> int:
    """Samples of odd extension at each end of a filtering by ``sos`` (S, 6) (scipy's default: 3 (2 S + 1),
    less 3 when a section is of first order)."""
    taps = 2 * len(sos) + 1 - min(int(np.sum(sos[:, 2] == 0)), int(np.sum(sos[:, 5] == 0)))
    return 3 * taps


def _state_space(sos: np.ndarray):
    """(A, B, C, D) of the cascade of direct-form-II-transposed sections, state [z0, z1] per section."""
    S = len(sos)

    def step(state, x):
        state, u = state.copy(), x
        for j, (b0, b1, b2, _, a1, a2) in enumerate(sos):
            y = b0 * u + state[2 * j]
            state[2 * j] = b1 * u - a1 * y + state[2 * j + 1]
            state[2 * j + 1] = b2 * u - a2 * y
            u = y
        return state, u

    cols = [step(e, 0.0) for e in np.eye(2 * S)]
    A = np.column_stack([c[0] for c in cols])
    C = np.array([c[1] for c in cols])
    B, D = step(np.zeros(2 * S), 1.0)
    return A, B, C, D


def _steady_state(sos: np.ndarray) -> np.ndarray:
    """Initial state (2 S,) of a unit step's steady state (``scipy.signal.sosfilt_zi``)."""
    zi, scale = np.empty((len(sos), 2)), 1.0
    for j, (b0, b1, b2, _, a1, a2) in enumerate(sos):
        B0, B1 = b1 - a1 * b0, b2 - a2 * b0  # lfilter_zi: (I - companion(a)^T) z = b[1:] - a[1:] b0
        z0 = (B0 + B1) / (1.0 + a1 + a2)
        zi[j] = scale * z0, scale * (B1 - a2 * z0)
        scale *= (b0 + b1 + b2) / (1.0 + a1 + a2)
    return zi.reshape(-1)


class _BlockFilter:
    """The cascade ``sos`` as block matrices for blocks of ``L`` samples (module docstring)."""

    def __init__(self, sos: np.ndarray, L: int):
        A, B, C, D = _state_space(sos)
        n = A.shape[0]
        powers = np.empty((L + 1, n, n))  # A^0 .. A^L
        powers[0] = np.eye(n)
        for l in range(L):
            powers[l + 1] = A @ powers[l]
        self.O = C @ powers[:L]  # (L, n): row l = C A^l
        h = np.concatenate([[D], self.O[:-1] @ B])  # h_0 = D, h_l = C A^(l-1) B
        lag = np.subtract.outer(np.arange(L), np.arange(L))
        self.T = np.where(lag >= 0, h[np.clip(lag, 0, None)], 0.0)
        self.G = (powers[L - 1::-1] @ B).T  # (n, L): column l = A^(L-1-l) B
        self.AL = powers[L]
        self.L = L

    def run(self, x: np.ndarray, s0: np.ndarray) -> np.ndarray:
        """y (N, k) of x (N, k) from the initial states s0 (n, k)."""
        N, L = x.shape[0], self.L
        blocks = -(-N // L)
        X = np.zeros((blocks * L, x.shape[1]))
        X[:N] = x
        Y = np.empty_like(X)
        s = s0
        for i in range(blocks):
            xb = X[i * L:(i + 1) * L]
            Y[i * L:(i + 1) * L] = self.O @ s + self.T @ xb
            s = self.AL @ s + self.G @ xb
        return Y[:N]


def sosfiltfilt(sos: np.ndarray, x) -> np.ndarray:
    """Forward-backward filtering of x (N,) or (N, k) along axis 0 by the sections ``sos`` (S, 6), as
    ``scipy.signal.sosfiltfilt(sos, x, axis=0)``: odd extension by :func:`pad_length` samples at each end,
    each pass started at the steady state of its first sample.  Raises ValueError unless N > pad_length."""
    x = np.asarray(x, dtype=float)
    edge = pad_length(sos)
    if x.shape[0] <= edge:
        raise ValueError(f"the length of the input must be greater than the pad length, which is {edge}")
    flat = x.reshape(x.shape[0], -1)
    ext = np.concatenate([2 * flat[:1] - flat[edge:0:-1], flat, 2 * flat[-1:] - flat[-2:-edge - 2:-1]])
    filt = _BlockFilter(np.asarray(sos, dtype=float), min(BLOCK, ext.shape[0]))
    zi = _steady_state(sos)[:, None]
    y = filt.run(ext, zi * ext[:1])
    y = filt.run(y[::-1], zi * y[-1:])[::-1]
    return y[edge:-edge].reshape(x.shape)
