"""Bounding regions of an arm's links, for plausibility checks and bounds on identified inertials.

Each moving body of the (reduced) Pinocchio model, the body carried by joint j with every link
welded to it (locked joints included), gets a region in that joint's frame [m]:

- ``"collision"`` / ``"visual"``: the axis-aligned box around the URDF's collision (else visual)
  geometry of those links (each mesh's or primitive's local bounding box, its 8 corners placed in
  the joint frame at the configuration the locked joints are held at), extended to contain the
  CAD centre of mass (some URDFs, the UR5's wrists for one, put it off the meshes);
- ``"inertia"`` (no usable geometry): the uniform-density solid ellipsoid with the CAD body's mass,
  centre of mass and rotational inertia (density realisability, Wensing, Kim, Slotine 2017), its
  semi-axes ``a_k = sqrt(5 sigma_k / m)`` (sigma_k the eigenvalues of the second-moment matrix
  ``Sigma_c = 0.5 tr(I_c) 1 - I_c`` about the centre of mass) scaled by ``inertia_scale``.

A box is turned into its circumscribed ellipsoid (semi-axes sqrt(3) times the half extents) where
an ellipsoid is needed (the LMI ``tr(Q J) >= 0``), and an ellipsoid into its bounding box.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pinocchio as pin

from mfid.errors import RobotError
from mfid.robots.catalog import example_robot_data_dir

__all__ = ["LinkRegion", "link_regions", "REGION_SOURCES", "INERTIA_SCALE"]

#: Where a region may come from, in the order tried by ``source="auto"``.
REGION_SOURCES = ("collision", "visual", "inertia")
#: Default scale of the CAD-inertia ellipsoid (a real link is not a uniform solid ellipsoid).
INERTIA_SCALE = 2.0
#: Smallest semi-axis / half extent [m] (flat or point-like geometry).
MIN_EXTENT = 1e-3


@dataclasses.dataclass(frozen=True)
class LinkRegion:
    """A link's bounding region in its joint frame [m].

    link : joint number (from 1).  name : joint name.  source : "collision", "visual" or "inertia".
    kind : "box" (lower, upper (3,)) or "ellipsoid" (center (3,), semi_axes (3,), rotation (3, 3)
    whose columns are the axes).  Both descriptions are always filled (:meth:`box`, :meth:`ellipsoid`).
    """

    link: int
    name: str
    source: str
    kind: str
    lower: np.ndarray
    upper: np.ndarray
    center: np.ndarray
    semi_axes: np.ndarray
    rotation: np.ndarray

    def contains(self, point, rtol: float = 1e-9) -> bool:
        """Whether ``point`` (3,) [m] lies inside the region (box or ellipsoid, by kind)."""
        x = np.asarray(point, dtype=float).ravel()
        if not np.isfinite(x).all():
            return False
        if self.kind == "box":
            tol = rtol * max(float(np.abs(self.upper - self.lower).max()), 1.0)
            return bool(np.all(x >= self.lower - tol) and np.all(x <= self.upper + tol))
        y = self.rotation.T @ (x - self.center) / self.semi_axes
        return bool(y @ y <= 1.0 + rtol)

    def box(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) (3,) of the region's axis-aligned bounding box."""
        return self.lower.copy(), self.upper.copy()

    def ellipsoid(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(center, semi_axes, rotation) of the region's ellipsoid (circumscribed for a box)."""
        return self.center.copy(), self.semi_axes.copy(), self.rotation.copy()

    def to_dict(self) -> dict:
        """Plain-Python dict (JSON-able)."""
        return {"link": self.link, "name": self.name, "source": self.source, "kind": self.kind,
                "lower": self.lower.tolist(), "upper": self.upper.tolist(), "center": self.center.tolist(),
                "semi_axes": self.semi_axes.tolist(), "rotation": self.rotation.tolist()}


def _box_region(link, name, source, lower, upper) -> LinkRegion:
    half = np.maximum(0.5 * (upper - lower), MIN_EXTENT)
    center = 0.5 * (upper + lower)
    return LinkRegion(link, name, source, "box", center - half, center + half, center, np.sqrt(3.0) * half, np.eye(3))


def _ellipsoid_region(link, name, source, center, axes, R) -> LinkRegion:
    axes = np.maximum(axes, MIN_EXTENT)
    reach = np.sqrt(((R * axes[None, :]) ** 2).sum(axis=1))  # half extents of the rotated ellipsoid
    return LinkRegion(link, name, source, "ellipsoid", center - reach, center + reach, center, axes, R)


def inertia_region(link: int, name: str, parameters, scale: float = INERTIA_SCALE) -> LinkRegion | None:
    """The scaled uniform-density ellipsoid of one body's 10 parameters (module docstring), or None
    for a body without positive mass."""
    pi = np.asarray(parameters, dtype=float)
    m = pi[0]
    if not m > 0:
        return None
    c = pi[1:4] / m
    Io = np.array([[pi[4], pi[5], pi[7]], [pi[5], pi[6], pi[8]], [pi[7], pi[8], pi[9]]])
    Ic = Io - m * (c @ c * np.eye(3) - np.outer(c, c))
    sigma, R = np.linalg.eigh(0.5 * np.trace(Ic) * np.eye(3) - Ic)
    axes = scale * np.sqrt(5.0 * np.maximum(sigma, 0.0) / m)
    return _ellipsoid_region(link, name, "inertia", c, axes, R)


def _geometry_model(full: pin.Model, urdf: str, kind: str):
    gtype = pin.GeometryType.COLLISION if kind == "collision" else pin.GeometryType.VISUAL
    dirs = [str(example_robot_data_dir().parent.parent), str(Path(urdf).resolve().parent)]
    try:
        return pin.buildGeomFromUrdf(full, urdf, gtype, package_dirs=dirs)
    except (RuntimeError, ValueError, OSError):
        return None


def _geometry_boxes(robot, kind: str) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """joint index (1..n) -> (lower, upper) of the boxes of the URDF geometry of kind `kind`."""
    if robot.source is None or not Path(robot.source).is_file():
        return {}
    full = pin.buildModelFromUrdf(robot.source)
    geom = _geometry_model(full, robot.source, kind)
    if geom is None or geom.ngeoms == 0:
        return {}
    data, gdata = full.createData(), geom.createData()
    pin.forwardKinematics(full, data, pin.neutral(full))
    pin.updateGeometryPlacements(full, data, geom, gdata)
    reduced = {robot.model.names[j]: j for j in range(1, robot.model.njoints)}
    corners = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)], dtype=float)
    out: dict[int, list] = {}
    for g, obj in enumerate(geom.geometryObjects):
        jf = obj.parentJoint
        while jf > 0 and full.names[jf] not in reduced:
            jf = full.parents[jf]
        if jf == 0:
            continue  # fixed to the base
        shape = obj.geometry
        shape.computeLocalAABB()
        lo, hi = np.asarray(shape.aabb_local.min_), np.asarray(shape.aabb_local.max_)
        if not (np.isfinite(lo).all() and np.isfinite(hi).all()):
            continue
        pts = lo + corners * (hi - lo)
        M = data.oMi[jf].inverse() * gdata.oMg[g]
        pts = pts @ M.rotation.T + M.translation
        out.setdefault(reduced[full.names[jf]], []).append(pts)
    return {j: (np.min(np.vstack(p), axis=0), np.max(np.vstack(p), axis=0)) for j, p in out.items()}


