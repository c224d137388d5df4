"""One exception family for the toolkit.

Every error a user can cause is an :class:`MfidError`; each subclass is also the builtin
that fits it, so ``except ValueError`` keeps working.  Messages say what was expected,
what was found, and how to fix it.  The CLI maps :class:`MfidError` to exit status 2.
"""

from __future__ import annotations

__all__ = [
    "MfidError",
    "DatasetError",
    "RobotError",
    "ModelError",
    "ExcitationError",
    "SolverError",
    "ControlError",
]


class MfidError(Exception):
    """Base class of every error that bad input can cause."""


class DatasetError(MfidError, ValueError):
    """A dataset file or array is malformed (missing columns, NaN, bad time stamps, ...)."""


class RobotError(MfidError, ValueError):
    """A robot name, URDF path, frame or joint is unknown or unsupported."""


class ModelError(MfidError, ValueError):
    """A model file is malformed or a model is used with data of the wrong shape."""


class ExcitationError(MfidError, ValueError):
    """Data do not excite the parameters to be identified (rank deficient regressor)."""


class SolverError(MfidError, RuntimeError):
    """A numerical solver failed or returned an unusable status."""


class ControlError(MfidError, ValueError):
    """A controller, estimator or scenario setting is invalid (gains, shapes, names)."""
