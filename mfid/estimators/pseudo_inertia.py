"""Pseudo-inertia of a rigid body: the 4x4 matrix whose positive definiteness is physical consistency.

``pi = [m, h_x, h_y, h_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz]`` (kg, kg m, kg m^2; Pinocchio order,
``h = m c``, inertia about the joint frame) maps affinely to ``J = [[Sigma, h], [h^T, m]]`` with
``Sigma = 0.5 tr(I) 1 - I`` (Wensing, Kim, Slotine 2017); ``J >= 0`` is full physical consistency
(including the triangle inequalities of the principal moments).  The log-det (Bregman) divergence
``d(J, J0) = tr(J0^-1 J) - logdet J + logdet J0 - 4`` (Lee, Wensing, Park 2020) measures how far
a body is from a reference body, and ``tr(Q J) >= 0`` with
``Q = [[-S, S c], [c^T S, 1 - c^T S c]]`` keeps the body's mass distribution inside the ellipsoid
``{x: (x - c)^T S (x - c) <= 1}`` (so its centre of mass too).
"""

from __future__ import annotations

import math

import numpy as np

from mfid.errors import ModelError

__all__ = [
    "pseudo_inertia_map",
    "pseudo_inertia",
    "pseudo_inertia_eigenvalues",
    "parameters_from_pseudo_inertia",
    "logdet_divergence",
    "ellipsoid_matrix",
]


def pseudo_inertia_map() -> np.ndarray:
    """Constant T (4, 4, 10) with ``J(pi) = sum_k T[:, :, k] pi_k`` for one link.

    ``pi = [m, h_x, h_y, h_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz]`` (kg, kg m, kg m^2; Pinocchio
    order, inertia about the joint frame), ``J = [[Sigma, h], [h^T, m]]`` (kg, kg m, kg m^2) with
    ``Sigma = 0.5 tr(I) 1 - I``.
    """
    T = np.zeros((4, 4, 10))
    T[3, 3, 0] = 1.0
    for a, k in ((0, 1), (1, 2), (2, 3)):
        T[a, 3, k] = T[3, a, k] = 1.0
    # Sigma_aa = 0.5 (I_xx + I_yy + I_zz) - I_aa
    diag = {0: 4, 1: 6, 2: 9}
    for a in range(3):
        for b, k in diag.items():
            T[a, a, k] = 0.5 if a != b else -0.5
    for (a, b), k in (((0, 1), 5), ((0, 2), 7), ((1, 2), 8)):
        T[a, b, k] = T[b, a, k] = -1.0
    return T


_T = pseudo_inertia_map()


def pseudo_inertia(parameters) -> np.ndarray:
    """Pseudo-inertia J (4, 4) of one link's 10 parameters, or (L, 4, 4) of (L, 10) / (10 L,)."""
    pi = np.asarray(parameters, dtype=float)
    if pi.shape == (10,):
        return _T @ pi
    if pi.ndim == 1 and pi.size % 10 == 0:
        pi = pi.reshape(-1, 10)
    if pi.ndim != 2 or pi.shape[1] != 10:
        raise ModelError(f"expected 10 parameters per link, shape (10,), (L, 10) or (10 L,), got {pi.shape}")
    return np.einsum("abk,lk->lab", _T, pi)


def pseudo_inertia_eigenvalues(parameters, n_links: int | None = None) -> np.ndarray:
    """Eigenvalues (n_links, 4), ascending, of every link's pseudo-inertia.

    ``parameters`` (p,) standard vector whose first ``10 n_links`` entries are the link blocks
    (default: all of it, p a multiple of 10).  Physically consistent iff every eigenvalue >= 0.
    """
    pi = np.asarray(parameters, dtype=float).ravel()
    if n_links is None:
        if pi.size % 10:
            raise ModelError(f"{pi.size} parameters is not a multiple of 10: pass n_links")
        n_links = pi.size // 10
    if 10 * int(n_links) > pi.size:
        raise ModelError(f"n_links = {n_links} needs {10 * n_links} parameters, got {pi.size}")
    return np.linalg.eigvalsh(pseudo_inertia(pi[: 10 * int(n_links)]))



def parameters_from_pseudo_inertia(J) -> np.ndarray:
    """Inverse of :func:`pseudo_inertia`: the 10 link parameters of a symmetric J (4, 4)."""
    S = 0.5 * (J[:3, :3] + J[:3, :3].T)
    I = np.trace(S) * np.eye(3) - S  # Sigma = 0.5 tr(I) 1 - I  <=>  I = tr(Sigma) 1 - Sigma
    h = 0.5 * (J[:3, 3] + J[3, :3])
    return np.array([J[3, 3], h[0], h[1], h[2], I[0, 0], I[0, 1], I[1, 1], I[0, 2], I[1, 2], I[2, 2]])


def logdet_divergence(J, J0) -> np.ndarray:
    """Per-link log-det divergence (L,) ``tr(J0_i^-1 J_i) - logdet J_i + logdet J0_i - 4``.

    J, J0 : (L, 4, 4) or (4, 4) pseudo-inertias (J0 positive definite).  inf for a link whose J_i
    is not positive definite; 0 iff J_i = J0_i.  Raises ModelError when a J0_i is not positive
    definite.
    """
    J = np.asarray(J, dtype=float).reshape(-1, 4, 4)
    J0 = np.asarray(J0, dtype=float).reshape(-1, 4, 4)
    out = np.empty(J.shape[0])
    for i in range(J.shape[0]):
        s0, ld0 = np.linalg.slogdet(J0[i])
        if s0 <= 0 or not np.linalg.eigvalsh(J0[i])[0] > 0:
            raise ModelError(f"reference link {i + 1}: pseudo-inertia is not positive definite")
        sign, ld = np.linalg.slogdet(J[i])
        out[i] = math.inf if sign <= 0 else float(np.trace(np.linalg.solve(J0[i], J[i]))) - ld + ld0 - 4.0
    return out


def ellipsoid_matrix(center, semi_axes, rotation=None) -> np.ndarray:
    """Q (4, 4) with ``tr(Q J) >= 0`` iff the body's second moments fit the ellipsoid.

    Ellipsoid ``{x: (x - c)^T S (x - c) <= 1}``, ``S = R diag(1/a^2) R^T``: center c (3,) [m],
    semi_axes a (3,) > 0 [m], rotation R (3, 3) of its axes (default identity), all in the link
    (joint) frame.  ``Q = [[-S, S c], [c^T S, 1 - c^T S c]]``; ``tr(Q J) = int (1 - (x-c)^T S (x-c)) dm``,
    so a body inside the ellipsoid has ``tr(Q J) >= 0`` and its centre of mass is inside it.
    Raises ModelError for non-positive or non-finite axes.
    """
    c = np.asarray(center, dtype=float).ravel()
    a = np.asarray(semi_axes, dtype=float).ravel()
    if c.shape != (3,) or a.shape != (3,) or not np.isfinite(c).all() or not (np.isfinite(a).all() and (a > 0).all()):
        raise ModelError(f"ellipsoid needs a centre (3,) and 3 positive semi-axes [m], got {c.tolist()} and {a.tolist()}")
    R = np.eye(3) if rotation is None else np.asarray(rotation, dtype=float)
    S = (R / a**2) @ R.T
    Q = np.empty((4, 4))
    Q[:3, :3] = -S
    Q[:3, 3] = Q[3, :3] = S @ c
    Q[3, 3] = 1.0 - c @ S @ c
    return Q

