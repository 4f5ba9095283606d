"""The reference path of the batch engine: chained ``solve_ivp`` runs, one scenario at a time.

Used when no C compiler can build the kernel.  Every scenario is integrated on its own by
:func:`bg_core.simulate.simulate`, restarted at each of its parameter changes; a
scenario whose solver fails, or stops with an error, gets a status and a message and
does not stop the others.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Mapping
from typing import Any

import numpy as np

from bg_core._batch_inputs import STATUS_BAD_INPUT
from bg_core._batch_result import STATUS_SOLVER_ERROR, BatchResult
from bg_core.equations import StateEquations
from bg_core.exceptions import BondGraphError, SimulationError
from bg_core.fileio import readonly
from bg_core.simulate import compile_numeric, simulate

__all__ = ["simulate_reference"]

_REFERENCE_METHOD = {"auto": "auto", "dopri5": "RK45", "rodas4": "Radau"}


def simulate_reference(eqs: StateEquations, ids: list[Any], P: np.ndarray, X0: np.ndarray,
                       segt: np.ndarray, segp: np.ndarray, nseg: np.ndarray, te: np.ndarray,
                       t_start: float, t_end: float, status: np.ndarray, messages: list[str],
                       rtol: float, atol: float, max_step: float, method: str,
                       units: Mapping[str, str]) -> BatchResult:
    """Integrate every scenario with the reference solver.

    Parameters
    ----------
    eqs : StateEquations
        The model's equations.
    ids : list
        Scenario ids.
    P : numpy.ndarray
        Initial parameters ``(n, n_params)``.
    X0 : numpy.ndarray
        Initial states ``(n, n_states)``.
    segt, segp, nseg : numpy.ndarray
        Segments (from :func:`bg_core._batch_inputs.segments`).
    te : numpy.ndarray
        Sample times.
    t_start, t_end : float
        Time span.
    status : numpy.ndarray
        Start status per scenario (updated in place).
    messages : list of str
        Start messages per scenario (updated in place).
    rtol, atol : float
        Tolerances.
    max_step : float
        Largest step.
    method : str
        ``"auto"``, ``"dopri5"`` (RK45 here) or ``"rodas4"`` (Radau here).
    units : mapping of str to str
        Units of states and outputs.

    Returns
    -------
    BatchResult
        With ``backend == "reference"``.

    Raises
    ------
    SimulationError
        If the equations cannot be compiled to numeric functions.
    """
    try:
        nm = compile_numeric(eqs)
    except BondGraphError:
        raise
    except Exception as err:  # noqa: BLE001 - the whole call fails, with a typed error
        raise SimulationError(f"model {eqs.name!r}: the reference path cannot compile the "
                              f"equations ({type(err).__name__}: {err})") from err
    n, nx, ny, nt = P.shape[0], len(eqs.states), len(eqs.outputs), te.size
    ref_method = _REFERENCE_METHOD[method]
    names = [p.name for p in eqs.params]
    xo = np.full((n, nt, nx), np.nan)
    yo = np.full((n, nt, ny), np.nan)
    nfev = np.zeros(n, dtype=np.int64)
    wall = time.perf_counter()
    for s in range(n):
        if status[s] == STATUS_BAD_INPUT:
            continue
        x_init = X0[s].copy()
        t_a = t_start
        k = 0
        status[s] = 0
        for g in range(int(nseg[s])):
            t_b = float(segt[s, g]) if g < nseg[s] - 1 else t_end
            pv = dict(zip(names, segp[s, g, :len(names)], strict=True))
            sel = [i for i in range(k, nt) if te[i] <= t_b]
            grid = np.unique(np.concatenate([[t_a], te[sel], [t_b]]))
            # one scenario's solver error (and the warnings before it) is that scenario's
            # status and message, never the whole batch's
            with warnings.catch_warnings(record=True) as said:
                warnings.simplefilter("always")
                try:
                    res = simulate(nm, t_b, t_start=t_a, t_eval=grid, x0=x_init, params=pv,
                                   method=ref_method, rtol=rtol, atol=atol,
                                   max_step=max_step)
                    error = None
                except Exception as err:  # noqa: BLE001 - reported per scenario
                    error = err
            if error is not None:
                status[s] = STATUS_SOLVER_ERROR
                why = " ".join(str(error).split()) or type(error).__name__
                hint = f" (solver warning: {' '.join(str(said[0].message).split())})" \
                    if said else ""
                messages[s] = (f"the reference solver stopped at t = {t_a:.6g} s: "
                               f"{type(error).__name__}: {why}{hint}")
                break
            for w in said:  # a run that went on: its warnings are the caller's to see
                warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
            nfev[s] += res.nfev
            if not res.success:
                status[s] = res.status if res.status < 0 else -1
                reached = float(res.t[-1]) if len(res.t) else t_a
                messages[s] = f"the reference solver stopped at t = {reached:.6g} s: {res.message}"
                break
            for i in sel:
                j = int(np.searchsorted(res.t, te[i]))
                xo[s, i] = res.x[j]
                yo[s, i] = res.y[j]
            k = sel[-1] + 1 if sel else k
            x_init = res.x[-1].copy()
            t_a = t_b
        if status[s] == 0:
            messages[s] = "the integration reached the end time"
    wall = time.perf_counter() - wall
    zeros = np.zeros(n, dtype=np.int64)
    return BatchResult(
        eqs.name, readonly(te), tuple(x.name for x in eqs.states), readonly(xo, copy=False),
        eqs.outputs, readonly(yo, copy=False), tuple(ids), tuple(names), readonly(P),
        readonly(status, np.int64), tuple(messages), readonly(zeros),
        readonly(zeros), readonly(nfev, copy=False), "reference", "reference", wall, units)
