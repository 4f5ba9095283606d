"""Accuracy of a prognosis network on a held-out campaign.

:func:`evaluate_accuracy` replays the alarm vector of every scenario of a campaign
results frame through the network (:func:`prognosis.inference.diagnose_batch`, each
distinct alarm pattern computed once) and scores the component posteriors against the
scenario labels:

- a confusion matrix per component (predicted faulty iff ``P(faulty | alarms) >=
  threshold``), with precision and recall;
- top-1 and top-2 isolation accuracy over the single-fault scenarios, among the detected
  ones (at least one alarm) and among all of them (an undetected scenario scores 0);
- false-alarm and missed-detection rates;
- the Brier score over all (scenario, component) pairs and a reliability table;
- two references on the same alarms: *FSM-only* isolation (the components whose binary
  signature equals the alarm vector) and the *best achievable* given the isolability
  classes of the component-level signature matrix.

Ranking and ties.  Components are ranked by posterior, highest first.  Components whose
posteriors differ by at most ``1e-12`` are tied, and a tie is counted fractionally, as
the expected score of breaking it uniformly at random: if ``g`` components have a higher
posterior than the truth and ``t`` (the truth included) have the same, the top-``k``
credit is ``min(1, max(0, (k - g) / t))``.  The same rule scores the FSM baseline, whose
candidates are all tied.  The single "predicted" component shown per scenario is the
first of the highest posteriors in network order (a deterministic display choice that
no metric uses).

:func:`plot_accuracy` draws the confusion heat map, the reliability diagram and the
isolation comparison (matplotlib, Agg canvas, imported on call).

References
----------
.. [1] The evaluation this toolkit reports (its own choice): top-1/top-k isolation
   accuracy, per-component confusion, false-alarm and missed-detection rates, detection
   delay, and calibration of the posteriors ([2], [3]).
.. [2] Brier, G. W., "Verification of forecasts expressed in terms of probability",
   *Monthly Weather Review* 78(1), 1950.
.. [3] DeGroot, M. H. and Fienberg, S. E., "The comparison and evaluation of
   forecasters", *The Statistician* 32, 1983 (reliability diagrams).
.. [4] Samantaray, A. K. and Ould Bouamama, B., *Model-based Process Supervision: A Bond
   Graph Approach*, Springer 2008, ch. 5 (fault signature matrix, isolability).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from typing import Any

import networkx as nx
import numpy as np
import pandas as pd

from bg_core.fsm import FaultSignatureMatrix
from prognosis.accuracy_plots import plot_accuracy
from prognosis.accuracy_report import CONFUSION_COLUMNS, RELIABILITY_COLUMNS, AccuracyReport
from prognosis.batch import diagnose_batch
from prognosis.evidence import ENGINES, Engine
from prognosis.exceptions import NetworkSpecificationError
from prognosis.network_model import PrognosisNetwork

__all__ = [
    "TIE_TOLERANCE",
    "AccuracyReport",
    "evaluate_accuracy",
    "plot_accuracy",
]

logger = logging.getLogger(__name__)

#: Posteriors closer than this are tied when ranking components.
TIE_TOLERANCE: float = 1e-12


# ---------------------------------------------------------------------------------------
# Input checks
# ---------------------------------------------------------------------------------------


def _is_missing(value: Any) -> bool:
    if value is None or value is pd.NA:
        return True
    if isinstance(value, float | np.floating) and math.isnan(value):
        return True
    return isinstance(value, str) and value.strip() == ""


def _labels(frame: pd.DataFrame, column: str, components: Sequence[str]) -> list[str | None]:
    if column not in frame.columns:
        if column == "partner_component":
            return [None] * len(frame)
        raise NetworkSpecificationError(
            f"results: no column '{column}'; expected the scenario labels of a campaign "
            "results frame (None for nominal scenarios)"
        )
    known = set(components)
    out: list[str | None] = []
    ids = _scenario_ids(frame)
    for sid, value in zip(ids, frame[column].tolist(), strict=True):
        if _is_missing(value):
            out.append(None)
        elif str(value) in known:
            out.append(str(value))
        else:
            raise NetworkSpecificationError(
                f"results: scenario {sid!r}, column '{column}': unknown component "
                f"{value!r}; expected one of the network's components {tuple(components)}"
            )
    return out


def _scenario_ids(frame: pd.DataFrame) -> list[Any]:
    values = frame["scenario_id"].tolist() if "scenario_id" in frame.columns else frame.index
    return [v.item() if isinstance(v, np.generic) else v for v in values]


def _alarms(frame: pd.DataFrame, net: PrognosisNetwork) -> np.ndarray:
    ids = _scenario_ids(frame)
    out = np.zeros((len(frame), len(net.residuals)), dtype=bool)
    for j, residual in enumerate(net.residuals):
        column = f"{residual}:alarm"
        if column not in frame.columns:
            raise NetworkSpecificationError(
                f"results: no column '{column}' for residual node '{residual}' of network "
                f"'{net.name}'; expected one boolean alarm column per residual node"
            )
        series = frame[column]
        if series.dtype == bool:
            out[:, j] = series.to_numpy()
            continue
        for i, value in enumerate(series.tolist()):
            if isinstance(value, bool | np.bool_):
                out[i, j] = bool(value)
            elif isinstance(value, int | float | np.integer | np.floating) and value in (0, 1):
                out[i, j] = bool(value)
            else:
                raise NetworkSpecificationError(
                    f"results: scenario {ids[i]!r}, column '{column}': alarm {value!r} is not "
                    "a boolean; expected True/False (or 0/1)"
                )
    return out


def _check_network(net: PrognosisNetwork) -> None:
    if not isinstance(net, PrognosisNetwork):
        raise NetworkSpecificationError(
            f"net: expected a PrognosisNetwork, found {type(net).__name__}"
        )
    if not net.has_layers or not net.components or not net.residuals:
        raise NetworkSpecificationError(
            f"network '{net.name}': accuracy needs layer information with at least one "
            "component and one residual node"
        )
    for node in (*net.components, *net.residuals):
        if net.nominal_state(node) is None:
            raise NetworkSpecificationError(
                f"{net.layers[node]} '{node}': states {net.states[node]} have no nominal "
                "state; expected 'ok' (component) or '0' (residual)"
            )
    for residual in net.residuals:
        if set(net.states[residual]) != {"0", "1"}:
            raise NetworkSpecificationError(
                f"residual '{residual}': states {net.states[residual]}; expected ('0', '1') "
                "to read the campaign's boolean alarms"
            )


def _signatures(net: PrognosisNetwork, fsm: FaultSignatureMatrix | None) -> tuple[np.ndarray, str]:
    """Binary signature of every network component over the network's residuals."""
    components, residuals = list(net.components), list(net.residuals)
    if fsm is None:
        graph = net.to_digraph()
        rows = []
        for c in components:
            reach = nx.descendants(graph, c)
            rows.append([r in reach for r in residuals])
        return np.array(rows, dtype=bool).reshape(len(components), len(residuals)), "network"
    if not isinstance(fsm, FaultSignatureMatrix):
        raise NetworkSpecificationError(
            f"fsm: expected a FaultSignatureMatrix or None, found {type(fsm).__name__}"
        )
    comp = fsm.by_component()
    missing = [r for r in residuals if r not in comp.residuals]
    if missing:
        raise NetworkSpecificationError(
            f"fsm of model '{comp.model}' has no column for residual node '{missing[0]}'; "
            f"expected every residual of network '{net.name}' among {comp.residuals}"
        )
    cols = [comp.residuals.index(r) for r in residuals]
    by_name: dict[str, np.ndarray] = {}
    for i, name in enumerate(comp.faults):
        # FSM rows of sensors are named "sensor:<name>", catalogue health nodes
        # "sensor_<name>": match the exact name first, then with ':' read as '_'.
        key = name if name in net.components else name.replace(":", "_")
        if key in net.components and key not in by_name:
            by_name[key] = np.asarray(comp.matrix[i, cols], dtype=bool)
    sig = np.zeros((len(components), len(residuals)), dtype=bool)
    for k, c in enumerate(components):
        if c in by_name:
            sig[k] = by_name[c]
    return sig, "fsm"


