"""The QP's limits and cost terms, each on its own."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from vpf_qp import qp, tasks
from vpf_qp.limits import (
    Bounds,
    JointAccelerationLimit,
    JointPositionLimit,
    JointVelocityLimit,
    LinkDistanceLimit,
    intersect_by_priority,
)

finite = st.floats(-3.0, 3.0, allow_nan=False)


def test_position_limit_covers_gain_of_the_gap_and_skips_continuous_joints():
    # A large acceleration limit leaves the gap-fraction bound the binding one here.
    limit = JointPositionLimit(np.array([-1.0, -np.inf]), np.array([2.0, np.inf]), gain=0.5, ddq_max=np.full(2, 1e6))
    box = limit.bounds(np.array([0.0, 10.0]), dt=0.1)
    np.testing.assert_allclose(box.lower[:1], [-5.0])
    np.testing.assert_allclose(box.upper[:1], [10.0])
    assert box.lower[1] == -np.inf and box.upper[1] == np.inf
    # Taking the largest step leaves the joint inside its limits, at half the remaining gap.
    q_next = 0.0 + box.upper[0] * 0.1
    assert q_next == pytest.approx(1.0)


@settings(max_examples=60, deadline=None)
@given(st.floats(0.2, 3.0), st.floats(0.1, 2.0), st.floats(0.005, 0.05), st.floats(-0.5, 0.5))
def test_a_joint_driven_at_its_limit_as_hard_as_allowed_never_overshoots(ddq, dq_max, dt, q0):
    """Commanding the upper end of the intersected box every step (the worst a QP can do) keeps
    the joint inside its limit: the braking bound makes it slow down in time."""
    q_upper = 1.0
    position = JointPositionLimit(np.array([-np.inf]), np.array([q_upper]), gain=1.0, ddq_max=np.array([ddq]))
    velocity = JointVelocityLimit(np.array([dq_max]))
    acceleration = JointAccelerationLimit(np.array([ddq]))
    q, dq = np.array([q0]), np.array([0.0])
    for _ in range(int(3.0 / dt)):
        box, _ = intersect_by_priority(acceleration.bounds(dq, dt), velocity.bounds(), position.bounds(q, dt))
        dq = box.upper.copy()
        q = q + dq * dt
        assert q[0] <= q_upper + 1e-12


def test_velocity_and_acceleration_limits():
    assert np.array_equal(JointVelocityLimit(np.array([1.0, 2.0])).bounds().upper, [1.0, 2.0])
    box = JointAccelerationLimit(np.array([2.0, 4.0])).bounds(np.array([0.5, -0.5]), dt=0.01)
    np.testing.assert_allclose(box.lower, [0.48, -0.54])
    np.testing.assert_allclose(box.upper, [0.52, -0.46])


@settings(max_examples=200, deadline=None)
@given(arrays(float, (3, 2, 4), elements=finite))
def test_intersect_by_priority_keeps_the_first_box_and_meets_the_others_where_possible(raw):
    boxes = [Bounds(np.minimum(b[0], b[1]), np.maximum(b[0], b[1])) for b in raw]
    result, relaxed = intersect_by_priority(*boxes)
    first = boxes[0]
    assert np.all(result.lower <= result.upper)
    # The highest priority always holds.
    assert np.all(result.lower >= first.lower - 1e-12) and np.all(result.upper <= first.upper + 1e-12)
    # Where nothing was relaxed, every box holds.
    for box in boxes:
        inside = (result.lower >= box.lower - 1e-12) & (result.upper <= box.upper + 1e-12)
        assert np.all(inside | relaxed)


def test_intersect_by_priority_pins_a_joint_beyond_its_position_limit_to_the_fastest_return():
    acceleration = Bounds(np.array([-0.1]), np.array([0.1]))
    velocity = Bounds(np.array([-1.0]), np.array([1.0]))
    position = Bounds(np.array([-5.0]), np.array([-2.0]))  # must move down faster than allowed
    result, relaxed = intersect_by_priority(acceleration, velocity, position)
    assert relaxed[0]
    assert result.lower[0] == result.upper[0] == -0.1


def test_distance_damper_rows_match_the_formula():
    rng = np.random.default_rng(0)
    limit = LinkDistanceLimit(d_safe=0.05, d_influence=0.2, gain=0.3)
    distance = np.array([0.1, 0.03, 0.25])
    normal = rng.normal(size=(3, 3))
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    jacobian = rng.normal(size=(3, 3, 6))
    v_obs = rng.normal(size=(3, 3))
    assert list(limit.active(distance)) == [True, True, False]
    rows = limit.inequalities(distance, normal, jacobian, v_obs)
    dq = rng.normal(size=6)
    for i in range(3):
        gap_rate = normal[i] @ (jacobian[i] @ dq - v_obs[i])
        bound = -0.3 * (distance[i] - 0.05) / 0.15
        assert (rows.G[i] @ dq <= rows.h[i]) == (gap_rate >= bound)


@settings(max_examples=100, deadline=None)
@given(arrays(float, 5, elements=finite), st.floats(0.001, 0.2))
def test_brake_stays_within_the_acceleration_limits_and_never_speeds_up(dq_prev, dt):
    ddq = np.full(5, 2.0)
    dq = qp.brake(dq_prev, ddq, dt)
    assert np.all(np.abs(dq - dq_prev) <= ddq * dt + 1e-12)
    assert np.all(np.abs(dq) <= np.abs(dq_prev) + 1e-12)
    assert np.all(dq * dq_prev >= 0)  # slows down, never reverses


def test_brake_within_the_joint_bounds_stops_a_joint_before_its_position_limit():
    """The fallback brake near a joint limit: the common, path-keeping deceleration would carry
    joint 0 (0.02 rad from its limit at 1 rad/s) past it, because joint 1 sets the pace; with
    the step's bounds joint 0 brakes at its full acceleration instead, and only it leaves the path."""
    ddq, dt = np.full(3, 2.0), 0.01
    q, q_lower, q_upper = np.array([0.98, 0.0, 0.0]), np.full(3, -1.0), np.full(3, 1.0)
    dq_prev = np.array([1.0, 3.0, -0.5])
    bounds, _ = intersect_by_priority(
        JointAccelerationLimit(ddq).bounds(dq_prev, dt),
        JointVelocityLimit(np.full(3, 4.0)).bounds(),
        JointPositionLimit(q_lower, q_upper, 0.5, ddq).bounds(q, dt),
    )
    free = qp.brake(dq_prev, ddq, dt)
    held = qp.brake(dq_prev, ddq, dt, bounds)
    assert free[0] > dq_prev[0] - ddq[0] * dt + 1e-3  # the path-keeping stop: too gentle on joint 0
    assert held[0] == pytest.approx(dq_prev[0] - ddq[0] * dt)  # as hard as the limit allows
    assert np.array_equal(held[1:], free[1:])  # the other joints keep the common stop
    assert np.all(np.abs(held - dq_prev) <= ddq * dt + 1e-12)
    assert np.all(held >= bounds.lower) and np.all(held <= bounds.upper)


