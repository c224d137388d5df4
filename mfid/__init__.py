"""mfid: identification of rigid robot arm dynamics, with Pinocchio as ground truth."""

from mfid._version import __version__
from mfid.errors import (
    DatasetError,
    ExcitationError,
    MfidError,
    ModelError,
    RobotError,
    SolverError,
)

__all__ = [
    "__version__",
    "MfidError",
    "DatasetError",
    "RobotError",
    "ModelError",
    "ExcitationError",
    "SolverError",
]
