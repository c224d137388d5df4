"""Streamed identification: many files in, the same model object as :func:`mfid.identify` on their
concatenation out, with memory bounded by one file and one chunk.

    model = identify_streamed(["logs/*.parquet"], "wls", robot="panda", workers=2, progress=print)

Passes over the files (each on the executor, file by file):

1. *count* (only for ``physical`` with ``prior_weight="auto"`` and the kinematics-free batch fits):
   prepared rows per file, so that global row positions are known (the held-out last
   ``PRIOR_VALIDATION_FRACTION`` of the samples; the evenly spaced constraint and check states).
2. *statistics*: per file, per chunk of ``chunk_rows`` prepared rows, the TSQR factors of
   :mod:`mfid.streaming.statistics` (column scales probed per file, reconciled exactly in the merge), merged per
   file on the worker and across files here.

The parent only reads the first file's metadata; every file is prepared on the executor, the link geometry
(meshes) is read there beside the first file, and the base parameters are computed here while the workers run.
Before any estimate: the in-memory path's excitation check and, for the physical methods, its run-agreement
check, from the merged statistics (:mod:`mfid.streaming.checks`).

Then every estimator starts from the merged statistics: OLS, WLS (per-joint variances from the
residual sums of squares ``||R_j [x; -1]||^2`` at the OLS solution: the merged residual pass needs no
second read of the data, R is the data's exact compression), the LMI fit, and the kinematics-free
constrained batch fit (its LMIs at the gathered states).  Training RMSE comes from the same residual
sums at the fitted parameters.  ``rls`` is sequential and is not streamed.

Preprocessing: each file is a run prepared whole (:mod:`mfid.streaming.sources`).  Failures (a file of
another joint count, a corrupt file, a dead worker) raise before any estimate is formed: there are
no partial statistics.
"""

from __future__ import annotations

import time
from types import SimpleNamespace

import numpy as np

from mfid._blas import single_threaded_blas
from mfid.errors import DatasetError, ExcitationError, MfidError
from mfid.estimators import (
    OrdinaryLeastSquares,
    PhysicallyConsistentLeastSquares,
    WeightedLeastSquares,
    pseudo_inertia,
    select_prior_weight,
)
from mfid.estimators.batch import compress
from mfid.estimators.lmi import check_prior_weight
from mfid.estimators.prior_weight import DEFAULT_PRIOR_GRID, DEFAULT_PRIOR_TOLERANCE
from mfid.identification.kinematics_free import CHECK_STATES, _fit_batch
from mfid.identification.physical import (
    FALLBACK_PRIOR_WEIGHT,
    PHYSICAL_METHODS,
    PRIOR_VALIDATION_FRACTION,
    anchored_standard_parameters,
    check_runs,
    com_regions_for,
    fit_record,
    mass_bounds_for,
    reference_role,
    robot_for,
    with_plausibility,
)
from mfid.identification.results import FitInfo, Preprocessing
from mfid.models import DynamicsInformedModel
from mfid.models.base import ValidityRegion
from mfid.models.physical import PhysicalModel
from mfid.regressors import base_parameters
from mfid.regressors.friction import DEFAULT_FRICTION_SPEC, parse_friction
from mfid.signals import QDD_CUTOFF_HZ
from mfid.streaming.checks import RUN_AGREEMENT_MAX_RUNS, require_streamed_excitation
from mfid.streaming.executors import executor_for
from mfid.streaming.sources import expand_inputs, reference_of
from mfid.streaming.statistics import merge_all
from mfid.streaming.tasks import PROBE_ROWS, FileTask, RegressorSpec, count_file, file_statistics, regressor_of

__all__ = ["identify_streamed", "STREAMED_METHODS", "DEFAULT_CHUNK_ROWS", "PROBE_ROWS", "SampledStates"]

STREAMED_METHODS = ("ols", "wls", "physical", "batch", "batch-free-c")
#: prepared samples per chunk (a 7-DoF physical regressor chunk is then about 50 MB)
DEFAULT_CHUNK_ROWS = 8192
#: WLS: relative floor of the per-joint noise std (WeightedLeastSquares' default)
WLS_SIGMA_FLOOR = 1e-6


