"""Batch estimators of base and standard inertial parameters from normal equations.

Arrays in, parameters out (no Pinocchio).  Every estimator works on per-joint least-squares
statistics (a list of :class:`~mfid.regressors.NormalEquations`, one per joint, as returned by
``PhysicalRegressor.joint_normal_equations``; a single pooled ``NormalEquations`` is accepted as
one group) and a base projection (anything with ``base_indices`` (r,), ``K`` (r, p) and
optionally ``names``, such as :class:`mfid.regressors.BaseProjection`, or the equivalent dict; or
``None`` = every column is a base parameter).  With ``Y_b = Y[..., base_indices]`` the base
normal equations are sub-blocks: ``A_b = A[base, base]``, ``b_b = b[base]``.

- :class:`OrdinaryLeastSquares`: ``beta = A_b^-1 b_b``; covariance ``s^2 A_b^-1`` with the pooled
  ``s^2 = RSS / (N n - r)`` (valid when every joint has the same noise level).
- :class:`WeightedLeastSquares` (Gautier): per-joint ``s_j^2 = RSS_j / (N - r/n)`` from the OLS
  residuals, rows weighted by ``1/s_j``: ``A_w = sum_j A_j / s_j^2``, ``beta = A_w^-1 b_w``;
  covariance ``A_w^-1 = (W_b^T Sigma^-1 W_b)^-1``, the Cramér-Rao bound under Gaussian noise.
- :class:`PhysicallyConsistentLeastSquares`: standard parameters ``pi`` under one pseudo-inertia
  LMI per link ``J_i(pi) >= eps I`` (Wensing, Kim, Slotine 2017) and non-negative friction,
  compressed objective ``||R K pi - d||^2 / N`` (``R^T R = A_w``, ``R^T d = b_w``), optional
  log-det prior toward reference (URDF) parameters (Lee, Wensing, Park 2020); cvxpy with Clarabel,
  SCS as fallback.

Diagnostics of every fit (fitted attributes end in ``_``): ``base_parameters_`` (r,),
``covariance_`` (r, r), ``std_`` (r,) absolute standard deviations, ``relative_std_`` (r,)
``%sigma_i = 100 sigma_i / |beta_i|`` (inf where beta_i = 0), ``condition_number_`` (raw base
regressor W_b) and ``condition_number_normalized_`` (columns scaled to unit norm), both of the
*unweighted* regressor, ``residual_rms_`` (groups,) per-joint torque residual RMS (N m),
``sigma_`` (groups,) noise standard deviations used (N m).  Data that do not excite the base
parameters raise :class:`~mfid.errors.ExcitationError` naming the unidentifiable directions.
"""

from __future__ import annotations

import dataclasses
import math
import time
import warnings
from collections.abc import Mapping, Sequence

import numpy as np
import scipy.linalg

from mfid.errors import ExcitationError, ModelError, SolverError
from mfid.regressors.dynamics_informed import NormalEquations

__all__ = [
    "OrdinaryLeastSquares",
    "WeightedLeastSquares",
    "PhysicallyConsistentLeastSquares",
    "pseudo_inertia",
    "pseudo_inertia_map",
    "parameters_from_pseudo_inertia",
    "pseudo_inertia_eigenvalues",
    "monte_carlo_efficiency",
    "MonteCarloResult",
    "MAX_CONDITION",
]

#: Column-normalised condition number above which data count as not exciting the parameters.
MAX_CONDITION = 1e7


# ---------------------------------------------------------------------------------------------
# pseudo-inertia
# ---------------------------------------------------------------------------------------------


def pseudo_inertia_map() -> np.ndarray:
    """Constant T (4, 4, 10) with ``J(pi) = sum_k T[:, :, k] pi_k`` for one link.

    ``pi = [m, h_x, h_y, h_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz]`` (kg, kg m, kg m^2; Pinocchio
    order, inertia about the joint frame), ``J = [[Sigma, h], [h^T, m]]`` (kg, kg m, kg m^2) with
    ``Sigma = 0.5 tr(I) 1 - I``.
    """
    T = np.zeros((4, 4, 10))
    T[3, 3, 0] = 1.0
    for a, k in ((0, 1), (1, 2), (2, 3)):
        T[a, 3, k] = T[3, a, k] = 1.0
    # Sigma_aa = 0.5 (I_xx + I_yy + I_zz) - I_aa
    diag = {0: 4, 1: 6, 2: 9}
    for a in range(3):
        for b, k in diag.items():
            T[a, a, k] = 0.5 if a != b else -0.5
    for (a, b), k in (((0, 1), 5), ((0, 2), 7), ((1, 2), 8)):
        T[a, b, k] = T[b, a, k] = -1.0
    return T


_T = pseudo_inertia_map()


