"""Velocity fields: the paper's improved attraction and repulsion (Eq. 1-3) and the traditional
VPF baseline it is compared with.

Every function is a pure function of floats/arrays and a :class:`~vpf_qp.config.PlannerConfig`.
Inputs are trusted (the planner validates at its boundary); the functions still return finite
values for any distance, including ``d = 0``, ``d < 0`` (penetration) and ``d = inf``. Frames:
positions and velocities are in the world frame (the robot base frame), m and m/s; angular
velocities are world-frame rotation vectors per second, rad/s. The formulas, and the choices
the paper leaves open, are in ``docs/fields.md``.

Attraction (Eq. 1-2, "slow-fast-slow") acts on the end-effector: :func:`attraction_speed`,
:func:`attraction_velocity`, and the same profile on the rotation angle,
:func:`orientation_speed`, :func:`orientation_velocity`. ``d0`` (``theta0``) is the distance
(angle) to the goal when the current plan started and ``zone`` the length of its acceleration
zone (:func:`position_zone`, :func:`orientation_zone`); the planner stores both and resets them
on every re-plan (new goal, or the virtual target of section 2.3 reached), and moves the start
out with the arm, keeping the zone, when the repulsion pushes the arm beyond it
(:func:`reanchor_start`).

Repulsion (Eq. 3, with the buffer zone ``(d_s, d_f]``): :func:`repulsion_speed`,
:func:`repulsive_velocity`. Yielding to a moving obstacle (not in the paper): :func:`yield_pairs`
picks, per obstacle that closes on the arm within ``predictive_reach``, the arm point it comes
at; the planner asks that point to retreat at the obstacle's closing speed.

Several obstacles (the paper's Figure 3: each obstacle acts on the arm's control point nearest
to it). :func:`combine_repulsion` implements the rule the planner uses:

1. For each obstacle, the link capsule nearest to it is found; the obstacle's repulsive velocity
   (Eq. 3 on that distance, along the normal from the obstacle to the capsule's closest point)
   acts at that closest point. Only the nearest capsule, as in the paper: pushing every capsule
   that happens to be inside ``d_f`` would count one obstacle several times.
2. Obstacles whose nearest capsule is the same act on one control point of that capsule (the
   closest point of the nearest of them): their velocities **add**, and the sum is capped at
   ``v_rep_max`` in norm. Adding is the superposition of potential fields: an obstacle on each
   side of a link cancels, instead of the larger one pushing the link into the other (as taking
   the maximum would). The cap keeps the promise that ``v_rep_max`` bounds the repulsive speed
   a control point is asked for, however many obstacles crowd it. One row per capsule, rather
   than one per obstacle, keeps the resolver from receiving near-duplicate, conflicting rows at
   almost the same point of a rigid link.

The traditional baseline: :func:`traditional_attraction_speed`,
:func:`traditional_attraction_velocity` (linear, saturated, full speed at the start) and
:func:`traditional_repulsion_speed` (``beta / d^2`` with a jump at ``d_f``);
``combine_repulsion(..., field="traditional")`` combines it the same way.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numba
import numpy as np
import pinocchio as pin
from scipy import special

from .config import PlannerConfig

FieldName = Literal["improved", "traditional"]

_HALF_PI = 0.5 * math.pi


# --------------------------------------------------------------------------------------------
# Attraction (Eq. 1-2)
# --------------------------------------------------------------------------------------------


def _acceleration_zone(x0: float, x_max: float, x_acc_min: float) -> float:
    """Length of the acceleration zone below the start ``x0`` (m or rad): Eq. 2's
    ``x0 - x_max``, or ``x_acc_min`` when that is shorter (also when ``x0 < x_max``, and for a
    NaN from ``inf - inf``)."""
    length = x0 - x_max
    return length if length >= x_acc_min else x_acc_min


def _profile(x: float, x0: float, length: float, x_1: float, floor: float) -> float:
    """Slow-fast-slow profile as a fraction of the plateau speed, in [0, 1].

    ``x`` is the distance (or angle) to the goal, ``x0`` the start of the acceleration zone and
    ``length`` its length (:func:`position_zone` or :func:`orientation_zone` for Eq. 2). The result is
    ``min(A(x), D(x))`` with the acceleration sine ``A`` over ``[x0 - length, x0]`` (floored at
    ``floor``; ``floor`` beyond ``x0``) and the deceleration sine ``D`` below ``x_1``. With
    ``length = x0 - x_max`` this is Eq. 2 exactly (``A`` is 1 below ``x_max``, ``D`` is 1
    above ``x_1``), so one formula covers both the paper's case and the short start.
    """
    if x <= 0.0:
        return 0.0
    decel = math.sin(_HALF_PI * x / x_1) if x < x_1 else 1.0
    u = (x0 - x) / length
    if u >= 1.0:
        accel = 1.0
    elif u > 0.0:
        accel = max(floor, math.sin(_HALF_PI * u))
    else:  # at or beyond the start (pushed back), or u undefined: the floor keeps the arm moving
        accel = floor
    return accel if accel < decel else decel


def attraction_speed(d: float, d0: float, config: PlannerConfig, zone: float | None = None) -> float:
    """Attraction speed (m/s) of the end-effector at distance ``d`` (m) from the goal (Eq. 2).

    ``d0`` (m) is the distance at the start of the current plan, ``zone`` (m) the length of
    its acceleration zone: None for Eq. 2's (:func:`position_zone`), or the plan's own when its
    start was re-anchored (:func:`reanchor_start`). With ``v = alpha * d_max``
    (``config.v_top``) and ``f = start_speed_floor``:

    * ``d > d0``: ``f * v`` (the arm was pushed back beyond its start);
    * ``d_max <= d <= d0``: ``v * max(f, sin(pi (d0 - d) / (2 (d0 - d_max))))``;
    * ``d_1 <= d <= d_max``: ``v`` (the plateau);
    * ``0 <= d <= d_1``: ``v * sin(pi d / (2 d_1))``, zero at the goal; 0 for ``d <= 0``.

    When ``d0 - d_max < d_acc_min`` (including ``d0 < d_max``) the acceleration zone is
    ``[d0 - d_acc_min, d0]`` and the speed is ``v * min(accel sine, decel sine)``: continuous and
    never above the plateau. Beyond ``d0`` the speed is then ``v * min(f, decel sine)``, which
    is the floor except when ``d0`` lies so close to the goal that the deceleration sine is
    already below the floor (continuity at ``d0``).
    """
    c = config
    zone = position_zone(d0, c) if zone is None else zone
    return c.alpha * c.d_max * _profile(d, d0, zone, c.d_1, c.start_speed_floor)


def position_zone(d0: float, config: PlannerConfig) -> float:
    """Eq. 2's acceleration-zone length (m) of a plan starting ``d0`` (m) from the goal."""
    return _acceleration_zone(d0, config.d_max, config.d_acc_min)


