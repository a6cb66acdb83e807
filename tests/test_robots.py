"""Loading robots, their limits, bad input, and the envelope capsules against the meshes."""

from __future__ import annotations

import subprocess
import sys
import time

import numpy as np
import pinocchio as pin
import pytest

from vpf_qp.errors import ConfigError, InputError, UnknownNameError, VpfQpError
from vpf_qp.robots import available_robots, load_robot
from vpf_qp.robots.envelope import parse_envelope
from vpf_qp.robots.registry import collision_model, get_spec

ROBOTS = ["mico2", "jaco2", "panda", "ur5"]
NV = {"mico2": 6, "jaco2": 6, "panda": 7, "ur5": 6}
CONTINUOUS = {"mico2": [1, 0, 0, 1, 1, 1], "jaco2": [1, 0, 0, 1, 0, 1], "panda": [0] * 7, "ur5": [0] * 6}


@pytest.mark.parametrize("name", ROBOTS)
def test_load_shapes_and_limits(name):
    r = load_robot(name)
    assert r.name == name and r.nv == NV[name] == r.model.nv and r.nq == r.model.nq
    assert len(r.joint_names) == r.nv
    assert r.continuous.tolist() == [bool(c) for c in CONTINUOUS[name]]
    for arr in (r.q_lower, r.q_upper, r.dq_max, r.q_home):
        assert arr.shape == (r.nv,)
    assert np.all(np.isinf(r.q_lower[r.continuous])) and np.all(np.isinf(r.q_upper[r.continuous]))
    fin = ~r.continuous
    assert np.all(r.q_lower[fin] < r.q_upper[fin]) and np.all(np.abs(r.q_upper[fin]) <= 2 * np.pi + 1e-9)
    assert np.all((r.dq_max > 0.1) & (r.dq_max < 5))
    assert np.all((r.q_home >= r.q_lower) & (r.q_home <= r.q_upper))
    assert r.num_capsules == len(r.capsule_link) >= r.nv
    assert set(r.capsule_link.tolist()) == set(range(r.nv))  # every moving link is covered
    rng = np.random.default_rng(0)
    for _ in range(20):
        q = r.random_configuration(rng)
        assert np.all((q >= r.q_lower) & (q <= r.q_upper)) and np.all(np.abs(q[r.continuous]) <= np.pi)
    lo, hi = np.where(r.continuous, -np.pi, r.q_lower), np.where(r.continuous, np.pi, r.q_upper)
    inset = np.array([r.random_configuration(rng, inset=0.2) for _ in range(200)])
    assert np.all(inset >= lo + 0.2 * (hi - lo) - 1e-12) and np.all(inset <= hi - 0.2 * (hi - lo) + 1e-12)
    assert np.all(inset.min(0) < lo + 0.3 * (hi - lo))  # still spread over the inner range
    for bad in (-0.1, 0.5, float("nan")):
        with pytest.raises(InputError, match="inset"):
            r.random_configuration(rng, inset=bad)


def test_robot_specific_facts():
    assert np.allclose(load_robot("ur5").q_upper, [2 * np.pi] * 2 + [np.pi] + [2 * np.pi] * 3)
    mico = load_robot("mico2")
    assert np.allclose(mico.dq_max, [0.6283] * 3 + [0.8378] * 3)
    assert np.allclose(mico.q_lower[1:3], [0.87266, 0.61087]) and np.allclose(mico.q_upper[1:3], [5.41052, 5.67232])
    panda = load_robot("panda")
    assert panda.model.frames[panda._ee_id].name == "panda_hand_tcp"


def test_model_cached_but_workspace_private():
    a, b = load_robot("jaco2"), load_robot("jaco2")
    assert a.model is b.model and a._data is not b._data
    t = time.perf_counter()
    load_robot("jaco2")
    assert time.perf_counter() - t < 0.05
    qa = a.random_configuration(np.random.default_rng(1))
    a.update(qa)
    b.update(b.q_home)
    assert not np.allclose(a.ee_placement().translation, b.ee_placement().translation)


def test_unknown_name_lists_available():
    with pytest.raises(UnknownNameError) as exc:
        load_robot("kuka")
    assert isinstance(exc.value, VpfQpError)
    for name in available_robots():
        assert name in str(exc.value)


@pytest.mark.parametrize("bad", [np.zeros(5), np.zeros((6, 1)), [0, 1, 2, np.nan, 0, 0], "abc"])
def test_bad_q_raises_input_error_naming_q(bad):
    r = load_robot("mico2")
    for call in (r.update, r.ee_position, r.ee_pose, r.ee_jacobian, r.link_capsules):
        with pytest.raises(InputError, match="^q:"):
            call(bad)
    with pytest.raises(InputError, match="^q:"):
        r.integrate(bad, np.zeros(6), 0.1)
    with pytest.raises(InputError, match="^dq:"):
        r.integrate(np.zeros(6), bad, 0.1)
    with pytest.raises(InputError, match="^dt:"):
        r.integrate(np.zeros(6), np.zeros(6), np.inf)


