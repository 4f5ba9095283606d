"""Diagnostic causality on a relation model: ranking by propagation, loop and observer solvers.

*Diagnostic causality* is assigned by propagating what is known, as SCAP propagates
strokes from the sources: the sensors and the known sources come first; constitutive laws
follow, storage elements in **derivative** causality where their co-energy variable is
known (``e = D(p)`` once ``p = I f`` is known); junction balances compute the one variable
they still lack; a storage element whose input is known but whose output is not derivable
otherwise is kept in **integral** causality (``p = p(0) + Int(e)``).  When propagation
stops, the smallest closed algebraic loop is solved jointly (linear, or small and uniquely
solvable), or torn (one variable the :func:`~bg_core._operators.implicit_root` of its law);
a block that feeds back on storage states becomes an :class:`Observer`, integrated
numerically.  A relation whose every variable is known when it is reached is a *residual
sink*.

This layer sits on :mod:`bg_core._relations` and below :mod:`bg_core.dbg`;
:class:`Assignment` and :class:`Observer` are re-exported by :mod:`bg_core.dbg`.

References
----------
.. [1] A. K. Samantaray, K. Medjaher, B. Ould Bouamama, M. Staroswiecki, G. Dauphin-Tanguy,
   "Diagnostic bond graphs for online fault detection and isolation", *Simulation
   Modelling Practice and Theory* 14 (2006) 237-262.
.. [2] B. Ould Bouamama, A. K. Samantaray, M. Staroswiecki, G. Dauphin-Tanguy,
   "Derivation of constraint relations from bond graph models for fault detection and
   isolation", ICBGM'03, Simulation Series 35(2), 2003.
.. [3] D. C. Karnopp, D. L. Margolis, R. C. Rosenberg, *System Dynamics: Modeling,
   Simulation, and Control of Mechatronic Systems*, Wiley (sequential causality
   assignment, SCAP).
"""

from __future__ import annotations

import heapq
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

import networkx as nx
import sympy

from bg_core._operators import D, Int, T, implicit_root
from bg_core._relations import (
    PRIORITY_INTEGRAL,
    PRIORITY_SENSED_BALANCE,
    PRIORITY_UNSAFE,
    RelationModel,
    replace_operators,
)

__all__ = ["Assignment", "Observer", "Ranking", "rank_relations", "residual_support"]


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



@dataclass
class Ranking:
    """The diagnostic causality found by :func:`rank_relations` on a relation model.

    Parameters
    ----------
    assignments : list of Assignment
        The steps, in the order the variables were computed.
    residuals : list of int
        Positions of the residual-sink relations, sorted.
    known : set of str
        Variables computed.
    used : set of int
        Positions of the relations used (to compute a variable or as residual sinks).
    loops : list of tuple of str
        Variables of each algebraic loop solved jointly.
    pending : list of int
        Positions of the relations not used, in model order.
    observers : list of Observer
        Blocks kept as numerically integrated storage states.
    groups : list of tuple of str
        Variables of each jointly computed block (loops and observers), in order.
    """

    assignments: list[Assignment]
    residuals: list[int]
    known: set[str]
    used: set[int]
    loops: list[tuple[str, ...]]
    pending: list[int]
    observers: list[Observer]
    groups: list[tuple[str, ...]]
    _by_var: dict[str, Assignment] | None = field(default=None, repr=False, compare=False)
    _group_of: dict[str, tuple[str, ...]] | None = field(default=None, repr=False,
                                                         compare=False)

    def assignment_of(self) -> dict[str, Assignment]:
        """The assignment that computes each variable (built once, read-only).

        Returns
        -------
        dict
            Variable name to its :class:`Assignment`.
        """
        if self._by_var is None:
            self._by_var = {a.variable: a for a in self.assignments}
        return self._by_var

    def group_of(self) -> dict[str, tuple[str, ...]]:
        """The jointly computed block (loop or observer) of each variable in one.

        Returns
        -------
        dict
            Variable name to the variables of its block (the last block that has it).
        """
        if self._group_of is None:
            self._group_of = {v: lp for lp in self.groups for v in lp}
        return self._group_of