# ---------------------------------------------------------------------------------------
# Scores
# ---------------------------------------------------------------------------------------


def _topk_credit(greater: np.ndarray, tied: np.ndarray, k: int) -> np.ndarray:
    """Expected top-k hit when ``greater`` rank above the truth and ``tied`` tie with it.

    A tie is broken uniformly at random: the truth's rank is uniform on
    ``greater + 1 .. greater + tied``.
    """
    return np.clip((k - greater) / tied, 0.0, 1.0)


def _fsm_candidates(sig: np.ndarray, pattern: np.ndarray) -> tuple[np.ndarray, str]:
    """Exact signature matches, else the detectable rows nearest in Hamming distance."""
    if not pattern.any():
        return np.zeros(len(sig), dtype=bool), "no-alarm"
    exact = (sig == pattern).all(axis=1)
    if exact.any():
        return exact, "exact"
    detectable = sig.any(axis=1)
    if not detectable.any():
        return np.zeros(len(sig), dtype=bool), "none"
    distance = np.where(detectable, (sig != pattern).sum(axis=1), np.iinfo(np.int64).max)
    return distance == distance.min(), "nearest"


def _mean(values: np.ndarray) -> float:
    return float(np.mean(values)) if values.size else math.nan


def _ratio(num: float, den: float) -> float:
    return float(num / den) if den else math.nan


