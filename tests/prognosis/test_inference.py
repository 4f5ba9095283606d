"""Tests of prognosis.inference against brute-force enumeration and across engines."""

from __future__ import annotations

import itertools
import json

import networkx as nx
import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from prognosis import engines
from prognosis.exceptions import InferenceError, NetworkSpecificationError
from prognosis.inference import Diagnosis, diagnose, diagnose_batch, propagation_paths
from prognosis.network import TableCPD, build_prognosis_network, load_network, save_network

TOL = 1e-9


def draw_evidence(rng, net, p_hard=0.4, p_soft=0.2):
    hard, soft = {}, {}
    for node in net.nodes:
        if rng.random() < p_hard:
            hard[node] = net.states[node][int(rng.integers(len(net.states[node])))]
        elif rng.random() < p_soft:
            soft[node] = tuple(float(x) for x in rng.random(len(net.states[node])) + 0.01)
    return hard, soft


# ---------------------------------------------------------------------------------------
# Brute force on small random networks (hypothesis)
# ---------------------------------------------------------------------------------------


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**32 - 1),
    n_nodes=st.integers(3, 6),
    zeros=st.sampled_from([0.0, 0.0, 0.3]),
    engine=st.sampled_from(["pyagrum", "pyagrum-ss", "pgmpy"]),
)
def test_posteriors_and_explanations_match_enumeration(
    builders, oracle, seed, n_nodes, zeros, engine
):
    rng = np.random.default_rng(seed)
    net = builders.random_layered(rng, n_nodes, zero_fraction=zeros)
    brute = oracle(net)
    hard, soft = draw_evidence(rng, net)
    p_evidence = brute.evidence_probability(hard, soft)
    if p_evidence == 0.0:
        with pytest.raises(InferenceError, match=r"has probability zero"):
            diagnose(net, hard, soft_evidence=soft, engine=engine)
        return
    for explanation in ("mpe", "map"):
        d = diagnose(
            net,
            hard,
            soft_evidence=soft,
            engine=engine,
            targets=net.nodes,
            explanation=explanation,
            evidence_probability=True,
        )
        for node in net.nodes:
            got = np.array(list(d.marginal(node).values()))
            np.testing.assert_allclose(got, brute.posterior(node, hard, soft), rtol=0, atol=TOL)
            assert np.all(got >= 0) and np.all(got <= 1 + TOL)
        if engine != "pgmpy":
            assert d.evidence_probability == pytest.approx(p_evidence, rel=1e-9, abs=0)
        else:
            assert d.evidence_probability is None
        unobserved_components = [c for c in net.components if c not in hard]
        if explanation == "mpe":
            expected = brute.mpe_probability(hard, soft)
        elif unobserved_components:
            expected = brute.map_probability(unobserved_components, hard, soft)
        else:
            expected = 1.0
        assert d.map_probability == pytest.approx(expected, abs=TOL)
        assert set(d.map) == set(unobserved_components)
        if explanation == "map":  # the reported assignment attains the maximum
            assert brute.probability_of(dict(d.map), hard, soft) == pytest.approx(expected, abs=TOL)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**32 - 1),
    n_nodes=st.integers(3, 6),
    engine=st.sampled_from(["pyagrum", "pyagrum-ss", "pgmpy"]),
)
def test_propagation_path_scores_match_enumeration(builders, oracle, seed, n_nodes, engine):
    """Score = max over abnormal states of P(path nodes | e) (the documented definition)."""
    rng = np.random.default_rng(seed)
    net = builders.random_layered(rng, n_nodes)
    brute = oracle(net)
    hard, soft = draw_evidence(rng, net, p_hard=0.5)
    for r in net.residuals:  # make sure something is alarmed
        if rng.random() < 0.7:
            hard[r] = "1"
    soft = {n: v for n, v in soft.items() if n not in hard}
    table = propagation_paths(net, hard, soft_evidence=soft, engine=engine, top=None)
    expected = {}
    g = net.to_digraph()
    for c in net.components:
        for r in net.residuals:
            if hard.get(r) != "1":
                continue
            for path in nx.all_simple_paths(g, c, r):
                if all(net.layers[n] == "variable" for n in path[1:-1]):
                    score = brute.path_score(path[:-1], hard, soft)
                    if score > 0:
                        expected[" -> ".join(path)] = score
    assert set(table["path"]) == set(expected)
    for path, p in zip(table["path"], table["probability"], strict=True):
        assert p == pytest.approx(expected[path], abs=TOL)
    assert list(table["rank"]) == list(range(1, len(table) + 1))
    assert list(table["probability"]) == sorted(table["probability"], reverse=True)


