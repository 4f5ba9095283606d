"""Drawings of bond graphs: element labels, half-arrows, causal strokes, capsule boxes.

matplotlib is an optional dependency of the core and is imported inside the functions,
on an Agg canvas and without pyplot, so ``import bg_core`` never imports it and no global
figure state is touched.  The plots of simulated signals (:func:`plot_signals`) are
re-exported here from :mod:`bg_core._draw_signals`.

The bond-graph layout is pure Python (:mod:`bg_core._draw_layout` and
:mod:`bg_core._draw_rows`, on the types of :mod:`bg_core._draw_geometry`).  It is a
layered (Sugiyama-style) drawing of the *junction skeleton* (junctions, two-ports and
fields) along the power flow:

1. one-port elements (sources, R, C, I) are *satellites* of the element they are bonded to
   and are drawn next to it, not laid out on their own;
2. the skeleton is layered by longest path from the main supply (the first source that
   delivers power, with its sibling phases), oriented breadth-first so the drawing reads
   left to right from the supply whatever the bond directions, with dummy points on bonds
   that span several layers;
3. layers are ordered by barycentre sweeps to reduce crossings, with the elements of a
   capsule kept together, and placed vertically by a linear program that minimises the
   vertical run of the bonds (chains come out straight, fans centred) under separation
   constraints, including "capsules that share columns are stacked apart";
4. the supplying source goes left of the first junction, a load (source or resistor) right
   of the last one, and the other satellites above and below their junction, fanned out
   when there are several and moved off diagonal bonds; sensors go beside what they
   measure, on a dashed signal line;
5. bonds meet a junction within +-40 degrees of the horizontal and at least 38 degrees
   apart (bent in the middle of the column gap if need be), and end far enough from a
   busy junction that neighbouring strokes stay apart;
6. a long band is wrapped into rows, like lines of text, preferably where one bond (and a
   capsule boundary) is cut; a cut bond returns through a channel between the rows;
   parts of the model that are not connected are packed in shelves below the largest;
7. elements of a capsule (``motor.L_s``) are shaded in one box per capsule and row,
   nested for nested capsules, titled with the capsule name and labelled without the
   prefix inside it; instances of one capsule (``drive1``, ``drive2``) share a colour.

Everything is measured in inches with the real font metrics, so labels do not overlap and
the figure grows with the model.

References
----------
.. [1] D. C. Karnopp, D. L. Margolis, R. C. Rosenberg, *System Dynamics*, 5th ed., Wiley,
   2012, ch. 4-5 (half-arrow and causal-stroke notation).
.. [2] K. Sugiyama, S. Tagawa, M. Toda, "Methods for visual understanding of hierarchical
   system structures", IEEE Trans. SMC 11(2), 1981, pp. 109-125.
"""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from bg_core._draw_canvas import measure, new_figure, save_figure
from bg_core._draw_geometry import (
    GROUP_PAD,
    LANE,
    Box,
    Point,
    ancestors,
    capsule_kind,
    clip,
    local,
)
from bg_core._draw_geometry import group_of as capsule_of
from bg_core._draw_layout import Layouter
from bg_core._draw_signals import plot_signals
from bg_core.causality import CausalAssignment, assign_causality
from bg_core.exceptions import BondGraphWarning, CausalityConflictError, DataError
from bg_core.graph import BondGraph
from bg_core.types import JUNCTION_KINDS, Causality, ElementKind

__all__ = ["BondGraphDrawing", "draw_bond_graph", "element_label", "plot_signals"]

# -- geometry, in inches ------------------------------------------------------------------
_FONT = 9.0  # element labels, pt
_SENSOR_FONT = 8.0
_GROUP_FONT = 7.5
_BOND_FONT = 6.0
_BARB = 0.10  # half-arrow barb length
_BARB_ANGLE = math.radians(32.0)
_STROKE = 0.07  # half-length of a causal stroke
_MARGIN = 0.25

