"""The JSON export: a consumer document from which another library rebuilds the identified model."""

import json

import numpy as np
import pinocchio as pin
import pytest

import mfid
from _export_models import dynamics_informed_model, identify, physical_model, prismatic_urdf, rel
from mfid.export import export_model

REBUILD_TOL = 1e-12  # relative: Pinocchio model rebuilt from the document alone vs the identified model


def _read(path):
    def no_constants(name):
        raise AssertionError(f"non-standard JSON constant {name}")

    return json.loads(path.read_text(), parse_constant=no_constants)


def _rebuild(doc):
    """Inverse dynamics from the document only: a Pinocchio model built joint by joint, plus the friction."""
    m = pin.Model()
    ids = {}
    for j in doc["joints"]:
        axis = np.array(j["axis"])
        revolute = j["type"] == "revolute"
        jm = pin.JointModelRevoluteUnaligned(axis) if revolute else pin.JointModelPrismaticUnaligned(axis)
        o = j["origin"]
        placement = pin.SE3(np.array(o["rotation"]), np.array(o["translation"]))
        assert np.allclose(pin.Quaternion(*o["quaternion_wxyz"]).toRotationMatrix(), placement.rotation, atol=1e-15)
        jid = m.addJoint(0 if j["parent"] is None else ids[j["parent"]], jm, placement, j["name"])
        i = j["inertial"]
        m.appendBodyToJoint(jid, pin.Inertia(i["mass"], np.array(i["com"]), np.array(i["inertia_com"])),
                            pin.SE3.Identity())
        ids[j["name"]] = jid
    m.gravity.linear = np.array(doc["gravity"])
    fr = {k: np.array([j["friction"][k] for j in doc["joints"]]) for k in ("fv", "fc", "offset", "armature")}
    m.armature = fr["armature"]
    data = m.createData()
    w = doc["coulomb_width"]

    def tau(q, qd, qdd):
        rb = np.stack([pin.rnea(m, data, *row) for row in zip(q, qd, qdd)])
        return rb + fr["fv"] * qd + fr["fc"] * np.tanh(qd / w) + fr["offset"]

    return tau


@pytest.mark.parametrize("name", ["planar2", "ur5", "kinova", "slider"])
def test_physical_document_rebuilds_the_model(name, tmp_path):
    model = physical_model(name, robot=prismatic_urdf(tmp_path) if name == "slider" else None)
    doc = _read(export_model(model, tmp_path / "m.json", "json"))
    assert doc["format"] == "mfid-model-export" and doc["kind"] == "physical"
    assert [j["name"] for j in doc["joints"]] == model.joint_names
    q, qd, qdd = model.robot.random_states(30, np.random.default_rng(1))
    assert rel(_rebuild(doc)(q, qd, qdd), model.inverse_dynamics(q, qd, qdd)) < REBUILD_TOL
    # inertia about the origin = about the CoM + m (|c|^2 I - c c^T) (parallel axis)
    for j in doc["joints"]:
        i = j["inertial"]
        c = np.array(i["com"])
        parallel = np.array(i["inertia_com"]) + i["mass"] * (c @ c * np.eye(3) - np.outer(c, c))
        assert np.allclose(parallel, i["inertia_origin"], rtol=1e-12, atol=1e-15)


def test_identified_model_document_has_base_parameters_with_std(tmp_path):
    robot = mfid.load_robot("planar2")
    rng = np.random.default_rng(2)
    q, qd, qdd = robot.random_states(300, rng)
    tau = robot.inverse_dynamics(q, qd, qdd) + 0.01 * rng.standard_normal(q.shape)
    model = identify(mfid.Dataset.from_arrays(q=q, qd=qd, qdd=qdd, tau=tau, t=np.arange(300) * 1e-3), "ols",
                          robot="planar2")
    doc = _read(export_model(model, tmp_path / "m.json", "json"))
    base = doc["base_parameters"]
    assert [b["name"] for b in base] == model.base["names"]
    assert all(b["std"] > 0 for b in base)
    assert doc["provenance"]["training"]["method"] == "ols"


def test_dynamics_informed_document(tmp_path):
    model = dynamics_informed_model("trig:2", n=2)
    q = np.random.default_rng(3).uniform(-3, 3, (20, 2))
    model.validity = mfid.models.ValidityRegion.from_states(q)
    doc = _read(export_model(model, tmp_path / "m.json", "json"))
    assert doc["basis"]["functions"] == model.regressor.basis.names
    assert set(doc["blocks"]) == set(model.parameters)
    for name, block in model.parameters.items():
        assert np.array_equal(np.array(doc["blocks"][name]["values"]), block)
    assert doc["provenance"]["validity"]["samples"] == 20
    # G(q) from the document's basis codes (0 -> 1, 1 -> cos q_j, 2 -> sin q_j) and its G block
    factors = np.stack([np.ones_like(q), np.cos(q), np.sin(q)], axis=-1)  # (N, n, 3)
    codes = np.array(doc["basis"]["codes"])  # (p, n)
    phi = np.prod(factors[:, np.arange(2), codes], axis=-1)  # (N, p)
    assert rel(phi @ np.array(doc["blocks"]["G"]["values"]).T, model.gravity(q)) < REBUILD_TOL
