"""The report folder of a prognosis study: HTML, Markdown, CSV tables and PNG figures.

:func:`write_report` turns what a study produced (the bond graph, its ARRs and fault
signature matrix, the propagation DAG, the learned network, the campaign results and,
optionally, the accuracy evaluation) into one folder::

    out_dir/
      index.html    self-contained page (inline CSS), figures referenced from figures/
      README.md     the same content in Markdown
      tables/*.csv  every table of the report, in full
      figures/*.png every figure

The report formats and never queries the network: the values that need inference
(priors, detection probabilities, the diagnosis and paths of each example) come in a
:class:`~prognosis.report_data.ReportData` from
:func:`~prognosis.report_data.build_report_data`, which :func:`write_report` calls when
it is not given one.  The content is built once as a list of sections (paragraphs,
key/value lists, tables, figures, :mod:`prognosis.report_render`) and rendered twice, to
HTML and to Markdown, so the two never disagree.

Figures are drawn with matplotlib on Agg canvases (no pyplot, no global state): the
bond graph (:func:`bg_core.draw.draw_bond_graph`), the fault signature matrix at
component and fault level (:func:`bg_core.fsm.plot_fsm`), the propagation DAG
(:func:`prognosis.propagation.draw_propagation_dag`), the Bayesian network with its
priors, the detection probabilities ``P(R = 1 | only c faulty)`` as a heat map, the
residual peaks per fault on a log scale with the threshold at 1, the posterior of each
example alarm pattern and, when given, the accuracy figures
(:func:`prognosis.accuracy.plot_accuracy`).

Writing is staged: every figure and table goes into a hidden folder inside
``out_dir`` first; only when all of them exist are ``figures/`` and ``tables/``
swapped in and ``README.md`` and, last, ``index.html`` renamed into place.  A run that
fails leaves the previous report as it was, and a run into a folder holding an older
report replaces it (stale figures and tables included).
"""

from __future__ import annotations

import logging
import math
import os
import shutil
import tempfile
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import networkx as nx
import numpy as np
import pandas as pd

from prognosis._report_figures import draw_bars, draw_heatmap, draw_layered, draw_peaks
from prognosis.dag import PropagationDAG, as_digraph
from prognosis.network_model import PrognosisNetwork
from prognosis.report_data import (
    TOP_PATHS,
    ReportData,
    ReportError,
    build_report_data,
    check_examples,
    default_examples,
    detection_table,
    results_frame,
    single_fault_rows,
)
from prognosis.report_folder import (
    ReportBuilder,
    collect_warnings,
    commit_report,
    remove_stale_stages,
)
from prognosis.report_render import (
    KeyValues,
    Section,
    Text,
    error_line,
    format_number,
    plain_value,
    render_html,
    render_markdown,
    shorten,
    wrap_text,
)
from prognosis.structure import NOMINAL_STATES

__all__ = ["ReportError", "ReportData", "write_report", "build_report_data", "default_examples",
           "detection_table"]

logger = logging.getLogger(__name__)

#: Characters of an ARR expression shown in the page (the CSV has all of it).
_MAX_EXPRESSION = 240
#: Group the residual distributions by component when there are more faults than this.
_MAX_FAULT_GROUPS = 16

#: Headline accuracy figures of the summary, with their labels.
_ACCURACY_LABELS = {
    "top1": "top-1 isolation (network, detected single faults)",
    "top2": "top-2 isolation (network)",
    "fsm_top1": "top-1 isolation (FSM only)",
    "best_top1": "top-1 bound (isolability classes)",
    "false_alarm_rate": "false-alarm rate (nominal scenarios with an alarm)",
    "missed_detection_rate": "missed-detection rate (faulty scenarios without alarm)",
    "brier": "Brier score",
}


# ---------------------------------------------------------------------------------------
# Public API
# ---------------------------------------------------------------------------------------


