"""Physical regressor, base parameters and the OLS / WLS / physically consistent estimators.

Identities against Pinocchio ground truth with named tolerances: regressor x true parameters =
inverse dynamics, the base projection reproduces the torques, exact recovery from noise-free
data, WLS efficiency against the Cramér-Rao bound, pseudo-inertia LMIs, and clear errors for
unexcited data and solver failures.
"""

import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest

from mfid.errors import DatasetError, ExcitationError, ModelError, SolverError
from mfid.estimators import (
    OrdinaryLeastSquares,
    PhysicallyConsistentLeastSquares,
    WeightedLeastSquares,
    parameters_from_pseudo_inertia,
    monte_carlo_efficiency,
    pseudo_inertia,
    pseudo_inertia_eigenvalues,
)
from mfid.regressors import BaseProjection, PhysicalRegressor, base_parameters
from mfid.robots import load_robot

ID_RTOL = 1e-10  # Y @ pi_true vs robot.inverse_dynamics, relative to max |tau|
PROJ_RTOL = 1e-9  # Y_b @ (K pi) vs Y @ pi, relative to max |tau|
RECOVERY_RTOL = 1e-8  # noise-free base parameters (norm) and held-out torques (max), relative
PSD_ATOL = 1e-9  # smallest pseudo-inertia eigenvalue after the consistent fit
PSEUDO_ATOL = 1e-14  # our pseudo-inertia vs pin.PseudoInertia
WLS_MIN_EFFICIENCY = 0.9  # median CRB_ii / MSE_i over base parameters
OLS_MAX_EFFICIENCY = 0.6  # OLS is clearly less efficient with tenfold noise differences
COMPARABLE = 1.5  # consistent-fit base error <= COMPARABLE * OLS base error
PRIOR_STD_RTOL = 0.1  # standard parameters with the prior, relative to the URDF's (norm)

FRICTION = ("viscous", "coulomb", "offset")
_CACHE = {}


def _setup(name, friction=FRICTION):
    """(robot, regressor, base projection), cached per robot and friction set."""
    key = (name, friction)
    if key not in _CACHE:
        robot = load_robot(name)
        reg = PhysicalRegressor(robot, friction=friction)
        _CACHE[key] = (robot, reg, base_parameters(reg, n_states=300))
    return _CACHE[key]


def _rel(a, b):
    return float(np.abs(a - b).max() / np.abs(b).max())


def _rel_norm(a, b):
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


# --------------------------------------------------------------------------------------------
# regressor
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["ur5", "panda", "kinova", "z1"])
def test_regressor_times_true_parameters_is_inverse_dynamics(name):
    robot = load_robot(name)
    reg = PhysicalRegressor(robot)
    q, qd, qdd = robot.random_states(20, np.random.default_rng(1))
    Y = reg.regressor(q, qd, qdd)
    assert Y.shape == (20, robot.n, reg.p)
    tau = robot.inverse_dynamics(q, qd, qdd)
    assert _rel(Y @ reg.true_parameters(), tau) <= ID_RTOL
    # single state, and the independent torque() path
    assert reg.regressor(q[0], qd[0], qdd[0]).shape == (robot.n, reg.p)
    assert _rel(reg.torque(reg.true_parameters(), q[3], qd[3], qdd[3]), tau[3]) <= ID_RTOL
    if name == "kinova":
        assert robot.nq != robot.n  # continuous joints: configuration (cos, sin) handled inside
    if name == "z1":
        assert (robot.damping > 0).all() and (robot.coulomb > 0).all()  # URDF damping + friction


def test_parameter_layout_and_names():
    robot = load_robot("ur5")
    reg = PhysicalRegressor(robot)
    assert reg.p == 60 + 18
    assert reg.parameter_names[:3] == ["link1.m", "link1.mc_x", "link1.mc_y"]
    assert reg.parameter_names[29] == "link3.Izz"
    assert reg.parameter_names[60:62] == ["fv[1]", "fv[2]"]
    assert reg.parameter_names[66] == "fc[1]" and reg.parameter_names[72] == "offset[1]"
    assert list(reg.blocks) == ["inertial", "viscous", "coulomb", "offset"]
    np.testing.assert_array_equal(reg.nonnegative_indices, np.arange(60, 72))
    assert PhysicalRegressor(robot, friction=None).p == 60
    assert PhysicalRegressor(robot, friction="viscous,offset").friction == ("viscous", "offset")
    assert PhysicalRegressor(robot, friction="none").p == 60
    with pytest.raises(ModelError, match="unknown friction block"):
        PhysicalRegressor(robot, friction=("stiction",))
    # friction not modelled -> the identity cannot hold, and the regressor says so
    assert PhysicalRegressor(load_robot("z1"), friction=None).unmodelled_terms() == ["viscous", "coulomb"]


