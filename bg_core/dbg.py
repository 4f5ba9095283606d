"""The diagnostic bond graph: dualised detectors, diagnostic causality, residual sinks.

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

import heapq
import itertools
from collections.abc import Iterable, Iterator, Mapping, Sequence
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
from bg_core._structural import (
    _incidence,
    _mplus,
    minimal_overdetermined_sets,
    overdetermined_part,
    structural_redundancy,
)
from bg_core.elements import LAW_SYMBOLS, Sensor, state_name
from bg_core.exceptions import ElementError, StructuralError
from bg_core.graph import Bond, BondGraph
from bg_core.types import FIELD_KINDS, JUNCTION_KINDS, ElementKind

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
]



# ----------------------------------------------------------------------------------
# Result types
# ----------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Relation:
    """One relation of the diagnostic model, ``expr = 0``.

    Parameters
    ----------
    id : str
        Unique identifier, ``<owner>:<role>`` (``j_a:balance``, ``R_a:law``, ``L_a:rate``).
    owner : str
        The junction, element or sensor it belongs to.
    role : str
        ``balance``, ``law``, ``storage``, ``rate``, ``source``, ``sensor``, ``tf1``...
    expr : sympy.Expr
        Left-hand side of ``expr = 0``, in variables and known symbols.
    unknowns : tuple of str
        The unknown variables it contains.
    faults : tuple of str
        The fault candidates it contains (parameters, known inputs, its sensor).
    """

    id: str
    owner: str
    role: str
    expr: sympy.Expr
    unknowns: tuple[str, ...]
    faults: tuple[str, ...]


@dataclass(frozen=True, slots=True)
class Assignment:
    """One step of the diagnostic causality: a relation computes one variable.

    Parameters
    ----------
    variable : str
        The variable computed.
    relation : str
        Identifier of the relation used.
    mode : str
        ``algebraic``, ``derivative`` (a storage element in derivative causality, or a
        law solved through a ``D``), ``integral`` (storage kept in integral causality),
        ``loop`` (solved jointly with the other variables of an algebraic loop) or
        ``observer`` (part of a block integrated numerically, see :class:`Observer`).
    expr : sympy.Expr
        The variable's value in other variables and known symbols.
    uses : tuple of str
        The variables ``expr`` uses.
    """

    variable: str
    relation: str
    mode: str
    expr: sympy.Expr
    uses: tuple[str, ...]


@dataclass(frozen=True, slots=True)
class Observer:
    """Storage states computed by integrating their own dynamics from known signals.

    Where no propagation step eliminates an unmeasured storage state (it feeds back on
    itself: ``dx/dt = f(x, known)``), the diagnostic bond graph keeps it as a numerically
    computed quantity, as Samantaray et al. (2006) do: the residual evaluation integrates
    ``rates`` from the initial values ``x(0)``.

    Parameters
    ----------
    name : str
        ``obs<k>``.
    states : tuple of str
        The storage states integrated.
    rates : tuple of sympy.Expr
        Their time derivatives, in the states, other variables and known signals.
    relations : tuple of str
        The relations of the block.
    uses : tuple of str
        Variables (outside the block) the rates use.
    """

    name: str
    states: tuple[str, ...]
    rates: tuple[sympy.Expr, ...]
    relations: tuple[str, ...]
    uses: tuple[str, ...]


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
    _model: _Model = field(repr=False, compare=False)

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
        order = _fault_order(self)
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
# The relation model
# ----------------------------------------------------------------------------------


@dataclass(eq=False)
class _Model:
    """Relations of one bond graph and sensor set (mutable cache of solutions)."""

    relations: list[Relation]
    index: dict[str, int]
    var_kind: dict[str, str]
    variables: list[str]
    known: set[str]
    symbols: dict[str, sympy.Symbol]
    rate_state: dict[int, str]  # rate relation index -> its state variable
    priority: list[int]
    solvable: list[frozenset[str]]  # the port variables each relation may compute
    sensed_by: dict[int, frozenset[int]]  # balance -> sensor relations on its junction
    bond_vars: dict[str, tuple[str, str]]
    class_junctions: dict[str, frozenset[str]]
    var_owner: dict[str, tuple[str, ...]]
    storage_elements: dict[str, tuple[str, ...]]  # element -> its state variables
    signal_sources: dict[str, str]
    sensors: tuple[Sensor, ...]
    known_inputs: tuple[str, ...]
    unknown_inputs: tuple[str, ...]
    parameters: tuple[str, ...]
    param_order: tuple[str, ...]
    input_order: tuple[str, ...]
    _solutions: dict[tuple[int, str], tuple[sympy.Expr, str, bool] | None] = field(
        default_factory=dict)

    def solve(self, ri: int, var: str) -> tuple[sympy.Expr, str, bool] | None:
        """Solve relation ``ri`` for ``var``: (expression, mode, safe) or None."""
        key = (ri, var)
        if key not in self._solutions:
            self._solutions[key] = _solve_relation(self, ri, var)
        return self._solutions[key]


# Priority of the step that computes a variable (smaller first).  The balance of a
# junction that carries a detector comes after the others, so that it tends to be left
# over as the residual sink (the junction form of the ARRs).
# A solution that divides by a signal (a modulated modulus, a measured current) or inverts
# a nonlinear law can be singular on data, so it comes last, after integration.
_P_SENSOR, _P_SOURCE, _P_LAW, _P_BALANCE, _P_SENSED_BALANCE, _P_INTEGRAL, _P_UNSAFE = (
    0, 1, 2, 3, 4, 5, 6)


def _flow_sign(bond: Bond, element: str) -> int:
    return 1 if bond.head.element == element else -1


class _UnionFind:
    def __init__(self) -> None:
        self.parent: dict[tuple[str, str], tuple[str, str]] = {}

    def find(self, x: tuple[str, str]) -> tuple[str, str]:
        self.parent.setdefault(x, x)
        while self.parent[x] != x:
            self.parent[x] = self.parent[self.parent[x]]
            x = self.parent[x]
        return x

    def union(self, a: tuple[str, str], b: tuple[str, str]) -> None:
        ra, rb = self.find(a), self.find(b)
        if ra != rb:
            self.parent[rb] = ra


def _bond_variables(bg: BondGraph) -> tuple[dict[str, tuple[str, str]], dict[str, str],
                                           dict[str, frozenset[str]]]:
    """Variable names of each bond's (effort, flow), with junction aliasing.

    Returns the names per bond, the kind of each variable, and the junctions that share
    each junction variable.
    """
    uf = _UnionFind()
    for name, el in bg.elements.items():
        if el.kind in JUNCTION_KINDS:
            which = "e" if el.kind is ElementKind.ZERO else "f"
            bonds = bg.bonds_of(name)
            for b in bonds[1:]:
                uf.union((bonds[0].name, which), (b.name, which))
    class_name: dict[tuple[str, str], str] = {}
    members: dict[tuple[str, str], set[str]] = {}
    for name, el in bg.elements.items():
        if el.kind in JUNCTION_KINDS:
            which = "e" if el.kind is ElementKind.ZERO else "f"
            root = uf.find((bg.bonds_of(name)[0].name, which))
            class_name.setdefault(root, f"{which}[{name}]")
            members.setdefault(root, set()).add(name)
    bond_level = {f"{w}[{b.name}]" for b in bg.bonds for w in "ef"
                  if uf.find((b.name, w)) not in class_name}
    for root, nm in list(class_name.items()):
        if nm in bond_level:  # a junction named like a bond: keep the names apart
            class_name[root] = f"{nm[:-1]}*]"
    out: dict[str, tuple[str, str]] = {}
    kinds: dict[str, str] = {}
    junctions: dict[str, frozenset[str]] = {}
    for b in bg.bonds:
        pair = []
        for which in ("e", "f"):
            root = uf.find((b.name, which))
            nm = class_name.get(root, f"{which}[{b.name}]")
            if root in members:
                junctions[nm] = frozenset(members[root])
            pair.append(nm)
            kinds[nm] = "effort" if which == "e" else "flow"
        out[b.name] = (pair[0], pair[1])
    return out, kinds, junctions


def _build_model(
    bg: BondGraph,
    sensors: Sequence[Sensor],
    unknown_inputs: Sequence[str],
) -> _Model:
    bg.validate()
    params = tuple(bg.parameters)
    inputs = tuple(bg.inputs)
    unknown = tuple(u for u in inputs if u in set(unknown_inputs))
    bad = [u for u in unknown_inputs if u not in bg.inputs]
    if bad:
        raise ElementError(
            f"model {bg.name!r}: unknown input {bad[0]!r} is not an input of the model "
            f"(inputs: {', '.join(inputs) or 'none'})")
    known_inputs = tuple(u for u in inputs if u not in unknown)
    names_taken = set(params) | set(inputs)
    for sn in sensors:
        if sn.name in names_taken:
            raise StructuralError(
                f"sensor {sn.name!r}: its name is also a parameter or input of model "
                f"{bg.name!r}, so the measured signal would be ambiguous; rename the sensor")
        if sn.at not in bg.elements:
            raise ElementError(f"sensor {sn.name!r}: 'at' names unknown element {sn.at!r}")
    bond_vars, var_kind, class_junctions = _bond_variables(bg)
    syms: dict[str, sympy.Symbol] = {}

    def sym(name: str) -> sympy.Symbol:
        if name not in syms:
            syms[name] = sympy.Symbol(name)
        return syms[name]

    relations: list[Relation] = []
    priority: list[int] = []
    rate_state: dict[int, str] = {}
    storage_elements: dict[str, tuple[str, ...]] = {}
    states: list[str] = []
    known = {*params, *known_inputs, *(sn.name for sn in sensors), "t"}
    fault_names = {*params, *known_inputs}

    def eff(b: Bond) -> sympy.Symbol:
        return sym(bond_vars[b.name][0])

    def flo(b: Bond) -> sympy.Symbol:
        return sym(bond_vars[b.name][1])

    solvable: list[frozenset[str]] = []
    cur_ports: list[sympy.Symbol] = []

    def add(owner: str, role: str, expr: sympy.Expr, prio: int, *,
            sensor: str | None = None, state: str | None = None,
            ports: Iterable[sympy.Symbol] = ()) -> None:
        rid = f"{owner}:{role}"
        free = sorted((s.name for s in expr.free_symbols), key=str)
        unknowns = tuple(n for n in free if n not in known)
        faults = tuple(n for n in free if n in fault_names)
        if sensor is not None:
            faults = (*faults, sensor)
        if state is not None:
            rate_state[len(relations)] = state
        relations.append(Relation(rid, owner, role, expr, unknowns, faults))
        priority.append(prio)
        allowed = {x.name for x in (ports or cur_ports)} | {u for u in unknowns if u in unknown}
        solvable.append(frozenset(allowed & set(unknowns)))

    # states first, so that modulated expressions can refer to them
    for name, el in bg.elements.items():
        if el.kind in (ElementKind.C, ElementKind.I):
            st = state_name(name, el.kind)
            states.append(st)
            var_kind[st] = "state"
            storage_elements[name] = (st,)
        elif el.kind in FIELD_KINDS:
            sts = tuple(state_name(name, el.kind, p) for p in el.ports)
            for st in sts:
                var_kind[st] = "state"
            states.extend(sts)
            storage_elements[name] = sts
    for u in unknown:
        var_kind[u] = "input"
        sym(u)
    clash = sorted(set(states) & (set(params) | set(inputs)))
    if clash:
        raise StructuralError(
            f"model {bg.name!r}: {clash[0]!r} is both a storage state and a parameter or "
            "input name")

    for name, el in bg.elements.items():
        k = el.kind
        bonds = bg.bonds_of(name)
        # a relation computes only variables of its own element's bonds and states; a
        # modulating signal (another element's state in an expression) is an input to it
        cur_ports = [*(eff(b) for b in bonds), *(flo(b) for b in bonds),
                     *(sym(st) for st in storage_elements.get(name, ()))]
        if k in (ElementKind.SE, ElementKind.MSE):
            (b,) = bonds
            add(name, "source", eff(b) - el.exprs["effort"], _P_SOURCE)
        elif k in (ElementKind.SF, ElementKind.MSF):
            (b,) = bonds
            add(name, "source", flo(b) - el.exprs["flow"], _P_SOURCE)
        elif k is ElementKind.R:
            (b,) = bonds
            s = _flow_sign(b, name)
            e, f = eff(b), flo(b)
            le, lf = LAW_SYMBOLS["e"], LAW_SYMBOLS["f"]
            if el.law is None:
                expr = e - el.exprs["r"] * s * f
            elif el.law.output == "e":
                expr = e - el.law.expr.xreplace({lf: s * f})
            else:
                expr = s * f - el.law.expr.xreplace({le: e})
            add(name, "law", expr, _P_LAW)
        elif k is ElementKind.C:
            (b,) = bonds
            s = _flow_sign(b, name)
            q = sym(storage_elements[name][0])
            e, f = eff(b), flo(b)
            if el.law is None:
                add(name, "storage", q - el.exprs["c"] * e, _P_LAW)
            else:
                add(name, "storage", e - el.law.expr.xreplace({LAW_SYMBOLS["q"]: q}), _P_LAW)
            add(name, "rate", s * f - D(q), _P_LAW, state=q.name)
        elif k is ElementKind.I:
            (b,) = bonds
            s = _flow_sign(b, name)
            p = sym(storage_elements[name][0])
            e, f = eff(b), flo(b)
            if el.law is None:
                add(name, "storage", p - el.exprs["i"] * s * f, _P_LAW)
            else:
                add(name, "storage", s * f - el.law.expr.xreplace({LAW_SYMBOLS["p"]: p}),
                    _P_LAW)
            add(name, "rate", e - D(p), _P_LAW, state=p.name)
        elif k in FIELD_KINDS:
            fb = [bg.port_bond(name, port) for port in el.ports]
            m = sympy.Matrix(el.matrix)
            fst = [sym(x) for x in storage_elements[name]]
            signs = [_flow_sign(b, name) for b in fb]
            if k is ElementKind.IF:
                fin = sympy.Matrix([signs[j] * flo(b) for j, b in enumerate(fb)])
                pv = m * fin
                for j, port in enumerate(el.ports):
                    add(name, f"storage.{port}", fst[j] - pv[j], _P_LAW)
                    add(name, f"rate.{port}", eff(fb[j]) - D(fst[j]), _P_LAW,
                        state=fst[j].name)
            else:
                qv = m * sympy.Matrix([eff(b) for b in fb])
                for j, port in enumerate(el.ports):
                    add(name, f"storage.{port}", fst[j] - qv[j], _P_LAW)
                    add(name, f"rate.{port}", signs[j] * flo(fb[j]) - D(fst[j]), _P_LAW,
                        state=fst[j].name)
        elif k in JUNCTION_KINDS:
            if k is ElementKind.ZERO:
                terms = [_flow_sign(b, name) * flo(b) for b in bonds]
            else:
                terms = [_flow_sign(b, name) * eff(b) for b in bonds]
            add(name, "balance", sympy.Add(*terms), _P_BALANCE)
        elif k in (ElementKind.TF, ElementKind.MTF, ElementKind.GY, ElementKind.MGY):
            b1 = bg.port_bond(name, "1")
            b2 = bg.port_bond(name, "2")
            t1 = 1 if b1.head.element == name else -1
            t2 = 1 if b2.tail.element == name else -1
            if k in (ElementKind.TF, ElementKind.MTF):
                n = el.exprs["n"]
                add(name, "effort", eff(b1) - n * eff(b2), _P_LAW)
                add(name, "flow", flo(b2) - t1 * t2 * n * flo(b1), _P_LAW)
            else:
                r = el.exprs["r"]
                add(name, "port1", eff(b1) - r * t2 * flo(b2), _P_LAW)
                add(name, "port2", eff(b2) - r * t1 * flo(b1), _P_LAW)
        # detectors as elements carry no power bond: nothing to add
    sensed: dict[str, list[str]] = {}
    for sn in sensors:
        if sn.at in bg.elements and bg.elements[sn.at].kind in JUNCTION_KINDS:
            sensed.setdefault(sn.at, []).append(sn.name)
        elif sn.at in bg.elements:
            for bd in bg.bonds_of(sn.at):
                sensed.setdefault(bd.other(sn.at), []).append(sn.name)
    signal_sources: dict[str, str] = {}
    for sn in sensors:
        target = bg.elements[sn.at]
        tb = bg.bonds_of(sn.at)
        if target.kind in JUNCTION_KINDS:
            want = ElementKind.ZERO if sn.kind is ElementKind.DE else ElementKind.ONE
            if target.kind is not want:
                raise ElementError(
                    f"sensor {sn.name!r}: a {sn.kind.value} goes on a {want.value}-junction, "
                    f"but {sn.at!r} is a {target.kind.value}-junction")
        elif target.kind not in (ElementKind.SE, ElementKind.SF, ElementKind.MSE,
                                 ElementKind.MSF, ElementKind.R, ElementKind.C,
                                 ElementKind.I):
            raise ElementError(
                f"sensor {sn.name!r}: 'at' must be a junction or a one-port element, found "
                f"{target.kind.value} {sn.at!r}")
        if not tb:
            raise ElementError(f"sensor {sn.name!r}: element {sn.at!r} has no bond to measure")
        var = eff(tb[0]) if sn.kind is ElementKind.DE else flo(tb[0])
        add(sn.name, "sensor", sym(sn.name) - var, _P_SENSOR, sensor=sn.name, ports=[var])
        signal_sources[sn.name] = "SSe" if sn.kind is ElementKind.DE else "SSf"

    ids = [r.id for r in relations]
    index = {r.id: i for i, r in enumerate(relations)}
    sensed_by = {i: frozenset(index[f"{n}:sensor"] for n in sensed[r.owner])
                 for i, r in enumerate(relations) if r.role == "balance" and r.owner in sensed}
    dup_ids = [i for i in ids if ids.count(i) > 1]
    if dup_ids:
        raise StructuralError(
            f"model {bg.name!r}: two relations are both named {dup_ids[0]!r} (a sensor "
            "shares its name with an element); rename the sensor")
    var_order: list[str] = []
    for b in bg.bonds:
        for v in bond_vars[b.name]:
            if v not in var_order:
                var_order.append(v)
    var_order.extend(states)
    var_order.extend(unknown)
    used = {u for r in relations for u in r.unknowns}
    stray = sorted(used - set(var_order))
    if stray:
        raise StructuralError(
            f"model {bg.name!r}: an element expression uses {stray[0]!r}, which is neither a "
            "parameter, an input, a state nor a sensor")
    var_owner: dict[str, list[str]] = {}
    for r in relations:
        for u in r.unknowns:
            var_owner.setdefault(u, []).append(r.owner)
    return _Model(
        relations=relations,
        index={r.id: i for i, r in enumerate(relations)},
        var_kind=var_kind,
        variables=var_order,
        known=known,
        symbols=syms,
        rate_state=rate_state,
        priority=priority,
        solvable=solvable,
        sensed_by=sensed_by,
        bond_vars=bond_vars,
        class_junctions=class_junctions,
        var_owner={k: tuple(v) for k, v in var_owner.items()},
        storage_elements=storage_elements,
        signal_sources=signal_sources,
        sensors=tuple(sensors),
        known_inputs=known_inputs,
        unknown_inputs=unknown,
        parameters=tuple(p for p in params if any(p in r.faults for r in relations)),
        param_order=params,
        input_order=inputs,
    )


def _replace_ops(expr: sympy.Expr) -> tuple[sympy.Expr, dict[sympy.Symbol, sympy.Expr]]:
    """Replace D(...) and Int(...) atoms by fresh symbols."""
    atoms = sorted(expr.atoms(D, Int), key=sympy.default_sort_key)
    if not atoms:
        return expr, {}
    rep = {a: sympy.Dummy(f"op{i}") for i, a in enumerate(atoms)}
    return expr.xreplace(rep), {v: k for k, v in rep.items()}


def _solve_relation(m: _Model, ri: int, var: str) -> tuple[sympy.Expr, str, bool] | None:
    rel = m.relations[ri]
    if var not in m.solvable[ri]:
        return None
    v = m.symbols[var]
    if ri in m.rate_state and m.rate_state[ri] == var:
        # D(x) = rate  ->  x = x(0) + Int(rate)
        rate = rel.expr + D(v)
        return initial_symbol(var) + Int(rate), "integral", True
    expr, back = _replace_ops(rel.expr)
    if v not in expr.free_symbols:
        return None  # the variable only appears under an operator
    sol: sympy.Expr | None = None
    coeff = sympy.diff(expr, v)
    safe = False
    if v not in coeff.free_symbols and coeff != 0:
        rest = expr.xreplace({v: sympy.Integer(0)})
        sol = -rest / coeff
        params = {sympy.Symbol(p) for p in m.param_order}
        safe = coeff.free_symbols <= params
    elif sympy.count_ops(expr) <= 60:
        try:
            sols = sympy.solve(expr, v, dict=False)
        except (NotImplementedError, TypeError, ValueError, AttributeError):
            sols = []
        if isinstance(sols, list) and len(sols) == 1:
            sol = sols[0]
    if sol is None:
        return None
    if back:
        sol = sol.xreplace(back)
    mode = "derivative" if sol.has(D) else "algebraic"
    return sol, mode, safe


# ----------------------------------------------------------------------------------
# Ranking: the diagnostic causality
# ----------------------------------------------------------------------------------


@dataclass
class _Ranking:
    assignments: list[Assignment]
    residuals: list[int]
    known: set[str]
    used: set[int]
    loops: list[tuple[str, ...]]
    pending: list[int]
    observers: list[Observer]
    groups: list[tuple[str, ...]]


def _rank(
    m: _Model,
    subset: Iterable[int] | None = None,
    *,
    integral: bool = True,
    symbolic: bool = True,
    given: Iterable[str] = (),
    blocks: bool = True,
    implicit: bool = False,
) -> _Ranking:
    """Propagate known variables through the relations (see the module docstring).

    With ``implicit``, an algebraic loop that has no closed-form solution is torn: one
    variable of a nonlinear law becomes an :func:`implicit_root` of that law, the others
    follow from it explicitly.
    """
    rels = m.relations
    active = list(range(len(rels))) if subset is None else sorted(set(subset))
    active_set = set(active)
    var_rel: dict[str, list[int]] = {}
    count: dict[int, int] = {}
    for ri in active:
        count[ri] = len(rels[ri].unknowns)
        for u in rels[ri].unknowns:
            var_rel.setdefault(u, []).append(ri)
    known: set[str] = set()
    used: set[int] = set()
    residuals: list[int] = []
    assignments: list[Assignment] = []
    loops: list[tuple[str, ...]] = []
    observers: list[Observer] = []
    groups: list[tuple[str, ...]] = []
    heap: list[tuple[int, int]] = []
    failed: set[tuple[int, str]] = set()

    def single_unknown(ri: int) -> str:
        for u in rels[ri].unknowns:
            if u not in known:
                return u
        raise AssertionError  # pragma: no cover

    def push(ri: int) -> None:
        u = single_unknown(ri)
        prio = m.priority[ri]
        if ri in m.sensed_by and m.sensed_by[ri] & active_set:
            prio = _P_SENSED_BALANCE
        if ri in m.rate_state and m.rate_state[ri] == u:
            if not integral:
                return
            prio = _P_INTEGRAL
        else:
            sol = m.solve(ri, u)
            if sol is None:
                return
            if not sol[2]:
                prio = _P_UNSAFE
        heapq.heappush(heap, (prio, ri))

    def learn(var: str) -> None:
        known.add(var)
        for rj in var_rel.get(var, ()):
            count[rj] -= 1
            if rj in used:
                continue
            if count[rj] == 0:
                residuals.append(rj)
                used.add(rj)
            elif count[rj] == 1:
                push(rj)

    for v in given:
        if v in known:
            continue
        known.add(v)
        for rj in var_rel.get(v, ()):
            count[rj] -= 1
    for ri in active:
        if count[ri] == 0:
            residuals.append(ri)
            used.add(ri)
        elif count[ri] == 1:
            push(ri)
    while True:
        while heap:
            _, ri = heapq.heappop(heap)
            if ri in used or count[ri] != 1:
                continue
            u = single_unknown(ri)
            if (ri, u) in failed:
                continue
            sol = m.solve(ri, u)
            if sol is None:
                failed.add((ri, u))
                continue
            expr, mode, _safe = sol
            used.add(ri)
            uses = tuple(sorted((s.name for s in expr.free_symbols if s.name in var_rel
                                 and s.name != u), key=str)) if symbolic else ()
            assignments.append(Assignment(u, rels[ri].id, mode, expr, uses))
            learn(u)
        block = _find_loop(m, active, used, known, failed, implicit) if blocks else None
        if block is not None:
            ris, vs, sol_map = block
            loops.append(tuple(vs))
            groups.append(tuple(vs))
            for ri in ris:
                used.add(ri)
            for ri, v in zip(ris, vs, strict=True):
                expr = sol_map[v]
                uses = tuple(sorted((s.name for s in expr.free_symbols if s.name in var_rel
                                     and s.name not in vs), key=str))
                assignments.append(Assignment(v, rels[ri].id, "loop", expr, uses))
            for v in vs:
                learn(v)
            continue
        dyn = _find_dynamic(m, active, used, known) if integral and blocks else None
        if dyn is None:
            break
        ris, match, states, sol_map, rates = dyn
        name = f"obs{len(observers) + 1}"
        block_vars = tuple(match[ri] for ri in ris)
        ext = sorted({s.name for e in (*rates, *sol_map.values()) for s in e.free_symbols
                      if s.name in var_rel and s.name not in block_vars}, key=str)
        observers.append(Observer(name, tuple(states), tuple(rates),
                                  tuple(rels[ri].id for ri in ris), tuple(ext)))
        groups.append(block_vars)
        for ri in ris:
            used.add(ri)
        for ri in ris:
            v = match[ri]
            if v in states:
                assignments.append(Assignment(v, rels[ri].id, "observer", m.symbols[v],
                                              tuple(ext)))
            else:
                expr = sol_map[v]
                uses = tuple(sorted((s.name for s in expr.free_symbols if s.name in var_rel
                                     and s.name != v), key=str))
                assignments.append(Assignment(v, rels[ri].id, "observer", expr, uses))
        for v in block_vars:
            learn(v)
    pending = [ri for ri in active if ri not in used]
    _ = active_set
    return _Ranking(assignments, sorted(residuals), known, used, loops, pending, observers,
                    groups)


def _find_loop(
    m: _Model, active: Sequence[int], used: set[int], known: set[str],
    failed: set[tuple[int, str]], implicit: bool = False,
) -> tuple[list[int], list[str], dict[str, sympy.Expr]] | None:
    """Find and solve the smallest algebraic loop among the unused relations."""
    rels = m.relations
    cand = [ri for ri in active if ri not in used and ri not in m.rate_state]
    if len(cand) < 2:
        return None
    g = nx.Graph()
    var_nodes = set()
    for ri in cand:
        g.add_node(("r", ri))
        for u in rels[ri].unknowns:
            if u not in known and u in m.solvable[ri]:
                g.add_edge(("r", ri), ("v", u))
                var_nodes.add(("v", u))
    if not var_nodes:
        return None
    top = [("r", ri) for ri in cand]
    matching = nx.bipartite.hopcroft_karp_matching(g, top_nodes=top)
    match_r = {n[1]: matching[n][1] for n in top if n in matching}
    match_v = {v: r for r, v in match_r.items()}
    dg = nx.DiGraph()
    for ri in match_r:
        dg.add_node(ri)
    for ri in match_r:
        for u in rels[ri].unknowns:
            if u in known:
                continue
            rj = match_v.get(u)
            if rj is not None and rj != ri:
                dg.add_edge(rj, ri)
    comps = []
    cond = nx.condensation(dg)
    for c in cond.nodes:
        if cond.in_degree(c) != 0:
            continue
        members = sorted(cond.nodes[c]["members"])
        if len(members) < 2:
            continue
        vs = [match_r[ri] for ri in members]
        vset = set(vs)
        closed = all(u in known or u in vset for ri in members for u in rels[ri].unknowns)
        if closed:
            comps.append((len(members), members[0], members, vs))
    for _, _, members, vs in sorted(comps):
        sol = _solve_block(m, members, vs)
        if sol is None and implicit:
            sol = _tear_block(m, members, vs)
        if sol is not None:
            return members, vs, sol
    return None


def _total_derivative(expr: sympy.Expr, rates: Mapping[sympy.Symbol, sympy.Symbol],
                      consts: set[sympy.Symbol]) -> sympy.Expr:
    """d/dt of an expression by the chain rule; integrated states get rate symbols."""
    out = sympy.Integer(0)
    for s in sorted(expr.free_symbols, key=str):
        if s in consts:
            continue
        ds = sympy.diff(expr, s)
        if ds == 0:
            continue
        if s == T:
            out += ds
        elif s in rates:
            out += ds * rates[s]
        else:
            out += ds * D(s)
    return out


def _find_dynamic(
    m: _Model, active: Sequence[int], used: set[int], known: set[str],
) -> tuple[list[int], dict[int, str], list[str], dict[str, sympy.Expr],
           list[sympy.Expr]] | None:
    """Find the smallest closed block that an observer (an ODE in storage states) solves.

    A rate relation may be matched to its state (integral causality: the state is
    integrated) or to its rate variable (derivative causality inside the block, as a
    storage element rigidly tied to another).  With the integrated states given, the rest
    of the block is solved by propagation; derivatives of state expressions are expanded
    by the chain rule and the state rates solved for (an index-one implicit ODE).
    """
    import numpy as np
    from scipy.optimize import linear_sum_assignment

    rels = m.relations
    cand = [ri for ri in active if ri not in used]
    cols: dict[str, int] = {}
    edges: list[tuple[int, int, float]] = []
    for i, ri in enumerate(cand):
        for u in rels[ri].unknowns:
            if u in known:
                continue
            if ri in m.rate_state and u == m.rate_state[ri]:
                cost = 0.0  # integral causality: preferred inside an observer
            elif u in m.solvable[ri]:
                cost = 1.0
            else:
                continue
            edges.append((i, cols.setdefault(u, len(cols)), cost))
    if not cols or not cand:
        return None
    big = 1e6
    c = np.full((len(cand), len(cols)), big)
    for i, j, cost in edges:
        c[i, j] = cost
    ri_idx, cj_idx = linear_sum_assignment(c)
    names = list(cols)
    match_r = {cand[i]: names[j] for i, j in zip(ri_idx, cj_idx, strict=True)
               if c[i, j] < big}
    match_v = {v: r for r, v in match_r.items()}
    dg = nx.DiGraph()
    dg.add_nodes_from(match_r)
    for ri in match_r:
        for u in rels[ri].unknowns:
            if u in known:
                continue
            rj = match_v.get(u)
            if rj is not None and rj != ri:
                dg.add_edge(rj, ri)
    cond = nx.condensation(dg)
    comps = []
    for c in cond.nodes:
        if cond.in_degree(c) != 0:
            continue
        members = sorted(cond.nodes[c]["members"])
        if not any(ri in m.rate_state and match_r[ri] == m.rate_state[ri] for ri in members):
            continue
        vset = {match_r[ri] for ri in members}
        if all(u in known or u in vset for ri in members for u in rels[ri].unknowns):
            comps.append((len(members), members[0], members))
    params = {sympy.Symbol(p) for p in m.param_order}
    for _, _, members in sorted(comps):
        found = _observer_block(m, members, match_r, known, params)
        if found is not None:
            states, sol, rates = found
            return members, {ri: match_r[ri] for ri in members}, states, sol, rates
    return None


def _observer_block(m: _Model, members: list[int], match_r: Mapping[int, str],
                    known: set[str], params: set[sympy.Symbol]
                    ) -> tuple[list[str], dict[str, sympy.Expr], list[sympy.Expr]] | None:
    rels = m.relations
    int_rel = [ri for ri in members if ri in m.rate_state and match_r[ri] == m.rate_state[ri]]
    states = [m.rate_state[ri] for ri in int_rel]
    alg = [ri for ri in members if ri not in int_rel]
    others = [match_r[ri] for ri in alg]
    rate_sym = {m.symbols[st]: sympy.Dummy(f"rate_{st}") for st in states}
    consts = set(params) | {initial_symbol(v) for v in m.variables}
    sol: dict[str, sympy.Expr] = {}
    if alg:
        inner = _rank(m, subset=alg, integral=False, given=(*known, *states), blocks=True)
        if inner.residuals or inner.observers or any(v not in inner.known for v in others):
            return None
        for a in inner.assignments:
            expr = a.expr.xreplace({m.symbols[u]: sol[u] for u in a.uses if u in sol})
            ops = expr.atoms(D)
            if ops:
                expr = expr.xreplace({o: _total_derivative(o.args[0], rate_sym, consts)
                                      for o in ops})
            if expr.has(Int):
                return None
            sol[a.variable] = expr
    rates = []
    for ri in int_rel:
        st = m.symbols[m.rate_state[ri]]
        rate = (rels[ri].expr + D(st)).xreplace({m.symbols[v]: e for v, e in sol.items()})
        rates.append(rate)
    rs = list(rate_sym.values())
    if any(r.has(*rs) for r in (*rates, *sol.values())):
        eqs = [rs[k] - rates[k] for k in range(len(rs))]
        if any(sympy.diff(e, x).has(*rs) for e in eqs for x in rs):
            return None
        a_mat, b_vec = sympy.linear_eq_to_matrix(eqs, rs)
        n = len(rs)
        if _singular(a_mat):
            return None
        xsol = a_mat.LUsolve(b_vec)
        if n <= 4:
            xsol = xsol.applyfunc(sympy.cancel)
        rmap = {rs[k]: xsol[k] for k in range(n)}
        rates = [xsol[k] for k in range(n)]
        sol = {v: e.xreplace(rmap) for v, e in sol.items()}
    if any(r.has(D) for r in rates):
        # derivatives of known signals inside the dynamics: allowed (evaluated on data)
        pass
    return states, sol, rates


def _singular(a: sympy.Matrix) -> bool:
    """Whether a square symbolic matrix is singular (structurally or identically).

    Small matrices use the determinant; larger ones the rank at two random points of
    their symbols (an identically singular matrix is singular at every point, and a
    regular one at almost none), which avoids symbolic row reduction.
    """
    n = a.shape[0]
    if n <= 3:
        return bool(sympy.simplify(a.det()) == 0)
    import numpy as np

    syms = sorted(a.free_symbols, key=str)
    rng = np.random.default_rng(12345)
    for _ in range(2):
        point = {s: float(v) for s, v in zip(syms, rng.uniform(0.5, 2.0, len(syms)),
                                              strict=True)}
        try:
            num = np.array(a.xreplace(point).evalf(), dtype=float)
        except (TypeError, ValueError):
            return bool(a.rank() < n)
        if not np.all(np.isfinite(num)):
            continue
        if np.linalg.matrix_rank(num) == n:
            return False
    return True


def _solve_block(m: _Model, ris: list[int], vs: list[str]) -> dict[str, sympy.Expr] | None:
    rels = m.relations
    syms = [m.symbols[v] for v in vs]
    back: dict[sympy.Symbol, sympy.Expr] = {}
    eqs = []
    for ri in ris:
        e, b = _replace_ops(rels[ri].expr)
        # make dummy names unique across relations
        rep = {d: sympy.Dummy(d.name) for d in b}
        e = e.xreplace(rep)
        back.update({rep[d]: v for d, v in b.items()})
        eqs.append(e)
    linear = all(not sympy.diff(e, x).has(*syms) for e in eqs for x in syms)
    if linear:
        a, rhs = sympy.linear_eq_to_matrix(eqs, syms)
        n = len(syms)
        if _singular(a):
            return None
        sol = a.LUsolve(rhs)
        if n <= 6:
            sol = sol.applyfunc(sympy.cancel)
        out = {v: sol[i].xreplace(back) for i, v in enumerate(vs)}
        return out
    if len(syms) <= 3:
        try:
            sols = sympy.solve(eqs, syms, dict=True)
        except (NotImplementedError, TypeError, ValueError, AttributeError):
            sols = []
        if len(sols) == 1 and set(sols[0]) == set(syms):
            return {v: sols[0][s].xreplace(back) for v, s in zip(vs, syms, strict=True)}
    return None


def _tear_block(m: _Model, ris: list[int], vs: list[str]) -> dict[str, sympy.Expr] | None:
    """Solve a nonlinear loop by tearing: one variable is the implicit root of one law.

    For each relation ``rn`` of the block and each variable ``x`` it may compute, the
    other relations must give every other block variable explicitly from ``x``
    (propagation); ``rn`` with those substituted is then an equation in ``x`` alone,
    ``x = root(G)``.  The first tearing found is used (model order of the relations).
    """
    rels = m.relations
    block = set(vs)
    for rn in ris:
        for xv in sorted(m.solvable[rn] & block, key=m.variables.index):
            x = m.symbols[xv]
            sol: dict[str, sympy.Expr] = {xv: x}
            rest = block - {xv}
            others = [ri for ri in ris if ri != rn]
            progress = True
            while rest and progress:
                progress = False
                for ri in list(others):
                    left = [u for u in rels[ri].unknowns if u in rest]
                    if len(left) != 1:
                        continue
                    got = m.solve(ri, left[0])
                    if got is None or got[0].has(Int):
                        continue
                    sub = {m.symbols[v]: e for v, e in sol.items()}
                    expr = got[0].xreplace(sub)
                    if any(a.has(*(m.symbols[v] for v in block)) for a in expr.atoms(D)):
                        continue
                    sol[left[0]] = expr
                    rest.discard(left[0])
                    others.remove(ri)
                    progress = True
            if rest or others:
                continue
            g = rels[rn].expr.xreplace({m.symbols[v]: e for v, e in sol.items()})
            if g.has(D, Int) and any(a.has(x) for a in g.atoms(D, Int)):
                continue
            if x not in g.free_symbols or g.free_symbols & {m.symbols[v] for v in block - {xv}}:
                continue
            root = implicit_root(xv, g, x)
            return {v: e.xreplace({x: root}) for v, e in sol.items()}
    return None


# ----------------------------------------------------------------------------------
# Construction
# ----------------------------------------------------------------------------------


def _select_sensors(bg: BondGraph, sensors: Sequence[str | Sensor] | None) -> tuple[Sensor, ...]:
    if sensors is None:
        return tuple(s for s in bg.sensors.values() if s.diagnostic)
    out: list[Sensor] = []
    for item in sensors:
        if isinstance(item, Sensor):
            out.append(item)
        elif item in bg.sensors:
            out.append(bg.sensors[item])
        else:
            raise ElementError(
                f"model {bg.name!r}: no sensor {item!r} (sensors: "
                f"{', '.join(bg.sensors) or 'none'})")
    names = [s.name for s in out]
    dup = [n for n in names if names.count(n) > 1]
    if dup:
        raise ElementError(f"model {bg.name!r}: sensor {dup[0]!r} is given twice")
    return tuple(out)


def _fault_order(dbg: DiagnosticBondGraph) -> tuple[str, ...]:
    return (*dbg.parameters, *(u for u in dbg.known_inputs
                               if any(u in r.faults for r in dbg.relations)),
            *(s.name for s in dbg.sensors))


def _relation_sources(m: _Model, r: Relation, exclude: str | None) -> list[str]:
    out = []
    for s in sorted((x.name for x in r.expr.free_symbols), key=str):
        if s == exclude or s == "t":
            continue
        out.append(s)
    return out


def _storage_forms(m: _Model, ranking: _Ranking) -> dict[str, str]:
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


def _bicausal(bg: BondGraph, m: _Model, ranking: _Ranking) -> tuple[str, ...]:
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


def _arr_names(m: _Model, residuals: Sequence[int]) -> dict[str, str]:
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
    chosen = _select_sensors(bg, sensors)
    declared = [n for n, u in bg.inputs.items() if not u.known]
    unknown = [*declared, *(u for u in unknown_inputs if u not in declared)]
    m = _build_model(bg, chosen, unknown)
    return _make_dbg(bg, m, causality)


def _make_dbg(bg: BondGraph, m: _Model, causality: str) -> DiagnosticBondGraph:
    ranking = _rank(m, integral=causality == "mixed")
    mplus, mvars = _mplus(_incidence(m, range(len(m.relations))))
    unresolved = tuple(v for v in m.variables if v not in ranking.known
                       and any(v in r.unknowns for r in m.relations))
    incomplete = tuple(m.relations[ri].id for ri in ranking.pending if ri in mplus
                       and any(u not in ranking.known for u in m.relations[ri].unknowns))
    return DiagnosticBondGraph(
        name=bg.name,
        bg=bg,
        sensors=m.sensors,
        signal_sources=MappingProxyType(dict(m.signal_sources)),
        known_inputs=m.known_inputs,
        unknown_inputs=m.unknown_inputs,
        parameters=m.parameters,
        variables=tuple(v for v in m.variables if any(v in r.unknowns for r in m.relations)),
        relations=tuple(m.relations),
        assignments=tuple(ranking.assignments),
        residuals=MappingProxyType(_arr_names(m, ranking.residuals)),
        unresolved=unresolved,
        incomplete=incomplete,
        storage=MappingProxyType(_storage_forms(m, ranking)),
        bicausal=_bicausal(bg, m, ranking),
        algebraic_loops=tuple(ranking.loops),
        observers=tuple(ranking.observers),
        structural_redundancy=len(mplus) - len(mvars),
        causality=causality,
        _model=m,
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
