"""C code generation from :class:`~bg_core.equations.StateEquations` (private).

The batch engine (:mod:`bg_core.batch`) integrates many scenarios at once, laid out as
*lanes* of one array: a state ``x_i`` of lane ``l`` lives at ``x[i*W + l]``.  This
module turns the sympy equations into the model-specific half of the C kernel:

``bgk_rhs``
    the state derivatives of a pack of ``W`` lanes, one loop over the lanes whose
    body is the common-subexpression-eliminated right-hand side, so that gcc
    vectorises it across lanes (with the SIMD variants of ``sin``, ``exp``, ... from
    glibc's libmvec where the model calls them);
``bgk_jac``
    the right-hand side, its Jacobian ``df/dx`` (dense, lane-innermost) and its
    explicit time derivative ``df/dt``, for the Rosenbrock method; symbolic where
    every derivative can be printed, else finite differences of ``bgk_rhs``;
``bgk_out1``
    the outputs of one lane at one time (sampling is scalar work);
``bgk_brk1``
    the *time breakpoints* of one lane: the instants where a condition on ``t`` alone
    (``t > 0.5``, ``min(t/Tr, 1)``, ``abs(t - t1)``) switches, so that the integrator
    stops there instead of stepping across a discontinuity.

Inputs are substituted into the equations (they are expressions of ``t`` and the
parameters), so every generated function sees only ``t``, states and parameters.

References
----------
.. [1] sympy developers, *Code generation* (``sympy.printing.c``, ``sympy.cse``),
   https://docs.sympy.org/latest/modules/codegen.html
.. [2] GNU C Library manual, *Vector math library (libmvec)*: SIMD variants of the
   libm functions, called by gcc for loops it vectorises.
"""

from __future__ import annotations

import hashlib
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import sympy

from bg_core._c_printer import C_HELPERS, SIMD_FUNCTIONS, LanePrinter
from bg_core.equations import StateEquations, T
from bg_core.exceptions import SimulationError

__all__ = ["ModelCode", "generate_model_code", "equations_fingerprint", "SIMD_FUNCTIONS"]

#: Bump when the generated code changes meaning (it is part of the cache key).
CODEGEN_VERSION = "11"

@dataclass(frozen=True, slots=True)
class ModelCode:
    """The model-specific C source of a batch kernel.

    Parameters
    ----------
    source : str
        C source defining ``NX``, ``NP``, ``NY``, ``NBRK``, ``HAS_SYMJAC`` and the
        functions ``bgk_rhs``, ``bgk_jac`` (when symbolic), ``bgk_out1``, ``bgk_brk1``.
    n_states, n_params, n_outputs, n_breaks : int
        Sizes.
    symbolic_jacobian : bool
        Whether ``bgk_jac`` is symbolic (otherwise the driver uses finite differences).
    functions : tuple of str
        The libm functions the code calls.
    """

    source: str
    n_states: int
    n_params: int
    n_outputs: int
    n_breaks: int
    symbolic_jacobian: bool
    functions: tuple[str, ...]


def equations_fingerprint(eqs: StateEquations) -> str:
    """A stable hash of everything the generated code depends on.

    Parameters
    ----------
    eqs : StateEquations
        The equations.

    Returns
    -------
    str
        Hex SHA-256 of the states, parameters, inputs, their expressions, the
        right-hand side and the outputs (``sympy.srepr``), and the generator version.
    """
    h = hashlib.sha256()
    parts: list[str] = [
        CODEGEN_VERSION,
        repr([s.name for s in eqs.states]),
        repr([p.name for p in eqs.params]),
        repr([u.name for u in eqs.inputs]),
        repr(list(eqs.outputs)),
        *(sympy.srepr(e) for e in eqs.input_exprs),
        *(sympy.srepr(e) for e in eqs.rhs),
        "|",
        *(sympy.srepr(e) for e in eqs.out),
    ]
    for part in parts:
        h.update(part.encode())
        h.update(b"\0")
    return h.hexdigest()


# ----------------------------------------------------------------------------------
# Symbol maps
# ----------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class _Syms:
    t: sympy.Symbol
    x: tuple[sympy.Symbol, ...]
    p: tuple[sympy.Symbol, ...]
    q: tuple[sympy.Symbol, ...] = ()


