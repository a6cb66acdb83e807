"""The planner with a skeleton tracker and with speed and separation monitoring."""

import numpy as np
import pytest

import vpf_qp
from vpf_qp.robots import load_robot
from vpf_qp.ssm import SsmConfig
from vpf_qp.tracking import SkeletonTracker, TrackerConfig

DT = 0.01


@pytest.fixture(scope="module")
def robot():
    return load_robot("mico2")


def _arm_joints(offset):
    """A person's right arm held still, ``offset`` (m) from a point beside the robot."""
    base = np.array([0.6, -0.4, 0.4]) + offset
    return {
        "shoulder": base + [0.3, 0.0, 0.2],
        "elbow": base + [0.15, 0.0, 0.0],
        "wrist": base + [0.0, 0.0, 0.0],
        "hand": base + [-0.08, 0.0, 0.0],
    }


def test_a_stale_tracker_brakes_to_a_protective_stop_and_fresh_frames_resume(robot):
    tracker = SkeletonTracker(TrackerConfig())
    planner = vpf_qp.Planner(robot, tracker=tracker)
    q = robot.q_home.copy()
    goal = robot.ee_position(q) + np.array([0.0, -0.3, -0.1])
    modes, commands = [], []
    for k in range(300):
        t = k * DT
        if t < 1.0 or t >= 2.0:  # the stream drops out between 1 s and 2 s
            if k % 3 == 0:  # about 30 Hz
                tracker.update(t, _arm_joints(np.zeros(3)))
        step = planner.step(q, goal, [], DT, now=t)
        modes.append(step.info.mode)
        commands.append(step.dq)
        q = robot.integrate(q, step.dq, DT)
    commands = np.array(commands)
    stopped = [k for k, m in enumerate(modes) if m == "protective_stop"]
    assert stopped, "the planner never noticed the stream had stopped"
    first, last = stopped[0], stopped[-1]
    assert 1.0 + tracker.config.timeout <= first * DT <= 1.0 + tracker.config.timeout + 0.05
    assert np.allclose(commands[last], 0.0), "not at rest by the end of the dropout"
    assert modes[-1] != "protective_stop", "never resumed after fresh frames came back"
    steps = np.abs(np.diff(np.vstack([np.zeros(robot.nv), commands]), axis=0))
    assert np.all(steps <= planner.ddq_max * DT + 1e-9)


def _drop_while_approaching(robot, speed, solver=None, steps=120):
    """Frames at 30 Hz until 0.5 s of an arm moving at ``speed`` (m/s) towards the end
    effector, none after: per step the mode, the command, the brake from the last command, and
    the distance to the (last) tracked arm."""
    tracker = SkeletonTracker()
    planner = vpf_qp.Planner(robot, tracker=tracker, solver=solver)
    q = robot.q_home.copy()
    p_ee = robot.ee_position(q)
    goal = p_ee + np.array([0.0, -0.3, -0.1])
    wrist = _arm_joints(np.zeros(3))["wrist"]
    towards = (p_ee - wrist) / np.linalg.norm(p_ee - wrist)
    log, dq_prev = [], np.zeros(robot.nv)
    for k in range(steps):
        t = k * DT
        if t < 0.5 and k % 3 == 0:
            tracker.update(t, _arm_joints(speed * t * towards))
        step = planner.step(q, goal, [], DT, now=t)
        log.append((step.info, step.dq, vpf_qp.qp.brake(dq_prev, planner.ddq_max, DT)))
        dq_prev = step.dq
        q = robot.integrate(q, step.dq, DT)
    return planner, log


def test_a_stale_tracker_keeps_evading_a_hand_last_seen_approaching(robot):
    """Braking in place would park the arm in front of the hand: while the stream is lost the
    task stays halted and the arm keeps moving away from the last tracked arm, within every
    limit. A person last seen standing still gets the plain stop."""
    planner, log = _drop_while_approaching(robot, 0.4)
    stale = [(info, dq, brake) for info, dq, brake in log if "tracker_stale" in info.faults]
    assert stale and all(info.mode == "protective_stop" for info, _, _ in stale)
    assert not any(np.allclose(dq, brake) for _, dq, brake in stale), "braked in front of the hand"
    assert stale[-1][0].min_distance > stale[0][0].min_distance + 0.02, "did not move away"
    commands = np.array([dq for _, dq, _ in log])
    assert np.all(np.abs(np.diff(commands, axis=0)) <= planner.ddq_max * DT + 1e-9)
    assert np.all(np.abs(commands) <= robot.dq_max + 1e-9)

    _, still = _drop_while_approaching(robot, 0.0)
    stopped = [(dq, brake) for info, dq, brake in still if "tracker_stale" in info.faults]
    assert stopped and all(np.allclose(dq, brake) for dq, brake in stopped)
    assert np.allclose(stopped[-1][0], 0.0)


