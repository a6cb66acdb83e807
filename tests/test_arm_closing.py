"""Why the arm closes on a person below d_safe (benchmarks/arm_closing.py and the fields of
benchmarks/safety.py's Record it reads)."""

import dataclasses
import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import arm_closing  # noqa: E402
import safety  # noqa: E402

from vpf_qp.config import PlannerConfig  # noqa: E402

#: A fast reach at panda that ends in contact within 27 ticks, the arm closing at 5 cm/s.
ROBOT, SEED, METHOD = "panda", 53, "qp_ssm"


@pytest.fixture(scope="module")
def recorded():
    robot = safety.worker_robot(ROBOT)
    record = safety.Record()
    run = safety.run_case(robot, safety.worker_planner(ROBOT, METHOD), safety.draw_case(robot, SEED), METHOD, record=record,
                          judge="none")
    return run, record


@pytest.fixture(scope="module")
def closing(recorded):
    run, _ = recorded
    return arm_closing.analyse((ROBOT, SEED, METHOD, run.min_distance))


def test_the_record_holds_the_runs_own_approach_fallback_and_tracked_distance(recorded):
    run, record = recorded
    assert len(record.approach) == len(record.fallback) == len(record.tracked) == run.steps
    below = np.asarray(record.distance) < PlannerConfig().d_safe
    assert run.arm_approach is not None and run.arm_approach > safety.ARM_STILL
    assert max(np.asarray(record.approach)[below]) == run.arm_approach  # the run's measure, tick by tick
    assert set(record.fallback) <= {None, "distance_slack", "brake"}
    tracked = np.asarray(record.tracked)
    assert math.isinf(tracked[0])  # no frame delivered yet: no tracked arm
    assert np.all(np.isfinite(tracked[below]))  # the person is tracked by the time they are near


def test_each_closing_tick_is_relaxed_braked_or_feasible(recorded, closing):
    run, record = recorded
    assert closing.min_distance == closing.recorded_distance == run.min_distance  # the re-run is the run
    assert closing.ticks > 0
    assert closing.relaxed + closing.braked + closing.feasible == closing.ticks
    for count in ("tracked_nearer", "reported", "ssm_stop"):
        assert 0 <= getattr(closing, count) <= closing.ticks
    below = (np.asarray(record.distance) < PlannerConfig().d_safe) & (np.asarray(record.approach) > safety.ARM_STILL)
    assert closing.relaxed == sum(f == "distance_slack" for f, b in zip(record.fallback, below) if b)


def test_the_selection_follows_the_rule(recorded):
    run, _ = recorded
    base = dataclasses.replace(run, breach=True, causal_survivable=True, causal_escape=True, detected_escape=True,
                               arm_approach=0.05)
    runs = [
        base,
        dataclasses.replace(base, seed=1, detected_escape=False),  # lost before the detection
        dataclasses.replace(base, seed=2, arm_approach=0.0),  # the arm stood
        dataclasses.replace(base, seed=3, breach=False),
        dataclasses.replace(base, seed=4, method="qp"),
        dataclasses.replace(base, seed=5, causal_survivable=False, causal_escape=False, detected_escape=False),  # proven lost
    ]
    assert [t[1] for t in arm_closing.tasks_of(runs, METHOD, "detection")] == [SEED]
    assert [t[1] for t in arm_closing.tasks_of(runs, METHOD, "causal")] == [1, SEED]


def test_the_table_sums_the_runs(closing):
    other = dataclasses.replace(closing, seed=SEED + 1, recorded_distance=1.0)
    text = arm_closing.report([closing, other], "python benchmarks/arm_closing.py")
    assert f"{ROBOT} {SEED + 1}" in text.splitlines()[2]  # the re-run that differs from its file is named
    row = next(line for line in text.splitlines() if line.startswith("| all |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[1] == "2" and cells[3] == str(2 * closing.ticks)


def test_the_record_counts_the_distance_rows_each_command_exceeds():
    """A lunge at ur5 whose closing ticks all have the rows relaxed, several of them exceeded
    under one slack weight for every row (at the default power the arm no longer closes there):
    a command the hard QP accepted exceeds none of its rows, a relaxed one at least one."""
    name, seed, uniform = "ur5", 207, (("slack_distance_power", 0.0),)
    robot = safety.worker_robot(name)
    record = safety.Record()
    run = safety.run_case(robot, safety.worker_planner(name, METHOD, uniform), safety.draw_case(robot, seed), METHOD,
                          record=record, judge="none")
    assert len(record.violated) == run.steps
    fallback, violated = np.asarray(record.fallback, dtype=object), np.asarray(record.violated)
    assert np.all(violated[fallback == None] == 0)  # noqa: E711 (element-wise)
    assert np.all(violated[fallback == "distance_slack"] >= 1)
    closing = arm_closing.analyse((name, seed, METHOD, run.min_distance, uniform))
    assert 0 < closing.several_rows <= closing.relaxed
    below = (np.asarray(record.distance) < PlannerConfig().d_safe) & (np.asarray(record.approach) > safety.ARM_STILL)
    assert closing.several_rows == int(np.sum(below & (fallback == "distance_slack") & (violated >= 2)))


def test_the_re_runs_take_the_runs_settings_with_set_on_top(tmp_path, monkeypatch, recorded):
    """A chunk run with --set is re-run with its setting, and --set overrides it (a default that
    changed since the runs' commit set back): the tasks carry the settings, and analyse uses them."""
    run, _ = recorded
    breach = dataclasses.replace(run, breach=True, causal_escape=True, arm_approach=0.05)
    chunk = tmp_path / "chunk"
    chunk.mkdir()
    safety.write_runs(chunk / safety.RUNS_FILE, [breach], "abc1234", (("slack_distance_power", 4.0),))
    seen = []
    monkeypatch.setattr(arm_closing.sweep, "map_runs", lambda function, tasks, **_: seen.append(tasks) or [])
    monkeypatch.setattr(arm_closing, "report", lambda closings, command: "")
    arm_closing.main(["--merge", str(chunk), "--rule", "causal", "--executor", "serial"])
    arm_closing.main(["--merge", str(chunk), "--rule", "causal", "--executor", "serial",
                      "--set", "slack_distance_power=0", "--set", "escape_horizon=1.2"])
    assert [tasks[0][4] for tasks in seen] == [(("slack_distance_power", 4.0),),
                                                (("escape_horizon", 1.2), ("slack_distance_power", 0.0))]
    with pytest.raises(SystemExit):
        arm_closing.main(["--merge", str(chunk), "--set", "slack_distance_power=-1"])
    changed = arm_closing.analyse((ROBOT, SEED, METHOD, run.min_distance, (("d_safe", 0.08),)))
    assert changed.min_distance != run.min_distance
