"""Residual evaluation on sampled data, thresholds, coherence vector and isolation.

An ARR is evaluated on a record (a time column and named signals) by a compiled,
vectorised evaluator: every ``D(.)`` of a measured expression by a Savitzky-Golay
smoothing differentiator (``scipy.signal.savgol_filter``; ``D(D(x))`` as one second-order
filter), every ``Int(.)`` by cumulative trapezoidal quadrature from the first sample, to
which the storage state's initial value ``x(0)`` is added, and every observer (a storage
state integrated from known signals) by the trapezoidal rule, implicit where its dynamics
are linear.  Known inputs come from the record when it has a column for them, otherwise
from the model's expression of time.  Signals may carry leading batch dimensions (many runs
at once, time last).

Thresholds are fixed (from nominal records: ``k`` standard deviations, or a quantile that
sets the false-alarm rate) or adaptive (from the parameter tolerances, by first-order
sensitivities of each ARR, ``a(t) = sum |dr/dtheta| * tol * |theta|``, REFERENCES B.6).
The coherence vector is ``|r_j(t)| > threshold_j(t)``; isolation compares it with the rows
of the fault signature matrix.

Bad data never give a silently wrong residual: NaN or infinite values, unsorted or
duplicate times, gaps in uniform sampling, missing columns and unit mismatches raise a
:class:`~bg_core.exceptions.DataError` that names the column and row, unless
``repair=True`` asks for an explicit, reported repair (sort, drop duplicates, interpolate,
resample); extra columns are ignored and reported.

References
----------
.. [1] A. Savitzky, M. J. E. Golay, "Smoothing and differentiation of data by simplified
   least squares procedures", *Analytical Chemistry* 36(8) (1964) 1627-1639.
.. [2] M. A. Djeziri, R. Merzouki, B. Ould Bouamama, G. Dauphin-Tanguy, "Robust fault
   diagnosis by using bond graph approach", *IEEE/ASME Trans. Mechatronics* 12(6) (2007)
   599-611 (adaptive thresholds from parameter uncertainty).
.. [3] A. K. Samantaray, B. Ould Bouamama, *Model-based Process Supervision*, Springer
   2008, ch. 5 (coherence vector, isolation).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import sympy

from bg_core.arr import ARRSet, linear_operator
from bg_core.dbg import D, Int, T, initial_symbol
from bg_core.exceptions import DataError
from bg_core.fsm import FaultSignatureMatrix

__all__ = [
    "ResidualEvaluator",
    "ResidualResult",
    "Thresholds",
    "AdaptiveThresholds",
    "Coherence",
    "Isolation",
    "compile_residuals",
    "evaluate_residuals",
    "fixed_thresholds",
    "adaptive_thresholds",
    "coherence",
    "isolate",
    "isolation_over_time",
]


def _ro(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a)
    a.flags.writeable = False
    return a


# ----------------------------------------------------------------------------------
# Compilation
# ----------------------------------------------------------------------------------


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
    _cache: dict[str, Any] = field(repr=False)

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
        from scipy.integrate import cumulative_trapezoid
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
        dt = float(t[1] - t[0]) if n > 1 else 1.0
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
                out = cumulative_trapezoid(vals, t, axis=-1, initial=0.0)
            env[node.symbol] = out
        argv = self._argv(env)
        res = np.empty((len(self.names), *shape))
        for i, f in enumerate(self._scale_funcs() if scale else self._funcs):
            res[i] = np.broadcast_to(np.asarray(f(*argv), dtype=float), shape)
        return res

    def _scale_funcs(self) -> tuple[Any, ...]:
        """Functions of each ARR's scale, compiled on first use."""
        if "scale" not in self._cache:
            self._cache["scale"] = tuple(
                _lambdify(self._args, sympy.Add(*[sympy.Abs(x, evaluate=False)
                                                  for x in sympy.Add.make_args(e)],
                                                evaluate=False))
                for e in self._lifted)
        return self._cache["scale"]  # type: ignore[no-any-return]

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
        _funcs=funcs, _lifted=tuple(lifted), _input_funcs=input_funcs, _cache={})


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


