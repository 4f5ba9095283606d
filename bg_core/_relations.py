"""The relation model of a bond graph with sensors: its relations and unknown variables.

A bond graph with sensors is turned into a set of *relations* (one per constitutive law,
junction balance, source and sensor) over unknown bond variables and the energy
variables of the storage elements.  Efforts on a 0-junction and flows on a 1-junction are
one variable (``e[j]``, ``f[j]``); the others are named by bond (``e[b3]``, ``f[b3]``).
Each storage element has its constitutive relation (``p = I f``, ``q = C e``) and its
differential relation (``D(p) = e``, ``D(q) = f``), as in the structural models of the
Fault Diagnosis Toolbox.

This is the lowest layer of the diagnosis core: :mod:`bg_core._ranking` assigns the
diagnostic causality on a :class:`RelationModel`, :mod:`bg_core._structural` analyses its
structure, and :mod:`bg_core.dbg` assembles the diagnostic bond graph from both.
:class:`Relation` is re-exported by :mod:`bg_core.dbg`.

References
----------
.. [1] A. K. Samantaray, K. Medjaher, B. Ould Bouamama, M. Staroswiecki, G. Dauphin-Tanguy,
   "Diagnostic bond graphs for online fault detection and isolation", *Simulation
   Modelling Practice and Theory* 14 (2006) 237-262.
.. [2] E. Frisk, M. Krysander, D. Jung, "A toolbox for analysis and design of model based
   diagnosis systems for large scale models", IFAC World Congress 2017 (the Fault
   Diagnosis Toolbox).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import sympy

from bg_core._operators import D, Int, initial_symbol
from bg_core.elements import LAW_SYMBOLS, Sensor, state_name
from bg_core.exceptions import ElementError, StructuralError
from bg_core.graph import Bond, BondGraph
from bg_core.types import FIELD_KINDS, JUNCTION_KINDS, ElementKind

__all__ = [
    "Relation",
    "RelationModel",
    "build_relation_model",
    "select_sensors",
    "replace_operators",
    "PRIORITY_SENSOR",
    "PRIORITY_SOURCE",
    "PRIORITY_LAW",
    "PRIORITY_BALANCE",
    "PRIORITY_SENSED_BALANCE",
    "PRIORITY_INTEGRAL",
    "PRIORITY_UNSAFE",
]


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



@dataclass(eq=False)
class RelationModel:
    """The relations of one bond graph and sensor set, indexed for propagation.

    Built by :func:`build_relation_model`; the ranking (:func:`bg_core._ranking.rank`) and
    the structural analysis (:mod:`bg_core._structural`) read it, and :meth:`solve` caches
    the solution of each relation for each variable, so the model is mutable and shared
    by every ranking of one diagnostic bond graph (equality is by identity).

    Parameters
    ----------
    relations : list of Relation
        Every relation, in model order.
    index : dict
        Relation identifier to position in ``relations``.
    var_kind : dict
        Variable to ``effort``, ``flow``, ``state`` or ``input``.
    variables : list of str
        Unknown variables in model order (bond variables, states, unknown inputs).
    known : set of str
        Known signals (parameters, known inputs, sensors, ``t``).
    symbols : dict
        Variable name to its sympy symbol.
    rate_state : dict
        Rate relation position to the storage state it differentiates.
    priority : list of int
        Priority of each relation (the ``PRIORITY_*`` constants; smaller first).
    solvable : list of frozenset of str
        The variables each relation may compute (its own element's ports and states).
    sensed_by : dict
        Junction balance position to the positions of the sensor relations on it.
    bond_vars : dict
        Bond name to its (effort, flow) variable names.
    class_junctions : dict
        Junction variable to the junctions that share it.
    var_owner : dict
        Variable to the owners of the relations it appears in.
    storage_elements : dict
        Storage element to its state variables.
    signal_sources : dict
        Sensor name to ``"SSe"`` or ``"SSf"``.
    sensors : tuple of Sensor
        The dualised detectors.
    known_inputs, unknown_inputs : tuple of str
        Inputs known to the diagnoser, and inputs treated as unknown variables.
    parameters : tuple of str
        Parameters that appear in some relation.
    param_order, input_order : tuple of str
        Every parameter and every input of the bond graph, in model order.
    """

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
    _param_symbols: frozenset[sympy.Symbol] | None = None
    _constant_symbols: frozenset[sympy.Symbol] | None = None

    @property
    def param_symbols(self) -> frozenset[sympy.Symbol]:
        """The symbols of ``param_order`` (built once: every relation solve reads them)."""
        if self._param_symbols is None:
            self._param_symbols = frozenset(sympy.Symbol(p) for p in self.param_order)
        return self._param_symbols

    @property
    def constant_symbols(self) -> frozenset[sympy.Symbol]:
        """The parameter symbols and the initial value ``x(0)`` of every variable."""
        if self._constant_symbols is None:
            self._constant_symbols = self.param_symbols | {
                initial_symbol(v) for v in self.variables}
        return self._constant_symbols

    def solve(self, ri: int, var: str) -> tuple[sympy.Expr, str, bool] | None:
        """Solve relation ``ri`` for ``var`` (cached).

        Parameters
        ----------
        ri : int
            Relation position.
        var : str
            The variable to compute.

        Returns
        -------
        tuple or None
            ``(expression, mode, safe)``: the value of ``var``, ``"algebraic"``,
            ``"derivative"`` or ``"integral"``, and whether the solution never divides
            by a signal; None if the relation cannot compute ``var``.
        """
        key = (ri, var)
        if key not in self._solutions:
            self._solutions[key] = _solve_relation(self, ri, var)
        return self._solutions[key]


# Priority of the step that computes a variable (smaller first).  The balance of a
# junction that carries a detector comes after the others, so that it tends to be left
# over as the residual sink (the junction form of the ARRs).
# A solution that divides by a signal (a modulated modulus, a measured current) or inverts
# a nonlinear law can be singular on data, so it comes last, after integration.
#: Priority of a sensor relation (the measured variable is known first).
PRIORITY_SENSOR = 0
#: Priority of a source relation.
PRIORITY_SOURCE = 1
#: Priority of a constitutive law, storage or two-port relation.
PRIORITY_LAW = 2
#: Priority of a junction balance.
PRIORITY_BALANCE = 3
#: Priority of the balance of a junction that carries a detector.
PRIORITY_SENSED_BALANCE = 4
#: Priority of a rate relation used in integral causality.
PRIORITY_INTEGRAL = 5
#: Priority of a solution that may be singular on data (divides by a signal).
PRIORITY_UNSAFE = 6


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


def build_relation_model(
    bg: BondGraph,
    sensors: Sequence[Sensor],
    unknown_inputs: Sequence[str],
) -> RelationModel:
    """Build the relation model of a bond graph with sensors.

    Parameters
    ----------
    bg : BondGraph
        The model (validated here).
    sensors : sequence of Sensor
        The detectors to dualise, in order (see :func:`select_sensors`).
    unknown_inputs : sequence of str
        Inputs the diagnoser does not know; they become unknown variables.

    Returns
    -------
    RelationModel
        One relation per source, law, storage, rate, two-port port, junction and sensor.

    Raises
    ------
    ElementError
        On an unknown input, or a sensor on an unknown element or in a place it cannot
        measure.
    StructuralError
        On a name clash between a sensor, a state, a parameter or an input, or an
        expression using an unknown name.

    References
    ----------
    .. [1] Samantaray et al., *Simulation Modelling Practice and Theory* 14 (2006) 237-262.

    Examples
    --------
    >>> from bg_core.examples import load_example
    >>> bg = load_example("dc_motor")
    >>> m = build_relation_model(bg, select_sensors(bg, None), ())
    >>> m.relations[m.index["j_a:balance"]].role
    'balance'
    """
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
            add(name, "source", eff(b) - el.exprs["effort"], PRIORITY_SOURCE)
        elif k in (ElementKind.SF, ElementKind.MSF):
            (b,) = bonds
            add(name, "source", flo(b) - el.exprs["flow"], PRIORITY_SOURCE)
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
            add(name, "law", expr, PRIORITY_LAW)
        elif k is ElementKind.C:
            (b,) = bonds
            s = _flow_sign(b, name)
            q = sym(storage_elements[name][0])
            e, f = eff(b), flo(b)
            if el.law is None:
                add(name, "storage", q - el.exprs["c"] * e, PRIORITY_LAW)
            else:
                add(name, "storage", e - el.law.expr.xreplace({LAW_SYMBOLS["q"]: q}), PRIORITY_LAW)
            add(name, "rate", s * f - D(q), PRIORITY_LAW, state=q.name)
        elif k is ElementKind.I:
            (b,) = bonds
            s = _flow_sign(b, name)
            p = sym(storage_elements[name][0])
            e, f = eff(b), flo(b)
            if el.law is None:
                add(name, "storage", p - el.exprs["i"] * s * f, PRIORITY_LAW)
            else:
                add(name, "storage", s * f - el.law.expr.xreplace({LAW_SYMBOLS["p"]: p}),
                    PRIORITY_LAW)
            add(name, "rate", e - D(p), PRIORITY_LAW, state=p.name)
        elif k in FIELD_KINDS:
            fb = [bg.port_bond(name, port) for port in el.ports]
            m = sympy.Matrix(el.matrix)
            fst = [sym(x) for x in storage_elements[name]]
            signs = [_flow_sign(b, name) for b in fb]
            if k is ElementKind.IF:
                fin = sympy.Matrix([signs[j] * flo(b) for j, b in enumerate(fb)])
                pv = m * fin
                for j, port in enumerate(el.ports):
                    add(name, f"storage.{port}", fst[j] - pv[j], PRIORITY_LAW)
                    add(name, f"rate.{port}", eff(fb[j]) - D(fst[j]), PRIORITY_LAW,
                        state=fst[j].name)
            else:
                qv = m * sympy.Matrix([eff(b) for b in fb])
                for j, port in enumerate(el.ports):
                    add(name, f"storage.{port}", fst[j] - qv[j], PRIORITY_LAW)
                    add(name, f"rate.{port}", signs[j] * flo(fb[j]) - D(fst[j]), PRIORITY_LAW,
                        state=fst[j].name)
        elif k in JUNCTION_KINDS:
            if k is ElementKind.ZERO:
                terms = [_flow_sign(b, name) * flo(b) for b in bonds]
            else:
                terms = [_flow_sign(b, name) * eff(b) for b in bonds]
            add(name, "balance", sympy.Add(*terms), PRIORITY_BALANCE)
        elif k in (ElementKind.TF, ElementKind.MTF, ElementKind.GY, ElementKind.MGY):
            b1 = bg.port_bond(name, "1")
            b2 = bg.port_bond(name, "2")
            t1 = 1 if b1.head.element == name else -1
            t2 = 1 if b2.tail.element == name else -1
            if k in (ElementKind.TF, ElementKind.MTF):
                n = el.exprs["n"]
                add(name, "effort", eff(b1) - n * eff(b2), PRIORITY_LAW)
                add(name, "flow", flo(b2) - t1 * t2 * n * flo(b1), PRIORITY_LAW)
            else:
                r = el.exprs["r"]
                add(name, "port1", eff(b1) - r * t2 * flo(b2), PRIORITY_LAW)
                add(name, "port2", eff(b2) - r * t1 * flo(b1), PRIORITY_LAW)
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
        add(sn.name, "sensor", sym(sn.name) - var, PRIORITY_SENSOR, sensor=sn.name, ports=[var])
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
    faulted = {f for r in relations for f in r.faults}
    return RelationModel(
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
        parameters=tuple(p for p in params if p in faulted),
        param_order=params,
        input_order=inputs,
    )


def replace_operators(expr: sympy.Expr) -> tuple[sympy.Expr, dict[sympy.Symbol, sympy.Expr]]:
    """Replace ``D(...)`` and ``Int(...)`` atoms by fresh symbols.

    Parameters
    ----------
    expr : sympy.Expr
        The expression.

    Returns
    -------
    tuple
        The expression with each operator atom replaced by a :class:`sympy.Dummy`, and
        the map from those dummies back to the atoms.
    """
    atoms = sorted(expr.atoms(D, Int), key=sympy.default_sort_key)
    if not atoms:
        return expr, {}
    rep = {a: sympy.Dummy(f"op{i}") for i, a in enumerate(atoms)}
    return expr.xreplace(rep), {v: k for k, v in rep.items()}


def _linear_coeff(term: sympy.Expr, v: sympy.Symbol) -> sympy.Expr:
    """``d term / d v``; a product with ``v`` as a single plain factor is read directly."""
    if term == v:
        return sympy.Integer(1)
    if term.is_Mul:
        others = [a for a in term.args if a != v]
        if len(others) == len(term.args) - 1 and all(v not in a.free_symbols for a in others):
            return sympy.Mul(*others)
    return sympy.diff(term, v)


def _solve_relation(m: RelationModel, ri: int, var: str) -> tuple[sympy.Expr, str, bool] | None:
    rel = m.relations[ri]
    if var not in m.solvable[ri]:
        return None
    v = m.symbols[var]
    if ri in m.rate_state and m.rate_state[ri] == var:
        # D(x) = rate  ->  x = x(0) + Int(rate)
        rate = rel.expr + D(v)
        return initial_symbol(var) + Int(rate), "integral", True
    expr, back = replace_operators(rel.expr)
    if v not in expr.free_symbols:
        return None  # the variable only appears under an operator
    sol: sympy.Expr | None = None
    # only the terms of a sum that contain v contribute to its derivative: a junction
    # balance of many bonds is differentiated term by term (the same canonical sum)
    coeff = (sympy.Add(*(_linear_coeff(t, v) for t in expr.args if v in t.free_symbols))
             if expr.is_Add else _linear_coeff(expr, v))
    safe = False
    if v not in coeff.free_symbols and coeff != 0:
        rest = expr.xreplace({v: sympy.Integer(0)})
        sol = -rest / coeff
        safe = coeff.free_symbols <= m.param_symbols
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




def select_sensors(bg: BondGraph, sensors: Sequence[str | Sensor] | None) -> tuple[Sensor, ...]:
    """The sensors a diagnostic bond graph dualises.

    Parameters
    ----------
    bg : BondGraph
        The model.
    sensors : sequence of str or Sensor, or None
        Names of the model's sensors, or extra :class:`Sensor` objects; None for every
        diagnostic sensor of the model.

    Returns
    -------
    tuple of Sensor
        The sensors, in the order given.

    Raises
    ------
    ElementError
        On an unknown sensor name or a sensor given twice.
    """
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

