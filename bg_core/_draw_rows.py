"""Rows of a bond-graph layout: wrapping a long band, return lanes, bond routing, packing.

:class:`RowRouter` holds the second half of the layout engine, once the columns and the
vertical positions are known (:class:`bg_core._draw_layout.Layouter` derives from it): a
long band is cut into rows like lines of text, preferably where one bond and a capsule
boundary are cut, the cut bonds return through channels between the rows, bonds meet a
junction within +-40 degrees of the horizontal and 38 degrees apart, and the parts of a
model that are not connected are packed in shelves below the largest.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping

from bg_core._draw_geometry import (
    ASPECT,
    LANE,
    MAX_ROW_WIDTH,
    ROW_GAP,
    Box,
    Component,
    Point,
)

__all__ = ["RowRouter"]


class RowRouter:
    """Row wrapping and bond routing over the state of a layout in progress.

    A base class of :class:`~bg_core._draw_layout.Layouter`, which sets the attributes
    below before calling :meth:`wrap_rows` and :meth:`pack_parts`.

    Attributes
    ----------
    wrap : bool
        Whether long bands may be wrapped.
    group_of : callable
        Element name to its capsule prefix, or None.
    boxes : dict
        Label key to its :class:`~bg_core._draw_geometry.Box`.
    rel : dict
        Skeleton node to the offsets of its satellites and sensors.
    ext : dict
        Skeleton node to its extent (left, right, up, down).
    bond_route : dict
        Bond name to the skeleton nodes along it.
    layer_x, layer_left, layer_right : list of float
        Centre, left and right extents of each column of the component being laid out.
    """

    wrap: bool
    group_of: Callable[[str], str | None]
    boxes: dict[str, Box]
    rel: dict[str, dict[str, Point]]
    ext: dict[str, tuple[float, float, float, float]]
    bond_route: dict[str, list[str]]
    layer_x: list[float]
    layer_left: list[float]
    layer_right: list[float]

    def rows_for(self, comp: Component) -> list[int]:
        """The first layer of each row when the band is wrapped."""
        depth = len(comp.layers)
        if not self.wrap or depth < 4:
            return [0]
        width = self.layer_x[-1] + self.layer_right[-1]
        top = min(self.boxes[n].y - self.ext[n][2] for lay in comp.layers for n in lay)
        bot = max(self.boxes[n].y + self.ext[n][3] for lay in comp.layers for n in lay)
        height = bot - top + ROW_GAP + 2 * LANE
        nrows = max(math.ceil(width / MAX_ROW_WIDTH),
                    round(math.sqrt(width / (ASPECT * height))), 1)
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

    def pack_parts(self, laid: list[tuple[Component, float, float, list[str]]],
              bond_paths: dict[str, list[Point]], extra_v: float) -> float:
        """Place the parts of a model that are not connected.

        The largest goes first, then the others side by side in shelves below it, as
        wide as the largest.
        """
        order = sorted(range(len(laid)), key=lambda i: -len(laid[i][0].nodes))
        limit = max([6.0] + [laid[i][1] for i in order[:1]])
        gap = ROW_GAP + 2 * extra_v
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

    def wrap_rows(self, comp: Component, y0: float, extra_v: float,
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
            dx = (n_in + 1) * LANE if n_in else 0.0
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
            width = max(width, right + (n_out + 1) * LANE if n_out else right)
            y0 = bot + dy
            if n_out:
                y0 += ROW_GAP + (n_out - 1) * LANE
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
                xr = row_right[r] + (nseg - i) * LANE
                yc = row_bot[r] + ROW_GAP / 2 + (nseg - 1 - i) * LANE
                xl = (nseg - i) * LANE
                route[(u, v)] = [(xr, self.boxes[u].y), (xr, yc), (xl, yc),
                                 (xl, self.boxes[v].y)]
        angle = self.port_angles(comp, set(route))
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
                    pts.extend(self.bend(a, c, angle))
                pts.append((self.boxes[c].x, self.boxes[c].y))
            bond_paths[bname] = pts
        return y0, width

    def port_angles(self, comp: Component, cut: set[tuple[str, str]]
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

    def bend(self, a: str, c: str, angle: Mapping[tuple[str, str], float]) -> list[Point]:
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
