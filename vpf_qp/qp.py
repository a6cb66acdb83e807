"""The velocity QP: compose cost terms and limits, solve, check, relax, or brake.

Problem (docs/qp.md has the symbols and units)::

    min_dq   sum_k w_k ||A_k dq - b_k||^2
    s.t.     lower <= dq <= upper            (joint position, velocity, acceleration limits)
             G dq <= h                       (link-distance velocity dampers)

Every solution is checked against the problem's own constraints before it is returned. A
non-finite, failed or violating answer is never commanded: the distance rows are relaxed with
a heavily penalised slack (reported), and when that fails too the command brakes within the
acceleration limits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Sequence

import numba
import numpy as np
import qpsolvers

from .limits import Bounds, Inequalities
from .solvers import primal_residual
from .tasks import CostTerm

#: Largest accepted violation of any bound or row of a returned solution (rad/s, m/s).
FEASIBILITY_TOLERANCE = 1e-6
#: Keeps P strictly positive definite when the weights leave a direction free (quadprog needs it).
_REGULARISATION = 1e-9


@dataclass(frozen=True)
class Resolution:
    """How a joint velocity was obtained.

    ``fallback`` is None for the hard QP's own solution, ``"distance_slack"`` when the distance
    rows had to be relaxed (``slack`` is their largest violation, m/s), ``"brake"`` when no
    checked solution was found. ``active_rows`` lists the distance rows at their bound.
    """

    dq: np.ndarray
    status: str
    fallback: str | None
    primal_residual: float
    solve_time: float
    active_rows: tuple[int, ...] = ()
    slack: float = 0.0


class Workspace:
    """The reused arrays of one QP shape: ``P`` (nv, nv), ``c`` (nv,) and the
    :class:`qpsolvers.Problem` that :func:`compose` rebinds to them each step.

    A planner keeps one per use (the step's own QP, the look-ahead's predictions), so the hot
    path allocates no matrices and builds no new problem object; the problem of the last call
    stays readable until the next one.
    """

    def __init__(self, nv: int) -> None:
        self.P = np.empty((nv, nv))
        self.c = np.empty(nv)
        self._diagonal = self.P.reshape(-1)[:: nv + 1]  # a view of P's diagonal
        self.problem = qpsolvers.Problem(self.P, self.c)


def compose(
    terms: Sequence[CostTerm], bounds: Bounds, rows: Inequalities | None, workspace: Workspace | None = None
) -> qpsolvers.Problem:
    """One :class:`qpsolvers.Problem` from cost terms, box bounds and inequality rows.

    With a ``workspace`` the problem is its own, refilled in place (valid until the next call
    on the same workspace); without one a fresh problem is returned.
    """
    ws = workspace if workspace is not None else Workspace(bounds.lower.size)
    P, c, diagonal = ws.P, ws.c, ws._diagonal
    P.fill(0.0)
    c.fill(0.0)
    diagonal += _REGULARISATION
    for term in terms:
        if term.A is None:  # identity rows: W on the diagonal, W b in the linear term
            diagonal += term.weight
            c -= term.weight * term.b
            continue
        weighted = term.A.T * term.weight  # (nv, r): A^T W
        P += weighted @ term.A
        c -= weighted @ term.b
    problem = ws.problem
    has_rows = rows is not None and rows.h.size
    problem.G, problem.h = (rows.G, rows.h) if has_rows else (None, None)
    problem.lb, problem.ub = bounds.lower, bounds.upper
    return problem


def violation(problem: qpsolvers.Problem, x: np.ndarray | None) -> float:
    """Largest violation of the problem's bounds and rows at ``x`` (inf if ``x`` is not finite)."""
    if x is None or x.shape != problem.q.shape or not np.all(np.isfinite(x)):
        return np.inf
    return primal_residual(problem, x)


