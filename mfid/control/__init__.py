"""Controllers and reference trajectories (model-free: they see measurements only).

The model-based baselines (:class:`AnalyticCTC`, :class:`SlotineLiAdaptive`) are the exception:
the harness hands them the true robot explicitly.
"""

from mfid.control.baselines import AnalyticCTC, SlotineLiAdaptive, basic_adaptive_pid, estimated_jacobian_pid
from mfid.control.excitation import FourierTrajectory, random_fourier_trajectory
from mfid.control.jacobian import (
    BroydenJacobianEstimator,
    ControlError,
    PerturbationTorque,
    WindowedJacobianEstimator,
    jacobian_relative_error,
)
from mfid.control.joint_pid import JointPID, gains_from_inertia
from mfid.control.mfctc import FastRegressor, ModelFreeCTC
from mfid.estimators.forgetting_rls import ForgettingRLS  # deprecated re-export for old callers
from mfid.control.scenarios import (
    CONTROLLER_KINDS,
    SCENARIOS,
    Scenario,
    get_scenario,
    make_controller,
    scenario_names,
)
from mfid.control.task_pid import TaskSpacePID, saturate

__all__ = [
    "FourierTrajectory",
    "random_fourier_trajectory",
    "JointPID",
    "gains_from_inertia",
    "ControlError",
    "WindowedJacobianEstimator",
    "BroydenJacobianEstimator",
    "PerturbationTorque",
    "jacobian_relative_error",
    "TaskSpacePID",
    "saturate",
    "FastRegressor",
    "ForgettingRLS",
    "ModelFreeCTC",
    "AnalyticCTC",
    "SlotineLiAdaptive",
    "basic_adaptive_pid",
    "estimated_jacobian_pid",
    "Scenario",
    "SCENARIOS",
    "CONTROLLER_KINDS",
    "get_scenario",
    "make_controller",
    "scenario_names",
]
