"""Detection power of the EMU traction drive's residuals: per-sample alarms against window tests.

Self-contained harness on the public ``bg_core`` API (plus the evaluator's public
:func:`prognosis.evaluator.default_sensor_noise`, so the noise is the campaign's).  It
reproduces the campaign evaluator's set-up (``prognosis/evaluator.py``):

* operating points: the windows of the default V/f start-up at 8 s (accelerating, load
  factor 1.0), 25 s (field weakening, 1.1) and 40 s (cruise, 0.9); the start state of each
  is one tight-tolerance (rtol 1e-8) nominal run from standstill to the window start;
* every window is one lane of :func:`bg_core.batch.simulate_batch` (dopri5, rtol/atol
  1e-6) from that start state, with the model's parameter tolerances drawn as
  ``nominal * (1 + U(-1, 1) * tolerance)`` (the inverter's command parameters ``supply.*``
  stay nominal: the monitor knows its command), the load parameter ``car.M_c`` times the
  load factor; a parameter fault sets its parameter from the window start, a sensor bias
  is added to the sampled reading, then white noise of
  :func:`~prognosis.evaluator.default_sensor_noise` is added;
* the ARRs are evaluated with nominal parameters (the known load), the start state as the
  initial values, and ``settle = 0.05`` s dropped, at 1 kHz (today) and, for the window
  tests, on the 1 kHz record interpolated by a cubic spline onto an ``--upsample`` times
  finer grid (made for the trapezoidal ``Int``, which lost 3.3 % of a 100 Hz fundamental
  at 1 kHz; the evaluator's degree-5 rule loses 1.9e-4, so ``--upsample 1`` suffices for
  the quadrature), then read back on the 1 kHz grid.

Decisions compared, each calibrated on nominal windows of calibration seeds and measured
on windows of other (held-out) seeds:

(a) today: per residual the threshold is 1.2 times the 99 % quantile of the persistent
    level ``max_t min(|r_t|, |r_t+1|, |r_t+2|)``; alarm when 3 consecutive samples exceed it;
(b) window tests (:mod:`bg_core.window_tests`), each calibrated with one family-wise limit
    on the largest standardised statistic (split calibration: scales on half the
    calibration windows, the limit at the conformal rank on the other half), so a nominal
    window alarms on any statistic with probability at most 1 %:

    - ``win``: window mean of each residual and the RMS of each residual after a
      state-variable low-pass (2nd order, 150 Hz corner): 18 statistics;
    - ``ls``: least-squares parameter deviations from the ARRs linear in them: one joint
      fit of Rs_a, Rs_b, Rs_c and Rr on both rotor-flux ARRs (high-passed at 5 Hz),
      reported as the rotor resistance and the three phase contrasts
      ``Rs_x - mean(Rs)``; the bearing friction from the torque ARR, the mesh stiffness
      and a motor-speed bias from the mesh ARR, the wheel radius from the car ARR:
      8 statistics;
    - ``cusum``: two-sided CUSUM of 25 ms block means of every residual, standardised by
      the nominal block statistics (design change 1 sigma), its maximum per window.

Usage::

    /work/venv/bin/python benchmarks/bench_detection.py [--n-cal 400] [--n-test 1000]
        [--n-fault 60] [--duration 0.5] [--profiles accelerating,field_weakening,cruise]
        [--seed 1] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from bg_core import window_tests as wt
from bg_core.arr import derive_arrs
from bg_core.batch import compile_batch, simulate_batch
from bg_core.causality import assign_causality
from bg_core.equations import derive_state_equations
from bg_core.io import MODEL_DIR, load_model
from bg_core.residuals import compile_residuals

MODEL = MODEL_DIR / "emu_traction.toml"
#: profile -> (window start s, load factor): the campaign's training operating points.
OPERATING_POINTS: Mapping[str, tuple[float, float]] = {
    "accelerating": (8.0, 1.0),
    "field_weakening": (25.0, 1.1),
    "cruise": (40.0, 0.9),
}
LOAD_PARAMETER = "car.M_c"
FS = 1000.0
SETTLE = 0.05
PERSISTENCE = 3
MARGIN = 1.2
ALPHA = 0.01
LOWPASS_HZ = 150.0
BLOCK = 25  # samples per CUSUM block (25 ms)
RATED_SPEED = 1780.0 * 2 * np.pi / 60  # rad/s: the 4-pole 60 Hz machine at rated slip

#: name -> (kind, target, value): parameter "mul" (relative), parameter "add" (absolute),
#: sensor "bias" (absolute, added to the reading).
FAULTS: Mapping[str, tuple[str, str, float]] = {
    "stator Rs_a +50 %": ("mul", "motor.Rs_a", 0.5),
    "rotor Rr +50 %": ("mul", "motor.Rr", 0.5),
    "wheel r -1 %": ("mul", "wheel.r", -0.01),
    "bearing b +10 N*m*s": ("add", "motor_mech.b", 10.0),
    "mesh k -50 %": ("mul", "gear.k_mesh", -0.5),
    "w_m bias +1 % rated": ("bias", "w_m", 0.01 * RATED_SPEED),
}

#: Least-squares statistics: the two rotor-flux ARRs are fitted jointly (stacked) on the
#: three phase resistances and the rotor resistance; the other ARRs give one parameter each.
MOTOR_ARRS = ("ARR_motor.G_a", "ARR_motor.j_rb")
MOTOR_PARAMS = ("motor.Rs_a", "motor.Rs_b", "motor.Rs_c", "motor.Rr")
#: (ARR, parameter or sensor) estimated alone.
LS_SINGLE: tuple[tuple[str, str], ...] = (
    ("ARR_motor.j_w", "motor_mech.b"),
    ("ARR_gear.K_m", "gear.k_mesh"),
    ("ARR_gear.K_m", "w_m"),
    ("ARR_car.j_v", "wheel.r"),
)

_CACHE = Path(os.environ.get("BG_PROGNOSIS_CACHE", "/tmp")) / "bench_detection"


@dataclass
class Harness:
    """The compiled model, its ARRs, start states and noise (built once)."""

    kernel: Any
    ev: Any
    param_names: tuple[str, ...]
    nominal: np.ndarray
    tolerance: np.ndarray
    sensors: tuple[str, ...]
    sensor_index: np.ndarray
    state_names: tuple[str, ...]
    noise: dict[str, float]
    x0: dict[str, np.ndarray]
    t_sim: float = 0.0
    t_res: float = 0.0
    sim_seconds: float = 0.0

    def lane_parameters(self, profile: str, n: int, seed: int) -> np.ndarray:
        """Parameter matrix of ``n`` nominal Monte Carlo lanes (tolerances drawn)."""
        _, lf = OPERATING_POINTS[profile]
        rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(0,)))
        u = rng.uniform(-1.0, 1.0, size=(n, len(self.nominal)))
        P = self.nominal[None, :] * (1.0 + u * self.tolerance[None, :])
        P[:, self.param_names.index(LOAD_PARAMETER)] *= lf
        return P

    def run(self, profile: str, duration: float, P: np.ndarray, seed: int,
            bias: Mapping[str, float] | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Simulate lanes and return (t, noisy sensor readings (n_sensors, n, n_t))."""
        t0, _ = OPERATING_POINTS[profile]
        te = t0 + np.arange(int(round(duration * FS)) + 1) / FS
        tic = time.perf_counter()
        res = simulate_batch(self.kernel, P, te[-1], t_start=t0, t_eval=te, x0=self.x0[profile],
                             method="dopri5", rtol=1e-6, atol=1e-6, workers=1,
                             max_steps=5_000_000)
        self.t_sim += time.perf_counter() - tic
        self.sim_seconds += P.shape[0] * (te[-1] - t0)
        if not np.all(res.success):
            k = int(np.flatnonzero(~np.asarray(res.success))[0])
            raise RuntimeError(f"lane {k} at {profile} failed: {res.message[k]}")
        Y = np.ascontiguousarray(np.moveaxis(res.y[:, :, self.sensor_index], 2, 0))
        for name, b in (bias or {}).items():
            Y[self.sensors.index(name)] += b
        std = np.array([self.noise[s] for s in self.sensors])
        rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(1,)))
        Y += std[:, None, None] * rng.standard_normal(Y.shape)
        return te, Y

    def signals(self, Y: np.ndarray) -> dict[str, np.ndarray]:
        return {s: Y[i] for i, s in enumerate(self.sensors)}

    def known(self, profile: str) -> dict[str, float]:
        _, lf = OPERATING_POINTS[profile]
        return {LOAD_PARAMETER: float(self.nominal[self.param_names.index(LOAD_PARAMETER)] * lf)}

    def initial(self, profile: str) -> dict[str, float]:
        return dict(zip(self.state_names, map(float, self.x0[profile]), strict=True))

    def residuals(self, profile: str, te: np.ndarray, Y: np.ndarray,
                  params: Mapping[str, float] | None = None,
                  signals: Mapping[str, np.ndarray] | None = None) -> np.ndarray:
        """ARR residuals ``(n_arrs, n, n_t)`` (the settle time not yet dropped)."""
        p = self.known(profile)
        p.update(params or {})
        tic = time.perf_counter()
        r = self.ev(te, signals if signals is not None else self.signals(Y), params=p,
                    initial=self.initial(profile))
        self.t_res += time.perf_counter() - tic
        return np.asarray(r)


