"""mfid: identification of rigid robot arm dynamics, with Pinocchio as ground truth.

The public names below are imported lazily (PEP 562), so that `import mfid` and light CLI commands
such as `mfid inspect` do not pay for Pinocchio and cvxpy.
"""

from importlib import import_module

from mfid import errors as _errors
from mfid._version import __version__

_LAZY = {
    "load_robot": "mfid.robots",
    "robot_names": "mfid.robots",
    "Dataset": "mfid.io",
    "read_dataset": "mfid.io",
    "import_log": "mfid.io",
    "identify": "mfid.identification",
    "load_model": "mfid.models",
    "validate": "mfid.evaluation",
}

#: the exception family (mfid.errors), importable from mfid
globals().update({name: getattr(_errors, name) for name in _errors.__all__})

__all__ = ["__version__", *_LAZY, *_errors.__all__]


def __getattr__(name):
    if name in _LAZY:
        value = getattr(import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'mfid' has no attribute {name!r}")


def __dir__():
    return sorted(__all__)