def test_the_paper_resolver_brakes_when_the_tracker_is_stale(robot):
    """The pseudo-inverse keeps no limit, so its answer never replaces the brake: every joint
    slows down to rest."""
    _, log = _drop_while_approaching(robot, 0.4, solver="pinv", steps=250)
    stale = np.array([dq for info, dq, _ in log if "tracker_stale" in info.faults])
    assert len(stale) > 1 and np.all(np.abs(stale[1:]) <= np.abs(stale[:-1]) + 1e-12)
    assert np.allclose(stale[-1], 0.0)


def test_a_planner_with_a_tracker_needs_the_time(robot):
    planner = vpf_qp.Planner(robot, tracker=SkeletonTracker())
    with pytest.raises(vpf_qp.InputError, match="now"):
        planner.step(robot.q_home, robot.q_home, [], DT)


def test_separation_monitoring_slows_the_task_and_stops_it_when_a_person_is_too_close(robot):
    q = robot.q_home.copy()
    goal = robot.ee_position(q) + np.array([0.0, -0.3, -0.1])
    ssm = SsmConfig()

    def run(offset, steps=60):
        planner = vpf_qp.Planner(robot, ssm=ssm)
        person = vpf_qp.HumanArm(**_arm_joints(offset))
        q_run, infos = q.copy(), []
        for _ in range(steps):
            step = planner.step(q_run, goal, [person], DT)
            infos.append(step.info)
            q_run = robot.integrate(q_run, step.dq, DT)
        return infos, q_run

    far, _ = run(np.array([2.0, 0.0, 0.0]))
    assert all(i.ssm_scale == 1.0 for i in far)
    assert all(i.separation >= i.protective_distance for i in far)

    near, q_near = run(np.array([-0.3, 0.0, 0.0]))
    assert near[-1].separation < near[-1].protective_distance
    assert near[-1].mode == "ssm_stop" and near[-1].ssm_scale == 0.0
    assert np.linalg.norm(robot.ee_position(q_near) - robot.ee_position(q)) < 0.01  # the task is halted

    no_person = vpf_qp.Planner(robot, ssm=ssm).step(q, goal, [vpf_qp.Sphere(goal + 0.5, 0.05)], DT)
    assert no_person.info.separation is None and no_person.info.ssm_scale == 1.0


def test_yield_uncertainty_keeps_the_arm_back_from_a_tracked_person_standing_near_it(robot):
    """A person standing still 0.30 m from the arm, outside d_influence, tracked without noise:
    with ``yield_uncertainty`` the arm backs off at the expected positive part of a closing
    speed that errs by that much, also when the filtered velocity is exactly 0 (one model);
    without it, it holds its pose. A static sphere passed before the tracked arm, and the same
    arm passed as an obstacle with given velocities, get no margin."""
    from vpf_qp.config import PlannerConfig

    person = _arm_joints(np.zeros(3))
    sphere = vpf_qp.Sphere([0.0, 0.5, 0.3], 0.05)  # static, 0.2-0.8 m from the arm

    def run(uncertainty: float, tracker: SkeletonTracker | None, obstacles, steps: int = 100) -> list[float]:
        planner = vpf_qp.Planner(robot, PlannerConfig(yield_uncertainty=uncertainty), tracker=tracker)
        q, distances = robot.q_home.copy(), []
        for k in range(steps):
            t = k * DT
            if tracker is not None and k % 3 == 0:
                tracker.update(t, person)
            step = planner.step(q, robot.q_home, obstacles, DT, now=t if tracker is not None else None)
            assert np.all(np.isfinite(step.dq))
            distances.append(step.info.min_distance)
            q = robot.integrate(q, step.dq, DT)
        return distances

    held = run(0.0, SkeletonTracker(), [sphere])
    assert PlannerConfig().d_influence < held[0] < 0.35
    assert held[-1] == pytest.approx(held[0], abs=1e-6)
    for tracker in (SkeletonTracker(), SkeletonTracker(TrackerConfig(manoeuvre_noise=None))):
        assert run(0.3, tracker, [sphere])[-1] > held[0] + 0.02
    # Given velocities: a slow sideways drift, so that the arm's pairs are gathered out to
    # predictive_reach; the margin leaves them as they were.
    drifting = vpf_qp.HumanArm(**person, velocities=np.tile([0.0, 0.0, 0.01], (4, 1)))
    assert run(0.3, None, [sphere, drifting]) == run(0.0, None, [sphere, drifting])
