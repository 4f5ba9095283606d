"""The campaign evaluator: compiled batch simulation, residuals, alarms, deviations.

:class:`ScenarioEvaluator` is the ``evaluate_chunk`` of :func:`prognosis.campaign.run_campaign`
for any shipped model with sensors.  One call simulates a whole chunk of
:class:`~prognosis.campaign.FaultScenario` as lanes of one
:func:`bg_core.batch.simulate_batch` call per operating point, corrupts the sampled
sensor readings (sensor faults, white noise), evaluates every ARR on all scenarios at
once (:class:`bg_core.residuals.ResidualEvaluator` on arrays of shape
``(n_scenarios, n_samples)``) and summarises each scenario in one row (the columns of
/tmp/bgp_plan.md, "Campaign results").  :func:`calibrate` sets the thresholds and the
deviation bands from nominal Monte Carlo scenarios; the value it returns,
:class:`Calibration`, is frozen and JSON-able, is stored in ``campaign.json`` through
:meth:`ScenarioEvaluator.record`, and must be reused unchanged for a held-out campaign.

Operating points and the simulation window
------------------------------------------
An :class:`~prognosis.campaign.OperatingPoint` names a *profile*, a window of the model's
default run, and a *load factor*.  :data:`PROFILES` gives the window start per profile.
For the EMU traction drive (``data/models/emu_traction.toml``: 1 s DC pre-magnetisation,
V/f ramp at 4 Hz/s to the 60 Hz base frequency, 49 km/h at 16 s, field weakening to
100 Hz and 81 km/h at 36 s, then cruise):

=================  ========  ===================================================
profile            start, s  state of the drive at the window start
=================  ========  ===================================================
``accelerating``   8         constant-flux ramp, 23 km/h, 28 Hz
``field_weakening``  25      field weakening, 62 km/h, 75 Hz
``cruise``         40        cruise at 100 Hz, 82 km/h
``nominal``        0         generic fallback: the model's run from t = 0
=================  ========  ===================================================

The load factor multiplies the model's load parameter (:data:`LOAD_PARAMETER`,
``car.M_c``, the car mass per driven axle: passenger load) in the simulation and, as a
known quantity (air-spring pressure), in the ARRs.  The wheel's normal load
``wheel.N = car.M_c*car.g_n`` is substituted into the equations when the model is loaded,
so it follows the override.  A model without the load parameter accepts only load
factor 1.

For each (profile, load factor) one *reference run* with nominal parameters from t = 0
to the window start (rtol 1e-8) gives the start state ``x0``; every scenario simulates
only ``[t_start, t_start + duration]`` from that ``x0``.  Monte Carlo draws therefore
start with a small transient; the ARRs hold on any trajectory, so the residuals do not
care.  The reference run is continued over the window to give the nominal mean of
every model output (for the deviation statistic).  Calibrated references are stored in
the calibration; others are computed once per process when first needed.

Faults
------
``FaultScenario.onset`` is in seconds *after the window start*.  Abrupt parameter faults
(``multiplicative``, ``additive``) change the parameter at the onset (a
``simulate_batch`` change).  A parameter ``drift`` is a staircase: the value is
piecewise constant over steps of :attr:`Calibration.drift_step` seconds from the onset,
each step holding the drift law's value at the step's midpoint.  Sensor faults act on the
sampled reading (:meth:`~prognosis.campaign.FaultInjection.apply`), before the white
measurement noise (standard deviations ``FaultScenario.sensor_noise``, drawn from
``numpy.random.default_rng(scenario.seed)``, one ``(n_sensors, n_samples)`` standard
normal matrix per scenario, sensors in sorted order) is added.  The parameters of the
known inputs (the inverter's command: ``supply.*`` on the traction drive) keep their
nominal values: the monitor knows the command it sent, and a Monte Carlo phase error on
an integrated frequency would otherwise throw the window's start state away.

Residual statistics and alarms
------------------------------
Only samples after ``settle`` seconds from the window start count (the Savitzky-Golay
edge and the Monte Carlo start transient).  With ``a = |r| / threshold``:
``R:peak = max a``, ``R:rms = sqrt(mean r^2) / threshold``.  *Persistence rule*: an alarm
is raised when ``a > 1`` on ``persistence`` consecutive samples; ``R:time_to_alarm`` is
the time of the last of them minus the onset (negative when the alarm precedes the onset,
i.e. a false alarm; for nominal scenarios it is counted from the window start).  The
threshold of residual ``R`` for a profile is ``margin`` times the ``1 - false_alarm``
quantile, over the nominal calibration scenarios, of the persistent level
``max_t min(|r(t)|, ..., |r(t + persistence - 1)|)`` (:func:`bg_core.residuals.fixed_thresholds`
on these per-scenario levels), so a nominal scenario alarms with probability at most
``false_alarm``.

Deviation of a model output ``V`` (``T_e``, ``T_mesh``, ``F_t``, ``w_c`` on the drive):
``V:dev = (mean V - mean V_ref) / rms(V_ref)`` over the samples after the settle time,
``V_ref`` the reference run of the scenario's operating point; ``V:state`` is ``"low"``
or ``"high"`` outside the band ``[lo, hi]`` (the ``false_alarm/2`` and
``1 - false_alarm/2`` quantiles of the nominal calibration deviations, widened by
``(margin - 1)`` half-widths on each side), else ``"normal"``.

References
----------
.. [1] A. K. Samantaray, B. Ould Bouamama, *Model-based Process Supervision*, Springer
   2008, ch. 5 (ARR residuals, fixed thresholds, coherence vector).
.. [2] A. Savitzky, M. J. E. Golay, *Analytical Chemistry* 36(8) (1964) 1627-1639.
"""

from __future__ import annotations

import hashlib
import math
import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from os import PathLike
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from prognosis.calibration import _VERSION, Calibration, Reference, _key
from prognosis.campaign import (
    STATUS_FAILED,
    STATUS_OK,
    Campaign,
    CampaignResult,
    FaultScenario,
    OperatingPoint,
    build_campaign,
)
from prognosis.catalogue import FaultCatalogue, FaultMode, load_catalogue
from prognosis.exceptions import CampaignError

__all__ = [
    "PROFILES",
    "LOAD_PARAMETER",
    "TRACTION_OPERATING_POINTS",
    "HELD_OUT_OPERATING_POINTS",
    "Reference",
    "Calibration",
    "ScenarioEvaluator",
    "calibrate",
    "with_references",
    "default_sensor_noise",
    "prime_start_states",
    "default_campaign",
    "training_table",
]

