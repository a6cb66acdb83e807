"""Monte Carlo safety suite: the planner in closed loop with a tracked person.

Per scenario (robot, seed):

* the start and joint goal of :func:`vpf_qp.suites.random_human_arm` (its start/goal draw,
  path 0.15-0.6 m above the table), and a *true* human-arm motion drawn here
  (:func:`draw_case`): the hand moves along minimum-jerk segments between waypoints, the wrist
  with it, the elbow and shoulder by 60 % and 25 % of the hand's displacement (an arm
  extending as it reaches). Kinds: ``fast`` (reach across the path at a peak hand speed of
  1.2-2.0 m/s, hold, withdraw), ``slow`` (0.1-0.5 m/s), ``stopping`` (reach, stop 0.2-0.4 m
  short of the path and stay), ``retreating`` (start near the path and leave) and ``lunge``
  (a reach at 1.5-2.0 m/s into the robot's shoulder links, which cannot get away: exercises the
  survivability rule);
* a :class:`~vpf_qp.tracking.SkeletonStream` of that motion (30 Hz, noise 1-2 cm, 0-20 %
  of the frames lost in bursts of 1-4 frames on average, latency 50-100 ms, seeded) feeding a
  :class:`~vpf_qp.tracking.SkeletonTracker` with the frames delivered by each control tick;
* the planner stepping at ``DT`` = 0.02 s (50 Hz) with ``now=t``, the robot integrated with
  ``robot.integrate``. SSM uses the default ``SsmConfig()``: its T_r of 0.22 s counts one
  100 Hz cycle (``T_cycle``), which the planner replaces with the actual 0.02 s (0.23 s).

Everything is measured against the TRUE arm (:func:`vpf_qp.distance.capsule_distances`,
``HumanArm.DEFAULT_RADII``): the minimum link-to-arm distance, collisions (< 0), breaches of
``d_safe`` (< d_safe - ``BREACH_TOLERANCE``), SSM violations (the planner's own separation
below its S_p while the task moves: ``ssm_scale > 0`` and a joint faster than 1e-3 rad/s;
QP+SSM only), SSM closings (:attr:`Run.ssm_closing`: the arm itself closing on the true arm
while the true separation is below the S_p of that closing speed, the check ISO/TS 15066 asks
of the command actually sent), protective stops (after the first frame: every run starts stale), arrival (at the joint goal's pose and at rest, as in
:mod:`vpf_qp.sim`), time to goal, and the arm's own approach while below d_safe
(:attr:`Run.arm_approach`: whether a breach is the arm's doing or a person coming to an arm that
stood or drew back). A run lasts until the person's motion has ended and the
arm has arrived, or until the scenario's duration.

Survivability (:func:`certain_breach`), judged per run from the run's own state: a run is
*unsurvivable* when, from its joint state (q, last command) at the moment a reaction could
start, a breach of d_safe is certain whatever the joints command from then on within their
limits, against the true motion. Each joint's reachable offsets at a later tick form an interval
(:func:`joint_reach`: every command within ``ddq_max dt`` of the one before and within
``dq_max``, cut by the position limits), so the reachable configurations are a box; by the
product of exponentials about the joint axes at q (:class:`ArmReach`) a link point's position
is exact for any offset, and its distance to the arm is Lipschitz in the offsets with the
point's lever (all joints revolute). A branch and bound over the box (:func:`_box_proof`)
either finds a configuration that escapes, proves that the whole box breaches (a certain
breach at that tick), or runs out of budget (no proof). Two reaction times: the person's onset
(``survivable``, the clairvoyant rule: the arm reacts when the motion begins, which nothing fed
by the sensor can) and :func:`seen_at` (``causal_survivable``: the delivery of the first frame
captured after the onset; latency, the frame grid and lost frames delay it; no filter delay is
charged, so the rule holds for any causal controller). A proof only names certain losses, so
a run called lost always went below d_safe (the tests check it on runs that did not breach);
runs that never went below d_safe are survivable without a proof (``run_case(judge=...)``).

No proof is not survival. Under the causal rule a run is shown survivable when it kept d_safe
itself or when :func:`find_escape` finds an escape from its state: a command sequence within
every joint limit (each joint speeding towards a target velocity, then braking to rest) that
keeps the true distance at least d_safe, every tick checked with exact capsule distances. The
rest are *undecided* and reported apart: neither a certain breach nor an escape was found.

The first frame after the onset may show a hand moved a few millimetres, inside the stream's
1-2 cm of noise: no detector can react to it. The *detection rule* asks the escape search
again from the state at :func:`detected_at`, the delivery of the first frame whose wrist or hand
is 4 noise sigma from its true standing position (a generous detector: it knows that pose). A
run with a causal escape and none from there was lost, along this controller's own trajectory,
before a detector could see the motion; it is reported apart (``detected_escape``). The escape
from there still knows where the hand will go.

    python benchmarks/safety.py [--per-robot 75] [--robots mico2,jaco2,panda,ur5] [--seed 0]
                                [--only mico2:183,jaco2:289] [--executor dask|serial]
                                [--scheduler tcp://host:8786] [--workers 2]
                                [--methods qp_ssm,qp,pinv,vpf] [--set escape_horizon=0] [--late-arrivals]
                                [--figure]

``--set NAME=VALUE`` (repeatable) changes one :class:`~vpf_qp.PlannerConfig` setting for every
method: two runs of the same seeds at one commit, one with a setting changed, compare that
setting alone (``--retreat-derate X`` is ``--set retreat_derate=X``). The settings travel with
the runs, and chunks merge only when theirs agree.

``--only`` runs just the named scenarios (robot:seed), e.g. to look again at a breach of a
large run; ``--per-robot``, ``--robots`` and ``--seed`` are then unused.

The scenarios run through :func:`vpf_qp.sweep.map_runs`: a Dask ``LocalCluster`` by default,
an existing cluster with ``--scheduler``, or serially; the results do not depend on it.

writes ``benchmarks/results/safety.md``, ``safety.csv`` and ``runs.csv`` (one row per scenario
and method; ``--figure`` also ``docs/figures/protective_stop.png``). The full run the issue asks
for is ``--per-robot 10000``; its duration on this machine is printed from the measured
per-scenario cost. It can be split into seed chunks, run anywhere, and joined:

    python benchmarks/safety.py --seed 0 --per-robot 500 --out runs/0
    python benchmarks/safety.py --seed 500 --per-robot 500 --out runs/500
    python benchmarks/safety.py --merge runs/0 runs/500 --out benchmarks/results

Chunks of different commits join when they are *bridged*: a chunk run at the later commit over
at least ``BRIDGE_RUNS`` seeds of an earlier chunk, every shared run identical in every measure
(:func:`merge`). So the full run can grow across commits that leave the planner and this suite's
judges alone, and stops growing, loudly, at the first commit that does not:

    python benchmarks/safety.py --seed 1000 --per-robot 500 --out runs/1000         # a later commit
    python benchmarks/safety.py --seed 0 --per-robot 25 --out runs/bridge            # the same commit
    python benchmarks/safety.py --merge runs/0 runs/500 runs/1000 runs/bridge --out benchmarks/results
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import math
import time
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import pinocchio as pin
from scipy.stats import binomtest

import vpf_qp
from vpf_qp import bench, sweep
from vpf_qp.config import PlannerConfig
from vpf_qp.distance import capsule_distances
from vpf_qp.errors import ConfigError
from vpf_qp.escape import ChainMotion, Sequences
from vpf_qp.geometry import ARM_JOINTS, HumanArm, ObstacleSet
from vpf_qp.qp import FEASIBILITY_TOLERANCE, stop_time
from vpf_qp.robots import load_robot
from vpf_qp.scenarios import PathFrame
from vpf_qp.sim import SPEED_TOLERANCE, simulate
from vpf_qp.ssm import SsmConfig, approach_limit, for_period, protective_distance
from vpf_qp.suites import random_human_arm
from vpf_qp.tracking import SkeletonStream, SkeletonTracker

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
FIGURE = ROOT / "docs" / "figures" / "protective_stop.png"
ROBOTS = ("mico2", "jaco2", "panda", "ur5")
DT = 0.02
#: The default: 0.2 s tracker timeout + one control cycle (the planner uses its dt, 0.02 s here)
#: + 0.01 s to apply the command (docs/safety.md).
SSM = SsmConfig()
#: Methods: (solver, field, SSM on). ``None`` is the default QP backend.
METHODS: dict[str, tuple[str | None, str, bool]] = {
    "qp_ssm": (None, "improved", True),
    "qp": (None, "improved", False),
    "pinv": ("pinv", "improved", False),
    "vpf": ("pinv", "traditional", False),
}
METHOD_LABELS = {"qp_ssm": "QP + SSM", "qp": "QP", "pinv": "pinv", "vpf": "traditional VPF (pinv)"}
#: A breach is a true distance below d_safe by more than this (m). The planner holds d_safe
#: against the *tracked* arm; the tracker's filtered position errs by about 1.1 cm per
#: coordinate (docs/safety.md), and the 50 Hz discretisation lets the hand (up to 2 m/s) close
#: the gap by up to 4 cm within one held command. 2 cm admits the tracking error at ~2 sigma,
#: not a controller that ignores d_safe.
BREACH_TOLERANCE = 0.02
#: Acceleration-limit check of the commands: the QP's feasibility tolerance (rad/s).
LIMIT_TOLERANCE = 1e-6
#: A joint faster than this (rad/s) counts as moving for the SSM check.
MOVING = 1e-3
#: A run that did not arrive but ended this close to its goal (m) was still converging when its
#: time allowance ran out: the slow-fast-slow tail, not a stall.
NEAR_GOAL = 0.05
#: An arm closing on the person slower than this (m/s, :attr:`Run.arm_approach`) stands: the
#: breach is the person's coming, not the arm's.
ARM_STILL = 1e-3
#: Latest onset of the person's motion (s): the slow-fast-slow start has barely moved the arm by then.
ONSET_MAX = 1.5
KINDS = ("fast", "slow", "stopping", "retreating", "lunge")
KIND_WEIGHTS = (0.3, 0.25, 0.2, 0.15, 0.1)
#: How much of the hand's displacement each joint follows (an arm extending as it reaches).
FOLLOW = {"shoulder": 0.25, "elbow": 0.6, "wrist": 1.0, "hand": 1.0}
ARM_RADII = np.array([HumanArm.DEFAULT_RADII[k] for k in ("upper_arm", "forearm", "hand")])


# --------------------------------------------------------------------------------------------
# The true human motion


@dataclass(frozen=True)
class MinJerkPath:
    """A point moving through ``points`` (n, 3) m at ``times`` (n,) s on minimum-jerk segments
    (at rest at every waypoint), held at the ends."""

    times: np.ndarray
    points: np.ndarray

    def __call__(self, t: float) -> np.ndarray:
        k = int(np.searchsorted(self.times, t, side="right")) - 1
        if k < 0:
            return self.points[0].copy()
        if k >= len(self.times) - 1:
            return self.points[-1].copy()
        s = (t - self.times[k]) / (self.times[k + 1] - self.times[k])
        blend = s**3 * (10.0 - 15.0 * s + 6.0 * s * s)
        return self.points[k] + blend * (self.points[k + 1] - self.points[k])

    def peak_speed(self) -> float:
        """Largest speed over the path (m/s): 1.875 x the mean speed of the fastest segment."""
        lengths = np.linalg.norm(np.diff(self.points, axis=0), axis=1)
        return float(np.max(1.875 * lengths / np.diff(self.times), initial=0.0))

    @property
    def end(self) -> float:
        return float(self.times[-1])


@dataclass(frozen=True)
class Follower:
    """A joint at ``start`` that follows ``fraction`` of the hand's displacement (picklable)."""

    hand: MinJerkPath
    start: np.ndarray
    fraction: float

    def __call__(self, t: float) -> np.ndarray:
        return self.start + self.fraction * (self.hand(t) - self.hand.points[0])


