"""The velocity fields against the paper's Eq. 1-3 and the choices of docs/fields.md."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from vpf_qp.config import PlannerConfig
from vpf_qp.fields import (
    attraction_speed,
    attraction_velocity,
    combine_repulsion,
    expected_closing_speed,
    yield_pairs,
    orientation_speed,
    orientation_velocity,
    orientation_zone,
    position_zone,
    reanchor_start,
    repulsion_speed,
    repulsive_velocity,
    traditional_attraction_speed,
    traditional_attraction_velocity,
    traditional_repulsion_speed,
)

FAST = settings(max_examples=60, deadline=None)
HALF_PI = 0.5 * math.pi


@st.composite
def configs(draw, split=st.sampled_from(["euclidean", "l1"])) -> PlannerConfig:
    """A valid PlannerConfig with random field parameters."""
    d_max = draw(st.floats(0.05, 1.0))
    d_s = draw(st.floats(0.01, 0.3))
    theta_max = draw(st.floats(0.1, math.pi))
    return PlannerConfig(
        d_max=d_max,
        d_1=d_max * draw(st.floats(0.05, 0.95)),
        alpha=draw(st.floats(0.01, 2.0)),
        beta=draw(st.floats(1e-5, 1e-2)),
        d_s=d_s,
        d_f=d_s * draw(st.floats(1.05, 4.0)),
        start_speed_floor=draw(st.one_of(st.just(0.0), st.floats(1e-3, 0.5))),
        d_acc_min=draw(st.floats(0.005, 0.3)),
        attraction_split=draw(split),
        theta_max=theta_max,
        theta_1=theta_max * draw(st.floats(0.05, 0.95)),
        alpha_rot=draw(st.floats(0.01, 2.0)),
        v_rep_max=draw(st.floats(0.05, 2.0)),
    )


def unit_vectors():
    return (
        st.lists(st.floats(-1, 1), min_size=3, max_size=3)
        .map(np.array)
        .filter(lambda v: np.linalg.norm(v) > 0.1)
        .map(lambda v: v / np.linalg.norm(v))
    )


def accel_length(c: PlannerConfig, d0: float) -> float:
    return max(d0 - c.d_max, c.d_acc_min)


def max_slope(c: PlannerConfig, d0: float) -> float:
    """Largest |d speed / d d| of the attraction profile (m/s per m)."""
    return c.v_top * HALF_PI * max(1.0 / accel_length(c, d0), 1.0 / c.d_1)


def assert_continuous(fn, b: float, slope: float, h: float = 1e-7) -> None:
    """fn changes across b by no more than its largest slope allows."""
    jump = abs(fn(b + h) - fn(b - h))
    assert jump <= 2 * h * slope * (1 + 1e-6) + 1e-12, f"jump {jump} at {b}"


# ---------------------------------------------------------------------------------- attraction


@FAST
@given(configs(), st.floats(0.0, 2.0), st.floats(0.0, 1.0))
def test_attraction_follows_eq2_when_the_acceleration_zone_is_long(c, extra, u):
    d0 = c.d_max + c.d_acc_min + extra
    v, f = c.v_top, c.start_speed_floor
    # acceleration zone [d_max, d0]: sine up from the start, floored
    d = c.d_max + u * (d0 - c.d_max)
    expected = v * max(f, math.sin(math.pi * (d0 - d) / (2 * (d0 - c.d_max))))
    assert attraction_speed(d, d0, c) == pytest.approx(expected, rel=1e-12, abs=1e-15)
    # plateau [d_1, d_max]: exactly alpha * d_max
    d = c.d_1 + u * (c.d_max - c.d_1)
    assert attraction_speed(d, d0, c) == c.alpha * c.d_max
    # deceleration [0, d_1]: the floor does not apply
    d = u * c.d_1
    assert attraction_speed(d, d0, c) == pytest.approx(v * math.sin(math.pi * d / (2 * c.d_1)), rel=1e-12, abs=1e-15)


@FAST
@given(configs(), st.floats(0.0, 2.0))
def test_attraction_is_continuous_at_every_zone_boundary(c, extra):
    d0 = c.d_max + c.d_acc_min + extra
    slope = max_slope(c, d0)
    for b in (d0, c.d_max, c.d_1):
        assert_continuous(lambda d: attraction_speed(d, d0, c), b, slope)
    assert attraction_speed(c.d_max, d0, c) == pytest.approx(c.v_top, rel=1e-12)
    assert attraction_speed(c.d_1, d0, c) == pytest.approx(c.v_top, rel=1e-12)


@FAST
@given(configs(), st.floats(0.0, 3.0))
def test_attraction_starts_at_the_floor_and_stays_there_beyond_the_start(c, extra):
    d0 = c.d_max + c.d_acc_min + extra
    floor = c.start_speed_floor * c.v_top
    assert attraction_speed(d0, d0, c) == pytest.approx(floor, abs=1e-15)
    assert attraction_speed(d0 + 0.1, d0, c) == pytest.approx(floor, abs=1e-15)
    assert attraction_speed(1e6, d0, c) == pytest.approx(floor, abs=1e-15)


def _push_back_and_return(c: PlannerConfig, push: float, reanchor: str, dt: float = 0.01):
    """1-D closed loop on the goal distance: the arm starts at rest at d0 = 0.5 m and is pushed
    back by ``push`` (m) at a net 0.05 m/s (the repulsion winning), then follows the
    attraction alone. ``reanchor``: ``"none"`` (Eq. 2 on the plan's start), ``"new_zone"`` (the
    start moved out with Eq. 2's zone of the new start) or ``"plan_zone"`` (moved out, the
    plan's zone kept: the planner). Returns the time (s) from the end of the push until it is
    back at the start distance, and the commanded speeds of the whole run."""
    d0 = d = 0.5
    zone = position_zone(d0, c) if reanchor == "plan_zone" else None
    speeds, pushing, t_back = [], True, 0.0
    for _ in range(200_000):
        if reanchor != "none":
            d0 = reanchor_start(d, d0)
        v = attraction_speed(d, d0, c, zone)
        speeds.append(v)
        if pushing:
            d += 0.05 * dt
            pushing = d < 0.5 + push
            continue
        d -= v * dt
        t_back += dt
        if d <= 0.5:
            return t_back, np.array(speeds)
    raise AssertionError("never came back")


def _time_to_cover(c: PlannerConfig, d0: float, distance: float, dt: float = 0.01) -> float:
    """Time (s) the profile takes from rest at ``d0`` (m) to cover ``distance`` (m)."""
    d, t = d0, 0.0
    while d > d0 - distance:
        d -= attraction_speed(d, d0, c) * dt
        t += dt
    return t


@pytest.mark.parametrize("push", [0.02, 0.1, 0.3, 0.6])
def test_pushed_back_arm_reaccelerates_as_fast_as_the_plan_started(push):
    """Beyond the start distance Eq. 2 gives only the floor speed (2.6 mm/s with the paper's
    parameters): 0.1 m of push-back took ~40 s to undo. Re-anchoring the start where the arm
    was pushed to lets it re-accelerate; keeping the plan's acceleration zone makes it do so as
    fast as the plan itself started. The way back then takes at most the plan's own start over
    its zone and the rest of the push at the plateau, with no acceleration beyond the plan's
    own (the largest slope times the plateau speed). With Eq. 2's zone of the new start, a
    push of 0.3 m took twice as long (22.6 s against 11.4 s), one of 0.6 m 2.3 times: the
    profile leaves the floor exponentially, at a rate inversely proportional to the zone's
    length."""
    c = PlannerConfig()
    crawl_time, _ = _push_back_and_return(c, push, reanchor="none")
    long_zone_time, _ = _push_back_and_return(c, push, reanchor="new_zone")
    back_time, speeds = _push_back_and_return(c, push, reanchor="plan_zone")
    floor = c.start_speed_floor * c.v_top
    zone = position_zone(0.5, c)
    assert crawl_time == pytest.approx(push / floor, rel=0.05)  # the crawl re-anchoring removes
    print(f"push {push} m: back in {back_time:.1f} s; {long_zone_time:.1f} s with the new start's zone, "
          f"{crawl_time:.1f} s without re-anchoring")
    assert back_time <= _time_to_cover(c, 0.5, min(push, zone)) + max(push - zone, 0.0) / c.v_top + 0.05
    if push > zone:
        assert back_time < 0.6 * long_zone_time
    bound = max_slope(c, 0.5) * c.v_top  # the plan's fastest acceleration along the motion (m/s^2)
    assert np.abs(np.diff(speeds)).max() / 0.01 <= bound * 1.01


def test_reanchor_keeps_the_start_within_the_profile_and_the_speed_continuous():
    c = PlannerConfig()
    assert reanchor_start(0.4, 0.5) == 0.5  # moving in: the plan's start holds
    assert reanchor_start(0.6, 0.5) == 0.6  # pushed out: start again from there
    for d0 in (0.1, 0.36, 0.5, 1.2):  # short start, d_acc_min zone, Eq. 2 zone
        for d in (d0 + 1e-9, d0 + 0.05, d0 + 0.5):
            # The re-anchored speed at the arm's distance equals the one before re-anchoring,
            # with Eq. 2's zone of the new start or the plan's own.
            before = attraction_speed(d, d0, c)
            assert attraction_speed(d, reanchor_start(d, d0), c) == pytest.approx(before, abs=1e-12)
            assert attraction_speed(d, reanchor_start(d, d0), c, position_zone(d0, c)) == pytest.approx(before, abs=1e-12)


@FAST
@given(configs(), st.floats(0.0, 3.0), st.floats(0.0, 1.0))
def test_default_zones_are_eq2s(c, d0, u):
    """Without a zone the profiles use Eq. 2's of their start (``d0 - d_max``, at least
    ``d_acc_min``; the same on the angle, scaled): what the planner stores at a plan's start."""
    assert position_zone(d0, c) == max(d0 - c.d_max, c.d_acc_min)
    assert orientation_zone(d0, c) == max(d0 - c.theta_max, c.d_acc_min * c.theta_max / c.d_max)
    assert attraction_speed(u * d0, d0, c) == attraction_speed(u * d0, d0, c, position_zone(d0, c))
    assert orientation_speed(u * d0, d0, c) == orientation_speed(u * d0, d0, c, orientation_zone(d0, c))


