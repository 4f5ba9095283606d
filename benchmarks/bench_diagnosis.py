"""Diagnosis benchmark: ARR and FSM derivation times, residual-evaluation throughput, and
the Fault Diagnosis Toolbox's isolability analysis on the same equations, in one run.

Run ``python benchmarks/bench_diagnosis.py [--quick] [--samples N]``.  It prints:

1. per shipped model: relations, structural redundancy, time to build the diagnostic bond
   graph and derive the base ARRs, the FSM, the extended residual set (mixed causality),
   and the toolbox's structural isolability analyses (mixed and derivative causality) of
   the exported equations;
2. N copies of the EMU traction drive (motor, gearbox, wheelset, car and bogie capsules)
   fed by one shared V/f supply, N = 1, 4, 8, 16, 32 (and 64 with ``--max-n 64``): the
   time of each step (diagnostic bond graph, base ARRs, fault- and component-level FSM),
   each size in a fresh interpreter, beside the same steps run by a baseline checkout of
   the code (``--baseline PATH``, up to ``--baseline-max-n``) in the same run, and the
   exponent of a power law fitted to the times (the drives are built programmatically
   from the capsules of ``emu_traction.toml``).  The toolbox's analyses of the trains are
   capped at ``--fdt-max-n`` drives (they grow much faster than the ARRs); the table
   says where they were skipped;
3. residual-evaluation throughput on a synthetic log (samples x ARRs per second), for
   the DC motor (2 ARRs, derivatives), the two-tank (derivatives) and the traction drive
   (9 ARRs with integrals and derivatives), single record and a batch of runs.
"""

from __future__ import annotations

import argparse
import glob
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from typing import Any

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from bg_core.arr import derive_arrs, extended_arrs  # noqa: E402
from bg_core.dbg import diagnostic_bond_graph  # noqa: E402
from bg_core.fsm import fault_signature_matrix  # noqa: E402
from bg_core.io import MODEL_DIR, load_model, loads_model  # noqa: E402
from bg_core.residuals import compile_residuals  # noqa: E402

UNKNOWN = {"three_tank": ("q0",)}


def _fmt(rows: list[dict[str, Any]], cols: list[str]) -> str:
    cells = [cols] + [[_cell(r.get(c, "")) for c in cols] for r in rows]
    w = [max(len(row[i]) for row in cells) for i in range(len(cols))]
    lines = ["  ".join(v.rjust(w[i]) if i else v.ljust(w[i]) for i, v in enumerate(row))
             for row in cells]
    lines.insert(1, "  ".join("-" * x for x in w))
    return "\n".join(lines)


def _cell(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.3g}"
    return str(v)


def traction_train_toml(n: int) -> str:
    """N traction drives (capsules of emu_traction.toml) on one shared V/f supply.

    The supply's three phase sources feed three 0-junction buses; each drive has its own
    motor (electrical and mechanical), gearbox, wheelset, car mass and bogie, its three
    phase-current sensors, motor and wheel speeds and train speed; the bus voltages are
    measured once.
    """
    bonds = ['"supply.a -> bus_a"', '"supply.b -> bus_b"', '"supply.c -> bus_c"']
    subs = ['[submodels.supply]', 'capsule = "vf_inverter"']
    elements = ['bus_a = { type = "0" }', 'bus_b = { type = "0" }', 'bus_c = { type = "0" }']
    sensors = ['u_a = { type = "De", at = "bus_a", unit = "V" }',
               'u_b = { type = "De", at = "bus_b", unit = "V" }',
               'u_c = { type = "De", at = "bus_c", unit = "V" }']
    for k in range(1, n + 1):
        m, mm, g, w, c, b = (f"motor{k}", f"mech{k}", f"gear{k}", f"wheel{k}", f"car{k}",
                             f"bogie{k}")
        bonds += [f'"bus_a -> {m}.a"', f'"bus_b -> {m}.b"', f'"bus_c -> {m}.c"',
                  f'"{m}.shaft -> {mm}.airgap"', f'"{mm}.shaft -> {g}.input"',
                  f'"{g}.output -> {w}.axle"', f'"{w}.rail -> {c}.rail"',
                  f'"{b}.base -> track{k}"']
        for name, cap in ((m, "induction_motor_electrical"), (mm, "induction_motor_mechanical"),
                          (w, "wheel"), (g, "gearbox"), (c, "car"), (b, "bogie")):
            subs += [f"[submodels.{name}]", f'capsule = "{cap}"']
            if cap == "wheel":
                subs.append(f'parameters = {{ N = "{c}.M_c*{c}.g_n" }}')
        elements.append(f'track{k} = {{ type = "Sf", flow = "z_track" }}')
        sensors += [f'i_a{k} = {{ type = "Df", at = "{m}.a", unit = "A" }}',
                    f'i_b{k} = {{ type = "Df", at = "{m}.b", unit = "A" }}',
                    f'i_c{k} = {{ type = "Df", at = "{m}.c", unit = "A" }}',
                    f'w_m{k} = {{ type = "Df", at = "{mm}.shaft", unit = "rad/s" }}',
                    f'w_w{k} = {{ type = "Df", at = "{w}.axle", unit = "rad/s" }}',
                    f'v{k} = {{ type = "Df", at = "{c}.rail", unit = "m/s" }}']
    return "\n".join([
        "bonds = [" + ", ".join(bonds) + "]",
        "[model]", f'name = "traction_x{n}"',
        *subs,
        "[inputs]", 'z_track = { expr = "0", unit = "m/s" }',
        "[elements]", *elements,
        "[sensors]", *sensors,
    ])


