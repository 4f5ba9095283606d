"""Compilation of ARRs into a vectorised evaluator on sampled arrays.

Every ``D(.)`` of a measured expression becomes a Savitzky-Golay smoothing
differentiator (``scipy.signal.savgol_filter``; ``D(D(x))`` as one second-order filter),
every ``Int(.)`` cumulative quadrature from the first sample, to which the storage state's
initial value ``x(0)`` is added, and every observer (a storage state integrated from known
signals) the trapezoidal rule, implicit where its dynamics are linear.  The quadrature
integrates each sample interval exactly for the polynomial of degree ``INT_DEGREE`` (5)
through the neighbouring samples [2]_: sixth order, exact for quintics, the trapezoidal
rule on two samples and a quadratic on three.  The trapezoidal rule it replaces has a gain
error of ``-(w dt)^2/12`` on a sinusoid, -3.3 % at 100 Hz sampled at 1 kHz; this rule's is
-1.9e-4.  The public entry points are re-exported by :mod:`bg_core.residuals`.

References
----------
.. [1] A. Savitzky, M. J. E. Golay, "Smoothing and differentiation of data by simplified
   least squares procedures", *Analytical Chemistry* 36(8) (1964) 1627-1639.
.. [2] W. H. Press, S. A. Teukolsky, W. T. Vetterling, B. P. Flannery, *Numerical
   Recipes: The Art of Scientific Computing*, 3rd ed., Cambridge University Press (2007),
   sec. 4.1 (interpolatory quadrature of Newton-Cotes type).
"""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import sympy

from bg_core.arr import ARRSet
from bg_core.dbg import D, Int, T, initial_symbol
from bg_core.exceptions import DataError

__all__ = ["ResidualEvaluator", "compile_residuals"]


@dataclass(frozen=True, slots=True)
class _Node:
    kind: str  # "D" or "Int"
    symbol: sympy.Symbol  # placeholder
    base: sympy.Expr  # operand (D chains: the innermost operand)
    order: int  # derivative order for D chains
    func: Any
    deps: frozenset[sympy.Symbol]


@dataclass(frozen=True, slots=True)
class _Obs:
    name: str
    states: tuple[sympy.Symbol, ...]
    initial: tuple[sympy.Symbol, ...]
    rate: Any  # f(*args) -> list of rates
    jac: Any  # f(*args) -> nested list (linear case: constant in the states) or None
    offset: Any  # linear case: rates at x = 0
    linear: bool
    deps: frozenset[sympy.Symbol]


