"""Wall time of the EMU traction drive: V/f start-up and 10 s at cruise.

Runs, in one process, the plain reference path (:func:`bg_core.simulate.simulate`,
``solve_ivp`` LSODA with the generated Jacobian) and the compiled fast path
(:func:`bg_core.batch.simulate_batch`, if the module is present) on
``data/models/emu_traction.toml``, with the same tolerances, and prints a table: states,
one-time costs (equations, code generation/compilation), wall time per run, right-hand
side evaluations, and the largest difference of the train speed and tractive force
between the two paths.  A batch of scenarios shows the fast path's throughput.

Usage::

    /work/venv/bin/python benchmarks/bench_traction.py [--startup 40] [--cruise 10]
        [--batch 32] [--rtol 1e-6] [--atol 1e-6]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from bg_core.causality import assign_causality
from bg_core.equations import derive_state_equations
from bg_core.io import MODEL_DIR, load_model
from bg_core.simulate import compile_numeric, simulate


def _row(cells: list[str], widths: list[int]) -> str:
    return "  ".join(c.ljust(w) for c, w in zip(cells, widths, strict=True))


def main() -> None:
    """Run the benchmark and print the table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--startup", type=float, default=40.0, help="start-up time, s")
    ap.add_argument("--cruise", type=float, default=10.0, help="cruise time, s")
    ap.add_argument("--batch", type=int, default=32, help="scenarios in the batch run")
    ap.add_argument("--rtol", type=float, default=1e-6)
    ap.add_argument("--atol", type=float, default=1e-6)
    args = ap.parse_args()
    tol = {"rtol": args.rtol, "atol": args.atol}

    t0 = time.perf_counter()
    bg = load_model(MODEL_DIR / "emu_traction.toml")
    eqs = derive_state_equations(bg, assign_causality(bg))
    t_eqs = time.perf_counter() - t0
    t0 = time.perf_counter()
    nm = compile_numeric(eqs)
    t_np = time.perf_counter() - t0

    ts, tc = args.startup, args.cruise
    n_s, n_c = int(ts * 100) + 1, int(tc * 100) + 1
    rows: list[list[str]] = []

    ref_s = simulate(nm, ts, n_points=n_s, **tol)
    x_cruise = ref_s.x[-1]
    ref_c = simulate(nm, ts + tc, t_start=ts, n_points=n_c, x0=x_cruise, **tol)
    rows.append(["reference (solve_ivp LSODA)", f"start-up 0-{ts:g} s",
                 f"{ref_s.wall_seconds:.2f}", f"{ref_s.nfev}", "-", "-"])
    rows.append(["reference (solve_ivp LSODA)", f"cruise {ts:g}-{ts + tc:g} s",
                 f"{ref_c.wall_seconds:.2f}", f"{ref_c.nfev}", "-", "-"])

    fast_note = ""
    try:
        from bg_core.batch import compile_batch, simulate_batch
    except ImportError:
        fast_note = "bg_core.batch is missing: no fast path measured"
    else:
        t0 = time.perf_counter()
        kernel = compile_batch(eqs)
        t_cc = time.perf_counter() - t0
        fast_note = (f"fast path: backend {kernel.backend!r}, kernel ready in {t_cc:.2f} s "
                     "(compile or cache load)")
        for label, t_start, t_end, n, x0, ref in (
            (f"start-up 0-{ts:g} s", 0.0, ts, n_s, None, ref_s),
            (f"cruise {ts:g}-{ts + tc:g} s", ts, ts + tc, n_c, x_cruise, ref_c),
        ):
            res = simulate_batch(kernel, None, t_end, t_start=t_start, n_points=n, x0=x0, **tol)
            one = res.scenario(0)
            dv = np.max(np.abs(one["v"] - ref["v"]))
            df = np.max(np.abs(one["F_t"] - ref["F_t"])) / np.max(np.abs(ref["F_t"]))
            rows.append([f"fast ({res.backend}, {res.method})", label,
                         f"{res.wall_seconds:.2f}", f"{int(res.nfev[0])}",
                         f"{dv:.1e}", f"{df:.1e}"])
            if res.method != "dopri5":  # the explicit method, for comparison
                res = simulate_batch(kernel, None, t_end, t_start=t_start, n_points=n, x0=x0,
                                     method="dopri5", **tol)
                one = res.scenario(0)
                dv = np.max(np.abs(one["v"] - ref["v"]))
                df = np.max(np.abs(one["F_t"] - ref["F_t"])) / np.max(np.abs(ref["F_t"]))
                rows.append([f"fast ({res.backend}, dopri5 forced)", label,
                             f"{res.wall_seconds:.2f}", f"{int(res.nfev[0])}",
                             f"{dv:.1e}", f"{df:.1e}"])
        rng = np.random.default_rng(1)
        names = ("motor.Rs_a", "motor.Rr", "gear.k_mesh", "wheel.r")
        nominal = eqs.param_dict()
        table = [{k: nominal[k] * rng.uniform(0.8, 1.2) for k in names}
                 for _ in range(args.batch)]
        for method in (None, "dopri5"):
            res = simulate_batch(kernel, table, ts, n_points=n_s, method=method, **tol)
            ok = int(np.sum(res.status == 0))
            rows.append([f"fast batch x{args.batch} ({res.method})", f"start-up 0-{ts:g} s",
                         f"{res.wall_seconds:.2f}",
                         f"{int(np.mean(res.nfev))} mean", f"{ok}/{args.batch} ok",
                         f"{1e3 * res.wall_seconds / args.batch:.0f} ms/scen."])

    print(f"model {eqs.name!r}: {eqs.n_states} states "
          f"({', '.join(x.name for x in eqs.states)})")
    print(f"one-time: equations {t_eqs:.2f} s, numpy code generation {t_np:.2f} s; "
          f"{fast_note}")
    print(f"tolerances rtol {args.rtol:g}, atol {args.atol:g}; "
          f"speed at the end of the start-up {3.6 * ref_s['v'][-1]:.1f} km/h")
    head = ["path", "run", "wall s", "RHS calls", "max |dv| m/s", "max |dF|/F"]
    widths = [max(len(r[i]) for r in [head, *rows]) for i in range(len(head))]
    print(_row(head, widths))
    print(_row(["-" * w for w in widths], widths))
    for r in rows:
        print(_row(r, widths))


if __name__ == "__main__":
    main()
