"""The step's (link capsule, obstacle) pairs within reach, with their gap rates.

What the fields and the distance rows need of a pair: its distance, the Jacobian of the
arm's closest point, the rate ``n^T J_p`` at which joint velocities change the gap and the
obstacle's own closing speed ``n^T v_obs``. All of it comes from one compiled loop over the
(K, M) pairs (numba), into a :class:`PairWorkspace` the planner keeps: the gathers, point
Jacobians and products as numpy calls cost a microsecond or more each on these tiny arrays.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from .distance import Distances
from .geometry import ObstacleSet
from .robots.robot import point_jacobian_into


@dataclass(frozen=True)
class Pairs:
    """The pairs within reach of the fields or the dampers, ``m`` of them, world frame.

    ``links``, ``obstacles`` (m,) indices; ``index`` (K, M) the pair number of each (link,
    obstacle), -1 for pairs out of reach; ``distance`` (m,) m; ``jacobian`` (m, 3, nv) of the
    arm's closest points (m/s per rad/s); ``rate`` (m, nv) the rows ``n^T J`` (each pair
    distance's rate per joint velocity, m/s per rad/s) and ``approach`` (m,) ``n^T v_obs`` (how
    fast each obstacle closes the gap by itself, m/s); ``all_normals``, ``all_points`` the
    (K, M, 3) normals and closest link points of every pair; ``own_table`` (K, M) the pairs'
    distances at their places, inf out of reach (see :meth:`table`). The arrays are views of
    the workspace that :func:`gather` filled: valid until its next call.
    """

    links: np.ndarray
    obstacles: np.ndarray
    index: np.ndarray
    distance: np.ndarray
    jacobian: np.ndarray
    rate: np.ndarray
    approach: np.ndarray
    all_normals: np.ndarray
    all_points: np.ndarray
    own_table: np.ndarray

    def table(self, distance: np.ndarray) -> np.ndarray:
        """(K, M) pair distances (m) for the fields: ``distance`` (m,), one per pair (the pairs'
        own, or as the look-ahead predicts them), at the pairs' places and inf elsewhere. The
        pairs' own :attr:`distance` array gives the table :func:`gather` filled; any other a new
        one."""
        if distance is self.distance:
            return self.own_table
        full = np.full(self.index.shape, np.inf)
        full[self.links, self.obstacles] = distance
        return full


class PairWorkspace:
    """Output arrays for up to K M pairs of an arm with ``nv`` joints, reused while (K, M) holds."""

    def __init__(self, k: int, m: int, nv: int) -> None:
        n = k * m
        self.shape = (k, m)
        self.index = np.empty((k, m), dtype=np.intp)
        self.table = np.empty((k, m))
        self.links = np.empty(n, dtype=np.intp)
        self.obstacles = np.empty(n, dtype=np.intp)
        self.distance = np.empty(n)
        self.jacobian = np.empty((n, 3, nv))
        self.rate = np.empty((n, nv))
        self.approach = np.empty(n)


def gather(
    robot, distances: Distances, obstacles: ObstacleSet, reach: float, moving_reach: float,
    workspace: PairWorkspace | None = None, tracked: np.ndarray | None = None,
) -> tuple[Pairs, PairWorkspace]:
    """The pairs closer than ``reach`` (m), and those closer than ``moving_reach`` (m) whose
    obstacle moves (a person closes a gap at up to 2 m/s, a static obstacle only by the arm's
    own motion), in (link, obstacle) order. ``tracked`` (M,) bool, optional: the obstacle rows
    whose velocities are estimates (a tracked person), which count as moving even when their
    velocity reads 0.

    ``robot`` is a :class:`vpf_qp.robots.Robot` after ``update``; ``distances`` its capsules'
    distances to ``obstacles``. Returns the pairs and the workspace they live in (a new one
    when ``workspace`` does not fit), to pass back next time.
    """
    k, m = distances.shape
    if workspace is None or workspace.shape != (k, m) or workspace.rate.shape[1] != robot.nv:
        workspace = PairWorkspace(k, m, robot.nv)
    cross, linear, support = robot.point_jacobian_tables()
    ws = workspace
    if tracked is None:
        tracked = np.zeros(m, dtype=bool)
    count = _gather(
        distances.distance, distances.t_obstacle, distances.normal, distances.point_link,
        obstacles.velocity_a, obstacles.velocity_b, tracked, reach, moving_reach, cross, linear, support,
        ws.index, ws.table, ws.links, ws.obstacles, ws.distance, ws.jacobian, ws.rate, ws.approach,
    )
    pairs = Pairs(
        links=ws.links[:count], obstacles=ws.obstacles[:count], index=ws.index, distance=ws.distance[:count],
        jacobian=ws.jacobian[:count], rate=ws.rate[:count], approach=ws.approach[:count],
        all_normals=distances.normal, all_points=distances.point_link, own_table=ws.table,
    )
    return pairs, workspace


@numba.njit(cache=True, nogil=True)
def _gather(
    distance, t_obstacle, normal, point_link, velocity_a, velocity_b, tracked, reach, moving_reach,
    cross, linear, support, index, table, links, obstacles, pair_distance, jacobian, rate, approach,
) -> int:
    """Fill the first ``count`` pair rows, ``index`` and ``table``; returns ``count``.

    The point Jacobians come from the robot's tables (``point_jacobian_into``); the obstacle's
    velocity at its closest point interpolates its end velocities at ``t_obstacle``.
    """
    nv = rate.shape[1]
    moving = np.empty(distance.shape[1], dtype=np.bool_)
    for m in range(distance.shape[1]):
        moving[m] = tracked[m]
        for i in range(3):
            moving[m] |= velocity_a[m, i] != 0.0 or velocity_b[m, i] != 0.0
    count = 0
    for k in range(distance.shape[0]):
        for m in range(distance.shape[1]):
            d = distance[k, m]
            if not (d < reach or (moving[m] and d < moving_reach)):
                index[k, m] = -1
                table[k, m] = np.inf
                continue
            index[k, m] = count
            table[k, m] = d
            links[count], obstacles[count], pair_distance[count] = k, m, d
            t = t_obstacle[k, m]
            closing = 0.0
            for i in range(3):
                v_obs = velocity_a[m, i] + t * (velocity_b[m, i] - velocity_a[m, i])
                closing += normal[k, m, i] * v_obs
            approach[count] = closing
            J = jacobian[count]
            point_jacobian_into(cross, linear, support[k], point_link[k, m], J)
            for j in range(nv):
                rate[count, j] = normal[k, m, 0] * J[0, j] + normal[k, m, 1] * J[1, j] + normal[k, m, 2] * J[2, j]
            count += 1
    return count
