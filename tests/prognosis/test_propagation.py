"""Tests of the fault-propagation DAG (prognosis.propagation).

Hand-checked cases (signal graphs of the diagnostic bond graphs):

G.1 DC motor (Isermann, Fault-Diagnosis Applications, 2011, sec. 6.1), variables
``i_arm = f[j_a]`` (armature current) and ``omega = f[j_m]``
(speed).  Causal paths: Ra -> e[b2] -> ARR_j_a; La -> p_L_a -> e[b3] -> ARR_j_a;
Psi -> e[b4] -> ARR_j_a and Psi -> e[b5] -> ARR_j_m; J -> p_J_r -> e[b6] -> ARR_j_m;
b -> e[b7] -> ARR_j_m; i_a -> f[j_a] -> {e[b2], p_L_a, e[b5]} -> both ARRs;
w -> f[j_m] -> {e[b4], e[b7], p_J_r} -> both ARRs.  Components (model tags): armature
{Ra, La}, magnet {Psi}, rotor {J}, bearing {b}, sensor_i_a, sensor_w (the inputs U and TL
have no component tag and are left out).  Edges::

    armature -> ARR_j_a; magnet -> ARR_j_a, ARR_j_m; rotor -> ARR_j_m; bearing -> ARR_j_m;
    sensor_i_a -> i_arm -> ARR_j_a, ARR_j_m; sensor_w -> omega -> ARR_j_a, ARR_j_m

which is the FSM of G.1 (Ra, La 10; Psi 11; J, b 01; Df_i, Df_w 11).

G.2 two tanks (Ould Bouamama et al., ICBGM'03, 2003), variables ``p_1 = e[j_1]``
(tank-1 pressure) and ``Q_12 = f[v_12]``
(valve flow).  Paths: C1 -> q_C1 -> f[b2] -> ARR_j_1; C2 -> q_C2 -> f[b6] -> ARR_j_2;
R12 -> f[v_12] -> both; R2 -> f[v_2] -> ARR_j_2; Qp -> f[b1] -> ARR_j_1;
p1 -> e[j_1] -> q_C1 -> f[b2] -> ARR_j_1 and p1 -> e[j_1] -> e[b4] -> f[v_12] -> both;
p2 -> e[j_2] -> e[b4] -> f[v_12] -> both, and p2 -> e[j_2] -> {q_C2, e[b8]} -> ARR_j_2.
Edges::

    tank1 -> ARR_j_1; tank2 -> ARR_j_2; outlet -> ARR_j_2; pump -> ARR_j_1;
    valve12 -> Q_12 -> ARR_j_1, ARR_j_2; sensor_p1 -> p_1 -> ARR_j_1, Q_12;
    sensor_p2 -> Q_12, ARR_j_2

(FSM of G.2: Qp, C1 10; R12, De1, De2 11; C2, R2 01).
"""

from __future__ import annotations

import functools
import itertools

import networkx as nx
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bg_core.arr import derive_arrs
from bg_core.examples import load_example
from bg_core.fsm import fault_signature_matrix
from bg_core.io import MODEL_DIR, load_model
from prognosis.catalogue import catalogue_from_dict
from prognosis.exceptions import CatalogueError, NetworkSpecificationError
from prognosis.network import validate_structure
from prognosis.propagation import (
    PropagationDAG,
    build_propagation_dag,
    component_signatures,
    dag_to_frame,
    draw_propagation_dag,
    propagation_dag,
)


@functools.cache
def _arrs(name: str):
    if name in ("dc_motor", "two_tank"):
        return derive_arrs(load_example(name))
    return derive_arrs(load_model(MODEL_DIR / f"{name}.toml"))


@functools.cache
def _emu_default():
    return propagation_dag(_arrs("emu_traction"))


def _fault(component, kind, *, parameter=None, sensor=None):
    table = {"kind": kind, "severity": [0.1, 0.5], "failure_rate": 1.0}
    if component:
        table["component"] = component
    if parameter:
        table["parameter"] = parameter
    if sensor:
        table["sensor"] = sensor
    return table


