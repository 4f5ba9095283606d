"""The fault-propagation DAG: component health -> physical variables -> residuals.

The DAG is the structure of the prognosis Bayesian network (reference [1]).  It is
read off the causal signal graph of the diagnostic bond graph
(:meth:`bg_core.dbg.DiagnosticBondGraph.signal_graph`): a fault of a parameter or a sensor
travels along the diagnostic causality, through the bond variables it changes, to the
residual sinks of the ARRs it enters.

Three layers of nodes (the conventions of :func:`prognosis.network.validate_structure`):

- **component** nodes (states ``ok``/``faulty``): the health of each component of the
  fault catalogue (a parameter fault's ``component``; ``sensor_<name>`` for a sensor
  fault), or, without a catalogue, the model's component tags
  (:func:`bg_core.fsm.fault_components`) plus ``sensor_<name>`` per sensor;
- **variable** nodes (states ``low``/``normal``/``high``): named physical variables on the
  causal paths, by default the model outputs (``[outputs]`` of the model file, such as
  ``T_mesh``), each tied to its bond variable of the diagnostic bond graph
  (``e[gear.mesh]``);
- **residual** nodes (states ``0``/``1``): the ARRs.

Edges.  For every fault ``f`` of a component ``c`` and every ARR ``r`` that the fault
signature matrix marks for ``f`` (analytical signature: a parameter that cancels out
after elimination does not mark the ARR, so its structural paths are not walked), the
causal paths ``f -> ... -> r`` of the signal graph are walked, at most ``max_paths``
per pair, shortest first (as :func:`bg_core.dbg.causal_paths`).  The variable nodes met
on a path, in order, give the chain ``c -> v1 -> ... -> vk -> r``; a path that meets none
gives ``c -> r``.  A sensor fault's path starts at the sensor's node.  A marked pair with
no causal path (a fault entering through an observer's dynamics only) gets a direct
``c -> r`` edge.

**Acyclicity and the FSM (the resolution rule).**  The chains of all pairs are processed
in one deterministic order: shortest signal-graph path first, then fault order, ARR order
and path rank.  Each chain is added edge by edge; an edge ``u -> w`` is *cut* (not added,
recorded in ``dag.graph["cut_edges"]`` with its reason in ``dag.graph["cut_reasons"]``)
when

- it would close a cycle (``w`` is already an ancestor of ``u``: a loop through junctions,
  such as torque and speed around an inertia), reason ``"cycle"``; or
- it would make a component an ancestor of a residual that the component-level FSM does
  not mark for it (possible only where a parameter cancels out of an ARR that its causal
  paths reach), reason ``"fsm"``.

A cut variable is skipped and the chain goes on from the last node kept (so ``u -> w``
becomes ``u -> w'`` for the next variable ``w'``).  If the last edge into the residual is
cut, the chain backs off to the nearest earlier node that may still enter it, down to the
component itself, which always may; so the component reaches the residual.  Since
ancestor sets only grow, an edge cut once could never be added later.  The result is
acyclic by construction and, at component level, **H_c is an ancestor of R_j iff the
FSM marks (c, j)** (checked before returning).

Provenance.  Each edge carries ``paths`` (the supporting causal paths, tuples of
signal-graph nodes from the fault node to the ARR node), ``elements`` (the bond-graph
elements crossed between its two ends), ``faults`` (the fault candidates whose paths
support it) and ``kind`` (``"path"`` or ``"direct"``).  Each variable node carries its
DBG variable (``dbg_variable``), ``unit``, ``label`` and ``source`` (``"output"`` or
``"bond"``).

References
----------
.. [1] The bond-graph-to-Bayesian-network mapping of this toolkit (its own design, not one
   paper: health roots, deviation nodes on the diagnostic bond graph's causal paths,
   residual evidence nodes, FSM marks as parent sets), after Wu, Jiang, Lu, Zhou,
   "Bayesian network based fault prognosis via bond graph modeling of high-speed railway
   traction device", *Mathematical Problems in Engineering*, 2015, and [2].
.. [2] A. K. Samantaray, K. Medjaher, B. Ould Bouamama, M. Staroswiecki,
   G. Dauphin-Tanguy, "Diagnostic bond graphs for online fault detection and isolation",
   *Simulation Modelling Practice and Theory* 14 (2006) 237-262 (causal paths).
.. [3] K. Sugiyama, S. Tagawa, M. Toda, "Methods for visual understanding of hierarchical
   system structures", *IEEE Trans. SMC* 11(2) (1981) 109-125 (layered drawing,
   barycentre ordering).
"""

