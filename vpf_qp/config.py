"""Planner parameters: the paper's, with its defaults, and the QP layer's own.

All lengths are metres, times seconds, angles radians. A :class:`PlannerConfig` is frozen and
validated on construction; derive a variant with :meth:`PlannerConfig.replace`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from .errors import ConfigError

AttractionSplit = Literal["euclidean", "l1"]
DetourProfile = Literal["ruckig", "quintic"]

#: The escape look-ahead's horizon (s) screened on the safety suite: what
#: ``PlannerConfig(escape_horizon=ESCAPE_HORIZON)`` turns it on with (off by default).
ESCAPE_HORIZON = 1.2
#: The SSM hold's screened weight: ``PlannerConfig(w_ssm_hold=SSM_HOLD_WEIGHT)`` makes QP
#: backends with SSM hold the arm's points from closing on a person inside S_p (off by default).
SSM_HOLD_WEIGHT = 1000.0


def _is_number(value) -> bool:
    """A real number, and not a bool (``True`` would pass as 1 m or 1 rad/s^2 silently)."""
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))


@dataclass(frozen=True)
class PlannerConfig:
    """Every parameter of the planner.

    Paper parameters (section 3.1, Eq. 1-3):

    * ``d_max`` -- radius of the maximum-attraction boundary (m). The plateau speed is
      ``alpha * d_max``.
    * ``d_1`` -- distance to the goal where the sine deceleration starts (m), ``d_1 < d_max``.
    * ``alpha`` -- attraction intensity (1/s); top Cartesian speed ``alpha * d_max`` (m/s).
    * ``beta`` -- repulsion intensity (m^3/s): Eq. 3's magnitude is ``beta / d^2`` inside ``d_s``.
      The paper does not print its value; 1e-3 gives 0.1 m/s at ``d_s`` = 0.10 m, twice the
      attraction plateau, so that repulsion wins inside the repulsion zone.
    * ``d_f`` -- outer radius of the repulsive field, where the buffer zone begins (m).
    * ``d_s`` -- radius of the full-repulsion zone (m), ``d_s < d_f``.
    * ``r_s`` -- extra radius beyond the field for the virtual target's outer sphere (m).
    * ``lookahead_steps`` -- the paper's three-step look-ahead.

    Choices the paper leaves open (see docs/fields.md and docs/qp.md):

    * ``start_speed_floor`` -- Eq. 2 is zero at the start distance ``d_0``, so an arm at rest
      would never leave. The acceleration-zone sine is floored at this fraction of the plateau
      speed. A floor keeps the field a function of the state alone (a time ramp would need a
      clock that every re-plan must reset); 0.05 gives a 2.6 mm/s start, a step far below one
      control cycle's acceleration budget.
    * ``d_acc_min`` -- shortest acceleration zone (m). When ``d_0 - d_max`` is shorter (or
      negative, ``d_0 < d_max``) the acceleration zone is ``[d_0, d_0 - d_acc_min]`` and the
      speed is the smaller of the acceleration and deceleration sines, so it stays continuous
      and never exceeds the plateau.
    * ``attraction_split`` -- ``"euclidean"`` (default) gives the profile's speed as the
      Euclidean norm of the velocity; ``"l1"`` is Eq. 1 literally (components proportional to
      |v_x|:|v_y|:|v_z| summing to the speed), which is slower off the axes by up to sqrt(3).
    * ``theta_max``, ``theta_1``, ``alpha_rot`` -- the same slow-fast-slow profile on the
      rotation angle to the goal orientation (rad, rad, 1/s); top angular speed
      ``alpha_rot * theta_max`` (rad/s).
    * ``v_rep_max`` -- cap on the repulsive speed (m/s): Eq. 3 grows as 1/d^2 without bound.
    * ``pinv_cutoff`` -- singular-value cut-off of the ``"pinv"`` backend (Eq. 4's SVD
      pseudo-inverse), in the Jacobian's units (m/rad for translational rows): singular values
      at or below it are dropped, a truncated SVD. The paper says only "SVD" and no threshold.
      Default 1e-6: numerical rank only, the Moore-Penrose inverse as numpy's would give it,
      so the pseudo-inverse's gain ``1/s`` reaches 1e6 near a singularity (the Mico2 of the
      ``oscillation`` scenario passes one with ``s_min`` = 0.002 m/rad and gets 6-12 rad/s
      kicks). 0.01 m/rad bounds the gain at 100 rad/m (a 0.05 m/s request asks at most
      5 rad/s of one singular direction) and is what ``benchmarks/table1.py``'s "tsvd"
      rows use; see docs/table1.md for what it changes. Has no effect on other backends.

    QP layer:

    * ``d_safe`` -- hard minimum link-to-obstacle surface distance (m).
    * ``d_influence`` -- distance below which a (link, obstacle) pair adds a damper row (m).
    * ``damper_gain`` -- xi (m/s): allowed approach speed at ``d_influence``, falling linearly
      to zero at ``d_safe``.
    * ``ddq_max`` -- joint acceleration limits (rad/s^2), scalar or per joint.
    * ``retreat_derate`` -- share [0, 1] of a pair's best-case retreat acceleration
      ``sum_j |n^T J_j| ddq_max_j`` (m/s^2) that the braking-distance bound of
      :class:`~vpf_qp.limits.LinkDistanceLimit` counts on: the closing speed of a pair must stay
      below ``sqrt(2 a_r (d - d_safe))``, so a fast approaching obstacle makes the arm retreat
      before ``d_influence``. 0.5: the best case has every joint at its limit for that one
      point, while other rows, the velocity limits and the Jacobian turning during the retreat
      take part of it. 0 turns the bound off (the damper alone, as before).
    * ``retreat_demand`` -- share (0, 1] of the same best-case retreat acceleration that a pair's
      row asks the retreat to gain per second once the approach is too fast for the bound to be
      met (the person faster than the arm): the retreat rate must grow by ``demand x best x dt``
      a step. None (the default): ``retreat_derate``, the acceleration the bound counted on. 1.0
      asks for every joint at its limit for that point in such an emergency, while the bound
      still starts the retreat from the derated share. Not the default: on 2,000 random
      scenarios it saved 10 breaches and made 3, and cost 4 % of the arrivals
      (docs/safety_results.md, "Knobs screened on the detection-rule breaches").
    * ``retreat_min_acceleration`` -- (m/s^2) a pair whose derated retreat acceleration is
      below this gets no braking-distance bound (the damper alone): a point near the base that
      hardly moves. 0.1: such a point gains under 1 cm of retreat (a_r T^2 / 2) in the 0.4 s a
      2 m/s hand needs to cross ``predictive_reach``, and chasing it swings the rest of the arm at
      its limits, set off even by the tracker's velocity noise on a person standing still.
    * ``predictive_reach`` -- surface distance (m) up to which pairs with a *moving* obstacle are
      examined for that bound (static obstacles keep ``max(d_influence, d_f)``). 0.8 m: every
      pair costs a closest-point Jacobian, and within 0.8 m of a person SSM has already slowed
      the task (its S_p at 2 m/s is 0.5 m and more); a 2 m/s hand needs 0.4 s to cross it, in
      which the bound has the arm retreating.
    * ``w_yield`` -- weight of the yield term of the QP cost (same scale as ``w_repulsion``; 0
      turns it off): for each moving obstacle that closes on the arm within
      ``predictive_reach``, the arm point it comes at (:func:`~vpf_qp.fields.yield_pairs`) is
      asked to retreat along the normal at the obstacle's closing speed ``n^T v_obs`` (m/s), a
      cost ``w_yield (n^T J_p dq - n^T v_obs)^2``. The hard rows act only once the tracked
      closing speed exceeds what the arm can still cancel; the tracked speed of a reaching hand
      lags the true one by about 0.1 s (latency and filter), so by then the hand is 5-15 cm
      closer than tracked and the arm, from rest at 2 rad/s^2, cannot catch up. Yielding from
      the first centimetres per second of approach keeps the arm's retreat speed near the
      hand's while the hand is still far. 1.0: as strong as the repulsion. It also acts on the
      tracker's velocity noise on a person standing near the arm (0.1-0.5 m/s), which pushes
      the arm away and costs arrivals (docs/safety_results.md). A larger weight is a larger
      margin: on 2,000 random scenarios 2 and 3 each took 9 of 68 breaches off and cost 7.5 %
      and 11 % of the arrivals. A weight that grows with the closing speed or the time to
      ``d_safe`` saved 2-4 of 224 screened breaches: a reach's tracked speed grows too late
      (docs/safety_results.md, "The yield margin"). QP backends only.
    * ``yield_horizon`` -- s: the yield term acts only on approaches that would bring a pair to
      ``d_safe`` within this time at the obstacle's present closing speed
      (``d - d_safe < yield_horizon * n^T v_obs``). Without it the arm gave way to every slow
      drift in reach: in the paper's ``human_arm`` scenario (a hand closing at 0.05 m/s from
      0.4 m, 7 s from ``d_safe``) it backed off for 8 s and timed out. Measured on the safety
      suite's 400 scenarios (docs/safety_results.md): 5 s keeps its collisions and breaches
      (13 and 22 in 336 survivable, against 15 and 22 with no horizon) and the paper's scenario
      arrives; 2 s gives 19 and 33. A horizon above 7 s would lose ``human_arm`` again.
    * ``yield_uncertainty`` -- m/s: the standard deviation of a moving obstacle's tracked closing
      speed. The yield term (and its horizon test) then uses the expected positive part of the
      closing speed under that error (:func:`~vpf_qp.fields.expected_closing_speed`) instead of
      the tracked speed: a stated margin against a person standing near the arm, who may set
      off, that does not jitter with the tracker's noise. Only the planner's own tracked arm gets
      it: obstacles passed to ``step`` keep their given velocities. 0.3 m/s, about the velocity
      noise per coordinate of a one-model tracker of q = 10 (0.13 m/s for q = 1), the margin
      that filter's jitter gave: on 400 safety-suite
      scenarios, with the default quiet tracker, breaches went from 10 to 4 with the arrivals
      unchanged (docs/safety.md, "Two models"). 0: the tracked speed as is.
    * ``w_ssm_hold`` -- with SSM on, QP backends: the weight of the SSM hold (0, the default,
      turns it off; ``SSM_HOLD_WEIGHT``, 1000, is the screened value). The task scale slows the
      task only; the yield term, the repulsion and the rows' retreat still move the arm inside
      the protective separation distance, and a retreat of one point can bring another closer to
      the person. With the hold, every robot-person pair whose approach under the answer exceeds
      the fastest whose S_p its distance allows (:func:`~vpf_qp.ssm.approach_limit`; 0 inside a
      stopped robot's S_p) is pulled down to it by a cost ``w_ssm_hold (n^T J_p dq + v)^2`` and
      the QP solved again (``StepInfo.ssm_held_links``). The arm then stands rather than evades,
      as ISO/TS 15066's SSM has it. Off by default because standing costs the distance the
      evasion keeps: on 500 full-length safety-suite scenarios, QP + SSM closed on the true arm
      inside S_p in 4,007 ticks instead of 26,198, but breached ``d_safe`` in 12 runs with an
      escape instead of 6 and arrived in 192 instead of 201 (docs/safety_results.md).
    * ``stale_approach_speed`` -- m/s: while the tracker is stale (a protective stop) the task
      is halted and the arm brakes to rest, unless the person's last tracked arm sets distance
      rows or repulsion, or has a yield term closing faster than this (its raw tracked closing
      speed): then the QP's answer keeps evading it. A hand last seen reaching keeps moving while
      frames are lost, and an arm braked in its path is struck (safety suite: ur5 279, jaco2 477,
      docs/safety_results.md). 0.1 m/s: above the 0.08 m/s jitter of a person standing still
      (``TrackerConfig.acceleration_noise``), whom a protective stop should not flee.
    * ``escape_horizon`` -- s: the escape look-ahead (:mod:`vpf_qp.escape`; QP backends, with a
      moving obstacle in ``predictive_reach``, not while the tracker is stale). Each QP answer
      is played forward, held a step and then braked to rest, against the obstacles in reach
      moving on at their present velocities; if that comes within ``d_safe`` over the horizon, a
      sampled search looks for a command sequence that does not, and the QP tracks its next
      command under the same rows and bounds (mode ``"escape"``). The distance rows bound the
      closing speed along each pair's normal only, and a hand that keeps reaching along that
      line catches an arm retreating along it; the escape may go sideways first. 0 (the
      default) turns it off; ``ESCAPE_HORIZON`` (1.2 s) is the screened value: on the screen of
      the safety suite's breaches it saved more than 0.8 s (5 of 89 against 2) and as many
      arrivals. Off by default because on 3,000 scenarios run with and without it at one
      commit neither breaches (99 against 95) nor arrivals (45 runs arrive only with it, 38
      only without) moved beyond their noise, while the runs took 23 % longer
      (docs/safety_results.md). With ``escape_clearance`` (since), weighed over the run's
      strata, its saving in breaches still cannot be told from zero, while it costs about
      1.8 % of the arrivals.
    * ``escape_commit`` -- s: with the escape look-ahead on, how long the arm keeps to the last
      escape found when a later step's search finds none. A tracked hand speeds up over a reach
      (the filter lags it), so the prediction turns worse mid-retreat, and dropping the retreat
      for the fields' answer then gives up the ground it gained. 0 (the default): no commitment.
      With the look-ahead at 1.2 s, 1.2 s saved 74 of the 591 breaches of the safety suite's
      breaching runs (net) and made about 44 in its 602 near misses (docs/safety_results.md).
    * ``escape_clearance`` -- m (0.05): with the escape look-ahead on, the predicted margin over
      ``d_safe`` that the search seeks in an escape: among escapes, one that reaches it wins (the
      least joint travel first), and below it the widest wins. The prediction (constant velocity)
      lags a hand that speeds up, so the escape that only just clears it is caught. Against the
      least travel among all escapes (0), 0.05 m saved 44 breaches and made 18 on the safety
      suite's screened, held-out, near-miss and random runs, for 5 arrivals in 1,617 runs
      (docs/safety_results.md, "The widest escape, up to a clearance").
    * ``escape_period`` -- s (0.04): the roll-outs' tick. Coarser than a control period: the
      roll-outs model the next horizon, they are not the command.
    * ``escape_samples``, ``escape_rounds`` -- sequences per round (64) and rounds (3) of the
      search, which stops at the first round that finds an escape.
    * ``position_limit_gain`` -- fraction (0, 1] of the distance to a joint limit that one step
      may cover.
    * ``w_*`` -- cost weights (dimensionless relative weights; see docs/qp.md).
    * ``slack_weight`` -- penalty on the distance-row slack used only when the hard problem is
      infeasible.
    * ``slack_distance_power`` -- >= 0 (2): with the rows relaxed, weigh each row's slack by
      ``(max(d_safe, 5 mm) / max(d, 5 mm))^p`` for its pair at ``d`` m
      (:func:`vpf_qp.qp.distance_slack_weights`), so that the nearest pairs give way last. 0
      gives every row ``slack_weight``, the planner of the safety suite's full run. 2: on its
      327 arm-closing breaches 58 breaches saved and none new, on 2,000 of its scenarios about
      as many breaches and arrivals as 0; 4 saved more on the default backend, but proxsuite
      and quadprog then failed the check on 5-9 % of the relaxed ticks and braked
      (docs/safety_results.md).

    Oscillation handling (section 2.3):

    * ``repulsion_appearances`` -- number of separate appearances of the repulsive velocity in
      the look-ahead window that confirms an oscillation (the paper: twice).
    * ``oscillation_window`` -- how many past steps, besides the look-ahead, are searched.
    * ``oscillation_hysteresis`` -- how far beyond ``d_f`` (m) the arm must get to count as
      having left the field, so that grazing its edge is not an oscillation. 2 cm: the noise
      of a skeleton tracker's joint positions (1-2 cm for a Kinect), which would otherwise make
      every pass along the field's edge look like an oscillation. The paper's own test has no
      hysteresis, and 2 cm also hides the traditional field's chatter on noise-free
      obstacles (exits of 0-4 mm on the ``oscillation`` scenario; 1 mm lets the virtual target
      cure it, see docs/table1.md): for geometric obstacles a few millimetres is the paper's
      reading, for a tracked person the tracker's noise.
    * ``stagnation_ratio``, ``stagnation_steps`` -- the arm is stuck in a local minimum when,
      over this many consecutive steps inside the field and away from the goal, it has come
      closer to the goal at less than this fraction of the speed the attraction asked for.
    * ``stall_time`` -- s (1.5; inf turns it off): with a joint goal (QP backends), the
      attraction has stalled when over this long, with no distance row, repulsion or yield term
      acting and the task not stopped, the end effector has come closer to the goal at less than
      ``stagnation_ratio`` of what the attraction asked, in position and in orientation
      (:mod:`vpf_qp.stall`). A 6-joint arm with a joint at its limit or a singular wrist settles
      there a few centimetres from the goal pose. The planner then tracks the joint goal in
      joint space instead (mode ``"joint_goal"``) until it arrives. 1.5 s: the slowest normal
      progress, the attraction's final convergence, covers more than 20 % of what it asks in
      well under that.
    * ``joint_goal_gain`` (1/s, 2.0), ``joint_goal_speed`` (rad/s, 0.5), ``w_joint_goal`` (1.0)
      -- the joint-space reference of that recovery, ``joint_goal_gain`` times the joint error,
      scaled as a whole so that no joint is asked more than ``joint_goal_speed``, and the weight
      of its cost term, which replaces the end-effector twist's. SSM scales it as it scales the
      twist. At 2/s the last 0.5 rad take about 2 s.
    * ``detour_profile`` -- ``"ruckig"`` (jerk-limited, default) or ``"quintic"`` (the paper's).
    * ``detour_a_max``, ``detour_j_max`` -- Cartesian acceleration (m/s^2) and jerk (m/s^3)
      limits of the detour.
    * ``target_move_threshold`` -- obstacle motion (m) that triggers a new virtual target.
    * ``detour_tracking_gain`` -- feedback gain (1/s) pulling the end effector onto the detour's
      reference position, added to the reference velocity.
    * ``goal_tolerance``, ``goal_rot_tolerance`` -- arrival tolerances (m, rad).
    * ``time_budget`` -- wall time (s) a step may take (e.g. the control period); a step that
      takes longer still returns its checked command, flagged ``"overrun"`` in
      ``StepInfo.faults``. None: no budget.
    """

    # --- the paper ---
    d_max: float = 0.35
    d_1: float = 0.15
    alpha: float = 0.15
    beta: float = 1e-3
    d_f: float = 0.15
    d_s: float = 0.10
    r_s: float = 0.05
    lookahead_steps: int = 3
    # --- choices the paper leaves open ---
    start_speed_floor: float = 0.05
    d_acc_min: float = 0.05
    attraction_split: AttractionSplit = "euclidean"
    theta_max: float = 1.0
    theta_1: float = 0.4
    alpha_rot: float = 0.15
    v_rep_max: float = 0.5
    pinv_cutoff: float = 1e-6
    # --- QP layer ---
    d_safe: float = 0.05
    d_influence: float = 0.20
    damper_gain: float = 0.15
    ddq_max: float | tuple[float, ...] = 2.0
    retreat_derate: float = 0.5
    retreat_demand: float | None = None
    retreat_min_acceleration: float = 0.1
    predictive_reach: float = 0.8
    position_limit_gain: float = 0.5
    w_position: float = 1.0
    w_orientation: float = 0.05
    w_repulsion: float = 1.0
    w_yield: float = 1.0
    w_ssm_hold: float = 0.0
    yield_horizon: float = 5.0
    yield_uncertainty: float = 0.3
    stale_approach_speed: float = 0.1
    escape_horizon: float = 0.0
    escape_period: float = 0.04
    escape_commit: float = 0.0
    escape_clearance: float = 0.05
    escape_samples: int = 64
    escape_rounds: int = 3
    w_damping: float = 1e-4
    w_smoothness: float = 1e-3
    w_posture: float = 1e-4
    slack_weight: float = 1e4
    slack_distance_power: float = 2.0
    # --- oscillation handling ---
    repulsion_appearances: int = 2
    oscillation_window: int = 20
    oscillation_hysteresis: float = 0.02
    stagnation_ratio: float = 0.2
    stagnation_steps: int = 25
    stall_time: float = 1.5
    joint_goal_gain: float = 2.0
    joint_goal_speed: float = 0.5
    w_joint_goal: float = 1.0
    detour_profile: DetourProfile = "ruckig"
    detour_a_max: float = 0.2
    detour_j_max: float = 1.0
    target_move_threshold: float = 0.02
    detour_tracking_gain: float = 2.0
    goal_tolerance: float = 5e-3
    goal_rot_tolerance: float = 0.02
    time_budget: float | None = None

    def __post_init__(self) -> None:
        positive = (
            "d_max d_1 alpha beta d_f d_s r_s d_acc_min theta_max theta_1 alpha_rot v_rep_max pinv_cutoff "
            "d_influence predictive_reach yield_horizon escape_period damper_gain position_limit_gain slack_weight stagnation_ratio "
            "joint_goal_gain joint_goal_speed w_joint_goal "
            "oscillation_hysteresis detour_a_max detour_j_max target_move_threshold detour_tracking_gain goal_tolerance goal_rot_tolerance"
        ).split()
        for name in positive:
            value = getattr(self, name)
            if not _is_number(value) or not math.isfinite(value) or value <= 0:
                raise ConfigError(f"PlannerConfig.{name}: expected a finite number > 0, got {value!r}")
        non_negative = "yield_uncertainty stale_approach_speed escape_horizon escape_commit escape_clearance slack_distance_power d_safe retreat_derate retreat_min_acceleration start_speed_floor w_position w_orientation w_repulsion w_yield w_ssm_hold w_damping w_smoothness w_posture".split()
        for name in non_negative:
            value = getattr(self, name)
            if not _is_number(value) or not math.isfinite(value) or value < 0:
                raise ConfigError(f"PlannerConfig.{name}: expected a finite number >= 0, got {value!r}")
        for name in ("lookahead_steps", "repulsion_appearances", "oscillation_window", "stagnation_steps", "escape_samples", "escape_rounds"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ConfigError(f"PlannerConfig.{name}: expected an integer >= 1, got {value!r}")
        if not _is_number(self.stall_time) or not self.stall_time > 0:
            raise ConfigError(f"PlannerConfig.stall_time: expected a number > 0 (s, inf turns it off), got {self.stall_time!r}")
        if self.time_budget is not None and (
            not _is_number(self.time_budget) or not math.isfinite(self.time_budget) or self.time_budget <= 0
        ):
            raise ConfigError(f"PlannerConfig.time_budget: expected None or a finite number > 0 (s), got {self.time_budget!r}")
        if self.retreat_demand is not None and (
            not _is_number(self.retreat_demand) or not 0.0 < self.retreat_demand <= 1.0
        ):
            raise ConfigError(
                f"PlannerConfig.retreat_demand: expected None or a number in (0, 1] (a share of the retreat acceleration), "
                f"got {self.retreat_demand!r}"
            )
        checks = [
            (self.d_s < self.d_f, f"d_s ({self.d_s}) must be smaller than d_f ({self.d_f})"),
            (self.d_1 < self.d_max, f"d_1 ({self.d_1}) must be smaller than d_max ({self.d_max})"),
            (self.theta_1 < self.theta_max, f"theta_1 ({self.theta_1}) must be smaller than theta_max ({self.theta_max})"),
            (self.d_safe < self.d_influence, f"d_safe ({self.d_safe}) must be smaller than d_influence ({self.d_influence})"),
            (self.start_speed_floor < 1.0, f"start_speed_floor ({self.start_speed_floor}) must be below 1 (a fraction of the plateau speed)"),
            (self.retreat_derate <= 1.0, f"retreat_derate ({self.retreat_derate}) must be in [0, 1]: a share of the retreat acceleration"),
            (self.position_limit_gain <= 1.0, f"position_limit_gain ({self.position_limit_gain}) must be in (0, 1]"),
            (self.attraction_split in ("euclidean", "l1"), f"attraction_split must be 'euclidean' or 'l1', got {self.attraction_split!r}"),
            (self.detour_profile in ("ruckig", "quintic"), f"detour_profile must be 'ruckig' or 'quintic', got {self.detour_profile!r}"),
            (self.w_position > 0 or self.w_orientation > 0, "w_position and w_orientation cannot both be 0: the attraction would have no effect"),
        ]
        for ok, message in checks:
            if not ok:
                raise ConfigError(f"PlannerConfig: {message}")
        entries = self.ddq_max if isinstance(self.ddq_max, (list, tuple, np.ndarray)) else [self.ddq_max]
        if len(entries) == 0 or not all(_is_number(x) for x in entries):
            raise ConfigError(f"PlannerConfig.ddq_max: expected a number > 0 or a non-empty list of them, got {self.ddq_max!r}")
        ddq = np.asarray(entries, dtype=float)
        if ddq.ndim != 1 or not np.all(np.isfinite(ddq)) or np.any(ddq <= 0):
            raise ConfigError(f"PlannerConfig.ddq_max: expected a finite number > 0 or a list of them, got {self.ddq_max!r}")
        if isinstance(self.ddq_max, (list, np.ndarray)):
            object.__setattr__(self, "ddq_max", tuple(float(x) for x in ddq))

    @property
    def v_top(self) -> float:
        """Plateau speed of the attraction, ``alpha * d_max`` (m/s)."""
        return self.alpha * self.d_max

    @property
    def omega_top(self) -> float:
        """Plateau angular speed of the orientation attraction, ``alpha_rot * theta_max`` (rad/s)."""
        return self.alpha_rot * self.theta_max

    def ddq_limits(self, nv: int) -> np.ndarray:
        """Joint acceleration limits as an nv array (rad/s^2)."""
        ddq = np.atleast_1d(np.asarray(self.ddq_max, dtype=float))
        if ddq.size == 1:
            return np.full(nv, ddq[0])
        if ddq.size != nv:
            raise ConfigError(f"PlannerConfig.ddq_max: has {ddq.size} entries, the robot has {nv} joints")
        return ddq.copy()

    def replace(self, **changes) -> "PlannerConfig":
        """A copy with ``changes`` applied (and validated)."""
        unknown = set(changes) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            raise ConfigError(f"PlannerConfig: unknown parameter(s) {sorted(unknown)}")
        return dataclasses.replace(self, **changes)
