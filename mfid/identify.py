"""Identification pipeline: a Dataset in, a fitted model with diagnostics out.

Kinematics-free methods (no robot model needed):

- ``rls``: the paper's recursive least squares replayed over the log (a-priori errors reported);
- ``batch``: weighted least squares from the normal equations, subject to M(q_s) >= eps I at states
  covering the data, D >= 0 and K >= 0 (cvxpy, Clarabel; SCS fallback);
- ``batch-free-c``: C with its own parameters, symmetry of M and skew-symmetry of dM/dt - 2C imposed
  at sample states (shows what the Christoffel structure buys).

Datasets without ``qdd`` get accelerations from ``qd`` by a zero-phase Butterworth filter and central
differences (the filter is stated in the result); the filter's edge transients are trimmed.
"""

from __future__ import annotations

import time

import numpy as np

from mfid.errors import DatasetError, ExcitationError, MfidError
from mfid.estimators import ForgettingRLS, RecursiveLeastSquares
from mfid.estimators.batch import LMI, ConstrainedLeastSquares, compress
from mfid.io import Dataset
from mfid.io.dataset import TAU_HOLD_META
from mfid.models import DynamicsInformedModel, ValidityRegion
from mfid.regressors import DynamicsInformedRegressor
from mfid.regressors.free_coriolis import FreeCoriolisRegressor
from mfid.signals import accelerations, lowpass

__all__ = ["identify", "prepare", "KINEMATICS_FREE_METHODS", "linear_map", "constraint_states",
           "torque_rmse"]

KINEMATICS_FREE_METHODS = ("rls", "batch", "batch-free-c")
#: default low-pass cutoff for accelerations of logs without qdd [Hz]
QDD_CUTOFF_HZ = 10.0
#: trim this many filter time constants (1 / cutoff) at each end after filtering
TRIM_TIME_CONSTANTS = 4.0
#: decimate="auto" keeps a sample rate of this many times the filter cutoff
DECIMATION_BANDWIDTHS = 2.5


def _dt(ds: Dataset, dt: float | None) -> tuple[np.ndarray | None, float | None]:
    if ds.t is not None:
        steps = np.diff(ds.t)
        steps = steps[steps > 0]  # a trajectory label change may restart t
        return ds.t, float(np.median(steps)) if steps.size else None
    if dt is None:
        dt = ds.meta.get("dt")
    return None, None if dt is None else float(dt)


def prepare(ds: Dataset, *, qdd_cutoff_hz: float = QDD_CUTOFF_HZ, dt: float | None = None, decimate=None):
    """Arrays (q, qd, qdd, tau) (N, n) for identification, and notes (dict) saying how qdd was got.
    See :func:`prepare_rows`, which also returns the dataset rows kept."""
    return prepare_rows(ds, qdd_cutoff_hz=qdd_cutoff_hz, dt=dt, decimate=decimate)[:5]


def decimation_factor(decimate, step: float, cutoff_hz: float) -> int:
    """Samples per kept sample: ``"auto"`` = floor(f_s / (DECIMATION_BANDWIDTHS cutoff)), at least 1 (the
    kept rate stays above 2.5x the cutoff, so the filtered signals are not aliased); or the integer given."""
    if isinstance(decimate, str) and decimate == "auto":
        return max(1, int(1.0 / (step * DECIMATION_BANDWIDTHS * cutoff_hz) + 1e-9))  # 1e-9: t's rounding
    if isinstance(decimate, bool) or not isinstance(decimate, (int, np.integer)) or decimate < 1:
        raise MfidError(f"decimate must be None, 'auto' or an integer >= 1, got {decimate!r}")
    return int(decimate)


