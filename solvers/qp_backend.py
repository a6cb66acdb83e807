"""The QP backend interface: one ``solve`` that never raises and always reports."""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from typing import TYPE_CHECKING

import numpy as np

from .solution import Solution, has_nan_data, primal_residual

if TYPE_CHECKING:
    from qpsolvers import Problem


class QpBackend(ABC):
    """Solves ``min 1/2 x'Px + q'x  s.t.  G x <= h, A x = b, lb <= x <= ub``.

    Subclasses implement :meth:`_solve`; this class turns every failure (bad data, solver
    exception, non-finite answer) into a :class:`Solution` with ``found=False``, so a control
    loop never sees an exception from a solver.
    """

    kind = "qp"

    def __init__(self, name: str) -> None:
        self.name = name

    def solve(self, problem: Problem, initvals: np.ndarray | None = None, *, residual: bool = True) -> Solution:
        """Solve ``problem``, optionally warm-started from the primal guess ``initvals`` (n,).

        ``residual=False`` leaves :attr:`Solution.primal_residual` at NaN, for a caller that
        checks the answer itself (:func:`vpf_qp.qp.solve_checked` checks the command it will
        send, after clipping it into the bounds).
        """
        start = time.perf_counter()
        if has_nan_data(problem):
            return Solution(None, False, "non-finite problem data", time.perf_counter() - start, np.inf)
        try:
            x, found, status = self._solve(problem, initvals)
        except Exception as exc:  # a solver's own error is a failed solve, not a crash
            return Solution(None, False, f"{type(exc).__name__}: {exc}", time.perf_counter() - start, np.inf)
        if found and (x is None or not np.isfinite(x).all()):
            found, status = False, "non-finite solution"
        if not found:
            return Solution(None, False, status, time.perf_counter() - start, np.inf)
        worst = primal_residual(problem, x) if residual else np.nan
        return Solution(x, True, status, time.perf_counter() - start, worst)

    def reset(self) -> None:
        """Forget any state kept between calls (stateless backends have none)."""

    @abstractmethod
    def _solve(self, problem: Problem, initvals: np.ndarray | None) -> tuple[np.ndarray | None, bool, str]:
        """Run the solver: return ``(x, found, status)``; may raise."""

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r})"