def pseudo_inertia(parameters) -> np.ndarray:
    """Pseudo-inertia J (4, 4) of one link's 10 parameters, or (L, 4, 4) of (L, 10) / (10 L,)."""
    pi = np.asarray(parameters, dtype=float)
    if pi.shape == (10,):
        return _T @ pi
    if pi.ndim == 1 and pi.size % 10 == 0:
        pi = pi.reshape(-1, 10)
    if pi.ndim != 2 or pi.shape[1] != 10:
        raise ModelError(f"expected 10 parameters per link, shape (10,), (L, 10) or (10 L,), got {pi.shape}")
    return np.einsum("abk,lk->lab", _T, pi)


def pseudo_inertia_eigenvalues(parameters, n_links: int | None = None) -> np.ndarray:
    """Eigenvalues (n_links, 4), ascending, of every link's pseudo-inertia.

    ``parameters`` (p,) standard vector whose first ``10 n_links`` entries are the link blocks
    (default: all of it, p a multiple of 10).  Physically consistent iff every eigenvalue >= 0.
    """
    pi = np.asarray(parameters, dtype=float).ravel()
    if n_links is None:
        if pi.size % 10:
            raise ModelError(f"{pi.size} parameters is not a multiple of 10: pass n_links")
        n_links = pi.size // 10
    if 10 * int(n_links) > pi.size:
        raise ModelError(f"n_links = {n_links} needs {10 * n_links} parameters, got {pi.size}")
    return np.linalg.eigvalsh(pseudo_inertia(pi[: 10 * int(n_links)]))


# ---------------------------------------------------------------------------------------------
# shared machinery
# ---------------------------------------------------------------------------------------------


@dataclasses.dataclass
class _Problem:
    """Base-restricted per-group statistics."""

    A: np.ndarray  # (G, r, r)
    b: np.ndarray  # (G, r)
    c: np.ndarray  # (G,)
    rows: np.ndarray  # (G,) rows per group (samples x joints)
    N: int  # samples
    base_indices: np.ndarray
    K: np.ndarray
    names: list

    @property
    def r(self):
        return self.K.shape[0]

    def rss(self, x):
        """Per-group residual sums of squares (G,), clipped at 0 (cancellation)."""
        v = self.c - 2.0 * self.b @ x + np.einsum("i,gij,j->g", x, self.A, x)
        return np.maximum(v, 0.0)


def _as_groups(equations) -> list:
    if isinstance(equations, NormalEquations):
        return [equations]
    if isinstance(equations, Sequence) and equations and all(isinstance(e, NormalEquations) for e in equations):
        return list(equations)
    raise ModelError(
        "expected a list of per-joint NormalEquations (PhysicalRegressor.joint_normal_equations) "
        f"or one NormalEquations, got {type(equations).__name__}"
    )


def _base_arrays(base, p: int):
    if base is None:
        return np.arange(p), np.eye(p), [f"theta[{i + 1}]" for i in range(p)]
    if isinstance(base, Mapping):
        idx, K, names = base.get("base_indices"), base.get("K"), base.get("names")
    else:
        idx, K, names = getattr(base, "base_indices", None), getattr(base, "K", None), getattr(base, "names", None)
    if idx is None or K is None:
        raise ModelError(
            "base must provide base_indices and K (a BaseProjection from mfid.regressors.base_parameters), "
            f"got {type(base).__name__}"
        )
    idx = np.asarray(idx, dtype=int).ravel()
    K = np.asarray(K, dtype=float)
    r = idx.size
    if K.shape != (r, p):
        raise ModelError(f"base projection K has shape {K.shape}, expected ({r}, {p}) for {r} base indices and p = {p}")
    if np.abs(K[np.arange(r), idx] - 1.0).max(initial=0.0) > 1e-12:
        raise ModelError("base projection is inconsistent: K[:, base_indices] must be the identity")
    names = [f"base[{i + 1}]" for i in range(r)] if names is None else [str(s) for s in names]
    if len(names) != r:
        raise ModelError(f"base projection has {len(names)} names for {r} base parameters")
    return idx, K, names


def _prepare(equations, base) -> _Problem:
    groups = _as_groups(equations)
    p = groups[0].p
    if any(g.p != p for g in groups):
        raise ModelError(f"normal equations have different parameter counts {sorted({g.p for g in groups})}")
    idx, K, names = _base_arrays(base, p)
    ix = np.ix_(idx, idx)
    A = np.stack([g.A[ix] for g in groups])
    b = np.stack([g.b[idx] for g in groups])
    c = np.array([g.c for g in groups], dtype=float)
    rows = np.array([g.N * g.n for g in groups], dtype=float)
    prob = _Problem(A, b, c, rows, int(groups[0].N), idx, K, names)
    if rows.sum() <= prob.r:
        raise ExcitationError(
            f"{int(rows.sum())} torque samples cannot determine {prob.r} base parameters: "
            "use a longer log (at least several times more samples than parameters)"
        )
    return prob


