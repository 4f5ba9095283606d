"""Geometry of bond-graph drawings: label boxes, layouts, capsule names, bond clipping.

The spacing constants (inches), the value types the layout engine
(:mod:`bg_core._draw_layout`) fills in and :mod:`bg_core.draw` renders, and the small
helpers on capsule prefixes (``motor.L_s``) and on bond ends that both use.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

from bg_core.types import ElementKind

__all__ = [
    "Point", "PAD", "SAT_GAP", "H_GAP", "FAN_GAP", "SENSOR_GAP", "TRACK_GAP", "GROUP_PAD",
    "ROW_GAP", "LANE", "MAX_ROW_WIDTH", "ASPECT", "SAT_ORDER", "Box", "Layout", "Component",
    "group_of", "ancestors", "capsule_kind", "local", "clip",
]

#: A point of the drawing, in inches.
Point = tuple[float, float]

#: Gap between a label and the end of its bonds (inches; all lengths are).
PAD = 0.035
#: Visible length of a satellite bond (vertical).
SAT_GAP = 0.36
#: Visible length of a bond between columns.
H_GAP = 0.46
#: Gap between satellites fanned out on one side.
FAN_GAP = 0.16
#: Visible length of a signal line.
SENSOR_GAP = 0.26
#: Gap between nodes stacked in one layer.
TRACK_GAP = 0.26
#: Padding inside a capsule box.
GROUP_PAD = 0.09
#: Gap between wrapped rows, before return lanes.
ROW_GAP = 0.34
#: Gap between return lanes.
LANE = 0.13
#: Rows wider than this are wrapped.
MAX_ROW_WIDTH = 15.0
#: Target width/height when wrapping.
ASPECT = 1.9

#: Satellite order when dealing them above and below a junction.
SAT_ORDER = {ElementKind.I: 0, ElementKind.C: 1, ElementKind.R: 2, ElementKind.SE: 3,
             ElementKind.SF: 3, ElementKind.MSE: 3, ElementKind.MSF: 3}


@dataclass
class Box:
    """The box of one label (element, sensor or dummy point) during layout.

    Parameters
    ----------
    key : str
        Element name, ``"sensor:<name>"`` or ``"dummy:<k>"``.
    w, h : float
        Width and height, in inches.
    x, y : float
        Centre; ``y`` grows downwards during layout.
    """

    key: str  # element name, "sensor:<name>" or "dummy:<k>"
    w: float
    h: float
    x: float = 0.0
    y: float = 0.0  # y grows downwards during layout


@dataclass
class Layout:
    """A finished layout: label boxes, bond and signal polylines, rows and extent.

    Parameters
    ----------
    boxes : dict
        Element and sensor key to its box.
    bond_paths : dict
        Bond name to its polyline, tail centre to head centre.
    signal_paths : dict
        Sensor name to its line, measured element centre to sensor centre.
    rows : list of list of str
        Real element names placed in each row (for the capsule boxes).
    width, height : float
        Extent, in inches.
    """

    boxes: dict[str, Box]
    bond_paths: dict[str, list[Point]]  # tail centre ... head centre
    signal_paths: dict[str, list[Point]]  # measured element centre -> sensor centre
    rows: list[list[str]]  # real element names placed in each row (for capsule boxes)
    width: float
    height: float


@dataclass
class Component:
    """One connected part of the junction skeleton, laid out on its own.

    Parameters
    ----------
    nodes : list of str
        Skeleton nodes in breadth-first order from the root.
    root : str
        The node the layering starts from.
    layer : dict
        Node to its layer (column).
    layers : list of list of str
        Real and dummy nodes by layer, in drawing order (top to bottom).
    preds, succs : dict
        Node to its neighbours in the previous and the next layer.
    """

    nodes: list[str]  # skeleton nodes in breadth-first order from the root
    root: str
    layer: dict[str, int] = field(default_factory=dict)
    # real and dummy nodes by layer, in drawing order (top to bottom)
    layers: list[list[str]] = field(default_factory=list)
    preds: dict[str, list[str]] = field(default_factory=dict)
    succs: dict[str, list[str]] = field(default_factory=dict)


def group_of(name: str) -> str | None:
    """The capsule prefix of an element name, or None outside capsules.

    Parameters
    ----------
    name : str
        Element name (``"car.drive2.L_s"``).

    Returns
    -------
    str or None
        ``"car.drive2"``.

    Examples
    --------
    >>> group_of("car.drive2.L_s"), group_of("R_a")
    ('car.drive2', None)
    """
    return name.rsplit(".", 1)[0] if "." in name else None


def ancestors(group: str) -> list[str]:
    """``"a.b.c"`` -> ``["a", "a.b", "a.b.c"]``: the capsule and the capsules around it.

    Parameters
    ----------
    group : str
        Capsule prefix.

    Returns
    -------
    list of str
        The outermost capsule first.
    """
    parts = group.split(".")
    return [".".join(parts[:i]) for i in range(1, len(parts) + 1)]


def capsule_kind(group: str) -> str:
    """The instance name without its number: ``"car.drive2"`` -> ``"drive"``.

    Parameters
    ----------
    group : str
        Capsule prefix.

    Returns
    -------
    str
        The capsule kind (instances of one capsule share a colour).
    """
    return re.sub(r"_?\d+$", "", group.rsplit(".", 1)[-1]) or group


def local(name: str) -> str:
    """An element name without its capsule prefix.

    Parameters
    ----------
    name : str
        Element name.

    Returns
    -------
    str
        The part after the last dot.
    """
    return name.rsplit(".", 1)[1] if "." in name else name


def clip(p: Point, q: Point, box: Box | None, radius: float = 0.0) -> Point:
    """The point where the segment from ``p`` (inside ``box``) towards ``q`` leaves it.

    With ``radius``, at least that far from ``p`` (bond ends around a busy junction).

    Parameters
    ----------
    p, q : tuple of float
        Segment ends; ``p`` is the centre of ``box``.
    box : Box or None
        The label box (None: ``p`` itself).
    radius : float
        Smallest distance from ``p``.

    Returns
    -------
    tuple of float
        The clipped end.
    """
    if box is None:
        return p
    if radius > 0.0:
        edge = clip(p, q, box)
        d = math.hypot(q[0] - p[0], q[1] - p[1]) or 1.0
        r = max(radius, math.hypot(edge[0] - p[0], edge[1] - p[1]))
        return (p[0] + r * (q[0] - p[0]) / d, p[1] + r * (q[1] - p[1]) / d)
    pad = PAD + (0.03 if box.w < box.h else 0.0)  # junction labels: keep strokes clear
    hw, hh = box.w / 2 + pad, box.h / 2 + pad
    dx, dy = q[0] - p[0], q[1] - p[1]
    ts = []
    if abs(dx) > 1e-12:
        ts.append(hw / abs(dx))
    if abs(dy) > 1e-12:
        ts.append(hh / abs(dy))
    t = min(ts + [1.0])
    return (p[0] + t * dx, p[1] + t * dy)

