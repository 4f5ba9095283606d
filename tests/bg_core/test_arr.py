"""ARRs from the diagnostic bond graph: structure, operators, causal paths, and the
property that every ARR vanishes on fault-free simulated data (random parameters)."""

from __future__ import annotations

import functools
import glob
import os

import numpy as np
import pytest
import sympy
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bg_core.arr import ARR, D, Int, arr_latex, derive_arrs, extended_arrs, linear_operator
from bg_core.causality import assign_causality
from bg_core.dbg import (
    causal_paths,
    minimal_overdetermined_sets,
    overdetermined_part,
    structural_redundancy,
)
from bg_core.elements import Sensor
from bg_core.equations import derive_state_equations
from bg_core.exceptions import ElementError, StructuralError
from bg_core.io import MODEL_DIR, load_model
from bg_core.residuals import compile_residuals, evaluate_residuals
from bg_core.simulate import compile_numeric, simulate
from bg_core.types import ElementKind

MODELS = sorted(os.path.splitext(os.path.basename(p))[0]
                for p in glob.glob(str(MODEL_DIR / "*.toml")))
#: Simulation settings per model: end time and samples, chosen to resolve the dynamics.
SIM = {
    "dc_motor": (1.0, 2001), "two_tank": (2000.0, 2001), "series_rlc": (0.2, 2001),
    "three_tank": (12.0, 2401), "emu_traction": (1.6, 1601),
}
#: Models whose data need unknown inputs to match their reference structure.
UNKNOWN = {"three_tank": ("q0",)}


@functools.cache
def model(name: str):
    return load_model(MODEL_DIR / f"{name}.toml")


@functools.cache
def arrs_of(name: str):
    return derive_arrs(model(name))


@functools.cache
def numeric(name: str):
    bg = model(name)
    return compile_numeric(derive_state_equations(bg, assign_causality(bg)))


@functools.cache
def evaluator(name: str):
    return compile_residuals(arrs_of(name))


def simulate_frame(name: str, params=None, t_end=None, n=None):
    """Simulate a shipped model and return its frame (states and sensor outputs)."""
    te, npts = SIM[name]
    res = simulate(numeric(name), t_end or te, n_points=n or npts, params=params,
                   rtol=1e-9, atol=1e-12)
    assert res.success, res.message
    return res.to_frame()


def relative(res) -> np.ndarray:
    """99th percentile of |r| over the largest term magnitude, per residual."""
    big = np.maximum(res.scale.max(axis=0), 1e-300)
    return np.quantile(np.abs(res.values), 0.99, axis=0) / big


# ----------------------------------------------------------------------------------
# Structure
# ----------------------------------------------------------------------------------


@pytest.mark.parametrize("name", [m for m in MODELS if m != "dissertation_emu"])
def test_number_of_arrs_is_the_structural_redundancy(name):
    """#ARR = structural redundancy (the toolkit's counting rule after Samantaray et al., SIMPAT
    14 (2006): #sensors minus the unknown inputs they replace, when every unknown is
    eliminable) on every shipped model
    whose unknowns are all eliminable; nothing is left incomplete or silently dropped."""
    arrs = arrs_of(name)
    assert len(arrs) == arrs.structural_redundancy == structural_redundancy(arrs.dbg)
    assert arrs.incomplete == ()
    for a in arrs:
        assert a.name == f"ARR_{a.source}" or a.name.startswith(f"ARR_{a.source}_")
        free = {s.name for s in a.expr.free_symbols}
        assert set(a.sensors) <= free and set(a.parameters) <= free
        assert not any(n.startswith(("e[", "f[")) for n in free)  # only known signals
        assert a.text() and a.latex().endswith("= 0")
        assert set(a.to_dict()) >= {"name", "expression", "sensors", "parameters"}


def test_models_without_sensors_have_no_arr():
    """A model with outputs only ([outputs], not [sensors]) has no dualised detector."""
    for name in ("two_inertias", "parallel_resistors", "series_resistors"):
        arrs = arrs_of(name)
        assert len(arrs) == 0 and arrs.structural_redundancy == 0


