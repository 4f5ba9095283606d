"""Queries on a Bayesian network: ``prognosis query`` and ``prognosis paths``.

Both work on any BIF or XMLBIF network, not only the ones ``prognosis learn`` writes:
a foreign file without layer properties gets its layers from the graph (roots are
components, leaves residuals).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

from bg_core.exceptions import DataError
from prognosis.cli._common import add_format, check_out_path, emit, emit_table, say

__all__ = ["register", "parse_evidence", "parse_soft_evidence", "alarm_log_frame",
           "ID_COLUMNS"]

_ENGINES = ("pyagrum", "pyagrum-ss", "pgmpy")


def register(sub: Any) -> None:
    """Register ``query`` and ``paths``.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The subcommand collection.
    """
    p = sub.add_parser("query", help="fault probabilities given alarms (one pattern, or a "
                                     "CSV alarm log with --log)")
    _network_args(p)
    p.add_argument("--target", action="append", default=[], metavar="NODE",
                   help="node whose posterior to report (repeatable; default: components)")
    p.add_argument("--explanation", choices=("mpe", "map", "none"), default="mpe",
                   help="most probable explanation: joint (mpe, default), marginal MAP over "
                        "the components (map) or none")
    p.add_argument("--log", metavar="ALARMS.csv", default=None,
                   help="alarm log (.csv or .parquet): id columns (time, train, ...) and "
                        "one column per residual, or the output of prognosis residuals "
                        "--out; one row of posteriors per log row (repeated patterns "
                        "computed once)")
    p.add_argument("--out", metavar="FILE.csv|parquet", default=None,
                   help="with --log: write the posterior table here instead of stdout "
                        "(the log is then read and written in chunks, in bounded memory)")
    p.add_argument("--horizon", metavar="T", default=None,
                   help="replace the components' root priors by P(faulty within T), T as "
                        "30d (days of the catalogue's hours_per_day, default 24 operating "
                        "hours), 720h or 5000km, from the degradation laws, the health "
                        "histories and the failure rates of the fault catalogue")
    p.add_argument("--health", action="append", default=[], metavar="FAULT=FILE.csv",
                   help="with --horizon: health estimates of a fault's deviation (severity "
                        "scale), columns t (in the unit of its law), value, optionally "
                        "sigma; the horizon counts from the last t (repeatable)")
    p.add_argument("--faults", metavar="CATALOGUE.toml", default=None,
                   help="with --horizon: the fault catalogue (default: the shipped one of "
                        "the model the network is named after, <model>_prognosis)")
    p.add_argument("--id-columns", metavar="A,B,...", default=None,
                   help="with --log: the columns that identify a row (default: those of "
                        "train, train_id, drive, drive_id, unit, car, vehicle, timestamp, "
                        "time, t, scenario_id present)")
    p.add_argument("--no-progress", action="store_true",
                   help="with --log --out: no progress bar (it is shown on a terminal only)")
    add_format(p)
    p.set_defaults(func=_query)

    p = sub.add_parser("paths", help="rank the fault-propagation paths that explain alarms")
    _network_args(p)
    p.add_argument("--top", type=int, default=10, help="number of paths (default 10)")
    p.add_argument("--all-paths", action="store_true",
                   help="also list a direct component -> residual path when the component "
                        "reaches that residual through variables too")
    add_format(p)
    p.set_defaults(func=_paths)


def _network_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("network", help="network file (.bif or .xmlbif)")
    p.add_argument("--evidence", "-e", action="append", default=[], metavar="NODE=STATE",
                   help="hard evidence, e.g. ARR_gear.K_m=1 (repeatable)")
    p.add_argument("--soft", action="append", default=[], metavar="NODE=L0,L1,...",
                   help="soft (likelihood) evidence: one likelihood per state, in state order")
    p.add_argument("--engine", choices=_ENGINES, default="pyagrum-ss",
                   help="inference engine (default pyagrum-ss, Shafer-Shenoy; pyagrum is "
                        "LazyPropagation; pgmpy is the slow reference)")


def parse_evidence(items: list[str]) -> dict[str, str]:
    """Parse ``NODE=STATE`` strings.

    Parameters
    ----------
    items : list of str
        The ``--evidence`` values.

    Returns
    -------
    dict
        Node to state.

    Raises
    ------
    DataError
        If an item is not ``NODE=STATE`` or a node is given twice.

    Examples
    --------
    >>> parse_evidence(["R1=1", "R2 = 0"])
    {'R1': '1', 'R2': '0'}
    """
    out: dict[str, str] = {}
    for item in items:
        node, sep, state = item.partition("=")
        node, state = node.strip(), state.strip()
        if not sep or not node or not state:
            raise DataError(f"--evidence {item!r}: expected NODE=STATE, e.g. R1=1")
        if node in out:
            raise DataError(f"--evidence {item!r}: node {node!r} is given twice")
        out[node] = state
    return out


def parse_soft_evidence(items: list[str]) -> dict[str, tuple[float, ...]]:
    """Parse ``NODE=L0,L1,...`` likelihood strings.

    Parameters
    ----------
    items : list of str
        The ``--soft`` values.

    Returns
    -------
    dict
        Node to likelihoods in state order.

    Raises
    ------
    DataError
        If an item is malformed or a likelihood is not a finite number >= 0.

    Examples
    --------
    >>> parse_soft_evidence(["R1=0.2,0.8"])
    {'R1': (0.2, 0.8)}
    """
    out: dict[str, tuple[float, ...]] = {}
    for item in items:
        node, sep, values = item.partition("=")
        node = node.strip()
        if not sep or not node or not values.strip():
            raise DataError(f"--soft {item!r}: expected NODE=L0,L1,... (one likelihood per "
                            "state)")
        try:
            lik = tuple(float(v) for v in values.split(","))
        except ValueError:
            raise DataError(f"--soft {item!r}: likelihoods must be numbers") from None
        if any(not math.isfinite(x) or x < 0 for x in lik):
            raise DataError(f"--soft {item!r}: likelihoods must be finite numbers >= 0")
        if node in out:
            raise DataError(f"--soft {item!r}: node {node!r} is given twice")
        out[node] = lik
    return out


#: Columns of an alarm log that identify a row rather than observe a node.
ID_COLUMNS = ("train", "train_id", "drive", "drive_id", "unit", "car", "vehicle",
              "timestamp", "time", "t", "scenario_id")


def alarm_log_frame(net: Any, path: Path) -> tuple[Any, tuple[str, ...]]:
    r"""Read an alarm log (CSV or Parquet) and name its columns after the network's nodes.

    A log holds id columns (:data:`ID_COLUMNS`) and one column per observed node.  The
    output of ``prognosis residuals --out`` is accepted as it is: its ``<ARR>_alarm``
    columns become the residual nodes' evidence (a missing value, as on an invalid
    residual sample, leaves the node unobserved) and the raw residual values and their
    ``<ARR>_invalid`` flags beside them are left out.

    Parameters
    ----------
    net : PrognosisNetwork
        The network.
    path : pathlib.Path
        The log file.

    Returns
    -------
    tuple
        ``(frame, id_columns)``.

    Raises
    ------
    DataError
        If the file cannot be read.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from prognosis.network import _demo_network
    >>> f = pathlib.Path(tempfile.mkdtemp()) / "res.csv"
    >>> _ = f.write_text("t,R1,R1_alarm\n0.0,0.3,0\n0.1,2.5,1\n")
    >>> frame, ids = alarm_log_frame(_demo_network(), f)
    >>> list(frame.columns), ids
    (['t', 'R1'], ('t',))
    """
    import pandas as pd

    try:
        log = pd.read_parquet(path) if path.suffix.lower() == ".parquet" else pd.read_csv(path)
    except (OSError, ValueError) as err:
        raise DataError(f"--log {path}: cannot read the alarm log ({err})") from None
    nodes = set(net.nodes)
    alias = {}
    for column in log.columns:
        for suffix in ("_alarm", ":alarm"):
            base = str(column)[: -len(suffix)]
            if str(column).endswith(suffix) and base in nodes:
                alias[column] = base
    if alias:
        flags = [c for c in log.columns
                 if str(c).endswith("_invalid") and str(c)[: -len("_invalid")] in nodes]
        log = log.drop(columns=[c for c in alias.values() if c in log.columns] + flags)
        log = log.rename(columns=alias)
    ids = tuple(c for c in log.columns if c in ID_COLUMNS and c not in nodes)
    return log, ids


def _load(path: str) -> Any:
    from prognosis.network import load_network

    p = Path(path)
    if not p.is_file():
        raise DataError(f"{path}: no such network file; expected a .bif or .xmlbif file")
    return load_network(p, infer_layers=True)


def _query(args: argparse.Namespace) -> int:
    from prognosis.inference import diagnose, diagnose_batch

    net = _load(args.network)
    net, horizon = _horizon_network(args, net)
    evidence = parse_evidence(args.evidence)
    soft = parse_soft_evidence(args.soft)
    targets = args.target or None
    if args.log is not None:
        if evidence or soft:
            raise DataError("--log: give either an alarm log or --evidence/--soft, not both")
        if not Path(args.log).is_file():
            raise DataError(f"--log {args.log}: no such file; expected a CSV alarm log")
        named = _id_columns(args.id_columns)
        if args.out is not None:
            return _query_log_file(net, args, targets, named)
        log, ids = alarm_log_frame(net, Path(args.log))
        if named is not None:
            missing = [c for c in named if c not in log.columns]
            if missing:
                raise DataError(f"--id-columns: {missing[0]!r} is not a column of {args.log}")
            ids = named
        table = diagnose_batch(net, log, engine=args.engine, targets=targets, id_columns=ids)
        if args.format == "json":
            emit(table.to_dict(orient="records"))
        else:
            emit_table(table.to_dict(orient="records"), list(table.columns), args.format)
        return 0
    if args.out is not None:
        raise DataError("--out is for --log only; a single query prints to stdout")
    diag = diagnose(net, evidence, engine=args.engine, soft_evidence=soft or None,
                    targets=targets, explanation=args.explanation)
    if args.format == "json":
        emit(diag.to_dict() if horizon is None else {**diag.to_dict(), "horizon": horizon})
        return 0
    rows = [{"node": n, "state": s, "probability": float(p),
             "map": diag.map.get(n, "")}
            for n, s, p in zip(diag.posterior["node"], diag.posterior["state"],
                               diag.posterior["probability"], strict=True)]
    emit_table(rows, ["node", "state", "probability", "map"], args.format)
    return 0


def _horizon_network(args: argparse.Namespace, net: Any) -> tuple[Any, dict[str, Any] | None]:
    """The network with root priors for ``--horizon``, and the JSON record of them."""
    if args.horizon is None:
        for option, value in (("--health", args.health), ("--faults", args.faults)):
            if value:
                raise DataError(f"{option}: only with --horizon (the priors for a horizon)")
        return net, None
    from bg_core.io import DATA_DIR
    from prognosis.catalogue import load_catalogue
    from prognosis.cli._rul import read_estimates
    from prognosis.horizon_priors import (
        HealthHistory,
        apply_priors,
        horizon_priors,
        parse_horizon,
    )

    horizon = parse_horizon(args.horizon)
    if args.faults is not None:
        path = Path(args.faults)
        if not path.is_file():
            raise DataError(f"--faults {args.faults}: no such file; expected a fault "
                            "catalogue (.toml)")
    else:
        model = net.name[: -len("_prognosis")] if net.name.endswith("_prognosis") else ""
        path = DATA_DIR / "faults" / f"{model}.toml"
        if not model or not path.is_file():
            raise DataError(f"--horizon: {args.network} (network {net.name!r}) names no "
                            "shipped model's fault catalogue; give one with --faults")
    catalogue = load_catalogue(path)
    health: dict[str, HealthHistory] = {}
    for item in args.health:
        fault, sep, file = item.partition("=")
        fault, file = fault.strip(), file.strip()
        if not sep or not fault or not file:
            raise DataError(f"--health {item!r}: expected FAULT=FILE.csv, e.g. "
                            "wheel_wear=wheel.csv")
        if fault in health:
            raise DataError(f"--health {item!r}: fault {fault!r} is given twice")
        t, value, sigma = read_estimates(file)
        health[fault] = HealthHistory(fault, t, value, sigma, source=file)
    priors = horizon_priors(net, catalogue, horizon, health)
    used: dict[str, Any] = {}
    record = {"horizon": str(horizon), "value": horizon.value, "unit": horizon.unit,
              "catalogue": str(path), "priors": used}
    for c, prior in priors.items():
        nominal = net.nominal_state(c) or net.states[c][0]
        was = sum(p for s, p in net.cpd(c).column().items() if s != nominal)
        used[c] = {**prior.to_dict(), "network_p_faulty": float(was)}
    return apply_priors(net, priors), record


def _id_columns(text: str | None) -> tuple[str, ...] | None:
    if text is None:
        return None
    names = tuple(c.strip() for c in text.split(","))
    if not all(names):
        raise DataError(f"--id-columns {text!r}: expected column names separated by commas")
    return names


def _query_log_file(net: Any, args: argparse.Namespace, targets: Any,
                    named: tuple[str, ...] | None) -> int:
    import sys

    from prognosis.fleet import diagnose_log_file

    # checked before the log is read: suffix, folder, writability, not a directory
    out = check_out_path(args.out, (".csv", ".parquet"))
    result = diagnose_log_file(net, args.log, out, engine=args.engine, id_columns=named,
                               targets=targets,
                               progress=not args.no_progress and sys.stderr.isatty())
    say(f"{result.rows} rows of posteriors written to {args.out} ({result.patterns} distinct "
        f"alarm patterns)")
    return 0


def _paths(args: argparse.Namespace) -> int:
    from prognosis.inference import propagation_paths

    if args.top < 1:
        raise DataError(f"--top {args.top}: expected a positive number of paths")
    net = _load(args.network)
    table = propagation_paths(net, parse_evidence(args.evidence), top=args.top,
                              engine=args.engine,
                              soft_evidence=parse_soft_evidence(args.soft) or None,
                              prefer_variables=not args.all_paths)
    records = table.to_dict(orient="records")
    if args.format == "json":
        emit({"evidence": parse_evidence(args.evidence), "paths": records})
    else:
        emit_table(records, list(table.columns), args.format)
    return 0

