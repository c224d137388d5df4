"""Human-readable text of mfid's results, for the CLI and the demo (printing only: the numbers come from
the API, as result dataclasses or, for datasets, :func:`mfid.io.summarize`'s dict).
"""

from __future__ import annotations

from typing import Any

from mfid.io.files import json_text

__all__ = ["fmt_vector", "format_identify_summary", "format_validation", "format_verdict", "format_plausibility_dict",
           "format_split", "format_collect_summary",
           "format_summary", "format_robots", "format_export", "format_demo", "DATASET_UNITS"]

#: units of the dataset blocks, as `mfid inspect` prints them
DATASET_UNITS = {"t": "s", "q": "rad", "qd": "rad/s", "qdd": "rad/s^2", "tau": "N m",
                 "x": "m", "x_des": "m", "q_des": "rad"}


def fmt_vector(v, digits: int = 3) -> str:
    """[a, b, c] with `digits` significant digits.

    Parameters
    ----------
    v : numbers.
    digits : significant digits.
    """
    return "[" + ", ".join(f"{x:.{digits}g}" for x in v) + "]"


def format_identify_summary(info, *, kind: str = "", out=None) -> str:
    """Lines for `mfid identify`.

    Parameters
    ----------
    info : :class:`mfid.identification.FitInfo` of the fit.
    kind : the model kind (``model.kind``).
    out : the model file written, or None.
    """
    lines = [f"identified a {kind} model by {info.method}" + (f" (basis {info.basis})" if info.basis else "")
             + f" from {info.samples} samples",
             f"  parameters {info.parameters}, regressor rank {info.rank}, condition number "
             f"{info.condition_number:.3g}"]
    for d in info.dropped_blocks or []:
        lines.append(f"  dropped block {d['block']}: {d['reason']}")
    lines.append(f"  training torque RMSE per joint [N m]: {fmt_vector(info.training_rmse)}")
    if info.rls is not None:
        lines.append(f"  RLS a-priori RMSE per joint [N m]:     {fmt_vector(info.rls.apriori_rmse)}  (lam "
                     f"{info.rls.lam:.6g}, updated on {100 * info.rls.update_fraction:.1f} % of samples)")
    if info.batch is not None:
        b = info.batch
        margins = ", ".join(f"{k}: {v:.3g}" for k, v in b.constraint_margins.items())
        lines.append(f"  constraint margins (min eigenvalue - eps): {margins}; solver {b.solver} ({b.status})")
        lines.append(f"  min eigenvalue of M over training states: {b.min_eig_M_training:.3g}")
    if info.physical is not None and info.physical.solver is not None:
        p = info.physical
        lines.append(f"  solver {p.solver} ({p.status}); min pseudo-inertia eigenvalue "
                     f"{p.min_pseudo_inertia_eigenvalue:.3g}")
    extra = info.extra or {}
    if "prior" in extra:
        how = " (chosen on held-out data from the grid)" if extra.get("prior_selection") else ""
        weight = info.physical.prior_weight if info.physical is not None else None
        lines.append(f"  prior weight {'none' if not weight else f'{weight:.3g}'}{how}: {extra.get('prior')}")
    if extra.get("split"):
        lines.append(f"  trained on {format_split(extra['split'])}")
    lines.append(f"  qdd: {info.preprocessing.qdd}")
    if extra.get("plausibility"):
        lines.append(format_plausibility_dict(extra["plausibility"], indent="  "))
    if out is not None:
        lines.append(f"  wrote {out}")
    return "\n".join(lines)


