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
returns a kernel that uses the reference path (:func:`bg_core.simulate.simulate`).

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
import hashlib
import math
import os
import re
import time
import warnings
from collections.abc import Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from bg_core import _batch_c
from bg_core._codegen import CODEGEN_VERSION, equations_fingerprint, generate_model_code
from bg_core.equations import StateEquations
from bg_core.exceptions import BondGraphWarning, DataError, SimulationError
from bg_core.simulate import SimulationResult

__all__ = [
    "BatchKernel",
    "BatchResult",
    "METHODS",
    "compile_batch",
    "simulate_batch",
    "run_batch_file",
    "stiffness_estimate",
]

#: Integration methods: ``"auto"`` chooses between the other two.
METHODS = ("auto", "dopri5", "rodas4")

#: Scenarios per pack (lanes); 16 doubles = four AVX2 registers per variable.
DEFAULT_LANES = 16

#: ``"auto"`` takes ``rodas4`` when explicit Dormand-Prince would need more than this many
#: stability-limited steps: ``T * max(-Re lambda) / 3.3`` over the Jacobian's eigenvalues
#: that are mainly damped (``|Re| >= |Im|``) at the start of the run, 3.3 being the
#: extent of DOPRI5's stability region along the negative real axis.  Fast oscillatory
#: modes are left out: an implicit method must resolve them too.
STIFF_STEPS = 2000

_STATUS_RUN = 1
_STATUS_BAD_INPUT = -4
_METHOD_CODE = {"dopri5": 0, "rodas4": 1}


# ----------------------------------------------------------------------------------
# Kernel
# ----------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class BatchKernel:
    """A batch integrator compiled for one model.

    Build it with :func:`compile_batch`; pass it to :func:`simulate_batch`.

    Parameters
    ----------
    eqs : StateEquations
        The equations it was generated from.
    method : str
        Default method: ``"auto"``, ``"dopri5"`` or ``"rodas4"``.
    backend : str
        ``"c"`` (the compiled library) or ``"reference"`` (fallback on
        :func:`bg_core.simulate.simulate`, one scenario at a time).
    lanes : int
        Scenarios per pack.
    key : str
        Cache key (hash of the equations, generator, compiler, CPU and flags).
    path : str or None
        The shared library in the cache (None when compiled with ``cache=False``).
    cache_hit : bool
        Whether the library came from the disk cache.
    compile_seconds : float
        Time spent in :func:`compile_batch` (code generation and compilation, or loading).
    symbolic_jacobian : bool
        Whether ``rodas4`` uses a symbolic Jacobian (else finite differences).
    n_breakpoints : int
        Number of time breakpoints the model's conditions on ``t`` give.
    """

    eqs: StateEquations
    method: str
    backend: str
    lanes: int
    key: str
    path: str | None
    cache_hit: bool
    compile_seconds: float
    symbolic_jacobian: bool
    n_breakpoints: int = 0
    _lib: Any = field(default=None, repr=False, compare=False)

    def __reduce__(self) -> tuple[Any, ...]:
        """Pickle as the recipe (equations and options): unpickling loads the kernel from
        the disk cache of the receiving machine (or compiles it there)."""
        return (_rebuild_kernel, (self.eqs, self.method, self.lanes))

    def evaluate(self, what: str, t: float, x: Sequence[float] | np.ndarray,
                 params: Mapping[str, float] | None = None) -> np.ndarray:
        """Evaluate a compiled function at one point (for checks and diagnostics).

        Parameters
        ----------
        what : str
            ``"rhs"`` (state derivatives), ``"jacobian"`` (``df/dx``, ``n x n``),
            ``"outputs"``, ``"dfdt"`` or ``"breakpoints"``.
        t : float
            Time.
        x : sequence of float
            State, in state order.
        params : mapping of str to float, optional
            Parameter values that differ from the model's.

        Returns
        -------
        numpy.ndarray
            The values.

        Raises
        ------
        SimulationError
            If the kernel is not compiled (reference backend), ``what`` is unknown or
            the arguments do not fit the model.
        """
        codes = {"rhs": 0, "jacobian": 1, "outputs": 2, "dfdt": 3, "breakpoints": 4}
        if what not in codes:
            raise SimulationError(f"evaluate: unknown function {what!r} "
                                  f"(expected one of {', '.join(codes)})")
        if self._lib is None:
            raise SimulationError(f"model {self.eqs.name!r}: the batch kernel is not compiled "
                                  f"(backend {self.backend!r})")
        e = self.eqs
        nx, ny = len(e.states), len(e.outputs)
        xv = np.zeros(max(nx, 1))
        arr = np.asarray(x, dtype=float).reshape(-1)
        if arr.size != nx:
            raise SimulationError(f"model {e.name!r}: x has {arr.size} values, expected {nx}")
        xv[:nx] = arr
        pv = np.zeros(max(len(e.params), 1))
        pv[:len(e.params)] = _parameter_matrix(e, [dict(params or {})], allow_nonfinite=True)[1][0]
        size = {0: nx, 1: nx * nx, 2: ny, 3: nx, 4: self.n_breakpoints}[codes[what]]
        out = np.zeros(max(size, 1))
        n = self._lib.bgk_eval(codes[what], float(t), xv.ctypes.data, pv.ctypes.data,
                               out.ctypes.data)
        res = out[:n].copy()
        return res.reshape(nx, nx) if what == "jacobian" else res


