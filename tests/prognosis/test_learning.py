"""Tests of prognosis.learning: failure-rate priors, tabular CPDs, noisy-OR, hybrid."""

from __future__ import annotations

import itertools
import logging
import math

import networkx as nx
import numpy as np
import pandas as pd
import pytest

from prognosis.exceptions import NetworkSpecificationError
from prognosis.inference import diagnose
from prognosis.learning import (
    NoisyOrFit,
    combine_single_causes,
    component_prior_cpds,
    failure_probability,
    fit_noisy_or,
    learn_network,
    noisy_or_cpd,
)
from prognosis.network import (
    TableCPD,
    build_prognosis_network,
    load_network,
    save_network,
    validate_structure,
)


def structure_of(edges, layers, states=None):
    g = nx.DiGraph()
    for node, layer in layers.items():
        g.add_node(
            node, layer=layer, **({"states": states[node]} if states and node in states else {})
        )
    g.add_edges_from(edges)
    return g


def to_frame(net, samples):
    return pd.DataFrame({n: np.asarray(net.states[n], dtype=object)[samples[n]] for n in net.nodes})


# ---------------------------------------------------------------------------------------
# Failure-rate priors
# ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("rate", [0.0, 1e-9, 0.05, 2.0, 40.0, 1e4])
@pytest.mark.parametrize("horizon", [1.0, 8760.0, 1e6])
def test_failure_probability_is_one_minus_exp(rate, horizon):
    x = rate * horizon / 1e6
    got = failure_probability(rate, horizon)
    assert got == pytest.approx(1.0 - math.exp(-x), rel=1e-12, abs=1e-15)
    assert got == -math.expm1(-x)
    assert 0.0 <= got <= 1.0


def test_failure_probability_keeps_small_rates_accurate():
    # 1 - exp(-x) loses digits for tiny x; expm1 does not
    assert failure_probability(1e-9, 1.0) == pytest.approx(1e-15, rel=1e-12)


PRIOR_ERRORS = [
    ((-1.0, 10.0), r"failure rate -1\.0: expected a finite number >= 0"),
    ((math.inf, 10.0), r"failure rate inf: expected a finite number"),
    ((1.0, 0.0), r"horizon 0\.0: expected a positive number of operating hours"),
    ((1.0, math.nan), r"horizon nan: expected a positive number"),
]


@pytest.mark.parametrize(("args", "match"), PRIOR_ERRORS)
def test_failure_probability_errors(args, match):
    with pytest.raises(NetworkSpecificationError, match=match):
        failure_probability(*args)


def test_component_priors_from_rates():
    g = structure_of(
        [("stator", "R1"), ("bearing", "R1")],
        {"stator": "component", "bearing": "component", "R1": "residual"},
    )
    cpds = component_prior_cpds(g, {"stator": 2.0, "bearing": 5.5}, 20_000.0)
    for name, rate in (("stator", 2.0), ("bearing", 5.5)):
        p = 1 - math.exp(-rate * 20_000.0 / 1e6)
        assert cpds[name].column() == pytest.approx({"ok": 1 - p, "faulty": p}, abs=1e-15)
    assert sorted(cpds) == ["bearing", "stator"]


def test_component_prior_errors():
    g = structure_of([("stator", "R1")], {"stator": "component", "R1": "residual"})
    with pytest.raises(
        NetworkSpecificationError,
        match=r"^component 'stator' has no failure rate; expected one per",
    ):
        component_prior_cpds(g, {}, 10.0)
    with pytest.raises(
        NetworkSpecificationError, match=r"^failure rate given for 'R1', which is not a component"
    ):
        component_prior_cpds(g, {"stator": 1.0, "R1": 1.0}, 10.0)
    g3 = structure_of(
        [("stator", "R1")],
        {"stator": "component", "R1": "residual"},
        {"stator": ("ok", "worn", "broken")},
    )
    with pytest.raises(
        NetworkSpecificationError,
        match=r"^component 'stator': a failure-rate prior needs two states",
    ):
        component_prior_cpds(g3, {"stator": 1.0}, 10.0)


# ---------------------------------------------------------------------------------------
# Full tables
# ---------------------------------------------------------------------------------------