class SampledStates:
    """The joint positions (or velocities) of a streamed log, known only at the rows the constrained
    batch fit reads: ``shape`` (N, n), ``x[rows]`` for gathered rows, ``min``/``max``/``argmin``/
    ``argmax`` along axis 0 (first occurrence, as numpy on the concatenated log).

    Parameters
    ----------
    N, n : rows and joints of the log.  rows : {global row: (n,) values}.  lower, upper : (n,) extremes;
    argmin, argmax : (n,) their global rows.
    """

    def __init__(self, N, n, rows, lower, upper, argmin, argmax):
        self.shape = (int(N), int(n))
        self._rows, self._lo, self._hi = rows, np.asarray(lower), np.asarray(upper)
        self._amin, self._amax = np.asarray(argmin), np.asarray(argmax)

    def __getitem__(self, idx):
        idx = np.asarray(idx)
        missing = [int(i) for i in np.ravel(idx) if int(i) not in self._rows]
        if missing:
            raise MfidError(f"streamed log rows {missing[:5]} were not gathered")
        return np.array([self._rows[int(i)] for i in np.ravel(idx)]).reshape(idx.shape + (self.shape[1],))

    def min(self, axis=None, **_):
        return self._lo.copy()

    def max(self, axis=None, **_):
        return self._hi.copy()

    def argmin(self, axis=None, **_):
        return self._amin.copy()

    def argmax(self, axis=None, **_):
        return self._amax.copy()


def _physical_options(options: dict) -> dict:
    defaults = dict(friction=DEFAULT_FRICTION_SPEC, prior_weight="auto", prior_grid=DEFAULT_PRIOR_GRID,
                    prior_tolerance=DEFAULT_PRIOR_TOLERANCE, mass_bounds=None, mass_ratio=None, com_bounds="box",
                    base_states=500, seed=0, eps=1e-8, solver_options=None, check_units_against_limits=True,
                    accept_run_disagreement=False)
    return _merge_options(defaults, options, "physical")


def _batch_options(options: dict) -> dict:
    defaults = dict(basis="linear", damping=True, stiffness=True, coulomb=False, offset=False, eps=1e-6,
                    n_constraint_states=100)
    return _merge_options(defaults, options, "kinematics-free batch")


def _merge_options(defaults, options, what):
    unknown = sorted(set(options) - set(defaults))
    if unknown:
        raise TypeError(f"unknown option(s) of the streamed {what} fit: {', '.join(unknown)}")
    return {**defaults, **options}


def identify_streamed(inputs, method: str = "wls", *, robot=None, workers: int | None = None,
                      scheduler: str | None = None, client=None, executor=None,
                      chunk_rows: int = DEFAULT_CHUNK_ROWS, progress=None, qdd_cutoff_hz: float = QDD_CUTOFF_HZ,
                      dt: float | None = None, decimate=None, **options):
    """Identify one model from many log files, streamed (module docstring); the model equals
    ``mfid.identify(concatenate_runs(inputs), method, ...)`` to round-off.

    Parameters
    ----------
    inputs : files, glob patterns and directories (:func:`mfid.streaming.expand_inputs`); each file a run.
    method : ``"ols"``, ``"wls"``, ``"physical"`` (with ``robot``; options of
        :func:`mfid.identification.identify_physical`) or ``"batch"``, ``"batch-free-c"`` (options
        basis, damping, stiffness, coulomb, offset, eps, n_constraint_states of
        :func:`mfid.identification.identify_kinematics_free`).
    robot : name, URDF path or Robot (default: the first file's metadata).
    workers, scheduler, client, executor : where files are processed (:func:`executor_for`; an
        explicit executor wins).
    chunk_rows : prepared samples per chunk (peak memory per worker ~ chunk_rows * n * p * 24 bytes).
    progress : callable receiving :class:`mfid.streaming.Progress` after each file.
    qdd_cutoff_hz, dt, decimate : preprocessing, as :func:`mfid.signals.prepare`.

    The physical methods also take ``accept_run_disagreement`` (fit runs that disagree, with a warning).

    Raises DatasetError naming the file (missing, corrupt, other joint count or robot, too short) or the runs
    that disagree (:mod:`mfid.streaming.checks`), ExcitationError naming the joints that move in no file,
    WorkerError (a worker died; exit 1 at the CLI), SolverError, ModelError, MfidError
    for an unknown or sequential method, TypeError for unknown options.
    """
    if method not in STREAMED_METHODS:
        raise MfidError(f"method {method!r} cannot be streamed: expected one of {', '.join(STREAMED_METHODS)} "
                        "(rls is sequential: run it on one file)")
    if isinstance(chunk_rows, bool) or not isinstance(chunk_rows, (int, np.integer)) or chunk_rows < 1:
        raise MfidError(f"chunk_rows must be a positive integer, got {chunk_rows!r}")
    files = expand_inputs(inputs)
    prep = dict(qdd_cutoff_hz=qdd_cutoff_hz, dt=dt, decimate=decimate)
    first = reference_of(files[0])  # read, not prepared: the workers prepare every file (the parent's serial part)
    ex = executor if executor is not None else executor_for(workers, scheduler, client)
    job = SimpleNamespace(files=files, prep=prep, first=first, ex=ex, chunk_rows=int(chunk_rows), progress=progress)
    try:
        # the parent's own numerics (base parameters, merges, the fit) are small products: one BLAS thread
        # (threaded OpenBLAS made the base-parameter QR 20x slower on a loaded 2-core machine)
        if method in PHYSICAL_METHODS:
            return single_threaded_blas(_physical)(job, method, robot, _physical_options(options))
        return single_threaded_blas(_batch)(job, method, _batch_options(options))
    finally:
        if executor is None and hasattr(ex, "close"):
            ex.close()


