"""Residual monitoring of a sensor record: residuals, thresholds, alarms, isolation over time.

:func:`evaluate_record` evaluates the ARRs of a model on a recorded (or simulated)
sensor record, compares them with fixed thresholds or with adaptive thresholds from the
parameter tolerances, applies the persistence rule, and follows the isolation of the
alarm pattern over time; it returns a :class:`RecordResult`.
:func:`read_record` and :func:`read_thresholds` read the two input files and
:func:`write_record_frame` writes the residuals and alarms, in the form that
``prognosis query --log`` reads back.  ``prognosis residuals`` is these four calls.

References
----------
.. [1] Samantaray, A. K. and Ould Bouamama, B., *Model-based Process Supervision: A Bond
   Graph Approach*, Springer 2008, ch. 5 (residual evaluation, coherence vector).
.. [2] Djeziri, M. A., Merzouki, R., Ould Bouamama, B. and Dauphin-Tanguy, G., "Robust
   fault diagnosis by using bond graph approach", *IEEE/ASME Trans. Mechatronics* 12(6),
   2007 (adaptive thresholds from parameter uncertainties).
"""

from __future__ import annotations

import csv
import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from bg_core.exceptions import DataError
from bg_core.fileio import atomic_write

__all__ = [
    "RecordResult",
    "evaluate_record",
    "read_record",
    "read_thresholds",
    "write_record_frame",
]


