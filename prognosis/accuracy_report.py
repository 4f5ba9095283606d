"""AccuracyReport: the scores of a network on a held-out campaign, as a value with tables.

Made by :func:`prognosis.accuracy.evaluate_accuracy` (which re-exports it); it renders
itself as Markdown (:meth:`AccuracyReport.to_markdown`) and is drawn by
:func:`prognosis.accuracy_plots.plot_accuracy`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

__all__ = ["AccuracyReport", "CONFUSION_COLUMNS", "RELIABILITY_COLUMNS", "format_value"]


#: Columns of :attr:`AccuracyReport.confusion`.
CONFUSION_COLUMNS = ("tp", "fp", "fn", "tn", "precision", "recall")


#: Columns of :attr:`AccuracyReport.reliability`.
RELIABILITY_COLUMNS = ("bin_lo", "bin_hi", "mean_predicted", "observed", "count")


@dataclass(frozen=True, eq=False)
class AccuracyReport:
    """Result of :func:`evaluate_accuracy`.

    Attributes
    ----------
    summary : dict of str to float
        Headline figures (counts are ints; an empty denominator gives NaN):

        - ``n_scenarios`` (rows with status "ok"), ``n_failed`` (other rows, ignored),
          ``n_nominal``, ``n_faulty``, ``n_single``, ``n_double``, ``n_detected_single``,
          ``n_patterns`` (distinct alarm vectors);
        - ``top1``, ``top2``: network isolation accuracy over detected single-fault
          scenarios; ``top1_all``, ``top2_all``: over all single-fault scenarios;
        - ``fsm_top1``, ``fsm_top2``, ``fsm_top1_all``, ``fsm_top2_all``: the same for
          FSM-only isolation; ``fsm_exact_rate``: share of detected single-fault
          scenarios whose alarm vector is some component's signature;
        - ``best_top1``, ``best_top2``, ``best_top1_all``, ``best_top2_all``: the
          isolability-class bound;
        - ``false_alarm_rate`` (nominal scenarios with any alarm),
          ``false_alarm_rate_posterior`` (nominal scenarios with some component
          posterior >= threshold), ``missed_detection_rate`` (faulty scenarios without
          any alarm);
        - ``brier`` (mean squared error of the posteriors over all scenario-component
          pairs), ``ece`` (expected calibration error of the reliability bins),
          ``threshold``.
    confusion : pandas.DataFrame
        Index ``component``; columns ``tp``, ``fp``, ``fn``, ``tn`` (ints),
        ``precision``, ``recall``.
    per_component : pandas.DataFrame
        Index ``component``; columns ``n_single``, ``n_detected``, ``detection_rate``,
        ``top1``, ``top2``, ``top1_all``, ``fsm_top1``, ``fsm_top2``, ``best_top1``,
        ``best_top2`` (over that component's single-fault scenarios, detected ones
        unless ``_all``), ``class_size``, ``signature`` (0/1 text in residual order)
        and ``brier`` (over all scenarios, that component's posterior).
    per_scenario : pandas.DataFrame
        One row per scenario: ``scenario_id``, ``truth`` ("nominal", "single" or
        "double"), ``component``, ``partner_component``, ``pattern``, ``n_alarms``,
        ``detected``, ``predicted``, ``p_max``, ``p_truth``, ``rank`` (mean rank of the
        truth under random tie breaking), ``top1``, ``top2``, ``fsm_match`` ("exact",
        "nearest", "none" or "no-alarm"), ``fsm_candidates``, ``fsm_top1``, ``fsm_top2``,
        ``class_size``, ``best_top1``, ``best_top2``, then ``P:<component>`` for every
        component.  Scores are NaN on rows that are not single-fault; the per-row scores
        ignore detection (the ``_all`` summaries count undetected rows as 0).
    reliability : pandas.DataFrame
        One row per probability bin: ``bin_lo``, ``bin_hi``, ``mean_predicted``,
        ``observed`` (frequency of "faulty"), ``count`` (NaN means for empty bins).
    components : tuple of str
        The network's components, in network order.
    residuals : tuple of str
        The residuals whose alarms were used, in network order.
    signature_source : str
        ``"fsm"`` or ``"network"`` (reachability in the network's graph).
    engine : str
        Inference engine used.

    Examples
    --------
    >>> import pandas as pd
    >>> from prognosis.accuracy import evaluate_accuracy
    >>> from prognosis.network import _demo_network
    >>> results = pd.DataFrame({
    ...     "scenario_id": [0, 1, 2, 3], "status": ["ok"] * 4,
    ...     "component": ["stator", "stator", None, None],
    ...     "R1:alarm": [True, False, False, True]})
    >>> report = evaluate_accuracy(_demo_network(), results)
    >>> report.summary["missed_detection_rate"], report.summary["false_alarm_rate"]
    (0.5, 0.5)
    >>> report.confusion.loc["stator", ["tp", "fn"]].tolist()
    [0, 2]
    >>> print(report.to_markdown().splitlines()[0])
    # Diagnosis accuracy
    """

    summary: dict[str, float]
    confusion: pd.DataFrame
    per_component: pd.DataFrame
    per_scenario: pd.DataFrame
    reliability: pd.DataFrame
    components: tuple[str, ...] = field(default=())
    residuals: tuple[str, ...] = field(default=())
    signature_source: str = "fsm"
    engine: str = "pyagrum"

    __hash__ = None  # type: ignore[assignment]  # holds DataFrames

    def to_markdown(self) -> str:
        """The report as Markdown: summary, confusion, per-component and reliability tables.

        Returns
        -------
        str
            Markdown text (pipe tables), ending in a newline.

        Examples
        --------
        >>> import pandas as pd
        >>> from prognosis.accuracy import evaluate_accuracy
        >>> from prognosis.network import _demo_network
        >>> results = pd.DataFrame({"status": ["ok"], "component": ["stator"],
        ...                         "R1:alarm": [True]})
        >>> text = evaluate_accuracy(_demo_network(), results).to_markdown()
        >>> "| stator |" in text
        True
        """
        s = self.summary
        source = (
            "the fault signature matrix"
            if self.signature_source == "fsm"
            else ("reachability in the network graph")
        )
        lines = [
            "# Diagnosis accuracy",
            "",
            f"{s['n_scenarios']} scenarios ({s['n_nominal']} nominal, {s['n_single']} "
            f"single-fault, {s['n_double']} double-fault; {s['n_failed']} failed runs "
            f"ignored), {s['n_patterns']} distinct alarm patterns over "
            f"{len(self.residuals)} residuals; engine {self.engine}, threshold "
            f"{format_value(s['threshold'])}. Signatures from {source}.",
            "",
            "## Isolation (single-fault scenarios)",
            "",
        ]
        iso = pd.DataFrame(
            {
                "top-1 (detected)": [s["top1"], s["fsm_top1"], s["best_top1"]],
                "top-2 (detected)": [s["top2"], s["fsm_top2"], s["best_top2"]],
                "top-1 (all)": [s["top1_all"], s["fsm_top1_all"], s["best_top1_all"]],
                "top-2 (all)": [s["top2_all"], s["fsm_top2_all"], s["best_top2_all"]],
            },
            index=pd.Index(
                ["Bayesian network", "FSM only", "best achievable (isolability classes)"],
                name="method",
            ),
        )
        lines += [_md_table(iso), ""]
        lines += [
            "## Detection and calibration",
            "",
            _md_table(
                pd.DataFrame(
                    {
                        "value": [
                            s["false_alarm_rate"],
                            s["false_alarm_rate_posterior"],
                            s["missed_detection_rate"],
                            s["brier"],
                            s["ece"],
                        ]
                    },
                    index=pd.Index(
                        [
                            "false-alarm rate (any alarm, nominal scenarios)",
                            "false-alarm rate (posterior >= threshold, nominal scenarios)",
                            "missed-detection rate (faulty scenarios, no alarm)",
                            "Brier score",
                            "expected calibration error",
                        ],
                        name="metric",
                    ),
                )
            ),
            "",
            "## Confusion per component",
            "",
            _md_table(self.confusion),
            "",
            "## Per component",
            "",
            _md_table(self.per_component),
            "",
            "## Reliability",
            "",
            _md_table(self.reliability, index=False),
            "",
        ]
        return "\n".join(lines)


def format_value(value: Any) -> str:
    """A score as text for tables and figure titles.

    Parameters
    ----------
    value : object
        A bool, integer, float (NaN shown as ``-``), None (``-``) or anything else.

    Returns
    -------
    str
        Floats with three decimals, or in scientific notation below 1e-3.

    Examples
    --------
    >>> format_value(0.12345), format_value(float("nan")), format_value(2e-5)
    ('0.123', '-', '2.00e-05')
    """
    if isinstance(value, bool | np.bool_):
        return str(bool(value))
    if isinstance(value, int | np.integer):
        return str(int(value))
    if isinstance(value, float | np.floating):
        v = float(value)
        if math.isnan(v):
            return "-"
        return f"{v:.3f}" if abs(v) >= 1e-3 or v == 0.0 else f"{v:.2e}"
    if value is None:
        return "-"
    return str(value)


def _md_table(frame: pd.DataFrame, *, index: bool = True) -> str:
    header = ([str(frame.index.name or "")] if index else []) + [str(c) for c in frame.columns]
    rows = []
    for label, row in zip(frame.index, frame.itertuples(index=False), strict=True):
        cells = ([format_value(label)] if index else []) + [format_value(v) for v in row]
        rows.append("| " + " | ".join(cells) + " |")
    rule = "| " + " | ".join("---" for _ in header) + " |"
    return "\n".join(["| " + " | ".join(header) + " |", rule, *rows])
