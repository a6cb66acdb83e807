"""Constraints of the velocity QP, one class per limit (in the style of mink and pink).

The decision variable is the joint velocity ``dq`` (nv, rad/s) held for one control period
``dt`` (s). Joint limits are box bounds ``lower <= dq <= upper``; link-to-obstacle distances
are inequality rows ``G dq <= h``. Every limit returns plain arrays; :mod:`vpf_qp.qp` stacks
them into one problem.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Bounds:
    """Box bounds on the joint velocity, (nv,) each, rad/s; ``+-inf`` where unbounded."""

    lower: np.ndarray
    upper: np.ndarray


@dataclass(frozen=True)
class Inequalities:
    """Rows ``G dq <= h``: ``G`` (m, nv), ``h`` (m,); ``distance`` (m,), m: for distance rows,
    the surface distance of each row's pair (None for other rows)."""

    G: np.ndarray
    h: np.ndarray
    distance: np.ndarray | None = None


class JointPositionLimit:
    """Keep ``q + dq dt`` inside ``[q_lower, q_upper]``, and able to stop before the limit.

    Two bounds on the velocity towards a limit at distance ``gap``: at most ``gain`` of the gap
    per step (``gain < 1``: the joint approaches geometrically instead of hitting it in one
    step), and no faster than a joint can still stop from within the gap under the
    acceleration limit ``ddq_max``: ``v <= -a dt + sqrt((a dt)^2 + 2 a gap)``, the speed whose
    stopping distance ``v^2 / (2 a)`` plus one step of travel ``v dt`` equals the gap. Without
    the second bound a joint arriving near its velocity limit cannot brake in time (the
    acceleration box wins over the position box) and overshoots. Continuous joints (infinite
    limits) get infinite bounds, i.e. no constraint.
    """

    def __init__(self, q_lower: np.ndarray, q_upper: np.ndarray, gain: float, ddq_max: np.ndarray) -> None:
        self.q_lower = np.asarray(q_lower, dtype=float)
        self.q_upper = np.asarray(q_upper, dtype=float)
        self.gain = float(gain)
        self.ddq_max = np.asarray(ddq_max, dtype=float)
        self._two_a = 2.0 * self.ddq_max
        self._dt = -1.0  # the period the cached a dt terms below hold for
        self._a_dt = self._a_dt_squared = self.ddq_max

    def bounds(self, q: np.ndarray, dt: float) -> Bounds:
        if dt != self._dt:  # the period rarely changes: keep its terms
            self._dt, self._a_dt = dt, self.ddq_max * dt
            self._a_dt_squared = self._a_dt * self._a_dt
        a_dt, a_dt_squared, two_a, step_gain = self._a_dt, self._a_dt_squared, self._two_a, self.gain / dt
        gap_up = self.q_upper - q  # inf for a continuous joint, and every bound below with it
        gap_down = q - self.q_lower
        braking_up = np.sqrt(two_a * np.maximum(gap_up, 0.0) + a_dt_squared) - a_dt
        braking_down = np.sqrt(two_a * np.maximum(gap_down, 0.0) + a_dt_squared) - a_dt
        upper = np.minimum(step_gain * gap_up, braking_up, out=braking_up)
        lower = np.negative(np.minimum(step_gain * gap_down, braking_down, out=braking_down), out=braking_down)
        return Bounds(lower, upper)


class JointVelocityLimit:
    """``|dq| <= dq_max`` (rad/s)."""

    def __init__(self, dq_max: np.ndarray) -> None:
        self.dq_max = np.asarray(dq_max, dtype=float)
        # Constant: built once, read-only so that no caller can change the limit through it.
        lower, upper = -self.dq_max, self.dq_max.copy()
        lower.setflags(write=False)
        upper.setflags(write=False)
        self._bounds = Bounds(lower, upper)

    def bounds(self) -> Bounds:
        return self._bounds