def _toolbox(dbg: Any) -> tuple[float | None, float | None, int | None]:
    try:
        from bg_core.interop.fdt import fdt_analysis, fdt_model, to_fdt
    except ImportError:  # pragma: no cover
        return None, None, None
    try:
        ex = to_fdt(dbg)
        t0 = time.perf_counter()
        mdl = fdt_model(ex)
        build = time.perf_counter() - t0
        mixed = fdt_analysis(ex, "mixed", model=mdl)
        der = fdt_analysis(ex, "der", model=mdl)
        return build + mixed.seconds, build + der.seconds, len(ex.faults)
    except ImportError:
        return None, None, None


def bench_model(bg: Any, unknown: tuple[str, ...] = (), extended: bool = True,
                toolbox: bool = True) -> dict[str, Any]:
    t0 = time.perf_counter()
    dbg = diagnostic_bond_graph(bg, unknown_inputs=unknown)
    t1 = time.perf_counter()
    arrs = derive_arrs(dbg)
    t2 = time.perf_counter()
    fsm = fault_signature_matrix(arrs)
    t3 = time.perf_counter()
    row: dict[str, Any] = {
        "model": bg.name, "relations": len(dbg.relations), "redundancy":
        dbg.structural_redundancy, "ARRs": len(arrs), "faults": len(fsm.faults),
        "dbg_s": t1 - t0, "arrs_s": t2 - t1, "fsm_s": t3 - t2, "total_s": t3 - t0}
    if extended and len(arrs):
        t4 = time.perf_counter()
        ext = extended_arrs(dbg)
        row["ext_n"] = len(ext)
        row["ext_s"] = time.perf_counter() - t4
    if toolbox and len(arrs):
        tm, td, nf = _toolbox(dbg)
        row["fdt_mixed_s"] = tm if tm is not None else "n/a"
        row["fdt_der_s"] = td if td is not None else "n/a"
    return row


# Run in a fresh interpreter on the code at argv[1]: load the train in the file argv[2] and
# print the time of each diagnosis step as JSON.  It uses only what every version of the
# code has (diagnostic_bond_graph, derive_arrs, fault_signature_matrix, by_component).
_STEPS_CHILD = r"""
import json, os, sys, time
sys.path.insert(0, sys.argv[1])
import scipy.optimize, sympy  # noqa: F401  (imports are not timed)
from bg_core.arr import derive_arrs
from bg_core.dbg import diagnostic_bond_graph
from bg_core.fsm import fault_signature_matrix
from bg_core.io import MODEL_DIR, load_model, loads_model
warm = derive_arrs(load_model(MODEL_DIR / "series_rlc.toml"))
fault_signature_matrix(warm).by_component()
with open(sys.argv[2]) as fh:
    text = fh.read()
t0 = time.perf_counter()
bg = loads_model(text, name=sys.argv[3])
t1 = time.perf_counter()
dbg = diagnostic_bond_graph(bg)
t2 = time.perf_counter()
arrs = derive_arrs(dbg)
t3 = time.perf_counter()
fsm = fault_signature_matrix(arrs)
comp = fsm.by_component()
t4 = time.perf_counter()
print(json.dumps({"relations": len(dbg.relations), "redundancy": dbg.structural_redundancy,
                  "ARRs": len(arrs), "faults": len(fsm.faults),
                  "components": len(comp.faults), "load_s": t1 - t0, "dbg_s": t2 - t1,
                  "arrs_s": t3 - t2, "fsm_s": t4 - t3, "total_s": t4 - t1}))
"""


