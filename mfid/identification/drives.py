"""Transmissions and motor currents in physical identification: what the pipeline fits against.

A log carries joint torques ``tau_1..tau_n`` [N m] or motor currents ``current_1..current_n`` [A] (motor k in
column k; :data:`mfid.io.schema.CURRENT_BLOCK`).  With a transmission (``qm = N q``, drive gains K [N m/A])::

    tau_joint = N^T diag(K) i

Currents with known gains are turned into joint torques and fitted as usual.  With ``estimate_gains`` the
gains are parameters too, as ratios s = K / K0 to the nominal gains: ``Y pi - N^T diag(K0 i) s_free =
N^T e_f K_f i_f`` (:class:`mfid.regressors.
PhysicalRegressor`).  ``Y pi = N^T diag(K) i`` is homogeneous in (pi, K): scaling both fits equally well, so
one gain, motor ``fixed_gain``, is held at its nominal value and sets the torque scale; the model info says
which (``info["drive_gains"]["scale"]``).

Filtering is linear, so the currents are prepared through the torque path: the log's currents become the
nominal joint torques ``N^T diag(K0) i`` (also what the unit check sees), and the prepared currents are
recovered exactly from the prepared torques.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from mfid.errors import DatasetError, ExcitationError, RobotError
from mfid.io import Dataset
from mfid.io.schema import CURRENT_BLOCK, layout
from mfid.models.driven import TransmissionPhysicalModel
from mfid.models.physical import PhysicalModel
from mfid.robots.transmission import load_transmission

__all__ = ["DriveSetup", "drive_setup", "dataset_currents", "ESTIMATE_GAINS_CHOICES"]

#: estimate_gains: "auto" (estimate them when the fit uses currents), True, False
ESTIMATE_GAINS_CHOICES = ("auto", True, False)


def dataset_currents(ds: Dataset) -> np.ndarray | None:
    """Motor currents (N, n) [A] of the log (columns ``current_1..current_n``), or None.

    ds : the Dataset."""
    cols = layout(ds.columns, str(ds.path or "dataset")).get(CURRENT_BLOCK)
    return None if cols is None else ds.frame[cols].to_numpy(dtype=np.float64)


@dataclasses.dataclass
class DriveSetup:
    """How a log is fitted: the dataset to prepare, the transmission, and whether gains are estimated.

    dataset : the log, with nominal joint torques in place of its currents when currents are used.
    transmission : the Transmission or None.  uses_currents : the fit uses the log's currents.
    estimate_gains : the drive gains are parameters.  fixed_gain : the motor (1-based) whose gain is fixed.
    """

    dataset: Dataset
    transmission: object = None
    uses_currents: bool = False
    estimate_gains: bool = False
    fixed_gain: int = 1

    def regressor_options(self) -> dict:
        """Keyword arguments of :class:`mfid.regressors.PhysicalRegressor` for this setup."""
        return {"transmission": self.transmission, "estimate_gains": self.estimate_gains,
                "fixed_gain": self.fixed_gain}

    def targets(self, tau) -> tuple:
        """(tau, None) to fit prepared torques tau (N, n) [N m], or (None, currents (N, n) [A]) when the gains
        are estimated (the currents recovered from the prepared nominal torques)."""
        if not self.estimate_gains:
            return tau, None
        tr = self.transmission
        motor = np.linalg.solve(tr.motor_from_joint.T, np.asarray(tau, dtype=float).T).T  # tau = tm N
        return None, motor / tr.drive_gains

    def joint_torques(self, tau, currents, gains) -> np.ndarray:
        """The joint torques (N, n) [N m] the model is scored against: tau, or N^T diag(gains) i."""
        if currents is None:
            return tau
        return self.transmission.joint_torque(currents * gains)

    def model(self, robot, pi, reg, base_info: dict, info: dict, **kwargs) -> PhysicalModel:
        """The identified model: a PhysicalModel, or a TransmissionPhysicalModel (gains and their base
        parameters taken out of ``pi`` and ``base_info``, recorded in ``info["drive_gains"]``).

        robot : the Robot; pi : standard parameters (reg.p,); reg : the PhysicalRegressor; base_info : the
        model's base block (edited; its std gives the gains'); info : the model's info (edited);
        kwargs : PhysicalModel keyword arguments."""
        tr = self.transmission
        if tr is None:
            return PhysicalModel(robot, pi, reg.parameter_names, base=base_info, info=info, **kwargs)
        gains = None if tr.drive_gains is None else tr.drive_gains.copy()
        p_dyn = reg.p if not self.estimate_gains else reg.blocks["gain"].start
        if self.estimate_gains:
            gains[reg.gain_motors] *= pi[reg.blocks["gain"]]  # the parameters are ratios to the nominal gains
            std = _strip_gains(base_info, reg, p_dyn) * tr.drive_gains
            f = reg.fixed_gain
            info["drive_gains"] = {
                "values": gains.tolist(), "nominal": tr.drive_gains.tolist(), "std": std.tolist(),
                "fixed_motor": f + 1,
                "scale": (f"motor {f + 1}'s drive gain held at its nominal {tr.drive_gains[f]:.6g} N m/A: torque = gain x "
                          "current fits any common scale of gains and dynamics, so one gain fixes it"),
                "unit": "N m/A"}
        info["transmission"] = {"source": tr.source, "coupled": tr.is_coupled, "friction_side": "motor",
                                "uses_currents": self.uses_currents, "motor_from_joint": tr.motor_from_joint.tolist()}
        return TransmissionPhysicalModel(robot, pi[:p_dyn], reg.parameter_names[:p_dyn], transmission=tr,
                                         drive_gains=gains if self.uses_currents else tr.drive_gains,
                                         base=base_info, info=info, **kwargs)


def _strip_gains(base: dict, reg, p_dyn: int) -> np.ndarray:
    """Remove the gain parameters from the base block (in place); returns the std (n,) of the gain ratios (0 for
    the fixed motor).

    Each free gain must be a base parameter of its own (true for currents that vary): else ExcitationError."""
    K = np.asarray(base["K"], dtype=float)
    gain_cols = np.arange(p_dyn, reg.p)
    touches = np.any(K[:, gain_cols] != 0, axis=1)
    own = touches & ~np.any(K[:, :p_dyn] != 0, axis=1)
    if touches.sum() != gain_cols.size or not np.array_equal(touches, own):
        raise ExcitationError("the drive gains are not separable from the dynamics parameters in this log (currents "
                              "not exciting): fix more gains, or log more varied motions")
    keep = np.flatnonzero(~touches)
    std = np.zeros(reg.n)
    std_all = np.asarray(base["std"], dtype=float)
    for r in np.flatnonzero(touches):
        motor = reg.gain_motors[int(np.flatnonzero(K[r, gain_cols])[0])]
        std[motor] = std_all[r]
    cov = np.asarray(base["covariance"], dtype=float)
    base.update({
        "rank": int(keep.size),
        "names": [base["names"][i] for i in keep],
        "base_indices": [i for i in base["base_indices"] if i < p_dyn],
        "K": K[np.ix_(keep, np.arange(p_dyn))].tolist(),
        "base_parameters": np.asarray(base["base_parameters"], dtype=float)[keep].tolist(),
        "covariance": cov[np.ix_(keep, keep)].tolist(),
        "std": std_all[keep].tolist(),
        "relative_std_percent": np.asarray(base["relative_std_percent"], dtype=float)[keep].tolist(),
    })
    return std


def drive_setup(ds: Dataset, robot, transmission=None, estimate_gains="auto", fixed_gain: int = 1) -> DriveSetup:
    """Decide what to fit: torques, currents with known gains, or currents with gains estimated.

    Parameters
    ----------
    ds : the Dataset (torque columns, current columns, or both: torques are then used unless
        ``estimate_gains`` is True).
    robot : the Robot (the transmission is checked against it).
    transmission : None, or anything :func:`mfid.robots.transmission.load_transmission` reads (a Transmission,
        a dict, a JSON or URDF path, ``"urdf"``).
    estimate_gains : "auto" (estimate the gains when the fit uses currents), True or False.
    fixed_gain : the motor (1-based) whose gain stays nominal when the gains are estimated.

    Raises DatasetError for currents without a transmission or without drive gains, gains to estimate
    without currents; RobotError for a bad transmission or ``estimate_gains`` value.
    """
    if not (isinstance(estimate_gains, bool) or (isinstance(estimate_gains, str) and estimate_gains == "auto")):
        raise RobotError(f"estimate_gains = {estimate_gains!r}; expected 'auto', True or False")
    tr = None if transmission is None else load_transmission(transmission, robot)
    currents = dataset_currents(ds)
    source = str(ds.path or "dataset")
    has_tau = ds.has("tau")
    if estimate_gains is True and currents is None:
        raise DatasetError(f"{source}: estimating drive gains needs motor currents, and the log has none; expected "
                           "columns current_1..current_n [A] (or fit the torques without estimate_gains)")
    use_currents = currents is not None and (not has_tau or estimate_gains is True)
    if not use_currents:
        return DriveSetup(ds, tr)
    if tr is None:
        raise DatasetError(f"{source}: the log has motor currents (current_1..current_n) but no joint torques, and no "
                           "transmission was given: pass transmission= / --transmission FILE with drive_gains [N m/A]")
    if tr.drive_gains is None:
        raise DatasetError(f"{source}: currents need drive gains: the transmission {tr.source} has no drive_gains "
                           "[N m/A] (give nominal values; one of them sets the torque scale)")
    estimate = estimate_gains is not False
    work = ds.with_columns(tau=tr.joint_torque(tr.motor_torque(currents)), **{CURRENT_BLOCK: None})
    return DriveSetup(work, tr, uses_currents=True, estimate_gains=estimate, fixed_gain=fixed_gain)