def build_harness() -> Harness:
    """Load, derive and compile the model; start states and noise from a disk cache."""
    from prognosis.evaluator import default_sensor_noise

    bg = load_model(MODEL)
    eqs = derive_state_equations(bg, assign_causality(bg))
    kernel = compile_batch(eqs)
    ev = compile_residuals(derive_arrs(bg))
    names = tuple(p.name for p in eqs.params)
    nominal = np.asarray(eqs.param_values, dtype=float)
    tol = np.array([float(bg.parameters[n].tolerance or 0.0) if n in bg.parameters else 0.0
                    for n in names])
    tol[[i for i, n in enumerate(names) if n.startswith("supply.")]] = 0.0
    outs = list(eqs.outputs)
    sensors = tuple(sorted(n for n, s in bg.sensors.items() if s.diagnostic))
    _CACHE.mkdir(parents=True, exist_ok=True)
    noise_file = _CACHE / "noise.json"
    if noise_file.exists():
        noise = json.loads(noise_file.read_text())
    else:
        noise = default_sensor_noise(MODEL, profiles=sorted(OPERATING_POINTS), duration=0.5,
                                     n_points=501)
        noise_file.write_text(json.dumps(noise))
    x0 = {}
    for prof, (t0, lf) in OPERATING_POINTS.items():
        f = _CACHE / f"x0_{prof}_{lf:g}.npy"
        if f.exists():
            x0[prof] = np.load(f)
            continue
        p = nominal.copy()
        p[names.index(LOAD_PARAMETER)] *= lf
        r = simulate_batch(kernel, p[None, :], t0, n_points=2, rtol=1e-8, atol=1e-8,
                           workers=1, max_steps=50_000_000)
        x0[prof] = np.asarray(r.x[0, -1], dtype=float)
        np.save(f, x0[prof])
    return Harness(kernel, ev, names, nominal, tol, sensors,
                   np.array([outs.index(s) for s in sensors]),
                   tuple(s.name for s in eqs.states), noise, x0)