def test_default_start_speed_is_the_documented_floor():
    c = PlannerConfig()
    assert attraction_speed(0.8, 0.8, c) == pytest.approx(0.05 * 0.15 * 0.35)
    assert attraction_speed(0.8 - 1e-4, 0.8, c) == pytest.approx(0.05 * 0.15 * 0.35)


@FAST
@given(configs(), st.floats(0.0, 2.0))
def test_deceleration_is_monotone_and_zero_at_the_goal(c, extra):
    d0 = c.d_max + c.d_acc_min + extra
    d = np.linspace(0.0, c.d_1, 201)
    s = np.array([attraction_speed(x, d0, c) for x in d])
    assert s[0] == 0.0
    assert np.all(np.diff(s) > 0)
    assert s[-1] == pytest.approx(c.v_top, rel=1e-12)


@FAST
@given(configs(), st.floats(0.0, 1.0))
def test_short_start_is_continuous_bounded_and_min_of_the_sines(c, frac):
    # d0 - d_max < d_acc_min, including d0 < d_max and d0 inside the deceleration zone
    d0 = frac * (c.d_max + c.d_acc_min)
    assume(d0 > 1e-6)
    L, v, f = c.d_acc_min, c.v_top, c.start_speed_floor
    d = np.linspace(0.0, d0 + 0.2, 997)
    s = np.array([attraction_speed(x, d0, c) for x in d])
    assert np.all(s <= v) and np.all(s >= 0)
    assert np.all(np.abs(np.diff(s)) <= np.diff(d) * max_slope(c, d0) * (1 + 1e-6) + 1e-12)
    for x in d[(d > 0) & (d < d0)]:
        u = min((d0 - x) / L, 1.0)
        accel = max(f, math.sin(HALF_PI * u))
        decel = math.sin(HALF_PI * x / c.d_1) if x < c.d_1 else 1.0
        assert attraction_speed(x, d0, c) == pytest.approx(v * min(accel, decel), rel=1e-12, abs=1e-15)
    assert_continuous(lambda x: attraction_speed(x, d0, c), d0, max_slope(c, d0))
    if f > 0:
        assert np.all(s[d > 0] > 0)  # the arm always moves towards the goal


