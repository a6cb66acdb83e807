"""Real-time control step: time per robot x backend, with and without look-ahead, vs obstacles, vs DoF.

The scene and the timing loop are :mod:`vpf_qp.bench`'s (the code behind ``vpf-qp bench``):
a human arm (3 capsules) and a sphere inside the repulsive field from the first step, the arm
put back at the start every 100 steps, ``q`` integrated each step. Three measurements:

1. each robot (mico2, jaco2, panda, ur5) x each installed backend, look-ahead on
   (``oscillation="virtual_target"``) and off (``"none"``): step and QP-only time; the
   headline rows (the default QP and ``pinv``) over ``--steps``, the other backends over
   ``--other-steps``;
2. the Mico2 with the default QP against the obstacle count (1, 4, 16, 64 capsules: the sphere
   alone, then the human arm and the sphere plus capsules out of range), over ``--steps``;
3. DoF: the Panda (7) against the Mico2 (6), from the rows of 1;
4. where a step's time goes: each stage of the Mico2 step (default QP, look-ahead off) timed
   in place, inside ``--stage-steps`` real steps (:func:`stages`).

Each row has the wall-clock time (``time.perf_counter_ns``) and the thread CPU time
(``time.thread_time_ns``) of the same calls: on a loaded machine the wall clock includes
time the process waited for a core; the CPU time does not.

    python benchmarks/step_timing.py [--steps 10000] [--other-steps 300] [--robots mico2,panda]
                                     [--solvers daqp_native,pinv] [--out benchmarks/results]

writes ``step_timing.md``, ``step_timing.csv`` and ``step_timing.png`` in ``--out``.
"""

from __future__ import annotations

import argparse
import contextlib
import time
from pathlib import Path

import numpy as np

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from vpf_qp import bench, fields, qp, solvers  # noqa: E402
from vpf_qp import planner as planner_module  # noqa: E402
from vpf_qp.planner import Planner  # noqa: E402
from vpf_qp.sweep import ProgressBar  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"
COLUMNS = (
    ("robot", "robot"), ("nv", "nv"), ("solver", "backend"), ("lookahead", "look-ahead"), ("obstacles", "capsules"),
    ("steps", "steps"), ("step_median_us", "step median (µs)"), ("step_p99_us", "step p99 (µs)"),
    ("step_max_us", "step max (µs)"), ("cpu_median_us", "CPU median (µs)"), ("cpu_p99_us", "CPU p99 (µs)"),
    ("qp_median_us", "QP or pinv median (µs)"), ("qp_p99_us", "QP or pinv p99 (µs)"), ("qp_max_us", "QP or pinv max (µs)"),
    ("distance_rows", "distance rows"), ("closest_m", "closest (m)"), ("fallback_steps", "fallbacks"),
)
OSCILLATION = {True: "virtual_target", False: "none"}
#: The project's goals (issue "Real-time control step and solver comparison").
GOAL_MEDIAN_LOOKAHEAD_US = 150.0
GOAL_P99_LOOKAHEAD_US = 400.0
GOAL_MEDIAN_NO_LOOKAHEAD_US = 80.0
GOAL_OBSTACLE_RATIO = 3.0
GOAL_DOF_RATIO = 1.3


def measure(robots: list[str], names: list[str], headline: set[str], steps: int, other_steps: int) -> tuple[list[dict], list[dict]]:
    """Rows of measurements 1 (robot x backend x look-ahead) and 2 (obstacle count)."""
    jobs = [(robot, name, lookahead, bench.scene(robot)) for robot in robots for name in names for lookahead in (True, False)]
    counts = [(n, lookahead) for n in bench.OBSTACLE_COUNTS for lookahead in (True, False)]
    bar = ProgressBar(len(jobs) + len(counts), "step timing")
    rows = []
    for robot, name, lookahead, scene in jobs:
        bar.update(0, f"{robot} {name} look-ahead {'on' if lookahead else 'off'}")
        rows.append(bench.time_steps(name, steps if name in headline else other_steps, scene, OSCILLATION[lookahead]).summary())
        bar.update()
    default = solvers.default()
    by_count = []
    for n, lookahead in counts:
        bar.update(0, f"{n} capsules look-ahead {'on' if lookahead else 'off'}")
        same = [r for r in rows if r["robot"] == "mico2" and r["solver"] == default and r["lookahead"] == lookahead
                and r["obstacles"] == n and r["steps"] == steps]
        by_count.append(same[0] if same else bench.time_steps(default, steps, bench.scene("mico2", n), OSCILLATION[lookahead]).summary())
        bar.update()
    bar.close()
    return rows, by_count


