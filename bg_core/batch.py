"""Compiled batch simulation: many parameter sets of one model at once.

:func:`compile_batch` generates C from the sympy state equations (``sympy.printing.c``
with common-subexpression elimination, :mod:`bg_core._codegen`), compiles it once with
the system gcc into a shared library, caches the library on disk keyed by the
equations and the compiler, and loads it with :mod:`ctypes`.  :func:`simulate_batch`
then integrates a whole table of scenarios inside that library:

* scenarios are *lanes* of one array (``x[i*W + l]``), ``W`` per pack, so that gcc
  vectorises every right-hand-side evaluation across them (AVX2: four lanes per
  instruction, with glibc's libmvec for ``sin``, ``exp``, ``tanh``, ...);
* every lane has its own adaptive step, so a scenario's trajectory does not depend on
  which scenarios share its pack: results are identical, bit for bit, whatever the
  batch size, the order of scenarios or the number of workers;
* ``dopri5`` (Dormand-Prince 5(4), dense output) for non-stiff models, ``rodas4``
  (L-stable Rosenbrock 4(3) with the symbolic Jacobian and an unrolled sparse LU) for
  stiff ones; ``"auto"`` picks by the stiff rate of the Jacobian at the start (see
  :data:`STIFF_STEPS`);
* outputs are sampled at the requested times by dense output; parameter changes at
  given times (a fault that starts mid-run) split the integration there, and so do the
  model's own switching times (``t > 0.5``);
* a scenario whose state turns non-finite or whose step size collapses is marked failed
  with a reason; its neighbours are not affected;
* large batches run on one thread per core: the library releases the GIL, so threads
  share the result arrays without copying.

Where no compiler can run, :func:`compile_batch` warns (:class:`BondGraphWarning`) and
returns a kernel that uses the reference path (:func:`bg_core.simulate.simulate`); there
too a scenario whose solver fails gets a status and a message, and an error of the whole
call is a :class:`~bg_core.exceptions.SimulationError`.

This module holds the kernel, its compilation and the simulation call; the inputs
(:mod:`bg_core._batch_inputs`), the result (:mod:`bg_core._batch_result`), the reference
path (:mod:`bg_core._batch_reference`) and the ``--batch`` files
(:mod:`bg_core._batch_table`) have their own modules.

Why C and not numba: the lane layout needs the compiler to vectorise whole
right-hand sides with SIMD transcendental functions, which gcc does (``declare simd`` +
libmvec) and numba's per-call JIT does not; a model's library compiles in well under a
second once the integrator object is cached (numba needs seconds of JIT per process), and
is loaded from the disk cache in milliseconds.  ``-march=native`` is safe because the cache
key holds the CPU's identity: a library is never loaded on another instruction set.

References
----------
.. [1] E. Hairer, S. P. Norsett, G. Wanner, *Solving Ordinary Differential Equations I*,
   2nd ed., Springer 1993, sec. II.4-II.6 (DOPRI5).
.. [2] E. Hairer, G. Wanner, *Solving Ordinary Differential Equations II*, 2nd ed.,
   Springer 1996, sec. IV.7 (RODAS).
"""

from __future__ import annotations

import ctypes
import math
import os
import time
from collections.abc import Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from bg_core import _batch_c
from bg_core._batch_inputs import (
    STATUS_BAD_INPUT,
    initial_states,
    input_status,
    parameter_matrix,
    segments,
)
from bg_core._batch_kernel import DEFAULT_LANES as DEFAULT_LANES  # re-exported
from bg_core._batch_kernel import METHODS, BatchKernel, compile_batch
from bg_core._batch_reference import simulate_reference
from bg_core._batch_result import BatchResult, status_message
from bg_core._batch_table import CLI_METHODS, read_batch_csv, write_frame
from bg_core.equations import StateEquations
from bg_core.exceptions import DataError, SimulationError
from bg_core.fileio import readonly

