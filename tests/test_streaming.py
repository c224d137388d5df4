"""mfid.streaming: streamed fits over many files equal the in-memory fit of their concatenation; chunking
and merge order do not matter; bad input fails the whole fit naming the file; executors agree."""

from __future__ import annotations

import os
import warnings
from types import SimpleNamespace

import numpy as np
import pytest

import mfid
import mfid.signals
from mfid.errors import DatasetError, MfidError
from mfid.streaming import (
    DaskExecutor,
    ProcessExecutor,
    SerialExecutor,
    WorkerError,
    chunk_statistics,
    collect_sweep,
    concatenate_runs,
    expand_inputs,
    identify_streamed,
    merge_all,
    parse_seeds,
    probe_scales,
    validate_streamed,
)
from _streaming_bench import bench


#: streamed vs in-memory: both reduce the same rows; only the order of the floating-point sums differs
EQUAL_RTOL = 1e-10
#: the conic fits (LMI, constrained batch) refine the solver's point to the exact optimum: round-off again
CONIC_RTOL = 1e-10


@pytest.fixture(scope="module")
def planar_logs(tmp_path_factory):
    robot = mfid.load_robot("planar2")
    folder = tmp_path_factory.mktemp("planar")
    return robot, bench.write_logs(robot, folder, 3, 2500)


@pytest.mark.parametrize("method", ["ols", "wls"])
def test_streamed_least_squares_equal_in_memory(planar_logs, method):
    robot, paths = planar_logs
    ref = mfid.identify(concatenate_runs(paths), method, robot=robot)
    got = identify_streamed(paths, method, robot=robot, chunk_rows=333)
    assert bench.relative(got.parameters, ref.parameters) < EQUAL_RTOL
    assert bench.relative(got.base["covariance"], ref.base["covariance"]) < EQUAL_RTOL
    assert bench.relative(got.info["training_rmse"], ref.info["training_rmse"]) < EQUAL_RTOL
    assert got.info["samples"] == ref.info["samples"]
    assert got.info["trimmed_samples"] == ref.info["trimmed_samples"]
    assert got.info["trajectories"] == 3


def test_streamed_batch_equals_in_memory(planar_logs):
    _, paths = planar_logs
    ref = mfid.identify(concatenate_runs(paths), "batch")
    got = identify_streamed(paths, "batch", chunk_rows=500)
    assert bench.relative(got.theta, ref.theta) < CONIC_RTOL
    assert bench.relative(got.info["training_rmse"], ref.info["training_rmse"]) < EQUAL_RTOL
    assert got.info["constraint_states"] == ref.info["constraint_states"]
    np.testing.assert_allclose(got.validity.cov, ref.validity.cov, rtol=1e-12, atol=1e-15)


def test_streamed_physical_equals_in_memory(planar_logs):
    robot, paths = planar_logs
    opts = dict(robot=robot, prior_weight=1e-3)
    ref = mfid.identify(concatenate_runs(paths), "physical", **opts)
    got = identify_streamed(paths, "physical", chunk_rows=400, **opts)
    K = np.asarray(ref.base["K"])
    assert bench.relative(K @ got.parameters, K @ ref.parameters) < CONIC_RTOL
    assert bench.relative(got.parameters, ref.parameters) < CONIC_RTOL  # the prior fixes the rest (planar arm)
    assert got.info["status"] == "optimal"


def test_chunks_do_not_change_the_statistics(planar_logs):
    robot, paths = planar_logs
    one = identify_streamed(paths[:1], "wls", robot=robot, chunk_rows=10**6)
    many = identify_streamed(paths[:1], "wls", robot=robot, chunk_rows=37)
    assert bench.relative(many.parameters, one.parameters) < EQUAL_RTOL
    assert bench.relative(many.info["noise_sigma"], one.info["noise_sigma"]) < EQUAL_RTOL


