"""Degradation laws: the catalogue table's parser, its error messages, the paths."""

from __future__ import annotations

import math

import numpy as np
import pytest

from prognosis.degradation import (
    DegradationLaw,
    DegradationSpecError,
    FixedRate,
    LognormalRate,
    NormalRate,
    UniformRate,
    degradation_paths,
    parse_degradation,
    parse_rate,
    resolve_direction,
)
from prognosis.exceptions import CatalogueError

WHERE = "data/faults/x.toml: faults.wheel_wear.degradation"
BASE = {"law": "linear", "rate": [1e-6, 3e-6], "per": "km", "threshold": 0.41,
        "source": "assumption"}


def test_parse_the_design_example():
    law = parse_degradation(BASE, WHERE)
    assert law == DegradationLaw("linear", UniformRate(1e-6, 3e-6), "km", 0.41, "assumption")
    assert law.is_linear_gaussian() is False
    assert law.direction is None and law.diffusion == 0.0


@pytest.mark.parametrize("raw, expected", [
    (2.5, FixedRate(2.5)),
    ([1, 2], UniformRate(1.0, 2.0)),
    ({"dist": "uniform", "lo": 1, "hi": 2}, UniformRate(1.0, 2.0)),
    ({"dist": "uniform", "lo": -3, "hi": -1}, UniformRate(-3.0, -1.0)),
    ({"dist": "normal", "mean": 1e-3, "sd": 2e-4}, NormalRate(1e-3, 2e-4)),
    ({"dist": "lognormal", "median": -1e-3, "sigma": 0.3}, LognormalRate(-1e-3, 0.3)),
])
def test_rate_forms(raw, expected):
    assert parse_rate(raw, "r") == expected


def test_random_walk_needs_diffusion_and_others_refuse_it():
    law = parse_degradation({**BASE, "law": "random-walk", "diffusion": 0.01}, WHERE)
    assert law.diffusion == 0.01
    with pytest.raises(DegradationSpecError, match=r"degradation\.diffusion: missing"):
        parse_degradation({**BASE, "law": "random-walk"}, WHERE)
    with pytest.raises(DegradationSpecError, match=r"diffusion: only the random-walk"):
        parse_degradation({**BASE, "diffusion": 0.01}, WHERE)


@pytest.mark.parametrize("change, message", [
    ({"law": "cubic"},
     r"\.degradation\.law: expected one of linear, exponential, random-walk, found 'cubic'"),
    ({"per": "week"}, r"\.degradation\.per: expected one of hour, day, km, found 'week'"),
    ({"threshold": "high"}, r"\.degradation\.threshold: expected a finite number, found 'high'"),
    ({"threshold": math.inf}, r"\.degradation\.threshold: expected a finite number"),
    ({"threshold": True}, r"\.degradation\.threshold: expected a finite number, found True"),
    ({"source": ""}, r"\.degradation\.source: expected a citation"),
    ({"direction": "up"}, r"\.degradation\.direction: expected rising or falling, found 'up'"),
    ({"colour": "red"}, r"degradation: unknown key 'colour'"),
    ({"rate": [3, 1]}, r"\.degradation\.rate: expected lo <= hi, found \[3, 1\]"),
    ({"rate": [1, 2, 3]}, r"\.degradation\.rate: expected \[lo, hi\], found 3 values"),
    ({"rate": [1, "a"]}, r"\.degradation\.rate\[1\]: expected a finite number, found 'a'"),
    ({"rate": "fast"}, r"\.degradation\.rate: expected a number, \[lo, hi\] or a table"),
    ({"rate": {"dist": "uniform", "lo": 2, "hi": 1}},
     r"\.degradation\.rate: expected lo <= hi, found lo=2 > hi=1"),
    ({"rate": {"dist": "gamma"}},
     r"\.degradation\.rate\.dist: expected one of uniform, normal, lognormal, found 'gamma'"),
    ({"rate": {"dist": "normal", "mean": 1}}, r"\.degradation\.rate\.sd: missing"),
    ({"rate": {"dist": "normal", "mean": 1, "sd": -1}},
     r"\.degradation\.rate\.sd: expected a number >= 0, found -1"),
    ({"rate": {"dist": "normal", "mean": 1, "sd": 1, "lo": 0}},
     r"\.degradation\.rate: unknown key 'lo' for dist 'normal'"),
    ({"rate": {"dist": "lognormal", "median": 0, "sigma": 1}},
     r"\.degradation\.rate\.median: expected a non-zero number"),
    ({"rate": {"dist": "lognormal", "median": 1, "sigma": 0}},
     r"\.degradation\.rate\.sigma: expected a number > 0"),
])
def test_errors_name_the_key(change, message):
    table = {**BASE, **change}
    with pytest.raises(DegradationSpecError, match=message) as info:
        parse_degradation(table, WHERE)
    text = str(info.value)
    assert text.startswith(WHERE) and "\n" not in text
    assert isinstance(info.value, CatalogueError) and isinstance(info.value, ValueError)