from __future__ import annotations

import itertools
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import networkx as nx

from bg_core.arr import ARRSet
from bg_core.dbg import diagnostic_bond_graph
from bg_core.exceptions import BondGraphError
from bg_core.fsm import fault_components, fault_signature_matrix
from prognosis.catalogue import FaultCatalogue, validate_catalogue
from prognosis.dag import PropagationDAG, component_signatures
from prognosis.dag_views import dag_to_frame, draw_propagation_dag
from prognosis.exceptions import CatalogueError, NetworkSpecificationError
from prognosis.structure import DEFAULT_STATES, validate_structure

__all__ = [
    "PropagationDAG",
    "build_propagation_dag",
    "propagation_dag",
    "component_signatures",
    "draw_propagation_dag",
    "dag_to_frame",
]

# Node names that survive BIF/XMLBIF (the rule of prognosis.network.validate_structure).
_NODE_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.\-]*")
_LAYER_ORDER = {"component": 0, "variable": 1, "residual": 2}


# ---------------------------------------------------------------------------------------
# Inputs: faults per component, variables
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class _Fault:
    """One fault source: the signal-graph node where it enters, and its component."""

    component: str
    source: str  # parameter, known input or sensor name (a signal-graph node)
    names: tuple[str, ...]  # catalogue fault names (or the source itself)
    kind: str  # "parameter", "input" or "sensor"


@dataclass(slots=True)
class _Var:
    label: str
    dbg_variable: str
    unit: str | None
    source: str  # "output" or "bond"
    kind: str  # effort, flow, state, input


@dataclass(slots=True)
class _Edge:
    kind: str = "path"
    paths: list[tuple[str, ...]] = field(default_factory=list)
    elements: list[str] = field(default_factory=list)
    faults: list[str] = field(default_factory=list)


def _model_name(arrs: ARRSet) -> str:
    return str(arrs.dbg.name)


def _faults(arrs: ARRSet, catalogue: FaultCatalogue | None,
            rows: Sequence[str]) -> list[_Fault]:
    """The fault sources of each component, components in order."""
    dbg = arrs.dbg
    sensors = [s.name for s in dbg.sensors]
    if catalogue is None:
        comps = fault_components(arrs)
        out = []
        for p in dbg.parameters:
            out.append(_Fault(comps[p], p, (p,), "parameter"))
        for u in dbg.known_inputs:
            # an input belongs to a component only when its expression's parameters agree
            if u in rows and not comps[u].startswith("input:"):
                out.append(_Fault(comps[u], u, (u,), "input"))
        for s in sensors:
            out.append(_Fault(f"sensor_{s}", s, (s,), "sensor"))
        return out
    if not isinstance(catalogue, FaultCatalogue):
        raise CatalogueError(
            f"propagation DAG of {_model_name(arrs)!r}: catalogue must be a FaultCatalogue "
            f"(prognosis.catalogue.load_catalogue), found {type(catalogue).__name__}")
    validate_catalogue(catalogue, dbg.bg.parameters, sensors)
    grouped: dict[tuple[str, str], list[str]] = {}
    kinds: dict[str, str] = {}
    for f in catalogue.faults:
        grouped.setdefault((f.component, f.target), []).append(f.name)
        kinds[f.target] = "sensor" if f.is_sensor_fault else "parameter"
    out = []
    inputs = dbg.bg.inputs
    for (c, t), names in sorted(grouped.items()):
        if kinds[t] == "parameter" and t not in rows:
            # A parameter that only enters through known inputs (the inverter's line
            # voltage in its command V_ph) reaches the ARRs through those inputs.
            via = [u for u in dbg.known_inputs if u in rows and u in inputs
                   and any(sym.name == t for sym in inputs[u].expr.free_symbols)]
            if via:
                out.extend(_Fault(c, u, tuple(names), "input") for u in via)
                continue
        out.append(_Fault(c, t, tuple(names), kinds[t]))
    return out