def format_validation(v) -> str:
    """Lines for `mfid validate`.

    Parameters
    ----------
    v : :class:`mfid.evaluation.Validation` (:func:`mfid.evaluation.evaluate`).
    """
    lines = [f"validated on {v.samples} samples ({v.states} states for the matrix checks)",
             f"  torque RMSE per joint [N m]:  {fmt_vector(v.torque_rmse)}",
             f"  torque NRMSE per joint:       {fmt_vector(v.torque_nrmse)}"]
    if v.urdf_torque_rmse is not None:
        lines.append(f"  URDF model's torque RMSE:     {fmt_vector(v.urdf_torque_rmse)}")
    if v.extrapolating:
        lines.append("  warning: some states lie outside the model's training region (extrapolation)")
    c = v.consistency
    lines.append(f"  M: max asymmetry {c.M_max_asymmetry:.3g}, positive definite at "
                 f"{100 * c.M_positive_definite_fraction:.1f} % of states (min eigenvalue {c.M_min_eigenvalue:.3g}); "
                 f"skew residual of dM/dt - 2C {c.skew_residual:.3g}")
    if v.ground_truth is not None:
        g = v.ground_truth
        lines.append(f"  vs Pinocchio: M error {g.M_error:.3g}, C qd error {g.Cqd_error:.3g}, "
                     f"G error {g.G_error:.3g} (relative)" + (f"; {g.note}" if g.note else ""))
    if v.physical is not None:
        p = v.physical
        line = (f"  physical: {p.links_physically_consistent}/{p.links} links with a positive semidefinite "
                f"pseudo-inertia (min eigenvalue {p.pseudo_inertia_min_eigenvalue:.3g})")
        if p.base_parameter_error is not None:
            line += (f"; base-parameter error vs URDF {p.base_parameter_error:.3g}, NEES {p.nees:.3g} "
                     "(about 1 when the Cramer-Rao bound holds)")
        elif p.nees_note:
            line += f"; {p.nees_note}"
        lines.append(line)
    if v.parameter_error is not None:
        e = v.parameter_error
        err = "undefined (theta* = 0)" if e["relative_error"] is None else f"{e['relative_error']:.3g}"
        lines.append(f"  parameter error vs best-in-class: {err} (||P (theta - theta*)|| / ||theta*||, theta* = the "
                     f"projection of the true dynamics on the basis over this log's {e['states']} true states; "
                     f"rank {e['rank']} of {e['p']}, basis residual {e['fit_residual']:.3g})")
    if v.verdict is not None:
        lines.append(format_verdict(v.verdict))
    return "\n".join(lines)


def format_split(split: dict) -> str:
    """'the first 70 % of each run' or 'samples with 0 <= t < 20 s in each run' (a split record)."""
    if "train_fraction" in split:
        return f"the first {100 * split['train_fraction']:.4g} % of each run"
    lo, hi = split["time_window"]
    return (f"samples with {'-inf' if lo is None else f'{lo:g}'} <= t < {'inf' if hi is None else f'{hi:g}'} s "
            "in each run")


def format_plausibility_dict(report: dict, indent: str = "") -> str:
    """Table (one line per link) and flags of a plausibility report dict
    (:meth:`mfid.plausibility.PlausibilityReport.to_dict`).

    Parameters
    ----------
    report : the dict.
    indent : prefix of every line.
    """
    head = "plausible" if report["plausible"] else f"{len(report['flags'])} flag(s)"
    lines = [f"plausibility against the {report['reference']}: {head}",
             "  link  mass [kg]  URDF [kg]  ratio  CoM shift [mm]  CoM in region  moment ratios"]
    for ln in report["links"]:
        inside = {None: "-", True: "yes", False: "NO"}[ln["com_inside"]]
        ratios = " ".join("-" if r is None else f"{r:.2g}" for r in ln["moment_ratios"])
        ratio = "-" if ln["mass_ratio"] is None else f"{ln['mass_ratio']:.3g}"
        shift = "-" if ln["com_distance"] is None else f"{1000 * ln['com_distance']:.1f}"
        lines.append(f"  {ln['link']:>4}  {ln['mass']:9.4g}  {ln['reference_mass']:9.4g}  {ratio:>5}  {shift:>14}  "
                     f"{inside:>13}  {ratios}")
    lines += [f"  warning: {f}" for f in report["flags"]]
    return "\n".join(indent + line for line in lines)