# ----------------------------------------------------------------------------------
# Evaluation on a record, with checks
# ----------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class ResidualResult:
    """Residuals evaluated on one record.

    Parameters
    ----------
    model : str
        Model name.
    t : numpy.ndarray
        Sample times (read-only).
    names : tuple of str
        ARR names.
    values : numpy.ndarray
        Residuals, shape ``(n_samples, n_arrs)`` (read-only).
    scale : numpy.ndarray or None
        Sum of the absolute values of each ARR's terms, same shape (for a relative
        residual ``values/scale``), when asked for.
    input_sources : mapping of str to str
        Each known input: ``"data"`` or ``"model"``.
    ignored : tuple of str
        Columns of the record that no ARR uses.
    notes : tuple of str
        What was assumed or repaired (initial values, sorting, interpolation...).
    """

    model: str
    t: np.ndarray
    names: tuple[str, ...]
    values: np.ndarray
    scale: np.ndarray | None
    input_sources: Mapping[str, str]
    ignored: tuple[str, ...]
    notes: tuple[str, ...]

    def __getitem__(self, name: str) -> np.ndarray:
        """One residual by name.

        Parameters
        ----------
        name : str
            ARR name.

        Returns
        -------
        numpy.ndarray
            The residual over time.
        """
        return self.values[:, self.names.index(name)]

    def to_frame(self) -> Any:
        """The residuals as a pandas DataFrame (``t`` and one column per ARR).

        Returns
        -------
        pandas.DataFrame
            With ``attrs["notes"]`` and ``attrs["model"]``.
        """
        import pandas as pd

        df = pd.DataFrame(self.values, columns=list(self.names))
        df.insert(0, "t", self.t)
        df.attrs["model"] = self.model
        df.attrs["notes"] = list(self.notes)
        return df


def _columns(data: Any) -> tuple[dict[str, np.ndarray], dict[str, str], list[str]]:
    """Columns of a DataFrame or mapping as float arrays, units from attrs, order."""
    units: dict[str, str] = {}
    if hasattr(data, "columns") and hasattr(data, "attrs"):
        units = dict(data.attrs.get("units", {}) or {})
        names = [str(c) for c in data.columns]
        raw = {str(c): data[c].to_numpy() for c in data.columns}
    elif isinstance(data, Mapping):
        names = [str(k) for k in data]
        raw = {str(k): np.asarray(v) for k, v in data.items()}
    else:
        raise DataError(f"data: expected a pandas DataFrame or a mapping of column name to "
                        f"array, found {type(data).__name__}")
    out = {}
    for k, v in raw.items():
        try:
            a = np.asarray(v, dtype=float)
        except (TypeError, ValueError):
            raise DataError(f"data: column {k!r} is not numeric (found {np.asarray(v).dtype})"
                            ) from None
        out[k] = a
    return out, units, names


def _norm_unit(u: str | None) -> str | None:
    return None if u is None else u.replace(" ", "").replace("**", "^")


