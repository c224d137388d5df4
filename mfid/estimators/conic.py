"""One way to solve a cvxpy problem with a list of conic solvers, and one acceptance rule.

Acceptance rule (every conic fit of mfid uses it):

1. The solvers are tried in order; the first that returns ``OPTIMAL`` with values is accepted.
2. ``OPTIMAL_INACCURATE`` (the solver stopped at its iteration limit or a reduced tolerance) is
   *held back*: the next solver is tried.  Only when no solver in the list returns ``OPTIMAL`` is
   the first inaccurate solution accepted, with a :class:`RuntimeWarning`; ``ConicSolution.accurate``
   is then False and the caller checks its constraints on the point (the LMI fit projects and
   raises beyond solver tolerance, the constrained LS reports LMI margins).
3. Any other status (infeasible, unbounded, solver error) is a failure; when every solver fails
   :class:`~mfid.errors.SolverError` is raised, listing each solver and its status.
"""

from __future__ import annotations

import dataclasses
import time
import warnings

from mfid.errors import SolverError

__all__ = ["ConicSolution", "solve_conic", "DEFAULT_SOLVER_OPTIONS"]

#: Options applied under the caller's, per solver name (SCS needs tighter tolerances than its defaults).
DEFAULT_SOLVER_OPTIONS = {
    "SCS": {"eps_abs": 1e-7, "eps_rel": 1e-7, "max_iters": 200000},
}


@dataclasses.dataclass
class ConicSolution:
    """Outcome of :func:`solve_conic`: status and solver accepted, ``accurate`` (False for an accepted
    ``OPTIMAL_INACCURATE``), ``attempts`` [(solver, status or error text)], ``solve_time`` [s] (wall
    time of every attempt, cvxpy's compilation included)."""

    status: str
    solver: str
    accurate: bool
    attempts: list
    solve_time: float


def solve_conic(problem, variables, solvers, options=None, *, verbose: bool = False,
                what: str = "conic fit", hint: str = "") -> ConicSolution:
    """Solve the cvxpy ``problem`` by the module's acceptance rule; the accepted values are left in
    ``variables`` (the cvxpy Variables the caller reads).

    solvers : solver names in order (duplicates and None skipped).  options : dict solver name ->
    keyword options (merged over :data:`DEFAULT_SOLVER_OPTIONS`).  verbose : print the solvers'
    logs (cvxpy's ``verbose``).  what / hint : the SolverError
    message's subject and its advice.  Raises SolverError when no solver returns an (inaccurate)
    optimum.
    """
    import cvxpy as cp

    names = []
    for s in solvers:
        if s and str(s).upper() not in names:
            names.append(str(s).upper())
    options = options or {}
    attempts, held = [], None
    t0 = time.perf_counter()
    for name in names:
        opts = dict(DEFAULT_SOLVER_OPTIONS.get(name, {}))
        opts.update(options.get(name, options.get(name.lower(), {})))
        try:
            with warnings.catch_warnings():  # the status is checked here
                warnings.simplefilter("ignore", UserWarning)
                problem.solve(solver=name, verbose=verbose, **opts)
            status = problem.status
        except (cp.error.SolverError, ValueError, ArithmeticError) as exc:
            status = f"error: {' '.join(str(exc).split())[:200]}"
        attempts.append((name, status))
        has_values = all(v.value is not None for v in variables)
        if status == cp.OPTIMAL and has_values:
            return ConicSolution(status, name, True, attempts, time.perf_counter() - t0)
        if status == cp.OPTIMAL_INACCURATE and has_values and held is None:
            held = (name, [v.value.copy() for v in variables])
    elapsed = time.perf_counter() - t0
    if held is not None:
        name, values = held
        for v, val in zip(variables, values):
            v.value = val
        warnings.warn(f"{what}: no solver reached an optimal status; accepting {name}'s inaccurate solution "
                      f"({'; '.join(f'{n}: {s}' for n, s in attempts)})", RuntimeWarning, stacklevel=2)
        return ConicSolution(cp.OPTIMAL_INACCURATE, name, False, attempts, elapsed)
    tried = "; ".join(f"{n}: {s}" for n, s in attempts)
    raise SolverError(f"{what} failed, no solver returned an optimal solution ({tried})" + (f". {hint}" if hint else ""))
