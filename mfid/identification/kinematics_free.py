"""Kinematics-free identification: a Dataset in, a :class:`~mfid.models.DynamicsInformedModel` out
(no robot model needed).

- ``rls``: the paper's recursive least squares replayed over the log (a-priori errors reported);
- ``batch``: weighted least squares from the normal equations, subject to M(q_s) >= eps I at states
  covering the data, D >= 0 and K >= 0 (cvxpy, Clarabel; SCS fallback);
- ``batch-free-c``: C with its own parameters, symmetry of M and skew-symmetry of dM/dt - 2C imposed
  at sample states (shows what the Christoffel structure buys).

The log goes through :func:`mfid.signals.prepare` first (qdd from qd by a zero-phase Butterworth when
the dataset has none; zero-order-hold alignment; optional parallel decimation).
"""

from __future__ import annotations

import time

import numpy as np

from mfid.errors import DatasetError, ExcitationError, MfidError
from mfid.estimators.batch import LMI, ConstrainedLeastSquares, SquareRootNormalEquations, compress
from mfid.evaluation import torque_rmse
from mfid.identification.results import BatchDiagnostics, FitInfo, Preprocessing, RLSDiagnostics
from mfid.io import Dataset
from mfid.models import DynamicsInformedModel, ValidityRegion
from mfid.io.excitation_check import require_excitation
from mfid.io.units_check import require_units
from mfid.models.budget import check_parameter_budget, parameter_count
from mfid.regressors import DynamicsInformedRegressor
from mfid.regressors.free_coriolis import FreeCoriolisRegressor
from mfid.signals import QDD_CUTOFF_HZ, prepare, sample_time

__all__ = ["identify_kinematics_free", "KINEMATICS_FREE_METHODS", "linear_map", "constraint_states"]

KINEMATICS_FREE_METHODS = ("rls", "batch", "batch-free-c")


def linear_map(fn, p: int, indices) -> np.ndarray:
    """Matrix of the linear function theta -> fn(theta) (shape (...)) as (..., p).

    Parameters
    ----------
    fn : linear function of theta (p,).
    p : parameter count.
    indices : columns probed by unit vectors (other columns are zero).
    """
    e = np.zeros(p)
    first = None
    for i in indices:
        e[i] = 1.0
        val = np.asarray(fn(e))
        e[i] = 0.0
        if first is None:
            first = np.zeros(val.shape + (p,))
        first[..., i] = val
    return first


def constraint_states(q, S: int) -> np.ndarray:
    """Indices of S states spread over the log (uniform in time) plus each joint's extremes.

    Parameters
    ----------
    q : joint positions (N, n) [rad].
    S : number of evenly spaced states.
    """
    N = q.shape[0]
    idx = set(np.linspace(0, N - 1, min(S, N)).round().astype(int).tolist())
    idx.update(np.argmin(q, axis=0).tolist())
    idx.update(np.argmax(q, axis=0).tolist())
    return np.array(sorted(idx))


#: with an affine M(q) (linear basis), M >= eps I at the 2^n corners of the training box implies it on
#: the whole box (the PSD cone is convex); used up to this many joints
BOX_CORNERS_MAX_N = 8


def _box_corners(q) -> np.ndarray:
    lo, hi = q.min(axis=0), q.max(axis=0)
    bits = (np.arange(2 ** q.shape[1])[:, None] >> np.arange(q.shape[1])) & 1
    return np.where(bits == 1, hi, lo)


def _regressor_for(method, n, basis, damping, stiffness, coulomb, offset):
    cls = FreeCoriolisRegressor if method == "batch-free-c" else DynamicsInformedRegressor
    return cls(n, basis, damping=damping, stiffness=stiffness, coulomb=coulomb, offset=offset)


def _lmis(reg, q_s, eps, mass_symmetric=True):
    p = reg.p
    M_idx = range(reg.blocks["M"].start, reg.blocks["M"].stop)
    lmis = [LMI("M(q) >= eps I", linear_map(lambda th: reg.mass_matrix(th, q_s), p, M_idx), eps)]
    for name, fn in (("D", reg.damping_matrix), ("K", reg.stiffness_matrix)):
        if name in reg.blocks:
            sl = reg.blocks[name]
            lmis.append(LMI(f"{name} >= 0", linear_map(fn, p, range(sl.start, sl.stop))[None], 0.0))
    return lmis