# ---------------------------------------------------------------------------------------
# pgmpy VE against pyAgrum on a larger diagnosis-shaped network
# ---------------------------------------------------------------------------------------


def test_engines_agree_on_a_20_component_network(builders):
    net = builders.diagnosis_shaped(20, 40, 6, seed=11)
    rng = np.random.default_rng(5)
    for _ in range(2):
        evidence = {r: str(int(rng.random() < 0.15)) for r in net.residuals}
        slow = diagnose(net, evidence, engine="pgmpy", explanation="none")
        for engine in ("pyagrum", "pyagrum-ss"):
            fast = diagnose(net, evidence, engine=engine, explanation="none")
            assert list(fast.posterior["node"]) == list(slow.posterior["node"])
            np.testing.assert_allclose(
                fast.posterior["probability"], slow.posterior["probability"], rtol=0, atol=TOL
            )
    # soft evidence on a variable node, a few residuals unobserved
    soft = {"V02": (0.2, 0.1, 1.0)}
    partial = {r: s for r, s in list(evidence.items())[::2]}
    fast = diagnose(net, partial, soft_evidence=soft, explanation="none")
    slow = diagnose(net, partial, soft_evidence=soft, engine="pgmpy", explanation="none")
    np.testing.assert_allclose(
        fast.posterior["probability"], slow.posterior["probability"], rtol=0, atol=TOL
    )


def test_map_on_components_agrees_across_engines(builders):
    net = builders.diagnosis_shaped(8, 12, 0, seed=2)
    evidence = {r: "0" for r in net.residuals} | {"R03": "1", "R07": "1"}
    fast = diagnose(net, evidence, explanation="map")
    slow = diagnose(net, evidence, engine="pgmpy", explanation="map")
    assert dict(fast.map) == dict(slow.map)
    assert fast.map_probability == pytest.approx(slow.map_probability, abs=TOL)


# ---------------------------------------------------------------------------------------
# The cached engine
# ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("engine_name", ["pyagrum", "pyagrum-ss"])
def test_cached_engine_is_reused_and_evidence_changes_are_exact(builders, oracle, engine_name):
    net = builders.diagnosis_shaped(4, 6, 2, seed=4)
    brute = oracle(net)
    sequence = [
        {"R00": "1"},
        {"R00": "1", "R01": "0", "R02": "1"},
        {"R02": "1"},  # evidence removed
        {},
        {"R02": "0", "V00": "high"},
    ]
    soft_sequence = [{}, {}, {"R03": (0.3, 0.9)}, {"R03": (1.0, 0.2)}, {}]
    engine = engines.gum_engine(net, engine_name)
    for hard, soft in itertools.chain(
        zip(sequence, soft_sequence, strict=True),
        zip(sequence[::-1], soft_sequence[::-1], strict=True),
    ):
        d = diagnose(net, hard, soft_evidence=soft, engine=engine_name)
        assert engines.gum_engine(net, engine_name) is engine
        for c in net.components:
            np.testing.assert_allclose(
                list(d.marginal(c).values()), brute.posterior(c, hard, soft), rtol=0, atol=TOL
            )
    # soft evidence switching to hard evidence on the same node, and back
    for hard, soft in [({}, {"R03": (0.2, 1.0)}), ({"R03": "1"}, {}), ({}, {"R03": (1.0, 0.5)})]:
        d = diagnose(net, hard, soft_evidence=soft, engine=engine_name)
        np.testing.assert_allclose(
            d.posterior["probability"].to_numpy()[1::2],
            [brute.posterior(c, hard, soft)[1] for c in net.components],
            rtol=0,
            atol=TOL,
        )