def test_short_start_switches_continuously_in_d0():
    c = PlannerConfig()
    d0 = c.d_max + c.d_acc_min
    for d in (0.36, 0.38, 0.39):
        assert attraction_speed(d, d0 - 1e-9, c) == pytest.approx(attraction_speed(d, d0 + 1e-9, c), abs=1e-8)


@pytest.mark.parametrize("d", [0.0, -0.0, -1.0, -math.inf, 1e-300, 1e300, math.inf])
@pytest.mark.parametrize("d0", [0.0, 0.1, 0.6, 1e300, math.inf])
def test_attraction_speed_is_finite_everywhere(d, d0):
    c = PlannerConfig()
    s = attraction_speed(d, d0, c)
    assert math.isfinite(s) and 0.0 <= s <= c.v_top
    if d <= 0:
        assert s == 0.0
    assert math.isfinite(traditional_attraction_speed(d, c))


@FAST
@given(configs(), st.lists(st.floats(-2, 2), min_size=6, max_size=6), st.floats(0.0, 3.0))
def test_attraction_velocity_points_at_the_goal_with_the_split_norm(c, xs, d0):
    p, goal = np.array(xs[:3]), np.array(xs[3:])
    e = goal - p
    d = float(np.linalg.norm(e))
    assume(d > 1e-9)
    v = attraction_velocity(p, goal, d0, c)
    s = attraction_speed(d, d0, c)
    assert v.shape == (3,) and np.all(np.isfinite(v))
    assert np.allclose(np.cross(v, e), 0.0, atol=1e-12)
    assert v @ e >= 0
    norm = np.abs(v).sum() if c.attraction_split == "l1" else np.linalg.norm(v)
    assert norm == pytest.approx(s, rel=1e-10, abs=1e-15)
    if c.attraction_split == "l1":  # Eq. 1: component i = sign(e_i) * s * |e_i| / sum |e_j|
        assert np.allclose(v, np.sign(e) * s * np.abs(e) / np.abs(e).sum(), rtol=1e-12, atol=1e-15)


