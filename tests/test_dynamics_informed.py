"""Dynamics-informed regressor: Y theta against the matrix path, Christoffel structure,
known-answer recovery of a 2-link arm, collinearity rules, normal equations."""

import json

import numpy as np
import pytest

from mfid.errors import DatasetError, ModelError
from mfid.regressors import DynamicsInformedRegressor, NormalEquations, collinear_blocks

SPECS = ["linear", "poly:2", "poly:3", "trig:1", "trig:2", "trig:3"]

PATH_RTOL = 1e-12  # Y theta vs matrices: same math, different rounding
FD_STEP = 1e-6  # rad (q + h qd: h in s)
FD_RTOL = 1e-7  # finite-difference identities, relative to the largest entry
RECOVERY_RTOL = 1e-6  # noise-free known-answer fits (Frobenius / norm ratio)
RANK_RTOL = 1e-9  # relative singular-value tolerance for rank decisions


def _states(n, N, seed):
    rng = np.random.default_rng(seed)
    q = rng.uniform(-np.pi, np.pi, (N, n))
    qd = rng.uniform(-2.0, 2.0, (N, n))
    qdd = rng.uniform(-5.0, 5.0, (N, n))
    return q, qd, qdd


def _rel(a, b):
    return np.linalg.norm(a - b) / np.linalg.norm(b)


def _full(n, spec, **kw):
    """Regressor with every optional block on (collinear ones dropped by the default rule)."""
    return DynamicsInformedRegressor(
        n, spec, damping=True, stiffness=True, coulomb=True, offset=True, **kw
    )


# --- Y theta against the matrices --------------------------------------------------------


@pytest.mark.parametrize("n", [2, 3])
@pytest.mark.parametrize("spec", SPECS)
def test_regressor_times_theta_equals_torque(spec, n):
    for drop in (True, False):
        reg = _full(n, spec, drop_collinear=drop)
        theta = np.random.default_rng(3).standard_normal(reg.p)
        q, qd, qdd = _states(n, 6, seed=4)
        Y = reg.regressor(q, qd, qdd)
        assert Y.shape == (6, n, reg.p)
        tau = reg.torque(theta, q, qd, qdd)
        assert np.abs(Y @ theta - tau).max() <= PATH_RTOL * 100 * np.abs(tau).max()
        # single state equals the batch row
        np.testing.assert_allclose(reg.regressor(q[1], qd[1], qdd[1]), Y[1], rtol=0, atol=1e-14)
        single = reg.torque(theta, q[1], qd[1], qdd[1])
        np.testing.assert_allclose(single, tau[1], rtol=0, atol=1e-12)


def test_regressor_blocks_by_hand():
    """Linear basis, n = 2, single state: columns of D, G and coulomb written out."""
    reg = DynamicsInformedRegressor(2, "linear", coulomb=True, coulomb_width=0.5)
    q, qd, qdd = np.array([0.2, -0.4]), np.array([0.3, 0.7]), np.array([1.0, 2.0])
    Y = reg.regressor(q, qd, qdd)
    names = reg.parameter_names
    col = {nm: Y[:, i] for i, nm in enumerate(names)}
    np.testing.assert_array_equal(col["D[1,1]"], [0.3, 0.0])
    np.testing.assert_array_equal(col["D[1,2]"], [0.7, 0.3])
    np.testing.assert_array_equal(col["G[2]:q1"], [0.0, 0.2])
    np.testing.assert_allclose(col["coulomb[2]"], [0.0, np.tanh(0.7 / 0.5)])
    # M[1,2] on phi = 1: E_12 qdd = [qdd2, qdd1] (no velocity terms, grad phi = 0)
    np.testing.assert_array_equal(col["M[1,2]:1"], [2.0, 1.0])
    # M[2,2] on phi = q1: qdd2 q1 e2 + qd2 qd1 e2 - 1/2 qd2^2 e1
    np.testing.assert_allclose(col["M[2,2]:q1"], [-0.5 * 0.49, 2.0 * 0.2 + 0.7 * 0.3])


# --- structure of M and C -----------------------------------------------------------------


@pytest.mark.parametrize("spec", SPECS)
def test_mass_symmetric_and_skew_symmetry(spec):
    n = 3
    reg = _full(n, spec)
    theta = np.random.default_rng(5).standard_normal(reg.p)
    q, qd, _ = _states(n, 5, seed=6)
    M = reg.mass_matrix(theta, q)
    assert M.shape == (5, n, n)
    np.testing.assert_array_equal(M, np.swapaxes(M, 1, 2))
    h = FD_STEP
    Mdot = (reg.mass_matrix(theta, q + h * qd) - reg.mass_matrix(theta, q - h * qd)) / (2 * h)
    S = Mdot - 2.0 * reg.coriolis_matrix(theta, q, qd)
    scale = max(1.0, np.abs(Mdot).max())
    assert np.abs(S + np.swapaxes(S, 1, 2)).max() <= FD_RTOL * scale
    # Mdot - 2C itself is far from zero, so the check above is not vacuous
    assert np.abs(S).max() > 1e-3 * scale