def evaluate_residuals(
    arrs: ARRSet | ResidualEvaluator,
    data: Any,
    *,
    time: str = "t",
    params: Mapping[str, float] | None = None,
    initial: Mapping[str, float] | None = None,
    window: int | None = None,
    polyorder: int = 3,
    units: Mapping[str, str] | None = None,
    repair: bool = False,
    extra: str = "ignore",
    scale: bool = False,
) -> ResidualResult:
    """Evaluate every ARR on a record of sampled signals.

    Parameters
    ----------
    arrs : ARRSet or ResidualEvaluator
        The ARRs, or an evaluator compiled once with :func:`compile_residuals`.
    data : pandas.DataFrame or mapping of str to array
        A time column and one column per sensor (and optionally per known input).  Units
        may be given in ``data.attrs["units"]`` (as simulations write them) or ``units``.
    time : str
        Name of the time column.
    params : mapping of str to float, optional
        Parameter values other than the nominal ones.
    initial : mapping of str to float, optional
        Initial values of integrated states (by state name); 0 where not given (reported).
    window : int, optional
        Savitzky-Golay window in samples.
    polyorder : int
        Savitzky-Golay polynomial order.
    units : mapping of str to str, optional
        Units of the columns (override ``data.attrs``).
    repair : bool
        Repair bad time columns and NaNs instead of failing: sort by time, drop duplicate
        times (keeping the first), interpolate NaN values over time, and resample to a
        uniform grid when derivatives are needed.  Every repair is reported in ``notes``.
    extra : str
        ``"ignore"`` (default; reported in ``ignored``) or ``"error"`` for columns that no
        ARR uses.
    scale : bool
        Also compute each ARR's scale (sum of absolute term values).

    Returns
    -------
    ResidualResult
        Residuals over time, with what was assumed and repaired.

    Raises
    ------
    DataError
        On a missing time or signal column, a non-numeric column, NaN or infinite values,
        unsorted or duplicate times, non-uniform sampling where derivatives are needed, too
        few samples for the differentiator, a unit that differs from the model's, or an
        extra column with ``extra="error"``; each message names the column and the row.

    Examples
    --------
    >>> import numpy as np
    >>> from bg_core.examples import load_example
    >>> from bg_core.arr import derive_arrs
    >>> arrs = derive_arrs(load_example("dc_motor"))
    >>> t = np.linspace(0, 1, 101)
    >>> res = evaluate_residuals(arrs, {"t": t, "i_a": np.zeros(101), "w": np.zeros(101)})
    >>> res.names, res.input_sources["U"]
    (('ARR_j_a', 'ARR_j_m'), 'model')
    """
    ev = arrs if isinstance(arrs, ResidualEvaluator) else compile_residuals(arrs)
    if extra not in ("ignore", "error"):
        raise DataError(f"extra must be 'ignore' or 'error', found {extra!r}")
    cols, data_units, order = _columns(data)
    if units:
        data_units.update(units)
    notes: list[str] = []
    if time not in cols:
        raise DataError(f"data: no time column {time!r} (columns: {', '.join(order)})")
    t = cols[time]
    if t.ndim != 1:
        raise DataError(f"data: time column {time!r} must be one-dimensional")
    missing = [s for s in ev.sensors if s not in cols]
    if missing:
        raise DataError(
            f"data: missing column {missing[0]!r} (sensor of model {ev.model!r}"
            f"{', unit ' + ev.units[missing[0]] if missing[0] in ev.units else ''}); "
            f"the ARRs need {', '.join(ev.sensors)}")
    use = [*ev.sensors, *(u for u in ev.inputs if u in cols)]
    ignored = tuple(c for c in order if c != time and c not in use)
    if ignored and extra == "error":
        raise DataError(f"data: column {ignored[0]!r} is not a sensor or input the ARRs use "
                        f"(expected {', '.join((*ev.sensors, *ev.inputs))})")
    for c in use:
        want, got = _norm_unit(ev.units.get(c)), _norm_unit(data_units.get(c))
        if want and got and want != got:
            raise DataError(f"data: column {c!r} is in {data_units[c]!r} but the model "
                            f"measures it in {ev.units[c]!r}; convert the column first")
    if not data_units:
        notes.append("the record carries no units; units were not checked")
    sig = {c: cols[c] for c in use}
    for c, a in sig.items():
        if a.shape != t.shape:
            raise DataError(f"data: column {c!r} has {a.shape[0] if a.ndim else 0} values, "
                            f"the time column {t.shape[0]}")
    t, sig = _check_time(t, sig, time, repair, ev.derivatives, notes)
    for c, a in sig.items():
        bad = ~np.isfinite(a)
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            what = "NaN" if np.isnan(a[k]) else "infinite"
            if not repair or np.isinf(a[k]):
                raise DataError(
                    f"data: column {c!r} is {what} at row {k} (t = {t[k]:.6g}); fill or drop "
                    "the bad values first, or pass repair=True to interpolate NaNs")
            good = ~bad
            if good.sum() < 2:
                raise DataError(f"data: column {c!r} has fewer than 2 valid values")
            sig[c] = np.interp(t, t[good], a[good])
            notes.append(f"column {c!r}: {int(bad.sum())} NaN value(s) interpolated over time")
    w = window if window is not None else max(7, 2 * polyorder + 1)
    if ev.derivatives and t.size < w:
        raise DataError(f"data: {t.size} samples, but the differentiator needs at least "
                        f"{w} (the Savitzky-Golay window)")
    if ev.initial:
        given = set(initial or {})
        assumed = [x for x in ev.initial if x not in given and x[:-3] not in given]
        if assumed:
            notes.append(f"initial values assumed 0: {', '.join(assumed)}")
    sources = {u: ("data" if u in sig else "model") for u in ev.inputs}
    if any(v == "model" for v in sources.values()):
        notes.append("inputs computed from the model: "
                     + ", ".join(u for u, v in sources.items() if v == "model"))
    vals = ev(t, sig, params=params, initial=initial, window=window, polyorder=polyorder)
    sc = None
    if scale:
        sc = ev(t, sig, params=params, initial=initial, window=window, polyorder=polyorder,
                scale=True)
    return ResidualResult(ev.model, _ro(t), ev.names, _ro(vals.T), None if sc is None
                          else _ro(sc.T), sources, ignored, tuple(notes))