_SENSOR_COLOR = "#1f4e9c"
_DERIVATIVE_COLOR = "#c0392b"
_GROUP_COLORS = ("#4c72b0", "#dd8452", "#55a868", "#c44e52", "#8172b3", "#937860",
                 "#da8bc3", "#8c8c8c", "#ccb974", "#64b5cd")



def element_label(kind: ElementKind | str, name: str) -> str:
    """The label an element gets in a drawing: ``"R:R_a"``, or ``"0"``/``"1"`` for junctions.

    Parameters
    ----------
    kind : ElementKind or str
        Element type.
    name : str
        Name to show (the element name, or its local name inside a capsule box).

    Returns
    -------
    str
        The label.

    Examples
    --------
    >>> element_label("GY", "K"), element_label("1", "j_a")
    ('GY:K', '1')
    """
    k = ElementKind(kind)
    return k.value if k in JUNCTION_KINDS else f"{k.value}:{name}"


@dataclass(frozen=True, slots=True, eq=False)
class BondGraphDrawing:
    """The artists of a bond-graph drawing, attached to the figure as ``fig.bg_drawing``.

    Parameters
    ----------
    labels : mapping of str to matplotlib.text.Text
        Element name to its label.
    bonds : mapping of str to matplotlib.lines.Line2D
        Bond name to its line (a polyline for bonds routed between rows).
    half_arrows : mapping of str to matplotlib.lines.Line2D
        Bond name to its half-arrow barb, at the head end.
    strokes : mapping of str to matplotlib.lines.Line2D
        Bond name to its causal stroke (empty when drawn without causality).
    sensors : mapping of str to matplotlib.text.Text
        Sensor name to its ``De:``/``Df:`` label.
    signals : mapping of str to matplotlib.lines.Line2D
        Sensor name to its dashed signal line.
    groups : mapping of str to tuple of matplotlib.patches.Patch
        Capsule prefix to its shaded boxes (one per row it occupies).
    bond_names : mapping of str to matplotlib.text.Text
        Bond name to its small name label, when drawn.
    positions : mapping of str to tuple of float
        Element and sensor label centres, in inches from the lower-left corner.
    paths : mapping of str to tuple of tuple of float
        Bond name to the drawn polyline, tail to head, in inches.
    """

    labels: Mapping[str, Any]
    bonds: Mapping[str, Any]
    half_arrows: Mapping[str, Any]
    strokes: Mapping[str, Any]
    sensors: Mapping[str, Any]
    signals: Mapping[str, Any]
    groups: Mapping[str, tuple[Any, ...]]
    bond_names: Mapping[str, Any]
    positions: Mapping[str, tuple[float, float]]
    paths: Mapping[str, tuple[tuple[float, float], ...]]


