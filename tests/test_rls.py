"""Recursive least squares: exactness against the batch minimiser, robustness, adaptive recall.

Named tolerances; every check compares against an independent reference (the QR solution of the
exponentially weighted problem, the true parameters of a simulated problem, or the textbook
Kalman-form update written here in plain numpy, :func:`textbook_rls`).
"""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest

from mfid.errors import DatasetError, ExcitationError, ModelError, SolverError
from mfid.estimators import (
    RecursiveLeastSquares,
    exponentially_weighted_lstsq,
    floor_period,
    lam_to_memory,
    memory_to_lam,
)
from mfid.estimators import _rls_kernels
from mfid.estimators.rls import spread_floor_rows

THETA_RTOL = 1e-6  # RLS theta vs batch minimiser (relative 2-norm)
P_RTOL = 1e-8  # RLS P vs inverse weighted information matrix (relative Frobenius); measured ~1e-13
NOISE_FREE_RTOL = 1e-8  # exact recovery from noise-free data
PACKED_TOL = 1e-9  # packed against full storage of P_s, same recursion (reassociated sums), relative to max|P|
RECALL_RMSE_RATIO = 1.2  # gated a-priori RMSE / always-update a-priori RMSE
DT = 1e-3  # 1 kHz


def _problem(N, n, p, noise, seed):
    rng = np.random.default_rng(seed)
    theta = rng.normal(size=p)
    Y = rng.normal(size=(N, n, p))
    tau = Y @ theta + noise * rng.normal(size=(N, n))
    return Y, tau, theta


def _rel(a, b):
    return np.linalg.norm(a - b) / np.linalg.norm(b)


def textbook_step(P, theta, Y, tau, lam):
    """One literal Kalman-form update (no symmetrization, no floor): (P', theta', S, e).  P' is the
    downdated covariance before the division by lam."""
    n = Y.shape[0]
    S = lam * np.eye(n) + Y @ P @ Y.T
    e = tau - Y @ theta
    K = P @ Y.T @ np.linalg.inv(S)
    return P - K @ Y @ P, theta + K @ e, S, e


def textbook_rls(Y, tau, lam, alpha=1e4, p_max=None, floor_every=None, recall_threshold=None,
                 recall_max_interval=100, recall_uncertainty=1.0):
    """The independent reference of the compiled engine: the textbook update with the same floor
    policies and recall gate, in plain numpy.  Returns (theta, P, updated (N,), a-priori errors (N, n),
    floor steps)."""
    N, n, p = Y.shape
    P, theta = alpha * np.eye(p), np.zeros(p)
    p_max = p * alpha if p_max is None else p_max
    floor_on = lam < 1.0 and math.isfinite(p_max)
    since = updates = bounded = 0
    flags, errs = [], []
    for Yk, tk in zip(Y, tau):
        P1, theta1, S, e = textbook_step(P, theta, Yk, tk, lam)
        errs.append(e)
        if recall_threshold is not None:
            since += 1
            quiet = e @ np.linalg.solve(S, e) <= recall_threshold and (
                recall_max_interval is None or since < recall_max_interval)
            if quiet and (recall_uncertainty is None or np.trace(S) - n * lam <= recall_uncertainty * n * lam):
                flags.append(False)
                continue
            since = 0
        theta, updates = theta1, updates + 1
        if floor_on and floor_every is None and np.trace(P1) > lam * p_max:
            P, bounded = np.linalg.solve(lam * np.eye(p) + (1 - lam) / p_max * P1, P1), bounded + 1
        else:
            P = P1 / lam
            if floor_on and floor_every is not None and updates % floor_every == 0:
                P, bounded = np.linalg.solve(np.eye(p) + (1 - lam**floor_every) / p_max * P, P), bounded + 1
        flags.append(True)
    return theta, P, np.array(flags), np.array(errs), bounded


# ------------------------------------------------------------------ exactness


@pytest.mark.parametrize("n", [1, 2, 3])
@pytest.mark.parametrize("lam", [1.0, 0.99, 0.95])
def test_rls_equals_exponentially_weighted_lstsq(lam, n):
    """theta_k and P_k equal the batch minimiser with the lam^k P0^-1 prior, and H_k^-1."""
    Y, tau, _ = _problem(N=300, n=n, p=8, noise=0.1, seed=11)
    rls = RecursiveLeastSquares(lam).fit(Y, tau)
    theta_ref, P_ref = exponentially_weighted_lstsq(Y, tau, lam, P0=1e4 * np.eye(8))
    assert rls.n_bounded_ == 0  # the default bound p_max = trace(P0) never acted here
    assert _rel(rls.theta_, theta_ref) < THETA_RTOL
    assert _rel(rls.P_, P_ref) < P_RTOL
    # P_ref really is the inverse of the weighted information matrix
    k = np.arange(len(Y))[::-1]
    H = np.einsum("i,ijk,ijl->kl", lam**k, Y, Y) + lam ** len(Y) * np.eye(8) / 1e4
    assert _rel(P_ref @ H, np.eye(8)) < 1e-10


def test_warm_start_and_explicit_P0_match_batch():
    Y, tau, theta = _problem(N=200, n=2, p=5, noise=0.05, seed=3)
    rng = np.random.default_rng(4)
    B = rng.normal(size=(5, 5))
    P0 = B @ B.T + 0.5 * np.eye(5)
    theta0 = theta + rng.normal(size=5)
    rls = RecursiveLeastSquares(0.98, theta0=theta0, P0=P0).fit(Y, tau)
    theta_ref, P_ref = exponentially_weighted_lstsq(Y, tau, 0.98, P0, theta0)
    assert _rel(rls.theta_, theta_ref) < THETA_RTOL
    assert _rel(rls.P_, P_ref) < P_RTOL


