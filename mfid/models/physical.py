"""Physical models: known kinematics (a robot / URDF) with identified inertial and friction parameters.

    tau = M(q; pi) qdd + C(q, qd; pi) qd + G(q; pi) + f_v qd + f_c tanh(qd / w) + b + armature qdd

pi holds 10 standard parameters per link in Pinocchio order [m, mc_x, mc_y, mc_z, Ixx, Ixy, Iyy, Ixz,
Iyz, Izz] (inertia about the joint frame).  M, C and G come from Pinocchio on a copy of the robot's
model whose inertias are replaced by pi.  For OLS and WLS fits only the base parameters are identified;
pi is then the standard vector closest to the URDF values that reproduces them exactly (same M, C, G
and torques), not necessarily a physical body (use the "physical" method for that).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from mfid.errors import ModelError
from mfid.models.base import Model, ValidityRegion
from mfid.robots import load_robot

__all__ = ["PhysicalModel", "FRICTION_BLOCKS"]

FRICTION_BLOCKS = ("fv", "fc", "offset", "armature")


def _check_names(names: list[str], robot) -> None:
    """10 inertial names per link, then friction names ``<block>[j]`` (j from 1 to n)."""
    links = robot.model.njoints - 1
    if len(names) < 10 * links:
        raise ModelError(f"physical model: {len(names)} parameters for robot {robot.name} with {links} links; "
                         f"expected 10 per link ({10 * links}) plus friction")
    for name in names[10 * links:]:
        block, _, rest = str(name).partition("[")
        j = rest[:-1] if rest.endswith("]") else ""
        if block not in FRICTION_BLOCKS or not j.isdigit() or not 1 <= int(j) <= robot.n:
            raise ModelError(f"physical model: parameter name {name!r} is not a friction parameter "
                             f"<{'|'.join(FRICTION_BLOCKS)}>[j] with 1 <= j <= {robot.n}")


class PhysicalModel(Model):
    """A physical model of `robot` with standard parameters pi (p,) named by `parameter_names`.

    robot_spec: {"name": ..., "lock": [...] | None, "end_effector": ...} to rebuild the robot.
    base: dict with "K" (r, p), "names", "base_parameters", "covariance" (r, r), or None.

    Parameters
    ----------
    robot : the :class:`mfid.robots.Robot` whose kinematics the model keeps (n joints, n_links links).
    parameters : (p,) standard parameters: 10 per link [kg, kg m, kg m^2] in Pinocchio order, then friction
        (fv [N m s/rad], fc [N m], offset [N m], armature [kg m^2]).
    parameter_names : p names: the inertial ones, then ``<block>[j]`` for the friction blocks
        (``fv``, ``fc``, ``offset``, ``armature``; j from 1 to n).
    robot_spec, base : keyword-only, as above (robot_spec default: the robot's name or URDF path).
    consistent : keyword-only; True when every link is a physical body (the fit enforced it).
    coulomb_width : keyword-only; w [rad/s] of ``fc tanh(qd / w)`` (default: the robot's).
    validity, info : keyword-only; as in :class:`mfid.models.base.Model`.

    Raises ModelError when ``parameters`` and ``parameter_names`` differ in length or a name is not an
    inertial or friction parameter of ``robot``.
    """

    kind = "physical"

    def __init__(self, robot, parameters, parameter_names, *, robot_spec=None, base=None, consistent=False,
                 coulomb_width=None, validity=None, info=None):
        super().__init__(robot.n, robot.joint_names, validity, info)
        self.robot = robot
        self.parameters = np.asarray(parameters, dtype=float)
        self.parameter_names = list(parameter_names)
        if self.parameters.shape != (len(self.parameter_names),):
            raise ModelError(f"{self.parameters.size} parameters but {len(self.parameter_names)} names")
        _check_names(self.parameter_names, robot)
        self.robot_spec = robot_spec or {"name": robot.name if robot.source is None else robot.source}
        self.base = base
        self.consistent = bool(consistent)
        self.coulomb_width = float(coulomb_width if coulomb_width is not None else robot.coulomb_width)
        self.n_links = robot.model.njoints - 1
        self._model = pin.Model(robot.model)
        for j in range(1, self._model.njoints):
            self._model.inertias[j] = pin.Inertia.FromDynamicParameters(self.parameters[10 * (j - 1):10 * j])
        self._model.armature = np.zeros(self.n)
        self._data = self._model.createData()
        self._friction = {b: np.zeros(self.n) for b in FRICTION_BLOCKS}
        for i, name in enumerate(self.parameter_names[10 * self.n_links:]):
            block, j = name.split("[")
            self._friction[block][int(j.rstrip("]")) - 1] = self.parameters[10 * self.n_links + i]
        self._model.armature = self._friction["armature"].copy()

    # --- structure ---------------------------------------------------------------------------
    @property
    def link_parameters(self) -> np.ndarray:
        """(n_links, 10) standard inertial parameters."""
        return self.parameters[: 10 * self.n_links].reshape(self.n_links, 10)

    @property
    def friction(self) -> dict[str, np.ndarray]:
        """Friction blocks: fv [N m s/rad], fc [N m], offset [N m], armature [kg m^2], each (n,)."""
        return {k: v.copy() for k, v in self._friction.items()}

    def pinocchio_model(self) -> pin.Model:
        """A copy of the identified Pinocchio model (inertias and armature; no friction)."""
        return pin.Model(self._model)

    # --- evaluation --------------------------------------------------------------------------
    def _map(self, fn, *arrays):
        cfg = self.robot.configuration
        return np.stack([fn(cfg(row[0]), *row[1:]) for row in zip(*arrays)])

    def _mass(self, q):
        m, d = self._model, self._data

        def f(c):
            M = pin.crba(m, d, c)
            return np.triu(M) + np.triu(M, 1).T

        return self._map(f, q)

    def _coriolis(self, q, qd):
        m, d = self._model, self._data
        return self._map(lambda c, v: pin.computeCoriolisMatrix(m, d, c, v).copy(), q, qd)

    def _gravity(self, q):
        m, d = self._model, self._data
        return self._map(lambda c: pin.computeGeneralizedGravity(m, d, c).copy(), q)

    def _rest(self, q, qd):
        f = self._friction
        return f["fv"] * qd + f["fc"] * np.tanh(qd / self.coulomb_width) + f["offset"]

    def _torque(self, q, qd, qdd):
        m, d = self._model, self._data
        tau = self._map(lambda c, v, a: pin.rnea(m, d, c, v, a).copy(), q, qd, qdd)
        return tau + self._rest(q, qd)

    # --- checks ------------------------------------------------------------------------------
    def pseudo_inertia_eigenvalues(self) -> np.ndarray:
        """(n_links, 4) eigenvalues of every link's pseudo-inertia (all >= 0: physically consistent)."""
        return np.array([np.linalg.eigvalsh(pin.PseudoInertia.FromDynamicParameters(p).toMatrix())
                         for p in self.link_parameters])

    # --- files -------------------------------------------------------------------------------
    def to_dict(self) -> dict:
        d = self._header()
        d.update({
            "robot": self.robot_spec,
            "parameter_names": self.parameter_names,
            "parameters": {"links": self.link_parameters.tolist(),
                           **{k: v.tolist() for k, v in self._friction.items()}},
            "standard_parameters": self.parameters.tolist(),
            "coulomb_width": self.coulomb_width,
            "physically_consistent": self.consistent,
            "base": self.base,
        })
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "PhysicalModel":
        try:
            spec = d["robot"]
            robot = load_robot(spec["name"], lock=spec.get("lock"), end_effector=spec.get("end_effector"))
            if robot.n != d["n"]:
                raise ModelError(f"model key n = {d['n']} but robot {spec['name']!r} has n = {robot.n} joints")
            validity = None if d.get("validity") is None else ValidityRegion.from_dict(d["validity"])
            return cls(robot, d["standard_parameters"], d["parameter_names"], robot_spec=spec, base=d.get("base"),
                       consistent=d.get("physically_consistent", False), coulomb_width=d.get("coulomb_width"),
                       validity=validity, info=d.get("training"))
        except (KeyError, TypeError) as exc:
            raise ModelError(f"malformed physical model: missing or bad field {exc}") from exc
