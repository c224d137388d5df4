"""RecursiveLeastSquares with the periodic information floor (``floor_every=K`` or ``"auto"``, the
policy of the deprecated ForgettingRLS): the batch minimiser where the floor is inactive, bounded
covariance without excitation, the identify / CLI option, and checked batch input.  Named
tolerances; the references are the QR solution of the exponentially weighted problem, the floor's
fixed point and the floor-when-reached policy (``floor_every=None``)."""

from __future__ import annotations

import json
import math
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mfid.simulation import run_scenario
from mfid.errors import DatasetError, ModelError
from mfid.estimators import RecursiveLeastSquares, exponentially_weighted_lstsq, floor_period
from mfid.identification import identify
from mfid.io import read_dataset

THETA_RTOL = 1e-8  # relative 2-norm: fit theta vs the exponentially weighted least-squares minimiser
P_RTOL = 1e-8  # relative Frobenius: fit P vs the inverse weighted information matrix
FLOOR_BOUND = 1 + 1e-9  # eigenvalues of P <= lam^-K p_max times this (growth between floor steps)
RLS_DEFAULT_TOL = 1e-9  # relative: identify's torque RMSE, floor_every=50 vs the default RLS at lam = 1
RLS_FORGETTING_TOL = 0.02  # relative: a-priori RMSE, floor_every=50 vs floor_every=None, memory 1 s
PLANAR2_LOG = Path(__file__).resolve().parents[1] / "datasets" / "planar2_excite_noisy.csv.gz"


def _problem(N, n, p, seed, noise=0.01):
    rng = np.random.default_rng(seed)
    Y = rng.standard_normal((N, n, p))
    return Y, Y @ rng.standard_normal(p) + noise * rng.standard_normal((N, n))


def _rel(a, b):
    return np.linalg.norm(a - b) / np.linalg.norm(b)


def periodic(lam=None, **kwargs):
    """The periodic-floor estimator."""
    kwargs.setdefault("floor_every", "auto")
    return RecursiveLeastSquares(lam, **kwargs)


# ------------------------------------------------------------------ exactness where the floor is inactive


