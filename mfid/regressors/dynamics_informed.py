"""Kinematics-free "dynamics-informed" linear regressor of the seed paper, for any n and basis.

Model (n joints, SI units; tau in N m, q in rad)::

    tau = M(q) qdd + C(q, qd) qd + D qd + K q + G(q) [+ F_c tanh(qd / w) + b]
        = Y(q, qd, qdd) theta

- ``M(q)`` symmetric by construction: one parameter row per upper-triangle entry (a <= b,
  row-major), ``M_ab(q) = sum_k theta_M[(a,b), k] phi_k(q)``.
- ``C`` from M through Christoffel symbols (the paper's eq. 18)
  ``C_ij = sum_k c_ijk qd_k``, ``c_ijk = 1/2 (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i)``;
  so ``theta_C = theta_M`` and ``dM/dt - 2 C`` is skew-symmetric for every theta.
  The regressor uses ``(C qd)_i = (Mdot qd)_i - 1/2 qd^T (dM/dq_i) qd``.
- ``D``, ``K`` constant symmetric (upper-triangle parameters), ``G_i(q) = sum_k theta_G[i,k]
  phi_k(q)``, optional smoothed Coulomb friction ``F_c,i tanh(qd_i / w)`` and constant offset
  ``b_i`` per joint.

Blocks of theta, in this order (only those kept): ``"M"`` (n(n+1)/2 * p_phi, entry-major),
``"D"``, ``"K"`` (n(n+1)/2 each), ``"G"`` (n * p_phi, joint-major), ``"coulomb"``, ``"offset"``
(n each).  Blocks whose columns lie in the span of G by construction are dropped and recorded
in ``dropped`` with a reason: K when the basis contains every q_j, the offset when it
contains the constant 1.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from mfid.regressors._states import check_states, check_weights
from mfid.errors import DatasetError, ModelError
from mfid.regressors.bases import Basis, make_basis
from mfid._blas import single_threaded_blas

__all__ = [
    "DynamicsInformedRegressor",
    "NormalEquations",
    "collinear_blocks",
    "BLOCK_ORDER",
]

#: Order of the parameter blocks in theta.
BLOCK_ORDER = ("M", "D", "K", "G", "coulomb", "offset")

_CHUNK_BYTES = 50e6
_DICT_KEYS = {
    "kind",
    "n",
    "basis",
    "damping",
    "stiffness",
    "coulomb",
    "offset",
    "coulomb_width",
    "drop_collinear",
}


@dataclasses.dataclass
class NormalEquations:
    """Sufficient statistics of a weighted least-squares problem ``tau ~ Y theta``.

    ``A = sum Y^T W Y`` (p, p), ``b = sum Y^T W tau`` (p,), ``c = sum tau^T W tau`` (scalar,
    N^2 m^2 times weight units), accumulated over ``N`` samples of ``n`` joints.  Then
    ``||W^(1/2) (tau - Y theta)||^2 = c - 2 b.theta + theta^T A theta`` (see :meth:`rss`).
    Merge two logs with :meth:`merge` or ``+`` (streaming).
    """

    A: np.ndarray
    b: np.ndarray
    c: float
    N: int
    n: int

    @property
    def p(self) -> int:
        """Number of parameters."""
        return self.b.shape[0]

    @classmethod
    def zeros(cls, p: int, n: int) -> "NormalEquations":
        """Empty statistics (N = 0) for p parameters and n joints."""
        return cls(np.zeros((p, p)), np.zeros(p), 0.0, 0, n)

    def merge(self, other: "NormalEquations") -> "NormalEquations":
        """Statistics of the two logs together: A, b, c and N add.  Raises ModelError on a
        parameter-count or joint-count mismatch."""
        if not isinstance(other, NormalEquations):
            raise ModelError(f"can only merge NormalEquations, got {type(other).__name__}")
        if other.p != self.p or other.n != self.n:
            raise ModelError(
                f"cannot merge normal equations with p = {other.p}, n = {other.n} into "
                f"p = {self.p}, n = {self.n}: they come from different regressors"
            )
        return NormalEquations(
            self.A + other.A, self.b + other.b, self.c + other.c, self.N + other.N, self.n
        )

    __add__ = merge

    def rss(self, theta) -> float:
        """Weighted residual sum of squares ``c - 2 b.theta + theta^T A theta`` at theta (p,).

        Cancellation makes this inaccurate (absolute error ~ 1e-16 c) when the fit is tight.
        """
        theta = np.asarray(theta, dtype=float)
        if theta.shape != (self.p,):
            raise ModelError(f"theta has shape {theta.shape}, expected ({self.p},)")
        return float(self.c - 2.0 * self.b @ theta + theta @ self.A @ theta)


class DynamicsInformedRegressor:
    """Linear-in-parameters kinematics-free model ``tau = Y(q, qd, qdd) theta`` (module docstring).

    Parameters
    ----------
    n : number of joints (>= 1).
    basis : spec ``"linear"``, ``"poly:D"``, ``"trig:D"``, or a
        :class:`~mfid.regressors.bases.Basis`.
    damping, stiffness : include the constant symmetric D (N m s/rad) and K (N m/rad) blocks.
    coulomb : include smoothed Coulomb friction ``F_c tanh(qd / w)`` per joint (N m).
    offset : include a constant torque offset b per joint (N m).
    coulomb_width : w in rad/s (> 0).
    drop_collinear : drop blocks that are in the span of G by construction (default True;
        False keeps them, only for diagnostics such as :func:`collinear_blocks`).

    Attributes: ``n``, ``basis``, ``p``, ``blocks`` (name -> slice into theta, kept blocks only),
    ``dropped`` (list of ``(block, reason)``), ``parameter_names`` (p strings, joints from 1).
    Raises :class:`~mfid.errors.ModelError` for a bad n, basis or width; unknown keywords raise
    TypeError.
    """

    kind = "dynamics-informed"

    def __init__(
        self,
        n: int,
        basis="linear",
        *,
        damping: bool = True,
        stiffness: bool = True,
        coulomb: bool = False,
        offset: bool = False,
        coulomb_width: float = 0.02,
        drop_collinear: bool = True,
    ):
        self.basis: Basis = make_basis(basis, n)
        self.n = self.basis.n
        w = float(coulomb_width)
        if not (math.isfinite(w) and w > 0):
            raise ModelError(
                f"coulomb_width must be a positive number of rad/s, got {coulomb_width!r}"
            )
        self.coulomb_width = w
        self.damping = bool(damping)
        self.stiffness = bool(stiffness)
        self.coulomb = bool(coulomb)
        self.offset = bool(offset)
        self.drop_collinear = bool(drop_collinear)

        n, pb = self.n, self.basis.p
        iu = np.triu_indices(n)
        self._ia, self._ib = iu[0].astype(np.intp), iu[1].astype(np.intp)
        self._n_up = self._ia.size
        self._off = self._ia != self._ib

        spec = self.basis.spec
        self.dropped: list[tuple[str, str]] = []
        wanted = {
            "M": True,
            "D": self.damping,
            "K": self.stiffness,
            "G": True,
            "coulomb": self.coulomb,
            "offset": self.offset,
        }
        if self.stiffness and self.basis.has_linear and self.drop_collinear:
            wanted["K"] = False
            self.dropped.append(
                (
                    "K",
                    f"K q lies in the span of G: basis {spec!r} contains every q_j, so the "
                    "stiffness is absorbed in the G[i]:q_j coefficients and is not separately "
                    "identifiable; use a trig:D basis to identify K",
                )
            )
        if self.offset and self.basis.has_constant and self.drop_collinear:
            wanted["offset"] = False
            self.dropped.append(
                (
                    "offset",
                    f"the constant offset lies in the span of G: basis {spec!r} contains the "
                    "constant 1, so the offset is absorbed in the G[i]:1 coefficients",
                )
            )
        sizes = {
            "M": self._n_up * pb,
            "D": self._n_up,
            "K": self._n_up,
            "G": n * pb,
            "coulomb": n,
            "offset": n,
        }
        self.blocks: dict[str, slice] = {}
        start = 0
        for name in BLOCK_ORDER:
            if wanted[name]:
                self.blocks[name] = slice(start, start + sizes[name])
                start += sizes[name]
        self.p = start

        names: list[str] = []
        pair = [f"{a + 1},{b + 1}" for a, b in zip(self._ia, self._ib)]
        for name in self.blocks:
            if name == "M":
                names += [f"M[{ab}]:{f}" for ab in pair for f in self.basis.names]
            elif name in ("D", "K"):
                names += [f"{name}[{ab}]" for ab in pair]
            elif name == "G":
                names += [f"G[{i + 1}]:{f}" for i in range(n) for f in self.basis.names]
            else:
                names += [f"{name}[{i + 1}]" for i in range(n)]
        self.parameter_names = names

    # --- description ---------------------------------------------------------------
    @property
    def upper_pairs(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(a, b, off): row and column indices (n (n + 1) / 2,) of the upper-triangle entries a <= b of the
        symmetric matrices M, D, K, in the order of their parameter blocks, and whether each entry is
        off-diagonal (bool).  Read-only views."""
        views = (self._ia.view(), self._ib.view(), self._off.view())
        for v in views:
            v.flags.writeable = False
        return views

    def __repr__(self) -> str:
        keys = ("damping", "stiffness", "coulomb", "offset")
        flags = ", ".join(f"{k}={getattr(self, k)}" for k in keys)
        return (
            f"DynamicsInformedRegressor(n={self.n}, basis={self.basis.spec!r}, {flags}, "
            f"p={self.p})"
        )

    def to_dict(self) -> dict:
        """JSON-able description (no parameters): kind, n, basis spec, flags, coulomb width."""
        return {
            "kind": self.kind,
            "n": self.n,
            "basis": self.basis.spec,
            "damping": self.damping,
            "stiffness": self.stiffness,
            "coulomb": self.coulomb,
            "offset": self.offset,
            "coulomb_width": self.coulomb_width,
            "drop_collinear": self.drop_collinear,
        }

    @classmethod
    def from_dict(cls, d: dict) -> "DynamicsInformedRegressor":
        """Rebuild from :meth:`to_dict` output.  Raises ModelError on a missing or unknown key
        or a wrong ``kind``."""
        if not isinstance(d, dict):
            raise ModelError(f"regressor description must be a dict, got {type(d).__name__}")
        unknown = set(d) - _DICT_KEYS
        if unknown:
            raise ModelError(
                f"unknown key(s) {sorted(unknown)} in dynamics-informed regressor description; "
                f"expected a subset of {sorted(_DICT_KEYS)}"
            )
        for key in ("n", "basis"):
            if key not in d:
                raise ModelError(f"dynamics-informed regressor description lacks the key {key!r}")
        if d.get("kind", cls.kind) != cls.kind:
            raise ModelError(f"model kind is {d['kind']!r}, expected {cls.kind!r}")
        kwargs = {k: v for k, v in d.items() if k not in ("kind", "n", "basis")}
        return cls(d["n"], d["basis"], **kwargs)

    def unpack(self, theta) -> dict[str, np.ndarray]:
        """Split theta (p,) into its blocks: ``"M"`` (n(n+1)/2, p_phi) rows in upper-triangle
        row-major order, ``"D"``/``"K"`` as symmetric (n, n) matrices, ``"G"`` (n, p_phi),
        ``"coulomb"``/``"offset"`` (n,).  Only kept blocks appear."""
        theta = self._check_theta(theta)
        out = {}
        for name, sl in self.blocks.items():
            t = theta[sl]
            if name == "M":
                out[name] = t.reshape(self._n_up, self.basis.p).copy()
            elif name == "G":
                out[name] = t.reshape(self.n, self.basis.p).copy()
            elif name in ("D", "K"):
                out[name] = self._sym(t)
            else:
                out[name] = t.copy()
        return out

    # --- input checks --------------------------------------------------------------
    def _check_theta(self, theta) -> np.ndarray:
        theta = np.asarray(theta, dtype=float)
        if theta.shape != (self.p,):
            raise ModelError(
                f"theta has shape {theta.shape} but the regressor has p = {self.p} parameters "
                f"(blocks {list(self.blocks)})"
            )
        return theta

    def _check_states(self, **arrays) -> tuple[list[np.ndarray], bool]:
        """2-D float copies of the named (n,) or (N, n) arrays and whether the input was 1-D."""
        return check_states(self.n, **arrays)

    def _sym(self, t: np.ndarray) -> np.ndarray:
        """Symmetric (..., n, n) matrix from upper-triangle values (..., n(n+1)/2)."""
        S = np.zeros(t.shape[:-1] + (self.n, self.n))
        S[..., self._ia, self._ib] = t
        S[..., self._ib, self._ia] = t
        return S

    # --- regressor -----------------------------------------------------------------
    def regressor(self, q, qd, qdd) -> np.ndarray:
        """Regressor Y with ``tau = Y theta``: (n, p) for one state (n,), (N, n, p) for (N, n).

        q in rad, qd in rad/s, qdd in rad/s^2.  Vectorised over samples.  Raises ModelError on
        wrong shapes, DatasetError on NaN/inf.
        """
        (q, qd, qdd), single = self._check_states(q=q, qd=qd, qdd=qdd)
        Y = self.regressor_batch(q, qd, qdd)
        return Y[0] if single else Y

    def regressor_batch(self, q, qd, qdd) -> np.ndarray:
        """:meth:`regressor` (N, n, p) for checked float batches q, qd, qdd (N, n), without the checks.

        Parameters
        ----------
        q, qd, qdd : states (N, n) [rad, rad/s, rad/s^2], float64, finite.
        """
        N, n, pb = q.shape[0], self.n, self.basis.p
        ia, ib, off, nu = self._ia, self._ib, self._off, self._n_up
        Y = np.zeros((N, n, self.p))
        phi, dphi = self.basis.phi_dphi_batch(q)  # (N, pb), (N, pb, n)
        for name, sl in self.blocks.items():
            if name == "M":
                s = np.einsum("nkj,nj->nk", dphi, qd)  # d phi_k / dt
                u = qdd[:, :, None] * phi[:, None, :] + qd[:, :, None] * s[:, None, :]  # (N, n, pb)
                w = qd[:, ia] * qd[:, ib] * np.where(off, 2.0, 1.0)  # qd^T E_ab qd, (N, nu)
                YM = -0.5 * w[:, None, :, None] * dphi.transpose(0, 2, 1)[:, :, None, :]
                cols = np.arange(nu)
                YM[:, ia, cols, :] += u[:, ib, :]
                YM[:, ib[off], cols[off], :] += u[:, ia[off], :]
                Y[:, :, sl] = YM.reshape(N, n, nu * pb)
            elif name in ("D", "K"):
                x = qd if name == "D" else q
                cols = np.arange(sl.start, sl.stop)
                Y[:, ia, cols] += x[:, ib]
                Y[:, ib[off], cols[off]] += x[:, ia[off]]
            elif name == "G":
                idx = np.arange(n)[:, None]
                Y[:, idx, sl.start + idx * pb + np.arange(pb)] = phi[:, None, :]  # (N, n, pb)
            elif name == "coulomb":
                idx = np.arange(n)
                Y[:, idx, sl.start + idx] = np.tanh(qd / self.coulomb_width)
            elif name == "offset":
                idx = np.arange(n)
                Y[:, idx, sl.start + idx] = 1.0
        return Y

    def default_chunk_size(self) -> int:
        """Samples per chunk in :meth:`normal_equations` so a chunk's arrays are about 50 MB."""
        per_sample = 8 * self.n * self.p * 3  # Y, weighted Y, M-block temporaries
        return max(1, int(_CHUNK_BYTES // per_sample))

    @single_threaded_blas
    def normal_equations(
        self, q, qd, qdd, tau, weights=None, *, chunk_size: int | None = None
    ) -> NormalEquations:
        """Least-squares statistics ``A = Y^T W Y``, ``b = Y^T W tau``, ``c = tau^T W tau``.

        q, qd, qdd, tau: (N, n) or (n,) (rad, rad/s, rad/s^2, N m).  weights: None (W = I),
        per joint (n,), or per sample and joint (N, n); finite and >= 0.  Accumulated over
        chunks of ``chunk_size`` samples (default :meth:`default_chunk_size`) so memory stays
        bounded for long logs.  Returns :class:`NormalEquations`.
        """
        (q, qd, qdd, tau), _ = self._check_states(q=q, qd=qd, qdd=qdd, tau=tau)
        N, n = q.shape
        W = check_weights(weights, N, n)
        if chunk_size is None:
            chunk_size = self.default_chunk_size()
        if (
            isinstance(chunk_size, bool)
            or not isinstance(chunk_size, (int, np.integer))
            or chunk_size < 1
        ):
            raise ModelError(f"chunk_size must be a positive integer, got {chunk_size!r}")
        p = self.p
        A = np.zeros((p, p), order="F")  # upper triangle, accumulated in place by BLAS syrk
        b, c = np.zeros(p), 0.0
        for s0 in range(0, N, int(chunk_size)):
            sl = slice(s0, min(N, s0 + int(chunk_size)))
            Y = self.regressor_batch(q[sl], qd[sl], qdd[sl]).reshape(-1, p)
            t = tau[sl].reshape(-1)
            if W is not None:  # Y^T W Y = (W^1/2 Y)^T (W^1/2 Y), W >= 0 checked above
                r = np.sqrt(W[sl].reshape(-1))
                Y, t = Y * r[:, None], t * r
            A = _syrk_upper_acc(Y, A)
            b += Y.T @ t
            c += float(t @ t)
        A = np.triu(A)
        A = A + np.triu(A, 1).T
        return NormalEquations(np.ascontiguousarray(A), b, c, N, n)

    # --- evaluation from theta -----------------------------------------------------
    def _basis_q(self, q):
        (q,), single = self._check_states(q=q)
        return q, single

    def mass_matrix(self, theta, q) -> np.ndarray:
        """Symmetric ``M(q)`` (kg m^2): (n, n) for q (n,), (N, n, n) for q (N, n)."""
        theta = self._check_theta(theta)
        q, single = self._basis_q(q)
        tM = theta[self.blocks["M"]].reshape(self._n_up, self.basis.p)
        M = self._sym(self.basis.phi_batch(q) @ tM.T)
        return M[0] if single else M

    def dmass_dq(self, theta, q) -> np.ndarray:
        """``dM_ij / dq_k``: (n, n, n) or (N, n, n, n), last axis k (kg m^2 / rad)."""
        theta = self._check_theta(theta)
        q, single = self._basis_q(q)
        dM = self._dmass_batch(theta, q)
        return dM[0] if single else dM

    def _dmass_batch(self, theta, q):
        tM = theta[self.blocks["M"]].reshape(self._n_up, self.basis.p)
        _, dphi = self.basis.phi_dphi_batch(q)
        dMu = np.einsum("uk,nkj->nuj", tM, dphi)  # (N, nu, n)
        return np.moveaxis(self._sym(np.moveaxis(dMu, 1, -1)), 1, -1)  # (N, n, n, k)

    def coriolis_matrix(self, theta, q, qd) -> np.ndarray:
        """Christoffel Coriolis matrix ``C_ij = sum_k c_ijk qd_k``,
        ``c_ijk = 1/2 (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i)``.

        q (n,) or (N, n) in rad, qd same shape in rad/s; returns (n, n) or (N, n, n) (N m s).
        """
        theta = self._check_theta(theta)
        (q, qd), single = self._check_states(q=q, qd=qd)
        dM = self._dmass_batch(theta, q)  # [n, i, j, k] = dM_ij/dq_k
        C = 0.5 * (
            np.einsum("nijk,nk->nij", dM, qd)
            + np.einsum("nikj,nk->nij", dM, qd)
            - np.einsum("njki,nk->nij", dM, qd)
        )
        return C[0] if single else C

    def gravity(self, theta, q) -> np.ndarray:
        """``G_i(q) = sum_k theta_G[i, k] phi_k(q)`` (N m): (n,) or (N, n)."""
        theta = self._check_theta(theta)
        q, single = self._basis_q(q)
        tG = theta[self.blocks["G"]].reshape(self.n, self.basis.p)
        g = self.basis.phi_batch(q) @ tG.T
        return g[0] if single else g

    def damping_matrix(self, theta) -> np.ndarray:
        """Symmetric viscous damping D (n, n) in N m s/rad; zeros if the block is absent."""
        theta = self._check_theta(theta)
        if "D" not in self.blocks:
            return np.zeros((self.n, self.n))
        return self._sym(theta[self.blocks["D"]])

    def stiffness_matrix(self, theta) -> np.ndarray:
        """Symmetric stiffness K (n, n) in N m/rad; zeros if the block is absent or was dropped
        (with a basis containing every q_j, K q is part of G)."""
        theta = self._check_theta(theta)
        if "K" not in self.blocks:
            return np.zeros((self.n, self.n))
        return self._sym(theta[self.blocks["K"]])

    def friction(self, theta, qd) -> np.ndarray:
        """Coulomb and offset terms ``F_c tanh(qd / w) + b`` (N m): (n,) or (N, n).

        Viscous friction is in :meth:`damping_matrix`.  Zeros when neither block is kept.
        """
        theta = self._check_theta(theta)
        (qd,), single = self._check_states(qd=qd)
        f = np.zeros_like(qd)
        if "coulomb" in self.blocks:
            f += theta[self.blocks["coulomb"]] * np.tanh(qd / self.coulomb_width)
        if "offset" in self.blocks:
            f += theta[self.blocks["offset"]]
        return f[0] if single else f

    def torque(self, theta, q, qd, qdd) -> np.ndarray:
        """Inverse dynamics ``M qdd + C qd + D qd + K q + G + F_c tanh(qd/w) + b`` (N m) from the
        matrices (an independent path to ``Y theta``): (n,) or (N, n)."""
        theta = self._check_theta(theta)
        (q, qd, qdd), single = self._check_states(q=q, qd=qd, qdd=qdd)
        M = self.mass_matrix(theta, q)
        C = self.coriolis_matrix(theta, q, qd)
        tau = (
            np.einsum("nij,nj->ni", M, qdd)
            + np.einsum("nij,nj->ni", C, qd)
            + qd @ self.damping_matrix(theta).T
            + q @ self.stiffness_matrix(theta).T
            + self.gravity(theta, q)
            + self.friction(theta, qd)
        )
        return tau[0] if single else tau


def _syrk_upper_acc(Y: np.ndarray, A: np.ndarray) -> np.ndarray:
    """``A += Y^T Y`` on the upper triangle (A Fortran-ordered, updated in place), Y (m, p)."""
    from scipy.linalg.blas import dsyrk as _dsyrk  # lazy: scipy.linalg is slow to import

    Yt = Y.T  # Fortran view of a C-ordered Y: no copy
    if Y.dtype != np.float64 or not Yt.flags.f_contiguous:
        Yt = np.asfortranarray(Yt, dtype=np.float64)
    return _dsyrk(1.0, Yt, beta=1.0, c=A, trans=0, lower=0, overwrite_c=1)


def collinear_blocks(
    regressor: DynamicsInformedRegressor,
    *,
    n_states: int | None = None,
    seed=0,
    rtol: float = 1e-9,
) -> list[str]:
    """Blocks whose columns all lie in the span of the other blocks' columns (numeric check).

    Builds Y at ``n_states`` random states (q uniform in [-pi, pi], qd and qdd standard normal;
    default enough rows for 3x the parameter count), scales each column to unit norm and
    compares ranks by SVD with relative tolerance ``rtol``: block B is reported when
    ``rank(Y) == rank(Y without B)``.  ``seed`` is an int or a ``numpy.random.Generator``.
    regressor : the :class:`DynamicsInformedRegressor` whose blocks are checked.
    Returns block names in theta order (empty list: no block is redundant).
    """
    reg = regressor
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    n = reg.n
    if n_states is None:
        n_states = int(math.ceil(3 * reg.p / n)) + 20
    q = rng.uniform(-np.pi, np.pi, (n_states, n))
    qd = rng.standard_normal((n_states, n))
    qdd = rng.standard_normal((n_states, n))
    Y = reg.regressor(q, qd, qdd).reshape(-1, reg.p)
    norms = np.linalg.norm(Y, axis=0)
    Y = Y / np.where(norms > 0, norms, 1.0)

    def rank(X):
        if X.shape[1] == 0:
            return 0
        s = np.linalg.svd(X, compute_uv=False)
        return int(np.sum(s > rtol * s[0])) if s[0] > 0 else 0

    full = rank(Y)
    out = []
    for name, sl in reg.blocks.items():
        keep = np.ones(reg.p, dtype=bool)
        keep[sl] = False
        if rank(Y[:, keep]) == full:
            out.append(name)
    return out
