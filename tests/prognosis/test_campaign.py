"""Tests of prognosis.campaign: scenarios, seeds, execution, storage, resume."""

from __future__ import annotations

import json
import os
import pickle
import re
import signal
import socket
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from bg_core.types import Parameter
from prognosis.campaign import (
    LABEL_COLUMNS,
    Campaign,
    FaultInjection,
    FaultScenario,
    OperatingPoint,
    build_campaign,
    campaign_from_spec,
    load_campaign,
    load_campaign_results,
    run_campaign,
    scenarios_frame,
)
from prognosis.catalogue import catalogue_from_dict
from prognosis.exceptions import CampaignError, CatalogueError
from tests.prognosis._toy_evaluator import FAILING_EVERY, ToyEvaluator, toy_evaluate

CATALOGUE = catalogue_from_dict(
    {
        "catalogue": {"horizon_hours": 8760.0},
        "faults": {
            "stator_winding": {
                "component": "stator",
                "parameter": "motor.Rs",
                "kind": "multiplicative",
                "severity": [0.05, 0.5],
                "failure_rate": 2.0,
            },
            "bearing_wear": {
                "component": "bearing",
                "parameter": "motor.b",
                "kind": "drift",
                "severity": [0.01, 0.1],
                "failure_rate": 4.0,
            },
            "speed_bias": {
                "sensor": "w_m",
                "kind": "bias",
                "severity": [-1.0, 1.0],
                "failure_rate": 1.0,
            },
        },
    }
)
PARAMETERS = {
    "motor.Rs": Parameter("motor.Rs", 1.52, "ohm", "stator", 0.02),
    "motor.b": Parameter("motor.b", 3.6e-4, "N*m*s", "bearing", 0.1),
    "motor.J": Parameter("motor.J", 1.92e-3, "kg*m^2", "rotor", None),
    "gear.k": Parameter("gear.k", 2.0e6, "N*m/rad", "gearbox", 0.05),
}
SENSORS = ("i_s", "w_m")
N_SCENARIOS = 2 * (2 + 3 * 2 * 2)  # two operating points x (nominal + 3 faults x 2 levels) x 2 MC


def make_campaign(seed: int = 11, parameters=PARAMETERS, **kwargs) -> Campaign:
    options = dict(
        n_monte_carlo=2,
        severities_per_fault=2,
        operating_points=(OperatingPoint(), OperatingPoint("half_load", 0.5, "ramp")),
        sensor_noise={"w_m": 0.01},
        seed=seed,
    )
    options.update(kwargs)
    return build_campaign(parameters, SENSORS, CATALOGUE, **options)


@pytest.fixture(scope="module")
def campaign() -> Campaign:
    return make_campaign()


@pytest.fixture(scope="module")
def reference(campaign, tmp_path_factory):
    """The serial, single-process run every other run must reproduce."""
    out = tmp_path_factory.mktemp("reference")
    return run_campaign(campaign, toy_evaluate, out, chunk_size=5, workers=0, progress=False)


def part_names(out: Path) -> list[str]:
    parts = out / "parts"
    if not parts.is_dir():
        return []
    return sorted(p.name for p in parts.iterdir() if p.name.startswith("part-"))


def assert_same_results(a: pd.DataFrame, b: pd.DataFrame) -> None:
    pd.testing.assert_frame_equal(a, b, check_exact=True)


# --------------------------------------------------------------------------- scenarios