__all__ = [
    "BatchKernel",
    "BatchResult",
    "METHODS",
    "compile_batch",
    "simulate_batch",
    "run_batch_file",
    "stiffness_estimate",
]


#: ``"auto"`` takes ``rodas4`` when explicit Dormand-Prince would need more than this many
#: stability-limited steps: ``T * max(-Re lambda) / 3.3`` over the Jacobian's eigenvalues
#: that are mainly damped (``|Re| >= |Im|``) at the start of the run, 3.3 being the
#: extent of DOPRI5's stability region along the negative real axis.  Fast oscillatory
#: modes are left out: an implicit method must resolve them too.
STIFF_STEPS = 2000

_METHOD_CODE = {"dopri5": 0, "rodas4": 1}




def stiffness_estimate(kernel: BatchKernel, t: float, x: Sequence[float] | np.ndarray,
                       params: Mapping[str, float] | None = None) -> float:
    """The stiff rate of the Jacobian ``df/dx`` at one point, 1/s.

    The largest ``-Re(lambda)`` over the eigenvalues that are mainly damped
    (``|Re| >= |Im|``, negative real part): the rate that limits the step of an explicit
    method without being a motion it has to follow.

    Parameters
    ----------
    kernel : BatchKernel
        A compiled kernel.
    t : float
        Time.
    x : sequence of float
        State.
    params : mapping of str to float, optional
        Parameter overrides.

    Returns
    -------
    float
        The rate (0 if there is no damped mode or no state; ``nan`` if the Jacobian is
        not finite there).

    Raises
    ------
    SimulationError
        If the kernel is not compiled.
    """
    if not kernel.eqs.states:
        return 0.0
    J = kernel.evaluate("jacobian", t, x, params)
    if not np.all(np.isfinite(J)):
        return math.nan
    ev = np.linalg.eigvals(J)
    damped = ev[(ev.real < 0) & (np.abs(ev.real) >= np.abs(ev.imag))]
    return float(np.max(-damped.real)) if damped.size else 0.0


