"""Obstacle primitives: construction, validation, the human arm, packing and prediction."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from vpf_qp.errors import InputError
from vpf_qp.geometry import (
    MAX_SPEED,
    Capsule,
    HumanArm,
    ObstacleSet,
    Sphere,
    pack_obstacles,
)

SHOULDER, ELBOW, WRIST, HAND = [0.0, 0.0, 1.4], [0.0, 0.3, 1.2], [0.25, 0.3, 1.2], [0.4, 0.3, 1.2]


def arm(**kwargs) -> HumanArm:
    return HumanArm(SHOULDER, ELBOW, WRIST, HAND, **kwargs)


# --- Sphere and Capsule ----------------------------------------------------------------------


def test_sphere_and_capsule_store_frozen_copies():
    center = np.array([1.0, 2.0, 3.0])
    s = Sphere(center, 0.1, velocity=[0.1, 0.0, 0.0])
    center[0] = 9.0  # the caller's array is copied, not kept
    assert s.center.tolist() == [1.0, 2.0, 3.0]
    assert s.radius == 0.1 and isinstance(s.radius, float)
    with pytest.raises(ValueError):
        s.center[0] = 0.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.radius = 0.2
    c = Capsule([0, 0, 0], [0, 0, 1], 0.05)
    assert c.velocity is None
    assert np.array_equal(c.endpoint_velocities, np.zeros((2, 3)))
    with pytest.raises(ValueError):
        c.a[2] = 1.0


def test_point_is_a_sphere_of_radius_zero():
    p = Sphere([0.5, 0.0, 0.2], 0.0)
    assert p.radius == 0.0


def test_capsule_velocity_forms():
    rigid = Capsule([0, 0, 0], [1, 0, 0], 0.05, velocity=[0.0, 0.2, 0.0])
    assert np.array_equal(rigid.endpoint_velocities, [[0.0, 0.2, 0.0], [0.0, 0.2, 0.0]])
    rotating = Capsule([0, 0, 0], [1, 0, 0], 0.05, velocity=[[0, 0, 0], [0, 1.0, 0]])
    assert np.array_equal(rotating.endpoint_velocities, [[0, 0, 0], [0, 1.0, 0]])
    assert np.array_equal(Sphere([0, 0, 0], 0.1, [1, 2, 0]).endpoint_velocities, [[1, 2, 0], [1, 2, 0]])


@pytest.mark.parametrize(
    ("factory", "name"),
    [
        (lambda: Sphere([0, 0], 0.1), "center"),
        (lambda: Sphere([0, np.nan, 0], 0.1), "center"),
        (lambda: Sphere([0, 0, 0], -0.1), "radius"),
        (lambda: Sphere([0, 0, 0], np.inf), "radius"),
        (lambda: Sphere([0, 0, 0], np.nan), "radius"),
        (lambda: Sphere([0, 0, 0], "big"), "radius"),
        (lambda: Sphere([0, 0, 0], 2.5), "radius"),
        (lambda: Sphere([0, 0, 0], 0.1, velocity=[0, 0]), "velocity"),
        (lambda: Sphere([0, 0, 0], 0.1, velocity=[0, np.inf, 0]), "velocity"),
        (lambda: Sphere([0, 0, 0], 0.1, velocity=[0, 0, 12.0]), "velocity"),
        (lambda: Capsule([0, 0, np.inf], [0, 0, 1], 0.1), "a"),
        (lambda: Capsule([0, 0, 0], [[0, 0, 1]], 0.1), "b"),
        (lambda: Capsule([0, 0, 0], [0, 0, 1], -1e-3), "radius"),
        (lambda: Capsule([0, 0, 0], [0, 0, 1], 150.0), "radius"),  # mm given as m
        (lambda: Capsule([0, 0, 0], [0, 0, 1], 0.1, velocity=np.zeros((3, 3))), "velocity"),
        (lambda: Capsule([0, 0, 0], [0, 0, 1], 0.1, velocity=[[0, 0, 0], [0, np.nan, 0]]), "velocity"),
        (lambda: Capsule([0, 0, 0], [0, 0, 1], 0.1, velocity=[[0, 0, 0], [800.0, 0, 0]]), "velocity"),
    ],
)
def test_refusals_name_the_argument(factory, name):
    with pytest.raises(InputError) as info:
        factory()
    assert str(info.value).startswith(f"{name}:")


def test_speed_limit_is_inclusive():
    Sphere([0, 0, 0], 0.1, velocity=[MAX_SPEED, 0, 0])
    with pytest.raises(InputError, match="m/s"):
        Sphere([0, 0, 0], 0.1, velocity=[MAX_SPEED * 1.001, 0, 0])


# --- HumanArm --------------------------------------------------------------------------------


def test_human_arm_builds_three_capsules_with_default_radii():
    h = arm()
    upper, fore, hand = h.capsules
    assert np.array_equal(upper.a, SHOULDER) and np.array_equal(upper.b, ELBOW)
    assert np.array_equal(fore.a, ELBOW) and np.array_equal(fore.b, WRIST)
    assert np.array_equal(hand.a, WRIST) and np.array_equal(hand.b, HAND)
    assert [c.radius for c in h.capsules] == [0.07, 0.06, 0.05]
    assert HumanArm.DEFAULT_RADII == {"upper_arm": 0.07, "forearm": 0.06, "hand": 0.05}
    assert all(c.velocity is None for c in h)
    assert len(h) == 3 and list(h) == list(h.capsules)


def test_human_arm_velocities_mapping_and_array_agree():
    vel = {"shoulder": [0, 0, 0], "elbow": [0, 0.1, 0], "wrist": [0, 0.5, 0], "hand": [0, 0.9, 0.1]}
    from_map = arm(velocities=vel)
    from_array = arm(velocities=np.array([vel[j] for j in ("shoulder", "elbow", "wrist", "hand")]))
    for c1, c2 in zip(from_map, from_array):
        assert np.array_equal(c1.endpoint_velocities, c2.endpoint_velocities)
    upper, fore, hand = from_map.capsules
    assert np.array_equal(upper.endpoint_velocities, [[0, 0, 0], [0, 0.1, 0]])
    assert np.array_equal(fore.endpoint_velocities, [[0, 0.1, 0], [0, 0.5, 0]])
    assert np.array_equal(hand.endpoint_velocities, [[0, 0.5, 0], [0, 0.9, 0.1]])


@pytest.mark.parametrize("velocities", [None, np.arange(12.0).reshape(4, 3) / 10])
def test_human_arm_capsules_equal_capsules_built_alone_and_are_read_only(velocities):
    h = arm(velocities=velocities, radii=[0.08, 0.07, 0.05])
    joints = (SHOULDER, ELBOW, WRIST, HAND)
    for i, capsule in enumerate(h.capsules):
        alone = Capsule(joints[i], joints[i + 1], [0.08, 0.07, 0.05][i],
                        None if velocities is None else velocities[i : i + 2])
        assert np.array_equal(capsule.a, alone.a) and np.array_equal(capsule.b, alone.b)
        assert capsule.radius == alone.radius and type(capsule.radius) is float
        assert (capsule.velocity is None) == (alone.velocity is None)
        assert np.array_equal(capsule.endpoint_velocities, alone.endpoint_velocities)
        assert np.array_equal(capsule._packed, alone._packed)
        for value in (capsule.a, capsule.b, capsule._packed) + (() if capsule.velocity is None else (capsule.velocity,)):
            with pytest.raises(ValueError):
                value[..., 0] = 1.0
    assert np.array_equal(pack_obstacles([h]).a, pack_obstacles(list(h.capsules)).a)


def test_human_arm_radii_overrides():
    assert [c.radius for c in arm(radii={"hand": 0.06})] == [0.07, 0.06, 0.06]
    assert [c.radius for c in arm(radii=[0.08, 0.07, 0.05])] == [0.08, 0.07, 0.05]


@pytest.mark.parametrize(
    ("kwargs", "fragment"),
    [
        ({"velocities": {"shoulder": [0, 0, 0], "elbow": [0, 0, 0], "wrist": [0, 0, 0]}}, "missing ['hand']"),
        ({"velocities": {"shoulder": [0, 0, 0], "elbow": [0, 0, 0], "wrist": [0, 0, 0], "hand": [0, 0, 0], "finger": [0, 0, 0]}}, "unknown ['finger']"),
        ({"velocities": np.zeros((3, 3))}, "velocities: expected shape (4, 3)"),
        ({"velocities": {"shoulder": [0, 0, 0], "elbow": [0, 0, 0], "wrist": [0, np.nan, 0], "hand": [0, 0, 0]}}, "velocities['wrist']"),
        ({"velocities": [[0, 0, 0], [0, 0, 0], [0, 0, 0], [0, 0, 40.0]]}, "velocities of wrist/hand"),
        ({"radii": {"hand": 5.0}}, "radii['hand']"),
        ({"radii": {"hand": 0.0}}, "radii['hand']"),
        ({"radii": {"thumb": 0.02}}, "unknown segment names ['thumb']"),
        ({"radii": [0.07, 0.25, 0.05]}, "radii[1] (forearm)"),
        ({"radii": [0.07, 0.05]}, "radii: expected shape"),
    ],
)
def test_human_arm_refusals(kwargs, fragment):
    with pytest.raises(InputError) as info:
        arm(**kwargs)
    assert fragment in str(info.value)


def test_human_arm_refuses_bad_joints_and_unit_errors():
    with pytest.raises(InputError, match="^elbow:"):
        HumanArm(SHOULDER, [0, np.nan, 1.2], WRIST, HAND)
    mm = [1000 * np.asarray(p) for p in (SHOULDER, ELBOW, WRIST, HAND)]
    with pytest.raises(InputError, match="^shoulder:.*not metres"):  # 1.4 km from the base
        HumanArm(*mm)
    cm = [np.asarray(SHOULDER) + 10 * (np.asarray(p) - SHOULDER) for p in (SHOULDER, ELBOW, WRIST, HAND)]
    with pytest.raises(InputError, match="upper_arm"):  # near the base, but a 3 m upper arm
        HumanArm(*cm)


# --- pack_obstacles --------------------------------------------------------------------------


def test_pack_mixed_sequence_flattens_the_arm_and_records_sources():
    sphere = Sphere([1, 0, 0.5], 0.1, velocity=[0, 0, -0.2])
    capsule = Capsule([0, 1, 0], [0, 1, 1], 0.05, velocity=[[0, 0, 0], [0.3, 0, 0]])
    h = arm()
    obs = pack_obstacles([sphere, h, capsule])
    assert len(obs) == 5
    assert obs.source.tolist() == [0, 1, 1, 1, 2]
    assert np.array_equal(obs.a[0], sphere.center) and np.array_equal(obs.b[0], sphere.center)
    assert np.array_equal(obs.a[1:4], [SHOULDER, ELBOW, WRIST])
    assert np.array_equal(obs.b[1:4], [ELBOW, WRIST, HAND])
    assert obs.radius.tolist() == [0.1, 0.07, 0.06, 0.05, 0.05]
    assert np.array_equal(obs.velocity_a[0], [0, 0, -0.2]) and np.array_equal(obs.velocity_b[0], [0, 0, -0.2])
    assert np.array_equal(obs.velocity_a[4], [0, 0, 0]) and np.array_equal(obs.velocity_b[4], [0.3, 0, 0])
    assert not np.any(obs.velocity_a[1:4]) and obs.moving
    for name in ("a", "b", "radius", "velocity_a", "velocity_b", "source"):
        assert not getattr(obs, name).flags.writeable


def test_pack_accepts_a_bare_arm_tuples_and_generators():
    assert pack_obstacles(arm()).source.tolist() == [0, 1, 2]
    assert len(pack_obstacles(tuple([Sphere([0, 0, 0], 0.1)]))) == 1
    assert len(pack_obstacles(Sphere([0, 0, i], 0.1) for i in range(3))) == 3


def test_pack_empty_sequence():
    obs = pack_obstacles([])
    assert len(obs) == 0 and not obs.moving
    assert obs.a.shape == (0, 3) and obs.b.shape == (0, 3) and obs.radius.shape == (0,)
    assert obs.velocity_a.shape == (0, 3) and obs.source.shape == (0,)
    assert len(obs.advanced(0.1)) == 0


def test_pack_returns_an_obstacle_set_unchanged():
    obs = pack_obstacles([Sphere([0, 0, 0], 0.1)])
    assert pack_obstacles(obs) is obs


@pytest.mark.parametrize(
    ("obstacles", "fragment"),
    [
        ([Sphere([0, 0, 0], 0.1), (0.0, 0.0, 0.0)], "obstacles[1]: expected a Sphere, Capsule or HumanArm, got tuple"),
        ([np.zeros(3)], "obstacles[0]: expected a Sphere, Capsule or HumanArm, got ndarray"),
        (None, "got NoneType"),
        (Sphere([0, 0, 0], 0.1), "wrap a single obstacle in a list"),
        ("sphere", "got str"),
    ],
)
def test_pack_refuses_other_things(obstacles, fragment):
    with pytest.raises(InputError) as info:
        pack_obstacles(obstacles)
    assert fragment in str(info.value)


def test_obstacle_set_validates_direct_construction_without_freezing_the_callers_arrays():
    a = np.zeros((1, 3))
    obs = ObstacleSet(a, np.ones((1, 3)), np.array([0.1]), np.zeros((1, 3)), np.zeros((1, 3)), [0])
    assert a.flags.writeable and not obs.a.flags.writeable
    with pytest.raises(InputError, match="^b:"):
        ObstacleSet(a, np.full((1, 3), np.nan), [0.1], a, a, [0])
    with pytest.raises(InputError, match="^velocity_a:"):
        ObstacleSet(a, a, [0.1], np.zeros((2, 3)), a, [0])
    with pytest.raises(InputError, match="^radius:"):
        ObstacleSet(a, a, [-0.1], a, a, [0])


# --- prediction ------------------------------------------------------------------------------


def test_advanced_moves_endpoints_by_their_velocities():
    vel = np.array([[0, 0, 0], [0, 0.2, 0], [0, 0.6, 0], [0.1, 1.0, 0]])
    obs = pack_obstacles([Sphere([1, 0, 0], 0.1, velocity=[0, 0, 1.0]), arm(velocities=vel)])
    ahead = obs.advanced(0.5)
    assert np.allclose(ahead.a[0], [1, 0, 0.5]) and np.allclose(ahead.b[0], [1, 0, 0.5])
    assert np.allclose(ahead.a[1:], np.array([SHOULDER, ELBOW, WRIST]) + 0.5 * vel[:3])
    assert np.allclose(ahead.b[1:], np.array([ELBOW, WRIST, HAND]) + 0.5 * vel[1:])
    assert np.array_equal(ahead.velocity_a, obs.velocity_a) and np.array_equal(ahead.source, obs.source)
    assert np.array_equal(ahead.radius, obs.radius)
    assert np.array_equal(obs.advanced(0.0).a, obs.a)
    assert np.allclose(obs.advanced(0.2).advanced(0.3).a, ahead.a)
    for bad in (-0.1, np.nan, np.inf):
        with pytest.raises(InputError, match="^dt:"):
            obs.advanced(bad)


def test_velocity_at_interpolates_endpoint_velocities():
    obs = pack_obstacles(
        [
            Capsule([0, 0, 0], [1, 0, 0], 0.05, velocity=[[0, 0, 0], [0, 2.0, 0]]),
            Sphere([0, 0, 1], 0.1, velocity=[0.5, 0, 0]),
        ]
    )
    v = obs.velocity_at([0.25, 0.7])
    assert v.shape == (2, 3)
    assert np.allclose(v, [[0, 0.5, 0], [0.5, 0, 0]])
    grid = obs.velocity_at(np.array([[0.0, 0.0], [1.0, 1.0], [0.5, 0.3]]))  # (K, M) as Distances gives
    assert grid.shape == (3, 2, 3)
    assert np.allclose(grid[:, 0, 1], [0.0, 2.0, 1.0]) and np.allclose(grid[:, 1], [0.5, 0, 0])
    with pytest.raises(InputError, match="^t:"):
        obs.velocity_at([0.5, 0.5, 0.5])
