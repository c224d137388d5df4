"""Robots and their ground-truth dynamics (Pinocchio).  The names below are imported on first use
(:mod:`mfid._lazy`)."""

from mfid._lazy import lazy_attributes

__all__ = ["Robot", "load_robot", "robot_names", "RobotSpec", "CATALOG", "PLANAR2", "planar2_urdf", "COULOMB_WIDTH", "Transmission",
           "load_transmission"]

__getattr__, __dir__ = lazy_attributes(__name__, {
    "catalog": ("CATALOG", "PLANAR2", "RobotSpec", "planar2_urdf"),
    "robot": ("COULOMB_WIDTH", "Robot", "load_robot", "robot_names"),
    "transmission": ("Transmission", "load_transmission"),
})
