"""Tests of prognosis.catalogue: TOML loading, validation against a model, priors."""

from __future__ import annotations

import math
import re
import textwrap

import pytest
from hypothesis import given
from hypothesis import strategies as st

from bg_core.types import Parameter
from prognosis.catalogue import (
    CatalogueNote,
    FaultCatalogue,
    FaultMode,
    catalogue_from_dict,
    catalogue_to_dict,
    load_catalogue,
    validate_catalogue,
)
from prognosis.exceptions import CatalogueError, PrognosisError

GOOD = """
[catalogue]
name = "emu_traction"
description = "one drive"
horizon_hours = 8760
notes = [
  { text = "relative ordering bearings > stator > rotor", source = "IEEE MRWG 1985; EPRI 1983" },
  { text = "absolute rates are configuration inputs" },
]

[faults.stator_winding]
component = "stator"
parameter = "motor.Rs"
kind = "multiplicative"
severity = [0.05, 0.5]
failure_rate = 2.0
source = "EPRI 1983; IEEE MRWG 1985 (relative motor failure rates)"

[faults.bearing_friction]
component = "bearing"
parameter = "motor.b"
kind = "drift"
severity = [1e-3, 1e-2]
failure_rate = 4

[faults.bearing_seizure]
component = "bearing"
parameter = "motor.b0"
kind = "additive"
severity = [0.1, 2.0]
failure_rate = 0.5

[faults.speed_bias]
sensor = "w_m"
kind = "bias"
severity = [-2.0, 2.0]
failure_rate = 1.0
"""

PARAMETERS = {
    name: Parameter(name, 1.0, component=comp)
    for name, comp in [("motor.Rs", "stator"), ("motor.b", "bearing"), ("motor.b0", "bearing")]
}
SENSORS = ["i_s", "w_m"]


@pytest.fixture
def good_file(tmp_path):
    path = tmp_path / "faults.toml"
    path.write_text(GOOD)
    return path


def test_load_catalogue_reads_faults_sorted_with_metadata(good_file):
    cat = load_catalogue(good_file)
    assert [f.name for f in cat.faults] == [
        "bearing_friction",
        "bearing_seizure",
        "speed_bias",
        "stator_winding",
    ]
    assert cat.components == ("bearing", "sensor_w_m", "stator")
    assert cat.name == "emu_traction" and cat.horizon_hours == 8760.0
    assert cat.notes[0] == CatalogueNote(
        "relative ordering bearings > stator > rotor", "IEEE MRWG 1985; EPRI 1983"
    )
    assert cat.notes[1].source == ""
    stator = cat.fault("stator_winding")
    assert stator == FaultMode(
        "stator_winding",
        "stator",
        "multiplicative",
        (0.05, 0.5),
        2.0,
        parameter="motor.Rs",
        source="EPRI 1983; IEEE MRWG 1985 (relative motor failure rates)",
    )
    assert isinstance(cat.fault("bearing_friction").failure_rate, float)
    bias = cat.fault("speed_bias")
    assert bias.is_sensor_fault and bias.target == "w_m" and bias.parameter is None
    assert [f.name for f in cat.faults_of("bearing")] == ["bearing_friction", "bearing_seizure"]
    assert cat.source == str(good_file)
    validate_catalogue(cat, PARAMETERS, SENSORS)  # a BondGraph's mappings work the same way


def test_catalogue_values_are_hashable_and_equal_by_value(good_file):
    a, b = load_catalogue(good_file), load_catalogue(good_file)
    assert a == b and hash(a) == hash(b)
    with pytest.raises(AttributeError):
        a.faults[0].kind = "additive"  # type: ignore[misc]


def test_catalogue_round_trips_through_plain_data(good_file):
    cat = load_catalogue(good_file)
    again = catalogue_from_dict(catalogue_to_dict(cat))
    assert again == cat


def test_priors_are_one_minus_exp_of_summed_rates(good_file):
    """Priors from failure rates: P(faulty within T) = 1 - exp(-lambda_c T), rates per 1e6 h
    (constant failure rate; Birolini, *Reliability Engineering*, ch. 2)."""
    cat = load_catalogue(good_file)
    t = 20_000.0
    bearing = 1.0 - math.exp(-(4.0 + 0.5) * 1e-6 * t)
    assert cat.prior("bearing", t) == pytest.approx(bearing, rel=1e-12)
    assert cat.prior("stator") == pytest.approx(1.0 - math.exp(-2.0e-6 * 8760.0), rel=1e-12)
    assert cat.priors(t) == {
        "bearing": pytest.approx(bearing, rel=1e-12),
        "sensor_w_m": pytest.approx(1.0 - math.exp(-1e-6 * t), rel=1e-12),
        "stator": pytest.approx(1.0 - math.exp(-2e-6 * t), rel=1e-12),
    }
    assert cat.prior("stator", 0.0) == 0.0