def test_l1_split_is_slower_off_the_axes_by_sqrt3():
    c = PlannerConfig()
    p, goal = np.zeros(3), np.full(3, 0.2 / math.sqrt(3))  # on the plateau, along the diagonal
    v_e = attraction_velocity(p, goal, 1.0, c)
    v_1 = attraction_velocity(p, goal, 1.0, c.replace(attraction_split="l1"))
    assert np.linalg.norm(v_e) == pytest.approx(c.v_top)
    assert np.linalg.norm(v_1) == pytest.approx(c.v_top / math.sqrt(3))
    on_axis = np.array([0.2, 0.0, 0.0])
    assert np.allclose(attraction_velocity(p, on_axis, 1.0, c.replace(attraction_split="l1")), [c.v_top, 0, 0])


@pytest.mark.parametrize("split", ["euclidean", "l1"])
def test_attraction_velocity_is_exactly_zero_at_the_goal_and_finite_far_away(split):
    c = PlannerConfig(attraction_split=split)
    g = np.array([0.3, -0.2, 0.5])
    for fn in (lambda p: attraction_velocity(p, g, 0.5, c), lambda p: traditional_attraction_velocity(p, g, c)):
        assert np.array_equal(fn(g.copy()), np.zeros(3))
        assert np.all(np.isfinite(fn(g + 1e-300)))
        far = fn(np.array([1e300, -1e300, 1e300]))
        assert np.all(np.isfinite(far)) and np.linalg.norm(far) > 0


def test_attraction_velocity_writes_into_out():
    c = PlannerConfig()
    out = np.empty(3)
    res = attraction_velocity(np.zeros(3), np.array([0.0, 0.2, 0.0]), 0.5, c, out=out)
    assert res is out and np.allclose(out, [0, c.v_top, 0])


# --------------------------------------------------------------------------------- orientation


