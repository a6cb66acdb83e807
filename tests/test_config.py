"""PlannerConfig: the paper's defaults, and inconsistent parameters refused with the field named."""

import math

import pytest

from vpf_qp import ConfigError, PlannerConfig


def test_defaults_are_the_papers():
    c = PlannerConfig()
    assert (c.d_max, c.d_1, c.alpha, c.d_f, c.d_s, c.r_s, c.lookahead_steps) == (0.35, 0.15, 0.15, 0.15, 0.10, 0.05, 3)
    assert c.v_top == pytest.approx(0.0525)


@pytest.mark.parametrize(
    "changes, field",
    [
        ({"d_s": 0.2}, "d_s"),
        ({"d_1": 0.4}, "d_1"),
        ({"alpha": 0.0}, "alpha"),
        ({"beta": -1.0}, "beta"),
        ({"d_max": math.nan}, "d_max"),
        ({"d_safe": 0.3}, "d_safe"),
        ({"lookahead_steps": 0}, "lookahead_steps"),
        ({"ddq_max": (1.0, -2.0)}, "ddq_max"),
        ({"attraction_split": "l2"}, "attraction_split"),
        ({"detour_profile": "spline"}, "detour_profile"),
        ({"w_position": 0.0, "w_orientation": 0.0}, "w_position"),
        ({"yield_uncertainty": -0.1}, "yield_uncertainty"),
        ({"yield_uncertainty": math.inf}, "yield_uncertainty"),
    ],
)
def test_inconsistent_parameters_are_refused_with_the_field_named(changes, field):
    with pytest.raises(ConfigError, match=field):
        PlannerConfig(**changes)


def test_replace_validates_and_refuses_unknown_names():
    assert PlannerConfig().replace(d_f=0.2).d_f == 0.2
    with pytest.raises(ConfigError, match="d_s"):
        PlannerConfig().replace(d_s=0.5)
    with pytest.raises(ConfigError, match="unknown"):
        PlannerConfig().replace(dmax=0.3)


def test_acceleration_limits_per_joint():
    assert list(PlannerConfig(ddq_max=3.0).ddq_limits(2)) == [3.0, 3.0]
    assert list(PlannerConfig(ddq_max=[1.0, 2.0]).ddq_limits(2)) == [1.0, 2.0]
    with pytest.raises(ConfigError, match="ddq_max"):
        PlannerConfig(ddq_max=[1.0, 2.0]).ddq_limits(6)


@pytest.mark.parametrize("changes", [{"d_max": True}, {"ddq_max": []}, {"ddq_max": "2"}, {"ddq_max": ["a"]}])
def test_booleans_strings_and_empty_lists_are_not_numbers(changes):
    with pytest.raises(ConfigError, match=next(iter(changes))):
        PlannerConfig(**changes)
