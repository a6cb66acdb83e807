"""Boundary checks: every array a caller hands to the library passes through here once.

The hot path downstream trusts its own arrays; these helpers turn a bad argument into an
:class:`~vpf_qp.errors.InputError` that names the argument and says what was expected.
"""

from __future__ import annotations

import math

import numpy as np

from .errors import InputError


def as_finite_array(name: str, value, shape: tuple[int, ...] | None = None) -> np.ndarray:
    """Return ``value`` as a float64 array, checking its shape and that it is finite.

    ``shape`` may contain ``-1`` for a free dimension. Raises :class:`InputError` naming
    ``name`` when the value is not numeric, has the wrong shape, or holds NaN/inf.
    """
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name}: expected a numeric array, got {type(value).__name__} ({exc})") from None
    if shape is not None and arr.shape != shape:  # the exact shape first: the per-step case
        ok = arr.ndim == len(shape) and all(s == -1 or s == n for s, n in zip(shape, arr.shape))
        if not ok:
            want = "(" + ", ".join("any" if s == -1 else str(s) for s in shape) + ")"
            raise InputError(f"{name}: expected shape {want}, got {arr.shape}")
    if not np.isfinite(arr).all():
        raise InputError(f"{name}: contains NaN or inf: {arr}")
    return arr


def as_vector(name: str, value, size: int) -> np.ndarray:
    """A finite 1-D float vector of length ``size``."""
    return as_finite_array(name, value, (size,))


def as_point(name: str, value) -> np.ndarray:
    """A finite 3-vector (a point or velocity in the world frame, m or m/s)."""
    return as_finite_array(name, value, (3,))


def as_positive(name: str, value, *, allow_zero: bool = False) -> float:
    """A finite scalar > 0 (or >= 0 with ``allow_zero``)."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name}: expected a number, got {value!r}") from None
    if not np.isfinite(x) or x < 0 or (x == 0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise InputError(f"{name}: expected a finite number {bound}, got {value!r}")
    return x


def as_time(name: str, value) -> float:
    """A finite time in seconds (any sign: a clock reading or a duration)."""
    try:
        t = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name}: expected a time in seconds, got {value!r}") from None
    if not math.isfinite(t):
        raise InputError(f"{name}: expected a finite time in seconds, got {value!r}")
    return t
