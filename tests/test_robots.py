"""Ground-truth identities of the robots against Pinocchio, finite differences and closed forms."""

import re

import numpy as np
import pinocchio as pin
import pytest

import mfid
from mfid.errors import RobotError
from mfid.robots import CATALOG, PLANAR2, load_robot, planar2_urdf, robot_names
from mfid.robots.catalog import example_robot_data_dir
from mfid.robots.urdf_check import check_urdf, check_urdf_text

SYM_TOL = 1e-12  # relative: M - M^T
ID_TOL = 1e-9  # relative: inverse dynamics vs M qdd + C qd + G + friction
FD_STEP = 1e-6  # central-difference step [rad]
FD_TOL = 1e-6  # relative: finite-difference checks (error ~ h^2 + eps/h)
CLOSED_FORM_TOL = 1e-12

ROBOTS = ["planar2", "ur5", "panda", "kinova", "z1", "xarm7", "double_pendulum"]


@pytest.fixture(scope="module", params=ROBOTS)
def robot(request):
    return load_robot(request.param)


def _states(robot, N=5, seed=0):
    return robot.random_states(N, np.random.default_rng(seed))


def _rel(a, b):
    return np.linalg.norm(a - b) / max(np.linalg.norm(b), 1e-300)


def test_mass_matrix_symmetric_positive_definite(robot):
    q, _, _ = _states(robot, 20)
    M = robot.mass_matrix(q)
    assert M.shape == (20, robot.n, robot.n)
    assert _rel(M, np.swapaxes(M, 1, 2)) < SYM_TOL
    assert np.all(np.linalg.eigvalsh(M) > 0)


def test_inverse_dynamics_decomposition(robot):
    q, qd, qdd = _states(robot, 10)
    tau = robot.inverse_dynamics(q, qd, qdd)
    M, C, G = robot.mass_matrix(q), robot.coriolis_matrix(q, qd), robot.gravity(q)
    friction = robot.damping * qd + robot.coulomb * np.tanh(qd / robot.coulomb_width)
    model = np.einsum("nij,nj->ni", M, qdd) + np.einsum("nij,nj->ni", C, qd) + G + friction
    assert _rel(tau, model) < ID_TOL
    # forward dynamics inverts inverse dynamics
    assert _rel(robot.forward_dynamics(q, qd, tau), qdd) < ID_TOL


def test_urdf_damping_and_friction_are_honoured():
    z1 = load_robot("z1")
    assert np.all(z1.damping > 0) and np.all(z1.coulomb > 0)
    q, qd, qdd = _states(z1, 3)
    extra = z1.inverse_dynamics(q, qd, qdd) - z1.rigid_body_torque(q, qd, qdd)
    assert _rel(extra, z1.damping * qd + z1.coulomb * np.tanh(qd / z1.coulomb_width)) < ID_TOL
    assert np.linalg.norm(extra) > 1e-3  # pin.rnea alone would miss this


def test_mdot_minus_2c_is_skew(robot):
    q, qd, _ = _states(robot, 4, seed=1)
    for qk, qdk in zip(q, qd):
        Mdot = (robot.mass_matrix(qk + FD_STEP * qdk) - robot.mass_matrix(qk - FD_STEP * qdk)) / (2 * FD_STEP)
        N = Mdot - 2 * robot.coriolis_matrix(qk, qdk)
        assert np.linalg.norm(N + N.T) < FD_TOL * max(np.linalg.norm(Mdot), 1.0)


def test_jacobian_matches_finite_differences(robot):
    q, _, _ = _states(robot, 3, seed=2)
    for qk in q:
        J = robot.jacobian(qk)
        assert J.shape == (robot.m, robot.n)
        J_fd = np.empty_like(J)
        for j in range(robot.n):
            dq = np.zeros(robot.n)
            dq[j] = FD_STEP
            J_fd[:, j] = (robot.end_effector(qk + dq) - robot.end_effector(qk - dq)) / (2 * FD_STEP)
        assert np.linalg.norm(J - J_fd) < FD_TOL * max(np.linalg.norm(J), 1.0)


