"""The analyst's and planner's command line end to end on the DC motor (Isermann,
*Fault-Diagnosis Applications*, Springer 2011, sec. 6.1): ``campaign`` -> ``learn`` ->
``query``/``paths`` -> ``report``, the held-out campaign, ``run``, resume, and bad input
(exit 2, one line, nothing written)."""

from __future__ import annotations

import json
import textwrap
from html.parser import HTMLParser
from pathlib import Path

import pandas as pd
import pytest

from prognosis.campaign import load_campaign_results
from prognosis.cli import main
from prognosis.network import load_network

#: Armature-resistance and bearing faults of the DC motor, and a speed-sensor drift.
FAULTS = textwrap.dedent("""
    [catalogue]
    name = "dc_motor"
    horizon_hours = 8760

    [faults.armature_resistance]
    component = "armature"
    parameter = "Ra"
    kind = "multiplicative"
    severity = [0.5, 1.5]
    failure_rate = 20.0

    [faults.bearing_friction]
    component = "bearing"
    parameter = "b"
    kind = "additive"
    severity = [2e-3, 6e-3]
    failure_rate = 30.0

    [faults.speed_sensor]
    sensor = "w"
    kind = "drift"
    severity = [20.0, 60.0]
    failure_rate = 10.0
""")


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    """A small training campaign, its network and a held-out campaign (built once)."""
    root = tmp_path_factory.mktemp("dc_study")
    faults = root / "faults.toml"
    faults.write_text(FAULTS)
    train, test, net = root / "train", root / "test", root / "net.bif"
    assert main(["campaign", "dc_motor", "--faults", str(faults), "--out", str(train),
                 "--scenarios", "120", "--workers", "0", "--seed", "3",
                 "--no-progress"]) == 0
    assert main(["campaign", "dc_motor", "--faults", str(faults), "--out", str(test),
                 "--scenarios", "60", "--workers", "0", "--seed", "4", "--held-out",
                 "--calibration", str(train), "--no-progress"]) == 0
    assert main(["learn", str(train), "--out", str(net)]) == 0
    return {"root": root, "faults": faults, "train": train, "test": test, "net": net}


def test_campaign_stores_every_scenario_with_the_contract_columns(study):
    res = load_campaign_results(study["train"])
    assert res.complete and res.n_failed == 0
    arrs = ["ARR_j_a", "ARR_j_m"]
    for r in arrs:
        for col in ("alarm", "time_to_alarm", "peak", "rms"):
            assert f"{r}:{col}" in res.frame.columns
    # The evaluator record names the model and carries the thresholds.
    assert res.evaluator["model"] == "dc_motor" and "calibration" in res.evaluator
    # A big bearing-friction rise is seen by ARR_j_m = Psi*i - J*dw/dt - b*w - TL, which
    # holds b, and not by ARR_j_a = U - Ra*i - La*di/dt - Psi*w, which does not
    # (Isermann 2011, sec. 6.1); beyond the calibrated 1 % false-alarm rate.
    big = res.frame[(res.frame["fault"] == "bearing_friction")
                    & (res.frame["severity"] == 6e-3)]
    assert len(big) and big["ARR_j_m:alarm"].all()
    assert big["ARR_j_a:alarm"].mean() <= 0.1


def test_held_out_campaign_uses_the_training_thresholds_and_new_severities(study):
    train = load_campaign_results(study["train"])
    test = load_campaign_results(study["test"])
    assert test.evaluator["calibration"] == train.evaluator["calibration"]
    sev_train = set(train.frame.loc[train.frame["fault"] == "armature_resistance",
                                    "severity"].round(9))
    sev_test = set(test.frame.loc[test.frame["fault"] == "armature_resistance",
                                  "severity"].round(9))
    assert sev_train == {0.5, 1.0, 1.5} and sev_test == {0.75, 1.25}


def test_learned_network_answers_queries_with_the_priors_of_the_catalogue(capsys, study):
    net = load_network(study["net"])
    assert set(net.components) == {"armature", "bearing", "sensor_w"}
    # Priors are the failure rates over the catalogue's horizon, not campaign frequencies.
    p = net.cpd("armature").column()["faulty"]
    assert p == pytest.approx(1 - pytest.importorskip("math").exp(-20e-6 * 8760), rel=1e-9)
    # ARR_j_m alone: the bearing (b is in ARR_j_m only); the speed-sensor drift would
    # also move ARR_j_a through Psi*w, the armature fault barely shows at no load.
    code, out, err = run(capsys, "query", study["net"], "-e", "ARR_j_a=0", "-e", "ARR_j_m=1",
                         "--format", "json")
    assert code == 0, err
    doc = json.loads(out)
    post = {c: doc["posterior"][c]["faulty"] for c in net.components}
    assert max(post, key=post.get) == "bearing"
    code, out, err = run(capsys, "paths", study["net"], "-e", "ARR_j_a=0", "-e", "ARR_j_m=1",
                         "--top", "2", "--format", "json")
    assert code == 0, err
    assert json.loads(out)["paths"][0]["component"] == "bearing"


class _Images(HTMLParser):
    def __init__(self):
        super().__init__()
        self.src = []

    def handle_starttag(self, tag, attrs):
        if tag == "img":
            self.src.append(dict(attrs)["src"])


def test_report_with_accuracy_section(capsys, study):
    out = study["root"] / "report"
    code, text, err = run(capsys, "report", study["train"], "--out", out, "--test",
                          study["test"], "--network", study["net"])
    assert code == 0, err
    assert "held-out accuracy: top-1" in text
    html = (out / "index.html").read_text()
    parser = _Images()
    parser.feed(html)
    assert parser.src and all((out / s).is_file() for s in parser.src)
    assert (out / "README.md").is_file() and list((out / "tables").glob("*.csv"))