@dataclass(frozen=True, eq=False)
class RecordResult:
    """What :func:`evaluate_record` found in a sensor record.

    Attributes
    ----------
    model : str
        Model name.
    samples : int
        Samples of the record (after any repair).
    residuals : tuple of str
        ARR names.
    threshold_method : {"fixed", "adaptive"}
        Where the thresholds came from.
    summary : Mapping[str, Mapping[str, object]]
        Per residual: ``max_abs``, ``threshold`` (the largest adaptive one),
        ``alarms`` (samples in alarm after the persistence rule), ``first_alarm``
        (time, or None).
    isolation : tuple of Mapping
        The alarm pattern over time: ``t_start``, ``t_end``, ``pattern``, ``status``,
        ``candidates`` per segment.
    notes : tuple of str
        What the residual evaluation reported (repairs, ...).
    ignored_columns : tuple of str
        Record columns that are no signal of the model.
    frame : pandas.DataFrame
        Time, residuals and one ``<ARR>_alarm`` column (0/1) per residual; where a
        residual sample is not finite its alarm is missing (``pd.NA``) and an
        ``<ARR>_invalid`` column says so.
    """

    model: str
    samples: int
    residuals: tuple[str, ...]
    threshold_method: str
    summary: Mapping[str, Mapping[str, Any]]
    isolation: tuple[Mapping[str, Any], ...]
    notes: tuple[str, ...]
    ignored_columns: tuple[str, ...]
    frame: pd.DataFrame = field(repr=False)

    @property
    def final(self) -> Mapping[str, Any] | None:
        """The isolation segment at the end of the record (None for an empty record).

        Returns
        -------
        Mapping or None
            The last item of :attr:`isolation`.
        """
        return self.isolation[-1] if self.isolation else None

    def summary_rows(self) -> list[dict[str, Any]]:
        """The summary as table rows, one per residual.

        Returns
        -------
        list of dict
            ``residual``, ``max_abs``, ``threshold``, ``alarms``, ``first_alarm``.
        """
        return [{"residual": n, **s} for n, s in self.summary.items()]

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready form (the ``--format json`` output of ``prognosis residuals``).

        Returns
        -------
        dict
            ``model``, ``samples``, ``residuals``, ``threshold_method``, ``summary``,
            ``isolation``, ``notes``, ``ignored_columns``.
        """
        return {"model": self.model, "samples": self.samples, "residuals": list(self.residuals),
                "threshold_method": self.threshold_method,
                "summary": {k: dict(v) for k, v in self.summary.items()},
                "isolation": [dict(s) for s in self.isolation], "notes": list(self.notes),
                "ignored_columns": list(self.ignored_columns)}


def read_record(path: str | os.PathLike[str], *, source: str | None = None) -> pd.DataFrame:
    """Read a sensor record: a ``.csv`` or ``.parquet`` file with a time column.

    Parameters
    ----------
    path : path-like
        The file.
    source : str, optional
        How messages name it (default ``"sensor record <path>"``; the CLI says
        ``"--data <path>"``).

    Returns
    -------
    pandas.DataFrame
        The record as read.

    Raises
    ------
    DataError
        If the file is missing, unreadable, or neither CSV nor Parquet.
    """
    p = Path(path)
    where = source or f"sensor record {path}"
    if not p.is_file():
        raise DataError(f"{where}: file not found")
    try:
        if p.suffix.lower() == ".parquet":
            return pd.read_parquet(p)
        if p.suffix.lower() == ".csv":
            return pd.read_csv(p)
    except (ValueError, OSError) as err:
        raise DataError(f"{where}: cannot read it ({err})") from None
    raise DataError(f"{where}: expected a .csv or .parquet file")


def read_thresholds(path: str | os.PathLike[str], *, source: str | None = None) -> dict[str, float]:
    r"""Read fixed thresholds: ``.json`` ``{ARR: value}`` or ``.csv`` ``name,threshold``.

    Parameters
    ----------
    path : path-like
        The file (a CSV may start with a ``name`` header row).
    source : str, optional
        How messages name it (default ``"thresholds file <path>"``).

    Returns
    -------
    dict of str to float
        ARR name to threshold.

    Raises
    ------
    DataError
        If the file is missing, malformed, of another type, or a threshold is not a
        number.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "thr.csv"
    >>> _ = p.write_text("name,threshold\nARR_j_a,0.1\n")
    >>> read_thresholds(p)
    {'ARR_j_a': 0.1}
    """
    p = Path(path)
    where = source or f"thresholds file {path}"
    if not p.is_file():
        raise DataError(f"{where}: file not found")
    text = p.read_text(encoding="utf-8")
    if p.suffix.lower() == ".json":
        try:
            doc = json.loads(text)
        except json.JSONDecodeError as err:
            raise DataError(f"{where}: malformed JSON ({err.msg}, line {err.lineno})") from None
        if not isinstance(doc, dict):
            raise DataError(f"{where}: expected an object {{ARR name: value}}")
        items = list(doc.items())
    elif p.suffix.lower() == ".csv":
        rows = list(csv.reader(text.splitlines()))
        if rows and rows[0] and rows[0][0].strip().lower() == "name":
            rows = rows[1:]
        items = [(r[0], r[1] if len(r) > 1 else "") for r in rows if r]
    else:
        raise DataError(f"{where}: expected a .json or .csv file")
    out: dict[str, float] = {}
    for k, v in items:
        try:
            out[str(k).strip()] = float(v)
        except (TypeError, ValueError):
            raise DataError(f"{where}: threshold of {k!r} is not a number ({v!r})") from None
    return out


def evaluate_record(
    model: Any,
    data: pd.DataFrame,
    *,
    thresholds: Mapping[str, float] | None = None,
    sensors: Sequence[str] | None = None,
    unknown_inputs: Sequence[str] = (),
    noise: float = 0.0,
    time: str = "t",
    window: int | None = None,
    persistence: int = 1,
    repair: bool = False,
    thresholds_source: str | None = None,
) -> RecordResult:
    """Evaluate a model's ARRs on a sensor record and follow the alarms over time.

    Parameters
    ----------
    model : bg_core.graph.BondGraph
        The model (its diagnostic sensors, or ``sensors``).
    data : pandas.DataFrame
        The record: a time column and one column per sensor and known input
        (:func:`read_record`).
    thresholds : Mapping[str, float], optional
        Fixed threshold per ARR (:func:`read_thresholds`); default: adaptive
        thresholds from the parameter tolerances plus ``noise``.
    sensors : sequence of str, optional
        The sensors to use (default: the model's diagnostic sensors).
    unknown_inputs : sequence of str
        Inputs the diagnoser does not know.
    noise : float
        Fixed margin added to adaptive thresholds.
    time : str
        Name of the time column.
    window : int, optional
        Savitzky-Golay window in samples (default of :mod:`bg_core.residuals`).
    persistence : int
        Consecutive samples above threshold before an alarm (at least 1).
    repair : bool
        Sort, de-duplicate, interpolate NaNs and resample instead of failing (every
        repair is listed in the notes).
    thresholds_source : str, optional
        How messages name the thresholds (default ``"thresholds"``).

    Returns
    -------
    RecordResult
        Summary per residual, isolation over time, and the residual/alarm frame.

    Raises
    ------
    DataError
        If ``persistence`` is below 1, a threshold names no ARR of the model, or the
        record cannot be evaluated.
    """
    from bg_core.arr import derive_arrs
    from bg_core.fsm import fault_signature_matrix
    from bg_core.residuals import (
        adaptive_thresholds,
        coherence,
        evaluate_residuals,
        isolation_over_time,
    )

    if isinstance(persistence, bool) or not isinstance(persistence, int) or persistence < 1:
        raise DataError(f"persistence {persistence!r}: expected an integer of at least 1")
    arrs = derive_arrs(model, sensors=None if sensors is None else list(sensors),
                       unknown_inputs=list(unknown_inputs))
    kw: dict[str, Any] = {"time": time, "window": window, "repair": repair}
    res = evaluate_residuals(arrs, data, **kw)
    thr: Any
    if thresholds is not None:
        thr = {str(k): float(v) for k, v in thresholds.items()}
        unknown = [k for k in thr if k not in res.names]
        if unknown:
            raise DataError(f"{thresholds_source or 'thresholds'}: {unknown[0]!r} is not an ARR "
                            f"of {model.name!r} (ARRs: {', '.join(res.names)})")
        method = "fixed"
    else:
        thr = adaptive_thresholds(arrs, data, noise=noise, **kw)
        method = "adaptive"
    coh = coherence(res, thr, persistence=persistence)
    first = coh.first_alarm()
    trace = isolation_over_time(coh, fault_signature_matrix(arrs))
    summary = {}
    for j, n in enumerate(res.names):
        summary[n] = {"max_abs": float(np.max(np.abs(res.values[:, j]))),
                      "threshold": (float(thr[n]) if method == "fixed"
                                    else float(np.max(thr.values[:, j]))),
                      "alarms": int(coh.values[:, j].sum()), "first_alarm": first[n]}
    frame = res.to_frame()
    # An invalid (non-finite) residual sample is a missing alarm value, never a 0; the
    # residual frame carries the <ARR>_invalid flags beside it.
    alarms = coh.to_frame()
    for n in res.names:
        frame[f"{n}_alarm"] = alarms[n].array
    frame.attrs = {}
    segments = tuple({"t_start": a, "t_end": b, "pattern": list(iso.pattern),
                      "status": iso.status, "candidates": list(iso.candidates)}
                     for a, b, iso in trace.segments)
    return RecordResult(model=str(model.name), samples=int(res.t.size),
                        residuals=tuple(res.names), threshold_method=method, summary=summary,
                        isolation=segments, notes=tuple(res.notes),
                        ignored_columns=tuple(res.ignored), frame=frame)


def write_record_frame(result: RecordResult, path: str | os.PathLike[str]) -> Path:
    """Write the residuals and alarms of a record, atomically, as CSV or Parquet.

    The file is what ``prognosis query --log`` reads: its ``<ARR>_alarm`` columns are
    the evidence.

    Parameters
    ----------
    result : RecordResult
        The evaluation.
    path : path-like
        ``.csv`` or ``.parquet`` (by suffix).

    Returns
    -------
    pathlib.Path
        The path written.

    Raises
    ------
    DataError
        If the suffix is neither.
    """
    out = Path(path)
    suffix = out.suffix.lower()
    if suffix not in (".csv", ".parquet"):
        raise DataError(f"{out}: expected a file ending in .csv or .parquet")
    if suffix == ".parquet":
        with atomic_write(out, "wb") as fh:
            result.frame.to_parquet(fh, index=False)
    else:
        with atomic_write(out, "w") as fh:
            result.frame.to_csv(fh, index=False)
    return out