def test_grid_layout_ids_and_labels(campaign):
    s = campaign.scenarios
    assert len(s) == N_SCENARIOS == campaign.spec["n_scenarios"]
    assert [x.id for x in s] == list(range(N_SCENARIOS))
    # nominal first, then faults by name, levels, Monte Carlo; operating points outermost
    head = [(x.fault, x.severity, x.monte_carlo, x.operating_point.name) for x in s[:8]]
    assert head == [
        (None, None, 0, "nominal"),
        (None, None, 1, "nominal"),
        ("bearing_wear", 0.01, 0, "nominal"),
        ("bearing_wear", 0.01, 1, "nominal"),
        ("bearing_wear", 0.1, 0, "nominal"),
        ("bearing_wear", 0.1, 1, "nominal"),
        ("speed_bias", -1.0, 0, "nominal"),
        ("speed_bias", -1.0, 1, "nominal"),
    ]
    assert s[N_SCENARIOS // 2].operating_point == OperatingPoint("half_load", 0.5, "ramp")
    bias = s[6]
    assert bias.component == "sensor_w_m" and bias.kind == "bias" and bias.onset == 0.0
    assert bias.faults[0].sensor == "w_m" and bias.faults[0].parameter is None
    assert dict(bias.sensor_noise) == {"i_s": 0.0, "w_m": 0.01}
    assert s[0].faults == () and s[0].partner is None
    frame = scenarios_frame(s)
    assert tuple(frame.columns) == LABEL_COLUMNS
    assert frame["fault"].isna().sum() == 4 and frame["severity"].isna().sum() == 4


def test_severity_levels_span_the_range_and_single_level_is_the_midpoint():
    c = make_campaign(severities_per_fault=3, n_monte_carlo=1, operating_points=(OperatingPoint(),))
    levels = [x.severity for x in c.scenarios if x.fault == "stator_winding"]
    assert levels == pytest.approx([0.05, 0.275, 0.5])
    c = make_campaign(severities_per_fault=1, n_monte_carlo=1, operating_points=(OperatingPoint(),))
    assert [x.severity for x in c.scenarios if x.fault == "speed_bias"] == [0.0]


def test_nominal_scenarios_can_outnumber_a_fault_cell():
    """The nominal rows teach the network its false-alarm rates, so a campaign may hold
    more of them per operating point than of any fault cell; the spec rebuilds it."""
    ops = (OperatingPoint("a", 1.0, "p"), OperatingPoint("b", 0.5, "p"))
    c = make_campaign(n_monte_carlo=2, severities_per_fault=2, operating_points=ops,
                      nominal_monte_carlo=7)
    nominal = [x for x in c.scenarios if x.fault is None]
    assert len(nominal) == 2 * 7
    assert sorted({x.monte_carlo for x in nominal}) == list(range(7))
    assert len(c.scenarios) == 2 * (7 + 3 * 2 * 2)
    assert [x.id for x in c.scenarios] == list(range(len(c.scenarios)))
    assert campaign_from_spec(json.loads(c.spec_json())) == c
    old = json.loads(c.spec_json())
    del old["nominal_monte_carlo"]  # a spec written before the option: n_monte_carlo
    assert sum(x.fault is None for x in campaign_from_spec(old).scenarios) == 2 * 2


def test_double_faults_and_onsets():
    c = make_campaign(
        double_faults=True,
        onset=(0.5, 2.0),
        n_monte_carlo=1,
        operating_points=(OperatingPoint(),),
        include_nominal=False,
    )
    singles = [x for x in c.scenarios if x.partner is None]
    doubles = [x for x in c.scenarios if x.partner is not None]
    assert len(singles) == 3 * 2 * 2  # faults x levels x onsets
    assert {(x.fault, x.partner.fault) for x in doubles} == {
        ("bearing_wear", "speed_bias"),
        ("bearing_wear", "stator_winding"),
        ("speed_bias", "stator_winding"),
    }
    assert len(doubles) == 3 * 2 * 2
    for x in doubles:  # same level of each range, same onset
        assert x.partner.onset == x.onset
        lo = CATALOGUE.fault(x.fault).severity
        lo2 = CATALOGUE.fault(x.partner.fault).severity
        assert (x.severity == lo[0]) == (x.partner.severity == lo2[0])
    explicit = make_campaign(double_faults=[("stator_winding", "bearing_wear")], n_monte_carlo=1)
    pairs = {(x.fault, x.partner.fault) for x in explicit.scenarios if x.partner is not None}
    assert pairs == {("bearing_wear", "stator_winding")}
    row = scenarios_frame(doubles[:1]).iloc[0]
    assert row["partner_fault"] == doubles[0].partner.fault
    assert row["partner_target"] == doubles[0].partner.target


def test_same_seed_same_scenarios_other_seed_other_draws(campaign):
    again = make_campaign()
    assert again == campaign and hash(again) == hash(campaign)
    other = make_campaign(seed=12)
    assert [x.overrides for x in other.scenarios] != [x.overrides for x in campaign.scenarios]
    assert [x.seed for x in other.scenarios] != [x.seed for x in campaign.scenarios]
    assert len({x.seed for x in campaign.scenarios}) == N_SCENARIOS


def test_scenario_streams_are_spawned_by_index(campaign):
    """Scenario i's draws come from SeedSequence(seed).spawn(n)[i]: child 0 for the
    parameter draws (in name order), child 1 for the simulator seed."""
    children = np.random.SeedSequence(11).spawn(N_SCENARIOS)
    drawn = ["gear.k", "motor.Rs", "motor.b"]  # sorted names of toleranced parameters
    for i in (0, 7, N_SCENARIOS - 1):
        draws, sim = children[i].spawn(2)
        u = np.random.default_rng(draws).uniform(-1.0, 1.0, size=3)
        tol = np.array([PARAMETERS[n].tolerance for n in drawn])
        expected = {
            n: PARAMETERS[n].value * (1 + du * t) for n, du, t in zip(drawn, u, tol, strict=True)
        }
        assert dict(campaign.scenarios[i].overrides) == expected
        assert campaign.scenarios[i].seed == int(sim.generate_state(1, np.uint64)[0] >> 1)


def test_draws_respect_tolerances(campaign):
    for x in campaign.scenarios:
        assert set(x.overrides) == {"gear.k", "motor.Rs", "motor.b"}  # motor.J has none
        for name, value in x.overrides.items():
            p = PARAMETERS[name]
            assert abs(value / p.value - 1.0) <= p.tolerance


def test_spec_is_json_and_rebuilds_the_campaign(campaign, tmp_path):
    spec = json.loads(campaign.spec_json(indent=2))
    assert spec["seed"] == 11 and spec["tolerance_draw"] == "uniform"
    assert spec["catalogue"]["faults"]["speed_bias"]["sensor"] == "w_m"
    assert spec["parameters"]["motor.J"] == {
        "value": 1.92e-3,
        "tolerance": None,
        "unit": "kg*m^2",
        "component": "rotor",
    }
    assert campaign_from_spec(spec) == campaign
    run_campaign(campaign, toy_evaluate, tmp_path, chunk_size=50, workers=0, progress=False)
    assert load_campaign(tmp_path) == campaign


def test_fault_injection_semantics():
    t = np.array([0.0, 1.0, 3.0])
    cases = [
        ("multiplicative", {"parameter": "p"}, [2.0, 2.5, 2.5]),
        ("additive", {"parameter": "p"}, [2.0, 2.25, 2.25]),
        ("drift", {"parameter": "p"}, [2.0, 2.0, 3.0]),  # 2 * (1 + 0.25 * (3 - 1))
        ("bias", {"sensor": "s"}, [2.0, 2.25, 2.25]),
        ("gain", {"sensor": "s"}, [2.0, 2.5, 2.5]),
        ("drift", {"sensor": "s"}, [2.0, 2.0, 2.5]),  # 2 + 0.25 * (3 - 1)
    ]
    for kind, target, expected in cases:
        f = FaultInjection("f", "c", kind, 0.25, 1.0, **target)
        np.testing.assert_allclose(f.apply(2.0, t), expected, err_msg=kind)
        assert f.apply(2.0, 0.5) == 2.0 and f.apply(2.0, 3.0) == expected[2]


def test_scenario_is_a_hashable_value():
    a = FaultScenario(0, (), {"p": 1.0}, {"s": 0.1}, OperatingPoint(), 0, 5)
    b = FaultScenario(0, (), {"p": 1.0}, {"s": 0.1}, OperatingPoint(), 0, 5)
    assert a == b and hash(a) == hash(b)
    with pytest.raises(TypeError):
        a.overrides["p"] = 2.0  # type: ignore[index]


def test_campaign_scenarios_pickle_and_compare_by_value(campaign):
    s = campaign.scenarios[9]
    back = pickle.loads(pickle.dumps(s))
    assert back == s and hash(back) == hash(s)
    as_dict = FaultScenario(
        s.id, s.faults, dict(s.overrides), s.sensor_noise, s.operating_point, s.monte_carlo, s.seed
    )
    assert as_dict == s and hash(as_dict) == hash(s)
    assert isinstance(s.overrides["motor.Rs"], float)
    with pytest.raises(TypeError):
        s.overrides["motor.Rs"] = 2.0  # type: ignore[index]


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"n_monte_carlo": 0}, CampaignError, r"n_monte_carlo must be a positive integer, found 0"),
        ({"severities_per_fault": 1.5}, CampaignError, r"severities_per_fault must be a positive"),
        ({"seed": -1}, CampaignError, r"seed must be an integer >= 0, found -1"),
        ({"seed": None}, CampaignError, r"seed must be an integer >= 0, found None"),
        ({"onset": -0.5}, CampaignError, r"onset must be a finite number >= 0, found -0\.5"),
        ({"onset": ()}, CampaignError, r"onset must hold at least one time"),
        ({"sensor_noise": {"v": 1.0}}, CampaignError, r"sensor_noise names unknown sensor 'v'"),
        ({"sensor_noise": {"w_m": -1.0}}, CampaignError, r"sensor_noise\['w_m'\] must be a finite"),
        (
            {"double_faults": [("speed_bias", "nope")]},
            CampaignError,
            r"double_faults item \['speed_bias', 'nope'\]: the catalogue has no fault 'nope'",
        ),
        (
            {"double_faults": [("speed_bias", "speed_bias")]},
            CampaignError,
            r"expected two different fault names",
        ),
        ({"double_faults": [("a", "b", "c")]}, CampaignError, r"expected two different"),
        ({"operating_points": ()}, CampaignError, r"operating_points must be a non-empty"),
        (
            {"operating_points": (OperatingPoint(), OperatingPoint())},
            CampaignError,
            r"operating point names must be unique",
        ),
    ],
)
def test_build_campaign_error_table(kwargs, error, match):
    with pytest.raises(error, match=match):
        make_campaign(**kwargs)


