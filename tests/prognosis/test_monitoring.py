"""Tests of prognosis.monitoring: a sensor record through residuals, thresholds, alarms."""

from __future__ import annotations

import json

import pandas as pd
import pytest

from bg_core.examples import load_example
from bg_core.exceptions import DataError
from prognosis.cli import main
from prognosis.monitoring import (
    RecordResult,
    evaluate_record,
    read_record,
    read_thresholds,
    write_record_frame,
)
from tests.bg_core.test_arr import simulate_frame

FIXED = {"ARR_j_a": 0.1, "ARR_j_m": 0.1}


@pytest.fixture(scope="module")
def armature_fault():
    """DC motor with its armature resistance 2.0 instead of 1.52: only ARR_j_a sees it."""
    return simulate_frame("dc_motor", {"Ra": 2.0})


@pytest.fixture(scope="module")
def result(armature_fault):
    return evaluate_record(load_example("dc_motor"), armature_fault, thresholds=FIXED)


def test_an_armature_fault_alarms_its_arr_only(result, armature_fault):
    assert isinstance(result, RecordResult)
    assert result.model == "dc_motor" and result.threshold_method == "fixed"
    assert result.residuals == ("ARR_j_a", "ARR_j_m")
    assert result.samples == len(armature_fault)
    assert result.summary["ARR_j_a"]["alarms"] > 0
    assert result.summary["ARR_j_m"]["alarms"] == 0
    assert result.summary["ARR_j_a"]["threshold"] == 0.1
    # the armature ARR alone: Ra, La or the supply U (the FSM's candidates)
    assert result.final["candidates"] == ["Ra", "La", "U"]
    assert list(result.frame.columns[-2:]) == ["ARR_j_a_alarm", "ARR_j_m_alarm"]
    assert int(result.frame["ARR_j_a_alarm"].sum()) == result.summary["ARR_j_a"]["alarms"]


def test_adaptive_thresholds_grow_with_the_noise_margin(armature_fault):
    bg = load_example("dc_motor")
    low = evaluate_record(bg, armature_fault)
    high = evaluate_record(bg, armature_fault, noise=1.0)
    assert low.threshold_method == "adaptive"
    for name in low.residuals:
        assert high.summary[name]["threshold"] >= low.summary[name]["threshold"] + 1.0 - 1e-9
        assert high.summary[name]["alarms"] <= low.summary[name]["alarms"]


def test_persistence_only_removes_alarms(armature_fault, result):
    longer = evaluate_record(load_example("dc_motor"), armature_fault, thresholds=FIXED,
                             persistence=50)
    assert longer.summary["ARR_j_a"]["alarms"] < result.summary["ARR_j_a"]["alarms"]


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_written_frame_reads_back(result, tmp_path, suffix):
    path = write_record_frame(result, tmp_path / f"res{suffix}")
    back = pd.read_csv(path) if suffix == ".csv" else pd.read_parquet(path)
    assert list(back.columns) == list(result.frame.columns)
    assert back["ARR_j_a_alarm"].tolist() == result.frame["ARR_j_a_alarm"].tolist()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_bad_input_is_refused_with_its_name(armature_fault, tmp_path, result):
    bg = load_example("dc_motor")
    with pytest.raises(DataError, match=r"^thresholds: 'ARR_x' is not an ARR of 'dc_motor'"):
        evaluate_record(bg, armature_fault, thresholds={"ARR_x": 1.0})
    with pytest.raises(DataError, match="persistence 0"):
        evaluate_record(bg, armature_fault, persistence=0)
    with pytest.raises(DataError, match=r"res\.txt: expected a file ending in \.csv"):
        write_record_frame(result, tmp_path / "res.txt")
    with pytest.raises(DataError, match=r"^sensor record .*none\.csv: file not found$"):
        read_record(tmp_path / "none.csv")
    bad = tmp_path / "thr.json"
    bad.write_text(json.dumps({"ARR_j_a": "high"}))
    with pytest.raises(DataError, match=r"threshold of 'ARR_j_a' is not a number"):
        read_thresholds(bad)
    bad.write_text("[1, 2]")
    with pytest.raises(DataError, match=r"expected an object"):
        read_thresholds(bad)


def test_thresholds_files_json_and_csv_agree(tmp_path):
    j = tmp_path / "t.json"
    j.write_text(json.dumps(FIXED))
    c = tmp_path / "t.csv"
    c.write_text("name,threshold\nARR_j_a,0.1\nARR_j_m,0.1\n")
    assert read_thresholds(j) == read_thresholds(c) == FIXED


def test_the_cli_renders_the_library_result(capsys, armature_fault, result, tmp_path):
    record = tmp_path / "run.csv"
    armature_fault.to_csv(record, index=False)
    thr = tmp_path / "thr.json"
    thr.write_text(json.dumps(FIXED))
    assert main(["residuals", "dc_motor", "--data", str(record), "--thresholds", str(thr),
                 "--format", "json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    expected = json.loads(json.dumps({**result.to_dict(), "out": None}))
    assert doc["summary"].keys() == expected["summary"].keys()
    for name in expected["summary"]:
        assert doc["summary"][name]["alarms"] == expected["summary"][name]["alarms"]
    assert doc["isolation"] == expected["isolation"]
    assert doc["threshold_method"] == "fixed" and doc["out"] is None


def test_a_non_finite_residual_is_a_missing_alarm_never_a_zero(armature_fault, tmp_path):
    """A 1e308 sensor sample (finite, so accepted) overflows the residuals near it: their
    alarm is missing there, flagged in ``<ARR>_invalid``, and ``query --log`` leaves those
    residual nodes unobserved instead of reading "no alarm"."""
    record = armature_fault.copy()
    k = len(record) // 2
    record.loc[k, "i_a"] = 1e308  # the armature current sensor
    out = evaluate_record(load_example("dc_motor"), record, thresholds=FIXED)
    frame = out.frame
    flags = [c for c in frame.columns if c.endswith("_invalid")]
    assert flags, "the overflowed residual samples must be flagged"
    for flag in flags:
        name = flag[: -len("_invalid")]
        bad = frame[flag].to_numpy() == 1
        if bad.any():
            assert frame[f"{name}_alarm"][bad].isna().all()
            assert frame[f"{name}_alarm"][~bad].notna().all()
    path = tmp_path / "res.parquet"
    write_record_frame(out, path)
    from prognosis.cli._query import alarm_log_frame
    from prognosis.network import _demo_network

    back = pd.read_parquet(path)
    assert back[flags[0]].sum() > 0
    # the query reader drops the flags of network nodes and keeps missing evidence missing
    renamed = back.rename(columns={c: c.replace("ARR_j_a", "R1") for c in back.columns})
    log, _ = alarm_log_frame(_demo_network(), _write(renamed, tmp_path / "log.parquet"))
    assert "R1_invalid" not in log.columns
    assert log["R1"].isna().sum() == int(back["ARR_j_a_invalid"].sum())


def _write(frame, path):
    frame.to_parquet(path)
    return path
