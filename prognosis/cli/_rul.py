"""Remaining useful life from a health-estimate file: ``prognosis rul``.

The file is a CSV with a header row and columns ``t`` and ``value`` (optionally ``sigma``,
the standard deviation of each estimate; other columns are ignored).  The RUL counts from
the file's last ``t``, in its unit.  Rules, stated here because they are choices:

- at least two rows; every cell of ``t``, ``value`` and ``sigma`` a finite number; ``t``
  strictly increasing (no duplicates); ``sigma`` > 0;
- failure lies on the far side of the threshold from the first value (``--direction``
  overrides); when the last value is already at or beyond the threshold, the RUL is 0
  (every statistic 0, every ``p_fail`` 1) and the exit code is 0;
- the defaults :func:`prognosis.rul.rul_from_estimates` states (noise, rate prior,
  diffusion) fill in what the options do not give;
- a statistic that is infinite (the degradation may never reach the threshold) is JSON
  ``null``.
"""

from __future__ import annotations

import argparse
import csv
import math
from pathlib import Path
from typing import Any

import numpy as np

from bg_core.exceptions import DataError
from prognosis.cli._common import add_format, emit, emit_table

__all__ = ["register", "read_estimates"]


def register(sub: Any) -> None:
    """Register ``rul``.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The subcommand collection.
    """
    p = sub.add_parser("rul", help="remaining useful life from a file of health estimates")
    p.add_argument("--estimates", required=True, metavar="FILE.csv",
                   help="CSV with columns t, value and optionally sigma")
    p.add_argument("--law", required=True, choices=("linear", "exponential", "random-walk"),
                   help="degradation law")
    p.add_argument("--threshold", required=True, type=float, metavar="X",
                   help="failure threshold (functional limit) on the value's scale")
    p.add_argument("--within", nargs="+", action="extend", default=[], metavar="T",
                   help="horizons T for P(failure within T), in the unit of t (repeatable)")
    p.add_argument("--interval", type=float, default=0.9, metavar="LEVEL",
                   help="probability of the central interval (default 0.9)")
    p.add_argument("--particles", type=int, default=4000, metavar="N",
                   help="particles (or samples of the Kalman estimate; default 4000)")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="random seed (default 0)")
    p.add_argument("--filter", choices=("auto", "kalman", "particle"), default="auto",
                   help="auto: Kalman where the law is linear-Gaussian, else particles")
    p.add_argument("--direction", choices=("rising", "falling"), default=None,
                   help="side failure lies on (default: beyond the threshold from the "
                        "first value)")
    p.add_argument("--rate-mean", type=float, default=None, metavar="M",
                   help="normal prior on the rate, mean (per unit of t; for the "
                        "exponential law the relative rate); default a weak prior from the "
                        "data")
    p.add_argument("--rate-sd", type=float, default=None, metavar="S",
                   help="normal prior on the rate, standard deviation (with --rate-mean)")
    p.add_argument("--diffusion", type=float, default=None, metavar="D",
                   help="random-walk step spread per square root of the unit of t "
                        "(default from the increments)")
    add_format(p, choices=("table", "json"))
    p.set_defaults(func=_rul)