@FAST
@given(configs(), unit_vectors(), st.floats(1e-6, math.pi - 1e-6), st.floats(0.0, 4.0), unit_vectors(), st.floats(0, 3))
def test_orientation_velocity_turns_about_the_remaining_axis(c, u, theta, theta0, w0, a0):
    R = pin.exp3(w0 * a0)
    goal_R = pin.exp3(u * theta) @ R
    omega = orientation_velocity(R, goal_R, theta0, c)
    s = orientation_speed(theta, theta0, c)
    assert omega.shape == (3,) and np.all(np.isfinite(omega))
    assert np.allclose(omega, s * u, rtol=1e-6, atol=1e-9)
    # world frame: a small step along omega reduces the remaining angle
    if s > 0:
        R_next = pin.exp3(omega * (1e-3 * theta / s)) @ R
        assert np.linalg.norm(pin.log3(goal_R @ R_next.T)) < theta


@FAST
@given(configs(), st.floats(0.0, 1.0))
def test_orientation_profile_has_the_attraction_shape_on_angles(c, u):
    theta0 = c.theta_max + c.d_acc_min * c.theta_max / c.d_max + 0.5
    top = c.alpha_rot * c.theta_max
    assert orientation_speed(c.theta_1 + u * (c.theta_max - c.theta_1), theta0, c) == top
    th = u * c.theta_1
    assert orientation_speed(th, theta0, c) == pytest.approx(top * math.sin(HALF_PI * th / c.theta_1), abs=1e-15)
    assert orientation_speed(theta0, theta0, c) == pytest.approx(c.start_speed_floor * top, abs=1e-15)
    assert orientation_speed(0.0, theta0, c) == 0.0


def test_orientation_velocity_is_zero_at_the_goal_and_finite_near_pi():
    c = PlannerConfig()
    I = np.eye(3)
    assert np.array_equal(orientation_velocity(I, I, 1.0, c), np.zeros(3))
    R = pin.exp3(np.array([0.3, -0.1, 0.7]))
    # R @ R.T is the identity only to rounding: the angle, and so the speed, is ~1e-16
    assert np.linalg.norm(orientation_velocity(R, R.copy(), 1.0, c)) < 1e-15
    for theta in (math.pi, math.pi - 1e-9, math.pi - 1e-4):
        u = np.array([1.0, 2.0, -2.0]) / 3.0
        omega = orientation_velocity(R, pin.exp3(u * theta) @ R, 4.0, c)
        assert np.all(np.isfinite(omega))
        assert np.linalg.norm(omega) == pytest.approx(orientation_speed(theta, 4.0, c), rel=1e-6)
        assert abs(abs(omega @ u) - np.linalg.norm(omega)) < 1e-6  # along +-u (the same rotation at pi)


# ---------------------------------------------------------------------------------- repulsion


def eq3(d: float, c: PlannerConfig) -> float:
    """Eq. 3 literally, then the cap."""
    d = float(d)
    if d > c.d_f:
        return 0.0
    if d > c.d_s:
        raw = c.beta * math.sin((1 - (d - c.d_s) / (c.d_f - c.d_s)) * HALF_PI) / d**2
    else:
        raw = c.beta / d**2 if d > 0 and d**2 > 0 else math.inf
    return min(raw, c.v_rep_max)


def rep_slope(c: PlannerConfig) -> float:
    return c.beta * (HALF_PI / (c.d_f - c.d_s) / c.d_s**2 + 2 / c.d_s**3)


@FAST
@given(configs(), st.lists(st.floats(-0.1, 1.5), min_size=1, max_size=40))
def test_repulsion_follows_eq3_with_the_cap(c, ds):
    d = np.array(ds) * c.d_f
    s = repulsion_speed(d, c)
    assert s.shape == d.shape
    assert np.allclose(s, [eq3(x, c) for x in d], rtol=1e-12, atol=1e-15)
    assert np.all(s[d > c.d_f] == 0.0)
    assert np.all(s[d <= 0] == c.v_rep_max)


@FAST
@given(configs())
def test_repulsion_is_continuous_at_d_s_and_d_f_and_decreasing(c):
    fn = lambda x: repulsion_speed(x, c)  # noqa: E731
    for b in (c.d_s, c.d_f):
        assert_continuous(fn, b, rep_slope(c))
    assert fn(c.d_f) == 0.0
    assert fn(c.d_s) == pytest.approx(min(c.beta / c.d_s**2, c.v_rep_max), rel=1e-12)
    d = np.linspace(-0.1, 2 * c.d_f, 500)
    assert np.all(np.diff(repulsion_speed(d, c)) <= 1e-15)


