"""The robust escape of benchmarks/robust.py: alternatives that agree with what the sensor showed,
one person made of several motions, and the re-run's verdict, on a fast reach of the safety
suite that the detection rule holds against QP + SSM (panda seed 258)."""

import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import robust  # noqa: E402
import safety  # noqa: E402

from vpf_qp.config import PlannerConfig  # noqa: E402
from vpf_qp.robots import load_robot  # noqa: E402


@pytest.fixture(scope="module")
def reach():
    """The robot, the case, its detection time (s) and the alternatives drawn for it."""
    robot = load_robot("panda")
    case = safety.draw_case(robot, 258, short=True)
    detected = safety.detected_at(case)
    others, agreeing = robust.alternatives(robot, case, detected, np.random.default_rng(0))
    return robot, case, detected, others, agreeing


def test_the_alternatives_agree_with_the_truth_until_the_detection_and_part_after(reach):
    robot, case, detected, others, agreeing = reach
    assert len(others) == min(robust.ALTERNATIVES, agreeing) and len(others) >= 4
    hand = case.trajectories["hand"]
    times = np.arange(max(case.onset + robust.ONSET_SPREAD[0], safety.DT), detected + 1e-9, safety.DT)
    tolerance = robust.CONSISTENT * case.noise
    targets = []
    for other in others:
        for name in ("hand", "wrist", "elbow", "shoulder"):  # the followers agree at their start
            np.testing.assert_allclose(other.trajectories[name](0.0), case.trajectories[name](0.0), atol=1e-12)
        assert max(np.linalg.norm(other.trajectories["hand"](t) - hand(t)) for t in times) <= tolerance
        assert other.human_end == other.trajectories["hand"].end and other.kind in safety.KINDS
        targets.append(other.trajectories["hand"].points[2])
    # What the sensor could not tell apart goes to places centimetres to decimetres apart.
    spread = np.linalg.norm(np.asarray(targets) - hand.points[2], axis=1)
    assert spread.max() > 0.1


def test_a_sequence_keeps_d_safe_from_the_union_as_long_as_from_every_motion(reach):
    """Open loop, one sequence against several motions at once: it lasts as long as it lasts
    against the one that catches it first."""
    robot, case, detected, others, _ = reach
    union = robust.Hypotheses((case, *others))
    assert union.seed == case.seed and union.human_end == max(c.human_end for c in (case, *others))
    assert len(union.person(1.0)) == 3 * (1 + len(others))
    rng = np.random.default_rng(1)
    commands = rng.uniform(-1.0, 1.0, (40, 60, robot.nv)) * robot.dq_max * 0.5
    tick, d_safe = int(math.ceil(detected / safety.DT)), PlannerConfig().d_safe
    reach_ = safety.ArmReach.at(robot, case.q_start, points_per_capsule=2)
    lasted, margin = safety._escape_scores(robot, reach_, union, case.q_start, commands, tick, d_safe)
    each = [safety._escape_scores(robot, reach_, c, case.q_start, commands, tick, d_safe) for c in (case, *others)]
    np.testing.assert_array_equal(lasted, np.min([e[0] for e in each], axis=0))
    assert 0 < lasted.min() < lasted.max()  # some sequences are caught, at different ticks
    escaped = lasted == commands.shape[1] + 1
    np.testing.assert_allclose(margin[escaped], np.min([e[1] for e in each], axis=0)[escaped])


def test_the_verdict_is_asked_of_the_run_s_own_state_at_the_detection():
    """The tool's row: the re-run is the suite's run with the runs file's settings, and the plain
    escape is the detection rule's own search."""
    settings = (("slack_distance_power", 2.0),)
    robot = load_robot("panda")
    case = safety.draw_case(robot, 258)
    run = safety.run_case(robot, safety.worker_planner("panda", "qp_ssm", settings), case, "qp_ssm")
    verdict = robust.analyse(("panda", 258, "qp_ssm", run.min_distance, settings, robust.ALTERNATIVES,
                              safety.DETECTION_SIGMAS))
    assert verdict.min_distance == run.min_distance < PlannerConfig().d_safe
    assert verdict.escape is run.detected_escape is True
    assert verdict.alternatives == min(robust.ALTERNATIVES, verdict.agreeing) > 0
    assert verdict.detected == safety.detected_at(case)


def test_the_report_counts_a_run_without_an_agreeing_alternative_apart():
    def verdict(seed, robust_):
        return robust.Verdict(robot="ur5", seed=seed, kind="lunge", detected=1.0, agreeing=0 if robust_ is None else 5,
                              alternatives=0 if robust_ is None else 5, escape=True, robust=robust_,
                              min_distance=0.01, recorded_distance=0.01)
    text = robust.report([verdict(1, True), verdict(2, False), verdict(3, None)], "python benchmarks/robust.py")
    assert "| ur5 | 3 | 3 | 1 | 1 |" in text and "| all | 3 | 3 | 1 | 1 |" in text
    assert "| ur5 | 3 | lunge | 1.00 | 0 | 0 | yes | - | 0.010 |" in text