def write_report(
    out_dir: str | os.PathLike[str],
    *,
    bg: Any,
    arrs: Any,
    fsm: Any,
    dag: PropagationDAG | nx.DiGraph,
    network: PrognosisNetwork,
    results: Any,
    accuracy: Any = None,
    examples: Sequence[Mapping[str, Any]] | None = None,
    title: str | None = None,
    progress: Callable[[str], None] | None = None,
    data: ReportData | None = None,
) -> Path:
    """Write the report folder of a prognosis study.

    Sections: summary; bond graph; ARRs; fault signature matrix (component and fault
    level, with Mb and Ib); propagation DAG and its edges; Bayesian network (drawing,
    priors, CPD sizes, detection probabilities); residual distributions per fault;
    example alarm patterns (posterior bars and ranked propagation paths); accuracy
    (when ``accuracy`` is given); notes (warnings raised while drawing).

    Parameters
    ----------
    out_dir : str or path-like
        Report folder; created if missing.  An older report in it is replaced; other
        files in it are left alone.
    bg : bg_core.graph.BondGraph
        The model.
    arrs : bg_core.arr.ARRSet
        Its ARRs (:func:`bg_core.arr.derive_arrs`).
    fsm : bg_core.fsm.FaultSignatureMatrix
        Fault signature matrix of ``arrs`` (either level; the component level is
        derived with ``by_component()``).
    dag : PropagationDAG or networkx.DiGraph
        The propagation DAG (:func:`prognosis.propagation.build_propagation_dag`, or
        the graph of :func:`prognosis.propagation.propagation_dag`).
    network : PrognosisNetwork
        The learned network (with layers).
    results : prognosis.campaign.CampaignResult or pandas.DataFrame
        Campaign results, one row per scenario, with the label columns, ``status``
        and the evaluator's ``R:alarm`` / ``R:peak`` columns.
    accuracy : prognosis.accuracy.AccuracyReport, optional
        Accuracy evaluation; adds the accuracy section.
    examples : sequence of Mapping[str, int], optional
        Alarm patterns to diagnose, residual to 0/1 (residuals not named are
        unobserved).  Default: :func:`default_examples` of ``results``.
    title : str, optional
        Report title (default: ``"Prognosis report: <model>"``).
    progress : callable, optional
        Called with a short message before each step (for a CLI's progress line).
    data : ReportData, optional
        The inferred values (:func:`~prognosis.report_data.build_report_data` of
        ``network``, ``results`` and ``examples``); computed here when not given.

    Returns
    -------
    pathlib.Path
        Path of ``index.html``.

    Raises
    ------
    ReportError
        If ``out_dir`` exists and is not a directory, ``results`` has no ``status``
        column, ``network`` has no layers, or an example names a node that is not a
        residual of the network or a state other than 0/1.

    Examples
    --------
    >>> import tempfile
    >>> from prognosis.report_data import demo_report_inputs
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     index = write_report(tmp, **demo_report_inputs())
    ...     sorted(p.name for p in index.parent.iterdir())
    ['README.md', 'figures', 'index.html', 'tables']

    References
    ----------
    .. [1] The product's results contract: a report is a folder with index.html,
       Markdown, CSV tables and PNG figures.
    """
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ReportError(
            f"report directory '{out}' exists and is not a directory; expected a directory "
            "or a new path"
        )
    frame = results_frame(results)
    if not isinstance(network, PrognosisNetwork):
        raise ReportError(
            f"network: expected a PrognosisNetwork, found {type(network).__name__}"
        )
    if not network.has_layers:
        raise ReportError(
            f"network '{network.name}' has no layer information; expected components, "
            "variables and residuals (load it with infer_layers=True)"
        )
    dag = as_digraph(dag)
    if not isinstance(dag, nx.DiGraph):
        raise ReportError(f"dag: expected a networkx.DiGraph, found {type(dag).__name__}")
    checked = check_examples(network, examples) if examples is not None else None

    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ReportError(f"report directory '{out}': cannot create it ({err})") from err
    remove_stale_stages(out)
    stage = Path(tempfile.mkdtemp(prefix=".report-tmp-", dir=out))
    try:
        builder = ReportBuilder(stage, progress)
        model = str(getattr(bg, "name", "") or getattr(arrs, "model", "model"))
        heading = title or f"Prognosis report: {model}"
        with collect_warnings(builder):
            if data is None:
                builder.step("queries: priors, detection, examples")
                data = build_report_data(network, frame, checked)
            _build(builder, heading, model, bg, arrs, fsm, dag, network, frame, accuracy,
                   data)
        builder.step("writing index.html and README.md")
        page = render_html(heading, builder.sections)
        markdown = render_markdown(heading, builder.sections)
        commit_report(out, stage, page, markdown)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    return out / "index.html"