def generating_network():
    """3 components injected at campaign rate 0.4, 2 variables, 4 residuals."""
    g = structure_of(
        [
            ("a", "v"),
            ("b", "v"),
            ("b", "w"),
            ("c", "w"),
            ("v", "R1"),
            ("w", "R2"),
            ("a", "R3"),
            ("c", "R3"),
            ("v", "R4"),
            ("c", "R4"),
        ],
        {
            "a": "component",
            "b": "component",
            "c": "component",
            "v": "variable",
            "w": "variable",
            "R1": "residual",
            "R2": "residual",
            "R3": "residual",
            "R4": "residual",
        },
    )
    rng = np.random.default_rng(42)
    from prognosis.network import validate_structure

    s = validate_structure(g)
    cpds = {}
    for node in s.nodes:
        parents = tuple(sorted(s.predecessors(node)))
        pstates = tuple(s.nodes[p]["states"] for p in parents)
        cols = int(np.prod([len(x) for x in pstates])) if parents else 1
        if not parents:
            values = np.array([[0.6], [0.4]])
        else:
            values = rng.dirichlet(np.full(len(s.nodes[node]["states"]), 2.0), cols).T
        cpds[node] = TableCPD(
            node, s.nodes[node]["states"], values, parents=parents, parent_states=pstates
        )
    return g, build_prognosis_network(g, cpds)


def test_learned_tables_converge_to_the_generating_cpds(builders):
    structure, truth = generating_network()
    n = 30_000
    data = to_frame(truth, builders.sample(truth, n, np.random.default_rng(7)))
    rates = {"a": 1.0, "b": 2.0, "c": 3.0}
    net = learn_network(structure, data, failure_rates=rates, horizon_hours=1e4)
    checked = 0
    for node in ("v", "w", "R1", "R2", "R3", "R4"):
        learned, true = net.cpd(node), truth.cpd(node)
        assert learned.parents == true.parents
        counts = data.groupby(list(learned.parents)).size() if learned.parents else None
        for config in itertools.product(*learned.parent_states):
            assignment = dict(zip(learned.parents, config, strict=True))
            m = int(counts.get(config if len(config) > 1 else config[0], 0))
            for state in learned.states:
                p = true.column(assignment)[state]
                # five binomial standard errors plus the prior's pull (ESS 5 spread thin)
                bound = 5 * math.sqrt(p * (1 - p) / m) + 5.0 / m
                assert abs(learned.column(assignment)[state] - p) <= bound, (node, config)
                checked += 1
    assert checked > 50
    for c, rate in rates.items():  # the campaign's 0.4 is not a prior
        assert net.cpd(c).column()["faulty"] == pytest.approx(
            failure_probability(rate, 1e4), abs=1e-15
        )
    for node in net.nodes:
        np.testing.assert_allclose(net.cpd(node).values.sum(axis=0), 1.0, rtol=0, atol=1e-12)


def test_bdeu_residual_table_by_hand():
    g = structure_of(
        [("a", "R"), ("b", "R")], {"a": "component", "b": "component", "R": "residual"}
    )
    rows = (
        [("ok", "ok", "0")] * 30
        + [("ok", "ok", "1")] * 2
        + [("faulty", "ok", "1")] * 9
        + [("faulty", "ok", "0")]
        + [("ok", "faulty", "1")] * 4
    )
    data = pd.DataFrame(rows, columns=["a", "b", "R"])
    net = learn_network(
        g, data, failure_rates={"a": 1, "b": 1}, horizon_hours=100, equivalent_sample_size=8.0
    )
    alpha = 8.0 / (2 * 4)
    cpd = net.cpd("R")
    assert cpd.column({"a": "ok", "b": "ok"})["1"] == pytest.approx(
        (2 + alpha) / (32 + 2 * alpha), abs=1e-15
    )
    assert cpd.column({"a": "faulty", "b": "ok"})["1"] == pytest.approx(
        (9 + alpha) / (10 + 2 * alpha), abs=1e-15
    )
    # (faulty, faulty) unseen: uniform, and only because BDeu's prior is uniform
    assert cpd.column({"a": "faulty", "b": "faulty"}) == {"0": 0.5, "1": 0.5}


# ---------------------------------------------------------------------------------------
# Noisy-OR
# ---------------------------------------------------------------------------------------


