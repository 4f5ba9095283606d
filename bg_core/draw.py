"""Pictures: bond graphs with half-arrows and causal strokes, and plots of simulated signals.

matplotlib is an optional dependency of the core and is imported inside the functions,
on an Agg canvas and without pyplot, so ``import bg_core`` never imports it and no global
figure state is touched.

The bond-graph layout is pure Python.  It is a layered (Sugiyama-style) drawing of the
*junction skeleton* (junctions, two-ports and fields) along the power flow:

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
import re
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from bg_core.causality import CausalAssignment, assign_causality
from bg_core.exceptions import BondGraphWarning, CausalityConflictError, DataError
from bg_core.graph import BondGraph
from bg_core.types import JUNCTION_KINDS, ONE_PORT_KINDS, SOURCE_KINDS, Causality, ElementKind

__all__ = ["BondGraphDrawing", "draw_bond_graph", "element_label", "plot_signals"]

# -- geometry, in inches ------------------------------------------------------------------
_FONT = 9.0  # element labels, pt
_SENSOR_FONT = 8.0
_GROUP_FONT = 7.5
_BOND_FONT = 6.0
_PAD = 0.035  # gap between a label and the end of its bonds
_SAT_GAP = 0.36  # visible length of a satellite bond (vertical)
_H_GAP = 0.46  # visible length of a bond between columns
_FAN_GAP = 0.16  # between satellites fanned out on one side
_SENSOR_GAP = 0.26  # visible length of a signal line
_TRACK_GAP = 0.26  # between nodes stacked in one layer
_GROUP_PAD = 0.09  # inside a capsule box
_ROW_GAP = 0.34  # between wrapped rows, before return lanes
_LANE = 0.13  # between return lanes
_BARB = 0.10  # half-arrow barb length
_BARB_ANGLE = math.radians(32.0)
_STROKE = 0.07  # half-length of a causal stroke
_MARGIN = 0.25
_MAX_ROW_WIDTH = 15.0  # wrap rows wider than this
_ASPECT = 1.9  # target width/height when wrapping

_SENSOR_COLOR = "#1f4e9c"
_DERIVATIVE_COLOR = "#c0392b"
_GROUP_COLORS = ("#4c72b0", "#dd8452", "#55a868", "#c44e52", "#8172b3", "#937860",
                 "#da8bc3", "#8c8c8c", "#ccb974", "#64b5cd")

#: Satellite order when dealing them above and below a junction.
_SAT_ORDER = {ElementKind.I: 0, ElementKind.C: 1, ElementKind.R: 2, ElementKind.SE: 3,
              ElementKind.SF: 3, ElementKind.MSE: 3, ElementKind.MSF: 3}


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
# Layout (pure Python; sizes come from a measuring function)
# =========================================================================================
Point = tuple[float, float]


@dataclass
class _Box:
    key: str  # element name, "sensor:<name>" or "dummy:<k>"
    w: float
    h: float
    x: float = 0.0
    y: float = 0.0  # y grows downwards during layout


@dataclass
class _Layout:
    boxes: dict[str, _Box]
    bond_paths: dict[str, list[Point]]  # tail centre ... head centre
    signal_paths: dict[str, list[Point]]  # measured element centre -> sensor centre
    rows: list[list[str]]  # real element names placed in each row (for capsule boxes)
    width: float
    height: float


@dataclass
class _Comp:
    """One connected part of the skeleton, laid out on its own."""

    nodes: list[str]  # skeleton nodes in breadth-first order from the root
    root: str
    layer: dict[str, int] = field(default_factory=dict)
    # real and dummy nodes by layer, in drawing order (top to bottom)
    layers: list[list[str]] = field(default_factory=list)
    preds: dict[str, list[str]] = field(default_factory=dict)
    succs: dict[str, list[str]] = field(default_factory=dict)


class _Layouter:
    def __init__(self, bg: BondGraph, size: Callable[[str], tuple[float, float]],
                 wrap: bool, group_of: Callable[[str], str | None]) -> None:
        self.bg = bg
        self.size = size
        self.wrap = wrap
        self.group_of = group_of
        self.boxes: dict[str, _Box] = {}
        self.rel: dict[str, dict[str, Point]] = {}  # node -> satellite key -> offset
        self.ext: dict[str, tuple[float, float, float, float]] = {}  # left, right, up, down
        self.bond_route: dict[str, list[str]] = {}  # bond -> node keys along the skeleton
        self.signal_paths: dict[str, list[Point]] = {}
        self._dummies = 0
        self.group_margin = 0.0
        self.grouped = any(group_of(n) is not None for n in bg.elements)

    def gpath(self, n: str) -> tuple[str, ...]:
        """The capsules around skeleton node ``n``, outermost first (``#n`` if none)."""
        g = self.group_of(n)
        return tuple(_ancestors(g)) if g is not None else (f"#{n}",)

    # -- structure ------------------------------------------------------------------------
    def split(self) -> tuple[list[str], dict[str, str]]:
        """Skeleton nodes and the anchor of each satellite."""
        bg = self.bg
        els = bg.elements
        one_port = {n for n, el in els.items() if el.kind in ONE_PORT_KINDS and bg.bonds_of(n)}
        skeleton = {n for n in els if n not in one_port}
        for b in bg.bonds:  # a one-port bonded to a one-port: one of them anchors the other
            t, h = b.tail.element, b.head.element
            if t in one_port and h in one_port and t not in skeleton and h not in skeleton:
                skeleton.add(t if els[h].kind in SOURCE_KINDS else h)
        anchor = {}
        for n in els:
            if n not in skeleton:
                (b,) = bg.bonds_of(n)
                anchor[n] = b.other(n)
        return [n for n in els if n in skeleton], anchor

    def components(self, skeleton: list[str], anchor: dict[str, str]) -> list[_Comp]:
        bg = self.bg
        sk = set(skeleton)
        adj: dict[str, list[str]] = {n: [] for n in skeleton}
        for b in bg.bonds:
            t, h = b.tail.element, b.head.element
            if t in sk and h in sk:
                adj[t].append(h)
                adj[h].append(t)
        self.adj = adj
        seen: set[str] = set()
        parts: list[set[str]] = []
        for n in skeleton:
            if n in seen:
                continue
            part = {n}
            stack = [n]
            while stack:
                for m in adj[stack.pop()]:
                    if m not in part:
                        part.add(m)
                        stack.append(m)
            seen |= part
            parts.append(part)
        comps = []
        for part in parts:
            roots = self._roots(part, anchor)
            root = roots[0]
            order = list(roots)
            rank = {r: i for i, r in enumerate(roots)}
            i = 0
            while i < len(order):
                for m in adj[order[i]]:
                    if m not in rank:
                        rank[m] = len(order)
                        order.append(m)
                i += 1
            comps.append(_Comp(order, root))
        return comps

    def _roots(self, part: set[str], anchor: dict[str, str]) -> list[str]:
        """Where the drawing starts: the element fed by the main supply.

        The supply is the first source that delivers power (its bond points away from
        it), together with the sources of the same kind in the same capsule or in other
        instances of it (the three phases of a supply); a load or gradient written as a
        source elsewhere is not a root.  Without a supplying source: any source, else an
        element no bond points into, else the first element.
        """
        bg = self.bg
        els = bg.elements
        sources = [n for n, el in els.items() if el.kind in SOURCE_KINDS]

        def at(s: str) -> str:
            return anchor.get(s, s)

        def top(n: str) -> str | None:  # voltage1, voltage2, ... are one kind
            g = self.group_of(n)
            return _capsule_kind(g.split(".")[0]) if g is not None else None

        supplying = [s for s in sources
                     if at(s) in part and bg.bonds_of(s) and bg.bonds_of(s)[0].tail.element == s]
        if supplying:
            first = supplying[0]
            same = [s for s in supplying if top(s) == top(first) and els[s].kind is els[first].kind]
            return list(dict.fromkeys(at(s) for s in same))
        anywhere = [s for s in sources if at(s) in part]
        if anywhere:
            return [at(anywhere[0])]
        ordered = [n for n in els if n in part]
        for n in ordered:
            if not any(b.head.element == n and b.tail.element in part for b in bg.bonds_of(n)):
                return [n]
        return [ordered[0]]

    def layer(self, comp: _Comp) -> None:
        rank = {n: i for i, n in enumerate(comp.nodes)}
        preds: dict[str, list[str]] = {n: [] for n in comp.nodes}
        succs: dict[str, list[str]] = {n: [] for n in comp.nodes}
        edges = []  # (src, dst, bond)
        for b in self.bg.bonds:
            t, h = b.tail.element, b.head.element
            if t in rank and h in rank:
                u, v = (t, h) if rank[t] < rank[h] else (h, t)
                edges.append((u, v, b.name))
        out: dict[str, list[str]] = {n: [] for n in comp.nodes}
        inn: dict[str, list[str]] = {n: [] for n in comp.nodes}
        for u, v, _ in edges:
            out[u].append(v)
            inn[v].append(u)
        layer: dict[str, int] = {}
        for n in comp.nodes:  # breadth-first order is a topological order of this DAG
            layer[n] = max((layer[u] + 1 for u in inn[n]), default=0)
        comp.layer = layer
        depth = max(layer.values()) + 1
        comp.layers = [[] for _ in range(depth)]
        for n in comp.nodes:
            comp.layers[layer[n]].append(n)
        for u, v, bname in edges:
            chain = [u]
            for lv in range(layer[u] + 1, layer[v]):
                d = f"dummy:{self._dummies}"
                self._dummies += 1
                self.boxes[d] = _Box(d, 0.02, 0.02)
                self.ext[d] = (0.01, 0.01, 0.05, 0.05)
                comp.layers[lv].append(d)
                preds[d], succs[d] = [], []
                comp.layer[d] = lv
                chain.append(d)
            chain.append(v)
            for a, c in zip(chain, chain[1:], strict=False):
                succs[a].append(c)
                preds[c].append(a)
            t = self.bg.bond(bname).tail.element
            self.bond_route[bname] = chain if chain[0] == t else chain[::-1]
        comp.preds, comp.succs = preds, succs

    def order(self, comp: _Comp) -> None:
        """Barycentre sweeps; keep the ordering with the fewest crossings."""
        layers = comp.layers

        def crossings(ls: list[list[str]]) -> int:
            total = 0
            for a, b in zip(ls, ls[1:], strict=False):
                pos = {n: i for i, n in enumerate(b)}
                segs = [(i, pos[s]) for i, n in enumerate(a) for s in comp.succs[n]]
                for k, (p1, q1) in enumerate(segs):
                    for p2, q2 in segs[k + 1:]:
                        if (p1 - p2) * (q1 - q2) < 0:
                            total += 1
            return total

        best = [list(x) for x in layers]
        best_c = crossings(best)
        cur = [list(x) for x in layers]
        for sweep in range(8):
            down = sweep % 2 == 0
            rng = range(1, len(cur)) if down else range(len(cur) - 2, -1, -1)
            for li in rng:
                ref = cur[li - 1] if down else cur[li + 1]
                pos = {n: i for i, n in enumerate(ref)}
                nbr = comp.preds if down else comp.succs

                def bary(n: str, i: int, nbr: dict[str, list[str]] = nbr,
                         pos: dict[str, int] = pos) -> tuple[float, int]:
                    ps = [pos[m] for m in nbr[n] if m in pos]
                    return (sum(ps) / len(ps) if ps else float(i), i)

                cur[li] = [n for _, n in sorted(
                    ((bary(n, i), n) for i, n in enumerate(cur[li])), key=lambda t: t[0])]
            c = crossings(cur)
            if c < best_c:
                best, best_c = [list(x) for x in cur], c
            if best_c == 0:
                break
        if self.grouped:  # capsules contiguous in every layer, in one order throughout
            pos = {n: i - (len(lay) - 1) / 2 for lay in best for i, n in enumerate(lay)}
            acc: dict[str, list[float]] = {}
            for n, p in pos.items():
                if not n.startswith("dummy:"):
                    for g in self.gpath(n):
                        acc.setdefault(g, []).append(p)
            rank = {g: sum(v) / len(v) for g, v in acc.items()}

            def key(n: str) -> tuple[float, ...]:
                if n.startswith("dummy:"):
                    return (pos[n],)
                return (*(rank[g] for g in self.gpath(n)), pos[n])

            best = [sorted(lay, key=key) for lay in best]
            self.rank = rank
        comp.layers = best

    # -- satellites around each skeleton node ---------------------------------------------
    def arrange(self, n: str, comp: _Comp, sats: list[str], sensors_on: dict[str, list[str]],
                anchor_src: str | None, shift: tuple[int, int] = (0, 0),
                cap: tuple[int | None, int | None] = (None, None)) -> None:
        """Place the satellites and sensors of node ``n`` relative to it.

        ``shift`` moves the fan above (first) and below (second) to the right (+1) or
        left (-1) of the node, clear of a skeleton bond that leaves diagonally on the
        other side.  ``cap`` limits the number of satellites above and below (a side
        with skeleton bonds leaving it both ways has room for one, straight up or down).
        """
        bg = self.bg
        els = bg.elements
        me = self.boxes[n]
        rel: dict[str, Point] = {}
        west = east = None
        elements = [s for s in sats if not s.startswith("sensor:")]
        if not comp.preds[n]:
            cands = [s for s in elements if els[s].kind in SOURCE_KINDS
                     and bg.bonds_of(s)[0].tail.element == s]
            if anchor_src in elements:
                cands.insert(0, anchor_src)
            if cands:
                west = cands[0]
        if not comp.succs[n]:
            rest = [s for s in elements if s != west]
            loads = [s for s in rest if els[s].kind in SOURCE_KINDS]
            loads += [s for s in rest if els[s].kind is ElementKind.R]
            if loads:
                east = loads[0]
        others = [s for s in sats if s not in (west, east)]
        others.sort(key=lambda s: (1, 9, 0) if s.startswith("sensor:")
                    else (0, _SAT_ORDER.get(els[s].kind, 5), list(els).index(s)))
        north: list[str] = []
        south: list[str] = []
        # A node whose skeleton bonds leave steeply up or down keeps that side clear.
        for s in others:
            up = len(north) <= len(south)
            if up and cap[0] is not None and len(north) >= cap[0]:
                up = False
            elif not up and cap[1] is not None and len(south) >= cap[1]:
                up = cap[0] is None or len(north) < cap[0]
            (north if up else south).append(s)

        def stack(s: str) -> list[str]:
            return [s, *sensors_on.get(s, [])]

        def fan(items: list[str], sign: float, side: int) -> tuple[float, float]:
            if not items:
                return 0.0, 0.0
            widths = [max(self.boxes[k].w for k in stack(s)) for s in items]
            total = sum(widths) + _FAN_GAP * (len(items) - 1)
            h1 = max(self.boxes[s].h for s in items)
            y1 = sign * (me.h / 2 + _SAT_GAP + h1 / 2)
            x = -total / 2
            if side:
                x = -me.w / 2 + 0.02 if side > 0 else me.w / 2 - 0.02 - total
            x0 = x
            for s, w in zip(items, widths, strict=True):
                cx = x + w / 2
                rel[s] = (cx, y1)
                y = y1
                hprev = self.boxes[s].h
                for extra in stack(s)[1:]:
                    he = self.boxes[extra].h
                    y += sign * (hprev / 2 + _SENSOR_GAP + he / 2)
                    rel[extra] = (cx, y)
                    hprev = he
                x += w + _FAN_GAP
            return x0, x - _FAN_GAP

        n_lo, n_hi = fan(north, -1.0, shift[0])
        s_lo, s_hi = fan(south, 1.0, shift[1])
        for side_sat, sign in ((west, -1.0), (east, 1.0)):
            if side_sat is None:
                continue
            s = side_sat
            b = self.boxes[s]
            cx = sign * (me.w / 2 + _H_GAP + b.w / 2)
            if self.group_of(s) != self.group_of(n):  # its capsule box must clear n's
                fans = [e for e in ((n_lo, n_hi), (s_lo, s_hi)) if e[0] < e[1]]
                if sign < 0:
                    edge = min([-me.w / 2] + [lo for lo, _ in fans])
                    cx = edge - _H_GAP - self.group_margin - b.w / 2
                else:
                    edge = max([me.w / 2] + [hi for _, hi in fans])
                    cx = edge + _H_GAP + self.group_margin + b.w / 2
            rel[s] = (cx, 0.0)
            extras = stack(s)[1:]
            if extras:  # below the side satellite (capsule titles are on top), clear of the fan
                up = len(north) < len(south)
                vsign = -1.0 if up else 1.0
                lo, hi = (n_lo, n_hi) if up else (s_lo, s_hi)
                half = max(self.boxes[k].w for k in extras) / 2
                if sign < 0 and lo < hi:
                    cx = min(cx, lo - _FAN_GAP - half)
                elif sign > 0 and lo < hi:
                    cx = max(cx, hi + _FAN_GAP + half)
                rel[s] = (cx, 0.0)
                y, hprev = 0.0, b.h
                for extra in extras:
                    he = self.boxes[extra].h
                    y += vsign * (hprev / 2 + _SENSOR_GAP + he / 2)
                    rel[extra] = (cx, y)
                    hprev = he
        self.rel[n] = rel
        left, right, top, bottom = me.w / 2, me.w / 2, me.h / 2, me.h / 2
        for k, (dx, dy) in rel.items():
            b = self.boxes[k]
            left = max(left, -(dx - b.w / 2))
            right = max(right, dx + b.w / 2)
            top = max(top, -(dy - b.h / 2))
            bottom = max(bottom, dy + b.h / 2)
        self.ext[n] = (left, right, top, bottom)

    def _fan_cap(self, n: str, comp: _Comp) -> tuple[int | None, int | None]:
        """One satellite at most on a side that skeleton bonds leave both ways."""
        me = self.boxes[n]
        caps: list[int | None] = []
        for above in (True, False):
            reach = me.h / 2 + _SAT_GAP

            def on_side(ms: list[str], above: bool = above, reach: float = reach) -> bool:
                return any((self.boxes[m].y - me.y < -reach) if above
                           else (self.boxes[m].y - me.y > reach) for m in ms)
            caps.append(1 if on_side(comp.preds[n]) and on_side(comp.succs[n]) else None)
        if caps[0] is not None and caps[1] is not None:  # nowhere better: deal evenly
            return None, None
        return caps[0], caps[1]

    def _fan_shift(self, n: str, comp: _Comp) -> tuple[int, int]:
        """Which way to move the fans of ``n`` off its diagonal skeleton bonds."""
        me = self.boxes[n]
        out = []
        for above in (True, False):
            left = right = False
            for m, is_pred in [(m, True) for m in comp.preds[n]] + \
                    [(m, False) for m in comp.succs[n]]:
                dy = self.boxes[m].y - me.y
                reach = me.h / 2 + _SAT_GAP  # the level of the fan
                if (dy < -reach) if above else (dy > reach):
                    if is_pred:
                        left = True
                    else:
                        right = True
            out.append(1 if left and not right else -1 if right and not left else 0)
        return out[0], out[1]

    # -- coordinates ------------------------------------------------------------------------
    def place(self, comp: _Comp, extra_v: float) -> None:
        """x by layer from the column widths, y by a linear program (:meth:`_solve_y`)."""
        layers = comp.layers
        xs = []
        x = 0.0
        for li, lay in enumerate(layers):
            left = max(self.ext[n][0] for n in lay)
            if li:
                g1 = {self.group_of(n) for n in layers[li - 1] if not n.startswith("dummy:")}
                g2 = {self.group_of(n) for n in lay if not n.startswith("dummy:")}
                x += _H_GAP + left + (self.group_margin if g1 != g2 else 0.0)
            else:
                x = left
            xs.append(x)
            x += max(self.ext[n][1] for n in lay)
        self.layer_x = xs
        self.layer_left = [max(self.ext[n][0] for n in lay) for lay in layers]
        self.layer_right = [max(self.ext[n][1] for n in lay) for lay in layers]
        y = self._solve_y(comp, extra_v)
        for li, lay in enumerate(layers):
            for n in lay:
                self.boxes[n].x = xs[li]
                self.boxes[n].y = y[n]

    def _solve_y(self, comp: _Comp, extra_v: float) -> dict[str, float]:
        """Vertical positions: a linear program (L1 bend minimisation).

        Minimise the weighted sum of ``|y_u - y_v|`` over skeleton segments, so chains
        come out straight, subject to the separation of neighbours within a layer.  Links
        of one-to-one chains weigh more (the slope goes to the fan-out edges), segments of
        long bonds more still, and a small term centres a fan on its branches.
        """
        import numpy as np
        from scipy.optimize import linprog
        from scipy.sparse import coo_matrix

        nodes = [n for lay in comp.layers for n in lay]
        idx = {n: i for i, n in enumerate(nodes)}
        nv = len(nodes)
        if nv == 1:
            return {nodes[0]: 0.0}
        terms: list[tuple[dict[int, float], float]] = []  # (linear form, weight)
        for u in nodes:
            for v in comp.succs[u]:
                one_to_one = len(comp.succs[u]) == 1 and len(comp.preds[v]) == 1
                dummies = u.startswith("dummy:") + v.startswith("dummy:")
                w = (1.0, 2.0, 8.0)[dummies] * (1.6 if one_to_one else 1.0)
                terms.append(({idx[u]: 1.0, idx[v]: -1.0}, w))
        for u in nodes:
            for side in (comp.succs[u], comp.preds[u]):
                if len(side) >= 2:
                    form = {idx[u]: 1.0}
                    for v in side:
                        form[idx[v]] = form.get(idx[v], 0.0) - 1.0 / len(side)
                    terms.append((form, 0.05))
        nt = len(terms)
        rows: list[int] = []
        cols: list[int] = []
        vals: list[float] = []
        rhs: list[float] = []
        r = 0
        for k, (form, _) in enumerate(terms):  # t_k >= +-form
            for sign in (1.0, -1.0):
                for i, c in form.items():
                    rows.append(r)
                    cols.append(i)
                    vals.append(sign * c)
                rows.append(r)
                cols.append(nv + k)
                vals.append(-1.0)
                rhs.append(0.0)
                r += 1
        for lay in comp.layers:  # y_b - y_a >= sep  ->  y_a - y_b <= -sep
            for a, b in zip(lay, lay[1:], strict=False):
                apart = self.group_of(a) != self.group_of(b)
                sep = self.ext[a][3] + _TRACK_GAP + 2 * extra_v * apart + self.ext[b][2]
                rows += [r, r]
                cols += [idx[a], idx[b]]
                vals += [1.0, -1.0]
                rhs.append(-sep)
                r += 1
        # Capsules sharing layers are stacked apart, so their boxes do not overlap:
        # top_g <= y_n - up_n, bot_g >= y_n + down_n for the members n of capsule g, and
        # top_B >= bot_A + gap for siblings A above B whose layers overlap.
        gvars: dict[str, int] = {}
        span: dict[str, tuple[int, int]] = {}
        if self.grouped:
            for n in nodes:
                if n.startswith("dummy:"):
                    continue
                for g in self.gpath(n):
                    if g not in gvars:
                        gvars[g] = nv + nt + 2 * len(gvars)
                    lo, hi = span.get(g, (comp.layer[n], comp.layer[n]))
                    span[g] = (min(lo, comp.layer[n]), max(hi, comp.layer[n]))
                    top, bot = gvars[g], gvars[g] + 1
                    rows += [r, r, r + 1, r + 1]
                    cols += [top, idx[n], idx[n], bot]
                    vals += [1.0, -1.0, 1.0, -1.0]
                    rhs += [-self.ext[n][2], -self.ext[n][3]]
                    r += 2
            gap = _TRACK_GAP + 2 * extra_v
            names = list(gvars)
            for i, ga in enumerate(names):
                for gb in names[i + 1:]:
                    if ga.startswith("#") and gb.startswith("#"):
                        continue  # plain nodes: the layer separation suffices
                    pa, pb = ga.rsplit(".", 1)[0] if "." in ga else "", \
                        gb.rsplit(".", 1)[0] if "." in gb else ""
                    if pa != pb:
                        continue
                    (a0, a1), (b0, b1) = span[ga], span[gb]
                    if a1 < b0 or b1 < a0:
                        continue
                    upper, lower = (ga, gb) if self.rank[ga] <= self.rank[gb] else (gb, ga)
                    rows += [r, r]
                    cols += [gvars[upper] + 1, gvars[lower]]
                    vals += [1.0, -1.0]
                    rhs.append(-gap)
                    r += 1
        nx_ = nv + nt + 2 * len(gvars)
        a_ub = coo_matrix((vals, (rows, cols)), shape=(r, nx_)).tocsr()
        cost = np.concatenate([np.zeros(nv), [w for _, w in terms], np.zeros(2 * len(gvars))])
        bounds: list[tuple[float | None, float | None]] = (
            [(None, None)] * nv + [(0.0, None)] * nt + [(None, None)] * (2 * len(gvars)))
        bounds[idx[comp.root]] = (0.0, 0.0)
        res = linprog(cost, A_ub=a_ub, b_ub=np.asarray(rhs), bounds=bounds, method="highs")
        if res.status != 0:  # cannot happen for a consistent ordering; stack the layers
            y = {}
            for lay in comp.layers:
                pos = 0.0
                for i, n in enumerate(lay):
                    if i:
                        pos += self.ext[lay[i - 1]][3] + _TRACK_GAP + self.ext[n][2]
                    y[n] = pos
            return y
        return {n: float(res.x[idx[n]]) for n in nodes}

    def rows_for(self, comp: _Comp) -> list[int]:
        """The first layer of each row when the band is wrapped."""
        depth = len(comp.layers)
        if not self.wrap or depth < 4:
            return [0]
        width = self.layer_x[-1] + self.layer_right[-1]
        top = min(self.boxes[n].y - self.ext[n][2] for lay in comp.layers for n in lay)
        bot = max(self.boxes[n].y + self.ext[n][3] for lay in comp.layers for n in lay)
        height = bot - top + _ROW_GAP + 2 * _LANE
        nrows = max(math.ceil(width / _MAX_ROW_WIDTH),
                    round(math.sqrt(width / (_ASPECT * height))), 1)
        nrows = min(nrows, depth // 2)
        if nrows <= 1:
            return [0]
        per = width / nrows
        starts = [0]
        for k in range(1, nrows):
            ideal = k * per
            best, best_cost = None, math.inf
            for li in range(starts[-1] + 2, depth - 1):
                gap = (self.layer_x[li - 1] + self.layer_right[li - 1]
                       + self.layer_x[li] - self.layer_left[li]) / 2
                off = abs(gap - ideal) / per
                if off > 0.35:
                    continue
                cut = sum(len(comp.succs[n]) for n in comp.layers[li - 1])
                g1 = {self.group_of(n) for n in comp.layers[li - 1]}
                g2 = {self.group_of(n) for n in comp.layers[li]}
                cost = 1.5 * (cut - 1) + off - (0.3 if g1.isdisjoint(g2) else 0.0)
                if cost < best_cost:
                    best, best_cost = li, cost
            if best is None:
                continue
            starts.append(best)
        return starts

    def run(self, labels: Mapping[str, str]) -> _Layout:
        bg = self.bg
        for key, text in labels.items():
            w, h = self.size(text)
            self.boxes[key] = _Box(key, w, h)
        skeleton, anchor = self.split()
        comps = self.components(skeleton, anchor)
        sats: dict[str, list[str]] = {n: [] for n in skeleton}
        for s, a in anchor.items():
            sats[a].append(s)
        sensors_on: dict[str, list[str]] = {}
        for sname, sensor in bg.sensors.items():
            key = f"sensor:{sname}"
            if sensor.at in anchor:
                sensors_on.setdefault(sensor.at, []).append(key)
            else:
                sats[sensor.at].append(key)
        depth = max((len(_ancestors(g)) for n in bg.elements
                     if (g := self.group_of(n)) is not None), default=0)
        self.group_margin = depth * (_GROUP_PAD + self.size("Ag")[1] * 0.6)
        extra_v = self.group_margin + (0.04 if depth else 0.0)
        bond_paths: dict[str, list[Point]] = {}
        rows_out: list[list[str]] = []
        laid: list[tuple[_Comp, float, float, list[str]]] = []  # comp, width, height, bonds
        for comp in comps:
            self.layer(comp)
            self.order(comp)
            src = next((s for s, a in anchor.items()
                        if a == comp.root and bg.elements[s].kind in SOURCE_KINDS), None)
            real = [n for lay in comp.layers for n in lay if not n.startswith("dummy:")]
            for n in real:
                self.arrange(n, comp, sats[n], sensors_on, src)
            self.place(comp, extra_v)
            shifts = {n: self._fan_shift(n, comp) for n in real}
            if any(shifts.values()):
                caps = {n: self._fan_cap(n, comp) for n in real}
                for n in real:
                    self.arrange(n, comp, sats[n], sensors_on, src, shifts[n], caps[n])
                self.place(comp, extra_v)
            before = set(bond_paths)
            h, w = self._wrap(comp, 0.0, extra_v, bond_paths, rows_out)
            laid.append((comp, w, h, [b for b in bond_paths if b not in before]))
        width = self._pack(laid, bond_paths, extra_v)
        for b in bg.bonds:  # satellite bonds
            if b.name not in bond_paths:
                bt, bh = self.boxes[b.tail.element], self.boxes[b.head.element]
                bond_paths[b.name] = [(bt.x, bt.y), (bh.x, bh.y)]
        for sname, sensor in bg.sensors.items():
            at, me = self.boxes[sensor.at], self.boxes[f"sensor:{sname}"]
            self.signal_paths[sname] = [(at.x, at.y), (me.x, me.y)]
        boxes = {k: b for k, b in self.boxes.items() if not k.startswith("dummy:")}
        height = max((b.y + b.h / 2 for b in boxes.values()), default=0.0) + extra_v
        width = max([width] + [b.x + b.w / 2 for b in boxes.values()])
        return _Layout(boxes, bond_paths, self.signal_paths, rows_out, width, height)

    def _pack(self, laid: list[tuple[_Comp, float, float, list[str]]],
              bond_paths: dict[str, list[Point]], extra_v: float) -> float:
        """Place the parts of a model that are not connected: the largest first, then
        the others side by side in shelves below it, as wide as the largest."""
        order = sorted(range(len(laid)), key=lambda i: -len(laid[i][0].nodes))
        limit = max([6.0] + [laid[i][1] for i in order[:1]])
        gap = _ROW_GAP + 2 * extra_v
        x = y = shelf = 0.0
        width = 0.0
        for k, i in enumerate(order):
            comp, w, h, bonds = laid[i]
            if k and x > 0.0 and x + w > limit:
                x, y, shelf = 0.0, y + shelf + gap, 0.0
            keys = [n for lay in comp.layers for n in lay]
            keys += [m for n in keys if n in self.rel for m in self.rel[n]]
            for key in keys:
                self.boxes[key].x += x
                self.boxes[key].y += y
            for b in bonds:
                bond_paths[b] = [(px + x, py + y) for px, py in bond_paths[b]]
            width = max(width, x + w)
            shelf = max(shelf, h)
            x += w + 2 * gap
            if k == 0:  # the largest part has the first shelf to itself
                x, y, shelf = 0.0, y + shelf + gap, 0.0
        return width

    def _wrap(self, comp: _Comp, y0: float, extra_v: float,
              bond_paths: dict[str, list[Point]], rows_out: list[list[str]]
              ) -> tuple[float, float]:
        """Cut the band into rows, stack them from ``y0`` and route the cut bonds."""
        starts = self.rows_for(comp)
        nrows = len(starts)
        row_of = [sum(1 for s in starts if s <= li) - 1 for li in range(len(comp.layers))]
        row_nodes: list[list[str]] = [[] for _ in starts]
        for li, lay in enumerate(comp.layers):
            row_nodes[row_of[li]].extend(lay)
        cuts: list[list[tuple[str, str]]] = [[] for _ in starts]  # segments leaving row r
        for li, lay in enumerate(comp.layers):
            for n in lay:
                for m in comp.succs[n]:
                    if row_of[comp.layer[m]] != row_of[li]:
                        cuts[row_of[li]].append((n, m))
        width = 0.0
        row_right: list[float] = []
        row_bot: list[float] = []
        for r in range(nrows):
            nodes = row_nodes[r]
            first = starts[r]
            n_in = len(cuts[r - 1]) if r else 0
            dx = (n_in + 1) * _LANE if n_in else 0.0
            dx -= self.layer_x[first] - self.layer_left[first]
            top = min(self.boxes[n].y - self.ext[n][2] for n in nodes) - extra_v
            bot = max(self.boxes[n].y + self.ext[n][3] for n in nodes) + extra_v
            dy = y0 - top
            for n in nodes:
                self.boxes[n].x += dx
                self.boxes[n].y += dy
            right = max(self.boxes[n].x + self.ext[n][1] for n in nodes)
            row_right.append(right)
            row_bot.append(bot + dy)
            n_out = len(cuts[r])
            width = max(width, right + (n_out + 1) * _LANE if n_out else right)
            y0 = bot + dy
            if n_out:
                y0 += _ROW_GAP + (n_out - 1) * _LANE
            members = []
            for n in nodes:
                if not n.startswith("dummy:"):
                    members.append(n)
                    members.extend(k for k in self.rel[n] if not k.startswith("sensor:"))
            rows_out.append(members)
        for lay in comp.layers:  # satellites follow their node
            for n in lay:
                if not n.startswith("dummy:"):
                    b = self.boxes[n]
                    for k, (ox, oy) in self.rel[n].items():
                        self.boxes[k].x = b.x + ox
                        self.boxes[k].y = b.y + oy
        route: dict[tuple[str, str], list[Point]] = {}
        for r, segs in enumerate(cuts):
            segs.sort(key=lambda s: (self.boxes[s[0]].y, self.boxes[s[1]].y))
            nseg = len(segs)
            for i, (u, v) in enumerate(segs):
                xr = row_right[r] + (nseg - i) * _LANE
                yc = row_bot[r] + _ROW_GAP / 2 + (nseg - 1 - i) * _LANE
                xl = (nseg - i) * _LANE
                route[(u, v)] = [(xr, self.boxes[u].y), (xr, yc), (xl, yc),
                                 (xl, self.boxes[v].y)]
        angle = self._port_angles(comp, set(route))
        pairs: dict[frozenset[str], int] = {}
        for chain in self.bond_route.values():
            for a, c in zip(chain, chain[1:], strict=False):
                pairs[frozenset((a, c))] = pairs.get(frozenset((a, c)), 0) + 1
        for bname, chain in self.bond_route.items():
            if chain[0] not in comp.layer or bname in bond_paths:
                continue
            pts: list[Point] = [(self.boxes[chain[0]].x, self.boxes[chain[0]].y)]
            for a, c in zip(chain, chain[1:], strict=False):
                if (a, c) in route:
                    pts.extend(route[(a, c)])
                elif (c, a) in route:
                    pts.extend(route[(c, a)][::-1])
                elif pairs[frozenset((a, c))] == 1:
                    pts.extend(self._bend(a, c, angle))
                pts.append((self.boxes[c].x, self.boxes[c].y))
            bond_paths[bname] = pts
        return y0, width

    def _port_angles(self, comp: _Comp, cut: set[tuple[str, str]]
                     ) -> dict[tuple[str, str], float]:
        """The angle (from horizontal) at which each skeleton segment meets node ``n``.

        Segments on one side of a node are kept within +-40 degrees and at least 38
        degrees apart, so their ends, half-arrows and strokes stay distinct and the space
        above and below the node is left to its satellites.
        """
        out: dict[tuple[str, str], float] = {}
        lim, gap = math.radians(40.0), math.radians(38.0)
        for lay in comp.layers:
            for n in lay:
                if n.startswith("dummy:"):
                    continue
                me = self.boxes[n]
                for side in (comp.preds[n], comp.succs[n]):
                    nbrs = [m for m in dict.fromkeys(side)
                            if (n, m) not in cut and (m, n) not in cut]
                    if not nbrs:
                        continue
                    nat = []
                    for m in nbrs:
                        o = self.boxes[m]
                        nat.append(math.atan2(o.y - me.y, abs(o.x - me.x) or 1e-9))
                    order = sorted(range(len(nbrs)), key=lambda i: nat[i])
                    want = [max(-lim, min(lim, nat[i])) for i in order]
                    got = list(want)
                    for i in range(1, len(got)):
                        got[i] = max(got[i], got[i - 1] + gap)
                    shift = sum(want) / len(want) - sum(got) / len(got)
                    top = math.radians(75.0)
                    shift = max(-top - got[0], min(top - got[-1], shift))
                    for i, g in zip(order, got, strict=True):
                        out[(n, nbrs[i])] = g + shift
        return out

    def _bend(self, a: str, c: str, angle: Mapping[tuple[str, str], float]) -> list[Point]:
        """Intermediate points of the segment a-c so it leaves and arrives at its angles."""
        ba, bc = self.boxes[a], self.boxes[c]
        dx = bc.x - ba.x
        sgn = 1.0 if dx >= 0 else -1.0
        nat = math.atan2(bc.y - ba.y, abs(dx) or 1e-9)
        pts: list[Point] = []
        ends: list[Point | None] = []
        for node, other, flip in ((ba, c, 1.0), (bc, a, -1.0)):
            key = (node.key, other)
            th = angle.get(key)
            if th is None or abs(th - nat * flip) < math.radians(0.5):
                ends.append(None)
                continue
            reach = max(node.w, node.h) / 2 + 0.2
            ends.append((node.x + flip * sgn * reach * math.cos(th),
                         node.y + reach * math.sin(th)))
        pa, pc = ends
        if pa is None and pc is None:
            return pts
        xa = pa[0] if pa else ba.x
        xc = pc[0] if pc else bc.x
        if (xc - xa) * sgn < 0.08:
            return pts
        if pa:
            pts.append(pa)
        if pc:
            pts.append(pc)
        return pts


# =========================================================================================
# Drawing
# =========================================================================================
def _group_of(name: str) -> str | None:
    return name.rsplit(".", 1)[0] if "." in name else None


def _ancestors(group: str) -> list[str]:
    """``"a.b.c"`` -> ``["a", "a.b", "a.b.c"]``: the capsule and the capsules around it."""
    parts = group.split(".")
    return [".".join(parts[:i]) for i in range(1, len(parts) + 1)]


def _capsule_kind(group: str) -> str:
    """The instance name without its number: ``"car.drive2"`` -> ``"drive"``."""
    return re.sub(r"_?\d+$", "", group.rsplit(".", 1)[-1]) or group


def _local(name: str) -> str:
    return name.rsplit(".", 1)[1] if "." in name else name


def _clip(p: Point, q: Point, box: _Box | None, radius: float = 0.0) -> Point:
    """The point where the segment from ``p`` (inside ``box``) towards ``q`` leaves it.

    With ``radius``, at least that far from ``p`` (bond ends around a busy junction).
    """
    if box is None:
        return p
    if radius > 0.0:
        edge = _clip(p, q, box)
        d = math.hypot(q[0] - p[0], q[1] - p[1]) or 1.0
        r = max(radius, math.hypot(edge[0] - p[0], edge[1] - p[1]))
        return (p[0] + r * (q[0] - p[0]) / d, p[1] + r * (q[1] - p[1]) / d)
    pad = _PAD + (0.03 if box.w < box.h else 0.0)  # junction labels: keep strokes clear
    hw, hh = box.w / 2 + pad, box.h / 2 + pad
    dx, dy = q[0] - p[0], q[1] - p[1]
    ts = []
    if abs(dx) > 1e-12:
        ts.append(hw / abs(dx))
    if abs(dy) > 1e-12:
        ts.append(hh / abs(dy))
    t = min(ts + [1.0])
    return (p[0] + t * dx, p[1] + t * dy)


def _new_figure(width: float, height: float) -> Any:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height))
    FigureCanvasAgg(fig)
    return fig


