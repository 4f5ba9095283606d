"""The C half of the batch engine (private): integrator source, compiler, disk cache.

The kernel is one C translation unit: the model code of :mod:`bg_core._codegen`
followed by :data:`DRIVER`, which holds the two integrators.  Both advance a *pack* of
``W`` scenarios (lanes) at once, every lane with its own time, step size and error
control, so that a lane's trajectory is bit-for-bit independent of which other
scenarios share its pack (results do not depend on batch size or order):

* ``dopri5``: Dormand-Prince 5(4) with the PI step-size controller and the fourth-order
  dense output of Hairer's DOPRI5 [1]_;
* ``rodas4``: the L-stable, stiffly accurate Rosenbrock method RODAS (order 4(3)) of
  Hairer and Wanner [2]_ with its third-order dense output, using the symbolic Jacobian
  and ``df/dt``; the linear systems are factorised lane-wise without pivoting (a tiny
  pivot rejects the step and halves it: as ``h -> 0`` the matrix tends to ``I/(h*gamma)``).

A lane stops exactly at its parameter-change times and at the time breakpoints of the
model (``t > 0.5`` ...), restarts there, and samples its outputs at the requested times
by dense output.  A lane whose state becomes non-finite, whose step size collapses or
that exceeds its step budget is marked failed and frozen; the others go on.

References
----------
.. [1] E. Hairer, S. P. Norsett, G. Wanner, *Solving Ordinary Differential Equations I*,
   2nd ed., Springer 1993, sec. II.4-II.6 (DOPRI5, dense output, PI control).
.. [2] E. Hairer, G. Wanner, *Solving Ordinary Differential Equations II*, 2nd ed.,
   Springer 1996, sec. IV.7 (Rosenbrock methods, RODAS).
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import os
import platform
import shutil
import subprocess
import tempfile
from pathlib import Path

from bg_core._c_driver_dopri5 import DOPRI5
from bg_core._c_driver_entry import ENTRY
from bg_core._c_driver_pack import PACK
from bg_core._c_driver_rodas4 import RODAS4
from bg_core.exceptions import SimulationError
from bg_core.fileio import temporary_path

__all__ = ["DRIVER", "ABI_VERSION", "cache_dir", "compiler_identity", "build_library",
           "compiler_diagnostics", "driver_object", "load_library", "Job", "C_FLAGS"]

ABI_VERSION = 9

#: Compiler flags.  ``-march=native`` tunes for the machine the kernel runs on; the cache
#: key includes the CPU's identity, so a cache shared by different machines never
#: loads a library built for another instruction set.  No ``-ffast-math``: the
#: non-finite checks must keep working; libmvec is reached with ``declare simd``.
C_FLAGS = ("-O3", "-march=native", "-mprefer-vector-width=256", "-fno-math-errno",
           "-fno-trapping-math", "-fopenmp-simd", "-fPIC", "-shared", "-std=gnu11")

#: The integrator source, one translation unit linked with every model's code (its
#: four parts live in :mod:`bg_core._c_driver_pack`, :mod:`bg_core._c_driver_dopri5`,
#: :mod:`bg_core._c_driver_rodas4` and :mod:`bg_core._c_driver_entry`).
DRIVER = PACK + DOPRI5 + RODAS4 + ENTRY



class Job(ctypes.Structure):
    """The ``bgk_job`` struct of :data:`DRIVER` (same field order and types)."""

    _fields_ = [
        ("n", ctypes.c_int32), ("S", ctypes.c_int32), ("nt", ctypes.c_int32),
        ("method", ctypes.c_int32),
        ("x0", ctypes.c_void_p), ("segt", ctypes.c_void_p), ("segp", ctypes.c_void_p),
        ("nseg", ctypes.c_void_p), ("te", ctypes.c_void_p),
        ("t0", ctypes.c_double), ("tend", ctypes.c_double), ("rtol", ctypes.c_double),
        ("atol", ctypes.c_double), ("h0", ctypes.c_double), ("hmax", ctypes.c_double),
        ("maxsteps", ctypes.c_int64),
        ("xo", ctypes.c_void_p), ("yo", ctypes.c_void_p), ("status", ctypes.c_void_p),
        ("tfail", ctypes.c_void_p), ("hlast", ctypes.c_void_p),
        ("nacc", ctypes.c_void_p), ("nrej", ctypes.c_void_p), ("nfev", ctypes.c_void_p),
    ]


def cache_dir() -> Path:
    """The kernel cache folder: ``$BG_PROGNOSIS_CACHE`` or ``~/.cache/bg-prognosis``.

    Returns
    -------
    pathlib.Path
        The folder (``kernels`` below it holds the libraries); not created here.
    """
    env = os.environ.get("BG_PROGNOSIS_CACHE")
    base = Path(env) if env else Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")
                                      ) / "bg-prognosis"
    return base / "kernels"


def _cpu_identity() -> str:
    """Model name and feature flags of the CPU (part of the cache key)."""
    info = ""
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as fh:
            seen = set()
            for line in fh:
                key = line.split(":", 1)[0].strip()
                if key in ("model name", "flags", "vendor_id", "cpu family", "model") \
                        and key not in seen:
                    seen.add(key)
                    info += line
    except OSError:
        pass
    return platform.machine() + "|" + hashlib.sha256(info.encode()).hexdigest()[:16]


@functools.lru_cache(maxsize=8)
def compiler_identity(cc: str) -> str | None:
    """The compiler's path and version, or None when it cannot be run.

    Parameters
    ----------
    cc : str
        Compiler command (``gcc``).

    Returns
    -------
    str or None
        ``"<path>|<version>|<cpu>"``.
    """
    path = shutil.which(cc)
    if path is None:
        return None
    try:
        out = subprocess.run([path, "-dumpfullversion", "-dumpversion"], capture_output=True,
                             text=True, timeout=30, check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return f"{path}|{out}|{_cpu_identity()}"


def _run(cmd: list[str], what: str, source: str | None = None) -> str:
    """Run the compiler (``source`` on its standard input) and return its diagnostics."""
    try:
        proc = subprocess.run(cmd, input=source, capture_output=True, text=True, timeout=600)
    except (OSError, subprocess.SubprocessError) as err:
        raise SimulationError(f"compiler {cmd[0]!r} could not be run: {err}") from err
    if proc.returncode != 0:
        msg = (proc.stderr or proc.stdout).strip().splitlines()
        head = " / ".join(msg[:3]) if msg else f"exit status {proc.returncode}"
        raise SimulationError(f"compiler {cmd[0]!r} failed on the {what}: {head}")
    return (proc.stderr or "").strip()


def _compile_to(final: Path, cmd: list[str], what: str, source: str) -> str:
    """Compile into a temporary name beside ``final``, then rename it into place."""
    tmp = temporary_path(final)
    try:
        diagnostics = _run([*cmd, "-o", str(tmp)], what, source)
        os.replace(tmp, final)
    finally:
        tmp.unlink(missing_ok=True)
    return diagnostics


def _driver_command(cc: str, flags: tuple[str, ...], lanes: int, libmvec: bool) -> list[str]:
    return [cc, *[f for f in flags if f != "-shared"], "-c", f"-DW={lanes}",
            f"-DBGK_ABI={ABI_VERSION}", *(["-DBGK_LIBMVEC"] if libmvec else []),
            "-x", "c", "-"]


def _kernel_command(cc: str, flags: tuple[str, ...], driver: Path, libmvec: bool
                    ) -> list[str]:
    return [cc, *flags, *(["-DBGK_LIBMVEC"] if libmvec else []), "-x", "c", "-",
            "-x", "none", str(driver), "-lm", "-Wl,-z,defs"]


def driver_object(cc: str, flags: tuple[str, ...], lanes: int, libmvec: bool) -> Path:
    """The compiled integrator (:data:`DRIVER`) for ``lanes`` lanes, built once and cached.

    Parameters
    ----------
    cc : str
        Compiler command.
    flags : tuple of str
        Compiler flags.
    lanes : int
        Lanes per pack.
    libmvec : bool
        Whether to declare the libmvec SIMD variants.

    Returns
    -------
    pathlib.Path
        The object file.

    Raises
    ------
    SimulationError
        If the compiler fails.
    """
    ident = compiler_identity(cc) or cc
    key = hashlib.sha256("\0".join([DRIVER, ident, " ".join(flags), str(lanes), str(libmvec),
                                     str(ABI_VERSION)]).encode()).hexdigest()[:24]
    obj = cache_dir() / f"driver-W{lanes}-{key}.o"
    if obj.is_file():
        return obj
    obj.parent.mkdir(parents=True, exist_ok=True)
    _compile_to(obj, _driver_command(cc, flags, lanes, libmvec), "batch driver", DRIVER)
    return obj


def build_library(source: str, target: Path, cc: str, flags: tuple[str, ...], lanes: int,
                  libmvec: bool) -> None:
    """Compile a model's code and link it with the driver into ``target`` (atomically).

    Parameters
    ----------
    source : str
        The model's C code (:func:`bg_core._codegen.generate_model_code`).
    target : pathlib.Path
        Where the library goes; written under a temporary name, then renamed.
    cc : str
        Compiler command.
    flags : tuple of str
        Compiler flags.
    lanes : int
        Lanes per pack (must match the model code).
    libmvec : bool
        Whether to declare the libmvec SIMD variants (``-DBGK_LIBMVEC``).

    Raises
    ------
    SimulationError
        If the compiler fails; the message holds the start of its diagnostics.
    """
    drv = driver_object(cc, flags, lanes, libmvec)
    target.parent.mkdir(parents=True, exist_ok=True)
    _compile_to(target, _kernel_command(cc, flags, drv, libmvec), "batch kernel", source)


def compiler_diagnostics(source: str, cc: str = "gcc", lanes: int = 16, *,
                         warnings: tuple[str, ...] = ("-Wall", "-Wextra"),
                         libmvec: bool = True) -> str:
    """What the compiler says about the driver and a model's code, with warnings enabled.

    Compiles :data:`DRIVER` and ``source`` with :data:`C_FLAGS` plus ``warnings`` and
    links them, in a scratch folder (nothing is cached), as :func:`build_library` does.

    Parameters
    ----------
    source : str
        The model's C code (:func:`bg_core._codegen.generate_model_code`).
    cc : str
        Compiler command.
    lanes : int
        Lanes per pack (must match the model code).
    warnings : tuple of str
        Warning flags to add.
    libmvec : bool
        Whether to declare the libmvec SIMD variants.

    Returns
    -------
    str
        The compiler's diagnostics (empty when it printed nothing).

    Raises
    ------
    SimulationError
        If the compiler cannot be run or fails.
    """
    flags = (*C_FLAGS, *warnings)
    with tempfile.TemporaryDirectory(prefix="bgk-check-") as tmp:
        drv = Path(tmp) / "driver.o"
        said = [_compile_to(drv, _driver_command(cc, flags, lanes, libmvec), "batch driver",
                            DRIVER),
                _compile_to(Path(tmp) / "kernel.so", _kernel_command(cc, flags, drv, libmvec),
                            "batch kernel", source)]
    return "\n".join(x for x in said if x)


def load_library(path: Path) -> ctypes.CDLL:
    """Load a kernel library and declare its entry points.

    Parameters
    ----------
    path : pathlib.Path
        The library.

    Returns
    -------
    ctypes.CDLL
        The library, with ``bgk_info``, ``bgk_eval`` and ``bgk_solve`` typed.

    Raises
    ------
    OSError
        If the library cannot be loaded.
    """
    lib = ctypes.CDLL(str(path))
    lib.bgk_info.argtypes = [ctypes.POINTER(ctypes.c_int64)]
    lib.bgk_info.restype = ctypes.c_int
    lib.bgk_eval.argtypes = [ctypes.c_int, ctypes.c_double, ctypes.c_void_p, ctypes.c_void_p,
                             ctypes.c_void_p]
    lib.bgk_eval.restype = ctypes.c_int
    lib.bgk_solve.argtypes = [ctypes.POINTER(Job)]
    lib.bgk_solve.restype = ctypes.c_int
    return lib