@pytest.mark.parametrize(
    "n, p, lam, p_max",
    [(2, 8, 1.0, None), (3, 12, 1.0, None), (2, 70, 1.0, None),  # lam = 1: no floor at all
     (2, 8, 0.95, 1e12), (3, 12, 0.98, 1e12), (2, 70, 0.98, 1e12)],  # floor ~1e-14 of P: inactive
)
def test_fit_equals_exponentially_weighted_lstsq(n, p, lam, p_max):
    """theta_N = argmin sum_k lam^(N-k) |tau_k - Y_k theta|^2 + lam^N |theta|^2 / alpha, P_N = H_N^-1."""
    Y, tau = _problem(300, n, p, seed=p + n)
    alpha = 1e2
    est = periodic(lam, alpha=alpha, p_max=p_max, floor_every=50).fit(Y, tau)
    theta_ref, P_ref = exponentially_weighted_lstsq(Y, tau, lam, P0=alpha * np.eye(p))
    assert _rel(est.theta_, theta_ref) < THETA_RTOL
    assert _rel(est.P_, P_ref) < P_RTOL
    assert est.n_samples_ == est.n_updates_ == 300 and est.updated_.all()
    assert est.n_bounded_ == (0 if lam == 1.0 else 300 // 50) and est.floor_every_ == (None if lam == 1.0 else 50)


@pytest.mark.parametrize("p", [12, 70])
def test_fit_equals_sample_by_sample_update_and_chunks(p):
    """fit, partial_fit in chunks and update per sample are the same recursion (bitwise), with the
    floor and adaptive recall acting; apriori_error_ is tau_k - Y_k theta_(k-1) (to rounding)."""
    Y, tau = _problem(300, 3, p, seed=3, noise=0.1)
    settings = dict(floor_every=5, recall_threshold=0.05)
    fit = periodic(0.97, **settings).fit(Y, tau)
    chunks = periodic(0.97, **settings).partial_fit(Y[:77], tau[:77]).partial_fit(Y[77:], tau[77:])
    online = periodic(0.97, **settings)
    errs, flags = [], []
    for Yk, tk in zip(Y, tau):
        errs.append(tk - online.predict(Yk))  # zeros before the first sample (theta0 = 0)
        flags.append(online.update(Yk, tk))
    assert 0 < fit.n_updates_ < 300 and fit.n_bounded_ > 0
    for other in (chunks, online):
        assert np.array_equal(fit.theta_, other.theta_) and np.array_equal(fit.P_, other.P_)
    assert np.array_equal(fit.updated_, flags)
    # the kernel sums Y theta in its own order: equal to numpy's product to rounding
    np.testing.assert_allclose(fit.apriori_error_, np.array(errs), rtol=0, atol=1e-12 * np.abs(tau).max())
    assert np.array_equal(chunks.apriori_error_, fit.apriori_error_[77:])
    assert fit.summary()["apriori_rmse"] == pytest.approx(np.sqrt(np.mean(fit.apriori_error_**2, axis=0)))


def test_pickle_continues_exactly():
    Y, tau = _problem(200, 2, 12, seed=4)
    whole = periodic(0.98, floor_every=30).fit(Y, tau)
    half = pickle.loads(pickle.dumps(periodic(0.98, floor_every=30).fit(Y[:90], tau[:90])))
    half.partial_fit(Y[90:], tau[90:])
    assert np.array_equal(half.theta_, whole.theta_) and np.array_equal(half.P_, whole.P_)


# ------------------------------------------------------------------ bounded covariance


@pytest.mark.parametrize("p, N", [(8, 100_000), (70, 20_000)])
@pytest.mark.parametrize("excited", [0, 2])
def test_unexcited_covariance_stays_finite_symmetric_and_bounded(p, N, excited):
    """lam = 0.95, N samples in which p - excited directions never get data: P stays finite, exactly
    symmetric, positive definite and below lam^-K p_max at every chunk end (K = 50, p_max = p alpha),
    the floor's fixed point right after each floor step being P = p_max in unexcited directions."""
    lam, K, alpha = 0.95, 50, 1.0
    rng = np.random.default_rng(p)
    Y = np.zeros((N, 2, p))
    Y[:, :, :excited] = rng.standard_normal((2, excited))  # the same few directions every sample
    tau = np.ones((N, 2))
    est = periodic(lam, alpha=alpha, floor_every=K)
    bound = lam**-K * p * alpha * FLOOR_BOUND
    chunk = 997  # not a multiple of K: the chunk ends see every phase of the floor cycle
    for s in range(0, N, chunk):
        est.partial_fit(Y[s:s + chunk], tau[s:s + chunk])
        P = est.P_
        assert np.isfinite(P).all() and np.array_equal(P, P.T)
        eig = np.linalg.eigvalsh(P)
        assert 0 < eig.min() and eig.max() <= bound
    assert est.n_bounded_ == N // K
    assert np.isclose(np.linalg.eigvalsh(est.P_)[-1], p * alpha, rtol=1e-9)  # N = 0 mod K: just floored
    if excited:
        assert np.allclose(Y[0] @ est.theta_, 1.0, atol=1e-6)


def test_without_the_floor_the_same_run_overflows():
    """The reference for the test above: lam = 0.95 without floor steps, P ~ lam^-k overflows."""
    with np.errstate(over="ignore", invalid="ignore"):
        est = periodic(0.95, alpha=1.0, p_max=np.inf).fit(np.zeros((20_000, 2, 8)), np.ones((20_000, 2)))
        assert est.n_bounded_ == 0 and not np.isfinite(est.P_).all()


# ------------------------------------------------------------------ identify / CLI


@pytest.fixture(scope="module")
def planar2_log():
    return read_dataset(PLANAR2_LOG)


def test_identify_floor_every_matches_default_rls(planar2_log):
    """identify(..., "rls", floor_every=50): at lam = 1 (the default) the floor is inactive and the
    model is the default RLS's; with memory 1 s both RLS variants predict the torque alike."""
    default = identify(planar2_log, "rls")
    periodic = identify(planar2_log, "rls", floor_every=50)
    assert periodic.info["floor_every"] == 50 and default.info["floor_every"] is None
    assert _rel(np.array(periodic.info["training_rmse"]), np.array(default.info["training_rmse"])) < RLS_DEFAULT_TOL
    assert _rel(periodic.theta, default.theta) < RLS_DEFAULT_TOL
    ref = identify(planar2_log, "rls", memory=1.0)
    fast = identify(planar2_log, "rls", memory=1.0, floor_every=50)
    assert fast.info["lam"] == ref.info["lam"] == pytest.approx(0.999)
    for key in ("apriori_rmse_after_warmup", "training_rmse"):
        assert _rel(np.array(fast.info[key]), np.array(ref.info[key])) < RLS_FORGETTING_TOL
    assert fast.info["covariance_bounded_steps"] == fast.info["samples"] // 50


def test_cli_identify_floor_every(tmp_path):
    out = tmp_path / "m.json"
    r = subprocess.run([sys.executable, "-m", "mfid", "identify", str(PLANAR2_LOG), "--method", "rls",
                        "--forgetting", "0.999", "--floor-every", "50", "--out", str(out), "--json"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    assert s["floor_every"] == 50 and s["covariance_bounded_steps"] == s["samples"] // 50
    r = subprocess.run([sys.executable, "-m", "mfid", "identify", str(PLANAR2_LOG), "--forgetting", "0.999",
                        "--floor-every", "0", "--out", str(tmp_path / "x.json")], capture_output=True, text=True)
    assert r.returncode == 2 and "--floor-every" in r.stderr and "integer >= 1" in r.stderr


# ------------------------------------------------------------------ settings, shapes, data


# the lam / memory, alpha and recall checks are rls.py's helpers (tests/test_rls.py); here their wiring
# and the settings of this class
@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(lam=1.5), r"lam .* \(0, 1\]"),
        (dict(memory=1.0), "needs the sample time dt"),
        (dict(alpha=math.inf), "alpha must be finite"),
        (dict(p_max=0.0), "p_max must be > 0"),
        (dict(theta0=[np.nan, 1.0]), "NaN"),
        (dict(recall_max_interval=0), "recall_max_interval must be"),
        *[(dict(floor_every=k), "floor_every must be None, 'auto', 'spread' or an integer") for k in (0, 2.5, True, "often")],
    ],
)
def test_bad_settings_raise(kwargs, match):
    with pytest.raises(ModelError, match=match):
        periodic(**kwargs)


