"""The step's own SSM report against the true arm, on the safety suite's scenarios
(benchmarks/ssm_report.py and the records of benchmarks/safety.py)."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import safety  # noqa: E402
import ssm_report  # noqa: E402

from vpf_qp.robots import load_robot  # noqa: E402

#: Short panda scenarios whose evasions close inside S_p (a few hundred ticks in all).
SEEDS = (2, 3, 4)


@pytest.fixture(scope="module")
def agreements():
    return [ssm_report.analyse(("panda", seed, True)) for seed in SEEDS]


def test_a_record_leaves_the_run_as_it_is_and_has_one_entry_per_tick():
    robot = load_robot("panda")
    case = safety.draw_case(robot, SEEDS[0], short=True)
    planner = safety.make_planner(robot, "qp_ssm")
    bare = safety.run_case(robot, planner, case, "qp_ssm", judge="none")
    record = safety.Record()
    recorded = safety.run_case(robot, planner, case, "qp_ssm", judge="none", record=record)
    assert (recorded.min_distance, recorded.steps, recorded.ssm_closing) == (bare.min_distance, bare.steps, bare.ssm_closing)
    assert len(record.closing) == len(record.pair_excess) == len(record.reported) == len(record.t) == bare.steps
    assert sum(record.closing) == bare.ssm_closing  # the record's ticks are the run's own count
    assert np.all(np.array(record.reported) >= 0.0)


def test_the_steps_report_sees_the_true_closings_inside_the_protective_distance(agreements):
    per_pair = sum(a.per_pair for a in agreements)
    both = sum(a.both for a in agreements)
    reported = sum(a.reported for a in agreements)
    nearest = sum(a.nearest for a in agreements)
    assert per_pair > 100 and nearest > 20  # these evasions do close inside S_p
    # The report judges the tracked arm: the tracker's centimetre of error misses or adds a few.
    assert both >= 0.95 * per_pair and both >= 0.95 * reported
    assert sum(a.nearest_reported for a in agreements) >= 0.95 * nearest


def test_the_table_sums_the_runs(agreements):
    text = ssm_report.report(agreements, "python benchmarks/ssm_report.py --per-robot 5 --short")
    row = next(line for line in text.splitlines() if line.startswith("| all |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[1:4] == [str(len(agreements)), str(sum(a.ticks for a in agreements)), str(sum(a.per_pair for a in agreements))]
