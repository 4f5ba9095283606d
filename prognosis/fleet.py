"""Posteriors of a fleet alarm log streamed chunk by chunk: bounded memory, each pattern once.

A fleet log (one row per evaluation window of a train's drive: id columns such as train,
drive and timestamp, then one 0/1 column per residual) can hold millions of rows.
:func:`diagnose_log_file` reads it in chunks (Parquet row batches or CSV chunks), answers
each distinct alarm pattern once over the whole log, and writes the posterior table chunk
by chunk to a temporary file renamed onto the output at the end, so that memory stays flat
in the number of rows.  The result equals :func:`prognosis.batch.diagnose_batch` on the
whole log read into memory.
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Generator, Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from prognosis import engines
from prognosis.batch import cell_text, posterior_columns
from prognosis.evidence import Engine, check_engine, check_targets
from prognosis.exceptions import InferenceError, NetworkSpecificationError
from prognosis.network_model import PrognosisNetwork

__all__ = [
    "FLEET_ID_COLUMNS",
    "AlarmLogLayout",
    "LogChunk",
    "FleetBatchResult",
    "alarm_log_layout",
    "iter_log_chunks",
    "diagnose_log_file",
]

#: Columns recognised as row identifiers (not node observations) when none are named.
FLEET_ID_COLUMNS: tuple[str, ...] = (
    "train", "train_id", "drive", "drive_id", "unit", "car", "vehicle",
    "timestamp", "time", "t", "scenario_id",
)

_SUFFIXES = ("_alarm", ":alarm")


@dataclass(frozen=True, slots=True)
class AlarmLogLayout:
    """Which columns of an alarm log identify a row and which observe which node.

    Attributes
    ----------
    path : pathlib.Path
        The log file.
    kind : {"parquet", "csv"}
        Its format.
    id_columns : tuple of str
        Columns carried through unchanged, in file order.
    sources : tuple of str
        The column read for each observed node (a node's own column, or its
        ``<node>_alarm`` column in the output of ``prognosis residuals``).
    nodes : tuple of str
        The observed nodes, in network order, matching ``sources``.
    rows : int or None
        Number of data rows (Parquet metadata), ``None`` for CSV.

    References
    ----------
    .. [1] Apache Parquet format specification, https://parquet.apache.org/docs/.
    """

    path: Path
    kind: str
    id_columns: tuple[str, ...]
    sources: tuple[str, ...]
    nodes: tuple[str, ...]
    rows: int | None


@dataclass(frozen=True, slots=True)
class LogChunk:
    """Consecutive rows of an alarm log, with each observed cell coded as a state index.

    Attributes
    ----------
    offset : int
        Row number (from 0, data rows only) of the chunk's first row in the file.
    ids : pyarrow.Table
        The id columns of these rows.
    codes : numpy.ndarray
        ``(rows, len(layout.nodes))`` int8, read-only: the index of the cell's state among
        the node's states, -1 for an empty cell (node unobserved).

    References
    ----------
    .. [1] Apache Arrow columnar format, https://arrow.apache.org/docs/format/Columnar.html.
    """

    offset: int
    ids: Any
    codes: np.ndarray


@dataclass(frozen=True, slots=True)
class FleetBatchResult:
    """Summary of a streamed batch diagnosis.

    Attributes
    ----------
    path : pathlib.Path
        The posterior table written.
    rows : int
        Log rows answered.
    patterns : int
        Distinct evidence patterns computed (one query each).
    chunks : int
        Chunks read.
    id_columns : tuple of str
        Id columns carried through.
    columns : tuple of str
        Posterior columns written after the id columns.

    References
    ----------
    .. [1] Madsen, A. L. and Jensen, F. V., "Lazy propagation: a junction tree inference
       algorithm based on lazy evaluation", *Artificial Intelligence* 113, 1999.
    """

    path: Path
    rows: int
    patterns: int
    chunks: int
    id_columns: tuple[str, ...]
    columns: tuple[str, ...]


def _kind(path: Path) -> str:
    suffix = path.suffix.lower()
    if suffix == ".parquet":
        return "parquet"
    if suffix == ".csv":
        return "csv"
    raise NetworkSpecificationError(
        f"alarm log file '{path}': unknown format {suffix or '(no suffix)'!r}; expected a "
        f".csv or .parquet file"
    )


def _header(path: Path, kind: str) -> tuple[list[str], int | None]:
    try:
        if kind == "parquet":
            import pyarrow.parquet as pq

            meta = pq.ParquetFile(path)
            return list(meta.schema_arrow.names), int(meta.metadata.num_rows)
        return [str(c) for c in pd.read_csv(path, nrows=0).columns], None
    except (OSError, ValueError, pd.errors.ParserError) as err:
        text = " ".join(str(err).split())
        name = "CSV" if kind == "csv" else "Parquet"
        raise NetworkSpecificationError(
            f"alarm log file '{path}' is not a readable {name} file: {text}"
        ) from err


def alarm_log_layout(
    net: PrognosisNetwork,
    log: str | os.PathLike[str],
    *,
    id_columns: Sequence[str] | None = None,
) -> AlarmLogLayout:
    r"""Read an alarm log's header and sort its columns into id columns and observations.

    A column is an id column if it is named in ``id_columns`` (or, when that is ``None``,
    if it is one of :data:`FLEET_ID_COLUMNS` and not a node); a node's column observes that
    node.  The output of ``prognosis residuals --out`` is accepted as it is: a
    ``<node>_alarm`` column observes the node, and the raw residual column ``<node>`` and
    the ``<node>_invalid`` flag beside it are left out.

    Parameters
    ----------
    net : PrognosisNetwork
        The network.
    log : path-like
        A ``.parquet`` or ``.csv`` file.
    id_columns : sequence of str, optional
        The id columns, all of which must be in the log (default: the recognised ones
        present).

    Returns
    -------
    AlarmLogLayout
        The layout.

    Raises
    ------
    NetworkSpecificationError
        If the file is missing, not a readable CSV or Parquet file, a named id column is
        absent, or a column is neither an id column nor a node.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from prognosis.network import _demo_network
    >>> f = pathlib.Path(tempfile.mkdtemp()) / "log.csv"
    >>> _ = f.write_text("train,t,R1\nT1,0.0,0\n")
    >>> layout = alarm_log_layout(_demo_network(), f)
    >>> layout.id_columns, layout.nodes
    (('train', 't'), ('R1',))

    References
    ----------
    .. [1] Samantaray, A. K. and Ould Bouamama, B., *Model-based Process Supervision: A
       Bond Graph Approach*, Springer, 2008, chapter 5 (residuals and alarms).
    """
    path = Path(log)
    kind = _kind(path)
    if not path.is_file():
        raise NetworkSpecificationError(f"alarm log file '{path}' does not exist")
    columns, rows = _header(path, kind)
    nodes = set(net.nodes)
    if id_columns is not None:
        named = tuple(str(c) for c in id_columns)
        for c in named:
            if c not in columns:
                raise NetworkSpecificationError(
                    f"alarm log file '{path}': id column {c!r} is not a column of the log; "
                    f"expected one of {tuple(columns)}"
                )
        ids = tuple(c for c in columns if c in set(named))
    else:
        ids = tuple(c for c in columns if c in FLEET_ID_COLUMNS and c not in nodes)
    alias: dict[str, str] = {}
    for c in columns:
        for suffix in _SUFFIXES:
            if c.endswith(suffix) and c[: -len(suffix)] in nodes and c not in ids:
                alias[c] = c[: -len(suffix)]
    skipped: set[str] = set()
    if alias:
        skipped = {c for c in columns if c in set(alias.values())}
        skipped |= {c for c in columns
                    if c.endswith("_invalid") and c[: -len("_invalid")] in nodes}
    source: dict[str, str] = {}
    for c in columns:
        if c in ids or c in skipped:
            continue
        node = alias.get(c, c)
        if node not in nodes:
            raise NetworkSpecificationError(
                f"alarm log file '{path}', column {c!r}: not a node of the network; expected "
                f"a node name, <node>_alarm, or an id column ({', '.join(ids or FLEET_ID_COLUMNS)}"
                f"; name others with id_columns)"
            )
        source[node] = c
    ordered = tuple(n for n in net.nodes if n in source)
    return AlarmLogLayout(path, kind, ids, tuple(source[n] for n in ordered), ordered, rows)


def _raw_chunks(layout: AlarmLogLayout, chunk_rows: int
                ) -> Generator[tuple[Any, dict[str, Any]], None, None]:
    """(id table, {source column: values}) per chunk, in file order."""
    import pyarrow as pa

    wanted = list(layout.id_columns) + [c for c in layout.sources if c not in layout.id_columns]
    if layout.kind == "parquet":
        import pyarrow.parquet as pq

        for batch in pq.ParquetFile(layout.path).iter_batches(batch_size=chunk_rows,
                                                               columns=wanted):
            ids = pa.Table.from_batches([batch.select(list(layout.id_columns))]) \
                if layout.id_columns else pa.table({"__rows": pa.nulls(batch.num_rows)})
            values = {c: batch.column(c) for c in layout.sources}
            yield ids, values
        return
    with pd.read_csv(layout.path, usecols=wanted, chunksize=chunk_rows) as reader:
        yield from _csv_chunks(layout, reader)


def _csv_chunks(layout: AlarmLogLayout, reader: Any) -> Iterator[tuple[Any, dict[str, Any]]]:
    import pyarrow as pa

    schema = None
    for frame in reader:
        ids = pa.Table.from_pandas(frame[list(layout.id_columns)], preserve_index=False) \
            if layout.id_columns else pa.table({"__rows": pa.nulls(len(frame))})
        if schema is None:
            schema = ids.schema
        elif ids.schema != schema:
            ids = _cast_ids(layout, ids, schema)
        yield ids, {c: frame[c].to_numpy() for c in layout.sources}


def _cast_ids(layout: AlarmLogLayout, ids: Any, schema: Any) -> Any:
    import pyarrow as pa

    columns = []
    for field in schema:
        column = ids.column(field.name)
        try:
            columns.append(column.cast(field.type))
        except (pa.ArrowInvalid, pa.ArrowNotImplementedError):
            raise NetworkSpecificationError(
                f"alarm log file '{layout.path}', id column {field.name!r}: values of type "
                f"{column.type} after the first chunk, expected {field.type} as in the first "
                f"rows; write the log as Parquet with a fixed column type"
            ) from None
    return pa.table(columns, schema=schema)


def _numeric(values: Any) -> tuple[np.ndarray | None, np.ndarray | None]:
    """(small integers, missing mask) of an integer-like column.

    For an integer, boolean or integer-valued float column; (None, None) for any other.
    """
    import pyarrow as pa

    missing = None
    if isinstance(values, pa.Array):
        if not (pa.types.is_integer(values.type) or pa.types.is_boolean(values.type)):
            return _numeric(values.to_numpy(zero_copy_only=False))
        if values.null_count:
            missing = values.is_null().to_numpy(zero_copy_only=False)
            values = values.fill_null(False if pa.types.is_boolean(values.type) else 0)
        values = values.to_numpy(zero_copy_only=False)
    values = np.asarray(values)
    if values.dtype.kind == "f":
        nan = np.isnan(values)
        filled = np.where(nan, 0.0, values)
        if not np.array_equal(filled, np.round(filled)) or (
                len(filled) and np.abs(filled).max() > 2**31):
            return None, None
        return filled.astype(np.int64), (nan if nan.any() else None)
    if values.dtype.kind not in "iub":
        return None, None
    return values, missing


def _code_column(layout: AlarmLogLayout, net: PrognosisNetwork, node: str, values: Any,
                 offset: int) -> np.ndarray:
    states = net.states[node]
    ints, missing = _numeric(values)
    if ints is not None and len(ints):
        boolean = ints.dtype.kind == "b"
        ints = ints.view(np.int8) if boolean else ints
        seen = ints if missing is None else ints[~missing]
        lo = int(seen.min()) if len(seen) else 0
        hi = int(seen.max()) if len(seen) else 0
        if hi - lo < 4096:
            lookup = np.full(hi - lo + 1, -1, dtype=np.int8)
            for v in (np.flatnonzero(np.bincount((seen - lo).astype(np.intp))) + lo).tolist():
                text: str | None = repr(bool(v)) if boolean else str(v)
                if text not in states:
                    hit = (ints == v) if missing is None else ((ints == v) & ~missing)
                    row = offset + int(np.flatnonzero(hit)[0])
                    column = layout.sources[layout.nodes.index(node)]
                    shown = bool(v) if boolean else v
                    raise NetworkSpecificationError(
                        f"alarm log file '{layout.path}', row {row}, column {column!r}: "
                        f"unknown state {shown!r}; expected one of {states} or an empty cell"
                    )
                lookup[v - lo] = states.index(text)
            codes = lookup[np.clip(ints, lo, hi) - lo]
            if missing is not None:
                codes[missing] = -1
            return codes
    if not isinstance(values, np.ndarray):
        values = values.to_numpy(zero_copy_only=False)
    codes, uniques = pd.factorize(values, use_na_sentinel=True)
    states = net.states[node]
    lookup = np.empty(len(uniques) + 1, dtype=np.int8)
    lookup[-1] = -1
    for i, value in enumerate(np.asarray(uniques, dtype=object).tolist()):
        text = cell_text(value)
        if text is None:
            lookup[i] = -1
        elif text in states:
            lookup[i] = states.index(text)
        else:
            row = offset + int(np.flatnonzero(codes == i)[0])
            column = layout.sources[layout.nodes.index(node)]
            raise NetworkSpecificationError(
                f"alarm log file '{layout.path}', row {row}, column {column!r}: unknown state "
                f"{value!r}; expected one of {states} or an empty cell"
            )
    return lookup[codes]


def iter_log_chunks(
    net: PrognosisNetwork, layout: AlarmLogLayout, *, chunk_rows: int = 65_536
) -> Generator[LogChunk, None, None]:
    r"""Read an alarm log chunk by chunk, each observed cell coded as a state index.

    Parameters
    ----------
    net : PrognosisNetwork
        The network.
    layout : AlarmLogLayout
        The log's layout (:func:`alarm_log_layout`).
    chunk_rows : int, optional
        Rows per chunk (Parquet: at most; a batch never spans row groups).

    Yields
    ------
    LogChunk
        The chunks, in file order.

    Raises
    ------
    NetworkSpecificationError
        If a cell is not a state of its node (naming the file, row and column) or the file
        cannot be read.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from prognosis.network import _demo_network
    >>> f = pathlib.Path(tempfile.mkdtemp()) / "log.csv"
    >>> _ = f.write_text("t,R1\n0,0\n1,\n2,1\n")
    >>> net = _demo_network()
    >>> [c.codes.ravel().tolist() for c in iter_log_chunks(net, alarm_log_layout(net, f),
    ...                                                    chunk_rows=2)]
    [[0, -1], [1]]

    References
    ----------
    .. [1] Apache Arrow, "Reading and writing the Apache Parquet format",
       https://arrow.apache.org/docs/python/parquet.html.
    """
    if chunk_rows < 1:
        raise NetworkSpecificationError(f"chunk_rows {chunk_rows}: expected a positive number")
    raw = _raw_chunks(layout, chunk_rows)
    try:
        yield from _coded(net, layout, raw)
    finally:
        raw.close()


def _coded(net: PrognosisNetwork, layout: AlarmLogLayout,
           raw: Iterator[tuple[Any, dict[str, Any]]]) -> Iterator[LogChunk]:
    offset = 0
    while True:
        try:
            item = next(raw)
        except StopIteration:
            return
        except NetworkSpecificationError:
            raise
        except (OSError, ValueError, pd.errors.ParserError) as err:
            text = " ".join(str(err).split())
            raise NetworkSpecificationError(
                f"alarm log file '{layout.path}', after row {offset}: cannot read the rest "
                f"({text})"
            ) from err
        ids, values = item
        n = ids.num_rows
        codes = np.empty((n, len(layout.nodes)), dtype=np.int8, order="F")
        for j, (node, column) in enumerate(zip(layout.nodes, layout.sources, strict=True)):
            codes[:, j] = _code_column(layout, net, node, values[column], offset)
        codes.flags.writeable = False
        yield LogChunk(offset, ids, codes)
        offset += n


def _pattern_groups(codes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(group of each row, first row of each group): rows with equal codes share a group."""
    n, k = codes.shape
    if k == 0:
        return np.zeros(n, dtype=np.int64), np.zeros(min(n, 1), dtype=np.int64)
    radix = int(codes.max(initial=0)) + 2
    groups = np.zeros(n, dtype=np.int64)
    size = 1
    for j in range(k):
        if size * radix >= 2**62:
            groups, uniques = pd.factorize(groups)
            groups = groups.astype(np.int64)
            size = max(len(uniques), 1)
        groups = groups * radix + (codes[:, j].astype(np.int64) + 1)
        size *= radix
    labels, _ = pd.factorize(groups)
    _, first = np.unique(labels, return_index=True)
    return labels.astype(np.int64), first


