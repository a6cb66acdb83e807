"""Cost terms of the velocity QP, one function per task (in the style of pink's tasks).

Each task is a weighted least-squares term ``weight * ||A dq - b||^2`` on the joint velocity
``dq`` (nv, rad/s). :func:`vpf_qp.qp.compose` sums them into the QP's ``P`` and ``q``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class CostTerm:
    """``sum_r weight_r * (A_r dq - b_r)^2``: ``A`` (r, nv), ``b`` (r,), ``weight`` scalar or (r,).

    ``A`` None stands for the identity (r = nv), which :func:`vpf_qp.qp.compose` adds to the
    diagonal without a matrix product.
    """

    A: np.ndarray | None
    b: np.ndarray
    weight: float | np.ndarray


def end_effector_twist(
    jacobian: np.ndarray,
    linear_velocity: np.ndarray,
    angular_velocity: np.ndarray | None,
    w_position: float,
    w_orientation: float,
) -> CostTerm:
    """Track the attraction's end-effector twist.

    ``jacobian`` is the (6, nv) end-effector Jacobian in the world-aligned frame (rows 0-2
    linear, m/s per rad/s; rows 3-5 angular), ``linear_velocity`` (3,) m/s and
    ``angular_velocity`` (3,) rad/s in world; ``None`` leaves the orientation free (a
    position-only goal).
    """
    if angular_velocity is None:
        return CostTerm(jacobian[:3], linear_velocity, w_position)
    weight = np.repeat((w_position, w_orientation), 3)
    return CostTerm(jacobian, np.concatenate((linear_velocity, angular_velocity)), weight)


def repulsion(normal_jacobian: np.ndarray, speed: np.ndarray, weight: float) -> CostTerm:
    """Push each repulsion control point away from its obstacle at the field's speed.

    Eq. 4 of the paper adds ``pinv(J_i) v_rep`` to the attraction's joint velocity, which moves
    the control point along ``v_rep`` (the normal from the obstacle) and leaves its tangential
    motion to the attraction. The same meaning as a cost: ``(n^T J_i dq - |v_rep|)^2`` per
    control point, ``normal_jacobian`` (a, nv) holding the rows ``n^T J_i`` and ``speed`` (a,)
    the field's repulsive speeds (m/s). When the control point is the end effector and the
    weights are equal, the equilibrium is where ``|v_rep|`` equals the attraction's approach
    speed, as with Eq. 4's superposition.
    """
    return CostTerm(normal_jacobian, speed, weight)


def damping(nv: int, weight: float) -> CostTerm:
    """``weight * ||dq||^2``: regularises the problem where the tasks leave joints free."""
    return CostTerm(None, np.zeros(nv), weight)


def joint_velocity(reference: np.ndarray, weight: float) -> CostTerm:
    """``weight * ||dq - reference||^2``: track a joint velocity ``reference`` (nv,) rad/s."""
    return CostTerm(None, reference, weight)


def smoothness(dq_prev: np.ndarray, weight: float) -> CostTerm:
    """``weight * ||dq - dq_prev||^2``: favours small changes of the command between steps."""
    return joint_velocity(dq_prev, weight)


def null_space_posture(
    jacobian: np.ndarray, posture_error: np.ndarray, gain: float, weight: float
) -> CostTerm:
    """Pull a redundant arm towards a rest posture inside the end effector's null space only.

    ``posture_error`` (nv, rad) is ``q_posture - q`` (wrapped for continuous joints).
    ``A = N = I - pinv(J) J`` projects onto the motions that leave the end-effector twist
    unchanged and ``b = N gain posture_error`` (rad/s, ``gain`` in 1/s), so this term cannot
    fight the attraction. The planner adds it only for redundant arms (nv > 6).
    """
    # pinv(J) J is the projector V_r V_r^T onto J's row space (the right singular vectors of
    # the singular values numpy.linalg.pinv keeps): from the SVD directly, without forming
    # pinv(J), at two thirds of the cost.
    _, singular, vt = np.linalg.svd(jacobian, full_matrices=False)
    rows = vt[singular > _PINV_RCOND * singular[0]]
    projector = np.eye(posture_error.size) - rows.T @ rows
    return CostTerm(projector, projector @ (gain * posture_error), weight)


#: numpy.linalg.pinv's default cut-off, relative to the largest singular value.
_PINV_RCOND = 1e-15