EMU_CATALOGUE = {
    "faults": {
        "bearing_lubrication": _fault("bearing", "multiplicative", parameter="motor_mech.b"),
        "gear_mesh": _fault("gearbox", "multiplicative", parameter="gear.k_mesh"),
        "motor_speed_gain": _fault(None, "gain", sensor="w_m"),
        "phase_current_gain": _fault(None, "gain", sensor="i_a"),
        "rotor_bars": _fault("rotor", "multiplicative", parameter="motor.Rr"),
        "stator_winding": _fault("stator", "multiplicative", parameter="motor.Rs_a"),
        "wheel_wear": _fault("wheel", "additive", parameter="wheel.r"),
        "wheel_speed_drift": _fault(None, "drift", sensor="w_w"),
    }
}


def _edges(dag):
    return set(dag.edges)


def _expected_component_fsm(arrs, targets_of):
    """Component -> marked ARRs, OR-ing the fault-level FSM rows (independent of the DAG)."""
    fsm = fault_signature_matrix(arrs)
    out = {}
    for comp, targets in targets_of.items():
        marked = set()
        for t in targets:
            if t in fsm.faults:
                marked |= {r for r, x in zip(fsm.residuals, fsm.row(t), strict=True) if x}
        out[comp] = frozenset(marked)
    return out


def _fsm_by_component(arrs):
    """The library's component-level FSM, named as DAG nodes (sensor:x -> sensor_x)."""
    fsm = fault_signature_matrix(arrs, by="component")
    out = {}
    for c in fsm.faults:
        if c.startswith("input:"):
            continue
        name = c.replace("sensor:", "sensor_")
        out[name] = frozenset(r for r, x in zip(fsm.residuals, fsm.row(c), strict=True) if x)
    return out


# ---------------------------------------------------------------------------------------
# Hand-checked cases
# ---------------------------------------------------------------------------------------


def test_dc_motor_hand_checked():
    dag = propagation_dag(_arrs("dc_motor"), variables={"i_arm": "f[j_a]", "omega": "f[j_m]"})
    assert _edges(dag) == {
        ("armature", "ARR_j_a"), ("magnet", "ARR_j_a"), ("magnet", "ARR_j_m"),
        ("rotor", "ARR_j_m"), ("bearing", "ARR_j_m"),
        ("sensor_i_a", "i_arm"), ("i_arm", "ARR_j_a"), ("i_arm", "ARR_j_m"),
        ("sensor_w", "omega"), ("omega", "ARR_j_a"), ("omega", "ARR_j_m"),
    }
    layers = dict(dag.nodes(data="layer"))
    assert {n for n, a in layers.items() if a == "component"} == {
        "armature", "magnet", "rotor", "bearing", "sensor_i_a", "sensor_w"}
    assert {n for n, a in layers.items() if a == "variable"} == {"i_arm", "omega"}
    assert {n for n, a in layers.items() if a == "residual"} == {"ARR_j_a", "ARR_j_m"}
    assert dag.edges["armature", "ARR_j_a"]["paths"] == (
        ("Ra", "e[b2]", "ARR_j_a"), ("La", "p_L_a", "e[b3]", "ARR_j_a"))
    assert dag.edges["sensor_i_a", "i_arm"]["paths"][0] == ("i_a", "f[j_a]", "e[b2]", "ARR_j_a")
    assert dag.nodes["i_arm"]["dbg_variable"] == "f[j_a]"
    assert dag.nodes["i_arm"]["unit"] == _arrs("dc_motor").dbg.bg.sensors["i_a"].unit
    assert dag.graph["cut_edges"] == ()
    validate_structure(dag)


def test_dc_motor_without_outputs_is_the_two_layer_fsm_network():
    dag = propagation_dag(_arrs("dc_motor"))
    assert not [n for n, a in dag.nodes(data="layer") if a == "variable"]
    assert component_signatures(dag) == _fsm_by_component(_arrs("dc_motor"))


def test_two_tank_hand_checked():
    dag = propagation_dag(_arrs("two_tank"), variables={"p_1": "e[j_1]", "Q_12": "f[v_12]"})
    assert _edges(dag) == {
        ("tank1", "ARR_j_1"), ("tank2", "ARR_j_2"), ("outlet", "ARR_j_2"), ("pump", "ARR_j_1"),
        ("valve12", "Q_12"), ("Q_12", "ARR_j_1"), ("Q_12", "ARR_j_2"),
        ("sensor_p1", "p_1"), ("p_1", "ARR_j_1"), ("p_1", "Q_12"),
        ("sensor_p2", "Q_12"), ("sensor_p2", "ARR_j_2"),
    }
    assert dag.nodes["p_1"]["unit"] is not None  # e[j_1] is what sensor p1 measures
    assert dag.edges["p_1", "Q_12"]["paths"] == (
        ("p1", "e[j_1]", "e[b4]", "f[v_12]", "ARR_j_1"),
        ("p1", "e[j_1]", "e[b4]", "f[v_12]", "ARR_j_2"))
    assert component_signatures(dag) == _fsm_by_component(_arrs("two_tank"))


