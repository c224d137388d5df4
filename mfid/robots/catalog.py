"""Where robots come from: the built-in `planar2`, example-robot-data arms by short name, URDF paths.

example-robot-data (>= 5) ships URDFs only; they are found in the installed distribution's
share folder (``cmeel.prefix/share/example-robot-data/robots``).
"""

from __future__ import annotations

import functools
import importlib.metadata
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mfid.errors import RobotError

__all__ = ["RobotSpec", "CATALOG", "example_robot_data_dir", "planar2_urdf", "PLANAR2"]


@dataclass(frozen=True)
class RobotSpec:
    """How to build one named arm.

    name: the short catalogue name (``load_robot(name)``); description: one line shown by ``mfid robots``.
    urdf: path relative to the example-robot-data robots folder (or None for built-ins).
    end_effector: frame name; ee_offset: (3,) point in that frame [m] used as the end effector.
    lock: joint names locked at `lock_at` (default 0 rad / 0 m).
    task_axes: indices of the world axes that make the task space (planar2: x, y).
    gravity: (3,) world gravity [m/s^2]; None keeps Pinocchio's (0, 0, -9.81).
    extra: free-form settings kept with the spec (empty by default; no built-in entry sets it).
    """

    name: str
    urdf: str | None
    end_effector: str
    description: str
    ee_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    lock: tuple[str, ...] = ()
    task_axes: tuple[int, ...] = (0, 1, 2)
    gravity: tuple[float, float, float] | None = None
    extra: dict = field(default_factory=dict)


# The paper's case study (Table I): two uniform 0.5 m, 1 kg links rotating about z in the
# vertical (x, y) plane, gravity along -y, joint damping 3 N m s/rad, torque limit 18 N m.
# The links are thin rods of radius 1 cm (so that every inertia is positive definite).
PLANAR2 = {
    "length": 0.5,  # m
    "mass": 1.0,  # kg
    "radius": 0.01,  # m
    "damping": 3.0,  # N m s / rad
    "effort": 18.0,  # N m
    "velocity": 10.0,  # rad / s
    "gravity": 9.81,  # m / s^2 along -y
}


def planar2_urdf(
    length: float = PLANAR2["length"],
    mass: float = PLANAR2["mass"],
    radius: float = PLANAR2["radius"],
    damping: float = PLANAR2["damping"],
    effort: float = PLANAR2["effort"],
    velocity: float = PLANAR2["velocity"],
) -> str:
    """URDF text of the paper's planar 2-link arm (links along x, joints about z).

    Each link is a uniform rod: ``length`` [m], ``mass`` [kg], ``radius`` [m] (so every inertia is positive
    definite); each joint has viscous ``damping`` [N m s/rad], torque limit ``effort`` [N m], speed limit
    ``velocity`` [rad/s] and position limits +-pi rad. Defaults: the paper's Table I (:data:`PLANAR2`)."""
    izz = mass * (3 * radius**2 + length**2) / 12.0  # about the CoM
    ixx = mass * radius**2 / 2.0
    link = (
        '<link name="{name}"><inertial><origin xyz="{c} 0 0" rpy="0 0 0"/>'
        '<mass value="{m}"/><inertia ixx="{ixx!r}" ixy="0" ixz="0" iyy="{izz!r}" iyz="0" izz="{izz!r}"/>'
        "</inertial></link>"
    )
    joint = (
        '<joint name="{name}" type="revolute"><parent link="{parent}"/><child link="{child}"/>'
        '<origin xyz="{x} 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>'
        '<limit lower="{lo!r}" upper="{hi!r}" effort="{eff}" velocity="{vel}"/>'
        '<dynamics damping="{d}" friction="0"/></joint>'
    )
    parts = ['<?xml version="1.0"?>', '<robot name="planar2">', '<link name="base"/>']
    for i, parent in ((1, "base"), (2, "link1")):
        parts.append(link.format(name=f"link{i}", c=length / 2, m=mass, ixx=ixx, izz=izz))
        parts.append(
            joint.format(
                name=f"joint{i}", parent=parent, child=f"link{i}", x=0.0 if i == 1 else length,
                lo=-np.pi, hi=np.pi, eff=effort, vel=velocity, d=damping,
            )
        )
    parts.append('<link name="tip"/>')
    parts.append(
        f'<joint name="tip_joint" type="fixed"><parent link="link2"/><child link="tip"/>'
        f'<origin xyz="{length} 0 0" rpy="0 0 0"/></joint>'
    )
    parts.append("</robot>")
    return "\n".join(parts)


CATALOG: dict[str, RobotSpec] = {
    spec.name: spec
    for spec in [
        RobotSpec("planar2", None, "tip", "paper's planar 2-link arm (Table I), vertical plane",
                  task_axes=(0, 1), gravity=(0.0, -PLANAR2["gravity"], 0.0)),
        RobotSpec("ur3", "ur_description/urdf/ur3_robot.urdf", "tool0", "Universal Robots UR3"),
        RobotSpec("ur5", "ur_description/urdf/ur5_robot.urdf", "tool0", "Universal Robots UR5"),
        RobotSpec("ur10", "ur_description/urdf/ur10_robot.urdf", "tool0", "Universal Robots UR10"),
        RobotSpec("panda", "panda_description/urdf/panda.urdf", "panda_hand_tcp",
                  "Franka Emika Panda, fingers locked",
                  lock=("panda_finger_joint1", "panda_finger_joint2")),
        RobotSpec("z1", "z1_description/urdf/z1.urdf", "gripperStator",
                  "Unitree Z1, gripper locked (URDF damping and friction)", lock=("jointGripper",)),
        RobotSpec("xarm7", "xarm_description/urdf/xarm7.urdf", "link_eef",
                  "UFactory xArm7 (URDF damping and friction)"),
        RobotSpec("so100", "so_arm_description/urdf/so100.urdf", "jaw",
                  "SO-100 arm (5 joints and the gripper jaw)"),
        RobotSpec("kinova", "kinova_description/robots/kinova.urdf", "j2s6s200_end_effector",
                  "Kinova Jaco2 j2s6s200 (three continuous joints)"),
        RobotSpec("double_pendulum", "double_pendulum_description/urdf/double_pendulum.urdf", "link2",
                  "double pendulum (URDF damping), end effector at the tip of link 2",
                  ee_offset=(0.0, 0.0, 0.2)),
        RobotSpec("finger_edu", "finger_edu_description/robots/finger_edu.urdf", "finger_tip_link",
                  "TriFinger finger (edu)"),
    ]
}


@functools.cache
def example_robot_data_dir() -> Path:
    """Folder holding example-robot-data's robot descriptions (raises RobotError if not installed); looked up
    once per process (a search of the installed packages' metadata)."""
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError as exc:  # pragma: no cover - install problem
        raise RobotError(
            "example-robot-data is not installed: pip install 'example-robot-data>=5'"
        ) from exc
    root = Path(dist.locate_file("cmeel.prefix/share/example-robot-data/robots"))
    if not root.is_dir():  # pragma: no cover - install problem
        raise RobotError(f"example-robot-data is installed but {root} is missing: reinstall it")
    return root