def _factor(A: np.ndarray, names, max_condition: float, raw: bool = True):
    """Column-normalised eigen-analysis of a normal matrix A (r, r).

    Returns (D, L, cond_raw, cond_normalized) with D = diag(A)^-1/2 and L the Cholesky factor of
    D A D (cond_raw = 1.0 placeholder unless ``raw``).  Raises ExcitationError when columns
    vanish or cond(normalized) > max_condition.
    """
    diag = np.diag(A).copy()
    dmax = float(diag.max(initial=0.0))
    dead = np.flatnonzero(diag <= 1e-24 * max(dmax, 1e-300))
    if dead.size or dmax <= 0:
        listed = ", ".join(_short(names[i]) for i in dead[:12]) + (" ..." if dead.size > 12 else "")
        raise _excitation_error(
            f"the data do not excite {dead.size} base parameter(s): their regressor columns are zero "
            f"({listed}). Move every joint with varying velocity and acceleration, or drop those "
            "parameters (friction blocks, joints) from the regressor",
            parameters=[names[i] for i in dead],
        )
    D = 1.0 / np.sqrt(diag)
    An = D[:, None] * A * D[None, :]
    # eigenvalues only (eigenvectors and matrix right-hand sides are much slower in threaded
    # BLAS on small matrices); eigenvectors are computed on the error path only
    lam = np.linalg.eigvalsh(An)
    lam_raw = np.linalg.eigvalsh(A) if raw else np.array([1.0])
    cond_n = math.sqrt(lam[-1] / lam[0]) if lam[0] > 0 else math.inf
    cond_raw = math.sqrt(lam_raw[-1] / lam_raw[0]) if lam_raw[0] > 0 else math.inf
    if not cond_n <= max_condition:
        lam, V = np.linalg.eigh(An)
        weak = np.flatnonzero(lam <= lam[-1] / max_condition**2)
        dirs, flagged = [], []
        for k in weak[:6]:
            v = V[:, k]
            order = np.argsort(-np.abs(v))
            top = [i for i in order[:4] if abs(v[i]) >= 0.25 * abs(v[order[0]])]
            flagged += [names[i] for i in top if names[i] not in flagged]
            dirs.append(" ".join(f"{v[i]:+.2f} {_short(names[i])}" for i in top))
        raise _excitation_error(
            f"the data do not excite {weak.size} direction(s) of the base parameters (condition number of "
            f"the column-normalised base regressor {cond_n:.3g} > {max_condition:.3g}): "
            + "; ".join(f"[{d}]" for d in dirs)
            + (" ..." if weak.size > 6 else "")
            + ". Move every joint with varying velocity and acceleration (an exciting trajectory), "
            "or remove those parameters from the model",
            parameters=flagged,
        )
    try:
        L = scipy.linalg.cholesky(An, lower=True)
    except np.linalg.LinAlgError as exc:  # pragma: no cover - guarded by the eigenvalue check
        raise ExcitationError(f"base normal matrix is not positive definite ({exc})") from exc
    return D, L, cond_raw, cond_n


def _short(name: str, width: int = 40) -> str:
    """A base parameter's symbolic name cut to its leading term when long."""
    if len(name) <= width:
        return name
    head = name.split(" ")[0]
    return f"({head} + {name.count(' + ') + name.count(' - ')} more terms)"


def _excitation_error(message: str, parameters) -> ExcitationError:
    """ExcitationError with the flagged parameter names in its ``parameters`` attribute."""
    err = ExcitationError(message)
    err.parameters = list(parameters)
    return err


def _solve(D, L, b):
    """x = A^-1 b with A = D^-1 L L^T D^-1."""
    return D * scipy.linalg.cho_solve((L, True), D * b)


def _inverse(D, L):
    """A^-1 = D (L L^T)^-1 D, symmetric."""
    Ln = np.linalg.inv(L)
    return D[:, None] * (Ln.T @ Ln) * D[None, :]


def _sigma_from_residuals(prob: _Problem, x, floor: float):
    """Per-group noise std s_j = sqrt(RSS_j / (rows_j - r rows_j / rows)) with a relative floor."""
    rss = prob.rss(x)
    dof = prob.rows - prob.r * prob.rows / prob.rows.sum()
    s = np.sqrt(rss / dof)
    rms_tau = np.sqrt(np.maximum(prob.c, 0.0) / prob.rows)
    s = np.maximum(s, floor * rms_tau)
    if not (s > 0).any():
        return np.ones_like(s)
    return np.where(s > 0, s, s.max())