# ---------------------------------------------------------------------------------------
# EMU traction drive
# ---------------------------------------------------------------------------------------


def test_emu_default_dag_is_valid_and_equals_the_fsm():
    arrs = _arrs("emu_traction")
    dag = _emu_default()
    assert nx.is_directed_acyclic_graph(dag)
    checked = validate_structure(dag)
    assert set(checked.nodes) == set(dag.nodes)
    assert component_signatures(dag) == _fsm_by_component(arrs)
    variables = {n for n, a in dag.nodes(data="layer") if a == "variable"}
    assert variables == {"T_e", "T_mesh", "F_t", "w_c"}
    assert dag.nodes["T_mesh"]["dbg_variable"] == "e[gear.mesh]"
    assert dag.nodes["T_mesh"]["unit"] == "N*m"
    assert dag.nodes["F_t"]["unit"] == "N"
    residuals = [n for n, a in dag.nodes(data="layer") if a == "residual"]
    assert residuals == list(arrs.names)


def test_emu_every_variable_node_is_on_a_causal_path():
    dag = _emu_default()
    g = _arrs("emu_traction").dbg.signal_graph()
    for v, attrs in dag.nodes(data=True):
        if attrs["layer"] != "variable":
            continue
        assert any(dag.nodes[c]["layer"] == "component" for c in nx.ancestors(dag, v)), v
        assert any(dag.nodes[r]["layer"] == "residual" for r in nx.descendants(dag, v)), v
        var = attrs["dbg_variable"]
        for u, w in itertools.chain(dag.in_edges(v), dag.out_edges(v)):
            paths = dag.edges[u, w]["paths"]
            assert paths and all(var in p for p in paths), (u, w)
            for p in paths:  # every supporting path is a real path of the signal graph
                assert nx.is_path(g, p) and g.nodes[p[-1]]["kind"] == "residual"


def test_emu_wheel_radius_propagates_through_the_contact_and_the_mesh():
    arrs = _arrs("emu_traction")
    dag = _emu_default()
    # the causal paths of wheel.r into the gear ARR cross the mesh torque (and some the
    # contact force first): the DAG says the same
    from bg_core.dbg import causal_paths

    truth = causal_paths(arrs.dbg, "wheel.r", "ARR_gear.K_m")
    assert all("e[gear.mesh]" in p for p in truth)
    assert any("e[wheel.contact]" in p for p in truth)
    succ = set(dag.successors("wheel"))
    assert {"F_t", "T_mesh"} <= succ and "ARR_gear.K_m" not in succ
    assert nx.has_path(dag, "F_t", "T_mesh") and dag.has_edge("T_mesh", "ARR_gear.K_m")
    # every causal path of wheel.r into a residual it marks is a chain of the DAG
    assert dag.graph["cut_edges"] == ()
    label = {a["dbg_variable"]: n for n, a in dag.nodes(data=True) if a["layer"] == "variable"}
    fsm = fault_signature_matrix(arrs)
    for r, marked in zip(fsm.residuals, fsm.row("wheel.r"), strict=True):
        if not marked:
            continue
        for p in causal_paths(arrs.dbg, "wheel.r", r, max_paths=dag.graph["max_paths"]):
            chain = ["wheel", *(label[n] for n in p if n in label), r]
            for u, w in itertools.pairwise(chain):
                assert dag.has_edge(u, w), (p, u, w)
                assert p in dag.edges[u, w]["paths"]


