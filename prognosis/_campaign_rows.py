"""Campaign rows: the label, status and message columns every stored row starts with.

:data:`LABEL_COLUMNS` (re-exported by :mod:`prognosis.campaign`) describe a scenario in
a results row; :func:`label_table` and :func:`scenarios_frame` tabulate them, and
:func:`with_status` / :func:`failed_table` add the outcome of an evaluation.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

import pandas as pd
import pyarrow as pa

from prognosis._campaign_values import FaultInjection, FaultScenario

__all__ = [
    "STATUS_OK",
    "STATUS_FAILED",
    "LABEL_COLUMNS",
    "RESERVED_COLUMNS",
    "LABEL_TYPES",
    "scenarios_frame",
    "label_table",
    "one_line",
    "with_status",
    "failed_table",
]

STATUS_OK = "ok"
STATUS_FAILED = "failed"

#: Scenario label columns written in front of the evaluator's columns in every part.
LABEL_COLUMNS: tuple[str, ...] = (
    "scenario_id",
    "fault",
    "component",
    "kind",
    "target",
    "severity",
    "onset",
    "partner_fault",
    "partner_component",
    "partner_kind",
    "partner_target",
    "partner_severity",
    "operating_point",
    "load_factor",
    "profile",
    "monte_carlo",
    "seed",
)
#: Label columns an evaluator may not return (it returns ``scenario_id``).
RESERVED_COLUMNS = frozenset(LABEL_COLUMNS) - {"scenario_id"}
#: Arrow type of every label column.
LABEL_TYPES = {
    **dict.fromkeys(LABEL_COLUMNS, pa.string()),
    **dict.fromkeys(("scenario_id", "monte_carlo", "seed"), pa.int64()),
    **dict.fromkeys(("severity", "onset", "partner_severity", "load_factor"), pa.float64()),
}


def scenarios_frame(scenarios: Iterable[FaultScenario]) -> pd.DataFrame:
    """Tabulate scenario labels, one row per scenario.

    Parameters
    ----------
    scenarios : iterable of FaultScenario
        The scenarios (for example ``campaign.scenarios``).

    Returns
    -------
    pandas.DataFrame
        The :data:`LABEL_COLUMNS`, in scenario order, with the dtypes of the same
        columns in :attr:`CampaignResult.frame`; fault columns are missing for nominal
        scenarios, partner columns for single faults.

    Raises
    ------
    None

    Examples
    --------
    >>> from prognosis.campaign import FaultScenario, OperatingPoint
    >>> s = FaultScenario(4, (), {}, {}, OperatingPoint(), 0, 99)
    >>> frame = scenarios_frame([s])
    >>> int(frame.loc[0, "seed"]), bool(pd.isna(frame.loc[0, "fault"])), frame.loc[0, "profile"]
    (99, True, 'nominal')
    """
    return label_table(list(scenarios)).to_pandas()


def label_table(scenarios: Sequence[FaultScenario]) -> pa.Table:
    """The :data:`LABEL_COLUMNS` of scenarios as an Arrow table (types :data:`LABEL_TYPES`).

    Parameters
    ----------
    scenarios : sequence of FaultScenario
        The scenarios.

    Returns
    -------
    pyarrow.Table
        One row per scenario.
    """
    none = FaultInjection("", "", "", math.nan, math.nan)
    firsts = [s.faults[0] if s.faults else none for s in scenarios]
    seconds = [s.faults[1] if len(s.faults) > 1 else none for s in scenarios]

    def text(values: Iterable[str | None]) -> list[str | None]:
        return [v or None for v in values]

    columns = {
        "scenario_id": [s.id for s in scenarios],
        "fault": text(f.fault for f in firsts),
        "component": text(f.component for f in firsts),
        "kind": text(f.kind for f in firsts),
        "target": text(f.parameter or f.sensor for f in firsts),
        "severity": [f.severity for f in firsts],
        "onset": [f.onset for f in firsts],
        "partner_fault": text(f.fault for f in seconds),
        "partner_component": text(f.component for f in seconds),
        "partner_kind": text(f.kind for f in seconds),
        "partner_target": text(f.parameter or f.sensor for f in seconds),
        "partner_severity": [f.severity for f in seconds],
        "operating_point": [s.operating_point.name for s in scenarios],
        "load_factor": [float(s.operating_point.load_factor) for s in scenarios],
        "profile": [s.operating_point.profile for s in scenarios],
        "monte_carlo": [s.monte_carlo for s in scenarios],
        "seed": [s.seed for s in scenarios],
    }
    return pa.table(
        [pa.array(columns[name], type=LABEL_TYPES[name]) for name in LABEL_COLUMNS],
        names=list(LABEL_COLUMNS),
    )


def one_line(text: str) -> str:
    r"""``text`` with every run of whitespace (newlines too) as one space.

    Parameters
    ----------
    text : str
        Any text.

    Returns
    -------
    str
        One line.

    Examples
    --------
    >>> one_line("a\n  b")
    'a b'
    """
    return " ".join(str(text).split())


def with_status(
    labels: pa.Table, status: Sequence[str] | str, message: Sequence[str] | str
) -> pa.Table:
    """Label columns followed by ``status`` and ``message`` columns.

    Parameters
    ----------
    labels : pyarrow.Table
        From :func:`label_table`.
    status, message : str or sequence of str
        One value for every row, or one per row.

    Returns
    -------
    pyarrow.Table
        The labels with the two columns appended.
    """
    n = labels.num_rows
    status = [status] * n if isinstance(status, str) else list(status)
    message = [one_line(message)] * n if isinstance(message, str) else list(message)
    labels = labels.append_column("status", pa.array(status, type=pa.string()))
    return labels.append_column("message", pa.array(message, type=pa.string()))


def failed_table(scenarios: Sequence[FaultScenario], message: str) -> pa.Table:
    """The rows of a failed chunk: labels, status ``"failed"`` and ``message``.

    Parameters
    ----------
    scenarios : sequence of FaultScenario
        The chunk.
    message : str
        Why it failed (made one line).

    Returns
    -------
    pyarrow.Table
        One row per scenario.
    """
    return with_status(label_table(scenarios), STATUS_FAILED, message)
