"""The braking-distance bound on link-to-obstacle distances (vpf_qp.limits.LinkDistanceLimit):
a moving obstacle makes the arm retreat as soon as its closing speed could no longer be
cancelled before d_safe, not only inside d_influence."""

from __future__ import annotations

import numpy as np
import pytest

import vpf_qp
from vpf_qp.config import PlannerConfig
from vpf_qp.errors import ConfigError
from vpf_qp.limits import LinkDistanceLimit, braking_speed, retreat_acceleration
from vpf_qp.robots import load_robot

DT = 0.02
DDQ = np.full(6, 2.0)


@pytest.fixture(scope="module")
def robot():
    return load_robot("mico2")


def _limit(derate: float = 0.5) -> LinkDistanceLimit:
    return LinkDistanceLimit(0.05, 0.2, 0.15, ddq_max=DDQ, retreat_derate=derate)


def test_braking_speed_is_the_speed_that_one_step_plus_the_stop_fit_in_the_gap():
    gap = np.array([0.0, 0.01, 0.1, 0.5, -0.02])
    a = np.array([0.8, 0.8, 0.3, 1.5, 0.8])
    v = braking_speed(gap, a, DT)
    np.testing.assert_allclose(v * DT + v * v / (2 * a), np.maximum(gap, 0.0), atol=1e-15)
    assert v[0] == 0.0 and v[-1] == 0.0  # no gap (or a breach): nothing may close
    assert braking_speed(np.array([0.3]), np.array([0.0]), DT)[0] == 0.0  # a point that cannot move away


def test_retreat_acceleration_is_every_joint_at_its_limit_in_its_best_direction_derated():
    rate = np.array([[0.1, -0.2, 0.0, 0.3, 0.0, 0.0]])
    assert retreat_acceleration(rate, DDQ, 0.5)[0] == pytest.approx(0.5 * 2.0 * 0.6)


def _pair(distance: float, closing: float, rng=None):
    """One pair at ``distance`` (m): normal +x (from the obstacle towards the arm), a Jacobian
    whose rows move the point, an obstacle closing at ``closing`` m/s (moving along +x)."""
    rng = np.random.default_rng(0) if rng is None else rng
    normal = np.array([[1.0, 0.0, 0.0]])
    jacobian = rng.normal(scale=0.2, size=(1, 3, 6))
    v_obs = np.array([[closing, 0.0, 0.0]])
    return np.array([distance]), normal, jacobian, v_obs


def test_a_fast_obstacle_gets_a_row_far_outside_d_influence_and_the_row_asks_for_a_retreat():
    d, n, J, v = _pair(0.6, 1.5)
    rest = np.zeros(6)
    assert _limit().active(d, n, J, v, dq_prev=rest, dt=DT)[0]
    # Without the braking bound (or called the old way) the pair is outside d_influence: no row.
    assert not _limit(0.0).active(d, n, J, v, dq_prev=rest, dt=DT)[0]
    assert not _limit().active(d)[0]
    rows = _limit().inequalities(d, n, J, v, dt=DT)
    # G dq <= h with G = -n^T J: h < 0 means the point must move away (n^T J dq > 0).
    assert rows.h[0] < 0.0
    rate = n[0] @ J[0]
    a_r = 0.5 * np.abs(rate) @ DDQ
    assert rows.h[0] == pytest.approx(braking_speed(np.array([0.55]), np.array([a_r]), DT)[0] - 1.5)
    # The old call (no dt) keeps the damper alone.
    assert _limit().inequalities(d, n, J, v).h[0] == pytest.approx(0.15 * 0.55 / 0.15 - 1.5)


def test_a_slow_or_static_obstacle_far_away_gets_no_row():
    for closing in (0.0, 0.02, -1.0):  # still, creeping, leaving
        d, n, J, v = _pair(0.6, closing)
        assert not _limit().active(d, n, J, v, dq_prev=np.zeros(6), dt=DT)[0]


def test_inside_d_influence_the_tighter_bound_holds():
    d, n, J, v = _pair(0.1, 0.0)
    rate = n[0] @ J[0]
    damper = 0.15 * 0.05 / 0.15
    braking = braking_speed(np.array([0.05]), np.array([0.5 * np.abs(rate) @ DDQ]), DT)[0]
    assert _limit().inequalities(d, n, J, v, dt=DT).h[0] == pytest.approx(min(damper, braking))


