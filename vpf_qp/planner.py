"""The planner: one control step from the joint state, the goal and the obstacles seen now.

Data flow of :meth:`Planner.step` (each stage one module, see docs/internals.md):
kinematics (:mod:`vpf_qp.robots`) -> distances (:mod:`vpf_qp.distance`) -> fields
(:mod:`vpf_qp.fields`) -> velocity resolution (the QP of :mod:`vpf_qp.qp`, or the paper's
pseudo-inverse of Eq. 4 from :mod:`vpf_qp.solvers`) -> :class:`Step`.
"""

from __future__ import annotations

import collections
import dataclasses
import functools
import math
import time
from dataclasses import dataclass
from typing import Callable, Literal, Sequence

import numpy as np
import pinocchio as pin
import qpsolvers

from . import fields, qp, solvers, tasks
from .config import PlannerConfig
from .distance import capsule_distances
from .errors import InputError, UnknownNameError
from .escape import ChainMotion, EscapePlan, EscapeSearch, require_serial_chain
from .detour import Detour, make_detour
from .geometry import HumanArm, pack_obstacles
from .limits import (
    Bounds,
    Inequalities,
    JointAccelerationLimit,
    JointPositionLimit,
    JointVelocityLimit,
    LinkDistanceLimit,
    intersect_by_priority,
)
from .oscillation import OscillationMonitor
from .pairs import Pairs
from .pairs import gather as gather_pairs
from .ssm import SsmConfig, approach_limit, check_timeout, for_period, point_braking, speed_scale
from .stall import StallMonitor, joint_goal_reference
from .tracking import SkeletonTracker
from .validation import as_finite_array, as_time
from .virtual_target import VirtualTarget, moved_enough, obstacle_centre_for, virtual_target

FieldName = Literal["improved", "traditional"]
OscillationName = Literal["virtual_target", "none"]
FIELDS = ("improved", "traditional")
OSCILLATION_HANDLERS = ("virtual_target", "none")
#: Longest accepted control period (s); the paper's coarsest planning interval is 1 s.
MAX_DT = 1.0
#: Shortest accepted control period (s): 1 MHz is far beyond any robot's control loop, and
#: dividing by less would overflow the joint-limit bounds of a configuration far off its range.
MIN_DT = 1e-6
#: How far inside the goal the outer sphere is shrunk when the goal lies within r_s of the field (m).
_TANGENT_MARGIN = 1e-3
#: Gain of the null-space posture task of redundant arms (1/s).
POSTURE_GAIN = 1.0
#: How many times a step's QP is solved again to hold more robot-person pairs (see
#: :meth:`Planner._hold_separation`): each round holds the pairs the last answer drove inside
#: S_p, which can move others.
SSM_HOLD_ROUNDS = 2
#: A point approaching the person slower than this (m/s) is held still for SSM's purposes (the
#: hold, and ``StepInfo.ssm_closing_links``): the solvers' tolerance and the tracked distances'
#: noise are of this order.
SSM_HOLD_TOLERANCE = 1e-3


@dataclass(frozen=True)
class Goal:
    """Where the end effector should go, in the world frame.

    ``position`` (3,) m; ``rotation`` (3, 3) or None for a position-only goal; ``q`` the joint
    goal (nv,) rad when the goal was given in joint space (as Eq. 5 of the paper).
    """

    position: np.ndarray
    rotation: np.ndarray | None
    q: np.ndarray | None = None


@dataclass(frozen=True)
class StepInfo:
    """Why a step commanded what it did.

    * ``mode``: ``"attract"`` (fields only), ``"detour"`` (following the smooth detour to the
      virtual target), ``"blocked"`` (the goal lies inside an obstacle's outer sphere: holding
      at a stand-off), ``"arrived"`` (inside the goal tolerances), ``"brake"`` (no checked
      solution: braking within the acceleration limits), ``"protective_stop"`` (the tracker is
      stale: the task is halted until fresh frames arrive and the arm brakes to rest, unless the
      person's last tracked arm sets distance rows or repulsion, or was last seen closing faster
      than ``stale_approach_speed``: QP backends then keep evading it, within every limit),
      ``"ssm_stop"`` (a person is closer than
      even a stopped robot's protective distance: the task is halted, IEC 60204-1 category 2,
      while avoidance and the distance rows still act), ``"escape"`` (the fields' answer,
      held and then braked, would come within ``d_safe`` of a moving obstacle over
      ``escape_horizon`` at its present velocity: the command tracks the escape look-ahead's
      plan instead, under the same rows and bounds, :mod:`vpf_qp.escape`; only with
      ``escape_horizon`` > 0, off by default), ``"joint_goal"`` (QP backends, a joint goal: the
      Cartesian attraction stalled with nothing in the way, at a joint limit or a singular
      wrist, and the joint goal is tracked in joint space until arrival, :mod:`vpf_qp.stall`).
    * ``min_distance``: smallest link-to-obstacle surface distance (m), inf without obstacles.
    * ``repulsion_active``: a repulsive velocity acted this step; ``repulsion_links`` the link
      capsules used as control points and ``repulsion_speeds`` their speeds (m/s).
    * ``v_att`` (3,) m/s and ``omega_att`` (3,) rad/s (None for a position-only goal): the
      attraction's end-effector twist in world.
    * ``solver``, ``solver_status``, ``fallback`` (None, ``"distance_slack"``, ``"brake"``),
      ``relaxed_joints`` (joints whose position or velocity bound gave way to the acceleration
      limit), ``num_distance_rows``, ``active_rows``, ``slack`` (largest distance-row
      violation accepted, m/s), ``primal_residual`` of the command against the hard problem.
    * ``solve_time`` (s, the backend alone) and ``step_time`` (s, the whole step, look-ahead
      included).
    * ``virtual_target`` (3,) world point G of the active detour, ``oscillation`` what
      triggered it (``"oscillation"`` or ``"stagnation"``), ``target_status`` how G was built
      (``"ok"``, ``"collinear"``, ``"bounded"``, ``"clipped_to_reach"``, ``"goal_blocked"``).
    * ``faults``: what went wrong this step, by name: ``"distance_slack"``, ``"brake"`` (the
      QP's fallbacks: a solver that failed, raised, returned NaN or a violating answer),
      ``"outside_joint_limits"`` (the measured ``q`` is beyond a limit: the QP brings it back
      as fast as the acceleration limits allow), ``"joint_limits_relaxed"``,
      ``"tracker_stale"``, ``"overrun"`` (the step took longer than ``time_budget``).
      :attr:`Planner.fault_counts` counts them since the planner was built.
    * ``tracker_age`` (s) since the tracker's newest frame (None without a tracker).
    * ``escape_margin`` (m): in mode ``"escape"``, the plan's least predicted distance less
      ``d_safe`` over the horizon (>= 0, or below 0 for an escape kept to under a prediction it
      no longer clears, ``PlannerConfig.escape_commit``); None otherwise.
    * ``separation`` (m) to the nearest person, ``protective_distance`` S_p (m) and ``ssm_scale``
      (0..1, the factor on the task speed) of speed and separation monitoring (None, None, 1
      without it). ``ssm_held_links``: with the SSM hold (``PlannerConfig.w_ssm_hold``), the link
      capsules whose approach to a person this step's command was held to S_p's bound.
    * ``ssm_closing_links``: with SSM, the link capsules that the command sent (whatever the mode:
      an evasion, a brake) moves towards a person faster than their separation's S_p allows
      (:func:`vpf_qp.ssm.approach_limit` at the command's own stop time, beyond
      ``SSM_HOLD_TOLERANCE``), and ``ssm_closing_speed`` (m/s, >= 0) the largest such excess:
      the step's SSM compliance judged on what is sent, not on the previous command as the
      scale is. Judged on the tracked arm and on the pairs the planner gathers (within
      ``predictive_reach`` of a moving person). Empty and 0 when compliant or without SSM.
    """

    mode: str
    min_distance: float
    goal_distance: float
    goal_angle: float
    repulsion_active: bool
    repulsion_links: tuple[int, ...]
    repulsion_speeds: tuple[float, ...]
    v_att: np.ndarray
    omega_att: np.ndarray | None
    solver: str
    solver_status: str
    fallback: str | None
    relaxed_joints: tuple[int, ...]
    num_distance_rows: int
    active_rows: tuple[int, ...]
    slack: float
    primal_residual: float
    solve_time: float
    step_time: float
    virtual_target: np.ndarray | None = None
    oscillation: str | None = None
    target_status: str | None = None
    tracker_age: float | None = None
    separation: float | None = None
    protective_distance: float | None = None
    ssm_scale: float = 1.0
    escape_margin: float | None = None
    faults: tuple[str, ...] = ()
    ssm_held_links: tuple[int, ...] = ()
    ssm_closing_links: tuple[int, ...] = ()
    ssm_closing_speed: float = 0.0


