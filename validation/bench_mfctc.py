"""Per-step cost of the Panda model-free CTC beside the PID steps, and the closed loop in real-time factor.

Scenario ``panda-task`` (7 joints, 3-D task space, 1 kHz, the 0.1 m circle; the payload step at 5 s is
inside the closed-loop run): the controllers are built by :func:`mfid.control.scenarios.make_controller`
exactly as ``mfid collect`` builds them and close the loop on :class:`mfid.plant.Plant`.  Printed side by
side in one run, per ``command()`` call, after a 100-step warm-up (compilation and cache loading are
reported apart, as the first call's time):

* ``mfctc`` -- the model-free CTC (linear basis, p = 308, RLS with lam = 0.98 per sample, the information floor
  ``floor_every="spread"`` carried by every update): the default ``learn_rows="auto"`` gives the RLS one of the 7
  joint equations of each learning sample per update, the joints in turn, forgetting lam^(1/7) per update (one
  floor row); ``learn_rows=2`` two of them; ``learn_rows=None`` the whole sample (the paper's update, 3 floor
  rows), also with ``floor_every="auto"`` (the same floor as one O(p^3) step every 100 updates) and ``None``
  (the floor step on every step once reached); each also timed against
  its own RLS sample in the same loop (``rls_step`` on a copy of the controller's RLS state, called right
  after ``command()``: "step - RLS (paired)" is the median over the steps of the difference, the cost of
  everything else in the step),
* ``pid-jac`` -- the same task-space PID with the estimated Jacobian, without the learned model,
* both also with ``fused=False``: the same kernels called one by one from Python (the step as it was before
  it became one compiled call; the same results),
* ``JointPID`` -- a joint-space PID holding the start posture (the cheapest per-step reference),
* the bare RLS sample of the default controller and of the paper's update (that one also with
  ``ALT_FLOOR_ROWS`` spread-floor rows per update: fewer rows, a longer floor cycle C and a weaker bound
  lam^-C p_max) and a dgemm of 2 n p^2 flops (the paper's update), for scale, interleaved call by call,
* the controller's estimates against a float64 numpy reference of the same Kalman recursion (textbook
  gain and covariance update, the spread floor's rows included) replayed on the samples the controller
  learned from in a closed-loop run of ``CHECK_STEPS`` steps (largest relative difference of theta and P),

as median, 99th percentile and maximum of this thread's CPU time per step (robust against other processes on
a shared machine), the share of steps over 1 ms, and the closed loop (controller + plant) as real-time factor =
simulated time / CPU time, with ``os.getloadavg()`` (1 min) beside each row.  Beside the speed of the MF-CTC
variants and the PID, their tracking quality: the RMSE of the true end-effector position error after the
scenario's warm-up (1 s) in a ``run_scenario`` closed loop of ``RMSE_SECONDS`` (quick: ``RMSE_SECONDS_QUICK``) s, in mm.
Targets (issue 15): MF-CTC median and p99 <= 100 us, closed loop >= 5x real time.

Run: ``python3 validation/bench_mfctc.py [--quick] [--write] [--data-dir DIR]``; ``--write`` rewrites
``validation/results/bench_mfctc.md``.  ``--data-dir`` is accepted for symmetry with bench_rls.py (this
benchmark reads no data).
"""

from __future__ import annotations

import os
import platform
import time

import numpy as np
from threadpoolctl import threadpool_limits

from scipy.linalg.blas import dgemm

from mfid.control import JointPID
from mfid.estimators import RecursiveLeastSquares
from mfid.estimators._rls_kernels import rls_step
from mfid.estimators.rls import spread_floor_rows
from mfid.control.scenarios import get_scenario, make_controller
from mfid.plant import Plant
from mfid.robots import load_robot
from mfid.simulation import run_scenario

from _bench import bench_main  # noqa: E402  (validation/ helper, the script's folder)

