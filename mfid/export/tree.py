"""The body tree every physical export is written from: the robot's kinematics plus the identified inertials.

For moving joint i (0-based, Pinocchio order, so ``parent < i``), the placement ``(rotation, translation)``
maps the parent joint's frame to joint i's frame at q_i = 0 (Pinocchio's ``jointPlacements``):
``x_parent = rotation @ x_i + translation``.  A revolute joint then rotates its frame about ``axis`` by q_i
[rad], a prismatic joint translates it along ``axis`` by q_i [m]; ``axis`` (3,) is a unit vector in the
joint's own frame.  The body carried by joint i has the identified inertial parameters (Pinocchio order
``[m, m c_x, m c_y, m c_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz]``, inertia about the joint frame's origin),
mass [kg], centre of mass ``com`` (3,) [m] and ``inertia_com`` (3, 3) [kg m^2] about the centre of mass,
both in the joint's frame.  Links rigidly attached below a joint are merged into its body (as Pinocchio does).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from mfid.errors import ModelError
from mfid.models import PhysicalModel

__all__ = ["Body", "body_tree", "quaternion_wxyz"]


@dataclass(frozen=True)
class Body:
    """One moving joint and the body it carries (see the module docstring for frames and units).

    joint, link : names.  parent : index of the parent body, -1 for the robot's base.
    rotation (3, 3), translation (3,) [m] : the joint placement in the parent frame.
    kind : "revolute" or "prismatic".  axis : (3,) unit vector in the joint frame.
    continuous : revolute without position limits.  lower, upper : position limits [rad or m], +-inf
    when absent.  parameters : (10,) identified standard parameters.  mass [kg], com (3,) [m] and
    inertia_com (3, 3) [kg m^2] about the centre of mass, derived from them.
    """

    joint: str
    link: str
    parent: int  # index of the parent body, -1 for the robot's base
    rotation: np.ndarray  # (3, 3)
    translation: np.ndarray  # (3,) [m]
    kind: str  # "revolute" or "prismatic"
    axis: np.ndarray  # (3,) unit vector in the joint frame
    continuous: bool  # revolute without position limits
    lower: float  # position limits [rad or m], +-inf when absent
    upper: float
    parameters: np.ndarray  # (10,) identified standard parameters
    mass: float
    com: np.ndarray  # (3,) [m]
    inertia_com: np.ndarray  # (3, 3) [kg m^2]

    @property
    def inertia_origin(self) -> np.ndarray:
        """(3, 3) inertia about the joint frame's origin [kg m^2] (from the standard parameters)."""
        p = self.parameters
        return np.array([[p[4], p[5], p[7]], [p[5], p[6], p[8]], [p[7], p[8], p[9]]])


def quaternion_wxyz(R) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of the rotation matrix R (3, 3)."""
    x, y, z, w = pin.Quaternion(np.asarray(R, dtype=float)).coeffs()
    return np.array([w, x, y, z])


def _inertial(params: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """Mass, centre of mass and inertia about it from standard parameters; a massless body has its
    centre of mass at the origin (its first moment must then be zero too for a consistent body)."""
    mass = float(params[0])
    if mass == 0.0:
        p = params
        return 0.0, np.zeros(3), np.array([[p[4], p[5], p[7]], [p[5], p[6], p[8]], [p[7], p[8], p[9]]])
    inertia = pin.Inertia.FromDynamicParameters(params)
    return mass, np.array(inertia.lever), np.array(inertia.inertia)


def _link_name(model: pin.Model, j: int) -> str:
    for f in model.frames:
        if f.parentJoint == j and f.type == pin.FrameType.BODY:
            return f.name
    return model.names[j]


def body_tree(model: PhysicalModel) -> list[Body]:
    """The bodies of a physical model, in Pinocchio order (parents first).

    Raises ModelError for joints that are neither revolute nor prismatic about one axis.
    """
    pm = model.robot.model
    data = pm.createData()
    pin.forwardKinematics(pm, data, pin.neutral(pm))
    robot = model.robot
    bodies = []
    for j in range(1, pm.njoints):
        S = np.asarray(data.joints[j].S).reshape(6)  # Pinocchio motion: linear then angular
        linear, angular = S[:3], S[3:]
        if np.linalg.norm(angular) > 0.5 and np.linalg.norm(linear) < 1e-12:
            kind, axis = "revolute", angular
        elif np.linalg.norm(linear) > 0.5 and np.linalg.norm(angular) < 1e-12:
            kind, axis = "prismatic", linear
        else:
            raise ModelError(f"joint {pm.names[j]} ({pm.joints[j].shortname()}) is neither a revolute nor a "
                             "prismatic joint about one axis: it cannot be exported")
        placement = pm.jointPlacements[j]
        params = np.asarray(model.link_parameters[j - 1], dtype=float)
        mass, com, inertia_com = _inertial(params)
        v = j - 1
        bodies.append(Body(
            joint=pm.names[j], link=_link_name(pm, j), parent=int(pm.parents[j]) - 1,
            rotation=np.array(placement.rotation), translation=np.array(placement.translation),
            kind=kind, axis=axis / np.linalg.norm(axis),
            continuous=kind == "revolute" and not (np.isfinite(robot.lower[v]) and np.isfinite(robot.upper[v])),
            lower=float(robot.lower[v]), upper=float(robot.upper[v]), parameters=params,
            mass=mass, com=com, inertia_com=inertia_com))
    return bodies
