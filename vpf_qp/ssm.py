"""Speed and separation monitoring (SSM) after ISO/TS 15066:2016, clause 5.5.4.

The robot may move only while the separation between it and the person is at least the
protective separation distance (Eq. 1 of 5.5.4.2.3, in its constant-speed form)

    S_p = S_h + S_r + S_s + C + Z_d + Z_r,
    S_h = v_h (T_r + T_s),   S_r = v_r T_r,   S_s = v_r^2 / (2 a_stop),

with v_h the person's speed towards the robot, v_r the robot's speed towards the person, T_r
the reaction time, T_s the stopping time, a_stop the robot's deceleration during the stop, C the
intrusion distance, Z_d and Z_r the position uncertainties of the person and of the robot.
:func:`speed_scale` gives the largest fraction of the robot's current speed that keeps the
measured separation at least S_p; at 0 the planner performs a controlled stop
(:func:`controlled_stop`, IEC 60204-1 stop category 2: power kept at standstill).

Lengths in metres, speeds in m/s, times in seconds, world frame. The per-cycle functions take
plain floats and use :mod:`math`, so they cost a few microseconds. docs/safety.md has the
derivations and the sources of the defaults.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass

import numpy as np

from .errors import ConfigError, InputError
from .qp import brake, stop_time
from .validation import as_finite_array, as_positive


@dataclass(frozen=True)
class SsmConfig:
    """The terms of the protective separation distance (frozen, validated: :class:`ConfigError`).

    * ``v_h_far`` (m/s, 1.6) and ``v_h_near`` (m/s, 2.0), ``near_distance`` (m, 0.5) -- the
      person's approach speed when it is not measured: ISO/TS 15066 5.5.4.2.3 refers to
      ISO 13855:2010, whose walking speed is 1.6 m/s and whose hand/arm speed is 2.0 m/s when the
      resulting distance is at most 0.5 m (ISO 13855 clause 6.2.3: compute with 2.0 m/s; when that
      exceeds 0.5 m compute with 1.6 m/s, but not below 0.5 m). Passing ``v_h=None`` applies
      that rule to S_p as a whole (see :func:`protective_distance`).
    * ``T_r`` (s, 0.22) -- reaction time, from the capture of the human data the decision uses to
      the start of braking: the tracker's ``timeout`` of 0.2 s (the oldest data the planner acts
      on before it declares the tracker stale; sensor latency included) + one 100 Hz control
      cycle 0.01 s (the command being held) + 0.01 s for the robot driver to apply a new command.
      Lower it only together with the tracker timeout. The control cycle in it is ``T_cycle``;
      the planner replaces that with its actual period (:func:`for_period`).
    * ``T_cycle`` (s, 0.01) -- the control period that ``T_r`` counts (one held command). A
      loop at ``dt`` holds each command ``dt``, not 0.01 s: the planner's S_p uses the reaction
      time ``T_r - T_cycle + dt`` (:func:`reaction_time`), so a 50 Hz loop gets 0.23 s without
      anyone editing ``T_r``. Must not exceed ``T_r``.
    * ``T_s`` (s or None, None) -- stopping time. None: the stopping time of the constant
      deceleration that gives S_s, ``v_r / a_stop`` (exact for :func:`controlled_stop`); a
      number: a fixed, measured stopping time (ISO 10218-1 Annex B), used as is in S_h.
    * ``C`` (m, 0.0) -- intrusion distance (ISO 13855): how far a body part can reach past the
      detection before it is detected. 0 when the tracked envelope covers every body part near
      the robot: the skeleton joints with the capsule radii of :class:`~vpf_qp.HumanArm` and the
      hand capsule ending at the finger tips (``hand_tip`` tracked). Without the tip the fingers
      reach about 0.05 m beyond the hand capsule; body parts the tracker does not follow (the
      other arm, head, torso) need obstacles of their own or a C that covers them.
    * ``Z_d`` (m, 0.05) -- position uncertainty of the person: a Kinect-class skeleton's joint
      estimates are off by a few centimetres beyond their 1-2 cm jitter (the joint centres are
      inferred inside the body from a depth silhouette; worst at the wrist and hand).
    * ``Z_r`` (m, 0.01) -- position uncertainty of the robot: kinematic-model error and the
      fit of its link capsules, for an arm whose repeatability is well below a millimetre.
    """

    v_h_far: float = 1.6
    v_h_near: float = 2.0
    near_distance: float = 0.5
    T_r: float = 0.22
    T_s: float | None = None
    T_cycle: float = 0.01
    C: float = 0.0
    Z_d: float = 0.05
    Z_r: float = 0.01

    def __post_init__(self) -> None:
        names = ["v_h_far", "v_h_near", "near_distance", "T_r", "T_cycle", "C", "Z_d", "Z_r"]
        if self.T_s is not None:
            names.append("T_s")
        for name in names:
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
                raise ConfigError(f"SsmConfig.{name}: expected a finite number >= 0, got {value!r}")
        if self.T_cycle > self.T_r:
            raise ConfigError(
                f"SsmConfig: T_cycle ({self.T_cycle}) must not exceed T_r ({self.T_r}): T_r counts one control cycle"
            )
        if self.v_h_near < self.v_h_far:
            raise ConfigError(
                f"SsmConfig: v_h_near ({self.v_h_near}) must be at least v_h_far ({self.v_h_far}): "
                "ISO 13855's near-range speed is the faster one"
            )


def reaction_time(config: SsmConfig, dt: float) -> float:
    """The reaction time (s) of a loop whose commands are held ``dt`` s: ``T_r`` with its
    ``T_cycle`` replaced by ``dt``."""
    _check_config(config)
    return config.T_r - config.T_cycle + as_positive("dt", dt)


@functools.lru_cache(maxsize=16)
def for_period(config: SsmConfig, dt: float) -> SsmConfig:
    """``config`` as it applies to a loop at period ``dt`` (s): ``T_r`` = :func:`reaction_time`,
    ``T_cycle`` = ``dt`` (so applying it twice changes nothing). Cached: a control loop calls it
    every step with the same two arguments."""
    if dt == config.T_cycle:
        return config
    return dataclasses.replace(config, T_r=reaction_time(config, dt), T_cycle=float(dt))


def check_timeout(config: SsmConfig, timeout: float) -> None:
    """Refuse (:class:`ConfigError`) a ``T_r`` that does not cover a tracker ``timeout`` (s):
    the planner acts on data up to ``timeout`` old, so the reaction time, less its control
    cycle, must be at least that."""
    if config.T_r - config.T_cycle < timeout - 1e-12:
        raise ConfigError(
            f"SsmConfig.T_r ({config.T_r}) less T_cycle ({config.T_cycle}) is below the tracker's timeout "
            f"({timeout} s): S_p would assume fresher data than the planner acts on"
        )


def human_speed(separation: float, config: SsmConfig) -> float:
    """The approach speed v_h (m/s) that ISO 13855's rule gives at ``separation`` (m).

    ``v_h_near`` below ``near_distance``, ``v_h_far`` at or beyond it. Requiring
    ``separation >= S_p`` with this speed is the same as requiring it with ISO 13855's rule
    applied to S_p (docs/safety.md, "the 0.5 m switch").
    """
    return config.v_h_near if separation < config.near_distance else config.v_h_far


def _number(name: str, value, kind: str = "non_negative") -> float:
    """A float checked to be ``"non_negative"`` and finite, ``"finite"``, or ``"positive_or_inf"``."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name}: expected a number, got {value!r}") from None
    if kind == "positive_or_inf":
        if not x > 0:  # also catches NaN
            raise InputError(f"{name}: expected a number > 0 (inf allowed), got {value!r}")
    elif not math.isfinite(x) or (kind == "non_negative" and x < 0):
        raise InputError(f"{name}: expected a finite number{' >= 0' if kind == 'non_negative' else ''}, got {value!r}")
    return x


