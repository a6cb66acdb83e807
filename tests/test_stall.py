"""The stall of the Cartesian attraction and the joint-goal recovery (vpf_qp.stall)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from vpf_qp import Sphere
from vpf_qp.config import PlannerConfig
from vpf_qp.errors import ConfigError
from vpf_qp.planner import Planner
from vpf_qp.robots import load_robot
from vpf_qp.stall import StallMonitor, joint_goal_reference

DT = 0.01
MICO2 = load_robot("mico2")


def _monitor(stall_time: float = 1.0) -> StallMonitor:
    return StallMonitor(stall_time, 0.2, tolerance=5e-3, rot_tolerance=0.02)


def _feed(monitor, steps, distance, angle, speed=0.05, angular_speed=0.1, gained=(0.0, 0.0)):
    """Observe ``steps`` steps from ``distance``/``angle``, closing ``gained`` (m, rad) per step."""
    for _ in range(steps):
        monitor.observe(distance, angle, speed, angular_speed, DT)
        distance, angle = distance - gained[0], angle - gained[1]
    return distance, angle


def test_progress_at_the_asked_speed_is_no_stall():
    monitor = _monitor()
    _feed(monitor, 500, 0.5, 1.0, gained=(0.05 * DT, 0.1 * DT))
    assert not monitor.stalled()


def test_no_progress_is_a_stall_once_the_window_spans_stall_time():
    monitor = _monitor(stall_time=1.0)
    _feed(monitor, 100, 0.03, 0.3)  # 0.99 s of observations
    assert not monitor.stalled()
    _feed(monitor, 1, 0.03, 0.3)
    assert monitor.stalled()
    monitor.reset()
    assert not monitor.stalled()


@pytest.mark.parametrize("share, stalled", [(0.1, True), (0.3, False)])
def test_the_ratio_of_progress_to_ask_decides(share, stalled):
    monitor = _monitor()
    _feed(monitor, 300, 0.3, 0.01, gained=(share * 0.05 * DT, 0.0))
    assert monitor.stalled() is stalled


def test_either_part_progressing_is_no_stall_but_a_part_within_tolerance_needs_none():
    monitor = _monitor()
    _feed(monitor, 200, 0.03, 0.5, gained=(0.0, 0.1 * DT))  # turning, not moving
    assert not monitor.stalled()
    monitor.reset()
    _feed(monitor, 200, 0.004, 0.5)  # position done (within 5 mm), orientation stuck
    assert monitor.stalled()


def test_an_attraction_that_asked_almost_nothing_is_not_judged():
    """SSM slowing the task to a crawl holds the arm still, and that is no kinematic stall."""
    monitor = _monitor()
    _feed(monitor, 300, 0.2, 0.5, speed=1e-3, angular_speed=1e-3)  # 0.3 mm and 0.3 mrad asked a second
    assert not monitor.stalled()


def test_the_window_slides():
    """Stuck for a while, then progressing: the old standstill drops out of the window."""
    monitor = _monitor(stall_time=1.0)
    d, a = _feed(monitor, 80, 0.3, 0.01)
    _feed(monitor, 120, d, a, gained=(0.05 * DT, 0.0))
    assert not monitor.stalled()


def test_joint_goal_reference_keeps_the_direction_and_the_speed_cap():
    error = np.array([3.0, -1.0, 0.0, 0.5])
    reference = joint_goal_reference(error, 2.0, 0.5)
    assert np.max(np.abs(reference)) == pytest.approx(0.5)
    np.testing.assert_allclose(reference / np.linalg.norm(reference), error / np.linalg.norm(error))
    small = np.array([0.01, -0.02, 0.0, 0.0])
    np.testing.assert_allclose(joint_goal_reference(small, 2.0, 0.5), 2.0 * small)


@pytest.mark.parametrize("value", [0.0, -1.0, float("nan"), "1", None])
def test_stall_time_is_validated(value):
    with pytest.raises(ConfigError, match="stall_time"):
        PlannerConfig(stall_time=value)


def _stalled_mico2():
    """A configuration the safety suite's mico2 seed 21 ended in (joint 3 at its lower limit,
    28 mm from the goal pose, in another branch than the joint goal) and that joint goal."""
    q = np.array([4.801, 3.355, MICO2.q_lower[2], 2.896, 4.371, -0.407])
    goal = np.array([4.451, 3.439, 0.937, 4.434, 1.88, 1.227])
    return q, goal


def _run(planner, q, goal, obstacles=(), seconds=12.0):
    """Steps until arrival at rest; returns (arrived, modes, commands)."""
    modes, commands = [], []
    for _ in range(int(seconds / DT)):
        step = planner.step(q, goal, obstacles, DT)
        modes.append(step.info.mode)
        commands.append(step.dq.copy())
        if step.info.mode == "arrived" and np.max(np.abs(step.dq)) < 1e-3:
            return True, modes, np.array(commands)
        q = MICO2.integrate(q, step.dq, DT)
    return False, modes, np.array(commands)


def test_a_stalled_arm_reaches_its_joint_goal_in_joint_space_within_its_limits():
    q, goal = _stalled_mico2()
    without, modes_without, _ = _run(Planner(MICO2, PlannerConfig(stall_time=float("inf"))), q, goal)
    assert not without and set(modes_without) == {"attract"}  # the stall is real
    planner = Planner(MICO2)
    arrived, modes, commands = _run(planner, q, goal)
    assert arrived
    first = modes.index("joint_goal")
    # Judged after stall_time of no progress, then joint space up to arrival.
    assert first == pytest.approx(planner.config.stall_time / DT, abs=2)
    assert set(modes[first:]) <= {"joint_goal", "arrived"}
    assert np.all(np.abs(commands) <= MICO2.dq_max + 1e-9)
    steps = np.diff(np.vstack((np.zeros(MICO2.nv), commands)), axis=0)
    assert np.all(np.abs(steps) <= planner.ddq_max * DT + 1e-9)
    assert np.max(np.abs(commands[first:])) <= planner.config.joint_goal_speed + 1e-9


def test_no_recovery_without_a_joint_goal_or_with_the_papers_resolver():
    q, goal = _stalled_mico2()
    pose = MICO2.ee_pose(goal)
    _, modes, _ = _run(Planner(MICO2), q, pin.SE3(pose), seconds=4.0)
    assert "joint_goal" not in modes
    _, modes, _ = _run(Planner(MICO2, solver="pinv"), q, goal, seconds=4.0)
    assert "joint_goal" not in modes


def test_no_recovery_while_an_obstacle_shapes_the_answer():
    """An arm held off by an obstacle is not stalled by its kinematics: leaving it to the joint
    goal's path would be no better informed than the fields."""
    q, goal = _stalled_mico2()
    MICO2.update(q)
    A, B, _ = MICO2.capsule_segments()
    near = Sphere(0.5 * (A[-1] + B[-1]) + np.array([0.0, 0.0, 0.17]), 0.05)
    planner = Planner(MICO2)
    _, modes, _ = _run(planner, q, goal, [near], seconds=4.0)
    assert "joint_goal" not in modes


def test_a_new_goal_ends_the_recovery():
    q, goal = _stalled_mico2()
    planner = Planner(MICO2)
    _, modes, _ = _run(planner, q, goal, seconds=2.0)
    assert modes[-1] == "joint_goal"
    other = MICO2.q_home.copy()
    assert planner.step(q, other, (), DT).info.mode == "attract"
