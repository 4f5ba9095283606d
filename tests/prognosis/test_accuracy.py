"""Tests of prognosis.accuracy: metrics against brute force, references, calibration."""

from __future__ import annotations

import itertools
import math

import networkx as nx
import numpy as np
import pandas as pd
import pytest

from bg_core.fsm import FaultSignatureMatrix
from prognosis.accuracy import AccuracyReport, evaluate_accuracy, plot_accuracy
from prognosis.exceptions import NetworkSpecificationError
from prognosis.network import PrognosisNetwork, TableCPD, build_prognosis_network

# ---------------------------------------------------------------------------------------
# builders
# ---------------------------------------------------------------------------------------


def noisy_or_network(
    priors: dict[str, float],
    links: dict[str, dict[str, float]],
    leak: float | dict[str, float] = 0.01,
) -> PrognosisNetwork:
    """Components -> residuals, each residual a noisy-OR with leak of its parents."""
    g = nx.DiGraph()
    for c in priors:
        g.add_node(c, layer="component")
    for r, parents in links.items():
        g.add_node(r, layer="residual")
        for c in parents:
            g.add_edge(c, r)
    cpds = {c: TableCPD(c, ("ok", "faulty"), [1 - q, q]) for c, q in priors.items()}
    for r, parents in links.items():
        names = tuple(sorted(parents))
        lk = leak[r] if isinstance(leak, dict) else leak
        cols = []
        for config in itertools.product((False, True), repeat=len(names)):
            quiet = 1 - lk
            for c, bad in zip(names, config, strict=True):
                if bad:
                    quiet *= 1 - parents[c]
            cols.append([quiet, 1 - quiet])
        cpds[r] = TableCPD(
            r,
            ("0", "1"),
            np.array(cols).T if cols else [[1 - lk], [lk]],
            parents=names,
            parent_states=tuple(("ok", "faulty") for _ in names),
        )
    return build_prognosis_network(g, cpds, name="acc")


def results_frame(
    net: PrognosisNetwork, truths: list[tuple[str | None, str | None]], alarms: np.ndarray
) -> pd.DataFrame:
    """A campaign results frame with the contract's label and alarm columns."""
    frame = pd.DataFrame(
        {
            "scenario_id": np.arange(len(truths)),
            "fault": [f"{a}_fault" if a else None for a, _ in truths],
            "component": [a for a, _ in truths],
            "partner_component": [b for _, b in truths],
            "status": ["ok"] * len(truths),
            "message": [""] * len(truths),
        }
    )
    for j, r in enumerate(net.residuals):
        frame[f"{r}:alarm"] = np.asarray(alarms[:, j], dtype=bool)
        frame[f"{r}:peak"] = np.where(alarms[:, j], 2.0, 0.3)
    return frame


def sample_results(
    net: PrognosisNetwork, n: int, rng: np.random.Generator, builders, max_faults: int = 2
) -> pd.DataFrame:
    """Scenarios drawn from the network itself (ancestral sampling)."""
    draw = builders.sample(net, n, rng)
    comps = list(net.components)
    faulty = np.column_stack([draw[c] == 1 for c in comps])
    keep = faulty.sum(axis=1) <= max_faults
    truths = []
    for row in faulty[keep]:
        labels = [c for c, bad in zip(comps, row, strict=True) if bad]
        truths.append((labels[0] if labels else None, labels[1] if len(labels) > 1 else None))
    alarms = np.column_stack([draw[r][keep] == 1 for r in net.residuals])
    return results_frame(net, truths, alarms)


def make_fsm(
    faults: list[str], components: list[str], residuals: list[str], matrix
) -> FaultSignatureMatrix:
    mat = np.asarray(matrix, dtype=bool)
    mb = mat.any(axis=1)
    ib = np.array([mb[i] and (mat == mat[i]).all(axis=1).sum() == 1 for i in range(len(mat))])
    return FaultSignatureMatrix(
        "hand",
        tuple(faults),
        tuple(residuals),
        mat,
        tuple("parameter" for _ in faults),
        tuple(components),
        "fault",
        {f: (f,) for f in faults},
        mb,
        ib,
    )