def test_armature_column():
    robot = load_robot("ur5")
    arm = np.linspace(0.1, 0.6, robot.n)
    robot.model.armature = arm
    robot.armature = arm.copy()
    reg = PhysicalRegressor(robot, armature=True)
    assert reg.parameter_names[-1] == "armature[6]"
    assert reg.nonnegative_indices[-1] == reg.p - 1
    q, qd, qdd = robot.random_states(10, np.random.default_rng(2))
    tau = robot.inverse_dynamics(q, qd, qdd)
    assert _rel(reg.regressor(q, qd, qdd) @ reg.true_parameters(), tau) <= ID_RTOL


def test_normal_equations_are_chunked_sums():
    robot, reg, _ = _setup("z1")
    rng = np.random.default_rng(4)
    q, qd, qdd = robot.random_states(37, rng)
    tau = robot.inverse_dynamics(q, qd, qdd) + rng.standard_normal((37, robot.n))
    Y = reg.regressor(q, qd, qdd)
    w = rng.uniform(0.5, 2.0, (37, robot.n))
    eqs = reg.joint_normal_equations(q, qd, qdd, tau, weights=w, chunk_size=5)
    assert len(eqs) == robot.n and all(e.N == 37 and e.n == 1 for e in eqs)
    for j, e in enumerate(eqs):
        Yj = Y[:, j, :] * np.sqrt(w[:, j])[:, None]
        tj = tau[:, j] * np.sqrt(w[:, j])
        np.testing.assert_allclose(e.A, Yj.T @ Yj, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(e.b, Yj.T @ tj, rtol=1e-12, atol=1e-9)
        assert e.c == pytest.approx(tj @ tj, rel=1e-12)
    total = reg.normal_equations(q, qd, qdd, tau)
    Yf = Y.reshape(-1, reg.p)
    np.testing.assert_allclose(total.A, Yf.T @ Yf, rtol=1e-12, atol=1e-9)
    assert total.N == 37 and total.n == robot.n


def test_regressor_input_errors():
    robot, reg, _ = _setup("ur5")
    q, qd, qdd = robot.random_states(4, np.random.default_rng(0))
    with pytest.raises(ModelError, match="5 columns but the regressor has n = 6"):
        reg.regressor(q[:, :5], qd, qdd)
    with pytest.raises(ModelError, match="same shape"):
        reg.regressor(q, qd[:3], qdd)
    bad = qd.copy()
    bad[2, 1] = np.nan
    with pytest.raises(DatasetError, match="sample 2, joint 2"):
        reg.regressor(q, bad, qdd)
    with pytest.raises(ModelError, match="chunk_size"):
        reg.normal_equations(q, qd, qdd, qd, chunk_size=0)
    with pytest.raises(ModelError, match="weights"):
        reg.normal_equations(q, qd, qdd, qd, weights=np.ones(3))


# --------------------------------------------------------------------------------------------
# base parameters
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name, rank", [("ur5", 36), ("panda", 43)])
def test_base_ranks_and_projection(name, rank):
    robot, reg, _ = _setup(name, friction=None)
    ranks, bases = [], []
    for rtol in (1e-12, 1e-10, 1e-8, 1e-6, 1e-4):
        bp = base_parameters(reg, n_states=300, rtol=rtol)
        ranks.append(bp.rank)
        bases.append(tuple(bp.base_indices))
    assert ranks == [rank] * 5
    assert len(set(bases)) == 1
    bp = base_parameters(reg, n_states=300)
    assert isinstance(bp, BaseProjection) and bp.K.shape == (rank, reg.p)
    np.testing.assert_array_equal(bp.K[:, bp.base_indices], np.eye(rank))
    assert sorted(np.r_[bp.base_indices, bp.dependent_indices].tolist()) == list(range(reg.p))
    # fresh states: Y_b (K pi) == Y pi, and for a random (inconsistent) pi as well
    q, qd, qdd = robot.random_states(30, np.random.default_rng(99))
    Y = reg.regressor(q, qd, qdd)
    for pi in (reg.true_parameters(), np.random.default_rng(5).standard_normal(reg.p)):
        assert _rel(bp.restrict(Y) @ bp.to_base(pi), Y @ pi) <= PROJ_RTOL
    # a standard vector with dependent entries zero reproduces the torques too
    pi0 = bp.to_standard(bp.to_base(reg.true_parameters()))
    assert _rel(Y @ pi0, Y @ reg.true_parameters()) <= PROJ_RTOL
    # friction adds 3 columns per joint, all identifiable
    assert _setup(name)[2].rank == rank + 3 * robot.n


def test_base_parameter_names_are_symbolic():
    _, reg, bp = _setup("ur5", friction=None)
    assert len(bp.names) == bp.rank == 36
    assert all(isinstance(s, str) and s for s in bp.names)
    # the UR5 upper arm is 0.425 m long: the shoulder link's first moment absorbs the masses beyond
    assert any("0.425*link3.m" in s for s in bp.names)
    assert "link6.Izz + link5.Izz" in bp.names
    d = bp.to_dict()
    assert d["rank"] == 36 and len(d["K"]) == 36 and len(d["K"][0]) == reg.p


# --------------------------------------------------------------------------------------------
# OLS / WLS
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["ur5", "panda", "kinova", "z1"])
def test_noise_free_exact_recovery(name):
    robot, reg, bp = _setup(name)
    rng = np.random.default_rng(7)
    q, qd, qdd = robot.random_states(200, rng)
    eqs = reg.joint_normal_equations(q, qd, qdd, robot.inverse_dynamics(q, qd, qdd))
    truth = bp.to_base(reg.true_parameters())
    q2, qd2, qdd2 = robot.random_states(50, rng)
    Yb = bp.restrict(reg.regressor(q2, qd2, qdd2))
    tau2 = robot.inverse_dynamics(q2, qd2, qdd2)
    for est in (OrdinaryLeastSquares(), WeightedLeastSquares()):
        est.fit(eqs, bp)
        assert _rel_norm(est.base_parameters_, truth) <= RECOVERY_RTOL, type(est).__name__
        assert _rel(Yb @ est.base_parameters_, tau2) <= RECOVERY_RTOL
    assert est.residual_rms_.shape == (robot.n,)
    assert 1.0 <= est.condition_number_normalized_ < 1e3 and est.condition_number_ >= 1.0


