"""Parameter error for every model kind: best-in-class parameters of a kinematics-free model.

A kinematics-free model ``tau = Y(q, qd, qdd) theta`` has no "true" theta: the true dynamics need not
lie in its basis's span.  Its *best-in-class* parameters are the least-squares projection of
Pinocchio's true inverse dynamics onto the model's regressor over the training states::

    theta* = argmin_theta  sum_i || Y(q_i, qd_i, qdd_i) theta - tau_true(q_i, qd_i, qdd_i) ||^2

(minimum-norm solution; ``tau_true`` = ``robot.inverse_dynamics``, rigid body plus the plant's joint
friction; states are the dataset's ``true_`` columns, the noise-free simulator states).  The relative
parameter error is measured in the identifiable subspace (the row space of the stacked regressor,
projector ``P = V_r V_r^T`` from its SVD with relative tolerance ``rcond``), since directions the
training states do not excite are arbitrary for every fit::

    e = || P (theta - theta*) || / || theta* ||

For a physical model the error is its base-parameter error ``||beta - beta_true|| / ||beta_true||``
with ``beta_true = K pi_true`` (:func:`base_parameter_error`; K is the model's base projection), the
same quantity for the true parameters.  This module imports no evaluation code, so that
:mod:`mfid.evaluation` can report these errors in ``validate``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mfid.errors import DatasetError, ModelError
from mfid.models import PhysicalModel
from mfid.regressors import PhysicalRegressor
from mfid.regressors.friction import DEFAULT_FRICTION

__all__ = ["ParameterError", "best_in_class", "base_parameter_error", "parameter_error", "MAX_STATES"]

#: training states used at most (evenly spaced over the log)
MAX_STATES = 3000


@dataclass
class ParameterError:
    """Result of :func:`parameter_error`.

    Parameters
    ----------
    relative_error : ||P (theta - theta*)|| / ||theta*|| (kinematics-free) or the base-parameter error
        (physical).
    kind : ``"best-in-class"`` or ``"base-parameters"``.
    reference : theta* (p,) (kinematics-free) or None.
    rank : rank of the stacked regressor over the states (kinematics-free) or None.
    p : the model's parameter count.
    fit_residual : ||Y theta* - tau_true|| / ||tau_true||: how far the true dynamics are from the
        basis's span (kinematics-free) or None.
    states : states used.
    """

    relative_error: float | None
    kind: str
    reference: np.ndarray | None = None
    rank: int | None = None
    p: int | None = None
    fit_residual: float | None = None
    states: int = 0

    def to_dict(self) -> dict:
        """JSON-able (without the reference vector)."""
        return {"relative_error": self.relative_error, "kind": self.kind, "rank": self.rank, "p": self.p,
                "fit_residual": self.fit_residual, "states": self.states}


def _true_states(dataset, max_states: int):
    """The dataset's true (q, qd, qdd) (N, n) each, on at most ``max_states`` evenly spaced rows."""
    for name in ("q", "qd", "qdd"):
        if not dataset.has(f"true_{name}_1"):
            raise DatasetError(f"parameter error needs the simulator's true_{name}_* columns, which this dataset "
                               "lacks (a real log has no ground truth): use a log from mfid collect")
    q, qd, qdd = (dataset.true(name) for name in ("q", "qd", "qdd"))
    ok = np.all(np.isfinite(np.hstack([q, qd, qdd])), axis=1)
    idx = np.flatnonzero(ok)
    idx = idx[np.linspace(0, idx.size - 1, min(idx.size, max_states)).round().astype(int)]
    return q[idx], qd[idx], qdd[idx]


def best_in_class(model, dataset, robot, *, max_states: int = MAX_STATES, rcond: float = 1e-10):
    """theta* (module docstring) of a kinematics-free ``model`` over ``dataset``'s true states.

    Returns (theta* (p,), projector P (p, p), rank, fit residual, states).  Raises DatasetError without
    true_ columns, ModelError when the model has no regressor or the joint counts differ.

    ``dataset``: a simulated log with ``true_q/qd/qdd`` columns; ``robot``: the :class:`mfid.robots.Robot` whose
    ``inverse_dynamics`` gives tau_true [N m]; keyword-only: ``max_states`` caps the states used (evenly
    spaced), ``rcond`` is the SVD's relative rank tolerance. The fit residual is
    ``||Y theta* - tau_true|| / ||tau_true||`` and states the number of states used.
    """
    reg = getattr(model, "regressor", None)
    if reg is None or not hasattr(model, "theta"):
        raise ModelError(f"best-in-class parameters need a kinematics-free model (regressor and theta), "
                         f"got {type(model).__name__}")
    if robot.n != model.n or dataset.n != model.n:
        raise ModelError(f"joint counts differ: model {model.n}, dataset {dataset.n}, robot {robot.name} {robot.n}")
    q, qd, qdd = _true_states(dataset, max_states)
    Y = reg.regressor(q, qd, qdd).reshape(-1, reg.p)
    tau = robot.inverse_dynamics(q, qd, qdd).ravel()
    U, s, Vt = np.linalg.svd(Y, full_matrices=False)
    r = int(np.sum(s > rcond * s[0])) if s.size and s[0] > 0 else 0
    V = Vt[:r].T
    theta = V @ ((U[:, :r].T @ tau) / s[:r])
    resid = float(np.linalg.norm(Y @ theta - tau) / max(np.linalg.norm(tau), 1e-300))
    return theta, V @ V.T, r, resid, q.shape[0]


def base_parameter_error(model, robot) -> float | None:
    """||beta - K pi_true|| / ||K pi_true|| of a physical ``model`` (None when it stores no base projection).

    Raises ModelError when the model's parameters are not the robot's regressor's (other robot or friction)."""
    if model.base is None:
        return None
    reg = PhysicalRegressor(robot, friction=model.info.get("friction", DEFAULT_FRICTION))
    if reg.parameter_names != model.parameter_names:
        raise ModelError("the model's parameters do not match the robot's regressor: different robot or friction")
    beta_true = np.asarray(model.base["K"], dtype=float) @ reg.true_parameters()
    err = np.asarray(model.base["base_parameters"], dtype=float) - beta_true
    return float(np.linalg.norm(err) / np.linalg.norm(beta_true))


def parameter_error(model, dataset, robot, *, max_states: int = MAX_STATES) -> ParameterError:
    """Relative parameter error of ``model`` (module docstring): best-in-class error for a kinematics-free
    model on ``dataset``'s (its training log's) true states, base-parameter error for a physical one.

    Parameters
    ----------
    model : an identified model.
    dataset : the training dataset (simulated: it needs the true_ columns).
    robot : the true robot (Pinocchio ground truth).
    max_states : states used at most.

    Raises DatasetError without true_ columns; ModelError for mismatched joint counts or parameters.
    """
    if isinstance(model, PhysicalModel):
        return ParameterError(base_parameter_error(model, robot), "base-parameters",
                              p=len(model.parameter_names))
    theta_star, P, r, resid, N = best_in_class(model, dataset, robot, max_states=max_states)
    denom = float(np.linalg.norm(theta_star))
    err = float(np.linalg.norm(P @ (model.theta - theta_star)) / denom) if denom > 0 else None
    return ParameterError(err, "best-in-class", theta_star, r, int(theta_star.size), resid, N)