def test_a_pair_left_out_cannot_bind_for_any_command_within_the_acceleration_box():
    rng = np.random.default_rng(4)
    limit = _limit()
    left_out = 0
    for _ in range(300):
        d, n, J, v = _pair(rng.uniform(0.2, 0.8), rng.uniform(-0.5, 2.0), rng)
        dq_prev = rng.uniform(-0.5, 0.5, size=6)
        if limit.active(d, n, J, v, dq_prev=dq_prev, dt=DT)[0] or d[0] < limit.d_influence:
            continue
        left_out += 1
        rows = limit.inequalities(d, n, J, v, dt=DT)
        # The largest G dq over the box |dq - dq_prev| <= ddq dt.
        worst = rows.G[0] @ dq_prev + np.abs(rows.G[0]) @ (DDQ * DT)
        assert worst <= rows.h[0] + 1e-12
    assert left_out > 50


def test_a_demand_beyond_the_joints_is_capped_at_the_retreat_the_bound_assumes():
    d, n, J, v = _pair(0.3, 2.0)
    rate = n[0] @ J[0]
    a_r = 0.5 * np.abs(rate) @ DDQ
    dq_prev = 0.1 * np.sign(rate)  # already retreating at rate @ dq_prev
    capped = _limit().inequalities(d, n, J, v, dt=DT, dq_prev=dq_prev).h[0]
    uncapped = _limit().inequalities(d, n, J, v, dt=DT).h[0]
    # 2 m/s at 0.25 m cannot be cancelled: the row asks for the previous retreat plus a_r dt.
    assert uncapped < capped == pytest.approx(-(rate @ dq_prev + a_r * DT))
    # ... at most the fastest retreat the velocity limits give.
    slow = LinkDistanceLimit(0.05, 0.2, 0.15, ddq_max=DDQ, retreat_derate=0.5, dq_max=np.full(6, 0.05))
    assert slow.inequalities(d, n, J, v, dt=DT, dq_prev=dq_prev).h[0] == pytest.approx(-0.05 * np.abs(rate).sum())
    # The capped row is feasible within the acceleration box on its own.
    best = dq_prev + np.sign(rate) * DDQ * DT
    assert -rate @ best <= capped


def test_a_point_that_hardly_moves_gets_no_braking_bound():
    """Near the base (|n^T J| tiny) the bound would swing the arm at its limits for nothing;
    with min_acceleration it is left to the damper, even for a noisy 'approach' of 0.15 m/s."""
    d, n, J, v = _pair(0.5, 0.15)
    J = J * 0.01
    gated = LinkDistanceLimit(0.05, 0.2, 0.15, ddq_max=DDQ, retreat_derate=0.5, min_acceleration=0.1)
    assert _limit().active(d, n, J, v, dq_prev=np.zeros(6), dt=DT)[0]
    assert not gated.active(d, n, J, v, dq_prev=np.zeros(6), dt=DT)[0]
    inside = np.array([0.1])
    damper = 0.15 * 0.05 / 0.15 - 0.15
    assert gated.inequalities(inside, n, J, v, dt=DT, dq_prev=np.zeros(6)).h[0] == pytest.approx(damper)
    assert PlannerConfig().retreat_min_acceleration == 0.1


def test_retreat_derate_is_validated():
    for bad in (-0.1, 1.5, float("nan")):
        with pytest.raises(ConfigError, match="retreat_derate"):
            PlannerConfig(retreat_derate=bad)
    with pytest.raises(ConfigError, match="predictive_reach"):
        PlannerConfig(predictive_reach=0.0)
    with pytest.raises(ConfigError, match="retreat_min_acceleration"):
        PlannerConfig(retreat_min_acceleration=-1.0)