def test_emu_with_catalogue():
    arrs = _arrs("emu_traction")
    cat = catalogue_from_dict(EMU_CATALOGUE, source="test.toml")
    dag = propagation_dag(arrs, cat)
    comps = {n for n, a in dag.nodes(data="layer") if a == "component"}
    assert comps == {"bearing", "gearbox", "rotor", "stator", "wheel", "sensor_w_m",
                     "sensor_i_a", "sensor_w_w"}
    targets = {c: [f.target for f in cat.faults if f.component == c] for c in cat.components}
    assert component_signatures(dag) == _expected_component_fsm(arrs, targets)
    assert dag.nodes["wheel"]["faults"] == ("wheel_wear",)
    assert dag.nodes["sensor_w_m"]["kind"] == "sensor"
    validate_structure(dag)


def test_fsm_edges_make_every_marked_pair_a_parent_and_keep_the_ancestors():
    """With ``fsm_edges`` each residual's parents include every component the FSM marks
    for it (the FSM as parent set), the paths through variables stay, nothing else is
    added, and the ancestor relation is still the component-level FSM."""
    arrs = _arrs("emu_traction")
    cat = catalogue_from_dict(EMU_CATALOGUE, source="test.toml")
    plain = propagation_dag(arrs, cat)
    full = propagation_dag(arrs, cat, fsm_edges=True)
    assert set(plain.edges) <= set(full.edges)
    sig = component_signatures(plain)
    assert component_signatures(full) == sig
    added = set(full.edges) - set(plain.edges)
    assert added == {(c, r) for c, rs in sig.items() for r in rs if not plain.has_edge(c, r)}
    assert added and all(full.edges[e]["kind"] == "fsm" for e in added)
    validate_structure(full)


def test_cycles_are_cut_and_the_fsm_kept():
    """dissertation_emu has loops: e[b23], e[b27], e[b34] are crossed in both orders."""
    arrs = _arrs("dissertation_emu")
    dag = propagation_dag(arrs, variables={"a": "e[b23]", "b": "e[b27]", "c": "e[b34]"},
                          max_paths=10)
    assert nx.is_directed_acyclic_graph(dag)
    assert dag.graph["cut_edges"]
    assert set(dag.graph["cut_reasons"].values()) <= {"cycle", "fsm"}
    for u, w in dag.graph["cut_edges"]:
        assert not dag.has_edge(u, w)
    assert component_signatures(dag) == _fsm_by_component(arrs)
    validate_structure(dag)


def test_a_cancelled_parameter_does_not_inherit_residuals_through_a_shared_variable():
    """wheel.J_w cancels out of ARR_car.j_v (analytical signature 0) although its causal
    paths reach it through the contact force F_t, which wheel.r's paths into ARR_car.j_v
    also cross.  With J_w and r in different components, F_t -> ARR_car.j_v would make
    the inertia component an ancestor of ARR_car.j_v: an 'fsm' cut must prevent it."""
    arrs = _arrs("emu_traction")
    fsm = fault_signature_matrix(arrs)
    assert fsm.row("wheel.J_w")[fsm.residuals.index("ARR_car.j_v")] == 0
    cat = catalogue_from_dict({"faults": {
        "wheel_inertia": _fault("wheelset", "multiplicative", parameter="wheel.J_w"),
        "wheel_wear": _fault("wheel", "additive", parameter="wheel.r")}})
    dag = propagation_dag(arrs, cat)
    assert "fsm" in dag.graph["cut_reasons"].values()
    assert ("wheel.J_w", "ARR_car.j_v") in dag.graph["skipped_pairs"]
    targets = {"wheelset": ["wheel.J_w"], "wheel": ["wheel.r"]}
    sig = component_signatures(dag)
    assert sig == _expected_component_fsm(arrs, targets)
    assert "ARR_car.j_v" in sig["wheel"] and "ARR_car.j_v" not in sig["wheelset"]
    validate_structure(dag)


# A pool of DBG variables on the EMU causal paths (with their output twins).
EMU_POOL = ("e[gear.mesh]", "e[wheel.contact]", "f[b33]", "e[motor.air]", "e[b31]",
            "e[b56]", "f[b32]", "e[b38]", "gear.q_K_m", "f[wheel.j_w]", "wheel.p_J_w",
            "e[b35]", "e[b55]")


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.sampled_from(EMU_POOL), unique=True, max_size=6), st.integers(1, 4))
def test_property_ancestors_equal_the_fsm_for_any_variable_subset(chosen, max_paths):
    arrs = _arrs("emu_traction")
    dag = propagation_dag(arrs, variables=list(chosen), max_paths=max_paths)
    assert nx.is_directed_acyclic_graph(dag)
    assert component_signatures(dag) == _fsm_by_component(arrs)
    validate_structure(dag)
    for v in dag.graph["unused_variables"]:
        assert v not in dag