def test_repulsion_has_a_buffer_between_d_s_and_d_f():
    c = PlannerConfig()  # beta / d_s^2 = 0.1 m/s at the repulsion zone's edge
    assert repulsion_speed(0.10, c) == pytest.approx(0.1)
    mid = 0.125
    assert repulsion_speed(mid, c) == pytest.approx(1e-3 * math.sin(math.pi / 4) / mid**2)
    assert repulsion_speed(0.15, c) == 0.0 and repulsion_speed(0.1500001, c) == 0.0
    assert repulsion_speed(0.0, c) == c.v_rep_max


def test_repulsion_shapes_scalars_and_out():
    c = PlannerConfig()
    assert isinstance(repulsion_speed(0.12, c), float)
    assert isinstance(traditional_repulsion_speed(0.12, c), float)
    d = np.full((4, 3), 0.12)
    out = np.empty((4, 3))
    assert repulsion_speed(d, c, out=out) is out
    assert traditional_repulsion_speed(d, c, out=out) is out


@pytest.mark.parametrize("fn", [repulsion_speed, traditional_repulsion_speed])
def test_repulsion_is_finite_for_any_distance(fn):
    c = PlannerConfig()
    d = np.array([-math.inf, -1.0, -1e-300, 0.0, 1e-300, 1e-3, 1e300, math.inf])
    with np.errstate(all="raise"):
        s = fn(d, c)
    assert np.all(np.isfinite(s))
    assert np.array_equal(s[:6], np.full(6, c.v_rep_max)) and np.array_equal(s[6:], [0.0, 0.0])


@FAST
@given(configs(), st.floats(-0.05, 0.3), unit_vectors())
def test_repulsive_velocity_is_speed_times_normal(c, d, n):
    v = repulsive_velocity(d, n, c)
    assert v.shape == (3,)
    assert np.allclose(v, repulsion_speed(d, c) * n, rtol=1e-12, atol=1e-15)
    D = np.full((2, 5), d)
    N = np.broadcast_to(n, (2, 5, 3))
    out = np.empty((2, 5, 3))
    assert repulsive_velocity(D, N, c, out=out) is out
    assert np.allclose(out, v)


# ------------------------------------------------------------------------------- traditional


@FAST
@given(configs(), st.floats(0.0, 3.0), st.lists(st.floats(-2, 2), min_size=6, max_size=6))
def test_traditional_attraction_is_linear_and_saturated_with_full_speed_at_start(c, d, xs):
    assert traditional_attraction_speed(d, c) == pytest.approx(c.alpha * min(d, c.d_max), rel=1e-12)
    d0 = c.d_max + c.d_acc_min + 0.1
    assert traditional_attraction_speed(d0, c) == c.v_top  # no slow start
    assert attraction_speed(d0, d0, c) < c.v_top
    p, goal = np.array(xs[:3]), np.array(xs[3:])
    e = goal - p
    assume(np.linalg.norm(e) > 1e-9)
    v = traditional_attraction_velocity(p, goal, c)
    s = traditional_attraction_speed(float(np.linalg.norm(e)), c)
    norm = np.abs(v).sum() if c.attraction_split == "l1" else np.linalg.norm(v)
    assert norm == pytest.approx(s, rel=1e-10) and v @ e > 0


@FAST
@given(configs(), st.lists(st.floats(-0.1, 1.5), min_size=1, max_size=40))
def test_traditional_repulsion_is_inverse_square_and_jumps_at_d_f(c, ds):
    d = np.array(ds) * c.d_f
    def expected(x: float) -> float:
        if x > c.d_f:
            return 0.0
        return min(c.beta / x**2, c.v_rep_max) if x > 0 and x**2 > 0 else c.v_rep_max

    assert np.allclose(traditional_repulsion_speed(d, c), [expected(x) for x in d.tolist()], rtol=1e-12, atol=1e-15)
    # the discontinuity the buffer zone removes
    h = 1e-9
    jump = traditional_repulsion_speed(c.d_f, c) - traditional_repulsion_speed(c.d_f + h, c)
    assert jump == pytest.approx(min(c.beta / c.d_f**2, c.v_rep_max), rel=1e-12)
    assert jump > 2 * h * rep_slope(c)
    # the improved field changes by no more than its slope allows across the same boundary
    assert abs(repulsion_speed(c.d_f - h, c) - repulsion_speed(c.d_f + h, c)) <= 2 * h * rep_slope(c)