def orientation_zone(theta0: float, config: PlannerConfig) -> float:
    """The acceleration-zone length (rad) of the orientation profile of a plan starting
    ``theta0`` (rad) from the goal orientation: ``d_acc_min`` scaled to angles at the least,
    ``d_acc_min * theta_max / d_max``."""
    c = config
    return _acceleration_zone(theta0, c.theta_max, c.d_acc_min * c.theta_max / c.d_max)


def reanchor_start(x: float, x0: float) -> float:
    """The start distance (m) or angle (rad) of the slow-fast-slow profile after a step at ``x``.

    Eq. 2 anchors the acceleration zone on the distance ``x0`` at the start of the plan; an arm
    pushed back beyond it (by the repulsion) would get only the floor speed
    ``start_speed_floor * v_top`` until it is back at ``x0``, a crawl of 2.6 mm/s with the
    paper's parameters however far it was pushed. Re-anchoring the start where the arm now is
    (``max(x0, x)``) treats the push-back as a new start from rest: the speed there is the floor
    either way (the profile is continuous at the anchor, so re-anchoring never makes the
    commanded speed jump), and as soon as the arm moves in again it re-accelerates. The caller
    keeps the plan's acceleration zone (``zone`` of :func:`attraction_speed`), not Eq. 2's zone
    of the new start (``x - x_max``): the profile leaves the floor exponentially, at a rate of
    ``v_top pi / (2 zone)``, so a start 0.5 m from the goal pushed 0.3 m out came back in 22.6 s
    on the new start's zone and in 11.4 s on the plan's (tests/test_fields.py). Within the
    profile (``x <= x0``) nothing changes.
    """
    return x if x > x0 else x0