def _measure(fig: Any) -> Callable[[str, float, str], tuple[float, float]]:
    from matplotlib.font_manager import FontProperties

    renderer = fig.canvas.get_renderer()
    dpi = fig.dpi
    cache: dict[tuple[str, float, str], tuple[float, float]] = {}
    ref: dict[tuple[float, str], float] = {}

    def size(text: str, pt: float, weight: str = "normal") -> tuple[float, float]:
        key = (text, pt, weight)
        if key not in cache:
            prop = FontProperties(size=pt, weight=weight)
            w, h, _ = renderer.get_text_width_height_descent(text, prop, ismath=False)
            if (pt, weight) not in ref:
                ref[(pt, weight)] = renderer.get_text_width_height_descent(
                    "Ag:0", prop, ismath=False)[1]
            cache[key] = (w / dpi, max(h, ref[(pt, weight)]) / dpi)
        return cache[key]

    return size


def _save(fig: Any, path: str | os.PathLike[str], kinds: Sequence[str]) -> Path:
    """Save atomically (temporary name, then rename) in the format given by the suffix."""
    import matplotlib

    out = Path(path)
    fmt = out.suffix.lower().lstrip(".")
    if fmt not in kinds:
        raise DataError(f"figure file {str(out)!r}: expected a "
                        f"{' or '.join('.' + k for k in kinds)} suffix, found {out.suffix!r}")
    tmp = out.with_name(f".{out.name}.tmp-{os.getpid()}")
    meta = {"Date": None} if fmt in ("svg", "pdf") else {}
    try:
        with matplotlib.rc_context({"svg.fonttype": "none", "svg.hashsalt": "bg-prognosis"}):
            fig.savefig(tmp, format=fmt, metadata=meta, dpi=_dpi(fig))
        os.replace(tmp, out)
    finally:
        if tmp.exists():
            tmp.unlink()
    return out


