"""The paper's Table 1 (traditional VPF vs improved VPF), reproduced and extended, measured.

Rows (methods):

1. ``trad_pinv``     -- traditional VPF, no oscillation handling, the paper's pseudo-inverse (Eq. 4);
2. ``impr_pinv``     -- improved VPF, no oscillation handling, pseudo-inverse;
3. ``impr_vt_pinv``  -- improved VPF with the virtual target (the paper's full method);
4-6. ``trad_tsvd``, ``impr_tsvd``, ``impr_vt_tsvd`` -- the same three with the pseudo-inverse
   read as a truncated SVD (singular values <= ``TSVD_CUTOFF`` = 0.01 m/rad dropped);
7. ``impr_vt_qp``    -- improved VPF with the virtual target, resolved by the default QP backend.

Scenario sets: the paper's three built-in scenarios (``free``, ``oscillation``, ``human_arm``)
each alone, run at their own dt, duration and parameter overrides (only the method is
replaced), and a seeded random suite per robot (``mico2``, ``jaco2``, ``panda``, ``ur5``):
half static spheres generated here (radius 0.04-0.08 m, centre on or within 3 cm of the
straight end-effector path at 30-70 % of its length), half moving human arms from
:func:`vpf_qp.suites.random_human_arm`. The random suite runs at ``--dt-sphere`` and ``--dt-arm``
(both 0.1 s by default: the paper's step of its sphere scenario; its human-arm scenario used
0.05 s, which doubles the run time beyond the ~25 min budget on a shared 2-core machine) for
``--horizon`` seconds (25 s): the suite's own durations (straight-path
time at the plateau speed + 4 s) are shorter than the slow-fast-slow profile needs to arrive
even without an obstacle, so they are replaced by one horizon for every random scenario.

Columns: see ``COLUMNS`` below and docs/table1.md. Step times are ``StepInfo.step_time`` (the
whole planner step, look-ahead included, wall clock) pooled over every step of every run of
the set, and the same call's thread CPU time (``time.thread_time``), which other processes on
the machine do not inflate.

    python benchmarks/table1.py [--per-robot 100] [--robots mico2,jaco2,panda,ur5] [--seed 0]
                                [--builtins free,oscillation,human_arm]
                                [--dt-sphere 0.1] [--dt-arm 0.1] [--horizon 25] [--jobs 2] [--quick] [--runs-csv PATH]
                                [--set NAME=VALUE ...]

writes ``benchmarks/results/table1.md`` and ``benchmarks/results/table1.csv``.
"""

from __future__ import annotations

import argparse
import csv
import functools
import math
import multiprocessing
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vpf_qp import metrics, scenarios, sim, solvers
from vpf_qp.bench import environment
from vpf_qp.config import PlannerConfig
from vpf_qp.planner import Planner
from vpf_qp.robots import load_robot
from vpf_qp.scenarios import Scenario
from vpf_qp.suites import random_human_arm, random_sphere_block

ROOT = Path(__file__).resolve().parent
RESULTS = ROOT / "results"
ROBOTS = ("mico2", "jaco2", "panda", "ur5")
BUILTIN = ("free", "oscillation", "human_arm")
#: The paper's "safe distance" of Table 1: the outer radius of the repulsive field (m).
PAPER_SAFE_DISTANCE = PlannerConfig().d_f
DEFAULT_DT_ARM = 0.1
DEFAULT_DT_SPHERE = 0.1
DEFAULT_HORIZON = 25.0


#: Singular-value cut-off (m/rad) of the "tsvd" rows: the pseudo-inverse of Eq. 4 read as a
#: truncated SVD (``PlannerConfig.pinv_cutoff``; the gain 1/s is then at most 100 rad/m). The
#: paper names no threshold; the "pinv" rows keep the default 1e-6, the literal inverse.
TSVD_CUTOFF = 0.01


@dataclass(frozen=True)
class Method:
    key: str
    label: str
    field: str
    oscillation: str
    solver: str  # "qp" means solvers.default()
    overrides: tuple[tuple[str, float], ...] = ()  # PlannerConfig fields replaced for this method


