"""Tests of vpf_qp.solvers: the registry, every QP backend, the warm-started native paths,
and the pseudo-inverse backends."""

from __future__ import annotations

import importlib
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from qpsolvers import Problem

from vpf_qp import solvers
from vpf_qp.errors import InputError, SolverError, UnknownNameError

QP_BACKENDS = [name for name in solvers.available() if solvers.get(name).kind == "qp"]
WARM_BACKENDS = [name for name in ("proxsuite", "daqp_native") if name in QP_BACKENDS]


def random_qp(rng: np.random.Generator, n: int = 7, m: int = 16, n_eq: int = 0, rank: int | None = None) -> Problem:
    """A feasible QP of the planner's size: P = M'M + eps I, a strictly feasible point inside the box."""
    M = rng.standard_normal((rank or n, n))
    P = M.T @ M + 1e-3 * np.eye(n)
    q = 3.0 * rng.standard_normal(n)
    x0 = rng.uniform(-0.5, 0.5, n)
    G = rng.standard_normal((m, n))
    h = G @ x0 + rng.uniform(0.01, 1.0, m)
    A = rng.standard_normal((n_eq, n)) if n_eq else None
    b = A @ x0 if n_eq else None
    return Problem(P, q, G, h, A, b, -np.ones(n), np.ones(n))


def cost(problem: Problem, x: np.ndarray) -> float:
    return float(0.5 * x @ problem.P @ x + problem.q @ x)


def drifting_problems(n: int, m: int, steps: int, n_eq: int = 0, seed: int = 0) -> list[Problem]:
    """A control-loop-like sequence: the data drifts slowly from step to step."""
    rng = np.random.default_rng(seed)
    base = random_qp(rng, n, m, n_eq)
    drift_G = rng.standard_normal((m, n))
    x0 = rng.uniform(-0.3, 0.3, n)
    problems = []
    for k in range(steps):
        G = base.G + 0.02 * k * drift_G
        q = base.q * np.cos(0.05 * k)
        b = base.A @ x0 if n_eq else None
        problems.append(Problem(base.P, q, G, G @ x0 + 0.05, base.A, b, base.lb, base.ub))
    return problems


# --- registry -------------------------------------------------------------------------------


def test_available_lists_installed_backends():
    names = solvers.available()
    assert {"proxqp", "osqp", "daqp", "quadprog", "clarabel", "piqp", "highs"} <= set(names)
    assert {"proxsuite", "daqp_native", "pinv", "dls"} <= set(names)
    assert set(names).isdisjoint(solvers.missing())
    assert set(names) | set(solvers.missing()) == set(solvers.names())


def test_get_returns_fresh_backend_with_kind_and_name():
    for name in solvers.available():
        backend = solvers.get(name)
        assert backend.name == name
        assert backend.kind in ("qp", "pseudo_inverse")
    assert solvers.get("proxsuite") is not solvers.get("proxsuite")


def test_get_options_override_defaults():
    backend = solvers.get("osqp", eps_abs=1e-5)
    assert backend.options["eps_abs"] == 1e-5
    assert backend.options["polish"] is True
    assert solvers.get("dls", damping=0.1).damping == 0.1


def test_unknown_name_lists_known_names():
    with pytest.raises(UnknownNameError) as info:
        solvers.get("cplex")
    message = str(info.value)
    assert "cplex" in message
    assert all(name in message for name in solvers.names())


class _BrokenImport:
    """A meta-path finder that makes importing some modules fail as a broken install would."""

    def __init__(self, names: set[str]) -> None:
        self.names = names

    def find_spec(self, fullname, path=None, target=None):
        if fullname in self.names:
            raise OSError(f"libfoo.so: cannot open shared object file ({fullname})")
        return None


def _fresh_solvers_import(monkeypatch):
    for key in [k for k in sys.modules if k.startswith("vpf_qp.solvers")]:
        monkeypatch.delitem(sys.modules, key)
    return importlib.import_module("vpf_qp.solvers")


def test_missing_solver_is_reported_and_import_survives(monkeypatch):
    monkeypatch.setitem(sys.modules, "daqp", None)  # "import daqp" now raises ImportError
    monkeypatch.delitem(sys.modules, "clarabel")
    monkeypatch.setattr(sys, "meta_path", [_BrokenImport({"clarabel"}), *sys.meta_path])
    fresh = _fresh_solvers_import(monkeypatch)
    assert {"daqp", "daqp_native", "clarabel"} <= set(fresh.missing())
    assert not {"daqp", "daqp_native", "clarabel"} & set(fresh.available())
    assert "daqp" in fresh.missing()["daqp"] and "pip install vpf-qp[solvers]" in fresh.missing()["daqp"]
    assert "OSError" in fresh.missing()["clarabel"]
    assert "proxsuite" in fresh.available()
    with pytest.raises(SolverError, match=r"pip install vpf-qp\[solvers\]"):
        fresh.get("daqp_native")


