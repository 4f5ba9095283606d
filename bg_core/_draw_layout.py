"""The layout engine of bond-graph drawings: skeleton, layers, ordering, placement.

Junctions and two-ports go into columns along the power flow, one-ports as satellites
above and below their junction, capsules into boxes, and long rows are wrapped with
return lanes; the column positions come from a small linear programme (scipy's HiGHS)
that keeps bonds short and boxes apart.  :func:`bg_core.draw.draw_bond_graph` turns a
:class:`~bg_core._draw_geometry.Layout` into a figure; the rows and the routing of the
bonds between them are in :mod:`bg_core._draw_rows`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

from bg_core._draw_geometry import (
    FAN_GAP,
    GROUP_PAD,
    H_GAP,
    SAT_GAP,
    SAT_ORDER,
    SENSOR_GAP,
    TRACK_GAP,
    Box,
    Component,
    Layout,
    Point,
    ancestors,
    capsule_kind,
)
from bg_core._draw_rows import RowRouter
from bg_core.graph import BondGraph
from bg_core.types import ONE_PORT_KINDS, SOURCE_KINDS, ElementKind

__all__ = ["Layouter"]


class Layouter(RowRouter):
    """Lays out one bond graph: call :meth:`run` once with the label texts.

    Parameters
    ----------
    bg : BondGraph
        The model.
    size : callable
        Label text to its (width, height) in inches.
    wrap : bool
        Wrap a long band into rows.
    group_of : callable
        Element name to its capsule prefix, or None (no capsule boxes).
    """

    def __init__(self, bg: BondGraph, size: Callable[[str], tuple[float, float]],
                 wrap: bool, group_of: Callable[[str], str | None]) -> None:
        self.bg = bg
        self.size = size
        self.wrap = wrap
        self.group_of = group_of
        self.boxes: dict[str, Box] = {}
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
        return tuple(ancestors(g)) if g is not None else (f"#{n}",)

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

    def components(self, skeleton: list[str], anchor: dict[str, str]) -> list[Component]:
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
            comps.append(Component(order, root))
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
            return capsule_kind(g.split(".")[0]) if g is not None else None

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

    def layer(self, comp: Component) -> None:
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
                self.boxes[d] = Box(d, 0.02, 0.02)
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

    def order(self, comp: Component) -> None:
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
            centred = {n: i - (len(lay) - 1) / 2 for lay in best for i, n in enumerate(lay)}
            acc: dict[str, list[float]] = {}
            for n, p in centred.items():
                if not n.startswith("dummy:"):
                    for g in self.gpath(n):
                        acc.setdefault(g, []).append(p)
            rank = {g: sum(v) / len(v) for g, v in acc.items()}

            def key(n: str) -> tuple[float, ...]:
                if n.startswith("dummy:"):
                    return (centred[n],)
                return (*(rank[g] for g in self.gpath(n)), centred[n])

            best = [sorted(lay, key=key) for lay in best]
            self.rank = rank
        comp.layers = best

    # -- satellites around each skeleton node ---------------------------------------------
    def arrange(self, n: str, comp: Component, sats: list[str], sensors_on: dict[str, list[str]],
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
                    else (0, SAT_ORDER.get(els[s].kind, 5), list(els).index(s)))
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
            total = sum(widths) + FAN_GAP * (len(items) - 1)
            h1 = max(self.boxes[s].h for s in items)
            y1 = sign * (me.h / 2 + SAT_GAP + h1 / 2)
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
                    y += sign * (hprev / 2 + SENSOR_GAP + he / 2)
                    rel[extra] = (cx, y)
                    hprev = he
                x += w + FAN_GAP
            return x0, x - FAN_GAP

        n_lo, n_hi = fan(north, -1.0, shift[0])
        s_lo, s_hi = fan(south, 1.0, shift[1])
        for side_sat, sign in ((west, -1.0), (east, 1.0)):
            if side_sat is None:
                continue
            s = side_sat
            b = self.boxes[s]
            cx = sign * (me.w / 2 + H_GAP + b.w / 2)
            if self.group_of(s) != self.group_of(n):  # its capsule box must clear n's
                fans = [e for e in ((n_lo, n_hi), (s_lo, s_hi)) if e[0] < e[1]]
                if sign < 0:
                    edge = min([-me.w / 2] + [lo for lo, _ in fans])
                    cx = edge - H_GAP - self.group_margin - b.w / 2
                else:
                    edge = max([me.w / 2] + [hi for _, hi in fans])
                    cx = edge + H_GAP + self.group_margin + b.w / 2
            rel[s] = (cx, 0.0)
            extras = stack(s)[1:]
            if extras:  # below the side satellite (capsule titles are on top), clear of the fan
                up = len(north) < len(south)
                vsign = -1.0 if up else 1.0
                lo, hi = (n_lo, n_hi) if up else (s_lo, s_hi)
                half = max(self.boxes[k].w for k in extras) / 2
                if sign < 0 and lo < hi:
                    cx = min(cx, lo - FAN_GAP - half)
                elif sign > 0 and lo < hi:
                    cx = max(cx, hi + FAN_GAP + half)
                rel[s] = (cx, 0.0)
                y, hprev = 0.0, b.h
                for extra in extras:
                    he = self.boxes[extra].h
                    y += vsign * (hprev / 2 + SENSOR_GAP + he / 2)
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

    def _fan_cap(self, n: str, comp: Component) -> tuple[int | None, int | None]:
        """One satellite at most on a side that skeleton bonds leave both ways."""
        me = self.boxes[n]
        caps: list[int | None] = []
        for above in (True, False):
            reach = me.h / 2 + SAT_GAP

            def on_side(ms: list[str], above: bool = above, reach: float = reach) -> bool:
                return any((self.boxes[m].y - me.y < -reach) if above
                           else (self.boxes[m].y - me.y > reach) for m in ms)
            caps.append(1 if on_side(comp.preds[n]) and on_side(comp.succs[n]) else None)
        if caps[0] is not None and caps[1] is not None:  # nowhere better: deal evenly
            return None, None
        return caps[0], caps[1]

    def _fan_shift(self, n: str, comp: Component) -> tuple[int, int]:
        """Which way to move the fans of ``n`` off its diagonal skeleton bonds."""
        me = self.boxes[n]
        out = []
        for above in (True, False):
            left = right = False
            for m, is_pred in [(m, True) for m in comp.preds[n]] + \
                    [(m, False) for m in comp.succs[n]]:
                dy = self.boxes[m].y - me.y
                reach = me.h / 2 + SAT_GAP  # the level of the fan
                if (dy < -reach) if above else (dy > reach):
                    if is_pred:
                        left = True
                    else:
                        right = True
            out.append(1 if left and not right else -1 if right and not left else 0)
        return out[0], out[1]

    # -- coordinates ------------------------------------------------------------------------
    def place(self, comp: Component, extra_v: float) -> None:
        """X by layer from the column widths, y by a linear program (:meth:`_solve_y`)."""
        layers = comp.layers
        xs = []
        x = 0.0
        for li, lay in enumerate(layers):
            left = max(self.ext[n][0] for n in lay)
            if li:
                g1 = {self.group_of(n) for n in layers[li - 1] if not n.startswith("dummy:")}
                g2 = {self.group_of(n) for n in lay if not n.startswith("dummy:")}
                x += H_GAP + left + (self.group_margin if g1 != g2 else 0.0)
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

    def _solve_y(self, comp: Component, extra_v: float) -> dict[str, float]:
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
                sep = self.ext[a][3] + TRACK_GAP + 2 * extra_v * apart + self.ext[b][2]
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
            gap = TRACK_GAP + 2 * extra_v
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
        free: list[tuple[float | None, float | None]] = [(None, None)]
        above: list[tuple[float | None, float | None]] = [(0.0, None)]
        bounds = free * nv + above * nt + free * (2 * len(gvars))
        bounds[idx[comp.root]] = (0.0, 0.0)
        res = linprog(cost, A_ub=a_ub, b_ub=np.asarray(rhs), bounds=bounds, method="highs")
        if res.status != 0:  # cannot happen for a consistent ordering; stack the layers
            y = {}
            for lay in comp.layers:
                pos = 0.0
                for i, n in enumerate(lay):
                    if i:
                        pos += self.ext[lay[i - 1]][3] + TRACK_GAP + self.ext[n][2]
                    y[n] = pos
            return y
        return {n: float(res.x[idx[n]]) for n in nodes}

    def run(self, labels: Mapping[str, str]) -> Layout:
        """Lay the model out.

        Parameters
        ----------
        labels : mapping of str to str
            Element and sensor key to the text of its label.

        Returns
        -------
        Layout
            Boxes, bond and signal polylines, rows and extent.
        """
        bg = self.bg
        for key, text in labels.items():
            w, h = self.size(text)
            self.boxes[key] = Box(key, w, h)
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
        depth = max((len(ancestors(g)) for n in bg.elements
                     if (g := self.group_of(n)) is not None), default=0)
        self.group_margin = depth * (GROUP_PAD + self.size("Ag")[1] * 0.6)
        extra_v = self.group_margin + (0.04 if depth else 0.0)
        bond_paths: dict[str, list[Point]] = {}
        rows_out: list[list[str]] = []
        laid: list[tuple[Component, float, float, list[str]]] = []  # comp, width, height, bonds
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
            h, w = self.wrap_rows(comp, 0.0, extra_v, bond_paths, rows_out)
            laid.append((comp, w, h, [b for b in bond_paths if b not in before]))
        width = self.pack_parts(laid, bond_paths, extra_v)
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
        return Layout(boxes, bond_paths, self.signal_paths, rows_out, width, height)
