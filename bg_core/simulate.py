"""Reference simulation of state equations with :func:`scipy.integrate.solve_ivp`.

The right-hand side, its Jacobian (sparse for large models) and the outputs are
generated once from the sympy equations as numpy code (``sympy.lambdify`` with common
subexpression elimination); sympy is never evaluated per step.  Stiff models are
handled by the implicit methods of ``solve_ivp`` (LSODA switches automatically; BDF and
Radau use the generated Jacobian).  This is the reference path against which the
compiled batch engine is tested.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import sympy

from bg_core.equations import StateEquations, T
from bg_core.exceptions import BondGraphError, SimulationError
from bg_core.limits import MAX_POINTS, MAX_RHS_EVALUATIONS, check_time_span, check_tolerance

__all__ = [
    "NumericModel",
    "SimulationResult",
    "compile_numeric",
    "simulate",
    "parameter_vector",
]

_DENSE_LIMIT = 96
_METHODS = ("RK45", "RK23", "DOP853", "Radau", "BDF", "LSODA")


@dataclass(frozen=True, eq=False)
class NumericModel:
    """Numeric functions generated from :class:`StateEquations`.

    Parameters
    ----------
    eqs : StateEquations
        The source equations.
    rhs : callable
        ``rhs(t, x, p, u) -> list`` of state derivatives.
    jac : callable
        ``jac(t, x, p, u) -> list`` of Jacobian entries at ``(jac_rows, jac_cols)``.
    jac_rows, jac_cols : numpy.ndarray
        Sparsity pattern of the Jacobian.
    out : callable
        ``out(t, x, p, u) -> list`` of outputs.
    inputs : callable
        ``inputs(t, p) -> list`` of input values.
    compile_seconds : float
        Time spent generating the functions.
    """

    eqs: StateEquations
    rhs: Callable[..., Any]
    jac: Callable[..., Any]
    jac_rows: np.ndarray
    jac_cols: np.ndarray
    out: Callable[..., Any]
    inputs: Callable[..., Any]
    compile_seconds: float

    def jacobian(self, t: float, x: np.ndarray, p: np.ndarray, u: Sequence[float]) -> Any:
        """The Jacobian ``df/dx`` at a point, dense for small models, CSC sparse otherwise.

        Parameters
        ----------
        t : float
            Time.
        x : numpy.ndarray
            State.
        p : numpy.ndarray
            Parameter vector (model order).
        u : sequence of float
            Input values.

        Returns
        -------
        numpy.ndarray or scipy.sparse.csc_matrix
            The Jacobian.
        """
        n = self.eqs.n_states
        vals = np.asarray(self.jac(t, x, p, u), dtype=float).reshape(-1)
        if n <= _DENSE_LIMIT:
            m = np.zeros((n, n))
            m[self.jac_rows, self.jac_cols] = vals
            return m
        from scipy.sparse import csc_matrix

        return csc_matrix((vals, (self.jac_rows, self.jac_cols)), shape=(n, n))


def compile_numeric(eqs: StateEquations) -> NumericModel:
    """Generate numpy functions for the right-hand side, Jacobian, outputs and inputs.

    Parameters
    ----------
    eqs : StateEquations
        The equations (no unsolved algebraic loop).

    Returns
    -------
    NumericModel
        The compiled functions.

    Raises
    ------
    SimulationError
        If the equations still hold an unsolved algebraic loop.

    Examples
    --------
    >>> from bg_core.examples import load_example
    >>> from bg_core.causality import assign_causality
    >>> from bg_core.equations import derive_state_equations
    >>> bg = load_example("series_rlc")
    >>> nm = compile_numeric(derive_state_equations(bg, assign_causality(bg)))
    >>> nm.rhs(0.0, [0.0, 0.0], nm.eqs.param_values, nm.inputs(0.0, nm.eqs.param_values))
    [1.0, 0.0]
    """
    unsolved = eqs.unsolved_loops()
    if unsolved:
        lp = unsolved[0]
        raise SimulationError(
            f"model {eqs.name!r}: the algebraic loop through "
            f"{', '.join(lp.elements)} is not solved symbolically, so it cannot be simulated"
        )
    t0 = time.perf_counter()
    # Differentiate and generate code on real stand-ins of every symbol: on plain sympy
    # symbols d|x|/dx is re(x)*Derivative(re(x), x)/|x|, which numpy cannot print.
    real = {s: sympy.Symbol(s.name, real=True)
            for s in (T, *eqs.states, *eqs.params, *eqs.inputs)}
    t_r = real[T]
    xs = [real[x] for x in eqs.states]
    ps = [real[p] for p in eqs.params]
    us = [real[u] for u in eqs.inputs]
    rhs_list = [e.xreplace(real) for e in eqs.rhs]
    args = (t_r, xs, ps, us)
    try:
        return _generate(eqs, rhs_list, args, xs, ps, t_r, real, t0)
    except (KeyError, TypeError, ValueError, NameError, SyntaxError, RecursionError,
            MemoryError) as err:
        raise SimulationError(
            f"model {eqs.name!r}: cannot generate numeric code for the equations "
            f"({type(err).__name__}: {' '.join(str(err).split())[:120]}); a constant that "
            "is not a real finite number?") from None


def _generate(eqs: StateEquations, rhs_list: list[Any], args: tuple[Any, ...],
              xs: list[Any], ps: list[Any], t_r: Any, real: Mapping[Any, Any],
              t0: float) -> NumericModel:
    rhs = sympy.lambdify(args, rhs_list, modules="numpy", cse=True, docstring_limit=0)
    index = {x: i for i, x in enumerate(xs)}
    rows, cols, entries = [], [], []
    for i, expr in enumerate(rhs_list):
        for s in sorted(expr.free_symbols & set(xs), key=lambda s: index[s]):
            # sign/step laws: their derivative is zero except at the switch itself
            d = sympy.diff(expr, s).replace(sympy.DiracDelta, lambda *a: sympy.Integer(0))
            if d != 0:
                rows.append(i)
                cols.append(index[s])
                entries.append(d)
    jac = sympy.lambdify(args, entries, modules="numpy", cse=True, docstring_limit=0)
    out = sympy.lambdify(args, [e.xreplace(real) for e in eqs.out], modules="numpy", cse=True,
                         docstring_limit=0)
    inputs = sympy.lambdify((t_r, ps), [e.xreplace(real) for e in eqs.input_exprs],
                            modules="numpy", docstring_limit=0)
    return NumericModel(eqs, rhs, jac, np.asarray(rows, dtype=np.intp),
                        np.asarray(cols, dtype=np.intp), out, inputs,
                        time.perf_counter() - t0)


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """A simulated trajectory.

    Parameters
    ----------
    name : str
        Model name.
    t : numpy.ndarray
        Sample times (read-only).
    states : tuple of str
        State names.
    x : numpy.ndarray
        States, one row per sample (read-only).
    outputs : tuple of str
        Output (sensor) names.
    y : numpy.ndarray
        Outputs, one row per sample (read-only).
    units : mapping of str to str
        Unit of each column where known.
    status : int
        0 on success, negative on failure (solver status, or -2 for a non-finite state,
        -3 for an error raised while evaluating the model, -4 when stopped at the
        evaluation limit).
    message : str
        Solver message.
    nfev : int
        Right-hand-side evaluations.
    wall_seconds : float
        Integration wall time.
    """

    name: str
    t: np.ndarray
    states: tuple[str, ...]
    x: np.ndarray
    outputs: tuple[str, ...]
    y: np.ndarray
    units: Mapping[str, str] = field(default_factory=dict)
    status: int = 0
    message: str = ""
    nfev: int = 0
    wall_seconds: float = 0.0

    @property
    def success(self) -> bool:
        """Whether the integration reached the end time."""
        return self.status >= 0

    def to_frame(self) -> Any:
        """The trajectory as a pandas DataFrame: ``t``, states, outputs.

        Units are in ``df.attrs["units"]``; status and message in ``df.attrs``.

        Returns
        -------
        pandas.DataFrame
            One row per sample.
        """
        import pandas as pd

        data = {"t": self.t}
        for i, s in enumerate(self.states):
            data[s] = self.x[:, i]
        for i, s in enumerate(self.outputs):
            if s in data:
                continue
            data[s] = self.y[:, i]
        df = pd.DataFrame(data)
        df.attrs["units"] = {"t": "s", **dict(self.units)}
        df.attrs["status"] = self.status
        df.attrs["message"] = self.message
        df.attrs["model"] = self.name
        return df

    def __getitem__(self, name: str) -> np.ndarray:
        """A state or output column by name.

        Parameters
        ----------
        name : str
            State or output name, or ``"t"``.

        Returns
        -------
        numpy.ndarray
            The column.
        """
        if name == "t":
            return self.t
        if name in self.states:
            return self.x[:, self.states.index(name)]
        if name in self.outputs:
            return self.y[:, self.outputs.index(name)]
        raise KeyError(f"no state or output {name!r} in the result of {self.name!r}")


class _NonFinite(Exception):
    def __init__(self, t: float) -> None:
        super().__init__(t)
        self.t = t


class _TooManyEvaluations(Exception):
    def __init__(self, t: float) -> None:
        super().__init__(t)
        self.t = t


def parameter_vector(eqs: StateEquations, params: Mapping[str, float] | None = None
                     ) -> np.ndarray:
    """Parameter values in model order, with overrides.

    Parameters
    ----------
    eqs : StateEquations
        The equations.
    params : mapping of str to float, optional
        Values to change, by parameter name.

    Returns
    -------
    numpy.ndarray
        The values.

    Raises
    ------
    SimulationError
        If an override names an unknown parameter or is not a finite number.
    """
    values = np.array(eqs.param_values, dtype=float)
    if params:
        index = {p.name: i for i, p in enumerate(eqs.params)}
        for k, v in params.items():
            if k not in index:
                raise SimulationError(f"model {eqs.name!r}: unknown parameter {k!r}")
            try:
                fv = float(v)
            except (TypeError, ValueError):
                raise SimulationError(
                    f"model {eqs.name!r}: parameter {k!r} must be a number, found {v!r}"
                ) from None
            if not math.isfinite(fv):
                raise SimulationError(f"model {eqs.name!r}: parameter {k!r} is {fv}")
            values[index[k]] = fv
    return values


def simulate(
    eqs: StateEquations | NumericModel,
    t_end: float,
    *,
    t_start: float = 0.0,
    t_eval: Sequence[float] | np.ndarray | None = None,
    n_points: int = 501,
    x0: Mapping[str, float] | Sequence[float] | None = None,
    params: Mapping[str, float] | None = None,
    method: str = "auto",
    rtol: float = 1e-6,
    atol: float = 1e-9,
    max_step: float = math.inf,
    max_evaluations: int = MAX_RHS_EVALUATIONS,
) -> SimulationResult:
    """Simulate state equations from ``t_start`` to ``t_end``.

    Parameters
    ----------
    eqs : StateEquations or NumericModel
        The equations, or functions already compiled from them (reuse these when
        simulating the same model many times).
    t_end : float
        End time, s.
    t_start : float
        Start time, s.
    t_eval : array_like, optional
        Sample times; by default ``n_points`` evenly spaced.
    n_points : int
        Number of samples when ``t_eval`` is not given.
    x0 : mapping or sequence of float, optional
        Initial state, by name or in state order; zero where not given.
    params : mapping of str to float, optional
        Parameter values that differ from the model's.
    method : str
        ``"auto"`` (LSODA, which switches between non-stiff and stiff methods, for up to
        96 states; BDF with the sparse Jacobian beyond) or any ``solve_ivp`` method:
        ``"RK45"``, ``"DOP853"``, ``"Radau"``, ``"BDF"``, ``"LSODA"``.
    rtol, atol : float
        Solver tolerances.
    max_step : float
        Largest step, s (make it small when inputs switch abruptly).
    max_evaluations : int
        Right-hand-side evaluations after which the integration stops with status -4
        (bounds the work of a time span far longer than the model's time constants).

    Returns
    -------
    SimulationResult
        The trajectory; on solver failure ``status < 0`` and ``message`` says why, with
        the samples reached so far.

    Raises
    ------
    SimulationError
        On bad arguments (unknown parameter or state; a time span that is not finite and
        increasing, shorter than :data:`bg_core.limits.MIN_TIME_SPAN`, or sampled by more
        than :data:`bg_core.limits.MAX_POINTS` points; tolerances that are not positive
        finite numbers; ``max_step`` not positive), never on solver failure.

    Examples
    --------
    >>> from bg_core.examples import load_example
    >>> from bg_core.causality import assign_causality
    >>> from bg_core.equations import derive_state_equations
    >>> bg = load_example("series_rlc")
    >>> res = simulate(derive_state_equations(bg, assign_causality(bg)), 0.5)
    >>> round(float(res["v_C"][-1]), 4)
    1.0
    """
    from scipy.integrate import solve_ivp

    nm = eqs if isinstance(eqs, NumericModel) else compile_numeric(eqs)
    e = nm.eqs
    where = f"model {e.name!r}"
    try:
        t_start, t_end = float(t_start), float(t_end)
    except (TypeError, ValueError):
        raise SimulationError(f"{where}: t_start and t_end must be numbers, found "
                              f"{t_start!r} and {t_end!r}") from None
    check_time_span(t_start, t_end, n_points if t_eval is None else 2, where,
                    error=SimulationError)
    rtol = check_tolerance(rtol, "rtol", where, error=SimulationError)
    atol = check_tolerance(atol, "atol", where, error=SimulationError)
    if not (isinstance(max_step, int | float) and max_step > 0) or math.isnan(max_step):
        raise SimulationError(f"{where}: max_step must be a positive number, found {max_step!r}")
    if (t_end - t_start) / max_step > max_evaluations:
        raise SimulationError(f"{where}: max_step {max_step:g} s would take more than "
                              f"{max_evaluations} steps over {t_end - t_start:g} s")
    p = parameter_vector(e, params)
    n = e.n_states
    x_init = np.zeros(n)
    if x0 is not None:
        if isinstance(x0, Mapping):
            index = {s.name: i for i, s in enumerate(e.states)}
            for k, v in x0.items():
                if k not in index:
                    raise SimulationError(f"model {e.name!r}: unknown state {k!r} in x0")
                x_init[index[k]] = _finite(v, f"{where}: x0[{k!r}]")
        else:
            arr = np.asarray(x0, dtype=float).reshape(-1)
            if arr.shape != (n,):
                raise SimulationError(
                    f"model {e.name!r}: x0 has {arr.size} values, expected {n}")
            if not np.all(np.isfinite(arr)):
                raise SimulationError(f"{where}: x0 holds a value that is not finite")
            x_init = arr.copy()
    if t_eval is None:
        te = np.linspace(t_start, t_end, n_points)
    else:
        te = np.asarray(t_eval, dtype=float)
        if te.size > MAX_POINTS:
            raise SimulationError(f"{where}: t_eval has {te.size} samples, more than the "
                                  f"{MAX_POINTS} allowed (MAX_POINTS)")
        if te.ndim != 1 or te.size == 0 or np.any(np.diff(te) <= 0) or te[0] < t_start \
                or te[-1] > t_end:
            raise SimulationError(
                f"model {e.name!r}: t_eval must be increasing and within "
                f"[{t_start}, {t_end}]")
    if method == "auto":
        method = "LSODA" if n <= _DENSE_LIMIT else "BDF"
    elif method not in _METHODS:
        raise SimulationError(f"{where}: method {method!r} is not one of auto, "
                              f"{', '.join(_METHODS)}")
    units = {s.name: u for s, u in zip(e.states, e.state_units, strict=True) if u}
    units.update({y: u for y, u in zip(e.outputs, e.output_units, strict=True) if u})

    if n == 0:
        y = _outputs(nm, te, np.zeros((te.size, 0)), p)
        return SimulationResult(e.name, _ro(te), (), _ro(np.zeros((te.size, 0))), e.outputs,
                                _ro(y), units, 0, "no states: outputs evaluated directly")

    calls = [0]

    def f(t: float, x: np.ndarray) -> np.ndarray:
        calls[0] += 1
        if calls[0] > max_evaluations:
            raise _TooManyEvaluations(t)
        with np.errstate(all="ignore"):
            dx = np.asarray(nm.rhs(t, x, p, nm.inputs(t, p)), dtype=float)
        if not np.all(np.isfinite(dx)):
            raise _NonFinite(t)
        return dx

    def jac(t: float, x: np.ndarray) -> Any:
        with np.errstate(all="ignore"):
            return nm.jacobian(t, x, p, nm.inputs(t, p))

    kwargs: dict[str, Any] = {"rtol": rtol, "atol": atol, "t_eval": te}
    if math.isfinite(max_step):
        kwargs["max_step"] = max_step
    if method in ("Radau", "BDF", "LSODA"):
        kwargs["jac"] = jac
    wall = time.perf_counter()
    try:
        with np.errstate(all="ignore"), warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")  # overflow is detected and reported below
            sol = solve_ivp(f, (t_start, t_end), x_init, method=method, **kwargs)
    except _NonFinite as err:
        return SimulationResult(
            e.name, _ro(np.zeros(0)), tuple(s.name for s in e.states), _ro(np.zeros((0, n))),
            e.outputs, _ro(np.zeros((0, len(e.outputs)))), units, -2,
            f"the state derivative became non-finite at t = {err.t:.6g} s",
            0, time.perf_counter() - wall)
    except _TooManyEvaluations as err:
        return SimulationResult(
            e.name, _ro(np.zeros(0)), tuple(s.name for s in e.states), _ro(np.zeros((0, n))),
            e.outputs, _ro(np.zeros((0, len(e.outputs)))), units, -4,
            f"stopped after {max_evaluations} right-hand-side evaluations at "
            f"t = {err.t:.6g} s (MAX_RHS_EVALUATIONS); shorten the time span",
            max_evaluations, time.perf_counter() - wall)
    except BondGraphError:
        raise
    except (ArithmeticError, ValueError, TypeError, LookupError, AttributeError,
            np.linalg.LinAlgError) as err:
        return SimulationResult(
            e.name, _ro(np.zeros(0)), tuple(s.name for s in e.states), _ro(np.zeros((0, n))),
            e.outputs, _ro(np.zeros((0, len(e.outputs)))), units, -3,
            f"error while evaluating the model: {' '.join(str(err).split())[:200]}", 0,
            time.perf_counter() - wall)
    wall = time.perf_counter() - wall
    # On a failure at the first step solve_ivp returns no samples (``y`` is then an
    # empty list, not an array).
    t_out = np.asarray(sol.t, dtype=float).reshape(-1)
    xt = np.asarray(sol.y, dtype=float).reshape(n, -1).T.copy() if t_out.size \
        else np.zeros((0, n))
    if xt.shape[0] != t_out.size:
        t_out = t_out[: xt.shape[0]]
    status = int(sol.status)
    message = " ".join(str(sol.message).split())
    if status >= 0 and t_out.size != te.size:
        status, message = -1, f"the solver stopped early: {message}"
    if status >= 0 and not np.all(np.isfinite(xt)):
        status, message = -2, "the state became non-finite"
    if status < 0 and caught:
        # The solver's own warnings say why it failed: keep them in the one-line message.
        message = f"{message} ({' '.join(str(caught[0].message).split())})"
    elif caught:
        for w in caught:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    y = _outputs(nm, t_out, xt, p)
    return SimulationResult(
        e.name, _ro(t_out), tuple(s.name for s in e.states), _ro(xt), e.outputs, _ro(y),
        units, status, message, int(sol.nfev), wall)


def _finite(v: Any, where: str) -> float:
    try:
        fv = float(v)
    except (TypeError, ValueError):
        raise SimulationError(f"{where}: expected a number, found {v!r}") from None
    if not math.isfinite(fv):
        raise SimulationError(f"{where}: expected a finite number, found {fv}")
    return fv


def _outputs(nm: NumericModel, t: np.ndarray, x: np.ndarray, p: np.ndarray) -> np.ndarray:
    m = len(nm.eqs.outputs)
    y = np.zeros((t.size, m))
    if m == 0:
        return y
    with np.errstate(all="ignore"):
        for k in range(t.size):
            y[k] = np.asarray(nm.out(t[k], x[k], p, nm.inputs(t[k], p)), dtype=float)
    return y


def _ro(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a)
    a.flags.writeable = False
    return a
