"""Identified models: evaluate M, C, G and the inverse dynamics; save and load JSON files."""

from __future__ import annotations

import json
from pathlib import Path

from mfid.errors import ModelError
from mfid.models.base import SCHEMA_VERSION, ExtrapolationWarning, Model, ValidityRegion, check_model_target
from mfid.models.budget import check_parameter_budget, parameter_count
from mfid.models.dynamics_informed import DynamicsInformedModel
from mfid.models.driven import TransmissionPhysicalModel
from mfid.models.physical import PhysicalModel
from mfid.models.schema import check_model_dict

__all__ = ["Model", "DynamicsInformedModel", "PhysicalModel", "ValidityRegion", "ExtrapolationWarning", "load_model",
           "model_from_dict", "TransmissionPhysicalModel", "SCHEMA_VERSION", "check_model_dict", "check_model_target", "parameter_count",
           "check_parameter_budget"]

_KINDS = {cls.kind: cls for cls in (DynamicsInformedModel, PhysicalModel)}


def model_from_dict(d: dict, *, allow_large: bool = False) -> Model:
    """Rebuild a model from its JSON dictionary, after :func:`check_model_dict` (nothing is built
    from a malformed or oversized description).  Raises ModelError naming the bad key.

    ``d``: the dictionary of ``Model.to_dict`` (its ``kind`` picks the class; ``friction_side: "motor"`` a
    :class:`~mfid.models.driven.TransmissionPhysicalModel`); ``allow_large``: keyword-only,
    lift the memory cap on the parameter count (:func:`mfid.models.budget.check_parameter_budget`)."""
    if isinstance(d, dict) and d.get("friction_side") == "motor":  # friction and armature behind a transmission
        check_model_dict(TransmissionPhysicalModel.joint_side_view(d), allow_large=allow_large)
        if d.get("kind") != PhysicalModel.kind:
            raise ModelError(f"model key friction_side 'motor' belongs to a physical model, not kind {d.get('kind')!r}")
        return TransmissionPhysicalModel.from_dict(d)
    check_model_dict(d, allow_large=allow_large)
    return _KINDS[d["kind"]].from_dict(d)


def load_model(path, *, allow_large: bool = False) -> Model:
    """Load a model written by `Model.save` (raises ModelError naming the file on any problem).

    ``path``: the model file (.json; str or path-like): missing, unreadable, not JSON or not a valid model
    description all raise ModelError.

    ``allow_large`` lifts the memory cap on the parameter count (:mod:`mfid.models.budget`).
    """
    path = Path(path)
    if not path.is_file():
        raise ModelError(f"{path}: model file not found")
    try:
        d = json.loads(path.read_bytes().decode("utf-8"))
    except OSError as exc:
        raise ModelError(f"{path}: cannot read the model file ({exc.strerror or exc})") from None
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
        raise ModelError(f"{path}: not a JSON model file ({type(exc).__name__}: {str(exc)[:80]})") from None
    try:
        return model_from_dict(d, allow_large=allow_large)
    except ModelError as exc:
        raise ModelError(f"{path}: {exc}") from None