def _outputs(arrs: ARRSet) -> dict[str, Any]:
    return {s.name: s for s in arrs.dbg.bg.sensors.values() if not s.diagnostic}


def _output_variables(arrs: ARRSet, names: Sequence[str]) -> dict[str, str]:
    """The DBG bond variable each model output measures (``T_mesh -> e[gear.mesh]``).

    The outputs are dualised like sensors in a diagnostic bond graph of their own; the
    sensor relation ``y - var = 0`` names the variable (the same naming as ``arrs.dbg``,
    which depends on the bond graph only).
    """
    if not names:
        return {}
    outs = _outputs(arrs)
    try:
        aux = diagnostic_bond_graph(arrs.dbg.bg, sensors=[outs[n] for n in names])
    except BondGraphError as err:
        raise NetworkSpecificationError(
            f"propagation DAG of {_model_name(arrs)!r}: cannot place the outputs "
            f"{', '.join(names)} on the bond graph ({err})") from err
    out = {}
    for n in names:
        expr = aux.relation(f"{n}:sensor").expr
        (var,) = sorted(s.name for s in expr.free_symbols if s.name != n)
        out[n] = var
    return out


def _sanitise(name: str) -> str:
    label = re.sub(r"[^A-Za-z0-9_.\-]+", "_", name).strip("_.-")
    return label or "var"


def _variables(arrs: ARRSet,
               variables: Sequence[str] | Mapping[str, str] | None) -> list[_Var]:
    dbg = arrs.dbg
    model = _model_name(arrs)
    outs = _outputs(arrs)
    g_kind = {v: k for v, k in dbg.signal_graph().nodes(data="kind")}
    dbg_vars = set(dbg.variables)
    if variables is None:
        wanted: list[tuple[str, str]] = [(n, n) for n in outs]
    elif isinstance(variables, Mapping):
        wanted = [(str(k), str(v)) for k, v in variables.items()]
    elif isinstance(variables, str) or not isinstance(variables, Sequence):
        raise NetworkSpecificationError(
            f"propagation DAG of {model!r}: variables must be a sequence of names or a "
            f"mapping label -> name, found {variables!r}")
    else:
        wanted = [(n if n in outs else _sanitise(n), n) for n in map(str, variables)]
    for label, name in wanted:
        if name not in outs and name not in dbg_vars:
            hint = ", ".join(outs) or "none"
            raise NetworkSpecificationError(
                f"propagation DAG of {model!r}: unknown variable {name!r}; expected a model "
                f"output ({hint}) or a variable of the diagnostic bond graph (such as "
                f"{next(iter(dbg.variables), 'e[...]')!r})")
        if not _NODE_NAME.fullmatch(label):
            raise NetworkSpecificationError(
                f"propagation DAG of {model!r}: variable label {label!r} is not a valid node "
                "name (letters, digits, '_', '.' or '-')")
    labels = [lb for lb, _ in wanted]
    dup = [lb for lb in labels if labels.count(lb) > 1]
    if dup:
        raise NetworkSpecificationError(
            f"propagation DAG of {model!r}: variable label {dup[0]!r} is given twice")
    of_output = _output_variables(arrs, [n for _, n in wanted if n in outs])
    units: dict[str, str | None] = {}
    for s in dbg.sensors:  # a bond variable a sensor measures has the sensor's unit
        expr = dbg.relation(f"{s.name}:sensor").expr
        for sym in expr.free_symbols:
            if sym.name != s.name:
                units.setdefault(sym.name, s.unit)
    out: list[_Var] = []
    for label, name in wanted:
        if name in outs:
            var = of_output[name]
            out.append(_Var(label, var, outs[name].unit, "output", g_kind.get(var, "")))
        else:
            out.append(_Var(label, name, units.get(name), "bond", g_kind.get(name, "")))
    seen: dict[str, str] = {}
    for v in out:
        if v.dbg_variable in seen:
            raise NetworkSpecificationError(
                f"propagation DAG of {model!r}: variables {seen[v.dbg_variable]!r} and "
                f"{v.label!r} are the same DBG variable {v.dbg_variable!r}; keep one")
        seen[v.dbg_variable] = v.label
    return out


