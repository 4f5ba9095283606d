"""Tests of prognosis.evaluator: calibration, alarms against the FSM, determinism, failures.

The FSM cross-check follows the definition of the fault signature matrix ("injecting fault
f moves exactly the residuals marked 1 in column f"; Samantaray & Ould Bouamama,
*Model-based Process Supervision*, Springer 2008, ch. 5): each fault at the top of its
severity range must be detected by a residual its FSM row marks, and must raise the
residuals it does not mark no more often than the nominal false-alarm rate allows.  Short
windows keep the file fast.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import networkx as nx
import numpy as np
import pandas as pd
import pytest

from bg_core.arr import derive_arrs
from bg_core.causality import assign_causality
from bg_core.equations import derive_state_equations
from bg_core.fsm import fault_signature_matrix
from bg_core.io import MODEL_DIR, load_model
from prognosis.campaign import (
    FaultInjection,
    FaultScenario,
    OperatingPoint,
    build_campaign,
    run_campaign,
    scenarios_frame,
)
from prognosis.campaign_spec import spec_for_model
from prognosis.catalogue import FaultCatalogue, FaultMode, load_catalogue
from prognosis.evaluator import (
    Calibration,
    ScenarioEvaluator,
    calibrate,
    default_campaign,
    training_table,
)
from prognosis.exceptions import CampaignError

DC = str(MODEL_DIR / "dc_motor.toml")
EMU = str(MODEL_DIR / "emu_traction.toml")
#: The traction drive's profiles, from its campaign specification.
PROFILES = spec_for_model(EMU).profiles
CATALOGUE = MODEL_DIR.parent / "faults" / "emu_traction.toml"
FALSE_ALARM = 0.02
#: Allowed alarm rate on a residual a fault does not mark (or on a nominal scenario):
#: the calibrated rate plus binomial slack for the small samples used here.
SLACK = 0.12

DC_FAULTS = FaultCatalogue((
    FaultMode("armature", "armature", "multiplicative", (0.05, 0.5), 1.0, parameter="Ra"),
    FaultMode("bearing", "bearing", "additive", (1e-4, 2e-3), 1.0, parameter="b"),
    FaultMode("current_drift", "sensor_i_a", "drift", (0.05, 1.0), 1.0, sensor="i_a"),
    FaultMode("speed_gain", "sensor_w", "gain", (0.01, 0.1), 1.0, sensor="w"),
))


@pytest.fixture(scope="module")
def dc_cal() -> Calibration:
    return calibrate(DC, n_nominal=48, seed=11, duration=1.0, n_points=501, settle=0.02,
                     false_alarm=FALSE_ALARM)


@pytest.fixture(scope="module")
def emu_cal() -> Calibration:
    return calibrate(EMU, operating_points=[OperatingPoint("acc", 1.0, "accelerating")],
                     n_nominal=32, seed=3, duration=0.3, n_points=301,
                     false_alarm=FALSE_ALARM)


def _fsm_rows(path: str) -> pd.DataFrame:
    bg = load_model(path)
    return fault_signature_matrix(derive_arrs(bg)).to_frame()


def _alarm_rates(frame: pd.DataFrame, residuals) -> pd.Series:
    return pd.Series({r: float(frame[f"{r}:alarm"].astype(bool).mean()) for r in residuals})


def _check_against_fsm(path, cal, catalogue, op, *, n=12, seed=5):
    """Every fault at its top severity: detected by a marked residual, unmarked ones quiet."""
    rows = _fsm_rows(path)
    ev = ScenarioEvaluator(path, cal)
    bad = []
    for f in catalogue.faults:
        inj = FaultInjection(f.name, f.component, f.kind, f.severity[1], 0.0,
                             parameter=f.parameter, sensor=f.sensor)
        camp = build_campaign(load_model(path).parameters, cal.sensors,
                              FaultCatalogue((f,)), n_monte_carlo=n, severities_per_fault=1,
                              seed=seed, operating_points=[op], sensor_noise=cal.sensor_noise,
                              include_nominal=False)
        scen = [FaultScenario(s.id, (inj,), s.overrides, s.sensor_noise, s.operating_point,
                              s.monte_carlo, s.seed) for s in camp.scenarios]
        out = ev(scen)
        assert (out["status"] == "ok").all(), out["message"].tolist()
        rates = _alarm_rates(out, cal.residuals)
        marked = rows.loc[f.target, list(cal.residuals)].astype(bool)
        if rates[marked].max() < 0.8:
            bad.append(f"{f.name}: best marked residual alarms in {rates[marked].max():.2f}")
        # one alarm in a small sample is within the false-alarm budget
        loud = rates[~marked & (rates > max(SLACK, 1.5 / n))]
        if len(loud):
            bad.append(f"{f.name}: unmarked residuals alarm: {loud.round(2).to_dict()}")
    assert not bad, bad


def test_nominal_false_alarm_rate_dc_motor(dc_cal):
    camp, ev = default_campaign(DC, DC_FAULTS, n_monte_carlo=64, seed=99, calibration=dc_cal)
    nominal = [s for s in camp.scenarios if not s.faults]
    out = ev(nominal)
    assert (out["status"] == "ok").all()
    rates = _alarm_rates(out, dc_cal.residuals)
    assert (rates <= FALSE_ALARM + SLACK).all(), rates.to_dict()
    states = out[[f"{v}:state" for v in dc_cal.outputs]]
    assert states.isin(["low", "normal", "high"]).all().all()


def test_faults_at_top_severity_follow_fsm_dc_motor(dc_cal):
    _check_against_fsm(DC, dc_cal, DC_FAULTS, OperatingPoint())


def test_faults_at_top_severity_follow_fsm_emu(emu_cal):
    cat = load_catalogue(CATALOGUE)
    strong = FaultCatalogue(tuple(f for f in cat.faults if f.name in (
        "bearing_lubrication", "motor_speed_gain", "train_speed_gain", "wheel_speed_drift",
        "phase_current_gain")))
    _check_against_fsm(EMU, emu_cal, strong, OperatingPoint("acc", 1.0, "accelerating"), n=8)


def test_emu_nominal_quiet_and_load_parameter(emu_cal):
    bg = load_model(EMU)
    eqs = derive_state_equations(bg, assign_causality(bg))
    names = [p.name for p in eqs.params]
    # the wheel's normal load is substituted by car.M_c*car.g_n, so the override carries it
    assert "wheel.N" not in names and "car.M_c" in names
    assert emu_cal.load_parameter == "car.M_c"
    camp = build_campaign(bg.parameters, emu_cal.sensors, FaultCatalogue((
        FaultMode("w", "wheel", "multiplicative", (-0.03, -0.01), 1.0, parameter="wheel.r"),)),
        n_monte_carlo=24, severities_per_fault=1, seed=21, sensor_noise=emu_cal.sensor_noise,
        operating_points=[OperatingPoint("acc", 1.0, "accelerating")])
    out = ScenarioEvaluator(EMU, emu_cal)([s for s in camp.scenarios if not s.faults])
    rates = _alarm_rates(out, emu_cal.residuals)
    assert (rates <= FALSE_ALARM + SLACK).all(), rates.to_dict()


def test_same_seed_same_results_whatever_chunks_and_workers(dc_cal, tmp_path):
    camp, ev = default_campaign(DC, DC_FAULTS, n_monte_carlo=2, severities_per_fault=2, seed=4,
                                calibration=dc_cal)
    a = run_campaign(camp, ev, tmp_path / "a", chunk_size=5, workers=0, progress=False,
                     evaluator=ev.record())
    b = run_campaign(camp, ev, tmp_path / "b", chunk_size=8, workers=2, progress=False,
                     evaluator=ev.record())
    assert a.n_ok == len(camp.scenarios)
    pd.testing.assert_frame_equal(a.frame, b.frame)
    stored = json.loads((tmp_path / "a" / "campaign.json").read_text())
    assert Calibration.from_dict(stored["evaluator"]["calibration"]) == dc_cal


def test_failed_scenario_is_recorded_and_the_others_are_unchanged(dc_cal):
    ev = ScenarioEvaluator(DC, dc_cal)
    noise = dict(dc_cal.sensor_noise)
    good = [FaultScenario(i, (), {"Ra": 1.52 * (1 + 0.01 * i)}, noise, OperatingPoint(), 0, i)
            for i in range(3)]
    bad_override = FaultScenario(10, (), {"Ra": math.nan}, noise, OperatingPoint(), 0, 10)
    bad_fault = FaultScenario(11, (FaultInjection("x", "armature", "additive", math.inf, 0.1,
                                                  parameter="Ra"),), {}, noise,
                              OperatingPoint(), 0, 11)
    alone = ev(good)
    mixed = ev([good[0], bad_override, good[1], bad_fault, good[2]])
    by_id = mixed.set_index("scenario_id")
    assert by_id.loc[10, "status"] == "failed" and "Ra" in by_id.loc[10, "message"]
    assert by_id.loc[11, "status"] == "failed" and "Ra" in by_id.loc[11, "message"]
    assert math.isnan(by_id.loc[10, "ARR_j_a:peak"]) and not by_id.loc[10, "ARR_j_a:alarm"]
    pd.testing.assert_frame_equal(by_id.loc[[0, 1, 2]].reset_index(),
                                  alone.set_index("scenario_id").reset_index())


def test_calibration_json_round_trip(dc_cal, emu_cal):
    for cal in (dc_cal, emu_cal):
        text = json.dumps(cal.to_dict(), allow_nan=False, sort_keys=True)
        assert Calibration.from_dict(json.loads(text)) == cal
        json.dumps(ScenarioEvaluator(EMU, cal).record(), allow_nan=False)
    th = emu_cal.thresholds["accelerating"]
    assert set(th) == set(emu_cal.residuals) and all(v > 0 for v in th.values())


def test_drift_staircase_and_onset_after_window_start(dc_cal):
    """A parameter drift reaches the drift law's value; alarms come after the onset."""
    ev = ScenarioEvaluator(DC, dc_cal)
    noise = dict(dc_cal.sensor_noise)
    f = FaultInjection("ra", "armature", "drift", 5.0, 0.4, parameter="Ra")
    out = ev([FaultScenario(0, (f,), {}, noise, OperatingPoint(), 0, 1)]).iloc[0]
    assert bool(out["ARR_j_a:alarm"]) and out["ARR_j_a:time_to_alarm"] > 0.0
    assert out["ARR_j_a:time_to_alarm"] < dc_cal.duration - 0.4
    assert not bool(out["ARR_j_m:alarm"])
    # the same drift ending before it is large enough is not seen
    weak = FaultInjection("ra", "armature", "drift", 0.01, 0.4, parameter="Ra")
    out = ev([FaultScenario(0, (weak,), {}, noise, OperatingPoint(), 0, 1)]).iloc[0]
    assert not bool(out["ARR_j_a:alarm"])


