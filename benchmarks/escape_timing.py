"""Cost of the escape look-ahead (vpf_qp.escape): its check and its search, per robot.

The scene: the robot at random configurations, a hand (a 5 cm ball) 0.3 m from its last capsule
coming straight at it at 0.6 m/s, so that braking does not keep ``d_safe`` and the search runs.
Each sample times one ``EscapeSearch.check`` (the QP answer held and braked, one roll-out) and
one ``EscapeSearch.plan`` (up to ``escape_rounds`` rounds of ``escape_samples`` roll-outs) with
the default ``PlannerConfig`` with the screened ``ESCAPE_HORIZON`` (the look-ahead is off by default), the same calls the planner makes in mode ``"escape"``:

    python benchmarks/escape_timing.py [--samples 300] [--robots mico2,panda]

prints a table of medians and p99s (µs, wall clock, ``time.perf_counter_ns``) and how often the
search found an escape.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from vpf_qp.config import ESCAPE_HORIZON, PlannerConfig
from vpf_qp.escape import ChainMotion, EscapeSearch
from vpf_qp.geometry import Sphere, pack_obstacles
from vpf_qp.robots import load_robot

ROBOTS = ("mico2", "jaco2", "panda", "ur5")


def _hand(robot, rng: np.random.Generator):
    """A ball 0.3 m from the last capsule's tip, coming straight at it at 0.6 m/s."""
    _, B, R = robot.capsule_segments()
    direction = rng.normal(size=3)
    direction /= np.linalg.norm(direction)
    return pack_obstacles([Sphere(B[-1] + (0.35 + R[-1]) * direction, 0.05, velocity=-0.6 * direction)])


def measure(robot_name: str, samples: int, config: PlannerConfig, seed: int = 0) -> dict:
    if config.escape_horizon <= 0.0:
        raise ValueError("config.escape_horizon is 0: the look-ahead is off, there is nothing to time")
    robot = load_robot(robot_name)
    search = EscapeSearch.of(robot, config)  # as the planner builds it
    rng = np.random.default_rng(seed)
    check_ns, plan_ns, escapes, searched = [], [], 0, 0
    dq = np.zeros(robot.nv)
    for _ in range(samples):
        q = robot.random_configuration(rng, inset=0.1)  # room for the roll-outs' motion
        robot.update(q)
        obstacles = _hand(robot, rng)
        chain = ChainMotion.of(robot)
        t0 = time.perf_counter_ns()
        incumbent = search.check(chain, q, dq, obstacles)
        check_ns.append(time.perf_counter_ns() - t0)
        if incumbent >= search.ticks:
            continue
        search.reset()  # every sample a fresh search, not seeded by the last one
        t0 = time.perf_counter_ns()
        plan = search.plan(chain, q, dq, 0.02, obstacles, incumbent)
        plan_ns.append(time.perf_counter_ns() - t0)
        searched += 1
        escapes += plan is not None and plan.escapes
    us = lambda values, p: float(np.percentile(values, p)) / 1e3 if values else float("nan")
    return {"robot": robot_name, "nv": robot.nv, "samples": samples, "check_median_us": us(check_ns, 50),
            "check_p99_us": us(check_ns, 99), "searches": searched, "search_median_us": us(plan_ns, 50),
            "search_p99_us": us(plan_ns, 99), "escapes": escapes}


def table(rows: list[dict], config: PlannerConfig) -> str:
    lines = [f"Escape look-ahead: horizon {config.escape_horizon} s at {config.escape_period} s ticks, "
             f"{config.escape_samples} sequences x up to {config.escape_rounds} rounds, clearance {config.escape_clearance} m",
             "",
             "| robot | nv | check median (µs) | check p99 (µs) | searches | search median (µs) | search p99 (µs) | escapes found |",
             "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['robot']} | {r['nv']} | {r['check_median_us']:.0f} | {r['check_p99_us']:.0f} | {r['searches']} | "
                     f"{r['search_median_us']:.0f} | {r['search_p99_us']:.0f} | {r['escapes']} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=300)
    parser.add_argument("--robots", default=",".join(ROBOTS))
    args = parser.parse_args(argv)
    config = PlannerConfig(escape_horizon=ESCAPE_HORIZON)  # the screened horizon (off by default)
    measure(args.robots.split(",")[0], 2, config)  # compile the roll-outs before timing
    print(table([measure(name, args.samples, config) for name in args.robots.split(",")], config))


if __name__ == "__main__":
    main()