# ---------------------------------------------------------------------------------------
# The DAG
# ---------------------------------------------------------------------------------------


def _segment_elements(g: nx.DiGraph, path: Sequence[str], i: int, j: int) -> list[str]:
    out: list[str] = []
    for a, b in itertools.pairwise(path[i:j + 1]):
        el = g.edges[a, b].get("element")
        if el and el not in out:
            out.append(el)
    return out


def propagation_dag(
    arrs: ARRSet,
    catalogue: FaultCatalogue | None = None,
    *,
    variables: Sequence[str] | Mapping[str, str] | None = None,
    max_paths: int = 20,
    signature: str = "analytical",
    fsm_edges: bool = False,
) -> nx.DiGraph:
    """Build the fault-propagation DAG from the causal paths of the diagnostic bond graph.

    See the module docstring for the layers, the edges and the rule that keeps the
    graph acyclic while the component -> residual ancestor relation stays equal to the
    component-level fault signature matrix.

    This returns the bare networkx graph, for the callers that still take one;
    :func:`build_propagation_dag` returns the same graph as a validated
    :class:`~prognosis.dag.PropagationDAG`.

    Parameters
    ----------
    arrs : ARRSet
        The ARRs (:func:`bg_core.arr.derive_arrs`); ``arrs.dbg`` gives the signal graph.
    catalogue : FaultCatalogue, optional
        The fault catalogue: its components become the component nodes and its parameter
        and sensor faults the path sources.  Without it: every parameter of the model's
        relations under its component tag, known inputs whose component is a tag, and
        ``sensor_<name>`` per sensor.
    variables : sequence of str or mapping of str to str, optional
        The variable nodes.  Default: the model outputs (``[outputs]``), named by output
        name.  A sequence keeps the names given: model outputs, or DBG variables
        (``"e[gear.mesh]"``, labelled ``e_gear.mesh``); a mapping gives each a label
        (``{"T_shaft": "e[b31]"}``).  Variables on no causal path of a marked pair are
        left out and listed in ``dag.graph["unused_variables"]``.
    max_paths : int
        At most this many causal paths per (fault, ARR) pair, shortest first; pairs that
        hit the limit are listed in ``dag.graph["truncated_pairs"]``.
    signature : str
        ``"analytical"`` (default) or ``"structural"``: the FSM whose marks select the
        (fault, ARR) pairs (:func:`bg_core.fsm.fault_signature_matrix`).
    fsm_edges : bool
        Also add a direct edge ``c -> r`` (``kind="fsm"``) for every pair the
        component-level FSM marks, when the paths did not already give one (the mapping of
        [1]: the FSM is the parent set of the two-layer network).  The ancestor
        relation is unchanged; what changes is that a residual's CPD conditions on the
        component itself and not only on the coarse low/normal/high states of the
        variables between them, which a small parameter fault often leaves "normal"
        while the residual already fires.  This is the structure a learned network
        needs; the paths through variables stay for the propagation story.

    Returns
    -------
    networkx.DiGraph
        Nodes with ``layer`` and ``states`` (plus provenance, module docstring), edges
        with ``kind``, ``paths``, ``elements``, ``faults``.  Graph attributes: ``model``,
        ``signature`` (component -> marked residuals, from the FSM), ``cut_edges``,
        ``cut_reasons``, ``skipped_pairs`` (pairs with a causal path but no analytical
        mark), ``direct_pairs``, ``unused_variables``, ``truncated_pairs``,
        ``max_paths``.  It passes :func:`prognosis.network.validate_structure`.

    Raises
    ------
    CatalogueError
        If the catalogue names a parameter or sensor the model (or the ARRs' sensor set)
        does not have.
    NetworkSpecificationError
        If a variable name is unknown, a label is not a valid node name or is repeated,
        two nodes of different layers share a name, or ``max_paths`` is not a positive
        integer.

    References
    ----------
    .. [1] This toolkit's bond-graph-to-Bayesian-network mapping (module references [1]);
       Samantaray et al., *Simulation Modelling Practice and Theory* 14 (2006) 237-262.

    Examples
    --------
    >>> from bg_core.arr import derive_arrs
    >>> from bg_core.examples import load_example
    >>> arrs = derive_arrs(load_example("two_tank"))
    >>> dag = propagation_dag(arrs, variables={"Q12": "f[v_12]"})
    >>> sorted(dag.successors("valve12")), sorted(dag.successors("Q12"))
    (['Q12'], ['ARR_j_1', 'ARR_j_2'])
    >>> dag.nodes["Q12"]["dbg_variable"], dag.edges["valve12", "Q12"]["paths"][0]
    ('f[v_12]', ('R12', 'f[v_12]', 'ARR_j_1'))
    """
    model = _model_name(arrs)
    if not isinstance(max_paths, int) or isinstance(max_paths, bool) or max_paths < 1:
        raise NetworkSpecificationError(
            f"propagation DAG of {model!r}: max_paths must be a positive integer, found "
            f"{max_paths!r}")
    if signature not in ("analytical", "structural"):
        raise NetworkSpecificationError(
            f"propagation DAG of {model!r}: signature must be 'analytical' or "
            f"'structural', found {signature!r}")
    dbg = arrs.dbg
    fsm = fault_signature_matrix(arrs, signature=signature)
    row = {f: i for i, f in enumerate(fsm.faults)}
    residuals = tuple(fsm.residuals)
    faults = _faults(arrs, catalogue, fsm.faults)
    vars_ = _variables(arrs, variables)
    label_of = {v.dbg_variable: v.label for v in vars_}
    g = dbg.signal_graph()

    components = list(dict.fromkeys(f.component for f in faults))
    if catalogue is not None:
        components = list(catalogue.components)
    marks: dict[str, set[str]] = {c: set() for c in components}
    for f in faults:
        if f.source in row:
            i = row[f.source]
            marks[f.component].update(r for j, r in enumerate(residuals) if fsm.matrix[i, j])

    layer_of: dict[str, str] = {}
    for layer, names in (("component", components), ("variable", [v.label for v in vars_]),
                         ("residual", residuals)):
        for n in names:
            if not _NODE_NAME.fullmatch(n):
                raise NetworkSpecificationError(
                    f"propagation DAG of {model!r}: {layer} name {n!r} is not a valid node "
                    "name (letters, digits, '_', '.' or '-')")
            if n in layer_of:
                raise NetworkSpecificationError(
                    f"propagation DAG of {model!r}: {n!r} is both a {layer_of[n]} and a "
                    f"{layer} node; rename one")
            layer_of[n] = layer

    # collect the chains: (path length, fault order, ARR order, path rank)
    chains: list[tuple[tuple[int, int, int, int], _Fault, str, tuple[str, ...]]] = []
    skipped: list[tuple[str, str]] = []
    direct: list[tuple[str, str]] = []
    truncated: list[tuple[str, str]] = []
    for fi, f in enumerate(faults):
        for ri, r in enumerate(residuals):
            marked = f.source in row and bool(fsm.matrix[row[f.source], ri])
            reach = f.source in g and nx.has_path(g, f.source, r)
            if not marked:
                if reach:
                    skipped.append((f.source, r))
                continue
            if not reach:
                direct.append((f.component, r))
                continue
            found = list(itertools.islice(nx.shortest_simple_paths(g, f.source, r),
                                          max_paths + 1))
            if len(found) > max_paths:
                truncated.append((f.source, r))
                found = found[:max_paths]
            for k, p in enumerate(found):
                chains.append(((len(p), fi, ri, k), f, r, tuple(p)))
    chains.sort(key=lambda item: item[0])

    dag = nx.DiGraph()
    for c in components:
        dag.add_node(c)
    edges: dict[tuple[str, str], _Edge] = {}
    cut_reasons: dict[tuple[str, str], str] = {}

    def refusal(graph: nx.DiGraph, u: str, w: str) -> str | None:
        if graph.has_edge(u, w):
            return None
        if u == w or (w in graph and u in graph and nx.has_path(graph, w, u)):
            return "cycle"
        ups = {u} | (nx.ancestors(graph, u) if u in graph else set())
        downs = {w} | (nx.descendants(graph, w) if w in graph else set())
        comps = [a for a in ups if layer_of[a] == "component"]
        ress = [q for q in downs if layer_of[q] == "residual"]
        if any(q not in marks[a] for a in comps for q in ress):
            return "fsm"
        return None

    def support(u: str, w: str, kind: str, path: tuple[str, ...] | None, i: int, j: int,
                fault: str) -> None:
        e = edges.setdefault((u, w), _Edge(kind=kind))
        if path is not None:
            if path not in e.paths:
                e.paths.append(path)
            for el in _segment_elements(g, path, i, j):
                if el not in e.elements:
                    e.elements.append(el)
        if fault not in e.faults:
            e.faults.append(fault)

    for _, f, r, path in chains:
        steps = [(label_of[n], i) for i, n in enumerate(path) if n in label_of]
        trial = dag.copy()
        kept: list[tuple[str, int]] = [(f.component, 0)]
        for v, i in steps:
            cur = kept[-1][0]
            why = refusal(trial, cur, v)
            if why is None:
                trial.add_edge(cur, v)
                kept.append((v, i))
            else:
                cut_reasons.setdefault((cur, v), why)
        while True:
            cur = kept[-1][0]
            why = refusal(trial, cur, r)
            if why is None:
                break
            cut_reasons.setdefault((cur, r), why)
            gone, _ = kept.pop()  # back off: the component itself may always enter r
            prev = kept[-1][0]
            if not dag.has_edge(prev, gone):
                trial.remove_edge(prev, gone)
                if trial.degree(gone) == 0:
                    trial.remove_node(gone)
        trial.add_edge(kept[-1][0], r)
        dag = trial
        ends = [*kept, (r, len(path) - 1)]
        for (u, i), (w, j) in itertools.pairwise(ends):
            support(u, w, "path", path, i, j, f.source)
    for c, r in direct:
        if not dag.has_edge(c, r):
            dag.add_edge(c, r)
            support(c, r, "direct", None, 0, 0, "")
        edges[(c, r)].faults[:] = [x for x in edges[(c, r)].faults if x]
    if fsm_edges:
        for c in components:
            for r in residuals:
                if r in marks[c] and not dag.has_edge(c, r):
                    dag.add_edge(c, r)
                    support(c, r, "fsm", None, 0, 0, "")
                    edges[(c, r)].faults[:] = [x for x in edges[(c, r)].faults if x]

    # the ancestor relation must be the component-level FSM, by construction
    got = component_signatures(_with_layers(dag, layer_of))
    for c in components:
        if set(got.get(c, ())) != marks[c]:  # pragma: no cover - guarded by refusal()
            raise NetworkSpecificationError(
                f"propagation DAG of {model!r}: component {c!r} reaches "
                f"{sorted(got.get(c, ()))}, but the FSM marks {sorted(marks[c])}")

    out = nx.DiGraph()
    faults_of = {c: [f for f in faults if f.component == c] for c in components}
    for c in components:
        fs = faults_of[c]
        out.add_node(c, layer="component", states=DEFAULT_STATES["component"],
                     faults=tuple(n for f in fs for n in f.names),
                     targets=tuple(f.source for f in fs),
                     kind="sensor" if fs and all(f.kind == "sensor" for f in fs)
                     else "component")
    for var in (x for x in vars_ if x.label in dag):
        out.add_node(var.label, layer="variable", states=DEFAULT_STATES["variable"],
                     label=var.label, dbg_variable=var.dbg_variable, unit=var.unit,
                     source=var.source, kind=var.kind)
    for r in residuals:
        rel = dbg.residuals[r]
        out.add_node(r, layer="residual", states=DEFAULT_STATES["residual"],
                     relation=rel, element=dbg.relation(rel).owner)
    for (u, w), e in sorted(edges.items(), key=lambda kv: (
            _LAYER_ORDER[layer_of[kv[0][0]]], kv[0])):
        if not dag.has_edge(u, w):
            continue
        out.add_edge(u, w, kind=e.kind, paths=tuple(e.paths), elements=tuple(e.elements),
                     faults=tuple(e.faults), n_paths=len(e.paths))
    out.graph.update(
        model=model,
        signature={c: tuple(r for r in residuals if r in marks[c]) for c in components},
        cut_edges=tuple(cut_reasons),
        cut_reasons=dict(cut_reasons),
        skipped_pairs=tuple(skipped),
        direct_pairs=tuple(direct),
        unused_variables=tuple(v.label for v in vars_ if v.label not in dag),
        truncated_pairs=tuple(truncated),
        max_paths=max_paths,
    )
    validate_structure(out)
    return out