@pytest.mark.parametrize("method", ["batch", "batch-free-c"])
def test_one_file_in_many_chunks_equals_one_chunk_constrained_batch(planar_logs, method):
    """One 2.5-s planar2 run excites some directions at 1e-9 of the strongest (cond(Y) 4e4): the constrained
    batch fit works from the SVD of the TSQR factor (eps cond(Y), not eps cond(Y)^2) and refines to the exact
    optimum, so 101-row chunks and one chunk give theta to round-off (was 1e-8 through normal equations)."""
    _, paths = planar_logs
    one = identify_streamed(paths[:1], method, chunk_rows=10**7)
    many = identify_streamed(paths[:1], method, chunk_rows=101)
    assert one.info["condition_number"] > 5e3  # the ill-conditioned case this guards
    assert bench.relative(many.theta, one.theta) < CONIC_RTOL


def test_square_root_statistics_resolve_weak_directions():
    """Known answer: tau = Y theta exactly with cond(Y) = 1e6.  From the root (SVD of R) theta is recovered to
    eps cond(Y); from the normal equations A = Y^T Y (cond 1e12) to about eps cond(Y)^2."""
    from mfid.estimators.batch import SquareRootNormalEquations, least_squares
    from mfid.regressors import NormalEquations

    rng = np.random.default_rng(3)
    U, _ = np.linalg.qr(rng.normal(size=(400, 6)))
    V, _ = np.linalg.qr(rng.normal(size=(6, 6)))
    Y = U @ np.diag(np.logspace(0, -6, 6)) @ V.T
    theta = rng.normal(size=6)
    tau = Y @ theta
    root = np.linalg.qr(np.column_stack([Y, tau]), mode="r")
    st = SquareRootNormalEquations.from_root(root, 400, 1)
    gram = NormalEquations(Y.T @ Y, Y.T @ tau, float(tau @ tau), 400, 1)
    assert bench.relative(least_squares(st, rtol=1e-14), theta) < 1e-9
    assert bench.relative(least_squares(gram, rtol=1e-14), theta) > 1e-7
    np.testing.assert_allclose(st.A, gram.A, rtol=1e-12, atol=1e-15)
    chunked = SquareRootNormalEquations.from_data(Y[:, None, :], tau[:, None], chunk_rows=37)  # TSQR, in memory
    assert bench.relative(least_squares(chunked, rtol=1e-14), theta) < 1e-9
    assert st.rss(theta) < 1e-20 and abs(st.rss(np.zeros(6)) - tau @ tau) < 1e-12 * (tau @ tau)