def _kernel_key(fingerprint: str, ident: str, flags: Sequence[str], lanes: int) -> str:
    h = hashlib.sha256()
    for part in (fingerprint, ident, " ".join(flags), str(lanes), str(_batch_c.ABI_VERSION),
                 CODEGEN_VERSION, hashlib.sha256(_batch_c.DRIVER.encode()).hexdigest()):
        h.update(part.encode())
        h.update(b"\0")
    return h.hexdigest()


def _reference_kernel(eqs: StateEquations, method: str, lanes: int, why: str,
                      t0: float) -> BatchKernel:
    warnings.warn(
        f"model {eqs.name!r}: the compiled batch engine cannot run ({why}); "
        "falling back to the reference path (solve_ivp, one scenario at a time)",
        BondGraphWarning, stacklevel=3)
    return BatchKernel(eqs, method, "reference", lanes, "", None, False,
                       time.perf_counter() - t0, False, 0, None)


def compile_batch(
    eqs: StateEquations,
    *,
    method: str = "auto",
    lanes: int = DEFAULT_LANES,
    compiler: str = "gcc",
    cache: bool = True,
) -> BatchKernel:
    """Generate, compile (once) and load the batch integrator of a model.

    The library is cached in ``$BG_PROGNOSIS_CACHE`` (default
    ``~/.cache/bg-prognosis/kernels``) under a hash of the equations, the code
    generator, the compiler version, the CPU and the flags, so a second call, in this
    or any later process, only loads it.

    Parameters
    ----------
    eqs : StateEquations
        The equations (no unsolved algebraic loop).
    method : str
        Default method of the kernel: ``"auto"``, ``"dopri5"`` or ``"rodas4"``.
    lanes : int
        Scenarios per pack, a power of two from 1 to 64.
    compiler : str
        The C compiler command.
    cache : bool
        Whether to use the disk cache (``False`` always regenerates and recompiles the
        model's code; the library is then not kept on disk).

    Returns
    -------
    BatchKernel
        The kernel; ``backend == "reference"`` if the compiler is missing or fails
        (with a :class:`~bg_core.exceptions.BondGraphWarning`).

    Raises
    ------
    SimulationError
        If ``method`` or ``lanes`` is not valid, or the equations cannot be simulated
        at all (unsolved algebraic loop).

    Examples
    --------
    >>> from bg_core.examples import load_example
    >>> from bg_core.causality import assign_causality
    >>> from bg_core.equations import derive_state_equations
    >>> bg = load_example("series_rlc")
    >>> k = compile_batch(derive_state_equations(bg, assign_causality(bg)))
    >>> k.backend, k.eqs.n_states
    ('c', 2)
    """
    t0 = time.perf_counter()
    if method not in METHODS:
        raise SimulationError(f"compile_batch: method must be one of {', '.join(METHODS)}, "
                              f"found {method!r}")
    if not isinstance(lanes, int) or lanes < 1 or lanes > 64 or lanes & (lanes - 1):
        raise SimulationError(f"compile_batch: lanes must be a power of two from 1 to 64, "
                              f"found {lanes!r}")
    unsolved = eqs.unsolved_loops()
    if unsolved:
        raise SimulationError(
            f"model {eqs.name!r}: the algebraic loop through "
            f"{', '.join(unsolved[0].elements)} is not solved symbolically, so it cannot be "
            "simulated")
    ident = _batch_c.compiler_identity(compiler)
    if ident is None:
        return _reference_kernel(eqs, method, lanes, f"no C compiler {compiler!r} found", t0)
    flags = _batch_c.C_FLAGS
    memo_key = (eqs, lanes, compiler, str(_batch_c.cache_dir()))
    if cache and memo_key in _LOADED:
        k = _LOADED[memo_key]
        return BatchKernel(eqs, method, "c", lanes, k.key, k.path, True,
                           time.perf_counter() - t0, k.symbolic_jacobian, k.n_breakpoints,
                           k._lib)
    key = _kernel_key(equations_fingerprint(eqs), ident, flags, lanes)
    stem = re.sub(r"[^A-Za-z0-9_]+", "_", eqs.name)[:40] or "model"
    path = _batch_c.cache_dir() / f"{stem}-{key[:32]}.so"
    lib = None
    hit = False
    if cache and path.is_file():
        try:
            lib = _batch_c.load_library(path)
            hit = True
        except OSError:
            lib = None
    if lib is None:
        try:
            code = generate_model_code(eqs, lanes=lanes)
        except SimulationError as err:
            return _reference_kernel(eqs, method, lanes, str(err), t0)
        source = code.source
        target = path if cache else Path(_private_dir()) / f"{stem}-{key[:16]}-{os.getpid()}-" \
            f"{time.perf_counter_ns()}.so"
        try:
            try:
                _batch_c.build_library(source, target, compiler, flags, lanes, libmvec=True)
            except SimulationError:
                # an older glibc without the SIMD variants: plain libm calls
                _batch_c.build_library(source, target, compiler, flags, lanes, libmvec=False)
            lib = _batch_c.load_library(target)
        except (SimulationError, OSError) as err:
            return _reference_kernel(eqs, method, lanes, str(err), t0)
        path = target
        if not cache:
            target.unlink(missing_ok=True)  # the loaded mapping stays valid
    info = (ctypes.c_int64 * 16)()
    lib.bgk_info(info)
    want = (len(eqs.states), len(eqs.params), len(eqs.outputs))
    if tuple(info[:3]) != want or info[4] != lanes or info[7] != lanes \
            or info[6] != _batch_c.ABI_VERSION:
        raise SimulationError(
            f"model {eqs.name!r}: the cached kernel {path} does not match the equations "
            f"(sizes {tuple(info[:3])}, expected {want}); delete it and retry")
    kernel = BatchKernel(eqs, method, "c", lanes, key, str(path) if cache else None, hit,
                         time.perf_counter() - t0, bool(info[5]), int(info[3]), lib)
    if cache:
        if len(_LOADED) >= 32:
            _LOADED.pop(next(iter(_LOADED)))
        _LOADED[memo_key] = kernel
    return kernel


