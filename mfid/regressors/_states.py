"""Input checks shared by the regressors: state arrays of shape (n,) or (N, n), finite."""

from __future__ import annotations

import numpy as np

from mfid.errors import DatasetError, ModelError

__all__ = ["check_states", "check_weights"]


def check_states(n: int, **arrays) -> tuple[list[np.ndarray], bool]:
    """2-D float copies of the named (n,) or (N, n) arrays (same shape, finite) and whether the input
    was a single state.  Raises ModelError on shapes, DatasetError on NaN/inf (naming sample and joint)."""
    out, shape0, name0 = [], None, None
    for name, x in arrays.items():
        x = np.asarray(x, dtype=float)
        if x.ndim not in (1, 2):
            raise ModelError(f"{name} must have shape (n,) or (N, n) with n = {n} joints, got shape {x.shape}")
        if x.shape[-1] != n:
            what = "entries" if x.ndim == 1 else "columns"
            raise ModelError(f"{name} has {x.shape[-1]} {what} but the regressor has n = {n} joints")
        if shape0 is None:
            shape0, name0 = x.shape, name
        elif x.shape != shape0:
            raise ModelError(f"{name} has shape {x.shape} but {name0} has shape {shape0}: "
                             f"{', '.join(arrays)} must have the same shape")
        if not np.isfinite(x).all():
            bad = np.argwhere(~np.isfinite(np.atleast_2d(x)))[0]
            raise DatasetError(f"{name} contains NaN or inf (sample {bad[0]}, joint {bad[1] + 1}); "
                               "drop or repair those samples first")
        out.append(np.atleast_2d(x))
    return out, len(shape0) == 1


def check_weights(weights, N: int, n: int):
    """None, or least-squares weights as an (N, n) array from per-joint (n,) or per-sample (N, n) input;
    finite and non-negative (ModelError otherwise)."""
    if weights is None:
        return None
    W = np.asarray(weights, dtype=float)
    if W.shape == (n,):
        W = np.broadcast_to(W, (N, n))
    elif W.shape != (N, n):
        raise ModelError(f"weights have shape {W.shape}: expected per joint ({n},) or per sample and joint ({N}, {n})")
    if not np.isfinite(W).all() or (W < 0).any():
        raise ModelError("weights must be finite and non-negative")
    return W
