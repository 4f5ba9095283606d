"""Campaigns, learning and reports: ``prognosis campaign``, ``learn`` and ``report``."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from bg_core.exceptions import DataError
from prognosis.cli._common import add_format, check_out_path, emit, emit_table, say

__all__ = ["register"]


def register(sub: Any) -> None:
    """Register ``campaign``, ``learn`` and ``report``.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The subcommand collection.
    """
    p = sub.add_parser("campaign", help="run a simulation campaign (fault scenarios x "
                                        "severities x Monte Carlo) into a directory")
    p.add_argument("model", help="model file or shipped model name (e.g. emu_traction)")
    p.add_argument("--faults", required=True, metavar="FILE.toml",
                   help="fault catalogue (e.g. data/faults/emu_traction.toml)")
    p.add_argument("--out", required=True, metavar="DIR", help="campaign directory "
                   "(resumed if it holds the same campaign)")
    p.add_argument("--scenarios", type=int, default=2000, metavar="N",
                   help="approximate number of scenarios (default 2000)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="local worker processes (default: one per core; 0: in this process)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="Dask scheduler address (tcp://host:port) instead of local workers")
    p.add_argument("--seed", type=int, default=0, help="campaign seed (default 0)")
    p.add_argument("--nominal-share", type=float, default=None, metavar="F",
                   help="fraction of nominal (fault-free) scenarios (default: the campaign "
                        "specification's, 0.15 in the generic one): the network learns its "
                        "false-alarm rates from them")
    p.add_argument("--spec", default=None, metavar="FILE.toml",
                   help="campaign specification (default: data/campaigns/<model>.toml, "
                        "else the generic one)")
    p.add_argument("--held-out", action="store_true",
                   help="build the held-out variant of the campaign specification "
                        "(by default severities between the trained ones and the other "
                        "operating points)")
    p.add_argument("--calibration", metavar="DIR", default=None,
                   help="reuse the thresholds of this (training) campaign directory")
    p.add_argument("--overwrite", action="store_true",
                   help="replace a different campaign stored in --out")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_format(p, choices=("table", "json"))
    p.set_defaults(func=_campaign)

    p = sub.add_parser("learn", help="learn the Bayesian network from a campaign directory")
    p.add_argument("campaign", metavar="DIR", help="campaign directory")
    p.add_argument("--out", required=True, metavar="NETWORK.bif|xmlbif",
                   help="network file to write (BIF or XMLBIF by suffix)")
    p.add_argument("--horizon", type=float, default=None, metavar="HOURS",
                   help="prior horizon in operating hours (default: the catalogue's)")
    p.add_argument("--residual-model", choices=("hybrid", "table", "noisy-or"),
                   default="hybrid", help="CPD model of the residual nodes (default hybrid)")
    p.add_argument("--ess", type=float, default=5.0,
                   help="equivalent sample size of the Dirichlet/BDeu priors (default 5)")
    add_format(p, choices=("table", "json"))
    p.set_defaults(func=_learn)

    p = sub.add_parser("report", help="write the report folder of a campaign, or a fleet "
                                      "maintenance list (--fleet)")
    p.add_argument("campaign", metavar="DIR", nargs="?", default=None,
                   help="(training) campaign directory (not with --fleet)")
    p.add_argument("--out", required=True, metavar="REPORT_DIR", help="report folder")
    p.add_argument("--network", metavar="NETWORK.bif", default=None,
                   help="network to report on (default: learned from DIR)")
    p.add_argument("--test", metavar="DIR", default=None,
                   help="held-out campaign directory: adds the accuracy section")
    p.add_argument("--fleet", metavar="POSTERIORS.parquet", default=None,
                   help="posterior table of a fleet log (prognosis query --log --out): write "
                        "a ranked maintenance list (maintenance.csv, index.html) instead")
    p.add_argument("--log", metavar="ALARMS.parquet", default=None,
                   help="with --fleet and --network: the alarm log of the posteriors, for the "
                        "propagation path of each top entry")
    p.add_argument("--id-columns", metavar="A,B,...", default=None,
                   help="with --fleet: the id columns (as given to query --id-columns)")
    p.add_argument("--threshold", type=float, default=0.5,
                   help="with --fleet: posterior above which a window counts (default 0.5)")
    p.set_defaults(func=_report)


def _positive(value: int, option: str) -> int:
    if value < 1:
        raise DataError(f"{option} {value}: expected a positive integer")
    return value


def _campaign(args: argparse.Namespace) -> int:
    from prognosis.campaign import load_campaign_results, run_campaign
    from prognosis.campaign_spec import check_spec
    from prognosis.catalogue import load_catalogue
    from prognosis.cli._common import load_model_arg, model_path_arg
    from prognosis.evaluator import Calibration, default_campaign
    from prognosis.pipeline import held_out_catalogue, resolve_spec

    _positive(args.scenarios, "--scenarios")
    if args.nominal_share is not None and not 0.0 <= args.nominal_share < 1.0:
        raise DataError(f"--nominal-share {args.nominal_share}: expected a fraction in [0, 1)")
    if args.workers is not None and args.workers < 0:
        raise DataError(f"--workers {args.workers}: expected 0 or more")
    if args.seed < 0:
        raise DataError(f"--seed {args.seed}: expected an integer >= 0")
    if args.scheduler is not None and args.workers is not None:
        raise DataError("--workers and --scheduler: give one of them, not both")
    if not Path(args.faults).is_file():
        raise DataError(f"--faults {args.faults}: no such file; expected a fault catalogue "
                        "(.toml)")
    if args.spec is not None and not Path(args.spec).is_file():
        raise DataError(f"--spec {args.spec}: no such file; expected a campaign "
                        "specification (.toml)")
    bg = load_model_arg(args.model)
    model_path = model_path_arg(args.model)
    spec = check_spec(resolve_spec(model_path, args.spec), bg, model_path)
    catalogue = load_catalogue(args.faults)
    calibration = None
    if args.calibration is not None:
        if not Path(args.calibration).is_dir():
            raise DataError(f"--calibration {args.calibration}: no such campaign directory")
        record = dict(load_campaign_results(args.calibration).evaluator)
        if "calibration" not in record:
            raise DataError(f"--calibration {args.calibration}: its campaign.json holds no "
                            "calibration; expected a directory written by prognosis campaign")
        calibration = Calibration.from_dict(record["calibration"])
    ops = spec.operating_points
    levels = spec.severity_levels
    if args.held_out:
        if spec.held_out.severities == "midpoints":
            catalogue = held_out_catalogue(catalogue, levels)
            levels = max(1, levels - 1)
        ops = spec.held_out.operating_points
        if calibration is None:
            raise DataError("--held-out: give --calibration DIR (the training campaign), so "
                            "that the held-out scenarios are judged by the trained thresholds")
    quiet = args.format != "table"
    if args.scheduler is None and args.workers != 0:
        from prognosis.campaign import warm_up_workers

        # the workers' forkserver sets the model up on another core during the calibration
        warm_up_workers([str(model_path)])
    if not quiet:
        say(f"model {bg.name!r}: preparing the campaign (ARRs, compiled kernel, thresholds)")
    campaign, evaluator = default_campaign(
        model_path, catalogue, scenarios=args.scenarios, seed=args.seed,
        severities_per_fault=levels, operating_points=ops, calibration=calibration,
        nominal_share=spec.nominal_share if args.nominal_share is None else args.nominal_share,
        spec=spec)
    if not quiet:
        say(f"{len(campaign.scenarios)} scenarios into {args.out}")
    result = run_campaign(campaign, evaluator, args.out, workers=args.workers,
                          scheduler=args.scheduler, progress=not args.no_progress,
                          overwrite=args.overwrite, evaluator=evaluator.record())
    doc = {"out": str(Path(args.out)), "scenarios": result.n_scenarios, "ok": result.n_ok,
           "failed": result.n_failed, "missing": len(result.missing)}
    if args.format == "json":
        emit(doc)
    else:
        say(f"campaign {args.out}: {result.n_ok} ok, {result.n_failed} failed, "
            f"{len(result.missing)} not run")
    return 0 if result.complete else 1


def _learn(args: argparse.Namespace) -> int:
    from prognosis.network import save_network
    from prognosis.pipeline import system_from_campaign

    # the destination is checked before the learning starts (folder, writable, no directory)
    out = check_out_path(args.out, (".bif", ".xmlbif", ".xml"))
    if args.ess <= 0:
        raise DataError(f"--ess {args.ess}: expected a positive number")
    if not Path(args.campaign).is_dir():
        raise DataError(f"{args.campaign}: no such campaign directory")
    sysm = system_from_campaign(args.campaign, horizon_hours=args.horizon,
                                residual_model=args.residual_model,
                                equivalent_sample_size=args.ess)
    save_network(sysm.network, out)
    net = sysm.network
    layers = {"component": len(net.components), "variable": len(net.variables),
              "residual": len(net.residuals)}
    doc: dict[str, Any] = {
        "network": str(out), "nodes": len(net.nodes), "layers": layers,
        "scenarios": sysm.results.n_ok, "horizon_hours": sysm.horizon_hours,
        "priors": {c: net.cpd(c).column()["faulty"] for c in net.components}}
    if args.format == "json":
        emit(doc)
    else:
        say(f"network {out}: {doc['nodes']} nodes "
            f"({', '.join(f'{n} {k}' for k, n in layers.items())}), learned from "
            f"{doc['scenarios']} scenarios; priors over {sysm.horizon_hours:g} h:")
        emit_table([{"component": c, "P(faulty)": p} for c, p in doc["priors"].items()],
                   ["component", "P(faulty)"], "table")
    return 0


def _fleet_report(args: argparse.Namespace) -> int:
    from prognosis.fleet_report import maintenance_list, write_maintenance_report
    from prognosis.network import load_network

    if args.campaign is not None or args.test is not None:
        raise DataError("--fleet: give a posterior table or a campaign directory, not both")
    for option, value in (("--fleet", args.fleet), ("--log", args.log),
                          ("--network", args.network)):
        if value is not None and not Path(value).is_file():
            raise DataError(f"{option} {value}: no such file")
    if args.log is not None and args.network is None:
        raise DataError("--log: needs --network (the paths are ranked on the network)")
    ids = None
    if args.id_columns is not None:
        ids = tuple(c.strip() for c in args.id_columns.split(","))
        if not all(ids):
            raise DataError(f"--id-columns {args.id_columns!r}: expected names separated by "
                            "commas")
    net = load_network(Path(args.network), infer_layers=True) if args.network else None
    table = maintenance_list(args.fleet, id_columns=ids, threshold=args.threshold,
                             network=net, log=args.log, log_id_columns=ids)
    csv, page = write_maintenance_report(table, args.out,
                                         note=f"Posterior table: {Path(args.fleet).name}",
                                         threshold=args.threshold)
    say(f"maintenance list of {len(table)} entries written to {page.resolve()} and {csv.name}")
    return 0


def _report(args: argparse.Namespace) -> int:
    from prognosis.pipeline import report_from_directory

    if args.fleet is not None:
        return _fleet_report(args)
    if args.campaign is None:
        raise DataError("report: give a campaign directory, or --fleet POSTERIORS")

    for d in (args.campaign, args.test):
        if d is not None and not Path(d).is_dir():
            raise DataError(f"{d}: no such campaign directory")
    if args.network is not None and not Path(args.network).is_file():
        raise DataError(f"--network {args.network}: no such file")
    index, accuracy = report_from_directory(args.campaign, args.out, network=args.network,
                                            test=args.test,
                                            progress=lambda m: say(f"  {m}"))
    say(f"report written to {index.resolve()}")
    if accuracy is not None:
        s = accuracy.summary
        say(f"held-out accuracy: top-1 {s['top1']:.3f}, top-2 {s['top2']:.3f}, FSM-only top-1 "
            f"{s['fsm_top1']:.3f}, best achievable {s['best_top1']:.3f}, Brier "
            f"{s['brier']:.4f}")
    return 0