SCENARIO = "panda-task"
WARMUP = 100
TARGET_US = 100.0
TARGET_RTF = 5.0
CHECK_STEPS = 2000
#: the RLS sample is also timed with these numbers of spread-floor rows per update (1: the shortest
#: update, a cycle of p updates; 4: ceil(p / K), the rule before spread_floor_rows)
ALT_FLOOR_ROWS = (1, 4)
#: duration [s] of the closed loops whose tracking RMSE after warm-up is printed (the scenario's 10 s: the
#: payload step at 5 s included)
RMSE_SECONDS, RMSE_SECONDS_QUICK = 10.0, 3.0


def _setup(kind: str, **options):
    sc = get_scenario(SCENARIO)
    rob = load_robot(sc.robot)
    q0 = np.asarray(sc.q0, dtype=float)
    x0 = rob.end_effector(q0)
    limit = sc.torque_limit if sc.torque_limit is not None else "urdf"
    plant = Plant(rob, dt=sc.dt, q0=q0, torque_limit=limit)
    if kind == "JointPID":
        hold = (q0.copy(), np.zeros(rob.n), np.zeros(rob.n))
        ctrl = JointPID(lambda t: hold, 400.0, 40.0, dt=sc.dt, torque_limit=rob.effort_limit)
    else:
        ctrl = make_controller(kind, sc, robot=rob, reference=sc.make_reference(x0), x0=x0, truth=rob, **options)
    return sc, plant, ctrl


def time_controller(kind: str, steps: int, **options) -> dict:
    """Per-step CPU times [s] of command() and of plant.step over `steps` closed-loop steps; for the MF-CTC
    also of its RLS sample alone (``rls_step`` on a copy of the controller's RLS state taken after the
    warm-up, on the rows of the step's regressor that the controller's state has outputs, called right
    after command())."""
    sc, plant, ctrl = _setup(kind, **options)
    meas = plant.measure()
    clock = time.thread_time_ns
    a = clock()
    tau = ctrl.command(meas)
    first = (clock() - a) * 1e-9
    meas = plant.step(tau)
    ctrl_t = np.empty(WARMUP + steps)
    plant_t = np.empty(WARMUP + steps)
    rls_t = np.zeros(WARMUP + steps)
    st = getattr(ctrl, "_rls_state", None)
    twin = None
    for k in range(WARMUP + steps):
        if k == WARMUP and st is not None:
            twin = type(st)(*(np.array(x) for x in st))
            r = twin.error.shape[0]  # outputs of one update
        a = clock()
        tau = ctrl.command(meas)
        b = clock()
        if twin is not None:
            Y, tr = ctrl.fast._Y[:r], meas.tau[:r]
            d = clock()
            rls_step(twin.P_s, twin.theta, Y, tr, twin.settings, twin.counters, twin.error, twin.pending)
            rls_t[k] = clock() - d
        d = clock()
        meas = plant.step(tau)
        c = clock()
        ctrl_t[k], plant_t[k] = b - a, c - d
    return dict(dt=sc.dt, first=first, ctrl=ctrl_t[WARMUP:] * 1e-9, plant=plant_t[WARMUP:] * 1e-9,
                rls=rls_t[WARMUP:] * 1e-9 if twin is not None else None,
                load=os.getloadavg()[0], p=getattr(getattr(ctrl, "regressor", None), "p", None))


def tracking_rmse_mm(kind: str, seconds: float, **options) -> float:
    """RMSE [mm] of the true end-effector position error after the scenario's warm-up, closed loop of
    ``seconds`` (:func:`mfid.simulation.run_scenario`, the controller as ``mfid collect`` builds it)."""
    run = run_scenario(SCENARIO, kind, duration=seconds, controller_options=options)
    if run.summary["diverged"]:
        return float("nan")
    return 1e3 * run.summary["tracking_rmse_total_after_warmup"]