def _check_time(t: np.ndarray, sig: dict[str, np.ndarray], name: str, repair: bool,
                uniform: bool, notes: list[str]) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    if t.size == 0:
        raise DataError(f"data: time column {name!r} is empty")
    bad = ~np.isfinite(t)
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        if not repair:
            raise DataError(f"data: time column {name!r} is not finite at row {k}; "
                            "drop that row, or pass repair=True")
        keep = ~bad
        t = t[keep]
        sig = {c: a[keep] for c, a in sig.items()}
        notes.append(f"{int(bad.sum())} row(s) with a non-finite time dropped")
    d = np.diff(t)
    if np.any(d < 0):
        k = int(np.flatnonzero(d < 0)[0]) + 1
        if not repair:
            raise DataError(f"data: time column {name!r} is not sorted: row {k} "
                            f"(t = {t[k]:.6g}) comes after t = {t[k - 1]:.6g}; sort the "
                            "record, or pass repair=True")
        idx = np.argsort(t, kind="stable")
        t = t[idx]
        sig = {c: a[idx] for c, a in sig.items()}
        notes.append("record sorted by time")
        d = np.diff(t)
    if np.any(d == 0):
        k = int(np.flatnonzero(d == 0)[0]) + 1
        if not repair:
            raise DataError(f"data: time column {name!r} has a duplicate time at row {k} "
                            f"(t = {t[k]:.6g}); drop duplicates, or pass repair=True")
        keep = np.concatenate([[True], d != 0])
        notes.append(f"{int((~keep).sum())} duplicate time(s) dropped (first kept)")
        t = t[keep]
        sig = {c: a[keep] for c, a in sig.items()}
        d = np.diff(t)
    if t.size < 2:
        raise DataError(f"data: time column {name!r} has fewer than 2 distinct samples")
    if uniform:
        step = float(np.median(d))
        dev = np.abs(d - step) > 1e-6 * step + 1e-12
        if dev.any():
            k = int(np.flatnonzero(dev)[0]) + 1
            if not repair:
                raise DataError(
                    f"data: time column {name!r}: sampling is not uniform: the step before "
                    f"row {k} (t = {t[k]:.6g}) is {d[k - 1]:.6g} s, the median step "
                    f"{step:.6g} s (a gap or jitter); the differentiator needs uniform "
                    "sampling: resample, or pass repair=True")
            grid = t[0] + step * np.arange(int(round((t[-1] - t[0]) / step)) + 1)
            grid = grid[grid <= t[-1] + 1e-9 * step]
            sig = {c: np.interp(grid, t, a) for c, a in sig.items()}
            notes.append(f"resampled to a uniform step of {step:.6g} s "
                         f"({t.size} -> {grid.size} samples, linear interpolation)")
            t = grid
    return t, sig


# ----------------------------------------------------------------------------------
# Thresholds, coherence, isolation
# ----------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Thresholds:
    """Fixed residual thresholds.

    Parameters
    ----------
    names : tuple of str
        ARR names.
    values : numpy.ndarray
        One threshold per ARR (read-only).
    method : str
        ``"k-sigma"`` or ``"quantile"``.
    k : float or None
        The k of ``|mean| + k*std``.
    false_alarm_rate : float or None
        The per-sample false-alarm rate of the quantile method.
    samples : int
        Nominal samples used.
    """

    names: tuple[str, ...]
    values: np.ndarray
    method: str
    k: float | None
    false_alarm_rate: float | None
    samples: int

    def to_dict(self) -> dict[str, float]:
        """ARR name to threshold (the format of ``prognosis residuals --thresholds``).

        Returns
        -------
        dict
            The thresholds.
        """
        return {n: float(v) for n, v in zip(self.names, self.values, strict=True)}