_TSVD = (("pinv_cutoff", TSVD_CUTOFF),)
METHODS = (
    Method("trad_pinv", "traditional VPF, pinv", "traditional", "none", "pinv"),
    Method("impr_pinv", "improved VPF, pinv", "improved", "none", "pinv"),
    Method("impr_vt_pinv", "improved VPF + virtual target, pinv (paper)", "improved", "virtual_target", "pinv"),
    Method("trad_tsvd", f"traditional VPF, pinv truncated at {TSVD_CUTOFF} m/rad", "traditional", "none", "pinv", _TSVD),
    Method("impr_tsvd", f"improved VPF, pinv truncated at {TSVD_CUTOFF} m/rad", "improved", "none", "pinv", _TSVD),
    Method(
        "impr_vt_tsvd",
        f"improved VPF + virtual target, pinv truncated at {TSVD_CUTOFF} m/rad (paper, truncated SVD)",
        "improved", "virtual_target", "pinv", _TSVD,
    ),
    Method("impr_vt_qp", "improved VPF + virtual target, QP (ours)", "improved", "virtual_target", "qp"),
)


# --------------------------------------------------------------------------------------------
# The random static-sphere suite


def random_sphere(robot, seed: int, *, dt: float = DEFAULT_DT_SPHERE, horizon: float = DEFAULT_HORIZON) -> Scenario:
    """The sphere half of the random suite: :func:`vpf_qp.suites.random_sphere_block` run for ``horizon`` s."""
    return random_sphere_block(robot, seed, dt=dt, duration=horizon)


# --------------------------------------------------------------------------------------------
# Running


class _TimedPlanner:
    """The planner as :func:`vpf_qp.sim.simulate` sees it, recording each step's ``step_time``."""

    def __init__(self, planner: Planner) -> None:
        self.planner = planner
        self.config = planner.config
        self.step_times: list[float] = []
        self.cpu_times: list[float] = []
        self.detour_steps = 0

    def reset(self) -> None:
        self.planner.reset()
        self.step_times = []
        self.cpu_times = []
        self.detour_steps = 0

    def step(self, q, goal, obstacles=(), dt=0.01):
        cpu = time.thread_time()
        step = self.planner.step(q, goal, obstacles, dt)
        self.cpu_times.append(time.thread_time() - cpu)
        self.step_times.append(step.info.step_time)
        self.detour_steps += step.info.mode == "detour"
        return step


_ROBOTS: dict = {}


def _robot(name: str):
    if name not in _ROBOTS:
        _ROBOTS[name] = load_robot(name)
    return _ROBOTS[name]


def build_scenario(task: tuple) -> tuple[Scenario, float | None, float | None]:
    """``task`` = (set kind, robot, seed, dt, horizon) -> (scenario, dt, duration) for simulate."""
    kind, robot_name, seed, dt, horizon = task
    if kind == "builtin":
        return scenarios.load(seed), None, None
    robot = _robot(robot_name)
    if kind == "sphere":
        return random_sphere(robot, seed, dt=dt, horizon=horizon), dt, horizon
    if kind == "arm":
        return random_human_arm(robot, seed, dt=dt), dt, horizon
    raise ValueError(kind)


def run_task(task: tuple, methods: tuple[Method, ...] = METHODS, overrides: tuple[tuple[str, float], ...] = ()) -> list[dict]:
    """Every method on one scenario: one record per method (metrics, stop reason, step times).
    ``overrides`` replace ``PlannerConfig`` fields for every method (``--set``), before the
    method's own."""
    kind, robot_name, seed, _, _ = task
    scenario, dt, duration = build_scenario(task)
    robot = _robot(scenario.robot)
    config = scenario.config()
    records = []
    for method in methods:
        solver = solvers.default() if method.solver == "qp" else method.solver
        changes = {**dict(overrides), **dict(method.overrides)}
        method_config = config.replace(**changes) if changes else config
        timed = _TimedPlanner(Planner(robot, method_config, solver=solver, field=method.field, oscillation=method.oscillation))
        record = {"kind": kind, "robot": scenario.robot, "seed": seed, "scenario": scenario.name, "method": method.key, "solver": solver}
        t0 = time.perf_counter()
        try:
            tr = sim.simulate(robot, timed, scenario, dt=dt, duration=duration)
        except Exception as exc:  # a crash is a result too: counted, not hidden
            record.update(error=f"{type(exc).__name__}: {exc}", wall=time.perf_counter() - t0, step_times=np.zeros(0), cpu_times=np.zeros(0))
            records.append(record)
            continue
        m = metrics.evaluate(tr, config, robot)
        record.update(
            error="",
            wall=time.perf_counter() - t0,
            stop_reason=m.stop_reason,
            arrived=m.arrived,
            time_to_goal=m.time_to_goal,
            path_length=m.path_length,
            min_distance=m.min_distance,
            below_safe=m.min_distance < config.d_safe,
            below_paper_safe=m.min_distance < PAPER_SAFE_DISTANCE,
            collided=m.collisions > 0 or m.stop_reason == "collision",
            field_reentries=m.field_reentries,
            approach_reversals=m.approach_reversals,
            jerk_rms=m.jerk_rms,
            peak_joint_speed=float(np.max(np.abs(tr.dq))),
            velocity_limit_violated=bool(m.velocity_limit_violations),
            position_limit_violated=bool(m.position_limit_violations),
            detoured=timed.detour_steps > 0,
            final_goal_distance=float(np.linalg.norm(tr.goal_position - tr.ee[-1])),
            step_times=np.asarray(timed.step_times, dtype=np.float64),
            cpu_times=np.asarray(timed.cpu_times, dtype=np.float64),
        )
        records.append(record)
    return records