class JointAccelerationLimit:
    """``|dq - dq_prev| <= ddq_max dt``: the command may change by one step's acceleration budget."""

    def __init__(self, ddq_max: np.ndarray) -> None:
        self.ddq_max = np.asarray(ddq_max, dtype=float)

    def bounds(self, dq_prev: np.ndarray, dt: float) -> Bounds:
        step = self.ddq_max * dt
        return Bounds(dq_prev - step, dq_prev + step)


def intersect_by_priority(*bounds: Bounds) -> tuple[Bounds, np.ndarray]:
    """Intersect box bounds given from the highest priority to the lowest.

    Where a lower-priority box does not meet the intersection so far on a joint, that joint is
    pinned to the point of the current interval nearest to the lower-priority box (it moves as
    far towards satisfying it as the higher-priority limits allow). The planner passes
    acceleration, then velocity, then position: the acceleration budget is physics and always
    holds, so a joint found beyond its position limit is brought back as fast as it may be.

    Returns the bounds and an (nv,) bool mask of the joints where a lower-priority box was
    relaxed.
    """
    lower, upper = bounds[0].lower, bounds[0].upper
    relaxed = np.zeros(lower.shape, dtype=bool)
    for box in bounds[1:]:
        new_lower = np.maximum(lower, box.lower)
        new_upper = np.minimum(upper, box.upper)
        empty = new_lower > new_upper
        if empty.any():
            # Nearest point of [lower, upper] to the box [box.lower, box.upper].
            target = np.where(box.upper < lower, lower, upper)
            new_lower = np.where(empty, target, new_lower)
            new_upper = np.where(empty, target, new_upper)
            relaxed |= empty
        lower, upper = new_lower, new_upper
    return Bounds(lower, upper), relaxed


def retreat_acceleration(rate_rows: np.ndarray, ddq_max: np.ndarray, derate: float) -> np.ndarray:
    """(m,) acceleration (m/s^2) with which each pair's gap can be opened, derated.

    ``rate_rows`` (m, nv) are the rows n^T J_p (m/s per rad/s) of the pairs' closest points;
    ``ddq_max`` (nv,) the joint acceleration limits (rad/s^2). With every joint accelerating at
    its limit in the sign of its entry the gap opens at ``sum_j |n^T J_j| ddq_max_j``; ``derate``
    (0..1] keeps a share of that for the other rows, the task, the velocity limits and the
    Jacobian turning during the retreat, none of which that best case accounts for.
    """
    return derate * (np.abs(rate_rows) @ ddq_max)


def braking_speed(gap: np.ndarray, acceleration: np.ndarray, dt: float) -> np.ndarray:
    """(m,) the largest closing speed (m/s) that can still be cancelled within ``gap`` (m).

    A gap closing at ``v`` for one more held step of ``dt`` (s) and then opening with
    ``acceleration`` (m/s^2) shrinks by ``v dt + v^2 / (2 a)``; the speed for which that equals
    the gap is ``-a dt + sqrt((a dt)^2 + 2 a gap)`` (the bound :class:`JointPositionLimit` puts on
    a joint nearing its limit). 0 for ``gap <= 0`` or ``a = 0``.
    """
    a_dt = acceleration * dt
    return np.sqrt(a_dt * a_dt + 2.0 * acceleration * np.maximum(gap, 0.0)) - a_dt