def test_monte_carlo_wls_efficiency():
    robot, reg, bp = _setup("ur5", friction=None)
    q, qd, qdd = robot.random_states(300, np.random.default_rng(11))
    Y = reg.regressor(q, qd, qdd)
    tau = robot.inverse_dynamics(q, qd, qdd)
    sigma = np.array([2.0, 2.0, 2.0, 0.2, 0.2, 0.2])  # N m: tenfold between joints
    res = monte_carlo_efficiency(Y, tau, sigma, bp.to_base(reg.true_parameters()), base=bp, n_trials=200, seed=3)
    ols, wls = res["ols"], res["wls"]
    print(
        f"\nUR5 Monte Carlo 300 states x 200 trials: median efficiency OLS {ols.median_efficiency:.3f}, "
        f"WLS {wls.median_efficiency:.3f} (min {wls.min_efficiency:.3f}, trace ratio {wls.trace_ratio:.3f}, "
        f"mean NEES {wls.mean_nees:.1f} for r = {bp.rank})"
    )
    assert wls.median_efficiency >= WLS_MIN_EFFICIENCY
    assert ols.median_efficiency <= OLS_MAX_EFFICIENCY
    assert wls.efficiency.shape == (bp.rank,)


def test_estimator_diagnostics_on_noisy_data():
    robot, reg, bp = _setup("ur5")
    rng = np.random.default_rng(21)
    q, qd, qdd = robot.random_states(400, rng)
    sigma = np.array([1.0, 1.0, 1.0, 0.1, 0.1, 0.1])
    tau = robot.inverse_dynamics(q, qd, qdd) + rng.standard_normal((400, 6)) * sigma
    eqs = reg.joint_normal_equations(q, qd, qdd, tau)
    wls = WeightedLeastSquares().fit(eqs, bp)
    np.testing.assert_allclose(wls.sigma_, sigma, rtol=0.2)  # Gautier's per-joint estimates
    np.testing.assert_allclose(wls.residual_rms_, sigma, rtol=0.2)
    C = wls.covariance_
    assert np.allclose(C, C.T) and np.linalg.eigvalsh(C).min() > 0
    np.testing.assert_allclose(wls.std_, np.sqrt(np.diag(C)))
    big = np.abs(wls.base_parameters_) > 10 * wls.std_
    np.testing.assert_allclose(wls.relative_std_[big], 100 * wls.std_[big] / np.abs(wls.base_parameters_[big]))
    table = wls.to_pandas()
    assert list(table.columns) == ["name", "value", "std", "relative_std_percent"] and len(table) == bp.rank
    ols = OrdinaryLeastSquares().fit(eqs, bp)
    assert ols.sigma_.shape == (6,) and np.ptp(ols.sigma_) == 0  # one pooled noise level
    assert ols.condition_number_ == wls.condition_number_  # both of the unweighted regressor
    # a pooled NormalEquations is accepted as one group
    one = OrdinaryLeastSquares().fit(reg.normal_equations(q, qd, qdd, tau), bp)
    np.testing.assert_allclose(one.base_parameters_, ols.base_parameters_, rtol=1e-9, atol=1e-12)
    assert wls.rss(eqs).shape == (6,)