# --------------------------------------------------------------------------- statistics per chunk


def upsample(te: np.ndarray, Y: np.ndarray, factor: int) -> tuple[np.ndarray, np.ndarray]:
    """Cubic-spline interpolation of the readings onto a ``factor`` times finer grid.

    Made for a trapezoidal ``Int``, whose gain error on a sinusoid is about
    ``-(w dt)^2/12``: -3.3 % at 100 Hz sampled at 1 kHz, i.e. a deterministic residual of
    tens of volts in the flux ARRs at cruise (96 V RMS in ``G_a``); a finer grid divides it
    by ``factor^2``.  The evaluator's degree-5 interpolatory rule has a gain error of
    1.9e-4 there (3.6 V RMS in ``G_a`` at cruise on the 1 kHz grid, noise-free).
    """
    from scipy.interpolate import CubicSpline

    if factor <= 1:
        return te, Y
    tf = te[0] + np.arange((te.size - 1) * factor + 1) * ((te[1] - te[0]) / factor)
    tf[-1] = te[-1]
    return tf, CubicSpline(te, Y, axis=-1)(tf)


def _persistent(a: np.ndarray, p: int) -> np.ndarray:
    m = a[..., : a.shape[-1] - p + 1].copy()
    for j in range(1, p):
        np.minimum(m, a[..., j: a.shape[-1] - p + 1 + j], out=m)
    return m


