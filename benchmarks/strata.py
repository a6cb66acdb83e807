"""What would a setting change over the whole run? Paired re-runs of stratified samples, weighed up.

    python benchmarks/strata.py --population benchmarks/results/full_run_2/seed_* benchmarks/results/full_run_2/bridge_*
                                (--pair BASE_DIR CANDIDATE_DIR | --sample DIR) [...] [--exclude ROBOT:SEED,...]
                                [--method qp_ssm] [--rule detection]

A setting screened on a run's breaches shows only what it saves, and one screened on its near
misses only what it breaks: runs picked for having just crossed the line, or just not, cross it
again when anything moves. The whole run is the sum of its strata, so this tool estimates a
setting's effect over all of it from samples of each stratum.

* **The population** is a full run (``benchmarks/safety.py --merge`` of its chunks), and within it
  the runs of ``--method`` that ``--rule`` holds against the method (an escape shown,
  :data:`arm_closing.RULES`). Each falls in one stratum by its own closest approach:
  ``breaches``, ``near misses`` (below ``d_safe`` without a breach), ``d_safe to 10 cm`` and
  ``10 cm or more``.
* **A sample** is a ``--pair`` of results directories (``benchmarks/safety.py --out``): the
  baseline re-run and the candidate re-run of the same scenarios, at one commit. A scenario's
  stratum is its population run's, not either re-run's. Each scenario may be in one pair only,
  and every sampled scenario must be in the population's set.
* **The estimate**: per stratum h of N_h runs with n_h sampled, the mean paired change (the
  candidate's count less the baseline's: -1, 0 or 1 per run) times N_h, summed over the strata,
  with the variance of a stratified sample drawn without replacement,
  sum N_h^2 (1 - n_h/N_h) s_h^2 / n_h, s_h^2 the sample variance of the changes. A stratum
  sampled whole adds none; one whose sample shows no change at all gets the rule of three's
  3 N_h / n_h as the half-width of its interval (what the sample cannot rule out). The interval
  is the normal one (1.96 standard errors), which is rough where a stratum's sample holds a few
  changes: the note under the table names those strata.
* ``--sample`` pairs a results directory's runs with the population's own runs instead: what
  the code that re-ran them (its defaults, or a setting) changes against the full run's, an
  estimate of the whole run at that code without running all of it again.
* ``--exclude`` takes scenarios out of the population and the samples both: those of a sample
  that was not drawn at random from its stratum (a control set chosen for something else).

The samples must be random within their strata for the estimate to hold: every k-th run of a
stratum in robot and seed order (session 34's ``band`` and ``far`` lists) is.
"""

from __future__ import annotations

import argparse
import collections
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import arm_closing  # noqa: E402
import paired  # noqa: E402
import safety  # noqa: E402

from vpf_qp import PlannerConfig  # noqa: E402

#: The closest approach (m) that divides the runs that kept ``d_safe`` into the two far strata.
FAR = 0.10
#: The strata, in table order.
STRATA = ("breaches", "near misses", "d_safe to 10 cm", "10 cm or more")
#: The measures estimated: the name in the table and the :class:`safety.Run` field.
MEASURES = (("breaches", "breach"), ("collisions", "collision"), ("arrivals", "arrived"))
#: Standard errors of the two-sided 95 % normal interval.
Z95 = 1.96


def stratum(run: safety.Run, d_safe: float) -> str:
    """The stratum of a population ``run``, by its closest approach (m)."""
    if run.breach:
        return "breaches"
    if run.min_distance < d_safe:
        return "near misses"
    return "d_safe to 10 cm" if run.min_distance < FAR else "10 cm or more"


@dataclass(frozen=True)
class Change:
    """One measure's change over one stratum's sample (or, from :func:`total`, over all the
    samples): the baseline's and the candidate's counts in the sample, the runs the candidate
    lost the event in (``gone``) and gained it in (``new``), and the estimated change over the
    stratum's population (the whole run's) with its standard error."""

    baseline: int
    candidate: int
    gone: int
    new: int
    estimate: float
    error: float