@pytest.mark.parametrize("spec", SPECS)
def test_dmass_dq_and_christoffel(spec):
    n = 3
    reg = _full(n, spec)
    theta = np.random.default_rng(7).standard_normal(reg.p)
    q, qd, _ = _states(n, 4, seed=8)
    dM = reg.dmass_dq(theta, q)
    assert dM.shape == (4, n, n, n)
    fd = np.empty_like(dM)
    for k in range(n):
        e = np.zeros(n)
        e[k] = FD_STEP
        fd[..., k] = (reg.mass_matrix(theta, q + e) - reg.mass_matrix(theta, q - e)) / (2 * FD_STEP)
    scale = max(1.0, np.abs(fd).max())
    assert np.abs(dM - fd).max() <= FD_RTOL * scale
    # direct Christoffel symbols from the finite-difference dM
    c = 0.5 * (fd + np.swapaxes(fd, 2, 3) - np.transpose(fd, (0, 3, 2, 1)))  # c[n,i,j,k]
    C_fd = np.einsum("nijk,nk->nij", c, qd)
    C = reg.coriolis_matrix(theta, q, qd)
    assert np.abs(C - C_fd).max() <= FD_RTOL * scale * np.abs(qd).max() * 3


# --- known answer: the DeLaN 2-link arm -----------------------------------------------------

DELAN_DAMPING = 3.0  # N m s / rad


def _delan_true(q, qd, qdd, damping=0.0):
    q1, q2 = q[:, 0], q[:, 1]
    c2 = np.cos(q2)
    M = np.empty((len(q), 2, 2))
    M[:, 0, 0] = 1.372729 + 1.0 * c2
    M[:, 0, 1] = M[:, 1, 0] = 0.517615 + 0.5 * c2
    M[:, 1, 1] = 0.517615
    h = -0.5 * np.sin(q2)
    C = np.zeros((len(q), 2, 2))
    C[:, 0, 0] = h * qd[:, 1]
    C[:, 0, 1] = h * (qd[:, 0] + qd[:, 1])
    C[:, 1, 0] = -h * qd[:, 0]
    g = np.stack([2.625 * np.cos(q1) + 1.5 * np.cos(q1 + q2), 1.5 * np.cos(q1 + q2)], axis=1)
    tau = np.einsum("nij,nj->ni", M, qdd) + np.einsum("nij,nj->ni", C, qd) + g + damping * qd
    return M, C, g, tau


def _fit(reg, q, qd, qdd, tau):
    Y = reg.regressor(q, qd, qdd).reshape(-1, reg.p)
    theta, *_ = np.linalg.lstsq(Y, tau.reshape(-1), rcond=None)
    return theta


@pytest.mark.parametrize("stiffness", [False, True])
def test_delan_two_link_known_answer(stiffness):
    reg = DynamicsInformedRegressor(2, "trig:2", damping=True, stiffness=stiffness)
    q, qd, qdd = _states(2, 300, seed=10)
    *_, tau = _delan_true(q, qd, qdd)
    theta = _fit(reg, q, qd, qdd, tau)
    qv, qdv, qddv = _states(2, 200, seed=11)
    M, C, g, tau_v = _delan_true(qv, qdv, qddv)
    assert _rel(reg.mass_matrix(theta, qv), M) < RECOVERY_RTOL
    assert _rel(reg.coriolis_matrix(theta, qv, qdv), C) < RECOVERY_RTOL
    assert _rel(reg.gravity(theta, qv), g) < RECOVERY_RTOL
    assert _rel(reg.torque(theta, qv, qdv, qddv), tau_v) < RECOVERY_RTOL
    assert np.abs(reg.damping_matrix(theta)).max() < RECOVERY_RTOL
    assert np.abs(reg.stiffness_matrix(theta)).max() < RECOVERY_RTOL
    # the parameters themselves, by name
    named = dict(zip(reg.parameter_names, theta))
    expected = {
        "M[1,1]:1": 1.372729, "M[1,1]:cos q2": 1.0, "M[1,2]:1": 0.517615,
        "M[1,2]:cos q2": 0.5, "M[2,2]:1": 0.517615, "G[1]:cos q1": 2.625,
        "G[1]:cos q1*cos q2": 1.5, "G[1]:sin q1*sin q2": -1.5,
        "G[2]:cos q1*cos q2": 1.5, "G[2]:sin q1*sin q2": -1.5,
    }
    for name, value in named.items():
        assert abs(value - expected.get(name, 0.0)) < RECOVERY_RTOL, name


