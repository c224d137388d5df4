"""Transmissions and drives between motors and joints: gear ratios, coupled wrists, drive gains, rotor inertia.

Motor positions are a linear map of the joint positions (the transmission), and power is conserved::

    qm = N q             qm_d = N qd,   qm_dd = N qdd          N : (n, n) motor-from-joint [rad/rad]
    tau_joint = N^T tau_motor                                  tau_motor : (n,) [N m] on the motor side
    tau_motor = K_drive i                                      K_drive : (n,) drive gains [N m/A], i : currents [A]

A simple gearbox of ratio r on joint j is ``N[j, j] = r``.  A coupled wrist, where one motor drives two
joints, has an off-diagonal entry: with ``qm_6 = r_6 (q_6 + c q_5)`` the sixth row of N is
``r_6 (c e_5 + e_6)`` and motor 6's torque (its friction, its rotor inertia) acts in joint 5's equation
through ``N^T``.  ``N = diag(gear_ratios) @ coupling`` when the description gives ratios and a coupling
(unit-ratio) matrix.

Motor-side terms per motor k (the true values a plant simulates, the reference values an identification
starts from), mapped to the joints::

    tau_joint += N^T (I_a qm_dd + f_v qm_d + f_c tanh(qm_d / w))
               = N^T I_a N qdd + N^T (f_v N qd + f_c tanh(N qd / w))

so the rotor inertia adds ``N^T diag(I_a) N`` to the mass matrix (not diagonal for a coupled wrist).
``w`` is ``coulomb_width`` [rad/s of the motor].

Descriptions: a JSON file or dict (:func:`load_transmission`; keys in :data:`TRANSMISSION_KEYS`), a URDF's
``<transmission>`` elements (:func:`urdf_transmission`: SimpleTransmission and DifferentialTransmission with
``mechanicalReduction``), or a :class:`Transmission` built in Python.  Every malformed description raises
:class:`mfid.errors.RobotError` with one line naming the key.  Pure numpy, no Pinocchio.
"""

from __future__ import annotations

import dataclasses
import json
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from mfid.errors import RobotError

__all__ = ["Transmission", "load_transmission", "urdf_transmission", "robot_transmission", "TRANSMISSION_KEYS",
           "MAX_CONDITION", "DEFAULT_MOTOR_COULOMB_WIDTH"]

#: keys of a transmission description (JSON object / dict)
TRANSMISSION_KEYS = ("joints", "motors", "gear_ratios", "coupling", "motor_from_joint", "drive_gains",
                     "rotor_inertia", "viscous", "coulomb", "coulomb_width")
#: a motor-from-joint matrix with a larger condition number is refused as singular
MAX_CONDITION = 1e10
#: smoothing width of the motor-side Coulomb friction, tanh(qm_d / w) [rad/s of the motor]
DEFAULT_MOTOR_COULOMB_WIDTH = 0.02


def _floats(value, key: str, shape: tuple, source: str, what: str) -> np.ndarray:
    """value as a finite float array of ``shape`` (a scalar fills a vector); RobotError naming ``key``."""
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise RobotError(f"{source}: {key} must be {what}, got {value!r}") from None
    a = np.full(shape, float(a)) if a.ndim == 0 and len(shape) == 1 else a
    if a.shape != shape or not np.all(np.isfinite(a)):
        found = f"shape {a.shape}" if a.shape != shape else "a non-finite entry"
        raise RobotError(f"{source}: {key} has {found}; expected {what}")
    return a


def _vector(value, key: str, n: int, source: str, *, positive=False, nonnegative=False) -> np.ndarray:
    a = _floats(value, key, (n,), source, f"{n} finite numbers, one per motor")
    bad = np.flatnonzero(a <= 0 if positive else a < 0) if (positive or nonnegative) else []
    if len(bad):
        k = int(bad[0])
        hint = " (put a reversed direction in the coupling / motor_from_joint matrix)" if key == "gear_ratios" else ""
        raise RobotError(f"{source}: {key}[{k + 1}] = {a[k]:g}; expected values {'> 0' if positive else '>= 0'}{hint}")
    return a


def _matrix(value, key: str, n: int, source: str) -> np.ndarray:
    return _floats(value, key, (n, n), source, f"a ({n}, {n}) matrix of finite numbers: one row per motor, one "
                   "column per joint")


