"""benchmarks/safety.py's per-run records: a large run split in seed chunks and merged gives
the report of the whole run; chunks that overlap within a commit, or mix commits without a
bridge of identical shared runs, are refused."""

import argparse
import csv
import dataclasses
import math
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import safety  # noqa: E402

METHODS = ("qp_ssm", "pinv")


@pytest.fixture(scope="module")
def runs() -> list[safety.Run]:
    """Two short scenarios per robot on two robots, two methods."""
    return [run for robot in ("mico2", "ur5") for seed in (0, 1) for run in safety.evaluate((robot, seed, METHODS, True))]


def _fields(runs) -> list[dict]:
    """The runs as dicts in (robot, seed, method) order, nan as None (nan != nan)."""
    rows = [dataclasses.asdict(r) for r in sorted(runs, key=lambda r: (r.robot, r.seed, r.method))]
    return [{k: None if isinstance(v, float) and math.isnan(v) else v for k, v in row.items()} for row in rows]


def _chunk(path: Path, runs, commit="abc1234", settings=()) -> Path:
    path.mkdir()
    safety.write_runs(path / safety.RUNS_FILE, runs, commit, settings)
    return path


def test_runs_survive_the_file_exactly(tmp_path, runs):
    back, provenance = safety.read_runs(_chunk(tmp_path / "all", runs) / safety.RUNS_FILE)
    assert provenance == {("abc1234", "")}
    assert _fields(back) == _fields(runs)  # every field, the modes dict and nan times to goal included
    assert any(math.isnan(r.time_to_goal) for r in back)


def test_merged_chunks_report_as_the_whole_run(tmp_path, runs):
    chunks = [_chunk(tmp_path / "a", [r for r in runs if r.seed == 0]), _chunk(tmp_path / "b", [r for r in runs if r.seed == 1])]
    merged, commit, settings, bridges = safety.merge(chunks)
    assert (commit, settings, bridges) == ("abc1234", (), {})
    assert _fields(merged) == _fields(runs)
    assert safety.tables(merged, ["mico2", "ur5"], METHODS) == safety.tables(runs, ["mico2", "ur5"], METHODS)
    # The report names the chunks' commit, not the checkout's that merges them.
    text = safety.report(merged, ["mico2", "ur5"], METHODS, "merged", tmp_path / "out", commit, settings)
    assert "commit abc1234," in text and "PlannerConfig: that commit's defaults." in text
    with open(tmp_path / "out" / "safety.csv", newline="") as f:
        assert {row["commit"] for row in csv.DictReader(f)} == {"abc1234"}


def test_overlapping_chunks_are_refused(tmp_path, runs):
    a = _chunk(tmp_path / "a", runs[:3])
    b = _chunk(tmp_path / "b", runs[2:])
    with pytest.raises(SystemExit, match="chunks of one commit must not overlap"):
        safety.merge([a, b])


def test_chunks_of_different_commits_are_refused_without_a_bridge(tmp_path, runs):
    a = _chunk(tmp_path / "a", runs[:2], "abc1234")
    b = _chunk(tmp_path / "b", runs[2:], "def5678")
    with pytest.raises(SystemExit, match="different commits .* not bridged .* shared runs none"):
        safety.merge([a, b])
    # Sharing fewer runs than BRIDGE_RUNS is no bridge either.
    c = _chunk(tmp_path / "c", runs, "def5678")
    with pytest.raises(SystemExit, match=f"at least {safety.BRIDGE_RUNS} needed"):
        safety.merge([a, c])


@pytest.fixture
def short_bridges(monkeypatch):
    """A bridge of one shared run per (robot, method): the fixture's runs are few."""
    monkeypatch.setattr(safety, "BRIDGE_RUNS", 1)


def _seeds(runs, *seeds):
    return [r for r in runs if r.seed in seeds]


