"""The whole-run end-effector positions and Jacobians (ground-truth post-processing of the simulations) equal
Pinocchio's per-sample ones, for every catalogue robot and for prismatic and unaligned joints."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from mfid.errors import RobotError
from mfid.robots import CATALOG, Robot, load_robot
from mfid.simulation.kinematics import end_effector_jacobians

TOL = 1e-12  # [m], [m/rad]: round-off of a 7-link chain

_URDF = """<robot name="mixed">
  <link name="base"/><link name="a"><inertial><mass value="1"/><inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="b"><inertial><mass value="1"/><inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="c"><inertial><mass value="1"/><inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="a"/><origin xyz="0 0 0.3" rpy="0.1 0.2 0.3"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="10" velocity="2"/></joint>
  <joint name="j2" type="prismatic"><parent link="a"/><child link="b"/><origin xyz="0.2 0 0" rpy="0 0.4 0"/>
    <axis xyz="1 0 0"/><limit lower="-1" upper="1" effort="10" velocity="2"/></joint>
  <joint name="j3" type="revolute"><parent link="b"/><child link="c"/><origin xyz="0 0.1 0.2" rpy="0.5 0 0"/>
    <axis xyz="0.6 0 0.8"/><limit lower="-3" upper="3" effort="10" velocity="2"/></joint>
</robot>"""


@pytest.mark.parametrize("name", list(CATALOG))
def test_catalogue_robots_match_pinocchio(name):
    rob = load_robot(name)
    q = np.random.default_rng(7).uniform(-3.0, 3.0, (50, rob.n))
    x, J = end_effector_jacobians(rob, q)
    assert x.shape == (50, rob.m) and J.shape == (50, rob.m, rob.n)
    assert np.max(np.abs(x - rob.end_effector(q))) < TOL
    assert np.max(np.abs(J - rob.jacobian(q))) < TOL


def test_prismatic_and_unaligned_joints_match_pinocchio():
    rob = Robot(pin.buildModelFromXML(_URDF), name="mixed", end_effector="c", ee_offset=(0.1, -0.2, 0.05))
    q = np.random.default_rng(8).uniform(-1.0, 1.0, (40, 3))
    x, J = end_effector_jacobians(rob, q)
    assert np.max(np.abs(x - rob.end_effector(q))) < TOL
    assert np.max(np.abs(J - rob.jacobian(q))) < TOL
    h = 1e-6  # and J is the derivative of x (central differences)
    fd = np.stack([(end_effector_jacobians(rob, q + h * e)[0] - end_effector_jacobians(rob, q - h * e)[0]) / (2 * h)
                   for e in np.eye(3)], axis=-1)
    assert np.max(np.abs(fd - J)) < 1e-8


def test_one_state_and_bad_shapes():
    rob = load_robot("planar2")
    x, J = end_effector_jacobians(rob, np.array([0.3, -0.2]))
    assert x.shape == (1, 2) and np.allclose(J[0], rob.jacobian([0.3, -0.2]), atol=TOL)
    with pytest.raises(RobotError, match="expected an array of shape"):
        end_effector_jacobians(rob, np.zeros((4, 3)))
