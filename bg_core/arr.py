"""Analytical redundancy relations (ARRs) from the diagnostic bond graph.

Each residual sink of the :class:`~bg_core.dbg.DiagnosticBondGraph` gives one ARR: its
relation, with every unknown variable replaced by the expression obtained by covering its
causal path backwards (the assignments of the diagnostic causality) until only known
signals remain: measurements, known inputs, parameters, and the initial values of storage
kept in integral causality.  Derivatives and integrals of measured signals are explicit
operators, :class:`~bg_core.dbg.D` and :class:`~bg_core.dbg.Int`, with the parameters
moved outside them, so ``La*D(i_a)`` reads as ``L_a di_a/dt``.

The *base* set has one ARR per residual sink: as many as the structural redundancy when
every unknown of the over-determined part can be eliminated.  The *extended* set has one
residual per minimal structurally over-determined (MSO) set, in mixed causality (integrals
allowed) or in derivative causality only; it isolates at least as well as the base set.

References
----------
.. [1] B. Ould Bouamama, A. K. Samantaray, M. Staroswiecki, G. Dauphin-Tanguy, ICBGM'03,
   2003 (ARRs by covering causal paths).
.. [2] A. K. Samantaray, K. Medjaher, B. Ould Bouamama, M. Staroswiecki, G. Dauphin-Tanguy,
   *Simulation Modelling Practice and Theory* 14 (2006) 237-262.
.. [3] E. Frisk, A. Bregon, J. Aslund, M. Krysander, B. Pulido, G. Biswas, "Diagnosability
   analysis considering causal interpretations for differential constraints", *IEEE Trans.
   SMC-A* 42(5) (2012) 1216-1229 (derivative, integral and mixed causality).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import sympy

from bg_core._arr_types import ARR, ARRSet, arr_latex
from bg_core._operators import D, Int, initial_symbol
from bg_core._ranking import Observer, Ranking, rank_relations, residual_support
from bg_core._relations import RelationModel
from bg_core._structural import isolating_mso_sets, mso_sets
from bg_core.dbg import (
    DiagnosticBondGraph,
    base_ranking,
    diagnostic_bond_graph,
    fault_order,
    relation_model,
)
from bg_core.elements import Sensor
from bg_core.exceptions import StructuralError
from bg_core.graph import BondGraph

__all__ = [
    "D",
    "Int",
    "ARR",
    "ARRSet",
    "derive_arrs",
    "extended_arrs",
    "arr_latex",
    "linear_operator",
]


# ----------------------------------------------------------------------------------
# Linear operators
# ----------------------------------------------------------------------------------


def _split_constant(term: sympy.Expr, consts: frozenset[sympy.Symbol]
                    ) -> tuple[sympy.Expr, sympy.Expr]:
    coeff, rest = [], []
    for f in sympy.Mul.make_args(term):
        if not f.has(D, Int) and f.free_symbols <= consts:
            coeff.append(f)
        else:
            rest.append(f)
    return sympy.Mul(*coeff), sympy.Mul(*rest)


def linear_operator(op: type[sympy.Function], arg: sympy.Expr,
                    constants: frozenset[sympy.Symbol],
                    rates: Mapping[sympy.Expr, sympy.Expr] | None = None) -> sympy.Expr:
    """Apply ``D`` or ``Int`` to an expression, using linearity.

    Constant factors (free of signals: parameters and initial values) are moved out,
    sums are split, ``D(constant) = 0``, ``Int(c) = c*Int(1)`` (``c`` times the time since
    the start of the record) and ``D(Int(x)) = x``.

    Parameters
    ----------
    op : type
        :class:`D` or :class:`Int`.
    arg : sympy.Expr
        The argument.
    constants : frozenset of sympy.Symbol
        Symbols that do not vary with time.
    rates : mapping, optional
        Known time derivatives of symbols (the rates of observer states): ``D(x)`` is
        replaced by ``rates[x]``.

    Returns
    -------
    sympy.Expr
        The result.

    Examples
    --------
    >>> a, x, y = sympy.symbols("a x y")
    >>> linear_operator(D, a*x + 3*y + a, frozenset({a}))
    a*D(x) + 3*D(y)
    """
    out: list[sympy.Expr] = []
    for term in sympy.Add.make_args(arg):
        coeff, rest = _split_constant(term, constants)
        if rest == 1:
            if op is Int:  # the integral from the start of the record, not c*t
                out.append(coeff * Int(sympy.Integer(1)))
            continue
        if isinstance(rest, sympy.Add):
            out.append(coeff * linear_operator(op, rest, constants, rates))
        elif op is D and isinstance(rest, Int):
            out.append(coeff * rest.args[0])
        elif op is D and rates and rest in rates:
            out.append(coeff * rates[rest])
        else:
            out.append(coeff * op(rest))
    return sympy.Add(*out)


def _relin(expr: sympy.Expr, consts: frozenset[sympy.Symbol],
           rates: Mapping[sympy.Expr, sympy.Expr] | None = None) -> sympy.Expr:
    """Re-apply the linearity of every D and Int in an expression (one bottom-up pass)."""
    cache: dict[sympy.Basic, sympy.Basic] = {}

    def rec(e: sympy.Basic) -> sympy.Basic:
        if e.is_Atom:
            return e
        hit = cache.get(e)
        if hit is not None:
            return hit
        args = e.args
        new = tuple(rec(a) for a in args)
        if isinstance(e, D | Int):
            out = linear_operator(type(e), new[0], consts, rates)
        elif new == args:
            out = e
        else:
            out = e.func(*new)
        cache[e] = out
        return out

    if not expr.has(D, Int):
        return expr
    return rec(expr)


def _subst(expr: sympy.Expr, sub: Mapping[sympy.Symbol, sympy.Expr],
           consts: frozenset[sympy.Symbol],
           rates: Mapping[sympy.Expr, sympy.Expr] | None = None) -> sympy.Expr:
    """Substitute resolved variables, applying D and Int to what they now contain."""
    if not sub:
        return expr
    rep: dict[sympy.Basic, sympy.Expr] = dict(sub)
    for o in expr.atoms(D, Int):
        inner = o.args[0]
        if inner.free_symbols & set(sub):
            rep[o] = linear_operator(type(o), _subst(inner, sub, consts, rates), consts,
                                     rates)
    return expr.xreplace(rep)


def _small(expr: sympy.Expr, limit: int) -> bool:
    """Whether the expression tree has at most ``limit`` nodes (stops counting early)."""
    for k, _ in enumerate(sympy.preorder_traversal(expr)):
        if k >= limit:
            return False
    return True


def _tidy(expr: sympy.Expr, consts: frozenset[sympy.Symbol], expand: bool,
          rates: Mapping[sympy.Expr, sympy.Expr] | None = None) -> sympy.Expr:
    if expand and _small(expr, 600):
        expr = _relin(sympy.expand(expr), consts, rates)
    return expr



# ----------------------------------------------------------------------------------
# Derivation
# ----------------------------------------------------------------------------------


def _resolve(m: RelationModel, ranking: Ranking, consts: frozenset[sympy.Symbol]
             ) -> tuple[dict[str, sympy.Expr], tuple[Observer, ...]]:
    """Every computed variable in known signals (observer states stay symbols)."""
    resolved: dict[str, sympy.Expr] = {}
    obs_of = {st: ob for ob in ranking.observers for st in ob.states}
    rmap: dict[sympy.Expr, sympy.Expr] = {}
    observers: list[Observer] = []
    for a in ranking.assignments:
        if a.mode == "observer" and a.variable in obs_of \
                and a.expr == m.symbols[a.variable]:
            ob = obs_of[a.variable]
            if a.variable == ob.states[0]:
                sub = {m.symbols[u]: resolved[u] for u in ob.uses if u in resolved}
                rates = tuple(_subst(r, sub, consts, rmap) for r in ob.rates)
                observers.append(Observer(ob.name, ob.states, rates, ob.relations, ob.uses))
                for st, r in zip(ob.states, rates, strict=True):
                    rmap[m.symbols[st]] = r
            resolved[a.variable] = m.symbols[a.variable]
            continue
        sub = {m.symbols[u]: resolved[u] for u in a.uses if u in resolved}
        resolved[a.variable] = _subst(a.expr, sub, consts, rmap)
    return resolved, tuple(observers)


def _make_arr(dbg: DiagnosticBondGraph, m: RelationModel, ranking: Ranking, ri: int, name: str,
              resolved: Mapping[str, sympy.Expr], consts: frozenset[sympy.Symbol],
              expand: bool, observers: Sequence[Observer] = (),
              order: tuple[str, ...] | None = None) -> ARR:
    rel = m.relations[ri]
    sub = {m.symbols[u]: resolved[u] for u in rel.unknowns if u in resolved}
    rmap = {m.symbols[st]: r for ob in observers for st, r in zip(ob.states, ob.rates,
                                                                   strict=True)}
    expr = _tidy(_subst(rel.expr, sub, consts, rmap), consts, expand, rmap)
    support, _ = residual_support(m, ranking, ri)
    free = {s.name for s in expr.free_symbols}
    sensor_names = [s.name for s in m.sensors]
    if order is None:
        order = fault_order(dbg)
    faults = {f for rj in support for f in m.relations[rj].faults}
    elements: list[str] = []
    for rj in sorted(support):
        o = m.relations[rj].owner
        if o not in elements:
            elements.append(o)
    used_obs = _observers_used(free, observers)
    obs_states = {st for ob in observers for st in ob.states}
    has_d = expr.has(D) or any(r.has(D) for ob in observers if ob.name in used_obs
                               for r in ob.rates)
    has_i = expr.has(Int) or bool(used_obs) or any(
        r.has(Int) for ob in observers if ob.name in used_obs for r in ob.rates)
    causality = ("mixed" if has_d and has_i else "derivative" if has_d
                 else "integral" if has_i else "algebraic")
    unknowns = tuple(v for v in m.variables if v in free and v not in obs_states)
    initial = {n for n in free if n.endswith("(0)")}
    for ob in observers:
        if ob.name in used_obs:
            initial |= {initial_symbol(st).name for st in ob.states}
            for r in ob.rates:
                initial |= {s.name for s in r.free_symbols if s.name.endswith("(0)")}
    present = set(free)
    for ob in observers:
        if ob.name in used_obs:
            for r in ob.rates:
                present |= {s.name for s in r.free_symbols}
    return ARR(
        name=name, expr=expr, source=rel.owner, relation=rel.id,
        sensors=tuple(s for s in sensor_names if s in free),
        inputs=tuple(u for u in m.known_inputs if u in free),
        parameters=tuple(p for p in m.param_order if p in free),
        faults=tuple(f for f in order if f in faults and f in present),
        structural_faults=tuple(f for f in order if f in faults),
        support=tuple(m.relations[rj].id for rj in sorted(support)),
        elements=tuple(elements),
        initial=tuple(sorted(initial)),
        causality=causality, unknowns=unknowns, observers=tuple(used_obs),
        derivative_order=max([_d_order(expr), *(_d_order(r) for ob in observers
                                                if ob.name in used_obs for r in ob.rates)]),
    )


def _d_order(expr: sympy.Expr) -> int:
    """Deepest nesting of D in an expression."""
    memo: dict[sympy.Basic, int] = {}

    def rec(e: sympy.Basic) -> int:
        if e.is_Atom:
            return 0
        if e in memo:
            return memo[e]
        inner = max((rec(a) for a in e.args), default=0)
        out = inner + 1 if isinstance(e, D) else inner
        memo[e] = out
        return out

    return rec(expr) if expr.has(D) else 0


def _observers_used(free: set[str], observers: Sequence[Observer]) -> list[str]:
    """Names of the observers an expression needs, with those their rates need."""
    by_state = {st: ob for ob in observers for st in ob.states}
    need: list[str] = []
    stack = [n for n in free if n in by_state]
    seen: set[str] = set()
    while stack:
        st = stack.pop()
        ob = by_state[st]
        if ob.name in seen:
            continue
        seen.add(ob.name)
        for r in ob.rates:
            stack.extend(s.name for s in r.free_symbols if s.name in by_state)
    for ob in observers:
        if ob.name in seen:
            need.append(ob.name)
    return need


def _constants(m: RelationModel) -> frozenset[sympy.Symbol]:
    consts = {sympy.Symbol(p) for p in m.param_order}
    consts |= {initial_symbol(v) for v in m.variables if m.var_kind.get(v) == "state"}
    return frozenset(consts)


def derive_arrs(
    model: BondGraph | DiagnosticBondGraph,
    *,
    sensors: Sequence[str | Sensor] | None = None,
    unknown_inputs: Sequence[str] = (),
    causality: str = "mixed",
    expand: bool = True,
) -> ARRSet:
    """Derive the ARRs of a model with its sensors (the base set).

    Parameters
    ----------
    model : BondGraph or DiagnosticBondGraph
        The model, or its diagnostic bond graph (then ``sensors``, ``unknown_inputs`` and
        ``causality`` must be left at their defaults).
    sensors : sequence of str or Sensor, optional
        Sensors to dualise (default: the model's diagnostic sensors).
    unknown_inputs : sequence of str
        Inputs unknown to the diagnoser.
    causality : str
        ``"mixed"`` (default: preferred derivative causality, integral causality only
        where the structure needs it) or ``"derivative"`` (never integrate).
    expand : bool
        Expand each ARR (when small) into a sum of terms.

    Returns
    -------
    ARRSet
        The ARRs, one per residual sink, in model order; incomplete candidates and
        unresolved variables are reported alongside.

    Raises
    ------
    ElementError, StructuralError
        As :func:`~bg_core.dbg.diagnostic_bond_graph`.

    References
    ----------
    .. [1] Ould Bouamama et al., ICBGM'03 (2003); Samantaray et al., SIMPAT 14 (2006).

    Examples
    --------
    >>> from bg_core.examples import load_example
    >>> arrs = derive_arrs(load_example("dc_motor"))
    >>> [(a.name, a.text()) for a in arrs]  # doctest: +NORMALIZE_WHITESPACE
    [('ARR_j_a', '-La*D(i_a) - Psi*w - Ra*i_a + U'),
     ('ARR_j_m', '-J*D(w) + Psi*i_a - TL - b*w')]
    """
    if isinstance(model, DiagnosticBondGraph):
        if sensors is not None or unknown_inputs or causality != "mixed":
            raise StructuralError(
                "derive_arrs: sensors, unknown_inputs and causality are fixed by the "
                "diagnostic bond graph; pass the bond graph instead to change them")
        dbg = model
    else:
        dbg = diagnostic_bond_graph(model, sensors=sensors, unknown_inputs=unknown_inputs,
                                    causality=causality)
    m = relation_model(dbg)
    ranking = base_ranking(dbg)
    consts = _constants(m)
    resolved, observers = _resolve(m, ranking, consts)
    order = fault_order(dbg)
    arrs = tuple(_make_arr(dbg, m, ranking, m.index[rid], name, resolved, consts, expand,
                           observers, order) for name, rid in dbg.residuals.items())
    incomplete = tuple(
        _make_arr(dbg, m, ranking, m.index[rid], f"incomplete_{m.relations[m.index[rid]].owner}",
                  resolved, consts, expand, observers, order) for rid in dbg.incomplete)
    used = {o for a in arrs for o in a.observers}
    return ARRSet(dbg.name, arrs, "base", dbg.causality, dbg.structural_redundancy,
                  incomplete, dbg.unresolved, 0, dbg,
                  tuple(o for o in observers if o.name in used))


def extended_arrs(
    model: BondGraph | DiagnosticBondGraph,
    *,
    sensors: Sequence[str | Sensor] | None = None,
    unknown_inputs: Sequence[str] = (),
    causality: str = "mixed",
    selection: str = "auto",
    max_sets: int = 2000,
    expand: bool = True,
) -> ARRSet:
    """The extended residual set: one residual per MSO set.

    Every minimal structurally over-determined relation set gives one residual, derived
    by the same propagation restricted to the set.  In ``"mixed"`` causality integrals of
    measured signals are allowed wherever needed; in ``"derivative"`` causality an MSO
    set whose residual would need an integral is skipped (counted in ``skipped``).

    All MSO sets are enumerated for small redundancies.  Their number grows
    combinatorially with the redundancy, so beyond that an *isolating* selection is made:
    for every pair of faults that the structure can tell apart, one MSO set that does so
    (a test selection in the sense of Frisk et al.), which reaches the same structural
    isolability with far fewer residuals.

    Parameters
    ----------
    model : BondGraph or DiagnosticBondGraph
        The model or its diagnostic bond graph.
    sensors : sequence of str or Sensor, optional
        Sensors (default: the model's diagnostic sensors).
    unknown_inputs : sequence of str
        Inputs unknown to the diagnoser.
    causality : str
        ``"mixed"`` (default) or ``"derivative"``.
    selection : str
        ``"all"`` (every MSO set), ``"isolating"`` (enough MSO sets for the structural
        isolability) or ``"auto"`` (all when the structural redundancy is at most 5).
    max_sets : int
        Largest number of MSO sets to enumerate.
    expand : bool
        Expand small residuals into sums of terms.

    Returns
    -------
    ARRSet
        ``kind="extended"``, residuals named ``MSO<k>_<owner>``.

    Raises
    ------
    StructuralError
        If there are more than ``max_sets`` MSO sets, or on a bad ``causality``.

    References
    ----------
    .. [1] Krysander, Aslund, Nyberg, *IEEE Trans. SMC-A* 38(1) (2008) 197-206.
    .. [2] Frisk et al., *IEEE Trans. SMC-A* 42(5) (2012) 1216-1229.

    Examples
    --------
    >>> from bg_core.examples import load_example
    >>> ext = extended_arrs(load_example("dc_motor"))
    >>> len(ext), ext.skipped
    (4, 0)
    """
    if causality not in ("mixed", "derivative"):
        raise StructuralError(f"causality must be 'mixed' or 'derivative', found {causality!r}")
    if selection not in ("auto", "all", "isolating"):
        raise StructuralError(
            f"selection must be 'auto', 'all' or 'isolating', found {selection!r}")
    if isinstance(model, DiagnosticBondGraph):
        dbg = model
        if sensors is not None or unknown_inputs:
            raise StructuralError("extended_arrs: sensors and unknown_inputs are fixed by the "
                                  "diagnostic bond graph; pass the bond graph to change them")
    else:
        dbg = diagnostic_bond_graph(model, sensors=sensors, unknown_inputs=unknown_inputs)
    m = relation_model(dbg)
    consts = _constants(m)
    if selection == "auto":
        selection = "all" if dbg.structural_redundancy <= 5 else "isolating"
    if selection == "all":
        found = mso_sets(m, max_sets)
    else:
        found = isolating_mso_sets(m, dbg.fault_relations_index())
    sets = sorted(found, key=lambda s: sorted(s))
    out: list[ARR] = []
    all_obs: list[Observer] = []
    skipped = 0
    integral = causality == "mixed"
    for k, s in enumerate(sets, start=1):
        ranking = rank_relations(m, subset=s, integral=integral, implicit=not integral)
        if len(ranking.residuals) != 1 or any(u not in ranking.known
                                              for ri in s for u in m.relations[ri].unknowns):
            skipped += 1
            continue
        arr, obs = _set_arr(dbg, m, ranking, ranking.residuals[0], f"MSO{k}", consts, expand)
        out.append(arr)
        all_obs.extend(obs)
    if causality == "derivative":
        # Some fault pairs are told apart in derivative causality only by residuals of
        # larger (non-minimal) sets: add one residual per such pair, derived with the
        # relations of the fault to decouple removed.
        extra, obs = _decoupling_arrs(dbg, m, out, consts, expand)
        out.extend(extra)
        all_obs.extend(obs)
    return ARRSet(dbg.name, tuple(out), "extended", causality, dbg.structural_redundancy,
                  (), dbg.unresolved, skipped, dbg, tuple(all_obs))


def _set_arr(dbg: DiagnosticBondGraph, m: RelationModel, ranking: Ranking, ri: int, prefix: str,
             consts: frozenset[sympy.Symbol], expand: bool) -> tuple[ARR, list[Observer]]:
    resolved, observers = _resolve(m, ranking, consts)
    # observers of different sets are different objects: name them per set
    ren = {o.name: f"{o.name}_{prefix.lower()}" for o in observers}
    observers = tuple(Observer(ren[o.name], o.states, o.rates, o.relations, o.uses)
                      for o in observers)
    name = f"{prefix}_{m.relations[ri].owner}"
    arr = _make_arr(dbg, m, ranking, ri, name, resolved, consts, expand, observers)
    return arr, [o for o in observers if o.name in arr.observers]


def _decoupling_arrs(dbg: DiagnosticBondGraph, m: RelationModel, have: Sequence[ARR],
                     consts: frozenset[sympy.Symbol], expand: bool
                     ) -> tuple[list[ARR], list[Observer]]:
    faults = dbg.fault_relations_index()
    sig = [set(a.faults) for a in have]

    def separated(fi: str, fj: str | None) -> bool:
        return any(fi in s and (fj is None or fj not in s) for s in sig)

    out: list[ARR] = []
    obs: list[Observer] = []
    allrel = set(range(len(m.relations)))
    k = 0
    for fj in (None, *faults):
        need = [fi for fi in faults if fi != fj and not separated(fi, fj)]
        if not need:
            continue
        subset = allrel - (set(faults[fj]) if fj is not None else set())
        ranking = rank_relations(m, subset=subset, integral=False, implicit=True)
        for ri in ranking.residuals:
            support, _ = residual_support(m, ranking, ri)
            fs = {f for rj in support for f in m.relations[rj].faults}
            if not any(fi in fs for fi in need if not separated(fi, fj)):
                continue
            k += 1
            arr, o = _set_arr(dbg, m, ranking, ri, f"DEC{k}", consts, expand)
            out.append(arr)
            obs.extend(o)
            sig.append(set(arr.faults))
    return out, obs
