"""Physical models of arms with a transmission: friction and rotor inertia on the motor side.

    tau = M(q; pi) qdd + C qd + G + N^T [I_a qm_dd + f_v qm_d + f_c tanh(qm_d / w_m) + f_0],   qm = N q

with N the transmission's motor-from-joint matrix (:class:`mfid.robots.transmission.Transmission`).  The
parameter names are those of :class:`mfid.models.PhysicalModel` (``fv[k]``, ``fc[k]``, ``offset[k]``,
``armature[k]``), index k now being motor k; the mass matrix holds ``N^T diag(I_a) N`` (not diagonal for a
coupled wrist).  ``drive_gains`` [N m/A], when identified from currents, convert currents to motor torques.

Model files: the physical model's JSON plus ``transmission`` (:meth:`Transmission.to_dict`), ``drive_gains`` and
``friction_side = "motor"``; the motor-side parameters are written as ``motor_fv[k]``, ``motor_fc[k]``,
``motor_offset[k]``, ``motor_armature[k]``, so that a reader that knows only joint-side friction refuses the
file instead of misreading it.  :meth:`TransmissionPhysicalModel.from_dict` reads it back.
"""

from __future__ import annotations

import numpy as np

from mfid.errors import ModelError, RobotError
from mfid.models.physical import PhysicalModel
from mfid.robots.transmission import load_transmission

__all__ = ["TransmissionPhysicalModel"]

_MOTOR = "motor_"  # prefix of the motor-side parameter names in model files


class TransmissionPhysicalModel(PhysicalModel):
    """A :class:`~mfid.models.PhysicalModel` whose friction and armature blocks act through ``transmission``.

    Parameters
    ----------
    robot, parameters, parameter_names : as PhysicalModel (friction index k = motor k).
    transmission : the Transmission (n motors of the robot); its ``coulomb_width`` is the model's.
    drive_gains : (n,) identified drive gains [N m/A], or None.
    kwargs : PhysicalModel's keyword arguments (robot_spec, base, consistent, validity, info).

    Raises ModelError for a transmission that does not fit the robot or gains of the wrong shape.
    """

    def __init__(self, robot, parameters, parameter_names, *, transmission, drive_gains=None, **kwargs):
        kwargs["coulomb_width"] = transmission.coulomb_width
        super().__init__(robot, parameters, parameter_names, **kwargs)
        if transmission.n != self.n:
            raise ModelError(f"transmission has {transmission.n} motors, the robot {self.n} joints")
        self.transmission = transmission
        self.drive_gains = None if drive_gains is None else np.asarray(drive_gains, dtype=float)
        if self.drive_gains is not None and self.drive_gains.shape != (self.n,):
            raise ModelError(f"drive_gains have shape {self.drive_gains.shape}, expected ({self.n},)")
        self._model.armature = np.zeros(self.n)  # the rotor inertia is N^T I_a N, added in _mass / _torque
        self._data = self._model.createData()

    def reflected_inertia(self) -> np.ndarray:
        """N^T diag(I_a) N (n, n) [kg m^2] of the identified rotor inertias."""
        return self.transmission.reflected_inertia(self._friction["armature"])

    def _mass(self, q):
        return super()._mass(q) + self.reflected_inertia()

    def _motor(self, qd, qdd):
        f = self._friction
        return self.transmission.motor_terms(qd, qdd, viscous=f["fv"], coulomb=f["fc"], rotor_inertia=f["armature"],
                                             offset=f["offset"])

    def _rest(self, q, qd):
        """N^T (f_v qm_d + f_c tanh(qm_d / w_m) + f_0): the velocity-dependent motor terms."""
        return self._motor(qd, np.zeros_like(qd))

    def _torque(self, q, qd, qdd):
        # PhysicalModel._torque = rnea (armature zeroed) + self._rest; add the rotor inertia N^T I_a N qdd
        tr = self.transmission
        return super()._torque(q, qd, qdd) + tr.joint_torque(self._friction["armature"] * tr.motor_velocity(qdd))

    def motor_torque_from_currents(self, currents) -> np.ndarray:
        """Joint torques N^T (K_drive i) (N, n) [N m] of motor currents (N, n) [A], with the identified gains.
        Raises ModelError when the model has no drive gains."""
        if self.drive_gains is None:
            raise ModelError("this model has no drive gains: it was not identified from motor currents")
        return self.transmission.joint_torque(self.transmission.motor_torque(currents, self.drive_gains))

    def to_dict(self) -> dict:
        d = super().to_dict()
        links = 10 * self.n_links
        d["parameter_names"] = d["parameter_names"][:links] + [_MOTOR + s for s in d["parameter_names"][links:]]
        d["transmission"] = self.transmission.to_dict()
        d["drive_gains"] = None if self.drive_gains is None else self.drive_gains.tolist()
        d["friction_side"] = "motor"
        return d

    @staticmethod
    def joint_side_view(d: dict) -> dict:
        """``d`` (a dict of :meth:`to_dict`) with the motor-side names without their prefix: the layout the
        physical model-file schema checks (:func:`mfid.models.schema.check_model_dict`)."""
        names = d.get("parameter_names")
        if not isinstance(names, list):
            return d
        return dict(d, parameter_names=[s[len(_MOTOR):] if isinstance(s, str) and s.startswith(_MOTOR) else s
                                        for s in names])

    @classmethod
    def from_dict(cls, d: dict) -> "TransmissionPhysicalModel":
        """The model of a dict written by :meth:`to_dict`.  Raises ModelError for a missing or bad transmission."""
        try:
            tr = load_transmission(d["transmission"])
        except (KeyError, TypeError, RobotError) as exc:
            raise ModelError(f"malformed transmission model: {exc}") from None
        plain = PhysicalModel.from_dict(cls.joint_side_view(d))
        return cls(plain.robot, plain.parameters, plain.parameter_names, transmission=tr,
                   drive_gains=d.get("drive_gains"), robot_spec=plain.robot_spec, base=plain.base,
                   consistent=plain.consistent, validity=plain.validity, info=plain.info)