def test_training_table_small_structure():
    g = nx.DiGraph()
    g.add_nodes_from(["stator", "rotor"], layer="component")
    g.add_node("T_e", layer="variable")
    g.add_node("R1", layer="residual")
    g.add_edges_from([("stator", "T_e"), ("rotor", "T_e"), ("T_e", "R1")])
    frame = pd.DataFrame({
        "status": ["ok", "ok", "failed", "ok"],
        "component": ["stator", None, "rotor", "rotor"],
        "partner_component": [None, None, None, "stator"],
        "T_e:state": ["high", "normal", None, "low"],
        "R1:alarm": pd.array([True, False, pd.NA, True], dtype="boolean"),
    })
    table = training_table(frame, g)
    assert table.to_dict("list") == {
        "stator": ["faulty", "ok", "faulty"],
        "rotor": ["ok", "ok", "faulty"],
        "T_e": ["high", "normal", "low"],
        "R1": ["1", "0", "1"],
    }
    g.add_node("w_c", layer="variable")
    with pytest.raises(CampaignError, match="no column 'w_c:state'"):
        training_table(frame, g)


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: calibrate(DC, operating_points=[OperatingPoint("x", 1.0, "uphill")]),
         "profile 'uphill' is unknown"),
        (lambda: calibrate("/nonexistent/model.toml"), "model file not found"),
        (lambda: calibrate(DC, operating_points=[OperatingPoint("h", 1.5, "nominal")],
                           n_nominal=2), "no load parameter"),
        (lambda: calibrate(DC, false_alarm=1.5), "false_alarm must be in"),
    ],
)
def test_bad_input_one_line_errors(call, match):
    with pytest.raises(CampaignError, match=match) as info:
        call()
    assert "\n" not in str(info.value)