THREE = {
    "priors": {"A": 0.05, "B": 0.1, "C": 0.2},
    "links": {
        "R1": {"A": 0.9},
        "R2": {"A": 0.8, "B": 0.7},
        "R3": {"B": 0.85, "C": 0.6},
    },
}


# ---------------------------------------------------------------------------------------
# brute force
# ---------------------------------------------------------------------------------------


def test_metrics_match_brute_force(builders, oracle):
    """Every headline metric recomputed by loops over enumerated exact posteriors."""
    net = noisy_or_network(**THREE, leak=0.03)
    results = sample_results(net, 600, np.random.default_rng(3), builders)
    results.loc[5, "status"] = "failed"  # ignored
    report = evaluate_accuracy(net, results, threshold=0.4)
    ok = results[results["status"] == "ok"].reset_index(drop=True)
    orc = oracle(net)
    comps = list(net.components)

    brier, pairs = 0.0, 0
    conf = {c: dict(tp=0, fp=0, fn=0, tn=0) for c in comps}
    top1, top2, det_single, single = 0.0, 0.0, 0, 0
    fa = nominal = missed = faulty = fa_post = 0
    for i, row in ok.iterrows():
        ev = {r: "1" if row[f"{r}:alarm"] else "0" for r in net.residuals}
        post = {c: float(orc.posterior(c, ev)[1]) for c in comps}
        truth = {x for x in (row["component"], row["partner_component"]) if not pd.isna(x)}
        any_alarm = "1" in ev.values()
        for c in comps:
            y = c in truth
            brier += (post[c] - y) ** 2
            pairs += 1
            flag = post[c] >= 0.4
            conf[c]["tp" if flag and y else "fp" if flag else "fn" if y else "tn"] += 1
            assert report.per_scenario.loc[i, f"P:{c}"] == pytest.approx(post[c], abs=1e-9)
        if not truth:
            nominal += 1
            fa += any_alarm
            fa_post += any(p >= 0.4 for p in post.values())
        else:
            faulty += 1
            missed += not any_alarm
        if len(truth) == 1 and any_alarm:
            (t,) = truth
            ranked = sorted(post.values(), reverse=True)
            single += 1
            det_single += 1
            top1 += post[t] == ranked[0]  # no exact ties in this network
            top2 += post[t] >= ranked[1]
        elif len(truth) == 1:
            single += 1

    s = report.summary
    assert s["n_scenarios"] == len(ok) and s["n_failed"] == 1
    assert s["n_nominal"] == nominal and s["n_faulty"] == faulty
    assert s["brier"] == pytest.approx(brier / pairs, abs=1e-12)
    assert s["false_alarm_rate"] == pytest.approx(fa / nominal)
    assert s["false_alarm_rate_posterior"] == pytest.approx(fa_post / nominal)
    assert s["missed_detection_rate"] == pytest.approx(missed / faulty)
    assert s["n_detected_single"] == det_single
    assert s["top1"] == pytest.approx(top1 / det_single)
    assert s["top2"] == pytest.approx(top2 / det_single)
    assert s["top1_all"] == pytest.approx(top1 / single)
    for c in comps:
        got = report.confusion.loc[c]
        assert {k: int(got[k]) for k in ("tp", "fp", "fn", "tn")} == conf[c]
        assert got["recall"] == pytest.approx(conf[c]["tp"] / (conf[c]["tp"] + conf[c]["fn"]))
    # the reliability table partitions every pair once
    assert report.reliability["count"].sum() == pairs
    assert set(report.reliability.columns) >= {
        "bin_lo",
        "bin_hi",
        "mean_predicted",
        "observed",
        "count",
    }


def test_engines_agree():
    net = noisy_or_network(**THREE)
    alarms = np.array([[1, 1, 0], [0, 0, 1], [0, 0, 0], [1, 1, 1]], dtype=bool)
    results = results_frame(net, [("A", None), ("C", None), (None, None), ("A", "B")], alarms)
    a = evaluate_accuracy(net, results, engine="pyagrum")
    b = evaluate_accuracy(net, results, engine="pgmpy")
    cols = [f"P:{c}" for c in net.components]
    np.testing.assert_allclose(a.per_scenario[cols], b.per_scenario[cols], atol=1e-10)
    assert a.summary["n_patterns"] == 4 and a.summary["n_double"] == 1


# ---------------------------------------------------------------------------------------
# isolation references
# ---------------------------------------------------------------------------------------