# ---------------------------------------------------------------------------------------
# Sections
# ---------------------------------------------------------------------------------------


def _build(
    b: ReportBuilder,
    heading: str,
    model: str,
    bg: Any,
    arrs: Any,
    fsm: Any,
    dag: nx.DiGraph,
    network: PrognosisNetwork,
    frame: pd.DataFrame,
    accuracy: Any,
    data: ReportData,
) -> None:
    summary = b.section("summary", "Summary")
    _bond_graph_section(b, bg)
    _arr_section(b, arrs)
    _fsm_section(b, fsm)
    _dag_section(b, dag)
    _network_section(b, network, data)
    _distribution_section(b, frame, arrs, network)
    _examples_section(b, network, data, dag)
    acc = _accuracy_section(b, accuracy) if accuracy is not None else {}
    _fill_summary(b, summary, model, bg, arrs, fsm, network, frame, acc, data.detection)
    if b.notes:
        notes = b.section("notes", "Notes")
        notes.items.append(Text("Warnings raised while building the report:"))
        notes.items.append(KeyValues(tuple((f"{i + 1}", n) for i, n in enumerate(b.notes))))


def _fill_summary(
    b: ReportBuilder,
    sec: Section,
    model: str,
    bg: Any,
    arrs: Any,
    fsm: Any,
    network: PrognosisNetwork,
    frame: pd.DataFrame,
    acc: Mapping[str, Any],
    detection: pd.DataFrame | None,
) -> None:
    sensors = getattr(bg, "sensors", {}) or {}
    measured = [n for n, s in sensors.items() if getattr(s, "diagnostic", True)]
    outputs = [n for n, s in sensors.items() if not getattr(s, "diagnostic", True)]
    status = frame["status"].astype("string")
    n_ok = int((status == "ok").sum())
    failed = frame[status != "ok"]
    n_edges = sum(len(network.parents[n]) for n in network.nodes)
    n_params = sum(
        (len(network.states[n]) - 1) * network.cpd(n).values.shape[1] for n in network.nodes
    )
    cfsm = fsm.by_component()
    items: list[tuple[str, str]] = [
        ("model", model + (f" ({bg.description})" if getattr(bg, "description", "") else "")),
        ("sensors", ", ".join(measured) or "none"),
    ]
    if outputs:
        items.append(("model outputs (simulated)", ", ".join(outputs)))
    items += [
        ("ARRs", f"{len(arrs)}"),
        (
            "FSM",
            f"{len(fsm.faults)} fault candidates ({int(np.sum(fsm.mb))} detectable, "
            f"{int(np.sum(fsm.ib))} isolable); {len(cfsm.faults)} components "
            f"({int(np.sum(cfsm.mb))} detectable, {int(np.sum(cfsm.ib))} isolable)",
        ),
        ("scenarios", f"{len(frame)}: {n_ok} ok, {len(failed)} failed"),
        ("components", ", ".join(network.components)),
        (
            "network",
            f"{len(network.nodes)} nodes ({len(network.components)} components, "
            f"{len(network.variables)} variables, {len(network.residuals)} residuals), "
            f"{n_edges} edges, {n_params} free parameters",
        ),
    ]
    if detection is not None and len(detection):
        nominal = detection.iloc[0, 1:].astype(float)
        if len(nominal):
            items.append(
                ("largest false-alarm probability",
                 f"{nominal.max():.3g} ({nominal.idxmax()})")
            )
    for key, label in _ACCURACY_LABELS.items():
        if key in acc:
            items.append((label, format_number(acc[key])))
    sec.items.append(KeyValues(tuple(items)))
    if len(failed):
        counts = failed["status"].astype("string").value_counts()
        columns = [c for c in ("scenario_id", "fault", "status", "message") if c in failed]
        b.table(sec, failed[columns].reset_index(drop=True), "failed_scenarios.csv",
                "Failed scenarios (" + ", ".join(f"{k}: {v}" for k, v in counts.items()) + ")",
                max_rows=20)


