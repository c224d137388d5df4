"""Models for the export tests, built directly (no fit): known parameters, so every export is checked
against the Python model that holds them."""

import numpy as np

import mfid
from mfid.models import DynamicsInformedModel, PhysicalModel
from mfid.models.physical import FRICTION_BLOCKS
from mfid.regressors import DynamicsInformedRegressor
from mfid.regressors.free_coriolis import FreeCoriolisRegressor
from mfid.regressors.physical import INERTIAL_NAMES


def physical_model(name, seed=0, robot=None):
    """A physically consistent model of `name`: each link's URDF inertial parameters scaled by its own factor
    in [0.8, 1.2] (a positive scale keeps the pseudo-inertia positive semidefinite, and the exports must
    use the model's parameters, not the URDF's), random friction, offsets and armature."""
    robot = robot or mfid.load_robot(name)
    rng = np.random.default_rng(seed)
    n = robot.n
    names = [f"link{i + 1}.{k}" for i in range(n) for k in INERTIAL_NAMES]
    names += [f"{b}[{j + 1}]" for b in FRICTION_BLOCKS for j in range(n)]
    inertial = robot.inertial_parameters() * np.repeat(rng.uniform(0.8, 1.2, n), 10)
    friction = np.concatenate([rng.uniform(0.1, 1, n), rng.uniform(0.1, 1, n), rng.uniform(-1, 1, n),
                               rng.uniform(0.01, 0.1, n)])
    return PhysicalModel(robot, np.concatenate([inertial, friction]), names, consistent=True)


def dynamics_informed_model(basis, n=3, seed=0, free_c=False, drop_collinear=True):
    """A kinematics-free model with random parameters in every block (Coulomb and offset requested; the
    offset, and K for bases holding every q_j, are dropped unless drop_collinear=False)."""
    cls = FreeCoriolisRegressor if free_c else DynamicsInformedRegressor
    reg = cls(n, basis, coulomb=True, offset=True, drop_collinear=drop_collinear)
    return DynamicsInformedModel(reg, np.random.default_rng(seed).standard_normal(reg.p))


def rel(a, b):
    """Relative 2-norm difference over a whole batch."""
    return float(np.linalg.norm(np.asarray(a) - np.asarray(b)) / np.linalg.norm(b))


def _link(name, mass, com, ixx, iyy, izz, ixy=0.0):
    return (f'<link name="{name}"><inertial><origin xyz="{com}" rpy="0.1 -0.2 0.3"/><mass value="{mass}"/>'
            f'<inertia ixx="{ixx}" ixy="{ixy}" ixz="0.001" iyy="{iyy}" iyz="-0.002" izz="{izz}"/></inertial></link>')


def prismatic_urdf(folder):
    """A 3-joint arm with an unaligned prismatic joint between two revolute ones, rotated joint origins and
    inertials off their principal axes (exercises every branch of the exporters' kinematics)."""
    text = "\n".join([
        '<?xml version="1.0"?>', '<robot name="slider">', '<link name="base"/>',
        _link("l1", 2.0, "0.05 0.02 0.1", 0.03, 0.04, 0.02, 0.003),
        _link("l2", 1.5, "0.1 -0.03 0.0", 0.02, 0.025, 0.03),
        _link("l3", 0.8, "0.0 0.04 0.12", 0.01, 0.012, 0.008, -0.001),
        '<joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>'
        '<origin xyz="0 0 0.3" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="50" velocity="3"/>'
        '</joint>',
        '<joint name="j2" type="prismatic"><parent link="l1"/><child link="l2"/>'
        '<origin xyz="0.1 0.05 0.2" rpy="0.3 0.2 -0.4"/><axis xyz="0.6 0 0.8"/>'
        '<limit lower="-0.5" upper="0.5" effort="100" velocity="1"/></joint>',
        '<joint name="j3" type="revolute"><parent link="l2"/><child link="l3"/>'
        '<origin xyz="0.2 0 0.05" rpy="-0.5 0.1 0.2"/><axis xyz="1 0 0"/>'
        '<limit lower="-2" upper="2" effort="20" velocity="4"/></joint>',
        "</robot>"])
    path = folder / "slider.urdf"
    path.write_text(text)
    return mfid.load_robot(str(path), end_effector="l3")


def identify(*args, **kwargs):
    """``mfid.identify``.  While a submodule ``mfid.identify`` exists, importing it anywhere first replaces
    the package's lazy attribute by the module (seen in the full suite); take the function either way."""
    fn = mfid.identify
    return (fn if callable(fn) else fn.identify)(*args, **kwargs)
