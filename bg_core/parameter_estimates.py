"""Least-squares parameter estimates from ARRs that are linear in a parameter.

For an ARR ``r = a + theta*b`` on a window of samples, ``theta_hat = -sum(a b)/sum(b^2)``
with its standard error gives the direction and the size of a parameter fault
(:func:`estimate_parameter`; several parameters at once: :func:`fit_window`).
:func:`arr_regressor` builds the regressor ``b`` of a parameter from a compiled
:class:`~bg_core.residuals.ResidualEvaluator` by evaluating the ARRs at two parameter
values (exact for an ARR linear in the parameter, a Gauss-Newton linearisation
otherwise): no symbolic or numerical derivative of data.

References
----------
.. [1] R. Isermann, *Fault-Diagnosis Systems*, Springer 2006, ch. 9 (fault detection with
   process-identification methods).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from bg_core.exceptions import DataError
from bg_core.fileio import readonly

__all__ = ["ParameterEstimate", "LeastSquaresFit", "estimate_parameter", "fit_window",
           "arr_regressor", "series_array"]


def series_array(x: Any, what: str) -> np.ndarray:
    """``x`` as a float array with time on its last (non-empty) axis.

    Parameters
    ----------
    x : array_like
        Samples, time on the last axis, any leading batch axes.
    what : str
        The caller, for the message.

    Returns
    -------
    numpy.ndarray
        The float array.

    Raises
    ------
    DataError
        If ``x`` is a scalar or has no samples.
    """
    a = np.asarray(x, dtype=float)
    if a.ndim == 0 or a.shape[-1] == 0:
        raise DataError(f"{what}: expected an array with time on the last axis, found shape "
                        f"{a.shape}")
    return a


# --------------------------------------------------------------------------- least squares


@dataclass(frozen=True, slots=True)
class ParameterEstimate:
    """Least-squares estimate of one parameter from ``r = a + theta*b``.

    Attributes
    ----------
    theta : numpy.ndarray
        ``-sum(a b) / sum(b^2)`` per window.
    se : numpy.ndarray
        Standard error ``sigma_e / sqrt(sum b^2)`` for white errors of standard deviation
        ``sigma_e`` (estimated from the fit's residuals unless given).  Coloured
        residuals make it optimistic: calibrate the spread on nominal windows.
    sigma : numpy.ndarray
        The error standard deviation used.
    """

    theta: np.ndarray
    se: np.ndarray
    sigma: np.ndarray


def estimate_parameter(a: Any, b: Any, *, sigma: float | None = None,
                       skip: int = 0) -> ParameterEstimate:
    """Least-squares estimate of ``theta`` in the linear ARR ``a(t) + theta*b(t) = 0``.

    Parameters
    ----------
    a, b : array_like
        The parameter-free part and the regressor of the ARR on the window's samples,
        time on the last axis (broadcast together).
    sigma : float, optional
        Known error standard deviation; default: the RMS of the fit's residual.
    skip : int
        Samples dropped at the start.

    Returns
    -------
    ParameterEstimate

    Raises
    ------
    DataError
        On an empty window.

    References
    ----------
    .. [1] R. Isermann, *Fault-Diagnosis Systems*, Springer 2006, ch. 9 (least-squares
       parameter estimation for fault detection).

    Examples
    --------
    >>> t = np.linspace(0.0, 1.0, 101)
    >>> est = estimate_parameter(-2.5 * np.sin(7 * t), np.sin(7 * t))
    >>> round(float(est.theta), 12)
    2.5
    """
    aa, bb = np.broadcast_arrays(series_array(a, "estimate_parameter a"),
                                 series_array(b, "estimate_parameter b"))
    aa, bb = aa[..., int(skip):], bb[..., int(skip):]
    if aa.shape[-1] < 2:
        raise DataError(f"estimate_parameter: {aa.shape[-1]} samples after skip={skip}")
    sbb = np.maximum((bb * bb).sum(axis=-1), 1e-300)
    theta = -(aa * bb).sum(axis=-1) / sbb
    if sigma is None:
        e = aa + theta[..., None] * bb
        sig = np.sqrt((e * e).sum(axis=-1) / (aa.shape[-1] - 1))
    else:
        sig = np.full(theta.shape, float(sigma))
    return ParameterEstimate(readonly(theta), readonly(sig / np.sqrt(sbb)), readonly(sig))


@dataclass(frozen=True, slots=True)
class LeastSquaresFit:
    """Joint least-squares fit ``y ~ X c`` per window.

    Attributes
    ----------
    coef : numpy.ndarray
        Shape ``(..., p)``.
    se : numpy.ndarray
        Standard errors for white errors, shape ``(..., p)``.
    sigma : numpy.ndarray
        RMS of the fit residual (``n - p`` degrees of freedom).
    """

    coef: np.ndarray
    se: np.ndarray
    sigma: np.ndarray


def fit_window(y: Any, regressors: Sequence[Any], *, skip: int = 0,
               ridge: float = 0.0) -> LeastSquaresFit:
    """Joint least squares of a signal on several regressors over each window.

    Use it for several parameters of one ARR at once (``y = -a``, regressors the ``b`` of
    each parameter) or for nuisance terms (a constant for an unknown initial value, the
    ``cos``/``sin`` of a known phase for a synchronous amplitude).

    Parameters
    ----------
    y : array_like
        Signal, time on the last axis.
    regressors : sequence of array_like
        Each broadcastable to ``y``.
    skip : int
        Samples dropped at the start.
    ridge : float
        Tikhonov term added to the diagonal of the normalised normal matrix (0: plain
        least squares; a small value keeps nearly collinear regressors finite).

    Returns
    -------
    LeastSquaresFit

    Raises
    ------
    DataError
        Without regressors, or with fewer samples than regressors.

    References
    ----------
    .. [1] R. Isermann, *Fault-Diagnosis Systems*, Springer 2006, ch. 9.

    Examples
    --------
    >>> t = np.linspace(0.0, 1.0, 201)
    >>> f = fit_window(3.0 + 0.5 * t, [np.ones_like(t), t])
    >>> np.round(f.coef, 10).tolist()
    [3.0, 0.5]
    """
    if not regressors:
        raise DataError("fit_window: need at least one regressor")
    yy = series_array(y, "fit_window")
    X = np.stack(np.broadcast_arrays(*[np.asarray(r, dtype=float) for r in regressors], yy)[:-1],
                 axis=-1)[..., int(skip):, :]
    yy = yy[..., int(skip):]
    n, p = X.shape[-2], X.shape[-1]
    if n <= p:
        raise DataError(f"fit_window: {n} samples for {p} regressors")
    G = np.einsum("...ni,...nj->...ij", X, X)
    d = np.sqrt(np.maximum(np.einsum("...ii->...i", G), 1e-300))
    Gn = G / (d[..., :, None] * d[..., None, :]) + ridge * np.eye(p)
    rhs = np.einsum("...ni,...n->...i", X, yy) / d
    Ginv = np.linalg.pinv(Gn)
    cn = np.einsum("...ij,...j->...i", Ginv, rhs)
    coef = cn / d
    e = yy - np.einsum("...ni,...i->...n", X, coef)
    sig = np.sqrt((e * e).sum(axis=-1) / (n - p))
    se = sig[..., None] * np.sqrt(np.maximum(np.einsum("...ii->...i", Ginv), 0.0)) / d
    return LeastSquaresFit(readonly(coef), readonly(se), readonly(sig))


def arr_regressor(evaluator: Any, t: Any, signals: Mapping[str, Any], parameter: str, *,
                  params: Mapping[str, float] | None = None,
                  initial: Mapping[str, float] | None = None,
                  step: float = 1e-3, base: np.ndarray | None = None
                  ) -> tuple[np.ndarray, np.ndarray]:
    """The residuals ``r0`` and their regressor ``b = dr/dtheta`` for one parameter or sensor.

    ``b = (r(theta0 + h) - r(theta0)) / h`` with ``h = step * |theta0|`` (or ``step`` when
    ``theta0 = 0``): two evaluations of the compiled ARRs on the same data, exact where an
    ARR is linear in the parameter, a Gauss-Newton linearisation elsewhere.  With
    ``parameter`` naming a sensor signal, ``b`` is the regressor of an additive bias of
    that sensor (a constant added to the reading).  Then ``r0 = a + theta0*b`` and
    :func:`estimate_parameter` on ``(r0, b)`` gives the *deviation* ``theta - theta0``
    with a minus sign: ``r0 + (theta - theta0) b = 0`` on the true parameter.

    Parameters
    ----------
    evaluator : bg_core.residuals.ResidualEvaluator
        From :func:`bg_core.residuals.compile_residuals`.
    t : array_like
        Sample times.
    signals : mapping of str to array_like
        Sensor (and input) signals as the evaluator takes them.
    parameter : str
        A parameter of the evaluator, or one of its sensors.
    params : mapping of str to float, optional
        Parameter values other than the nominal ones (e.g. the known load).
    initial : mapping of str to float, optional
        Initial values, as the evaluator takes them.
    step : float
        Relative step.
    base : numpy.ndarray, optional
        ``r(theta0)`` when already computed (saves one evaluation).

    Returns
    -------
    tuple of numpy.ndarray
        ``(r0, b)``, each ``(n_arrs, ..., n_samples)``.

    Raises
    ------
    DataError
        If ``parameter`` is neither a parameter nor a sensor of the evaluator.

    References
    ----------
    .. [1] R. Isermann, *Fault-Diagnosis Systems*, Springer 2006, ch. 9.
    """
    pv = dict(evaluator.values)
    pv.update(params or {})
    r0 = base if base is not None else evaluator(t, signals, params=params, initial=initial)
    if parameter in evaluator.sensors:
        sig = dict(signals)
        x = np.asarray(sig[parameter], dtype=float)
        scale = float(np.sqrt(np.mean(x * x))) if x.size else 1.0
        h = step * (scale if scale > 0 else 1.0)
        sig[parameter] = x + h
        r1 = evaluator(t, sig, params=params, initial=initial)
    elif parameter in pv:
        theta0 = float(pv[parameter])
        h = step * (abs(theta0) if theta0 != 0 else 1.0)
        p1 = dict(params or {})
        p1[parameter] = theta0 + h
        r1 = evaluator(t, signals, params=p1, initial=initial)
    else:
        raise DataError(f"arr_regressor: {parameter!r} is neither a parameter nor a sensor of "
                        f"the evaluator of model {getattr(evaluator, 'model', '?')!r}")
    return np.asarray(r0), (np.asarray(r1) - np.asarray(r0)) / h