def _summary(runs: list[dict]) -> dict:
    """Statistics over the steps of interleaved runs of one controller (times in s)."""
    ctrl_t = np.concatenate([r["ctrl"] for r in runs])
    plant_t = np.concatenate([r["plant"] for r in runs])
    paired = None
    if runs[0]["rls"] is not None:
        rls_t = np.concatenate([r["rls"] for r in runs])
        paired = (float(np.median(ctrl_t - rls_t)), float(np.median(rls_t)))
    return dict(dt=runs[0]["dt"], first=runs[0]["first"], median=float(np.median(ctrl_t)),
                p99=float(np.percentile(ctrl_t, 99)), mean=float(ctrl_t.mean()), max=float(ctrl_t.max()),
                over_1ms=float(np.mean(ctrl_t > 1e-3)), loads=[r["load"] for r in runs],
                loop=float((ctrl_t + plant_t).mean()), plant=float(plant_t.mean()), p=runs[0]["p"], paired=paired)


def time_references(steps: int, n: int = 7) -> dict:
    """Per-call CPU times [s] of the bare RLS sample (rls_step, Y with the regressor's sparsity from a real
    MF-CTC regressor) of the default controller (``learn_rows="auto"``: one equation per update, lam^(1/7),
    its floor rows) and of the paper's whole-sample update (n = 7 equations, lam = 0.98, 3 floor rows; also
    with ``ALT_FLOOR_ROWS`` floor rows: the same kernel on a state with that many pending rows, cycle C =
    ceil(p / m)), and of a dgemm of 2 n p^2 flops, interleaved call by call in the same run."""
    sc, plant, ctrl = _setup("mfctc")
    rng = np.random.default_rng(0)
    p = ctrl.regressor.p
    r = ctrl.learn_rows or n
    Ys = []
    for _ in range(64):
        Ys.append(ctrl.fast(rng.uniform(-1, 1, n), rng.normal(size=n), rng.normal(size=n)).copy())
    own = RecursiveLeastSquares(ctrl.rls.lam, floor_every="spread").kernel_state(r, p)
    paper = RecursiveLeastSquares(0.98, floor_every="spread").kernel_state(n, p)
    m0 = paper.pending.shape[0] - n
    states = {("default", r, own.pending.shape[0] - r): own, ("paper", n, m0): paper}
    for m in ALT_FLOOR_ROWS:
        alt = RecursiveLeastSquares(0.98, floor_every="spread").kernel_state(n, p)
        states.setdefault(("paper", n, m), alt._replace(pending=np.zeros((n + m, p))))
    A, B = np.asfortranarray(rng.random((p, n))), np.asfortranarray(rng.random((n, p)))
    C = np.asfortranarray(np.zeros((p, p)))
    clock = time.thread_time_ns
    rls_t = {key: np.empty(steps) for key in states}
    gemm_t = np.empty(steps)
    for k in range(steps):
        Y = Ys[k % 64]
        for key, st in states.items():
            rows = key[1]
            Yk = Y if rows == n else np.ascontiguousarray(Y[(k * rows + np.arange(rows)) % n])
            tau = np.zeros(rows)
            a = clock()
            rls_step(st.P_s, st.theta, Yk, tau, st.settings, st.counters, st.error, st.pending)
            rls_t[key][k] = clock() - a
        a = clock()
        dgemm(1.0, A, B, beta=1.0, c=C, overwrite_c=1)
        gemm_t[k] = clock() - a
    rls = {key: (float(np.median(t)) * 1e-9, float(np.percentile(t, 99)) * 1e-9) for key, t in rls_t.items()}
    default = next(key for key in rls if key[0] == "default")
    return dict(rls=rls, lam=ctrl.rls.lam, rls_median=rls[default][0], paper_median=rls[("paper", n, m0)][0],
                gemm_median=float(np.median(gemm_t)) * 1e-9, gemm_p99=float(np.percentile(gemm_t, 99)) * 1e-9, p=p)


