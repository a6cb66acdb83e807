"""When the arm itself closes on a person below d_safe, what is the planner doing?

The safety suite (``benchmarks/safety.py``) splits its breaches by the arm's own approach
(``Run.arm_approach``): a breach whose arm closed on the person faster than ``ARM_STILL`` while
below ``d_safe`` counts in ``of them, arm closing``; the others are a person coming to an arm
that stood or drew back. This tool re-runs the first kind, for one method and one rule, and
sorts each such tick (true distance below ``d_safe``, the tick's command closing the nearest
true distance, the person held, faster than ``ARM_STILL``) by what the step says of itself:

* **relaxed**: the distance rows could not all be met within the joint limits and were relaxed
  (``info.fallback == "distance_slack"``: a retreat from the tracked arm faster than the
  acceleration limits allow); **braked**: no checked solution (``"brake"``); **feasible**: the
  command met every row, on the tracked arm;
* **several rows**: of the relaxed ticks, those whose command exceeds two or more distance rows
  (``Record.violated``), where the slack's weights set the trade between pairs
  (``PlannerConfig.slack_distance_power``);
* **tracked nearer**: the step's distance to the tracked arm (``info.min_distance``) was below the
  true one, so the tracker saw the person closer than they were;
* **reported**: the step's own SSM report (``info.ssm_closing_speed > 0``) flagged its command.

    python benchmarks/arm_closing.py --merge benchmarks/results/full_run_2/seed_* benchmarks/results/full_run_2/bridge_*
                                     [--method qp_ssm] [--rule detection|causal] [--set NAME=VALUE]
                                     [--executor dask --workers 2]

prints one row per run, then the ticks per robot and in all. The runs are re-run at the
checked-out commit with their runs file's settings (``safety.py --set``), and ``--set`` on top,
e.g. a default that changed since the runs' commit set back to the value they ran with. A re-run
whose closest approach differs from its runs file's is named (the checkout then behaves
otherwise).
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
from vpf_qp.config import PlannerConfig  # noqa: E402

#: Each rule's set of runs with an escape shown (:data:`safety.SETS`): the breaches it holds
#: against the method (docs/safety_results.md).
RULES = {"causal": safety.SETS[("causal", "escape")][1], "detection": safety.SETS[("detected", "escape")][1]}
#: The counts of :class:`Closing`, in table order.
COUNTS = ("ticks", "relaxed", "several_rows", "braked", "feasible", "tracked_nearer", "reported", "ssm_stop")


@dataclass(frozen=True)
class Closing:
    """One re-run: its ticks closing below d_safe and how many of them fall in each class, its
    closest approach (m) in the re-run and in the runs file."""

    robot: str
    seed: int
    kind: str
    ticks: int
    relaxed: int
    several_rows: int
    braked: int
    feasible: int
    tracked_nearer: int
    reported: int
    ssm_stop: int
    min_distance: float
    recorded_distance: float


def analyse(task: tuple) -> Closing:
    """Re-run (robot, seed, method, closest approach in the runs file (m)[, settings]) with a
    :class:`safety.Record`, the PlannerConfig changed by ``settings`` (:data:`safety.Settings`);
    its :class:`Closing`."""
    name, seed, method, recorded, *rest = task
    robot = safety.worker_robot(name)
    case = safety.draw_case(robot, seed)
    record = safety.Record()
    planner = safety.worker_planner(name, method, rest[0] if rest else ())
    run = safety.run_case(robot, planner, case, method, record=record, judge="none")
    closing = (np.asarray(record.distance) < PlannerConfig().d_safe) & (np.asarray(record.approach) > safety.ARM_STILL)
    ticks = np.flatnonzero(closing)
    fallback = [record.fallback[k] for k in ticks]
    return Closing(
        robot=name, seed=seed, kind=case.kind, ticks=int(ticks.size),
        relaxed=fallback.count("distance_slack"),
        several_rows=sum(f == "distance_slack" and record.violated[k] >= 2 for f, k in zip(fallback, ticks)),
        braked=fallback.count("brake"), feasible=fallback.count(None),
        tracked_nearer=int(np.sum(np.asarray(record.tracked)[ticks] < np.asarray(record.distance)[ticks])),
        reported=int(np.sum(np.asarray(record.reported)[ticks] > 0.0)),
        ssm_stop=sum(record.mode[k] == "ssm_stop" for k in ticks),
        min_distance=run.min_distance, recorded_distance=recorded,
    )


def report(closings: list[Closing], command: str) -> str:
    """The markdown report: one row per run, then the ticks per robot and in all."""
    changed = [c for c in closings if c.min_distance != c.recorded_distance]
    lines = [f"    {command}", "", f"{len(closings)} runs; re-runs whose closest approach differs from the runs file: "
             + (", ".join(f"{c.robot} {c.seed}" for c in changed) if changed else "none"), "",
             "| robot | seed | kind | " + " | ".join(COUNTS) + " | min dist (m) |", "|---|---|---|" + "---|" * (len(COUNTS) + 1)]
    for c in closings:
        lines.append(f"| {c.robot} | {c.seed} | {c.kind} | " + " | ".join(str(getattr(c, n)) for n in COUNTS)
                     + f" | {c.min_distance:.3f} |")
    lines += ["", "| robot | runs | runs with a relaxed tick | " + " | ".join(COUNTS) + " |", "|---|---|---|" + "---|" * len(COUNTS)]
    for robot in [*dict.fromkeys(c.robot for c in closings), "all"]:
        chosen = [c for c in closings if robot in (c.robot, "all")]
        total = {n: sum(getattr(c, n) for c in chosen) for n in COUNTS}
        lines.append(f"| {robot} | {len(chosen)} | {sum(c.relaxed > 0 for c in chosen)} | "
                     + " | ".join(str(total[n]) for n in COUNTS) + " |")
    return "\n".join(lines)


def breaches_of(runs: list[safety.Run], method: str, rule: str) -> list[safety.Run]:
    """The ``method``'s breaches that ``rule`` holds against it (an escape shown), by robot
    (:data:`safety.ROBOTS` order) and seed."""
    chosen = [r for r in runs if r.method == method and r.breach and RULES[rule](r)]
    return sorted(chosen, key=lambda r: (safety.ROBOTS.index(r.robot), r.seed))


def tasks_of(runs: list[safety.Run], method: str, rule: str) -> list[tuple[str, int, str, float]]:
    """The (robot, seed, method, closest approach) of :func:`breaches_of` in which the arm
    closed (:func:`safety.arm_closed`)."""
    return [(r.robot, r.seed, r.method, r.min_distance) for r in breaches_of(runs, method, rule) if safety.arm_closed(r)]


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--merge", type=Path, nargs="+", required=True,
                        help="results directories of benchmarks/safety.py (merged as its --merge does)")
    parser.add_argument("--method", default="qp_ssm", choices=list(safety.METHODS))
    parser.add_argument("--rule", default="detection", choices=list(RULES))
    parser.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", dest="settings",
                        help="re-run with this PlannerConfig setting (repeatable) over the runs' own --set, e.g. a "
                             "default that has changed since the runs' commit")
    sweep.add_executor_arguments(parser)
    args = parser.parse_args(argv)
    merged = safety.merge(args.merge)
    try:
        # The runs' own settings first, so that --set overrides them.
        settings = safety.parse_settings([*safety.settings_items(merged.settings), *args.settings])
    except ValueError as error:
        parser.error(f"--set {error}")
    tasks = [(*task, settings) for task in tasks_of(merged.runs, args.method, args.rule)]
    closings = sweep.map_runs(analyse, tasks, **sweep.executor_options(args), label="arm closing")
    print(report(closings, "python benchmarks/arm_closing.py " + " ".join(argv if argv is not None else sys.argv[1:])))


if __name__ == "__main__":
    main()
