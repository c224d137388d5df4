"""Batch least squares from sufficient statistics, optionally under LMI and equality constraints.

Objective (weights already inside the statistics, see `NormalEquations`):

    minimize_theta  (1/N) ||W^1/2 (tau - Y theta)||^2 + ridge ||theta||^2
                  = (1/N) (c - 2 b.theta + theta^T A theta) + ridge ||theta||^2

computed in compressed form ||R theta - d||^2 with R^T R = A / N and R^T d = b / N (from the
eigen-decomposition of A), so the log is never visited again.  Constraints:

- LMIs: sym(B_s theta + c_s) >= eps_s I for matrices B_s (m, m, p), e.g. M(q_s) >= eps I at
  states q_s covering the data, D >= 0, K >= 0;
- equalities: E theta = 0 (e.g. symmetry of a free M, skew-symmetry of dM/dt - 2C at states),
  eliminated before solving: theta = Z z with Z an orthonormal basis of the null space of E (redundant
  equality rows make interior-point KKT systems singular).

Solved with cvxpy: Clarabel by default, SCS as fallback, by the acceptance rule of
:mod:`mfid.estimators.conic` (failures raise SolverError).  Without constraints the
minimum-norm least-squares solution is returned directly (no solver).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from mfid.errors import ModelError, SolverError
from mfid.estimators.conic import solve_conic

__all__ = ["LMI", "ConstrainedLeastSquares", "least_squares", "compress", "spectrum"]

#: relative eigenvalue threshold of A below which a direction counts as unexcited
RANK_RTOL = 1e-10
#: an LMI counts as satisfied by the closed-form solution down to this relative violation (round-off)
FEASIBILITY_RTOL = 1e-9


@dataclass(frozen=True)
class LMI:
    """sym(B theta + c) >= eps I.  B (k, m, m, p) stacks k matrix constraints of size m x m; c (k, m, m)
    or None.  name is used in reports (e.g. "M(q) >= eps I")."""

    name: str
    B: np.ndarray
    eps: float = 0.0
    c: np.ndarray | None = None

    def values(self, theta) -> np.ndarray:
        """The k symmetric matrices at theta: (k, m, m)."""
        X = np.einsum("kijp,p->kij", self.B, theta)
        if self.c is not None:
            X = X + self.c
        return 0.5 * (X + np.swapaxes(X, 1, 2))

    def margin(self, theta) -> float:
        """Smallest eigenvalue over the k matrices minus eps (>= 0 when satisfied)."""
        return float(np.min(np.linalg.eigvalsh(self.values(theta)))) - self.eps


def spectrum(A) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues (descending) and eigenvectors of the symmetric A.

    A : (p, p) array, symmetrised as ``(A + A^T) / 2``.  Returns ``lam`` (p,) descending and
    ``V`` (p, p) with the matching eigenvectors as columns."""
    lam, V = np.linalg.eigh(0.5 * (A + A.T))
    return lam[::-1], V[:, ::-1]


def compress(stats, rtol: float = RANK_RTOL):
    """R (r, p), d (r,), rank r, condition number of Y (sqrt of A's) and the eigen-decomposition.

    R^T R = A / N and R^T d = b / N restricted to the excited directions (lambda > rtol lambda_max).

    stats : normal equations with ``A`` (p, p), ``b`` (p,), ``N`` (samples); weights already inside.
    rtol : relative eigenvalue threshold below which a direction counts as unexcited.
    Raises ModelError when ``stats`` has no sample or a zero regressor."""
    if stats.N < 1:
        raise ModelError("no samples in the normal equations: nothing to fit")
    lam, V = spectrum(stats.A / stats.N)
    if not lam[0] > 0:
        raise ModelError("the regressor is zero on every sample: the data do not excite the model")
    keep = lam > rtol * lam[0]
    r = int(np.sum(keep))
    s = np.sqrt(lam[keep])
    R = s[:, None] * V[:, keep].T
    d = (V[:, keep].T @ (stats.b / stats.N)) / s
    cond = float(np.sqrt(lam[0] / lam[keep][-1]))
    return R, d, r, cond, (lam, V)


def least_squares(stats, ridge: float = 0.0, rtol: float = RANK_RTOL) -> np.ndarray:
    """Minimum-norm (or ridge-regularised) least-squares theta (p,) from the normal equations.

    stats : normal equations with ``A`` (p, p), ``b`` (p,), ``N`` (samples).
    ridge : > 0 solves ``(A/N + ridge I) theta = b/N``; 0 (default) the minimum-norm solution
        on the directions with eigenvalue > ``rtol`` times the largest."""
    lam, V = spectrum(stats.A / stats.N)
    g = V.T @ (stats.b / stats.N)
    if ridge > 0:
        return V @ (g / (lam + ridge))
    keep = lam > rtol * lam[0]
    return V[:, keep] @ (g[keep] / lam[keep])