@dataclass(frozen=True)
class Case:
    """One scenario: robot, seed, start and goal (nv,) rad, duration (s), the person's motion
    kind and joint trajectories, and the stream's parameters. The true arm is evaluated once
    per time asked (:meth:`joints`, :meth:`person`) and kept: the four methods' runs, the
    proof and the escape search all ask for the same control ticks."""

    robot: str
    seed: int
    kind: str
    q_start: np.ndarray
    q_goal: np.ndarray
    duration: float
    trajectories: dict[str, Callable[[float], np.ndarray]]
    human_end: float
    onset: float
    peak_speed: float
    noise: float
    dropout: float
    mean_burst: float
    _arm: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def stream(self) -> SkeletonStream:
        return SkeletonStream(
            self.trajectories, seed=self.seed, rate=30.0, noise=self.noise,
            dropout=self.dropout, mean_burst=self.mean_burst, latency=(0.05, 0.1),
        )

    def last_tick(self, dt: float = DT) -> int:
        """The index of the run's last control tick of ``dt`` s: :func:`run_case` steps ticks
        0 to this one, the searches' horizon ends there."""
        return int(math.floor(self.duration / dt + 1e-9))

    def joints(self, t: float) -> np.ndarray:
        """(4, 3) true shoulder, elbow, wrist, hand at ``t`` (m), read-only."""
        return self._true_arm(t)[0]

    def person(self, t: float) -> ObstacleSet:
        """The true arm's three capsules at ``t`` (:func:`_arm_set`)."""
        return self._true_arm(t)[1]

    def _true_arm(self, t: float) -> tuple[np.ndarray, ObstacleSet]:
        arm = self._arm.get(t)
        if arm is None:
            joints = np.stack([self.trajectories[j](t) for j in ("shoulder", "elbow", "wrist", "hand")])
            joints.flags.writeable = False  # shared by every caller
            arm = self._arm[t] = (joints, _arm_set(joints))
        return arm


def _segment_time(a: np.ndarray, b: np.ndarray, peak: float) -> float:
    """Duration (s) of a minimum-jerk segment a -> b peaking at ``peak`` m/s."""
    return max(1.875 * float(np.linalg.norm(b - a)) / peak, 0.05)


#: The longest reach without a person the suite waits for (s).
FREE_REACH_MAX = 60.0


def free_reach_time(robot, scenario) -> float:
    """Time (s) the default QP planner takes from ``scenario``'s start to its goal with no one
    about, at the suite's ``DT`` (:data:`FREE_REACH_MAX` when it does not get there): the
    reference the runs' time allowance is built on. The path's nominal time 2 L / v_top
    misjudges it either way: on a short path the slow-fast-slow profile's convergence at the
    goal takes most of the time."""
    alone = dataclasses.replace(scenario, obstacles=(), duration=FREE_REACH_MAX, dt=DT)
    trajectory = simulate(robot, vpf_qp.Planner(robot, scenario.config()), alone)
    return float(trajectory.t[-1]) if trajectory.stop_reason == "goal" else FREE_REACH_MAX


def draw_away(rng: np.random.Generator, path: PathFrame, along: float, side: float) -> np.ndarray:
    """Where a person who leaves goes (m, world): farther from the path than the start, out of
    SSM's 0.5 m."""
    return path.to_world([along, side * rng.uniform(1.0, 1.4), rng.uniform(-0.1, 0.15)])


def draw_hand(rng: np.random.Generator, kind: str, robot, path: PathFrame, A: np.ndarray, B: np.ndarray, along: float,
              side: float, start: np.ndarray, away: np.ndarray, t0: float) -> tuple[MinJerkPath, float]:
    """The hand's motion of a ``kind`` from ``start`` (m, world), set off at ``t0`` (s), and the
    end of its approach (s): the draw of :func:`draw_case`, which the alternatives of
    ``benchmarks/robust.py`` share. ``path`` is the end effector's path, ``along`` (m) and
    ``side`` (+-1) the start's place beside it, ``away`` where a person who leaves goes, ``A``,
    ``B`` the arm's capsule axes at its start pose (a lunge aims at the shoulder links')."""
    if kind == "retreating":
        waypoints, peaks, holds = [start, away], [rng.uniform(0.3, 1.5)], []
    else:
        if kind == "lunge":  # at the shoulder links' axis, which cannot get out of the way
            k = int(rng.choice(np.flatnonzero(robot.capsule_link < 2)))
            target = A[k] + rng.uniform(0.2, 1.0) * (B[k] - A[k])
            peak = rng.uniform(1.5, 2.0)
        elif kind == "stopping":
            target = path.to_world([along + rng.uniform(-0.05, 0.05), side * rng.uniform(0.2, 0.4), rng.uniform(-0.08, 0.08)])
            peak = rng.uniform(0.3, 2.0)
        else:
            target = path.to_world([along + rng.uniform(-0.05, 0.05), side * rng.uniform(-0.1, 0.15), rng.uniform(-0.08, 0.08)])
            peak = rng.uniform(1.2, 2.0) if kind == "fast" else rng.uniform(0.1, 0.5)
        if kind == "stopping":
            waypoints, peaks, holds = [start, target], [peak], []
        else:
            back = rng.uniform(0.1, 0.5) if kind == "slow" else rng.uniform(0.5, 1.5)
            waypoints, peaks, holds = [start, target, target, away], [peak, None, back], [rng.uniform(0.2, 1.0)]
    times, t = [t0], t0
    for i, peak in enumerate(peaks):
        t += holds[0] if peak is None else _segment_time(waypoints[i], waypoints[i + 1], peak)
        times.append(t)
    hand = MinJerkPath(np.array([0.0, *times]), np.array([waypoints[0], *waypoints]))
    # The approach is over when the hold ends (the reach kinds) or the last move does.
    approach_end = times[2] if holds else times[-1]
    return hand, approach_end


def draw_case(robot, seed: int, *, short: bool = False) -> Case:
    """The scenario of ``seed`` for ``robot`` (see the module doc). The person starts moving
    within ``ONSET_MAX``; ``short``: the run ends 1 s after the approach (the end of the hold,
    before a withdrawal away from the arm; the end of the motion for the other kinds), for the
    test suite; otherwise it leaves the time the reach takes without a person
    (:func:`free_reach_time`) plus 4 s after the whole motion. The
    draw is the same either way: only the duration differs."""
    base = random_human_arm(robot, seed)  # its start/goal draw; the person is drawn here
    rng = np.random.default_rng([seed, 7919])
    config = PlannerConfig()
    q0, q1 = base.q_start.copy(), np.asarray(base.goal, dtype=float).copy()  # its goal is a joint goal
    path = PathFrame.between(robot.ee_position(q0), robot.ee_position(q1))
    robot.update(q0)
    A, B, R = robot.capsule_segments()
    reach_time = None if short else free_reach_time(robot, base)
    for _ in range(100):
        kind = str(rng.choice(KINDS, p=KIND_WEIGHTS))
        side = float(rng.choice((-1.0, 1.0)))
        along = rng.uniform(0.2, 0.9) * path.length
        lateral0 = rng.uniform(0.3, 0.45) if kind == "retreating" else rng.uniform(0.6, 1.0)
        start = path.to_world([along, side * lateral0, rng.uniform(-0.1, 0.15)])
        away = draw_away(rng, path, along, side)
        # The reach starts while the arm is still near its start pose (survivability rule).
        t0 = rng.uniform(0.0, ONSET_MAX)
        hand, approach_end = draw_hand(rng, kind, robot, path, A, B, along, side, start, away, t0)
        offsets = {"shoulder": [-0.05, side * 0.5, 0.25], "elbow": [0.0, side * 0.3, -0.05], "wrist": [0.0, side * 0.08, 0.0]}
        trajectories: dict[str, Callable[[float], np.ndarray]] = {"hand": hand}
        for name, offset in offsets.items():
            trajectories[name] = Follower(hand, start + path.vector_to_world(offset), FOLLOW[name])
        case = Case(
            robot=robot.name, seed=seed, kind=kind, q_start=q0, q_goal=q1,
            duration=round(approach_end + 1.0 if short else hand.end + reach_time + 4.0, 2),
            trajectories=trajectories, human_end=hand.end, onset=t0, peak_speed=hand.peak_speed(),
            noise=rng.uniform(0.01, 0.02), dropout=rng.uniform(0.0, 0.2), mean_burst=rng.uniform(1.0, 4.0),
        )
        # As random_human_arm: a person already within d_influence of the arm tests no controller.
        if _true_distances(A, B, R, case.joints(0.0)).min() >= config.d_influence:
            return case
    raise RuntimeError(f"no clear person placement for {robot.name}, seed {seed}")


def _arm_set(joints: np.ndarray) -> ObstacleSet:
    """The true arm's three capsules as an :class:`ObstacleSet` (velocities unused here)."""
    zeros = np.zeros((3, 3))
    return ObstacleSet(joints[:3], joints[1:], ARM_RADII, zeros, zeros, np.zeros(3, dtype=int))


def _true_distances(A, B, R, joints: np.ndarray, out=None):
    return capsule_distances(A, B, R, _arm_set(joints), out=out, check=False).distance


# --------------------------------------------------------------------------------------------
# Survivability


