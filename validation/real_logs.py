"""Identification on real robot logs, side by side with the CAD model and the published figures.

Data: ../shared/data (see its README.md).

1. Franka Emika Panda (Gaz et al. 2019, `panda_gaz2019_exciting.csv.gz`, 20,544 samples at ~1 kHz):
   qdd from qd by a zero-phase 4th-order Butterworth at 10 Hz and central differences over the whole
   log (the preprocessing of the published same-data figures); identified on the first 70 % of the
   samples (minus the filter's first 0.4 s), validated on the last 30 %.  OLS, WLS and the physically
   consistent fit (without and with a log-det prior of weight 1e-3 toward the URDF inertials), friction
   viscous + Coulomb + offset.  Per-joint torque RMSE beside the URDF's CAD inertials, the authors'
   released model on the same last 30 % (0.490, 0.873, 0.482, 0.525, 0.146, 0.137, 0.066 N m) and their
   Table IV figures on 10 other validation trajectories.  A strict variant (the two parts
   differentiated separately, nothing of the test part seen by the filter of the training part) and
   the kinematics-free RLS (linear basis: one-step-ahead a-priori RMSE) and batch fits are beside them.
2. UR10 pick-and-place (Polydoros et al. 2015, `ur10_picknplace.csv.gz`, ~125 Hz, no t: dt = 8 ms):
   the logged qdd is discarded (about half of it is exactly zero) and recomputed from qd with a 5 Hz
   cutoff; same split, side by side with the CAD model.  The logged torques do not carry the gravity
   load the kinematics imply (data README), so the table reports the misfit: residual statistics,
   fraction of variance explained, the near-static gravity check.
3. SARCOS (GPML sec. 2.5, `sarcos_inv_test.csv.gz`, 4,449 rows): no kinematic model, kinematics-free
   fits only.  Standardized MSE (MSE / variance of the targets) of joint 1 on a 70/30 split beside GPML
   Table 2.1 (linear regression 0.075, rigid-body dynamics 0.104, LWPR 0.040, GP 0.011), which trains on
   a 44,484-row file that is not available here.

Run:  python validation/real_logs.py [--quick]
      (with --write: rewrites validation/results/real_logs.md and real_logs_*.png; --quick: *_quick.*, first samples only)
"""

from __future__ import annotations

import argparse
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

from mfid.estimators.batch import least_squares
from mfid.evaluation import validate
from mfid.export import export_urdf
from mfid.identification import identify
from mfid.io import read_dataset
from mfid.models import ExtrapolationWarning
from mfid.regressors import DynamicsInformedRegressor
from mfid.robots import load_robot
from mfid.signals import QDD_CUTOFF_HZ, accelerations, prepare
from mfid.signals.preprocess import TRIM_TIME_CONSTANTS

from _common import (parse_args, Progress, add_output_arguments, bar_chart, blas_threads, exported_inverse_dynamics,
                     figure_path, load_exported_urdf, markdown_table, output_name, shared, vec, write_result)

FRICTION = "viscous,coulomb,offset"
PANDA_FILE = "panda_gaz2019_exciting.csv.gz"
UR10_FILE = "ur10_picknplace.csv.gz"
SARCOS_FILE = "sarcos_inv_test.csv.gz"
#: Gaz et al. 2019, the authors' released model on this log, last 30 % of the samples [N m]
PUBLISHED_SAME_DATA = np.array([0.490, 0.873, 0.482, 0.525, 0.146, 0.137, 0.066])
#: the same over the whole log [N m]
PUBLISHED_SAME_DATA_WHOLE = np.array([0.483, 0.755, 0.468, 0.493, 0.159, 0.143, 0.068])
#: Gaz et al. 2019 supplement Table IV: RMSE on 10 validation trajectories [N m]
PUBLISHED_TABLE_IV = np.array([0.638, 1.014, 0.771, 0.650, 0.418, 0.201, 0.163])
#: GPML Table 2.1, SARCOS joint 1, standardized MSE (training on the 44,484-row file)
GPML_SMSE = {"linear regression": 0.075, "rigid-body dynamics": 0.104, "LWPR": 0.040, "Gaussian process": 0.011}
#: the Panda log's qdd filter: the toolkit's default cutoff
PANDA_CUTOFF_HZ = QDD_CUTOFF_HZ
UR10_DT = 0.008
UR10_CUTOFF_HZ = 5.0
SPLIT = 0.7