@given(
    rates=st.lists(st.floats(0.0, 1e4), min_size=1, max_size=4),
    horizon=st.floats(0.0, 1e7),
)
def test_prior_is_a_probability_and_matches_the_formula(rates, horizon):
    faults = tuple(
        FaultMode(f"f{i}", "c", "additive", (0.0, 1.0), r, parameter="p")
        for i, r in enumerate(rates)
    )
    p = FaultCatalogue(faults).prior("c", horizon)
    assert 0.0 <= p <= 1.0
    assert p == pytest.approx(1.0 - math.exp(-sum(rates) * 1e-6 * horizon), abs=1e-12)


def test_prior_errors():
    cat = FaultCatalogue(
        (FaultMode("f", "c", "additive", (0.0, 1.0), 1.0, parameter="p"),), source="x.toml"
    )
    with pytest.raises(CatalogueError, match=r"x\.toml: no horizon for the prior of 'c'"):
        cat.prior("c")
    with pytest.raises(
        CatalogueError, match=r"no fault belongs to component 'cc' \(did you mean 'c'"
    ):
        cat.prior("cc", 10.0)
    with pytest.raises(CatalogueError, match=r"horizon_hours must be a finite number >= 0"):
        cat.prior("c", -1.0)
    with pytest.raises(CatalogueError, match=r"x\.toml: no fault 'g'"):
        cat.fault("g")


def _fault(**overrides):
    table = {
        "component": '"stator"',
        "parameter": '"motor.Rs"',
        "kind": '"multiplicative"',
        "severity": "[0.05, 0.5]",
        "failure_rate": "2.0",
    }
    table.update(overrides)
    body = "\n".join(f"{k} = {v}" for k, v in table.items() if v is not None)
    return f"[faults.stator_winding]\n{body}\n"


BAD = [
    # (file text, expected message fragment: file, fault and key)
    (
        _fault(kind='"multiplicativ"'),
        r"\[faults\.stator_winding\] key 'kind': expected one of "
        r"'multiplicative', 'additive', 'drift' for a parameter fault, found 'multiplicativ'",
    ),
    (_fault(kind='"bias"'), r"\[faults\.stator_winding\] key 'kind': .* found 'bias'"),
    (
        _fault(severity="[0.5, 0.05]"),
        r"key 'severity': expected two increasing finite numbers "
        r"\[lo, hi\], found \[0\.5, 0\.05\]",
    ),
    (_fault(severity="[0.5, 0.5]"), r"key 'severity': expected two increasing"),
    (_fault(severity="[0.1, 0.2, 0.3]"), r"key 'severity': expected two increasing"),
    (_fault(severity="0.3"), r"key 'severity': expected two increasing .* found 0\.3"),
    (_fault(severity='["a", "b"]'), r"key 'severity': expected two increasing"),
    (_fault(severity="[true, 2]"), r"key 'severity': expected two increasing"),
    (_fault(severity="[nan, 2.0]"), r"key 'severity': expected two increasing"),
    (_fault(severity="[-1.0, 0.5]"), r"key 'severity': a multiplicative severity must be above -1"),
    (
        _fault(failure_rate="-0.1"),
        r"key 'failure_rate': expected a finite number >= 0 .* "
        r"found -0\.1",
    ),
    (_fault(failure_rate='"often"'), r"key 'failure_rate': expected a finite number >= 0"),
    (_fault(failure_rate="inf"), r"key 'failure_rate': expected a finite number >= 0"),
    (_fault(failure_rate=None), r"\[faults\.stator_winding\] key 'failure_rate': missing"),
    (_fault(component=None), r"\[faults\.stator_winding\] key 'component': missing"),
    (_fault(failure_rat="2.0"), r"key 'failure_rat': unknown key \(did you mean 'failure_rate'"),
    (
        _fault(sensor='"w_m"'),
        r"\[faults\.stator_winding\]: expected exactly one of the keys "
        r"'parameter' and 'sensor', found both",
    ),
    (
        _fault(parameter=None),
        r"expected exactly one of the keys 'parameter' and 'sensor', "
        r"found neither",
    ),
    (_fault(parameter="3"), r"key 'parameter': expected a name, found 3"),
    (_fault(parameter=None, sensor='"w_m"', kind='"drift"', severity="[-1.5, 1.0]"), None),
    (
        _fault(parameter=None, sensor='"w_m"', kind='"gain"', severity="[-1.5, 1.0]"),
        r"key 'severity': a gain severity must be above -1",
    ),
    (
        _fault(parameter=None, sensor='"w_m"', kind='"multiplicative"'),
        r"key 'kind': expected one of 'bias', 'drift', 'gain' for a sensor fault",
    ),
    (_fault(description="1"), r"key 'description': expected a string, found 1"),
    ("[faults]\n", r"expected at least one \[faults\.<name>\] table"),
    ("title = 'x'\n" + _fault(), r"unknown top-level key 'title'"),
    (
        "[catalogue]\nhorizon_hours = -5\n" + _fault(),
        r"\[catalogue\] key 'horizon_hours': "
        r"expected a positive number of operating hours, found -5\.0",
    ),
    ("[catalogue]\nhorizon = 5\n" + _fault(), r"\[catalogue\] key 'horizon': unknown key"),
    (
        "[catalogue]\nnotes = ['x']\n" + _fault(),
        r"\[catalogue\] key 'notes' item 0: expected a "
        r"table with a string 'text'",
    ),
    ("[catalogue]\nnotes = 'x'\n" + _fault(), r"\[catalogue\] key 'notes': expected a list"),
    ("[faults.a\n", r"not valid TOML"),
    ("[faults]\na = 1\n", r"\[faults\.a\]: expected a table, found 1"),
]


