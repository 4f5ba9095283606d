"""The coherence vector of evaluated residuals and fault isolation with the FSM.

The coherence vector is ``|r_j(t)| > threshold_j(t)``; isolation compares it with the
rows of the fault signature matrix (Samantaray and Ould Bouamama [1]_).  The public
names are re-exported by :mod:`bg_core.residuals`.

References
----------
.. [1] A. K. Samantaray, B. Ould Bouamama, *Model-based Process Supervision*, Springer
   2008, ch. 5 (coherence vector, isolation).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from bg_core._residual_data import ResidualResult
from bg_core._thresholds import AdaptiveThresholds, Thresholds
from bg_core.exceptions import DataError
from bg_core.fileio import readonly
from bg_core.fsm import FaultSignatureMatrix

__all__ = ["Coherence", "Isolation", "IsolationTrace", "coherence", "isolate",
           "isolation_over_time"]


@dataclass(frozen=True, eq=False)
class Coherence:
    """The coherence vector over time: which residuals exceed their thresholds.

    Parameters
    ----------
    t : numpy.ndarray
        Sample times.
    names : tuple of str
        ARR names.
    values : numpy.ndarray
        Booleans, shape ``(n_samples, n_arrs)`` (read-only): True where the residual is
        above its threshold; False on an invalid sample, which is no decision (see
        ``invalid``).
    invalid : numpy.ndarray, optional
        Booleans of the same shape (read-only): True where the residual or its threshold
        is not finite, so that the sample neither raises nor clears an alarm.  All False
        when not given.
    """

    t: np.ndarray
    names: tuple[str, ...]
    values: np.ndarray
    invalid: np.ndarray | None = None

    def __post_init__(self) -> None:
        """Default ``invalid`` to no invalid sample."""
        flags = np.zeros(np.shape(self.values), bool) if self.invalid is None else self.invalid
        object.__setattr__(self, "invalid", readonly(flags, dtype=bool,
                                                     copy=self.invalid is not None))

    def first_alarm(self) -> dict[str, float | None]:
        """Time of each residual's first alarm.

        Returns
        -------
        dict
            ARR name to the first alarm time, or None.
        """
        out: dict[str, float | None] = {}
        for j, n in enumerate(self.names):
            idx = np.flatnonzero(self.values[:, j])
            out[n] = float(self.t[idx[0]]) if idx.size else None
        return out

    def to_frame(self) -> Any:
        """The coherence vector as a pandas DataFrame of 0/1 columns.

        On an invalid sample the ARR's column holds a missing value (``pd.NA``, the
        columns are then of the nullable ``Int64`` type), never 0, and one column
        ``<ARR>_invalid`` per ARR (0/1) follows.  A record without invalid samples has
        plain integer columns and no ``_invalid`` columns.

        Returns
        -------
        pandas.DataFrame
            ``t`` and one column per ARR.
        """
        import pandas as pd

        flags = self.invalid
        df = pd.DataFrame(self.values.astype(int), columns=list(self.names))
        if flags is not None and flags.any():
            for j, name in enumerate(self.names):
                col = pd.array(self.values[:, j].astype(int), dtype="Int64")
                col[flags[:, j]] = pd.NA
                df[name] = col
            for j, name in enumerate(self.names):
                df[f"{name}_invalid"] = flags[:, j].astype(int)
        df.insert(0, "t", self.t)
        return df


def coherence(
    residuals: ResidualResult,
    thresholds: Thresholds | AdaptiveThresholds | Mapping[str, float],
    *,
    persistence: int = 1,
) -> Coherence:
    """The coherence vector ``c_j(t) = |r_j(t)| > threshold_j(t)``.

    Parameters
    ----------
    residuals : ResidualResult
        Evaluated residuals.
    thresholds : Thresholds, AdaptiveThresholds or mapping of str to float
        Fixed, adaptive, or ARR name to threshold.
    persistence : int
        An alarm needs this many consecutive samples above the threshold (1: none).

    Returns
    -------
    Coherence
        Booleans over time, with the samples where a residual or its threshold is not
        finite flagged ``invalid`` (no decision there, neither alarm nor no alarm).

    Raises
    ------
    DataError
        If a residual has no threshold, or adaptive thresholds are on other samples.

    Examples
    --------
    >>> import numpy as np
    >>> res = ResidualResult("m", np.arange(4.0), ("r",), np.array([[0.], [2.], [2.], [0.]]),
    ...                      None, {}, (), ())
    >>> coherence(res, {"r": 1.0}, persistence=2).values[:, 0].tolist()
    [False, False, True, False]
    """
    r = np.abs(residuals.values)
    if isinstance(thresholds, AdaptiveThresholds):
        if thresholds.values.shape != r.shape or tuple(thresholds.names) != residuals.names:
            raise DataError("coherence: the adaptive thresholds were computed on another "
                            "record or ARR set")
        thr = thresholds.values
    else:
        tmap = thresholds.to_dict() if isinstance(thresholds, Thresholds) else dict(thresholds)
        missing = [n for n in residuals.names if n not in tmap]
        if missing:
            raise DataError(f"coherence: no threshold for {missing[0]!r} (thresholds for: "
                            f"{', '.join(tmap) or 'none'})")
        thr = np.array([float(tmap[n]) for n in residuals.names])
    invalid = ~np.isfinite(r) | ~np.isfinite(np.broadcast_to(thr, r.shape))
    if residuals.invalid is not None:
        invalid |= residuals.invalid
    with np.errstate(invalid="ignore"):
        over = (r > thr) & ~invalid
    if persistence > 1:  # an invalid sample interrupts a run of samples above threshold
        run = np.zeros(over.shape[1], dtype=int)
        out = np.zeros_like(over)
        for k in range(over.shape[0]):
            run = np.where(over[k], run + 1, 0)
            out[k] = run >= persistence
        over = out
    return Coherence(residuals.t, residuals.names, readonly(over, copy=False),
                     readonly(invalid, copy=False))


@dataclass(frozen=True, slots=True)
class Isolation:
    """The diagnosis for one coherence vector.

    Parameters
    ----------
    status : str
        ``"normal"`` (no alarm), ``"isolated"`` (one candidate, isolable),
        ``"ambiguous"`` (several candidates with that signature), ``"unexplained"`` (no
        single fault has that signature), ``"invalid"`` (some residual of the FSM is
        invalid there: no diagnosis; only from :func:`isolation_over_time`).
    candidates : tuple of str
        Faults whose signature equals the coherence vector.
    consistent : tuple of str
        Faults whose signature covers every alarm (candidates when some residuals have not
        reacted yet).
    pattern : tuple of int
        The coherence vector, in the FSM's residual order (-1 for an invalid residual).
    """

    status: str
    candidates: tuple[str, ...]
    consistent: tuple[str, ...]
    pattern: tuple[int, ...]


def isolate(vector: Mapping[str, int | bool] | Sequence[int | bool],
            fsm: FaultSignatureMatrix) -> Isolation:
    """Compare a coherence vector with the rows of a fault signature matrix.

    Parameters
    ----------
    vector : mapping of str to int, or sequence of int
        The coherence vector, by ARR name or in the FSM's residual order.
    fsm : FaultSignatureMatrix
        The signature matrix.

    Returns
    -------
    Isolation
        Status, exact candidates and consistent faults (single-fault hypothesis).

    Raises
    ------
    DataError
        If the vector does not match the FSM's residuals.

    Examples
    --------
    >>> from bg_core.examples import load_example
    >>> from bg_core.arr import derive_arrs
    >>> from bg_core.fsm import fault_signature_matrix
    >>> fsm = fault_signature_matrix(derive_arrs(load_example("dc_motor")))
    >>> isolate({"ARR_j_a": 1, "ARR_j_m": 0}, fsm).candidates
    ('Ra', 'La', 'U')
    """
    if isinstance(vector, Mapping):
        missing = [n for n in fsm.residuals if n not in vector]
        if missing:
            raise DataError(f"isolate: the coherence vector has no value for {missing[0]!r}")
        c = np.array([bool(vector[n]) for n in fsm.residuals])
    else:
        c = np.asarray(vector, dtype=bool)
        if c.shape != (len(fsm.residuals),):
            raise DataError(f"isolate: expected {len(fsm.residuals)} values (one per residual"
                            f" of the FSM), found {c.size}")
    pattern = tuple(int(x) for x in c)
    if not c.any():
        return Isolation("normal", (), (), pattern)
    eq = (fsm.matrix == c).all(axis=1)
    cands = tuple(f for f, e in zip(fsm.faults, eq, strict=True) if e)
    cover = (fsm.matrix | ~c).all(axis=1) & fsm.mb
    consistent = tuple(f for f, e in zip(fsm.faults, cover, strict=True) if e)
    if not cands:
        status = "unexplained"
    elif len(cands) == 1:
        status = "isolated"
    else:
        status = "ambiguous"
    return Isolation(status, cands, consistent, pattern)


@dataclass(frozen=True, eq=False)
class IsolationTrace:
    """Isolation over time (run-length encoded by coherence pattern).

    Parameters
    ----------
    segments : tuple of (float, float, Isolation)
        Start time, end time and diagnosis of each run of equal coherence vectors.
    """

    segments: tuple[tuple[float, float, Isolation], ...]

    def to_frame(self) -> Any:
        """The segments as a pandas DataFrame.

        Returns
        -------
        pandas.DataFrame
            ``t_start``, ``t_end``, ``pattern`` (``x`` for an invalid residual),
            ``status``, ``candidates``.
        """
        import pandas as pd

        return pd.DataFrame([{"t_start": a, "t_end": b,
                              "pattern": "".join("x" if x < 0 else str(x)
                                                 for x in iso.pattern),
                              "status": iso.status, "candidates": ", ".join(iso.candidates)}
                             for a, b, iso in self.segments])


def isolation_over_time(coh: Coherence, fsm: FaultSignatureMatrix) -> IsolationTrace:
    """Isolate every run of equal coherence vectors of a record.

    Parameters
    ----------
    coh : Coherence
        The coherence vector over time (its residuals must include the FSM's).
    fsm : FaultSignatureMatrix
        The signature matrix.

    Returns
    -------
    IsolationTrace
        One diagnosis per run; a run where some residual of the FSM is invalid has the
        status ``"invalid"`` and no candidates.

    Raises
    ------
    DataError
        If a residual of the FSM is not in the coherence vector.
    """
    missing = [n for n in fsm.residuals if n not in coh.names]
    if missing:
        raise DataError(f"isolation_over_time: no coherence values for {missing[0]!r}")
    idx = [coh.names.index(n) for n in fsm.residuals]
    v = coh.values[:, idx].astype(int)
    if coh.invalid is not None:
        v[coh.invalid[:, idx]] = -1
    segs = []
    start = 0
    for k in range(1, v.shape[0] + 1):
        if k == v.shape[0] or not np.array_equal(v[k], v[start]):
            iso = (Isolation("invalid", (), (), tuple(int(x) for x in v[start]))
                   if (v[start] < 0).any() else isolate(v[start], fsm))
            segs.append((float(coh.t[start]), float(coh.t[k - 1]), iso))
            start = k
    return IsolationTrace(tuple(segs))

