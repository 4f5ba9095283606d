"""The bond-graph container: elements, bonds, parameters, inputs and sensors."""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from types import MappingProxyType

import networkx as nx
import sympy

from bg_core.elements import Element, Input, Sensor
from bg_core.exceptions import BondError, ElementError, PortError
from bg_core.types import (
    FIELD_KINDS,
    JUNCTION_KINDS,
    ONE_PORT_KINDS,
    TWO_PORT_KINDS,
    ElementKind,
    Parameter,
    Port,
)

__all__ = ["Bond", "BondGraph"]


@dataclass(frozen=True, slots=True)
class Bond:
    """A power bond; power is positive from ``tail`` to ``head``.

    Parameters
    ----------
    name : str
        Bond name (``b1``, ``b2``, ... unless given).
    tail : Port
        The end the half-arrow leaves.
    head : Port
        The end the half-arrow points at.
    """

    name: str
    tail: Port
    head: Port

    def __str__(self) -> str:  # noqa: D105
        return f"{self.name}: {self.tail} -> {self.head}"

    def end(self, element: str) -> str:
        """Return ``"tail"`` or ``"head"`` for the end at ``element``.

        Parameters
        ----------
        element : str
            An element at one end of the bond.

        Returns
        -------
        str
            ``"tail"`` or ``"head"``.

        Raises
        ------
        BondError
            If the element is not on this bond.
        """
        if self.tail.element == element:
            return "tail"
        if self.head.element == element:
            return "head"
        raise BondError(f"bond {self.name!r}: element {element!r} is not on it")

    def other(self, element: str) -> str:
        """Return the element at the other end from ``element``.

        Parameters
        ----------
        element : str
            An element at one end of the bond.

        Returns
        -------
        str
            The element at the other end.
        """
        return self.head.element if self.end(element) == "tail" else self.tail.element


