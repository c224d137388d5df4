"""Unit checks of a dataset: positions in degrees, velocities in deg/s, time in milliseconds.

:func:`check_units` looks at a :class:`~mfid.io.dataset.Dataset` (optionally with the robot it
comes from) and returns :class:`UnitFinding` s; ``mfid inspect`` prints them as warnings,
``identify`` and ``validate`` refuse the data with :func:`raise_on_unit_findings`.

Tests, per joint j (SI units expected: rad, rad/s, s, N m):

- range of q: ``max |q_j| > MAX_ANGLE`` (4 turns), or more than ``LIMIT_FACTOR`` times the
  robot's position limit: degrees;
- consistency of qd with q, when the step is known (column ``t``, else metadata ``dt``): the
  least-squares scale ``r = <qd_j, dq_j/dt> / <dq_j/dt, dq_j/dt>`` of ``qd_j ~ r dq_j/dt``
  (central differences within each run, only where the two correlate) near 180/pi says qd in
  deg/s (q in rad), near pi/180 says q in degrees (qd in rad/s), near 1000 says t in ms;
- range of qd when the step is not known: ``max |qd_j| > MAX_SPEED``, or more than
  ``LIMIT_FACTOR`` times the robot's velocity limit: deg/s;
- with a robot, ``max |tau_j|`` more than ``TAU_FACTOR`` times the effort limit: N mm or mN m.

Positions and velocities both in degrees keep ``r`` near 1; their range tests still catch any
motion beyond 4 turns (720 deg) or beyond the limits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mfid.errors import DatasetError

__all__ = ["UnitFinding", "check_units", "raise_on_unit_findings", "MAX_ANGLE", "MAX_SPEED"]

#: |q| [rad] beyond which a joint position is taken for degrees (4 full turns)
MAX_ANGLE = 4 * 2 * math.pi
#: |qd| [rad/s] beyond which a joint velocity is taken for deg/s when the time step is unknown
MAX_SPEED = 30.0
#: a position or velocity this many times the robot's limit is taken for degrees
LIMIT_FACTOR = 10.0
#: a torque this many times the robot's effort limit is taken for a wrong scale
TAU_FACTOR = 20.0
#: relative distance of the scale r to a unit factor that counts as a match
RATIO_TOLERANCE = 0.2
#: correlation of qd with dq/dt below which the scale is not judged (too little motion or noise)
MIN_CORRELATION = 0.8
_FACTORS = (
    (180 / math.pi, "qd_{j} is about 57.3 x dq_{j}/dt: qd looks like deg/s with q in rad; multiply qd by pi/180"),
    (math.pi / 180, "qd_{j} is about 1/57.3 x dq_{j}/dt: q looks like degrees with qd in rad/s; multiply q by "
                    "pi/180"),
    (1000.0, "qd_{j} is about 1000 x dq_{j}/dt: t (or dt) looks like milliseconds; divide it by 1000"),
    (1e-3, "qd_{j} is about 1/1000 x dq_{j}/dt: qd looks like mrad/s or t like kiloseconds; check the units"),
)


@dataclass(frozen=True)
class UnitFinding:
    """One suspicion: ``column`` (e.g. ``"qd_2"``) and ``message`` (what was seen and the fix)."""

    column: str
    message: str

    def __str__(self) -> str:
        return f"{self.column}: {self.message}"


def _limits(robot, name: str, n: int) -> np.ndarray:
    if robot is None:
        return np.full(n, np.inf)
    value = np.asarray(getattr(robot, name), dtype=float)
    return value if value.shape == (n,) else np.full(n, np.inf)


def _position_range(q: np.ndarray, robot) -> list[UnitFinding]:
    found = []
    peak = np.max(np.abs(q), axis=0)
    if robot is not None:
        lim = np.maximum(np.abs(_limits(robot, "lower", q.shape[1])), np.abs(_limits(robot, "upper", q.shape[1])))
    else:
        lim = np.full(q.shape[1], np.inf)
    for j in range(q.shape[1]):
        if peak[j] > MAX_ANGLE:
            found.append(UnitFinding(f"q_{j + 1}", f"|q| reaches {peak[j]:.4g}, more than 4 turns in radians: "
                                     "positions look like degrees; multiply by pi/180"))
        elif np.isfinite(lim[j]) and peak[j] > LIMIT_FACTOR * max(lim[j], 0.1):
            found.append(UnitFinding(f"q_{j + 1}", f"|q| reaches {peak[j]:.4g}, {peak[j] / lim[j]:.0f} x the joint "
                                     f"limit {lim[j]:.4g} rad: positions look like degrees; multiply by pi/180"))
    return found


def _speed_range(qd: np.ndarray, robot) -> list[UnitFinding]:
    found = []
    peak = np.max(np.abs(qd), axis=0)
    lim = _limits(robot, "velocity_limit", qd.shape[1])
    for j in range(qd.shape[1]):
        bound = min(MAX_SPEED, LIMIT_FACTOR * lim[j])
        if peak[j] > bound:
            found.append(UnitFinding(f"qd_{j + 1}", f"|qd| reaches {peak[j]:.4g}, beyond {bound:.4g} rad/s (no time "
                                     "step to compare with q): velocities look like deg/s; multiply by pi/180"))
    return found


def _scale(ds, step: float | None) -> np.ndarray:
    """Per joint, the least-squares scale r of qd ~ r dq/dt (NaN where not judged)."""
    q, qd, t = ds.q, ds.qd, ds.t
    num = np.zeros(ds.n)
    den = np.zeros(ds.n)
    cross = []
    for a, b in ds.segments():
        if b - a < 5:
            continue
        tt = t[a:b] if t is not None else np.arange(b - a) * step
        dqdt = np.gradient(q[a:b], tt, axis=0)
        num += np.einsum("ij,ij->j", qd[a:b], dqdt)
        den += np.einsum("ij,ij->j", dqdt, dqdt)
        cross.append((qd[a:b], dqdt))
    r = np.full(ds.n, np.nan)
    if not cross:
        return r
    v = np.concatenate([c[0] for c in cross])
    d = np.concatenate([c[1] for c in cross])
    for j in range(ds.n):
        if den[j] > 0 and np.std(v[:, j]) > 0 and np.std(d[:, j]) > 0:
            if np.corrcoef(v[:, j], d[:, j])[0, 1] >= MIN_CORRELATION:
                r[j] = num[j] / den[j]
    return r


def check_units(ds, robot=None) -> list[UnitFinding]:
    """Unit suspicions of a dataset (see the module docstring); an empty list when none.

    ``ds`` is a Dataset; ``robot`` an optional :class:`~mfid.robots.Robot` (position, velocity
    and effort limits sharpen the range tests).  The time step comes from column ``t`` or, in
    its absence, metadata ``dt`` (already checked by the dataset).
    """
    q, qd = ds.q, ds.qd
    found = _position_range(q, robot)
    step = ds.meta.get("dt") if ds.t is None else None
    if ds.t is not None or step:
        for j, r in enumerate(_scale(ds, step)):
            for factor, message in _FACTORS:
                if np.isfinite(r) and abs(r / factor - 1) < RATIO_TOLERANCE:
                    found.append(UnitFinding(f"qd_{j + 1}", message.format(j=j + 1) + f" (measured {r:.4g})"))
    else:
        found += _speed_range(qd, robot)
    if robot is not None:
        peak = np.max(np.abs(ds.tau), axis=0)
        lim = _limits(robot, "effort_limit", ds.n)
        for j in np.flatnonzero(np.isfinite(lim) & (peak > TAU_FACTOR * lim)):
            found.append(UnitFinding(f"tau_{j + 1}", f"|tau| reaches {peak[j]:.4g}, {peak[j] / lim[j]:.0f} x the "
                                     f"effort limit {lim[j]:.4g} N m: wrong scale (N mm? mN m?)"))
    return found


def raise_on_unit_findings(findings: list[UnitFinding], source: str = "dataset") -> None:
    """Raise one DatasetError listing every finding (nothing when the list is empty).

    ``findings``: the :class:`UnitFinding` list of a unit check (column and reason each); ``source``: the
    dataset's name, the message's first word."""
    if findings:
        raise DatasetError(f"{source}: units look wrong (expected rad, rad/s, s, N m): "
                           + "; ".join(str(f) for f in findings))