def test_chunks_of_commits_bridged_by_identical_runs_merge_as_the_whole_run(tmp_path, runs, short_bridges):
    """The later commit re-ran seed 1 (its wall times differ) and ran seed 2; the merge counts
    seed 1 once, names both commits and the bridge, and a merged directory bridges again."""
    later = [dataclasses.replace(r, seconds=r.seconds + 1.0) for r in _seeds(runs, 1)]
    new = [dataclasses.replace(r, seed=2) for r in _seeds(runs, 1)]
    a = _chunk(tmp_path / "a", _seeds(runs, 0, 1), "abc1234")
    b = _chunk(tmp_path / "b", later + new, "def5678")
    merged, commit, settings, bridges = safety.merge([a, b])
    assert commit == "abc1234 & def5678" and settings == ()
    assert bridges == {("abc1234", "def5678"): len(later)}
    assert _fields(merged) == _fields(runs + new)
    safety.report(merged, ["mico2", "ur5"], METHODS, "merged", tmp_path / "ab", commit, settings)
    # The merged directory is one chunk of "abc1234 & def5678"; a third commit bridges to it.
    c = _chunk(tmp_path / "c", [dataclasses.replace(r, seconds=0.5) for r in new], "0badc0d")
    again = safety.merge([tmp_path / "ab", c])
    assert again.commit == "abc1234 & def5678 & 0badc0d" and _fields(again.runs) == _fields(runs + new)
    # A chain of bridges links commits that share no run themselves.
    d = _chunk(tmp_path / "d", new + [dataclasses.replace(r, seed=3) for r in new], "0badc0d")
    assert len(safety.merge([a, b, d]).runs) == len(runs) + 2 * len(new)


def test_a_bridge_that_measures_differently_is_refused_by_name(tmp_path, runs, short_bridges):
    a = _chunk(tmp_path / "a", runs, "abc1234")
    first = runs[0]
    moved = _chunk(tmp_path / "b", [dataclasses.replace(first, min_distance=first.min_distance + 1e-9)], "def5678")
    with pytest.raises(SystemExit, match=r"differs between commit abc1234 .* and commit def5678 .*: min_distance"):
        safety.merge([a, moved])
    # A measure the older file lacks is not compared; one the newer file records differently is.
    older = _chunk(tmp_path / "c", [dataclasses.replace(first, goal_distance=None)], "0badc0d")
    assert len(safety.merge([a, older]).runs) == len(runs)
    arrived = _chunk(tmp_path / "d", [dataclasses.replace(first, arrived=not first.arrived)], "0badc0d")
    with pytest.raises(SystemExit, match="arrived"):
        safety.merge([a, arrived])


def test_every_robot_and_method_needs_its_own_bridge(tmp_path, runs, short_bridges):
    """A bridge of QP + SSM runs says nothing about pinv's: the later commit's pinv runs are refused."""
    a = _chunk(tmp_path / "a", _seeds(runs, 0), "abc1234")
    bridge = [r for r in _seeds(runs, 0) if r.method == "qp_ssm"]
    b = _chunk(tmp_path / "b", bridge + _seeds(runs, 1), "def5678")
    with pytest.raises(SystemExit, match=r"not bridged for \w+ pinv"):
        safety.merge([a, b])


def test_chunks_of_different_planner_settings_are_refused(tmp_path, runs):
    off = safety.parse_settings(["escape_horizon=0", "retreat_derate=0.5"])
    assert off == (("escape_horizon", 0.0), ("retreat_derate", 0.5))
    a = _chunk(tmp_path / "a", runs[:2])
    b = _chunk(tmp_path / "b", runs[2:], settings=off)
    with pytest.raises(SystemExit, match="different --set"):
        safety.merge([a, b])
    c = _chunk(tmp_path / "c", runs[2:], settings=off)
    d = _chunk(tmp_path / "d", runs[:2], settings=safety.parse_settings(["retreat_derate=0.5", "escape_horizon=0.0"]))
    merged = safety.merge([c, d])
    assert len(merged.runs) == len(runs) and merged.settings == off


def test_settings_name_real_numeric_config_fields():
    assert safety.parse_settings(["escape_samples=32"]) == (("escape_samples", 32),)
    for bad, message in (("horizon=1", "PlannerConfig setting"), ("escape_horizon", "NAME=VALUE"),
                         ("escape_samples=1.5", "an integer"), ("d_safe=near", "a number"),
                         ("escape_horizon=-1", "escape_horizon"), ("field=traditional", "PlannerConfig setting")):
        with pytest.raises(ValueError, match=message):
            safety.parse_settings([bad])


