"""DIDIM: direct and inverse dynamic identification (Gautier, Janot, Vandanjon, IEEE TCST 2013).

The experiment is replayed in simulation: the model with parameters theta runs in closed loop with
the same controller and reference as the robot, and theta minimises the torque output error
(``tau`` the measured torques, ``tau_s(theta)`` the simulated controller's torques, both (r,) stacked
time-major, r = N n)::

    min_theta  || L (tau - tau_s(theta)) ||^2,     L = diag(1 / sigma_j) per joint (refreshed each step)

by Gauss-Newton with a halving line search::

    theta <- theta + alpha (J^T L^2 J)^-1 J^T L^2 (tau - tau_s(theta))

The Jacobian ``J = d tau_s / d theta`` (r, p) is either ``"regressor"``, Gautier's choice: the inverse
dynamic model evaluated on the *simulated* states, ``J = W(q_s, qd_s, qdd_s)`` (exact when the
controller's gains are high enough that the simulated trajectory hardly depends on theta; then
``tau_s = W_s theta`` and each step is the least-squares fit of tau on the noise-free W_s), or
``"finite-difference"``: forward differences of the simulated torques (p extra simulations per
iteration; exact sensitivities including the trajectory's change with theta).

Because ``W_s`` is noise-free, the estimate is not biased by the noise in the measured positions (the
errors-in-variables bias of least squares on noisy data) nor by the noise the controller feeds back into
the torques (it is uncorrelated with the simulated states).  Covariance: the sandwich
``A^-1 S A^-T`` of :func:`mfid.estimators.instrumental.sandwich` with ``A = J^T L^2 J`` and the score
``J^T L^2 e`` (``"white"`` gives the paper's ``(J^T L^2 J)^-1`` with sigma_j from the residuals;
``"spectral"``, the default, is honest when the residual is coloured, as the controller's response to noise is).

Arrays in, parameters out: the simulation is the caller's ``simulate(theta)``.
"""

from __future__ import annotations

import numpy as np

from mfid.errors import DatasetError, ExcitationError, SolverError
from mfid.estimators.instrumental import COVARIANCE_KINDS, sandwich, set_fit_attributes

__all__ = ["DirectInverseDynamics", "JACOBIANS"]

#: how :class:`DirectInverseDynamics` gets d tau_s / d theta (module docstring)
JACOBIANS = ("regressor", "finite-difference")