def _highpass(x: np.ndarray, hz: float) -> np.ndarray:
    return x - wt.state_variable_filter(x, 1.0 / FS, 2 * np.pi * hz, 2)


HIGHPASS_HZ = 5.0
FILTER_SKIP = 100  # samples (0.1 s) dropped after the filters' start


@dataclass
class ChunkStats:
    """Per-window statistics of one chunk of lanes (rows: windows)."""

    level_today: np.ndarray  # (n, n_arr) persistent level, 1 kHz evaluation as today
    level_up: np.ndarray  # (n, n_arr) persistent level, evaluation on the finer grid
    win: np.ndarray  # (n, 2*n_arr) window mean, band-passed RMS
    ls: np.ndarray  # (n, n_ls) least-squares parameter deviations (relative)
    blocks: np.ndarray  # (n, n_arr, n_blocks) block means for the CUSUM


def ls_names() -> list[str]:
    """Names of the least-squares statistics (relative deviations from nominal)."""
    return (["motor:Rr", "motor:dRs_a", "motor:dRs_b", "motor:dRs_c"]
            + [f"{arr}:{p}" for arr, p in LS_SINGLE])


def chunk_statistics(H: Harness, profile: str, te: np.ndarray, Y: np.ndarray,
                     factor: int) -> ChunkStats:
    """All statistics of one simulated chunk."""
    names = list(H.ev.names)
    k0 = int(round(SETTLE * FS))
    r1k = H.residuals(profile, te, Y)[:, :, k0:]
    level_today = _persistent(np.abs(r1k), PERSISTENCE).max(axis=-1).T
    tf, Yf = upsample(te, Y, factor)
    sig = H.signals(Yf)
    r0f = H.residuals(profile, tf, Yf, signals=sig)
    r0 = r0f[:, :, ::factor][:, :, k0:]  # back on the 1 kHz grid
    level_up = _persistent(np.abs(r0), PERSISTENCE).max(axis=-1).T
    st = wt.window_statistics(r0)
    band = wt.state_variable_filter(_highpass(r0, HIGHPASS_HZ), 1.0 / FS,
                                    2 * np.pi * LOWPASS_HZ, 2)[:, :, FILTER_SKIP:]
    rms_band = np.sqrt((band * band).mean(axis=-1))
    win = np.concatenate([st.mean.T, rms_band.T], axis=1)
    regs: dict[str, np.ndarray] = {}
    for p in (*MOTOR_PARAMS, *(q for _, q in LS_SINGLE)):
        if p not in regs:
            tic = time.perf_counter()
            _, rb = wt.arr_regressor(H.ev, tf, sig, p, params=H.known(profile),
                                     initial=H.initial(profile), base=r0f)
            H.t_res += time.perf_counter() - tic
            regs[p] = rb[:, :, ::factor][:, :, k0:]
    # Rotor-flux ARRs: one joint fit of the phase and rotor resistances on the
    # high-passed relations of both ARRs (the high-pass removes the random walk of the
    # integrated voltage noise and the unknown flux offset; the relation is linear in the
    # signals' parameters, so it still holds after the filter).  The common mode of the
    # three phase resistances is ill-determined at steady state (condition number ~1e4),
    # so the statistics are the rotor resistance and the phase *contrasts*
    # Rs_x - mean(Rs_a, Rs_b, Rs_c), in which the common mode cancels.
    js = [names.index(a) for a in MOTOR_ARRS]
    y = np.concatenate([_highpass(-r0[j], HIGHPASS_HZ)[:, FILTER_SKIP:] for j in js], axis=-1)
    X = [np.concatenate([_highpass(regs[p][j], HIGHPASS_HZ)[:, FILTER_SKIP:] for j in js],
                        axis=-1) for p in MOTOR_PARAMS]
    fit = wt.fit_window(y, X)
    rs_nom = H.nominal[H.param_names.index("motor.Rs_a")]
    rr_nom = H.nominal[H.param_names.index("motor.Rr")]
    rs = fit.coef[:, :3]
    cols = [fit.coef[:, 3] / rr_nom,
            *[(rs[:, i] - rs.mean(axis=1)) / rs_nom for i in range(3)]]
    for arr, p in LS_SINGLE:
        j = names.index(arr)
        scale = 1.0 if p in H.sensors else H.nominal[H.param_names.index(p)]
        cols.append(wt.estimate_parameter(r0[j], regs[p][j]).theta / scale)
    ls = np.stack(cols, axis=1)
    blocks = np.moveaxis(wt.block_means(r0, BLOCK), 0, 1)
    return ChunkStats(level_today, level_up, win, ls, blocks)


