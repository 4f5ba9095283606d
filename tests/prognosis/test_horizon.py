"""Root priors for a horizon: ``prognosis.horizon_priors`` and ``prognosis query --horizon``.

The network is a small hand-built one named after the EMU model (``emu_traction_prognosis``)
with the shipped EMU fault catalogue, so the CLI finds the catalogue from the network's name
and the tests stay fast; its priors are the ones ``learn_network`` gives from the catalogue's
failure rates for its horizon (``component_prior_cpds``).
"""

from __future__ import annotations

import json
import math
import re

import networkx as nx
import numpy as np
import pytest

from bg_core.io import DATA_DIR
from prognosis.catalogue import catalogue_from_dict, catalogue_to_dict, load_catalogue
from prognosis.cli import main
from prognosis.diagnosis_system import failure_rates
from prognosis.horizon_priors import (
    HealthHistory,
    Horizon,
    HorizonError,
    apply_priors,
    fault_rul,
    horizon_in,
    horizon_priors,
    parse_horizon,
)
from prognosis.learning import component_prior_cpds
from prognosis.network import TableCPD, build_prognosis_network, save_network
from prognosis.rul import estimate_rul

EMU = DATA_DIR / "faults" / "emu_traction.toml"
OK = ("ok", "faulty")
COMPONENTS = ("bearing", "rotor", "stator", "wheel")


def _network(catalogue, horizon_hours=8760.0, name="emu_traction_prognosis"):
    g = nx.DiGraph([("wheel", "R_w"), ("stator", "R_s"), ("rotor", "R_s"), ("bearing", "R_b")])
    layers = {c: "component" for c in COMPONENTS} | {r: "residual" for r in ("R_w", "R_s", "R_b")}
    nx.set_node_attributes(g, layers, "layer")
    rates = {c: r for c, r in failure_rates(catalogue).items() if c in COMPONENTS}
    cpds = component_prior_cpds(g, rates, horizon_hours)
    cpds["R_w"] = TableCPD("R_w", ("0", "1"), [[0.97, 0.1], [0.03, 0.9]], parents=("wheel",),
                           parent_states=(OK,))
    cpds["R_b"] = TableCPD("R_b", ("0", "1"), [[0.97, 0.1], [0.03, 0.9]],
                           parents=("bearing",), parent_states=(OK,))
    cpds["R_s"] = TableCPD("R_s", ("0", "1"), [[0.97, 0.2, 0.1, 0.05], [0.03, 0.8, 0.9, 0.95]],
                           parents=("rotor", "stator"), parent_states=(OK, OK))
    return build_prognosis_network(g, cpds, name=name)


@pytest.fixture(scope="module")
def emu():
    return load_catalogue(EMU)


@pytest.fixture
def net_file(tmp_path, emu):
    path = tmp_path / "emu.bif"
    save_network(_network(emu), path)
    return path


@pytest.fixture
def wheel_history(tmp_path):
    """A wheel near its wear limit (-0.07): -0.0615 to -0.0675 over 60,000 km."""
    path = tmp_path / "wheel.csv"
    path.write_text("t,value,sigma\n0,-0.0615,0.0005\n20000,-0.0635,0.0005\n"
                    "40000,-0.0655,0.0005\n60000,-0.0675,0.0005\n")
    return path


def _query(capsys, *argv):
    code = main(["query", *map(str, argv), "--format", "json"])
    out, err = capsys.readouterr()
    assert code == 0, err
    return json.loads(out)


def _fail(capsys, *argv):
    code = main(["query", *map(str, argv), "--format", "json"])
    out, err = capsys.readouterr()
    assert code == 2 and not out
    assert len(err.strip().splitlines()) == 1, err
    return err.strip()