class DirectInverseDynamics:
    """DIDIM Gauss-Newton on the closed-loop torque error (module docstring); scikit-learn style.

    Parameters
    ----------
    max_iterations : Gauss-Newton iterations at most (each one simulation, plus p with finite differences).
    tolerance : stop when the step's norm is below tolerance * ||theta|| or the weighted cost fell by less than
        this fraction.
    jacobian : one of ``JACOBIANS``.
    step : relative finite-difference step (``h_i = step * max(|theta_i|, 1e-2 * rms(theta))``).
    covariance : one of :data:`mfid.estimators.instrumental.COVARIANCE_KINDS`.
    window : batch length b [samples] of the ``"window"`` covariance.
    max_halvings : line-search halvings of a step that does not lower the cost (or whose simulation fails).

    Fitted attributes: ``theta_`` (p,) (also ``base_parameters_``), ``covariance_`` (p, p), ``std_``,
    ``relative_std_`` [%], ``sigma_`` (n,) and ``residual_rms_`` (n,) [N m] of ``tau - tau_s``,
    ``iterations_``, ``simulations_``, ``cost_history_`` (RMS torque error [N m] per accepted iterate),
    ``converged_`` (bool), ``condition_`` (cond of the weighted J), ``jacobian_`` (r, p), ``weights_`` (r,)
    and ``residual_`` (r,) [N m] at the estimate (for other covariance formulas).
    """

    def __init__(self, *, max_iterations: int = 8, tolerance: float = 1e-4, jacobian: str = "regressor",
                 step: float = 1e-4, covariance: str = "spectral", window: int = 100, max_halvings: int = 6):
        if jacobian not in JACOBIANS:
            raise ValueError(f"jacobian must be one of {', '.join(JACOBIANS)}, got {jacobian!r}")
        if covariance not in COVARIANCE_KINDS:
            raise ValueError(f"covariance must be one of {', '.join(COVARIANCE_KINDS)}, got {covariance!r}")
        for name, v in (("max_iterations", max_iterations), ("window", window)):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {v!r}")
        if not (np.isfinite(tolerance) and tolerance > 0 and np.isfinite(step) and step > 0):
            raise ValueError(f"tolerance and step must be positive numbers, got {tolerance!r}, {step!r}")
        self.max_iterations, self.tolerance, self.jacobian = int(max_iterations), float(tolerance), jacobian
        self.step, self.covariance, self.window = float(step), covariance, int(window)
        self.max_halvings = int(max_halvings)

    def fit(self, tau, simulate, theta0, *, joints: int = 1) -> "DirectInverseDynamics":
        """Fit theta from the measured torques and the closed-loop simulation.

        Parameters
        ----------
        tau : (r,) measured torques [N m], time-major with ``joints`` rows per sample.
        simulate : ``simulate(theta) -> (tau_s (r,), W_s (r, p))``: the simulated controller's torques and the
            regressor at the simulated states on the same rows as tau, or None when the simulation failed
            (diverged).
        theta0 : (p,) initial parameters (e.g. the least-squares estimate or the CAD values).
        joints : rows per sample n.

        Raises DatasetError for mismatched shapes, SolverError when the simulation fails at theta0,
        ExcitationError when the Jacobian is rank deficient.
        """
        tau = np.asarray(tau, dtype=float).ravel()
        theta = np.asarray(theta0, dtype=float).ravel().copy()
        if joints < 1 or tau.size % joints:
            raise DatasetError(f"DIDIM: {tau.size} torques are not a whole number of samples of {joints} joints")
        self.simulations_ = 0
        cur = self._simulate(simulate, theta, tau.size)
        if cur is None:
            raise SolverError("DIDIM: the closed-loop simulation of the initial parameters failed (diverged): "
                              "start from a better estimate (least squares) or check the controller")
        e = tau - cur[0]
        history, converged, it = [_rms(e)], False, 0
        for it in range(1, self.max_iterations + 1):
            weights = _joint_weights(e, joints)  # fixed within the iteration: the cost compared below
            cost0 = float(np.sum((weights * e) ** 2))
            J = self._jacobian(simulate, theta, cur)
            Jw = J * weights[:, None]
            delta, *_ = np.linalg.lstsq(Jw, weights * e, rcond=None)
            alpha, accepted = 1.0, None
            for _ in range(self.max_halvings + 1):
                trial = theta + alpha * delta
                new = self._simulate(simulate, trial, tau.size)
                cost = None if new is None else float(np.sum((weights * (tau - new[0])) ** 2))
                if cost is not None and cost <= cost0 * (1 + 1e-12):
                    accepted = (trial, new)
                    break
                alpha *= 0.5
            if accepted is None:  # no descent along the Gauss-Newton direction: at the minimum (to the noise)
                converged = True
                break
            theta, cur = accepted
            e = tau - cur[0]
            history.append(_rms(e))
            small_step = np.linalg.norm(alpha * delta) <= self.tolerance * max(np.linalg.norm(theta), 1e-300)
            if small_step or cost0 - cost <= self.tolerance * cost0:
                converged = True
                break
        weights = _joint_weights(e, joints)
        J = self._jacobian(simulate, theta, cur)
        Jw = J * weights[:, None]
        A = Jw.T @ Jw
        cond = float(np.linalg.cond(Jw / np.maximum(np.linalg.norm(Jw, axis=0), 1e-300)))  # column-scaled
        if not np.isfinite(cond) or cond > 1e12:
            raise ExcitationError(f"DIDIM: the Jacobian of the simulated torques has condition number {cond:.3g}: the "
                                  "experiment does not excite every parameter (use base parameters)")
        window = min(self.window, max(tau.size // joints // 2, 1))
        cov = sandwich(A, Jw, weights * e, joints, self.covariance, window, dof=theta.size)
        set_fit_attributes(self, theta, cov, e, joints)
        self.jacobian_, self.weights_, self.residual_ = J, weights, e
        self.iterations_, self.cost_history_ = it, history
        self.converged_, self.condition_ = converged, cond
        return self

    def _simulate(self, simulate, theta, r):
        self.simulations_ += 1
        out = simulate(theta)
        if out is None:
            return None
        tau_s, W_s = (np.asarray(a, dtype=float) for a in out)
        tau_s = tau_s.ravel()
        if tau_s.shape != (r,) or W_s.shape != (r, theta.size):
            raise DatasetError(f"DIDIM: simulate(theta) must return tau_s ({r},) and W_s ({r}, {theta.size}), got "
                               f"{tau_s.shape} and {W_s.shape}")
        if not (np.isfinite(tau_s).all() and np.isfinite(W_s).all()):
            return None
        return tau_s, W_s

    def _jacobian(self, simulate, theta, cur):
        if self.jacobian == "regressor":
            return cur[1]
        scale = 1e-2 * np.sqrt(np.mean(theta**2)) if theta.size else 1.0
        J = np.empty_like(cur[1])
        for i in range(theta.size):
            h = self.step * max(abs(theta[i]), scale, 1e-12)
            shifted = theta.copy()
            shifted[i] += h
            out = self._simulate(simulate, shifted, cur[0].size)
            if out is None:
                raise SolverError(f"DIDIM: the simulation failed for a finite-difference step of parameter {i}")
            J[:, i] = (out[0] - cur[0]) / h
        return J


def _rms(e: np.ndarray) -> float:
    return float(np.sqrt(np.mean(e**2)))


def _joint_weights(e: np.ndarray, joints: int) -> np.ndarray:
    """(r,) row weights 1 / sigma_j from the per-joint residual RMS (a joint with zero residual gets the
    largest finite weight of the others, or 1)."""
    s = np.sqrt(np.mean(e.reshape(-1, joints) ** 2, axis=0))
    ok = s > 0
    w = np.ones(joints)
    w[ok] = 1.0 / s[ok]
    if ok.any() and not ok.all():
        w[~ok] = w[ok].max()
    return np.tile(w, e.size // joints)