def _real_symbols(eqs: StateEquations) -> tuple[_Syms, dict[sympy.Basic, sympy.Basic]]:
    """Real-valued C-named symbols (``T``, ``X0``, ``P0``) and the substitution map."""
    ts = sympy.Symbol("T", real=True)
    xs = tuple(sympy.Symbol(f"X{i}", real=True) for i in range(len(eqs.states)))
    ps = tuple(sympy.Symbol(f"P{j}", real=True) for j in range(len(eqs.params)))
    sub: dict[sympy.Basic, sympy.Basic] = {T: ts}
    sub.update(dict(zip(eqs.states, xs, strict=True)))
    sub.update(dict(zip(eqs.params, ps, strict=True)))
    # the same names with assumptions (laws use real symbols): map by name as well
    pairs = [(T, ts), *zip(eqs.states, xs, strict=True), *zip(eqs.params, ps, strict=True)]
    byname = {s.name: r for s, r in pairs}
    return _Syms(ts, xs, ps), {**sub, **{sympy.Symbol(n, real=True): r for n, r in byname.items()}}


def _substituted(eqs: StateEquations, sub: dict[sympy.Basic, sympy.Basic]
                 ) -> tuple[list[sympy.Expr], list[sympy.Expr]]:
    """Rhs and outputs with the inputs replaced by their expressions, in C symbols."""
    inp = {u: e.xreplace(sub) for u, e in zip(eqs.inputs, eqs.input_exprs, strict=True)}
    full = {**sub, **inp}
    rhs = [e.xreplace(full) for e in eqs.rhs]
    out = [e.xreplace(full) for e in eqs.out]
    return rhs, out


def _check_free(exprs: Iterable[sympy.Expr], allowed: set[sympy.Symbol], what: str,
                name: str) -> None:
    for e in exprs:
        extra = {s for s in e.free_symbols if s not in allowed}
        if extra:
            names = ", ".join(sorted(str(s) for s in extra))
            raise SimulationError(
                f"model {name!r}: the {what} use {names}, which is neither a state, a "
                "parameter, an input nor t, so they cannot be compiled")


# ----------------------------------------------------------------------------------
# Breakpoints
# ----------------------------------------------------------------------------------


def _linear_root(diff: sympy.Expr, t: sympy.Symbol) -> sympy.Expr | None:
    """The root of ``diff`` if it is linear in ``t`` with coefficients free of ``t``."""
    diff = sympy.expand(diff)
    if t not in diff.free_symbols or not diff.is_polynomial(t):
        return None
    poly = sympy.Poly(diff, t)
    if poly.degree() != 1:
        return None
    a, b = poly.all_coeffs()
    if t in a.free_symbols or t in b.free_symbols:
        return None
    return sympy.simplify(-b / a)


def _breakpoints(dag: _Dag, syms: _Syms) -> list[sympy.Expr]:
    """Times (expressions of the parameters) where a condition on ``t`` alone switches.

    Conditions are looked for in every definition of the equations' DAG: comparisons,
    ``sign``/``abs``/``Heaviside`` arguments and pairs of ``min``/``max`` arguments.  A
    condition counts when, with the state-free definitions expanded, it is linear in ``t``.
    """
    xset = set(syms.x)
    dep = _deps(dag.defs, xset)
    full: dict[sympy.Basic, sympy.Basic] = {}
    for s, g in dag.defs:
        if not dep[s]:
            full[s] = g.xreplace(full)
    found: list[sympy.Expr] = []
    seen: set[sympy.Expr] = set()

    def consider(diff: sympy.Expr) -> None:
        fs = diff.free_symbols
        if fs & xset or any(dep.get(f) for f in fs):
            return
        root = _linear_root(diff.xreplace(full), syms.t)
        if root is not None and root not in seen and not (root.free_symbols - set(syms.p)):
            seen.add(root)
            found.append(root)

    for e in [g for _, g in dag.defs] + list(dag.outs):
        for node in sympy.preorder_traversal(e):
            if isinstance(node, sympy.core.relational.Relational):
                consider(node.lhs - node.rhs)
            elif isinstance(node, (sympy.sign, sympy.Abs, sympy.Heaviside)):
                consider(node.args[0])
            elif isinstance(node, (sympy.Min, sympy.Max)):
                args = node.args
                for i in range(len(args)):
                    for j in range(i + 1, len(args)):
                        consider(args[i] - args[j])
    return found