def _along(e: np.ndarray, speed: float, d: float, split: str, out: np.ndarray) -> np.ndarray:
    """``out`` <- a velocity along ``e`` (|e| = ``d``) whose Euclidean or L1 norm is ``speed``.

    ``e`` may alias ``out``; exactly zero when ``speed`` or ``d`` is.
    """
    if speed == 0.0 or d == 0.0:
        out.fill(0.0)
        return out
    norm = d if split == "euclidean" else float(np.abs(e).sum())
    np.multiply(e, speed / norm, out=out)
    return out


def _norm3(e: np.ndarray) -> float:
    """Euclidean norm of a 3-vector without overflow for huge coordinates."""
    ex, ey, ez = e.tolist()
    return math.hypot(ex, ey, ez)


def attraction_velocity(
    p: np.ndarray, goal_p: np.ndarray, d0: float, config: PlannerConfig, out: np.ndarray | None = None,
    zone: float | None = None,
) -> np.ndarray:
    """Attraction velocity (3,) (m/s, world) of the end-effector at ``p`` towards ``goal_p`` (m).

    Direction ``e = goal_p - p``, speed :func:`attraction_speed` of ``|e|`` (Euclidean distance)
    with the start ``d0`` and acceleration ``zone`` (m, None for Eq. 2's).
    ``config.attraction_split`` decides which norm of the velocity equals that speed:

    * ``"euclidean"``: ``v = s * e / |e|_2``;
    * ``"l1"`` (Eq. 1 literally): ``v_i = sign(e_i) * s * |e_i| / sum_j |e_j|``, so
      ``|v|_1 = s`` and the Euclidean speed is between ``s / sqrt(3)`` and ``s``.

    Exactly zero at the goal. ``out`` (3,) receives the result when given.
    """
    if out is None:
        out = np.empty(3)
    np.subtract(goal_p, p, out=out)
    d = _norm3(out)
    return _along(out, attraction_speed(d, d0, config, zone), d, config.attraction_split, out)


def orientation_speed(theta: float, theta0: float, config: PlannerConfig, zone: float | None = None) -> float:
    """Angular speed (rad/s) towards the goal orientation at rotation angle ``theta`` (rad).

    The attraction profile of :func:`attraction_speed` on the angle: ``theta_max``, ``theta_1``,
    ``alpha_rot`` in place of ``d_max``, ``d_1``, ``alpha`` (plateau ``alpha_rot * theta_max``),
    the same ``start_speed_floor``, ``theta0`` (rad) the angle at the start of the plan and
    ``zone`` (rad) its acceleration zone's length (None: :func:`orientation_zone`).
    """
    c = config
    zone = orientation_zone(theta0, c) if zone is None else zone
    return c.alpha_rot * c.theta_max * _profile(theta, theta0, zone, c.theta_1, c.start_speed_floor)


def orientation_velocity(
    R: np.ndarray, goal_R: np.ndarray, theta0: float, config: PlannerConfig, zone: float | None = None
) -> np.ndarray:
    """Angular velocity (3,) (rad/s, world frame) turning orientation ``R`` towards ``goal_R``.

    ``R``, ``goal_R`` (3, 3) are rotation matrices from the end-effector frame to the world.
    The rotation still to do, in the world frame, is ``goal_R @ R.T = exp(theta * u)``;
    ``pinocchio.log3`` gives ``theta * u`` with ``theta`` in [0, pi] (stable near pi, where the
    axis is chosen by pinocchio). The result is ``orientation_speed(theta, theta0, zone) * u``, exactly
    zero at the goal. The split is always Euclidean (a rotation vector has no meaningful L1 split).
    """
    w = pin.log3(goal_R @ R.T)
    theta = _norm3(w)
    return _along(w, orientation_speed(theta, theta0, config, zone), theta, "euclidean", w)


# --------------------------------------------------------------------------------------------
# Repulsion (Eq. 3)
# --------------------------------------------------------------------------------------------


def _distance_range(config: PlannerConfig) -> tuple[float, float]:
    """Bounds (m) to which distances are clamped before ``1 / d^2``, changing no result.

    Below ``lo = min(d_s, sqrt(beta / v_rep_max)) / 2`` the zone is full repulsion and
    ``beta / d^2`` is above the cap whatever ``d`` is (the factor 1/2 keeps it above the cap after
    rounding), so ``d <= 0`` gives the cap without a division by zero. Above ``hi = d_f`` the
    speed is 0 anyway; clamping there keeps ``d^2`` from overflowing for huge ``d``.
    """
    return 0.5 * min(config.d_s, math.sqrt(config.beta / config.v_rep_max)), config.d_f