def _rmse(err) -> np.ndarray:
    return np.sqrt(np.mean(np.asarray(err) ** 2, axis=0))


def _predict(model, q, qd, qdd):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ExtrapolationWarning)
        return model.inverse_dynamics(q, qd, qdd)


# ------------------------------------------------------------------------------------------------ Panda
def panda(quick: bool, progress: Progress) -> dict:
    raw = read_dataset(shared(PANDA_FILE))
    if quick:
        raw = raw.slice(0, 6000)
    robot = load_robot("panda")
    t = raw.t
    dt = float(np.median(np.diff(t)))
    qdd, how = accelerations(raw.qd, t, cutoff_hz=PANDA_CUTOFF_HZ)
    full = raw.with_columns(qdd=qdd)
    trim = int(np.ceil(TRIM_TIME_CONSTANTS / PANDA_CUTOFF_HZ / dt))  # filter edge transient at the start of the log
    train, test = full.split(SPLIT)
    train = train.slice(trim, None)
    methods = [("OLS", "ols", {}), ("WLS", "wls", {}), ("physically consistent", "physical", {}),
               ("physically consistent, prior 1e-3", "physical", {"prior_weight": 1e-3})]
    if quick:
        methods = methods[:3]
    rows, models, diag = {}, {}, []
    cad = None
    for label, method, kw in methods:
        t0 = time.perf_counter()
        model = identify(train, method, robot=robot, friction=FRICTION, **kw)
        fit_s = time.perf_counter() - t0
        v = validate(model, test, robot)
        rows[label] = np.array(v["torque_rmse"])
        cad = np.array(v["urdf_torque_rmse"])
        models[label] = model
        p = v["physical"]
        diag.append([label, model.info["rank"], model.info["condition_number_normalized"],
                     f"{p['links_physically_consistent']}/{p['links']}", p["pseudo_inertia_min_eigenvalue"],
                     v["consistency"]["M_positive_definite_fraction"], vec(model.info["training_rmse"]), fit_s])
        progress.step(f"Panda {label}: held-out RMSE {vec(rows[label])} N m ({fit_s:.1f} s)")
    out = {"rmse": rows, "cad": cad, "diag": diag, "train_N": train.N, "test_N": test.N, "N": raw.N, "dt": dt,
           "qdd": how, "trim": trim}
    # the physically consistent model exported to URDF (+ sidecar) and loaded back by Pinocchio
    with tempfile.TemporaryDirectory() as tmp:
        path = export_urdf(models["physically consistent"], Path(tmp) / "panda_identified.urdf")
        loaded, side = load_exported_urdf(path)
        ref = _predict(models["physically consistent"], test.q, test.qd, test.qdd)
        out["urdf_roundtrip"] = float(np.linalg.norm(exported_inverse_dynamics(loaded, side, test.q, test.qd, test.qdd)
                                                     - ref) / np.linalg.norm(ref))
    # the same model without the last 0.4 s of the log (the filter's edge transient at the end)
    v = validate(models["physically consistent"], test.slice(0, test.N - trim), robot)
    out["end_trimmed"] = (np.array(v["torque_rmse"]), np.array(v["urdf_torque_rmse"]), v["samples"])
    # strict variant: differentiate each part on its own (prepare() filters and trims each part's edges)
    if not quick:
        raw_train, raw_test = raw.split(SPLIT)
        t0 = time.perf_counter()
        model = identify(raw_train, "physical", robot=robot, friction=FRICTION, qdd_cutoff_hz=PANDA_CUTOFF_HZ)
        v = validate(model, raw_test, robot, qdd_cutoff_hz=PANDA_CUTOFF_HZ)
        out["strict"] = (np.array(v["torque_rmse"]), np.array(v["urdf_torque_rmse"]), v["samples"])
        progress.step(f"Panda physical, strict split: held-out RMSE {vec(out['strict'][0])} N m "
                      f"({time.perf_counter() - t0:.1f} s)")
    # kinematics-free: RLS over the whole log (a-priori, one step ahead), RLS and batch trained on 70 %
    kf = {}
    t0 = time.perf_counter()
    m_all = identify(full.slice(trim, full.N - trim), "rls", basis="linear")
    kf["apriori"] = np.array(m_all.info["apriori_rmse"])
    kf["apriori_after_warmup"] = np.array(m_all.info["apriori_rmse_after_warmup"])
    progress.step(f"Panda RLS (linear) over the whole log: a-priori RMSE {vec(kf['apriori'])} N m "
                  f"({time.perf_counter() - t0:.1f} s)")
    kf_methods = [("rls", "kinematics-free RLS, linear basis")]
    if not quick:
        kf_methods.append(("batch", "kinematics-free batch, linear basis"))
    for method, label in kf_methods:
        t0 = time.perf_counter()
        m = identify(train, method, basis="linear")
        kf[label] = _rmse(test.tau - _predict(m, test.q, test.qd, test.qdd))
        kf[label + " outside"] = float(np.mean(m.validity.outside(test.q)))  # extrapolated test states
        progress.step(f"Panda {label} trained on 70 %: held-out RMSE {vec(kf[label])} N m "
                      f"({time.perf_counter() - t0:.1f} s)")
    out["kf"] = kf
    return out


