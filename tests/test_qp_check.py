"""The answer check every QP solution passes before it is commanded (vpf_qp.qp._checked),
held against a direct numpy statement of the same rule."""

from __future__ import annotations

import math

import numpy as np
import pytest
import qpsolvers
from hypothesis import given, settings
from hypothesis import strategies as st

from vpf_qp.qp import FEASIBILITY_TOLERANCE, _checked, solve_checked
from vpf_qp.solvers import Solution

TOL = FEASIBILITY_TOLERANCE


def reference(problem, x, rows=True):
    """(accepted, dq, residual, active) by the rule of _checked's docstring, in numpy."""
    lb, ub = problem.lb, problem.ub
    if np.any(lb - x > TOL) or np.any(x - ub > TOL) or np.any(np.isnan(x)):
        return False, None, None, None
    dq = np.minimum(np.maximum(x, lb), ub)
    residual = max(0.0, float(np.max(lb - ub)))
    active = ()
    if problem.G is not None:
        margin = problem.G @ dq - problem.h
        residual = math.nan if np.isnan(margin).any() else max(residual, float(margin.max(initial=-np.inf)))
        active = tuple(np.flatnonzero(margin > -TOL).tolist())
    if rows and not residual <= TOL:
        return False, None, None, None
    return True, dq, residual, active


@st.composite
def answers(draw):
    n = draw(st.integers(1, 7))
    m = draw(st.integers(0, 6))
    floats = st.floats(-2.0, 2.0)
    lb = np.array(draw(st.lists(floats, min_size=n, max_size=n)))
    width = np.array(draw(st.lists(st.floats(-1e-6, 2.0), min_size=n, max_size=n)))  # crossed pairs too
    ub = lb + width
    # Answers near the bounds: inside, within the tolerance outside, and beyond it.
    offset = np.array(draw(st.lists(st.sampled_from([-3e-6, -5e-7, 0.0, 5e-7, 3e-6]), min_size=n, max_size=n)))
    x = np.where(draw(st.booleans()), lb + offset, ub + offset)
    G = np.array(draw(st.lists(st.lists(floats, min_size=n, max_size=n), min_size=m, max_size=m))).reshape(m, n)
    h = np.array(draw(st.lists(st.floats(-0.5, 2.0), min_size=m, max_size=m)))
    problem = qpsolvers.Problem(np.eye(n), np.zeros(n), G if m else None, h if m else None, lb=lb, ub=ub)
    return problem, x


@settings(max_examples=300, deadline=None)
@given(answers(), st.booleans())
def test_the_check_matches_its_rule(case, rows):
    problem, x = case
    accepted, dq, residual, active = reference(problem, x, rows)
    result = _checked(problem, x, "solved", None, 0.0, rows=rows)
    assert (result is not None) == accepted
    if accepted:
        assert np.array_equal(result.dq, dq)
        assert result.primal_residual == pytest.approx(residual, rel=1e-12, abs=1e-15)  # G dq summed in another order
        assert result.active_rows == active


def test_a_nan_row_rejects_the_answer():
    problem = qpsolvers.Problem(np.eye(2), np.zeros(2), np.array([[np.nan, 0.0], [1.0, 0.0]]), np.array([1.0, 1.0]),
                                lb=-np.ones(2), ub=np.ones(2))
    assert _checked(problem, np.zeros(2), "solved", None, 0.0) is None
    relaxed = _checked(problem, np.zeros(2), "solved", "distance_slack", 0.0, rows=False)
    assert math.isnan(relaxed.primal_residual)  # reported, not hidden behind the finite row


def test_a_nan_answer_is_never_accepted():
    problem = qpsolvers.Problem(np.eye(2), np.zeros(2), lb=-np.ones(2), ub=np.ones(2))
    assert _checked(problem, np.array([0.0, np.nan]), "solved", None, 0.0, rows=False) is None


class _Answers:
    """A backend returning a fixed answer, to drive solve_checked."""

    kind = "qp"

    def __init__(self, x):
        self.x = x

    def solve(self, problem, initvals=None, residual=True):
        return Solution(self.x, True, "solved", 0.0, np.nan)


def test_solve_checked_brakes_on_an_answer_outside_the_bounds():
    problem = qpsolvers.Problem(np.eye(2), np.zeros(2), lb=-np.ones(2), ub=np.ones(2))
    braked = np.array([0.25, 0.0])
    resolution = solve_checked(_Answers(np.array([1.5, 0.0])), problem, lambda: 1e3, lambda: braked)
    assert resolution.fallback == "brake" and np.array_equal(resolution.dq, braked)
    inside = solve_checked(_Answers(np.array([1.0 + 0.5 * TOL, 0.0])), problem, lambda: 1e3, lambda: braked)
    assert inside.fallback is None and inside.dq[0] == 1.0  # clipped onto the bound