def test_noise_free_exact_recovery():
    """lam = 1, noise-free: theta exact once the prior's weight 1/alpha is negligible.

    The only error left is the prior's pull ``H^-1 P0^-1 theta`` ~ ``1/(alpha N)``: with the
    default alpha = 1e4 it is 5e-8 after 1000 samples (1e-8 after 5000), with alpha = 1e8 5e-12.
    """
    Y, tau, theta = _problem(N=1000, n=2, p=8, noise=0.0, seed=5)
    rls = RecursiveLeastSquares(1.0, alpha=1e8).fit(Y, tau)
    assert _rel(rls.theta_, theta) < NOISE_FREE_RTOL
    assert np.abs(rls.apriori_error_[-100:]).max() < NOISE_FREE_RTOL * np.abs(tau).max()


def test_update_predict_and_fit_agree():
    Y, tau, _ = _problem(N=150, n=2, p=6, noise=0.1, seed=6)
    online = RecursiveLeastSquares(0.97)
    assert np.array_equal(online.predict(Y[0]), np.zeros(2))  # theta starts at 0
    errs = []
    for Yk, tk in zip(Y, tau):
        errs.append(tk - online.predict(Yk))
        assert online.update(Yk, tk) is True
    batch = RecursiveLeastSquares(0.97).fit(Y, tau)
    assert np.array_equal(online.theta_, batch.theta_)
    assert np.array_equal(online.P_, batch.P_)
    np.testing.assert_allclose(np.array(errs), batch.apriori_error_, rtol=0, atol=1e-12)
    assert batch.predict(Y).shape == (150, 2)
    np.testing.assert_allclose(batch.predict(Y), Y @ batch.theta_, rtol=0, atol=1e-12)


def test_partial_fit_chunks_and_pickle_continue_exactly():
    Y, tau, _ = _problem(N=400, n=2, p=6, noise=0.1, seed=7)
    whole = RecursiveLeastSquares(0.99).fit(Y, tau)
    chunked = RecursiveLeastSquares(0.99).fit(Y[:150], tau[:150])
    clone = pickle.loads(pickle.dumps(chunked))
    chunked.partial_fit(Y[150:], tau[150:])
    clone.partial_fit(Y[150:], tau[150:])
    for est in (chunked, clone):
        assert np.array_equal(est.theta_, whole.theta_)
        assert np.array_equal(est.P_, whole.P_)
        assert est.n_samples_ == 400
        assert est.apriori_error_.shape == (250, 2)  # the last chunk
        s = est.summary()
        rmse_whole = np.sqrt((whole.apriori_error_**2).mean(axis=0))
        np.testing.assert_allclose(s["apriori_rmse"], rmse_whole, rtol=1e-12)
    s = whole.summary()
    assert s["memory_samples"] == pytest.approx(100.0)
    assert s["update_fraction"] == 1.0 and s["n_bounded"] == 0
    assert s["trace_P"] == pytest.approx(np.trace(whole.P_)) and s["cond_P"] >= 1.0


ENGINE_VS_TEXTBOOK_RTOL = 1e-8  # compiled engine vs the numpy textbook update (measured <= 1e-9)


@pytest.mark.parametrize("trial", range(8))
@pytest.mark.parametrize("floor_every", [None, 5])
def test_engine_equals_textbook_update_with_floor_and_gate(trial, floor_every):
    """The compiled step (scaled state P = sigma P_s, symmetric downdate, sparse Y P) takes the same
    decisions and values as the textbook update of :func:`textbook_rls`, with the floor (both
    policies) and the gate active."""
    rng = np.random.default_rng(100 + trial)
    n = 1 + trial % 5
    p = n + 1 + trial
    lam = [1.0, 0.99, 0.9, 0.8][trial % 4]
    Y, tau, _ = _problem(N=600, n=n, p=p, noise=0.1, seed=200 + trial)
    Y[200:400] = rng.normal(size=(n, p)) * (trial % 2)  # constant or zero: the floor acts
    Y[:, :, 0] *= rng.random((600, n)) < 0.5  # zeros in Y, as in the dynamics-informed regressor
    kw = dict(p_max=10.0 if trial % 3 else 1e3)
    if trial % 2:
        kw.update(recall_threshold=0.02 * n, recall_max_interval=7 + trial)
    engine = RecursiveLeastSquares(lam, floor_every=floor_every, **kw).fit(Y, tau)
    theta, P, flags, errs, bounded = textbook_rls(Y, tau, lam, floor_every=floor_every, **kw)
    assert engine.n_bounded_ == bounded
    assert np.array_equal(engine.updated_, flags)
    assert _rel(engine.P_, P) < ENGINE_VS_TEXTBOOK_RTOL
    assert _rel(engine.theta_, theta) < ENGINE_VS_TEXTBOOK_RTOL
    assert np.max(np.abs(engine.apriori_error_ - errs)) < ENGINE_VS_TEXTBOOK_RTOL * np.max(np.abs(errs))
    assert np.array_equal(engine.P_, engine.P_.T)  # exactly symmetric
    if lam < 1.0:
        assert engine.n_bounded_ > 0
        assert engine.floor_every_ == floor_every


# ------------------------------------------------------------------ robustness

N_STEPS = 1_000_000
GAP = (470_000, 530_000)  # 60 s at 1 kHz without excitation, in the middle
CHUNK = 5_000
N_P = (2, 6)
NOISE = 1e-3
THETA_ATOL = 2e-3  # |theta - theta_true|_inf, noise 1e-3, 20-sample memory (measured ~2e-4)