def test_qpsolvers_not_listing_a_solver_is_reported(monkeypatch):
    import qpsolvers

    monkeypatch.setattr(qpsolvers, "available_solvers", [s for s in qpsolvers.available_solvers if s != "piqp"])
    assert "piqp" not in solvers.available()
    assert "qpsolvers" in solvers.missing()["piqp"]


# --- QP backends ----------------------------------------------------------------------------

SIZES = [(6, 0, 0, None), (7, 4, 0, None), (7, 16, 0, None), (7, 64, 0, None), (13, 16, 0, 7), (7, 16, 2, None)]


@pytest.mark.parametrize(("n", "m", "n_eq", "rank"), SIZES)
def test_backends_feasible_and_agree_on_cost(n, m, n_eq, rank):
    rng = np.random.default_rng(1000 * n + m + n_eq)
    backends = {name: solvers.get(name) for name in QP_BACKENDS}
    for _ in range(8):
        problem = random_qp(rng, n, m, n_eq, rank)
        results = {name: backend.solve(problem) for name, backend in backends.items()}
        for name, sol in results.items():
            assert sol.found, (name, sol.status)
            assert sol.x.shape == (n,)
            assert sol.primal_residual <= 1e-6, name
            assert sol.solve_time > 0
        costs = {name: cost(problem, sol.x) for name, sol in results.items()}
        best = min(costs.values())
        for name, c in costs.items():
            assert c - best <= 1e-5 * max(1.0, abs(best)), (name, c, best)


@pytest.mark.parametrize("name", QP_BACKENDS)
def test_infeasible_problem_is_not_found(name):
    n = 7
    G = np.zeros((2, n))
    G[0, 0], G[1, 0] = 1.0, -1.0  # x0 <= -0.5 and x0 >= 0.5
    problem = Problem(np.eye(n), np.ones(n), G, np.array([-0.5, -0.5]), None, None, -np.ones(n), np.ones(n))
    backend = solvers.get(name)
    sol = backend.solve(problem)
    assert not sol.found and sol.x is None and sol.status
    assert sol.primal_residual == np.inf
    feasible = random_qp(np.random.default_rng(0))  # a stateful backend recovers afterwards
    assert backend.solve(feasible).found


@pytest.mark.parametrize("name", QP_BACKENDS)
@pytest.mark.parametrize("field", ["P", "q", "G", "h"])
def test_nan_input_is_not_found(name, field):
    problem = random_qp(np.random.default_rng(3))
    getattr(problem, field).flat[0] = np.nan
    sol = solvers.get(name).solve(problem)
    assert not sol.found and sol.x is None
    assert "non-finite" in sol.status


@pytest.mark.parametrize("name", ["quadprog", "daqp_native", "proxsuite"])
def test_solver_exception_becomes_not_found(name):
    problem = random_qp(np.random.default_rng(4))
    problem.G = problem.G[:, :3]  # wrong shape: the solver raises
    sol = solvers.get(name).solve(problem)
    assert not sol.found
    assert "Error" in sol.status


def test_infinite_bounds_are_open_sides():
    problem = random_qp(np.random.default_rng(5), m=4)
    problem.lb[0], problem.ub[1], problem.h[2] = -np.inf, np.inf, np.inf
    for name in QP_BACKENDS:
        sol = solvers.get(name).solve(problem)
        assert sol.found and sol.primal_residual <= 1e-6, (name, sol.status)


@pytest.mark.parametrize("name", WARM_BACKENDS)
def test_warm_start_matches_cold_solves_and_survives_dimension_changes(name):
    warm = solvers.get(name)
    # rows come and go, an equality appears, the variable count changes, and back
    segments = [(7, 5, 0), (7, 12, 0), (7, 20, 0), (7, 3, 0), (7, 8, 1), (6, 8, 0), (7, 5, 0)]
    for seed, (n, m, n_eq) in enumerate(segments):
        for problem in drifting_problems(n, m, steps=12, n_eq=n_eq, seed=seed):
            hot = warm.solve(problem)
            cold = solvers.get(name).solve(problem)
            reference = solvers.get("quadprog").solve(problem)
            assert hot.found and cold.found, (hot.status, cold.status)
            assert hot.primal_residual <= 1e-6
            np.testing.assert_allclose(hot.x, cold.x, atol=1e-6)
            np.testing.assert_allclose(hot.x, reference.x, atol=1e-6)


