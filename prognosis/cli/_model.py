"""Subcommands on one model: check, equations, simulate, draw."""

from __future__ import annotations

import argparse
import contextlib
import copy
import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from bg_core.exceptions import BondGraphError, DataError, OutputError, SimulationError
from bg_core.fileio import atomic_write
from bg_core.limits import MAX_POINTS, check_csv_table, check_time_span, check_tolerance
from prognosis.cli._common import (
    add_format,
    check_out_path,
    emit,
    emit_table,
    load_model_arg,
    say,
    write_output,
)

__all__ = ["register"]


def register(sub: Any) -> None:
    """Register the model subcommands.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The subcommand collection.
    """
    p = sub.add_parser("check", help="validate a model and assign causality")
    p.add_argument("model", help="model file (.toml) or shipped model name")
    p.add_argument("--derivative", action="store_true",
                   help="assign with derivative preference (the diagnostic bond graph)")
    add_format(p, ("table", "json"))
    p.set_defaults(func=_check)

    p = sub.add_parser("equations", help="derive the state equations")
    p.add_argument("model")
    add_format(p, ("table", "json", "latex"))
    p.set_defaults(func=_equations)

    p = sub.add_parser("simulate", help="simulate a model (or a batch of parameter sets)")
    p.add_argument("model")
    p.add_argument("--t-end", type=float, default=None, help="end time, s (default 1)")
    p.add_argument("--out", default=None, help="results file (.parquet or .csv)")
    p.add_argument("--plot", default=None, help="figure of the signals (.png or .svg)")
    p.add_argument("--points", type=int, default=501,
                   help=f"number of samples (default 501, at most {MAX_POINTS})")
    p.add_argument("--method", default="auto",
                   help="solver: auto, RK45, DOP853, Radau, BDF, LSODA (default auto)")
    p.add_argument("--rtol", type=float, default=1e-6)
    p.add_argument("--atol", type=float, default=1e-9)
    p.add_argument("--batch", default=None,
                   help="CSV of parameter sets, one per row (compiled batch engine)")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="override a parameter (repeatable)")
    add_format(p, ("table", "json", "csv"))
    p.set_defaults(func=_simulate)

    p = sub.add_parser("draw", help="draw the bond graph with its causal strokes")
    p.add_argument("model")
    p.add_argument("--out", required=True, help="figure file (.png or .svg)")
    p.set_defaults(func=_draw)


@contextlib.contextmanager
def _naming(path: str) -> Iterator[None]:
    """Prefix the model file to errors of the analysis (causality, equations, solver)."""
    try:
        yield
    except BondGraphError as err:
        msg = str(err)
        if path in msg:
            raise
        new = copy.copy(err)
        new.args = (f"{path}: {msg}", *err.args[1:])
        if isinstance(new, SimulationError):
            new.message = new.args[0]
        raise new from None


def _causal(path: str, derivative: bool = False) -> tuple[Any, Any]:
    from bg_core.causality import assign_causality

    bg = load_model_arg(path)
    with _naming(path):
        return bg, assign_causality(bg, "derivative" if derivative else "integral")


def _check(args: argparse.Namespace) -> int:
    from bg_core.equations import derive_state_equations

    bg, ca = _causal(args.model, args.derivative)
    states: list[str]
    loops: list[dict[str, Any]]
    if args.derivative:
        states = [n for n, f in ca.storage.items() if f.value == "integral"]
        loops = []
    else:
        with _naming(args.model):
            eqs = derive_state_equations(bg, ca)
        states = [x.name for x in eqs.states]
        loops = [{"elements": list(lp.elements), "variables": list(lp.variables),
                  "linear": lp.linear, "solved": lp.solved} for lp in eqs.algebraic_loops]
    doc = {"elements": len(bg.elements), "bonds": len(bg.bonds), "states": states,
           "derivative_causality": list(ca.derivative), "algebraic_loops": loops}
    if args.format == "json":
        emit(doc)
        return 0
    say(f"model {bg.name!r}: {doc['elements']} elements, {doc['bonds']} bonds, "
        f"{len(bg.parameters)} parameters, {len(bg.sensors)} sensors/outputs")
    say(f"causality: {'derivative' if args.derivative else 'integral'} preference, "
        f"all bonds assigned")
    say(f"states ({len(states)}): {', '.join(states) or 'none'}")
    pref = "integral" if args.derivative else "derivative"
    say(f"storage in {pref} causality: {', '.join(ca.derivative) or 'none'}")
    if loops:
        for lp in loops:
            say(f"algebraic loop through {', '.join(lp['elements'])}: "
                f"{'linear' if lp['linear'] else 'nonlinear'}, "
                f"{'solved symbolically' if lp['solved'] else 'NOT solved'}")
    else:
        say("algebraic loops: none")
    return 0