def diagnose_log_file(
    net: PrognosisNetwork,
    log: str | os.PathLike[str],
    out: str | os.PathLike[str],
    *,
    engine: Engine = "pyagrum-ss",
    id_columns: Sequence[str] | None = None,
    targets: Iterable[str] | None = None,
    chunk_rows: int = 65_536,
    progress: bool = False,
) -> FleetBatchResult:
    r"""Component posteriors for every row of an alarm log file, streamed to a file.

    The log is read ``chunk_rows`` rows at a time; each distinct evidence pattern is
    computed once over the whole log (kept across chunks: memory grows with the number of
    distinct patterns, not of rows); the table is written chunk by chunk to a temporary
    file beside ``out`` and renamed onto it at the end, so a failed run leaves ``out``
    untouched.  Row for row the table equals :func:`prognosis.batch.diagnose_batch` on the
    whole log (the id columns, then the posterior columns).

    Parameters
    ----------
    net : PrognosisNetwork
        The network.
    log : path-like
        The alarm log (``.parquet`` or ``.csv``), laid out as in :func:`alarm_log_layout`.
    out : path-like
        The posterior table (``.parquet`` or ``.csv``).
    engine : {"pyagrum", "pyagrum-ss", "pgmpy"}, optional
        Inference engine.
    id_columns : sequence of str, optional
        Id columns (default: those of :data:`FLEET_ID_COLUMNS` present).
    targets : iterable of str, optional
        Nodes to report (default: the components, or every node not observed in the log
        when the network has no layers).
    chunk_rows : int, optional
        Rows per chunk.
    progress : bool, optional
        Show a tqdm progress bar on stderr.

    Returns
    -------
    FleetBatchResult
        What was written.

    Raises
    ------
    NetworkSpecificationError
        If the log is missing or unreadable, a column or cell is invalid (the message
        names the file, row and column), a target is unknown, or ``out`` has another
        suffix than .csv or .parquet.
    InferenceError
        If a row's evidence has probability zero (the message names the first such row).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from prognosis.network import _demo_network
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> _ = (d / "log.csv").write_text("train,t,R1\nT1,0,0\nT1,1,1\nT2,1,1\n")
    >>> r = diagnose_log_file(_demo_network(), d / "log.csv", d / "post.csv")
    >>> r.rows, r.patterns, r.columns
    (3, 2, ('stator',))
    >>> print((d / "post.csv").read_text().strip())
    train,t,stator
    T1,0,0.0010621348911311736
    T1,1,0.15384615384615385
    T2,1,0.15384615384615385

    References
    ----------
    .. [1] Madsen, A. L. and Jensen, F. V., "Lazy propagation: a junction tree inference
       algorithm based on lazy evaluation", *Artificial Intelligence* 113, 1999.
    .. [2] Apache Arrow, "Reading and writing the Apache Parquet format",
       https://arrow.apache.org/docs/python/parquet.html.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq
    from tqdm import tqdm

    from bg_core.fileio import atomic_write

    check_engine(engine)
    target = Path(out)
    out_kind = target.suffix.lower()
    if out_kind not in (".csv", ".parquet"):
        raise NetworkSpecificationError(
            f"posterior table '{target}': expected a file ending in .csv or .parquet"
        )
    layout = alarm_log_layout(net, log, id_columns=id_columns)
    observed = set(layout.nodes)
    if targets is None:
        chosen = (list(net.components) if (net.has_layers and net.components)
                  else [n for n in net.nodes if n not in observed])
    else:
        chosen = check_targets(net, targets, {})
    columns = posterior_columns(net, chosen)
    index = [(node, net.states[node].index(state)) for _, node, state in columns]
    names = [*layout.id_columns, *(name for name, _, _ in columns)]
    cache: dict[bytes, int] = {}
    table: list[np.ndarray] = []
    rows = chunks = 0
    bar = tqdm(total=layout.rows, unit="rows", unit_scale=True, file=sys.stderr,
               disable=not progress, desc="query --log")
    mode = "wb" if out_kind == ".parquet" else "w"
    try:
        with atomic_write(target, mode) as fh, contextlib.ExitStack() as stack:
            writer = None
            chunk_iter = iter_log_chunks(net, layout, chunk_rows=chunk_rows)
            stack.callback(chunk_iter.close)
            for chunk in chunk_iter:
                labels, first = _pattern_groups(chunk.codes)
                rowmap = np.empty(len(first), dtype=np.int64)
                for g, position in enumerate(first.tolist()):
                    pattern = chunk.codes[position]
                    key = pattern.tobytes()
                    if key not in cache:
                        hard = {n: net.states[n][int(c)]
                                for n, c in zip(layout.nodes, pattern.tolist(), strict=True)
                                if c >= 0}
                        try:
                            marginals, _ = engines.marginals(net, engine, hard, {}, chosen)
                        except InferenceError as err:
                            raise InferenceError(
                                f"alarm log file '{layout.path}', row {chunk.offset + position}"
                                f": evidence {hard} has probability zero under the network"
                            ) from err
                        cache[key] = len(table)
                        table.append(np.array([float(marginals[n][i]) for n, i in index]))
                    rowmap[g] = cache[key]
                known = np.asfortranarray(np.stack(table)) if table else \
                    np.empty((0, len(columns)), order="F")
                rowof = rowmap[labels]
                arrays = [chunk.ids.column(c) for c in layout.id_columns]
                arrays += [pa.array(known[:, j][rowof], type=pa.float64())
                           for j in range(len(columns))]
                ids = pa.table(arrays, names=names)
                if out_kind == ".parquet":
                    if writer is None:
                        writer = pq.ParquetWriter(fh, ids.schema)
                        stack.callback(writer.close)
                    writer.write_table(ids)
                else:
                    ids.to_pandas().to_csv(fh, header=chunks == 0, index=False)
                rows += ids.num_rows
                chunks += 1
                bar.update(ids.num_rows)
            if chunks == 0:
                empty = _empty_table(layout, columns)
                if out_kind == ".parquet":
                    writer = pq.ParquetWriter(fh, empty.schema)
                    stack.callback(writer.close)
                    writer.write_table(empty)
                else:
                    empty.to_pandas().to_csv(fh, index=False)
    except OSError as err:
        raise NetworkSpecificationError(
            f"posterior table '{target}': cannot write it ({err.strerror or err})"
        ) from err
    finally:
        bar.close()
    return FleetBatchResult(target, rows, len(table), chunks, layout.id_columns,
                            tuple(name for name, _, _ in columns))


def _empty_table(layout: AlarmLogLayout, columns: list[tuple[str, str, str]]) -> Any:
    import pyarrow as pa

    if layout.kind == "parquet":
        import pyarrow.parquet as pq

        schema = pq.ParquetFile(layout.path).schema_arrow
        fields = [schema.field(c) for c in layout.id_columns]
    else:
        frame = pd.read_csv(layout.path, usecols=list(layout.id_columns), nrows=0)
        fields = list(pa.Schema.from_pandas(frame, preserve_index=False))
    fields += [pa.field(name, pa.float64()) for name, _, _ in columns]
    return pa.schema(fields).empty_table()