def test_top1_equals_best_with_distinct_signatures_and_perfect_detection():
    """Distinct signatures, alarms = signatures: top-1 = FSM = best = 1."""
    net = noisy_or_network(
        {"A": 0.05, "B": 0.05, "C": 0.05},
        {"R1": {"A": 0.999}, "R2": {"A": 0.999, "B": 0.999}, "R3": {"B": 0.999, "C": 0.999}},
        leak=1e-4,
    )
    signature = {"A": [1, 1, 0], "B": [0, 1, 1], "C": [0, 0, 1]}
    truths = [(c, None) for c in signature for _ in range(4)]
    alarms = np.array([signature[c] for c, _ in truths], dtype=bool)
    report = evaluate_accuracy(net, results_frame(net, truths, alarms))
    s = report.summary
    assert s["best_top1"] == 1.0 and s["fsm_top1"] == 1.0
    assert s["top1"] == pytest.approx(s["best_top1"])
    assert s["top2"] == s["best_top2"] == 1.0
    assert s["missed_detection_rate"] == 0.0 and s["top1_all"] == s["top1"]
    assert report.signature_source == "network"
    assert report.per_component["signature"].to_dict() == {"A": "110", "B": "011", "C": "001"}
    assert (report.per_component["class_size"] == 1).all()


def test_ties_are_counted_fractionally():
    """Two indistinguishable components: each gets half a top-1, a full top-2."""
    net = noisy_or_network(
        {"A": 0.1, "B": 0.1, "C": 0.02},
        {"R1": {"A": 0.9, "B": 0.9}, "R2": {"C": 0.9}},
    )
    truths = [("A", None), ("B", None), ("A", None), ("C", None)]
    alarms = np.array([[1, 0], [1, 0], [1, 0], [0, 1]], dtype=bool)
    report = evaluate_accuracy(net, results_frame(net, truths, alarms))
    ps = report.per_scenario
    assert ps["top1"].tolist() == [0.5, 0.5, 0.5, 1.0]
    assert ps["top2"].tolist() == [1.0, 1.0, 1.0, 1.0]
    assert ps["rank"].tolist() == [1.5, 1.5, 1.5, 1.0]
    assert ps["class_size"].tolist() == [2, 2, 2, 1]
    assert report.summary["top1"] == pytest.approx(0.625)
    assert report.summary["top1"] == pytest.approx(report.summary["best_top1"])
    assert ps["predicted"].tolist()[:3] == ["A", "A", "A"]  # display: network order


def test_fsm_baseline_hand_worked():
    """FSM-only candidates, exact and nearest-Hamming, on a hand-worked example.

    Component signatures (R1 R2 R3): A = 110 (two parameters OR-ed), B = 011,
    sensor_x = 011 (FSM row "sensor:x"), C = 001.  Z is not a network component and R4
    not a network residual: both are dropped.
    """
    net = noisy_or_network(
        {"A": 0.05, "B": 0.05, "sensor_x": 0.05, "C": 0.05},
        {
            "R1": {"A": 0.9},
            "R2": {"A": 0.9, "B": 0.9, "sensor_x": 0.9},
            "R3": {"B": 0.9, "sensor_x": 0.9, "C": 0.9},
        },
        leak=0.05,
    )
    fsm = make_fsm(
        ["A.p1", "A.p2", "B.p", "sensor:x", "C.p", "Z.p"],
        ["A", "A", "B", "sensor:x", "C", "Z"],
        ["R1", "R2", "R3", "R4"],
        [
            [1, 0, 0, 0],
            [0, 1, 0, 1],
            [0, 1, 1, 0],
            [0, 1, 1, 0],
            [0, 0, 1, 0],
            [1, 1, 1, 1],
        ],
    )
    truths = [("A", None), ("B", None), ("C", None), ("C", None), ("A", None), ("B", None)]
    alarms = np.array(
        [[1, 1, 0], [0, 1, 1], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 0, 0]], dtype=bool
    )
    report = evaluate_accuracy(net, results_frame(net, truths, alarms), fsm=fsm)
    ps = report.per_scenario
    assert ps["fsm_match"].tolist() == ["exact", "exact", "exact", "nearest", "nearest", "no-alarm"]
    assert ps["fsm_candidates"].tolist() == [
        "A",
        "B, sensor_x",
        "C",
        "C",
        "A, B, sensor_x",
        "",
    ]
    np.testing.assert_allclose(ps["fsm_top1"], [1, 0.5, 1, 1, 1 / 3, 0])
    np.testing.assert_allclose(ps["fsm_top2"], [1, 1, 1, 1, 2 / 3, 0])
    s = report.summary
    assert s["fsm_top1"] == pytest.approx((1 + 0.5 + 1 + 1 + 1 / 3) / 5)
    assert s["fsm_top1_all"] == pytest.approx((1 + 0.5 + 1 + 1 + 1 / 3) / 6)
    assert s["fsm_exact_rate"] == pytest.approx(3 / 5)
    assert s["best_top1"] == pytest.approx((1 + 0.5 + 1 + 1 + 1) / 5)
    assert s["best_top2"] == 1.0
    assert report.signature_source == "fsm"
    assert report.per_component.loc["sensor_x", "class_size"] == 2
    assert report.per_component.loc["A", "signature"] == "110"


