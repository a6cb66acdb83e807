"""Parameter sweeps: many closed-loop runs, serially or on a Dask cluster, one metrics row each.

A sweep is a list of :class:`Task` -- a seeded scenario generator and its arguments, planner
options, :class:`~vpf_qp.config.PlannerConfig` overrides -- and :func:`run` turns it into one
row (a dict) per task, in the tasks' order:

>>> tasks = [Task("mico2", seed, planner={"solver": name}) for seed in range(4) for name in ("osqp", "daqp")]
>>> rows = run(tasks)                                           # doctest: +SKIP
>>> rows = run(tasks, executor="dask")                          # a LocalCluster  # doctest: +SKIP
>>> rows = run(tasks, scheduler="tcp://host:8786")              # an existing cluster  # doctest: +SKIP

Each task loads its own robot and builds its own scenario and planner (:func:`run_task`), so
nothing is shared between tasks and the rows are the same whatever the executor and the order
the workers take the tasks in, except the timing fields :data:`TIMING_KEYS` (wall clock and
CPU time of the steps). Dask (``pip install "dask[distributed]"``) is needed only for the
Dask executors.
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Literal, Mapping, Sequence

import numpy as np

from . import metrics, sim
from .errors import InputError, UnknownNameError
from .planner import Planner
from .robots import load_robot
from .suites import random_human_arm, random_sphere_block

#: Scenario generators a task may name: ``generator(robot, seed, **scenario_args) -> Scenario``.
GENERATORS: dict[str, Callable] = {"random_human_arm": random_human_arm, "random_sphere_block": random_sphere_block}
#: Row fields that depend on the machine and its load, not on the task.
TIMING_KEYS = ("step_times", "cpu_times", "solve_times", "wall")


@dataclass(frozen=True)
class Task:
    """One run of a sweep.

    ``generator`` names an entry of :data:`GENERATORS`, called as
    ``generator(robot, seed, **scenario_args)``; ``planner`` holds keyword arguments of
    :class:`~vpf_qp.planner.Planner` (``solver``, ``field``, ``oscillation``; the scenario's own
    by default); ``overrides`` :class:`~vpf_qp.config.PlannerConfig` parameters applied over the
    scenario's; ``duration`` (s) replaces the scenario's horizon when given.
    """

    robot: str
    seed: int
    generator: str = "random_human_arm"
    scenario_args: Mapping[str, Any] = field(default_factory=dict)
    planner: Mapping[str, Any] = field(default_factory=dict)
    overrides: Mapping[str, Any] = field(default_factory=dict)
    duration: float | None = None


class _Recorder:
    """The planner as :func:`vpf_qp.sim.simulate` sees it, keeping what the trajectory does not:
    the step's wall and thread CPU time and the worst primal residual."""

    def __init__(self, planner: Planner) -> None:
        self.planner = planner
        self.config = planner.config
        self.reset()

    def reset(self) -> None:
        self.planner.reset()
        self.step_times: list[float] = []
        self.cpu_times: list[float] = []
        self.primal_residual = 0.0

    def step(self, q, goal, obstacles=(), dt=0.01):
        cpu = time.thread_time_ns()
        step = self.planner.step(q, goal, obstacles, dt)
        self.cpu_times.append((time.thread_time_ns() - cpu) * 1e-9)
        self.step_times.append(step.info.step_time)
        self.primal_residual = max(self.primal_residual, float(step.info.primal_residual))
        return step


def run_task(task: Task) -> dict[str, Any]:
    """Simulate ``task`` in closed loop: its row of metrics and step times.

    Fields: the task's (``robot``, ``seed``, ``generator``, ``solver``, ``field``,
    ``oscillation``, ``overrides``), the run's (``scenario``, ``stop_reason``, ``arrived``,
    ``time_to_goal`` s, ``min_distance`` m, ``safety_breaches``, ``collisions``,
    ``field_reentries``, ``steps``), ``success`` (arrived and never below d_safe),
    ``max_primal_residual``, ``fallback_steps``, and the timings :data:`TIMING_KEYS`:
    ``step_times``, ``cpu_times``, ``solve_times`` (arrays, s) and ``wall`` (s, the whole run).
    """
    if task.generator not in GENERATORS:
        raise UnknownNameError(f"generator: unknown {task.generator!r}; expected one of {sorted(GENERATORS)}")
    start = time.perf_counter()
    robot = load_robot(task.robot)
    scenario = GENERATORS[task.generator](robot, task.seed, **task.scenario_args)
    config = scenario.config().replace(**task.overrides)
    options = {**scenario.planner_options, **task.planner}
    recorder = _Recorder(Planner(robot, config, **options))
    trajectory = sim.simulate(robot, recorder, scenario, duration=task.duration)
    m = metrics.evaluate(trajectory, config, robot)
    return {
        "robot": task.robot, "seed": task.seed, "generator": task.generator, **options,
        "overrides": dict(task.overrides), "scenario": scenario.name,
        "stop_reason": m.stop_reason, "arrived": m.arrived, "time_to_goal": m.time_to_goal,
        "min_distance": m.min_distance, "safety_breaches": m.safety_breaches, "collisions": m.collisions,
        "field_reentries": m.field_reentries, "steps": m.steps,
        "success": bool(m.arrived and m.min_distance >= config.d_safe),
        "max_primal_residual": recorder.primal_residual,
        "fallback_steps": int(np.count_nonzero(trajectory.fallback != "")),
        "step_times": np.asarray(recorder.step_times), "cpu_times": np.asarray(recorder.cpu_times),
        "solve_times": trajectory.solve_time, "wall": time.perf_counter() - start,
    }