def test_planar2_matches_closed_form_two_link():
    robot = load_robot("planar2")
    l, m, r, g = PLANAR2["length"], PLANAR2["mass"], PLANAR2["radius"], PLANAR2["gravity"]
    lc, izz = l / 2, m * (3 * r**2 + l**2) / 12
    q, _, _ = _states(robot, 10, seed=3)
    c2 = np.cos(q[:, 1])
    M11 = 2 * izz + m * lc**2 + m * (l**2 + lc**2 + 2 * l * lc * c2)
    M12 = izz + m * (lc**2 + l * lc * c2)
    M22 = np.full_like(c2, izz + m * lc**2)
    M = np.stack([np.stack([M11, M12], -1), np.stack([M12, M22], -1)], -2)
    G = np.stack([(m * lc + m * l) * g * np.cos(q[:, 0]) + m * lc * g * np.cos(q[:, 0] + q[:, 1]),
                  m * lc * g * np.cos(q[:, 0] + q[:, 1])], -1)
    assert _rel(robot.mass_matrix(q), M) < CLOSED_FORM_TOL
    assert _rel(robot.gravity(q), G) < CLOSED_FORM_TOL
    assert np.allclose(robot.damping, PLANAR2["damping"])
    x = robot.end_effector(q)
    x_cf = np.stack([l * np.cos(q[:, 0]) + l * np.cos(q[:, 0] + q[:, 1]),
                     l * np.sin(q[:, 0]) + l * np.sin(q[:, 0] + q[:, 1])], -1)
    assert _rel(x, x_cf) < CLOSED_FORM_TOL
    assert np.allclose(robot.effort_limit, 18.0)


def test_regressor_times_true_parameters_is_rnea():
    for name in ("ur5", "panda"):
        robot = load_robot(name)
        pi = robot.inertial_parameters()
        assert pi.shape == (10 * robot.n,)
        q, qd, qdd = _states(robot, 3, seed=4)
        for k in range(3):
            cfg = robot.configuration(q[k])
            Y = pin.computeJointTorqueRegressor(robot.model, robot.data, cfg, qd[k], qdd[k])
            assert _rel(Y @ pi, robot.rigid_body_torque(q[k], qd[k], qdd[k])) < ID_TOL


def test_continuous_joints_use_angles():
    kinova = load_robot("kinova")
    assert kinova.nq == 9 and kinova.n == 6
    q, qd, qdd = _states(kinova, 2, seed=5)
    assert np.allclose(kinova.coordinates(kinova.configuration(q[0])), q[0])
    shifted = q.copy()
    shifted[:, 0] += 2 * np.pi  # joint 1 is continuous: a full turn changes nothing
    assert _rel(kinova.inverse_dynamics(shifted, qd, qdd), kinova.inverse_dynamics(q, qd, qdd)) < ID_TOL
    assert np.isinf(kinova.lower[0]) and np.isfinite(kinova.lower[1])


def test_single_state_and_batch_agree():
    robot = load_robot("ur5")
    q, qd, qdd = _states(robot, 3)
    assert robot.mass_matrix(q[1]).shape == (6, 6)
    assert np.array_equal(robot.mass_matrix(q)[1], robot.mass_matrix(q[1]))
    assert np.array_equal(robot.jacobian(q)[2], robot.jacobian(q[2]))


def test_payload_adds_mass_to_last_link():
    robot = load_robot("planar2")
    heavy = robot.with_payload(0.5)
    assert heavy.inertial_parameters()[10] == pytest.approx(robot.inertial_parameters()[10] + 0.5)
    q = np.array([0.3, 0.4])
    g = robot.gravity(q)
    # a point mass at the tip adds m g l cos(q1+q2) on joint 2
    assert heavy.gravity(q)[1] - g[1] == pytest.approx(0.5 * 9.81 * 0.5 * np.cos(0.7), rel=1e-12)
    assert robot.inertial_parameters()[10] == pytest.approx(1.0)  # the original is untouched


def test_every_catalog_robot_loads():
    for name in robot_names():
        robot = load_robot(name)
        assert robot.n >= 2 and len(robot.joint_names) == robot.n
        assert np.all(np.isfinite(robot.mass_matrix(np.zeros(robot.n))))


def test_any_urdf_path_with_frame_and_lock(tmp_path):
    from mfid.robots.catalog import example_robot_data_dir

    path = example_robot_data_dir() / "panda_description/urdf/panda.urdf"
    robot = load_robot(str(path), end_effector="panda_hand", lock=["panda_finger_joint1", "panda_finger_joint2"])
    assert robot.n == 7
    assert load_robot(str(path)).n == 9  # nothing locked by default for a plain URDF


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"name": "nosuchrobot"}, "unknown robot 'nosuchrobot'"),
        ({"name": "/nonexistent/arm.urdf"}, "does not exist"),
        ({"name": "ur5", "end_effector": "nosuchframe"}, "unknown end-effector frame"),
        ({"name": "ur5", "lock": ["nosuchjoint"]}, "cannot lock joint 'nosuchjoint'"),
    ],
)
def test_bad_robot_input(kwargs, match):
    name = kwargs.pop("name")
    with pytest.raises(mfid.RobotError, match=match):
        load_robot(name, **kwargs)