#: Each stage of the breakdown: its label, and where the planner finds the callable (a module
#: or the planner's own attribute path, and the name). Timed in place, inside real steps.
STAGES = (
    ("pack obstacles", planner_module, "pack_obstacles"),
    ("kinematics: Robot.update (Pinocchio)", "robot", "update"),
    ("distances", planner_module, "capsule_distances"),
    ("pairs in range, point Jacobians", "", "_pairs"),
    ("attraction", "", "_attraction"),
    ("repulsion (fields)", fields, "combine_repulsion"),
    ("joint bounds: position limit", "position_limit", "bounds"),
    ("joint bounds: intersection", planner_module, "intersect_by_priority"),
    ("distance rows", "distance_limit", "rows"),
    ("cost terms", "", "_cost_terms"),
    ("compose QP", qp, "compose"),
    ("QP solve (backend, its data check included)", "backend", "solve"),
    ("answer check", qp, "_checked"),
)


@contextlib.contextmanager
def _timed_stages(planner: Planner, record: dict[str, list[int]]):
    """Wrap each of :data:`STAGES` so that every call inside ``planner.step`` adds its wall time
    (ns) to ``record[label]``; restored on exit."""
    restore = []
    for label, owner, name in STAGES:
        if isinstance(owner, str):  # an attribute path from the planner: patch the instance
            target = planner
            for part in filter(None, owner.split(".")):
                target = getattr(target, part)
        else:
            target = owner
        original = getattr(target, name)
        times = record.setdefault(label, [])

        def timed(*args, _original=original, _times=times, **kwargs):
            t0 = time.perf_counter_ns()
            result = _original(*args, **kwargs)
            _times.append(time.perf_counter_ns() - t0)
            return result

        had_own = isinstance(owner, str) and name in vars(target)
        setattr(target, name, timed)
        restore.append((target, name, original, isinstance(owner, str) and not had_own))
    try:
        yield
    finally:
        for target, name, original, drop in reversed(restore):
            if drop:
                delattr(target, name)  # back to the class's method
            else:
                setattr(target, name, original)


def stages(steps: int) -> list[dict]:
    """Where a Mico2 step's time goes (default QP, look-ahead off), measured inside real steps.

    Each stage of :data:`STAGES` is wrapped with a timer while the benchmark scene runs
    ``steps`` steps; a stage's time is its median call times its calls per step (µs per
    step). The wrappers add about a microsecond each, so the whole step is timed
    again without them; "rest" is that step minus the stages (the step's own bookkeeping: input
    checks, goal cache, mode logic, diagnostics, glue between stages).
    """
    scene = bench.scene("mico2")
    record: dict[str, list[int]] = {}
    planner = Planner(scene.robot, scene.config)
    with _timed_stages(planner, record):
        _run(planner, scene, steps)
    whole = bench.time_steps(solvers.default(), steps, scene, "none").summary()["step_median_us"]
    calls = bench.WARMUP_STEPS + steps
    missed = [label for label, _, _ in STAGES if len(record[label]) < calls]
    if missed:  # the step no longer goes through these: the breakdown would be wrong
        raise RuntimeError(f"stages not called on every step: {missed}")
    rows = [{"stage": label, "us_per_step": float(np.median(record[label])) / 1e3 * len(record[label]) / calls}
            for label, _, _ in STAGES]
    rows.append({"stage": "rest of the step", "us_per_step": max(0.0, whole - sum(r["us_per_step"] for r in rows))})
    rows.append({"stage": "whole step (median, no wrappers)", "us_per_step": whole})
    for r in rows:
        r["share"] = r["us_per_step"] / whole
    return rows


def _run(planner: Planner, scene: bench.Scene, steps: int) -> None:
    """The timing loop of :func:`vpf_qp.bench.time_steps`, untimed: the same resets and integration."""
    q = scene.q_start
    for i in range(bench.WARMUP_STEPS + steps):
        if i % bench.EPISODE_STEPS == 0:
            q = scene.q_start
            planner.reset()
        q = scene.robot.integrate(q, planner.step(q, scene.goal, scene.obstacles, bench.DT).dq, bench.DT)


