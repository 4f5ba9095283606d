"""Tests of prognosis.network: structure checks, CPDs, the wrapper, BIF/XMLBIF, fitting."""

from __future__ import annotations

import ast
import pathlib

import networkx as nx
import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from prognosis.exceptions import NetworkSpecificationError
from prognosis.inference import diagnose
from prognosis.network import (
    DEFAULT_STATES,
    PrognosisNetwork,
    TableCPD,
    build_prognosis_network,
    check_campaign_data,
    fit_tabular_cpds,
    load_network,
    save_network,
    validate_structure,
)

PACKAGE = pathlib.Path(__file__).resolve().parents[2] / "prognosis"


def layered(edges, layers, states=None):
    g = nx.DiGraph()
    for node, layer in layers.items():
        g.add_node(node, layer=layer)
        if states and node in states:
            g.nodes[node]["states"] = states[node]
    g.add_edges_from(edges)
    return g


def two_fault_structure():
    return layered(
        [("a", "w"), ("b", "w"), ("w", "R1"), ("a", "R2"), ("b", "R2")],
        {"a": "component", "b": "component", "w": "variable", "R1": "residual", "R2": "residual"},
    )


# ---------------------------------------------------------------------------------------
# Import rule
# ---------------------------------------------------------------------------------------


def test_only_network_module_imports_pgmpy():
    """Product rule: pgmpy is imported in one adapter module only (prognosis/network.py)."""
    offenders = []
    for path in sorted(PACKAGE.rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            if any(n == "pgmpy" or n.startswith("pgmpy.") for n in names):
                offenders.append(path.relative_to(PACKAGE).as_posix())
    assert sorted(set(offenders)) == ["network.py"]


# ---------------------------------------------------------------------------------------
# Structure
# ---------------------------------------------------------------------------------------


def test_validate_structure_fills_default_states_in_layer_order():
    g = validate_structure(two_fault_structure())
    assert list(g.nodes) == ["a", "b", "w", "R1", "R2"]  # layer order
    assert g.nodes["a"]["states"] == DEFAULT_STATES["component"] == ("ok", "faulty")
    assert g.nodes["w"]["states"] == ("low", "normal", "high")
    assert g.nodes["R1"]["states"] == ("0", "1")
    assert nx.is_frozen(g)


def _cyclic():
    g = layered(
        [("v1", "v2"), ("v2", "v1"), ("c", "v1")],
        {"c": "component", "v1": "variable", "v2": "variable"},
    )
    return g


STRUCTURE_ERRORS = [
    (lambda: nx.MultiDiGraph(), r"expected a networkx\.DiGraph, found MultiDiGraph"),
    (lambda: nx.Graph(), r"expected a networkx\.DiGraph, found Graph"),
    (lambda: nx.DiGraph(), r"the graph has no nodes"),
    (_cyclic, r"cycle: v1 -> v2 -> v1|cycle: v2 -> v1 -> v2"),
    (lambda: nx.DiGraph([("a", "b")]), r"node 'a': no 'layer' attribute; expected one of"),
    (lambda: layered([], {"a": "fault"}), r"node 'a': layer 'fault' is unknown"),
    (
        lambda: layered([("a", "b")], {"a": "component", "b": "component"}),
        r"component 'b' has parent 'a'; components must be roots",
    ),
    (
        lambda: layered(
            [("c", "r"), ("r", "v")], {"c": "component", "r": "residual", "v": "variable"}
        ),
        r"residual 'r' has child 'v'; residuals must be leaves",
    ),
    (lambda: layered([], {"v": "variable"}), r"variable 'v' has no parent"),
    (lambda: layered([], {"bad name": "component"}), r"node 'bad name': name must be"),
    (lambda: layered([], {"c": "component"}, {"c": ("ok",)}), r"1 state\(s\).*at least two"),
    (lambda: layered([], {"c": "component"}, {"c": "ok"}), r"states must be a sequence"),
    (lambda: layered([], {"c": "component"}, {"c": ("ok", "ok")}), r"are not unique"),
    (
        lambda: layered([], {"c": "component"}, {"c": ("ok", "bad-state")}),
        r"state 'bad-state' must be a string of letters, digits or '_'",
    ),
    (
        lambda: layered([], {"c": "component"}, {"c": ("good", "faulty")}),
        r"component 'c': states \('good', 'faulty'\) lack the nominal state 'ok'",
    ),
]


@pytest.mark.parametrize(("make", "match"), STRUCTURE_ERRORS)
def test_validate_structure_errors(make, match):
    with pytest.raises(NetworkSpecificationError, match=match):
        validate_structure(make())


# ---------------------------------------------------------------------------------------
# TableCPD
# ---------------------------------------------------------------------------------------

CPD_ERRORS = [
    (
        dict(
            node="R",
            states=("0", "1"),
            values=[[0.5, 0.5], [0.5, 0.5]],
            parents=("a",),
            parent_states=(),
        ),
        r"CPD of node 'R': 1 parents but 0 parent state tuples",
    ),
    (
        dict(
            node="R",
            states=("0", "1"),
            values=[[0.5], [0.5]],
            parents=("a",),
            parent_states=(("ok", "faulty"),),
        ),
        r"CPD of node 'R': values have shape \(2, 1\); expected \(2, 2\)",
    ),
    (
        dict(node="c", states=("ok", "faulty"), values=[1.2, -0.2]),
        r"CPD of node 'c': values must be finite and non-negative",
    ),
    (
        dict(node="c", states=("ok", "faulty"), values=[np.nan, 1.0]),
        r"CPD of node 'c': values must be finite",
    ),
    (
        dict(
            node="R",
            states=("0", "1"),
            values=[[0.5, 0.5], [0.5, 0.6]],
            parents=("a",),
            parent_states=(("ok", "faulty"),),
        ),
        r"CPD of node 'R': column 1 \(a=faulty\) sums to 1\.1.*; expected 1",
    ),
]


@pytest.mark.parametrize(("kwargs", "match"), CPD_ERRORS)
def test_table_cpd_errors(kwargs, match):
    with pytest.raises(NetworkSpecificationError, match=match):
        TableCPD(**kwargs)


def test_table_cpd_is_an_immutable_value():
    values = np.array([[0.9, 0.2], [0.1, 0.8]])
    cpd = TableCPD("R", ("0", "1"), values, parents=("a",), parent_states=(("ok", "faulty"),))
    values[0, 0] = 0.0  # the CPD holds its own copy
    assert cpd.values[0, 0] == 0.9
    assert not cpd.values.flags.writeable
    with pytest.raises(ValueError):
        cpd.values[0, 0] = 1.0
    twin = TableCPD(
        "R", ["0", "1"], [[0.9, 0.2], [0.1, 0.8]], parents=["a"], parent_states=[["ok", "faulty"]]
    )
    assert cpd == twin and hash(cpd) == hash(twin)
    assert cpd != TableCPD(
        "R", ("0", "1"), [[0.9, 0.3], [0.1, 0.7]], parents=("a",), parent_states=(("ok", "faulty"),)
    )


def test_table_cpd_columns_follow_c_order_of_parents():
    values = np.array([[0.1, 0.2, 0.3, 0.4, 0.5, 0.6], [0.9, 0.8, 0.7, 0.6, 0.5, 0.4]])
    cpd = TableCPD(
        "R",
        ("0", "1"),
        values,
        parents=("a", "w"),
        parent_states=(("ok", "faulty"), ("low", "normal", "high")),
    )
    assert cpd.column_index({"a": "faulty", "w": "low"}) == 3
    assert cpd.column({"a": "ok", "w": "high"}) == {"0": 0.3, "1": 0.7}
    frame = cpd.to_frame()
    assert list(frame.columns) == ["a", "w", "state", "probability"]
    assert frame.iloc[4].tolist() == ["ok", "high", "0", 0.3]
    with pytest.raises(NetworkSpecificationError, match=r"no state given for parent 'w'"):
        cpd.column({"a": "ok"})
    with pytest.raises(
        NetworkSpecificationError, match=r"parent 'w' has no state 'mid'; expected one of"
    ):
        cpd.column({"a": "ok", "w": "mid"})


# ---------------------------------------------------------------------------------------
# build_prognosis_network
# ---------------------------------------------------------------------------------------


def simple_cpds():
    return {
        "a": TableCPD("a", ("ok", "faulty"), [0.9, 0.1]),
        "R": TableCPD(
            "R",
            ("0", "1"),
            [[0.95, 0.2], [0.05, 0.8]],
            parents=("a",),
            parent_states=(("ok", "faulty"),),
        ),
    }


def simple_structure():
    return layered([("a", "R")], {"a": "component", "R": "residual"})


BUILD_ERRORS = [
    (lambda c: c.pop("R"), {}, r"node 'R' has no CPD; expected one per node"),
    (
        lambda c: c.update(x=TableCPD("x", ("ok", "faulty"), [0.5, 0.5])),
        {},
        r"CPD given for node 'x', which is not in the structure",
    ),
    (
        lambda c: c.update(R=TableCPD("R", ("0", "1"), [0.5, 0.5])),
        {},
        r"CPD of node 'R': parents \(\); expected \('a',\) \(structure\)",
    ),
    (
        lambda c: c.update(a=TableCPD("a", ("faulty", "ok"), [0.1, 0.9])),
        {},
        r"CPD of node 'a': states \('faulty', 'ok'\); expected \('ok', 'faulty'\)",
    ),
    (
        lambda c: c.update(
            R=TableCPD(
                "R",
                ("0", "1"),
                [[0.9, 0.2], [0.1, 0.8]],
                parents=("a",),
                parent_states=(("faulty", "ok"),),
            )
        ),
        {},
        r"CPD of node 'R': parent 'a' states \('faulty', 'ok'\); expected \('ok', 'faulty'\)",
    ),
    (lambda c: c.update(R=c["a"]), {}, r"CPD given for node 'R' is the CPD of node 'a'"),
    (lambda c: c.update(R=np.ones(2)), {}, r"CPD of node 'R': expected a TableCPD, found"),
    (lambda c: None, {"name": "my net"}, r"network name 'my net': expected letters"),
]


@pytest.mark.parametrize(("mutate", "kwargs", "match"), BUILD_ERRORS)
def test_build_errors(mutate, kwargs, match):
    cpds = simple_cpds()
    mutate(cpds)
    with pytest.raises(NetworkSpecificationError, match=match):
        build_prognosis_network(simple_structure(), cpds, **kwargs)


def test_network_records_layers_and_hides_its_constructor(builders):
    net = builders.diagnosis_shaped(3, 4, 2, seed=3)
    assert net.components == ("C00", "C01", "C02")
    assert net.variables == ("V00", "V01")
    assert net.residuals == ("R00", "R01", "R02", "R03")
    assert set(net.layers.values()) == {"component", "variable", "residual"}
    assert net.has_layers
    assert net.nominal_state("V00") == "normal"
    with pytest.raises(TypeError, match="build_prognosis_network"):
        PrognosisNetwork(None, {})
    with pytest.raises(TypeError):
        hash(net)
    with pytest.raises(AttributeError, match=r"PrognosisNetwork is read-only: cannot set 'name'"):
        net.name = "other"
    with pytest.raises(NetworkSpecificationError, match=r"unknown node 'nope'"):
        net.cpd("nope")
    with pytest.raises(NetworkSpecificationError, match=r"node 'R00': unknown state '2'"):
        net.check_state("R00", 2)


def test_cpd_parent_order_is_kept(builders):
    """A CPD given with parents in any order is stored in that order, values intact."""
    structure = layered(
        [("a", "R"), ("b", "R")], {"a": "component", "b": "component", "R": "residual"}
    )
    values = np.array([[0.99, 0.3, 0.4, 0.1], [0.01, 0.7, 0.6, 0.9]])
    cpds = {
        "a": TableCPD("a", ("ok", "faulty"), [0.8, 0.2]),
        "b": TableCPD("b", ("ok", "faulty"), [0.7, 0.3]),
        "R": TableCPD(
            "R", ("0", "1"), values, parents=("b", "a"), parent_states=(("ok", "faulty"),) * 2
        ),
    }
    net = build_prognosis_network(structure, cpds)
    assert net.parents["R"] == ("b", "a")
    assert net.cpd("R").column({"a": "ok", "b": "faulty"}) == {"0": 0.4, "1": 0.6}


# ---------------------------------------------------------------------------------------
# BIF / XMLBIF
# ---------------------------------------------------------------------------------------


def assert_same_network(a, b, tol=1e-12):
    assert a.nodes == b.nodes
    assert dict(a.layers) == dict(b.layers)
    assert dict(a.states) == dict(b.states)
    for node in a.nodes:
        ca, cb = a.cpd(node), b.cpd(node)
        assert set(ca.parents) == set(cb.parents)
        # compare column by column through parent assignments (file order may differ)
        for config in (
            ca.to_frame()
            .drop(columns=["state", "probability"])
            .drop_duplicates()
            .to_dict("records")
        ):
            pa, pb = ca.column(config), cb.column(config)
            assert pa.keys() == pb.keys()
            assert max(abs(pa[s] - pb[s]) for s in pa) <= tol


@pytest.mark.parametrize("suffix", [".bif", ".xml", ".xmlbif"])
@settings(
    max_examples=8,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(seed=st.integers(0, 2**32 - 1), n_nodes=st.integers(3, 7))
def test_round_trip_preserves_cpds(builders, tmp_path, suffix, seed, n_nodes):
    rng = np.random.default_rng(seed)
    net = builders.random_layered(rng, n_nodes)
    path = save_network(net, tmp_path / f"net{suffix}")
    back = load_network(path)
    assert back.name == net.name
    assert_same_network(net, back)


def test_round_trip_is_exact_for_awkward_floats(tmp_path):
    p = 1.0 / 3.0
    tiny = 1.2345678901234567e-17
    cpds = {
        "a": TableCPD("a", ("ok", "faulty"), [1 - tiny, tiny]),
        "R": TableCPD(
            "R",
            ("0", "1"),
            [[p, 1 - p], [1 - p, p]],
            parents=("a",),
            parent_states=(("ok", "faulty"),),
        ),
    }
    net = build_prognosis_network(simple_structure(), cpds)
    for name in ("n.bif", "n.xml"):
        back = load_network(save_network(net, tmp_path / name))
        for node in net.nodes:
            np.testing.assert_array_equal(back.cpd(node).values, net.cpd(node).values)


FOREIGN_BIF = """// written by hand, as another tool would
network "Dog-Problem" {
}
variable light_on {
  type discrete [ 2 ] { true, false };
}
variable bowel_problem {
  type discrete [ 2 ] { true, false };
  property position = (10, 20) ;
}
variable dog_out {
  type discrete [ 2 ] { true, false };
}
variable hear_bark {
  type discrete [ 2 ] { true, false };
}
probability ( light_on ) {
  table 0.6, 0.4 ;
}
probability ( bowel_problem ) {
  table 0.01, 0.99 ;
}
probability ( dog_out | bowel_problem ) {
  (true) 0.97, 0.03;
  (false) 0.3, 0.7;
}
probability ( hear_bark | dog_out ) {
  (true) 0.7, 0.3;
  (false) 0.01, 0.99;
}
"""


def test_fast_bif_grammar_reads_like_pgmpys_own_reader(tmp_path):
    """Our BIF reader only swaps pgmpy's slow unicode word grammar for a regex."""
    from pgmpy.readwrite import BIFReader  # the test may import pgmpy; the package not

    net = load_network(_write(tmp_path / "dog.bif", FOREIGN_BIF))
    stock = BIFReader(string=FOREIGN_BIF).get_model()
    for node in net.nodes:
        cpd = stock.get_cpds(node)
        assert net.parents[node] == tuple(cpd.variables[1:])
        assert net.states[node] == tuple(cpd.state_names[node])
        np.testing.assert_array_equal(net.cpd(node).values, cpd.get_values())


def test_load_foreign_bif_without_layers(tmp_path):
    path = tmp_path / "dog.bif"
    path.write_text(FOREIGN_BIF)
    net = load_network(path)
    assert not net.has_layers
    assert net.components == ()
    assert set(net.nodes) == {"light_on", "bowel_problem", "dog_out", "hear_bark"}
    d = diagnose(net, {"hear_bark": "true"}, explanation="map")
    # default targets: every unobserved node; brute force by hand
    p_dog = 0.01 * 0.97 + 0.99 * 0.3
    p_bark = p_dog * 0.7 + (1 - p_dog) * 0.01
    assert d.probability("dog_out", "true") == pytest.approx(p_dog * 0.7 / p_bark, abs=1e-12)
    assert set(d.map) == {"light_on", "bowel_problem", "dog_out"}
    pg = diagnose(net, {"hear_bark": "true"}, engine="pgmpy", explanation="map")
    assert dict(pg.map) == dict(d.map)

    inferred = load_network(path, infer_layers=True)
    assert inferred.components == ("bowel_problem", "light_on")
    assert inferred.variables == ("dog_out",)
    assert inferred.residuals == ("hear_bark",)
    assert inferred.nominal_state("light_on") is None  # no 'ok' state in a foreign file


def test_foreign_xmlbif_with_properties(tmp_path):
    path = tmp_path / "dog.xml"
    save_network(load_network(_write(tmp_path / "d.bif", FOREIGN_BIF)), path)
    text = path.read_text().replace("<PROPERTY />", "<PROPERTY>position = (1, 2)</PROPERTY>")
    text = text.replace(
        "<NAME>light_on</NAME>", "<NAME>light_on</NAME>\n<PROPERTY>no equals sign</PROPERTY>", 1
    )
    path.write_text(text)
    net = load_network(path)
    assert len(net.nodes) == 4 and not net.has_layers


def _write(path, text):
    path.write_text(text)
    return path


def test_renormalises_foreign_rounding(tmp_path):
    text = FOREIGN_BIF.replace("table 0.6, 0.4 ;", "table 0.333, 0.666 ;")
    net = load_network(_write(tmp_path / "r.bif", text))
    assert net.cpd("light_on").column()["true"] == pytest.approx(0.333 / 0.999, abs=1e-15)


LOAD_ERRORS = [
    ("missing.bif", None, r"network file '.*missing\.bif' does not exist"),
    ("net.txt", "x", r"network file '.*net\.txt': cannot tell the format from suffix '\.txt'"),
    ("empty.bif", "network x {\n}\n", r"'.*empty\.bif' is not a valid BIF file: it declares no"),
    (
        "junk.bif",
        "variable a {\n type discrete [ 2 ] { x, y };\n}\nprobability ( a ) {\n table 0.5 ;\n}\n",
        r"network file '.*junk\.bif' is not a valid BIF file: ",
    ),
    ("junk.xml", "<BIF><NETWORK><NAME>x</NAME", r"'.*junk\.xml' is not a valid XMLBIF file: "),
    (
        "undeclared.bif",
        "network x {\n}\nprobability ( ghost ) {\n  table 0.5, 0.5 ;\n}\n",
        r"^network file '.*undeclared\.bif' is not a valid BIF file: undeclared name 'ghost'$",
    ),
    (
        "nocpd.bif",
        "network x {\n}\nvariable a {\n  type discrete [ 2 ] { x, y };\n}\n",
        r"network file '.*nocpd\.bif': variable 'a' has no probability table",
    ),
    (
        "sum.bif",
        FOREIGN_BIF.replace("table 0.6, 0.4 ;", "table 0.6, 0.6 ;"),
        r"network file '.*sum\.bif': variable 'light_on' column 0 sums to 1\.2; expected 1",
    ),
    (
        "neg.bif",
        FOREIGN_BIF.replace("table 0.6, 0.4 ;", "table 1.5, -0.5 ;"),
        r"network file '.*neg\.bif' is not a valid BIF file: CPD values must be non-negative",
    ),
]


@pytest.mark.parametrize(("name", "text", "match"), LOAD_ERRORS)
def test_load_errors_name_the_file(tmp_path, name, text, match):
    path = tmp_path / name
    if text is not None:
        path.write_text(text)
    with pytest.raises(NetworkSpecificationError, match=match) as info:
        load_network(path)
    assert "\n" not in str(info.value)


def test_load_rejects_recorded_layers_that_break_the_rules(tmp_path):
    net = build_prognosis_network(simple_structure(), simple_cpds())
    path = save_network(net, tmp_path / "n.bif")
    path.write_text(path.read_text().replace("layer = residual", "layer = component"))
    with pytest.raises(
        NetworkSpecificationError,
        match=r"network file '.*n\.bif': component 'R': states \('0', '1'\) lack",
    ):
        load_network(path)
    path.write_text(path.read_text().replace("0, 1", "ok, faulty"))
    with pytest.raises(
        NetworkSpecificationError, match=r"network file '.*n\.bif': component 'R' has parent 'a'"
    ):
        load_network(path)


def test_save_errors(tmp_path):
    net = build_prognosis_network(simple_structure(), simple_cpds())
    with pytest.raises(NetworkSpecificationError, match=r"format 'uai' is unknown"):
        save_network(net, tmp_path / "n.uai", format="uai")
    with pytest.raises(NetworkSpecificationError, match=r"cannot write"):
        save_network(net, tmp_path / "no" / "such" / "dir.bif")
    foreign = load_network(_write(tmp_path / "d.bif", FOREIGN_BIF.replace("true", "tr-ue")))
    with pytest.raises(
        NetworkSpecificationError, match=r"node '.*' state 'tr-ue' cannot be written as XMLBIF"
    ):
        save_network(foreign, tmp_path / "d.xml")
    back = load_network(save_network(foreign, tmp_path / "d2.bif"))  # BIF carries hyphens
    assert back.states["light_on"] == ("tr-ue", "false")


# ---------------------------------------------------------------------------------------
# Campaign data and fitting
# ---------------------------------------------------------------------------------------


DATA_ERRORS = [
    (lambda df: df.iloc[0:0], r"campaign data: the table has no rows"),
    (lambda df: df.drop(columns=["R"]), r"campaign data: no column for node 'R'"),
    (
        lambda df: df.assign(R=["0", None, "1", "0"]),
        r"column 'R': missing value in row 1; expected a state name",
    ),
    (lambda df: df.assign(R=[0.0, 1.0, 1.0, 0.0]), r"column 'R': dtype float64 cannot hold"),
    (
        lambda df: df.assign(a=["ok", "broken", "ok", "ok"]),
        r"column 'a': unknown state 'broken'; expected one of \('ok', 'faulty'\)",
    ),
]


@pytest.mark.parametrize(("mutate", "match"), DATA_ERRORS)
def test_campaign_data_errors(mutate, match):
    df = pd.DataFrame(
        {"a": ["ok", "faulty", "faulty", "ok"], "R": ["0", "1", "1", "0"], "seed": [1, 2, 3, 4]}
    )
    with pytest.raises(NetworkSpecificationError, match=match):
        check_campaign_data(simple_structure(), mutate(df))


def test_campaign_data_subset_and_recheck():
    df = pd.DataFrame({"a": ["ok", "faulty"], "R": [0, 1]})
    only = check_campaign_data(simple_structure(), df, nodes=["R"])
    assert list(only.columns) == ["R"]
    checked = check_campaign_data(simple_structure(), df)
    assert list(checked["a"].cat.categories) == ["ok", "faulty"]
    again = check_campaign_data(simple_structure(), checked)
    assert again.equals(checked)
    with pytest.raises(
        NetworkSpecificationError, match=r"^campaign data: 'zz' is not a node of the structure$"
    ):
        check_campaign_data(simple_structure(), df, nodes=["zz"])


def test_campaign_data_accepts_integer_flags_and_ignores_extra_columns():
    df = pd.DataFrame({"seed": [7, 8], "R": [0, 1], "a": ["ok", "faulty"]})
    out = check_campaign_data(simple_structure(), df)
    assert list(out.columns) == ["a", "R"]
    assert out["R"].tolist() == ["0", "1"]


def test_bdeu_matches_hand_computation():
    """BDeu: theta_ijk = (N_ijk + ESS/(r q)) / (N_ij + ESS/q) (Heckerman et al. 1995)."""
    structure = two_fault_structure()
    rows = (
        [("ok", "ok", "normal", "0", "0")] * 40
        + [("ok", "ok", "normal", "0", "1")] * 2
        + [("faulty", "ok", "high", "1", "1")] * 7
        + [("faulty", "ok", "low", "0", "1")]
        + [("ok", "faulty", "low", "1", "1")] * 3
    )
    df = pd.DataFrame(rows, columns=["a", "b", "w", "R1", "R2"])
    ess = 6.0
    cpds = fit_tabular_cpds(structure, df, equivalent_sample_size=ess)
    w = cpds["w"]
    assert w.parents == ("a", "b")
    r, q = 3, 4
    alpha = ess / (r * q)
    # (a=faulty, b=ok): counts low 1, normal 0, high 7
    expected = np.array([1 + alpha, 0 + alpha, 7 + alpha]) / (8 + r * alpha)
    np.testing.assert_allclose(
        list(w.column({"a": "faulty", "b": "ok"}).values()), expected, rtol=0, atol=1e-15
    )
    # (a=faulty, b=faulty) never seen: the BDeu prior makes that column uniform
    np.testing.assert_allclose(
        list(w.column({"a": "faulty", "b": "faulty"}).values()), [1 / 3] * 3, rtol=0, atol=1e-15
    )
    r1 = cpds["R1"]  # parent w, r=2, q=3
    alpha = ess / 6
    np.testing.assert_allclose(
        list(r1.column({"w": "low"}).values()),
        np.array([1 + alpha, 3 + alpha]) / (4 + 2 * alpha),
        atol=1e-15,
    )
    for cpd in cpds.values():
        np.testing.assert_allclose(cpd.values.sum(axis=0), 1.0, rtol=0, atol=1e-12)


def test_dirichlet_pseudo_counts_shape_unseen_columns():
    structure = simple_structure()
    df = pd.DataFrame({"a": ["ok"] * 10, "R": ["0"] * 9 + ["1"]})
    prior = np.array([[9.0, 1.0], [1.0, 9.0]])  # R: states x (a=ok, a=faulty)
    cpds = fit_tabular_cpds(structure, df, prior_type="dirichlet", pseudo_counts={"R": prior})
    # a=faulty unseen: the normalised pseudo counts, not a uniform column
    assert cpds["R"].column({"a": "faulty"}) == pytest.approx({"0": 0.1, "1": 0.9}, abs=1e-15)
    assert cpds["R"].column({"a": "ok"}) == pytest.approx(
        {"0": (9 + 9) / 20, "1": (1 + 1) / 20}, abs=1e-15
    )
    # nodes missing from the mapping get the K2 prior (1 per cell)
    assert cpds["a"].column() == pytest.approx({"ok": 11 / 12, "faulty": 1 / 12}, abs=1e-15)


FIT_ERRORS = [
    (dict(prior_type="MLE"), r"prior_type 'MLE' is unknown; expected 'BDeu' or 'dirichlet'"),
    (dict(equivalent_sample_size=0), r"equivalent_sample_size 0: expected a positive number"),
    (
        dict(prior_type="dirichlet", pseudo_counts=0.0),
        r"node 'a': pseudo_counts must be positive and finite",
    ),
    (
        dict(prior_type="dirichlet", pseudo_counts=None),
        r"node 'a': the dirichlet prior needs pseudo_counts",
    ),
    (
        dict(prior_type="dirichlet", pseudo_counts={"R": np.ones((2, 3))}),
        r"node 'R': pseudo_counts have shape \(2, 3\); expected \(2, 2\)",
    ),
    (dict(nodes=["zz"]), r"cannot fit CPD of unknown node 'zz'"),
]


@pytest.mark.parametrize(("kwargs", "match"), FIT_ERRORS)
def test_fit_errors(kwargs, match):
    df = pd.DataFrame({"a": ["ok", "faulty"], "R": ["0", "1"]})
    with pytest.raises(NetworkSpecificationError, match=match):
        fit_tabular_cpds(simple_structure(), df, **kwargs)


def test_bif_reader_override_is_needed_for_speed(tmp_path):
    """Why network.py hands pgmpy's BIFReader our grammar: pgmpy 1.1.2 rebuilds a
    unicode word of ~130,000 characters on every reader (about 2 s per file, measured
    1.9 s on the project machine); with the grammar built once a small file reads in
    milliseconds.  Three reads must take well under one stock read; if pgmpy fixes its
    grammar, this test still passes and the override can go."""
    import time

    path = _write(tmp_path / "dog.bif", FOREIGN_BIF)
    load_network(path)  # the grammar is built once per process
    start = time.perf_counter()
    for _ in range(3):
        load_network(path)
    assert time.perf_counter() - start < 1.5


def test_bif_declaring_a_variable_twice_is_refused_in_one_line(tmp_path):
    block = FOREIGN_BIF[FOREIGN_BIF.index("variable dog_out"):]
    block = block[: block.index("}") + 1]
    path = _write(tmp_path / "twice.bif", FOREIGN_BIF + "\n" + block + "\n")
    with pytest.raises(NetworkSpecificationError) as info:
        load_network(path)
    message = str(info.value)
    assert message == f"network file '{path}' declares variable 'dog_out' twice"


def test_network_file_limits_are_checked_before_parsing(tmp_path):
    path = _write(tmp_path / "dog.bif", FOREIGN_BIF)
    with pytest.raises(NetworkSpecificationError, match=r"dog\.bif' is .* MB; the limit is "
                       r".*MAX_NETWORK_FILE_BYTES"):
        load_network(path, max_bytes=100)
    with pytest.raises(NetworkSpecificationError, match=r"declares 4 variables; the limit is 3 "
                       r"\(max_variables"):
        load_network(path, max_variables=3)
    assert load_network(path, max_variables=4).nodes


TABLE_BIF = """network t {
}
variable a {
  type discrete [ 2 ] { ok, faulty };
}
variable b {
  type discrete [ 3 ] { low, normal, high };
}
variable c {
  type discrete [ 2 ] { ok, faulty };
}
variable v {
  type discrete [ 3 ] { low, normal, high };
}
probability ( a ) {
  table 0.99,0.01;
}
probability ( b ) {
  table 2.5e-1 0.5 , 0.25 ;
}
probability ( c ) {
  table 0.9, 0.1 ;
}
probability ( v | c, a, b ) {
  (faulty, ok, low) 0.1, 0.2, 0.7;
  ( ok , ok , normal ) 0.05,0.9,0.05;
  (ok, faulty, high) 1e-3, 0.998, 1E-3;
  (ok, ok, low) 0.2, 0.6, 0.2;
  (ok, ok, high) 0.2, 0.6, 0.2;
  (ok, faulty, low) 0.3, 0.4, 0.3;
  (ok, faulty, normal) 0.3, 0.4, 0.3;
  (faulty, ok, normal) 0.1, 0.8, 0.1;
  (faulty, ok, high) 0.7, 0.2, 0.1;
  (faulty, faulty, low) 0.6, 0.3, 0.1;
  (faulty, faulty, normal) 0.5, 0.4, 0.1;
  (faulty, faulty, high) 0.4, 0.4, 0.2;
}
"""


def test_fast_table_rows_read_like_pgmpys_own_reader(tmp_path):
    """Rows out of order, odd spacing, commas or blanks, exponents: the one-regex row of
    our grammar gives the same tables as pgmpy's token grammar."""
    from pgmpy.readwrite import BIFReader

    net = load_network(_write(tmp_path / "t.bif", TABLE_BIF))
    stock = BIFReader(string=TABLE_BIF).get_model()
    for node in net.nodes:
        cpd = stock.get_cpds(node)
        assert net.parents[node] == tuple(cpd.variables[1:])
        np.testing.assert_array_equal(net.cpd(node).values, cpd.get_values())
    assert net.cpd("v").column({"c": "ok", "a": "faulty", "b": "high"}) == {
        "low": 1e-3, "normal": 0.998, "high": 1e-3}


def test_a_large_table_reads_in_seconds(tmp_path):
    """A 16,384-column table (1.6 MB): half a minute with pgmpy's token grammar."""
    import itertools
    import time

    parents = [f"c{i}" for i in range(14)]
    parts = ["network big {\n}\n"]
    parts += [f"variable {p} {{\n  type discrete [ 2 ] {{ ok, faulty }};\n}}\n" for p in parents]
    parts.append("variable R {\n  type discrete [ 2 ] { 0, 1 };\n}\n")
    parts += [f"probability ( {p} ) {{\n  table 0.99, 0.01 ;\n}}\n" for p in parents]
    parts.append(f"probability ( R | {', '.join(parents)} ) {{\n")
    parts += [f"  ({', '.join(cfg)}) 0.9, 0.1;\n"
              for cfg in itertools.product(("ok", "faulty"), repeat=len(parents))]
    parts.append("}\n")
    path = _write(tmp_path / "big.bif", "".join(parts))
    start = time.perf_counter()
    net = load_network(path)
    assert time.perf_counter() - start < 10
    assert net.cpd("R").values.shape == (2, 2 ** 14)