# --------------------------------------------------------------------------------------------
# Aggregation

COLUMNS = (
    ("set", "set"),
    ("method", "method"),
    ("runs", "runs"),
    ("goal_rate", "goal reached"),
    ("reentries_mean", "field re-entries (mean)"),
    ("reversals_mean", "approach reversals (mean)"),
    ("oscillation_rate", "runs with a re-entry"),
    ("below_dsafe_rate", "min d < d_safe 0.05 m"),
    ("below_df_rate", "min d < 0.15 m (paper's safe distance)"),
    ("collision_rate", "collision"),
    ("time_to_goal_median", "time to goal (s, median of arrivals)"),
    ("path_length_median", "path length (m, median of arrivals)"),
    ("jerk_rms_median", "jerk RMS (rad/s^3, median)"),
    ("step_us_median", "step median (us)"),
    ("step_us_p99", "step p99 (us)"),
    ("cpu_us_median", "step CPU median (us)"),
    ("cpu_us_p99", "step CPU p99 (us)"),
)
DIAGNOSTICS = (
    ("set", "set"),
    ("method", "method"),
    ("timeout_rate", "timeout"),
    ("error_runs", "errors"),
    ("detour_rate", "detour used"),
    ("vel_limit_rate", "|dq| > dq_max"),
    ("pos_limit_rate", "q outside limits"),
    ("peak_dq_median", "peak |dq| (rad/s, median)"),
    ("peak_dq_max", "peak |dq| (rad/s, max)"),
    ("min_distance_median", "min d (m, median)"),
    ("final_goal_distance_median", "final goal distance of non-arrivals (m, median)"),
)


def _median(values) -> float:
    values = [v for v in values if v is not None and math.isfinite(v)]
    return float(np.median(values)) if values else float("nan")


def summarise(set_name: str, method: Method, records: list[dict]) -> dict:
    ok = [r for r in records if not r["error"]]
    arrived = [r for r in ok if r["arrived"]]
    n = len(ok)

    def rate(key):
        return sum(bool(r[key]) for r in ok) / n if n else float("nan")

    times = np.concatenate([r["step_times"] for r in records]) if records else np.zeros(0)
    cpu = np.concatenate([r["cpu_times"] for r in records]) if records else np.zeros(0)
    return {
        "set": set_name,
        "method": method.key,
        "runs": len(records),
        "error_runs": len(records) - n,
        "goal_rate": rate("arrived"),
        "reentries_mean": float(np.mean([r["field_reentries"] for r in ok])) if n else float("nan"),
        "reversals_mean": float(np.mean([r["approach_reversals"] for r in ok])) if n else float("nan"),
        "oscillation_rate": sum(r["field_reentries"] > 0 for r in ok) / n if n else float("nan"),
        "below_dsafe_rate": rate("below_safe"),
        "below_df_rate": rate("below_paper_safe"),
        "collision_rate": rate("collided"),
        "time_to_goal_median": _median(r["time_to_goal"] for r in arrived),
        "path_length_median": _median(r["path_length"] for r in arrived),
        "jerk_rms_median": _median(r["jerk_rms"] for r in ok),
        "step_us_median": float(np.median(times) * 1e6) if times.size else float("nan"),
        "step_us_p99": float(np.percentile(times, 99) * 1e6) if times.size else float("nan"),
        "cpu_us_median": float(np.median(cpu) * 1e6) if cpu.size else float("nan"),
        "cpu_us_p99": float(np.percentile(cpu, 99) * 1e6) if cpu.size else float("nan"),
        "timeout_rate": sum(r["stop_reason"] == "timeout" for r in ok) / n if n else float("nan"),
        "detour_rate": rate("detoured"),
        "vel_limit_rate": rate("velocity_limit_violated"),
        "pos_limit_rate": rate("position_limit_violated"),
        "peak_dq_median": _median(r["peak_joint_speed"] for r in ok),
        "peak_dq_max": max((r["peak_joint_speed"] for r in ok), default=float("nan")),
        "min_distance_median": _median(r["min_distance"] for r in ok),
        "final_goal_distance_median": _median(r["final_goal_distance"] for r in ok if not r["arrived"]),
    }


