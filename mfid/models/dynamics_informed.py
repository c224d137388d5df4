"""Kinematics-free ("dynamics-informed") models: a regressor description plus its parameters theta.

    tau = Y(q, qd, qdd) theta = M(q) qdd + C(q, qd) qd + D qd + K q + G(q) + F_c tanh(qd / w) + b

with M symmetric on a basis phi(q) and C from M by Christoffel symbols (variant "christoffel"),
or M and C free, constrained at sample states (variant "free-c").
"""

from __future__ import annotations

import numpy as np

from mfid.errors import ModelError
from mfid.models.base import Model, ValidityRegion
from mfid.regressors import DynamicsInformedRegressor
from mfid.regressors.free_coriolis import FreeCoriolisRegressor

__all__ = ["DynamicsInformedModel"]

_REGRESSORS = {cls.kind: cls for cls in (DynamicsInformedRegressor, FreeCoriolisRegressor)}


class DynamicsInformedModel(Model):
    """A fitted kinematics-free model.

    regressor: DynamicsInformedRegressor or FreeCoriolisRegressor; theta (p,); covariance (p, p) or None;
    joint_names, validity (ValidityRegion), info (training provenance and metrics, JSON-able).
    """

    kind = "dynamics-informed"

    def __init__(self, regressor, theta, *, covariance=None, joint_names=None, validity=None, info=None):
        super().__init__(regressor.n, joint_names, validity, info)
        self.regressor = regressor
        self.theta = np.asarray(theta, dtype=float)
        if self.theta.shape != (regressor.p,):
            raise ModelError(f"theta has shape {self.theta.shape}, the regressor has p = {regressor.p}")
        self.covariance = None if covariance is None else np.asarray(covariance, dtype=float)

    @property
    def variant(self) -> str:
        return "free-c" if isinstance(self.regressor, FreeCoriolisRegressor) else "christoffel"

    @property
    def parameters(self) -> dict[str, np.ndarray]:
        """Parameter blocks by name (M, C, D, K, G, coulomb, offset: those present)."""
        return self.regressor.unpack(self.theta)

    def _mass(self, q):
        return self.regressor.mass_matrix(self.theta, q)

    def _coriolis(self, q, qd):
        return self.regressor.coriolis_matrix(self.theta, q, qd)

    def _gravity(self, q):
        return self.regressor.gravity(self.theta, q)

    def _rest(self, q, qd):
        reg, th = self.regressor, self.theta
        return qd @ reg.damping_matrix(th).T + q @ reg.stiffness_matrix(th).T + reg.friction(th, qd)

    def _torque(self, q, qd, qdd):
        return self.regressor.regressor(q, qd, qdd) @ self.theta

    def damping_matrix(self) -> np.ndarray:
        return self.regressor.damping_matrix(self.theta)

    def stiffness_matrix(self) -> np.ndarray:
        return self.regressor.stiffness_matrix(self.theta)

    def to_dict(self) -> dict:
        reg = self.regressor
        d = self._header()
        d.update({
            "variant": self.variant,
            "basis": {"spec": reg.basis.spec, "family": reg.basis.family, "degree": reg.basis.degree,
                      "names": reg.basis.names},
            "regressor": reg.to_dict(),
            "dropped_blocks": [{"block": b, "reason": r} for b, r in reg.dropped],
            "parameters": {name: self.theta[sl].tolist() for name, sl in reg.blocks.items()},
            "parameter_names": reg.parameter_names,
            "covariance": None if self.covariance is None else self.covariance.tolist(),
        })
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "DynamicsInformedModel":
        try:
            rd = dict(d["regressor"])
            kind = rd.pop("kind", DynamicsInformedRegressor.kind)
            if kind not in _REGRESSORS:
                raise ModelError(f"unknown regressor kind {kind!r}: expected one of {sorted(_REGRESSORS)}")
            reg_cls = _REGRESSORS[kind]
            reg = reg_cls(rd.pop("n"), rd.pop("basis"), **rd)
            theta = np.zeros(reg.p)
            params = d["parameters"]
            for name, sl in reg.blocks.items():
                if name not in params:
                    raise ModelError(f"model file lacks the parameter block {name!r}")
                block = np.asarray(params[name], dtype=float)
                if block.shape != (sl.stop - sl.start,):
                    raise ModelError(f"parameter block {name!r} has {block.size} values, expected {sl.stop - sl.start}")
                theta[sl] = block
            validity = None if d.get("validity") is None else ValidityRegion.from_dict(d["validity"])
            cov = d.get("covariance")
            return cls(reg, theta, covariance=None if cov is None else np.asarray(cov, float),
                       joint_names=d.get("joint_names"), validity=validity, info=d.get("training"))
        except (KeyError, TypeError) as exc:
            raise ModelError(f"malformed dynamics-informed model: missing or bad field {exc}") from exc
