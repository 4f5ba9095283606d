"""``prognosis rul`` through the real command line (subprocess) and in-process."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from prognosis.cli import main

ROOT = Path(__file__).resolve().parents[2]


def _write(path: Path, text: str) -> str:
    path.write_text(text)
    return str(path)


@pytest.fixture
def linear_csv(tmp_path):
    """theta = 1 + 0.01 t, sigma 0.003, t = 0..50: true RUL to 2.0 is 50 at t = 50."""
    rng = np.random.default_rng(0)
    t = np.arange(0.0, 51.0)
    v = 1.0 + 0.01 * t + 0.003 * rng.standard_normal(t.size)
    lines = ["t,value,sigma"] + [f"{a:g},{b:.6f},0.003" for a, b in zip(t, v, strict=True)]
    return _write(tmp_path / "est.csv", "\n".join(lines) + "\n")


def test_subprocess_json_contract(linear_csv):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = subprocess.run(
        [sys.executable, "-m", "prognosis", "rul", "--estimates", linear_csv, "--law",
         "linear", "--threshold", "2.0", "--within", "40", "60.0", "--within", "1e3",
         "--format", "json"], capture_output=True, text=True, env=env, check=False)
    assert out.returncode == 0, out.stderr
    doc = json.loads(out.stdout)
    assert set(doc) == {"median", "mean", "lo", "hi", "interval", "p_fail"}
    assert list(doc["p_fail"]) == ["40", "60.0", "1e3"]
    assert doc["interval"] == 0.9
    assert doc["lo"] < doc["median"] < doc["hi"]
    assert doc["median"] == pytest.approx(50.0, rel=0.05)
    assert doc["p_fail"]["40"] <= doc["p_fail"]["60.0"] <= doc["p_fail"]["1e3"] == 1.0


def test_subprocess_bad_input_is_one_line(tmp_path):
    bad = _write(tmp_path / "bad.csv", "t,value\n0,1\n1,oops\n")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = subprocess.run([sys.executable, "-m", "prognosis", "rul", "--estimates", bad,
                          "--law", "linear", "--threshold", "2"],
                         capture_output=True, text=True, env=env, check=False)
    assert out.returncode == 2
    assert out.stderr.count("\n") == 1 and "Traceback" not in out.stderr
    assert "row 3, column value: expected a number, found 'oops'" in out.stderr


def test_in_process_table_and_seed(linear_csv, capsys):
    args = ["rul", "--estimates", linear_csv, "--law", "linear", "--threshold", "2",
            "--filter", "particle", "--particles", "2000", "--seed", "4", "--within", "50"]
    assert main(args + ["--format", "json"]) == 0
    a = json.loads(capsys.readouterr().out)
    assert main(args + ["--format", "json"]) == 0
    assert json.loads(capsys.readouterr().out) == a
    assert main(args) == 0
    table = capsys.readouterr().out
    assert "median" in table and "p_fail(50)" in table


@pytest.mark.parametrize("law", ["exponential", "random-walk"])
def test_other_laws(linear_csv, capsys, law):
    assert main(["rul", "--estimates", linear_csv, "--law", law, "--threshold", "2",
                 "--format", "json", "--particles", "2000"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert 20 < doc["median"] < 80


def test_threshold_already_crossed_is_rul_zero(linear_csv, capsys):
    assert main(["rul", "--estimates", linear_csv, "--law", "linear", "--threshold", "1.2",
                 "--direction", "rising", "--within", "0", "--format", "json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["median"] == doc["mean"] == doc["lo"] == doc["hi"] == 0.0
    assert doc["p_fail"] == {"0": 1.0}


def test_falling_parameter(tmp_path, capsys):
    t = np.arange(0.0, 11.0)
    path = _write(tmp_path / "wear.csv", "t,value\n" + "".join(
        f"{a:g},{0.46 - 0.002 * a:.6f}\n" for a in t))
    assert main(["rul", "--estimates", path, "--law", "linear", "--threshold", "0.42",
                 "--format", "json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["median"] == pytest.approx(10.0, rel=1e-3)


def test_never_failing_is_null(tmp_path, capsys):
    path = _write(tmp_path / "flat.csv", "t,value\n0,1\n1,0.9\n2,0.8\n")
    assert main(["rul", "--estimates", path, "--law", "linear", "--threshold", "2",
                 "--direction", "rising", "--within", "5", "--format", "json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["median"] is None and doc["mean"] is None and doc["p_fail"]["5"] == 0.0


@pytest.mark.parametrize("text, message", [
    ("t,val\n0,1\n1,2\n", "no column 'value'"),
    ("time,value\n0,1\n1,2\n", "no column 't'"),
    ("", "empty file"),
    ("t,value\n0,1\n", "expected at least 2 rows of estimates, found 1"),
    ("t,value\n0,1\n0,2\n",
     "row 3, column t: expected strictly increasing times, found a duplicate"),
    ("t,value\n1,1\n0,2\n",
     "row 3, column t: expected strictly increasing times, found an earlier time"),
    ("t,value\n0,1\n1,inf\n", "row 3, column value: expected a finite number, found 'inf'"),
    ("t,value\n0,1\nx,2\n", "row 3, column t: expected a number, found 'x'"),
    ("t,value\n0,1\n1\n", "row 3, column value: expected a number, found ''"),
    ("t,value,sigma\n0,1,0.1\n1,2,0\n", "row 3, column sigma: expected a standard deviation > 0"),
    ("t,value\n0,-1\n1,2\n", "exponential law needs values of one sign"),
])
def test_bad_files(tmp_path, capsys, text, message):
    path = _write(tmp_path / "f.csv", text)
    law = "exponential" if "sign" in message else "linear"
    assert main(["rul", "--estimates", path, "--law", law, "--threshold", "5"]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1 and str(path) in err


@pytest.mark.parametrize("extra, message", [
    (["--interval", "1.5"], "--interval 1.5: expected a probability in (0, 1)"),
    (["--particles", "3"], "--particles 3: expected at least 100"),
    (["--within", "-1"], "--within -1: expected a finite horizon >= 0"),
    (["--within", "soon"], "--within 'soon': expected a number"),
    (["--threshold", "inf"], "--threshold inf: expected a finite number"),
    (["--rate-mean", "0.01"], "--rate-mean and --rate-sd: give both or neither"),
    (["--rate-mean", "0.01", "--rate-sd", "-1"], "--rate-sd -1: expected a finite number >= 0"),
    (["--diffusion", "0.1"], "--diffusion: only the random-walk law takes it"),
    (["--law", "cubic"], "invalid choice: 'cubic'"),
    (["--particles", "many"], "invalid int value: 'many'"),
])
def test_bad_options(linear_csv, capsys, extra, message):
    args = ["rul", "--estimates", linear_csv, "--law", "linear", "--threshold", "2", *extra]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


def test_missing_file(tmp_path, capsys):
    assert main(["rul", "--estimates", str(tmp_path / "none.csv"), "--law", "linear",
                 "--threshold", "2"]) == 2
    assert "no such file" in capsys.readouterr().err


def test_rate_prior_option(linear_csv, capsys):
    assert main(["rul", "--estimates", linear_csv, "--law", "linear", "--threshold", "2",
                 "--rate-mean", "0.01", "--rate-sd", "0.002", "--format", "json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["median"] == pytest.approx(50.0, rel=0.05)
