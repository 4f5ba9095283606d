"""Scenarios per second: the compiled batch engine against the naive path.

Two cases, as in the reference campaign measured on this class of machine (2 cores; its
limit, about 1,350 scenarios/s, came from generated C with 16 scenarios as SIMD lanes of
one Dormand-Prince step, one process per core):

* the RLC ladder of ``bg_core.examples.rlc_ladder(8)`` (16 states, non-stiff);
* a traction drive over 5 s of model time, started from standstill on a V/f ramp:
  ``data/models/emu_traction.toml`` when it is there (the real EMU model), otherwise the
  11-state traction-like model below (stator and rotor flux linkages in the stationary
  frame, motor speed, gear twist, wheel speed, car speed, position, bogie vertical
  displacement and velocity), with stator and rotor resistance, gear stiffness and wheel
  radius each scaled by U(0.8, 1.2).

For each case the same scenarios go through

* the **fast path**: :func:`bg_core.batch.simulate_batch` (C kernel generated from the
  sympy equations, scenarios as SIMD lanes, one thread per core; method ``"auto"``);
* the **naive path**: ``sympy.lambdify`` of the right-hand side and
  ``scipy.integrate.solve_ivp(method="RK45")``, one scenario at a time (on a subset: it
  is three orders of magnitude slower), at the same tolerances;

and both are checked against a tight-tolerance reference (``bg_core.simulate.simulate``,
``solve_ivp`` LSODA with the generated Jacobian, ``rtol=1e-9, atol=1e-11``) on a subset
of the scenarios: the check passes when the largest error of every state is at most
``1e-4`` of that state's range over the run.

Run ``python benchmarks/bench_simulation.py`` (about three minutes, most of it in the
naive and reference runs) or ``--quick`` (well under a minute).  The machine is shared:
wall-clock rates are printed with the load average, and the CPU time per scenario
(load-independent) with the rate two free cores would give.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from dataclasses import dataclass

import numpy as np
import sympy
from scipy.integrate import solve_ivp

import bg_core._batch_kernel as kernel_module
from bg_core.batch import compile_batch, simulate_batch, stiffness_estimate
from bg_core.causality import assign_causality
from bg_core.equations import T, derive_state_equations
from bg_core.examples import rlc_ladder
from bg_core.io import MODEL_DIR, load_model, loads_model
from bg_core.simulate import compile_numeric, simulate

#: An 11-state traction drive, used when data/models/emu_traction.toml is not there.
TRACTION_TOML = """
bonds = [
  "Ua -> j_sa", "j_sa -> R_sa", "j_sa -> L.sa",
  "Ub -> j_sb", "j_sb -> R_sb", "j_sb -> L.sb",
  "j_ra -> L.ra", "j_ra -> R_ra", "j_rb -> L.rb", "j_rb -> R_rb",
  "j_ra -> G_a", "G_a -> j_m", "j_rb -> G_b", "G_b -> j_m",
  "j_m -> J_m", "j_m -> b_m", "j_m -> gear", "gear -> n_g",
  "n_g -> s_g", "s_g -> K_g", "s_g -> D_g", "n_g -> j_w",
  "j_w -> J_w", "j_w -> rim", "rim -> n_c", "n_c -> creep", "n_c -> j_v",
  "j_v -> M_c", "j_v -> drag", "j_v -> odo",
  "grav -> j_z", "j_z -> M_b", "j_z -> s_b", "s_b -> K_b", "s_b -> D_b",
]

[model]
name = "traction_11"
description = "Traction drive, 11 states: V/f supply, induction motor, gear, wheelset, car, bogie"

