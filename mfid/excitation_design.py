"""Optimal excitation: Fourier coefficients that make the base regressor well conditioned.

Decision variables x = (q0, a, b) of a finite Fourier series (`FourierTrajectory`, Swevers et al. 1997).
Criterion: cond(W_b) (or -logdet(W_b^T W_b)) of the base regressor stacked at `samples` points of one
period; limits on q, qd and qdd at `grid` points of the period are linear in x, so SLSQP gets them as
linear inequality constraints with exact Jacobians.  Several feasible random starts (scaled random
series); the best optimum is returned with the figures of every start.

    traj, report = optimize_excitation(load_robot("ur5"), starts=3)
"""

from __future__ import annotations

import time

import numpy as np

from mfid.control.excitation import FourierTrajectory, random_fourier_trajectory
from mfid.errors import MfidError
from mfid.regressors import PhysicalRegressor, base_parameters
from mfid.regressors.friction import DEFAULT_FRICTION
from mfid.robots import Robot

__all__ = ["optimize_excitation", "excitation_criterion"]


def _harmonic_matrices(t, L, wf):
    lw = wf * np.arange(1, L + 1)
    arg = np.outer(t, lw)
    s, c = np.sin(arg), np.cos(arg)
    # q = q0 + (s/lw) a - (c/lw) b ; qd = c a + s b ; qdd = -s lw a + c lw b   (per joint, a, b: (L,))
    return (s / lw, -c / lw), (c, s), (-s * lw, c * lw)


class _Problem:
    def __init__(self, robot, reg, base, L, wf, samples, grid, lo, hi, vel, acc, criterion):
        self.robot, self.reg, self.base, self.L, self.n, self.wf = robot, reg, base, L, robot.n, wf
        period = 2 * np.pi / wf
        self.t_s = np.linspace(0, period, samples, endpoint=False)
        t_g = np.linspace(0, period, grid, endpoint=False)
        self.criterion = criterion
        self.H_s = _harmonic_matrices(self.t_s, L, wf)
        # linear constraints G x >= 0 for the grid (scipy's 'ineq' convention)
        (Pa, Pb), (Va, Vb), (Aa, Ab) = _harmonic_matrices(t_g, L, wf)
        rows, rhs = [], []
        n = self.n
        for j in range(n):
            def block(Ma, Mb, with_q0, j=j):
                R = np.zeros((Ma.shape[0], self.size))
                if with_q0:
                    R[:, j] = 1.0
                R[:, n + j * L:n + (j + 1) * L] = Ma
                R[:, n + n * L + j * L:n + n * L + (j + 1) * L] = Mb
                return R
            if np.isfinite(hi[j]):
                rows.append(-block(Pa, Pb, True))
                rhs.append(np.full(len(t_g), hi[j]))
            if np.isfinite(lo[j]):
                rows.append(block(Pa, Pb, True))
                rhs.append(np.full(len(t_g), -lo[j]))
            for M, limit in (((Va, Vb), vel[j]), ((Aa, Ab), acc[j])):
                if np.isfinite(limit):
                    B = block(*M, False)
                    rows += [-B, B]
                    rhs += [np.full(len(t_g), limit)] * 2
        self.G = np.vstack(rows)
        self.h = np.concatenate(rhs)

    @property
    def size(self):
        return self.n + 2 * self.n * self.L

    def split(self, x):
        n, L = self.n, self.L
        return x[:n], x[n:n + n * L].reshape(n, L).T, x[n + n * L:].reshape(n, L).T  # q0, a (L, n), b (L, n)

    def trajectory(self, x) -> FourierTrajectory:
        q0, a, b = self.split(x)
        return FourierTrajectory(q0.copy(), a.copy(), b.copy(), self.wf)

    def pack(self, traj: FourierTrajectory):
        return np.concatenate([traj.q0, traj.a.T.ravel(), traj.b.T.ravel()])

    def value(self, x):
        q, qd, qdd = self.trajectory(x).evaluate(self.t_s)
        Wb = self.base.restrict(self.reg.regressor(q, qd, qdd)).reshape(-1, self.base.rank)
        return excitation_criterion(Wb, self.criterion)


def excitation_criterion(Wb, criterion: str = "cond") -> float:
    """log cond(W_b) ("cond") or -logdet(W_b^T W_b / rows) ("logdet") of a stacked base regressor.

    Wb : (rows, r) base regressor stacked over the samples.  criterion : "cond" or "logdet".
    Raises MfidError for another criterion."""
    s = np.linalg.svd(Wb, compute_uv=False)
    if criterion == "cond":
        return float(np.log(s[0] / max(s[-1], 1e-300)))
    if criterion == "logdet":
        return float(-2 * np.sum(np.log(np.maximum(s, 1e-300) / np.sqrt(Wb.shape[0]))))
    raise MfidError(f"unknown excitation criterion {criterion!r}: expected 'cond' or 'logdet'")


