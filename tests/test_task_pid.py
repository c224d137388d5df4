"""Task-space PID (eqs. 5-7): gain scheduling, integral anti-windup, J^T F and J^+ F, the
saturations, torque noise, the null-space term, bad settings, and short closed loops."""

import numpy as np
import pytest

from mfid.simulation import run_scenario
from mfid.control import ControlError, TaskSpacePID, saturate
from mfid.control.scenarios import paper_b_reference
from mfid.plant import Measurement

FORMULA_TOL = 1e-12  # relative: controller output vs the written equations


def _meas(t=0.0, q=(0.1, -0.2), qd=(0.3, 0.1), x=(0.0, 0.0), tau=(0.0, 0.0)):
    return Measurement(t=t, q=np.array(q, float), qd=np.array(qd, float), tau=np.array(tau, float),
                       x=np.array(x, float))


def _constant(target, vel=None):
    target = np.asarray(target, float)
    vel = np.zeros_like(target) if vel is None else np.asarray(vel, float)
    return lambda t: (target, vel, np.zeros_like(target))


def test_gain_scheduling_and_transpose_mapping_follow_the_equations():
    J = np.array([[0.3, -0.5], [0.8, 0.2]])
    kp, kd, ki, alpha, eps = 70.0, 10.0, 5.0, 1.5, 0.01
    x_des, xd_des = np.array([0.05, -0.9]), np.array([0.1, 0.02])
    ctrl = TaskSpacePID(_constant(x_des, xd_des), kp, kd, ki, dt=1e-3, n=2, jacobian=lambda q: J, alpha=alpha,
                        eps=eps, alpha_d=0.5, eps_d=0.2, perturbation=None)
    m = _meas(x=(0.04, -0.88))
    tau = ctrl.command(m)
    e = x_des - m.x
    ed = xd_des - J @ m.qd
    F = (kp * (1 + alpha * np.tanh(np.abs(e) / eps)) * e + kd * (1 + 0.5 * np.tanh(np.abs(ed) / 0.2)) * ed
         + ki * e * 1e-3)
    assert np.allclose(ctrl.F, F, rtol=FORMULA_TOL)
    assert np.allclose(tau, J.T @ F, rtol=FORMULA_TOL)
    assert np.allclose(ctrl.e, e) and np.array_equal(ctrl.x_des, x_des)


def test_pinv_mapping_is_the_damped_pseudo_inverse():
    J = np.array([[0.3, -0.5, 0.1], [0.8, 0.2, -0.4]])
    ctrl = TaskSpacePID(_constant([0.1, 0.2]), 50.0, 0.0, dt=1e-3, n=3, m=2, jacobian=lambda q: J, mapping="pinv",
                        pinv_damping=1e-3, perturbation=None)
    tau = ctrl.command(_meas(q=(0, 0, 0), qd=(0, 0, 0), x=(0, 0)))
    Jp = J.T @ np.linalg.inv(J @ J.T + 1e-6 * np.eye(2))
    assert np.allclose(tau, Jp @ (50.0 * np.array([0.1, 0.2])), rtol=FORMULA_TOL)


def test_integral_clamps_and_freezes_while_saturated():
    ctrl = TaskSpacePID(_constant([1.0, 1.0]), 0.0, 0.0, 10.0, dt=0.1, n=2, space="joint", z_max=0.25,
                        torque_limit=None)
    for _ in range(10):
        ctrl.command(_meas(q=(0, 0), qd=(0, 0)))
    assert np.allclose(ctrl.z, 0.25)  # clamped at z_max
    sat = TaskSpacePID(_constant([1.0, 1.0]), 1000.0, 0.0, 10.0, dt=0.1, n=2, space="joint", torque_limit=18.0)
    sat.command(_meas(q=(0, 0), qd=(0, 0)))
    z1 = sat.z.copy()
    sat.command(_meas(q=(0, 0), qd=(0, 0)))
    assert np.array_equal(sat.z, z1)  # conditional integration: no windup while saturated


def test_saturations():
    L = np.array([18.0, 18.0])
    tau = np.array([5.0, 40.0])
    assert np.allclose(saturate(tau, L, "tanh"), 18 * np.tanh(tau / 18))
    assert np.allclose(saturate(tau, L, "clip"), [5.0, 18.0])
    soft = saturate(tau, L, "soft")
    assert soft[0] == 5.0 and 14.4 < soft[1] < 18.0  # identity below 80 % of the limit, bounded
    u = np.linspace(-100, 100, 2001)
    s = saturate(u, np.full_like(u, 18.0), "soft")
    assert np.all(np.abs(s) <= 18.0) and np.all(np.diff(s) >= 0)
    inner = np.abs(u) < 30
    assert np.all(np.diff(s[inner]) > 0) and np.all(np.abs(s[inner]) < 18.0)
    with pytest.raises(ControlError, match="unknown saturation"):
        saturate(tau, L, "nosuch")


def test_torque_noise_is_bounded_and_seeded():
    def run(seed):
        c = TaskSpacePID(_constant([0.0, 0.0]), 0.0, 0.0, dt=1e-3, n=2, space="joint", torque_noise=0.001, seed=seed)
        return np.array([c.command(_meas(q=(0, 0), qd=(0, 0))) for _ in range(200)])

    a, b = run(3), run(3)
    assert np.array_equal(a, b) and np.max(np.abs(a)) <= 0.001 and np.std(a) > 0.0004


def test_null_space_torque_does_not_act_on_the_task():
    rng = np.random.default_rng(0)
    J = rng.standard_normal((3, 7))
    ctrl = TaskSpacePID(_constant(np.zeros(3)), 0.0, 0.0, dt=1e-3, n=7, m=3, jacobian=lambda q: J, null_kp=10.0,
                        null_kd=1.0, q_null=np.ones(7), perturbation=None, pinv_damping=1e-9)
    tau = ctrl.command(Measurement(t=0.0, q=np.zeros(7), qd=rng.standard_normal(7), tau=np.zeros(7), x=np.zeros(3)))
    Jp = np.linalg.pinv(J)
    assert np.linalg.norm(Jp.T @ tau) < 1e-8 * np.linalg.norm(tau)  # N^T u has no task-space force


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(kp=-1.0), "kp must be finite and >= 0"),
        (dict(kp=[1.0, 2.0, 3.0]), r"kp must be a scalar or \(2,\)"),
        (dict(eps=0.0), "eps must be"),
        (dict(space="cartesian"), "space must be"),
        (dict(mapping="inverse"), "unknown mapping"),
        (dict(jacobian="magic"), "unknown jacobian"),
        (dict(jacobian="identity", n=3), "needs m == n"),
        (dict(torque_limit=0.0), "torque_limit must be > 0"),
        (dict(dt=0.0), "dt must be a positive number"),
    ],
)
def test_bad_settings_raise(kwargs, match):
    args = dict(kp=1.0, kd=1.0, dt=1e-3, n=2, m=2)
    args.update(kwargs)
    kp, kd = args.pop("kp"), args.pop("kd")
    with pytest.raises(ControlError, match=match):
        TaskSpacePID(paper_b_reference, kp, kd, **args)


@pytest.mark.parametrize("controller", ["pid", "pid-jac"])
def test_paper_b_pid_tracks_without_diverging(controller):
    s = run_scenario("paper-b", controller, duration=3.0).summary
    assert not s["diverged"]
    assert s["tracking_max_error"] < 0.15  # m: weak gains and no gravity model, but bounded
    assert s["saturated_fraction"] == 0.0
