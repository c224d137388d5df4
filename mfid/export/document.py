"""The JSON export: a consumer document with what the model file leaves implicit.

A model file (``Model.save``) is mfid's own format: it names the robot and stores parameter vectors, so
using it needs mfid, Pinocchio and the robot's URDF.  The export document is for other programs:

- physical models: the kinematic tree (per joint: parent, placement as translation, rotation matrix and
  quaternion, axis, type, limits), each body's inertial as mass [kg], centre of mass [m] and inertia about
  the centre of mass and about the joint origin [kg m^2], the friction per joint by name, gravity, the
  Coulomb width, the pseudo-inertia check and, when identified through the base parameters, each base
  parameter with its standard deviation.  With it, any rigid-body library can rebuild the identified model
  (:mod:`mfid.export.tree` gives the frame conventions) without the URDF.
- dynamics-informed models: the basis functions by name with their factor codes, every parameter block
  as a labelled array with its layout, the dropped blocks and why.
- both: joint names, units, the equation, the training provenance and the validity region.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mfid._version import __version__
from mfid.export._files import write_texts
from mfid.export.tree import body_tree, quaternion_wxyz
from mfid.io.files import json_text
from mfid.models import DynamicsInformedModel, Model, PhysicalModel

__all__ = ["EXPORT_FORMAT_VERSION", "export_document", "export_json"]

EXPORT_FORMAT_VERSION = 1

_UNITS = {"q": "rad (revolute) or m (prismatic)", "qd": "rad/s", "qdd": "rad/s^2", "tau": "N m (or N)",
          "mass": "kg", "length": "m", "inertia": "kg m^2", "fv": "N m s/rad", "fc": "N m", "offset": "N m",
          "armature": "kg m^2", "coulomb_width": "rad/s", "gravity": "m/s^2"}


def _limit(x: float):
    return float(x) if np.isfinite(x) else None


def _physical(model: PhysicalModel) -> dict:
    bodies = body_tree(model)
    f = model.friction
    robot = model.robot
    try:
        eig = model.pseudo_inertia_eigenvalues().min(axis=1)
    except np.linalg.LinAlgError:  # non-finite parameters, exported with force=True
        eig = np.full(len(bodies), np.nan)
    joints = []
    for k, b in enumerate(bodies):
        joints.append({
            "name": b.joint, "link": b.link, "parent": None if b.parent < 0 else bodies[b.parent].joint,
            "type": b.kind, "axis": b.axis, "continuous": b.continuous,
            "limits": {"lower": _limit(b.lower), "upper": _limit(b.upper),
                       "velocity": _limit(robot.velocity_limit[k]), "effort": _limit(robot.effort_limit[k])},
            "origin": {"translation": b.translation, "rotation": b.rotation,
                       "quaternion_wxyz": quaternion_wxyz(b.rotation)},
            "inertial": {"mass": b.mass, "com": b.com, "inertia_com": b.inertia_com,
                         "inertia_origin": b.inertia_origin, "standard_parameters": b.parameters,
                         "pseudo_inertia_min_eigenvalue": float(eig[k])},
            "friction": {key: float(f[key][k]) for key in ("fv", "fc", "offset", "armature")},
        })
    out = {"robot": model.robot_spec, "gravity": robot.gravity_vector, "coulomb_width": model.coulomb_width,
           "physically_consistent": model.consistent,
           "frames": "joint i's frame at q_i = 0 is x_parent = rotation @ x_i + translation; it rotates about "
                     "(revolute) or slides along (prismatic) axis, given in its own frame; inertials in that frame",
           "standard_parameter_order": ["m", "mc_x", "mc_y", "mc_z", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz"],
           "joints": joints}
    base = model.base or {}
    if base.get("names") is not None and base.get("base_parameters") is not None:
        std = base.get("std")
        if std is None and base.get("covariance") is not None:
            std = np.sqrt(np.clip(np.diag(np.asarray(base["covariance"], dtype=float)), 0.0, None))
        out["base_parameters"] = [{"name": nm, "value": v, "std": None if std is None else std[i]}
                                  for i, (nm, v) in enumerate(zip(base["names"], base["base_parameters"]))]
    return out


def _dynamics_informed(model: DynamicsInformedModel) -> dict:
    reg, basis = model.regressor, model.regressor.basis
    layouts = {"M": ("upper-triangle rows (a <= b, row-major) x basis functions" if model.variant == "christoffel"
                     else "[a][b] x basis functions"),
               "C": "[i][j][k] x basis functions: C_ij = sum_k sum_m C[i][j][k][m] phi_m(q) qd_k",
               "D": "symmetric n x n", "K": "symmetric n x n", "G": "[i] x basis functions",
               "coulomb": "per joint, times tanh(qd / coulomb_width)", "offset": "per joint"}
    factor = ("0 -> 1, 1 -> cos q_j, 2 -> sin q_j" if basis.family == "trig" else "e -> q_j^e")
    return {"variant": model.variant,
            "basis": {"spec": basis.spec, "functions": basis.names, "codes": basis.codes,
                      "codes_meaning": f"phi_m(q) = prod_j factor(codes[m][j], q_j), factor {factor}"},
            "blocks": {name: {"layout": layouts[name], "values": v} for name, v in model.parameters.items()},
            "dropped_blocks": [{"block": b, "reason": r} for b, r in reg.dropped],
            "coulomb_width": reg.coulomb_width}


def export_document(model: Model) -> dict:
    """The consumer document of ``model`` (module docstring), with numpy arrays (use ``json_text``)."""
    equation = ("tau = M(q) qdd + C(q, qd) qd + G(q) + fv qd + fc tanh(qd / coulomb_width) + offset + armature qdd"
                if isinstance(model, PhysicalModel) else
                "tau = M(q) qdd + C(q, qd) qd + D qd + K q + G(q) + coulomb tanh(qd / coulomb_width) + offset")
    doc = {"format": "mfid-model-export", "format_version": EXPORT_FORMAT_VERSION, "mfid_version": __version__,
           "kind": model.kind, "n": model.n, "joint_names": model.joint_names, "equation": equation,
           "units": _UNITS,
           "provenance": {"training": model.info,
                          "validity": None if model.validity is None else model.validity.to_dict()}}
    doc.update(_physical(model) if isinstance(model, PhysicalModel) else _dynamics_informed(model))
    return doc


def export_json(model: Model, path) -> Path:
    """Write the consumer document of ``model`` to ``path`` as standard JSON (no NaN: null); returns the path.  Raises ModelError for
    a directory, a missing folder or the model's own source URDF."""
    return write_texts(model, (path, json_text(export_document(model), indent=1) + "\n"))[0]