def test_dc_motor_arrs_are_the_parity_relations():
    """Isermann, Fault-Diagnosis Applications, Springer 2011, sec. 6.1: the two
    ARRs of the DC motor equal the structured parity relations
    r1 = U - R_A I_A - L_A dI_A/dt - Psi w and r2 = Psi I_A - J dw/dt - b w - T_L."""
    arrs = arrs_of("dc_motor")
    U, TL, i, w = sympy.symbols("U TL i_a w")
    Ra, La, Psi, J, b = sympy.symbols("Ra La Psi J b")
    r1 = U - Ra * i - La * D(i) - Psi * w
    r2 = Psi * i - J * D(w) - b * w - TL
    assert [a.name for a in arrs] == ["ARR_j_a", "ARR_j_m"]
    assert sympy.simplify(arrs["ARR_j_a"].expr - r1) == 0
    assert sympy.simplify(arrs["ARR_j_m"].expr - r2) == 0
    assert dict(arrs.dbg.storage) == {"L_a": "derivative", "J_r": "derivative"}
    assert dict(arrs.dbg.signal_sources) == {"i_a": "SSf", "w": "SSf"}


def test_two_tank_arrs_are_the_junction_balances():
    """Ould Bouamama et al., ICBGM'03 (2003); CEP 13 (2005) 875-891: with two
    pressure sensors, ARR1 (0_1): Qp - C1 dp1/dt - (p1 - p2)/R12 = 0 and
    ARR2 (0_2): (p1 - p2)/R12 - C2 dp2/dt - p2/R2 = 0."""
    arrs = arrs_of("two_tank")
    Qp, p1, p2, C1, C2, R12, R2 = sympy.symbols("Qp p1 p2 C1 C2 R12 R2")
    assert [a.source for a in arrs] == ["j_1", "j_2"]
    assert sympy.simplify(arrs[0].expr - (Qp - C1 * D(p1) - (p1 - p2) / R12)) == 0
    assert sympy.simplify(arrs[1].expr - ((p1 - p2) / R12 - C2 * D(p2) - p2 / R2)) == 0


def test_derivative_causality_is_preferred():
    """A series RLC with its current measured only: the capacitor takes derivative
    causality (its effort from the loop balance), so the ARR needs d^2i/dt^2 but no
    initial value (preferred derivative causality, Samantaray et al., SIMPAT 14 (2006))."""
    arrs = derive_arrs(model("series_rlc"), sensors=["i"])
    (a,) = arrs
    E, i, R, L, C = sympy.symbols("E i R L C")
    assert sympy.simplify(a.expr - (i - C * (D(E) - R * D(i) - L * D(D(i))))) == 0
    assert a.causality == "derivative" and a.initial == () and a.derivative_order == 2


def test_integral_causality_where_the_structure_needs_it():
    """The two tanks with only the flow between them measured: the level of tank 1 can
    only be integrated from the pump flow, so C1 stays in integral causality and its
    initial charge is an explicit symbol (Samantaray et al., SIMPAT 14 (2006) 237-262)."""
    bg = model("two_tank")
    arrs = derive_arrs(bg, sensors=[Sensor("q12", ElementKind.DF, "v_12")])
    (a,) = arrs
    Qp, q, C1, C2, R12, R2 = sympy.symbols("Qp q12 C1 C2 R12 R2")
    p1 = (sympy.Symbol("q_C1(0)") + Int(Qp) - Int(q)) / C1
    p2 = p1 - R12 * q
    tank2 = q - C2 * ((Qp - q) / C1 - R12 * D(q)) - p2 / R2
    assert sympy.simplify(a.expr + R2 * tank2) == 0
    assert a.causality == "mixed" and a.initial == ("q_C1(0)",)
    assert dict(arrs.dbg.storage) == {"C1": "integral", "C2": "derivative"}
    strict = derive_arrs(bg, sensors=[Sensor("q12", ElementKind.DF, "v_12")],
                         causality="derivative")
    assert len(strict) == 0 and "q_C1" in strict.unresolved


