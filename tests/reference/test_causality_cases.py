"""Literature causality and state-equation cases (Isermann, *Fault-Diagnosis Applications*,
2011, sec. 6.1; Karnopp, Margolis, Rosenberg, *System Dynamics*, 5th ed., Wiley 2012; Borutzky,
*Bond Graph Methodology*, Springer 2010)."""

from __future__ import annotations

import sympy

from bg_core.causality import assign_causality
from bg_core.equations import derive_state_equations, linearize
from bg_core.examples import load_example
from bg_core.types import Causality, StorageForm

S = sympy.Symbol


def _eqs(name):
    bg = load_example(name)
    ca = assign_causality(bg)
    return bg, ca, derive_state_equations(bg, ca)


def _same(a, b):
    return sympy.simplify(a - b) == 0


def test_series_rlc():
    """Series RLC: two integral states, no loop (Karnopp, Margolis, Rosenberg,
    *System Dynamics* 5th ed., sec. 5.2).

    dp/dt = E - (R/L) p - q/C,  dq/dt = p/L.
    """
    bg, ca, eqs = _eqs("series_rlc")
    assert [x.name for x in eqs.states] == ["p_L", "q_C"]
    assert ca.derivative == () and eqs.algebraic_loops == ()
    p, q, e, r, l, c = S("p_L"), S("q_C"), S("E"), S("R"), S("L"), S("C")
    rhs = eqs.equations()
    assert _same(rhs["p_L"], e - r / l * p - q / c)
    assert _same(rhs["q_C"], p / l)
    # the source imposes effort on the 1-junction; the junction's flow comes from L
    (b_src,) = bg.bonds_of("E")
    assert ca.causality[b_src.name] is Causality.HEAD
    assert ca.storage == {"L": StorageForm.INTEGRAL, "C": StorageForm.INTEGRAL}


def test_two_inertias_derivative_causality():
    """Two inertias on one 1-junction: one is forced into derivative causality, leaving
    one state with the inertia I1 + I2 (Borutzky, *Bond Graph Methodology*, 2010,
    sec. 4.3)."""
    bg, ca, eqs = _eqs("two_inertias")
    assert ca.derivative == ("I2",)
    assert ca.storage["I2"] is StorageForm.DERIVATIVE
    assert [x.name for x in eqs.states] == ["p_I1"]
    j1, j2, tq = S("J1"), S("J2"), S("T")
    assert _same(eqs.equations()["p_I1"], j1 * tq / (j1 + j2))
    # the common flow is p1/J1 and accelerates with T/(J1 + J2)
    b = bg.bonds_of("I1")[0]
    flow = eqs.flows[eqs.bonds.index(b.name), 0]
    assert _same(sympy.diff(flow, S("p_I1")) * eqs.equations()["p_I1"], tq / (j1 + j2))


def test_parallel_resistors_no_state():
    """Effort source on two parallel resistors: fully forced by the source, no state and
    no loop (SCAP step 1 forces every bond; Karnopp, Margolis, Rosenberg)."""
    bg, ca, eqs = _eqs("parallel_resistors")
    assert eqs.n_states == 0 and eqs.algebraic_loops == () and ca.arbitrary == ()
    out = dict(zip(eqs.outputs, eqs.out, strict=True))
    assert _same(out["i1"], S("E") / S("R1")) and _same(out["i2"], S("E") / S("R2"))


def test_series_resistors_algebraic_loop():
    """Two series resistors across a 1-0 junction pair: SCAP step 3 is needed and closes a
    linear algebraic loop whose solution is f = E/(R1 + R2) (Karnopp, Margolis,
    Rosenberg, SCAP)."""
    bg, ca, eqs = _eqs("series_resistors")
    assert ca.arbitrary == ("R1",)
    assert len(eqs.algebraic_loops) == 1
    lp = eqs.algebraic_loops[0]
    assert lp.linear and lp.solved and set(lp.elements) >= {"R1", "R2"}
    (i,) = eqs.out
    assert _same(i, S("E") / (S("R1") + S("R2")))


def test_dc_motor_a_matrix():
    """Integral SCAP on the DC motor of Isermann (*Fault-Diagnosis Applications*, 2011,
    sec. 6.1) gives two states and A = [[-Ra/La, -Psi/J], [Psi/La, -b/J]]."""
    bg, ca, eqs = _eqs("dc_motor")
    assert [x.name for x in eqs.states] == ["p_L_a", "p_J_r"]
    a, b, c, d = linearize(eqs)
    ra, la, psi, j, bb = S("Ra"), S("La"), S("Psi"), S("J"), S("b")
    want = sympy.Matrix([[-ra / la, -psi / j], [psi / la, -bb / j]])
    assert (a - want).applyfunc(sympy.simplify) == sympy.zeros(2, 2)
    # inputs U and TL enter as B = [[1, 0], [0, -1]]
    assert b == sympy.Matrix([[1, 0], [0, -1]])
    # sensors: armature current and speed
    assert c == sympy.Matrix([[1 / la, 0], [0, 1 / j]])


def test_two_tank_equations():
    """Two-tank system of Ould Bouamama et al. (ICBGM'03, 2003): two tank
    states, valve flow (p1 - p2)/R12."""
    bg, ca, eqs = _eqs("two_tank")
    q1, q2 = S("q_C1"), S("q_C2")
    c1, c2, r12, r2 = S("C1"), S("C2"), S("R12"), S("R2")
    rhs = eqs.equations()
    v = (q1 / c1 - q2 / c2) / r12
    assert _same(rhs["q_C1"], S("Qp") - v)
    assert _same(rhs["q_C2"], v - q2 / (c2 * r2))


def test_derivative_preference_on_dc_motor():
    """With derivative preference (the diagnostic bond graph's first step, Samantaray et
    al. 2006) both inertances of the DC motor take derivative causality."""
    bg = load_example("dc_motor")
    ca = assign_causality(bg, "derivative")
    assert ca.storage == {"L_a": StorageForm.DERIVATIVE, "J_r": StorageForm.DERIVATIVE}
    assert ca.derivative == ()
