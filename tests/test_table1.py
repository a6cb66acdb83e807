"""Smoke test of benchmarks/table1.py: the seeded sphere suite and one small end-to-end table."""

from __future__ import annotations

import csv
import importlib.util
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from vpf_qp import suites
from vpf_qp.config import PlannerConfig
from vpf_qp.robots import load_robot

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def table1():
    spec = importlib.util.spec_from_file_location("table1", ROOT / "benchmarks" / "table1.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["table1"] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    yield module
    sys.modules.pop("table1", None)


def test_random_sphere_is_seeded_and_blocks_the_path(table1):
    robot = load_robot("mico2")
    a = table1.random_sphere(robot, 3)
    b = table1.random_sphere(robot, 3)
    np.testing.assert_array_equal(a.q_start, b.q_start)
    (sphere,) = a.obstacles_at(0.0)
    (same,) = b.obstacles_at(0.0)
    np.testing.assert_array_equal(sphere.center, same.center)
    assert suites.SPHERE_RADIUS[0] <= sphere.radius <= suites.SPHERE_RADIUS[1]
    # on or within a few cm of the straight path, at 30-70 % of its length
    assert a.path.distance(sphere.center) <= math.sqrt(2) * suites.SPHERE_OFFSET + 1e-9
    along = float((np.asarray(sphere.center) - a.path.origin) @ a.path.axes[0]) / a.path.length
    assert suites.SPHERE_ALONG[0] - 1e-9 <= along <= suites.SPHERE_ALONG[1] + 1e-9
    # neither the start nor the goal configuration breaches the safety distance
    d_safe = PlannerConfig().d_safe
    assert suites.arm_clearance(robot, a.q_start, a) >= d_safe
    assert suites.arm_clearance(robot, a.goal, a) >= d_safe
    assert not np.array_equal(table1.random_sphere(robot, 4).q_start, a.q_start)
    assert a.duration == table1.DEFAULT_HORIZON  # the suite's one horizon, not a per-path duration


def test_truncated_pinv_rows_differ_from_the_literal_ones_only_in_the_cutoff(table1):
    by_key = {m.key: m for m in table1.METHODS}
    for base in ("trad", "impr", "impr_vt"):
        literal, truncated = by_key[f"{base}_pinv"], by_key[f"{base}_tsvd"]
        assert (literal.field, literal.oscillation, literal.solver) == (truncated.field, truncated.oscillation, truncated.solver)
        assert literal.overrides == () and dict(truncated.overrides) == {"pinv_cutoff": table1.TSVD_CUTOFF}


def test_small_table_end_to_end(table1, tmp_path):
    runs = tmp_path / "runs.csv"
    argv = [
        "--per-robot", "2", "--robots", "panda", "--seed", "1", "--horizon", "6",
        "--jobs", "1", "--out", str(tmp_path), "--runs-csv", str(runs),
        "--builtins", "oscillation",  # the shortest built-in: keeps the test well under a minute
        "--set", "oscillation_hysteresis=0.001",  # the --set path, on every method
    ]
    assert table1.main(argv) == 0
    text = (tmp_path / "table1.md").read_text()
    # The header is vpf_qp.bench.environment(): versions by distribution name ("pin" is pinocchio's).
    assert "--set oscillation_hysteresis=0.001" in text  # the command is in the header
    assert "numpy " in text and "pin " in text and "Python" in text and "load average" in text
    for method in table1.METHODS:
        assert method.key in text
    with open(tmp_path / "table1.csv") as f:
        rows = list(csv.DictReader(f))
    sets = {row["set"] for row in rows}
    assert {"builtin: oscillation", "random panda", "random: all"} <= sets
    assert len(rows) == len(sets) * len(table1.METHODS)
    for row in rows:
        for key in ("goal_rate", "oscillation_rate", "below_dsafe_rate", "below_df_rate", "collision_rate"):
            assert 0.0 <= float(row[key]) <= 1.0
        assert float(row["step_us_median"]) > 0
    with open(runs) as f:
        per_run = list(csv.DictReader(f))
    assert len(per_run) == (1 + 2) * len(table1.METHODS)
    assert all(r["error"] == "" for r in per_run), [r["error"] for r in per_run if r["error"]]


def test_set_refuses_an_unknown_field_before_running(table1, tmp_path):
    from vpf_qp.errors import ConfigError

    with pytest.raises(ConfigError, match="no_such_field"):
        table1.main(["--set", "no_such_field=1", "--out", str(tmp_path), "--per-robot", "0", "--builtins", ""])