def test_impossible_evidence_then_a_valid_query(oracle):
    structure = nx.DiGraph([("a", "R")])
    nx.set_node_attributes(structure, {"a": "component", "R": "residual"}, "layer")
    net = build_prognosis_network(
        structure,
        {
            "a": TableCPD("a", ("ok", "faulty"), [1.0, 0.0]),
            "R": TableCPD(
                "R",
                ("0", "1"),
                [[1.0, 0.3], [0.0, 0.7]],
                parents=("a",),
                parent_states=(("ok", "faulty"),),
            ),
        },
    )
    for engine in ("pyagrum", "pyagrum-ss", "pgmpy"):
        with pytest.raises(
            InferenceError, match=r"^evidence \{'R': '1'\} has probability zero under the network$"
        ):
            diagnose(net, {"R": "1"}, engine=engine)
        with pytest.raises(InferenceError, match=r"has probability zero"):
            diagnose(net, {}, soft_evidence={"R": (0.0, 1.0)}, engine=engine)
        # the cached engine recovers
        assert diagnose(net, {"R": "0"}, engine=engine).probability("a", "ok") == 1.0


# ---------------------------------------------------------------------------------------
# Results
# ---------------------------------------------------------------------------------------


def two_component_net():
    structure = nx.DiGraph([("stator", "R1"), ("rotor", "R1"), ("rotor", "R2")])
    nx.set_node_attributes(
        structure,
        {"stator": "component", "rotor": "component", "R1": "residual", "R2": "residual"},
        "layer",
    )
    return build_prognosis_network(
        structure,
        {
            "stator": TableCPD("stator", ("ok", "faulty"), [0.98, 0.02]),
            "rotor": TableCPD("rotor", ("ok", "faulty"), [0.95, 0.05]),
            "R1": TableCPD(
                "R1",
                ("0", "1"),
                [[0.99, 0.1, 0.2, 0.05], [0.01, 0.9, 0.8, 0.95]],
                parents=("rotor", "stator"),
                parent_states=(("ok", "faulty"),) * 2,
            ),
            "R2": TableCPD(
                "R2",
                ("0", "1"),
                [[0.97, 0.3], [0.03, 0.7]],
                parents=("rotor",),
                parent_states=(("ok", "faulty"),),
            ),
        },
        name="drive",
    )


def test_diagnosis_result_shape_and_json_contract():
    net = two_component_net()
    d = diagnose(net, {"R2": 0, "R1": "1"})
    assert isinstance(d, Diagnosis)
    assert list(d.evidence) == ["R1", "R2"]  # network order, states as text
    assert dict(d.evidence) == {"R1": "1", "R2": "0"}
    assert list(d.posterior.columns) == ["node", "state", "probability"]
    assert list(d.posterior["node"]) == ["rotor", "rotor", "stator", "stator"]
    assert list(d.posterior["state"]) == ["ok", "faulty", "ok", "faulty"]
    payload = json.loads(json.dumps(d.to_dict()))
    assert set(payload) == {"evidence", "posterior", "map"}
    assert payload["evidence"] == {"R1": "1", "R2": "0"}
    assert set(payload["posterior"]) == {"rotor", "stator"}
    assert sum(payload["posterior"]["stator"].values()) == pytest.approx(1.0, abs=1e-12)
    assert set(payload["map"]) == {"rotor", "stator"}
    # P(stator faulty | R1=1, R2=0) by hand
    joint = {}
    for r, s in itertools.product(("ok", "faulty"), repeat=2):
        pr = 0.95 if r == "ok" else 0.05
        ps = 0.98 if s == "ok" else 0.02
        p1 = net.cpd("R1").column({"rotor": r, "stator": s})["1"]
        p2 = net.cpd("R2").column({"rotor": r})["0"]
        joint[(r, s)] = pr * ps * p1 * p2
    total = sum(joint.values())
    assert d.probability("stator", "faulty") == pytest.approx(
        (joint[("ok", "faulty")] + joint[("faulty", "faulty")]) / total, abs=1e-12
    )
    best = max(joint, key=joint.get)
    assert dict(d.map) == {"rotor": best[0], "stator": best[1]}
    assert d.map_probability == pytest.approx(joint[best] / total, abs=1e-12)
    with pytest.raises(AttributeError):
        d.engine = "pgmpy"
    assert d == diagnose(net, {"R1": 1, "R2": 0})
    with_soft = diagnose(net, {"R1": 1}, soft_evidence={"R2": {"0": 1.0, "1": 0.5}})
    assert with_soft.to_dict()["soft_evidence"] == {"R2": [1.0, 0.5]}


