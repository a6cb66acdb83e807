"""Link-capsule to obstacle distances: the per-step hot path of the control loop.

Every link envelope and every obstacle is a capsule (segment + radius, world frame, m), so one
segment-segment closest-point computation covers capsules, spheres (zero-length segments) and
points (radius 0 as well). It is Ericson's clamped algorithm ("Real-Time Collision Detection",
2005, section 5.1.9) for all K x M pairs in one compiled loop (numba: one call of a few
microseconds where the same algorithm as numpy array operations cost some 45 ufunc calls,
40 us), with an optional preallocated workspace so a control loop does not allocate.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numba
import numpy as np

from .errors import InputError
from .geometry import Obstacle, ObstacleSet, pack_obstacles
from .validation import as_finite_array

#: Floor on the divisors |d|^2 and |d1|^2 |d2|^2 - (d1.d2)^2. A zero-length segment has
#: d = 0 exactly, so its projection numerator is exactly 0 and its parameter stays 0; a
#: parallel pair gets an arbitrary s in [0, 1], which the clamped passes below turn into a
#: closest pair (for parallel segments every point of the overlap is closest).
_FLOOR = 1e-300

#: Axis length (m) below which the normal rule treats a segment as a point.
_POINT_LIKE = 1e-10

#: Segment-to-segment distance (m) below which the axes are taken to touch and the normal
#: comes from the fallback rule (see :func:`capsule_distances`) instead of the difference of
#: the closest points, which is then dominated by rounding.
_TOUCH = 1e-12

#: sin(angle) of two axes below which they are parallel to rounding: their cross product has
#: no direction.
_PARALLEL = 1e-9


@dataclass(frozen=True, eq=False)
class Distances:
    """Closest-point data for K link capsules against M obstacle capsules, world frame.

    Every field has leading shape (K, M): ``distance`` (m, surface to surface, negative when
    penetrating), ``point_link`` and ``point_obstacle`` (K, M, 3) the closest points on the
    link's and the obstacle's surfaces (m), ``normal`` (K, M, 3) the unit vector from the
    obstacle towards the link, ``t_link`` and ``t_obstacle`` the parameters in [0, 1] of the
    closest points of the two axes (a point of the link axis is ``A + t_link (B - A)``).
    ``point_link - point_obstacle == distance * normal`` always holds.

    Also a workspace: pass it back as ``out=`` and :func:`capsule_distances` refills it in
    place (the arrays are overwritten, so copy what must outlive the next call).
    """

    distance: np.ndarray
    point_link: np.ndarray
    point_obstacle: np.ndarray
    normal: np.ndarray
    t_link: np.ndarray
    t_obstacle: np.ndarray

    @classmethod
    def empty(cls, k: int, m: int) -> Distances:
        """An uninitialised workspace for K link capsules and M obstacles."""
        km, km3 = (k, m), (k, m, 3)
        return cls(np.empty(km), np.empty(km3), np.empty(km3), np.empty(km3), np.empty(km), np.empty(km))

    @property
    def shape(self) -> tuple[int, int]:
        """(K, M)."""
        return self.distance.shape  # type: ignore[return-value]


def _link_arrays(A, B, RA) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    A = np.asarray(A, dtype=np.float64)
    B = np.asarray(B, dtype=np.float64)
    RA = np.asarray(RA, dtype=np.float64)
    k = RA.shape[0] if RA.ndim == 1 else -1
    if RA.ndim != 1 or A.shape != (k, 3) or B.shape != (k, 3):
        raise InputError(f"A, B, RA: expected shapes (K, 3), (K, 3), (K,), got {A.shape}, {B.shape}, {RA.shape}")
    return A, B, RA


def _refuse_bad_links(A: np.ndarray, B: np.ndarray, RA: np.ndarray) -> None:
    """Name the argument that made the result non-finite or the radii negative."""
    for name, value in (("A", A), ("B", B), ("RA", RA)):
        as_finite_array(name, value)
    if RA.size and RA.min() < 0:
        raise InputError(f"RA: link capsule radii must be >= 0, got {RA}")
    raise InputError("A, B: coordinates too large (above 1e150 m) for finite distances")


def capsule_distances(
    A, B, RA, obstacles: ObstacleSet | Iterable[Obstacle], out: Distances | None = None, *, check: bool = True
) -> Distances:
    """Distances between K link capsules and M obstacle capsules, all pairs at once.

    ``A``, ``B`` (K, 3) are the link axis endpoints and ``RA`` (K,) the link radii (world, m);
    ``obstacles`` an :class:`~vpf_qp.geometry.ObstacleSet` (or a sequence of primitives,
    packed on the fly). ``out`` is reused when its shape is (K, M), else a new workspace is
    allocated; use the returned object either way. With an :class:`ObstacleSet` and a
    matching ``out`` the call allocates nothing.

    Normal rule. When the axes are apart, the normal is the difference of the closest axis
    points, normalised. When they touch (closer than 1e-12 m) it is, in this order: the common
    perpendicular ``d_link x d_obstacle`` of two non-parallel axes; else a vector perpendicular
    to the link axis (its cross product with the world axis least aligned with it); else,
    for a zero-length link, perpendicular to the obstacle axis the same way; else (two
    coincident points) world +z. No sign is better than the other then (both midpoints lie on
    the axes' common plane), so none is chosen by position: the rule depends only on the axis
    directions, which keeps it deterministic and continuous while the axes stay crossed.

    Raises :class:`InputError` for wrong shapes, NaN/inf or negative link radii.
    ``check=False`` skips that validation, for a caller (the planner) that passes its own
    float64 arrays of the right shapes, finite, with radii >= 0; the result is then
    unspecified for anything else.
    """
    if check:
        A, B, RA = _link_arrays(A, B, RA)
    obs = obstacles if isinstance(obstacles, ObstacleSet) else pack_obstacles(obstacles)
    k, m = RA.shape[0], len(obs.radius)
    if out is None or out.distance.shape != (k, m):
        out = Distances.empty(k, m)
    if check and k:
        # One sum for finiteness (NaN and inf propagate into it, and so do squares that
        # overflow); RA.min() is NaN, so not >= 0, when a radius is NaN.
        flat_a, flat_b = A.reshape(-1), B.reshape(-1)
        if not (math.isfinite(float(flat_a @ flat_a + flat_b @ flat_b + RA @ RA)) and RA.min() >= 0):
            _refuse_bad_links(A, B, RA)
    if k and m:
        _segment_pairs(
            A, B, RA, obs.a, obs.b, obs.radius,
            out.distance, out.point_link, out.point_obstacle, out.normal, out.t_link, out.t_obstacle,
        )
    return out


@numba.njit(cache=True, nogil=True, inline="always")
def _clamp01(x: float) -> float:
    return min(max(x, 0.0), 1.0)


@numba.njit(cache=True, nogil=True)
def _touching_normal(d1: np.ndarray, d2: np.ndarray, normal: np.ndarray) -> None:
    """The unit ``normal`` (3,) of a pair whose axes ``d1``, ``d2`` (3,) touch (the rule of
    :func:`capsule_distances`)."""
    normal[0] = d1[1] * d2[2] - d1[2] * d2[1]
    normal[1] = d1[2] * d2[0] - d1[0] * d2[2]
    normal[2] = d1[0] * d2[1] - d1[1] * d2[0]
    norm = math.sqrt(normal[0] ** 2 + normal[1] ** 2 + normal[2] ** 2)
    len1 = math.sqrt(d1[0] ** 2 + d1[1] ** 2 + d1[2] ** 2)
    len2 = math.sqrt(d2[0] ** 2 + d2[1] ** 2 + d2[2] ** 2)
    if norm > _PARALLEL * len1 * len2:
        normal /= norm
        return
    if len1 > _POINT_LIKE:
        axis = d1
    elif len2 > _POINT_LIKE:
        axis = d2
    else:
        normal[0], normal[1], normal[2] = 0.0, 0.0, 1.0
        return
    # Perpendicular to the axis: its cross product with the world axis least aligned with it.
    least = np.argmin(np.abs(axis))
    normal[:] = 0.0
    normal[least] = 1.0
    x = axis[1] * normal[2] - axis[2] * normal[1]
    y = axis[2] * normal[0] - axis[0] * normal[2]
    z = axis[0] * normal[1] - axis[1] * normal[0]
    norm = math.sqrt(x * x + y * y + z * z)
    normal[0], normal[1], normal[2] = x / norm, y / norm, z / norm


@numba.njit(cache=True, nogil=True, inline="always")
def _closest_parameters(a, b, c, e, f) -> tuple[float, float]:
    """Ericson's clamped closest-point parameters (s, t) in [0, 1] of two segments, from
    ``a = d1.d1``, ``b = d1.d2``, ``c = d1.r``, ``e = d2.d2``, ``f = d2.r`` (d1, d2 the axes,
    r = A - OA). s: the closest point of the link's line to the obstacle's line, clamped to the
    segment; t: the obstacle point closest to it, clamped; s again for that t (unchanged unless
    t was clamped: his two clamped branches in one formula). A point obstacle has b = f = 0
    exactly, so t = 0 and s is the point's projection."""
    s = _clamp01((b * f - c * e) / max(a * e - b * b, _FLOOR))
    t = _clamp01((b * s + f) / max(e, _FLOOR))
    s = _clamp01((b * t - c) / max(a, _FLOOR))
    return s, t


@numba.njit(cache=True, nogil=True)
def segment_distance(a0: np.ndarray, a1: np.ndarray, b0: np.ndarray, b1: np.ndarray) -> float:
    """Distance (m) between the segments ``a0 -> a1`` and ``b0 -> b1`` (each (3,), world, m):
    the axis distance of two capsules, without the closest points (compiled; for callers that
    need only the gap, such as :mod:`vpf_qp.escape`'s roll-outs)."""
    a = b = c = e = f = 0.0
    for i in range(3):
        d1 = a1[i] - a0[i]
        d2 = b1[i] - b0[i]
        r = a0[i] - b0[i]
        a += d1 * d1
        b += d1 * d2
        c += d1 * r
        e += d2 * d2
        f += d2 * r
    s, t = _closest_parameters(a, b, c, e, f)
    gap = 0.0
    for i in range(3):
        v = (a0[i] + s * (a1[i] - a0[i])) - (b0[i] + t * (b1[i] - b0[i]))
        gap += v * v
    return math.sqrt(gap)


@numba.njit(cache=True, nogil=True)
def _segment_pairs(A, B, RA, OA, OB, RO, distance, point_link, point_obstacle, normal, t_link, t_obstacle) -> None:
    """The clamped closest points (:func:`_closest_parameters`) of every (link, obstacle) axis
    pair, written into the (K, M) outputs."""
    d1 = np.empty(3)
    d2 = np.empty(3)
    v = np.empty(3)
    for k in range(A.shape[0]):
        for i in range(3):
            d1[i] = B[k, i] - A[k, i]
        a = d1[0] * d1[0] + d1[1] * d1[1] + d1[2] * d1[2]
        for m in range(OA.shape[0]):
            b = e = c = f = 0.0
            for i in range(3):
                d2[i] = OB[m, i] - OA[m, i]
                r = A[k, i] - OA[m, i]
                b += d1[i] * d2[i]
                e += d2[i] * d2[i]
                c += d1[i] * r
                f += d2[i] * r
            s, t = _closest_parameters(a, b, c, e, f)
            for i in range(3):
                v[i] = (A[k, i] + s * d1[i]) - (OA[m, i] + t * d2[i])
            gap = math.hypot(math.hypot(v[0], v[1]), v[2])
            if gap < _TOUCH:
                _touching_normal(d1, d2, v)
            else:
                v /= gap
            for i in range(3):
                normal[k, m, i] = v[i]
                point_link[k, m, i] = A[k, i] + s * d1[i] - RA[k] * v[i]
                point_obstacle[k, m, i] = OA[m, i] + t * d2[i] + RO[m] * v[i]
            distance[k, m] = gap - (RO[m] + RA[k])
            t_link[k, m] = s
            t_obstacle[k, m] = t


def nearest_per_obstacle(distances: Distances) -> tuple[np.ndarray, np.ndarray]:
    """For each obstacle, the link capsule nearest to it and that distance.

    The paper's rule: each obstacle repels the arm's control point nearest to it. Returns
    ``link_index`` (M,) int and ``distance`` (M,) m; with no link capsules, indices -1 and
    distances +inf.
    """
    d = distances.distance
    k, m = d.shape
    if k == 0:
        return np.full(m, -1, dtype=np.intp), np.full(m, np.inf)
    idx = np.argmin(d, axis=0)
    return idx, d[idx, np.arange(m)]


def min_distance(distances: Distances) -> float:
    """The smallest link-to-obstacle surface distance (m); +inf when there is no pair."""
    d = distances.distance
    return float(d.min()) if d.size else math.inf
