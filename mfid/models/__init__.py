"""Identified models: evaluate M, C, G and the inverse dynamics; save and load JSON files."""

from __future__ import annotations

import json
from pathlib import Path

from mfid.errors import ModelError
from mfid.models.base import SCHEMA_VERSION, ExtrapolationWarning, Model, ValidityRegion
from mfid.models.dynamics_informed import DynamicsInformedModel
from mfid.models.physical import PhysicalModel

__all__ = ["Model", "DynamicsInformedModel", "PhysicalModel", "ValidityRegion", "ExtrapolationWarning", "load_model",
           "model_from_dict", "SCHEMA_VERSION"]

_KINDS = {cls.kind: cls for cls in (DynamicsInformedModel, PhysicalModel)}


def model_from_dict(d: dict) -> Model:
    """Rebuild a model from its JSON dictionary (raises ModelError if malformed)."""
    if not isinstance(d, dict):
        raise ModelError(f"a model file holds a JSON object, found {type(d).__name__}")
    version = d.get("schema_version")
    if version is None or int(version) > SCHEMA_VERSION:
        raise ModelError(f"model schema_version {version!r} is not supported (this mfid reads <= {SCHEMA_VERSION})")
    kind = d.get("kind")
    if kind not in _KINDS:
        raise ModelError(f"unknown model kind {kind!r}: expected one of {sorted(_KINDS)}")
    return _KINDS[kind].from_dict(d)


def load_model(path) -> Model:
    """Load a model written by `Model.save` (raises ModelError naming the file on any problem)."""
    path = Path(path)
    if not path.is_file():
        raise ModelError(f"{path}: model file not found")
    try:
        d = json.loads(path.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ModelError(f"{path}: not a JSON model file ({exc})") from exc
    try:
        return model_from_dict(d)
    except ModelError as exc:
        raise ModelError(f"{path}: {exc}") from exc