def noisy_or_world(n, seed, leak=0.02):
    """Components a, b, c and a variable v feeding R by a known noisy-OR."""
    g = structure_of(
        [("a", "R"), ("b", "R"), ("c", "R"), ("a", "v"), ("v", "R")],
        {"a": "component", "b": "component", "c": "component", "v": "variable", "R": "residual"},
    )
    links = {
        ("a", "faulty"): 0.9,
        ("b", "faulty"): 0.6,
        ("c", "faulty"): 0.3,
        ("v", "low"): 0.5,
        ("v", "high"): 0.8,
    }
    rng = np.random.default_rng(seed)
    a = rng.random(n) < 0.3
    b = rng.random(n) < 0.3
    c = rng.random(n) < 0.3
    v = np.where(
        a,
        rng.choice(["low", "normal", "high"], n, p=[0.4, 0.2, 0.4]),
        rng.choice(["low", "normal", "high"], n, p=[0.05, 0.9, 0.05]),
    )
    quiet = np.full(n, 1 - leak)
    quiet *= np.where(a, 1 - links[("a", "faulty")], 1)
    quiet *= np.where(b, 1 - links[("b", "faulty")], 1)
    quiet *= np.where(c, 1 - links[("c", "faulty")], 1)
    quiet *= np.where(v == "low", 0.5, 1) * np.where(v == "high", 0.2, 1)
    r = rng.random(n) >= quiet
    data = pd.DataFrame(
        {
            "a": np.where(a, "faulty", "ok"),
            "b": np.where(b, "faulty", "ok"),
            "c": np.where(c, "faulty", "ok"),
            "v": v,
            "R": np.where(r, "1", "0"),
        }
    )
    return g, data, links, leak


def test_noisy_or_em_recovers_generating_parameters():
    g, data, links, leak = noisy_or_world(60_000, seed=3)
    fit = fit_noisy_or(g, data, "R")
    assert fit.converged
    assert fit.parents == ("a", "b", "c", "v")
    assert [k for k, _ in fit.links] == [
        ("a", "faulty"),
        ("b", "faulty"),
        ("c", "faulty"),
        ("v", "low"),
        ("v", "high"),
    ]
    assert fit.leak == pytest.approx(leak, abs=0.006)
    for (parent, state), p in links.items():
        # about five standard errors at 60,000 rows
        assert fit.link(parent, state) == pytest.approx(p, abs=0.03), (parent, state)


def test_noisy_or_single_fault_closed_form():
    """Single-fault rows: p_c = 1 - (1 - f_c) / (1 - leak), leak = nominal alarm rate."""
    g = structure_of(
        [("a", "R"), ("b", "R")], {"a": "component", "b": "component", "R": "residual"}
    )
    rows = (
        [("ok", "ok", "0")] * 190
        + [("ok", "ok", "1")] * 10
        + [("faulty", "ok", "1")] * 70
        + [("faulty", "ok", "0")] * 30
        + [("ok", "faulty", "1")] * 24
        + [("ok", "faulty", "0")] * 76
    )
    data = pd.DataFrame(rows, columns=["a", "b", "R"])
    fit = fit_noisy_or(g, data, "R", pseudo_counts=(0.0, 0.0), tol=1e-14, max_iter=5000)
    assert fit.leak == pytest.approx(0.05, abs=1e-9)
    assert fit.link("a", "faulty") == pytest.approx(1 - 0.3 / 0.95, abs=1e-9)
    assert fit.link("b", "faulty") == pytest.approx(1 - 0.76 / 0.95, abs=1e-9)
    assert fit.n_rows == 400


def test_noisy_or_unseen_parent_gets_the_prior_mean(caplog):
    g = structure_of(
        [("a", "R"), ("b", "R")], {"a": "component", "b": "component", "R": "residual"}
    )
    data = pd.DataFrame(
        {
            "a": ["ok"] * 20 + ["faulty"] * 20,
            "b": ["ok"] * 40,
            "R": ["0"] * 19 + ["1"] + ["1"] * 18 + ["0"] * 2,
        }
    )
    with caplog.at_level(logging.INFO, logger="prognosis.learning"):
        fit = fit_noisy_or(g, data, "R", pseudo_counts=(1.0, 3.0))
    assert fit.link("b", "faulty") == pytest.approx(0.25, abs=1e-12)
    assert "no campaign row with b=faulty" in caplog.text
    assert 0 < fit.leak < 1 and 0 < fit.link("a", "faulty") < 1