def test_structurally_undetectable_component_has_no_class():
    """A component that moves no residual: class size 0, best achievable 0 on noise alarms."""
    net = noisy_or_network(
        {"A": 0.05, "B": 0.05, "D": 0.05},
        {"R1": {"A": 0.9}, "R2": {"B": 0.9}},
        leak=0.05,
    )
    truths = [("D", None), ("A", None)]
    alarms = np.array([[1, 0], [1, 0]], dtype=bool)
    report = evaluate_accuracy(net, results_frame(net, truths, alarms))
    assert report.per_component.loc["D", "signature"] == "00"
    assert report.per_component.loc["D", "class_size"] == 0
    assert report.per_scenario["best_top1"].tolist() == [0.0, 1.0]
    assert report.per_scenario["fsm_top1"].tolist() == [0.0, 1.0]
    assert report.summary["best_top1"] == 0.5


# ---------------------------------------------------------------------------------------
# calibration (property test)
# ---------------------------------------------------------------------------------------


def _calibration_z(report: AccuracyReport) -> list[float]:
    """Per reliability bin: |sum y - sum p| / sqrt(2 sum p(1-p)) (a binomial z-score).

    Pairs of one scenario can be correlated; Var(Y1 + Y2) <= 2 (Var Y1 + Var Y2) bounds
    the variance whatever the correlation.
    """
    ps = report.per_scenario
    p = np.concatenate([ps[f"P:{c}"].to_numpy() for c in report.components])
    y = np.concatenate(
        [
            ((ps["component"] == c) | (ps["partner_component"] == c)).to_numpy()
            for c in report.components
        ]
    )
    out = []
    for lo, hi, count, observed, mean in report.reliability[
        ["bin_lo", "bin_hi", "count", "observed", "mean_predicted"]
    ].itertuples(index=False):
        if count < 30:
            continue
        inside = (p >= lo) & ((p < hi) | (hi == 1.0))
        assert inside.sum() == count
        assert observed == pytest.approx(y[inside].mean())
        assert mean == pytest.approx(p[inside].mean())
        var = 2 * float(np.sum(p[inside] * (1 - p[inside])))
        out.append(abs(float(y[inside].sum() - p[inside].sum())) / math.sqrt(max(var, 1e-9)))
    return out


@pytest.mark.parametrize("seed", [11, 12, 13])
def test_exact_posteriors_are_calibrated_on_data_from_the_net(builders, seed):
    """Scenarios sampled from the network: its posteriors are calibrated within 4 sigma.

    Two components, so every sampled scenario (0, 1 or 2 faults) fits the labels.
    """
    net = noisy_or_network(
        {"A": 0.15, "B": 0.3},
        {"R1": {"A": 0.8}, "R2": {"A": 0.5, "B": 0.6}, "R3": {"B": 0.4}},
        leak=0.05,
    )
    results = sample_results(net, 3000, np.random.default_rng(seed), builders)
    report = evaluate_accuracy(net, results, n_bins=10)
    z = _calibration_z(report)
    assert len(z) >= 3
    assert max(z) < 4.0, z
    # the reliability table's own gap is small, too
    assert report.summary["ece"] < 0.05