def _equations(args: argparse.Namespace) -> int:
    from bg_core.equations import derive_state_equations

    bg, ca = _causal(args.model)
    with _naming(args.model):
        eqs = derive_state_equations(bg, ca)
    try:
        lines = _equation_lines(eqs, args.format)
    except ValueError as err:  # Python's limit on printing long integers
        raise DataError(f"{args.model}: the equations hold a number too long to print "
                        f"({' '.join(str(err).split())[:80]})") from None
    for line in lines:
        say(line)
    return 0


def _equation_lines(eqs: Any, fmt: str) -> list[str]:
    from bg_core.equations import to_latex
    from bg_core.io import equations_to_json

    if fmt == "json":
        return [equations_to_json(eqs)]
    if fmt == "latex":
        return [to_latex(eqs)]
    lines = []
    units = dict(zip((x.name for x in eqs.states), eqs.state_units, strict=True))
    for i, x in enumerate(eqs.states):
        u = f"  [{units[x.name]}]" if units[x.name] else ""
        lines.append(f"d({x.name})/dt = {eqs.rhs[i, 0]}{u}")
    for i, y in enumerate(eqs.outputs):
        lines.append(f"{y} = {eqs.out[i, 0]}")
    if eqs.derivative_storage:
        lines.append(f"# folded in (derivative causality): {', '.join(eqs.derivative_storage)}")
    return lines


def _parse_sets(items: list[str]) -> dict[str, float]:
    out = {}
    for it in items:
        name, sep, val = it.partition("=")
        if not sep or not name.strip():
            raise DataError(f"--set {it!r}: expected NAME=VALUE")
        try:
            v = float(val)
        except ValueError:
            raise DataError(f"--set {it!r}: value {val!r} is not a number") from None
        if not math.isfinite(v):
            raise DataError(f"--set {it!r}: value must be finite")
        out[name.strip()] = v
    return out