def steps_in_subprocess(code: str, n: int, timeout: float | None = None
                        ) -> dict[str, Any] | None:
    """Time the diagnosis steps of a train of ``n`` drives with the code at ``code``.

    Parameters
    ----------
    code : str
        Root of a checkout of the code (the folder holding ``bg_core``); its ``data``
        folder gives the capsules.
    n : int
        Number of drives.
    timeout : float, optional
        Seconds after which the run is abandoned.

    Returns
    -------
    dict or None
        ``relations``, ``ARRs``, ``faults``, ``components`` and the step times
        ``load_s``, ``dbg_s``, ``arrs_s``, ``fsm_s``, ``total_s``; None on timeout.
    """
    env = dict(os.environ)
    env["BG_PROGNOSIS_DATA"] = os.path.join(code, "data")
    env["PYTHONPATH"] = code
    with tempfile.NamedTemporaryFile("w", suffix=".toml", delete=False) as fh:
        fh.write(traction_train_toml(n))
    try:
        out = subprocess.run([sys.executable, "-c", _STEPS_CHILD, code, fh.name,
                              f"traction_x{n}"], env=env, capture_output=True, text=True,
                             timeout=timeout, check=True)
    except subprocess.TimeoutExpired:
        return None
    finally:
        os.unlink(fh.name)
    return dict(json.loads(out.stdout.strip().splitlines()[-1]))


def fitted_exponent(sizes: list[int], times: list[float]) -> float:
    """Least-squares slope of log(time) against log(N): the ``k`` of ``time ~ N**k``.

    Parameters
    ----------
    sizes, times : list
        Sizes (at least two distinct) and their times.

    Returns
    -------
    float
        The exponent (nan with fewer than two points).
    """
    pts = [(math.log(n), math.log(t)) for n, t in zip(sizes, times, strict=True)
           if n > 0 and t > 0]
    if len({x for x, _ in pts}) < 2:
        return float("nan")
    mx = sum(x for x, _ in pts) / len(pts)
    my = sum(y for _, y in pts) / len(pts)
    return (sum((x - mx) * (y - my) for x, y in pts)
            / sum((x - mx) ** 2 for x, _ in pts))


def bench_scaling(sizes: list[int], baseline: str | None, baseline_max_n: int,
                  fdt_max_n: int) -> None:
    """Print section 2: step times per train size, beside the baseline's, with exponents.

    Parameters
    ----------
    sizes : list of int
        Train sizes.
    baseline : str or None
        Root of the baseline checkout, run alternately with this code.
    baseline_max_n : int
        Largest size the baseline is run at.
    fdt_max_n : int
        Largest size the Fault Diagnosis Toolbox analyses; above it, they are skipped.
    """
    here = os.path.abspath(os.path.join(os.path.dirname(__file__), ".."))
    steps = ("dbg_s", "arrs_s", "fsm_s", "total_s")
    rows, cur, base = [], {}, {}
    for n in sizes:
        cur[n] = r = steps_in_subprocess(here, n)
        assert r is not None
        row: dict[str, Any] = {"N": n, **r}
        if baseline and n <= baseline_max_n:
            b = steps_in_subprocess(baseline, n)
            if b is not None:
                base[n] = b
                same = all(b[k] == r[k] for k in ("relations", "ARRs", "faults"))
                row.update({f"base_{k}": b[k] for k in steps})
                row["speedup"] = b["total_s"] / r["total_s"]
                row["same_size"] = "yes" if same else "NO"
        if n <= fdt_max_n:
            bg = loads_model(traction_train_toml(n), name=f"traction_x{n}")
            tm, td, _ = _toolbox(diagnostic_bond_graph(bg))
            row["fdt_mixed_s"] = tm if tm is not None else "n/a"
            row["fdt_der_s"] = td if td is not None else "n/a"
        else:
            row["fdt_mixed_s"] = row["fdt_der_s"] = f"capped(N>{fdt_max_n})"
        rows.append(row)
        print(f"  N = {n}: total {r['total_s']:.3g} s"
              + (f", baseline {base[n]['total_s']:.3g} s" if n in base else ""), flush=True)
    print()
    print(_fmt(rows, ["N", "relations", "ARRs", "faults", "components", "load_s", *steps,
                      *(f"base_{k}" for k in steps), "speedup", "same_size",
                      "fdt_mixed_s", "fdt_der_s"]))
    fit = [n for n in sizes if n >= 4]
    print(f"\n  fitted exponent k of time ~ N**k over N = {', '.join(map(str, fit))}:")
    for k in steps:
        line = f"    {k:8s} this code {fitted_exponent(fit, [cur[n][k] for n in fit]):.2f}"
        bfit = [n for n in fit if n in base]
        if len(bfit) >= 2:
            line += (f", baseline {fitted_exponent(bfit, [base[n][k] for n in bfit]):.2f}"
                     f" (N = {', '.join(map(str, bfit))})")
        print(line)
    if baseline is None:
        print("  no baseline run (--baseline PATH); the untouched code measured "
              "dbg 2.3 s at N = 16 and 11.1 s at N = 32 (N**2.2) on the reference machine")
    elif any(n > baseline_max_n for n in sizes):
        print(f"  baseline not run above N = {baseline_max_n} (--baseline-max-n)")