def _concat(parts: Sequence[ChunkStats]) -> ChunkStats:
    return ChunkStats(*[np.concatenate([getattr(p, f) for p in parts], axis=0)
                        for f in ("level_today", "level_up", "win", "ls", "blocks")])


def collect(H: Harness, profile: str, duration: float, n: int, seed: int, factor: int,
            fault: tuple[str, str, float] | None = None, chunk: int = 100) -> ChunkStats:
    """Simulate ``n`` windows (in chunks) and return their statistics."""
    parts = []
    done = 0
    k = 0
    while done < n:
        m = min(chunk, n - done)
        s = seed * 1000 + k
        P = H.lane_parameters(profile, m, s)
        bias = None
        if fault is not None:
            kind, target, value = fault
            if kind == "mul":
                P[:, H.param_names.index(target)] *= 1.0 + value
            elif kind == "add":
                P[:, H.param_names.index(target)] += value
            else:
                bias = {target: value}
        te, Y = H.run(profile, duration, P, s, bias=bias)
        parts.append(chunk_statistics(H, profile, te, Y, factor))
        done += m
        k += 1
    return _concat(parts)


def unit_baseline(H: Harness, profile: str, duration: float, n: int, seed: int,
                  factor: int) -> dict[str, float]:
    """Noise-only spread of the motor estimates on *one* machine (one tolerance draw).

    The fleet calibration above spreads over the parameter tolerances; a monitor that
    learns its own drive's healthy estimates sees only the noise.  Returns the standard
    deviation of the Rr and Rs_a-contrast estimates over ``n`` noise seeds and the z of a
    Rr +50 % fault against it.
    """
    P = np.repeat(H.lane_parameters(profile, 1, seed), n, axis=0)
    te, Y = H.run(profile, duration, P, seed + 1)
    c0 = chunk_statistics(H, profile, te, Y, factor)
    Pf = P.copy()
    Pf[:, H.param_names.index("motor.Rr")] *= 1.5
    te, Y = H.run(profile, duration, Pf, seed + 1)
    c1 = chunk_statistics(H, profile, te, Y, factor)
    sd = float(c0.ls[:, 0].std(ddof=1))
    shift = float(np.median(c1.ls[:, 0]) - np.median(c0.ls[:, 0]))
    return {"rr_sd": sd, "rr_shift": shift, "rr_z": shift / sd,
            "dRs_a_sd": float(c0.ls[:, 1].std(ddof=1))}


# --------------------------------------------------------------------------- decisions


@dataclass
class Calibrated:
    """Thresholds of every decision for one operating point."""

    today: np.ndarray
    today_up: np.ndarray
    win: wt.DirectionThresholds
    ls: wt.DirectionThresholds
    block_mu: np.ndarray
    block_sd: np.ndarray
    cusum: wt.DirectionThresholds
    combined: wt.DirectionThresholds


def _cusum_stat(c: ChunkStats, mu: np.ndarray, sd: np.ndarray) -> np.ndarray:
    z = (c.blocks - mu[None, :, None]) / sd[None, :, None]
    res = wt.cusum(z, drift=1.0)
    return np.where(res.high >= res.low, res.high, -res.low)


def _all_stats(c: ChunkStats, mu: np.ndarray, sd: np.ndarray) -> np.ndarray:
    return np.concatenate([c.win, c.ls, _cusum_stat(c, mu, sd)], axis=1)


def calibrate_all(H: Harness, cal: ChunkStats) -> Calibrated:
    names = list(H.ev.names)
    today = MARGIN * np.quantile(cal.level_today, 1 - ALPHA, axis=0)
    today_up = MARGIN * np.quantile(cal.level_up, 1 - ALPHA, axis=0)
    win = wt.calibrate_directions(cal.win, names=[f"{n}:mean" for n in names]
                                  + [f"{n}:rms" for n in names], alpha=ALPHA)
    ls = wt.calibrate_directions(cal.ls, names=ls_names(), alpha=ALPHA)
    mu = cal.blocks.mean(axis=(0, 2))
    sd = np.maximum(cal.blocks.std(axis=(0, 2)), 1e-300)
    cs = wt.calibrate_directions(_cusum_stat(cal, mu, sd),
                                 names=[f"{n}:cusum" for n in names], alpha=ALPHA)
    comb = wt.calibrate_directions(_all_stats(cal, mu, sd),
                                   names=list(win.names) + list(ls.names) + list(cs.names),
                                   alpha=ALPHA)
    return Calibrated(today, today_up, win, ls, mu, sd, cs, comb)