def _square_root_statistics(reg, q, qd, qdd, tau, weights, chunk_rows: int = 2048) -> SquareRootNormalEquations:
    """The batch fits' statistics with their square root [R | z] (TSQR over chunks of ``chunk_rows`` samples, the
    memory of one chunk's regressor): the constrained fit then resolves weak directions to eps cond(Y), not
    eps cond(Y)^2, and equals the streamed fit (which merges the same roots) to rounding."""
    N = q.shape[0]
    root = np.zeros((0, reg.p + 1))
    for a in range(0, N, chunk_rows):
        part = SquareRootNormalEquations.from_data(reg.regressor(q[a:a + chunk_rows], qd[a:a + chunk_rows],
                                                                 qdd[a:a + chunk_rows]), tau[a:a + chunk_rows], weights)
        root = np.linalg.qr(np.vstack([root, part.root]), mode="r")
    return SquareRootNormalEquations.from_root(root, N, q.shape[1])


def identify_kinematics_free(
    ds: Dataset,
    method: str = "rls",
    *,
    basis: str = "linear",
    damping: bool = True,
    stiffness: bool = True,
    coulomb: bool = False,
    offset: bool = False,
    forgetting: float | None = None,
    memory: float | None = None,
    recall: float | None = None,
    recall_max_interval: int = 100,
    floor_every: int | str | None = None,
    alpha: float = 1e4,
    eps: float = 1e-6,
    n_constraint_states: int = 100,
    weights=None,
    qdd_cutoff_hz: float = QDD_CUTOFF_HZ,
    dt: float | None = None,
    decimate=None,
    allow_large: bool = False,
) -> DynamicsInformedModel:
    """Fit the dynamics-informed regressor to `ds` by `method`; returns a model whose `info` holds diagnostics.

    Parameters
    ----------
    ds : the dataset (q, qd, tau, optionally qdd; t or dt).
    method : ``"rls"``, ``"batch"`` or ``"batch-free-c"`` (``KINEMATICS_FREE_METHODS``).
    basis : ``"linear"``, ``"poly:D"`` or ``"trig:D"``: the basis phi(q) of M and G.
    damping, stiffness : include the constant D (N m s/rad) and K (N m/rad) blocks.
    coulomb, offset : include smoothed Coulomb friction and a constant torque offset per joint.
    forgetting : RLS forgetting factor lam in (0, 1] (default 1: no forgetting); or give
    memory : RLS memory dt / (1 - lam) [s].
    recall : adaptive-recall threshold on e^T S^-1 e [N^2 m^2] (update only above it).
    recall_max_interval : force an update after this many skipped samples.
    floor_every : RLS information-floor policy: None (the floor whenever trace(P) would pass its bound),
        K (every K updates, O(p^3) / K per step) or "auto" (K from the parameter count).
    alpha : initial RLS covariance P_0 = alpha I.
    eps : batch fits: M(q_s) >= eps I [kg m^2].
    n_constraint_states : batch fits: states spread over the log where the LMIs are imposed first.
    weights : per-joint weights (n,) of the normal equations (default 1).
    qdd_cutoff_hz, dt, decimate : preprocessing (:func:`mfid.signals.prepare_rows`).
    allow_large : lift the cap on the parameter count (:func:`mfid.models.budget.check_parameter_budget`:
        a p x p matrix beyond min(1 GiB, RAM / 4) is refused before anything is allocated).

    Settings, units (:func:`mfid.io.units_check.require_units`) and excitation (every joint must move:
    :func:`mfid.io.excitation_check.require_excitation`) are checked first, before anything is built.

    Raises MfidError for a bad setting (eps or alpha not a positive finite number, n_constraint_states < 1),
    DatasetError for unusable data or wrong units, ExcitationError for unexcited data (naming the joints),
    ModelError for a parameter count beyond the memory cap, SolverError.
    """
    if method not in KINEMATICS_FREE_METHODS:
        raise MfidError(f"unknown kinematics-free method {method!r}: expected one of "
                        f"{', '.join(KINEMATICS_FREE_METHODS)}")
    check_parameter_budget(
        parameter_count(ds.n, basis, variant="free-c" if method == "batch-free-c" else "christoffel",
                        damping=damping, stiffness=stiffness, coulomb=coulomb, offset=offset),
        what=f"{method} with basis {basis} on {ds.n} joints", allow_large=allow_large)
    _check_settings(eps, alpha, n_constraint_states)
    require_units(ds)
    require_excitation(ds, f"method {method}")
    q, qd, qdd, tau, notes = prepare(ds, qdd_cutoff_hz=qdd_cutoff_hz, dt=dt, decimate=decimate)
    n = q.shape[1]
    reg = _regressor_for(method, n, basis, damping, stiffness, coulomb, offset)
    t0 = time.perf_counter()
    stats = (reg.normal_equations(q, qd, qdd, tau, weights=weights) if method == "rls"
             else _square_root_statistics(reg, q, qd, qdd, tau, weights))
    _, _, rank, cond, (lam_A, V) = compress(stats)
    info = FitInfo(method=method, basis=reg.basis.spec, samples=int(q.shape[0]), parameters=reg.p, rank=rank,
                   condition_number=cond, dropped_blocks=[{"block": b, "reason": r} for b, r in reg.dropped],
                   dataset=None if ds.path is None else str(ds.path),
                   dataset_meta={k: ds.meta.get(k) for k in ("robot", "source", "controller", "seed") if k in ds.meta},
                   preprocessing=Preprocessing(**notes))
    if method == "rls":
        theta, info.rls = _fit_rls(reg, q, qd, qdd, tau, ds, forgetting, memory, recall, recall_max_interval, alpha,
                                   dt, floor_every)
    else:
        theta, info.batch = _fit_batch(reg, stats, q, qd, method, eps, n_constraint_states)
        if rank < reg.p and method == "batch":
            info.batch.unexcited_directions = reg.p - rank
    info.fit_time_s = time.perf_counter() - t0
    model = DynamicsInformedModel(reg, theta, validity=ValidityRegion.from_states(q),
                                  joint_names=ds.meta.get("joint_names"))
    info.training_rmse = torque_rmse(model, q, qd, qdd, tau).tolist()
    model.info = info.to_dict()
    return model