def test_unknown_input_costs_one_arr():
    """A measured source treated as unknown costs one ARR (structural redundancy): the
    three-tank's inflow q0 known gives 3 ARRs (one the source-versus-sensor check),
    unknown gives 2, at the 0-junctions of tanks 2 and 3."""
    bg = model("three_tank")
    known = derive_arrs(bg)
    unknown = derive_arrs(bg, unknown_inputs=["q0"])
    assert len(known) == 3 and known["ARR_q0"].expr == sympy.Symbol("y3") - sympy.Symbol("q0")
    assert [a.source for a in unknown] == ["T2", "T3"]
    assert unknown.structural_redundancy == 2


def test_an_input_declared_unknown_in_the_model_file_is_eliminated():
    """``known = false`` on an input in the model file is the same as passing it in
    ``unknown_inputs``: the three-tank with q0 declared unknown has the two ARRs of
    Frisk et al. 2012, and naming it again on the call changes nothing."""
    from bg_core.io import loads_model

    text = (MODEL_DIR / "three_tank.toml").read_text()
    old = 'q0 = { expr = "Q0*(1 + 0.5*sin(0.7*t))", unit = "1" }'
    assert old in text
    bg = loads_model(text.replace(old, old[:-2] + ", known = false }"))
    assert not bg.inputs["q0"].known and model("three_tank").inputs["q0"].known
    declared = derive_arrs(bg)
    passed = derive_arrs(model("three_tank"), unknown_inputs=["q0"])
    assert [a.name for a in declared] == [a.name for a in passed]
    assert all(sympy.simplify(a.expr - b.expr) == 0 for a, b in zip(declared, passed,
                                                                      strict=True))
    assert [a.name for a in derive_arrs(bg, unknown_inputs=["q0"])] == [a.name for a in passed]


def test_algebraic_loop_is_solved():
    """The series resistors (Se-1-R1-0-R2, SCAP step 3) with a current sensor: the loop
    f = (E - R2 f)/R1 is solved, giving one ARR E - (R1 + R2) i = 0."""
    bg = model("series_resistors")
    s = Sensor("i_s", ElementKind.DF, "j1")
    arrs = derive_arrs(bg, sensors=[s])
    (a,) = arrs
    E, i, R1, R2 = sympy.symbols("E i_s R1 R2")
    assert sympy.simplify(a.expr / (E - (R1 + R2) * i)).is_constant()


def test_operators_are_linear():
    a, x, y = sympy.symbols("a x y")
    c = frozenset({a})
    assert linear_operator(D, a * x + 3 * y + a, c) == a * D(x) + 3 * D(y)
    assert linear_operator(Int, a + x, c) == a * Int(1) + Int(x)
    assert D(Int(x)) == x and D(sympy.Integer(2)) == 0


def test_latex_form():
    a = arrs_of("dc_motor")["ARR_j_m"]
    assert arr_latex(a) == r"- J \frac{d w}{dt} + \Psi i_{a} - TL - b w = 0"


def test_causal_paths_from_parameters_to_arrs():
    """The propagation-DAG view: the causal paths of the DBG from a parameter to an ARR."""
    dbg = arrs_of("dc_motor").dbg
    assert causal_paths(dbg, "Ra", "ARR_j_a") == (("Ra", "e[b2]", "ARR_j_a"),)
    assert causal_paths(dbg, "Psi", "ARR_j_m") == (("Psi", "e[b5]", "ARR_j_m"),)
    assert causal_paths(dbg, "J", "ARR_j_a") == ()
    paths = causal_paths(arrs_of("two_tank").dbg, "R12", "ARR_j_1")
    assert paths and all(p[0] == "R12" and p[-1] == "ARR_j_1" for p in paths)
    g = dbg.signal_graph()
    assert g.nodes["i_a"]["kind"] == "sensor" and g.nodes["Ra"]["kind"] == "parameter"
    with pytest.raises(KeyError, match="not a node"):
        causal_paths(dbg, "nope", "ARR_j_a")


def test_mso_sets_and_overdetermined_part():
    """Krysander et al. 2008: the DC motor has 4 MSO sets (its two junction balances and
    the two second-order relations that eliminate one measurement each)."""
    dbg = arrs_of("dc_motor").dbg
    msos = minimal_overdetermined_sets(dbg)
    assert len(msos) == 4 and len(overdetermined_part(dbg)) == len(dbg.relations)
    ext = extended_arrs(dbg)
    assert len(ext) == 4 and ext.skipped == 0 and ext.kind == "extended"
    orders = sorted(a.derivative_order for a in ext)
    assert orders == [1, 1, 2, 2]