def test_merge_is_associative_and_rss_is_the_residual():
    rng = np.random.default_rng(1)
    Y, tau = rng.normal(size=(300, 2, 5)), rng.normal(size=(300, 2))
    s = probe_scales(Y)
    parts = [chunk_statistics(Y[a:b], tau[a:b], s) for a, b in ((0, 3), (3, 120), (120, 300))]
    left = (parts[0] + parts[1]) + parts[2]
    right = parts[0] + (parts[1] + parts[2])
    whole = chunk_statistics(Y, tau, s)
    for st in (left, right, merge_all(parts)):
        for e, w in zip(st.normal_equations(), whole.normal_equations()):
            np.testing.assert_allclose(e.A, w.A, rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(e.b, w.b, rtol=1e-12, atol=1e-12)
    x = rng.normal(size=5)
    direct = np.sum((tau - Y @ x) ** 2, axis=0)
    np.testing.assert_allclose(left.rss(x), direct, rtol=1e-12)
    assert np.all(np.log2(s) == np.round(np.log2(s)))  # powers of two: scaling is exact
    other = chunk_statistics(Y[120:], tau[120:], s * np.ldexp(1.0, rng.integers(-3, 4, size=5)))  # its own probe
    mixed = (parts[0] + parts[1]) + other
    for e, w in zip(mixed.normal_equations(), whole.normal_equations()):
        np.testing.assert_allclose(e.A, w.A, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(mixed.rss(x), direct, rtol=1e-12)


def test_inputs_expand_globs_and_directories(planar_logs, tmp_path):
    _, paths = planar_logs
    folder = paths[0].parent
    assert expand_inputs([folder]) == sorted(paths)
    assert expand_inputs([str(folder / "run*.parquet"), paths[0]]) == sorted(paths)
    with pytest.raises(DatasetError, match="no dataset file"):
        expand_inputs([str(tmp_path / "*.parquet")])
    with pytest.raises(DatasetError, match="missing.parquet"):
        identify_streamed([paths[0], tmp_path / "missing.parquet"], "ols")


def test_other_joint_count_names_the_file(planar_logs, tmp_path):
    robot, paths = planar_logs
    bad = bench.synthetic_log(mfid.load_robot("ur5"), 1500, 7).write(tmp_path / "ur5.parquet")
    with pytest.raises(DatasetError, match=r"ur5\.parquet: 6 joints, but the first file has 2"):
        identify_streamed([*paths, bad], "ols", robot=robot)


def test_corrupt_file_among_many_names_it(planar_logs, tmp_path):
    robot, paths = planar_logs
    bad = tmp_path / "broken.parquet"
    bad.write_bytes(b"PAR1 this is not a parquet file")
    with pytest.raises(DatasetError, match="broken.parquet"):
        identify_streamed([*paths, bad], "wls", robot=robot)


def _fail(item):
    if item == 2:
        raise RuntimeError("lost")
    return item


def _bad_input(item):
    raise DatasetError("broken.parquet: not a table")


def _die(item):
    os._exit(3)


def test_killed_worker_fails_the_whole_run():
    with pytest.raises(WorkerError, match="worker process died while processing b"):
        ProcessExecutor(1).run(_die, [1], ["b"])


def test_progress_reports_every_file(planar_logs):
    robot, paths = planar_logs
    seen = []
    identify_streamed(paths, "ols", robot=robot, executor=SerialExecutor(), progress=seen.append)
    assert [p.files_done for p in seen] == [1, 2, 3]
    assert all(p.files_total == 3 for p in seen) and seen[-1].samples_per_s > 0


def test_dask_local_cluster_gives_the_serial_parameters(planar_logs):
    distributed = pytest.importorskip("dask.distributed")
    robot, paths = planar_logs
    serial = identify_streamed(paths, "wls", robot=robot)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,  # in-process comms only
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        got = identify_streamed(paths, "wls", robot=robot, client=client)
        ex = DaskExecutor(client=client)
        with pytest.raises(WorkerError, match="Dask cluster failed the task of file-b"):
            ex.run(_fail, [1, 2], ["file-a", "file-b"])
        with pytest.raises(DatasetError, match="broken"):
            ex.run(_bad_input, [1], ["x"])
    assert bench.relative(got.parameters, serial.parameters) < 1e-14
    assert got.info["streaming"]["executor"] == "DaskExecutor"


def test_sweep_writes_one_file_per_seed(tmp_path):
    assert parse_seeds("2:5") == [2, 3, 4] and parse_seeds("1,7") == [1, 7]
    with pytest.raises(MfidError, match="START:STOP"):
        parse_seeds("a:b")
    paths = collect_sweep(parse_seeds("0:2"), tmp_path, robot="planar2", duration=0.5)
    assert [p.name for p in paths] == ["seed0000.parquet", "seed0001.parquet"]
    assert [mfid.read_dataset(p).meta["seed"] for p in paths] == [0, 1]
    assert not list(tmp_path.glob("*.tmp*"))


def test_streamed_validation_equals_the_concatenated_log(planar_logs, tmp_path):
    robot, paths = planar_logs
    model = identify_streamed(paths[:2], "wls", robot=robot)
    path = model.save(tmp_path / "m.json")
    got = validate_streamed(path, paths, chunk_rows=301)
    q, qd, qdd, tau, _ = mfid.signals.prepare(concatenate_runs(paths))
    err = tau - mfid.load_model(path).inverse_dynamics(q, qd, qdd)
    np.testing.assert_allclose(got["rmse"], np.sqrt(np.mean(err**2, axis=0)), rtol=1e-12)
    np.testing.assert_allclose(got["nrmse"], np.sqrt(np.mean(err**2, axis=0)) / tau.std(axis=0), rtol=1e-9)
    assert got["samples"] == q.shape[0]


@pytest.mark.parametrize("method", ["physical", "batch"])
def test_refined_conic_fits_agree_across_chunkings(planar_logs, method):
    """The statistics of one chunk and of merged halves differ by round-off; the refined conic optima (exact
    KKT points) then agree to round-off, and refinement does not raise the objective beyond round-off."""
    from mfid.estimators import ConstrainedLeastSquares, PhysicallyConsistentLeastSquares
    from mfid.identification.kinematics_free import _lmis, constraint_states
    from mfid.identification.physical import physical_regressor_for
    from mfid.regressors import DynamicsInformedRegressor, base_parameters
    from mfid.regressors.friction import DEFAULT_FRICTION_SPEC
    from mfid.regressors.physical import sum_normal_equations
    from mfid.streaming.sources import prepare_run

    robot, paths = planar_logs
    runs = [prepare_run(p, qdd_cutoff_hz=mfid.signals.QDD_CUTOFF_HZ) for p in paths]  # three runs: active LMIs
    run = SimpleNamespace(**{k: np.concatenate([getattr(r, k) for r in runs]) for k in ("q", "qd", "qdd", "tau")})
    run.N = run.q.shape[0]
    if method == "physical":
        reg = physical_regressor_for(robot, DEFAULT_FRICTION_SPEC)
        Y = reg.regressor(run.q, run.qd, run.qdd)
    else:
        reg = DynamicsInformedRegressor(robot.n, "linear")
        Y = reg.regressor(run.q, run.qd, run.qdd)
    s, half = probe_scales(Y), run.N // 2
    whole = chunk_statistics(Y, run.tau, s)
    halves = chunk_statistics(Y[:half], run.tau[:half], s) + chunk_statistics(Y[half:], run.tau[half:], s)
    if method == "physical":
        base = base_parameters(reg, n_states=200, seed=0)
        opts = dict(nonnegative=reg.nonnegative_indices, prior=reg.true_parameters(), prior_weight=1e-3)
        fit = lambda st, refine: PhysicallyConsistentLeastSquares(reg.n_links, refine=refine, **opts).fit(  # noqa: E731
            st.normal_equations(), base)
        value = lambda est: base.K @ est.parameters_  # noqa: E731
    else:
        lmis = _lmis(reg, run.q[constraint_states(run.q, 100)], 1e-6)
        fit = lambda st, refine: ConstrainedLeastSquares(refine=refine).fit(  # noqa: E731
            sum_normal_equations(st.normal_equations()), lmis)
        value = lambda est: est.theta_  # noqa: E731
    a, b, raw = fit(whole, True), fit(halves, True), fit(whole, False)
    assert a.refined_ and b.refined_ and not raw.refined_
    if method == "batch":
        assert min(a.margins_.values()) < 1e-12  # M(q) >= eps I is active: the refinement kept it
    assert bench.relative(value(a), value(b)) < CONIC_RTOL
    assert a.objective_ <= raw.objective_ * (1 + 1e-9)  # objective_ itself carries c - 2 b.x + x^T A x round-off


def _constant_joint_log(robot, seed, path):
    ds = bench.synthetic_log(robot, 1500, seed)
    q, qd = ds.q.copy(), ds.qd.copy()
    q[:, 1], qd[:, 1] = 0.3, 0.0
    return mfid.io.Dataset.from_arrays(q=q, qd=qd, tau=ds.tau, t=ds.t, meta=ds.meta).write(path)


@pytest.mark.parametrize("method", ["wls", "batch"])
def test_streamed_excitation_check_refuses_as_in_memory(tmp_path, method):
    """A joint that moves in no file: the streamed fit refuses with the in-memory message (from the merged raw
    moments, no second read); a joint that moves in one file only is excited for the whole log."""
    from mfid.errors import ExcitationError

    robot = mfid.load_robot("planar2")
    paths = [_constant_joint_log(robot, s, tmp_path / f"c{s}.parquet") for s in range(2)]
    kw = {} if method == "batch" else {"robot": robot}
    with pytest.raises(ExcitationError) as mem:
        mfid.identify(concatenate_runs(paths), method, **kw)
    with pytest.raises(ExcitationError) as got:
        identify_streamed(paths, method, **kw)
    assert str(got.value).split(": ", 1)[1] == str(mem.value).split(": ", 1)[1]
    assert got.value.joints == mem.value.joints == [1] and "2 files" in str(got.value)
    moving = bench.write_logs(robot, tmp_path / "moving", 1, 1500)
    accept = {"accept_run_disagreement": True} if method == "wls" else {}  # the runs differ: not this test's point
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        identify_streamed([*paths, *moving], method, **kw, **accept)  # joint 2 moves in the third file: no refusal


def _payload_log(robot, seed, path, mass):
    """A synthetic run whose last link carries ``mass`` [kg] more at its joint origin (torques of the physical
    regressor's last-link columns)."""
    from mfid.identification.physical import physical_regressor_for
    from mfid.regressors.friction import DEFAULT_FRICTION_SPEC

    ds = bench.synthetic_log(robot, 2500, seed)
    reg = physical_regressor_for(robot, DEFAULT_FRICTION_SPEC)
    q, qd, qdd, _, _ = mfid.signals.prepare(ds)
    k = 10 * (reg.n_links - 1)
    dpi = np.zeros(reg.p)
    dpi[k], dpi[k + 1], dpi[k + 4], dpi[k + 6], dpi[k + 9] = mass, 0.1 * mass, 0.02 * mass, 0.02 * mass, 0.02 * mass
    qdd_raw = np.gradient(ds.qd, ds.t, axis=0)
    tau = ds.tau + reg.regressor(ds.q, ds.qd, qdd_raw) @ dpi
    return mfid.io.Dataset.from_arrays(q=ds.q, qd=ds.qd, tau=tau, t=ds.t, meta=ds.meta).write(path)


def test_streamed_run_agreement_refuses_as_in_memory(tmp_path):
    robot = mfid.load_robot("planar2")
    paths = [_payload_log(robot, s, tmp_path / f"run{s}.parquet", 0.0 if s < 2 else 1.0) for s in range(3)]
    with pytest.raises(DatasetError, match="runs disagree"):
        mfid.identify(concatenate_runs(paths), "wls", robot=robot)
    with pytest.raises(DatasetError, match=r"3 files: the runs disagree: run 'run2\.parquet'"):
        identify_streamed(paths, "wls", robot=robot)
    with pytest.warns(UserWarning, match="runs disagree"):
        ref = mfid.identify(concatenate_runs(paths), "wls", robot=robot, accept_run_disagreement=True)
    with pytest.warns(UserWarning, match="runs disagree"):
        got = identify_streamed(paths, "wls", robot=robot, accept_run_disagreement=True)
    a, b = got.info["run_agreement"], ref.info["run_agreement"]
    assert a["groups"] == [["run0.parquet", "run1.parquet"], ["run2.parquet"]] and b["groups"] == [["0", "1"], ["2"]]
    np.testing.assert_allclose([a["statistic"], a["excess"]], [b["statistic"], b["excess"]], rtol=1e-8)
    agree = identify_streamed(paths[:2], "wls", robot=robot)
    assert agree.info["run_agreement"]["agree"]
