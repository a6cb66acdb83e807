"""The Panda reaching past one spherical obstacle through vpf-qp, pink and mink: step time and outcome.

One task for every controller, each built the way its library is meant to be used:

* the Panda (7 DoF) from the start of the first seeded reach of
  :func:`vpf_qp.suites.random_human_arm` (its human arm left out) long enough for the sphere
  to the end-effector pose of its goal configuration, a sphere (radius 5 cm) near the middle of the straight path, 2 d_safe clear of the arm at
  the start and at the goal but in the way of the straight joint-space motion;
* a frame task on the end effector (position and orientation) and a low-weight posture task;
* joint position and velocity limits;
* collision avoidance between every link capsule of vpf-qp's envelope and the sphere, kept at
  d_safe: vpf-qp's distance constraints; pink's ``SelfCollisionBarrier`` on a Coal geometry
  model of the same capsules plus the sphere (a control barrier function); mink's
  ``CollisionAvoidanceLimit`` on a MuJoCo model of the same capsules, generated here from the
  Pinocchio model;
* the same QP solver, DAQP (``daqp_native`` in vpf-qp, ``"daqp"`` through qpsolvers in pink
  and mink), dt = 10 ms, 3000 steps: 30 s, long enough for vpf-qp's slow-fast-slow reach
  (the paper's plateau speed is 0.0525 m/s) and its detour around the sphere to end, so that
  the outcome columns compare arrivals and not only the first seconds.

A step is what a control loop runs each period: vpf-qp's ``planner.step`` (kinematics,
distances, fields, QP); pink's and mink's configuration update (kinematics, Jacobians,
collision distances) and ``solve_ik``. Integration is outside the timing, as in
:mod:`vpf_qp.bench`. The minimum distance is measured with vpf-qp's capsule distances for
every controller. A library that is not installed gets a row saying so.

    python benchmarks/peers.py [--steps 3000] [--out benchmarks/results]

writes ``peers.md``, ``peers.csv`` and ``peers.png`` in ``--out``.
"""

from __future__ import annotations

import argparse
import time
from importlib import util
from pathlib import Path
from typing import Callable

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pinocchio as pin  # noqa: E402

from vpf_qp import bench  # noqa: E402
from vpf_qp.distance import capsule_distances  # noqa: E402
from vpf_qp.geometry import Sphere, pack_obstacles  # noqa: E402
from vpf_qp.planner import Planner  # noqa: E402
from vpf_qp.config import PlannerConfig  # noqa: E402
from vpf_qp.robots import load_robot  # noqa: E402
from vpf_qp.robots.envelope import load_envelope  # noqa: E402
from vpf_qp.suites import random_human_arm  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"
DT = 0.01
SPHERE_RADIUS = 0.05
POSTURE_COST = 1e-3
TASK_GAIN = 0.05  # pink/mink frame-task gain: 5 % of the error per step, a ~0.2 s time constant
COLUMNS = (
    ("controller", "controller"), ("steps", "steps"), ("step_median_us", "step median (µs)"),
    ("step_p99_us", "step p99 (µs)"), ("cpu_median_us", "CPU median (µs)"), ("cpu_p99_us", "CPU p99 (µs)"),
    ("speedup", "vpf-qp (VT) faster by"), ("reached_s", "within 5 mm at (s)"), ("final_error_mm", "final error (mm)"),
    ("min_distance_m", "min distance (m)"), ("note", "note"),
)


class Task:
    """The shared task: robot, start, goal pose, sphere and d_safe."""

    def __init__(self) -> None:
        self.robot = load_robot("panda")
        self.config = PlannerConfig()
        self.specs = load_envelope("panda")
        for seed in range(100):  # the first seeded reach long enough for a sphere in its way
            reach = random_human_arm(self.robot, seed)
            self.sphere = self._place_sphere(reach.q_start, reach.goal)
            if self.sphere is not None:
                break
        self.seed, self.q_start, self.goal = seed, np.array(reach.q_start), self.robot.ee_pose(reach.goal)

    def _place_sphere(self, q_start: np.ndarray, q_goal: np.ndarray) -> Sphere | None:
        """The sphere nearest the middle of the straight end-effector path that is clear of the
        arm by 2 d_safe at the start and at the goal but blocks the straight joint-space motion."""
        p0, p1 = self.robot.ee_position(q_start), self.robot.ee_position(q_goal)
        side = np.cross(p1 - p0, [0.0, 0.0, 1.0])
        side /= np.linalg.norm(side)
        straight = [q_start + s * (q_goal - q_start) for s in np.linspace(0.0, 1.0, 21)]
        for offset in np.arange(0.0, 0.25, 0.01):
            for direction in (side, -side, np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, -1.0])):
                self.sphere = Sphere(0.5 * (p0 + p1) + offset * direction, SPHERE_RADIUS)
                if min(self.distance(q_start), self.distance(q_goal)) > 2 * self.config.d_safe and \
                        min(self.distance(q) for q in straight) < self.config.d_safe:
                    return self.sphere
        return None

    def distance(self, q: np.ndarray) -> float:
        self.robot.update(q)
        A, B, R = self.robot.capsule_segments()
        return float(capsule_distances(A, B, R, pack_obstacles([self.sphere])).distance.min())

    def error(self, q: np.ndarray) -> float:
        return float(np.linalg.norm(self.robot.ee_position(q) - self.goal.translation))