@dataclasses.dataclass(frozen=True, eq=False)
class Transmission:
    """Motors behind the joints of an n-joint arm (module docstring for the equations).

    Parameters
    ----------
    motor_from_joint : (n, n) N with qm = N q [rad/rad]; nonsingular (condition number <= MAX_CONDITION).
    drive_gains : (n,) K_drive [N m/A] > 0, or None (currents cannot be converted).
    rotor_inertia : (n,) I_a [kg m^2] >= 0 on the motor side (default zeros).
    viscous : (n,) f_v [N m s/rad] >= 0 on the motor side (default zeros).
    coulomb : (n,) f_c [N m] >= 0 on the motor side (default zeros).
    coulomb_width : w [rad/s of the motor] > 0.
    motors : n motor names (default ``motor1..motorn``); joints : n joint names or None (then not checked).
    source : where the description came from (for messages).

    Raises RobotError for a bad shape, a singular matrix, a non-positive gain or width, negative inertia
    or friction, or names of the wrong count.
    """

    motor_from_joint: np.ndarray
    drive_gains: np.ndarray | None = None
    rotor_inertia: np.ndarray | None = None
    viscous: np.ndarray | None = None
    coulomb: np.ndarray | None = None
    coulomb_width: float = DEFAULT_MOTOR_COULOMB_WIDTH
    motors: tuple | None = None
    joints: tuple | None = None
    source: str = "transmission"

    def __post_init__(self):
        src = self.source
        N = np.asarray(self.motor_from_joint, dtype=float)
        if N.ndim != 2 or N.shape[0] != N.shape[1] or N.shape[0] < 1:
            raise RobotError(f"{src}: motor_from_joint has shape {N.shape}, expected a square (n, n) matrix "
                             "(one motor per joint)")
        n = N.shape[0]
        N = _matrix(N, "motor_from_joint", n, src)
        cond = np.linalg.cond(N)
        if not np.isfinite(cond) or cond > MAX_CONDITION:
            raise RobotError(f"{src}: motor_from_joint is singular (condition number {cond:.3g} > {MAX_CONDITION:g}); "
                             "expected an invertible map: every joint moved by some motor, no two motors alike")
        set_ = object.__setattr__
        set_(self, "motor_from_joint", N)
        set_(self, "drive_gains", None if self.drive_gains is None
             else _vector(self.drive_gains, "drive_gains", n, src, positive=True))
        for key in ("rotor_inertia", "viscous", "coulomb"):
            value = getattr(self, key)
            set_(self, key, np.zeros(n) if value is None else _vector(value, key, n, src, nonnegative=True))
        w = float(self.coulomb_width)
        if not (np.isfinite(w) and w > 0):
            raise RobotError(f"{src}: coulomb_width = {self.coulomb_width!r}; expected a width > 0 [rad/s]")
        set_(self, "coulomb_width", w)
        motors = tuple(f"motor{k + 1}" for k in range(n)) if self.motors is None else tuple(map(str, self.motors))
        if len(motors) != n:
            raise RobotError(f"{src}: {len(motors)} motor names for {n} motors")
        set_(self, "motors", motors)
        if self.joints is not None:
            joints = tuple(map(str, self.joints))
            if len(joints) != n:
                raise RobotError(f"{src}: {len(joints)} joint names for a {n} x {n} motor_from_joint matrix")
            set_(self, "joints", joints)

    # --- structure --------------------------------------------------------------------------
    @property
    def n(self) -> int:
        """Number of motors (= joints)."""
        return self.motor_from_joint.shape[0]

    @property
    def N(self) -> np.ndarray:
        """The motor-from-joint matrix (n, n) (a copy)."""
        return self.motor_from_joint.copy()

    @property
    def is_coupled(self) -> bool:
        """True when some motor moves more than one joint (N not diagonal)."""
        N = self.motor_from_joint
        return bool(np.any(N - np.diag(np.diag(N))))

    @property
    def gear_ratios(self) -> np.ndarray:
        """Diagonal of N (n,): the gear ratio of each motor to its own joint."""
        return np.diag(self.motor_from_joint).copy()

    def check_robot(self, robot) -> "Transmission":
        """Check the transmission fits ``robot`` (n and, when named, the joint names in order); returns self.
        Raises RobotError naming the mismatch."""
        if self.n != robot.n:
            raise RobotError(f"{self.source}: a {self.n} x {self.n} motor_from_joint matrix for robot {robot.name} "
                             f"with n = {robot.n} joints; expected ({robot.n}, {robot.n})")
        if self.joints is not None and list(self.joints) != list(robot.joint_names):
            raise RobotError(f"{self.source}: joints {list(self.joints)} differ from robot {robot.name}'s joints "
                             f"{list(robot.joint_names)} (same names in the same order expected)")
        return self

    def replace(self, **changes) -> "Transmission":
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    # --- kinematics and torques --------------------------------------------------------------
    def motor_velocity(self, qd) -> np.ndarray:
        """qm_d = N qd: (n,) or (N, n) [rad/s] -> same shape."""
        return np.asarray(qd, dtype=float) @ self.motor_from_joint.T

    def joint_torque(self, tau_motor) -> np.ndarray:
        """tau_joint = N^T tau_motor: (n,) or (N, n) [N m] -> same shape."""
        return np.asarray(tau_motor, dtype=float) @ self.motor_from_joint

    def motor_torque(self, currents, gains=None) -> np.ndarray:
        """tau_motor = K_drive i: currents (n,) or (N, n) [A] -> [N m]; gains (n,) [N m/A] default
        ``drive_gains``.  Raises RobotError when there are no gains."""
        K = self.drive_gains if gains is None else np.asarray(gains, dtype=float)
        if K is None:
            raise RobotError(f"{self.source}: no drive_gains: currents cannot be turned into torques; give "
                             "drive_gains [N m/A] per motor in the transmission description")
        return np.asarray(currents, dtype=float) * K

    def reflected_inertia(self, rotor_inertia=None) -> np.ndarray:
        """N^T diag(I_a) N (n, n) [kg m^2]: the rotor inertia as the joints feel it."""
        Ia = self.rotor_inertia if rotor_inertia is None else np.asarray(rotor_inertia, dtype=float)
        N = self.motor_from_joint
        return N.T @ (Ia[:, None] * N)

    def motor_terms(self, qd, qdd, *, viscous=None, coulomb=None, rotor_inertia=None, offset=None) -> np.ndarray:
        """Joint torques of the motor-side terms N^T (I_a qm_dd + f_v qm_d + f_c tanh(qm_d / w) + f_0):
        qd, qdd (n,) or (N, n) [rad/s, rad/s^2] -> (n,) or (N, n) [N m].  Coefficients default to this
        transmission's (offset to zero)."""
        vm, am = self.motor_velocity(qd), self.motor_velocity(qdd)
        fv = self.viscous if viscous is None else viscous
        fc = self.coulomb if coulomb is None else coulomb
        Ia = self.rotor_inertia if rotor_inertia is None else rotor_inertia
        tm = Ia * am + fv * vm + fc * np.tanh(vm / self.coulomb_width)
        if offset is not None:
            tm = tm + offset
        return self.joint_torque(tm)

    def to_dict(self) -> dict:
        """JSON-able description (readable by :func:`load_transmission`)."""
        return {
            "joints": None if self.joints is None else list(self.joints),
            "motors": list(self.motors),
            "motor_from_joint": self.motor_from_joint.tolist(),
            "drive_gains": None if self.drive_gains is None else self.drive_gains.tolist(),
            "rotor_inertia": self.rotor_inertia.tolist(),
            "viscous": self.viscous.tolist(),
            "coulomb": self.coulomb.tolist(),
            "coulomb_width": self.coulomb_width,
        }