def test_compose_sums_weighted_least_squares_terms():
    rng = np.random.default_rng(1)
    A1, b1 = rng.normal(size=(3, 4)), rng.normal(size=3)
    A2, b2 = rng.normal(size=(2, 4)), rng.normal(size=2)
    terms = [tasks.CostTerm(A1, b1, 2.0), tasks.CostTerm(A2, b2, np.array([1.0, 3.0]))]
    problem = qp.compose(terms, Bounds(-np.ones(4), np.ones(4)), None)
    x = rng.normal(size=4)
    cost = 2.0 * np.sum((A1 @ x - b1) ** 2) + np.sum(np.array([1.0, 3.0]) * (A2 @ x - b2) ** 2)
    constant = 2.0 * b1 @ b1 + np.array([1.0, 3.0]) @ (b2 * b2)
    quadratic = x @ problem.P @ x + 2 * problem.q @ x + constant
    assert quadratic == pytest.approx(cost, rel=1e-7)
    assert problem.G is None


def test_null_space_posture_leaves_the_end_effector_twist_unchanged():
    rng = np.random.default_rng(2)
    J = rng.normal(size=(6, 7))
    term = tasks.null_space_posture(J, rng.normal(size=7), gain=1.0, weight=1.0)
    np.testing.assert_allclose(J @ term.A, 0.0, atol=1e-10)
    np.testing.assert_allclose(J @ term.b, 0.0, atol=1e-10)


def test_null_space_projector_is_numpys_pinv_projector_also_at_singularities():
    rng = np.random.default_rng(3)
    full = rng.normal(size=(6, 7))
    singular = full.copy()
    singular[5] = singular[4]  # rank 5: a two-dimensional null space
    for J in (full, singular, np.zeros((6, 7))):
        term = tasks.null_space_posture(J, np.zeros(7), gain=1.0, weight=1.0)
        np.testing.assert_allclose(term.A, np.eye(7) - np.linalg.pinv(J) @ J, atol=1e-12)


def test_violation_measures_bounds_and_rows():
    problem = qp.compose(
        [tasks.damping(2, 1.0)],
        Bounds(np.array([-1.0, -1.0]), np.array([1.0, 1.0])),
        None,
    )
    assert qp.violation(problem, np.array([0.5, 1.25])) == pytest.approx(0.25)
    assert qp.violation(problem, np.array([np.nan, 0.0])) == np.inf


def test_identity_terms_compose_like_explicit_identity_matrices():
    rng = np.random.default_rng(3)
    dq_prev = rng.normal(size=4)
    box = Bounds(-np.ones(4), np.ones(4))
    fast = qp.compose([tasks.damping(4, 2.0), tasks.smoothness(dq_prev, 0.5)], box, None)
    explicit = qp.compose(
        [tasks.CostTerm(np.eye(4), np.zeros(4), 2.0), tasks.CostTerm(np.eye(4), dq_prev, 0.5)], box, None
    )
    np.testing.assert_allclose(fast.P, explicit.P, atol=1e-15)
    np.testing.assert_allclose(fast.q, explicit.q, atol=1e-15)