# --------------------------------------------------------------------------------------------
# pseudo-inertia and the physically consistent fit
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["ur5", "panda", "kinova"])
def test_pseudo_inertia_matches_pinocchio(name):
    robot = load_robot(name)
    pi = robot.inertial_parameters()
    J = pseudo_inertia(pi)
    for i in range(robot.n):
        Jp = pin.PseudoInertia.FromDynamicParameters(pi[10 * i : 10 * i + 10]).toMatrix()
        assert np.abs(J[i] - Jp).max() <= PSEUDO_ATOL
        np.testing.assert_allclose(parameters_from_pseudo_inertia(J[i]), pi[10 * i : 10 * i + 10], atol=1e-14)
    ev = pseudo_inertia_eigenvalues(pi)
    assert ev.shape == (robot.n, 4) and (ev > 0).all()


@pytest.fixture(scope="module")
def noisy_ur5():
    robot, reg, bp = _setup("ur5")
    rng = np.random.default_rng(3)
    q, qd, qdd = robot.random_states(500, rng)
    sigma = np.array([1.0, 1.0, 1.0, 0.1, 0.1, 0.1])
    tau = robot.inverse_dynamics(q, qd, qdd) + rng.standard_normal((500, 6)) * sigma
    eqs = reg.joint_normal_equations(q, qd, qdd, tau)
    ols = OrdinaryLeastSquares().fit(eqs, bp)
    return robot, reg, bp, eqs, ols


def test_physically_consistent_fit(noisy_ur5):
    robot, reg, bp, eqs, ols = noisy_ur5
    truth = bp.to_base(reg.true_parameters())
    # the OLS base estimate has no consistent standard representation with zero dependents
    assert pseudo_inertia_eigenvalues(bp.to_standard(ols.base_parameters_), robot.n).min() < 0
    fit = PhysicallyConsistentLeastSquares(robot.n, nonnegative=reg.nonnegative_indices).fit(eqs, bp)
    assert fit.status_ == "optimal" and fit.solver_ == "CLARABEL"
    assert fit.attempts_ == [("CLARABEL", "optimal")]
    assert fit.parameter_names_ == reg.parameter_names
    assert fit.pseudo_inertia_eigenvalues_.min() >= -PSD_ATOL
    assert pseudo_inertia_eigenvalues(fit.parameters_, robot.n).min() >= -PSD_ATOL
    assert (fit.parameters_[reg.nonnegative_indices] >= 0).all()
    e_ols, e_fit = _rel_norm(ols.base_parameters_, truth), _rel_norm(fit.base_parameters_, truth)
    print(f"\nUR5 base-parameter error: OLS {e_ols:.2e}, consistent {e_fit:.2e}, solve {fit.solve_time_:.3f} s")
    assert e_fit <= COMPARABLE * e_ols
    np.testing.assert_allclose(fit.base_parameters_, bp.to_base(fit.parameters_))
    assert fit.data_term_ == pytest.approx(robot.n, rel=0.2)  # whitened RSS / N ~ n