def test_build_campaign_checks_catalogue_and_tolerances():
    with pytest.raises(CatalogueError, match=r"\[faults\.speed_bias\] key 'sensor'"):
        build_campaign(
            PARAMETERS, ["i_s"], CATALOGUE, n_monte_carlo=1, severities_per_fault=1, seed=0
        )
    bad = dict(PARAMETERS, **{"gear.k": Parameter("gear.k", 2.0e6, tolerance=1.5)})
    with pytest.raises(CampaignError, match=r"parameter 'gear\.k': tolerance must be in \[0, 1\)"):
        build_campaign(bad, SENSORS, CATALOGUE, n_monte_carlo=1, severities_per_fault=1, seed=0)
    with pytest.raises(CampaignError, match=r"load_factor must be a finite number"):
        OperatingPoint("x", float("nan"))


# --------------------------------------------------------------------------- execution


def test_serial_run_layout_and_results(campaign, reference):
    out = reference.out_dir
    assert part_names(out) == [f"part-{i:05d}.parquet" for i in range(6)]  # 28 / 5 -> 6 parts
    assert sorted(p.name for p in out.iterdir()) == ["campaign.json", "parts"]
    assert sorted(p.name for p in (out / "parts").iterdir()) == part_names(out)
    record = json.loads((out / "campaign.json").read_text())
    assert record["spec"] == json.loads(campaign.spec_json())
    assert record["spec"]["seed"] == 11 and record["evaluator"] == {}
    frame = reference.frame
    assert list(frame["scenario_id"]) == list(range(N_SCENARIOS))
    assert tuple(frame.columns[: len(LABEL_COLUMNS)]) == LABEL_COLUMNS
    assert list(frame.columns[len(LABEL_COLUMNS) :]) == [
        "status",
        "message",
        "r1_alarm",
        "r1_peak",
        "r1_rms",
        "noise_draw",
    ]
    failing = [i for i in range(N_SCENARIOS) if i % FAILING_EVERY == 3]
    assert reference.n_failed == len(failing) and reference.n_ok == N_SCENARIOS - len(failing)
    assert reference.complete and reference.missing == ()
    bad = frame[frame["status"] != "ok"]
    assert list(bad["scenario_id"]) == failing
    assert set(bad["status"]) == {"diverged"}
    assert bad["message"].str.startswith("toy: step size underflow").all()
    assert (
        bad["r1_peak"].isna().all() and frame.loc[frame["status"] == "ok", "r1_peak"].notna().all()
    )
    # labels agree with the scenarios, and values with a direct evaluation
    pd.testing.assert_frame_equal(frame[list(LABEL_COLUMNS)], scenarios_frame(campaign.scenarios))
    direct = toy_evaluate(campaign.scenarios).sort_values("scenario_id").reset_index(drop=True)
    np.testing.assert_array_equal(frame["noise_draw"], direct["noise_draw"])


