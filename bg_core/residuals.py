"""Residual evaluation on sampled data, thresholds, coherence vector and isolation.

This module is the public face of four private modules, one per step:
:mod:`bg_core._residual_evaluator` (compilation), :mod:`bg_core._residual_data` (a
record, its checks and repairs), :mod:`bg_core._thresholds` and
:mod:`bg_core._isolation` (coherence and isolation).

An ARR is evaluated on a record (a time column and named signals) by a compiled,
vectorised evaluator: every ``D(.)`` of a measured expression by a Savitzky-Golay
smoothing differentiator (``scipy.signal.savgol_filter``; ``D(D(x))`` as one second-order
filter), every ``Int(.)`` by cumulative quadrature from the first sample (each sample
interval exact for the degree-5 polynomial through its neighbouring samples: sixth order;
the trapezoid on two samples), to which the storage state's initial value ``x(0)`` is
added, and every observer (a storage state integrated from known signals) by the
trapezoidal rule, implicit where its dynamics are linear.  Known inputs come from the
record when it has a column for them, otherwise from the model's expression of time.
Signals may carry leading batch dimensions (many runs at once, time last).

Thresholds are fixed (from nominal records: ``k`` standard deviations, or a quantile that
sets the false-alarm rate) or adaptive (from the parameter tolerances, by first-order
sensitivities of each ARR, ``a(t) = sum |dr/dtheta| * tol * |theta|``; Djeziri, Merzouki,
Ould Bouamama, Dauphin-Tanguy, "Robust fault diagnosis by using bond graph approach",
IEEE/ASME Trans. Mechatronics 12(6), 2007).
The coherence vector is ``|r_j(t)| > threshold_j(t)``; isolation compares it with the rows
of the fault signature matrix.

Bad data never give a silently wrong residual: NaN or infinite values in a column,
unsorted or duplicate times, gaps in uniform sampling, missing columns and unit mismatches
raise a :class:`~bg_core.exceptions.DataError` that names the column and row (and time),
unless ``repair=True`` (CLI: ``--repair``) asks for an explicit, reported repair (sort,
drop duplicates, interpolate NaNs, resample; an infinite value is never repaired); extra
columns are ignored and reported.  Uniform sampling is judged relative to the step, so an
epoch offset (``t = 1e9 + k*dt``) is uniform.  Finite data can still give a non-finite
residual (an overflow of the differentiator on a ``1e308`` sample): such samples are
flagged in ``ResidualResult.invalid`` (and ``<ARR>_invalid`` frame columns), and the
coherence vector reports them as invalid, never as "no alarm".

References
----------
.. [1] A. Savitzky, M. J. E. Golay, "Smoothing and differentiation of data by simplified
   least squares procedures", *Analytical Chemistry* 36(8) (1964) 1627-1639.
.. [2] M. A. Djeziri, R. Merzouki, B. Ould Bouamama, G. Dauphin-Tanguy, "Robust fault
   diagnosis by using bond graph approach", *IEEE/ASME Trans. Mechatronics* 12(6) (2007)
   599-611 (adaptive thresholds from parameter uncertainty).
.. [3] A. K. Samantaray, B. Ould Bouamama, *Model-based Process Supervision*, Springer
   2008, ch. 5 (coherence vector, isolation).
"""

from __future__ import annotations

from bg_core._isolation import (
    Coherence,
    Isolation,
    IsolationTrace,
    coherence,
    isolate,
    isolation_over_time,
)
from bg_core._residual_data import ResidualResult, evaluate_residuals
from bg_core._residual_evaluator import ResidualEvaluator, compile_residuals
from bg_core._thresholds import (
    AdaptiveThresholds,
    Thresholds,
    adaptive_thresholds,
    fixed_thresholds,
)

__all__ = [
    "ResidualEvaluator",
    "ResidualResult",
    "Thresholds",
    "AdaptiveThresholds",
    "Coherence",
    "Isolation",
    "IsolationTrace",
    "compile_residuals",
    "evaluate_residuals",
    "fixed_thresholds",
    "adaptive_thresholds",
    "coherence",
    "isolate",
    "isolation_over_time",
]