@dataclass(frozen=True, eq=False)
class AdaptiveThresholds:
    """Time-varying thresholds from parameter tolerances (and a fixed noise margin).

    Parameters
    ----------
    t : numpy.ndarray
        Sample times.
    names : tuple of str
        ARR names.
    values : numpy.ndarray
        Thresholds, shape ``(n_samples, n_arrs)`` (read-only).
    tolerances : mapping of str to float
        Relative tolerance used for each parameter.
    noise : numpy.ndarray
        The fixed margin added to each ARR's threshold.
    """

    t: np.ndarray
    names: tuple[str, ...]
    values: np.ndarray
    tolerances: Mapping[str, float]
    noise: np.ndarray


def _stack(nominal: Any) -> tuple[tuple[str, ...] | None, np.ndarray]:
    if isinstance(nominal, ResidualResult):
        return nominal.names, np.asarray(nominal.values)
    if isinstance(nominal, np.ndarray):
        return None, nominal.reshape(-1, nominal.shape[-1])
    items = list(nominal)
    if not items:
        raise DataError("fixed_thresholds: no nominal records given")
    names = None
    parts = []
    for it in items:
        n, v = _stack(it)
        if names is None:
            names = n
        elif n is not None and n != names:
            raise DataError("fixed_thresholds: the nominal records have different ARRs")
        parts.append(v)
    return names, np.concatenate(parts, axis=0)


def fixed_thresholds(
    nominal: ResidualResult | Sequence[ResidualResult] | np.ndarray,
    *,
    k: float = 3.0,
    false_alarm_rate: float | None = None,
    skip: int = 0,
    names: Sequence[str] | None = None,
) -> Thresholds:
    """Fixed thresholds from residuals of fault-free (nominal) records.

    Parameters
    ----------
    nominal : ResidualResult, sequence of them, or numpy.ndarray
        Nominal residuals (arrays: ``(samples, n_arrs)``).
    k : float
        Threshold ``|mean| + k*std`` per ARR (k-sigma rule).
    false_alarm_rate : float, optional
        If given, the threshold is instead the ``1 - false_alarm_rate`` quantile of
        ``|r|``, so that a nominal sample exceeds it with that probability.
    skip : int
        Samples to drop at the start of each record (filter start-up).
    names : sequence of str, optional
        ARR names, when ``nominal`` is an array.

    Returns
    -------
    Thresholds
        One threshold per ARR.

    Raises
    ------
    DataError
        On no data, NaN residuals, or a rate outside (0, 1).

    References
    ----------
    .. [1] Samantaray and Ould Bouamama, *Model-based Process Supervision*, 2008, ch. 5.

    Examples
    --------
    >>> import numpy as np
    >>> r = np.random.default_rng(0).normal(0.0, 0.1, size=(20000, 2))
    >>> th = fixed_thresholds(r, k=3.0, names=["a", "b"])
    >>> [round(float(v), 1) for v in th.values]
    [0.3, 0.3]
    """
    nm, vals = _stack(nominal)
    if skip:
        if isinstance(nominal, ResidualResult):
            vals = vals[skip:]
        elif not isinstance(nominal, np.ndarray):
            vals = np.concatenate([_stack(x)[1][skip:] for x in nominal], axis=0)
    if vals.size == 0:
        raise DataError("fixed_thresholds: no nominal samples")
    if not np.all(np.isfinite(vals)):
        raise DataError("fixed_thresholds: the nominal residuals contain NaN or inf values")
    names_t = tuple(names) if names is not None else nm
    if names_t is None:
        names_t = tuple(f"r{i + 1}" for i in range(vals.shape[1]))
    if false_alarm_rate is not None:
        if not 0 < false_alarm_rate < 1:
            raise DataError(f"false_alarm_rate must be in (0, 1), found {false_alarm_rate}")
        thr = np.quantile(np.abs(vals), 1.0 - false_alarm_rate, axis=0)
        return Thresholds(names_t, _ro(thr), "quantile", None, false_alarm_rate,
                          vals.shape[0])
    thr = np.abs(vals.mean(axis=0)) + k * vals.std(axis=0)
    return Thresholds(names_t, _ro(thr), "k-sigma", k, None, vals.shape[0])