@pytest.mark.parametrize("bad, err, match", [
    ({"sensors": ["nope"]}, ElementError, "no sensor 'nope'"),
    ({"unknown_inputs": ["nope"]}, ElementError, "not an input"),
    ({"causality": "sideways"}, StructuralError, "causality must be"),
    ({"sensors": [Sensor("Ra", ElementKind.DF, "j_a")]}, StructuralError, "ambiguous"),
    ({"sensors": [Sensor("s", ElementKind.DE, "j_a")]}, ElementError, "0-junction"),
])
def test_errors(bad, err, match):
    with pytest.raises(err, match=match):
        derive_arrs(model("dc_motor"), **bad)


def test_an_arr_is_a_value_object():
    a = arrs_of("dc_motor")[0]
    assert isinstance(a, ARR) and hash(a) == hash(ARR(**{f: getattr(a, f)
                                                          for f in a.__dataclass_fields__}))


# ----------------------------------------------------------------------------------
# Residuals vanish on fault-free data, for random parameters
# ----------------------------------------------------------------------------------

RANDOM = settings(max_examples=4, deadline=None, derandomize=True,
                  suppress_health_check=[HealthCheck.too_slow])


def _params(name, factors):
    bg = model(name)
    ps = [p for p in bg.parameters if p in arrs_of(name).dbg.parameters
          and bg.parameters[p].value != 0]
    return {p: bg.parameters[p].value * f for p, f in zip(ps, factors, strict=False)}


@pytest.mark.parametrize("name", ["dc_motor", "two_tank", "series_rlc", "three_tank"])
@RANDOM
@given(factors=st.lists(st.floats(0.7, 1.3), min_size=8, max_size=8))
def test_residuals_vanish_on_fault_free_data(name, factors):
    """Every ARR is ~0 on fault-free simulations (a house property test), for random
    parameter values; evaluated with those same values."""
    params = _params(name, factors)
    df = simulate_frame(name, params)
    res = evaluate_residuals(evaluator(name), df, params=params, scale=True)
    assert np.all(relative(res) < 1e-4), dict(zip(res.names, relative(res), strict=True))


@settings(RANDOM, max_examples=2)
@given(factors=st.lists(st.floats(0.85, 1.15), min_size=8, max_size=8))
def test_traction_residuals_vanish_on_fault_free_data(factors):
    """The EMU traction drive (its default sensors): every ARR ~0 on fault-free data for
    random stator, rotor, gear and car parameters.  The rotor fluxes come from integrals
    of the stator voltage equations (initial value 0 from standstill)."""
    if "emu_traction" not in MODELS:
        pytest.skip("data/models/emu_traction.toml is not there yet")
    keys = ["motor.Rs_a", "motor.Rr", "motor.Lm", "motor_mech.J", "gear.k_mesh",
            "wheel.J_w", "car.M_c", "car.B_d"]
    bg = model("emu_traction")
    params = {k: bg.parameters[k].value * f for k, f in zip(keys, factors, strict=True)
              if k in bg.parameters}
    df = simulate_frame("emu_traction", params)
    res = evaluate_residuals(evaluator("emu_traction"), df, params=params, scale=True)
    assert np.all(relative(res) < 1e-3), dict(zip(res.names, relative(res), strict=True))


def test_dissertation_residuals_vanish_after_the_start_up_transient():
    """The source dissertation's model (its table 5.1) is stiff: with 200 stator turns
    against a core resistance below 0.5 ohm, its electrical start-up transient lasts tens
    of microseconds.  After it (t >= 1 s), with the integrators and observers started from
    the simulated states (``initial=``), the ARRs vanish: to round-off for those with one
    derivative, within the differentiator's error for the second-order one.  The bogie
    ARR needs a fourth derivative of measured signals (``derivative_order`` 4) and is not
    evaluable on sampled data; it is left out."""
    if "dissertation_emu" not in MODELS:
        pytest.skip("data/models/dissertation_emu.toml is not there yet")
    res = simulate(numeric("dissertation_emu"), 2.0, n_points=2001, rtol=1e-10, atol=1e-14,
                   method="Radau")
    df = res.to_frame()
    w = df[df.t >= 1.0].reset_index(drop=True)
    w.attrs = df.attrs
    arrs = arrs_of("dissertation_emu")
    keep = [a for a in arrs if a.derivative_order <= 2]
    assert [a.name for a in arrs if a not in keep] == ["ARR_BOGIE11.C3"]
    ev = compile_residuals(arrs, names=[a.name for a in keep])
    r = evaluate_residuals(ev, w, initial={s: float(w[s].iloc[0]) for s in res.states},
                           scale=True)
    rel = np.abs(r.values).max(axis=0) / r.scale.max(axis=0)
    for a, x in zip(keep, rel, strict=True):
        assert x < (1e-6 if a.derivative_order <= 1 else 1e-2), (a.name, x)