def format_verdict(v) -> str:
    """The verdict block of `mfid validate`.

    Parameters
    ----------
    v : :class:`mfid.evaluation.Verdict`.
    """
    lines = ["verdict: " + ("no problem found" if v.ok else f"{len(v.problems)} problem(s)")]
    if v.worse_than_zero:
        lines.append(f"  worse than predicting zero (NRMSE > 1): joints {', '.join(map(str, v.worse_than_zero))}")
    else:
        lines.append("  every joint better than predicting zero (NRMSE < 1)")
    if v.extrapolation_share is not None:
        lines.append("  samples outside the training range per joint: "
                     + " ".join(f"{100 * s:.0f}%" for s in v.extrapolation_share))
    else:
        lines.append("  samples outside the training range: not tracked (the model records no training region)")
    lines.append(f"  M positive definite at {100 * v.M_positive_definite_fraction:.1f} % of the states, "
                 f"min eigenvalue {v.M_min_eigenvalue:.3g} kg m^2")
    if v.solver_status is not None:
        lines.append(f"  solver of the fit: {v.solver} ({v.solver_status})")
    lines.append("  units: " + ("; ".join(v.unit_warnings) if v.unit_warnings else "no suspicion"))
    if v.plausibility is not None:
        lines.append(format_plausibility_dict(v.plausibility, indent="  "))
    lines += [f"  problem: {p}" for p in v.problems]
    return "\n".join(lines)


def format_collect_summary(c) -> str:
    """Lines for `mfid collect`.

    Parameters
    ----------
    c : :class:`mfid.simulation.Collection` of the run.
    """
    unit = c.units
    what = "task axis" if unit == "m" else "joint"
    sc = c.scenario or {}
    where = f" on scenario '{sc['scenario']}'" if sc else ""
    lines = [
        f"collected {c.samples} samples ({c.duration:.3g} s) of {c.robot} (n = {c.n}) under '{c.controller}'{where}",
        f"  tracking RMSE per {what} [{unit}]: {fmt_vector(c.tracking_rmse)}  max |e| {c.tracking_max_error:.3g} {unit}",
    ]
    if sc.get("tracking_rmse_total_after_warmup") is not None:
        lines.append(f"  tracking RMSE |e| [{unit}]: {sc['tracking_rmse_total']:.3g} whole run, "
                     f"{sc['tracking_rmse_total_after_warmup']:.3g} after {sc['warmup']:g} s"
                     + ("  DIVERGED" if c.status == "diverged" else ""))
    lines.append(f"  torque RMS per joint [N m]:    {fmt_vector(c.tau_rms)}  saturated "
                 f"{100 * c.saturated_fraction:.1f} % of steps")
    if c.excitation_design:
        d = c.excitation_design
        starts = ", ".join(f"{r['initial']:.3g} -> {r['optimised']:.3g}" for r in d["runs"])
        lines.append(f"  optimised excitation: cond(W_b) {starts} (base rank {d['base_rank']}, {d['seconds']:.0f} s)")
    if sc.get("jacobian_error_median") is not None:
        lines.append(f"  Jacobian estimate error: median {100 * sc['jacobian_error_median']:.2g} %, "
                     f"90th percentile {100 * sc['jacobian_error_p90']:.2g} %")
    if sc.get("rls_update_fraction") is not None:
        rows = sc.get("learn_rows")
        per = "the whole sample" if rows is None else f"{rows} of the {sc['n']} joint equations"
        lam = sc.get("rls_lam_per_update")
        lines.append(f"  RLS: {sc['rls_parameters']} parameters, {per} per update"
                     + ("" if lam is None else f" (lam {lam:.5g} per update)")
                     + f", updated on {100 * sc['rls_update_fraction']:.1f} % of steps")
    if sc:
        lines.append(f"  compute: controller {1e6 * sc['controller_seconds_per_step']:.0f} us + plant "
                     f"{1e6 * sc['plant_seconds_per_step']:.0f} us per step ({c.real_time_factor:.1f}x real time)")
    else:
        lines.append(f"  compute: {1e6 * c.seconds_per_step:.0f} us per step ({c.real_time_factor:.1f}x real time)")
    lines.append(f"  qdd: {c.qdd}")
    if c.out is not None:
        lines.append(f"  wrote {c.out}")
    return "\n".join(lines)


def _names(names: list[str], limit: int = 8) -> str:
    more = f", ... ({len(names)} in all)" if len(names) > limit else ""
    return ", ".join(names[:limit]) + more if names else "none"


