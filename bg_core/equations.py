"""State equations from a causal bond graph.

This module derives them (elimination of the assignment-form equations); the symbols
and value types (:mod:`bg_core._equation_types`), the assignment-form equations of each
element (:mod:`bg_core._bond_equations`) and the views of the result
(:mod:`bg_core._equation_views`) have their own modules, re-exported here.

Every bond carries an effort and a flow.  Given the causality, each of them is computed
by exactly one element (the one that imposes it), which gives one equation per bond
variable in *assignment form*.  The variables form a directed signal graph (computed
variable <- variables used); states, inputs, parameters and ``t`` are its leaves.  The
graph is condensed into strongly connected components and processed in topological
order: a single variable is substituted, a component of several variables is an
algebraic loop and is solved (linear loops symbolically).  Storage elements in
derivative causality contribute the time derivative of their co-energy variable; the
derivatives of states this brings in are solved for at the end.

References
----------
.. [1] D. C. Karnopp, D. L. Margolis, R. C. Rosenberg, *System Dynamics*, 5th ed.,
   Wiley 2012, ch. 5 (state equations from causal bond graphs).
.. [2] W. Borutzky, *Bond Graph Methodology*, Springer 2010, ch. 4 (derivative
   causality and algebraic loops).
"""


from __future__ import annotations

from collections.abc import Iterable, Mapping

import networkx as nx
import sympy

from bg_core._bond_equations import CausalEquations, causal_equations
from bg_core._equation_types import (
    AlgebraicLoop,
    StateEquations,
    T,
    derivative_symbol,
    effort_symbol,
    flow_symbol,
)
from bg_core._equation_views import linearize, to_latex
from bg_core.causality import CausalAssignment
from bg_core.elements import state_name
from bg_core.exceptions import StructuralError
from bg_core.graph import BondGraph
from bg_core.types import FIELD_KINDS, ElementKind, StorageForm

__all__ = [
    "AlgebraicLoop",
    "CausalEquations",
    "StateEquations",
    "T",
    "causal_equations",
    "derive_state_equations",
    "linearize",
    "to_latex",
    "effort_symbol",
    "flow_symbol",
    "derivative_symbol",
]


# ----------------------------------------------------------------------------------
# Elimination
# ----------------------------------------------------------------------------------


def _solve_loop(
    names: list[sympy.Symbol], exprs: list[sympy.Expr]
) -> tuple[dict[sympy.Symbol, sympy.Expr] | None, bool]:
    """Solve v_i = g_i(v) for v.  Returns (solution or None, linear)."""
    eqs = [v - g for v, g in zip(names, exprs, strict=True)]
    linear = True
    for eq in eqs:
        poly_ok = True
        for v in names:
            d = sympy.diff(eq, v)
            if any(d.has(w) for w in names):
                poly_ok = False
                break
        if not poly_ok:
            linear = False
            break
    if linear:
        a, b = sympy.linear_eq_to_matrix(eqs, names)
        if a.det() == 0 if a.shape[0] <= 3 else a.rank() < a.shape[0]:
            return None, True
        sol = a.LUsolve(b)
        if len(names) <= 6:
            sol = sol.applyfunc(sympy.cancel)
        return dict(zip(names, list(sol), strict=True)), True
    if len(names) <= 3:
        try:
            sols = sympy.solve(eqs, names, dict=True)
        except (NotImplementedError, TypeError, ValueError):
            sols = []
        if len(sols) == 1 and set(sols[0]) == set(names):
            return sols[0], False
    return None, False


