"""Fleet maintenance list: what to inspect first, ranked from a posterior table of a log.

The posterior table is the output of ``prognosis query NET --log LOG --out POST``: one row
per evaluation window of a unit (a train, or a train's drive), its id columns, then one
column of ``P(component faulty | alarms)`` per component.  :func:`maintenance_list` reads it
chunk by chunk and keeps, per unit and component:

- ``probability``: the **maximum** posterior over the log.  The maximum rather than the
  latest value is the ranking key because an intermittent fault (a loose connector, a
  bearing that alarms under load only) is worth an inspection even if the last window
  was quiet; the latest value is reported beside it;
- ``windows_above``: the number of windows whose posterior exceeds the threshold
  (default 0.5), a measure of persistence;
- ``latest_probability``: the posterior in the unit's latest window (largest time, or
  last row without a time column).

Entries are ranked by ``probability``, then ``windows_above``, then
``latest_probability`` (all decreasing), then by unit and component.  Given the network
and the alarm log, the top entries also get the most probable propagation path of the
alarm pattern of the window where their maximum was reached.
"""

from __future__ import annotations

import html
import os
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from prognosis.evidence import Engine
from prognosis.exceptions import NetworkSpecificationError
from prognosis.fleet import FLEET_ID_COLUMNS, alarm_log_layout, iter_log_chunks
from prognosis.network_model import PrognosisNetwork
from prognosis.paths import propagation_paths

__all__ = ["TIME_COLUMNS", "maintenance_list", "write_maintenance_report"]

#: Id columns that order the windows of a unit in time (the others name the unit).
TIME_COLUMNS: tuple[str, ...] = ("timestamp", "time", "t")

_KEYS = ("probability", "windows_above", "latest_probability")


def _chunks(posteriors: pd.DataFrame | str | os.PathLike[str],
            chunk_rows: int) -> tuple[list[str], Iterator[pd.DataFrame]]:
    if isinstance(posteriors, pd.DataFrame):
        frame = posteriors.reset_index(drop=True)
        return [str(c) for c in frame.columns], (
            frame.iloc[i:i + chunk_rows] for i in range(0, max(len(frame), 1), chunk_rows))
    path = Path(posteriors)
    if not path.is_file():
        raise NetworkSpecificationError(f"posterior table '{path}' does not exist")
    suffix = path.suffix.lower()
    try:
        if suffix == ".parquet":
            import pyarrow.parquet as pq

            pf = pq.ParquetFile(path)
            return list(pf.schema_arrow.names), (
                b.to_pandas() for b in pf.iter_batches(batch_size=chunk_rows))
        if suffix == ".csv":
            columns = [str(c) for c in pd.read_csv(path, nrows=0).columns]
            return columns, _csv_chunks(path, chunk_rows)
    except (OSError, ValueError, pd.errors.ParserError) as err:
        text = " ".join(str(err).split())
        raise NetworkSpecificationError(
            f"posterior table '{path}' is not readable: {text}") from err
    raise NetworkSpecificationError(
        f"posterior table '{path}': unknown format {suffix or '(no suffix)'!r}; expected a "
        f".parquet or .csv file written by prognosis query --log --out"
    )


def _csv_chunks(path: Path, chunk_rows: int) -> Iterator[pd.DataFrame]:
    with pd.read_csv(path, chunksize=chunk_rows) as reader:
        yield from reader


def _reduce(frame: pd.DataFrame, keys: list[str]) -> pd.DataFrame:
    """Fold partial aggregates that share a key (unit and component) into one row each."""
    best = frame.sort_values(["probability", "row"], ascending=[False, True], kind="stable")
    best = best.drop_duplicates(keys)[[*keys, "probability", "row", "time_of_max"]]
    last = frame.sort_values(["latest_order", "latest_row"], ascending=False, kind="stable")
    last = last.drop_duplicates(keys)[[*keys, "latest_order", "latest_row",
                                       "latest_probability", "latest_time"]]
    counts = frame.groupby(keys, sort=False, dropna=False)[["windows_above", "windows"]].sum()
    return best.merge(last, on=keys).merge(counts.reset_index(), on=keys)


