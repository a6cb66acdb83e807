"""vpf_qp.bench (the scene, the step timing, the reports) and smoke runs of the step-timing and
solver-comparison benchmarks. No timing is asserted: the machine may be loaded."""

from __future__ import annotations

import csv
import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

from vpf_qp import bench, solvers
from vpf_qp.distance import capsule_distances
from vpf_qp.geometry import pack_obstacles

ROOT = Path(__file__).resolve().parents[1]


def _script(name: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "benchmarks" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def _nearest(scene: bench.Scene) -> np.ndarray:
    """Per obstacle (a human arm is one), the nearest link distance at the start (m)."""
    scene.robot.update(scene.q_start)
    A, B, R = scene.robot.capsule_segments()
    packed = pack_obstacles(scene.obstacles)
    d = capsule_distances(A, B, R, packed).distance.min(axis=0)
    return np.array([d[packed.source == i].min() for i in range(len(scene.obstacles))])


@pytest.mark.parametrize("robot", bench.ROBOTS)
def test_obstacles_in_range_and_far_ones_out_of_it(robot):
    scene = bench.scene(robot, 16)
    assert scene.num_obstacles == 16 and len(scene.obstacles) == 14
    nearest = _nearest(scene)
    reach = max(scene.config.d_f, scene.config.d_influence)
    assert np.all((nearest[:2] > scene.config.d_safe) & (nearest[:2] < scene.config.d_f))  # human arm, sphere
    assert np.all(nearest[2:] > reach)


def test_obstacle_counts():
    assert [bench.scene("mico2", n).num_obstacles for n in bench.OBSTACLE_COUNTS] == list(bench.OBSTACLE_COUNTS)
    with pytest.raises(ValueError):
        bench.scene("mico2", 2)
    a, b = bench.far_capsules(3), bench.far_capsules(3)
    assert all(np.array_equal(x.a, y.a) for x, y in zip(a, b))  # seeded


@pytest.mark.parametrize("oscillation", ["none", "virtual_target"])
def test_time_steps_records_wall_cpu_and_solve_time(oscillation):
    timing = bench.time_steps(solvers.default(), 30, bench.scene("panda"), oscillation)
    assert timing.times_ns.shape == timing.cpu_ns.shape == timing.solve_ns.shape == (30,)
    assert np.all(timing.cpu_ns >= 0) and np.all(timing.solve_ns > 0)
    row = timing.summary()
    assert (row["robot"], row["nv"], row["lookahead"], row["obstacles"], row["steps"]) == ("panda", 7, oscillation != "none", 4, 30)
    assert row["step_median_us"] <= row["step_p99_us"] <= row["step_max_us"]


def test_write_report(tmp_path):
    env = bench.environment()
    assert {"date", "machine", "load average (1, 5, 15 min)", "versions"} <= set(env)
    rows = [{"a": 1, "b": 0.5}, {"a": 2, "b": float("nan")}]
    md, out = bench.write_report(tmp_path / "r", "Title", env, [("Part", bench.markdown_table(rows, [("a", "A"), ("b", "B")]))], rows)
    text = md.read_text()
    assert "# Title" in text and "load average" in text and "| 2 | - |" in text
    lines = out.read_text().splitlines()
    assert lines[0].startswith("# date:") and list(csv.DictReader(l for l in lines if not l.startswith("#")))[0] == {"a": "1", "b": "0.5"}


def test_step_timing_script(tmp_path, capsys):
    module = _script("step_timing")
    assert module.main(["--steps", "20", "--other-steps", "10", "--robots", "mico2,panda",
                        "--solvers", f"{solvers.default()},pinv", "--stage-steps", "30", "--out", str(tmp_path)]) == 0
    text = (tmp_path / "step_timing.md").read_text()
    for heading in ("## Goals", "## Per robot and backend", "## Against the obstacle count", "## Against the degrees of freedom",
                    "## Where a step's time goes"):
        assert heading in text
    assert "| distances |" in text and "| QP solve (backend, its data check included) |" in text
    assert (tmp_path / "step_timing.png").stat().st_size > 0
    rows = [r for r in csv.DictReader(l for l in (tmp_path / "step_timing.csv").read_text().splitlines() if not l.startswith("#"))]
    assert len(rows) == 2 * 2 * 2 + 3 * 2  # robot x backend x look-ahead, then 1, 16, 64 capsules x look-ahead


def test_solver_comparison_script(tmp_path):
    module = _script("solver_comparison")
    assert module.shifted_geometric_mean(np.array([2e-6, 2e-6])) == pytest.approx(2e-6)
    assert module.main(["--per-robot", "1", "--robots", "mico2", "--solvers", "daqp_native,proxsuite", "--out", str(tmp_path)]) == 0
    text = (tmp_path / "solver_comparison.md").read_text()
    assert "| daqp_native |" in text and "| proxsuite |" in text and (tmp_path / "solver_comparison.png").stat().st_size > 0


def test_escape_timing_script(capsys):
    module = _script("escape_timing")
    module.main(["--samples", "6", "--robots", "mico2,ur5"])
    text = capsys.readouterr().out
    assert "| robot | nv | check median (µs) |" in text and "| mico2 | 6 |" in text and "| ur5 | 6 |" in text
    row = module.measure("panda", 6, module.PlannerConfig(escape_horizon=module.ESCAPE_HORIZON))
    assert row["searches"] >= 1 and row["search_median_us"] > row["check_median_us"] > 0
    with pytest.raises(ValueError, match="look-ahead is off"):
        module.measure("panda", 6, module.PlannerConfig())  # the default


def test_tracker_script(capsys):
    module = _script("tracker")
    module.main(["--seeds", "2"])
    rows = [line for line in capsys.readouterr().out.splitlines() if line.startswith("| ") and "tracker" not in line]
    assert len(rows) == len(module.TRACKERS)
    for line in rows:
        numbers = [float(x) for cell in line.split("|")[2:-1] for x in cell.replace(",", " ").replace("/", " ").split()]
        assert len(numbers) == 12 and all(np.isfinite(numbers))
    # The seed-averaged lag of a fast reach: the latency (50-100 ms) plus the filter's, below 0.4 s.
    pickup = float(rows[0].split("|")[3])
    assert 0.1 < pickup < 0.4