def test_memory_setting_auto_floor_period_and_unknown_keyword():
    est = periodic(memory=0.05, dt=1e-3).fit(*_problem(60, 2, 8, seed=5))
    assert est.lam == pytest.approx(0.98) and est.summary()["memory_seconds"] == pytest.approx(0.05)
    assert est.floor_every == "auto" and est.floor_every_ == floor_period(8) == 50 and floor_period(308) == 100
    assert periodic().lam == 1.0  # no lam, no memory -> no forgetting (and no floor)
    assert RecursiveLeastSquares().floor_every is None  # the library default: the floor when reached
    with pytest.raises(TypeError, match="forgetting"):  # keywords are explicit
        periodic(forgetting=0.9)


@pytest.mark.parametrize("p", [5, 70])
def test_bad_batch_input_raises_with_a_message(p):
    est = periodic(0.98)
    with pytest.raises(ModelError, match=r"Y must have shape \(N, n, p\)"):
        est.fit(np.zeros((10, p)), np.zeros(10))
    with pytest.raises(ModelError, match=r"tau must have shape \(N, n\)"):
        est.fit(np.zeros((10, 2, p)), np.zeros((10, 3)))
    with pytest.raises(ModelError, match="non-empty"):
        est.fit(np.zeros((0, 2, p)), np.zeros((0, 2)))
    Y, tau = _problem(10, 2, p, seed=6)
    Y[3, 1, 2] = np.inf
    with pytest.raises(DatasetError, match="first: 3"):
        est.fit(Y, tau)
    Y[3, 1, 2] = 0.0
    est.fit(Y, tau)
    before = est.theta_.copy()
    tau_bad = tau.copy()
    tau_bad[7, 0] = np.nan
    with pytest.raises(DatasetError, match="NaN"):
        est.partial_fit(Y, tau_bad)
    assert est.n_samples_ == 10 and np.array_equal(est.theta_, before)  # the bad batch changed nothing
    with pytest.raises(ModelError, match=rf"\(n, p\) = \(2, {p + 1}\) .* \(2, {p}\) from earlier data"):
        est.partial_fit(np.ones((4, 2, p + 1)), np.ones((4, 2)))
    with pytest.raises(ModelError, match=r"\(n, p\) = \(1, "):
        est.partial_fit(np.ones((4, 1, p)), np.ones((4, 1)))
    with pytest.raises(ModelError, match=rf"\(n, p\) = \(2, {p + 1}\)"):  # the per-sample path
        est.update(np.ones((2, p + 1)), np.ones(2))
    with pytest.raises(ModelError, match=rf"p = {p}"):
        est.predict(np.ones((2, p + 1)))
    with pytest.raises(ModelError, match="the prior .* has 2 parameters"):
        periodic(0.98, theta0=np.zeros(2)).fit(np.ones((5, 2, p)), np.ones((5, 2)))