class ProgressBar:
    """``label [#####-----] 12/40`` on stderr, redrawn at most ten times a second, only on a
    terminal (a log file or a pipe gets nothing)."""

    WIDTH = 30

    def __init__(self, total: int, label: str = "sweep") -> None:
        self.total, self.label, self.done = total, label, 0
        self.enabled = sys.stderr.isatty()
        self._last = 0.0

    def update(self, n: int = 1, note: str = "") -> None:
        """Count ``n`` more done; ``note`` says what is running."""
        self.done += n
        now = time.monotonic()
        if self.enabled and (now - self._last >= 0.1 or self.done == self.total):
            self._last = now
            filled = self.WIDTH * self.done // max(self.total, 1)
            sys.stderr.write(f"\r\033[K{self.label} [{'#' * filled}{'-' * (self.WIDTH - filled)}] {self.done}/{self.total} {note}")
            sys.stderr.flush()

    def close(self) -> None:
        """Clear the bar."""
        if self.enabled:
            sys.stderr.write("\r\033[K")
            sys.stderr.flush()


def run(
    tasks: Sequence[Task],
    executor: Literal["serial", "dask"] = "serial",
    *,
    scheduler: str | None = None,
    n_workers: int | None = None,
    threads_per_worker: int = 1,
    processes: bool = True,
    progress: bool = True,
) -> list[dict[str, Any]]:
    """One :func:`run_task` row per task, in the tasks' order (executors as :func:`map_runs`)."""
    return map_runs(
        run_task, tasks, executor, scheduler=scheduler, n_workers=n_workers, threads_per_worker=threads_per_worker,
        processes=processes, progress=progress, note=lambda task: f"{task.robot} seed {task.seed}",
    )


def map_runs(
    function: Callable[[Any], Any],
    items: Sequence[Any],
    executor: Literal["serial", "dask"] = "serial",
    *,
    scheduler: str | None = None,
    n_workers: int | None = None,
    threads_per_worker: int = 1,
    processes: bool = True,
    progress: bool = True,
    label: str = "sweep",
    note: Callable[[Any], str] | None = None,
) -> list[Any]:
    """``[function(item) for item in items]``, in the items' order, here or on Dask.

    ``executor="serial"`` runs them here, one after the other; ``"dask"`` on a
    :class:`dask.distributed.LocalCluster` of ``n_workers`` (Dask's default: one per core)
    with ``threads_per_worker`` threads, worker processes unless ``processes=False``; a
    ``scheduler`` address (``"tcp://host:8786"``) sends them to that cluster instead (implies
    Dask). One worker thread per core keeps the step times of one run free of the others'.
    ``function`` must not rely on shared state, so that the results do not depend on the
    executor; Dask pickles it with cloudpickle, so a script's own function works too.
    ``progress`` shows a bar labelled ``label`` on a terminal, ``note(item)`` the serial item.
    """
    if executor not in ("serial", "dask"):
        raise InputError(f"executor: expected 'serial' or 'dask', got {executor!r}")
    bar = ProgressBar(len(items), label) if progress else None
    try:
        if executor == "serial" and scheduler is None:
            results = []
            for item in items:
                results.append(function(item))
                if bar:
                    bar.update(note=note(item) if note else "")
            return results
        return _map_dask(function, items, scheduler, n_workers, threads_per_worker, processes, bar)
    finally:
        if bar:
            bar.close()


def _map_dask(function, items, scheduler, n_workers, threads_per_worker, processes, bar) -> list[Any]:
    from dask.distributed import Client, LocalCluster, as_completed

    if scheduler is not None:
        client, cluster = Client(scheduler), None
    else:
        cluster = LocalCluster(n_workers=n_workers, threads_per_worker=threads_per_worker, processes=processes,
                               dashboard_address=":0")
        client = Client(cluster)
    try:
        # pure=False: two equal items are two runs (their timings differ), not one cached result.
        futures = client.map(function, list(items), pure=False)
        for _ in as_completed(futures):
            if bar:
                bar.update()
        return client.gather(futures)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def dask_available() -> bool:
    """Whether ``dask.distributed`` is installed (the ``sweep`` extra)."""
    return importlib.util.find_spec("distributed") is not None


def add_executor_arguments(parser: argparse.ArgumentParser) -> None:
    """The command-line options of a sweep's executor, the same in every script that runs one:
    ``--executor`` (a Dask ``LocalCluster`` by default when Dask is installed, else serial),
    ``--scheduler`` (an existing cluster's address) and ``--workers`` (LocalCluster size)."""
    parser.add_argument("--executor", choices=("serial", "dask"), default="dask" if dask_available() else "serial",
                        help="where the runs execute (default: a Dask LocalCluster when dask[distributed] is installed)")
    parser.add_argument("--scheduler", default=None, help="address of an existing Dask scheduler, e.g. tcp://host:8786")
    parser.add_argument("--workers", type=int, default=None, help="LocalCluster worker processes (default: one per core)")


def executor_options(args: argparse.Namespace) -> dict[str, Any]:
    """The keyword arguments of :func:`map_runs` from :func:`add_executor_arguments`' options."""
    return {"executor": args.executor, "scheduler": args.scheduler, "n_workers": args.workers}


def comparable(row: Mapping[str, Any]) -> dict[str, Any]:
    """``row`` without its timing fields: what must not depend on the executor."""
    return {k: v for k, v in row.items() if k not in TIMING_KEYS}