def _bond_graph_section(b: ReportBuilder, bg: Any) -> None:
    sec = b.section("bond-graph", "Bond graph")
    b.step("figure: bond graph")
    from bg_core.draw import draw_bond_graph

    try:
        draw_bond_graph(bg, path=b.figures / "bond_graph.png")
    except Exception as err:  # a drawing problem must not cost the whole report
        sec.items.append(Text(f"The bond graph could not be drawn: {error_line(err)}"))
        return
    b.figure(sec, "bond_graph.png",
             "Bond graph with causal strokes (storage elements in derivative causality "
             "in red; sensors on dashed signal lines).")


def _arr_section(b: ReportBuilder, arrs: Any) -> None:
    sec = b.section("arrs", "Analytical redundancy relations")
    rows = [
        {
            "name": a.name,
            "sensors": ", ".join(a.sensors),
            "parameters": ", ".join(a.parameters),
            "inputs": ", ".join(a.inputs),
            "causality": a.causality,
            "expression": f"{a.text()} = 0",
        }
        for a in arrs
    ]
    frame = pd.DataFrame(rows, columns=["name", "sensors", "parameters", "inputs", "causality",
                                        "expression"])
    sec.items.append(Text(
        f"{len(frame)} ARRs; D(x) is dx/dt and Int(x) the integral of x. A residual alarms "
        "when |r| exceeds its threshold."
    ))
    shown = frame.copy()
    shown["expression"] = [shorten(t, _MAX_EXPRESSION) for t in frame["expression"]]
    b.table(sec, frame, "arrs.csv",
            f"ARRs (expressions longer than {_MAX_EXPRESSION} characters are cut here; "
            "arrs.csv has them in full)", shown=shown)


def _fsm_section(b: ReportBuilder, fsm: Any) -> None:
    from bg_core.fsm import plot_fsm

    sec = b.section("fsm", "Fault signature matrix")
    b.step("figure: fault signature matrix")
    cfsm = fsm.by_component()
    sec.items.append(Text(
        "Rows: fault candidates; columns: residuals; Mb = detectable, Ib = isolable "
        "(a signature no other row shares)."
    ))
    plot_fsm(cfsm, b.figures / "fsm_components.png",
             title=f"Fault signature matrix of {cfsm.model!r}, component level")
    b.figure(sec, "fsm_components.png", "Component level (rows OR-ed within a component).")
    b.table(sec, _fsm_frame(cfsm), "fsm_components.csv", "Component-level signatures")
    if fsm.level != "component":
        plot_fsm(fsm, b.figures / "fsm_parameters.png",
                 title=f"Fault signature matrix of {fsm.model!r}, parameter level")
        b.figure(sec, "fsm_parameters.png", "Parameter (fault candidate) level.")
        b.table(sec, _fsm_frame(fsm), "fsm_parameters.csv", "Parameter-level signatures",
                max_rows=0)


def _fsm_frame(fsm: Any) -> pd.DataFrame:
    frame = fsm.to_frame()
    if fsm.level == "component":  # the component column repeats the index
        frame = frame.drop(columns=["component", "kind"])
    name = frame.index.name or "fault"
    frame.index.name = None
    frame.insert(0, name, list(frame.index))
    return frame.reset_index(drop=True)


