"""Do the per-row slack weights stay solvable? Relaxed and braked ticks per QP backend and power.

    python benchmarks/slack_backends.py --merge benchmarks/results/full_run_2/seed_* benchmarks/results/full_run_2/bridge_*
                                        [--every 8] [--powers 0,2,4] [--solvers daqp_native,proxsuite,quadprog,osqp]
                                        [--rule causal] [--executor dask --workers 2]

``PlannerConfig.slack_distance_power`` p spreads the relaxed rows' slack weights over
``(d_safe / 5 mm)^p`` (1e2 at p = 2, 1e4 at p = 4, times ``slack_weight``), which a backend may
not solve to the planner's check (``vpf_qp.qp.solve_checked``): the step then brakes
(``info.fallback == "brake"``). This tool re-runs every ``--every``-th of the QP + SSM breaches
in which the arm closed (:func:`arm_closing.tasks_of`, the ticks where the rows are relaxed
most) with each backend and power, and prints per pair the ticks, the relaxed ones, the braked
ones and the braked share of the two. A backend that is not installed is reported, with the
reason, and skipped; a name the registry does not know is refused.
"""

from __future__ import annotations

import argparse
import collections
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import arm_closing  # noqa: E402
import safety  # noqa: E402

from vpf_qp import solvers, sweep  # noqa: E402


def analyse(task: tuple[str, int, str, float]) -> tuple[str, float, dict[str | None, int]]:
    """Re-run (robot, seed, solver, power) with QP + SSM; (solver, power, ticks per fallback)."""
    name, seed, solver, power = task
    robot = safety.worker_robot(name)
    planner = safety.make_planner(robot, "qp_ssm", (("slack_distance_power", power),), solver=solver)
    record = safety.Record()
    safety.run_case(robot, planner, safety.draw_case(robot, seed), "qp_ssm", record=record, judge="none")
    return solver, power, dict(collections.Counter(record.fallback))


def report(results: list[tuple[str, float, dict]], command: str) -> str:
    """One row per (solver, power): ticks, relaxed, braked, braked share of relaxed or braked."""
    totals: dict[tuple[str, float], collections.Counter] = {}
    for solver, power, counts in results:
        totals.setdefault((solver, power), collections.Counter()).update(counts)
    lines = [f"    {command}", "", "| backend | power | ticks | relaxed | braked | braked share |", "|---|---|---|---|---|---|"]
    for (solver, power), counts in totals.items():
        relaxed, braked = counts["distance_slack"], counts["brake"]
        share = braked / (relaxed + braked) if relaxed + braked else 0.0
        lines.append(f"| {solver} | {power:g} | {sum(counts.values())} | {relaxed} | {braked} | {share:.2%} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--merge", type=Path, nargs="+", required=True,
                        help="results directories of benchmarks/safety.py (merged as its --merge does)")
    parser.add_argument("--every", type=int, default=8, help="re-run every N-th arm-closing breach")
    parser.add_argument("--powers", default="0,2,4")
    parser.add_argument("--solvers", default="daqp_native,proxsuite,quadprog,osqp")
    parser.add_argument("--rule", default="causal", choices=list(arm_closing.RULES))
    sweep.add_executor_arguments(parser)
    args = parser.parse_args(argv)
    if args.every < 1:
        parser.error("--every takes an integer >= 1")
    try:
        powers = [safety.parse_settings([f"slack_distance_power={p}"])[0][1] for p in args.powers.split(",") if p]
    except ValueError as error:
        parser.error(f"--powers {error}")
    asked = [s for s in args.solvers.split(",") if s]
    unknown = [s for s in asked if s not in solvers.names()]
    if unknown:
        parser.error(f"--solvers: unknown {', '.join(unknown)}; known: {', '.join(solvers.names())}")
    reasons = solvers.missing()
    missing = [s for s in asked if s in reasons]
    for name in missing:
        print(f"not installed, skipped: {name} ({reasons[name]})")
    chosen = arm_closing.tasks_of(safety.merge(args.merge).runs, "qp_ssm", args.rule)[:: args.every]
    tasks = [(robot, seed, solver, power) for solver in asked if solver not in missing for power in powers
             for robot, seed, _, _ in chosen]
    results = sweep.map_runs(analyse, tasks, **sweep.executor_options(args), label="slack backends")
    command = "python benchmarks/slack_backends.py " + " ".join(argv if argv is not None else sys.argv[1:])
    print(f"{len(chosen)} runs per backend and power\n")
    print(report(results, command))


if __name__ == "__main__":
    main()