def _check_config(config) -> None:
    if not isinstance(config, SsmConfig):
        raise InputError(f"config: expected an SsmConfig, got {type(config).__name__}")


def _coefficients(v_h: float, v_r: float, config: SsmConfig, a_stop: float) -> tuple[float, float, float]:
    """S_p at the robot speed ``s * v_r`` as ``A s^2 + B s + C0`` (m)."""
    inv_a = 0.0 if math.isinf(a_stop) else 1.0 / a_stop
    quadratic = 0.5 * v_r * v_r * inv_a  # S_s
    linear = v_r * config.T_r  # S_r
    constant = v_h * config.T_r + config.C + config.Z_d + config.Z_r
    if config.T_s is None:
        linear += v_h * v_r * inv_a  # v_h T_s with T_s = v_r / a_stop
    else:
        constant += v_h * config.T_s
    return quadratic, linear, constant


def protective_distance(v_h: float | None, v_r: float, config: SsmConfig, a_stop: float) -> float:
    """The protective separation distance S_p (m) of ISO/TS 15066 5.5.4.2.3.

    ``v_h`` the person's speed towards the robot (m/s), or None for ISO 13855's rule: S_p with
    ``v_h_near``; when that exceeds ``near_distance``, S_p with ``v_h_far`` but at least
    ``near_distance``. ``v_r`` >= 0 the robot's speed towards the person (m/s; the speed of the
    closest point is the conservative choice, see :func:`point_braking`). ``a_stop`` > 0 the
    deceleration of the stop (m/s^2; inf when the point does not move during the stop).
    """
    _check_config(config)
    v_r = _number("v_r", v_r)
    a_stop = _number("a_stop", a_stop, "positive_or_inf")
    if v_h is not None:
        return math.fsum(_coefficients(_number("v_h", v_h), v_r, config, a_stop))
    near = math.fsum(_coefficients(config.v_h_near, v_r, config, a_stop))
    if near <= config.near_distance:
        return near
    return max(math.fsum(_coefficients(config.v_h_far, v_r, config, a_stop)), config.near_distance)