# ------------------------------------------------------------------------------- combination


def layout(distance):
    """Normals and closest points for a (K, M) distance table: normal +x, point (k, m, 0)."""
    distance = np.asarray(distance, dtype=float)
    K, M = distance.shape
    normal = np.zeros((K, M, 3))
    normal[..., 0] = 1.0
    kk, mm = np.meshgrid(np.arange(K), np.arange(M), indexing="ij")
    point = np.stack([kk, mm, np.zeros((K, M))], axis=-1).astype(float)
    return distance, normal, point


def test_each_obstacle_acts_on_its_nearest_capsule_only():
    c = PlannerConfig()
    distance, normal, point = layout([[0.12, 0.5, 0.14], [0.11, 0.5, 0.13], [0.2, 0.5, 0.9]])
    t = combine_repulsion(distance, normal, point, c)
    # obstacle 0 is nearest to capsule 1 (0.11), obstacle 2 to capsule 1 (0.13), obstacle 1 is outside d_f
    assert t.capsule.tolist() == [1]
    assert t.obstacle.tolist() == [0] and t.distance.tolist() == [0.11]
    assert np.array_equal(t.point, [[1.0, 0.0, 0.0]])
    expected = repulsion_speed(0.11, c) + repulsion_speed(0.13, c)
    assert np.allclose(t.velocity, [[expected, 0, 0]])


def test_obstacles_on_the_same_capsule_add_and_the_sum_is_capped():
    c = PlannerConfig()
    distance, normal, point = layout([[0.105, 0.11], [0.5, 0.5]])
    normal[0, 1] = [-1.0, 0.0, 0.0]  # one obstacle on each side of the link: they cancel partly
    t = combine_repulsion(distance, normal, point, c)
    assert np.allclose(t.velocity, [[repulsion_speed(0.105, c) - repulsion_speed(0.11, c), 0, 0]])
    # two obstacles pushing the same way at the cap: the sum stays at v_rep_max
    distance, normal, point = layout([[0.01, 0.02, 0.5], [0.3, 0.3, 0.04]])
    t = combine_repulsion(distance, normal, point, c)
    assert t.capsule.tolist() == [0, 1] and t.obstacle.tolist() == [0, 2]
    assert np.allclose(np.linalg.norm(t.velocity, axis=1), [c.v_rep_max, c.v_rep_max])


def test_pushes_that_cancel_exactly_leave_no_control_point():
    c = PlannerConfig()
    distance, normal, point = layout([[0.11, 0.11, 0.12], [0.5, 0.5, 0.5]])
    normal[0, 1] = [-1.0, 0.0, 0.0]  # the same distance on both sides of the link
    normal[0, 2] = [0.0, 0.0, 1.0]
    t = combine_repulsion(distance, normal, point, c)
    assert np.allclose(t.velocity, [[0.0, 0.0, repulsion_speed(0.12, c)]])
    distance[0, 2] = 0.5  # with nothing else acting there is no row (and no 0/0 direction)
    t = combine_repulsion(distance, normal, point, c)
    assert t.capsule.shape == (0,) and t.speed.shape == (0,)


@FAST
@given(configs(), st.lists(st.floats(-0.05, 0.4), min_size=6, max_size=6), unit_vectors(), unit_vectors())
def test_reported_speeds_are_the_velocity_norms(c, ds, n1, n2):
    distance, normal, point = layout(np.reshape(ds, (3, 2)) * c.d_f / 0.15)
    normal[:, 0], normal[:, 1] = n1, n2
    t = combine_repulsion(distance, normal, point, c)
    assert np.allclose(t.speed, np.linalg.norm(t.velocity, axis=1), rtol=1e-12, atol=0.0)
    assert np.all(t.speed > 0.0) and np.all(t.speed <= c.v_rep_max * (1 + 1e-12))