def test_calibration_check_detects_a_miscalibrated_network(builders):
    """The same data scored by a network with wrong priors fails the calibration check."""
    truth = noisy_or_network(
        {"A": 0.15, "B": 0.3},
        {"R1": {"A": 0.8}, "R2": {"A": 0.5, "B": 0.6}, "R3": {"B": 0.4}},
        leak=0.05,
    )
    wrong = noisy_or_network(
        {"A": 0.01, "B": 0.01},
        {"R1": {"A": 0.8}, "R2": {"A": 0.5, "B": 0.6}, "R3": {"B": 0.4}},
        leak=0.05,
    )
    results = sample_results(truth, 3000, np.random.default_rng(11), builders)
    assert max(_calibration_z(evaluate_accuracy(wrong, results))) > 4.0
    assert (
        evaluate_accuracy(wrong, results).summary["brier"]
        > evaluate_accuracy(truth, results).summary["brier"]
    )


# ---------------------------------------------------------------------------------------
# bad input
# ---------------------------------------------------------------------------------------


def _base():
    net = noisy_or_network(**THREE)
    alarms = np.array([[1, 1, 0], [0, 0, 0]], dtype=bool)
    return net, results_frame(net, [("A", None), (None, None)], alarms)


@pytest.mark.parametrize(
    ("mutate", "kwargs", "message"),
    [
        (
            lambda f: f.drop(columns=["R2:alarm"]),
            {},
            r"no column 'R2:alarm' for residual node 'R2' of network 'acc'",
        ),
        (
            lambda f: f.assign(component=["motor", None]),
            {},
            r"scenario 0, column 'component': unknown component 'motor'; expected one of",
        ),
        (
            lambda f: f.assign(partner_component=[None, "gear"]),
            {},
            r"scenario 1, column 'partner_component': unknown component 'gear'",
        ),
        (
            lambda f: f.assign(**{"R1:alarm": ["yes", False]}),
            {},
            r"scenario 0, column 'R1:alarm': alarm 'yes' is not a boolean",
        ),
        (lambda f: f.drop(columns=["status"]), {}, r"no column 'status'"),
        (lambda f: f.drop(columns=["component"]), {}, r"no column 'component'"),
        (lambda f: f.assign(status="failed"), {}, r"no row with status 'ok' \(of 2 rows\)"),
        (lambda f: f, {"threshold": 1.5}, r"threshold=1.5: expected a number in \[0, 1\]"),
        (lambda f: f, {"n_bins": 0}, r"n_bins=0: expected a positive integer"),
        (lambda f: f, {"engine": "gibbs"}, r"engine 'gibbs' is unknown"),
        (
            lambda f: f,
            {"fsm": make_fsm(["A.p"], ["A"], ["R1", "R2"], [[1, 1]])},
            r"fsm of model 'hand' has no column for residual node 'R3'",
        ),
    ],
)
def test_bad_input_raises_one_line_error(mutate, kwargs, message):
    net, frame = _base()
    with pytest.raises(NetworkSpecificationError, match=message) as info:
        evaluate_accuracy(net, mutate(frame), **kwargs)
    assert "\n" not in str(info.value)


def test_missing_partner_column_means_single_faults():
    net, frame = _base()
    report = evaluate_accuracy(net, frame.drop(columns=["partner_component"]))
    assert report.summary["n_single"] == 1 and report.summary["n_nominal"] == 1


# ---------------------------------------------------------------------------------------
# report text and figures
# ---------------------------------------------------------------------------------------


def test_markdown_and_plots(tmp_path, builders):
    net = noisy_or_network(**THREE, leak=0.03)
    results = sample_results(net, 400, np.random.default_rng(5), builders)
    report = evaluate_accuracy(net, results)
    text = report.to_markdown()
    for heading in ("## Isolation", "## Confusion per component", "## Reliability"):
        assert heading in text
    assert "| Bayesian network |" in text and "| FSM only |" in text
    paths = plot_accuracy(report, tmp_path / "figs")
    assert set(paths) == {"confusion", "reliability", "isolation"}
    for path in paths.values():
        data = path.read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000
    with pytest.raises(NetworkSpecificationError, match="expected an AccuracyReport"):
        plot_accuracy(report.summary, tmp_path)  # type: ignore[arg-type]