[parameters]
V_n  = { value = 1878.0, unit = "V" }       # phase amplitude at the end of the ramp
V_0  = { value = 30.0, unit = "V" }
f_n  = { value = 40.0, unit = "Hz" }
T_r  = { value = 4.0, unit = "s" }          # ramp time
Rs   = { value = 0.262, unit = "ohm", component = "stator" }
Rr   = { value = 0.187, unit = "ohm", component = "rotor" }
Lls  = { value = 3.199e-3, unit = "H" }
Llr  = { value = 3.199e-3, unit = "H" }
Lm   = { value = 0.14329, unit = "H" }
Ls   = { expr = "Lls + Lm", unit = "H" }
Lr   = { expr = "Llr + Lm", unit = "H" }
np   = { value = 2.0 }
J    = { value = 11.06, unit = "kg*m^2", component = "rotor" }
b    = { value = 0.044, unit = "N*m*s" }
G    = { value = 6.0 }
k_g  = { value = 2.0e7, unit = "N*m", component = "gearbox" }
c_g  = { value = 9000.0, unit = "N*m*s" }
J_w  = { value = 110.0, unit = "kg*m^2" }
r    = { value = 0.43, unit = "m", component = "wheel" }
mu   = { value = 0.35 }
v_s  = { value = 0.005, unit = "m/s" }
M    = { value = 12000.0, unit = "kg" }
g    = { value = 9.81, unit = "m/s^2" }
A_d  = { value = 250.0, unit = "N" }
B_d  = { value = 8.0, unit = "N*s/m" }
C_d  = { value = 1.5, unit = "N*s^2/m^2" }
m_b  = { value = 2500.0, unit = "kg" }
k_b  = { value = 1.15e6, unit = "N/m" }
c_b  = { value = 2.0e4, unit = "N*s/m" }

[inputs]
Ua = "(V_0 + (V_n - V_0)*min(t/T_r, 1))*cos(2*pi*f_n*where(t < T_r, 0.5*t*t/T_r, t - 0.5*T_r))"
Ub = "(V_0 + (V_n - V_0)*min(t/T_r, 1))*sin(2*pi*f_n*where(t < T_r, 0.5*t*t/T_r, t - 0.5*T_r))"
Wb = "m_b*g"

[elements]
Ua    = { type = "Se", effort = "Ua" }
Ub    = { type = "Se", effort = "Ub" }
j_sa  = { type = "1" }
j_sb  = { type = "1" }
j_ra  = { type = "1" }
j_rb  = { type = "1" }
R_sa  = { type = "R", r = "Rs" }
R_sb  = { type = "R", r = "Rs" }
R_ra  = { type = "R", r = "Rr" }
R_rb  = { type = "R", r = "Rr" }
L     = { type = "IF", ports = ["sa", "sb", "ra", "rb"], matrix = [
          ["Ls", 0, "Lm", 0], [0, "Ls", 0, "Lm"], ["Lm", 0, "Lr", 0], [0, "Lm", 0, "Lr"]] }