def test_same_seed_gives_identical_results_other_seed_differs(campaign, reference, tmp_path):
    again = run_campaign(
        make_campaign(), toy_evaluate, tmp_path / "a", chunk_size=5, workers=0, progress=False
    )
    assert_same_results(again.frame, reference.frame)
    other = run_campaign(
        make_campaign(seed=12),
        toy_evaluate,
        tmp_path / "b",
        chunk_size=5,
        workers=0,
        progress=False,
    )
    assert not other.frame["r1_peak"].equals(reference.frame["r1_peak"])


def test_chunk_sizes_and_worker_processes_give_identical_results(campaign, reference, tmp_path):
    one = run_campaign(
        campaign, toy_evaluate, tmp_path / "w1", chunk_size=50, workers=1, progress=False
    )
    two = run_campaign(
        campaign, ToyEvaluator(), tmp_path / "w2", chunk_size=3, workers=2, progress=True
    )
    serial = run_campaign(
        campaign, toy_evaluate, tmp_path / "s", chunk_size=1, workers=0, progress=False
    )
    assert len(part_names(tmp_path / "w1")) == 1 and len(part_names(tmp_path / "w2")) == 10
    for result in (one, two, serial):
        assert_same_results(result.frame, reference.frame)


def test_a_raising_chunk_is_recorded_and_the_rest_go_on(campaign, reference, tmp_path):
    result = run_campaign(
        campaign,
        ToyEvaluator(raise_on=frozenset({7})),
        tmp_path,
        chunk_size=5,
        workers=0,
        progress=False,
    )
    frame = result.frame
    in_chunk = frame["scenario_id"].between(5, 9)
    assert (frame.loc[in_chunk, "status"] == "failed").all()
    assert (
        frame.loc[in_chunk, "message"]
        == "RuntimeError: toy solver blew up in chunk starting at 5 second line"
    ).all()
    assert frame.loc[in_chunk, "r1_peak"].isna().all()
    assert_same_results(
        frame[~in_chunk].reset_index(drop=True), reference.frame[~in_chunk].reset_index(drop=True)
    )
    assert result.n_failed == 5 + sum(
        1 for i in range(N_SCENARIOS) if i % FAILING_EVERY == 3 and not 5 <= i <= 9
    )


