"""The kinematics wrapper the planner calls every control cycle.

A :class:`Robot` holds a constant ``pinocchio.Model`` and one reusable ``pinocchio.Data``.
Joint vectors are nv angles (rad). Continuous joints, which Pinocchio stores as (cos, sin)
pairs, are converted inside the wrapper. ``update(q)`` computes everything once; the other
queries read that state. The world frame is the robot base frame.
"""

from __future__ import annotations

import ctypes
import math

import numba
import numpy as np
import pinocchio as pin

from vpf_qp.errors import ConfigError, InputError
from vpf_qp.validation import as_finite_array, as_vector

from .envelope import CapsuleSpec

# w x e_k for k = x, y, z, as rows of [w_x, w_y, w_z, 0] with signs:
# w x e_x = (0, w_z, -w_y), w x e_y = (-w_z, 0, w_x), w x e_z = (w_y, -w_x, 0).
_CROSS_ROWS = np.array([3, 2, 1, 2, 3, 0, 1, 0, 3])
_CROSS_SIGNS = np.array([0.0, 1.0, -1.0, -1.0, 0.0, 1.0, 1.0, -1.0, 0.0])[:, None]

#: (12, 6) selection matrix applied to the world Jacobian ``data.J`` (rows: linear, angular):
#: rows 0-8 give the cross-product table (J_ang x e_k)_i, row 3k + i, and rows 9-11 copy J_lin.
#: Every entry is 0 or +-1, so the product is exact and one matmul replaces a gather, a
#: multiply and two copies.
_SELECT = np.zeros((12, 6))
for _r, (_row, _sign) in enumerate(zip(_CROSS_ROWS, _CROSS_SIGNS[:, 0])):
    if _row != 3:
        _SELECT[_r, 3 + _row] = _sign
_SELECT[9:, :3] = np.eye(3)
del _r, _row, _sign

_F64 = np.dtype(np.float64)


def _placement_view(model: pin.Model, data: pin.Data) -> np.ndarray:
    """A live (njoints, 4, 3) view of ``data.oMi``: rows 0-2 the rotation's columns, row 3 the translation.

    Pinocchio stores ``oMi`` as a contiguous vector of SE3 (9 column-major rotation doubles,
    then 3 translation doubles). Reading it through this view costs nothing, whereas fetching
    each ``data.oMi[j]`` from Python costs about 2 us per joint. The layout is checked here;
    ``None`` is returned when it does not hold (another Pinocchio build), and callers then
    fall back to per-joint access.
    """
    n = model.njoints
    addr = [data.oMi[j].rotation.__array_interface__["data"][0] for j in range(n)]
    taddr = [data.oMi[j].translation.__array_interface__["data"][0] for j in range(n)]
    stride = 12 * 8
    if any(a != addr[0] + j * stride for j, a in enumerate(addr)) or any(t - a != 72 for t, a in zip(taddr, addr)):
        return None
    buf = (ctypes.c_double * (12 * n)).from_address(addr[0])
    view = np.frombuffer(buf, dtype=np.float64).reshape(n, 4, 3)
    pin.forwardKinematics(model, data, pin.randomConfiguration(model))
    for j in range(n):  # the view must agree with the official accessors
        if not (np.array_equal(view[j, :3].T, data.oMi[j].rotation) and np.array_equal(view[j, 3], data.oMi[j].translation)):
            return None
    return view


