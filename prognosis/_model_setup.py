"""Per-process model setup and nominal reference runs of the campaign evaluator.

:func:`model_setup` loads, derives and compiles a model file once per process (a
:func:`functools.lru_cache` keyed by the resolved path and the file's SHA-256, so an
edited file is set up again); :func:`reference_run` gives one operating point's start
state and nominal output means, and :func:`prime_start_states` runs many start-ups at
once in threads.  Internal to :mod:`prognosis.evaluator` and
:mod:`prognosis.nominal_calibration`.
"""

from __future__ import annotations

import functools
import hashlib
import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from os import PathLike
from pathlib import Path
from typing import Any

import numpy as np

from prognosis.calibration import Reference, reference_key
from prognosis.campaign import OperatingPoint
from prognosis.campaign_spec import CampaignSpec, spec_for_model
from prognosis.exceptions import CampaignError

__all__ = [
    "REFERENCE_RTOL",
    "REFERENCE_ATOL",
    "THRESHOLD_FLOOR",
    "ModelSetup",
    "model_setup",
    "Settings",
    "load_param",
    "nominal_vector",
    "window_times",
    "reference_run",
    "prime_start_states",
    "settle_index",
    "profile_start",
]

#: Tolerances of the nominal reference runs (start states and reference windows).
REFERENCE_RTOL = 1e-8
REFERENCE_ATOL = 1e-8
#: Floor of thresholds and output scales.
THRESHOLD_FLOOR = 1e-12


# --------------------------------------------------------------------------- model setup


@dataclass(eq=False)
class ModelSetup:
    """Everything compiled for one model file in this process.

    ``references`` memoises this process's nominal reference runs (start states and
    reference windows) of the model.
    """

    path: str
    sha256: str
    name: str
    bg: Any
    kernel: Any
    ev: Any
    param_names: tuple[str, ...]
    nominal: np.ndarray
    state_names: tuple[str, ...]
    sensors: tuple[str, ...]  # sorted diagnostic sensors
    outputs: tuple[str, ...]  # model outputs that are not measured
    sensor_index: np.ndarray  # into BatchResult.y, per sensor
    output_index: np.ndarray
    command_params: frozenset[str]
    input_funcs: Mapping[str, Any]
    references: dict[Any, Reference] = field(default_factory=dict)


def file_hash(path: Path) -> str:
    """SHA-256 of a model file (hex)."""
    try:
        return hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError as err:
        raise CampaignError(f"{path}: cannot read the model file ({err.strerror})") from err


def model_setup(model_path: str | PathLike[str]) -> ModelSetup:
    """Load, derive and compile a model once per process (the kernel has a disk cache).

    Parameters
    ----------
    model_path : str or path-like
        The model file.

    Returns
    -------
    ModelSetup
        The same object for the same file contents (up to eight models are kept).

    Raises
    ------
    CampaignError
        On a missing file or a model without sensors.
    """
    path = Path(model_path)
    if not path.is_file():
        raise CampaignError(f"{path}: model file not found; expected a model TOML file")
    return _compiled(str(path.resolve()), file_hash(path))


@functools.lru_cache(maxsize=8)
def _compiled(resolved: str, digest: str) -> ModelSetup:
    import sympy

    from bg_core.arr import derive_arrs
    from bg_core.batch import compile_batch
    from bg_core.causality import assign_causality
    from bg_core.equations import derive_state_equations
    from bg_core.io import load_model
    from bg_core.residuals import compile_residuals

    path = Path(resolved)
    bg = load_model(resolved)
    eqs = derive_state_equations(bg, assign_causality(bg))
    sensors = tuple(sorted(n for n, s in bg.sensors.items() if s.diagnostic))
    if not sensors:
        raise CampaignError(f"{path}: the model has no sensors, so it has no residuals")
    arrs = derive_arrs(bg)
    ev = compile_residuals(arrs)
    outs = list(eqs.outputs)
    missing = [s for s in sensors if s not in outs]
    if missing:
        raise CampaignError(f"{path}: sensor {missing[0]!r} is not a simulated output")
    outputs = tuple(o for o in outs if o not in sensors)
    param_names = tuple(p.name for p in eqs.params)
    psyms = [sympy.Symbol(p) for p in param_names]
    command: set[str] = set()
    funcs = {}
    from bg_core.dbg import T

    for name, expr in ev.input_exprs.items():
        command |= {s.name for s in expr.free_symbols if s.name in param_names}
        funcs[name] = sympy.lambdify([T, *psyms], expr, modules="numpy", docstring_limit=0)
    setup = ModelSetup(
        path=resolved,
        sha256=digest,
        name=bg.name,
        bg=bg,
        kernel=compile_batch(eqs),
        ev=ev,
        param_names=param_names,
        nominal=np.asarray(eqs.param_values, dtype=float),
        state_names=tuple(s.name for s in eqs.states),
        sensors=sensors,
        outputs=outputs,
        sensor_index=np.array([outs.index(s) for s in sensors], dtype=int),
        output_index=np.array([outs.index(o) for o in outputs], dtype=int),
        command_params=frozenset(command),
        input_funcs=funcs,
    )
    return setup