@dataclass(frozen=True)
class ArmReach:
    """The arm as rigid links at a configuration ``q``, for the survivability proof.

    ``points`` (P, 3) m: samples of the link axes, with their link ``radii`` (P,);
    ``moved_by`` (P, nv) bool, the joints that move each point (those up to its link's in the
    serial chain); ``levers`` (P,) m, a bound on each point's distance from every axis that
    moves it (the chain of joint offsets plus the point's distance from its own joint's origin:
    constant under any motion); ``axes`` and ``centres`` (nv, 3), each joint's unit axis and a
    point on it, world frame, at ``q``. By the product of exponentials, the configuration
    q + delta puts a point at R_0(delta_0) R_1(delta_1) ... R_k(delta_k) p, R_j the rotation
    about joint j's axis *at q* (every joint of the suite's arms is revolute)."""

    points: np.ndarray
    radii: np.ndarray
    moved_by: np.ndarray
    levers: np.ndarray
    axes: np.ndarray
    centres: np.ndarray

    @classmethod
    def at(cls, robot, q: np.ndarray, points_per_capsule: int = 9) -> "ArmReach":
        model = robot.model
        robot.update(q)
        A, B, R = robot.capsule_segments()
        s = np.linspace(0.0, 1.0, points_per_capsule)
        points = (A[:, None, :] + s[None, :, None] * (B - A)[:, None, :]).reshape(-1, 3)
        capsule = np.repeat(np.arange(robot.num_capsules), points_per_capsule)
        offsets = np.array([0.0] + [np.linalg.norm(model.jointPlacements[j].translation) for j in range(1, model.njoints)])
        link = np.asarray(robot.capsule_link)[capsule]
        own = np.linalg.norm(points - robot.joint_origins()[link], axis=1)
        levers = own + np.array([offsets[2 : j + 2].sum() for j in link])  # from joint 1 (the farthest)
        chain = ChainMotion.of(robot)  # the joint axes at q, as the planner's escape look-ahead has them
        moved_by = np.arange(robot.nv)[None, :] <= link[:, None]
        return cls(points, np.repeat(R, points_per_capsule), moved_by, levers, chain.axes, chain.origins)

    def moved(self, rows: np.ndarray, delta: np.ndarray) -> np.ndarray:
        """Where the points ``rows`` (N,) go under the joint offsets ``delta`` (N, nv) rad."""
        p = self.points[rows].copy()
        angles = np.where(self.moved_by[rows], delta, 0.0)
        for j in np.flatnonzero(angles.any(axis=0))[::-1]:  # distal joints first, about their axes at q
            (wx, wy, wz), r = self.axes[j], p - self.centres[j]
            cos, sin = np.cos(angles[:, j])[:, None], np.sin(angles[:, j])[:, None]
            cross = np.stack((wy * r[:, 2] - wz * r[:, 1], wz * r[:, 0] - wx * r[:, 2], wx * r[:, 1] - wy * r[:, 0]), axis=1)
            p = self.centres[j] + r * cos + cross * sin + (r @ self.axes[j])[:, None] * self.axes[j] * (1.0 - cos)
        return p


def joint_reach(steps: int, dq0: np.ndarray, ddq_max: np.ndarray, dq_max: np.ndarray, dt: float = DT) -> tuple[np.ndarray, np.ndarray]:
    """(steps + 1, nv) least and largest displacements (rad) of each joint after 0..steps ticks
    of the closed loop from the last command ``dq0`` (rad/s): each command within ``ddq_max dt``
    (+ the suite's ``LIMIT_TOLERANCE``) of the one before and within ``dq_max`` (or |dq0| if
    faster), held for dt. Every displacement in between is reachable at that tick."""
    cap = np.maximum(dq_max, np.abs(dq0))
    rise = (ddq_max * dt + LIMIT_TOLERANCE) * np.arange(1, steps + 1)[:, None]
    zero = np.zeros((1, len(dq0)))
    high = np.concatenate((zero, np.cumsum(np.minimum(dq0 + rise, cap), axis=0) * dt))
    low = np.concatenate((zero, np.cumsum(np.maximum(dq0 - rise, -cap), axis=0) * dt))
    return low, high


def _point_segment_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(P, S) distances (m) of points (P, 3) from segments a -> b (S, 3)."""
    ab = b - a
    rel = points[:, None, :] - a[None]
    s = np.clip(np.einsum("psi,si->ps", rel, ab) / np.maximum(np.einsum("si,si->s", ab, ab), 1e-12), 0.0, 1.0)
    return np.linalg.norm(rel - s[..., None] * ab[None], axis=-1)


def reaction_tick(at: float, dt: float = DT) -> int | None:
    """The first control tick k with k ``dt`` >= ``at`` (s): the tick whose state
    :func:`run_case` takes for a reaction at ``at`` (its own loop compares the same floats), and
    what a tool that re-runs the loop must take too. None when ``at`` is inf (never)."""
    if not math.isfinite(at):
        return None
    k = max(int(math.ceil(at / dt)), 0)
    while k > 0 and (k - 1) * dt >= at:  # at / dt rounded up past an exact tick
        k -= 1
    while k * dt < at:
        k += 1
    return k


def seen_at(case: Case, frames: list | None = None) -> float:
    """The earliest time (s) a controller fed by the case's stream (or by ``frames``, already
    drawn) can know that the person moves: the delivery of the first frame captured after the
    onset (inf if none is)."""
    frames = case.stream().frames(0.0, case.duration) if frames is None else frames
    return min((f.delivery for f in frames if f.capture > case.onset), default=math.inf)


#: Noise deviations a measured wrist or hand must move from its standing position to count as
#: seen by :func:`detected_at`.
DETECTION_SIGMAS = 4.0
#: The joints whose displacement :func:`detected_at` watches: a reach moves them the most.
WATCHED = ("wrist", "hand")


def detected_at(case: Case, frames: list | None = None, sigmas: float = DETECTION_SIGMAS) -> float:
    """Delivery time (s) of the first frame captured after the onset whose wrist or hand is more
    than ``sigmas`` times the stream's noise from its true position at the onset (inf: none).

    The earliest a detector could flag the motion, and a generous one: it knows the standing
    pose exactly. At 4 sigma, per joint and frame, noise alone crosses the threshold with
    probability P(chi2_3 > 16) = 1.1e-3; with two joints at 30 Hz, a false alarm about every
    15 s, so a real detector needs a larger threshold and sees the motion later."""
    frames = case.stream().frames(0.0, case.duration) if frames is None else frames
    standing = case.joints(case.onset)  # shoulder, elbow, wrist, hand
    rows = [ARM_JOINTS.index(name) for name in WATCHED]
    threshold = sigmas * case.noise
    seen = [f.delivery for f in frames if f.capture > case.onset
            and max(np.linalg.norm(f.joints[name] - standing[row]) for name, row in zip(WATCHED, rows)) > threshold]
    return min(seen, default=math.inf)


#: How far past the reaction (s) the survivability proof looks: a later certain breach would
#: need a person covering a link's whole reach of joint travel; stopping earlier proves less.
PROOF_HORIZON = 4.0
#: Boxes the branch and bound may evaluate per candidate point and tick; over it, no proof.
PROOF_BUDGET = 4000


def _gap(reach: ArmReach, rows: np.ndarray, delta: np.ndarray, a: np.ndarray, b: np.ndarray, limit: np.ndarray) -> np.ndarray:
    """(N,) distance of each moved point to the nearest true arm capsule's axis, less its limit
    (negative: a breach of d_safe)."""
    return (_point_segment_distance(reach.moved(rows, delta), a, b) - limit[rows]).min(axis=1)


def _box_proof(reach: ArmReach, rows: np.ndarray, low: np.ndarray, high: np.ndarray, a: np.ndarray, b: np.ndarray,
               limit: np.ndarray, budget: int = PROOF_BUDGET) -> int | None:
    """A point of ``rows`` that breaches for every joint offset in the box [low, high] (nv,),
    or None. Branch and bound over boxes: the gap is Lipschitz in the offsets with the point's
    lever, so a box whose centre gap + lever * sum(half-widths) < 0 breaches throughout; a
    centre with a gap >= 0 is an escape for that point; other boxes are halved along their widest
    side."""
    half0 = np.where(reach.moved_by[rows], (high - low) / 2.0, 0.0)
    box_row, centre, half = rows.copy(), np.broadcast_to((low + high) / 2.0, half0.shape).copy(), half0
    alive = {int(r) for r in rows}
    used = 0
    while box_row.size:
        used += box_row.size
        if used > budget * len(rows):
            return None
        gap = _gap(reach, box_row, centre, a, b, limit)
        escaped = set(box_row[gap >= 0.0].tolist())
        alive -= escaped
        open_ = np.isin(box_row, list(alive)) & (gap + reach.levers[box_row] * half.sum(axis=1) >= 0.0)
        for r in alive - set(box_row[open_].tolist()):
            return r  # every box of this point is inside the breach region
        box_row, centre, half = box_row[open_], centre[open_], half[open_]
        split = np.argmax(half, axis=1)
        index = np.arange(box_row.size)
        half = half.copy()
        half[index, split] /= 2.0
        left, right = centre.copy(), centre.copy()
        left[index, split] -= half[index, split]
        right[index, split] += half[index, split]
        box_row, centre, half = np.concatenate((box_row, box_row)), np.concatenate((left, right)), np.concatenate((half, half))
    return None


def certain_breach(robot, case: Case, q: np.ndarray, dq: np.ndarray, tick: int, last_tick: int, d_safe: float,
                   dt: float = DT) -> float | None:
    """The first tick time (s) at which a breach of ``d_safe`` is certain for a closed loop in
    the state ``q`` (rad), last command ``dq`` (rad/s), at ``tick``, whatever it commands from
    then on within the joint limits, against the case's true motion; None when none is proven
    by ``last_tick`` (or within :data:`PROOF_HORIZON`).

    The offsets a joint can reach at each tick form an interval (:func:`joint_reach`, within the
    position limits), so the configurations reachable at a tick are a box; a breach is certain
    when one link point breaches over the whole box (:func:`_box_proof`). Exact up to the
    branch and bound's budget, which only ever withholds a proof: what it names is certain."""
    reach = ArmReach.at(robot, q)
    ddq = PlannerConfig().ddq_limits(robot.nv)
    end = min(last_tick, tick + int(round(PROOF_HORIZON / dt)))
    low, high = joint_reach(max(end - tick, 0), np.asarray(dq, dtype=float), ddq, robot.dq_max, dt)
    below, above = robot.q_lower - q, robot.q_upper - q
    limit = reach.radii[:, None] + ARM_RADII[None] + d_safe  # (P, 3)
    for k in range(tick, end + 1):
        lo, hi = np.maximum(low[k - tick], below), np.minimum(high[k - tick], above)
        lo, hi = np.where(lo <= hi, lo, low[k - tick]), np.where(lo <= hi, hi, high[k - tick])  # unclipped if empty
        joints = case.joints(k * dt)
        a, b = joints[:3], joints[1:]
        # A point farther than its lever times its joints' reach can escape: no proof possible.
        travel = reach.moved_by @ np.maximum(np.abs(lo), np.abs(hi))
        rows = np.flatnonzero((_point_segment_distance(reach.points, a, b) - limit - (reach.levers * travel)[:, None] < 0.0).any(axis=1))
        if rows.size and _box_proof(reach, rows, lo, hi, a, b, limit) is not None:
            return k * dt
    return None