@pytest.mark.parametrize(("text", "match"), BAD)
def test_catalogue_error_table(tmp_path, text, match):
    path = tmp_path / "bad_faults.toml"
    path.write_text(textwrap.dedent(text))
    if match is None:  # a control case: valid
        assert load_catalogue(path).faults[0].kind == "drift"
        return
    with pytest.raises(CatalogueError, match=re.escape(str(path)) + ".*" + match) as info:
        load_catalogue(path)
    assert "\n" not in str(info.value)
    assert isinstance(info.value, ValueError) and isinstance(info.value, PrognosisError)


def test_missing_file_names_the_file(tmp_path):
    path = tmp_path / "nope.toml"
    with pytest.raises(CatalogueError, match=re.escape(str(path)) + r": cannot read"):
        load_catalogue(path)


@pytest.mark.parametrize(
    ("parameters", "sensors", "match"),
    [
        (
            ["motor.Rs", "motor.b"],
            SENSORS,
            r"\[faults\.bearing_seizure\] key 'parameter': the model has no parameter "
            r"'motor\.b0' \(did you mean 'motor\.b'\?\)",
        ),
        (
            PARAMETERS,
            ["i_s", "w_r"],
            r"\[faults\.speed_bias\] key 'sensor': the model has no sensor 'w_m'",
        ),
        (
            {},
            [],
            r"\[faults\.bearing_friction\] key 'parameter': the model has no parameter 'motor\.b'$",
        ),
    ],
)
def test_validate_catalogue_against_model(good_file, parameters, sensors, match):
    cat = load_catalogue(good_file)
    with pytest.raises(CatalogueError, match=re.escape(str(good_file)) + ": " + match):
        validate_catalogue(cat, parameters, sensors)


def test_catalogue_rejects_duplicate_or_unsorted_faults():
    f = FaultMode("a", "c", "additive", (0.0, 1.0), 1.0, parameter="p")
    g = FaultMode("b", "c", "additive", (0.0, 1.0), 1.0, parameter="p")
    with pytest.raises(CatalogueError, match=r"fault names must be unique and sorted"):
        FaultCatalogue((f, f))
    with pytest.raises(CatalogueError, match=r"fault names must be unique and sorted"):
        FaultCatalogue((g, f))


