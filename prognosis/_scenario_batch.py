"""Batch simulation of one operating point's scenarios: faults, sensor noise, residuals.

:func:`simulate_group` runs a group of :class:`~prognosis.campaign.FaultScenario` that
share an operating point as lanes of one :func:`bg_core.batch.simulate_batch` call,
corrupts the sampled sensor readings (sensor faults, then white noise) and evaluates every
ARR on all of them at once.  Internal to :mod:`prognosis.evaluator` and
:mod:`prognosis.nominal_calibration`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from prognosis._model_setup import (
    ModelSetup,
    Settings,
    nominal_vector,
    settle_index,
    window_times,
)
from prognosis.calibration import Reference
from prognosis.campaign import FaultScenario

__all__ = ["Group", "scenario_changes", "override_arrays", "simulate_group", "persistent",
           "group_scenarios"]


@dataclass(frozen=True, slots=True)
class Group:
    """Raw results of one operating point's scenarios."""

    t: np.ndarray  # window times (absolute)
    ok: np.ndarray  # (n,) bool
    messages: list[str]
    residuals: np.ndarray  # (n_arr, n, n_post) after the settle time
    outputs_mean: np.ndarray  # (n, n_out)
    t_post: np.ndarray  # times after settle, relative to the window start


def scenario_changes(setup: ModelSetup, st: Settings, s: FaultScenario, p: np.ndarray,
                      t_start: float) -> tuple[list[tuple[float, dict[str, float]]], str]:
    """Parameter changes of a scenario's parameter faults (absolute times).

    Modifies ``p`` for faults from the window start.  Returns (changes, problem message
    or '').
    """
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


def override_arrays(ov: Mapping[str, float]) -> tuple[Sequence[str], Sequence[float]]:
    """Names and values of a scenario's overrides (the campaign's draws, read in bulk)."""
    names = getattr(ov, "_names", None)
    values = getattr(ov, "_values", None)
    if names is not None and values is not None:
        return names, values.tolist()
    return list(ov.keys()), [float(ov[k]) for k in ov]


def simulate_group(setup: ModelSetup, st: Settings, scenarios: Sequence[FaultScenario],
                   t_start: float, ref: Reference, load_factor: float) -> Group:
    """Simulate one operating point's scenarios, corrupt the readings, evaluate the ARRs."""
    from bg_core.batch import simulate_batch

    n = len(scenarios)
    index = {nm: i for i, nm in enumerate(setup.param_names)}
    P = np.repeat(nominal_vector(setup, st, load_factor, "scenario")[None, :], n, axis=0)
    lp = index.get(st.load_parameter) if st.load_parameter else None
    problems = [""] * n
    changes: list[list[tuple[float, dict[str, float]]]] = []
    for k, s in enumerate(scenarios):
        ov = s.overrides
        names, values = override_arrays(ov)
        for name, value in zip(names, values, strict=True):
            j = index.get(name)
            if j is None or name in setup.command_params:
                continue
            P[k, j] = float(value) * (load_factor if j == lp else 1.0)
        ch, problem = scenario_changes(setup, st, s, P[k], t_start)
        if problem:
            problems[k] = problem
            P[k, 0] = math.nan  # the batch engine marks the lane failed
            ch = []
        changes.append(ch)
    te = window_times(st, t_start)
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
    pv = dict(zip(setup.param_names, nominal_vector(setup, st, load_factor, "scenario"),
                  strict=True))
    pargs = [pv[nm] for nm in setup.param_names]
    for nm in ev.inputs:
        signals[nm] = np.broadcast_to(np.asarray(setup.input_funcs[nm](te, *pargs), float),
                                      te.shape)
    initial = dict(zip(setup.state_names, ref.x0, strict=True))
    params = {st.load_parameter: pv[st.load_parameter]} if st.load_parameter else None
    r = ev(te, signals, params=params, initial=initial)  # (n_arr, n, nt)
    k0 = settle_index(te, st.settle)
    r = r[:, :, k0:]
    r[:, ~ok, :] = np.nan
    outs = (y[:, k0:, :][:, :, setup.output_index].mean(axis=1) if setup.outputs
            else np.zeros((n, 0)))
    outs[~ok] = np.nan
    return Group(te, ok, messages, r, outs, t_rel[k0:])


def persistent(a: np.ndarray, p: int) -> np.ndarray:
    """min(a[t], ..., a[t+p-1]) along the last axis (length n - p + 1)."""
    m = a[..., : a.shape[-1] - p + 1].copy()
    for j in range(1, p):
        np.minimum(m, a[..., j : a.shape[-1] - p + 1 + j], out=m)
    return m


def group_scenarios(scenarios: Sequence[FaultScenario]) -> dict[tuple[str, float], list[int]]:
    """Indices of the scenarios per (profile, load factor)."""
    out: dict[tuple[str, float], list[int]] = {}
    for k, s in enumerate(scenarios):
        op = s.operating_point
        out.setdefault((op.profile, float(op.load_factor)), []).append(k)
    return out
