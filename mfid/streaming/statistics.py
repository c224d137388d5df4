"""Mergeable sufficient statistics of least squares: per-joint TSQR factors of the scaled, augmented data.

For joint j and a block of samples, with the regressor rows ``Y_j`` (N, p), the torques ``tau_j`` (N,)
and fixed power-of-two column scales ``S = diag(s)`` (p,)::

    X_j = [Y_j S | tau_j] = Q_j R_j,     R_j = [[R11, z], [0, rho]]   (p + 1, p + 1), upper triangular

R_j holds everything a batch least-squares method needs, exactly (Q_j orthogonal):

    A_j = Y_j^T Y_j = S^-1 R11^T R11 S^-1,   b_j = S^-1 R11^T z,   c_j = ||z||^2 + rho^2,
    RSS_j(x) = ||tau_j - Y_j x||^2 = ||R_j [S^-1 x; -1]||^2.

Two blocks merge by one more QR, ``R = qr([R_a; R_b])`` (TSQR): ``R^T R = R_a^T R_a + R_b^T R_b`` is the
statistic of both blocks, so the merge is associative and commutative up to round-off, and any tree of
merges (chunks of a file, files on workers) gives the statistics of the whole log.

Why R factors and not summed normal equations: the residual of any candidate x is a sum of squares
of the small vector ``R_j [S^-1 x; -1]`` (no cancellation in ``c - 2 b.x + x^T A x``, which loses
``log10(c / RSS)`` digits on nearly noise-free logs), and R keeps the conditioning of the data
(cond R = cond Y) for estimators that accept a square root.  Householder QR is invariant to
power-of-two column scales, so ``S`` (chosen once from a probe of the data, exactly representable)
changes nothing in R's relative accuracy but keeps every column near unit size when the normal
equations are formed from it.  The cost is about twice the flops of a Gram update.

Alongside R: the sample count and the moments of q (mean and scatter, Chan's parallel merge) that the
kinematics-free models keep as their validity region.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from mfid.errors import ModelError
from mfid.estimators.batch import SquareRootNormalEquations
from mfid.regressors import NormalEquations

__all__ = ["SquareRootStatistics", "StateMoments", "probe_scales", "chunk_statistics", "merge_all"]


def probe_scales(Y) -> np.ndarray:
    """Power-of-two column scales s (p,) with ``Y s`` columns of RMS in [0.7, 1.4]; 1 for zero columns.

    Parameters
    ----------
    Y : a probe of the regressor, (N, n, p) or (rows, p).
    """
    Y = np.asarray(Y, dtype=float)
    Y = Y.reshape(-1, Y.shape[-1])
    rms = np.sqrt(np.mean(Y**2, axis=0))
    with np.errstate(divide="ignore"):
        e = np.where(rms > 0, -np.round(np.log2(np.where(rms > 0, rms, 1.0))), 0.0)
    return np.ldexp(1.0, e.astype(int))


@dataclass
class SquareRootStatistics:
    """Per-joint triangular factors of the augmented scaled data (module docstring).

    R : (n, p + 1, p + 1) upper triangular; scale : (p,) column scales s; N : samples.
    """

    R: np.ndarray
    scale: np.ndarray
    N: int

    @property
    def n(self) -> int:
        return int(self.R.shape[0])

    @property
    def p(self) -> int:
        return int(self.R.shape[-1] - 1)

    def merge(self, other: "SquareRootStatistics") -> "SquareRootStatistics":
        """Statistics of both sample sets: ``R = qr([R_a; R_b S_b^-1 S_a])`` per joint (other's columns brought to
        this one's scales: power-of-two ratios, exact), N added.

        Raises ModelError when the joint or parameter count differs."""
        if not isinstance(other, SquareRootStatistics):
            raise ModelError(f"can only merge SquareRootStatistics, got {type(other).__name__}")
        if other.R.shape != self.R.shape:
            raise ModelError(f"cannot merge statistics of shape {other.R.shape} into {self.R.shape}: they come from "
                             "different regressors")
        theirs = other.R
        if not np.array_equal(other.scale, self.scale):  # R_b S_b^-1 S_a: power-of-two ratios, exact
            theirs = theirs.copy()
            theirs[:, :, : self.p] *= self.scale / other.scale
        R = np.linalg.qr(np.concatenate([self.R, theirs], axis=1), mode="r")
        return SquareRootStatistics(R, self.scale, self.N + other.N)

    __add__ = merge

    def normal_equations(self) -> list[NormalEquations]:
        """Per-joint :class:`~mfid.regressors.NormalEquations` (A_j, b_j, c_j; N samples, n = 1), the
        input of :mod:`mfid.estimators`' least-squares and LMI fits."""
        p = self.p
        B = self.R[:, :, :p] / self.scale  # R11 S^-1 (with the zero last row)
        z = self.R[:, :, p]
        A = np.einsum("jkp,jkq->jpq", B, B)
        A = 0.5 * (A + A.transpose(0, 2, 1))
        b = np.einsum("jkp,jk->jp", B, z)
        c = np.einsum("jk,jk->j", z, z)
        return [NormalEquations(A[j], b[j], float(c[j]), self.N, 1) for j in range(self.n)]

    def pooled(self) -> SquareRootNormalEquations:
        """The joints pooled into one problem (a parameter vector shared by every joint, as the
        kinematics-free regressors): root ``qr([R_1; ...; R_n])`` with the column scales undone (exact:
        powers of two), A, b, c the sums of the joints' (``sum_normal_equations`` of
        :meth:`normal_equations`, up to round-off); N samples, n joints."""
        R = np.linalg.qr(self.R.reshape(-1, self.p + 1), mode="r")
        root = np.hstack([R[:, : self.p] / self.scale, R[:, self.p:]])
        return SquareRootNormalEquations.from_root(root, self.N, self.n)

    def rss(self, x) -> np.ndarray:
        """Per-joint residual sums of squares ||tau_j - Y_j x||^2 (n,) [N^2 m^2] at parameters x (p,),
        without cancellation."""
        x = np.asarray(x, dtype=float)
        if x.shape != (self.p,):
            raise ModelError(f"parameters have shape {x.shape}, expected ({self.p},)")
        v = np.concatenate([x / self.scale, [-1.0]])
        r = self.R @ v
        return np.einsum("jk,jk->j", r, r)


def chunk_statistics(Y, tau, scale) -> SquareRootStatistics:
    """Statistics of one chunk: per joint the R factor of ``[Y_j S | tau_j]``.

    Parameters
    ----------
    Y : regressor (N, n, p); tau : torques (N, n) [N m]; scale : column scales s (p,).

    Raises ModelError on inconsistent shapes.
    """
    Y = np.asarray(Y, dtype=float)
    tau = np.asarray(tau, dtype=float)
    if Y.ndim != 3 or tau.shape != Y.shape[:2] or np.shape(scale) != (Y.shape[2],):
        raise ModelError(f"chunk_statistics needs Y (N, n, p), tau (N, n) and scale (p,), got {Y.shape}, "
                         f"{tau.shape}, {np.shape(scale)}")
    N, n, p = Y.shape
    # per joint, X_j = [Y_j S | tau_j] stored Fortran-ordered (rows contiguous per column), factored in
    # place by LAPACK dgeqrf (about twice as fast as numpy's stacked qr, which copies)
    XT = np.empty((n, p + 1, N))
    np.multiply(Y.transpose(1, 2, 0), np.asarray(scale, dtype=float)[None, :, None], out=XT[:, :p, :])
    XT[:, p, :] = tau.T
    R = np.zeros((n, p + 1, p + 1))
    k = min(N, p + 1)
    for j in range(n):
        qr, _, _, info = scipy.linalg.lapack.dgeqrf(XT[j].T, overwrite_a=True)
        if info != 0:  # pragma: no cover - LAPACK argument error
            raise ModelError(f"QR of a chunk failed (LAPACK dgeqrf info {info})")
        R[j, :k] = np.triu(qr[:k])
    return SquareRootStatistics(R, np.asarray(scale, dtype=float), int(N))


@dataclass
class StateMoments:
    """Moments of joint positions: N (count), mean (n,), scatter (sum of (q - mean)(q - mean)^T, (n, n)),
    lower and upper (n,) the minimum and maximum [rad]."""

    N: int
    mean: np.ndarray
    scatter: np.ndarray
    lower: np.ndarray
    upper: np.ndarray

    @classmethod
    def of(cls, q) -> "StateMoments":
        """Moments of q (N, n) [rad]."""
        q = np.asarray(q, dtype=float)
        mean = q.mean(axis=0)
        d = q - mean
        return cls(int(q.shape[0]), mean, d.T @ d, q.min(axis=0), q.max(axis=0))

    def merge(self, other: "StateMoments") -> "StateMoments":
        """Moments of both sets (Chan et al.'s pairwise update; associative)."""
        N = self.N + other.N
        delta = other.mean - self.mean
        mean = self.mean + delta * (other.N / N)
        scatter = self.scatter + other.scatter + np.outer(delta, delta) * (self.N * other.N / N)
        return StateMoments(N, mean, scatter, np.minimum(self.lower, other.lower), np.maximum(self.upper, other.upper))

    __add__ = merge

    @property
    def cov(self) -> np.ndarray:
        """Sample covariance (n, n) (ddof 1, as numpy.cov)."""
        return self.scatter / max(self.N - 1, 1)


def merge_all(items):
    """Merge a non-empty sequence of mergeable statistics by a balanced tree (any tree gives the same
    statistics up to round-off; the balanced one keeps the round-off growth logarithmic).

    Parameters
    ----------
    items : SquareRootStatistics or StateMoments (anything with ``merge``), in order.

    Raises ModelError for an empty sequence.
    """
    items = list(items)
    if not items:
        raise ModelError("no statistics to merge: every input was empty")
    while len(items) > 1:
        items = [items[i].merge(items[i + 1]) if i + 1 < len(items) else items[i] for i in range(0, len(items), 2)]
    return items[0]