def test_bad_state_shape():
    with pytest.raises(mfid.RobotError, match="n = 6"):
        load_robot("ur5").mass_matrix(np.zeros(5))


def test_unreadable_urdf(tmp_path):
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'></robot>")
    with pytest.raises(mfid.RobotError, match="cannot read"):
        load_robot(str(bad))


def test_reload_name_distinguishes_catalog_and_urdf_paths():
    from mfid.robots.catalog import example_robot_data_dir

    assert load_robot("panda").reload_name == "panda"
    path = example_robot_data_dir() / "panda_description/urdf/panda.urdf"
    plain = load_robot(str(path))  # same file, fingers NOT locked: must not be recorded as "panda"
    assert plain.reload_name == str(path.resolve())
    assert load_robot(plain.reload_name).n == plain.n == 9


# ---------------------------------------------------------------- strict URDF reading (issue 11)

_MASS = '<mass value="1.0"/>'
_BAD_URDFS = [
    ("mass-text", lambda t: t.replace(_MASS, '<mass value="abc"/>', 1), r"link 'link1': <mass value='abc'> is not a number"),
    ("mass-negative", lambda t: t.replace(_MASS, '<mass value="-2"/>', 1), r"link 'link1': <mass value='-2'> is negative"),
    ("mass-zero-inertia", lambda t: t.replace(_MASS, '<mass value="0"/>', 1),
     r"link 'link1': zero mass with a non-zero inertia"),
    ("inertia-nan", lambda t: t.replace('ixy="0"', 'ixy="nan"', 1), r"link 'link1': <inertia ixy='nan'> is not finite"),
    ("inertia-not-psd", lambda t: t.replace('ixy="0"', 'ixy="5"', 1), r"link 'link1': <inertia> is not positive semi"),
    ("all-massless", lambda t: re.sub(r"<inertial>.*?</inertial>", "", t), r"every moving link has zero mass"),
    ("damping-negative", lambda t: t.replace('damping="3.0"', 'damping="-3"', 1),
     r"joint 'joint1': <dynamics damping='-3'> is negative"),
    ("origin-text", lambda t: t.replace('<origin xyz="0.0 0 0"', '<origin xyz="0 zero 0"', 1),
     r"joint 'joint1': <origin xyz='0 zero 0'>; expected three finite numbers"),
    ("doctype", lambda t: t.replace('<robot name="planar2">', '<!DOCTYPE r [<!ENTITY a "aaaa">]><robot name="&a;">'),
     r"declares a DOCTYPE or entities"),
    ("not-xml", lambda t: t[: len(t) // 2], r"not well-formed XML"),
]


@pytest.mark.parametrize("name, edit, match", _BAD_URDFS, ids=[c[0] for c in _BAD_URDFS])
def test_bad_urdf_is_refused_naming_the_link(tmp_path, capfd, name, edit, match):
    path = tmp_path / f"{name}.urdf"
    path.write_text(edit(planar2_urdf()))
    with pytest.raises(RobotError, match=match) as info:
        load_robot(str(path))
    assert str(path) in str(info.value) and "\n" not in str(info.value)
    assert capfd.readouterr() == ("", "")  # nothing printed by urdfdom or anyone


def test_urdfdom_alone_would_drop_a_text_mass(capfd):
    """Why the strict pass exists: urdfdom prints and silently makes the link massless."""
    text = planar2_urdf().replace(_MASS, '<mass value="abc"/>', 1)
    model = pin.buildModelFromXML(text)
    assert model.inertias[1].mass == 0.0
    assert "not a float" in capfd.readouterr().err


def test_urdfdom_messages_never_reach_stdout_or_stderr(tmp_path, capfd):
    path = tmp_path / "nolimit.urdf"
    path.write_text(planar2_urdf().replace("<limit lower", "<limiz lower", 1))  # revolute without limits
    with pytest.raises(RobotError, match=r"Pinocchio cannot read this URDF .*urdfdom said: .*does not specify limits"):
        load_robot(str(path))
    assert capfd.readouterr() == ("", "")


def test_every_catalog_urdf_passes_the_strict_check():
    check_urdf_text(planar2_urdf(), "planar2")
    for spec in CATALOG.values():
        if spec.urdf is not None:
            check_urdf(example_robot_data_dir() / spec.urdf)