@dataclass(frozen=True, eq=False)
class ResidualEvaluator:
    """A compiled, vectorised evaluator of a set of ARRs.

    Build it with :func:`compile_residuals` and reuse it on many records.

    Parameters
    ----------
    model : str
        Model name.
    names : tuple of str
        ARR names, in output order.
    sensors : tuple of str
        Measured signals the ARRs need.
    inputs : tuple of str
        Known inputs the ARRs need (from the record if present, else from the model).
    parameters : tuple of str
        Parameters, with their nominal values in ``values``.
    values : mapping of str to float
        Nominal parameter values.
    initial : tuple of str
        Initial-value symbols the ARRs need (default 0 when not given).
    derivatives : bool
        Whether some ARR needs a derivative (then the sampling must be uniform).
    units : mapping of str to str
        Unit of each sensor and input, where the model gives one.
    input_exprs : mapping of str to sympy.Expr
        Each known input as an expression of ``t`` and parameters.
    """

    model: str
    names: tuple[str, ...]
    sensors: tuple[str, ...]
    inputs: tuple[str, ...]
    parameters: tuple[str, ...]
    values: Mapping[str, float]
    initial: tuple[str, ...]
    derivatives: bool
    units: Mapping[str, str]
    input_exprs: Mapping[str, sympy.Expr]
    _args: tuple[sympy.Symbol, ...] = field(repr=False)
    _nodes: tuple[_Node | _Obs, ...] = field(repr=False)
    _funcs: tuple[Any, ...] = field(repr=False)
    _lifted: tuple[sympy.Expr, ...] = field(repr=False)
    _input_funcs: Mapping[str, Any] = field(repr=False)

    def __call__(
        self,
        t: np.ndarray,
        signals: Mapping[str, np.ndarray],
        *,
        params: Mapping[str, float] | None = None,
        initial: Mapping[str, float] | None = None,
        window: int | None = None,
        polyorder: int = 3,
        scale: bool = False,
    ) -> np.ndarray:
        """Evaluate the ARRs on arrays (no checks: use :func:`evaluate_residuals` for that).

        Parameters
        ----------
        t : numpy.ndarray
            Sample times, increasing (uniform when derivatives are needed), shape ``(n,)``.
        signals : mapping of str to numpy.ndarray
            Every sensor and input of ``sensors``/``inputs`` (inputs may be left out: they
            are computed from the model), each of shape ``(..., n)``.
        params : mapping of str to float, optional
            Parameter values to use instead of the nominal ones.
        initial : mapping of str to float, optional
            Initial values, by state name (``p_L_a``) or symbol (``p_L_a(0)``).
        window : int, optional
            Savitzky-Golay window in samples (odd; default ``max(7, 2*polyorder + 1)``).
        polyorder : int
            Savitzky-Golay polynomial order.
        scale : bool
            Return each ARR's scale (the sum of the absolute values of its terms) instead
            of the residuals.

        Returns
        -------
        numpy.ndarray
            Residuals (or scales), shape ``(n_arrs, ..., n)``.
        """
        from scipy.signal import savgol_filter

        t = np.asarray(t, dtype=float)
        n = t.shape[-1]
        shape = None
        env: dict[sympy.Symbol, Any] = {T: t}
        pv = dict(self.values)
        if params:
            pv.update({k: float(v) for k, v in params.items()})
        for p, v in pv.items():
            env[sympy.Symbol(p)] = v
        for name in self.sensors:
            arr = np.asarray(signals[name], dtype=float)
            env[sympy.Symbol(name)] = arr
            shape = arr.shape if shape is None else np.broadcast_shapes(shape, arr.shape)
        pargs = [pv.get(p, 0.0) for p in self.parameters]
        for name in self.inputs:
            if name in signals:
                env[sympy.Symbol(name)] = np.asarray(signals[name], dtype=float)
            else:
                env[sympy.Symbol(name)] = np.broadcast_to(
                    np.asarray(self._input_funcs[name](t, *pargs), dtype=float), t.shape)
        if shape is None:
            shape = t.shape
        init = dict(initial or {})
        for name in self.initial:
            state = name[:-3]
            v = init.get(name, init.get(state, 0.0))
            env[sympy.Symbol(name)] = float(v)
        if window is None:
            window = max(7, 2 * polyorder + 1)
        if window % 2 == 0:
            window += 1
        # the step of the uniform grid, exact to rounding even with an epoch offset
        dt = float(t[-1] - t[0]) / (n - 1) if n > 1 else 1.0
        quad = None
        for node in self._nodes:
            if isinstance(node, _Obs):
                self._integrate(node, t, env, shape)
                continue
            vals = np.broadcast_to(np.asarray(node.func(*self._argv(env)), dtype=float),
                                   shape)
            if node.kind == "D":
                out = savgol_filter(vals, window, max(polyorder, node.order), deriv=node.order,
                                    delta=dt, axis=-1, mode="interp")
            else:
                if quad is None:
                    quad = _interval_weights(t, INT_DEGREE)
                out = _cumulative_integral(vals, *quad)
            env[node.symbol] = out
        argv = self._argv(env)
        res = np.empty((len(self.names), *shape))
        for i, f in enumerate(self._scale_funcs if scale else self._funcs):
            res[i] = np.broadcast_to(np.asarray(f(*argv), dtype=float), shape)
        return res

    @functools.cached_property
    def _scale_funcs(self) -> tuple[Any, ...]:
        """Functions of each ARR's scale, compiled on first use."""
        return tuple(
            _lambdify(self._args, sympy.Add(*[sympy.Abs(x, evaluate=False)
                                              for x in sympy.Add.make_args(e)],
                                            evaluate=False))
            for e in self._lifted)

    def _argv(self, env: Mapping[sympy.Symbol, Any]) -> list[Any]:
        return [env.get(s, 0.0) for s in self._args]

    def _integrate(self, ob: _Obs, t: np.ndarray, env: dict[sympy.Symbol, Any],
                   shape: tuple[int, ...]) -> None:
        """Integrate an observer on the sample grid (trapezoidal rule).

        Linear dynamics ``dx/dt = A(t) x + b(t)``: ``A`` and ``b`` are evaluated on every
        sample at once and the implicit (A-stable) trapezoidal rule is applied.  Nonlinear
        dynamics: the trapezoidal rule with fixed-point corrector iterations.
        """
        n = t.shape[-1]
        ns = len(ob.states)
        batch = shape[:-1]
        x = np.zeros((*batch, ns, n))
        x0 = np.stack([np.broadcast_to(np.asarray(env[s], dtype=float), batch)
                       for s in ob.initial], axis=-1) if ns else np.zeros((*batch, 0))
        x[..., 0] = x0
        argv = self._argv(env)
        slot = {s: self._args.index(s) for s in ob.states}
        if ob.linear:
            for s in ob.states:
                argv[slot[s]] = np.zeros(shape)
            a_all = np.stack([np.stack([np.broadcast_to(np.asarray(v, dtype=float), shape)
                                        for v in row], axis=-1)
                              for row in ob.jac(*argv)], axis=-2)  # (*batch, n, ns, ns)
            b_all = np.stack([np.broadcast_to(np.asarray(v, dtype=float), shape)
                              for v in ob.offset(*argv)], axis=-1)  # (*batch, n, ns)
            eye = np.eye(ns)
            for k in range(n - 1):
                h = float(t[k + 1] - t[k])
                xk = x[..., k]
                lhs = eye - 0.5 * h * a_all[..., k + 1, :, :]
                rhs = xk + 0.5 * h * (np.einsum("...ij,...j->...i", a_all[..., k, :, :], xk)
                                      + b_all[..., k, :] + b_all[..., k + 1, :])
                x[..., k + 1] = np.linalg.solve(lhs, rhs[..., None])[..., 0]
        else:
            series = [isinstance(v, np.ndarray) and v.ndim and v.shape[-1] == n for v in argv]

            def rate(k: int, xk: np.ndarray) -> np.ndarray:
                loc = [v[..., k] if ser else v for v, ser in zip(argv, series, strict=True)]
                for j, s in enumerate(ob.states):
                    loc[slot[s]] = xk[..., j]
                return np.stack([np.broadcast_to(np.asarray(v, dtype=float), batch)
                                 for v in ob.rate(*loc)], axis=-1)

            for k in range(n - 1):
                h = float(t[k + 1] - t[k])
                xk = x[..., k]
                f0 = rate(k, xk)
                pred = xk + h * f0
                for _ in range(3):  # fixed-point iterations of the trapezoidal rule
                    pred = xk + 0.5 * h * (f0 + rate(k + 1, pred))
                x[..., k + 1] = pred
        for j, s in enumerate(ob.states):
            env[s] = x[..., j, :]


