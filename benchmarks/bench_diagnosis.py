"""Diagnosis benchmark: ARR and FSM derivation times, residual-evaluation throughput, and
the Fault Diagnosis Toolbox's isolability analysis on the same equations, in one run.

Run ``python benchmarks/bench_diagnosis.py [--quick] [--samples N]``.  It prints:

1. per shipped model: relations, structural redundancy, time to build the diagnostic bond
   graph and derive the base ARRs, the FSM, the extended residual set (mixed causality),
   and the toolbox's structural isolability analyses (mixed and derivative causality) of
   the exported equations;
2. N copies of the EMU traction drive (motor, gearbox, wheelset, car and bogie capsules)
   fed by one shared V/f supply, N = 1, 4, 16: the same timings (the drives are built
   programmatically from the capsules of ``emu_traction.toml``);
3. residual-evaluation throughput on a synthetic log (samples x ARRs per second), for
   the DC motor (2 ARRs, derivatives), the two-tank (derivatives) and the traction drive
   (9 ARRs with integrals and derivatives), single record and a batch of runs.
"""

from __future__ import annotations

import argparse
import glob
import os
import sys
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
    args = ap.parse_args(argv)

    # warm up imports and caches (sympy, scipy.sparse, the toolbox and matplotlib) so that
    # the first row does not carry them
    bench_model(load_model(MODEL_DIR / "series_rlc.toml"))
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
    print("\n2. N traction drives on one shared supply, built from the capsules of "
          f"{'emu_traction.toml' if emu.is_file() else 'the DC motor'}\n")
    rows = []
    for n in ((1, 4) if args.quick else (1, 4, 16)):
        t0 = time.perf_counter()
        bg = loads_model(traction_train_toml(n), name=f"traction_x{n}")
        load = time.perf_counter() - t0
        row = bench_model(bg, extended=n == 1 and not args.quick, toolbox=True)
        row["load_s"] = load
        row["N"] = n
        rows.append(row)
    print(_fmt(rows, ["N", "relations", "redundancy", "ARRs", "faults", "load_s", "dbg_s",
                      "arrs_s", "fsm_s", "total_s", "ext_n", "ext_s", "fdt_mixed_s",
                      "fdt_der_s"]))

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