def _check_sigma(sigma, G):
    s = np.asarray(sigma, dtype=float).ravel()
    if s.size == 1:
        s = np.full(G, float(s[0]))
    if s.shape != (G,) or not np.isfinite(s).all() or (s <= 0).any():
        raise ModelError(
            f"sigma must be {G} positive finite noise standard deviations (N m), got {np.asarray(sigma)!r}"
        )
    return s


def _positive(x, name):
    try:
        v = float(x)
    except (TypeError, ValueError):
        raise ModelError(f"{name} must be a positive number, got {x!r}") from None
    if not v > 0:
        raise ModelError(f"{name} must be > 0, got {x!r}")
    return v


class _LeastSquaresBase:
    """Shared fitted attributes and reporting."""

    def _finish(self, prob: _Problem, x, cov, sigma, cond_raw, cond_n):
        self.base_parameters_ = x
        self.covariance_ = 0.5 * (cov + cov.T)
        self.std_ = np.sqrt(np.maximum(np.diag(self.covariance_), 0.0))
        with np.errstate(divide="ignore", invalid="ignore"):
            self.relative_std_ = np.where(x != 0, 100.0 * self.std_ / np.abs(x), np.inf)
        self.condition_number_ = cond_raw
        self.condition_number_normalized_ = cond_n
        self.rss_ = prob.rss(x)
        self.residual_rms_ = np.sqrt(self.rss_ / prob.rows)
        self.sigma_ = np.asarray(sigma, dtype=float)
        self.n_samples_ = prob.N
        self.names_ = list(prob.names)
        self.base_indices_ = prob.base_indices
        self.K_ = prob.K
        return self

    def _unweighted(self, prob):
        A = prob.A.sum(0)
        D, L, cond_raw, cond_n = _factor(A, prob.names, self.max_condition)
        return A, D, L, cond_raw, cond_n

    def to_pandas(self):
        """Table (pandas DataFrame) of base parameters: name, value, std, relative std in %."""
        import pandas as pd

        return pd.DataFrame(
            {
                "name": self.names_,
                "value": self.base_parameters_,
                "std": self.std_,
                "relative_std_percent": self.relative_std_,
            }
        )

    def rss(self, equations) -> np.ndarray:
        """Per-group residual sums of squares (N^2 m^2) of held-out statistics (same layout as
        in fit) at the fitted base parameters."""
        prob = _prepare(equations, {"base_indices": self.base_indices_, "K": self.K_, "names": self.names_})
        return prob.rss(self.base_parameters_)


class OrdinaryLeastSquares(_LeastSquaresBase):
    """Ordinary least squares on the base parameters: ``beta = A_b^-1 b_b`` (module docstring).

    max_condition : column-normalised condition number above which :meth:`fit` raises
        ExcitationError (default 1e7).
    Fitted: see the module docstring; ``covariance_ = s^2 A_b^-1`` with ``s^2 = RSS / (N n - r)``.
    """

    def __init__(self, *, max_condition: float = MAX_CONDITION):
        self.max_condition = _positive(max_condition, "max_condition")

    def fit(self, equations, base=None) -> "OrdinaryLeastSquares":
        """Fit from per-joint normal equations (list) and a base projection; returns self.

        Raises ExcitationError (unexcited data), ModelError (inconsistent inputs)."""
        prob = _prepare(equations, base)
        A, D, L, cond_raw, cond_n = self._unweighted(prob)
        x = _solve(D, L, prob.b.sum(0))
        s2 = float(prob.rss(x).sum() / (prob.rows.sum() - prob.r))
        sigma = np.full(len(prob.rows), math.sqrt(s2))
        return self._finish(prob, x, s2 * _inverse(D, L), sigma, cond_raw, cond_n)