def panda_text(r: dict, quick: bool) -> list[str]:
    n = 7
    header = ["model"] + [f"joint {j + 1}" for j in range(n)] + ["mean"]
    table = [["CAD (URDF inertials, no friction)", *r["cad"], r["cad"].mean()]]
    for label, v in r["rmse"].items():
        table.append([f"mfid {label}", *v, v.mean()])
    e = r["end_trimmed"][0]
    table.append([f"mfid physically consistent, test without the final 0.4 s ({r['end_trimmed'][2]} samples)", *e,
                  e.mean()])
    if "strict" in r:
        s = r["strict"][0]
        table.append([f"mfid physically consistent, strict split: qdd per part ({r['strict'][2]} test samples)", *s,
                      s.mean()])
    for label in ("kinematics-free RLS, linear basis", "kinematics-free batch, linear basis"):
        if label in r["kf"]:
            table.append([f"mfid {label} ({100 * r['kf'][label + ' outside']:.0f} % of test states outside its "
                          "training region)", *r["kf"][label], r["kf"][label].mean()])
    table.append(["published, same log, last 30 % (Gaz et al. released model)", *PUBLISHED_SAME_DATA,
                  PUBLISHED_SAME_DATA.mean()])
    table.append(["published, Table IV, 10 other validation trajectories", *PUBLISHED_TABLE_IV,
                  PUBLISHED_TABLE_IV.mean()])
    phys = r["rmse"]["physically consistent"]
    beat = ["physically consistent beats the published same-data model?"] + [
        f"{'yes' if a < b else 'NO'} ({a / b:.2f}x)" for a, b in zip(phys, PUBLISHED_SAME_DATA)] + [
        f"{'yes' if np.all(phys < PUBLISHED_SAME_DATA) else 'NO'}"]
    beat_iv = ["... beats Table IV (other trajectories: not the same test)?"] + [
        f"{'yes' if a < b else 'NO'}" for a, b in zip(phys, PUBLISHED_TABLE_IV)] + [
        f"{'yes' if np.all(phys < PUBLISHED_TABLE_IV) else 'NO'}"]
    table += [beat, beat_iv]
    n_beat = int(np.sum(phys < PUBLISHED_SAME_DATA))
    diag_header = ["fit", "rank", "cond (normalized)", "links with PSD pseudo-inertia", "min pseudo-inertia eigenvalue",
                   "M positive definite (fraction of test states)", "training RMSE [N m]", "fit [s]"]
    lines = [
        "## 1. Franka Emika Panda (Gaz et al. 2019), real log",
        "",
        f"{r['N']} samples (median dt {1e3 * r['dt']:.3f} ms, jittered time stamps){' - QUICK: first 6000 only' if quick else ''}; "
        f"qdd: {r['qdd']} over the whole log. Training: first 70 % without the first {r['trim']} samples (filter "
        f"edge), {r['train_N']} samples; test: the last 30 %, {r['test_N']} samples (the samples of the published "
        f"same-data figures). Friction {FRICTION}. Torque RMSE per joint on the test part [N m]:",
        "",
        markdown_table(header, table),
        "",
        f"The physically consistent model beats the authors' released model on the same last 30 % on {n_beat} of 7 "
        "joints" + (" (every joint)." if n_beat == 7 else "."),
        "The published Table IV figures come from 10 other trajectories and are shown for scale only; the fair "
        "comparison is the same-data row.",
    ]
    lines += ["", "The main rows use every sample of the last 30 %, as the published same-data figures do. The last "
              "0.4 s of the log carry the zero-phase filter's edge transient in qdd (the CAD model's RMSE there is "
              "also higher); without them the physically consistent model's RMSE is the 'test without the final "
              f"0.4 s' row (CAD on those samples: {vec(r['end_trimmed'][1])} N m)."]
    if "strict" in r:
        lines += ["", f"Strict split: the raw log cut at 70 % first, each part differentiated on its own and trimmed "
                  f"by 0.4 s at both ends, so that the training filter never sees a test sample ({r['strict'][2]} test "
                  f"samples; CAD on those: {vec(r['strict'][1])} N m)."]
    lines += [
        "",
        "Kinematics-free RLS over the whole log (linear basis, 308 parameters, lam = 1): one-step-ahead a-priori "
        f"RMSE {vec(r['kf']['apriori'])} N m (after the first 10 %: {vec(r['kf']['apriori_after_warmup'])} N m): the "
        "online prediction error of a model that has seen every earlier sample, up to the one before. Trained on "
        "the first 70 % only, the same RLS and the constrained batch fit (rows above) predict the last 30 % much "
        "worse although the test joint angles lie inside their training region: the log does not pin down the "
        "kinematics-free parameters for motions it has not yet shown, and the online a-priori error profits from "
        "adapting to the immediately preceding samples. With the URDF kinematics (physical rows) the same data "
        "generalize.",
        "",
        f"The physically consistent model exported to URDF (+ friction sidecar) and loaded back with `load_robot` "
        f"reproduces its torques on the test samples to {r['urdf_roundtrip']:.1e} (relative).",
        "",
        "Diagnostics of the physical fits (held-out states):",
        "",
        markdown_table(diag_header, r["diag"]),
    ]
    return lines