def test_implicit_creep_residual_vanishes_and_responds_to_its_faults():
    """The EMU drive's derivative-causality residual that leaves the wheel-speed sensor
    out (a law with no closed-form inverse kept as a numerically
    computed quantity, Samantaray et al. 2006): the creep force from the car's equation
    of motion, the creep velocity as the implicit root of the creep law, the wheel speed
    from it and the train speed, and the mesh twist rate from the wheel and gear inertias
    against w_m/G - w_w.  It vanishes on fault-free data (Newton root to round-off,
    Savitzky-Golay derivatives up to third order), moves more than 30 times its floor for
    the faults of its row (parameters times 3, sensors an offset plus a drift), and not
    for the wheel-speed sensor or a motor fault, which it does not contain."""
    from bg_core.dbg import ImplicitRoot
    from tests.bg_core.test_fsm import _inject

    if "emu_traction" not in MODELS:
        pytest.skip("data/models/emu_traction.toml is not there yet")
    ext = extended_arrs(model("emu_traction"), causality="derivative")
    (arr,) = [a for a in ext if a.expr.atoms(ImplicitRoot)]
    assert arr.causality == "derivative" and arr.derivative_order == 3
    ev = compile_residuals(ext, names=[arr.name])
    df = simulate_frame("emu_traction")
    r0 = evaluate_residuals(ev, df, scale=True)
    assert not np.isnan(r0.values).any()
    floor = relative(r0)[0]
    assert floor < 1e-6
    scale = r0.scale.max(axis=0)[0]
    moved = {}
    for fault, kind in [("wheel.mu_0", "parameter"), ("wheel.r", "parameter"),
                        ("wheel.J_w", "parameter"), ("gear.k_mesh", "parameter"),
                        ("gear.c_mesh", "parameter"), ("car.M_c", "parameter"),
                        ("w_m", "sensor"), ("v", "sensor"), ("w_w", "sensor"),
                        ("motor.Rr", "parameter")]:
        rf = evaluate_residuals(ev, _inject("emu_traction", fault, kind, df, None, 3.0))
        change = np.quantile(np.abs(rf.values - r0.values)[:, 0], 0.99) / scale
        moved[fault] = bool(change > 30 * floor)
        assert (fault in arr.faults) == moved[fault], (fault, change / floor)
    assert moved["wheel.mu_0"] and not moved["w_w"] and not moved["motor.Rr"]


def test_implicit_root_values_derivative_and_no_root():
    """An implicit root solves its equation sample by sample, has the implicit-function
    derivative, is the same function when built twice, and is NaN where the equation has
    no root (atan(x) = a has none for |a| >= pi/2), never a wrong number."""
    from bg_core.dbg import implicit_root

    x, a = sympy.symbols("x a")
    g = sympy.atan(x) - a
    r = implicit_root("x", g, x)
    assert r == implicit_root("x", g, x)
    f = sympy.lambdify([a], r, modules="numpy")
    vals = f(np.array([-1.2, 0.0, 0.5, 1.5, 2.0]))
    np.testing.assert_allclose(vals[:4], np.tan([-1.2, 0.0, 0.5, 1.5]), rtol=1e-10)
    assert np.isnan(vals[4])
    d = sympy.lambdify([a], sympy.diff(r, a), modules="numpy")(np.array([0.5]))
    np.testing.assert_allclose(d, 1 + np.tan(0.5) ** 2, rtol=1e-10)
