"""The escape look-ahead (vpf_qp.escape) and the planner's use of it."""

import sys
import types
from pathlib import Path

import numpy as np
import pytest

import vpf_qp
from vpf_qp.config import ESCAPE_HORIZON, PlannerConfig
from vpf_qp.distance import capsule_distances
from vpf_qp.errors import ConfigError
from vpf_qp.escape import ChainMotion, EscapeSearch, Sequences, require_serial_chain, rollouts, score
from vpf_qp.geometry import Sphere, pack_obstacles
from vpf_qp.robots import load_robot

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import safety  # noqa: E402

ROBOTS = ("mico2", "jaco2", "panda", "ur5")
D_SAFE = 0.05


@pytest.fixture(scope="module", params=ROBOTS)
def robot(request):
    return load_robot(request.param)


def test_the_chain_motion_is_the_forward_kinematics(robot):
    """Products of exponentials of the twists at q give the capsules Pinocchio gives at q + delta."""
    rng = np.random.default_rng(1)
    for _ in range(10):
        q, delta = robot.random_configuration(rng, inset=0.1), rng.uniform(-0.6, 0.6, robot.nv)
        robot.update(q)
        A, B = ChainMotion.of(robot).ends_at(delta)
        robot.update(q + delta)
        A_true, B_true, _ = robot.capsule_segments()
        np.testing.assert_allclose(A, A_true, atol=1e-9)
        np.testing.assert_allclose(B, B_true, atol=1e-9)


def _commands(start, target, switch, ddq, period, ticks):
    """The family's commands, tick by tick (the specification of Sequences, in Python)."""
    u, out = start.copy(), []
    for tick in range(1, ticks + 1):
        goal = np.where((tick - 1) * period < switch, target, 0.0)
        u = np.clip(goal, u - ddq * period, u + ddq * period)
        out.append(u.copy())
    return out


def _reference(robot, q, start, target, switch, ddq, period, ticks, obstacles):
    """(lasted, margin) of one sequence by forward kinematics and the planner's own distances."""
    offset, lasted, margin = np.zeros(robot.nv), 0, np.inf
    for tick, u in enumerate(_commands(start, target, switch, ddq, period, ticks), start=1):
        offset = offset + u * period
        if np.any(q + offset < robot.q_lower) or np.any(q + offset > robot.q_upper):
            return lasted, -np.inf
        robot.update(q + offset)
        gap = capsule_distances(*robot.capsule_segments(), obstacles.advanced(tick * period)).distance.min() - D_SAFE
        margin = min(margin, gap)
        if gap < 0.0:
            return lasted, margin
        lasted += 1
    return lasted, margin


def test_rollouts_are_the_closed_loop_they_model(robot):
    """For random sequences against a sphere moving at the arm, the compiled roll-outs give the
    ticks kept and the margin that forward kinematics and capsule_distances give."""
    rng = np.random.default_rng(2)
    ddq, period, ticks = np.full(robot.nv, 2.0), 0.04, 20
    for _ in range(4):
        q = robot.random_configuration(rng, inset=0.1)
        robot.update(q)
        chain = ChainMotion.of(robot)
        A, B, _ = robot.capsule_segments()
        near = (A[-1] + B[-1]) / 2.0
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        ball = Sphere(near + 0.45 * direction, 0.05, velocity=-0.8 * direction)
        obstacles = pack_obstacles([ball])
        n = 12
        start = rng.uniform(-0.5, 0.5, (n, robot.nv))
        target = rng.uniform(-1.0, 1.0, (n, robot.nv)) * robot.dq_max
        switch = rng.uniform(0.0, ticks * period, (n, robot.nv))
        lasted, margin, _ = rollouts(chain, q, robot.q_lower, robot.q_upper, Sequences(start, target, switch), ddq, period,
                                     ticks, obstacles, D_SAFE)
        for i in range(n):
            want_lasted, want_margin = _reference(robot, q, start[i], target[i], switch[i], ddq, period, ticks, obstacles)
            assert lasted[i] == want_lasted
            assert margin[i] == pytest.approx(want_margin, abs=1e-9)