def _vpf(task: Task, oscillation: str) -> Callable[[np.ndarray], np.ndarray]:
    planner = Planner(task.robot, task.config, solver="daqp_native", oscillation=oscillation)
    return lambda q: planner.step(q, task.goal, (task.sphere,), DT).dq


def _capsule_placement(a: np.ndarray, b: np.ndarray) -> pin.SE3:
    """Placement of a z-axis capsule from ``a`` to ``b``."""
    axis = b - a
    rotation = pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, 1.0]), axis / np.linalg.norm(axis)).matrix()
    return pin.SE3(rotation, 0.5 * (a + b))


def _pink(task: Task) -> Callable[[np.ndarray], np.ndarray]:
    import coal
    import pink
    from pink.barriers import SelfCollisionBarrier
    from pink.limits import ConfigurationLimit, VelocityLimit
    from pink.tasks import FrameTask, PostureTask

    model = task.robot.model
    geometry = pin.GeometryModel()
    links = []
    for i, spec in enumerate(task.specs):
        a, b = np.array(spec.a), np.array(spec.b)
        joint = model.getJointId(spec.joint)
        shape = coal.Capsule(spec.radius, max(np.linalg.norm(b - a), 1e-6)) if np.linalg.norm(b - a) > 1e-9 else coal.Sphere(spec.radius)
        placement = _capsule_placement(a, b) if np.linalg.norm(b - a) > 1e-9 else pin.SE3(np.eye(3), a)
        links.append(geometry.addGeometryObject(pin.GeometryObject(f"capsule{i}", joint, placement, shape)))
    obstacle = geometry.addGeometryObject(pin.GeometryObject("sphere", 0, pin.SE3(np.eye(3), task.sphere.center), coal.Sphere(task.sphere.radius)))
    for link in links:
        geometry.addCollisionPair(pin.CollisionPair(link, obstacle))
    data, geometry_data = model.createData(), pin.GeometryData(geometry)
    configuration = pink.Configuration(model, data, task.q_start, collision_model=geometry, collision_data=geometry_data)
    frame = FrameTask(model.frames[task.robot.ee_frame_id].name, position_cost=1.0, orientation_cost=1.0, gain=TASK_GAIN)
    frame.set_target(task.goal)
    posture = PostureTask(cost=POSTURE_COST)
    posture.set_target(task.q_start)
    limits = [ConfigurationLimit(model), VelocityLimit(model)]
    barrier = SelfCollisionBarrier(n_collision_pairs=len(links), d_min=task.config.d_safe)

    def step(q: np.ndarray) -> np.ndarray:
        configuration.update(q)
        return pink.solve_ik(configuration, [frame, posture], DT, solver="daqp", limits=limits, barriers=[barrier])

    return step


def _mjcf(task: Task) -> str:
    """A MuJoCo model of the Panda's kinematic chain with vpf-qp's capsules, the sphere and an end-effector site."""
    robot, model = task.robot, task.robot.model
    by_joint: dict[int, list] = {}
    for i, spec in enumerate(task.specs):
        by_joint.setdefault(model.getJointId(spec.joint), []).append((i, spec))
    ee = model.frames[robot.ee_frame_id]

    def vec(v) -> str:
        return " ".join(f"{x:.9g}" for x in v)

    body = ""
    for j in range(model.njoints - 1, 0, -1):  # innermost body first, wrapped by its parents
        placement = model.jointPlacements[j]
        quat = pin.Quaternion(placement.rotation)
        geoms = "".join(
            f'<geom name="capsule{i}" type="capsule" fromto="{vec(s.a)} {vec(s.b)}" size="{s.radius}"/>'
            if np.linalg.norm(np.subtract(s.b, s.a)) > 1e-9 else f'<geom name="capsule{i}" type="sphere" pos="{vec(s.a)}" size="{s.radius}"/>'
            for i, s in by_joint.get(j, [])
        )
        site = f'<site name="ee" pos="{vec(ee.placement.translation)}" quat="{vec(pin.Quaternion(ee.placement.rotation).coeffs()[[3, 0, 1, 2]])}"/>' if ee.parentJoint == j else ""
        lo, hi = robot.q_lower[j - 1], robot.q_upper[j - 1]
        body = (f'<body name="link{j}" pos="{vec(placement.translation)}" quat="{vec(quat.coeffs()[[3, 0, 1, 2]])}">'
                f'<joint name="{model.names[j]}" type="hinge" axis="0 0 1" limited="true" range="{lo} {hi}"/>'
                f'<inertial pos="0 0 0" mass="1" diaginertia="0.01 0.01 0.01"/>{geoms}{site}{body}</body>')
    sphere = f'<geom name="sphere" type="sphere" pos="{vec(task.sphere.center)}" size="{task.sphere.radius}"/>'
    return f'<mujoco model="panda_capsules"><compiler angle="radian"/><worldbody>{sphere}{body}</worldbody></mujoco>'


