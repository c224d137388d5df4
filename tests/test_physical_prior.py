"""The log-det prior toward the URDF with its weight chosen from held-out data, user bounds, and the conic
acceptance rule.

Known-answer problems on the UR5 (noise-free torques from a "true" arm whose link masses differ from
the URDF by +-30 %): every grid weight reproduces the true base parameters, the selection follows its
documented rule, and the parameters the data cannot see at all (link 1's mass and first moments: the
first joint is vertical) stay at the URDF while a fit without prior drifts.
"""

import numpy as np
import pytest

from mfid.errors import MfidError, ModelError
from mfid.estimators import PhysicallyConsistentLeastSquares, ellipsoid_matrix, select_prior_weight
from mfid.io import Dataset
from mfid.identification.physical import com_regions_for, identify_physical, mass_bounds_for
from mfid.regressors import PhysicalRegressor, base_parameters
from mfid.robots import load_robot

BASE_RTOL = 1e-6  # noise-free base parameters at any grid weight, relative (norm)
UNSEEN_RTOL = 1e-3  # link-1 mass (no torque depends on it) vs the URDF's, with the prior
DRIFT_MIN = 0.1  # without the prior the same mass is off by more than this (relative)
BOUND_ATOL = 1e-6  # bounds hold in the solution (kg, m), solver tolerance
GRID = np.logspace(-6, 0, 7)
MASS_FACTORS = [1.3, 0.7, 1.3, 0.7, 1.3]  # links 2..6 of the "true" UR5


@pytest.fixture(scope="module")
def ur5_problem():
    robot = load_robot("ur5")
    reg = PhysicalRegressor(robot, friction=("viscous", "coulomb"))
    pi0 = reg.true_parameters()
    truth = pi0.copy()
    for i, f in enumerate(MASS_FACTORS, start=1):
        truth[10 * i: 10 * i + 10] *= f  # same centre of mass, mass and inertia scaled
    truth[60:] = 0.5
    q, qd, qdd = robot.random_states(400, np.random.default_rng(0))
    tau = reg.regressor(q, qd, qdd) @ truth
    base = base_parameters(reg, n_states=300, seed=0)
    train = reg.joint_normal_equations(q[:300], qd[:300], qdd[:300], tau[:300])
    held = reg.joint_normal_equations(q[300:], qd[300:], qdd[300:], tau[300:])
    return robot, reg, pi0, truth, base, train, held


@pytest.fixture(scope="module")
def noisy_train(ur5_problem):
    """Training statistics with 0.05 N m torque noise (bounds that cut off the truth cannot be met
    exactly, and noise-free whitening would make the data term's curvature extreme)."""
    robot, reg, pi0, truth, base, train, held = ur5_problem
    q, qd, qdd = robot.random_states(300, np.random.default_rng(0))
    tau = reg.regressor(q, qd, qdd) @ truth + 0.05 * np.random.default_rng(1).standard_normal((300, robot.n))
    return reg.joint_normal_equations(q, qd, qdd, tau)


def _estimator(reg, pi0, **kw):
    return PhysicallyConsistentLeastSquares(reg.n_links, nonnegative=reg.nonnegative_indices, prior=pi0, **kw)


def _rel(a, b):
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


def test_auto_weight_on_noise_free_data_fits_the_truth_and_keeps_unseen_parameters_at_the_urdf(ur5_problem):
    robot, reg, pi0, truth, base, train, held = ur5_problem
    K = base.K
    est = _estimator(reg, pi0)
    sel = select_prior_weight(est, train, held, base, grid=GRID, tolerance=0.02)
    # the documented rule: the largest weight whose held-out error is within tolerance of the best
    err = sel.validation_error
    assert sel.weight == GRID[np.flatnonzero(err <= 1.02 * err.min())].max()
    assert sel.best_weight == GRID[np.argmin(err)] and len(sel.status) == GRID.size
    # noise-free: every weight of the grid reproduces the true base parameters
    for w, pi in zip(GRID, est.fit_path(train, base, GRID)):
        assert _rel(K @ pi, K @ truth) < BASE_RTOL, w
    fit = _estimator(reg, pi0, prior_weight=sel.weight).fit([a + b for a, b in zip(train, held)], base)
    assert _rel(fit.base_parameters_, K @ truth) < BASE_RTOL
    # link 1's mass reaches no torque (vertical first joint): the prior keeps it at the URDF
    assert np.abs(K[:, 0]).max() == 0.0
    assert abs(fit.parameters_[0] - pi0[0]) < UNSEEN_RTOL * pi0[0]
    free = PhysicallyConsistentLeastSquares(reg.n_links, nonnegative=reg.nonnegative_indices).fit(train, base)
    assert abs(free.parameters_[0] - pi0[0]) > DRIFT_MIN * pi0[0]
    d = sel.to_dict()
    assert d["weight"] == sel.weight and len(d["validation_error"]) == GRID.size


