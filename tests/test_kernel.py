"""The compiled rigid-body kernel and the plant's compiled engine, against Pinocchio."""

import numpy as np
import pytest

from mfid.errors import MfidError
from mfid.plant import Noise, Plant
from mfid.robots import CATALOG, load_robot
from mfid.robots.kernel import CompiledDynamics, KernelUnsupported

KERNEL_TOL = 1e-10  # relative to 1 + max |reference|: forward dynamics and end-effector position
ENGINE_TOL = 1e-11  # relative: 500 plant steps, compiled engine vs Pinocchio engine
SPLIT_ENGINE_TOL = 1e-5  # relative, 300 steps of the split friction step (Newton stops at stationarity 1e-12)
STATIONARY_TOL = 1e-10  # |grad Phi| / (1 + |M qd|) at the compiled implicit friction step's solution
CLOSED_LOOP_TOL = 1e-6  # relative: 300 MF-CTC steps amplify the engines' 1e-16 differences (RLS, high gains)

PRISMATIC_URDF = """<?xml version="1.0"?>
<robot name="slider_arm">
  <link name="base"/>
  <link name="carriage">
    <inertial><origin xyz="0.01 0.02 0.0"/><mass value="2.0"/>
      <inertia ixx="0.02" ixy="0.001" ixz="0.0" iyy="0.03" iyz="0.002" izz="0.04"/></inertial>
  </link>
  <link name="arm">
    <inertial><origin xyz="0.2 0.0 0.01"/><mass value="1.0"/>
      <inertia ixx="0.01" ixy="0.0" ixz="0.001" iyy="0.02" iyz="0.0" izz="0.015"/></inertial>
  </link>
  <link name="tool"/>
  <joint name="slide" type="prismatic">
    <parent link="base"/><child link="carriage"/><origin xyz="0 0 0.1" rpy="0.1 0.2 0"/>
    <axis xyz="1 0 0"/><limit lower="-1" upper="1" effort="100" velocity="1"/>
  </joint>
  <joint name="swing" type="revolute">
    <parent link="carriage"/><child link="arm"/><origin xyz="0.05 0 0.02" rpy="0 0.3 0.1"/>
    <axis xyz="0.3 0.5 0.8"/><limit lower="-3" upper="3" effort="50" velocity="3"/>
  </joint>
  <joint name="tool_joint" type="fixed">
    <parent link="arm"/><child link="tool"/><origin xyz="0.4 0 0"/>
  </joint>
</robot>
"""


def _check_against_pinocchio(robot, seed=0):
    k = CompiledDynamics(robot)
    rng = np.random.default_rng(seed)
    for _ in range(5):
        q = rng.uniform(-np.pi, np.pi, robot.n)
        qd = rng.uniform(-3, 3, robot.n)
        tau = rng.uniform(-5, 5, robot.n)
        ref = robot.forward_dynamics(q, qd, tau + robot.friction_torque(qd))  # rigid body only
        assert np.max(np.abs(k.aba(q, qd, tau) - ref)) / (1 + np.max(np.abs(ref))) < KERNEL_TOL
        x = robot.end_effector(q)
        assert np.max(np.abs(k.end_effector(q) - x)) / (1 + np.max(np.abs(x))) < KERNEL_TOL


@pytest.mark.parametrize("name", sorted(CATALOG))
def test_kernel_matches_pinocchio_on_every_catalog_arm(name):
    _check_against_pinocchio(load_robot(name))


def test_kernel_matches_pinocchio_with_payload_prismatic_and_unaligned_axes(tmp_path):
    _check_against_pinocchio(load_robot("ur5").with_payload(2.0))
    path = tmp_path / "slider_arm.urdf"
    path.write_text(PRISMATIC_URDF)
    robot = load_robot(str(path))
    assert [j.shortname() for j in robot.model.joints[1:]] == ["JointModelPX", "JointModelRevoluteUnaligned"]
    _check_against_pinocchio(robot)


def test_kernel_refuses_unsupported_joints():
    import pinocchio as pin

    class Fake:  # a free-flyer model: the kernel handles one-DoF joints only
        name = "floating"
        model = pin.Model()
        n = 6

    Fake.model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "root")
    with pytest.raises(KernelUnsupported, match="one degree of freedom"):
        CompiledDynamics(Fake)


def _run(robot, engine, steps=500, **kw):
    plant = Plant(robot, engine=engine, seed=3, **kw)
    assert plant.engine == engine
    rng = np.random.default_rng(0)
    g = robot.gravity(np.zeros(robot.n))
    rows = []
    for _ in range(steps):
        m = plant.step(g + rng.uniform(-3, 3, robot.n))
        gt = plant.ground_truth
        rows.append(np.concatenate([m.q, m.qd, m.x, m.tau, gt.q, gt.qd, gt.qdd, gt.tau_applied, gt.tau_dist]))
    return np.array(rows), plant


@pytest.mark.parametrize("name, options", [
    ("planar2", dict(tau_dist=lambda t: np.array([0.5 * np.sin(2 * t), 0.3 * np.cos(3 * t)]))),
    ("planar2", dict(substeps=3, stiffness=[1.0, 2.0], q_rest=[0.1, -0.2], payload=(0.2, 0.5), torque_limit=2.0)),
    ("ur5", dict(noise=Noise(q=1e-3, qd=1e-2, tau=0.1, x=1e-3))),
    ("kinova", {}),
])
def test_compiled_engine_equals_pinocchio_engine(name, options):
    robot = load_robot(name)
    a, pa = _run(robot, "pinocchio", **options)
    b, pb = _run(robot, "compiled", **options)
    assert np.max(np.abs(a - b)) / np.max(np.abs(a)) < ENGINE_TOL
    assert pa.t == pb.t
    assert pb.ground_truth.payload_added == pa.ground_truth.payload_added


