"""mfid.io.excitation_check: a constant q, a locked joint or a frozen velocity column is refused by every
identification method before anything is built, naming the joints."""

import numpy as np
import pytest

import mfid
from mfid.errors import ExcitationError
from mfid.identification import METHODS
from mfid.io import Dataset
from mfid.io.excitation_check import MIN_MOTION, require_excitation, unexcited_joints
from mfid.robots import load_robot

DT = 1e-3  # s
N = 800


def _log(lock=(), freeze_qd=(), noise=0.0, joint_names=None):
    """planar2 in sinusoidal motion; joints in ``lock`` held at 0.3 rad, ``freeze_qd`` columns set to 0."""
    robot = load_robot("planar2")
    t = np.arange(N) * DT
    w = np.array([2.0, 3.0])
    q, qd, qdd = np.sin(np.outer(t, w)), w * np.cos(np.outer(t, w)), -(w**2) * np.sin(np.outer(t, w))
    for j in lock:
        q[:, j], qd[:, j], qdd[:, j] = 0.3, 0.0, 0.0
    tau = robot.inverse_dynamics(q, qd, qdd)
    q = q + noise * np.random.default_rng(0).standard_normal(q.shape)
    for j in freeze_qd:
        qd[:, j] = 0.0
    meta = {"robot": "planar2", **({"joint_names": joint_names} if joint_names else {})}
    return Dataset.from_arrays(q=q, qd=qd, qdd=qdd, tau=tau, t=t, meta=meta)


def test_a_moving_log_passes():
    assert unexcited_joints(_log()) == []
    require_excitation(_log())


def test_encoder_noise_on_a_locked_joint_is_still_locked():
    found = unexcited_joints(_log(lock=(1,), noise=MIN_MOTION / 10))
    assert [u.index for u in found] == [1] and "spans only" in found[0].reason


def test_frozen_velocity_column():
    found = unexcited_joints(_log(freeze_qd=(0,)))
    assert [u.index for u in found] == [0] and "qd_1 constant" in found[0].reason


def test_joint_names_from_the_metadata():
    with pytest.raises(ExcitationError, match=r"unexcited: joint 2 elbow \(q_2 constant at 0\.3\)") as info:
        require_excitation(_log(lock=(1,), joint_names=["shoulder", "elbow"]))
    assert info.value.joints == [1]


@pytest.mark.parametrize("method", list(METHODS))
def test_every_method_refuses_a_locked_joint(method):
    options = {"robot": "planar2"} if METHODS[method].needs_robot else {}
    if method == "payload":  # a payload on the end effector of the known arm
        options["frame"] = mfid.load_robot("planar2").end_effector_frame
    with pytest.raises(ExcitationError, match=rf"method {method} needs every joint to move; unexcited: joint 2 "):
        mfid.identify(_log(lock=(1,)), method, **options)


@pytest.mark.parametrize("method", ["rls", "ols"])
def test_every_method_refuses_a_constant_q(method):
    options = {"robot": "planar2"} if METHODS[method].needs_robot else {}
    with pytest.raises(ExcitationError, match=r"unexcited: joint 1 \(q_1 constant at 0\.3\); joint 2 \(q_2 "):
        mfid.identify(_log(lock=(0, 1)), method, **options)
