"""The paper's velocity resolution (Eq. 4) without a QP: pseudo-inverse and damped least squares.

Both compute ``dq = J_ee^+ twist + sum_i J_i^+ v_i`` (the paper: theta_dot = J_i^+ V_rep +
J_6^+ V_att, ``J_i`` the translational Jacobian of the nearest control point) and differ only in
the generalised inverse ``J^+``. Each is applied through one LAPACK SVD ``J = U diag(s) V'``
(batched over control points): ``J^+ v = V diag(g(s)) U' v`` with a gain ``g`` per singular value.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from ..validation import as_finite_array, as_positive


class PseudoInverseBackend(ABC):
    """Resolves the desired end-effector twist and control-point velocities into joint rates."""

    kind = "pseudo_inverse"
    name: str

    def resolve(self, J_ee: np.ndarray, twist: np.ndarray, J_points: np.ndarray, v_points: np.ndarray) -> np.ndarray:
        """Joint velocities (nv,), rad/s.

        Args:
            J_ee: (6, nv) end-effector Jacobian, rows linear (m/s per rad/s) then angular.
            twist: (6,) desired end-effector twist (m/s, rad/s), the attraction.
            J_points: (m, 3, nv) translational Jacobians of the control points (m may be 0).
            v_points: (m, 3) desired control-point velocities (m/s), the repulsion.
        """
        J_ee = as_finite_array("J_ee", J_ee, (6, -1))
        nv = J_ee.shape[1]
        twist = as_finite_array("twist", twist, (6,))
        J_points = as_finite_array("J_points", J_points, (-1, 3, nv))
        v_points = as_finite_array("v_points", v_points, (J_points.shape[0], 3))
        dq = self._apply(J_ee, twist)
        if J_points.shape[0]:
            dq += self._apply(J_points, v_points).sum(axis=0)
        return dq

    def _apply(self, J: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``J^+ v`` for J (..., r, nv) and v (..., r): (..., nv)."""
        U, s, Vt = np.linalg.svd(J, full_matrices=False)
        w = self._gains(s) * (np.swapaxes(U, -1, -2) @ v[..., None])[..., 0]
        return (np.swapaxes(Vt, -1, -2) @ w[..., None])[..., 0]

    @abstractmethod
    def _gains(self, s: np.ndarray) -> np.ndarray:
        """Inverse gain per singular value: s (..., k), descending along the last axis."""

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r})"


class PinvBackend(PseudoInverseBackend):
    """The Moore-Penrose pseudo-inverse of the paper, with a singular-value cutoff.

    A singular value is inverted when it exceeds ``max(rcond * s_max, floor)`` and dropped
    otherwise. The relative ``rcond`` (1e-8) removes directions that are rank noise of the SVD
    itself (its error is ~1e-16 s_max). The absolute ``floor`` (1e-6, in the Jacobian's units:
    m/rad for translational rows) handles what a relative test cannot: a Jacobian that is
    zero up to rounding (a control point on the base link) has all its singular values at
    ~1e-17 and, relative to each other, well conditioned.

    Between the floor and a singularity nothing is damped: the gain ``1/s`` reaches 1e6, so
    near a singular configuration the joint velocities become huge though finite. That is the
    paper's method, and the reason the library resolves velocities with a QP under joint
    velocity and acceleration limits instead.

    A larger ``floor`` makes this a truncated SVD: directions whose singular value is at or
    below it are dropped rather than inverted, bounding the gain at ``1/floor``. The planner
    sets it from ``PlannerConfig.pinv_cutoff`` (default 1e-6, the literal inverse; 0.01 m/rad
    bounds the gain at 100 rad/m). Dropping a direction means the requested velocity along it
    is not delivered at all, which is the price of not exploding there.
    """

    name = "pinv"

    def __init__(self, rcond: float = 1e-8, floor: float = 1e-6) -> None:
        self.rcond = as_positive("rcond", rcond, allow_zero=True)
        self.floor = as_positive("floor", floor)

    def _gains(self, s: np.ndarray) -> np.ndarray:
        cutoff = np.maximum(self.rcond * s[..., :1], self.floor)
        kept = s > cutoff  # at or below the cut-off: dropped (truncated SVD)
        return np.where(kept, 1.0 / np.where(kept, s, 1.0), 0.0)


class DlsBackend(PseudoInverseBackend):
    """Damped least squares ``J' (J J' + lambda^2 I)^-1`` with damping that grows near singularities.

    ``lambda^2 = damping^2 + max_damping^2 (1 - (s_min/singular_region)^2)`` when the smallest
    singular value ``s_min`` of that Jacobian is inside ``singular_region``, else
    ``damping^2`` (Nakamura & Hanafusa 1986; Chiaverini 1997's s_min form). Far from
    singularities it is the pseudo-inverse but for the small constant ``damping``; at a
    singularity the gain ``s / (s^2 + lambda^2)`` is at most ``1 / (2 lambda)``, so
    ``|dq| <= |v| / (2 lambda)`` per term. ``max_damping=0`` gives fixed damping.

    Args:
        damping: Constant damping (units of the singular values: m/rad for translational rows).
        max_damping: Extra damping reached at an exact singularity.
        singular_region: s_min below which the extra damping starts.
    """

    name = "dls"

    def __init__(self, damping: float = 1e-3, max_damping: float = 0.05, singular_region: float = 0.05) -> None:
        self.damping = as_positive("damping", damping)
        self.max_damping = as_positive("max_damping", max_damping, allow_zero=True)
        self.singular_region = as_positive("singular_region", singular_region)

    def _gains(self, s: np.ndarray) -> np.ndarray:
        closeness = np.clip(1.0 - (s[..., -1:] / self.singular_region) ** 2, 0.0, 1.0)
        lambda2 = self.damping**2 + self.max_damping**2 * closeness
        return s / (s * s + lambda2)
