"""The report folder of a prognosis study: HTML, Markdown, CSV tables and PNG figures.

:func:`write_report` turns what a study produced (the bond graph, its ARRs and fault
signature matrix, the propagation DAG, the learned network, the campaign results and,
optionally, the accuracy evaluation) into one folder::

    out_dir/
      index.html    self-contained page (inline CSS), figures referenced from figures/
      README.md     the same content in Markdown
      tables/*.csv  every table of the report, in full
      figures/*.png every figure

The content is built once as a list of sections (paragraphs, key/value lists, tables,
figures) and rendered twice, to HTML and to Markdown, so the two never disagree.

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

import contextlib
import html
import logging
import math
import os
import shutil
import tempfile
import warnings
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import networkx as nx
import numpy as np
import pandas as pd

from prognosis._report_figures import (
    _draw_bars,
    _draw_heatmap,
    _draw_layered,
    _draw_peaks,
)
from prognosis.exceptions import InferenceError, PrognosisError
from prognosis.network import NOMINAL_STATES, PrognosisNetwork

__all__ = ["ReportError", "write_report", "default_examples", "detection_table"]

logger = logging.getLogger(__name__)

#: Rows of a table shown in the page; the CSV always holds all of them.
_MAX_ROWS = 60
#: Example alarm patterns chosen by default, at most.
_MAX_EXAMPLES = 12
#: Characters of an ARR expression shown in the page (the CSV has all of it).
_MAX_EXPRESSION = 240
#: Paths listed per example.
_TOP_PATHS = 5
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



class ReportError(PrognosisError, ValueError):
    """The report cannot be written from these inputs (bad folder, bad example, ...)."""


# ---------------------------------------------------------------------------------------
# Content model: built once, rendered to HTML and Markdown
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Text:
    text: str


@dataclass(frozen=True)
class _KeyValues:
    items: tuple[tuple[str, str], ...]


@dataclass(frozen=True)
class _Table:
    frame: pd.DataFrame
    csv: str  # file name under tables/
    caption: str
    max_rows: int = _MAX_ROWS
    shown: pd.DataFrame | None = None  # what the page shows, when not ``frame`` itself


@dataclass(frozen=True)
class _Figure:
    file: str  # file name under figures/
    caption: str


@dataclass
class _Section:
    anchor: str
    title: str
    items: list[Any] = field(default_factory=list)
    level: int = 2


class _Builder:
    """Collects sections and writes figures and tables into the staging folder."""

    def __init__(self, stage: Path, progress: Callable[[str], None] | None) -> None:
        self.stage = stage
        self.figures = stage / "figures"
        self.tables = stage / "tables"
        self.figures.mkdir()
        self.tables.mkdir()
        self.sections: list[_Section] = []
        self.notes: list[str] = []
        self._progress = progress

    def step(self, message: str) -> None:
        logger.info("report: %s", message)
        if self._progress is not None:
            self._progress(message)

    def section(self, anchor: str, title: str, level: int = 2) -> _Section:
        sec = _Section(anchor, title, level=level)
        self.sections.append(sec)
        return sec

    def table(self, sec: _Section, frame: pd.DataFrame, csv: str, caption: str,
              max_rows: int = _MAX_ROWS, shown: pd.DataFrame | None = None) -> None:
        frame.to_csv(self.tables / csv, index=False)
        sec.items.append(_Table(frame, csv, caption, max_rows, shown))

    def figure(self, sec: _Section, file: str, caption: str) -> None:
        if (self.figures / file).is_file():
            sec.items.append(_Figure(file, caption))
        else:  # a drawing function that silently wrote nothing
            sec.items.append(_Text(f"(figure {file} was not produced)"))


# ---------------------------------------------------------------------------------------
# Public API
# ---------------------------------------------------------------------------------------


def write_report(
    out_dir: str | os.PathLike[str],
    *,
    bg: Any,
    arrs: Any,
    fsm: Any,
    dag: nx.DiGraph,
    network: PrognosisNetwork,
    results: Any,
    accuracy: Any = None,
    examples: Sequence[Mapping[str, Any]] | None = None,
    title: str | None = None,
    progress: Callable[[str], None] | None = None,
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
    dag : networkx.DiGraph
        The propagation DAG (:func:`prognosis.propagation.propagation_dag`).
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
    >>> from prognosis.report import _demo_inputs
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     index = write_report(tmp, **_demo_inputs())
    ...     sorted(p.name for p in index.parent.iterdir())
    ['README.md', 'figures', 'index.html', 'tables']

    References
    ----------
    .. [1] DESIGN.md, "Results and storage" (a report is a folder with index.html,
       Markdown, CSV tables and PNG figures).
    """
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ReportError(
            f"report directory '{out}' exists and is not a directory; expected a directory "
            "or a new path"
        )
    frame = _results_frame(results)
    if not isinstance(network, PrognosisNetwork):
        raise ReportError(
            f"network: expected a PrognosisNetwork, found {type(network).__name__}"
        )
    if not network.has_layers:
        raise ReportError(
            f"network '{network.name}' has no layer information; expected components, "
            "variables and residuals (load it with infer_layers=True)"
        )
    if not isinstance(dag, nx.DiGraph):
        raise ReportError(f"dag: expected a networkx.DiGraph, found {type(dag).__name__}")
    checked = _check_examples(network, examples) if examples is not None else None

    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ReportError(f"report directory '{out}': cannot create it ({err})") from err
    _remove_stale(out)
    stage = Path(tempfile.mkdtemp(prefix=".report-tmp-", dir=out))
    try:
        builder = _Builder(stage, progress)
        model = str(getattr(bg, "name", "") or getattr(arrs, "model", "model"))
        heading = title or f"Prognosis report: {model}"
        with _collect_warnings(builder):
            _build(builder, heading, model, bg, arrs, fsm, dag, network, frame, accuracy,
                   checked)
        builder.step("writing index.html and README.md")
        page = _render_html(heading, builder)
        markdown = _render_markdown(heading, builder)
        _commit(out, stage, page, markdown)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    return out / "index.html"


