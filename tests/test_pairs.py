"""The pairs in reach (vpf_qp.pairs.gather), held against a direct numpy statement of the rule
and against finite differences of the pair distances."""

from __future__ import annotations

import numpy as np
import pytest

from vpf_qp.distance import capsule_distances
from vpf_qp.geometry import Capsule, Sphere, pack_obstacles
from vpf_qp.pairs import gather
from vpf_qp.robots import load_robot

REACH, MOVING_REACH = 0.2, 0.6


def random_obstacles(rng, robot, count):
    """Obstacles scattered around the arm's links, half of them moving."""
    A, B, _ = robot.capsule_segments()
    obstacles = []
    for i in range(count):
        k = rng.integers(len(A))
        centre = A[k] + rng.uniform() * (B[k] - A[k]) + rng.normal(scale=0.25, size=3)
        velocity = rng.normal(scale=0.5, size=3) if i % 2 else None
        if rng.uniform() < 0.5:
            obstacles.append(Sphere(centre, rng.uniform(0.02, 0.08), velocity=velocity))
        else:
            half = rng.normal(scale=0.1, size=3)
            obstacles.append(Capsule(centre - half, centre + half, rng.uniform(0.02, 0.06), velocity=velocity))
    return pack_obstacles(obstacles)


@pytest.mark.parametrize("name", ["mico2", "panda", "ur5"])
def test_pairs_follow_the_rule_and_their_rates_are_the_distance_derivatives(name):
    robot = load_robot(name)
    rng = np.random.default_rng(7)
    workspace = None
    for _ in range(20):
        q = robot.random_configuration(rng)
        robot.update(q)
        obstacles = random_obstacles(rng, robot, int(rng.integers(1, 6)))
        distances = capsule_distances(*robot.capsule_segments(), obstacles)
        tracked = rng.uniform(size=len(obstacles)) < 0.3  # estimated velocities: moving even when 0
        pairs, workspace = gather(robot, distances, obstacles, REACH, MOVING_REACH, workspace, tracked)

        moving = np.any(obstacles.velocity_a != 0, axis=1) | np.any(obstacles.velocity_b != 0, axis=1) | tracked
        within = (distances.distance < REACH) | ((distances.distance < MOVING_REACH) & moving[None, :])
        links, obs = np.nonzero(within)
        assert pairs.links.tolist() == links.tolist() and pairs.obstacles.tolist() == obs.tolist()
        assert np.array_equal(pairs.distance, distances.distance[links, obs])
        assert np.array_equal(pairs.index[links, obs], np.arange(links.size))
        assert np.all(pairs.index[~within] == -1)
        assert np.array_equal(pairs.table(pairs.distance), np.where(within, distances.distance, np.inf))
        assert np.array_equal(pairs.table(pairs.distance + 1.0)[links, obs], pairs.distance + 1.0)

        expected_j = robot.point_jacobians(links, distances.point_link[links, obs])
        assert np.allclose(pairs.jacobian, expected_j, rtol=0, atol=1e-12)
        normal = distances.normal[links, obs]
        assert np.allclose(pairs.rate, np.einsum("ai,ain->an", normal, expected_j), rtol=0, atol=1e-12)
        t = distances.t_obstacle[links, obs][:, None]
        v_obs = obstacles.velocity_a[obs] + t * (obstacles.velocity_b[obs] - obstacles.velocity_a[obs])
        assert np.allclose(pairs.approach, np.einsum("ai,ai->a", normal, v_obs), rtol=0, atol=1e-12)

        # The rate rows are the pair distances' derivatives along the joints (arm moving,
        # obstacles still), wherever the closest points are unique enough to differentiate.
        dq = rng.normal(size=robot.nv)
        h = 1e-6
        robot.update(robot.integrate(q, dq, h))
        moved = capsule_distances(*robot.capsule_segments(), obstacles).distance[links, obs]
        assert np.allclose((moved - pairs.distance) / h, pairs.rate @ dq, rtol=1e-3, atol=1e-4)