def _scenario(n_steps, gap, gap_regressor, seed=21, chunk=CHUNK):
    """Yields (start, Y, tau): random (exciting) regressors except constant ones inside `gap`."""
    n, p = N_P
    rng = np.random.default_rng(seed)
    theta = rng.normal(size=p)
    Y_gap = {"constant": rng.normal(size=(n, p)), "zero": np.zeros((n, p))}[gap_regressor]

    def chunks():
        for start in range(0, n_steps, chunk):
            Y = rng.normal(size=(chunk, n, p))
            k = np.arange(start, start + chunk)
            Y[(k >= gap[0]) & (k < gap[1])] = Y_gap
            yield start, Y, Y @ theta + NOISE * rng.normal(size=(chunk, n))

    return theta, chunks()


def _healthy(P):
    if not np.isfinite(P).all():
        return False
    try:
        np.linalg.cholesky(0.5 * (P + P.T))
    except np.linalg.LinAlgError:
        return False
    return True


def test_million_steps_with_60s_without_excitation():
    """lam = 0.95 at 1 kHz (20 ms memory); Y constant (rank 2 of 6) for 60 s in the middle."""
    theta, chunks = _scenario(N_STEPS, GAP, "constant")
    rls = RecursiveLeastSquares(0.95)
    bound = 6 * 1e4  # lambda_max(P) <= max(lambda_max(P0), p_max), default p_max = p alpha
    err_before = None
    for start, Y, tau in chunks:
        rls.partial_fit(Y, tau)
        P = rls.P_
        assert np.isfinite(P).all() and np.isfinite(rls.theta_).all()
        assert np.array_equal(P, P.T)  # exactly symmetric
        np.linalg.cholesky(P)  # positive definite (raises otherwise)
        assert np.linalg.eigvalsh(P).max() <= bound * (1 + 1e-9)
        end = start + CHUNK
        if end == GAP[0]:
            err_before = np.abs(rls.theta_ - theta).max()
            assert rls.n_bounded_ == 0  # the bound never acted while the data excited
            assert err_before < THETA_ATOL
        if end == GAP[1]:
            assert rls.n_bounded_ > 50_000  # it acted during the gap ...
            n_bounded_gap = rls.n_bounded_
        if end == GAP[1] + CHUNK:
            # ... excitation resumed 5 s ago: accurate again
            assert np.abs(rls.theta_ - theta).max() < THETA_ATOL
    assert rls.n_samples_ == N_STEPS
    assert rls.n_bounded_ <= n_bounded_gap + 10  # ... and stops once the data excite again
    assert np.abs(rls.theta_ - theta).max() < THETA_ATOL
    assert np.linalg.cond(rls.P_) < 100  # back to a well-conditioned covariance


def test_zero_regressor_gap_keeps_theta_and_bounds_each_direction():
    """Y = 0 for 20 s: theta must not move at all and P settles at p_max in every direction."""
    gap = (2_000, 22_000)
    theta, chunks = _scenario(25_000, gap, "zero", chunk=1_000)
    rls = RecursiveLeastSquares(0.95, p_max=5e3)
    theta_at_gap = None
    for start, Y, tau in chunks:
        rls.partial_fit(Y, tau)
        if start + 1_000 == gap[0]:
            theta_at_gap = rls.theta_
        if start + 1_000 == gap[1]:
            assert np.array_equal(rls.theta_, theta_at_gap)
            np.testing.assert_allclose(np.linalg.eigvalsh(rls.P_), 5e3, rtol=1e-6)
    assert np.abs(rls.theta_ - theta).max() < THETA_ATOL


UNEXCITED = 100_000
FLOOR_GROWTH = 0.98 ** -100  # eigenvalues of P stay below this times p_max between periodic floors


@pytest.mark.parametrize("floor_every", [None, 10, "auto", "spread"])
@pytest.mark.parametrize("gap_regressor", ["constant", "zero"])
def test_symmetric_positive_definite_after_1e5_unexcited_samples(floor_every, gap_regressor):
    """lam = 0.98, p = 18: 1e5 samples that excite 2 of 18 directions (or none) after 200 exciting
    ones.  P stays exactly symmetric, positive definite and bounded under every floor policy, and
    theta still explains the constant regressor."""
    n, p = 2, 18
    Y, tau, theta = _problem(N=200, n=n, p=p, noise=0.01, seed=31)
    Y0 = {"constant": np.random.default_rng(32).normal(size=(n, p)), "zero": np.zeros((n, p))}[gap_regressor]
    rls = RecursiveLeastSquares(0.98, alpha=1.0, floor_every=floor_every).fit(Y, tau)
    rls.partial_fit(np.broadcast_to(Y0, (UNEXCITED, n, p)), np.broadcast_to(Y0 @ theta, (UNEXCITED, n)))
    P = rls.P_
    assert np.array_equal(P, P.T)
    np.linalg.cholesky(P)  # positive definite (raises otherwise)
    eig = np.linalg.eigvalsh(P)
    bound = p * 1.0 * (1.0 if floor_every is None else FLOOR_GROWTH)  # default p_max = p alpha
    assert eig.min() > 0 and eig.max() <= bound * (1 + 1e-9)
    assert rls.n_bounded_ > 0 and rls.n_samples_ == 200 + UNEXCITED
    if floor_every == "spread":  # floor_period(18) = 50: m = 1 direction per update, cycles of C = 18 updates
        assert rls.floor_every_ == 50 and rls.n_bounded_ == rls.n_updates_ // 18
    elif floor_every is not None:
        K = 50 if floor_every == "auto" else floor_every  # floor_period(18) = 50
        assert rls.floor_every_ == K and rls.n_bounded_ == rls.n_updates_ // K
    np.testing.assert_allclose(Y0 @ rls.theta_, Y0 @ theta, atol=1e-6)


SPREAD_RTOL = 1e-9  # engine vs the information-form reference of the spread floor; measured <= 2e-10 (p = 230, cond(P) 1.8e3)


