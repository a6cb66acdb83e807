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
    """Rows ``G dq <= h``: ``G`` (m, nv), ``h`` (m,)."""

    G: np.ndarray
    h: np.ndarray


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


class LinkDistanceLimit:
    """Velocity damper on every (link capsule, obstacle) pair closer than ``d_influence``.

    For a pair at surface distance ``d`` with unit normal ``n`` (from the obstacle towards the
    arm's closest point), that point's translational Jacobian ``J_p`` (3, nv) and the obstacle's
    velocity ``v_obs`` at its closest point (m/s), the row is

        n^T (J_p dq - v_obs) >= -xi (d - d_safe) / (d_influence - d_safe)

    i.e. the gap may close at most at ``xi`` m/s at ``d_influence`` and not at all at ``d_safe``;
    below ``d_safe`` it must open. As ``G dq <= h``: ``G = -n^T J_p``,
    ``h = xi (d - d_safe) / (d_influence - d_safe) - n^T v_obs``. Pairs beyond ``d_influence``
    add no row.
    """

    def __init__(self, d_safe: float, d_influence: float, gain: float) -> None:
        self.d_safe = float(d_safe)
        self.d_influence = float(d_influence)
        self.gain = float(gain)

    def active(self, distance: np.ndarray) -> np.ndarray:
        """Bool mask of the pairs that get a row."""
        return distance < self.d_influence

    def inequalities(
        self,
        distance: np.ndarray,
        normal: np.ndarray,
        jacobian: np.ndarray,
        obstacle_velocity: np.ndarray,
    ) -> Inequalities:
        """Rows for pairs already selected by :meth:`active`.

        ``distance`` (m,), ``normal`` (m, 3), ``jacobian`` (m, 3, nv) of the arm's closest
        points, ``obstacle_velocity`` (m, 3).
        """
        G = -np.einsum("mi,min->mn", normal, jacobian)
        approach_allowed = self.gain * (distance - self.d_safe) / (self.d_influence - self.d_safe)
        h = approach_allowed - np.einsum("mi,mi->m", normal, obstacle_velocity)
        return Inequalities(G, h)