def _param_derivative(expr: sympy.Expr, theta: sympy.Symbol,
                      consts: frozenset[sympy.Symbol]) -> sympy.Expr:
    """d expr / d theta, with D and Int treated as linear operators."""
    if not expr.has(D, Int):
        return sympy.diff(expr, theta)
    if isinstance(expr, D | Int):
        return linear_operator(type(expr), _param_derivative(expr.args[0], theta, consts),
                               consts)
    if isinstance(expr, sympy.Add):
        return sympy.Add(*[_param_derivative(a, theta, consts) for a in expr.args])
    if isinstance(expr, sympy.Mul):
        out = []
        args = expr.args
        for i, a in enumerate(args):
            da = _param_derivative(a, theta, consts)
            if da != 0:
                out.append(sympy.Mul(*args[:i], da, *args[i + 1:]))
        return sympy.Add(*out)
    # a function of operator terms: chain rule through dummies
    reps = {o: sympy.Dummy("op") for o in expr.atoms(D, Int)}
    inner = expr.xreplace(reps)
    back = {v: k for k, v in reps.items()}
    out = sympy.diff(inner, theta).xreplace(back)
    for o, dmy in reps.items():
        out += sympy.diff(inner, dmy).xreplace(back) * _param_derivative(o, theta, consts)
    return out


def adaptive_thresholds(
    arrs: ARRSet,
    data: Any,
    *,
    tolerances: Mapping[str, float] | None = None,
    noise: float | Sequence[float] = 0.0,
    time: str = "t",
    **kwargs: Any,
) -> AdaptiveThresholds:
    """Adaptive thresholds from parameter tolerances (first-order sensitivities).

    For each ARR ``r(theta)`` and each parameter ``theta`` with a relative tolerance
    ``tol``, the threshold grows by ``|dr/dtheta(t)| * tol * |theta|`` evaluated on the
    record; a fixed ``noise`` margin is added.  This is the bond-graph LFT recipe of
    Djeziri et al. (2007) in its first-order form.

    Parameters
    ----------
    arrs : ARRSet
        The ARRs.
    data : pandas.DataFrame or mapping
        The record (as for :func:`evaluate_residuals`).
    tolerances : mapping of str to float, optional
        Relative tolerance per parameter (default: the model's ``tolerance`` metadata;
        parameters without one count as exact).
    noise : float or sequence of float
        Fixed margin, one value or one per ARR.
    time : str
        Time column.
    **kwargs
        Passed to :func:`evaluate_residuals` (``window``, ``repair``, ``initial``...).

    Returns
    -------
    AdaptiveThresholds
        Thresholds over time.

    Raises
    ------
    DataError
        As :func:`evaluate_residuals`, or on a tolerance for an unknown parameter.

    References
    ----------
    .. [1] Djeziri, Merzouki, Ould Bouamama, Dauphin-Tanguy, *IEEE/ASME Trans.
       Mechatronics* 12(6) (2007) 599-611.
    """
    bg = arrs.dbg.bg
    tols = dict(tolerances) if tolerances is not None else {
        p.name: p.tolerance for p in bg.parameters.values() if p.tolerance}
    bad = [p for p in tols if p not in bg.parameters]
    if bad:
        raise DataError(f"tolerances: {bad[0]!r} is not a parameter of {arrs.model!r}")
    consts = frozenset(sympy.Symbol(p) for p in bg.parameters)
    names = arrs.names
    sens_arrs = []
    keys: list[tuple[int, str]] = []
    for i, a in enumerate(arrs):
        for p in a.parameters:
            if tols.get(p):
                d = _param_derivative(a.expr, sympy.Symbol(p), consts)
                if d != 0:
                    keys.append((i, p))
                    sens_arrs.append(type(a)(**{**_fields(a), "name": f"d{i}_{p}",
                                                "expr": d}))
    base = evaluate_residuals(arrs, data, time=time, **kwargs)
    n = base.t.size
    values = np.zeros((n, len(names)))
    if sens_arrs:
        sub = ARRSet(arrs.model, tuple(sens_arrs), arrs.kind, arrs.causality,
                     arrs.structural_redundancy, (), (), 0, arrs.dbg, arrs.observers)
        s = evaluate_residuals(sub, data, time=time, **kwargs)
        for j, (i, p) in enumerate(keys):
            values[:, i] += np.abs(s.values[:, j]) * tols[p] * abs(bg.parameters[p].value)
    nz = np.broadcast_to(np.asarray(noise, dtype=float), (len(names),))
    values += nz
    return AdaptiveThresholds(base.t, names, _ro(values),
                              dict((p, float(v)) for p, v in tols.items()), _ro(nz.copy()))