# ------------------------------------------------------------------------------------------------- UR10
def ur10(quick: bool, progress: Progress) -> dict:
    raw = read_dataset(shared(UR10_FILE))
    if quick:
        raw = raw.slice(0, 4000)
    zero_qdd = float(np.mean(raw.qdd == 0.0))
    ds = raw.with_columns(qdd=None)  # README: about half of qdd is exactly 0; recompute from qd
    robot = load_robot("ur10")
    train, test = ds.split(SPLIT)
    kw = dict(dt=UR10_DT, qdd_cutoff_hz=UR10_CUTOFF_HZ)
    q, qd, qdd, tau, notes = prepare(test, **kw)
    q_tr, qd_tr, qdd_tr, tau_tr, _ = prepare(train, **kw)
    var = np.var(tau, axis=0)
    out = {"models": {}, "zero_qdd": zero_qdd, "N": raw.N, "test_N": q.shape[0], "train_N": q_tr.shape[0],
           "qdd": notes["qdd"], "rms": np.sqrt(np.mean(tau**2, axis=0)), "std": np.sqrt(var)}
    cad_pred = robot.inverse_dynamics(q, qd, qdd)
    out["cad"] = {"rmse": _rmse(tau - cad_pred), "fve": 1 - np.mean((tau - cad_pred) ** 2, axis=0) / var}
    methods = [("OLS", "ols", {}), ("WLS", "wls", {}), ("physically consistent", "physical", {}),
               ("physically consistent, prior 1e-3", "physical", {"prior_weight": 1e-3})]
    if quick:
        methods = methods[:3]
    if not quick:
        methods.append(("kinematics-free batch, linear basis", "batch", {"basis": "linear"}))
    for label, method, mkw in methods:
        t0 = time.perf_counter()
        extra = {"robot": robot, "friction": FRICTION} if method != "batch" else {}
        model = identify(train, method, **kw, **mkw, **extra)
        fit_s = time.perf_counter() - t0
        res = tau - _predict(model, q, qd, qdd)
        res_tr = tau_tr - _predict(model, q_tr, qd_tr, qdd_tr)
        lag1 = np.array([np.corrcoef(res[1:, j], res[:-1, j])[0, 1] for j in range(res.shape[1])])
        entry = {"rmse": _rmse(res), "fve": 1 - np.mean(res**2, axis=0) / var,
                 "fve_train": 1 - np.mean(res_tr**2, axis=0) / np.var(tau_tr, axis=0),
                 "bias": res.mean(axis=0), "max": np.abs(res).max(axis=0), "lag1": lag1, "fit_s": fit_s}
        if method == "physical" and not mkw:
            v = validate(model, test, robot, **kw)
            entry["validation"] = v
            out["physical_model"] = model
        out["models"][label] = entry
        progress.step(f"UR10 {label}: held-out RMSE {vec(entry['rmse'])} N m, variance explained "
                      f"{vec(entry['fve'], 2)} ({fit_s:.1f} s)")
    # near-static samples: measured torque vs the CAD gravity torque (README: joint 2 ~6 vs ~54 N m)
    qd_all = raw.qd
    static = np.all(np.abs(qd_all) < 0.02, axis=1)
    out["static_n"] = int(static.sum())
    if static.any():
        qs = raw.q[static]
        out["static_tau"] = np.median(np.abs(raw.tau[static]), axis=0)
        out["static_cad_G"] = np.median(np.abs(robot.gravity(qs)), axis=0)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ExtrapolationWarning)
            out["static_phys_G"] = np.median(np.abs(out["physical_model"].gravity(qs)), axis=0)
    return out


