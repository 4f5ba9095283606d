"""A whitelisting expression parser: model text to sympy, without ``eval``.

Model files are data.  Their expressions are parsed with :mod:`ast` into a tree that is
checked node by node against a short whitelist (numbers, declared names, arithmetic,
comparisons, conditional selection and a fixed set of functions) and then built into a
sympy expression directly.  Nothing is evaluated, imported or called on the way, and
``sympy.sympify`` never sees the text.
"""

from __future__ import annotations

import ast
import math
from collections.abc import Callable, Mapping

import sympy

from bg_core.exceptions import ExpressionError

__all__ = ["parse_expression", "FUNCTIONS", "MAX_EXPRESSION_LENGTH"]

MAX_EXPRESSION_LENGTH = 4000
_MAX_DEPTH = 60


def _sign(x: sympy.Expr) -> sympy.Expr:
    return sympy.sign(x)


def _min(*args: sympy.Expr) -> sympy.Expr:
    return sympy.Min(*args)


def _max(*args: sympy.Expr) -> sympy.Expr:
    return sympy.Max(*args)


def _step(x: sympy.Expr) -> sympy.Expr:
    return sympy.Piecewise((1, x >= 0), (0, True))


def _where(cond: sympy.Basic, a: sympy.Expr, b: sympy.Expr) -> sympy.Expr:
    return sympy.Piecewise((a, cond), (b, True))


def _sat(x: sympy.Expr, lo: sympy.Expr, hi: sympy.Expr) -> sympy.Expr:
    return sympy.Min(sympy.Max(x, lo), hi)


#: The functions a model expression may call, with their argument counts.
FUNCTIONS: Mapping[str, tuple[Callable[..., sympy.Expr], tuple[int, int]]] = {
    "sin": (sympy.sin, (1, 1)),
    "cos": (sympy.cos, (1, 1)),
    "tan": (sympy.tan, (1, 1)),
    "asin": (sympy.asin, (1, 1)),
    "acos": (sympy.acos, (1, 1)),
    "atan": (sympy.atan, (1, 1)),
    "atan2": (sympy.atan2, (2, 2)),
    "sinh": (sympy.sinh, (1, 1)),
    "cosh": (sympy.cosh, (1, 1)),
    "tanh": (sympy.tanh, (1, 1)),
    "exp": (sympy.exp, (1, 1)),
    "log": (sympy.log, (1, 1)),
    "sqrt": (sympy.sqrt, (1, 1)),
    "abs": (sympy.Abs, (1, 1)),
    "sign": (_sign, (1, 1)),
    "min": (_min, (2, 8)),
    "max": (_max, (2, 8)),
    "step": (_step, (1, 1)),
    "where": (_where, (3, 3)),
    "sat": (_sat, (3, 3)),
}

_CONSTANTS: Mapping[str, sympy.Expr] = {"pi": sympy.pi}

_CMP = {
    ast.Gt: sympy.StrictGreaterThan,
    ast.GtE: sympy.GreaterThan,
    ast.Lt: sympy.StrictLessThan,
    ast.LtE: sympy.LessThan,
}


def _dotted(node: ast.AST) -> str | None:
    """Return ``a.b.c`` for an attribute chain of plain names, else None."""
    parts: list[str] = []
    while isinstance(node, ast.Attribute):
        parts.append(node.attr)
        node = node.value
    if isinstance(node, ast.Name):
        parts.append(node.id)
        return ".".join(reversed(parts))
    return None


def parse_expression(
    text: str | float | int,
    symbols: Mapping[str, sympy.Symbol | sympy.Expr],
    *,
    where: str = "expression",
) -> sympy.Expr:
    """Parse one model expression into sympy, accepting only whitelisted constructs.

    Parameters
    ----------
    text : str or float or int
        The expression, for example ``"0.1*(t > 0.5)"`` or ``"Psi*p_L/La"``.  Numbers are
        accepted as they are.
    symbols : mapping of str to sympy expression
        The names the expression may use, with what each stands for.  Dotted names
        (``motor.Rs``) are looked up whole.
    where : str
        Where the expression comes from, used in error messages
        (``"element 'R_a', key 'r'"``).

    Returns
    -------
    sympy.Expr
        The parsed expression.  A comparison used as a value becomes a 0/1
        ``Piecewise``.

    Raises
    ------
    ExpressionError
        If the text is not a single expression, uses a name not in ``symbols``, calls a
        function outside :data:`FUNCTIONS`, or uses any other construct (attribute access
        on values, subscripts, lambdas, strings, keyword arguments, ...).

    Examples
    --------
    >>> import sympy
    >>> R, t = sympy.symbols("R t")
    >>> parse_expression("2*R*sin(t)", {"R": R, "t": t})
    2*R*sin(t)
    >>> parse_expression("__import__('os')", {})
    Traceback (most recent call last):
    ...
    bg_core.exceptions.ExpressionError: expression: '__import__' is not an allowed function \
(allowed: abs, acos, asin, atan, atan2, cos, cosh, exp, log, max, min, sat, sign, sin, sinh, \
sqrt, step, tan, tanh, where)
    """
    if isinstance(text, bool):
        raise ExpressionError(f"{where}: expected a number or an expression, found {text!r}")
    if isinstance(text, int | float):
        if not math.isfinite(float(text)):
            raise ExpressionError(f"{where}: expected a finite number, found {text!r}")
        return sympy.Float(text) if isinstance(text, float) else sympy.Integer(text)
    if not isinstance(text, str):
        raise ExpressionError(
            f"{where}: expected a number or an expression string, found {type(text).__name__}"
        )
    src = text.strip()
    if not src:
        raise ExpressionError(f"{where}: the expression is empty")
    if len(src) > MAX_EXPRESSION_LENGTH:
        raise ExpressionError(
            f"{where}: the expression is {len(src)} characters long, "
            f"more than the {MAX_EXPRESSION_LENGTH} allowed"
        )
    src = src.replace("^", "**")
    try:
        tree = ast.parse(src, mode="eval")
    except SyntaxError as err:
        raise ExpressionError(f"{where}: cannot parse {text!r}: {err.msg}") from None
    return _Builder(symbols, where, text).build(tree.body, 0)


