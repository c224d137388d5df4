"""MJCF (MuJoCo) export of physical models.

The body tree is the robot's kinematics from Pinocchio (:func:`mfid.export.tree.body_tree`): one MuJoCo
body per moving joint, placed at the joint's frame (``pos``, ``quat`` = Pinocchio's joint placement), with
a ``hinge`` or ``slide`` joint at the body origin about the same axis, and the identified inertial as
``<inertial pos=com mass diaginertia quat>`` (principal moments and axes of the inertia about the centre
of mass, computed with numpy so MuJoCo does not re-diagonalise).  Fixed links are merged into the body
that carries them, as in the identified model.  No geoms are written (add meshes for display).

What MuJoCo can represent of ``tau = M qdd + C qd + G + fv qd + fc tanh(qd / w) + offset + armature qdd``:

- M, C qd, G: exactly (``mj_fullM``, ``qfrc_bias = C qd + G``), with the world gravity in ``<option>``.
- armature -> joint ``armature`` (added to M's diagonal), exactly.
- viscous fv -> joint ``damping`` (a passive force ``-fv qd``), exactly.
- Coulomb fc -> joint ``frictionloss``: MuJoCo's dry friction is a constraint solved with the other
  constraints, not the smoothed ``fc tanh(qd / w)`` of the model.  In ``mj_inverse`` it is ``fc sign(qd)``
  except very near qd = 0 (there it depends on qacc and the solver settings), so the two agree for
  ``|qd| >> w`` and differ by up to fc for ``|qd| < w`` (tanh(0.5) = 0.46 at qd = w / 2).
- the constant offset: not representable (no constant generalised force in an MJCF model); it is written
  as ``<custom><numeric name="mfid_offset">`` (with ``mfid_coulomb_width``) for the user to add through
  ``data.qfrc_applied``.

With a transmission (a :class:`mfid.models.driven.TransmissionPhysicalModel`: friction and rotor inertia on
the motor side, ``qm = N q``) each motor becomes a fixed tendon ``<tendon><fixed name=motor>`` whose length is
``qm_k = sum_j N[k, j] q_j`` (``<joint coef=N[k, j]>``), carrying the motor's rotor inertia as tendon
``armature`` (MuJoCo adds ``N_k^T I_a N_k`` to M: the coupled wrist's off-diagonal inertia, exactly), its
viscous friction as tendon ``damping`` (``N_k^T f_v qm_d``, exactly) and its Coulomb friction as tendon
``frictionloss``; the joints then carry none.  Identified drive gains become ``<motor tendon=... gear=K>``
actuators, so ``ctrl`` is the motor current [A].  The offset is written per joint (``N^T f_0``).

Joint limits become ``range`` (``limited`` by MuJoCo's autolimits); continuous joints get none.  The
integrator is ``implicitfast`` (stable with damping); it does not change ``mj_inverse``.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from mfid.errors import ModelError
from mfid.export._files import format_float, write_texts
from mfid.export.tree import Body, body_tree, quaternion_wxyz
from mfid.export.urdf import require_consistent
from mfid.models import PhysicalModel

__all__ = ["export_mjcf", "mjcf_text", "MUJOCO_MINVAL"]

#: MuJoCo's mjMINVAL: it rejects moving bodies whose mass or principal inertia is not above it
MUJOCO_MINVAL = 1e-15


def _vec(x) -> str:
    return " ".join(format_float(v) for v in np.asarray(x, dtype=float).ravel())


def _principal(inertia_com: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Principal moments (3,) >= 0 and the rotation (3, 3, det +1) whose columns are the principal axes."""
    moments, axes = np.linalg.eigh(0.5 * (inertia_com + inertia_com.T))
    if np.linalg.det(axes) < 0:
        axes[:, 2] = -axes[:, 2]
    return np.maximum(moments, 0.0), axes


def _body_element(parent: ET.Element, b: Body, friction: dict, k: int) -> ET.Element:
    """The body of ``b`` with its inertial and joint (friction: the joint-side blocks, index k)."""
    el = ET.SubElement(parent, "body", name=b.link, pos=_vec(b.translation), quat=_vec(quaternion_wxyz(b.rotation)))
    moments, axes = _principal(b.inertia_com)
    ET.SubElement(el, "inertial", pos=_vec(b.com), mass=format_float(b.mass), diaginertia=_vec(moments),
                  quat=_vec(quaternion_wxyz(axes)))
    attrs = {"name": b.joint, "type": "hinge" if b.kind == "revolute" else "slide", "pos": "0 0 0",
             "axis": _vec(b.axis), "armature": format_float(friction["armature"][k]),
             "damping": format_float(friction["fv"][k]), "frictionloss": format_float(friction["fc"][k])}
    if np.isfinite(b.lower) and np.isfinite(b.upper):
        attrs["range"] = _vec([b.lower, b.upper])
    ET.SubElement(el, "joint", **attrs)
    return el


