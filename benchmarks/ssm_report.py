"""Does the step's own SSM report see what the true arm shows?

Each step reports whether the command it sends closes on a person inside S_p
(``StepInfo.ssm_closing_links``, ``ssm_closing_speed``), judged per robot-person capsule pair on
the *tracked* arm. This tool runs the safety suite's scenarios (``benchmarks/safety.py``) with
QP + SSM and compares it, tick by tick, with two measures on the *true* arm:

* **per pair**: some capsule pair within ``predictive_reach`` closes, by the true distances'
  change under the tick's command with the person held, faster than its own separation's S_p
  allows (:func:`vpf_qp.ssm.approach_limit`), by more than the report's 1 mm/s: the report's
  own criterion, on the truth;
* **nearest**: the suite's ``SSM, arm closing`` tick (``Run.ssm_closing``): the nearest
  distance closes faster than 1 mm/s while it is below the S_p of that closing speed. Only the
  nearest point counts there, so it is the looser of the two.

    python benchmarks/ssm_report.py [--per-robot 50] [--short] [--executor dask --workers 2]

prints one table row per robot: ticks, and of them per pair, reported, both, missed, reported
without a true closing per pair; nearest, and reported of them; the runs with a nearest tick,
and of them the runs with one reported.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import safety  # noqa: E402

from vpf_qp import sweep  # noqa: E402
from vpf_qp.planner import SSM_HOLD_TOLERANCE  # noqa: E402


@dataclass(frozen=True)
class Agreement:
    """Tick counts of one run: all, true closing per pair, reported, both; nearest, and both."""

    robot: str
    seed: int
    ticks: int
    per_pair: int
    reported: int
    both: int
    nearest: int
    nearest_reported: int


METHOD = "qp_ssm"


def analyse(task: tuple) -> Agreement:
    """Run (robot, seed, short) with QP + SSM and a :class:`safety.Record`; its tick counts."""
    name, seed, short = task
    robot, planner = safety.worker_robot(name), safety.worker_planner(name, METHOD)
    record = safety.Record()
    safety.run_case(robot, planner, safety.draw_case(robot, seed, short=short), METHOD, record=record, judge="none")
    per_pair = np.array(record.pair_excess) > SSM_HOLD_TOLERANCE
    reported = np.array(record.reported) > 0.0
    nearest = np.array(record.closing, dtype=bool)
    return Agreement(name, seed, len(record.t), int(per_pair.sum()), int(reported.sum()), int((per_pair & reported).sum()),
                     int(nearest.sum()), int((nearest & reported).sum()))


def report(agreements: list[Agreement], command: str) -> str:
    """The markdown table, per robot and in all."""
    header = ("| robot | runs | ticks | per pair | reported | both | missed | reported, not per pair | nearest | "
              "nearest reported | runs: nearest | of them reported |")
    lines = [f"    {command}", "", header, "|---|" + "---|" * 11]
    for robot in [*dict.fromkeys(a.robot for a in agreements), "all"]:
        chosen = [a for a in agreements if robot in (a.robot, "all")]
        total = {f: sum(getattr(a, f) for a in chosen) for f in ("ticks", "per_pair", "reported", "both", "nearest",
                                                                  "nearest_reported")}
        runs_nearest = [a for a in chosen if a.nearest]
        lines.append(
            f"| {robot} | {len(chosen)} | {total['ticks']} | {total['per_pair']} | {total['reported']} | {total['both']} | "
            f"{total['per_pair'] - total['both']} | {total['reported'] - total['both']} | {total['nearest']} | "
            f"{total['nearest_reported']} | {len(runs_nearest)} | {sum(a.nearest_reported > 0 for a in runs_nearest)} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--per-robot", type=int, default=50, help="scenarios per robot, seeds from 0")
    parser.add_argument("--short", action="store_true", help="the test suite's short scenarios")
    sweep.add_executor_arguments(parser)
    args = parser.parse_args(argv)
    tasks = [(robot, seed, args.short) for robot in safety.ROBOTS for seed in range(args.per_robot)]
    agreements = sweep.map_runs(analyse, tasks, **sweep.executor_options(args), label="ssm report")
    print(report(agreements, "python benchmarks/ssm_report.py " + " ".join(argv if argv is not None else sys.argv[1:])))


if __name__ == "__main__":
    main()
