"""Window tests of residual signals: statistics that keep their power under noise.

A per-sample threshold on a residual that contains numerical derivatives of noisy
signals has to sit above the derivative's noise, which is large at the sampling rate.
The tests here look at a whole window instead:

* :func:`window_statistics` -- the window mean and RMS of each residual, optionally after a
  stable low-pass (:func:`state_variable_filter`, the filter ``w^n/(s + w)^n`` of
  Isermann's state-variable method).  The window mean of a derivative term with a
  constant coefficient telescopes: ``mean(D y) = (y_end - y_start)/T``, so a smoothing
  differentiator's noise leaves the mean with weight ``1/T`` instead of ``1/dt``.
* :func:`cusum` and :func:`glr` -- two-sided sequential tests for a change of the mean
  (Basseville & Nikiforov 1993, sections 2.2 and 2.4), on a whitened sequence such as
  :func:`block_means` of a residual.
* :func:`calibrate_directions` and :func:`classify` -- three direction classes per
  statistic, ``low`` / ``normal`` / ``high``, against thresholds from nominal windows at
  a configured false-alarm probability ``alpha`` per window, shared over all statistics
  (the quantile of the maximum standardised statistic, so that the family-wise rate is
  ``alpha`` whatever the correlation between residuals) or per statistic (Bonferroni).
* :func:`estimate_parameter` and :func:`fit_window` -- least-squares estimates from an
  ARR that is linear in a parameter, ``r = a + theta*b``: ``theta_hat = -sum(a b)/sum(b^2)``
  with its standard error (Isermann 2006, ch. 9: fault detection with parameter estimation),
  which gives the direction and the size of a parameter fault.

Nothing here knows about bond graphs: the functions take residual arrays (time on the
last axis, any leading batch axes).  :func:`arr_regressor` builds the regressor ``b`` of
a parameter from a compiled :class:`~bg_core.residuals.ResidualEvaluator` by evaluating
the ARRs at two parameter values (exact for an ARR linear in the parameter, a
Gauss-Newton linearisation otherwise): no symbolic or numerical derivative of data.

References
----------
.. [1] M. Basseville, I. V. Nikiforov, *Detection of Abrupt Changes: Theory and
   Application*, Prentice Hall 1993, ch. 2 (CUSUM and GLR algorithms) and ch. 5 (their
   average run lengths).
.. [2] R. Isermann, *Fault-Diagnosis Systems*, Springer 2006, ch. 10 (parity equations
   with state-variable filters) and ch. 9 (fault detection with process-identification
   methods).
.. [3] D. Siegmund, *Sequential Analysis: Tests and Confidence Intervals*, Springer 1985
   (approximation of the CUSUM average run length).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from bg_core.exceptions import DataError
from bg_core.fileio import readonly
from bg_core.parameter_estimates import (
    LeastSquaresFit,
    ParameterEstimate,
    arr_regressor,
    estimate_parameter,
    fit_window,
    series_array,
)

__all__ = [
    "NORMAL",
    "LOW",
    "HIGH",
    "DIRECTION_LABELS",
    "WindowStatistics",
    "CusumResult",
    "GlrResult",
    "DirectionThresholds",
    "ParameterEstimate",
    "LeastSquaresFit",
    "state_variable_filter",
    "window_statistics",
    "block_means",
    "cusum",
    "glr",
    "calibrate_directions",
    "classify",
    "estimate_parameter",
    "fit_window",
    "arr_regressor",
    "cusum_arl",
]

#: Direction class codes (``int8``): below, inside and above the nominal band.
LOW, NORMAL, HIGH = -1, 0, 1
#: Labels of the direction codes, for tables and network states.
DIRECTION_LABELS: Mapping[int, str] = {LOW: "low", NORMAL: "normal", HIGH: "high"}


# --------------------------------------------------------------------------- statistics


@dataclass(frozen=True, slots=True)
class WindowStatistics:
    """Window mean and RMS of residual signals.

    Attributes
    ----------
    mean : numpy.ndarray
        Window mean, the input's shape without the time axis.
    rms : numpy.ndarray
        Window root mean square, same shape.
    n : int
        Samples in the window.
    """

    mean: np.ndarray
    rms: np.ndarray
    n: int


def state_variable_filter(x: Any, dt: float, omega: float, order: int = 2) -> np.ndarray:
    """Apply the low-pass ``F(s) = omega^n / (s + omega)^n`` along the last axis.

    ``order`` cascaded first-order sections, each discretised exactly for a signal held
    between samples (``y[k+1] = e y[k] + (1 - e) x[k+1]``, ``e = exp(-omega dt)``), started
    at the first sample's value so a constant passes without a transient.  Unit DC gain;
    stable for every ``omega > 0``.

    Parameters
    ----------
    x : array_like
        Signals, time on the last axis.
    dt : float
        Sample interval, s.
    omega : float
        Corner frequency, rad/s.
    order : int
        Number of first-order sections ``n``.

    Returns
    -------
    numpy.ndarray
        Filtered signals, same shape.

    Raises
    ------
    DataError
        If ``dt``, ``omega`` or ``order`` is not positive.

    References
    ----------
    .. [1] R. Isermann, *Fault-Diagnosis Systems*, Springer 2006, ch. 10
       (state-variable filters).

    Examples
    --------
    >>> y = state_variable_filter(np.ones(5), 1e-3, 100.0)
    >>> bool(np.allclose(y, 1.0))
    True
    """
    from scipy.signal import lfilter, lfiltic

    if not (dt > 0 and omega > 0 and int(order) >= 1):
        raise DataError(f"state_variable_filter: need dt > 0, omega > 0 and order >= 1, "
                        f"found {dt!r}, {omega!r}, {order!r}")
    y = series_array(x, "state_variable_filter")
    e = math.exp(-omega * dt)
    b, a = [1.0 - e], [1.0, -e]
    for _ in range(int(order)):
        zi = np.asarray(lfiltic(b, a, [1.0], [1.0]))  # steady state for a unit input
        y = lfilter(b, a, y, axis=-1, zi=zi * y[..., :1])[0]
    return np.asarray(y)


def window_statistics(r: Any, *, dt: float | None = None, omega: float | None = None,
                      order: int = 2, skip: int = 0) -> WindowStatistics:
    """Window mean and RMS of residuals, optionally after a state-variable low-pass.

    Parameters
    ----------
    r : array_like
        Residuals, time on the last axis (e.g. ``(n_arrs, n_windows, n_samples)``).
    dt : float, optional
        Sample interval, s (needed with ``omega``).
    omega : float, optional
        Corner of :func:`state_variable_filter`, rad/s; no filter when omitted.
    order : int
        Order of the filter.
    skip : int
        Samples dropped at the start (after filtering: the filter's transient).

    Returns
    -------
    WindowStatistics
        Read-only arrays of shape ``r.shape[:-1]``.

    Raises
    ------
    DataError
        On an empty window or a filter without ``dt``.

    References
    ----------
    .. [1] R. Isermann, *Fault-Diagnosis Systems*, Springer 2006, ch. 10.

    Examples
    --------
    >>> s = window_statistics(np.array([[1.0, -1.0, 1.0, -1.0]]))
    >>> float(s.mean[0]), float(s.rms[0])
    (0.0, 1.0)
    """
    x = series_array(r, "window_statistics")
    if omega is not None:
        if dt is None:
            raise DataError("window_statistics: a filter (omega) needs the sample interval dt")
        x = state_variable_filter(x, dt, omega, order)
    x = x[..., int(skip):]
    if x.shape[-1] == 0:
        raise DataError(f"window_statistics: skip={skip} leaves no samples")
    return WindowStatistics(readonly(x.mean(axis=-1)), readonly(np.sqrt((x * x).mean(axis=-1))),
                            int(x.shape[-1]))


def block_means(r: Any, block: int) -> np.ndarray:
    """Means of consecutive blocks of ``block`` samples (a trailing partial block is dropped).

    Block means of a residual whose correlation is much shorter than the block are close
    to independent: the whitening a sequential test needs.

    Parameters
    ----------
    r : array_like
        Signals, time on the last axis.
    block : int
        Samples per block, >= 1.

    Returns
    -------
    numpy.ndarray
        Shape ``(..., n // block)``.

    Raises
    ------
    DataError
        If there is not one full block.

    Examples
    --------
    >>> block_means(np.arange(7.0), 3).tolist()
    [1.0, 4.0]
    """
    x = series_array(r, "block_means")
    m = x.shape[-1] // int(block) if block >= 1 else 0
    if m == 0:
        raise DataError(f"block_means: {x.shape[-1]} samples hold no block of {block}")
    return np.asarray(x[..., : m * int(block)].reshape(*x.shape[:-1], m, int(block))
                      .mean(axis=-1))


# --------------------------------------------------------------------------- sequential tests


@dataclass(frozen=True, slots=True)
class CusumResult:
    """Two-sided CUSUM over a window.

    Attributes
    ----------
    high, low : numpy.ndarray
        Maximum over the window of the upward and downward decision functions
        ``g+`` and ``g-`` (>= 0), shape of the input without the time axis.
    alarm : numpy.ndarray of int
        Index of the first sample with ``max(g+, g-) > h``, -1 where none (or no ``h``).
    direction : numpy.ndarray of int8
        :data:`HIGH` or :data:`LOW` by the side that alarmed first, :data:`NORMAL`
        without alarm.
    """

    high: np.ndarray
    low: np.ndarray
    alarm: np.ndarray
    direction: np.ndarray


def cusum(x: Any, *, drift: float, h: float | None = None, mu0: float = 0.0,
          sigma: float = 1.0) -> CusumResult:
    """Two-sided CUSUM for a change of the mean by ``+-drift`` standard deviations.

    With ``z = (x - mu0)/sigma``: ``g+_k = max(0, g+_{k-1} + z_k - drift/2)`` and
    ``g-_k = max(0, g-_{k-1} - z_k - drift/2)``, the log-likelihood-ratio recursion for a
    Gaussian mean change ``mu0 -> mu0 +- drift*sigma`` (Basseville & Nikiforov 1993,
    section 2.2, scaled by ``1/drift``); alarm when one exceeds ``h``.

    Parameters
    ----------
    x : array_like
        Observations, time on the last axis (white, or whitened, e.g. block means).
    drift : float
        Change to detect, in standard deviations (> 0).
    h : float, optional
        Decision threshold (in the same scaled units); calibrate it on nominal data.
    mu0, sigma : float
        Nominal mean and standard deviation of ``x``.

    Returns
    -------
    CusumResult

    Raises
    ------
    DataError
        If ``drift`` or ``sigma`` is not positive.

    References
    ----------
    .. [1] M. Basseville, I. V. Nikiforov, *Detection of Abrupt Changes*, Prentice Hall
       1993, section 2.2.

    Examples
    --------
    >>> c = cusum(np.r_[np.zeros(5), np.ones(5)], drift=1.0, h=1.5)
    >>> int(c.alarm), int(c.direction)
    (8, 1)
    """
    if not (drift > 0 and sigma > 0):
        raise DataError(f"cusum: need drift > 0 and sigma > 0, found {drift!r}, {sigma!r}")
    z = (series_array(x, "cusum") - mu0) / sigma
    k = 0.5 * drift
    gp = np.zeros(z.shape[:-1])
    gm = np.zeros(z.shape[:-1])
    hi = np.zeros(z.shape[:-1])
    lo = np.zeros(z.shape[:-1])
    alarm = np.full(z.shape[:-1], -1, dtype=int)
    direction = np.zeros(z.shape[:-1], dtype=np.int8)
    for j in range(z.shape[-1]):
        gp = np.maximum(0.0, gp + z[..., j] - k)
        gm = np.maximum(0.0, gm - z[..., j] - k)
        np.maximum(hi, gp, out=hi)
        np.maximum(lo, gm, out=lo)
        if h is not None:
            new = (alarm < 0) & ((gp > h) | (gm > h))
            alarm[new] = j
            direction[new] = np.where(gp[new] >= gm[new], HIGH, LOW)
    return CusumResult(readonly(hi), readonly(lo), readonly(alarm), readonly(direction))


def cusum_arl(drift: float, h: float, shift: float = 0.0) -> float:
    """Siegmund's approximation of the one-sided CUSUM average run length.

    For ``g_k = max(0, g_{k-1} + z_k - drift/2)`` on unit-variance Gaussian ``z`` with
    mean ``shift``: ``ARL = (exp(-2 d b) + 2 d b - 1) / (2 d^2)`` with ``d = shift -
    drift/2`` and ``b = h + 1.166`` (``b^2`` when ``d = 0``).

    Parameters
    ----------
    drift : float
        Design change of :func:`cusum`, in standard deviations.
    h : float
        Threshold.
    shift : float
        Actual mean of ``z`` (0: the run length to a false alarm).

    Returns
    -------
    float
        Average number of samples to the alarm.

    References
    ----------
    .. [1] D. Siegmund, *Sequential Analysis*, Springer 1985.
    .. [2] M. Basseville, I. V. Nikiforov, *Detection of Abrupt Changes*, 1993, ch. 5.

    Examples
    --------
    >>> round(cusum_arl(1.0, 4.0))
    338
    """
    d = shift - 0.5 * drift
    b = h + 1.166
    if abs(d) < 1e-12:
        return b * b
    return (math.exp(-2 * d * b) + 2 * d * b - 1) / (2 * d * d)


@dataclass(frozen=True, slots=True)
class GlrResult:
    """Two-sided GLR for a mean change of unknown size over a window.

    Attributes
    ----------
    statistic : numpy.ndarray
        ``max_{j <= k} (S_j^k)^2 / (2 (k - j + 1))`` over the window (unit variance).
    direction : numpy.ndarray of int8
        Sign of the estimated change at the maximum (:data:`HIGH` or :data:`LOW`).
    change : numpy.ndarray of int
        Estimated change index ``j`` at the maximum.
    """

    statistic: np.ndarray
    direction: np.ndarray
    change: np.ndarray


def glr(x: Any, *, mu0: float = 0.0, sigma: float = 1.0, min_length: int = 1) -> GlrResult:
    """GLR test for a change of the mean of unknown size and time (two-sided).

    With ``z = (x - mu0)/sigma`` and ``S_j^k = sum_{i=j}^{k} z_i``:
    ``g = max_{k} max_{j <= k - min_length + 1} (S_j^k)^2 / (2 (k - j + 1))``, the log
    generalised likelihood ratio of a Gaussian mean change (Basseville & Nikiforov 1993,
    section 2.4).  Cost ``O(n^2)`` per signal: use it on block means.

    Parameters
    ----------
    x : array_like
        Observations, time on the last axis.
    mu0, sigma : float
        Nominal mean and standard deviation.
    min_length : int
        Shortest change segment counted.

    Returns
    -------
    GlrResult

    Raises
    ------
    DataError
        If ``sigma`` is not positive.

    References
    ----------
    .. [1] M. Basseville, I. V. Nikiforov, *Detection of Abrupt Changes*, Prentice Hall
       1993, section 2.4.

    Examples
    --------
    >>> g = glr(np.r_[np.zeros(4), 2.0 * np.ones(4)])
    >>> float(g.statistic), int(g.change), int(g.direction)
    (8.0, 4, 1)
    """
    if not sigma > 0:
        raise DataError(f"glr: need sigma > 0, found {sigma!r}")
    z = (series_array(x, "glr") - mu0) / sigma
    n = z.shape[-1]
    c = np.concatenate([np.zeros((*z.shape[:-1], 1)), np.cumsum(z, axis=-1)], axis=-1)
    best = np.full(z.shape[:-1], -1.0)
    where = np.zeros(z.shape[:-1], dtype=int)
    sign = np.zeros(z.shape[:-1], dtype=np.int8)
    for j in range(n - int(min_length) + 1):
        s = c[..., j + int(min_length):] - c[..., j: j + 1]  # S_j^k, k = j+m-1 .. n-1
        length = np.arange(int(min_length), n - j + 1, dtype=float)
        g = (s * s / (2.0 * length)).max(axis=-1)
        kk = (s * s / (2.0 * length)).argmax(axis=-1)
        sj = np.take_along_axis(s, kk[..., None], axis=-1)[..., 0]
        better = g > best
        best = np.where(better, g, best)
        where = np.where(better, j, where)
        sign = np.where(better, np.where(sj >= 0, HIGH, LOW), sign).astype(np.int8)
    return GlrResult(readonly(best), readonly(sign), readonly(where))


# --------------------------------------------------------------------------- direction classes


@dataclass(frozen=True, slots=True)
class DirectionThresholds:
    """Nominal centre, scale and band of each window statistic.

    A statistic ``s_j`` is standardised as ``z_j = (s_j - center_j) / scale_j`` and is
    :data:`LOW` below ``-limit_j``, :data:`HIGH` above ``+limit_j``, else :data:`NORMAL`.

    Attributes
    ----------
    names : tuple of str
        Statistic names, in column order.
    center, scale, limit : numpy.ndarray
        Per statistic (read-only).
    alpha : float
        Configured false-alarm probability per window.
    family : str
        ``"max"`` (one limit: the ``1 - alpha`` quantile of ``max_j |z_j|`` over the
        nominal windows, family-wise rate ``alpha``), ``"bonferroni"`` (per statistic the
        ``1 - alpha/m`` quantile of ``|z_j|``) or ``"each"`` (per statistic ``1 - alpha``).
    n_windows : int
        Nominal windows used.
    """

    names: tuple[str, ...]
    center: np.ndarray
    scale: np.ndarray
    limit: np.ndarray
    alpha: float
    family: str
    n_windows: int

    def to_dict(self) -> dict[str, Any]:
        """JSON-able form (for a calibration file).

        Returns
        -------
        dict
            Names, per-statistic lists and the options.
        """
        return {"names": list(self.names), "center": self.center.tolist(),
                "scale": self.scale.tolist(), "limit": self.limit.tolist(),
                "alpha": self.alpha, "family": self.family, "n_windows": self.n_windows}


_FAMILIES = ("max", "bonferroni", "each")


def calibrate_directions(nominal: Any, *, names: Sequence[str] | None = None,
                         alpha: float = 0.01, family: str = "max") -> DirectionThresholds:
    """Thresholds of the direction classes from statistics of nominal windows.

    Split calibration: the even rows give each statistic's centre (median) and scale
    (standard deviation), and the odd rows give the limit. The limit is the
    ``ceil((m + 1)(1 - alpha))``-th smallest of the ``m`` standardised values (the
    conformal rank). A fresh nominal window exchangeable with the calibration windows
    then exceeds it with probability at most ``alpha``, whatever the statistics'
    distribution. Setting the limit on the same rows that fix the scales, with the plain
    empirical quantile, over-fits. With 35 Gaussian statistics and 150 windows, the
    realised rate of a 1 % limit is then about 2.4 %, and heavier tails make it worse.

    Parameters
    ----------
    nominal : array_like
        Shape ``(n_windows, n_statistics)``: one row per nominal window.
    names : sequence of str, optional
        Statistic names (default ``s0, s1, ...``).
    alpha : float
        False-alarm probability per window, in (0, 1).
    family : str
        ``"max"`` (default), ``"bonferroni"`` or ``"each"``, see
        :class:`DirectionThresholds`.

    Returns
    -------
    DirectionThresholds

    Raises
    ------
    DataError
        On a bad shape, on too few windows for ``alpha`` (the odd rows must number at
        least ``1/alpha - 1`` for the per-statistic level used), on an unknown family, or
        on non-finite values.

    References
    ----------
    .. [1] M. Basseville, I. V. Nikiforov, *Detection of Abrupt Changes*, 1993, ch. 4
       (statistical background: hypothesis tests on fixed-size samples).
    .. [2] V. Vovk, A. Gammerman, G. Shafer, *Algorithmic Learning in a Random World*,
       Springer 2005 (split conformal prediction: the rank that bounds the error rate).

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> th = calibrate_directions(rng.standard_normal((4000, 2)), alpha=0.05, family="each")
    >>> bool(np.all(np.abs(th.limit - 1.96) < 0.15))
    True
    """
    s = np.asarray(nominal, dtype=float)
    if s.ndim != 2:
        raise DataError(f"calibrate_directions: expected (n_windows, n_statistics), found "
                        f"shape {s.shape}")
    if not 0.0 < alpha < 1.0:
        raise DataError(f"calibrate_directions: alpha must be in (0, 1), found {alpha!r}")
    if family not in _FAMILIES:
        raise DataError(f"calibrate_directions: family must be one of {_FAMILIES}, found "
                        f"{family!r}")
    n, m = s.shape
    level = alpha / m if family == "bonferroni" else alpha
    need = 2 * math.ceil(1.0 / level)
    if n < need:
        raise DataError(f"calibrate_directions: {n} nominal windows cannot set a "
                        f"false-alarm rate of {level:g} per test; need at least {need}")
    if not np.isfinite(s).all():
        raise DataError("calibrate_directions: nominal statistics hold NaN or infinite values")
    nm = tuple(names) if names is not None else tuple(f"s{j}" for j in range(m))
    if len(nm) != m:
        raise DataError(f"calibrate_directions: {len(nm)} names for {m} statistics")
    fit, hold = s[0::2], s[1::2]
    center = np.median(fit, axis=0)
    scale = np.maximum(fit.std(axis=0), 1e-300)
    z = np.abs(hold - center) / scale
    k = hold.shape[0]
    rank = min(k, math.ceil((k + 1) * (1.0 - level)))  # 1-based conformal rank
    if family == "max":
        limit = np.full(m, float(np.sort(z.max(axis=1))[rank - 1]))
    else:
        limit = np.sort(z, axis=0)[rank - 1]
    return DirectionThresholds(nm, readonly(center), readonly(scale),
                               readonly(np.asarray(limit, dtype=float)), float(alpha), family,
                               int(n))


def classify(statistics: Any, thresholds: DirectionThresholds) -> np.ndarray:
    """Direction class of each statistic: :data:`LOW`, :data:`NORMAL` or :data:`HIGH`.

    Parameters
    ----------
    statistics : array_like
        Shape ``(..., n_statistics)``, columns as ``thresholds.names``.
    thresholds : DirectionThresholds
        From :func:`calibrate_directions`.

    Returns
    -------
    numpy.ndarray of int8
        Same shape.  NaN statistics are :data:`NORMAL` (no evidence).

    Raises
    ------
    DataError
        If the number of columns differs from the calibration's.

    Examples
    --------
    >>> th = DirectionThresholds(("a",), np.zeros(1), np.ones(1), np.full(1, 2.0), 0.05,
    ...                          "each", 100)
    >>> classify([[-3.0], [0.5], [2.5]], th).ravel().tolist()
    [-1, 0, 1]
    """
    s = np.asarray(statistics, dtype=float)
    if s.shape[-1] != len(thresholds.names):
        raise DataError(f"classify: {s.shape[-1]} statistics, but the thresholds have "
                        f"{len(thresholds.names)} ({', '.join(thresholds.names)})")
    z = (s - thresholds.center) / thresholds.scale
    out = np.zeros(s.shape, dtype=np.int8)
    out[z > thresholds.limit] = HIGH
    out[z < -thresholds.limit] = LOW
    return out
