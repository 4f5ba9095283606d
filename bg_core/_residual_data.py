"""Evaluation of ARRs on one record, with the checks and repairs of its data.

A record is a time column and named signals (a pandas DataFrame or a mapping).  Bad data
never give a silently wrong residual: see :func:`evaluate_residuals`.  The public names
are re-exported by :mod:`bg_core.residuals`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from bg_core._residual_evaluator import ResidualEvaluator, compile_residuals
from bg_core.arr import ARRSet
from bg_core.exceptions import DataError
from bg_core.fileio import readonly

__all__ = ["ResidualResult", "evaluate_residuals"]


@dataclass(frozen=True, eq=False)
class ResidualResult:
    """Residuals evaluated on one record.

    Parameters
    ----------
    model : str
        Model name.
    t : numpy.ndarray
        Sample times (read-only).
    names : tuple of str
        ARR names.
    values : numpy.ndarray
        Residuals, shape ``(n_samples, n_arrs)`` (read-only).
    scale : numpy.ndarray or None
        Sum of the absolute values of each ARR's terms, same shape (for a relative
        residual ``values/scale``), when asked for.
    input_sources : mapping of str to str
        Each known input: ``"data"`` or ``"model"``.
    ignored : tuple of str
        Columns of the record that no ARR uses.
    notes : tuple of str
        What was assumed or repaired (initial values, sorting, interpolation...).
    invalid : numpy.ndarray, optional
        Per sample and ARR, True where the residual is not a finite number (NaN or
        infinite: an overflow of the operators on extreme but finite data, or a
        singular expression), same shape as ``values`` (read-only).  Derived from
        ``values`` when not given.  Such a sample decides nothing: :func:`coherence`
        reports it as invalid, never as "no alarm".
    """

    model: str
    t: np.ndarray
    names: tuple[str, ...]
    values: np.ndarray
    scale: np.ndarray | None
    input_sources: Mapping[str, str]
    ignored: tuple[str, ...]
    notes: tuple[str, ...]
    invalid: np.ndarray | None = None

    def __post_init__(self) -> None:
        """Derive ``invalid`` from the values when it is not given."""
        flags = ~np.isfinite(self.values) if self.invalid is None else self.invalid
        object.__setattr__(self, "invalid", readonly(flags, dtype=bool,
                                                     copy=self.invalid is not None))

    def __getitem__(self, name: str) -> np.ndarray:
        """One residual by name.

        Parameters
        ----------
        name : str
            ARR name.

        Returns
        -------
        numpy.ndarray
            The residual over time.
        """
        return self.values[:, self.names.index(name)]

    def to_frame(self) -> Any:
        """The residuals as a pandas DataFrame (``t`` and one column per ARR).

        When some residual sample is invalid (not finite), one 0/1 column
        ``<ARR>_invalid`` per ARR follows the residuals (named like the ``<ARR>_alarm``
        columns of ``prognosis residuals --out``), 1 on the invalid samples.  A clean
        record has no such columns.

        Returns
        -------
        pandas.DataFrame
            With ``attrs["notes"]`` and ``attrs["model"]``.
        """
        import pandas as pd

        df = pd.DataFrame(self.values, columns=list(self.names))
        df.insert(0, "t", self.t)
        flags = self.invalid
        if flags is not None and flags.any():
            for j, name in enumerate(self.names):
                df[f"{name}_invalid"] = flags[:, j].astype(int)
        df.attrs["model"] = self.model
        df.attrs["notes"] = list(self.notes)
        return df


def _columns(data: Any) -> tuple[dict[str, np.ndarray], dict[str, str], list[str]]:
    """Columns of a DataFrame or mapping as float arrays, units from attrs, order."""
    units: dict[str, str] = {}
    if hasattr(data, "columns") and hasattr(data, "attrs"):
        units = dict(data.attrs.get("units", {}) or {})
        names = [str(c) for c in data.columns]
        raw = {str(c): data[c].to_numpy() for c in data.columns}
    elif isinstance(data, Mapping):
        names = [str(k) for k in data]
        raw = {str(k): np.asarray(v) for k, v in data.items()}
    else:
        raise DataError(f"data: expected a pandas DataFrame or a mapping of column name to "
                        f"array, found {type(data).__name__}")
    out = {}
    for k, v in raw.items():
        try:
            a = np.asarray(v, dtype=float)
        except (TypeError, ValueError):
            raise DataError(f"data: column {k!r} is not numeric (found {np.asarray(v).dtype})"
                            ) from None
        out[k] = a
    return out, units, names


def _norm_unit(u: str | None) -> str | None:
    return None if u is None else u.replace(" ", "").replace("**", "^")


def evaluate_residuals(
    arrs: ARRSet | ResidualEvaluator,
    data: Any,
    *,
    time: str = "t",
    params: Mapping[str, float] | None = None,
    initial: Mapping[str, float] | None = None,
    window: int | None = None,
    polyorder: int = 3,
    units: Mapping[str, str] | None = None,
    repair: bool = False,
    extra: str = "ignore",
    scale: bool = False,
) -> ResidualResult:
    """Evaluate every ARR on a record of sampled signals.

    Parameters
    ----------
    arrs : ARRSet or ResidualEvaluator
        The ARRs, or an evaluator compiled once with :func:`compile_residuals`.
    data : pandas.DataFrame or mapping of str to array
        A time column and one column per sensor (and optionally per known input).  Units
        may be given in ``data.attrs["units"]`` (as simulations write them) or ``units``.
    time : str
        Name of the time column.
    params : mapping of str to float, optional
        Parameter values other than the nominal ones.
    initial : mapping of str to float, optional
        Initial values of integrated states (by state name); 0 where not given (reported).
    window : int, optional
        Savitzky-Golay window in samples.
    polyorder : int
        Savitzky-Golay polynomial order.
    units : mapping of str to str, optional
        Units of the columns (override ``data.attrs``).
    repair : bool
        Repair bad time columns and NaNs instead of failing: sort by time, drop duplicate
        times (keeping the first), interpolate NaN values over time, and resample to a
        uniform grid when derivatives are needed.  Every repair is reported in ``notes``.
        Infinite values are never repaired.  (CLI: ``prognosis residuals --repair``.)
    extra : str
        ``"ignore"`` (default; reported in ``ignored``) or ``"error"`` for columns that no
        ARR uses.
    scale : bool
        Also compute each ARR's scale (sum of absolute term values).

    Returns
    -------
    ResidualResult
        Residuals over time, with what was assumed and repaired; samples where a
        residual is not finite although the data are (an overflow on extreme values)
        are flagged in ``invalid`` and named in ``notes``.

    Raises
    ------
    DataError
        On a missing time or signal column, a non-numeric column, NaN or infinite values,
        unsorted or duplicate times, non-uniform sampling where derivatives are needed, too
        few samples for the differentiator, a unit that differs from the model's, or an
        extra column with ``extra="error"``; each message names the column and the row.

    Examples
    --------
    >>> import numpy as np
    >>> from bg_core.examples import load_example
    >>> from bg_core.arr import derive_arrs
    >>> arrs = derive_arrs(load_example("dc_motor"))
    >>> t = np.linspace(0, 1, 101)
    >>> res = evaluate_residuals(arrs, {"t": t, "i_a": np.zeros(101), "w": np.zeros(101)})
    >>> res.names, res.input_sources["U"]
    (('ARR_j_a', 'ARR_j_m'), 'model')
    """
    ev = arrs if isinstance(arrs, ResidualEvaluator) else compile_residuals(arrs)
    if extra not in ("ignore", "error"):
        raise DataError(f"extra must be 'ignore' or 'error', found {extra!r}")
    cols, data_units, order = _columns(data)
    if units:
        data_units.update(units)
    notes: list[str] = []
    if time not in cols:
        raise DataError(f"data: no time column {time!r} (columns: {', '.join(order)})")
    t = cols[time]
    if t.ndim != 1:
        raise DataError(f"data: time column {time!r} must be one-dimensional")
    missing = [s for s in ev.sensors if s not in cols]
    if missing:
        raise DataError(
            f"data: missing column {missing[0]!r} (sensor of model {ev.model!r}"
            f"{', unit ' + ev.units[missing[0]] if missing[0] in ev.units else ''}); "
            f"the ARRs need {', '.join(ev.sensors)}")
    use = [*ev.sensors, *(u for u in ev.inputs if u in cols)]
    ignored = tuple(c for c in order if c != time and c not in use)
    if ignored and extra == "error":
        raise DataError(f"data: column {ignored[0]!r} is not a sensor or input the ARRs use "
                        f"(expected {', '.join((*ev.sensors, *ev.inputs))})")
    for c in use:
        want, got = _norm_unit(ev.units.get(c)), _norm_unit(data_units.get(c))
        if want and got and want != got:
            raise DataError(f"data: column {c!r} is in {data_units[c]!r} but the model "
                            f"measures it in {ev.units[c]!r}; convert the column first")
    if not data_units:
        notes.append("the record carries no units; units were not checked")
    sig = {c: cols[c] for c in use}
    for c, a in sig.items():
        if a.shape != t.shape:
            raise DataError(f"data: column {c!r} has {a.shape[0] if a.ndim else 0} values, "
                            f"the time column {t.shape[0]}")
    t, sig = _check_time(t, sig, time, repair, ev.derivatives, notes)
    for c, a in sig.items():
        bad = ~np.isfinite(a)
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            what = "NaN" if np.isnan(a[k]) else "infinite"
            if not repair or np.isinf(a[k]):
                raise DataError(
                    f"data: column {c!r} is {what} at row {k} (t = {t[k]:.6g}); fill or drop "
                    "the bad values first, or pass repair=True (CLI: --repair) to "
                    "interpolate NaNs")
            good = ~bad
            if good.sum() < 2:
                raise DataError(f"data: column {c!r} has fewer than 2 valid values")
            sig[c] = np.interp(t, t[good], a[good])
            notes.append(f"column {c!r}: {int(bad.sum())} NaN value(s) interpolated over time")
    w = window if window is not None else max(7, 2 * polyorder + 1)
    if ev.derivatives and t.size < w:
        raise DataError(f"data: {t.size} samples, but the differentiator needs at least "
                        f"{w} (the Savitzky-Golay window)")
    if ev.initial:
        given = set(initial or {})
        assumed = [x for x in ev.initial if x not in given and x[:-3] not in given]
        if assumed:
            notes.append(f"initial values assumed 0: {', '.join(assumed)}")
    sources = {u: ("data" if u in sig else "model") for u in ev.inputs}
    if any(v == "model" for v in sources.values()):
        notes.append("inputs computed from the model: "
                     + ", ".join(u for u, v in sources.items() if v == "model"))
    vals = ev(t, sig, params=params, initial=initial, window=window, polyorder=polyorder)
    sc = None
    if scale:
        sc = ev(t, sig, params=params, initial=initial, window=window, polyorder=polyorder,
                scale=True)
    values = readonly(np.ascontiguousarray(vals.T), copy=False)
    invalid = ~np.isfinite(values)
    for j, name in enumerate(ev.names):
        rows = np.flatnonzero(invalid[:, j])
        if rows.size:
            notes.append(f"{name}: {rows.size} sample(s) not finite (first at row {rows[0]}, "
                         f"t = {t[rows[0]]:.6g}), flagged invalid")
    return ResidualResult(ev.model, readonly(t), ev.names, values, None if sc is None
                          else readonly(np.ascontiguousarray(sc.T), copy=False), sources,
                          ignored, tuple(notes), readonly(invalid, copy=False))


def _check_time(t: np.ndarray, sig: dict[str, np.ndarray], name: str, repair: bool,
                uniform: bool, notes: list[str]) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    if t.size == 0:
        raise DataError(f"data: time column {name!r} is empty")
    bad = ~np.isfinite(t)
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        if not repair:
            raise DataError(f"data: time column {name!r} is not finite at row {k}; "
                            "drop that row, or pass repair=True (CLI: --repair)")
        keep = ~bad
        t = t[keep]
        sig = {c: a[keep] for c, a in sig.items()}
        notes.append(f"{int(bad.sum())} row(s) with a non-finite time dropped")
    d = np.diff(t)
    if np.any(d < 0):
        k = int(np.flatnonzero(d < 0)[0]) + 1
        if not repair:
            raise DataError(f"data: time column {name!r} is not sorted: row {k} "
                            f"(t = {t[k]:.6g}) comes after t = {t[k - 1]:.6g}; sort the "
                            "record, or pass repair=True (CLI: --repair)")
        idx = np.argsort(t, kind="stable")
        t = t[idx]
        sig = {c: a[idx] for c, a in sig.items()}
        notes.append("record sorted by time")
        d = np.diff(t)
    if np.any(d == 0):
        k = int(np.flatnonzero(d == 0)[0]) + 1
        if not repair:
            raise DataError(f"data: time column {name!r} has a duplicate time at row {k} "
                            f"(t = {t[k]:.6g}); drop duplicates, or pass repair=True "
                            "(CLI: --repair)")
        keep = np.concatenate([[True], d != 0])
        notes.append(f"{int((~keep).sum())} duplicate time(s) dropped (first kept)")
        t = t[keep]
        sig = {c: a[keep] for c, a in sig.items()}
        d = np.diff(t)
    if t.size < 2:
        raise DataError(f"data: time column {name!r} has fewer than 2 distinct samples")
    if uniform:
        step = float(np.median(d))
        # uniformity is judged relative to the step; time stamps carry a rounding error
        # of about one ulp of their magnitude (an epoch offset t = 1e9 + k*dt makes the
        # differences jitter by ~1e-7 s), which is allowed for
        ulp = float(np.spacing(max(abs(float(t[0])), abs(float(t[-1])))))
        if 4.0 * ulp > 1e-3 * step:
            raise DataError(
                f"data: time column {name!r}: values near t = {t[-1]:.6g} are resolved "
                f"only to {ulp:.3g} s, too coarse for the step of {step:.6g} s; subtract "
                "the start time from the time column first")
        dev = np.abs(d - step) > 1e-6 * step + 1e-12 + 4.0 * ulp
        if dev.any():
            k = int(np.flatnonzero(dev)[0]) + 1
            if not repair:
                raise DataError(
                    f"data: time column {name!r}: sampling is not uniform: the step before "
                    f"row {k} (t = {t[k]:.6g}) is {d[k - 1]:.6g} s, the median step "
                    f"{step:.6g} s (a gap or jitter); the differentiator needs uniform "
                    "sampling: resample, or pass repair=True (CLI: --repair)")
            grid = t[0] + step * np.arange(int(round((t[-1] - t[0]) / step)) + 1)
            grid = grid[grid <= t[-1] + 1e-9 * step]
            sig = {c: np.interp(grid, t, a) for c, a in sig.items()}
            notes.append(f"resampled to a uniform step of {step:.6g} s "
                         f"({t.size} -> {grid.size} samples, linear interpolation)")
            t = grid
    return t, sig