# ---------------------------------------------------------------------------------------
# Tables, drawing
# ---------------------------------------------------------------------------------------


def test_dag_to_frame_counts_paths():
    dag = _emu_default()
    df = dag_to_frame(dag)
    assert len(df) == dag.number_of_edges()
    row = df[(df.source == "wheel") & (df.target == "F_t")].iloc[0]
    assert row.n_paths == len(dag.edges["wheel", "F_t"]["paths"]) > 0
    assert list(df.source_layer.map({"component": 0, "variable": 1}).fillna(2)) == sorted(
        df.source_layer.map({"component": 0, "variable": 1}).fillna(2))


@pytest.mark.parametrize("suffix", [".png", ".svg"])
def test_drawing_writes_a_file(tmp_path, suffix):
    dag = _emu_default()
    out = draw_propagation_dag(dag, tmp_path / f"dag{suffix}",
                               posterior={"wheel": 0.8, "ARR_gear.K_m": 1.0}, title="EMU")
    assert out.exists() and out.stat().st_size > 1000
    if suffix == ".png":
        assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


# ---------------------------------------------------------------------------------------
# Bad input
# ---------------------------------------------------------------------------------------


def _bad_catalogue():
    return catalogue_from_dict({"faults": {
        "rotor_bars": _fault("rotor", "multiplicative", parameter="motor.Rx")}},
        source="bad.toml")


@pytest.mark.parametrize("kwargs, err, match", [
    ({"variables": ["T_nope"]}, NetworkSpecificationError, r"unknown variable 'T_nope'"),
    ({"variables": {"x y": "e[gear.mesh]"}}, NetworkSpecificationError,
     r"label 'x y' is not a valid node name"),
    ({"variables": {"A": "e[gear.mesh]", "T_mesh": "T_mesh"}}, NetworkSpecificationError,
     r"same DBG variable 'e\[gear.mesh\]'"),
    ({"variables": {"ARR_gear.K_m": "e[gear.mesh]"}}, NetworkSpecificationError,
     r"both a variable and a residual"),
    ({"max_paths": 0}, NetworkSpecificationError, r"max_paths must be a positive integer"),
    ({"catalogue": "faults.toml"}, CatalogueError, r"must be a FaultCatalogue"),
])
def test_bad_input(kwargs, err, match):
    with pytest.raises(err, match=match) as info:
        propagation_dag(_arrs("emu_traction"), **kwargs)
    assert "\n" not in str(info.value)


def test_catalogue_naming_a_missing_parameter():
    with pytest.raises(CatalogueError, match=r"bad.toml: \[faults.rotor_bars\] key "
                       r"'parameter': the model has no parameter 'motor.Rx'") as info:
        propagation_dag(_arrs("emu_traction"), _bad_catalogue())
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("kwargs, match", [
    ({"posterior": {"nobody": 0.5}}, r"unknown node 'nobody'"),
    ({"posterior": {"wheel": 1.5}}, r"probability in \[0, 1\]"),
])
def test_bad_drawing_input(tmp_path, kwargs, match):
    with pytest.raises(NetworkSpecificationError, match=match):
        draw_propagation_dag(_emu_default(), tmp_path / "x.png", **kwargs)


def test_bad_drawing_suffix(tmp_path):
    with pytest.raises(NetworkSpecificationError, match=r"cannot write 'x.docx'"):
        draw_propagation_dag(_emu_default(), tmp_path / "x.docx")


def test_a_parameter_of_a_known_input_reaches_the_arrs_through_that_input():
    """The inverter's line voltage supply.V_ll appears in no ARR: it enters through the
    known input supply.V_ph (the V/f command) that the voltage ARRs compare with the
    measured phase voltages.  A catalogue fault on it therefore gets the FSM row of that
    input: the three voltage ARRs, and nothing else."""
    arrs = _arrs("emu_traction")
    cat = catalogue_from_dict({"faults": {"inverter_output": {
        "component": "supply", "parameter": "supply.V_ll", "kind": "multiplicative",
        "severity": [-0.02, -0.002], "failure_rate": 15.0}}}, source="test.toml")
    dag = propagation_dag(arrs, cat)
    assert set(dag.successors("supply")) == {"ARR_supply.Se_a", "ARR_supply.Se_b",
                                             "ARR_supply.Se_c"}
    assert dag.nodes["supply"]["targets"] == ("supply.V_ph",)
    fsm = fault_signature_matrix(arrs)
    row = dict(zip(fsm.residuals, fsm.row("supply.V_ph"), strict=True))
    assert {r for r, m in row.items() if m} == set(component_signatures(dag)["supply"])


