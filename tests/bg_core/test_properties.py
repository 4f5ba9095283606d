"""Property tests (hypothesis) of the physics the core must respect, on random bond graphs:
junction power balance, lossless two-ports, one causal stroke per bond with the junction
rules satisfied, the state count, and the energy balance dH/dt = P_in - P_R."""

from __future__ import annotations

import numpy as np
import pytest
import sympy
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from bg_core.causality import assign_causality
from bg_core.elements import make_element
from bg_core.equations import T, derive_state_equations
from bg_core.exceptions import CausalityConflictError, StructuralError
from bg_core.graph import BondGraph
from bg_core.simulate import simulate
from bg_core.types import Causality, ElementKind, StorageForm

SETTINGS = settings(max_examples=40, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])


@st.composite
def bond_graphs(draw):
    """A random tree-shaped bond graph: one source, junctions of alternating type joined
    directly or through TF/GY, each carrying R, C and I elements with positive values."""
    bg = BondGraph("random")
    counter = {"n": 0}

    def new(kind, **kw):
        counter["n"] += 1
        name = f"{kind if kind not in '01' else 'j' + kind}_{counter['n']}"
        bg.add(make_element(name, kind, **kw))
        return name

    value = st.floats(0.2, 5.0)
    root_kind = draw(st.sampled_from("01"))
    root = new(root_kind)
    src_kind = draw(st.sampled_from(["Se", "Sf"]))
    src = new(src_kind, **{("effort" if src_kind == "Se" else "flow"): sympy.Float(draw(value))})
    bg.connect(src, root)

    def grow(j, kind, depth):
        n_children = draw(st.integers(1, 3))
        for _ in range(n_children):
            k = draw(st.sampled_from(["R", "C", "I"]))
            key = {"R": "r", "C": "c", "I": "i"}[k]
            e = new(k, **{key: sympy.Float(draw(value))})
            bg.connect(j, e)
        if depth < 3 and draw(st.booleans()):
            link = draw(st.sampled_from(["direct", "TF", "GY"]))
            child_kind = ("1" if kind == "0" else "0") if link != "GY" else kind
            child = new(child_kind)
            if link == "direct":
                bg.connect(j, child)
            else:
                mod = sympy.Float(draw(value))
                tp = new(link, **({"n": mod} if link == "TF" else {"r": mod}))
                bg.connect(j, tp)
                bg.connect(tp, child)
            grow(child, child_kind, depth + 1)

    grow(root, root_kind, 0)
    bg.validate()
    return bg


def _causal(bg):
    try:
        ca = assign_causality(bg)
        eqs = derive_state_equations(bg, ca)
    except (CausalityConflictError, StructuralError):
        assume(False)
    return ca, eqs


def _sign(bond, element):
    return 1 if bond.head.element == element else -1


def _numeric(eqs, rng):
    x = {s: rng.uniform(-1, 1) for s in eqs.states}
    subs = {**x, T: 0.3}
    for u, ue in zip(eqs.inputs, eqs.input_exprs, strict=True):
        subs[u] = float(ue.subs(T, 0.3))
    e = [float(v.xreplace(subs)) for v in eqs.efforts]
    f = [float(v.xreplace(subs)) for v in eqs.flows]
    return dict(zip(eqs.bonds, e, strict=True)), dict(zip(eqs.bonds, f, strict=True)), x


@SETTINGS
@given(bond_graphs(), st.integers(0, 2**32 - 1))
def test_junction_and_two_port_laws(bg, seed):
    """Power sums to zero at every junction and TF/GY conserve power, for random states."""
    ca, eqs = _causal(bg)
    e, f, _ = _numeric(eqs, np.random.default_rng(seed))
    for name, el in bg.elements.items():
        bonds = bg.bonds_of(name)
        if el.kind is ElementKind.ZERO:
            assert np.allclose([e[b.name] for b in bonds], e[bonds[0].name])
            assert abs(sum(_sign(b, name) * f[b.name] for b in bonds)) < 1e-9
        elif el.kind is ElementKind.ONE:
            assert np.allclose([f[b.name] for b in bonds], f[bonds[0].name])
            assert abs(sum(_sign(b, name) * e[b.name] for b in bonds)) < 1e-9
        elif el.kind in (ElementKind.TF, ElementKind.GY):
            b1, b2 = bg.port_bond(name, "1"), bg.port_bond(name, "2")
            p_in = e[b1.name] * f[b1.name]
            p_out = e[b2.name] * f[b2.name]
            assert abs(p_in - p_out) < 1e-9 * max(1.0, abs(p_in))
            m = float(el.exprs["n" if el.kind is ElementKind.TF else "r"])
            if el.kind is ElementKind.TF:
                assert e[b1.name] == pytest.approx(m * e[b2.name], abs=1e-12)
                assert f[b2.name] == pytest.approx(m * f[b1.name], abs=1e-12)
            else:
                assert e[b1.name] == pytest.approx(m * f[b2.name], abs=1e-12)
                assert e[b2.name] == pytest.approx(m * f[b1.name], abs=1e-12)
        elif el.kind is ElementKind.R:
            (b,) = bonds
            assert e[b.name] * f[b.name] * _sign(b, name) >= -1e-12  # dissipates


