"""DAQP used natively: one ``daqp.Model`` kept, updated in place and warm-started."""

from __future__ import annotations

from ctypes import c_int
from typing import TYPE_CHECKING

import daqp
import numpy as np

from .reused_model import ReusedModelBackend, box_bounds

if TYPE_CHECKING:
    from qpsolvers import Problem

_EQUALITY = 5  # DAQP's "sense" flag for a row held with equality
_INFINITY = 1e30  # DAQP's open bound


class DaqpBackend(ReusedModelBackend):
    """DAQP's real-time ``Model`` interface: setup once, ``update`` + ``solve`` each step.

    The model keeps its working set, so a slowly varying problem is solved in about one
    active-set iteration. Results equal qpsolvers' ``"daqp"`` path to rounding (1e-14).

    Args:
        primal_tol: Slack DAQP grants inactive rows before adding them to the working set.
        row_block: Inequality rows are padded to a multiple of this (1: no padding).
    """

    def __init__(self, primal_tol: float = 1e-9, row_block: int = 8) -> None:
        super().__init__("daqp_native", row_block)
        self.primal_tol = primal_tol
        self._model: daqp.Model | None = None
        self._upper = self._lower = np.empty(0)

    def _stack(self, problem: Problem, C: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """DAQP's rows: simple bounds first, then ``C x <= u``, then ``A x = b``.

        The bound vectors are kept between calls (refilled in place while the sizes hold).
        """
        n, n_in = C.shape[1], C.shape[0]
        lb, ub = box_bounds(problem, n)
        A = C if problem.A is None else np.vstack([C, problem.A])
        total = n + n_in + (0 if problem.A is None else problem.A.shape[0])
        if self._upper.shape[0] != total:
            self._upper, self._lower = np.empty(total), np.empty(total)
        upper, lower = self._upper, self._lower
        upper[:n], lower[:n] = ub, lb
        upper[n : n + n_in], lower[n : n + n_in] = u, -_INFINITY
        if problem.A is not None:
            upper[n + n_in :] = lower[n + n_in :] = problem.b
        return A, upper, lower

    def _setup(self, problem: Problem, C: np.ndarray, u: np.ndarray, dims: tuple[int, int, int]) -> None:
        n, n_eq, n_in = dims
        A, upper, lower = self._stack(problem, C, u)
        sense = np.zeros(upper.shape[0], dtype=c_int)
        sense[n + n_in :] = _EQUALITY
        model = daqp.Model()
        model.settings = {"primal_tol": self.primal_tol}
        exitflag, _ = model.setup(problem.P, problem.q, A, upper, lower, sense)
        if exitflag < 0:  # e.g. -1: bounds that contradict each other; the model is unusable
            raise RuntimeError(f"DAQP setup exitflag {exitflag} (the constraints are infeasible)")
        self._model = model

    def _update(self, problem: Problem, C: np.ndarray, u: np.ndarray) -> None:
        A, upper, lower = self._stack(problem, C, u)
        # DAQP cannot "update" an empty constraint matrix; there is nothing to replace then.
        self._model.update(H=problem.P, f=problem.q, A=A if A.shape[0] else None, bupper=upper, blower=lower)

    def _run(self) -> tuple[np.ndarray | None, bool, str]:
        x, _, exitflag, _ = self._model.solve()
        if exitflag > 0:
            return np.array(x), True, "solved"
        return None, False, f"DAQP exitflag {exitflag}"