# ----------------------------------------------------------------------------------
# The expression DAG: CSE, dependencies, derivatives by the chain rule
# ----------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class _Dag:
    """Definitions ``symbol = expr`` in evaluation order, and the final expressions."""

    defs: tuple[tuple[sympy.Symbol, sympy.Expr], ...]
    outs: tuple[sympy.Expr, ...]


def _cse(exprs: Sequence[sympy.Expr], prefix: str) -> _Dag:
    gen = sympy.numbered_symbols(prefix, real=True)
    reps, red = sympy.cse(list(exprs), symbols=gen, order="none")
    return _Dag(tuple(reps), tuple(red))


def _deps(defs: Sequence[tuple[sympy.Symbol, sympy.Expr]], variables: set[sympy.Symbol]
          ) -> dict[sympy.Basic, frozenset[sympy.Symbol]]:
    """For each defined symbol, the variables it depends on (through the DAG)."""
    dep: dict[sympy.Basic, frozenset[sympy.Symbol]] = {}
    for s, g in defs:
        d: set[sympy.Symbol] = set()
        for f in g.free_symbols:
            if f in variables:
                d.add(f)
            elif f in dep:
                d |= dep[f]
        dep[s] = frozenset(d)
    return dep


def _expr_deps(e: sympy.Expr, dep: dict[sympy.Basic, frozenset[sympy.Symbol]],
               variables: set[sympy.Symbol]) -> set[sympy.Symbol]:
    d: set[sympy.Symbol] = set()
    for f in e.free_symbols:
        if f in variables:
            d.add(f)
        elif f in dep:
            d |= dep[f]
    return d


def _clean_derivative(e: sympy.Expr) -> sympy.Expr:
    """Drop Dirac deltas (derivatives of jumps, zero almost everywhere)."""
    if e.has(sympy.DiracDelta):
        e = e.replace(lambda a: isinstance(a, sympy.DiracDelta), lambda a: sympy.S.Zero)
    return e


def _derivatives(dag: _Dag, syms: _Syms
                 ) -> tuple[list[tuple[sympy.Symbol, sympy.Expr]],
                            list[tuple[int, int, sympy.Expr]], list[sympy.Expr]]:
    """Forward-mode derivatives on the DAG: ``df/dx`` (nonzero entries) and ``df/dt``.

    Every definition ``c = g(...)`` gets, per variable ``v`` it depends on, a derivative
    ``d = dg/dv + sum_m dg/dc_m * dc_m/dv``; only small expressions are differentiated.

    Returns
    -------
    tuple
        New definitions (the derivatives), Jacobian entries ``(i, j, expr)`` and ``df/dt``.
    """
    variables = {*syms.x, syms.t}
    dep = _deps(dag.defs, variables)
    D: dict[tuple[sympy.Basic, sympy.Symbol], sympy.Expr] = {}
    new: list[tuple[sympy.Symbol, sympy.Expr]] = []
    counter = 0

    def d_of(g: sympy.Expr, v: sympy.Symbol) -> sympy.Expr:
        terms = []
        for f in g.free_symbols:
            if f == v:
                terms.append(sympy.diff(g, f))
            elif v in dep.get(f, ()):
                dd = D.get((f, v))
                if dd is not None:
                    terms.append(sympy.diff(g, f) * dd)
        return _clean_derivative(sympy.Add(*terms)) if terms else sympy.S.Zero

    for s, g in dag.defs:
        for v in sorted(dep[s], key=str):
            d = d_of(g, v)
            if d == 0:
                continue
            if d.is_Symbol or d.is_Number:
                D[(s, v)] = d
            else:
                ds = sympy.Symbol(f"d{counter}", real=True)
                counter += 1
                new.append((ds, d))
                D[(s, v)] = ds
    entries: list[tuple[int, int, sympy.Expr]] = []
    ft: list[sympy.Expr] = []
    for i, f in enumerate(dag.outs):
        fdep = _expr_deps(f, dep, variables)
        for j, xj in enumerate(syms.x):
            if xj in fdep:
                d = d_of(f, xj)
                if d != 0:
                    entries.append((i, j, d))
        ft.append(d_of(f, syms.t) if syms.t in fdep else sympy.S.Zero)
    bad = (sympy.Derivative, sympy.Subs, sympy.re, sympy.im, sympy.DiracDelta)
    for e in [g for _, g in new] + [d for _, _, d in entries] + ft:
        if any(e.has(b) for b in bad):
            raise SimulationError("the symbolic Jacobian holds unevaluated derivatives")
    return new, entries, ft