def _dag_section(b: ReportBuilder, dag: nx.DiGraph) -> None:
    sec = b.section("dag", "Propagation DAG")
    b.step("figure: propagation DAG")
    layers = nx.get_node_attributes(dag, "layer")
    counts = {layer: sum(1 for v in layers.values() if v == layer)
              for layer in ("component", "variable", "residual")}
    sec.items.append(Text(
        f"{dag.number_of_nodes()} nodes ({counts['component']} components, "
        f"{counts['variable']} variables, {counts['residual']} residuals) and "
        f"{dag.number_of_edges()} edges: a fault of a component deviates the variables "
        "on its causal paths, which make the residuals alarm."
    ))
    path = b.figures / "propagation_dag.png"
    try:
        from prognosis.dag_views import draw_propagation_dag
    except ImportError:
        draw_layered(dag, path, title="Propagation DAG")
    else:
        draw_propagation_dag(dag, path, title="Propagation DAG")
    b.figure(sec, "propagation_dag.png", "Components (left) to variables to residuals (right).")
    b.table(sec, _edge_frame(dag), "dag_edges.csv", "Edges")


def _edge_frame(dag: nx.DiGraph) -> pd.DataFrame:
    try:
        from prognosis.dag_views import dag_to_frame
    except ImportError:
        pass
    else:
        return pd.DataFrame(dag_to_frame(dag))
    rows = []
    for u, v, data in sorted(dag.edges(data=True), key=lambda e: (str(e[0]), str(e[1]))):
        row = {"source": u, "target": v, "source_layer": dag.nodes[u].get("layer"),
               "target_layer": dag.nodes[v].get("layer")}
        row.update({k: plain_value(x) for k, x in sorted(data.items())})
        rows.append(row)
    return pd.DataFrame(rows, columns=None if rows else ["source", "target"])


def _network_section(b: ReportBuilder, network: PrognosisNetwork, data: ReportData) -> None:
    sec = b.section("network", "Bayesian network")
    b.step("figure: Bayesian network")
    priors = data.priors
    draw_layered(network.to_digraph(), b.figures / "network.png",
                  title=f"Bayesian network '{network.name}'",
                  notes={c: f"P={p:.2g}" for c, p in priors.items()})
    b.figure(sec, "network.png",
             "Network structure; component nodes show their prior probability of a fault.")
    cpds = pd.DataFrame(
        [
            {
                "node": n,
                "layer": network.layers[n],
                "states": " ".join(network.states[n]),
                "parents": ", ".join(network.parents[n]),
                "columns": network.cpd(n).values.shape[1],
                "free_parameters": (len(network.states[n]) - 1) * network.cpd(n).values.shape[1],
            }
            for n in network.nodes
        ]
    )
    b.table(sec, cpds, "network_cpds.csv", "Nodes and CPD sizes")

    b.step("figure: priors and detection probabilities")
    prior_frame = pd.DataFrame({"component": list(priors),
                                "p_faulty": [priors[c] for c in priors]})
    b.table(sec, prior_frame, "priors.csv", "Component priors P(faulty) (from failure rates)")
    draw_bars(
        list(priors), [priors[c] for c in priors], b.figures / "priors.png",
        title="Prior probability of a fault", xlabel="P(faulty)", log=True,
    )
    b.figure(sec, "priors.png", "Component priors (log scale).")
    detection = data.detection
    if detection is None:
        err = data.detection_error
        sec.items.append(Text("Detection probabilities not computed: "
                              + (error_line(err) if err is not None else "no result")))
        return
    b.table(sec, detection, "detection.csv",
            "Detection probabilities P(R=1 | component faulty, all others ok); row 'none faulty': "
            "false-alarm probabilities")
    draw_heatmap(
        detection.set_index("component"), b.figures / "detection.png",
        title="P(residual alarms | only this component faulty)", vmin=0.0, vmax=1.0,
        cbar="probability",
    )
    b.figure(sec, "detection.png",
             "Learned detection probabilities per component and residual (variables "
             "summed out); the first row is the false-alarm probability.")