def read_estimates(path: str) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Read a health-estimate CSV: columns ``t``, ``value`` and optionally ``sigma``.

    Parameters
    ----------
    path : str
        The file.

    Returns
    -------
    tuple
        ``(t, value, sigma)``; ``sigma`` None when the column is absent.

    Raises
    ------
    DataError
        One line naming the file, the row and column, and what was expected.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise DataError(f"{path}: no such file (expected a CSV with columns t, value)") from None
    except IsADirectoryError:
        raise DataError(f"{path}: is a directory, expected a CSV file") from None
    except (OSError, UnicodeDecodeError) as err:
        raise DataError(f"{path}: cannot read it as text ({err})") from None
    rows = list(csv.reader(text.splitlines()))
    if not rows or not any(c.strip() for c in rows[0]):
        raise DataError(f"{path}: empty file, expected a header with columns t, value")
    header = [c.strip() for c in rows[0]]
    for name in ("t", "value"):
        if name not in header:
            raise DataError(f"{path}: no column {name!r} (found {', '.join(header)}; "
                            f"expected t, value and optionally sigma)")
    cols = {n: header.index(n) for n in ("t", "value", "sigma") if n in header}
    data: dict[str, list[float]] = {n: [] for n in cols}
    body = [r for r in rows[1:] if any(c.strip() for c in r)]
    for k, row in enumerate(body, start=2):
        for name, j in cols.items():
            cell = row[j].strip() if j < len(row) else ""
            try:
                x = float(cell)
            except ValueError:
                raise DataError(f"{path}: row {k}, column {name}: expected a number, "
                                f"found {cell!r}") from None
            if not math.isfinite(x):
                raise DataError(f"{path}: row {k}, column {name}: expected a finite "
                                f"number, found {cell!r}")
            data[name].append(x)
    if len(body) < 2:
        raise DataError(f"{path}: expected at least 2 rows of estimates, found {len(body)}")
    t = np.array(data["t"])
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        k = int(bad[0]) + 1
        what = "a duplicate" if t[k] == t[k - 1] else "an earlier time"
        raise DataError(f"{path}: row {k + 2}, column t: expected strictly increasing times, "
                        f"found {what} ({t[k]:g} after {t[k - 1]:g})")
    sigma = np.array(data["sigma"]) if "sigma" in data else None
    if sigma is not None and (sigma <= 0).any():
        k = int(np.flatnonzero(sigma <= 0)[0])
        raise DataError(f"{path}: row {k + 2}, column sigma: expected a standard deviation "
                        f"> 0, found {sigma[k]:g}")
    return t, np.array(data["value"]), sigma


def _check_options(args: argparse.Namespace) -> list[tuple[str, float]]:
    if not math.isfinite(args.threshold):
        raise DataError(f"--threshold {args.threshold}: expected a finite number")
    if not 0.0 < args.interval < 1.0:
        raise DataError(f"--interval {args.interval:g}: expected a probability in (0, 1)")
    if args.particles < 100:
        raise DataError(f"--particles {args.particles}: expected at least 100")
    if args.particles > 10_000_000:
        raise DataError(f"--particles {args.particles}: expected at most 10000000")
    if (args.rate_mean is None) != (args.rate_sd is None):
        raise DataError("--rate-mean and --rate-sd: give both or neither")
    for name in ("rate_mean", "rate_sd", "diffusion"):
        v = getattr(args, name)
        opt = "--" + name.replace("_", "-")
        if v is not None and (not math.isfinite(v) or (name != "rate_mean" and v < 0)):
            raise DataError(f"{opt} {v:g}: expected a finite number"
                            + ("" if name == "rate_mean" else " >= 0"))
    if args.diffusion is not None and args.law != "random-walk":
        raise DataError(f"--diffusion: only the random-walk law takes it, --law is {args.law}")
    horizons = []
    for raw in args.within:
        try:
            x = float(raw)
        except ValueError:
            raise DataError(f"--within {raw!r}: expected a number of time units") from None
        if not math.isfinite(x) or x < 0:
            raise DataError(f"--within {raw}: expected a finite horizon >= 0")
        horizons.append((raw, x))
    return horizons


def _num(x: Any) -> float | None:
    v = float(x)
    return v if math.isfinite(v) else None


def _rul(args: argparse.Namespace) -> int:
    from prognosis.degradation import NormalRate
    from prognosis.rul import RULInputError, rul_from_estimates

    horizons = _check_options(args)
    t, value, sigma = read_estimates(args.estimates)
    rate = None if args.rate_mean is None else NormalRate(args.rate_mean, args.rate_sd)
    try:
        dist = rul_from_estimates(t, value, sigma, args.law, args.threshold, rate=rate,
                                  diffusion=args.diffusion, direction=args.direction,
                                  method=args.filter, n_particles=args.particles,
                                  seed=args.seed)
    except RULInputError as err:
        raise DataError(f"{args.estimates}: {err}") from None
    lo, hi = dist.interval(args.interval)
    doc = {"median": _num(dist.median()), "mean": _num(dist.mean()), "lo": _num(lo),
           "hi": _num(hi), "interval": args.interval,
           "p_fail": {raw: float(dist.p_fail(x)) for raw, x in horizons}}
    if args.format == "json":
        emit(doc)
        return 0
    rows = [{"statistic": k, "value": "inf" if doc[k] is None else f"{doc[k]:.6g}"}
            for k in ("median", "mean", "lo", "hi")]
    rows.append({"statistic": "interval", "value": f"{args.interval:g}"})
    rows += [{"statistic": f"p_fail({raw})", "value": f"{p:.4f}"}
             for raw, p in doc["p_fail"].items()]
    emit_table(rows, ["statistic", "value"], "table")
    return 0