def _fmt(key: str, value) -> str:
    if isinstance(value, str):
        return value
    if isinstance(value, (int, np.integer)):
        return str(value)
    if value is None or not math.isfinite(value):
        return "inf" if value == math.inf else "-"
    if key.endswith("_rate"):
        return f"{100 * value:.0f} %"
    if key.startswith(("step_us", "cpu_us")):
        return f"{value:.0f}"
    if key in ("jerk_rms_median", "peak_dq_max", "peak_dq_median"):
        return f"{value:.3g}"
    if key in ("time_to_goal_median",):
        return f"{value:.1f}"
    return f"{value:.2f}" if key.endswith("_mean") else f"{value:.3f}"


def markdown_table(rows: list[dict], columns) -> str:
    lines = ["| " + " | ".join(label for _, label in columns) + " |", "|" + "---|" * len(columns)]
    previous = None
    for row in rows:
        cells = [_fmt(key, row[key]) for key, _ in columns]
        if row["set"] == previous:
            cells[0] = ""
        previous = row["set"]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


# --------------------------------------------------------------------------------------------
# Command line


def tasks_for(robots, per_robot: int, seed: int, dt_sphere: float, dt_arm: float, horizon: float, builtin=BUILTIN) -> list[tuple]:
    tasks = [("builtin", None, name, None, None) for name in builtin]
    n_sphere, n_arm = (per_robot + 1) // 2, per_robot // 2
    for robot in robots:
        tasks += [("sphere", robot, seed + i, dt_sphere, horizon) for i in range(n_sphere)]
        tasks += [("arm", robot, seed + i, dt_arm, horizon) for i in range(n_arm)]
    return tasks


