"""Planner.step in a 100 Hz control loop, beside a human arm reaching across the path.

Replace the two marked lines by your tracker and your robot driver. By default the loop
runs on simulated time as fast as it can and counts the cycles that took longer than
10 ms; --realtime holds 100 Hz on the wall clock (a time.perf_counter scheduler). --ssm turns
on speed and separation monitoring (ISO/TS 15066) and counts the commands that closed on the
person inside the protective separation distance (``info.ssm_closing_links``): the evasions
the planner makes there, which a safety monitor should log.
"""

import argparse
import collections
import time

import numpy as np

import vpf_qp
from vpf_qp.robots import load_robot
from vpf_qp.ssm import SsmConfig

parser = argparse.ArgumentParser(description="Planner.step in a 100 Hz control loop")
parser.add_argument("--seconds", type=float, default=30.0, help="robot time to run (s)")
parser.add_argument("--realtime", action="store_true", help="hold 100 Hz on the wall clock")
parser.add_argument("--ssm", action="store_true", help="speed and separation monitoring (ISO/TS 15066)")
args = parser.parse_args()

robot = load_robot("mico2")
# Default QP backend, improved fields; with --ssm, the default ISO/TS 15066 parameters.
planner = vpf_qp.Planner(robot, ssm=SsmConfig() if args.ssm else None)
dt = 0.01  # control period (s): 100 Hz
q = robot.q_home.copy()
goal = robot.ee_position(q) + np.array([0.05, -0.30, -0.10])  # 0.32 m away (world, m)
reach = np.array([-0.09, 0.0, 0.0])  # m/s: the hand reaches in for 3 s, withdraws for 3 s
offsets = {"shoulder": [0.55, 0.05, 0.25], "elbow": [0.33, 0.0, 0.0],
           "wrist": [0.08, 0.0, 0.0], "hand": [0.0, 0.0, 0.0]}  # m, from the hand

modes, overruns, min_distance = collections.Counter(), 0, np.inf
ssm_closing, ssm_excess = 0, 0.0  # commands closing on the person inside S_p; the largest excess (m/s)
tick = time.perf_counter()  # start of the current cycle
for k in range(round(args.seconds / dt)):
    t = k * dt
    hand = np.array([0.64, -0.35, 0.37]) + reach * min(t, max(6.0 - t, 0.0))  # <- tracker
    v = reach * (1.0 if t < 3.0 else -1.0 if t < 6.0 else 0.0)
    arm = vpf_qp.HumanArm(**{j: hand + o for j, o in offsets.items()},
                          velocities={j: v for j in offsets})
    step = planner.step(q, goal, [arm], dt)
    if step.info.mode == "brake":  # no checked solution: dq slows the joints within ddq_max
        print(f"t = {t:.2f} s: brake ({step.info.solver_status})")
    q = robot.integrate(q, step.dq, dt)  # <- your robot driver: send step.dq (rad/s)
    modes[step.info.mode] += 1
    min_distance = min(min_distance, step.info.min_distance)
    ssm_closing += bool(step.info.ssm_closing_links)
    ssm_excess = max(ssm_excess, step.info.ssm_closing_speed)
    busy = time.perf_counter() - tick
    overruns += busy > dt  # this cycle took longer than its period
    # Real time: next deadline on the fixed grid, or re-anchor after an overrun.
    tick = tick + dt if args.realtime and busy <= dt else time.perf_counter()
    if args.realtime:
        time.sleep(max(0.0, tick - time.perf_counter()))
    if step.info.mode == "arrived":
        break

info = step.info
print(f"{k + 1} steps ({(k + 1) * dt:.2f} s), last mode {info.mode}, modes {dict(modes)}")
print(f"min distance {min_distance:.3f} m, goal distance {info.goal_distance:.4f} m, "
      f"overruns {overruns}")
if args.ssm:
    print(f"SSM: {modes['ssm_stop']} steps halted, {ssm_closing} commands closing inside S_p "
          f"(largest excess {ssm_excess:.3f} m/s), separation {info.separation:.3f} m")