class _Resolver:
    """Substitutes assignment equations in topological order of the signal graph."""

    def __init__(self, ceq: CausalEquations, owners: Mapping[sympy.Symbol, str],
                 input_exprs: Mapping[sympy.Symbol, sympy.Expr]) -> None:
        self.defs: dict[sympy.Symbol, sympy.Expr] = {}
        self.owner = dict(owners)
        for v, e, _ in ceq.assignments:
            self.defs[v] = e
        self.derivs = {v: e for v, e, _ in ceq.derivatives}
        self.deriv_owner = {v: el for v, _, el in ceq.derivatives}
        self.states = [x for x, _, _ in ceq.state_rates]
        self.state_set = set(self.states)
        self.input_exprs = input_exprs
        self.input_derivs: dict[sympy.Symbol, sympy.Expr] = {}
        self.resolved: dict[sympy.Symbol, sympy.Expr] = {}
        self.loops: list[AlgebraicLoop] = []

    def run(self) -> None:
        g = nx.DiGraph()
        nodes = {*self.defs, *self.derivs}
        g.add_nodes_from(nodes)
        deps: dict[sympy.Symbol, list[sympy.Symbol]] = {}
        for v in nodes:
            expr = self.defs[v] if v in self.defs else self.derivs[v]
            d = [s for s in expr.free_symbols if s in nodes]
            deps[v] = d
            g.add_edges_from((s, v) for s in d)
        cond = nx.condensation(g)
        order = nx.topological_sort(cond)
        members = cond.graph["mapping"]
        groups: dict[int, list[sympy.Symbol]] = {}
        for v, c in members.items():
            groups.setdefault(c, []).append(v)
        for c in order:
            vs = groups[c]
            if len(vs) == 1 and not g.has_edge(vs[0], vs[0]):
                self._single(vs[0], deps[vs[0]])
            else:
                self._loop(sorted(vs, key=str), deps)

    def _sub(self, expr: sympy.Expr, deps: Iterable[sympy.Symbol]) -> sympy.Expr:
        rep = {s: self.resolved[s] for s in deps if s in self.resolved}
        return expr.xreplace(rep) if rep else expr

    def _single(self, v: sympy.Symbol, deps: list[sympy.Symbol]) -> None:
        if v in self.defs:
            self.resolved[v] = self._sub(self.defs[v], deps)
        else:
            self.resolved[v] = self._time_derivative(
                self._sub(self.derivs[v], deps), self.deriv_owner[v])

    def _time_derivative(self, expr: sympy.Expr, element: str) -> sympy.Expr:
        free = expr.free_symbols
        if any(s.name.startswith("der(") for s in free):
            raise StructuralError(
                f"storage element {element!r} in derivative causality depends on another "
                "one in derivative causality (a second time derivative); this is not "
                "supported: give one of them integral causality"
            )
        out: sympy.Expr = sympy.diff(expr, T)
        for s in sorted(free, key=str):
            if s in self.state_set:
                out += sympy.diff(expr, s) * derivative_symbol(s.name)
            elif s in self.input_exprs:
                du = derivative_symbol(s.name)
                self.input_derivs[du] = sympy.diff(self.input_exprs[s], T)
                out += sympy.diff(expr, s) * du
        return out

    def _loop(self, vs: list[sympy.Symbol], deps: Mapping[sympy.Symbol, list[sympy.Symbol]]
              ) -> None:
        elements = tuple(sorted({self.owner.get(v, self.deriv_owner.get(v, "?")) for v in vs}))
        if any(v in self.derivs for v in vs):
            raise StructuralError(
                f"an algebraic loop through derivative-causality storage "
                f"({', '.join(elements)}) is not supported"
            )
        exprs = [self._sub(self.defs[v], deps[v]) for v in vs]
        sol, linear = _solve_loop(vs, exprs)
        self.loops.append(AlgebraicLoop(tuple(v.name for v in vs), elements, linear,
                                        sol is not None))
        if sol is None:
            for v, e in zip(vs, exprs, strict=True):
                self.resolved[v] = e  # left implicit: flagged in algebraic_loops
        else:
            for v in vs:
                self.resolved[v] = sol[v]