def test_every_shipped_catalogue_validates_against_its_model():
    """data/faults/<model>.toml names only parameters and sensors of data/models/<model>
    and states its failure rates' sources (they are assumptions, said so)."""
    from bg_core.io import DATA_DIR, MODEL_DIR, load_model

    files = sorted((DATA_DIR / "faults").glob("*.toml"))
    assert {f.stem for f in files} >= {"emu_traction", "dc_motor"}
    for path in files:
        cat = load_catalogue(path)
        bg = load_model(MODEL_DIR / f"{path.stem}.toml")
        sensors = [n for n, s in bg.sensors.items() if s.diagnostic]
        validate_catalogue(cat, bg.parameters, sensors)
        assert cat.horizon_hours and cat.notes
        assert all(f.source for f in cat.faults), path.name


# ---------------------------------------------------------------------------------------
# Degradation laws in the catalogue
# ---------------------------------------------------------------------------------------

WEAR = """
[catalogue]
horizon_hours = 8760
hours_per_day = 18
average_speed_kmh = 45

[faults.wheel_wear]
component = "wheel"
parameter = "wheel.r"
kind = "multiplicative"
severity = [-0.03, -0.005]
failure_rate = 8.0
degradation = {{ {law} }}
"""

GOOD_LAW = ('law = "linear", rate = {dist = "normal", mean = -2.5e-7, sd = 5e-8}, '
            'per = "km", threshold = -0.06, source = "assumption"')


def _wear(tmp_path, law):
    path = tmp_path / "wear.toml"
    path.write_text(WEAR.format(law=law))
    return path


def test_degradation_law_is_parsed_stored_and_round_tripped(tmp_path):
    from prognosis.degradation import NormalRate

    cat = load_catalogue(_wear(tmp_path, GOOD_LAW))
    law = cat.fault("wheel_wear").degradation
    assert law is not None and law.law == "linear" and law.per == "km"
    assert law.rate == NormalRate(-2.5e-7, 5e-8) and law.threshold == -0.06
    assert (cat.hours_per_day, cat.average_speed_kmh) == (18.0, 45.0)
    data = catalogue_to_dict(cat)
    assert data["faults"]["wheel_wear"]["degradation"]["rate"] == {
        "dist": "normal", "mean": -2.5e-7, "sd": 5e-8}
    assert catalogue_from_dict(data) == cat
    for rate in ("-1e-7", "[-3e-7, -1e-7]", '{dist = "lognormal", median = -2e-7, sigma = 0.3}'):
        walk = (f'law = "random-walk", rate = {rate}, per = "km", threshold = -0.06, '
                f'source = "assumption", diffusion = 1e-5, direction = "falling"')
        c = load_catalogue(_wear(tmp_path, walk))
        assert catalogue_from_dict(catalogue_to_dict(c)) == c
    # a catalogue without laws or conversion keys writes none of them
    (tmp_path / "plain.toml").write_text(GOOD)
    plain = catalogue_to_dict(load_catalogue(tmp_path / "plain.toml"))
    assert not any("degradation" in f for f in plain["faults"].values())
    assert not {"hours_per_day", "average_speed_kmh"} & set(plain["catalogue"])


BAD_LAWS = [
    ('law = "cubic", rate = 1.0, per = "km", threshold = -0.06, source = "assumption"',
     r"faults\.wheel_wear\.degradation\.law: expected one of linear, exponential, "
     r"random-walk, found 'cubic'"),
    (GOOD_LAW + ', colour = "red"',
     r"faults\.wheel_wear\.degradation: unknown key 'colour'"),
    ('law = "linear", rate = -1e-7, per = "week", threshold = -0.06, source = "assumption"',
     r"faults\.wheel_wear\.degradation\.per: expected one of hour, day, km, found 'week'"),
    ('law = "linear", rate = -1e-7, per = "km", threshold = -0.06',
     r"faults\.wheel_wear\.degradation\.source: missing"),
    ('law = "linear", rate = [-1e-7, -3e-7], per = "km", threshold = -0.06, source = "x"',
     r"faults\.wheel_wear\.degradation\.rate: expected lo <= hi"),
    ('law = "linear", rate = -1e-7, per = "km", threshold = "low", source = "x"',
     r"faults\.wheel_wear\.degradation\.threshold: expected a finite number, found 'low'"),
    ('law = "linear", rate = -1e-7, per = "km", threshold = 0.06, source = "assumption"',
     r"\[faults\.wheel_wear\] key 'degradation\.threshold': the fault grows falling "
     r"\(severity \[-0\.03, -0\.005\]\), so its threshold must lie below the nominal "
     r"deviation 0, found 0\.06"),
    ('law = "linear", rate = -1e-7, per = "km", threshold = -1.5, source = "assumption"',
     r"key 'degradation\.threshold': a relative change must be above -1"),
    ('law = "linear", rate = 1e-7, per = "km", threshold = -0.06, source = "assumption"',
     r"key 'degradation\.rate': the mean rate 1e-07 per km does not move the deviation "
     r"towards the threshold -0\.06 \(falling\)"),
    ('law = "exponential", rate = 1e-7, per = "km", threshold = -0.06, source = "x"',
     r"key 'degradation\.law': the exponential law .* never leaves the nominal"),
    ('law = "linear", rate = -1e-7, per = "km", threshold = -0.06, source = "x", '
     'direction = "rising"',
     r"key 'degradation\.threshold': the fault grows rising"),
    ('law = "random-walk", rate = -1e-7, per = "km", threshold = -0.06, source = "x"',
     r"faults\.wheel_wear\.degradation\.diffusion: missing"),
]


