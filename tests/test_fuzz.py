"""Hostile input: whatever a caller passes, a step answers with a finite command within the
acceleration limits, or refuses with one of the library's own errors."""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import vpf_qp
from vpf_qp.config import SSM_HOLD_WEIGHT, PlannerConfig
from vpf_qp.robots import load_robot
from vpf_qp.ssm import SsmConfig

ROBOT = load_robot("mico2")
HOSTILE = st.sampled_from([math.nan, math.inf, -math.inf, 1e300, -1e300, 0.0, 1e-300, 5.0, -5.0])
SANE = st.floats(-3.0, 3.0, allow_nan=False)


def _vector(n, elements):
    return st.lists(elements, min_size=n, max_size=n).map(np.array)


def _obstacle(draw_point, draw_radius):
    return st.one_of(
        st.builds(lambda c, r: vpf_qp.Sphere(c, r), draw_point, draw_radius),
        st.builds(lambda a, b, r: vpf_qp.Capsule(a, b, r), draw_point, draw_point, draw_radius),
    )


def _near_arm_point():
    """Points around the Mico2's workspace, including ones inside its links."""
    return _vector(3, st.floats(-0.6, 0.6, allow_nan=False))


def _check(planner, q, goal, obstacles, dt):
    """Take a step; return the command, or None when the library refused the input."""
    dq_prev = planner._state.dq_prev.copy()
    try:
        step = planner.step(q, goal, obstacles, dt)
    except vpf_qp.VpfQpError:
        return None
    assert np.all(np.isfinite(step.dq)), step.info
    assert np.all(np.abs(step.dq - dq_prev) <= planner.ddq_max * dt + 1e-9), step.info
    if planner.backend.kind == "qp":
        assert np.all(np.abs(step.dq) <= ROBOT.dq_max + 1e-9), step.info
    return step


@pytest.mark.filterwarnings("error::RuntimeWarning")  # no overflow or invalid value on the way either
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    q=st.one_of(_vector(ROBOT.nv, SANE), _vector(ROBOT.nv, HOSTILE)),
    goal=st.one_of(_vector(3, SANE), _vector(3, HOSTILE), _vector(ROBOT.nv, SANE), st.just(np.zeros(2))),
    obstacles=st.lists(_obstacle(_near_arm_point(), st.floats(0.0, 0.3)), max_size=6),
    dt=st.one_of(st.floats(0.001, 0.1), HOSTILE),
)
def test_a_step_never_returns_nan_and_never_raises_anything_but_library_errors(q, goal, obstacles, dt):
    planner = vpf_qp.Planner(ROBOT, oscillation="virtual_target")
    for _ in range(3):  # a few steps, so the previous command and the monitor have state
        _check(planner, q, goal, obstacles, dt)


def _person(draw_point, draw_speed):
    """A human arm from a shoulder anywhere around the arm, its segments up to 0.5 m (zero
    length too, coincident joints, inside the links), and velocities drawn by ``draw_speed``."""
    segment = _vector(3, st.floats(-0.3, 0.3, allow_nan=False))
    return st.builds(
        lambda shoulder, segments, velocities: vpf_qp.HumanArm(*(shoulder + np.cumsum([np.zeros(3), *segments], axis=0)),
                                                               velocities=velocities),
        draw_point,
        st.lists(segment, min_size=3, max_size=3),
        st.lists(_vector(3, draw_speed), min_size=4, max_size=4).map(np.array),
    )


@pytest.mark.filterwarnings("error::RuntimeWarning")
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    q=_vector(ROBOT.nv, SANE),
    goal=st.one_of(_vector(3, SANE), _vector(ROBOT.nv, SANE)),
    people=st.lists(_person(_near_arm_point(), st.floats(-2.0, 2.0)), min_size=1, max_size=3),
    dt=st.floats(0.001, 0.1),
)
def test_a_step_with_people_speed_and_separation_monitoring_and_the_hold_stays_finite(q, goal, people, dt):
    """People anywhere, even inside the links: SSM and the SSM hold's extra solves keep the
    command finite and within the limits, and its compliance report finite."""
    planner = vpf_qp.Planner(ROBOT, PlannerConfig(w_ssm_hold=SSM_HOLD_WEIGHT), ssm=SsmConfig())
    for _ in range(3):
        step = _check(planner, q, goal, people, dt)
        if step is not None:
            closing = step.info.ssm_closing_speed
            assert math.isfinite(closing) and closing >= 0.0 and (closing > 0.0) == bool(step.info.ssm_closing_links)



@pytest.mark.parametrize("value", [math.nan, math.inf, 1e300])
def test_hostile_obstacles_are_refused_at_construction(value):
    with pytest.raises(vpf_qp.InputError):
        vpf_qp.Sphere([value, 0.0, 0.0], 0.05)
    with pytest.raises(vpf_qp.InputError):
        vpf_qp.Capsule([0.0, 0.0, 0.0], [0.1, value, 0.0], 0.05)


def test_a_thousand_obstacles_and_coincident_degenerate_ones():
    rng = np.random.default_rng(0)
    planner = vpf_qp.Planner(ROBOT)
    q = ROBOT.q_home.copy()
    p = ROBOT.ee_position(q)
    far = [vpf_qp.Sphere(p + rng.uniform(0.5, 1.0, 3), 0.05) for _ in range(1000)]
    degenerate = [vpf_qp.Capsule(p + 0.3, p + 0.3, 0.0), vpf_qp.Sphere(p + 0.3, 0.0)] * 2
    for obstacles in (far, degenerate, []):
        step = _check(planner, q, p + [0.0, -0.1, 0.0], obstacles, 0.01)
        assert step is not None


def test_an_obstacle_inside_the_arm_gets_a_finite_retreat_or_a_named_fallback():
    planner = vpf_qp.Planner(ROBOT)
    q = ROBOT.q_home.copy()
    ROBOT.update(q)
    A, B, _ = ROBOT.capsule_segments()
    inside = vpf_qp.Sphere(0.5 * (A[2] + B[2]), 0.05, velocity=[0.0, 0.0, 1.5])
    for _ in range(5):
        step = _check(planner, q, ROBOT.ee_position(q), [inside], 0.01)
        assert step.info.min_distance < 0
        assert step.info.fallback in ("distance_slack", "brake")
        q = ROBOT.integrate(q, step.dq, 0.01)


@pytest.mark.parametrize("dt", [0.0, -0.01, math.nan, math.inf, 2.0])
def test_bad_control_periods_are_refused_with_the_argument_named(dt):
    planner = vpf_qp.Planner(ROBOT)
    with pytest.raises(vpf_qp.InputError, match="dt"):
        planner.step(ROBOT.q_home, ROBOT.q_home, [], dt)


def test_a_goal_out_of_reach_is_refused_with_the_reach_named():
    planner = vpf_qp.Planner(ROBOT)
    with pytest.raises(vpf_qp.InputError, match="reach"):
        planner.step(ROBOT.q_home, np.array([3.0, 0.0, 0.5]), [], 0.01)