def test_campaign_resumes_without_recomputing(capsys, study, tmp_path):
    out = tmp_path / "again"
    argv = ["campaign", "dc_motor", "--faults", study["faults"], "--out", out,
            "--scenarios", "30", "--workers", "0", "--seed", "3", "--no-progress"]
    assert run(capsys, *argv)[0] == 0
    before = {p.name: p.stat().st_mtime_ns for p in (out / "parts").glob("part-*.parquet")}
    assert before, "the campaign's parts live in DIR/parts"
    code, text, _ = run(capsys, *argv)
    assert code == 0 and "0 failed" in text
    after = {p.name: p.stat().st_mtime_ns for p in (out / "parts").glob("part-*.parquet")}
    assert after == before


def test_run_does_the_whole_job_on_a_small_model(capsys, study, tmp_path):
    out = tmp_path / "job"
    code, text, err = run(capsys, "run", "dc_motor", "--faults", study["faults"], "--out",
                          out, "--scenarios", "60", "--workers", "0", "--no-progress")
    assert code == 0, err
    assert "component probabilities" in text and "top propagation paths" in text
    summary = json.loads((out / "summary.json").read_text())
    assert summary["model"] == "dc_motor"
    assert set(summary["example"]["posterior_faulty"]) == {"armature", "bearing", "sensor_w"}
    assert (out / "index.html").is_file() and (out / "network.bif").is_file()
    assert (out / "network.xmlbif").is_file()
    assert 0.0 <= summary["accuracy"]["top1"] <= 1.0


@pytest.mark.parametrize(("argv", "needle"), [
    (["campaign", "dc_motor", "--faults", "{dir}/none.toml", "--out", "{dir}/c"], "none.toml"),
    (["campaign", "no_model", "--faults", "{faults}", "--out", "{dir}/c"], "no_model"),
    (["campaign", "dc_motor", "--faults", "{faults}", "--out", "{dir}/c", "--scenarios",
      "0"], "--scenarios"),
    (["campaign", "dc_motor", "--faults", "{faults}", "--out", "{dir}/c", "--held-out"],
     "--calibration"),
    (["campaign", "dc_motor", "--faults", "{faults}", "--out", "{dir}/c", "--workers", "1",
      "--scheduler", "tcp://127.0.0.1:1"], "--scheduler"),
    (["learn", "{dir}/none", "--out", "{dir}/n.bif"], "none"),
    (["learn", "{train}", "--out", "{dir}/n.txt"], ".bif"),
    (["report", "{train}", "--out", "{dir}/r", "--network", "{dir}/none.bif"], "none.bif"),
    (["run", "dc_motor", "--faults", "{dir}/none.toml", "--out", "{dir}/r"], "none.toml"),
    (["run", "--scenarios", "3", "--out", "{dir}/r"], "--scenarios"),
])
def test_bad_input_exits_2_with_one_line_and_writes_nothing(capsys, study, tmp_path, argv,
                                                           needle):
    argv = [a.format(dir=tmp_path, faults=study["faults"], train=study["train"]) for a in argv]
    code, _, err = run(capsys, *argv)
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert needle in err
    assert not (tmp_path / "c").exists() and not (tmp_path / "r").exists()


def test_a_foreign_catalogue_error_names_the_file(capsys, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[faults.x]\ncomponent = "armature"\nparameter = "Rq"\nkind = '
                   '"multiplicative"\nseverity = [0.1, 0.2]\nfailure_rate = 1\n')
    code, _, err = run(capsys, "campaign", "dc_motor", "--faults", bad, "--out",
                       tmp_path / "c", "--workers", "0")
    assert code == 2 and "Rq" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "c").exists()
    _ = pd, Path


def test_a_sensor_record_goes_through_residuals_to_posteriors(capsys, study, tmp_path):
    """The planner's chain on recorded data: a simulated sensor record with a bearing
    fault -> ``prognosis residuals --out`` (residuals and alarms over time) -> ``prognosis
    query --log`` on the learned network, which reads that file as it is and blames the
    bearing once ARR_j_m alarms."""
    from bg_core.io import MODEL_DIR

    record, res, post = tmp_path / "rec.csv", tmp_path / "res.csv", tmp_path / "post.csv"
    faulty = tmp_path / "dc_bearing.toml"
    faulty.write_text((MODEL_DIR / "dc_motor.toml").read_text().replace(
        'b   = { value = 0.36e-3,', 'b   = { value = 6.36e-3,'))
    assert run(capsys, "simulate", faulty, "--t-end", "1", "--out", record)[0] == 0
    code, _, err = run(capsys, "residuals", "dc_motor", "--data", record, "--thresholds",
                       _thresholds(study, tmp_path), "--persistence", "3", "--out", res)
    assert code == 0, err
    code, _, err = run(capsys, "query", study["net"], "--log", res, "--out", post)
    assert code == 0, err
    table = pd.read_csv(post)
    frame = pd.read_csv(res)
    assert len(table) == len(frame) and list(table["t"]) == list(frame["t"])
    late = table[frame["ARR_j_m_alarm"].astype(bool) & ~frame["ARR_j_a_alarm"].astype(bool)]
    assert len(late) and (late["bearing"] > late["armature"]).all()


def _thresholds(study, tmp_path):
    """The training campaign's thresholds as a residuals --thresholds file."""
    cal = load_campaign_results(study["train"]).evaluator["calibration"]
    path = tmp_path / "thr.json"
    path.write_text(json.dumps(dict(cal["thresholds"]["nominal"])))
    return path
