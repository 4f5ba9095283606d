"""Bond-graph elements as data: the standard library and its key specifications."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import sympy

from bg_core.exceptions import ElementError
from bg_core.types import ElementKind

__all__ = [
    "Element",
    "Law",
    "Input",
    "Sensor",
    "ElementSpec",
    "ELEMENT_SPECS",
    "LAW_SYMBOLS",
    "make_element",
    "state_name",
]

#: The element-local variables a constitutive law may use.  They are distinct from every
#: name a model file can declare (model names cannot contain ``$``).
LAW_SYMBOLS: Mapping[str, sympy.Symbol] = MappingProxyType(
    {v: sympy.Symbol(f"${v}", real=True) for v in ("e", "f", "p", "q")}
)


@dataclass(frozen=True, slots=True)
class Law:
    """A nonlinear constitutive law, ``output = expr(input)``.

    Parameters
    ----------
    output : str
        The variable the law gives: ``"e"`` or ``"f"`` for R, ``"e"`` for C (in terms of
        ``q``), ``"f"`` for I (in terms of ``p``).
    expr : sympy.Expr
        The law's right-hand side, in :data:`LAW_SYMBOLS` and model names.
    text : str
        The law as written in the model file.
    """

    output: str
    expr: sympy.Expr
    text: str = ""


@dataclass(frozen=True, slots=True)
class ElementSpec:
    """What a model file may say about an element of one kind.

    Parameters
    ----------
    kind : ElementKind
        The element kind.
    keys : tuple of str
        Expression keys, the first of which is required unless a law is given.
    ports : int or None
        Number of power ports (None: any number, for junctions; 0 for detectors).
    law_outputs : tuple of str
        The outputs a ``law`` may give, with the variable it must be written in.
    """

    kind: ElementKind
    keys: tuple[str, ...]
    ports: int | None
    law_outputs: Mapping[str, str] = field(default_factory=dict)


ELEMENT_SPECS: Mapping[ElementKind, ElementSpec] = MappingProxyType(
    {
        ElementKind.SE: ElementSpec(ElementKind.SE, ("effort",), 1),
        ElementKind.SF: ElementSpec(ElementKind.SF, ("flow",), 1),
        ElementKind.MSE: ElementSpec(ElementKind.MSE, ("effort",), 1),
        ElementKind.MSF: ElementSpec(ElementKind.MSF, ("flow",), 1),
        ElementKind.R: ElementSpec(ElementKind.R, ("r",), 1, {"e": "f", "f": "e"}),
        ElementKind.C: ElementSpec(ElementKind.C, ("c",), 1, {"e": "q"}),
        ElementKind.I: ElementSpec(ElementKind.I, ("i",), 1, {"f": "p"}),
        ElementKind.TF: ElementSpec(ElementKind.TF, ("n",), 2),
        ElementKind.MTF: ElementSpec(ElementKind.MTF, ("n",), 2),
        ElementKind.GY: ElementSpec(ElementKind.GY, ("r",), 2),
        ElementKind.MGY: ElementSpec(ElementKind.MGY, ("r",), 2),
        ElementKind.ZERO: ElementSpec(ElementKind.ZERO, (), None),
        ElementKind.ONE: ElementSpec(ElementKind.ONE, (), None),
        ElementKind.IF: ElementSpec(ElementKind.IF, (), None),
        ElementKind.CF: ElementSpec(ElementKind.CF, (), None),
        ElementKind.DE: ElementSpec(ElementKind.DE, (), 0),
        ElementKind.DF: ElementSpec(ElementKind.DF, (), 0),
    }
)


@dataclass(frozen=True, slots=True)
class Element:
    """One bond-graph element.

    Parameters
    ----------
    name : str
        Unique element name (prefixed inside capsules, ``motor.R_s``).
    kind : ElementKind
        Element type.
    exprs : mapping of str to sympy.Expr
        Expression keys of the element (``effort``, ``flow``, ``r``, ``c``, ``i``, ``n``).
    law : Law or None
        Nonlinear constitutive law, replacing the linear key.
    ports : tuple of str
        Port names: ``("1", "2")`` for two-ports, the declared names for fields, empty
        otherwise.
    matrix : tuple of tuple of sympy.Expr or None
        Field matrix: inertance (p = M f) for IF, compliance (q = C e) for CF.
    unit : str or None
        Unit of the element's state (storage) or signal (source), for display.
    """

    name: str
    kind: ElementKind
    exprs: Mapping[str, sympy.Expr] = field(default_factory=lambda: MappingProxyType({}))
    law: Law | None = None
    ports: tuple[str, ...] = ()
    matrix: tuple[tuple[sympy.Expr, ...], ...] | None = None
    unit: str | None = None

    def __hash__(self) -> int:  # noqa: D105
        return hash((self.name, self.kind, tuple(sorted(self.exprs.items(), key=str)),
                     self.law, self.ports, self.matrix, self.unit))

    def __eq__(self, other: object) -> bool:  # noqa: D105
        if not isinstance(other, Element):
            return NotImplemented
        return (
            self.name == other.name and self.kind == other.kind
            and dict(self.exprs) == dict(other.exprs) and self.law == other.law
            and self.ports == other.ports and self.matrix == other.matrix
            and self.unit == other.unit
        )

    @property
    def n_ports(self) -> int | None:
        """Number of power ports (None for junctions, which take any number)."""
        if self.kind in (ElementKind.IF, ElementKind.CF):
            return len(self.ports)
        return ELEMENT_SPECS[self.kind].ports


@dataclass(frozen=True, slots=True)
class Input:
    """A known input signal.

    Parameters
    ----------
    name : str
        Input name (its own namespace, shared with parameters).
    expr : sympy.Expr
        Expression of ``t`` and parameters.
    unit : str or None
        Unit, for display.
    text : str
        The expression as written.
    known : bool
        False for an input the diagnosis must treat as unknown (a disturbance, or a flow
        that only a sensor gives): its expression is still used for simulation, but the
        ARRs eliminate it (``known = false`` in the model file).
    """

    name: str
    expr: sympy.Expr
    unit: str | None = None
    text: str = ""
    known: bool = True


@dataclass(frozen=True, slots=True)
class Sensor:
    """A detector: an effort (De) or flow (Df) measurement at a junction or element.

    Parameters
    ----------
    name : str
        Sensor name, which is also the name of the measured signal.
    kind : ElementKind
        ``ElementKind.DE`` or ``ElementKind.DF``.
    at : str
        The junction (De on a 0-junction, Df on a 1-junction) or one-port element whose
        bond is measured.
    unit : str or None
        Unit of the measured signal.
    diagnostic : bool
        True for a sensor (used by diagnosis), False for a simulation-only output.
    """

    name: str
    kind: ElementKind
    at: str
    unit: str | None = None
    diagnostic: bool = True


def _number(v: sympy.Expr | float) -> sympy.Expr:
    if isinstance(v, bool):
        raise ElementError(f"expected a number or an expression, found {v!r}")
    if isinstance(v, int):
        return sympy.Integer(v)
    if isinstance(v, float):
        return sympy.Float(v)
    return v


_POSITIVE = {(ElementKind.I, "i"), (ElementKind.C, "c")}
_UNDEFINED = (sympy.zoo, sympy.nan, sympy.oo, -sympy.oo)


def _check_constant(name: str, kind: ElementKind, key: str, v: sympy.Expr) -> None:
    """A constant key must be real and finite; an inertance or compliance positive."""
    if not isinstance(v, sympy.Basic) or v.free_symbols:
        return
    if v.has(*_UNDEFINED, sympy.I) or v.is_real is False:
        raise ElementError(f"element {name!r}, key {key!r}: expected a real finite value, "
                           f"found {v}")
    if (kind, key) in _POSITIVE and v.is_nonpositive:
        raise ElementError(f"element {name!r}, key {key!r}: expected a positive value, "
                           f"found {v}")


def make_element(
    name: str,
    kind: ElementKind | str,
    *,
    law: Law | None = None,
    ports: tuple[str, ...] = (),
    matrix: tuple[tuple[sympy.Expr, ...], ...] | None = None,
    unit: str | None = None,
    **exprs: sympy.Expr | float,
) -> Element:
    """Build a checked :class:`Element`.

    Parameters
    ----------
    name : str
        Element name.
    kind : ElementKind or str
        Element type (``"R"``, ``ElementKind.R``, ...).
    law : Law, optional
        Nonlinear constitutive law.
    ports : tuple of str, optional
        Port names of a field.
    matrix : tuple of tuple of sympy.Expr, optional
        Field matrix.
    unit : str, optional
        State or signal unit.
    **exprs : sympy.Expr or float
        The element's keys, e.g. ``r=Ra``.

    Returns
    -------
    Element
        The element.

    Raises
    ------
    ElementError
        On an unknown kind, unknown or missing keys, a malformed field, a constant key
        that is not real and finite, or a constant inertance ``i`` or compliance ``c``
        that is not positive.

    Examples
    --------
    >>> import sympy
    >>> make_element("R_a", "R", r=sympy.Symbol("Ra")).exprs["r"]
    Ra
    """
    try:
        k = ElementKind(kind)
    except ValueError:
        allowed = " ".join(e.value for e in ElementKind)
        raise ElementError(
            f"element {name!r}: unknown type {kind!r} (expected one of {allowed})"
        ) from None
    spec = ELEMENT_SPECS[k]
    unknown = sorted(set(exprs) - set(spec.keys))
    if unknown:
        raise ElementError(
            f"element {name!r}: type {k.value} has no key {unknown[0]!r} "
            f"(expected {', '.join(spec.keys) or 'no keys'})"
        )
    if law is not None:
        if not spec.law_outputs:
            raise ElementError(f"element {name!r}: type {k.value} takes no law")
        if law.output not in spec.law_outputs:
            raise ElementError(
                f"element {name!r}: a {k.value} law must give "
                f"{' or '.join(spec.law_outputs)}, found {law.output!r}"
            )
        if spec.keys and spec.keys[0] in exprs:
            raise ElementError(
                f"element {name!r}: give either {spec.keys[0]!r} or 'law', not both"
            )
    elif spec.keys and spec.keys[0] not in exprs:
        raise ElementError(f"element {name!r}: type {k.value} needs key {spec.keys[0]!r}")
    if k in (ElementKind.IF, ElementKind.CF):
        if not ports or matrix is None:
            raise ElementError(f"element {name!r}: a {k.value} field needs 'ports' and 'matrix'")
        if len(set(ports)) != len(ports):
            raise ElementError(f"element {name!r}: duplicate port names in {list(ports)}")
        if len(matrix) != len(ports) or any(len(row) != len(ports) for row in matrix):
            raise ElementError(
                f"element {name!r}: matrix must be {len(ports)}x{len(ports)} "
                f"to match ports {list(ports)}"
            )
    elif ports or matrix is not None:
        raise ElementError(f"element {name!r}: only IF and CF fields take ports and a matrix")
    if k in (ElementKind.TF, ElementKind.GY, ElementKind.MTF, ElementKind.MGY):
        ports = ("1", "2")
    clean = {key: _number(v) for key, v in exprs.items()}
    for key, v in clean.items():
        _check_constant(name, k, key, v)
    return Element(name, k, MappingProxyType(dict(clean)), law, tuple(ports), matrix, unit)


def state_name(element: str, kind: ElementKind, port: str | None = None) -> str:
    """Name of the state of a storage element: ``p_`` for I, ``q_`` for C.

    Capsule prefixes stay in front (``motor.L_s`` -> ``motor.p_L_s``); field states add
    the port (``motor.L.ds`` -> ``motor.p_L_ds``).

    Parameters
    ----------
    element : str
        Element name.
    kind : ElementKind
        I, C, IF or CF.
    port : str, optional
        Field port.

    Returns
    -------
    str
        The state name.

    Examples
    --------
    >>> state_name("motor.L_s", ElementKind.I)
    'motor.p_L_s'
    >>> state_name("C1", ElementKind.C)
    'q_C1'
    """
    letter = "p" if kind in (ElementKind.I, ElementKind.IF) else "q"
    prefix, _, local = element.rpartition(".")
    base = f"{letter}_{local}" + (f"_{port}" if port is not None else "")
    return f"{prefix}.{base}" if prefix else base