def test_noisy_or_expansion_formula():
    g = structure_of(
        [("a", "R"), ("v", "R"), ("a", "v")], {"a": "component", "v": "variable", "R": "residual"}
    )
    fit = NoisyOrFit(
        "R",
        "1",
        ("a", "v"),
        0.05,
        ((("a", "faulty"), 0.7), (("v", "low"), 0.4), (("v", "high"), 0.9)),
        0,
        0,
        True,
    )
    cpd = noisy_or_cpd(g, fit)
    assert cpd.parents == ("a", "v")
    link = dict(fit.links)
    for a, v in itertools.product(("ok", "faulty"), ("low", "normal", "high")):
        quiet = 0.95 * (1 - link.get(("a", a), 0)) * (1 - link.get(("v", v), 0))
        assert cpd.column({"a": a, "v": v}) == pytest.approx(
            {"0": quiet, "1": 1 - quiet}, abs=1e-15
        )
    np.testing.assert_allclose(cpd.values.sum(axis=0), 1.0, rtol=0, atol=1e-15)


NOISY_OR_ERRORS = [
    (lambda g, d: fit_noisy_or(g, d, "a"), r"^noisy-OR: 'a' is not a residual of the structure$"),
    (
        lambda g, d: fit_noisy_or(g, d, "R", pseudo_counts=(-1.0, 1.0)),
        r"^noisy-OR of residual 'R': pseudo_counts \(-1\.0, 1\.0\); expected two finite",
    ),
    (
        lambda g, d: noisy_or_cpd(
            g, NoisyOrFit("R", "1", ("b",), 0.1, ((("b", "faulty"), 0.5),), 0, 0, True)
        ),
        r"^noisy-OR of residual 'R': fit has parents \('b',\); expected \('a',\)",
    ),
    (
        lambda g, d: NoisyOrFit("R", "1", ("a",), 0.1, ((("a", "faulty"), 0.5),), 0, 0, True).link(
            "a", "ok"
        ),
        r"no link for parent 'a' in state 'ok'",
    ),
]


@pytest.mark.parametrize(("call", "match"), NOISY_OR_ERRORS)
def test_noisy_or_errors(call, match):
    g = structure_of([("a", "R")], {"a": "component", "R": "residual"})
    data = pd.DataFrame({"a": ["ok", "faulty"], "R": ["0", "1"]})
    with pytest.raises(NetworkSpecificationError, match=match):
        call(g, data)


def test_noisy_or_needs_a_binary_residual():
    g = structure_of([("a", "R")], {"a": "component", "R": "residual"}, {"R": ("0", "1", "2")})
    data = pd.DataFrame({"a": ["ok", "faulty"], "R": ["0", "2"]})
    with pytest.raises(
        NetworkSpecificationError, match=r"^noisy-OR of residual 'R': needs two states"
    ):
        fit_noisy_or(g, data, "R")


# ---------------------------------------------------------------------------------------
# Residual models in learn_network
# ---------------------------------------------------------------------------------------


def single_fault_campaign(n_per_fault=200, seed=0):
    """A campaign of nominal and single-fault runs only: double faults never seen."""
    g, full, _, _ = noisy_or_world(20_000, seed)
    single = full[(full[["a", "b", "c"]] == "faulty").sum(axis=1) <= 1]
    return g, single.reset_index(drop=True)


@pytest.mark.parametrize("model", ["noisy-or", "hybrid"])
def test_unseen_configurations_are_not_uniform(model):
    g, data = single_fault_campaign()
    rates = {"a": 1.0, "b": 1.0, "c": 1.0}
    net = learn_network(g, data, failure_rates=rates, horizon_hours=1e3, residual_model=model)
    table = learn_network(g, data, failure_rates=rates, horizon_hours=1e3)
    fit = fit_noisy_or(g, data, "R")
    expanded = noisy_or_cpd(g, fit)
    seen = set(map(tuple, data[["a", "b", "c", "v"]].drop_duplicates().to_numpy()))
    cpd = net.cpd("R")
    unseen = 0
    for config in itertools.product(*cpd.parent_states):
        assignment = dict(zip(cpd.parents, config, strict=True))
        column = cpd.column(assignment)
        if config not in seen:
            unseen += 1
            assert column["1"] != 0.5  # not a silent uniform column
            assert table.cpd("R").column(assignment) == {"0": 0.5, "1": 0.5}  # BDeu's prior
            # with no data, the hybrid column is its prior mean: the noisy-OR column
            assert column == pytest.approx(expanded.column(assignment), abs=1e-12)
    assert unseen >= 4
    np.testing.assert_allclose(cpd.values.sum(axis=0), 1.0, rtol=0, atol=1e-12)