def test_uncalibrated_profile_is_a_clear_error(dc_cal):
    ev = ScenarioEvaluator(DC, dc_cal)
    s = FaultScenario(0, (), {}, {}, OperatingPoint("c", 1.0, "cruise"), 0, 1)
    with pytest.raises(CampaignError, match="profile 'cruise' is not calibrated"):
        ev([s])
    assert "cruise" in PROFILES


def test_chunk_output_columns_and_labels(dc_cal):
    camp, ev = default_campaign(DC, DC_FAULTS, n_monte_carlo=1, severities_per_fault=1,
                                seed=2, calibration=dc_cal)
    out = ev(list(camp.scenarios))
    assert list(out.columns) == ev.columns()
    labels = scenarios_frame(camp.scenarios)
    assert list(out["scenario_id"]) == list(labels["scenario_id"])
    assert np.isfinite(out["ARR_j_a:peak"]).all()


def test_warm_forkserver_workers_give_the_rows_of_spawned_workers(dc_cal, tmp_path,
                                                                  monkeypatch):
    """Workers forked from a forkserver that set the model up once (``preload_models``,
    the default start) store exactly the rows of freshly spawned workers."""
    from prognosis.campaign import PRELOAD_ENV, warm_up_workers

    monkeypatch.delenv(PRELOAD_ENV, raising=False)  # restored after the test

    camp, ev = default_campaign(DC, DC_FAULTS, n_monte_carlo=2, severities_per_fault=2, seed=8,
                                calibration=dc_cal)
    assert ev.preload_models == (str(Path(DC).resolve()),)
    assert warm_up_workers(list(ev.preload_models))
    assert str(Path(DC).resolve()) in os.environ[PRELOAD_ENV].split(os.pathsep)
    spawned = run_campaign(camp, ev, tmp_path / "s", chunk_size=4, workers=2, progress=False,
                           evaluator=ev.record(), mp_context="spawn")
    warm = run_campaign(camp, ev, tmp_path / "w", chunk_size=4, workers=2, progress=False,
                        evaluator=ev.record(), mp_context="auto")
    assert warm.n_ok == len(camp.scenarios)
    pd.testing.assert_frame_equal(warm.frame, spawned.frame, check_exact=True)