def _row(rows: list[dict], **match) -> dict | None:
    found = [r for r in rows if all(r[k] == v for k, v in match.items())]
    return found[0] if found else None


def ratios(rows: list[dict], key: str, base: dict, name: str) -> list[dict]:
    """``rows`` with a column ``name``: their ``key`` over ``base``'s."""
    return [{**r, name: r[key] / base[key]} for r in rows]


def goals(rows: list[dict], by_count: list[dict]) -> list[dict]:
    """The project's step-time goals against the measurements (wall clock and CPU time)."""
    default = solvers.default()
    on = _row(rows, robot="mico2", solver=default, lookahead=True)
    off = _row(rows, robot="mico2", solver=default, lookahead=False)
    one, many = _row(by_count, obstacles=1, lookahead=True), _row(by_count, obstacles=64, lookahead=True)
    panda = _row(rows, robot="panda", solver=default, lookahead=True)
    checks = []

    def check(goal: str, target: float, wall: float, cpu: float, unit: str) -> None:
        checks.append({"goal": goal, "target": f"<= {target:g}{unit}", "wall": wall, "cpu": cpu,
                       "met (wall)": wall <= target, "met (CPU)": cpu <= target, "wall / target": wall / target})

    if on:
        check("Mico2, default QP, look-ahead on: median", GOAL_MEDIAN_LOOKAHEAD_US, on["step_median_us"], on["cpu_median_us"], " µs")
        check("Mico2, default QP, look-ahead on: p99", GOAL_P99_LOOKAHEAD_US, on["step_p99_us"], on["cpu_p99_us"], " µs")
    if off:
        check("Mico2, default QP, no look-ahead: median", GOAL_MEDIAN_NO_LOOKAHEAD_US, off["step_median_us"], off["cpu_median_us"], " µs")
    if one and many:
        check("64 capsules / 1 capsule (median)", GOAL_OBSTACLE_RATIO, many["step_median_us"] / one["step_median_us"],
              many["cpu_median_us"] / one["cpu_median_us"], "x")
    if on and panda:
        check("Panda / Mico2 (median, look-ahead on)", GOAL_DOF_RATIO, panda["step_median_us"] / on["step_median_us"],
              panda["cpu_median_us"] / on["cpu_median_us"], "x")
    return checks