def information_form_spread(Y, tau, lam, alpha):
    """Reference of floor_every="spread": H <- lam H + Y^T Y + w^2 sum_(i in slot) e_i e_i^T, theta <- theta +
    H^-1 Y^T (tau - Y theta), the m = ceil(p / K) directions of slot s = cycle position taken in turn
    (cycle of C = ceil(p / m) updates), w^2 = (1 - lam^C) / p_max, p_max = p alpha.  Returns (theta, P)."""
    N, n, p = Y.shape
    m = spread_floor_rows(p, lam)
    C = -(-p // m)
    H, theta, slot = np.eye(p) / alpha, np.zeros(p), 0
    for Yk, tk in zip(Y, tau):
        H = lam * H + Yk.T @ Yk
        idx = np.arange(slot * m, min(slot * m + m, p))
        H[idx, idx] += (1 - lam**C) / (p * alpha)
        theta = theta + np.linalg.solve(H, Yk.T @ (tk - Yk @ theta))
        slot = (slot + 1) % C
    return theta, np.linalg.inv(H)


# m = 1 (C = 12), 4 (C = 40), 5 (C = 46) and 3 (C = 21) floor rows per update at lam = 0.95; n = 6 with a fixed
# 30 % sparsity pattern (a regressor's structural zeros) and odd p: 9 rows of the downdate (groups of 4, 4, 1)
@pytest.mark.parametrize("p, n, density", [(12, 3, 1.0), (160, 3, 1.0), (230, 3, 1.0), (61, 6, 0.3)])
def test_spread_floor_equals_the_information_form(p, n, density):
    """floor_every="spread" (the floor as extra rows of each update) equals the information-form recursion with
    the floor added to its directions in turn, across a stretch of zero regressors where only the floor acts;
    P exactly symmetric and below lam^-C p_max.  At lam = 0.95 the floor period is K(0.95) = 39 (p >= 150) or
    20 (floor_period scales K(0.98) to the same bound lam^-K)."""
    rng = np.random.default_rng(40 + p)
    Y = rng.normal(size=(500, n, p)) * (rng.random((n, p)) < density)
    Y[150:400] = 0.0
    tau = rng.normal(size=(500, n))
    rls = RecursiveLeastSquares(0.95, alpha=1.0, floor_every="spread").fit(Y, tau)
    theta, P = information_form_spread(Y, tau, 0.95, 1.0)
    assert _rel(rls.theta_, theta) < SPREAD_RTOL and _rel(rls.P_, P) < SPREAD_RTOL
    m = spread_floor_rows(p, 0.95)
    C = -(-p // m)
    K = floor_period(p, 0.95)
    assert m == {12: 1, 160: 4, 230: 5, 61: 3}[p] and (C == p if p < K else K <= C < 2 * K)
    assert rls.kernel_state(n, p).pending.shape == (n + m, p) and rls.n_bounded_ == 500 // C
    assert np.array_equal(rls.P_, rls.P_.T) and np.linalg.eigvalsh(rls.P_).max() <= 0.95**-C * p


def test_kernel_state_is_the_live_state_of_update():
    """A compiled caller running rls_step on kernel_state() does exactly what update() does."""
    Y, tau, _ = _problem(N=300, n=3, p=9, noise=0.1, seed=33)
    kw = dict(lam=0.97, floor_every=7, recall_threshold=0.05)
    ref = RecursiveLeastSquares(**kw)
    fused = RecursiveLeastSquares(**kw)
    st = fused.kernel_state(3, 9)
    for Yk, tk in zip(Y, tau):
        e_ref = tk - ref.predict(Yk)
        code = _rls_kernels.rls_step(st.P_s, st.theta, Yk, tk, st.settings, st.counters, st.error, st.pending)
        assert (code == _rls_kernels.STEP_UPDATED) == ref.update(Yk, tk)
        np.testing.assert_allclose(st.error, e_ref, rtol=0, atol=1e-12)  # the a-priori error
    assert np.array_equal(fused.theta_, ref.theta_) and np.array_equal(fused.P_, ref.P_)
    assert fused.n_updates_ == ref.n_updates_ and fused.n_bounded_ == ref.n_bounded_ > 0
    with pytest.raises(ModelError, match=r"\(n, p\) = \(2, 9\)"):
        fused.kernel_state(2, 9)


def test_deprecated_spellings_warn_and_keep_their_behaviour():
    from mfid.estimators import ForgettingRLS

    Y, tau, _ = _problem(N=200, n=2, p=6, noise=0.1, seed=34)
    with pytest.warns(DeprecationWarning, match="ForgettingRLS is deprecated"):
        old = ForgettingRLS(0.98).fit(Y, tau)
    new = RecursiveLeastSquares(0.98, floor_every="auto").fit(Y, tau)
    assert isinstance(old, RecursiveLeastSquares) and old.floor_every_ == new.floor_every_ == 50
    assert np.array_equal(old.theta_, new.theta_) and np.array_equal(old.P_, new.P_)
    with pytest.warns(DeprecationWarning, match="use theta_"):
        assert np.array_equal(new.theta, new.theta_)
    with pytest.warns(DeprecationWarning, match="use P_"):
        assert np.array_equal(new.P, new.P_)


@pytest.mark.parametrize(
    "kind, gap_regressor",
    [
        ("textbook", "constant"),  # the textbook update (numpy reference, no floor, no symmetry)
        ("textbook", "zero"),
        ("engine", "constant"),  # the exactly symmetric engine without floor: symmetry alone is not enough
    ],
)
def test_unbounded_update_fails_in_the_same_scenario(kind, gap_regressor):
    """Why the bound exists: without it P blows up or loses definiteness within the gap.

    Same scenario as the million-step test, but only 5 s of excitation before the gap: with a
    20-sample memory (lam = 0.95) the state at the gap does not depend on that length.
    """
    gap = (5_000, 65_000)
    theta, chunks = _scenario(70_000, gap, gap_regressor, chunk=1_000)
    rls = RecursiveLeastSquares(0.95, p_max=np.inf)
    P, th = 1e4 * np.eye(N_P[1]), np.zeros(N_P[1])
    failed_at = None
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        for start, Y, tau in chunks:
            try:
                if kind == "engine":
                    rls.partial_fit(Y, tau)
                    P, th = rls.P_, rls.theta_
                else:
                    for Yk, tk in zip(Y, tau):
                        P, th = textbook_step(P, th, Yk, tk, 0.95)[:2]
                        P = P / 0.95
            except (SolverError, np.linalg.LinAlgError):
                failed_at = start
                break
            if not _healthy(P) or not np.abs(th - theta).max() < 1.0:
                failed_at = start
                break
    assert failed_at is not None, "the unbounded update survived 60 s without excitation"
    assert gap[0] <= failed_at < gap[0] + 20_000  # fails within 20 s of the gap, not before
    # the default estimator on exactly the same data stays healthy
    theta, chunks = _scenario(failed_at + 1_000, gap, gap_regressor, chunk=1_000)
    safe = RecursiveLeastSquares(0.95)
    for _, Y, tau in chunks:
        safe.partial_fit(Y, tau)
    assert _healthy(safe.P_) and np.abs(safe.theta_ - theta).max() < THETA_ATOL


# ------------------------------------------------------------------ adaptive recall

SIGMA = 0.1
CHI2_90_2DOF = -2.0 * math.log(0.1)  # chi2.ppf(0.9, 2)


@pytest.mark.parametrize("lam", [1.0, 0.99])
def test_recall_threshold_updates_rarely_without_losing_accuracy(lam):
    Y, tau, theta = _problem(N=20_000, n=2, p=8, noise=SIGMA, seed=8)
    always = RecursiveLeastSquares(lam).fit(Y, tau)
    gated = RecursiveLeastSquares(lam, recall_threshold=SIGMA**2 * CHI2_90_2DOF).fit(Y, tau)
    assert always.update_fraction_ == 1.0
    assert gated.update_fraction_ < 0.2  # expected ~0.1 (chi-square 90 % quantile)
    assert gated.updated_.sum() == gated.n_updates_
    rmse_always = np.sqrt((always.apriori_error_**2).mean(axis=0))
    rmse_gated = np.sqrt((gated.apriori_error_**2).mean(axis=0))
    assert (rmse_gated / rmse_always).max() < RECALL_RMSE_RATIO
    assert np.abs(gated.theta_ - theta).max() < 0.05


def test_pure_innovation_gate_starves_the_start():
    """Documents recall_uncertainty: with P0 = 1e4 I no innovation looks surprising."""
    Y, tau, _ = _problem(N=20_000, n=2, p=8, noise=SIGMA, seed=8)
    always = RecursiveLeastSquares(1.0).fit(Y, tau)
    pure = RecursiveLeastSquares(
        1.0, recall_threshold=SIGMA**2 * CHI2_90_2DOF, recall_uncertainty=None
    ).fit(Y, tau)
    assert np.array_equal(np.flatnonzero(pure.updated_)[:3], [99, 199, 299])  # forced only
    rmse_always = np.sqrt((always.apriori_error_**2).mean(axis=0))
    rmse_pure = np.sqrt((pure.apriori_error_**2).mean(axis=0))
    assert (rmse_pure / rmse_always).min() > 1.5


def test_forced_refresh_at_max_interval():
    Y, tau, _ = _problem(N=1_000, n=2, p=4, noise=SIGMA, seed=9)
    never = dict(recall_threshold=math.inf, recall_max_interval=50)
    rls = RecursiveLeastSquares(0.99, recall_uncertainty=None, **never).fit(Y, tau)
    np.testing.assert_array_equal(np.flatnonzero(rls.updated_), np.arange(49, 1_000, 50))
    assert rls.update_fraction_ == pytest.approx(20 / 1_000)
    # with the start-up trigger: updates first, then exactly every 50 samples
    rls = RecursiveLeastSquares(0.99, **never).fit(Y, tau)
    idx = np.flatnonzero(rls.updated_)
    assert idx[0] == 0
    assert np.all(np.diff(idx[idx > 200]) == 50)


def test_skipped_samples_change_nothing():
    Y, tau, _ = _problem(N=400, n=2, p=4, noise=SIGMA, seed=10)
    rls = RecursiveLeastSquares(0.95, recall_threshold=SIGMA**2 * CHI2_90_2DOF)
    flags = [rls.update(Y[0], tau[0])]
    for Yk, tk in zip(Y[1:], tau[1:]):
        theta_before, P_before = rls.theta_, rls.P_
        updated = rls.update(Yk, tk)
        flags.append(updated)
        same = np.array_equal(rls.theta_, theta_before) and np.array_equal(rls.P_, P_before)
        assert same != updated  # skipped: bit-for-bit unchanged (no forgetting); else changed
    assert 0.05 < np.mean(flags) < 0.3
    assert rls.update_fraction_ == np.mean(flags)


def test_no_threshold_updates_every_sample():
    Y, tau, _ = _problem(N=200, n=2, p=4, noise=SIGMA, seed=12)
    rls = RecursiveLeastSquares(0.99, recall_threshold=None).fit(Y, tau)
    assert rls.updated_.all() and rls.update_fraction_ == 1.0 and rls.n_updates_ == 200


# ------------------------------------------------------------------ settings and errors


def test_memory_lam_conversion():
    assert memory_to_lam(0.02, DT) == pytest.approx(0.95, abs=1e-15)
    assert lam_to_memory(0.95, DT) == pytest.approx(0.02, rel=1e-12)
    assert lam_to_memory(0.999) == pytest.approx(1000.0, rel=1e-12)  # samples
    assert lam_to_memory(1.0, DT) == math.inf and memory_to_lam(math.inf, DT) == 1.0
    for memory in (0.005, 0.5, 60.0):
        assert lam_to_memory(memory_to_lam(memory, DT), DT) == pytest.approx(memory, rel=1e-9)
    rls = RecursiveLeastSquares(memory=0.02, dt=DT)
    assert rls.lam == pytest.approx(0.95, abs=1e-15)
    assert rls.summary()["memory_seconds"] == pytest.approx(0.02, rel=1e-12)
    assert rls.summary()["memory_samples"] == pytest.approx(20.0, rel=1e-12)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(lam=0.0), r"lam .* \(0, 1\]"),
        (dict(lam=1.5), r"lam .* \(0, 1\]"),
        (dict(lam=float("nan")), r"lam .* \(0, 1\]"),
        (dict(lam="fast"), r"lam .* number"),
        (dict(lam=0.9, memory=1.0, dt=DT), "either lam or memory"),
        (dict(memory=1.0), "needs the sample time dt"),
        (dict(memory=DT, dt=DT), "memory must be longer than the sample time"),
        (dict(memory=1.0, dt=-1.0), "dt must be > 0"),
        (dict(alpha=0.0), "alpha must be > 0"),
        (dict(alpha=-1.0), "alpha must be > 0"),
        (dict(alpha=math.inf), "alpha must be finite"),
        (dict(alpha=1.0, P0=np.eye(2)), "either alpha"),
        (dict(P0=np.array([[1.0, 2.0], [0.0, 1.0]])), "P0 must be symmetric"),
        (dict(P0=np.array([[1.0, 2.0], [2.0, 1.0]])), "positive definite"),
        (dict(P0=np.ones((2, 3))), "square"),
        (dict(theta0=np.zeros(3), P0=np.eye(2)), "theta0 has p = 3"),
        (dict(theta0=[np.nan, 1.0]), "NaN"),
        (dict(p_max=0.0), "p_max must be > 0"),
        (dict(recall_threshold=-1.0), "recall_threshold must be None or a number >= 0"),
        (dict(recall_max_interval=0), "recall_max_interval must be"),
        (dict(recall_max_interval=2.5), "recall_max_interval must be"),
        (dict(recall_max_interval=True), "recall_max_interval must be"),
        (dict(recall_uncertainty=0.0), "recall_uncertainty must be"),
        (dict(floor_every=0), "floor_every must be None, 'auto', 'spread' or an integer"),
        (dict(floor_every=2.5), "floor_every must be None, 'auto', 'spread' or an integer"),
        (dict(floor_every=True), "floor_every must be None, 'auto', 'spread' or an integer"),
        (dict(floor_every="often"), "floor_every must be None, 'auto', 'spread' or an integer"),
    ],
)
def test_bad_settings_raise(kwargs, match):
    with pytest.raises(ModelError, match=match):
        RecursiveLeastSquares(**kwargs)


