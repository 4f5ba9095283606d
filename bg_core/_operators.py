"""Operators of analytical redundancy relations: D, Int, and implicit roots.

``D(x)`` and ``Int(x)`` stand for the time derivative and the integral (from 0, with an
initial value) of a measured signal; :func:`implicit_root` is the numerically solved
root of a law with no closed-form inverse, with its implicit-function derivative, so that
residuals, adaptive thresholds and analytical signatures can use it like any other
expression.  Public names are re-exported by :mod:`bg_core.dbg`.
"""

from __future__ import annotations

import hashlib
import re
from collections.abc import Sequence
from typing import Any

import sympy

__all__ = ["T", "D", "Int", "ImplicitRoot", "implicit_root", "initial_symbol"]

#: The time symbol (the same symbol as :data:`bg_core.equations.T`).
T = sympy.Symbol("t")


class D(sympy.Function):  # type: ignore[misc]
    """Time derivative of a signal, ``D(x) = dx/dt``.

    A linear operator on measured signals: parameters are moved outside it when ARRs are
    built, and ``D(constant) = 0``.  On data it is evaluated by a smoothing differentiator
    (Savitzky-Golay), see :mod:`bg_core.residuals`.

    Examples
    --------
    >>> x = sympy.Symbol("x")
    >>> D(x), D(sympy.Integer(3))
    (D(x), 0)
    """

    nargs = 1

    @classmethod
    def eval(cls, arg: sympy.Expr) -> sympy.Expr | None:  # noqa: D102
        if arg.is_number:
            return sympy.Integer(0)
        if isinstance(arg, Int):
            return arg.args[0]
        return None

    def _latex(self, printer: Any) -> str:
        inner = printer._print(self.args[0])
        if isinstance(self.args[0], sympy.Symbol):
            return rf"\frac{{d {inner}}}{{dt}}"
        return rf"\frac{{d}}{{dt}}\left({inner}\right)"


class Int(sympy.Function):  # type: ignore[misc]
    """Time integral of a signal from the start of the record, ``Int(x) = int_0^t x dtau``.

    The initial value of the integrated storage state is a separate symbol
    (see :func:`initial_symbol`), so ``p = p(0) + Int(e)``.

    Examples
    --------
    >>> Int(sympy.Symbol("w"))
    Int(w)
    """

    nargs = 1

    @classmethod
    def eval(cls, arg: sympy.Expr) -> sympy.Expr | None:  # noqa: D102
        if arg == 0:
            return sympy.Integer(0)
        return None

    def _latex(self, printer: Any) -> str:
        return rf"\int_0^t {printer._print(self.args[0])}\,d\tau"


class ImplicitRoot(sympy.Function):  # type: ignore[misc]
    """A variable defined implicitly by ``G(x, args) = 0`` and solved numerically.

    Base class of the functions made by :func:`implicit_root`; each subclass holds one
    equation ``G`` (a sympy expression in the bound symbol ``x`` and the argument
    symbols).  Numerically (through ``lambdify``, which calls ``_imp_``) the root is found
    sample by sample by a vectorised, damped Newton iteration from the stored initial
    guess; samples where it does not converge give NaN, never a silently wrong value.
    Symbolically, derivatives follow the implicit function theorem,
    ``dx/da_i = -(dG/da_i)/(dG/dx)``.

    This is the numerically computed quantity inside the diagnostic bond graph of
    Samantaray et al. (2006): a nonlinear law that has no closed-form inverse (a creep law
    solved for its flow) is used in implicit form.
    """

    _x: sympy.Symbol
    _vars: tuple[sympy.Symbol, ...]
    _equation: sympy.Expr
    _guess: float
    _numeric: Any = None

    @classmethod
    def equation(cls) -> sympy.Expr:
        """The defining equation ``G`` with its own symbols (``G = 0``)."""
        return cls._equation

    def fdiff(self, argindex: int = 1) -> sympy.Expr:  # noqa: D102
        g = self._equation
        sub = {self._x: self, **dict(zip(self._vars, self.args, strict=True))}
        num = sympy.diff(g, self._vars[argindex - 1]).xreplace(sub)
        den = sympy.diff(g, self._x).xreplace(sub)
        return -num / den

    @classmethod
    def _solver(cls) -> Any:
        if cls._numeric is None:
            dg = sympy.diff(cls._equation, cls._x)
            args = [cls._x, *cls._vars]
            cls._numeric = (sympy.lambdify(args, cls._equation, modules="numpy"),
                            sympy.lambdify(args, dg, modules="numpy"))
        return cls._numeric

    def _latex(self, printer: Any) -> str:
        inner = ", ".join(printer._print(a) for a in self.args)
        return rf"\operatorname{{{self.func.__name__}}}\left({inner}\right)"


