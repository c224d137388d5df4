"""Basis functions phi(q) for the kinematics-free dynamics-informed regressor.

Every basis is a *product basis*: function m is ``phi_m(q) = prod_j f_{m,j}(q_j)``, each factor
one of a small per-joint table (powers ``q_j^e`` for polynomials; ``1, cos q_j, sin q_j`` for
the trigonometric family).  That gives the values and the analytic gradient with a loop over the
n joints only, never over samples.

Families (``make_basis(spec, n)``):

- ``"linear"``: the seed paper's ``[1, q_1, ..., q_n]`` (p = n + 1).
- ``"poly:D"``: all monomials of q of total degree <= D, ordered by degree, then
  lexicographically (p = C(n + D, D)).
- ``"trig:D"``: 1, cos q_k, sin q_k and their products across *distinct* joints with at most D
  factors (p = sum_{d <= min(D, n)} C(n, d) 2^d).  ``trig:2`` represents a planar 2R arm exactly.

Shapes: ``q`` is ``(n,)`` (one state, rad) or ``(N, n)``; ``phi(q)`` is ``(p,)`` or ``(N, p)``;
``dphi(q)`` is ``(p, n)`` or ``(N, p, n)`` with ``dphi[..., m, k] = d phi_m / d q_k`` (1/rad).
"""

from __future__ import annotations

import itertools
import re

import numpy as np

from mfid.errors import ModelError

__all__ = [
    "Basis",
    "LinearBasis",
    "PolynomialBasis",
    "TrigonometricBasis",
    "make_basis",
    "BASIS_FAMILIES",
]

#: Spec families understood by :func:`make_basis`.
BASIS_FAMILIES = ("linear", "poly", "trig")

_SPEC_HELP = "expected linear, poly:D or trig:D"


def _check_n(n) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or int(n) < 1:
        raise ModelError(f"number of joints n must be a positive integer, got {n!r}")
    return int(n)