def bench_throughput(name: str, arrs: Any, samples: int, batch: int) -> dict[str, Any]:
    ev = compile_residuals(arrs)
    rng = np.random.default_rng(0)
    t = np.linspace(0.0, samples * 1e-4, samples)
    shape = (batch, samples) if batch > 1 else (samples,)
    signals = {s: rng.normal(size=shape) for s in ev.sensors}
    ev(t[:64], {s: v[..., :64] for s, v in signals.items()})  # warm up
    reps = 3
    t0 = time.perf_counter()
    for _ in range(reps):
        ev(t, signals)
    dt = (time.perf_counter() - t0) / reps
    n = samples * batch * len(ev.names)
    return {"model": name, "ARRs": len(ev.names), "samples": samples, "runs": batch,
            "seconds": dt, "MS_ARR_per_s": n / dt / 1e6,
            "operators": sum(1 for n in ev._nodes)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true",
                    help="N = 1 and 4 only, no extended sets for the large models")
    ap.add_argument("--samples", type=int, default=1_000_000,
                    help="samples of the synthetic log (default 1e6)")
    ap.add_argument("--max-n", type=int, default=32,
                    help="largest train of section 2 (1, 4, 8, 16, 32, 64 up to it)")
    ap.add_argument("--baseline", metavar="PATH",
                    help="root of a baseline checkout of the code, timed beside this one")
    ap.add_argument("--baseline-max-n", type=int, default=32,
                    help="largest train the baseline is run at (default 32)")
    ap.add_argument("--fdt-max-n", type=int, default=4,
                    help="largest train the Fault Diagnosis Toolbox analyses (default 4)")
    ap.add_argument("--skip-models", action="store_true",
                    help="skip section 1 (shipped models) and section 3 (throughput)")
    args = ap.parse_args(argv)

    # warm up imports and caches (sympy, scipy.sparse, the toolbox and matplotlib) so that
    # the first row does not carry them
    bench_model(load_model(MODEL_DIR / "series_rlc.toml"))
    if not args.skip_models:
        print("1. Shipped models: diagnostic bond graph, base ARRs, FSM, extended set (mixed), "
              "and the Fault Diagnosis Toolbox's isolability analysis of the same equations\n")
        rows = []
        for path in sorted(glob.glob(str(MODEL_DIR / "*.toml"))):
            name = os.path.splitext(os.path.basename(path))[0]
            rows.append(bench_model(load_model(path), UNKNOWN.get(name, ())))
        cols = ["model", "relations", "redundancy", "ARRs", "faults", "dbg_s", "arrs_s",
                "fsm_s", "total_s", "ext_n", "ext_s", "fdt_mixed_s", "fdt_der_s"]
        print(_fmt(rows, cols))

    emu = MODEL_DIR / "emu_traction.toml"
    sizes = [n for n in ((1, 4) if args.quick else (1, 4, 8, 16, 32, 64)) if n <= args.max_n]
    print("\n2. N traction drives on one shared supply, built from the capsules of "
          f"{'emu_traction.toml' if emu.is_file() else 'the DC motor'}: step times in "
          "seconds, each size in a fresh interpreter"
          + (f", beside the baseline at {args.baseline}" if args.baseline else "")
          + f"; toolbox analyses capped at N = {args.fdt_max_n}\n")
    bench_scaling(sizes, args.baseline, args.baseline_max_n, args.fdt_max_n)
    if args.skip_models:
        return 0

    print("\n3. Residual evaluation throughput on a synthetic log (random signals, "
          "vectorised numpy; MS_ARR_per_s = million samples x ARRs per second; target 5)\n")
    rows = []
    for name in ("dc_motor", "two_tank", "emu_traction"):
        path = MODEL_DIR / f"{name}.toml"
        if not path.is_file():
            continue
        arrs = derive_arrs(load_model(path))
        rows.append(bench_throughput(name, arrs, args.samples, 1))
        rows.append(bench_throughput(name, arrs, max(args.samples // 50, 1000), 50))
    print(_fmt(rows, ["model", "ARRs", "operators", "samples", "runs", "seconds",
                      "MS_ARR_per_s"]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
