"""The paper's Figure 9 on the built-in ``oscillation`` scenario: with and without the virtual
target, through the literal and the truncated pseudo-inverse, and what the detection sees.

Every run is the scenario as loaded (``vpf_qp.scenarios.load("oscillation")``: Mico2, dt 0.1 s,
60 s) with only the field, the oscillation handling, the solver and the ``PlannerConfig``
overrides of its row replaced. Measures are ``vpf_qp.metrics.evaluate`` (field re-entries
with a 1 mm hysteresis, approach reversals with 1 mm/s). Three tables:

1. the methods of Table 1, literal pinv (cut-off 1e-6) and truncated (0.01 m/rad), with and
   without the virtual target;
2. the cut-off swept (improved field + virtual target);
3. the monitor's hysteresis swept (improved field + virtual target), literal and truncated;
4. the same sweep on the traditional field + virtual target through the truncated pinv, whose
   boundary chatter (exits of 0-4 mm beyond d_f) is the oscillation the paper's Figure 4 draws.

It also checks whether the virtual target changed anything (a run with it and one without
that are identical step for step) and writes the Figure-9-style plot
``docs/figures/fig09_oscillation_vt_comparison.png`` (distance, repulsion, joint speed).

    python benchmarks/figure9.py [--out docs/figures] [--no-plot] [--results benchmarks/results/figure9.md]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from vpf_qp import plots, scenarios
from vpf_qp.bench import environment
from vpf_qp.metrics import evaluate
from vpf_qp.planner import Planner
from vpf_qp.robots import load_robot
from vpf_qp.sim import Trajectory, simulate

ROOT = Path(__file__).resolve().parents[1]
TSVD = 0.01  # m/rad, Table 1's TSVD_CUTOFF
CUTOFFS = (1e-6, 1e-3, 3e-3, 1e-2, 2e-2, 5e-2)
HYSTERESES = (0.02, 0.005, 0.001)


def run(field: str, oscillation: str, solver: str = "pinv", **overrides) -> tuple[Trajectory, dict]:
    """One run of the scenario; its trajectory and a row of measures."""
    robot = load_robot("mico2")
    sc = scenarios.load("oscillation", robot=robot)
    config = sc.config().replace(**overrides)
    planner = Planner(robot, config, **{**sc.planner_options, "field": field, "oscillation": oscillation, "solver": solver})
    tr = simulate(robot, planner, sc)
    m = evaluate(tr, config, robot)
    row = {
        "stop": tr.stop_reason,
        "arrived": "yes" if m.arrived else "no",
        "time (s)": f"{tr.t[-1]:.1f}",
        "re-entries": m.field_reentries,
        "approach reversals": m.approach_reversals,
        "detour steps": int((tr.mode == "detour").sum()),
        "peak |dq| (rad/s)": f"{np.abs(tr.dq).max():.3g}",
        "min d (m)": f"{np.nanmin(tr.min_distance):.3f}",
    }
    return tr, row


def table(rows: list[dict]) -> str:
    keys = list(rows[0])
    lines = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    lines += ["| " + " | ".join(str(r[k]) for k in keys) + " |" for r in rows]
    return "\n".join(lines)


def same(a: Trajectory, b: Trajectory) -> bool:
    return len(a) == len(b) and np.array_equal(a.q, b.q)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "figures")
    parser.add_argument("--no-plot", action="store_true")
    parser.add_argument("--results", type=Path, default=ROOT / "benchmarks" / "results" / "figure9.md")
    args = parser.parse_args(argv)
    lines: list[str] = []

    def say(text: str) -> None:
        print(text, flush=True)
        lines.append(text)

    env = environment()
    say(f"# Figure 9 on the `oscillation` scenario, measured\n\n* date: {env['date']}; code: {env['commit']}")
    say(f"* command: `python benchmarks/figure9.py {' '.join(argv if argv is not None else sys.argv[1:])}`\n")

    methods = []
    runs: dict[str, Trajectory] = {}
    for label, field, osc, solver, over in (
        ("traditional, pinv", "traditional", "none", "pinv", {}),
        ("improved, pinv", "improved", "none", "pinv", {}),
        ("improved + VT, pinv", "improved", "virtual_target", "pinv", {}),
        ("traditional, tsvd", "traditional", "none", "pinv", {"pinv_cutoff": TSVD}),
        ("traditional + VT, tsvd", "traditional", "virtual_target", "pinv", {"pinv_cutoff": TSVD}),
        ("improved, tsvd", "improved", "none", "pinv", {"pinv_cutoff": TSVD}),
        ("improved + VT, tsvd", "improved", "virtual_target", "pinv", {"pinv_cutoff": TSVD}),
        ("improved + VT, QP", "improved", "virtual_target", "daqp_native", {}),
    ):
        runs[label], row = run(field, osc, solver, **over)
        methods.append({"method": label, **row})
    say("## Methods (pinv: cut-off 1e-6; tsvd: 0.01 m/rad)\n")
    say(table(methods))
    for base in ("improved, pinv", "improved, tsvd"):
        with_vt = base.replace(",", " + VT,")
        say(f"\n* `{with_vt}` identical step for step to `{base}`: {same(runs[base], runs[with_vt])}")

    sweep = []
    for cutoff in CUTOFFS:
        _, row = run("improved", "virtual_target", pinv_cutoff=cutoff)
        sweep.append({"pinv_cutoff (m/rad)": f"{cutoff:g}", **row})
    say("\n## Cut-off swept (improved + VT, pinv)\n")
    say(table(sweep))

    hyst = []
    for cutoff in (1e-6, TSVD):
        for h in HYSTERESES:
            _, row = run("improved", "virtual_target", pinv_cutoff=cutoff, oscillation_hysteresis=h)
            hyst.append({"pinv_cutoff (m/rad)": f"{cutoff:g}", "oscillation_hysteresis (m)": h, **row})
    say("\n## Monitor hysteresis swept (improved + VT, pinv)\n")
    say(table(hyst))

    chatter = []
    for h in HYSTERESES:
        runs[f"traditional + VT (h = {h * 1000:g} mm), tsvd"], row = run(
            "traditional", "virtual_target", pinv_cutoff=TSVD, oscillation_hysteresis=h
        )
        chatter.append({"oscillation_hysteresis (m)": h, **row})
    say("\n## The traditional field's boundary chatter and the virtual target (traditional + VT, tsvd)\n")
    say(table(chatter))

    if not args.no_plot:
        shown = {
            k: runs[k]
            for k in (
                "traditional, tsvd",
                "traditional + VT (h = 1 mm), tsvd",
                "improved + VT, pinv",
                "improved + VT, tsvd",
                "improved + VT, QP",
            )
        }
        png, svg = plots.field_comparison(shown, args.out / "fig09_oscillation_vt_comparison")
        svg.unlink()  # the docs show PNGs only
        say(f"\nfigure: {png.relative_to(ROOT) if png.is_relative_to(ROOT) else png}")
    args.results.parent.mkdir(parents=True, exist_ok=True)
    args.results.write_text("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