def _reliability(p: np.ndarray, y: np.ndarray, n_bins: int) -> pd.DataFrame:
    edges = np.linspace(0.0, 1.0, n_bins + 1)
    idx = np.clip(np.digitize(p, edges[1:-1], right=False), 0, n_bins - 1)
    count = np.bincount(idx, minlength=n_bins)
    sum_p = np.bincount(idx, weights=p, minlength=n_bins)
    sum_y = np.bincount(idx, weights=y.astype(float), minlength=n_bins)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean_p = np.where(count > 0, sum_p / np.maximum(count, 1), np.nan)
        observed = np.where(count > 0, sum_y / np.maximum(count, 1), np.nan)
    return pd.DataFrame(
        {
            "bin_lo": edges[:-1],
            "bin_hi": edges[1:],
            "mean_predicted": mean_p,
            "observed": observed,
            "count": count.astype(int),
        },
        columns=list(RELIABILITY_COLUMNS),
    )


def evaluate_accuracy(
    net: PrognosisNetwork,
    results: pd.DataFrame,
    *,
    fsm: FaultSignatureMatrix | None = None,
    threshold: float = 0.5,
    engine: Engine = "pyagrum-ss",
    n_bins: int = 10,
) -> AccuracyReport:
    """Score the network's component posteriors on a labelled (held-out) campaign.

    Only rows with ``status == "ok"`` are used.  The evidence of a row is the alarm of
    every residual node of the network (column ``<residual>:alarm``); the truth is the
    set of its ``component`` and ``partner_component`` labels (both missing: a nominal
    scenario; a missing ``partner_component`` column means no double faults).

    Parameters
    ----------
    net : PrognosisNetwork
        A network with layers (components and residual nodes with states ``0``/``1``).
    results : pandas.DataFrame
        Campaign results frame (:func:`prognosis.campaign.load_campaign_results`), with
        ``status``, ``component``, optionally ``partner_component`` and
        ``scenario_id``, and the alarm columns.
    fsm : FaultSignatureMatrix, optional
        Signature matrix for the FSM-only baseline and the isolability classes; a
        parameter-level matrix is reduced with ``by_component()``.  Rows are matched to
        the network's components by name (``sensor:w_m`` also matches ``sensor_w_m``);
        rows of other components are dropped (both methods choose among the network's
        components) and a network component without a row gets an all-zero signature.
        Only the columns of the network's residuals are used.  ``None``: each
        component's signature is the set of residuals reachable from it in the network.
    threshold : float, optional
        A component is predicted faulty when its posterior is at least this.
    engine : {"pyagrum", "pyagrum-ss", "pgmpy"}, optional
        Inference engine.
    n_bins : int, optional
        Number of equal-width bins of the reliability table.

    Returns
    -------
    AccuracyReport
        Summary, confusion, per-component, per-scenario and reliability tables.

    Raises
    ------
    NetworkSpecificationError
        If the network has no layers, a residual's alarm column is missing or holds a
        non-boolean value, a label names no component of the network, a required
        column is missing, there is no row with status "ok", the FSM lacks a residual
        of the network, or an option is invalid.
    InferenceError
        If an alarm pattern has probability zero under the network.

    Notes
    -----
    FSM-only isolation: the candidates are the components whose signature row equals
    the alarm vector.  When none does (an alarm pattern no single fault explains), the
    fallback candidates are the detectable components (non-zero row) nearest to the
    vector in Hamming distance (``fsm_match = "nearest"``).  Top-1 credit is
    ``1/|candidates|`` if the truth is a candidate, top-2 ``min(1, 2/|candidates|)``.

    Best achievable: the truth's isolability class (components with the same signature)
    of size ``k`` gives at best ``1/k`` top-1 and ``min(1, 2/k)`` top-2 to a method that
    only knows the binary signatures; a component whose signature is all zero is in no
    class (size 0) and scores 0, since its alarms are noise.  It bounds structural
    isolation, not the network:
    when the campaign's fault mix or the alarm statistics differ within a class, a
    posterior can beat it.

    Examples
    --------
    >>> import pandas as pd
    >>> from prognosis.network import _demo_network
    >>> results = pd.DataFrame({
    ...     "status": ["ok", "ok", "ok", "failed"],
    ...     "component": ["stator", None, None, "stator"],
    ...     "partner_component": [None] * 4,
    ...     "R1:alarm": [True, False, True, False]})
    >>> r = evaluate_accuracy(_demo_network(), results)
    >>> r.summary["n_scenarios"], r.summary["n_failed"], r.summary["top1"]
    (3, 1, 1.0)
    >>> round(r.summary["brier"], 4)  # ((1 - 0.1538)**2 + 0.0011**2 + 0.1538**2) / 3
    0.2465

    References
    ----------
    .. [1] The evaluation this toolkit reports (module references [1]).
    .. [2] Brier, G. W., "Verification of forecasts expressed in terms of probability",
       *Monthly Weather Review* 78(1), 1950.
    """
    _check_network(net)
    if engine not in ENGINES:
        raise NetworkSpecificationError(f"engine {engine!r} is unknown; expected one of {ENGINES}")
    if (
        isinstance(threshold, bool)
        or not isinstance(threshold, int | float)
        or not (0.0 <= float(threshold) <= 1.0)
    ):
        raise NetworkSpecificationError(f"threshold={threshold!r}: expected a number in [0, 1]")
    if isinstance(n_bins, bool) or not isinstance(n_bins, int) or n_bins < 1:
        raise NetworkSpecificationError(f"n_bins={n_bins!r}: expected a positive integer")
    if not isinstance(results, pd.DataFrame):
        raise NetworkSpecificationError(
            f"results: expected a pandas DataFrame, found {type(results).__name__}"
        )
    if "status" not in results.columns:
        raise NetworkSpecificationError(
            "results: no column 'status'; expected a campaign results frame"
        )
    ok_mask = (results["status"] == "ok").to_numpy()
    frame = results.loc[ok_mask]
    n_failed = int(len(results) - len(frame))
    if frame.empty:
        raise NetworkSpecificationError(
            f"results: no row with status 'ok' (of {len(results)} rows); nothing to evaluate"
        )
    components = tuple(net.components)
    residuals = tuple(net.residuals)
    primary = _labels(frame, "component", components)
    partner = _labels(frame, "partner_component", components)
    alarms = _alarms(frame, net)
    sig, source = _signatures(net, fsm)
    ids = _scenario_ids(frame)
    n, m = len(frame), len(components)
    col = {c: j for j, c in enumerate(components)}

    # Truth
    y = np.zeros((n, m), dtype=bool)
    for i, (a, b) in enumerate(zip(primary, partner, strict=True)):
        for label in (a, b):
            if label is not None:
                y[i, col[label]] = True
    n_true = y.sum(axis=1)
    single = n_true == 1
    nominal = n_true == 0
    faulty = ~nominal
    truth_kind = np.where(nominal, "nominal", np.where(single, "single", "double"))

    # Posteriors: diagnose_batch on the distinct alarm patterns, mapped back to the rows
    unique, inverse = np.unique(alarms, axis=0, return_inverse=True)
    inverse = np.asarray(inverse).ravel()
    log = pd.DataFrame(
        {r: np.where(unique[:, j], "1", "0") for j, r in enumerate(residuals)},
        index=pd.RangeIndex(len(unique)),
    )
    post = diagnose_batch(net, log, engine=engine, id_columns=(), targets=list(components))
    p_unique = np.zeros((len(unique), m), dtype=float)
    for j, c in enumerate(components):
        names = [k for k in post.columns if k == c or str(k).startswith(f"{c}=")]
        p_unique[:, j] = post[names].to_numpy(dtype=float).sum(axis=1)
    p = np.clip(p_unique, 0.0, 1.0)[inverse]
    detected: np.ndarray = np.asarray(alarms.any(axis=1), dtype=bool)
    text_unique = ["".join("1" if a else "0" for a in row) for row in unique]
    patterns = [text_unique[k] for k in inverse]

    # FSM candidates per distinct pattern
    found = [_fsm_candidates(sig, row) for row in unique]
    cand = np.array([c for c, _ in found], dtype=bool).reshape(len(unique), m)[inverse]
    how_unique = [h for _, h in found]
    names_unique = [
        ", ".join(c for c, x in zip(components, row, strict=True) if x) for row, _ in found
    ]
    fsm_match = [how_unique[k] for k in inverse]
    fsm_text = [names_unique[k] for k in inverse]

    # Isolation scores of the single-fault rows
    nan = np.full(n, np.nan)
    top1, top2, rank, p_truth = nan.copy(), nan.copy(), nan.copy(), nan.copy()
    fsm_top1, fsm_top2, best_top1, best_top2 = nan.copy(), nan.copy(), nan.copy(), nan.copy()
    class_size = np.zeros(n, dtype=int)
    # Isolability class sizes; a structurally undetectable component (all-zero row) is in
    # no class (as in FaultSignatureMatrix.classes): size 0, best achievable 0.
    same_class = (sig[:, None, :] == sig[None, :, :]).all(axis=2).sum(axis=1)
    same_class = np.where(sig.any(axis=1), same_class, 0)
    srows = np.flatnonzero(single)
    if srows.size:
        t = np.argmax(y[srows], axis=1)
        pr = p[srows]
        pt = pr[np.arange(srows.size), t]
        greater = (pr > pt[:, None] + TIE_TOLERANCE).sum(axis=1)
        tied = (np.abs(pr - pt[:, None]) <= TIE_TOLERANCE).sum(axis=1)
        p_truth[srows] = pt
        top1[srows] = _topk_credit(greater, tied, 1)
        top2[srows] = _topk_credit(greater, tied, 2)
        rank[srows] = greater + (tied + 1) / 2
        hit = cand[srows, t]
        size = np.maximum(cand[srows].sum(axis=1), 1)
        fsm_top1[srows] = np.where(hit, 1.0 / size, 0.0)
        fsm_top2[srows] = np.where(hit, np.minimum(1.0, 2.0 / size), 0.0)
        k = same_class[t]
        class_size[srows] = k
        best_top1[srows] = np.where(k > 0, 1.0 / np.maximum(k, 1), 0.0)
        best_top2[srows] = np.where(k > 0, np.minimum(1.0, 2.0 / np.maximum(k, 1)), 0.0)
    # the first component (network order) within TIE_TOLERANCE of the highest posterior
    top = p >= p.max(axis=1, keepdims=True) - TIE_TOLERANCE
    predicted = [components[j] for j in np.argmax(top, axis=1).tolist()]

    det_single = single & detected

    def over(values: np.ndarray, mask: np.ndarray, *, all_rows: bool = False) -> float:
        if all_rows:
            return _mean(np.where(detected[mask], values[mask], 0.0))
        return _mean(values[mask & detected])

    pred = p >= float(threshold)
    tp = (pred & y).sum(axis=0)
    fp = (pred & ~y).sum(axis=0)
    fn = (~pred & y).sum(axis=0)
    tn = (~pred & ~y).sum(axis=0)
    confusion = pd.DataFrame(
        {
            "tp": tp.astype(int),
            "fp": fp.astype(int),
            "fn": fn.astype(int),
            "tn": tn.astype(int),
            "precision": [_ratio(a, a + b) for a, b in zip(tp, fp, strict=True)],
            "recall": [_ratio(a, a + b) for a, b in zip(tp, fn, strict=True)],
        },
        index=pd.Index(components, name="component"),
        columns=list(CONFUSION_COLUMNS),
    )

    sq = (p - y.astype(float)) ** 2
    reliability = _reliability(p.ravel(), y.ravel(), n_bins)
    weight = reliability["count"].to_numpy() / p.size
    gaps = np.abs(reliability["mean_predicted"] - reliability["observed"]).to_numpy()
    ece = float(np.nansum(weight * gaps))

    rows = []
    for j in range(m):
        mine = single & y[:, j]
        rows.append(
            {
                "n_single": int(mine.sum()),
                "n_detected": int((mine & detected).sum()),
                "detection_rate": _ratio(int((mine & detected).sum()), int(mine.sum())),
                "top1": over(top1, mine),
                "top2": over(top2, mine),
                "top1_all": over(top1, mine, all_rows=True),
                "fsm_top1": over(fsm_top1, mine),
                "fsm_top2": over(fsm_top2, mine),
                "best_top1": over(best_top1, mine),
                "best_top2": over(best_top2, mine),
                "class_size": int(same_class[j]),
                "signature": "".join("1" if x else "0" for x in sig[j]),
                "brier": float(np.mean(sq[:, j])),
            }
        )
    per_component = pd.DataFrame(rows, index=pd.Index(components, name="component"))

    per_scenario = pd.DataFrame(
        {
            "scenario_id": ids,
            "truth": truth_kind,
            "component": primary,
            "partner_component": partner,
            "pattern": patterns,
            "n_alarms": alarms.sum(axis=1).astype(int),
            "detected": detected,
            "predicted": predicted,
            "p_max": p.max(axis=1),
            "p_truth": p_truth,
            "rank": rank,
            "top1": top1,
            "top2": top2,
            "fsm_match": fsm_match,
            "fsm_candidates": fsm_text,
            "fsm_top1": fsm_top1,
            "fsm_top2": fsm_top2,
            "class_size": class_size,
            "best_top1": best_top1,
            "best_top2": best_top2,
            **{f"P:{c}": p[:, j] for j, c in enumerate(components)},
        }
    )

    n_nominal = int(nominal.sum())
    n_faulty = int(faulty.sum())
    summary: dict[str, float] = {
        "n_scenarios": n,
        "n_failed": n_failed,
        "n_nominal": n_nominal,
        "n_faulty": n_faulty,
        "n_single": int(single.sum()),
        "n_double": int((n_true >= 2).sum()),
        "n_detected_single": int(det_single.sum()),
        "n_patterns": len(unique),
        "top1": over(top1, single),
        "top2": over(top2, single),
        "top1_all": over(top1, single, all_rows=True),
        "top2_all": over(top2, single, all_rows=True),
        "fsm_top1": over(fsm_top1, single),
        "fsm_top2": over(fsm_top2, single),
        "fsm_top1_all": over(fsm_top1, single, all_rows=True),
        "fsm_top2_all": over(fsm_top2, single, all_rows=True),
        "fsm_exact_rate": _mean(np.array([h == "exact" for h in fsm_match])[det_single]),
        "best_top1": over(best_top1, single),
        "best_top2": over(best_top2, single),
        "best_top1_all": over(best_top1, single, all_rows=True),
        "best_top2_all": over(best_top2, single, all_rows=True),
        "false_alarm_rate": _ratio(int((nominal & detected).sum()), n_nominal),
        "false_alarm_rate_posterior": _ratio(int((nominal & pred.any(axis=1)).sum()), n_nominal),
        "missed_detection_rate": _ratio(int((faulty & ~detected).sum()), n_faulty),
        "brier": float(np.mean(sq)),
        "ece": ece,
        "threshold": float(threshold),
    }
    logger.debug("evaluate_accuracy: %d scenarios, %d patterns", n, len(unique))
    return AccuracyReport(
        summary=summary,
        confusion=confusion,
        per_component=per_component,
        per_scenario=per_scenario,
        reliability=reliability,
        components=components,
        residuals=residuals,
        signature_source=source,
        engine=str(engine),
    )