def test_delan_two_link_damping_recovered():
    reg = DynamicsInformedRegressor(2, "trig:2", damping=True, stiffness=True, coulomb=True)
    q, qd, qdd = _states(2, 300, seed=12)
    *_, tau = _delan_true(q, qd, qdd, damping=DELAN_DAMPING)
    fc = np.array([0.4, 0.25])
    tau = tau + fc * np.tanh(qd / reg.coulomb_width)
    theta = _fit(reg, q, qd, qdd, tau)
    assert _rel(reg.damping_matrix(theta), DELAN_DAMPING * np.eye(2)) < RECOVERY_RTOL
    np.testing.assert_allclose(reg.unpack(theta)["coulomb"], fc, rtol=RECOVERY_RTOL)
    qv, qdv, _ = _states(2, 50, seed=13)
    _, C, _, _ = _delan_true(qv, qdv, qdv)
    assert _rel(reg.coriolis_matrix(theta, qv, qdv), C) < RECOVERY_RTOL


# --- collinearity ---------------------------------------------------------------------------


def test_linear_drops_stiffness_and_offset_with_reasons():
    reg = _full(2, "linear")
    dropped = dict(reg.dropped)
    assert set(dropped) == {"K", "offset"}
    assert "span of G" in dropped["K"] and "span of G" in dropped["offset"]
    assert "K" not in reg.blocks and "offset" not in reg.blocks
    assert not any(name.startswith(("K[", "offset[")) for name in reg.parameter_names)
    np.testing.assert_array_equal(reg.stiffness_matrix(np.zeros(reg.p)), np.zeros((2, 2)))


def test_trig_keeps_stiffness():
    reg = _full(2, "trig:2")
    assert "K" in reg.blocks and [b for b, _ in reg.dropped] == ["offset"]
    # offset not requested: nothing dropped
    assert DynamicsInformedRegressor(2, "trig:2").dropped == []