class WeightedLeastSquares(_LeastSquaresBase):
    """Weighted least squares with per-joint noise levels (Gautier).

    ``s_j^2 = RSS_j^OLS / (N - r/n)`` (per-joint share of the N n - r degrees of freedom), floored
    at ``sigma_floor * rms(tau_j)`` so noise-free data stay finite; rows weighted by ``1/s_j``:
    ``A_w = sum_j A_j / s_j^2``, ``b_w = sum_j b_j / s_j^2``, ``beta = A_w^-1 b_w``,
    ``covariance_ = A_w^-1`` (Cramér-Rao bound with the estimated noise).

    sigma : known per-joint noise std (N m), (n,) or scalar; skips the OLS step.
    iterations : re-estimations of s_j from the latest residuals (1 = Gautier's two-step).
    sigma_floor : relative floor of s_j (default 1e-6: no torque measurement is better than 1 ppm
        of its RMS; keeps noise-free simulated data finite).  max_condition : as for OLS.
    """

    def __init__(
        self, *, sigma=None, iterations: int = 1, sigma_floor: float = 1e-6, max_condition: float = MAX_CONDITION
    ):
        if isinstance(iterations, bool) or not isinstance(iterations, (int, np.integer)) or iterations < 1:
            raise ModelError(f"iterations must be a positive integer, got {iterations!r}")
        self.sigma = sigma
        self.iterations = int(iterations)
        self.sigma_floor = _positive(sigma_floor, "sigma_floor")
        self.max_condition = _positive(max_condition, "max_condition")

    def fit(self, equations, base=None) -> "WeightedLeastSquares":
        """Fit from per-joint normal equations (list) and a base projection; returns self."""
        prob = _prepare(equations, base)
        _, D, L, cond_raw, cond_n = self._unweighted(prob)
        if self.sigma is not None:
            s = _check_sigma(self.sigma, len(prob.rows))
            iters = 0
        else:
            x = _solve(D, L, prob.b.sum(0))
            iters = self.iterations
        for _ in range(max(iters, 1)):
            if self.sigma is None:
                s = _sigma_from_residuals(prob, x, self.sigma_floor)
            w = 1.0 / s**2
            Aw = np.einsum("g,gij->ij", w, prob.A)
            Dw, Lw, _, _ = _factor(Aw, prob.names, self.max_condition, raw=False)
            x = _solve(Dw, Lw, w @ prob.b)
        self.weights_ = w
        return self._finish(prob, x, _inverse(Dw, Lw), s, cond_raw, cond_n)


