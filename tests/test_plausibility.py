"""The plausibility report and the link bounding regions it checks against."""

import json
import types

import numpy as np
import pinocchio as pin
import pytest

from mfid.errors import ModelError, RobotError
from mfid.estimators import ellipsoid_matrix, pseudo_inertia
from mfid.io.files import json_text
from mfid.plausibility import format_plausibility, is_plausible, plausibility_report
from mfid.robots import load_robot
from mfid.robots.geometry import inertia_region, link_regions

TRIANGLE_ATOL = 1e-12


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


def _model(robot, P):
    """A model-like object: identified link parameters (L, 10) of `robot`."""
    return types.SimpleNamespace(link_parameters=np.asarray(P, dtype=float), robot=robot)


def test_the_urdf_itself_is_plausible_and_inside_its_regions(panda):
    P0 = panda.inertial_parameters().reshape(-1, 10)
    report = plausibility_report(_model(panda, P0))
    assert is_plausible(report) and report.flags == []
    for ln in report.links:
        assert ln.mass_ratio == pytest.approx(1.0) and ln.com_inside is True and ln.com_distance == 0.0
        assert ln.region_source == "box from collision"
        assert np.allclose(ln.moment_ratios, 1.0)
    d = json.loads(json_text(report.to_dict()))
    assert d["plausible"] is True and len(d["links"]) == 7 and "not ground truth" in d["reference"]


def test_a_planted_implausible_model_is_flagged(panda):
    P = panda.inertial_parameters().reshape(-1, 10).copy()
    P[0] *= 115.0  # link 1: 115x the mass (and inertia)
    P[1, 0] *= 1e-3  # link 2: near-zero mass, same first moments -> CoM 1000x farther out
    body = panda.model.inertias[3]  # link 3: the same body with its CoM moved 30 cm, outside the link
    P[2] = pin.Inertia(body.mass, body.lever + [0.0, 0.0, -0.3], body.inertia).toDynamicParameters()
    P[3, 4] += 1.0  # link 4: Ixx + 1 kg m^2 -> principal moments break the triangle inequality
    P[4, 4:] *= 20.0  # link 5: inertia 20x, same mass and CoM
    report = plausibility_report(_model(panda, P))
    flags = {ln.link: set(ln.flags) for ln in report.links}
    assert flags[1] >= {"mass_ratio", "moment_ratio"}
    assert flags[2] >= {"near_zero_mass", "com_outside"}
    assert flags[3] == {"com_outside"}
    assert "triangle_inequality" in flags[4]
    assert flags[5] == {"moment_ratio"}
    assert flags[6] == set() and flags[7] == set()
    mom = report.links[3].principal_moments
    assert mom[0] + mom[1] < mom[2] - TRIANGLE_ATOL
    assert not is_plausible(report)
    text = format_plausibility(report)
    assert "link 1 (panda_joint1): mass" in text and "115x" in text and "triangle inequality" in text


def test_bad_inputs_raise(panda):
    P0 = panda.inertial_parameters().reshape(-1, 10)
    with pytest.raises(ModelError, match="6 links but robot panda has 7"):
        plausibility_report(_model(panda, P0[:6]))
    with pytest.raises(ModelError, match="thresholds"):
        plausibility_report(_model(panda, P0), mass_ratio=(2.0, 3.0))
    with pytest.raises(RobotError, match="unknown bounding-region source 'mesh'"):
        link_regions(panda, source="mesh")


def test_regions_from_geometry_and_from_the_cad_inertia():
    ur5 = load_robot("ur5")
    regions = link_regions(ur5)
    P0 = ur5.inertial_parameters().reshape(-1, 10)
    assert [g.source for g in regions] == ["collision"] * 6
    # the UR5's wrist inertials sit off their meshes: the box is extended to hold the URDF centre of mass
    assert all(g.contains(p[1:4] / p[0]) for g, p in zip(regions, P0))
    assert [g.source for g in link_regions(ur5, source="visual")] == ["visual"] * 6
    # the CAD-inertia ellipsoid (uniform density, scale 1) holds exactly the second moments of the body:
    # tr(Q J0) = m (1 - 3/5) for a solid ellipsoid
    for p in P0:
        g = inertia_region(1, "x", p, scale=1.0)
        Q = ellipsoid_matrix(*g.ellipsoid())
        assert np.sum(Q * pseudo_inertia(p)) == pytest.approx(0.4 * p[0], rel=1e-9)
        assert g.contains(p[1:4] / p[0])
    planar = link_regions(load_robot("planar2"))
    assert [g.source for g in planar] == ["inertia", "inertia"] and planar[0].kind == "ellipsoid"
