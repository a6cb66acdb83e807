"""The Monte Carlo safety suite (benchmarks/safety.py), 500 seeded short scenarios, QP + SSM.

Short scenarios: the person sets off within 1.5 s and the run ends 1 s after its approach
(arrival is not asserted here; benchmarks/safety.py measures it). 440 on mico2 and 20
on each other robot, on two worker processes.
"""

import dataclasses
import multiprocessing
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import safety  # noqa: E402

from vpf_qp.config import PlannerConfig  # noqa: E402
from vpf_qp.distance import capsule_distances  # noqa: E402
from vpf_qp.robots import load_robot  # noqa: E402
from vpf_qp.suites import random_human_arm  # noqa: E402

SCENARIOS = [("mico2", seed) for seed in range(440)] + [
    (robot, seed) for robot in ("jaco2", "panda", "ur5") for seed in range(20)
]


@pytest.fixture(scope="module")
def runs() -> list[safety.Run]:
    tasks = [(robot, seed, ("qp_ssm",), True) for robot, seed in SCENARIOS]
    with multiprocessing.get_context("fork").Pool(2) as pool:
        return [run for result in pool.imap_unordered(safety.evaluate, tasks, chunksize=4) for run in result]


def test_the_suite_ran_every_scenario(runs):
    assert len(runs) == 500
    assert {(r.robot, r.seed) for r in runs} == set(SCENARIOS)


def test_commands_are_finite_and_within_the_acceleration_limits(runs):
    assert all(r.finite for r in runs), [(r.robot, r.seed) for r in runs if not r.finite]
    worst = max(runs, key=lambda r: r.accel_excess)
    assert worst.accel_excess <= safety.LIMIT_TOLERANCE, (worst.robot, worst.seed, worst.accel_excess)


def test_some_scenarios_are_classified_unsurvivable(runs):
    lost = [r for r in runs if not r.survivable]
    assert lost, "the survivability rule never fired: the classification is not exercised"
    assert len(lost) < len(runs) / 2
    causal = [r for r in runs if not r.causal_survivable]
    assert causal, "the causal rule never fired"
    assert len(causal) < len(runs) / 2
    assert {(r.robot, r.seed) for r in causal} - {(r.robot, r.seed) for r in lost}, \
        "the later reaction of the causal rule never lost a run the clairvoyant one survives"
    assert all(r.min_distance < PlannerConfig().d_safe for r in lost + causal)  # what a proof says must happen