def test_bounds_hold_in_the_solution(ur5_problem, noisy_train):
    robot, reg, pi0, truth, base, _, _ = ur5_problem
    train = noisy_train
    masses0 = pi0[0:60:10]
    bounds = mass_bounds_for(masses0, mass_ratio=(0.9, 1.1))  # the truth (+-30 %) lies outside
    boxes = [(pi0[10 * i + 1: 10 * i + 4] / pi0[10 * i] - 0.01, pi0[10 * i + 1: 10 * i + 4] / pi0[10 * i] + 0.01)
             for i in range(6)]
    fit = _estimator(reg, pi0, prior_weight=1e-3, mass_bounds=bounds, com_regions=boxes).fit(train, base)
    m = fit.parameters_[0:60:10]
    assert np.all(m >= bounds[:, 0] - BOUND_ATOL) and np.all(m <= bounds[:, 1] + BOUND_ATOL)
    assert np.any(np.isclose(m, bounds[:, 0], atol=1e-4) | np.isclose(m, bounds[:, 1], atol=1e-4))  # active
    for i, (lo, hi) in enumerate(boxes):
        c = fit.parameters_[10 * i + 1: 10 * i + 4] / m[i]
        assert np.all(c >= lo - BOUND_ATOL) and np.all(c <= hi + BOUND_ATOL), i
    # an ellipsoid around each URDF body: tr(Q J) >= 0 holds, so the centre of mass is inside it
    regions = com_regions_for(robot, "ellipsoid")
    fit = _estimator(reg, pi0, prior_weight=1e-3, com_regions=regions).fit(train, base)
    from mfid.estimators import pseudo_inertia

    J = pseudo_inertia(fit.parameters_[:60])
    assert all(np.sum(Q * J[i]) >= -BOUND_ATOL for i, Q in enumerate(regions))


def test_bad_bounds_raise(ur5_problem):
    robot, reg, pi0, truth, base, train, held = ur5_problem
    masses0 = pi0[0:60:10]
    with pytest.raises(ModelError, match="exclude its URDF mass"):
        mass_bounds_for(masses0, mass_bounds=(0.0, 1.0))  # link 2 has 8.4 kg
    with pytest.raises(ModelError, match="lower 3 > upper 1"):
        mass_bounds_for(masses0, mass_bounds=(3.0, 1.0))
    with pytest.raises(ModelError, match="6 pairs"):
        mass_bounds_for(masses0, mass_bounds=[(0, 10)] * 4)
    with pytest.raises(ModelError, match="mass_ratio"):
        mass_bounds_for(masses0, mass_ratio=(2.0, 3.0))
    with pytest.raises(MfidError, match="unknown centre-of-mass bound 'sphere'"):
        com_regions_for(robot, "sphere")
    far = [(np.full(3, 5.0), np.full(3, 6.0))] + [None] * 5
    with pytest.raises(ModelError, match="excludes the reference centre of mass"):
        _estimator(reg, pi0, prior_weight=1e-3, com_regions=far).fit(train, base)
    tiny = [ellipsoid_matrix(np.zeros(3), np.full(3, 1e-3))] + [None] * 5
    with pytest.raises(ModelError, match="ellipsoid of link 1 excludes the reference body"):
        _estimator(reg, pi0, prior_weight=1e-3, com_regions=tiny).fit(train, base)
    with pytest.raises(ModelError, match="exclude the reference mass"):
        _estimator(reg, pi0, mass_bounds=[(0, 1)] * 6).fit(train, base)
    with pytest.raises(ModelError, match="mass_bounds must have shape"):
        _estimator(reg, pi0, mass_bounds=[(0, 1)])
    with pytest.raises(ModelError, match="centre-of-mass box of link 1 must be"):
        _estimator(reg, pi0, com_regions=[(np.ones(3), np.zeros(3))] + [None] * 5)
    with pytest.raises(ModelError, match="prior_weight must be"):
        _estimator(reg, pi0, prior_weight=-1.0)
    with pytest.raises(ModelError, match="grid must be"):
        select_prior_weight(_estimator(reg, pi0), train, held, base, grid=[0.0, 1.0])


def _log(robot, N, seed, noise, source):
    rng = np.random.default_rng(seed)
    q, qd, qdd = robot.random_states(N, rng)
    tau = robot.inverse_dynamics(q, qd, qdd) + noise * rng.standard_normal((N, robot.n))
    return Dataset.from_arrays(q=q, qd=qd, qdd=qdd, tau=tau, t=np.arange(N) * 1e-3,
                               meta={"robot": robot.name, "source": source})


def test_pipeline_default_reports_the_chosen_weight_and_calls_the_urdf_a_reference():
    robot = load_robot("ur5")
    model = identify_physical(_log(robot, 500, 1, 0.05, "real"), robot=robot, friction="viscous,coulomb")
    info = model.info
    sel = info["prior_selection"]
    assert info["prior_weight"] == sel["weight"] and sel["weight"] in sel["grid"]
    assert len(sel["validation_error"]) == len(sel["grid"]) and sel["n_validation"] == 125
    assert "not ground truth" in info["urdf_role"] and "reference" in info["prior"]
    assert info["bounds"]["com"] == "box"
    assert info["plausible"] is True and info["plausibility"]["plausible"] is True
    assert "not ground truth" in info["plausibility"]["reference"] and len(info["plausibility"]["links"]) == 6
    free = identify_physical(_log(robot, 500, 1, 0.05, "simulated"), robot=robot, friction="viscous,coulomb",
                             prior_weight=None, com_bounds=None)
    assert "prior_selection" not in free.info and free.info["prior"] == "none"
    assert "ground truth only if" in free.info["urdf_role"]
    with pytest.raises(ModelError, match="prior_weight must be"):
        identify_physical(_log(robot, 100, 1, 0.05, "real"), robot=robot, prior_weight="often")
    with pytest.raises(ModelError, match="exclude its URDF mass"):
        identify_physical(_log(robot, 100, 1, 0.05, "real"), robot=robot, mass_bounds=(0, 1))