def _fields(a: Any) -> dict[str, Any]:
    return {f: getattr(a, f) for f in a.__dataclass_fields__}


@dataclass(frozen=True, eq=False)
class Coherence:
    """The coherence vector over time: which residuals exceed their thresholds.

    Parameters
    ----------
    t : numpy.ndarray
        Sample times.
    names : tuple of str
        ARR names.
    values : numpy.ndarray
        Booleans, shape ``(n_samples, n_arrs)`` (read-only).
    """

    t: np.ndarray
    names: tuple[str, ...]
    values: np.ndarray

    def first_alarm(self) -> dict[str, float | None]:
        """Time of each residual's first alarm.

        Returns
        -------
        dict
            ARR name to the first alarm time, or None.
        """
        out: dict[str, float | None] = {}
        for j, n in enumerate(self.names):
            idx = np.flatnonzero(self.values[:, j])
            out[n] = float(self.t[idx[0]]) if idx.size else None
        return out

    def to_frame(self) -> Any:
        """The coherence vector as a pandas DataFrame of 0/1 columns.

        Returns
        -------
        pandas.DataFrame
            ``t`` and one column per ARR.
        """
        import pandas as pd

        df = pd.DataFrame(self.values.astype(int), columns=list(self.names))
        df.insert(0, "t", self.t)
        return df


def coherence(
    residuals: ResidualResult,
    thresholds: Thresholds | AdaptiveThresholds | Mapping[str, float],
    *,
    persistence: int = 1,
) -> Coherence:
    """The coherence vector ``c_j(t) = |r_j(t)| > threshold_j(t)``.

    Parameters
    ----------
    residuals : ResidualResult
        Evaluated residuals.
    thresholds : Thresholds, AdaptiveThresholds or mapping of str to float
        Fixed, adaptive, or ARR name to threshold.
    persistence : int
        An alarm needs this many consecutive samples above the threshold (1: none).

    Returns
    -------
    Coherence
        Booleans over time.

    Raises
    ------
    DataError
        If a residual has no threshold, or adaptive thresholds are on other samples.

    Examples
    --------
    >>> import numpy as np
    >>> res = ResidualResult("m", np.arange(4.0), ("r",), np.array([[0.], [2.], [2.], [0.]]),
    ...                      None, {}, (), ())
    >>> coherence(res, {"r": 1.0}, persistence=2).values[:, 0].tolist()
    [False, False, True, False]
    """
    r = np.abs(residuals.values)
    if isinstance(thresholds, AdaptiveThresholds):
        if thresholds.values.shape != r.shape or tuple(thresholds.names) != residuals.names:
            raise DataError("coherence: the adaptive thresholds were computed on another "
                            "record or ARR set")
        thr = thresholds.values
    else:
        tmap = thresholds.to_dict() if isinstance(thresholds, Thresholds) else dict(thresholds)
        missing = [n for n in residuals.names if n not in tmap]
        if missing:
            raise DataError(f"coherence: no threshold for {missing[0]!r} (thresholds for: "
                            f"{', '.join(tmap) or 'none'})")
        thr = np.array([float(tmap[n]) for n in residuals.names])
    over = r > thr
    if persistence > 1:
        run = np.zeros(over.shape[1], dtype=int)
        out = np.zeros_like(over)
        for k in range(over.shape[0]):
            run = np.where(over[k], run + 1, 0)
            out[k] = run >= persistence
        over = out
    return Coherence(residuals.t, residuals.names, _ro(over))


@dataclass(frozen=True, slots=True)
class Isolation:
    """The diagnosis for one coherence vector.

    Parameters
    ----------
    status : str
        ``"normal"`` (no alarm), ``"isolated"`` (one candidate, isolable),
        ``"ambiguous"`` (several candidates with that signature), ``"unexplained"`` (no
        single fault has that signature).
    candidates : tuple of str
        Faults whose signature equals the coherence vector.
    consistent : tuple of str
        Faults whose signature covers every alarm (candidates when some residuals have not
        reacted yet).
    pattern : tuple of int
        The coherence vector, in the FSM's residual order.
    """

    status: str
    candidates: tuple[str, ...]
    consistent: tuple[str, ...]
    pattern: tuple[int, ...]