def change(pairs: list[tuple[safety.Run, safety.Run]], field: str, population: int) -> Change:
    """:class:`Change` of ``field`` over a stratum of ``population`` runs, sampled by ``pairs``."""
    before = np.array([getattr(b, field) for b, _ in pairs], dtype=float)
    after = np.array([getattr(c, field) for _, c in pairs], dtype=float)
    n, delta = len(pairs), after - before
    estimate = population * float(delta.mean()) if n else 0.0
    spread = float(delta.var(ddof=1)) if n > 1 else 0.0
    error = population * math.sqrt(max(1.0 - n / population, 0.0) * spread / n) if n else 0.0
    if 0 < n < population and not delta.any():
        # No change seen is not no change: by the rule of three, up to 3/n of the stratum's runs
        # could change either way (95 %), which the sample variance of zeros does not say.
        error = 3.0 * population / n / Z95
    return Change(int(before.sum()), int(after.sum()), int(np.sum(delta < 0)), int(np.sum(delta > 0)), estimate, error)


@dataclass(frozen=True)
class Stratum:
    """A stratum: its name, its population's size and event counts (the full run's own), its
    sampled pairs and each measure's :class:`Change`."""

    name: str
    population: int
    events: dict[str, int]
    pairs: list[tuple[safety.Run, safety.Run]]
    changes: dict[str, Change]


def strata(population: list[safety.Run], pairs: list[tuple[safety.Run, safety.Run]], method: str, rule: str,
           d_safe: float, exclude: set[tuple[str, int]] = frozenset()) -> list[Stratum]:
    """The :data:`STRATA` of ``population``'s runs of ``method`` held by ``rule``, less
    ``exclude``, with the ``pairs`` (baseline, candidate) of their scenarios. Raises SystemExit
    for a pair whose scenario is sampled twice or is not in the population's set."""
    held = {(r.robot, r.seed): r for r in population if r.method == method and arm_closing.RULES[rule](r)
            and (r.robot, r.seed) not in exclude}
    chosen = [(b, c) for b, c in pairs if b.method == method and (b.robot, b.seed) not in exclude]
    keys = collections.Counter((b.robot, b.seed) for b, _ in chosen)
    twice = sorted(k for k, n in keys.items() if n > 1)
    if twice:
        raise SystemExit(f"samples: {len(twice)} scenarios are in more than one sample, e.g. {twice[:3]}")
    outside = [k for k in keys if k not in held]
    if outside:
        raise SystemExit(f"samples: {len(outside)} sampled scenarios are not among the population's {method} runs that "
                         f"the {rule} rule holds, e.g. {outside[:3]}")
    of = {key: stratum(run, d_safe) for key, run in held.items()}  # once per run, not once per stratum
    result = []
    for name in STRATA:
        members = [r for key, r in held.items() if of[key] == name]
        sample = [(b, c) for b, c in chosen if of[(b.robot, b.seed)] == name]
        result.append(Stratum(name, len(members), {label: sum(getattr(r, f) for r in members) for label, f in MEASURES},
                              sample, {label: change(sample, f, len(members)) for label, f in MEASURES}))
    return result


def total(parts: list[Stratum], label: str) -> Change:
    """``label``'s change over the whole population: the strata's estimates summed, their
    variances added (the strata are sampled independently)."""
    changes = [s.changes[label] for s in parts]
    return Change(sum(c.baseline for c in changes), sum(c.candidate for c in changes), sum(c.gone for c in changes),
                  sum(c.new for c in changes), sum(c.estimate for c in changes),
                  math.sqrt(sum(c.error**2 for c in changes)))


def _interval(c: Change) -> str:
    return f"{c.estimate:+.0f} ({c.estimate - Z95 * c.error:+.0f} to {c.estimate + Z95 * c.error:+.0f})"


