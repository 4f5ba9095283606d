"""Sensor placement, and the command line of the diagnosis subcommands."""

from __future__ import annotations

import json

import pytest

from bg_core.elements import Sensor
from bg_core.exceptions import ElementError, StructuralError
from bg_core.placement import place_sensors, sensor_candidates, structural_signatures
from bg_core.types import ElementKind
from prognosis.cli import main
from tests.bg_core.test_arr import MODELS, model, simulate_frame


def test_candidates_are_unmeasured_junctions():
    """Candidates after Khemliche, Ould Bouamama, Haffaf, Sensors and Actuators A 132 (2006)
    547-556: a De per 0-junction and a Df per 1-junction."""
    names = [c.name for c in sensor_candidates(model("dc_motor"))]
    assert names == []  # both 1-junctions already carry a Df
    assert [c.name for c in sensor_candidates(model("dc_motor"), include_measured=True)] == [
        "Df:j_a", "Df:j_m"]
    assert [c.kind for c in sensor_candidates(model("two_tank"))] == [ElementKind.DF] * 2


def test_two_tank_flow_sensor_splits_the_outlet():
    """Khemliche, Ould Bouamama, Haffaf (2006): a detector on a junction next to a
    component splits its signature.  With a flow sensor on the outlet valve, tank 2 and
    the outlet become isolable; on the inter-tank valve only the valve does."""
    res = place_sensors(model("two_tank"), 1)
    assert res.method == "exhaustive" and res.baseline.isolable == ()
    assert [s.sensors for s in res.ranked] == [("Df:v_2",), ("Df:v_12",)]
    assert res.ranked[0].isolable == ("tank2", "outlet") and res.ranked[0].n_arrs == 3
    assert res.ranked[1].isolable == ("valve12",)


def test_greedy_matches_exhaustive_for_one_sensor():
    bg = model("three_tank")
    ex = place_sensors(bg, 1, unknown_inputs=["q0"])
    gr = place_sensors(bg, 1, unknown_inputs=["q0"], exhaustive_limit=0)
    assert gr.method == "greedy" and gr.ranked[0].sensors == ex.ranked[0].sensors
    two = place_sensors(bg, 2, unknown_inputs=["q0"], exhaustive_limit=0)
    assert len(two.ranked[0].sensors) == 2


def test_structural_isolability_is_at_least_the_base_sets():
    """The extended set (structural isolability) never isolates less than the base set."""
    for name in ("two_tank", "dc_motor"):
        base = place_sensors(model(name), 1, candidates=[
            Sensor("x", ElementKind.DF, "j_a" if name == "dc_motor" else "v_2")])
        st = place_sensors(model(name), 1, isolability="structural", candidates=[
            Sensor("x", ElementKind.DF, "j_a" if name == "dc_motor" else "v_2")])
        assert set(base.baseline.isolable) <= set(st.baseline.isolable)


def test_costs_break_ties():
    bg = model("two_tank")
    cands = [Sensor("cheap", ElementKind.DE, "j_1"), Sensor("dear", ElementKind.DE, "j_1")]
    res = place_sensors(bg, 1, candidates=cands, costs={"dear": 5.0, "cheap": 1.0})
    assert res.ranked[0].sensors == ("cheap",) and res.ranked[0].cost == 1.0


def test_structural_signatures_match_the_fsm():
    sig = structural_signatures(model("dc_motor"))
    assert sig["Ra"] == frozenset({0}) and sig["Psi"] == frozenset({0, 1})


@pytest.mark.parametrize("kw, err, match", [
    ({"budget": 0}, StructuralError, "budget must be between 1 and"),
    ({"budget": 1, "components": ["gearbox"]}, ElementError, "unknown component 'gearbox'"),
    ({"budget": 1, "isolability": "maybe"}, StructuralError, "isolability must be"),
])
def test_errors(kw, err, match):
    with pytest.raises(err, match=match):
        place_sensors(model("two_tank"), **kw)


# ----------------------------------------------------------------------------------
# Command line: prognosis arr | fsm | residuals | sensors
# ----------------------------------------------------------------------------------

def _json(capsys, argv):
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def test_cli_arr_json_contract(capsys):
    doc = _json(capsys, ["arr", "dc_motor", "--format", "json"])
    assert [a["name"] for a in doc["arrs"]] == ["ARR_j_a", "ARR_j_m"]
    assert {"name", "expression", "sensors", "parameters"} <= set(doc["arrs"][0])
    assert doc["arrs"][0]["expression"] == "-La*D(i_a) - Psi*w - Ra*i_a + U"
    assert main(["arr", "three_tank", "--unknown-input", "q0", "--format", "latex"]) == 0
    assert "\\begin{align*}" in capsys.readouterr().out


def test_cli_fsm_json_contract(capsys, tmp_path):
    doc = _json(capsys, ["fsm", "two_tank", "--format", "json"])
    assert doc["residuals"] == ["ARR_j_1", "ARR_j_2"]
    assert doc["signature"]["R12"] == [1, 1] and set(doc["Mb"].values()) == {1}
    assert set(doc["Ib"].values()) == {0}
    doc = _json(capsys, ["fsm", "two_tank", "--by", "component", "--format", "json",
                         "--plot", str(tmp_path / "f.png")])
    assert doc["faults"][0] == "tank1" and (tmp_path / "f.png").is_file()


def test_cli_residuals_and_thresholds(capsys, tmp_path):
    df = simulate_frame("dc_motor", {"Ra": 2.0})
    data = tmp_path / "run.csv"
    df.to_csv(data, index=False)
    thr = tmp_path / "thr.json"
    thr.write_text(json.dumps({"ARR_j_a": 0.1, "ARR_j_m": 0.1}))
    out = tmp_path / "res.csv"
    doc = _json(capsys, ["residuals", "dc_motor", "--data", str(data), "--thresholds",
                         str(thr), "--out", str(out), "--format", "json"])
    assert doc["summary"]["ARR_j_a"]["alarms"] > 0 and doc["summary"]["ARR_j_m"]["alarms"] == 0
    assert doc["isolation"][-1]["candidates"] == ["Ra", "La", "U"]
    assert "ARR_j_a_alarm" in out.read_text().splitlines()[0]


@pytest.mark.parametrize("argv, match", [
    (["residuals", "dc_motor", "--data", "nowhere.csv"], "--data nowhere.csv: file not found"),
    (["arr", "dc_motor", "--sensors", "i_a,x"], "no sensor 'x'"),
    (["sensors", "two_tank", "--budget", "9"], "budget must be between 1 and"),
    (["fsm", "dc_motor", "--plot", "f.txt"], "--plot f.txt: expected a file ending"),
])
def test_cli_bad_input_is_one_line_exit_2(capsys, argv, match):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert match in err and err.count("\n") == 1


def test_cli_sensors(capsys):
    doc = _json(capsys, ["sensors", "two_tank", "--budget", "1", "--format", "json"])
    assert doc["ranked"][0]["sensors"] == ["Df:v_2"] and doc["method"] == "exhaustive"
    if "emu_traction" in MODELS:
        assert main(["sensors", "emu_traction", "--budget", "1", "--top", "3"]) == 0
        assert "candidate positions" in capsys.readouterr().out
