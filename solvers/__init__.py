"""Velocity-resolution backends behind one registry, in the style of qpsolvers.

QP backends (``kind == "qp"``) solve the planner's per-step QP
``min 1/2 x'Px + q'x  s.t.  G x <= h, A x = b, lb <= x <= ub`` through
``backend.solve(problem, initvals=None) -> Solution``:

* every dense-capable qpsolvers solver under its qpsolvers name: ``"proxqp"``, ``"osqp"``,
  ``"daqp"``, ``"quadprog"``, ``"clarabel"``, ``"piqp"``, ``"highs"``, with tolerances set for
  1e-6 primal feasibility;
* native fast paths that keep the solver's model between calls and warm-start it:
  ``"proxsuite"`` (ProxQP dense) and ``"daqp_native"`` (``daqp.Model``).

Pseudo-inverse backends (``kind == "pseudo_inverse"``) resolve the paper's Eq. 4 directly
through ``backend.resolve(J_ee, twist, J_points, v_points) -> dq``: ``"pinv"`` and ``"dls"``.

>>> from vpf_qp import solvers
>>> backend = solvers.get("proxsuite")       # doctest: +SKIP
>>> solution = backend.solve(problem)        # doctest: +SKIP
"""

from .pseudo_inverse import DlsBackend, PinvBackend, PseudoInverseBackend
from .qp_backend import QpBackend
from .registry import DEFAULT_PREFERENCE, Backend, available, config_options, default, get, missing, names
from .solution import Solution, primal_residual

__all__ = [
    "Backend",
    "DlsBackend",
    "PinvBackend",
    "PseudoInverseBackend",
    "QpBackend",
    "Solution",
    "DEFAULT_PREFERENCE",
    "available",
    "config_options",
    "default",
    "get",
    "missing",
    "names",
    "primal_residual",
]
