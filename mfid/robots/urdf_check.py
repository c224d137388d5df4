"""Strict reading of a URDF's numbers before Pinocchio sees it, and silencing urdfdom.

urdfdom (under ``pin.buildModelFromUrdf``) prints a line and drops a value it cannot parse: a
mass ``"abc"`` becomes a massless link that would then be simulated as ground truth.  So the
XML is read here first, with :mod:`xml.etree.ElementTree` after refusing any ``<!DOCTYPE`` or
``<!ENTITY`` (no entity is ever expanded), and every physical number is checked:

- ``<inertial>``: ``<mass value>`` a finite number >= 0; the six ``<inertia>`` entries finite
  numbers forming a positive semi-definite matrix (eigenvalues >= ``-PSD_TOLERANCE`` x its
  largest); a zero mass with a non-zero inertia, or a negative mass, is an error;
- ``<origin xyz rpy>`` of inertials and joints: three finite numbers each;
- ``<dynamics damping friction>`` and ``<limit effort velocity>``: finite and >= 0;
  ``<limit lower upper>``: finite numbers;
- at least one link with a positive mass besides the root (an all-massless arm has no dynamics).

Each violation raises :class:`~mfid.errors.RobotError` naming the file, the link or joint and the
attribute.  :func:`quiet_native_output` captures what native code writes on file descriptors 1
and 2 (urdfdom's own messages) so that none reaches the user's stdout or stderr.
"""

from __future__ import annotations

import math
import os
import re
import sys
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from mfid.errors import RobotError

__all__ = ["check_urdf", "check_urdf_text", "quiet_native_output", "PSD_TOLERANCE", "MAX_URDF_BYTES"]

#: relative tolerance on negative inertia eigenvalues (rounding in published URDFs)
PSD_TOLERANCE = 1e-9
#: largest URDF accepted (real arm descriptions are well below 1 MB)
MAX_URDF_BYTES = 16 * 2**20
_DTD = re.compile(rb"<!\s*(DOCTYPE|ENTITY)", re.IGNORECASE)
_INERTIA_KEYS = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")


def _number(element: ET.Element, attr: str, where: str, *, default: float | None = None, minimum: float | None = None
            ) -> float:
    raw = element.get(attr)
    if raw is None:
        if default is None:
            raise RobotError(f"{where}: <{element.tag}> lacks the attribute {attr}; expected a number")
        return default
    try:
        value = float(raw)
    except ValueError:
        raise RobotError(f"{where}: <{element.tag} {attr}={raw!r}> is not a number; expected a finite number") from None
    if not math.isfinite(value):
        raise RobotError(f"{where}: <{element.tag} {attr}={raw!r}> is not finite; expected a finite number")
    if minimum is not None and value < minimum:
        raise RobotError(f"{where}: <{element.tag} {attr}={raw!r}> is negative; expected a value >= {minimum:g}")
    return value


def _triple(element: ET.Element | None, attr: str, where: str) -> None:
    if element is None or element.get(attr) is None:
        return
    parts = element.get(attr).split()
    try:
        values = [float(p) for p in parts]
    except ValueError:
        values = []
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise RobotError(f"{where}: <{element.tag} {attr}={element.get(attr)!r}>; expected three finite numbers")


def _link_mass(link: ET.Element, where: str) -> float:
    """Mass [kg] of one link after checking its inertial block (0 when it has none)."""
    inertial = link.find("inertial")
    if inertial is None:
        return 0.0
    mass_el = inertial.find("mass")
    if mass_el is None:
        raise RobotError(f"{where}: <inertial> has no <mass value=...>; expected the link mass in kg")
    mass = _number(mass_el, "value", where)
    if mass < 0:
        raise RobotError(f"{where}: <mass value={mass_el.get('value')!r}> is negative; expected a mass >= 0 kg")
    _triple(inertial.find("origin"), "xyz", where)
    _triple(inertial.find("origin"), "rpy", where)
    inertia_el = inertial.find("inertia")
    if inertia_el is None:
        raise RobotError(f"{where}: <inertial> has no <inertia .../>; expected ixx ixy ixz iyy iyz izz in kg m^2")
    xx, xy, xz, yy, yz, zz = (_number(inertia_el, k, where, default=0.0) for k in _INERTIA_KEYS)
    inertia = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
    scale = float(np.max(np.abs(inertia)))
    if mass == 0 and scale > 0:
        raise RobotError(f"{where}: zero mass with a non-zero inertia; expected both zero (a massless link) or a "
                         f"positive mass")
    low = float(np.linalg.eigvalsh(inertia)[0])
    if low < -PSD_TOLERANCE * scale:
        raise RobotError(f"{where}: <inertia> is not positive semi-definite (smallest eigenvalue {low:.3g} kg m^2); "
                         f"expected a physical rotational inertia")
    return mass