def optimize_excitation(
    robot: Robot,
    *,
    harmonics: int = 5,
    f_base: float = 0.1,
    samples: int = 100,
    grid: int = 400,
    starts: int = 3,
    max_iter: int = 60,
    margin: float = 0.9,
    velocity_limit=None,
    acceleration_limit=None,
    friction=DEFAULT_FRICTION,
    criterion: str = "cond",
    seed: int = 0,
):
    """Optimise a Fourier excitation of ``robot`` for its base regressor; returns (FourierTrajectory, report).

    robot : the Robot (URDF limits, kinematics).  harmonics : L, harmonics per joint.  f_base : base
    frequency [Hz] (period 1 / f_base).  samples : points per period where the criterion's regressor is
    stacked (>= 10).  criterion : "cond" or "logdet" (:func:`excitation_criterion`).
    Limits: the URDF position limits (+-pi where absent), ``velocity_limit`` (n,) or scalar [rad/s] (default
    min(URDF, 2 rad/s)) and ``acceleration_limit`` [rad/s^2] (default 5 rad/s^2), all times ``margin``, on
    ``grid`` points per period.  friction : the friction columns of the regressor (default the package's
    friction set).  starts : random feasible starts, each refined by SLSQP for at most ``max_iter``
    iterations.  seed : seed of the starts and of the base-parameter states.
    report: criterion per start (random and optimised), condition numbers, time, iterations.
    Raises MfidError for starts, harmonics < 1 or samples < 10.
    """
    if starts < 1 or harmonics < 1 or samples < 10:
        raise MfidError("need starts >= 1, harmonics >= 1 and samples >= 10")
    n = robot.n
    rng = np.random.default_rng(seed)
    lo = np.where(np.isfinite(robot.lower), robot.lower, -np.pi) * 1.0
    hi = np.where(np.isfinite(robot.upper), robot.upper, np.pi) * 1.0
    mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo) * margin
    lo_m, hi_m = mid - half, mid + half
    vel = margin * (np.minimum(robot.velocity_limit, 2.0) if velocity_limit is None
                    else np.broadcast_to(np.asarray(velocity_limit, float), (n,)))
    acc = margin * (np.full(n, 5.0) if acceleration_limit is None
                    else np.broadcast_to(np.asarray(acceleration_limit, float), (n,)))
    reg = PhysicalRegressor(robot, friction=friction)
    base = base_parameters(reg, seed=seed)
    wf = 2 * np.pi * f_base
    prob = _Problem(robot, reg, base, harmonics, wf, samples, grid, lo_m, hi_m, vel, acc, criterion)
    cons = [{"type": "ineq", "fun": lambda x: prob.G @ x + prob.h, "jac": lambda x: prob.G}]
    from scipy.optimize import minimize  # lazy: start-up of the commands that do not design excitation

    t0 = time.perf_counter()
    runs, best = [], None
    for k in range(starts):
        start = random_fourier_trajectory(lo_m, hi_m, vel / margin, rng=rng, harmonics=harmonics, f_base=f_base,
                                          margin=margin, acceleration_limit=acc / margin, max_range=np.inf)
        x0 = prob.pack(start)
        f0 = prob.value(x0)
        res = minimize(prob.value, x0, method="SLSQP", constraints=cons,
                       options={"maxiter": max_iter, "ftol": 1e-6})
        x = res.x if np.all(prob.G @ res.x + prob.h >= -1e-6) and res.fun < f0 else x0
        f = prob.value(x)
        runs.append({"start": k, "initial": float(np.exp(f0)) if criterion == "cond" else f0,
                     "optimised": float(np.exp(f)) if criterion == "cond" else f, "iterations": int(res.nit),
                     "status": res.message})
        if best is None or f < best[0]:
            best = (f, x)
    traj = prob.trajectory(best[1])
    q, qd, qdd = traj.evaluate(np.linspace(0, traj.period, 10 * grid, endpoint=False))
    report = {
        "criterion": criterion,
        "base_rank": base.rank,
        "runs": runs,
        "best": runs[int(np.argmin([r["optimised"] for r in runs]))]["optimised"],
        "seconds": time.perf_counter() - t0,
        "limits_ok_on_10x_grid": bool(np.all(q >= lo - 1e-9) and np.all(q <= hi + 1e-9)
                                      and np.all(np.abs(qd) <= vel / margin + 1e-9)
                                      and np.all(np.abs(qdd) <= acc / margin + 1e-9)),
    }
    return traj, report