@pytest.mark.parametrize(("law", "match"), BAD_LAWS)
def test_bad_degradation_laws_give_one_line_errors(tmp_path, law, match):
    path = _wear(tmp_path, law)
    with pytest.raises(CatalogueError, match=re.escape(str(path)) + ".*" + match) as info:
        load_catalogue(path)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(("law", "match"), [BAD_LAWS[1], BAD_LAWS[6]])
def test_bad_degradation_law_through_prognosis_campaign(tmp_path, capsys, law, match):
    from prognosis.cli import main

    path = tmp_path / "dc_faults.toml"
    path.write_text(textwrap.dedent("""
        [faults.armature_resistance]
        component = "armature"
        parameter = "Ra"
        kind = "multiplicative"
        severity = [-0.03, -0.005]
        failure_rate = 20.0
        degradation = { %s }
    """) % law.replace("wheel_wear", "armature_resistance"))
    code = main(["campaign", "dc_motor", "--faults", str(path), "--out",
                 str(tmp_path / "c"), "--scenarios", "4", "--no-progress"])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1
    assert re.search(re.escape(str(path)) + ".*" + match.replace("wheel_wear",
                                                                 "armature_resistance"), err)
    assert not (tmp_path / "c").exists()


@pytest.mark.parametrize(("key", "value", "match"), [
    ("hours_per_day", "30", r"key 'hours_per_day': expected operating hours per day in "
                            r"\(0, 24\], found 30"),
    ("average_speed_kmh", "-5", r"key 'average_speed_kmh': expected a positive speed"),
    ("average_speed_kmh", "'fast'", r"key 'average_speed_kmh': expected a positive speed"),
])
def test_bad_conversion_keys(tmp_path, key, value, match):
    path = tmp_path / "conv.toml"
    path.write_text(f"[catalogue]\n{key} = {value}\n" + WEAR.split("\n", 5)[5]
                    .format(law=GOOD_LAW))
    with pytest.raises(CatalogueError, match=re.escape(str(path)) + ".*" + match):
        load_catalogue(path)


def test_shipped_degradation_laws():
    """The EMU catalogue ships laws for wheel wear, the stator winding and the bearing;
    the DC motor's for its armature and bearing; each with a source, on the severity
    scale (the wheel's limit: 800 mm of an 860 mm new wheel)."""
    from bg_core.io import DATA_DIR

    emu = load_catalogue(DATA_DIR / "faults" / "emu_traction.toml")
    laws = {f.name: f.degradation for f in emu.faults if f.degradation is not None}
    assert set(laws) == {"wheel_wear", "stator_winding", "bearing_lubrication"}
    wheel = laws["wheel_wear"]
    assert wheel.per == "km" and wheel.threshold == pytest.approx(800 / 860 - 1, abs=2e-3)
    assert laws["bearing_lubrication"].threshold == emu.fault("bearing_lubrication").severity[1]
    dc = load_catalogue(DATA_DIR / "faults" / "dc_motor.toml")
    assert {f.name for f in dc.faults if f.degradation} == {"armature_resistance",
                                                            "bearing_friction"}
    for cat in (emu, dc):
        assert all(f.degradation.source for f in cat.faults if f.degradation)
        assert catalogue_from_dict(catalogue_to_dict(cat)) == cat
