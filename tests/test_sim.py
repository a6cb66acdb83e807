"""Closed-loop runs of the paper's scenarios with the real planner, judged by vpf_qp.metrics."""

from __future__ import annotations

import numpy as np
import pytest

from vpf_qp import InputError
from vpf_qp.planner import Planner
from vpf_qp import scenarios
from vpf_qp.metrics import evaluate
from vpf_qp.robots import load_robot
from vpf_qp.sim import SPEED_TOLERANCE, simulate

ROBOT = load_robot("mico2")


def run(name: str, field: str | None = None, oscillation: str | None = None, **kwargs):
    sc = scenarios.load(name, robot=ROBOT)
    options = sc.planner_options
    options.update({k: v for k, v in (("field", field), ("oscillation", oscillation)) if v is not None})
    planner = Planner(ROBOT, sc.config(), **options)
    tr = simulate(ROBOT, planner, sc, **kwargs)
    return sc, tr, evaluate(tr, sc.config(), ROBOT)


@pytest.fixture(scope="module")
def free():
    return run("free")


def test_free_arrives_straight_and_smooth(free):
    sc, tr, m = free
    assert m.arrived, m
    n = len(tr)
    assert tr.q.shape == (n, 6) and tr.dq.shape == (n, 6) and tr.ee.shape == (n, 3)
    assert tr.obstacle_a.shape == (n, 0, 3) and np.all(np.isinf(tr.min_distance))
    np.testing.assert_allclose(tr.t, np.arange(n) * sc.dt)
    # Slow-fast-slow: every joint starts and ends near rest (Figure 6c: "zero at the beginning
    # and the end points, and no impact").
    assert m.start_joint_speed < 0.02 and m.end_joint_speed <= SPEED_TOLERANCE
    assert m.start_speed < 0.005 and m.end_speed < 0.005  # m/s, against a 0.0525 m/s plateau
    assert np.max(np.linalg.norm(tr.ee_velocity, axis=1)) == pytest.approx(sc.config().v_top, rel=0.05)
    # No velocity step above 0.005 rad/s per 10 ms cycle (0.5 rad/s^2), a quarter of ddq_max.
    assert m.peak_joint_velocity_step < 0.005
    # Straight Cartesian path: within 3 mm of the chord, and ends at the goal.
    assert m.path_deviation_max < 0.003
    assert sc.path.distance(tr.ee).max() < 0.003
    assert np.linalg.norm(tr.ee[-1] - sc.goal_pose.translation) <= sc.config().goal_tolerance
    assert m.position_limit_violations == 0 and m.velocity_limit_violations == 0
    assert m.approach_reversals == 0 and m.field_entries == 0


@pytest.mark.parametrize("field", ["traditional", "improved"])
def test_oscillation_appears_without_handling(free, field):
    """Section 3.1.2's premise, reproduced by the simulator: near an obstacle beside the path,
    both fields oscillate when nothing handles it (Figures 7 and 8)."""
    _, _, m_free = free
    sc, tr, m = run("oscillation", field=field, oscillation="none")
    print(f"\noscillation/{field}/pinv:", m.as_dict())
    assert m.collisions == 0
    assert m.field_entries >= 1
    # The distance to the obstacle swings back and forth inside the field, the repulsion
    # switches on repeatedly, and the joints reverse far more often than in free motion
    # (which has 12 reversals over 3.6x as many steps).
    assert m.approach_reversals >= 4
    assert m.repulsion_onsets >= 3
    assert m.joint_reversals >= 4 * m_free.joint_reversals
    assert tr.obstacle_a.shape == (len(tr), 1, 3)
    np.testing.assert_allclose(tr.obstacle_a, tr.obstacle_b)  # a sphere


def run_with(name: str, field: str, oscillation: str, **overrides):
    sc = scenarios.load(name, robot=ROBOT)
    options = {**sc.planner_options, "field": field, "oscillation": oscillation}
    config = sc.config().replace(**overrides)
    tr = simulate(ROBOT, Planner(ROBOT, config, **options), sc)
    return tr, evaluate(tr, config, ROBOT)


def test_figure9_oscillation_disappears_through_a_truncated_pinv():
    """Figure 9 on the `oscillation` scenario, through the paper's pseudo-inverse read as a
    truncated SVD (singular values <= 0.01 m/rad dropped): the improved field with the virtual
    target arrives with no field re-entry, while the traditional field through the same
    resolver re-enters again and again (Figure 7). Through the literal pseudo-inverse the
    improved field re-enters 3 times: the Mico2's wrist passes a singularity (s_min 0.002
    m/rad) and single steps of 6-12 rad/s kick the hand 0.5-1.6 cm out of the field, which the
    monitor's 2 cm hysteresis does not count, so no detour starts (docs/table1.md)."""
    tr, m = run_with("oscillation", "improved", "virtual_target", pinv_cutoff=0.01)
    print("\nimproved + VT, tsvd:", m.as_dict())
    assert m.arrived and m.collisions == 0
    assert m.field_reentries == 0
    assert np.abs(tr.dq).max() < 2.0  # no singular kick (literal: 8 rad/s)
    _, trad = run_with("oscillation", "traditional", "none", pinv_cutoff=0.01)
    assert trad.field_reentries >= 5
    _, literal = run_with("oscillation", "improved", "virtual_target")
    assert literal.field_reentries >= 2 and literal.arrived