@dataclass(frozen=True, slots=True)
class Settings:
    """Window, sampling, load parameter and solver settings of one evaluation."""

    duration: float
    n_points: int
    settle: float
    drift_step: float
    load_parameter: str | None
    rtol: float
    atol: float
    method: str
    threads: int
    max_steps: int


def load_param(setup: ModelSetup, requested: str | None) -> str | None:
    """The requested load parameter when the model has it, else None."""
    return requested if requested in setup.param_names else None


def nominal_vector(setup: ModelSetup, st: Settings, load_factor: float, where: str
                   ) -> np.ndarray:
    """Nominal parameter vector at a load factor (``where`` names the caller in errors)."""
    p = setup.nominal.copy()
    if st.load_parameter is not None:
        p[setup.param_names.index(st.load_parameter)] *= load_factor
    elif load_factor != 1.0:
        raise CampaignError(
            f"{where}: load factor {load_factor!r} but model {setup.name!r} has no load "
            f"parameter (its campaign specification names none it has); use load_factor 1.0")
    return p


def window_times(st: Settings, t_start: float) -> np.ndarray:
    """Sample times of a window starting at ``t_start``."""
    return np.linspace(t_start, t_start + st.duration, st.n_points)


def reference_run(setup: ModelSetup, st: Settings, profile: str, t_start: float,
                  load_factor: float, stored: Mapping[str, Reference]) -> Reference:
    """The nominal reference of an operating point: ``stored``, memoised or computed."""
    from bg_core.batch import simulate_batch

    key = reference_key(profile, load_factor)
    if key in stored:
        return stored[key]
    memo = (key, t_start, st)
    if memo in setup.references:
        return setup.references[memo]
    p = nominal_vector(setup, st, load_factor, f"operating point with profile {profile!r}")
    x0 = np.zeros(len(setup.state_names))
    x0_key = ("x0", float(t_start), float(load_factor), st.load_parameter)
    if x0_key in setup.references:
        x0 = np.asarray(setup.references[x0_key].x0)
    elif t_start > 0:
        r0 = simulate_batch(setup.kernel, p[None, :], t_start, n_points=2,
                            rtol=REFERENCE_RTOL, atol=REFERENCE_ATOL, workers=1,
                            max_steps=50_000_000)
        if not r0.success[0]:
            raise CampaignError(f"model {setup.name!r}: the reference run to t = {t_start:g} s "
                                f"failed ({r0.message[0]})")
        x0 = np.asarray(r0.x[0, -1], dtype=float)
        setup.references[x0_key] = Reference(profile, float(load_factor),
                                             tuple(float(v) for v in x0), {}, {})
    r1 = simulate_batch(setup.kernel, p[None, :], t_start + st.duration, t_start=t_start,
                        t_eval=window_times(st, t_start), x0=x0, rtol=REFERENCE_RTOL,
                        atol=REFERENCE_ATOL, workers=1, max_steps=50_000_000)
    if not r1.success[0]:
        raise CampaignError(f"model {setup.name!r}: the reference window at t = {t_start:g} s "
                            f"failed ({r1.message[0]})")
    k0 = settle_index(r1.t, st.settle)
    y = r1.y[0, k0:][:, setup.output_index]
    ref = Reference(
        profile, float(load_factor), tuple(float(v) for v in x0),
        {o: float(y[:, i].mean()) for i, o in enumerate(setup.outputs)},
        {o: max(float(np.sqrt(np.mean(y[:, i] ** 2))), THRESHOLD_FLOOR)
         for i, o in enumerate(setup.outputs)},
    )
    setup.references[memo] = ref
    return ref