def _check_joint(joint: ET.Element, where: str) -> None:
    _triple(joint.find("origin"), "xyz", where)
    _triple(joint.find("origin"), "rpy", where)
    _triple(joint.find("axis"), "xyz", where)
    dynamics = joint.find("dynamics")
    if dynamics is not None:
        for attr in ("damping", "friction"):
            _number(dynamics, attr, where, default=0.0, minimum=0.0)
    limit = joint.find("limit")
    if limit is not None:
        for attr in ("effort", "velocity"):
            _number(limit, attr, where, default=0.0, minimum=0.0)
        for attr in ("lower", "upper"):
            _number(limit, attr, where, default=0.0)


def check_urdf_text(data: bytes | str, source: str = "URDF") -> None:
    """Check URDF text (module docstring); raises RobotError naming ``source`` and the element.

    ``data``: the URDF as bytes or str (at most MAX_URDF_BYTES; no DOCTYPE or entities); ``source``: how
    messages name it (a file path)."""
    raw = data.encode() if isinstance(data, str) else data
    if len(raw) > MAX_URDF_BYTES:
        raise RobotError(f"{source}: {len(raw)} bytes; expected a URDF below {MAX_URDF_BYTES // 2**20} MB")
    if _DTD.search(raw):
        raise RobotError(f"{source}: the URDF declares a DOCTYPE or entities; mfid refuses them (entity expansion "
                         f"can read files or exhaust memory): remove the <!DOCTYPE ...> block")
    try:
        root = ET.fromstring(raw)
    except ET.ParseError as exc:
        raise RobotError(f"{source}: cannot read this URDF: not well-formed XML ({exc}); expected a <robot> document") from None
    if root.tag != "robot":
        raise RobotError(f"{source}: the root element is <{root.tag}>; expected <robot>")
    links = root.findall("link")
    children = {j.find("child").get("link") for j in root.findall("joint") if j.find("child") is not None}
    total = 0.0
    for link in links:
        mass = _link_mass(link, f"{source}: link {link.get('name')!r}")
        if link.get("name") in children:  # the root link does not move
            total += mass
    for joint in root.findall("joint"):
        _check_joint(joint, f"{source}: joint {joint.get('name')!r}")
    if links and children and total == 0:
        raise RobotError(f"{source}: every moving link has zero mass; expected <inertial> blocks with positive "
                         f"masses (an arm without mass has no dynamics to identify)")


def check_urdf(path: str | os.PathLike) -> None:
    """Check a URDF file (see :func:`check_urdf_text`); RobotError when unreadable.

    ``path``: the URDF file (str or path-like)."""
    path = Path(path)
    try:
        with open(path, "rb") as f:
            data = f.read(MAX_URDF_BYTES + 1)
    except OSError as exc:
        raise RobotError(f"{path}: cannot read the URDF ({exc.strerror or exc})") from None
    check_urdf_text(data, str(path))


@contextmanager
def quiet_native_output() -> Iterator[list[str]]:
    """Redirect file descriptors 1 and 2 to a temporary file for the block; yield a list that
    receives the captured text (stripped lines) afterwards.  Python-level ``sys.stdout`` and
    ``sys.stderr`` are flushed first so nothing of theirs is lost or reordered."""
    captured: list[str] = []
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (AttributeError, ValueError, OSError):
            pass
    saved = []
    try:
        sink = tempfile.TemporaryFile()
        for fd in (1, 2):
            saved.append((fd, os.dup(fd)))
            os.dup2(sink.fileno(), fd)
    except OSError:  # no usable descriptors (embedded interpreter): run the block unchanged
        for fd, copy in saved:
            os.dup2(copy, fd)
            os.close(copy)
        yield captured
        return
    try:
        yield captured
    finally:
        for fd, copy in saved:
            os.dup2(copy, fd)
            os.close(copy)
        sink.seek(0)
        captured.extend(line.strip() for line in sink.read().decode("utf-8", "replace").splitlines() if line.strip())
        sink.close()
