"""Bases phi(q): analytic gradients against finite differences, counts, names, spec parsing."""

from math import comb

import numpy as np
import pytest

from mfid.errors import ModelError
from mfid.regressors import make_basis

FD_STEP = 1e-6  # rad, central differences
FD_RTOL = 1e-7  # relative to the largest gradient entry

SPECS = ["linear", "poly:2", "poly:3", "trig:1", "trig:2", "trig:3"]


def _fd_dphi(basis, q, h=FD_STEP):
    out = np.empty(q.shape[:1] + (basis.p, basis.n))
    for k in range(basis.n):
        e = np.zeros(basis.n)
        e[k] = h
        out[:, :, k] = (basis.phi(q + e) - basis.phi(q - e)) / (2 * h)
    return out


@pytest.mark.parametrize("n", [2, 4])
@pytest.mark.parametrize("spec", SPECS)
def test_dphi_matches_finite_differences(spec, n):
    basis = make_basis(spec, n)
    q = np.random.default_rng(1).uniform(-np.pi, np.pi, (7, n))
    d = basis.dphi(q)
    assert d.shape == (7, basis.p, n)
    fd = _fd_dphi(basis, q)
    assert np.abs(d - fd).max() <= FD_RTOL * max(1.0, np.abs(fd).max())
    phi2, d2 = basis.phi_dphi(q)
    np.testing.assert_array_equal(phi2, basis.phi(q))
    np.testing.assert_array_equal(d2, d)


@pytest.mark.parametrize("n", [1, 2, 3, 4, 7])
def test_counts(n):
    assert make_basis("linear", n).p == n + 1
    for D in range(0, 5):
        assert make_basis(f"poly:{D}", n).p == comb(n + D, D)
        assert make_basis(f"trig:{D}", n).p == sum(comb(n, d) * 2**d for d in range(min(D, n) + 1))


def test_trig2_planar_count():
    assert make_basis("trig:2", 2).p == 9


def test_trig2_names_and_values():
    basis = make_basis("trig:2", 2)
    assert basis.names == [
        "1", "cos q1", "sin q1", "cos q2", "sin q2",
        "cos q1*cos q2", "cos q1*sin q2", "sin q1*cos q2", "sin q1*sin q2",
    ]
    q1, q2 = 0.3, -1.1
    c1, s1, c2, s2 = np.cos(q1), np.sin(q1), np.cos(q2), np.sin(q2)
    expected = [1, c1, s1, c2, s2, c1 * c2, c1 * s2, s1 * c2, s1 * s2]
    np.testing.assert_allclose(basis.phi(np.array([q1, q2])), expected, rtol=0, atol=1e-15)
    assert basis.has_constant and not basis.has_linear


def test_poly_and_linear_names_values():
    lin = make_basis("linear", 3)
    assert lin.names == ["1", "q1", "q2", "q3"] and lin.spec == "linear"
    assert lin.has_constant and lin.linear_indices == (1, 2, 3)
    poly = make_basis("poly:2", 2)
    assert poly.names == ["1", "q1", "q2", "q1^2", "q1*q2", "q2^2"]
    q = np.array([2.0, -3.0])
    np.testing.assert_allclose(poly.phi(q), [1, 2, -3, 4, -6, 9])
    np.testing.assert_allclose(make_basis("poly:3", 2).phi(q)[-4:], [8, -12, 18, -27])


def test_single_state_and_batch_agree():
    basis = make_basis("trig:3", 4)
    q = np.random.default_rng(2).standard_normal((5, 4))
    np.testing.assert_array_equal(basis.phi(q[2]), basis.phi(q)[2])
    np.testing.assert_array_equal(basis.dphi(q[2]), basis.dphi(q)[2])
    assert basis.dphi(q[2]).shape == (basis.p, 4)


def test_spec_parsing():
    assert make_basis(" Poly:3 ", 2).spec == "poly:3"
    assert make_basis("trig:2", 2) == make_basis("trig:2", 2)
    b = make_basis("trig:2", 2)
    assert make_basis(b, 2) is b
    with pytest.raises(ModelError, match=r"unknown basis 'foo': expected linear, poly:D or trig:D"):
        make_basis("foo", 2)
    with pytest.raises(ModelError, match="non-negative integer"):
        make_basis("poly:x", 2)
    with pytest.raises(ModelError, match="non-negative integer"):
        make_basis("trig", 2)
    with pytest.raises(ModelError, match="takes no degree"):
        make_basis("linear:3", 2)
    with pytest.raises(ModelError, match="positive integer"):
        make_basis("linear", 0)
    with pytest.raises(ModelError, match="n = 3 joints, expected n = 2"):
        make_basis(make_basis("linear", 3), 2)


def test_bad_q_shape():
    basis = make_basis("trig:2", 2)
    with pytest.raises(ModelError, match="q has 3 columns but the basis 'trig:2' has n = 2 joints"):
        basis.phi(np.zeros((4, 3)))
    with pytest.raises(ModelError, match="q has 3 entries"):
        basis.dphi(np.zeros(3))