G_a   = { type = "MGY", r = "np*p_L_rb" }
G_b   = { type = "MGY", r = "-np*p_L_ra" }
j_m   = { type = "1" }
J_m   = { type = "I", i = "J" }
b_m   = { type = "R", r = "b" }
gear  = { type = "TF", n = "1/G" }          # f2 = n f1: wheel speed = motor speed / G
n_g   = { type = "0" }
s_g   = { type = "1" }
K_g   = { type = "C", c = "1/k_g" }
D_g   = { type = "R", r = "c_g" }
j_w   = { type = "1" }
J_w   = { type = "I", i = "J_w" }
rim   = { type = "TF", n = "r" }            # rim speed = r * wheel speed
n_c   = { type = "0" }
creep = { type = "R", law = "e = mu*M*g*tanh(f/v_s)" }
j_v   = { type = "1" }
M_c   = { type = "I", i = "M" }
drag  = { type = "R", law = "e = A_d*tanh(f/0.1) + B_d*f + C_d*f*sqrt(f*f + 0.01)" }
odo   = { type = "C", c = "1e12" }
grav  = { type = "Se", effort = "Wb" }
j_z   = { type = "1" }
M_b   = { type = "I", i = "m_b" }
s_b   = { type = "1" }
K_b   = { type = "C", c = "1/k_b" }
D_b   = { type = "R", r = "c_b" }
"""


@dataclass
class Case:
    """One benchmark case."""

    name: str
    eqs: object
    t_end: float
    n_points: int
    varied: tuple[str, ...]
    rtol: float
    atol: float


def _eqs(bg):
    return derive_state_equations(bg, assign_causality(bg))


def traction_case(builtin: bool = False) -> Case:
    path = MODEL_DIR / "emu_traction.toml"
    if path.is_file() and not builtin:
        eqs = _eqs(load_model(path))
        names = {p.name for p in eqs.params}
        varied = tuple(n for n in ("motor.Rs_a", "motor.Rs_b", "motor.Rs_c", "motor.Rr",
                                   "gear.k_mesh", "wheel.r") if n in names)
        return Case(f"EMU traction ({path.name})", eqs, 5.0, 501, varied, 1e-5, 1e-8)
    eqs = _eqs(loads_model(TRACTION_TOML, name="traction_11"))
    return Case("traction drive (11-state model in this script)", eqs, 5.0, 501,
                ("Rs", "Rr", "k_g", "r"), 1e-5, 1e-8)


def ladder_case() -> Case:
    eqs = _eqs(rlc_ladder(8))
    return Case("RLC ladder N=8", eqs, 0.1, 501, ("R", "L", "C", "RL"), 1e-6, 1e-9)


def scenarios(case: Case, n: int, seed: int) -> list[dict[str, float]]:
    rng = np.random.default_rng(seed)
    nominal = dict(zip([p.name for p in case.eqs.params], case.eqs.param_values, strict=True))
    return [{q: nominal[q] * rng.uniform(0.8, 1.2) for q in case.varied} for _ in range(n)]


def naive_runner(case: Case):
    """sympy.lambdify of the right-hand side (inputs substituted) + solve_ivp RK45."""
    eqs = case.eqs
    inputs = dict(zip(eqs.inputs, eqs.input_exprs, strict=True))
    rhs = [sympy.sympify(e).xreplace(inputs) for e in eqs.rhs]
    f = sympy.lambdify((T, list(eqs.states), list(eqs.params)), rhs, modules="numpy")
    names = [p.name for p in eqs.params]
    te = np.linspace(0.0, case.t_end, case.n_points)

    def run(pset: dict[str, float]) -> np.ndarray:
        p = [pset.get(n, v) for n, v in zip(names, eqs.param_values, strict=True)]
        sol = solve_ivp(lambda t, x: f(t, x, p), (0.0, case.t_end), np.zeros(eqs.n_states),
                        method="RK45", t_eval=te, rtol=case.rtol, atol=case.atol)
        if sol.status != 0:
            raise RuntimeError(sol.message)
        return sol.y.T

    return run


def check(x: np.ndarray, ref: np.ndarray) -> float:
    """Largest error over the run, in units of each state's range (max over states)."""
    rng = np.maximum(np.ptp(ref, axis=0), 1e-12)
    return float(np.max(np.abs(x - ref) / rng))