def test_envelope_parse_errors():
    with pytest.raises(ConfigError):
        parse_envelope("x = ")
    with pytest.raises(ConfigError):
        parse_envelope("[[capsule]]\njoint='j'\na=[0,0]\nb=[0,0,0]\nradius=0.1")
    with pytest.raises(ConfigError):
        parse_envelope("[[capsule]]\njoint='j'\na=[0,0,0]\nb=[0,0,0]\nradius=-1")


@pytest.mark.parametrize("name", ROBOTS)
def test_link_capsules_match_capsule_segments(name):
    r = load_robot(name)
    q = r.random_configuration(np.random.default_rng(2))
    caps = r.link_capsules(q)
    r.update(q)
    A, B, R = r.capsule_segments()
    assert A.shape == B.shape == (r.num_capsules, 3) and R.shape == (r.num_capsules,)
    for k, (a, b, rad) in enumerate(caps):
        np.testing.assert_array_equal(a, A[k])
        np.testing.assert_array_equal(b, B[k])
        assert rad == R[k] > 0
    # the per-joint fallback (used when the oMi buffer layout cannot be checked) agrees
    view, r._view = r._view, None
    A2, B2, _ = r.capsule_segments()
    r._view = view
    np.testing.assert_allclose(A2, np.array([c[0] for c in caps]), atol=1e-15)
    np.testing.assert_allclose(B2, np.array([c[1] for c in caps]), atol=1e-15)


def _segment_distance(p, a, b):
    """(n,) distance from points p (n,3) to segment ab."""
    ab = b - a
    t = np.clip((p - a) @ ab / max(ab @ ab, 1e-300), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[:, None] * ab), axis=1)


def _vertices(obj):
    geo = obj.geometry
    if hasattr(geo, "halfSide"):
        h = np.asarray(geo.halfSide)
        return np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * h
    return np.asarray(geo.vertices())


@pytest.mark.parametrize("name", ["jaco2", "panda", "ur5"])
def test_envelope_contains_collision_mesh_vertices(name):
    robot = load_robot(name)
    model, geom = collision_model(name, lock=False)  # Panda fingers free: any opening
    data, gdata = model.createData(), pin.GeometryData(geom)
    arm = [model.getJointId(j) for j in robot.joint_names]
    rng = np.random.default_rng(3)
    verts = {i: _vertices(o) for i, o in enumerate(geom.geometryObjects) if o.parentJoint != 0}
    for _ in range(3):
        q = robot.random_configuration(rng)
        qfull = pin.neutral(model)
        for jid, angle in zip(arm, q):
            j = model.joints[jid]
            qfull[j.idx_q : j.idx_q + j.nq] = [np.cos(angle), np.sin(angle)] if j.nq == 2 else [angle]
        for jname in get_spec(name).locked:
            j = model.joints[model.getJointId(jname)]
            qfull[j.idx_q] = rng.uniform(model.lowerPositionLimit[j.idx_q], model.upperPositionLimit[j.idx_q])
        pin.forwardKinematics(model, data, qfull)
        pin.updateGeometryPlacements(model, data, geom, gdata)
        caps = robot.link_capsules(q)
        for i, v in verts.items():
            obj = geom.geometryObjects[i]
            jid = obj.parentJoint
            while jid not in arm:  # a finger: carried by the last arm joint
                jid = model.parents[jid]
            link = arm.index(jid)
            M = gdata.oMg[i]
            world = v @ M.rotation.T + M.translation
            inside = np.zeros(len(world), bool)
            for k in np.flatnonzero(robot.capsule_link == link):
                a, b, rad = caps[k]
                inside |= _segment_distance(world, a, b) <= rad + 1e-6
            assert inside.all(), f"{obj.name}: {np.count_nonzero(~inside)} vertices outside the envelope"


def test_mico2_envelope_sizes():
    r = load_robot("mico2")
    assert r.num_capsules == 6 and r.capsule_link.tolist() == list(range(6))
    caps = r.link_capsules(r.q_home)
    assert np.allclose(caps[0][0], [0, 0, 0.15675])  # the shoulder starts at joint 1
    assert all(0.07 <= 2 * rad <= 0.09 for _, _, rad in caps)  # 7-9 cm diameters
    np.testing.assert_allclose(caps[-1][0], caps[-2][1], atol=1e-12)  # hand starts at joint 6


def test_loading_from_another_directory(tmp_path):
    code = (
        "from vpf_qp.robots import load_robot, available_robots\n"
        "for n in available_robots(): r = load_robot(n); r.link_capsules(r.q_home)\n"
        "print('ok')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"


def test_difference_wraps_continuous_joints_the_shortest_way_round():
    robot = load_robot("mico2")
    q_from = robot.q_home.copy()
    q_to = q_from.copy()
    q_to[robot.continuous] += 2 * np.pi - 0.1  # almost a full turn: really -0.1
    q_to[~robot.continuous] += 0.2
    delta = robot.difference(q_from, q_to)
    np.testing.assert_allclose(delta[robot.continuous], -0.1, atol=1e-12)
    np.testing.assert_allclose(delta[~robot.continuous], 0.2, atol=1e-12)
