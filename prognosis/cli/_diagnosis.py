"""Diagnosis subcommands: arr, fsm, residuals, sensors."""

from __future__ import annotations

import argparse
from typing import Any

from bg_core.exceptions import DataError
from prognosis.cli._common import (
    add_format,
    check_out_path,
    emit,
    emit_table,
    load_model_arg,
    say,
)

__all__ = ["register"]


def _model_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("model", help="model file (.toml) or shipped model name")
    p.add_argument("--sensors", default=None,
                   help="comma-separated sensors to use (default: the model's diagnostic "
                        "sensors)")
    p.add_argument("--unknown-input", action="append", default=[], metavar="NAME",
                   help="an input the diagnoser does not know (repeatable)")


def register(sub: Any) -> None:
    """Register the diagnosis subcommands.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The subcommand collection.
    """
    p = sub.add_parser("arr", help="derive the analytical redundancy relations")
    _model_options(p)
    p.add_argument("--causality", choices=["mixed", "derivative"], default="mixed",
                   help="mixed: derivative preferred, integrals where needed (default); "
                        "derivative: never integrate")
    p.add_argument("--extended", action="store_true",
                   help="the extended residual set (one residual per MSO set)")
    add_format(p, ("table", "json", "csv", "latex"))
    p.set_defaults(func=_arr)

    p = sub.add_parser("fsm", help="fault signature matrix with Mb and Ib")
    _model_options(p)
    p.add_argument("--by", choices=["fault", "component"], default="fault",
                   help="rows per fault candidate (default) or per component tag")
    p.add_argument("--causality", choices=["mixed", "derivative"], default="mixed")
    p.add_argument("--extended", action="store_true",
                   help="use the extended residual set")
    p.add_argument("--plot", default=None, help="heat map of the matrix (.png or .svg)")
    add_format(p, ("table", "json", "csv"))
    p.set_defaults(func=_fsm)

    p = sub.add_parser("residuals", help="evaluate the ARRs on recorded or simulated data")
    _model_options(p)
    p.add_argument("--data", required=True, help="record: .csv or .parquet with a time column")
    p.add_argument("--thresholds", default=None,
                   help="fixed thresholds: .json {ARR: value} or .csv (name,threshold); "
                        "default: adaptive thresholds from the parameter tolerances")
    p.add_argument("--noise", type=float, default=0.0,
                   help="fixed margin added to adaptive thresholds (default 0)")
    p.add_argument("--time", default="t", help="name of the time column (default t)")
    p.add_argument("--window", type=int, default=None,
                   help="Savitzky-Golay window in samples (default 7)")
    p.add_argument("--persistence", type=int, default=1,
                   help="samples above threshold before an alarm (default 1)")
    p.add_argument("--repair", action="store_true",
                   help="sort, de-duplicate, interpolate NaNs and resample instead of failing "
                        "(every repair is reported)")
    p.add_argument("--out", default=None, help="write residuals and alarms (.csv or .parquet)")
    add_format(p, ("table", "json", "csv"))
    p.set_defaults(func=_residuals)

    p = sub.add_parser("sensors", help="sensor placement for a budget")
    p.add_argument("model", help="model file (.toml) or shipped model name")
    p.add_argument("--budget", type=int, required=True, help="number of sensors to add")
    p.add_argument("--components", nargs="+", default=None,
                   help="target components (default: all component tags)")
    p.add_argument("--isolability", choices=["base", "structural"], default="base",
                   help="base ARR set (default) or the structural isolability of the "
                        "extended set")
    p.add_argument("--cost", action="append", default=[], metavar="NAME=COST",
                   help="cost of a candidate (repeatable; default 1)")
    p.add_argument("--from-scratch", action="store_true",
                   help="ignore the model's sensors")
    p.add_argument("--unknown-input", action="append", default=[], metavar="NAME")
    p.add_argument("--top", type=int, default=10, help="number of sets shown (default 10)")
    add_format(p, ("table", "json", "csv"))
    p.set_defaults(func=_sensors)