@numba.njit(cache=True, nogil=True)
def _improved_speed(d: float, d_s: float, d_f: float, beta: float, v_rep_max: float, lo: float, hi: float) -> float:
    """Eq. 3 at one distance (see :func:`repulsion_speed`; ``lo``, ``hi`` from :func:`_distance_range`)."""
    # Buffer gain sin((1 - (d - d_s)/(d_f - d_s)) pi/2) = sin((d_f - d) pi / (2 (d_f - d_s))), its
    # phase clamped to [0, pi/2]: 1 inside d_s, exactly 0 from d_f on (also for d = inf).
    phase = max(min((d_f - d) * (_HALF_PI / (d_f - d_s)), _HALF_PI), 0.0)
    clamped = max(min(d, hi), lo)
    return min(math.sin(phase) / (clamped * clamped) * beta, v_rep_max)


@numba.njit(cache=True, nogil=True)
def _traditional_speed(d: float, d_s: float, d_f: float, beta: float, v_rep_max: float, lo: float, hi: float) -> float:
    """The traditional repulsion at one distance (see :func:`traditional_repulsion_speed`)."""
    if d > d_f:
        return 0.0
    clamped = max(min(d, hi), lo)
    return min(beta / (clamped * clamped), v_rep_max)


_SPEED_SIGNATURE = ["float64(float64, float64, float64, float64, float64, float64, float64)"]
# The same scalar code as numpy ufuncs, for arrays of any shape.
_improved_speed_ufunc = numba.vectorize(_SPEED_SIGNATURE, cache=True)(_improved_speed.py_func)
_traditional_speed_ufunc = numba.vectorize(_SPEED_SIGNATURE, cache=True)(_traditional_speed.py_func)


def _speed_parameters(config: PlannerConfig) -> tuple[float, float, float, float, float, float]:
    """``d_s, d_f, beta, v_rep_max, lo, hi``: the scalar speed kernels' parameters."""
    return (config.d_s, config.d_f, config.beta, config.v_rep_max, *_distance_range(config))


def _evaluate(ufunc, d, config: PlannerConfig, out: np.ndarray | None):
    d = np.asarray(d, dtype=float)
    if out is None:
        out = np.empty(d.shape)
    ufunc(d, *_speed_parameters(config), out=out)
    return float(out) if out.ndim == 0 else out


def repulsion_speed(d, config: PlannerConfig, out: np.ndarray | None = None):
    """Repulsive speed (m/s) at surface distance ``d`` (m) from an obstacle (Eq. 3), vectorised.

    * ``d > d_f``: 0;
    * ``d_s < d <= d_f`` (buffer): ``beta * sin((1 - (d - d_s) / (d_f - d_s)) * pi / 2) / d^2``;
    * ``d <= d_s``: ``beta / d^2``;

    then ``min(., v_rep_max)`` (so ``d <= 0``, penetration, gives the cap). Continuous at ``d_s``
    and ``d_f``. Returns an array of ``d``'s shape (into ``out`` when given), or a float for a
    scalar ``d``.
    """
    return _evaluate(_improved_speed_ufunc, d, config, out)


def repulsive_velocity(distance, normal, config: PlannerConfig, out: np.ndarray | None = None) -> np.ndarray:
    """Repulsive velocity (..., 3) (m/s, world): :func:`repulsion_speed` of ``distance`` (...)
    times ``normal`` (..., 3), the unit normal from the obstacle to the arm's closest point."""
    speed = repulsion_speed(np.asarray(distance, dtype=float), config)
    return np.multiply(normal, np.asarray(speed)[..., None], out=out)


# --------------------------------------------------------------------------------------------
# Traditional VPF baseline
# --------------------------------------------------------------------------------------------


def traditional_attraction_speed(d: float, config: PlannerConfig) -> float:
    """Traditional attraction speed (m/s): ``alpha * min(d, d_max)`` for ``d >= 0``, else 0.

    Linear in the distance ``d`` (m), saturated at the improved field's plateau ``alpha * d_max``:
    full speed at the start (the jump the slow start of Eq. 2 removes).
    """
    if d <= 0.0:
        return 0.0
    return config.alpha * (d if d < config.d_max else config.d_max)