def test_a_setting_changes_the_planner_and_travels_with_its_runs(tmp_path):
    settings = safety.parse_settings(["escape_horizon=0"])
    assert safety.make_planner(safety.load_robot("ur5"), "qp_ssm", settings).config.escape_horizon == 0.0
    safety.main(["--only", "ur5:1", "--executor", "serial", "--methods", "qp_ssm", "--set", "escape_horizon=0",
                 "--out", str(tmp_path)])
    _, provenance = safety.read_runs(tmp_path / safety.RUNS_FILE)
    assert {text for _, text in provenance} == {"escape_horizon=0.0"}
    assert "--set escape_horizon=0.0" in (tmp_path / "safety.md").read_text()
    with pytest.raises(SystemExit):  # argparse's error: an unknown setting is named, not run
        safety.main(["--only", "ur5:1", "--set", "escape_horizn=0", "--out", str(tmp_path)])


def test_a_file_from_before_settings_reads_its_retreat_derate(tmp_path, runs):
    path = _chunk(tmp_path / "old", runs) / safety.RUNS_FILE
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=[k if k != "settings" else "retreat_derate" for k in rows[0]])
        writer.writeheader()
        writer.writerows({**{k: v for k, v in row.items() if k != "settings"}, "retreat_derate": "0.0"} for row in rows)
    merged = safety.merge([path.parent])
    assert merged.settings == (("retreat_derate", 0.0),) and _fields(merged.runs) == _fields(runs)


def test_a_missing_or_damaged_file_names_itself(tmp_path, runs):
    with pytest.raises(SystemExit, match="does not exist"):
        safety.merge([tmp_path / "nowhere"])
    path = _chunk(tmp_path / "a", runs[:1]) / safety.RUNS_FILE
    path.write_text(path.read_text().replace(",True,", ",yes,", 1))
    with pytest.raises(SystemExit, match=r"runs.csv:2: .*expected True or False"):
        safety.read_runs(path)


def test_a_file_from_before_the_detection_rule_reads_as_unjudged(tmp_path, runs):
    """Chunks written before ``detected_escape`` existed merge and report without its tables."""
    path = _chunk(tmp_path / "old", runs) / safety.RUNS_FILE
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=[k for k in rows[0] if k != "detected_escape"])
        writer.writeheader()
        writer.writerows({k: v for k, v in row.items() if k != "detected_escape"} for row in rows)
    back, _ = safety.read_runs(path)
    assert all(r.detected_escape is None for r in back)
    assert _fields([dataclasses.replace(r, detected_escape=None) for r in runs]) == _fields(back)
    old, _ = safety.tables(back, ["mico2", "ur5"], METHODS)
    new, _ = safety.tables(runs, ["mico2", "ur5"], METHODS)
    assert "detection rule" not in old and "detection rule" in new


def test_only_names_scenarios_as_robot_and_seed():
    assert safety.parse_only("mico2:3,ur5:17,mico2:3") == [("mico2", 3), ("ur5", 17)]
    for bad in ("kuka:3", "mico2", "mico2:-1", "mico2:x", ","):
        with pytest.raises(argparse.ArgumentTypeError):
            safety.parse_only(bad)


