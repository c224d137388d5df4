"""Identified models: the common part (validity region, JSON files, input checks).

A model evaluates M(q), C(q, qd), G(q) and the inverse dynamics
    tau = M(q) qdd + C(q, qd) qd + D qd + K q + G(q) + friction(qd)
for one state (n,) or a batch (N, n).  It records its validity region (range, mean and
covariance of the training states) and warns (`ExtrapolationWarning`) when evaluated far outside
it: kinematics-free bases such as the paper's linear one are local models.
"""

from __future__ import annotations

import json
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.stats import chi2

from mfid._version import __version__
from mfid.errors import ModelError
from mfid.io.files import json_text, staged_write
from mfid.models.schema import SCHEMA_VERSION, check_model_dict, is_model_dict

__all__ = ["SCHEMA_VERSION", "MODEL_SUFFIX", "ValidityRegion", "ExtrapolationWarning", "Model", "write_json_atomic",
           "check_model_target"]

#: suffix of model files
MODEL_SUFFIX = ".json"
#: padding of the training range, as a fraction of the range per joint
RANGE_PADDING = 0.1
#: chi-square tail probability beyond which a state counts as far from the training states
MAHALANOBIS_TAIL = 1e-4


class ExtrapolationWarning(UserWarning):
    """A model is evaluated at states far outside the states it was trained on."""


