"""The model-file schema, checked before anything is built.

A model file is one JSON object (design.md, section 4):

====================  =================================================================
key                   expected
====================  =================================================================
``schema_version``    integer 1..SCHEMA_VERSION
``kind``              ``"dynamics-informed"`` or ``"physical"``
``n``                 integer 1..MAX_JOINTS, the joint count every block is sized by
``joint_names``       n strings (optional)
``validity``          null, or ``q_min``, ``q_max``, ``mean`` (n,) and ``cov`` (n, n) finite, ``samples`` >= 0
``training``          any JSON object (provenance and metrics; null for non-finite numbers)
dynamics-informed     ``regressor`` {kind, n, basis, flags, coulomb_width > 0}; ``parameters``
                      {block: finite list of the block's size}; ``covariance`` null or (p, p) finite
physical              ``robot`` {name, ...}; ``parameter_names`` (p strings); ``standard_parameters``
                      (p,) finite; ``coulomb_width`` null or > 0; ``base`` null or an object
====================  =================================================================

:func:`check_model_dict` raises :class:`~mfid.errors.ModelError` naming the key path (e.g.
``parameters.G[4]``) at the first violation; sizes are computed from ``n`` and the basis in
closed form (:mod:`mfid.models.budget`), so a small file claiming a huge model fails at once.
"""

from __future__ import annotations

import math
from typing import Any

from mfid.errors import ModelError
from mfid.models.budget import MAX_JOINTS, block_sizes, check_parameter_budget

__all__ = ["SCHEMA_VERSION", "MODEL_KINDS", "REGRESSOR_KINDS", "check_model_dict", "is_model_dict"]

SCHEMA_VERSION = 1
MODEL_KINDS = ("dynamics-informed", "physical")
#: regressor kind in the file -> model variant
REGRESSOR_KINDS = {"dynamics-informed": "christoffel", "dynamics-informed-free-c": "free-c"}
_FLAGS = ("damping", "stiffness", "coulomb", "offset", "drop_collinear")
_FLAG_DEFAULTS = {"damping": True, "stiffness": True, "coulomb": False, "offset": False, "drop_collinear": True}


def is_model_dict(d: Any) -> bool:
    """True for a JSON object that declares itself an mfid model (known kind, a schema version)."""
    return isinstance(d, dict) and d.get("kind") in MODEL_KINDS and "schema_version" in d


def _int(value: Any, key: str, lo: int, hi: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < lo or (hi is not None and value > hi):
        want = f"an integer from {lo} to {hi}" if hi is not None else f"an integer >= {lo}"
        raise ModelError(f"model key {key} = {_short(value)}; expected {want}")
    return value


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _positive(value: Any, key: str) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and value > 0):
        raise ModelError(f"model key {key} = {_short(value)}; expected a positive finite number")


def _vector(value: Any, key: str, size: int | None = None) -> None:
    """A flat list of finite numbers (of ``size`` entries when given)."""
    if not isinstance(value, list):
        raise ModelError(f"model key {key} is {type(value).__name__}; expected a list of numbers")
    if size is not None and len(value) != size:
        raise ModelError(f"model key {key} has {len(value)} values; expected {size}")
    for i, x in enumerate(value):
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
            shown = "null (a NaN or infinity when written)" if x is None else _short(x)
            raise ModelError(f"model key {key}[{i}] is {shown}; expected a finite number")


def _matrix(value: Any, key: str, rows: int, cols: int) -> None:
    if not isinstance(value, list) or len(value) != rows:
        got = f"{len(value)} rows" if isinstance(value, list) else type(value).__name__
        raise ModelError(f"model key {key} has {got}; expected a {rows} x {cols} list of lists")
    for i, row in enumerate(value):
        _vector(row, f"{key}[{i}]", cols)


def _object(d: dict, key: str, optional: bool = False) -> dict | None:
    value = d.get(key)
    if value is None and optional:
        return None
    if not isinstance(value, dict):
        what = "missing" if key not in d else type(value).__name__
        raise ModelError(f"model key {key} is {what}; expected a JSON object")
    return value


def _check_validity(d: dict, n: int) -> None:
    v = _object(d, "validity", optional=True)
    if v is None:
        return
    for key in ("q_min", "q_max", "mean"):
        _vector(v.get(key), f"validity.{key}", n)
    _matrix(v.get("cov"), "validity.cov", n, n)
    _int(v.get("samples"), "validity.samples", 0)


