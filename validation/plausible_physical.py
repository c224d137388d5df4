"""Plausible physical identification: the default log-det prior toward the URDF (weight chosen from held-out
data) and centre-of-mass boxes, against the old default (no prior), the URDF's CAD model and the published
model of the same data.

a. Shared real Panda log (Gaz et al. 2019): first 70 % of the samples to train, last 30 % to test, with
   ``mfid.identify(train, method="physical", robot="panda")`` and its defaults.  Held-out torque RMSE per
   joint beside the published model's same-data figures (../shared/data/README.md) and their ratio
   (target <= 0.9 on every joint); per link mass, its ratio to the URDF (target 1/3..3x) and whether the
   centre of mass lies in the link's bounding region (mfid.plausibility).
b. Simulated UR5 whose true inertials differ from its URDF (masses +-30 %, centres of mass moved by 3-5 cm,
   viscous and Coulomb friction; a modified URDF in a temporary folder is the truth, the original URDF is
   the prior), noise-free inverse dynamics plus torque noise, trained on a narrow motion (+-0.3 rad) and
   tested on a wide one (+-1.2 rad): held-out torque error of the fit beside the URDF's and the truth's
   (the noise floor); masses beside the truth and the URDF, with whether each mass is identifiable at all
   from the regressor's structure.

Run:  python3 validation/plausible_physical.py [--quick] [--write] [--data-dir DIR]
Only --write rewrites validation/results/plausible_physical.md (plausible_physical_quick.md with --quick).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
import warnings
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

import mfid
from mfid.export import export_urdf, load_friction_sidecar
from mfid.io import Dataset
from mfid.plausibility import plausibility_report
from mfid.robots import load_robot
from mfid.robots.catalog import example_robot_data_dir

from _common import add_output_arguments, output_name, parse_args, shared, write_result

ROOT = Path(__file__).resolve().parents[1]
PANDA_FILE = "panda_gaz2019_exciting.csv.gz"
#: the authors' released model on the last 30 % of this log [N m] (../shared/data/README.md)
PUBLISHED_LAST30 = np.array([0.490, 0.873, 0.482, 0.525, 0.146, 0.137, 0.066])
RMSE_TARGET = 0.9  # held-out RMSE / published, every joint
MASS_RANGE = (1.0 / 3.0, 3.0)  # identified / URDF mass
SPLIT = 0.7
# simulated UR5 truth
MASS_FACTORS = np.array([1.3, 0.7, 1.3, 0.7, 1.3, 0.7])
COM_SHIFT = np.array([[0.03, 0.0, 0.0], [0.0, 0.03, -0.04], [0.0, -0.03, 0.05], [0.03, 0.0, 0.0],
                      [0.0, 0.03, 0.0], [0.0, 0.0, 0.03]])  # [m], link frames
DAMPING, FRICTION = 0.5, 1.0  # true viscous [N m s/rad] and Coulomb [N m] friction per joint
TORQUE_NOISE = 0.2  # [N m]
NARROW, WIDE = 0.3, 1.2  # trajectory amplitudes [rad]


def fmt(x, digits=3) -> str:
    return " ".join(f"{v:.{digits}g}" for v in np.ravel(x))


def table(header, rows) -> list[str]:
    cell = lambda x: f"{x:.3g}" if isinstance(x, float) else str(x)  # noqa: E731
    return ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)] + [
        "| " + " | ".join(cell(x) for x in r) + " |" for r in rows]


def fit(train, robot, **kw):
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        model = mfid.identify(train, method="physical", robot=robot, **kw)
    return model, time.perf_counter() - t0


# ------------------------------------------------------------------------------------------------ a. Panda
def panda_part(folder: Path, quick: bool) -> list[str]:
    ds = mfid.read_dataset(folder / PANDA_FILE)
    ds.meta["source"] = "real"  # ../shared/data/README.md: measured torques of a real Panda
    if quick:
        ds = ds.slice(0, 6000)
    train, test = ds.split(SPLIT)
    robot = load_robot("panda")
    runs = {"mfid default (auto prior, CoM boxes)": fit(train, robot),
            "old default (no prior, no bounds)": fit(train, robot, prior_weight=None, com_bounds=None)}
    val = {k: mfid.validate(m, test, robot) for k, (m, _) in runs.items()}
    rmse = {k: np.asarray(v["torque_rmse"]) for k, v in val.items()}
    rmse["URDF CAD model"] = np.asarray(next(iter(val.values()))["urdf_torque_rmse"])
    default, t_def = runs["mfid default (auto prior, CoM boxes)"]
    old, t_old = runs["old default (no prior, no bounds)"]
    sel = default.info["prior_selection"]
    n = robot.n
    lines = ["## a. Real Panda log, first 70 % / last 30 %", "",
             f"{train.N} training and {test.N} test samples; `mfid.identify(train, method=\"physical\", "
             f"robot=\"panda\")` with the defaults (fit {t_def:.1f} s) and with `prior_weight=None, "
             f"com_bounds=None` (fit {t_old:.1f} s), measured in this run.  The URDF is a reference (CAD "
             "values), not ground truth: the log is real.", "",
             "Held-out torque RMSE per joint [N m]" + (" (quick run: a 6000-sample slice, not comparable with "
                                                       "the published figures)" if quick else "") + ":", ""]
    rows = [[k] + [float(x) for x in r] for k, r in rmse.items()]
    rows.append(["published model, same data (last 30 %)"] + [float(x) for x in PUBLISHED_LAST30])
    for k in ("mfid default (auto prior, CoM boxes)", "old default (no prior, no bounds)"):
        rows.append([f"ratio {k.split(' (')[0]} / published"] + [float(x) for x in rmse[k] / PUBLISHED_LAST30])
    lines += table(["model"] + [f"joint {j + 1}" for j in range(n)], rows)
    ratio = rmse["mfid default (auto prior, CoM boxes)"] / PUBLISHED_LAST30
    worst = int(np.argmax(ratio))
    verdict = ("not assessed (quick slice)" if quick else "met" if ratio.max() <= RMSE_TARGET else "NOT met")
    lines += ["", f"Target <= {RMSE_TARGET} x published on every joint: {verdict} (worst joint {worst + 1}: "
              f"{ratio[worst]:.3f}).", ""]
    lines += [f"Chosen prior weight {sel['weight']:.3g} (best held-out error at {sel['best_weight']:.3g}; "
              f"rule: largest weight within {100 * sel['tolerance']:.0f} % of the best whitened held-out error, "
              f"the last {sel['n_validation']} of {sel['n_train'] + sel['n_validation']} training samples held "
              "out).  Curve:", ""]
    lines += table(["weight"] + [f"{g:.0e}" for g in sel["grid"]],
                   [["held-out error"] + [float(e) for e in sel["validation_error"]]])
    lines += ["", "Per link (mass ratio target 1/3..3x the URDF; centre of mass in the link's bounding box from "
              "its URDF collision geometry):", ""]
    rows = []
    rep_def, rep_old = plausibility_report(default), plausibility_report(old)
    for a, b in zip(rep_def.links, rep_old.links):
        rows.append([a.link, float(a.reference_mass), float(a.mass), float(a.mass_ratio),
                     "yes" if a.com_inside else "NO", float(b.mass), float(b.mass_ratio),
                     "yes" if b.com_inside else "NO"])
    lines += table(["link", "URDF mass [kg]", "default mass [kg]", "ratio", "CoM in box",
                    "old default mass [kg]", "ratio", "CoM in box"], rows)
    lo, hi = MASS_RANGE
    ok_mass = all(lo <= ln.mass_ratio <= hi for ln in rep_def.links)
    ok_com = all(ln.com_inside for ln in rep_def.links)
    lines += ["", f"Default: masses within 1/3..3x the URDF: {'yes' if ok_mass else 'NO'}; every centre of mass "
              f"in its box: {'yes' if ok_com else 'NO'}; plausibility report: "
              f"{'plausible' if rep_def.plausible else '; '.join(rep_def.flags)}.  Old default: "
              f"{len(rep_old.flags)} flag(s).", ""]
    with tempfile.TemporaryDirectory() as tmp:  # the exported URDF carries the identified inertials
        path = export_urdf(default, Path(tmp) / "panda_identified.urdf")
        again = load_robot(str(path), end_effector=robot.end_effector_frame,
                           gravity=load_friction_sidecar(path)["gravity"])
        gap = np.abs(again.inertial_parameters() - default.link_parameters.ravel()).max()
    lines += [f"Exported URDF (`mfid.export.export_urdf`) read back: its inertial parameters differ from the model's "
              f"by at most {gap:.2g} (kg, kg m, kg m^2); masses {fmt(again.inertial_parameters()[0::10])} kg.", ""]
    return lines


# ------------------------------------------------------------------------------------------------ b. UR5
def true_ur5_urdf(folder: Path) -> Path:
    """The UR5 URDF with masses scaled by MASS_FACTORS (inertia with them), centres of mass moved by
    COM_SHIFT and joint friction DAMPING / FRICTION, written to `folder`."""
    src = example_robot_data_dir() / "ur_description" / "urdf" / "ur5_robot.urdf"
    tree = ET.parse(src)
    robot = load_robot("ur5")
    moving = {}
    for j in tree.getroot().findall("joint"):
        if j.get("name") in robot.joint_names:
            moving[j.find("child").get("link")] = robot.joint_names.index(j.get("name"))
            dyn = j.find("dynamics")
            if dyn is None:
                dyn = ET.SubElement(j, "dynamics")
            dyn.set("damping", str(DAMPING))
            dyn.set("friction", str(FRICTION))
    for link in tree.getroot().findall("link"):
        i = moving.get(link.get("name"))
        inertial = link.find("inertial")
        if i is None or inertial is None:
            continue
        mass = inertial.find("mass")
        mass.set("value", f"{float(mass.get('value')) * MASS_FACTORS[i]:.12g}")
        inertia = inertial.find("inertia")
        for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"):
            inertia.set(k, f"{float(inertia.get(k)) * MASS_FACTORS[i]:.12g}")
        origin = inertial.find("origin")
        xyz = np.array([float(v) for v in origin.get("xyz").split()]) + COM_SHIFT[i]
        origin.set("xyz", " ".join(f"{v:.12g}" for v in xyz))
    path = folder / "ur5_true.urdf"
    tree.write(path)
    return path


def trajectory(robot, amplitude: float, duration: float, dt: float, seed: int):
    """Sum-of-sines joint trajectory about the middle of the limits: (t, q, qd, qdd), analytic derivatives."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, duration, dt)
    centre = np.array([0.0, -1.2, 1.2, -1.5, -1.5, 0.0])
    freqs = 0.1 * np.arange(1, 6)  # Hz, 5 harmonics of 0.1 Hz
    a = rng.uniform(-1, 1, (robot.n, freqs.size))
    a *= amplitude / np.abs(a).sum(axis=1, keepdims=True)
    ph = rng.uniform(0, 2 * np.pi, (robot.n, freqs.size))
    w = 2 * np.pi * freqs
    arg = w[None, None, :] * t[:, None, None] + ph[None]
    q = centre + np.sum(a * np.sin(arg), axis=2)
    qd = np.sum(a * w * np.cos(arg), axis=2)
    qdd = -np.sum(a * w**2 * np.sin(arg), axis=2)
    return t, q, qd, qdd