def test_unknown_keyword_is_a_type_error():
    with pytest.raises(TypeError, match="forgetting"):
        RecursiveLeastSquares(forgetting=0.9)


def test_bad_shapes_and_data_raise():
    rls = RecursiveLeastSquares(0.99)
    with pytest.raises(ModelError, match=r"Y of shape \(n, p\)"):
        rls.update(np.zeros(3), np.zeros(1))
    with pytest.raises(ModelError, match=r"tau of shape \(n,\)"):
        rls.update(np.zeros((2, 3)), np.zeros(3))
    rls.update(np.ones((2, 3)), np.ones(2))
    with pytest.raises(ModelError, match=r"\(n, p\) = \(2, 4\) .* \(2, 3\) from earlier data"):
        rls.update(np.ones((2, 4)), np.ones(2))
    with pytest.raises(ModelError, match=r"\(n, p\) = \(1, 3\)"):
        rls.update(np.ones((1, 3)), np.ones(1))
    with pytest.raises(ModelError, match=r"p = 3"):
        rls.predict(np.ones((2, 4)))
    theta, P = rls.theta_, rls.P_
    with pytest.raises(DatasetError, match="sample 1: Y or tau contains NaN"):
        rls.update(np.ones((2, 3)), np.array([1.0, np.nan]))
    Y_bad = np.ones((2, 3))
    Y_bad[1, 2] = -np.inf
    with pytest.raises(DatasetError, match="NaN or inf"):
        rls.update(Y_bad, np.ones(2))
    # the bad samples were refused before any state change
    assert rls.n_samples_ == 1 and np.array_equal(rls.theta_, theta) and np.array_equal(rls.P_, P)
    with pytest.raises(ModelError, match=r"\(N, n, p\)"):
        RecursiveLeastSquares().fit(np.zeros((10, 3)), np.zeros(10))
    with pytest.raises(ModelError, match=r"tau must have shape \(N, n\)"):
        RecursiveLeastSquares().fit(np.zeros((10, 2, 3)), np.zeros((10, 3)))
    Y = np.ones((5, 2, 3))
    Y[3, 1, 2] = np.inf
    with pytest.raises(DatasetError, match="first: 3"):
        RecursiveLeastSquares().fit(Y, np.zeros((5, 2)))
    with pytest.raises(ModelError, match="p = 3 columns but the prior"):
        RecursiveLeastSquares(theta0=np.zeros(2)).fit(np.ones((5, 2, 3)), np.ones((5, 2)))
    for name in ("theta_", "P_", "n_samples_", "n_bounded_", "floor_every_"):
        with pytest.raises(AttributeError, match="before the first sample"):
            getattr(RecursiveLeastSquares(theta0=np.zeros(2)), name)