def test_the_sequences_commands_keep_the_acceleration_limit_and_brake_after_the_switch():
    """The rule the roll-outs play, as commands: each within ddq dt of the one before (the
    first of the start), moving to the target until the switch and to rest after it."""
    rng = np.random.default_rng(4)
    nv, dt, steps = 6, 0.02, 150
    start, target = rng.uniform(-0.5, 0.5, (8, nv)), rng.uniform(-1.0, 1.0, (8, nv))
    switch, ddq = rng.uniform(0.0, 1.0, (8, nv)), np.full(nv, 2.0)
    commands = Sequences(start, target, switch).commands(steps, ddq, dt)
    changes = np.diff(np.concatenate((start[:, None], commands), axis=1), axis=1)
    assert np.all(np.abs(changes) <= ddq * dt + 1e-12)
    ticks = np.arange(steps)[None, :, None] * dt
    before = ticks < switch[:, None, :]
    toward = np.where(before, target[:, None, :], 0.0)
    previous = np.concatenate((start[:, None], commands[:, :-1]), axis=1)
    assert np.all(np.abs(commands - toward) <= np.abs(previous - toward) + 1e-12)  # never away from its goal
    np.testing.assert_array_equal(commands[:, -1], 0.0)  # at rest long after every switch


def test_a_position_limit_ends_a_sequence():
    robot = load_robot("panda")
    q = robot.q_home.copy()
    q[3] = robot.q_upper[3] - 0.01
    robot.update(q)
    chain = ChainMotion.of(robot)
    target = np.zeros((1, robot.nv))
    target[0, 3] = robot.dq_max[3]
    far = pack_obstacles([Sphere(np.array([5.0, 5.0, 5.0]), 0.1)])
    lasted, margin, _ = rollouts(chain, q, robot.q_lower, robot.q_upper, Sequences(np.zeros((1, robot.nv)), target,
                              np.full((1, robot.nv), 1.0)), np.full(robot.nv, 2.0), 0.04, 20, far, D_SAFE)
    assert lasted[0] < 20 and margin[0] == -np.inf


def test_escapes_rank_first_by_least_travel_and_the_rest_by_ticks_then_margin():
    def rank(lasted, margin, travel=0.0):
        return score(np.array([lasted]), np.array([margin]), np.array([travel]), ticks=5)[0]
    assert rank(5, 0.0, travel=1e9) > rank(4, 1e9)  # any escape beats any non-escape
    assert rank(5, 0.0, travel=0.1) > rank(5, 0.5, travel=0.2)  # the least travel, whatever the margin
    assert rank(3, -1e9) > rank(2, 1e9)  # a tick outweighs any margin
    assert rank(2, 0.2) > rank(2, 0.1)


def test_with_a_clearance_escapes_rank_by_margin_up_to_it_then_by_least_travel():
    def rank(lasted, margin, travel=0.0, clearance=0.05):
        return score(np.array([lasted]), np.array([margin]), np.array([travel]), ticks=5, clearance=clearance)[0]
    assert rank(5, 0.0, travel=0.0) > rank(4, 1e9)  # any escape still beats any non-escape
    assert rank(5, 0.05, travel=1e9) > rank(5, 0.049, travel=0.0)  # reaching the clearance first
    assert rank(5, 0.03, travel=1.0) > rank(5, 0.01, travel=0.0)  # below it, the wider escape
    assert rank(5, 0.2, travel=0.1) > rank(5, 0.5, travel=0.2)  # above it, the least travel
    # A clearance of 0 is the ranking without one.
    rng = np.random.default_rng(0)
    lasted, margin, travel = rng.integers(0, 6, 50), rng.uniform(-0.1, 0.1, 50), rng.uniform(0.0, 2.0, 50)
    margin[lasted == 5] = np.abs(margin[lasted == 5])
    np.testing.assert_array_equal(score(lasted, margin, travel, 5, 0.0), score(lasted, margin, travel, 5))


def _search(robot, **overrides):
    options = dict(horizon=0.8, period=0.04, samples=64, rounds=3, dq_max=robot.dq_max, ddq_max=np.full(robot.nv, 2.0),
                   d_safe=D_SAFE)
    return EscapeSearch(robot, **{**options, **overrides})


def _hand_at_the_end_effector(robot, q, speed=0.6, gap=0.3):
    """A ball coming straight at the arm's last capsule, ``gap`` (m) from it."""
    robot.update(q)
    A, B, R = robot.capsule_segments()
    tip = B[-1]
    out = tip - robot.model.jointPlacements[1].translation
    out /= np.linalg.norm(out)
    return pack_obstacles([Sphere(tip + (gap + R[-1] + 0.05) * out, 0.05, velocity=-speed * out)])


def _reaching_states(robot, count, seed=3):
    """``count`` random states of ``robot`` (q, its ChainMotion, a hand coming at its last capsule)."""
    rng = np.random.default_rng(seed)
    for _ in range(count):
        q = robot.random_configuration(rng, inset=0.1)
        hand = _hand_at_the_end_effector(robot, q)
        robot.update(q)
        yield q, ChainMotion.of(robot), hand


