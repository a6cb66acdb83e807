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
    assert len(causal) > len(lost), "the causal rule never named a scenario the clairvoyant one survives"
    assert len(causal) < len(runs) / 2


@pytest.mark.parametrize("robot_name", ["mico2", "panda"])
def test_the_survivability_rule_only_loses_scenarios_when_the_reaction_comes_later(robot_name):
    """The causal rule starts the arm's clock at the first delivered frame that shows the
    motion: never before the onset plus the stream's least latency (50 ms), and a later reaction
    can turn a survivable scenario into a lost one, never the other way round."""
    robot = load_robot(robot_name)
    d_safe = PlannerConfig().d_safe
    for seed in range(8):
        case = safety.draw_case(robot, seed, short=True)
        seen = safety.seen_at(case)
        assert seen >= case.onset + 0.05
        verdicts = [safety.unavoidable_breach(robot, case, d_safe, react_at=case.onset + delay) is None
                    for delay in (0.0, 0.15, 0.4)]
        assert verdicts == sorted(verdicts, reverse=True), (seed, verdicts)
        assert (safety.unavoidable_breach(robot, case, d_safe) is None) == verdicts[0]  # the default: the onset


@pytest.mark.xfail(
    strict=True,
    reason="known gap (docs/safety_results.md): fast hands reaching at links near the base, lunges, and "
    "slow forearm sweeps over the base links breach d_safe although the retreat-capacity rule (every "
    "joint at its limits in the best direction, the hand's whole future path known) says a retreat exists",
)
@pytest.mark.parametrize("rule", ["clairvoyant", "causal"])
def test_no_collision_or_breach_on_survivable_scenarios(runs, rule):
    attribute = safety.RULES[rule][0]
    bad = [(r.robot, r.seed, r.kind, round(r.min_distance, 3)) for r in runs if getattr(r, attribute) and r.breach]
    assert not bad, bad


@pytest.mark.parametrize("rule, share", [("clairvoyant", 0.11), ("causal", 0.09)])
def test_the_breaches_on_survivable_scenarios_do_not_grow(runs, rule, share):
    """The regression guard while the gap above is open. Measured with the yield term
    (``w_yield``, docs/safety_results.md): 42 breaches and 30 collisions in 409 clairvoyantly
    survivable scenarios (10.3 %; 67 and 49 with the braking-distance bound alone, 85 and 57
    with the damper alone), 32 and 20 in 397 causally survivable ones (8.1 %; before: 56 and
    38), the deepest penetration 1.9 cm (before: 2.2 cm); a change that breaches more often or
    deeper fails here."""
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
