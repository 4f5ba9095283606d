"""The layout engine of bond-graph drawings (:mod:`bg_core.draw`).

Junctions and two-ports go into columns along the power flow, one-ports as satellites
above and below their junction, capsules into boxes, and long rows are wrapped with
return lanes; the column positions come from a small linear programme (scipy's HiGHS)
that keeps bonds short and boxes apart.  :func:`bg_core.draw.draw_bond_graph` turns a
:class:`_Layout` into a figure.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

from bg_core.graph import BondGraph
from bg_core.types import ONE_PORT_KINDS, SOURCE_KINDS, ElementKind

__all__: list[str] = []

#: A point of the drawing, in inches.
Point = tuple[float, float]

_PAD = 0.035  # gap between a label and the end of its bonds
_SAT_GAP = 0.36  # visible length of a satellite bond (vertical)
_H_GAP = 0.46  # visible length of a bond between columns
_FAN_GAP = 0.16  # between satellites fanned out on one side
_SENSOR_GAP = 0.26  # visible length of a signal line
_TRACK_GAP = 0.26  # between nodes stacked in one layer
_GROUP_PAD = 0.09  # inside a capsule box
_ROW_GAP = 0.34  # between wrapped rows, before return lanes
_LANE = 0.13  # between return lanes
_MAX_ROW_WIDTH = 15.0  # wrap rows wider than this
_ASPECT = 1.9  # target width/height when wrapping

#: Satellite order when dealing them above and below a junction.
_SAT_ORDER = {ElementKind.I: 0, ElementKind.C: 1, ElementKind.R: 2, ElementKind.SE: 3,
              ElementKind.SF: 3, ElementKind.MSE: 3, ElementKind.MSF: 3}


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