class PhysicallyConsistentLeastSquares(_LeastSquaresBase):
    """Standard parameters under per-link pseudo-inertia LMIs, fitted through the base projection.

    Problem (cvxpy variable ``pi`` (p,): ``10 n_links`` link parameters first, then friction)::

        minimise   ||R K pi - d||^2 / N
                   + gamma sum_i [tr(J0_i^-1 J_i) - logdet J_i + logdet J0_i - 4]   (prior, optional)
        subject to J_i(pi) >= eps I (4x4, every link),   pi[nonnegative] >= 0

    with ``R^T R = A_w = sum_j A_j / s_j^2`` (Cholesky of the base normal matrix, whitened by the
    per-joint noise), ``R^T d = b_w``, N samples; ``tr(Q_i) - logdet(Q_i) - 4`` with
    ``Q_i = L0^-1 J_i L0^-T`` is the log-det divergence of Lee, Wensing and Park (2020).

    n_links : number of link blocks (10 parameters each) at the start of pi.
    nonnegative : indices of pi constrained >= 0 (viscous, Coulomb, armature; see
        ``PhysicalRegressor.nonnegative_indices``).
    prior : reference standard parameters (p,) (URDF/CAD), needed for ``prior_weight``; every
        link's J0 must be positive definite.  prior_weight : gamma (None = no prior; ~1e-3).
    eps : LMI margin (kg, kg m^2), default 1e-8.
    weighting : ``"wls"`` (per-joint s_j from OLS residuals, default), ``"ols"`` (one pooled s),
        or an array of known per-joint noise std (N m).
    solver : cvxpy solver name (default ``"CLARABEL"``); fallback : tried when it fails
        (default ``"SCS"``, None for none); solver_options : dict of options per solver name.
    Fitted (beyond the common ones): ``parameters_`` (p,) standard parameters with
    ``parameter_names_`` (from ``base.parameter_names`` when present), ``pseudo_inertia_eigenvalues_``
    (n_links, 4), ``status_``, ``solver_``, ``solve_time_`` (s, wall time of every attempted
    ``problem.solve`` including cvxpy's compilation), ``objective_``, ``data_term_``,
    ``prior_term_``, ``attempts_`` (list of (solver, status)), ``polished_`` (links whose
    solver point was projected onto the LMI, with the eigenvalue before; see ``_polish``).
    ``data_term_`` is the whitened RSS / N (about n for a good fit with the right noise levels),
    ``prior_term_`` the divergence sum, ``objective_ = data_term_ + prior_weight * prior_term_``.
    ``covariance_`` is the unconstrained Cramér-Rao bound ``A_w^-1`` (exact when no constraint
    is active).
    Raises SolverError when no solver returns an optimal solution, ExcitationError for
    unexcited data, ModelError for inconsistent inputs or an inconsistent prior.
    """

    def __init__(
        self,
        n_links: int,
        *,
        nonnegative=(),
        prior=None,
        prior_weight: float | None = None,
        eps: float = 1e-8,
        weighting="wls",
        sigma_floor: float = 1e-6,
        solver: str = "CLARABEL",
        fallback: str | None = "SCS",
        solver_options: dict | None = None,
        max_condition: float = MAX_CONDITION,
        verbose: bool = False,
    ):
        if isinstance(n_links, bool) or not isinstance(n_links, (int, np.integer)) or n_links < 1:
            raise ModelError(f"n_links must be a positive integer, got {n_links!r}")
        self.n_links = int(n_links)
        self.nonnegative = np.asarray(nonnegative, dtype=int).ravel()
        self.prior = None if prior is None else np.asarray(prior, dtype=float).ravel()
        self.prior_weight = None if prior_weight is None else float(prior_weight)
        if self.prior_weight is not None:
            if not self.prior_weight >= 0:
                raise ModelError(f"prior_weight must be >= 0 or None, got {prior_weight!r}")
            if self.prior is None:
                raise ModelError("prior_weight needs prior: the reference standard parameters (e.g. the URDF's)")
        self.eps = float(eps)
        if not self.eps >= 0:
            raise ModelError(f"eps must be >= 0, got {eps!r}")
        if isinstance(weighting, str) and weighting not in ("wls", "ols"):
            raise ModelError(f"weighting must be 'wls', 'ols' or per-joint noise std, got {weighting!r}")
        self.weighting = weighting
        self.sigma_floor = _positive(sigma_floor, "sigma_floor")
        self.solver = str(solver).upper()
        self.fallback = None if fallback is None else str(fallback).upper()
        self.solver_options = dict(solver_options or {})
        self.max_condition = _positive(max_condition, "max_condition")
        self.verbose = bool(verbose)

    # -------------------------------------------------------------------------------------
    def fit(self, equations, base=None) -> "PhysicallyConsistentLeastSquares":
        """Fit from per-joint normal equations (list) and the base projection; returns self."""
        import cvxpy as cp

        prob = _prepare(equations, base)
        p = prob.K.shape[1]
        L_ = self.n_links
        if 10 * L_ > p:
            raise ModelError(f"n_links = {L_} needs {10 * L_} link parameters but p = {p}")
        if self.nonnegative.size and (self.nonnegative.min() < 0 or self.nonnegative.max() >= p):
            raise ModelError(f"nonnegative indices must be in [0, {p}), got {self.nonnegative.tolist()}")
        if self.prior is not None and self.prior.shape != (p,):
            raise ModelError(f"prior has {self.prior.size} parameters, expected p = {p}")

        # weights (whitening) from the unweighted OLS solution
        _, D, L, cond_raw, cond_n = self._unweighted(prob)
        G = len(prob.rows)
        x_ols = _solve(D, L, prob.b.sum(0))
        if isinstance(self.weighting, str):
            if self.weighting == "wls":
                s = _sigma_from_residuals(prob, x_ols, self.sigma_floor)
            else:
                s2 = prob.rss(x_ols).sum() / (prob.rows.sum() - prob.r)
                pooled = math.sqrt(s2)
                floor = self.sigma_floor * math.sqrt(prob.c.sum() / prob.rows.sum())
                s = np.full(G, max(pooled, floor) if max(pooled, floor) > 0 else 1.0)
        else:
            s = _check_sigma(self.weighting, G)
        w = 1.0 / s**2
        Aw = np.einsum("g,gij->ij", w, prob.A)
        bw = w @ prob.b
        Dw, Lw, _, _ = _factor(Aw, prob.names, self.max_condition, raw=False)
        # A_w = R^T R with R = L^T D^-1 ;  R^T d = b_w  ->  d = L^-1 D b_w
        R = Lw.T / Dw[None, :]
        d = scipy.linalg.solve_triangular(Lw, Dw * bw, lower=True)
        M = R @ prob.K  # (r, p)
        N = max(prob.N, 1)

        # prior factors
        J0inv, logdet0 = None, None
        use_prior = self.prior_weight is not None and self.prior_weight > 0
        if use_prior:
            J0 = pseudo_inertia(self.prior[: 10 * L_])
            J0inv, logdet0 = [], []
            for i in range(L_):
                ev = np.linalg.eigvalsh(J0[i])
                if not ev[0] > 0:
                    raise ModelError(
                        f"prior link {i + 1}: pseudo-inertia is not positive definite (smallest eigenvalue "
                        f"{ev[0]:.3g}); the log-det prior needs a physically consistent reference: fix the "
                        "URDF inertials or fit without a prior"
                    )
                J0inv.append(np.linalg.inv(J0[i]))
                logdet0.append(float(np.sum(np.log(ev))))

        x = cp.Variable(p)
        T16 = _T.reshape(16, 10)
        cons = []
        Js = []
        for i in range(L_):
            J = cp.reshape(T16 @ x[10 * i : 10 * i + 10], (4, 4), order="C")
            Js.append(J)
            cons.append(J >> self.eps * np.eye(4))
        if self.nonnegative.size:
            cons.append(x[self.nonnegative] >= 0)
        # data term ||R K pi - d||^2 / N as an epigraph t >= ||res||^2, written as the second-order
        # cone ||(2 res, t - 1)|| <= t + 1: markedly more robust in Clarabel than a quadratic
        # objective with large curvature (tiny noise levels) next to the log-det cones.
        t = cp.Variable()
        res = (M @ x - d) / math.sqrt(N)
        cons.append(cp.SOC(t + 1, cp.hstack([2 * res, cp.reshape(t - 1, (1,), order="C")])))
        obj = t
        if use_prior:
            prior = sum(cp.sum(cp.multiply(J0inv[i], Js[i])) - cp.log_det(Js[i]) for i in range(L_))
            obj = obj + self.prior_weight * prior
        problem = cp.Problem(cp.Minimize(obj), cons)

        attempts = []
        solvers = [self.solver] + ([self.fallback] if self.fallback and self.fallback != self.solver else [])
        ok = False
        t0 = time.perf_counter()
        for name in solvers:
            opts = dict(_DEFAULT_OPTIONS.get(name.upper(), {}))
            opts.update(self.solver_options.get(name, self.solver_options.get(name.lower(), {})))
            try:
                with warnings.catch_warnings():  # the status is checked below
                    warnings.simplefilter("ignore", UserWarning)
                    problem.solve(solver=name, verbose=self.verbose, **opts)
                status = problem.status
            except (cp.error.SolverError, ArithmeticError) as exc:
                status = f"error: {' '.join(str(exc).split())[:200]}"
            attempts.append((name, status))
            if status == cp.OPTIMAL and x.value is not None:
                ok = True
                break
        self.solve_time_ = time.perf_counter() - t0
        self.attempts_ = attempts
        if not ok:
            tried = "; ".join(f"{n}: {st}" for n, st in attempts)
            raise SolverError(
                f"physically consistent fit failed, no solver returned an optimal solution ({tried}). "
                "Check that the data excite the parameters, try prior_weight (e.g. 1e-3), a smaller eps, "
                "or other solver_options"
            )
        self.status_ = attempts[-1][1]
        self.solver_ = attempts[-1][0]
        pi, self.polished_ = self._polish(np.asarray(x.value, dtype=float).copy())
        self.parameters_ = pi
        xb = prob.K @ pi
        rss_w = max(float(w @ prob.c - 2.0 * bw @ xb + xb @ Aw @ xb), 0.0)
        self.data_term_ = rss_w / N
        self.prior_term_ = None
        if use_prior:
            self.prior_term_ = _logdet_divergence(pseudo_inertia(pi[: 10 * L_]), J0inv, logdet0)
        self.objective_ = self.data_term_ + (self.prior_weight * self.prior_term_ if use_prior else 0.0)
        self.pseudo_inertia_eigenvalues_ = pseudo_inertia_eigenvalues(pi, L_)
        self.weights_ = w
        self.ols_base_parameters_ = x_ols
        pnames = base.get("parameter_names") if isinstance(base, Mapping) else getattr(base, "parameter_names", None)
        self.parameter_names_ = list(pnames) if pnames is not None else [f"pi[{i + 1}]" for i in range(p)]
        return self._finish(prob, prob.K @ pi, _inverse(Dw, Lw), s, cond_raw, cond_n)


    def _polish(self, pi):
        """Project the solver's point onto the constraints (solver tolerances, SCS especially).

        Links whose pseudo-inertia has an eigenvalue below eps get it raised to eps (nearest
        matrix in the Frobenius norm); negative non-negative entries are set to 0.  Returns the
        vector and a list of (link number, smallest eigenvalue before).  Raises SolverError when
        the violation is more than a solver inaccuracy (> 1e-2 of the link's largest eigenvalue).
        """
        polished = []
        for i in range(self.n_links):
            sl = slice(10 * i, 10 * i + 10)
            J = pseudo_inertia(pi[sl])
            lam, V = np.linalg.eigh(J)
            if lam[0] >= self.eps:
                continue
            if self.eps - lam[0] > 1e-2 * max(abs(lam[-1]), 1e-12):
                raise SolverError(
                    f"the solver's solution violates the pseudo-inertia LMI of link {i + 1} "
                    f"(smallest eigenvalue {lam[0]:.3g}, largest {lam[-1]:.3g}); try another solver or "
                    "tighter solver_options"
                )
            pi[sl] = parameters_from_pseudo_inertia((V * np.maximum(lam, self.eps)) @ V.T)
            polished.append((i + 1, float(lam[0])))
        if self.nonnegative.size:
            pi[self.nonnegative] = np.maximum(pi[self.nonnegative], 0.0)
        return pi, polished