DIAGNOSE_ERRORS = [
    (
        dict(evidence={"R9": "1"}),
        NetworkSpecificationError,
        r"^unknown node 'R9'; expected one of the network's 4 nodes \(rotor, stator, R1, R2\)$",
    ),
    (
        dict(evidence={"R1": "2"}),
        NetworkSpecificationError,
        r"^node 'R1': unknown state '2'; expected one of \('0', '1'\)$",
    ),
    (
        dict(evidence={"R1": 1.0}),
        NetworkSpecificationError,
        r"^node 'R1': state 1\.0 is not a state name; expected one of",
    ),
    (dict(evidence={"R1": True}), NetworkSpecificationError, r"state True is not a state name"),
    (
        dict(evidence=[("R1", "1")]),
        NetworkSpecificationError,
        r"^evidence: expected a mapping from node to state, found list$",
    ),
    (
        dict(evidence={"R1": "1"}, soft_evidence={"R1": (0.5, 1.0)}),
        NetworkSpecificationError,
        r"^node 'R1' has both hard and soft evidence; expected one of them$",
    ),
    (
        dict(evidence={}, soft_evidence={"R1": (0.5,)}),
        NetworkSpecificationError,
        r"^soft evidence for node 'R1': 1 likelihoods; expected 2, one per state of",
    ),
    (
        dict(evidence={}, soft_evidence={"R1": (0.0, 0.0)}),
        NetworkSpecificationError,
        r"^soft evidence for node 'R1': likelihoods must be finite, non-negative and not all",
    ),
    (
        dict(evidence={}, soft_evidence={"R1": (-1.0, 1.0)}),
        NetworkSpecificationError,
        r"likelihoods must be finite, non-negative",
    ),
    (
        dict(evidence={}, soft_evidence={"R1": ("a", 1.0)}),
        NetworkSpecificationError,
        r"^soft evidence for node 'R1': likelihoods must be numbers$",
    ),
    (
        dict(evidence={}, soft_evidence={"R1": {"0": 1.0}}),
        NetworkSpecificationError,
        r"^soft evidence for node 'R1': no likelihood for state '1'",
    ),
    (
        dict(evidence={}, soft_evidence={"R1": {"0": 1.0, "1": 1, "x": 2}}),
        NetworkSpecificationError,
        r"^soft evidence for node 'R1': unknown state 'x'",
    ),
    (
        dict(evidence={}, soft_evidence={"nope": (1, 1)}),
        NetworkSpecificationError,
        r"^unknown node 'nope'",
    ),
    (dict(evidence={}, targets=["nope"]), NetworkSpecificationError, r"^unknown node 'nope'"),
    (
        dict(evidence={}, engine="junction"),
        NetworkSpecificationError,
        r"^engine 'junction' is unknown; expected one of \('pyagrum', 'pyagrum-ss', 'pgmpy'\)$",
    ),
    (
        dict(evidence={}, explanation="best"),
        NetworkSpecificationError,
        r"^explanation 'best' is unknown; expected 'mpe', 'map' or 'none'$",
    ),
    (
        dict(evidence={}, explanation="map", max_joint_states=3),
        InferenceError,
        r"^explanation 'map' with engine 'pyagrum-ss' needs the joint table of 2 nodes \(4 states, "
        r"limit max_joint_states=3\); use explanation='mpe' or explanation='none'$",
    ),
    (
        dict(evidence={}, engine="pgmpy", explanation="map", max_joint_states=2),
        InferenceError,
        r"^explanation 'map' with engine 'pgmpy' needs the joint table of 2 nodes \(4 states",
    ),
]


@pytest.mark.parametrize(("kwargs", "error", "match"), DIAGNOSE_ERRORS)
def test_diagnose_errors(kwargs, error, match):
    with pytest.raises(error, match=match) as info:
        diagnose(two_component_net(), **kwargs)
    assert "\n" not in str(info.value)


def test_result_accessor_errors():
    d = diagnose(two_component_net(), {"R1": "1"})
    with pytest.raises(
        NetworkSpecificationError, match=r"node 'R1' was not a target of this diagnosis"
    ):
        d.marginal("R1")
    with pytest.raises(NetworkSpecificationError, match=r"node 'rotor': unknown state 'bad'"):
        d.probability("rotor", "bad")