def test_first_sample_and_unfitted_state():
    est = periodic(0.98)
    for Y, tau in ((np.zeros(3), np.zeros(1)), (np.zeros((2, 3)), np.zeros(3))):  # the first sample is checked
        with pytest.raises(ModelError, match=r"Y of shape \(n, p\) and tau of shape \(n,\), got"):
            est.update(Y, tau)
    with pytest.raises(AttributeError, match="before the first sample"):
        est.theta_
    assert np.array_equal(est.predict(np.ones((4, 2, 3))), np.zeros((4, 2)))  # zeros while p is unknown
    s = est.summary()
    assert s["n_samples"] == 0 and s["floor_every"] == "auto" and s["trace_P"] is None
    warm = periodic(0.98, theta0=np.arange(3.0), alpha=2.0)
    assert np.array_equal(warm.predict(np.eye(3)), np.arange(3.0))  # the prior mean before any sample
    st = warm.kernel_state(2, 3)
    assert np.array_equal(st.theta, np.arange(3.0)) and np.array_equal(st.P_s, 2.0 * np.eye(3))
    json.dumps(periodic(0.98).fit(*_problem(20, 2, 3, seed=7)).summary())  # JSON-serialisable


def spread(lam=None, **kwargs):
    """The spread-floor estimator (the model-free controller's default policy)."""
    return RecursiveLeastSquares(lam, floor_every="spread", **kwargs)


@pytest.mark.parametrize("cls", [periodic, spread, RecursiveLeastSquares])
def test_library_estimators_plug_into_the_controller(cls):
    """ModelFreeCTC(estimator=...) takes the library RLS with any floor policy before its first
    sample (whose theta_ raises then); an explicit spread(0.98) is the default controller's
    estimator, bitwise."""
    default = run_scenario("paper-b", "mfctc", duration=0.2, jacobian_error=False).log["tau"]
    run = run_scenario("paper-b", "mfctc", duration=0.2, jacobian_error=False,
                       controller_options={"estimator": cls(0.98)})
    assert np.isfinite(run.log["tau"]).all()
    if cls is spread:
        assert np.array_equal(run.log["tau"], default)


def test_update_rejects_non_finite_sample_without_changing_the_state():
    rng = np.random.default_rng(5)
    est = periodic(0.98)
    Y, tau = rng.standard_normal((2, 6)), rng.standard_normal(2)
    est.update(Y, tau)
    theta, P = est.theta_, est.P_
    bad = Y.copy()
    bad[0, 3] = np.nan
    for args in ((bad, tau), (Y, np.array([np.inf, 0.0]))):
        with pytest.raises(DatasetError, match="NaN or inf"):
            est.update(*args)
    assert np.array_equal(est.theta_, theta) and np.array_equal(est.P_, P) and est.n_samples_ == 1