@SETTINGS
@given(bond_graphs())
def test_causal_rules(bg):
    """Exactly one causal stroke per bond; each 0-junction takes its effort from exactly one
    bond, each 1-junction its flow from exactly one; TF passes and GY inverts causality;
    sources keep their fixed causality; states = storage in integral causality."""
    ca, eqs = _causal(bg)
    assert set(ca.causality) == {b.name for b in bg.bonds}
    assert all(isinstance(c, Causality) for c in ca.causality.values())
    for name, el in bg.elements.items():
        bonds = bg.bonds_of(name)
        gives = [ca.gives_effort(b, name) for b in bonds]
        if el.kind is ElementKind.ZERO:
            assert gives.count(False) == 1
        elif el.kind is ElementKind.ONE:
            assert gives.count(True) == 1
        elif el.kind is ElementKind.TF:
            assert gives.count(True) == 1
        elif el.kind is ElementKind.GY:
            assert gives[0] == gives[1]
        elif el.kind is ElementKind.SE:
            assert gives == [True]
        elif el.kind is ElementKind.SF:
            assert gives == [False]
    n_integral = sum(1 for f in ca.storage.values() if f is StorageForm.INTEGRAL)
    assert eqs.n_states == n_integral == ca.states_count


@SETTINGS
@given(bond_graphs(), st.integers(0, 2**32 - 1))
def test_energy_balance_identity(bg, seed):
    """dH/dt = P_in - P_R at any state: the power into the storage elements (integral and
    derivative causality) equals the power delivered by the sources minus the power the
    resistors dissipate."""
    ca, eqs = _causal(bg)
    e, f, _ = _numeric(eqs, np.random.default_rng(seed))
    p_src = p_r = p_store = 0.0
    for name, el in bg.elements.items():
        if el.kind not in (ElementKind.SE, ElementKind.SF, ElementKind.R, ElementKind.C,
                           ElementKind.I):
            continue
        (b,) = bg.bonds_of(name)
        p_in = _sign(b, name) * e[b.name] * f[b.name]
        if el.kind in (ElementKind.SE, ElementKind.SF):
            p_src -= p_in
        elif el.kind is ElementKind.R:
            p_r += p_in
        else:
            p_store += p_in
    scale = max(1.0, abs(p_src), abs(p_r))
    assert abs(p_store - (p_src - p_r)) < 1e-9 * scale


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(bond_graphs())
def test_energy_balance_along_trajectory(bg):
    """Along a simulated trajectory, dH/dt = P_in - P_R at every sample, and H(T) - H(0)
    (from the states, plus the energy taken by derivative-causality storage) equals the
    integral of P_in - P_R (Simpson's rule) within 1e-3 of the energy exchanged."""
    from scipy.integrate import simpson

    ca, eqs = _causal(bg)
    assume(eqs.n_states > 0)
    res = simulate(eqs, 2.0, n_points=4001, rtol=1e-10, atol=1e-12, method="Radau")
    assert res.success, res.message
    states = list(eqs.states)
    u_subs = {u: ue for u, ue in zip(eqs.inputs, eqs.input_exprs, strict=True)}
    n_t = res.t.size

    def columns(exprs):
        fn = sympy.lambdify([T, states], [v.xreplace(u_subs) for v in exprs])
        vals = fn(res.t, [res.x[:, i] for i in range(len(states))])
        return [np.broadcast_to(np.asarray(v, dtype=float), (n_t,)) for v in vals]

    ev, fv = columns(eqs.efforts), columns(eqs.flows)
    idx = {b: i for i, b in enumerate(eqs.bonds)}
    p_net = np.zeros(n_t)
    h_rate = np.zeros(n_t)
    deriv_power = np.zeros(n_t)
    h = np.zeros(n_t)
    for name, el in bg.elements.items():
        if el.kind not in (ElementKind.SE, ElementKind.SF, ElementKind.R, ElementKind.C,
                           ElementKind.I):
            continue
        (b,) = bg.bonds_of(name)
        p_in = _sign(b, name) * ev[idx[b.name]] * fv[idx[b.name]]
        if el.kind in (ElementKind.C, ElementKind.I):
            h_rate += p_in
            if ca.storage[name] is StorageForm.INTEGRAL:
                x = res[("q_" if el.kind is ElementKind.C else "p_") + name]
                h += x**2 / (2 * float(el.exprs["c" if el.kind is ElementKind.C else "i"]))
            else:
                deriv_power += p_in
        else:
            p_net -= p_in
    scale = np.maximum(1.0, np.abs(p_net))
    assert np.all(np.abs(h_rate - p_net) <= 1e-8 * scale)
    exchanged = simpson(np.abs(p_net), x=res.t)
    supplied = simpson(p_net, x=res.t)
    stored = h[-1] - h[0] + simpson(deriv_power, x=res.t)
    assert abs(stored - supplied) <= 1e-3 * exchanged + 1e-10