def _chunk_aggregate(chunk: pd.DataFrame, offset: int, units: list[str], time: str | None,
                     components: list[str], threshold: float) -> pd.DataFrame:
    n = len(chunk)
    rows = np.arange(offset, offset + n)
    if time is None:
        order = rows.astype(float)
    elif pd.api.types.is_datetime64_any_dtype(chunk[time]):
        order = chunk[time].astype("int64").to_numpy(dtype=float)
    else:
        order = pd.to_numeric(chunk[time], errors="coerce").to_numpy(dtype=float)
    parts = []
    for c in components:
        p = pd.to_numeric(chunk[c], errors="coerce").to_numpy(dtype=float)
        part = {u: chunk[u].to_numpy() for u in units}
        part |= {"component": np.full(n, c, dtype=object), "probability": p, "row": rows,
                 "time_of_max": chunk[time].to_numpy() if time else rows,
                 "latest_order": order, "latest_row": rows, "latest_probability": p,
                 "latest_time": chunk[time].to_numpy() if time else rows,
                 "windows_above": (p > threshold).astype(np.int64),
                 "windows": np.ones(n, dtype=np.int64)}
        parts.append(pd.DataFrame(part))
    return _reduce(pd.concat(parts, ignore_index=True), [*units, "component"])


def maintenance_list(
    posteriors: pd.DataFrame | str | os.PathLike[str],
    *,
    id_columns: Sequence[str] | None = None,
    components: Sequence[str] | None = None,
    threshold: float = 0.5,
    network: PrognosisNetwork | None = None,
    log: str | os.PathLike[str] | None = None,
    log_id_columns: Sequence[str] | None = None,
    engine: Engine = "pyagrum-ss",
    paths_for: int = 20,
    chunk_rows: int = 100_000,
) -> pd.DataFrame:
    """Rank the (unit, component) pairs of a fleet log by what to inspect first.

    Parameters
    ----------
    posteriors : pandas.DataFrame or path-like
        The posterior table (``.parquet`` or ``.csv``), read chunk by chunk.
    id_columns : sequence of str, optional
        Its id columns (default: those of :data:`prognosis.fleet.FLEET_ID_COLUMNS`
        present).  Those in :data:`TIME_COLUMNS` order the windows; the others name the
        unit (train, drive, ...).
    components : sequence of str, optional
        Posterior columns to rank (default: the network's components present, or every
        column that is not an id column).
    threshold : float, optional
        A window counts in ``windows_above`` when its posterior exceeds this.
    network : PrognosisNetwork, optional
        With ``log``: give the top entries the most probable propagation path.
    log : path-like, optional
        The alarm log the posteriors were computed from (same rows, same order).
    log_id_columns : sequence of str, optional
        The log's id columns, as given to ``query --id-columns``.
    engine : {"pyagrum", "pyagrum-ss", "pgmpy"}, optional
        Inference engine of the paths.
    paths_for : int, optional
        Number of top entries that get a path (a query each).
    chunk_rows : int, optional
        Rows per chunk.

    Returns
    -------
    pandas.DataFrame
        One row per (unit, component): ``rank`` (1 first), the unit columns,
        ``component``, ``probability`` (maximum), ``windows_above``, ``windows``,
        ``latest_probability``, ``time_of_max`` and ``latest_time`` (or row numbers
        without a time column), ``row`` (the row of the maximum), and with a network and a
        log ``path`` and ``path_probability``.

    Raises
    ------
    NetworkSpecificationError
        If the table or log cannot be read, a column named is absent, the threshold is not
        in [0, 1], or the log does not match the table row for row.

    Examples
    --------
    >>> import pandas as pd
    >>> post = pd.DataFrame({"train": ["A", "A", "B"], "t": [0, 1, 0],
    ...                      "stator": [0.1, 0.7, 0.6], "rotor": [0.2, 0.1, 0.05]})
    >>> maintenance_list(post)[["rank", "train", "component", "probability",
    ...                         "windows_above", "latest_probability"]]
       rank train component  probability  windows_above  latest_probability
    0     1     A    stator         0.70              1                0.70
    1     2     B    stator         0.60              1                0.60
    2     3     A     rotor         0.20              0                0.10
    3     4     B     rotor         0.05              0                0.05

    References
    ----------
    .. [1] Jardine, A. K. S., Lin, D. and Banjevic, D., "A review on machinery diagnostics
       and prognostics implementing condition-based maintenance", *Mechanical Systems and
       Signal Processing* 20(7), 2006.
    """
    if not 0.0 <= threshold <= 1.0:
        raise NetworkSpecificationError(f"threshold {threshold}: expected a number in [0, 1]")
    columns, chunks = _chunks(posteriors, chunk_rows)
    if id_columns is None:
        ids = [c for c in columns if c in FLEET_ID_COLUMNS]
    else:
        ids = list(id_columns)
        for c in ids:
            if c not in columns:
                raise NetworkSpecificationError(
                    f"posterior table: id column {c!r} is not one of its columns {columns}")
    if components is None:
        pool = [c for c in columns if c not in ids]
        chosen = ([c for c in network.components if c in pool]
                  if network is not None and network.has_layers else pool)
    else:
        chosen = list(components)
    for c in chosen:
        if c not in columns:
            raise NetworkSpecificationError(
                f"posterior table: component column {c!r} is absent; expected one of "
                f"{[x for x in columns if x not in ids]}")
    units = [c for c in ids if c not in TIME_COLUMNS]
    time = next((c for c in ids if c in TIME_COLUMNS), None)
    keys = [*units, "component"]
    running: pd.DataFrame | None = None
    offset = 0
    for chunk in chunks:
        if not len(chunk):
            continue
        part = _chunk_aggregate(chunk, offset, units, time, chosen, threshold)
        running = part if running is None else _reduce(pd.concat([running, part]), keys)
        offset += len(chunk)
    out_columns = ["rank", *units, "component", "probability", "windows_above", "windows",
                   "latest_probability", "time_of_max", "latest_time", "row"]
    if running is None:
        return pd.DataFrame(columns=out_columns)
    rank_by = [*_KEYS, *keys]
    table = running.sort_values(rank_by, ascending=[False, False, False, *[True] * len(keys)],
                                kind="stable").reset_index(drop=True)
    table.insert(0, "rank", np.arange(1, len(table) + 1))
    table = table[out_columns]
    if network is not None and log is not None:
        table = _with_paths(table, network, log, log_id_columns, units, engine, paths_for)
    return table