@pytest.mark.parametrize(
    ("bad", "match"),
    [
        (
            "missing",
            r"evaluate_chunk returned \d rows for \d scenarios \(scenario_id \d+ missing\)",
        ),
        ("extra", r"evaluate_chunk returned scenario_id 10000, which is not in the chunk"),
        ("list", r"evaluate_chunk returned list, expected a pandas DataFrame"),
        ("reserved", r"evaluate_chunk returned column 'fault', which is a scenario label column"),
    ],
)
def test_malformed_evaluator_output_fails_the_chunk_only(campaign, tmp_path, bad, match):
    result = run_campaign(
        campaign, ToyEvaluator(bad_output=bad), tmp_path, chunk_size=5, workers=0, progress=False
    )
    assert result.complete and result.n_failed == N_SCENARIOS
    assert result.frame["message"].str.fullmatch(match).all()


# --------------------------------------------------------------------------- storage, resume


def test_rerun_of_a_finished_campaign_evaluates_nothing(campaign, reference, tmp_path):
    out = tmp_path / "c"
    run_campaign(campaign, toy_evaluate, out, chunk_size=5, workers=0, progress=False)
    log = tmp_path / "log"
    log.mkdir()
    again = run_campaign(
        campaign, ToyEvaluator(log=str(log)), out, chunk_size=5, workers=0, progress=False
    )
    assert list(log.iterdir()) == []
    assert_same_results(again.frame, reference.frame)


