"""Were the safety suite's breaches still avoidable once the person's motion could be seen?

The suite's causal rule (``benchmarks/safety.py``) judges a run from its state at the delivery
of the first frame captured after the onset, and shows an escape from there with the person's
whole future motion known. That frame may carry a hand that has moved a few millimetres, which
no detector can tell from the sensor's noise. This tool re-runs the runs of a ``runs.csv`` that
breached although an escape was shown, and asks, along each run's own trajectory:

* **detected** (s): :func:`safety.detected_at`, the delivery of the first frame captured after
  the onset in which the wrist or the hand lies more than :data:`safety.DETECTION_SIGMAS` noise
  deviations from its true position at the onset: the earliest a detector could flag the
  motion, and a generous one. The suite's detection rule asks for an escape from that tick;
  this tool says how long before or after it the last escape was;
* **last escape** (s): the latest tick, before the run first went below ``d_safe``, from which
  :func:`safety.find_escape` still shows an escape from the run's own state (doubling, then
  bisection, from the causal tick). The escape found is a witness, checked at every tick. The
  search takes a lost tick to be lost at every later tick too, so the time is what it found, not
  a proven bound. Later ticks do not count: an escape from there would only keep ``d_safe`` after
  the breach.

A run whose last escape comes before its detection was lost before a detector could see the
motion, along the trajectory this controller had taken by then. One whose last escape comes at
or after the detection leaves that much time to a controller that reacts at the detection. The
escape still knows where the hand goes.

    python benchmarks/detection.py --runs benchmarks/results/safety_3000/runs.csv [more runs.csv ...]
                                   [--method qp_ssm] [--executor dask --workers 2] [--out DIR]

writes ``detection.md`` (the split per robot and per kind, then one row per run) in ``--out``.
The runs are re-run at the checked-out commit; the report names both commits and counts the
re-runs whose closest approach differs from the file's (the checkout then behaves otherwise).
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import safety  # noqa: E402

from vpf_qp import bench, sweep  # noqa: E402
from vpf_qp.config import PlannerConfig  # noqa: E402
from vpf_qp.robots import load_robot  # noqa: E402


@dataclass(frozen=True)
class Detection:
    """One breached run: the onset, the causal tick's time, the detection and the last escape
    (s; None when not even the causal tick has an escape shown), its closest approach (m) in
    the re-run and in the runs file."""

    robot: str
    seed: int
    kind: str
    onset: float
    causal: float
    detected: float
    last_escape: float | None
    min_distance: float
    recorded_distance: float

    @property
    def escapable_after_detection(self) -> bool:
        return self.last_escape is not None and self.last_escape >= self.detected


def last_escape_tick(robot, case: safety.Case, states: list, first: int, end: int, d_safe: float) -> int | None:
    """The latest tick in [``first``, ``end``] whose recorded state (q, last command) has an
    escape (:func:`safety.find_escape`, horizon to the end of the case), by doubling then
    bisection; None when ``first`` itself has none. ``end``: the run's first tick below
    ``d_safe``, or its last."""
    last_tick = case.last_tick()

    def escapes(tick: int) -> bool:
        return safety.find_escape(robot, case, *states[tick], tick, last_tick, d_safe) is not None

    end = min(end, len(states) - 1)
    if first > end or not escapes(first):
        return None
    good, stride = first, 1
    while good + stride <= end and escapes(good + stride):
        good, stride = good + stride, stride * 2
    bad = min(good + stride, end + 1)
    while bad - good > 1:
        mid = (good + bad) // 2
        good, bad = (mid, bad) if escapes(mid) else (good, mid)
    return good


def analyse(task: tuple[str, int, str, float]) -> Detection:
    """Re-run (robot, seed, method) with its states recorded; its :class:`Detection` (the last
    item: the run's closest approach in its runs file, m)."""
    name, seed, method, recorded = task
    robot = load_robot(name)
    case = safety.draw_case(robot, seed)
    frames = case.stream().frames(0.0, case.duration)
    record = safety.Record()
    run = safety.run_case(robot, safety.make_planner(robot, method), case, method, frames=frames, record=record, judge="none")
    causal = safety.reaction_tick(safety.seen_at(case, frames))
    d_safe = PlannerConfig().d_safe
    below = np.flatnonzero(np.asarray(record.distance) < d_safe)
    last = last_escape_tick(robot, case, record.state, causal, int(below[0]) if below.size else len(record.state) - 1, d_safe)
    return Detection(
        robot=name, seed=seed, kind=case.kind, onset=case.onset, causal=causal * safety.DT,
        detected=safety.detected_at(case, frames), last_escape=None if last is None else last * safety.DT,
        min_distance=run.min_distance, recorded_distance=recorded,
    )


def _split(detections: list[Detection], key) -> list[str]:
    """Table rows: per value of ``key`` (and all), the breaches, those escapable after the
    detection and those lost before it."""
    groups = sorted({key(d) for d in detections})
    rows = []
    for group in [*groups, "all"]:
        chosen = [d for d in detections if group in (key(d), "all")]
        after = sum(d.escapable_after_detection for d in chosen)
        rows.append(f"| {group} | {len(chosen)} | {after} | {len(chosen) - after} |")
    return rows


def report(detections: list[Detection], source: str, command: str) -> str:
    """The markdown report: the split per robot and per kind, then one row per run."""
    after = [d for d in detections if d.escapable_after_detection]
    changed = [d for d in detections if d.min_distance != d.recorded_distance]
    env = bench.environment()
    lines = [
        "# Breaches with an escape shown: still escapable once the motion was visible?",
        "",
        f"{env['date']}, {env['machine']}; {env['versions']}.",
        "",
        f"`{command}`: the runs of {source} re-run at commit {env['commit']}; "
        f"{len(changed)} re-runs came closer or less close than the file says"
        + (f" ({', '.join(f'{d.robot} {d.seed}' for d in changed)}: the checkout behaves otherwise)." if changed else "."),
        "",
        f"{len(detections)} runs; an escape from the run's own state at or after the detection "
        f"({safety.DETECTION_SIGMAS:g} sigma, wrist or hand): **{len(after)}**; the last escape before it: "
        f"**{len(detections) - len(after)}**.",
        "",
        "| robot | breaches | escapable after the detection | lost before it |",
        "|---|---|---|---|",
        *_split(detections, lambda d: d.robot),
        "",
        "| kind | breaches | escapable after the detection | lost before it |",
        "|---|---|---|---|",
        *_split(detections, lambda d: d.kind),
        "",
        "| robot | seed | kind | onset (s) | causal tick (s) | detected (s) | last escape (s) | margin (s) | min dist (m) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for d in detections:
        last = "-" if d.last_escape is None else f"{d.last_escape:.2f}"
        margin = "-" if d.last_escape is None else f"{d.last_escape - d.detected:+.2f}"
        lines.append(f"| {d.robot} | {d.seed} | {d.kind} | {d.onset:.2f} | {d.causal:.2f} | {d.detected:.2f} | {last} | "
                     f"{margin} | {d.min_distance:.3f} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=Path, nargs="+", required=True, help=f"{safety.RUNS_FILE} files of benchmarks/safety.py")
    parser.add_argument("--method", default="qp_ssm", choices=list(safety.METHODS))
    sweep.add_executor_arguments(parser)
    parser.add_argument("--out", type=Path, default=None, help="directory of detection.md (default: beside the first --runs)")
    args = parser.parse_args(argv)
    tasks, commits = [], set()
    for path in args.runs:
        runs, provenance = safety.read_runs(path)
        commits |= {commit for commit, _ in provenance}
        tasks += [(r.robot, r.seed, r.method, r.min_distance) for r in runs
                  if r.method == args.method and r.causal_escape and r.breach]
    tasks.sort(key=lambda task: (safety.ROBOTS.index(task[0]), task[1]))
    detections = sweep.map_runs(analyse, tasks, **sweep.executor_options(args), label="detection")
    source = f"{', '.join(f'`{p}`' for p in args.runs)} (commit {', '.join(sorted(commits))})"
    text = report(detections, source, "python benchmarks/detection.py " + " ".join(argv if argv is not None else sys.argv[1:]))
    out = args.out or args.runs[0].parent
    out.mkdir(parents=True, exist_ok=True)
    (out / "detection.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