def test_the_breach_rate_interval_brackets_the_rate_and_shrinks_with_runs():
    """Wilson intervals: none seen in 300 runs still allows up to 1.3 %; the interval holds the
    observed rate and narrows as runs accumulate."""
    low, high = safety.rate_interval(0, 300)
    assert low == 0.0 and 0.012 < high < 0.013
    for n in (100, 1000, 10000):
        low, high = safety.rate_interval(n // 25, n)
        assert low < 0.04 < high
    assert safety.rate_interval(400, 10000)[1] - safety.rate_interval(400, 10000)[0] < safety.rate_interval(4, 100)[1] - safety.rate_interval(4, 100)[0]
    assert all(map(math.isnan, safety.rate_interval(0, 0)))


def test_only_runs_just_the_named_scenarios(tmp_path):
    safety.main(["--only", "ur5:1,mico2:0", "--executor", "serial", "--methods", "pinv", "--out", str(tmp_path)])
    back, _ = safety.read_runs(tmp_path / safety.RUNS_FILE)
    assert sorted((r.robot, r.seed, r.method) for r in back) == [("mico2", 0, "pinv"), ("ur5", 1, "pinv")]
    assert "--only ur5:1,mico2:0" in (tmp_path / "safety.md").read_text()


def test_runs_that_did_not_arrive_say_how_far_from_the_goal_they_ended(runs):
    assert all(r.goal_distance is not None and 0.0 <= r.goal_distance < 2.0 for r in runs)
    base = next(r for r in runs if r.method == "qp_ssm")
    stalled = [dataclasses.replace(base, seed=100 + i, survivable=True, breach=False, collision=False, arrived=False,
                                   kind="fast", goal_distance=d) for i, d in enumerate((0.01, 0.02, 0.4))]
    text = safety.failures(stalled)
    assert "| fast | 3 |" in text and text.rstrip().endswith("| 0.020 | 2 | - |")  # median 0.02 m, two within 5 cm
    old = safety.failures([dataclasses.replace(r, goal_distance=None) for r in stalled])
    assert old.rstrip().endswith("| - | - | - |")  # a runs file from before the field


def test_breaches_split_by_whether_the_arm_was_closing(runs):
    base = dataclasses.replace(runs[0], breach=True, min_distance=0.01, survivable=True, causal_survivable=True,
                               causal_escape=True, detected_escape=True)
    split = [dataclasses.replace(base, seed=100 + i, arm_approach=v) for i, v in enumerate((-0.2, 0.0, 0.0005, 0.03))]
    assert safety.summarise(split)["breaches_arm_closing"] == 1  # only 3 cm/s is the arm's doing
    old = split + [dataclasses.replace(base, seed=200, arm_approach=None)]  # a file from before the measure
    assert safety.summarise(old)["breaches_arm_closing"] is None
    lines = safety.tables(old, [base.robot], (base.method,))[0].splitlines()
    column = [c.strip() for c in lines[2].split("|")].index("of them, arm closing")
    assert [c.strip() for c in lines[4].split("|")][column] == "-"


def test_ssm_closing_counts_runs_and_reads_dash_for_older_files(runs):
    assert all(r.ssm_closing is not None and r.ssm_closing >= 0 for r in runs)
    base = dataclasses.replace(runs[0], survivable=True, causal_survivable=True, causal_escape=True, detected_escape=True)
    counted = [dataclasses.replace(base, seed=100 + i, ssm_closing=n) for i, n in enumerate((0, 3, 0, 12))]
    assert safety.summarise(counted)["ssm_closing"] == 2  # runs, not ticks
    old = counted + [dataclasses.replace(base, seed=200, ssm_closing=None)]
    assert safety.summarise(old)["ssm_closing"] is None
    lines = safety.tables(old, [base.robot], (base.method,))[0].splitlines()
    column = [c.strip() for c in lines[2].split("|")].index("SSM, arm closing")
    assert [c.strip() for c in lines[4].split("|")][column] == "-"


def test_arrivals_with_the_later_allowance_count_only_runs_that_were_given_it(runs):
    """late_arrival is the time to goal once a run that did not arrive is given the reach from
    where the person left it (nan: not then either); a set with a run not given it has no count."""
    base = dataclasses.replace(runs[0], survivable=True, breach=False, collision=False, kind="fast")
    given = [dataclasses.replace(base, seed=100 + i, arrived=arrived, time_to_goal=t, late_arrival=late)
             for i, (arrived, t, late) in enumerate(((True, 9.0, 9.0), (False, math.nan, 31.5), (False, math.nan, math.nan)))]
    summary = safety.summarise(given)
    assert (summary["arrivals"], summary["late_arrivals"]) == (1, 2)
    assert safety.summarise(given + [dataclasses.replace(base, seed=200, late_arrival=None)])["late_arrivals"] is None
    assert safety.failures(given).rstrip().endswith("| 1 |")  # of the two that did not arrive in time, one later


def test_late_arrivals_is_asked_for_on_the_command_line(tmp_path):
    safety.main(["--only", "ur5:1", "--executor", "serial", "--methods", "pinv", "--late-arrivals", "--out", str(tmp_path)])
    back, _ = safety.read_runs(tmp_path / safety.RUNS_FILE)
    assert all(r.late_arrival is not None for r in back)
    assert "--late-arrivals`" in (tmp_path / "safety.md").read_text()