def _tasks(job, spec, units, offsets=None, split_at=None, gather=None, geometry=False, per_run=False):
    ref = (job.first.meta, job.first.n)
    return [FileTask(path, spec, job.prep, ref, job.chunk_rows, None, None if offsets is None else int(offsets[i]),
                     split_at, gather, units, geometry and i == 0, per_run) for i, path in enumerate(job.files)]


def _excitation(job, results, method) -> None:
    """The in-memory path's excitation check on the whole log, from the files' raw summaries."""
    require_streamed_excitation([r.raw for r in results], job.first.meta, job.files, f"method {method}")


def _run_agreement(job, results, base, reg, accept):
    """The in-memory multi-run check (:func:`mfid.identification.physical.check_runs`) on the runs of every file
    (module :mod:`mfid.streaming.checks`): its RunAgreement, None for one run, or a dict saying why it was not
    tested.  Raises DatasetError naming the disagreeing runs unless ``accept``."""
    runs = sum(r.runs for r in results)
    if runs < 2:
        return None
    if results[0].run_stats is None or runs > RUN_AGREEMENT_MAX_RUNS:
        return {"tested": False, "runs": int(runs), "message": (
            f"run agreement not tested: {runs} runs (the test runs for at most {RUN_AGREEMENT_MAX_RUNS}: its cost "
            "grows faster than the cube of the run count); fit subsets of the files to test them")}
    labels, eqs = [], []
    for r in results:
        for label, st in r.run_stats:
            labels.append(r.path.name if label == "all" else f"{r.path.name}:{label}")
            eqs.append(None if st is None else st.normal_equations())
    what = str(job.files[0]) if len(job.files) == 1 else f"{len(job.files)} files"
    return check_runs(eqs, base, labels, accept, what, vary=np.arange(10 * (reg.n_links - 1), 10 * reg.n_links))


def _count(job, spec, units):
    counts = job.ex.run(count_file, _tasks(job, spec, units), [str(p) for p in job.files], job.progress, "count")
    sizes = np.array([c.samples for c in counts], dtype=int)
    return np.concatenate([[0], np.cumsum(sizes)[:-1]]), int(sizes.sum()), counts


def _statistics(job, tasks, meanwhile=None):
    return job.ex.run(file_statistics, tasks, [str(p) for p in job.files], job.progress, "statistics", meanwhile)


def _notes(job, results) -> dict:
    """Preprocessing notes of the concatenated log (as :func:`mfid.signals.prepare_rows` on it)."""
    notes = {k: v for k, v in results[0].notes.items() if k not in ("trajectories", "trajectories_dropped_too_short")}
    notes["trimmed_samples"] = int(sum(r.notes.get("trimmed_samples", 0) for r in results))
    runs = sum(r.runs for r in results)
    if runs > 1:
        notes["trajectories"] = runs
        notes["trajectories_dropped_too_short"] = int(sum(r.notes.get("trajectories_dropped_too_short", 0)
                                                          for r in results))
    return notes


def _streaming_info(job, samples, seconds) -> dict:
    return {"files": [str(p) for p in job.files], "executor": type(job.ex).__name__,
            "workers": int(getattr(job.ex, "workers", 1)), "chunk_rows": job.chunk_rows,
            "preprocessing": "each file prepared whole as one run; chunks are prepared rows",
            "samples_per_s": samples / seconds if seconds > 0 else None, "wall_s": seconds,
            "start_method": getattr(job.ex, "start_method_", None),
            "worker_cpu_s": dict(sorted(getattr(job.ex, "worker_cpu_s", {}).items()))}