def test_the_search_finds_an_escape_where_braking_does_not(robot):
    search = _search(robot)
    dq_prev = np.zeros(robot.nv)
    found = 0
    for q, chain, obstacles in _reaching_states(robot, 3):
        braking = search.check(chain, q, dq_prev, obstacles)
        if braking >= search.ticks:
            continue
        plan = search.plan(chain, q, dq_prev, 0.02, obstacles, braking)
        assert plan is not None
        # The command is the plan's first step: within one acceleration step of dq_prev and the speed limits.
        assert np.all(np.abs(plan.command - dq_prev) <= 2.0 * 0.02 + 1e-12)
        assert np.all(np.abs(plan.command) <= robot.dq_max + 1e-12)
        found += plan.escapes
    assert found >= 1


def test_the_search_is_reproducible_and_yields_to_a_better_incumbent():
    robot = load_robot("mico2")
    search = _search(robot)
    q = robot.q_home.copy()
    obstacles = _hand_at_the_end_effector(robot, q)
    robot.update(q)
    chain = ChainMotion.of(robot)
    first = search.plan(chain, q, np.zeros(robot.nv), 0.02, obstacles)
    search.reset()
    again = search.plan(chain, q, np.zeros(robot.nv), 0.02, obstacles)
    np.testing.assert_array_equal(first.command, again.command)
    assert search.plan(chain, q, np.zeros(robot.nv), 0.02, obstacles, incumbent=search.ticks + 1.0) is None


def test_a_search_with_a_clearance_finds_escapes_at_least_as_wide():
    """The same first round, ranked by margin up to the clearance: never a narrower escape than
    the least-travel one, and wider ones where they exist (the random states of the search test)."""
    robot = load_robot("mico2")
    widened = 0
    for q, chain, hand in _reaching_states(robot, 6):
        least = _search(robot).plan(chain, q, np.zeros(robot.nv), 0.02, hand)
        wide = _search(robot, clearance=0.05).plan(chain, q, np.zeros(robot.nv), 0.02, hand)
        if least is None or not least.escapes:
            continue
        assert wide.escapes and wide.margin >= least.margin
        assert np.all(np.abs(wide.command) <= robot.dq_max + 1e-12)
        widened += wide.margin >= min(0.05, least.margin + 0.01)
    assert widened >= 2


def test_a_committed_search_keeps_to_its_last_escape_for_its_commitment():
    """Once an escape is found, a step whose search finds none plays that escape on (within the
    limits), for ``commit`` s after it was found; a clear check or a release ends it."""
    robot = load_robot("mico2")
    q = robot.q_home.copy()
    hand = _hand_at_the_end_effector(robot, q)
    robot.update(q)
    chain = ChainMotion.of(robot)
    engulfed = pack_obstacles([Sphere(robot.ee_position(q), 0.3, velocity=np.array([0.0, 0.0, 0.1]))])  # no escape
    commit, dt = 0.3, 0.02
    for keep in (0.0, commit):
        search = _search(robot, commit=keep)
        first = search.plan(chain, q, np.zeros(robot.nv), dt, hand)
        assert first.escapes and not first.committed
        dq, kept = first.command, 0
        while True:
            plan = search.plan(chain, q, dq, dt, engulfed)
            if plan is None or not plan.committed:
                break
            assert not plan.escapes and plan.margin < 0  # it no longer clears the new prediction
            assert np.all(np.abs(plan.command - dq) <= 2.0 * dt + 1e-12)
            assert np.all(np.abs(plan.command) <= robot.dq_max + 1e-12)
            dq, kept = plan.command, kept + 1
        assert kept == (0 if keep == 0.0 else round(commit / dt) - 1)
    search = _search(robot, commit=commit)
    search.plan(chain, q, np.zeros(robot.nv), dt, hand)
    far = pack_obstacles([Sphere(np.array([5.0, 5.0, 5.0]), 0.1)])
    assert search.check(chain, q, np.zeros(robot.nv), far) > search.ticks
    assert not search.plan(chain, q, np.zeros(robot.nv), dt, engulfed).committed
    search.plan(chain, q, np.zeros(robot.nv), dt, hand)
    search.release()
    assert not search.plan(chain, q, np.zeros(robot.nv), dt, engulfed).committed