class _Recorder:
    """An estimator for ModelFreeCTC (``update(Y, tau) -> bool``, ``theta_``) that runs a
    RecursiveLeastSquares and keeps the samples (the controller's unfused path, same rls_step)."""

    def __init__(self, rls):
        self.rls, self.samples = rls, []

    def update(self, Y, tau):
        self.samples.append((np.array(Y, dtype=float), np.array(tau, dtype=float)))
        return self.rls.update(Y, tau)

    @property
    def theta_(self):
        return self.rls.theta_


def reference_kalman(samples, lam: float, alpha: float, p_max: float, m: int):
    """theta, P of the exponentially weighted Kalman RLS with the spread floor, in numpy (dense)::

        Z = [Y; w E_i^T]  (the m floor rows of the cycle position, zero innovation), S = lam I + Z P Z^T
        theta += P Z^T S^-1 [e; 0],   P <- (P - P Z^T S^-1 Z P) / lam,   w^2 = (1 - lam^C) / p_max"""
    n, p = samples[0][0].shape
    C = -(-p // m)
    w = np.sqrt((1.0 - lam**C) / p_max)
    P, theta = alpha * np.eye(p), np.zeros(p)
    for k, (Y, tau) in enumerate(samples):
        rows = np.arange((k % C) * m, min((k % C) * m + m, p))
        Z = np.vstack([Y, w * np.eye(p)[rows]])
        e = np.concatenate([tau - Y @ theta, np.zeros(len(rows))])
        PZ = P @ Z.T
        S = lam * np.eye(len(e)) + Z @ PZ
        theta = theta + PZ @ np.linalg.solve(S, e)
        P = (P - PZ @ np.linalg.solve(S, PZ.T)) / lam
        P = 0.5 * (P + P.T)
    return theta, P


def check_estimates(steps: int) -> dict:
    """The MF-CTC's estimates after a closed-loop run against :func:`reference_kalman` on its samples."""
    _, _, probe = _setup("mfctc")
    r = probe.rls  # the controller's settings, a fresh state
    rls = RecursiveLeastSquares(r.lam, alpha=r.alpha, p_max=r.p_max, floor_every=r.floor_every,
                                recall_threshold=r.recall_threshold, form="kalman")
    if rls.recall_threshold is not None or rls.floor_every != "spread":
        raise RuntimeError("reference_kalman covers the spread floor without adaptive recall only")
    rec = _Recorder(rls)
    _, plant, ctrl = _setup("mfctc", estimator=rec)
    meas = plant.measure()
    for _ in range(steps):
        meas = plant.step(ctrl.command(meas))
    p = ctrl.regressor.p
    p_max = rls.p_max if rls.p_max is not None else rls.alpha * p
    theta, P = reference_kalman(rec.samples, rls.lam, rls.alpha, p_max, spread_floor_rows(p, rls.lam))
    rel = lambda a, b: float(np.linalg.norm(a - b) / np.linalg.norm(b))  # noqa: E731
    return dict(theta=rel(rls.theta_, theta), P=rel(rls.P_, P), n=len(rec.samples), cond=float(np.linalg.cond(P)))


DEFAULT = ('MF-CTC (default: learn_rows="auto" = 1 of the 7 joint equations per update, in turn; lam^(1/7); '
           'floor_every="spread")')
ROWS_2 = "MF-CTC, learn_rows=2 (2 of 7 equations per update; lam^(2/7))"
PAPER = "MF-CTC, learn_rows=None (the whole sample per update, the paper's; lam = 0.98)"
PERIODIC = 'MF-CTC, learn_rows=None, floor_every="auto" (periodic O(p^3) floor)'
PID = "PID with estimated Jacobian"
COMPOSED = "MF-CTC, fused=False (its kernels called one by one, the step's composition before the one-call step)"
PID_COMPOSED = "PID with estimated Jacobian, fused=False (kernels one by one)"


def run(quick: bool, folder=None) -> str:
    steps = 1000 if quick else 6000
    rounds = 1 if quick else 3
    cases = [("mfctc", {}, DEFAULT),
             ("mfctc", {"learn_rows": 2}, ROWS_2),
             ("mfctc", {"learn_rows": None}, PAPER),
             ("mfctc", {"learn_rows": None, "floor_every": "auto"}, PERIODIC),
             ("mfctc", {"fused": False}, COMPOSED),
             ("pid-jac", {}, PID),
             ("pid-jac", {"fused": False}, PID_COMPOSED),
             ("JointPID", {}, "JointPID (joint space)")]
    slow = ("mfctc", {"learn_rows": None, "floor_every": None},
            "MF-CTC, learn_rows=None, floor_every=None (one run of 1000 steps)")
    rows, runs = [], {label: [] for _, _, label in (*cases, slow)}
    with threadpool_limits(limits=1, user_api="blas"):
        for _ in range(rounds):  # interleaved, so that a burst of load on the shared machine hits every case
            for kind, opts, label in cases:
                runs[label].append(time_controller(kind, steps, **opts))
        runs[slow[2]].append(time_controller(slow[0], 1000, **slow[1]))
        ref = time_references(steps)
    chk = check_estimates(300 if quick else CHECK_STEPS)
    seconds = RMSE_SECONDS_QUICK if quick else RMSE_SECONDS
    rmse = {label: tracking_rmse_mm(kind, seconds, **opts) for kind, opts, label in cases if kind != "JointPID"}
    res = {label: _summary(rs) for label, rs in runs.items()}
    for label, r in res.items():
        rtf = r["dt"] / r["loop"]
        paired = "" if r["paired"] is None else f"{1e6 * r['paired'][0]:.1f} (RLS {1e6 * r['paired'][1]:.1f})"
        err = f"{rmse[label]:.2f}" if label in rmse else ""
        rows.append(f"| {label} | {1e6 * r['median']:.1f} | {1e6 * r['p99']:.1f} | {1e6 * r['max']:.0f} | "
                    f"{100 * r['over_1ms']:.2f} | {1e6 * r['mean']:.1f} | {paired} | {1e6 * r['plant']:.1f} | "
                    f"{rtf:.1f} | {1e3 * r['first']:.0f} | {err} | {', '.join(f'{x:.1f}' for x in r['loads'])} |")
    load = os.getloadavg()[0]
    for (what, r, m), (med, p99) in ref["rls"].items():
        C = -(-ref["p"] // m)
        lam = ref["lam"] if what == "default" else 0.98
        rows.append(f"| RLS sample alone ({what}: rls_step, {r} equation{'s' if r > 1 else ''}, p = {ref['p']}, "
                    f"spread floor: {m} floor row{'s' if m > 1 else ''}, cycle {C}, bound lam^-C = {lam ** -C:.1f}) | "
                    f"{1e6 * med:.1f} | {1e6 * p99:.1f} | | | | | | | | | {load:.1f} |")
    rows.append(f"| dgemm of 2 n p^2 flops (reference) | {1e6 * ref['gemm_median']:.1f} | {1e6 * ref['gemm_p99']:.1f} "
                f"| | | | | | | | | {load:.1f} |")
    mf = res[DEFAULT]
    per = res[PERIODIC]
    full = res[PAPER]
    pid = res[PID]
    ok = mf["median"] <= TARGET_US * 1e-6 and mf["p99"] <= TARGET_US * 1e-6 and mf["dt"] / mf["loop"] >= TARGET_RTF
    lines = [
        "# Panda MF-CTC step time",
        "",
        f"`python3 validation/bench_mfctc.py{' --quick' if quick else ''}`: scenario `{SCENARIO}` (7 joints, m = 3, "
        f"1 kHz, p = {mf['p']} learned parameters), {rounds} interleaved runs of {steps} closed-loop steps after {WARMUP} "
        "warm-up steps each, "
        f"CPU time of this thread per step, one BLAS thread.  {platform.machine()}, {os.cpu_count()} cores.",
        "",
        "| controller | median [us] | p99 [us] | max [us] | steps > 1 ms [%] | mean [us] | step - RLS (paired) "
        "median [us] | plant step [us] | closed loop x real time | first call [ms] | tracking RMSE after warm-up "
        f"({seconds:g} s run) [mm] | load |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
        *rows,
        "",
        f"Default MF-CTC: median {1e6 * mf['median']:.1f} us, p99 {1e6 * mf['p99']:.1f} us (target <= "
        f"{TARGET_US:g} us), closed loop {mf['dt'] / mf['loop']:.1f}x real time (target >= {TARGET_RTF:g}x): "
        f"{'met' if ok else 'NOT met'}; tracking RMSE {rmse[DEFAULT]:.2f} mm.  The paper's whole-sample update: median "
        f"{1e6 * full['median']:.1f} us, p99 {1e6 * full['p99']:.1f} us, {full['dt'] / full['loop']:.1f}x real time, tracking "
        f"RMSE {rmse[PAPER]:.2f} mm (PID {rmse[PID]:.2f} mm).  'first call' includes loading (or compiling) the cached kernels.  In-run "
        f"ratios (robust to the machine's load): MF-CTC median / PID median {mf['median'] / pid['median']:.1f}, "
        f"the paper's RLS sample / dgemm {ref['paper_median'] / ref['gemm_median']:.2f}, the default's "
        f"{ref['rls_median'] / ref['gemm_median']:.2f}, MF-CTC median / dgemm "
        f"{mf['median'] / ref['gemm_median']:.2f}.",
        "",
        f"Outside the RLS sample: MF-CTC median minus the bare RLS sample's median (rows above, timed after the "
        f"controllers: a change of the shared machine's speed during the run enters it) "
        f"{1e6 * (mf['median'] - ref['rls_median']):.1f} us; paired in the same loop (step minus its own RLS sample, "
        f"median over the steps) {1e6 * mf['paired'][0]:.1f} us; the PID with the estimated Jacobian "
        f"{1e6 * pid['median']:.1f} us.  One compiled call per step against the kernels called one by one "
        f"(fused=False, interleaved in the same run): MF-CTC outside its RLS sample (paired) {1e6 * mf['paired'][0]:.1f} "
        f"against {1e6 * res[COMPOSED]['paired'][0]:.1f} us, PID {1e6 * pid['median']:.1f} against "
        f"{1e6 * res[PID_COMPOSED]['median']:.1f} us.  learn_rows = 1 (default), 2, 7 (None): median "
        f"{1e6 * mf['median']:.1f}, {1e6 * res[ROWS_2]['median']:.1f}, {1e6 * full['median']:.1f} us, tracking RMSE "
        f"{rmse[DEFAULT]:.2f}, {rmse[ROWS_2]:.2f}, {rmse[PAPER]:.2f} mm (PID {rmse[PID]:.2f} mm).",
        "",
        f"Information floor (the paper's whole-sample update): spread over the updates, {100 * full['over_1ms']:.2f} % "
        f"of the steps take over 1 ms (max {1e6 * full['max']:.0f} us); as one O(p^3) step every 100 updates, "
        f"{100 * per['over_1ms']:.2f} % (max {1e6 * per['max']:.0f} us).  Mean step {1e6 * full['mean']:.1f} us against "
        f"{1e6 * per['mean']:.1f} us.",
        "",
        f"Estimates: after {chk['n']} learning samples of the closed loop, theta and P of the compiled RLS differ from "
        f"the float64 numpy reference Kalman recursion on the same samples by {chk['theta']:.1e} and {chk['P']:.1e} "
        f"(relative 2-norm / Frobenius norm; cond(P) {chk['cond']:.1e}, so differences of rounding amplified by about "
        "cond(P) eps).",
    ]
    return "\n".join(lines) + "\n"


def main(argv=None) -> str:
    return bench_main(argv, __doc__, "bench_mfctc", run, needs=None)


if __name__ == "__main__":
    main()