@pytest.mark.parametrize("n", [2, 3])
@pytest.mark.parametrize("spec", ["linear", "poly:2", "trig:1", "trig:2"])
def test_numeric_collinearity_agrees_with_structural_rule(spec, n):
    kept = _full(n, spec)
    everything = _full(n, spec, drop_collinear=False)
    assert collinear_blocks(everything, seed=1, rtol=RANK_RTOL) == [b for b, _ in kept.dropped]
    assert collinear_blocks(kept, seed=1, rtol=RANK_RTOL) == []
    # the kept regressor has full column rank
    q, qd, qdd = _states(n, 3 * kept.p // n + 20, seed=2)
    Y = kept.regressor(q, qd, qdd).reshape(-1, kept.p)
    Y = Y / np.linalg.norm(Y, axis=0)
    s = np.linalg.svd(Y, compute_uv=False)
    assert s[-1] > RANK_RTOL * s[0]


# --- normal equations --------------------------------------------------------------------------


def test_normal_equations_match_direct_and_chunks():
    n = 3
    reg = _full(n, "trig:2")
    q, qd, qdd = _states(n, 23, seed=20)
    tau = np.random.default_rng(21).standard_normal((23, n))
    Y = reg.regressor(q, qd, qdd)
    rng = np.random.default_rng(22)
    for weights in (None, rng.uniform(0.5, 2.0, n), rng.uniform(0.0, 2.0, (23, n))):
        W = np.ones((23, n)) if weights is None else np.broadcast_to(weights, (23, n))
        A = np.einsum("sip,si,siq->pq", Y, W, Y)
        b = np.einsum("sip,si,si->p", Y, W, tau)
        c = float(np.sum(W * tau**2))
        whole = reg.normal_equations(q, qd, qdd, tau, weights)
        assert isinstance(whole, NormalEquations) and whole.N == 23 and whole.n == n
        scale = np.abs(A).max()
        assert np.abs(whole.A - A).max() <= 1e-12 * scale
        assert np.abs(whole.b - b).max() <= 1e-12 * np.abs(b).max()
        assert abs(whole.c - c) <= 1e-12 * c
        for chunk in (1, 3, 7):
            part = reg.normal_equations(q, qd, qdd, tau, weights, chunk_size=chunk)
            assert np.abs(part.A - whole.A).max() <= 1e-12 * scale
            assert np.abs(part.b - whole.b).max() <= 1e-12 * np.abs(b).max()
        # streaming: two halves merged equal the whole
        if weights is None or np.ndim(weights) == 1:
            merged = reg.normal_equations(q[:10], qd[:10], qdd[:10], tau[:10], weights) + \
                reg.normal_equations(q[10:], qd[10:], qdd[10:], tau[10:], weights)
            assert merged.N == 23
            assert np.abs(merged.A - whole.A).max() <= 1e-12 * scale
            assert abs(merged.c - whole.c) <= 1e-12 * c
        theta = rng.standard_normal(reg.p)
        r = (Y @ theta - tau)
        assert abs(whole.rss(theta) - np.sum(W * r**2)) <= 1e-9 * np.sum(W * r**2)


def test_default_chunk_is_bounded():
    reg = _full(7, "trig:3")
    assert 1 <= reg.default_chunk_size() * 7 * reg.p * 8 <= 50e6


def test_merge_mismatch():
    a = NormalEquations.zeros(5, 2)
    with pytest.raises(ModelError, match="different regressors"):
        a.merge(NormalEquations.zeros(6, 2))


# --- description, names and bad input ----------------------------------------------------------


def test_parameter_names_and_dict_round_trip():
    reg = DynamicsInformedRegressor(2, "trig:2", coulomb=True, offset=True, coulomb_width=0.05)
    assert len(reg.parameter_names) == reg.p == 27 + 3 + 3 + 18 + 2
    for name in ("M[1,2]:cos q2", "D[1,1]", "K[1,2]", "G[2]:1", "coulomb[2]"):
        assert name in reg.parameter_names
    d = json.loads(json.dumps(reg.to_dict()))
    back = DynamicsInformedRegressor.from_dict(d)
    assert back.to_dict() == reg.to_dict() and back.parameter_names == reg.parameter_names
    assert back.dropped == reg.dropped
    with pytest.raises(ModelError, match="unknown key"):
        DynamicsInformedRegressor.from_dict({**d, "colomb": True})
    with pytest.raises(ModelError, match="lacks the key 'basis'"):
        DynamicsInformedRegressor.from_dict({"n": 2})
    with pytest.raises(ModelError, match="expected 'dynamics-informed'"):
        DynamicsInformedRegressor.from_dict({**d, "kind": "physical"})
    with pytest.raises(TypeError):
        DynamicsInformedRegressor(2, "linear", colomb=True)


def test_unpack_blocks():
    reg = DynamicsInformedRegressor(2, "linear")
    theta = np.arange(reg.p, dtype=float)
    parts = reg.unpack(theta)
    assert list(parts) == ["M", "D", "G"]
    assert parts["M"].shape == (3, 3) and parts["G"].shape == (2, 3)
    np.testing.assert_array_equal(parts["D"], reg.damping_matrix(theta))


def test_bad_shapes_raise():
    reg = DynamicsInformedRegressor(2, "trig:2")
    z = np.zeros((4, 2))
    with pytest.raises(ModelError, match="q has 3 columns but the regressor has n = 2 joints"):
        reg.regressor(np.zeros((4, 3)), z, z)
    with pytest.raises(ModelError, match="qd has shape \\(5, 2\\) but q has shape \\(4, 2\\)"):
        reg.regressor(z, np.zeros((5, 2)), z)
    with pytest.raises(ModelError, match="qdd must have shape"):
        reg.regressor(z, z, np.zeros((4, 2, 1)))
    with pytest.raises(ModelError, match="theta has shape \\(3,\\) but the regressor has p = "):
        reg.mass_matrix(np.zeros(3), z)
    with pytest.raises(ModelError, match="weights have shape"):
        reg.normal_equations(z, z, z, z, weights=np.ones(3))
    with pytest.raises(ModelError, match="non-negative"):
        reg.normal_equations(z, z, z, z, weights=-np.ones(2))
    with pytest.raises(ModelError, match="tau has 3 entries"):
        reg.normal_equations(z[0], z[0], z[0], np.zeros(3))
    with pytest.raises(ModelError, match="chunk_size"):
        reg.normal_equations(z, z, z, z, chunk_size=0)
    bad = z.copy()
    bad[2, 1] = np.nan
    with pytest.raises(DatasetError, match="sample 2, joint 2"):
        reg.regressor(z, bad, z)
    with pytest.raises(ModelError, match="coulomb_width"):
        DynamicsInformedRegressor(2, "linear", coulomb_width=0.0)
    with pytest.raises(ModelError, match="unknown basis 'foo'"):
        DynamicsInformedRegressor(2, "foo")


def test_upper_pairs_follow_the_symmetric_blocks():
    """The documented index view of the M/D/K blocks: upper triangle in row-major order, off flags."""
    reg = DynamicsInformedRegressor(3, "linear")
    a, b, off = reg.upper_pairs
    ia, ib = np.triu_indices(3)
    np.testing.assert_array_equal(a, ia)
    np.testing.assert_array_equal(b, ib)
    np.testing.assert_array_equal(off, a != b)
    with pytest.raises(ValueError, match="read-only"):
        a[0] = 2