def _physical(job, method, robot, o):
    t_start = time.perf_counter()
    meta = job.first.meta
    rob = robot_for(robot, meta, method)
    if rob.n != job.first.n:
        raise DatasetError(f"{job.files[0]}: robot {rob.name} has {rob.n} joints but the file has {job.first.n}")
    prior_weight = o["prior_weight"]
    if not (isinstance(prior_weight, str) and prior_weight == "auto"):
        prior_weight = check_prior_weight(prior_weight)
    spec = RegressorSpec("physical", robot=rob.reload_name, friction=o["friction"])
    reg = regressor_of(spec)
    reference = reg.true_parameters()
    physical = method == "physical"
    auto = physical and isinstance(prior_weight, str)
    selection, prior_note = None, None
    if auto and np.min(np.linalg.eigvalsh(pseudo_inertia(reference[: 10 * reg.n_links]))) <= 0:
        auto, prior_weight = False, None
        prior_note = "no prior: a URDF link has no physical inertia (pseudo-inertia not positive definite)"
    units = bool(o["check_units_against_limits"])
    offsets, split_at = None, None
    if auto:
        offsets, total, counts = _count(job, spec, units)
        _excitation(job, counts, method)
        split_at = int(round(total * (1.0 - PRIOR_VALIDATION_FRACTION)))
    # the base parameters are computed here while the workers run; the link geometry (plausibility,
    # centre-of-mass boxes, read from the meshes) on a worker beside the first file
    base = []
    results = _statistics(job, _tasks(job, spec, units, offsets, split_at, geometry=True,
                                      per_run=len(job.files) <= RUN_AGREEMENT_MAX_RUNS),
                          meanwhile=lambda: base.append(base_parameters(reg, n_states=o["base_states"], seed=o["seed"])))
    if not auto:
        _excitation(job, results, method)
    t0 = time.perf_counter()
    base = base[0]
    regions = results[0].regions
    agreement = _run_agreement(job, results, base, reg, bool(o["accept_run_disagreement"]))
    parts = [r.train for r in results if r.train is not None], [r.held for r in results if r.held is not None]
    full = merge_all(parts[0] + parts[1])
    if auto:
        train, held = (merge_all(p).normal_equations() for p in parts)
        eqs = [a + b for a, b in zip(train, held)]
    else:
        eqs = full.normal_equations()
    if method == "wls":  # Gautier's two steps, the per-joint variances from the stable residual sums
        est = WeightedLeastSquares(sigma=_wls_sigma(full, eqs, base)).fit(eqs, base)
    elif method == "ols":
        est = OrdinaryLeastSquares().fit(eqs, base)
    if not physical:
        pi = anchored_standard_parameters(base.K, est.base_parameters_, reference)
    else:
        options = dict(
            nonnegative=reg.nonnegative_indices, eps=o["eps"], prior=reference, solver_options=o["solver_options"],
            mass_bounds=mass_bounds_for(reference[0: 10 * reg.n_links: 10], o["mass_bounds"], o["mass_ratio"]),
            com_regions=com_regions_for(rob, o["com_bounds"], regions),
        )
        if auto:
            try:
                selection = select_prior_weight(PhysicallyConsistentLeastSquares(reg.n_links, **options), train,
                                                held, base, grid=o["prior_grid"], tolerance=o["prior_tolerance"])
                prior_weight = selection.weight
            except ExcitationError as exc:
                prior_weight = FALLBACK_PRIOR_WEIGHT
                prior_note = (f"fixed weight {FALLBACK_PRIOR_WEIGHT:g}: the first {100 - 100 * PRIOR_VALIDATION_FRACTION:.0f} % "
                              f"of the samples alone cannot choose it ({str(exc)[:160]}...)")
        est = PhysicallyConsistentLeastSquares(reg.n_links, prior_weight=prior_weight, **options).fit(eqs, base)
        pi = est.parameters_
    terms, armature = parse_friction(o["friction"])
    info = {
        "method": method, "robot": rob.name, "friction": list(terms) + (["armature"] if armature else []),
        "samples": int(full.N), "parameters": reg.p, "rank": base.rank,
        "condition_number": est.condition_number_, "condition_number_normalized": est.condition_number_normalized_,
        "residual_rms": np.asarray(est.residual_rms_).tolist(), "noise_sigma": np.asarray(est.sigma_).tolist(),
        "unmodelled_terms": reg.unmodelled_terms(), "fit_time_s": time.perf_counter() - t0,
        "dataset": str(job.files[0]) if len(job.files) == 1 else None, "source": meta.get("source"),
        "urdf_role": reference_role(SimpleNamespace(meta=meta)), **_notes(job, results),
    }
    if agreement is not None:
        info["run_agreement"] = agreement if isinstance(agreement, dict) else agreement.to_dict()
    base_info = fit_record(info, est, base, physical=physical, prior_weight=prior_weight, prior_note=prior_note,
                           options=options if physical else None, com_bounds=o["com_bounds"], selection=selection)
    model = PhysicalModel(rob, pi, reg.parameter_names, robot_spec={"name": rob.reload_name,
                          "end_effector": rob.end_effector_frame}, base=base_info, consistent=physical, info=info)
    with_plausibility(model, np.sqrt(full.rss(pi) / full.N), regions)
    model.info["streaming"] = _streaming_info(job, full.N, time.perf_counter() - t_start)
    return model


