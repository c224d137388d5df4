"""Online task-space Jacobian estimation from measured joint and end-effector positions.

The estimators see only measured ``q`` (n,) [rad] and ``x`` (m,) [m]; each step forms the pair
``dq_k = q_k - q_(k-L)``, ``dx_k = x_k - x_(k-L)`` (``dx ~ J dq``; lag L = 1 by default, as in
the paper).

**Windowed weighted Tikhonov least squares** (the seed paper's eqs. 3-4), over the last ``W``
pairs (default 8) with weights ``w_i`` rising linearly from 0.5 (oldest) to 1.5 (newest)::

    J_k = argmin_J  sum_i w_i ||dx_i - J dq_i||^2 + mu ||J - J_(k-1)||_F^2
        = (mu J_(k-1) + DX^T W DQ) (mu I + DQ^T W DQ)^-1                      (m, n)

``mu`` [rad^2] is the Tikhonov weight, an absolute joint-displacement scale squared: directions
that the window excites with ``sum_i w_i (dq_i . u)^2 >> mu`` follow the data; the others keep
the previous estimate.  Broyden's rank-one secant update (window 1, no weights) and RLS
(infinite window, exponential weights) are its special cases.

**Broyden** (Jägersand; Hosoda and Asada), the peer::

    J_k = J_(k-1) + gain (dx_k - J_(k-1) dq_k) dq_k^T / (dq_k^T dq_k + mu)

The window's pairs need directions: along a path ``dq`` is nearly collinear, so the command gets
low-amplitude, high-frequency perturbation torques (:class:`PerturbationTorque`, a sum of
sinusoids at a distinct frequency per joint) that make every joint direction visible within a
few milliseconds.

Raises :class:`ControlError` for bad settings or shapes.
"""

from __future__ import annotations

import math

import numpy as np

from mfid.control import _kernels
from mfid.errors import ControlError

__all__ = [
    "ControlError",
    "WindowedJacobianEstimator",
    "BroydenJacobianEstimator",
    "PerturbationTorque",
    "jacobian_relative_error",
    "linear_weights",
    "inv_spd",
]