def speed_scale(
    separation: float, v_r: float, v_h: float | None, config: SsmConfig, a_stop: float
) -> tuple[float, float]:
    """The largest scale s in [0, 1] of the robot's speed with ``separation >= S_p(s v_r)``.

    Returns ``(s, S_p(s v_r))`` (m). S_p is quadratic in the robot speed (S_r and, with a
    derived T_s, the human's travel during the stop are linear, S_s quadratic), so s is the
    positive root of ``A s^2 + B s + C0 = separation``. 1 when the current speed is
    admissible; 0 when ``separation`` is below C0, the distance a stopped robot still needs:
    the planner must then perform a controlled stop. ``separation`` (m) is the measured
    surface-to-surface distance between the robot and the person (negative when they overlap).
    ``v_h`` None applies ISO 13855's switch through :func:`human_speed`; the other arguments
    as :func:`protective_distance`.
    """
    _check_config(config)
    separation = _number("separation", separation, "finite")
    v_r = _number("v_r", v_r)
    a_stop = _number("a_stop", a_stop, "positive_or_inf")
    v_h = human_speed(separation, config) if v_h is None else _number("v_h", v_h)
    A, B, C0 = _coefficients(v_h, v_r, config, a_stop)
    if separation < C0:
        return 0.0, C0
    full = A + B + C0
    if separation >= full:
        return 1.0, full
    margin = separation - C0
    # The root in the form without cancellation; valid for A = 0 too (B > 0 here).
    s = 2.0 * margin / (B + math.sqrt(B * B + 4.0 * A * margin))
    return s, (A * s + B) * s + C0


