"""Small value types shared by the bond-graph core."""

from __future__ import annotations

import enum
from dataclasses import dataclass

__all__ = [
    "ElementKind",
    "Causality",
    "StorageForm",
    "Preference",
    "Port",
    "Parameter",
    "ONE_PORT_KINDS",
    "TWO_PORT_KINDS",
    "SOURCE_KINDS",
    "STORAGE_KINDS",
    "FIELD_KINDS",
    "JUNCTION_KINDS",
    "DETECTOR_KINDS",
]


class ElementKind(str, enum.Enum):  # noqa: UP042 - str() of a member stays 'ElementKind.X'
    """The element types of the modelling language."""

    SE = "Se"
    SF = "Sf"
    MSE = "MSe"
    MSF = "MSf"
    R = "R"
    C = "C"
    I = "I"  # noqa: E741 - the bond-graph name of the inertance
    TF = "TF"
    GY = "GY"
    MTF = "MTF"
    MGY = "MGY"
    ZERO = "0"
    ONE = "1"
    IF = "IF"
    CF = "CF"
    DE = "De"
    DF = "Df"


ONE_PORT_KINDS = frozenset(
    {ElementKind.SE, ElementKind.SF, ElementKind.MSE, ElementKind.MSF, ElementKind.R,
     ElementKind.C, ElementKind.I}
)
TWO_PORT_KINDS = frozenset({ElementKind.TF, ElementKind.GY, ElementKind.MTF, ElementKind.MGY})
SOURCE_KINDS = frozenset({ElementKind.SE, ElementKind.SF, ElementKind.MSE, ElementKind.MSF})
STORAGE_KINDS = frozenset({ElementKind.C, ElementKind.I})
FIELD_KINDS = frozenset({ElementKind.IF, ElementKind.CF})
JUNCTION_KINDS = frozenset({ElementKind.ZERO, ElementKind.ONE})
DETECTOR_KINDS = frozenset({ElementKind.DE, ElementKind.DF})


class Causality(enum.Enum):
    """Where the causal stroke of a bond sits.

    ``HEAD``: the stroke is at the head end, so the tail element imposes the effort
    and the head element imposes the flow.  ``TAIL``: the reverse.
    """

    HEAD = "head"
    TAIL = "tail"


class StorageForm(enum.Enum):
    """Causal form of a storage element (C, I, or a field)."""

    INTEGRAL = "integral"
    DERIVATIVE = "derivative"


class Preference(enum.Enum):
    """Preferred storage causality for SCAP."""

    INTEGRAL = "integral"
    DERIVATIVE = "derivative"


@dataclass(frozen=True, slots=True)
class Port:
    """One end of a bond: an element and, for multiports, the port name.

    Parameters
    ----------
    element : str
        Element name.
    name : str or None
        ``"1"``/``"2"`` on two-ports, the declared port name on fields, ``None`` on
        one-ports and junctions.
    """

    element: str
    name: str | None = None

    def __str__(self) -> str:  # noqa: D105
        return self.element if self.name is None else f"{self.element}.{self.name}"


@dataclass(frozen=True, slots=True)
class Parameter:
    """A model parameter with its metadata.

    Parameters
    ----------
    name : str
        Fully prefixed name (``motor.Rs``).
    value : float
        Nominal value.
    unit : str or None
        Unit, carried as a string and shown in output.
    component : str or None
        Component tag (stator, rotor, gearbox, ...) used for component-level FSMs.
    tolerance : float or None
        Relative tolerance (0.02 for 2 %), used for Monte Carlo and adaptive thresholds.
    description : str
        Free text.
    """

    name: str
    value: float
    unit: str | None = None
    component: str | None = None
    tolerance: float | None = None
    description: str = ""