#: Kernels loaded in this process, by (equations, lanes, compiler, cache folder).
_LOADED: dict[tuple[Any, ...], BatchKernel] = {}


def _rebuild_kernel(eqs: StateEquations, method: str, lanes: int) -> BatchKernel:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", BondGraphWarning)
        return compile_batch(eqs, method=method, lanes=lanes)


def _private_dir() -> str:
    d = _batch_c.cache_dir() / "uncached"
    d.mkdir(parents=True, exist_ok=True)
    return str(d)


# ----------------------------------------------------------------------------------
# Inputs: parameter tables, initial states, changes
# ----------------------------------------------------------------------------------


_ID_COLUMNS = ("scenario", "id")


def _parameter_matrix(eqs: StateEquations, params: Any, *, allow_nonfinite: bool
                      ) -> tuple[list[Any], np.ndarray]:
    """Scenario ids and the parameter matrix (n_scenarios, n_params) in model order."""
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
        columns = {k: [r.get(k, math.nan if k not in _ID_COLUMNS else None) for r in rows]
                   for k in keys}
        missing = {k: [k not in r for r in rows] for k in keys}
        n = len(rows)
    else:
        raise SimulationError(f"model {eqs.name!r}: params must be a DataFrame, a mapping of "
                              f"columns or a list of mappings, found {type(params).__name__}")
    ids: list[Any] = list(range(n))
    mat = np.repeat(nominal[None, :], n, axis=0)
    for col, vals in columns.items():
        if col in _ID_COLUMNS and col not in index:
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


