"""Offline prognostic metrics (Saxena et al. 2010): horizon, alpha-lambda, relative accuracy.

A run to failure gives predictions at times ``t_1 < ... < t_n`` (from the first prediction
time t_P = t_1) and the true RUL r*(t_i) at each; the end of life is
t_EOL = t_i + r*(t_i) (taken from the last prediction unless given).  A prediction is a
:class:`~prognosis.rul.RULDistribution` or a number (a point prediction, all its mass in one
place).  With alpha in (0, 1) and beta in (0, 1]:

- **prognostic horizon** PH = t_EOL - t_j, where t_j is the first prediction time from which
  on every prediction puts at least beta of its mass within r*(t) +- alpha t_EOL (the
  accuracy band as a fraction of the end of life); 0 when no such time exists.  With
  ``sustained=False``, t_j is the first prediction that meets the criterion, whatever
  follows (the minimum over j in the paper's equation);
- **alpha-lambda accuracy** at t_lambda = t_P + lambda (t_EOL - t_P): whether the
  prediction puts at least beta of its mass in the cone [(1 - alpha) r*, (1 + alpha) r*];
  the prediction used is the first made at or after t_lambda;
- **relative accuracy** RA(t_lambda) = 1 - |r* - r| / r*, r the prediction's median (or
  mean); the **cumulative relative accuracy** CRA is RA averaged, with equal weights, over
  the predictions whose r* > 0;
- **convergence** of the absolute error |r* - r|: the distance from (t_P, 0) to the
  centroid of the area under the error curve (smaller is faster convergence).

References
----------
.. [1] A. Saxena, J. Celaya, B. Saha, S. Saha, K. Goebel, "Metrics for offline evaluation of
   prognostic performance", International Journal of Prognostics and Health Management
   1(1) (2010) 4-23, doi:10.36001/ijphm.2010.v1i1.1336.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from prognosis.exceptions import PrognosisError
from prognosis.rul import RULDistribution

__all__ = [
    "MetricsInputError",
    "PrognosticMetrics",
    "prognostic_horizon",
    "alpha_lambda_accuracy",
    "relative_accuracy",
    "cumulative_relative_accuracy",
    "convergence",
    "evaluate_prognostics",
    "plot_alpha_lambda",
]

Prediction = RULDistribution | float


class MetricsInputError(PrognosisError, ValueError):
    """Inputs to a prognostic metric are inconsistent (lengths, order, ranges)."""


@dataclass(frozen=True, slots=True)
class PrognosticMetrics:
    """The prognostic metrics of one run to failure.

    Parameters
    ----------
    alpha, beta, lam : float
        The accuracy band, the probability-mass criterion and lambda.
    t_p, t_eol, t_lambda : float
        First prediction time, end of life and the alpha-lambda evaluation time.
    horizon : float
        Prognostic horizon PH (0 if none).
    alpha_lambda : bool
        Whether the alpha-lambda criterion holds at ``t_lambda``.
    alpha_lambda_mass : float
        The prediction's mass inside the cone at ``t_lambda``.
    relative_accuracy : float
        RA at ``t_lambda``.
    cumulative_relative_accuracy : float
        CRA over the run.
    convergence : float
        Convergence of the absolute error.

    References
    ----------
    .. [1] Saxena, Celaya, Saha, Saha, Goebel, "Metrics for offline evaluation of
       prognostic performance", IJPHM 1(1) (2010), doi:10.36001/ijphm.2010.v1i1.1336.
    """

    alpha: float
    beta: float
    lam: float
    t_p: float
    t_eol: float
    t_lambda: float
    horizon: float
    alpha_lambda: bool
    alpha_lambda_mass: float
    relative_accuracy: float
    cumulative_relative_accuracy: float
    convergence: float


def _check(t: Any, true_rul: Any, predictions: Sequence[Prediction], alpha: float,
           beta: float) -> tuple[np.ndarray, np.ndarray]:
    ta = np.asarray(t, dtype=float)
    ra = np.asarray(true_rul, dtype=float)
    if ta.ndim != 1 or ta.size == 0:
        raise MetricsInputError(f"t: expected one axis of prediction times, found {ta.shape}")
    if ra.shape != ta.shape or len(predictions) != ta.size:
        raise MetricsInputError(f"expected as many true RULs and predictions as times "
                                f"({ta.size}), found {ra.size} and {len(predictions)}")
    if not (np.isfinite(ta).all() and np.isfinite(ra).all()):
        raise MetricsInputError("t, true_rul: expected finite numbers")
    if (np.diff(ta) <= 0).any():
        raise MetricsInputError("t: expected strictly increasing prediction times")
    if (ra < 0).any():
        raise MetricsInputError("true_rul: expected values >= 0")
    if not 0.0 < alpha < 1.0:
        raise MetricsInputError(f"alpha: expected a number in (0, 1), found {alpha!r}")
    if not 0.0 < beta <= 1.0:
        raise MetricsInputError(f"beta: expected a number in (0, 1], found {beta!r}")
    return ta, ra


def _mass(pred: Prediction, lo: float, hi: float) -> float:
    """Probability mass of a prediction within [lo, hi]."""
    if isinstance(pred, RULDistribution):
        s = pred.samples
        if s.ndim != 1:
            raise MetricsInputError("predictions: expected one component per distribution")
        return float(((s >= lo) & (s <= hi)).mean())
    return 1.0 if lo <= float(pred) <= hi else 0.0


def _centre(pred: Prediction, centre: str) -> float:
    if isinstance(pred, RULDistribution):
        return float(pred.median() if centre == "median" else pred.mean())
    return float(pred)


def _eol(t: np.ndarray, r: np.ndarray, t_eol: float | None) -> float:
    return float(t[-1] + r[-1]) if t_eol is None else float(t_eol)


def prognostic_horizon(t: Any, true_rul: Any, predictions: Sequence[Prediction], *,
                       alpha: float = 0.05, beta: float = 0.5,
                       t_eol: float | None = None, sustained: bool = True) -> float:
    """Prognostic horizon PH = t_EOL - t_j (module docstring).

    Parameters
    ----------
    t : array_like
        Prediction times, increasing.
    true_rul : array_like
        True RUL at each time.
    predictions : sequence of RULDistribution or float
        The predictions.
    alpha : float
        Half-width of the band as a fraction of t_EOL.
    beta : float
        Mass that must lie in the band.
    t_eol : float, optional
        End of life (default ``t[-1] + true_rul[-1]``).
    sustained : bool
        Require every later prediction to meet the criterion too (default).

    Returns
    -------
    float
        PH, 0 when the predictions never (or, sustained, not to the end) meet it.

    Raises
    ------
    MetricsInputError
        On inconsistent inputs.

    Examples
    --------
    >>> prognostic_horizon([0, 5, 8], [10, 5, 2], [4.0, 5.5, 2.2], alpha=0.1)
    5.0

    References
    ----------
    .. [1] Saxena et al., IJPHM 1(1) (2010), doi:10.36001/ijphm.2010.v1i1.1336.
    """
    ta, ra = _check(t, true_rul, predictions, alpha, beta)
    eol = _eol(ta, ra, t_eol)
    ok = np.array([_mass(p, r - alpha * eol, r + alpha * eol) >= beta
                   for p, r in zip(predictions, ra, strict=True)])
    if not sustained:
        return float(eol - ta[int(np.argmax(ok))]) if ok.any() else 0.0
    if not ok[-1]:
        return 0.0
    bad = np.flatnonzero(~ok)
    j = 0 if bad.size == 0 else int(bad[-1]) + 1
    return float(eol - ta[j])


def _at_lambda(ta: np.ndarray, lam: float, eol: float) -> tuple[int, float]:
    if not 0.0 <= lam <= 1.0:
        raise MetricsInputError(f"lam: expected a number in [0, 1], found {lam!r}")
    t_lam = float(ta[0] + lam * (eol - ta[0]))
    idx = np.flatnonzero(ta >= t_lam - 1e-12 * max(1.0, abs(t_lam)))
    if idx.size == 0:
        raise MetricsInputError(f"lam {lam:g}: no prediction at or after t_lambda = {t_lam:g}")
    return int(idx[0]), t_lam


def alpha_lambda_accuracy(t: Any, true_rul: Any, predictions: Sequence[Prediction], *,
                          alpha: float = 0.2, lam: float = 0.5, beta: float = 0.5,
                          t_eol: float | None = None) -> tuple[bool, float]:
    """Alpha-lambda accuracy at t_lambda (module docstring).

    Parameters
    ----------
    t, true_rul : array_like
        Prediction times and true RUL.
    predictions : sequence of RULDistribution or float
        The predictions.
    alpha : float
        Relative half-width of the cone.
    lam : float
        Fraction of the way from t_P to t_EOL, in [0, 1].
    beta : float
        Mass that must lie in the cone.
    t_eol : float, optional
        End of life.

    Returns
    -------
    tuple
        ``(holds, mass)``.

    Raises
    ------
    MetricsInputError
        On inconsistent inputs.

    Examples
    --------
    >>> alpha_lambda_accuracy([0, 5, 8], [10, 5, 2], [4.0, 5.5, 2.2], alpha=0.2, lam=0.5)
    (True, 1.0)

    References
    ----------
    .. [1] Saxena et al., IJPHM 1(1) (2010), doi:10.36001/ijphm.2010.v1i1.1336.
    """
    ta, ra = _check(t, true_rul, predictions, alpha, beta)
    i, _ = _at_lambda(ta, lam, _eol(ta, ra, t_eol))
    m = _mass(predictions[i], (1 - alpha) * ra[i], (1 + alpha) * ra[i])
    return bool(m >= beta), m


def relative_accuracy(t: Any, true_rul: Any, predictions: Sequence[Prediction], *,
                      lam: float = 0.5, centre: Literal["median", "mean"] = "median",
                      t_eol: float | None = None) -> float:
    """Relative accuracy RA = 1 - |r* - r| / r* at t_lambda.

    Parameters
    ----------
    t, true_rul : array_like
        Prediction times and true RUL.
    predictions : sequence of RULDistribution or float
        The predictions.
    lam : float
        Fraction of the way from t_P to t_EOL.
    centre : {"median", "mean"}
        The prediction's central value.
    t_eol : float, optional
        End of life.

    Returns
    -------
    float
        RA (1 is exact; it can be negative).

    Raises
    ------
    MetricsInputError
        On inconsistent inputs or a true RUL of 0 at t_lambda.

    Examples
    --------
    >>> relative_accuracy([0, 5, 8], [10, 5, 2], [4.0, 5.5, 2.2], lam=0.5)
    0.9

    References
    ----------
    .. [1] Saxena et al., IJPHM 1(1) (2010), doi:10.36001/ijphm.2010.v1i1.1336.
    """
    ta, ra = _check(t, true_rul, predictions, 0.5, 1.0)
    i, _ = _at_lambda(ta, lam, _eol(ta, ra, t_eol))
    if ra[i] == 0:
        raise MetricsInputError(f"true_rul: 0 at t = {ta[i]:g}, relative accuracy undefined")
    return float(1.0 - abs(ra[i] - _centre(predictions[i], centre)) / ra[i])


def cumulative_relative_accuracy(t: Any, true_rul: Any, predictions: Sequence[Prediction], *,
                                 centre: Literal["median", "mean"] = "median") -> float:
    """Cumulative relative accuracy: RA averaged over the predictions with r* > 0.

    Parameters
    ----------
    t, true_rul : array_like
        Prediction times and true RUL.
    predictions : sequence of RULDistribution or float
        The predictions.
    centre : {"median", "mean"}
        The prediction's central value.

    Returns
    -------
    float
        CRA.

    Raises
    ------
    MetricsInputError
        On inconsistent inputs or no positive true RUL.

    Examples
    --------
    >>> cumulative_relative_accuracy([0, 5, 8], [10, 5, 2], [4.0, 5.5, 2.2])
    0.7333333333333334

    References
    ----------
    .. [1] Saxena et al., IJPHM 1(1) (2010), doi:10.36001/ijphm.2010.v1i1.1336.
    """
    ta, ra = _check(t, true_rul, predictions, 0.5, 1.0)
    ras = [1.0 - abs(r - _centre(p, centre)) / r
           for p, r in zip(predictions, ra, strict=True) if r > 0]
    if not ras:
        raise MetricsInputError("true_rul: no positive value, relative accuracy undefined")
    return float(np.mean(ras))


def convergence(t: Any, true_rul: Any, predictions: Sequence[Prediction], *,
                centre: Literal["median", "mean"] = "median") -> float:
    """Convergence of the absolute error: distance from (t_P, 0) to the error's centroid.

    Parameters
    ----------
    t, true_rul : array_like
        Prediction times and true RUL (at least two).
    predictions : sequence of RULDistribution or float
        The predictions.
    centre : {"median", "mean"}
        The prediction's central value.

    Returns
    -------
    float
        C_M; 0 for an exact run.

    Raises
    ------
    MetricsInputError
        On inconsistent inputs.

    Examples
    --------
    >>> round(convergence([0, 1, 2], [2, 1, 0], [3.0, 1.0, 0.0]), 4)
    0.7071

    References
    ----------
    .. [1] Saxena et al., IJPHM 1(1) (2010), doi:10.36001/ijphm.2010.v1i1.1336.
    """
    ta, ra = _check(t, true_rul, predictions, 0.5, 1.0)
    if ta.size < 2:
        raise MetricsInputError("t: convergence needs at least 2 predictions")
    m = np.abs(ra - np.array([_centre(p, centre) for p in predictions]))[:-1]
    dt = np.diff(ta)
    area = float((dt * m).sum())
    if area == 0.0:
        return 0.0
    xc = float((np.diff(ta**2) * m).sum()) / (2 * area)
    yc = float((dt * m * m).sum()) / (2 * area)
    return math.hypot(xc - ta[0], yc)


def evaluate_prognostics(t: Any, true_rul: Any, predictions: Sequence[Prediction], *,
                         alpha: float = 0.2, beta: float = 0.5, lam: float = 0.5,
                         horizon_alpha: float | None = None,
                         centre: Literal["median", "mean"] = "median",
                         t_eol: float | None = None) -> PrognosticMetrics:
    """Every metric of one run to failure.

    Parameters
    ----------
    t, true_rul : array_like
        Prediction times and true RUL.
    predictions : sequence of RULDistribution or float
        The predicted distributions over life.
    alpha : float
        Relative half-width of the alpha-lambda cone.
    beta : float
        Mass criterion.
    lam : float
        Lambda of the alpha-lambda accuracy and the relative accuracy.
    horizon_alpha : float, optional
        Band of the prognostic horizon as a fraction of t_EOL (default ``alpha / 4``).
    centre : {"median", "mean"}
        The predictions' central value.
    t_eol : float, optional
        End of life.

    Returns
    -------
    PrognosticMetrics
        The metrics.

    Raises
    ------
    MetricsInputError
        On inconsistent inputs.

    Examples
    --------
    >>> m = evaluate_prognostics([0, 5, 8], [10, 5, 2], [4.0, 5.5, 2.2], horizon_alpha=0.1)
    >>> m.horizon, m.alpha_lambda, m.relative_accuracy
    (5.0, True, 0.9)

    References
    ----------
    .. [1] Saxena et al., IJPHM 1(1) (2010), doi:10.36001/ijphm.2010.v1i1.1336.
    """
    ta, ra = _check(t, true_rul, predictions, alpha, beta)
    eol = _eol(ta, ra, t_eol)
    h_alpha = alpha / 4 if horizon_alpha is None else horizon_alpha
    _, t_lam = _at_lambda(ta, lam, eol)
    ok, mass = alpha_lambda_accuracy(ta, ra, predictions, alpha=alpha, lam=lam, beta=beta,
                                     t_eol=eol)
    return PrognosticMetrics(
        alpha, beta, lam, float(ta[0]), eol, t_lam,
        prognostic_horizon(ta, ra, predictions, alpha=h_alpha, beta=beta, t_eol=eol),
        ok, mass, relative_accuracy(ta, ra, predictions, lam=lam, centre=centre, t_eol=eol),
        cumulative_relative_accuracy(ta, ra, predictions, centre=centre),
        convergence(ta, ra, predictions, centre=centre) if ta.size > 1 else 0.0)


def plot_alpha_lambda(t: Any, true_rul: Any, predictions: Sequence[Prediction], *,
                      alpha: float = 0.2, lam: float = 0.5, level: float = 0.9,
                      horizon_alpha: float | None = None, unit: str = "h",
                      title: str = "RUL over life") -> Any:
    """The alpha-lambda figure: predicted median and interval against the true RUL.

    Parameters
    ----------
    t, true_rul : array_like
        Prediction times and true RUL.
    predictions : sequence of RULDistribution or float
        The predictions (distributions get an interval bar).
    alpha : float
        Relative half-width of the cone.
    lam : float
        Where t_lambda is marked.
    level : float
        Probability of the interval bars.
    horizon_alpha : float, optional
        Also draw the prognostic-horizon band r* +- horizon_alpha t_EOL.
    unit : str
        Time unit for the axis labels.
    title : str
        Title.

    Returns
    -------
    matplotlib.figure.Figure
        On an Agg canvas; ``fig.savefig(path)`` writes it.

    Raises
    ------
    MetricsInputError
        On inconsistent inputs.
    ImportError
        If matplotlib is not installed.

    References
    ----------
    .. [1] Saxena et al., IJPHM 1(1) (2010), doi:10.36001/ijphm.2010.v1i1.1336.
    """
    try:
        import matplotlib
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError as err:  # pragma: no cover
        raise ImportError("plot_alpha_lambda needs matplotlib (pip install matplotlib)") from err
    ta, ra = _check(t, true_rul, predictions, alpha, 0.5)
    eol = _eol(ta, ra, None)
    _, t_lam = _at_lambda(ta, lam, eol)
    med = np.array([_centre(p, "median") for p in predictions])
    lo = med.copy()
    hi = med.copy()
    for k, p in enumerate(predictions):
        if isinstance(p, RULDistribution):
            a, b = p.interval(level)
            lo[k], hi[k] = float(a), float(b)
    with matplotlib.rc_context({"font.size": 9.0, "axes.spines.top": False,
                                "axes.spines.right": False, "legend.fontsize": 8.0,
                                "figure.facecolor": "white"}):
        fig = Figure(figsize=(6.4, 4.0), layout="constrained")
        FigureCanvasAgg(fig)
        ax = fig.subplots()
        tt = np.linspace(ta[0], eol, 200)
        rr = np.interp(tt, np.append(ta, eol), np.append(ra, 0.0))
        ax.fill_between(tt, (1 - alpha) * rr, (1 + alpha) * rr, color="#bee3f8", alpha=0.8,
                        label=f"alpha cone (±{alpha:.0%})")
        if horizon_alpha is not None:
            for sgn in (-1, 1):
                ax.plot(tt, rr + sgn * horizon_alpha * eol, color="#2b6cb0", lw=0.8, ls=":",
                        label=f"horizon band (±{horizon_alpha:g} t_EOL)" if sgn > 0 else None)
        ax.plot(tt, rr, color="black", lw=1.2, label="true RUL")
        fin = np.isfinite(med)
        yerr = np.vstack([med - lo, np.where(np.isfinite(hi), hi - med, 0.0)])
        ax.errorbar(ta[fin], med[fin], yerr=yerr[:, fin], fmt="o", ms=3.5, color="#c05621",
                    ecolor="#dd6b20", elinewidth=1.0, capsize=2,
                    label=f"predicted median, {level:.0%} interval")
        ax.axvline(t_lam, color="#718096", lw=0.8, ls="--")
        ax.annotate(f"t_λ (λ = {lam:g})", (t_lam, 1.0), xycoords=("data", "axes fraction"),
                    xytext=(3, -12), textcoords="offset points", fontsize=8, color="#4a5568")
        pad = 0.02 * (eol - ta[0])
        ax.set_xlim(ta[0] - pad, eol + pad)
        ax.set_ylim(bottom=0)
        ax.set_xlabel(f"time ({unit})")
        ax.set_ylabel(f"RUL ({unit})")
        ax.set_title(title)
        ax.legend(loc="lower left", frameon=False)
    return fig