def test_engine_selection_and_errors():
    z1 = load_robot("z1")  # stiff wrist friction: the split step runs compiled too
    assert Plant(z1).engine == "compiled" and Plant(z1).split_friction
    with pytest.raises(MfidError, match="unknown plant engine"):
        Plant(load_robot("planar2"), engine="fast")
    assert Plant(load_robot("planar2")).engine == "compiled"


@pytest.mark.parametrize("name", ["z1", "xarm7"])
def test_compiled_split_friction_step_equals_pinocchio_engine(name):
    """Stiff URDF friction (Strang splitting with the implicit friction step): both engines' Newton solves
    stop at stationarity to ~1e-12, which on the light wrists (small Hessian eigenvalues) leaves ~1e-8
    differences in velocity per step; over 300 steps they stay within SPLIT_ENGINE_TOL."""
    robot = load_robot(name)
    a, _ = _run(robot, "pinocchio", steps=300)
    b, _ = _run(robot, "compiled", steps=300)
    assert np.max(np.abs(a - b)) / np.max(np.abs(a)) < SPLIT_ENGINE_TOL


def test_compiled_friction_flow_is_stationary():
    from mfid.plant.compiled import friction_flow

    z1 = load_robot("z1")
    plant = Plant(z1)
    rng = np.random.default_rng(1)
    h = 5e-4
    for _ in range(50):
        q, qd = rng.uniform(-1, 1, z1.n), rng.uniform(-0.05, 0.05, z1.n)
        v = np.empty(z1.n)
        assert friction_flow(q, qd, h, plant._friction2, plant._width, plant._kernel.args, v)
        M = z1.mass_matrix(q)
        grad = M @ (v - qd) + h * (z1.damping * v + z1.coulomb * np.tanh(v / z1.coulomb_width))
        assert np.max(np.abs(grad)) < STATIONARY_TOL * (1 + np.max(np.abs(M @ qd)))


def test_kernel_mass_matrix_matches_pinocchio():
    rng = np.random.default_rng(2)
    for name in ("ur5", "kinova", "finger_edu"):
        robot = load_robot(name)
        k = CompiledDynamics(robot)
        for _ in range(3):
            q = rng.uniform(-np.pi, np.pi, robot.n)
            M = robot.mass_matrix(q)
            assert np.max(np.abs(k.mass_matrix(q) - M)) < KERNEL_TOL * np.max(np.abs(M))


def test_compiled_engine_rejects_bad_torque_and_disturbance_without_stepping():
    robot = load_robot("planar2")
    plant = Plant(robot)
    plant.step(np.zeros(2))
    q, t = plant.ground_truth.q.copy(), plant.t
    for bad in (np.array([np.nan, 0.0]), np.zeros(3)):
        with pytest.raises(MfidError, match="finite array of shape"):
            plant.step(bad)
    assert plant.t == t and np.array_equal(plant.ground_truth.q, q)
    nan_dist = Plant(robot, tau_dist=lambda t: np.array([np.nan, 0.0]))
    with pytest.raises(MfidError, match="tau_dist"):
        nan_dist.step(np.zeros(2))
    assert nan_dist.t == 0.0


def test_closed_loop_logs_equal_for_both_engines_and_benchmark_reports_engine():
    from mfid.simulation import benchmark_closed_loop, run_scenario

    a = run_scenario("paper-b", "mfctc", duration=0.3, engine="pinocchio")
    b = run_scenario("paper-b", "mfctc", duration=0.3, engine="compiled")
    assert (a.summary["plant_engine"], b.summary["plant_engine"]) == ("pinocchio", "compiled")
    for key in ("q", "qd", "tau", "true_qdd", "error"):
        assert np.max(np.abs(a.log[key] - b.log[key])) <= CLOSED_LOOP_TOL * (1 + np.max(np.abs(a.log[key])))
    rows = benchmark_closed_loop((("paper-c", "pid", "pinocchio"), ("paper-c", "pid")), duration=0.1, repeats=1)
    assert [r["engine"] for r in rows] == ["pinocchio", "compiled"]
    assert all(r["total_ms_per_step"] > 0 and r["real_time_factor"] > 0 for r in rows)


def test_every_numba_module_uses_the_source_keyed_cache():
    """A module that compiles kernels must take njit from mfid._jit (cache keyed by all kernel sources)
    and be listed in KERNEL_MODULES, or an edit to it would leave its callers' caches stale."""
    from pathlib import Path

    import mfid
    from mfid import _jit

    root = Path(mfid.__file__).parent
    users = set()
    for path in root.rglob("*.py"):
        text = path.read_text()
        rel = path.relative_to(root).as_posix()
        if rel == "_jit.py":
            continue
        assert "from numba import" not in text and "import numba" not in text, f"{rel}: use mfid._jit.njit"
        if "from mfid._jit import njit" in text:
            users.add(rel)
    assert users == set(_jit.KERNEL_MODULES)
    assert Path(_jit.numba.config.CACHE_DIR) == _jit.cache_dir()