def _check_dynamics_informed(d: dict, n: int, allow_large: bool) -> None:
    reg = _object(d, "regressor")
    kind = reg.get("kind", "dynamics-informed")
    if kind not in REGRESSOR_KINDS:
        raise ModelError(f"model key regressor.kind = {_short(kind)}; expected one of {sorted(REGRESSOR_KINDS)}")
    if _int(reg.get("n"), "regressor.n", 1, MAX_JOINTS) != n:
        raise ModelError(f"model key regressor.n = {reg['n']} but n = {n}; expected the same joint count")
    if not isinstance(reg.get("basis"), str):
        raise ModelError(f"model key regressor.basis = {_short(reg.get('basis'))}; expected linear, poly:D or trig:D")
    flags = {}
    for flag in _FLAGS:
        value = reg.get(flag, _FLAG_DEFAULTS[flag])
        if not isinstance(value, bool):
            raise ModelError(f"model key regressor.{flag} = {_short(value)}; expected true or false")
        flags[flag] = value
    if "coulomb_width" in reg:
        _positive(reg["coulomb_width"], "regressor.coulomb_width")
    try:
        sizes = block_sizes(n, reg["basis"], variant=REGRESSOR_KINDS[kind], **flags)
    except ModelError as exc:
        raise ModelError(f"model key regressor.basis: {exc}") from None
    p = sum(sizes.values())
    check_parameter_budget(p, what="model file", allow_large=allow_large)
    params = _object(d, "parameters")
    for name, size in sizes.items():
        if name not in params:
            raise ModelError(f"model key parameters.{name} is missing; expected {size} values for n = {n} and "
                             f"basis {reg['basis']!r}")
        _vector(params[name], f"parameters.{name}", size)
    if d.get("covariance") is not None:
        _matrix(d["covariance"], "covariance", p, p)


def _check_physical(d: dict, n: int) -> None:
    robot = _object(d, "robot")
    if not isinstance(robot.get("name"), str) or not robot["name"]:
        raise ModelError(f"model key robot.name = {_short(robot.get('name'))}; expected a robot name or URDF path")
    names = d.get("parameter_names")
    if not isinstance(names, list) or not all(isinstance(s, str) for s in names):
        raise ModelError("model key parameter_names: expected a list of strings")
    if not names or len(names) > 14 * MAX_JOINTS:
        raise ModelError(f"model key parameter_names has {len(names)} entries; expected 10 per link plus friction")
    _vector(d.get("standard_parameters"), "standard_parameters", len(names))
    if d.get("coulomb_width") is not None:
        _positive(d["coulomb_width"], "coulomb_width")
    base = _object(d, "base", optional=True)
    if base is not None:
        rank = _int(base.get("rank"), "base.rank", 1, len(names))
        _matrix(base.get("K"), "base.K", rank, len(names))
        _vector(base.get("base_parameters"), "base.base_parameters", rank)
        cov = base.get("covariance")
        if not (isinstance(cov, list) and len(cov) == rank and all(isinstance(r, list) and len(r) == rank for r in cov)):
            raise ModelError(f"model key base.covariance: expected a {rank} x {rank} list of lists")


def check_model_dict(d: Any, *, allow_large: bool = False) -> None:
    """Check a model file's JSON object against the schema (module docstring); build nothing.

    ``allow_large`` lifts the memory cap on the parameter count (:mod:`mfid.models.budget`).
    Raises ModelError naming the first bad key.
    """
    if not isinstance(d, dict):
        raise ModelError(f"a model file holds a JSON object, found {type(d).__name__}")
    version = d.get("schema_version")
    if isinstance(version, bool) or not isinstance(version, int) or not 1 <= version <= SCHEMA_VERSION:
        raise ModelError(f"model key schema_version = {_short(version)} is not supported "
                         f"(this mfid reads 1..{SCHEMA_VERSION})")
    kind = d.get("kind")
    if kind not in MODEL_KINDS:
        raise ModelError(f"unknown model kind {_short(kind)}: expected one of {sorted(MODEL_KINDS)}")
    n = _int(d.get("n"), "n", 1, MAX_JOINTS)
    names = d.get("joint_names")
    if names is not None and (not isinstance(names, list) or len(names) != n
                              or not all(isinstance(s, str) for s in names)):
        raise ModelError(f"model key joint_names: expected {n} strings")
    _check_validity(d, n)
    if d.get("training") is not None and not isinstance(d["training"], dict):
        raise ModelError(f"model key training is {type(d['training']).__name__}; expected a JSON object")
    if kind == "physical":
        _check_physical(d, n)
    else:
        _check_dynamics_informed(d, n, allow_large)
