"""The report's figures: bar charts, heat maps, residual-peak distributions, networks.

Drawn on matplotlib's Agg canvas, in one house style, without touching matplotlib's
global settings; :mod:`prognosis.report` calls them and places the PNGs.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import networkx as nx
import numpy as np
import pandas as pd

__all__ = ["draw_bars", "draw_heatmap", "draw_peaks", "draw_layered"]

#: Residual peaks below this are drawn at this value on the log axis.
_PEAK_FLOOR = 1e-3
_DPI = 110
_STYLE: dict[str, Any] = {
    "font.size": 9.0,
    "axes.titlesize": 10.0,
    "axes.labelsize": 9.0,
    "xtick.labelsize": 8.0,
    "ytick.labelsize": 8.0,
    "legend.fontsize": 8.0,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "axes.grid": False,
    "figure.facecolor": "white",
    "savefig.facecolor": "white",
}
_LAYER_COLOURS = {"component": "#c05621", "variable": "#2b6cb0", "residual": "#2f855a"}
_NOMINAL_COLOUR = "#2f855a"
_FAULT_COLOUR = "#2b6cb0"
_THRESHOLD_COLOUR = "#c53030"


def _new_figure(width: float, height: float) -> Any:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


@contextlib.contextmanager
def _style() -> Any:
    import matplotlib

    with matplotlib.rc_context(_STYLE):  # type: ignore[arg-type]
        yield


def _save(fig: Any, path: Path) -> None:
    fig.savefig(path, dpi=_DPI)


def draw_bars(
    labels: Sequence[str],
    values: Sequence[float],
    path: Path,
    *,
    title: str,
    xlabel: str,
    log: bool = False,
    markers: Sequence[float] | None = None,
) -> None:
    """A horizontal bar chart, one bar per label, with optional tick markers.

    Parameters
    ----------
    labels : sequence of str
        Bar labels, top to bottom.
    values : sequence of float
        Bar lengths.
    path : pathlib.Path
        PNG written.
    title, xlabel : str
        Texts.
    log : bool
        Logarithmic value axis.
    markers : sequence of float, optional
        One tick per bar (NaN for none), such as the priors under posteriors.
    """
    vals = np.asarray(values, dtype=float)
    ticks = np.asarray(markers if markers is not None else [], dtype=float)
    both = np.concatenate([vals, ticks])
    both = both[np.isfinite(both)]
    with _style():
        fig = _new_figure(7.0, max(2.2, 0.3 * len(labels) + 1.1))
        ax = fig.add_subplot(1, 1, 1)
        y = np.arange(len(labels))
        ax.barh(y, vals, color=_FAULT_COLOUR, height=0.65, label=xlabel)
        if markers is not None:
            ax.scatter(ticks, y, marker="|", s=160, linewidths=1.6, color="black", zorder=3,
                       label="prior")
            # below the axis label: inside, it would hide the longest bar's value
            ax.legend(loc="upper right", bbox_to_anchor=(1.0, -0.2), ncol=2, frameon=False,
                      fontsize="small")
        ax.set_yticks(y)
        ax.set_yticklabels(labels)
        ax.invert_yaxis()
        if log:
            positive = both[both > 0]
            lo = 10 ** math.floor(math.log10(positive.min())) if positive.size else 1e-6
            hi = 10 ** math.ceil(math.log10(positive.max())) if positive.size else 1.0
            ax.set_xscale("log")
            ax.set_xlim(lo, min(1.0, hi) if hi > lo else 1.0)
        else:
            # A probability axis, cut at the next tenth above the largest value so that
            # small posteriors stay readable.
            top = max(both.max() if both.size else 1.0, 1e-9)
            ax.set_xlim(0.0, min(1.0, math.ceil(top * 10.0 + 0.5) / 10.0))
        right = ax.get_xlim()[1]
        for yi, v in enumerate(vals):
            t = ticks[yi] if yi < ticks.size and np.isfinite(ticks[yi]) else 0.0
            x = max(v, t, ax.get_xlim()[0])
            x = x * 1.12 if log else x + 0.012 * right
            ax.text(x, yi, f"{v:.2g}" if v < 0.01 else f"{v:.2f}", va="center", fontsize=7.5)
        ax.set_xlabel(xlabel)
        ax.set_title(title)
        _save(fig, path)


def draw_heatmap(
    table: pd.DataFrame,
    path: Path,
    *,
    title: str,
    vmin: float,
    vmax: float,
    cbar: str,
) -> None:
    """A heat map of a table with its values printed in the cells.

    Parameters
    ----------
    table : pandas.DataFrame
        Rows by columns of numbers.
    path : pathlib.Path
        PNG written.
    title : str
        Title.
    vmin, vmax : float
        Colour range.
    cbar : str
        Colour-bar label.
    """
    data = table.to_numpy(dtype=float)
    n_rows, n_cols = data.shape
    with _style():
        fig = _new_figure(max(4.5, 0.62 * n_cols + 3.2), max(2.5, 0.36 * n_rows + 1.9))
        ax = fig.add_subplot(1, 1, 1)
        image = ax.imshow(data, cmap="Blues", vmin=vmin, vmax=vmax, aspect="auto",
                          interpolation="nearest")
        ax.set_xticks(range(n_cols))
        ax.set_xticklabels([str(c) for c in table.columns], rotation=45, ha="right")
        ax.set_yticks(range(n_rows))
        ax.set_yticklabels([str(i) for i in table.index])
        for i in range(n_rows):
            for j in range(n_cols):
                v = data[i, j]
                if np.isfinite(v):
                    ax.text(j, i, f"{v:.2f}".lstrip("0") if 0 < v < 1 else f"{v:.0f}",
                            ha="center", va="center", fontsize=7,
                            color="white" if v > 0.6 * vmax else "black")
        ax.set_xticks(np.arange(-0.5, n_cols, 1), minor=True)
        ax.set_yticks(np.arange(-0.5, n_rows, 1), minor=True)
        ax.grid(which="minor", color="white", linewidth=0.8)
        ax.tick_params(which="minor", length=0)
        for spine in ax.spines.values():
            spine.set_visible(False)
        fig.colorbar(image, ax=ax, label=cbar, shrink=0.8)
        ax.set_title(title)
        _save(fig, path)


def draw_peaks(
    rows: pd.DataFrame,
    key: pd.Series,
    order: list[str],
    residuals: list[str],
    path: Path,
) -> None:
    """Box plots of peak |r| / threshold per residual, one box per group.

    Parameters
    ----------
    rows : pandas.DataFrame
        Campaign rows with ``<residual>:peak`` columns.
    key : pandas.Series
        Group of each row (fault or component, ``"nominal"`` for none).
    order : list of str
        Groups in display order.
    residuals : list of str
        Residuals, one panel each.
    path : pathlib.Path
        PNG written.
    """
    n = len(residuals)
    ncols = min(3, n)
    nrows = math.ceil(n / ncols)
    height = max(1.8, 0.24 * len(order) + 0.9)
    keys = key.to_numpy()
    with _style():
        fig = _new_figure(4.6 * ncols + 1.2, height * nrows + 0.6)
        axes = fig.subplots(nrows, ncols, squeeze=False, sharey=True)
        for k, residual in enumerate(residuals):
            ax = axes[k // ncols][k % ncols]
            peaks = pd.to_numeric(rows[f"{residual}:peak"], errors="coerce").to_numpy(float)
            data, positions = [], []
            for i, group in enumerate(order):
                values = peaks[(keys == group) & np.isfinite(peaks)]
                if values.size:
                    data.append(np.maximum(values, _PEAK_FLOOR))
                    positions.append(i)
            if data:
                boxes = ax.boxplot(
                    data, positions=positions, vert=False, widths=0.6, whis=(5, 95),
                    patch_artist=True, showfliers=True,
                    flierprops={"markersize": 2, "alpha": 0.5},
                    medianprops={"color": "black"},
                )
                for box, pos in zip(boxes["boxes"], positions, strict=True):
                    nominal = order[pos] == "nominal"
                    box.set_facecolor(_NOMINAL_COLOUR if nominal else _FAULT_COLOUR)
                    box.set_alpha(0.75)
            ax.axvline(1.0, color=_THRESHOLD_COLOUR, linewidth=1.0)
            ax.set_xscale("log")
            ax.set_title(residual, fontsize=9)
            ax.set_yticks(range(len(order)))
            ax.set_yticklabels(order)
            ax.set_ylim(len(order) - 0.5, -0.5)
            ax.grid(axis="x", which="major", color="#dddddd", linewidth=0.6)
            if k // ncols == nrows - 1 or k + ncols >= n:
                ax.set_xlabel("peak |r| / threshold")
        for k in range(n, nrows * ncols):
            axes[k // ncols][k % ncols].set_visible(False)
        fig.suptitle("Residual peaks per fault (log scale, threshold = 1)")
        _save(fig, path)


def _layer_positions(graph: nx.DiGraph) -> dict[str, tuple[float, float]]:
    """Three columns by layer, rows ordered by barycentre sweeps.

    Variables share the middle column (in topological order before the sweeps), so a
    chain of variables does not stretch the drawing; edges between them are drawn as
    arcs.
    """
    layers = nx.get_node_attributes(graph, "layer")
    depth: dict[str, int] = {}
    for node in nx.topological_sort(graph):
        depth[node] = 0 if layers.get(node) == "component" else 1
    max_var = 1 if any(layers.get(n) == "variable" for n in graph.nodes) else 0
    for node in graph.nodes:
        if layers.get(node) == "residual":
            depth[node] = max_var + 1
    columns: dict[int, list[str]] = {}
    for node in nx.lexicographical_topological_sort(graph):
        columns.setdefault(depth[node], []).append(node)
    if 0 in columns:
        columns[0].sort()
    keys = sorted(columns)
    for _ in range(2):  # barycentre sweeps, left to right, against the previous column
        for c in keys[1:]:
            prev = {n: i for i, n in enumerate(columns[keys[keys.index(c) - 1]])}
            every = {n: i for k in keys[: keys.index(c)] for i, n in enumerate(columns[k])}

            def bary(node: str, prev: dict[str, int] = prev, every: dict[str, int] = every,
                     ) -> float:
                ps = [prev[p] for p in graph.predecessors(node) if p in prev]
                ps = ps or [every[p] for p in graph.predecessors(node) if p in every]
                return float(np.mean(ps)) if ps else 0.0

            columns[c].sort(key=bary)
    tallest = max(len(v) for v in columns.values())
    pos = {}
    for x, c in enumerate(keys):
        nodes = columns[c]
        offset = (tallest - len(nodes)) / 2.0
        for y, node in enumerate(nodes):
            pos[node] = (float(x), -(offset + y))
    return pos


def draw_layered(
    graph: nx.DiGraph,
    path: Path,
    *,
    title: str,
    notes: Mapping[str, str] | None = None,
) -> None:
    """A layered drawing of a graph whose nodes carry a ``layer`` attribute.

    Parameters
    ----------
    graph : networkx.DiGraph
        Components, variables and residuals.
    path : pathlib.Path
        PNG written.
    title : str
        Title.
    notes : Mapping[str, str], optional
        Extra text shown beside some nodes (such as their priors).
    """
    from matplotlib.patches import FancyArrowPatch

    layers = nx.get_node_attributes(graph, "layer")
    pos = _layer_positions(graph)
    n_cols = int(max(x for x, _ in pos.values())) + 1
    n_rows = int(max(-y for _, y in pos.values())) + 1
    notes = notes or {}
    longest = max(len(n) + len(notes.get(n, "")) for n in graph.nodes)
    col_width = max(1.6, 0.075 * longest + 0.9)  # inches per column
    with _style():
        fig = _new_figure(col_width * n_cols + 0.4, 0.36 * n_rows + 1.0)
        fig.set_layout_engine("none")
        ax = fig.add_axes((0.01, 0.01, 0.98, 0.90))
        boxes = {}
        for node, (x, y) in pos.items():
            colour = _LAYER_COLOURS.get(layers.get(node, ""), "#555555")
            label = node + (f"  {notes[node]}" if node in notes else "")
            text = ax.text(x, y, label, ha="center", va="center", fontsize=7.5, zorder=3,
                           bbox={"boxstyle": "round,pad=0.3", "facecolor": "white",
                                 "edgecolor": colour, "linewidth": 1.2})
            boxes[node] = text
        names = {0: "components", n_cols - 1: "residuals"}
        for x in range(n_cols):
            ax.text(x, 0.75, names.get(x, "variables"), ha="center", va="bottom",
                    fontsize=8.5, fontweight="bold", color="#333333")
        ax.set_xlim(-0.5, n_cols - 0.5)
        ax.set_ylim(-(n_rows - 1) - 1.2, 1.2)
        ax.axis("off")
        ax.set_title(title)
        fig.canvas.draw()  # sizes the label boxes, which clip the arrows below
        for u, v in graph.edges:
            (x0, y0), (x1, y1) = pos[u], pos[v]
            if x1 == x0:  # variable to variable, in one column
                rad = -0.6
            else:
                rad = 0.0 if x1 - x0 <= 1 else 0.15 * (1 if y1 >= y0 else -1)
            ax.add_patch(FancyArrowPatch(
                (x0, y0), (x1, y1), arrowstyle="-|>", mutation_scale=8,
                color="#7a7a7a", linewidth=0.7, alpha=0.85, shrinkA=1, shrinkB=1,
                patchA=boxes[u].get_bbox_patch(), patchB=boxes[v].get_bbox_patch(),
                connectionstyle=f"arc3,rad={rad}", zorder=1,
            ))
        _save(fig, path)