#: Candidate command sequences per round of the escape search, and its rounds.
ESCAPE_SAMPLES = 256
ESCAPE_ROUNDS = 8


@dataclass(frozen=True)
class Escape:
    """A witness that a run was survivable: ``commands`` (L, nv) rad/s, each held ``dt`` from the
    state at ``tick`` on, within every joint limit, keeping the true distance at least d_safe
    at every tick through the last one, ``margin`` (m) the least distance less d_safe."""

    tick: int
    commands: np.ndarray
    margin: float


def _escape_scores(robot, reach: ArmReach, case: Case, q: np.ndarray, commands: np.ndarray, tick: int, d_safe: float,
                   dt: float = DT) -> tuple[np.ndarray, np.ndarray]:
    """For each command sequence (N, L, nv): the ticks (N,) it keeps the true distance >=
    d_safe and the joints within their position limits, from the state itself (tick 0) on, and
    its least distance less d_safe (N,) m over the ticks evaluated (-inf past a position limit).
    A sequence escapes when it lasts all L + 1 ticks. Capsule end points by
    :meth:`ArmReach.moved` (exact), true capsule distances; a sequence is dropped at its first
    failing tick."""
    n, steps, nv = commands.shape
    k = robot.num_capsules
    radii = reach.radii[0::2]
    offsets = np.zeros((n, nv))
    lasted, margin = np.zeros(n, dtype=int), np.full(n, np.inf)
    alive = np.arange(n)
    for i in range(steps + 1):
        if i:
            offsets[alive] += commands[alive, i - 1] * dt
        q_i = q + offsets[alive]
        within = ((q_i >= robot.q_lower) & (q_i <= robot.q_upper)).all(axis=1)
        ends = reach.moved(np.tile(np.arange(2 * k), alive.size), np.repeat(offsets[alive], 2 * k, axis=0)).reshape(-1, 2, 3)
        d = capsule_distances(np.ascontiguousarray(ends[:, 0]), np.ascontiguousarray(ends[:, 1]), np.tile(radii, alive.size),
                              case.person((tick + i) * dt), check=False).distance
        gap = d.min(axis=1).reshape(alive.size, k).min(axis=1) - d_safe
        margin[alive] = np.minimum(margin[alive], np.where(within, gap, -np.inf))
        survive = within & (gap >= 0.0)
        lasted[alive[survive]] += 1
        alive = alive[survive]
        if not alive.size:
            break
    return lasted, margin