def _newton(g: Any, dg: Any, guess: float, args: Sequence[Any]) -> Any:
    """Vectorised damped Newton iteration for ``g(x, *args) = 0`` (NaN if no root)."""
    import numpy as np

    vals = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in args),
                               np.asarray(guess, dtype=float))
    x = np.array(vals[-1], dtype=float)
    a = vals[:-1]
    with np.errstate(all="ignore"):
        gx = np.asarray(g(x, *a), dtype=float) + np.zeros_like(x)
        g0 = np.abs(gx)
        done = gx == 0
        for _ in range(100):
            if done.all():
                break
            step = gx / (np.asarray(dg(x, *a), dtype=float) + np.zeros_like(x))
            step = np.where(done | ~np.isfinite(step), 0.0, step)
            lam = np.ones_like(x)
            xn, gn = x, gx
            for _ in range(30):  # halve the step until |g| decreases
                xn = x - lam * step
                gn = np.asarray(g(xn, *a), dtype=float) + np.zeros_like(x)
                bad = ~(np.abs(gn) < np.abs(gx)) & ~done & (step != 0)
                if not bad.any():
                    break
                lam = np.where(bad, lam / 2, lam)
            small = np.abs(lam * step) <= 1e-12 * (1.0 + np.abs(x))
            x = np.where(done, x, xn)
            gx = np.where(done, gx, gn)
            done = done | small | (gx == 0)
        # a small step is not a root (g may flatten out where it has none): accept only
        # where |g| is round-off against its own slope or its value at the guess
        slope = np.abs(np.asarray(dg(x, *a), dtype=float) + np.zeros_like(x))
        root = (np.abs(gx) <= 1e-9 * slope * (1.0 + np.abs(x))) | (np.abs(gx) <= 1e-9 * g0)
        x = np.where(done & root & np.isfinite(gx), x, np.nan)
    return x if x.ndim else float(x)


_ROOTS: dict[str, type[ImplicitRoot]] = {}


def _root_impl(cls: type[ImplicitRoot]) -> Any:
    def imp(*vals: Any) -> Any:
        g, dg = cls._solver()
        return _newton(g, dg, cls._guess, vals)
    return imp


def implicit_root(var: str, equation: sympy.Expr, x: sympy.Symbol, *,
                  guess: float = 0.0) -> sympy.Expr:
    """The root ``x`` of ``equation = 0`` as a function of the equation's other symbols.

    Parameters
    ----------
    var : str
        The variable the root stands for (names the function, ``root_<var>``).
    equation : sympy.Expr
        ``G(x, ...)``; every free symbol other than ``x`` becomes an argument.
    x : sympy.Symbol
        The unknown.
    guess : float
        Initial value of the Newton iteration (zero: the flow or effort of a resistive
        law at rest, which picks the branch through the origin).

    Returns
    -------
    sympy.Expr
        ``root_<var>_<tag>(a_1, ..., a_n)``, the tag a digest of the equation: the same
        equation always gives the same function, so expressions built twice compare equal.

    Examples
    --------
    >>> import numpy as np
    >>> x, a = sympy.symbols("x a")
    >>> r = implicit_root("x", sympy.atan(x) + x - a, x)
    >>> r  # doctest: +ELLIPSIS
    root_x_...(a)
    >>> f = sympy.lambdify([a], r, modules="numpy")
    >>> y = f(np.array([0.0, 1.0, 2.0]))
    >>> bool(np.allclose(np.arctan(y) + y, [0.0, 1.0, 2.0]))
    True
    >>> sympy.diff(r, a)  # doctest: +ELLIPSIS
    1/(1 + 1/(root_x_...(a)**2 + 1))
    """
    args = tuple(sorted(equation.free_symbols - {x}, key=str))
    key = sympy.srepr((x, equation, guess))
    cls = _ROOTS.get(key)
    if cls is None:
        # the name is fixed by the equation: the same in every process, and two
        # different equations for one variable never share a lambdify name
        tag = hashlib.sha1(key.encode()).hexdigest()[:6]
        name = "root_" + re.sub(r"[^0-9A-Za-z_]", "_", var).strip("_") + "_" + tag

        cls = type(name, (ImplicitRoot,), {
            "_x": x, "_vars": args, "_equation": equation, "_guess": float(guess),
            "nargs": len(args), "__module__": __name__})
        cls._imp_ = staticmethod(_root_impl(cls))
        _ROOTS[key] = cls
    return cls(*args)


def initial_symbol(state: str) -> sympy.Symbol:
    """The symbol of a storage state's initial value, ``<state>(0)``.

    Parameters
    ----------
    state : str
        State name (``p_L_a``).

    Returns
    -------
    sympy.Symbol
        ``p_L_a(0)``.

    Examples
    --------
    >>> initial_symbol("q_C1")
    q_C1(0)
    """
    return sympy.Symbol(f"{state}(0)")