class _Builder:
    def __init__(
        self, symbols: Mapping[str, sympy.Symbol | sympy.Expr], where: str, text: str
    ) -> None:
        self.symbols = symbols
        self.where = where
        self.text = text

    def fail(self, what: str) -> ExpressionError:
        return ExpressionError(f"{self.where}: {what}")

    def build(self, node: ast.AST, depth: int) -> sympy.Expr:
        if depth > _MAX_DEPTH:
            raise self.fail(f"the expression is nested more than {_MAX_DEPTH} levels deep")
        d = depth + 1
        if isinstance(node, ast.Constant):
            v = node.value
            if isinstance(v, bool) or not isinstance(v, int | float):
                raise self.fail(f"constant {v!r} is not a number")
            if isinstance(v, int):
                return sympy.Integer(v)
            if not math.isfinite(v):
                raise self.fail(f"constant {v!r} is not finite")
            return sympy.Float(v)
        if isinstance(node, ast.Name | ast.Attribute):
            name = _dotted(node)
            if name is None:
                raise self.fail("attribute access is not allowed in expressions")
            if name in self.symbols:
                return self.symbols[name]
            if name in _CONSTANTS:
                return _CONSTANTS[name]
            if name in FUNCTIONS:
                raise self.fail(f"function {name!r} used without arguments")
            raise self.fail(f"unknown name {name!r} in {self.text!r}")
        if isinstance(node, ast.UnaryOp):
            operand = self.build(node.operand, d)
            if isinstance(node.op, ast.USub):
                return -operand
            if isinstance(node.op, ast.UAdd):
                return operand
            if isinstance(node.op, ast.Not):
                return sympy.Integer(1) - self._as_value(operand)
            raise self.fail(f"operator {type(node.op).__name__} is not allowed")
        if isinstance(node, ast.BinOp):
            a = self._as_value(self.build(node.left, d))
            b = self._as_value(self.build(node.right, d))
            op = node.op
            if isinstance(op, ast.Add):
                return a + b
            if isinstance(op, ast.Sub):
                return a - b
            if isinstance(op, ast.Mult):
                return a * b
            if isinstance(op, ast.Div):
                return a / b
            if isinstance(op, ast.Pow):
                if isinstance(b, sympy.Number) and abs(float(b)) > 64:
                    raise self.fail(f"exponent {b} is larger than 64 in absolute value")
                return a**b
            raise self.fail(f"operator {type(op).__name__} is not allowed")
        if isinstance(node, ast.Compare):
            if len(node.ops) != 1:
                raise self.fail("chained comparisons are not allowed; use two comparisons")
            op = type(node.ops[0])
            if op not in _CMP:
                raise self.fail(f"comparison {op.__name__} is not allowed (use <, <=, >, >=)")
            a = self.build(node.left, d)
            b = self.build(node.comparators[0], d)
            return _CMP[op](self._as_value(a), self._as_value(b))  # type: ignore[no-any-return]
        if isinstance(node, ast.BoolOp):
            vals = [self._as_bool(self.build(v, d)) for v in node.values]
            if isinstance(node.op, ast.And):
                return sympy.And(*vals)  # type: ignore[no-any-return]
            return sympy.Or(*vals)  # type: ignore[no-any-return]
        if isinstance(node, ast.IfExp):
            cond = self._as_bool(self.build(node.test, d))
            return sympy.Piecewise(
                (self._as_value(self.build(node.body, d)), cond),
                (self._as_value(self.build(node.orelse, d)), True),
            )
        if isinstance(node, ast.Call):
            fname = _dotted(node.func) if isinstance(node.func, ast.Name) else None
            if fname is None or fname not in FUNCTIONS:
                shown = fname if fname is not None else ast.unparse(node.func)
                allowed = ", ".join(sorted(FUNCTIONS))
                raise self.fail(f"{shown!r} is not an allowed function (allowed: {allowed})")
            if node.keywords:
                raise self.fail(f"function {fname!r} takes no keyword arguments")
            func, (lo, hi) = FUNCTIONS[fname]
            if not lo <= len(node.args) <= hi:
                want = str(lo) if lo == hi else f"{lo} to {hi}"
                raise self.fail(
                    f"function {fname!r} takes {want} arguments, found {len(node.args)}"
                )
            args = [self.build(a, d) for a in node.args]
            if fname == "where":
                return func(self._as_bool(args[0]), self._as_value(args[1]),
                            self._as_value(args[2]))
            return func(*[self._as_value(a) for a in args])
        raise self.fail(f"{type(node).__name__} is not allowed in expressions")

    @staticmethod
    def _as_value(x: sympy.Basic) -> sympy.Expr:
        if isinstance(x, sympy.logic.boolalg.Boolean) and not isinstance(x, sympy.Expr):
            return sympy.Piecewise((1, x), (0, True))
        return x  # type: ignore[return-value]

    def _as_bool(self, x: sympy.Basic) -> sympy.Basic:
        if isinstance(x, sympy.logic.boolalg.Boolean):
            return x
        return sympy.Ne(x, 0)