def link_regions(robot, *, source: str = "auto", inertia_scale: float = INERTIA_SCALE) -> list:
    """One LinkRegion (or None) per joint of ``robot`` (list of n), in each joint's frame.

    source : "auto" (collision geometry, else visual, else the CAD inertia, per link),
    "collision", "visual" or "inertia" (only that; links without it get None).
    inertia_scale : > 0, scale of the CAD-inertia ellipsoid.  The CAD inertia is the robot's
    model (the URDF's inertials).  Raises RobotError for an unknown source or a bad scale.
    """
    if source not in ("auto",) + REGION_SOURCES:
        raise RobotError(f"unknown bounding-region source {source!r}: expected auto, {', '.join(REGION_SOURCES)}")
    if not float(inertia_scale) > 0:
        raise RobotError(f"inertia_scale must be > 0, got {inertia_scale!r}")
    kinds = REGION_SOURCES if source == "auto" else (source,)
    boxes = {k: _geometry_boxes(robot, k) for k in kinds if k != "inertia"}
    pis = robot.inertial_parameters().reshape(-1, 10)
    regions = []
    for j in range(1, robot.model.njoints):
        name = robot.model.names[j]
        region = None
        for k in kinds:
            if k == "inertia":
                region = inertia_region(j, name, pis[j - 1], inertia_scale)
            elif j in boxes[k]:
                lo, hi = boxes[k][j]
                if pis[j - 1][0] > 0:  # the CAD centre of mass is always inside (some URDFs put it off the mesh)
                    c0 = pis[j - 1][1:4] / pis[j - 1][0]
                    lo, hi = np.minimum(lo, c0), np.maximum(hi, c0)
                region = _box_region(j, name, k, lo, hi)
            if region is not None:
                break
        regions.append(region)
    return regions