def ur10_text(r: dict, quick: bool) -> list[str]:
    n = 6
    header = ["model", "quantity"] + [f"joint {j + 1}" for j in range(n)]
    table = [["measured torque (test part)", "RMS [N m]", *r["rms"]],
             ["", "std [N m] (RMSE of predicting its mean)", *r["std"]],
             ["CAD (URDF inertials, no payload, no friction)", "RMSE [N m]", *r["cad"]["rmse"]],
             ["", "variance explained", *r["cad"]["fve"]]]
    for label, e in r["models"].items():
        table += [[f"mfid {label}", "RMSE [N m]", *e["rmse"]],
                  ["", "variance explained (test)", *e["fve"]],
                  ["", "variance explained (training)", *e["fve_train"]],
                  ["", "mean residual [N m]", *e["bias"]],
                  ["", "max abs residual [N m]", *e["max"]],
                  ["", "lag-1 autocorrelation of the residual", *e["lag1"]]]
    lines = [
        "## 2. UR10 pick-and-place (Polydoros et al. 2015), real log",
        "",
        f"{r['N']} samples{' - QUICK: first 4000 only' if quick else ''}, no time stamps: dt = {1e3 * UR10_DT:g} ms "
        f"assumed (~125 Hz, data README). The logged qdd ({100 * r['zero_qdd']:.0f} % exact zeros) is discarded; qdd: "
        f"{r['qdd']}, 0.8 s trimmed at each end of each part. Training {r['train_N']} samples (first 70 %), test "
        f"{r['test_N']} samples (last 30 %). Kinematics: example-robot-data ur10_robot.urdf; the 5 kg payload is not "
        "in the URDF (the physical fits may absorb it into link 6). Variance explained = 1 - MSE / var(tau_test).",
        "",
        markdown_table(header, table),
    ]
    if "validation" in r["models"].get("physically consistent", {}):
        v = r["models"]["physically consistent"]["validation"]
        p, c = v["physical"], v["consistency"]
        lines += ["", f"Physically consistent fit: {p['links_physically_consistent']}/{p['links']} links with a "
                  f"positive semidefinite pseudo-inertia, M positive definite at {100 * c['M_positive_definite_fraction']:.0f} % "
                  "of the test states: the model is consistent; the data are not explained by rigid-body dynamics "
                  "of this kinematics."]
    if r.get("static_n"):
        lines += ["", f"Near-static samples (|qd| < 0.02 rad/s on every joint: {r['static_n']}): median |tau| logged "
                  f"{vec(r['static_tau'])} N m; median |G(q)| of the CAD model {vec(r['static_cad_G'])} N m; of the "
                  f"physically consistent fit {vec(r['static_phys_G'])} N m."]
    lines += ["", "Reading: every model explains little of the held-out variance (and the CAD model's joint-2 "
              "RMSE is several times the torque's own RMS) while the residuals are strongly autocorrelated "
              "(lag-1 close to 1): a systematic misfit, not noise. As the data README says, the logged torques "
              "lack the gravity load implied by the UR10's kinematics (near-static joint 2 logs a few N m where "
              "gravity needs tens): they are probably gravity-compensated controller torques or scaled currents. "
              "A physically consistent model cannot follow them: links of positive mass have a gravity load "
              "(its near-static G above), and the unconstrained OLS/WLS fits do not generalize either. "
              "This log checks that the toolkit reports a misfit clearly; it is not an accuracy benchmark."]
    return lines


