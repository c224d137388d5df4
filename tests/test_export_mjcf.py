"""MJCF export: loaded in MuJoCo, M, bias forces and inverse dynamics match the identified model."""

import numpy as np
import pytest

import mfid
from _export_models import dynamics_informed_model, physical_model, prismatic_urdf, rel
from mfid.export import export_model, load_urdf
from mfid.models import PhysicalModel

mujoco = pytest.importorskip("mujoco")

# relative 2-norm over the batch.  MuJoCo and Pinocchio both run O(n) recursions in double precision on
# the same numbers (repr-exact in the file; principal axes from numpy, MuJoCo rebuilds the inertia from
# diaginertia + quat), so the differences are a few ulps times the recursion depth: measured <= 3e-15.
MJ_TOL = 1e-12
N_STATES = 30
FRICTIONLOSS_TOL = 1e-9  # relative to fc: saturated friction loss vs the model's saturated tanh


def _load(model, path):
    m = mujoco.MjModel.from_xml_path(str(export_model(model, path, "mjcf")))
    return m, mujoco.MjData(m)


@pytest.mark.parametrize("name", ["planar2", "ur5", "panda", "kinova", "slider"])  # continuous; prismatic
def test_mujoco_matches_the_identified_model(name, tmp_path):
    model = physical_model(name, robot=prismatic_urdf(tmp_path) if name == "slider" else None)
    m, d = _load(model, tmp_path / f"{name}.xml")
    n = model.n
    assert m.nv == n and [m.joint(j).name for j in range(n)] == model.joint_names
    f = model.friction
    assert np.array_equal(m.dof_armature, f["armature"]) and np.array_equal(m.dof_damping, f["fv"])
    assert np.array_equal(m.dof_frictionloss, f["fc"])
    assert np.array_equal(m.numeric("mfid_offset").data, f["offset"])
    assert np.allclose(m.opt.gravity, model.robot.gravity_vector, rtol=0, atol=0)
    # constraints off: MuJoCo's frictionloss is a dry-friction constraint, not the model's tanh (and
    # joint-limit constraints are inactive inside the limits anyway)
    m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONSTRAINT
    q, qd, qdd = model.robot.random_states(N_STATES, np.random.default_rng(1))
    M, bias, tau = np.zeros((N_STATES, n, n)), np.zeros((N_STATES, n)), np.zeros((N_STATES, n))
    for k in range(N_STATES):
        d.qpos[:], d.qvel[:], d.qacc[:] = q[k], qd[k], qdd[k]
        mujoco.mj_inverse(m, d)
        mujoco.mj_fullM(m, d, M[k])
        bias[k], tau[k] = d.qfrc_bias, d.qfrc_inverse
    assert rel(M, model.mass_matrix(q)) < MJ_TOL
    assert rel(bias, np.einsum("nij,nj->ni", model.coriolis_matrix(q, qd), qd) + model.gravity(q)) < MJ_TOL
    # mj_inverse: M qdd + bias + damping qd (armature in M); Coulomb and offset are what MuJoCo lacks
    representable = model.inverse_dynamics(q, qd, qdd) - f["fc"] * np.tanh(qd / model.coulomb_width) - f["offset"]
    assert rel(tau, representable) < MJ_TOL


def test_frictionloss_saturates_at_the_coulomb_coefficient(tmp_path):
    """With constraints on, at |qd| >= 50 Coulomb widths (tanh = 1 in double precision) MuJoCo's inverse
    friction loss is fc sign(qd), as the model's fc tanh(qd / w): the difference is then the offset only
    (measured <= 6e-13 fc, MuJoCo's constraint solver)."""
    model = physical_model("ur5")
    m, d = _load(model, tmp_path / "ur5.xml")
    f = model.friction
    q, qd, qdd = model.robot.random_states(10, np.random.default_rng(2))
    qd = np.where(qd >= 0, 1.0, -1.0) * np.maximum(np.abs(qd), 1.0)  # |qd| >= 1 rad/s = 50 Coulomb widths
    for k in range(10):
        d.qpos[:], d.qvel[:], d.qacc[:] = q[k], qd[k], qdd[k]
        mujoco.mj_inverse(m, d)
        diff = model.inverse_dynamics(q[k], qd[k], qdd[k]) - f["offset"] - d.qfrc_inverse
        assert np.all(np.abs(diff) < FRICTIONLOSS_TOL * f["fc"]), diff


def test_only_consistent_physical_models_export_to_mjcf(tmp_path):
    with pytest.raises(mfid.ModelError, match="only physical models export to MJCF"):
        export_model(dynamics_informed_model("linear"), tmp_path / "x.xml", "mjcf")
    assert list(tmp_path.iterdir()) == []


def test_nearly_massless_link_is_refused_for_mujoco_but_exports_elsewhere(tmp_path):
    """A consistent model may have a (nearly) massless link (the LMI fit without prior gives 0 kg on real
    data); MuJoCo rejects it, so the MJCF export says so; URDF keeps it exactly."""
    model = physical_model("ur5")
    p = model.parameters.copy()
    p[20:30] *= 1e-17  # link 3: about 4e-17 kg, still a consistent body
    light = PhysicalModel(model.robot, p, model.parameter_names)
    with pytest.raises(mfid.ModelError, match="links forearm_link have a mass or principal inertia.*MuJoCo"):
        export_model(light, tmp_path / "x.xml", "mjcf")
    q, qd, qdd = model.robot.random_states(10, np.random.default_rng(3))
    loaded = load_urdf(export_model(light, tmp_path / "x.urdf", "urdf"))
    assert rel(loaded.inverse_dynamics(q, qd, qdd), light.inverse_dynamics(q, qd, qdd)) < 1e-10
    assert sorted(x.name for x in tmp_path.iterdir()) == ["x.urdf", "x.urdf.friction.json"]