def _simulate(args: argparse.Namespace) -> int:
    from bg_core.equations import derive_state_equations
    from bg_core.simulate import simulate

    t_end = 1.0 if args.t_end is None else args.t_end
    if not math.isfinite(t_end) or t_end <= 0:
        raise DataError(f"--t-end {args.t_end}: expected a positive number of seconds")
    if args.points < 2:
        raise DataError(f"--points {args.points}: expected at least 2")
    # Every limit and destination is checked before the model is even read.
    if args.points > MAX_POINTS:
        raise DataError(f"--points {args.points}: expected at most {MAX_POINTS} samples "
                        "(MAX_POINTS)")
    check_time_span(0.0, t_end, args.points, f"--t-end {args.t_end}")
    rtol = check_tolerance(args.rtol, "--rtol", "simulate")
    atol = check_tolerance(args.atol, "--atol", "simulate")
    if not args.batch and args.method not in _METHODS:
        raise DataError(f"--method {args.method}: expected one of {', '.join(_METHODS)}")
    sets = _parse_sets(args.set)
    out = check_out_path(args.out, (".parquet", ".csv")) if args.out else None
    plot = check_out_path(args.plot, (".png", ".svg"), "--plot") if args.plot else None
    if args.batch:
        check_csv_table(args.batch, f"--batch {args.batch}")
    bg, ca = _causal(args.model)
    with _naming(args.model):
        eqs = derive_state_equations(bg, ca)
    if args.batch:
        return _simulate_batch(args, eqs, t_end, out)
    with _naming(args.model):
        res = simulate(eqs, t_end, n_points=args.points, params=sets, method=args.method,
                       rtol=rtol, atol=atol)
    df = res.to_frame()
    if out is not None:
        write_output(out, lambda target: _write_frame(df, target))
    if plot is not None:
        from bg_core.draw import plot_signals

        write_output(plot, lambda target: plot_signals(res, target), "--plot")
    summary = {"model": bg.name, "status": res.status, "message": res.message,
               "samples": int(len(df)), "t_end": float(df["t"].iloc[-1]) if len(df) else None,
               "final": {c: float(df[c].iloc[-1]) for c in df.columns if c != "t"} if len(df)
               else {}, "out": str(out) if out else None, "plot": str(plot) if plot else None}
    if args.format == "json":
        emit(summary)
    elif args.format == "csv" and out is None:
        say(df.to_csv(index=False).rstrip())
    else:
        say(f"model {bg.name!r}: {res.message} (status {res.status}), {len(df)} samples, "
            f"{res.nfev} right-hand-side calls, {res.wall_seconds:.3f} s")
        rows = [{"signal": c, "unit": df.attrs["units"].get(c, ""), "final": float(df[c].iloc[-1]),
                 "min": float(df[c].min()), "max": float(df[c].max())}
                for c in df.columns if c != "t"] if len(df) else []
        emit_table(rows, ["signal", "unit", "final", "min", "max"], "table")
        if out:
            say(f"results written to {out}")
        if plot:
            say(f"figure written to {plot}")
    if not res.success:
        raise SimulationError(f"{args.model}: simulation failed: {res.message}", res.status)
    return 0


_METHODS = ("auto", "RK45", "RK23", "DOP853", "Radau", "BDF", "LSODA")


def _write_frame(df: Any, out: Path) -> None:
    if out.suffix.lower() == ".parquet":
        df.attrs = {k: (v if not isinstance(v, dict) else dict(v)) for k, v in df.attrs.items()}
        with atomic_write(out, "wb") as fh:
            df.to_parquet(fh, index=False)
    else:
        with atomic_write(out, "w") as fh:
            df.to_csv(fh, index=False)


def _simulate_batch(args: argparse.Namespace, eqs: Any, t_end: float, out: Path | None) -> int:
    from bg_core.batch import run_batch_file

    try:
        s = run_batch_file(eqs, args.batch, t_end, out, points=args.points, rtol=args.rtol,
                           atol=args.atol, method=args.method)
    except OSError as err:
        if isinstance(err, OutputError) or out is None:
            raise
        raise OutputError(f"--out {out}: cannot write it ({err.strerror or err}); the "
                          "batch results are lost") from None
    failed = s["failed"]
    if args.format == "json":
        emit(s)
    else:
        say(f"model {s['model']!r}: {s['scenarios']} scenarios, {s['succeeded']} succeeded, "
            f"{len(failed)} failed; {s['method']} ({s['backend']}), "
            f"{s['wall_seconds'] * 1e3:.1f} ms ({s['rate']:.0f} scenarios/s), kernel "
            f"{'from cache' if s['cache_hit'] else 'compiled'} in {s['compile_seconds']:.2f} s")
        for f in failed[:20]:
            say(f"  scenario {f['scenario']!r}: {f['message']} (status {f['status']})")
        if len(failed) > 20:
            say(f"  ... and {len(failed) - 20} more (see the status column)")
        if out is not None:
            say(f"results written to {out}")
    if failed:
        f = failed[0]
        raise SimulationError(
            f"--batch {args.batch}: {len(failed)} of {s['scenarios']} scenarios failed "
            f"(first: scenario {f['scenario']!r}: {f['message']})", f["status"])
    return 0


def _draw(args: argparse.Namespace) -> int:
    from bg_core.draw import draw_bond_graph

    out = check_out_path(args.out, (".png", ".svg"))
    bg, ca = _causal(args.model)
    write_output(out, lambda target: draw_bond_graph(bg, ca, target))
    say(f"bond graph of {bg.name!r} ({len(bg.elements)} elements, {len(bg.bonds)} bonds) "
        f"written to {out}")
    return 0