def _from_mapping(d: Mapping[str, Any], source: str) -> Transmission:
    unknown = sorted(set(d) - set(TRANSMISSION_KEYS))
    if unknown:
        raise RobotError(f"{source}: unknown key(s) {unknown}; expected some of {', '.join(TRANSMISSION_KEYS)}")
    if d.get("motor_from_joint") is not None:
        if d.get("gear_ratios") is not None or d.get("coupling") is not None:
            raise RobotError(f"{source}: give either motor_from_joint or gear_ratios (+ coupling), not both")
        N = d["motor_from_joint"]
    elif d.get("gear_ratios") is not None:
        ratios = np.atleast_1d(np.asarray(d["gear_ratios"], dtype=object))
        n = ratios.size
        r = _vector(d["gear_ratios"], "gear_ratios", n, source, positive=True)
        C = np.eye(n) if d.get("coupling") is None else _matrix(d["coupling"], "coupling", n, source)
        N = r[:, None] * C
    else:
        raise RobotError(f"{source}: no motor_from_joint and no gear_ratios; expected one of them "
                         "(an (n, n) matrix with qm = N q, or n gear ratios with an optional coupling matrix)")
    return Transmission(N, drive_gains=d.get("drive_gains"), rotor_inertia=d.get("rotor_inertia"),
                        viscous=d.get("viscous"), coulomb=d.get("coulomb"),
                        coulomb_width=d.get("coulomb_width", DEFAULT_MOTOR_COULOMB_WIDTH) or DEFAULT_MOTOR_COULOMB_WIDTH,
                        motors=d.get("motors"), joints=d.get("joints"), source=source)


