"""The seed paper reproduced: Figs. 2-6 (joint angles, tracking errors, torques, XY paths) and its claims.

Closed loops on the black-box plant (:func:`mfid.simulation.run_scenario`, the same plant, gains and seed
for every controller): ``paper-a`` (Table I gain sets, PID with the identity Jacobian = the paper's
"basic adaptive PID" against PID with the estimated Jacobian), ``paper-b`` (eq. 22 path with the
disturbance from t = 5 s: PID identity J, PID estimated J, MF-CTC, analytic CTC), ``paper-c``
(Table II, joint space: PID, MF-CTC, analytic CTC).  Then the arithmetic cost per control step
(Figs. 7-9): analytic flop counts next to measured controller times for 2, 4, 6 and 7 DoF
(planar2, a 4-DoF Panda with joints 5-7 locked, UR5, Panda), the RLS update alone on random
regressors of the controller's size p, and adaptive recall (MF-CTC ``recall_threshold``).

Every claim is printed next to our measurement with a column "agree?"; where we disagree we say so.

Run:  python validation/paper_reproduction.py            (about 70 s; with --write rewrites validation/results/paper_reproduction.md
                                                           and paper_*.png)
      python validation/paper_reproduction.py --quick    (short runs: paper_reproduction_quick.md, paper_*_quick.png)
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from mfid.control.scenarios import get_scenario, make_controller
from mfid.errors import MfidError
from mfid.estimators.rls import RecursiveLeastSquares
from mfid.plant import Plant
from mfid.regressors.dynamics_informed import DynamicsInformedRegressor
from mfid.robots import load_robot
from mfid.simulation import inverse_kinematics, run_scenario

from _common import parse_args, add_output_arguments, blas_threads, figure_path, markdown_table, output_name, write_result

LABELS = {"pid": "PID (identity J)", "pid-jac": "PID (estimated J)", "mfctc": "MF-CTC", "ctc": "analytic CTC",
          "pid-fixedJ": "PID (fixed J)"}
COLORS = {"pid": "tab:orange", "pid-jac": "tab:blue", "mfctc": "tab:green", "ctc": "tab:red",
          "pid-fixedJ": "tab:purple"}
PANDA4_LOCK = ["panda_joint5", "panda_joint6", "panda_joint7", "panda_finger_joint1", "panda_finger_joint2"]
WINDOW = 8  # WindowedJacobianEstimator default window (flop count)
FLOOR_K = {True: 50, False: 100}  # floor_every="auto" period, p < 150 / p >= 150


# ----------------------------------------------------------------------------- closed-loop runs
def _runs(duration):
    """All scenario runs: {(scenario, gain set or None, controller): ScenarioRun}."""
    plan = [("paper-a", g, c) for g in ("A1", "A2", "axes") for c in ("pid", "pid-jac")]
    plan += [("paper-b", None, c) for c in ("pid", "pid-jac", "mfctc", "ctc")]
    plan += [("paper-c", None, c) for c in ("pid", "mfctc", "ctc")]
    out = {}
    for sc, g, c in plan:
        t0 = time.perf_counter()
        out[(sc, g, c)] = run_scenario(sc, c, seed=0, duration=duration, gains=g)
        s = out[(sc, g, c)].summary
        print(f"  {sc} {g or ''} {c}: RMSE after warm-up {s['tracking_rmse_total_after_warmup']:.4g} {s['units']}, "
              f"controller {1e6 * s['controller_seconds_per_step']:.1f} us/step ({time.perf_counter() - t0:.1f} s)",
              flush=True)
    return out


def _rmse(run):
    return run.summary["tracking_rmse_total_after_warmup"]


def _ctrl_us(run):
    return 1e6 * run.summary["controller_seconds_per_step"]


# ----------------------------------------------------------------------------- flop counts
def flops(kind: str, n: int, m: int, p: int) -> float:
    """Leading-order floating-point operations per control step (formulas in the Markdown text)."""
    pid = 2 * n * m + 20 * m  # F = Kp(e) e + Kd(e) ed + Ki int e (tanh schedule) and J^T F
    if kind in ("pid", "pid-fixedJ"):
        return pid
    jac = 2 * WINDOW * n * (n + m) + n**3 / 3 + 2 * m * n**2  # windowed weighted Tikhonov LS of J
    if kind == "pid-jac":
        return pid + jac
    if kind == "ctc":  # matrix form M qdd_ref + C qd + G (the paper's O(n^2)); ours runs RNEA, O(n)
        return 4 * n**2 + n + (2 * m * n + 2 * m * m * n if m != n else 0)
    if kind == "rls":
        return rls_flops(n, p)
    if kind == "mfctc":  # PID with J estimate + Y(q, qd, qdd_ref) theta + one RLS update
        return pid + jac + 2 * n * p + rls_flops(n, p)
    raise ValueError(kind)


def rls_flops(n: int, p: int, skipped: bool = False) -> float:
    """RLS Kalman update (floor every K): A = P Y^T (2 n p^2), S = Y A (2 n^2 p), Cholesky n^3 / 3, B = L^-1 A^T
    (n^2 p), theta (2 n p), downdate P - B^T B (n p^2 with the BLAS upper-triangle syrk for p >= 64,
    2 n p^2 otherwise) and the periodic floor (8/3 p^3 / K).  A sample skipped by adaptive recall still
    pays A, S and the Cholesky (the gate needs e^T S^-1 e)."""
    gate = 2 * n * p**2 + 2 * n**2 * p + n**3 / 3
    if skipped:
        return gate
    down = (1 if p >= 64 else 2) * n * p**2
    return gate + n**2 * p + 2 * n * p + down + (8 / 3) * p**3 / FLOOR_K[p < 150]


# ----------------------------------------------------------------------------- timing per DoF
def _arm_cases():
    """(label, robot, scenario) for 2, 4, 6, 7 DoF."""
    panda4 = load_robot("panda", lock=PANDA4_LOCK)
    return [("planar2", load_robot("planar2"), get_scenario("paper-b")),
            ("panda, 4 joints", panda4, get_scenario("panda-task").replace(name="panda4-task", q0=(0.0, -0.785, 0.0, -2.356))),
            ("ur5", load_robot("ur5"), get_scenario("ur5-task")),
            ("panda", load_robot("panda"), get_scenario("panda-task"))]


def _time_controller(rob, sc, kind, steps):
    """Thread CPU time per command() of controller `kind` closing the loop on the plant (no disturbance,
    no payload, no noise) for `steps` steps; seconds per step and the steps run."""
    if sc.q0 is not None:
        q0 = np.asarray(sc.q0, float)
        ref = sc.make_reference(rob.end_effector(q0))
    else:
        ref = sc.make_reference(None)
        q0 = inverse_kinematics(rob, ref(0.0)[0], sc.q_guess)
    x0 = rob.end_effector(q0)
    limit = sc.torque_limit if sc.torque_limit is not None else "urdf"
    plant = Plant(rob, dt=sc.dt, q0=q0, torque_limit=limit)
    options = {}
    if kind == "pid-fixedJ":  # the basic PID's O(n m) cost where J = I is impossible (m != n): J fixed at q0
        J0 = rob.jacobian(q0)
        options["jacobian"] = lambda q: J0
    if kind == "mfctc":  # the paper's update (the whole sample), whose flops the table counts
        options["learn_rows"] = None
    ctrl = make_controller("pid-jac" if kind == "pid-fixedJ" else kind, sc, robot=rob, reference=ref, x0=x0,
                           truth=rob, **options)
    meas = plant.measure()
    total, done = 0.0, 0
    for _ in range(steps):
        a = time.thread_time()
        tau = ctrl.command(meas)
        total += time.thread_time() - a
        done += 1
        try:
            meas = plant.step(tau)
        except MfidError:
            break
    return total / max(done, 1), done


def _time_rls(n, p, updates, rng, kind="periodic-floor"):
    """Seconds per RLS update on random regressors Y (n, p) ~ N(0, 1) and torques (no recall)."""
    est = (RecursiveLeastSquares(0.98, floor_every="auto") if kind == "periodic-floor"
           else RecursiveLeastSquares(0.98, alpha=1e4, floor_every=None))
    Ys = rng.standard_normal((updates, n, p))
    taus = rng.standard_normal((updates, n))
    est.update(Ys[0], taus[0])  # allocation / first-sample setup outside the timing
    a = time.thread_time()
    for k in range(1, updates):
        est.update(Ys[k], taus[k])
    return (time.thread_time() - a) / (updates - 1)


def cost_table(steps, rls_updates, lib_updates):
    rng = np.random.default_rng(0)
    rows, raw = [], []
    for label, rob, sc in _arm_cases():
        n, m = rob.n, rob.m
        p = DynamicsInformedRegressor(n, "linear", damping=True, stiffness=True).p
        kinds = (["pid"] if n == m else []) + ["pid-fixedJ", "pid-jac", "ctc", "mfctc"]
        times = {}
        for kind in kinds:
            sec, done = _time_controller(rob, sc, kind, steps)
            times[kind] = sec
            print(f"  {label}: {kind} {1e6 * sec:.1f} us/step over {done} steps", flush=True)
        with blas_threads(1):
            rls_s = _time_rls(n, p, rls_updates, rng)
            lib_s = _time_rls(n, p, lib_updates, rng, kind="floor")
        times["rls"], times["rls-lib"] = rls_s, lib_s
        raw.append(dict(label=label, n=n, m=m, p=p, times=times))
        cell = lambda k: f"{flops(k, n, m, p):.3g} / {1e6 * times[k]:.1f}" if k in times else "-"  # noqa: E731
        rows.append([label, n, m, p, cell("pid"), cell("pid-fixedJ"), cell("pid-jac"), cell("ctc"), cell("mfctc"),
                     f"{rls_flops(n, p):.3g} / {1e6 * rls_s:.1f}", f"{1e6 * lib_s:.1f}"])
    header = ["arm", "n", "m", "p", "PID identity J", "PID fixed J", "PID estimated J", "analytic CTC", "MF-CTC",
              "RLS update alone", "library RLS (floor every step) [us]"]
    return header, rows, raw


def _slope(x, y):
    """Least-squares exponent of y ~ x^k in log-log."""
    return float(np.polyfit(np.log(np.asarray(x, float)), np.log(np.asarray(y, float)), 1)[0])


def recall_table(duration_b, duration_panda):
    """MF-CTC with adaptive recall: update fraction, controller time and RMSE against no recall."""
    variants = [("none", {}), ("r = 0.1", {"recall_threshold": 0.1}), ("r = 1", {"recall_threshold": 1.0}),
                ("r = 1, no uncertainty gate", "nogate")]
    rows, raw = [], []
    for sc, dur in (("paper-b", duration_b), ("panda-task", duration_panda)):
        base = None
        for name, opts in variants:
            if opts == "nogate":
                opts = {"estimator": RecursiveLeastSquares(0.98, floor_every="auto", recall_threshold=1.0,
                                                   recall_uncertainty=None)}
            opts = {**opts, "learn_rows": None}  # the paper's whole-sample update, as its adaptive recall
            s = run_scenario(sc, "mfctc", seed=0, duration=dur, controller_options=opts, jacobian_error=False).summary
            us = 1e6 * s["controller_seconds_per_step"]
            if base is None:
                base = (us, s["tracking_rmse_total_after_warmup"])
            saved = 1 - us / base[0]
            n, p = s["n"], s["rls_parameters"]
            f = s["rls_update_fraction"]
            # flops of the RLS per step: updates pay the full update, skipped samples the gate
            fl = f * rls_flops(n, p) + (1 - f) * rls_flops(n, p, skipped=True)
            rows.append([sc, name, f, s["tracking_rmse_total_after_warmup"] * 1e3, us, 100 * saved,
                         100 * (1 - fl / rls_flops(n, p))])
            raw.append(dict(scenario=sc, variant=name, fraction=f, us=us, saved=saved,
                            rmse=s["tracking_rmse_total_after_warmup"], diverged=s["diverged"]))
            print(f"  recall {sc} {name}: fraction {f:.3f}, {us:.1f} us/step, RMSE {raw[-1]['rmse']:.3g} m", flush=True)
    header = ["scenario", "recall", "update fraction", "RMSE after warm-up [mm]", "controller [us/step]",
              "time saved [%]", "RLS flops saved [%]"]
    return header, rows, raw


# ----------------------------------------------------------------------------- figures
def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _scenario_figure(path, title, runs, kinds, space, rob):
    """2x2: joint angles, tracking-error norm, torques, end-effector XY path against the target."""
    plt = _plt()
    fig, ax = plt.subplots(2, 2, figsize=(11, 7.5))
    first = runs[kinds[0]]
    t = first.log["t"]
    for kind in kinds:
        log = runs[kind].log
        c = COLORS[kind]
        for j, ls in ((0, "-"), (1, "--")):
            ax[0, 0].plot(log["t"], log["true_q"][:, j], ls, color=c, lw=1, label=f"{LABELS[kind]} q{j + 1}")
            ax[1, 0].plot(log["t"], log["true_tau"][:, j], ls, color=c, lw=0.8, label=f"{LABELS[kind]} tau{j + 1}")
        e = np.linalg.norm(log["error"], axis=1)
        ax[0, 1].semilogy(log["t"], np.maximum(e, 1e-9), color=c, lw=1, label=LABELS[kind])
        ax[1, 1].plot(log["true_x"][:, 0], log["true_x"][:, 1], color=c, lw=1, label=LABELS[kind])
    if space == "joint":
        for j, ls in ((0, "-"), (1, "--")):
            ax[0, 0].plot(t, first.log["target"][:, j], ls, color="k", lw=0.8, label=f"q{j + 1} desired")
        target_xy = rob.end_effector(first.log["target"])
    else:
        target_xy = first.log["target"]
    ax[1, 1].plot(target_xy[:, 0], target_xy[:, 1], "k:", lw=1.5, label="target")
    ax[0, 0].set(xlabel="t [s]", ylabel="joint angle [rad]", title="joint angles")
    ax[0, 1].set(xlabel="t [s]", ylabel=f"|error| [{'rad' if space == 'joint' else 'm'}]", title="tracking error")
    ax[1, 0].set(xlabel="t [s]", ylabel="torque [N m]", title="applied torques")
    ax[1, 1].set(xlabel="x [m]", ylabel="y [m]", title="end-effector path")
    ax[1, 1].set_aspect("equal", adjustable="datalim")
    for a in ax.flat:
        a.grid(alpha=0.3)
        a.legend(fontsize=6, ncol=2)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _paper_a_figure(path, runs):
    plt = _plt()
    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    for (g, ls) in (("A1", "-"), ("A2", "--"), ("axes", ":")):
        for kind in ("pid", "pid-jac"):
            log = runs[("paper-a", g, kind)].log
            e = np.linalg.norm(log["error"], axis=1)
            ax[0].semilogy(log["t"], np.maximum(e, 1e-9), ls, color=COLORS[kind], lw=1, label=f"{LABELS[kind]} {g}")
            ax[1].plot(log["true_x"][:, 0], log["true_x"][:, 1], ls, color=COLORS[kind], lw=1,
                       label=f"{LABELS[kind]} {g}")
    tgt = runs[("paper-a", "A1", "pid")].log["target"]
    ax[1].plot(tgt[:, 0], tgt[:, 1], "k:", lw=1.5, label="target")
    ax[0].set(xlabel="t [s]", ylabel="|error| [m]", title="paper-a: tracking error per gain set")
    ax[1].set(xlabel="x [m]", ylabel="y [m]", title="paper-a: end-effector path")
    for a in ax:
        a.grid(alpha=0.3)
        a.legend(fontsize=6, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _cost_figure(path, raw, recall_raw):
    plt = _plt()
    fig, ax = plt.subplots(1, 3, figsize=(14, 4))
    ns = [r["n"] for r in raw]
    for kind in ("pid-fixedJ", "pid-jac", "ctc", "mfctc", "rls"):
        ax[0].loglog(ns, [1e6 * r["times"][kind] for r in raw], "o-", color=COLORS.get(kind, "k"),
                     label=LABELS.get(kind, "RLS update alone"))
        ax[1].loglog(ns, [flops(kind, r["n"], r["m"], r["p"]) for r in raw], "o-", color=COLORS.get(kind, "k"),
                     label=LABELS.get(kind, "RLS update alone"))
    ax[0].set(xlabel="DoF n", ylabel="time per step [us]", title="measured (thread CPU time)")
    ax[1].set(xlabel="DoF n", ylabel="flops per step", title="analytic flop count")
    for a in ax[:2]:
        a.set_xticks(ns)
        a.set_xticklabels([str(n) for n in ns])
    labels = [f"{r['scenario']}\n{r['variant']}" for r in recall_raw]
    ax[2].bar(range(len(labels)), [100 * r["fraction"] for r in recall_raw], color="tab:green", label="update fraction [%]")
    ax[2].bar(range(len(labels)), [100 * r["saved"] for r in recall_raw], width=0.4, color="tab:red",
              label="controller time saved [%]")
    ax[2].set_xticks(range(len(labels)))
    ax[2].set_xticklabels(labels, fontsize=6, rotation=30, ha="right")
    ax[2].set(title="adaptive recall (MF-CTC)")
    for a in ax:
        a.grid(alpha=0.3)
        a.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


# ----------------------------------------------------------------------------- claims
def _window_rmse(run, t0, t1):
    t = run.log["t"]
    sel = (t >= t0) & (t < t1)
    return float(np.sqrt(np.mean(np.sum(run.log["error"][sel] ** 2, axis=1))))


def _agree(ok: bool, partly: bool = False) -> str:
    return "yes" if ok else ("partly" if partly else "**no**")


def claims(runs, cost_raw, recall_raw):
    rows, notes = [], []
    # 1. paper-a: Jacobian estimation +32 % at 2.8x compute
    for g in ("A1", "A2", "axes"):
        a, b = runs[("paper-a", g, "pid")], runs[("paper-a", g, "pid-jac")]
        gain = 100 * (1 - _rmse(b) / _rmse(a))
        ratio = _ctrl_us(b) / _ctrl_us(a)
        close = abs(gain - 32) <= 16 and 2.1 <= ratio <= 3.5  # +-50 % of 32 %, +-25 % of 2.8x
        rows.append([f"paper-a {g}: Jacobian estimation improves tracking by 32 % at 2.8x the compute",
                     f"RMSE {1e3 * _rmse(a):.2f} -> {1e3 * _rmse(b):.2f} mm ({gain:+.0f} %), "
                     f"compute {_ctrl_us(a):.0f} -> {_ctrl_us(b):.0f} us/step ({ratio:.2f}x)",
                     _agree(close, gain > 0)])
    gains = [100 * (1 - _rmse(runs[("paper-a", g, "pid-jac")]) / _rmse(runs[("paper-a", g, "pid")]))
             for g in ("A1", "A2", "axes")]
    ratios = [_ctrl_us(runs[("paper-a", g, "pid-jac")]) / _ctrl_us(runs[("paper-a", g, "pid")]) for g in ("A1", "A2", "axes")]
    notes.append(f"paper-a: Jacobian estimation changes the RMSE by {min(gains):+.0f} % to {max(gains):+.0f} % depending on "
                 f"the gain set (paper: 32 %), at {min(ratios):.2f}-{max(ratios):.2f}x the controller time per step "
                 "(paper: 2.8x; our per-step numerics are compiled (numba), so the time is mostly the fixed cost of a few "
                 "Python-level calls per step; the flop ratio is in the cost table).")
    # 1b. the same on paper-b
    a, b = runs[("paper-b", None, "pid")], runs[("paper-b", None, "pid-jac")]
    gain = 100 * (1 - _rmse(b) / _rmse(a))
    rows.append(["paper-b: PID with the estimated Jacobian tracks better than with the identity",
                 f"RMSE {1e3 * _rmse(a):.2f} (identity) vs {1e3 * _rmse(b):.2f} mm (estimated) ({gain:+.0f} %), "
                 f"compute {_ctrl_us(b) / _ctrl_us(a):.2f}x", _agree(gain > 0)])
    if gain <= 0:
        notes.append(f"On paper-b (Kp = 70, with the disturbance) the identity-Jacobian PID tracks better than the "
                     f"estimated-Jacobian PID ({1e3 * _rmse(a):.1f} vs {1e3 * _rmse(b):.1f} mm): we do not reproduce "
                     "an advantage of Jacobian estimation there.")
    # 2. MF-CTC beats PID-J (paper-b)
    mf, pj, ctc = (runs[("paper-b", None, k)] for k in ("mfctc", "pid-jac", "ctc"))
    r = _rmse(mf) / _rmse(pj)
    rows.append(["paper-b (same P, D gains): MF-CTC beats PID with the estimated Jacobian (must show: <= 0.5x)",
                 f"RMSE after 1 s {1e3 * _rmse(mf):.3g} vs {1e3 * _rmse(pj):.3g} mm (ratio {r:.3g})", _agree(r <= 0.5, r < 1)])
    # 3. analytic CTC beats MF-CTC
    for sc in ("paper-b", "paper-c"):
        mf, ctc = runs[(sc, None, "mfctc")], runs[(sc, None, "ctc")]
        k = 1e3
        unit = "mm" if sc == "paper-b" else "mrad"
        extra, verdict = "", _agree(_rmse(ctc) < _rmse(mf))
        pre = None
        if sc == "paper-b" and mf.log["t"][-1] > 5.0:
            pre = (_window_rmse(ctc, 1.0, 5.0), _window_rmse(mf, 1.0, 5.0))
            extra = f"; before the disturbance (1-5 s): CTC {k * pre[0]:.3g} vs MF-CTC {k * pre[1]:.3g} mm"
            verdict += f" after 1 s; {'yes' if pre[0] < pre[1] else 'no'} before the disturbance (1-5 s)"
        rows.append([f"{sc}: analytic CTC beats MF-CTC" + (" (must show: MF-CTC within 2x CTC)" if sc == "paper-c" else ""),
                     f"RMSE after 1 s: CTC {k * _rmse(ctc):.3g} vs MF-CTC {k * _rmse(mf):.3g} {unit} "
                     f"(MF-CTC / CTC = {_rmse(mf) / _rmse(ctc):.3g}){extra}", verdict])
        if _rmse(ctc) >= _rmse(mf):
            why = ("the analytic CTC knows the rigid-body dynamics but not the disturbance torque [0.5 sin 2t, 0.3 cos 3t] "
                   "from t = 5 s, which MF-CTC's RLS (memory 50 ms at lam = 0.98) absorbs into its model; MF-CTC also "
                   "keeps the PID feedback J^T F on top of its feed-forward" if sc == "paper-b" else
                   "the analytic CTC has the exact dynamics, so its residual comes from its outer loop "
                   "(Kp = 50 1/s^2, Kd = 10 1/s) acting on the discretisation error; MF-CTC's learned feed-forward "
                   "plus the PID feedback leaves less; not investigated further")
            if pre is not None and pre[0] < pre[1]:
                why += (f"; without the disturbance (1-5 s) the paper's ranking does hold: CTC {k * pre[0]:.3g} vs "
                        f"MF-CTC {k * pre[1]:.3g} mm")
            notes.append(f"On {sc} MF-CTC tracks better than the analytic CTC ({k * _rmse(mf):.3g} vs "
                         f"{k * _rmse(ctc):.3g} {unit}): we do not reproduce the paper's ranking CTC > MF-CTC ({why}).")
    # 4. cost scaling
    ns = [c["n"] for c in cost_raw]
    ps = [c["p"] for c in cost_raw]
    t = lambda k: [c["times"][k] for c in cost_raw]  # noqa: E731
    k_pid, k_ctc = _slope(ns, t("pid-fixedJ")), _slope(ns, t("ctc"))
    big = [i for i, p in enumerate(ps) if p >= 64]
    k_rls = _slope([ps[i] for i in big], [t("rls")[i] for i in big])
    k_rls_fl = _slope([ps[i] for i in big], [rls_flops(ns[i], ps[i]) for i in big])
    rows.append(["PID arithmetic cost O(n)",
                 f"flops 2nm + 20m = {flops('pid-fixedJ', 2, 2, 0):.0f} -> {flops('pid-fixedJ', 7, 3, 0):.0f} (n = 2 -> 7); "
                 f"measured {1e6 * t('pid-fixedJ')[0]:.0f} -> {1e6 * t('pid-fixedJ')[-1]:.0f} us, exponent in n {k_pid:.2f}",
                 "yes (flops); measured time is overhead-bound" if k_pid <= 1.3 else "**no**"])
    rows.append(["CTC arithmetic cost O(n^2)",
                 f"matrix form 4n^2 + n flops; ours runs RNEA (O(n)); measured {1e6 * t('ctc')[0]:.0f} -> "
                 f"{1e6 * t('ctc')[-1]:.0f} us, exponent in n {k_ctc:.2f}",
                 "yes (flops; RNEA is even O(n)); measured time is overhead-bound" if k_ctc <= 2.3 else "**no**"])
    rows.append(["RLS arithmetic cost O(p^2)",
                 f"Kalman update ~ 3np^2 + 3n^2p (+ floor 8p^3/(3K)); p = {ps} for n = {ns}; measured "
                 f"{', '.join(f'{1e6 * x:.0f}' for x in t('rls'))} us; exponent in p (p >= 64) {k_rls:.2f} "
                 f"(flop formula {k_rls_fl:.2f}: n grows with p)",
                 "partly: O(p^2) per output, O(n p^2) per update; measured growth slower" if k_rls <= 2.6 else "**no**"])
    notes.append(f"Cost: the measured RLS update time grows like p^{k_rls:.1f} across these arms, well below its flop count "
                 f"(p^{k_rls_fl:.1f}: O(p^2) per torque component times n, and n grows with p, p ~ 6 n^2 for the linear "
                 "dynamics-informed basis, so O(n p^2) = O(n^5) per update); at these sizes (at most 2.8 Mflop, about "
                 "0.4 ms) per-call overhead and memory traffic, not arithmetic, set the time. Below ~100 parameters "
                 "the fixed cost per step (Python-level calls into the compiled kernels, ~1 us each; the analytic CTC "
                 "calls Pinocchio and numpy from Python, hence its ~90 us) dominates every controller, so the measured "
                 "exponents of the PID and CTC are far below their flop counts' exponents.")
    # 5. adaptive recall
    for sc in ("paper-b", "panda-task"):
        rr = [r for r in recall_raw if r["scenario"] == sc]
        best = min(rr[1:], key=lambda r: r["us"])
        base = rr[0]
        rows.append([f"{sc}: adaptive recall saves computation (Figs. 8-9)",
                     f"best variant '{best['variant']}': update fraction {best['fraction']:.3f}, controller time "
                     f"{100 * best['saved']:.0f} % lower, RMSE {1e3 * base['rmse']:.3g} -> {1e3 * best['rmse']:.3g} mm",
                     "yes" if best["saved"] >= 0.2 and best["rmse"] <= 2 * base["rmse"] else
                     (f"partly: saves {100 * best['saved']:.0f} % of the step at {best['rmse'] / base['rmse']:.0f}x the RMSE"
                      if best["saved"] > 0.02 else "**no**")])
    skip = {p_: rls_flops(n_, p_, skipped=True) / rls_flops(n_, p_) for n_, p_ in ((2, 18), (7, 308))}
    notes.append("Adaptive recall: a skipped sample still pays P Y^T, Y P Y^T and the Cholesky factor (the gate needs "
                 f"e^T S^-1 e): {100 * skip[18]:.0f} % of an update's flops for planar2 (p = 18), {100 * skip[308]:.0f} % "
                 "for the Panda (p = 308), so even a 1 % update fraction saves only about half of the RLS flops, and the "
                 "RLS is only part of the controller step. With the default uncertainty gate the Panda still updates on "
                 "most samples; where recall does skip most samples the tracking RMSE grows (recall table).")
    return rows, notes


# ----------------------------------------------------------------------------- main
def main(argv=None) -> str:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_output_arguments(parser)
    args = parse_args(parser, argv)
    name = output_name("paper_reproduction", args.quick)
    sfx = "_quick" if args.quick else ""
    # quick: 2 s closed loops (1 s after the warm-up), 150 timed steps per controller and arm
    duration = 2.0 if args.quick else None
    steps, rls_updates, lib_updates = (150, 60, 20) if args.quick else (2000, 1000, 200)
    dur_b, dur_panda = (2.0, 1.5) if args.quick else (10.0, 3.0)
    t_start = time.perf_counter()
    print("closed-loop scenarios", flush=True)
    runs = _runs(duration)
    print("cost per step", flush=True)
    cost_header, cost_rows, cost_raw = cost_table(steps, rls_updates, lib_updates)
    print("adaptive recall", flush=True)
    rec_header, rec_rows, rec_raw = recall_table(dur_b, dur_panda)
    claim_rows, notes = claims(runs, cost_raw, rec_raw)

    planar = load_robot("planar2")
    figs = [
        _paper_a_figure(figure_path(f"paper_a{sfx}", args.out), runs),
        _scenario_figure(figure_path(f"paper_b{sfx}", args.out), "paper-b: eq. 22 path, disturbance from t = 5 s",
                         {k: runs[("paper-b", None, k)] for k in ("pid", "pid-jac", "mfctc", "ctc")},
                         ["pid", "pid-jac", "mfctc", "ctc"], "task", planar),
        _scenario_figure(figure_path(f"paper_c{sfx}", args.out), "paper-c: joint space q_des = [sin 0.5t, sin 0.8t]",
                         {k: runs[("paper-c", None, k)] for k in ("pid", "mfctc", "ctc")},
                         ["pid", "mfctc", "ctc"], "joint", planar),
        _cost_figure(figure_path(f"paper_cost{sfx}", args.out), cost_raw, rec_raw),
    ]
    run_rows = []
    for (sc, g, c), r in runs.items():
        s = r.summary
        k = 1e3
        run_rows.append([sc + (f" {g}" if g else ""), LABELS[c], s["duration"], k * s["tracking_rmse_total"],
                         k * s["tracking_rmse_total_after_warmup"], k * s["tracking_max_error_after_warmup"],
                         float(np.linalg.norm(s["tau_rms"])), s["saturated_fraction"],
                         s.get("jacobian_error_median_after_warmup", "-") if c != "pid" else "-",
                         1e6 * s["controller_seconds_per_step"], "yes" if s["diverged"] else "no"])
    run_header = ["scenario", "controller", "duration [s]", "RMSE [mm or mrad]", "RMSE after 1 s", "max error after 1 s",
                  "|tau RMS| [N m]", "saturated fraction", "median J error after 1 s", "controller [us/step]",
                  "diverged"]
    elapsed = time.perf_counter() - t_start
    text = "\n".join([
        "# The seed paper reproduced: tracking (Figs. 2-6), claims and cost per step (Figs. 7-9)" + (" (quick)" if args.quick else ""),
        "",
        "Same plant (planar2, torque limit 18 N m, dt = 1 ms), seed 0, no measurement noise, same P/I/D gains per scenario "
        "for the PIDs and MF-CTC; the analytic CTC gets Pinocchio's true dynamics. RMSE: norm of the task error "
        "(paper-a, paper-b: mm) or joint error (paper-c: mrad) against the true position, after the 1 s warm-up unless "
        f"noted.{' Quick mode: 2 s runs, short timings.' if args.quick else ''}",
        "",
        "## Claims",
        "",
        markdown_table(["claim (paper)", "our measurement", "agree?"], claim_rows),
        "",
        *[f"- {n}" for n in notes],
        "",
        "## Closed-loop runs",
        "",
        markdown_table(run_header, run_rows),
        "",
        "paper-c is joint space: its PID is the joint PID (identity Jacobian by definition), so 'PID (estimated J)' does "
        "not apply there.",
        "",
        "## Cost per control step (flops / measured us)",
        "",
        "Each cell: analytic flops / measured thread CPU time of `command()` in microseconds (mean over "
        f"{steps} closed-loop steps on the plant, no disturbance, same machine: 2 shared cores). 'PID fixed J' is the "
        "task-space PID with J frozen at the start posture (the basic PID's cost where J = I is impossible, m != n). "
        "The RLS update alone is timed on random regressors of the controller's size p "
        f"({rls_updates} updates, `RecursiveLeastSquares(floor_every='auto')`, lam = 0.98) and the library's `RecursiveLeastSquares` "
        f"(information floor solved every step, {lib_updates} updates).",
        "",
        markdown_table(cost_header, cost_rows),
        "",
        "Flop formulas (leading terms per step; n joints, m task axes, p RLS parameters, W = 8 Jacobian window, "
        "K = floor period 50 (p < 150) or 100):",
        "",
        "- PID (identity or fixed J): `2 n m + 20 m` (tanh-scheduled P, I, D on m axes and J^T F) -- O(n).",
        "- PID with the estimated J: the above + `2 W n (n + m) + n^3/3 + 2 m n^2` (windowed weighted Tikhonov LS).",
        "- analytic CTC, matrix form `M qdd + C qd + G`: `4 n^2 + n` (+ `2 m n + 2 m^2 n` for the task-space "
        "pseudo-inverse) -- O(n^2); our implementation evaluates RNEA, which is O(n).",
        "- RLS Kalman update: `2 n p^2` (P Y^T) + `2 n^2 p` (Y P Y^T) + `n^3/3` (Cholesky) + `n^2 p` + `2 n p` + "
        "`n p^2` (syrk downdate, p >= 64; `2 n p^2` below) + `8 p^3 / (3 K)` (periodic floor) -- O(n p^2); a sample "
        "skipped by adaptive recall costs `2 n p^2 + 2 n^2 p + n^3/3`.",
        "- MF-CTC: PID with estimated J + `2 n p` (Y theta) + one RLS update.",
        "",
        "## Adaptive recall (MF-CTC `recall_threshold`)",
        "",
        f"paper-b {dur_b:g} s and panda-task {dur_panda:g} s, seed 0. 'no uncertainty gate': a `RecursiveLeastSquares(floor_every=\"auto\")` with "
        "`recall_uncertainty=None` passed as the MF-CTC estimator (updates only on innovation above the threshold "
        "or after 100 skipped samples). RLS flops saved: from the formula above and the update fraction.",
        "",
        markdown_table(rec_header, rec_rows),
        "",
        "Figures: " + ", ".join(f"`{f.name}`" for f in figs) + " (paper_a: Table I gain sets; paper_b, paper_c: "
        "joint angles, tracking error, torques, end-effector path against the target, as in Figs. 2-6; paper_cost: "
        "Figs. 7-9).",
        "",
        f"Run time: {elapsed:.0f} s.",
        "",
        f"Reproduce: `python validation/paper_reproduction.py{' --quick' if args.quick else ''}`.",
    ])
    print(f"wrote {write_result(name, text, args.out)}")
    return text


if __name__ == "__main__":
    print(main())
