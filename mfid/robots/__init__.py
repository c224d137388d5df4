"""Robots and their ground-truth dynamics (Pinocchio)."""

from mfid.robots.catalog import CATALOG, PLANAR2, RobotSpec, planar2_urdf
from mfid.robots.robot import COULOMB_WIDTH, Robot, load_robot, robot_names
from mfid.robots.transmission import Transmission, load_transmission

__all__ = ["Robot", "load_robot", "robot_names", "RobotSpec", "CATALOG", "PLANAR2", "planar2_urdf", "COULOMB_WIDTH", "Transmission",
           "load_transmission"]