# ---------------------------------------------------------------------------------- planner
def _approach(robot, derate: float, speed: float = 1.5, start: float = 0.6, steps: int = 30, **config):
    """A sphere 0.6 m from the end-effector link coming at it at ``speed``, the arm told to
    hold its pose: (true distance, retreat rate n^T J dq of the link's closest point, rows) per step.
    ``config``: further PlannerConfig fields."""
    q = robot.q_home.copy()
    robot.update(q)
    A, B, R = robot.capsule_segments()
    k = len(A) - 1
    p = 0.5 * (A[k] + B[k])
    axis = (B[k] - A[k]) / np.linalg.norm(B[k] - A[k])
    n = np.cross(axis, [0.0, 0.0, 1.0])
    n /= np.linalg.norm(n)
    radius = 0.05
    centre = p + n * (start + R[k] + radius)
    velocity = -speed * n
    planner = vpf_qp.Planner(robot, PlannerConfig(retreat_derate=derate, **config))
    out = []
    for _ in range(steps):
        step = planner.step(q, q, [vpf_qp.Sphere(centre, radius, velocity=velocity)], DT)
        robot.update(q)
        A, B, R = robot.capsule_segments()
        a, b = A[k], B[k]
        s = np.clip((centre - a) @ (b - a) / ((b - a) @ (b - a)), 0.0, 1.0)
        closest = a + s * (b - a)
        gap = float(np.linalg.norm(centre - closest)) - R[k] - radius
        normal = (closest - centre) / np.linalg.norm(closest - centre)
        J = robot.point_jacobians(np.array([k]), closest[None])[0]
        out.append((gap, float(normal @ J @ step.dq), step.info.num_distance_rows, planner.last_problem, step))
        q = robot.integrate(q, step.dq, DT)
        centre = centre + velocity * DT
    return out


def test_a_sphere_at_1_5_m_s_from_0_6_m_starts_the_retreat_before_d_influence(robot):
    d_influence = PlannerConfig().d_influence
    with_bound = _approach(robot, 0.5)
    far = [(gap, rate, rows) for gap, rate, rows, *_ in with_bound if gap > d_influence + 0.05]
    assert len(far) >= 10
    assert all(rows > 0 for _, _, rows in far), "no distance row before d_influence"
    assert far[-1][1] > 0.05, "the link is not moving away before d_influence"
    # Without the bound the arm stands still until the sphere is inside d_influence.
    without = _approach(robot, 0.0)
    assert all(rows == 0 and abs(rate) < 1e-9 for gap, rate, rows, *_ in without if gap > d_influence)
    # And the head start shows: when the sphere has come 0.5 m, the retreating arm is farther from it.
    assert with_bound[16][0] > without[16][0] + 0.02


def test_the_arm_yields_to_a_slow_approach_that_the_hard_rows_let_pass(robot):
    """A sphere at 0.3 m/s from 0.5 m: slow enough that the braking bound does not bind beyond
    d_influence, so without the yield term the arm holds its pose until the damper acts; with
    it (the default) the link it comes at moves away (at about half the sphere's speed here: the
    pose-holding task pulls back with the same weight). The escape look-ahead is off in both: it
    would move the arm on its own, from the sphere predicted 1.2 s ahead (tests/test_escape.py)."""
    d_influence = PlannerConfig().d_influence
    yielding = _approach(robot, 0.5, speed=0.3, start=0.5, steps=40, escape_horizon=0.0)
    still = _approach(robot, 0.5, speed=0.3, start=0.5, steps=40, w_yield=0.0, escape_horizon=0.0)
    far = [i for i, (gap, *_) in enumerate(still) if gap > d_influence + 0.05]
    assert len(far) >= 20
    assert all(abs(still[i][1]) < 1e-6 for i in far), "the hard rows alone already move the arm"
    assert yielding[far[-1]][1] > 0.1, "the link does not yield before d_influence"
    assert yielding[far[-1]][0] > still[far[-1]][0] + 0.05


def test_the_qp_answer_satisfies_every_distance_row(robot):
    """Property over the approach and random sphere placements: whenever the hard problem was
    solved (no slack, no brake), its answer satisfies its rows and bounds."""
    rng = np.random.default_rng(11)
    checked = 0
    for trial in range(6):
        speed = rng.uniform(0.2, 1.0)
        for gap, rate, rows, problem, step in _approach(robot, 0.5, speed=speed, start=rng.uniform(0.25, 0.7), steps=15):
            if problem is None or problem.G is None or step.info.fallback is not None:
                continue
            dq = step.dq
            assert np.all(problem.G @ dq <= problem.h + 1e-6)
            assert np.all(dq >= problem.lb - 1e-9) and np.all(dq <= problem.ub + 1e-9)
            checked += 1
    assert checked > 20


