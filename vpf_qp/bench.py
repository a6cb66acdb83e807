"""Timing of one control step, per velocity-resolution backend, as a control loop sees it.

The scene: a robot at the start of a reach, going to its goal, with a human arm (three
capsules) moved to reach in beside the start and one sphere on the other side, both inside
the repulsive field and the distance constraints' range from the first step. On the Mico2 the
reach is the paper's ``"human_arm"`` scenario; on the other robots it is a seeded random
reach of :func:`vpf_qp.suites.random_human_arm` (see :func:`_in_range_obstacles`). Further obstacles, to
time the step against the obstacle count, are capsules far out of range (see :func:`scene`).

Each step is ``planner.step`` timed with :func:`time.perf_counter_ns` (wall clock) and
:func:`time.thread_time_ns` (CPU time of this thread, which other processes on a loaded
machine do not inflate), then ``q`` is integrated with the command, as a real loop would.
Every :data:`EPISODE_STEPS` steps the arm goes back to the start (untimed), so that the
obstacles stay in range however long the benchmark runs.

The second half of the module writes the benchmarks' reports (Markdown table and CSV with
the machine, versions, date and load average in the header): :func:`environment`,
:func:`markdown_table`, :func:`write_report`.
"""

from __future__ import annotations

import csv
import datetime
import os
import platform
import subprocess
import time
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from . import scenarios, solvers
from .config import PlannerConfig
from .distance import capsule_distances
from .errors import ConfigError
from .geometry import Capsule, HumanArm, Sphere, pack_obstacles
from .planner import Planner
from .robots import Robot, load_robot
from .suites import random_human_arm

DT = 0.01  # s, control period
EPISODE_STEPS = 100  # steps (1 s) before the arm is put back at the start
WARMUP_STEPS = 100
ROBOTS = ("mico2", "jaco2", "panda", "ur5")
#: random_human_arm seed of the reach on the robots other than the Mico2.
SCENE_SEED = 0
#: Where the scene's obstacles sit, in the path frame of the reach ([along, lateral, up], m):
#: on the Mico2, at the start the arm is 0.13 m from the human arm and 0.08 m from the sphere
#: (d_f = 0.15 m).
HAND_AT = (0.08, 0.20, 0.0)
SPHERE_AT = (0.10, -0.22, 0.0)
SPHERE_RADIUS = 0.04
#: Obstacle capsules out of range: centres 1.6-2.4 m from the base (beyond every robot's reach
#: plus the field's range), 0.3 m long, 0.05 m radius.
FAR_DISTANCE = (1.6, 2.4)
FAR_LENGTH = 0.3
FAR_RADIUS = 0.05
#: Scene sizes of the obstacle-count benchmark, in capsules (a human arm counts three, a sphere
#: one): 1 is the sphere alone, 4 the human arm and the sphere, more adds far capsules.
OBSTACLE_COUNTS = (1, 4, 16, 64)


@dataclass(frozen=True)
class StepTiming:
    """The step times of one backend on one scene (ns) and what the steps had to handle."""

    solver: str
    kind: str  # "qp" or "pseudo_inverse"
    times_ns: np.ndarray  # wall clock of each planner.step
    cpu_ns: np.ndarray  # thread CPU time of the same calls
    solve_ns: np.ndarray  # the backend alone (StepInfo.solve_time)
    mean_distance_rows: float  # link-obstacle constraint rows per step (0 for pseudo-inverses)
    min_distance: float  # m, closest approach over the timed steps
    fallback_steps: int
    robot: str = "mico2"
    oscillation: str = "none"
    num_obstacles: int = 4  # obstacle capsules of the scene
    nv: int = 6

    @property
    def median_us(self) -> float:
        return float(np.median(self.times_ns)) / 1e3

    @property
    def p99_us(self) -> float:
        return float(np.percentile(self.times_ns, 99)) / 1e3

    def summary(self) -> dict[str, object]:
        """One report row: the scene, then median / p99 / max (µs) of wall, CPU and QP-only time."""
        row: dict[str, object] = {
            "robot": self.robot, "nv": self.nv, "solver": self.solver, "kind": self.kind,
            "lookahead": self.oscillation == "virtual_target", "obstacles": self.num_obstacles,
            "steps": int(self.times_ns.size),
        }
        for name, values in (("step", self.times_ns), ("cpu", self.cpu_ns), ("qp", self.solve_ns)):
            row[f"{name}_median_us"] = float(np.median(values)) / 1e3
            row[f"{name}_p99_us"] = float(np.percentile(values, 99)) / 1e3
            row[f"{name}_max_us"] = float(np.max(values)) / 1e3
        row.update(distance_rows=self.mean_distance_rows, closest_m=self.min_distance, fallback_steps=self.fallback_steps)
        return row