# =========================================================================================
def draw_bond_graph(
    bg: BondGraph,
    ca: CausalAssignment | None = None,
    path: str | os.PathLike[str] | None = None,
    *,
    title: str | None = None,
    layout: str = "auto",
    causality: bool = True,
    capsules: bool = True,
    bond_names: bool | None = None,
    junction_names: bool = False,
) -> Any:
    """Draw a bond graph as an engineer does: labels, half-arrows, causal strokes.

    Elements are drawn as their labels (``Se:U``, ``R:R_a``, ``GY:K``, ``0``, ``1``), bonds
    as lines with a half-arrow at the head end (the direction of positive power) and a
    causal stroke across the end where the effort is received.  Storage elements in
    derivative causality are labelled in red.  Sensors are ``De:name``/``Df:name`` labels
    on a dashed signal line.  Elements of a capsule are shaded in a box titled with the
    capsule prefix.  The layout is described in the module docstring.

    Parameters
    ----------
    bg : BondGraph
        The model (validated).
    ca : CausalAssignment, optional
        Causality to draw; by default :func:`~bg_core.causality.assign_causality` with
        integral preference.  If that finds a conflict the graph is drawn without strokes,
        with a :class:`~bg_core.exceptions.BondGraphWarning`.
    path : str or path-like, optional
        File to write, ``.png``, ``.svg`` or ``.pdf`` (SVG keeps the labels as text).
    title : str, optional
        Figure title; the model name by default.
    layout : {"auto", "layered"}
        ``"auto"``: layered along the power flow, wrapped into rows when the band is long;
        ``"layered"``: one band, never wrapped.
    causality : bool
        Draw causal strokes (False: an acausal bond graph).
    capsules : bool
        Shade capsules and label their elements by local name.
    bond_names : bool, optional
        Write bond names (``b1``, ...) next to the bonds; by default for models of up to
        30 bonds.
    junction_names : bool
        Label junctions ``1:j_a`` instead of ``1``.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (Agg canvas, not registered with pyplot).  Its attribute
        ``bg_drawing`` is a :class:`BondGraphDrawing` with the artists.

    Raises
    ------
    DataError
        If ``layout`` is unknown, ``ca`` lacks a bond of ``bg``, or ``path`` has another
        suffix.

    Examples
    --------
    >>> from bg_core.examples import load_example
    >>> fig = draw_bond_graph(load_example("dc_motor"))
    >>> len(fig.bg_drawing.strokes), fig.bg_drawing.labels["K"].get_text()
    (8, 'GY:K')

    References
    ----------
    .. [1] D. C. Karnopp, D. L. Margolis, R. C. Rosenberg, *System Dynamics*, 5th ed.,
       Wiley, 2012, sec. 4.1 and 5.1.
    """
    from matplotlib.lines import Line2D
    from matplotlib.patches import FancyBboxPatch, Polygon

    if layout not in ("auto", "layered"):
        raise DataError(f"layout {layout!r}: expected 'auto' or 'layered'")
    if causality and ca is None:
        try:
            ca = assign_causality(bg)
        except CausalityConflictError as err:
            warnings.warn(f"model {bg.name!r}: drawn without causal strokes: {err}",
                          BondGraphWarning, stacklevel=2)
            ca = None
    if causality and ca is not None:
        missing = [b.name for b in bg.bonds if b.name not in ca.causality]
        if missing:
            raise DataError(f"causal assignment has no bond {missing[0]!r} of model "
                            f"{bg.name!r} (was it made for another model?)")
    strokes_on = causality and ca is not None
    if bond_names is None:
        bond_names = len(bg.bonds) <= 30

    fig = new_figure(8.0, 6.0)
    size = measure(fig)
    group_of = capsule_of if capsules else (lambda _n: None)
    labels: dict[str, str] = {}
    for n, el in bg.elements.items():
        shown = local(n) if group_of(n) is not None else n
        text = element_label(el.kind, shown)
        if junction_names and el.kind in JUNCTION_KINDS:
            text = f"{el.kind.value}:{shown}"
        labels[n] = text
    for sname, sensor in bg.sensors.items():
        shown = local(sname) if group_of(sname) is not None else sname
        labels[f"sensor:{sname}"] = f"{sensor.kind.value}:{shown}"

    def box_size(text: str) -> tuple[float, float]:
        return size(text, _FONT, "normal")

    sizes = {k: (size(v, _SENSOR_FONT, "normal") if k.startswith("sensor:") else box_size(v))
             for k, v in labels.items()}
    lay = Layouter(bg, lambda t: sizes[t] if t in sizes else box_size(t),
                    wrap=layout == "auto", group_of=group_of).run(
        {k: k for k in labels})

    title = bg.name if title is None else title
    subtitle_parts = [f"{len(bg.elements)} elements", f"{len(bg.bonds)} bonds"]
    if bg.sensors:
        subtitle_parts.append(f"{len(bg.sensors)} sensor{'s' if len(bg.sensors) != 1 else ''}")
    if strokes_on and ca is not None:
        subtitle_parts.append(f"{ca.preference.value} causality")
        if ca.derivative:
            subtitle_parts.append(f"{len(ca.derivative)} in derivative causality")
    subtitle = " · ".join(subtitle_parts)
    notes = ["half-arrow: positive power"]
    if strokes_on:
        notes.append("stroke: the end that receives the effort")
    if bg.sensors:
        notes.append("dashed: sensor signal")
    if strokes_on and ca is not None and ca.derivative:
        notes.append("red: storage in derivative causality")
    note = " · ".join(notes)
    t_h = size(title, 11.0, "bold")[1]
    s_w, s_h = size(subtitle, 8.0, "normal")
    n_w, n_h = size(note, 7.0, "normal")
    head = _MARGIN + t_h + 0.06 + s_h + 0.22
    foot = 0.18 + n_h + _MARGIN
    width = max(lay.width + 2 * _MARGIN + 2 * LANE, n_w + 2 * _MARGIN,
                size(title, 11.0, "bold")[0] + 2 * _MARGIN, s_w + 2 * _MARGIN, 4.0)
    height = lay.height + head + foot
    x_off = (width - lay.width) / 2
    fig.set_size_inches(width, height)
    ax = fig.add_axes((0.0, 0.0, 1.0, 1.0))
    ax.set_xlim(0.0, width)
    ax.set_ylim(0.0, height)
    ax.set_axis_off()

    def pos(p: Point) -> Point:
        return (p[0] + x_off, height - head - p[1])

    boxes = {k: Box(k, b.w, b.h, *pos((b.x, b.y))) for k, b in lay.boxes.items()}
    fig.text(_MARGIN / width, 1 - _MARGIN / height, title, ha="left", va="top",
             fontsize=11, fontweight="bold")
    fig.text(_MARGIN / width, 1 - (_MARGIN + t_h + 0.06) / height, subtitle, ha="left",
             va="top", fontsize=8, color="0.35")
    fig.text(_MARGIN / width, _MARGIN / height, note, ha="left", va="bottom", fontsize=7,
             color="0.4")

    derivative = set(ca.derivative) if strokes_on and ca is not None else set()
    label_art: dict[str, Any] = {}
    sensor_art: dict[str, Any] = {}
    for k, text in labels.items():
        lb = boxes[k]
        if k.startswith("sensor:"):
            sensor_art[k[7:]] = ax.text(lb.x, lb.y, text, ha="center", va="center",
                                        fontsize=_SENSOR_FONT, color=_SENSOR_COLOR,
                                        parse_math=False, zorder=4)
        else:
            el = bg.elements[k]
            label_art[k] = ax.text(
                lb.x, lb.y, text, ha="center", va="center", fontsize=_FONT, parse_math=False,
                color=_DERIVATIVE_COLOR if k in derivative else "black",
                fontweight="bold" if el.kind in JUNCTION_KINDS else "normal", zorder=4)

    bond_art: dict[str, Any] = {}
    arrow_art: dict[str, Any] = {}
    stroke_art: dict[str, Any] = {}
    name_art: dict[str, Any] = {}
    paths: dict[str, tuple[Point, ...]] = {}
    taken = [(lb.x - lb.w / 2, lb.y - lb.h / 2, lb.x + lb.w / 2, lb.y + lb.h / 2)
             for lb in boxes.values()]
    # parallel bonds between the same two elements are drawn side by side
    pair_count: dict[frozenset[str], int] = {}
    pair_index: dict[str, int] = {}
    for b in bg.bonds:
        key = frozenset((b.tail.element, b.head.element))
        pair_index[b.name] = pair_count.get(key, 0)
        pair_count[key] = pair_index[b.name] + 1
    radius = _junction_radii(bg, {b.name: [pos(p) for p in lay.bond_paths[b.name]]
                                  for b in bg.bonds}, ca if strokes_on else None)
    for b in bg.bonds:
        raw = [pos(p) for p in lay.bond_paths[b.name]]
        npair = pair_count[frozenset((b.tail.element, b.head.element))]
        if npair > 1 and len(raw) == 2:
            (ax_, ay_), (bx_, by_) = raw
            ln = math.hypot(bx_ - ax_, by_ - ay_) or 1.0
            nx_, ny_ = -(by_ - ay_) / ln, (bx_ - ax_) / ln
            if b.tail.element > b.head.element:
                nx_, ny_ = -nx_, -ny_
            off = (pair_index[b.name] - (npair - 1) / 2) * 0.09
            raw = [(ax_ + off * nx_, ay_ + off * ny_), (bx_ + off * nx_, by_ + off * ny_)]
        pts = list(raw)
        pts[0] = clip(raw[0], raw[1], boxes.get(b.tail.element), radius.get(b.tail.element, 0))
        pts[-1] = clip(raw[-1], raw[-2], boxes.get(b.head.element),
                        radius.get(b.head.element, 0))
        paths[b.name] = tuple(pts)
        bond_art[b.name] = ax.add_artist(Line2D([p[0] for p in pts], [p[1] for p in pts],
                                              color="black", linewidth=1.0, zorder=2,
                                              solid_capstyle="butt"))
        # half-arrow: one barb at the head, on the left of the direction of power
        (px, py), (qx, qy) = pts[-2], pts[-1]
        ln = math.hypot(qx - px, qy - py) or 1.0
        ux, uy = (qx - px) / ln, (qy - py) / ln
        nx_, ny_ = -uy, ux
        barb_x = qx - _BARB * math.cos(_BARB_ANGLE) * ux + _BARB * math.sin(_BARB_ANGLE) * nx_
        barb_y = qy - _BARB * math.cos(_BARB_ANGLE) * uy + _BARB * math.sin(_BARB_ANGLE) * ny_
        arrow_art[b.name] = ax.add_artist(Line2D([qx, barb_x], [qy, barb_y], color="black",
                                               linewidth=1.0, zorder=2,
                                               solid_capstyle="round"))
        if strokes_on and ca is not None:
            at_head = ca.causality[b.name] is Causality.HEAD
            (sx, sy), (rx, ry) = (pts[-1], pts[-2]) if at_head else (pts[0], pts[1])
            ln = math.hypot(rx - sx, ry - sy) or 1.0
            mx, my = -(ry - sy) / ln, (rx - sx) / ln
            stroke_art[b.name] = ax.add_artist(Line2D(
                [sx - _STROKE * mx, sx + _STROKE * mx], [sy - _STROKE * my, sy + _STROKE * my],
                color="black", linewidth=1.3, zorder=2, solid_capstyle="butt"))
        if bond_names:
            name_art[b.name] = _bond_name(ax, b.name, pts, size, taken)

    signal_art: dict[str, Any] = {}
    for sname, raw in lay.signal_paths.items():
        p0, p1 = pos(raw[0]), pos(raw[1])
        a = clip(p0, p1, boxes.get(bg.sensors[sname].at))
        z = clip(p1, p0, boxes[f"sensor:{sname}"])
        signal_art[sname] = ax.add_artist(Line2D([a[0], z[0]], [a[1], z[1]],
                                               color=_SENSOR_COLOR, linewidth=0.9,
                                               linestyle=(0, (3, 2)), zorder=2))
        ln = math.hypot(z[0] - a[0], z[1] - a[1]) or 1.0
        ux, uy = (z[0] - a[0]) / ln, (z[1] - a[1]) / ln
        tri = [z, (z[0] - 0.08 * ux - 0.03 * uy, z[1] - 0.08 * uy + 0.03 * ux),
               (z[0] - 0.08 * ux + 0.03 * uy, z[1] - 0.08 * uy - 0.03 * ux)]
        ax.add_artist(Polygon(tri, closed=True, facecolor=_SENSOR_COLOR, edgecolor="none",
                             zorder=2))

    segments = [(p, q) for pts in paths.values() for p, q in zip(pts, pts[1:], strict=False)]
    for line in signal_art.values():
        xs, ys = line.get_data()
        segments.append(((xs[0], ys[0]), (xs[1], ys[1])))
    # capsule boxes, one per row a capsule occupies; a capsule's box encloses its inner ones
    group_art: dict[str, list[Any]] = {}
    names = sorted({cap for n in bg.elements if (g := group_of(n)) is not None
                    for cap in ancestors(g)})
    # instances of one capsule (drive1, drive2) share a colour
    kinds = list(dict.fromkeys(capsule_kind(g) for g in names))
    colour = {g: _GROUP_COLORS[kinds.index(capsule_kind(g)) % len(_GROUP_COLORS)]
              for g in names}
    title_h = size("Ag", _GROUP_FONT, "bold")[1]
    for members in lay.rows:
        by: dict[str, list[str]] = {}
        for m in members:
            g = group_of(m)
            for cap in ancestors(g) if g is not None else []:
                by.setdefault(cap, []).append(m)
        for sname, sensor in bg.sensors.items():
            g = group_of(sname)
            if g is not None and sensor.at in members:
                for cap in ancestors(g):
                    by.setdefault(cap, []).append(f"sensor:{sname}")
        rect: dict[str, tuple[float, float, float, float]] = {}
        for g in sorted(by, key=lambda g: -g.count(".")):  # inner capsules first
            ms = by[g]
            parts = [(boxes[m].x - boxes[m].w / 2, boxes[m].y - boxes[m].h / 2,
                      boxes[m].x + boxes[m].w / 2, boxes[m].y + boxes[m].h / 2) for m in ms]
            parts += [r for h, r in rect.items() if h.startswith(g + ".")]
            x0 = min(p[0] for p in parts) - GROUP_PAD
            y0 = min(p[1] for p in parts) - GROUP_PAD
            x1 = max(p[2] for p in parts) + GROUP_PAD
            y1 = max(p[3] for p in parts) + GROUP_PAD + title_h
            rect[g] = (x0, y0, x1, y1)
        for g in sorted(rect, key=lambda g: g.count(".")):  # outer boxes underneath
            x0, y0, x1, y1 = rect[g]
            level = g.count(".")
            patch = FancyBboxPatch((x0, y0), x1 - x0, y1 - y0,
                                   boxstyle="round,pad=0,rounding_size=0.06",
                                   facecolor=colour[g], edgecolor="none", alpha=0.10,
                                   zorder=0.1 * level)
            edge = FancyBboxPatch((x0, y0), x1 - x0, y1 - y0,
                                  boxstyle="round,pad=0,rounding_size=0.06",
                                  facecolor="none", edgecolor=colour[g], alpha=0.7,
                                  linewidth=0.8, zorder=0.1 * level + 0.05)
            ax.add_artist(patch)
            ax.add_artist(edge)
            parent = g.rsplit(".", 1)[0] if level else None
            shown = g[len(parent) + 1:] if parent in rect else g
            tw, th = size(shown, _GROUP_FONT, "bold")
            spots = [(x0 + 0.05, "left"), (x1 - 0.05, "right")]

            def hits(spot: tuple[float, str], tw: float = tw, th: float = th,
                     y1: float = y1) -> int:
                left = spot[0] if spot[1] == "left" else spot[0] - tw
                r = (left - 0.02, y1 - 0.03 - th, left + tw + 0.02, y1 - 0.03)
                return sum(_segment_in_rect(p, q, r) for p, q in segments)

            spot = min(spots, key=hits)
            ax.text(spot[0], y1 - 0.03, shown, ha=spot[1], va="top", fontsize=_GROUP_FONT,
                    fontstyle="italic", fontweight="bold", color=colour[g], parse_math=False,
                    zorder=1)
            group_art.setdefault(g, []).extend([patch, edge])

    fig.bg_drawing = BondGraphDrawing(
        labels=label_art, bonds=bond_art, half_arrows=arrow_art, strokes=stroke_art,
        sensors=sensor_art, signals=signal_art,
        groups={g: tuple(v) for g, v in group_art.items()}, bond_names=name_art,
        positions={k: (b.x, b.y) for k, b in boxes.items()}, paths=paths)
    if path is not None:
        save_figure(fig, path, ("png", "svg", "pdf"))
    return fig