def prime_start_states(
    model: str | PathLike[str],
    operating_points: Iterable[OperatingPoint],
    *,
    profiles: Mapping[str, float] | None = None,
    include_rated: bool = True,
    workers: int | None = None,
    spec: CampaignSpec | None = None,
) -> int:
    """Run the reference start-ups of several operating points at once, in threads.

    Every operating point needs the state its window starts from: a tight-tolerance run
    with nominal parameters from standstill to the window start (up to 40 s of model
    time for the cruise profile, a few seconds of wall time each).  One by one, the
    training and held-out operating points of the traction drive cost about 35 s;
    here the runs that share a start time go as lanes of one batch call, and the calls
    run in parallel threads (the compiled kernel releases the GIL), which the later
    ``calibrate``, ``default_sensor_noise`` and ``with_references`` calls
    then find in this process's cache.

    Parameters
    ----------
    model : str or path-like
        The model file.
    operating_points : iterable of OperatingPoint
        Operating points whose start states to compute.
    profiles : mapping of str to float, optional
        Window start per profile (default: the specification's).
    include_rated : bool
        Also the rated load (load factor 1) of every profile used, which
        ``default_sensor_noise`` needs.
    workers : int, optional
        Threads (default: one per core).
    spec : CampaignSpec, optional
        The model's campaign specification (its profiles and load parameter); default
        :func:`prognosis.campaign_spec.spec_for_model`.

    Returns
    -------
    int
        Number of start states computed (those already cached are skipped).

    Raises
    ------
    CampaignError
        On an unknown profile or a failed reference run.

    Examples
    --------
    >>> from bg_core.io import MODEL_DIR
    >>> prime_start_states(MODEL_DIR / "dc_motor.toml", [OperatingPoint()])  # t = 0: none
    0
    """
    import concurrent.futures as cf

    from bg_core.batch import simulate_batch

    setup = model_setup(model)
    spec = spec if spec is not None else spec_for_model(model)
    profiles = spec.profiles if profiles is None else profiles
    lp = load_param(setup, spec.load_parameter)
    st = Settings(0.5, 2, 0.0, 0.5, lp, 1e-6, 1e-6, "auto", 1, 1_000_000)
    wanted: dict[float, set[float]] = {}
    for op in operating_points:
        t0 = profile_start(op.profile, profiles)
        if t0 > 0:
            wanted.setdefault(t0, set()).add(float(op.load_factor))
            if include_rated:
                wanted[t0].add(1.0)
    jobs = []
    for t0, loads in sorted(wanted.items(), reverse=True):
        todo = sorted(lf for lf in loads if ("x0", t0, lf, lp) not in setup.references)
        if todo:
            jobs.append((t0, todo))

    def run(job: tuple[float, list[float]]) -> tuple[float, list[float], Any]:
        t0, loads = job
        p = np.stack([nominal_vector(setup, st, lf, "start state") for lf in loads])
        return t0, loads, simulate_batch(setup.kernel, p, t0, n_points=2,
                                         rtol=REFERENCE_RTOL, atol=REFERENCE_ATOL,
                                         workers=1, max_steps=50_000_000)

    n_threads = max(1, min(len(jobs), workers or os.cpu_count() or 1))
    done = 0
    with cf.ThreadPoolExecutor(n_threads) as pool:
        for t0, batch_loads, r in pool.map(run, jobs):
            for k, lf in enumerate(batch_loads):
                if not r.success[k]:
                    raise CampaignError(f"model {setup.name!r}: the reference run to t = "
                                        f"{t0:g} s at load {lf:g} failed ({r.message[k]})")
                setup.references[("x0", t0, lf, lp)] = Reference(
                    "", lf, tuple(float(v) for v in r.x[k, -1]), {}, {})
                done += 1
    return done


def settle_index(t: np.ndarray, settle: float) -> int:
    """Index of the first sample at least ``settle`` seconds after the window start."""
    return int(np.searchsorted(t, t[0] + settle - 1e-12))


def profile_start(profile: str, profiles: Mapping[str, float]) -> float:
    """Window start of a profile (a one-line error naming the known ones)."""
    if profile not in profiles:
        raise CampaignError(
            f"operating point profile {profile!r} is unknown; expected one of "
            f"{', '.join(sorted(profiles))}")
    return float(profiles[profile])