@dataclass(frozen=True)
class Scene:
    """Robot, start, goal and obstacles of the benchmark."""

    robot: Robot
    q_start: np.ndarray  # (nv,) rad
    goal: np.ndarray  # (nv,) rad
    obstacles: tuple[HumanArm | Sphere | Capsule, ...]
    config: PlannerConfig

    @property
    def num_obstacles(self) -> int:
        """Obstacle capsules (a human arm is three)."""
        return sum(3 if isinstance(o, HumanArm) else 1 for o in self.obstacles)


def _in_range(robot: Robot, q: np.ndarray, obstacles: Sequence, config: PlannerConfig) -> bool:
    """Whether each obstacle is inside the repulsive field of the arm at ``q`` but clear of d_safe."""
    robot.update(q)
    A, B, R = robot.capsule_segments()
    packed = pack_obstacles(obstacles)
    nearest = capsule_distances(A, B, R, packed).distance.min(axis=0)
    per_obstacle = [nearest[packed.source == i].min() for i in range(len(obstacles))]
    return all(config.d_safe < d < config.d_f for d in per_obstacle)


def _in_range_obstacles(robot: Robot) -> tuple[np.ndarray, np.ndarray, HumanArm, Sphere, PlannerConfig]:
    """Start, goal, the human arm and the sphere (placed at :data:`HAND_AT`, :data:`SPHERE_AT` in
    the reach's path frame) and the configuration of the robot's reach.

    On the robots other than the Mico2, the first random reach from :data:`SCENE_SEED` on where
    both obstacles are in range of the start (see :func:`_in_range`): a placement that
    penetrates a link at the start would time the fallback, not the step.
    """
    for seed in range(SCENE_SEED, SCENE_SEED + 100):
        sc = scenarios.load("human_arm", robot=robot) if robot.name == "mico2" else random_human_arm(robot, seed)
        arm = sc.obstacles_at(0.0)[0]
        shift = sc.path.to_world(HAND_AT) - arm.hand
        moved = HumanArm(arm.shoulder + shift, arm.elbow + shift, arm.wrist + shift, arm.hand + shift, radii=arm.radii)
        sphere = Sphere(sc.path.to_world(SPHERE_AT), SPHERE_RADIUS)
        config = sc.config()
        if robot.name == "mico2" or _in_range(robot, sc.q_start, (moved, sphere), config):
            return np.array(sc.q_start), np.array(sc.goal), moved, sphere, config
    raise ConfigError(f"bench: no reach of {robot.name} with both obstacles in range in 100 seeds")


def far_capsules(count: int, seed: int = SCENE_SEED) -> list[Capsule]:
    """``count`` seeded capsules out of every robot's range (see :data:`FAR_DISTANCE`)."""
    rng = np.random.default_rng(seed)
    capsules = []
    for _ in range(count):
        azimuth, elevation = rng.uniform(-np.pi, np.pi), rng.uniform(0.0, 0.8)
        centre = rng.uniform(*FAR_DISTANCE) * np.array(
            [np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth), np.sin(elevation)]
        )
        axis = rng.normal(size=3)
        half = 0.5 * FAR_LENGTH * axis / np.linalg.norm(axis)
        capsules.append(Capsule(centre - half, centre + half, FAR_RADIUS))
    return capsules


def scene(robot: str = "mico2", num_obstacles: int = 4) -> Scene:
    """The benchmark scene (see the module docstring) with ``num_obstacles`` capsules.

    1 is the sphere alone; from 4 on, the human arm and the sphere, then far capsules up to the
    count.
    """
    if num_obstacles < 1 or num_obstacles in (2, 3):
        raise ValueError(f"num_obstacles: 1, or 4 and more; got {num_obstacles}")
    loaded = load_robot(robot)
    q_start, goal, arm, sphere, config = _in_range_obstacles(loaded)
    if num_obstacles == 1:
        return Scene(loaded, q_start, goal, (sphere,), config)
    return Scene(loaded, q_start, goal, (arm, sphere, *far_capsules(num_obstacles - 4)), config)


