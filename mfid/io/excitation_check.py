"""Excitation check of a dataset before any identification: joints that do not move.

A joint j is *unexcited* when, over the whole log,

- ``std(q_j) < MIN_MOTION`` [rad, or m for a prismatic joint]: a constant position, a locked joint,
  a frozen encoder; or
- a velocity column ``qd_j`` that holds one value throughout (zero, or a constant) while q_j moves:
  broken data (a motion at a steady speed still varies in a measured or simulated log).

No method can identify what acts through such a joint (its inertia about the axis, its friction
and stiffness, the position dependence of M and G on it): ordinary least squares then has a rank
deficient regressor, a recursive or prior-regularised fit returns its initial guess or the prior
for those directions and writes a model that looks complete.  :func:`unexcited_joints` names the
joints; :func:`require_excitation` (called by every identification pipeline before anything is
built) refuses the data with an :class:`~mfid.errors.ExcitationError` listing them.

The threshold is far below the motion of any excitation trajectory (the shared real logs move
every joint with std(q) >= 0.1 rad) and above encoder noise (1e-5..1e-4 rad).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mfid.errors import ExcitationError

__all__ = ["UnexcitedJoint", "unexcited_joints", "require_excitation", "MIN_MOTION"]

#: std(q_j) [rad or m] below which joint j counts as not moving
MIN_MOTION = 1e-3


@dataclass(frozen=True)
class UnexcitedJoint:
    """One joint that does not move: 0-based ``index``, display ``name``, what was seen (``reason``)."""

    index: int
    name: str
    reason: str

    def __str__(self) -> str:
        return f"{self.name} ({self.reason})"


def unexcited_joints(ds) -> list[UnexcitedJoint]:
    """The joints of the Dataset ``ds`` that do not move (see the module docstring); [] when all do.

    Names are ``joint j`` (1-based), followed by the metadata's ``joint_names`` entry when given.
    """
    q, qd = ds.q, ds.qd
    names = ds.meta.get("joint_names")
    names = names if isinstance(names, list) and len(names) == ds.n else None
    sq, span_qd = np.std(q, axis=0), np.ptp(qd, axis=0)
    found = []
    for j in range(ds.n):
        label = f"joint {j + 1}" + (f" {names[j]}" if names else "")
        if sq[j] < MIN_MOTION:
            span = float(np.ptp(q[:, j]))
            reason = (f"q_{j + 1} constant at {q[0, j]:.4g}" if span == 0 else
                      f"q_{j + 1} spans only {span:.3g} around {np.mean(q[:, j]):.4g}, std {sq[j]:.2g} < {MIN_MOTION:g}")
            found.append(UnexcitedJoint(j, label, reason))
        elif span_qd[j] == 0:
            found.append(UnexcitedJoint(j, label, f"qd_{j + 1} constant at {qd[0, j]:.4g} while q_{j + 1} moves: "
                                                  "check the velocity column"))
    return found


def require_excitation(ds, what: str = "identification") -> None:
    """Raise ExcitationError naming every joint of ``ds`` that does not move (nothing when all move).

    ``what`` names the fit in the message (e.g. ``"method rls"``).
    """
    found = unexcited_joints(ds)
    if found:
        source = str(ds.path or "dataset")
        err = ExcitationError(
            f"{source}: {what} needs every joint to move; unexcited: " + "; ".join(map(str, found)) + ". Nothing "
            "acting through these joints can be identified: record a log that moves them (mfid collect, an "
            "excitation trajectory), or, for a joint locked on purpose, leave its columns out and identify the "
            "arm without it (a URDF with that joint fixed)")
        err.joints = [u.index for u in found]
        raise err
