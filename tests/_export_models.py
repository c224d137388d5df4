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