def _reduced_least_squares(stats, Z, ridge):
    """argmin over theta = Z z (Z None: all theta) of the least-squares objective."""
    if Z is None:
        return least_squares(stats, ridge=ridge)
    reduced = type(stats)(Z.T @ stats.A @ Z, Z.T @ stats.b, stats.c, stats.N, stats.n)
    return Z @ least_squares(reduced, ridge=ridge)


@dataclass
class ConstrainedLeastSquares:
    """Weighted least squares under LMI and linear equality constraints (module docstring).

    Settings: ridge (>= 0, relative to the mean eigenvalue of A/N) keeps unexcited directions
    bounded; solver "CLARABEL" (default) or "SCS"; fallback solver tried when the first fails
    (None: no fallback); scs_eps for SCS; verbose passes cvxpy's solver log through.  `fit(stats, lmis=(), equalities=None)` returns self with
    theta_ (p,), status_, solver_, solve_time_, margins_ (LMI name -> min eigenvalue - eps),
    equality_residual_, rank_, cond_, objective_ (mean weighted squared residual per sample).
    """

    ridge: float = 1e-9
    solver: str = "CLARABEL"
    fallback: str | None = "SCS"
    scs_eps: float = 1e-9
    verbose: bool = False
    theta_: np.ndarray | None = field(default=None, init=False, repr=False)

    def fit(self, stats, lmis=(), equalities=None) -> "ConstrainedLeastSquares":
        import cvxpy as cp

        if self.ridge < 0:
            raise ModelError(f"ridge must be >= 0, got {self.ridge}")
        R, d, self.rank_, self.cond_, (lam, _) = compress(stats)
        p = stats.p
        ridge = self.ridge * float(np.mean(np.abs(lam)))
        lmis = list(lmis)
        E = None if equalities is None or len(equalities) == 0 else np.asarray(equalities, float)
        if E is not None and E.shape[1] != p:
            raise ModelError(f"equality constraints have {E.shape[1]} columns, expected p = {p}")
        for lmi in lmis:
            if lmi.B.ndim != 4 or lmi.B.shape[-1] != p or lmi.B.shape[1] != lmi.B.shape[2]:
                raise ModelError(f"LMI {lmi.name!r}: B must be (k, m, m, {p}), got {lmi.B.shape}")
        t0 = time.perf_counter()
        Z = None
        if E is not None:
            from scipy.linalg import null_space  # lazy: scipy.linalg is slow to import (CLI start-up)

            Z = null_space(E / np.maximum(np.linalg.norm(E, axis=1, keepdims=True), 1e-300), rcond=1e-10)
            if Z.shape[1] == 0:
                raise SolverError("the equality constraints leave no free parameter (E theta = 0 forces theta = 0)")
        # the unconstrained (minimum-norm) optimum, equalities eliminated, is the answer when it
        # satisfies the LMIs; the ridge only serves the conic solver (strict convexity)
        theta = _reduced_least_squares(stats, Z, 0.0)
        if all(lmi.margin(theta) >= -FEASIBILITY_RTOL * (1.0 + np.abs(lmi.values(theta)).max()) for lmi in lmis):
            self.status_ = "optimal"
            self.solver_ = "closed-form" + (" (constraints inactive)" if lmis else "")
        else:
            # scale so that the data term is O(1): cvxpy solvers work in absolute tolerances
            scale = 1.0 / max(float(d @ d), 1e-300)
            z = cp.Variable(p if Z is None else Z.shape[1])
            theta_v = z if Z is None else Z @ z
            objective = scale * (cp.sum_squares(R @ theta_v - d) + ridge * cp.sum_squares(z))
            cons = []
            for lmi in lmis:
                k, m = lmi.B.shape[0], lmi.B.shape[1]
                Bz = lmi.B.reshape(k * m * m, p) if Z is None else lmi.B.reshape(k * m * m, p) @ Z
                flat = Bz @ z
                for s in range(k):
                    X = cp.reshape(flat[s * m * m:(s + 1) * m * m], (m, m), order="C")
                    if lmi.c is not None:
                        X = X + lmi.c[s]
                    cons.append(0.5 * (X + X.T) >> lmi.eps * np.eye(m))
            problem = cp.Problem(cp.Minimize(objective), cons)
            options = {"SCS": {"eps": self.scs_eps, "max_iters": 200_000},
                       "CLARABEL": {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10}}
            sol = solve_conic(problem, [z], [self.solver, self.fallback], options, verbose=self.verbose,
                              what="constrained least squares",
                              hint="The constraints may be infeasible (lower eps, or check that the data excite the model)")
            theta = np.array(z.value) if Z is None else Z @ np.array(z.value)
            self.status_, self.solver_ = sol.status, sol.solver
        self.solve_time_ = time.perf_counter() - t0
        self.theta_ = theta
        self.margins_ = {lmi.name: lmi.margin(theta) for lmi in lmis}
        self.equality_residual_ = 0.0 if E is None else float(np.max(np.abs(E @ theta)))
        self.objective_ = float(stats.rss(theta) / stats.N)
        return self