def _check_settings(eps, alpha, n_constraint_states) -> None:
    """MfidError for a margin eps or an initial covariance alpha that is not a positive finite number, or
    fewer than one constraint state (M >= eps I with eps <= 0 does not keep M invertible)."""
    for name, flag, value in (("eps", "--eps", eps), ("alpha", "alpha", alpha)):
        if isinstance(value, bool) or not isinstance(value, (int, float, np.number)) or not (
                np.isfinite(value) and value > 0):
            raise MfidError(f"{flag} = {value!r}: expected a positive finite number (eps is the margin of "
                            "M(q) >= eps I in kg m^2, e.g. 1e-6; alpha the initial RLS covariance, e.g. 1e4)")
    if isinstance(n_constraint_states, bool) or not isinstance(n_constraint_states, (int, np.integer)) or \
            n_constraint_states < 1:
        raise MfidError(f"n_constraint_states = {n_constraint_states!r}: expected an integer >= 1")


#: cutting-plane rounds: states of the log where M is not >= eps I join the constraint set
CUTTING_PLANE_ROUNDS = 6
#: training states (evenly spaced) on which M(q) >= eps I is checked after each round
CHECK_STATES = 3000


def _fit_batch(reg, stats, q, qd, method, eps, n_constraint_states):
    """Constrained batch fit; M(q) >= eps I imposed at spread states of the log, then at every checked
    training state that still violates it (cutting planes), until none does."""
    idx = constraint_states(q, n_constraint_states)
    check = np.linspace(0, q.shape[0] - 1, min(q.shape[0], CHECK_STATES)).round().astype(int)
    affine = reg.basis.family in ("poly", "linear") and reg.basis.degree == 1
    corners = _box_corners(q) if affine and reg.n <= BOX_CORNERS_MAX_N else np.zeros((0, reg.n))
    for rounds in range(1, CUTTING_PLANE_ROUNDS + 1):
        equalities = None
        if method == "batch-free-c":
            equalities = np.vstack([reg.symmetry_constraints(), reg.skew_constraints(q[idx], qd[idx])])
        est = ConstrainedLeastSquares().fit(stats, _lmis(reg, np.vstack([q[idx], corners]), eps), equalities)
        M = reg.mass_matrix(est.theta_, q[check])
        min_eig = np.linalg.eigvalsh(0.5 * (M + np.swapaxes(M, 1, 2)))[:, 0]
        bad = check[min_eig < eps * (1 - 1e-6) - 1e-12]
        if bad.size == 0:
            break
        worst = bad[np.argsort(min_eig[min_eig < eps * (1 - 1e-6) - 1e-12])[:50]]
        idx = np.union1d(idx, worst)
    return est.theta_, BatchDiagnostics(
        solver=est.solver_, status=est.status_, solve_time_s=est.solve_time_,
        constraint_states=int(idx.size + corners.shape[0]), cutting_plane_rounds=rounds, eps=eps,
        mass_matrix_guarantee=("M >= eps I on the whole training box (M is affine in q: imposed at its "
                               f"{corners.shape[0]} corners)") if corners.size else
        "M >= eps I at the constraint states and every checked training state",
        constraint_margins=est.margins_,
        min_eig_M_training=float(np.min(min_eig)),
        equality_residual=est.equality_residual_,
    )


