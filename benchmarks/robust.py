"""Could a controller that does not know where the hand goes have kept d_safe from the detection?

The suite's detection rule (``benchmarks/safety.py``, ``detected_escape``) holds a breach
against the controller when an escape exists from the run's state at :func:`safety.detected_at`,
the first frame a generous detector flags. That escape is searched against the person's *true*
motion: it knows where the hand goes. This tool asks the same question without that knowledge.
For each run it re-runs the run with its states recorded and, at the detection tick:

* **alternatives**: it draws continuations of the person's motion from the suite's own generator
  (:func:`safety.draw_hand`, the kinds in their proportions), from the same standing pose, with
  onsets in :data:`ONSET_SPREAD` about the true one, and keeps those whose hand stays within
  :data:`CONSISTENT` noise deviations (the stream's ``noise``, per coordinate, taken as a
  distance) of the true hand at every tick from the earliest onset to the detection. The
  wrist, elbow and shoulder follow the hand's displacement, so they agree too. Nothing the
  sensor showed until then tells these from the truth; the test against the true positions
  rather than the noisy frames keeps fewer of them than a controller could rule out, so it errs
  towards holding the breach against the controller. At most :data:`ALTERNATIVES` are kept
  (``--alternatives``), drawn at random from those that agree.
* **robust escape**: :func:`safety.find_escape` (the same family, search and check) against the
  true motion and the alternatives at once, :class:`Hypotheses`: one command sequence, fixed at
  the detection, that keeps d_safe from every one of them at every tick.

A run none of whose draws agree (a narrow kind: a lunge, at the shoulder links) is reported
apart. A run with a robust escape was survivable by a controller that commits at the detection
to a retreat without knowing the destination: a failure a better causal controller could
remove. A run with none is not proven lost: a controller that learns on the way, as the
motions part, can do better than one fixed sequence, and the search may miss one. The same
question asked of runs that kept ``d_safe`` (``--kept-within``) says how strict it is, and
``--sigmas`` asks it of a detector with another threshold (a later detection: more of the motion
seen, less time left).

    python benchmarks/robust.py --merge benchmarks/results/knob_screen/default [--only ROBOT:SEED,...]
                                [--kept-within 0.1] [--alternatives 12] [--sigmas 4] [--method qp_ssm]
                                [--executor dask --workers 2]

prints one row per run, then the split per robot and per kind, and writes them as
``robust.md`` to ``--out`` when given. The runs are re-run at the checked-out commit with their
runs file's settings; a re-run whose closest approach differs from the file's is named.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import safety  # noqa: E402

from vpf_qp import bench, sweep  # noqa: E402
from vpf_qp.config import PlannerConfig  # noqa: E402
from vpf_qp.geometry import ObstacleSet  # noqa: E402
from vpf_qp.scenarios import PathFrame  # noqa: E402

#: Continuations drawn per batch; most disagree with what the sensor showed and are dropped.
#: Batches are drawn until :data:`ALTERNATIVES` agree or :data:`BATCHES` have been drawn: a lunge
#: aims at the shoulder links only, so few of its draws agree.
CANDIDATES = 4000
BATCHES = 5
#: The most alternatives the robust escape must keep d_safe from, besides the true motion.
ALTERNATIVES = 12
#: How far (noise deviations) an alternative's hand may be from the true one up to the
#: detection: 1.5 sigma as a distance is less than the mean length of one frame's 3-D noise
#: (1.6 sigma).
CONSISTENT = 1.5
#: Onsets (s) of the alternatives about the true onset: a hand that set off earlier on a slower
#: reach, or later on a faster one, can have moved as far by the detection.
ONSET_SPREAD = (-0.2, 0.1)


@dataclass(frozen=True)
class Hypotheses:
    """Several motions of the person as one, for :func:`safety.find_escape`: its ``seed``, its
    ``human_end`` (s, the latest) and ``person(t)``, all their capsules at ``t``. A command
    sequence that keeps d_safe from this person keeps it from each motion."""

    cases: tuple[safety.Case, ...]
    _union: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    @property
    def seed(self) -> int:
        return self.cases[0].seed

    @property
    def human_end(self) -> float:
        return max(case.human_end for case in self.cases)

    def person(self, t: float) -> ObstacleSet:
        union = self._union.get(t)
        if union is None:
            sets = [case.person(t) for case in self.cases]
            zeros = np.zeros((3 * len(sets), 3))
            union = self._union[t] = ObstacleSet(
                np.concatenate([s.a for s in sets]), np.concatenate([s.b for s in sets]),
                np.concatenate([s.radius for s in sets]), zeros, zeros, np.arange(len(sets)).repeat(3))
        return union


def alternatives(robot, case: safety.Case, detected: float, rng: np.random.Generator, most: int = ALTERNATIVES
                 ) -> tuple[list[safety.Case], int]:
    """Up to ``most`` continuations of ``case``'s person that agree with its true
    hand until ``detected`` (s), as cases, and how many of those drawn agreed."""
    hand = case.trajectories["hand"]
    start = hand.points[0]
    path = PathFrame.between(robot.ee_position(case.q_start), robot.ee_position(case.q_goal))
    along, lateral = ((start - path.origin) @ path.axes.T)[:2]
    side = math.copysign(1.0, lateral)
    robot.update(case.q_start)
    A, B, _ = robot.capsule_segments()
    times = np.arange(max(case.onset + ONSET_SPREAD[0], safety.DT), detected + 1e-9, safety.DT)
    truth = np.stack([hand(t) for t in times])
    tolerance = CONSISTENT * case.noise
    agreeing = []
    for batch in range(BATCHES):
        if batch and len(agreeing) >= most:
            break
        for _ in range(CANDIDATES):
            kind = str(rng.choice(safety.KINDS, p=safety.KIND_WEIGHTS))
            t0 = max(case.onset + rng.uniform(*ONSET_SPREAD), safety.DT)  # after the path's start at 0
            away = safety.draw_away(rng, path, along, side)
            other = safety.draw_hand(rng, kind, robot, path, A, B, along, side, start, away, t0)[0]
            if max(np.linalg.norm(other(t) - p) for t, p in zip(times, truth)) <= tolerance:
                agreeing.append((kind, other))
    chosen = rng.choice(len(agreeing), min(most, len(agreeing)), replace=False) if agreeing else []
    cases = []
    for i in chosen:
        kind, other = agreeing[i]
        trajectories = {name: safety.Follower(other, case.trajectories[name].start, safety.FOLLOW[name])
                        for name in ("shoulder", "elbow", "wrist")}
        cases.append(dataclasses.replace(case, kind=kind, trajectories={"hand": other, **trajectories},
                                         human_end=other.end, onset=float(other.times[1]), peak_speed=other.peak_speed()))
    return cases, len(agreeing)


@dataclass(frozen=True)
class Verdict:
    """One re-run at its detection tick: ``escape`` against the true motion (the suite's
    ``detected_escape`` search), ``robust`` against it and ``alternatives`` more at once, of
    ``agreeing`` continuations that agreed (``robust`` None: none did, so the question is the
    plain one); the closest approach (m) in the re-run and the file."""

    robot: str
    seed: int
    kind: str
    detected: float
    agreeing: int
    alternatives: int
    escape: bool
    robust: bool | None
    min_distance: float
    recorded_distance: float


def analyse(task: tuple) -> Verdict:
    """Re-run (robot, seed, method, closest approach in the runs file (m), settings, the most
    alternatives, the detector's threshold in noise sigmas) with its states recorded; its
    :class:`Verdict` (no escape of either kind when the detection comes after the run's end)."""
    name, seed, method, recorded, settings, most, sigmas = task
    robot = safety.worker_robot(name)
    case = safety.draw_case(robot, seed)
    frames = case.stream().frames(0.0, case.duration)
    record = safety.Record()
    planner = safety.worker_planner(name, method, settings)
    run = safety.run_case(robot, planner, case, method, frames=frames, record=record, judge="none")
    detected = safety.detected_at(case, frames, sigmas)
    tick = safety.reaction_tick(detected)  # as run_case takes the detection rule's state
    tick = tick if tick is not None and tick < len(record.state) else None
    escape = robust = False
    others, agreeing = [], 0
    if tick is not None:
        q, dq = record.state[tick]
        last_tick = case.last_tick()
        d_safe = planner.config.d_safe  # the run's own, as run_case's searches
        escape = safety.find_escape(robot, case, q, dq, tick, last_tick, d_safe) is not None
        others, agreeing = alternatives(robot, case, detected, np.random.default_rng([seed, tick, 4241]), most)
        if others:
            robust = escape and safety.find_escape(robot, Hypotheses((case, *others)), q, dq, tick, last_tick, d_safe) is not None
        else:
            robust = None
    return Verdict(robot=name, seed=seed, kind=case.kind, detected=detected, agreeing=agreeing, alternatives=len(others),
                   escape=escape, robust=robust, min_distance=run.min_distance, recorded_distance=recorded)


def _split(verdicts: list[Verdict], key) -> list[str]:
    """Table rows per value of ``key`` (and all): runs, escapes, robust escapes, runs without
    an alternative."""
    rows = []
    for group in [*dict.fromkeys(key(v) for v in verdicts), "all"]:
        chosen = [v for v in verdicts if group in (key(v), "all")]
        rows.append(f"| {group} | {len(chosen)} | {sum(v.escape for v in chosen)} | {sum(v.robust is True for v in chosen)} | "
                    f"{sum(v.robust is None for v in chosen)} |")
    return rows


def report(verdicts: list[Verdict], command: str) -> str:
    """The markdown report: the split per robot and per kind, then one row per run."""
    changed = [v for v in verdicts if v.min_distance != v.recorded_distance]
    env = bench.environment()
    lines = [
        f"{env['date']}, {env['machine']}, commit {env['commit']}; {env['versions']}.", "", f"    {command}", "",
        f"{len(verdicts)} runs; re-runs whose closest approach differs from the runs file: "
        + (", ".join(f"{v.robot} {v.seed}" for v in changed) if changed else "none"), "",
    ]
    for title, key in (("robot", lambda v: v.robot), ("kind", lambda v: v.kind)):
        lines += [f"| {title} | runs | escape from the detection | robust escape | no alternative agreed |", "|---|---|---|---|---|",
                  *_split(verdicts, key), ""]
    lines += ["| robot | seed | kind | detected (s) | agreeing | alternatives | escape | robust | min dist (m) |",
              "|---|---|---|---|---|---|---|---|---|"]
    for v in verdicts:
        lines.append(f"| {v.robot} | {v.seed} | {v.kind} | {v.detected:.2f} | {v.agreeing} | {v.alternatives} | "
                     f"{'yes' if v.escape else 'no'} | {'-' if v.robust is None else 'yes' if v.robust else 'no'} | "
                     f"{v.min_distance:.3f} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--merge", type=Path, nargs="+", required=True,
                        help="results directories of benchmarks/safety.py (merged as its --merge does)")
    parser.add_argument("--method", default="qp_ssm", choices=list(safety.METHODS))
    parser.add_argument("--only", type=safety.parse_only, default=None, metavar="ROBOT:SEED,...",
                        help="only these runs of the merged files")
    parser.add_argument("--kept-within", type=float, default=None, metavar="METRES",
                        help="instead of the breaches the detection rule holds, the runs that kept d_safe and came "
                             "within this distance of the person: how strict the question is")
    parser.add_argument("--alternatives", type=int, default=ALTERNATIVES, metavar="N",
                        help=f"the most alternatives the robust escape keeps d_safe from (default {ALTERNATIVES})")
    parser.add_argument("--sigmas", type=float, default=safety.DETECTION_SIGMAS, metavar="S",
                        help=f"the detector's threshold (noise sigmas, default {safety.DETECTION_SIGMAS:g}, the suite's): a "
                             "larger one sees the motion later and raises fewer false alarms")
    parser.add_argument("--out", type=Path, default=None, help="directory to write robust.md to")
    sweep.add_executor_arguments(parser)
    args = parser.parse_args(argv)
    if args.alternatives < 0:
        parser.error("--alternatives: expected a count >= 0")
    if not args.sigmas > 0.0:
        parser.error("--sigmas: expected a threshold > 0")
    merged = safety.merge(args.merge)
    d_safe = PlannerConfig(**dict(merged.settings)).d_safe  # the runs' own
    if args.kept_within is None:
        chosen = [r for r in merged.runs if r.breach and r.detected_escape]
    else:
        chosen = [r for r in merged.runs if r.min_distance >= d_safe and r.min_distance < args.kept_within]
    only = None if args.only is None else set(args.only)
    tasks = [(r.robot, r.seed, r.method, r.min_distance, merged.settings, args.alternatives, args.sigmas) for r in chosen
             if r.method == args.method and (only is None or (r.robot, r.seed) in only)]
    tasks.sort(key=lambda task: (safety.ROBOTS.index(task[0]), task[1]))
    verdicts = sweep.map_runs(analyse, tasks, **sweep.executor_options(args), label="robust escape")
    text = report(verdicts, "python benchmarks/robust.py " + " ".join(argv if argv is not None else sys.argv[1:]))
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "robust.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