#: Degree of the interpolating polynomial behind every ``Int(.)``: each sample interval is
#: integrated exactly for the polynomial through ``INT_DEGREE + 1`` neighbouring samples
#: (centred where the record allows), a cumulative rule of order ``INT_DEGREE + 1``.  Its
#: gain error on a sinusoid of ``w dt = 2 pi / 10`` (100 Hz at 1 kHz) is 1.9e-4, against
#: 3.3e-2 for the trapezoidal rule and 2.3e-3 for the cubic (degree 3) rule.
INT_DEGREE = 5
#: Largest ``sum |w| / h`` of an interval's weights on a non-uniform grid before it falls
#: back to the trapezoid (the uniform grid's largest is 2.35, at the record's ends).
_MAX_WEIGHT_GAIN = 4.0


def _interval_weights(t: np.ndarray, degree: int) -> tuple[np.ndarray, np.ndarray]:
    """Quadrature weights of every sample interval from an interpolating polynomial.

    The interval ``[t_k, t_k+1]`` is integrated exactly for the polynomial through the
    ``p + 1`` samples ``t_s .. t_s+p`` with ``s = clip(k - (p - 1)//2, 0, n - 1 - p)``
    and ``p = min(degree, n - 1)`` (Newton-Cotes-type weights of a sliding Lagrange
    interpolant; W. H. Press, S. A. Teukolsky, W. T. Vetterling, B. P. Flannery,
    *Numerical Recipes*, 3rd ed., Cambridge University Press 2007, sec. 4.1).  With two
    samples this is the trapezoidal rule, with three a quadratic (Simpson-type) rule.
    Non-uniform grids get their own weights (one small Vandermonde solve per interval, in
    coordinates local to the interval), and an interval whose weights would amplify noise
    (``sum |w| > 4 h``, a tiny step among wide ones) keeps the trapezoid; a uniform grid
    has one set of weights.

    Parameters
    ----------
    t : numpy.ndarray
        Increasing sample times, shape ``(n,)`` with ``n >= 1``.
    degree : int
        Wanted polynomial degree (at least 1).

    Returns
    -------
    start : numpy.ndarray
        Index of the first stencil sample of every interval, shape ``(n - 1,)``.
    weights : numpy.ndarray
        Weights of the stencil samples, shape ``(n - 1, p + 1)`` (in time units).
    """
    n = t.shape[-1]
    if n < 2:
        return np.zeros(0, dtype=np.intp), np.zeros((0, 1))
    p = min(degree, n - 1)
    k = np.arange(n - 1)
    start = np.clip(k - (p - 1) // 2, 0, n - 1 - p)
    h = np.diff(t)
    moments = 1.0 / np.arange(1, p + 2)  # int_0^1 u^j du
    href = float(t[-1] - t[0]) / (n - 1)
    if np.all(np.abs(h - href) <= 1e-9 * abs(href)):
        # uniform: only the offset of the interval within its stencil varies (at the ends)
        w = np.empty((n - 1, p + 1))
        for off in np.unique(k - start):
            u = np.arange(p + 1, dtype=float) - off
            sel = (k - start) == off
            w[sel] = np.linalg.solve(np.vander(u, p + 1, increasing=True).T, moments) * href
        return start, w
    idx = start[:, None] + np.arange(p + 1)[None, :]
    u = (t[idx] - t[:-1, None]) / h[:, None]  # interval -> [0, 1]
    v = np.swapaxes(u[:, :, None] ** np.arange(p + 1)[None, None, :], 1, 2)
    w = np.linalg.solve(v, np.broadcast_to(moments, (n - 1, p + 1))[..., None])[..., 0]
    # noise gain: where the interpolant's weights are large and of alternating sign (a
    # tiny step among wide ones), the interval falls back to the trapezoid; on a uniform
    # grid sum |w| is at most 2.35 h (at the record's ends)
    bad = ~(np.abs(w).sum(axis=1) <= _MAX_WEIGHT_GAIN)
    if np.any(bad):
        off = (k - start)[bad]
        w[bad] = 0.0
        w[np.flatnonzero(bad), off] = 0.5
        w[np.flatnonzero(bad), off + 1] = 0.5
    return start, w * h[:, None]


def _cumulative_integral(y: np.ndarray, start: np.ndarray, weights: np.ndarray
                         ) -> np.ndarray:
    """Cumulative integral from the first sample by the interval weights, along the last axis.

    Parameters
    ----------
    y : numpy.ndarray
        Samples, shape ``(..., n)``.
    start, weights : numpy.ndarray
        From :func:`_interval_weights` on the same grid.

    Returns
    -------
    numpy.ndarray
        ``Int_t0^t_k y``, shape ``(..., n)``, zero at the first sample.
    """
    from scipy.ndimage import correlate1d

    out = np.zeros(y.shape)
    if y.shape[-1] < 2:
        return out
    seg = np.zeros((*y.shape[:-1], y.shape[-1] - 1))
    k = np.arange(start.size)
    offset = k - start
    for off in np.unique(offset):
        # the intervals with one stencil offset are contiguous: slices, not fancy indexing
        sel = np.flatnonzero(offset == off)
        a, b = int(sel[0]), int(sel[-1]) + 1
        if b - a > 16 and np.all(weights[a:b] == weights[a]):  # uniform grid: one filter
            size = weights.shape[1]
            seg[..., a:b] = correlate1d(y, weights[a], axis=-1, mode="constant",
                                        origin=int(off) - size // 2)[..., a:b]
            continue
        for j in range(weights.shape[1]):
            seg[..., a:b] += weights[a:b, j] * y[..., a - off + j: b - off + j]
    np.cumsum(seg, axis=-1, out=out[..., 1:])
    return out


def _lambdify(args: Sequence[sympy.Symbol], expr: Any) -> Any:
    safe = [sympy.Symbol(f"_a{i}") for i in range(len(args))]
    rep = dict(zip(args, safe, strict=True))

    def sub(e: Any) -> Any:
        if isinstance(e, list | tuple):
            return [sub(x) for x in e]
        return e.xreplace(rep) if isinstance(e, sympy.Basic) else e

    body = sub(expr)
    return sympy.lambdify(safe, body, modules="numpy", cse=True, docstring_limit=0)


def compile_residuals(arrs: ARRSet, *, names: Sequence[str] | None = None
                      ) -> ResidualEvaluator:
    """Compile ARRs into a vectorised numeric evaluator.

    Parameters
    ----------
    arrs : ARRSet
        The ARRs (base or extended).
    names : sequence of str, optional
        A subset of ARR names, in the wanted order.

    Returns
    -------
    ResidualEvaluator
        The evaluator (call it on arrays, or pass it to :func:`evaluate_residuals`).

    Examples
    --------
    >>> import numpy as np
    >>> from bg_core.examples import load_example
    >>> from bg_core.arr import derive_arrs
    >>> ev = compile_residuals(derive_arrs(load_example("dc_motor")))
    >>> t = np.linspace(0, 1, 101)
    >>> r = ev(t, {"i_a": np.zeros(101), "w": np.zeros(101)})
    >>> r.shape, float(r[0, 0]), float(r[1, 0])   # U = 24 V, no current, no speed
    ((2, 101), 24.0, 0.0)
    """
    chosen = list(arrs) if names is None else [arrs[n] for n in names]
    dbg = arrs.dbg
    bg = dbg.bg
    sensors = [s.name for s in dbg.sensors]
    exprs = [a.expr for a in chosen]
    used_obs = [o for o in arrs.observers if any(o.name in a.observers for a in chosen)]
    obs_state_syms = {sympy.Symbol(st) for o in used_obs for st in o.states}
    # operator nodes, bottom-up, shared between ARRs
    table: dict[sympy.Expr, sympy.Symbol] = {}
    order: list[tuple[sympy.Expr, sympy.Symbol, str, sympy.Expr, int]] = []
    chain: dict[sympy.Symbol, tuple[sympy.Expr, int]] = {}

    def lift(e: sympy.Expr) -> sympy.Expr:
        if e.is_Atom or not e.has(D, Int):
            return e
        if isinstance(e, D | Int):
            if e in table:
                return table[e]
            inner = lift(e.args[0])
            sym = sympy.Symbol(f"_op{len(order)}")
            kind = "D" if isinstance(e, D) else "Int"
            base, k = inner, 1
            if kind == "D" and isinstance(inner, sympy.Symbol) and inner in chain:
                base, k = chain[inner][0], chain[inner][1] + 1
            if kind == "D":
                chain[sym] = (base, k)
            table[e] = sym
            order.append((e, sym, kind, base, k))
            return sym
        return e.func(*[lift(a) for a in e.args])

    lifted = [lift(e) for e in exprs]
    obs_rates = {o.name: [lift(r) for r in o.rates] for o in used_obs}
    inputs = [u for u in dbg.known_inputs
              if any(sympy.Symbol(u) in e.free_symbols for e in (*lifted, *(
                  r for rs in obs_rates.values() for r in rs)))
              or any(sympy.Symbol(u) in b.free_symbols for _, _, _, b, _ in order)]
    initial = sorted({s.name for e in (*exprs, *(r for o in used_obs for r in o.rates))
                      for s in e.free_symbols if s.name.endswith("(0)")}
                     | {initial_symbol(st).name for o in used_obs for st in o.states})
    params = list(bg.parameters)
    args: list[sympy.Symbol] = [T, *(sympy.Symbol(p) for p in params),
                                *(sympy.Symbol(s) for s in sensors),
                                *(sympy.Symbol(u) for u in dbg.known_inputs),
                                *(sympy.Symbol(x) for x in initial),
                                *sorted(obs_state_syms, key=str),
                                *(sym for _, sym, _, _, _ in order)]
    # nodes in dependency order: operator nodes and observers
    pending: list[tuple[str, Any]] = [("op", o) for o in order] + [("obs", o) for o in used_obs]
    done: set[sympy.Symbol] = set()
    provided = {s for s in args if not s.name.startswith("_op")} - obs_state_syms
    nodes: list[_Node | _Obs] = []
    while pending:
        progress = False
        for item in list(pending):
            kind, obj = item
            if kind == "op":
                _, sym, okind, base, k = obj
                deps = base.free_symbols
            else:
                deps = {s for r in obs_rates[obj.name] for s in r.free_symbols} \
                    - {sympy.Symbol(st) for st in obj.states}
            if not deps <= provided | done:
                continue
            pending.remove(item)
            progress = True
            if kind == "op":
                _, sym, okind, base, k = obj
                nodes.append(_Node(okind, sym, base, k, _lambdify(args, base),
                                   frozenset(deps)))
                done.add(sym)
            else:
                nodes.append(_compile_observer(obj, obs_rates[obj.name], args))
                done |= {sympy.Symbol(st) for st in obj.states}
        if not progress:  # pragma: no cover - cyclic operator/observer dependencies
            raise DataError(f"model {arrs.model!r}: the ARRs' operators and observers depend "
                            "on each other in a cycle and cannot be evaluated")
    funcs = tuple(_lambdify(args, e) for e in lifted)
    pvals = {p: float(bg.parameters[p].value) for p in params}
    units: dict[str, str] = {s.name: s.unit for s in dbg.sensors if s.unit}
    for u in dbg.known_inputs:
        unit = bg.inputs[u].unit
        if unit:
            units[u] = unit
    input_exprs = {u: bg.inputs[u].expr for u in dbg.known_inputs}
    psyms = [sympy.Symbol(p) for p in params]
    input_funcs = {u: sympy.lambdify([T, *psyms], input_exprs[u], modules="numpy",
                                     docstring_limit=0) for u in dbg.known_inputs}
    used_sensors = [s for s in sensors if any(
        sympy.Symbol(s) in e.free_symbols for e in (*lifted, *(n.base for n in nodes
                                                               if isinstance(n, _Node)),
                                                     *(r for rs in obs_rates.values()
                                                       for r in rs)))]
    return ResidualEvaluator(
        model=arrs.model, names=tuple(a.name for a in chosen), sensors=tuple(used_sensors),
        inputs=tuple(inputs), parameters=tuple(params), values=pvals,
        initial=tuple(initial), derivatives=any(o[2] == "D" for o in order),
        units=units, input_exprs=input_exprs, _args=tuple(args), _nodes=tuple(nodes),
        _funcs=funcs, _lifted=tuple(lifted), _input_funcs=input_funcs)


def _compile_observer(ob: Any, rates: Sequence[sympy.Expr], args: Sequence[sympy.Symbol]
                      ) -> _Obs:
    states = tuple(sympy.Symbol(s) for s in ob.states)
    rates = list(rates)
    jac = sympy.Matrix(rates).jacobian(states) if states else sympy.zeros(0, 0)
    linear = not any(e.has(*states) for e in jac)
    offset = [r.xreplace({s: 0 for s in states}) for r in rates]
    return _Obs(ob.name, states, tuple(initial_symbol(s) for s in ob.states),
                _lambdify(args, rates),
                _lambdify(args, [list(jac.row(i)) for i in range(jac.shape[0])]) if linear
                else None,
                _lambdify(args, offset) if linear else None, linear,
                frozenset({s for r in rates for s in r.free_symbols} - set(states)))
