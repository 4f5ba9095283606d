"""Diagnosis of trains of EMU traction drives: the same ARRs and FSM as the reference.

The expected file ``data/traction_train_diagnosis.json`` holds, for trains of N = 2 and 4
drives built by ``benchmarks/bench_diagnosis.py`` (``traction_train_toml``), the diagnostic
bond graph's size and redundancy, the base ARR set (``ARRSet.to_dict``: names,
expressions, signatures, supports, observers, in order) and the fault- and
component-level fault signature matrices (``FaultSignatureMatrix.to_dict``).  It was
produced by :func:`snapshot` on the code before the diagnosis was made linear in the
number of drives (commit ``fa568db``), by running this module as a script::

    python tests/bg_core/test_scaling.py tests/bg_core/data/traction_train_diagnosis.json

so the test checks that the faster relation solving, ranking and signature code give
exactly what the reference algorithm gave, equation for equation.
"""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[2]
DATA = Path(__file__).with_name("data") / "traction_train_diagnosis.json"
SIZES = (2, 4)


def _train_toml(n: int) -> str:
    spec = importlib.util.spec_from_file_location(
        "bench_diagnosis", ROOT / "benchmarks" / "bench_diagnosis.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return str(mod.traction_train_toml(n))


def snapshot(n: int) -> dict[str, Any]:
    """The diagnosis of a train of ``n`` drives as a JSON-able document.

    Parameters
    ----------
    n : int
        Number of traction drives.

    Returns
    -------
    dict
        ``relations``, ``redundancy``, ``arrs`` (the ARR set's document), ``fsm`` and
        ``fsm_component``.
    """
    from bg_core.arr import derive_arrs
    from bg_core.dbg import diagnostic_bond_graph
    from bg_core.fsm import fault_signature_matrix
    from bg_core.io import loads_model

    bg = loads_model(_train_toml(n), name=f"traction_x{n}")
    dbg = diagnostic_bond_graph(bg)
    arrs = derive_arrs(dbg)
    fsm = fault_signature_matrix(arrs)
    return {"relations": len(dbg.relations), "redundancy": dbg.structural_redundancy,
            "arrs": arrs.to_dict(), "fsm": fsm.to_dict(),
            "fsm_component": fsm.by_component().to_dict()}


@pytest.fixture(scope="module")
def expected() -> dict[str, Any]:
    return dict(json.loads(DATA.read_text()))


@pytest.mark.parametrize("n", SIZES)
def test_train_diagnosis_matches_reference(n: int, expected: dict[str, Any]) -> None:
    got = json.loads(json.dumps(snapshot(n)))
    ref = expected[str(n)]
    assert got["relations"] == ref["relations"]
    assert got["redundancy"] == ref["redundancy"]
    assert [a["name"] for a in got["arrs"]["arrs"]] == [a["name"] for a in ref["arrs"]["arrs"]]
    for a, b in zip(got["arrs"]["arrs"], ref["arrs"]["arrs"], strict=True):
        assert a == b, a["name"]
    assert got["arrs"] == ref["arrs"]
    assert got["fsm"] == ref["fsm"]
    assert got["fsm_component"] == ref["fsm_component"]


if __name__ == "__main__":
    out = {str(n): snapshot(n) for n in SIZES}
    Path(sys.argv[1]).write_text(json.dumps(out, indent=1, sort_keys=True) + "\n")
