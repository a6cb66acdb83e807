"""Were the safety suite's breaches still avoidable once the person's motion could be seen?

The suite's causal rule (``benchmarks/safety.py``) judges a run from its state at the delivery
of the first frame captured after the onset, and shows an escape from there with the person's
whole future motion known. That frame may carry a hand that has moved a few millimetres, which
no detector can tell from the sensor's noise. This tool re-runs the runs of a ``runs.csv`` that
breached although an escape was shown, and asks, along each run's own trajectory:

* **detected** (s): the delivery of the first frame captured after the onset in which the wrist
  or the hand lies more than :data:`DETECTION_SIGMAS` noise deviations from its true position at
  the onset (:func:`detected_at`). That is the earliest a detector could flag the motion, and a
  generous one: it knows the standing pose exactly. At 4 sigma, per joint and frame, noise alone
  crosses the threshold with probability P(chi2_3 > 16) = 1.1e-3. With two joints at 30 Hz that
  is a false alarm about every 15 s;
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

    python benchmarks/detection.py --runs benchmarks/results/safety_1000_margin/runs.csv [--method qp_ssm]
                                   [--executor dask --workers 2] [--out DIR]

writes ``detection.md`` (one row per run and the split) in ``--out``. The runs are re-run at
the checked-out commit: it should be the commit of the runs (the report names both).
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import safety  # noqa: E402

from vpf_qp import bench, sweep  # noqa: E402
from vpf_qp.config import PlannerConfig  # noqa: E402
from vpf_qp.geometry import ARM_JOINTS  # noqa: E402
from vpf_qp.robots import load_robot  # noqa: E402

#: Noise deviations a measured wrist or hand must move from its standing position to count as seen.
DETECTION_SIGMAS = 4.0
#: The joints whose displacement :func:`detected_at` watches: a reach moves them the most.
WATCHED = ("wrist", "hand")


@dataclass(frozen=True)
class Detection:
    """One breached run: the onset, the causal tick's time, the detection and the last escape
    (s; None when not even the causal tick has an escape shown), its closest approach (m)."""

    robot: str
    seed: int
    kind: str
    onset: float
    causal: float
    detected: float
    last_escape: float | None
    min_distance: float

    @property
    def escapable_after_detection(self) -> bool:
        return self.last_escape is not None and self.last_escape >= self.detected


def detected_at(case: safety.Case, frames: list, sigmas: float = DETECTION_SIGMAS) -> float:
    """Delivery time (s) of the first frame captured after the onset whose wrist or hand is more
    than ``sigmas`` times the stream's noise from its true position at the onset (inf: none)."""
    standing = case.joints(case.onset)  # shoulder, elbow, wrist, hand
    rows = [ARM_JOINTS.index(name) for name in WATCHED]
    threshold = sigmas * case.noise
    seen = [f.delivery for f in frames if f.capture > case.onset
            and max(np.linalg.norm(f.joints[name] - standing[row]) for name, row in zip(WATCHED, rows)) > threshold]
    return min(seen, default=math.inf)


def last_escape_tick(robot, case: safety.Case, states: list, first: int, end: int, d_safe: float) -> int | None:
    """The latest tick in [``first``, ``end``] whose recorded state (q, last command) has an
    escape (:func:`safety.find_escape`, horizon to the end of the case), by doubling then
    bisection; None when ``first`` itself has none. ``end``: the run's first tick below
    ``d_safe``, or its last."""
    last_tick = int(math.floor(case.duration / safety.DT + 1e-9))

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


def analyse(task: tuple[str, int, str]) -> Detection:
    """Re-run (robot, seed, method) with its states recorded; its :class:`Detection`."""
    name, seed, method = task
    robot = load_robot(name)
    case = safety.draw_case(robot, seed)
    frames = case.stream().frames(0.0, case.duration)
    record = safety.Record()
    run = safety.run_case(robot, safety.make_planner(robot, method), case, method, frames=frames, record=record, judge="none")
    causal = int(math.ceil(safety.seen_at(case, frames) / safety.DT - 1e-9))
    d_safe = PlannerConfig().d_safe
    below = np.flatnonzero(np.asarray(record.distance) < d_safe)
    last = last_escape_tick(robot, case, record.state, causal, int(below[0]) if below.size else len(record.state) - 1, d_safe)
    return Detection(
        robot=name, seed=seed, kind=case.kind, onset=case.onset, causal=causal * safety.DT,
        detected=detected_at(case, frames), last_escape=None if last is None else last * safety.DT,
        min_distance=run.min_distance,
    )


def report(detections: list[Detection], source: str, command: str) -> str:
    """The markdown report: the split, then one row per run."""
    after = [d for d in detections if d.escapable_after_detection]
    env = bench.environment()
    lines = [
        "# Breaches with an escape shown: still escapable once the motion was visible?",
        "",
        f"{env['date']}, {env['machine']}; {env['versions']}.",
        "",
        f"`{command}`: the runs of `{source}` re-run at commit {env['commit']}.",
        "",
        f"{len(detections)} runs; an escape from the run's own state at or after the detection ({DETECTION_SIGMAS:g} sigma, "
        f"wrist or hand): **{len(after)}**; the last escape before it: **{len(detections) - len(after)}**.",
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
    parser.add_argument("--runs", type=Path, required=True, help=f"a {safety.RUNS_FILE} of benchmarks/safety.py")
    parser.add_argument("--method", default="qp_ssm", choices=list(safety.METHODS))
    sweep.add_executor_arguments(parser)
    parser.add_argument("--out", type=Path, default=None, help="directory of detection.md (default: beside --runs)")
    args = parser.parse_args(argv)
    runs, provenance = safety.read_runs(args.runs)
    tasks = [(r.robot, r.seed, r.method) for r in runs if r.method == args.method and r.causal_escape and r.breach]
    detections = sweep.map_runs(analyse, tasks, **sweep.executor_options(args), label="detection")
    source_commits = ", ".join(sorted(c for c, _ in provenance))
    text = report(detections, f"{args.runs} (commit {source_commits})",
                  "python benchmarks/detection.py " + " ".join(argv if argv is not None else sys.argv[1:]))
    out = args.out or args.runs.parent
    out.mkdir(parents=True, exist_ok=True)
    (out / "detection.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