def test_physically_consistent_fit_with_prior(noisy_ur5):
    robot, reg, bp, eqs, ols = noisy_ur5
    pi0 = reg.true_parameters()
    truth = bp.to_base(pi0)
    free = PhysicallyConsistentLeastSquares(robot.n, nonnegative=reg.nonnegative_indices).fit(eqs, bp)
    fit = PhysicallyConsistentLeastSquares(
        robot.n, nonnegative=reg.nonnegative_indices, prior=pi0, prior_weight=1e-3
    ).fit(eqs, bp)
    assert fit.status_ == "optimal" and fit.solver_ == "CLARABEL"
    assert fit.pseudo_inertia_eigenvalues_.min() >= -PSD_ATOL
    inertial = slice(0, 10 * robot.n)
    e_prior = _rel_norm(fit.parameters_[inertial], pi0[inertial])
    e_free = _rel_norm(free.parameters_[inertial], pi0[inertial])
    print(
        f"\nUR5 standard-parameter error: no prior {e_free:.3g}, prior 1e-3 {e_prior:.3g}; base error "
        f"{_rel_norm(fit.base_parameters_, truth):.2e} (OLS {_rel_norm(ols.base_parameters_, truth):.2e}); "
        f"solve {fit.solve_time_:.3f} s"
    )
    assert e_prior <= PRIOR_STD_RTOL < e_free
    assert _rel_norm(fit.base_parameters_, truth) <= COMPARABLE * _rel_norm(ols.base_parameters_, truth)
    assert fit.prior_term_ >= 0 and fit.objective_ == pytest.approx(fit.data_term_ + 1e-3 * fit.prior_term_)


def test_solver_failures_raise_solver_error(noisy_ur5, monkeypatch):
    robot, reg, bp, eqs, _ = noisy_ur5
    starved = PhysicallyConsistentLeastSquares(
        robot.n, solver="SCS", fallback=None, solver_options={"SCS": {"max_iters": 5}}
    )
    # mfid.estimators.conic's rule: an inaccurate solution is accepted (with a warning) only when no
    # solver is optimal, and the LMI check then refuses a point beyond solver tolerance
    with pytest.warns(RuntimeWarning, match="inaccurate"), \
            pytest.raises(SolverError, match=r"SCS solution \(status optimal_inaccurate\) violates"):
        starved.fit(eqs, bp)

    import cvxpy as cp

    def broken(self, *args, **kwargs):
        raise cp.error.SolverError("simulated crash")

    monkeypatch.setattr(cp.Problem, "solve", broken)
    with pytest.raises(SolverError, match="CLARABEL: error: simulated crash; SCS: error: simulated crash"):
        PhysicallyConsistentLeastSquares(robot.n).fit(eqs, bp)


def test_scs_fallback_when_clarabel_fails(noisy_ur5, monkeypatch):
    robot, reg, bp, eqs, ols = noisy_ur5
    import cvxpy as cp

    original = cp.Problem.solve

    def clarabel_broken(self, *args, solver=None, **kwargs):
        if solver == "CLARABEL":
            raise cp.error.SolverError("simulated crash")
        return original(self, *args, solver=solver, **kwargs)

    monkeypatch.setattr(cp.Problem, "solve", clarabel_broken)
    fit = PhysicallyConsistentLeastSquares(robot.n, nonnegative=reg.nonnegative_indices).fit(eqs, bp)
    assert fit.solver_ == "SCS" and fit.status_ == "optimal"
    assert fit.attempts_[0][0] == "CLARABEL" and fit.attempts_[0][1].startswith("error")
    assert fit.pseudo_inertia_eigenvalues_.min() >= -PSD_ATOL  # SCS's point is polished onto the LMI
    truth = bp.to_base(reg.true_parameters())
    assert _rel_norm(fit.base_parameters_, truth) <= COMPARABLE * _rel_norm(ols.base_parameters_, truth)