def traditional_attraction_velocity(
    p: np.ndarray, goal_p: np.ndarray, config: PlannerConfig, out: np.ndarray | None = None
) -> np.ndarray:
    """Traditional attraction velocity (3,) (m/s, world) from ``p`` towards ``goal_p`` (m).

    Speed :func:`traditional_attraction_speed` of the Euclidean distance, split by
    ``config.attraction_split`` as in :func:`attraction_velocity` (so the comparison isolates
    the profile).
    """
    if out is None:
        out = np.empty(3)
    np.subtract(goal_p, p, out=out)
    d = _norm3(out)
    return _along(out, traditional_attraction_speed(d, config), d, config.attraction_split, out)


def traditional_repulsion_speed(d, config: PlannerConfig, out: np.ndarray | None = None):
    """Traditional repulsive speed (m/s), vectorised over distances ``d`` (m).

    ``min(beta / d^2, v_rep_max)`` for ``d <= d_f``, 0 for ``d > d_f``: no buffer zone, so the
    speed jumps from 0 to ``min(beta / d_f^2, v_rep_max)`` on entering the field, the sudden
    change the paper's buffer removes. Finite (the cap) for ``d <= 0``. Returns an array of
    ``d``'s shape (into ``out`` when given), or a float for a scalar ``d``.
    """
    return _evaluate(_traditional_speed_ufunc, d, config, out)


# --------------------------------------------------------------------------------------------
# Several obstacles (Figure 3)
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RepulsionTargets:
    """Repulsive velocities to impose at control points of the arm, one row per capsule.

    ``capsule`` (n,) int: index of the link capsule; ``point`` (n, 3): the control point (world,
    m), the capsule's closest point to the nearest obstacle acting on it; ``velocity`` (n, 3):
    the summed, capped repulsive velocity (world, m/s); ``distance`` (n,): surface distance to
    that nearest obstacle (m); ``obstacle`` (n,) int: its index; ``speed`` (n,): the norm of
    ``velocity`` (m/s), > 0. Only capsules with a nonzero repulsion appear (obstacles whose
    pushes cancel exactly leave none), ordered by capsule index.
    """

    capsule: np.ndarray
    point: np.ndarray
    velocity: np.ndarray
    distance: np.ndarray
    obstacle: np.ndarray
    speed: np.ndarray


def combine_repulsion(
    distance: np.ndarray,
    normal: np.ndarray,
    point_link: np.ndarray,
    config: PlannerConfig,
    field: FieldName = "improved",
) -> RepulsionTargets:
    """Combine the repulsion of M obstacles on K link capsules (rule in the module docstring).

    ``distance`` (K, M) surface distances (m), ``normal`` (K, M, 3) unit normals from obstacle to
    link, ``point_link`` (K, M, 3) closest points on the link capsules (world, m), as
    ``vpf_qp.distance.capsule_distances`` returns them. ``field`` picks Eq. 3 (``"improved"``) or
    :func:`traditional_repulsion_speed` (``"traditional"``).
    """
    distance = np.asarray(distance, dtype=float)
    K, M = distance.shape
    if K == 0 or M == 0:
        return _empty_targets()
    capsule, point, velocity, nearest, obstacle, speed = _combine(
        distance, normal, point_link, field == "improved", *_speed_parameters(config)
    )
    return RepulsionTargets(
        capsule=capsule, point=point, velocity=velocity, distance=nearest, obstacle=obstacle, speed=speed
    )


@numba.njit(cache=True, nogil=True)
def _combine(distance, normal, point_link, improved, d_s, d_f, beta, v_rep_max, lo, hi):
    """The rule of the module docstring in one pass over the obstacles, then one over the
    capsules (so the rows come ordered by capsule); ties go to the lower index."""
    K, M = distance.shape
    velocity = np.zeros((K, 3))
    nearest = np.full(K, np.inf)  # per capsule: its nearest acting obstacle's distance, index
    source = np.full(K, -1)
    for m in range(M):
        k = 0
        for j in range(1, K):
            if distance[j, m] < distance[k, m]:
                k = j
        d = distance[k, m]
        if not d <= d_f:  # both fields vanish beyond d_f (and NaN acts on nothing)
            continue
        if improved:
            speed = _improved_speed(d, d_s, d_f, beta, v_rep_max, lo, hi)
        else:
            speed = _traditional_speed(d, d_s, d_f, beta, v_rep_max, lo, hi)
        if not speed > 0.0:
            continue
        for i in range(3):
            velocity[k, i] += normal[k, m, i] * speed
        if d < nearest[k]:
            nearest[k], source[k] = d, m
    norms = np.sqrt(velocity[:, 0] ** 2 + velocity[:, 1] ** 2 + velocity[:, 2] ** 2)
    count = 0
    for k in range(K):
        count += source[k] >= 0 and norms[k] > 0.0
    capsule = np.empty(count, dtype=np.intp)
    obstacle = np.empty(count, dtype=np.intp)
    point = np.empty((count, 3))
    out_velocity = np.empty((count, 3))
    out_distance = np.empty(count)
    out_speed = np.empty(count)
    n = 0
    for k in range(K):
        m = source[k]
        if m < 0 or not norms[k] > 0.0:
            continue
        speed = min(norms[k], v_rep_max)
        scale = speed / norms[k]  # exactly 1 below the cap
        for i in range(3):
            out_velocity[n, i] = velocity[k, i] * scale
            point[n, i] = point_link[k, m, i]
        capsule[n], obstacle[n], out_distance[n], out_speed[n] = k, m, nearest[k], speed
        n += 1
    return capsule, point, out_velocity, out_distance, obstacle, out_speed