@dataclass(frozen=True)
class ValidityRegion:
    """Training-state statistics: q_min, q_max, mean (n,) [rad], cov (n, n) [rad^2], samples N."""

    q_min: np.ndarray
    q_max: np.ndarray
    mean: np.ndarray
    cov: np.ndarray
    samples: int

    @classmethod
    def from_states(cls, q) -> "ValidityRegion":
        q = np.atleast_2d(np.asarray(q, dtype=float))
        cov = np.cov(q.T).reshape(q.shape[1], q.shape[1]) if q.shape[0] > 1 else np.zeros((q.shape[1],) * 2)
        return cls(q.min(axis=0), q.max(axis=0), q.mean(axis=0), cov, int(q.shape[0]))

    def outside(self, q) -> np.ndarray:
        """Boolean (N,): states outside the padded training box or beyond the Mahalanobis bound."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        pad = RANGE_PADDING * np.maximum(self.q_max - self.q_min, 1e-3)
        box = np.any((q < self.q_min - pad) | (q > self.q_max + pad), axis=1)
        n = q.shape[1]
        cov = self.cov + np.eye(n) * (1e-6 + 1e-3 * np.trace(self.cov) / n)
        dq = q - self.mean
        d2 = np.einsum("ni,ij,nj->n", dq, np.linalg.inv(cov), dq)
        return box | (d2 > chi2.isf(MAHALANOBIS_TAIL, n))

    def check(self, q, what: str) -> None:
        """Warn (ExtrapolationWarning) if any state of q lies outside the region."""
        out = self.outside(q)
        if np.any(out):
            qa = np.atleast_2d(q)
            beyond = np.maximum(self.q_min - qa, qa - self.q_max).max(axis=0)
            j = int(np.argmax(beyond))
            warnings.warn(
                f"{what}: {100 * out.mean():.1f} % of the states lie outside the training region "
                f"(joint {j + 1} up to {max(beyond[j], 0):.3g} rad beyond its training range "
                f"[{self.q_min[j]:.3g}, {self.q_max[j]:.3g}]); the model is extrapolating",
                ExtrapolationWarning,
                stacklevel=3,
            )

    def to_dict(self) -> dict:
        return {"q_min": self.q_min.tolist(), "q_max": self.q_max.tolist(), "mean": self.mean.tolist(),
                "cov": self.cov.tolist(), "samples": self.samples}

    @classmethod
    def from_dict(cls, d: dict) -> "ValidityRegion":
        return cls(*(np.asarray(d[k], float) for k in ("q_min", "q_max", "mean", "cov")), int(d["samples"]))


def write_json_atomic(obj: dict, path) -> Path:
    """Write obj as standard JSON to path atomically (:func:`mfid.io.files.staged_write`: a unique
    temporary file in the same folder, mode from the umask, then a rename; non-finite floats become
    null).  Raises ModelError naming the file when the folder is missing or not writable, the
    path is a folder, or the disk is full."""
    path = Path(path)
    if not path.parent.is_dir():
        raise ModelError(f"cannot write {path}: folder {path.parent} does not exist")
    if path.is_dir():
        raise ModelError(f"cannot write {path}: it is a folder; expected a file name")
    text = json_text(obj, indent=1)
    try:
        with staged_write(path) as (tmp,):
            tmp.write_text(text, encoding="utf-8")
    except OSError as exc:
        raise ModelError(f"cannot write {path}: {exc.strerror or exc}") from None
    return path


def check_model_target(path) -> Path:
    """``path`` if a model may be written there: a ``.json`` name that is new or an mfid model file.

    Raises ModelError for another suffix, a folder, or an existing file that is not an mfid
    model (a dataset, a URDF, any file that is not JSON with a known model ``kind``): a model
    never overwrites its own training data or anything else.
    """
    path = Path(path)
    if path.suffix.lower() != MODEL_SUFFIX:
        raise ModelError(f"cannot write a model to {path}: a model file name must end in {MODEL_SUFFIX}")
    if path.is_dir():
        raise ModelError(f"cannot write a model to {path}: it is a folder; expected a file name")
    if path.exists() or path.is_symlink():
        try:
            with open(path, "rb") as f:
                head = f.read(1).lstrip()
                existing = json.loads(head + f.read()) if head == b"{" else None
        except (OSError, UnicodeDecodeError, json.JSONDecodeError):
            existing = None
        if not is_model_dict(existing):
            raise ModelError(f"refusing to overwrite {path}: it is not an mfid model file (not JSON with a "
                             f"model kind); choose another name or remove that file yourself")
    return path


class Model:
    """Base of identified models.  Subclasses implement `_mass`, `_coriolis`, `_gravity`,
    `_rest(q, qd)` (damping, stiffness, friction torques) and `to_dict`, each on batches (N, n).

    Parameters
    ----------
    n : number of joints; every state argument is (n,) or (N, n).
    joint_names : n names (default ``joint1..jointn``).
    validity : the training states' :class:`ValidityRegion` (evaluations outside it warn with
        ExtrapolationWarning), or None for no check.
    info : JSON-able dict of training provenance and metrics (copied), or None for ``{}``.
    """

    kind = ""

    def __init__(self, n: int, joint_names=None, validity: ValidityRegion | None = None, info=None):
        self.n = int(n)
        self.joint_names = list(joint_names) if joint_names else [f"joint{j + 1}" for j in range(self.n)]
        self.validity = validity
        self.info = dict(info or {})

    # --- checks ----------------------------------------------------------------------
    def _states(self, what, *arrays):
        out, single = [], None
        for a in arrays:
            a = np.asarray(a, dtype=float)
            if a.ndim not in (1, 2) or a.shape[-1] != self.n:
                raise ModelError(f"{what}: expected arrays of shape (n,) or (N, n) with n = {self.n}, got {a.shape}")
            single = a.ndim == 1 if single is None else single
            out.append(np.atleast_2d(a))
        if len({a.shape for a in out}) > 1:
            raise ModelError(f"{what}: inputs have different shapes {[a.shape for a in out]}")
        if self.validity is not None:
            self.validity.check(out[0], f"{self.kind} model {what}")
        return out, single

    @staticmethod
    def _squeeze(x, single):
        return x[0] if single else x

    # --- public evaluation -----------------------------------------------------------
    def mass_matrix(self, q) -> np.ndarray:
        """M(q): (n, n) or (N, n, n) [kg m^2]."""
        (q,), s = self._states("mass_matrix", q)
        return self._squeeze(self._mass(q), s)

    def coriolis_matrix(self, q, qd) -> np.ndarray:
        """C(q, qd): (n, n) or (N, n, n) [N m s]."""
        (q, qd), s = self._states("coriolis_matrix", q, qd)
        return self._squeeze(self._coriolis(q, qd), s)

    def gravity(self, q) -> np.ndarray:
        """G(q): (n,) or (N, n) [N m]."""
        (q,), s = self._states("gravity", q)
        return self._squeeze(self._gravity(q), s)

    def inverse_dynamics(self, q, qd, qdd) -> np.ndarray:
        """tau = M qdd + C qd + G + D qd + K q + friction: (n,) or (N, n) [N m]."""
        (q, qd, qdd), s = self._states("inverse_dynamics", q, qd, qdd)
        tau = self._torque(q, qd, qdd)
        return self._squeeze(tau, s)

    def _torque(self, q, qd, qdd):
        return (np.einsum("nij,nj->ni", self._mass(q), qdd) + np.einsum("nij,nj->ni", self._coriolis(q, qd), qd)
                + self._gravity(q) + self._rest(q, qd))

    # --- files -----------------------------------------------------------------------
    def _header(self) -> dict:
        return {"schema_version": SCHEMA_VERSION, "kind": self.kind, "n": self.n, "joint_names": self.joint_names,
                "mfid_version": __version__,
                "validity": None if self.validity is None else self.validity.to_dict(), "training": self.info}

    def save(self, path) -> Path:
        """Write the model as JSON (atomic, mode from the umask); returns the path.

        Raises ModelError when ``path`` does not end in ``.json``, is a folder or an existing file
        that is not an mfid model (:func:`check_model_target`), when the model does not pass the
        file schema it will be read with (:func:`mfid.models.schema.check_model_dict`), or when
        the file cannot be written.
        """
        path = check_model_target(path)
        d = self.to_dict()
        check_model_dict(json.loads(json_text(d)), allow_large=True)
        return write_json_atomic(d, path)
