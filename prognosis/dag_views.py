"""Views of a propagation DAG for reports: its edge table and its layered drawing.

Both accept a :class:`~prognosis.dag.PropagationDAG` or the networkx graph of
:func:`prognosis.propagation.propagation_dag`; both are re-exported by
:mod:`prognosis.propagation`.

References
----------
.. [1] K. Sugiyama, S. Tagawa, M. Toda, "Methods for visual understanding of hierarchical
   system structures", *IEEE Trans. SMC* 11(2) (1981) 109-125 (layered drawing,
   barycentre ordering).
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from os import PathLike
from pathlib import Path
from typing import Any

import networkx as nx

from prognosis.dag import PropagationDAG, as_digraph
from prognosis.exceptions import NetworkSpecificationError

__all__ = ["dag_to_frame", "draw_propagation_dag"]

_LAYER_ORDER = {"component": 0, "variable": 1, "residual": 2}


def dag_to_frame(dag: PropagationDAG | nx.DiGraph) -> Any:
    """The edges of a propagation DAG as a table, for reports.

    Parameters
    ----------
    dag : PropagationDAG or networkx.DiGraph
        A propagation DAG (:func:`~prognosis.propagation.build_propagation_dag`,
        :func:`~prognosis.propagation.propagation_dag`).

    Returns
    -------
    pandas.DataFrame
        One row per edge, in layer order: ``source``, ``target``, ``source_layer``,
        ``target_layer``, ``kind``, ``n_paths`` (supporting causal paths), ``faults`` and
        ``elements`` (comma-separated).

    Examples
    --------
    >>> from bg_core.arr import derive_arrs
    >>> from bg_core.examples import load_example
    >>> from prognosis.propagation import propagation_dag
    >>> dag = propagation_dag(derive_arrs(load_example("dc_motor")))
    >>> dag_to_frame(dag).iloc[0].to_dict()  # doctest: +NORMALIZE_WHITESPACE
    {'source': 'armature', 'target': 'ARR_j_a', 'source_layer': 'component',
     'target_layer': 'residual', 'kind': 'path', 'n_paths': 2, 'faults': 'Ra, La',
     'elements': 'R_a, j_a, L_a'}
    """
    dag = as_digraph(dag)
    import pandas as pd

    rank = {n: (_LAYER_ORDER.get(str(a), 9), i)
            for i, (n, a) in enumerate(dag.nodes(data="layer"))}
    rows = []
    for u, w, a in sorted(dag.edges(data=True), key=lambda e: (rank[e[0]], rank[e[1]])):
        rows.append({
            "source": u, "target": w,
            "source_layer": dag.nodes[u].get("layer"), "target_layer": dag.nodes[w].get("layer"),
            "kind": a.get("kind", "path"), "n_paths": len(a.get("paths", ())),
            "faults": ", ".join(a.get("faults", ())),
            "elements": ", ".join(a.get("elements", ())),
        })
    columns = ["source", "target", "source_layer", "target_layer", "kind", "n_paths",
               "faults", "elements"]
    return pd.DataFrame(rows, columns=columns)


def _columns(dag: nx.DiGraph) -> dict[str, int]:
    """Column of each node: components 0, variables by depth, residuals last."""
    layer = dict(dag.nodes(data="layer"))
    col: dict[str, int] = {}
    for n in nx.topological_sort(dag):
        if layer[n] == "component":
            col[n] = 0
        elif layer[n] == "variable":
            col[n] = 1 + max((col[p] for p in dag.predecessors(n)), default=0)
    last = 1 + max((c for n, c in col.items() if layer[n] == "variable"), default=0)
    for n in dag.nodes:
        if layer[n] == "residual":
            col[n] = last
    return col


def _order(dag: nx.DiGraph, col: Mapping[str, int], sweeps: int = 6) -> dict[str, float]:
    """Row of each node: barycentre sweeps from the input order (Sugiyama et al.)."""
    ncol = max(col.values()) + 1
    cols: list[list[str]] = [[n for n in dag.nodes if col[n] == k] for k in range(ncol)]
    pos = {n: float(i) for c in cols for i, n in enumerate(c)}
    und = dag.to_undirected(as_view=True)

    def sweep(order: range) -> None:
        for k in order:
            def bary(n: str, k: int = k) -> tuple[float, float]:
                nb = [pos[m] for m in und.neighbors(n) if col[m] != k]
                return (sum(nb) / len(nb) if nb else pos[n], pos[n])
            cols[k].sort(key=bary)
            for i, n in enumerate(cols[k]):
                pos[n] = float(i)

    for _ in range(sweeps):
        sweep(range(1, ncol))
        sweep(range(ncol - 2, -1, -1))
    row = {n: (len(c) - 1) / 2.0 - i for c in cols for i, n in enumerate(c)}
    # Stagger successive variable columns up and down, so that a chain of variables
    # (one per column) does not lie on one line hidden behind its own boxes.
    if ncol > 3:
        for k in range(1, ncol - 1):
            for n in cols[k]:
                row[n] += 0.75 if k % 2 else -0.75
    return row


_FILL = {"component": "#f6c6a8", "variable": "#b9d7f0", "residual": "#c5e8b7"}


_EDGE = {"component": "#c0622d", "variable": "#2f6fa7", "residual": "#3c8a2e"}


def draw_propagation_dag(
    dag: PropagationDAG | nx.DiGraph,
    path: str | PathLike[str],
    *,
    posterior: Mapping[str, float] | None = None,
    title: str | None = None,
    highlight: Sequence[tuple[Sequence[str], float]] | None = None,
) -> Path:
    """Draw a propagation DAG in layers: components left, variables middle, residuals right.

    Columns follow the layers (variables by their depth in the DAG), rows are ordered by
    barycentre sweeps to limit crossings; nodes are coloured by layer, or, with
    ``posterior``, by probability (white to red) with the value printed.

    Parameters
    ----------
    dag : PropagationDAG or networkx.DiGraph
        A propagation DAG (:func:`~prognosis.propagation.propagation_dag`) or any DAG
        whose nodes carry ``layer``.
    path : str or path-like
        Output file; the format follows the suffix (``.png``, ``.svg``, ``.pdf``).
    posterior : mapping of str to float, optional
        Node to a probability in [0, 1] (``P(faulty)`` for a component, ``P(alarm)`` for a
        residual, ``P(abnormal)`` for a variable).
    title : str, optional
        Figure title (default: ``Fault propagation: <model>``).
    highlight : sequence of (sequence of str, float), optional
        Ranked propagation paths to emphasise, each its nodes (component to residual,
        consecutive nodes joined by an edge) and its probability, most probable first
        (the ``path`` column of :func:`prognosis.inference.propagation_paths` split at
        ``" -> "``).  Their edges are drawn thick in one colour per rank, with the rank
        and probability in the legend; the other edges are faded.

    Returns
    -------
    pathlib.Path
        The file written.

    Raises
    ------
    NetworkSpecificationError
        If the graph is not a layered DAG, ``posterior`` names an unknown node or a value
        outside [0, 1], or the suffix is not a format matplotlib writes.
    ImportError
        If matplotlib is not installed.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from bg_core.arr import derive_arrs
    >>> from bg_core.examples import load_example
    >>> from prognosis.propagation import propagation_dag
    >>> dag = propagation_dag(derive_arrs(load_example("dc_motor")))
    >>> out = draw_propagation_dag(dag, pathlib.Path(tempfile.mkdtemp()) / "dag.png",
    ...                            posterior={"magnet": 0.8})
    >>> out.stat().st_size > 0
    True
    """
    dag = as_digraph(dag)
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
        from matplotlib.patches import FancyArrowPatch, Patch
    except ImportError as err:  # pragma: no cover
        raise ImportError("draw_propagation_dag needs matplotlib (pip install matplotlib)") \
            from err
    from matplotlib import colormaps

    out = Path(path)
    layer = dict(dag.nodes(data="layer"))
    bad = [n for n, a in layer.items() if a not in _FILL]
    if bad or not nx.is_directed_acyclic_graph(dag) or not dag.number_of_nodes():
        raise NetworkSpecificationError(
            f"draw_propagation_dag: expected a non-empty DAG whose nodes have a layer in "
            f"{tuple(_FILL)}, found {'node ' + repr(bad[0]) if bad else 'a cyclic or empty graph'}")
    post = dict(posterior or {})
    for n, p in post.items():
        if n not in dag:
            raise NetworkSpecificationError(f"draw_propagation_dag: posterior names unknown "
                                            f"node {n!r}")
        if not isinstance(p, int | float) or not 0.0 <= float(p) <= 1.0:
            raise NetworkSpecificationError(
                f"draw_propagation_dag: posterior of {n!r} must be a probability in [0, 1], "
                f"found {p!r}")
    ranked: list[tuple[tuple[str, ...], float]] = []
    for nodes, prob in highlight or ():
        nodes = tuple(str(n) for n in nodes)
        missing = [(u, w) for u, w in itertools.pairwise(nodes) if not dag.has_edge(u, w)]
        if len(nodes) < 2 or missing:
            raise NetworkSpecificationError(
                f"draw_propagation_dag: highlighted path {' -> '.join(nodes)!r} is not a "
                f"path of the DAG" + (f" (no edge {missing[0][0]} -> {missing[0][1]})"
                                      if missing else ""))
        ranked.append((nodes, float(prob)))
    on_path: dict[tuple[str, str], int] = {}
    for k, (nodes, _) in enumerate(ranked):
        for edge in itertools.pairwise(nodes):
            on_path.setdefault(edge, k)
    fmt = out.suffix.lstrip(".").lower()
    fig = Figure()
    canvas = FigureCanvasAgg(fig)
    if fmt not in canvas.get_supported_filetypes():
        raise NetworkSpecificationError(
            f"draw_propagation_dag: cannot write {out.name!r}; expected a suffix among "
            f"{', '.join(sorted(canvas.get_supported_filetypes()))}")

    col = _columns(dag)
    row = _order(dag, col)
    ncol = max(col.values()) + 1
    tallest = max(sum(1 for n in dag if col[n] == k) for k in range(ncol))
    dx, dy = 2.7, 0.62
    width, height = 2.4 + dx * (ncol - 1) + 2.0, 1.6 + dy * tallest
    fig.set_size_inches(width, height)
    ax = fig.add_axes((0.0, 0.0, 1.0, 1.0))
    ax.set_xlim(-1.4, dx * (ncol - 1) + 1.4)
    half = dy * tallest / 2.0
    legend_rows = -(-(len(_FILL) + bool(post) + len(ranked)) // 6)  # ceil, 6 per row
    ax.set_ylim(-half - 0.75 - 0.3 * (legend_rows - 1), half + 0.85)
    ax.set_axis_off()
    xy = {n: (dx * col[n], dy * row[n]) for n in dag}
    cmap = colormaps["Reds"]

    labels = {}
    for n in dag:
        text = str(n)
        if layer[n] == "variable" and dag.nodes[n].get("unit"):
            text += f" [{dag.nodes[n]['unit']}]"
        if n in post:
            text += f"\nP={float(post[n]):.2f}"
        fill = cmap(0.1 + 0.75 * float(post[n])) if n in post else _FILL[layer[n]]
        labels[n] = ax.text(
            *xy[n], text, ha="center", va="center", fontsize=8.5, zorder=3,
            color="white" if n in post and float(post[n]) > 0.6 else "black",
            bbox={"boxstyle": "round,pad=0.35", "facecolor": fill,
                  "edgecolor": _EDGE[layer[n]], "linewidth": 1.2})
    palette = [*getattr(colormaps["tab10"], "colors", ()),  # saturated colours only
               *getattr(colormaps["Dark2"], "colors", ())]
    comps = [n for n in dag if layer[n] == "component"]
    colour = {c: palette[i % len(palette)] for i, c in enumerate(comps)}
    rank_colour = [*getattr(colormaps["Set1"], "colors", ())] or ["black"]
    for u, w, a in dag.edges(data=True):
        span = col[w] - col[u]
        rad = 0.0 if span <= 1 else 0.06 * (1 if row[w] >= row[u] else -1)
        c = colour.get(u, _EDGE["variable"])
        width = 0.6 + 0.25 * min(len(a.get("paths", ())), 6)
        alpha = 0.55 if a.get("kind") in ("direct", "fsm") or span > 1 else 0.8
        z = 1
        if ranked:
            rank = on_path.get((u, w))
            if rank is None:
                alpha, c = 0.12, "grey"
            else:
                c, width, alpha, z = rank_colour[rank % len(rank_colour)], 3.2, 0.95, 2
        arrow = FancyArrowPatch(
            xy[u], xy[w], patchA=labels[u].get_bbox_patch(), patchB=labels[w].get_bbox_patch(),
            arrowstyle="-|>", mutation_scale=9 if z == 1 else 14, linewidth=width,
            color=c, alpha=alpha,
            linestyle="--" if a.get("kind") in ("direct", "fsm") else "-",
            connectionstyle=f"arc3,rad={rad}", zorder=z, shrinkA=1, shrinkB=1)
        ax.add_patch(arrow)
    for k, name in ((0, "components"), (max(col.values()), "residuals")):
        ax.text(dx * k, half + 0.45, name, ha="center", fontsize=10, weight="bold",
                color=_EDGE["component" if k == 0 else "residual"])
    if ncol > 2:
        ax.text(dx * (ncol - 1) / 2.0, half + 0.45, "variables", ha="center", fontsize=10,
                weight="bold", color=_EDGE["variable"])
    ax.set_title(title if title is not None
                 else f"Fault propagation: {dag.graph.get('model', '')}".rstrip(": "),
                 y=1.0, pad=-16, fontsize=11)
    handles = [Patch(facecolor=_FILL[k], edgecolor=_EDGE[k], label=k) for k in _FILL]
    if post:
        handles.append(Patch(facecolor=cmap(0.8), edgecolor="black", label="posterior"))
    for k, (_, prob) in enumerate(ranked):
        handles.append(Patch(facecolor=rank_colour[k % len(rank_colour)], edgecolor="none",
                             label=f"path {k + 1}: p={prob:.3g}"))
    ax.legend(handles=handles, loc="lower center", ncol=min(len(handles), 6), fontsize=8,
              frameon=False, bbox_to_anchor=(0.5, 0.0))
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, format=fmt, dpi=130)
    return out