def _sensor_list(arg: str | None) -> list[str] | None:
    if arg is None:
        return None
    names = [s.strip() for s in arg.split(",") if s.strip()]
    if not names:
        raise DataError("--sensors: expected a comma-separated list of sensor names")
    return names


def _derive(args: argparse.Namespace) -> Any:
    from bg_core.arr import derive_arrs, extended_arrs

    bg = load_model_arg(args.model)
    sensors = _sensor_list(args.sensors)
    if getattr(args, "extended", False):
        return extended_arrs(bg, sensors=sensors, unknown_inputs=args.unknown_input,
                             causality=args.causality)
    return derive_arrs(bg, sensors=sensors, unknown_inputs=args.unknown_input,
                       causality=args.causality)


def _arr(args: argparse.Namespace) -> int:
    arrs = _derive(args)
    if args.format == "json":
        emit(arrs.to_dict())
        return 0
    if args.format == "latex":
        say("\\begin{align*}")
        lines = [f"\\mathrm{{{a.name.replace('_', chr(92) + '_')}}}:&\\quad {a.latex()}"
                 for a in arrs]
        say(" \\\\\n".join(lines))
        say("\\end{align*}")
        return 0
    rows = [{"name": a.name, "expression": f"{a.text()} = 0", "sensors": a.sensors,
             "parameters": a.parameters, "causality": a.causality,
             "order": a.derivative_order} for a in arrs]
    cols = ["name", "expression", "sensors", "parameters", "causality", "order"]
    if args.format == "csv":
        emit_table(rows, cols, "csv")
        return 0
    say(f"model {arrs.model!r}: {len(arrs)} {arrs.kind} ARRs ({arrs.causality} causality), "
        f"structural redundancy {arrs.structural_redundancy}")
    emit_table(rows, cols, "table")
    for a in arrs.incomplete:
        say(f"incomplete {a.source}: unknowns {', '.join(a.unknowns)} cannot be eliminated")
    if arrs.observers:
        say("observers (integrated numerically): " + "; ".join(
            f"{o.name}: {', '.join(o.states)}" for o in arrs.observers))
    if arrs.skipped:
        say(f"{arrs.skipped} MSO set(s) have no residual in {arrs.causality} causality")
    return 0


def _fsm(args: argparse.Namespace) -> int:
    from bg_core.fsm import fault_signature_matrix, plot_fsm

    plot = check_out_path(args.plot, (".png", ".svg"), "--plot") if args.plot else None
    arrs = _derive(args)
    fsm = fault_signature_matrix(arrs, by=args.by)
    if plot is not None:
        plot_fsm(fsm, plot)
    if args.format == "json":
        doc = fsm.to_dict()
        doc["plot"] = str(plot) if plot else None
        emit(doc)
        return 0
    rows = []
    for i, f in enumerate(fsm.faults):
        row: dict[str, Any] = {"fault": f}
        row.update({r: int(fsm.matrix[i, j]) for j, r in enumerate(fsm.residuals)})
        row["Mb"] = int(fsm.mb[i])
        row["Ib"] = int(fsm.ib[i])
        rows.append(row)
    cols = ["fault", *fsm.residuals, "Mb", "Ib"]
    if args.format == "csv":
        emit_table(rows, cols, "csv")
        return 0
    what = "faults" if fsm.level == "fault" else "components"
    say(f"model {fsm.model!r}: {len(fsm.faults)} {what}, {len(fsm.residuals)} residuals; "
        f"detectable {len(fsm.detectable())}, isolable {len(fsm.isolable())}")
    emit_table(rows, cols, "table")
    if plot:
        say(f"figure written to {plot}")
    return 0


