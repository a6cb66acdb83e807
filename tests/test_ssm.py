"""Speed and separation monitoring (ISO/TS 15066 5.5.4): the protective separation distance,
the speed scale, the stopping bound of a robot point and the controlled stop."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from vpf_qp.errors import ConfigError, InputError
from vpf_qp.ssm import (
    SsmConfig,
    approach_limit,
    controlled_stop,
    human_speed,
    point_braking,
    protective_distance,
    speed_scale,
)

#: Distinct values for every term, so that a term used in the wrong place shows.
CONFIG = SsmConfig(T_r=0.13, C=0.07, Z_d=0.05, Z_r=0.011)
FIXED_TS = dataclasses.replace(CONFIG, T_s=0.3)


def test_defaults():
    c = SsmConfig()
    assert (c.v_h_far, c.v_h_near, c.near_distance) == (1.6, 2.0, 0.5)
    assert (c.T_r, c.T_s, c.C, c.Z_d, c.Z_r) == (0.22, None, 0.0, 0.05, 0.01)
    with pytest.raises(dataclasses.FrozenInstanceError):
        c.T_r = 0.1


def test_each_term_against_hand_computation():
    v_h, v_r, a = 1.2, 0.4, 2.5
    # S_h = v_h (T_r + T_s), T_s = v_r / a; S_r = v_r T_r; S_s = v_r^2 / (2 a)
    S_h = 1.2 * (0.13 + 0.4 / 2.5)
    S_r = 0.4 * 0.13
    S_s = 0.4**2 / (2 * 2.5)
    assert protective_distance(v_h, v_r, CONFIG, a) == pytest.approx(S_h + S_r + S_s + 0.07 + 0.05 + 0.011, abs=1e-15)
    # A fixed, measured stopping time replaces v_r / a in S_h only.
    S_h_fixed = 1.2 * (0.13 + 0.3)
    assert protective_distance(v_h, v_r, FIXED_TS, a) == pytest.approx(S_h_fixed + S_r + S_s + 0.131, abs=1e-15)
    # Robot at rest: the human's travel during the reaction and the margins remain.
    assert protective_distance(v_h, 0.0, CONFIG, a) == pytest.approx(1.2 * 0.13 + 0.131)
    # A point that does not move during the stop (a_stop = inf) has no stopping distance or time.
    assert protective_distance(v_h, v_r, CONFIG, math.inf) == pytest.approx(1.2 * 0.13 + S_r + 0.131)


@pytest.mark.parametrize("config", [CONFIG, FIXED_TS], ids=["derived T_s", "fixed T_s"])
def test_protective_distance_grows_with_each_speed_and_the_reaction_time(config):
    grid = np.linspace(0.0, 2.0, 9)
    by_vh = [protective_distance(v, 0.3, config, 2.0) for v in grid]
    by_vr = [protective_distance(1.6, v, config, 2.0) for v in grid]
    by_tr = [protective_distance(1.6, 0.3, dataclasses.replace(config, T_r=t, T_cycle=0.0), 2.0) for t in grid / 4]
    by_a = [protective_distance(1.6, 0.3, config, a) for a in (0.5, 1.0, 2.0, 4.0)]
    for values in (by_vh, by_vr, by_tr):
        assert np.all(np.diff(values) > 0)
    assert np.all(np.diff(by_a) < 0)  # a harder brake needs less room
    rule = [protective_distance(None, v, config, 2.0) for v in grid]
    assert np.all(np.diff(rule) >= 0)


def test_the_half_metre_switch_of_the_human_speed():
    assert human_speed(0.49, CONFIG) == 2.0
    assert human_speed(0.5, CONFIG) == 1.6 and human_speed(3.0, CONFIG) == 1.6
    # ISO 13855: with 2.0 m/s while that distance is at most 0.5 m ...
    slow = protective_distance(None, 0.05, CONFIG, 2.0)
    assert slow == pytest.approx(protective_distance(2.0, 0.05, CONFIG, 2.0)) and slow <= 0.5
    # ... otherwise with 1.6 m/s ...
    fast = protective_distance(None, 1.0, CONFIG, 2.0)
    assert fast == pytest.approx(protective_distance(1.6, 1.0, CONFIG, 2.0)) and fast > 0.5
    # ... but not below 0.5 m (here S_p is 0.51 m at 2.0 m/s and 0.43 m at 1.6 m/s).
    assert protective_distance(2.0, 0.1, CONFIG, 2.0) > 0.5 > protective_distance(1.6, 0.1, CONFIG, 2.0)
    assert protective_distance(None, 0.1, CONFIG, 2.0) == 0.5


def test_speed_scale_applies_the_rule_of_protective_distance():
    """With v_h=None, s is the largest scale with separation >= protective_distance(None, s v_r)."""
    rng = np.random.default_rng(0)
    inside = 0
    for _ in range(3000):
        separation, v_r, a = rng.uniform(0.0, 1.5), rng.uniform(0.0, 2.0), rng.uniform(0.2, 10.0)
        config = FIXED_TS if rng.random() < 0.5 else CONFIG
        s, _ = speed_scale(separation, v_r, None, config, a)
        if s > 0:
            assert protective_distance(None, s * v_r, config, a) <= separation + 1e-12
        if 0 < s < 1:
            inside += 1
            assert protective_distance(None, min(1.0, s + 1e-9) * v_r, config, a) > separation - 1e-12
            assert protective_distance(None, min(1.0, s * (1 + 1e-3)) * v_r, config, a) > separation
    assert inside > 500


@pytest.mark.parametrize("config", [CONFIG, FIXED_TS], ids=["derived T_s", "fixed T_s"])
@pytest.mark.parametrize("fraction", [0.01, 0.3, 0.7, 0.99])
def test_speed_scale_meets_the_protective_distance_at_the_returned_speed(config, fraction):
    v_h, v_r, a = 1.6, 1.5, 1.5
    stopped, full = protective_distance(v_h, 0.0, config, a), protective_distance(v_h, v_r, config, a)
    separation = stopped + fraction * (full - stopped)
    s, S_p = speed_scale(separation, v_r, v_h, config, a)
    assert 0 < s < 1
    assert S_p == pytest.approx(separation, abs=1e-12)
    assert protective_distance(v_h, s * v_r, config, a) == pytest.approx(separation, abs=1e-12)


def test_speed_scale_is_one_when_far_and_zero_inside_the_minimum():
    s, S_p = speed_scale(2.0, 0.5, 1.6, CONFIG, 2.0)
    assert s == 1.0 and S_p == pytest.approx(protective_distance(1.6, 0.5, CONFIG, 2.0))
    minimum = 1.6 * 0.13 + 0.131  # what a stopped robot still needs
    for separation in (minimum - 1e-9, 0.0, -0.05):
        s, S_p = speed_scale(separation, 0.5, 1.6, CONFIG, 2.0)
        assert s == 0.0 and S_p == pytest.approx(minimum)
    assert speed_scale(minimum + 1e-9, 0.5, 1.6, CONFIG, 2.0)[0] == pytest.approx(0.0, abs=1e-6)
    # A robot at rest is not scaled: any admissible separation gives 1.
    assert speed_scale(minimum + 0.01, 0.0, 1.6, CONFIG, 2.0) == (1.0, pytest.approx(minimum))
    # With the defaults no motion is allowed within 0.5 m (2.0 m/s x 0.22 s + 0.06 m).
    assert speed_scale(0.4999, 0.01, None, SsmConfig(), 2.0)[0] == 0.0
    assert speed_scale(0.5, 0.01, None, SsmConfig(), 2.0)[0] == 1.0


@pytest.mark.parametrize(
    "changes",
    [{"v_h_far": -1.6}, {"T_r": math.nan}, {"T_s": -0.1}, {"C": math.inf}, {"Z_d": "0.05"},
     {"Z_r": True}, {"v_h_near": 1.0}, {"near_distance": -0.5}],
)
def test_bad_parameters_are_rejected(changes):
    with pytest.raises(ConfigError, match=next(iter(changes)).split("_")[0]):
        SsmConfig(**changes)


@pytest.mark.parametrize(
    "call, named",
    [
        (lambda: protective_distance(1.6, -0.1, CONFIG, 2.0), "v_r"),
        (lambda: protective_distance(-1.0, 0.1, CONFIG, 2.0), "v_h"),
        (lambda: protective_distance(1.6, 0.1, CONFIG, 0.0), "a_stop"),
        (lambda: protective_distance(1.6, 0.1, CONFIG, math.nan), "a_stop"),
        (lambda: protective_distance(1.6, 0.1, {"T_r": 0.1}, 2.0), "config"),
        (lambda: speed_scale(math.nan, 0.1, None, CONFIG, 2.0), "separation"),
        (lambda: speed_scale(1.0, math.inf, None, CONFIG, 2.0), "v_r"),
        (lambda: speed_scale(1.0, 0.1, "fast", CONFIG, 2.0), "v_h"),
        (lambda: speed_scale(1.0, 0.1, None, CONFIG, -1.0), "a_stop"),
    ],
)
def test_bad_arguments_are_rejected(call, named):
    with pytest.raises(InputError, match=named):
        call()


# --- the stopping bound and the controlled stop -------------------------------------------------


@pytest.mark.parametrize("config", [CONFIG, FIXED_TS, SsmConfig()], ids=["derived T_s", "fixed T_s", "defaults"])
def test_approach_limit_is_the_speed_whose_protective_distance_is_the_separation(config):
    """Under the controlled stop of a command that lasts ``stop``, a point approaching at v
    decelerates at v / stop (point_braking): approach_limit is the v with S_p(v) = separation."""
    rng = np.random.default_rng(3)
    separation = rng.uniform(-0.1, 2.0, 1500)
    stop = rng.uniform(0.0, 1.5, 1500)
    limit = np.array([approach_limit(separation[i : i + 1], stop[i], config)[0] for i in range(separation.size)])
    one_stop = approach_limit(separation, 0.4, config)  # vectorised over the pairs of one command
    assert np.array_equal(one_stop, [approach_limit(separation[i : i + 1], 0.4, config)[0] for i in range(separation.size)])
    moving = limit > 0
    assert 300 < moving.sum() < separation.size
    for d, t, v in zip(separation[moving], stop[moving], limit[moving]):
        assert protective_distance(None, v, config, v / t if t > 0 else math.inf) == pytest.approx(d, abs=1e-12)
        assert protective_distance(None, v * 1.001, config, v / t if t > 0 else math.inf) > d
    # Where the limit is 0, even the slowest approach under that stop needs more than there is.
    for d, t in zip(separation[~moving], stop[~moving]):
        v = 1e-9
        assert protective_distance(None, v, config, v / t if t > 0 else math.inf) >= d - 1e-9


def test_point_braking_of_a_single_joint_is_its_lever_times_its_limit():
    J = np.zeros((3, 3))
    J[:, 1] = [0.0, 0.4, 0.3]  # 0.5 m lever
    speed, a_stop = point_braking(J, np.array([0.0, -1.2, 0.0]), np.array([1.0, 3.0, 1.0]))
    assert speed == pytest.approx(0.6)
    assert a_stop == pytest.approx(0.5 * 3.0)


def test_point_braking_bounds_the_controlled_stop_and_keeps_its_scale():
    rng = np.random.default_rng(1)
    ddq_max, dt = np.array([2.0, 2.0, 3.0, 4.0, 5.0, 5.0]), 0.01
    for _ in range(50):
        J, dq = rng.normal(0.0, 0.3, (3, 6)), rng.uniform(-1.5, 1.5, 6)
        speed, a_stop = point_braking(J, dq, ddq_max)
        assert point_braking(J, 0.37 * dq, ddq_max) == (pytest.approx(0.37 * speed), pytest.approx(a_stop))
        # Simulate the stop with the Jacobian held: the point's travel and the stop's duration.
        travelled, elapsed, command = np.zeros(3), 0.0, dq
        while np.any(command):
            nxt = controlled_stop(command, ddq_max, dt)
            assert np.all(np.abs(nxt - command) <= ddq_max * dt + 1e-12)  # within the limits
            assert np.all(nxt * command >= 0)  # slows down, never reverses
            command = nxt
            travelled += J @ command * dt
            elapsed += dt
        bound = speed**2 / (2 * a_stop)
        assert np.linalg.norm(travelled) <= bound + 1e-12
        assert np.linalg.norm(travelled) >= bound - speed * dt  # and the bound is tight
        assert elapsed <= speed / a_stop + dt
        # The stop keeps the direction of the motion: the point travels along J dq.
        np.testing.assert_allclose(np.cross(travelled, J @ dq), 0.0, atol=1e-12)


def test_point_braking_of_a_point_at_rest():
    J = np.array([[1.0, -1.0], [0.0, 0.0], [0.0, 0.0]])
    assert point_braking(J, np.zeros(2), 2.0) == (0.0, math.inf)
    # Joints moving against each other: the point stays put through the whole controlled stop.
    assert point_braking(J, np.array([0.5, 0.5]), 2.0) == (0.0, math.inf)
    assert np.allclose(J @ controlled_stop(np.array([0.5, 0.5]), np.array([1.0, 3.0]), 0.01), 0.0)


def test_controlled_stop_reaches_rest_and_validates():
    assert np.array_equal(controlled_stop(np.array([0.01, -0.015]), 2.0, 0.01), [0.0, 0.0])
    np.testing.assert_allclose(controlled_stop(np.array([1.0, -0.5]), np.array([2.0, 2.0]), 0.1), [0.8, -0.4])
    with pytest.raises(InputError, match="ddq_max"):
        controlled_stop(np.ones(2), np.array([1.0, 0.0]), 0.01)
    with pytest.raises(InputError, match="ddq_max"):
        controlled_stop(np.ones(2), np.ones(3), 0.01)
    with pytest.raises(InputError, match="dt"):
        controlled_stop(np.ones(2), 2.0, 0.0)
    with pytest.raises(InputError, match="dq"):
        point_braking(np.ones((3, 2)), np.ones(3), 2.0)
    with pytest.raises(InputError, match="J_point"):
        point_braking(np.ones((6, 2)), np.ones(2), 2.0)


# ---------------------------------------------------------------------- the control period
def test_the_reaction_time_counts_the_actual_control_period():
    from vpf_qp.ssm import for_period, reaction_time

    c = SsmConfig()
    assert c.T_cycle == 0.01
    assert reaction_time(c, 0.01) == pytest.approx(0.22)
    assert reaction_time(c, 0.02) == pytest.approx(0.23)  # a 50 Hz command is held twice as long
    assert reaction_time(c, 0.001) == pytest.approx(0.211)
    at_50 = for_period(c, 0.02)
    assert (at_50.T_r, at_50.T_cycle) == (pytest.approx(0.23), 0.02)
    assert for_period(at_50, 0.02) == at_50 and for_period(c, 0.01) == c  # idempotent (cached: equal, maybe not the same object)
    # S_p of a robot at rest grows by v_h times the longer hold.
    assert protective_distance(2.0, 0.0, at_50, math.inf) - protective_distance(2.0, 0.0, c, math.inf) == pytest.approx(0.02)
    with pytest.raises(InputError, match="dt"):
        reaction_time(c, 0.0)


def test_a_cycle_longer_than_the_reaction_time_is_refused():
    with pytest.raises(ConfigError, match="T_cycle"):
        SsmConfig(T_r=0.005)
    with pytest.raises(ConfigError, match="T_cycle"):
        SsmConfig(T_cycle=-0.01)


def test_the_planner_uses_its_own_period_in_the_protective_distance():
    import vpf_qp
    from vpf_qp.robots import load_robot

    robot = load_robot("mico2")
    q = robot.q_home.copy()
    p = robot.ee_position(q)
    # A person held still 0.8 m beside the end effector: the arm is at rest, so S_p = v_h T_r + Z_d + Z_r.
    base = p + np.array([0.0, 0.8, 0.0])
    person = vpf_qp.HumanArm(shoulder=base + [0.3, 0.2, 0.2], elbow=base + [0.15, 0.1, 0.0], wrist=base, hand=base + [-0.08, 0.0, 0.0])
    for dt, T_r in ((0.01, 0.22), (0.02, 0.23), (0.004, 0.214)):
        info = vpf_qp.Planner(robot, ssm=SsmConfig()).step(q, q, [person], dt).info
        v_h = human_speed(info.separation, SsmConfig())
        assert info.protective_distance == pytest.approx(v_h * T_r + 0.05 + 0.01), dt


def test_a_reaction_time_shorter_than_the_tracker_timeout_is_refused():
    import vpf_qp
    from vpf_qp.robots import load_robot
    from vpf_qp.tracking import SkeletonTracker, TrackerConfig

    robot = load_robot("mico2")
    with pytest.raises(ConfigError, match="timeout"):
        vpf_qp.Planner(robot, tracker=SkeletonTracker(TrackerConfig(timeout=0.3)), ssm=SsmConfig())
    with pytest.raises(ConfigError, match="timeout"):
        vpf_qp.Planner(robot, tracker=SkeletonTracker(), ssm=SsmConfig(T_r=0.15))
    vpf_qp.Planner(robot, tracker=SkeletonTracker(TrackerConfig(timeout=0.3)), ssm=SsmConfig(T_r=0.32))
