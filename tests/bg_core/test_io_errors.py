"""Bad model input: every case gives a typed exception with a one-line message naming the
culprit, and the CLI exits with code 2 and one line on stderr, without a traceback."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

from bg_core.causality import assign_causality
from bg_core.exceptions import (
    BondError,
    CausalityConflictError,
    ElementError,
    ExpressionError,
    ModelFileError,
    PortError,
)
from bg_core.io import load_model, loads_model

GOOD = textwrap.dedent("""
    bonds = ["U -> j", "j -> R", "j -> L"]
    [parameters]
    Rv = 1.0
    Lv = 0.1
    [inputs]
    U = "1"
    [elements]
    U = { type = "Se", effort = "U" }
    j = { type = "1" }
    R = { type = "R", r = "Rv" }
    L = { type = "I", i = "Lv" }
""")

CASES = [
    ("input 'known' not a boolean", GOOD.replace('U = "1"\n', 'U = { expr = "1", known = "no" }\n'),
     ModelFileError, r"input 'U': key 'known': expected true or false, found 'no'"),
    ("malformed TOML", "bonds = [\"U -> j\"\n[elements", ModelFileError, r"malformed TOML"),
    ("unknown element type", GOOD.replace('type = "R"', 'type = "Q"'), ModelFileError,
     r"element 'R': unknown type 'Q'"),
    ("unknown name in a bond", GOOD.replace('"j -> L"', '"j -> X"'), BondError,
     r"unknown element 'X'"),
    ("dangling port", GOOD.replace(', "j -> L"', ""), PortError,
     r"element 'L' \(I\): one-port is not connected \(dangling port\)"),
    ("junction with one bond",
     GOOD.replace('"j -> L"]', '"j -> L", "j2 -> R2"]').replace(
         '[elements]', '[elements]\nj2 = { type = "0" }\nR2 = { type = "R", r = "Rv" }'),
     ElementError, r"junction 'j2' \(0\): has 1 bond; a junction needs at least 2"),
    ("duplicate names (TOML keys)", GOOD + 'R = { type = "R", r = "Rv" }\n', ModelFileError,
     r"malformed TOML"),
    ("duplicate bond name", GOOD.replace('"j -> R", "j -> L"', '"x: j -> R", "x: j -> L"'),
     BondError, r"bond 'x': duplicate bond name"),
    ("parameter that is not a number", GOOD.replace("Rv = 1.0", 'Rv = "one"'),
     ModelFileError, r"parameter 'Rv': expected a number or a table, found 'one'"),
    ("parameter value not a number", GOOD.replace("Rv = 1.0", 'Rv = { value = "x" }'),
     ModelFileError, r"parameter 'Rv': 'value' must be a number, found 'x'"),
    ("expression with an unknown symbol", GOOD.replace('r = "Rv"', 'r = "Rx*2"'),
     ExpressionError, r"element 'R', key 'r': unknown name 'Rx'"),
    ("expression that imports", GOOD.replace('r = "Rv"', "r = \"__import__('os').getcwd()\""),
     ExpressionError, r"__import__\('os'\).getcwd. is not an allowed function"),
    ("expression that calls an attribute", GOOD.replace('r = "Rv"', 'r = "Rv.real()"'),
     ExpressionError, r"is not an allowed function"),
    ("expression with a lambda", GOOD.replace('"1"', '"(lambda: 1)()"'), ExpressionError,
     r"not an allowed function|Lambda is not allowed"),
    ("expression with a subscript", GOOD.replace('r = "Rv"', 'r = "Rv[0]"'), ExpressionError,
     r"Subscript is not allowed"),
    ("huge exponent", GOOD.replace('r = "Rv"', 'r = "Rv**99999999"'), ExpressionError,
     r"exponent"),
    ("unknown top-level key", GOOD + "[extras]\nx = 1\n", ModelFileError,
     r"unknown top-level key 'extras'"),
    ("unknown element key", GOOD.replace('r = "Rv"', 'r = "Rv", colour = "red"'),
     ModelFileError, r"type R has no key 'colour'"),
    ("bond without arrow", GOOD.replace('"j -> R"', '"j R"'), ModelFileError,
     r"expected \"A -> B\""),
    ("sensor on the wrong junction", GOOD + '[sensors]\nv = { type = "De", at = "j" }\n',
     ElementError, r"sensor 'v': a De measures a common effort, so it goes on a 0-junction"),
    ("ambiguous two-port",
     GOOD.replace('"j -> L"]', '"j -> L", "j -> K", "U2 -> K"]').replace(
         "[elements]", '[elements]\nK = { type = "TF", n = 2 }\nU2 = { type = "Se", effort = 1 }'),
     PortError, r"both bonds point into it"),
]


@pytest.mark.parametrize("label,text,exc,match", CASES, ids=[c[0] for c in CASES])
def test_bad_model_raises_typed_error(label, text, exc, match):
    with pytest.raises(exc, match=match) as info:
        loads_model(text, name="bad.toml")
    msg = str(info.value)
    assert "\n" not in msg.strip()
    assert msg.startswith("bad.toml")


def test_two_effort_sources_on_a_zero_junction():
    """Two Se on one 0-junction is a causal conflict naming the junction and both bonds."""
    bg = loads_model(textwrap.dedent("""
        bonds = ["E1 -> j", "E2 -> j", "j -> R"]
        [elements]
        E1 = { type = "Se", effort = 1 }
        E2 = { type = "Se", effort = 2 }
        j = { type = "0" }
        R = { type = "R", r = 1 }
    """))
    with pytest.raises(CausalityConflictError, match=r"0-junction 'j': bonds 'b1', 'b2'") as e:
        assign_causality(bg)
    assert set(e.value.bonds) == {"b1", "b2"}
    assert "E1" in e.value.elements and "E2" in e.value.elements


def test_missing_file():
    with pytest.raises(ModelFileError, match=r"nope.toml.*not found"):
        load_model("nope.toml")


def test_no_code_runs(tmp_path):
    """An expression that tries to import and call runs nothing: the marker file is not
    created."""
    marker = tmp_path / "pwned"
    text = GOOD.replace('r = "Rv"', f"r = \"__import__('pathlib').Path('{marker}').touch()\"")
    with pytest.raises(ExpressionError):
        loads_model(text)
    assert not marker.exists()


CLI_CASES = [c for c in CASES] + [
    ("causal conflict", textwrap.dedent("""
        bonds = ["E1 -> j", "E2 -> j", "j -> R"]
        [elements]
        E1 = { type = "Se", effort = 1 }
        E2 = { type = "Se", effort = 2 }
        j = { type = "0" }
        R = { type = "R", r = 1 }
    """), CausalityConflictError, r"causal conflict at 0-junction 'j'"),
]


@pytest.mark.parametrize("label,text,exc,match", CLI_CASES, ids=[c[0] for c in CLI_CASES])
def test_cli_bad_input_exit_2(tmp_path, label, text, exc, match):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    proc = subprocess.run([sys.executable, "-m", "prognosis", "check", str(path)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    assert str(path) in lines[0] or "bad.toml" in lines[0] or exc is CausalityConflictError
    import re

    assert re.search(match, lines[0]), lines[0]