def _check_masses(bodies: list[Body]) -> None:
    small = [b.link for b in bodies if b.mass <= MUJOCO_MINVAL or _principal(b.inertia_com)[0].min() <= MUJOCO_MINVAL]
    if small:
        raise ModelError(f"links {', '.join(small)} have a mass or principal inertia of at most {MUJOCO_MINVAL:g}, "
                         "which MuJoCo rejects for moving bodies: such a link is not plausible; identify with a "
                         "prior toward the URDF (prior_weight / --prior-weight), or export to urdf, c or json")


def _motor_elements(root: ET.Element, model, friction: dict) -> None:
    """One fixed tendon per motor (rotor inertia, viscous and Coulomb friction) and, with identified drive
    gains, one motor actuator per tendon (module docstring)."""
    tr = model.transmission
    tendons = ET.SubElement(root, "tendon")
    for k, name in enumerate(tr.motors):
        el = ET.SubElement(tendons, "fixed", name=name, armature=format_float(friction["armature"][k]),
                           damping=format_float(friction["fv"][k]), frictionloss=format_float(friction["fc"][k]))
        for j, joint in enumerate(model.joint_names):
            if tr.motor_from_joint[k, j] != 0:
                ET.SubElement(el, "joint", joint=joint, coef=format_float(tr.motor_from_joint[k, j]))
    gains = getattr(model, "drive_gains", None)
    if gains is not None:
        actuators = ET.SubElement(root, "actuator")
        for k, name in enumerate(tr.motors):
            ET.SubElement(actuators, "motor", name=f"{name}_current", tendon=name, gear=format_float(gains[k]))


def mjcf_text(model: PhysicalModel) -> str:
    """The MJCF document of a physical model (see the module docstring).

    Raises ModelError when a link's mass or principal inertia is too small for MuJoCo."""
    bodies = body_tree(model)
    _check_masses(bodies)
    friction = model.friction
    motor_side = getattr(model, "transmission", None) is not None
    joint_friction = friction
    if motor_side:  # friction and armature live on the tendons; the offset is written per joint
        zero = np.zeros(model.n)
        joint_friction = {"armature": zero, "fv": zero, "fc": zero,
                          "offset": model.transmission.joint_torque(friction["offset"])}
    root = ET.Element("mujoco", model=f"{model.robot.name}_identified")
    ET.SubElement(root, "compiler", angle="radian", autolimits="true", inertiafromgeom="false")
    ET.SubElement(root, "option", gravity=_vec(model.robot.gravity_vector), integrator="implicitfast")
    custom = ET.SubElement(root, "custom")
    ET.SubElement(custom, "numeric", name="mfid_offset", data=_vec(joint_friction["offset"]))
    ET.SubElement(custom, "numeric", name="mfid_coulomb_width", data=format_float(model.coulomb_width))
    ET.SubElement(custom, "text", name="mfid_note", data=(
        "identified by mfid; add mfid_offset [N m] per joint through qfrc_applied; frictionloss is MuJoCo's "
        "dry friction, the model's Coulomb term is fc tanh(qd / mfid_coulomb_width)"
        + ("; friction and rotor inertia are on the motor tendons (qm = N q)" if motor_side else "")))
    elements: list[ET.Element] = []
    world = ET.SubElement(root, "worldbody")
    for k, b in enumerate(bodies):
        elements.append(_body_element(world if b.parent < 0 else elements[b.parent], b, joint_friction, k))
    if motor_side:
        _motor_elements(root, model, friction)
    ET.indent(root)
    return ET.tostring(root, encoding="unicode") + "\n"


def export_mjcf(model: PhysicalModel, path) -> Path:
    """Write the physical model as an MJCF file to ``path``; returns the path.

    Raises ModelError for models that are not physical or not physically consistent (MuJoCo needs positive
    masses and inertias) or with a link too light for MuJoCo, for a directory, a missing folder, or the
    model's own source URDF."""
    require_consistent(model, "mjcf")
    return write_texts(model, (path, mjcf_text(model)))[0]
