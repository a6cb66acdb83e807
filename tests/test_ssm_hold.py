"""The SSM hold (``PlannerConfig.w_ssm_hold``): with it, no arm point closes on a person inside
the protective separation distance of its own approach; without it (the default) the arm
evades, and a retreat of one point can bring another closer. Either way the step reports the
command's own compliance (``StepInfo.ssm_closing_links``, ``ssm_closing_speed``)."""

from __future__ import annotations

import numpy as np
import pytest

import vpf_qp
from vpf_qp import planner as planner_module
from vpf_qp import qp
from vpf_qp.config import SSM_HOLD_WEIGHT, PlannerConfig
from vpf_qp.distance import capsule_distances
from vpf_qp.errors import ConfigError
from vpf_qp.geometry import pack_obstacles
from vpf_qp.robots import load_robot
from vpf_qp.ssm import SsmConfig, approach_limit, for_period

DT = 0.01
STEPS = 40
#: What the hold leaves (m/s): its tolerance (1 mm/s), the residual of a cost term against the
#: yield term it competes with, and first order against the true distances' change.
HOLD_RESIDUAL = 5e-3


@pytest.fixture(scope="module")
def robot():
    return load_robot("mico2")


def _person(wrist, along, towards, speed) -> vpf_qp.HumanArm:
    """A person's arm lying along ``along`` from ``wrist``, all of it moving at ``speed`` (m/s)
    along ``towards``."""
    velocity = {name: speed * towards for name in ("shoulder", "elbow", "wrist", "hand")}
    return vpf_qp.HumanArm(shoulder=wrist + 0.45 * along, elbow=wrist + 0.25 * along, wrist=wrist,
                           hand=wrist - 0.08 * along, velocities=velocity)


def _pair_distances(robot, q, person) -> np.ndarray:
    robot.update(q, check=False)
    return capsule_distances(*robot.capsule_segments(), pack_obstacles([person]), check=False).distance


def _pair_excess(robot, planner, q, dq, person) -> tuple[np.ndarray, np.ndarray]:
    """The amount (m/s) by which each robot-person pair's approach under ``dq`` exceeds the
    fastest whose S_p its distance allows, the approach from the true distances' change, and
    the pairs' distances (m), both (capsules, person capsules)."""
    d = _pair_distances(robot, q, person)
    eps = 1e-4
    approach = (d - _pair_distances(robot, robot.integrate(q, dq, eps), person)) / eps
    limit = approach_limit(d, qp.stop_time(dq, planner.ddq_max), for_period(planner.ssm, DT))
    return approach - limit, d


def _excess(robot, planner, q, dq, person) -> float:
    """The largest excess of :func:`_pair_excess`."""
    return float(_pair_excess(robot, planner, q, dq, person)[0].max())


def _approaches(robot, count: int, seed: int = 2):
    """Random arm poses, each with a person set off towards one of its points from 0.4-0.7 m
    (at least 0.25 m from the whole arm) at 0.2-0.6 m/s."""
    rng = np.random.default_rng(seed)
    while count:
        q0 = np.clip(robot.q_home + rng.uniform(-0.6, 0.6, robot.nv), robot.q_lower, robot.q_upper)
        robot.update(q0, check=False)
        A, B, _ = robot.capsule_segments()
        k = rng.integers(len(A))
        point = A[k] + rng.random() * (B[k] - A[k])
        towards, along = rng.normal(size=(2, 3))
        towards /= np.linalg.norm(towards)
        along /= np.linalg.norm(along)
        start, speed = point + towards * rng.uniform(0.4, 0.7), rng.uniform(0.2, 0.6)
        if _pair_distances(robot, q0, _person(start, along, -towards, speed)).min() >= 0.25:
            count -= 1
            yield q0, (lambda t, s=start, a=along, u=towards, v=speed: _person(s - u * v * t, a, -u, v))


