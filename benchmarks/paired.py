"""Did a setting help? A candidate's runs and a baseline's, compared scenario by scenario.

    python benchmarks/paired.py --baseline benchmarks/results/full_run_2/seed_* benchmarks/results/full_run_2/bridge_*
                                --candidate DIR [DIR ...] [--method qp_ssm] [--rule causal|detection] [--only ROBOT:SEED,...]
    python benchmarks/paired.py --baseline ... --select arm_closing|breaches [--method qp_ssm] [--rule causal] [--every N]

The first form pairs each of the candidate's runs (``benchmarks/safety.py --set NAME=VALUE``,
e.g. over the same seeds) with the baseline's run of the same robot, seed and method, and
reports per robot and in all, on two sets: the runs the baseline's rule holds against the
method (an escape shown, :data:`arm_closing.RULES`), and every paired run. The first set is the
baseline's and held fixed, because whether an escape is shown depends on a run's own trajectory:
a candidate's run that now breaches would otherwise drop out of the set it is judged on. Each
row gives the collisions, breaches and arrivals of both, the breaches and collisions the
candidate saved and the new ones, and the change of the closest approach (median, 10th and
90th percentiles, mm; positive: farther). A candidate run without a baseline run is refused.
``--only`` keeps the pairs of those scenarios: one runs directory that holds a screen and a
control set (``safety.py --only`` of both) is then reported one set at a time.

The second form prints, as ``robot:seed,...`` for ``safety.py --only``, the baseline's breaches
that its rule holds against the method: all of them (``breaches``) or those in which the arm
itself closed (``arm_closing``, :func:`safety.arm_closed`); ``--every N`` keeps every N-th of them
(robot by robot, seed by seed: a screen that keeps each robot's share).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import arm_closing  # noqa: E402
import safety  # noqa: E402

#: Columns of the report, in order.
COLUMNS = ("runs", "collisions", "breaches", "arrivals", "breaches saved", "new breaches", "collisions saved",
           "new collisions", "closest change, median (mm)", "p10", "p90")


def pair(baseline: list[safety.Run], candidate: list[safety.Run]) -> list[tuple[safety.Run, safety.Run]]:
    """(baseline run, candidate run) of each candidate run, in the candidate's order."""
    index = {(r.robot, r.seed, r.method): r for r in baseline}
    missing = [(r.robot, r.seed, r.method) for r in candidate if (r.robot, r.seed, r.method) not in index]
    if missing:
        raise SystemExit(f"--candidate: {len(missing)} runs have no baseline run, e.g. {missing[:3]}")
    return [(index[(r.robot, r.seed, r.method)], r) for r in candidate]


def row(pairs: list[tuple[safety.Run, safety.Run]]) -> dict[str, str]:
    """One report row of ``pairs``: each count as "baseline -> candidate" where both are given."""
    def both(name: str) -> str:
        return f"{sum(getattr(b, name) for b, _ in pairs)} -> {sum(getattr(c, name) for _, c in pairs)}"

    change = 1e3 * np.array([c.min_distance - b.min_distance for b, c in pairs])
    p10, median, p90 = np.percentile(change, (10, 50, 90)) if change.size else (np.nan,) * 3
    return {
        "runs": str(len(pairs)), "collisions": both("collision"), "breaches": both("breach"), "arrivals": both("arrived"),
        "breaches saved": str(sum(b.breach and not c.breach for b, c in pairs)),
        "new breaches": str(sum(c.breach and not b.breach for b, c in pairs)),
        "collisions saved": str(sum(b.collision and not c.collision for b, c in pairs)),
        "new collisions": str(sum(c.collision and not b.collision for b, c in pairs)),
        "closest change, median (mm)": f"{median:+.1f}", "p10": f"{p10:+.1f}", "p90": f"{p90:+.1f}",
    }


def report(pairs: list[tuple[safety.Run, safety.Run]], method: str, rule: str, command: str) -> str:
    """The markdown report: per robot and in all, on the baseline's rule set and on every pair."""
    chosen = [(b, c) for b, c in pairs if b.method == method]
    lines = [f"    {command}", ""]
    for title, keep in ((f"Escape shown in the baseline, {rule} rule", arm_closing.RULES[rule]), ("Every paired run", lambda r: True)):
        lines += [f"{title} ({safety.METHOD_LABELS[method]}; counts: baseline -> candidate)", "",
                  "| robot | " + " | ".join(COLUMNS) + " |", "|---|" + "---|" * len(COLUMNS)]
        for robot in [*dict.fromkeys(b.robot for b, _ in chosen), "all"]:
            cells = row([(b, c) for b, c in chosen if robot in (b.robot, "all") and keep(b)])
            lines.append(f"| {robot} | " + " | ".join(cells[n] for n in COLUMNS) + " |")
        lines.append("")
    return "\n".join(lines)


def selection(runs: list[safety.Run], method: str, rule: str, which: str, every: int = 1) -> str:
    """The ``--only`` list of the baseline's ``which`` ("breaches" or "arm_closing") that
    ``rule`` holds against ``method``, every ``every``-th of them."""
    chosen = [r for r in arm_closing.breaches_of(runs, method, rule) if which == "breaches" or safety.arm_closed(r)]
    return ",".join(f"{r.robot}:{r.seed}" for r in chosen[::every])


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", type=Path, nargs="+", required=True,
                        help="results directories of benchmarks/safety.py (merged as its --merge does)")
    action = parser.add_mutually_exclusive_group(required=True)
    action.add_argument("--candidate", type=Path, nargs="+", help="results directories of the changed setting")
    action.add_argument("--select", choices=("arm_closing", "breaches"), help="print the baseline's --only list")
    parser.add_argument("--method", default="qp_ssm", choices=list(safety.METHODS))
    parser.add_argument("--rule", default="causal", choices=list(arm_closing.RULES))
    parser.add_argument("--every", type=int, default=1, help="--select: every N-th of the selection")
    parser.add_argument("--only", type=safety.parse_only, default=None, metavar="ROBOT:SEED,...",
                        help="--candidate: report the pairs of these scenarios only")
    args = parser.parse_args(argv)
    if args.every < 1:
        parser.error("--every takes an integer >= 1")
    baseline = safety.merge(args.baseline).runs
    if args.select:
        print(selection(baseline, args.method, args.rule, args.select, args.every))
        return
    candidate = safety.merge(args.candidate)
    only = None if args.only is None else set(args.only)
    runs = candidate.runs if only is None else [r for r in candidate.runs if (r.robot, r.seed) in only]
    command = "python benchmarks/paired.py " + " ".join(argv if argv is not None else sys.argv[1:])
    print(f"Candidate: commit {candidate.commit}, {safety.format_settings(candidate.settings) or 'the defaults'}\n")
    print(report(pair(baseline, runs), args.method, args.rule, command))


if __name__ == "__main__":
    main()