def test_mpe_scales_where_the_joint_would_not(builders):
    """pyAgrum's max-product MPE works on 65 components; pgmpy would need 2**65 states."""
    net = builders.diagnosis_shaped(65, 120, 0, seed=3)
    evidence = {r: "0" for r in net.residuals} | {"R10": "1", "R11": "1"}
    d = diagnose(net, evidence)
    assert len(d.map) == 65 and 0 < d.map_probability < 1
    with pytest.raises(InferenceError, match=r"needs the joint table of 65 nodes"):
        diagnose(net, evidence, explanation="map")


# ---------------------------------------------------------------------------------------
# Propagation paths
# ---------------------------------------------------------------------------------------


def chain_net(extra=()):
    """stator -> torque -> speed -> R1, stator -> R2, bearing -> speed (plus ``extra``)."""
    g = nx.DiGraph(
        [
            ("stator", "torque"),
            ("torque", "speed"),
            ("speed", "R1"),
            ("stator", "R2"),
            ("bearing", "speed"),
            *extra,
        ]
    )
    nx.set_node_attributes(
        g,
        {
            "stator": "component",
            "bearing": "component",
            "torque": "variable",
            "speed": "variable",
            "R1": "residual",
            "R2": "residual",
        },
        "layer",
    )
    rng = np.random.default_rng(0)
    from prognosis.network import validate_structure

    s = validate_structure(g)
    cpds = {}
    for node in s.nodes:
        parents = tuple(sorted(s.predecessors(node)))
        pstates = tuple(s.nodes[p]["states"] for p in parents)
        cols = int(np.prod([len(x) for x in pstates])) if parents else 1
        cpds[node] = TableCPD(
            node,
            s.nodes[node]["states"],
            rng.dirichlet(np.ones(len(s.nodes[node]["states"])), cols).T,
            parents=parents,
            parent_states=pstates,
        )
    return build_prognosis_network(g, cpds)


def test_propagation_paths_table(oracle):
    net = chain_net()
    brute = oracle(net)
    evidence = {"R1": "1", "R2": "1"}
    table = propagation_paths(net, evidence, top=None)
    assert list(table.columns) == ["rank", "component", "path", "residual", "probability", "states"]
    assert set(table["path"]) == {
        "stator -> torque -> speed -> R1",
        "stator -> R2",
        "bearing -> speed -> R1",
    }
    row = table.set_index("path").loc["stator -> torque -> speed -> R1"]
    assert row["component"] == "stator" and row["residual"] == "R1"
    # the states column names the maximising abnormal states
    states = dict(item.split("=") for item in row["states"].split(" -> "))
    assert states["stator"] == "faulty" and states["R1"] == "1"
    assert states["torque"] in ("low", "high") and states["speed"] in ("low", "high")
    assert row["probability"] == pytest.approx(
        brute.probability_of({k: v for k, v in states.items() if k != "R1"}, evidence), abs=TOL
    )
    assert row["probability"] == pytest.approx(
        brute.path_score(["stator", "torque", "speed"], evidence), abs=TOL
    )
    direct = table.set_index("path").loc["stator -> R2", "probability"]
    assert direct == pytest.approx(brute.posterior("stator", evidence)[1], abs=TOL)
    assert direct >= row["probability"]  # a path never scores above its component
    top1 = propagation_paths(net, evidence, top=1)
    assert len(top1) == 1 and top1.iloc[0]["path"] == table.iloc[0]["path"]
    # observed variables: nominal blocks the path, abnormal lets it through with factor 1
    blocked = propagation_paths(net, evidence | {"speed": "normal"}, top=None)
    assert set(blocked["path"]) == {"stator -> R2"}
    through = propagation_paths(net, evidence | {"speed": "high"}, top=None)
    e2 = evidence | {"speed": "high"}
    got = through.set_index("path").loc["bearing -> speed -> R1", "probability"]
    assert got == pytest.approx(brute.posterior("bearing", e2)[1], abs=TOL)
    assert propagation_paths(net, {"R1": "0"}).empty  # no alarm, no path
    pg = propagation_paths(net, evidence, top=None, engine="pgmpy")
    np.testing.assert_allclose(pg["probability"], table["probability"], rtol=0, atol=TOL)
    assert list(pg["path"]) == list(table["path"])


