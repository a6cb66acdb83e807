"""benchmarks/strata.py: a setting's effect over a whole run, estimated from paired re-runs of
stratified samples."""

import dataclasses
import math
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import safety  # noqa: E402
import strata  # noqa: E402

D_SAFE = 0.05
TEMPLATE = safety.Run(
    robot="mico2", seed=0, kind="fast", method="qp_ssm", survivable=True, min_distance=0.3, collision=False,
    breach=False, ssm_violations=0, protective_stops=0, arrived=True, time_to_goal=3.0, finite=True,
    accel_excess=0.0, steps=100, seconds=1.0, peak_speed=1.0, dropout=0.0, causal_escape=True, detected_escape=True,
)
BREACH = {"breach": True, "arrived": False, "min_distance": 0.02}


def _run(seed: int, **changes) -> safety.Run:
    return dataclasses.replace(TEMPLATE, seed=seed, **changes)


def test_a_run_falls_in_the_stratum_of_its_closest_approach():
    assert strata.stratum(_run(0, **BREACH), D_SAFE) == "breaches"
    assert strata.stratum(_run(0, min_distance=0.04), D_SAFE) == "near misses"
    assert strata.stratum(_run(0, min_distance=0.05), D_SAFE) == "d_safe to 10 cm"
    assert strata.stratum(_run(0, min_distance=0.0999), D_SAFE) == "d_safe to 10 cm"
    assert strata.stratum(_run(0, min_distance=0.10), D_SAFE) == "10 cm or more"


def _population():
    """4 breaches (sampled whole), 10 far runs (2 sampled), 1 run no escape was shown for."""
    return ([_run(s, **BREACH) for s in range(4)] + [_run(10 + s) for s in range(10)]
            + [_run(99, **BREACH, detected_escape=False)])


def test_the_estimate_weighs_each_strata_sample_by_its_population():
    population = _population()
    # Breaches: 2 saved, none new (a census: no error). Far: 1 new breach in the 2 sampled of 10.
    pairs = [(_run(s, **BREACH), _run(s) if s < 2 else _run(s, **BREACH)) for s in range(4)]
    pairs += [(_run(10), _run(10, **BREACH)), (_run(11), _run(11))]
    parts = {p.name: p for p in strata.strata(population, pairs, "qp_ssm", "detection", D_SAFE)}
    assert [parts[n].population for n in strata.STRATA] == [4, 0, 0, 10]  # run 99 is not held by the rule
    census = parts["breaches"].changes["breaches"]
    assert (census.baseline, census.candidate, census.gone, census.new) == (4, 2, 2, 0)
    assert (census.estimate, census.error) == (-2.0, 0.0)
    far = parts["10 cm or more"].changes["breaches"]
    assert far.estimate == pytest.approx(5.0)  # 10 runs x a mean change of 1/2
    # 10 sqrt((1 - 2/10) s^2 / 2), s^2 = 1/2 for the changes (1, 0).
    assert far.error == pytest.approx(10 * math.sqrt(0.8 * 0.5 / 2))
    whole = strata.total(list(parts.values()), "breaches")
    assert (whole.estimate, whole.error) == (pytest.approx(3.0), pytest.approx(far.error))
    assert parts["10 cm or more"].changes["arrivals"].estimate == pytest.approx(-5.0)  # the breach ended it
    # No collision changed in the far sample: the rule of three still allows 3 x 10 / 2 either way.
    unseen = parts["10 cm or more"].changes["collisions"]
    assert (unseen.estimate, strata.Z95 * unseen.error) == (0.0, pytest.approx(15.0))
    assert parts["breaches"].changes["collisions"].error == 0.0  # sampled whole: nothing unseen
    text = strata.report(list(parts.values()), "qp_ssm", "detection", "cmd")
    assert "| 10 cm or more | 10 | 2 | 5.0 | breaches | 0 | 0 -> 1 | 0 / 1 | +5 (-4 to +14) |" in text
    assert "| all | 14 | 6 | | breaches | 4 | 4 -> 3 | 2 / 1 | +3 (-6 to +12) |" in text
    assert "Not sampled (no change counted)" not in text  # the empty strata have no population


def test_a_sample_must_be_of_the_population_once_and_exclusion_takes_it_out_of_both():
    population = _population()
    with pytest.raises(SystemExit, match="more than one sample"):
        strata.strata(population, [(_run(10), _run(10))] * 2, "qp_ssm", "detection", D_SAFE)
    with pytest.raises(SystemExit, match="not among the population"):
        strata.strata(population, [(_run(99), _run(99))], "qp_ssm", "detection", D_SAFE)
    parts = strata.strata(population, [(_run(10), _run(10, **BREACH))], "qp_ssm", "detection", D_SAFE,
                          exclude={("mico2", 10), ("mico2", 11)})
    far = next(p for p in parts if p.name == "10 cm or more")
    assert far.population == 8 and not far.pairs


def test_the_command_line_pairs_each_sample_and_reports_the_whole_run(tmp_path, capsys):
    def chunk(name, runs):
        path = tmp_path / name
        path.mkdir()
        safety.write_runs(path / safety.RUNS_FILE, runs, "abc1234")
        return str(path)

    population = chunk("full", _population())
    base = chunk("base", [_run(10), _run(12)])
    candidate = chunk("candidate", [_run(10, **BREACH), _run(12)])
    strata.main(["--population", population, "--pair", base, candidate, "--exclude", "mico2:11"])
    out = capsys.readouterr().out
    assert "--population <1 directories> --pair" in out and "--exclude <1 scenarios>" in out
    assert "| 10 cm or more | 9 | 2 | 4.5 | breaches | 0 | 0 -> 1 | 0 / 1 |" in out
    assert "Not sampled (no change counted): breaches." in out
    assert "Fewer than 5 changed runs in a measure of 10 cm or more" in out
    # --sample pairs with the population's own runs: today's code against the full run's.
    strata.main(["--population", population, "--sample", candidate])
    out = capsys.readouterr().out
    assert "--sample " + candidate in out
    assert "| 10 cm or more | 10 | 2 | 5.0 | breaches | 0 | 0 -> 1 | 0 / 1 |" in out
    with pytest.raises(SystemExit):
        strata.main(["--population", population])  # nothing to estimate