def set_names(record: dict) -> list[str]:
    """The sets a run belongs to: a built-in scenario, or its robot's suite, its kind's and all."""
    if record["kind"] == "builtin":
        return [f"builtin: {record['seed']}"]
    kind = "static sphere" if record["kind"] == "sphere" else "human arm"
    return [f"random {record['robot']}", f"random {kind} (all robots)", "random: all"]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--per-robot", type=int, default=100, help="random scenarios per robot (half spheres, half human arms)")
    parser.add_argument("--robots", default=",".join(ROBOTS))
    parser.add_argument("--builtins", default=",".join(BUILTIN), help="built-in scenarios to run alone ('' for none)")
    parser.add_argument("--seed", type=int, default=0, help="first seed of each random suite")
    parser.add_argument("--dt-sphere", type=float, default=DEFAULT_DT_SPHERE, help="control period of the random spheres (s)")
    parser.add_argument("--dt-arm", type=float, default=DEFAULT_DT_ARM, help="control period of the random human arms (s)")
    parser.add_argument("--horizon", type=float, default=DEFAULT_HORIZON, help="duration of every random scenario (s)")
    parser.add_argument("--jobs", type=int, default=2, help="worker processes")
    parser.add_argument("--quick", action="store_true", help="6 random scenarios per robot, for a look")
    parser.add_argument("--out", type=Path, default=RESULTS, help="directory of table1.md and table1.csv")
    parser.add_argument("--runs-csv", type=Path, default=None, help="also write one row per run here")
    parser.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                        help="replace a numeric PlannerConfig field for every method, e.g. oscillation_hysteresis=0.001")
    args = parser.parse_args(argv)
    per_robot = 6 if args.quick else args.per_robot
    overrides = []
    for item in args.set:
        name, _, value = item.partition("=")
        overrides.append((name.strip(), float(value)))
    PlannerConfig().replace(**dict(overrides))  # refuse an unknown field or bad value before any run
    overrides = tuple(overrides)
    robots = [r.strip() for r in args.robots.split(",") if r.strip()]
    builtin = [b.strip() for b in args.builtins.split(",") if b.strip()]
    tasks = tasks_for(robots, per_robot, args.seed, args.dt_sphere, args.dt_arm, args.horizon, builtin)
    print(f"table1: {len(tasks)} scenarios x {len(METHODS)} methods, {args.jobs} job(s)", file=sys.stderr, flush=True)

    start = time.perf_counter()
    records: list[dict] = []
    if args.jobs > 1:
        with multiprocessing.get_context("fork").Pool(args.jobs) as pool:
            for i, result in enumerate(pool.imap_unordered(functools.partial(run_task, overrides=overrides), tasks, chunksize=1), 1):
                records += result
                if i % 20 == 0 or i == len(tasks):
                    print(f"  {i}/{len(tasks)} scenarios, {time.perf_counter() - start:.0f} s", file=sys.stderr, flush=True)
    else:
        for i, task in enumerate(tasks, 1):
            records += run_task(task, overrides=overrides)
            if i % 20 == 0 or i == len(tasks):
                print(f"  {i}/{len(tasks)} scenarios, {time.perf_counter() - start:.0f} s", file=sys.stderr, flush=True)
    wall = time.perf_counter() - start

    order = [f"builtin: {name}" for name in builtin] + [f"random {r}" for r in robots]
    order += ["random static sphere (all robots)", "random human arm (all robots)", "random: all"]
    groups: dict[tuple[str, str], list[dict]] = {}
    for r in records:
        for s in set_names(r):
            groups.setdefault((s, r["method"]), []).append(r)
    rows = [summarise(s, m, groups[(s, m.key)]) for s in order for m in METHODS if (s, m.key) in groups]

    env = environment()
    args.out.mkdir(parents=True, exist_ok=True)
    keys = list(dict.fromkeys([k for k, _ in COLUMNS] + [k for k, _ in DIAGNOSTICS]))
    with open(args.out / "table1.csv", "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(keys)
        for row in rows:
            writer.writerow([row[k] for k in keys])
    legend = "\n".join(f"* `{m.key}`: {m.label}" for m in METHODS)
    errors = sorted({r["error"] for r in records if r["error"]})
    text = f"""# Table 1, measured

* date: {env['date']}
* machine: {env['machine']}; load average (1, 5, 15 min) at the end {env['load average (1, 5, 15 min)']}
* Python {env['python']}; {env['versions']}; QP backend `{env['default QP']}`
* code: {env['commit']}
* command: `python benchmarks/table1.py {' '.join(argv if argv is not None else sys.argv[1:])}`
* random suite: {per_robot} scenarios per robot ({(per_robot + 1) // 2} static spheres, {per_robot // 2} human arms), robots {', '.join(robots)}, seeds {args.seed}..{args.seed + (per_robot + 1) // 2 - 1}, dt = {args.dt_sphere} s (spheres) / {args.dt_arm} s (human arms), horizon {args.horizon} s; built-ins at their own dt and duration
* wall time: {wall:.0f} s with {args.jobs} job(s) ({len(records)} runs)

Methods:

{legend}

Rates are fractions of runs. "min d" is the smallest link-to-obstacle surface distance measured
by the simulator. Re-entries and approach reversals are `vpf_qp.metrics` (hysteresis 1 mm,
1 mm/s). Step times: `StepInfo.step_time` (wall clock, so inflated by whatever else runs on
the machine) and the thread CPU time of the same call, pooled over every step of the set.

{markdown_table(rows, COLUMNS)}

## Diagnostics

{markdown_table(rows, DIAGNOSTICS)}
"""
    if errors:
        text += "\nErrors raised by runs:\n\n" + "\n".join(f"* `{e}`" for e in errors) + "\n"
    (args.out / "table1.md").write_text(text)
    if args.runs_csv is not None:
        run_keys = list(dict.fromkeys(k for r in records for k in r if k not in ("step_times", "cpu_times")))
        with open(args.runs_csv, "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=run_keys + ["step_us_median"])
            writer.writeheader()
            for r in records:
                row = {k: r.get(k, "") for k in run_keys}
                row["step_us_median"] = float(np.median(r["step_times"]) * 1e6) if len(r["step_times"]) else ""
                writer.writerow(row)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
