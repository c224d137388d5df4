"""Ground-truth rigid-body dynamics of an arm, from Pinocchio.

Joint coordinates are the `n` joint angles (or displacements): for continuous joints, whose
Pinocchio configuration is (cos q, sin q), the angle is converted internally, so every array
the user sees has n = nv columns.  Every method accepts one state `(n,)` or a batch `(N, n)`.

Equation of motion of the true arm (what the plant integrates and `inverse_dynamics` returns):

    tau = M(q) qdd + C(q, qd) qd + G(q) + D qd + F_c tanh(qd / w)

with D = diag(URDF damping), F_c = diag(URDF friction) and w = `coulomb_width` [rad/s].
`pin.rnea` ignores the URDF damping and friction: they are added here.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin

from mfid.errors import RobotError
from mfid.robots.catalog import CATALOG, RobotSpec, example_robot_data_dir, planar2_urdf
from mfid.robots.urdf_check import check_urdf, quiet_native_output

__all__ = ["Robot", "load_robot", "robot_names", "COULOMB_WIDTH"]

#: Default smoothing width of Coulomb friction, tanh(qd / w) [rad/s]; the identifiers use the same.
COULOMB_WIDTH = 0.02
_EE_FRAME = "mfid_end_effector"


class Robot:
    """A rigid arm with its true dynamics (Pinocchio model) and an end effector.

    Attributes: name, n (DoF), nq (Pinocchio configuration size), joint_names, model (pin.Model),
    lower/upper (n,) position limits [rad] (+-inf when absent), velocity_limit, effort_limit (n,),
    damping (n,) viscous [N m s/rad], coulomb (n,) [N m], task_axes, m (task-space dimension).

    Parameters
    ----------
    model : the Pinocchio model (copied; an end-effector frame is added to the copy).
    name : keyword-only; the robot's name in messages.
    end_effector : keyword-only; the frame the end effector is attached to (RobotError if unknown).
    ee_offset : keyword-only; (3,) end-effector point in that frame [m].
    task_axes : keyword-only; world axes of the task space, e.g. (0, 1) for a planar arm.
    source : keyword-only; the URDF path the model came from, or None for built-ins.
    coulomb_width : keyword-only; w [rad/s] of the smoothed Coulomb friction ``coulomb tanh(qd / w)``.
    catalog_name : keyword-only; the short name when loaded from the catalogue, else None.
    """

    def __init__(
        self,
        model: pin.Model,
        *,
        name: str,
        end_effector: str,
        ee_offset=(0.0, 0.0, 0.0),
        task_axes=(0, 1, 2),
        source: str | None = None,
        coulomb_width: float = COULOMB_WIDTH,
        catalog_name: str | None = None,
    ):
        self.name = name
        self.source = source  # URDF path, or None for built-ins
        self.catalog_name = catalog_name  # the short name when loaded from the catalog
        self.model = pin.Model(model)
        parent_id = _frame_id(self.model, end_effector, name)
        self.end_effector_frame = end_effector
        self.ee_offset = np.asarray(ee_offset, dtype=float)
        parent = self.model.frames[parent_id]
        placement = parent.placement * pin.SE3(np.eye(3), self.ee_offset)
        self._ee_id = self.model.addFrame(
            pin.Frame(_EE_FRAME, parent.parentJoint, parent_id, placement, pin.FrameType.OP_FRAME)
        )
        self.data = self.model.createData()
        self.task_axes = tuple(int(a) for a in task_axes)
        self.m = len(self.task_axes)
        self.coulomb_width = float(coulomb_width)
        self._build_joint_maps()

    # ------------------------------------------------------------------ structure
    def _build_joint_maps(self):
        m = self.model
        self.n = m.nv
        self.nq = m.nq
        self.joint_names = [m.names[j] for j in range(1, m.njoints)]
        self._revolute_q, self._revolute_v, self._cont_q, self._cont_v = [], [], [], []
        for j in range(1, m.njoints):
            jm = m.joints[j]
            if jm.nq == 1 and jm.nv == 1:
                self._revolute_q.append(jm.idx_q)
                self._revolute_v.append(jm.idx_v)
            elif jm.nq == 2 and jm.nv == 1:
                self._cont_q.append(jm.idx_q)
                self._cont_v.append(jm.idx_v)
            else:
                raise RobotError(
                    f"robot {self.name}: joint {m.names[j]} ({jm.shortname()}) has nq={jm.nq}, nv={jm.nv}; "
                    "only 1-DoF (revolute, prismatic, continuous) joints are supported: lock it"
                )
        lower = np.full(self.n, -np.inf)
        upper = np.full(self.n, np.inf)
        lo, hi = m.lowerPositionLimit, m.upperPositionLimit
        for iq, iv in zip(self._revolute_q, self._revolute_v):
            if np.isfinite(lo[iq]) and np.isfinite(hi[iq]) and hi[iq] > lo[iq]:
                lower[iv], upper[iv] = lo[iq], hi[iq]
        self.lower, self.upper = lower, upper
        vel = np.array(m.velocityLimit, dtype=float)
        eff = np.array(m.effortLimit, dtype=float)
        self.velocity_limit = np.where(vel > 0, vel, np.inf)
        self.effort_limit = np.where(eff > 0, eff, np.inf)
        self.damping = np.array(m.damping, dtype=float)
        self.coulomb = np.array(m.friction, dtype=float)
        self.armature = np.array(m.armature, dtype=float)

    @property
    def reload_name(self) -> str:
        """What `load_robot` needs to load this robot again: its catalog name, else its URDF path."""
        return self.catalog_name or self.source or self.name

    def __repr__(self):
        return f"Robot({self.name!r}, n={self.n}, end_effector={self.end_effector_frame!r})"

    @property
    def gravity_vector(self) -> np.ndarray:
        """World gravity (3,) [m/s^2]."""
        return np.array(self.model.gravity.linear)

    def configuration(self, q) -> np.ndarray:
        """Pinocchio configuration (nq,) of joint coordinates q (n,)."""
        q = np.asarray(q, dtype=float)
        cfg = np.empty(self.nq)
        cfg[self._revolute_q] = q[self._revolute_v]
        if self._cont_q:
            ang = q[self._cont_v]
            cfg[self._cont_q] = np.cos(ang)
            cfg[np.add(self._cont_q, 1)] = np.sin(ang)
        return cfg

    def coordinates(self, cfg) -> np.ndarray:
        """Joint coordinates q (n,) of a Pinocchio configuration (nq,) (inverse of `configuration`)."""
        cfg = np.asarray(cfg, dtype=float)
        q = np.empty(self.n)
        q[self._revolute_v] = cfg[self._revolute_q]
        if self._cont_q:
            q[self._cont_v] = np.arctan2(cfg[np.add(self._cont_q, 1)], cfg[self._cont_q])
        return q

    # ------------------------------------------------------------------ batching
    def _states(self, *arrays):
        """Validate arrays of shape (n,) or (N, n); return 2-D copies and whether the input was 1-D."""
        out = []
        single = None
        for a in arrays:
            a = np.asarray(a, dtype=float)
            if a.ndim not in (1, 2) or a.shape[-1] != self.n:
                raise RobotError(
                    f"robot {self.name}: expected an array of shape (n,) or (N, n) with n = {self.n}, got {a.shape}"
                )
            if single is None:
                single = a.ndim == 1
            out.append(np.atleast_2d(a))
        lengths = {a.shape[0] for a in out}
        if len(lengths) > 1:
            raise RobotError(f"robot {self.name}: inputs have different numbers of samples {sorted(lengths)}")
        return out, single

    def _map(self, fn, *arrays):
        """Apply fn(cfg, *rows) per sample; stack; squeeze back for a single state."""
        arrs, single = self._states(*arrays)
        res = np.stack([fn(self.configuration(row[0]), *row[1:]) for row in zip(*arrs)])
        return res[0] if single else res

    # ------------------------------------------------------------------ dynamics
    def mass_matrix(self, q) -> np.ndarray:
        """M(q): (n, n) or (N, n, n) [kg m^2], symmetric positive definite (includes armature)."""
        model, data = self.model, self.data

        def f(cfg):
            M = pin.crba(model, data, cfg)
            return np.triu(M) + np.triu(M, 1).T

        return self._map(f, q)

    def coriolis_matrix(self, q, qd) -> np.ndarray:
        """C(q, qd): (n, n) or (N, n, n), Pinocchio's Christoffel-consistent choice (dM/dt - 2C skew)."""
        model, data = self.model, self.data
        return self._map(lambda cfg, v: pin.computeCoriolisMatrix(model, data, cfg, v).copy(), q, qd)

    def gravity(self, q) -> np.ndarray:
        """G(q): (n,) or (N, n) [N m]."""
        model, data = self.model, self.data
        return self._map(lambda cfg: pin.computeGeneralizedGravity(model, data, cfg).copy(), q)

    def friction_torque(self, qd) -> np.ndarray:
        """Joint friction D qd + F_c tanh(qd / w): same shape as qd [N m]."""
        qd = np.asarray(qd, dtype=float)
        return self.damping * qd + self.coulomb * np.tanh(qd / self.coulomb_width)

    def rigid_body_torque(self, q, qd, qdd) -> np.ndarray:
        """pin.rnea: M qdd + C qd + G (plus armature), without joint friction."""
        model, data = self.model, self.data
        return self._map(lambda cfg, v, a: pin.rnea(model, data, cfg, v, a).copy(), q, qd, qdd)

    def inverse_dynamics(self, q, qd, qdd) -> np.ndarray:
        """tau = M qdd + C qd + G + D qd + F_c tanh(qd/w): (n,) or (N, n) [N m]."""
        return self.rigid_body_torque(q, qd, qdd) + self.friction_torque(qd)

    def forward_dynamics(self, q, qd, tau) -> np.ndarray:
        """qdd = M^-1 (tau - C qd - G - D qd - F_c tanh(qd/w)) by ABA: (n,) or (N, n) [rad/s^2]."""
        model, data = self.model, self.data
        return self._map(
            lambda cfg, v, t: pin.aba(model, data, cfg, v, t - self.friction_torque(v)).copy(), q, qd, tau
        )

    def energy(self, q, qd) -> np.ndarray:
        """Kinetic plus potential energy [J]: scalar or (N,)."""
        model, data = self.model, self.data

        def f(cfg, v):
            return pin.computeKineticEnergy(model, data, cfg, v) + pin.computePotentialEnergy(model, data, cfg)

        return self._map(f, q, qd)

    # ------------------------------------------------------------------ kinematics
    def end_effector(self, q) -> np.ndarray:
        """End-effector position in the task axes: (m,) or (N, m) [m]."""
        model, data, fid, axes = self.model, self.data, self._ee_id, list(self.task_axes)

        def f(cfg):
            pin.framesForwardKinematics(model, data, cfg)
            return data.oMf[fid].translation[axes].copy()

        return self._map(f, q)

    def jacobian(self, q) -> np.ndarray:
        """Position Jacobian d x / d q of the end effector: (m, n) or (N, m, n) [m/rad]."""
        model, data, fid, axes = self.model, self.data, self._ee_id, list(self.task_axes)

        def f(cfg):
            J = pin.computeFrameJacobian(model, data, cfg, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
            return J[axes, :].copy()

        return self._map(f, q)

    # ------------------------------------------------------------------ parameters
    def inertial_parameters(self) -> np.ndarray:
        """True inertial parameters (10 n,), per link in Pinocchio order
        [m, m c_x, m c_y, m c_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz] (inertia about the joint frame)."""
        return np.concatenate(
            [np.asarray(self.model.inertias[j].toDynamicParameters()).ravel() for j in range(1, self.model.njoints)]
        )

    def random_states(self, N: int, rng: np.random.Generator, qd_scale=np.pi, qdd_scale=np.pi):
        """N random states: q uniform within limits ([-pi, pi] where unlimited), qd, qdd uniform in +-scale."""
        lo = np.where(np.isfinite(self.lower), self.lower, -np.pi)
        hi = np.where(np.isfinite(self.upper), self.upper, np.pi)
        q = rng.uniform(lo, hi, size=(N, self.n))
        qd = rng.uniform(-1, 1, size=(N, self.n)) * qd_scale
        qdd = rng.uniform(-1, 1, size=(N, self.n)) * qdd_scale
        return q, qd, qdd

    def with_payload(self, mass: float, com=None) -> "Robot":
        """A copy carrying an extra point mass [kg] on the last link, at `com` (3,) in the last joint's
        frame (default: the end-effector point)."""
        model = pin.Model(self.model)
        last = model.njoints - 1
        ee = model.frames[self._ee_id]
        if com is None:
            com = ee.placement.translation if ee.parentJoint == last else np.zeros(3)
        model.inertias[last] = model.inertias[last] + pin.Inertia(float(mass), np.asarray(com, float), np.zeros((3, 3)))
        robot = Robot.__new__(Robot)
        robot.__dict__.update(self.__dict__)
        robot.model = model
        robot.data = model.createData()
        return robot

    def describe(self) -> dict:
        """JSON-able description (name, DoF, joints, limits, friction, source)."""
        return {
            "name": self.name,
            "n": self.n,
            "joint_names": self.joint_names,
            "end_effector": self.end_effector_frame,
            "task_axes": list(self.task_axes),
            "source": self.source,
            "damping": self.damping.tolist(),
            "coulomb": self.coulomb.tolist(),
        }


def _frame_id(model: pin.Model, name: str, robot: str) -> int:
    """Id of the frame called `name`, preferring a body frame when several frames share the name."""
    ids = [i for i, f in enumerate(model.frames) if f.name == name]
    if not ids:
        frames = sorted({f.name for f in model.frames})
        raise RobotError(f"robot {robot}: unknown end-effector frame '{name}'; frames are {', '.join(frames)}")
    bodies = [i for i in ids if model.frames[i].type == pin.FrameType.BODY]
    return (bodies or ids)[-1]


def robot_names() -> list[str]:
    """Short names accepted by `load_robot`."""
    return list(CATALOG)


def _read_urdf(path: Path) -> pin.Model:
    """Pinocchio model of a URDF file, after the strict checks of :func:`check_urdf`; urdfdom's own
    messages are captured (never printed) and quoted in the error if Pinocchio fails."""
    check_urdf(path)
    with quiet_native_output() as said:
        try:
            return pin.buildModelFromUrdf(str(path))
        except (RuntimeError, ValueError) as exc:
            failure = " ".join(str(exc).split())
    detail = f"; urdfdom said: {' / '.join(said)[:200]}" if said else ""
    raise RobotError(f"{path}: Pinocchio cannot read this URDF ({failure}){detail}") from None


def _build(spec: RobotSpec, urdf: Path | None, end_effector: str | None, lock, ee_offset, gravity=None,
           catalog: bool = False) -> Robot:
    model = pin.buildModelFromXML(planar2_urdf()) if urdf is None else _read_urdf(urdf)
    lock = tuple(spec.lock if lock is None else lock)
    if lock:
        ids = []
        for jn in lock:
            if not model.existJointName(jn):
                names = [model.names[j] for j in range(1, model.njoints)]
                raise RobotError(f"cannot lock joint '{jn}': joints are {', '.join(names)}")
            ids.append(model.getJointId(jn))
        model = pin.buildReducedModel(model, ids, pin.neutral(model))
    g = spec.gravity if gravity is None else gravity
    if g is not None:
        g = np.asarray(g, dtype=float)
        if g.shape != (3,) or not np.all(np.isfinite(g)):
            raise RobotError(f"gravity must be 3 finite numbers [m/s^2], got {gravity}")
        model.gravity.linear = g
    ee = end_effector or spec.end_effector
    return Robot(
        model,
        name=spec.name,
        end_effector=ee,
        ee_offset=spec.ee_offset if ee_offset is None else ee_offset,
        task_axes=spec.task_axes,
        source=None if urdf is None else str(urdf),
        catalog_name=spec.name if catalog else None,
    )


def load_robot(name: str, *, end_effector: str | None = None, lock=None, ee_offset=None, gravity=None) -> Robot:
    """Load an arm by short name (see `robot_names()`) or URDF path.

    end_effector: frame name (default per robot; for a URDF path, the last frame of the model).
    lock: joint names to lock at zero (default per robot; none for a URDF path).
    ee_offset: (3,) point in the end-effector frame [m].
    gravity: (3,) world gravity [m/s^2] (default per robot: planar2 -y, others Pinocchio's -z).
    Raises RobotError for an unknown name, an unreadable URDF, an unknown frame or joint.
    """
    key = str(name)
    if key in CATALOG:
        spec = CATALOG[key]
        urdf = None if spec.urdf is None else example_robot_data_dir() / spec.urdf
        return _build(spec, urdf, end_effector, lock, ee_offset, gravity, catalog=True)
    path = Path(key).expanduser()
    if path.suffix.lower() == ".urdf" or path.exists():
        if not path.is_file():
            raise RobotError(f"URDF file {path} does not exist")
        default_ee = end_effector or _read_urdf(path).frames[-1].name
        spec = RobotSpec(path.stem, str(path), default_ee, f"URDF {path}")
        return _build(spec, path.resolve(), end_effector, lock, ee_offset, gravity)
    raise RobotError(f"unknown robot '{name}': expected one of {', '.join(CATALOG)} or a path to a .urdf file")