def find_escape(robot, case: Case, q: np.ndarray, dq: np.ndarray, tick: int, last_tick: int, d_safe: float,
                dt: float = DT, samples: int = ESCAPE_SAMPLES, rounds: int = ESCAPE_ROUNDS) -> Escape | None:
    """An :class:`Escape` from the state ``q`` (rad), last command ``dq`` (rad/s) at ``tick``
    against the case's true motion, or None when the search finds none.

    The horizon runs to ``last_tick``, or to the end of the person's motion plus the ticks the
    arm needs to brake to rest, if earlier: every sequence of the family ends at rest, and a
    still arm beside a still person keeps its distance. The family (:class:`vpf_qp.escape.Sequences`, the look-ahead's):
    each joint speeds towards a target velocity until a switch tick, then brakes. A
    cross-entropy search over (target, switch): a first round of random targets (mostly a
    joint's full speed either way, or still), then rounds drawn around the best eighth.
    Seeded from the case: the same state gives the same answer. What it returns is checked
    (every tick evaluated); that it returns None proves nothing."""
    rng = np.random.default_rng([case.seed, tick, 1013])
    reach = ArmReach.at(robot, q, points_per_capsule=2)  # the capsules' end points
    nv = robot.nv
    ddq, dq_max = PlannerConfig().ddq_limits(nv), robot.dq_max
    dq = np.asarray(dq, dtype=float)
    brake_ticks = int(math.ceil(float(np.max(np.maximum(dq_max, np.abs(dq)) / (ddq * dt))))) + 1
    steps = min(last_tick - tick, max(int(math.ceil(case.human_end / dt)) - tick, 0) + brake_ticks)
    if steps < 0:
        return None
    latest = max(steps - brake_ticks, 1)
    full = rng.choice((-1.0, 0.0, 1.0), (samples, nv), p=(0.4, 0.2, 0.4)) * dq_max
    target = np.where(rng.random((samples, nv)) < 0.3, rng.uniform(-1.0, 1.0, (samples, nv)) * dq_max, full)
    switch = rng.integers(0, latest + 1, (samples, nv))
    for _ in range(rounds):
        commands = Sequences(dq, target, switch * dt).commands(steps, ddq, dt)
        lasted, margin = _escape_scores(robot, reach, case, q, commands, tick, d_safe, dt)
        escaped = np.flatnonzero(lasted == steps + 1)
        if escaped.size:
            best = int(escaped[np.argmax(margin[escaped])])
            return Escape(tick, commands[best], float(margin[best]))
        # Longest survival first, then the shallowest breach (a margin < 0 maps into [-1, 0)).
        depth = np.maximum(margin, -1e6)
        elite = np.argsort(lasted + depth / (1.0 - depth))[-max(samples // 8, 2):]
        target = np.clip(rng.normal(target[elite].mean(0), target[elite].std(0) + 0.05 * dq_max, (samples, nv)), -dq_max, dq_max)
        switch = np.clip(np.rint(rng.normal(switch[elite].mean(0), switch[elite].std(0) + 1.0, (samples, nv))), 0, latest).astype(int)
    return None


@dataclass
class Run:
    """What one method did on one scenario (true-arm measures)."""

    robot: str
    seed: int
    kind: str
    method: str
    #: No certain breach from the run's own state at the person's onset (the clairvoyant rule).
    survivable: bool
    min_distance: float
    collision: bool
    breach: bool
    ssm_violations: int
    protective_stops: int
    arrived: bool
    time_to_goal: float
    finite: bool
    accel_excess: float
    steps: int
    seconds: float
    peak_speed: float
    dropout: float
    moved_at_onset: float = 0.0
    modes: dict[str, int] = field(default_factory=dict)
    #: No certain breach from the run's state when the first frame showing the motion arrives
    #: (the causal rule).
    causal_survivable: bool = True
    #: An escape from that state is shown: the run kept d_safe, or :func:`find_escape` found one.
    #: Causally survivable runs without one are undecided.
    causal_escape: bool = True
    #: The detection rule: an escape is shown from the run's state when a 4-sigma detector first
    #: sees the motion (:func:`detected_at`): the run kept d_safe, or :func:`find_escape` found
    #: one from there. None: not judged (the runs files of commits before the rule).
    detected_escape: bool | None = None
    #: The end effector's distance (m) from the goal position at the run's last tick: how far a
    #: run that did not arrive still had to go. None: the runs files of commits before it.
    goal_distance: float | None = None
    #: The fastest the arm itself closed on the person's true arm (m/s) at a tick below d_safe:
    #: the true distance's rate of change under that tick's command, the person held still. At
    #: most 0: the person came to an arm that stood or drew back, the outcome speed and
    #: separation monitoring accepts (ISO/TS 15066: the robot stopped before contact). None:
    #: never below d_safe, or a runs file from before the field.
    arm_approach: float | None = None
    #: The time to goal (s) when a run that reached its end without arriving, the person's
    #: motion over, is given the time the reach takes without a person from where the person
    #: left the arm plus 4 s, the same margin (the run's own allowance is the reach from its
    #: start, which a person who pushed the arm back leaves short); otherwise ``time_to_goal``.
    #: nan: it did not arrive. None: not asked (``--late-arrivals``) or a file from before it.
    late_arrival: float | None = None
    #: Ticks at which the arm itself closed on the person's true arm (the closing rate of the
    #: true distance under the tick's command, the person held, above ``ARM_STILL``) while the
    #: true separation was below the protective separation distance S_p of that closing speed
    #: (ISO/TS 15066 5.5.4.2.3 with the suite's ``SSM`` at ``DT``, the stop of
    #: :func:`vpf_qp.ssm.controlled_stop`). The planner's own check (``ssm_violations``) uses the
    #: tracked arm and the previous command's speed; this one the command sent and the truth.
    #: Counted for every method. None: a runs file from before the measure.
    ssm_closing: int | None = None


@dataclass
class Record:
    """Time series of one run: t, true distance, max |dq|, mode, tracker age (the figure), and
    the loop's state at each tick before its step, (q, last command) (rad, rad/s): where a
    reaction from that tick would start (``benchmarks/detection.py``). SSM on the command sent
    (``benchmarks/ssm_report.py``): ``closing``, whether the tick counts in
    :attr:`Run.ssm_closing` (the nearest distance's closing against its S_p); ``pair_excess``
    (m/s), the largest amount by which a robot-person capsule pair within ``predictive_reach``
    closes, by the true distances' change, faster than its own separation's S_p allows
    (:func:`vpf_qp.ssm.approach_limit`, -inf: none within reach); ``reported`` (m/s), the
    step's own ``info.ssm_closing_speed``. Why the arm closes (``benchmarks/arm_closing.py``):
    ``approach`` (m/s), the arm's own closing rate of the nearest true distance under the tick's
    command, the person held (:attr:`Run.arm_approach`'s, nan for a non-finite command);
    ``fallback``, the step's ``info.fallback``; ``tracked`` (m), its ``info.min_distance``, the
    nearest distance to the tracked arm; ``violated``, how many distance rows of the step's QP
    (:attr:`vpf_qp.Planner.last_problem`) the command exceeds by more than
    :data:`vpf_qp.qp.FEASIBILITY_TOLERANCE` (0 without a QP or rows)."""

    t: list = field(default_factory=list)
    distance: list = field(default_factory=list)
    speed: list = field(default_factory=list)
    mode: list = field(default_factory=list)
    age: list = field(default_factory=list)
    state: list = field(default_factory=list)
    closing: list = field(default_factory=list)
    pair_excess: list = field(default_factory=list)
    reported: list = field(default_factory=list)
    approach: list = field(default_factory=list)
    fallback: list = field(default_factory=list)
    tracked: list = field(default_factory=list)
    violated: list = field(default_factory=list)


#: PlannerConfig settings a run changes, as sorted (name, value) pairs: empty for the defaults.
Settings = tuple[tuple[str, float], ...]


def arm_closed(run: Run) -> bool:
    """Whether the arm itself closed on the person below d_safe, faster than ``ARM_STILL``
    (:attr:`Run.arm_approach`; False for a run never below d_safe or from a file before it)."""
    return run.arm_approach is not None and run.arm_approach > ARM_STILL


def violated_rows(problem, dq: np.ndarray) -> int:
    """How many rows ``G dq <= h`` of ``problem`` the command ``dq`` (nv,) rad/s exceeds by more
    than :data:`vpf_qp.qp.FEASIBILITY_TOLERANCE` m/s (0 for no problem, or one without rows)."""
    if problem is None or problem.G is None:
        return 0
    return int(np.count_nonzero(problem.G @ dq - problem.h > FEASIBILITY_TOLERANCE))


def make_planner(robot, method: str, settings: Settings = (), solver: str | None = None) -> vpf_qp.Planner:
    """The planner of ``method`` with the PlannerConfig ``settings`` changed (e.g.
    ``(("retreat_derate", 0.0),)``: the damper alone, the planner as it was before the
    braking-distance bound), and its backend replaced by ``solver`` when given."""
    own_solver, field_name, ssm = METHODS[method]
    config = PlannerConfig(**dict(settings))
    return vpf_qp.Planner(robot, config, solver=solver or own_solver, field=field_name, tracker=SkeletonTracker(),
                          ssm=SSM if ssm else None)


def _feed(tracker: SkeletonTracker, frames: list, i_frame: int, t: float) -> int:
    """Give ``tracker`` the frames delivered by ``t`` from ``frames[i_frame:]``; the next index."""
    while i_frame < len(frames) and frames[i_frame].delivery <= t:
        tracker.update(frames[i_frame].capture, frames[i_frame].joints)
        i_frame += 1
    return i_frame


def _goal_reached(robot, goal_pose: pin.SE3, config: PlannerConfig) -> tuple[bool, float]:
    """After ``robot.update``: whether the end effector is at ``goal_pose`` within the config's
    tolerances, and its distance from the goal position (m)."""
    pose = robot.ee_placement()
    distance = float(np.linalg.norm(goal_pose.translation - pose.translation))
    turn = np.linalg.norm(pin.log3(goal_pose.rotation @ pose.rotation.T))
    return bool(distance <= config.goal_tolerance and turn <= config.goal_rot_tolerance), distance


def _late_arrival(robot, planner: vpf_qp.Planner, case: Case, goal_pose: pin.SE3, q_left: np.ndarray, q: np.ndarray,
                  dq: np.ndarray, tick: int, i_frame: int, dt: float) -> float:
    """When a run that has not arrived by its end (tick ``tick``, state ``q``, last command ``dq``,
    ``i_frame`` frames fed) arrives if given the time the reach takes without a person from
    where the person left the arm (``q_left``, at the end of their motion) plus 4 s: the closed
    loop continued until then, nothing else measured. nan if it does not arrive by then, or when
    that allowance ends before the run's."""
    alone = free_reach_time(robot, dataclasses.replace(random_human_arm(robot, case.seed), q_start=q_left))
    stop = int(math.floor((case.human_end + alone + 4.0) / dt + 1e-9)) + 1
    # The stream draws its frames in capture order: the longer list begins with the run's own.
    frames = case.stream().frames(0.0, stop * dt)
    for k in range(tick, stop):
        t = k * dt
        i_frame = _feed(planner.tracker, frames, i_frame, t)
        robot.update(q, check=False)
        at_goal, _ = _goal_reached(robot, goal_pose, planner.config)
        dq = np.asarray(planner.step(q, case.q_goal, (), dt, now=t).dq, dtype=float)
        if at_goal and np.max(np.abs(dq)) <= SPEED_TOLERANCE:
            return t
        q = robot.integrate(q, dq, dt)
    return math.nan


def run_case(robot, planner: vpf_qp.Planner, case: Case, method: str, *, frames=None, record: Record | None = None,
             dt: float = DT, judge: str = "breached", late: bool = False) -> Run:
    """Closed loop of ``planner`` (its tracker fed from the case's stream) on ``case``.

    ``frames`` replaces the stream's frames (the dropped-stream figure); ``record`` collects the
    time series. ``judge``: whether the run's survivability under both rules is proven from its
    own state at the onset and at :func:`seen_at` (:func:`certain_breach`): ``"breached"`` (the
    default) for the runs that went below d_safe only -- a run that did not cannot have had a
    certain breach, so the others are survivable without the proof -- ``"all"``, or ``"none"``
    (every run counts as survivable, with an escape). A causally survivable run that went below
    d_safe also gets an escape search from its state at :func:`seen_at` (:func:`find_escape`):
    ``causal_escape`` says whether survival was shown, not just a loss not proven. One with that
    escape gets a second search, from its state at :func:`detected_at` (``detected_escape``).
    ``late``: a run that reached its end without arriving or colliding, the person's motion
    over, is continued by :func:`_late_arrival` (``late_arrival``; not with ``frames``)."""
    start = time.perf_counter()
    planner.reset()
    planner.tracker.reset()
    config = planner.config
    frames_given = frames
    frames = case.stream().frames(0.0, case.duration) if frames is None else frames
    goal_pose = robot.ee_pose(case.q_goal)
    q, dq_prev = case.q_start.copy(), np.zeros(robot.nv)
    n = case.last_tick(dt) + 1
    i_frame, work = 0, None
    min_d, ssm_violations, stops, arrival = math.inf, 0, 0, math.nan
    finite, accel_excess, was_stopped, modes = True, 0.0, False, {}
    k, ends0, moved_at_onset, arm_approach, ssm_closing = 0, None, 0.0, -math.inf, 0
    ssm = for_period(SSM, dt)
    react = {"survivable": case.onset, "causal_survivable": seen_at(case, frames),
             "detected": detected_at(case, frames)} if judge != "none" else {}
    ticks = {rule: reaction_tick(at, dt) for rule, at in react.items()}
    states, q_left = {}, None
    for k in range(n):
        t = k * dt
        for rule, tick in ticks.items():  # the state the loop is in when it could first react
            if rule not in states and tick is not None and k >= tick:
                states[rule] = (q.copy(), dq_prev.copy(), k)
        if q_left is None and t >= case.human_end:  # where the person left the arm
            q_left = q.copy()
        i_frame = _feed(planner.tracker, frames, i_frame, t)
        robot.update(q, check=False)
        A, B, R = robot.capsule_segments()
        if ends0 is None:
            ends0 = np.concatenate((A, B)).copy()
        if t <= case.onset:  # how far the arm is from its start pose when the person sets off
            moved_at_onset = float(np.linalg.norm(np.concatenate((A, B)) - ends0, axis=1).max())
        person = case.person(t)
        work = capsule_distances(A, B, R, person, out=work, check=False)
        d = float(work.distance.min())
        min_d = min(min_d, d)
        at_goal, goal_distance = _goal_reached(robot, goal_pose, config)

        step = planner.step(q, case.q_goal, (), dt, now=t)
        info, dq = step.info, np.asarray(step.dq, dtype=float)
        finite &= bool(np.all(np.isfinite(dq)))
        accel_excess = max(accel_excess, float(np.max(np.abs(dq - dq_prev) - planner.ddq_max * dt)))
        modes[info.mode] = modes.get(info.mode, 0) + 1
        # Every run starts stale until the first frame is delivered: only later stops count.
        stopped = info.mode == "protective_stop" and planner.tracker.timestamp is not None
        stops += stopped and not was_stopped
        was_stopped = stopped
        if (info.separation is not None and info.ssm_scale > 0.0 and info.separation < info.protective_distance - 1e-9
                and np.max(np.abs(dq)) > MOVING):
            ssm_violations += 1
        if record is not None:
            record.t.append(t)
            record.distance.append(d)
            record.speed.append(float(np.max(np.abs(dq))))
            record.mode.append(info.mode)
            record.age.append(min(float(info.tracker_age), 1.0))
            record.state.append((q.copy(), dq_prev.copy()))
        inside_sp = False
        if finite:  # the arm's own share of the closing: move it, hold the person
            q_next = robot.integrate(q, dq, dt)
            robot.update(q_next, check=False)
            ahead = capsule_distances(*robot.capsule_segments(), person, check=False)
            closing = (d - float(ahead.distance.min())) / dt
            if d < config.d_safe:
                arm_approach = max(arm_approach, closing)
            if closing > ARM_STILL:  # its stop decelerates the point uniformly (point_braking)
                inside_sp = d < protective_distance(None, closing, ssm, closing / stop_time(dq, planner.ddq_max))
                ssm_closing += inside_sp
            if record is not None:  # the same per pair, as the step's own report judges it
                excess = (work.distance - ahead.distance) / dt - approach_limit(work.distance, stop_time(dq, planner.ddq_max), ssm)
                record.pair_excess.append(float(np.max(excess, where=work.distance < config.predictive_reach, initial=-np.inf)))
        elif record is not None:
            record.pair_excess.append(math.nan)
        if record is not None:
            record.closing.append(inside_sp)
            record.reported.append(info.ssm_closing_speed)
            record.approach.append(closing if finite else math.nan)
            record.fallback.append(info.fallback)
            record.tracked.append(info.min_distance)
            record.violated.append(violated_rows(planner.last_problem, dq))
        if d < 0.0 or not finite:
            break
        if at_goal and np.max(np.abs(dq)) <= SPEED_TOLERANCE:
            if math.isnan(arrival):
                arrival = t
            if t >= case.human_end:
                break
        q = q_next
        dq_prev = dq
    d_safe = config.d_safe
    prove = judge == "all" or min_d < d_safe
    verdicts = {rule: certain_breach(robot, case, *states[rule], k, d_safe) is None
                if prove and rule in states else True for rule in ("survivable", "causal_survivable") if rule in react}
    # A run that kept d_safe is its own escape; one that did not needs a witness, from the state
    # it was in when the first frame showing the motion arrived (causal), and again from the
    # state when a detector could see it (none if it never could, or the run had ended).
    kept = judge == "none" or min_d >= d_safe
    escape = kept or (verdicts["causal_survivable"] and "causal_survivable" in states
                      and find_escape(robot, case, *states["causal_survivable"], n - 1, d_safe, dt) is not None)
    detected_escape = kept or (escape and "detected" in states
                               and find_escape(robot, case, *states["detected"], n - 1, d_safe, dt) is not None)
    late = late and frames_given is None
    ran_out = k == n - 1 and min_d >= 0.0 and finite and math.isnan(arrival) and q_left is not None
    late_arrival = (None if not late else _late_arrival(robot, planner, case, goal_pose, q_left, q, dq_prev, n, i_frame, dt)
                    if ran_out else arrival)
    seconds = time.perf_counter() - start
    return Run(
        robot=case.robot, seed=case.seed, kind=case.kind, method=method, survivable=verdicts.get("survivable", True),
        min_distance=min_d, collision=min_d < 0.0, breach=min_d < config.d_safe - BREACH_TOLERANCE,
        ssm_violations=ssm_violations, protective_stops=stops, arrived=not math.isnan(arrival),
        time_to_goal=arrival, finite=finite, accel_excess=max(accel_excess, 0.0), steps=k + 1,
        seconds=seconds, peak_speed=case.peak_speed, dropout=case.dropout,
        moved_at_onset=moved_at_onset, modes=modes, causal_survivable=verdicts.get("causal_survivable", True),
        causal_escape=bool(escape), detected_escape=bool(detected_escape), goal_distance=goal_distance,
        arm_approach=arm_approach if math.isfinite(arm_approach) else None, late_arrival=late_arrival,
        ssm_closing=ssm_closing,
    )


# --------------------------------------------------------------------------------------------
# Workers and aggregation

_ROBOTS: dict = {}
_PLANNERS: dict = {}


def evaluate(task: tuple) -> list[Run]:
    """Every method on the scenario (robot, seed, methods, short[, settings[, late]]): one worker
    task (``late``: :func:`run_case`'s, for the runs that did not arrive)."""
    name, seed, methods, short, *rest = task
    settings = rest[0] if rest else ()
    late = rest[1] if len(rest) > 1 else False
    robot = worker_robot(name)
    case = draw_case(robot, seed, short=short)
    return [run_case(robot, worker_planner(name, method, settings), case, method, late=late) for method in methods]


def worker_robot(name: str):
    """The robot ``name``, loaded once per worker process."""
    if name not in _ROBOTS:
        _ROBOTS[name] = load_robot(name)
    return _ROBOTS[name]


def worker_planner(name: str, method: str, settings: Settings = ()) -> vpf_qp.Planner:
    """The planner of ``method`` on :func:`worker_robot`'s ``name``, built once per worker
    process (:func:`run_case` resets it)."""
    key = (name, method, settings)
    if key not in _PLANNERS:
        _PLANNERS[key] = make_planner(worker_robot(name), method, settings)
    return _PLANNERS[key]


def rate_interval(events: int, n: int) -> tuple[float, float]:
    """Wilson 95 % confidence interval of a rate seen ``events`` times in ``n`` scenarios (nan
    without scenarios): with none seen, the upper end is what ``n`` runs can rule out."""
    if not n:
        return math.nan, math.nan
    interval = binomtest(events, n).proportion_ci(confidence_level=0.95, method="wilson")
    return float(interval.low), float(interval.high)


def summarise(runs: list[Run]) -> dict:
    """Counts of scenarios (not steps) with each event, the breach rate's 95 % interval,
    arrival rate, median time to goal."""
    n = len(runs)
    times = [r.time_to_goal for r in runs if r.arrived]
    breaches = sum(r.breach for r in runs)
    low, high = rate_interval(breaches, n)
    return {
        "scenarios": n,
        "collisions": sum(r.collision for r in runs),
        "breaches": breaches,
        "breach_rate_low": low,
        "breach_rate_high": high,
        # None for runs files from before the measure: their breaches cannot be split.
        "breaches_arm_closing": (sum(r.breach and arm_closed(r) for r in runs)
                                 if all(r.arm_approach is not None for r in runs if r.breach) else None),
        "below_d_safe": sum(r.min_distance < PlannerConfig().d_safe for r in runs),
        "ssm_violations": sum(r.ssm_violations > 0 for r in runs),
        "ssm_closing": (sum(r.ssm_closing > 0 for r in runs) if all(r.ssm_closing is not None for r in runs) else None),
        "protective_stops": sum(r.protective_stops > 0 for r in runs),
        "arrivals": sum(r.arrived for r in runs),
        "arrival_rate": (sum(r.arrived for r in runs) / n) if n else math.nan,
        # None unless every run was given the allowance from where the person left the arm.
        "late_arrivals": (sum(math.isfinite(r.late_arrival) for r in runs)
                          if all(r.late_arrival is not None for r in runs) else None),
        "time_to_goal_median": float(np.median(times)) if times else math.nan,
        "min_distance": min((r.min_distance for r in runs), default=math.inf),
        "nonfinite": sum(not r.finite for r in runs),
        "accel_excess_max": max((r.accel_excess for r in runs), default=0.0),
    }


COLUMNS = [
    ("scenarios", "scenarios"), ("collisions", "collisions"), ("breaches", f"breaches (< d_safe - {BREACH_TOLERANCE})"),
    ("breach_rate_low", "breach rate, 95 % CI"), ("breaches_arm_closing", "of them, arm closing"),
    ("below_d_safe", "< d_safe"), ("ssm_violations", "SSM viol."), ("ssm_closing", "SSM, arm closing"),
    ("protective_stops", "prot. stops"),
    ("arrivals", "arrivals"), ("arrival_rate", "rate"), ("late_arrivals", "arrivals, later allowance"),
    ("time_to_goal_median", "t goal med. (s)"), ("min_distance", "min dist (m)"),
]


def _cell(key: str, value, method: str, summary: dict) -> str:
    if key == "ssm_violations" and not METHODS[method][2]:
        return "n/a"
    if value is None:
        return "-"
    if key == "breach_rate_low":
        return "-" if math.isnan(value) else f"{100 * value:.1f}-{100 * summary['breach_rate_high']:.1f} %"
    if isinstance(value, float):
        return "-" if math.isnan(value) else (f"{value:.2f}" if key == "arrival_rate" else f"{value:.3f}" if "distance" in key else f"{value:.1f}")
    return str(value)


#: The tables' sets of runs, (rule, set) -> (heading, membership). The causal rule's sets
#: split its survivable runs (no certain breach proven) into those with an escape shown and the
#: undecided rest.
SETS: dict[tuple[str, str], tuple[str, Callable[[Run], bool]]] = {
    ("causal", "escape"): ("Survivable scenarios, escape shown, causal rule (reaction from the first frame that shows "
                           "the motion)", lambda r: r.causal_escape),
    ("causal", "undecided"): ("Undecided scenarios, causal rule (no certain breach proven, no escape found; reported "
                              "apart)", lambda r: r.causal_survivable and not r.causal_escape),
    ("causal", "unsurvivable"): ("Unsurvivable scenarios, causal rule (breach certain, reported apart)",
                                 lambda r: not r.causal_survivable),
    ("detected", "escape"): ("Survivable scenarios, escape shown, detection rule (reaction from the first frame in "
                             "which a 4-sigma detector sees the motion)", lambda r: r.detected_escape is True),
    ("detected", "lost"): ("Escape shown under the causal rule but none from the detection (lost before the motion "
                           "could be seen; reported apart)", lambda r: r.causal_escape and r.detected_escape is False),
    ("clairvoyant", "survivable"): ("Survivable scenarios, clairvoyant rule (reaction at the onset itself; no certain "
                                    "breach proven)", lambda r: r.survivable),
    ("clairvoyant", "unsurvivable"): ("Unsurvivable scenarios, clairvoyant rule (breach certain, reported apart)",
                                      lambda r: not r.survivable),
}


def tables(runs: list[Run], robots, methods) -> tuple[str, list[dict]]:
    """Markdown tables (one per set of :data:`SETS`) and the CSV rows; none of the detection
    rule for runs that were not judged by it (older runs files)."""
    out, rows = [], []
    judged = {"detected": any(r.detected_escape is not None for r in runs)}
    for (rule, name), (heading, member) in SETS.items():
        if not judged.get(rule, True):
            continue
        out += [f"### {heading}", "", "| robot | method | " + " | ".join(c for _, c in COLUMNS) + " |",
                "|---|---|" + "---|" * len(COLUMNS)]
        for robot in [*robots, "all"]:
            for method in methods:
                chosen = [r for r in runs if r.method == method and member(r) and robot in (r.robot, "all")]
                s = summarise(chosen)
                rows.append({"rule": rule, "set": name, "robot": robot, "method": method, **s})
                out.append(f"| {robot} | {METHOD_LABELS[method]} | " + " | ".join(_cell(k, s[k], method, s) for k, _ in COLUMNS) + " |")
        out.append("")
    return "\n".join(out), rows


def verdict(run: Run) -> str:
    """The causal rule's word on a run: its set of :data:`SETS` ("escape", "undecided", "unsurvivable")."""
    return next(name for (rule, name), (_, member) in SETS.items() if rule == "causal" and member(run))


def failures(runs: list[Run]) -> str:
    """The (clairvoyantly) survivable QP+SSM runs that collided or breached, with seeds and
    the causal rule's :func:`verdict`, then the survivable runs that did not arrive, counted by
    kind (listing them would be most of a large run)."""
    lines, stalled = [], {}
    for r in sorted(runs, key=lambda r: (r.robot, r.seed)):
        if r.method != "qp_ssm" or not r.survivable:
            continue
        if not (r.breach or r.collision):
            if not r.arrived:
                stalled.setdefault(r.kind, []).append(r)
            continue
        what = "collision" if r.collision else "breach"
        modes = ", ".join(f"{m} {c}" for m, c in sorted(r.modes.items(), key=lambda x: -x[1]))
        causal, detected = verdict(r), {True: "escape", False: "lost", None: "-"}[r.detected_escape]
        approach = "-" if r.arm_approach is None else f"{r.arm_approach:.3f}"
        lines.append(f"| {r.robot} | {r.seed} | {r.kind} | {r.peak_speed:.2f} | {r.dropout:.2f} | {causal} | {detected} | {what} | "
                     f"{r.min_distance:.3f} | {approach} | {modes} |")
    table = ["| robot | seed | kind | peak hand m/s | dropout | causal rule | detection rule | outcome | min dist (m) | "
             "arm approach (m/s) | steps per mode |", "|---|---|---|---|---|---|---|---|---|---|---|", *lines] if lines else ["None."]
    kinds = []
    for kind, rs in sorted(stalled.items()):
        left = [r.goal_distance for r in rs if r.goal_distance is not None]
        near = f"{sum(d <= NEAR_GOAL for d in left)}" if left else "-"
        later = (f"{sum(math.isfinite(r.late_arrival) for r in rs)}" if all(r.late_arrival is not None for r in rs) else "-")
        kinds.append(f"| {kind} | {len(rs)} | {np.median([r.min_distance for r in rs]):.3f} | "
                     f"{f'{np.median(left):.3f}' if left else '-'} | {near} | {later} |")
    table += ["", "Survivable runs with no collision or breach that did not arrive, by kind, and how far from the goal "
              f"they ended (within {NEAR_GOAL} m: still converging when the time allowance ran out):", "",
              "| kind | runs | min dist (m, median) | goal distance at the end (m, median) | "
              f"within {NEAR_GOAL} m of the goal | arrive with the later allowance |", "|---|---|---|---|---|---|",
              *kinds] if kinds else []
    return "\n".join([*table, ""])


# --------------------------------------------------------------------------------------------
# Per-run records: a large run in chunks (seed ranges, machines), merged into one report

#: The per-run file of a results directory: one row per scenario and method.
RUNS_FILE = "runs.csv"
_RUN_TYPES = typing.get_type_hints(Run)
#: Columns a runs file may lack (written as empty when None): rules added after the file's commit.
_OPTIONAL = {f.name for f in dataclasses.fields(Run) if f.default is None}


#: What produced a run besides its scenario: the commit and the PlannerConfig settings changed
#: (``--set``, :func:`format_settings`; empty for the defaults). Chunks merge only when their
#: settings agree, and their commits too unless shared runs bridge them (:func:`merge`). Files
#: written before ``--set`` have a ``retreat_derate`` column instead.
PROVENANCE = ("commit", "settings")


def settings_items(settings: Settings) -> list[str]:
    """``settings`` as ``NAME=VALUE`` strings, the form :func:`parse_settings` reads."""
    return [f"{name}={value!r}" for name, value in settings]


def format_settings(settings: Settings) -> str:
    """``settings`` as ``name=value;name=value`` (the runs file's column; "" for none)."""
    return ";".join(settings_items(settings))


def parse_settings(items: typing.Iterable[str]) -> Settings:
    """``NAME=VALUE`` strings (``--set``, :func:`settings_items`, or a runs file's column split
    at ``;``) as sorted :data:`Settings`; ValueError unless each names a numeric PlannerConfig
    setting (an integer one takes an integer) that accepts the value."""
    kinds = {f.name: f.type for f in dataclasses.fields(PlannerConfig) if f.type.startswith(("float", "int"))}
    settings = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or name not in kinds:
            raise ValueError(f"{item!r}: expected NAME=VALUE, NAME a numeric PlannerConfig setting")
        try:
            settings[name] = int(value) if kinds[name] == "int" else float(value)
        except ValueError:
            raise ValueError(f"{item!r}: {name} takes {'an integer' if kinds[name] == 'int' else 'a number'}") from None
    try:
        PlannerConfig(**settings)
    except ConfigError as error:
        raise ValueError(str(error)) from None
    return tuple(sorted(settings.items()))


def write_runs(path: Path, runs: list[Run], commit: str, settings: Settings = ()) -> None:
    """Every run as a CSV row (``modes`` as JSON), with the commit and settings that produced it."""
    names = [f.name for f in dataclasses.fields(Run)]
    provenance = {"commit": commit, "settings": format_settings(settings)}
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=[*names, *PROVENANCE])
        writer.writeheader()
        for run in runs:
            row = dataclasses.asdict(run)
            writer.writerow({**row, "modes": json.dumps(row["modes"]), **provenance})


def _parse(name: str, text: str):
    kind = _RUN_TYPES[name]
    if name in _OPTIONAL:
        if text == "":
            return None
        kind = next(a for a in typing.get_args(kind) if a is not type(None))
    if kind is bool:
        if text not in ("True", "False"):
            raise ValueError(f"{name}: expected True or False, got {text!r}")
        return text == "True"
    return json.loads(text) if name == "modes" else kind(text)


def _rows(path: Path) -> typing.Iterator[tuple[Run, tuple[str, str]]]:
    """Each run of a :func:`write_runs` file with the (commit, settings) it came from."""
    names = [f.name for f in dataclasses.fields(Run)]
    with open(path, newline="") as f:
        for i, row in enumerate(csv.DictReader(f), start=2):
            if "settings" not in row and "retreat_derate" in row:  # a file from before --set
                derate = row["retreat_derate"]
                row["settings"] = format_settings((("retreat_derate", float(derate)),)) if derate else ""
            missing = [n for n in (*names, *PROVENANCE) if n not in row and n not in _OPTIONAL]
            if missing:
                raise SystemExit(f"{path}:{i}: missing columns {missing}")
            try:
                run = Run(**{n: _parse(n, row.get(n, "")) for n in names})
            except ValueError as error:
                raise SystemExit(f"{path}:{i}: {error}") from None
            yield run, tuple(row[n] for n in PROVENANCE)


def read_runs(path: Path) -> tuple[list[Run], set[tuple[str, str]]]:
    """The runs of a :func:`write_runs` file and the (commit, settings) they came from, the
    settings as :func:`format_settings` writes them."""
    rows = list(_rows(path))
    return [run for run, _ in rows], {provenance for _, provenance in rows}


#: Chunks of different commits merge when, for every (robot, method) they hold, the commits are
#: linked by chains of at least this many shared runs, each identical in every measure
#: (:func:`merge`). Closed loops amplify a change of the controller or of the suite's judges
#: into other closest approaches in most runs, so this is strong evidence, not proof, that the
#: commits between them changed neither.
BRIDGE_RUNS = 25
#: Between the commits of a merged run (the ``commit`` column and the report's header).
COMMIT_SEPARATOR = " & "


class Merged(typing.NamedTuple):
    """The runs of several chunks, each (robot, seed, method) once."""

    runs: list[Run]
    #: The chunks' commits, in the order they were read, joined by :data:`COMMIT_SEPARATOR`.
    commit: str
    settings: Settings
    #: Runs shared by two commits' chunks, all identical: (commit, commit) -> count.
    bridges: dict[tuple[str, str], int]


def _disagreement(a: Run, b: Run) -> str | None:
    """The first measure in which two runs of one scenario and method differ, or None. The wall
    time is not a measure; an optional one that either run lacks (an older file) is skipped."""
    for name in (f.name for f in dataclasses.fields(Run) if f.name != "seconds"):
        x, y = getattr(a, name), getattr(b, name)
        both_nan = isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y)
        if x is not None and y is not None and x != y and not both_nan:
            return f"{name} {x!r} != {y!r}"
    return None


