"""The diagnostic bond graph: assembly from relations and ranking, signal graph, causal paths.

A bond graph with sensors is turned into a set of *relations* (one per constitutive law,
junction balance, source and sensor) over unknown bond variables and the energy
variables of the storage elements.  Efforts on a 0-junction and flows on a 1-junction are
one variable (``e[j]``, ``f[j]``); the others are named by bond (``e[b3]``, ``f[b3]``).
Each storage element has its constitutive relation (``p = I f``, ``q = C e``) and its
differential relation (``D(p) = e``, ``D(q) = f``), as in the structural models of the
Fault Diagnosis Toolbox.

*Diagnostic causality* is then assigned by propagating what is known, as SCAP propagates
strokes from the sources: the detectors, dualised into signal sources (a De into an SSe that
imposes the measured effort, a Df into an SSf that imposes the measured flow), and the known
sources come first; constitutive laws follow, storage elements in **derivative** causality
where their co-energy variable is known (``e = D(p)`` once ``p = I f`` is known); junction
balances compute the one variable they still lack; a storage element whose input is known but
whose output is not derivable otherwise is kept in **integral** causality (``p = p(0) +
Int(e)``); algebraic loops are solved jointly where they are linear (or small and uniquely
solvable); where such a loop has no closed-form solution (a creep law solved for the
wheel speed), the residuals of the derivative-causality extended set may tear it, keeping
one variable as the numerically solved root of its law (:func:`implicit_root`).  A
relation whose every variable is already known when it is reached is not used to compute
anything: it is a *residual sink* and gives an analytical redundancy relation,
named after the junction or element it belongs to.  A bond whose effort and flow are both
imposed from the same side is *bicausal*.  Variables that cannot be computed (the
under-determined part, or dynamics that would need an observer) are reported, never dropped.

The work is layered in private modules that export public names, each built only on the
ones before it: :mod:`bg_core._operators` (``D``, ``Int``, implicit roots),
:mod:`bg_core._relations` (the relations and the relation model of a bond graph),
:mod:`bg_core._ranking` (the diagnostic causality: propagation, loop and observer
solvers) and :mod:`bg_core._structural` (M+ and MSO sets of a relation model).  This
module assembles the :class:`DiagnosticBondGraph` from them and is the public interface:
it re-exports their public names.

References
----------
.. [1] A. K. Samantaray, K. Medjaher, B. Ould Bouamama, M. Staroswiecki, G. Dauphin-Tanguy,
   "Diagnostic bond graphs for online fault detection and isolation", *Simulation
   Modelling Practice and Theory* 14 (2006) 237-262.
.. [2] B. Ould Bouamama, A. K. Samantaray, M. Staroswiecki, G. Dauphin-Tanguy,
   "Derivation of constraint relations from bond graph models for fault detection and
   isolation", ICBGM'03, Simulation Series 35(2), 2003.
.. [3] A. K. Samantaray, B. Ould Bouamama, *Model-based Process Supervision: A Bond Graph
   Approach*, Springer 2008, ch. 5.
.. [4] M. Krysander, J. Aslund, M. Nyberg, "An efficient algorithm for finding minimal
   overconstrained subsystems for model-based diagnosis", *IEEE Trans. SMC-A* 38(1)
   (2008) 197-206 (structural redundancy, MSO sets).
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType

import networkx as nx
import sympy

from bg_core._operators import (
    D,
    ImplicitRoot,
    Int,
    T,
    implicit_root,
    initial_symbol,
)
from bg_core._ranking import Assignment, Observer, Ranking, rank_relations
from bg_core._relations import (
    Relation,
    RelationModel,
    build_relation_model,
    select_sensors,
)
from bg_core._structural import incidence, mplus, mso_sets
from bg_core.elements import Sensor
from bg_core.exceptions import StructuralError
from bg_core.graph import BondGraph

__all__ = [
    "D",
    "Int",
    "ImplicitRoot",
    "implicit_root",
    "T",
    "Relation",
    "Assignment",
    "Observer",
    "DiagnosticBondGraph",
    "diagnostic_bond_graph",
    "causal_paths",
    "structural_redundancy",
    "overdetermined_part",
    "minimal_overdetermined_sets",
    "initial_symbol",
    "fault_order",
    "relation_model",
    "base_ranking",
]


@dataclass(frozen=True, eq=False)
class DiagnosticBondGraph:
    """The diagnostic bond graph of a model and a sensor set.

    Build it with :func:`diagnostic_bond_graph`.  Equality is by identity.

    Parameters
    ----------
    name : str
        Model name.
    bg : BondGraph
        The bond graph it was built from (not copied; do not modify it afterwards).
    sensors : tuple of Sensor
        The dualised detectors, in order.
    signal_sources : mapping of str to str
        Sensor name to ``"SSe"`` or ``"SSf"``.
    known_inputs, unknown_inputs : tuple of str
        Inputs treated as known signals, and inputs treated as unknown.
    parameters : tuple of str
        Parameters that appear in some relation.
    variables : tuple of str
        Unknown variables, in model order.
    relations : tuple of Relation
        Every relation, in model order.
    assignments : tuple of Assignment
        The diagnostic causality, in the order the variables were computed.
    residuals : mapping of str to str
        ARR name to the identifier of its residual-sink relation, in model order.
    unresolved : tuple of str
        Variables that could not be computed from known signals.
    incomplete : tuple of str
        Relations in the structurally over-determined part that are not used and still
        contain unresolved variables (candidate ARRs that could not be completed).
    storage : mapping of str to str
        Storage element to ``"derivative"``, ``"integral"`` or ``"undetermined"``.
    bicausal : tuple of str
        Bonds whose effort and flow are imposed from the same end.
    algebraic_loops : tuple of tuple of str
        Variables of each algebraic loop solved jointly.
    observers : tuple of Observer
        Storage states kept as numerically integrated quantities.
    structural_redundancy : int
        Redundancy of the structurally over-determined part (mixed causality).
    causality : str
        ``"mixed"`` (derivative preferred; integral causality and observers only where
        nothing else computes a variable) or ``"derivative"`` (no integration: a variable
        that needs one stays unresolved).
    """

    name: str
    bg: BondGraph
    sensors: tuple[Sensor, ...]
    signal_sources: Mapping[str, str]
    known_inputs: tuple[str, ...]
    unknown_inputs: tuple[str, ...]
    parameters: tuple[str, ...]
    variables: tuple[str, ...]
    relations: tuple[Relation, ...]
    assignments: tuple[Assignment, ...]
    residuals: Mapping[str, str]
    unresolved: tuple[str, ...]
    incomplete: tuple[str, ...]
    storage: Mapping[str, str]
    bicausal: tuple[str, ...]
    algebraic_loops: tuple[tuple[str, ...], ...]
    observers: tuple[Observer, ...]
    structural_redundancy: int
    causality: str
    _model: RelationModel = field(repr=False, compare=False)
    _ranking: Ranking | None = field(default=None, repr=False, compare=False)

    def relation(self, rid: str) -> Relation:
        """The relation with that identifier.

        Parameters
        ----------
        rid : str
            Relation identifier (``j_a:balance``).

        Returns
        -------
        Relation
            The relation.

        Raises
        ------
        KeyError
            If there is no such relation.
        """
        return self._model.relations[self._model.index[rid]]

    def assignment(self, variable: str) -> Assignment | None:
        """How a variable is computed, or None if it is unresolved.

        Parameters
        ----------
        variable : str
            Variable name (``e[j_1]``, ``p_L_a``).

        Returns
        -------
        Assignment or None
            The assignment.
        """
        for a in self.assignments:
            if a.variable == variable:
                return a
        return None

    def fault_relations(self) -> dict[str, tuple[str, ...]]:
        """Fault candidate to the relations it appears in.

        Returns
        -------
        dict
            Fault name (parameter, known input, sensor) to relation identifiers.
        """
        out: dict[str, list[str]] = {}
        for r in self.relations:
            for f in r.faults:
                out.setdefault(f, []).append(r.id)
        order = fault_order(self)
        return {f: tuple(out[f]) for f in order if f in out}

    def fault_relations_index(self) -> dict[str, tuple[int, ...]]:
        """Fault candidate to the positions of its relations in ``relations``.

        Returns
        -------
        dict
            Fault name to relation indices.
        """
        index = self._model.index
        return {f: tuple(index[r] for r in rs) for f, rs in self.fault_relations().items()}

    def signal_graph(self) -> nx.DiGraph:
        """The causal signal graph of the diagnostic bond graph.

        An edge ``u -> v`` means that ``v`` is computed from ``u``.  Nodes are known
        signals (``kind`` ``sensor``, ``input``, ``parameter``, ``initial``), variables
        (``effort``, ``flow``, ``state``, ``input`` for unknown inputs) and one node per
        ARR (``residual``, named by the ARR).  Edges carry the ``relation``, its
        ``element`` and the ``mode`` of the step.  The paths from a parameter to an ARR
        node are the causal paths along which a fault of that parameter reaches the
        residual.

        Returns
        -------
        networkx.DiGraph
            The signal graph.

        Examples
        --------
        >>> from bg_core.examples import load_example
        >>> dbg = diagnostic_bond_graph(load_example("dc_motor"))
        >>> g = dbg.signal_graph()
        >>> g.has_edge("Ra", "e[b2]"), g.nodes["ARR_j_a"]["kind"]
        (True, 'residual')
        """
        m = self._model
        g = nx.DiGraph()
        for s in self.sensors:
            g.add_node(s.name, kind="sensor")
        for u in self.known_inputs:
            g.add_node(u, kind="input")
        for p in self.parameters:
            g.add_node(p, kind="parameter")
        for v in self.variables:
            g.add_node(v, kind=m.var_kind[v])
        for a in self.assignments:
            r = self.relation(a.relation)
            for src in _relation_sources(m, r, exclude=a.variable):
                if src not in g:
                    g.add_node(src, kind="initial")
                g.add_edge(src, a.variable, relation=r.id, element=r.owner, mode=a.mode)
            if a.mode == "integral" or (a.mode == "observer"
                                        and a.expr == sympy.Symbol(a.variable)):
                x0 = initial_symbol(a.variable).name
                g.add_node(x0, kind="initial")
                g.add_edge(x0, a.variable, relation=r.id, element=r.owner, mode=a.mode)
        for name, rid in self.residuals.items():
            r = self.relation(rid)
            g.add_node(name, kind="residual", relation=rid, element=r.owner)
            for src in _relation_sources(m, r, exclude=None):
                g.add_edge(src, name, relation=rid, element=r.owner, mode="residual")
        return g

# ----------------------------------------------------------------------------------
# Assembly
# ----------------------------------------------------------------------------------


def fault_order(dbg: DiagnosticBondGraph) -> tuple[str, ...]:
    """The fault candidates of a diagnostic bond graph, in signature order.

    Parameters in model order, then the known inputs that appear in some relation, then
    the sensors: the column order of fault signature matrices and of the toolbox export.

    Parameters
    ----------
    dbg : DiagnosticBondGraph
        The diagnostic bond graph.

    Returns
    -------
    tuple of str
        Fault names.

    Examples
    --------
    >>> from bg_core.examples import load_example
    >>> fault_order(diagnostic_bond_graph(load_example("dc_motor")))[-2:]
    ('i_a', 'w')
    """
    faulted = {f for r in dbg.relations for f in r.faults}
    return (*dbg.parameters, *(u for u in dbg.known_inputs if u in faulted),
            *(s.name for s in dbg.sensors))


def relation_model(dbg: DiagnosticBondGraph) -> RelationModel:
    """The relation model a diagnostic bond graph was built on.

    The ARR derivation and the extended residual sets rank subsets of these relations
    again; the model caches relation solutions, so it is shared, never copied.

    Parameters
    ----------
    dbg : DiagnosticBondGraph
        The diagnostic bond graph.

    Returns
    -------
    RelationModel
        Its relations, variables and solution cache (do not modify).

    Examples
    --------
    >>> from bg_core.examples import load_example
    >>> dbg = diagnostic_bond_graph(load_example("dc_motor"))
    >>> relation_model(dbg).relations == list(dbg.relations)
    True
    """
    return dbg._model


def base_ranking(dbg: DiagnosticBondGraph) -> Ranking:
    """The ranking of all relations a diagnostic bond graph was built from.

    The base ARRs are derived from it; it is shared, never copied, and must not be
    changed.

    Parameters
    ----------
    dbg : DiagnosticBondGraph
        The diagnostic bond graph.

    Returns
    -------
    Ranking
        The ranking of every relation in the graph's causality.
    """
    if dbg._ranking is None:
        return rank_relations(dbg._model, integral=dbg.causality == "mixed")
    return dbg._ranking


def _relation_sources(m: RelationModel, r: Relation, exclude: str | None) -> list[str]:
    out = []
    for s in sorted((x.name for x in r.expr.free_symbols), key=str):
        if s == exclude or s == "t":
            continue
        out.append(s)
    return out


def _storage_forms(m: RelationModel, ranking: Ranking) -> dict[str, str]:
    mode_of = {a.relation: a.mode for a in ranking.assignments}
    rate_var = {m.relations[ri].id: st for ri, st in m.rate_state.items()}
    out: dict[str, str] = {}
    for el, sts in m.storage_elements.items():
        forms = set()
        for rid, st in rate_var.items():
            if st not in sts:
                continue
            mode = mode_of.get(rid)
            ri = m.index[rid]
            if mode in ("integral", "observer"):
                forms.add("integral")
            elif mode is not None or ri in ranking.residuals:
                forms.add("derivative")
            else:
                forms.add("undetermined")
        if forms == {"derivative"}:
            out[el] = "derivative"
        elif "integral" in forms:
            out[el] = "integral"
        else:
            out[el] = "undetermined"
    return out


def _bicausal(bg: BondGraph, m: RelationModel, ranking: Ranking) -> tuple[str, ...]:
    """Bonds whose effort and flow are both imposed from the same end."""
    owner_of: dict[str, str] = {}
    for a in ranking.assignments:
        owner_of[a.variable] = m.relations[m.index[a.relation]].owner
    sensor_at = {s.name: s.at for s in m.sensors}
    out = []
    def imposer(var: str, ends: tuple[str, str]) -> int | None:
        owner = owner_of.get(var)
        if owner is None:
            return None
        owner = sensor_at.get(owner, owner)
        if owner in ends:
            return ends.index(owner)
        # a junction variable computed elsewhere: the junction end passes it on
        shared = [i for i, x in enumerate(ends) if x in m.class_junctions.get(var, ())]
        return shared[0] if len(shared) == 1 else None

    for b in bg.bonds:
        ends = (b.tail.element, b.head.element)
        ev, fv = m.bond_vars[b.name]
        se, sf = imposer(ev, ends), imposer(fv, ends)
        if se is not None and se == sf:
            out.append(b.name)
    return tuple(out)


def _arr_names(m: RelationModel, residuals: Sequence[int]) -> dict[str, str]:
    names: dict[str, str] = {}
    per_owner: dict[str, int] = {}
    for ri in residuals:
        r = m.relations[ri]
        per_owner[r.owner] = per_owner.get(r.owner, 0) + 1
        base = f"ARR_{r.owner}"
        name = base if per_owner[r.owner] == 1 else f"{base}_{per_owner[r.owner]}"
        names[name] = r.id
    return names


def diagnostic_bond_graph(
    bg: BondGraph,
    *,
    sensors: Sequence[str | Sensor] | None = None,
    unknown_inputs: Sequence[str] = (),
    causality: str = "mixed",
) -> DiagnosticBondGraph:
    """Build the diagnostic bond graph of a model and its sensors.

    Detectors are dualised into signal sources (SSe for a De, SSf for a Df), known
    sources and parameters are known, and the diagnostic causality is assigned by
    propagation with preferred derivative causality (see the module docstring).  The
    relations left over, with every variable known, are the residual sinks of the ARRs.

    Parameters
    ----------
    bg : BondGraph
        The model.
    sensors : sequence of str or Sensor, optional
        Sensors to use: names of the model's sensors, or extra :class:`Sensor` objects
        (for placement studies).  By default every diagnostic sensor of the model
        (``[sensors]`` in the model file, not ``[outputs]``).
    unknown_inputs : sequence of str
        Inputs whose value the diagnoser does not know (a disturbance, or a source that a
        sensor measures instead).  They become unknown variables; each one that a
        sensor makes computable costs one ARR.  Inputs the model declares
        ``known = false`` are unknown in any case.
    causality : str
        ``"mixed"`` (default): preferred derivative causality, with integral causality
        (and observers) only where no derivative or algebraic step computes a variable.
        ``"derivative"``: never integrate, so that
        every ARR is realisable in derivative causality; storage that would need it is
        left unresolved.

    Returns
    -------
    DiagnosticBondGraph
        Relations, diagnostic causality, residual sinks and what could not be resolved.

    Raises
    ------
    ElementError
        On an unknown sensor or input name, or a sensor in a place it cannot measure.
    StructuralError
        On a name clash between a sensor and a parameter or input.

    References
    ----------
    .. [1] Samantaray et al., *Simulation Modelling Practice and Theory* 14 (2006) 237-262.
    .. [2] Ould Bouamama et al., ICBGM'03, 2003.

    Examples
    --------
    >>> from bg_core.examples import load_example
    >>> dbg = diagnostic_bond_graph(load_example("dc_motor"))
    >>> dict(dbg.residuals)
    {'ARR_j_a': 'j_a:balance', 'ARR_j_m': 'j_m:balance'}
    >>> dict(dbg.storage), dict(dbg.signal_sources)
    ({'L_a': 'derivative', 'J_r': 'derivative'}, {'i_a': 'SSf', 'w': 'SSf'})
    """
    if causality not in ("mixed", "derivative"):
        raise StructuralError(
            f"causality must be 'mixed' or 'derivative', found {causality!r}")
    chosen = select_sensors(bg, sensors)
    declared = [n for n, u in bg.inputs.items() if not u.known]
    unknown = [*declared, *(u for u in unknown_inputs if u not in declared)]
    m = build_relation_model(bg, chosen, unknown)
    return _make_dbg(bg, m, causality)


def _make_dbg(bg: BondGraph, m: RelationModel, causality: str) -> DiagnosticBondGraph:
    ranking = rank_relations(m, integral=causality == "mixed")
    over, mvars = mplus(incidence(m, range(len(m.relations))))
    unknowns = {u for r in m.relations for u in r.unknowns}
    unresolved = tuple(v for v in m.variables if v not in ranking.known and v in unknowns)
    incomplete = tuple(m.relations[ri].id for ri in ranking.pending if ri in over
                       and any(u not in ranking.known for u in m.relations[ri].unknowns))
    return DiagnosticBondGraph(
        name=bg.name,
        bg=bg,
        sensors=m.sensors,
        signal_sources=MappingProxyType(dict(m.signal_sources)),
        known_inputs=m.known_inputs,
        unknown_inputs=m.unknown_inputs,
        parameters=m.parameters,
        variables=tuple(v for v in m.variables if v in unknowns),
        relations=tuple(m.relations),
        assignments=tuple(ranking.assignments),
        residuals=MappingProxyType(_arr_names(m, ranking.residuals)),
        unresolved=unresolved,
        incomplete=incomplete,
        storage=MappingProxyType(_storage_forms(m, ranking)),
        bicausal=_bicausal(bg, m, ranking),
        algebraic_loops=tuple(ranking.loops),
        observers=tuple(ranking.observers),
        structural_redundancy=len(over) - len(mvars),
        causality=causality,
        _model=m,
        _ranking=ranking,
    )


def causal_paths(
    dbg: DiagnosticBondGraph, source: str, arr: str, *, max_paths: int = 100
) -> tuple[tuple[str, ...], ...]:
    """The causal paths from a fault candidate to an ARR in the diagnostic bond graph.

    Each path starts at the fault's node (a parameter, known input or sensor of the
    :meth:`DiagnosticBondGraph.signal_graph`), follows the diagnostic causality through
    the variables it changes, and ends at the ARR's node.

    Parameters
    ----------
    dbg : DiagnosticBondGraph
        The diagnostic bond graph.
    source : str
        Fault candidate (parameter, input or sensor name).
    arr : str
        ARR name (a key of ``dbg.residuals``).
    max_paths : int
        At most this many paths, shortest first.

    Returns
    -------
    tuple of tuple of str
        The paths, each a tuple of node names; empty if the fault does not reach the ARR.

    Raises
    ------
    KeyError
        If ``source`` or ``arr`` is not a node of the signal graph.

    Examples
    --------
    >>> from bg_core.examples import load_example
    >>> dbg = diagnostic_bond_graph(load_example("dc_motor"))
    >>> causal_paths(dbg, "Ra", "ARR_j_a")
    (('Ra', 'e[b2]', 'ARR_j_a'),)
    >>> causal_paths(dbg, "J", "ARR_j_a")
    ()
    """
    g = dbg.signal_graph()
    for n in (source, arr):
        if n not in g:
            raise KeyError(f"{n!r} is not a node of the signal graph of {dbg.name!r}")
    if g.nodes[arr].get("kind") != "residual":
        raise KeyError(f"{arr!r} is not an ARR of {dbg.name!r} (ARRs: "
                       f"{', '.join(dbg.residuals)})")
    paths: Iterator[list[str]] = nx.shortest_simple_paths(g, source, arr) \
        if nx.has_path(g, source, arr) else iter(())
    return tuple(tuple(p) for p in itertools.islice(paths, max_paths))

# ----------------------------------------------------------------------------------
# Structural analysis of a diagnostic bond graph
# ----------------------------------------------------------------------------------


def overdetermined_part(dbg: DiagnosticBondGraph) -> tuple[str, ...]:
    """The relations of the structurally over-determined part M+ (mixed causality).

    Parameters
    ----------
    dbg : DiagnosticBondGraph
        The diagnostic bond graph.

    Returns
    -------
    tuple of str
        Relation identifiers, in model order.

    References
    ----------
    .. [1] A. L. Dulmage, N. S. Mendelsohn, "Coverings of bipartite graphs", *Canadian J.
       Math.* 10 (1958) 517-534.

    Examples
    --------
    >>> from bg_core.dbg import diagnostic_bond_graph
    >>> from bg_core.examples import load_example
    >>> len(overdetermined_part(diagnostic_bond_graph(load_example("dc_motor"))))
    14
    """
    m = dbg._model
    rel, _ = mplus(incidence(m, range(len(m.relations))))
    return tuple(m.relations[ri].id for ri in sorted(rel))


def structural_redundancy(dbg: DiagnosticBondGraph) -> int:
    """Structural redundancy: relations minus variables of the over-determined part.

    Parameters
    ----------
    dbg : DiagnosticBondGraph
        The diagnostic bond graph.

    Returns
    -------
    int
        The redundancy (the number of independent ARRs when every unknown of the
        over-determined part can be eliminated).

    Examples
    --------
    >>> from bg_core.dbg import diagnostic_bond_graph
    >>> from bg_core.examples import load_example
    >>> structural_redundancy(diagnostic_bond_graph(load_example("two_tank")))
    2
    """
    return dbg.structural_redundancy



def minimal_overdetermined_sets(
    dbg: DiagnosticBondGraph, *, max_sets: int = 2000
) -> tuple[tuple[str, ...], ...]:
    """The minimal structurally over-determined (MSO) relation sets.

    Each MSO set has redundancy one and gives one residual; together they make the
    *extended* residual set.  The search removes one equivalence class of relations at a
    time from a proper over-determined set and keeps its over-determined part, visiting
    each set once (the lumping of Krysander et al. 2008, with memoisation).

    Parameters
    ----------
    dbg : DiagnosticBondGraph
        The diagnostic bond graph.
    max_sets : int
        Stop after this many MSO sets (a :class:`~bg_core.exceptions.StructuralError`
        is raised if the limit is hit, so a truncated set is never mistaken for all).

    Returns
    -------
    tuple of tuple of str
        Each MSO as relation identifiers in model order; the sets sorted by their
        smallest model index.

    Raises
    ------
    StructuralError
        If there are more than ``max_sets`` MSO sets.

    References
    ----------
    .. [1] M. Krysander, J. Aslund, M. Nyberg, *IEEE Trans. SMC-A* 38(1) (2008) 197-206.

    Examples
    --------
    >>> from bg_core.dbg import diagnostic_bond_graph
    >>> from bg_core.examples import load_example
    >>> len(minimal_overdetermined_sets(diagnostic_bond_graph(load_example("dc_motor"))))
    4
    """
    m = dbg._model
    found = mso_sets(m, max_sets)
    out = [tuple(m.relations[ri].id for ri in sorted(s)) for s in found]
    return tuple(sorted(out, key=lambda s: sorted(m.index[r] for r in s)))