def test_warm_proxsuite_reuses_its_model_while_rows_fit_the_block():
    backend = solvers.get("proxsuite", row_block=8)
    problems = drifting_problems(7, 5, steps=3) + drifting_problems(7, 7, steps=3, seed=1)
    backend.solve(problems[0])
    model = backend._qp
    for problem in problems[1:]:
        assert backend.solve(problem).found
        assert backend._qp is model  # 5 and 7 rows both pad to 8: one model throughout
    backend.solve(drifting_problems(7, 9, steps=1)[0])
    assert backend._qp is not model  # 9 rows need 16
    backend.reset()
    assert backend.solve(problems[0]).found


# --- pseudo-inverse backends ----------------------------------------------------------------

NO_POINTS = (np.zeros((0, 3, 7)), np.zeros((0, 3)))


def test_pinv_equals_numpy_pinv_on_well_conditioned_jacobians():
    rng = np.random.default_rng(7)
    J, twist = rng.standard_normal((6, 7)), rng.standard_normal(6)
    Jp, vp = rng.standard_normal((3, 3, 7)), rng.standard_normal((3, 3))
    expected = np.linalg.pinv(J) @ twist + sum(np.linalg.pinv(Jp[i]) @ vp[i] for i in range(3))
    pinv = solvers.get("pinv")
    np.testing.assert_allclose(pinv.resolve(J, twist, Jp, vp), expected, atol=1e-12)
    np.testing.assert_allclose(pinv.resolve(J, twist, *NO_POINTS), np.linalg.pinv(J) @ twist, atol=1e-12)


def test_dls_approaches_pinv_as_damping_vanishes():
    rng = np.random.default_rng(8)
    J, twist = rng.standard_normal((6, 7)), rng.standard_normal(6)
    Jp, vp = rng.standard_normal((2, 3, 7)), rng.standard_normal((2, 3))
    exact = solvers.get("pinv").resolve(J, twist, Jp, vp)
    errors = [
        np.linalg.norm(solvers.get("dls", damping=lam, max_damping=0.0).resolve(J, twist, Jp, vp) - exact)
        for lam in (1e-1, 1e-3, 1e-5, 1e-7)
    ]
    assert all(a > b for a, b in zip(errors, errors[1:]))
    assert errors[-1] < 1e-9  # the error shrinks as lambda^2


def test_dls_fixed_damping_is_the_textbook_formula():
    rng = np.random.default_rng(9)
    J, twist, lam = rng.standard_normal((6, 7)), rng.standard_normal(6), 0.3
    expected = J.T @ np.linalg.solve(J @ J.T + lam**2 * np.eye(6), twist)
    got = solvers.get("dls", damping=lam, max_damping=0.0).resolve(J, twist, *NO_POINTS)
    np.testing.assert_allclose(got, expected, atol=1e-12)


def _with_singular_values(rng, s: np.ndarray, nv: int = 7) -> np.ndarray:
    U = np.linalg.qr(rng.standard_normal((s.size, s.size)))[0]
    V = np.linalg.qr(rng.standard_normal((nv, s.size)))[0]
    return U @ np.diag(s) @ V.T


def test_near_singularity_pinv_explodes_and_dls_stays_bounded():
    rng = np.random.default_rng(10)
    J = _with_singular_values(rng, np.array([1.0, 0.8, 0.5, 0.3, 0.2, 1e-5]))
    U = np.linalg.svd(J)[0]
    twist = U[:, -1]  # a unit twist along the nearly lost direction
    pinv = solvers.get("pinv").resolve(J, twist, *NO_POINTS)
    dls_backend = solvers.get("dls")
    dls = dls_backend.resolve(J, twist, *NO_POINTS)
    assert np.linalg.norm(pinv) > 1e4  # the paper's method: huge joint velocities
    lam = np.hypot(dls_backend.damping, dls_backend.max_damping * np.sqrt(1 - (1e-5 / dls_backend.singular_region) ** 2))
    assert np.linalg.norm(dls) <= 1.0 / (2.0 * lam) + 1e-12