def _log_rows(net: PrognosisNetwork, log: str | os.PathLike[str],
              id_columns: Sequence[str] | None, wanted: set[int]) -> dict[int, tuple[Any, dict]]:
    """The id values and hard evidence of some rows of an alarm log."""
    layout = alarm_log_layout(net, log, id_columns=id_columns)
    found: dict[int, tuple[Any, dict]] = {}
    for chunk in iter_log_chunks(net, layout):
        n = chunk.codes.shape[0]
        for row in sorted(r for r in wanted if chunk.offset <= r < chunk.offset + n):
            codes = chunk.codes[row - chunk.offset].tolist()
            ids = {c: chunk.ids.column(c)[row - chunk.offset].as_py() for c in layout.id_columns}
            hard = {node: net.states[node][k]
                    for node, k in zip(layout.nodes, codes, strict=True) if k >= 0}
            found[row] = (ids, hard)
        if len(found) == len(wanted):
            break
    return found


def _with_paths(table: pd.DataFrame, net: PrognosisNetwork, log: str | os.PathLike[str],
                log_id_columns: Sequence[str] | None, units: list[str], engine: Engine,
                paths_for: int) -> pd.DataFrame:
    top = table.head(max(paths_for, 0))
    rows = _log_rows(net, log, log_id_columns, set(top["row"].tolist()))
    paths: list[str] = []
    scores: list[float] = []
    cache: dict[tuple, pd.DataFrame] = {}
    for entry in top.itertuples(index=False):
        row = int(entry.row)
        if row not in rows:
            raise NetworkSpecificationError(
                f"alarm log '{log}' has no row {row}; expected the log the posterior table "
                f"was computed from (same rows, same order)")
        ids, hard = rows[row]
        for u in units:
            if u in ids and str(ids[u]) != str(getattr(entry, u)):
                raise NetworkSpecificationError(
                    f"alarm log '{log}', row {row}, column {u!r}: {ids[u]!r} where the "
                    f"posterior table has {getattr(entry, u)!r}; expected the log the table "
                    f"was computed from (same rows, same order)")
        key = tuple(sorted(hard.items()))
        if key not in cache:
            cache[key] = propagation_paths(net, hard, top=None, engine=engine,
                                           prefer_variables=True)
        ranked = cache[key]
        mine = ranked[ranked["component"] == entry.component]
        paths.append(str(mine["path"].iloc[0]) if len(mine) else "")
        scores.append(float(mine["probability"].iloc[0]) if len(mine) else float("nan"))
    table = table.copy()
    table["path"] = paths + [""] * (len(table) - len(paths))
    table["path_probability"] = scores + [float("nan")] * (len(table) - len(scores))
    return table


