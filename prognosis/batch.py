"""Component posteriors for every row of an alarm log, each distinct evidence pattern once.

:func:`diagnose_batch` is re-exported by :mod:`prognosis.inference`.
"""

from __future__ import annotations

import logging
import math
import os
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
import pandas as pd

from prognosis import engines
from prognosis.evidence import Engine, check_engine, check_targets
from prognosis.exceptions import InferenceError, NetworkSpecificationError
from prognosis.network_model import PrognosisNetwork

__all__ = ["diagnose_batch", "cell_text", "posterior_columns"]

logger = logging.getLogger("prognosis.inference")

def diagnose_batch(
    net: PrognosisNetwork,
    alarm_log: pd.DataFrame | str | os.PathLike[str],
    *,
    engine: Engine = "pyagrum-ss",
    id_columns: Sequence[str] = ("time", "train"),
    targets: Iterable[str] | None = None,
) -> pd.DataFrame:
    """Component posteriors for every row of an alarm log.

    Each row's evidence is its node columns (a residual's 0/1 flag, or any node's
    state); an empty cell (NaN) leaves that node unobserved.  Each distinct evidence
    pattern is computed once, so a long log of repeated patterns costs a few queries.

    Parameters
    ----------
    net : PrognosisNetwork
        The network.
    alarm_log : pandas.DataFrame or path-like
        The log, or a CSV file holding it.  Columns: the ``id_columns`` present (carried
        through unchanged) and one column per observed node.
    engine : {"pyagrum", "pyagrum-ss", "pgmpy"}, optional
        Inference engine.
    id_columns : sequence of str, optional
        Columns that identify a row rather than observe a node.
    targets : iterable of str, optional
        Nodes to report (default: the components, or every node not observed in the log
        when the network has no layers).

    Returns
    -------
    pandas.DataFrame
        Same index and row order as the log: the id columns present, then for each
        target node and each of its states other than the nominal one a column holding
        the posterior probability of that state.  The column is named after the node when
        the node has exactly one such state (a binary component: ``P(faulty | e)``),
        ``"<node>=<state>"`` otherwise.

    Raises
    ------
    NetworkSpecificationError
        If the file is missing or unreadable, a column is neither an id column nor a
        node, a cell is not a state of its node, or a target is unknown.
    InferenceError
        If a row's evidence has probability zero (the message names the first such row).

    Examples
    --------
    >>> import pandas as pd
    >>> from prognosis.network import _demo_network
    >>> log = pd.DataFrame({"time": [0.0, 1.0, 2.0], "train": ["T1"] * 3, "R1": [0, 1, 1]})
    >>> diagnose_batch(_demo_network(), log).round(6)
       time train    stator
    0   0.0    T1  0.001062
    1   1.0    T1  0.153846
    2   2.0    T1  0.153846

    References
    ----------
    .. [1] Madsen, A. L. and Jensen, F. V., "Lazy propagation: a junction tree inference
       algorithm based on lazy evaluation", *Artificial Intelligence* 113, 1999.
    """
    check_engine(engine)
    log = _read_log(alarm_log)
    ids = [c for c in log.columns if c in set(id_columns)]
    observed = [c for c in log.columns if c not in set(id_columns)]
    for column in observed:
        if column not in net.states:
            raise NetworkSpecificationError(
                f"alarm log column {column!r} is not a node of the network; expected a node "
                f"name or one of the id columns {tuple(id_columns)}"
            )
    observed = [n for n in net.nodes if n in set(observed)]
    if targets is None:
        chosen = (
            list(net.components)
            if (net.has_layers and net.components)
            else [n for n in net.nodes if n not in set(observed)]
        )
    else:
        chosen = check_targets(net, targets, {})

    patterns: dict[tuple[str | None, ...], list[int]] = {}
    cells = {c: _log_cells(net, log, c) for c in observed}
    for position in range(len(log)):
        key = tuple(cells[c][position] for c in observed)
        patterns.setdefault(key, []).append(position)

    columns = posterior_columns(net, chosen)
    out = np.empty((len(log), len(columns)), dtype=float)
    for key, positions in patterns.items():
        hard = {c: s for c, s in zip(observed, key, strict=True) if s is not None}
        try:
            marginals, _ = engines.marginals(net, engine, hard, {}, chosen)
        except InferenceError as err:
            label = _plain(log.index[positions[0]])
            raise InferenceError(
                f"alarm log row {label!r}: evidence {hard} has probability zero under the network"
            ) from err
        row = [float(marginals[node][net.states[node].index(state)]) for _, node, state in columns]
        out[positions, :] = row
    logger.debug("diagnose_batch: %d rows, %d distinct patterns", len(log), len(patterns))
    result = log.loc[:, ids].copy()
    for j, (name, _, _) in enumerate(columns):
        result[name] = out[:, j]
    return result