def expected_closing_speed(approach: np.ndarray, uncertainty: np.ndarray | float) -> np.ndarray:
    """The expected positive part of a closing speed known to within a Gaussian error (m/s).

    ``approach`` (m,) tracked closing speeds ``n^T v_obs`` (m/s, positive towards the arm);
    ``uncertainty`` (m,) or scalar, their standard deviations (m/s, >= 0). Returns
    ``E[max(0, a + s e)] = a Phi(a / s) + s phi(a / s)`` for ``e ~ N(0, 1)``, and ``max(a, 0)``
    where ``s`` is 0: what the yield term would ask on average of a tracker whose velocity errs
    by ``s``, without its jitter. At ``a = 0`` it is ``s / sqrt(2 pi)``; it tends to ``a`` as
    ``a / s`` grows and to 0 as ``-a / s`` does.
    """
    approach = np.asarray(approach, dtype=float)
    sigma = np.broadcast_to(np.asarray(uncertainty, dtype=float), approach.shape)
    out = np.maximum(approach, 0.0, out=np.empty_like(approach))
    spread = sigma > 0.0
    if spread.any():
        z = approach[spread] / sigma[spread]
        out[spread] = approach[spread] * special.ndtr(z) + sigma[spread] * np.exp(-0.5 * z * z) / math.sqrt(2.0 * math.pi)
    return out


def yield_pairs(
    obstacle: np.ndarray, distance: np.ndarray, approach: np.ndarray, reach: float,
    d_safe: float = 0.0, horizon: float = math.inf,
) -> np.ndarray:
    """Indices of the (link capsule, obstacle) pairs at which the arm yields to a moving obstacle.

    ``obstacle`` (m,) int: each pair's obstacle; ``distance`` (m,) surface distances (m);
    ``approach`` (m,) the obstacle's closing speed ``n^T v_obs`` at the pair (m/s, positive
    towards the arm); ``reach`` (m). For every obstacle that closes on some pair within
    ``reach`` and would bring it to ``d_safe`` (m) within ``horizon`` (s) at its closing speed
    (``distance - d_safe < horizon * approach``), the nearest such pair: the arm point the
    obstacle is coming at, which the planner asks to retreat along the normal at ``approach``
    (the gap then holds). One pair per obstacle for the same reason as
    :func:`combine_repulsion`: the capsules of one link would count it several times. Returned
    in obstacle order.
    """
    # gap / horizon < approach: the same test as gap < horizon * approach, without inf * 0.
    candidates = ((approach > 0.0) & (distance < reach) & ((distance - d_safe) / horizon < approach)).nonzero()[0]
    if candidates.size <= 1:
        return candidates
    # Sort by obstacle, then distance: each obstacle's run starts with its nearest pair.
    order = candidates[np.lexsort((distance[candidates], obstacle[candidates]))]
    first = np.empty(order.size, dtype=bool)
    first[0] = True
    np.not_equal(obstacle[order[1:]], obstacle[order[:-1]], out=first[1:])
    return order[first]


def _empty_targets() -> RepulsionTargets:
    return RepulsionTargets(
        capsule=np.empty(0, dtype=np.intp),
        point=np.empty((0, 3)),
        velocity=np.empty((0, 3)),
        distance=np.empty(0),
        obstacle=np.empty(0, dtype=np.intp),
        speed=np.empty(0),
    )