def _junction_radii(bg: BondGraph, raw: Mapping[str, list[Point]],
                    ca: CausalAssignment | None) -> dict[str, float]:
    """How far from a busy junction its bonds end, so neighbouring strokes stay apart.

    Two strokes of half-length s on bonds ``g`` apart do not touch beyond radius
    ``s / tan(g / 2)``; only gaps next to an end that carries a barb or a stroke count.
    Capped at 0.17 in.
    """
    out = {}
    for n, el in bg.elements.items():
        if el.kind not in JUNCTION_KINDS:
            continue
        ends = []
        for b in bg.bonds_of(n):
            p = raw[b.name]
            at_tail = b.tail.element == n
            a, c = (p[0], p[1]) if at_tail else (p[-1], p[-2])
            stroke_here = ca is not None and (
                (ca.causality[b.name] is Causality.TAIL) == at_tail)
            ends.append((math.atan2(c[1] - a[1], c[0] - a[0]), stroke_here or not at_tail))
        ends.sort()
        gap = math.pi
        for i, (a1, d1) in enumerate(ends):
            a2, d2 = ends[(i + 1) % len(ends)]
            if len(ends) > 1 and (d1 or d2):
                gap = min(gap, (a2 - a1) % (2 * math.pi) or 2 * math.pi)
        gap = max(gap, math.radians(20.0))
        out[n] = min(0.17, _STROKE / math.tan(gap / 2))
    return out