def parameters_from_pseudo_inertia(J) -> np.ndarray:
    """Inverse of :func:`pseudo_inertia`: the 10 link parameters of a symmetric J (4, 4)."""
    S = 0.5 * (J[:3, :3] + J[:3, :3].T)
    I = np.trace(S) * np.eye(3) - S  # Sigma = 0.5 tr(I) 1 - I  <=>  I = tr(Sigma) 1 - Sigma
    h = 0.5 * (J[:3, 3] + J[3, :3])
    return np.array([J[3, 3], h[0], h[1], h[2], I[0, 0], I[0, 1], I[1, 1], I[0, 2], I[1, 2], I[2, 2]])


def _logdet_divergence(J, J0inv, logdet0) -> float:
    """sum_i tr(J0_i^-1 J_i) - logdet J_i + logdet J0_i - 4 (inf if a J_i is not PD)."""
    total = 0.0
    for i in range(len(J0inv)):
        sign, ld = np.linalg.slogdet(J[i])
        if sign <= 0:
            return math.inf
        total += float(np.sum(J0inv[i] * J[i])) - ld + logdet0[i] - 4.0
    return total


_DEFAULT_OPTIONS = {
    "SCS": {"eps_abs": 1e-7, "eps_rel": 1e-7, "max_iters": 200000},
}