# ----------------------------------------------------------------------------------
# Emission
# ----------------------------------------------------------------------------------


def _loads(used: set[sympy.Basic], syms: _Syms, qindex: dict[sympy.Basic, int],
           lane: bool) -> list[str]:
    """Load ``T``, states, parameters and derived quantities the code uses."""
    lines = []
    if syms.t in used:
        lines.append("const double T = tt[l];" if lane else "const double T = t;")
    for i, s in enumerate(syms.x):
        if s in used:
            lines.append(f"const double {s.name} = x[{i}*W + l];" if lane
                         else f"const double {s.name} = x[{i}];")
    for j, s in enumerate(syms.p):
        if s in used:
            lines.append(f"const double {s.name} = p[{j}*W + l];" if lane
                         else f"const double {s.name} = p[{j}];")
    for s, j in qindex.items():
        if s in used:
            lines.append(f"const double {s} = p[{j}*W + l];" if lane
                         else f"const double {s} = p[{j}];")
    return lines


def _emit(printer: LanePrinter, defs: Sequence[tuple[sympy.Symbol, sympy.Expr]],
          targets: Sequence[tuple[str, sympy.Expr]], syms: _Syms,
          qindex: dict[sympy.Basic, int], lane: bool) -> list[str]:
    """Loads, the definitions the targets need (in order) and the assignments."""
    need: set[sympy.Basic] = set()
    for _, e in targets:
        need |= e.free_symbols
    kept: list[tuple[sympy.Symbol, sympy.Expr]] = []
    for s, g in reversed(defs):
        if s in need:
            kept.append((s, g))
            need |= g.free_symbols
    kept.reverse()
    lines = _loads(need, syms, qindex, lane)
    lines += [f"const double {s.name} = {printer.doprint(g)};" for s, g in kept]
    lines += [f"{tgt} = {printer.doprint(e)};" for tgt, e in targets]
    return lines


def _body(printer: LanePrinter, exprs: Sequence[sympy.Expr], targets: Sequence[str],
          syms: _Syms, lane: bool) -> list[str]:
    """CSE of small expression lists (breakpoints) and their assignments."""
    if not exprs:
        return []
    dag = _cse(exprs, "c")
    return _emit(printer, dag.defs, list(zip(targets, dag.outs, strict=True)), syms, {}, lane)


def _hoist(defs: Sequence[tuple[sympy.Symbol, sympy.Expr]], outs: Sequence[sympy.Expr],
           pure: set[sympy.Basic], hoister: _Hoister
           ) -> tuple[list[tuple[sympy.Symbol, sympy.Expr]],
                      list[tuple[sympy.Symbol, sympy.Expr]], list[sympy.Expr]]:
    """Split definitions into parameter-only ones and the rest.

    The parameter-only ones are computed once per segment; parameter factors in the rest
    are grouped.  ``pure`` grows with the moved symbols.
    """
    derived: list[tuple[sympy.Symbol, sympy.Expr]] = []
    lane: list[tuple[sympy.Symbol, sympy.Expr]] = []
    for s, g in defs:
        if g.free_symbols <= pure:
            derived.append((s, g))
            pure.add(s)
        else:
            lane.append((s, g))
    lane = [(s, hoister(g)) for s, g in lane]
    return derived, lane, [hoister(e) for e in outs]


class _Hoister:
    """Replace parameter-only subexpressions by symbols ``Q0, Q1, ...``.

    They are computed once per lane and parameter segment (``bgk_derive``) instead of at
    every right-hand-side evaluation: reciprocals of parameters, products of parameters,
    their functions.  Numeric factors join the parameter group of a product or sum.
    """

    def __init__(self, params: set[sympy.Basic]) -> None:
        self.params = params
        self.defs: list[tuple[sympy.Symbol, sympy.Expr]] = []
        self.index: dict[sympy.Expr, sympy.Symbol] = {}

    def _q(self, e: sympy.Expr) -> sympy.Expr:
        if e.is_Symbol or e.is_Number:
            return e
        q = self.index.get(e)
        if q is None:
            q = sympy.Symbol(f"Q{len(self.defs)}", real=True)
            self.index[e] = q
            self.defs.append((q, e))
        return q

    def _pure(self, e: sympy.Basic) -> bool:
        return isinstance(e, sympy.Expr) and e.free_symbols <= self.params

    def __call__(self, e: sympy.Basic) -> sympy.Basic:
        if e.is_Atom:
            return e
        if self._pure(e):
            return self._q(e) if e.free_symbols else e
        if isinstance(e, (sympy.Add, sympy.Mul)):
            group = [a for a in e.args if self._pure(a)]
            rest = [self(a) for a in e.args if not self._pure(a)]
            if any(a.free_symbols for a in group):
                return e.func(self._q(e.func(*group)), *rest)
            return e.func(*group, *rest)
        return e.func(*[self(a) for a in e.args])


