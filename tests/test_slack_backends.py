"""benchmarks/slack_backends.py: ticks relaxed and braked per QP backend and slack power."""

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import safety  # noqa: E402
import slack_backends  # noqa: E402


def test_a_re_run_uses_the_backend_and_the_power_asked(monkeypatch):
    """panda 53: contact within 27 ticks (tests/test_arm_closing.py). The planner is built with
    the solver and the power, and every tick is counted once."""
    built = []
    make = safety.make_planner
    monkeypatch.setattr(safety, "make_planner", lambda *a, **k: built.append((a[2], k["solver"])) or make(*a, **k))
    solver, power, counts = slack_backends.analyse(("panda", 53, "quadprog", 2.0))
    assert (solver, power) == ("quadprog", 2.0)
    assert built == [((("slack_distance_power", 2.0),), "quadprog")]
    run = safety.run_case(safety.worker_robot("panda"), make(safety.worker_robot("panda"), "qp_ssm"),
                          safety.draw_case(safety.worker_robot("panda"), 53), "qp_ssm", judge="none")
    assert sum(counts.values()) == run.steps


def test_the_report_sums_the_runs_per_backend_and_power():
    results = [("osqp", 0.0, {None: 10, "distance_slack": 3, "brake": 1}), ("osqp", 0.0, {None: 5, "distance_slack": 4}),
               ("osqp", 4.0, {None: 2})]
    text = slack_backends.report(results, "cmd")
    assert "| osqp | 0 | 23 | 7 | 1 | 12.50% |" in text
    assert "| osqp | 4 | 2 | 0 | 0 | 0.00% |" in text


def test_a_backend_not_installed_is_reported_with_its_reason_and_skipped(tmp_path, monkeypatch, capsys):
    chunk = tmp_path / "chunk"
    chunk.mkdir()
    run = safety.Run(robot="ur5", seed=3, kind="fast", method="qp_ssm", survivable=True, min_distance=0.01, collision=False,
                     breach=True, ssm_violations=0, protective_stops=0, arrived=False, time_to_goal=float("nan"), finite=True,
                     accel_excess=0.0, steps=10, seconds=1.0, peak_speed=1.0, dropout=0.0, arm_approach=0.1)
    safety.write_runs(chunk / safety.RUNS_FILE, [run], "abc1234")
    seen = []
    monkeypatch.setattr(slack_backends.sweep, "map_runs", lambda function, tasks, **_: seen.extend(tasks) or [])
    monkeypatch.setattr(slack_backends.solvers, "missing", lambda: {"osqp": "cannot import osqp (ImportError)"})
    slack_backends.main(["--merge", str(chunk), "--solvers", "osqp,daqp_native", "--powers", "0,2", "--executor", "serial"])
    assert "not installed, skipped: osqp (cannot import osqp (ImportError))" in capsys.readouterr().out
    assert seen == [("ur5", 3, "daqp_native", 0.0), ("ur5", 3, "daqp_native", 2.0)]
    with pytest.raises(SystemExit):
        slack_backends.main(["--merge", str(chunk), "--powers", "-1"])


def test_an_unknown_backend_name_is_refused_with_the_known_ones(tmp_path, capsys):
    """A typo is not a backend that is "not installed": the run stops before any work."""
    with pytest.raises(SystemExit):
        slack_backends.main(["--merge", str(tmp_path), "--solvers", "daqp_nativ", "--executor", "serial"])
    error = capsys.readouterr().err
    assert "--solvers: unknown daqp_nativ" in error and "daqp_native" in error