def _mink(task: Task) -> Callable[[np.ndarray], np.ndarray]:
    import mink
    import mujoco

    model = mujoco.MjModel.from_xml_string(_mjcf(task))
    configuration = mink.Configuration(model, task.q_start)
    frame = mink.FrameTask("ee", "site", position_cost=1.0, orientation_cost=1.0, gain=TASK_GAIN)
    frame.set_target(mink.SE3.from_matrix(task.goal.homogeneous))
    posture = mink.PostureTask(model, cost=POSTURE_COST)
    posture.set_target(task.q_start)
    names = [task.robot.model.names[j] for j in range(1, task.robot.model.njoints)]
    limits = [
        mink.ConfigurationLimit(model),
        mink.VelocityLimit(model, dict(zip(names, task.robot.dq_max))),
        mink.CollisionAvoidanceLimit(model, [([f"capsule{i}" for i in range(len(task.specs))], ["sphere"])],
                                     minimum_distance_from_collisions=task.config.d_safe,
                                     collision_detection_distance=task.config.d_influence),
    ]

    def step(q: np.ndarray) -> np.ndarray:
        configuration.update(q)
        return mink.solve_ik(configuration, [frame, posture], DT, solver="daqp", limits=limits)

    return step


def run(task: Task, name: str, controller: Callable[[np.ndarray], np.ndarray], steps: int) -> dict:
    """Closed loop: ``steps`` commands of ``controller``, timed; outcome measured with vpf-qp's distances."""
    wall, cpu = np.empty(steps), np.empty(steps)
    q, reached, closest = task.q_start.copy(), float("nan"), np.inf
    for i in range(steps):
        t0, c0 = time.perf_counter_ns(), time.thread_time_ns()
        dq = controller(q)
        cpu[i], wall[i] = time.thread_time_ns() - c0, time.perf_counter_ns() - t0
        q = task.robot.integrate(q, np.asarray(dq, dtype=float), DT)
        closest = min(closest, task.distance(q))
        if np.isnan(reached) and task.error(q) <= 0.005:
            reached = (i + 1) * DT
    return {
        "controller": name, "steps": steps,
        "step_median_us": float(np.median(wall)) / 1e3, "step_p99_us": float(np.percentile(wall, 99)) / 1e3,
        "cpu_median_us": float(np.median(cpu)) / 1e3, "cpu_p99_us": float(np.percentile(cpu, 99)) / 1e3,
        "reached_s": reached, "final_error_mm": task.error(q) * 1e3, "min_distance_m": closest, "note": "",
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args(argv)
    task = Task()
    env = bench.environment()
    controllers = [
        ("vpf-qp, look-ahead (VT)", None, lambda: _vpf(task, "virtual_target")),
        ("vpf-qp, no look-ahead", None, lambda: _vpf(task, "none")),
        ("pink (SelfCollisionBarrier)", "pink", lambda: _pink(task)),
        ("mink (CollisionAvoidanceLimit)", "mink", lambda: _mink(task)),
    ]
    rows = []
    for name, module, build in controllers:
        if module is not None and util.find_spec(module) is None:
            rows.append({"controller": name, "note": f"skipped: {module} is not installed", **{k: float("nan") for k, _ in COLUMNS[1:-1]}})
            continue
        rows.append(run(task, name, build(), args.steps))
    ours = rows[0]["step_median_us"]
    peers = [r["step_median_us"] for r in rows[2:] if np.isfinite(r["step_median_us"])]
    rows = [{**r, "speedup": r["step_median_us"] / ours} for r in rows]
    fastest = min(peers) / ours if peers else float("nan")
    intro = (f"Panda, random_human_arm seed {task.seed} reach (no human arm), sphere r = {SPHERE_RADIUS} m in the way of the straight motion, centre {np.round(task.sphere.center, 3).tolist()} m; d_safe = {task.config.d_safe} m; "
             f"dt = {DT} s, {args.steps} steps; QP solver DAQP everywhere. 'faster by': the row's median over "
             f"vpf-qp's with look-ahead. Goal: at least 3x faster than the fastest peer; measured {fastest:.2f}x.\n\n")
    md, csv_path = bench.write_report(args.out / "peers", "vpf-qp against pink and mink", env,
                                      [("Same task, same run", intro + bench.markdown_table(rows, COLUMNS))], rows)
    fig, ax = plt.subplots(figsize=(8, 4))
    done = [r for r in rows if np.isfinite(r["step_median_us"])]
    ax.barh([r["controller"] for r in done], [r["step_median_us"] for r in done], label="median")
    ax.scatter([r["step_p99_us"] for r in done], [r["controller"] for r in done], marker="|", s=200, color="k", label="p99", zorder=3)
    ax.set_xlabel("control step, wall clock (µs)")
    ax.legend()
    bench.save_chart(fig, args.out / "peers.png")
    print(md.read_text())
    print(f"Wrote {md}, {csv_path}, {args.out / 'peers.png'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