def test_physical_estimator_input_errors(noisy_ur5):
    robot, reg, bp, eqs, _ = noisy_ur5
    with pytest.raises(ModelError, match="needs prior"):
        PhysicallyConsistentLeastSquares(robot.n, prior_weight=1e-3)
    bad = reg.true_parameters()
    bad[10 * 2 + 4 : 10 * 2 + 10] = [1.0, 0, 0.01, 0, 0, 0.01]  # violates the triangle inequality
    with pytest.raises(ModelError, match="prior link 3.*not positive definite"):
        PhysicallyConsistentLeastSquares(robot.n, prior=bad, prior_weight=1e-3).fit(eqs, bp)
    with pytest.raises(ModelError, match="n_links"):
        PhysicallyConsistentLeastSquares(20).fit(eqs, bp)
    with pytest.raises(ModelError, match="NormalEquations"):
        OrdinaryLeastSquares().fit(np.zeros((3, 3)), bp)
    with pytest.raises(ModelError, match="base_indices and K"):
        OrdinaryLeastSquares().fit(eqs, object())
    with pytest.raises(TypeError):
        OrdinaryLeastSquares(rcond=1e-3)


# --------------------------------------------------------------------------------------------
# unexcited data
# --------------------------------------------------------------------------------------------


def _estimators(reg):
    return [
        OrdinaryLeastSquares(),
        WeightedLeastSquares(),
        PhysicallyConsistentLeastSquares(reg.n, nonnegative=reg.nonnegative_indices),
    ]


def test_fixed_joint_raises_excitation_error_naming_parameters():
    robot, reg, bp = _setup("ur5")
    q, qd, qdd = robot.random_states(200, np.random.default_rng(8))
    q[:, 5], qd[:, 5], qdd[:, 5] = 0.3, 0.0, 0.0  # joint 6 never moves: its friction is unidentifiable
    eqs = reg.joint_normal_equations(q, qd, qdd, robot.inverse_dynamics(q, qd, qdd))
    for est in _estimators(reg):
        with pytest.raises(ExcitationError, match=r"do not excite 2 base parameter.*fv\[6\], fc\[6\]") as info:
            est.fit(eqs, bp)
        assert info.value.parameters == ["fv[6]", "fc[6]"]
    # without friction columns, a fixed first joint leaves 7 inertial base parameters unexcited
    robot, reg, bp = _setup("ur5", friction=None)
    q[:, 0], qd[:, 0], qdd[:, 0] = 0.3, 0.0, 0.0
    q[:, 5], qd[:, 5], qdd[:, 5] = robot.random_states(200, np.random.default_rng(9))[0][:, 5], 1.0, 0.5
    eqs = reg.joint_normal_equations(q, qd, qdd, robot.inverse_dynamics(q, qd, qdd))
    with pytest.raises(ExcitationError, match=r"7 base parameter.*link2\.Ixz") as info:
        OrdinaryLeastSquares().fit(eqs, bp)
    assert "link4.Ixz" in info.value.parameters


def test_collinear_columns_raise_excitation_error_naming_direction():
    robot, reg, bp = _setup("ur5")
    q, qd, qdd = robot.random_states(200, np.random.default_rng(8))
    qd[:, 5] = np.abs(qd[:, 5]) + 0.5  # joint 6 always turns forward: Coulomb == offset
    eqs = reg.joint_normal_equations(q, qd, qdd, robot.inverse_dynamics(q, qd, qdd))
    for est in _estimators(reg):
        with pytest.raises(ExcitationError, match=r"1 direction.*(fc\[6\].*offset\[6\]|offset\[6\].*fc\[6\])") as info:
            est.fit(eqs, bp)
        assert sorted(info.value.parameters) == ["fc[6]", "offset[6]"]


def test_too_few_samples():
    robot, reg, bp = _setup("ur5")
    q, qd, qdd = robot.random_states(5, np.random.default_rng(0))
    eqs = reg.joint_normal_equations(q, qd, qdd, robot.inverse_dynamics(q, qd, qdd))
    with pytest.raises(ExcitationError, match="30 torque samples cannot determine 54"):
        OrdinaryLeastSquares().fit(eqs, bp)


def test_estimator_module_does_not_import_pinocchio():
    code = "import sys, mfid.estimators.lmi, mfid.regressors; print('pinocchio' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
