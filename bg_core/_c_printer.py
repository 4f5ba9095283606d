"""C printing of sympy expressions for lane code: the printer and the helpers it calls.

:class:`LanePrinter` prints the expressions of :mod:`bg_core._codegen` as branch-free C99
with exact double literals; the functions it calls besides libm's are in
:data:`C_HELPERS`, and :data:`SIMD_FUNCTIONS` lists the libm functions that may be
called in their SIMD (libmvec) variants.

References
----------
.. [1] sympy developers, *Code generation* (``sympy.printing.c``),
   https://docs.sympy.org/latest/modules/codegen.html
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import sympy
from sympy.printing.c import C99CodePrinter

__all__ = ["C_HELPERS", "LanePrinter", "SIMD_FUNCTIONS", "c_double"]

#: libm functions that glibc's libmvec provides SIMD variants of (x86-64, glibc >= 2.35);
#: each is declared ``#pragma omp declare simd`` so gcc may call the vector variant.
SIMD_FUNCTIONS: dict[str, int] = {
    "sin": 1, "cos": 1, "tan": 1, "asin": 1, "acos": 1, "atan": 1, "atan2": 2,
    "sinh": 1, "cosh": 1, "tanh": 1, "exp": 1, "log": 1, "pow": 2,
}


class LanePrinter(C99CodePrinter):  # type: ignore[misc]
    """C99 printer for lane code: branch-free helpers, exact double literals.

    ``used`` collects the libm functions the printed code calls.
    """

    def __init__(self) -> None:
        super().__init__({"strict": True, "order": "none"})
        self.used: set[str] = set()

    # numbers ---------------------------------------------------------------
    def _print_Float(self, expr: sympy.Float) -> str:
        return c_double(float(expr))

    def _print_Integer(self, expr: sympy.Integer) -> str:
        return c_double(float(int(expr)))

    def _print_Rational(self, expr: sympy.Rational) -> str:
        return c_double(float(expr))

    def _print_Pi(self, expr: sympy.Expr) -> str:
        return c_double(math.pi)

    def _print_Exp1(self, expr: sympy.Expr) -> str:
        return c_double(math.e)

    def _print_BooleanTrue(self, expr: sympy.Expr) -> str:
        return "1"

    def _print_BooleanFalse(self, expr: sympy.Expr) -> str:
        return "0"

    def _print_NaN(self, expr: sympy.Expr) -> str:
        return "NAN"

    def _print_Infinity(self, expr: sympy.Expr) -> str:
        return "INFINITY"

    def _print_NegativeInfinity(self, expr: sympy.Expr) -> str:
        return "(-INFINITY)"

    def _print_ComplexInfinity(self, expr: sympy.Expr) -> str:
        return "NAN"

    # powers ------------------------------------------------------------------
    def _print_Pow(self, expr: sympy.Pow) -> str:
        base, ex = expr.base, expr.exp
        b = self._print(base)
        if ex.is_Integer:
            n = int(ex)
            if n == 0:
                return "1.0"
            if abs(n) <= 4:
                prod = "*".join([f"({b})"] * abs(n))
                return f"({prod})" if n > 0 else f"(1.0/({prod}))"
            self.used.add("pow")
            return f"pow({b}, {c_double(float(n))})"
        if ex == sympy.S.Half:
            return f"sqrt({b})"
        if ex == -sympy.S.Half:
            return f"(1.0/sqrt({b}))"
        if ex.is_Rational and ex.q == 2 and abs(ex.p) <= 9:
            k = (abs(ex.p) - 1) // 2
            prod = "*".join([f"({b})"] * k + [f"sqrt({b})"])
            return f"({prod})" if ex.p > 0 else f"(1.0/({prod}))"
        self.used.add("pow")
        return f"pow({b}, {self._print(ex)})"

    # functions -------------------------------------------------------------
    def _print_Function(self, expr: sympy.Expr) -> str:
        name = type(expr).__name__
        if name in SIMD_FUNCTIONS or name in ("sqrt", "cbrt", "log1p", "expm1", "hypot"):
            self.used.add(name)
            # cos through a SIMD wrapper: gcc would otherwise fuse sin(u) and cos(u) into
            # a scalar sincos call and give up vectorising the loop
            cname = "bg_cos" if name == "cos" else name
            return f"{cname}({', '.join(self._print(a) for a in expr.args)})"
        return str(super()._print_Function(expr))

    def _print_cos(self, expr: sympy.Expr) -> str:
        return self._print_Function(expr)

    def _print_exp(self, expr: sympy.Expr) -> str:
        self.used.add("exp")
        return f"exp({self._print(expr.args[0])})"

    def _print_log(self, expr: sympy.Expr) -> str:
        self.used.add("log")
        return f"log({self._print(expr.args[0])})"

    def _print_Abs(self, expr: sympy.Expr) -> str:
        return f"fabs({self._print(expr.args[0])})"

    def _print_sign(self, expr: sympy.Expr) -> str:
        return f"bg_sign({self._print(expr.args[0])})"

    def _print_Heaviside(self, expr: sympy.Expr) -> str:
        h0 = self._print(expr.args[1]) if len(expr.args) > 1 else "0.5"
        return f"bg_heaviside({self._print(expr.args[0])}, {h0})"

    def _print_Max(self, expr: sympy.Expr) -> str:
        return self._fold("bg_max", expr.args)

    def _print_Min(self, expr: sympy.Expr) -> str:
        return self._fold("bg_min", expr.args)

    def _fold(self, fn: str, args: Sequence[sympy.Expr]) -> str:
        out = str(self._print(args[0]))
        for a in args[1:]:
            out = f"{fn}({out}, {self._print(a)})"
        return out

    # logic -------------------------------------------------------------------
    def _print_Piecewise(self, expr: sympy.Piecewise) -> str:
        pieces = list(expr.args)
        if pieces[-1].cond == sympy.true:
            out = str(self._print(pieces[-1].expr))
            pieces = pieces[:-1]
        else:
            out = "NAN"
        for e, c in reversed(pieces):
            out = f"(({self._print(c)}) ? ({self._print(e)}) : ({out}))"
        return out

    def _print_ITE(self, expr: sympy.Expr) -> str:
        c, a, b = expr.args
        return f"(({self._print(c)}) ? ({self._print(a)}) : ({self._print(b)}))"

    def _print_Relational(self, expr: sympy.Expr) -> str:
        op = {"==": "==", "!=": "!=", "<": "<", "<=": "<=", ">": ">", ">=": ">="}[expr.rel_op]
        return f"({self._print(expr.lhs)} {op} {self._print(expr.rhs)})"

    def _print_And(self, expr: sympy.Expr) -> str:
        return "(" + " & ".join(f"({self._print(a)})" for a in expr.args) + ")"

    def _print_Or(self, expr: sympy.Expr) -> str:
        return "(" + " | ".join(f"({self._print(a)})" for a in expr.args) + ")"

    def _print_Not(self, expr: sympy.Expr) -> str:
        return f"(!({self._print(expr.args[0])}))"

    def _print_Symbol(self, expr: sympy.Symbol) -> str:
        return str(expr.name)


def c_double(v: float) -> str:
    """A double as a C literal that reads back exactly (``repr``; NAN, INFINITY).

    Parameters
    ----------
    v : float
        The value.

    Returns
    -------
    str
        The literal.

    Examples
    --------
    >>> c_double(2.0), c_double(float("-inf"))
    ('2.0', '(-INFINITY)')
    """
    if math.isnan(v):
        return "NAN"
    if math.isinf(v):
        return "INFINITY" if v > 0 else "(-INFINITY)"
    s = repr(v)
    if "e" not in s and "." not in s:
        s += ".0"
    return s


#: Helper functions the printed code calls (``bg_cos``, ``bg_max``, ``bg_sign``...),
#: put before the model's functions.
C_HELPERS = r"""
#ifdef BGK_LIBMVEC
#pragma omp declare simd notinbranch
__attribute__((noinline, unused)) static double bg_cos(double x) { return cos(x); }
#else
static inline double bg_cos(double x) { return cos(x); }
#endif
static inline double bg_max(double a, double b) { return a > b ? a : b; }
static inline double bg_min(double a, double b) { return a < b ? a : b; }
static inline double bg_sign(double a) { return a > 0.0 ? 1.0 : (a < 0.0 ? -1.0 : 0.0); }
static inline double bg_heaviside(double a, double h0) {
  return a > 0.0 ? 1.0 : (a < 0.0 ? 0.0 : h0);
}
"""