def format_summary(summary: dict[str, Any]) -> str:
    """Human-readable text of a :func:`mfid.io.summarize` dict (no trailing newline).

    Parameters
    ----------
    summary : the dict.
    """
    s = summary
    lines = [f"dataset     {s['path'] or '(in memory)'}",
             f"size        {s['joints']} joints, {s['samples']} samples"
             + (f", task dimension {s['task_dim']}" if s["task_dim"] else "")
             + (f", {s['segments']} trajectories" if s["segments"] > 1 else "")]
    sp = s["sampling"]
    if s["duration"] is None:
        lines.append("time        no t column")
    elif s["segments"] > 1 or sp is None:
        lines.append(f"time        duration {s['duration']:.6g} s"
                     + (" in total; t restarts in each trajectory" if s["segments"] > 1 else ""))
    else:
        lines.append(f"time        t = {sp['t_start']:.6g} .. {sp['t_end']:.6g} s, "
                     f"duration {s['duration']:.6g} s")
    if sp is not None:
        lines.append(f"sampling    dt mean {sp['dt_mean'] * 1e3:.4g} ms, std {sp['dt_std'] * 1e3:.3g} ms, "
                     f"min {sp['dt_min'] * 1e3:.4g} ms, max {sp['dt_max'] * 1e3:.4g} ms "
                     f"({sp['rate_hz']:.5g} Hz)")
    present = [b for b, p in s["present"].items() if p]
    absent = [b for b, p in s["present"].items() if not p]
    lines.append(f"optional    present: {' '.join(present) or 'none'}; absent: {' '.join(absent) or 'none'}")
    lines.append(f"truth       {_names(s['ground_truth'])}")
    lines.append(f"extra       {_names(s['extra_columns'])} (kept, ignored)")
    if s["meta"]:
        lines.append("meta")
        for key, value in s["meta"].items():
            text = json_text(value)
            lines.append(f"  {key:<10} {text if len(text) <= 70 else text[:67] + '...'}")
    else:
        lines.append("meta        none")
    for kind, width, label in (("joint", s["joints"], "joint"), ("task", s["task_dim"], "axis")):
        blocks = [b for b in s["ranges"] if len(s["ranges"][b]["min"]) == width
                  and (b in ("x", "x_des")) == (kind == "task")]
        if not blocks or not width:
            continue
        cells = [[f"{s['ranges'][b]['min'][j]:.4g} .. {s['ranges'][b]['max'][j]:.4g}"
                  for b in blocks] for j in range(width)]
        heads = [f"{b} [{DATASET_UNITS[b]}]" for b in blocks]
        widths = [max(len(h), *(len(row[i]) for row in cells)) for i, h in enumerate(heads)]
        lines.append(f"ranges ({kind} space, min .. max)")
        lines.append(f"  {label:<5}  " + "  ".join(h.rjust(w) for h, w in zip(heads, widths)))
        for j, row in enumerate(cells):
            lines.append(f"  {j + 1:<5}  " + "  ".join(c.rjust(w) for c, w in zip(row, widths)))
    if "unit_warnings" in s:
        lines.append("units       " + ("; ".join(s["unit_warnings"]) or "no suspicion"))
    lines += [f"wrote       {p}" for p in s.get("figures", [])]
    return "\n".join(lines)


def format_robots(rows: list[dict]) -> str:
    """Table of `mfid robots`.

    Parameters
    ----------
    rows : dicts {"name", "dof", "description"}.
    """
    width = max(len(r["name"]) for r in rows)
    lines = [f"{'name':<{width}}  dof  description"]
    lines += [f"{r['name']:<{width}}  {r['dof']:>3}  {r['description']}" for r in rows]
    return "\n".join(lines)