def test_resume_evaluates_only_missing_scenarios_with_any_chunk_size(campaign, reference, tmp_path):
    out = tmp_path / "c"
    run_campaign(campaign, toy_evaluate, out, chunk_size=5, workers=0, progress=False)
    (out / "parts" / "part-00001.parquet").unlink()  # scenarios 5..9
    (out / "parts" / "part-00003.parquet").unlink()  # scenarios 15..19
    partial = load_campaign_results(out)
    assert partial.missing == (*range(5, 10), *range(15, 20)) and not partial.complete
    log = tmp_path / "log"
    log.mkdir()
    result = run_campaign(
        campaign, ToyEvaluator(log=str(log)), out, chunk_size=4, workers=0, progress=False
    )
    # the ten missing scenarios, in id order, in chunks of 4: 5-8, 9+15-17, 18-19
    assert sorted(p.name for p in log.iterdir()) == ["call-00005-4", "call-00009-4", "call-00018-2"]
    assert part_names(out) == [f"part-{i:05d}.parquet" for i in (0, 2, 4, 5, 6, 7, 8)]
    assert_same_results(result.frame, reference.frame)


def test_resume_after_a_worker_process_dies(campaign, reference, tmp_path):
    out = tmp_path / "c"
    with pytest.raises(
        CampaignError,
        match=r"a local worker process died .* run the campaign "
        r"again to resume",
    ):
        run_campaign(
            campaign,
            ToyEvaluator(exit_on=frozenset({N_SCENARIOS - 1})),
            out,
            chunk_size=3,
            workers=2,
            progress=False,
        )
    stored = load_campaign_results(out)
    assert 0 < len(stored.frame) < N_SCENARIOS  # the last chunk, at least, was lost
    assert stored.frame["scenario_id"].is_unique
    assert not [p for p in out.iterdir() if p.name.startswith(".")]
    for part in part_names(out):  # every stored part is a whole chunk
        assert pq.read_table(out / "parts" / part).num_rows == 3
    result = run_campaign(campaign, toy_evaluate, out, chunk_size=3, workers=0, progress=False)
    assert_same_results(result.frame, reference.frame)


KILLED_RUN = """
import json, sys
from pathlib import Path
from tests.prognosis._toy_evaluator import ToyEvaluator
from prognosis.campaign import campaign_from_spec, run_campaign
spec = json.loads(Path(sys.argv[1]).read_text())
run_campaign(campaign_from_spec(spec), ToyEvaluator(sleep=0.15), sys.argv[2], chunk_size=2,
             workers=0, progress=False)
"""