def _read_log(alarm_log: pd.DataFrame | str | os.PathLike[str]) -> pd.DataFrame:
    if isinstance(alarm_log, pd.DataFrame):
        return alarm_log
    path = os.fspath(alarm_log)
    if not os.path.isfile(path):
        raise NetworkSpecificationError(f"alarm log file '{path}' does not exist")
    try:
        return pd.read_csv(path)
    except (OSError, ValueError, pd.errors.ParserError) as err:
        text = " ".join(str(err).split())
        raise NetworkSpecificationError(
            f"alarm log file '{path}' is not a readable CSV file: {text}"
        ) from err


def _plain(value: Any) -> Any:
    """A numpy scalar as the Python value (so that messages print 11, not np.int64(11))."""
    return value.item() if isinstance(value, np.generic) else value


def cell_text(value: Any) -> str | None:
    """The state name an alarm-log cell stands for (``None`` for an empty cell).

    A float holding an integer is read as that integer (a CSV column with empty cells is
    read as float), a boolean by its Python name, anything else as its text; ``None``,
    NaN and ``pandas.NA`` (a nullable integer column read from Parquet) are empty.

    Parameters
    ----------
    value : object
        A cell: a Python or numpy scalar, ``None``, NaN or ``pandas.NA``.

    Returns
    -------
    str or None
        The text to look up among the node's states, or ``None`` (node unobserved).

    Examples
    --------
    >>> cell_text(1.0), cell_text(0), cell_text(float("nan")), cell_text("high")
    ('1', '0', None, 'high')

    References
    ----------
    .. [1] Koller, D. and Friedman, N., *Probabilistic Graphical Models*, MIT Press, 2009,
       section 3.2 (evidence as an assignment to observed variables).
    """
    if value is None or value is pd.NA or (
        isinstance(value, float | np.floating) and math.isnan(value)
    ):
        return None
    if isinstance(value, float | np.floating) and float(value).is_integer():
        return str(int(value))
    if isinstance(value, bool | np.bool_):
        return repr(bool(value))
    return str(_plain(value))


def _log_cells(net: PrognosisNetwork, log: pd.DataFrame, column: str) -> list[str | None]:
    states = net.states[column]
    cells: list[str | None] = []
    for label, value in zip(log.index, log[column].tolist(), strict=True):
        text = cell_text(value)
        if text is None:
            cells.append(None)
            continue
        if text not in states:
            raise NetworkSpecificationError(
                f"alarm log row {_plain(label)!r}, column '{column}': unknown state "
                f"{_plain(value)!r}; "
                f"expected one of {states}"
            )
        cells.append(text)
    return cells


def posterior_columns(
    net: PrognosisNetwork, targets: Sequence[str]
) -> list[tuple[str, str, str]]:
    """The posterior columns :func:`diagnose_batch` reports for ``targets``.

    Parameters
    ----------
    net : PrognosisNetwork
        The network.
    targets : sequence of str
        Target nodes, in report order.

    Returns
    -------
    list of tuple
        ``(column name, node, state)`` for each target and each of its states other than
        the nominal one: the column is the node's name when it has one such state,
        ``"<node>=<state>"`` otherwise.

    Examples
    --------
    >>> from prognosis.network import _demo_network
    >>> posterior_columns(_demo_network(), ["stator"])
    [('stator', 'stator', 'faulty')]

    References
    ----------
    .. [1] Koller, D. and Friedman, N., *Probabilistic Graphical Models*, MIT Press, 2009,
       section 2.1 (marginal distributions).
    """
    columns: list[tuple[str, str, str]] = []
    for node in targets:
        nominal = net.nominal_state(node)
        reported = [s for s in net.states[node] if s != nominal]
        for state in reported:
            name = node if len(reported) == 1 else f"{node}={state}"
            columns.append((name, node, state))
    return columns
