"""Excitation trajectories: finite Fourier series (Swevers, Ganseman, Tukel, De Schutter, Van Brussel 1997).

    q_j(t)   = q0_j + sum_l  a_lj / (l wf) sin(l wf t) - b_lj / (l wf) cos(l wf t)
    qd_j(t)  =        sum_l  a_lj cos(l wf t) + b_lj sin(l wf t)
    qdd_j(t) =        sum_l -a_lj l wf sin(l wf t) + b_lj l wf cos(l wf t)

l = 1..L harmonics, wf = 2 pi f_base [rad/s]; the trajectory is periodic with period 1 / f_base.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mfid.errors import MfidError

__all__ = ["FourierTrajectory", "random_fourier_trajectory"]


@dataclass(frozen=True)
class FourierTrajectory:
    """A finite Fourier series per joint: q0 (n,) [rad], a, b (L, n) [rad/s], wf [rad/s]."""

    q0: np.ndarray
    a: np.ndarray
    b: np.ndarray
    wf: float

    @property
    def n(self) -> int:
        return self.q0.shape[0]

    @property
    def period(self) -> float:
        """Period 2 pi / wf [s]."""
        return 2 * np.pi / self.wf

    def _harmonics(self, t):
        t = np.atleast_1d(np.asarray(t, dtype=float))
        lw = self.wf * np.arange(1, self.a.shape[0] + 1)  # (L,)
        arg = t[:, None] * lw[None, :]  # (N, L)
        return np.sin(arg), np.cos(arg), lw

    def evaluate(self, t):
        """q, qd, qdd at times t (N,) -> three (N, n) arrays (a scalar t gives (n,) arrays)."""
        scalar = np.ndim(t) == 0
        s, c, lw = self._harmonics(t)
        q = self.q0 + (s / lw) @ self.a - (c / lw) @ self.b
        qd = c @ self.a + s @ self.b
        qdd = (-s * lw) @ self.a + (c * lw) @ self.b
        if scalar:
            return q[0], qd[0], qdd[0]
        return q, qd, qdd

    def scaled(self, factors) -> "FourierTrajectory":
        """The same trajectory with joint j's oscillation scaled by factors[j] (q0 unchanged)."""
        f = np.asarray(factors, dtype=float)
        return FourierTrajectory(self.q0, self.a * f, self.b * f, self.wf)

    def to_dict(self) -> dict:
        return {"q0": self.q0.tolist(), "a": self.a.tolist(), "b": self.b.tolist(), "wf": self.wf}

    @classmethod
    def from_dict(cls, d: dict) -> "FourierTrajectory":
        return cls(np.asarray(d["q0"], float), np.asarray(d["a"], float), np.asarray(d["b"], float), float(d["wf"]))


def random_fourier_trajectory(
    lower,
    upper,
    velocity_limit,
    *,
    rng: np.random.Generator,
    harmonics: int = 5,
    f_base: float = 0.1,
    margin: float = 0.8,
    max_range: float = np.pi,
    acceleration_limit=None,
    grid: int = 2000,
) -> FourierTrajectory:
    """A random Fourier trajectory scaled to respect joint limits.

    lower, upper (n,) [rad]: position limits (+-inf where unlimited); the usable half range per joint
    is min((upper - lower) / 2, max_range) around the middle (0 where unlimited), times `margin`.
    velocity_limit (n,) [rad/s] and the optional acceleration_limit (n,) [rad/s^2] are met with the same
    margin.  Coefficients a, b ~ N(0, 1), then each joint is scaled to the tightest of its limits,
    checked on `grid` points of one period.

    rng : numpy Generator drawing the coefficients.  harmonics : L >= 1.  f_base : base frequency
    [Hz] (wf = 2 pi f_base).  margin : fraction of every limit used.  max_range : cap on the half range
    [rad] (also the half range of unlimited joints).  grid : points per period for the limit check.
    Raises MfidError for inconsistent limits, harmonics < 1 or f_base <= 0.
    """
    lower = np.asarray(lower, dtype=float)
    upper = np.asarray(upper, dtype=float)
    vel = np.asarray(velocity_limit, dtype=float)
    n = lower.shape[0]
    if upper.shape != (n,) or vel.shape != (n,):
        raise MfidError(f"limits must all have shape ({n},): upper {upper.shape}, velocity {vel.shape}")
    if np.any(upper <= lower):
        raise MfidError(f"every upper limit must exceed its lower limit: lower {lower}, upper {upper}")
    if harmonics < 1 or not f_base > 0:
        raise MfidError(f"need harmonics >= 1 and f_base > 0 Hz, got {harmonics}, {f_base}")
    finite = np.isfinite(lower) & np.isfinite(upper)
    center = np.zeros(n)
    center[finite] = 0.5 * (lower[finite] + upper[finite])
    half = np.full(n, max_range)
    half[finite] = np.minimum(0.5 * (upper[finite] - lower[finite]), max_range)
    half *= margin
    wf = 2 * np.pi * f_base
    traj = FourierTrajectory(np.zeros(n), rng.standard_normal((harmonics, n)), rng.standard_normal((harmonics, n)), wf)
    t = np.linspace(0.0, traj.period, grid, endpoint=False)
    osc, qd, qdd = traj.evaluate(t)
    mean = osc.mean(axis=0)  # q0 absorbs the mean so that the motion is centred in the range
    with np.errstate(divide="ignore"):
        ratios = [half / np.max(np.abs(osc - mean), axis=0), margin * vel / np.max(np.abs(qd), axis=0)]
        if acceleration_limit is not None:
            acc = np.asarray(acceleration_limit, dtype=float)
            ratios.append(margin * acc / np.max(np.abs(qdd), axis=0))
    factors = np.min(np.vstack(ratios), axis=0)
    return FourierTrajectory(center - factors * mean, traj.a * factors, traj.b * factors, wf)