def test_a_branching_arm_is_refused():
    fake = types.SimpleNamespace(
        name="tree", nv=2, capsule_link=np.array([0, 1]),
        point_jacobian_tables=lambda: (None, None, np.array([[1.0, 0.0], [0.0, 1.0]])),  # link 1 not moved by joint 0
    )
    for build in (ChainMotion.of, require_serial_chain):
        with pytest.raises(ConfigError, match="serial chain"):
            build(fake)


@pytest.mark.parametrize("value", [-0.1, float("nan")])
def test_the_escape_parameters_are_validated(value):
    with pytest.raises(ConfigError, match="escape_horizon"):
        PlannerConfig(escape_horizon=value)
    with pytest.raises(ConfigError, match="escape_commit"):
        PlannerConfig(escape_commit=value)
    with pytest.raises(ConfigError, match="escape_clearance"):
        PlannerConfig(escape_clearance=value)
    with pytest.raises(ConfigError, match="escape_samples"):
        PlannerConfig(escape_samples=0)


def _run(robot_name, seed, **config):
    robot = load_robot(robot_name)
    planner = safety.make_planner(robot, "qp_ssm")
    if config:
        planner = vpf_qp.Planner(robot, planner.config.replace(**config), solver=planner.solver, field=planner.field,
                                 tracker=planner.tracker, ssm=planner.ssm)
    record = safety.Record()
    run = safety.run_case(robot, planner, safety.draw_case(robot, seed), "qp_ssm", judge="none", record=record)
    return run, record, planner


def test_the_escape_saves_a_reach_that_the_one_step_qp_loses():
    """mico2 258 of the safety suite (a fast reach, docs/safety_results.md): without the
    look-ahead the arm is caught 5 mm from the hand; with it the run keeps d_safe."""
    without, _, _ = _run("mico2", 258)  # the default: off
    run, record, planner = _run("mico2", 258, escape_horizon=ESCAPE_HORIZON)
    assert without.breach and not run.breach
    assert "escape" in record.mode
    # Every command of the run, the escapes' included, keeps the acceleration and velocity limits.
    commands = np.array([dq for _, dq in record.state])
    ddq = planner.ddq_max * safety.DT * (1 + 1e-6) + 1e-9
    assert np.all(np.abs(np.diff(commands, axis=0)) <= ddq)
    assert np.all(np.abs(commands) <= planner.robot.dq_max * (1 + 1e-6) + 1e-9)


def test_an_escape_kept_to_saves_a_reach_that_a_fresh_search_loses():
    """mico2 8764 of the safety suite (a fast reach, docs/safety_results.md): the look-ahead
    finds escapes and loses them as the tracked hand speeds up, and the arm is caught 8 mm from
    it; kept to for the horizon (``escape_commit``), the run keeps 4 cm."""
    lost, _, _ = _run("mico2", 8764, escape_horizon=ESCAPE_HORIZON)
    kept, record, _ = _run("mico2", 8764, escape_horizon=ESCAPE_HORIZON, escape_commit=ESCAPE_HORIZON)
    assert lost.breach and not kept.breach
    assert "escape" in record.mode


def test_a_wider_escape_saves_a_reach_that_the_least_travel_loses():
    """panda 3196 of the safety suite (a fast reach, docs/safety_results.md): the look-ahead's
    least-travel escape is caught 8 mm from the hand; ranked by its margin up to 5 cm (the
    default ``escape_clearance``), the run keeps 4 cm."""
    assert PlannerConfig().escape_clearance == 0.05
    narrow, _, _ = _run("panda", 3196, escape_horizon=ESCAPE_HORIZON, escape_clearance=0.0)
    wide, record, _ = _run("panda", 3196, escape_horizon=ESCAPE_HORIZON)
    assert narrow.breach and not wide.breach
    assert "escape" in record.mode


def test_the_pseudo_inverse_and_static_scenes_never_escape():
    robot = load_robot("mico2")
    assert vpf_qp.Planner(robot)._escape is None  # off by default
    on = PlannerConfig(escape_horizon=ESCAPE_HORIZON)
    assert vpf_qp.Planner(robot, on, solver="pinv")._escape is None
    planner = vpf_qp.Planner(robot, on)
    q = robot.q_home.copy()
    robot.update(q)
    A, B, _ = robot.capsule_segments()
    wall = Sphere(B[-1] + np.array([0.0, 0.0, 0.12]), 0.05)  # near, and still
    goal = robot.ee_position(q) + np.array([0.0, 0.0, 0.2])
    for _ in range(50):
        step = planner.step(q, goal, [wall], dt=0.02)
        assert step.info.mode != "escape"
        q = q + step.dq * 0.02