class LinkDistanceLimit:
    """Velocity damper on every (link capsule, obstacle) pair closer than ``d_influence``, and a
    braking-distance bound on the pairs a moving obstacle approaches.

    For a pair at surface distance ``d`` with unit normal ``n`` (from the obstacle towards the
    arm's closest point), that point's translational Jacobian ``J_p`` (3, nv) and the obstacle's
    velocity ``v_obs`` at its closest point (m/s), the damper row is

        n^T (J_p dq - v_obs) >= -xi (d - d_safe) / (d_influence - d_safe)

    i.e. the gap may close at most at ``xi`` m/s at ``d_influence`` and not at all at ``d_safe``;
    below ``d_safe`` it must open. As ``G dq <= h``: ``G = -n^T J_p``,
    ``h = xi (d - d_safe) / (d_influence - d_safe) - n^T v_obs``. Pairs beyond ``d_influence``
    add no damper row.

    The damper alone waits for ``d_influence``: a hand at 2 m/s crosses its 0.15 m in 75 ms,
    while an arm at rest needs far longer to get up to that retreat speed. With ``ddq_max``
    (nv,) rad/s^2 and ``retreat_derate`` > 0 the row also bounds the closing speed by what the
    arm can still cancel before ``d_safe`` (:func:`braking_speed`, with the pair's
    :func:`retreat_acceleration` ``a_r``):

        n^T (J_p dq - v_obs) >= -(-a_r dt + sqrt((a_r dt)^2 + 2 a_r (d - d_safe)))

    i.e. with the obstacle's closing speed ``v_c = n^T v_obs`` and the retreat rate
    ``r = n^T J_p dq``, ``v_c - r <= sqrt(2 a_r (d - d_safe))`` to first order. The row exists
    wherever it could bind (:meth:`active`): inside ``d_influence``, and farther out where
    ``v_c`` plus the most the arm can close the gap in the next step exceeds that speed, so an
    approaching person starts the retreat as soon as its braking distance, not ``d_influence``,
    is reached. Where both bounds apply the tighter one holds.

    The braking bound can ask for more than the joints give (a person faster than the arm).
    Given the previous command ``dq_prev`` its demand is then capped at a retreat that
    accelerates: the retreat rate must grow by ``a_d dt`` a step, ``a_d`` the share
    ``retreat_demand`` of the best one-step increase (by default ``retreat_derate``'s, the
    acceleration the bound assumed), up to the fastest retreat ``sum_j |n^T J_j| dq_max_j``
    (with ``dq_max`` given). The row stays feasible on its own (at most every joint at its
    limit meets it) and asks for a retreat the joints can give, instead of making the whole QP
    fall back to the distance slack every step (rows that conflict still do).

    A point that can hardly be moved away (near the base: ``a_r`` below ``min_acceleration``,
    m/s^2) gets no braking bound: its bound would ask every joint to swing the rest of the arm
    at its limits for a few millimetres of that point, and the tracker's velocity noise on a
    person standing still (0.1-0.2 m/s) would trigger it. The damper still holds it inside
    ``d_influence``.
    """

    def __init__(
        self,
        d_safe: float,
        d_influence: float,
        gain: float,
        *,
        ddq_max: np.ndarray | None = None,
        retreat_derate: float = 0.0,
        dq_max: np.ndarray | None = None,
        min_acceleration: float = 0.0,
        retreat_demand: float | None = None,
    ) -> None:
        self.d_safe = float(d_safe)
        self.d_influence = float(d_influence)
        self.gain = float(gain)
        self.ddq_max = None if ddq_max is None else np.asarray(ddq_max, dtype=float)
        self.retreat_derate = float(retreat_derate)
        self.dq_max = None if dq_max is None else np.asarray(dq_max, dtype=float)
        self.min_acceleration = float(min_acceleration)
        self.retreat_demand = self.retreat_derate if retreat_demand is None else float(retreat_demand)

    @property
    def predictive(self) -> bool:
        """Whether the braking-distance bound is on (``ddq_max`` given, ``retreat_derate`` > 0)."""
        return self.ddq_max is not None and self.retreat_derate > 0.0

    def active(
        self,
        distance: np.ndarray,
        normal: np.ndarray | None = None,
        jacobian: np.ndarray | None = None,
        obstacle_velocity: np.ndarray | None = None,
        *,
        dq_prev: np.ndarray | None = None,
        dt: float | None = None,
    ) -> np.ndarray:
        """Bool mask of the pairs that get a row.

        ``distance`` alone (or without the braking bound): the pairs inside ``d_influence``.
        With ``normal`` (m, 3), ``jacobian`` (m, 3, nv), ``obstacle_velocity`` (m, 3), the
        previous command ``dq_prev`` (nv,) rad/s and ``dt`` (s) also the pairs whose braking
        bound could bind in this step: the obstacle's closing speed plus the fastest the arm can
        close the gap within one step's acceleration budget (from ``dq_prev``) exceeds
        :func:`braking_speed`. A pair left out satisfies its bound whatever the QP answers.
        """
        if not self.predictive or normal is None or dq_prev is None or dt is None:
            return distance < self.d_influence
        return self._bounds(distance, *pair_rates(normal, jacobian, obstacle_velocity), dt, dq_prev)[0]

    def inequalities(
        self,
        distance: np.ndarray,
        normal: np.ndarray,
        jacobian: np.ndarray,
        obstacle_velocity: np.ndarray,
        *,
        dt: float | None = None,
        dq_prev: np.ndarray | None = None,
    ) -> Inequalities:
        """Rows for pairs already selected by :meth:`active`.

        ``distance`` (m,), ``normal`` (m, 3), ``jacobian`` (m, 3, nv) of the arm's closest
        points, ``obstacle_velocity`` (m, 3). With ``dt`` (s) and the braking bound on, each row
        holds the tighter of the damper (inside ``d_influence`` only) and the braking bound;
        with ``dq_prev`` (nv,) rad/s too, the braking bound's demand is capped at what the arm
        can give (see the class).
        """
        rate, approach = pair_rates(normal, jacobian, obstacle_velocity)
        return Inequalities(-rate, self._bounds(distance, rate, approach, dt, dq_prev)[1], distance)

    def rows(
        self, distance: np.ndarray, rate: np.ndarray, approach: np.ndarray, *, dt: float, dq_prev: np.ndarray
    ) -> Inequalities:
        """:meth:`active` and :meth:`inequalities` in one pass, from the pairs' rates.

        ``distance`` (m,) m of every candidate pair, ``rate`` (m, nv) their rows ``n^T J_p``
        and ``approach`` (m,) ``n^T v_obs`` (m/s), as :func:`pair_rates` gives them; returns the
        rows of the pairs :meth:`active` selects, in their order.
        """
        selected, h = self._bounds(distance, rate, approach, dt, dq_prev)
        return Inequalities(-rate[selected], h[selected], distance[selected])

    def _bounds(self, distance, rate, approach, dt, dq_prev) -> tuple[np.ndarray, np.ndarray]:
        """(m,) bool: which pairs get a row; (m,) their ``h`` (the rows' ``G`` is ``-rate``)."""
        near = distance < self.d_influence
        damper = self.gain * (distance - self.d_safe) / (self.d_influence - self.d_safe) - approach
        if not (self.predictive and dt is not None):
            return near, damper
        best = retreat_acceleration(rate, self.ddq_max, 1.0)  # every joint at its limit for the pair's point
        a_r = self.retreat_derate * best
        allowed = braking_speed(distance - self.d_safe, a_r, dt)
        can_brake = a_r >= self.min_acceleration
        braking = allowed - approach
        if dq_prev is not None:
            rate_prev = rate @ dq_prev
            floor = rate_prev + self.retreat_demand * best * dt
            if self.dq_max is not None:
                floor = np.minimum(floor, np.abs(rate) @ self.dq_max)
            braking = np.maximum(braking, -floor)
            # Could bind this step: the obstacle's closing plus the most the arm can close it.
            arm_closing = a_r * (dt / self.retreat_derate) - rate_prev  # every joint's budget against the gap
            near = near | ((approach + arm_closing > allowed) & can_brake)
        h = np.minimum(np.where(distance < self.d_influence, damper, np.inf), np.where(can_brake, braking, np.inf))
        return near, h


def pair_rates(normal: np.ndarray, jacobian: np.ndarray, obstacle_velocity: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each pair's gap rate per joint velocity, ``n^T J_p`` (m, nv) in m/s per rad/s, and the
    obstacle's own closing speed ``n^T v_obs`` (m,) in m/s, from ``normal`` (m, 3), the arm
    points' ``jacobian`` (m, 3, nv) and ``obstacle_velocity`` (m, 3)."""
    rate = np.matmul(normal[:, None, :], jacobian)[:, 0, :]
    approach = (normal * obstacle_velocity).sum(axis=1)
    return rate, approach