def chart(rows: list[dict], by_count: list[dict], path: Path) -> Path:
    """Median and p99 step time per backend and robot (look-ahead on), and against the obstacle count."""
    fig, (ax_b, ax_n) = plt.subplots(1, 2, figsize=(13, 4.8), gridspec_kw={"width_ratios": [2.2, 1]})
    on = [r for r in rows if r["lookahead"]]
    names = list(dict.fromkeys(r["solver"] for r in on))
    robots = list(dict.fromkeys(r["robot"] for r in on))
    width = 0.8 / len(robots)
    for i, robot in enumerate(robots):
        mine = [_row(on, robot=robot, solver=n) for n in names]
        x = [j + (i - (len(robots) - 1) / 2) * width for j in range(len(names))]
        bars = ax_b.bar(x, [r["step_median_us"] for r in mine], width, label=f"{robot} median")
        ax_b.scatter(x, [r["step_p99_us"] for r in mine], marker="_", s=120, color=bars.patches[0].get_facecolor(), zorder=3)
    ax_b.axhline(GOAL_MEDIAN_LOOKAHEAD_US, color="k", ls="--", lw=1, label=f"goal median {GOAL_MEDIAN_LOOKAHEAD_US:g} µs")
    ax_b.set_xticks(range(len(names)), names, rotation=30, ha="right")
    ax_b.set_ylabel("planner.step, wall clock (µs)")
    ax_b.set_title("Step time per backend, look-ahead on (bars: median, ticks: p99)")
    ax_b.legend(fontsize=8, ncol=2)
    for lookahead, style in ((True, "o-"), (False, "s--")):
        mine = sorted((r for r in by_count if r["lookahead"] == lookahead), key=lambda r: r["obstacles"])
        n = [r["obstacles"] for r in mine]
        ax_n.plot(n, [r["step_median_us"] for r in mine], style, label=f"median, look-ahead {'on' if lookahead else 'off'}")
        ax_n.plot(n, [r["cpu_median_us"] for r in mine], style, alpha=0.4, label=f"CPU median, look-ahead {'on' if lookahead else 'off'}")
    ax_n.set_xscale("log", base=2)
    ax_n.set_xticks(list(bench.OBSTACLE_COUNTS), [str(n) for n in bench.OBSTACLE_COUNTS])
    ax_n.set_xlabel("obstacle capsules")
    ax_n.set_ylabel("µs")
    ax_n.set_ylim(bottom=0)
    ax_n.set_title(f"Mico2, {solvers.default()}")
    ax_n.legend(fontsize=8)
    return bench.save_chart(fig, path)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=10_000, help="timed steps of the headline rows (default QP, pinv)")
    parser.add_argument("--other-steps", type=int, default=300, help="timed steps of the other backends")
    parser.add_argument("--robots", default=",".join(bench.ROBOTS))
    parser.add_argument("--solvers", default=None, help="backends (default: every installed one)")
    parser.add_argument("--stage-steps", type=int, default=3000, help="steps of the time breakdown by stage")
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args(argv)
    robots = args.robots.split(",")
    names = args.solvers.split(",") if args.solvers else solvers.available()
    env_before = bench.environment()
    rows, by_count = measure(robots, names, {solvers.default(), "pinv"}, args.steps, args.other_steps)
    breakdown = stages(args.stage_steps)
    env = {**env_before, "load average at the end": bench.environment()["load average (1, 5, 15 min)"]}

    one = _row(by_count, obstacles=1, lookahead=True)
    count_rows = ratios(sorted(by_count, key=lambda r: (not r["lookahead"], r["obstacles"])), "step_median_us", one, "ratio") if one else by_count
    dof = [r for r in rows if r["robot"] in ("mico2", "panda") and r["solver"] == solvers.default()]
    dof_rows = []
    for lookahead in (True, False):
        base = _row(dof, robot="mico2", lookahead=lookahead)
        dof_rows += ratios([r for r in dof if r["lookahead"] == lookahead], "step_median_us", base, "ratio") if base else []
    keep = ("robot", "nv", "solver", "lookahead", "obstacles", "steps", "step_median_us", "step_p99_us")
    ratio_columns = (*(c for c in COLUMNS if c[0] in keep), ("ratio", "median / reference"),
                     *(c for c in COLUMNS if c[0] in ("cpu_median_us", "qp_median_us", "distance_rows")))
    sections = [
        ("Goals", bench.markdown_table(goals(rows, by_count), (
            ("goal", "goal"), ("target", "target"), ("wall", "measured (wall)"), ("met (wall)", "met (wall)"),
            ("cpu", "measured (CPU)"), ("met (CPU)", "met (CPU)"), ("wall / target", "wall / target")))),
        ("Per robot and backend", "Headline rows (" + ", ".join(sorted({solvers.default(), "pinv"}))
         + f") over {args.steps} steps, the others over {args.other_steps}, after {bench.WARMUP_STEPS} of warm-up; "
         f"dt = {bench.DT:g} s.\n\n" + bench.markdown_table(rows, COLUMNS)),
        ("Against the obstacle count", "Mico2, default QP; 1 = the sphere alone, 4 = human arm + sphere, "
         "16 and 64 add capsules out of range. Ratio: median over the 1-capsule median with look-ahead on.\n\n"
         + bench.markdown_table(count_rows, ratio_columns)),
        ("Against the degrees of freedom", "Default QP; ratio: median over the Mico2's with the same look-ahead.\n\n"
         + bench.markdown_table(dof_rows, ratio_columns)),
        ("Where a step's time goes", f"Mico2, default QP, look-ahead off: each stage timed in place over "
         f"{args.stage_steps} steps (µs per step, wall clock; rest = the median step minus the stages).\n\n"
         + bench.markdown_table(breakdown, (("stage", "stage"), ("us_per_step", "µs per step"), ("share", "share of the step")))),
    ]
    args.out.mkdir(parents=True, exist_ok=True)
    md, csv_path = bench.write_report(args.out / "step_timing", "Control-step timing", env, sections,
                                      [*rows, *(r for r in by_count if r not in rows)])
    png = chart(rows, by_count, args.out / "step_timing.png")
    print(md.read_text())
    print(f"Wrote {md}, {csv_path}, {png}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
