"""The Monte Carlo safety suite (benchmarks/safety.py), 500 seeded short scenarios, QP + SSM.

Short scenarios: the person sets off within 1.5 s and the run ends 1 s after its approach
(arrival is not asserted here; benchmarks/safety.py measures it). 440 on mico2 and 20
on each other robot, on two worker processes.
"""

import multiprocessing
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import safety  # noqa: E402

from vpf_qp.config import PlannerConfig  # noqa: E402
from vpf_qp.robots import load_robot  # noqa: E402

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
    at_rest = safety.certain_breach(robot, case, case.q_start, np.zeros(robot.nv), int(np.ceil(safety.seen_at(case) / safety.DT)),
                                    run.steps, PlannerConfig().d_safe)
    assert at_rest is not None


@pytest.mark.xfail(
    strict=True,
    reason="known gap (docs/safety_results.md): fast hands and lunges at halted arms, and slow sweeps over "
    "links near the base, breach d_safe where no certain breach can be proven from the run's state when "
    "the motion became visible (a proof that is exact over the reachable joint box but finds none for "
    "points moved by many joints, whose reach is wide)",
)
@pytest.mark.parametrize("rule", ["clairvoyant", "causal"])
def test_no_collision_or_breach_on_survivable_scenarios(runs, rule):
    attribute = safety.RULES[rule][0]
    bad = [(r.robot, r.seed, r.kind, round(r.min_distance, 3)) for r in runs if getattr(r, attribute) and r.breach]
    assert not bad, bad


@pytest.mark.parametrize("rule, share", [("clairvoyant", 0.09), ("causal", 0.08)])
def test_the_breaches_on_survivable_scenarios_do_not_grow(runs, rule, share):
    """The regression guard while the gap above is open. Measured with the yield term
    (``w_yield``) and the proof from each run's own state (docs/safety_results.md): 30
    breaches and 22 collisions in 390 clairvoyantly survivable runs (7.7 %), 26 and 20 in 386
    causally survivable ones (6.7 %), the deepest penetration 1.5 cm. (With the earlier
    rule, which took every arm at rest in its start pose: 42 and 30 in 409, 32 and 20 in 397.)
    A change that breaches more often or deeper fails here."""
    survivable = [r for r in runs if getattr(r, safety.RULES[rule][0])]
    breached = [(r.robot, r.seed) for r in survivable if r.breach]
    assert len(breached) <= share * len(survivable), breached
    assert min(r.min_distance for r in survivable) > -0.02, [(r.robot, r.seed) for r in survivable if r.collision]


def test_ssm_never_lets_the_task_move_inside_the_protective_distance(runs):
    assert all(r.ssm_violations == 0 for r in runs), [(r.robot, r.seed) for r in runs if r.ssm_violations]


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