def with_distance_slack(problem: qpsolvers.Problem, slack_weight: float | np.ndarray) -> qpsolvers.Problem:
    """The problem with one slack ``s_i >= 0`` per row: ``G dq - s <= h``, cost
    ``sum_i w_i (s_i^2 + s_i)``, with ``w_i`` = ``slack_weight`` (one for every row) or its
    ``i``-th entry ((m,), e.g. :func:`distance_slack_weights`).

    The linear part makes the penalty exact for small violations (a pure quadratic would let the
    solver trade a little distance for a little tracking); the quadratic part keeps it strictly
    convex.
    """
    nv, m = problem.q.size, problem.h.size
    weight = np.broadcast_to(np.asarray(slack_weight, dtype=float), (m,))
    P = np.zeros((nv + m, nv + m))
    P[:nv, :nv] = problem.P
    P[nv:, nv:] = np.diag(weight)
    c = np.concatenate((problem.q, weight))
    G = np.hstack((problem.G, -np.eye(m)))
    lb = np.concatenate((problem.lb, np.zeros(m)))
    ub = np.concatenate((problem.ub, np.full(m, np.inf)))
    return qpsolvers.Problem(P, c, G, problem.h, lb=lb, ub=ub)


#: Pair distance (m) below which :func:`distance_slack_weights` stops growing: a pair at
#: contact or inside the arm (``d <= 0``) gets the weight of one at 5 mm.
SLACK_DISTANCE_FLOOR = 0.005


def distance_slack_weights(slack_weight: float, distance: np.ndarray, d_safe: float, power: float) -> float | np.ndarray:
    """Per-row slack weights ``w_i = slack_weight (d_ref / max(d_i, 5 mm))^power``,
    ``d_ref = max(d_safe, 5 mm)``, for distance rows whose pairs are ``distance`` (m,) m apart:
    relaxed, the rows of the nearest pairs give way last. ``slack_weight`` is the weight of a
    pair at ``d_safe`` (m; with ``d_safe`` = 0, of a pair at 5 mm or nearer); ``power`` 0 returns
    ``slack_weight`` itself, the same weight for every row."""
    if power == 0.0:
        return slack_weight
    floor = SLACK_DISTANCE_FLOOR
    return slack_weight * (max(d_safe, floor) / np.maximum(distance, floor)) ** power


def stop_time(dq: np.ndarray, ddq_max: np.ndarray) -> float:
    """``T = max_i |dq_i| / ddq_max_i`` (s): how long the controlled stop of :func:`brake` takes
    from ``dq`` (nv,) rad/s under the acceleration limits ``ddq_max`` (nv,) rad/s^2, the most
    loaded joint decelerating at its limit; 0 at rest."""
    return float((np.abs(dq) / ddq_max).max(initial=0.0))


def brake(dq_prev: np.ndarray, ddq_max: np.ndarray, dt: float, bounds: Bounds | None = None) -> np.ndarray:
    """One step (``dt`` s) of a controlled stop along the current path (rad/s).

    Every joint velocity is scaled down together by ``max(0, 1 - dt / T)``, with
    ``T`` = :func:`stop_time`, the time the most loaded joint needs to stop: no joint
    exceeds its acceleration limit and the joint-space direction is kept, so the arm stops on
    the path it was following, within the stopping distance that
    :func:`vpf_qp.ssm.point_braking` bounds (IEC 60204-1 stop category 2: power kept).

    ``bounds``: the step's joint bounds, intersected by priority with the acceleration box
    first (:func:`vpf_qp.limits.intersect_by_priority`). The stop is clipped into them, so a
    joint whose share of the common deceleration would carry it past its position limit
    brakes harder, as hard as its acceleration limit allows; the command then leaves the path
    on that joint only, and stays within the acceleration limits (the bounds lie inside them).
    """
    duration = stop_time(dq_prev, ddq_max)
    stop = np.zeros_like(dq_prev) if duration <= dt else dq_prev * (1.0 - dt / duration)
    if bounds is not None:
        np.clip(stop, bounds.lower, bounds.upper, out=stop)
    return stop