def test_exponentially_weighted_lstsq_reference():
    Y, tau, theta = _problem(N=50, n=2, p=4, noise=0.0, seed=13)
    th, P = exponentially_weighted_lstsq(Y, tau)  # lam = 1, no prior: ordinary least squares
    np.testing.assert_allclose(th, theta, rtol=1e-12)
    A = Y.reshape(-1, 4)
    np.testing.assert_allclose(P, np.linalg.inv(A.T @ A), rtol=1e-10)
    Y_def = Y.copy()
    Y_def[..., 3] = Y_def[..., 2]  # two identical columns
    with pytest.raises(ExcitationError, match="rank deficient"):
        exponentially_weighted_lstsq(Y_def, tau)
    th_prior, _ = exponentially_weighted_lstsq(Y_def, tau, 0.99, P0=1.0)  # the prior fixes it
    assert np.isfinite(th_prior).all()
    with pytest.raises(ModelError, match=r"\(0, 1\]"):
        exponentially_weighted_lstsq(Y, tau, lam=0.0)


# ------------------------------------------------------------------ square-root information form

SQRT_RTOL = 1e-12  # square-root form vs the batch QR minimiser, cond(P) ~ 1e7 (measured ~5e-14)


def test_square_root_form_equals_the_batch_minimiser_on_an_ill_conditioned_problem():
    """lam = 1 without recall runs in square-root form (form="auto"); its theta equals the QR minimiser and
    its P the Kalman form's; update() and fit() run the same kernel (bitwise)."""
    rng = np.random.default_rng(50)
    Y = rng.normal(size=(400, 2, 20)) * np.logspace(0, -4, 20)  # columns over four decades
    tau = Y @ rng.normal(size=20) + 1e-3 * rng.normal(size=(400, 2))
    ref, P_ref = exponentially_weighted_lstsq(Y, tau, 1.0, P0=1e4 * np.eye(20))
    rls = RecursiveLeastSquares().fit(Y, tau)
    assert type(rls._state).__name__ == "RLSSqrtState" and rls.summary()["cond_P"] > 1e6
    assert _rel(rls.theta_, ref) < SQRT_RTOL and _rel(rls.P_, P_ref) < P_RTOL
    assert np.array_equal(rls.P_, rls.P_.T)
    kalman = RecursiveLeastSquares(form="kalman").fit(Y, tau)
    np.testing.assert_allclose(rls.apriori_error_, kalman.apriori_error_, rtol=0, atol=1e-9)
    online = RecursiveLeastSquares()
    for Yk, tk in zip(Y, tau):
        assert online.update(Yk, tk)
    assert np.array_equal(online.theta_, rls.theta_) and online.n_updates_ == 400