def _sparse_lu(n: int, pattern: set[tuple[int, int]], limit: int) -> list[str] | None:
    """Unrolled LU (no pivoting) of ``E = I/(h*gamma) - J`` on J's sparsity, and solves.

    Returns the C lines of ``bgk_lu`` and ``bgk_sol``, or None if the elimination
    (with fill-in) takes more than ``limit`` multiply-adds.
    """
    start = set(pattern) | {(i, i) for i in range(n)}
    rows = [sorted(j for (i, j) in start if i == r) for r in range(n)]
    nz = [set(r) for r in rows]
    ops = 0
    for k in range(n):
        upper = sorted(j for j in nz[k] if j > k)
        for i in range(k + 1, n):
            if k in nz[i]:
                nz[i].update(upper)
                ops += len(upper) + 1
                if ops > limit:
                    return None
    slots = [(i, j) for i in range(n) for j in sorted(nz[i]) if i != j]
    idx = {ij: k for k, ij in enumerate(slots)}
    lu: list[str] = ["    const double h = hinv[l];", "    double g = 1.0;"]
    for i in range(n):
        for j in sorted(nz[i]):
            if (i, j) in start:
                diag = "h - " if i == j else "-"
                lu.append(f"    double e{i}_{j} = {diag}J[({i}*NX + {j})*W + l];")
            else:
                lu.append(f"    double e{i}_{j} = 0.0;")
    for i in range(n):
        terms = " + ".join(f"fabs(e{i}_{j})" for j in sorted(nz[i]) if (i, j) in start)
        lu.append(f"    const double r{i} = {terms};")
    for k in range(n):
        lu.append(f"    g = (fabs(e{k}_{k}) > 1e-13*r{k} && fabs(e{k}_{k}) < INFINITY) ? g : 0.0;")
        lu.append(f"    const double d{k} = 1.0/e{k}_{k};")
        upper = sorted(j for j in nz[k] if j > k)
        for i in range(k + 1, n):
            if k in nz[i]:
                lu.append(f"    e{i}_{k} *= d{k};")
                for j in upper:
                    lu.append(f"    e{i}_{j} -= e{i}_{k}*e{k}_{j};")
    for (i, j), q in idx.items():
        lu.append(f"    E[{q}*W + l] = e{i}_{j};")
    for k in range(n):
        lu.append(f"    dinv[{k}*W + l] = d{k};")
    lu.append("    ok[l] = g;")
    sol: list[str] = [f"    double b{i} = b[{i}*W + l];" for i in range(n)]
    for i in range(n):
        for k in sorted(j for j in nz[i] if j < i):
            sol.append(f"    b{i} -= E[{idx[(i, k)]}*W + l]*b{k};")
    for i in reversed(range(n)):
        for j in sorted(j for j in nz[i] if j > i):
            sol.append(f"    b{i} -= E[{idx[(i, j)]}*W + l]*b{j};")
        sol.append(f"    b{i} *= dinv[{i}*W + l];")
    sol += [f"    b[{i}*W + l] = b{i};" for i in range(n)]
    return ["void bgk_lu(const double *restrict J, const double *restrict hinv,",
            "            double *restrict E, double *restrict dinv, double *restrict ok) {",
            "  (void)J; (void)hinv; (void)E; (void)dinv; (void)ok;",
            "  for (int l = 0; l < W; l++) {", *lu, "  }", "}",
            "void bgk_sol(const double *restrict E, const double *restrict dinv,",
            "             double *restrict b) {", "  (void)E; (void)dinv; (void)b;",
            "  for (int l = 0; l < W; l++) {", *sol, "  }", "}"]