def time_steps(solver: str, steps: int, bench_scene: Scene, oscillation: str = "none") -> StepTiming:
    """Time ``steps`` control steps of a fresh planner on ``solver`` after a warm-up.

    ``oscillation="virtual_target"`` times the step with its look-ahead, ``"none"`` without.
    """
    robot = bench_scene.robot
    planner = Planner(robot, bench_scene.config, solver=solver, oscillation=oscillation)
    times = np.empty(steps, dtype=np.int64)
    cpu = np.empty(steps, dtype=np.int64)
    solve = np.empty(steps, dtype=np.int64)
    rows = fallbacks = 0
    distance = np.inf
    q = bench_scene.q_start
    for i in range(WARMUP_STEPS + steps):
        if i % EPISODE_STEPS == 0:
            q = bench_scene.q_start
            planner.reset()
        c0, t0 = time.thread_time_ns(), time.perf_counter_ns()  # the wall window excludes the CPU clock reads
        step = planner.step(q, bench_scene.goal, bench_scene.obstacles, DT)
        t1, c1 = time.perf_counter_ns(), time.thread_time_ns()
        q = robot.integrate(q, step.dq, DT)
        k = i - WARMUP_STEPS
        if k >= 0:
            times[k], cpu[k], solve[k] = t1 - t0, c1 - c0, round(step.info.solve_time * 1e9)
            rows += step.info.num_distance_rows
            distance = min(distance, step.info.min_distance)
            fallbacks += step.info.fallback is not None
    return StepTiming(
        solver, solvers.get(solver).kind, times, cpu, solve, rows / steps, float(distance), fallbacks,
        robot.name, oscillation, bench_scene.num_obstacles, robot.nv,
    )


def run(steps: int, names: list[str] | None = None) -> list[StepTiming]:
    """:func:`time_steps` for each backend of ``names`` (default: every installed one)."""
    bench_scene = scene()
    return [time_steps(name, steps, bench_scene) for name in (names if names is not None else solvers.available())]


# ---------------------------------------------------------------------------------- reports
#: Distributions whose versions a report states, when installed.
VERSIONED = ("vpf-qp", "numpy", "scipy", "pin", "qpsolvers", "proxsuite", "daqp", "osqp", "pin-pink", "mink", "mujoco", "dask")


def environment() -> dict[str, str]:
    """Date, machine, load average, versions and commit, for a report's header."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next((line.split(":", 1)[1].strip() for line in f if line.startswith("model name")), cpu)
    except OSError:
        pass
    versions = []
    for name in VERSIONED:
        try:
            versions.append(f"{name} {metadata.version(name)}")
        except metadata.PackageNotFoundError:
            pass
    root = Path(__file__).resolve().parents[1]
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root, capture_output=True, text=True).stdout.strip()
        # The benchmarks measure as much as the package does: a chunk of the safety suite run
        # from an edited benchmarks/safety.py is not that commit's.
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "vpf_qp", "solvers", "robots", "benchmarks/*.py"],
                               cwd=root, capture_output=True, text=True).stdout.strip()
        commit = (commit or "?") + (" + uncommitted changes" if dirty else "")
    except OSError:
        commit = "?"
    return {
        "date": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
        "machine": f"{cpu}, {os.cpu_count()} CPUs, {platform.system()} {platform.release()}",
        "load average (1, 5, 15 min)": " ".join(f"{x:.2f}" for x in os.getloadavg()),
        "python": platform.python_version(),
        "versions": ", ".join(versions),
        "default QP": solvers.default(),
        "commit": commit,
    }


def _cell(value: object) -> str:
    """A Markdown cell: floats to 3 significant digits (whole numbers from 100 on), NaN as a dash."""
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return "-" if np.isnan(value) else f"{value:.0f}" if abs(value) >= 100 else f"{value:.3g}"
    return str(value)


def markdown_table(rows: Sequence[Mapping[str, object]], columns: Sequence[tuple[str, str]]) -> str:
    """``rows`` as a Markdown table of ``columns`` (key, heading)."""
    lines = ["| " + " | ".join(h for _, h in columns) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(_cell(row[k]) for k, _ in columns) + " |" for row in rows]
    return "\n".join(lines)


def save_chart(fig, path: Path, dpi: int = 120) -> Path:
    """Lay out a report's matplotlib ``fig``, write it to ``path`` (PNG, its folder made if
    needed) and close it; returns ``path``. pyplot is imported here, not with the module, so
    that the control step never loads it."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def write_report(path: Path, title: str, env: Mapping[str, str], sections: Sequence[tuple[str, str]],
                 rows: Sequence[Mapping[str, object]]) -> tuple[Path, Path]:
    """``path``.md (title, environment, then each (heading, Markdown) section) and ``path``.csv
    (``rows``, every key, behind ``#`` comment lines with the environment)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    header = [f"- {k}: {v}" for k, v in env.items()]
    md = path.with_suffix(".md")
    md.write_text(f"# {title}\n\n" + "\n".join(header) + "\n\n"
                  + "\n\n".join(f"## {heading}\n\n{body}" for heading, body in sections) + "\n")
    out = path.with_suffix(".csv")
    keys = list(dict.fromkeys(k for row in rows for k in row))
    with out.open("w", newline="") as f:
        f.write("".join(f"# {k}: {v}\n" for k, v in env.items()))
        writer = csv.DictWriter(f, keys)
        writer.writeheader()
        writer.writerows(rows)
    return md, out