def test_planner_question_wheel_reprofiling_within_30_days(capsys, net_file, wheel_history,
                                                           emu):
    """P(the wheel needs reprofiling within 30 days | today's alarm, the health history)."""
    base = _query(capsys, net_file, "-e", "R_w=1")
    law_only = _query(capsys, net_file, "-e", "R_w=1", "--horizon", "30d")
    hist = _query(capsys, net_file, "-e", "R_w=1", "--horizon", "30d",
                  "--health", f"wheel_wear={wheel_history}")
    assert set(hist) == set(base) | {"horizon"} and "horizon" not in base
    prior = hist["horizon"]["priors"]["wheel"]
    assert prior["faults"]["wheel_wear"]["method"] == "history"
    assert law_only["horizon"]["priors"]["wheel"]["faults"]["wheel_wear"]["method"] == "law"
    # 30 days of 18 operating hours at 45 km/h: 24,300 km, the history's remaining life
    # about 25,000 km: P(RUL <= 24,300 km) from the Kalman filter on the estimates
    km = 30 * 18 * 45.0
    assert prior["faults"]["wheel_wear"]["horizon"] == pytest.approx(km)
    t, v = np.array([0, 2e4, 4e4, 6e4]), np.array([-0.0615, -0.0635, -0.0655, -0.0675])
    law = emu.fault("wheel_wear").degradation
    expected = estimate_rul(t, v, np.full(4, 5e-4), law.__class__(
        law.law, law.rate, law.per, law.threshold, law.source, "falling")).p_fail(km)
    assert prior["p_faulty"] == pytest.approx(expected)
    assert 0.01 < prior["p_faulty"] < 0.99
    assert prior["network_p_faulty"] == pytest.approx(-math.expm1(-8e-6 * 8760))
    p = {name: d["posterior"]["wheel"]["faulty"] for name, d in
         (("base", base), ("law", law_only), ("hist", hist))}
    # a new wheel (law alone) is far from its limit: less likely than the yearly prior;
    # the worn one near its limit: more likely
    assert p["law"] < p["base"] < p["hist"]
    # the other components keep their place in the output and got horizon priors too
    assert set(hist["horizon"]["priors"]) == set(COMPONENTS)
    assert hist["horizon"]["priors"]["rotor"]["faults"]["rotor_bars"]["method"] == "rate"


def test_p_faulty_grows_with_the_horizon_without_evidence(capsys, net_file):
    previous = dict.fromkeys(COMPONENTS, -1.0)
    for h in ("1h", "30d", "720h", "8760h", "5000d", "1000000h"):
        out = _query(capsys, net_file, "--horizon", h, "--explanation", "none")
        for c in COMPONENTS:
            p = out["posterior"][c]["faulty"]
            assert p >= previous[c] - 1e-12, (c, h)
            if c == "rotor":  # a constant rate only: strictly increasing
                assert p > previous[c], h
            assert p == pytest.approx(out["horizon"]["priors"][c]["p_faulty"])
            previous[c] = p
    assert all(previous[c] > 0.5 for c in COMPONENTS)


def test_catalogue_horizon_without_laws_gives_todays_posteriors(capsys, tmp_path, emu):
    data = catalogue_to_dict(emu)
    for entry in data["faults"].values():
        entry.pop("degradation", None)
    cat = catalogue_from_dict(data)
    faults = tmp_path / "nolaws.toml"
    lines = [f"[catalogue]\nhorizon_hours = {cat.horizon_hours!r}\n"]
    for name, entry in data["faults"].items():
        lines.append(f"[faults.{name}]")
        lines += [f"{k} = {json.dumps(v)}" for k, v in entry.items()]
    faults.write_text("\n".join(lines) + "\n")
    assert load_catalogue(faults) == cat.__class__(cat.faults, horizon_hours=8760.0)
    bif = tmp_path / "emu.bif"
    save_network(_network(cat), bif)
    for evidence in ([], ["-e", "R_w=1"], ["-e", "R_s=1", "-e", "R_b=0"]):
        today = _query(capsys, bif, *evidence)
        again = _query(capsys, bif, *evidence, "--horizon", "8760h", "--faults", faults)
        horizon = again.pop("horizon")
        _same(again, today)
        assert horizon["catalogue"] == str(faults)
        assert all(p["p_faulty"] == p["network_p_faulty"] for p in horizon["priors"].values())
        # 365 days of the default 24 operating hours are the same horizon
        days = _query(capsys, bif, *evidence, "--horizon", "365d", "--faults", faults)
        days.pop("horizon")
        _same(days, today)
        # and another horizon is not
        other = _query(capsys, bif, *evidence, "--horizon", "360d", "--faults", faults)
        assert other["posterior"]["wheel"]["faulty"] < today["posterior"]["wheel"]["faulty"]


