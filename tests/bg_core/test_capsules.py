"""Capsules: named ports, parameter defaults and overrides, prefixed names, nesting,
derived capsules and derived parameters."""

from __future__ import annotations

import textwrap

import pytest
import sympy

from bg_core.causality import assign_causality
from bg_core.equations import derive_state_equations
from bg_core.exceptions import BondError, ModelFileError
from bg_core.io import load_model

RL = textwrap.dedent("""
    [model]
    name = "rl"
    [parameters]
    R = { value = 2.0, unit = "ohm", component = "winding", tolerance = 0.05 }
    L = { value = 0.5, unit = "H", component = "winding" }
    [elements]
    j = { type = "1" }
    R = { type = "R", r = "R" }
    L = { type = "I", i = "L" }
    [ports]
    p = "j"
    bonds = []
""")


def _write(tmp_path, name, text):
    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    return path


def _rl(tmp_path):
    text = RL.replace("bonds = []\n", "")
    _write(tmp_path, "rl", 'bonds = ["j -> R", "j -> L"]\n' + text)


def test_capsule_prefix_override_and_port(tmp_path):
    _rl(tmp_path)
    top = _write(tmp_path, "top", textwrap.dedent("""
        bonds = ["E -> a.p", "E2 -> b.p"]
        [inputs]
        U = "1"
        [elements]
        E = { type = "Se", effort = "U" }
        E2 = { type = "Se", effort = "2*U" }
        [submodels.a]
        capsule = "rl"
        [submodels.b]
        capsule = "rl"
        parameters = { R = 3.0 }
        L = { value = 0.25, tolerance = 0.1 }
    """))
    bg = load_model(top)
    assert set(bg.parameters) == {"a.R", "a.L", "b.R", "b.L"}
    assert bg.parameters["b.R"].value == 3.0 and bg.parameters["b.R"].unit == "ohm"
    assert bg.parameters["b.L"].value == 0.25 and bg.parameters["b.L"].tolerance == 0.1
    assert bg.parameters["a.R"].component == "winding"
    eqs = derive_state_equations(bg, assign_causality(bg))
    assert [x.name for x in eqs.states] == ["a.p_L", "b.p_L"]
    rhs = eqs.equations()
    s = sympy.Symbol
    assert sympy.simplify(rhs["b.p_L"] - (2 * s("U") - s("b.R") * s("b.p_L") / s("b.L"))) == 0


def test_nesting_and_derived_capsule_and_parameters(tmp_path):
    _rl(tmp_path)
    _write(tmp_path, "rl_fast", textwrap.dedent("""
        [model]
        extends = "rl"
        [parameters]
        L = { expr = "R/40", unit = "H" }
    """))
    _write(tmp_path, "pair", textwrap.dedent("""
        bonds = ["j0 -> x.p", "j0 -> y.p"]
        [elements]
        j0 = { type = "0" }
        [submodels.x]
        capsule = "rl"
        [submodels.y]
        capsule = "rl_fast"
        [ports]
        in = "j0"
    """))
    top = _write(tmp_path, "top", textwrap.dedent("""
        bonds = ["E -> outer.in"]
        [elements]
        E = { type = "Se", effort = 1 }
        [submodels.outer]
        capsule = "pair"
    """))
    bg = load_model(top)
    assert "outer.x.R" in bg.parameters and "outer.y.R" in bg.parameters
    # the derived parameter is substituted, not a parameter of its own
    assert "outer.y.L" not in bg.parameters
    el = bg.elements["outer.y.L"]
    assert el.exprs["i"] == sympy.Symbol("outer.y.R") / 40
    eqs = derive_state_equations(bg, assign_causality(bg))
    assert [x.name for x in eqs.states] == ["outer.x.p_L", "outer.y.p_L"]


def test_capsule_errors(tmp_path):
    _rl(tmp_path)
    bad_port = _write(tmp_path, "bad_port", textwrap.dedent("""
        bonds = ["E -> a.q"]
        [elements]
        E = { type = "Se", effort = 1 }
        [submodels.a]
        capsule = "rl"
    """))
    with pytest.raises(BondError, match=r"submodel 'a' has no port 'q' \(ports: p\)"):
        load_model(bad_port)
    bad_override = _write(tmp_path, "bad_override", textwrap.dedent("""
        bonds = ["E -> a.p"]
        [elements]
        E = { type = "Se", effort = 1 }
        [submodels.a]
        capsule = "rl"
        Q = 1.0
    """))
    with pytest.raises(ModelFileError, match=r"override of unknown parameter 'Q'"):
        load_model(bad_override)
    missing = _write(tmp_path, "missing", textwrap.dedent("""
        [submodels.a]
        capsule = "nowhere"
    """))
    with pytest.raises(ModelFileError, match=r"capsule 'nowhere' not found"):
        load_model(missing)
    cyc = _write(tmp_path, "cyc", textwrap.dedent("""
        [submodels.a]
        capsule = "cyc"
    """))
    with pytest.raises(ModelFileError, match=r"nest more than"):
        load_model(cyc)