def test_hybrid_seen_columns_follow_the_counts():
    g, data = single_fault_campaign()
    ess = 4.0
    net = learn_network(
        g,
        data,
        failure_rates={"a": 1, "b": 1, "c": 1},
        horizon_hours=10,
        residual_model={"R": "hybrid"},
        equivalent_sample_size=ess,
    )
    prior = noisy_or_cpd(g, fit_noisy_or(g, data, "R"))
    config = {"a": "ok", "b": "faulty", "c": "ok", "v": "normal"}
    rows = data[(data[list(config)] == pd.Series(config)).all(axis=1)]
    alarms = int((rows["R"] == "1").sum())
    expected = (alarms + ess * prior.column(config)["1"]) / (len(rows) + ess)
    assert net.cpd("R").column(config)["1"] == pytest.approx(expected, abs=1e-12)


LEARN_ERRORS = [
    (
        dict(residual_model="logistic"),
        r"^residual_model 'logistic' is unknown; expected one of "
        r"\('table', 'noisy-or', 'hybrid'\)$",
    ),
    (
        dict(residual_model={"a": "noisy-or"}),
        r"^residual_model names 'a', which is not a residual of the structure$",
    ),
    (dict(residual_model={"R": "exact"}), r"^residual 'R': residual_model 'exact' is unknown"),
    (dict(residual_model=["R"]), r"^residual_model: expected a model name or a mapping"),
    (
        dict(residual_model="hybrid", equivalent_sample_size=-1.0),
        r"equivalent_sample_size -1\.0: expected a positive number",
    ),
    (dict(failure_rates={}), r"^component 'a' has no failure rate"),
    (dict(horizon_hours=-5.0), r"^horizon -5\.0: expected a positive number"),
    (dict(prior_type="MLE"), r"^prior_type 'MLE' is unknown"),
    (
        dict(noisy_or_pseudo_counts=(1.0, -2.0)),
        r"^noisy_or_pseudo_counts \(1\.0, -2\.0\): expected two finite numbers >= 0$",
    ),
]


@pytest.mark.parametrize(("kwargs", "match"), LEARN_ERRORS)
def test_learn_network_errors(kwargs, match):
    g = structure_of([("a", "R")], {"a": "component", "R": "residual"})
    data = pd.DataFrame({"a": ["ok", "faulty"], "R": ["0", "1"]})
    arguments = dict(failure_rates={"a": 1.0}, horizon_hours=10.0) | kwargs
    with pytest.raises(NetworkSpecificationError, match=match):
        learn_network(g, data, **arguments)


def test_learned_network_round_trips_and_answers_queries(tmp_path):
    g, data = single_fault_campaign()
    net = learn_network(
        g,
        data,
        failure_rates={"a": 3.0, "b": 1.0, "c": 0.5},
        horizon_hours=8760.0,
        residual_model="noisy-or",
        name="drive",
    )
    back = load_network(save_network(net, tmp_path / "drive.bif"))
    assert back.components == ("a", "b", "c") and back.residuals == ("R",)
    for node in net.nodes:
        np.testing.assert_array_equal(back.cpd(node).values, net.cpd(node).values)
    d = diagnose(back, {"R": "1"})
    assert d.probability("a", "faulty") > net.cpd("a").column()["faulty"]


# ---------------------------------------------------------------------------------------
# Variable nodes: single-cause combination for configurations the campaign never ran
# ---------------------------------------------------------------------------------------


def two_cause_world(n=6000, seed=3):
    """Components a, b each push a variable w out of 'normal' on their own (a towards
    low, b towards high); the campaign runs nominal and single faults only."""
    g = structure_of([("a", "w"), ("b", "w"), ("w", "R")],
                     {"a": "component", "b": "component", "w": "variable", "R": "residual"})
    rng = np.random.default_rng(seed)
    which = rng.choice(["none", "a", "b"], n, p=[0.4, 0.3, 0.3])
    p = {"none": [0.05, 0.9, 0.05], "a": [0.6, 0.35, 0.05], "b": [0.05, 0.45, 0.5]}
    w = np.array([rng.choice(["low", "normal", "high"], p=p[k]) for k in which])
    r = np.where(w == "normal", rng.random(n) < 0.02, rng.random(n) < 0.9)
    data = pd.DataFrame({"a": np.where(which == "a", "faulty", "ok"),
                         "b": np.where(which == "b", "faulty", "ok"),
                         "w": w, "R": np.where(r, "1", "0")})
    return g, data


