"""Kinematic stall of the Cartesian attraction, and the joint-space reference that recovers it.

The attraction asks for an end-effector twist. A 6-joint arm has no null space, so when a joint
sits at its position limit, or the wrist is singular (joints 4 and 6 aligned), the QP's
least-squares answer settles on a compromise a few centimetres from the goal pose. Nothing is in
the way and nothing moves it on. The safety suite found such runs on mico2 (joint 3 at its
lower limit), jaco2 (joint 5) and ur5 (the wrist), in another inverse-kinematics branch than
their joint goal (docs/safety_results.md).

:class:`StallMonitor` confirms such a stall when, over ``stall_time`` s of attraction with no
obstacle acted on, the end effector has come closer to the goal at less than
``stagnation_ratio`` of what the attraction asked for, in position and in orientation alike
(a part already within its goal tolerance needs no progress, and a part the attraction asked
less than half that tolerance of, the task slowed to a crawl by SSM, is not judged; the same
test as the field's stagnation, :mod:`vpf_qp.oscillation`, but outside the field).
When the goal was given as a joint configuration, that configuration is a way out: the planner
then tracks it in joint space (:func:`joint_goal_reference`, mode ``"joint_goal"``) until the
arm arrives, under the same limits, distance rows and fields.
"""

from __future__ import annotations

from collections import deque

import numpy as np


class StallMonitor:
    """Remembers the recent progress of the attraction; says when it has stalled.

    ``stall_time`` (s) the window the progress is judged over; ``ratio`` the share of the asked
    progress below which the arm counts as stalled; ``tolerance`` (m) and ``rot_tolerance``
    (rad) the goal's, within which position or orientation needs no more progress.
    """

    def __init__(self, stall_time: float, ratio: float, tolerance: float, rot_tolerance: float) -> None:
        self.stall_time = stall_time
        self.ratio = ratio
        self.tolerance = tolerance
        self.rot_tolerance = rot_tolerance
        # (elapsed s, goal distance m, goal angle rad, asked distance m, asked angle rad) of each
        # observed step, and the asked distance and angle summed over the window (m, rad).
        self._samples: deque[tuple[float, float, float, float, float]] = deque()
        self._asked_distance = 0.0
        self._asked_angle = 0.0

    def reset(self) -> None:
        """Forget the history (an obstacle acted, the task was slowed to a stop, a new goal)."""
        self._samples.clear()
        self._asked_distance = self._asked_angle = 0.0

    def observe(self, goal_distance: float, goal_angle: float, speed: float, angular_speed: float, dt: float) -> None:
        """Record one executed step of free attraction: the end effector's distance (m) and
        angle (rad) from the goal pose before it, the attraction's linear (m/s) and angular
        (rad/s) speed that step, and the control period (s)."""
        samples = self._samples
        elapsed = samples[-1][0] + dt if samples else 0.0
        asked_distance, asked_angle = speed * dt, angular_speed * dt
        samples.append((elapsed, goal_distance, goal_angle, asked_distance, asked_angle))
        self._asked_distance += asked_distance
        self._asked_angle += asked_angle
        # Keep the shortest window that still spans stall_time.
        while len(samples) > 2 and elapsed - samples[1][0] >= self.stall_time:
            _, _, _, d, a = samples.popleft()
            self._asked_distance -= d
            self._asked_angle -= a

    def stalled(self) -> bool:
        """Whether the observed window spans ``stall_time`` and the end effector came closer to
        the goal by at most ``ratio`` of what the attraction asked, in position and in
        orientation: each part either within its tolerance or stalled, and one of them stalled."""
        samples = self._samples
        if not samples or samples[-1][0] - samples[0][0] < self.stall_time:
            return False
        (_, d0, a0, _, _), (_, d1, a1, last_d, last_a) = samples[0], samples[-1]
        # The last step's ask has not been executed yet when its state is recorded.
        asked_distance, asked_angle = self._asked_distance - last_d, self._asked_angle - last_a
        position = _stalled(d0, d1, asked_distance, self.ratio, self.tolerance)
        orientation = _stalled(a0, a1, asked_angle, self.ratio, self.rot_tolerance)
        parts = (position, orientation)
        return True in parts and False not in parts


#: A part of the pose asked less than this share of its goal tolerance over the window is not
#: judged: that is the task slowed nearly to a stop (SSM), not a stall. Half: the attraction's
#: own floor speed (``start_speed_floor``) still asks 3.9 mm in 1.5 s, above it.
MIN_ASKED_SHARE = 0.5


def _stalled(before: float, after: float, asked: float, ratio: float, tolerance: float) -> bool | None:
    """One part of the pose: None when it is done (within ``tolerance``), False when it
    progressed or was asked too little to tell, True when it was asked for progress and made at
    most ``ratio`` of it."""
    if after <= tolerance:
        return None
    return asked > MIN_ASKED_SHARE * tolerance and before - after <= ratio * asked


def joint_goal_reference(error: np.ndarray, gain: float, speed: float) -> np.ndarray:
    """The joint velocity (nv,) rad/s that leads to the joint goal: ``gain`` (1/s) times the
    ``error`` (nv,) rad from the configuration to the goal, scaled down as a whole, direction
    kept, so that no joint is asked more than ``speed`` (rad/s)."""
    reference = gain * error
    largest = float(np.max(np.abs(reference), initial=0.0))
    return reference if largest <= speed else reference * (speed / largest)