def _linked(nodes: set[str], edges: typing.Iterable[tuple[str, str]]) -> bool:
    """Whether the ``edges`` join all of ``nodes`` into one group."""
    group = {node: node for node in nodes}

    def root(node: str) -> str:
        while group[node] != node:
            node = group[node]
        return node

    for a, b in edges:
        group[root(a)] = root(b)
    return len({root(node) for node in nodes}) <= 1


def merge(directories: list[Path]) -> Merged:
    """The runs of several results directories, each (robot, seed, method) once, with their
    commits and ``--set`` settings.

    Refused when the settings differ, when two chunks of one commit hold the same run (the seed
    ranges overlap), and when chunks of different commits are not *bridged*: their numbers would
    not be one planner's. Two commits' chunks are bridged by the runs they share (a chunk re-run
    at the later commit over seeds of the earlier one): every shared run must agree in every
    measure (:func:`_disagreement`), and for each (robot, method) the commits that ran it must be
    linked by chains of at least :data:`BRIDGE_RUNS` shared runs of it. Shared runs count once."""
    chosen: dict[tuple[str, int, str], tuple[Run, str, Path]] = {}
    shared: dict[tuple[str, str, str, str], int] = {}  # (commit, commit, robot, method) -> runs
    commits: dict[str, None] = {}
    settings = set()
    for directory in directories:
        path = directory / RUNS_FILE
        if not path.is_file():
            raise SystemExit(f"--merge: {path} does not exist (run benchmarks/safety.py --out {directory} first)")
        for run, (commit, text) in _rows(path):
            settings.add(text)
            commits.update(dict.fromkeys(commit.split(COMMIT_SEPARATOR)))
            key = (run.robot, run.seed, run.method)
            if key not in chosen:
                chosen[key] = (run, commit, directory)
                continue
            first, first_commit, where = chosen[key]
            if first_commit == commit:
                raise SystemExit(f"--merge: {key} is in both {where} and {directory}: chunks of one commit must not overlap")
            difference = _disagreement(first, run)
            if difference is not None:
                raise SystemExit(f"--merge: {key} differs between commit {first_commit} ({where}) and commit {commit} "
                                 f"({directory}): {difference}. The chunks come from different commits that do not measure "
                                 "alike: they are not one planner's numbers")
            pair = tuple(sorted((first_commit, commit)))
            shared[(*pair, run.robot, run.method)] = shared.get((*pair, run.robot, run.method), 0) + 1
    if not chosen:
        raise SystemExit(f"--merge: no runs in {[str(d) for d in directories]}")
    if len(settings) > 1:
        raise SystemExit(f"--merge: the chunks were run with different --set {sorted(t or 'the defaults' for t in settings)}")
    for robot, method in dict.fromkeys((r.robot, r.method) for r, _, _ in chosen.values()):
        holders = {commit for (r, seed, m), (_, commit, _) in chosen.items() if (r, m) == (robot, method)}
        holders |= {c for (a, b, r, m), n in shared.items() if (r, m) == (robot, method) for c in (a, b)}
        links = [(a, b) for (a, b, r, m), n in shared.items() if (r, m) == (robot, method) and n >= BRIDGE_RUNS]
        if not _linked(holders, links):
            counts = {f"{a} / {b}": n for (a, b, r, m), n in shared.items() if (r, m) == (robot, method)}
            raise SystemExit(
                f"--merge: the chunks come from different commits {sorted(holders)}, not bridged for {robot} {method}: "
                f"shared runs {counts or 'none'}, at least {BRIDGE_RUNS} needed between each pair. Re-run "
                f"{BRIDGE_RUNS} or more seeds of an earlier chunk at the later commit (--seed, --per-robot) and merge that too")
    bridges: dict[tuple[str, str], int] = {}
    for (a, b, _, _), n in shared.items():
        bridges[(a, b)] = bridges.get((a, b), 0) + n
    text = next(iter(settings))
    return Merged([run for run, _, _ in chosen.values()], COMMIT_SEPARATOR.join(commits), parse_settings(text.split(";") if text else ()), bridges)


