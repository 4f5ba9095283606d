"""The batch kernel: generation, compilation, disk cache and loading of a model's library.

:func:`compile_batch` generates C from the sympy state equations
(:mod:`bg_core._codegen`), compiles it with the driver (:mod:`bg_core._batch_c`) into a
shared library cached on disk under a key of the equations, generator, compiler, CPU and
flags, and loads it with :mod:`ctypes` into a :class:`BatchKernel`; the kernels loaded
in this process are kept in a small memo.  :mod:`bg_core.batch` re-exports the public
names and runs the kernels.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import re
import time
import warnings
from collections import OrderedDict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from bg_core import _batch_c
from bg_core._batch_inputs import parameter_matrix
from bg_core._codegen import CODEGEN_VERSION, equations_fingerprint, generate_model_code
from bg_core.equations import StateEquations
from bg_core.exceptions import BondGraphWarning, SimulationError

__all__ = ["BatchKernel", "DEFAULT_LANES", "KernelMemo", "LOADED_KERNELS", "METHODS",
           "compile_batch"]

#: Integration methods: ``"auto"`` chooses between the other two.
METHODS = ("auto", "dopri5", "rodas4")

#: Scenarios per pack (lanes); 16 doubles = four AVX2 registers per variable.
DEFAULT_LANES = 16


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
        """Pickle as the recipe (equations and options).

        Unpickling loads the kernel from the disk cache of the receiving machine (or
        compiles it there).
        """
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
        pv[:len(e.params)] = parameter_matrix(e, [dict(params or {})], allow_nonfinite=True)[1][0]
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
    if cache and memo_key in LOADED_KERNELS:
        k = LOADED_KERNELS[memo_key]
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
        LOADED_KERNELS[memo_key] = kernel
    return kernel




class KernelMemo:
    """The kernels loaded in this process, least recently used first out.

    A library stays mapped once loaded, so the memo only saves the disk look-up and the
    ``ctypes`` set-up; it holds at most ``size`` kernels.  It reads and writes like a
    dict (``key in memo``, ``memo[key]``, ``memo[key] = kernel``, ``clear()``).

    Parameters
    ----------
    size : int
        Most kernels held.
    """

    def __init__(self, size: int) -> None:
        self.size = size
        self._items: OrderedDict[tuple[Any, ...], BatchKernel] = OrderedDict()

    def __contains__(self, key: object) -> bool:
        return key in self._items

    def __getitem__(self, key: tuple[Any, ...]) -> BatchKernel:
        self._items.move_to_end(key)
        return self._items[key]

    def __setitem__(self, key: tuple[Any, ...], kernel: BatchKernel) -> None:
        self._items[key] = kernel
        self._items.move_to_end(key)
        while len(self._items) > self.size:
            self._items.popitem(last=False)

    def __len__(self) -> int:
        return len(self._items)

    def clear(self) -> None:
        """Forget every kernel."""
        self._items.clear()


#: Kernels loaded in this process, by (equations, lanes, compiler, cache folder).
LOADED_KERNELS = KernelMemo(32)


def _rebuild_kernel(eqs: StateEquations, method: str, lanes: int) -> BatchKernel:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", BondGraphWarning)
        return compile_batch(eqs, method=method, lanes=lanes)


def _private_dir() -> str:
    d = _batch_c.cache_dir() / "uncached"
    d.mkdir(parents=True, exist_ok=True)
    return str(d)