def default_examples(
    network: PrognosisNetwork, results: Any, *, limit: int = _MAX_EXAMPLES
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
    >>> from prognosis.report import _demo_inputs
    >>> d = _demo_inputs()
    >>> default_examples(d["network"], d["results"])[0]
    ('rotor faults: 2 of 2 scenarios', {'R1': 1, 'R2': 0})
    """
    frame = _single_fault_rows(_results_frame(results))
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
    >>> from prognosis.report import _demo_inputs
    >>> t = detection_table(_demo_inputs()["network"])
    >>> list(t.columns), list(t["component"])
    (['component', 'R1', 'R2'], ['none faulty', 'rotor', 'stator'])
    """
    from prognosis.inference import diagnose

    components = list(network.components)
    residuals = list(network.residuals)
    rows = []
    for faulty in [None, *components]:
        evidence = {c: _abnormal(network, c) if c == faulty else NOMINAL_STATES["component"]
                    for c in components}
        d = diagnose(network, evidence, targets=residuals, explanation="none")
        row: dict[str, Any] = {"component": "none faulty" if faulty is None else faulty}
        for r in residuals:
            row[r] = d.probability(r, _abnormal(network, r))
        rows.append(row)
    return pd.DataFrame(rows, columns=["component", *residuals])


# ---------------------------------------------------------------------------------------
# Input checks
# ---------------------------------------------------------------------------------------


def _results_frame(results: Any) -> pd.DataFrame:
    frame = getattr(results, "frame", results)
    if not isinstance(frame, pd.DataFrame):
        raise ReportError(
            f"results: expected a CampaignResult or a pandas DataFrame, found "
            f"{type(results).__name__}"
        )
    if "status" not in frame.columns:
        raise ReportError("results: no 'status' column; expected campaign results")
    return frame


def _check_examples(
    network: PrognosisNetwork, examples: Sequence[Mapping[str, Any]]
) -> list[tuple[str, dict[str, int]]]:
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


def _abnormal(network: PrognosisNetwork, node: str) -> str:
    nominal = network.nominal_state(node)
    for state in network.states[node]:
        if state != nominal:
            return state
    raise ReportError(f"node '{node}' has no abnormal state")  # pragma: no cover


def _single_fault_rows(frame: pd.DataFrame) -> pd.DataFrame:
    ok = frame[frame["status"].astype("string") == "ok"]
    if "partner_component" in ok.columns:
        ok = ok[ok["partner_component"].isna()]
    if "component" not in ok.columns:
        return ok.iloc[0:0].assign(component=pd.Series(dtype="string"))
    return ok


# ---------------------------------------------------------------------------------------
# Writing
# ---------------------------------------------------------------------------------------


def _remove_stale(out: Path) -> None:
    """Remove staging folders that a killed run left behind."""
    for path in out.glob(".report-*"):
        if path.is_dir():
            shutil.rmtree(path, ignore_errors=True)


def _atomic_text(path: Path, text: str) -> None:
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def _commit(out: Path, stage: Path, page: str, markdown: str) -> None:
    """Swap the staged figures and tables in, then README.md, then index.html."""
    trash = Path(tempfile.mkdtemp(prefix=".report-old-", dir=out))
    try:
        for sub in ("figures", "tables"):
            target = out / sub
            if target.exists() or target.is_symlink():
                os.replace(target, trash / sub)
            os.replace(stage / sub, target)
        _atomic_text(out / "README.md", markdown)
        _atomic_text(out / "index.html", page)
    finally:
        shutil.rmtree(trash, ignore_errors=True)


@contextlib.contextmanager
def _collect_warnings(builder: _Builder) -> Any:
    """Record the warnings raised while building as notes of the report."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        yield
    seen = set()
    for w in caught:
        text = f"{w.category.__name__}: {w.message}"
        if text not in seen:
            seen.add(text)
            builder.notes.append(text)


# ---------------------------------------------------------------------------------------
# Sections
# ---------------------------------------------------------------------------------------


def _build(
    b: _Builder,
    heading: str,
    model: str,
    bg: Any,
    arrs: Any,
    fsm: Any,
    dag: nx.DiGraph,
    network: PrognosisNetwork,
    frame: pd.DataFrame,
    accuracy: Any,
    examples: list[tuple[str, dict[str, int]]] | None,
) -> None:
    summary = b.section("summary", "Summary")
    _bond_graph_section(b, bg)
    _arr_section(b, arrs)
    _fsm_section(b, fsm)
    _dag_section(b, dag)
    priors, detection = _network_section(b, network)
    _distribution_section(b, frame, arrs, network)
    if examples is None:
        examples = default_examples(network, frame)
    _examples_section(b, network, examples, priors, dag)
    acc = _accuracy_section(b, accuracy) if accuracy is not None else {}
    _fill_summary(b, summary, model, bg, arrs, fsm, network, frame, acc, detection)
    if b.notes:
        notes = b.section("notes", "Notes")
        notes.items.append(_Text("Warnings raised while building the report:"))
        notes.items.append(_KeyValues(tuple((f"{i + 1}", n) for i, n in enumerate(b.notes))))


def _fill_summary(
    b: _Builder,
    sec: _Section,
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
            items.append((label, _fmt(acc[key])))
    sec.items.append(_KeyValues(tuple(items)))
    if len(failed):
        counts = failed["status"].astype("string").value_counts()
        columns = [c for c in ("scenario_id", "fault", "status", "message") if c in failed]
        b.table(sec, failed[columns].reset_index(drop=True), "failed_scenarios.csv",
                "Failed scenarios (" + ", ".join(f"{k}: {v}" for k, v in counts.items()) + ")",
                max_rows=20)


def _bond_graph_section(b: _Builder, bg: Any) -> None:
    sec = b.section("bond-graph", "Bond graph")
    b.step("figure: bond graph")
    from bg_core.draw import draw_bond_graph

    try:
        draw_bond_graph(bg, path=b.figures / "bond_graph.png")
    except Exception as err:  # a drawing problem must not cost the whole report
        sec.items.append(_Text(f"The bond graph could not be drawn: {_one_line(err)}"))
        return
    b.figure(sec, "bond_graph.png",
             "Bond graph with causal strokes (storage elements in derivative causality "
             "in red; sensors on dashed signal lines).")


def _arr_section(b: _Builder, arrs: Any) -> None:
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
    sec.items.append(_Text(
        f"{len(frame)} ARRs; D(x) is dx/dt and Int(x) the integral of x. A residual alarms "
        "when |r| exceeds its threshold."
    ))
    shown = frame.copy()
    shown["expression"] = [_shorten(t, _MAX_EXPRESSION) for t in frame["expression"]]
    b.table(sec, frame, "arrs.csv",
            f"ARRs (expressions longer than {_MAX_EXPRESSION} characters are cut here; "
            "arrs.csv has them in full)", shown=shown)


def _fsm_section(b: _Builder, fsm: Any) -> None:
    from bg_core.fsm import plot_fsm

    sec = b.section("fsm", "Fault signature matrix")
    b.step("figure: fault signature matrix")
    cfsm = fsm.by_component()
    sec.items.append(_Text(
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


def _dag_section(b: _Builder, dag: nx.DiGraph) -> None:
    sec = b.section("dag", "Propagation DAG")
    b.step("figure: propagation DAG")
    layers = nx.get_node_attributes(dag, "layer")
    counts = {layer: sum(1 for v in layers.values() if v == layer)
              for layer in ("component", "variable", "residual")}
    sec.items.append(_Text(
        f"{dag.number_of_nodes()} nodes ({counts['component']} components, "
        f"{counts['variable']} variables, {counts['residual']} residuals) and "
        f"{dag.number_of_edges()} edges: a fault of a component deviates the variables "
        "on its causal paths, which make the residuals alarm."
    ))
    path = b.figures / "propagation_dag.png"
    try:
        from prognosis.propagation import draw_propagation_dag
    except ImportError:
        _draw_layered(dag, path, title="Propagation DAG")
    else:
        draw_propagation_dag(dag, path, title="Propagation DAG")
    b.figure(sec, "propagation_dag.png", "Components (left) to variables to residuals (right).")
    b.table(sec, _edge_frame(dag), "dag_edges.csv", "Edges")


def _edge_frame(dag: nx.DiGraph) -> pd.DataFrame:
    try:
        from prognosis.propagation import dag_to_frame
    except ImportError:
        pass
    else:
        return pd.DataFrame(dag_to_frame(dag))
    rows = []
    for u, v, data in sorted(dag.edges(data=True), key=lambda e: (str(e[0]), str(e[1]))):
        row = {"source": u, "target": v, "source_layer": dag.nodes[u].get("layer"),
               "target_layer": dag.nodes[v].get("layer")}
        row.update({k: _plain(x) for k, x in sorted(data.items())})
        rows.append(row)
    return pd.DataFrame(rows, columns=None if rows else ["source", "target"])


def _network_section(
    b: _Builder, network: PrognosisNetwork
) -> tuple[dict[str, float], pd.DataFrame | None]:
    sec = b.section("network", "Bayesian network")
    b.step("figure: Bayesian network")
    priors = {c: 1.0 - network.cpd(c).column()[NOMINAL_STATES["component"]]
              for c in network.components}
    _draw_layered(network.to_digraph(), b.figures / "network.png",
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
    _draw_bars(
        list(priors), [priors[c] for c in priors], b.figures / "priors.png",
        title="Prior probability of a fault", xlabel="P(faulty)", log=True,
    )
    b.figure(sec, "priors.png", "Component priors (log scale).")
    try:
        detection = detection_table(network)
    except InferenceError as err:
        sec.items.append(_Text(f"Detection probabilities not computed: {_one_line(err)}"))
        return priors, None
    b.table(sec, detection, "detection.csv",
            "Detection probabilities P(R=1 | component faulty, all others ok); row 'none faulty': "
            "false-alarm probabilities")
    _draw_heatmap(
        detection.set_index("component"), b.figures / "detection.png",
        title="P(residual alarms | only this component faulty)", vmin=0.0, vmax=1.0,
        cbar="probability",
    )
    b.figure(sec, "detection.png",
             "Learned detection probabilities per component and residual (variables "
             "summed out); the first row is the false-alarm probability.")
    return priors, detection


def _distribution_section(
    b: _Builder, frame: pd.DataFrame, arrs: Any, network: PrognosisNetwork
) -> None:
    sec = b.section("residuals", "Residual distributions per fault")
    b.step("figure: residual distributions")
    names = [a.name for a in arrs]
    names += [r for r in network.residuals if r not in names]
    residuals = [r for r in names if f"{r}:peak" in frame.columns]
    if not residuals:
        sec.items.append(_Text("The results have no <residual>:peak columns."))
        return
    rows = _single_fault_rows(frame)
    group_by = "fault" if "fault" in rows.columns else "component"
    faults = rows[group_by].dropna().astype(str)
    if faults.nunique() > _MAX_FAULT_GROUPS:
        group_by = "component"
    key = rows[group_by].astype("string").fillna("nominal") if group_by in rows else None
    if key is None or rows.empty:
        sec.items.append(_Text("No successful single-fault scenarios to show."))
        return
    order = ["nominal"] if (key == "nominal").any() else []
    order += sorted(set(key) - {"nominal"})
    _draw_peaks(rows, key, order, residuals, b.figures / "residual_peaks.png")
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
        _draw_heatmap(rates.drop(columns="scenarios"), b.figures / "alarm_rates.png",
                      title=f"Campaign alarm rate by {group_by}", vmin=0.0, vmax=1.0,
                      cbar="fraction of scenarios alarming")
        b.figure(sec, "alarm_rates.png",
                 "Observed alarm rates: the empirical counterpart of the signature matrix.")


def _examples_section(
    b: _Builder,
    network: PrognosisNetwork,
    examples: list[tuple[str, dict[str, int]]],
    priors: Mapping[str, float],
    dag: nx.DiGraph | None = None,
) -> None:
    from prognosis.inference import diagnose, propagation_paths

    sec = b.section("examples", "Example alarm patterns")
    if not examples:
        sec.items.append(_Text("No alarm patterns to show (no single fault raised an alarm)."))
        return
    sec.items.append(_Text(
        "Component posteriors and the most probable propagation paths for each alarm "
        "pattern (residuals not listed are unobserved)."
    ))
    for i, (label, pattern) in enumerate(examples, start=1):
        b.step(f"example {i} of {len(examples)}")
        alarms = [r for r, v in pattern.items() if v]
        quiet = [r for r, v in pattern.items() if not v]
        sub = b.section(f"example-{i}", f"Example {i}: {label}", level=3)
        sub.items.append(_KeyValues((
            ("alarms", ", ".join(alarms) or "none"),
            ("silent", ", ".join(quiet) or "none"),
        )))
        try:
            d = diagnose(network, pattern)
            paths = propagation_paths(network, pattern, top=_TOP_PATHS,
                                      prefer_variables=True)
        except InferenceError as err:
            sub.items.append(_Text(f"Not diagnosable: {_one_line(err)}"))
            continue
        b.table(sub, d.posterior.copy(), f"example_{i:02d}_posterior.csv", "Posterior")
        faulty = [d.probability(c, _abnormal(network, c)) for c in network.components]
        _draw_bars(
            list(network.components), faulty, b.figures / f"example_{i:02d}_posterior.png",
            title=_wrap("alarms: " + (", ".join(alarms) or "none"), 80),
            xlabel="P(faulty | alarms)", markers=[priors.get(c, math.nan)
                                                  for c in network.components],
        )
        b.figure(sub, f"example_{i:02d}_posterior.png",
                 "Posterior probability of a fault per component (bars) and prior (ticks).")
        if d.map:
            explained = [c for c, s in d.map.items() if s != NOMINAL_STATES["component"]]
            sub.items.append(_Text(
                "Most probable explanation: "
                + (", ".join(explained) + " faulty" if explained else "no component faulty")
                + (f" (probability {d.map_probability:.3g})" if d.map_probability else "")
                + "."
            ))
        b.table(sub, paths, f"example_{i:02d}_paths.csv",
                f"Top {_TOP_PATHS} propagation paths")
        if dag is not None and len(paths):
            from prognosis.propagation import draw_propagation_dag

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


def _accuracy_section(b: _Builder, accuracy: Any) -> dict[str, Any]:
    sec = b.section("accuracy", "Accuracy")
    b.step("figures: accuracy")
    summary = dict(getattr(accuracy, "summary", {}) or {})
    if summary:
        frame = pd.DataFrame({"metric": list(summary),
                              "value": [_plain(v) for v in summary.values()]})
        b.table(sec, frame, "accuracy_summary.csv", "Summary")
    from prognosis.accuracy import plot_accuracy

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


# ---------------------------------------------------------------------------------------
# Figures
# ---------------------------------------------------------------------------------------


# ---------------------------------------------------------------------------------------
# Rendering
# ---------------------------------------------------------------------------------------

_CSS = """
body { font-family: -apple-system, "Segoe UI", Helvetica, Arial, sans-serif; margin: 0;
       color: #1a202c; background: #fafafa; }
main { max-width: 1200px; margin: 0 auto; padding: 1.5em 2em 4em; background: white; }
h1 { font-size: 1.7em; border-bottom: 2px solid #2b6cb0; padding-bottom: 0.3em; }
h2 { font-size: 1.35em; margin-top: 2em; border-bottom: 1px solid #cbd5e0;
     padding-bottom: 0.2em; }
h3 { font-size: 1.1em; margin-top: 1.6em; }
nav { background: #edf2f7; padding: 0.6em 1em; border-radius: 4px; font-size: 0.92em; }
nav a { display: inline-block; margin: 0.1em 1.1em 0.1em 0; color: #2b6cb0;
        text-decoration: none; white-space: nowrap; }
figure { margin: 1em 0; }
figure img { max-width: 100%; height: auto; border: 1px solid #e2e8f0; }
figcaption, .caption { color: #4a5568; font-size: 0.9em; margin: 0.3em 0; }
table { border-collapse: collapse; font-size: 0.85em; margin: 0.4em 0 1em; }
th, td { border: 1px solid #e2e8f0; padding: 0.25em 0.6em; text-align: left;
         vertical-align: top; }
th { background: #edf2f7; }
tr:nth-child(even) td { background: #f7fafc; }
td { max-width: 40em; overflow-wrap: anywhere; }
td:first-child { white-space: nowrap; }
div.table { overflow-x: auto; max-width: 100%; }
dl.kv { display: grid; grid-template-columns: max-content auto; gap: 0.2em 1.2em; }
dl.kv dt { font-weight: 600; }
dl.kv dd { margin: 0; }
.more { font-size: 0.85em; color: #4a5568; }
"""


def _render_html(heading: str, b: _Builder) -> str:
    out = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>{html.escape(heading)}</title>",
        f"<style>{_CSS}</style></head><body><main>",
        f"<h1>{html.escape(heading)}</h1>",
        "<nav>"
        + "".join(
            f'<a href="#{s.anchor}">{html.escape(s.title)}</a> '
            for s in b.sections
            if s.level == 2
        )
        + "</nav>",
    ]
    for sec in b.sections:
        tag = f"h{sec.level}"
        out.append(f'<section id="{sec.anchor}"><{tag}>{html.escape(sec.title)}</{tag}>')
        for item in sec.items:
            out.append(_html_item(item))
        out.append("</section>")
    out.append("</main></body></html>")
    return "\n".join(out) + "\n"


def _html_item(item: Any) -> str:
    if isinstance(item, _Text):
        return f"<p>{html.escape(item.text)}</p>"
    if isinstance(item, _KeyValues):
        body = "".join(
            f"<dt>{html.escape(k)}</dt><dd>{html.escape(v)}</dd>" for k, v in item.items
        )
        return f'<dl class="kv">{body}</dl>'
    if isinstance(item, _Figure):
        src = f"figures/{item.file}"
        return (
            f'<figure><a href="{html.escape(src)}"><img src="{html.escape(src)}" '
            f'alt="{html.escape(item.caption)}" loading="lazy"></a>'
            f"<figcaption>{html.escape(item.caption)}</figcaption></figure>"
        )
    if isinstance(item, _Table):
        link = f'<a href="tables/{html.escape(item.csv)}">{html.escape(item.csv)}</a>'
        caption = f'<p class="caption"><strong>{html.escape(item.caption)}</strong> ({link})</p>'
        if item.max_rows == 0:
            return caption
        shown = _display(_shown(item).head(item.max_rows))
        table = shown.to_html(index=False, border=0, escape=True, na_rep="")
        more = ""
        if len(item.frame) > item.max_rows:
            more = (f'<p class="more">First {item.max_rows} of {len(item.frame)} rows; '
                    f"all in {link}.</p>")
        return f'{caption}<div class="table">{table}</div>{more}'
    raise TypeError(f"unknown report item {item!r}")  # pragma: no cover


def _render_markdown(heading: str, b: _Builder) -> str:
    out = [f"# {heading}", ""]
    out.append(" | ".join(f"[{s.title}](#{s.anchor})" for s in b.sections if s.level == 2))
    out.append("")
    for sec in b.sections:
        out.append(f'{"#" * sec.level} {sec.title} <a id="{sec.anchor}"></a>')
        out.append("")
        for item in sec.items:
            out.extend(_markdown_item(item))
            out.append("")
    return "\n".join(out).rstrip() + "\n"


def _markdown_item(item: Any) -> list[str]:
    if isinstance(item, _Text):
        return [_md_escape(item.text)]
    if isinstance(item, _KeyValues):
        return [f"- **{_md_escape(k)}**: {_md_escape(v)}" for k, v in item.items]
    if isinstance(item, _Figure):
        return [f"![{_md_escape(item.caption)}](figures/{item.file})", "",
                f"*{_md_escape(item.caption)}*"]
    if isinstance(item, _Table):
        lines = [f"**{_md_escape(item.caption)}** ([{item.csv}](tables/{item.csv}))"]
        if item.max_rows == 0:
            return lines
        lines += ["", *_md_table(_display(_shown(item).head(item.max_rows)))]
        if len(item.frame) > item.max_rows:
            lines += ["", f"First {item.max_rows} of {len(item.frame)} rows; all in "
                          f"[{item.csv}](tables/{item.csv})."]
        return lines
    raise TypeError(f"unknown report item {item!r}")  # pragma: no cover


def _shown(item: _Table) -> pd.DataFrame:
    return item.frame if item.shown is None else item.shown


def _md_table(frame: pd.DataFrame) -> list[str]:
    if frame.columns.empty:
        return ["(empty table)"]
    header = "| " + " | ".join(_md_cell(c) for c in frame.columns) + " |"
    rule = "| " + " | ".join("---" for _ in frame.columns) + " |"
    rows = ["| " + " | ".join(_md_cell(v) for v in row) + " |"
            for row in frame.itertuples(index=False, name=None)]
    return [header, rule, *rows] if rows else [header, rule]


def _md_cell(value: Any) -> str:
    text = "" if value is None or (isinstance(value, float) and math.isnan(value)) else str(value)
    return text.replace("|", "\\|").replace("\n", " ")


def _md_escape(text: str) -> str:
    return text.replace("*", "\\*").replace("_", "\\_")


def _display(frame: pd.DataFrame) -> pd.DataFrame:
    """Round floats to four significant digits for the page (the CSV keeps them all)."""
    shown = frame.copy()
    for column in shown.columns:
        if pd.api.types.is_float_dtype(shown[column]):
            shown[column] = shown[column].map(lambda v: "" if pd.isna(v) else f"{v:.4g}")
    return shown


def _fmt(value: Any) -> str:
    if isinstance(value, float | np.floating):
        return f"{float(value):.4g}"
    return str(value)


def _plain(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, list | tuple | set | frozenset):
        return ", ".join(str(v) for v in value)
    return value


def _shorten(text: str, width: int) -> str:
    return text if len(text) <= width else text[: width - 1].rstrip() + " \u2026"


def _wrap(text: str, width: int) -> str:
    import textwrap

    return "\n".join(textwrap.wrap(text, width)) or text


def _one_line(err: BaseException) -> str:
    text = str(err).strip().splitlines()
    return f"{type(err).__name__}: {text[0] if text else ''}"


# ---------------------------------------------------------------------------------------
# Demo inputs (doctests)
# ---------------------------------------------------------------------------------------


def _demo_inputs() -> dict[str, Any]:
    """Small, fast inputs for the doctests: the DC motor and a two-component network."""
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
