"""Backend names, what each needs installed, and how to build one.

Nothing optional is imported until asked for: ``available()`` and ``missing()`` probe the
imports each time they are called (an import already done is a dictionary look-up), and
``get`` imports the backend's module only then, so a missing or broken solver package makes
its backends unavailable, never ``import vpf_qp.solvers`` fail.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Any

from ..errors import SolverError, UnknownNameError
from .pseudo_inverse import PseudoInverseBackend
from .qp_backend import QpBackend

Backend = QpBackend | PseudoInverseBackend

# Import name -> the distribution that provides it.
_PACKAGES = {
    "clarabel": "clarabel",
    "daqp": "daqp",
    "highspy": "highspy",
    "osqp": "osqp",
    "piqp": "piqp",
    "proxsuite": "proxsuite",
    "qpsolvers": "qpsolvers",
    "quadprog": "quadprog",
}


@dataclass(frozen=True)
class _Entry:
    module: str  # module of this package holding the class
    cls: str
    requires: tuple[str, ...] = ()  # modules that must import
    qpsolvers_name: str | None = None  # the solver qpsolvers must list; passed to the class


def _via_qpsolvers(solver: str, module: str) -> _Entry:
    return _Entry("qpsolvers_backend", "QpsolversBackend", ("qpsolvers", module), solver)


_REGISTRY: dict[str, _Entry] = {
    "proxqp": _via_qpsolvers("proxqp", "proxsuite"),
    "osqp": _via_qpsolvers("osqp", "osqp"),
    "daqp": _via_qpsolvers("daqp", "daqp"),
    "quadprog": _via_qpsolvers("quadprog", "quadprog"),
    "clarabel": _via_qpsolvers("clarabel", "clarabel"),
    "piqp": _via_qpsolvers("piqp", "piqp"),
    "highs": _via_qpsolvers("highs", "highspy"),
    "proxsuite": _Entry("proxsuite_backend", "ProxsuiteBackend", ("proxsuite",)),
    "daqp_native": _Entry("daqp_backend", "DaqpBackend", ("daqp",)),
    "pinv": _Entry("pseudo_inverse", "PinvBackend"),
    "dls": _Entry("pseudo_inverse", "DlsBackend"),
}


def names() -> list[str]:
    """Every registered backend name, installed or not."""
    return list(_REGISTRY)


def _unavailable_reason(entry: _Entry) -> str | None:
    """Why the backend cannot be built here, or None when it can."""
    for module in entry.requires:
        try:
            imported = importlib.import_module(module)
        except Exception as exc:  # a broken install (OSError from a shared library...) counts too
            return (
                f"cannot import {module} ({type(exc).__name__}: {exc}); "
                f"install it with `pip install vpf-qp[solvers]` (package {_PACKAGES[module]})"
            )
        if module == "qpsolvers" and entry.qpsolvers_name not in imported.available_solvers:
            return (
                f"qpsolvers {imported.__version__} does not list {entry.qpsolvers_name!r} "
                f"(found {imported.available_solvers})"
            )
    return None


def available() -> list[str]:
    """Names of the backends that can be built here, in registry order."""
    return [name for name, entry in _REGISTRY.items() if _unavailable_reason(entry) is None]


def missing() -> dict[str, str]:
    """Backend name -> why it is unavailable, for every registered backend that is."""
    reasons = {name: _unavailable_reason(entry) for name, entry in _REGISTRY.items()}
    return {name: reason for name, reason in reasons.items() if reason is not None}


#: Preference order of the default QP backend: fastest first among those that meet 1e-6
#: feasibility on every benchmark problem (benchmarks/bench_solvers.py). daqp comes with the
#: ``solvers`` extra; proxsuite is a required dependency, so a default always exists.
DEFAULT_PREFERENCE = ("daqp_native", "proxsuite", "quadprog")


def default() -> str:
    """The default QP backend: the first of :data:`DEFAULT_PREFERENCE` installed here."""
    for name in DEFAULT_PREFERENCE:
        if _unavailable_reason(_REGISTRY[name]) is None:
            return name
    raise SolverError(f"none of the default QP backends {DEFAULT_PREFERENCE} is installed: {missing()}")


def config_options(name: str, config: Any) -> dict[str, Any]:
    """The constructor options of backend ``name`` that a :class:`vpf_qp.PlannerConfig` sets.

    Only ``"pinv"`` has one: its singular-value cut-off ``floor`` is
    ``config.pinv_cutoff`` (m/rad). Kept here, beside the registry, so that the planner builds
    every backend the same way and a new configurable backend needs no planner change.
    """
    if name == "pinv":
        return {"floor": config.pinv_cutoff}
    return {}


def get(name: str, **options: Any) -> Backend:
    """A fresh backend object; ``options`` override its defaults (solver settings for QP backends).

    Raises:
        UnknownNameError: ``name`` is not registered (the message lists the known names).
        SolverError: ``name`` is known but its solver is not installed.
    """
    entry = _REGISTRY.get(name)
    if entry is None:
        raise UnknownNameError(f"unknown solver {name!r}; known solvers: {', '.join(_REGISTRY)}")
    reason = _unavailable_reason(entry)
    if reason is not None:
        raise SolverError(f"solver {name!r} is not available: {reason}")
    cls = getattr(importlib.import_module(f"{__package__}.{entry.module}"), entry.cls)
    return cls(entry.qpsolvers_name, **options) if entry.qpsolvers_name else cls(**options)