def decide(cb: Calibrated, c: ChunkStats) -> dict[str, np.ndarray]:
    """Window alarms (bool per window) of every decision, and the combined classes."""
    out = {
        "today": (c.level_today > cb.today).any(axis=1),
        "today_fine_grid": (c.level_up > cb.today_up).any(axis=1),
        "win": (wt.classify(c.win, cb.win) != wt.NORMAL).any(axis=1),
        "ls": (wt.classify(c.ls, cb.ls) != wt.NORMAL).any(axis=1),
        "cusum": (wt.classify(_cusum_stat(c, cb.block_mu, cb.block_sd), cb.cusum)
                  != wt.NORMAL).any(axis=1),
    }
    cls = wt.classify(_all_stats(c, cb.block_mu, cb.block_sd), cb.combined)
    out["combined"] = (cls != wt.NORMAL).any(axis=1)
    out["_classes"] = cls
    return out


DECISIONS = ("today", "today_fine_grid", "win", "ls", "cusum", "combined")


def _ci(k: int, n: int) -> str:
    """Rate with a Wilson 95 % interval."""
    if n == 0:
        return "-"
    p = k / n
    z = 1.96
    den = 1 + z * z / n
    c = (p + z * z / (2 * n)) / den
    h = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return f"{100 * p:.1f} [{100 * max(c - h, 0):.1f}, {100 * min(c + h, 1):.1f}]"