class Basis:
    """A product basis ``phi_m(q) = prod_j f_{m,j}(q_j)`` (see the module docstring).

    Attributes: ``spec`` (normalised string, e.g. ``"trig:2"``), ``family``, ``degree``,
    ``n`` (joints), ``p`` (number of functions), ``names`` (list of ``p`` strings such as
    ``"1"``, ``"q2"``, ``"cos q1*sin q2"``), ``codes`` (``(p, n)`` int array: the factor of
    joint j in function m), ``constant_index`` (index of the function ``1`` or ``None``) and
    ``linear_indices`` (indices of ``q_1..q_n`` if every ``q_j`` is a basis function, else
    ``None``).  Subclasses define the per-joint factor table.
    """

    family: str = ""

    def __init__(self, n: int, degree: int, codes: np.ndarray, names: list[str]):
        self.n = n
        self.degree = degree
        self.codes = np.asarray(codes, dtype=np.intp).reshape(-1, n)
        self.codes.setflags(write=False)
        self.names = list(names)
        self.p = self.codes.shape[0]
        self.constant_index = self._find_row(np.zeros(n, dtype=np.intp))
        self.linear_indices = self._find_linear()

    # --- structure -----------------------------------------------------------------
    @property
    def spec(self) -> str:
        """Normalised spec string, accepted by :func:`make_basis`."""
        return f"{self.family}:{self.degree}"

    @property
    def has_constant(self) -> bool:
        """True if the function ``1`` is in the basis (a constant offset is then in span G)."""
        return self.constant_index is not None

    @property
    def has_linear(self) -> bool:
        """True if every ``q_j`` is a basis function (``K q`` is then in the span of G)."""
        return self.linear_indices is not None

    def _find_row(self, row: np.ndarray) -> int | None:
        hits = np.flatnonzero((self.codes == row).all(axis=1))
        return int(hits[0]) if hits.size else None

    def _linear_code(self) -> int | None:
        """Factor code meaning ``f(q_j) = q_j``, or None if the family has none."""
        return None

    def _find_linear(self) -> tuple[int, ...] | None:
        code = self._linear_code()
        if code is None:
            return None
        idx = []
        for j in range(self.n):
            row = np.zeros(self.n, dtype=np.intp)
            row[j] = code
            m = self._find_row(row)
            if m is None:
                return None
            idx.append(m)
        return tuple(idx)

    # --- evaluation ----------------------------------------------------------------
    def _tables(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per-joint factor values and derivatives, each ``(N, n, L)`` for L factor codes."""
        raise NotImplementedError

    def _as_batch(self, q) -> tuple[np.ndarray, bool]:
        q = np.asarray(q, dtype=float)
        if q.ndim == 1:
            if q.shape[0] != self.n:
                raise ModelError(
                    f"q has {q.shape[0]} entries but the basis {self.spec!r} "
                    f"has n = {self.n} joints"
                )
            return q[None, :], True
        if q.ndim == 2:
            if q.shape[1] != self.n:
                raise ModelError(
                    f"q has {q.shape[1]} columns but the basis {self.spec!r} "
                    f"has n = {self.n} joints"
                )
            return q, False
        raise ModelError(f"q must have shape (n,) or (N, n), got shape {q.shape}")

    def _factors(self, q: np.ndarray) -> tuple[list[np.ndarray], list[np.ndarray]]:
        """Lists over joints j of ``(N, p)`` factor values f_{m,j}(q_j) and derivatives."""
        T, dT = self._tables(q)
        F = [T[:, j, self.codes[:, j]] for j in range(self.n)]
        dF = [dT[:, j, self.codes[:, j]] for j in range(self.n)]
        return F, dF

    def phi(self, q) -> np.ndarray:
        """Basis values ``phi(q)``: ``(p,)`` for q ``(n,)``, ``(N, p)`` for q ``(N, n)``."""
        qb, single = self._as_batch(q)
        out = self.phi_batch(qb)
        return out[0] if single else out

    def dphi(self, q) -> np.ndarray:
        """Analytic gradient ``d phi_m / d q_k``: ``(p, n)`` or ``(N, p, n)`` (1/rad)."""
        qb, single = self._as_batch(q)
        out = self.phi_dphi_batch(qb)[1]
        return out[0] if single else out

    def phi_dphi(self, q) -> tuple[np.ndarray, np.ndarray]:
        """Both ``phi(q)`` and ``dphi(q)`` from one evaluation of the factor tables."""
        qb, single = self._as_batch(q)
        phi, dphi = self.phi_dphi_batch(qb)
        return (phi[0], dphi[0]) if single else (phi, dphi)

    def phi_batch(self, q: np.ndarray) -> np.ndarray:
        """``phi(q)`` (N, p) for a checked float batch q (N, n) [rad], without the shape checks of :meth:`phi`
        (for regressors that have validated their states already).

        Parameters
        ----------
        q : joint positions (N, n) [rad], float64.
        """
        T, _ = self._tables(q)
        out = np.ones((q.shape[0], self.p))
        for j in range(self.n):
            out *= T[:, j, self.codes[:, j]]
        return out

    def phi_dphi_batch(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(phi (N, p), dphi (N, p, n) [1/rad])`` for a checked float batch q (N, n) [rad], without the
        shape checks of :meth:`phi_dphi`.

        Parameters
        ----------
        q : joint positions (N, n) [rad], float64.
        """
        F, dF = self._factors(q)
        N, n = q.shape[0], self.n
        # prefix[j] = prod_{i<j} F_i, suffix[j] = prod_{i>j} F_i  ->  d/dq_k = prefix dF_k suffix
        prefix = [np.ones((N, self.p))]
        for j in range(n - 1):
            prefix.append(prefix[-1] * F[j])
        phi = prefix[-1] * F[n - 1]
        dphi = np.empty((N, self.p, n))
        suffix = np.ones((N, self.p))
        for k in range(n - 1, -1, -1):
            dphi[:, :, k] = prefix[k] * dF[k] * suffix
            suffix = suffix * F[k]
        return phi, dphi


    #: the former private name, still read by mfid.control.mfctc (its owner switches it to phi_dphi_batch)
    _phi_dphi_batch = phi_dphi_batch
    def __repr__(self) -> str:
        return f"{type(self).__name__}(spec={self.spec!r}, n={self.n}, p={self.p})"

    def __eq__(self, other) -> bool:
        return isinstance(other, Basis) and other.spec == self.spec and other.n == self.n

    def __hash__(self) -> int:
        return hash((self.spec, self.n))


class PolynomialBasis(Basis):
    """All monomials ``prod_j q_j^e_j`` with ``sum e_j <= D`` (spec ``"poly:D"``).

    Order: by total degree, then lexicographic in the joint indices (``1, q1, q2, q1^2, q1*q2,
    q2^2, ...``).  Factor code of joint j is its exponent e_j.
    """

    family = "poly"

    def __init__(self, n: int, degree: int):
        n = _check_n(n)
        codes, names = [], []
        for d in range(degree + 1):
            for combo in itertools.combinations_with_replacement(range(n), d):
                e = np.bincount(np.asarray(combo, dtype=np.intp), minlength=n)
                codes.append(e)
                parts = [f"q{j + 1}" if e[j] == 1 else f"q{j + 1}^{e[j]}" for j in range(n) if e[j]]
                names.append("*".join(parts) if parts else "1")
        super().__init__(n, degree, np.array(codes, dtype=np.intp), names)

    def _linear_code(self) -> int | None:
        return 1

    def _tables(self, q):
        L = self.degree + 1
        e = np.arange(L)
        T = np.ones(q.shape + (L,))
        for k in range(1, L):
            T[..., k] = T[..., k - 1] * q
        dT = np.zeros_like(T)
        dT[..., 1:] = e[1:] * T[..., :-1]
        return T, dT


class LinearBasis(PolynomialBasis):
    """The seed paper's basis ``[1, q_1, ..., q_n]`` (spec ``"linear"``; equals ``poly:1``) for n joints."""

    family = "linear"

    def __init__(self, n: int):
        super().__init__(n, 1)

    @property
    def spec(self) -> str:
        return "linear"


class TrigonometricBasis(Basis):
    """Products of ``cos q_k``, ``sin q_k`` over distinct joints, at most D factors ("trig:D").

    Order: by number of factors, then joint subsets lexicographically, then cos before sin for
    each joint (n = 2, D = 2: ``1, c1, s1, c2, s2, c1c2, c1s2, s1c2, s1s2``).  Factor codes:
    0 -> 1, 1 -> cos q_j, 2 -> sin q_j.  n : joints; degree : D, the most factors per term.
    """

    family = "trig"

    def __init__(self, n: int, degree: int):
        n = _check_n(n)
        codes, names = [], []
        for d in range(min(degree, n) + 1):
            for joints in itertools.combinations(range(n), d):
                for kinds in itertools.product((1, 2), repeat=d):
                    c = np.zeros(n, dtype=np.intp)
                    c[list(joints)] = kinds
                    codes.append(c)
                    parts = [
                        f"{'cos' if kd == 1 else 'sin'} q{j + 1}" for j, kd in zip(joints, kinds)
                    ]
                    names.append("*".join(parts) if parts else "1")
        super().__init__(n, degree, np.array(codes, dtype=np.intp), names)

    def _tables(self, q):
        c, s = np.cos(q), np.sin(q)
        T = np.stack([np.ones_like(q), c, s], axis=-1)
        dT = np.stack([np.zeros_like(q), -s, c], axis=-1)
        return T, dT


_SPEC_RE = re.compile(r"^\s*([A-Za-z]+)\s*(?::\s*(\S*)\s*)?$")


def make_basis(spec, n: int) -> Basis:
    """Build a basis from a spec string: ``"linear"``, ``"poly:D"`` or ``"trig:D"`` (D >= 0).

    ``spec`` may also be a :class:`Basis`, returned unchanged if its ``n`` matches.  Raises
    :class:`~mfid.errors.ModelError` for an unknown family, a bad degree, or a bad ``n``.
    """
    n = _check_n(n)
    if isinstance(spec, Basis):
        if spec.n != n:
            raise ModelError(f"basis {spec.spec!r} is for n = {spec.n} joints, expected n = {n}")
        return spec
    if not isinstance(spec, str):
        raise ModelError(f"basis spec must be a string ({_SPEC_HELP}), got {type(spec).__name__}")
    m = _SPEC_RE.match(spec)
    family = m.group(1).lower() if m else None
    if family not in BASIS_FAMILIES:
        raise ModelError(f"unknown basis {spec!r}: {_SPEC_HELP}")
    deg_text = m.group(2)
    if family == "linear":
        if deg_text not in (None, "", "1"):
            raise ModelError(f"bad basis {spec!r}: 'linear' takes no degree ({_SPEC_HELP})")
        return LinearBasis(n)
    if deg_text is None or not deg_text.isdigit():
        raise ModelError(
            f"bad basis {spec!r}: the degree D must be a non-negative integer, e.g. '{family}:2'"
        )
    degree = int(deg_text)
    if family == "poly":
        return PolynomialBasis(n, degree)
    return TrigonometricBasis(n, degree)