@pytest.mark.parametrize("name", ["pinv", "dls"])
def test_zero_and_singular_jacobians_give_finite_velocities(name):
    rng = np.random.default_rng(11)
    backend = solvers.get(name)
    twist, vp = rng.standard_normal(6), rng.standard_normal((2, 3))
    assert np.array_equal(backend.resolve(np.zeros((6, 7)), twist, np.zeros((2, 3, 7)), vp), np.zeros(7))
    rank_deficient = _with_singular_values(rng, np.array([1.0, 1.0, 0.5, 0.0, 0.0, 0.0]))
    noise = 1e-17 * rng.standard_normal((2, 3, 7))  # a control point on the base link
    dq = backend.resolve(rank_deficient, twist, noise, vp)
    assert np.isfinite(dq).all() and np.linalg.norm(dq) < 1e3


finite_entries = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)


@settings(max_examples=60, deadline=None)
@given(
    J=arrays(np.float64, (6, 7), elements=finite_entries),
    twist=arrays(np.float64, 6, elements=finite_entries),
    Jp=arrays(np.float64, (2, 3, 7), elements=finite_entries),
    vp=arrays(np.float64, (2, 3), elements=finite_entries),
    rank=st.integers(0, 6),
)
def test_pseudo_inverses_are_finite_for_any_finite_input(J, twist, Jp, vp, rank):
    J[rank:] = J[0] if rank else 0.0  # repeated rows: singular
    for name in ("pinv", "dls"):
        dq = solvers.get(name).resolve(J, twist, Jp, vp)
        assert dq.shape == (7,) and np.isfinite(dq).all()
    dls = solvers.get("dls")
    bound = (np.linalg.norm(twist) + np.linalg.norm(vp, axis=1).sum()) / (2 * dls.damping)
    assert np.linalg.norm(dls.resolve(J, twist, Jp, vp)) <= bound * (1 + 1e-9) + 1e-12


def test_resolve_rejects_bad_shapes_and_nan():
    pinv = solvers.get("pinv")
    with pytest.raises(InputError, match="twist"):
        pinv.resolve(np.zeros((6, 7)), np.zeros(5), *NO_POINTS)
    with pytest.raises(InputError, match="J_points"):
        pinv.resolve(np.zeros((6, 7)), np.zeros(6), np.zeros((1, 3, 6)), np.zeros((1, 3)))
    with pytest.raises(InputError, match="J_ee"):
        pinv.resolve(np.full((6, 7), np.nan), np.zeros(6), *NO_POINTS)


def test_daqp_native_says_infeasible_when_the_bounds_contradict():
    import qpsolvers

    from vpf_qp import solvers as registry

    if "daqp_native" not in registry.available():
        pytest.skip("daqp not installed")
    problem = qpsolvers.Problem(np.eye(2), np.zeros(2), lb=np.array([1.0, 0.0]), ub=np.array([-1.0, 1.0]))
    solution = registry.get("daqp_native").solve(problem)
    assert not solution.found and "infeasible" in solution.status


def test_pinv_cutoff_truncates_small_singular_values_and_the_planner_passes_it():
    """``PlannerConfig.pinv_cutoff`` makes "pinv" a truncated SVD: a direction whose singular
    value is at or below it is dropped, so the gain is at most 1/cutoff; above it the
    pseudo-inverse is exact."""
    from vpf_qp.config import PlannerConfig
    from vpf_qp.planner import Planner
    from vpf_qp.robots import load_robot
    from vpf_qp.solvers import PinvBackend

    J = np.zeros((6, 6))
    J[np.arange(6), np.arange(6)] = [0.5, 0.4, 0.3, 0.2, 0.1, 0.005]  # s_min 5 mm/rad
    v = np.ones(6) * 0.05
    literal = PinvBackend()._apply(J, v)
    truncated = PinvBackend(floor=0.01)._apply(J, v)
    assert literal[5] == pytest.approx(0.05 / 0.005)  # 10 rad/s from a 5 cm/s request
    assert truncated[5] == 0.0  # dropped
    np.testing.assert_allclose(truncated[:5], literal[:5])
    assert np.linalg.norm(truncated) <= np.linalg.norm(v) / 0.01

    robot = load_robot("mico2")
    assert Planner(robot, PlannerConfig(pinv_cutoff=0.01), solver="pinv").backend.floor == 0.01
    assert Planner(robot, PlannerConfig(), solver="pinv").backend.floor == PlannerConfig().pinv_cutoff == 1e-6
    Planner(robot, PlannerConfig(pinv_cutoff=0.01), solver="dls")  # other backends ignore it