def report(parts: list[Stratum], method: str, rule: str, command: str) -> str:
    """The markdown report: per stratum and measure the sample's counts and the estimated
    change over the stratum; then the whole run's."""
    lines = [f"    {command}", "",
             f"{safety.METHOD_LABELS[method]}, the runs the {rule} rule holds; counts: baseline -> candidate in the "
             "sample; lost / gained: runs that lost or gained the event; change: over the stratum's whole "
             "population, with its 95 % interval", "",
             "| stratum | runs | sampled | weight | measure | in the full run | sample | lost / gained | change |",
             "|---|---|---|---|---|---|---|---|---|"]
    for part in parts:
        weight = f"{part.population / len(part.pairs):.1f}" if part.pairs else "-"
        for label, _ in MEASURES:
            c = part.changes[label]
            lines.append(f"| {part.name} | {part.population} | {len(part.pairs)} | {weight} | {label} | "
                         f"{part.events[label]} | {c.baseline} -> {c.candidate} | {c.gone} / {c.new} | {_interval(c)} |")
    population = sum(p.population for p in parts)
    sampled = sum(len(p.pairs) for p in parts)
    for label, _ in MEASURES:
        c, events = total(parts, label), sum(p.events[label] for p in parts)
        lines.append(f"| all | {population} | {sampled} | | {label} | {events} | {c.baseline} -> {c.candidate} | "
                     f"{c.gone} / {c.new} | {_interval(c)} |")
    unsampled = [p.name for p in parts if not p.pairs and p.population]
    thin = [p.name for p in parts if p.pairs and len(p.pairs) < p.population
            and any(0 < p.changes[label].gone + p.changes[label].new < 5 for label, _ in MEASURES)]
    lines.append("")
    if unsampled:
        lines.append(f"Not sampled (no change counted): {', '.join(unsampled)}.")
    if thin:
        lines.append(f"Fewer than 5 changed runs in a measure of {', '.join(thin)}: its interval is rough.")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--population", type=Path, nargs="+", required=True,
                        help="results directories of the full run (merged as benchmarks/safety.py --merge does)")
    parser.add_argument("--pair", type=Path, nargs=2, action="append", default=[], metavar=("BASELINE", "CANDIDATE"),
                        help="results directories of one sample's baseline and candidate re-runs (repeatable)")
    parser.add_argument("--sample", type=Path, action="append", default=[], metavar="CANDIDATE",
                        help="a results directory whose runs are paired with the population's own runs of their "
                             "scenarios (repeatable): what the code of today changes against the full run's")
    parser.add_argument("--exclude", type=safety.parse_only, default=[], metavar="ROBOT:SEED,...",
                        help="scenarios out of the population and the samples (a sample not drawn at random)")
    parser.add_argument("--method", default="qp_ssm", choices=list(safety.METHODS))
    parser.add_argument("--rule", default="detection", choices=list(arm_closing.RULES))
    args = parser.parse_args(argv)
    if not args.pair and not args.sample:
        parser.error("give at least one --pair or --sample")
    population = safety.merge(args.population).runs
    pairs = []  # each candidate run with its baseline's run of the scenario (paired.pair: SystemExit if none)
    for base, candidate in args.pair:
        pairs += paired.pair(safety.merge([base]).runs, safety.merge([candidate]).runs)
    for candidate in args.sample:
        pairs += paired.pair(population, safety.merge([candidate]).runs)
    parts = strata(population, pairs, args.method, args.rule, PlannerConfig().d_safe, set(args.exclude))
    print(report(parts, args.method, args.rule, _command(args)))


def _command(args: argparse.Namespace) -> str:
    """The command line, with the population's directories and the excluded scenarios counted
    rather than listed (a full run has some eighty chunks)."""
    words = ["python benchmarks/strata.py --population", f"<{len(args.population)} directories>"]
    words += [f"--pair {base} {candidate}" for base, candidate in args.pair]
    words += [f"--sample {candidate}" for candidate in args.sample]
    if args.exclude:
        words.append(f"--exclude <{len(args.exclude)} scenarios>")
    return " ".join([*words, f"--method {args.method} --rule {args.rule}"])


if __name__ == "__main__":
    main()