def load_transmission(spec, robot=None) -> Transmission:
    """A :class:`Transmission` from a description, checked against ``robot`` when given.

    Parameters
    ----------
    spec : a Transmission; a dict with keys from :data:`TRANSMISSION_KEYS`; a path to a JSON file holding such
        an object; a path to a URDF (its ``<transmission>`` elements, :func:`urdf_transmission`); or the string
        ``"urdf"`` (the robot's own URDF, needs ``robot``).
    robot : a :class:`mfid.robots.Robot` (n and joint names are checked; URDF joints are ordered as its joints).

    Raises RobotError naming the file or key: unreadable file, not JSON, unknown keys, bad shapes, a singular
    matrix, a non-positive ratio or gain, or a mismatch with the robot.
    """
    if isinstance(spec, Transmission):
        tr = spec
    elif isinstance(spec, Mapping):
        tr = _from_mapping(spec, "transmission")
    elif isinstance(spec, (str, Path)):
        if str(spec) == "urdf":
            if robot is None or not getattr(robot, "source", None):
                name = getattr(robot, "name", None)
                raise RobotError(f"transmission 'urdf': robot {name!r} has no URDF file to read <transmission> from")
            tr = urdf_transmission(robot.source, robot.joint_names)
        else:
            path = Path(spec).expanduser()
            if not path.is_file():
                raise RobotError(f"transmission file {path} does not exist; expected a JSON or URDF file")
            if path.suffix.lower() == ".urdf":
                if robot is None:
                    raise RobotError(f"{path}: reading a URDF's transmissions needs the robot (its joint order)")
                tr = urdf_transmission(path, robot.joint_names)
            else:
                try:
                    d = json.loads(path.read_text(encoding="utf-8"))
                except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
                    raise RobotError(f"{path}: not a readable JSON transmission description "
                                     f"({type(exc).__name__}: {str(exc)[:80]})") from None
                if not isinstance(d, dict):
                    raise RobotError(f"{path}: expected a JSON object with keys {', '.join(TRANSMISSION_KEYS)}")
                tr = _from_mapping(d, str(path))
    else:
        raise RobotError(f"transmission must be a Transmission, a dict, a JSON/URDF path or 'urdf', got "
                         f"{type(spec).__name__}")
    return tr if robot is None else tr.check_robot(robot)


def _reduction(el, source: str, what: str) -> float:
    node = el.find("mechanicalReduction")
    if node is None or node.text is None or not node.text.strip():
        return 1.0
    try:
        r = float(node.text)
    except ValueError:
        raise RobotError(f"{source}: {what} mechanicalReduction {node.text.strip()!r} is not a number") from None
    if not (np.isfinite(r) and r != 0):
        raise RobotError(f"{source}: {what} mechanicalReduction = {r:g}; expected a finite non-zero ratio")
    return r