def solve_checked(
    backend,
    problem: qpsolvers.Problem,
    slack_weight: Callable[[], float | np.ndarray],
    braking: Callable[[], np.ndarray],
) -> Resolution:
    """Solve with ``backend``, check the answer, relax the distance rows, or brake.

    ``backend`` is a QP backend of :mod:`vpf_qp.solvers`; ``slack_weight()`` gives the weight
    of the relaxed rows' slack (:func:`with_distance_slack`: one, or one per row) and
    ``braking()`` the command to use when nothing checked is found (see :func:`brake`), each
    computed only when it is needed.
    """
    solution = backend.solve(problem, initvals=None, residual=False)
    solve_time = solution.solve_time
    if solution.found:
        resolution = _checked(problem, solution.x, solution.status, None, solve_time)
        if resolution is not None:
            return resolution
    status = solution.status
    if problem.G is not None:
        relaxed = with_distance_slack(problem, slack_weight())
        solution = backend.solve(relaxed, initvals=None)
        solve_time += solution.solve_time
        relaxed_residual = violation(relaxed, solution.x)
        status = f"{status}; relaxed: {solution.status}"
        if solution.found and relaxed_residual <= FEASIBILITY_TOLERANCE:
            nv = problem.q.size
            slack = float(solution.x[nv:].max(initial=0.0))
            resolution = _checked(problem, solution.x[:nv], status, "distance_slack", solve_time, slack, rows=False)
            if resolution is not None:
                return resolution
    brake_dq = braking()
    return Resolution(brake_dq, status, "brake", violation(problem, brake_dq), solve_time)


def _checked(
    problem: qpsolvers.Problem,
    x: np.ndarray,
    status: str,
    fallback: str | None,
    solve_time: float,
    slack: float = 0.0,
    rows: bool = True,
) -> Resolution | None:
    """The resolution of answer ``x`` held exactly within the bounds, or None when ``x`` is
    not within :data:`FEASIBILITY_TOLERANCE` of them, or (``rows``) of the distance rows.

    The bounds are the joint limits: an answer within tolerance is clipped onto them (it moves
    by at most the tolerance, which the rows' own tolerance absorbs). Its residual against the
    hard problem and its active rows come from one product ``G dq``. ``rows=False`` accepts a
    relaxed problem's answer whatever its distance rows (their excess is the reported slack).
    """
    G, h = (problem.G, problem.h) if problem.G is not None else (_NO_ROWS, _NO_BOUNDS)
    dq = np.empty(x.shape[0])
    active = np.empty(h.shape[0], dtype=np.intp)
    within, residual, count = _check_answer(x, problem.lb, problem.ub, G, h, FEASIBILITY_TOLERANCE, dq, active)
    if not within or (rows and not residual <= FEASIBILITY_TOLERANCE):  # also rejects NaN
        return None
    return Resolution(dq, status, fallback, residual, solve_time, tuple(active[:count].tolist()), slack)


_NO_ROWS, _NO_BOUNDS = np.empty((0, 0)), np.empty(0)


@numba.njit(cache=True, nogil=True)
def _check_answer(x, lb, ub, G, h, tolerance, dq, active) -> tuple[bool, float, int]:
    """``x`` within ``tolerance`` of the bounds; ``dq`` <- ``x`` clipped onto them; the clipped
    command's residual against the bounds and the rows ``G dq <= h``; ``active`` <- the rows
    within ``tolerance`` of their bound (their count is returned). NaN in ``x`` is outside."""
    within = True
    # The clipped command meets every bound, except where a bound pair is crossed (lb > ub):
    # there it sits on ub, lb - ub short of lb.
    residual = 0.0
    for j in range(x.shape[0]):
        if not (x[j] - ub[j] <= tolerance and lb[j] - x[j] <= tolerance):
            within = False
        dq[j] = min(max(x[j], lb[j]), ub[j])
        residual = max(residual, lb[j] - ub[j])
    count = 0
    nan = False
    for r in range(G.shape[0]):
        margin = -h[r]
        for j in range(x.shape[0]):
            margin += G[r, j] * dq[j]
        nan |= math.isnan(margin)
        residual = max(residual, margin)
        if margin > -tolerance:
            active[count] = r
            count += 1
    return within, math.nan if nan else residual, count