@dataclass(frozen=True)
class Step:
    """The command of one control step: ``dq`` (nv,) rad/s, and :class:`StepInfo`."""

    dq: np.ndarray
    info: StepInfo


@dataclass
class _Detour:
    """An active detour: why, the virtual target, the profile (None when the goal is blocked:
    hold at the stand-off), the obstacle row and its axis end points (2, 3) when G was built,
    time since onset (s)."""

    reason: str
    target: VirtualTarget
    profile: Detour | None
    obstacle_row: int
    obstacle_ends: np.ndarray
    elapsed: float


@dataclass
class _State:
    """What the planner remembers between steps (reset by :meth:`Planner.reset`)."""

    dq_prev: np.ndarray
    goal_key: object = None
    goal: Goal | None = None
    d0: float | None = None
    theta0: float | None = None
    d_zone: float | None = None  # the plan's acceleration zones (m, rad), kept when d0, theta0 move out
    theta_zone: float | None = None
    ee_velocity_prev: np.ndarray | None = None
    detour: _Detour | None = None
    joint_goal: bool = False  # the attraction stalled: the joint goal is tracked in joint space


@dataclass(frozen=True)
class _Resolved:
    dq: np.ndarray
    resolution: qp.Resolution
    repulsion: fields.RepulsionTargets
    relaxed_joints: tuple[int, ...]
    num_rows: int
    problem: qpsolvers.Problem | None = None  # the hard QP (None for pseudo-inverse backends)
    yielding: np.ndarray | None = None  # indices of the pairs with a yield term
    held: np.ndarray | None = None  # indices of the robot-person pairs SSM held (_hold_separation)
    # The QP's constraints and its brake, for a second solve under them (QP backends).
    bounds: Bounds | None = None
    rows: Inequalities | None = None
    braking: Callable[[], np.ndarray] | None = None

    @property
    def acted(self) -> bool:
        """Whether an obstacle shaped the answer: distance rows, repulsion or a yield term."""
        return bool(self.num_rows or self.repulsion.capsule.size or (self.yielding is not None and self.yielding.size))

    def evading(self, approach: np.ndarray, min_closing: float) -> bool:
        """Whether a limit-keeping QP answer had an obstacle to keep away from: distance rows
        (inside ``d_influence``, or an approach fast enough for the braking-distance bound),
        repulsion, or a yield term on a pair whose obstacle closes faster than ``min_closing``
        (m/s; ``approach`` the pairs' tracked closing speeds). Not the yield margin on a person
        standing still. A pseudo-inverse answer keeps no limit, so it never counts. Asked only
        while the tracker is stale, so the step's hot path does not pay for it."""
        if self.problem is None:
            return False
        closing = self.yielding is not None and bool(np.any(approach[self.yielding] > min_closing))
        return bool(self.num_rows or self.repulsion.capsule.size or closing)


