"""Figures of an AccuracyReport: confusion heat map, reliability diagram, isolation bars.

matplotlib (Agg canvas) is imported on call.  :func:`plot_accuracy` is re-exported by
:mod:`prognosis.accuracy`.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from prognosis.accuracy_report import AccuracyReport, format_value
from prognosis.exceptions import NetworkSpecificationError

__all__ = ["plot_accuracy"]


def plot_accuracy(report: AccuracyReport, out_dir: str | os.PathLike[str]) -> dict[str, Path]:
    """Write the accuracy figures as PNG files.

    Parameters
    ----------
    report : AccuracyReport
        Result of :func:`evaluate_accuracy`.
    out_dir : path-like
        Folder for the figures (created if missing).

    Returns
    -------
    dict of str to pathlib.Path
        ``"confusion"`` (confusion.png: per-component heat map of TP/FN and FP/TN rates
        with counts), ``"reliability"`` (reliability.png: observed frequency against
        mean predicted probability with the diagonal, binomial error bars and bin
        counts) and ``"isolation"`` (isolation.png: top-1 and top-2 of the network,
        FSM-only isolation and the best achievable, per component and overall).

    Raises
    ------
    ImportError
        If matplotlib is not installed.
    NetworkSpecificationError
        If ``report`` is not an :class:`AccuracyReport` or ``out_dir`` is a file.

    Examples
    --------
    >>> import pandas as pd, tempfile
    >>> from prognosis.accuracy import evaluate_accuracy
    >>> from prognosis.network import _demo_network
    >>> results = pd.DataFrame({"status": ["ok"] * 2, "component": ["stator", None],
    ...                         "R1:alarm": [True, False]})
    >>> report = evaluate_accuracy(_demo_network(), results)
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     paths = plot_accuracy(report, tmp)
    ...     sorted(paths), all(p.stat().st_size > 0 for p in paths.values())
    (['confusion', 'isolation', 'reliability'], True)
    """
    if not isinstance(report, AccuracyReport):
        raise NetworkSpecificationError(
            f"report: expected an AccuracyReport, found {type(report).__name__}"
        )
    try:
        from matplotlib.figure import Figure
    except ImportError as err:  # pragma: no cover - matplotlib is a dependency here
        raise ImportError("plot_accuracy needs matplotlib (pip install matplotlib)") from err
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise NetworkSpecificationError(f"out_dir '{out}' is a file; expected a folder")
    out.mkdir(parents=True, exist_ok=True)
    paths = {
        "confusion": _plot_confusion(report, out / "confusion.png", Figure),
        "reliability": _plot_reliability(report, out / "reliability.png", Figure),
        "isolation": _plot_isolation(report, out / "isolation.png", Figure),
    }
    return paths


def _fmt_rate(value: float) -> str:
    return "n/a" if math.isnan(float(value)) else f"{float(value):.2f}"


def _save(fig: Any, path: Path) -> Path:
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=120)
    return path


def _plot_confusion(report: AccuracyReport, path: Path, figure: Any) -> Path:
    c = report.confusion
    comps = list(c.index)
    counts = c[["tp", "fn", "fp", "tn"]].to_numpy(dtype=float)
    pos = counts[:, 0] + counts[:, 1]
    neg = counts[:, 2] + counts[:, 3]
    with np.errstate(invalid="ignore", divide="ignore"):
        rates = np.column_stack(
            [counts[:, 0] / pos, counts[:, 1] / pos, counts[:, 2] / neg, counts[:, 3] / neg]
        )
    # TP and TN are good (green), FN and FP bad: colour each cell by "goodness".
    good = np.column_stack([rates[:, 0], 1 - rates[:, 1], 1 - rates[:, 2], rates[:, 3]])
    height = 1.2 + 0.42 * len(comps)
    fig = figure(figsize=(7.6, height), layout="constrained")
    ax = fig.add_subplot()
    image = ax.imshow(np.ma.masked_invalid(good), cmap="RdYlGn", vmin=0.0, vmax=1.0, aspect="auto")
    for i in range(len(comps)):
        for j in range(4):
            rate = rates[i, j]
            text = f"{int(counts[i, j])}" + ("" if math.isnan(rate) else f"\n{rate:.0%}")
            dark = not math.isnan(good[i, j]) and (good[i, j] < 0.2 or good[i, j] > 0.8)
            ax.text(
                j,
                i,
                text,
                ha="center",
                va="center",
                fontsize=8,
                linespacing=0.95,
                color="white" if dark else "black",
            )
    ax.set_xticks(
        range(4),
        labels=[
            "TP\n(faulty, flagged)",
            "FN\n(faulty, missed)",
            "FP\n(ok, flagged)",
            "TN\n(ok, clear)",
        ],
        fontsize=8,
    )
    ax.xaxis.tick_top()
    ylabels = [
        f"{comp}  P={_fmt_rate(c.loc[comp, 'precision'])} R={_fmt_rate(c.loc[comp, 'recall'])}"
        for comp in comps
    ]
    ax.set_yticks(range(len(comps)), labels=ylabels, fontsize=8)
    ax.axvline(1.5, color="white", linewidth=3)
    ax.tick_params(length=0)
    for side in ax.spines.values():
        side.set_visible(False)
    bar = fig.colorbar(image, ax=ax, fraction=0.04, pad=0.02)
    bar.set_label("share of the truth class (green = correct)", fontsize=8)
    bar.ax.tick_params(labelsize=7)
    ax.set_title(
        f"Per-component confusion (posterior >= {report.summary['threshold']:g}); "
        "P = precision, R = recall",
        fontsize=9,
    )
    return _save(fig, path)


def _plot_reliability(report: AccuracyReport, path: Path, figure: Any) -> Path:
    rel = report.reliability
    fig = figure(figsize=(5.6, 6.0), layout="constrained")
    top, bottom = fig.subplots(2, 1, height_ratios=(3, 1.2), sharex=True)
    top.plot([0, 1], [0, 1], color="0.55", linestyle="--", linewidth=1, label="perfect calibration")
    have = rel["count"] > 0
    x = rel.loc[have, "mean_predicted"].to_numpy()
    obs = rel.loc[have, "observed"].to_numpy()
    cnt = rel.loc[have, "count"].to_numpy()
    err = 1.96 * np.sqrt(np.clip(x * (1 - x), 0, None) / np.maximum(cnt, 1))
    top.errorbar(
        x,
        obs,
        yerr=err,
        fmt="o-",
        color="tab:blue",
        markersize=5,
        capsize=3,
        linewidth=1.2,
        label="observed (95% band of a calibrated forecast)",
    )
    top.set_xlim(-0.02, 1.02)
    top.set_ylim(-0.02, 1.02)
    top.set_ylabel("observed frequency of 'faulty'")
    top.set_title(
        "Reliability of P(component faulty | alarms)\n"
        f"Brier {format_value(report.summary['brier'])}, "
        f"ECE {format_value(report.summary['ece'])}",
        fontsize=10,
    )
    top.legend(loc="upper left", fontsize=8, frameon=False)
    top.grid(alpha=0.3)
    centres = (rel["bin_lo"] + rel["bin_hi"]).to_numpy() / 2
    widths = (rel["bin_hi"] - rel["bin_lo"]).to_numpy() * 0.9
    counts = rel["count"].to_numpy()
    bottom.bar(centres, np.where(counts > 0, counts, np.nan), width=widths, color="tab:gray")
    if counts.max() > 0 and counts[counts > 0].max() / max(1, counts[counts > 0].min()) > 50:
        bottom.set_yscale("log")
    for xc, k in zip(centres, counts, strict=True):
        if k > 0:
            bottom.annotate(
                str(int(k)),
                (xc, k),
                ha="center",
                va="bottom",
                fontsize=7,
                xytext=(0, 1),
                textcoords="offset points",
            )
    bottom.set_ylim(top=max(1, counts.max()) * (3 if bottom.get_yscale() == "log" else 1.25))
    bottom.set_xlabel("predicted probability (bin)")
    bottom.set_ylabel("pairs")
    return _save(fig, path)


def _plot_isolation(report: AccuracyReport, path: Path, figure: Any) -> Path:
    pc = report.per_component
    s = report.summary
    keep = pc.index[pc["n_detected"] > 0].tolist()
    groups = [*keep, "overall"]

    def column(name: str) -> np.ndarray:
        return np.array([*pc.loc[keep, name].to_numpy(dtype=float), float(s[name])])

    methods = (
        ("Bayesian network", "top", "tab:blue"),
        ("FSM only", "fsm_top", "tab:orange"),
        ("best achievable", "best_top", "0.6"),
    )
    width = max(6.5, 0.75 * len(groups) + 2.5)
    fig = figure(figsize=(width, 5.4), layout="constrained")
    axes = fig.subplots(2, 1, sharex=True)
    xs = np.arange(len(groups), dtype=float)
    bar_w = 0.26
    for ax, k in zip(axes, (1, 2), strict=True):
        for m, (label, prefix, colour) in enumerate(methods):
            values = column(f"{prefix}{k}")
            bars = ax.bar(
                xs + (m - 1) * bar_w,
                np.nan_to_num(values),
                width=bar_w,
                color=colour,
                label=label,
                edgecolor="white",
                linewidth=0.5,
            )
            ax.bar_label(
                bars,
                labels=["n/a" if math.isnan(v) else f"{v:.2f}" for v in values],
                fontsize=5.5 if len(groups) > 7 else 6.5,
                padding=1,
                rotation=90 if len(groups) > 7 else 0,
            )
        ax.set_ylim(0, 1.18)
        ax.set_yticks(np.linspace(0, 1, 6))
        ax.set_ylabel(f"top-{k} accuracy")
        ax.axvline(len(groups) - 1.5, color="0.3", linewidth=0.8, linestyle=":")
        ax.grid(axis="y", alpha=0.3)
        ax.set_axisbelow(True)
    detected = [int(pc.loc[c, "n_detected"]) for c in keep] + [int(s["n_detected_single"])]
    axes[1].set_xticks(
        xs, labels=[f"{g}\n(n={d})" for g, d in zip(groups, detected, strict=True)], fontsize=8
    )
    if len(groups) > 7:
        for label in axes[1].get_xticklabels():
            label.set_rotation(30)
            label.set_ha("right")
    axes[0].legend(
        ncols=3, fontsize=8, loc="lower center", bbox_to_anchor=(0.5, 1.0), frameon=False
    )
    fig.suptitle(
        "Isolation accuracy on detected single-fault scenarios "
        "(best achievable: isolability-class bound 1/k, 2/k)",
        fontsize=10,
    )
    return _save(fig, path)