def build_propagation_dag(
    arrs: ARRSet,
    catalogue: FaultCatalogue | None = None,
    *,
    variables: Sequence[str] | Mapping[str, str] | None = None,
    max_paths: int = 20,
    signature: str = "analytical",
    fsm_edges: bool = False,
) -> PropagationDAG:
    """The fault-propagation DAG as a validated :class:`~prognosis.dag.PropagationDAG`.

    The graph of :func:`propagation_dag`, checked once more by the value's constructor:
    acyclic, every node a component, variable or residual, and the component ->
    residual ancestor relation equal to the component-level fault signature matrix
    (``graph["signature"]``).  Prefer this to :func:`propagation_dag`, which returns the
    bare networkx graph for the callers that still expect one.

    Parameters
    ----------
    arrs : ARRSet
        The ARRs (:func:`bg_core.arr.derive_arrs`).
    catalogue : FaultCatalogue, optional
        The fault catalogue (see :func:`propagation_dag`).
    variables : sequence of str or mapping of str to str, optional
        The variable nodes (see :func:`propagation_dag`).
    max_paths : int
        At most this many causal paths per (fault, ARR) pair.
    signature : str
        ``"analytical"`` (default) or ``"structural"``.
    fsm_edges : bool
        Also add a direct edge for every pair the component-level FSM marks.

    Returns
    -------
    PropagationDAG
        The validated DAG; ``.digraph`` holds the graph with all its provenance.

    Raises
    ------
    CatalogueError, NetworkSpecificationError
        As :func:`propagation_dag`.

    Examples
    --------
    >>> from bg_core.arr import derive_arrs
    >>> from bg_core.examples import load_example
    >>> dag = build_propagation_dag(derive_arrs(load_example("dc_motor")))
    >>> sorted(dag.signature["magnet"])
    ['ARR_j_a', 'ARR_j_m']
    """
    graph = propagation_dag(arrs, catalogue, variables=variables, max_paths=max_paths,
                            signature=signature, fsm_edges=fsm_edges)
    return PropagationDAG(graph, expected_signature=graph.graph["signature"])


def _with_layers(dag: nx.DiGraph, layer_of: Mapping[str, str]) -> nx.DiGraph:
    g = nx.DiGraph()
    for n in dag.nodes:
        g.add_node(n, layer=layer_of[n])
    g.add_edges_from(dag.edges)
    return g