def test_virtual_target_cures_the_traditional_fields_boundary_chatter():
    """Through the truncated pinv the traditional field rides the field's edge on the
    `oscillation` scenario (exits of 0-4 mm beyond d_f, 11 re-entries): the paper's local
    oscillation. The monitor's default 2 cm hysteresis never sees it leave; with a 1 mm
    hysteresis the virtual target starts one detour that leads the hand out of the field and
    to G, and the re-entries and approach reversals drop while the arm arrives sooner."""
    tr0, without = run_with("oscillation", "traditional", "none", pinv_cutoff=0.01)
    tr1, default = run_with("oscillation", "traditional", "virtual_target", pinv_cutoff=0.01)
    assert not np.any(tr1.mode == "detour")  # 2 cm: no exit is deep enough to count
    tr, m = run_with("oscillation", "traditional", "virtual_target", pinv_cutoff=0.01, oscillation_hysteresis=0.001)
    print("\ntraditional, tsvd:", without.as_dict(), "\n  + VT (1 mm):", m.as_dict())
    detour = tr.mode == "detour"
    assert detour.any() and m.arrived and m.collisions == 0
    assert tr.min_distance[detour].max() > 0.15 + 0.05  # out of the field, beyond r_s
    assert m.field_reentries <= without.field_reentries / 2
    assert m.approach_reversals < without.approach_reversals / 2
    assert m.time_to_goal < without.time_to_goal


def test_human_arm_runs_to_completion():
    sc, tr, m = run("human_arm")
    print("\nhuman_arm (scenario options):", sc.planner_options, m.as_dict())
    assert tr.stop_reason in ("goal", "timeout")
    assert m.collisions == 0
    assert tr.obstacle_a.shape == (len(tr), 3, 3)  # upper arm, forearm, hand
    assert np.ptp(tr.obstacle_a[:, 2], axis=0).max() > 0.1  # the hand moved
    assert np.all(np.isfinite(tr.dq))


@pytest.mark.parametrize("name", ["free", "oscillation", "human_arm"])
def test_our_method_arrives_in_each_of_the_papers_scenarios(name):
    """Table 1's 'ours' row on the built-ins: the default QP with the virtual target reaches the
    goal, never below d_safe. (The human arm's slow approach must not make the arm give way for
    so long that it times out: the yield term's time-to-contact horizon.)"""
    sc = scenarios.load(name, robot=ROBOT)
    planner = Planner(ROBOT, sc.config(), oscillation="virtual_target")
    tr = simulate(ROBOT, planner, sc)
    assert tr.stop_reason == "goal", f"{name}: {tr.stop_reason} at {tr.t[-1]:.1f} s"
    assert np.min(tr.min_distance) >= sc.config().d_safe


def test_stops_at_a_collision_and_at_the_time_limit(tmp_path):
    sc = scenarios.load("free", robot=ROBOT)
    ee = ROBOT.ee_position(sc.q_start)
    text = open(sc.source).read().split("[planner]")[0]
    text += f"\n[[obstacles]]\ntype = \"sphere\"\nradius = 0.05\ncenter = {ee.tolist()}\n"
    path = tmp_path / "hit.toml"
    path.write_text(text)
    hit = scenarios.load(path, robot=ROBOT)
    tr = simulate(ROBOT, Planner(ROBOT, hit.config(), solver="pinv"), hit)
    assert tr.stop_reason == "collision" and len(tr) == 1 and tr.min_distance[0] < 0
    tr = simulate(ROBOT, Planner(ROBOT, sc.config(), solver="pinv"), sc, duration=0.5, dt=0.1)
    assert tr.stop_reason == "timeout" and len(tr) == 6 and tr.dt == 0.1
    calls = []
    simulate(ROBOT, Planner(ROBOT, sc.config(), solver="pinv"), sc, duration=0.2, dt=0.1,
             progress=lambda t, d: calls.append((t, d)))
    assert calls == [(0.0, 0.2), (0.1, 0.2), pytest.approx((0.2, 0.2))]


def test_refuses_a_scenario_for_another_robot():
    sc = scenarios.load("free", robot=ROBOT)
    other = load_robot("jaco2")
    with pytest.raises(InputError, match="mico2"):
        simulate(other, Planner(other, solver="pinv"), sc)