# ----------------------------------------------------------------------------------------------- SARCOS
def sarcos(quick: bool, progress: Progress) -> dict:
    ds = read_dataset(shared(SARCOS_FILE))
    if quick:
        ds = ds.slice(0, 1500)
    train, test = ds.split(SPLIT)
    var = np.var(test.tau, axis=0)
    out = {"N": ds.N, "train_N": train.N, "test_N": test.N, "smse": {}}
    fits = [("rls", "linear")] if quick else [("batch", "linear"), ("rls", "linear"), ("batch", "poly:2")]
    for method, basis in fits:
        t0 = time.perf_counter()
        label = f"{method} {basis}"
        if method == "batch" and basis == "poly:2":
            # identify(train, "batch", basis="poly:2") (1288 parameters, cvxpy/Clarabel SDP) did not finish on
            # this machine: killed after ~17 min (100 constraint states) and ~12 min (10 states); its
            # unconstrained least-squares core (same regressor and normal equations) is what fits the budget
            reg = DynamicsInformedRegressor(ds.n, basis)
            theta = least_squares(reg.normal_equations(train.q, train.qd, train.qdd, train.tau))
            pred = reg.regressor(test.q, test.qd, test.qdd) @ theta
            label = "least squares poly:2 (batch without the M >= eps I constraints)"
            p, status = reg.p, "closed form"
        else:
            m = identify(train, method, basis=basis)
            pred = _predict(m, test.q, test.qd, test.qdd)
            p, status = m.regressor.p, m.info.get("status", "-")
            label = f"{'constrained batch' if method == 'batch' else 'RLS'} {basis}"
        smse = np.mean((test.tau - pred) ** 2, axis=0) / var
        out["smse"][label] = (smse, p, time.perf_counter() - t0, status)
        progress.step(f"SARCOS {label}: joint-1 SMSE {smse[0]:.4f} ({time.perf_counter() - t0:.1f} s)")
    t0 = time.perf_counter()
    m = identify(ds, "rls", basis="linear")
    ap = np.array(m.info["apriori_rmse"])
    out["apriori_smse"] = ap**2 / np.var(ds.tau, axis=0)
    progress.step(f"SARCOS RLS over the whole file: a-priori joint-1 SMSE {out['apriori_smse'][0]:.4f} "
                  f"({time.perf_counter() - t0:.1f} s)")
    return out