def _distribution_section(
    b: ReportBuilder, frame: pd.DataFrame, arrs: Any, network: PrognosisNetwork
) -> None:
    sec = b.section("residuals", "Residual distributions per fault")
    b.step("figure: residual distributions")
    names = [a.name for a in arrs]
    names += [r for r in network.residuals if r not in names]
    residuals = [r for r in names if f"{r}:peak" in frame.columns]
    if not residuals:
        sec.items.append(Text("The results have no <residual>:peak columns."))
        return
    rows = single_fault_rows(frame)
    group_by = "fault" if "fault" in rows.columns else "component"
    faults = rows[group_by].dropna().astype(str)
    if faults.nunique() > _MAX_FAULT_GROUPS:
        group_by = "component"
    key = rows[group_by].astype("string").fillna("nominal") if group_by in rows else None
    if key is None or rows.empty:
        sec.items.append(Text("No successful single-fault scenarios to show."))
        return
    order = ["nominal"] if (key == "nominal").any() else []
    order += sorted(set(key) - {"nominal"})
    draw_peaks(rows, key, order, residuals, b.figures / "residual_peaks.png")
    b.figure(sec, "residual_peaks.png",
             f"Peak |r| / threshold after the settle time, by {group_by} (box: quartiles, "
             "whiskers: 5-95 %, log scale); the red line is the threshold.  A single sample "
             "above it is no alarm: the campaign's persistence rule needs several "
             "consecutive samples above it (see the alarm rates below, and the "
             "evaluator's settings in campaign.json).  Double faults are left out.")
    alarm_cols = [f"{r}:alarm" for r in residuals if f"{r}:alarm" in rows.columns]
    if alarm_cols:
        alarms = rows[alarm_cols].astype("boolean").astype(float)
        alarms.columns = [c[: -len(":alarm")] for c in alarm_cols]
        rates = alarms.groupby(key.to_numpy()).mean().reindex(order)
        rates.insert(0, "scenarios", key.value_counts().reindex(order).to_numpy())
        rates.index.name = group_by
        table = rates.reset_index()
        b.table(sec, table, "alarm_rates.csv",
                f"Alarm rate per {group_by} and residual (fraction of scenarios)")
        draw_heatmap(rates.drop(columns="scenarios"), b.figures / "alarm_rates.png",
                      title=f"Campaign alarm rate by {group_by}", vmin=0.0, vmax=1.0,
                      cbar="fraction of scenarios alarming")
        b.figure(sec, "alarm_rates.png",
                 "Observed alarm rates: the empirical counterpart of the signature matrix.")


