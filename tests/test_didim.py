"""DIDIM and the closed-loop pipelines: exact recovery from noise-free closed-loop logs, the Gauss-Newton
against known answers, the spectral sandwich covariance against Monte Carlo, bad input (API and CLI)."""

from __future__ import annotations

import json

import numpy as np
import pytest

import mfid
from mfid.errors import DatasetError, SolverError
from mfid.estimators.didim import DirectInverseDynamics
from mfid.estimators.instrumental import InstrumentalVariables
from mfid.identification import METHODS
from mfid.regressors import base_parameters
from mfid.identification.physical import physical_regressor_for
from mfid.simulation import collect

#: noise-free closed-loop planar2 log (5 s): relative base-parameter error of DIDIM (the replay is the plant)
DIDIM_EXACT_TOL = 1e-4
#: linear simulator: Gauss-Newton lands on the least-squares solution
LINEAR_TOL = 1e-10
#: spectral sandwich std / Monte Carlo std on coloured equation errors with smooth instruments
HONEST_FACTOR = 1.5
#: the white formula is pessimistic by at least this factor on the same problem (the bug the window fixes)
WHITE_PESSIMISM = 2.0


@pytest.fixture(scope="module")
def clean_log():
    return collect("planar2", duration=5.0, seed=4)[0]


def _truth(rob):
    reg = physical_regressor_for(rob, "viscous,coulomb,offset")
    base = base_parameters(reg, n_states=500, seed=0)
    return base.to_base(reg.true_parameters())


def test_registry_has_the_closed_loop_methods():
    for m in ("iv", "didim"):
        assert METHODS[m].needs_robot and "closed-loop" in METHODS[m].description


def test_noise_free_didim_recovers_the_truth(clean_log):
    rob = mfid.load_robot("planar2")
    model = mfid.identify(clean_log, method="didim", robot=rob)
    beta = np.asarray(model.base["base_parameters"])
    truth = _truth(rob)
    assert np.linalg.norm(beta - truth) / np.linalg.norm(truth) < DIDIM_EXACT_TOL
    info = model.info["closed_loop"]
    assert info["simulations"] >= 2 and "joint PID" in info["replay"]
    assert np.all(np.isfinite(model.base["std"]))


def _linear_problem(seed=0, N=400, n=2, p=4):
    rng = np.random.default_rng(seed)
    W = rng.normal(size=(N * n, p))
    theta = rng.normal(size=p)
    tau = W @ theta + 0.01 * rng.normal(size=N * n)
    return W, theta, tau


@pytest.mark.parametrize("jacobian", ["regressor", "finite-difference"])
def test_gauss_newton_on_a_linear_simulator_is_least_squares(jacobian):
    W, theta, tau = _linear_problem()
    est = DirectInverseDynamics(jacobian=jacobian, covariance="white").fit(
        tau, lambda th: (W @ th, W), np.zeros(theta.size), joints=2)
    # per-joint weights: the weighted least-squares solution with sigma_j from its own residuals
    w = est.weights_
    ls, *_ = np.linalg.lstsq(W * w[:, None], w * tau, rcond=None)
    assert np.allclose(est.theta_, ls, atol=LINEAR_TOL * 1e3, rtol=1e-6)
    assert est.converged_ and est.simulations_ >= 2


def test_didim_bad_input():
    W, theta, tau = _linear_problem()
    with pytest.raises(DatasetError, match="must return"):
        DirectInverseDynamics().fit(tau, lambda th: (W[:-2] @ th, W[:-2]), theta, joints=2)
    with pytest.raises(SolverError, match="initial parameters failed"):
        DirectInverseDynamics().fit(tau, lambda th: None, theta, joints=2)
    with pytest.raises(DatasetError, match="whole number"):
        DirectInverseDynamics().fit(tau[:-1], lambda th: (W @ th, W), theta, joints=2)
    with pytest.raises(ValueError, match="jacobian"):
        DirectInverseDynamics(jacobian="exact")


def test_closed_loop_methods_need_the_experiment(clean_log):
    bare = mfid.io.Dataset(clean_log.frame, {"dt": 1e-3, "robot": "planar2", "tau_hold": "zoh"})
    with pytest.raises(DatasetError, match="replay the experiment"):
        mfid.identify(bare, method="iv", robot="planar2")


def test_spectral_iv_covariance_matches_monte_carlo():
    """Smooth instruments (the excitation band) and a coloured equation error (differentiated, filtered noise,
    as qdd from a noisy qd, over a white floor): the spectral sandwich predicts the Monte Carlo std, the white
    formula does not."""
    rng = np.random.default_rng(3)
    N, n, dt = 4000, 2, 1e-3
    t = np.arange(N) * dt
    Z = np.stack([np.column_stack([np.sin(2 * np.pi * f * t + j), np.cos(2 * np.pi * 0.3 * f * t)])
                  for j, f in enumerate((0.5, 0.8))], axis=1).reshape(N * n, 2)
    theta = np.array([1.0, -2.0])
    kernel = np.diff(np.hanning(40))  # a band-pass (derivative of a smoothing window): little power at low frequency
    est, pred = [], {"white": [], "spectral": []}
    for _ in range(100):
        e = np.stack([np.convolve(rng.normal(size=N + 60), kernel, "same")[30:-30] for _ in range(n)], axis=1)
        e = e / e.std() + 0.2 * rng.normal(size=e.shape)  # mostly band-pass noise, a white floor
        W = Z + 0.05 * rng.normal(size=Z.shape)
        tau = Z @ theta + e.ravel()
        for kind in pred:
            iv = InstrumentalVariables(covariance=kind).fit(W, tau, Z, joints=n)
            pred[kind].append(iv.std_)
        est.append(iv.theta_)
    mc = np.std(est, axis=0, ddof=1)
    ratio_window = np.mean(pred["spectral"], axis=0) / mc
    ratio_white = np.mean(pred["white"], axis=0) / mc
    assert np.all(ratio_window < HONEST_FACTOR) and np.all(ratio_window > 1 / HONEST_FACTOR), ratio_window
    assert np.all(ratio_white > WHITE_PESSIMISM), ratio_white


@pytest.fixture(scope="module")
def log_file(clean_log, tmp_path_factory):
    path = tmp_path_factory.mktemp("closed_loop") / "excite.parquet"
    clean_log.write(path)
    bare = tmp_path_factory.mktemp("closed_loop") / "bare.csv"
    mfid.io.Dataset(clean_log.frame, {"dt": 1e-3, "robot": "planar2", "tau_hold": "zoh"}).write(bare)
    return path, bare


def _one_line_error(capsys, argv, match):
    from mfid.cli import main

    try:
        code = main([str(a) for a in argv])
    except SystemExit as exc:  # argparse's error: exit status 2 after one line
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and match in err[0], err


def test_cli_closed_loop_methods(log_file, tmp_path, capsys):
    from mfid.cli import main

    path, bare = log_file
    out = tmp_path / "iv.json"
    assert main(["identify", str(path), "--robot", "planar2", "--method", "iv", "--json", "--out", str(out)]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["method"] == "iv" and info["closed_loop"]["covariance"] == "spectral"
    _one_line_error(capsys, ["identify", bare, "--robot", "planar2", "--method", "didim", "--out", out],
                    "replay the experiment")
    _one_line_error(capsys, ["identify", path, "--robot", "planar2", "--method", "iv", "--friction",
                             "viscous,armature", "--out", out], "cannot be simulated")
    _one_line_error(capsys, ["identify", path, "--robot", "planar2", "--method", "didim", "--decimate", "auto",
                             "--out", out], "--decimate does not apply")