def _bond_name(ax: Any, name: str, pts: Sequence[Point],
               size: Callable[[str, float, str], tuple[float, float]],
               taken: list[tuple[float, float, float, float]]) -> Any:
    """Write a bond's name beside its longest segment, where it overlaps nothing."""
    w, h = size(name, _BOND_FONT, "normal")
    segs = sorted(zip(pts, pts[1:], strict=False),
                  key=lambda s: -math.hypot(s[1][0] - s[0][0], s[1][1] - s[0][1]))
    (px, py), (qx, qy) = segs[0]
    ln = math.hypot(qx - px, qy - py) or 1.0
    ux, uy = (qx - px) / ln, (qy - py) / ln
    best = None
    for frac in (0.5, 0.35, 0.65):
        mx, my = px + frac * (qx - px), py + frac * (qy - py)
        for side in (-1.0, 1.0):  # the barb is on the left: prefer the right
            d = 0.045 + (abs(uy) * w + abs(ux) * h) / 2
            cx, cy = mx + side * -uy * -d, my + side * ux * -d
            rect = (cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2)
            if not any(_overlap(rect, o) for o in taken):
                best = (cx, cy, rect)
                break
        if best:
            break
    if best is None:
        mx, my = px + 0.5 * (qx - px), py + 0.5 * (qy - py)
        d = 0.045 + (abs(uy) * w + abs(ux) * h) / 2
        best = (mx + uy * d, my - ux * d, (0.0, 0.0, 0.0, 0.0))
    taken.append(best[2])
    return ax.text(best[0], best[1], name, ha="center", va="center", fontsize=_BOND_FONT,
                   color="0.45", parse_math=False, zorder=3)


def _segment_in_rect(p: Point, q: Point, r: tuple[float, float, float, float]) -> bool:
    """Whether segment pq meets rectangle ``r = (x0, y0, x1, y1)`` (Liang-Barsky)."""
    t0, t1 = 0.0, 1.0
    for d, lo, hi, s in ((q[0] - p[0], r[0], r[2], p[0]), (q[1] - p[1], r[1], r[3], p[1])):
        if abs(d) < 1e-12:
            if not lo <= s <= hi:
                return False
            continue
        a, b = (lo - s) / d, (hi - s) / d
        t0, t1 = max(t0, min(a, b)), min(t1, max(a, b))
        if t0 > t1:
            return False
    return True


def _overlap(a: tuple[float, float, float, float], b: tuple[float, float, float, float]) -> bool:
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]