# --------------------------------------------------------------------------------------------
# The dropped-stream figure


def protective_stop_figure(path: Path, robot_name: str = "mico2", seed: int = 56, gap: tuple[float, float] = (2.0, 3.0)) -> Record:
    """QP+SSM on a scenario (by default a person who walks away early, so the arm is moving)
    whose stream loses no frame except those captured in ``gap`` (s): max joint speed, true
    distance, tracker age, with the protective stop shaded. Writes ``path`` (PNG) and returns
    the record."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    robot = load_robot(robot_name)
    case = draw_case(robot, seed)
    stream = SkeletonStream(case.trajectories, seed=seed, noise=case.noise, dropout=0.0, latency=(0.05, 0.1))
    frames = [f for f in stream.frames(0.0, case.duration) if not gap[0] <= f.capture < gap[1]]
    record = Record()
    run_case(robot, make_planner(robot, "qp_ssm"), case, "qp_ssm", frames=frames, record=record, judge="none")
    t = np.array(record.t)
    stop = np.array([m == "protective_stop" for m in record.mode])
    fig = Figure(figsize=(8, 6.5))
    FigureCanvasAgg(fig)
    axes = fig.subplots(3, 1, sharex=True)
    series = [(record.speed, "max |dq| (rad/s)"), (record.distance, "true distance (m)"), (record.age, "tracker age (s)")]
    for ax, (values, label) in zip(axes, series):
        ax.plot(t, values, color="tab:blue")
        ax.set_ylabel(label)
        for k0, k1 in _runs(stop):
            ax.axvspan(t[k0], t[k1 - 1] + DT, color="tab:red", alpha=0.2, lw=0)
        ax.grid(alpha=0.3)
    axes[1].axhline(PlannerConfig().d_safe, color="k", ls="--", lw=0.8)
    axes[2].axhline(SkeletonTracker().config.timeout, color="k", ls="--", lw=0.8)
    for ax in axes:
        ax.axvspan(*gap, color="0.5", alpha=0.15, lw=0)
    axes[-1].set_xlabel("time (s)")
    axes[0].set_title(f"{robot_name} seed {seed}, QP + SSM: frames captured in [{gap[0]}, {gap[1]}) s lost "
                      "(grey); protective stop (red)", fontsize=9)
    bench.save_chart(fig, path, dpi=110)
    return record


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) index ranges where ``mask`` is True."""
    edges = np.flatnonzero(np.diff(np.concatenate(([0], mask.astype(int), [0]))))
    return list(zip(edges[::2], edges[1::2]))


