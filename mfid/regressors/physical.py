"""Physical (known-kinematics) regressor from Pinocchio, with joint friction, and base parameters.

Model of an n-joint arm (SI units; tau in N m, q in rad)::

    tau = Y(q, qd, qdd) pi
        = Y_rb(q, qd, qdd) pi_rb + diag(qd) f_v + diag(tanh(qd / w)) f_c + f_0 [+ diag(qdd) I_a]

- ``Y_rb`` is ``pin.computeJointTorqueRegressor`` (n, 10 n): 10 standard inertial parameters per
  link in Pinocchio order ``[m, m c_x, m c_y, m c_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz]``
  (kg, kg m, kg m^2; inertia about the joint-frame origin).
- Friction columns per joint (each block optional): viscous ``f_v`` (N m s/rad), smoothed Coulomb
  ``f_c`` (N m) with width ``w = robot.coulomb_width`` (rad/s), constant offset ``f_0`` (N m), and
  rotor armature ``I_a`` (kg m^2).

Parameter vector ``pi`` (p = 10 n + n * #blocks): the link blocks ``link1 .. linkn`` first, then
one block per friction kind in the order viscous, coulomb, offset, armature (``blocks`` maps each
name to its slice).  Names: ``"link3.m"``, ``"link3.mc_x"``, ``"link3.Ixx"``, ``"fv[3]"``,
``"fc[3]"``, ``"offset[3]"``, ``"armature[3]"`` (links and joints numbered from 1).

With a transmission (:class:`mfid.robots.transmission.Transmission`, ``qm = N q``, ``tau = N^T tau_motor``)
the friction and armature blocks are on the motor side, index k = motor k, mapped through N^T::

    tau = Y_rb pi_rb + N^T [diag(qm_d) f_v + diag(tanh(qm_d / w_m)) f_c + f_0 + diag(qm_dd) I_a]

(``qm_d = N qd``, ``qm_dd = N qdd``, ``w_m`` the transmission's ``coulomb_width``), so motor 6 of a
coupled wrist puts its friction and rotor inertia into joint 5's row.  With ``estimate_gains`` the drive
gains ``K_k`` [N m/A] of every motor but the fixed one (``fixed_gain``, which removes the scale
ambiguity of ``Y pi = N^T diag(K) i``) are parameters too, block ``"gain"``, as ratios to the nominal gains
``s_k = K_k / K0_k`` (names ``"gain_ratio[k]"``, nominal 1: the columns are then nominal motor torques, scaled
like the rest of the regressor)::

    Y pi - N^T diag(K0 i) s_free = N^T e_f K_f i_f        (the right-hand side is the regression target)

:func:`base_parameters` finds the base (identifiable) parameters numerically (Gautier): pivoted
QR of regressors stacked from random states, ``W P = Q [R11 R12]``, base columns the first
``rank`` pivots, ``beta = R11^-1 R12``, so that ``Y pi = Y_b (pi_b + beta pi_d) = Y_b K pi``.

Pinocchio is imported lazily (only when a regressor is evaluated), so that importing
:mod:`mfid.regressors` stays pure numpy.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from mfid.regressors._states import check_states, check_weights
from mfid.errors import DatasetError, ModelError, RobotError
from mfid.regressors.dynamics_informed import NormalEquations
from mfid.regressors.friction import DEFAULT_FRICTION, parse_friction
from mfid._blas import single_threaded_blas

__all__ = [
    "PhysicalRegressor",
    "BaseProjection",
    "base_parameters",
    "sum_normal_equations",
    "joint_equations",
    "INERTIAL_NAMES",
]

#: Names of the 10 inertial parameters of a link, in Pinocchio order.
INERTIAL_NAMES = ("m", "mc_x", "mc_y", "mc_z", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")

_SHORT = {"viscous": "fv", "coulomb": "fc", "offset": "offset", "armature": "armature"}
_CHUNK_BYTES = 50e6


def _pin():
    import pinocchio  # lazy: keeps `import mfid.regressors` free of Pinocchio

    return pinocchio


def _joint_moments(Y, tau):
    """Per-joint (A (n, p, p), b (n, p), c (n,)) = (Y_j^T Y_j, Y_j^T tau_j, tau_j^T tau_j) of rows Y (N, n, p),
    tau (N, n), Y_j the regressor rows of joint j."""
    Yj = np.ascontiguousarray(Y.transpose(1, 0, 2))  # (n, N, p)
    return (np.einsum("jkp,jkq->jpq", Yj, Yj, optimize=True), np.einsum("jkp,kj->jp", Yj, tau),
            np.einsum("kj,kj->j", tau, tau))


def _per_joint(A, b, c, N: int) -> list[NormalEquations]:
    """One NormalEquations (n = 1) per joint from the moments of :func:`_joint_moments`, A symmetrized."""
    A = 0.5 * (A + A.transpose(0, 2, 1))
    return [NormalEquations(A[j], b[j], float(c[j]), int(N), 1) for j in range(A.shape[0])]


def joint_equations(Y, tau) -> list[NormalEquations]:
    """The per-joint statistics of :meth:`PhysicalRegressor.joint_normal_equations` from regressor rows already
    built: Y (N, n, p), tau (N, n) [N m] (e.g. the rows filtered at the regressor level,
    :mod:`mfid.identification.regressor_filtering`)."""
    Y, tau = np.asarray(Y, dtype=float), np.asarray(tau, dtype=float)
    if Y.ndim != 3 or tau.shape != Y.shape[:2]:
        raise ModelError(f"joint_equations needs Y (N, n, p) and tau (N, n), got {Y.shape} and {tau.shape}")
    return _per_joint(*_joint_moments(Y, tau), tau.shape[0])


class PhysicalRegressor:
    """``tau = Y(q, qd, qdd) pi`` for a robot with known kinematics (module docstring).

    Parameters
    ----------
    robot : :class:`mfid.robots.Robot` (its Pinocchio model gives the kinematics).
    friction : iterable of friction blocks among ``"viscous"``, ``"coulomb"``, ``"offset"``
        (default ``DEFAULT_FRICTION``: all three), a comma-separated string, or ``None``/``()``/``"none"``
        for none (parsed by :func:`mfid.regressors.friction.parse_friction`; ``"armature"`` in the list
        is the same as ``armature=True``).
    armature : add one rotor-inertia column ``qdd_j`` per joint (per motor with a transmission).
    transmission : None (joint-side friction) or a :class:`~mfid.robots.transmission.Transmission` of the
        robot's n motors: friction and armature then act on the motor side (module docstring).
    estimate_gains : with a transmission, add the drive gains of all motors but ``fixed_gain`` as
        parameters (block ``"gain"``); the regressor and normal equations then need motor currents [A].
    fixed_gain : the motor (1-based) whose gain stays at the transmission's ``drive_gains`` value.

    Attributes: ``robot``, ``n`` (joints), ``n_links`` (= n: one body per 1-DoF joint), ``p``,
    ``friction`` (tuple), ``armature``, ``coulomb_width`` (rad/s), ``blocks`` (name -> slice:
    ``"inertial"`` then the friction blocks), ``parameter_names`` (p strings),
    ``link_names`` (the Pinocchio body names, for information), ``nonnegative_indices``
    (viscous, Coulomb and armature coefficients: physically >= 0).
    Raises :class:`ModelError` for an unknown friction block, RobotError for a transmission that does not
    fit the robot, for gains to estimate without nominal ``drive_gains`` or a ``fixed_gain`` out of range.
    """

    kind = "physical"

    def __init__(self, robot, friction=DEFAULT_FRICTION, armature: bool = False, *, transmission=None,
                 estimate_gains: bool = False, fixed_gain: int = 1):
        self.robot = robot
        self.n = int(robot.n)
        model = robot.model
        if model.njoints - 1 != self.n:
            raise ModelError(
                f"robot {robot.name}: {model.njoints - 1} joints but n = {self.n} velocities; "
                "the physical regressor needs one 1-DoF joint per link"
            )
        self.n_links = self.n
        self.friction, listed_armature = parse_friction(friction)
        self.armature = bool(armature) or listed_armature
        self.transmission = None if transmission is None else _check_transmission(transmission, robot)
        self.coulomb_width = float(robot.coulomb_width if transmission is None else self.transmission.coulomb_width)
        self.estimate_gains, self.fixed_gain = _check_gains(self.transmission, estimate_gains, fixed_gain)
        n = self.n
        self.blocks = {"inertial": slice(0, 10 * n)}
        start = 10 * n
        kinds = list(self.friction) + (["armature"] if self.armature else [])
        for kind in kinds:
            self.blocks[kind] = slice(start, start + n)
            start += n
        self.gain_motors = [k for k in range(n) if k != self.fixed_gain] if self.estimate_gains else []
        if self.estimate_gains:
            self.blocks["gain"] = slice(start, start + n - 1)
            start += n - 1
        self.p = start
        names = [f"link{i + 1}.{k}" for i in range(n) for k in INERTIAL_NAMES]
        for kind in kinds:
            names += [f"{_SHORT[kind]}[{j + 1}]" for j in range(n)]
        names += [f"gain_ratio[{k + 1}]" for k in self.gain_motors]
        self.parameter_names = names
        self.link_names = [_body_name(model, j) for j in range(1, model.njoints)]
        nonneg = [
            np.arange(self.blocks[k].start, self.blocks[k].stop)
            for k in ("viscous", "coulomb", "armature", "gain")
            if k in self.blocks
        ]
        self.nonnegative_indices = np.concatenate(nonneg) if nonneg else np.zeros(0, dtype=int)

    def __repr__(self):
        drive = "" if self.transmission is None else (
            f", transmission=coupled" if self.transmission.is_coupled else ", transmission=diagonal")
        gains = f", estimate_gains (motor {self.fixed_gain + 1} fixed)" if self.estimate_gains else ""
        return (
            f"PhysicalRegressor({self.robot.name!r}, friction={self.friction}, "
            f"armature={self.armature}{drive}{gains}, p={self.p})"
        )

    @property
    def needs_currents(self) -> bool:
        """True when the regressor has drive-gain columns (they are built from motor currents)."""
        return self.estimate_gains

    # --- parameters ------------------------------------------------------------------
    def true_parameters(self) -> np.ndarray:
        """The robot's own parameters (p,): inertial parameters of its model, URDF damping as
        ``fv``, URDF friction as ``fc``, zero offsets, model armature.

        ``regressor(q, qd, qdd) @ true_parameters() == robot.inverse_dynamics(q, qd, qdd)`` when
        every nonzero friction/armature term of the robot has its block in this regressor (a
        robot with damping but no ``"viscous"`` block, say, is not represented exactly).

        With a transmission the friction and armature blocks take the transmission's motor-side values
        (viscous, coulomb, rotor_inertia) and the gain block ones (gains at their nominal ``drive_gains``); then
        ``Y pi = robot.rigid_body_torque + transmission.motor_terms`` (the joint-side URDF damping and
        friction are :meth:`unmodelled_terms`).
        """
        r, tr = self.robot, self.transmission
        parts = [np.asarray(r.inertial_parameters(), dtype=float)]
        values = _side_values(r, tr, self.n)
        if self.estimate_gains:
            values["gain"] = np.ones(len(self.gain_motors))
        for kind in self.blocks:
            if kind != "inertial":
                parts.append(np.asarray(values[kind], dtype=float))
        return np.concatenate(parts)

    def unmodelled_terms(self) -> list[str]:
        """Nonzero friction/armature terms of the robot (and of its transmission) that this regressor has
        no block for; with a transmission, every joint-side term of the robot is listed (``"joint viscous"``...)."""
        r, tr = self.robot, self.transmission
        out = []
        if tr is not None:
            for kind, vals in (("viscous", r.damping), ("coulomb", r.coulomb), ("armature", r.armature)):
                if np.any(np.asarray(vals) != 0):
                    out.append(f"joint {kind}")
        values = _side_values(r, tr, self.n)
        for kind in ("viscous", "coulomb", "armature"):
            if kind not in self.blocks and np.any(np.asarray(values[kind]) != 0):
                out.append(kind if tr is None else f"motor {kind}")
        return out

    # --- input checks ------------------------------------------------------------------
    def _check_states(self, **arrays) -> tuple[list[np.ndarray], bool]:
        """2-D float copies of the named (n,) or (N, n) arrays and whether the input was 1-D."""
        return check_states(self.n, **arrays)

    # --- regressor -----------------------------------------------------------------------
    def regressor(self, q, qd, qdd, currents=None) -> np.ndarray:
        """Y with ``tau = Y pi``: (n, p) for one state (n,), (N, n, p) for (N, n).

        q in rad (joint angles, also for continuous joints), qd in rad/s, qdd in rad/s^2; currents
        (n,) or (N, n) [A], motor k in column k: needed (only) for the drive-gain columns.
        Raises ModelError on wrong shapes, DatasetError on NaN/inf or missing currents.
        """
        (q, qd, qdd), single = self._check_states(q=q, qd=qd, qdd=qdd)
        cur = self._currents(currents, q.shape[0])
        Y = self._regressor_batch(q, qd, qdd, cur)
        return Y[0] if single else Y

    def target(self, tau=None, currents=None) -> np.ndarray:
        """The regression target (N, n) [N m] of ``Y pi = target``: ``tau`` itself, or with gains to estimate
        the fixed motor's torque ``N^T e_f K_f i_f`` from the currents (N, n) [A] (tau must then be None).
        Raises DatasetError for missing currents, or for both a torque and gains to estimate."""
        if not self.estimate_gains:
            if tau is None:
                raise DatasetError("no joint torques: give tau, or motor currents with a transmission that has "
                                   "drive_gains")
            return np.atleast_2d(np.asarray(tau, dtype=float))
        if tau is not None:
            raise DatasetError("estimate_gains fits the drive gains from currents: give currents, not tau")
        (cur,), _ = self._check_states(currents=self._currents(currents, None))
        tr, f = self.transmission, self.fixed_gain
        return np.outer(cur[:, f] * tr.drive_gains[f], tr.motor_from_joint[f])

    def _currents(self, currents, N):
        if not self.estimate_gains:
            return None
        if currents is None:
            raise DatasetError("the drive-gain columns need motor currents [A] (dataset columns current_1..current_n); "
                               "without currents, fit torques with estimate_gains=False")
        if N is None:
            return currents
        (cur,), _ = self._check_states(currents=currents)
        if cur.shape[0] != N:
            raise ModelError(f"currents have {cur.shape[0]} samples, the states {N}")
        return cur

    def _regressor_batch(self, q, qd, qdd, currents=None) -> np.ndarray:
        pin = _pin()
        robot, model, data = self.robot, self.robot.model, self.robot.data
        N, n = q.shape
        Y = np.zeros((N, n, self.p))
        nr = 10 * n
        for k in range(N):
            Y[k, :, :nr] = pin.computeJointTorqueRegressor(model, data, robot.configuration(q[k]), qd[k], qdd[k])
        idx = np.arange(n)
        tr = self.transmission
        vel, acc = (qd, qdd) if tr is None else (tr.motor_velocity(qd), tr.motor_velocity(qdd))
        columns = {
            "viscous": lambda: vel,
            "coulomb": lambda: np.tanh(vel / self.coulomb_width),
            "offset": lambda: np.ones_like(vel),
            "armature": lambda: acc,
        }
        for kind, sl in self.blocks.items():
            if kind in ("inertial", "gain"):
                continue
            if tr is None:
                Y[:, idx, sl.start + idx] = columns[kind]()
            else:  # row i (joint), column k (motor): N[k, i] c_k
                Y[:, :, sl] = columns[kind]()[:, None, :] * tr.motor_from_joint.T[None, :, :]
        if self.estimate_gains:
            k = self.gain_motors
            nominal_motor_torque = currents[:, k] * tr.drive_gains[k]  # (N, n - 1) [N m]
            Y[:, :, self.blocks["gain"]] = -nominal_motor_torque[:, None, :] * tr.motor_from_joint.T[None, :, k]
        return Y

    def torque(self, parameters, q, qd, qdd, currents=None) -> np.ndarray:
        """``tau = Y(q, qd, qdd) pi`` (N m): (n,) or (N, n) for parameters pi (p,) (with gains to estimate:
        the joint torque minus the free motors' share, ``Y pi = target``)."""
        pi = np.asarray(parameters, dtype=float)
        if pi.shape != (self.p,):
            raise ModelError(f"parameters have shape {pi.shape}, expected ({self.p},)")
        return self.regressor(q, qd, qdd, currents) @ pi

    # --- normal equations ----------------------------------------------------------------
    def default_chunk_size(self) -> int:
        """Samples per chunk in :meth:`normal_equations` so a chunk's arrays are about 50 MB."""
        return max(1, int(_CHUNK_BYTES // (8 * self.n * self.p * 2)))

    @single_threaded_blas
    def joint_normal_equations(
        self, q, qd, qdd, tau, weights=None, *, chunk_size: int | None = None, currents=None
    ) -> list[NormalEquations]:
        """Per-joint least-squares statistics, one :class:`NormalEquations` per joint j::

            A_j = sum_k w_kj Y_kj^T Y_kj  (p, p),  b_j = sum_k w_kj Y_kj^T tau_kj,  c_j = sum_k w_kj tau_kj^2

        with ``Y_kj`` row j of the regressor at sample k; each entry has ``N`` samples and
        ``n = 1``.  Their sum is :meth:`normal_equations`; weighted least squares (Gautier) needs
        them separately.  q, qd, qdd, tau: (N, n) (rad, rad/s, rad/s^2, N m); weights: None,
        per joint (n,) or per sample and joint (N, n), finite and >= 0.  Accumulated over chunks
        of ``chunk_size`` samples (default :meth:`default_chunk_size`) so memory stays bounded.
        With gains to estimate, tau is None and currents (N, n) [A] give the target (:meth:`target`).
        """
        tau = self.target(tau, currents)
        (q, qd, qdd, tau), _ = self._check_states(q=q, qd=qd, qdd=qdd, tau=tau)
        cur = self._currents(currents, q.shape[0])
        N, n = q.shape
        W = check_weights(weights, N, n)
        chunk = self.default_chunk_size() if chunk_size is None else _check_chunk(chunk_size)
        p = self.p
        A = np.zeros((n, p, p))
        b = np.zeros((n, p))
        c = np.zeros(n)
        for s0 in range(0, N, chunk):
            sl = slice(s0, min(N, s0 + chunk))
            Y = self._regressor_batch(q[sl], qd[sl], qdd[sl], None if cur is None else cur[sl])  # (Nc, n, p)
            t = tau[sl]
            if W is not None:
                r = np.sqrt(W[sl])
                Y, t = Y * r[:, :, None], t * r
            dA, db, dc = _joint_moments(Y, t)
            A += dA
            b += db
            c += dc
        return _per_joint(A, b, c, N)

    def normal_equations(
        self, q, qd, qdd, tau, weights=None, *, chunk_size: int | None = None, currents=None
    ) -> NormalEquations:
        """Total statistics ``A = Y^T W Y``, ``b = Y^T W tau``, ``c = tau^T W tau`` over all joints
        (the sum of :meth:`joint_normal_equations`; same arguments)."""
        eqs = self.joint_normal_equations(q, qd, qdd, tau, weights, chunk_size=chunk_size, currents=currents)
        return sum_normal_equations(eqs)


def sum_normal_equations(eqs) -> NormalEquations:
    """Pool per-joint statistics into one :class:`NormalEquations` (A, b, c add; n = #joints).

    eqs : iterable of NormalEquations with the same p and N (sample count taken from the first)."""
    eqs = list(eqs)
    A = np.sum([e.A for e in eqs], axis=0)
    b = np.sum([e.b for e in eqs], axis=0)
    c = float(sum(e.c for e in eqs))
    return NormalEquations(A, b, c, eqs[0].N, sum(e.n for e in eqs))


# ---------------------------------------------------------------------------------------------
# base parameters
# ---------------------------------------------------------------------------------------------


@dataclasses.dataclass
class BaseProjection:
    """Base (identifiable) parameters of a regressor: ``Y pi = Y_b (K pi)``.

    rank : number of base parameters r.
    base_indices : (r,) standard-parameter indices whose columns form ``Y_b = Y[..., base_indices]``.
    dependent_indices : (p - r,) the other columns (in the span of the base ones, or zero).
    K : (r, p) base parameters ``pi_b = K pi``; ``K[:, base_indices] = I``,
        ``K[:, dependent_indices] = beta``.
    beta : (r, p - r) ``Y_d = Y_b beta``.
    names : (r,) symbolic meaning of each base parameter, e.g. ``"link2.Izz + 0.425*link3.m"``.
    parameter_names : (p,) names of the standard parameters.
    r_diag : (min(rows, p),) ``|R_ii|`` of the pivoted QR, in pivot order (the rank gap).
    rtol : relative tolerance used for the rank.
    """

    rank: int
    base_indices: np.ndarray
    dependent_indices: np.ndarray
    K: np.ndarray
    beta: np.ndarray
    names: list
    parameter_names: list
    r_diag: np.ndarray
    rtol: float

    @property
    def p(self) -> int:
        """Number of standard parameters."""
        return self.K.shape[1]

    def to_base(self, parameters) -> np.ndarray:
        """Base parameters ``K pi``: (..., p) -> (..., r)."""
        pi = np.asarray(parameters, dtype=float)
        if pi.shape[-1] != self.p:
            raise ModelError(f"parameters have {pi.shape[-1]} entries per vector, expected p = {self.p}")
        return pi @ self.K.T

    def to_standard(self, base) -> np.ndarray:
        """A standard vector (..., p) with these base parameters (dependent entries zero).

        It reproduces the torques, ``Y pi = Y_b base``, but is not physically meaningful.
        """
        base = np.asarray(base, dtype=float)
        if base.shape[-1] != self.rank:
            raise ModelError(f"base parameters have {base.shape[-1]} entries, expected rank = {self.rank}")
        out = np.zeros(base.shape[:-1] + (self.p,))
        out[..., self.base_indices] = base
        return out

    def restrict(self, Y) -> np.ndarray:
        """Base regressor ``Y_b = Y[..., base_indices]``: (..., p) -> (..., r)."""
        Y = np.asarray(Y, dtype=float)
        if Y.shape[-1] != self.p:
            raise ModelError(f"regressor has {Y.shape[-1]} columns, expected p = {self.p}")
        return Y[..., self.base_indices]

    def restrict_equations(self, eq: NormalEquations) -> NormalEquations:
        """Normal equations of the base regressor: ``A_b = A[base, base]``, ``b_b = b[base]``."""
        if eq.p != self.p:
            raise ModelError(f"normal equations have p = {eq.p}, expected {self.p}")
        i = self.base_indices
        return NormalEquations(eq.A[np.ix_(i, i)].copy(), eq.b[i].copy(), eq.c, eq.N, eq.n)

    def to_dict(self) -> dict:
        """JSON-able description (indices, K as nested lists, names)."""
        return {
            "rank": int(self.rank),
            "base_indices": self.base_indices.tolist(),
            "dependent_indices": self.dependent_indices.tolist(),
            "K": self.K.tolist(),
            "names": list(self.names),
            "parameter_names": list(self.parameter_names),
            "rtol": float(self.rtol),
        }


def base_parameters(
    regressor,
    n_states: int = 500,
    seed=0,
    rtol: float = 1e-8,
    *,
    name_tol: float = 1e-9,
) -> BaseProjection:
    """Base parameters by Gautier's numerical method (pivoted QR of random-state regressors).

    Stacks ``W`` (n_states * n, p) from ``regressor.regressor`` at ``robot.random_states``
    (q uniform in the limits, qd, qdd uniform in +-pi; samples are drawn, never stacked rows
    subsampled), factors ``W P = Q R`` with column pivoting, takes
    ``rank = #{|R_ii| > rtol |R_11|}``, base columns = the first ``rank`` pivots and
    ``beta = R11^-1 R12``.  Coefficients ``|beta| <= name_tol`` (relative to max(1, max |beta|))
    are set to zero (round-off; the true coefficients are kinematic lengths and signs).

    regressor : a :class:`PhysicalRegressor` (anything with ``robot``, ``p``, ``regressor`` and
        ``parameter_names``).  seed : int or ``numpy.random.Generator``.  name_tol : relative
        threshold below which a coefficient of beta is set to zero.
    Returns a :class:`BaseProjection`.  Raises ModelError for a bad n_states or rtol.
    """
    if isinstance(n_states, bool) or not isinstance(n_states, (int, np.integer)) or n_states < 1:
        raise ModelError(f"n_states must be a positive integer, got {n_states!r}")
    rtol = float(rtol)
    if not 0 < rtol < 1:
        raise ModelError(f"rtol must be in (0, 1), got {rtol!r}")
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    q, qd, qdd = regressor.robot.random_states(int(n_states), rng)
    p = regressor.p
    # drive-gain columns (built from currents): random currents make them generic, as real currents are
    extra = {"currents": rng.uniform(-1, 1, q.shape)} if getattr(regressor, "needs_currents", False) else {}
    W = np.asarray(regressor.regressor(q, qd, qdd, **extra)).reshape(-1, p)
    import scipy.linalg  # lazy: scipy.linalg is slow to import (CLI start-up)

    _, R, piv = scipy.linalg.qr(W, pivoting=True, mode="economic")
    d = np.abs(np.diag(R))
    rank = int(np.sum(d > rtol * d[0])) if d.size and d[0] > 0 else 0
    base = np.asarray(piv[:rank], dtype=int)
    dep = np.asarray(piv[rank:], dtype=int)
    if dep.size:
        beta = scipy.linalg.solve_triangular(R[:rank, :rank], R[:rank, rank:])
        scale = max(1.0, float(np.abs(beta).max(initial=0.0)))
        beta[np.abs(beta) <= name_tol * scale] = 0.0
    else:
        beta = np.zeros((rank, 0))
    # keep the base parameters in standard order (nicer tables); permute beta's rows alike
    order = np.argsort(base, kind="stable")
    base, beta = base[order], beta[order]
    dorder = np.argsort(dep, kind="stable")
    dep, beta = dep[dorder], beta[:, dorder]
    K = np.zeros((rank, p))
    K[np.arange(rank), base] = 1.0
    K[:, dep] = beta
    pnames = list(regressor.parameter_names)
    names = [_combination_name(pnames, base[i], dep, beta[i]) for i in range(rank)]
    return BaseProjection(rank, base, dep, K, beta, names, pnames, d, rtol)


def _combination_name(pnames, i, dep, coeffs) -> str:
    terms = [pnames[i]]
    for j, c in zip(dep, coeffs):
        if c == 0.0:
            continue
        sign = "-" if c < 0 else "+"
        a = abs(c)
        terms.append(f"{sign} {pnames[j]}" if abs(a - 1.0) < 1e-9 else f"{sign} {a:.6g}*{pnames[j]}")
    return " ".join(terms)


# ---------------------------------------------------------------------------------------------
# helpers
# ---------------------------------------------------------------------------------------------


def _check_transmission(transmission, robot):
    if not hasattr(transmission, "motor_from_joint"):  # duck-typed: importing mfid.robots loads Pinocchio
        raise RobotError(f"transmission must be a Transmission (mfid.robots.transmission.load_transmission reads "
                         f"files), got {type(transmission).__name__}")
    return transmission.check_robot(robot)


def _check_gains(transmission, estimate_gains, fixed_gain) -> tuple[bool, int]:
    """(estimate_gains, 0-based fixed motor); RobotError when gains cannot be estimated."""
    if not estimate_gains:
        return False, 0
    if transmission is None or transmission.drive_gains is None:
        raise RobotError("estimate_gains needs a transmission with nominal drive_gains [N m/A] (the fixed motor's "
                         "gain sets the torque scale, the others are starting values)")
    n = transmission.n
    if isinstance(fixed_gain, bool) or not isinstance(fixed_gain, (int, np.integer)) or not 1 <= fixed_gain <= n:
        raise RobotError(f"fixed_gain = {fixed_gain!r}: expected the motor number 1..{n} whose gain is held fixed")
    return True, int(fixed_gain) - 1


def _side_values(robot, transmission, n) -> dict:
    """The friction/armature values of the regressor's blocks: the robot's joint-side ones, or the
    transmission's motor-side ones."""
    if transmission is None:
        return {"viscous": robot.damping, "coulomb": robot.coulomb, "offset": np.zeros(n), "armature": robot.armature}
    return {"viscous": transmission.viscous, "coulomb": transmission.coulomb, "offset": np.zeros(n),
            "armature": transmission.rotor_inertia}


def _check_chunk(chunk_size) -> int:
    if isinstance(chunk_size, bool) or not isinstance(chunk_size, (int, np.integer)) or chunk_size < 1:
        raise ModelError(f"chunk_size must be a positive integer, got {chunk_size!r}")
    return int(chunk_size)


def _body_name(model, joint_id: int) -> str:
    """Name of the first body frame attached to joint ``joint_id`` (the joint name if none)."""
    pin = _pin()
    for f in model.frames:
        if f.parentJoint == joint_id and f.type == pin.FrameType.BODY:
            return f.name
    return model.names[joint_id]