def _initial_states(eqs: StateEquations, x0: Any, n: int) -> np.ndarray:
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
            out[:, index[k]] = float(v)
        return out
    arr = np.asarray(x0, dtype=float)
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


def _segments(eqs: StateEquations, P: np.ndarray, changes: Any, t0: float, t_end: float
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Segment end times (n, S), parameters (n, S, np) and counts (n,)."""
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


@dataclass(frozen=True, eq=False)
class BatchResult:
    """Trajectories of a batch of scenarios of one model.

    Parameters
    ----------
    name : str
        Model name.
    t : numpy.ndarray
        Sample times, shape ``(n_times,)``.
    states : tuple of str
        State names.
    x : numpy.ndarray
        States, shape ``(n_scenarios, n_times, n_states)``; NaN where a failed
        scenario did not get to.
    outputs : tuple of str
        Output names.
    y : numpy.ndarray
        Outputs, shape ``(n_scenarios, n_times, n_outputs)``.
    scenarios : tuple
        Scenario ids (the ``scenario`` or ``id`` column, else 0, 1, ...).
    param_names : tuple of str
        Parameter names, model order.
    params : numpy.ndarray
        Initial parameter values of each scenario, shape ``(n_scenarios, n_params)``.
    status : numpy.ndarray
        Per scenario: 0 success; -1 step budget exceeded, -2 non-finite state,
        -3 step size collapsed, -4 invalid input, -5 singular Rosenbrock matrix.
    message : tuple of str
        Per-scenario explanation.
    n_steps, n_rejected, nfev : numpy.ndarray
        Accepted steps, rejected steps and right-hand-side evaluations per scenario.
    method : str
        The method used (``"dopri5"``, ``"rodas4"``; ``"reference"`` on the fallback).
    backend : str
        ``"c"`` or ``"reference"``.
    wall_seconds : float
        Integration wall time.
    units : mapping of str to str
        Units of states and outputs where known.
    """

    name: str
    t: np.ndarray
    states: tuple[str, ...]
    x: np.ndarray
    outputs: tuple[str, ...]
    y: np.ndarray
    scenarios: tuple[Any, ...]
    param_names: tuple[str, ...]
    params: np.ndarray
    status: np.ndarray
    message: tuple[str, ...]
    n_steps: np.ndarray
    n_rejected: np.ndarray
    nfev: np.ndarray
    method: str
    backend: str
    wall_seconds: float
    units: Mapping[str, str] = field(default_factory=dict)

    def __len__(self) -> int:
        """Number of scenarios."""
        return int(self.status.size)

    @property
    def success(self) -> np.ndarray:
        """Per-scenario success flags (``status >= 0``)."""
        return np.asarray(self.status >= 0)

    def scenario(self, k: int) -> SimulationResult:
        """One scenario as a :class:`~bg_core.simulate.SimulationResult`.

        Parameters
        ----------
        k : int
            Position of the scenario (not its id).

        Returns
        -------
        SimulationResult
            Its trajectory, status and message.
        """
        ok = ~np.isnan(self.x[k]).any(axis=1) if self.x.shape[2] else np.ones(self.t.size, bool)
        return SimulationResult(self.name, _ro(self.t[ok]), self.states, _ro(self.x[k][ok]),
                                self.outputs, _ro(self.y[k][ok]), dict(self.units),
                                int(self.status[k]), self.message[k], int(self.nfev[k]), 0.0)

    def to_frame(self) -> Any:
        """The results in long (tidy) form: one row per scenario and sample time.

        Columns: ``scenario``, ``t``, the states, the outputs (those not named like a
        state), ``status`` and ``message`` (repeated on each row of a scenario).  Units
        are in ``df.attrs["units"]``.

        Returns
        -------
        pandas.DataFrame
            ``n_scenarios * n_times`` rows.
        """
        import pandas as pd

        n, nt = self.x.shape[0], self.t.size
        data: dict[str, Any] = {
            "scenario": np.repeat(np.asarray(self.scenarios, dtype=object)
                                  if not _all_int(self.scenarios)
                                  else np.asarray(self.scenarios, dtype=np.int64), nt),
            "t": np.tile(self.t, n),
        }
        for i, s in enumerate(self.states):
            data[s] = self.x[:, :, i].reshape(-1)
        for i, s in enumerate(self.outputs):
            if s not in data:
                data[s] = self.y[:, :, i].reshape(-1)
        data["status"] = np.repeat(self.status.astype(np.int64), nt)
        data["message"] = np.repeat(np.asarray(self.message, dtype=object), nt)
        df = pd.DataFrame(data)
        df.attrs["units"] = {"t": "s", **dict(self.units)}
        df.attrs["model"] = self.name
        df.attrs["method"] = self.method
        return df


def _all_int(vals: Sequence[Any]) -> bool:
    return all(isinstance(v, int | np.integer) and not isinstance(v, bool) for v in vals)


def _ro(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a)
    a.flags.writeable = False
    return a


def _message(code: int, t: float, h: float, max_steps: int) -> str:
    if code == 0:
        return "the integration reached the end time"
    if code == -1:
        return f"more than {max_steps} steps needed; stopped at t = {t:.6g} s"
    if code == -2:
        return f"the state became non-finite at t = {t:.6g} s"
    if code == -3:
        return f"the step size collapsed to {h:.3g} s at t = {t:.6g} s"
    if code == -5:
        return f"the Rosenbrock matrix is repeatedly singular at t = {t:.6g} s"
    return f"integration failed with status {code} at t = {t:.6g} s"


# ----------------------------------------------------------------------------------
# Stiffness
# ----------------------------------------------------------------------------------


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
    if t_eval is None:
        if n_points < 1:
            raise SimulationError(f"model {e.name!r}: n_points must be at least 1")
        te = np.linspace(t_start, t_end, n_points)
    else:
        te = np.asarray(t_eval, dtype=float).reshape(-1)
        if te.size == 0 or np.any(np.diff(te) <= 0) or te[0] < t_start or te[-1] > t_end \
                or not np.all(np.isfinite(te)):
            raise SimulationError(f"model {e.name!r}: t_eval must be increasing and within "
                                  f"[{t_start}, {t_end}]")
    if not (rtol > 0 and atol >= 0 and math.isfinite(rtol) and math.isfinite(atol)):
        raise SimulationError(f"model {e.name!r}: tolerances must be positive, found "
                              f"rtol={rtol}, atol={atol}")
    if not max_step > 0:
        raise SimulationError(f"model {e.name!r}: max_step must be positive, found {max_step}")
    meth = kernel.method if method is None else method
    if meth not in METHODS:
        raise SimulationError(f"model {e.name!r}: method must be one of {', '.join(METHODS)}, "
                              f"found {meth!r}")
    ids, P = _parameter_matrix(e, params, allow_nonfinite=True)
    n = P.shape[0]
    X0 = _initial_states(e, x0, n)
    P_initial = P.copy()
    segt, segp, nseg = _segments(e, P, changes, t_start, t_end)
    status = np.full(n, _STATUS_RUN, dtype=np.int32)
    messages = [""] * n
    names = [p.name for p in e.params]
    for s in range(n):
        bad = [names[j] for j in range(len(names)) if not math.isfinite(P_initial[s, j])]
        badx = [e.states[i].name for i in range(len(e.states)) if not math.isfinite(X0[s, i])]
        if bad or badx:
            status[s] = _STATUS_BAD_INPUT
            snames = [x.name for x in e.states]
            what = (f"parameter {bad[0]!r} is {P_initial[s, names.index(bad[0])]}" if bad
                    else f"initial state {badx[0]!r} is {X0[s, snames.index(badx[0])]}")
            messages[s] = f"invalid input: {what}"
    units = {s.name: u for s, u in zip(e.states, e.state_units, strict=True) if u}
    units.update({y: u for y, u in zip(e.outputs, e.output_units, strict=True) if u})

    if kernel.backend != "c":
        return _simulate_reference(kernel, ids, P_initial, X0, segt, segp, nseg, te, t_start,
                                   t_end, status, messages, rtol, atol, max_step, meth, units)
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
        if status[s] != _STATUS_BAD_INPUT:
            messages[s] = _message(int(status[s]), float(tfail[s]), float(hlast[s]), max_steps)
    return BatchResult(
        e.name, _ro(te.copy()), tuple(x.name for x in e.states), _ro(xo[:, :, :nx]),
        e.outputs, _ro(yo[:, :, :ny]), tuple(ids), tuple(names), _ro(P_initial),
        _ro(status.astype(np.int64)), tuple(messages), _ro(nacc), _ro(nrej), _ro(nfev), meth,
        "c", wall, units)


def _cpu_count() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def _simulate_reference(kernel: BatchKernel, ids: list[Any], P: np.ndarray, X0: np.ndarray,
                        segt: np.ndarray, segp: np.ndarray, nseg: np.ndarray, te: np.ndarray,
                        t_start: float, t_end: float, status: np.ndarray, messages: list[str],
                        rtol: float, atol: float, max_step: float, method: str,
                        units: Mapping[str, str]) -> BatchResult:
    """The fallback: chained reference runs, one scenario at a time."""
    from bg_core.simulate import compile_numeric, simulate

    e = kernel.eqs
    nm = compile_numeric(e)
    n, nx, ny, nt = P.shape[0], len(e.states), len(e.outputs), te.size
    ref_method = {"auto": "auto", "dopri5": "RK45", "rodas4": "Radau"}[method]
    names = [p.name for p in e.params]
    xo = np.full((n, nt, nx), np.nan)
    yo = np.full((n, nt, ny), np.nan)
    nfev = np.zeros(n, dtype=np.int64)
    wall = time.perf_counter()
    for s in range(n):
        if status[s] == _STATUS_BAD_INPUT:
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
            res = simulate(nm, t_b, t_start=t_a, t_eval=grid, x0=x_init, params=pv,
                           method=ref_method, rtol=rtol, atol=atol, max_step=max_step)
            nfev[s] += res.nfev
            if not res.success:
                status[s] = res.status if res.status < 0 else -1
                messages[s] = res.message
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
        e.name, _ro(te.copy()), tuple(x.name for x in e.states), _ro(xo), e.outputs, _ro(yo),
        tuple(ids), tuple(names), _ro(P), _ro(status.astype(np.int64)), tuple(messages),
        _ro(zeros), _ro(zeros.copy()), _ro(nfev), "reference", "reference", wall, units)


# ----------------------------------------------------------------------------------
# Command line glue
# ----------------------------------------------------------------------------------


_CLI_METHOD = {"auto": "auto", "lsoda": "auto", "rk45": "dopri5", "dop853": "dopri5",
               "dopri5": "dopri5", "radau": "rodas4", "bdf": "rodas4", "rodas4": "rodas4"}


def _read_batch_csv(path: str, eqs: StateEquations) -> Any:
    import pandas as pd

    p = Path(path)
    if not p.is_file():
        raise DataError(f"--batch {path}: file not found")
    try:
        df = pd.read_csv(p, dtype=str, skipinitialspace=True, keep_default_na=False)
    except pd.errors.EmptyDataError:
        raise DataError(f"--batch {path}: the file is empty, expected a header row of "
                        "parameter names and one row per parameter set") from None
    except (pd.errors.ParserError, UnicodeDecodeError, OSError) as err:
        msg = " ".join(str(err).split())
        raise DataError(f"--batch {path}: cannot read it as CSV ({msg})") from None
    df.columns = [str(c).strip() for c in df.columns]
    if len(df) == 0:
        raise DataError(f"--batch {path}: no parameter sets (the file has a header but no rows)")
    names = [q.name for q in eqs.params]
    seen: set[str] = set()
    for c in df.columns:
        if c in seen:
            raise DataError(f"--batch {path}: column {c!r} appears twice")
        seen.add(c)
        if c in _ID_COLUMNS and c not in names:
            continue
        if c not in names:
            raise DataError(f"--batch {path}: column {c!r} is not a parameter of model "
                            f"{eqs.name!r} (parameters: {', '.join(names) or 'none'})")
    out: dict[str, Any] = {}
    for c in df.columns:
        if c in _ID_COLUMNS and c not in names:
            vals = [v.strip() for v in df[c]]
            out[c] = [int(v) if re.fullmatch(r"[+-]?\d+", v) else v for v in vals]
            continue
        col = []
        for r, v in enumerate(df[c], start=2):
            try:
                fv = float(v)
            except ValueError:
                raise DataError(f"--batch {path}: line {r}, column {c!r}: {v!r} is not a "
                                "number") from None
            if not math.isfinite(fv):
                raise DataError(f"--batch {path}: line {r}, column {c!r}: {v!r} is not a "
                                "finite number")
            col.append(fv)
        out[c] = col
    return pd.DataFrame(out)


def _write_parquet(df: Any, out: Path) -> None:
    tmp = out.with_name(f".{out.name}.tmp-{os.getpid()}")
    try:
        df.attrs = {}
        if out.suffix.lower() == ".csv":
            df.to_csv(tmp, index=False)
        else:
            df.to_parquet(tmp, index=False)
        os.replace(tmp, out)
    finally:
        if tmp.exists():
            tmp.unlink()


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
    meth = _CLI_METHOD.get(str(method).lower())
    if meth is None:
        raise DataError(f"--method {method}: expected one of auto, dopri5, rodas4 "
                        "(or RK45, DOP853, Radau, BDF, LSODA)")
    table = _read_batch_csv(batch, eqs)
    t_eval = np.linspace(0.0, t_end, int(points))
    kernel = compile_batch(eqs, method=meth)
    res = simulate_batch(kernel, table, t_end, t_eval=t_eval, rtol=float(rtol),
                         atol=float(atol))
    if out_path is not None:
        _write_parquet(res.to_frame(), Path(out_path))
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