def _same(a, b):
    """Equal JSON answers; probabilities to 1e-12 (the engine's own run-to-run rounding:
    the same file loaded twice differs in the last bit)."""
    assert a.keys() == b.keys()
    assert a["map"] == b["map"] and a["evidence"] == b["evidence"]
    for node, dist in b["posterior"].items():
        assert a["posterior"][node] == pytest.approx(dist, abs=1e-12, rel=0)


BAD = [
    (["--horizon", "30x"], r"--horizon '30x': unknown unit 'x'; expected h"),
    (["--horizon", "days"], r"--horizon 'days': expected a number > 0 and a unit"),
    (["--horizon=-3d"], r"--horizon '-3d': expected a finite number > 0, found -3"),
    (["--horizon", "0h"], r"--horizon '0h': expected a finite number > 0, found 0"),
    (["--horizon", "infh"], r"--horizon 'infh': expected a finite number > 0, found inf"),
    (["--horizon", "nankm"], r"--horizon 'nankm': expected a finite number > 0"),
    (["--health", "wheel_wear=x.csv"], r"--health: only with --horizon"),
    (["--horizon", "30d", "--health", "wheel_wear"], r"--health 'wheel_wear': expected "
                                                      r"FAULT=FILE\.csv"),
    (["--horizon", "30d", "--health", "wheel_wearr=W"],
     r"--health wheel_wearr=.*has no fault 'wheel_wearr'"),
    (["--horizon", "30d", "--health", "rotor_bars=W"],
     r"--health rotor_bars=.*fault 'rotor_bars' has no degradation law in"),
    (["--horizon", "30d", "--health", "wheel_wear=nosuch.csv"], r"nosuch\.csv: no such file"),
    (["--horizon", "30d", "--faults", "nosuch.toml"], r"--faults nosuch\.toml: no such file"),
]


@pytest.mark.parametrize(("args", "match"), BAD)
def test_bad_horizon_options_exit_2_with_one_line(capsys, net_file, wheel_history, args,
                                                  match):
    args = [a.replace("=W", f"={wheel_history}") for a in args]
    assert re.search(match, _fail(capsys, net_file, *args))


def test_km_and_hours_do_not_mix_without_a_speed(capsys, tmp_path, emu, net_file):
    text = EMU.read_text().replace("average_speed_kmh = 45.0", "")
    faults = tmp_path / "nospeed.toml"
    faults.write_text(text)
    err = _fail(capsys, net_file, "--horizon", "5000km", "--faults", faults)
    assert re.search(r"--horizon 5000km: the (law of fault|failure rate of component) '\w+' "
                     r"\(per hour\) needs the catalogue's \[catalogue\] average_speed_kmh .*"
                     + re.escape(str(faults)) + " gives none", err)
    err = _fail(capsys, net_file, "--horizon", "30d", "--faults", faults)
    assert "law of fault 'wheel_wear' (per km) needs" in err


def test_network_without_a_shipped_model_needs_faults(capsys, tmp_path, emu):
    bif = tmp_path / "other.bif"
    save_network(_network(emu, name="other"), bif)
    err = _fail(capsys, bif, "--horizon", "30d")
    assert "names no shipped model's fault catalogue; give one with --faults" in err
    assert _query(capsys, bif, "--horizon", "30d", "--faults", EMU)["horizon"]["unit"] == "d"


def test_parse_horizon_and_conversions(emu):
    assert parse_horizon(" 720h ") == Horizon(720.0, "h")
    assert parse_horizon("5e3km") == Horizon(5000.0, "km")
    with pytest.raises(HorizonError, match="unknown unit 'w'"):
        parse_horizon("2w")
    h = Horizon(30.0, "d")
    assert horizon_in(h, "hour", emu, "x") == 540.0
    assert horizon_in(h, "km", emu, "x") == pytest.approx(540.0 * 45.0)
    assert horizon_in(Horizon(4500.0, "km"), "day", emu, "x") == pytest.approx(100 / 18)
    nodays = emu.__class__(emu.faults, horizon_hours=8760.0)
    assert horizon_in(h, "h", nodays, "x") == 720.0
    with pytest.raises(HorizonError, match="average_speed_kmh"):
        horizon_in(h, "km", nodays, "x")


