"""Obstacle primitives (points, spheres, capsules, a tracked human arm) and their packed form.

Every primitive is a capsule: the set of points within ``radius`` of the segment ``a``-``b``.
A sphere is a capsule with ``a == b``, a point a sphere of radius 0. Positions are in the world
frame (the robot base frame, z up) in metres, velocities in m/s.

The primitives are frozen and validated once, at construction; :func:`pack_obstacles` turns a
caller's list of them into the flat arrays of an :class:`ObstacleSet`, which is what the
per-step distance computation (:mod:`vpf_qp.distance`) reads.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field

import numpy as np

from .errors import InputError
from .validation import as_finite_array, as_point, as_positive

#: Largest radius accepted for a sphere or capsule (m). Anything larger around a manipulator
#: whose reach is about a metre is a unit error (mm given as m) rather than an obstacle.
MAX_RADIUS = 2.0

#: Largest speed accepted for any obstacle point (m/s). A human hand moves at up to about
#: 2 m/s (the approach speed of ISO 13855) and even a thrown object near a cell rarely reaches
#: 10 m/s; a larger value is a unit error (mm/s) or a tracker glitch, and feeding it to the
#: look-ahead would make the planner react to an obstacle that is not there.
MAX_SPEED = 10.0

#: Largest radius accepted for a human-arm segment (m): the widest adult upper arm is about
#: 0.07 m in radius, so 0.2 m leaves room for a padded envelope but catches unit errors.
MAX_ARM_RADIUS = 0.2

#: Longest human-arm segment accepted (m). An adult upper arm is about 0.35 m; a longer
#: segment means positions in the wrong unit or a tracker that swapped joints.
MAX_ARM_SEGMENT = 1.0

#: Largest distance from the robot base accepted for an obstacle point (m). A cell is a few
#: metres across; a point 100 m away is a unit error or a tracker's "no value" sentinel, and
#: squaring such coordinates in the distance computation would overflow.
MAX_POSITION = 100.0

ARM_JOINTS = ("shoulder", "elbow", "wrist", "hand")
ARM_SEGMENTS = ("upper_arm", "forearm", "hand")


def _frozen(arr: np.ndarray) -> np.ndarray:
    """Make ``arr`` read-only so that a frozen dataclass holding it is really immutable."""
    arr.setflags(write=False)
    return arr


def _packed_row(a: np.ndarray, b: np.ndarray, radius: float, endpoint_velocities: np.ndarray) -> np.ndarray:
    """A primitive's row (1, 13) of an :class:`ObstacleSet`: ``a`` (3), ``b`` (3), the radius,
    the velocities of ``a`` (3) and ``b`` (3). Built once at construction, so that
    :func:`pack_obstacles` is a single concatenation per control step."""
    return _frozen(np.concatenate((a, b, (radius,), endpoint_velocities.reshape(6)))[None])


def _radius(name: str, value, upper: float) -> float:
    r = as_positive(name, value, allow_zero=True)
    if r > upper:
        raise InputError(f"{name}: radius {r} m is above {upper} m (a unit error?)")
    return r


def _position(name: str, value) -> np.ndarray:
    """A finite world point (m) within :data:`MAX_POSITION` of the base, as a fresh array."""
    p = as_point(name, value).copy()
    if np.max(np.abs(p)) > MAX_POSITION:
        raise InputError(f"{name}: {p.tolist()} is more than {MAX_POSITION} m from the base (not metres?)")
    return p


def _speed_checked(name: str, vel: np.ndarray) -> np.ndarray:
    speed = float(np.max(np.linalg.norm(vel, axis=-1)))
    if speed > MAX_SPEED:
        raise InputError(f"{name}: speed {speed:.3g} m/s is above {MAX_SPEED} m/s (a unit error or tracker glitch?)")
    return vel


@dataclass(frozen=True, eq=False)
class Sphere:
    """A ball of ``radius`` (m) around ``center`` (world, m); radius 0 is a point.

    ``velocity`` is None for a static sphere or its translational velocity (3,) in m/s.
    Refused with :class:`InputError`: wrong shapes, NaN/inf, a negative radius, a radius above
    :data:`MAX_RADIUS` (2 m) and a speed above :data:`MAX_SPEED` (10 m/s, see there why).
    """

    center: np.ndarray
    radius: float
    velocity: np.ndarray | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _frozen(_position("center", self.center)))
        object.__setattr__(self, "radius", _radius("radius", self.radius, MAX_RADIUS))
        if self.velocity is not None:
            vel = _speed_checked("velocity", as_point("velocity", self.velocity).copy())
            object.__setattr__(self, "velocity", _frozen(vel))
        object.__setattr__(self, "_packed", _packed_row(self.center, self.center, self.radius, self.endpoint_velocities))

    @property
    def endpoint_velocities(self) -> np.ndarray:
        """(2, 3) velocity of both (coincident) endpoints, m/s; zeros when static."""
        return np.zeros((2, 3)) if self.velocity is None else np.stack([self.velocity, self.velocity])


@dataclass(frozen=True, eq=False)
class Capsule:
    """Points within ``radius`` (m) of the segment ``a``-``b`` (world, m).

    ``velocity`` is None (static), a (3,) translational velocity, or a (2, 3) array whose rows
    are the velocities of ``a`` and ``b`` (m/s): a rotating forearm has different endpoint
    velocities, and a point of the axis at parameter t moves with their linear interpolation.
    ``a == b`` is allowed (a sphere). Refused with :class:`InputError`: wrong shapes, NaN/inf,
    a negative radius, a radius above :data:`MAX_RADIUS` (2 m) and a speed above
    :data:`MAX_SPEED` (10 m/s, see there why).
    """

    a: np.ndarray
    b: np.ndarray
    radius: float
    velocity: np.ndarray | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "a", _frozen(_position("a", self.a)))
        object.__setattr__(self, "b", _frozen(_position("b", self.b)))
        object.__setattr__(self, "radius", _radius("radius", self.radius, MAX_RADIUS))
        if self.velocity is not None:
            vel = as_finite_array("velocity", self.velocity)
            if vel.shape not in ((3,), (2, 3)):
                raise InputError(f"velocity: expected shape (3,) or (2, 3), got {vel.shape}")
            object.__setattr__(self, "velocity", _frozen(_speed_checked("velocity", vel.copy())))
        object.__setattr__(self, "_packed", _packed_row(self.a, self.b, self.radius, self.endpoint_velocities))

    @property
    def endpoint_velocities(self) -> np.ndarray:
        """(2, 3) velocities of ``a`` and ``b``, m/s; zeros when static."""
        if self.velocity is None:
            return np.zeros((2, 3))
        return np.broadcast_to(self.velocity, (2, 3)).copy()

    @classmethod
    def _from_packed(cls, row: np.ndarray, moving: bool) -> Capsule:
        """A capsule whose :class:`ObstacleSet` row (1, 13) its caller has built and checked as
        ``__post_init__`` would (the capsules of a :class:`HumanArm`): its fields are views of
        the row, nothing is checked again. ``moving``: the row's velocities are the capsule's
        (else it is static, ``velocity`` None)."""
        row = _frozen(row)
        capsule = object.__new__(cls)
        object.__setattr__(capsule, "a", row[0, 0:3])
        object.__setattr__(capsule, "b", row[0, 3:6])
        object.__setattr__(capsule, "radius", float(row[0, 6]))
        object.__setattr__(capsule, "velocity", row[0, 7:13].reshape(2, 3) if moving else None)
        object.__setattr__(capsule, "_packed", row)
        return capsule


def _arm_joints(values: list) -> np.ndarray:
    """The four joint positions as a fresh (4, 3) array (m), checked as :func:`_position`
    checks one: all four at once in the common case, one by one to name a bad one."""
    try:
        stacked = np.array(values, dtype=np.float64)
    except (TypeError, ValueError):
        stacked = None
    if stacked is not None and stacked.shape == (4, 3):
        largest = np.abs(stacked).max()
        if largest <= MAX_POSITION:  # also False for NaN
            return stacked
    return np.array([_position(j, value) for j, value in zip(ARM_JOINTS, values)])


def _arm_speeds_checked(velocities: np.ndarray) -> np.ndarray:
    """``velocities`` (4, 3) m/s, refused when a joint moves faster than :data:`MAX_SPEED`,
    naming the first segment it belongs to."""
    speeds = np.sqrt(np.square(velocities).sum(axis=1))
    if speeds.max() > MAX_SPEED:
        i = min(int(np.argmax(speeds > MAX_SPEED)), len(ARM_SEGMENTS) - 1)
        _speed_checked(f"velocities of {ARM_JOINTS[i]}/{ARM_JOINTS[i + 1]}", velocities[i : i + 2])  # raises
    return velocities


def _arm_velocities(velocities) -> np.ndarray:
    if isinstance(velocities, Mapping):
        unknown = sorted(set(velocities) - set(ARM_JOINTS))
        missing = [j for j in ARM_JOINTS if j not in velocities]
        if unknown or missing:
            raise InputError(
                f"velocities: expected the keys {ARM_JOINTS}; unknown {unknown}, missing {missing}"
            )
        return np.stack([as_point(f"velocities[{j!r}]", velocities[j]) for j in ARM_JOINTS])
    return as_finite_array("velocities", velocities, (4, 3)).copy()


def _arm_radii(radii) -> np.ndarray:
    if radii is None:
        return np.array([HumanArm.DEFAULT_RADII[s] for s in ARM_SEGMENTS])
    if isinstance(radii, Mapping):
        unknown = sorted(set(radii) - set(ARM_SEGMENTS))
        if unknown:
            raise InputError(f"radii: unknown segment names {unknown}; expected some of {ARM_SEGMENTS}")
        values = [radii.get(s, HumanArm.DEFAULT_RADII[s]) for s in ARM_SEGMENTS]
        names = [f"radii[{s!r}]" for s in ARM_SEGMENTS]
        try:
            r = np.array(values, dtype=np.float64)
        except (TypeError, ValueError):
            r = None
    else:
        r = as_finite_array("radii", radii, (3,)).copy()
        names = [f"radii[{i}] ({s})" for i, s in enumerate(ARM_SEGMENTS)]
        values = list(r)
    if r is not None and r.shape == (3,) and (r > 0.0).all() and (r <= MAX_ARM_RADIUS).all():  # NaN fails
        return r
    for name, value in zip(names, values):  # name the bad one
        if _radius(name, value, MAX_ARM_RADIUS) == 0.0:
            raise InputError(f"{name}: a human arm segment needs a radius > 0")
    raise AssertionError("unreachable: a radius failed the check above")  # pragma: no cover


@dataclass(frozen=True, eq=False)
class HumanArm:
    """A tracked human arm as three capsules: upper arm, forearm and hand.

    ``shoulder``, ``elbow``, ``wrist``, ``hand`` are the tracked joint positions (world, m);
    ``hand`` is the far end of the hand envelope (knuckles or fingertips, as the tracker
    gives). The capsules are shoulder-elbow, elbow-wrist and wrist-hand.

    ``velocities`` (optional, m/s): a mapping with exactly the keys ``"shoulder"``,
    ``"elbow"``, ``"wrist"``, ``"hand"``, or a (4, 3) array in that order. Each capsule's
    endpoint velocities are the velocities of its two joints, so a forearm rotating about the
    elbow is predicted correctly to first order.

    ``radii`` (optional, m): a mapping with some of ``"upper_arm"``, ``"forearm"``, ``"hand"``
    (the others keep their default) or a 3-sequence in that order. Each must be in
    (0, :data:`MAX_ARM_RADIUS`]; a segment longer than :data:`MAX_ARM_SEGMENT` is refused.

    Default radii (:attr:`DEFAULT_RADII`) are the 95th-percentile adult male segment sizes
    of the 2012 US Army anthropometric survey (ANSUR II: Gordon et al., NATICK/TR-15/007,
    2014), so the envelope covers about 95 % of men and nearly all women:

    * upper arm 0.07 m: biceps circumference (flexed), about 0.41 m at P95, / 2 pi = 0.065 m;
    * forearm 0.06 m: forearm circumference (flexed), about 0.34 m at P95, / 2 pi = 0.054 m,
      the widest (proximal) part, which a single-radius capsule must cover;
    * hand 0.05 m: the hand is flat, so its circumference understates it; half the hand
      breadth, about 0.097 m at P95, is what a capsule along its axis must reach.

    Each value is rounded up to the next centimetre. Iterating a HumanArm yields its capsules,
    so it can stand wherever a sequence of obstacles is accepted.
    """

    shoulder: np.ndarray
    elbow: np.ndarray
    wrist: np.ndarray
    hand: np.ndarray
    velocities: np.ndarray | None = None
    radii: np.ndarray | None = None
    capsules: tuple[Capsule, Capsule, Capsule] = field(init=False)

    DEFAULT_RADII = {"upper_arm": 0.07, "forearm": 0.06, "hand": 0.05}

    def __post_init__(self) -> None:
        joints = _arm_joints([getattr(self, j) for j in ARM_JOINTS])
        vel = None if self.velocities is None else _arm_speeds_checked(_arm_velocities(self.velocities))
        radii = _arm_radii(self.radii)
        lengths = np.sqrt(np.square(joints[1:] - joints[:-1]).sum(axis=1))
        if lengths.max() > MAX_ARM_SEGMENT:
            i = int(np.argmax(lengths > MAX_ARM_SEGMENT))
            raise InputError(
                f"{ARM_JOINTS[i]}, {ARM_JOINTS[i + 1]}: the {ARM_SEGMENTS[i]} is {lengths[i]:.3g} m long, above "
                f"{MAX_ARM_SEGMENT} m (positions not in metres?)"
            )
        self._fill(joints, vel, radii)

    @classmethod
    def _from_checked(cls, joints: np.ndarray, velocities: np.ndarray, radii: np.ndarray) -> HumanArm:
        """An arm from fresh arrays its caller guarantees as ``__post_init__`` would check them:
        ``joints`` (4, 3) m within :data:`MAX_POSITION`, segments within
        :data:`MAX_ARM_SEGMENT`; ``velocities`` (4, 3) m/s within :data:`MAX_SPEED`; ``radii``
        (3,) m within (0, :data:`MAX_ARM_RADIUS`]. :class:`~vpf_qp.SkeletonTracker` builds one
        every control step from its own state, which it has checked."""
        arm = object.__new__(cls)
        arm._fill(joints, velocities, radii)
        return arm

    def _fill(self, joints: np.ndarray, velocities: np.ndarray | None, radii: np.ndarray) -> None:
        """Set the fields from checked arrays (taken over, frozen) and the three ObstacleSet rows
        in one go, with capsules that view them: nothing is checked again per capsule."""
        for j, p in zip(ARM_JOINTS, joints):
            object.__setattr__(self, j, _frozen(p))
        object.__setattr__(self, "velocities", None if velocities is None else _frozen(velocities))
        object.__setattr__(self, "radii", _frozen(radii))
        packed = np.empty((len(ARM_SEGMENTS), 13))
        packed[:, 0:3], packed[:, 3:6], packed[:, 6] = joints[:-1], joints[1:], radii
        packed[:, 7:10], packed[:, 10:13] = (0.0, 0.0) if velocities is None else (velocities[:-1], velocities[1:])
        moving = velocities is not None
        capsules = tuple(Capsule._from_packed(packed[i : i + 1], moving) for i in range(len(ARM_SEGMENTS)))
        object.__setattr__(self, "capsules", capsules)
        object.__setattr__(self, "_packed", _frozen(packed))

    def __iter__(self) -> Iterator[Capsule]:
        return iter(self.capsules)

    def __len__(self) -> int:
        return len(self.capsules)


Obstacle = Sphere | Capsule | HumanArm


@dataclass(frozen=True, eq=False)
class ObstacleSet:
    """M obstacle capsules as flat arrays, world frame: what the distance computation reads.

    ``a``, ``b`` (M, 3) axis endpoints (m); ``radius`` (M,) m; ``velocity_a``, ``velocity_b``
    (M, 3) endpoint velocities (m/s, zero for static obstacles); ``source`` (M,) int, the index
    in the caller's sequence of the primitive each row came from (a :class:`HumanArm` gives
    three rows with the same source). Build it with :func:`pack_obstacles`; the arrays are
    read-only.
    """

    a: np.ndarray
    b: np.ndarray
    radius: np.ndarray
    velocity_a: np.ndarray
    velocity_b: np.ndarray
    source: np.ndarray

    def __post_init__(self) -> None:
        m = len(self.radius)
        for name in ("a", "b", "velocity_a", "velocity_b"):
            arr = as_finite_array(name, getattr(self, name), (m, 3))
            object.__setattr__(self, name, _frozen(arr.copy()))  # never freeze the caller's array
        radius = as_finite_array("radius", self.radius, (m,)).copy()
        if m and radius.min() < 0:
            raise InputError(f"radius: must be >= 0, got {radius}")
        object.__setattr__(self, "radius", _frozen(radius))
        object.__setattr__(self, "source", _frozen(np.array(self.source, dtype=np.intp).reshape(m)))

    @classmethod
    def _from_validated(cls, a, b, radius, velocity_a, velocity_b, source) -> ObstacleSet:
        """Wrap fresh arrays built from already validated primitives, without checking again:
        :func:`pack_obstacles` runs every control step."""
        packed = object.__new__(cls)
        for name, value in zip(
            ("a", "b", "radius", "velocity_a", "velocity_b", "source"), (a, b, radius, velocity_a, velocity_b, source)
        ):
            object.__setattr__(packed, name, _frozen(value))
        return packed

    def __len__(self) -> int:
        return len(self.radius)

    @property
    def moving(self) -> bool:
        """Whether any endpoint has a nonzero velocity."""
        return bool(np.any(self.velocity_a) or np.any(self.velocity_b))

    def advanced(self, dt: float) -> ObstacleSet:
        """The set predicted ``dt`` seconds ahead (dt >= 0): each endpoint moved by its velocity.

        A first-order prediction: the velocities are kept, and a capsule whose endpoints move
        differently (a rotating forearm) changes length slightly over long horizons.
        """
        dt = as_positive("dt", dt, allow_zero=True)
        return ObstacleSet(
            self.a + dt * self.velocity_a,
            self.b + dt * self.velocity_b,
            self.radius,
            self.velocity_a,
            self.velocity_b,
            self.source,
        )

    def subset(self, rows: np.ndarray) -> ObstacleSet:
        """The rows ``rows`` (indices into this set) as a set of their own, in that order."""
        rows = np.asarray(rows, dtype=np.intp)
        return ObstacleSet._from_validated(
            self.a[rows], self.b[rows], self.radius[rows], self.velocity_a[rows], self.velocity_b[rows], self.source[rows]
        )

    def velocity_at(self, t) -> np.ndarray:
        """Velocity (m/s, world) of the axis point at segment parameter ``t``.

        ``t`` has shape (..., M) with values in [0, 1] (e.g. ``Distances.t_obstacle``, (K, M));
        the result is (..., M, 3), the linear interpolation of the endpoint velocities.
        """
        t = np.asarray(t, dtype=np.float64)
        if t.shape[-1:] != (len(self),):
            raise InputError(f"t: expected shape (..., {len(self)}), got {t.shape}")
        t = t[..., None]
        return self.velocity_a + t * (self.velocity_b - self.velocity_a)


def pack_obstacles(obstacles: Iterable[Obstacle] | ObstacleSet) -> ObstacleSet:
    """Flatten a sequence of :class:`Sphere`, :class:`Capsule` and :class:`HumanArm` into arrays.

    An empty sequence gives an empty set (M = 0); an :class:`ObstacleSet` is returned as is.
    Any other element raises :class:`InputError` naming its index and type.
    """
    if isinstance(obstacles, ObstacleSet):
        return obstacles
    if isinstance(obstacles, (Sphere, Capsule, str, bytes)) or not isinstance(obstacles, Iterable):
        raise InputError(
            f"obstacles: expected a sequence of Sphere, Capsule or HumanArm, got {type(obstacles).__name__}"
            " (wrap a single obstacle in a list; pass [] for none)"
        )
    blocks, source = [], []
    for i, item in enumerate(obstacles):
        if not isinstance(item, (Sphere, Capsule, HumanArm)):
            raise InputError(
                f"obstacles[{i}]: expected a Sphere, Capsule or HumanArm, got {type(item).__name__}"
            )
        block = item._packed
        blocks.append(block)
        source += [i] * block.shape[0]
    if not blocks:
        empty = np.zeros((0, 3))
        return ObstacleSet(empty, empty, np.zeros(0), empty, empty, np.zeros(0, dtype=np.intp))
    packed = np.concatenate(blocks)
    return ObstacleSet._from_validated(
        packed[:, 0:3], packed[:, 3:6], packed[:, 6], packed[:, 7:10], packed[:, 10:13], np.array(source, dtype=np.intp)
    )