@pytest.mark.parametrize("key", ["law", "rate", "per", "threshold", "source"])
def test_missing_required_key(key):
    table = {k: v for k, v in BASE.items() if k != key}
    with pytest.raises(DegradationSpecError, match=rf"degradation\.{key}"):
        parse_degradation(table, WHERE)


def test_not_a_table():
    with pytest.raises(DegradationSpecError, match=r"degradation: expected a table"):
        parse_degradation("linear", WHERE)  # type: ignore[arg-type]


def test_direction_inferred_from_the_value():
    law = parse_degradation(BASE, WHERE)
    assert resolve_direction(law, 0.46) == "falling"
    assert resolve_direction(law, 0.30) == "rising"
    assert resolve_direction(parse_degradation({**BASE, "direction": "falling"}, WHERE),
                             0.3) == "falling"


def test_rate_moments_match_samples():
    rng = np.random.default_rng(0)
    for rate in (UniformRate(1.0, 3.0), NormalRate(2.0, 0.5), LognormalRate(2.0, 0.25),
                 LognormalRate(-2.0, 0.25), FixedRate(2.0)):
        x = rate.sample(200_000, rng)
        mean, sd = rate.moments()
        assert x.mean() == pytest.approx(mean, rel=0.01)
        assert x.std() == pytest.approx(sd, rel=0.02, abs=1e-12)
    assert (LognormalRate(-2.0, 0.25).sample(100, rng) < 0).all()


def test_paths():
    t = np.array([0.0, 10.0, 20.0])
    lin = DegradationLaw("linear", FixedRate(0.1), "hour", 5.0, "assumption")
    assert degradation_paths(lin, 1.0, t, np.array([0.1, 0.2])).tolist() == [
        [1.0, 2.0, 3.0], [1.0, 3.0, 5.0]]
    exp = DegradationLaw("exponential", FixedRate(0.1), "hour", 5.0, "assumption")
    np.testing.assert_allclose(degradation_paths(exp, 2.0, t, 0.1), 2.0 * np.exp([0, 1, 2]))
    rw = DegradationLaw("random-walk", FixedRate(0.1), "hour", 5.0, "assumption",
                        diffusion=0.5)
    p = degradation_paths(rw, 1.0, np.linspace(0, 1, 101), np.zeros(20_000),
                          np.random.default_rng(1))
    assert p[:, -1].std() == pytest.approx(0.5, rel=0.03)
    with pytest.raises(ValueError, match="rng"):
        degradation_paths(rw, 1.0, t, 0.1)
    with pytest.raises(ValueError, match="increasing"):
        degradation_paths(lin, 1.0, t[::-1], 0.1)


def test_laws_are_values():
    a = parse_degradation(BASE, WHERE)
    b = parse_degradation(dict(BASE), WHERE)
    assert a == b and hash(a) == hash(b)
    with pytest.raises(AttributeError):
        a.threshold = 1.0  # type: ignore[misc]
