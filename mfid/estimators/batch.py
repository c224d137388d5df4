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

Refinement (``refine=True``, default): the solver's point is accurate to its tolerances (about 1e-10), so
two fits of statistics that differ by round-off (streamed and in-memory) differ at that level.  Near the
optimum each active LMI whose smallest eigenvalue is simple is the smooth equality
``lambda_min(X_s(theta)) = eps_s`` (gradient ``u^T B_k u``, Hessian ``2 sum_j (u^T B_k u_j)(u^T B_l u_j) /
(lambda_min - lambda_j)``), and one whose eigenvalues all sit at eps the linear rows ``X_s = eps_s I``; Newton steps
on the KKT system of the active set, with an active-set check (add a violated LMI, drop one with a negative
multiplier, or keep only the smallest eigenvalue of a whole-matrix one), reach the exact optimum to round-off.
Each step is solved in least-squares form (``min ||J dz + r||`` on the null space of the active rows, J the square
root of the Lagrangian's Hessian), not through the normal equations of the KKT matrix, and Newton stops after two
consecutive negligible steps.  The refined point is kept only when every LMI holds and the multipliers are
non-negative; otherwise (a repeated smallest eigenvalue at an active LMI, no convergence) the problem is solved
once more with its objective scaled to 1 (the compressed objective carries no residual outside the span of R and
can sit far below ``||d||^2``, where the absolute tolerances resolve the optimum only roughly) and refined again;
failing that the solver's point stays (``refined_``).

Square-root statistics: a :class:`SquareRootNormalEquations` (e.g. the merged TSQR factor of a streamed fit)
is decomposed from its root's SVD, so the directions a nearly rank-deficient regressor excites weakly are
resolved to ``eps cond(Y)`` rather than the ``eps cond(Y)^2`` of the eigen-decomposition of ``A = Y^T Y``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from mfid.errors import ModelError, SolverError
from mfid.estimators.conic import solve_conic
from mfid.regressors.dynamics_informed import NormalEquations

__all__ = ["LMI", "ConstrainedLeastSquares", "SquareRootNormalEquations", "least_squares", "compress", "spectrum"]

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


@dataclass
class SquareRootNormalEquations(NormalEquations):
    """Normal equations that also carry a square root of the data: ``root = [R | z]`` (k, p + 1) with
    ``A = R^T R``, ``b = R^T z``, ``c = ||z||^2`` (for example the R factor of ``[Y | tau]`` by TSQR;
    R need not be square or triangular).  :func:`compress`, :func:`least_squares` and
    :class:`ConstrainedLeastSquares` then work from the SVD of R: a direction excited at ``sigma_i``
    is resolved to ``eps sigma_1 / sigma_i`` instead of the ``eps (sigma_1 / sigma_i)^2`` of the
    eigen-decomposition of A (cond(A) = cond(Y)^2).  Build with :meth:`from_root`.

    Attributes: A (p, p), b (p,), c, N (samples), n (joints) as :class:`NormalEquations`; root (k, p + 1) = [R | z].
    """

    root: np.ndarray | None = None

    @classmethod
    def from_root(cls, root, N: int, n: int) -> "SquareRootNormalEquations":
        """Statistics of ``root`` (k, p + 1) = [R | z] over N samples of n joints (A, b, c formed from it).

        Raises ModelError for a root that is not a 2-D array with at least two columns."""
        root = np.asarray(root, dtype=float)
        if root.ndim != 2 or root.shape[1] < 2:
            raise ModelError(f"root must be (k, p + 1) = [R | z], got shape {root.shape}")
        R, z = root[:, :-1], root[:, -1]
        A = R.T @ R
        return cls(0.5 * (A + A.T), R.T @ z, float(z @ z), int(N), int(n), root)

    @classmethod
    def from_data(cls, Y, tau, weights=None, chunk_rows: int = 4096) -> "SquareRootNormalEquations":
        """Statistics of the pooled rows ``[Y | tau]`` (every joint's rows, weighted by sqrt(w_j)), the root being
        their R factor built chunk by chunk (TSQR; memory of one chunk).

        Y : (N, n, p) regressor; tau : (N, n) [N m]; weights : (n,) per-joint weights w_j or None (1).
        Raises ModelError on inconsistent shapes."""
        Y, tau = np.asarray(Y, dtype=float), np.asarray(tau, dtype=float)
        if Y.ndim != 3 or tau.shape != Y.shape[:2]:
            raise ModelError(f"from_data needs Y (N, n, p) and tau (N, n), got {Y.shape} and {tau.shape}")
        N, n, p = Y.shape
        w = np.ones(n) if weights is None else np.sqrt(np.asarray(weights, dtype=float))
        R = np.zeros((0, p + 1))
        for a in range(0, N, max(1, int(chunk_rows))):
            X = np.concatenate([Y[a:a + chunk_rows] * w[:, None], (tau[a:a + chunk_rows] * w)[..., None]], axis=2)
            R = np.linalg.qr(np.vstack([R, X.reshape(-1, p + 1)]), mode="r")
        return cls.from_root(R, N, n)

    def rss(self, theta) -> float:
        """Residual sum of squares ``||R theta - z||^2`` at theta (p,), without the cancellation of
        ``c - 2 b.theta + theta^T A theta``."""
        theta = np.asarray(theta, dtype=float)
        if theta.shape != (self.p,):
            raise ModelError(f"theta has shape {theta.shape}, expected ({self.p},)")
        r = self.root[:, :-1] @ theta - self.root[:, -1]
        return float(r @ r)

    def restricted(self, Z) -> "SquareRootNormalEquations":
        """The statistics of theta = Z z: root ``[R Z | z]``."""
        return type(self).from_root(np.hstack([self.root[:, :-1] @ Z, self.root[:, -1:]]), self.N, self.n)


def _decomposition(stats):
    """lam (p,) descending eigenvalues of A/N, V (p, p) eigenvectors, e (p,) the data in that basis:
    ``V^T b / N = sqrt(lam) e``.  From the SVD of R when ``stats`` carries a root, else from A."""
    root = getattr(stats, "root", None)
    p = stats.p
    if root is None:
        lam, V = spectrum(stats.A / stats.N)
        g = V.T @ (stats.b / stats.N)
        with np.errstate(divide="ignore", invalid="ignore"):
            e = np.where(lam > 0, g / np.sqrt(np.where(lam > 0, lam, 1.0)), 0.0)
        return lam, V, e
    scale = 1.0 / np.sqrt(stats.N)
    U, sv, Wt = np.linalg.svd(root[:, :-1] * scale, full_matrices=True)
    lam, e = np.zeros(p), np.zeros(p)
    lam[: sv.size] = sv**2
    e[: sv.size] = (U.T @ (root[:, -1] * scale))[: sv.size]
    return lam, Wt.T, e


def compress(stats, rtol: float = RANK_RTOL):
    """R (r, p), d (r,), rank r, condition number of Y (sqrt of A's) and the eigen-decomposition.

    R^T R = A / N and R^T d = b / N restricted to the excited directions (lambda > rtol lambda_max).

    stats : normal equations with ``A`` (p, p), ``b`` (p,), ``N`` (samples); weights already inside
    (a :class:`SquareRootNormalEquations` is decomposed from its root: more accurate on weak directions).
    rtol : relative eigenvalue threshold below which a direction counts as unexcited.
    Raises ModelError when ``stats`` has no sample or a zero regressor."""
    if stats.N < 1:
        raise ModelError("no samples in the normal equations: nothing to fit")
    lam, V, e = _decomposition(stats)
    if not lam[0] > 0:
        raise ModelError("the regressor is zero on every sample: the data do not excite the model")
    keep = lam > rtol * lam[0]
    r = int(np.sum(keep))
    s = np.sqrt(lam[keep])
    R = s[:, None] * V[:, keep].T
    d = e[keep]
    cond = float(np.sqrt(lam[0] / lam[keep][-1]))
    return R, d, r, cond, (lam, V)


def least_squares(stats, ridge: float = 0.0, rtol: float = RANK_RTOL) -> np.ndarray:
    """Minimum-norm (or ridge-regularised) least-squares theta (p,) from the normal equations.

    stats : normal equations with ``A`` (p, p), ``b`` (p,), ``N`` (samples) (or a
        :class:`SquareRootNormalEquations`, solved from its root).
    ridge : > 0 solves ``(A/N + ridge I) theta = b/N``; 0 (default) the minimum-norm solution
        on the directions with eigenvalue > ``rtol`` times the largest."""
    if getattr(stats, "root", None) is None:  # the eigen-decomposition of A, as formed
        lam, V = spectrum(stats.A / stats.N)
        g = V.T @ (stats.b / stats.N)
        if ridge > 0:
            return V @ (g / (lam + ridge))
        keep = lam > rtol * lam[0]
        return V[:, keep] @ (g[keep] / lam[keep])
    lam, V, e = _decomposition(stats)
    s = np.sqrt(lam)
    if ridge > 0:
        return V @ (s * e / (lam + ridge))
    keep = lam > rtol * lam[0]
    return V[:, keep] @ (e[keep] / s[keep])


def _reduced_least_squares(stats, Z, ridge):
    """argmin over theta = Z z (Z None: all theta) of the least-squares objective."""
    if Z is None:
        return least_squares(stats, ridge=ridge)
    if getattr(stats, "root", None) is not None:
        return Z @ least_squares(stats.restricted(Z), ridge=ridge)
    reduced = type(stats)(Z.T @ stats.A @ Z, Z.T @ stats.b, stats.c, stats.N, stats.n)
    return Z @ least_squares(reduced, ridge=ridge)


@dataclass
class ConstrainedLeastSquares:
    """Weighted least squares under LMI and linear equality constraints (module docstring).

    Settings: ridge (>= 0, relative to the mean eigenvalue of A/N) keeps unexcited directions
    bounded; solver "CLARABEL" (default) or "SCS"; fallback solver tried when the first fails
    (None: no fallback); scs_eps for SCS; verbose passes cvxpy's solver log through; refine (default True)
    refines a solver's point to the exact optimum (module docstring).  `fit(stats, lmis=(), equalities=None)` returns self with
    theta_ (p,), status_, solver_, solve_time_, margins_ (LMI name -> min eigenvalue - eps),
    equality_residual_, rank_, cond_, objective_ (mean weighted squared residual per sample), refined_ (the
    solver's point refined to the exact optimum, module docstring; ``refine=False`` skips it).
    """

    ridge: float = 1e-9
    solver: str = "CLARABEL"
    fallback: str | None = "SCS"
    scs_eps: float = 1e-9
    verbose: bool = False
    refine: bool = True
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
        Z, self.refined_ = None, False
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
            weight = cp.Parameter(nonneg=True, value=1.0 / max(float(d @ d), 1e-300))
            z = cp.Variable(p if Z is None else Z.shape[1])
            theta_v = z if Z is None else Z @ z
            objective = weight * (cp.sum_squares(R @ theta_v - d) + ridge * cp.sum_squares(z))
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
            Rz, blocks = (R if Z is None else R @ Z), (_blocks(lmis, Z) if self.refine else None)
            for attempt in range(2):
                sol = solve_conic(problem, [z], [self.solver, self.fallback], options, verbose=self.verbose,
                                  what="constrained least squares",
                                  hint="The constraints may be infeasible (lower eps, or check that the data excite the model)")
                zv = np.array(z.value)
                self.refined_ = False
                if not self.refine:
                    break
                polished = _refine(Rz, d, ridge, blocks, zv)
                if polished is not None:
                    zv, self.refined_ = polished, True
                    break
                # the compressed objective (no residual outside the span of R) can sit far below ||d||^2: then the
                # absolute tolerances resolved the optimum only roughly; solve once more with it scaled to 1
                value = float(np.sum((Rz @ zv - d) ** 2) + ridge * zv @ zv)
                if attempt or not 0 < value * weight.value < RESCALE_BELOW:
                    break
                weight.value = 1.0 / value
            theta = zv if Z is None else Z @ zv
            self.status_, self.solver_ = sol.status, sol.solver
        self.solve_time_ = time.perf_counter() - t0
        self.theta_ = theta
        self.margins_ = {lmi.name: lmi.margin(theta) for lmi in lmis}
        self.equality_residual_ = 0.0 if E is None else float(np.max(np.abs(E @ theta)))
        self.objective_ = float(stats.rss(theta) / stats.N)
        return self


#: refinement: an LMI starts active when its margin is below this relative to its matrix scale; the smallest
#: eigenvalue of an active LMI must be separated from the next by this (relative) to be a smooth constraint
ACTIVE_RTOL, EIGEN_GAP_RTOL = 1e-6, 1e-8
#: refinement: an active LMI whose eigenvalues all lie within this (relative) of eps at the solver's point starts as
#: the whole matrix at eps (X = eps I: linear rows); interior-point points resolve such clusters only to ~1e-6
CLUSTER_RTOL = 1e-4
#: refinement failed and the solver's scaled objective is below this: solve again with the objective scaled to 1
RESCALE_BELOW = 1e-3
#: refinement: Newton stops after CONVERGED_STEPS consecutive full steps whose decrement is below DECREMENT_RTOL
#: relative to the objective
DECREMENT_RTOL, CONVERGED_STEPS, ACTIVE_ROUNDS, NEWTON_STEPS = 1e-15, 2, 20, 30


def _blocks(lmis, Z):
    """Every matrix constraint as (Bsym (m, m, q), c (m, m), eps) in the solver's variable (theta, or z with
    theta = Z z)."""
    out = []
    for lmi in lmis:
        B = 0.5 * (lmi.B + np.swapaxes(lmi.B, 1, 2))
        if Z is not None:
            B = B @ Z
        for s in range(B.shape[0]):
            c = np.zeros(B.shape[1:3]) if lmi.c is None else 0.5 * (lmi.c[s] + lmi.c[s].T)
            out.append((B[s], c, float(lmi.eps)))
    return out


def _eig(block, z):
    Bs, c, eps = block
    X = np.einsum("ijk,k->ij", Bs, z) + c
    lam, U = np.linalg.eigh(0.5 * (X + X.T))
    return lam, U, 1.0 + float(np.abs(X).max())


def _block_rows(block, z, full):
    """Equality rows of an active LMI at z.  ``full``: the whole matrix at eps, the linear rows ``X_ij = eps delta_ij``
    (i <= j; G None: no curvature).  Else its simple smallest eigenvalue, one smooth row ``lambda_min = eps``
    (gradient, value, and G (m - 1, q) with Hessian ``-2 G^T G``: rows ``u^T B_k u_j / sqrt(lambda_j - lambda_min)``),
    or None when that eigenvalue is repeated (not smooth)."""
    Bs, c, eps = block
    if full:
        m = Bs.shape[0]
        iu = np.triu_indices(m)
        X = np.einsum("ijk,k->ij", Bs, z) + c
        return Bs[iu], (X - eps * np.eye(m))[iu], None
    lam, U, scale = _eig(block, z)
    if lam.size > 1 and lam[1] - lam[0] <= EIGEN_GAP_RTOL * scale:
        return None
    u = U[:, 0]
    W = np.einsum("i,ijk,jl->lk", u, Bs, U[:, 1:])  # (m - 1, q): u^T B_k u_j
    G = W / np.sqrt(lam[1:] - lam[0])[:, None]
    return np.einsum("i,ijk,j->k", u, Bs, u)[None], np.array([lam[0] - eps]), G


def _multiplier_sign(mu, m_rows, m):
    """The smallest eigenvalue of an active LMI's multiplier (>= 0 at a KKT point): mu itself for one row,
    the matrix S (S_ii = mu_ii, S_ij = mu_ij / 2) for the entry rows of a whole matrix."""
    if m_rows == 1:
        return float(mu[0])
    S = np.zeros((m, m))
    S[np.triu_indices(m)] = mu
    S = 0.5 * (S + S.T)
    return float(np.linalg.eigvalsh(S)[0])


def _active_step(Rz, d, ridge, blocks, active, z, mu):
    """One Newton step on the KKT system of the active LMIs (module docstring), solved in least-squares form:
    the Lagrangian's Hessian is ``2 J^T J`` with ``J = [Rz; sqrt(ridge) I; sqrt(mu_k) G_k]`` (G_k of
    :func:`_block_rows`, for mu_k > 0), so the step minimises ``||J dz + r||`` (``r = [Rz z - d; sqrt(ridge) z; 0]``)
    subject to the linearised active constraints ``a dz = -h``, by a null-space basis of a and an SVD least-squares
    solve.  Accuracy ``eps cond(J)`` (``eps cond(J)^2`` for the normal equations of the KKT matrix: the weak
    directions of a nearly rank-deficient regressor would move by round-off times 1e9).

    Returns (dz, multipliers per active block, decrement ``dz^T H dz``) or None (a non-smooth active LMI)."""
    q = z.size
    J = [Rz, np.sqrt(ridge) * np.eye(q)]
    r = [Rz @ z - d, np.sqrt(ridge) * z]
    rows, h, sizes = [], [], []
    for k, (i, full) in enumerate(active):
        got = _block_rows(blocks[i], z, full)
        if got is None:
            return None
        a, v, G = got
        if G is not None and mu[k] is not None and float(mu[k][0]) > 0:
            J.append(np.sqrt(float(mu[k][0])) * G)  # curvature of the Lagrangian: convergence rate only
            r.append(np.zeros(G.shape[0]))
        rows.append(a)
        h.append(v)
        sizes.append(a.shape[0])
    J, r = np.vstack(J), np.concatenate(r)
    if rows:
        A, hv = np.concatenate(rows), np.concatenate(h)
        Ua, sa, Vta = np.linalg.svd(A, full_matrices=True)
        ra = int(np.sum(sa > 1e-12 * sa[0])) if sa.size and sa[0] > 0 else 0
        dz0 = -Vta[:ra].T @ ((Ua[:, :ra].T @ hv) / sa[:ra])  # minimum-norm solution of A dz = -h
        N = Vta[ra:].T
    else:
        A, dz0, N = np.zeros((0, q)), np.zeros(q), np.eye(q)
    w = np.linalg.lstsq(J @ N, -(r + J @ dz0), rcond=None)[0] if N.shape[1] else np.zeros(0)
    dz = dz0 + N @ w
    Jdz = J @ dz
    # multipliers: A^T mu = gradient of the quadratic model at the step, 2 J^T (J dz + r)
    mu_all = np.linalg.lstsq(A.T, 2.0 * (J.T @ (Jdz + r)), rcond=None)[0] if rows else np.zeros(0)
    split = np.split(mu_all, np.cumsum(sizes)[:-1]) if sizes else []
    return dz, list(split), 2.0 * float(Jdz @ Jdz)


def _multipliers(Rz, d, ridge, blocks, active, z):
    """Least-squares multipliers of the active blocks at z (``A^T mu = gradient of the objective``): the
    Lagrangian's curvature from the first Newton step on; None for a non-smooth active LMI."""
    rows = [_block_rows(blocks[i], z, full) for i, full in active]
    if any(r is None for r in rows):
        return None
    if not rows:
        return []
    A = np.concatenate([r[0] for r in rows])
    mu = np.linalg.lstsq(A.T, 2.0 * (Rz.T @ (Rz @ z - d) + ridge * z), rcond=None)[0]
    return list(np.split(mu, np.cumsum([r[0].shape[0] for r in rows])[:-1]))


def _refine(Rz, d, ridge, blocks, z0):
    """The exact optimum near the solver's point z0 (module docstring), or None.

    The active set holds (block, full): full for a block whose eigenvalues all sit at eps (:data:`CLUSTER_RTOL`),
    else its smallest eigenvalue.  After Newton converges on it: a violated inactive block joins; an active block with
    a negative multiplier leaves, or, when full, keeps only its smallest eigenvalue."""
    def margins(b, z):
        lam, _, scale = _eig(b, z)
        return (lam - b[2]) / scale

    start = [margins(b, z0) for b in blocks]
    active = [(i, bool(np.all(m <= CLUSTER_RTOL)) and m.size > 1) for i, m in enumerate(start) if m[0] <= ACTIVE_RTOL]
    for _ in range(ACTIVE_ROUNDS):
        z, mu = z0.copy(), _multipliers(Rz, d, ridge, blocks, active, z0)
        if mu is None:
            return None
        small = 0
        for _ in range(NEWTON_STEPS):
            step = _active_step(Rz, d, ridge, blocks, active, z, mu)
            if step is None:
                return None
            dz, mu, dec = step
            z = z + dz
            # converged after CONVERGED_STEPS consecutive negligible steps: a step taken with the multipliers (so the
            # Lagrangian's curvature) of a point far from the optimum can look negligible and is not the end
            small = small + 1 if dec <= DECREMENT_RTOL * max(float(np.sum((Rz @ z - d) ** 2) + ridge * z @ z),
                                                             1e-300) else 0
            if small >= CONVERGED_STEPS:
                break
        else:
            return None
        now = np.array([margins(b, z)[0] for b in blocks])
        inactive = np.setdiff1d(np.arange(len(blocks)), [i for i, _ in active])
        violated = inactive[now[inactive] < -1e-12] if inactive.size else inactive
        signs = [_multiplier_sign(mu[k], mu[k].size, blocks[i][0].shape[0]) for k, (i, _) in enumerate(active)]
        scale = max([1.0] + [float(np.abs(x).max()) for x in mu if x.size])
        if violated.size:
            active.append((int(violated[np.argmin(now[violated])]), False))
        elif signs and min(signs) < -1e-12 * scale:
            k = int(np.argmin(signs))
            if active[k][1]:
                active[k] = (active[k][0], False)
            else:
                active.pop(k)
        else:
            return z
    return None