def test_prefer_variables_hides_direct_paths_that_duplicate_a_variable_path(oracle):
    """With FSM edges (stator -> R1 beside stator -> torque -> speed -> R1) the direct path
    scores P(stator faulty | e) and would always rank first; ``prefer_variables`` drops
    it, keeps the direct path to R2 (the only one), and leaves the scores unchanged."""
    net = chain_net(extra=[("stator", "R1")])
    brute = oracle(net)
    evidence = {"R1": "1", "R2": "1"}
    every = propagation_paths(net, evidence, top=None)
    assert "stator -> R1" in set(every["path"])
    assert every.iloc[0]["probability"] == pytest.approx(
        brute.posterior("stator", evidence)[1], abs=TOL)
    kept = propagation_paths(net, evidence, top=None, prefer_variables=True)
    assert set(kept["path"]) == set(every["path"]) - {"stator -> R1"}
    assert list(kept["rank"]) == list(range(1, len(kept) + 1))
    scores = every.set_index("path")["probability"]
    for path, p in kept.set_index("path")["probability"].items():
        assert p == pytest.approx(scores[path], abs=TOL)


def test_propagation_paths_errors(tmp_path):
    net = chain_net()
    with pytest.raises(NetworkSpecificationError, match=r"^top=0: expected a positive integer"):
        propagation_paths(net, {"R1": "1"}, top=0)
    with pytest.raises(InferenceError, match=r"more than max_paths=1 propagation paths"):
        propagation_paths(net, {"R1": "1", "R2": "1"}, max_paths=1)
    path = save_network(net, tmp_path / "n.bif")
    path.write_text(path.read_text().replace("property layer", "property colour"))
    with pytest.raises(
        NetworkSpecificationError,
        match=r"^network 'prognosis' has no layer information; propagation",
    ):
        propagation_paths(load_network(path), {"R1": "1"})


# ---------------------------------------------------------------------------------------
# Batch
# ---------------------------------------------------------------------------------------


def test_batch_equals_one_by_one_and_computes_each_pattern_once(builders, monkeypatch, tmp_path):
    net = builders.diagnosis_shaped(5, 7, 2, seed=9)
    rng = np.random.default_rng(1)
    patterns = [{r: int(rng.random() < 0.3) for r in net.residuals} for _ in range(4)]
    rows = []
    for i in range(30):
        row = {"time": float(i), "train": f"T{i % 3}"} | patterns[int(rng.integers(4))]
        rows.append(row)
    rows[5] = rows[5] | {"R03": np.nan}  # unobserved
    log = pd.DataFrame(rows)
    calls = []
    original = engines.marginals
    monkeypatch.setattr(
        engines, "marginals", lambda *a, **k: calls.append(1) or original(*a, **k)
    )
    out = diagnose_batch(net, log)
    n_patterns = len(
        {
            tuple(r.values())
            for r in log.drop(columns=["time", "train"])
            .astype(object)
            .where(log.notna(), None)
            .to_dict("records")
        }
    )
    assert len(calls) == n_patterns
    monkeypatch.setattr(engines, "marginals", original)
    assert list(out.columns) == ["time", "train", *net.components]
    assert out.index.equals(log.index)
    for label, row in log.iterrows():
        evidence = {r: int(row[r]) for r in net.residuals if not pd.isna(row[r])}
        one = diagnose(net, evidence, explanation="none")
        for c in net.components:
            assert out.loc[label, c] == pytest.approx(one.probability(c, "faulty"), abs=1e-12)
    assert out.loc[5, "train"] == "T2" and out.loc[5, "time"] == 5.0
    # the same log as a CSV file (empty cells are read back as NaN, flags as floats)
    csv = tmp_path / "alarms.csv"
    log.to_csv(csv, index=False)
    np.testing.assert_allclose(
        diagnose_batch(net, csv)[list(net.components)].to_numpy(),
        out[list(net.components)].to_numpy(),
        rtol=0,
        atol=1e-12,
    )
    slow = diagnose_batch(net, log.iloc[:3], engine="pgmpy")
    np.testing.assert_allclose(
        slow[list(net.components)].to_numpy(),
        out.iloc[:3][list(net.components)].to_numpy(),
        rtol=0,
        atol=TOL,
    )


