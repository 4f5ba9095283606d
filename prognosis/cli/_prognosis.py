"""The main job: ``prognosis run``."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from bg_core.exceptions import DataError
from prognosis.cli._common import emit, emit_table, model_path_arg, say

__all__ = ["register"]


def register(sub: Any) -> None:
    """Register ``run``.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The subcommand collection.
    """
    p = sub.add_parser("run", help="do the whole job on a model (the embedded EMU traction "
                                   "drive when none is given): campaigns, network, accuracy, "
                                   "report folder")
    p.add_argument("model", nargs="?", default=None,
                   help="model file (default: the shipped EMU traction drive)")
    p.add_argument("--faults", default=None, metavar="FILE.toml",
                   help="fault catalogue (default: the campaign specification's, else "
                        "data/faults/<model>.toml)")
    p.add_argument("--spec", default=None, metavar="FILE.toml",
                   help="campaign specification (default: data/campaigns/<model>.toml, "
                        "else the generic one)")
    p.add_argument("--out", default="prognosis-report", help="report folder "
                   "(default ./prognosis-report)")
    p.add_argument("--scenarios", type=int, default=None, metavar="N",
                   help="training campaign size (default: the campaign specification's, "
                        "12000 in the generic one; the held-out campaign is its held-out "
                        "share of it, 40 %% in the generic one)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="local worker processes (default: one per core)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="Dask scheduler address instead of local workers")
    p.add_argument("--seed", type=int, default=0, help="training campaign seed (default 0)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.add_argument("--format", choices=("table", "json"), default="table",
                   help="terminal summary format (default table)")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from prognosis.pipeline import run_main_job

    if args.scenarios is not None and args.scenarios < 10:
        raise DataError(f"--scenarios {args.scenarios}: expected at least 10")
    if args.workers is not None and args.workers < 0:
        raise DataError(f"--workers {args.workers}: expected 0 or more")
    if args.scheduler is not None and args.workers is not None:
        raise DataError("--workers and --scheduler: give one of them, not both")
    if args.seed < 0:
        raise DataError(f"--seed {args.seed}: expected an integer >= 0")
    if args.faults is not None and not Path(args.faults).is_file():
        raise DataError(f"--faults {args.faults}: no such file; expected a fault catalogue")
    if args.spec is not None and not Path(args.spec).is_file():
        raise DataError(f"--spec {args.spec}: no such file; expected a campaign "
                        "specification (.toml)")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise DataError(f"--out {out}: exists and is not a folder")
    model = model_path_arg(args.model) if args.model is not None else None
    table = args.format == "table"
    job = run_main_job(out, model, args.faults, spec=args.spec,
                       train_scenarios=args.scenarios, seed=args.seed,
                       workers=args.workers, scheduler=args.scheduler,
                       progress=(lambda m: say(f"- {m}")) if table else None,
                       progress_bars=table and not args.no_progress)
    summary = job.summary()
    if not table:
        emit(summary)
        return 0
    acc = summary["accuracy"]
    camp = summary["campaigns"]
    say("")
    say(f"{summary['model']}: {len(summary['arrs'])} ARRs, network of "
        f"{summary['network']['nodes']} nodes; campaigns: {camp['train']['ok']} training and "
        f"{camp['test']['ok']} held-out scenarios")
    say(f"held-out accuracy: top-1 {acc['top1']:.3f} (FSM only {acc['fsm_top1']:.3f}, best "
        f"achievable {acc['best_top1']:.3f}), top-2 {acc['top2']:.3f}, false alarms "
        f"{acc['false_alarm_rate']:.3f}, missed detections {acc['missed_detection_rate']:.3f}, "
        f"Brier {acc['brier']:.4f}")
    ex = summary["example"]
    alarms = ", ".join(f"{r}={v}" for r, v in ex["evidence"].items())
    say("")
    say(f"example alarm pattern ({ex['source']}):")
    say(f"  {alarms}")
    say("component probabilities P(faulty | alarms):")
    rows = sorted(({"component": c, "P(faulty)": p} for c, p in ex["posterior_faulty"].items()),
                  key=lambda r: -r["P(faulty)"])
    emit_table(rows, ["component", "P(faulty)"], "table")
    say("top propagation paths:")
    emit_table(ex["paths"], ["rank", "probability", "path", "states"], "table")
    say("")
    say(f"report: {job.index.resolve()}  (network: {job.network_path}, "
        f"{summary['timings_s']['total']:.0f} s)")
    return 0



