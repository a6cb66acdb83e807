"""Per-row weights of the distance slack (PlannerConfig.slack_distance_power): when the rows must
be relaxed, the nearest pairs give way last."""

from __future__ import annotations

import numpy as np
import pytest
import qpsolvers
from hypothesis import given, settings
from hypothesis import strategies as st

import vpf_qp
from vpf_qp.errors import ConfigError
from vpf_qp.qp import SLACK_DISTANCE_FLOOR, distance_slack_weights, solve_checked, with_distance_slack
from vpf_qp.robots import load_robot
from vpf_qp import solvers

DT = 0.01


def test_the_weights_grow_as_the_pair_closes_and_stop_at_the_floor():
    distance = np.array([0.2, 0.05, 0.01, SLACK_DISTANCE_FLOOR, 0.0, -0.02])
    weights = distance_slack_weights(1e4, distance, 0.05, 2.0)
    assert weights[1] == pytest.approx(1e4)  # the given weight is that of a pair at d_safe
    assert weights[0] == pytest.approx(1e4 / 16)
    assert np.all(np.diff(weights[:4]) > 0)
    assert np.all(weights[3:] == weights[3])  # contact and penetration: the floor's weight
    assert distance_slack_weights(1e4, distance, 0.05, 0.0) == 1e4  # off: one weight for every row
    # Without a safety distance the weights are relative to the floor: none above slack_weight.
    assert np.array_equal(distance_slack_weights(1e4, distance, 0.0, 2.0), 1e4 * (0.005 / np.maximum(distance, 0.005)) ** 2)


@st.composite
def conflicting_rows(draw):
    """Two rows on a 2-joint velocity that no dq satisfies together: ``s_1 n^T dq <= -a`` and
    ``s_2 n^T dq >= b`` (a, b > 0), with rows of different scales ``s_i``, in a box wide enough
    never to bind."""
    angle = draw(st.floats(0.0, 2 * np.pi))
    normal = np.array([np.cos(angle), np.sin(angle)])
    scale = np.array(draw(st.lists(st.floats(0.5, 2.0), min_size=2, max_size=2)))
    G = np.array([scale[0] * normal, -scale[1] * normal])
    h = -np.array(draw(st.lists(st.floats(0.05, 0.5), min_size=2, max_size=2)))
    return qpsolvers.Problem(np.eye(2), np.zeros(2), G, h, lb=-np.full(2, 10.0), ub=np.full(2, 10.0))


@settings(max_examples=60, deadline=None)
@given(conflicting_rows(), st.floats(2.0, 100.0))
def test_a_heavier_row_gives_way_less(problem, factor):
    """Relaxed, the violation of a row does not grow when its own weight grows, and the other's
    does not shrink (the answer can stay at a corner where one row is met)."""
    backend = solvers.get(solvers.default())

    def violations(weights):
        resolution = solve_checked(backend, problem, lambda: weights, lambda: pytest.fail("braked"))
        assert resolution.fallback == "distance_slack"
        return np.maximum(problem.G @ resolution.dq - problem.h, 0.0)

    equal = violations(np.array([1e4, 1e4]))
    heavier = violations(np.array([1e4 * factor, 1e4]))
    assert heavier[0] <= equal[0] + 1e-6
    assert heavier[1] >= equal[1] - 1e-6


def test_two_equal_rows_split_the_violation_until_one_weighs_more():
    """``dq_0 <= -0.1`` against ``dq_0 >= 0.1``: equal weights share the 0.2 m/s; ten times the
    weight on the first leaves it nearly met."""
    problem = qpsolvers.Problem(np.eye(2), np.zeros(2), np.array([[1.0, 0.0], [-1.0, 0.0]]), np.array([-0.1, -0.1]),
                                lb=-np.ones(2), ub=np.ones(2))
    backend = solvers.get(solvers.default())
    equal = solve_checked(backend, problem, lambda: 1e4, lambda: pytest.fail("braked")).dq
    weighted = solve_checked(backend, problem, lambda: np.array([1e5, 1e4]), lambda: pytest.fail("braked")).dq
    assert equal[0] == pytest.approx(0.0, abs=1e-6)
    assert problem.G[0] @ weighted - problem.h[0] < 0.02  # the first row, nearly met
    assert problem.G[1] @ weighted - problem.h[1] > 0.18


def test_one_weight_or_one_per_row_builds_the_same_problem():
    problem = qpsolvers.Problem(np.eye(2), np.zeros(2), np.eye(2), -np.ones(2), lb=-np.ones(2), ub=np.ones(2))
    scalar, rows = with_distance_slack(problem, 3.0), with_distance_slack(problem, np.array([3.0, 3.0]))
    assert np.array_equal(scalar.P, rows.P) and np.array_equal(scalar.q, rows.q)
    assert np.array_equal(with_distance_slack(problem, np.array([3.0, 5.0])).q[2:], [3.0, 5.0])


@pytest.mark.parametrize("changes", [{"slack_distance_power": -1.0}, {"slack_distance_power": np.nan}])
def test_a_power_that_cannot_weigh_the_rows_is_a_config_error(changes):
    with pytest.raises(ConfigError, match="slack_distance_power"):
        vpf_qp.PlannerConfig(**changes)


def test_a_planner_without_a_safety_distance_keeps_the_default_power():
    assert vpf_qp.PlannerConfig(d_safe=0.0).slack_distance_power == 2.0


class _Recording:
    """The planner's QP backend, keeping the slack weights of every relaxed problem it solves."""

    def __init__(self, backend, nv: int) -> None:
        self.backend, self.nv, self.slack_weights = backend, nv, []

    def __getattr__(self, name):
        return getattr(self.backend, name)

    def solve(self, problem, initvals=None, **kwargs):
        if problem.q.size > self.nv:  # the relaxed problem: one slack per distance row
            self.slack_weights.append(np.diag(problem.P)[self.nv:].copy())
        return self.backend.solve(problem, initvals, **kwargs)


@pytest.mark.parametrize("power", [0.0, 2.0])
def test_the_planner_weighs_each_relaxed_row_by_its_pairs_distance(power):
    """A sphere driven into the forearm at 2 m/s relaxes the rows (tests/test_faults.py). With
    the power on, the heaviest slack is that of the nearest pair, by the documented formula."""
    robot = load_robot("mico2")
    config = vpf_qp.PlannerConfig(slack_distance_power=power)
    planner = vpf_qp.Planner(robot, config)
    planner.backend = recording = _Recording(planner.backend, robot.nv)
    q = robot.q_home.copy()
    robot.update(q)
    A, B, _ = robot.capsule_segments()
    sphere = vpf_qp.Sphere(0.5 * (A[2] + B[2]) + [0.0, 0.0, 0.12], 0.03, velocity=[0.0, 0.0, -2.0])
    step = planner.step(q, robot.ee_position(q), [sphere], DT)
    assert step.info.fallback == "distance_slack" and recording.slack_weights
    weights = recording.slack_weights[-1]  # the step's own QP is solved last
    if power == 0.0:
        assert np.all(weights == config.slack_weight)
        return
    nearest = distance_slack_weights(config.slack_weight, np.array([step.info.min_distance]), config.d_safe, power)
    assert weights.max() == pytest.approx(nearest[0], rel=1e-9)
    assert weights.min() < weights.max()  # farther pairs' rows weigh less
    assert np.all(np.isfinite(step.dq)) and np.all(np.abs(step.dq) <= planner.ddq_max * DT + 1e-12)
