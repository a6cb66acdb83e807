"""The result every QP backend returns, and the feasibility measure it reports."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numba
import numpy as np

if TYPE_CHECKING:
    from qpsolvers import Problem


@dataclass(frozen=True, slots=True)
class Solution:
    """Outcome of one QP solve.

    Attributes:
        x: Primal solution (n,), or None unless ``found``.
        found: The solver reports an optimal solution and ``x`` is finite.
        status: "solved", or why not (solver status, exception message).
        solve_time: Wall time of the whole ``backend.solve`` call, in seconds, conversions
            included: this is what a control cycle pays.
        primal_residual: Largest violation of ``G x <= h``, ``lb <= x <= ub`` and
            ``A x = b`` at ``x`` (units of the constraint rows; ``inf`` when not found, NaN
            when the caller asked not to measure it).
    """

    x: np.ndarray | None
    found: bool
    status: str
    solve_time: float
    primal_residual: float


def primal_residual(problem: Problem, x: np.ndarray) -> float:
    """Largest constraint violation of ``x`` for ``problem`` (0 when feasible)."""
    # ndarray methods rather than np.max: this runs on every control step, and the function
    # wrappers cost more than the reductions on these few-element arrays.
    worst = 0.0
    G = problem.G
    if G is not None and G.shape[0]:
        worst = max(worst, float((G @ x - problem.h).max()))
    if problem.lb is not None:
        worst = max(worst, float((problem.lb - x).max()))
    if problem.ub is not None:
        worst = max(worst, float((x - problem.ub).max()))
    A = problem.A
    if A is not None and A.shape[0]:
        worst = max(worst, float(np.abs(A @ x - problem.b).max()))
    return worst


def has_nan_data(problem: Problem) -> bool:
    """True when the problem holds NaN, or inf where only finite numbers make sense.

    ``h``, ``lb`` and ``ub`` may be infinite (an absent bound); every other entry must be finite.
    """
    for matrix in (problem.P, problem.q, problem.G, problem.A, problem.b):
        if matrix is not None and not _all_finite(np.asarray(matrix, dtype=np.float64).reshape(-1)):
            return True
    for bound in (problem.h, problem.lb, problem.ub):
        if bound is not None and _any_nan(np.asarray(bound, dtype=np.float64).reshape(-1)):
            return True
    return False


# Compiled scans: numpy's isfinite(...).all() is two calls and a temporary per array, several
# microseconds on every solve for arrays of a few dozen entries.
@numba.njit(cache=True, nogil=True)
def _all_finite(values: np.ndarray) -> bool:
    for value in values:
        if not math.isfinite(value):
            return False
    return True


@numba.njit(cache=True, nogil=True)
def _any_nan(values: np.ndarray) -> bool:
    for value in values:
        if math.isnan(value):
            return True
    return False
