"""The values a report shows that take inference, computed before any formatting.

:func:`build_report_data` runs the queries a report needs (component priors, detection
probabilities, the diagnosis and ranked propagation paths of each example alarm
pattern) and returns them in a frozen :class:`ReportData`;
:func:`prognosis.report.write_report` only formats it.  The input checks and the
selection of example patterns shared by both are here too.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import networkx as nx
import numpy as np
import pandas as pd

from prognosis.exceptions import InferenceError, PrognosisError
from prognosis.inference import Diagnosis, diagnose, propagation_paths
from prognosis.network_model import PrognosisNetwork
from prognosis.structure import NOMINAL_STATES

__all__ = [
    "MAX_EXAMPLES",
    "TOP_PATHS",
    "ReportError",
    "ExampleResult",
    "ReportData",
    "build_report_data",
    "default_examples",
    "detection_table",
    "results_frame",
    "check_examples",
    "abnormal_state",
    "single_fault_rows",
    "demo_report_inputs",
]

#: Example alarm patterns chosen by default, at most.
MAX_EXAMPLES = 12
#: Paths listed per example.
TOP_PATHS = 5


class ReportError(PrognosisError, ValueError):
    """The report cannot be written from these inputs (bad folder, bad example, ...)."""


def default_examples(
    network: PrognosisNetwork, results: Any, *, limit: int = MAX_EXAMPLES
) -> list[tuple[str, dict[str, int]]]:
    """The most common non-empty alarm pattern of each component's single faults.

    Parameters
    ----------
    network : PrognosisNetwork
        The network; its components are visited in order, its residuals make the
        pattern (columns ``<residual>:alarm`` of ``results``).
    results : prognosis.campaign.CampaignResult or pandas.DataFrame
        Campaign results (rows with ``status == "ok"`` and no partner fault count).
    limit : int, optional
        Most patterns to return.

    Returns
    -------
    list of (str, dict)
        ``(label, pattern)`` pairs, patterns distinct, in component order; the label
        says whose pattern it is and how often it occurred.

    Examples
    --------
    >>> from prognosis.report_data import demo_report_inputs
    >>> d = demo_report_inputs()
    >>> default_examples(d["network"], d["results"])[0]
    ('rotor faults: 2 of 2 scenarios', {'R1': 1, 'R2': 0})
    """
    frame = single_fault_rows(results_frame(results))
    residuals = [r for r in network.residuals if f"{r}:alarm" in frame.columns]
    if not residuals or frame.empty:
        return []
    alarms = frame[[f"{r}:alarm" for r in residuals]].astype("boolean").fillna(False)
    alarms = alarms.astype(int)
    alarms.columns = residuals
    chosen: dict[tuple[int, ...], list[str]] = {}
    labels: dict[tuple[int, ...], str] = {}
    for component in network.components:
        rows = alarms[frame["component"].astype("string") == component]
        n_rows = len(rows)
        rows = rows[rows.sum(axis=1) > 0]  # a planner sees alarms: the commonest non-empty
        if rows.empty:
            continue
        counts = rows.value_counts(sort=False)
        counts = counts.sort_values(ascending=False, kind="stable")
        pattern = tuple(int(x) for x in counts.index[0])
        if pattern in chosen:
            chosen[pattern].append(component)
            continue
        chosen[pattern] = [component]
        labels[pattern] = f"{int(counts.iloc[0])} of {n_rows} scenarios"
    out = []
    for pattern, components in chosen.items():
        label = f"{', '.join(components)} faults: {labels[pattern]}"
        out.append((label, dict(zip(residuals, pattern, strict=True))))
    return out[:limit]


def detection_table(network: PrognosisNetwork) -> pd.DataFrame:
    """Detection probabilities ``P(R = 1 | c faulty, every other component ok)``.

    The variables in between are summed out (an exact query per component).  The row
    ``"none faulty"`` gives the false-alarm probabilities with every component ok.

    Parameters
    ----------
    network : PrognosisNetwork
        A network with layers; a component's faulty state is its first non-``ok``
        state, a residual's alarm state its first non-``0`` state.

    Returns
    -------
    pandas.DataFrame
        Column ``component``, then one column per residual.

    Raises
    ------
    InferenceError
        If a single-fault configuration has probability zero.

    Examples
    --------
    >>> from prognosis.report_data import demo_report_inputs
    >>> t = detection_table(demo_report_inputs()["network"])
    >>> list(t.columns), list(t["component"])
    (['component', 'R1', 'R2'], ['none faulty', 'rotor', 'stator'])
    """
    components = list(network.components)
    residuals = list(network.residuals)
    rows = []
    for faulty in [None, *components]:
        evidence = {c: abnormal_state(network, c) if c == faulty else NOMINAL_STATES["component"]
                    for c in components}
        d = diagnose(network, evidence, targets=residuals, explanation="none")
        row: dict[str, Any] = {"component": "none faulty" if faulty is None else faulty}
        for r in residuals:
            row[r] = d.probability(r, abnormal_state(network, r))
        rows.append(row)
    return pd.DataFrame(rows, columns=["component", *residuals])


def results_frame(results: Any) -> pd.DataFrame:
    """The campaign results table of a CampaignResult or a DataFrame.

    Parameters
    ----------
    results : prognosis.campaign.CampaignResult or pandas.DataFrame
        Campaign results.

    Returns
    -------
    pandas.DataFrame
        One row per scenario.

    Raises
    ------
    ReportError
        If it is neither, or has no ``status`` column.
    """
    frame = getattr(results, "frame", results)
    if not isinstance(frame, pd.DataFrame):
        raise ReportError(
            f"results: expected a CampaignResult or a pandas DataFrame, found "
            f"{type(results).__name__}"
        )
    if "status" not in frame.columns:
        raise ReportError("results: no 'status' column; expected campaign results")
    return frame


def check_examples(
    network: PrognosisNetwork, examples: Sequence[Mapping[str, Any]]
) -> list[tuple[str, dict[str, int]]]:
    """Check alarm patterns given for the report and label them.

    Parameters
    ----------
    network : PrognosisNetwork
        The network.
    examples : sequence of Mapping[str, int]
        Residual to 0/1.

    Returns
    -------
    list of (str, dict of str to int)
        ``("given pattern i (n alarms)", pattern)`` pairs.

    Raises
    ------
    ReportError
        If an example is not a mapping, names a node that is not a residual, or a
        value other than 0/1.
    """
    if isinstance(examples, Mapping) or not isinstance(examples, Iterable):
        raise ReportError("examples: expected a list of mappings residual -> 0/1")
    out = []
    for i, example in enumerate(examples):
        if not isinstance(example, Mapping):
            raise ReportError(
                f"examples[{i}]: expected a mapping residual -> 0/1, found "
                f"{type(example).__name__}"
            )
        pattern: dict[str, int] = {}
        for node, value in example.items():
            if node not in network.residuals:
                raise ReportError(
                    f"examples[{i}]: '{node}' is not a residual of network "
                    f"'{network.name}'; expected one of {network.residuals}"
                )
            text = str(int(value)) if isinstance(value, bool | np.bool_) else str(value)
            if text not in ("0", "1"):
                raise ReportError(
                    f"examples[{i}]: residual '{node}' = {value!r}; expected 0 or 1"
                )
            pattern[str(node)] = int(text)
        alarms = [r for r, v in pattern.items() if v]
        out.append((f"given pattern {i + 1}" + (f" ({len(alarms)} alarms)"), pattern))
    return out


def abnormal_state(network: PrognosisNetwork, node: str) -> str:
    """The first state of a node other than its nominal one.

    Parameters
    ----------
    network : PrognosisNetwork
        A network with layers.
    node : str
        One of its nodes.

    Returns
    -------
    str
        Such as ``"faulty"`` for a component or ``"1"`` for a residual.
    """
    nominal = network.nominal_state(node)
    for state in network.states[node]:
        if state != nominal:
            return state
    raise ReportError(f"node '{node}' has no abnormal state")  # pragma: no cover


def single_fault_rows(frame: pd.DataFrame) -> pd.DataFrame:
    """The successful scenarios with at most one fault.

    Parameters
    ----------
    frame : pandas.DataFrame
        Campaign results.

    Returns
    -------
    pandas.DataFrame
        Rows with ``status == "ok"`` and no partner component (an empty ``component``
        column when the results have none).
    """
    ok = frame[frame["status"].astype("string") == "ok"]
    if "partner_component" in ok.columns:
        ok = ok[ok["partner_component"].isna()]
    if "component" not in ok.columns:
        return ok.iloc[0:0].assign(component=pd.Series(dtype="string"))
    return ok



@dataclass(frozen=True, eq=False)
class ExampleResult:
    """The diagnosis of one example alarm pattern.

    Attributes
    ----------
    label : str
        Whose pattern it is (``"rotor faults: 2 of 2 scenarios"``).
    pattern : Mapping[str, int]
        Residual to 0/1 (others unobserved).
    diagnosis : Diagnosis or None
        Posterior and most probable explanation; ``None`` when not diagnosable.
    paths : pandas.DataFrame or None
        The :data:`TOP_PATHS` best propagation paths.
    faulty : tuple of float
        P(faulty | pattern) of each component, in network order.
    error : InferenceError or None
        Why the pattern is not diagnosable (probability zero).
    """

    label: str
    pattern: Mapping[str, int]
    diagnosis: Diagnosis | None = None
    paths: pd.DataFrame | None = None
    faulty: tuple[float, ...] = ()
    error: InferenceError | None = None


@dataclass(frozen=True, eq=False)
class ReportData:
    """Every inferred value of a report.

    Attributes
    ----------
    priors : Mapping[str, float]
        Prior P(faulty) of each component (from its CPD).
    detection : pandas.DataFrame or None
        :func:`detection_table`, or ``None`` when it could not be computed.
    detection_error : InferenceError or None
        Why not.
    examples : tuple of ExampleResult
        The example alarm patterns, diagnosed.
    """

    priors: Mapping[str, float]
    detection: pd.DataFrame | None
    detection_error: InferenceError | None
    examples: tuple[ExampleResult, ...]


def build_report_data(
    network: PrognosisNetwork,
    results: Any,
    examples: Sequence[tuple[str, Mapping[str, int]]] | None = None,
) -> ReportData:
    """Run every query a report shows.

    Parameters
    ----------
    network : PrognosisNetwork
        A network with layers.
    results : prognosis.campaign.CampaignResult or pandas.DataFrame
        Campaign results (for the default examples).
    examples : sequence of (str, Mapping[str, int]), optional
        Labelled alarm patterns (:func:`check_examples`); default
        :func:`default_examples` of ``results``.

    Returns
    -------
    ReportData
        Priors, detection probabilities, and each example's diagnosis and paths; a
        query of probability zero is recorded as the example's (or the detection
        table's) error, not raised.

    Examples
    --------
    >>> d = demo_report_inputs()
    >>> data = build_report_data(d["network"], d["results"])
    >>> data.examples[0].label, data.examples[0].error is None, list(data.detection.columns)
    ('rotor faults: 2 of 2 scenarios', True, ['component', 'R1', 'R2'])
    """
    frame = results_frame(results)
    priors = {c: 1.0 - network.cpd(c).column()[NOMINAL_STATES["component"]]
              for c in network.components}
    try:
        detection, detection_error = detection_table(network), None
    except InferenceError as err:
        detection, detection_error = None, err
    chosen = list(examples) if examples is not None else default_examples(network, frame)
    done = []
    for label, pattern in chosen:
        try:
            d = diagnose(network, pattern)
            paths = propagation_paths(network, pattern, top=TOP_PATHS, prefer_variables=True)
        except InferenceError as err:
            done.append(ExampleResult(label, dict(pattern), error=err))
            continue
        faulty = tuple(d.probability(c, abnormal_state(network, c)) for c in network.components)
        done.append(ExampleResult(label, dict(pattern), d, paths, faulty))
    return ReportData(priors, detection, detection_error, tuple(done))


def demo_report_inputs() -> dict[str, Any]:
    """Small, fast inputs for the doctests: the DC motor and a two-component network.

    Returns
    -------
    dict
        Keyword arguments of :func:`prognosis.report.write_report`: ``bg``, ``arrs``,
        ``fsm``, ``dag``, ``network`` and ``results``.
    """
    from bg_core.arr import derive_arrs
    from bg_core.examples import load_example
    from bg_core.fsm import fault_signature_matrix
    from prognosis.learning import learn_network

    bg = load_example("dc_motor")
    arrs = derive_arrs(bg)
    fsm = fault_signature_matrix(arrs)
    dag = nx.DiGraph()
    dag.add_nodes_from(["rotor", "stator"], layer="component")
    dag.add_nodes_from(["R1", "R2"], layer="residual")
    dag.add_edges_from([("rotor", "R1"), ("stator", "R1"), ("stator", "R2")])
    labels = ["rotor", "rotor", "stator", "stator", None, None]
    alarms = {"R1": [1, 1, 1, 1, 0, 0], "R2": [0, 0, 1, 0, 0, 1]}
    results = pd.DataFrame({
        "scenario_id": range(6), "fault": labels, "component": labels,
        "partner_component": [None] * 6, "status": ["ok"] * 6, "message": [""] * 6,
        **{f"{r}:alarm": [bool(v) for v in a] for r, a in alarms.items()},
        **{f"{r}:peak": [2.0 if v else 0.3 for v in a] for r, a in alarms.items()},
    })
    table = pd.DataFrame({
        "rotor": ["faulty" if c == "rotor" else "ok" for c in labels],
        "stator": ["faulty" if c == "stator" else "ok" for c in labels],
        **{r: [str(v) for v in a] for r, a in alarms.items()},
    })
    net = learn_network(dag, table, failure_rates={"rotor": 5.0, "stator": 10.0},
                        horizon_hours=8760.0)
    return {"bg": bg, "arrs": arrs, "fsm": fsm, "dag": dag, "network": net,
            "results": results}