def test_independent_faults_of_one_component_combine(emu):
    data = catalogue_to_dict(emu)
    data["faults"]["wheel_flat"] = {"component": "wheel", "parameter": "wheel.r",
                                    "kind": "additive", "severity": [0.001, 0.002],
                                    "failure_rate": 50.0}
    cat = catalogue_from_dict(data)
    net = _network(emu)
    hist = HealthHistory("wheel_wear", np.array([0.0, 2e4, 4e4]),
                         np.array([-0.064, -0.066, -0.068]), np.full(3, 5e-4))
    pr = horizon_priors(net, cat, Horizon(30.0, "d"), {"wheel_wear": hist})["wheel"]
    parts = {f.fault: f.p_fail for f in pr.faults}
    assert set(parts) == {"wheel_flat", "wheel_wear"}
    assert 0 < parts["wheel_flat"] < 0.05 < parts["wheel_wear"] < 1
    assert pr.p_faulty == pytest.approx(1 - (1 - parts["wheel_flat"]) *
                                        (1 - parts["wheel_wear"]))
    # a history without sigma goes through the estimates' own spread
    bare = HealthHistory("wheel_wear", hist.t, hist.value + np.array([0, 1e-4, -1e-4]))
    p_bare = horizon_priors(net, cat, Horizon(30.0, "d"), {"wheel_wear": bare})["wheel"]
    assert p_bare.faults[1].method == "history" and 0 < p_bare.p_faulty < 1


def test_law_prior_from_the_nominal_state(emu):
    wheel = emu.fault("wheel_wear")
    rul = fault_rul(wheel, n_samples=20_000, seed=3)
    # uniform wear rate: the time to -0.07 is 0.07/|a| for a in [3.5e-8, 1.74e-7] per km
    lo, hi = 0.07 / 1.74e-7, 0.07 / 3.5e-8
    assert lo * 0.999 <= float(np.min(rul.samples)) and float(np.max(rul.samples)) <= hi * 1.001
    assert rul.p_fail(lo * 0.99) == 0.0 and rul.p_fail(hi * 1.01) == 1.0
    # P(RUL <= T) for a uniform rate: P(|a| >= 0.07 / T)
    T = 1e6
    exact = (1.74e-7 - 0.07 / T) / (1.74e-7 - 3.5e-8)
    assert rul.p_fail(T) == pytest.approx(exact, abs=0.01)
    pr = horizon_priors(_network(emu), emu, Horizon(1e6, "km"), n_samples=20_000, seed=3)
    assert pr["wheel"].p_faulty == pytest.approx(exact, abs=0.01)
    # a prior from samples is never exactly 0: 1/(2n)
    short = horizon_priors(_network(emu), emu, Horizon(1.0, "km"), n_samples=1000)
    assert short["wheel"].faults[0].p_fail == 0.0 and short["wheel"].p_faulty == 0.0005


def test_apply_priors_replaces_only_the_roots(emu):
    net = _network(emu)
    new = apply_priors(net, {"wheel": 0.3, "stator": 0.0})
    assert new is not net and new.name == net.name and new.nodes == net.nodes
    assert new.cpd("wheel").column() == {"ok": 0.7, "faulty": 0.3}
    assert new.cpd("stator").column()["faulty"] == 0.0
    for n in ("rotor", "bearing", "R_w", "R_s", "R_b"):
        assert np.array_equal(new.cpd(n).values, net.cpd(n).values)
    assert net.cpd("wheel").column()["faulty"] == pytest.approx(-math.expm1(-8e-6 * 8760))
    with pytest.raises(HorizonError, match="prior for 'R_w': not a root node"):
        apply_priors(net, {"R_w": 0.1})
    with pytest.raises(HorizonError, match=r"prior for 'wheel': expected a probability"):
        apply_priors(net, {"wheel": 1.5})
