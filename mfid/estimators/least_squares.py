"""Least squares on base parameters from per-joint normal equations: OLS and WLS (Gautier).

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

The physically consistent fit of standard parameters (:mod:`mfid.estimators.lmi`) shares the
problem set-up, factorisation and fitted attributes defined here.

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
from collections.abc import Mapping, Sequence

import numpy as np

from mfid.errors import ExcitationError, ModelError
from mfid.regressors.dynamics_informed import NormalEquations

__all__ = ["OrdinaryLeastSquares", "WeightedLeastSquares", "MAX_CONDITION"]


#: Column-normalised condition number above which data count as not exciting the parameters.
MAX_CONDITION = 1e7



@dataclasses.dataclass
class Problem:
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


def base_arrays(base, p: int):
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


def prepare_problem(equations, base) -> Problem:
    groups = _as_groups(equations)
    p = groups[0].p
    if any(g.p != p for g in groups):
        raise ModelError(f"normal equations have different parameter counts {sorted({g.p for g in groups})}")
    idx, K, names = base_arrays(base, p)
    ix = np.ix_(idx, idx)
    A = np.stack([g.A[ix] for g in groups])
    b = np.stack([g.b[idx] for g in groups])
    c = np.array([g.c for g in groups], dtype=float)
    rows = np.array([g.N * g.n for g in groups], dtype=float)
    prob = Problem(A, b, c, rows, int(groups[0].N), idx, K, names)
    if rows.sum() <= prob.r:
        raise ExcitationError(
            f"{int(rows.sum())} torque samples cannot determine {prob.r} base parameters: "
            "use a longer log (at least several times more samples than parameters)"
        )
    return prob


def factor_normal_matrix(A: np.ndarray, names, max_condition: float, raw: bool = True):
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
    import scipy.linalg  # lazy: scipy.linalg is slow to import (CLI start-up)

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


def solve_factored(D, L, b):
    """x = A^-1 b with A = D^-1 L L^T D^-1."""
    import scipy.linalg  # lazy: scipy.linalg is slow to import (CLI start-up)

    return D * scipy.linalg.cho_solve((L, True), D * b)


def inverse_factored(D, L):
    """A^-1 = D (L L^T)^-1 D, symmetric."""
    Ln = np.linalg.inv(L)
    return D[:, None] * (Ln.T @ Ln) * D[None, :]


def sigma_from_residuals(prob: Problem, x, floor: float):
    """Per-group noise std s_j = sqrt(RSS_j / (rows_j - r rows_j / rows)) with a relative floor."""
    rss = prob.rss(x)
    dof = prob.rows - prob.r * prob.rows / prob.rows.sum()
    s = np.sqrt(rss / dof)
    rms_tau = np.sqrt(np.maximum(prob.c, 0.0) / prob.rows)
    s = np.maximum(s, floor * rms_tau)
    if not (s > 0).any():
        return np.ones_like(s)
    return np.where(s > 0, s, s.max())


def check_sigma(sigma, G):
    s = np.asarray(sigma, dtype=float).ravel()
    if s.size == 1:
        s = np.full(G, float(s[0]))
    if s.shape != (G,) or not np.isfinite(s).all() or (s <= 0).any():
        raise ModelError(
            f"sigma must be {G} positive finite noise standard deviations (N m), got {np.asarray(sigma)!r}"
        )
    return s


def positive_number(x, name):
    try:
        v = float(x)
    except (TypeError, ValueError):
        raise ModelError(f"{name} must be a positive number, got {x!r}") from None
    if not v > 0:
        raise ModelError(f"{name} must be > 0, got {x!r}")
    return v


class LeastSquaresBase:
    """Shared fitted attributes and reporting."""

    def _finish(self, prob: Problem, x, cov, sigma, cond_raw, cond_n):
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
        D, L, cond_raw, cond_n = factor_normal_matrix(A, prob.names, self.max_condition)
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
        prob = prepare_problem(equations, {"base_indices": self.base_indices_, "K": self.K_, "names": self.names_})
        return prob.rss(self.base_parameters_)


class OrdinaryLeastSquares(LeastSquaresBase):
    """Ordinary least squares on the base parameters: ``beta = A_b^-1 b_b`` (module docstring).

    max_condition : column-normalised condition number above which :meth:`fit` raises
        ExcitationError (default 1e7).
    Fitted: see the module docstring; ``covariance_ = s^2 A_b^-1`` with ``s^2 = RSS / (N n - r)``.
    """

    def __init__(self, *, max_condition: float = MAX_CONDITION):
        self.max_condition = positive_number(max_condition, "max_condition")

    def fit(self, equations, base=None) -> "OrdinaryLeastSquares":
        """Fit from per-joint normal equations (list) and a base projection; returns self.

        Raises ExcitationError (unexcited data), ModelError (inconsistent inputs)."""
        prob = prepare_problem(equations, base)
        A, D, L, cond_raw, cond_n = self._unweighted(prob)
        x = solve_factored(D, L, prob.b.sum(0))
        s2 = float(prob.rss(x).sum() / (prob.rows.sum() - prob.r))
        sigma = np.full(len(prob.rows), math.sqrt(s2))
        return self._finish(prob, x, s2 * inverse_factored(D, L), sigma, cond_raw, cond_n)


class WeightedLeastSquares(LeastSquaresBase):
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
        self.sigma_floor = positive_number(sigma_floor, "sigma_floor")
        self.max_condition = positive_number(max_condition, "max_condition")

    def fit(self, equations, base=None) -> "WeightedLeastSquares":
        """Fit from per-joint normal equations (list) and a base projection; returns self."""
        prob = prepare_problem(equations, base)
        _, D, L, cond_raw, cond_n = self._unweighted(prob)
        if self.sigma is not None:
            s = check_sigma(self.sigma, len(prob.rows))
            iters = 0
        else:
            x = solve_factored(D, L, prob.b.sum(0))
            iters = self.iterations
        for _ in range(max(iters, 1)):
            if self.sigma is None:
                s = sigma_from_residuals(prob, x, self.sigma_floor)
            w = 1.0 / s**2
            Aw = np.einsum("g,gij->ij", w, prob.A)
            Dw, Lw, _, _ = factor_normal_matrix(Aw, prob.names, self.max_condition, raw=False)
            x = solve_factored(Dw, Lw, w @ prob.b)
        self.weights_ = w
        return self._finish(prob, x, inverse_factored(Dw, Lw), s, cond_raw, cond_n)