def _positive_int(value, name: str, minimum: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or int(value) < minimum:
        raise ControlError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def _nonneg_float(value, name: str, strict: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ControlError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v) or v < 0 or (strict and v == 0):
        raise ControlError(f"{name} must be a finite number {'>' if strict else '>='} 0, got {value!r}")
    return v


def _initial_jacobian(J0, m: int, n: int) -> np.ndarray:
    if J0 is None:
        return np.zeros((m, n))
    J = np.array(J0, dtype=float)
    if J.shape != (m, n) or not np.isfinite(J).all():
        raise ControlError(f"initial Jacobian J0 must be a finite ({m}, {n}) array, got shape {J.shape}")
    return J


def linear_weights(window: int, first: float = 0.5, last: float = 1.5) -> np.ndarray:
    """Window weights (window,), oldest first, rising linearly from ``first`` to ``last``."""
    window = _positive_int(window, "window")
    if window == 1:
        return np.array([float(last)])
    return np.linspace(float(first), float(last), window)


def jacobian_relative_error(J_est, J_true) -> float:
    """Relative Frobenius error ``||J_est - J_true||_F / ||J_true||_F`` (dimensionless).

    J_est, J_true : (m, n) estimated and true Jacobians (any matching shape)."""
    J_est = np.asarray(J_est, dtype=float)
    J_true = np.asarray(J_true, dtype=float)
    return float(np.linalg.norm(J_est - J_true) / np.linalg.norm(J_true))


class _PairEstimator:
    """Common state: the last ``lag`` measurements, pair formation, the estimate J (m, n)."""

    def __init__(self, m: int, n: int, J0, lag: int = 1):
        self.m = _positive_int(m, "m (task dimension)")
        self.n = _positive_int(n, "n (joints)")
        self.lag = _positive_int(lag, "lag")
        self._J0 = _initial_jacobian(J0, self.m, self.n)
        self.reset()

    def reset(self, J0=None):
        """Forget the data; start again from ``J0`` (default: the constructor's, zeros if none).  The
        arrays (J, the ring of measurements, the counters) are refilled in place once allocated, so a
        compiled caller holding them (:attr:`WindowedJacobianEstimator.kernel_args`) stays valid."""
        J0 = self._J0 if J0 is None else _initial_jacobian(J0, self.m, self.n)
        if getattr(self, "_count", None) is None:
            self._allocate()
        self.J[...] = J0
        self._Qh[...] = 0.0
        self._Xh[...] = 0.0
        self._count[_kernels.WIN_SEEN] = self._count[_kernels.WIN_UPDATES] = 0
        return self

    def _allocate(self):
        """J (m, n), the ring of the last ``lag`` measurements Qh (lag, n), Xh (lag, m) and the counters."""
        self.J = np.zeros((self.m, self.n))
        self._Qh = np.zeros((self.lag, self.n))
        self._Xh = np.zeros((self.lag, self.m))
        self._count = np.zeros(_kernels.WIN_COUNT, dtype=np.int64)

    @property
    def _seen(self) -> int:
        return int(self._count[_kernels.WIN_SEEN])

    @_seen.setter
    def _seen(self, value: int):
        self._count[_kernels.WIN_SEEN] = value

    @property
    def n_updates(self) -> int:
        """Updates of J so far (every call after the first)."""
        return int(self._count[_kernels.WIN_UPDATES])

    @n_updates.setter
    def n_updates(self, value: int):
        self._count[_kernels.WIN_UPDATES] = value

    def _pair(self, q, x):
        """(dq, dx) between this measurement and the one ``lag`` steps back (the oldest one while
        fewer are stored), or None on the first call."""
        if self._seen == 0:
            q = np.asarray(q, dtype=float)
            x = np.asarray(x, dtype=float)
            if q.shape != (self.n,) or x.shape != (self.m,):
                raise ControlError(f"estimator expects q of shape ({self.n},) and x of shape ({self.m},), "
                                   f"got {q.shape} and {x.shape}")
            self._Qh[:] = q
            self._Xh[:] = x
            self._seen = 1
            return None
        i = self._seen % self.lag
        dq = q - self._Qh[i]
        dx = x - self._Xh[i]
        self._Qh[i] = q
        self._Xh[i] = x
        self._seen += 1
        return dq, dx


class WindowedJacobianEstimator(_PairEstimator):
    """Windowed weighted Tikhonov least squares (module docstring, the paper's eqs. 3-4).

    m, n : task dimension and joints.  window : pairs W (default 8).  weights : (first, last)
    of the linear ramp, oldest to newest (default (0.5, 1.5)), or an explicit (W,) array.
    mu : Tikhonov weight [rad^2] toward the previous estimate (default 1e-12, i.e. 1 urad of
    joint displacement; raise it with noisy q/x).  lag : steps between the two samples of a pair
    (default 1, the paper's consecutive samples; with measurement noise a lag of ~10 raises the
    signal tenfold at the same noise).  q_noise : std of the q measurement noise [rad] for
    bias compensation (errors in dq shrink the estimate: ``DQ^T W DQ`` is reduced by its expected
    noise part ``sum(w) 2 q_noise^2 I``; keep ``mu`` above that amount).  J0 : (m, n) initial
    estimate (default zeros).

    ``update(q, x)`` returns the estimate J (m, n) [m/rad] (the live array: copy it to keep it).
    Per step: one compiled call (:func:`mfid.control._kernels.windowed_jacobian_update`) on
    preallocated buffers (:attr:`kernel_args`, which the task-space PID fuses into its own step).
    """

    def __init__(self, m: int, n: int, *, window: int = 8, weights=(0.5, 1.5), mu: float = 1e-12, lag: int = 1,
                 q_noise: float = 0.0, J0=None):
        window = _positive_int(window, "window")
        if isinstance(weights, tuple) and len(weights) == 2:
            w = linear_weights(window, *weights)
        else:
            w = np.array(weights, dtype=float)
        if w.shape != (window,) or not np.isfinite(w).all() or np.any(w < 0) or not w.sum() > 0:
            raise ControlError(f"weights must be (first, last) or {window} finite non-negative numbers, "
                               f"not all zero; got {weights!r}")
        self.window = window
        self.weights = w
        self.mu = _nonneg_float(mu, "mu (Tikhonov weight)", strict=True)
        self.q_noise = _nonneg_float(q_noise, "q_noise (std of the q measurement noise, rad)")
        super().__init__(m, n, J0, lag)

    def _allocate(self):
        """One float64 buffer holding the whole state (:func:`mfid.control._kernels.window_views`: pairs D
        (W, n + m), weights, the rings Qh, Xh, [diag, mu], J, scratch) and the int64 counters [seen, updates,
        W, lag, m, n]; the attributes are views of it."""
        W, lag, m, n = self.window, self.lag, self.m, self.n
        self._count = np.array([0, 0, W, lag, m, n], dtype=np.int64)
        self._buf = np.zeros(_kernels.window_size(self._count))
        self._D, w, self._Qh, self._Xh, self._par, self.J, self._work = _kernels.window_views(self._buf, self._count)
        w[:] = self.weights
        self.weights = w

    def reset(self, J0=None):
        super().reset(J0)
        self._D[...] = 0.0  # one pair [dq, dx] per row, oldest first; rows not yet filled are zero
        # [mu minus the bias compensation, mu]
        self._par[:] = (self.mu - 2.0 * self.q_noise**2 * self.weights.sum(), self.mu)
        return self

    @property
    def kernel_args(self) -> tuple:
        """``(buffer, count)``: the state of :func:`mfid.control._kernels.windowed_jacobian_update` (J is a
        view of the buffer), for a fused compiled caller; valid until the next reset (which refills it in
        place)."""
        return self._buf, self._count

    def update(self, q, x) -> np.ndarray:
        """Add the pair from ``lag`` calls ago to this one (q (n,) rad, x (m,) m); return J (m, n).
        The first call checks shapes; later ones expect float64 arrays (a wrong size raises)."""
        if self._seen == 0:
            self._pair(q, x)
            return self.J
        _kernels.windowed_jacobian_update(self._buf, self._count, q, x)
        return self.J


class BroydenJacobianEstimator(_PairEstimator):
    """Broyden's rank-one secant update (module docstring), the peer of the windowed estimator.

    gain in (0, 2) (default 1: the new pair is matched exactly when mu = 0); mu [rad^2]
    regularizes tiny steps (default 1e-12); lag, J0 (the (m, n) initial estimate) as in
    :class:`WindowedJacobianEstimator`.  ``update(q, x)`` returns J (m, n) (live array).
    Raises ControlError for a gain outside (0, 2), mu <= 0 or bad shapes.
    """

    def __init__(self, m: int, n: int, *, gain: float = 1.0, mu: float = 1e-12, lag: int = 1, J0=None):
        gain = _nonneg_float(gain, "gain", strict=True)
        if not gain < 2.0:
            raise ControlError(f"Broyden gain must lie in (0, 2) for a contracting update, got {gain}")
        self.gain = gain
        self.mu = _nonneg_float(mu, "mu", strict=True)
        super().__init__(m, n, J0, lag)

    def update(self, q, x) -> np.ndarray:
        """Rank-one update with the pair from the previous call; return J (m, n)."""
        pair = self._pair(q, x)
        if pair is None:
            return self.J
        dq, dx = pair
        r = dx - self.J @ dq
        self.J += np.multiply.outer(r, dq * (self.gain / (dq @ dq + self.mu)))
        self.n_updates += 1
        return self.J


def inv_spd(A: np.ndarray) -> np.ndarray:
    """Inverse (k, k) of a small symmetric positive definite matrix A (k, k): closed form up to
    3 x 3 (from the upper triangle), LAPACK above (:func:`mfid.control._kernels.spd_inverse`)."""
    A = np.ascontiguousarray(A, dtype=float)
    out = np.empty_like(A)
    _kernels.spd_inverse(A, out)
    return out


class PerturbationTorque:
    """Low-amplitude, high-frequency probing torque for Jacobian estimation and RLS excitation.

        tau_p,j(t) = a_j sin(2 pi f_j t + phi_j)        [N m]

    amplitude : (n,) or scalar a_j [N m].  frequencies : (n,) f_j [Hz]; default spread evenly
    over ``band`` (default 40..80 Hz, distinct per joint so the window sees every direction).
    phases : (n,) [rad]; default drawn from ``seed``.  Callable: ``tau_p(t) -> (n,)``.
    """

    def __init__(self, n: int, amplitude, *, frequencies=None, band=(40.0, 80.0), phases=None, seed: int = 0):
        self.n = _positive_int(n, "n")
        a = np.broadcast_to(np.asarray(amplitude, dtype=float), (self.n,)).copy()
        if not np.isfinite(a).all() or np.any(a < 0):
            raise ControlError(f"perturbation amplitude must be finite and >= 0 N m, got {amplitude!r}")
        self.amplitude = a
        if frequencies is None:
            lo, hi = (float(b) for b in band)
            if not 0 < lo <= hi:
                raise ControlError(f"perturbation band must be 0 < low <= high [Hz], got {band!r}")
            # spread over the band; irrational-ish offsets keep the joints from phase locking
            f = lo + (hi - lo) * (np.arange(self.n) + 0.5) / self.n
            f = f * (1.0 + 0.013 * np.sqrt(np.arange(1, self.n + 1)))
        else:
            f = np.broadcast_to(np.asarray(frequencies, dtype=float), (self.n,)).copy()
        if not np.isfinite(f).all() or np.any(f <= 0):
            raise ControlError(f"perturbation frequencies must be > 0 Hz, got {frequencies!r}")
        self.frequencies = f
        self._omega = 2 * np.pi * f
        if phases is None:
            phases = np.random.default_rng(seed).uniform(0, 2 * np.pi, self.n)
        self.phases = np.broadcast_to(np.asarray(phases, dtype=float), (self.n,)).copy()

    def __call__(self, t: float) -> np.ndarray:
        """Torque (n,) [N m] at time t [s] (a fresh array)."""
        tau = np.zeros(self.n)
        _kernels.add_sinusoids(tau, self._omega, self.phases, self.amplitude, float(t))
        return tau