def test_static_obstacles_keep_the_old_reach(robot):
    """Beyond d_influence a static sphere adds no row: the extended reach is for moving ones."""
    q = robot.q_home.copy()
    p = robot.ee_position(q)
    planner = vpf_qp.Planner(robot)
    step = planner.step(q, q, [vpf_qp.Sphere(p + np.array([0.0, 0.0, 0.45]), 0.05)], DT)
    assert step.info.num_distance_rows == 0


def test_retreat_demand_sets_the_ramp_a_row_asks_for_once_the_bound_is_outrun():
    """2 m/s at 0.25 m cannot be cancelled: with retreat_demand the row asks the retreat to grow
    by that share of every joint at its limit, while the bound itself (a slower approach that
    can still be cancelled) keeps counting on retreat_derate."""
    d, n, J, v = _pair(0.3, 2.0)
    rate = n[0] @ J[0]
    best = np.abs(rate) @ DDQ
    dq_prev = 0.1 * np.sign(rate)
    full = LinkDistanceLimit(0.05, 0.2, 0.15, ddq_max=DDQ, retreat_derate=0.5, retreat_demand=1.0)
    assert full.inequalities(d, n, J, v, dt=DT, dq_prev=dq_prev).h[0] == pytest.approx(-(rate @ dq_prev + best * DT))
    # The row stays feasible within the acceleration box: every joint at its limit meets it.
    assert -rate @ (dq_prev + np.sign(rate) * DDQ * DT) <= full.inequalities(d, n, J, v, dt=DT, dq_prev=dq_prev).h[0] + 1e-12
    # Where the bound can be met the demand changes nothing.
    d, n, J, v = _pair(0.6, 0.5)
    assert full.inequalities(d, n, J, v, dt=DT, dq_prev=np.zeros(6)).h[0] == _limit().inequalities(
        d, n, J, v, dt=DT, dq_prev=np.zeros(6)).h[0]


def test_retreat_demand_defaults_to_the_derate_bit_for_bit():
    rng = np.random.default_rng(9)
    explicit = LinkDistanceLimit(0.05, 0.2, 0.15, ddq_max=DDQ, retreat_derate=0.5, retreat_demand=0.5)
    for _ in range(50):
        d, n, J, v = _pair(rng.uniform(0.05, 0.8), rng.uniform(-0.5, 2.5), rng)
        dq_prev = rng.uniform(-0.5, 0.5, size=6)
        a = _limit().inequalities(d, n, J, v, dt=DT, dq_prev=dq_prev).h
        assert np.array_equal(a, explicit.inequalities(d, n, J, v, dt=DT, dq_prev=dq_prev).h)
    assert PlannerConfig().retreat_demand is None


def test_retreat_demand_is_validated():
    for bad in (0.0, -0.5, 1.5, float("nan"), "1"):
        with pytest.raises(ConfigError, match="retreat_demand"):
            PlannerConfig(retreat_demand=bad)
    assert PlannerConfig(retreat_demand=1.0).retreat_demand == 1.0


def test_a_full_retreat_demand_moves_the_arm_away_faster_from_a_sphere_it_cannot_outrun(robot):
    """The 1.5 m/s approach from 0.6 m: once the bound is outrun, the full demand ramps the
    link's retreat up faster than the derated one, and the sphere comes less close."""
    derated = _approach(robot, 0.5, escape_horizon=0.0)
    full = _approach(robot, 0.5, escape_horizon=0.0, retreat_demand=1.0)
    assert all(f[1] > 1.03 * d[1] for f, d in zip(full[10:26], derated[10:26]))
    # Neither keeps d_safe against a sphere this fast, but the full demand is 5 cm better at the closest.
    assert min(gap for gap, *_ in full) > min(gap for gap, *_ in derated) + 0.05
