"""Execute the notebooks with small parameters and check what they conclude.

``notebooks/propagation_study.ipynb`` and ``notebooks/dissertation.ipynb`` are each run in
a fresh kernel (nbclient, the kernel of ipykernel that the ``test`` extra installs) with
``BG_PROGNOSIS_SMALL=1``. A probe cell appended to the in-memory copy prints the study's
key tables as JSON, so the test checks numbers the notebook computed, not its text: every
cell ran without error or warning output, the time-to-alarm table has one row per fault
and severity, and the wheel radius loss is seen by the residuals its fault-signature row
marks and not by the electrical relations that cannot contain the wheel radius. For the
dissertation notebook: the settling times and signs of the power-on transient, the
isolability classes with the seven sensors of the source and with the two added ones, and
component probabilities and paths from the network learned on its small campaign.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"
STUDY = NOTEBOOKS / "propagation_study.ipynb"

#: Printed by the probe cell, parsed by the test.
_PROBE = r'''
import json as _json
print("@@PROBE@@" + _json.dumps({
    "small": SMALL,
    "arrs": ARR,
    "signature": signature,
    "wheel_severities": WHEEL_SEVERITIES,
    "rotor_severities": ROTOR_SEVERITIES,
    "alarm_table": alarm_table.to_dict(orient="records"),
    "detection_rate": detection_rate.to_dict(orient="records"),
    "false_alarms": int(false_alarms),
    "paths": path_table[["fault", "ARR"]].to_dict(orient="records"),
    "dag": None if dag is None else sorted(map(list, dag.edges())),
    "deviation": {f"{f}|{s}": {k: float(v) for k, v in row.items()}
                  for (f, s), row in deviation_table.iterrows()},
}, default=float))
'''


@pytest.fixture(scope="module")
def study() -> dict:
    """Run the study once (small parameters) and return its probe output."""
    nb = nbformat.read(STUDY, as_version=4)
    nb.cells.append(nbformat.v4.new_code_cell(_PROBE))
    env_before = os.environ.get("BG_PROGNOSIS_SMALL")
    os.environ["BG_PROGNOSIS_SMALL"] = "1"  # inherited by the kernel process
    try:
        client = nbclient.NotebookClient(
            nb, timeout=600, kernel_name="python3",
            resources={"metadata": {"path": str(NOTEBOOKS)}})
        client.execute()
    finally:
        if env_before is None:
            os.environ.pop("BG_PROGNOSIS_SMALL", None)
        else:
            os.environ["BG_PROGNOSIS_SMALL"] = env_before
    streams = {"stdout": [], "stderr": []}
    for cell in nb.cells:
        for out in cell.get("outputs", ()):
            if out.get("output_type") == "stream":
                streams[out["name"]].append(out["text"])
    probe = [line for line in "".join(streams["stdout"]).splitlines()
             if line.startswith("@@PROBE@@")]
    assert len(probe) == 1, "the probe cell printed nothing"
    data = json.loads(probe[0].removeprefix("@@PROBE@@"))
    data["stderr"] = "".join(streams["stderr"])
    data["images"] = sum(1 for c in nb.cells for o in c.get("outputs", ())
                         if "image/png" in o.get("data", {}))
    return data


def _nan(x: float | None) -> bool:
    return x is None or (isinstance(x, float) and math.isnan(x))


def test_study_runs_small_without_warnings(study):
    assert study["small"] is True
    assert study["stderr"] == "", f"the notebook wrote to stderr:\n{study['stderr']}"
    # bond graph, FSM, DAG, 2 deviation figures, time to alarm, 2 residual trace figures
    assert study["images"] >= 7


def test_alarm_table_has_a_row_per_fault_and_severity(study):
    rows = {(r["fault"], r["severity"]) for r in study["alarm_table"]}
    want = ({("wheel.r", s) for s in study["wheel_severities"]}
            | {("motor.Rr", s) for s in study["rotor_severities"]})
    assert rows == want
    assert len(study["alarm_table"]) == len(want)
    for r in study["alarm_table"]:
        assert set(study["arrs"]) <= set(r)
        for a in study["arrs"]:
            assert _nan(r[a]) or r[a] >= 0.0, (r["fault"], r["severity"], a, r[a])


def test_thresholds_give_no_nominal_false_alarm(study):
    assert study["false_alarms"] == 0


def test_fsm_rows_of_the_two_faults_are_disjoint_and_match_the_causal_paths(study):
    wheel, rotor = set(study["signature"]["wheel.r"]), set(study["signature"]["motor.Rr"])
    assert wheel and rotor and not wheel & rotor
    # the wheel radius sits in the mechanical balances, never in the voltage checks
    assert not any(a.startswith("ARR_supply.") for a in wheel)
    reached = {(p["fault"], p["ARR"]) for p in study["paths"]}
    assert {("wheel.r", a) for a in wheel} <= reached
    assert {("motor.Rr", a) for a in rotor} <= reached


def test_wheel_radius_loss_raises_its_fsm_residuals_not_the_electrical_ones(study):
    marked = set(study["signature"]["wheel.r"])
    rotor = set(study["signature"]["motor.Rr"])
    # residuals with no wheel parameter and no mechanical signal at all
    electrical = [a for a in study["arrs"]
                  if a.startswith("ARR_supply.") or a.endswith(".n_c")]
    for r in study["alarm_table"]:
        if r["fault"] != "wheel.r":
            continue
        times = {a: r[a] for a in study["arrs"] if not _nan(r[a])}
        assert times, f"wheel.r {r['severity']}: no residual alarmed"
        first = min(times, key=times.get)
        assert first in marked, f"wheel.r {r['severity']}: first alarm {first} not in FSM row"
        assert all(_nan(r[a]) for a in electrical), r
    # at the smallest radius loss, the rotor-circuit relations stay quiet too
    smallest = min(study["wheel_severities"], key=abs)
    rate = next(d for d in study["detection_rate"]
                if d["fault"] == "wheel.r" and d["severity"] == smallest)
    assert all(rate[a] == 0.0 for a in rotor | set(electrical))
    assert max(rate[a] for a in marked) == 1.0


def test_rotor_resistance_rise_raises_no_mechanical_residual(study):
    mechanical = set(study["signature"]["wheel.r"])
    for r in study["alarm_table"]:
        if r["fault"] == "motor.Rr":
            assert all(_nan(r[a]) for a in mechanical), r


def test_physics_of_the_propagation(study):
    """Steady state after an abrupt fault, V/f supply (fixed stator frequency)."""
    for key, dev in study["deviation"].items():
        fault, sev = key.split("|")
        if fault == "wheel.r":
            # a smaller wheel at the same wheel speed: the train runs slower ...
            assert dev["v end"] < 0.0
            # ... and the contact shock is far larger than the steady change
            assert dev["F_t peak"] > 10 * abs(dev["F_t end"])
        else:
            # more rotor resistance needs more slip: every speed drops, by the gear ratio
            assert dev["w_m end"] < 0.0 and dev["w_w end"] < 0.0
            assert dev["w_m end"] / dev["w_w end"] == pytest.approx(6.0, rel=0.02)


def test_propagation_dag_links_wheel_to_its_variables(study):
    if study["dag"] is None:
        pytest.skip("prognosis.propagation not available")
    edges = {tuple(e) for e in study["dag"]}
    assert ("wheel", "F_t") in edges
    assert not any(u == "rotor" and v in {"T_mesh", "F_t", "w_c"} for u, v in edges)


DISSERTATION = NOTEBOOKS / "dissertation.ipynb"

_DISSERTATION_PROBE = r'''
import json as _json
print("@@PROBE@@" + _json.dumps({
    "small": SMALL,
    "settling": settling.to_dict(orient="records"),
    "classes7": classes7,
    "classes9": classes9,
    "posteriors": posterior_table.to_dict(orient="records"),
    "paths": path_table.to_dict(orient="records"),
    "residuals": residuals,
}, default=float))
'''


def _execute(path: Path, probe: str) -> dict:
    nb = nbformat.read(path, as_version=4)
    nb.cells.append(nbformat.v4.new_code_cell(probe))
    env_before = os.environ.get("BG_PROGNOSIS_SMALL")
    os.environ["BG_PROGNOSIS_SMALL"] = "1"
    try:
        nbclient.NotebookClient(nb, timeout=600, kernel_name="python3",
                                resources={"metadata": {"path": str(NOTEBOOKS)}}).execute()
    finally:
        if env_before is None:
            os.environ.pop("BG_PROGNOSIS_SMALL", None)
        else:
            os.environ["BG_PROGNOSIS_SMALL"] = env_before
    streams = {"stdout": [], "stderr": []}
    for cell in nb.cells:
        for out in cell.get("outputs", ()):
            if out.get("output_type") == "stream":
                streams[out["name"]].append(out["text"])
    probe_lines = [line for line in "".join(streams["stdout"]).splitlines()
                   if line.startswith("@@PROBE@@")]
    assert len(probe_lines) == 1, "the probe cell printed nothing"
    data = json.loads(probe_lines[0].removeprefix("@@PROBE@@"))
    data["stderr"] = "".join(streams["stderr"])
    data["images"] = sum(1 for c in nb.cells for o in c.get("outputs", ())
                         if "image/png" in o.get("data", {}))
    return data


@pytest.fixture(scope="module")
def dissertation() -> dict:
    """Run the dissertation notebook once (small parameters) and return its probe output."""
    return _execute(DISSERTATION, _DISSERTATION_PROBE)


def test_dissertation_runs_small_without_warnings(dissertation):
    assert dissertation["small"] is True
    assert dissertation["stderr"] == "", dissertation["stderr"]
    assert dissertation["images"] >= 2  # bond graph, figures 5.1-5.6


def test_dissertation_transient_settles_in_tens_of_seconds(dissertation):
    rows = {r["figure"].split()[0]: r for r in dissertation["settling"]}
    # the source: 46.02 s (shaft), 69.04 s (bogie), 70.12 s (wheel)
    assert 40.0 < rows["5.1"]["rebuild: settled at, s"] < 50.0
    assert 5.0 < rows["5.3"]["rebuild: settled at, s"] < 20.0
    assert 40.0 < rows["5.4"]["rebuild: settled at, s"] < 55.0
    # the printed equations start the torque upwards; the source's figure starts it negative
    assert rows["5.2"]["rebuild: first swing"] == "positive"


def test_dissertation_added_sensors_split_the_classes(dissertation):
    assert ["core", "stator"] in dissertation["classes7"]
    assert ["bearing", "gearbox", "wheel"] in dissertation["classes7"]
    assert ["stator"] in dissertation["classes9"] and ["rotor"] in dissertation["classes9"]
    assert ["wheel"] in dissertation["classes9"]


def test_dissertation_network_gives_probabilities_and_paths(dissertation):
    assert len(dissertation["residuals"]) == 7
    for row in dissertation["posteriors"]:
        for key, val in row.items():
            if key.startswith("P("):
                assert _nan(val) or 0.0 <= val <= 1.0, (row["fault"], key, val)
    for p in dissertation["paths"]:
        assert p["path"].split(" -> ")[-1] in dissertation["residuals"]
        assert 0.0 <= p["probability"] <= 1.0
