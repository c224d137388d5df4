"""One entry point for every export format, and the check that refuses models not worth exporting."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np

from mfid.errors import ModelError
from mfid.export.c_header import export_c
from mfid.export.document import export_json
from mfid.export.mjcf import export_mjcf
from mfid.export.urdf import export_urdf
from mfid.identification.payload import payload_frame, payload_transform
from mfid.models import Model, PhysicalModel
from mfid.plausibility import is_plausible, plausibility_report

__all__ = ["FORMATS", "export_model"]

#: export format -> one-line description (the CLI's --format choices and help)
FORMATS = {
    "json": "consumer document (any model): kinematics, inertials about the CoM, friction, units, provenance",
    "urdf": "physical, consistent: URDF with the identified inertials and <dynamics>, plus <file>.friction.json",
    "mjcf": "physical, consistent: MuJoCo MJCF with inertials, armature, damping and frictionloss",
    "c": "physical or dynamics-informed: dependency-free C99 header (inverse dynamics, M, C qd, G)",
}

_WRITERS = {"json": export_json, "urdf": export_urdf, "mjcf": export_mjcf, "c": export_c}


def _parameters(model: Model) -> tuple[np.ndarray, list[str]]:
    if isinstance(model, PhysicalModel):
        return model.parameters, model.parameter_names
    return np.asarray(model.theta, dtype=float), list(model.regressor.parameter_names)


def _arm_and_payload(model: PhysicalModel):
    """(the arm, the payload's plausibility dict or None) of a physical model.  For a payload model
    (``info["payload"]``, :mod:`mfid.identification.payload`) the arm is the model's links with the payload's
    share T phi removed from the link it rides on: the URDF describes the arm, and the payload was checked
    on its own (mass, centre of mass, gyration radius) when it was identified."""
    pl = model.info.get("payload") if isinstance(model.info, dict) else None
    if not isinstance(pl, dict) or "frame" not in pl or "parameters" not in pl:
        return model, None
    j, placement, _ = payload_frame(model.robot, pl["frame"])
    links = np.array(model.link_parameters, dtype=float)
    links[j - 1] -= payload_transform(placement) @ np.asarray(pl["parameters"], dtype=float)
    return SimpleNamespace(link_parameters=links, robot=model.robot), pl.get("plausibility") or {}


def _check_exportable(model: Model) -> None:
    """Refuse to export a model a controller should not use (ModelError saying why; force=True skips this).

    Refused: NaN or infinite parameters; a physical model whose links are all massless and inertia-free
    (every inertial parameter zero); a physically consistent model (``model.consistent``, the ``physical``
    method: the one that claims physical parameters a simulator can use) that is implausible against its URDF reference
    (:func:`mfid.plausibility.is_plausible`: masses outside 1/3..3x the URDF's, near-zero masses, centres of
    mass outside the link's bounding region, principal moments violating the triangle inequality or off
    by more than 10x; a payload model's arm without its payload, and the payload by its own check); the
    message names the links and why.  OLS/WLS models are not physical bodies in the
    first place (URDF and MJCF refuse them; the C header and JSON reproduce whatever parameters they hold).
    """
    values, names = _parameters(model)
    bad = np.flatnonzero(~np.isfinite(values))
    override = "pass force=True (mfid export --force) to export it anyway"
    if bad.size:
        shown = ", ".join(names[i] for i in bad[:5]) + (f" and {bad.size - 5} more" if bad.size > 5 else "")
        raise ModelError(f"the model has {bad.size} NaN or infinite parameters ({shown}): it would make a "
                         f"controller output NaN; identify again, or {override}")
    if isinstance(model, PhysicalModel) and not np.any(model.link_parameters):
        raise ModelError(f"every link of the physical model is massless (all inertial parameters are zero): it "
                         f"predicts no inertia and no gravity; identify again, or {override}")
    if isinstance(model, PhysicalModel) and model.consistent:
        arm, payload = _arm_and_payload(model)
        report = plausibility_report(arm)
        if payload is not None and not payload.get("plausible", True):
            raise ModelError(f"the identified payload is implausible ({'; '.join(payload['flags'].values())}); a "
                             f"simulator or controller would use these values: identify it again, or {override}")
        if not is_plausible(report):
            flags = report.flags
            shown = "; ".join(flags[:4]) + (f"; and {len(flags) - 4} more" if len(flags) > 4 else "")
            raise ModelError(f"the physical model is implausible against the {report.reference}: {shown}; a "
                             "simulator or controller would use these values: identify again (mfid identify "
                             f"--prior-weight auto, --mass-ratio LO:HI), or {override}")


def export_model(model: Model, path, fmt: str = "json", *, force: bool = False) -> Path:
    """Write ``model`` in format ``fmt`` (a key of FORMATS) to ``path``; returns the path written.

    Unless ``force``, refuses models that fail :func:`_check_exportable`.  Raises ModelError for an unknown
    format, a refused model, a format the model kind does not support (a model with a transmission: MJCF
    only, even with ``force``), or a bad output path.
    """
    if fmt not in FORMATS:
        raise ModelError(f"unknown export format {fmt!r}: expected one of {', '.join(FORMATS)}")
    if getattr(model, "transmission", None) is not None and fmt != "mjcf":
        raise ModelError(f"the model's friction and rotor inertia act on the motor side, through its transmission "
                         f"(tau_joint = N^T tau_motor); the {fmt} export has joint-side friction only and would "
                         "misstate them: export --format mjcf (tendons carry the transmission)")
    if not force:
        _check_exportable(model)
    return _WRITERS[fmt](model, path)