def format_export(result: dict) -> str:
    """Lines of `mfid export`.

    Parameters
    ----------
    result : {"out": path, "format": name, "sidecar": path or None}.
    """
    lines = [f"wrote {result['out']}"]
    if result.get("sidecar"):
        lines.append(f"wrote {result['sidecar']} (offsets, armature, Coulomb width, gravity: URDF has no place for them; "
                     "mfid.export.load_urdf applies it)")
    if result.get("format") == "mjcf":
        lines.append("MuJoCo has no joint torque offset: it is in <custom><numeric name=\"mfid_offset\">; "
                     "add it through qfrc_applied")
    if result.get("format") == "c":
        lines.append("include it in C99 or C++ code (no library but libm): cc -std=c99 -O2 app.c -lm")
    return "\n".join(lines)


def format_demo(control: dict, collection, fits: dict, train_samples: int, test_samples: int, figures, out_dir,
                seconds: float, parameter_errors: dict | None = None) -> str:
    """The report of `mfid demo`.

    Parameters
    ----------
    control : controller label -> closed-loop summary (:func:`mfid.simulation.run_scenario`'s ``summary``).
    collection : :class:`mfid.simulation.Collection` of the excitation log.
    fits : model label -> (:class:`mfid.identification.FitInfo`, :class:`mfid.evaluation.Validation` on the
        held-out part).
    train_samples, test_samples : samples of the two parts of the log.
    figures : paths of the figures written.
    out_dir : the output folder.
    seconds : run time of the demo [s].
    parameter_errors : model label -> :class:`mfid.best_in_class.ParameterError` (the "param err" column), or None.
    """
    perr = parameter_errors or {}
    lines = ["mfid demo: planar2, the paper's 2-link arm (Table I)", "",
             "1. control, scenario paper-b (task-space line, disturbance from t = 5 s, 10 s)",
             f"{'controller':<28} {'RMSE after 1 s [mm]':>20} {'max error [mm]':>15} {'Jacobian error':>15}"
             f" {'us per step':>12}"]
    for label, sm in control.items():
        jerr = sm.get("jacobian_error_median")
        lines.append(f"{label:<28} {1e3 * sm['tracking_rmse_total_after_warmup']:>20.3f} "
                     f"{1e3 * sm['tracking_max_error']:>15.3f} "
                     f"{'-' if jerr is None else f'{100 * jerr:.2f} %':>15} {1e6 * sm['seconds_per_step']:>12.0f}")
    lines += ["", "2. collect", format_collect_summary(collection), "",
              f"3. identify on the first 70 % ({train_samples} samples), validate on the last 30 % ({test_samples} "
              "samples)", "", f"{'model':<28} {'p':>3}  {'held-out NRMSE':>16}  {'param err':>9}  {'M err':>7} "
              f"{'C qd err':>8} {'G err':>7}  {'M > 0':>6}  {'skew':>8}  {'fit [s]':>7}"]
    for label, (info, v) in fits.items():
        gt, cons = v.ground_truth, v.consistency
        e = perr.get(label)
        e = "-" if e is None or e.relative_error is None else f"{e.relative_error:.4f}"
        lines.append(f"{label:<28} {info.parameters:>3}  {'/'.join(f'{x:.3f}' for x in v.torque_nrmse):>16}  "
                     f"{e:>9}  {gt.M_error:>7.3f} {gt.Cqd_error:>8.3f} {gt.G_error:>7.3f}  "
                     f"{100 * cons.M_positive_definite_fraction:>5.0f}%  {cons.skew_residual:>8.1e}  "
                     f"{info.fit_time_s:>7.2f}")
    names = ", ".join(getattr(f, "name", str(f)) for f in figures)
    lines += ["", "NRMSE: torque RMSE / RMS per joint; param err: parameter error, the base-parameter error ||beta - beta_true|| / "
              "||beta_true|| (physical), best-in-class error ||P (theta - theta*)|| / ||theta*|| (kinematics-free; "
              "theta* = least-squares projection of the true dynamics on the basis over the training states);",
              "errors of M, C qd, G relative to Pinocchio's at the held-out states;", "M > 0: held-out states with M positive definite; skew: ||N + N^T|| / ||dM/dt||, N = dM/dt - 2C.",
              "", f"4. wrote the models (JSON; URDF of the physical one), the dataset and the figures {names} "
              f"to {out_dir}/", f"done in {seconds:.1f} s"]
    return "\n".join(lines)