@pytest.mark.parametrize("robot_name", ["mico2", "jaco2", "panda", "ur5"])
def test_the_proof_moves_link_points_exactly_as_the_kinematics(robot_name):
    """ArmReach's product of exponentials about the axes at q is the robot's forward kinematics."""
    robot = load_robot(robot_name)
    rng = np.random.default_rng(1)
    q = robot.q_home + rng.uniform(-0.3, 0.3, robot.nv)
    reach = safety.ArmReach.at(robot, q)
    rows = np.arange(len(reach.points))
    s = np.linspace(0.0, 1.0, len(rows) // robot.num_capsules)
    for _ in range(20):
        delta = rng.uniform(-2.0, 2.0, robot.nv)
        robot.update(q + delta, check=False)
        A, B, _ = robot.capsule_segments()
        truth = (A[:, None] + s[None, :, None] * (B - A)[:, None]).reshape(-1, 3)
        moved = reach.moved(rows, np.tile(delta, (len(rows), 1)))
        assert np.abs(moved - truth).max() < 1e-12
        # the Lipschitz bound the proof relies on: each joint moves a point by at most its lever
        assert np.all(np.linalg.norm(moved - reach.points, axis=1) <= reach.levers * (reach.moved_by @ np.abs(delta)) + 1e-9)


def test_joint_reach_is_the_range_of_the_extreme_command_sequences():
    """The interval of a joint's offsets after n ticks is spanned by accelerating (or braking)
    at the limit every tick, capped at the speed limit; random admissible sequences stay inside."""
    rng = np.random.default_rng(2)
    ddq, dq_max, dt = np.array([2.0, 2.0]), np.array([1.0, 1.0]), safety.DT
    dq0 = np.array([0.7, -1.0])
    low, high = safety.joint_reach(60, dq0, ddq, dq_max, dt)
    for _ in range(200):
        v, x = dq0.copy(), np.zeros(2)
        for k in range(1, 61):
            v = np.clip(v + rng.uniform(-1.0, 1.0, 2) * ddq * dt, -dq_max, dq_max)
            x = x + v * dt
            assert np.all(low[k] - 1e-12 <= x) and np.all(x <= high[k] + 1e-12)
    v = dq0.copy(); x = np.zeros(2)
    for k in range(1, 61):  # full acceleration: the upper end
        v = np.minimum(v + ddq * dt, dq_max)
        x = x + v * dt
    assert np.allclose(x, high[60], atol=1e-4)  # LIMIT_TOLERANCE per tick is the only difference


def test_the_box_proof_never_names_a_point_with_an_escape():
    """Branch and bound over random boxes and arm placements: whenever it names a point, no
    sampled configuration of the box takes that point out of the breach region."""
    robot = load_robot("panda")
    rng = np.random.default_rng(3)
    reach = safety.ArmReach.at(robot, robot.q_home)
    limit = reach.radii[:, None] + safety.ARM_RADII[None] + 0.05
    proofs = 0
    for _ in range(60):
        k = int(rng.integers(len(reach.points)))
        centre = reach.points[k] + rng.normal(0.0, 0.05, 3)
        a = centre + rng.normal(0.0, 0.1, (3, 3))
        b = a + rng.normal(0.0, 0.15, (3, 3))
        width = rng.uniform(0.0, 0.4, robot.nv)
        low, high = -width * rng.uniform(0, 1, robot.nv), width * rng.uniform(0, 1, robot.nv)
        named = safety._box_proof(reach, np.arange(len(reach.points)), low, high, a, b, limit)
        if named is None:
            continue
        proofs += 1
        delta = rng.uniform(low, high, (2000, robot.nv))
        assert np.all(safety._gap(reach, np.full(2000, named), delta, a, b, limit) < 0.0)
    assert proofs >= 5, "the random boxes never gave a proof: the test exercises nothing"


def _replayed_distance(robot, case, q, dq0, escape) -> float:
    """The least true distance (m) along ``escape`` from (q, dq0), replayed through the robot's
    own kinematics (not the product of exponentials the search uses); asserts every joint limit."""
    ddq, dt = PlannerConfig().ddq_limits(robot.nv), safety.DT
    worst, previous = np.inf, dq0
    for i in range(len(escape.commands) + 1):
        robot.update(q, check=False)
        A, B, R = robot.capsule_segments()
        joints = case.joints((escape.tick + i) * dt)
        worst = min(worst, float(capsule_distances(A, B, R, safety._arm_set(joints), check=False).distance.min()))
        if i == len(escape.commands):
            return worst
        command = escape.commands[i]
        assert np.all(np.abs(command - previous) <= ddq * dt + 1e-12)
        assert np.all(np.abs(command) <= robot.dq_max + 1e-12)
        q, previous = robot.integrate(q, command, dt), command
        assert np.all(q >= robot.q_lower) and np.all(q <= robot.q_upper)
    return worst


@pytest.mark.parametrize("robot_name, seeds", [("mico2", 18), ("panda", 12)])
def test_an_escape_keeps_d_safe_and_the_limits_and_never_meets_a_proof(robot_name, seeds):
    """From the start pose at rest, at the first frame that shows the motion: every escape the
    search returns keeps every joint limit and d_safe when replayed through the kinematics (its
    margin is what the replay measures), and no state has both an escape and a certain breach
    (either would refute the other). Some escapes must be needed: holding still breaches."""
    robot = load_robot(robot_name)
    d_safe, dt = PlannerConfig().d_safe, safety.DT
    escapes = needed = proofs = 0
    for seed in range(seeds):
        case = safety.draw_case(robot, seed, short=True)
        tick, last = safety.reaction_tick(safety.seen_at(case), dt), case.last_tick(dt)
        q0, dq0 = case.q_start, np.zeros(robot.nv)
        escape = safety.find_escape(robot, case, q0, dq0, tick, last, d_safe)
        proof = safety.certain_breach(robot, case, q0, dq0, tick, last, d_safe)
        assert escape is None or proof is None, (seed, proof)
        proofs += proof is not None
        if escape is None:
            continue
        escapes += 1
        assert _replayed_distance(robot, case, q0, dq0, escape) == pytest.approx(d_safe + escape.margin, abs=1e-9)
        assert escape.margin >= 0.0
        still = safety.Escape(tick, np.zeros((last - tick, robot.nv)), 0.0)
        needed += _replayed_distance(robot, case, q0, dq0, still) < d_safe
    assert needed >= 2 and proofs >= 2, (escapes, needed, proofs)


@pytest.mark.parametrize("robot_name", ["mico2", "panda"])
def test_every_run_called_lost_went_below_d_safe(robot_name):
    """The proof judged on every run, not only the breached ones: a certain breach that the run
    did not show would be a wrong proof. Short scenarios, a QP and a pinv controller."""
    robot = load_robot(robot_name)
    d_safe = PlannerConfig().d_safe
    judged = []
    for method in ("qp_ssm", "pinv"):
        planner = safety.make_planner(robot, method)
        for seed in range(10):
            case = safety.draw_case(robot, seed, short=True)
            judged.append(safety.run_case(robot, planner, case, method, judge="all"))
    lost = [r for r in judged if not (r.survivable and r.causal_survivable)]
    assert all(r.min_distance < d_safe for r in lost), [(r.method, r.seed, r.min_distance) for r in lost if r.min_distance >= d_safe]
    assert lost and len(lost) < len(judged), "the rule named none or all: not exercised"


def test_the_proof_starts_from_the_runs_own_state():
    """jaco2 78: the arm had moved 0.2 rad towards its goal when the first frame showing the
    reach arrived, and kept d_safe; a proof from the start pose at rest calls it lost."""
    robot = load_robot("jaco2")
    case = safety.draw_case(robot, 78)
    run = safety.run_case(robot, safety.make_planner(robot, "qp_ssm"), case, "qp_ssm", judge="all")
    assert run.min_distance >= PlannerConfig().d_safe
    assert run.survivable and run.causal_survivable
    assert run.moved_at_onset > 0.02
    at_rest = safety.certain_breach(robot, case, case.q_start, np.zeros(robot.nv), safety.reaction_tick(safety.seen_at(case)),
                                    run.steps, PlannerConfig().d_safe)
    assert at_rest is not None


@pytest.mark.xfail(
    strict=True,
    reason="known gap (docs/safety_results.md): fast hands at arms that SSM has halted breach d_safe by a "
    "few millimetres where an admissible escape existed from the state the arm was in when the motion "
    "became visible (an escape that knows where the hand will go)",
)
def test_no_collision_or_breach_where_an_escape_is_shown(runs):
    member = safety.SETS["causal", "escape"][1]
    bad = [(r.robot, r.seed, r.kind, round(r.min_distance, 3)) for r in runs if member(r) and r.breach]
    assert not bad, bad


@pytest.mark.xfail(
    strict=True,
    reason="known gap (docs/safety_results.md): fast hands come within 5-22 mm of the arm (d_safe 50 mm) where an escape still "
    "existed from the state the arm was in when a 4-sigma detector could first see the motion",
)
def test_no_collision_or_breach_where_an_escape_is_shown_after_the_detection(runs):
    member = safety.SETS["detected", "escape"][1]
    bad = [(r.robot, r.seed, r.kind, round(r.min_distance, 3)) for r in runs if member(r) and r.breach]
    assert not bad, bad


def test_the_detection_rule_narrows_the_causal_one(runs):
    """An escape after the detection is asked only of runs with a causal one, and every run that
    kept d_safe has both; some causal escapes are gone by the detection (the rule is exercised)."""
    d_safe = PlannerConfig().d_safe
    assert all(r.detected_escape in (True, False) for r in runs)
    assert all(r.causal_escape for r in runs if r.detected_escape)
    assert all(r.detected_escape for r in runs if r.min_distance >= d_safe)
    lost = [r for r in runs if safety.SETS["detected", "lost"][1](r)]
    assert lost and all(r.min_distance < d_safe for r in lost)


@pytest.mark.parametrize("rule, name, share, deepest", [
    ("causal", "escape", 0.025, -0.01), ("detected", "escape", 0.015, 0.0), ("clairvoyant", "survivable", 0.09, -0.02),
])
def test_the_breaches_on_survivable_scenarios_do_not_grow(runs, rule, name, share, deepest):
    """The regression guard while the gaps above are open (docs/safety_results.md). Measured: 7
    breaches and 2 collisions (4 mm deep) in the 371 runs with a causal escape shown (1.9 %); 18
    runs undecided, 15 of them breached; 4 breaches and no collision (closest 5 mm) in the 368
    runs with an escape after the detection (1.1 %); 28 breaches and 20 collisions in the 395
    clairvoyantly survivable runs (7.1 %), the deepest penetration 1.8 cm. A change that breaches
    more often or deeper fails here."""
    member = safety.SETS[rule, name][1]
    chosen = [r for r in runs if member(r)]
    breached = [(r.robot, r.seed) for r in chosen if r.breach]
    assert len(breached) <= share * len(chosen), breached
    assert min(r.min_distance for r in chosen) > deepest, [(r.robot, r.seed) for r in chosen if r.collision]


def test_most_runs_are_decided(runs):
    """The proof and the escape search between them settle all but a few of the runs."""
    undecided = [r for r in runs if safety.verdict(r) == "undecided"]
    assert len(undecided) <= 0.08 * len(runs), len(undecided)


def test_the_arm_approach_is_measured_exactly_where_a_run_went_below_d_safe(runs):
    d_safe = PlannerConfig().d_safe
    inside = [r for r in runs if r.min_distance < d_safe]
    assert inside and all(r.arm_approach is not None and np.isfinite(r.arm_approach) for r in inside)
    assert all(r.arm_approach is None for r in runs if r.min_distance >= d_safe)


def test_the_arm_approach_is_the_arms_own_share_of_the_closing():
    """mico2 257, a lunge, with the arm held at rest: the person closes the gap, the measure
    says the arm did not (0 exactly). Driven at 0.05 rad/s a joint, the arm moves, and the measure
    stays within what the joints can do (a link point within 1 m of every axis), far below the
    1.8 m/s hand's share."""
    robot = load_robot("mico2")
    case = safety.draw_case(robot, 257, short=True)
    planner = safety.make_planner(robot, "qp_ssm")
    step = planner.step
    planner.step = lambda *args, **kwargs: dataclasses.replace(step(*args, **kwargs), dq=np.zeros(robot.nv))
    still = safety.run_case(robot, planner, case, "qp_ssm", judge="none")
    assert still.min_distance < PlannerConfig().d_safe and still.arm_approach == 0.0
    driven = np.full(robot.nv, 0.05)
    planner.step = lambda *args, **kwargs: dataclasses.replace(step(*args, **kwargs), dq=driven)
    moving = safety.run_case(robot, planner, case, "qp_ssm", judge="none")
    assert case.peak_speed > 1.5 and moving.min_distance < PlannerConfig().d_safe
    assert 0.0 < abs(moving.arm_approach) <= 1.0 * np.abs(driven).sum()


def test_ssm_closing_counts_the_arm_closing_inside_the_protective_distance_of_its_speed():
    """mico2 3, a slow reach to 0.11 m of the arm: the paper's pseudo-inverse, which knows no
    SSM, keeps driving at the person inside S_p; QP + SSM does not, and an arm held at rest
    (the person closing on it, mico2 257) never counts."""
    robot = load_robot("mico2")
    case = safety.draw_case(robot, 3, short=True)
    runs = {m: safety.run_case(robot, safety.make_planner(robot, m), case, m, judge="none") for m in ("pinv", "qp_ssm")}
    assert runs["pinv"].ssm_closing > 10 and runs["qp_ssm"].ssm_closing == 0
    lunge = safety.draw_case(robot, 257, short=True)
    planner = safety.make_planner(robot, "qp_ssm")
    step = planner.step
    planner.step = lambda *args, **kwargs: dataclasses.replace(step(*args, **kwargs), dq=np.zeros(robot.nv))
    still = safety.run_case(robot, planner, lunge, "qp_ssm", judge="none")
    assert still.min_distance < 0.0 and still.ssm_closing == 0


def test_a_run_given_the_later_allowance_arrives_and_keeps_its_measures():
    """mico2 264, a fast reach that pushed the arm back, ended 6 mm from its goal when its
    allowance (built on the reach from its start) ran out. Continued for the reach from where
    the person left it, it arrives; every measure of the run itself stays as it was."""
    robot = load_robot("mico2")
    planner = safety.make_planner(robot, "qp_ssm")
    case = safety.draw_case(robot, 264)
    run = safety.run_case(robot, planner, case, "qp_ssm", judge="none")
    later = safety.run_case(robot, planner, case, "qp_ssm", judge="none", late=True)
    assert not run.arrived and run.goal_distance < safety.NEAR_GOAL and run.late_arrival is None
    assert case.duration < later.late_arrival < np.inf
    assert safety._disagreement(run, dataclasses.replace(later, late_arrival=None)) is None


def test_ssm_never_lets_the_task_move_inside_the_protective_distance(runs):
    assert all(r.ssm_violations == 0 for r in runs), [(r.robot, r.seed) for r in runs if r.ssm_violations]


@pytest.mark.xfail(strict=True, reason="by design (docs/safety.md step 4): the default planner evades a person inside "
                   "S_p rather than stand (w_ssm_hold = 0), and the retreat of one point brings another closer: the command "
                   "closes on the true arm inside the S_p of its own closing speed in about a fifth of the runs")
def test_no_command_closes_on_the_person_inside_the_protective_distance_of_its_speed(runs):
    assert all(r.ssm_closing == 0 for r in runs), [(r.robot, r.seed) for r in runs if r.ssm_closing]


def test_a_dropped_stream_stops_the_arm_and_it_resumes(tmp_path):
    path = tmp_path / "protective_stop.png"
    gap = (2.0, 3.0)
    record = safety.protective_stop_figure(path, gap=gap)
    assert path.stat().st_size > 10_000
    t = np.array(record.t)
    stop = np.array([m == "protective_stop" for m in record.mode])
    during = stop[(t > gap[0] + 0.2 + 0.1) & (t < gap[1])]  # timeout + the latest delivery
    assert during.all(), "no protective stop while the stream was down"
    speed = np.array(record.speed)
    assert speed[(t > gap[1] - 0.05) & (t < gap[1])].max() == 0.0, "not at rest before the stream came back"
    assert not stop[t > gap[1] + 0.2].any(), "never resumed after fresh frames came back"
    assert min(record.distance) > PlannerConfig().d_safe


def test_a_run_allows_the_time_the_reach_takes_without_a_person():
    """The time allowance is the reach alone plus the person's motion plus 4 s. The path's
    nominal 2 L / v_top, which the allowance used to be, misjudges the reach: mico2 7's 0.16 m
    path takes 1.4 times its nominal time (the convergence at the goal), seed 3's 0.35 m path less."""
    robot = load_robot("mico2")
    v_top = PlannerConfig().v_top
    ratios = []
    for seed in (3, 7):
        base = random_human_arm(robot, seed)
        alone = safety.free_reach_time(robot, base)
        assert 0.0 < alone < safety.FREE_REACH_MAX
        case = safety.draw_case(robot, seed)
        assert case.duration == round(case.human_end + alone + 4.0, 2)
        ratios.append(alone / (2.0 * base.path.length / v_top))
    assert ratios[0] < 1.0 < 1.3 < ratios[1], ratios


def test_an_arm_pushed_back_by_a_reach_arrives_once_the_person_has_gone():
    """jaco2 17: a fast reach pushes the arm from 0.37 to 0.72 m from its goal. Re-accelerating
    over Eq. 2's zone of that new start (0.37 m long instead of the plan's 0.05 m), it was still
    0.34 m from the goal when the allowance ran out; over the plan's own zone it arrives at
    23.1 s of 25.4, keeping d_safe."""
    robot = load_robot("jaco2")
    planner = safety.make_planner(robot, "qp_ssm")
    case = safety.draw_case(robot, 17)
    goal_distance = []
    step = planner.step

    def logged(*args, **kwargs):
        result = step(*args, **kwargs)
        goal_distance.append(result.info.goal_distance)
        return result

    planner.step = logged
    run = safety.run_case(robot, planner, case, "qp_ssm", judge="none")
    pushed = goal_distance[int(case.human_end / safety.DT)]
    assert pushed > goal_distance[0] + 0.3  # the person pushed the arm back
    assert run.arrived, goal_distance[-1]
    assert run.min_distance > PlannerConfig().d_safe
