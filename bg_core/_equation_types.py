"""The symbols of bond variables and the value types of derived equations.

``T``, the effort, flow and derivative symbols, :class:`AlgebraicLoop` and
:class:`StateEquations`; :mod:`bg_core.equations` re-exports them.
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy

__all__ = ["AlgebraicLoop", "StateEquations", "T", "derivative_symbol", "effort_symbol",
           "flow_symbol"]

#: The time symbol of every model.
T = sympy.Symbol("t")


def effort_symbol(bond: str) -> sympy.Symbol:
    """The symbol of a bond's effort.

    Parameters
    ----------
    bond : str
        Bond name.

    Returns
    -------
    sympy.Symbol
        ``e[<bond>]``.
    """
    return sympy.Symbol(f"e[{bond}]")


def flow_symbol(bond: str) -> sympy.Symbol:
    """The symbol of a bond's flow.

    Parameters
    ----------
    bond : str
        Bond name.

    Returns
    -------
    sympy.Symbol
        ``f[<bond>]``.
    """
    return sympy.Symbol(f"f[{bond}]")


def derivative_symbol(name: str) -> sympy.Symbol:
    """The symbol standing for the time derivative of a state or input.

    Parameters
    ----------
    name : str
        State or input name.

    Returns
    -------
    sympy.Symbol
        ``der(<name>)``.
    """
    return sympy.Symbol(f"der({name})")


@dataclass(frozen=True, slots=True)
class AlgebraicLoop:
    """An algebraic loop: bond variables that depend on each other with no state between.

    Parameters
    ----------
    variables : tuple of str
        The bond variables of the loop (``e[b3]``, ``f[b5]``, ...).
    elements : tuple of str
        The elements that compute them.
    linear : bool
        Whether the loop equations are linear in the loop variables.
    solved : bool
        Whether the loop was solved symbolically.
    """

    variables: tuple[str, ...]
    elements: tuple[str, ...]
    linear: bool
    solved: bool


@dataclass(frozen=True, slots=True)
class StateEquations:
    """Explicit state equations ``dx/dt = f(x, u, theta, t)`` and outputs ``y``.

    Parameters
    ----------
    name : str
        Model name.
    states : tuple of sympy.Symbol
        States in deterministic order (model order of their storage elements).
    state_elements : tuple of str
        The storage element of each state.
    state_units : tuple of str or None
        Unit of each state where the model gives one.
    inputs : tuple of sympy.Symbol
        Known inputs, followed by the input derivatives ``der(u)`` the equations need.
    input_exprs : tuple of sympy.Expr
        Each input as an expression of ``t`` and parameters.
    input_units : tuple of str or None
        Units of the inputs.
    params : tuple of sympy.Symbol
        Parameters, in model order.
    param_values : tuple of float
        Nominal values.
    param_units : tuple of str or None
        Units of the parameters.
    rhs : sympy.ImmutableMatrix
        Column of state derivatives.
    outputs : tuple of str
        Sensor and output names.
    output_units : tuple of str or None
        Their units.
    out : sympy.ImmutableMatrix
        Column of output expressions.
    bonds : tuple of str
        Bond names, in model order.
    efforts, flows : sympy.ImmutableMatrix
        Every bond's effort and flow in states, inputs and parameters.
    derivative_storage : tuple of str
        Storage elements in derivative causality (folded into the equations).
    algebraic_loops : tuple of AlgebraicLoop
        Loops met, solved or not.
    """

    name: str
    states: tuple[sympy.Symbol, ...]
    state_elements: tuple[str, ...]
    state_units: tuple[str | None, ...]
    inputs: tuple[sympy.Symbol, ...]
    input_exprs: tuple[sympy.Expr, ...]
    input_units: tuple[str | None, ...]
    params: tuple[sympy.Symbol, ...]
    param_values: tuple[float, ...]
    param_units: tuple[str | None, ...]
    rhs: sympy.ImmutableMatrix
    outputs: tuple[str, ...]
    output_units: tuple[str | None, ...]
    out: sympy.ImmutableMatrix
    bonds: tuple[str, ...]
    efforts: sympy.ImmutableMatrix
    flows: sympy.ImmutableMatrix
    derivative_storage: tuple[str, ...]
    algebraic_loops: tuple[AlgebraicLoop, ...]

    @property
    def n_states(self) -> int:
        """Number of states."""
        return len(self.states)

    def equations(self) -> dict[str, sympy.Expr]:
        """State name to right-hand side.

        Returns
        -------
        dict
            ``{"p_L": ..., "q_C": ...}`` in state order.
        """
        return {x.name: self.rhs[i, 0] for i, x in enumerate(self.states)}

    def param_dict(self) -> dict[str, float]:
        """Parameter name to nominal value.

        Returns
        -------
        dict
            The nominal parameter values.
        """
        return {p.name: v for p, v in zip(self.params, self.param_values, strict=True)}

    def unsolved_loops(self) -> tuple[AlgebraicLoop, ...]:
        """The algebraic loops that could not be solved symbolically.

        Returns
        -------
        tuple of AlgebraicLoop
            Unsolved loops (empty when the equations are explicit).
        """
        return tuple(lp for lp in self.algebraic_loops if not lp.solved)


