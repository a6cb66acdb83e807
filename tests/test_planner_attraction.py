"""The planner's slow-fast-slow attraction when the arm is pushed back beyond its start."""

from __future__ import annotations

import numpy as np
import pytest

from vpf_qp import fields
from vpf_qp.config import PlannerConfig
from vpf_qp.planner import Planner
from vpf_qp.robots import load_robot

ROBOT = load_robot("mico2")


def _pushed_back_geometry():
    """Joint configurations q0 (the start), q1 (pushed back) and q2 (on the way in again), and
    a goal position 0.45 m beyond q0's end effector, on the line from q1's through q0's, so
    that q1 is farther from the goal than the start by the whole push."""
    q0 = ROBOT.q_home.copy()
    q1 = q0 + np.array([0.15, -0.12, 0.1, 0.0, 0.0, 0.0])
    q2 = q1 + 0.3 * (q0 - q1)
    p0, p1 = ROBOT.ee_position(q0), ROBOT.ee_position(q1)
    u = (p0 - p1) / np.linalg.norm(p0 - p1)
    goal = p0 + 0.45 * u
    return q0, q1, q2, goal


@pytest.mark.parametrize("solver", ["pinv", "daqp"])
def test_attraction_reaccelerates_after_a_push_back_beyond_the_start(solver):
    """Eq. 2 anchored on the start distance d0 gives only the floor speed beyond it, so an arm
    pushed back (by the repulsion) crawls home at 2.6 mm/s. The planner re-anchors d0 where
    the arm was pushed to: the command does not jump there (still the floor) and grows along
    the acceleration sine of the plan's own zone as soon as the arm moves in again."""
    config = PlannerConfig()
    planner = Planner(ROBOT, config, solver=solver, field="improved")
    q0, q1, q2, goal = _pushed_back_geometry()
    d = [float(np.linalg.norm(goal - ROBOT.ee_position(q))) for q in (q0, q1, q2)]
    assert d[1] > d[2] + 0.01 > d[0] + 0.02, d  # the geometry the test needs
    floor = config.start_speed_floor * config.v_top

    first = planner.step(q0, goal, (), 0.01)
    assert np.linalg.norm(first.info.v_att) == pytest.approx(floor, rel=1e-9)
    pushed = planner.step(q1, goal, (), 0.01)
    assert np.linalg.norm(pushed.info.v_att) == pytest.approx(floor, rel=1e-9)  # no jump at the push
    back = planner.step(q2, goal, (), 0.01)
    speed = float(np.linalg.norm(back.info.v_att))
    # Without re-anchoring the speed would be the floor (d[2] > d0 = d[0]); with Eq. 2's zone of
    # the new start it would be lower than on the plan's zone.
    assert speed == pytest.approx(fields.attraction_speed(d[2], d[1], config, fields.position_zone(d[0], config)), rel=1e-9)
    assert speed > fields.attraction_speed(d[2], d[1], config) * 1.05
    assert speed > 3.0 * floor


def test_a_new_goal_still_starts_from_the_floor():
    """Re-anchoring only ever moves the start outwards within one plan: a new goal resets it."""
    config = PlannerConfig()
    planner = Planner(ROBOT, config, solver="pinv")
    q0, q1, q2, goal = _pushed_back_geometry()
    planner.step(q1, goal, (), 0.01)
    planner.step(q2, goal, (), 0.01)
    other = planner.step(q2, goal + np.array([0.0, 0.0, 0.05]), (), 0.01)
    assert np.linalg.norm(other.info.v_att) == pytest.approx(config.start_speed_floor * config.v_top, rel=1e-9)
