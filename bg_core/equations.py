"""State equations from a causal bond graph.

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
from dataclasses import dataclass

import networkx as nx
import sympy

from bg_core.causality import CausalAssignment
from bg_core.elements import LAW_SYMBOLS, Element, state_name
from bg_core.exceptions import StructuralError
from bg_core.graph import Bond, BondGraph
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

#: The time symbol of every model.
T = sympy.Symbol("t")


def effort_symbol(bond: str) -> sympy.Symbol:
    """The symbol of a bond's effort.

    Parameters
    ----------
    bond : str
        Bond name.

    Returns
    -------
    sympy.Symbol
        ``e[<bond>]``.
    """
    return sympy.Symbol(f"e[{bond}]")


def flow_symbol(bond: str) -> sympy.Symbol:
    """The symbol of a bond's flow.

    Parameters
    ----------
    bond : str
        Bond name.

    Returns
    -------
    sympy.Symbol
        ``f[<bond>]``.
    """
    return sympy.Symbol(f"f[{bond}]")


def derivative_symbol(name: str) -> sympy.Symbol:
    """The symbol standing for the time derivative of a state or input.

    Parameters
    ----------
    name : str
        State or input name.

    Returns
    -------
    sympy.Symbol
        ``der(<name>)``.
    """
    return sympy.Symbol(f"der({name})")


@dataclass(frozen=True, slots=True)
class AlgebraicLoop:
    """An algebraic loop: bond variables that depend on each other with no state between.

    Parameters
    ----------
    variables : tuple of str
        The bond variables of the loop (``e[b3]``, ``f[b5]``, ...).
    elements : tuple of str
        The elements that compute them.
    linear : bool
        Whether the loop equations are linear in the loop variables.
    solved : bool
        Whether the loop was solved symbolically.
    """

    variables: tuple[str, ...]
    elements: tuple[str, ...]
    linear: bool
    solved: bool


@dataclass(frozen=True, slots=True)
class _Deriv:
    """d/dt of ``expr`` (in bond variables), scaled by ``scale``."""

    expr: sympy.Expr
    scale: sympy.Expr
    element: str


@dataclass(frozen=True, slots=True)
class CausalEquations:
    """The assignment-form equations of a causal bond graph (before elimination).

    Parameters
    ----------
    assignments : tuple of (sympy.Symbol, sympy.Expr, str)
        Bond variable, its defining expression, and the element that computes it.
        Derivative-causality storage outputs are given as ``der(...)`` placeholders.
    derivatives : tuple of (sympy.Symbol, sympy.Expr, str)
        Placeholder symbol, the expression whose time derivative it is, the element.
    state_rates : tuple of (sympy.Symbol, sympy.Expr, str)
        State, its time derivative in bond variables, the storage element.
    """

    assignments: tuple[tuple[sympy.Symbol, sympy.Expr, str], ...]
    derivatives: tuple[tuple[sympy.Symbol, sympy.Expr, str], ...]
    state_rates: tuple[tuple[sympy.Symbol, sympy.Expr, str], ...]

    def signal_graph(self) -> nx.DiGraph:
        """The causal signal graph: an edge ``u -> v`` when ``v`` is computed from ``u``.

        Nodes are symbol names (bond variables, states, ``der(...)`` placeholders,
        inputs, parameters) with an ``element`` attribute where one computes them.
        State nodes get an edge from their rate's variables to ``der(state)`` and an
        integration edge ``der(state) -> state``.

        Returns
        -------
        networkx.DiGraph
            The signal graph.
        """
        g = nx.DiGraph()
        for var, expr, el in (*self.assignments, *self.derivatives):
            g.add_node(var.name, element=el, kind="variable")
            for s in sorted(expr.free_symbols, key=str):
                g.add_edge(s.name, var.name)
        for x, expr, el in self.state_rates:
            d = derivative_symbol(x.name).name
            g.add_node(x.name, element=el, kind="state")
            g.add_node(d, element=el, kind="rate")
            for s in sorted(expr.free_symbols, key=str):
                g.add_edge(s.name, d)
            g.add_edge(d, x.name, integration=True)
        return g


@dataclass(frozen=True, slots=True)
class StateEquations:
    """Explicit state equations ``dx/dt = f(x, u, theta, t)`` and outputs ``y``.

    Parameters
    ----------
    name : str
        Model name.
    states : tuple of sympy.Symbol
        States in deterministic order (model order of their storage elements).
    state_elements : tuple of str
        The storage element of each state.
    state_units : tuple of str or None
        Unit of each state where the model gives one.
    inputs : tuple of sympy.Symbol
        Known inputs, followed by the input derivatives ``der(u)`` the equations need.
    input_exprs : tuple of sympy.Expr
        Each input as an expression of ``t`` and parameters.
    input_units : tuple of str or None
        Units of the inputs.
    params : tuple of sympy.Symbol
        Parameters, in model order.
    param_values : tuple of float
        Nominal values.
    param_units : tuple of str or None
        Units of the parameters.
    rhs : sympy.ImmutableMatrix
        Column of state derivatives.
    outputs : tuple of str
        Sensor and output names.
    output_units : tuple of str or None
        Their units.
    out : sympy.ImmutableMatrix
        Column of output expressions.
    bonds : tuple of str
        Bond names, in model order.
    efforts, flows : sympy.ImmutableMatrix
        Every bond's effort and flow in states, inputs and parameters.
    derivative_storage : tuple of str
        Storage elements in derivative causality (folded into the equations).
    algebraic_loops : tuple of AlgebraicLoop
        Loops met, solved or not.
    """

    name: str
    states: tuple[sympy.Symbol, ...]
    state_elements: tuple[str, ...]
    state_units: tuple[str | None, ...]
    inputs: tuple[sympy.Symbol, ...]
    input_exprs: tuple[sympy.Expr, ...]
    input_units: tuple[str | None, ...]
    params: tuple[sympy.Symbol, ...]
    param_values: tuple[float, ...]
    param_units: tuple[str | None, ...]
    rhs: sympy.ImmutableMatrix
    outputs: tuple[str, ...]
    output_units: tuple[str | None, ...]
    out: sympy.ImmutableMatrix
    bonds: tuple[str, ...]
    efforts: sympy.ImmutableMatrix
    flows: sympy.ImmutableMatrix
    derivative_storage: tuple[str, ...]
    algebraic_loops: tuple[AlgebraicLoop, ...]

    @property
    def n_states(self) -> int:
        """Number of states."""
        return len(self.states)

    def equations(self) -> dict[str, sympy.Expr]:
        """State name to right-hand side.

        Returns
        -------
        dict
            ``{"p_L": ..., "q_C": ...}`` in state order.
        """
        return {x.name: self.rhs[i, 0] for i, x in enumerate(self.states)}

    def param_dict(self) -> dict[str, float]:
        """Parameter name to nominal value.

        Returns
        -------
        dict
            The nominal parameter values.
        """
        return {p.name: v for p, v in zip(self.params, self.param_values, strict=True)}

    def unsolved_loops(self) -> tuple[AlgebraicLoop, ...]:
        """The algebraic loops that could not be solved symbolically.

        Returns
        -------
        tuple of AlgebraicLoop
            Unsolved loops (empty when the equations are explicit).
        """
        return tuple(lp for lp in self.algebraic_loops if not lp.solved)


# ----------------------------------------------------------------------------------
# Assignment-form equations
# ----------------------------------------------------------------------------------


def _flow_sign(bond: Bond, element: str) -> int:
    """+1 if the bond points into the element (its flow is the element's inflow)."""
    return 1 if bond.head.element == element else -1


def _invert(law_expr: sympy.Expr, out_sym: sympy.Expr, var: sympy.Symbol, what: str
            ) -> sympy.Expr:
    """Solve ``out_sym = law_expr(var)`` for ``var``."""
    target = sympy.Symbol("$target")
    try:
        sols = sympy.solve(sympy.Eq(target, law_expr), var, dict=False)
    except (NotImplementedError, TypeError, ValueError):
        sols = []
    if len(sols) != 1:
        raise StructuralError(
            f"{what}: its law cannot be inverted uniquely "
            f"({len(sols)} solutions found), but causality needs the inverse; "
            "write the law the other way round or change the structure"
        )
    return sols[0].xreplace({target: out_sym})  # type: ignore[no-any-return]


class _Builder:
    def __init__(self, bg: BondGraph, ca: CausalAssignment) -> None:
        self.bg = bg
        self.ca = ca
        self.assign: list[tuple[sympy.Symbol, sympy.Expr, str]] = []
        self.derivs: list[tuple[sympy.Symbol, sympy.Expr, str]] = []
        self.rates: list[tuple[sympy.Symbol, sympy.Expr, str]] = []
        self.state_info: list[tuple[sympy.Symbol, str, str | None]] = []
        self._nder = 0

    def gives(self, b: Bond, el: str) -> bool:
        return self.ca.gives_effort(b, el)

    def put(self, var: sympy.Symbol, expr: sympy.Expr, el: str) -> None:
        self.assign.append((var, expr, el))

    def deriv(self, expr: sympy.Expr, scale: sympy.Expr, el: str) -> sympy.Expr:
        self._nder += 1
        sym = sympy.Symbol(f"$d{self._nder}")
        self.derivs.append((sym, expr, el))
        return scale * sym  # type: ignore[no-any-return]

    def build(self) -> CausalEquations:
        for name, el in self.bg.elements.items():
            getattr(self, f"_el_{_HANDLER[el.kind]}")(el, self.bg.bonds_of(name))
        return CausalEquations(tuple(self.assign), tuple(self.derivs), tuple(self.rates))

    # Sources ----------------------------------------------------------------------
    def _el_se(self, el: Element, bonds: tuple[Bond, ...]) -> None:
        (b,) = bonds
        self.put(effort_symbol(b.name), el.exprs["effort"], el.name)

    def _el_sf(self, el: Element, bonds: tuple[Bond, ...]) -> None:
        (b,) = bonds
        self.put(flow_symbol(b.name), el.exprs["flow"], el.name)

    # Resistor ---------------------------------------------------------------------
    def _el_r(self, el: Element, bonds: tuple[Bond, ...]) -> None:
        (b,) = bonds
        s = _flow_sign(b, el.name)
        e, f = effort_symbol(b.name), flow_symbol(b.name)
        le, lf = LAW_SYMBOLS["e"], LAW_SYMBOLS["f"]
        if self.gives(b, el.name):  # resistance causality: e = phi(f_in)
            if el.law is None:
                expr = el.exprs["r"] * s * f
            elif el.law.output == "e":
                expr = el.law.expr.xreplace({lf: s * f})
            else:
                expr = _invert(el.law.expr, s * f, le, f"R {el.name!r}")
            self.put(e, expr, el.name)
        else:  # conductance causality: f_in = phi^-1(e)
            if el.law is None:
                expr = s * e / el.exprs["r"]
            elif el.law.output == "f":
                expr = s * el.law.expr.xreplace({le: e})
            else:
                expr = s * _invert(el.law.expr, e, lf, f"R {el.name!r}")
            self.put(f, expr, el.name)

    # Storage ----------------------------------------------------------------------
    def _el_c(self, el: Element, bonds: tuple[Bond, ...]) -> None:
        (b,) = bonds
        s = _flow_sign(b, el.name)
        e, f = effort_symbol(b.name), flow_symbol(b.name)
        if self.ca.storage[el.name] is StorageForm.INTEGRAL:
            q = sympy.Symbol(state_name(el.name, el.kind))
            self.state_info.append((q, el.name, el.unit))
            if el.law is None:
                self.put(e, q / el.exprs["c"], el.name)
            else:
                self.put(e, el.law.expr.xreplace({LAW_SYMBOLS["q"]: q}), el.name)
            self.rates.append((q, s * f, el.name))
        else:  # derivative: q = c*e, f_in = dq/dt
            if el.law is None:
                qexpr = el.exprs["c"] * e
            else:
                qexpr = _invert(el.law.expr, e, LAW_SYMBOLS["q"], f"C {el.name!r}")
            self.put(f, self.deriv(qexpr, sympy.Integer(s), el.name), el.name)
            # Its energy variable is no state but an algebraic one: a law elsewhere that
            # reads q_<C> (a modulated element, a nonlinear R) gets q = c*e.
            self.put(sympy.Symbol(state_name(el.name, el.kind)), qexpr, el.name)

    def _el_i(self, el: Element, bonds: tuple[Bond, ...]) -> None:
        (b,) = bonds
        s = _flow_sign(b, el.name)
        e, f = effort_symbol(b.name), flow_symbol(b.name)
        if self.ca.storage[el.name] is StorageForm.INTEGRAL:
            p = sympy.Symbol(state_name(el.name, el.kind))
            self.state_info.append((p, el.name, el.unit))
            if el.law is None:
                self.put(f, s * p / el.exprs["i"], el.name)
            else:
                self.put(f, s * el.law.expr.xreplace({LAW_SYMBOLS["p"]: p}), el.name)
            self.rates.append((p, e, el.name))
        else:  # derivative: p = i*f_in, e = dp/dt
            if el.law is None:
                pexpr = el.exprs["i"] * s * f
            else:
                pexpr = _invert(el.law.expr, s * f, LAW_SYMBOLS["p"], f"I {el.name!r}")
            self.put(e, self.deriv(pexpr, sympy.Integer(1), el.name), el.name)
            # As for C: p_<I> of a storage element in derivative causality is p = i*f.
            self.put(sympy.Symbol(state_name(el.name, el.kind)), pexpr, el.name)

    def _field_bonds(self, el: Element) -> list[Bond]:
        return [self.bg.port_bond(el.name, port) for port in el.ports]

    def _el_if(self, el: Element, bonds: tuple[Bond, ...]) -> None:
        fb = self._field_bonds(el)
        m = sympy.Matrix(el.matrix)
        signs = [_flow_sign(b, el.name) for b in fb]
        if self.ca.storage[el.name] is StorageForm.INTEGRAL:
            ps = [sympy.Symbol(state_name(el.name, el.kind, port)) for port in el.ports]
            for p in ps:
                self.state_info.append((p, el.name, el.unit))
            fin = _inverse(m, el.name) * sympy.Matrix(ps)
            for k, b in enumerate(fb):
                self.put(flow_symbol(b.name), signs[k] * fin[k], el.name)
                self.rates.append((ps[k], effort_symbol(b.name), el.name))
        else:
            fin = sympy.Matrix([signs[k] * flow_symbol(b.name) for k, b in enumerate(fb)])
            pv = m * fin
            for k, b in enumerate(fb):
                self.put(effort_symbol(b.name), self.deriv(pv[k], sympy.Integer(1), el.name),
                         el.name)

    def _el_cf(self, el: Element, bonds: tuple[Bond, ...]) -> None:
        fb = self._field_bonds(el)
        m = sympy.Matrix(el.matrix)
        signs = [_flow_sign(b, el.name) for b in fb]
        if self.ca.storage[el.name] is StorageForm.INTEGRAL:
            qs = [sympy.Symbol(state_name(el.name, el.kind, port)) for port in el.ports]
            for q in qs:
                self.state_info.append((q, el.name, el.unit))
            ev = _inverse(m, el.name) * sympy.Matrix(qs)
            for k, b in enumerate(fb):
                self.put(effort_symbol(b.name), ev[k], el.name)
                self.rates.append((qs[k], signs[k] * flow_symbol(b.name), el.name))
        else:
            qv = m * sympy.Matrix([effort_symbol(b.name) for b in fb])
            for k, b in enumerate(fb):
                self.put(flow_symbol(b.name),
                         self.deriv(qv[k], sympy.Integer(signs[k]), el.name), el.name)

    # Junctions --------------------------------------------------------------------
    def _el_zero(self, el: Element, bonds: tuple[Bond, ...]) -> None:
        n = el.name
        (strong,) = [b for b in bonds if not self.gives(b, n)]
        e0 = effort_symbol(strong.name)
        terms = []
        for b in bonds:
            if b is strong:
                continue
            self.put(effort_symbol(b.name), e0, n)
            terms.append(_flow_sign(b, n) * flow_symbol(b.name))
        self.put(flow_symbol(strong.name), -_flow_sign(strong, n) * sympy.Add(*terms), n)

    def _el_one(self, el: Element, bonds: tuple[Bond, ...]) -> None:
        n = el.name
        (strong,) = [b for b in bonds if self.gives(b, n)]
        f0 = flow_symbol(strong.name)
        terms = []
        for b in bonds:
            if b is strong:
                continue
            self.put(flow_symbol(b.name), f0, n)
            terms.append(_flow_sign(b, n) * effort_symbol(b.name))
        self.put(effort_symbol(strong.name), -_flow_sign(strong, n) * sympy.Add(*terms), n)

    # Two-ports --------------------------------------------------------------------
    def _two(self, el: Element) -> tuple[Bond, Bond, int, int]:
        b1 = self.bg.port_bond(el.name, "1")
        b2 = self.bg.port_bond(el.name, "2")
        t1 = 1 if b1.head.element == el.name else -1  # port 1 standard: power in
        t2 = 1 if b2.tail.element == el.name else -1  # port 2 standard: power out
        return b1, b2, t1, t2

    def _el_tf(self, el: Element, bonds: tuple[Bond, ...]) -> None:
        b1, b2, t1, t2 = self._two(el)
        n = el.exprs["n"]
        e1, e2 = effort_symbol(b1.name), effort_symbol(b2.name)
        f1, f2 = flow_symbol(b1.name), flow_symbol(b2.name)
        if self.gives(b2, el.name):  # effort enters at port 1
            self.put(e2, e1 / n, el.name)
            self.put(f1, t1 * t2 * f2 / n, el.name)
        else:
            self.put(e1, n * e2, el.name)
            self.put(f2, t1 * t2 * n * f1, el.name)

    def _el_gy(self, el: Element, bonds: tuple[Bond, ...]) -> None:
        b1, b2, t1, t2 = self._two(el)
        r = el.exprs["r"]
        e1, e2 = effort_symbol(b1.name), effort_symbol(b2.name)
        f1, f2 = flow_symbol(b1.name), flow_symbol(b2.name)
        if self.gives(b1, el.name):
            self.put(e1, r * t2 * f2, el.name)
            self.put(e2, r * t1 * f1, el.name)
        else:
            self.put(f2, t2 * e1 / r, el.name)
            self.put(f1, t1 * e2 / r, el.name)

    def _el_none(self, el: Element, bonds: tuple[Bond, ...]) -> None:
        return None


_HANDLER = {
    ElementKind.SE: "se", ElementKind.MSE: "se", ElementKind.SF: "sf", ElementKind.MSF: "sf",
    ElementKind.R: "r", ElementKind.C: "c", ElementKind.I: "i",
    ElementKind.IF: "if", ElementKind.CF: "cf",
    ElementKind.ZERO: "zero", ElementKind.ONE: "one",
    ElementKind.TF: "tf", ElementKind.MTF: "tf", ElementKind.GY: "gy", ElementKind.MGY: "gy",
    ElementKind.DE: "none", ElementKind.DF: "none",
}


def _inverse(m: sympy.Matrix, name: str) -> sympy.Matrix:
    if m.shape[0] <= 3 or all(x.is_number for x in m):
        inv = m.inv()
    else:
        inv = m.inv(method="LU")
    inv = inv.applyfunc(sympy.cancel) if m.shape[0] <= 4 else inv
    if any(x.has(sympy.zoo, sympy.nan) for x in inv):
        raise StructuralError(f"field {name!r}: its matrix is singular")
    return inv  # type: ignore[no-any-return]


def causal_equations(bg: BondGraph, ca: CausalAssignment) -> CausalEquations:
    """The assignment-form equations of a causal bond graph.

    Parameters
    ----------
    bg : BondGraph
        The validated bond graph.
    ca : CausalAssignment
        Its causality (from :func:`~bg_core.causality.assign_causality`).

    Returns
    -------
    CausalEquations
        One equation per bond variable, the derivative placeholders of storage
        elements in derivative causality, and the state rates.

    Raises
    ------
    StructuralError
        If a nonlinear law must be inverted and cannot be, or a field is singular.

    Examples
    --------
    >>> from bg_core.examples import load_example
    >>> from bg_core.causality import assign_causality
    >>> bg = load_example("series_rlc")
    >>> ceq = causal_equations(bg, assign_causality(bg))
    >>> [x.name for x, _, _ in ceq.state_rates]
    ['p_L', 'q_C']
    """
    return _Builder(bg, ca).build()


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
        for v, e, el in ceq.assignments:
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


def linearize(
    eqs: StateEquations, *, x0: Mapping[str, float] | None = None,
    u0: Mapping[str, float] | None = None,
) -> tuple[sympy.Matrix, sympy.Matrix, sympy.Matrix, sympy.Matrix]:
    """Symbolic Jacobians ``A, B, C, D`` of the state and output equations.

    Parameters
    ----------
    eqs : StateEquations
        The equations.
    x0, u0 : mapping of str to float, optional
        Operating point (states and inputs by name); zero where not given.  For linear
        models the result does not depend on it.

    Returns
    -------
    tuple of sympy.Matrix
        ``A = df/dx``, ``B = df/du``, ``C = dy/dx``, ``D = dy/du``, in parameters.

    Examples
    --------
    >>> from bg_core.examples import load_example
    >>> from bg_core.causality import assign_causality
    >>> bg = load_example("series_rlc")
    >>> a, b, c, d = linearize(derive_state_equations(bg, assign_causality(bg)))
    >>> a
    Matrix([
    [-R/L, -1/C],
    [ 1/L,    0]])
    """
    x = sympy.Matrix(eqs.states)
    u = sympy.Matrix(eqs.inputs) if eqs.inputs else sympy.zeros(0, 1)
    point = {s: (x0 or {}).get(s.name, 0.0) for s in eqs.states}
    point.update({s: (u0 or {}).get(s.name, 0.0) for s in eqs.inputs})
    f = sympy.Matrix(eqs.rhs)
    y = sympy.Matrix(eqs.out)

    def jac(m: sympy.Matrix, v: sympy.Matrix) -> sympy.Matrix:
        if v.shape[0] == 0 or m.shape[0] == 0:
            return sympy.zeros(m.shape[0], v.shape[0])
        j = m.jacobian(v)
        j = j.xreplace({k: sympy.Integer(0) if val == 0 else sympy.Float(val)
                        for k, val in point.items()})
        return j.applyfunc(sympy.cancel)  # type: ignore[no-any-return]

    return jac(f, x), jac(f, u), jac(y, x), jac(y, u)


def to_latex(eqs: StateEquations) -> str:
    """The state equations as a LaTeX ``align*`` block.

    Parameters
    ----------
    eqs : StateEquations
        The equations.

    Returns
    -------
    str
        One line per state, ``\\dot{x} &= ...``, then the outputs.

    Examples
    --------
    >>> from bg_core.examples import load_example
    >>> from bg_core.causality import assign_causality
    >>> bg = load_example("series_rlc")
    >>> print(to_latex(derive_state_equations(bg, assign_causality(bg))).splitlines()[1])
    \\dot{p_{L}} &= E - \\frac{R p_{L}}{L} - \\frac{q_{C}}{C} \\\\
    """
    lines = ["\\begin{align*}"]
    names = {s: sympy.Symbol(_latex_name(s.name)) for s in
             (*eqs.states, *eqs.params, *eqs.inputs)}
    rows = []
    for i, x in enumerate(eqs.states):
        rhs = sympy.latex(eqs.rhs[i, 0].xreplace(names))
        rows.append(f"\\dot{{{_latex_name(x.name)}}} &= {rhs}")
    for i, y in enumerate(eqs.outputs):
        rows.append(f"{_latex_name(y)} &= {sympy.latex(eqs.out[i, 0].xreplace(names))}")
    lines.append(" \\\\\n".join(rows) + (" \\\\" if rows else ""))
    lines.append("\\end{align*}")
    return "\n".join(lines)


def _latex_name(name: str) -> str:
    prefix, _, local = name.rpartition(".")
    if "_" in local:
        head, _, tail = local.partition("_")
        local = f"{head}_{{{tail.replace('_', ',')}}}"
    return f"{prefix.replace('.', ',')}.{local}" if prefix else local
