"""Physically consistent least squares: standard parameters under pseudo-inertia LMIs, a log-det prior
toward reference (URDF) inertials, and optional user bounds.

Problem (cvxpy variable ``pi`` (p,): ``10 n_links`` link parameters first, then friction)::

    minimise   ||R K pi - d||^2 / N
               + gamma sum_i [tr(J0_i^-1 J_i) - logdet J_i + logdet J0_i - 4]     (prior, gamma > 0)
    subject to J_i(pi) >= eps I                        (4x4 pseudo-inertia, every link)
               pi[nonnegative] >= 0                    (viscous, Coulomb, armature)
               m_lo_i <= m_i <= m_hi_i                  (mass bounds, optional)
               m_i lo_i <= h_i <= m_i hi_i              (centre of mass in a box, optional)
               tr(Q_i J_i) >= 0                         (mass inside an ellipsoid, optional)

with ``R^T R = A_w = sum_j A_j / s_j^2`` (Cholesky of the base normal matrix, whitened by the
per-joint noise), ``R^T d = b_w``, N samples (Wensing, Kim, Slotine 2017; the divergence term is
the log-det / Bregman divergence of Lee, Wensing and Park 2020, zero at the reference).  The
same compiled problem is re-solved for several weights gamma (:meth:`fit_path`), which is what the
automatic weight selection of :mod:`mfid.estimators.prior_weight` uses.

Refinement (``refine=True``, the default): the interior-point solution is only as accurate as the
solver's tolerances (about 1e-8 relative), so two fits of the same data reduced in another order
(streamed R factors against in-memory sums) differ at that level, not at round-off.  When every
pseudo-inertia LMI is inactive at the solver's point (smallest eigenvalue above ``2 eps``; with a prior
the log-det term keeps them so), the problem near the optimum is smooth and strictly convex under
linear constraints ``A pi >= b`` (non-negative friction, mass bounds, centre-of-mass boxes, ellipsoids):
Newton steps on the KKT system of the active linear constraints, with an active-set check (add a
violated constraint, drop one with a negative multiplier), reach the exact optimum to round-off.  The
refined point is kept only when it satisfies every constraint and does not raise the objective;
otherwise (an active LMI, e.g. without prior) the solver's point is returned (``refined_`` False).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping

import numpy as np

from mfid.errors import ModelError, SolverError
from mfid.estimators.conic import solve_conic
from mfid.estimators.least_squares import (
    MAX_CONDITION,
    LeastSquaresBase,
    check_sigma,
    factor_normal_matrix,
    inverse_factored,
    positive_number,
    prepare_problem,
    sigma_from_residuals,
    solve_factored,
)
from mfid.estimators.pseudo_inertia import (
    logdet_divergence,
    parameters_from_pseudo_inertia,
    pseudo_inertia,
    pseudo_inertia_eigenvalues,
    pseudo_inertia_map,
)

__all__ = ["PhysicallyConsistentLeastSquares", "check_prior_weight"]

_T16 = pseudo_inertia_map().reshape(16, 10)
#: relative slack when checking that the reference satisfies the user's bounds (round-off of inputs)
BOUND_RTOL = 1e-9


class PhysicallyConsistentLeastSquares(LeastSquaresBase):
    """Standard parameters under per-link pseudo-inertia LMIs, fitted through the base projection
    (problem in the module docstring).

    n_links : number of link blocks (10 parameters each) at the start of pi.
    nonnegative : indices of pi constrained >= 0 (viscous, Coulomb, armature; see
        ``PhysicalRegressor.nonnegative_indices``).
    prior : reference standard parameters (p,) (URDF/CAD), needed for ``prior_weight``; every
        link's J0 must be positive definite.  prior_weight : gamma (None or 0 = no prior).
    mass_bounds : None or (n_links, 2) [kg] lower and upper mass per link (-inf / inf or nan for
        no bound on that side).
    com_regions : None or a list of n_links entries, each None, a box ``(lower (3,), upper (3,))``
        [m] for the centre of mass in the link (joint) frame, or an ellipsoid matrix Q (4, 4)
        (:func:`mfid.estimators.pseudo_inertia.ellipsoid_matrix`: the whole mass inside it).
    eps : LMI margin (kg, kg m^2), default 1e-8.
    weighting : ``"wls"`` (per-joint s_j from OLS residuals, default), ``"ols"`` (one pooled s),
        or an array of known per-joint noise std (N m).  sigma_floor : relative floor of the
        per-joint s_j (as in :class:`~mfid.estimators.least_squares.WeightedLeastSquares`).
    max_condition : column-normalised condition number of the base regressor above which
        ``fit`` raises ExcitationError.  verbose : print the solvers' logs.  refine : refine the solver's
        point to the exact optimum when the LMIs are inactive there (module docstring; default True).
    solver : cvxpy solver name (default ``"CLARABEL"``); fallback : tried when it fails
        (default ``"SCS"``, None for none); solver_options : dict of options per solver name.
        Solutions are accepted by the rule of :mod:`mfid.estimators.conic`.
    Fitted (beyond the common ones): ``parameters_`` (p,) standard parameters with
    ``parameter_names_`` (from ``base.parameter_names`` when present), ``pseudo_inertia_eigenvalues_``
    (n_links, 4), ``status_``, ``solver_``, ``solve_time_`` (s, wall time of every attempted
    ``problem.solve`` including cvxpy's compilation), ``objective_``, ``data_term_``,
    ``prior_term_``, ``attempts_`` (list of (solver, status)), ``polished_`` (links whose
    solver point was projected onto the LMI, with the eigenvalue before; see ``_polish``), ``refined_``
    (the solver's point was refined to the exact optimum: module docstring; ``refine=False`` skips it).
    ``data_term_`` is the whitened RSS / N (about n for a good fit with the right noise levels),
    ``prior_term_`` the divergence sum, ``objective_ = data_term_ + prior_weight * prior_term_``.
    ``covariance_`` is the unconstrained Cramér-Rao bound ``A_w^-1`` (exact when no constraint
    is active).
    Raises SolverError when no solver returns an optimal solution, ExcitationError for
    unexcited data, ModelError for inconsistent inputs, an inconsistent prior, or bounds that are
    malformed or exclude the prior.
    """

    def __init__(
        self,
        n_links: int,
        *,
        nonnegative=(),
        prior=None,
        prior_weight: float | None = None,
        mass_bounds=None,
        com_regions=None,
        eps: float = 1e-8,
        weighting="wls",
        sigma_floor: float = 1e-6,
        solver: str = "CLARABEL",
        fallback: str | None = "SCS",
        solver_options: dict | None = None,
        max_condition: float = MAX_CONDITION,
        verbose: bool = False,
        refine: bool = True,
    ):
        if isinstance(n_links, bool) or not isinstance(n_links, (int, np.integer)) or n_links < 1:
            raise ModelError(f"n_links must be a positive integer, got {n_links!r}")
        self.n_links = int(n_links)
        self.nonnegative = np.asarray(nonnegative, dtype=int).ravel()
        self.prior = None if prior is None else np.asarray(prior, dtype=float).ravel()
        self.prior_weight = check_prior_weight(prior_weight)
        if self.prior_weight is not None and self.prior is None:
            raise ModelError("prior_weight needs prior: the reference standard parameters (e.g. the URDF's)")
        self.mass_bounds = _check_mass_bounds(mass_bounds, self.n_links)
        self.com_regions = _check_regions(com_regions, self.n_links)
        self.eps = float(eps)
        if not self.eps >= 0:
            raise ModelError(f"eps must be >= 0, got {eps!r}")
        if isinstance(weighting, str) and weighting not in ("wls", "ols"):
            raise ModelError(f"weighting must be 'wls', 'ols' or per-joint noise std, got {weighting!r}")
        self.weighting = weighting
        self.sigma_floor = positive_number(sigma_floor, "sigma_floor")
        self.solver = str(solver).upper()
        self.fallback = None if fallback is None else str(fallback).upper()
        self.solver_options = dict(solver_options or {})
        self.max_condition = positive_number(max_condition, "max_condition")
        self.verbose = bool(verbose)
        self.refine = bool(refine)

    # -------------------------------------------------------------------------------------
    def fit(self, equations, base=None) -> "PhysicallyConsistentLeastSquares":
        """Fit from per-joint normal equations (list) and the base projection; returns self."""
        setup = self._setup(equations, base, with_prior=bool(self.prior_weight))
        pi = self._solve_at(setup, self.prior_weight or 0.0)
        return self._record(setup, pi, base)

    def fit_path(self, equations, base, weights) -> list[np.ndarray]:
        """Standard parameters (p,) for each prior weight in ``weights`` (> 0), from one compiled
        problem (the data, bounds and prior fixed; only gamma changes).  Each point is solved by the
        primary ``solver``, and by the ``fallback`` only where the primary fails; a point where both
        fail is None in the returned list (status "failed: ..." in ``path_status_``; a path is a
        search, the chosen weight is refitted by :meth:`fit`).  An inaccurate point is accepted by
        the rule of :mod:`mfid.estimators.conic`, without a warning per point.  The fitted attributes
        are those of the last point solved.  Needs ``prior``; raises as :meth:`fit`, and SolverError
        when no point of the path is solved."""
        if self.prior is None:
            raise ModelError("fit_path needs prior: the reference standard parameters (e.g. the URDF's)")
        weights = [check_prior_weight(w) for w in np.atleast_1d(np.asarray(weights, dtype=float))]
        if not weights or any(w is None or w <= 0 for w in weights):
            raise ModelError(f"fit_path needs prior weights > 0, got {weights}")
        setup = self._setup(equations, base, with_prior=True)
        out, self.path_status_, last = [], [], None
        for w in weights:
            pi = None
            for solver in dict.fromkeys(s for s in (self.solver, self.fallback) if s):
                try:
                    with warnings.catch_warnings():  # an inaccurate point is recorded in path_status_
                        warnings.simplefilter("ignore", RuntimeWarning)
                        pi = self._solve_at(setup, w, solvers=[solver])
                    break
                except SolverError as exc:
                    setup["status"] = f"failed: {exc}"[:300]
            out.append(pi)
            self.path_status_.append(setup["status"])
            if pi is not None:
                last = (pi, w, dict(setup))
        if last is None:
            raise SolverError(f"physically consistent fit: no prior weight of the path {weights} was solved "
                              f"({self.path_status_[-1]}); try other solver_options or a fixed prior weight")
        pi, w, solved = last
        self._record(solved, pi, base, weight=w)
        return out

    # -------------------------------------------------------------------------------------
    def _whitening(self, prob):
        """Per-group noise std s (G,), OLS base solution and unweighted condition numbers."""
        _, D, L, cond_raw, cond_n = self._unweighted(prob)
        G = len(prob.rows)
        x_ols = solve_factored(D, L, prob.b.sum(0))
        if isinstance(self.weighting, str):
            if self.weighting == "wls":
                s = sigma_from_residuals(prob, x_ols, self.sigma_floor)
            else:
                pooled = math.sqrt(prob.rss(x_ols).sum() / (prob.rows.sum() - prob.r))
                floor = self.sigma_floor * math.sqrt(prob.c.sum() / prob.rows.sum())
                s = np.full(G, max(pooled, floor) if max(pooled, floor) > 0 else 1.0)
        else:
            s = check_sigma(self.weighting, G)
        return s, x_ols, cond_raw, cond_n

    def _setup(self, equations, base, with_prior: bool) -> dict:
        import cvxpy as cp

        prob = prepare_problem(equations, base)
        p = prob.K.shape[1]
        L_ = self.n_links
        if 10 * L_ > p:
            raise ModelError(f"n_links = {L_} needs {10 * L_} link parameters but p = {p}")
        if self.nonnegative.size and (self.nonnegative.min() < 0 or self.nonnegative.max() >= p):
            raise ModelError(f"nonnegative indices must be in [0, {p}), got {self.nonnegative.tolist()}")
        if self.prior is not None and self.prior.shape != (p,):
            raise ModelError(f"prior has {self.prior.size} parameters, expected p = {p}")
        J0 = None if self.prior is None else pseudo_inertia(self.prior[: 10 * L_])
        if J0 is not None:
            self._check_prior(J0, needed=with_prior)
        s, x_ols, cond_raw, cond_n = self._whitening(prob)
        w = 1.0 / s**2
        Aw = np.einsum("g,gij->ij", w, prob.A)
        bw = w @ prob.b
        Dw, Lw, _, _ = factor_normal_matrix(Aw, prob.names, self.max_condition, raw=False)
        # A_w = R^T R with R = L^T D^-1 ;  R^T d = b_w  ->  d = L^-1 D b_w
        R = Lw.T / Dw[None, :]
        import scipy.linalg  # lazy: scipy.linalg is slow to import (CLI start-up)

        d = scipy.linalg.solve_triangular(Lw, Dw * bw, lower=True)
        M = R @ prob.K  # (r, p)
        N = max(prob.N, 1)

        x = cp.Variable(p)
        cons, Js = [], []
        for i in range(L_):
            J = cp.reshape(_T16 @ x[10 * i: 10 * i + 10], (4, 4), order="C")
            Js.append(J)
            cons.append(J >> self.eps * np.eye(4))
        A_lin, b_lin = self._linear_constraints(p)
        if A_lin.shape[0]:
            cons.append(A_lin @ x >= b_lin)
        # data term ||R K pi - d||^2 / N as an epigraph t >= ||res||^2, written as the second-order
        # cone ||(2 res, t - 1)|| <= t + 1: markedly more robust in Clarabel than a quadratic
        # objective with large curvature (tiny noise levels) next to the log-det cones.
        t = cp.Variable()
        res = (M @ x - d) / math.sqrt(N)
        cons.append(cp.SOC(t + 1, cp.hstack([2 * res, cp.reshape(t - 1, (1,), order="C")])))
        gamma = None
        obj = t
        if with_prior:
            # divergence in the whitened body Q_i = L0_i^-1 J_i L0_i^-T (identity at the reference): the
            # same objective up to a constant, and well scaled for the exponential cones (Lee et al.)
            gamma = cp.Parameter(nonneg=True)
            div = []
            for i in range(L_):
                L0inv = np.linalg.inv(np.linalg.cholesky(J0[i]))
                Q = L0inv @ Js[i] @ L0inv.T
                Q = 0.5 * (Q + Q.T)
                div.append(cp.trace(Q) - cp.log_det(Q))
            obj = t + gamma * sum(div)
        problem = cp.Problem(cp.Minimize(obj), cons)
        return {"prob": prob, "problem": problem, "x": x, "gamma": gamma, "w": w, "Aw": Aw, "bw": bw,
                "M": M / math.sqrt(N), "d": d / math.sqrt(N), "A_lin": A_lin, "b_lin": b_lin,
                "Dw": Dw, "Lw": Lw, "s": s, "x_ols": x_ols, "cond": (cond_raw, cond_n), "N": N, "J0": J0,
                "attempts": [], "solve_time": 0.0}

    def _check_prior(self, J0, needed: bool):
        """The prior must be a physical body and satisfy the user's bounds."""
        for i in range(self.n_links):
            ev = np.linalg.eigvalsh(J0[i])
            if needed and not ev[0] > 0:
                raise ModelError(
                    f"prior link {i + 1}: pseudo-inertia is not positive definite (smallest eigenvalue "
                    f"{ev[0]:.3g}); the log-det prior needs a physically consistent reference: fix the "
                    "URDF inertials or fit without a prior"
                )
            m0 = J0[i][3, 3]
            if self.mass_bounds is not None:
                lo, hi = self.mass_bounds[i]
                tol = BOUND_RTOL * max(abs(m0), 1.0)
                if not lo - tol <= m0 <= hi + tol:
                    raise ModelError(
                        f"mass bounds of link {i + 1} [{lo:g}, {hi:g}] kg exclude the reference mass {m0:.6g} kg: "
                        "widen them (the URDF must be feasible), or fit without a prior"
                    )
            region = self.com_regions[i] if self.com_regions is not None else None
            if region is None:
                continue
            if isinstance(region, tuple):
                c0 = J0[i][:3, 3] / m0 if m0 > 0 else np.zeros(3)
                lo, hi = region
                tol = BOUND_RTOL * max(float(np.abs(c0).max()), 1.0)
                if not (np.all(c0 >= lo - tol) and np.all(c0 <= hi + tol)):
                    raise ModelError(
                        f"centre-of-mass box of link {i + 1} (lower {np.round(lo, 4).tolist()}, upper "
                        f"{np.round(hi, 4).tolist()} m) excludes the reference centre of mass "
                        f"{np.round(c0, 4).tolist()} m: enlarge the region or fix the URDF"
                    )
            elif not float(np.sum(region * J0[i])) >= -BOUND_RTOL * max(abs(m0), 1.0):
                raise ModelError(
                    f"bounding ellipsoid of link {i + 1} excludes the reference body (tr(Q J0) = "
                    f"{float(np.sum(region * J0[i])):.3g} < 0): enlarge the ellipsoid or fix the URDF"
                )

    def _linear_constraints(self, p: int):
        """Every constraint but the LMIs as rows ``A pi >= b``: A (m, p), b (m,) (non-negative entries, mass
        bounds, centre-of-mass boxes ``m lo <= h <= m hi``, ellipsoids ``tr(Q_i J_i) >= 0``)."""
        rows, rhs = [], []

        def row(b_k, *terms):  # terms: (index, coefficient) pairs
            rows.append(np.zeros(p))
            for k, v in terms:
                rows[-1][k] += v
            rhs.append(float(b_k))

        for k in self.nonnegative:
            row(0.0, (k, 1.0))
        for i, (lo, hi) in enumerate(self.mass_bounds if self.mass_bounds is not None else ()):
            if np.isfinite(lo):
                row(lo, (10 * i, 1.0))
            if np.isfinite(hi):
                row(-hi, (10 * i, -1.0))
        for i, region in enumerate(self.com_regions if self.com_regions is not None else ()):
            if isinstance(region, tuple):
                for c in range(3):  # h_c - m lo_c >= 0 and m hi_c - h_c >= 0
                    row(0.0, (10 * i + 1 + c, 1.0), (10 * i, -region[0][c]))
                    row(0.0, (10 * i + 1 + c, -1.0), (10 * i, region[1][c]))
            elif region is not None:
                row(0.0, *zip(range(10 * i, 10 * i + 10), region.ravel() @ _T16))
        return np.array(rows, dtype=float).reshape(-1, p), np.array(rhs, dtype=float)

    def _solve_at(self, setup: dict, weight: float, solvers=None) -> np.ndarray:
        if setup["gamma"] is not None:
            setup["gamma"].value = float(weight)
        sol = solve_conic(
            setup["problem"], [setup["x"]], solvers or [self.solver, self.fallback], self.solver_options,
            verbose=self.verbose,
            what="physically consistent fit",
            hint="Check that the data excite the parameters, that the bounds leave room, try a prior weight "
                 "(e.g. 1e-3), a smaller eps, or other solver_options",
        )
        setup["attempts"] += sol.attempts
        setup["solve_time"] += sol.solve_time
        setup["status"], setup["solver"] = sol.status, sol.solver
        pi, setup["polished"] = self._polish(np.asarray(setup["x"].value, dtype=float).copy(),
                                             f"{sol.solver} solution (status {sol.status})")
        setup["refined"] = False
        if self.refine:
            refined = _refine(setup, pi, float(weight), self.n_links, self.eps)
            if refined is not None:  # an active bound pi_k >= 0 is met to rounding: set it exactly
                if self.nonnegative.size:
                    refined[self.nonnegative] = np.maximum(refined[self.nonnegative], 0.0)
                pi, setup["refined"] = refined, True
        return pi

    def _record(self, setup: dict, pi, base, weight=None) -> "PhysicallyConsistentLeastSquares":
        prob, w, Aw, bw, N = setup["prob"], setup["w"], setup["Aw"], setup["bw"], setup["N"]
        L_ = self.n_links
        weight = self.prior_weight if weight is None else weight
        self.solve_time_ = setup["solve_time"]
        self.attempts_ = setup["attempts"]
        self.status_, self.solver_, self.polished_ = setup["status"], setup["solver"], setup["polished"]
        self.refined_ = setup["refined"]
        self.parameters_ = pi
        xb = prob.K @ pi
        self.data_term_ = max(float(w @ prob.c - 2.0 * bw @ xb + xb @ Aw @ xb), 0.0) / N
        self.prior_term_ = None
        if setup["J0"] is not None:
            self.prior_term_ = float(np.sum(logdet_divergence(pseudo_inertia(pi[: 10 * L_]), setup["J0"])))
        self.objective_ = self.data_term_ + ((weight or 0.0) * self.prior_term_ if weight else 0.0)
        self.pseudo_inertia_eigenvalues_ = pseudo_inertia_eigenvalues(pi, L_)
        self.weights_ = w
        self.ols_base_parameters_ = setup["x_ols"]
        p = prob.K.shape[1]
        pnames = base.get("parameter_names") if isinstance(base, Mapping) else getattr(base, "parameter_names", None)
        self.parameter_names_ = list(pnames) if pnames is not None else [f"pi[{i + 1}]" for i in range(p)]
        return self._finish(prob, xb, inverse_factored(setup["Dw"], setup["Lw"]), setup["s"], *setup["cond"])

    def _polish(self, pi, source: str = "solver's solution"):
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
                    f"the {source} violates the pseudo-inertia LMI of link {i + 1} "
                    f"(smallest eigenvalue {lam[0]:.3g}, largest {lam[-1]:.3g}); try another solver or "
                    "tighter solver_options"
                )
            pi[sl] = parameters_from_pseudo_inertia((V * np.maximum(lam, self.eps)) @ V.T)
            polished.append((i + 1, float(lam[0])))
        if self.nonnegative.size:
            pi[self.nonnegative] = np.maximum(pi[self.nonnegative], 0.0)
        return pi, polished


#: refinement: an LMI counts as inactive when its smallest eigenvalue exceeds this many eps
LMI_INACTIVE = 2.0
#: refinement: a linear constraint starts active when its slack is below this (relative to its scale)
ACTIVE_RTOL = 1e-6
#: refinement: Newton stops after a full step whose decrement dx^T H dx (the objective change it predicts) is
#: below this relative to the objective: the round-off floor of f (weakly determined standard-parameter
#: directions still move by ~cond(H) 1e-16 there, base parameters do not); active-set rounds, Newton steps
DECREMENT_RTOL, ACTIVE_ROUNDS, NEWTON_STEPS = 1e-15, 20, 30


def _objective(setup, x, gamma, n_links, J0inv, with_derivatives=False):
    """f(pi) = ||M pi - d||^2 / N + gamma sum_i [tr(J0_i^-1 J_i) - logdet J_i] (the solver's objective up to a
    constant), with its gradient (p,) and Hessian (p, p) when asked; None when a J_i is not positive definite."""
    M, r = setup["M"], setup["M"] @ x - setup["d"]  # the residual itself: no cancellation of x^T A x - 2 b.x + c
    f = float(r @ r)
    g = 2.0 * (M.T @ r) if with_derivatives else None
    H = 2.0 * (M.T @ M) if with_derivatives else None
    if gamma > 0:
        J = pseudo_inertia(x[: 10 * n_links])
        for i in range(n_links):
            try:
                c = np.linalg.cholesky(J[i])
            except np.linalg.LinAlgError:
                return None
            f += gamma * (float(np.sum(J0inv[i] * J[i])) - 2.0 * float(np.sum(np.log(np.diag(c)))))
            if with_derivatives:
                Jinv = np.linalg.inv(J[i])
                sl = slice(10 * i, 10 * i + 10)
                g[sl] += gamma * (_T16.T @ (J0inv[i] - Jinv).ravel())
                H[sl, sl] += gamma * (_T16.T @ np.kron(Jinv, Jinv) @ _T16)
    return (f, g, H) if with_derivatives else f


def _newton(setup, x, active, gamma, n_links, eps, J0inv):
    """Newton on the KKT system of f with the ``active`` rows of A pi >= b as equalities; (pi, multipliers
    mu >= 0 expected for the active rows) or None when it leaves the LMIs' interior or does not converge."""
    A, b = setup["A_lin"][active], setup["b_lin"][active]
    p, m = x.size, int(active.sum())
    for _ in range(NEWTON_STEPS):
        out = _objective(setup, x, gamma, n_links, J0inv, with_derivatives=True)
        if out is None:
            return None
        f, g, H = out
        K = np.block([[H, A.T], [A, np.zeros((m, m))]])
        sol = np.linalg.lstsq(K, np.concatenate([-g, b - A @ x]), rcond=None)[0]
        dx, lam = sol[:p], sol[p:]
        t = 1.0
        while t > 1e-6 and np.min(pseudo_inertia_eigenvalues(x + t * dx, n_links)) <= eps:
            t *= 0.5
        if t <= 1e-6:
            return None
        x = x + t * dx
        if t == 1.0 and float(dx @ H @ dx) <= DECREMENT_RTOL * max(abs(f), 1e-12):
            return x, -lam
    return None


def _refine(setup, pi, gamma, n_links, eps):
    """The exact optimum near the solver's point ``pi`` (module docstring), or None when it cannot be reached
    (an LMI active or left, no convergence, a constraint violated, a higher objective)."""
    if np.min(pseudo_inertia_eigenvalues(pi, n_links)) <= LMI_INACTIVE * eps:
        return None
    J0inv = None if gamma <= 0 else np.linalg.inv(setup["J0"])
    A, b = setup["A_lin"], setup["b_lin"]
    scale = 1.0 + np.abs(b) + np.abs(A) @ np.abs(pi)
    active = (A @ pi - b) <= ACTIVE_RTOL * scale
    x = pi
    for _ in range(ACTIVE_ROUNDS):
        out = _newton(setup, pi.copy(), active, gamma, n_links, eps, J0inv)
        if out is None:
            return None
        x, mu = out
        slack = A @ x - b
        violated = ~active & (slack < -1e-12 * scale)
        negative = np.zeros_like(active)
        negative[np.flatnonzero(active)] = mu < -1e-12 * max(1.0, float(np.abs(mu).max(initial=0.0)))
        if violated.any():
            active[np.argmin(np.where(violated, slack / scale, np.inf))] = True
        elif negative.any():
            k = np.flatnonzero(active)[np.argmin(mu)]
            active[k] = False
        else:
            break
    else:
        return None
    f0, f1 = _objective(setup, pi, gamma, n_links, J0inv), _objective(setup, x, gamma, n_links, J0inv)
    if f1 is None or f0 is None or f1 > f0 + 1e-12 * max(abs(f0), 1.0):
        return None
    return x


def check_prior_weight(weight):
    """The prior weight gamma as None or a finite float > 0.

    weight : None, or a number >= 0; 0 and None mean no prior (None).  Raises ModelError otherwise."""
    if weight is None:
        return None
    try:
        w = float(weight)
    except (TypeError, ValueError):
        raise ModelError(f"prior_weight must be a number >= 0 or None, got {weight!r}") from None
    if not (math.isfinite(w) and w >= 0):
        raise ModelError(f"prior_weight must be a finite number >= 0 or None, got {weight!r}")
    return w if w > 0 else None


def _check_mass_bounds(bounds, n_links: int):
    """(n_links, 2) float array (nan -> +-inf) or None; ModelError when malformed."""
    if bounds is None:
        return None
    try:
        b = np.array(bounds, dtype=float)
    except (TypeError, ValueError):
        raise ModelError(f"mass_bounds must be (n_links, 2) numbers [kg], got {bounds!r}") from None
    if b.shape != (n_links, 2):
        raise ModelError(f"mass_bounds must have shape ({n_links}, 2) (lower, upper kg per link), got {b.shape}")
    b[:, 0] = np.where(np.isnan(b[:, 0]), -np.inf, b[:, 0])
    b[:, 1] = np.where(np.isnan(b[:, 1]), np.inf, b[:, 1])
    bad = np.flatnonzero(~(b[:, 0] <= b[:, 1]) | (b[:, 1] <= 0) | np.isposinf(b[:, 0]) | np.isneginf(b[:, 1]))
    if bad.size:
        i = int(bad[0])
        raise ModelError(f"mass bounds of link {i + 1} ({b[i, 0]:g}, {b[i, 1]:g}) kg are malformed: expected "
                         "lower <= upper and upper > 0")
    return b


def _check_regions(regions, n_links: int):
    """List of n_links entries: None, (lower (3,), upper (3,)) or Q (4, 4); ModelError when malformed."""
    if regions is None:
        return None
    regions = list(regions)
    if len(regions) != n_links:
        raise ModelError(f"com_regions needs one entry per link ({n_links}), got {len(regions)}")
    out = []
    for i, r in enumerate(regions):
        if r is None:
            out.append(None)
            continue
        if isinstance(r, (tuple, list)) and len(r) == 2:
            lo, hi = (np.asarray(v, dtype=float).ravel() for v in r)
            if lo.shape != (3,) or hi.shape != (3,) or not (np.isfinite(lo).all() and np.isfinite(hi).all()) \
                    or not np.all(lo < hi):
                raise ModelError(f"centre-of-mass box of link {i + 1} must be (lower (3,), upper (3,)) finite with "
                                 f"lower < upper [m], got {r!r}")
            out.append((lo, hi))
            continue
        Q = np.asarray(r, dtype=float)
        if Q.shape != (4, 4) or not np.isfinite(Q).all() or np.abs(Q - Q.T).max() > 1e-12 * max(np.abs(Q).max(), 1):
            raise ModelError(f"bounding ellipsoid of link {i + 1} must be a symmetric (4, 4) matrix Q, got shape "
                             f"{Q.shape}")
        out.append(Q)
    return out
