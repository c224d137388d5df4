"""URDF export of physical models, and loading an exported URDF back as a model.

The URDF is the robot's own URDF with, for every moving joint, the child link's <inertial> replaced by
the identified, physically consistent inertia (mass, centre of mass, inertia about the centre of mass),
the inertials of links rigidly attached below it (which Pinocchio merges into that body) removed,
locked joints turned into fixed joints, and <dynamics damping friction> set to the identified viscous
and Coulomb coefficients.  URDF has no place for torque offsets, armature or the Coulomb smoothing
width: they go to a sidecar `<file>.friction.json` (it also repeats the viscous and Coulomb coefficients and
holds the gravity, the end-effector frame and the validity region).  :func:`load_urdf` reads both back
as a :class:`~mfid.models.PhysicalModel` whose inverse dynamics are the identified model's.
"""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from mfid.errors import ModelError, RobotError
from mfid.export._files import format_float as _fmt
from mfid.export._files import write_texts
from mfid.export.tree import body_tree
from mfid.io.files import json_text
from mfid.models import PhysicalModel, ValidityRegion
from mfid.models.physical import FRICTION_BLOCKS
from mfid.regressors.physical import INERTIAL_NAMES
from mfid.robots import load_robot, planar2_urdf

__all__ = ["export_urdf", "friction_sidecar_path", "load_friction_sidecar", "load_urdf", "require_consistent",
           "CONSISTENCY_TOL"]

CONSISTENCY_TOL = 1e-9  # smallest pseudo-inertia eigenvalue accepted for URDF and MJCF export
#: relative difference allowed between the URDF's <dynamics> and the sidecar's fv, fc (both written with repr)
_SIDECAR_TOL = 1e-12


def friction_sidecar_path(urdf_path) -> Path:
    """`<file>.friction.json` beside the exported URDF at ``urdf_path``."""
    p = Path(urdf_path)
    return p.with_name(p.name + ".friction.json")


def _source_urdf(model: PhysicalModel) -> str:
    src = model.robot.source
    if src is None:
        return planar2_urdf()
    return Path(src).read_text()


def require_consistent(model, fmt: str) -> None:
    """Raise ModelError unless ``model`` is physical with every pseudo-inertia >= -CONSISTENCY_TOL.

    fmt : the export format named in the message ("urdf", "mjcf")."""
    if not isinstance(model, PhysicalModel):
        raise ModelError(f"a {model.kind} model has no kinematics: only physical models export to {fmt.upper()} "
                         "(use --format c or json)")
    eig = model.pseudo_inertia_eigenvalues()
    bad = np.flatnonzero(eig.min(axis=1) < -CONSISTENCY_TOL)
    if bad.size:
        raise ModelError(f"links {', '.join(str(b + 1) for b in bad)} have no physical inertia (pseudo-inertia not "
                         f"positive semidefinite): identify with --method physical before exporting to {fmt.upper()}")


def export_urdf(model: PhysicalModel, path) -> Path:
    """Write the identified model as URDF to ``path`` plus the friction sidecar `<path>.friction.json`;
    returns the URDF path.

    Both files are staged together and renamed sidecar first.  Raises ModelError for models that are not
    physical or whose inertias are not physically consistent, for a directory or a missing folder, and for
    the URDF the model's robot was read from; nothing is written then."""
    require_consistent(model, "urdf")
    root = ET.fromstring(_source_urdf(model))
    joints = {j.get("name"): j for j in root.findall("joint")}  # not the <joint> of <transmission>s
    links = {link.get("name"): link for link in root.findall("link")}
    parent_joint = {j.find("child").get("link"): j for j in joints.values()}
    moving = model.robot.joint_names
    # owner: the nearest moving joint above each link (None: attached to the base)
    owner = {}
    for name in links:
        lk, j = name, parent_joint.get(name)
        while j is not None and j.get("name") not in moving:
            lk = j.find("parent").get("link")
            j = parent_joint.get(lk)
        owner[name] = None if j is None else j.get("name")
    for jname, j in joints.items():
        if jname not in moving and j.get("type") != "fixed" and owner[j.find("child").get("link")] is not None:
            j.set("type", "fixed")  # a locked joint
            for tag in ("axis", "limit", "dynamics", "mimic", "calibration", "safety_controller"):
                for e in j.findall(tag):
                    j.remove(e)
    fv, fc = model.friction["fv"], model.friction["fc"]
    for k, (jname, body) in enumerate(zip(moving, body_tree(model))):
        j = joints[jname]
        child = links[j.find("child").get("link")]
        for lname, own in owner.items():
            if own == jname:
                for e in links[lname].findall("inertial"):
                    links[lname].remove(e)
        I = body.inertia_com
        el = ET.SubElement(child, "inertial")
        ET.SubElement(el, "origin", xyz=" ".join(_fmt(c) for c in body.com), rpy="0 0 0")
        ET.SubElement(el, "mass", value=_fmt(body.mass))
        ET.SubElement(el, "inertia", ixx=_fmt(I[0, 0]), ixy=_fmt(I[0, 1]), ixz=_fmt(I[0, 2]), iyy=_fmt(I[1, 1]),
                      iyz=_fmt(I[1, 2]), izz=_fmt(I[2, 2]))
        for e in j.findall("dynamics"):
            j.remove(e)
        ET.SubElement(j, "dynamics", damping=_fmt(fv[k]), friction=_fmt(fc[k]))
    path = Path(path)
    text = '<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode")
    sidecar = {"joint_names": moving, "coulomb_width": model.coulomb_width,
               **{k: v.tolist() for k, v in model.friction.items()},
               "equation": "tau_friction = fv qd + fc tanh(qd / coulomb_width) + offset; armature adds to M's diagonal",
               "model": model.info.get("method"), "end_effector": model.robot.end_effector_frame,
               "gravity": model.robot.gravity_vector.tolist(),
               "validity": None if model.validity is None else model.validity.to_dict(),
               "load_with": "mfid.export.load_urdf(path)"}
    write_texts(model, (friction_sidecar_path(path), json_text(sidecar, indent=1)), (path, text))
    return path


