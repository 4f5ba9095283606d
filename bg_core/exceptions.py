"""Exception and warning classes of :mod:`bg_core`.

Every error raised on purpose by the bond-graph core is a :class:`BondGraphError`.
Leaves also subclass a builtin (``ValueError``, ``RuntimeError``), as python-control
does, so that generic handlers keep working.  Messages name the object at fault, what
was expected and what was found.
"""

from __future__ import annotations

from collections.abc import Sequence

__all__ = [
    "BondGraphError",
    "ModelFileError",
    "ExpressionError",
    "ElementError",
    "PortError",
    "BondError",
    "CausalityConflictError",
    "StructuralError",
    "SimulationError",
    "DataError",
    "OutputError",
    "BondGraphWarning",
]


class BondGraphError(Exception):
    """Root of every error raised on purpose by :mod:`bg_core`."""


class ModelFileError(BondGraphError, ValueError):
    """A model or capsule file cannot be read: malformed TOML, unknown key, bad value."""


class ExpressionError(BondGraphError, ValueError):
    """An expression is malformed, uses an unknown name or a forbidden construct."""


class ElementError(BondGraphError, ValueError):
    """An element is ill-defined: unknown type, duplicate name, missing parameter."""


class PortError(BondGraphError, ValueError):
    """A port is misused: dangling, connected twice, or ambiguous on a two-port."""


class BondError(BondGraphError, ValueError):
    """A bond names an unknown element or port, or is otherwise malformed."""


class CausalityConflictError(BondGraphError):
    """Causality cannot be assigned without breaking a causal rule.

    Parameters
    ----------
    message : str
        The one-line explanation.
    bonds : sequence of str
        Names of the bonds involved in the conflict.
    elements : sequence of str
        Names of the elements involved in the conflict.
    """

    def __init__(
        self, message: str, bonds: Sequence[str] = (), elements: Sequence[str] = ()
    ) -> None:
        super().__init__(message)
        self.bonds = tuple(bonds)
        self.elements = tuple(elements)


class StructuralError(BondGraphError, ValueError):
    """A structural property prevents the requested derivation (e.g. an unsolvable loop)."""


class SimulationError(BondGraphError, RuntimeError):
    """A simulation could not be set up or run.

    Parameters
    ----------
    message : str
        The one-line explanation.
    status : int
        Solver status code (negative on failure).
    """

    def __init__(self, message: str, status: int = -1) -> None:
        super().__init__(message)
        self.status = status
        self.message = message


class DataError(BondGraphError, ValueError):
    """Measured or simulated data do not have the expected form."""


class OutputError(BondGraphError, OSError):
    """A result cannot be written where it was asked for.

    The folder is missing or read-only, the target is a directory, or the disk is full;
    the message names the file, and the fallback file holding the result when there is
    one.
    """


class BondGraphWarning(UserWarning):
    """A modelling caveat that does not stop the derivation."""