# ---------------------------------------------------------------------------------------------
# Monte Carlo
# ---------------------------------------------------------------------------------------------


@dataclasses.dataclass
class MonteCarloResult:
    """Efficiency of one estimator against the Cramér-Rao bound.

    estimates : (T, r) base-parameter estimates of the T trials.
    mse : (r,) mean squared error about the truth.  crb : (r, r) Cramér-Rao bound
    ``(sum_j A_j / sigma_j^2)^-1`` with the true noise.  efficiency : (r,) ``crb_ii / mse_i``.
    median_efficiency, min_efficiency, trace_ratio (``tr(crb) / sum(mse)``),
    mean_nees (mean of ``e^T crb^-1 e``; ~ r for an efficient unbiased estimator).
    """

    estimates: np.ndarray
    mse: np.ndarray
    crb: np.ndarray
    efficiency: np.ndarray
    median_efficiency: float
    min_efficiency: float
    trace_ratio: float
    mean_nees: float


def monte_carlo_efficiency(
    Y,
    tau,
    sigma,
    truth,
    *,
    base=None,
    estimators=None,
    n_trials: int = 100,
    seed=0,
) -> dict:
    """Monte Carlo efficiency of estimators under per-joint Gaussian torque noise.

    Y : (N, n, p) regressor at fixed states (p columns; restricted by ``base`` if given, else
        taken as the base regressor).  tau : (N, n) noise-free torques (N m).
    sigma : (n,) noise std per joint (N m).  truth : (r,) true base parameters.
    estimators : dict name -> estimator with ``fit(equations, base)`` (default OLS and WLS).
    Each trial adds ``sigma_j * N(0, 1)`` to tau_j, forms per-joint normal equations (the fixed
    A_j are computed once) and fits every estimator.  Returns dict name -> MonteCarloResult.
    """
    Y = np.asarray(Y, dtype=float)
    tau = np.asarray(tau, dtype=float)
    if Y.ndim != 3 or tau.shape != Y.shape[:2]:
        raise ModelError(f"expected Y (N, n, p) and tau (N, n), got {Y.shape} and {tau.shape}")
    N, n, p = Y.shape
    sigma = _check_sigma(sigma, n)
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    if estimators is None:
        estimators = {"ols": OrdinaryLeastSquares(), "wls": WeightedLeastSquares()}
    idx, K, _ = _base_arrays(base, p)
    truth = np.asarray(truth, dtype=float)
    if truth.shape != (idx.size,):
        raise ModelError(f"truth has shape {truth.shape}, expected ({idx.size},) base parameters")
    Yj = np.ascontiguousarray(Y.transpose(1, 0, 2))  # (n, N, p)
    A = np.einsum("jkp,jkq->jpq", Yj, Yj, optimize=True)
    Ab = A[:, idx][:, :, idx]
    crb = np.linalg.inv(np.einsum("j,jab->ab", 1.0 / sigma**2, Ab))
    crb = 0.5 * (crb + crb.T)
    est = {k: np.empty((n_trials, idx.size)) for k in estimators}
    for t in range(int(n_trials)):
        tn = tau + rng.standard_normal(tau.shape) * sigma
        b = np.einsum("jkp,kj->jp", Yj, tn)
        c = np.einsum("kj,kj->j", tn, tn)
        eqs = [NormalEquations(A[j], b[j], float(c[j]), N, 1) for j in range(n)]
        for k, e in estimators.items():
            est[k][t] = e.fit(eqs, base).base_parameters_
    out = {}
    crb_inv = np.linalg.inv(crb)
    for k, E in est.items():
        err = E - truth
        mse = np.mean(err**2, axis=0)
        eff = np.diag(crb) / mse
        nees = float(np.mean(np.einsum("ta,ab,tb->t", err, crb_inv, err)))
        out[k] = MonteCarloResult(
            E, mse, crb, eff, float(np.median(eff)), float(eff.min()), float(np.trace(crb) / mse.sum()), nees
        )
    return out
