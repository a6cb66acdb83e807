"""Each figure of vpf_qp.plots writes a non-empty PNG and SVG for a short simulated run."""

from __future__ import annotations

import pytest

from vpf_qp import Planner, PlannerConfig, plots, scenarios
from vpf_qp.robots import load_robot
from vpf_qp.sim import simulate


@pytest.fixture(scope="module")
def trajectory():
    """Three seconds of the human-arm scenario: obstacles moving, the arm under way."""
    robot = load_robot("mico2")
    scenario = scenarios.load("human_arm", robot=robot)
    planner = Planner(robot, scenario.config(), **scenario.planner_options)
    return simulate(robot, planner, scenario, duration=3.0)


def _check(paths, stem):
    png, svg = paths
    assert (png.name, svg.name) == (stem.name + ".png", stem.name + ".svg")
    assert png.read_bytes().startswith(b"\x89PNG") and png.stat().st_size > 1000
    assert b"<svg" in svg.read_bytes()[:2000]


@pytest.mark.parametrize(
    "plot", [plots.velocity_profile, plots.joint_velocities, plots.joint_angles, plots.distance, plots.path_3d]
)
def test_figure_writes_png_and_svg(plot, trajectory, tmp_path):
    stem = tmp_path / "sub" / plot.__name__  # the folder is created
    _check(plot(trajectory, stem, label="test"), stem)


def test_distance_without_obstacles(tmp_path):
    robot = load_robot("mico2")
    scenario = scenarios.load("free", robot=robot)
    tr = simulate(robot, Planner(robot, scenario.config(), solver="pinv"), scenario, duration=0.5)
    _check(plots.distance(tr, tmp_path / "d", PlannerConfig()), tmp_path / "d")
    _check(plots.path_3d(tr, tmp_path / "p"), tmp_path / "p")


def test_comparison_and_all_figures(trajectory, tmp_path):
    _check(plots.comparison({"a": trajectory, "b": trajectory}, tmp_path / "cmp"), tmp_path / "cmp")
    _check(plots.field_comparison({"a": trajectory, "b": trajectory}, tmp_path / "fc"), tmp_path / "fc")
    paths = plots.figures(trajectory, tmp_path, prefix="run_")
    assert len(paths) == 10 and all(p.stat().st_size > 0 for p in paths)
    assert {p.suffix for p in paths} == {".png", ".svg"}