def main(argv: Sequence[str] | None = None) -> dict[str, Any]:
    """Run the benchmark and print the tables (Markdown)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-cal", type=int, default=400, help="nominal calibration windows per OP")
    ap.add_argument("--n-test", type=int, default=1000, help="held-out nominal windows per OP")
    ap.add_argument("--n-fault", type=int, default=60, help="windows per fault and OP")
    ap.add_argument("--duration", type=float, default=0.5, help="window length, s")
    ap.add_argument("--upsample", type=int, default=8, help="evaluation grid refinement")
    ap.add_argument("--profiles", default=",".join(OPERATING_POINTS))
    ap.add_argument("--faults", default="", help="comma-separated subset of fault names")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--json", default="", help="write the figures to this file")
    ap.add_argument("--unit-baseline", type=int, default=0,
                    help="also: noise-only spread of the motor estimates on one machine "
                         "over this many noise seeds, per operating point")
    args = ap.parse_args(argv)
    profiles = [p for p in args.profiles.split(",") if p]
    faults = {k: v for k, v in FAULTS.items()
              if not args.faults or k in args.faults.split(",")}
    chunk = max(2, int(50 / args.duration))
    tic = time.perf_counter()
    H = build_harness()
    t_setup = time.perf_counter() - tic
    print(f"# bench_detection: {args.duration:g} s windows, 1 kHz sensors, evaluation grid "
          f"x{args.upsample}, alpha {ALPHA:g} per window (family-wise for the window tests)\n")
    print(f"setup {t_setup:.1f} s; noise {H.noise}\n")
    report: dict[str, Any] = {"args": vars(args), "profiles": {}}
    t_eval = 0.0
    for io, prof in enumerate(profiles):
        tic = time.perf_counter()
        sim0 = H.t_sim
        cal = collect(H, prof, args.duration, args.n_cal, args.seed * 100 + 10 + io,
                      args.upsample, chunk=chunk)
        cb = calibrate_all(H, cal)
        test = collect(H, prof, args.duration, args.n_test, args.seed * 100 + 20 + io,
                       args.upsample, chunk=chunk)
        nom = decide(cb, test)
        rows = {"nominal (false alarms)": {d: (int(nom[d].sum()), len(nom[d]))
                                           for d in DECISIONS}}
        today_per_arr = (test.level_today > cb.today).mean(axis=0)
        patterns = {}
        estimates = {}
        for fi, (fname, spec) in enumerate(faults.items()):
            fs = collect(H, prof, args.duration, args.n_fault,
                         args.seed * 100 + 30 + 10 * fi + io, args.upsample, fault=spec,
                         chunk=chunk)
            dec = decide(cb, fs)
            rows[fname] = {d: (int(dec[d].sum()), len(dec[d])) for d in DECISIONS}
            cls = dec["_classes"]
            patterns[fname] = {
                n: (float((cls[:, j] == wt.HIGH).mean()), float((cls[:, j] == wt.LOW).mean()))
                for j, n in enumerate(cb.combined.names)
                if (cls[:, j] != wt.NORMAL).mean() >= 0.2}
            z = (fs.ls - cb.ls.center) / cb.ls.scale
            estimates[fname] = {n: (float(np.median(fs.ls[:, j] - cb.ls.center[j])),
                                    float(np.median(z[:, j])))
                                for j, n in enumerate(cb.ls.names)}
        t_eval += time.perf_counter() - tic - (H.t_sim - sim0)
        print(f"## {prof} (window at {OPERATING_POINTS[prof][0]:g} s, load "
              f"{OPERATING_POINTS[prof][1]:g}); {args.n_cal} calibration, {args.n_test} "
              f"held-out nominal, {args.n_fault} windows per fault\n")
        print("| case | " + " | ".join(DECISIONS) + " |")
        print("|---" * (len(DECISIONS) + 1) + "|")
        for case, row in rows.items():
            print(f"| {case} | " + " | ".join(_ci(*row[d]) for d in DECISIONS) + " |")
        print("\ntoday's per-ARR false-alarm rate on held-out windows (configured 1 %): "
              + ", ".join(f"{n[4:]} {100 * v:.1f} %" for n, v in zip(H.ev.names, today_per_arr,
                                                                     strict=True)))
        print("\nleast-squares deviations (median relative deviation from the nominal "
              "centre; median z):\n")
        print("| fault | " + " | ".join(cb.ls.names) + " |")
        print("|---" * (len(cb.ls.names) + 1) + "|")
        for fname, est in estimates.items():
            print(f"| {fname} | " + " | ".join(f"{d:+.3g} ({z:+.1f})" for d, z in est.values())
                  + " |")
        print("\nstatistics out of the normal band in >= 20 % of the fault's windows "
              "(fraction high / low):\n")
        for fname, pat in patterns.items():
            txt = "; ".join(f"{n} {h:.2f}/{lo:.2f}" for n, (h, lo) in pat.items())
            print(f"- {fname}: {txt or 'none'}")
        print()
        if args.unit_baseline:
            ub = unit_baseline(H, prof, args.duration, args.unit_baseline,
                               args.seed * 100 + 90 + io, args.upsample)
            print(f"one machine, {args.unit_baseline} noise seeds: Rr estimate sd "
                  f"{ub['rr_sd']:.4f} (fleet calibration: {cb.ls.scale[0]:.4f}), Rr +50 % "
                  f"shift {ub['rr_shift']:+.3f}, z {ub['rr_z']:.1f}; Rs_a-contrast sd "
                  f"{ub['dRs_a_sd']:.4f} (fleet: {cb.ls.scale[1]:.4f})\n")
        report["profiles"][prof] = {
            "rows": rows, "today_per_arr": dict(zip(H.ev.names, today_per_arr.tolist(),
                                                    strict=True)),
            "patterns": patterns, "ls_estimates": estimates,
            "limits": {"win": float(cb.win.limit[0]), "ls": float(cb.ls.limit[0]),
                       "cusum": float(cb.cusum.limit[0]),
                       "combined": float(cb.combined.limit[0])},
        }
    sim_s = H.sim_seconds
    print(f"cost: simulation {H.t_sim:.1f} s wall for {sim_s:.0f} simulated lane-seconds "
          f"({1e3 * H.t_sim / sim_s:.2f} ms per simulated second); evaluation (ARRs on "
          f"both grids, regressors, statistics) {t_eval:.1f} s "
          f"({1e3 * t_eval / sim_s:.2f} ms per simulated second), of which ARR "
          f"evaluations {H.t_res:.1f} s")
    report["cost"] = {"sim_wall": H.t_sim, "sim_seconds": sim_s, "eval_wall": t_eval,
                      "arr_wall": H.t_res}
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=1, default=str))
    return report


if __name__ == "__main__":
    main()