def _choose_method(kernel: BatchKernel, P: np.ndarray, X0: np.ndarray, t0: float,
                   t_end: float) -> str:
    if not kernel.eqs.states:
        return "dopri5"
    names = [p.name for p in kernel.eqs.params]
    rho = 0.0
    picks = sorted({0, P.shape[0] // 2, P.shape[0] - 1})
    for k in picks:
        if not (np.all(np.isfinite(P[k])) and np.all(np.isfinite(X0[k]))):
            continue
        r = stiffness_estimate(kernel, t0, X0[k], dict(zip(names, P[k], strict=True)))
        if math.isfinite(r):
            rho = max(rho, r)
    return "rodas4" if rho * (t_end - t0) / 3.3 > STIFF_STEPS else "dopri5"


# ----------------------------------------------------------------------------------
# Simulation
# ----------------------------------------------------------------------------------


def _number(eqs: StateEquations, name: str, value: Any) -> float:
    """A numeric argument as a float, or a one-line SimulationError naming it."""
    try:
        return float(value)
    except (TypeError, ValueError):
        raise SimulationError(f"model {eqs.name!r}: {name} must be a number, found "
                              f"{value!r}") from None


def _ptr(a: np.ndarray, offset: int = 0) -> int:
    return int(a.ctypes.data) + offset * a.strides[0]


def simulate_batch(
    eqs: StateEquations | BatchKernel,
    params: Any = None,
    t_end: float = 1.0,
    *,
    t_start: float = 0.0,
    t_eval: Sequence[float] | np.ndarray | None = None,
    n_points: int = 501,
    x0: Any = None,
    changes: Any = None,
    method: str | None = None,
    rtol: float = 1e-6,
    atol: float = 1e-9,
    max_step: float = math.inf,
    max_steps: int = 1_000_000,
    workers: int | None = None,
) -> BatchResult:
    """Simulate many parameter sets of one model in compiled code.

    Parameters
    ----------
    eqs : StateEquations or BatchKernel
        The equations (compiled, or loaded from the cache, on the way) or a kernel from
        :func:`compile_batch`.
    params : DataFrame, mapping of columns, list of mappings or 2-D array, optional
        One parameter set per row, columns named by parameter (missing ones take the
        model's values); an optional ``scenario`` or ``id`` column names the scenarios.
        A 2-D array holds full parameter vectors in model order.  Non-finite values are
        accepted and mark their scenario failed (status -4).  Default: one scenario with
        the model's values.
    t_end : float
        End time, s.
    t_start : float
        Start time, s.
    t_eval : array_like, optional
        Sample times (increasing, within ``[t_start, t_end]``); by default ``n_points``
        evenly spaced.
    n_points : int
        Number of samples when ``t_eval`` is not given.
    x0 : mapping, sequence or 2-D array, optional
        Initial state by name or in state order (shared), or one row per scenario;
        zero where not given.
    changes : list, optional
        Parameter changes during the run, e.g. a fault that starts at 0.5 s:
        ``[(0.5, {"Ra": 3.0})]`` for all scenarios, or one such list per scenario.  The
        integration stops at each change time and restarts with the new values.
    method : str, optional
        ``"auto"``, ``"dopri5"`` or ``"rodas4"``; default the kernel's.  ``"auto"``
        takes ``rodas4`` when the Jacobian's spectral radius at the start makes explicit
        steps stability-limited (see :data:`STIFF_STEPS`).
    rtol, atol : float
        Tolerances of the per-step error control (scaled RMS norm, as ``solve_ivp``).
    max_step : float
        Largest step, s.
    max_steps : int
        Step budget per scenario (accepted plus rejected).
    workers : int, optional
        Threads (one per core by default for batches of at least two packs).

    Returns
    -------
    BatchResult
        Trajectories, status and message per scenario.

    Raises
    ------
    SimulationError
        On bad arguments: unknown parameter or state, malformed table, bad time span
        or sample times, unknown method.  Never for a failing scenario: that is
        reported in its status.

    Examples
    --------
    >>> from bg_core.examples import load_example
    >>> from bg_core.causality import assign_causality
    >>> from bg_core.equations import derive_state_equations
    >>> bg = load_example("series_rlc")
    >>> eqs = derive_state_equations(bg, assign_causality(bg))
    >>> res = simulate_batch(eqs, [{"R": 10.0}, {"R": 20.0}], 0.5)
    >>> res.x.shape, [round(float(v), 4) for v in res.y[:, -1, 1]]
    ((2, 501, 2), [1.0, 1.0])
    """
    kernel = eqs if isinstance(eqs, BatchKernel) else compile_batch(eqs)
    e = kernel.eqs
    try:  # integers (t_end=2) would make integer segment arrays for a double kernel
        t_start, t_end = float(t_start), float(t_end)
    except (TypeError, ValueError):
        raise SimulationError(f"model {e.name!r}: t_start and t_end must be numbers, found "
                              f"{t_start!r} and {t_end!r}") from None
    if not (math.isfinite(t_end) and math.isfinite(t_start)) or t_end <= t_start:
        raise SimulationError(f"model {e.name!r}: t_end must be a finite number greater than "
                              f"t_start ({t_start}), found {t_end}")
    rtol, atol = _number(e, "rtol", rtol), _number(e, "atol", atol)
    max_step = _number(e, "max_step", max_step)
    if t_eval is None:
        if not isinstance(n_points, int | np.integer) or n_points < 1:
            raise SimulationError(f"model {e.name!r}: n_points must be an integer of at least "
                                  f"1, found {n_points!r}")
        te = np.linspace(t_start, t_end, n_points)
    else:
        try:
            te = np.asarray(t_eval, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise SimulationError(f"model {e.name!r}: t_eval must be numbers, found "
                                  f"{type(t_eval).__name__}") from None
        if te.size == 0 or np.any(np.diff(te) <= 0) or te[0] < t_start or te[-1] > t_end \
                or not np.all(np.isfinite(te)):
            raise SimulationError(f"model {e.name!r}: t_eval must be increasing and within "
                                  f"[{t_start}, {t_end}]")
    if not (rtol > 0 and atol >= 0 and math.isfinite(rtol) and math.isfinite(atol)):
        raise SimulationError(f"model {e.name!r}: tolerances must be positive, found "
                              f"rtol={rtol}, atol={atol}")
    if not max_step > 0:
        raise SimulationError(f"model {e.name!r}: max_step must be positive, found {max_step}")
    if not isinstance(max_steps, int | np.integer) or max_steps < 1:
        raise SimulationError(f"model {e.name!r}: max_steps must be a positive integer, "
                              f"found {max_steps!r}")
    meth = kernel.method if method is None else method
    if meth not in METHODS:
        raise SimulationError(f"model {e.name!r}: method must be one of {', '.join(METHODS)}, "
                              f"found {meth!r}")
    ids, P = parameter_matrix(e, params, allow_nonfinite=True)
    n = P.shape[0]
    X0 = initial_states(e, x0, n)
    P_initial = P.copy()
    segt, segp, nseg = segments(e, P, changes, t_start, t_end)
    status, messages = input_status(e, P_initial, X0)
    names = [p.name for p in e.params]
    units = {s.name: u for s, u in zip(e.states, e.state_units, strict=True) if u}
    units.update({y: u for y, u in zip(e.outputs, e.output_units, strict=True) if u})

    if kernel.backend != "c":
        return simulate_reference(e, ids, P_initial, X0, segt, segp, nseg, te, t_start, t_end,
                                  status, messages, rtol, atol, max_step, meth, units)
    if meth == "auto":
        meth = _choose_method(kernel, P_initial, X0, t_start, t_end)

    nx, ny = len(e.states), len(e.outputs)
    nt = te.size
    xo = np.empty((n, nt, max(nx, 1)))  # the kernel writes every sample (NaN if not reached)
    yo = np.empty((n, nt, max(ny, 1)))
    tfail = np.zeros(n)
    hlast = np.zeros(n)
    nacc = np.zeros(n, dtype=np.int64)
    nrej = np.zeros(n, dtype=np.int64)
    nfev = np.zeros(n, dtype=np.int64)
    x0c = np.zeros((n, max(nx, 1)))
    x0c[:, :nx] = X0
    segt = np.ascontiguousarray(segt)
    segp = np.ascontiguousarray(segp)
    nseg = np.ascontiguousarray(nseg, dtype=np.int32)
    te_c = np.ascontiguousarray(te)
    S = segt.shape[1]

    def job(s0: int, s1: int) -> ctypes.Structure:
        return _batch_c.Job(
            s1 - s0, S, nt, _METHOD_CODE[meth],
            _ptr(x0c, s0), _ptr(segt, s0), _ptr(segp, s0), _ptr(nseg, s0), _ptr(te_c),
            float(t_start), float(t_end), float(rtol), float(atol), 0.0,
            float(max_step) if math.isfinite(max_step) else float(t_end - t_start),
            int(max_steps),
            _ptr(xo, s0), _ptr(yo, s0), _ptr(status, s0), _ptr(tfail, s0), _ptr(hlast, s0),
            _ptr(nacc, s0), _ptr(nrej, s0), _ptr(nfev, s0))

    W = kernel.lanes
    n_packs = -(-n // W)
    if workers is None:
        workers = _cpu_count() if n_packs >= 2 else 1
    workers = max(1, min(int(workers), n_packs))
    wall = time.perf_counter()
    if workers == 1:
        chunks = [(0, n)]
    else:
        per = max(1, n_packs // (workers * 4))
        chunks = [(a * W, min(n, (a + per) * W)) for a in range(0, n_packs, per)]
    jobs = [job(a, b) for a, b in chunks]

    def run(j: ctypes.Structure) -> int:
        return int(kernel._lib.bgk_solve(ctypes.byref(j)))

    if workers == 1:
        codes = [run(j) for j in jobs]
    else:
        with ThreadPoolExecutor(max_workers=workers) as ex:
            codes = list(ex.map(run, jobs))
    wall = time.perf_counter() - wall
    if any(c != 0 for c in codes):
        raise SimulationError(f"model {e.name!r}: the batch kernel could not allocate memory")
    for s in range(n):
        if status[s] != STATUS_BAD_INPUT:
            messages[s] = status_message(int(status[s]), float(tfail[s]), float(hlast[s]),
                                         max_steps)
    return BatchResult(
        e.name, readonly(te), tuple(x.name for x in e.states),
        readonly(np.ascontiguousarray(xo[:, :, :nx]), copy=False), e.outputs,
        readonly(np.ascontiguousarray(yo[:, :, :ny]), copy=False), tuple(ids), tuple(names),
        readonly(P_initial, copy=False), readonly(status, np.int64), tuple(messages),
        readonly(nacc, copy=False), readonly(nrej, copy=False), readonly(nfev, copy=False),
        meth, "c", wall, units)


def _cpu_count() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)




def run_batch_file(eqs: StateEquations, batch: str, t_end: float, out_path: Path | None,
                   *, points: int = 501, rtol: float = 1e-6, atol: float = 1e-9,
                   method: str = "auto") -> dict[str, Any]:
    """Simulate every parameter set of a CSV file and write the results (``--batch``).

    Reads the parameter table (one set per row, columns named by parameter, optional
    ``scenario`` or ``id`` column), runs :func:`simulate_batch` and writes one Parquet
    file in long form (``scenario, t, states..., outputs..., status, message``),
    atomically.  Printing is left to the caller.

    Parameters
    ----------
    eqs : StateEquations
        The model's equations.
    batch : str
        Path of the parameter CSV.
    t_end : float
        End time, s.
    out_path : pathlib.Path or None
        Results file (``.parquet``, or ``.csv``); none: summary only.
    points : int
        Number of output samples.
    rtol, atol : float
        Tolerances.
    method : str
        ``auto``, ``dopri5``, ``rodas4`` (or the solve_ivp names RK45, DOP853, Radau,
        BDF, LSODA, mapped onto them).

    Returns
    -------
    dict
        The JSON-able summary: counts, failed scenarios with reasons, method, backend,
        timings, cache hit, output path.

    Raises
    ------
    DataError
        If the CSV is missing, empty, names an unknown parameter column or holds a
        value that is not a finite number, or the method is unknown.
    """
    meth = CLI_METHODS.get(str(method).lower())
    if meth is None:
        raise DataError(f"--method {method}: expected one of auto, dopri5, rodas4 "
                        "(or RK45, DOP853, Radau, BDF, LSODA)")
    table = read_batch_csv(batch, eqs)
    t_eval = np.linspace(0.0, t_end, int(points))
    kernel = compile_batch(eqs, method=meth)
    res = simulate_batch(kernel, table, t_end, t_eval=t_eval, rtol=float(rtol),
                         atol=float(atol))
    if out_path is not None:
        write_frame(res.to_frame(), Path(out_path))
    n = len(res)
    failed = [k for k in range(n) if res.status[k] < 0]
    return {
        "model": res.name, "scenarios": n, "succeeded": n - len(failed),
        "failed": [{"scenario": res.scenarios[k], "status": int(res.status[k]),
                    "message": res.message[k]} for k in failed],
        "method": res.method, "backend": res.backend, "samples": int(res.t.size),
        "t_end": float(t_end), "wall_seconds": res.wall_seconds,
        "rate": n / res.wall_seconds if res.wall_seconds > 0 else math.inf,
        "compile_seconds": kernel.compile_seconds, "cache_hit": kernel.cache_hit,
        "out": str(out_path) if out_path is not None else None,
    }