def test_combination_with_nothing_in_range_or_no_obstacles():
    c = PlannerConfig()
    for distance in ([[0.5, 0.2]], np.empty((3, 0)), np.empty((0, 2))):
        d, n, p = layout(distance)
        t = combine_repulsion(d, n, p, c)
        assert t.capsule.shape == (0,) and t.point.shape == (0, 3) and t.velocity.shape == (0, 3)


def test_combination_with_the_traditional_field_keeps_the_jump():
    c = PlannerConfig()
    d, n, p = layout([[0.149], [0.3]])
    improved = combine_repulsion(d, n, p, c)
    traditional = combine_repulsion(d, n, p, c, field="traditional")
    assert np.allclose(traditional.velocity, [[c.beta / 0.149**2, 0, 0]])
    assert np.allclose(improved.velocity, [[repulsion_speed(0.149, c), 0, 0]])
    assert improved.velocity[0, 0] < 0.05 * traditional.velocity[0, 0]


def test_yield_pairs_takes_each_approaching_obstacles_nearest_pair_within_reach():
    obstacle = np.array([0, 0, 1, 1, 2, 3, 0])
    distance = np.array([0.30, 0.20, 0.10, 0.40, 0.05, 0.90, 0.25])
    approach = np.array([0.50, 0.10, -0.3, 0.20, 0.00, 1.00, 0.40])
    # 0: nearest approaching pair is 1 (0.20); 1: pair 2 recedes, so 3; 2: still; 3: beyond reach.
    assert yield_pairs(obstacle, distance, approach, 0.8).tolist() == [1, 3]
    assert yield_pairs(obstacle, distance, approach, 0.15).size == 0
    assert yield_pairs(obstacle[:1], distance[:1], approach[:1], 0.8).tolist() == [0]
    assert yield_pairs(obstacle[:0], distance[:0], approach[:0], 0.8).size == 0


def test_yield_pairs_leave_out_approaches_that_reach_d_safe_only_beyond_the_horizon():
    obstacle = np.array([0, 0, 1])
    distance = np.array([0.45, 0.30, 0.40])
    approach = np.array([0.50, 0.05, 0.05])
    # At d_safe 0.05 m: obstacle 0's pairs reach it in 0.8 s and 5 s, obstacle 1's in 7 s.
    assert yield_pairs(obstacle, distance, approach, 0.8, 0.05, 10.0).tolist() == [1, 2]
    assert yield_pairs(obstacle, distance, approach, 0.8, 0.05, 2.0).tolist() == [0]  # the nearest fast one
    assert yield_pairs(obstacle, distance, approach, 0.8, 0.05, 0.5).size == 0


def test_expected_closing_speed_is_the_mean_positive_part_of_a_gaussian_speed():
    from scipy import integrate, stats

    approach = np.array([-1.0, -0.2, 0.0, 0.1, 0.5, 2.0, 0.3, -0.3])
    sigma = np.array([0.3, 0.3, 0.3, 0.2, 0.1, 0.4, 0.0, 0.0])
    got = expected_closing_speed(approach, sigma)
    for a, s, value in zip(approach, sigma, got):
        if s == 0.0:
            assert value == max(a, 0.0)  # a known speed: the yield term as before
        else:
            reference = integrate.quad(lambda x: x * stats.norm.pdf(x, a, s), 0.0, np.inf, epsabs=1e-13)[0]
            assert value == pytest.approx(reference, rel=1e-7, abs=1e-12)
    assert expected_closing_speed(np.zeros(1), 0.3)[0] == pytest.approx(0.3 / math.sqrt(2 * math.pi))
    # Above max(a, 0) by at most s / sqrt(2 pi), and increasing in the tracked speed.
    grid = np.linspace(-2.0, 2.0, 401)
    e = expected_closing_speed(grid, 0.25)
    assert np.all(e >= np.maximum(grid, 0.0)) and np.all(e <= np.maximum(grid, 0.0) + 0.25 / math.sqrt(2 * math.pi) + 1e-15)
    assert np.all(np.diff(e) > 0.0)