def test_batch_columns_for_multi_state_targets():
    net = chain_net()
    log = pd.DataFrame({"time": [0, 1], "R1": [1, 0]})
    out = diagnose_batch(net, log, targets=["speed", "stator"])
    assert list(out.columns) == ["time", "stator", "speed=low", "speed=high"]
    one = diagnose(net, {"R1": "1"}, targets=["speed"], explanation="none")
    assert out.loc[0, "speed=high"] == pytest.approx(one.probability("speed", "high"), abs=1e-12)


def test_batch_errors(tmp_path):
    net = two_component_net()
    with pytest.raises(
        NetworkSpecificationError,
        match=r"^alarm log column 'R_1' is not a node of the network; expected",
    ):
        diagnose_batch(net, pd.DataFrame({"time": [0], "R_1": [1]}))
    with pytest.raises(
        NetworkSpecificationError,
        match=r"^alarm log row 1, column 'R1': unknown state 2; expected one of",
    ):
        diagnose_batch(net, pd.DataFrame({"R1": [1, 2]}))
    with pytest.raises(
        NetworkSpecificationError, match=r"^alarm log file '.*nope\.csv' does not exist$"
    ):
        diagnose_batch(net, tmp_path / "nope.csv")
    bad = tmp_path / "bad.csv"
    bad.write_bytes(b"\xff\xfe\x00garbage\x00")
    with pytest.raises(NetworkSpecificationError, match=r"^alarm log file '.*bad\.csv' is not"):
        diagnose_batch(net, bad)


def test_batch_names_the_row_with_impossible_evidence():
    structure = nx.DiGraph([("a", "R")])
    nx.set_node_attributes(structure, {"a": "component", "R": "residual"}, "layer")
    net = build_prognosis_network(
        structure,
        {
            "a": TableCPD("a", ("ok", "faulty"), [1.0, 0.0]),
            "R": TableCPD(
                "R",
                ("0", "1"),
                [[1.0, 0.5], [0.0, 0.5]],
                parents=("a",),
                parent_states=(("ok", "faulty"),),
            ),
        },
    )
    log = pd.DataFrame({"train": ["A", "B", "C"], "R": [0, 1, 1]}, index=[10, 11, 12])
    with pytest.raises(
        InferenceError, match=r"^alarm log row 11: evidence \{'R': '1'\} has probability zero"
    ):
        diagnose_batch(net, log)


@pytest.mark.parametrize("engine", ["pyagrum", "pyagrum-ss"])
def test_joint_target_marginals_equal_per_node_posteriors(monkeypatch, oracle, engine):
    """A small network answers a full component posterior from one joint posterior of the
    components (JOINT_TARGET_LIMIT); it must equal the per-node posteriors and the
    enumeration, with evidence on residuals and on a component, and still answer
    queries for other targets."""
    import prognosis.engines as engines

    net = chain_net(extra=[("stator", "R1")])
    brute = oracle(net)
    cases = [{"R1": "1", "R2": "0"}, {"R1": "1", "R2": "1"}, {"R2": "1", "bearing": "ok"}]
    joint = [diagnose(net, e, engine=engine, explanation="none") for e in cases]
    assert engines.gum_engine(net, engine).joint == ("bearing", "stator")
    monkeypatch.setattr(engines, "JOINT_TARGET_LIMIT", 1)
    single = chain_net(extra=[("stator", "R1")])  # a fresh network: a fresh engine
    per_node = [diagnose(single, e, engine=engine, explanation="none") for e in cases]
    assert engines.gum_engine(single, engine).joint == ()
    for e, a, b in zip(cases, joint, per_node, strict=True):
        np.testing.assert_allclose(a.posterior["probability"], b.posterior["probability"],
                                   rtol=0, atol=1e-12)
        assert a.probability("stator", "faulty") == pytest.approx(
            brute.posterior("stator", e)[1], abs=TOL)
    other = diagnose(net, cases[0], engine=engine, targets=["speed"], explanation="none")
    assert sum(other.marginal("speed").values()) == pytest.approx(1.0)