def test_primed_start_states_equal_the_one_by_one_reference_runs():
    """prime_start_states runs the start-ups of several loads as lanes of one batch in
    threads; the states equal those of separate reference runs (same tolerances), and a
    second call finds them cached."""
    from bg_core.batch import simulate_batch
    from prognosis._model_setup import REFERENCE_ATOL as _REFERENCE_ATOL
    from prognosis._model_setup import REFERENCE_RTOL as _REFERENCE_RTOL
    from prognosis._model_setup import model_setup as _setup
    from prognosis.evaluator import prime_start_states

    short = {"nominal": 0.0, "early": 1.5, "later": 2.0}
    ops = [OperatingPoint("a", 1.0, "early"), OperatingPoint("b", 1.2, "early"),
           OperatingPoint("c", 0.8, "later")]
    assert prime_start_states(EMU, ops, profiles=short) == 4  # (1.5: 1.0, 1.2), (2.0: 0.8, 1.0)
    assert prime_start_states(EMU, ops, profiles=short) == 0
    setup = _setup(EMU)
    k = setup.param_names.index("car.M_c")
    for t0, lf in [(1.5, 1.2), (2.0, 0.8)]:
        p = np.array(setup.nominal, dtype=float)
        p[k] *= lf
        one = simulate_batch(setup.kernel, p[None, :], t0, n_points=2, rtol=_REFERENCE_RTOL,
                             atol=_REFERENCE_ATOL, workers=1, max_steps=50_000_000)
        got = np.asarray(setup.references[("x0", t0, lf, "car.M_c")].x0)
        np.testing.assert_allclose(got, one.x[0, -1], rtol=1e-9, atol=1e-9)