def _wls_sigma(full, eqs, base, floor: float = WLS_SIGMA_FLOOR) -> np.ndarray:
    """Per-joint noise std s_j = sqrt(RSS_j / (N - r / n)) [N m] at the OLS solution, RSS_j from the R
    factors (no cancellation), floored at ``floor * rms(tau_j)`` (as WeightedLeastSquares does)."""
    x = OrdinaryLeastSquares().fit(eqs, base).base_parameters_
    rss = full.rss(base.to_standard(x))
    rows = np.full(full.n, float(full.N))
    s = np.sqrt(rss / (rows - base.rank * rows / rows.sum()))
    tau_rms = np.sqrt(np.array([e.c for e in eqs]) / rows)
    s = np.maximum(s, floor * tau_rms)
    return np.where(s > 0, s, s.max()) if (s > 0).any() else np.ones_like(s)


def _batch(job, method, o):
    t_start = time.perf_counter()
    n = job.first.n
    spec = RegressorSpec(method, n=n, basis=o["basis"], flags=(o["damping"], o["stiffness"], o["coulomb"], o["offset"]))
    reg = regressor_of(spec)
    offsets, total, counts = _count(job, spec, False)
    _excitation(job, counts, method)
    S = o["n_constraint_states"]
    gather = np.union1d(np.linspace(0, total - 1, min(S, total)).round().astype(int),
                        np.linspace(0, total - 1, min(total, CHECK_STATES)).round().astype(int))
    results = _statistics(job, _tasks(job, spec, False, offsets, None, gather))
    full = merge_all([r.train for r in results if r.train is not None])
    moments = merge_all([r.moments for r in results])
    t0 = time.perf_counter()
    stats = full.pooled()  # the square root: weak directions resolved to eps cond(Y), not eps cond(Y)^2
    _, _, rank, cond, _ = compress(stats)
    q, qd = _sampled(results, total, n)
    info = FitInfo(method=method, basis=reg.basis.spec, samples=int(full.N), parameters=reg.p, rank=rank,
                   condition_number=cond, dropped_blocks=[{"block": b, "reason": r} for b, r in reg.dropped],
                   dataset=str(job.files[0]) if len(job.files) == 1 else None,
                   dataset_meta={k: job.first.meta.get(k) for k in ("robot", "source", "controller", "seed")
                                 if k in job.first.meta},
                   preprocessing=Preprocessing(**_notes(job, results)))
    theta, info.batch = _fit_batch(reg, stats, q, qd, method, o["eps"], S)
    if rank < reg.p and method == "batch":
        info.batch.unexcited_directions = reg.p - rank
    info.fit_time_s = time.perf_counter() - t0
    validity = ValidityRegion(moments.lower, moments.upper, moments.mean, moments.cov, moments.N)
    model = DynamicsInformedModel(reg, theta, validity=validity, joint_names=job.first.meta.get("joint_names"))
    info.training_rmse = np.sqrt(full.rss(theta) / full.N).tolist()
    model.info = info.to_dict()
    model.info["streaming"] = _streaming_info(job, full.N, time.perf_counter() - t_start)
    return model


def _sampled(results, total, n):
    """SampledStates of q and qd from the files' gathered rows and extremes (first occurrence wins)."""
    rows_q, rows_qd = {}, {}
    for r in results:
        for k, (qk, qdk) in r.gathered.items():
            rows_q[k], rows_qd[k] = qk, qdk
    ext = {}
    for which, sign in (("q_min", 1.0), ("q_max", -1.0)):
        best = []
        for j in range(n):
            cands = [r.__dict__[which][j] for r in results]
            v, k, qk, qdk = min(cands, key=lambda c: (sign * c[0], c[1]))
            rows_q[k], rows_qd[k] = qk, qdk
            best.append((v, k))
        ext[which] = best
    lo = [v for v, _ in ext["q_min"]]
    hi = [v for v, _ in ext["q_max"]]
    amin = [k for _, k in ext["q_min"]]
    amax = [k for _, k in ext["q_max"]]
    q = SampledStates(total, n, rows_q, lo, hi, amin, amax)
    qd = SampledStates(total, n, rows_qd, lo, hi, amin, amax)  # only rows of qd are read
    return q, qd