def test_hybrid_variables_combine_the_single_causes_where_the_campaign_never_ran():
    g, data = two_cause_world()
    rates = {"a": 1.0, "b": 1.0}
    ess = 5.0
    table = learn_network(g, data, failure_rates=rates, horizon_hours=1e3,
                          equivalent_sample_size=ess)
    hybrid = learn_network(g, data, failure_rates=rates, horizon_hours=1e3,
                           equivalent_sample_size=ess, variable_model="hybrid")
    both = {"a": "faulty", "b": "faulty"}
    # BDeu alone: the unseen column is the prior's uniform one
    assert table.cpd("w").column(both) == pytest.approx(
        {"low": 1 / 3, "normal": 1 / 3, "high": 1 / 3})
    # hybrid: P(normal) = b_normal * (1 - q_a) * (1 - q_b), q from the single columns
    t = table.cpd("w")
    base, sa, sb = (t.column({"a": x, "b": y})
                    for x, y in (("ok", "ok"), ("faulty", "ok"), ("ok", "faulty")))
    keep = base["normal"] * (sa["normal"] / base["normal"]) * (sb["normal"] / base["normal"])
    got = hybrid.cpd("w").column(both)
    assert got["normal"] == pytest.approx(keep, abs=1e-9)
    share_low = (sa["low"] + sb["low"]) / (sa["low"] + sb["low"] + sa["high"] + sb["high"])
    assert got["low"] == pytest.approx((1 - keep) * share_low, abs=1e-9)
    assert got["normal"] < min(sa["normal"], sb["normal"])  # two causes: more abnormal
    # a configuration the campaign ran follows its counts: (N_k + ESS * prior_k) / (N + ESS)
    rows = data[(data["a"] == "faulty") & (data["b"] == "ok")]
    n_low = int((rows["w"] == "low").sum())
    prior = combine_single_causes(t, validate_structure(g))[:, t.column_index(
        {"a": "faulty", "b": "ok"})]
    expected = (n_low + ess * prior[0]) / (len(rows) + ess)
    assert hybrid.cpd("w").column({"a": "faulty", "b": "ok"})["low"] == pytest.approx(
        expected, abs=1e-9)
    # and the diagnosis of a double-fault pattern changes accordingly, with every
    # posterior still a probability
    d = diagnose(hybrid, {"w": "low", "R": "1"})
    assert 0 < d.probability("a", "faulty") < 1


@pytest.mark.parametrize("seed", range(5))
def test_combine_single_causes_properties(seed):
    """Columns stay distributions; configurations with at most one abnormal parent are
    unchanged; causes that never leave 'normal' leave the combination at the base."""
    g = validate_structure(structure_of(
        [("a", "w"), ("b", "w"), ("c", "w")],
        {"a": "component", "b": "component", "c": "component", "w": "variable"}))
    rng = np.random.default_rng(seed)
    cpd = TableCPD("w", ("low", "normal", "high"), rng.dirichlet(np.ones(3), 8).T,
                   parents=("a", "b", "c"), parent_states=(("ok", "faulty"),) * 3)
    out = combine_single_causes(cpd, g)
    np.testing.assert_allclose(out.sum(axis=0), 1.0, atol=1e-12)
    assert (out >= 0).all()
    for config in itertools.product(("ok", "faulty"), repeat=3):
        assign = dict(zip("abc", config, strict=True))
        j = cpd.column_index(assign)
        if config.count("faulty") <= 1:
            np.testing.assert_array_equal(out[:, j], cpd.values[:, j])
    base = cpd.values[:, cpd.column_index(dict.fromkeys("abc", "ok"))]
    same = cpd.values.copy()
    for p in "abc":
        same[:, cpd.column_index(dict.fromkeys("abc", "ok") | {p: "faulty"})] = base
    quiet = TableCPD("w", cpd.states, same, parents=cpd.parents, parent_states=cpd.parent_states)
    full = combine_single_causes(quiet, g)[:, cpd.column_index(dict.fromkeys("abc", "faulty"))]
    assert full[1] == pytest.approx(base[1], abs=1e-12)