# --------------------------------------------------------------------------------------------
# Command line


def report(runs: list[Run], robots, methods, command: str, out: Path, commit: str, settings: Settings = ()) -> str:
    """Write ``safety.md``, ``safety.csv`` and ``runs.csv`` of ``runs`` (made at ``commit`` with
    the PlannerConfig ``settings`` changed) to ``out``; return the report. The header and ``safety.csv`` name
    ``commit``, the runs' own (the start of the run, or the merged chunks'), not the checkout's
    at report time."""
    env = {**bench.environment(), "commit": commit}
    table, rows = tables(runs, robots, methods)
    header = [
        "# Monte Carlo safety suite (benchmarks/safety.py)", "",
        f"{env['date']}, {env['machine']}, load average {env['load average (1, 5, 15 min)']}; Python {env['python']}; "
        f"{env['versions']}; commit {env['commit']}, default QP backend {env['default QP']}; "
        f"PlannerConfig: that commit's defaults{'' if not settings else ', with ' + format_settings(settings)}.", "",
        command, "",
        f"Counts are scenarios. Breach: true distance below d_safe - {BREACH_TOLERANCE} m; `< d_safe` without the "
        "tolerance. SSM viol.: scenarios with a step where the planner's separation was below its S_p while the task "
        "moved (its own check: tracked arm, previous command). SSM, arm closing: scenarios with a tick at which the "
        f"command sent closed on the true arm faster than {ARM_STILL} m/s while the true separation was below the S_p "
        "of that closing speed (every method). Arrivals, later allowance (--late-arrivals): a run that did not arrive given as long as the reach takes "
        "without a person from where the person left the arm, plus 4 s. "
        f"Arm closing: breaches in which the arm itself closed on the person faster than {ARM_STILL} m/s while "
        "below d_safe (the distance's rate under the tick's command, the person held still); the others are a person "
        "coming to an arm that stood or drew back. Unsurvivable: a certain breach of d_safe proven from the run's own joint state (benchmarks/safety.py, "
        "certain_breach) at the delivery of the first frame that shows the motion (causal) or at the onset itself "
        "(clairvoyant). Escape shown: under the causal rule, the run kept d_safe or an admissible joint command "
        "sequence from that state keeps it against the true motion (find_escape); undecided: neither a proof nor an "
        "escape. Detection rule: the same escape search from the run's state at the delivery of the first frame in "
        f"which the wrist or hand is {DETECTION_SIGMAS:g} noise sigma from its standing position (detected_at); a run with "
        "an escape under the causal rule and none there was lost before a detector could see the motion. The sets are "
        "per run, so they differ between methods.", "",
    ]
    text = ("\n".join(header) + table + "\n### QP + SSM on clairvoyantly survivable scenarios: collisions and breaches\n\n"
            + failures(runs))
    out.mkdir(parents=True, exist_ok=True)
    write_runs(out / RUNS_FILE, runs, commit, settings)
    (out / "safety.md").write_text(text)
    with open(out / "safety.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=[*rows[0], *env])
        writer.writeheader()
        for row in rows:
            writer.writerow({**row, **env})
    return text


def parse_only(text: str) -> list[tuple[str, int]]:
    """``--only``: "robot:seed,robot:seed" as [(robot, seed)], each robot one of :data:`ROBOTS`."""
    chosen = []
    for item in filter(None, text.split(",")):
        robot, _, seed = item.partition(":")
        if robot not in ROBOTS or not seed.strip().isdigit():
            raise argparse.ArgumentTypeError(f"{item!r}: expected robot:seed with a robot of {list(ROBOTS)} and a seed >= 0")
        chosen.append((robot, int(seed)))
    if not chosen:
        raise argparse.ArgumentTypeError("expected at least one robot:seed")
    return list(dict.fromkeys(chosen))


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--per-robot", type=int, default=75, help="scenarios per robot (the full run: 10000)")
    parser.add_argument("--robots", default=",".join(ROBOTS))
    parser.add_argument("--methods", default=",".join(METHODS))
    parser.add_argument("--seed", type=int, default=0, help="first scenario seed of each robot")
    parser.add_argument("--only", type=parse_only, default=None, metavar="ROBOT:SEED,...",
                        help="run these scenarios only (instead of --per-robot, --robots and --seed)")
    sweep.add_executor_arguments(parser)
    parser.add_argument("--out", type=Path, default=RESULTS, help=f"directory of safety.md, safety.csv and {RUNS_FILE}")
    parser.add_argument("--merge", type=Path, nargs="+", metavar="DIR",
                        help=f"run nothing: report the {RUNS_FILE} of these directories together (disjoint chunks of one commit, "
                             "or of commits bridged by shared runs)")
    parser.add_argument("--figure", action="store_true", help=f"also write {FIGURE.relative_to(ROOT)}")
    parser.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", dest="settings",
                        help="change a PlannerConfig setting for every method (repeatable), e.g. escape_horizon=0")
    parser.add_argument("--late-arrivals", action="store_true",
                        help="continue each run that did not arrive by its end, for the time the reach takes without a person "
                             "from where the person left the arm plus 4 s (late_arrival; about doubles those runs' cost)")
    parser.add_argument("--retreat-derate", type=float, default=None,
                        help="--set retreat_derate=X (0: no braking-distance bound; default: the config's)")
    args = parser.parse_args(argv)
    if args.retreat_derate is not None:
        args.settings.append(f"retreat_derate={args.retreat_derate}")
    try:
        settings = parse_settings(args.settings)
    except ValueError as error:
        parser.error(f"--set {error}")
    robots = [r for r in args.robots.split(",") if r] if args.only is None else list(dict.fromkeys(r for r, _ in args.only))
    methods = tuple(m for m in args.methods.split(",") if m)
    unknown = [m for m in methods if m not in METHODS]
    if unknown:
        parser.error(f"unknown methods {unknown}; expected some of {list(METHODS)}")
    if args.merge:
        if settings:
            parser.error("--merge takes the settings of its chunks: drop --set")
        runs, commit, settings, bridges = merge(args.merge)
        robots = [r for r in ROBOTS if any(run.robot == r for run in runs)]
        methods = tuple(m for m in METHODS if any(run.method == m for run in runs))
        seeds = {robot: len({run.seed for run in runs if run.robot == robot}) for robot in robots}
        bridged = "".join(f" Commits {a} and {b} agree in every measure of the {n} runs they share."
                          for (a, b), n in bridges.items())
        command = (f"`python benchmarks/safety.py --merge {' '.join(str(d) for d in args.merge)}`: {len(args.merge)} chunks "
                   f"of commit {commit}, scenarios per robot {seeds}.{bridged}")
    else:
        commit = bench.environment()["commit"]
        chosen = args.only or [(robot, args.seed + i) for robot in robots for i in range(args.per_robot)]
        tasks = [(robot, seed, methods, False, settings, args.late_arrivals) for robot, seed in chosen]
        start = time.perf_counter()
        results = sweep.map_runs(evaluate, tasks, **sweep.executor_options(args), label="safety suite",
                                 note=lambda task: f"{task[0]} seed {task[1]}")
        runs = [run for result in results for run in result]
        wall = time.perf_counter() - start
        per_scenario = wall / max(len(tasks), 1)
        full_hours = per_scenario * 10000 * len(robots) / 3600.0
        selection = (f"--only {','.join(f'{r}:{s}' for r, s in args.only)}" if args.only else
                     f"--per-robot {args.per_robot} --robots {args.robots} --seed {args.seed}")
        command = (
            f"`python benchmarks/safety.py {selection} "
            f"--executor {args.executor}{'' if args.workers is None else f' --workers {args.workers}'} --methods {','.join(methods)}"
            f"{''.join(f' --set {name}={value!r}' for name, value in settings)}{' --late-arrivals' if args.late_arrivals else ''}`: {len(tasks)} scenarios x {len(methods)} methods, "
            f"dt = {DT} s, {wall:.0f} s wall ({per_scenario:.2f} s per scenario, {sum(r.seconds for r in runs):.0f} s of runs). "
            f"The full run (--per-robot 10000, {len(robots)} robots) would take about {full_hours:.1f} h here; "
            f"it can be run in seed chunks (--seed, --out) on several machines and joined with --merge."
        )
    print(report(runs, robots, methods, command, args.out, commit, settings))
    if args.figure:
        protective_stop_figure(FIGURE)
        print(f"wrote {FIGURE}")


if __name__ == "__main__":
    main()