def _dpi(fig: Any) -> float:
    w, h = fig.get_size_inches()
    return float(max(72.0, min(150.0, 9000.0 / max(w, h))))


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

    fig = _new_figure(8.0, 6.0)
    size = _measure(fig)
    group_of = _group_of if capsules else (lambda _n: None)
    labels: dict[str, str] = {}
    for n, el in bg.elements.items():
        shown = _local(n) if group_of(n) is not None else n
        text = element_label(el.kind, shown)
        if junction_names and el.kind in JUNCTION_KINDS:
            text = f"{el.kind.value}:{shown}"
        labels[n] = text
    for sname, sensor in bg.sensors.items():
        shown = _local(sname) if group_of(sname) is not None else sname
        labels[f"sensor:{sname}"] = f"{sensor.kind.value}:{shown}"

    def box_size(text: str) -> tuple[float, float]:
        return size(text, _FONT, "normal")

    sizes = {k: (size(v, _SENSOR_FONT, "normal") if k.startswith("sensor:") else box_size(v))
             for k, v in labels.items()}
    lay = _Layouter(bg, lambda t: sizes[t] if t in sizes else box_size(t),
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
    width = max(lay.width + 2 * _MARGIN + 2 * _LANE, n_w + 2 * _MARGIN,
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

    boxes = {k: _Box(k, b.w, b.h, *pos((b.x, b.y))) for k, b in lay.boxes.items()}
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
        pts[0] = _clip(raw[0], raw[1], boxes.get(b.tail.element), radius.get(b.tail.element, 0))
        pts[-1] = _clip(raw[-1], raw[-2], boxes.get(b.head.element),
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
        a = _clip(p0, p1, boxes.get(bg.sensors[sname].at))
        z = _clip(p1, p0, boxes[f"sensor:{sname}"])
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
                    for cap in _ancestors(g)})
    # instances of one capsule (drive1, drive2) share a colour
    kinds = list(dict.fromkeys(_capsule_kind(g) for g in names))
    colour = {g: _GROUP_COLORS[kinds.index(_capsule_kind(g)) % len(_GROUP_COLORS)]
              for g in names}
    title_h = size("Ag", _GROUP_FONT, "bold")[1]
    for members in lay.rows:
        by: dict[str, list[str]] = {}
        for m in members:
            g = group_of(m)
            for cap in _ancestors(g) if g is not None else []:
                by.setdefault(cap, []).append(m)
        for sname, sensor in bg.sensors.items():
            g = group_of(sname)
            if g is not None and sensor.at in members:
                for cap in _ancestors(g):
                    by.setdefault(cap, []).append(f"sensor:{sname}")
        rect: dict[str, tuple[float, float, float, float]] = {}
        for g in sorted(by, key=lambda g: -g.count(".")):  # inner capsules first
            ms = by[g]
            parts = [(boxes[m].x - boxes[m].w / 2, boxes[m].y - boxes[m].h / 2,
                      boxes[m].x + boxes[m].w / 2, boxes[m].y + boxes[m].h / 2) for m in ms]
            parts += [r for h, r in rect.items() if h.startswith(g + ".")]
            x0 = min(p[0] for p in parts) - _GROUP_PAD
            y0 = min(p[1] for p in parts) - _GROUP_PAD
            x1 = max(p[2] for p in parts) + _GROUP_PAD
            y1 = max(p[3] for p in parts) + _GROUP_PAD + title_h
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
        _save(fig, path, ("png", "svg", "pdf"))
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


# =========================================================================================
# Signals
# =========================================================================================
#: Quantity named by a unit, for axis labels.
_QUANTITY = {
    "A": "current", "mA": "current", "kA": "current",
    "V": "voltage", "kV": "voltage", "mV": "voltage",
    "rad/s": "angular speed", "rpm": "speed", "1/min": "speed", "m/s": "speed",
    "km/h": "speed", "N*m": "torque", "kN*m": "torque", "N": "force", "kN": "force",
    "Pa": "pressure", "kPa": "pressure", "bar": "pressure", "m^3": "volume",
    "m^3/s": "volume flow", "kg/s": "mass flow", "Wb": "flux linkage", "V*s": "flux linkage",
    "N*m*s": "angular momentum", "kg*m/s": "momentum", "N*s": "momentum", "W": "power",
    "kW": "power", "MW": "power", "J": "energy", "kJ": "energy", "K": "temperature",
    "degC": "temperature", "m": "position", "rad": "angle", "C": "charge", "A*s": "charge",
    "s": "time", "Hz": "frequency", "ohm": "resistance", "m/s^2": "acceleration",
}
_SUPERSCRIPT = str.maketrans("0123456789-", "⁰¹²³⁴⁵⁶⁷⁸⁹⁻")


_STYLES = ("-", (0, (5, 2)), (0, (1.5, 1.5)), (0, (6, 2, 1.5, 2)))


def _pack(cols: list[str], cap: int) -> list[list[str]]:
    """Split one unit's signals into panels of at most ``cap``, keeping capsules together."""
    if len(cols) <= cap:
        return [cols]
    by: dict[str | None, list[str]] = {}
    for c in cols:
        by.setdefault(_group_of(c), []).append(c)
    panels: list[list[str]] = []
    cur: list[str] = []
    for members in by.values():
        for i in range(0, len(members), cap):
            part = members[i:i + cap]
            if cur and len(cur) + len(part) > cap:
                panels.append(cur)
                cur = []
            cur = cur + part
    if cur:
        panels.append(cur)
    return panels


def _pretty_unit(unit: str) -> str:
    u = unit.replace("degC", "°C").replace("ohm", "Ω")
    u = re.sub(r"\^(-?\d+)", lambda m: m.group(1).translate(_SUPERSCRIPT), u)
    return u.replace("*", "·")


def _axis_label(unit: str) -> str:
    if not unit:
        return "value"
    return f"{_QUANTITY.get(unit.replace(' ', ''), 'signal')} [{_pretty_unit(unit)}]"


def plot_signals(
    result: Any,
    path: str | os.PathLike[str] | None = None,
    *,
    columns: Sequence[str] | None = None,
    title: str | None = None,
    max_lines: int = 6,
) -> Any:
    """Plot simulated signals in stacked panels, one panel per unit, on a shared time axis.

    Signals of the same unit share a panel (the three phase currents, the speeds in
    rad/s); each panel is labelled with its quantity and unit (``current [A]``), has a
    legend and a grid.  A panel holds at most ``max_lines`` signals; more of one unit are
    spread over several panels.

    Parameters
    ----------
    result : SimulationResult or pandas.DataFrame
        A simulation result, or a frame with a ``t`` column and units in
        ``attrs["units"]`` (as from ``SimulationResult.to_frame()``).
    path : str or path-like, optional
        File to write, ``.png``, ``.svg`` or ``.pdf``.
    columns : sequence of str, optional
        Signals to plot, in order.  By default the outputs (sensors) of a result, or its
        states if it has no outputs; every column but ``t`` of a frame.
    title : str, optional
        Figure title; the model name by default.
    max_lines : int
        Most signals in one panel.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (Agg canvas, not registered with pyplot).

    Raises
    ------
    DataError
        If a column is unknown, there is nothing to plot, the frame has no ``t`` column,
        or ``path`` has another suffix.

    Examples
    --------
    >>> from bg_core.causality import assign_causality
    >>> from bg_core.equations import derive_state_equations
    >>> from bg_core.examples import load_example
    >>> from bg_core.simulate import simulate
    >>> bg = load_example("dc_motor")
    >>> res = simulate(derive_state_equations(bg, assign_causality(bg)), 1.0)
    >>> fig = plot_signals(res)
    >>> [ax.get_ylabel() for ax in fig.axes]
    ['current [A]', 'angular speed [rad/s]']
    """
    if max_lines < 1:
        raise DataError(f"max_lines {max_lines}: expected at least 1")
    if hasattr(result, "to_frame") and hasattr(result, "states"):
        df = result.to_frame()
        default = list(result.outputs) or list(result.states)
        name = result.name
        status, message = int(result.status), str(result.message)
    else:
        df = result
        if "t" not in getattr(df, "columns", ()):
            raise DataError(f"signals: expected a SimulationResult or a DataFrame with a 't' "
                            f"column, found {type(result).__name__}")
        default = [c for c in df.columns if c != "t"]
        name = str(df.attrs.get("model", ""))
        status, message = int(df.attrs.get("status", 0)), str(df.attrs.get("message", ""))
    cols = list(columns) if columns is not None else default
    unknown = [c for c in cols if c not in df.columns or c == "t"]
    if unknown:
        have = ", ".join(c for c in df.columns if c != "t")
        raise DataError(f"signals of {name or 'the result'!r}: no signal {unknown[0]!r} "
                        f"(have: {have or 'none'})")
    if not cols:
        raise DataError(f"signals of {name or 'the result'!r}: nothing to plot "
                        "(no outputs and no states)")
    units: Mapping[str, str] = df.attrs.get("units", {}) or {}
    groups: dict[str, list[str]] = {}
    for c in cols:
        groups.setdefault(str(units.get(c) or ""), []).append(c)
    panels = [(u, chunk) for u, cs in groups.items() for chunk in _pack(cs, max_lines)]

    import matplotlib

    t = df["t"].to_numpy()
    with matplotlib.rc_context({"font.size": 9.5, "axes.titlesize": 10,
                                "axes.labelsize": 9.5, "legend.fontsize": 8.5,
                                "axes.spines.top": False, "axes.spines.right": False}):
        fig = _new_figure(7.5, 0.9 + 1.85 * len(panels))
        fig.set_layout_engine("constrained")
        axes = fig.subplots(len(panels), 1, sharex=True, squeeze=False)[:, 0]
        colours = [f"C{k}" for k in range(10)]  # the tab10 cycle
        for ax, (unit, cs) in zip(axes, panels, strict=True):
            prefixes = list(dict.fromkeys(_group_of(c) for c in cs))
            locals_ = list(dict.fromkeys(_local(c) for c in cs))
            styled = len(prefixes) > 1 and len(locals_) < len(cs)  # repeated capsules
            for k, c in enumerate(cs):
                if styled:
                    colour = colours[locals_.index(_local(c)) % len(colours)]
                    style = _STYLES[prefixes.index(_group_of(c)) % len(_STYLES)]
                else:
                    colour, style = colours[k % len(colours)], "-"
                ax.plot(t, df[c].to_numpy(), label=c, linewidth=1.4, color=colour,
                        linestyle=style)
            ax.set_ylabel(_axis_label(unit))
            ax.grid(True, which="major", alpha=0.35, linewidth=0.6)
            ax.legend(loc="center left", bbox_to_anchor=(1.01, 0.5), frameon=False,
                      handlelength=1.6)
            ax.margins(x=0)
        t_unit = str(units.get("t") or "s")
        axes[-1].set_xlabel(f"time [{_pretty_unit(t_unit)}]")
        head = title if title is not None else name
        if status < 0:
            stop = f" at t = {t[-1]:.4g} s" if len(t) else ""
            head = f"{head}: solver stopped{stop} ({message})" if head else message
        if head:
            fig.suptitle(head, fontweight="bold", x=0.02, ha="left")
        if path is not None:
            _save(fig, path, ("png", "svg", "pdf"))
    return fig