#: Window start (s of model time) per profile name.  The traction profiles are windows of
#: the default V/f start-up of ``emu_traction``; ``nominal`` (t = 0) is the generic
#: fallback for any model.
PROFILES: Mapping[str, float] = {
    "nominal": 0.0,
    "accelerating": 8.0,
    "field_weakening": 25.0,
    "cruise": 40.0,
}

#: The parameter the load factor multiplies (when the model has it).
LOAD_PARAMETER = "car.M_c"

#: Training operating points of the traction drive (rated load, and a light and a crush
#: load on the ramps).
TRACTION_OPERATING_POINTS: tuple[OperatingPoint, ...] = (
    OperatingPoint("accelerating", 1.0, "accelerating"),
    OperatingPoint("field_weakening", 1.1, "field_weakening"),
    OperatingPoint("cruise", 0.9, "cruise"),
)

#: Held-out operating points (same profiles, other loads).
HELD_OUT_OPERATING_POINTS: tuple[OperatingPoint, ...] = (
    OperatingPoint("accelerating_heavy", 1.15, "accelerating"),
    OperatingPoint("field_weakening_light", 0.95, "field_weakening"),
    OperatingPoint("cruise_rated", 1.0, "cruise"),
)

_REFERENCE_RTOL = 1e-8
_REFERENCE_ATOL = 1e-8
_THRESHOLD_FLOOR = 1e-12


# --------------------------------------------------------------------------- model setup


@dataclass(eq=False)
class _Setup:
    """Everything compiled for one model file in this process."""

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


_SETUPS: dict[tuple[str, str], _Setup] = {}


def _file_hash(path: Path) -> str:
    try:
        return hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError as err:
        raise CampaignError(f"{path}: cannot read the model file ({err.strerror})") from err