def derive_state_equations(
    bg: BondGraph, ca: CausalAssignment, *, simplify: bool = False
) -> StateEquations:
    """Derive explicit state equations (and outputs) from a causal bond graph.

    States are the energy variables of the storage elements in integral causality (``p``
    for I, ``q`` for C), named after their elements and ordered as the elements are in
    the model.  Storage elements in derivative causality are folded in by solving for
    the state derivatives they couple; linear algebraic loops are solved symbolically.

    Parameters
    ----------
    bg : BondGraph
        The validated bond graph.
    ca : CausalAssignment
        Its causality (integral preference for simulation).
    simplify : bool
        Apply ``sympy.cancel`` to every right-hand side (slow on large models).

    Returns
    -------
    StateEquations
        States, right-hand sides, outputs, bond variables, loops.

    Raises
    ------
    StructuralError
        On a second-order derivative chain or a non-invertible law.

    References
    ----------
    .. [1] Karnopp, Margolis, Rosenberg, *System Dynamics*, 5th ed., Wiley 2012, ch. 5.

    Examples
    --------
    >>> from bg_core.examples import load_example
    >>> from bg_core.causality import assign_causality
    >>> bg = load_example("series_rlc")
    >>> eqs = derive_state_equations(bg, assign_causality(bg))
    >>> eqs.equations()["q_C"]
    p_L/L
    """
    ceq = causal_equations(bg, ca)
    owners = {v: el for v, _, el in ceq.assignments}
    syms = bg.symbols()
    inputs = [syms[n] for n in bg.inputs]
    input_exprs = {syms[n]: inp.expr for n, inp in bg.inputs.items()}
    res = _Resolver(ceq, owners, input_exprs)
    res.run()
    states = [x for x, _, _ in ceq.state_rates]
    rhs = [res._sub(e, e.free_symbols) for _, e, _ in ceq.state_rates]
    # Derivative causality: rhs may contain der(x); solve the linear system for them.
    dsyms = {derivative_symbol(x.name): i for i, x in enumerate(states)}
    coupled = [i for i, r in enumerate(rhs) if any(s in dsyms for s in r.free_symbols)]
    xdot_sol: dict[sympy.Symbol, sympy.Expr] = {}
    if coupled:
        direct = {d: rhs[i] for d, i in dsyms.items() if i not in coupled}
        unknown = [derivative_symbol(states[i].name) for i in coupled]
        eqs = [unknown[k] - rhs[i].xreplace(direct) for k, i in enumerate(coupled)]
        a, b = sympy.linear_eq_to_matrix(eqs, unknown)
        if any(x.has(*unknown) for x in a):
            raise StructuralError("derivative-causality storage couples the state "
                                  "derivatives nonlinearly; this is not supported")
        sol = a.LUsolve(b)
        sol = sol.applyfunc(sympy.cancel) if len(unknown) <= 8 else sol
        xdot_sol = dict(direct)
        for k, i in enumerate(coupled):
            rhs[i] = sol[k]
            xdot_sol[unknown[k]] = sol[k]
    if simplify:
        rhs = [sympy.cancel(r) for r in rhs]

    def final(expr: sympy.Expr) -> sympy.Expr:
        expr = res._sub(expr, expr.free_symbols)
        if xdot_sol and any(s in xdot_sol for s in expr.free_symbols):
            expr = expr.xreplace(xdot_sol)
        return expr

    bonds = [b.name for b in bg.bonds]
    efforts = [final(effort_symbol(b)) for b in bonds]
    flows = [final(flow_symbol(b)) for b in bonds]
    out_names, out_units, out_exprs = [], [], []
    for s in bg.sensors.values():
        b = bg.bonds_of(s.at)[0]
        idx = bonds.index(b.name)
        out_exprs.append(efforts[idx] if s.kind is ElementKind.DE else flows[idx])
        out_names.append(s.name)
        out_units.append(s.unit)
    in_derivs = sorted(res.input_derivs, key=str)
    all_inputs = [*inputs, *in_derivs]
    all_input_exprs = [*(input_exprs[u] for u in inputs), *(res.input_derivs[d]
                                                            for d in in_derivs)]
    state_meta = {x: (el, unit) for x, el, unit in _state_info(bg, ca)}
    params = list(bg.parameters.values())
    return StateEquations(
        name=bg.name,
        states=tuple(states),
        state_elements=tuple(state_meta[x][0] for x in states),
        state_units=tuple(state_meta[x][1] for x in states),
        inputs=tuple(all_inputs),
        input_exprs=tuple(all_input_exprs),
        input_units=tuple([*(bg.inputs[u.name].unit for u in inputs),
                           *(None for _ in in_derivs)]),
        params=tuple(syms[p.name] for p in params),
        param_values=tuple(p.value for p in params),
        param_units=tuple(p.unit for p in params),
        rhs=sympy.ImmutableMatrix(len(rhs), 1, rhs),
        outputs=tuple(out_names),
        output_units=tuple(out_units),
        out=sympy.ImmutableMatrix(len(out_exprs), 1, out_exprs),
        bonds=tuple(bonds),
        efforts=sympy.ImmutableMatrix(len(efforts), 1, efforts),
        flows=sympy.ImmutableMatrix(len(flows), 1, flows),
        derivative_storage=ca.derivative,
        algebraic_loops=tuple(res.loops),
    )


def _state_info(bg: BondGraph, ca: CausalAssignment
                ) -> list[tuple[sympy.Symbol, str, str | None]]:
    out = []
    for name, el in bg.elements.items():
        if ca.storage.get(name) is StorageForm.INTEGRAL:
            if el.kind in FIELD_KINDS:
                for port in el.ports:
                    out.append((sympy.Symbol(state_name(name, el.kind, port)), name, el.unit))
            else:
                out.append((sympy.Symbol(state_name(name, el.kind)), name, el.unit))
    return out