def approach_limit(separation: np.ndarray, stop: float, config: SsmConfig) -> np.ndarray:
    """The fastest approach (m/s, >= 0) of each robot point towards the person that keeps its
    ``separation`` (m,) at least S_p, for a command whose controlled stop lasts ``stop`` s
    (:func:`~vpf_qp.qp.stop_time`).

    Under that stop a point approaching at ``v`` decelerates at ``v / stop``
    (:func:`point_braking`), so S_s = ``v stop / 2``, T_s = ``stop`` (or the configured ``T_s``)
    and S_p is linear in ``v``: ``v_h (T_r + T_s) + v (T_r + stop / 2) + C + Z_d + Z_r``, with
    ``v_h`` by ISO 13855's switch at each separation (:func:`human_speed`). 0 where even a point
    at rest is inside S_p: there the point may only hold or withdraw. Vectorised for the per-step
    check of every robot-person pair; ``config`` as it applies to the loop's period
    (:func:`for_period`).
    """
    v_h = np.where(separation < config.near_distance, config.v_h_near, config.v_h_far)
    t_s = stop if config.T_s is None else config.T_s
    at_rest = v_h * (config.T_r + t_s) + (config.C + config.Z_d + config.Z_r)
    return np.maximum(separation - at_rest, 0.0) / (config.T_r + 0.5 * stop)


def point_braking(J_point, dq, ddq_max, *, check: bool = True) -> tuple[float, float]:
    """Speed (m/s) and stopping deceleration (m/s^2) of a robot point under :func:`controlled_stop`.

    ``J_point`` (3, nv) the point's translational Jacobian (world, m/s per rad/s), e.g. a row of
    ``Robot.point_jacobians`` for the closest point; ``dq`` (nv,) the joint velocity (rad/s);
    ``ddq_max`` (nv,) or scalar joint acceleration limits (rad/s^2). ``check=False`` skips the
    validation for trusted arrays (``ddq_max`` then an (nv,) array).

    The controlled stop scales every joint velocity down together, each joint decelerating at
    most at its limit: it lasts ``T = max_i |dq_i| / ddq_max_i`` and, with the Jacobian held over
    the stop, the point decelerates uniformly along its current direction at
    ``a_stop = |J dq| / T``. So ``v_r^2 / (2 a_stop)`` is its stopping distance and
    ``v_r / a_stop = T`` the stopping time, for ``v_r = |J dq|``. ``a_stop`` does not depend on
    the magnitude of ``dq``, only on its direction: scaling ``dq`` by :func:`speed_scale`'s
    factor scales ``v_r`` and keeps ``a_stop``. Returns ``(0.0, inf)`` when the point is at
    rest. A bound from the Jacobian and the limits alone does not exist: with joints moving
    against each other the point can be slow while the stop is long.
    """
    if check:
        J_point = as_finite_array("J_point", J_point, (3, -1))
        dq = as_finite_array("dq", dq, (J_point.shape[1],))
        ddq_max = _limits(ddq_max, dq.size)
    v = J_point @ dq
    speed = math.sqrt(float(v @ v))
    if speed == 0.0:
        return 0.0, math.inf
    return speed, speed / stop_time(dq, ddq_max)


def controlled_stop(dq_prev, ddq_max, dt: float) -> np.ndarray:
    """One control step (``dt`` s) of the controlled stop, for any caller: validates its
    arguments, then :func:`vpf_qp.qp.brake` (the planner's own brake). ``dq_prev`` is scaled
    towards rest.

    Every joint velocity is multiplied by ``max(0, 1 - dt / T)``, ``T = max_i |dq_i| / ddq_max_i``
    the time the most loaded joint needs to stop, so no joint exceeds its acceleration limit and
    the joint-space direction is kept: the arm stops along the path it was following, in time
    T. This is the stop :func:`point_braking` bounds; braking each joint at its own limit
    instead is faster per joint but can make a point travel farther than that bound.
    """
    dq_prev = as_finite_array("dq_prev", dq_prev, (-1,))
    return brake(dq_prev, _limits(ddq_max, dq_prev.size), as_positive("dt", dt))


def _limits(ddq_max, nv: int) -> np.ndarray:
    """Joint acceleration limits as an (nv,) array > 0 (rad/s^2), from a scalar or a vector."""
    ddq = as_finite_array("ddq_max", ddq_max)
    if ddq.ndim == 0:
        ddq = np.full(nv, float(ddq))
    elif ddq.shape != (nv,):
        raise InputError(f"ddq_max: expected a scalar or shape ({nv},), got {ddq.shape}")
    if np.any(ddq <= 0):
        raise InputError(f"ddq_max: expected joint acceleration limits > 0, got {ddq_max!r}")
    return ddq
