"""benchmarks/paired.py: a candidate's runs against the baseline's, scenario by scenario, on the
baseline's escape set held fixed; and the --only list of the baseline's breaches."""

import dataclasses
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import paired  # noqa: E402
import safety  # noqa: E402

TEMPLATE = safety.Run(
    robot="mico2", seed=0, kind="fast", method="qp_ssm", survivable=True, min_distance=0.06, collision=False,
    breach=False, ssm_violations=0, protective_stops=0, arrived=True, time_to_goal=3.0, finite=True,
    accel_excess=0.0, steps=100, seconds=1.0, peak_speed=1.0, dropout=0.0, causal_escape=True,
)


def _run(seed: int, robot: str = "mico2", **changes) -> safety.Run:
    return dataclasses.replace(TEMPLATE, robot=robot, seed=seed, **changes)


BREACH = {"breach": True, "arrived": False, "min_distance": 0.02}
COLLISION = {**BREACH, "collision": True, "min_distance": -0.001}


def _chunk(path: Path, runs) -> Path:
    path.mkdir()
    safety.write_runs(path / safety.RUNS_FILE, runs, "abc1234")
    return path


def test_the_counts_saved_and_new_are_per_scenario():
    baseline = [_run(0, **COLLISION), _run(1, **BREACH), _run(2), _run(3, **BREACH, arm_approach=0.1)]
    candidate = [_run(0, **BREACH), _run(1), _run(2, **BREACH), _run(3, **COLLISION)]
    cells = paired.row(paired.pair(baseline, candidate))
    assert cells["runs"] == "4"
    assert (cells["collisions"], cells["breaches"], cells["arrivals"]) == ("1 -> 1", "3 -> 3", "1 -> 1")
    # Equal totals, yet one breach and one collision saved and one of each new.
    assert [cells[n] for n in ("breaches saved", "new breaches", "collisions saved", "new collisions")] == ["1", "1", "1", "1"]
    # Closest-approach changes (mm): +21, +40, -40, -21.
    assert (cells["closest change, median (mm)"], cells["p10"], cells["p90"]) == ("+0.0", "-34.3", "+34.3")


def test_the_escape_set_is_the_baselines():
    """A run the baseline held an escape for stays in the set when the candidate's run breaches
    and loses its escape; a run without an escape in the baseline stays out."""
    baseline = [_run(0), _run(1, **BREACH, causal_escape=False)]
    candidate = [_run(0, **BREACH, causal_escape=False), _run(1)]
    text = paired.report(paired.pair(baseline, candidate), "qp_ssm", "causal", "cmd")
    in_set, every = text.split("Every paired run")
    assert "| all | 1 | 0 -> 0 | 0 -> 1 | 1 -> 0 | 0 | 1 |" in in_set
    assert "| all | 2 | 0 -> 0 | 1 -> 1 | 1 -> 1 | 1 | 1 |" in every


def test_a_candidate_run_without_a_baseline_is_refused():
    with pytest.raises(SystemExit, match="1 runs have no baseline run"):
        paired.pair([_run(0)], [_run(0), _run(1)])


def test_the_selection_lists_the_rules_breaches(tmp_path, capsys):
    runs = [_run(5, "ur5", **BREACH), _run(2, **BREACH, arm_approach=0.1), _run(3, **BREACH, causal_escape=False),
            _run(4), _run(1, **BREACH, arm_approach=0.0)]
    base = str(_chunk(tmp_path / "base", runs))
    paired.main(["--baseline", base, "--select", "breaches"])
    assert capsys.readouterr().out.strip() == "mico2:1,mico2:2,ur5:5"
    paired.main(["--baseline", base, "--select", "arm_closing"])
    assert capsys.readouterr().out.strip() == "mico2:2"


def test_the_command_line_reports_the_candidates_settings(tmp_path, capsys):
    base = _chunk(tmp_path / "base", [_run(0, **BREACH), _run(1)])
    candidate = tmp_path / "candidate"
    candidate.mkdir()
    safety.write_runs(candidate / safety.RUNS_FILE, [_run(0)], "def5678", (("slack_distance_power", 2.0),))
    paired.main(["--baseline", str(base), "--candidate", str(candidate)])
    out = capsys.readouterr().out
    assert "commit def5678, slack_distance_power=2" in out
    assert "| mico2 | 1 | 0 -> 0 | 1 -> 0 | 0 -> 1 | 1 | 0 |" in out


def test_every_keeps_every_nth_of_the_selection(tmp_path, capsys):
    runs = [_run(seed, **BREACH) for seed in range(7)] + [_run(seed, "ur5", **BREACH) for seed in (1, 2, 3)]
    base = str(_chunk(tmp_path / "base", runs))
    paired.main(["--baseline", base, "--select", "breaches", "--every", "3"])
    assert capsys.readouterr().out.strip() == "mico2:0,mico2:3,mico2:6,ur5:3"
    with pytest.raises(SystemExit):
        paired.main(["--baseline", base, "--select", "breaches", "--every", "0"])


def test_only_reports_the_pairs_of_the_named_scenarios(tmp_path, capsys):
    """One candidate directory holding a screen (mico2 0) and a control set (mico2 1, ur5 1):
    each set is reported on its own."""
    base = _chunk(tmp_path / "base", [_run(0, **BREACH), _run(1), _run(1, "ur5")])
    candidate = _chunk(tmp_path / "candidate", [_run(0), _run(1, **BREACH), _run(1, "ur5")])
    paired.main(["--baseline", str(base), "--candidate", str(candidate), "--only", "mico2:0"])
    assert "| all | 1 | 0 -> 0 | 1 -> 0 | 0 -> 1 | 1 | 0 |" in capsys.readouterr().out
    paired.main(["--baseline", str(base), "--candidate", str(candidate), "--only", "mico2:1,ur5:1"])
    assert "| all | 2 | 0 -> 0 | 0 -> 1 | 2 -> 1 | 0 | 1 |" in capsys.readouterr().out
