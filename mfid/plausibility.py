"""Plausibility of identified inertial parameters against the URDF (a reference, not ground truth).

Per link (the body carried by joint j, with the links welded to it), from the identified standard
parameters ``pi = [m, h, I_o]`` (kg, kg m, kg m^2 about the joint frame) and the URDF's:

- mass m and the ratio m / m_URDF;
- centre of mass ``c = h / m`` [m] in the joint frame, its distance to the URDF's, and whether it
  lies inside the link's bounding region (:func:`mfid.robots.geometry.link_regions`: the URDF
  collision/visual geometry, else the CAD inertia);
- principal moments about the centre of mass ``I_c = I_o - m (|c|^2 1 - c c^T)`` (ascending) and
  their ratios to the URDF's (both sorted).

Flags (each a short code with a sentence): ``mass_ratio`` (m / m_URDF outside ``mass_ratio``,
default 1/3..3), ``near_zero_mass`` (m < ``near_zero_fraction`` m_URDF, default 1 %, or m <= 0),
``com_outside`` (centre of mass outside the bounding region), ``triangle_inequality`` (principal
moments with I_1 + I_2 < I_3, beyond ``TRIANGLE_RTOL``: no physical body), ``moment_ratio`` (a
principal moment off the URDF's by more than ``moment_ratio``, default 10x).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from mfid.errors import ModelError
from mfid.robots.geometry import link_regions

__all__ = ["LinkPlausibility", "PlausibilityReport", "plausibility_report", "is_plausible", "format_plausibility",
           "MASS_RATIO", "MOMENT_RATIO", "NEAR_ZERO_FRACTION"]

#: mass ratio range (to the URDF's) counted as plausible
MASS_RATIO = (1.0 / 3.0, 3.0)
#: principal moments may differ from the URDF's by at most this factor
MOMENT_RATIO = 10.0
#: a mass below this fraction of the URDF's counts as near zero
NEAR_ZERO_FRACTION = 0.01
#: relative slack of the triangle inequality (round-off)
TRIANGLE_RTOL = 1e-6


@dataclasses.dataclass
class LinkPlausibility:
    """One link's figures (units: kg, m, kg m^2) and flags ({code: sentence}).

    link : 1-based link index (the body carried by joint ``link``).  name : its joint's name.
    mass, reference_mass : identified and URDF mass [kg].  mass_ratio : mass / reference_mass (inf when the
    URDF mass is 0).  com, reference_com : (3,) centres of mass in the joint frame [m] (NaN when the mass
    is <= 0).  com_distance : |com - reference_com| [m].  com_inside : whether com lies in the link's
    bounding region (None without a region or a finite com).  region_source : "<kind> from <source>" of
    that region, or None.  principal_moments, reference_moments : (3,) principal moments about the centre
    of mass, ascending [kg m^2].  moment_ratios : (3,) their ratios (inf where the URDF's is <= 0).
    flags : {code: sentence} for mass_ratio, near_zero_mass, com_outside, triangle_inequality, moment_ratio.
    """

    link: int
    name: str
    mass: float
    reference_mass: float
    mass_ratio: float
    com: np.ndarray
    reference_com: np.ndarray
    com_distance: float
    com_inside: bool | None
    region_source: str | None
    principal_moments: np.ndarray
    reference_moments: np.ndarray
    moment_ratios: np.ndarray
    flags: dict

    def to_dict(self) -> dict:
        """Plain-Python dict (JSON-able; non-finite numbers become None)."""
        from mfid.io.files import jsonable

        return jsonable(dataclasses.asdict(self))


@dataclasses.dataclass
class PlausibilityReport:
    """Per-link plausibility of an identified physical model against its URDF reference.

    robot : robot name.  reference : what the URDF is taken as (a reference, not ground truth).
    links : LinkPlausibility per link.  thresholds : the limits used.
    """

    robot: str
    reference: str
    links: list
    thresholds: dict

    @property
    def flags(self) -> list[str]:
        """Every flag as "link j (name): sentence"."""
        return [f"link {ln.link} ({ln.name}): {text}" for ln in self.links for text in ln.flags.values()]

    @property
    def plausible(self) -> bool:
        """True when no link has a flag."""
        return not any(ln.flags for ln in self.links)

    def to_dict(self) -> dict:
        """Plain-Python dict (JSON-able) with ``plausible`` and the flag sentences."""
        return {"robot": self.robot, "reference": self.reference, "plausible": self.plausible,
                "flags": self.flags, "thresholds": dict(self.thresholds),
                "links": [ln.to_dict() for ln in self.links]}


def _body(pi):
    """(mass, centre of mass (3,), principal moments about it (3,) ascending) of 10 parameters."""
    m = float(pi[0])
    Io = np.array([[pi[4], pi[5], pi[7]], [pi[5], pi[6], pi[8]], [pi[7], pi[8], pi[9]]], dtype=float)
    if not m > 0:
        return m, np.full(3, np.nan), np.linalg.eigvalsh(Io)
    c = np.asarray(pi[1:4], dtype=float) / m
    Ic = Io - m * (c @ c * np.eye(3) - np.outer(c, c))
    return m, c, np.linalg.eigvalsh(0.5 * (Ic + Ic.T))


def plausibility_report(model, robot=None, *, regions=None, mass_ratio=MASS_RATIO, moment_ratio: float = MOMENT_RATIO,
                        near_zero_fraction: float = NEAR_ZERO_FRACTION, reference: str | None = None
                        ) -> PlausibilityReport:
    """Report of ``model`` (a PhysicalModel, or anything with ``link_parameters`` (L, 10) and
    ``robot``) against ``robot``'s URDF inertials (default: the model's robot).

    regions : per-link bounding regions (default :func:`mfid.robots.geometry.link_regions`).
    mass_ratio : (lo, hi) with 0 < lo <= 1 <= hi.  moment_ratio : > 1.  near_zero_fraction : in [0, 1).
    reference : how to name the URDF (default "URDF (reference, not ground truth)").
    Raises ModelError when the model and the robot have different link counts or a threshold is bad.
    """
    robot = robot if robot is not None else getattr(model, "robot", None)
    if robot is None:
        raise ModelError("a plausibility report needs the robot (URDF) whose inertials are the reference")
    lo, hi = (float(v) for v in mass_ratio)
    if not (0 < lo <= 1 <= hi) or not float(moment_ratio) > 1 or not 0 <= float(near_zero_fraction) < 1:
        raise ModelError(f"plausibility thresholds must satisfy 0 < lo <= 1 <= hi (mass_ratio {mass_ratio}), "
                         f"moment_ratio > 1 ({moment_ratio}), 0 <= near_zero_fraction < 1 ({near_zero_fraction})")
    P = np.asarray(model.link_parameters, dtype=float)
    P0 = np.asarray(robot.inertial_parameters(), dtype=float).reshape(-1, 10)
    if P.shape != P0.shape:
        raise ModelError(f"the model has {P.shape[0]} links but robot {robot.name} has {P0.shape[0]}")
    regions = link_regions(robot) if regions is None else list(regions)
    names = [robot.model.names[j] for j in range(1, robot.model.njoints)]
    links = []
    for i in range(P.shape[0]):
        m, c, mom = _body(P[i])
        m0, c0, mom0 = _body(P0[i])
        region = regions[i] if i < len(regions) else None
        ratio = m / m0 if m0 > 0 else math.inf
        with np.errstate(divide="ignore", invalid="ignore"):
            mratio = np.where(mom0 > 0, mom / mom0, np.inf)
        inside = None if region is None or not np.isfinite(c).all() else region.contains(c)
        flags = {}
        if not m > near_zero_fraction * max(m0, 0.0) or not m > 0:
            flags["near_zero_mass"] = f"mass {m:.3g} kg is near zero (URDF {m0:.3g} kg)"
        elif not lo <= ratio <= hi:
            flags["mass_ratio"] = f"mass {m:.3g} kg is {ratio:.3g}x the URDF's {m0:.3g} kg (plausible {lo:.3g}..{hi:.3g}x)"
        if inside is False:
            flags["com_outside"] = (f"centre of mass {np.round(c, 3).tolist()} m is outside the link's bounding "
                                    f"{region.kind} (from its {region.source})")
        if mom[0] + mom[1] < mom[2] - TRIANGLE_RTOL * max(abs(mom[2]), 1e-12) or mom[0] < -TRIANGLE_RTOL * max(abs(mom[2]), 1e-12):
            flags["triangle_inequality"] = (f"principal moments {np.round(mom, 5).tolist()} kg m^2 violate the "
                                            "triangle inequality (no physical body)")
        elif np.any(mom0 > 0) and np.any((mratio > moment_ratio) | (mratio < 1.0 / moment_ratio)):
            flags["moment_ratio"] = (f"principal moments {np.round(mom, 5).tolist()} kg m^2 are off the URDF's "
                                     f"{np.round(mom0, 5).tolist()} by more than {moment_ratio:g}x")
        links.append(LinkPlausibility(
            link=i + 1, name=names[i], mass=m, reference_mass=m0, mass_ratio=ratio, com=c, reference_com=c0,
            com_distance=float(np.linalg.norm(c - c0)), com_inside=inside,
            region_source=None if region is None else f"{region.kind} from {region.source}",
            principal_moments=mom, reference_moments=mom0, moment_ratios=mratio, flags=flags,
        ))
    thresholds = {"mass_ratio": [lo, hi], "moment_ratio": float(moment_ratio),
                  "near_zero_fraction": float(near_zero_fraction)}
    return PlausibilityReport(robot.name, reference or "URDF (reference, not ground truth)", links, thresholds)


def is_plausible(report: PlausibilityReport) -> bool:
    """True when the report has no flag (every mass, centre of mass and inertia plausible)."""
    return report.plausible


def format_plausibility(report: PlausibilityReport) -> str:
    """Text table (one line per link) and the flags, for the CLI.

    ``report``: a :class:`PlausibilityReport` (:func:`plausibility_report`)."""
    lines = [f"plausibility against the {report.reference}: "
             + ("plausible" if report.plausible else f"{len(report.flags)} flag(s)"),
             "  link  mass [kg]  URDF [kg]  ratio   CoM shift [mm]  CoM in region   moment ratios"]
    for ln in report.links:
        inside = "-" if ln.com_inside is None else ("yes" if ln.com_inside else "NO")
        ratios = " ".join(f"{r:.2g}" for r in ln.moment_ratios)
        lines.append(f"  {ln.link:>4}  {ln.mass:9.4g}  {ln.reference_mass:9.4g}  {ln.mass_ratio:5.3g}  "
                     f"{1000 * ln.com_distance:14.1f}  {inside:>13}   {ratios}")
    lines += [f"  warning: {f}" for f in report.flags]
    return "\n".join(lines)
