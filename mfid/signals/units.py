"""Unit sanity checks for logs: catch degrees for radians, milliseconds for seconds, wrong torque scales.

`check_units(q, qd, tau, t=None, effort_limit=None)` returns a list of `UnitIssue`s, each naming the
block, what was seen and the likely fix; `raise_on_unit_issues` turns them into one DatasetError.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mfid.errors import DatasetError

__all__ = ["UnitIssue", "check_units", "raise_on_unit_issues"]

#: |q| beyond this [rad] on a joint looks like degrees (no arm joint turns 4 full turns)
MAX_PLAUSIBLE_ANGLE = 4 * np.pi
#: ratio of qd to dq/dt that says "degrees in one of them" (180 / pi) or "ms time stamps" (1000)
SUSPICIOUS_RATIOS = {"rad vs deg": 180 / np.pi, "ms vs s": 1000.0}


@dataclass(frozen=True)
class UnitIssue:
    """One suspicion: block name, message (what was seen, the likely cause and the fix)."""

    block: str
    message: str

    def __str__(self) -> str:
        return f"{self.block}: {self.message}"


def check_units(q, qd, tau, t=None, effort_limit=None) -> list[UnitIssue]:
    """Heuristic unit checks (degrees for radians, milliseconds for seconds, torques far above the limits).

    Parameters
    ----------
    q, qd, tau : arrays (N, n) [rad, rad/s, N m].
    t : time stamps (N,) [s], if any.
    effort_limit : joint torque limits (n,) [N m], if known.

    Returns the list of :class:`UnitIssue` found (empty when the units look right).
    """
    q, qd, tau = (np.asarray(a, dtype=float) for a in (q, qd, tau))
    issues = []
    qmax = np.max(np.abs(q), axis=0)
    for j in np.flatnonzero(qmax > MAX_PLAUSIBLE_ANGLE):
        issues.append(UnitIssue(f"q_{j + 1}", f"|q| reaches {qmax[j]:.4g}, more than 4 turns in radians: the log "
                                f"looks like degrees; multiply by pi/180"))
    if t is not None and q.shape[0] > 10:
        t = np.asarray(t, dtype=float)
        dqdt = np.gradient(q, t, axis=0)
        for j in range(q.shape[1]):
            a, b = qd[:, j], dqdt[:, j]
            if np.std(b) < 1e-9 or np.std(a) < 1e-9:
                continue
            ratio = float(np.dot(a, b) / np.dot(b, b))  # least-squares scale qd ~ ratio * dq/dt
            corr = float(np.corrcoef(a, b)[0, 1])
            if corr < 0.5:
                continue
            for name, r in SUSPICIOUS_RATIOS.items():
                for value, what in ((r, "qd is larger"), (1 / r, "qd is smaller")):
                    if abs(ratio / value - 1) < 0.1:
                        issues.append(UnitIssue(
                            f"qd_{j + 1}", f"qd is {ratio:.4g} x dq/dt ({what} by the factor of {name}): "
                            "check the units of q, qd and t"))
    if effort_limit is not None:
        lim = np.asarray(effort_limit, dtype=float)
        tmax = np.max(np.abs(tau), axis=0)
        for j in range(tau.shape[1]):
            if np.isfinite(lim[j]) and lim[j] > 0:
                # only too large: a light wrist joint may well stay far below its limit
                if tmax[j] > 20 * lim[j]:
                    issues.append(UnitIssue(f"tau_{j + 1}", f"|tau| reaches {tmax[j]:.4g}, {tmax[j] / lim[j]:.0f}x the "
                                            f"effort limit {lim[j]:.4g} N m: wrong scale (N mm? mN m?)"))
    return issues


def raise_on_unit_issues(issues, source: str = "dataset") -> None:
    """Raise one DatasetError listing the issues (no-op if there are none).

    Parameters
    ----------
    issues : :class:`UnitIssue` list from :func:`check_units`.
    source : the file or dataset named in the message.
    """
    if issues:
        raise DatasetError(f"{source}: units look wrong: " + "; ".join(str(i) for i in issues))
