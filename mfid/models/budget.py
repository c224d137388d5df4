"""Parameter counts before anything is built, and a memory cap on the p x p matrices they imply.

A kinematics-free model of ``n`` joints on a basis of ``p_phi`` functions has (module
:mod:`mfid.regressors.dynamics_informed`)

    christoffel:  p = n(n+1)/2 p_phi (M) + n p_phi (G) + n(n+1)/2 (D) + n(n+1)/2 (K) + n (F_c) + n (b)
    free-c:       p = n^2 p_phi (M) + n^3 p_phi (C) + the same D, K, G, F_c, b blocks

(K is dropped when the basis holds every q_j, the offset b when it holds the constant), with

    linear: p_phi = n + 1;   poly:D: p_phi = C(n + D, D);   trig:D: p_phi = sum_{d <= min(D, n)} C(n, d) 2^d.

RLS keeps a p x p covariance P and batch fits p x p normal equations: ``p^2 x 8`` bytes each.
:func:`check_parameter_budget` refuses, before any allocation, a p whose matrix would exceed
:func:`memory_cap` (``MAX_MATRIX_BYTES`` or a quarter of the machine's memory, whichever is less),
unless told ``allow_large=True``.
"""

from __future__ import annotations

import math
import os
import re

from mfid.errors import ModelError

__all__ = ["MAX_JOINTS", "MAX_DEGREE", "MAX_MATRIX_BYTES", "basis_size", "parameter_count", "block_sizes",
           "memory_cap", "check_parameter_budget"]

#: most joints a model may have (arms have up to ~10; the bound keeps hostile files cheap)
MAX_JOINTS = 64
#: highest basis degree accepted
MAX_DEGREE = 12
#: default cap on the bytes of one p x p matrix (P or the normal equations)
MAX_MATRIX_BYTES = 2**30
_SPEC = re.compile(r"^\s*(linear|poly|trig)\s*(?::\s*(\d+))?\s*$", re.IGNORECASE)


def _joints(n) -> int:
    if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= MAX_JOINTS:
        raise ModelError(f"number of joints n = {n!r}; expected an integer from 1 to {MAX_JOINTS}")
    return n


def basis_size(spec: str, n: int) -> int:
    """p_phi of basis ``spec`` (``"linear"``, ``"poly:D"``, ``"trig:D"``) for n joints, without building it.

    Raises ModelError for an unknown spec, a degree outside 0..MAX_DEGREE or a bad n.
    """
    n = _joints(n)
    m = _SPEC.match(spec) if isinstance(spec, str) else None
    if m is None:
        raise ModelError(f"unknown basis {spec!r}: expected linear, poly:D or trig:D")
    family, degree = m[1].lower(), m[2]
    if family == "linear":
        if degree not in (None, "1"):
            raise ModelError(f"bad basis {spec!r}: 'linear' takes no degree")
        return n + 1
    if degree is None or int(degree) > MAX_DEGREE:
        raise ModelError(f"bad basis {spec!r}: expected a degree D from 0 to {MAX_DEGREE}, e.g. '{family}:2'")
    D = int(degree)
    if family == "poly":
        return math.comb(n + D, D)
    return sum(math.comb(n, d) * 2**d for d in range(min(D, n) + 1))


def block_sizes(n: int, basis: str, *, variant: str = "christoffel", damping: bool = True, stiffness: bool = True,
                coulomb: bool = False, offset: bool = False, drop_collinear: bool = True) -> dict[str, int]:
    """Sizes of the parameter blocks that a regressor with these settings keeps (module docstring).

    ``n``: joints (1..MAX_JOINTS); ``basis``: ``"linear"``, ``"poly:D"`` or ``"trig:D"``; keyword-only:
    ``variant`` ``"christoffel"`` (M, G blocks) or ``"free-c"`` (M, C, G), ``damping`` (D), ``stiffness``
    (K), ``coulomb`` (F_c), ``offset`` (b), and ``drop_collinear`` (leave out K and b when the basis already
    spans them). Returns block name -> parameter count; raises ModelError for a bad n, basis or variant."""
    if variant not in ("christoffel", "free-c"):
        raise ModelError(f"unknown model variant {variant!r}: expected 'christoffel' or 'free-c'")
    pb = basis_size(basis, n)
    family, degree = _SPEC.match(basis).groups()
    has_linear = family.lower() == "linear" or (family.lower() == "poly" and int(degree) >= 1)
    pairs = n * (n + 1) // 2
    sizes = {"M": pairs * pb} if variant == "christoffel" else {"M": n * n * pb, "C": n**3 * pb}
    if damping:
        sizes["D"] = pairs
    if stiffness and not (has_linear and drop_collinear):
        sizes["K"] = pairs
    sizes["G"] = n * pb
    if coulomb:
        sizes["coulomb"] = n
    if offset and not drop_collinear:  # every basis holds the constant 1
        sizes["offset"] = n
    return sizes


def parameter_count(n: int, basis: str = "linear", **settings) -> int:
    """Number of parameters p of a kinematics-free model (see :func:`block_sizes` for ``settings``).

    ``n``: joints; ``basis``: ``"linear"``, ``"poly:D"`` or ``"trig:D"``. Raises ModelError as block_sizes."""
    return sum(block_sizes(n, basis, **settings).values())


def memory_cap() -> int:
    """Bytes one p x p matrix may take: min(MAX_MATRIX_BYTES, a quarter of physical memory)."""
    try:
        total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (AttributeError, ValueError, OSError):  # pragma: no cover - non-POSIX
        return MAX_MATRIX_BYTES
    return int(min(MAX_MATRIX_BYTES, total // 4))


def check_parameter_budget(p: int, *, what: str = "model", allow_large: bool = False, cap: int | None = None) -> int:
    """Refuse a parameter count whose p x p matrix (``p^2 x 8`` bytes) exceeds the cap; returns the bytes.

    Call it before building a regressor or allocating P.  Raises ModelError naming p, the bytes
    needed, the cap and the ways out (fewer joints, a smaller basis, ``allow_large=True``).

    ``p``: the parameter count; keyword-only: ``what`` names the model in the message, ``allow_large``
    skips the refusal, ``cap`` [bytes] replaces :func:`memory_cap`.
    """
    need = 8 * int(p) ** 2
    cap = memory_cap() if cap is None else int(cap)
    if need > cap and not allow_large:
        raise ModelError(
            f"{what}: p = {p} parameters; its p x p matrix (covariance P or normal equations) needs "
            f"{need / 1e9:.3g} GB (p^2 x 8 bytes), above the cap of {cap / 1e9:.3g} GB; use fewer joints or a "
            f"smaller basis (e.g. linear), or lift the cap (allow_large=True, --allow-large)"
        )
    return need
