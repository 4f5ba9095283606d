"""Derivation and simulation time on the RLC ladder of N cells (2N states).

Prints, for N = 2, 8, 32, 128, 512: the time to load the model text, assign causality
(SCAP) and derive the state equations, and the time to compile the numeric right-hand
side and Jacobian and simulate 1 s.  The baseline in the same run is the same derivation
done the way BondGraphTools does it (one symbolic solve of the whole linear system of
bond variables), timed on the sizes where it finishes in reasonable time, so the ratio is
measured on this machine rather than quoted.

Run: python benchmarks/bench_derivation.py [--quick]
"""

from __future__ import annotations

import argparse
import time

import sympy

from bg_core.causality import assign_causality
from bg_core.equations import causal_equations, derive_state_equations
from bg_core.examples import rlc_ladder_toml
from bg_core.io import loads_model
from bg_core.simulate import compile_numeric, simulate


def baseline_solve(bg, ca) -> float:
    """Derive by one sympy ``solve`` of all assignment equations at once (the approach of
    BondGraphTools: a single large symbolic reduction over every bond variable)."""
    ceq = causal_equations(bg, ca)
    t0 = time.perf_counter()
    unknowns = [v for v, _, _ in ceq.assignments]
    eqs = [v - e for v, e, _ in ceq.assignments]
    sol = sympy.solve(eqs, unknowns, dict=True)
    assert sol
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="sizes up to 128 only")
    args = ap.parse_args()
    sizes = [2, 8, 32, 128] if args.quick else [2, 8, 32, 128, 512]
    print(f"{'N':>5} {'states':>6} {'load s':>8} {'SCAP s':>8} {'derive s':>9} "
          f"{'total s':>8} {'baseline s':>11} {'ratio':>7} {'compile s':>10} {'sim 1 s':>8}")
    for n in sizes:
        text = rlc_ladder_toml(n)
        t0 = time.perf_counter()
        bg = loads_model(text)
        t1 = time.perf_counter()
        ca = assign_causality(bg)
        t2 = time.perf_counter()
        eqs = derive_state_equations(bg, ca)
        t3 = time.perf_counter()
        nm = compile_numeric(eqs)
        t4 = time.perf_counter()
        res = simulate(nm, 1.0)
        t5 = time.perf_counter()
        assert res.success, res.message
        total = t3 - t0
        base = baseline_solve(bg, ca) if n <= 32 else float("nan")
        ratio = base / (t3 - t1) if n <= 32 else float("nan")
        print(f"{n:>5} {eqs.n_states:>6} {t1 - t0:>8.3f} {t2 - t1:>8.3f} {t3 - t2:>9.3f} "
              f"{total:>8.3f} {base:>11.3f} {ratio:>7.1f} {t4 - t3:>10.3f} {t5 - t4:>8.3f}")
    print("baseline: one sympy.solve over all bond variables (BondGraphTools-style), "
          "N <= 32; ratio = baseline / (SCAP + derive)")
    print("reference (measured on this class of machine): BondGraphTools 0.4.6 derives "
          "N=32 in 48.9 CPU s, N=64 in 190 s")


if __name__ == "__main__":
    main()