def _examples_section(
    b: ReportBuilder,
    network: PrognosisNetwork,
    data: ReportData,
    dag: nx.DiGraph | None = None,
) -> None:
    examples = data.examples
    priors = data.priors
    sec = b.section("examples", "Example alarm patterns")
    if not examples:
        sec.items.append(Text("No alarm patterns to show (no single fault raised an alarm)."))
        return
    sec.items.append(Text(
        "Component posteriors and the most probable propagation paths for each alarm "
        "pattern (residuals not listed are unobserved)."
    ))
    for i, example in enumerate(examples, start=1):
        label, pattern = example.label, example.pattern
        b.step(f"example {i} of {len(examples)}")
        alarms = [r for r, v in pattern.items() if v]
        quiet = [r for r, v in pattern.items() if not v]
        sub = b.section(f"example-{i}", f"Example {i}: {label}", level=3)
        sub.items.append(KeyValues((
            ("alarms", ", ".join(alarms) or "none"),
            ("silent", ", ".join(quiet) or "none"),
        )))
        d, paths = example.diagnosis, example.paths
        if d is None or paths is None:
            why = error_line(example.error) if example.error is not None else "no result"
            sub.items.append(Text(f"Not diagnosable: {why}"))
            continue
        b.table(sub, d.posterior.copy(), f"example_{i:02d}_posterior.csv", "Posterior")
        faulty = list(example.faulty)
        draw_bars(
            list(network.components), faulty, b.figures / f"example_{i:02d}_posterior.png",
            title=wrap_text("alarms: " + (", ".join(alarms) or "none"), 80),
            xlabel="P(faulty | alarms)", markers=[priors.get(c, math.nan)
                                                  for c in network.components],
        )
        b.figure(sub, f"example_{i:02d}_posterior.png",
                 "Posterior probability of a fault per component (bars) and prior (ticks).")
        if d.map:
            explained = [c for c, s in d.map.items() if s != NOMINAL_STATES["component"]]
            sub.items.append(Text(
                "Most probable explanation: "
                + (", ".join(explained) + " faulty" if explained else "no component faulty")
                + (f" (probability {d.map_probability:.3g})" if d.map_probability else "")
                + "."
            ))
        b.table(sub, paths, f"example_{i:02d}_paths.csv",
                f"Top {TOP_PATHS} propagation paths")
        if dag is not None and len(paths):
            from prognosis.dag_views import draw_propagation_dag

            ranked = [(str(p).split(" -> "), float(q))
                      for p, q in zip(paths["path"], paths["probability"], strict=True)]
            if all(all(dag.has_edge(u, w) for u, w in zip(n, n[1:], strict=False))
                   for n, _ in ranked):
                shown = {c: float(p) for c, p in zip(network.components, faulty, strict=True)
                         if c in dag}
                draw_propagation_dag(dag, b.figures / f"example_{i:02d}_paths.png",
                                     posterior=shown, highlight=ranked,
                                     title="Most probable propagation paths: "
                                     + (", ".join(alarms) or "no alarm"))
                b.figure(sub, f"example_{i:02d}_paths.png",
                         "The ranked paths on the propagation DAG: one colour per rank, a "
                         "segment shared by several paths in the colour of the best of them; "
                         "components coloured by their posterior.")


def _accuracy_section(b: ReportBuilder, accuracy: Any) -> dict[str, Any]:
    sec = b.section("accuracy", "Accuracy")
    b.step("figures: accuracy")
    summary = dict(getattr(accuracy, "summary", {}) or {})
    if summary:
        frame = pd.DataFrame({"metric": list(summary),
                              "value": [plain_value(v) for v in summary.values()]})
        b.table(sec, frame, "accuracy_summary.csv", "Summary")
    from prognosis.accuracy_plots import plot_accuracy

    produced = plot_accuracy(accuracy, b.figures)
    captions = {
        "confusion": "Per-component confusion of the top-ranked diagnosis.",
        "reliability": "Reliability: predicted probability against observed frequency.",
        "isolation": "Isolation: rank of the true component.",
    }
    for key, path in produced.items():
        path = Path(path)
        if path.parent.resolve() != b.figures.resolve():  # keep every image in figures/
            shutil.copy(path, b.figures / path.name)
        b.figure(sec, path.name, captions.get(key, key))
    for attr, csv, caption in (
        ("per_component", "accuracy_components.csv", "Per component (isolation and detection)"),
        ("confusion", "accuracy_confusion.csv", "Confusion (posterior >= threshold)"),
        ("reliability", "accuracy_reliability.csv", "Reliability bins"),
        ("per_scenario", "accuracy_scenarios.csv", "Per scenario"),
    ):
        table = getattr(accuracy, attr, None)
        if isinstance(table, pd.DataFrame):
            if table.index.name or not isinstance(table.index, pd.RangeIndex):
                table = table.reset_index()
            b.table(sec, table, csv, caption, max_rows=20 if attr == "per_scenario" else 60)
    return summary