def test_resume_after_the_campaign_process_is_killed(campaign, reference, tmp_path):
    """SIGKILL the running campaign; parts are whole, leftovers are cleaned, resume is exact."""
    root = Path(__file__).resolve().parents[2]
    env = dict(os.environ, PYTHONPATH=str(root))
    spec_file = tmp_path / "spec.json"
    spec_file.write_text(campaign.spec_json())
    out = tmp_path / "c"
    proc = subprocess.Popen(
        [sys.executable, "-c", textwrap.dedent(KILLED_RUN), str(spec_file), str(out)], env=env
    )
    try:
        deadline = time.monotonic() + 30.0
        while (len(part_names(out)) if out.exists() else 0) < 3:
            assert proc.poll() is None, "the campaign ended before it could be killed"
            assert time.monotonic() < deadline, "the campaign wrote no parts"
            time.sleep(0.02)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    assert (out / ".campaign.lock").exists()  # the killed run could not clean up
    # a crash in the middle of a write leaves a temporary file: simulate one
    (out / ".tmp-part-00099.parquet.12345.deadbeef").write_bytes(b"PAR1 half a chunk")
    stored = load_campaign_results(out)
    assert 3 <= len(stored.frame) < N_SCENARIOS and stored.frame["scenario_id"].is_unique
    assert len(stored.frame) == 2 * len(part_names(out))
    result = run_campaign(campaign, toy_evaluate, out, chunk_size=2, workers=0, progress=False)
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # tmp and stale lock gone
    assert_same_results(result.frame, reference.frame)


def test_a_different_spec_in_an_existing_directory(campaign, reference, tmp_path):
    out = tmp_path / "c"
    run_campaign(campaign, toy_evaluate, out, chunk_size=50, workers=0, progress=False)
    other = make_campaign(seed=12)
    with pytest.raises(
        CampaignError,
        match=r"campaign\.json: holds a different campaign "
        r"\(spec\.seed is 11 there, 12 here\); use another "
        r"out_dir or overwrite=True",
    ):
        run_campaign(other, toy_evaluate, out, workers=0, progress=False)
    with pytest.raises(CampaignError, match=r"\(evaluator\.t_end is <absent> there, 5\.0 here\)"):
        run_campaign(
            campaign, toy_evaluate, out, workers=0, progress=False, evaluator={"t_end": 5.0}
        )
    looser = dict(PARAMETERS, **{"motor.Rs": Parameter("motor.Rs", 1.52, "ohm", "stator", 0.03)})
    with pytest.raises(
        CampaignError,
        match=r"\(spec\.parameters\.motor\.Rs\.tolerance is 0\.02 there, 0\.03 here\)",
    ):
        run_campaign(make_campaign(parameters=looser), toy_evaluate, out, workers=0, progress=False)
    (out / "notes.txt").write_text("kept")
    replaced = run_campaign(
        other, toy_evaluate, out, chunk_size=50, workers=0, progress=False, overwrite=True
    )
    assert replaced.spec["seed"] == 12 and replaced.complete
    assert (out / "notes.txt").read_text() == "kept"  # only the campaign's own files go


def test_overwrite_replaces_only_a_different_campaign(campaign, reference, tmp_path):
    """overwrite=True (prognosis run uses it) must not throw away the stored parts of the
    same campaign: a rerun resumes and evaluates nothing."""
    out = tmp_path / "c"
    run_campaign(campaign, toy_evaluate, out, chunk_size=50, workers=0, progress=False)
    before = {p.name: p.stat().st_mtime_ns for p in (out / "parts").glob("part-*.parquet")}
    calls = []

    def counting(chunk):
        calls.append(len(chunk))
        return toy_evaluate(chunk)

    again = run_campaign(campaign, counting, out, chunk_size=50, workers=0, progress=False,
                         overwrite=True)
    assert calls == [] and again.complete
    after = {p.name: p.stat().st_mtime_ns for p in (out / "parts").glob("part-*.parquet")}
    assert after == before and before
    assert_same_results(again.frame, reference.frame)


