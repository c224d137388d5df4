"""Export of identified models for model-based controllers: JSON (any model) and URDF (physical models).

The URDF is the robot's own URDF with, for every moving joint, the child link's <inertial> replaced by
the identified, physically consistent inertia (mass, centre of mass, inertia about the centre of mass),
the inertials of links rigidly attached below it (which Pinocchio merges into that body) removed,
locked joints turned into fixed joints, and <dynamics damping friction> set to the identified viscous
and Coulomb coefficients.  URDF has no place for torque offsets, armature or the Coulomb smoothing
width: they go to a sidecar `<file>.friction.json`.
"""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin

from mfid.errors import ModelError
from mfid.models import Model, PhysicalModel
from mfid.models.base import write_json_atomic

__all__ = ["export_model", "export_urdf", "friction_sidecar_path", "load_friction_sidecar", "FORMATS"]

FORMATS = ("json", "urdf")
CONSISTENCY_TOL = 1e-9  # smallest pseudo-inertia eigenvalue accepted for URDF export


def friction_sidecar_path(urdf_path) -> Path:
    """`<file>.friction.json` beside the exported URDF."""
    p = Path(urdf_path)
    return p.with_name(p.name + ".friction.json")


def _source_urdf(model: PhysicalModel) -> str:
    from mfid.robots import planar2_urdf

    src = model.robot.source
    if src is None:
        return planar2_urdf()
    return Path(src).read_text()


def _fmt(x: float) -> str:
    return repr(float(x))


def export_urdf(model: PhysicalModel, path) -> Path:
    """Write the identified model as URDF (plus the friction sidecar); returns the URDF path.

    Raises ModelError for models that are not physical or whose inertias are not physically consistent."""
    if not isinstance(model, PhysicalModel):
        raise ModelError(f"a {model.kind} model has no kinematics: only physical models export to URDF "
                         "(use --format json)")
    eig = model.pseudo_inertia_eigenvalues()
    bad = np.flatnonzero(eig.min(axis=1) < -CONSISTENCY_TOL)
    if bad.size:
        raise ModelError(f"links {', '.join(str(b + 1) for b in bad)} have no physical inertia (pseudo-inertia not "
                         "positive semidefinite): identify with --method physical before exporting to URDF")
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
    for k, jname in enumerate(moving):
        j = joints[jname]
        child = links[j.find("child").get("link")]
        for lname, own in owner.items():
            if own == jname:
                for e in links[lname].findall("inertial"):
                    links[lname].remove(e)
        inertia = pin.Inertia.FromDynamicParameters(model.link_parameters[k])
        I = np.asarray(inertia.inertia)
        el = ET.SubElement(child, "inertial")
        ET.SubElement(el, "origin", xyz=" ".join(_fmt(c) for c in inertia.lever), rpy="0 0 0")
        ET.SubElement(el, "mass", value=_fmt(inertia.mass))
        ET.SubElement(el, "inertia", ixx=_fmt(I[0, 0]), ixy=_fmt(I[0, 1]), ixz=_fmt(I[0, 2]), iyy=_fmt(I[1, 1]),
                      iyz=_fmt(I[1, 2]), izz=_fmt(I[2, 2]))
        for e in j.findall("dynamics"):
            j.remove(e)
        ET.SubElement(j, "dynamics", damping=_fmt(fv[k]), friction=_fmt(fc[k]))
    path = Path(path)
    if not path.parent.exists():
        raise ModelError(f"cannot write {path}: folder {path.parent} does not exist")
    text = ET.tostring(root, encoding="unicode")
    sidecar = {"joint_names": moving, "coulomb_width": model.coulomb_width,
               **{k: v.tolist() for k, v in model.friction.items()},
               "equation": "tau_friction = fv qd + fc tanh(qd / coulomb_width) + offset; armature adds to M's diagonal",
               "model": model.info.get("method"), "end_effector": model.robot.end_effector_frame,
               "gravity": model.robot.gravity_vector.tolist(),
               "load_with": f"mfid.load_robot(path, end_effector={model.robot.end_effector_frame!r}, "
                            f"gravity={model.robot.gravity_vector.tolist()})"}
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        tmp.write_text('<?xml version="1.0"?>\n' + text)
        write_json_atomic(sidecar, friction_sidecar_path(path))
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def export_model(model: Model, path, fmt: str = "json") -> Path:
    """Write `model` as JSON (the model file) or URDF (physical models); returns the path."""
    if fmt not in FORMATS:
        raise ModelError(f"unknown export format {fmt!r}: expected one of {', '.join(FORMATS)}")
    return model.save(path) if fmt == "json" else export_urdf(model, path)


def load_friction_sidecar(path) -> dict:
    """Read `<urdf>.friction.json` (arrays as numpy)."""
    d = json.loads(friction_sidecar_path(path).read_text())
    return {k: np.asarray(v) if isinstance(v, list) and k != "joint_names" else v for k, v in d.items()}