def run_case(case: Case, n: int, n_naive: int, n_ref: int, repeats: int) -> dict:
    eqs = case.eqs
    print(f"\n== {case.name}: {eqs.n_states} states, {len(eqs.params)} parameters, "
          f"{case.t_end:g} s, {n} scenarios (varied: {', '.join(case.varied)})", flush=True)
    t0 = time.perf_counter()
    compile_batch(eqs, cache=False)
    cold = time.perf_counter() - t0
    compile_batch(eqs)  # make sure the disk cache holds it
    kernel_module.LOADED_KERNELS.clear()  # time a load from disk, not the in-process memo
    t0 = time.perf_counter()
    kernel = compile_batch(eqs)
    cached = time.perf_counter() - t0
    assert kernel.cache_hit
    sets = scenarios(case, n, seed=2024)
    rate = stiffness_estimate(kernel, 0.0, np.zeros(eqs.n_states))
    te = np.linspace(0.0, case.t_end, case.n_points)
    rows = []
    for workers in (1, 2):
        best = None
        for _ in range(repeats):
            c0, w0 = time.process_time(), time.perf_counter()
            res = simulate_batch(kernel, sets, case.t_end, t_eval=te, rtol=case.rtol,
                                 atol=case.atol, workers=workers)
            wall, cpu = time.perf_counter() - w0, time.process_time() - c0
            if best is None or wall < best[0]:
                best = (wall, cpu, res)
        wall, cpu, res = best
        rows.append((workers, wall, cpu, res))
        if not np.all(res.status == 0):
            bad = int(np.sum(res.status != 0))
            first = int(np.argmax(res.status != 0))
            print(f"  warning: {bad} scenarios failed: {res.message[first]}")
    fast = rows[-1][3]
    # one step size control per scenario: the thread count changes nothing, bit for bit
    assert np.array_equal(rows[0][3].x, fast.x, equal_nan=True)

    # naive path and tight reference on subsets of the same scenarios
    naive = naive_runner(case)
    nm = compile_numeric(eqs)
    naive_err, fast_err, naive_times = [], [], []
    for k in range(max(n_naive, n_ref)):
        ref = None
        if k < n_ref:
            r = simulate(nm, case.t_end, t_eval=te, params=sets[k], method="LSODA", rtol=1e-9,
                         atol=1e-11)
            assert r.success, r.message
            ref = r.x
            fast_err.append(check(fast.x[k], ref))
        if k < n_naive:
            w0 = time.perf_counter()
            xn = naive(sets[k])
            naive_times.append(time.perf_counter() - w0)
            if ref is not None:
                naive_err.append(check(xn, ref))
    naive_rate = len(naive_times) / sum(naive_times)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else math.nan
    print(f"  kernel: compile {cold:.2f} s cold (model code; integrator object cached), "
          f"{cached * 1e3:.0f} ms from the disk cache; method {fast.method} "
          f"(stiff rate at the start {rate:.3g} 1/s); load average {load:.1f}")
    print(f"  steps per scenario: {fast.n_steps.mean():.0f} accepted, "
          f"{fast.n_rejected.mean():.0f} rejected, {fast.nfev.mean():.0f} rhs evaluations")
    hdr = (f"  {'path':<34} {'scen/s (wall)':>13} {'CPU ms/scen':>12} {'2 free cores':>13} "
           f"{'max err/range':>14} {'check':>6}")
    print(hdr)
    print("  " + "-" * (len(hdr) - 2))
    ok_fast = bool(fast_err) and max(fast_err) <= 1e-4
    for workers, wall, cpu, _ in rows:
        print(f"  {'fast, ' + str(workers) + (' thread' if workers == 1 else ' threads'):<34} "
              f"{n / wall:>13.0f} {cpu / n * 1e3:>12.3f} {2 * n / cpu:>13.0f} "
              f"{max(fast_err):>14.2e} {'pass' if ok_fast else 'FAIL':>6}")
    ok_naive = bool(naive_err) and max(naive_err) <= 1e-4
    print(f"  {'naive: lambdify + solve_ivp RK45':<34} {naive_rate:>13.2f} "
          f"{1e3 / naive_rate:>12.1f} {2 * naive_rate:>13.2f} "
          f"{(max(naive_err) if naive_err else math.nan):>14.2e} "
          f"{('pass' if ok_naive else 'FAIL') if naive_err else 'n/a':>6}")
    fast_wall = n / rows[-1][1]
    print(f"  ratio fast (2 threads, wall) / naive (1 process): {fast_wall / naive_rate:,.0f}x; "
          f"accuracy checked on {len(fast_err)} scenarios, naive run on {len(naive_times)}")
    return {"case": case.name, "states": eqs.n_states, "fast": fast_wall,
            "fast_cpu": 2 * n / rows[-1][2], "naive": naive_rate, "ok": ok_fast and ok_naive,
            "method": fast.method}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="short run (fewer scenarios)")
    ap.add_argument("--scenarios", type=int, default=None, help="scenarios per case")
    ap.add_argument("--builtin-traction", action="store_true",
                    help="use the 11-state model of this script even if emu_traction.toml exists")
    args = ap.parse_args(argv)
    n = args.scenarios or (64 if args.quick else 512)
    n_naive = 2 if args.quick else 4
    n_ref = 2 if args.quick else 4
    repeats = 2 if args.quick else 3
    cases = (ladder_case(), traction_case(args.builtin_traction))
    results = [run_case(c, n, n_naive, n_ref, repeats) for c in cases]
    print("\n== summary (target: >= 700 scenarios/s for the traction class, check passing)")
    print(f"  {'case':<48} {'states':>6} {'method':>7} {'fast scen/s':>12} {'2 free cores':>13} "
          f"{'naive scen/s':>13} {'ratio':>8} {'check':>6}")
    for r in results:
        print(f"  {r['case']:<48} {r['states']:>6} {r['method']:>7} {r['fast']:>12.0f} "
              f"{r['fast_cpu']:>13.0f} {r['naive']:>13.2f} {r['fast'] / r['naive']:>8,.0f} "
              f"{'pass' if r['ok'] else 'FAIL':>6}")
    return 0 if all(r["ok"] for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