def _setup(model_path: str | PathLike[str]) -> _Setup:
    """Load, derive and compile a model once per process (the kernel has a disk cache)."""
    import sympy

    from bg_core.arr import derive_arrs
    from bg_core.batch import compile_batch
    from bg_core.causality import assign_causality
    from bg_core.equations import derive_state_equations
    from bg_core.io import load_model
    from bg_core.residuals import compile_residuals

    path = Path(model_path)
    if not path.is_file():
        raise CampaignError(f"{path}: model file not found; expected a model TOML file")
    digest = _file_hash(path)
    key = (str(path.resolve()), digest)
    if key in _SETUPS:
        return _SETUPS[key]
    bg = load_model(path)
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
    setup = _Setup(
        path=str(path.resolve()),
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
    if len(_SETUPS) >= 8:
        _SETUPS.pop(next(iter(_SETUPS)))
    _SETUPS[key] = setup
    return setup


@dataclass(frozen=True, slots=True)
class _Settings:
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


def _load_param(setup: _Setup, requested: str | None) -> str | None:
    return requested if requested in setup.param_names else None


def _nominal_vector(setup: _Setup, st: _Settings, load_factor: float, where: str
                    ) -> np.ndarray:
    p = setup.nominal.copy()
    if st.load_parameter is not None:
        p[setup.param_names.index(st.load_parameter)] *= load_factor
    elif load_factor != 1.0:
        raise CampaignError(
            f"{where}: load factor {load_factor!r} but model {setup.name!r} has no load "
            f"parameter {LOAD_PARAMETER!r}; use load_factor 1.0")
    return p


def _window(st: _Settings, t_start: float) -> np.ndarray:
    return np.linspace(t_start, t_start + st.duration, st.n_points)


def _reference(setup: _Setup, st: _Settings, profile: str, t_start: float,
               load_factor: float, stored: Mapping[str, Reference]) -> Reference:
    from bg_core.batch import simulate_batch

    key = _key(profile, load_factor)
    if key in stored:
        return stored[key]
    memo = (key, t_start, st)
    if memo in setup.references:
        return setup.references[memo]
    p = _nominal_vector(setup, st, load_factor, f"operating point with profile {profile!r}")
    x0 = np.zeros(len(setup.state_names))
    x0_key = ("x0", float(t_start), float(load_factor), st.load_parameter)
    if x0_key in setup.references:
        x0 = np.asarray(setup.references[x0_key].x0)
    elif t_start > 0:
        r0 = simulate_batch(setup.kernel, p[None, :], t_start, n_points=2,
                            rtol=_REFERENCE_RTOL, atol=_REFERENCE_ATOL, workers=1,
                            max_steps=50_000_000)
        if not r0.success[0]:
            raise CampaignError(f"model {setup.name!r}: the reference run to t = {t_start:g} s "
                                f"failed ({r0.message[0]})")
        x0 = np.asarray(r0.x[0, -1], dtype=float)
        setup.references[x0_key] = Reference(profile, float(load_factor),
                                             tuple(float(v) for v in x0), {}, {})
    r1 = simulate_batch(setup.kernel, p[None, :], t_start + st.duration, t_start=t_start,
                        t_eval=_window(st, t_start), x0=x0, rtol=_REFERENCE_RTOL,
                        atol=_REFERENCE_ATOL, workers=1, max_steps=50_000_000)
    if not r1.success[0]:
        raise CampaignError(f"model {setup.name!r}: the reference window at t = {t_start:g} s "
                            f"failed ({r1.message[0]})")
    k0 = _settle_index(r1.t, st.settle)
    y = r1.y[0, k0:][:, setup.output_index]
    ref = Reference(
        profile, float(load_factor), tuple(float(v) for v in x0),
        {o: float(y[:, i].mean()) for i, o in enumerate(setup.outputs)},
        {o: max(float(np.sqrt(np.mean(y[:, i] ** 2))), _THRESHOLD_FLOOR)
         for i, o in enumerate(setup.outputs)},
    )
    setup.references[memo] = ref
    return ref


def prime_start_states(
    model: str | PathLike[str],
    operating_points: Iterable[OperatingPoint],
    *,
    profiles: Mapping[str, float] = PROFILES,
    include_rated: bool = True,
    workers: int | None = None,
) -> int:
    """Run the reference start-ups of several operating points at once, in threads.

    Every operating point needs the state its window starts from: a tight-tolerance run
    with nominal parameters from standstill to the window start (up to 40 s of model
    time for the cruise profile, a few seconds of wall time each).  One by one, the
    training and held-out operating points of the traction drive cost about 35 s;
    here the runs that share a start time go as lanes of one batch call, and the calls
    run in parallel threads (the compiled kernel releases the GIL), which the later
    :func:`calibrate`, :func:`default_sensor_noise` and :func:`with_references` calls
    then find in this process's cache.

    Parameters
    ----------
    model : str or path-like
        The model file.
    operating_points : iterable of OperatingPoint
        Operating points whose start states to compute.
    profiles : mapping of str to float
        Window start per profile.
    include_rated : bool
        Also the rated load (load factor 1) of every profile used, which
        :func:`default_sensor_noise` needs.
    workers : int, optional
        Threads (default: one per core).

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

    setup = _setup(model)
    load_param = _load_param(setup, LOAD_PARAMETER)
    st = _Settings(0.5, 2, 0.0, 0.5, load_param, 1e-6, 1e-6, "auto", 1, 1_000_000)
    wanted: dict[float, set[float]] = {}
    for op in operating_points:
        t0 = _profile_start(op.profile, profiles)
        if t0 > 0:
            wanted.setdefault(t0, set()).add(float(op.load_factor))
            if include_rated:
                wanted[t0].add(1.0)
    jobs = []
    for t0, loads in sorted(wanted.items(), reverse=True):
        todo = sorted(lf for lf in loads if ("x0", t0, lf, load_param) not in setup.references)
        if todo:
            jobs.append((t0, todo))

    def run(job: tuple[float, list[float]]) -> tuple[float, list[float], Any]:
        t0, loads = job
        p = np.stack([_nominal_vector(setup, st, lf, "start state") for lf in loads])
        return t0, loads, simulate_batch(setup.kernel, p, t0, n_points=2,
                                         rtol=_REFERENCE_RTOL, atol=_REFERENCE_ATOL,
                                         workers=1, max_steps=50_000_000)

    n_threads = max(1, min(len(jobs), workers or os.cpu_count() or 1))
    done = 0
    with cf.ThreadPoolExecutor(n_threads) as pool:
        for t0, loads, r in pool.map(run, jobs):
            for k, lf in enumerate(loads):
                if not r.success[k]:
                    raise CampaignError(f"model {setup.name!r}: the reference run to t = "
                                        f"{t0:g} s at load {lf:g} failed ({r.message[k]})")
                setup.references[("x0", t0, lf, load_param)] = Reference(
                    "", lf, tuple(float(v) for v in r.x[k, -1]), {}, {})
                done += 1
    return done


def _settle_index(t: np.ndarray, settle: float) -> int:
    return int(np.searchsorted(t, t[0] + settle - 1e-12))


# --------------------------------------------------------------------------- core


@dataclass(frozen=True, slots=True)
class _Group:
    """Raw results of one operating point's scenarios."""

    t: np.ndarray  # window times (absolute)
    ok: np.ndarray  # (n,) bool
    messages: list[str]
    residuals: np.ndarray  # (n_arr, n, n_post) after the settle time
    outputs_mean: np.ndarray  # (n, n_out)
    t_post: np.ndarray  # times after settle, relative to the window start


def _scenario_changes(setup: _Setup, st: _Settings, s: FaultScenario, p: np.ndarray,
                      t_start: float) -> tuple[list[tuple[float, dict[str, float]]], str]:
    """Parameter changes of a scenario's parameter faults (absolute times); modifies ``p``
    for faults from the window start.  Returns (changes, problem message or '')."""
    index = {n: i for i, n in enumerate(setup.param_names)}
    changes: list[tuple[float, dict[str, float]]] = []
    for f in s.faults:
        if f.parameter is None:
            continue
        if f.parameter not in index:
            return [], f"fault {f.fault!r}: the model has no parameter {f.parameter!r}"
        base = float(p[index[f.parameter]])
        t0 = float(f.onset)
        if f.kind == "drift":
            n_steps = max(1, math.ceil((st.duration - t0) / st.drift_step))
            steps = [(t0 + k * st.drift_step,
                      float(f.apply(base, t0 + (k + 0.5) * st.drift_step)))
                     for k in range(n_steps) if t0 + k * st.drift_step < st.duration]
        else:
            steps = [(t0, float(f.apply(base, t0)))]
        for tc, val in steps:
            if not math.isfinite(val):
                return [], (f"invalid input: fault {f.fault!r} sets {f.parameter!r} to {val}")
            changes.append((t_start + tc, {f.parameter: val}))
    return changes, ""


def _override_arrays(ov: Mapping[str, float]) -> tuple[Sequence[str], Sequence[float]]:
    """Names and values of a scenario's overrides (the campaign's draws, read in bulk)."""
    names = getattr(ov, "_names", None)
    values = getattr(ov, "_values", None)
    if names is not None and values is not None:
        return names, values.tolist()
    return list(ov.keys()), [float(ov[k]) for k in ov]


def _simulate_group(setup: _Setup, st: _Settings, scenarios: Sequence[FaultScenario],
                    t_start: float, ref: Reference, load_factor: float) -> _Group:
    """Simulate one operating point's scenarios, corrupt the readings, evaluate the ARRs."""
    from bg_core.batch import simulate_batch

    n = len(scenarios)
    index = {nm: i for i, nm in enumerate(setup.param_names)}
    P = np.repeat(_nominal_vector(setup, st, load_factor, "scenario")[None, :], n, axis=0)
    lp = index.get(st.load_parameter) if st.load_parameter else None
    problems = [""] * n
    changes: list[list[tuple[float, dict[str, float]]]] = []
    for k, s in enumerate(scenarios):
        ov = s.overrides
        names, values = _override_arrays(ov)
        for name, value in zip(names, values, strict=True):
            j = index.get(name)
            if j is None or name in setup.command_params:
                continue
            P[k, j] = float(value) * (load_factor if j == lp else 1.0)
        ch, problem = _scenario_changes(setup, st, s, P[k], t_start)
        if problem:
            problems[k] = problem
            P[k, 0] = math.nan  # the batch engine marks the lane failed
            ch = []
        changes.append(ch)
    te = _window(st, t_start)
    res = simulate_batch(setup.kernel, P, t_start + st.duration, t_start=t_start, t_eval=te,
                         x0=np.asarray(ref.x0), changes=changes, method=st.method,
                         rtol=st.rtol, atol=st.atol, workers=st.threads,
                         max_steps=st.max_steps)
    ok = np.asarray(res.success, dtype=bool).copy()
    messages = [problems[k] or ("" if ok[k] else res.message[k]) for k in range(n)]
    y = res.y  # (n, nt, ny)
    Y = np.ascontiguousarray(np.moveaxis(y[:, :, setup.sensor_index], 2, 0))  # (ns, n, nt)
    ok &= np.isfinite(Y).all(axis=(0, 2))
    t_rel = te - t_start
    sens_pos = {nm: i for i, nm in enumerate(setup.sensors)}
    for k, s in enumerate(scenarios):
        if not ok[k]:
            Y[:, k, :] = 0.0
            if not messages[k]:
                messages[k] = "non-finite sensor reading"
            continue
        for f in s.faults:
            if f.sensor is not None and f.sensor in sens_pos:
                i = sens_pos[f.sensor]
                Y[i, k] = f.apply(Y[i, k], t_rel)
        std = np.array([float(s.sensor_noise.get(nm, 0.0)) for nm in setup.sensors])
        if np.any(std > 0):
            rng = np.random.default_rng(s.seed)
            Y[:, k, :] += std[:, None] * rng.standard_normal((len(setup.sensors), te.size))
    ev = setup.ev
    signals = {nm: Y[sens_pos[nm]] for nm in ev.sensors}
    pv = dict(zip(setup.param_names, _nominal_vector(setup, st, load_factor, "scenario"),
                  strict=True))
    pargs = [pv[nm] for nm in setup.param_names]
    for nm in ev.inputs:
        signals[nm] = np.broadcast_to(np.asarray(setup.input_funcs[nm](te, *pargs), float),
                                      te.shape)
    initial = dict(zip(setup.state_names, ref.x0, strict=True))
    params = {st.load_parameter: pv[st.load_parameter]} if st.load_parameter else None
    r = ev(te, signals, params=params, initial=initial)  # (n_arr, n, nt)
    k0 = _settle_index(te, st.settle)
    r = r[:, :, k0:]
    r[:, ~ok, :] = np.nan
    outs = (y[:, k0:, :][:, :, setup.output_index].mean(axis=1) if setup.outputs
            else np.zeros((n, 0)))
    outs[~ok] = np.nan
    return _Group(te, ok, messages, r, outs, t_rel[k0:])


def _persistent(a: np.ndarray, p: int) -> np.ndarray:
    """min(a[t], ..., a[t+p-1]) along the last axis (length n - p + 1)."""
    m = a[..., : a.shape[-1] - p + 1].copy()
    for j in range(1, p):
        np.minimum(m, a[..., j : a.shape[-1] - p + 1 + j], out=m)
    return m


def _groups(scenarios: Sequence[FaultScenario]) -> dict[tuple[str, float], list[int]]:
    out: dict[tuple[str, float], list[int]] = {}
    for k, s in enumerate(scenarios):
        op = s.operating_point
        out.setdefault((op.profile, float(op.load_factor)), []).append(k)
    return out


# --------------------------------------------------------------------------- calibration


def default_sensor_noise(model: str | PathLike[str], *, profiles: Iterable[str] = ("nominal",),
                         duration: float = 0.5, n_points: int = 501) -> dict[str, float]:
    """Default white measurement noise per sensor, by the sensor's unit.

    Currents (A): 0.5 % of the largest absolute reading over the nominal reference
    windows of ``profiles``; voltages (V): 0.1 % of it (phase voltages are sensed per PWM
    period by the inverter's own voltage measurement, far less noisy than a sampled
    current, and integrated in the flux ARRs, where their noise is a random walk);
    rotational speeds (rad/s): 0.05 rad/s; train speed (m/s): 0.002 m/s (a Doppler
    radar's resolution); any other unit: 0.5 % of the largest reading.

    Parameters
    ----------
    model : str or path-like
        The model file.
    profiles : iterable of str
        Profiles (keys of :data:`PROFILES`) whose reference windows give the ranges.
    duration : float
        Window length, s.
    n_points : int
        Samples per window.

    Returns
    -------
    dict of str to float
        Standard deviation per sensor, in sensor units.

    Raises
    ------
    CampaignError
        On an unknown profile or a missing model file.

    Examples
    --------
    >>> from bg_core.io import MODEL_DIR
    >>> noise = default_sensor_noise(MODEL_DIR / "dc_motor.toml")
    >>> noise["w"]
    0.05
    """
    from bg_core.batch import simulate_batch

    setup = _setup(model)
    st = _Settings(duration, n_points, 0.0, duration, _load_param(setup, LOAD_PARAMETER),
                   1e-6, 1e-6, "auto", 1, 1_000_000)
    peak = np.zeros(len(setup.sensors))
    for prof in profiles:
        t_start = _profile_start(prof, PROFILES)
        ref = _reference(setup, st, prof, t_start, 1.0, {})
        r = simulate_batch(setup.kernel, _nominal_vector(setup, st, 1.0, "noise")[None, :],
                           t_start + duration, t_start=t_start, n_points=n_points,
                           x0=np.asarray(ref.x0), workers=1)
        peak = np.maximum(peak, np.nanmax(np.abs(r.y[0][:, setup.sensor_index]), axis=0))
    out = {}
    for i, name in enumerate(setup.sensors):
        unit = (setup.bg.sensors[name].unit or "").replace(" ", "")
        if unit == "rad/s":
            out[name] = 0.05
        elif unit == "m/s":
            out[name] = 0.002
        else:
            share = 0.001 if unit == "V" else 0.005
            out[name] = float(f"{share * max(float(peak[i]), 1e-9):.3g}")
    return out


def _profile_start(profile: str, profiles: Mapping[str, float]) -> float:
    if profile not in profiles:
        raise CampaignError(
            f"operating point profile {profile!r} is unknown; expected one of "
            f"{', '.join(sorted(profiles))}")
    return float(profiles[profile])


def calibrate(
    model: str | PathLike[str],
    *,
    operating_points: Sequence[OperatingPoint] = (OperatingPoint(),),
    n_nominal: int = 64,
    seed: int = 0,
    duration: float = 0.5,
    n_points: int = 501,
    settle: float = 0.05,
    persistence: int = 3,
    false_alarm: float = 0.01,
    margin: float = 1.2,
    drift_step: float = 0.05,
    sensor_noise: Mapping[str, float] | None = None,
    profiles: Mapping[str, float] = PROFILES,
    rtol: float = 1e-6,
    atol: float = 1e-6,
    method: str = "dopri5",
) -> Calibration:
    """Calibrate thresholds and deviation bands on nominal Monte Carlo scenarios.

    The nominal scenarios are those of :func:`~prognosis.campaign.build_campaign` with an
    empty catalogue (same tolerance draw rule, seed streams and noise), ``n_nominal`` per
    operating point.  Thresholds and bands are pooled per *profile* over its operating
    points (load factors), so a held-out campaign on other loads of the same profiles can
    reuse them; the references of the given operating points are stored.

    Parameters
    ----------
    model : str or path-like
        The model file.
    operating_points : sequence of OperatingPoint
        Operating points; every profile must be in ``profiles``.
    n_nominal : int
        Nominal scenarios per operating point.
    seed : int
        Seed of the calibration campaign (use another than the training campaign's).
    duration : float
        Window length, s.
    n_points : int
        Samples per window.
    settle : float
        Seconds after the window start before samples count.
    persistence : int
        Consecutive samples above threshold that raise an alarm.
    false_alarm : float
        Target per-scenario false-alarm probability per residual, in (0, 1).
    margin : float
        Factor >= 1 on the quantile and on the band half-width.
    drift_step : float
        Step of the parameter-drift staircase, s.
    sensor_noise : mapping of str to float, optional
        Noise per sensor; default :func:`default_sensor_noise`.
    profiles : mapping of str to float
        Window start per profile (default :data:`PROFILES`).
    rtol, atol : float
        Solver tolerances (the evaluator uses the same).
    method : str
        Batch method (``"dopri5"`` is fastest on the traction windows).

    Returns
    -------
    Calibration
        Frozen, JSON-able.

    Raises
    ------
    CampaignError
        On an unknown profile, a bad option, a missing model file or a failed reference
        run.

    Examples
    --------
    >>> from bg_core.io import MODEL_DIR
    >>> cal = calibrate(MODEL_DIR / "dc_motor.toml", n_nominal=8, duration=0.2,
    ...                 n_points=201, settle=0.02)
    >>> cal.residuals, sorted(cal.thresholds["nominal"]) == sorted(cal.residuals)
    (('ARR_j_a', 'ARR_j_m'), True)
    """
    if not 0.0 < false_alarm < 1.0:
        raise CampaignError(f"calibrate: false_alarm must be in (0, 1), found {false_alarm!r}")
    if not margin >= 1.0:
        raise CampaignError(f"calibrate: margin must be >= 1, found {margin!r}")
    if not isinstance(persistence, int) or persistence < 1:
        raise CampaignError(f"calibrate: persistence must be an integer >= 1, found "
                            f"{persistence!r}")
    if not (duration > 0 and 0 <= settle < duration and drift_step > 0):
        raise CampaignError(f"calibrate: need duration > 0, 0 <= settle < duration and "
                            f"drift_step > 0, found {duration!r}, {settle!r}, {drift_step!r}")
    from bg_core.residuals import fixed_thresholds

    setup = _setup(model)
    for op in operating_points:
        _profile_start(op.profile, profiles)
    st = _Settings(float(duration), int(n_points), float(settle), float(drift_step),
                   _load_param(setup, LOAD_PARAMETER), float(rtol), float(atol), method, 1,
                   1_000_000)
    if int(n_points) - _settle_index(_window(st, 0.0), settle) < max(persistence, 7):
        raise CampaignError(f"calibrate: too few samples after the settle time "
                            f"({n_points} points over {duration} s, settle {settle} s)")
    noise = dict(sensor_noise) if sensor_noise is not None else default_sensor_noise(
        model, profiles=sorted({op.profile for op in operating_points}), duration=duration,
        n_points=n_points)
    # The nominal scenarios of a campaign (same draw rule and seed streams); a catalogue
    # must hold a fault, so a placeholder one is given and its scenarios are dropped.
    placeholder = FaultCatalogue((FaultMode("_calibration", "_none", "multiplicative",
                                            (0.0, 1.0), 0.0,
                                            parameter=next(iter(setup.bg.parameters))),))
    campaign = build_campaign(setup.bg.parameters, setup.sensors, placeholder,
                              n_monte_carlo=n_nominal, severities_per_fault=1, seed=seed,
                              operating_points=operating_points, sensor_noise=noise)
    nominal = [s for s in campaign.scenarios if not s.faults]
    levels: dict[str, list[np.ndarray]] = {}
    devs: dict[str, list[np.ndarray]] = {}
    references: dict[str, Reference] = {}
    for (prof, lf), idx in _groups(nominal).items():
        t_start = _profile_start(prof, profiles)
        ref = _reference(setup, st, prof, t_start, lf, {})
        references[_key(prof, lf)] = ref
        g = _simulate_group(setup, st, [nominal[k] for k in idx], t_start, ref, lf)
        if not g.ok.all():
            k = int(np.flatnonzero(~g.ok)[0])
            raise CampaignError(f"calibrate: nominal scenario at {prof!r}, load {lf:g} failed "
                                f"({g.messages[k]}); loosen the tolerances or shorten the "
                                f"window")
        lev = _persistent(np.abs(g.residuals), persistence).max(axis=-1)  # (n_arr, n)
        levels.setdefault(prof, []).append(lev.T)
        scale = np.array([ref.scale[o] for o in setup.outputs])
        mean = np.array([ref.mean[o] for o in setup.outputs])
        devs.setdefault(prof, []).append((g.outputs_mean - mean) / scale)
    thresholds: dict[str, dict[str, float]] = {}
    bands: dict[str, dict[str, tuple[float, float]]] = {}
    for prof in levels:
        lev = np.concatenate(levels[prof], axis=0)
        th = fixed_thresholds(lev, false_alarm_rate=false_alarm, names=setup.ev.names)
        thresholds[prof] = {n: max(float(v) * margin, _THRESHOLD_FLOOR)
                            for n, v in th.to_dict().items()}
        d = np.concatenate(devs[prof], axis=0)
        b: dict[str, tuple[float, float]] = {}
        for i, o in enumerate(setup.outputs):
            lo, hi = np.quantile(d[:, i], [false_alarm / 2, 1 - false_alarm / 2])
            w = (margin - 1.0) * (hi - lo) / 2 + 1e-12
            b[o] = (float(lo - w), float(hi + w))
        bands[prof] = b
    used = {op.profile for op in operating_points}
    return Calibration(
        model=setup.name, model_sha256=setup.sha256, residuals=tuple(setup.ev.names),
        sensors=setup.sensors, outputs=setup.outputs,
        profiles={p: float(v) for p, v in profiles.items() if p in used},
        duration=float(duration), n_points=int(n_points), settle=float(settle),
        persistence=int(persistence), false_alarm=float(false_alarm), margin=float(margin),
        drift_step=float(drift_step), load_parameter=st.load_parameter,
        thresholds=thresholds, bands=bands, references=references, n_nominal=int(n_nominal),
        sensor_noise={k: float(v) for k, v in sorted(noise.items())},
    )


# --------------------------------------------------------------------------- evaluator


@dataclass(frozen=True)
class ScenarioEvaluator:
    """Evaluate chunks of campaign scenarios (the ``evaluate_chunk`` of ``run_campaign``).

    Picklable: holds the model path, the calibration and solver options; the model is
    loaded, derived and compiled lazily once per process (the batch kernel comes from the
    disk cache).  The window, sampling, settle time, persistence and drift step come from
    the calibration.

    Parameters
    ----------
    model_path : str
        The model file (the one calibrated: its hash is checked).
    calibration : Calibration
        From :func:`calibrate`.
    rtol, atol : float
        Solver tolerances.
    method : str
        Batch method: ``"dopri5"`` (default), ``"rodas4"`` or ``"auto"``.
    threads : int
        Threads of the batch engine per call (1: run_campaign's processes use the cores).
    max_steps : int
        Step budget per scenario.

    Examples
    --------
    >>> from bg_core.io import MODEL_DIR
    >>> from prognosis.campaign import FaultScenario
    >>> path = str(MODEL_DIR / "dc_motor.toml")
    >>> cal = calibrate(path, n_nominal=8, duration=0.2, n_points=201, settle=0.02)
    >>> ev = ScenarioEvaluator(path, cal)
    >>> row = ev([FaultScenario(0, (), {}, {"i_a": 0.01}, OperatingPoint(), 0, 1)]).iloc[0]
    >>> row["status"], bool(row["ARR_j_a:alarm"])
    ('ok', False)
    """

    model_path: str
    calibration: Calibration
    rtol: float = 1e-6
    atol: float = 1e-6
    method: str = "dopri5"
    threads: int = 1
    max_steps: int = 1_000_000

    def _settings(self, setup: _Setup) -> _Settings:
        c = self.calibration
        return _Settings(c.duration, c.n_points, c.settle, c.drift_step, c.load_parameter,
                         float(self.rtol), float(self.atol), self.method, int(self.threads),
                         int(self.max_steps))

    def columns(self) -> list[str]:
        """The result columns, in order.

        Returns
        -------
        list of str
            ``scenario_id``, ``status``, ``message``, then per residual ``R:alarm``,
            ``R:time_to_alarm``, ``R:peak``, ``R:rms``, then per output ``V:dev``,
            ``V:state``.

        Examples
        --------
        >>> ScenarioEvaluator.columns.__name__
        'columns'
        """
        cols = ["scenario_id", "status", "message"]
        for r in self.calibration.residuals:
            cols += [f"{r}:alarm", f"{r}:time_to_alarm", f"{r}:peak", f"{r}:rms"]
        for v in self.calibration.outputs:
            cols += [f"{v}:dev", f"{v}:state"]
        return cols

    def _check(self, setup: _Setup) -> None:
        c = self.calibration
        if setup.sha256 != c.model_sha256:
            raise CampaignError(
                f"{self.model_path}: the model file differs from the one calibrated "
                f"(model {c.model!r}); calibrate again")

    def __call__(self, chunk: Sequence[FaultScenario]) -> pd.DataFrame:
        """Simulate and summarise a chunk of scenarios.

        Parameters
        ----------
        chunk : sequence of FaultScenario
            The scenarios (any operating points of calibrated profiles).

        Returns
        -------
        pandas.DataFrame
            One row per scenario, columns :meth:`columns`.  A scenario whose solver fails
            has status ``"failed"``, its reason in ``message``, NaN statistics and no
            alarm.

        Raises
        ------
        CampaignError
            On a profile the calibration does not know, a load factor on a model without
            load parameter, or a model file that differs from the calibrated one.
        """
        setup = _setup(self.model_path)
        self._check(setup)
        st = self._settings(setup)
        c = self.calibration
        scenarios = list(chunk)
        n = len(scenarios)
        nr, nv = len(c.residuals), len(c.outputs)
        alarm = np.zeros((nr, n), dtype=bool)
        tta = np.full((nr, n), np.nan)
        peak = np.full((nr, n), np.nan)
        rms = np.full((nr, n), np.nan)
        dev = np.full((nv, n), np.nan)
        state = np.full((nv, n), None, dtype=object)
        status = [STATUS_OK] * n
        message = [""] * n
        for (prof, lf), idx in _groups(scenarios).items():
            if prof not in c.thresholds:
                raise CampaignError(
                    f"operating point profile {prof!r} is not calibrated; the calibration "
                    f"knows {', '.join(sorted(c.thresholds))}")
            t_start = c.profiles[prof]
            ref = _reference(setup, st, prof, t_start, lf, c.references)
            group = [scenarios[k] for k in idx]
            g = _simulate_group(setup, st, group, t_start, ref, lf)
            thr = np.array([c.thresholds[prof][r] for r in c.residuals])
            a = np.abs(g.residuals) / thr[:, None, None]
            with np.errstate(invalid="ignore"):
                pk = a.max(axis=-1)
                rm = np.sqrt(np.mean(g.residuals ** 2, axis=-1)) / thr[:, None]
                above = _persistent(a, c.persistence) > 1.0
            fired = above.any(axis=-1)
            first = np.argmax(above, axis=-1) + c.persistence - 1
            t_alarm = g.t_post[first]
            onset = np.array([s.onset if s.onset is not None else 0.0 for s in group])
            cols = np.asarray(idx)
            alarm[:, cols] = fired & g.ok[None, :]
            tta[:, cols] = np.where(fired & g.ok[None, :], t_alarm - onset[None, :], np.nan)
            peak[:, cols] = pk
            rms[:, cols] = rm
            mean = np.array([ref.mean[o] for o in c.outputs])
            scale = np.array([ref.scale[o] for o in c.outputs])
            d = ((g.outputs_mean - mean) / scale).T  # (nv, n_group)
            dev[:, cols] = d
            lo = np.array([c.bands[prof][o][0] for o in c.outputs])[:, None]
            hi = np.array([c.bands[prof][o][1] for o in c.outputs])[:, None]
            lab = np.where(d < lo, "low", np.where(d > hi, "high", "normal")).astype(object)
            lab[:, ~g.ok] = None
            state[:, cols] = lab
            for j, k in enumerate(idx):
                if not g.ok[j]:
                    status[k] = STATUS_FAILED
                    message[k] = g.messages[j] or "simulation failed"
        data: dict[str, Any] = {
            "scenario_id": np.array([s.id for s in scenarios], dtype=np.int64),
            "status": status,
            "message": message,
        }
        for i, r in enumerate(c.residuals):
            data[f"{r}:alarm"] = alarm[i]
            data[f"{r}:time_to_alarm"] = tta[i]
            data[f"{r}:peak"] = peak[i]
            data[f"{r}:rms"] = rms[i]
        for i, v in enumerate(c.outputs):
            data[f"{v}:dev"] = dev[i]
            data[f"{v}:state"] = state[i]
        return pd.DataFrame(data, columns=self.columns())

    @property
    def preload_models(self) -> tuple[str, ...]:
        """Model files a campaign's forkserver sets up once before forking workers.

        Returns
        -------
        tuple of str
            The model path (see :func:`prognosis.campaign.run_campaign`).

        Examples
        --------
        >>> ScenarioEvaluator.preload_models.__doc__.split(".")[0]
        "Model files a campaign's forkserver sets up once before forking workers"
        """
        return (str(self.model_path),)

    def record(self) -> dict[str, Any]:
        """The JSON-able description for ``run_campaign(evaluator=...)``.

        Returns
        -------
        dict
            Evaluator name and version, model name and path, sensors, solver settings and
            the calibration.

        Examples
        --------
        >>> ScenarioEvaluator.record.__name__
        'record'
        """
        c = self.calibration
        return {
            "evaluator": "prognosis.evaluator.ScenarioEvaluator",
            "version": _VERSION,
            "model": c.model,
            "model_path": str(self.model_path),
            "sensors": list(c.sensors),
            "settings": {
                "rtol": float(self.rtol), "atol": float(self.atol), "method": self.method,
                "max_steps": int(self.max_steps), "duration": c.duration,
                "n_points": c.n_points, "settle": c.settle, "persistence": c.persistence,
                "drift_step": c.drift_step, "false_alarm": c.false_alarm,
                "margin": c.margin, "load_parameter": c.load_parameter,
            },
            "calibration": c.to_dict(),
        }


# --------------------------------------------------------------------------- setup helpers


def with_references(model: str | PathLike[str], calibration: Calibration,
                    operating_points: Iterable[OperatingPoint]) -> Calibration:
    """Add the nominal references of more operating points to a calibration.

    Thresholds and bands are unchanged (they are per profile); only the start state and
    output means of each new (profile, load factor) are computed, so that worker
    processes need not run the reference runs themselves.

    Parameters
    ----------
    model : str or path-like
        The calibrated model file.
    calibration : Calibration
        The calibration.
    operating_points : iterable of OperatingPoint
        Operating points of calibrated profiles.

    Returns
    -------
    Calibration
        The same calibration when nothing is new, else a copy with the new references.

    Raises
    ------
    CampaignError
        On a profile the calibration does not know or a model file that differs.

    Examples
    --------
    >>> from bg_core.io import MODEL_DIR
    >>> path = MODEL_DIR / "dc_motor.toml"
    >>> cal = calibrate(path, n_nominal=4, duration=0.2, n_points=201, settle=0.02)
    >>> with_references(path, cal, [OperatingPoint()]) is cal
    True
    """
    import dataclasses

    setup = _setup(model)
    ScenarioEvaluator(str(model), calibration)._check(setup)
    st = ScenarioEvaluator(str(model), calibration)._settings(setup)
    refs = dict(calibration.references)
    for op in operating_points:
        if op.profile not in calibration.thresholds:
            raise CampaignError(
                f"operating point {op.name!r}: profile {op.profile!r} is not calibrated; "
                f"the calibration knows {', '.join(sorted(calibration.thresholds))}")
        key = _key(op.profile, op.load_factor)
        if key not in refs:
            refs[key] = _reference(setup, st, op.profile, calibration.profiles[op.profile],
                                   float(op.load_factor), {})
    if len(refs) == len(calibration.references):
        return calibration
    return dataclasses.replace(calibration, references=refs)


def default_campaign(
    model: str | PathLike[str],
    faults: str | PathLike[str] | FaultCatalogue,
    *,
    scenarios: int | None = None,
    n_monte_carlo: int | None = None,
    severities_per_fault: int = 3,
    seed: int = 0,
    operating_points: Sequence[OperatingPoint] | None = None,
    onset: float | Sequence[float] = 0.1,
    double_faults: bool | Sequence[Sequence[str]] = False,
    sensor_noise: Mapping[str, float] | None = None,
    calibration: Calibration | None = None,
    n_nominal: int = 32,
    calibration_seed: int | None = None,
    duration: float = 0.5,
    n_points: int = 501,
    nominal_share: float | None = None,
) -> tuple[Campaign, ScenarioEvaluator]:
    """Build a campaign and its calibrated evaluator for a model and a fault catalogue.

    Parameters
    ----------
    model : str or path-like
        The model file.
    faults : str, path-like or FaultCatalogue
        The fault catalogue (file or loaded).
    scenarios : int, optional
        Approximate number of scenarios: sets ``n_monte_carlo`` to
        ``max(1, round(scenarios / cells))`` (cells: nominal plus fault x severity x onset
        x operating point).  Give this or ``n_monte_carlo`` (default 1).
    n_monte_carlo : int, optional
        Monte Carlo replicates per cell.
    severities_per_fault : int
        Severity levels per fault.
    seed : int
        Campaign seed.
    operating_points : sequence of OperatingPoint, optional
        Default :data:`TRACTION_OPERATING_POINTS` for a model with the traction profiles'
        load parameter, else ``(OperatingPoint(),)``.
    onset : float or sequence of float
        Fault onset(s), s after the window start.
    double_faults : bool or sequence of pairs
        As in :func:`~prognosis.campaign.build_campaign`.
    sensor_noise : mapping of str to float, optional
        Default :func:`default_sensor_noise` (or the calibration's).
    calibration : Calibration, optional
        Reuse this calibration (a held-out campaign must); else :func:`calibrate` on the
        operating points with ``calibration_seed``.
    n_nominal : int
        Nominal scenarios per operating point of a new calibration.
    calibration_seed : int, optional
        Default ``seed + 1_000_003``.
    duration : float
        Window length of a new calibration, s.
    n_points : int
        Samples per window of a new calibration.
    nominal_share : float, optional
        Fraction of the ``scenarios`` that are nominal (fault-free), in [0, 1): the
        network learns its false-alarm rates from them.  Default: one Monte Carlo cell
        per operating point, like every fault cell.

    Returns
    -------
    (Campaign, ScenarioEvaluator)
        The campaign and its evaluator.

    Raises
    ------
    CampaignError, CatalogueError
        On bad options, an unknown profile or a catalogue that names unknown parameters.

    Examples
    --------
    >>> from bg_core.io import MODEL_DIR
    >>> from prognosis.catalogue import FaultCatalogue, FaultMode
    >>> cat = FaultCatalogue((FaultMode("ra", "armature", "multiplicative", (0.1, 0.5), 1.0,
    ...                                 parameter="Ra"),))
    >>> c, ev = default_campaign(MODEL_DIR / "dc_motor.toml", cat, n_monte_carlo=2,
    ...                          severities_per_fault=2, n_nominal=8, duration=0.2,
    ...                          n_points=201)
    >>> len(c.scenarios), ev.calibration.model
    (6, 'dc_motor')
    """
    cat = faults if isinstance(faults, FaultCatalogue) else load_catalogue(faults)
    setup = _setup(model)
    if operating_points is None:
        operating_points = (TRACTION_OPERATING_POINTS if LOAD_PARAMETER in setup.param_names
                            and setup.name == "emu_traction" else (OperatingPoint(),))
    ops = list(operating_points)
    if calibration is None:
        calibration = calibrate(
            model, operating_points=ops, n_nominal=n_nominal,
            seed=seed + 1_000_003 if calibration_seed is None else calibration_seed,
            duration=duration, n_points=n_points, sensor_noise=sensor_noise)
    for op in ops:
        if op.profile not in calibration.thresholds:
            raise CampaignError(
                f"operating point {op.name!r}: profile {op.profile!r} is not calibrated; "
                f"the calibration knows {', '.join(sorted(calibration.thresholds))}")
    calibration = with_references(model, calibration, ops)
    noise = dict(calibration.sensor_noise) if sensor_noise is None else dict(sensor_noise)
    n_onsets = 1 if not isinstance(onset, Sequence) else len(onset)
    if n_monte_carlo is None:
        if scenarios is None:
            n_monte_carlo = 1
        else:
            cells = len(ops) * (1 + len(cat.faults) * severities_per_fault * n_onsets)
            n_monte_carlo = max(1, round(scenarios / cells))
    nominal_mc = None
    if nominal_share is not None:
        if not (isinstance(nominal_share, int | float) and 0.0 <= nominal_share < 1.0):
            raise CampaignError(f"nominal_share must be in [0, 1), found {nominal_share!r}")
        if scenarios is None:
            raise CampaignError("nominal_share needs scenarios (the campaign size)")
        nominal_mc = max(1, round(nominal_share * scenarios / len(ops)))
        faulty = len(ops) * len(cat.faults) * severities_per_fault * n_onsets
        n_monte_carlo = max(1, round((1.0 - nominal_share) * scenarios / max(faulty, 1)))
    campaign = build_campaign(
        setup.bg.parameters, setup.sensors, cat, n_monte_carlo=n_monte_carlo,
        severities_per_fault=severities_per_fault, seed=seed, double_faults=double_faults,
        onset=onset, operating_points=ops, sensor_noise=noise,
        nominal_monte_carlo=nominal_mc)
    return campaign, ScenarioEvaluator(str(Path(model).resolve()), calibration)


def training_table(results: CampaignResult | pd.DataFrame, structure: Any) -> pd.DataFrame:
    """The network's training table: one column per structure node, one row per ok scenario.

    Component nodes (``layer == "component"``) are ``"faulty"`` when the scenario's
    ``component`` or ``partner_component`` is the node, else ``"ok"``; variable nodes
    take ``V:state``; residual nodes are ``"1"``/``"0"`` from ``R:alarm``.  Only rows with
    ``status == "ok"`` are kept.

    Parameters
    ----------
    results : CampaignResult or pandas.DataFrame
        Campaign results (``load_campaign_results(dir)`` or its ``frame``).
    structure : networkx.DiGraph
        Nodes with attribute ``layer`` in {component, variable, residual}.

    Returns
    -------
    pandas.DataFrame
        String columns named by node, in the structure's node order.

    Raises
    ------
    CampaignError
        If a node has no or an unknown layer, or the results lack its column.

    Examples
    --------
    >>> import networkx as nx
    >>> g = nx.DiGraph()
    >>> g.add_node("rotor", layer="component"); g.add_node("R1", layer="residual")
    >>> g.add_edge("rotor", "R1")
    >>> df = pd.DataFrame({"status": ["ok", "ok", "failed"], "component": ["rotor", None, None],
    ...                    "partner_component": [None, None, None],
    ...                    "R1:alarm": [True, False, False]})
    >>> training_table(df, g).to_dict("list")
    {'rotor': ['faulty', 'ok'], 'R1': ['1', '0']}
    """
    frame = results.frame if isinstance(results, CampaignResult) else results
    if "status" not in frame.columns:
        raise CampaignError("training_table: the results have no 'status' column")
    rows = frame[frame["status"] == STATUS_OK]
    out: dict[str, Any] = {}
    for node, attrs in structure.nodes(data=True):
        layer = attrs.get("layer")
        if layer == "component":
            for col in ("component", "partner_component"):
                if col not in rows.columns:
                    raise CampaignError(f"training_table: the results have no {col!r} column "
                                        f"(needed for component node {node!r})")
            faulty = (rows["component"] == node).fillna(False).to_numpy(bool) | (
                rows["partner_component"] == node).fillna(False).to_numpy(bool)
            out[str(node)] = np.where(faulty, "faulty", "ok")
        elif layer == "variable":
            col = f"{node}:state"
            if col not in rows.columns:
                raise CampaignError(f"training_table: the results have no column {col!r} "
                                    f"for variable node {node!r}")
            vals = rows[col]
            if vals.isna().any():
                raise CampaignError(f"training_table: column {col!r} is missing on an ok row")
            out[str(node)] = vals.astype(str).to_numpy()
        elif layer == "residual":
            col = f"{node}:alarm"
            if col not in rows.columns:
                raise CampaignError(f"training_table: the results have no column {col!r} "
                                    f"for residual node {node!r}")
            vals = rows[col]
            if vals.isna().any():
                raise CampaignError(f"training_table: column {col!r} is missing on an ok row")
            out[str(node)] = np.where(vals.astype(bool).to_numpy(), "1", "0")
        else:
            raise CampaignError(f"training_table: node {node!r} has layer {layer!r}; expected "
                                f"component, variable or residual")
    return pd.DataFrame(out, index=pd.RangeIndex(len(rows)))
