"""mfid: identification of rigid robot arm dynamics, with Pinocchio as ground truth.

The public names below are imported lazily (PEP 562), so that `import mfid` and light CLI commands
such as `mfid inspect` do not pay for Pinocchio and cvxpy.
"""

from importlib import import_module

from mfid._version import __version__
from mfid.errors import (
    ControlError,
    DatasetError,
    ExcitationError,
    MfidError,
    ModelError,
    RobotError,
    SolverError,
)

_LAZY = {
    "load_robot": "mfid.robots",
    "robot_names": "mfid.robots",
    "Dataset": "mfid.io",
    "read_dataset": "mfid.io",
    "identify": "mfid.identification",
    "load_model": "mfid.models",
    "validate": "mfid.evaluation",
}

__all__ = [
    "__version__",
    *_LAZY,
    "MfidError",
    "DatasetError",
    "RobotError",
    "ModelError",
    "ExcitationError",
    "SolverError",
    "ControlError",
]


def __getattr__(name):
    if name in _LAZY:
        value = getattr(import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'mfid' has no attribute {name!r}")


def __dir__():
    return sorted(__all__)