def _residuals(args: argparse.Namespace) -> int:
    from prognosis.monitoring import (
        evaluate_record,
        read_record,
        read_thresholds,
        write_record_frame,
    )

    out = check_out_path(args.out, (".csv", ".parquet")) if args.out else None
    if args.persistence < 1:
        raise DataError(f"--persistence {args.persistence}: expected at least 1")
    data = read_record(args.data, source=f"--data {args.data}")
    bg = load_model_arg(args.model)
    thresholds = None
    if args.thresholds:
        thresholds = read_thresholds(args.thresholds, source=f"--thresholds {args.thresholds}")
    result = evaluate_record(
        bg, data, thresholds=thresholds, sensors=_sensor_list(args.sensors),
        unknown_inputs=args.unknown_input, noise=args.noise, time=args.time,
        window=args.window, persistence=args.persistence, repair=args.repair,
        thresholds_source=f"--thresholds {args.thresholds}",
    )
    if out is not None:
        write_record_frame(result, out)
    if args.format == "json":
        emit({**result.to_dict(), "out": str(out) if out else None})
        return 0
    rows = result.summary_rows()
    cols = ["residual", "max_abs", "threshold", "alarms", "first_alarm"]
    if args.format == "csv":
        emit_table(rows, cols, "csv")
        return 0
    say(f"model {result.model!r}: {result.samples} samples, {len(result.residuals)} residuals, "
        f"{result.threshold_method} thresholds")
    emit_table(rows, cols, "table")
    last = result.final
    if last is not None:
        say(f"at the end of the record: {last['status']}"
            + (f" (candidates: {', '.join(last['candidates'])})" if last["candidates"] else ""))
    for note in result.notes:
        say(f"note: {note}")
    if result.ignored_columns:
        say(f"note: columns ignored: {', '.join(result.ignored_columns)}")
    if out:
        say(f"residuals and alarms written to {out}")
    return 0


def _sensors(args: argparse.Namespace) -> int:
    from bg_core.placement import place_sensors

    costs: dict[str, float] = {}
    for it in args.cost:
        name, sep, val = it.partition("=")
        if not sep or not name.strip():
            raise DataError(f"--cost {it!r}: expected NAME=COST")
        try:
            costs[name.strip()] = float(val)
        except ValueError:
            raise DataError(f"--cost {it!r}: cost {val!r} is not a number") from None
    if args.top < 1:
        raise DataError(f"--top {args.top}: expected at least 1")
    bg = load_model_arg(args.model)
    res = place_sensors(bg, args.budget, costs=costs, components=args.components,
                        keep_existing=not args.from_scratch,
                        unknown_inputs=args.unknown_input, isolability=args.isolability,
                        top=args.top)
    known = {c.name for c in res.candidates}
    bad = [c for c in costs if c not in known]
    if bad:
        raise DataError(f"--cost: {bad[0]!r} is not a candidate (candidates: "
                        f"{', '.join(sorted(known))})")
    if args.format == "json":
        emit(res.to_dict())
        return 0
    rows = [{"rank": i + 1, "sensors": s.sensors, "cost": s.cost, "n_arrs": s.n_arrs,
             "detectable": s.detectable, "isolable": s.isolable,
             "separated": s.separated, "isolable_faults": s.isolable_faults}
            for i, s in enumerate(res.ranked)]
    cols = ["rank", "sensors", "cost", "n_arrs", "detectable", "isolable", "separated",
            "isolable_faults"]
    if args.format == "csv":
        emit_table(rows, cols, "csv")
        return 0
    b = res.baseline
    say(f"model {res.model!r}: {len(res.candidates)} candidate positions, budget {res.budget}, "
        f"{res.method} search ({res.evaluated} sets), {args.isolability} isolability")
    say(f"now ({', '.join(res.existing) or 'no sensors'}): detectable "
        f"{', '.join(b.detectable) or 'none'}; isolable {', '.join(b.isolable) or 'none'}")
    emit_table(rows, cols, "table")
    return 0
