"""The examples run, quickly, and produce what the documentation shows.

``examples/control_loop.py`` is run on a few seconds of simulated time; ``examples/
make_figures.py`` on short runs of a subset of its figures. The full set of figure names is
checked against the images that docs/figures.md references.
"""

from __future__ import annotations

import importlib.util
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"


def _run(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    result = subprocess.run([sys.executable, *args], cwd=ROOT, capture_output=True, text=True, timeout=timeout)
    assert result.returncode == 0, f"{args} exited {result.returncode}:\n{result.stdout}\n{result.stderr}"
    return result


def _make_figures_module():
    spec = importlib.util.spec_from_file_location("make_figures", EXAMPLES / "make_figures.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_control_loop_runs_and_prints_a_summary():
    out = _run(str(EXAMPLES / "control_loop.py"), "--seconds", "2").stdout
    match = re.search(r"^(\d+) steps \(([\d.]+) s\), last mode (\w+), modes \{(.*)\}$", out, flags=re.M)
    assert match, out
    assert int(match.group(1)) == 200 and float(match.group(2)) == 2.0
    assert match.group(3) in {"attract", "detour", "arrived", "blocked", "brake"}
    summary = re.search(r"^min distance ([\d.]+|inf) m, goal distance ([\d.]+) m, overruns (\d+)$", out, flags=re.M)
    assert summary, out
    assert float(summary.group(1)) > 0.0  # the moving arm never touches the robot
    assert "brake" not in match.group(4)


def test_control_loop_with_ssm_reports_its_stops_and_the_commands_closing_inside_s_p():
    out = _run(str(EXAMPLES / "control_loop.py"), "--seconds", "8", "--ssm").stdout
    modes = re.search(r"modes \{(.*)\}$", out, flags=re.M)
    ssm = re.search(r"^SSM: (\d+) steps halted, (\d+) commands closing inside S_p \(largest excess ([\d.]+) m/s\), "
                    r"separation ([\d.]+) m$", out, flags=re.M)
    assert modes and ssm, out
    halted = int(ssm.group(1))
    assert halted > 0 and f"'ssm_stop': {halted}" in modes.group(1)  # the person comes within S_p
    # The evasion while halted closes some point inside S_p, and the loop hears of it.
    assert int(ssm.group(2)) > 0 and float(ssm.group(3)) > 0.0


def test_control_loop_realtime_option():
    # 0.2 s of wall-clock time at 100 Hz: the scheduler path with sleeping.
    out = _run(str(EXAMPLES / "control_loop.py"), "--seconds", "0.2", "--realtime").stdout
    assert re.search(r"^20 steps \(0\.20 s\)", out, flags=re.M), out


def test_make_figures_quick(tmp_path):
    stems = ["fig02_fields", "fig06_free", "fig14_human_arm"]
    args = [str(EXAMPLES / "make_figures.py"), "--out", str(tmp_path), "--duration", "0.5"]
    for stem in stems:
        args += ["--only", stem]
    out = _run(*args).stdout
    runs = {stem: wanted for stem, _, _, wanted in _make_figures_module().RUNS}
    expected = {"fig02_fields.png"} | {f"{stem}_{plot}.png" for stem in stems[1:] for plot in runs[stem]}
    written = {p.name for p in tmp_path.iterdir()}
    assert written == expected  # PNGs only: the SVGs are removed without --svg
    assert all((tmp_path / name).stat().st_size > 10_000 for name in written)
    assert (tmp_path / "fig06_free_path_3d.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "| fig06_free |" in out and "| fig14_human_arm |" in out


def test_docs_show_exactly_the_figures_make_figures_writes():
    page = (ROOT / "docs" / "figures.md").read_text(encoding="utf-8")
    shown = set(re.findall(r"\(figures/([\w.-]+\.png)\)", page))
    assert shown == set(_make_figures_module().expected_files())
    missing = [name for name in shown if not (ROOT / "docs" / "figures" / name).is_file()]
    assert not missing, f"run `python examples/make_figures.py --out docs/figures`: missing {missing}"
