"""Inputs of a batch simulation: parameter tables, initial states, parameter changes.

Turns what :func:`bg_core.batch.simulate_batch` accepts (DataFrames, mappings of
columns, lists of mappings, arrays) into the dense arrays the kernel reads, with
one-line errors naming the scenario, parameter or state at fault.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from bg_core.equations import StateEquations
from bg_core.exceptions import SimulationError

__all__ = ["ID_COLUMNS", "STATUS_BAD_INPUT", "STATUS_RUNNING", "initial_states",
           "input_status", "parameter_matrix", "segments"]

#: Columns of a parameter table that name the scenarios (unless the model has such a
#: parameter).
ID_COLUMNS = ("scenario", "id")

#: Status of a scenario still to integrate (the kernel replaces it).
STATUS_RUNNING = 1

#: Status of a scenario with a non-finite parameter or initial state.
STATUS_BAD_INPUT = -4


def parameter_matrix(eqs: StateEquations, params: Any, *, allow_nonfinite: bool
                     ) -> tuple[list[Any], np.ndarray]:
    """Scenario ids and the parameter matrix ``(n_scenarios, n_params)`` in model order.

    Parameters
    ----------
    eqs : StateEquations
        The model's equations.
    params : DataFrame, mapping of columns, list of mappings, 2-D array or None
        The parameter table (as :func:`bg_core.batch.simulate_batch` takes it).
    allow_nonfinite : bool
        Accept NaN and infinite values (they mark their scenario failed later).

    Returns
    -------
    tuple
        ``(ids, matrix)``: the scenario ids (the ``scenario`` or ``id`` column, else
        0, 1, ...) and a fresh float array, the model's values where not given.

    Raises
    ------
    SimulationError
        On a malformed table, an unknown parameter or a value that is not a number.
    """
    names = [p.name for p in eqs.params]
    index = {n: i for i, n in enumerate(names)}
    nominal = np.asarray(eqs.param_values, dtype=float)
    if params is None:
        return [0], nominal[None, :].copy()
    if isinstance(params, np.ndarray):
        arr = np.asarray(params, dtype=float)
        if arr.ndim != 2 or arr.shape[1] != len(names):
            raise SimulationError(
                f"model {eqs.name!r}: a parameter array must have shape (n, {len(names)}), "
                f"found {arr.shape}")
        return list(range(arr.shape[0])), arr.copy()
    columns: dict[str, Sequence[Any]]
    if hasattr(params, "columns") and hasattr(params, "to_dict"):  # a DataFrame
        columns = {str(c): list(params[c]) for c in params.columns}
        n = len(params)
    elif isinstance(params, Mapping):
        columns = {str(k): list(np.atleast_1d(np.asarray(v, dtype=object))) for k, v in
                   params.items()}
        lens = {len(v) for v in columns.values()}
        if len(lens) > 1:
            raise SimulationError(f"model {eqs.name!r}: parameter columns have different "
                                  f"lengths {sorted(lens)}")
        n = lens.pop() if lens else 1
    elif isinstance(params, Sequence) and not isinstance(params, str):
        rows = list(params)
        keys: list[str] = []
        for r in rows:
            if not isinstance(r, Mapping):
                raise SimulationError(f"model {eqs.name!r}: each parameter set must be a "
                                      f"mapping of parameter names to values, found "
                                      f"{type(r).__name__}")
            keys.extend(k for k in r if k not in keys)
        columns = {k: [r.get(k, math.nan if k not in ID_COLUMNS else None) for r in rows]
                   for k in keys}
        missing = {k: [k not in r for r in rows] for k in keys}
        n = len(rows)
    else:
        raise SimulationError(f"model {eqs.name!r}: params must be a DataFrame, a mapping of "
                              f"columns or a list of mappings, found {type(params).__name__}")
    ids: list[Any] = list(range(n))
    mat = np.repeat(nominal[None, :], n, axis=0)
    for col, vals in columns.items():
        if col in ID_COLUMNS and col not in index:
            ids = [v if v is not None else k for k, v in enumerate(vals)]
            continue
        if col not in index:
            raise SimulationError(
                f"model {eqs.name!r}: unknown parameter {col!r} "
                f"(parameters: {', '.join(names) if names else 'none'})")
        j = index[col]
        for r, v in enumerate(vals):
            if isinstance(params, Sequence) and not isinstance(params, Mapping) \
                    and not hasattr(params, "columns") and missing[col][r]:
                continue
            try:
                fv = float(v)
            except (TypeError, ValueError):
                raise SimulationError(
                    f"model {eqs.name!r}: scenario {r}, parameter {col!r}: expected a "
                    f"number, found {v!r}") from None
            if not allow_nonfinite and not math.isfinite(fv):
                raise SimulationError(
                    f"model {eqs.name!r}: scenario {r}, parameter {col!r} is {fv}")
            mat[r, j] = fv
    return ids, mat


def initial_states(eqs: StateEquations, x0: Any, n: int) -> np.ndarray:
    """The initial states of ``n`` scenarios, shape ``(n, n_states)``.

    Parameters
    ----------
    eqs : StateEquations
        The model's equations.
    x0 : mapping, sequence, 2-D array or None
        By state name or in state order (shared), or one row per scenario; zero where
        not given.
    n : int
        Number of scenarios.

    Returns
    -------
    numpy.ndarray
        A fresh array.

    Raises
    ------
    SimulationError
        On an unknown state, a value that is not a number or a wrong shape.
    """
    nx = len(eqs.states)
    out = np.zeros((n, nx))
    if x0 is None:
        return out
    if isinstance(x0, Mapping):
        index = {s.name: i for i, s in enumerate(eqs.states)}
        for k, v in x0.items():
            if k not in index:
                raise SimulationError(f"model {eqs.name!r}: unknown state {k!r} in x0 "
                                      f"(states: {', '.join(index) or 'none'})")
            try:
                out[:, index[k]] = float(v)
            except (TypeError, ValueError):
                raise SimulationError(f"model {eqs.name!r}: x0 of state {k!r} must be a "
                                      f"number, found {v!r}") from None
        return out
    try:
        arr = np.asarray(x0, dtype=float)
    except (TypeError, ValueError):
        raise SimulationError(f"model {eqs.name!r}: x0 must be numbers, found "
                              f"{type(x0).__name__}") from None
    if arr.ndim == 1 and arr.size == nx:
        out[:] = arr
        return out
    if arr.ndim == 2 and arr.shape == (n, nx):
        return arr.copy()
    raise SimulationError(f"model {eqs.name!r}: x0 must hold {nx} values or have shape "
                          f"({n}, {nx}), found shape {arr.shape}")


def _is_change(c: Any) -> bool:
    return (isinstance(c, Sequence) and len(c) == 2 and isinstance(c[1], Mapping)
            and isinstance(c[0], int | float | np.floating | np.integer))


def segments(eqs: StateEquations, P: np.ndarray, changes: Any, t0: float, t_end: float
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The parameter segments of every scenario, split at its change times.

    Parameters
    ----------
    eqs : StateEquations
        The model's equations.
    P : numpy.ndarray
        Parameter matrix ``(n, n_params)``; changes at or before ``t0`` are applied to
        it in place.
    changes : list or None
        ``(time, {parameter: value})`` pairs shared by all scenarios, or one such list
        per scenario.
    t0, t_end : float
        The time span.

    Returns
    -------
    tuple of numpy.ndarray
        Segment end times ``(n, S)``, parameters ``(n, S, max(n_params, 1))`` and
        segment counts ``(n,)``.

    Raises
    ------
    SimulationError
        On malformed changes, an unknown parameter or a non-finite time or value.
    """
    n, npar = P.shape
    index = {p.name: i for i, p in enumerate(eqs.params)}
    if changes is None or (isinstance(changes, Sequence) and len(changes) == 0):
        per: list[list[Any]] = [[] for _ in range(n)]
    elif isinstance(changes, Sequence) and all(_is_change(c) for c in changes):
        per = [list(changes) for _ in range(n)]
    elif isinstance(changes, Sequence) and len(changes) == n and all(
            isinstance(c, Sequence) and all(_is_change(d) for d in c) for c in changes):
        per = [list(c) for c in changes]
    else:
        raise SimulationError(
            f"model {eqs.name!r}: changes must be a list of (time, {{parameter: value}}) "
            f"pairs shared by all scenarios, or one such list per scenario ({n})")
    segs: list[list[tuple[float, np.ndarray]]] = []
    for s in range(n):
        p = P[s].copy()
        times: dict[float, dict[str, float]] = {}
        for tc, upd in per[s]:
            tcf = float(tc)
            if not math.isfinite(tcf):
                raise SimulationError(f"model {eqs.name!r}: change time {tc!r} is not finite")
            for k, v in upd.items():
                if k not in index:
                    raise SimulationError(
                        f"model {eqs.name!r}: change at t = {tcf:g} s names unknown "
                        f"parameter {k!r}")
                fv = float(v)
                if not math.isfinite(fv):
                    raise SimulationError(f"model {eqs.name!r}: change at t = {tcf:g} s sets "
                                          f"{k!r} to {fv}")
                times.setdefault(tcf, {})[k] = fv
        lst: list[tuple[float, np.ndarray]] = []
        for tc in sorted(times):
            if tc >= t_end:
                continue
            for k, v in times[tc].items():
                p[index[k]] = v
            if tc <= t0:
                lst = []
                P[s] = p
                continue
            lst.append((tc, p.copy()))
        segs.append(lst)
    S = 1 + max((len(x) for x in segs), default=0)
    segt = np.full((n, S), float(t_end), dtype=np.float64)
    segp = np.zeros((n, S, max(npar, 1)))
    nseg = np.ones(n, dtype=np.int32)
    for s in range(n):
        segp[s, :, :npar] = P[s]
        prev = P[s]
        for k, (tc, p) in enumerate(segs[s]):
            segt[s, k] = tc
            segp[s, k + 1:, :npar] = p
            prev = p
        del prev
        nseg[s] = 1 + len(segs[s])
    return segt, segp, nseg


