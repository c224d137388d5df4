"""Identification: a Dataset in, a fitted model with diagnostics out.

``METHODS`` is the one list of identification methods (the CLI reads its choices and help from it):
name -> :class:`Method` (pipeline function, one-line description, whether it needs the robot's
kinematics).

- :mod:`mfid.identification.kinematics_free`: ``rls``, ``batch``, ``batch-free-c`` (the paper's
  dynamics-informed regressor; no robot model);
- :mod:`mfid.identification.physical`: ``ols``, ``wls``, ``physical`` (Pinocchio's regressor plus
  friction, with the robot's kinematics);
- :mod:`mfid.identification.closed_loop`: ``iv``, ``didim`` (errors-in-variables estimators for closed-loop
  logs with noisy positions: the log's experiment replayed on the model);
- :mod:`mfid.identification.payload`: ``payload`` (a payload's 10 inertial parameters on a frame of a known
  or identified robot);
- :mod:`mfid.identification.run_agreement`: the multi-run check (runs that do not fit one model);
- :mod:`mfid.identification.results`: the typed view of a model's ``info``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from mfid.errors import MfidError
from mfid.identification.kinematics_free import KINEMATICS_FREE_METHODS, identify_kinematics_free
from mfid.identification.payload import identify_payload, identify_payload_model
from mfid.identification.physical import PHYSICAL_METHODS, identify_physical
from mfid.identification.results import FitInfo
from mfid.io import Dataset

__all__ = ["identify", "Method", "METHODS", "method_names", "FitInfo", "identify_kinematics_free",
           "identify_physical", "identify_closed_loop", "identify_payload"]


@dataclass(frozen=True)
class Method:
    """One identification method of ``METHODS``.

    Parameters
    ----------
    name : the method's name (``mfid identify --method NAME``).
    pipeline : ``pipeline(ds, name, **options) -> Model``.
    description : one line for help texts.
    needs_robot : True when the method needs the robot's kinematics (``robot=``, ``--robot``).
    """

    name: str
    pipeline: Callable
    description: str
    needs_robot: bool


_DESCRIPTIONS = {
    "rls": "recursive least squares on the dynamics-informed regressor (the paper's method)",
    "batch": "constrained batch least squares: M(q) >= eps I at covering states, D, K >= 0",
    "batch-free-c": "batch fit with a free Coriolis matrix (symmetry and skew property imposed at states)",
    "ols": "base parameters by ordinary least squares on Pinocchio's regressor plus friction",
    "wls": "base parameters by Gautier's weighted least squares (covariance = Cramer-Rao bound)",
    "physical": "standard parameters under per-link pseudo-inertia LMIs, optional log-det prior to the URDF",
    "iv": "IDIM-IV: instruments from the closed-loop replay of the log's experiment on the model (noisy positions)",
    "didim": "DIDIM: Gauss-Newton on the torque error of the closed-loop replay of the log's experiment",
    "payload": "a payload's 10 inertial parameters on --frame, the known robot's torque (URDF or --base-model) "
               "subtracted",
}

#: the closed-loop methods, defined here for the registry and mfid.identification.closed_loop (imported on first
#: use: it loads the simulator)
CLOSED_LOOP_METHODS = ("iv", "didim")


def identify_closed_loop(ds: Dataset, method: str = "iv", **options):
    """:func:`mfid.identification.closed_loop.identify_closed_loop` (same ``ds``, ``method`` and keyword
    ``options``), imported when first called so that the other methods do not load the simulator."""
    from mfid.identification import closed_loop

    return closed_loop.identify_closed_loop(ds, method, **options)


#: name -> Method, kinematics-free methods first
METHODS = {
    **{m: Method(m, identify_kinematics_free, _DESCRIPTIONS[m], False) for m in KINEMATICS_FREE_METHODS},
    **{m: Method(m, identify_physical, _DESCRIPTIONS[m], True) for m in PHYSICAL_METHODS},
    **{m: Method(m, identify_closed_loop, _DESCRIPTIONS[m], True) for m in CLOSED_LOOP_METHODS},
    "payload": Method("payload", identify_payload_model, _DESCRIPTIONS["payload"], True),
}


def method_names(*, needs_robot: bool | None = None) -> tuple[str, ...]:
    """Names of ``METHODS`` (all, or only those that do / do not need the robot).

    Parameters
    ----------
    needs_robot : None (all), True or False.
    """
    return tuple(m.name for m in METHODS.values() if needs_robot is None or m.needs_robot == needs_robot)


def identify(ds: Dataset, method: str = "rls", **options):
    """Identify a model of the arm that produced `ds`; returns a model whose `info` holds diagnostics.

    Parameters
    ----------
    ds : the dataset (:func:`mfid.read_dataset`).
    method : a name of ``METHODS``: ``"rls"``, ``"batch"``, ``"batch-free-c"`` (kinematics-free, see
        :func:`~mfid.identification.kinematics_free.identify_kinematics_free`) or ``"ols"``, ``"wls"``,
        ``"physical"`` (with ``robot=``, see :func:`~mfid.identification.physical.identify_physical`) or
        ``"iv"``, ``"didim"`` (with ``robot=``, see :func:`~mfid.identification.closed_loop.identify_closed_loop`) or
        ``"payload"`` (``frame=``, ``robot=`` or ``base_model=``, see
        :func:`~mfid.identification.payload.identify_payload_model`).
    options : keyword arguments of that pipeline; unknown ones raise TypeError.

    Every pipeline checks units first (:func:`mfid.io.units_check.check_units`: degrees, deg/s, wrong
    time or torque scales are a DatasetError).

    Raises MfidError for an unknown method, DatasetError for unusable data, ExcitationError for unexcited
    data, SolverError when a solver fails.
    """
    entry = METHODS.get(method)
    if entry is None:
        raise MfidError(f"unknown method {method!r}: expected one of {', '.join(METHODS)}")
    return entry.pipeline(ds, method, **options)
