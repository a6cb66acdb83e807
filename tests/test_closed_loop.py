"""Closed-loop guarantees of the QP layer, per backend and robot (docs/guarantees.md).

Every run is a :func:`vpf_qp.sim.simulate` of a scenario through one backend, oscillation
handling off, checked by ``benchmarks/closed_loop.py``: joint positions within the limits,
joint velocities within the limits, every command within ``ddq_max dt`` of the previous one
(from rest), and the distance measured by the simulator never below ``d_safe - margin(dt)``.
``benchmarks/closed_loop.py`` runs the full 200+ seeds per robot for every backend; here the
default backend gets 200 short runs per robot and the other fast backends fewer.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

from vpf_qp import Planner, PlannerConfig, Sphere, scenarios, solvers
from vpf_qp.robots import available_robots, load_robot

_spec = importlib.util.spec_from_file_location(
    "closed_loop_bench", Path(__file__).resolve().parents[1] / "benchmarks" / "closed_loop.py"
)
closed_loop = importlib.util.module_from_spec(_spec)
sys.modules[_spec.name] = closed_loop  # dataclasses look their module up there
_spec.loader.exec_module(closed_loop)

ROBOTS = {name: load_robot(name) for name in available_robots()}
DEFAULT = solvers.default()
#: HiGHS is slow in closed loop (qpsolvers rebuilds its model each call) and needed a time
#: limit not to hang (tests/test_qp_properties.py): benchmarks/closed_loop.py runs it.
QP_BACKENDS = [n for n in solvers.available() if solvers.get(n).kind == "qp" and n != "highs"]
FAST_BACKENDS = [n for n in ("daqp", "proxsuite", "quadprog", "piqp", "proxqp") if n in QP_BACKENDS and n != DEFAULT]
PAPER_SCENARIOS = ("free", "oscillation", "human_arm")
DEFAULT_SEEDS = range(200)
OTHER_SEEDS = range(200, 210)
#: Short random runs: hands at 0.3-0.5 m/s reach the path within the first seconds.
SHORT_DURATION = 3.0
SUITE_DT = 0.05


def cases(backends, robots):
    """(backend, robot) parameters."""
    return [pytest.param(b, r, id=f"{b}-{r}") for b in backends for r in robots]


def assert_guarantees(results) -> None:
    broken = [r for r in results if not (r.within_limits and r.distance_kept)]
    assert not broken, "\n".join(r.describe() for r in broken)


def summarise(results, solver: str, robot: str) -> str:
    summary = closed_loop.Summary(solver, robot)
    for r in results:
        summary.add(r)
    return summary.row()


@pytest.fixture(scope="module")
def random_suites():
    """The seeded random scenarios of each robot, built once."""
    return {
        name: closed_loop.random_suite(robot, [*DEFAULT_SEEDS, *OTHER_SEEDS], dt=SUITE_DT)
        for name, robot in ROBOTS.items()
    }


# ---------------------------------------------------------------------------- the paper's three
@pytest.mark.parametrize("scenario_name", PAPER_SCENARIOS)
@pytest.mark.parametrize("backend", QP_BACKENDS)
def test_paper_scenario_keeps_every_limit_and_the_distance(backend, scenario_name):
    robot = ROBOTS["mico2"]
    scenario = scenarios.load(scenario_name, robot=robot)
    result = closed_loop.run(robot, scenario, backend)
    print(f"\n{result.describe()}")
    assert_guarantees([result])


# ---------------------------------------------------------------------------- random human arms
@pytest.mark.parametrize("backend, robot_name", cases([DEFAULT], sorted(ROBOTS)))
def test_default_backend_keeps_guarantees_on_200_random_human_arm_scenarios(backend, robot_name, random_suites):
    robot = ROBOTS[robot_name]
    results = [
        closed_loop.run(robot, s, backend, duration=SHORT_DURATION) for s in random_suites[robot_name][: len(DEFAULT_SEEDS)]
    ]
    print(f"\n{closed_loop.Summary.HEADER}\n{summarise(results, backend, robot_name)}")
    assert len(results) == 200
    # Not vacuous: the person comes within the distance rows' reach in most runs. The yield term
    # (w_yield) keeps the arm away from an approaching hand, so the person now comes inside the
    # dampers' d_influence in 28-43 of the 200 runs (about 100 before it) and within 0.25 m of
    # d_safe, where the braking-distance rows of a 1-2 m/s hand act, in 122-139.
    config = PlannerConfig()
    assert sum(r.distance_above_safe < config.d_influence - config.d_safe for r in results) >= 25
    assert sum(r.distance_above_safe < 0.25 for r in results) >= 100
    assert_guarantees(results)


@pytest.mark.parametrize("backend, robot_name", cases(FAST_BACKENDS, sorted(ROBOTS)))
def test_fast_backend_keeps_guarantees_on_random_human_arm_scenarios(backend, robot_name, random_suites):
    robot = ROBOTS[robot_name]
    results = [closed_loop.run(robot, s, backend, duration=SHORT_DURATION) for s in random_suites[robot_name][-len(OTHER_SEEDS):]]
    print(f"\n{summarise(results, backend, robot_name)}")
    assert_guarantees(results)


# ---------------------------------------------------------------------------- the margin
def test_discretisation_margin_shrinks_with_dt_and_bounds_the_distance():
    """The paper's human-arm scenario at two periods: each run keeps d_safe - margin(dt), and the
    margin (a priori, and for the commands actually issued) falls as dt^2."""
    robot = ROBOTS["mico2"]
    scenario = scenarios.load("human_arm", robot=robot)
    coarse, fine = (closed_loop.run(robot, scenario, DEFAULT, dt=dt) for dt in (0.05, 0.01))
    print(f"\n{coarse.describe()}\n{fine.describe()}")
    assert_guarantees([coarse, fine])
    assert fine.a_priori_margin.value == pytest.approx(coarse.a_priori_margin.value / 25)
    assert fine.margin.value < coarse.margin.value
    # The run-based margin is what the check uses; it must be tighter than d_safe to mean anything.
    assert coarse.margin.value < PlannerConfig().d_safe


# ---------------------------------------------------------------------------- pinv contrast
def test_pinv_breaks_a_guarantee_that_every_qp_backend_keeps(random_suites):
    """The paper's Eq. 4 through ``"pinv"`` on the same suite (paper scenarios first, then the
    random ones, stopping at the first broken guarantee): it ignores every limit."""
    robot = ROBOTS["mico2"]
    candidates = [scenarios.load(name, robot=robot) for name in PAPER_SCENARIOS]
    candidates += random_suites["mico2"][:20]
    broken = None
    for scenario in candidates:
        duration = None if scenario.name in PAPER_SCENARIOS else SHORT_DURATION
        result = closed_loop.run(robot, scenario, "pinv", duration=duration)
        if not (result.within_limits and result.distance_kept):
            broken = result
            break
    assert broken is not None, "pinv kept every guarantee on the suite"
    print(f"\npinv breaks: {broken.describe()}")
    excess = max(broken.velocity_excess, broken.acceleration_excess, broken.position_excess)
    assert excess > 1e-3 or not broken.distance_kept
    # The same scenario through the default QP backend keeps them all.
    duration = None if broken.scenario in PAPER_SCENARIOS else SHORT_DURATION
    scenario = next(s for s in candidates if s.name == broken.scenario)
    assert_guarantees([closed_loop.run(robot, scenario, DEFAULT, duration=duration)])


# ---------------------------------------------------------------------------- infeasible cases
def _link_point(robot, q, capsule: int):
    """Midpoint (m) and a unit direction away from the arm at link capsule ``capsule``."""
    robot.update(q)
    A, B, R = robot.capsule_segments()
    mid = 0.5 * (A[capsule] + B[capsule])
    axis = B[capsule] - A[capsule]
    away = np.cross(axis, [0.0, 0.0, 1.0])
    if np.linalg.norm(away) < 1e-6:
        away = np.cross(axis, [1.0, 0.0, 0.0])
    return mid, away / np.linalg.norm(away), float(R[capsule])


def assert_safe_fallback_step(robot, planner, step, dq_prev, dt) -> None:
    dq, info = step.dq, step.info
    assert np.all(np.isfinite(dq))
    excess = np.abs(dq - dq_prev) - planner.ddq_max * dt
    assert excess.max() <= closed_loop.LIMIT_TOLERANCE, f"acceleration limit exceeded by {excess.max():.3g}"
    assert info.fallback in ("distance_slack", "brake") or info.relaxed_joints, info


@pytest.mark.parametrize("backend", QP_BACKENDS)
def test_obstacle_driven_into_the_arm_faster_than_it_can_retreat(backend):
    """A sphere at 2 m/s straight at the forearm, from 0.1 m: no command within the acceleration
    limits keeps d_safe, so each step falls back (slack or brake), finite and within the budget."""
    robot = ROBOTS["mico2"]
    dt = 0.01
    planner = Planner(robot, PlannerConfig(), solver=backend, oscillation="none")
    q, dq_prev = robot.q_home.copy(), np.zeros(robot.nv)
    capsule = int(np.flatnonzero(robot.capsule_link == 3)[0])
    mid, away, r_link = _link_point(robot, q, capsule)
    radius, speed = 0.05, 2.0
    center = mid + away * (r_link + radius + 0.1)
    fallbacks = []
    for i in range(8):
        sphere = Sphere(center - away * speed * dt * i, radius, velocity=-away * speed)
        step = planner.step(q, robot.q_home, [sphere], dt)
        assert_safe_fallback_step(robot, planner, step, dq_prev, dt)
        fallbacks.append(step.info.fallback)
        dq_prev = step.dq
        q = robot.integrate(q, step.dq, dt)
    print(f"\n{backend}: fallbacks {fallbacks}")
    assert fallbacks[0] in ("distance_slack", "brake")


@pytest.mark.parametrize("backend", QP_BACKENDS)
def test_configuration_beyond_a_joint_limit_relaxes_that_joint_within_the_acceleration_budget(backend):
    robot = ROBOTS["panda"]
    dt = 0.01
    planner = Planner(robot, PlannerConfig(), solver=backend, oscillation="none")
    q = robot.q_home.copy()
    q[3] = robot.q_upper[3] + 0.1  # beyond the elbow's upper limit
    step = planner.step(q, robot.q_home, [], dt)
    assert_safe_fallback_step(robot, planner, step, np.zeros(robot.nv), dt)
    assert 3 in step.info.relaxed_joints
    # It moves back towards the limit as fast as the acceleration budget allows.
    assert step.dq[3] == pytest.approx(-planner.ddq_max[3] * dt, abs=1e-9)


@pytest.mark.parametrize("backend", QP_BACKENDS)
def test_previous_command_beyond_the_velocity_limit_decelerates_within_the_budget(backend):
    """No public API seeds the previous command, so it is set on the planner's state: a command
    at 1.5 x dq_max (another controller handing over, say)."""
    robot = ROBOTS["ur5"]
    dt = 0.01
    planner = Planner(robot, PlannerConfig(), solver=backend, oscillation="none")
    planner.step(robot.q_home, robot.q_home, [], dt)
    dq_prev = np.zeros(robot.nv)
    dq_prev[1] = 1.5 * robot.dq_max[1]
    planner._state.dq_prev = dq_prev.copy()
    step = planner.step(robot.q_home, robot.q_home, [], dt)
    assert_safe_fallback_step(robot, planner, step, dq_prev, dt)
    assert 1 in step.info.relaxed_joints
    assert step.dq[1] == pytest.approx(dq_prev[1] - planner.ddq_max[1] * dt, abs=1e-9)


def test_joint_reaching_its_limit_at_speed_stays_inside_it():
    """The shortest reproducer of a fixed overshoot: random_mico2_36 (fast hands, dt 0.05),
    default backend. Joint 2 approaches its lower limit at 0.62 rad/s; without the braking bound
    of JointPositionLimit the acceleration box won from 0.05 rad away and the joint ended
    0.032 rad past the limit."""
    robot = ROBOTS["mico2"]
    scenario = closed_loop.random_suite(robot, [36], dt=SUITE_DT)[0]
    result = closed_loop.run(robot, scenario, DEFAULT, duration=SHORT_DURATION)
    print(f"\n{result.describe()}")
    assert result.position_excess <= closed_loop.LIMIT_TOLERANCE