def rank_relations(
    m: RelationModel,
    subset: Iterable[int] | None = None,
    *,
    integral: bool = True,
    symbolic: bool = True,
    given: Iterable[str] = (),
    blocks: bool = True,
    implicit: bool = False,
) -> Ranking:
    """Propagate known variables through the relations (see the module docstring).

    With ``implicit``, an algebraic loop that has no closed-form solution is torn: one
    variable of a nonlinear law becomes an :func:`implicit_root` of that law, the others
    follow from it explicitly.

    Parameters
    ----------
    m : RelationModel
        The relation model.
    subset : iterable of int, optional
        Positions of the relations to use (default: all).
    integral : bool
        Allow integral causality and observers (mixed causality); False for derivative
        causality only.
    symbolic : bool
        Record the variables each assignment uses.
    given : iterable of str
        Variables known from the start.
    blocks : bool
        Solve algebraic loops and observer blocks when propagation stops.
    implicit : bool
        Tear loops without a closed-form solution.

    Returns
    -------
    Ranking
        Assignments, residual sinks, loops, observers and what was left.

    References
    ----------
    .. [1] Samantaray et al., *Simulation Modelling Practice and Theory* 14 (2006) 237-262.

    Examples
    --------
    >>> from bg_core._relations import build_relation_model, select_sensors
    >>> from bg_core.examples import load_example
    >>> bg = load_example("dc_motor")
    >>> m = build_relation_model(bg, select_sensors(bg, None), ())
    >>> [m.relations[ri].id for ri in rank_relations(m).residuals]
    ['j_a:balance', 'j_m:balance']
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
            prio = PRIORITY_SENSED_BALANCE
        if ri in m.rate_state and m.rate_state[ri] == u:
            if not integral:
                return
            prio = PRIORITY_INTEGRAL
        else:
            sol = m.solve(ri, u)
            if sol is None:
                return
            if not sol[2]:
                prio = PRIORITY_UNSAFE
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
    return Ranking(assignments, sorted(residuals), known, used, loops, pending, observers,
                    groups)


def _find_loop(
    m: RelationModel, active: Sequence[int], used: set[int], known: set[str],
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
                      consts: frozenset[sympy.Symbol]) -> sympy.Expr:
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
    m: RelationModel, active: Sequence[int], used: set[int], known: set[str],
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
    for _, _, members in sorted(comps):
        found = _observer_block(m, members, match_r, known)
        if found is not None:
            states, sol, rates = found
            return members, {ri: match_r[ri] for ri in members}, states, sol, rates
    return None


def _observer_block(m: RelationModel, members: list[int], match_r: Mapping[int, str],
                    known: set[str]
                    ) -> tuple[list[str], dict[str, sympy.Expr], list[sympy.Expr]] | None:
    rels = m.relations
    int_rel = [ri for ri in members if ri in m.rate_state and match_r[ri] == m.rate_state[ri]]
    states = [m.rate_state[ri] for ri in int_rel]
    alg = [ri for ri in members if ri not in int_rel]
    others = [match_r[ri] for ri in alg]
    rate_sym = {m.symbols[st]: sympy.Dummy(f"rate_{st}") for st in states}
    consts = m.constant_symbols
    sol: dict[str, sympy.Expr] = {}
    if alg:
        inner = rank_relations(m, subset=alg, integral=False, given=(*known, *states), blocks=True)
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


def _solve_block(m: RelationModel, ris: list[int], vs: list[str]) -> dict[str, sympy.Expr] | None:
    rels = m.relations
    syms = [m.symbols[v] for v in vs]
    back: dict[sympy.Symbol, sympy.Expr] = {}
    eqs = []
    for ri in ris:
        e, b = replace_operators(rels[ri].expr)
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


def _tear_block(m: RelationModel, ris: list[int], vs: list[str]) -> dict[str, sympy.Expr] | None:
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




def residual_support(m: RelationModel, ranking: Ranking, ri: int) -> tuple[set[int], set[str]]:
    """The relations and variables a residual sink depends on through a ranking.

    Covers the causal paths backwards from relation ``ri``: each computed variable it
    uses brings the relation that computed it (with the whole block of a loop or an
    observer), until only known signals remain.

    Parameters
    ----------
    m : RelationModel
        The relation model.
    ranking : Ranking
        A ranking of ``m``.
    ri : int
        Position of the residual-sink relation.

    Returns
    -------
    tuple
        The positions of the relations in the support (``ri`` included) and the
        variables they compute.
    """
    by_var = ranking.assignment_of()
    loop_of = ranking.group_of()
    seen_r = {ri}
    seen_v: set[str] = set()
    stack = [u for u in m.relations[ri].unknowns]
    while stack:
        v = stack.pop()
        if v in seen_v or v not in by_var:
            continue
        seen_v.add(v)
        group = loop_of.get(v, (v,))
        for w in group:
            a = by_var[w]
            rj = m.index[a.relation]
            if rj not in seen_r:
                seen_r.add(rj)
                stack.extend(m.relations[rj].unknowns)
            seen_v.add(w)
    return seen_r, seen_v