def load_friction_sidecar(path) -> dict:
    """Read the sidecar `<urdf>.friction.json` of the URDF at ``path`` (lists of numbers as numpy arrays).
    Raises ModelError if missing or not JSON."""
    side = friction_sidecar_path(path)
    try:
        d = json.loads(side.read_text())
    except FileNotFoundError as exc:
        raise ModelError(f"{side}: friction sidecar not found (export_urdf writes it beside the URDF)") from exc
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ModelError(f"{side}: not a JSON friction sidecar ({exc})") from exc
    if not isinstance(d, dict):
        raise ModelError(f"{side}: a friction sidecar holds a JSON object, found {type(d).__name__}")
    return {k: np.asarray(v, dtype=float) if isinstance(v, list) and k != "joint_names" else v for k, v in d.items()}


def load_urdf(path) -> PhysicalModel:
    """Load the exported URDF at ``path`` and its friction sidecar as a PhysicalModel.

    The inertials come from the URDF; fv, fc, offset, armature, the Coulomb width w, gravity, end effector
    and validity region from the sidecar, so that ``inverse_dynamics`` gives
    ``tau = M(q) qdd + C(q, qd) qd + G(q) + fv qd + fc tanh(qd / w) + offset + armature qdd`` [N m] of the
    exported model.  Raises ModelError when the sidecar is missing or malformed, names other joints than the
    URDF, or disagrees with the URDF's <dynamics damping friction>; RobotError when the URDF cannot be read.
    """
    path = Path(path)
    side = load_friction_sidecar(path)
    try:
        robot = load_robot(str(path), end_effector=side.get("end_effector"), gravity=side.get("gravity"))
    except RobotError as exc:
        raise ModelError(f"{path}: {exc}") from exc
    if list(side.get("joint_names", [])) != robot.joint_names:
        raise ModelError(f"{friction_sidecar_path(path)} names the joints {side.get('joint_names')}, the URDF has "
                         f"{robot.joint_names}: the sidecar belongs to another URDF")
    try:
        friction = [np.broadcast_to(np.asarray(side[k], dtype=float), (robot.n,)) for k in FRICTION_BLOCKS]
        width = float(side["coulomb_width"])
    except (KeyError, ValueError, TypeError) as exc:
        raise ModelError(f"{friction_sidecar_path(path)}: missing or bad field {exc}") from exc
    for urdf_value, k, value in ((robot.damping, "fv", friction[0]), (robot.coulomb, "fc", friction[1])):
        if np.any(np.abs(urdf_value - value) > _SIDECAR_TOL * np.maximum(1.0, np.abs(value))):
            raise ModelError(f"{path}: the URDF's <dynamics> ({urdf_value.tolist()}) disagrees with the sidecar's "
                             f"{k} ({value.tolist()}): edit both or export again")
    names = [f"link{i + 1}.{k}" for i in range(robot.n) for k in INERTIAL_NAMES]
    names += [f"{block}[{j + 1}]" for block in FRICTION_BLOCKS for j in range(robot.n)]
    params = np.concatenate([robot.inertial_parameters(), *friction])
    validity = side.get("validity")
    spec = {"name": str(path.resolve()), "end_effector": robot.end_effector_frame,
            "gravity": robot.gravity_vector.tolist()}
    model = PhysicalModel(robot, params, names, robot_spec=spec, coulomb_width=width,
                          validity=None if validity is None else ValidityRegion.from_dict(validity),
                          info={"loaded_from": str(path), "method": side.get("model")})
    model.consistent = bool(np.all(model.pseudo_inertia_eigenvalues().min(axis=1) >= -CONSISTENCY_TOL))
    return model