# ----------------------------------------------------------------------------------
# Results
# ----------------------------------------------------------------------------------


def input_status(eqs: StateEquations, P: np.ndarray, X0: np.ndarray
                 ) -> tuple[np.ndarray, list[str]]:
    """Per-scenario start status: running, or failed on a non-finite input.

    Parameters
    ----------
    eqs : StateEquations
        The model's equations.
    P : numpy.ndarray
        Initial parameter matrix ``(n, n_params)``.
    X0 : numpy.ndarray
        Initial states ``(n, n_states)``.

    Returns
    -------
    tuple
        ``(status, messages)``: an int32 array, :data:`STATUS_RUNNING` or
        :data:`STATUS_BAD_INPUT` per scenario, and the messages (empty for running ones).
    """
    n = P.shape[0]
    status = np.full(n, STATUS_RUNNING, dtype=np.int32)
    messages = [""] * n
    names = [p.name for p in eqs.params]
    snames = [x.name for x in eqs.states]
    for s in range(n):
        bad = [j for j in range(len(names)) if not math.isfinite(P[s, j])]
        badx = [i for i in range(len(snames)) if not math.isfinite(X0[s, i])]
        if bad or badx:
            status[s] = STATUS_BAD_INPUT
            what = (f"parameter {names[bad[0]]!r} is {P[s, bad[0]]}" if bad
                    else f"initial state {snames[badx[0]]!r} is {X0[s, badx[0]]}")
            messages[s] = f"invalid input: {what}"
    return status, messages
