"""Assignment-form equations of a causal bond graph, element by element.

Every bond carries an effort and a flow; given the causality, each is computed by
exactly one element, which gives one equation per bond variable (the element's law in
causal form, inverted where causality needs it).  :mod:`bg_core.equations` re-exports
:class:`CausalEquations` and :func:`causal_equations`.

References
----------
.. [1] D. C. Karnopp, D. L. Margolis, R. C. Rosenberg, *System Dynamics*, 5th ed.,
   Wiley 2012, ch. 5 (state equations from causal bond graphs).
"""

from __future__ import annotations

from dataclasses import dataclass

import networkx as nx
import sympy

from bg_core._equation_types import derivative_symbol, effort_symbol, flow_symbol
from bg_core.causality import CausalAssignment
from bg_core.elements import LAW_SYMBOLS, Element, state_name
from bg_core.exceptions import StructuralError
from bg_core.graph import Bond, BondGraph
from bg_core.types import ElementKind, StorageForm

__all__ = ["CausalEquations", "causal_equations"]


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
    return sols[0].xreplace({target: out_sym})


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
        return scale * sym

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
    return inv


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