def prepare_rows(ds: Dataset, *, qdd_cutoff_hz: float = QDD_CUTOFF_HZ, dt: float | None = None, decimate=None):
    """(q, qd, qdd, tau, notes, rows): :func:`prepare`'s arrays and the indices (N,) of the dataset
    rows they come from.

    Uses the dataset's qdd when present.  Otherwise qdd is differentiated from qd after a zero-phase
    Butterworth (order 4) at qdd_cutoff_hz, and TRIM_TIME_CONSTANTS / cutoff seconds are dropped at
    both ends, run by run when a ``trajectory`` column labels several runs (no filter or difference
    crosses a label change; runs too short to filter are dropped and counted in the notes).  Needs
    time stamps `t`, or dt (argument or metadata) for logs without them.

    Zero-order-hold torques (metadata ``tau_hold = "zoh"``, written by ``mfid collect``: tau_k acts
    over [t_k, t_k + dt)) are aligned with the central-difference qdd, the mean acceleration over
    [t_(k-1), t_(k+1)]: tau is replaced by (tau_(k-1) + tau_k) / 2 and each run's first row dropped.
    Without it the timing offset biases the fit (planar2, noise-free: base-parameter error 1e-3,
    aligned 5e-6).

    decimate : None (default: as above), ``"auto"`` or an integer r: parallel filtering and
    decimation (Gautier): q, qd and tau all pass the same zero-phase Butterworth, qdd is
    differentiated from the filtered qd (the dataset's qdd columns are not used), and every r-th
    sample is kept ("auto": the kept rate is 2.5x the cutoff).  The filtered residuals of
    neighbouring samples are correlated, so without decimation the covariance of the fit is too
    optimistic (NEES 18-31 on simulated UR5/Panda/planar2 logs; decimated 0.9-1.4).
    """
    zoh = ds.meta.get(TAU_HOLD_META) == "zoh"
    q, qd, tau = ds.q, ds.qd, ds.tau
    runs = ds.segments()
    if zoh:
        for a, b in runs:
            tau[a + 1:b] = 0.5 * (tau[a:b - 1] + tau[a + 1:b])
    if ds.qdd is not None and decimate is None:
        rows = np.concatenate([np.arange(a + 1 if zoh else a, b) for a, b in runs])
        notes = {"qdd": ds.meta.get("qdd", "from the dataset's qdd columns"), "trimmed_samples": ds.N - rows.size}
        return (*(x[rows] for x in (q, qd, ds.qdd, tau)), _tau_note(notes, zoh), rows)
    t, step = _dt(ds, dt)
    if step is None:
        raise DatasetError(
            f"{ds.path or 'dataset'}: no {'qdd columns and no ' if ds.qdd is None else ''}time stamps: give the "
            "sample time (--dt SECONDS) so that qdd can be differentiated from qd"
        )
    r = 1 if decimate is None else decimation_factor(decimate, step, qdd_cutoff_hz)
    trim = int(np.ceil(TRIM_TIME_CONSTANTS / qdd_cutoff_hz / step))  # >= 1: row a (no tau_(a-1)) is dropped
    parts, rows, dropped, how = [], [], 0, None
    for a, b in runs:
        if b - a <= 2 * trim + 10:
            dropped += 1
            continue
        spacing = t[a:b] if t is not None else step
        acc, how = accelerations(qd[a:b], spacing, cutoff_hz=qdd_cutoff_hz)
        seg = np.arange(trim, b - a - trim, r)
        if decimate is None:
            parts.append((q[a:b][seg], qd[a:b][seg], acc[seg], tau[a:b][seg]))
        else:
            filt = [lowpass(x[a:b], step, qdd_cutoff_hz)[seg] for x in (q, qd, tau)]
            parts.append((filt[0], filt[1], acc[seg], filt[2]))
        rows.append(a + seg)
    if not parts:
        what = f"{ds.N} samples are" if len(runs) == 1 else f"all {len(runs)} trajectories are"
        raise DatasetError(f"{ds.path or 'dataset'}: {what} too few to filter and trim {trim} samples at each "
                           "end: record a longer log or raise the cutoff")
    q, qd, qdd, tau = (np.concatenate(x) for x in zip(*parts))
    rows = np.concatenate(rows)
    spanned = sum(b - a - 2 * trim for a, b in runs if b - a > 2 * trim + 10)  # kept runs, before decimation
    notes = {"qdd": how, "trimmed_samples": ds.N - spanned}
    if decimate is not None:
        notes["decimation"] = (f"parallel filtering: q, qd and tau through the same zero-phase Butterworth at "
                               f"{qdd_cutoff_hz:g} Hz, every {r}-th sample kept")
    if len(runs) > 1:
        notes["trajectories"] = len(runs)
        notes["trajectories_dropped_too_short"] = dropped
    return q, qd, qdd, tau, _tau_note(notes, zoh), rows


def _tau_note(notes: dict, zoh: bool) -> dict:
    if zoh:
        notes["tau"] = ("zero-order-hold torque aligned with the central-difference qdd: (tau_(k-1) + tau_k) / 2")
    return notes


def torque_rmse(model, q, qd, qdd, tau) -> np.ndarray:
    """Per-joint RMS of tau - model.inverse_dynamics (n,) [N m]."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        err = tau - model.inverse_dynamics(q, qd, qdd)
    return np.sqrt(np.mean(err**2, axis=0))


def linear_map(fn, p: int, indices) -> np.ndarray:
    """Matrix of the linear function theta -> fn(theta) (shape (...)) as (..., p), probing the
    unit vectors of `indices` (other columns are zero)."""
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
    """Indices of S states spread over the log (uniform in time) plus each joint's extremes."""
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