def sarcos_text(r: dict, quick: bool) -> list[str]:
    header = ["model", "parameters", "trained on", "joint-1 SMSE", "SMSE joints 1-7", "solver status", "fit [s]"]
    table = []
    for label, (smse, p, s, status) in r["smse"].items():
        table.append([f"mfid {label}", p, f"first 70 % of this file ({r['train_N']} rows)", float(smse[0]), vec(smse),
                      status, s])
    table.append(["mfid RLS linear, one-step-ahead a-priori", 308, "the past samples of this file (online)",
                  float(r["apriori_smse"][0]), vec(r["apriori_smse"]), "-", "-"])
    for label, v in GPML_SMSE.items():
        table.append([f"GPML Table 2.1: {label}", "-", "44,484-row training file (not available here)", v, "-", "-",
                      "-"])
    return [
        "## 3. SARCOS inverse dynamics (GPML sec. 2.5), kinematics-free only",
        "",
        f"{r['N']} rows of `sarcos_inv_test.csv.gz`{' - QUICK: first 1500 only' if quick else ''} (no time stamps, "
        f"rows roughly in trajectory order); 70/30 split by row order: {r['train_N']} training, {r['test_N']} test "
        "rows. Standardized MSE = MSE / variance of the test targets (a-priori row: over the whole file).",
        "",
        markdown_table(header, table),
        "",
        "The published figures train on the 44,484-row SARCOS training file, which we do not have, and test on "
        "this file; ours train on 70 % of this file and test on the remaining 30 % (later rows, partly other "
        "motions), so the comparison is indicative only. The GPML linear-regression baseline is the closest "
        "like-for-like row for the linear basis. The constrained batch fit with the poly:2 basis (1288 parameters) "
        "did not finish within ~15 minutes on this machine; the poly:2 row is its unconstrained least-squares "
        "core (no M >= eps I constraints), which overfits 3114 rows.",
    ]


# ------------------------------------------------------------------------------------------------- main
def _figures(panda_r, ur10_r, sarcos_r, name, folder):
    joints = [f"j{j + 1}" for j in range(7)]
    series = {"CAD (URDF)": panda_r["cad"]}
    series.update({f"mfid {k}": v for k, v in panda_r["rmse"].items() if k in ("WLS", "physically consistent")})
    series["published, same log, last 30 %"] = PUBLISHED_SAME_DATA
    series["published, Table IV"] = PUBLISHED_TABLE_IV
    bar_chart(figure_path(f"{name}_panda", folder), joints, series, ylabel="torque RMSE [N m]",
              title="Panda (Gaz 2019 log): held-out torque RMSE, last 30 %")
    u = {"measured RMS": ur10_r["rms"], "CAD RMSE": ur10_r["cad"]["rmse"]}
    for k in ("physically consistent", "kinematics-free batch, linear basis"):
        if k in ur10_r["models"]:
            u[f"mfid {k} RMSE"] = ur10_r["models"][k]["rmse"]
    bar_chart(figure_path(f"{name}_ur10", folder), [f"j{j + 1}" for j in range(6)], u, ylabel="[N m]",
              title="UR10 pick-and-place: held-out torque RMSE vs the torque's RMS")
    labels = [k.split(" (")[0] for k in sarcos_r["smse"]] + ["RLS a-priori"] + [f"GPML {k}" for k in GPML_SMSE]
    values = [v[0][0] for v in sarcos_r["smse"].values()] + [sarcos_r["apriori_smse"][0]] + list(GPML_SMSE.values())
    bar_chart(figure_path(f"{name}_sarcos", folder), labels, {"joint-1 SMSE": values}, ylabel="standardized MSE",
              title="SARCOS joint 1", log=True)


def main(argv=None) -> str:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_output_arguments(parser, data=True)
    args = parse_args(parser, argv)
    name = output_name("real_logs", args.quick)
    progress = Progress(9 if args.quick else 16)
    with blas_threads(1):
        p = panda(args.quick, progress)
        u = ur10(args.quick, progress)
        s = sarcos(args.quick, progress)
    _figures(p, u, s, name, args.out)
    text = "\n".join(
        ["# Real logs: Panda, UR10, SARCOS", "",
         "QUICK RUN (smoke test: subsets of the logs, some fits skipped); the figures are not the results."
         if args.quick else "Full run.", ""]
        + panda_text(p, args.quick) + [""] + ur10_text(u, args.quick) + [""] + sarcos_text(s, args.quick)
        + ["", f"Figures: `{name}_panda.png`, `{name}_ur10.png`, `{name}_sarcos.png`. Total time "
           f"{progress.elapsed():.0f} s. Reproduce: `python validation/real_logs.py{' --quick' if args.quick else ''}`."])
    print(f"wrote {write_result(name, text, args.out)}")
    return text


if __name__ == "__main__":
    print(main())
