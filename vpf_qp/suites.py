"""Seeded random scenario suites: the same seed gives the same scenario on any machine.

Used by the closed-loop tests (a few hundred runs), and by the benchmarks and Table 1 (many
more). Each scenario is built through :func:`vpf_qp.scenarios.from_mapping`, so it is exactly
what a user could have written as a scenario file.
"""

from __future__ import annotations

import numpy as np

from .distance import capsule_distances
from .config import PlannerConfig
from .errors import ConfigError
from .geometry import pack_obstacles
from .scenarios import PathFrame, Scenario, from_mapping

#: Joint-space spread of random starts around the robot's home pose, and of goals around the start (rad).
START_SPREAD = 0.3
GOAL_SPREAD = 0.7
#: Straight end-effector paths shorter or longer than this are redrawn (m).
PATH_LENGTH = (0.15, 0.6)
#: Lowest end-effector height accepted for a start or goal (m): above the table.
MIN_HEIGHT = 0.1
#: Links this close to the base barely move in Cartesian space: a person must not walk into them.
BASE_LINKS = 2


def _joint_pair(robot, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A start and a goal inside the limits (0.1 rad margin), with a path of useful length."""
    margin = 0.1
    lower = np.where(robot.continuous, -np.inf, robot.q_lower + margin)
    upper = np.where(robot.continuous, np.inf, robot.q_upper - margin)
    for _ in range(200):
        start = np.clip(robot.q_home + rng.uniform(-START_SPREAD, START_SPREAD, robot.nv), lower, upper)
        goal = np.clip(start + rng.uniform(-GOAL_SPREAD, GOAL_SPREAD, robot.nv), lower, upper)
        p0, p1 = robot.ee_position(start), robot.ee_position(goal)
        length = float(np.linalg.norm(p1 - p0))
        if PATH_LENGTH[0] <= length <= PATH_LENGTH[1] and min(p0[2], p1[2]) >= MIN_HEIGHT:
            return start, goal
    raise ConfigError(f"random scenario: found no start/goal pair for {robot.name} in 200 draws")


def _clear_of_robot(robot, scenario: Scenario, clearance: float) -> bool:
    """Whether the person starts ``clearance`` away from the whole arm and never comes that close
    to its base links, which cannot retreat (such a scenario tests no controller)."""
    robot.update(scenario.q_start)
    A, B, R = robot.capsule_segments()
    base = robot.capsule_link < BASE_LINKS
    end = max(spec.tracks[0].times[-1] for spec in scenario.obstacles)
    for t in np.linspace(0.0, end, 12):
        d = capsule_distances(A, B, R, pack_obstacles(scenario.obstacles_at(t))).distance
        if (t == 0.0 and d.min() < clearance) or d[base].min(initial=np.inf) < clearance:
            return False
    return True


def random_human_arm(
    robot,
    seed: int,
    *,
    hand_speed: tuple[float, float] = (0.05, 0.15),
    dt: float = 0.02,
    solver: str | None = None,
) -> Scenario:
    """A random reach: start and goal near the robot's home, a human arm reaching towards the path.

    The hand starts 0.35-0.5 m to one side of a random point of the straight end-effector path
    and moves in a straight line, at a speed drawn from ``hand_speed`` (m/s), to a point 0.0-0.2
    m beside the path (it may cross it), then holds still. Wrist, elbow and shoulder follow
    rigidly, the arm pointing away from the path as for a person beside the table. Draws in
    which the person starts within ``d_influence`` of the arm, or comes that close to its base
    links, are redrawn. The duration leaves time for the path at half the plateau speed, plus 6 s.
    """
    rng = np.random.default_rng(seed)
    config = PlannerConfig()
    for _ in range(100):
        scenario = _draw_human_arm(robot, rng, seed, hand_speed, dt, solver, config)
        if _clear_of_robot(robot, scenario, config.d_influence):
            return scenario
    raise ConfigError(f"random scenario: no human-arm placement clear of {robot.name} in 100 draws (seed {seed})")


def _reach_scenario(robot, start, goal, *, duration, dt, obstacles, planner, description, source, name) -> Scenario:
    """A reach from joint angles ``start`` to ``goal`` (rad) among ``obstacles`` (scenario-file
    mappings), built through :func:`vpf_qp.scenarios.from_mapping`: the shape every random
    suite shares."""
    mapping = {
        "description": description,
        "robot": robot.name,
        "units": "rad",
        "start": start.tolist(),
        "goal": {"q": goal.tolist()},
        "duration": duration,
        "dt": dt,
        "planner": planner,
        "obstacles": obstacles,
    }
    return from_mapping(mapping, source=source, name=name, robot=robot)


def arm_clearance(robot, q, scenario: Scenario) -> float:
    """Smallest surface distance (m) of the whole arm at ``q`` (rad) to the scenario's obstacles at t = 0."""
    robot.update(np.asarray(q, dtype=float))
    A, B, R = robot.capsule_segments()
    return float(capsule_distances(A, B, R, pack_obstacles(scenario.obstacles_at(0.0))).distance.min())


#: Random static spheres blocking the path: radius (m), centre position along the straight
#: end-effector path (fraction of its length), largest lateral / vertical offset from it (m).
SPHERE_RADIUS = (0.04, 0.08)
SPHERE_ALONG = (0.3, 0.7)
SPHERE_OFFSET = 0.03
#: Separate random stream for the sphere suite, so that sphere seed k and arm seed k differ.
SPHERE_STREAM = 0x7AB1E1
SPHERE_MAX_DRAWS = 5000


def random_sphere_block(robot, seed: int, *, dt: float = 0.1, duration: float = 25.0) -> Scenario:
    """A random reach with a static sphere blocking the straight end-effector path.

    Start and goal from :func:`_joint_pair`; a sphere of radius ``SPHERE_RADIUS`` (0.04-0.08 m),
    centred at ``SPHERE_ALONG`` (30-70 %) of the straight path and up to ``SPHERE_OFFSET``
    (3 cm) beside / above / below it, in the path's frame. Draws in which the arm at the start
    or at the goal is closer than ``d_safe`` to the sphere are redrawn (such a run would breach
    the safety distance before or after any control). With paths of 0.15-0.6 m a sphere there
    is always within ``d_f`` of the arm at the start or the goal, so a stricter rule (start and
    goal outside the field) accepts no draw at all: the arm typically starts or ends inside
    the repulsive field. ``dt`` (s) and ``duration`` (s) are the scenario's.
    """
    rng = np.random.default_rng([SPHERE_STREAM, seed])
    config = PlannerConfig()
    for _ in range(SPHERE_MAX_DRAWS):
        start, goal = _joint_pair(robot, rng)
        path = PathFrame.between(robot.ee_position(start), robot.ee_position(goal))
        radius = float(rng.uniform(*SPHERE_RADIUS))
        centre = [
            float(rng.uniform(*SPHERE_ALONG) * path.length),
            float(rng.uniform(-SPHERE_OFFSET, SPHERE_OFFSET)),
            float(rng.uniform(-SPHERE_OFFSET, SPHERE_OFFSET)),
        ]
        scenario = _reach_scenario(
            robot, start, goal, duration=duration, dt=dt, planner={},
            obstacles=[{"type": "sphere", "frame": "path", "radius": radius, "center": centre}],
            description=f"random static sphere on the straight path, seed {seed}",
            source=f"<table1 random_sphere seed={seed}>", name=f"sphere_{robot.name}_{seed}",
        )
        if min(arm_clearance(robot, start, scenario), arm_clearance(robot, goal, scenario)) >= config.d_safe:
            return scenario
    raise ConfigError(f"random sphere: no placement for {robot.name} in {SPHERE_MAX_DRAWS} draws (seed {seed})")


def _draw_human_arm(robot, rng, seed, hand_speed, dt, solver, config) -> Scenario:
    start, goal = _joint_pair(robot, rng)
    path = PathFrame.between(robot.ee_position(start), robot.ee_position(goal))
    # The slow-fast-slow profile averages about half the plateau speed over a short path.
    duration = round(2.0 * path.length / config.v_top + 6.0, 1)
    side = rng.choice((-1.0, 1.0))
    along = rng.uniform(0.3, 0.8) * path.length
    hand_from = np.array([along, side * rng.uniform(0.35, 0.5), rng.uniform(-0.1, 0.1)])
    hand_to = np.array([along + rng.uniform(-0.05, 0.05), side * rng.uniform(0.0, 0.2), rng.uniform(-0.08, 0.08)])
    speed = rng.uniform(*hand_speed)
    t0 = rng.uniform(0.0, 0.3 * duration)
    t1 = t0 + float(np.linalg.norm(hand_to - hand_from)) / speed
    obstacle = {
        "type": "human_arm",
        "motion": "rigid",
        "frame": "path",
        "times": [t0, t1],
        "hand": [hand_from.tolist(), hand_to.tolist()],
        "wrist": [0.0, side * 0.08, 0.0],
        "elbow": [0.0, side * 0.33, 0.0],
        "shoulder": [-0.05, side * 0.55, 0.25],
    }
    return _reach_scenario(
        robot, start, goal, duration=duration, dt=dt, obstacles=[obstacle],
        planner={"solver": solver} if solver is not None else {},
        description=f"random human-arm reach, seed {seed}",
        source=f"<random_human_arm seed={seed}>", name=f"random_{robot.name}_{seed}",
    )
