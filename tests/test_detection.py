"""The detection time (benchmarks/safety.py) and the last tick with an escape
(benchmarks/detection.py), on a fast reach of the safety suite (mico2 seed 183: frames lost
mid-reach, a breach at 9ba3a51), and the suite's detection rule on it."""

import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import detection  # noqa: E402
import safety  # noqa: E402

from vpf_qp.config import PlannerConfig  # noqa: E402
from vpf_qp.robots import load_robot  # noqa: E402


@pytest.fixture(scope="module")
def reach():
    """The case, its frames and the recorded states of the QP + SSM run on it."""
    robot = load_robot("mico2")
    case = safety.draw_case(robot, 183)
    frames = case.stream().frames(0.0, case.duration)
    record = safety.Record()
    safety.run_case(robot, safety.make_planner(robot, "qp_ssm"), case, "qp_ssm", frames=frames, record=record, judge="none")
    return robot, case, frames, record


def test_the_reaction_tick_is_the_first_tick_at_or_after_the_time():
    """The loop's own comparison, k dt >= at, on the tick grid, between ticks and past the
    float rounding of at / dt; never is None."""
    dt = safety.DT
    rng = np.random.default_rng(0)
    times = [*rng.uniform(0.0, 20.0, 200), *(k * dt for k in range(50)), *(k * dt + 1e-12 for k in range(50)), 0.0, -0.1]
    for at in times:
        k = safety.reaction_tick(at, dt)
        assert k * dt >= at and (k == 0 or (k - 1) * dt < at), at
    assert safety.reaction_tick(7 * dt) == 7 and safety.reaction_tick(7 * dt + 1e-12) == 8
    assert safety.reaction_tick(math.inf) is None


def _displacement(case, frame) -> float:
    standing = case.joints(case.onset)
    return max(np.linalg.norm(frame.joints[name] - standing[row]) for name, row in (("wrist", 2), ("hand", 3)))


def test_detection_is_the_first_frame_past_the_threshold(reach):
    _, case, frames, _ = reach
    seen = safety.detected_at(case, frames)
    assert safety.seen_at(case, frames) <= seen < case.human_end
    after_onset = [f for f in frames if f.capture > case.onset]
    first = min((f for f in after_onset if _displacement(case, f) > safety.DETECTION_SIGMAS * case.noise),
                key=lambda f: f.delivery)
    assert seen == first.delivery
    assert all(_displacement(case, f) <= safety.DETECTION_SIGMAS * case.noise for f in after_onset if f.delivery < seen)
    assert safety.detected_at(case, frames, sigmas=1e6) == math.inf  # a hand that never moves that far


def test_the_last_escape_tick_has_an_escape_and_the_next_one_none(reach):
    """Searched up to the run's first tick below d_safe: a later state may have an escape again
    (the person gone), which would only keep d_safe after the breach."""
    robot, case, frames, record = reach
    d_safe = PlannerConfig().d_safe
    causal = safety.reaction_tick(safety.seen_at(case, frames))
    below = int(np.flatnonzero(np.asarray(record.distance) < d_safe)[0])  # the run's first tick below d_safe
    last = detection.last_escape_tick(robot, case, record.state, causal, below, d_safe)
    assert last is not None and causal <= last < below
    last_tick = case.last_tick()
    escape = safety.find_escape(robot, case, *record.state[last], last, last_tick, d_safe)
    assert escape is not None
    assert safety.find_escape(robot, case, *record.state[last + 1], last + 1, last_tick, d_safe) is None
    # The states are the loop's own: the first is the start at rest.
    np.testing.assert_array_equal(record.state[0][0], case.q_start)
    assert not record.state[0][1].any()


def test_the_detection_rule_asks_for_an_escape_from_the_state_at_the_detection(reach):
    """The run's ``detected_escape`` is the escape search from its recorded state at the first
    tick at or after the detection, and the rule follows from the causal one."""
    robot, case, frames, record = reach
    run = safety.run_case(robot, safety.make_planner(robot, "qp_ssm"), case, "qp_ssm", frames=frames)
    d_safe = PlannerConfig().d_safe
    assert run.min_distance < d_safe and run.causal_escape  # the rule is asked, not waived
    tick = safety.reaction_tick(safety.detected_at(case, frames))
    last_tick = case.last_tick()
    expected = safety.find_escape(robot, case, *record.state[tick], tick, last_tick, d_safe) is not None
    assert run.detected_escape is expected
    unjudged = safety.run_case(robot, safety.make_planner(robot, "qp_ssm"), case, "qp_ssm", frames=frames, judge="none")
    assert unjudged.detected_escape is True and unjudged.causal_escape is True