def urdf_transmission(path, joint_names) -> Transmission | None:
    """The transmission of a URDF's ``<transmission>`` elements, or None when it has none.

    SimpleTransmission (one joint, one actuator): ``qm = r q`` with r the actuator's ``mechanicalReduction``
    (times the joint's, if any).  DifferentialTransmission (two joints, two actuators; ros_control's
    convention, actuator reductions a1, a2, joint reductions j1, j2):
    ``qm1 = a1 (j1 q1 + j2 q2)``, ``qm2 = a2 (j1 q1 - j2 q2)``.  The old format (``<joint name=...>`` and
    ``<mechanicalReduction>`` directly under ``<transmission>``) is read as a simple one.  Joints without a
    transmission get a direct drive (ratio 1); transmissions of joints the robot locked are skipped.  Motors are
    ordered like the joints they drive.

    path : the URDF file; joint_names : the robot's joint order.  Raises RobotError for an unreadable file,
    another transmission type, an unknown joint or a joint driven twice.
    """
    source = str(path)
    try:
        root = ET.parse(source).getroot()
    except (OSError, ET.ParseError) as exc:
        raise RobotError(f"{source}: cannot read the URDF's transmissions ({exc})") from None
    elements = root.findall("transmission")
    if not elements:
        return None
    names = list(joint_names)
    urdf_joints = {j.get("name") for j in root.findall("joint")}
    n = len(names)
    N = np.zeros((n, n))
    motors: list = [None] * n
    filled = np.zeros(n, dtype=bool)

    def index(joint: str, tname: str) -> int | None:
        if joint in urdf_joints and joint not in names:
            return None  # a locked or fixed joint: not a degree of freedom of the robot
        if joint not in names:
            raise RobotError(f"{source}: transmission {tname!r} drives joint {joint!r}, which the robot does not "
                             f"have (joints: {', '.join(names)})")
        j = names.index(joint)
        if filled[j]:
            raise RobotError(f"{source}: joint {joint!r} is driven by two transmissions; expected one")
        return j

    for el in elements:
        tname = el.get("name", "?")
        kind = (el.findtext("type") or el.get("type") or "SimpleTransmission").strip().split("/")[-1]
        joints, actuators = el.findall("joint"), el.findall("actuator")
        if kind.endswith("SimpleTransmission"):
            if len(joints) != 1:
                raise RobotError(f"{source}: SimpleTransmission {tname!r} has {len(joints)} joints; expected 1")
            j = index(joints[0].get("name", ""), tname)
            if j is None:
                continue
            r = _reduction(joints[0], source, f"transmission {tname!r} joint")
            if actuators:
                r *= _reduction(actuators[0], source, f"transmission {tname!r} actuator")
                motors[j] = actuators[0].get("name") or tname
            else:  # old format: mechanicalReduction under <transmission>
                r *= _reduction(el, source, f"transmission {tname!r}")
                motors[j] = tname
            N[j, j] = r
            filled[j] = True
        elif kind.endswith("DifferentialTransmission"):
            if len(joints) != 2 or len(actuators) != 2:
                raise RobotError(f"{source}: DifferentialTransmission {tname!r} needs 2 joints and 2 actuators, "
                                 f"found {len(joints)} and {len(actuators)}")
            j1, j2 = (index(jt.get("name", ""), tname) for jt in joints)
            if j1 is None or j2 is None:
                raise RobotError(f"{source}: DifferentialTransmission {tname!r} couples a locked joint; expected "
                                 "both of its joints to move (unlock them)")
            rj = [_reduction(jt, source, f"transmission {tname!r} joint") for jt in joints]
            ra = [_reduction(a, source, f"transmission {tname!r} actuator") for a in actuators]
            N[j1, j1], N[j1, j2] = ra[0] * rj[0], ra[0] * rj[1]
            N[j2, j1], N[j2, j2] = ra[1] * rj[0], -ra[1] * rj[1]
            motors[j1], motors[j2] = actuators[0].get("name") or f"{tname}_1", actuators[1].get("name") or f"{tname}_2"
            filled[j1] = filled[j2] = True
        else:
            raise RobotError(f"{source}: transmission {tname!r} has type {kind!r}; supported: SimpleTransmission, "
                             "DifferentialTransmission (describe others in a JSON transmission file)")
    for j in np.flatnonzero(~filled):
        N[j, j] = 1.0
        motors[j] = f"{names[j]}_direct"
    return Transmission(N, motors=tuple(motors), joints=tuple(names), source=f"{source} <transmission>")


def robot_transmission(robot) -> Transmission | None:
    """The transmission in ``robot``'s URDF (None for a built-in robot or a URDF without any)."""
    if not getattr(robot, "source", None):
        return None
    return urdf_transmission(robot.source, robot.joint_names)