def generate_model_code(eqs: StateEquations, *, lanes: int, jacobian: bool = True,
                        sparse_lu_limit: int = 20000) -> ModelCode:
    """Generate the model-specific C code of a batch kernel.

    The right-hand side (inputs substituted) goes through common-subexpression
    elimination once; the Jacobian and ``df/dt`` are derived on that DAG by the chain
    rule; definitions that depend on parameters only move to ``bgk_derive``, evaluated
    once per lane and parameter segment.

    Parameters
    ----------
    eqs : StateEquations
        The equations (no unsolved algebraic loop).
    lanes : int
        Scenarios per pack (the ``W`` of the lane layout).
    jacobian : bool
        Whether to try a symbolic Jacobian (``df/dx`` and ``df/dt``).
    sparse_lu_limit : int
        Largest unrolled sparse LU (multiply-adds, fill-in included) to generate; above
        it the driver's dense LU is used.

    Returns
    -------
    ModelCode
        The source and its sizes.

    Raises
    ------
    SimulationError
        If the equations hold an unsolved algebraic loop, use a symbol that is not a
        state, parameter, input or ``t``, or a construct the printer cannot express.
    """
    unsolved = eqs.unsolved_loops()
    if unsolved:
        raise SimulationError(
            f"model {eqs.name!r}: the algebraic loop through "
            f"{', '.join(unsolved[0].elements)} is not solved symbolically, so it "
            "cannot be compiled")
    syms, sub = _real_symbols(eqs)
    rhs, out = _substituted(eqs, sub)
    allowed = {syms.t, *syms.x, *syms.p}
    _check_free(rhs, allowed, "state equations", eqs.name)
    _check_free(out, allowed, "outputs", eqs.name)
    nx, npar, ny = len(syms.x), len(syms.p), len(out)

    dag = _cse(rhs, "c")
    brk = _breakpoints(dag, syms)
    odag = _cse(out, "o")
    dnew: list[tuple[sympy.Symbol, sympy.Expr]] = []
    entries: list[tuple[int, int, sympy.Expr]] = []
    ft: list[sympy.Expr] = []
    symjac = False
    if jacobian and nx > 0:
        try:
            dnew, entries, ft = _derivatives(dag, syms)
            symjac = True
        except Exception:  # noqa: BLE001 - any failure means: finite differences
            symjac = False
    pure: set[sympy.Basic] = set(syms.p)
    hoister = _Hoister(pure)
    finals = [*dag.outs, *(e for _, _, e in entries), *ft]
    derived, lane_defs, finals_h = _hoist([*dag.defs, *dnew], finals, pure, hoister)
    oderived, olane, outs_h = _hoist(list(odag.defs), list(odag.outs), pure, hoister)
    derive_all = [*derived, *oderived, *hoister.defs]
    qindex = {q: npar + k for k, (q, _) in enumerate(derive_all)}
    f_h = finals_h[:nx]
    jac_h = finals_h[nx:nx + len(entries)]
    ft_h = finals_h[nx + len(entries):]

    printer = LanePrinter()
    body: list[str] = []
    try:
        lines = _emit(printer, lane_defs, [(f"dx[{i}*W + l]", e) for i, e in enumerate(f_h)],
                      syms, qindex, True)
        body += ["void bgk_rhs(const double *restrict tt, const double *restrict x,",
                 "             const double *restrict p, double *restrict dx) {",
                 "  (void)tt; (void)x; (void)p; (void)dx;  /* a model may not use them all */",
                 "  for (int l = 0; l < W; l++) {", *("    " + x for x in lines), "  }", "}"]
        dl = ["for (int j = 0; j < NP; j++) q[j] = p[j];"]
        used: set[sympy.Basic] = set()
        for _, g in derive_all:
            used |= g.free_symbols
        dl += _loads(used & set(syms.p), syms, {}, False)
        for q, g in derive_all:
            dl.append(f"const double {q} = {printer.doprint(g)};")
            dl.append(f"q[{qindex[q]}] = {q};")
        body += ["void bgk_derive(const double *restrict p, double *restrict q) {",
                 *("  " + x for x in dl), "}"]
        olines = _emit(printer, olane, [(f"y[{k}]", e) for k, e in enumerate(outs_h)],
                       syms, qindex, False)
        plines = _emit(printer, olane, [(f"y[{k}*W + l]", e) for k, e in enumerate(outs_h)],
                       syms, qindex, True)
        blines = _body(printer, brk, [f"b[{k}]" for k in range(len(brk))], syms, False)
    except Exception as err:  # the printer refuses a construct
        raise SimulationError(f"model {eqs.name!r}: cannot generate C: {err}") from err
    splu: list[str] | None = None
    if symjac:
        try:
            targets = ([(f"f[{i}*W + l]", e) for i, e in enumerate(f_h)]
                       + [(f"J[({i}*NX + {j})*W + l]", e)
                          for (i, j, _), e in zip(entries, jac_h, strict=True)]
                       + [(f"ft[{i}*W + l]", e) for i, e in enumerate(ft_h)])
            jl = _emit(printer, lane_defs, targets, syms, qindex, True)
            body += ["void bgk_jac(const double *restrict tt, const double *restrict x,",
                     "             const double *restrict p, double *restrict f,",
                     "             double *restrict J, double *restrict ft) {",
                     "  (void)tt; (void)x; (void)p; (void)f; (void)J; (void)ft;",
                     "  for (int l = 0; l < W; l++) {", *("    " + x for x in jl), "  }", "}"]
            splu = _sparse_lu(nx, {(i, j) for i, j, _ in entries}, sparse_lu_limit)
        except Exception:  # noqa: BLE001 - the printer refuses a derivative
            symjac = False
    if not symjac:
        body += ["void bgk_jac(const double *restrict tt, const double *restrict x,",
                 "             const double *restrict p, double *restrict f,",
                 "             double *restrict J, double *restrict ft) {",
                 "  (void)tt; (void)x; (void)p; (void)f; (void)J; (void)ft;", "}"]
        splu = None
    has_splu = splu is not None
    if splu is None:
        splu = ["void bgk_lu(const double *restrict J, const double *restrict hinv,",
                "            double *restrict E, double *restrict dinv, double *restrict ok) {",
                "  (void)J; (void)hinv; (void)E; (void)dinv; (void)ok;", "}",
                "void bgk_sol(const double *restrict E, const double *restrict dinv,",
                "             double *restrict b) {", "  (void)E; (void)dinv; (void)b;", "}"]
    body += splu
    body += ["void bgk_out1(double t, const double *restrict x,",
             "              const double *restrict p, double *restrict y) {",
             "  (void)t; (void)x; (void)p; (void)y;", *("  " + x for x in olines), "}"]
    body += ["void bgk_out(const double *restrict tt, const double *restrict x,",
             "             const double *restrict p, double *restrict y) {",
             "  (void)tt; (void)x; (void)p; (void)y;",
             "  for (int l = 0; l < W; l++) {", *("    " + x for x in plines), "  }", "}"]
    body += ["void bgk_brk1(const double *restrict p, double *restrict b) {",
             "  (void)p; (void)b;", *("  " + x for x in blines), "}"]
    nq = npar + len(derive_all)
    src: list[str] = [
        f"/* bg-prognosis batch kernel for model {eqs.name!r}; generated, do not edit */",
        "#include <math.h>",
        f"#define NX {nx}", f"#define NP {npar}", f"#define NY {ny}",
        f"#define NBRK {len(brk)}", f"#define W {lanes}", f"#define NQ {nq}",
        f"#define HAS_SYMJAC {1 if symjac else 0}", f"#define HAS_SPLU {1 if has_splu else 0}",
        "const int bgk_dims[8] = {NX, NP, NY, NBRK, W, HAS_SYMJAC, NQ, HAS_SPLU};",
    ]
    text = "\n".join(body)
    funcs = tuple(sorted(f for f in (*SIMD_FUNCTIONS, "sqrt", "cbrt", "log1p", "expm1", "hypot")
                         if re.search(rf"\b{f}\(", text) or (f == "cos" and "bg_cos(" in text)))
    for f in funcs:
        if f in SIMD_FUNCTIONS:
            args = ", ".join(["double"] * SIMD_FUNCTIONS[f])
            src += ["#ifdef BGK_LIBMVEC", "#pragma omp declare simd notinbranch",
                    f"extern double {f}({args});", "#endif"]
    src += C_HELPERS.splitlines()
    src += body
    return ModelCode("\n".join(src) + "\n", nx, npar, ny, len(brk), symjac, funcs)