def test_drawing_highlights_ranked_paths_and_refuses_a_non_path(tmp_path):
    """The ranked paths of a query can be drawn on the DAG; a sequence that is not a
    path of the DAG is a clear error, not a silently wrong figure."""
    dag = propagation_dag(_arrs("dc_motor"))
    comp = next(n for n, a in dag.nodes(data="layer") if a == "component")
    res = next(iter(dag.successors(comp)))
    out = draw_propagation_dag(dag, tmp_path / "paths.png", highlight=[([comp, res], 0.4)],
                               posterior={comp: 0.4})
    assert out.stat().st_size > 0
    with pytest.raises(NetworkSpecificationError, match="is not a path of the DAG"):
        draw_propagation_dag(dag, tmp_path / "bad.png", highlight=[([res, comp], 0.1)])



# ---------------------------------------------------------------------------------------
# The PropagationDAG value
# ---------------------------------------------------------------------------------------


def test_build_propagation_dag_is_a_validated_value_equal_to_the_fsm():
    arrs = _arrs("dc_motor")
    dag = build_propagation_dag(arrs)
    assert isinstance(dag, PropagationDAG)
    assert dict(dag.signature) == _fsm_by_component(arrs)
    graph = propagation_dag(arrs)
    assert set(dag.digraph.edges) == set(graph.edges)
    assert dag.components == tuple(n for n, a in graph.nodes(data="layer") if a == "component")
    assert set(dag.residuals) == set(arrs.names)
    # every attribute is kept: the edge table is the same from either form
    assert dag_to_frame(dag).equals(dag_to_frame(graph))
    # the component-level FSM of the library is accepted as the expected signature
    PropagationDAG(graph, expected_signature=_fsm_by_component(arrs))
    with pytest.raises(nx.NetworkXError, match="Frozen graph"):
        dag.digraph.add_edge("magnet", "ARR_j_a")
    with pytest.raises(AttributeError):
        dag.components = ()  # type: ignore[misc]
    copy = dag.to_networkx()
    copy.add_node("extra", layer="component")
    assert "extra" not in dag.digraph


def _small(edges, layers):
    g = nx.DiGraph(edges)
    nx.set_node_attributes(g, layers, "layer")
    return g


@pytest.mark.parametrize(("graph", "expected", "match"), [
    (_small([("a", "v"), ("v", "w"), ("w", "v"), ("v", "R")],
            {"a": "component", "v": "variable", "w": "variable", "R": "residual"}),
     None, "cycle"),
    (_small([("a", "R")], {"a": "component", "R": "sensor"}), None, "layer"),
    (_small([("a", "R")], {"a": "component"}), None, "layer"),
    (_small([("a", "R1"), ("b", "R2")],
            {"a": "component", "b": "component", "R1": "residual", "R2": "residual"}),
     {"a": ["R1"], "b": ["R1"]}, r"component 'b' reaches \['R2'\], but the signature marks "
                                 r"\['R1'\]"),
    (_small([("a", "R1")], {"a": "component", "R1": "residual"}),
     {"a": ["R1"], "ghost": ["R1"]}, "names component 'ghost'"),
])
def test_propagation_dag_value_refuses_invalid_graphs(graph, expected, match):
    with pytest.raises(NetworkSpecificationError, match=match):
        PropagationDAG(graph, expected_signature=expected)


def test_a_fault_level_fsm_is_refused_as_expected_signature():
    arrs = _arrs("dc_motor")
    with pytest.raises(NetworkSpecificationError, match="component-level"):
        PropagationDAG(propagation_dag(arrs), expected_signature=fault_signature_matrix(arrs))


def test_network_builders_accept_the_value():
    from prognosis.learning import component_prior_cpds  # noqa: F401 - importable

    arrs = _arrs("dc_motor")
    dag = build_propagation_dag(arrs)
    assert set(validate_structure(dag).nodes) == set(dag.digraph.nodes)