def ur5_log(truth, amplitude, duration, dt, seed) -> Dataset:
    t, q, qd, qdd = trajectory(truth, amplitude, duration, dt, seed)
    tau = truth.inverse_dynamics(q, qd, qdd)
    tau = tau + TORQUE_NOISE * np.random.default_rng(seed + 100).standard_normal(tau.shape)
    return Dataset.from_arrays(q=q, qd=qd, qdd=qdd, tau=tau, t=t, meta={"source": "simulated", "robot": "ur5"})


def mass_identifiability(model) -> list[str]:
    """Per link: "alone" (the mass is a combination of the base parameters), "in combinations" (it enters
    base parameters only together with other parameters) or "absent" (no torque depends on it)."""
    K = np.asarray(model.base["K"], dtype=float)
    out = []
    for i in range(model.n_links):
        e = np.zeros(K.shape[1])
        e[10 * i] = 1.0
        coef, *_ = np.linalg.lstsq(K.T, e, rcond=None)
        if np.linalg.norm(K.T @ coef - e) < 1e-8:
            out.append("alone")
        else:
            out.append("in combinations" if np.abs(K[:, 10 * i]).max() > 0 else "absent")
    return out


def ur5_part(quick: bool) -> list[str]:
    urdf_robot = load_robot("ur5")
    with tempfile.TemporaryDirectory() as tmp:
        truth = load_robot(str(true_ur5_urdf(Path(tmp))), end_effector="tool0")
        duration = 20.0 if quick else 60.0
        train = ur5_log(truth, NARROW, duration, 0.004, seed=1)
        test = ur5_log(truth, WIDE, duration, 0.004, seed=2)
        default, t_def = fit(train, urdf_robot)
        old, t_old = fit(train, urdf_robot, prior_weight=None, com_bounds=None)
        t, q, qd, qdd = trajectory(truth, WIDE, duration, 0.004, seed=2)
        tau = test.tau
        rmse = {"mfid default": default, "old default (no prior)": old}
        rows = []
        for k, m in rmse.items():
            rows.append([k] + [float(x) for x in np.sqrt(np.mean((tau - m.inverse_dynamics(q, qd, qdd)) ** 2, 0))])
        for k, r in (("URDF (the prior)", urdf_robot), ("truth (noise floor)", truth)):
            rows.append([k] + [float(x) for x in np.sqrt(np.mean((tau - r.inverse_dynamics(q, qd, qdd)) ** 2, 0))])
        m_true = truth.inertial_parameters()[0::10]
        m_urdf = urdf_robot.inertial_parameters()[0::10]
    m_def, m_old = default.link_parameters[:, 0], old.link_parameters[:, 0]
    ident = mass_identifiability(default)
    sel = default.info["prior_selection"]
    err = {r[0]: np.array(r[1:]) for r in rows}
    lines = ["## b. Simulated UR5: true inertials off the URDF, narrow training, wide test", "",
             f"Truth: the UR5 URDF with masses x{fmt(MASS_FACTORS, 2)}, centres of mass moved by "
             f"{fmt(100 * np.linalg.norm(COM_SHIFT, axis=1), 2)} cm, viscous {DAMPING} N m s/rad and Coulomb "
             f"{FRICTION} N m friction; torque noise {TORQUE_NOISE} N m.  Training: +-{NARROW} rad sum of sines, "
             f"{train.N} samples; test: +-{WIDE} rad, {test.N} samples.  Fits on the original URDF (the prior): "
             f"default {t_def:.1f} s (chosen weight {sel['weight']:.3g}), no prior {t_old:.1f} s.", "",
             "Held-out (wide-range) torque RMSE per joint [N m]:", ""]
    lines += table(["model"] + [f"joint {j + 1}" for j in range(urdf_robot.n)], rows)
    ratio = err["mfid default"] / err["URDF (the prior)"]
    vs_free = err["mfid default"] / err["old default (no prior)"]
    lines += ["", f"Default fit / URDF error per joint: {fmt(ratio)} (mean {ratio.mean():.3g}); default / no-prior "
              f"fit: {fmt(vs_free)}.", "",
              f"Chosen prior weight {sel['weight']:.3g} (best held-out error at {sel['best_weight']:.3g}).  The "
              "held-out tail of the narrow training motion cannot see the wide test range: the curve is flat "
              "to 1 % up to large weights, which cost accuracy outside the training range (compare the no-prior "
              "row).  Curve:", ""]
    lines += table(["weight"] + [f"{g:.0e}" for g in sel["grid"]],
                   [["held-out error"] + [float(e) for e in sel["validation_error"]]])
    lines += ["", "Masses [kg] (how the mass enters the base parameters: alone, only in combinations with other "
              "parameters, or absent: no torque depends on it):", ""]
    mrows = [[i + 1, ident[i], float(m_true[i]), float(m_urdf[i]), float(m_def[i]),
              float(m_old[i])] for i in range(urdf_robot.n)]
    lines += table(["link", "mass in the base parameters", "truth", "URDF", "mfid default", "no prior"], mrows)
    near_truth = np.abs(m_def - m_true) < np.abs(m_def - m_urdf)
    lines += ["", "Default fit nearer the truth than the URDF for links "
              + (", ".join(str(i + 1) for i in np.flatnonzero(near_truth)) or "none")
              + "; nearer the URDF for links "
              + (", ".join(str(i + 1) for i in np.flatnonzero(~near_truth)) or "none") + ".", ""]
    return lines


def main(argv=None) -> str:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_output_arguments(parser, data=True)
    args = parse_args(parser, argv)
    folder = shared(PANDA_FILE).parent
    t0 = time.perf_counter()
    lines = ["# Plausible physical identification" + (" (quick run)" if args.quick else ""), "",
             f"mfid {mfid.__version__}; command: `python3 validation/plausible_physical.py"
             + (" --quick" if args.quick else "") + "`.", ""]
    lines += panda_part(folder, args.quick)
    lines += ur5_part(args.quick)
    lines += [f"Total run time {time.perf_counter() - t0:.0f} s."]
    text = "\n".join(lines) + "\n"
    print(text)
    print(f"wrote {write_result(output_name('plausible_physical', args.quick), text, args.out)}", file=sys.stderr)
    return text


if __name__ == "__main__":
    main()