def test_directory_that_is_not_a_campaign(campaign, tmp_path):
    (tmp_path / "data.csv").write_text("x")
    with pytest.raises(CampaignError, match=r"directory holds 'data\.csv' but no campaign\.json"):
        run_campaign(campaign, toy_evaluate, tmp_path, workers=0, progress=False)
    with pytest.raises(CampaignError, match=r"data\.csv: cannot create the campaign directory"):
        run_campaign(campaign, toy_evaluate, tmp_path / "data.csv", workers=0, progress=False)


def test_duplicated_or_foreign_rows_are_detected(campaign, tmp_path):
    out = tmp_path / "c"
    run_campaign(campaign, toy_evaluate, out, chunk_size=5, workers=0, progress=False)
    parts = out / "parts"
    (parts / "part-00009.parquet").write_bytes((parts / "part-00002.parquet").read_bytes())
    with pytest.raises(
        CampaignError,
        match=r"part-00009\.parquet: scenario_id 10 is also stored "
        r"in part-00002\.parquet",
    ):
        load_campaign_results(out)
    with pytest.raises(CampaignError, match=r"is also stored in"):
        run_campaign(campaign, toy_evaluate, out, chunk_size=5, workers=0, progress=False)


HOLD_LOCK = """
import sys
from pathlib import Path
from prognosis._campaign_store import CampaignLock
with CampaignLock(Path(sys.argv[1])):
    print("held", flush=True)
    sys.stdin.read()
"""


def test_a_live_lock_refuses_a_second_run_and_a_stale_one_is_taken_over(campaign, tmp_path):
    """The lock is an flock held by a live process; the lock file's content never decides."""
    out = tmp_path / "c"
    out.mkdir()
    root = Path(__file__).resolve().parents[2]
    holder = subprocess.Popen(
        [sys.executable, "-c", HOLD_LOCK, str(out)], stdin=subprocess.PIPE,
        stdout=subprocess.PIPE, text=True, env=dict(os.environ, PYTHONPATH=str(root)),
    )
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(
            CampaignError,
            match=rf"^campaign {re.escape(str(out))} is being written by pid {holder.pid} on "
            rf"{re.escape(socket.gethostname())}; ",
        ):
            run_campaign(campaign, toy_evaluate, out, workers=0, progress=False)
    finally:
        holder.communicate("")
    assert not (out / ".campaign.lock").exists()  # the holder removed it on leaving
    lock = out / ".campaign.lock"
    # a lock file nobody holds is stale, whatever it says: this live process, or nothing
    for content in (json.dumps({"pid": os.getpid(), "host": socket.gethostname()}), ""):
        lock.write_text(content)
        assert run_campaign(campaign, toy_evaluate, out, workers=0, progress=False).complete
        assert not lock.exists()


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"chunk_size": 0}, r"chunk_size must be a positive integer, found 0"),
        ({"workers": -1}, r"workers must be None or an integer >= 0, found -1"),
        ({"workers": 2, "scheduler": "tcp://127.0.0.1:1"}, r"give workers \(2\) or scheduler"),
        ({"mp_context": "fork"},
         r"mp_context must be 'auto', 'spawn' or 'forkserver', found 'fork'"),
        ({"evaluator": {"f": object()}}, r"evaluator must be JSON-able"),
    ],
)
def test_run_campaign_option_errors(campaign, tmp_path, kwargs, match):
    with pytest.raises(CampaignError, match=match):
        run_campaign(campaign, toy_evaluate, tmp_path, progress=False, **kwargs)


def test_unpicklable_evaluator_is_refused_before_work_starts(campaign, tmp_path):
    with pytest.raises(CampaignError, match=r"cannot be pickled for worker processes"):
        run_campaign(campaign, lambda chunk: chunk, tmp_path / "c", workers=1, progress=False)
    assert not (tmp_path / "c").exists()
