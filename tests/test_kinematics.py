"""Kinematics of vpf_qp.robots: DH agreement for the Mico2, Jacobians against finite differences."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from vpf_qp.robots import available_robots, load_robot

ROBOTS = ["mico2", "jaco2", "panda", "ur5"]

# Kinova's classic DH model of the Mico2 (kinova-ros kinova_driver, kinova_arm_kinematics.cpp,
# whose j2n6 branch gives the formulas; the Mico2 lengths are Kinova's): DH_theta = sign*q + offset.
D1, D2, D3, D4, D5, D6, E2 = 0.2755, 0.29, 0.1233, 0.0741, 0.0741, 0.160, 0.0070
AA = np.radians(60.0) / 2
K = np.sin(AA) / np.sin(2 * AA)
DH_A = [0, D2, 0, 0, 0, 0]
# Kinova's e2 parameter carries a sign (-0.0098 for the Jaco2 j2n6): the Mico2's 7 mm offset
# enters the table as -e2.
DH_D = [D1, 0, -E2, -(D3 + K * D4), -(K * D4 + K * D5), -(K * D5 + D6)]
DH_ALPHA = [np.pi / 2, np.pi, np.pi / 2, 2 * AA, 2 * AA, np.pi]
DH_SIGN = [-1, 1, 1, 1, 1, 1]
DH_OFFSET = [0, -np.pi / 2, np.pi / 2, 0, -np.pi, np.pi / 2]


def dh_forward(q: np.ndarray) -> np.ndarray:
    """4x4 pose of DH frame 6 (the hand centre) in the base frame."""
    T = np.eye(4)
    for i in range(6):
        th = DH_SIGN[i] * q[i] + DH_OFFSET[i]
        ct, st = np.cos(th), np.sin(th)
        ca, sa = np.cos(DH_ALPHA[i]), np.sin(DH_ALPHA[i])
        T = T @ np.array(
            [[ct, -st * ca, st * sa, DH_A[i] * ct], [st, ct * ca, -ct * sa, DH_A[i] * st], [0, sa, ca, DH_D[i]], [0, 0, 0, 1]]
        )
    return T


def test_all_robots_are_tested():
    assert sorted(ROBOTS) == available_robots()


def test_mico2_urdf_matches_kinova_dh_table():
    robot = load_robot("mico2")
    rng = np.random.default_rng(1)
    for _ in range(200):
        q = robot.random_configuration(rng)
        T = dh_forward(q)
        pose = robot.ee_pose(q)
        assert np.linalg.norm(pose.translation - T[:3, 3]) < 1e-3
        # the URDF's end-effector frame is DH frame 6
        assert np.linalg.norm(pin.log3(pose.rotation.T @ T[:3, :3])) < 1e-9


def _fd_step(robot, q, i, h):
    e = np.zeros(robot.nv)
    e[i] = 1.0
    return robot.integrate(q, e, h)


@pytest.mark.parametrize("name", ROBOTS)
def test_ee_jacobian_matches_finite_differences(name):
    robot = load_robot(name)
    rng = np.random.default_rng(2)
    h = 1e-6
    for _ in range(5):
        q = robot.random_configuration(rng)
        J = robot.ee_jacobian(q)
        assert J.shape == (6, robot.nv)
        M0 = robot.ee_pose(q)
        for i in range(robot.nv):
            qp, qm = _fd_step(robot, q, i, h), _fd_step(robot, q, i, -h)
            Mp, Mm = robot.ee_pose(qp), robot.ee_pose(qm)
            lin = (Mp.translation - Mm.translation) / (2 * h)
            ang = (pin.log3(Mp.rotation @ M0.rotation.T) - pin.log3(Mm.rotation @ M0.rotation.T)) / (2 * h)
            np.testing.assert_allclose(J[:3, i], lin, atol=1e-6)
            np.testing.assert_allclose(J[3:, i], ang, atol=1e-6)


@pytest.mark.parametrize("name", ROBOTS)
def test_point_jacobians_match_finite_differences(name):
    robot = load_robot(name)
    rng = np.random.default_rng(3)
    h = 1e-6
    K_ = robot.num_capsules
    for _ in range(3):
        q = robot.random_configuration(rng)
        robot.update(q)
        A, B, _ = (x.copy() for x in robot.capsule_segments())
        lam = rng.uniform(0, 1, K_)[:, None]
        pts = A + lam * (B - A)  # rigid with each capsule's link
        idx = np.arange(K_)
        J = robot.point_jacobians(idx, pts)
        assert J.shape == (K_, 3, robot.nv)
        for i in range(robot.nv):
            moved = []
            for step in (h, -h):
                robot.update(_fd_step(robot, q, i, step))
                Ai, Bi, _ = robot.capsule_segments()
                moved.append(Ai + lam * (Bi - Ai))
            np.testing.assert_allclose(J[:, :, i], (moved[0] - moved[1]) / (2 * h), atol=1e-6)


@pytest.mark.parametrize("name", ROBOTS)
def test_point_jacobian_of_off_axis_point_on_last_link(name):
    robot = load_robot(name)
    rng = np.random.default_rng(4)
    last = int(np.flatnonzero(robot.capsule_link == robot.nv - 1)[0])
    offset = rng.normal(size=3) * 0.1
    q = robot.random_configuration(rng)
    robot.update(q)
    p = robot.ee_placement().act(offset)
    out = np.empty((1, 3, robot.nv))
    J = robot.point_jacobians([last], p[None], out=out)
    assert J is out
    h = 1e-6
    for i in range(robot.nv):
        pp = robot.ee_pose(_fd_step(robot, q, i, h)).act(offset)
        pm = robot.ee_pose(_fd_step(robot, q, i, -h)).act(offset)
        np.testing.assert_allclose(J[0, :, i], (pp - pm) / (2 * h), atol=1e-6)
    # the end-effector origin itself: the ee Jacobian's linear rows
    robot.update(q)
    Jee = robot.ee_jacobian_world()
    Jp = robot.point_jacobians([last], robot.ee_placement().translation[None])
    np.testing.assert_allclose(Jp[0], Jee[:3], atol=1e-12)


@pytest.mark.parametrize("name", ROBOTS)
def test_fast_accessors_agree_with_public_forms(name):
    robot = load_robot(name)
    q = robot.random_configuration(np.random.default_rng(5))
    robot.update(q, check=False)
    out = np.empty((6, robot.nv))
    assert robot.ee_jacobian_world(out=out) is out
    np.testing.assert_allclose(out, robot.ee_jacobian(q))
    assert robot.ee_placement().isApprox(robot.ee_pose(q))
    np.testing.assert_allclose(robot.ee_position(q), robot.ee_placement().translation)


def test_integrate_keeps_continuous_joints_unwrapped():
    robot = load_robot("mico2")
    assert robot.continuous.tolist() == [True, False, False, True, True, True]
    q = np.array([3.5, 2.0, 3.0, -4.0, 7.0, 0.0])
    dq = np.array([0.5, 0.1, -0.2, -0.8, 0.3, 12.0])
    q1 = robot.integrate(q, dq, 0.1)
    np.testing.assert_allclose(q1, q + 0.1 * dq, atol=1e-12)
    np.testing.assert_allclose(robot.integrate(q1, -dq, 0.1), q, atol=1e-12)
    # a continuous joint a full turn away is the same pose
    turned = q + 2 * np.pi * robot.continuous
    np.testing.assert_allclose(robot.ee_position(turned), robot.ee_position(q), atol=1e-12)


@pytest.mark.parametrize("name", ROBOTS)
def test_integrate_round_trip(name):
    robot = load_robot(name)
    rng = np.random.default_rng(6)
    q = robot.random_configuration(rng)
    dq = rng.uniform(-1, 1, robot.nv) * robot.dq_max
    back = robot.integrate(robot.integrate(q, dq, 0.01), dq, -0.01)
    np.testing.assert_allclose(back, q, atol=1e-12)


@pytest.mark.parametrize("name", ROBOTS)
def test_joint_origins_are_pinocchios_joint_placements(name):
    """The joint frames' origins the survivability proof's levers start from, on either path
    (the live placement view, or per-joint access when the view is unavailable)."""
    robot = load_robot(name)
    q = robot.random_configuration(np.random.default_rng(6))
    data = robot.model.createData()
    q_pin = np.empty(robot.nq)
    robot.update(q)
    pin.forwardKinematics(robot.model, data, robot._to_pin(q, q_pin))
    expected = np.array([data.oMi[j].translation for j in range(1, robot.model.njoints)])
    np.testing.assert_allclose(robot.joint_origins(), expected, atol=1e-12)
    view, robot._view = robot._view, None
    try:
        np.testing.assert_allclose(robot.joint_origins(), expected, atol=1e-12)
    finally:
        robot._view = view
