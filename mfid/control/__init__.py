"""Controllers and reference trajectories (model-free: they see measurements only).

The model-based baselines (:class:`AnalyticCTC`, :class:`SlotineLiAdaptive`) are the exception:
the harness hands them the true robot explicitly.  The names below are imported on first use
(:mod:`mfid._lazy`).
"""

from mfid._lazy import lazy_attributes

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

__getattr__, __dir__ = lazy_attributes(__name__, {
    "baselines": ("AnalyticCTC", "SlotineLiAdaptive", "basic_adaptive_pid", "estimated_jacobian_pid"),
    "excitation": ("FourierTrajectory", "random_fourier_trajectory"),
    "jacobian": ("BroydenJacobianEstimator", "PerturbationTorque", "WindowedJacobianEstimator",
                 "jacobian_relative_error"),
    "mfid.errors": ("ControlError",),
    "joint_pid": ("JointPID", "gains_from_inertia"),
    "mfctc": ("FastRegressor", "ModelFreeCTC"),
    "mfid.estimators.forgetting_rls": ("ForgettingRLS",),  # deprecated re-export for old callers
    "scenarios": ("CONTROLLER_KINDS", "SCENARIOS", "Scenario", "get_scenario", "make_controller", "scenario_names"),
    "task_pid": ("TaskSpacePID", "saturate"),
})
