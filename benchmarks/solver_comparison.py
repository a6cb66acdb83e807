"""QP backends compared in closed loop, in the manner of qpbenchmark, on the seeded random suites.

Every installed QP backend drives the same runs: :func:`vpf_qp.suites.random_human_arm` (a
moving human arm) and :func:`vpf_qp.suites.random_sphere_block` (a static sphere on the
straight path, Table 1's suite) for each robot and seed (``--suites``), simulated by :func:`vpf_qp.sim.simulate` with the improved fields and the
virtual target (the planner's full method), through :mod:`vpf_qp.sweep`. Per backend:

* success rate: runs that arrived without ever coming closer than d_safe;
* primal residual: the largest ``StepInfo.primal_residual`` over every step of every run
  (the command against the hard problem; the distance slack makes it nonzero when the hard
  problem was infeasible);
* fallback rate: steps whose ``StepInfo.fallback`` is not None (distance slack or brake);
* median and p99 of the step time (``StepInfo.step_time``, wall clock) and of its thread CPU
  time, pooled over every step of every run;
* the shifted geometric mean of the runs' mean step times, shift 10 µs, relative to the best
  backend (1.0 is the fastest; qpbenchmark's measure of speed, which no single slow run
  dominates). Every run counts: the planner commands something at every step, a fallback
  included, so there is no failed run to penalise.

    python benchmarks/solver_comparison.py [--per-robot 4] [--robots mico2,jaco2,panda,ur5] [--suites ...] [--seed 0]
                                           [--horizon 25] [--solvers osqp,daqp] [--executor dask|serial]
                                           [--scheduler tcp://host:8786] [--workers 2]

``--horizon`` replaces the scenarios' own durations (straight-path time + 6 s), which the
slow-fast-slow profile often overruns before arriving (see benchmarks/table1.py, which uses 25 s).

writes ``solver_comparison.md``, ``solver_comparison.csv`` (one row per backend) and
``solver_comparison.png`` in ``--out``. The runs go to a Dask ``LocalCluster`` (one worker
process per core, one thread each) by default, or to an existing cluster with ``--scheduler``;
the rows are the same whatever the executor, except the timings. ``--executor serial`` keeps
the runs from sharing the cores: workers side by side inflate each other's wall-clock times
(the CPU times less so).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from vpf_qp import bench, solvers, sweep  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"
SHIFT = 10e-6  # s, of the shifted geometric mean
PLANNER = {"field": "improved", "oscillation": "virtual_target"}
#: The random suites of the earlier issues: a moving human arm (the closed-loop tests, the
#: safety suite's reaches) and a static sphere on the straight path (Table 1).
SUITES = ("random_human_arm", "random_sphere_block")
COLUMNS = (
    ("solver", "backend"), ("runs", "runs"), ("success_rate", "success"), ("arrived_rate", "arrived"),
    ("below_safe_runs", "runs below d_safe"), ("max_primal_residual", "max primal residual"),
    ("fallback_rate", "fallback steps"), ("step_median_us", "step median (µs)"), ("step_p99_us", "step p99 (µs)"),
    ("cpu_median_us", "CPU median (µs)"), ("cpu_p99_us", "CPU p99 (µs)"), ("qp_median_us", "QP median (µs)"),
    ("sgm_relative", "shifted geo. mean (rel.)"),
)


def shifted_geometric_mean(values: np.ndarray, shift: float = SHIFT) -> float:
    """``exp(mean(log(values + shift))) - shift``."""
    return float(np.exp(np.mean(np.log(np.asarray(values) + shift))) - shift)


def summarise(name: str, rows: list[dict]) -> dict:
    """One backend's line of the table, from its runs' rows."""
    steps = np.concatenate([r["step_times"] for r in rows])
    cpu = np.concatenate([r["cpu_times"] for r in rows])
    solve = np.concatenate([r["solve_times"] for r in rows])
    return {
        "solver": name, "runs": len(rows),
        "success_rate": float(np.mean([r["success"] for r in rows])),
        "arrived_rate": float(np.mean([r["arrived"] for r in rows])),
        "below_safe_runs": sum(r["safety_breaches"] > 0 for r in rows),
        "max_primal_residual": max(r["max_primal_residual"] for r in rows),
        "fallback_rate": sum(r["fallback_steps"] for r in rows) / steps.size,
        "step_median_us": float(np.median(steps)) * 1e6, "step_p99_us": float(np.percentile(steps, 99)) * 1e6,
        "cpu_median_us": float(np.median(cpu)) * 1e6, "cpu_p99_us": float(np.percentile(cpu, 99)) * 1e6,
        "qp_median_us": float(np.median(solve)) * 1e6,
        "sgm_s": shifted_geometric_mean(np.array([np.mean(r["step_times"]) for r in rows])),
    }


def chart(table: list[dict], path: Path) -> Path:
    """Median and p99 step time and the relative shifted geometric mean, per backend."""
    fig, (ax_t, ax_g) = plt.subplots(1, 2, figsize=(12, 4.5))
    names = [r["solver"] for r in table]
    x = np.arange(len(names))
    ax_t.bar(x - 0.2, [r["step_median_us"] for r in table], 0.4, label="step median")
    ax_t.bar(x + 0.2, [r["step_p99_us"] for r in table], 0.4, label="step p99")
    ax_t.bar(x - 0.2, [r["qp_median_us"] for r in table], 0.4, color="k", alpha=0.35, label="QP median (inside the step)")
    ax_t.set_xticks(x, names, rotation=30, ha="right")
    ax_t.set_ylabel("µs, wall clock")
    ax_t.legend(fontsize=8)
    ax_t.set_title("Closed-loop step time")
    ax_g.bar(x, [r["sgm_relative"] for r in table], 0.6)
    ax_g.set_xticks(x, names, rotation=30, ha="right")
    ax_g.set_ylabel(f"shifted geometric mean / best (shift {SHIFT * 1e6:g} µs)")
    ax_g.set_title("Relative speed (1 = fastest)")
    return bench.save_chart(fig, path)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--per-robot", type=int, default=4, help="random human-arm reaches per robot")
    parser.add_argument("--robots", default=",".join(bench.ROBOTS))
    parser.add_argument("--suites", default=",".join(SUITES), help=f"scenario generators of vpf_qp.sweep (default: {','.join(SUITES)})")
    parser.add_argument("--seed", type=int, default=0, help="first seed")
    parser.add_argument("--horizon", type=float, default=None,
                        help="duration of every run (s; default: the scenario's own, which is often too short to arrive)")
    parser.add_argument("--solvers", default=None, help="QP backends (default: every installed one)")
    sweep.add_executor_arguments(parser)
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args(argv)
    names = args.solvers.split(",") if args.solvers else [n for n in solvers.available() if solvers.get(n).kind == "qp"]
    suites = args.suites.split(",")
    unknown = [g for g in suites if g not in sweep.GENERATORS]
    if unknown:
        parser.error(f"unknown suites {unknown}; expected some of {list(sweep.GENERATORS)}")
    tasks = [sweep.Task(robot, args.seed + i, generator, planner={**PLANNER, "solver": name}, duration=args.horizon)
             for generator in suites for robot in args.robots.split(",") for i in range(args.per_robot) for name in names]
    env = bench.environment()
    rows = sweep.run(tasks, **sweep.executor_options(args))
    env["load average at the end"] = bench.environment()["load average (1, 5, 15 min)"]
    table = [summarise(name, [r for r in rows if r["solver"] == name]) for name in names]
    best = min(r["sgm_s"] for r in table)
    table = sorted(({**r, "sgm_relative": r["sgm_s"] / best} for r in table), key=lambda r: r["sgm_relative"])
    horizon = "the scenario's own" if args.horizon is None else f"{args.horizon:g} s"
    intro = (f"{len(tasks) // len(names)} runs per backend: {', '.join(suites)} seeds {args.seed}-{args.seed + args.per_robot - 1} "
             f"on {args.robots}, dt = the scenario's (0.02 s for the human arm, 0.1 s for the sphere), "
             f"horizon {horizon}, improved fields + virtual target; executor {args.executor}. "
             f"Success: arrived and min distance >= d_safe. Shifted geometric mean of the runs' mean step "
             f"times, shift {SHIFT * 1e6:g} µs, over the best backend's.\n\n")
    md, csv_path = bench.write_report(args.out / "solver_comparison", "QP backends in closed loop", env,
                                      [("Per backend", intro + bench.markdown_table(table, COLUMNS))], table)
    png = chart(table, args.out / "solver_comparison.png")
    print(md.read_text())
    print(f"Wrote {md}, {csv_path}, {png}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