def rls_estimator(forgetting, memory, step, alpha, recall, recall_max_interval, floor_every):
    """The recursive least-squares estimator of ``method="rls"`` (:class:`mfid.estimators.RecursiveLeastSquares`).

    Parameters
    ----------
    forgetting : forgetting factor lam in (0, 1], or None (from memory, or 1).
    memory : memory dt / (1 - lam) [s], or None.
    step : sample time [s] (needed with memory).
    alpha : initial covariance P_0 = alpha I.
    recall : adaptive-recall threshold [N^2 m^2] or None.
    recall_max_interval : longest run of skipped updates.
    floor_every : the information-floor policy: None (floor whenever trace(P) would pass its bound),
        K (every K updates) or "auto" (K from the parameter count).
    """
    from mfid.estimators.rls import RecursiveLeastSquares  # lazy: numba loads only for method="rls"

    return RecursiveLeastSquares(
        forgetting if memory is None else None, memory=memory, dt=step, alpha=alpha, recall_threshold=recall,
        recall_max_interval=recall_max_interval, floor_every=floor_every)


def _fit_rls(reg, q, qd, qdd, tau, ds, forgetting, memory, recall, recall_max_interval, alpha, dt, floor_every):
    _, step = sample_time(ds, dt)
    if memory is not None and step is None:
        raise DatasetError("--memory needs the sample time: the dataset has no t; give --dt")
    if forgetting is not None and memory is not None:
        raise MfidError("give either --forgetting or --memory, not both")
    rls = rls_estimator(forgetting, memory, step, alpha, recall, recall_max_interval, floor_every)
    N = q.shape[0]
    chunk = max(1, min(N, reg.default_chunk_size()))
    errs = []
    for s0 in range(0, N, chunk):
        sl = slice(s0, s0 + chunk)
        rls.partial_fit(reg.regressor(q[sl], qd[sl], qdd[sl]), tau[sl])
        errs.append(rls.apriori_error_)
    err = np.vstack(errs)
    summary = rls.summary()
    if not np.all(np.isfinite(rls.theta_)):
        raise ExcitationError("recursive least squares produced non-finite parameters: check the data scale")
    return rls.theta_, RLSDiagnostics(
        lam=rls.lam,
        memory_s=summary["memory_seconds"],
        recall_threshold=recall,
        update_fraction=rls.update_fraction_,
        apriori_rmse=np.sqrt(np.mean(err**2, axis=0)).tolist(),
        apriori_rmse_after_warmup=np.sqrt(np.mean(err[N // 10:] ** 2, axis=0)).tolist(),
        covariance_bounded_steps=rls.n_bounded_,
        floor_every=floor_every,
    )