def isolate(vector: Mapping[str, int | bool] | Sequence[int | bool],
            fsm: FaultSignatureMatrix) -> Isolation:
    """Compare a coherence vector with the rows of a fault signature matrix.

    Parameters
    ----------
    vector : mapping of str to int, or sequence of int
        The coherence vector, by ARR name or in the FSM's residual order.
    fsm : FaultSignatureMatrix
        The signature matrix.

    Returns
    -------
    Isolation
        Status, exact candidates and consistent faults (single-fault hypothesis).

    Raises
    ------
    DataError
        If the vector does not match the FSM's residuals.

    Examples
    --------
    >>> from bg_core.examples import load_example
    >>> from bg_core.arr import derive_arrs
    >>> from bg_core.fsm import fault_signature_matrix
    >>> fsm = fault_signature_matrix(derive_arrs(load_example("dc_motor")))
    >>> isolate({"ARR_j_a": 1, "ARR_j_m": 0}, fsm).candidates
    ('Ra', 'La', 'U')
    """
    if isinstance(vector, Mapping):
        missing = [n for n in fsm.residuals if n not in vector]
        if missing:
            raise DataError(f"isolate: the coherence vector has no value for {missing[0]!r}")
        c = np.array([bool(vector[n]) for n in fsm.residuals])
    else:
        c = np.asarray(vector, dtype=bool)
        if c.shape != (len(fsm.residuals),):
            raise DataError(f"isolate: expected {len(fsm.residuals)} values (one per residual"
                            f" of the FSM), found {c.size}")
    pattern = tuple(int(x) for x in c)
    if not c.any():
        return Isolation("normal", (), (), pattern)
    eq = (fsm.matrix == c).all(axis=1)
    cands = tuple(f for f, e in zip(fsm.faults, eq, strict=True) if e)
    cover = (fsm.matrix | ~c).all(axis=1) & fsm.mb
    consistent = tuple(f for f, e in zip(fsm.faults, cover, strict=True) if e)
    if not cands:
        status = "unexplained"
    elif len(cands) == 1:
        status = "isolated"
    else:
        status = "ambiguous"
    return Isolation(status, cands, consistent, pattern)


@dataclass(frozen=True, eq=False)
class IsolationTrace:
    """Isolation over time (run-length encoded by coherence pattern).

    Parameters
    ----------
    segments : tuple of (float, float, Isolation)
        Start time, end time and diagnosis of each run of equal coherence vectors.
    """

    segments: tuple[tuple[float, float, Isolation], ...]

    def to_frame(self) -> Any:
        """The segments as a pandas DataFrame.

        Returns
        -------
        pandas.DataFrame
            ``t_start``, ``t_end``, ``pattern``, ``status``, ``candidates``.
        """
        import pandas as pd

        return pd.DataFrame([{"t_start": a, "t_end": b,
                              "pattern": "".join(str(x) for x in iso.pattern),
                              "status": iso.status, "candidates": ", ".join(iso.candidates)}
                             for a, b, iso in self.segments])


def isolation_over_time(coh: Coherence, fsm: FaultSignatureMatrix) -> IsolationTrace:
    """Isolate every run of equal coherence vectors of a record.

    Parameters
    ----------
    coh : Coherence
        The coherence vector over time (its residuals must include the FSM's).
    fsm : FaultSignatureMatrix
        The signature matrix.

    Returns
    -------
    IsolationTrace
        One diagnosis per run.

    Raises
    ------
    DataError
        If a residual of the FSM is not in the coherence vector.
    """
    missing = [n for n in fsm.residuals if n not in coh.names]
    if missing:
        raise DataError(f"isolation_over_time: no coherence values for {missing[0]!r}")
    idx = [coh.names.index(n) for n in fsm.residuals]
    v = coh.values[:, idx]
    segs = []
    start = 0
    for k in range(1, v.shape[0] + 1):
        if k == v.shape[0] or not np.array_equal(v[k], v[start]):
            segs.append((float(coh.t[start]), float(coh.t[k - 1]), isolate(v[start], fsm)))
            start = k
    return IsolationTrace(tuple(segs))


__all__.append("IsolationTrace")
