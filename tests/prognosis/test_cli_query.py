"""``prognosis query`` and ``prognosis paths``: their JSON contract, answers
checked against brute-force enumeration, foreign BIF files, alarm logs and bad input."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pandas as pd
import pytest

from prognosis.cli import main

#: A network written by hand in BIF, as another tool would write it: no layer properties.
FOREIGN_BIF = """network unknown {
}
variable stator {
  type discrete [ 2 ] { ok, faulty };
}
variable rotor {
  type discrete [ 2 ] { ok, faulty };
}
variable R1 {
  type discrete [ 2 ] { 0, 1 };
}
variable R2 {
  type discrete [ 2 ] { 0, 1 };
}
probability ( stator ) {
  table 0.98, 0.02 ;
}
probability ( rotor ) {
  table 0.95, 0.05 ;
}
probability ( R1 | stator, rotor ) {
  (ok, ok) 0.97, 0.03;
  (ok, faulty) 0.2, 0.8;
  (faulty, ok) 0.1, 0.9;
  (faulty, faulty) 0.05, 0.95;
}
probability ( R2 | rotor ) {
  (ok) 0.96, 0.04;
  (faulty) 0.3, 0.7;
}
"""

P_S = {"ok": 0.98, "faulty": 0.02}
P_R = {"ok": 0.95, "faulty": 0.05}
P_R1 = {("ok", "ok"): 0.03, ("ok", "faulty"): 0.8, ("faulty", "ok"): 0.9,
        ("faulty", "faulty"): 0.95}
P_R2 = {"ok": 0.04, "faulty": 0.7}


def brute_force(r1: int, r2: int) -> dict[str, float]:
    """P(stator faulty | R1, R2) and P(rotor faulty | R1, R2) by enumerating the joint."""
    joint = {}
    for s, r in itertools.product(("ok", "faulty"), repeat=2):
        p1 = P_R1[(s, r)] if r1 else 1 - P_R1[(s, r)]
        p2 = P_R2[r] if r2 else 1 - P_R2[r]
        joint[(s, r)] = P_S[s] * P_R[r] * p1 * p2
    z = sum(joint.values())
    return {"stator": sum(v for (s, _), v in joint.items() if s == "faulty") / z,
            "rotor": sum(v for (_, r), v in joint.items() if r == "faulty") / z}


@pytest.fixture
def foreign(tmp_path):
    path = tmp_path / "foreign.bif"
    path.write_text(FOREIGN_BIF)
    return path


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize("engine", ["pyagrum", "pyagrum-ss", "pgmpy"])
@pytest.mark.parametrize(("r1", "r2"), [(0, 0), (1, 0), (0, 1), (1, 1)])
def test_query_json_matches_enumeration_on_a_foreign_bif(capsys, foreign, engine, r1, r2):
    code, out, err = run(capsys, "query", str(foreign), "-e", f"R1={r1}", "-e", f"R2={r2}",
                         "--engine", engine, "--format", "json")
    assert code == 0, err
    doc = json.loads(out)
    assert set(doc) == {"evidence", "posterior", "map"}
    assert doc["evidence"] == {"R1": str(r1), "R2": str(r2)}
    exact = brute_force(r1, r2)
    for comp in ("stator", "rotor"):
        assert doc["posterior"][comp]["faulty"] == pytest.approx(exact[comp], abs=1e-12)
        assert sum(doc["posterior"][comp].values()) == pytest.approx(1.0, abs=1e-12)
    assert set(doc["map"]) == {"stator", "rotor"}


def test_query_soft_evidence_equals_hard_evidence_at_the_limit(capsys, foreign):
    code, out, _ = run(capsys, "query", str(foreign), "--soft", "R1=0,1", "-e", "R2=0",
                       "--format", "json")
    assert code == 0
    doc = json.loads(out)
    assert doc["posterior"]["rotor"]["faulty"] == pytest.approx(brute_force(1, 0)["rotor"])


def test_query_table_and_csv_formats(capsys, foreign):
    code, out, _ = run(capsys, "query", str(foreign), "-e", "R1=1")
    assert code == 0 and out.splitlines()[0].split() == ["node", "state", "probability", "map"]
    code, out, _ = run(capsys, "query", str(foreign), "-e", "R1=1", "--format", "csv")
    frame = pd.read_csv(pd.io.common.StringIO(out))
    assert list(frame.columns) == ["node", "state", "probability", "map"]
    assert len(frame) == 4


def test_query_alarm_log_gives_one_row_per_log_row(capsys, foreign, tmp_path):
    log = pd.DataFrame({"time": [0.0, 1.0, 2.0, 3.0], "train": ["T1", "T1", "T2", "T2"],
                        "R1": [0, 1, 1, 1], "R2": [0, 0, 1, 1]})
    log.to_csv(tmp_path / "alarms.csv", index=False)
    out_file = tmp_path / "post.csv"
    code, _, err = run(capsys, "query", str(foreign), "--log", str(tmp_path / "alarms.csv"),
                       "--out", str(out_file))
    assert code == 0, err
    post = pd.read_csv(out_file)
    assert list(post["train"]) == ["T1", "T1", "T2", "T2"]
    expected = [brute_force(a, b)["rotor"] for a, b in zip(log["R1"], log["R2"], strict=True)]
    np.testing.assert_allclose(post["rotor"], expected, atol=1e-12)


def test_paths_ranks_the_propagation_paths(capsys, foreign):
    code, out, err = run(capsys, "paths", str(foreign), "-e", "R1=1", "-e", "R2=1",
                         "--top", "3", "--format", "json")
    assert code == 0, err
    doc = json.loads(out)
    paths = doc["paths"]
    assert [p["rank"] for p in paths] == [1, 2, 3]
    probs = [p["probability"] for p in paths]
    assert probs == sorted(probs, reverse=True)
    exact = brute_force(1, 1)
    # Two-layer network: a path's probability is its component's posterior.
    assert paths[0]["component"] == "rotor"
    assert paths[0]["probability"] == pytest.approx(exact["rotor"], abs=1e-12)


@pytest.mark.parametrize(("argv", "needle"), [
    (["query", "{net}", "-e", "R9=1"], "R9"),
    (["query", "{net}", "-e", "R1=2"], "'2'"),
    (["query", "{net}", "-e", "R1"], "NODE=STATE"),
    (["query", "{net}", "--soft", "R1=a,b"], "numbers"),
    (["query", "{net}", "--soft", "R1=-1,1"], ">= 0"),
    (["query", "{dir}/none.bif", "-e", "R1=1"], "none.bif"),
    (["query", "{net}", "--log", "{dir}/none.csv"], "none.csv"),
    (["query", "{net}", "--log", "{dir}/bad.csv"], "R7"),
    (["paths", "{net}", "-e", "R1=1", "--top", "0"], "--top"),
])
def test_bad_input_exits_2_with_one_line(capsys, foreign, tmp_path, argv, needle):
    pd.DataFrame({"time": [0.0], "R7": [1]}).to_csv(tmp_path / "bad.csv", index=False)
    argv = [a.format(net=foreign, dir=tmp_path) for a in argv]
    code, out, err = run(capsys, *argv)
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert needle in err


def test_query_refuses_a_10_mb_network_file_at_once(capsys, tmp_path):
    import time

    block = "variable R{i} {{\n  type discrete [ 2 ] {{ 0, 1 }};\n}}\n"
    lines = ["network big {\n}\n"]
    size, i = 0, 0
    while size < 10_000_000:
        text = block.format(i=i)
        lines.append(text)
        size += len(text)
        i += 1
    path = tmp_path / "big.bif"
    path.write_text("".join(lines))
    start = time.perf_counter()
    code, _, err = run(capsys, "query", str(path), "-e", "R1=1")
    assert time.perf_counter() - start < 60
    assert code == 2
    assert len(err.strip().splitlines()) == 1
    assert "big.bif" in err and "limit" in err and "MB" in err