def _run(robot, q0, person_at, w_ssm_hold):
    """Hold the pose ``q0`` as a joint goal while the person comes: per step, the excess of
    :func:`_excess`, the held links and the command's violation of its own QP beyond the
    reported slack."""
    planner = vpf_qp.Planner(robot, PlannerConfig(w_ssm_hold=w_ssm_hold), ssm=SsmConfig())
    q, excess, held, violation = q0.copy(), [], [], []
    for i in range(STEPS):
        person = person_at(i * DT)
        step = planner.step(q, q0, [person], DT)
        excess.append(_excess(robot, planner, q, step.dq, person))
        held.append(step.info.ssm_held_links)
        # A relaxed answer exceeds its distance rows by the slack it reports, no more.
        violation.append(qp.violation(planner.last_problem, step.dq) - step.info.slack)
        q = robot.integrate(q, step.dq, DT)
    return np.array(excess), held, np.array(violation)


def test_the_hold_is_off_by_default():
    assert PlannerConfig().w_ssm_hold == 0.0 and SSM_HOLD_WEIGHT > 0


def test_the_hold_keeps_every_point_within_the_approach_its_protective_distance_allows(robot):
    evaded, worst = 0, 0.0
    for q0, person_at in _approaches(robot, 19):
        free, free_held, _ = _run(robot, q0, person_at, 0.0)
        excess, held, violation = _run(robot, q0, person_at, SSM_HOLD_WEIGHT)
        assert not any(free_held)  # off: nothing held, nothing reported
        assert excess.max() <= HOLD_RESIDUAL
        assert excess.max() <= free.max() + 1e-4
        assert violation.max() <= qp.FEASIBILITY_TOLERANCE  # every bound and distance row kept
        if free.max() > 10 * HOLD_RESIDUAL:  # evading without the hold, one point closing fast
            evaded += 1
            assert any(held)  # and with it, the held links are reported
        worst = max(worst, free.max())
    assert evaded >= 1 and worst > 0.05  # the case the hold exists for occurs among these


def test_the_hold_weight_is_validated():
    with pytest.raises(ConfigError, match="w_ssm_hold"):
        PlannerConfig(w_ssm_hold=-1.0)
    with pytest.raises(ConfigError, match="w_ssm_hold"):
        PlannerConfig(w_ssm_hold=float("nan"))


#: How far the step's own excess (the pairs' rates at their closest points) and a finite
#: difference of the true distances may disagree (m/s): first order over 1e-4 s.
RATE_AGREEMENT = 1e-3


@pytest.mark.parametrize("w_ssm_hold", [0.0, SSM_HOLD_WEIGHT])
def test_the_step_reports_the_approach_its_own_command_makes_inside_the_protective_distance(robot, w_ssm_hold):
    tolerance = planner_module.SSM_HOLD_TOLERANCE
    reported = []
    for q0, person_at in _approaches(robot, 19):
        planner = vpf_qp.Planner(robot, PlannerConfig(w_ssm_hold=w_ssm_hold), ssm=SsmConfig())
        q = q0.copy()
        for i in range(STEPS):
            person = person_at(i * DT)
            step = planner.step(q, q0, [person], DT)
            info = step.info
            excess, d = _pair_excess(robot, planner, q, step.dq, person)
            excess = np.where(d < planner.config.predictive_reach, excess, -np.inf)  # the pairs it gathers
            links = set(np.flatnonzero((excess > tolerance + RATE_AGREEMENT).any(axis=1)).tolist())
            assert links <= set(info.ssm_closing_links)
            assert set(info.ssm_closing_links) <= set(np.flatnonzero((excess > tolerance - RATE_AGREEMENT).any(axis=1)))
            if info.ssm_closing_links:
                assert info.ssm_closing_speed == pytest.approx(excess.max(), abs=RATE_AGREEMENT)
            else:
                assert info.ssm_closing_speed == 0.0 and excess.max() <= tolerance + RATE_AGREEMENT
            reported.append(info.ssm_closing_speed)
            q = robot.integrate(q, step.dq, DT)
    if w_ssm_hold:
        assert max(reported) <= HOLD_RESIDUAL
    else:  # evading, the default closes inside S_p, and says so
        assert max(reported) > 10 * HOLD_RESIDUAL


def test_without_ssm_no_closing_is_reported(robot):
    q0, person_at = next(_approaches(robot, 1, seed=5))
    planner = vpf_qp.Planner(robot, PlannerConfig())
    q = q0.copy()
    for i in range(STEPS):
        step = planner.step(q, q0, [person_at(i * DT)], DT)
        assert step.info.ssm_closing_links == () and step.info.ssm_closing_speed == 0.0
        q = robot.integrate(q, step.dq, DT)