def test_conic_acceptance_rule():
    """OPTIMAL accepted at once; OPTIMAL_INACCURATE held back for the next solver and accepted with a
    warning only when none is optimal; failures raise naming every attempt."""
    import cvxpy as cp

    from mfid.errors import SolverError
    from mfid.estimators.conic import solve_conic

    x = cp.Variable(3)
    A = np.random.default_rng(0).standard_normal((5, 3))
    problem = cp.Problem(cp.Minimize(cp.sum_squares(A @ x - 1) + cp.sum(x)), [x >= 0.1, cp.norm(x) <= 5])
    starved = {"SCS": {"max_iters": 3}}
    sol = solve_conic(problem, [x], ["SCS", "CLARABEL"], starved)
    assert (sol.solver, sol.status, sol.accurate) == ("CLARABEL", "optimal", True)
    assert sol.attempts == [("SCS", "optimal_inaccurate"), ("CLARABEL", "optimal")]
    best = x.value.copy()
    with pytest.warns(RuntimeWarning, match="accepting SCS's inaccurate solution"):
        sol = solve_conic(problem, [x], ["SCS"], starved)
    assert (sol.status, sol.accurate) == ("optimal_inaccurate", False)
    assert not np.allclose(x.value, best, rtol=1e-9)  # SCS's own point is kept, not Clarabel's
    infeasible = cp.Problem(cp.Minimize(cp.sum(x)), [x >= 1, x <= 0])
    with pytest.raises(SolverError, match="toy fit failed.*CLARABEL: infeasible.*Relax it"):
        solve_conic(infeasible, [x], ["CLARABEL", None, "clarabel"], what="toy fit", hint="Relax it")


def test_auto_falls_back_to_a_fixed_weight_when_the_first_part_alone_is_unexcited():
    robot = load_robot("ur5")
    rng = np.random.default_rng(3)
    q, qd, qdd = robot.random_states(400, rng)
    qd[:300, 0] = np.abs(qd[:300, 0]) + 0.5  # joint 1 turns one way only in the first 75 %: Coulomb = offset there
    qd[300:, 0] = -np.abs(qd[300:, 0]) - 0.5
    tau = robot.inverse_dynamics(q, qd, qdd) + 0.05 * rng.standard_normal((400, robot.n))
    ds = Dataset.from_arrays(q=q, qd=qd, qdd=qdd, tau=tau, t=np.arange(400) * 1e-3)
    from mfid.identification.physical import FALLBACK_PRIOR_WEIGHT

    model = identify_physical(ds, robot=robot)
    assert model.info["prior_weight"] == FALLBACK_PRIOR_WEIGHT and "prior_selection" not in model.info
    assert "cannot choose it" in model.info["prior"] and "fc[1]" in model.info["prior"]


def test_a_weight_the_solvers_fail_at_is_skipped_not_fatal(ur5_problem, monkeypatch):
    """fit_path tries the fallback solver where the primary fails, and a weight where both fail is left out
    of the selection (status "failed: ..."), instead of failing the whole automatic prior weight."""
    from mfid.errors import SolverError
    from mfid.estimators import lmi

    robot, reg, pi0, truth, base, train, held = ur5_problem
    real = lmi.solve_conic
    calls = []

    def flaky(problem, variables, solvers, *args, **kw):
        gamma = problem.parameters()[0].value
        calls.append((solvers[0], gamma))
        if np.isclose(gamma, GRID[2]) or (np.isclose(gamma, GRID[3]) and solvers[0] == "CLARABEL"):
            raise SolverError(f"planted failure of {solvers[0]}")
        return real(problem, variables, solvers, *args, **kw)

    monkeypatch.setattr(lmi, "solve_conic", flaky)
    est = _estimator(reg, pi0, solver="CLARABEL", fallback="SCS")
    sel = select_prior_weight(est, train, held, base, grid=GRID, tolerance=0.02)
    assert sel.status[2].startswith("failed") and np.isinf(sel.validation_error[2]) and sel.weight != GRID[2]
    assert not sel.status[3].startswith("failed") and np.isfinite(sel.validation_error[3])  # the fallback solved it
    assert ("SCS", GRID[3]) in [(s, float(g)) for s, g in calls]
    monkeypatch.setattr(lmi, "solve_conic", lambda *a, **k: (_ for _ in ()).throw(SolverError("planted")))
    with pytest.raises(SolverError, match="no prior weight of the path"):
        _estimator(reg, pi0).fit_path(train, base, GRID[:2])