class Planner:
    """Velocity potential field planner with a constrained velocity resolver.

    ``robot`` is a :class:`vpf_qp.robots.Robot`; ``solver`` any name of
    :func:`vpf_qp.solvers.available` (a QP backend, or ``"pinv"`` / ``"dls"`` for the paper's
    Eq. 4 with no limits); ``field`` the improved fields of the paper or the traditional VPF
    baseline; ``oscillation`` the local-oscillation handling.
    """

    def __init__(
        self,
        robot,
        config: PlannerConfig | None = None,
        solver: str | None = None,
        field: FieldName = "improved",
        oscillation: OscillationName = "none",
        tracker: SkeletonTracker | None = None,
        ssm: SsmConfig | None = None,
    ) -> None:
        if field not in FIELDS:
            raise UnknownNameError(f"field: unknown field {field!r}; expected one of {list(FIELDS)}")
        if oscillation not in OSCILLATION_HANDLERS:
            raise UnknownNameError(
                f"oscillation: unknown handler {oscillation!r}; expected one of {list(OSCILLATION_HANDLERS)}"
            )
        if tracker is not None and not isinstance(tracker, SkeletonTracker):
            raise InputError(f"tracker: expected a vpf_qp.tracking.SkeletonTracker, got {type(tracker).__name__}")
        if ssm is not None and not isinstance(ssm, SsmConfig):
            raise InputError(f"ssm: expected a vpf_qp.ssm.SsmConfig, got {type(ssm).__name__}")
        if ssm is not None and tracker is not None:
            check_timeout(ssm, tracker.config.timeout)
        self.tracker = tracker
        self.ssm = ssm
        self.robot = robot
        self.config = config if config is not None else PlannerConfig()
        if not isinstance(self.config, PlannerConfig):
            raise InputError(f"config: expected a PlannerConfig, got {type(self.config).__name__}")
        self.solver = solver if solver is not None else solvers.default()
        self.backend = solvers.get(self.solver, **solvers.config_options(self.solver, self.config))
        self.field = field
        self.oscillation = oscillation
        nv = robot.nv
        self.ddq_max = self.config.ddq_limits(nv)
        self.position_limit = JointPositionLimit(
            robot.q_lower, robot.q_upper, self.config.position_limit_gain, self.ddq_max
        )
        self.velocity_limit = JointVelocityLimit(robot.dq_max)
        self.acceleration_limit = JointAccelerationLimit(self.ddq_max)
        self.distance_limit = LinkDistanceLimit(
            self.config.d_safe, self.config.d_influence, self.config.damper_gain,
            ddq_max=self.ddq_max, retreat_derate=self.config.retreat_derate, dq_max=robot.dq_max,
            min_acceleration=self.config.retreat_min_acceleration, retreat_demand=self.config.retreat_demand,
        )
        self._reach = _reach_bound(robot)
        self._base = np.asarray(robot.model.jointPlacements[1].translation, dtype=float).copy()
        self._monitor = OscillationMonitor(self.config)
        self._stall = None  # the paper's resolvers keep the Cartesian attraction throughout
        if math.isfinite(self.config.stall_time) and self.backend.kind != "pseudo_inverse":
            c = self.config
            self._stall = StallMonitor(c.stall_time, c.stagnation_ratio, c.goal_tolerance, c.goal_rot_tolerance)
        self._distances = None  # capsule_distances workspace
        self._pair_workspace = None  # gather_pairs workspace
        self._tracked = np.zeros(0, dtype=bool)  # per obstacle row of the step: the tracker's arm
        # The step's QP and the look-ahead's predicted ones live in separate workspaces, so
        # that the look-ahead never overwrites the step's problem.
        self._qp_workspace = qp.Workspace(nv)
        self._lookahead_workspace = qp.Workspace(nv)
        #: How often each fault of :attr:`StepInfo.faults` occurred since the planner was built.
        self.fault_counts: collections.Counter[str] = collections.Counter()
        # The virtual target steers the end effector (O1 of Figure 5), so oscillation is watched
        # on the capsules of the last link: a proximal link repelled near the goal is no
        # oscillation a detour of the hand could cure.
        self._ee_capsules = np.flatnonzero(np.asarray(robot.capsule_link) == np.max(robot.capsule_link))
        self._escape = None
        if self.config.escape_horizon > 0.0 and self.backend.kind != "pseudo_inverse":
            require_serial_chain(robot)  # here rather than mid-run
            self._escape = EscapeSearch.of(robot, self.config)
        self.reset()

    def reset(self) -> None:
        """Forget the previous command and the start of the current motion."""
        self._state = _State(dq_prev=np.zeros(self.robot.nv))
        self._monitor.reset()
        if self._stall is not None:
            self._stall.reset()
        self._last_problem = None
        if self._escape is not None:
            self._escape.reset()

    @property
    def last_problem(self) -> qpsolvers.Problem | None:
        """A copy of the hard QP of the last step (None for pseudo-inverse backends, or before
        the first step): for diagnostics and for checking a solution against its own
        constraints. The planner refills its own problem in place each step, so this copy is
        made when asked for, and stays as it was."""
        problem = self._last_problem
        if problem is None:
            return None
        copy = [None if m is None else m.copy() for m in (problem.P, problem.q, problem.G, problem.h, problem.lb, problem.ub)]
        return qpsolvers.Problem(*copy[:4], lb=copy[4], ub=copy[5])

    # ------------------------------------------------------------------ the control step
    def step(self, q, goal, obstacles: Sequence = (), dt: float = 0.01, *, now: float | None = None) -> Step:
        """One control step.

        ``q`` (nv,) joint angles (rad); ``goal`` an nv joint configuration, a
        :class:`pinocchio.SE3` or 4x4 homogeneous end-effector pose, or a (3,) position (m,
        orientation free); ``obstacles`` a sequence of :class:`~vpf_qp.Sphere`,
        :class:`~vpf_qp.Capsule`, :class:`~vpf_qp.HumanArm`; ``dt`` the control period (s) over
        which ``dq`` will be held. With a ``tracker``, ``now`` is this step's time on the
        tracker's clock (s): its arm, predicted to ``now``, joins the obstacles, and while it is
        stale the arm brakes to a protective stop (mode ``"protective_stop"``). Returns the joint
        velocity to command (rad/s), finite and, for QP backends, within every limit.
        """
        start = time.perf_counter()
        robot, config, state = self.robot, self.config, self._state
        q = as_finite_array("q", q, (robot.nv,))
        dt = _check_dt(dt)
        goal = self._goal(goal)
        tracker_age, stale, arm = None, False, None
        if self.tracker is not None:
            now = _check_now(now)
            tracker_age, stale = self.tracker.age(now), self.tracker.is_stale(now)
            arm = self.tracker.arm(now)
            if arm is not None:
                obstacles = [*_obstacle_list(obstacles), arm]
        obstacle_set = pack_obstacles(obstacles)
        # The tracked arm's rows (the last ones): their velocities are estimates (yield_uncertainty).
        self._tracked = np.zeros(len(obstacle_set), dtype=bool)
        if arm is not None:
            self._tracked[-len(arm):] = True

        robot.update(q, check=False)
        pose = robot.ee_placement()
        J_ee = robot.ee_jacobian_world()
        A, B, radii = robot.capsule_segments()
        # The workspace is reused while the obstacle count holds; its arrays live for this step.
        distances = capsule_distances(A, B, radii, obstacle_set, out=self._distances, check=False)
        self._distances = distances
        pairs = self._pairs(distances, obstacle_set)
        min_distance = float(distances.distance.min()) if distances.distance.size else math.inf

        p_ee = pose.translation
        to_goal = goal.position - p_ee
        goal_distance = math.sqrt(float(to_goal @ to_goal))
        goal_angle = 0.0 if goal.rotation is None else float(np.linalg.norm(pin.log3(goal.rotation @ pose.rotation.T)))
        if state.d0 is None:
            state.d0, state.theta0 = goal_distance, goal_angle
            state.d_zone = fields.position_zone(goal_distance, config)
            state.theta_zone = fields.orientation_zone(goal_angle, config)
        ee_velocity = J_ee[:3] @ state.dq_prev

        mode = "joint_goal" if state.joint_goal else "attract"
        if self.oscillation == "virtual_target" and state.detour is not None:
            mode = self._follow_detour(p_ee, ee_velocity, goal, obstacles, obstacle_set, dt)
        if mode == "attract":  # pushed back beyond the start: start again from there, not crawl
            # (not during a detour: _start_detour anchors d0 for the hand-over at G)
            state.d0 = fields.reanchor_start(goal_distance, state.d0)
            state.theta0 = fields.reanchor_start(goal_angle, state.theta0)
        v_att, omega_att = self._attraction(pose, goal, mode)
        if mode == "detour":
            v_att = self._detour_velocity(p_ee)
        joint_reference = None
        if mode == "joint_goal":
            joint_reference = joint_goal_reference(robot.difference(q, goal.q), config.joint_goal_gain, config.joint_goal_speed)
        person = self._person_rows(obstacles, obstacle_set)
        separation, protective, ssm_scale = self._separation_monitoring(distances, person, dt)
        task_scale = 0.0 if stale else ssm_scale
        if task_scale < 1.0:  # the task slows down (or stops); avoidance and dampers keep acting
            v_att = v_att * task_scale
            omega_att = None if omega_att is None else omega_att * task_scale
            joint_reference = None if joint_reference is None else joint_reference * task_scale
            if ssm_scale == 0.0:
                mode = "ssm_stop"

        result = self._resolve(
            q, state.dq_prev, dt, J_ee, v_att, omega_att, pairs, pairs.distance, goal, self._qp_workspace, joint_reference,
            person,
        )
        escape = None
        if self._escape is not None and not stale and obstacle_set.moving and pairs.distance.size:
            escape = self._escape_plan(q, result.dq, dt, obstacle_set, pairs)
            if escape is not None:
                mode = "escape"
                result = self._retarget(result, escape.command)
        elif self._escape is not None:
            self._escape.release()
        dq, resolution, repulsion = result.dq, result.resolution, result.repulsion
        self._last_problem = result.problem
        if stale:
            mode = "protective_stop"
            # Where the person is now is unknown. Braking in place would park the arm in front of
            # a hand last seen approaching, so the QP's answer (task halted) keeps evading the
            # last tracked arm; with nothing to evade the arm stops along its path.
            if not result.evading(pairs.approach, config.stale_approach_speed):
                dq = qp.brake(state.dq_prev, self.ddq_max, dt, self._joint_bounds(q, state.dq_prev, dt)[0])
                result = dataclasses.replace(result, held=None)  # the command is no QP answer
        if self.oscillation == "virtual_target":
            ee_distance = float(distances.distance[self._ee_capsules].min(initial=math.inf))
            self._monitor.observe(ee_distance, goal_distance, float(np.linalg.norm(v_att)), dt)
            # Inside the deceleration zone the arm is converging on the goal: repulsion there
            # comes from the goal's own neighbourhood, and a detour would only delay arrival.
            # With no pair in reach there is nothing to predict.
            if mode == "attract" and pairs.distance.size and goal_distance > config.d_1:
                predicted = []
                if self._monitor.lookahead_can_matter(ee_distance, self._lookahead_reach(dq, dt, pairs)):
                    predicted = self._lookahead(q, dq, dt, J_ee, omega_att, pose, goal, pairs)
                verdict = self._monitor.verdict(predicted)
                if verdict is not None:
                    row = int(np.argmin(distances.distance.min(axis=0)))  # the obstacle nearest the arm
                    self._start_detour(verdict, row, p_ee, ee_velocity, goal, obstacles, obstacle_set, dt)

        closing_links, closing_speed = self._ssm_closing(pairs, person, dq, dt)
        faults = self._faults(q, resolution, result.relaxed_joints, stale)
        state.dq_prev = dq.copy()
        state.ee_velocity_prev = ee_velocity
        arrived = goal_distance <= config.goal_tolerance and goal_angle <= config.goal_rot_tolerance
        if self._stall is not None and goal.q is not None and not state.joint_goal:
            self._watch_stall(mode == "attract" and task_scale > 0.0 and not arrived and not result.acted,
                              goal_distance, goal_angle, v_att, omega_att, dt)
        if resolution.fallback == "brake":
            mode = "brake"
        elif arrived and mode not in ("protective_stop", "ssm_stop", "escape"):
            mode = "arrived"
        detour = state.detour
        info = StepInfo(
            mode=mode,
            min_distance=min_distance,
            goal_distance=goal_distance,
            goal_angle=goal_angle,
            repulsion_active=bool(repulsion.capsule.size),
            repulsion_links=tuple(repulsion.capsule.tolist()),
            repulsion_speeds=tuple(repulsion.speed.tolist()),
            v_att=v_att,
            omega_att=omega_att,
            solver=self.solver,
            solver_status=resolution.status,
            fallback=resolution.fallback,
            relaxed_joints=result.relaxed_joints,
            num_distance_rows=result.num_rows,
            active_rows=resolution.active_rows,
            slack=resolution.slack,
            primal_residual=resolution.primal_residual,
            solve_time=resolution.solve_time,
            step_time=time.perf_counter() - start,
            virtual_target=None if detour is None else detour.target.point.copy(),
            oscillation=None if detour is None else detour.reason,
            target_status=None if detour is None else detour.target.status,
            tracker_age=tracker_age,
            separation=separation,
            protective_distance=protective,
            ssm_scale=ssm_scale,
            escape_margin=None if escape is None else escape.margin,
            faults=faults,
            ssm_held_links=() if result.held is None else tuple(np.unique(pairs.links[result.held]).tolist()),
            ssm_closing_links=closing_links,
            ssm_closing_speed=closing_speed,
        )
        if config.time_budget is not None and info.step_time > config.time_budget:
            info = dataclasses.replace(info, faults=faults + ("overrun",))
        if info.faults:
            self.fault_counts.update(info.faults)
        return Step(dq, info)

    def _watch_stall(self, free: bool, goal_distance, goal_angle, v_att, omega_att, dt) -> None:
        """Follow the attraction's progress over the steps it acted ``free`` of any obstacle
        term and of a slowed-to-a-stop task; once it has stalled, the joint goal takes over
        from the next step (:mod:`vpf_qp.stall`)."""
        stall = self._stall
        if not free:
            stall.reset()
            return
        angular_speed = 0.0 if omega_att is None else float(np.linalg.norm(omega_att))
        stall.observe(goal_distance, goal_angle, float(np.linalg.norm(v_att)), angular_speed, dt)
        if stall.stalled():
            self._state.joint_goal = True
            stall.reset()

    def _faults(self, q, resolution, relaxed_joints, stale) -> tuple[str, ...]:
        """What went wrong this step, by name (see :attr:`StepInfo.faults`)."""
        robot = self.robot
        faults = []
        if resolution.fallback is not None:
            faults.append(resolution.fallback)
        if (q < robot.q_lower).any() or (q > robot.q_upper).any():
            faults.append("outside_joint_limits")
        if relaxed_joints:
            faults.append("joint_limits_relaxed")
        if stale:
            faults.append("tracker_stale")
        return tuple(faults)

    def _person_rows(self, obstacles, obstacle_set) -> np.ndarray | None:
        """Per obstacle row of the step, whether it belongs to a person (a :class:`HumanArm`);
        None without an SSM configuration or without a person in view."""
        if self.ssm is None or not len(obstacle_set):
            return None
        person = np.array([isinstance(obstacles[i], HumanArm) for i in obstacle_set.source])
        return person if person.any() else None

    def _separation_monitoring(self, distances, person, dt) -> tuple[float | None, float | None, float]:
        """ISO/TS 15066 speed and separation monitoring against the human arms among the obstacles.

        Returns the separation (m, robot to the nearest person), the protective separation
        distance S_p (m) and the scale (0..1) of the task speed that keeps the separation above
        it, for the arm's point nearest to a person moving as it does now (``dq_prev``), with the
        reaction time of a loop at ``dt`` (:func:`~vpf_qp.ssm.for_period`).
        (None, None, 1.0) without a person (``person``, :meth:`_person_rows`).
        """
        if person is None:
            return None, None, 1.0
        d = np.where(person[None, :], distances.distance, np.inf)
        link, row = np.unravel_index(int(np.argmin(d)), d.shape)
        separation = float(d[link, row])
        jacobian = self.robot.point_jacobians(np.array([link]), distances.point_link[link, row][None])[0]
        v_r, a_stop = point_braking(jacobian, self._state.dq_prev, self.ddq_max, check=False)
        scale, protective = speed_scale(separation, v_r, None, for_period(self.ssm, dt), a_stop)
        return separation, protective, scale

    def _approach_limit(self, pair_distance: np.ndarray, dq: np.ndarray, dt: float) -> np.ndarray:
        """Per pair, the fastest approach (m/s) its separation's S_p allows a command ``dq``
        (:func:`~vpf_qp.ssm.approach_limit`, at the stop time of ``dq`` itself)."""
        return approach_limit(pair_distance, qp.stop_time(dq, self.ddq_max), for_period(self.ssm, dt))

    def _ssm_closing(self, pairs: Pairs, person, dq: np.ndarray, dt: float) -> tuple[tuple[int, ...], float]:
        """``StepInfo.ssm_closing_links`` and ``ssm_closing_speed`` of the command sent ``dq``."""
        if person is None or not pairs.distance.size:
            return (), 0.0
        approach = -(pairs.rate @ dq)  # -n^T J_p dq, m/s
        candidate = person[pairs.obstacles] & (approach > SSM_HOLD_TOLERANCE)
        if candidate.any():  # every limit is >= 0: only a pair that approaches can exceed its own
            excess = np.where(candidate, approach - self._approach_limit(pairs.distance, dq, dt), -np.inf)
            closing = excess > SSM_HOLD_TOLERANCE
            if closing.any():
                return tuple(np.unique(pairs.links[closing]).tolist()), float(excess.max())
        return (), 0.0

    # ------------------------------------------------------------------ resolution
    def _pairs(self, distances, obstacle_set) -> Pairs:
        """The (link capsule, obstacle) pairs within reach of the fields or the dampers; with
        the braking bound on, moving obstacles' pairs out to ``predictive_reach`` too, since
        their bound can bind farther out than ``d_influence``."""
        config = self.config
        moving_reach = config.predictive_reach if self.distance_limit.predictive else -math.inf
        pairs, self._pair_workspace = gather_pairs(
            self.robot, distances, obstacle_set, max(config.d_influence, config.d_f), moving_reach, self._pair_workspace,
            self._tracked,
        )
        return pairs

    def _resolve(
        self, q, dq_prev, dt, J_ee, v_att, omega_att, pairs: Pairs, pair_distance, goal, workspace: qp.Workspace,
        joint_reference: np.ndarray | None = None, person: np.ndarray | None = None,
    ) -> _Resolved:
        """Fields' repulsion at ``pair_distance`` and the chosen resolver: one joint velocity.

        ``pair_distance`` is the pairs' distance now, or as the look-ahead predicts it; the
        Jacobians, normals and obstacle velocities are the step's own. The QP is composed in
        ``workspace``. ``joint_reference`` (nv,) rad/s, QP backends: the joint goal's reference
        replaces the end-effector twist as the task (mode ``"joint_goal"``). ``person`` (QP
        backends with SSM, the step's own QP): the obstacle rows of people, whose pairs the
        answer must not close on inside S_p (:meth:`_hold_separation`).
        """
        config = self.config
        repulsion = fields.combine_repulsion(pairs.table(pair_distance), pairs.all_normals, pairs.all_points, config, self.field)
        rep_jacobians = pairs.jacobian[pairs.index[repulsion.capsule, repulsion.obstacle]]
        if self.backend.kind == "pseudo_inverse":
            twist = np.concatenate((v_att, omega_att if omega_att is not None else np.zeros(3)))
            t0 = time.perf_counter()
            dq = self.backend.resolve(J_ee, twist, rep_jacobians, repulsion.velocity)
            resolution = qp.Resolution(dq, "ok", None, 0.0, time.perf_counter() - t0)
            if not np.all(np.isfinite(dq)):  # the paper's resolver keeps no limits: nor does its brake
                brake = qp.brake(dq_prev, self.ddq_max, dt)
                resolution = qp.Resolution(brake, "non-finite joint velocity", "brake", 0.0, resolution.solve_time)
            return _Resolved(resolution.dq, resolution, repulsion, (), 0)
        bounds, relaxed = self._joint_bounds(q, dq_prev, dt)
        braking = functools.partial(qp.brake, dq_prev, self.ddq_max, dt, bounds)
        rows = self.distance_limit.rows(pair_distance, pairs.rate, pairs.approach, dt=dt, dq_prev=dq_prev)
        terms = self._cost_terms(q, dq_prev, J_ee, v_att, omega_att, repulsion, rep_jacobians, goal, joint_reference)
        yielding = None
        if config.w_yield > 0.0 and pair_distance.size:
            closing = pairs.approach
            if config.yield_uncertainty > 0.0 and self._tracked.any():  # the tracked arm's speeds only
                closing = fields.expected_closing_speed(closing, config.yield_uncertainty * self._tracked[pairs.obstacles])
            yielding = fields.yield_pairs(
                pairs.obstacles, pair_distance, closing, config.predictive_reach, config.d_safe, config.yield_horizon
            )
            if yielding.size:  # the same cost form as the repulsion: (n^T J_p dq - speed)^2
                terms.append(tasks.repulsion(pairs.rate[yielding], closing[yielding], config.w_yield))
        problem = qp.compose(terms, bounds, rows, workspace)
        slack_weight = functools.partial(self._slack_weight, rows)
        resolution = qp.solve_checked(self.backend, problem, slack_weight, braking)
        held = None
        if person is not None and config.w_ssm_hold > 0.0:
            resolution, problem, held = self._hold_separation(
                resolution, problem, terms, bounds, rows, slack_weight, workspace, braking, pairs, pair_distance, person, dt
            )
        relaxed_joints = tuple(relaxed.nonzero()[0].tolist()) if relaxed.any() else ()
        return _Resolved(resolution.dq, resolution, repulsion, relaxed_joints, int(rows.h.size), problem, yielding,
                         held, bounds, rows, braking)

    def _hold_separation(
        self, resolution: qp.Resolution, problem, terms: list, bounds: Bounds, rows: Inequalities,
        slack_weight: Callable[[], float | np.ndarray], workspace: qp.Workspace, braking, pairs: Pairs, pair_distance: np.ndarray,
        person: np.ndarray, dt: float,
    ) -> tuple[qp.Resolution, qpsolvers.Problem, np.ndarray | None]:
        """The SSM hold (``w_ssm_hold`` > 0): no arm point may close on a person inside the S_p
        of its own approach.

        The task scale (:meth:`_separation_monitoring`) is judged on the previous command at the
        point nearest the person and slows the task only; the answer can still bring another
        point closer, e.g. when the yield term swings one link away from a hand and the next
        towards the elbow. Each robot-person pair whose approach ``-n^T J_p dq`` exceeds the
        fastest admissible one (:func:`vpf_qp.ssm.approach_limit`, at the answer's own stop
        time; 0 inside a stopped robot's S_p) gets a cost term pulling its approach down to that
        speed, ``w_ssm_hold (n^T J_p dq + v_limit)^2``, and the QP is solved again, for up to
        :data:`SSM_HOLD_ROUNDS` rounds. A cost rather than a row, so that the bounds and the
        distance rows keep their priority and the QP never turns infeasible on it (hard rows
        turned evasions into collisions, docs/safety_results.md). Returns the resolution, its
        problem and the held pairs' indices (None when none was needed, or when the answer is the
        QP's brake: then the command holds nothing).
        """
        config = self.config
        candidate = person[pairs.obstacles]
        if not candidate.any():
            return resolution, problem, None
        held = np.zeros(candidate.size, dtype=bool)
        terms = [*terms, None]
        for _ in range(SSM_HOLD_ROUNDS):
            dq = resolution.dq
            limit = self._approach_limit(pair_distance, dq, dt)
            over = candidate & ~held & (-(pairs.rate @ dq) > limit + SSM_HOLD_TOLERANCE)
            if not over.any():
                break
            held |= over
            terms[-1] = tasks.repulsion(pairs.rate[held], -limit[held], config.w_ssm_hold)
            problem = qp.compose(terms, bounds, rows, workspace)
            resolution = qp.solve_checked(self.backend, problem, slack_weight, braking)
        return resolution, problem, (held.nonzero()[0] if held.any() and resolution.fallback != "brake" else None)

    def _slack_weight(self, rows: Inequalities) -> float | np.ndarray:
        """The weight of each distance row's slack when the rows are relaxed (``slack_weight``,
        or per row by its pair's distance with ``slack_distance_power``)."""
        config = self.config
        return qp.distance_slack_weights(config.slack_weight, rows.distance, config.d_safe, config.slack_distance_power)

    def _retarget(self, result: _Resolved, command: np.ndarray) -> _Resolved:
        """``result``'s QP (QP backends) with the cost ``||dq - command||^2`` alone: the joint
        velocity nearest to ``command`` (nv,) rad/s under the same bounds and rows, solved in
        the same workspace (the first answer is superseded)."""
        problem = qp.compose([tasks.joint_velocity(command, 1.0)], result.bounds, result.rows, self._qp_workspace)
        slack_weight = functools.partial(self._slack_weight, result.rows)
        resolution = qp.solve_checked(self.backend, problem, slack_weight, result.braking)
        return dataclasses.replace(result, dq=resolution.dq, resolution=resolution, problem=problem, yielding=None, held=None)

    def _escape_plan(self, q, dq, dt, obstacle_set, pairs: Pairs) -> EscapePlan | None:
        """The escape look-ahead's plan when the answer ``dq`` (rad/s), held and then braked,
        comes within ``d_safe`` of a moving obstacle in reach over the horizon; None when it does
        not, or when the search finds no sequence that keeps ``d_safe``. One step of look-ahead
        cannot see that braking along the normal is caught: this plays the answer over a
        horizon. Only the obstacles of the pairs take part: the cost grows with their number."""
        nearby = obstacle_set.subset(np.unique(pairs.obstacles))
        if not nearby.moving:
            self._escape.release()
            return None
        chain = ChainMotion.of(self.robot, check=False)  # checked in __init__
        incumbent = self._escape.check(chain, q, dq, nearby)
        if incumbent >= self._escape.ticks:
            return None
        plan = self._escape.plan(chain, q, self._state.dq_prev, dt, nearby, incumbent)
        # Without an escape in hand (found now, or kept to: escape_commit) the QP's own retreat
        # (repulsion, yield, rows: every joint along the normals) stays. Taking the
        # longest-lasting plan instead saved more breaches but deepened unavoidable contacts and
        # cost arrivals (docs/safety_results.md).
        return plan if plan is not None and (plan.escapes or plan.committed) else None

    def _joint_bounds(self, q, dq_prev, dt) -> tuple[Bounds, np.ndarray]:
        """The joint velocity bounds (rad/s) at ``q`` after ``dq_prev``: acceleration, then
        velocity, then position limits, by priority (:func:`intersect_by_priority`), and the
        mask of the joints whose lower-priority limit gave way."""
        return intersect_by_priority(
            self.acceleration_limit.bounds(dq_prev, dt),
            self.velocity_limit.bounds(),
            self.position_limit.bounds(q, dt),
        )

    def _cost_terms(self, q, dq_prev, J_ee, v_att, omega_att, repulsion, rep_jacobians, goal, joint_reference) -> list:
        config = self.config
        if joint_reference is None:
            task = tasks.end_effector_twist(J_ee, v_att, omega_att, config.w_position, config.w_orientation)
        else:
            task = tasks.joint_velocity(joint_reference, config.w_joint_goal)
        terms = [
            task,
            tasks.damping(self.robot.nv, config.w_damping),
            tasks.smoothness(dq_prev, config.w_smoothness),
        ]
        if repulsion.capsule.size:
            directions = repulsion.velocity / repulsion.speed[:, None]
            normal_jacobian = np.einsum("ai,ain->an", directions, rep_jacobians)
            terms.append(tasks.repulsion(normal_jacobian, repulsion.speed, config.w_repulsion))
        if self.robot.nv > 6 and joint_reference is None:  # the joint goal's task covers the null space too
            posture = goal.q if goal.q is not None else self.robot.q_home
            terms.append(
                tasks.null_space_posture(J_ee, self.robot.difference(q, posture), POSTURE_GAIN, config.w_posture)
            )
        return terms

    # ------------------------------------------------------------------ oscillation handling
    def _lookahead(self, q, dq, dt, J_ee, omega_att, pose, goal, pairs: Pairs) -> list[float]:
        """The paper's look-ahead: the end effector's nearest obstacle distance (m) over the
        next ``lookahead_steps`` steps.

        Each predicted step reuses this step's kinematics: the end effector and the pair
        distances move to first order along the Jacobians (obstacles along their velocities),
        and the same field and resolver give the next command. A linearised prediction costs
        one resolution per step instead of a whole control step.
        """
        config = self.config
        J_lin = J_ee[:3]
        ee_pairs = np.isin(pairs.links, self._ee_capsules)
        p, q_pred, d_pred, dq_pred = pose.translation.copy(), q.copy(), pairs.distance.copy(), dq
        nearest = []
        for _ in range(config.lookahead_steps):
            p += J_lin @ dq_pred * dt
            q_pred = q_pred + dq_pred * dt
            d_pred = d_pred + (pairs.rate @ dq_pred - pairs.approach) * dt
            goal_distance = float(np.linalg.norm(goal.position - p))
            v_att = self._position_attraction(p, goal.position)
            result = self._resolve(
                q_pred, dq_pred, dt, J_ee, v_att, omega_att, pairs, d_pred, goal, self._lookahead_workspace
            )
            nearest.append(float(d_pred[ee_pairs].min(initial=math.inf)))
            dq_pred = result.dq
            if goal_distance <= config.goal_tolerance:
                break
        return nearest

    def _lookahead_reach(self, dq, dt, pairs: Pairs) -> float:
        """How far (m) any pair distance can move over the look-ahead: the steps' horizon times
        the fastest closing rate now plus what one acceleration budget per step can add
        (every pair rate is linear in dq, and dq changes by at most ddq_max dt a step)."""
        steps = self.config.lookahead_steps
        rate = np.abs(pairs.rate @ dq - pairs.approach).max()
        growth = (np.abs(pairs.rate) @ (self.ddq_max * dt)).max()
        return float(steps * dt * (rate + steps * growth))

    def _target_obstacle(self, row: int, p_ee, goal, obstacles, obstacle_set) -> tuple[np.ndarray, float, np.ndarray | None]:
        """The obstacle row the detour goes around: its centre O2 (the point of a capsule's axis
        nearest the straight path), its radius (m), and the side to prefer when it belongs to a
        human arm: away from the person's body, from the shoulder towards the hand."""
        o2 = obstacle_centre_for(obstacle_set.a[row], obstacle_set.b[row], p_ee, goal.position)
        source = obstacles[int(obstacle_set.source[row])]
        preferred = source.hand - source.shoulder if isinstance(source, HumanArm) else None
        return o2, float(obstacle_set.radius[row]), preferred

    def _start_detour(self, reason, row, p_ee, ee_velocity, goal, obstacles, obstacle_set, dt) -> None:
        """Build the virtual target G (Figure 5) around obstacle ``row`` and the smooth detour to it."""
        config, state = self.config, self._state
        o2, radius, preferred = self._target_obstacle(row, p_ee, goal, obstacles, obstacle_set)
        outer_radius = config.d_f + config.r_s + radius
        # A goal inside the outer sphere but outside the field is still reachable: shrink the
        # sphere's extra margin r_s so that a tangent from the goal exists. Only a goal inside
        # the field itself (where the repulsion would hold the arm off) is reported blocked.
        goal_from_obstacle = float(np.linalg.norm(goal.position - o2))
        if goal_from_obstacle <= outer_radius:
            outer_radius = max(goal_from_obstacle - _TANGENT_MARGIN, config.d_f + radius)
        # G runs off as the goal nears the outer sphere; a detour longer than the sphere's
        # diameter buys no clearance the hard distance rows do not already guarantee.
        target = virtual_target(
            p_ee,
            o2,
            goal.position,
            outer_radius,
            velocity=ee_velocity,
            preferred_side=preferred,
            reach=self._reach,
            base=self._base,
            max_detour=2.0 * outer_radius,
        )
        if target.status == "goal_blocked":
            state.detour = _Detour(reason, target, None, row, _ends(obstacle_set, row), 0.0)
            return
        # The paper re-plans from G, restarting the slow-fast-slow profile from rest: a stop at
        # G. Instead the profile is re-anchored so that G lies halfway through the acceleration
        # zone (or keeps the original start when that is farther): the arm reaches G at 71 % of
        # the plateau speed, the field's velocity there, and goes on accelerating.
        g_distance = float(np.linalg.norm(goal.position - target.point))
        if g_distance > config.d_max and 2.0 * g_distance - config.d_max > state.d0:
            state.d0 = 2.0 * g_distance - config.d_max
            state.d_zone = fields.position_zone(state.d0, config)
        v_goal = self._position_attraction(target.point, goal.position)
        a0 = (ee_velocity - state.ee_velocity_prev) / dt if state.ee_velocity_prev is not None else np.zeros(3)
        # The onset state is clipped to the detour's own limits: a pseudo-inverse near a
        # singularity can leave the end effector far faster than any profile should start.
        detour = make_detour(
            config.detour_profile,
            p_ee,
            np.clip(ee_velocity, -config.v_top, config.v_top),
            np.clip(a0, -config.detour_a_max, config.detour_a_max),
            target.point,
            v_goal,
            config.v_top,
            config.detour_a_max,
            config.detour_j_max,
            dt,
        )
        state.detour = _Detour(reason, target, detour, row, _ends(obstacle_set, row), 0.0)

    def _follow_detour(self, p_ee, ee_velocity, goal, obstacles, obstacle_set, dt) -> str:
        """Advance the current detour; recompute it when its obstacle moved. Returns the mode."""
        config, state = self.config, self._state
        detour = state.detour
        row = detour.obstacle_row
        if row < len(obstacle_set):
            ends = _ends(obstacle_set, row)
            if any(moved_enough(old, new, config.target_move_threshold) for old, new in zip(detour.obstacle_ends, ends)):
                self._start_detour(detour.reason, row, p_ee, ee_velocity, goal, obstacles, obstacle_set, dt)
                detour = state.detour
        if detour.profile is None:  # goal_blocked: hold at the stand-off
            return "blocked"
        detour.elapsed += dt
        if detour.elapsed >= detour.profile.duration:
            state.detour = None
            self._monitor.reset()
            return "attract"
        return "detour"

    def _detour_velocity(self, p_ee) -> np.ndarray:
        """The detour's reference velocity plus feedback onto its reference position (m/s)."""
        detour = self._state.detour
        p_ref, v_ref, _ = detour.profile.sample(detour.elapsed)
        return v_ref + self.config.detour_tracking_gain * (p_ref - p_ee)

    # ------------------------------------------------------------------ stages
    # ------------------------------------------------------------------ stages
    def _goal(self, goal) -> Goal:
        """Interpret and validate ``goal`` (cached while the caller passes the same goal)."""
        state = self._state
        key = goal if isinstance(goal, pin.SE3) else np.asarray(goal)
        if state.goal is not None and _same_goal(key, state.goal_key):
            return state.goal
        parsed = self._parse_goal(goal)
        # A new goal starts a new slow-fast-slow motion: its start and zones are set by the next step.
        state.d0 = state.theta0 = state.d_zone = state.theta_zone = None
        state.detour = None
        state.joint_goal = False
        self._monitor.reset()
        if self._stall is not None:
            self._stall.reset()
        state.goal_key = key.copy() if isinstance(key, np.ndarray) else pin.SE3(key)
        state.goal = parsed
        return parsed

    def _parse_goal(self, goal) -> Goal:
        robot = self.robot
        if isinstance(goal, pin.SE3):
            pose = goal
        else:
            arr = as_finite_array("goal", goal)
            if arr.shape == (robot.nv,):
                outside = (arr < robot.q_lower) | (arr > robot.q_upper)
                if np.any(outside):
                    joints = [robot.joint_names[i] for i in np.flatnonzero(outside)]
                    raise InputError(f"goal: joint goal outside the joint limits at {joints}")
                pose = robot.ee_pose(arr)
                return Goal(pose.translation.copy(), pose.rotation.copy(), arr.copy())
            if arr.shape == (4, 4):
                rotation = arr[:3, :3]
                if not np.allclose(rotation.T @ rotation, np.eye(3), atol=1e-6) or np.linalg.det(rotation) < 0:
                    raise InputError("goal: the 4x4 pose's rotation block is not a rotation matrix")
                pose = pin.SE3(rotation, arr[:3, 3])
            elif arr.shape == (3,):
                self._check_reach(arr)
                return Goal(arr.copy(), None)
            else:
                raise InputError(
                    f"goal: expected {robot.nv} joint angles, a 4x4 pose, a pinocchio.SE3 or a 3-vector position, "
                    f"got shape {arr.shape}"
                )
        self._check_reach(pose.translation)
        return Goal(pose.translation.copy(), pose.rotation.copy())

    def _check_reach(self, position: np.ndarray) -> None:
        # The largest coordinate first: squaring 1e300 to take the norm would overflow.
        distance = float(np.max(np.abs(position)))
        if distance <= self._reach:
            distance = float(np.linalg.norm(position))
        if distance > self._reach:
            raise InputError(
                f"goal: position {np.round(position, 3).tolist()} is {distance:.3f} m from the base, "
                f"beyond the arm's reach of {self._reach:.3f} m"
            )

    def _position_attraction(self, p: np.ndarray, goal_p: np.ndarray) -> np.ndarray:
        """The chosen field's attraction velocity at end-effector position ``p`` (m/s), on the
        plan's start and acceleration zone."""
        if self.field == "improved":
            state = self._state
            return fields.attraction_velocity(p, goal_p, state.d0, self.config, zone=state.d_zone)
        return fields.traditional_attraction_velocity(p, goal_p, self.config)

    def _attraction(self, pose: pin.SE3, goal: Goal, mode: str) -> tuple[np.ndarray, np.ndarray | None]:
        """The attraction's end-effector twist (m/s, rad/s).

        When the goal is blocked the position attraction leads to the stand-off point instead.
        """
        state = self._state
        target = state.detour.target.point if mode == "blocked" else goal.position
        v_att = self._position_attraction(pose.translation, target)
        omega_att = None
        if goal.rotation is not None:
            omega_att = fields.orientation_velocity(pose.rotation, goal.rotation, state.theta0, self.config, state.theta_zone)
        return v_att, omega_att