def write_maintenance_report(
    table: pd.DataFrame, out: str | os.PathLike[str], *, title: str = "Fleet maintenance list",
    html_rows: int = 200, note: str = "", threshold: float = 0.5,
) -> tuple[Path, Path]:
    """Write a maintenance list as ``maintenance.csv`` and ``index.html`` in a folder.

    Parameters
    ----------
    table : pandas.DataFrame
        The list (:func:`maintenance_list`).
    out : path-like
        The folder (created if needed).
    title : str, optional
        Page title.
    html_rows : int, optional
        Rows shown in the page (the CSV holds them all).
    note : str, optional
        A sentence under the title (the source of the list).
    threshold : float, optional
        Probabilities above this are highlighted in the page.

    Returns
    -------
    tuple of pathlib.Path
        ``(csv, html)``.

    Raises
    ------
    NetworkSpecificationError
        If the folder cannot be created or written.

    Examples
    --------
    >>> import tempfile
    >>> import pandas as pd
    >>> t = pd.DataFrame({"rank": [1], "train": ["A"], "component": ["stator"],
    ...                   "probability": [0.7]})
    >>> csv, page = write_maintenance_report(t, tempfile.mkdtemp())
    >>> csv.name, page.name
    ('maintenance.csv', 'index.html')

    References
    ----------
    .. [1] WHATWG, *HTML Living Standard*, section 4.9 (tabular data),
       https://html.spec.whatwg.org/multipage/tables.html.
    """
    from bg_core.fileio import atomic_write_text

    folder = Path(out)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        csv = folder / "maintenance.csv"
        atomic_write_text(csv, table.to_csv(index=False))
        page = folder / "index.html"
        atomic_write_text(page, _html(table, title, html_rows, note, threshold))
    except OSError as err:
        raise NetworkSpecificationError(
            f"report folder '{folder}': cannot write it ({err.strerror or err})") from err
    return csv, page


def _cell(value: Any) -> str:
    if isinstance(value, float | np.floating):
        return "" if np.isnan(value) else f"{value:.4f}"
    return html.escape(str(value))


def _html(table: pd.DataFrame, title: str, html_rows: int, note: str,
          threshold: float) -> str:
    shown = table.head(html_rows)
    head = "".join(f"<th scope=\"col\">{html.escape(str(c))}</th>" for c in shown.columns)
    body = []
    for record in shown.itertuples(index=False):
        cells = []
        for c, v in zip(shown.columns, record, strict=True):
            cls = ' class="num"' if isinstance(v, int | float | np.number) else ""
            hot = ' class="num hot"' if c == "probability" and float(v) > threshold else cls
            cells.append(f"<td{hot}>{_cell(v)}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    more = (f"<p>{len(table) - len(shown)} further rows in maintenance.csv.</p>"
            if len(table) > len(shown) else "")
    return f"""<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>{html.escape(title)}</title>
<style>
body {{ font-family: system-ui, sans-serif; margin: 2em; color: #222; }}
table {{ border-collapse: collapse; font-size: 0.9em; }}
th, td {{ border: 1px solid #ccc; padding: 0.3em 0.6em; }}
th {{ background: #f0f0f0; position: sticky; top: 0; }}
td.num {{ text-align: right; font-variant-numeric: tabular-nums; }}
td.hot {{ background: #fde2e2; font-weight: bold; }}
tr:nth-child(even) td {{ background-color: #fafafa; }}
</style>
</head>
<body>
<h1>{html.escape(title)}</h1>
<p>{html.escape(note)}</p>
<p>Ranked by the maximum posterior P(faulty | alarms) of each unit and component over the
log, then by the number of windows above the threshold, then by the latest posterior.</p>
<table>
<thead><tr>{head}</tr></thead>
<tbody>
{chr(10).join(body)}
</tbody>
</table>
{more}
</body>
</html>
"""