class Robot:
    """A serial manipulator: limits, forward kinematics, Jacobians and its envelope capsules.

    Attributes (all SI): ``name``; ``model`` (constant ``pinocchio.Model``); ``nv``, ``nq``
    (Pinocchio's velocity and configuration sizes; ``nq > nv`` with continuous joints);
    ``joint_names``; ``q_lower``, ``q_upper`` (nv, rad; -inf/+inf for continuous joints);
    ``continuous`` (nv bool); ``dq_max`` (nv, rad/s); ``q_home`` (nv, rad);
    ``num_capsules`` (K) and ``capsule_link`` (K, int: index 0..nv-1 of the moving link, i.e.
    of the joint, each capsule is fixed to).
    """

    def __init__(self, name: str, model: pin.Model, ee_frame: str, q_home, capsules: list[CapsuleSpec]):
        self.name = name
        self.model = model
        self._data = model.createData()
        self.nv = model.nv
        self.nq = model.nq
        joints = [model.joints[j] for j in range(1, model.njoints)]
        if any(j.nv != 1 for j in joints):
            raise ConfigError(f"{name}: only 1-DoF joints are supported")
        self.joint_names = list(model.names)[1:]
        self.continuous = np.array([j.nq == 2 for j in joints])
        idx_q = np.array([j.idx_q for j in joints])
        self._rev_v = np.flatnonzero(~self.continuous)
        self._cont_v = np.flatnonzero(self.continuous)
        self._rev_q = idx_q[self._rev_v]
        self._cont_q = idx_q[self._cont_v]
        lo = np.asarray(model.lowerPositionLimit)[idx_q]
        hi = np.asarray(model.upperPositionLimit)[idx_q]
        self.q_lower = np.where(self.continuous, -np.inf, lo)
        self.q_upper = np.where(self.continuous, np.inf, hi)
        self.dq_max = np.asarray(model.velocityLimit, dtype=float).copy()
        for arr in (self.continuous, self.q_lower, self.q_upper, self.dq_max):
            arr.setflags(write=False)
        if not model.existFrame(ee_frame):
            raise ConfigError(f"{name}: no frame {ee_frame!r}")
        self._ee_id = model.getFrameId(ee_frame)
        self.q_home = self._checked("q_home", q_home)
        self.q_home.setflags(write=False)
        if np.any(self.q_home < self.q_lower) or np.any(self.q_home > self.q_upper):
            raise ConfigError(f"{name}: q_home outside the joint limits")

        self._qpin = pin.neutral(model)
        self._J = self._data.J  # (6, nv) WORLD-frame joint Jacobians; a live view of data.J
        # Rows 0-8: [k, (i, n)] = (J_ang[:, n] x e_k)_i; rows 9-11: J_lin. Filled by update.
        self._table = np.zeros((12, self.nv))
        self._cross = self._table[:9].reshape(3, 3 * self.nv)
        self._jlin = self._table[9:].reshape(3 * self.nv)
        # nv angles -> Pinocchio configuration as one gather from [q, cos q, sin q].
        self._qcs = np.empty((3, self.nv))
        self._qcs_flat = self._qcs.reshape(-1)
        pin_from = np.empty(self.nq, dtype=np.intp)
        pin_from[self._rev_q] = self._rev_v
        pin_from[self._cont_q] = self.nv + self._cont_v
        pin_from[self._cont_q + 1] = 2 * self.nv + self._cont_v
        self._pin_from = pin_from
        self._shape_v = (self.nv,)
        self._set_capsules(capsules)
        self._view = _placement_view(model, self._data)
        if self._view is not None:
            self._view_flat = self._view.reshape(-1, 3)
            n2 = 2 * self.num_capsules
            self._place = np.zeros((n2, 4 * model.njoints))
            for i, j in enumerate(self._end_joint):
                self._place[i, 4 * j : 4 * j + 4] = self._local_h[i, 0]
            self._ends_flat = self._ends.reshape(n2, 3)
        self.update(self.q_home)

    # -- envelope ------------------------------------------------------------------------
    def _set_capsules(self, capsules: list[CapsuleSpec]) -> None:
        model = self.model
        joint_ids = []
        for c in capsules:
            if not model.existJointName(c.joint) or model.getJointId(c.joint) == 0:
                raise ConfigError(f"{self.name}: envelope capsule on unknown moving joint {c.joint!r}")
            joint_ids.append(model.getJointId(c.joint))
        self.num_capsules = len(capsules)
        self._cap_joint = np.array(joint_ids)
        self.capsule_link = self._cap_joint - 1
        self.capsule_link.setflags(write=False)
        # Homogeneous local endpoints, a's then b's: world = [p, 1] @ view[joint].
        local = np.array([c.a for c in capsules] + [c.b for c in capsules], dtype=float)
        self._local_h = np.hstack([local, np.ones((2 * self.num_capsules, 1))])[:, None, :]
        self._end_joint = np.concatenate([self._cap_joint, self._cap_joint])
        self._radius = np.array([c.radius for c in capsules])
        self._radius.setflags(write=False)
        self._ends = np.empty((2 * self.num_capsules, 1, 3))
        self._A = self._ends[: self.num_capsules, 0]
        self._B = self._ends[self.num_capsules :, 0]
        # A point on link i moves with joints 0..i only (serial chain): column mask per capsule.
        support = np.zeros((self.num_capsules, self.nv))
        for k, j in enumerate(joint_ids):
            for s in model.supports[j][1:]:
                support[k, model.joints[s].idx_v] = 1.0
        self._support = support
        self._support.setflags(write=False)

    # -- configuration -------------------------------------------------------------------
    def _checked(self, name: str, q) -> np.ndarray:
        return as_vector(name, q, self.nv)

    def _to_pin(self, q: np.ndarray, out: np.ndarray) -> np.ndarray:
        """nv angles -> Pinocchio configuration (cos, sin for continuous joints)."""
        qcs = self._qcs
        np.copyto(qcs[0], q)
        np.cos(q, out=qcs[1])
        np.sin(q, out=qcs[2])
        out[:] = self._qcs_flat[self._pin_from]
        return out

    def integrate(self, q, dq, dt: float) -> np.ndarray:
        """Configuration reached from ``q`` (rad) after moving at ``dq`` (rad/s) for ``dt`` (s).

        Goes through ``pinocchio.integrate``. Pinocchio's (cos, sin) pairs forget how many
        turns a continuous joint has made, so the angle is unwrapped to the branch nearest
        ``q + dq*dt``: angles beyond pi stay continuous with the input.
        """
        q = self._checked("q", q)
        dq = self._checked("dq", dq)
        dt = float(as_finite_array("dt", dt, ()))
        qpin = pin.integrate(self.model, self._to_pin(q, np.empty(self.nq)), dq * dt)
        guess = q + dq * dt
        out = guess.copy()
        out[~self.continuous] = qpin[self._rev_q]
        c = self.continuous
        ang = np.arctan2(qpin[self._cont_q + 1], qpin[self._cont_q])
        out[c] = guess[c] + (ang - guess[c] + np.pi) % (2 * np.pi) - np.pi
        return out

    def difference(self, q_from: np.ndarray, q_to: np.ndarray) -> np.ndarray:
        """Joint displacement (rad) from ``q_from`` to ``q_to``: ``q_to - q_from``, wrapped into
        [-pi, pi) for continuous joints so that it is the shortest way round."""
        delta = np.asarray(q_to, dtype=float) - q_from
        delta[self.continuous] = (delta[self.continuous] + np.pi) % (2 * np.pi) - np.pi
        return delta

    @property
    def ee_frame_id(self) -> int:
        """Index of the end-effector frame in ``model.frames``."""
        return self._ee_id

    def random_configuration(self, rng: np.random.Generator, inset: float = 0.0) -> np.ndarray:
        """Uniform inside the limits (rad); continuous joints uniform in [-pi, pi]. ``inset``, a
        fraction in [0, 0.5), keeps that share of each joint's range clear at both ends: room
        for a motion that starts there."""
        if not 0.0 <= inset < 0.5:
            raise InputError(f"inset: expected a fraction in [0, 0.5), got {inset!r}")
        lo = np.where(self.continuous, -np.pi, self.q_lower)
        hi = np.where(self.continuous, np.pi, self.q_upper)
        margin = inset * (hi - lo)
        return rng.uniform(lo + margin, hi - margin)

    # -- per-cycle state -----------------------------------------------------------------
    def update(self, q, check: bool = True) -> None:
        """Forward kinematics, joint Jacobians and the end-effector placement for ``q`` (rad).

        ``computeJointJacobians`` also computes the joint placements (it runs the forward
        pass itself), so one call serves both. The cross-product table that
        ``point_jacobians`` needs is built here, once per update. ``check=False`` skips validation: for the
        planner's inner loop, which passes its own finite (nv,) float arrays.
        """
        # Fast acceptance of the common case (a finite float64 (nv,) array); anything else,
        # or a sum of squares that overflows, goes through the full validation.
        if check and not (
            type(q) is np.ndarray and q.dtype == _F64 and q.shape == self._shape_v and math.isfinite(np.dot(q, q))
        ):
            q = self._checked("q", q)
        qpin = self._to_pin(q, self._qpin)
        pin.computeJointJacobians(self.model, self._data, qpin)
        pin.updateFramePlacement(self.model, self._data, self._ee_id)
        np.dot(_SELECT, self._J, out=self._table)

    def ee_placement(self) -> pin.SE3:
        """After ``update``: the end-effector frame's placement in world (a copy)."""
        return pin.SE3(self._data.oMf[self._ee_id])

    def ee_jacobian_world(self, out: np.ndarray | None = None) -> np.ndarray:
        """After ``update``: (6, nv) end-effector Jacobian, LOCAL_WORLD_ALIGNED.

        Rows 0-2: velocity of the frame origin in world axes (m/s per rad/s); rows 3-5:
        angular velocity in world axes (rad/s per rad/s).
        """
        J = pin.getFrameJacobian(self.model, self._data, self._ee_id, pin.LOCAL_WORLD_ALIGNED)
        if out is None:
            return J
        out[...] = J
        return out

    def capsule_segments(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """After ``update``: world endpoints ``A``, ``B`` (K, 3) in m and radii ``R`` (K,).

        The arrays are views of buffers this robot reuses: the next ``update`` +
        ``capsule_segments`` overwrites them; copy to keep. Do not write to them.
        """
        if self._view is not None:
            # One (2K, 4 njoints) x (4 njoints, 3) product: row i of _place holds capsule end
            # i's homogeneous local point in the 4 columns of its joint, zeros elsewhere.
            np.dot(self._place, self._view_flat, out=self._ends_flat)
        else:
            oMi = self._data.oMi
            for i, j in enumerate(self._end_joint):
                self._ends[i, 0] = oMi[int(j)].act(self._local_h[i, 0, :3])
        return self._A, self._B, self._radius

    def point_jacobians(self, capsule_index, points, out: np.ndarray | None = None) -> np.ndarray:
        """After ``update``: (m, 3, nv) translational Jacobians of world points (m).

        ``points[i]`` is taken as rigidly attached to the link of capsule ``capsule_index[i]``;
        row block i maps joint velocities (rad/s) to that point's world velocity (m/s).
        With ``data.J`` the world-frame (origin) Jacobian, J_p = J_lin + J_ang x p, masked to
        the joints that move the link (:func:`point_jacobian_into`).
        """
        pts = np.asarray(points, dtype=_F64).reshape(-1, 3)
        idx = np.asarray(capsule_index, dtype=np.intp).reshape(-1)
        if idx.shape[0] != pts.shape[0] or (idx.size and not 0 <= idx.min() <= idx.max() < self.num_capsules):
            raise InputError(
                f"capsule_index: expected {pts.shape[0]} capsule indices in [0, {self.num_capsules}), got {idx.tolist()}"
            )
        if out is None:
            out = np.empty((pts.shape[0], 3, self.nv))
        _point_jacobians(self._cross, self._jlin, self._support, idx, pts, out)
        return out

    def joint_jacobians(self) -> np.ndarray:
        """After ``update``: (6, nv) joint Jacobians, Pinocchio's WORLD frame: column j is joint
        j's unit twist, rows 0-2 the velocity of the point at the world origin (m/s per rad/s,
        or per m/s for a prismatic joint), rows 3-5 the angular velocity (rad/s per rad/s). A
        live view; do not write to it."""
        return self._J

    def joint_origins(self) -> np.ndarray:
        """After ``update``: (nv, 3) world positions (m) of the joints' frame origins, joint 0
        (the base's) first. A copy."""
        if self._view is not None:
            return self._view[1:, 3].copy()
        return np.array([self._data.oMi[j].translation for j in range(1, self.model.njoints)])

    def point_jacobian_tables(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """After ``update``: what :func:`point_jacobian_into` reads, for compiled callers that
        build point Jacobians themselves: the cross-product table (3, 3 nv), the linear part
        (3 nv,) and the (K, nv) mask of the joints that move each capsule. Live views; do not
        write to them."""
        return self._cross, self._jlin, self._support

    # -- public, validating, allocating forms ---------------------------------------------
    def ee_position(self, q) -> np.ndarray:
        """End-effector position in world (3,), m."""
        self.update(q)
        return self._data.oMf[self._ee_id].translation.copy()

    def ee_pose(self, q) -> pin.SE3:
        """End-effector frame placement in world."""
        self.update(q)
        return self.ee_placement()

    def ee_jacobian(self, q) -> np.ndarray:
        """(6, nv) end-effector Jacobian at ``q``, LOCAL_WORLD_ALIGNED (see ee_jacobian_world)."""
        self.update(q)
        return self.ee_jacobian_world()

    def link_capsules(self, q) -> list[tuple[np.ndarray, np.ndarray, float]]:
        """The envelope at ``q``: a list of ``(a, b, radius)``, endpoints in world (m)."""
        self.update(q)
        A, B, R = self.capsule_segments()
        return [(A[k].copy(), B[k].copy(), float(R[k])) for k in range(self.num_capsules)]

    def __repr__(self) -> str:
        return f"Robot({self.name!r}, nv={self.nv}, capsules={self.num_capsules})"


@numba.njit(cache=True, nogil=True)
def point_jacobian_into(cross: np.ndarray, linear: np.ndarray, support: np.ndarray, point: np.ndarray, out: np.ndarray) -> None:
    """``out`` (3, nv) = the translational Jacobian (m/s per rad/s) of world ``point`` (3,) m
    on a link: ``J_lin + J_ang x p`` with the tables of :meth:`Robot.point_jacobian_tables`
    (``cross`` (3, 3 nv): row k holds ``J_ang x e_k``; ``linear`` (3 nv,)), times the link's
    joint mask ``support`` (nv,)."""
    nv = out.shape[1]
    for i in range(3):
        for j in range(nv):
            c = i * nv + j
            out[i, j] = (linear[c] + point[0] * cross[0, c] + point[1] * cross[1, c] + point[2] * cross[2, c]) * support[j]


@numba.njit(cache=True, nogil=True)
def _point_jacobians(cross, linear, support, capsule_index, points, out) -> None:
    for n in range(points.shape[0]):
        point_jacobian_into(cross, linear, support[capsule_index[n]], points[n], out[n])
