"""vpf_qp.sweep: the same rows serially and on a Dask LocalCluster; tasks are independent and seeded."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from vpf_qp import sweep
from vpf_qp.errors import InputError, UnknownNameError

needs_dask = pytest.mark.skipif(not sweep.dask_available(), reason='dask.distributed is not installed (pip install "dask[distributed]")')

TASKS = [
    sweep.Task("mico2", 0, planner={"solver": "daqp_native", "oscillation": "virtual_target"}, duration=1.0),
    sweep.Task("mico2", 1, planner={"solver": "pinv"}, overrides={"d_safe": 0.06}, duration=1.0),
    sweep.Task("ur5", 2, planner={"solver": "proxsuite"}, scenario_args={"dt": 0.05}, duration=1.0),
]


@pytest.fixture(scope="module")
def serial():
    return sweep.run(TASKS, progress=False)


def test_rows_follow_the_tasks(serial):
    assert [(r["robot"], r["seed"], r["solver"]) for r in serial] == [(t.robot, t.seed, t.planner["solver"]) for t in TASKS]
    assert serial[1]["overrides"] == {"d_safe": 0.06}
    for row, task in zip(serial, TASKS):
        assert row["steps"] == len(row["step_times"]) == len(row["cpu_times"]) == len(row["solve_times"])
        assert row["success"] == (row["arrived"] and row["min_distance"] >= task.overrides.get("d_safe", 0.05))
        assert 0 <= row["fallback_steps"] <= row["steps"] and row["max_primal_residual"] >= 0.0
    assert serial[2]["steps"] == 21  # dt 0.05 over 1 s, from t = 0: the generator's arguments reach the scenario


def test_serial_is_repeatable(serial):
    np.testing.assert_equal([sweep.comparable(r) for r in sweep.run(TASKS[:1], progress=False)], [sweep.comparable(serial[0])])


@needs_dask
def test_dask_local_cluster_gives_the_serial_rows(serial):
    rows = sweep.run(TASKS, "dask", n_workers=1, threads_per_worker=2, processes=False, progress=False)
    np.testing.assert_equal([sweep.comparable(r) for r in rows], [sweep.comparable(r) for r in serial])
    assert all(set(sweep.TIMING_KEYS) <= set(r) for r in rows)


@needs_dask
def test_map_runs_keeps_the_items_order_on_a_process_cluster():
    """Any picklable function, here on worker processes: results in the items' order."""
    items = list(range(12))
    square = functools.partial(pow, exp=2)
    assert sweep.map_runs(square, items, progress=False) == [i * i for i in items]
    assert sweep.map_runs(square, items, "dask", n_workers=2, processes=True, progress=False) == [i * i for i in items]


def test_refusals():
    with pytest.raises(InputError, match="executor"):
        sweep.run(TASKS, "threads", progress=False)
    with pytest.raises(UnknownNameError, match="random_human_arm"):
        sweep.run_task(sweep.Task("mico2", 0, generator="nowhere"))


def test_progress_bar_is_silent_off_a_terminal(capsys):
    bar = sweep.ProgressBar(3)
    bar.update(note="x")
    bar.close()
    assert capsys.readouterr().err == ""