def identify(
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
    floor_every: int | None = None,
    alpha: float = 1e4,
    eps: float = 1e-6,
    n_constraint_states: int = 100,
    weights=None,
    qdd_cutoff_hz: float = QDD_CUTOFF_HZ,
    dt: float | None = None,
    decimate=None,
    **physical_kwargs,
):
    """Identify a model of the arm that produced `ds`; returns a model whose `info` holds diagnostics.

    method: "rls", "batch", "batch-free-c" (kinematics-free; `basis` "linear", "poly:D", "trig:D"),
    or a physical method ("ols", "wls", "physical") with `robot=` (see `mfid.physical`).
    forgetting (lam) or memory [s] for RLS (default lam = 1: no forgetting); recall: adaptive-recall
    threshold on e^T S^-1 e [N^2 m^2]; floor_every: None (RecursiveLeastSquares: the covariance floor on
    every step once reached) or K (ForgettingRLS: the floor every K updates, O(p^3) / K per step);
    eps: M(q_s) >= eps I [kg m^2] for the batch fits.  decimate: None, "auto" or r: parallel filtering and
    decimation of the log (:func:`prepare_rows`).
    Raises DatasetError for unusable data, ExcitationError for unexcited data, SolverError.
    """
    if method not in KINEMATICS_FREE_METHODS:
        from mfid.physical import PHYSICAL_METHODS, identify_physical

        if method in PHYSICAL_METHODS:
            return identify_physical(ds, method, qdd_cutoff_hz=qdd_cutoff_hz, dt=dt, decimate=decimate,
                                     **physical_kwargs)
        raise MfidError(f"unknown method {method!r}: expected one of "
                        f"{', '.join(KINEMATICS_FREE_METHODS + tuple(PHYSICAL_METHODS))}")
    if physical_kwargs:
        raise TypeError(f"identify() got unexpected keyword arguments {sorted(physical_kwargs)}")
    q, qd, qdd, tau, notes = prepare(ds, qdd_cutoff_hz=qdd_cutoff_hz, dt=dt, decimate=decimate)
    n = q.shape[1]
    reg = _regressor_for(method, n, basis, damping, stiffness, coulomb, offset)
    t0 = time.perf_counter()
    stats = reg.normal_equations(q, qd, qdd, tau, weights=weights)
    _, _, rank, cond, (lam_A, V) = compress(stats)
    info = {
        "method": method,
        "basis": reg.basis.spec,
        "samples": int(q.shape[0]),
        "parameters": reg.p,
        "rank": rank,
        "condition_number": cond,
        "dropped_blocks": [{"block": b, "reason": r} for b, r in reg.dropped],
        "dataset": None if ds.path is None else str(ds.path),
        "dataset_meta": {k: ds.meta.get(k) for k in ("robot", "source", "controller", "seed") if k in ds.meta},
        **notes,
    }
    if method == "rls":
        theta, extra = _fit_rls(reg, q, qd, qdd, tau, ds, forgetting, memory, recall, recall_max_interval, alpha,
                                dt, floor_every)
        info.update(extra)
    else:
        if rank < reg.p and method == "batch":
            info["unexcited_directions"] = reg.p - rank
        theta, extra = _fit_batch(reg, stats, q, qd, method, eps, n_constraint_states)
        info.update(extra)
    info["fit_time_s"] = time.perf_counter() - t0
    model = DynamicsInformedModel(reg, theta, validity=ValidityRegion.from_states(q),
                                  joint_names=ds.meta.get("joint_names"), info=info)
    model.info["training_rmse"] = torque_rmse(model, q, qd, qdd, tau).tolist()
    return model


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
    return est.theta_, {
        "solver": est.solver_, "status": est.status_, "solve_time_s": est.solve_time_,
        "constraint_states": int(idx.size + corners.shape[0]), "cutting_plane_rounds": rounds, "eps": eps,
        "mass_matrix_guarantee": ("M >= eps I on the whole training box (M is affine in q: imposed at its "
                                  f"{corners.shape[0]} corners)") if corners.size else
        "M >= eps I at the constraint states and every checked training state",
        "constraint_margins": est.margins_,
        "min_eig_M_training": float(np.min(min_eig)),
        "equality_residual": est.equality_residual_,
    }


def _fit_rls(reg, q, qd, qdd, tau, ds, forgetting, memory, recall, recall_max_interval, alpha, dt, floor_every):
    _, step = _dt(ds, dt)
    if memory is not None and step is None:
        raise DatasetError("--memory needs the sample time: the dataset has no t; give --dt")
    if forgetting is not None and memory is not None:
        raise MfidError("give either --forgetting or --memory, not both")
    periodic = {} if floor_every is None else {"floor_every": floor_every}
    rls = (ForgettingRLS if periodic else RecursiveLeastSquares)(
        forgetting if memory is None else None, memory=memory, dt=step, alpha=alpha, recall_threshold=recall,
        recall_max_interval=recall_max_interval, **periodic)
    N = q.shape[0]
    chunk = max(1, min(N, reg.default_chunk_size()))
    errs = []
    for s0 in range(0, N, chunk):
        sl = slice(s0, s0 + chunk)
        rls.partial_fit(reg.regressor(q[sl], qd[sl], qdd[sl]), tau[sl])
        errs.append(rls.apriori_error_)
    err = np.vstack(errs)
    summary = rls.summary()
    if not np.all(np.isfinite(rls.theta)):
        raise ExcitationError("recursive least squares produced non-finite parameters: check the data scale")
    return rls.theta, {
        "lam": rls.lam,
        "memory_s": summary["memory_seconds"],
        "recall_threshold": recall,
        "update_fraction": rls.update_fraction_,
        "apriori_rmse": np.sqrt(np.mean(err**2, axis=0)).tolist(),
        "apriori_rmse_after_warmup": np.sqrt(np.mean(err[N // 10:] ** 2, axis=0)).tolist(),
        "covariance_bounded_steps": rls.n_bounded_,
        "floor_every": floor_every,
    }