def test_square_root_form_with_forgetting_and_a_warm_start():
    """form="sqrt" with lam < 1 (p_max = inf: no floor) and theta0, P0 equals the weighted batch minimiser."""
    Y, tau, _ = _problem(N=300, n=3, p=8, noise=0.1, seed=51)
    P0 = np.diag(np.linspace(1.0, 100.0, 8))
    theta0 = np.linspace(-1, 1, 8)
    rls = RecursiveLeastSquares(0.97, P0=P0, theta0=theta0, p_max=np.inf, form="sqrt").fit(Y, tau)
    ref, P_ref = exponentially_weighted_lstsq(Y, tau, 0.97, P0=P0, theta0=theta0)
    assert _rel(rls.theta_, ref) < SQRT_RTOL and _rel(rls.P_, P_ref) < P_RTOL


def test_square_root_form_settings():
    """The floor and recall need the Kalman form; kernel_state() is the Kalman state."""
    with pytest.raises(ModelError, match="form must be 'auto', 'kalman' or 'sqrt'"):
        RecursiveLeastSquares(form="qr")
    with pytest.raises(ModelError, match="no information floor and no adaptive recall"):
        RecursiveLeastSquares(0.98, form="sqrt")
    with pytest.raises(ModelError, match="no information floor and no adaptive recall"):
        RecursiveLeastSquares(recall_threshold=1.0, form="sqrt")
    Y, tau, _ = _problem(N=20, n=2, p=4, noise=0.1, seed=52)
    assert type(RecursiveLeastSquares(0.98).fit(Y, tau)._state).__name__ == "RLSKernelState"
    with pytest.raises(ModelError, match="runs in square-root form"):
        RecursiveLeastSquares().fit(Y, tau).kernel_state(2, 4)
    assert RecursiveLeastSquares().kernel_state(2, 4).P_s.shape == (4, 4)  # a compiled caller fixes the Kalman form


def test_floor_period_keeps_the_growth_bound_across_lam():
    """floor_period(p, lam) scales the lam = 0.98 period to the same growth bound lam^-K (to the rounding of K),
    and spread_floor_rows follows: slower forgetting, fewer floor rows (one when K >= p)."""
    for p, K98 in ((21, 50), (308, 100)):
        bound = 0.98 ** -K98
        for lam in (0.9, 0.95, 0.99, 0.98 ** (1 / 7), 0.999):
            K = floor_period(p, lam)
            assert abs(math.log(lam ** -K) - math.log(bound)) <= -math.log(lam) / 2 + 1e-12
    assert floor_period(308) == floor_period(308, 0.98) == 100 and floor_period(308, 1.0) == 100
    assert spread_floor_rows(308) == 3 and spread_floor_rows(308, 0.98 ** (1 / 7)) == 1
    assert spread_floor_rows(308, 0.95) == 7  # K = 39: faster forgetting needs more rows per update