def _ends(obstacle_set, row: int) -> np.ndarray:
    """The axis end points (2, 3) of obstacle ``row`` (m, world)."""
    return np.stack((obstacle_set.a[row], obstacle_set.b[row]))


def _obstacle_list(obstacles) -> list:
    """The caller's obstacles as a list, to append the tracked arm to."""
    if isinstance(obstacles, (str, bytes)):
        raise InputError(f"obstacles: expected a sequence of Sphere, Capsule or HumanArm, got {type(obstacles).__name__}")
    try:
        return list(obstacles)
    except TypeError:
        raise InputError(
            f"obstacles: expected a sequence of Sphere, Capsule or HumanArm, got {type(obstacles).__name__}"
        ) from None


def _check_now(now) -> float:
    if now is None:
        raise InputError("now: the planner has a tracker: pass this step's time (s, on the tracker's clock)")
    return as_time("now", now)


def _check_dt(dt) -> float:
    value = as_time("dt", dt)
    if not MIN_DT <= value <= MAX_DT:
        raise InputError(f"dt: expected a control period in [{MIN_DT:g}, {MAX_DT:g}] s, got {dt!r}")
    return value


def _same_goal(a, b) -> bool:
    if isinstance(a, pin.SE3) or isinstance(b, pin.SE3):
        return isinstance(a, pin.SE3) and isinstance(b, pin.SE3) and a.isApprox(b, 0.0)
    return isinstance(b, np.ndarray) and a.shape == b.shape and bool((a == b).all())


def _reach_bound(robot) -> float:
    """An upper bound on the end effector's distance from the base (m): the chain's link lengths."""
    model = robot.model
    lengths = sum(float(np.linalg.norm(model.jointPlacements[j].translation)) for j in range(1, model.njoints))
    frame = model.frames[robot.ee_frame_id]
    return lengths + float(np.linalg.norm(frame.placement.translation))