class BondGraph:
    """A bond-graph model under construction (a mutable builder).

    A ``BondGraph`` holds elements, bonds, parameters (with values and metadata),
    known inputs and sensors.  It has no analysis methods: causality, equations,
    ARRs and so on are free functions that take it.  It is not hashable.

    Parameters
    ----------
    name : str
        Model name.
    description : str
        Free text.

    Examples
    --------
    >>> import sympy
    >>> from bg_core.elements import make_element
    >>> bg = BondGraph("rc")
    >>> bg.add(make_element("E", "Se", effort=sympy.Integer(1)))
    >>> bg.add(make_element("j", "1"))
    >>> bg.add(make_element("R", "R", r=sympy.Integer(2)))
    >>> _ = bg.connect("E", "j"); _ = bg.connect("j", "R")
    >>> bg.validate()
    >>> [str(b) for b in bg.bonds]
    ['b1: E -> j', 'b2: j -> R']
    """

    __hash__ = None  # type: ignore[assignment]

    def __init__(self, name: str = "model", description: str = "") -> None:
        self.name = name
        self.description = description
        self._elements: dict[str, Element] = {}
        self._bonds: dict[str, Bond] = {}
        self._parameters: dict[str, Parameter] = {}
        self._inputs: dict[str, Input] = {}
        self._sensors: dict[str, Sensor] = {}
        self._graph = nx.MultiDiGraph()
        self._by_element: dict[str, list[str]] = {}

    # -- building -----------------------------------------------------------------
    def add(self, element: Element) -> None:
        """Add an element.

        Parameters
        ----------
        element : Element
            The element; its name must be new.

        Raises
        ------
        ElementError
            If an element of that name exists.
        """
        if element.name in self._elements:
            raise ElementError(f"element {element.name!r}: duplicate name")
        self._elements[element.name] = element
        self._by_element[element.name] = []
        self._graph.add_node(element.name)

    def connect(
        self, tail: str | Port, head: str | Port, name: str | None = None
    ) -> Bond:
        """Add a bond from ``tail`` to ``head`` (power positive in that direction).

        Parameters
        ----------
        tail, head : str or Port
            Element names, or ports (``Port("K", "1")``) on multiports.
        name : str, optional
            Bond name; ``b<k>`` by default, k counting from 1.

        Returns
        -------
        Bond
            The new bond.

        Raises
        ------
        BondError
            If an end names an unknown element, a bond joins an element to itself, or
            the name is taken.
        PortError
            If a named port does not exist or is already connected.
        """
        t = tail if isinstance(tail, Port) else Port(tail)
        h = head if isinstance(head, Port) else Port(head)
        bname = name if name is not None else f"b{len(self._bonds) + 1}"
        if bname in self._bonds:
            raise BondError(f"bond {bname!r}: duplicate bond name")
        for end in (t, h):
            if end.element not in self._elements:
                raise BondError(
                    f"bond {bname!r} ({t} -> {h}): unknown element {end.element!r}"
                )
            el = self._elements[end.element]
            if end.name is not None:
                if end.name not in el.ports:
                    raise PortError(
                        f"bond {bname!r}: element {el.name!r} has no port {end.name!r}"
                        f" (ports: {', '.join(el.ports) or 'none'})"
                    )
                for other in self._by_element[el.name]:
                    ob = self._bonds[other]
                    taken = [p for p in (ob.tail, ob.head) if p == end]
                    if taken:
                        raise PortError(
                            f"bond {bname!r}: port {end} is already connected "
                            f"(bond {other!r})"
                        )
        if t.element == h.element:
            raise BondError(f"bond {bname!r}: joins element {t.element!r} to itself")
        bond = Bond(bname, t, h)
        self._bonds[bname] = bond
        self._by_element[t.element].append(bname)
        self._by_element[h.element].append(bname)
        self._graph.add_edge(t.element, h.element, key=bname)
        return bond

    def add_parameter(self, parameter: Parameter) -> None:
        """Add a parameter.

        Parameters
        ----------
        parameter : Parameter
            The parameter; its name must be new among parameters and inputs.

        Raises
        ------
        ElementError
            If the name is taken.
        """
        if parameter.name in self._parameters or parameter.name in self._inputs:
            raise ElementError(f"parameter {parameter.name!r}: duplicate name")
        self._parameters[parameter.name] = parameter

    def add_input(self, inp: Input) -> None:
        """Add a known input signal.

        Parameters
        ----------
        inp : Input
            The input; its name must be new among parameters and inputs.

        Raises
        ------
        ElementError
            If the name is taken.
        """
        if inp.name in self._parameters or inp.name in self._inputs:
            raise ElementError(f"input {inp.name!r}: duplicate name")
        self._inputs[inp.name] = inp

    def add_sensor(self, sensor: Sensor) -> None:
        """Add a sensor (or a simulation-only output).

        Parameters
        ----------
        sensor : Sensor
            The sensor; its name must be new among sensors.

        Raises
        ------
        ElementError
            If the name is taken or ``at`` names no element.
        """
        if sensor.name in self._sensors:
            raise ElementError(f"sensor {sensor.name!r}: duplicate name")
        if sensor.at not in self._elements:
            raise ElementError(
                f"sensor {sensor.name!r}: 'at' names unknown element {sensor.at!r}"
            )
        self._sensors[sensor.name] = sensor

    def replace_element(self, element: Element) -> None:
        """Replace an element of the same name, keeping its bonds.

        Parameters
        ----------
        element : Element
            The new element.

        Raises
        ------
        ElementError
            If no element of that name exists.
        """
        if element.name not in self._elements:
            raise ElementError(f"element {element.name!r}: not in the model")
        self._elements[element.name] = element

    def set_parameter_value(self, name: str, value: float) -> None:
        """Change a parameter's value, keeping its metadata.

        Parameters
        ----------
        name : str
            Parameter name.
        value : float
            New value.

        Raises
        ------
        ElementError
            If there is no such parameter.
        """
        if name not in self._parameters:
            raise ElementError(f"parameter {name!r}: not in the model")
        p = self._parameters[name]
        self._parameters[name] = Parameter(
            p.name, float(value), p.unit, p.component, p.tolerance, p.description
        )

    # -- reading ------------------------------------------------------------------
    @property
    def elements(self) -> Mapping[str, Element]:
        """Read-only view of the elements, in insertion order."""
        return MappingProxyType(self._elements)

    @property
    def bonds(self) -> tuple[Bond, ...]:
        """The bonds, in insertion order."""
        return tuple(self._bonds.values())

    @property
    def parameters(self) -> Mapping[str, Parameter]:
        """Read-only view of the parameters."""
        return MappingProxyType(self._parameters)

    @property
    def inputs(self) -> Mapping[str, Input]:
        """Read-only view of the known inputs."""
        return MappingProxyType(self._inputs)

    @property
    def sensors(self) -> Mapping[str, Sensor]:
        """Read-only view of the sensors and outputs."""
        return MappingProxyType(self._sensors)

    def bond(self, name: str) -> Bond:
        """Return the bond of that name.

        Parameters
        ----------
        name : str
            Bond name.

        Returns
        -------
        Bond
            The bond.

        Raises
        ------
        BondError
            If there is no such bond.
        """
        try:
            return self._bonds[name]
        except KeyError:
            raise BondError(f"bond {name!r}: not in the model") from None

    def bonds_of(self, element: str) -> tuple[Bond, ...]:
        """The bonds attached to an element, in the order they were connected.

        Parameters
        ----------
        element : str
            Element name.

        Returns
        -------
        tuple of Bond
            The element's bonds.
        """
        return tuple(self._bonds[b] for b in self._by_element[element])

    def symbols(self) -> dict[str, sympy.Symbol]:
        """Sympy symbols of the parameters and inputs, by name.

        Returns
        -------
        dict
            Name to ``sympy.Symbol``.
        """
        return {n: sympy.Symbol(n) for n in (*self._parameters, *self._inputs)}

    def to_networkx(self) -> nx.MultiDiGraph:
        """A copy of the topology: nodes are elements (with ``kind``), edges are bonds.

        Returns
        -------
        networkx.MultiDiGraph
            Edges keyed by bond name, directed by power.
        """
        g = nx.MultiDiGraph()
        for n, el in self._elements.items():
            g.add_node(n, kind=el.kind.value)
        for b in self._bonds.values():
            g.add_edge(b.tail.element, b.head.element, key=b.name,
                       tail_port=b.tail.name, head_port=b.head.name)
        return g

    def __iter__(self) -> Iterator[Element]:  # noqa: D105
        return iter(self._elements.values())

    def __len__(self) -> int:  # noqa: D105
        return len(self._elements)

    def __repr__(self) -> str:  # noqa: D105
        return (f"BondGraph({self.name!r}, {len(self._elements)} elements, "
                f"{len(self._bonds)} bonds)")

    # -- validation -----------------------------------------------------------------
    def port_bond(self, element: str, port: str) -> Bond:
        """The bond on a named port of a multiport, after :meth:`validate`.

        Parameters
        ----------
        element : str
            A two-port or field.
        port : str
            Port name (``"1"``, ``"2"``, or a field port).

        Returns
        -------
        Bond
            The bond on that port.

        Raises
        ------
        PortError
            If the port has no bond.
        """
        for b in self.bonds_of(element):
            for end in (b.tail, b.head):
                if end.element == element and end.name == port:
                    return b
        raise PortError(f"element {element!r}: port {port!r} is not connected")

    def validate(self) -> None:
        """Check the structure and resolve the ports of two-ports.

        Two-port bonds without an explicit port get port ``1`` if they point into the
        element and ``2`` if they point out.

        Raises
        ------
        PortError
            On a dangling or over-connected element, or an ambiguous two-port.
        ElementError
            On a junction with fewer than two bonds, a field with a missing port, or a
            sensor placed where its kind cannot measure.
        """
        for name, el in self._elements.items():
            bonds = self.bonds_of(name)
            k = el.kind
            if k in ONE_PORT_KINDS:
                if len(bonds) != 1:
                    what = "is not connected (dangling port)" if not bonds else (
                        f"has {len(bonds)} bonds ({', '.join(b.name for b in bonds)})")
                    raise PortError(
                        f"element {name!r} ({k.value}): one-port {what}; expected exactly 1"
                    )
            elif k in JUNCTION_KINDS:
                if len(bonds) < 2:
                    raise ElementError(
                        f"junction {name!r} ({k.value}): has {len(bonds)} bond"
                        f"{'' if len(bonds) == 1 else 's'}; a junction needs at least 2"
                    )
            elif k in TWO_PORT_KINDS:
                self._resolve_two_port(el, bonds)
            elif k in FIELD_KINDS:
                named = {}
                for b in bonds:
                    end = b.tail if b.tail.element == name else b.head
                    if end.name is None:
                        raise PortError(
                            f"bond {b.name!r}: field {name!r} needs a port name "
                            f"({name}.<port>, ports: {', '.join(el.ports)})"
                        )
                    named[end.name] = b.name
                missing = [p for p in el.ports if p not in named]
                if missing:
                    raise PortError(
                        f"field {name!r}: port {missing[0]!r} is not connected (dangling port)"
                    )
            elif bonds:
                raise PortError(f"detector {name!r}: detectors take no power bonds")
        for s in self._sensors.values():
            target = self._elements[s.at]
            if target.kind in JUNCTION_KINDS:
                want = ElementKind.ZERO if s.kind is ElementKind.DE else ElementKind.ONE
                if target.kind is not want:
                    raise ElementError(
                        f"sensor {s.name!r}: a {s.kind.value} measures a "
                        f"{'common effort' if s.kind is ElementKind.DE else 'common flow'}, "
                        f"so it goes on a {want.value}-junction, but {s.at!r} is a "
                        f"{target.kind.value}-junction (put it on the element instead)"
                    )
            elif target.kind not in ONE_PORT_KINDS:
                raise ElementError(
                    f"sensor {s.name!r}: 'at' must be a junction or a one-port element, "
                    f"found {target.kind.value} {s.at!r}"
                )

    def _resolve_two_port(self, el: Element, bonds: tuple[Bond, ...]) -> None:
        name = el.name
        if len(bonds) != 2:
            what = "is not connected (dangling port)" if not bonds else f"has {len(bonds)} bonds"
            raise PortError(f"element {name!r} ({el.kind.value}): two-port {what}; expected 2")
        ends = []
        for b in bonds:
            end = b.tail if b.tail.element == name else b.head
            ends.append((b, end, "tail" if end is b.tail else "head"))
        explicit = {e.name for _, e, _ in ends if e.name is not None}
        assign: dict[str, str] = {}
        if len(explicit) == 2:
            return
        if len(explicit) == 1:
            (given,) = explicit
            rest = "2" if given == "1" else "1"
            for b, e, _ in ends:
                assign[b.name] = e.name if e.name is not None else rest
        else:
            inward = [b for b, _, side in ends if side == "head"]
            outward = [b for b, _, side in ends if side == "tail"]
            if len(inward) != 1:
                which = "point into" if len(inward) == 2 else "point out of"
                raise PortError(
                    f"element {name!r} ({el.kind.value}): both bonds {which} it, so its "
                    f"ports are ambiguous; name them {name}.1 and {name}.2"
                )
            assign[inward[0].name] = "1"
            assign[outward[0].name] = "2"
        for bname, port in assign.items():
            b = self._bonds[bname]
            if b.tail.element == name and b.tail.name is None:
                b = Bond(b.name, Port(name, port), b.head)
            elif b.head.element == name and b.head.name is None:
                b = Bond(b.name, b.tail, Port(name, port))
            self._bonds[bname] = b
