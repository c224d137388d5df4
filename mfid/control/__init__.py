"""Controllers and reference trajectories (model-free: they see measurements only)."""

from mfid.control.excitation import FourierTrajectory, random_fourier_trajectory
from mfid.control.joint_pid import JointPID, gains_from_inertia

__all__ = ["FourierTrajectory", "random_fourier_trajectory", "JointPID", "gains_from_inertia"]