@pytest.mark.parametrize("floor_every", [None, 5, "spread"])
def test_packed_storage_runs_the_same_recursion_as_the_full_matrix(floor_every):
    """One equation per update keeps P_s packed (the upper triangle by rows); rls_step on that state and
    on the same state as a full (p, p) matrix give the same theta and P (sums reassociated: to rounding),
    through the pending downdate, the floor (when reached, periodic or spread rows) and the fold of sigma."""
    rng = np.random.default_rng(7)
    p = 13
    rls = RecursiveLeastSquares(0.9, alpha=1e3, p_max=50.0, floor_every=floor_every)
    packed = rls.kernel_state(1, p)
    assert _rls_kernels.is_packed(packed.P_s, p) and packed.P_s.shape == (p * (p + 1) // 2,)
    full = packed._replace(P_s=_rls_kernels.cov_full(packed.P_s, p), **{f: getattr(packed, f).copy()
                           for f in ("theta", "settings", "counters", "error", "pending")})
    assert not _rls_kernels.is_packed(full.P_s, p)
    for k in range(400):
        Y = rng.normal(size=(1, p)) * (rng.random(p) < 0.4)  # sparse rows, some directions unexcited
        if k > 300:
            Y[:, 5:] = 0.0  # poor excitation: the floor acts, sigma grows and is folded
        tau = rng.normal(size=1)
        for st in (packed, full):
            assert _rls_kernels.rls_step(st.P_s, st.theta, Y, tau, st.settings, st.counters, st.error,
                                         st.pending) == _rls_kernels.STEP_UPDATED
    for st in (packed, full):
        _rls_kernels.rls_flush(st.P_s, st.counters, st.pending)
    P_packed = _rls_kernels.cov_full(packed.P_s, p) * packed.counters[0]
    P_full = full.P_s * full.counters[0]
    scale = np.abs(P_full).max()
    assert np.abs(P_packed - P_full).max() <= PACKED_TOL * scale
    assert np.abs(packed.theta - full.theta).max() <= PACKED_TOL * (1.0 + np.abs(full.theta).max())
    assert np.array_equal(packed.counters[2:], full.counters[2:])  # same samples, updates, floor steps
    assert packed.counters[4] > 0  # the floor acted


@pytest.mark.parametrize("nb, n", [(0, 1), (1, 1), (2, 1), (3, 1), (5, 1), (2, 0), (6, 0), (2, 3), (6, 5), (0, 4)])
def test_cov_pass_on_either_storage_is_the_downdate_and_product(nb, n):
    """cov_pass: P_s <- P_s - B^T B and At = Y P_s' (Y sparse), on the full matrix and on the packed upper
    triangle (the one-equation loop for n = 1, nb <= 2, the general loops otherwise), against numpy."""
    rng = np.random.default_rng(nb * 10 + n)
    p = 23
    G = rng.normal(size=(p, p))
    P = G @ G.T / p + np.eye(p)
    B = 0.3 * rng.normal(size=(nb, p))
    Y = rng.normal(size=(n, p)) * (rng.random((n, p)) < 0.3)
    P_new = P - B.T @ B
    A_ref = Y @ P_new
    iu = np.triu_indices(p)
    for Ps in (P.copy(), np.ascontiguousarray(P[iu])):
        At = np.full((n, p), np.nan)
        _rls_kernels.cov_pass(Ps, B, Y, At)
        P_got = _rls_kernels.cov_full(Ps, p)
        assert np.abs(P_got - P_new).max() <= PACKED_TOL * np.abs(P_new).max()
        assert np.all(np.abs(At - A_ref) <= PACKED_TOL * (1.0 + np.abs(A_ref).max(initial=0.0)))
        row = np.empty(p)
        _rls_kernels.cov_row(Ps, p, 7, 2.0, row)
        assert np.array_equal(row, 2.0 * P_got[7])
        diag = np.empty(p)
        _rls_kernels.cov_diag(Ps, p, diag)
        assert np.array_equal(diag, np.diag(P_got))


def test_packed_covariance_is_exactly_symmetric_and_the_public_P():
    """P_ of a one-equation estimator is the unpacked triangle: exactly symmetric, and the exponentially
    weighted minimiser's inverse information (as for the full storage)."""
    rng = np.random.default_rng(3)
    N, p, lam = 200, 6, 0.97
    Y = rng.normal(size=(N, 1, p))
    tau = rng.normal(size=(N, 1))
    rls = RecursiveLeastSquares(lam, alpha=10.0, p_max=np.inf, form="kalman").fit(Y, tau)
    assert _rls_kernels.is_packed(rls._state.P_s, p)
    P = rls.P_
    assert np.array_equal(P, P.T)
    H = sum(lam ** (N - 1 - k) * Y[k].T @ Y[k] for k in range(N)) + lam ** N * np.eye(p) / 10.0
    assert np.allclose(P, np.linalg.inv(H), rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("n, lam, p_max", [(1, 0.97, None), (1, 0.8, None), (1, 0.97, np.inf), (3, 0.97, None)])
def test_reading_P_between_updates_does_not_change_the_estimate(n, lam, p_max):
    """rls_flush (applied when P_ is read) makes the same sums as the next sample's pass: an estimator whose
    P_ is read every third update ends bitwise equal to one never read (packed storage for n = 1 with one, several
    or no spread-floor rows; full storage for n = 3)."""
    rng = np.random.default_rng(n)
    p = 40
    read, unread = (RecursiveLeastSquares(lam, p_max=p_max, floor_every="spread", form="kalman") for _ in range(2))
    for k in range(300):
        Y = rng.normal(size=(n, p)) * (rng.random((n, p)) < 0.3)
        tau = rng.normal(size=n)
        read.update(Y, tau)
        unread.update(Y, tau)
        if k % 3 == 0:
            read.P_
    assert _rls_kernels.is_packed(read._state.P_s, p) == (n == 1)
    assert np.array_equal(read.theta_, unread.theta_) and np.array_equal(read.P_, unread.P_)
