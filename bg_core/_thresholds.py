"""Residual thresholds: fixed (from nominal records) and adaptive (from tolerances).

Fixed thresholds are ``k`` standard deviations of nominal residuals, or a quantile that
sets the false-alarm rate; adaptive thresholds follow the parameter tolerances by
first-order sensitivities of each ARR, ``a(t) = sum |dr/dtheta| * tol * |theta|``
(Djeziri et al. [1]_).  The public names are re-exported by :mod:`bg_core.residuals`.

References
----------
.. [1] M. A. Djeziri, R. Merzouki, B. Ould Bouamama, G. Dauphin-Tanguy, "Robust fault
   diagnosis by using bond graph approach", *IEEE/ASME Trans. Mechatronics* 12(6) (2007)
   599-611.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import sympy

from bg_core._residual_data import ResidualResult, evaluate_residuals
from bg_core.arr import ARRSet, linear_operator
from bg_core.dbg import D, Int
from bg_core.exceptions import DataError
from bg_core.fileio import readonly

__all__ = ["Thresholds", "AdaptiveThresholds", "fixed_thresholds", "adaptive_thresholds"]


@dataclass(frozen=True, eq=False)
class Thresholds:
    """Fixed residual thresholds.

    Parameters
    ----------
    names : tuple of str
        ARR names.
    values : numpy.ndarray
        One threshold per ARR (read-only).
    method : str
        ``"k-sigma"`` or ``"quantile"``.
    k : float or None
        The k of ``|mean| + k*std``.
    false_alarm_rate : float or None
        The per-sample false-alarm rate of the quantile method.
    samples : int
        Nominal samples used.
    """

    names: tuple[str, ...]
    values: np.ndarray
    method: str
    k: float | None
    false_alarm_rate: float | None
    samples: int

    def to_dict(self) -> dict[str, float]:
        """ARR name to threshold (the format of ``prognosis residuals --thresholds``).

        Returns
        -------
        dict
            The thresholds.
        """
        return {n: float(v) for n, v in zip(self.names, self.values, strict=True)}


@dataclass(frozen=True, eq=False)
class AdaptiveThresholds:
    """Time-varying thresholds from parameter tolerances (and a fixed noise margin).

    Parameters
    ----------
    t : numpy.ndarray
        Sample times.
    names : tuple of str
        ARR names.
    values : numpy.ndarray
        Thresholds, shape ``(n_samples, n_arrs)`` (read-only).
    tolerances : mapping of str to float
        Relative tolerance used for each parameter.
    noise : numpy.ndarray
        The fixed margin added to each ARR's threshold.
    """

    t: np.ndarray
    names: tuple[str, ...]
    values: np.ndarray
    tolerances: Mapping[str, float]
    noise: np.ndarray


def _stack(nominal: Any) -> tuple[tuple[str, ...] | None, np.ndarray]:
    if isinstance(nominal, ResidualResult):
        return nominal.names, np.asarray(nominal.values)
    if isinstance(nominal, np.ndarray):
        return None, nominal.reshape(-1, nominal.shape[-1])
    items = list(nominal)
    if not items:
        raise DataError("fixed_thresholds: no nominal records given")
    names = None
    parts = []
    for it in items:
        n, v = _stack(it)
        if names is None:
            names = n
        elif n is not None and n != names:
            raise DataError("fixed_thresholds: the nominal records have different ARRs")
        parts.append(v)
    return names, np.concatenate(parts, axis=0)


def fixed_thresholds(
    nominal: ResidualResult | Sequence[ResidualResult] | np.ndarray,
    *,
    k: float = 3.0,
    false_alarm_rate: float | None = None,
    skip: int = 0,
    names: Sequence[str] | None = None,
) -> Thresholds:
    """Fixed thresholds from residuals of fault-free (nominal) records.

    Parameters
    ----------
    nominal : ResidualResult, sequence of them, or numpy.ndarray
        Nominal residuals (arrays: ``(samples, n_arrs)``).
    k : float
        Threshold ``|mean| + k*std`` per ARR (k-sigma rule).
    false_alarm_rate : float, optional
        If given, the threshold is instead the ``1 - false_alarm_rate`` quantile of
        ``|r|``, so that a nominal sample exceeds it with that probability.
    skip : int
        Samples to drop at the start of each record (filter start-up).
    names : sequence of str, optional
        ARR names, when ``nominal`` is an array.

    Returns
    -------
    Thresholds
        One threshold per ARR.

    Raises
    ------
    DataError
        On no data, NaN residuals, or a rate outside (0, 1).

    References
    ----------
    .. [1] Samantaray and Ould Bouamama, *Model-based Process Supervision*, 2008, ch. 5.

    Examples
    --------
    >>> import numpy as np
    >>> r = np.random.default_rng(0).normal(0.0, 0.1, size=(20000, 2))
    >>> th = fixed_thresholds(r, k=3.0, names=["a", "b"])
    >>> [round(float(v), 1) for v in th.values]
    [0.3, 0.3]
    """
    nm, vals = _stack(nominal)
    if skip:
        if isinstance(nominal, ResidualResult):
            vals = vals[skip:]
        elif not isinstance(nominal, np.ndarray):
            vals = np.concatenate([_stack(x)[1][skip:] for x in nominal], axis=0)
    if vals.size == 0:
        raise DataError("fixed_thresholds: no nominal samples")
    if not np.all(np.isfinite(vals)):
        raise DataError("fixed_thresholds: the nominal residuals contain NaN or inf values")
    names_t = tuple(names) if names is not None else nm
    if names_t is None:
        names_t = tuple(f"r{i + 1}" for i in range(vals.shape[1]))
    if false_alarm_rate is not None:
        if not 0 < false_alarm_rate < 1:
            raise DataError(f"false_alarm_rate must be in (0, 1), found {false_alarm_rate}")
        thr = np.quantile(np.abs(vals), 1.0 - false_alarm_rate, axis=0)
        return Thresholds(names_t, readonly(thr), "quantile", None, false_alarm_rate,
                          vals.shape[0])
    thr = np.abs(vals.mean(axis=0)) + k * vals.std(axis=0)
    return Thresholds(names_t, readonly(thr), "k-sigma", k, None, vals.shape[0])


def _param_derivative(expr: sympy.Expr, theta: sympy.Symbol,
                      consts: frozenset[sympy.Symbol]) -> sympy.Expr:
    """D expr / d theta, with D and Int treated as linear operators."""
    if not expr.has(D, Int):
        return sympy.diff(expr, theta)
    if isinstance(expr, D | Int):
        return linear_operator(type(expr), _param_derivative(expr.args[0], theta, consts),
                               consts)
    if isinstance(expr, sympy.Add):
        return sympy.Add(*[_param_derivative(a, theta, consts) for a in expr.args])
    if isinstance(expr, sympy.Mul):
        out = []
        args = expr.args
        for i, a in enumerate(args):
            da = _param_derivative(a, theta, consts)
            if da != 0:
                out.append(sympy.Mul(*args[:i], da, *args[i + 1:]))
        return sympy.Add(*out)
    # a function of operator terms: chain rule through dummies
    reps = {o: sympy.Dummy("op") for o in expr.atoms(D, Int)}
    inner = expr.xreplace(reps)
    back = {v: k for k, v in reps.items()}
    out = sympy.diff(inner, theta).xreplace(back)
    for o, dmy in reps.items():
        out += sympy.diff(inner, dmy).xreplace(back) * _param_derivative(o, theta, consts)
    return out


def adaptive_thresholds(
    arrs: ARRSet,
    data: Any,
    *,
    tolerances: Mapping[str, float] | None = None,
    noise: float | Sequence[float] = 0.0,
    time: str = "t",
    **kwargs: Any,
) -> AdaptiveThresholds:
    """Adaptive thresholds from parameter tolerances (first-order sensitivities).

    For each ARR ``r(theta)`` and each parameter ``theta`` with a relative tolerance
    ``tol``, the threshold grows by ``|dr/dtheta(t)| * tol * |theta|`` evaluated on the
    record; a fixed ``noise`` margin is added.  This is the bond-graph LFT recipe of
    Djeziri et al. (2007) in its first-order form.

    Parameters
    ----------
    arrs : ARRSet
        The ARRs.
    data : pandas.DataFrame or mapping
        The record (as for :func:`evaluate_residuals`).
    tolerances : mapping of str to float, optional
        Relative tolerance per parameter (default: the model's ``tolerance`` metadata;
        parameters without one count as exact).
    noise : float or sequence of float
        Fixed margin, one value or one per ARR.
    time : str
        Time column.
    **kwargs
        Passed to :func:`evaluate_residuals` (``window``, ``repair``, ``initial``...).

    Returns
    -------
    AdaptiveThresholds
        Thresholds over time.

    Raises
    ------
    DataError
        As :func:`evaluate_residuals`, or on a tolerance for an unknown parameter.

    References
    ----------
    .. [1] Djeziri, Merzouki, Ould Bouamama, Dauphin-Tanguy, *IEEE/ASME Trans.
       Mechatronics* 12(6) (2007) 599-611.
    """
    bg = arrs.dbg.bg
    tols = dict(tolerances) if tolerances is not None else {
        p.name: p.tolerance for p in bg.parameters.values() if p.tolerance}
    bad = [p for p in tols if p not in bg.parameters]
    if bad:
        raise DataError(f"tolerances: {bad[0]!r} is not a parameter of {arrs.model!r}")
    consts = frozenset(sympy.Symbol(p) for p in bg.parameters)
    names = arrs.names
    sens_arrs = []
    keys: list[tuple[int, str]] = []
    for i, a in enumerate(arrs):
        for p in a.parameters:
            if tols.get(p):
                d = _param_derivative(a.expr, sympy.Symbol(p), consts)
                if d != 0:
                    keys.append((i, p))
                    sens_arrs.append(type(a)(**{**_fields(a), "name": f"d{i}_{p}",
                                                "expr": d}))
    base = evaluate_residuals(arrs, data, time=time, **kwargs)
    n = base.t.size
    values = np.zeros((n, len(names)))
    if sens_arrs:
        sub = ARRSet(arrs.model, tuple(sens_arrs), arrs.kind, arrs.causality,
                     arrs.structural_redundancy, (), (), 0, arrs.dbg, arrs.observers)
        s = evaluate_residuals(sub, data, time=time, **kwargs)
        for j, (i, p) in enumerate(keys):
            values[:, i] += np.abs(s.values[:, j]) * tols[p] * abs(bg.parameters[p].value)
    nz = np.broadcast_to(np.asarray(noise, dtype=float), (len(names),))
    values += nz
    return AdaptiveThresholds(base.t, names, readonly(values),
                              dict((p, float(v)) for p, v in tols.items()), readonly(nz.copy()))


def _fields(a: Any) -> dict[str, Any]:
    return {f: getattr(a, f) for f in a.__dataclass_fields__}
