"""A whitelisting expression parser: model text to sympy, without ``eval``.

Model files are data.  Their expressions are parsed with :mod:`ast` into a tree that is
checked node by node against a short whitelist (numbers, declared names, arithmetic,
comparisons, conditional selection and a fixed set of functions) and then built into a
sympy expression directly.  Nothing is evaluated, imported or called on the way, and
``sympy.sympify`` never sees the text.
"""

from __future__ import annotations

import ast
import cmath
import keyword
import math
import re
from collections.abc import Callable, Mapping

import sympy

from bg_core.exceptions import ExpressionError

__all__ = ["parse_expression", "constant_value", "FUNCTIONS", "RESERVED_NAMES",
           "MAX_EXPRESSION_LENGTH", "MAX_EXPRESSION_DEPTH", "MAX_UNARY_CHAIN",
           "MAX_CONSTANT_DIGITS"]

#: Longest expression text, in characters.
MAX_EXPRESSION_LENGTH = 4000
#: Deepest nesting of brackets in the text, and of operations in the parsed tree.
MAX_EXPRESSION_DEPTH = 100
#: Longest run of unary signs (``- - -x``).
MAX_UNARY_CHAIN = 16
#: Most decimal digits in the numerator or denominator of a constant, and the largest
#: decimal exponent of a floating-point constant: far beyond any physical value, and well
#: below Python's 4,300-digit limit on printing integers.
MAX_CONSTANT_DIGITS = 300
_MAX_DEPTH = MAX_EXPRESSION_DEPTH
_MAX_BITS = int(MAX_CONSTANT_DIGITS * math.log2(10))
_UNARY_RUN = re.compile(r"(?:[-+~]\s*){" + str(MAX_UNARY_CHAIN + 2) + ",}")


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

#: Names a parameter, input or signal may not take: the functions and constants of the
#: expression language, the time ``t``, and Python keywords (the expressions are
#: parsed, and their numeric code generated, as Python syntax).
RESERVED_NAMES: frozenset[str] = frozenset(
    {*FUNCTIONS, *_CONSTANTS, "t", *keyword.kwlist, *keyword.softkwlist})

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
    _check_text(src, where)
    try:
        tree = ast.parse(src, mode="eval")
    except SyntaxError as err:
        raise ExpressionError(f"{where}: cannot parse {text!r}: {err.msg}") from None
    except (RecursionError, MemoryError):
        raise ExpressionError(f"{where}: expression nesting deeper than the parser "
                              f"allows (at most {MAX_EXPRESSION_DEPTH} levels)") from None
    expr = _Builder(symbols, where, text).build(tree.body, 0)
    bad = expr.atoms(sympy.zoo.func, sympy.nan.func, sympy.oo.func,
                     (-sympy.oo).func, sympy.I.func)
    if bad:
        what = "a complex value" if sympy.I in bad else "a division by zero or an infinite value"
        raise ExpressionError(f"{where}: {text!r} gives {what}, expected a real finite "
                              "expression")
    return expr


def _check_text(src: str, where: str) -> None:
    """Bound bracket nesting and unary-sign chains before the text reaches the parser."""
    depth = top = 0
    for ch in src:
        if ch in "([{":
            depth += 1
            if depth > top:
                top = depth
        elif ch in ")]}":
            depth -= 1
    if top > MAX_EXPRESSION_DEPTH:
        raise ExpressionError(f"{where}: expression nesting deeper than "
                              f"{MAX_EXPRESSION_DEPTH} levels ({top} brackets deep)")
    run = _UNARY_RUN.search(src)
    if run is not None:
        n = sum(c in "-+~" for c in run.group()) - 1
        raise ExpressionError(f"{where}: a chain of {n} unary operators, more than the "
                              f"{MAX_UNARY_CHAIN} allowed")


def constant_value(expr: sympy.Expr, where: str,
                   values: Mapping[sympy.Basic, float] | None = None) -> float | None:
    """The value of an expression at given symbol values, checked real and finite.

    The value is computed in floating point, node by node, without sympy's arbitrary
    precision (which can take hours on ``exp(exp(exp(100)))``) and without substituting
    into the expression (which makes sympy evaluate comparisons of huge constants).

    Parameters
    ----------
    expr : sympy.Expr
        The expression.
    where : str
        Prefix of error messages.
    values : mapping of sympy.Symbol to float, optional
        Values of symbols (the nominal parameters).

    Returns
    -------
    float or None
        The value, or None if the expression uses a symbol without a value (a state, an
        input, ``t``) or a construct this evaluation does not cover.

    Raises
    ------
    ExpressionError
        If the value is complex, infinite or undefined (``nan``).

    Examples
    --------
    >>> import sympy
    >>> constant_value(sympy.sqrt(4), "x")
    2.0
    >>> constant_value(sympy.exp(sympy.Integer(1000)), "element 'R'")
    Traceback (most recent call last):
    ...
    bg_core.exceptions.ExpressionError: element 'R': the value exp(1000) is not a finite \
floating-point number
    """
    v = _numeric(expr, values or {}, {})
    if v is None:
        return None
    if isinstance(v, complex) and abs(v.imag) > 1e-12 * max(1.0, abs(v.real)):
        if not (math.isfinite(v.real) and math.isfinite(v.imag)):
            raise ExpressionError(f"{where}: the value {_short(expr)} is not a finite "
                                  "floating-point number")
        raise ExpressionError(f"{where}: the value {_short(expr)} is complex ({v:.6g}), "
                              "expected a real number")
    r = v.real if isinstance(v, complex) else float(v)
    if not math.isfinite(r):
        raise ExpressionError(f"{where}: the value {_short(expr)} is not a finite "
                              "floating-point number")
    return r


_Num = int | float | complex
_CMATH: Mapping[type, Callable[[complex], complex]] = {
    sympy.exp: cmath.exp, sympy.log: cmath.log, sympy.sin: cmath.sin, sympy.cos: cmath.cos,
    sympy.tan: cmath.tan, sympy.asin: cmath.asin, sympy.acos: cmath.acos,
    sympy.atan: cmath.atan, sympy.sinh: cmath.sinh, sympy.cosh: cmath.cosh,
    sympy.tanh: cmath.tanh,
}
_RELATIONS: Mapping[type, Callable[[float, float], bool]] = {
    sympy.StrictGreaterThan: lambda a, b: a > b, sympy.GreaterThan: lambda a, b: a >= b,
    sympy.StrictLessThan: lambda a, b: a < b, sympy.LessThan: lambda a, b: a <= b,
    sympy.Eq: lambda a, b: a == b, sympy.Ne: lambda a, b: a != b,
}


def _real(v: _Num) -> float:
    return v.real if isinstance(v, complex) else float(v)


def _numeric(e: sympy.Basic, values: Mapping[sympy.Basic, float],
             memo: dict[sympy.Basic, _Num | None]) -> _Num | None:
    """Floating-point value of a sympy tree (inf on overflow), or None if unknown."""
    if e in memo:
        return memo[e]
    v: _Num | None
    try:
        v = _numeric_node(e, values, memo)
    except (OverflowError, ZeroDivisionError):
        v = math.inf
    except (ValueError, TypeError):
        v = math.nan
    memo[e] = v
    return v


def _numeric_node(e: sympy.Basic, values: Mapping[sympy.Basic, float],
                  memo: dict[sympy.Basic, _Num | None]) -> _Num | None:
    if e in values:
        return float(values[e])
    if isinstance(e, sympy.Integer):
        return int(e)
    if isinstance(e, sympy.Number):
        if e in (sympy.oo, -sympy.oo, sympy.zoo):
            return math.inf
        if e is sympy.nan:
            return math.nan
        return float(e)
    if e is sympy.pi:
        return math.pi
    if e is sympy.E:
        return math.e
    if e is sympy.I:
        return 1j
    if e is sympy.true or e is sympy.false:
        return 1 if e is sympy.true else 0
    if isinstance(e, sympy.Symbol):
        return None
    args = [_numeric(a, values, memo) for a in e.args] \
        if not isinstance(e, sympy.Piecewise) else None
    if args is not None and any(a is None for a in args):
        return None
    vals: list[_Num] = args or []  # type: ignore[assignment]
    if isinstance(e, sympy.Add):
        return sum(vals)
    if isinstance(e, sympy.Mul):
        out: _Num = 1
        for a in vals:
            out = out * a
        return out
    if isinstance(e, sympy.Pow):
        b, x = vals
        if isinstance(b, complex) or isinstance(x, complex) or (_real(b) < 0 and not
                                                                 isinstance(x, int)):
            return complex(b) ** complex(x)
        return float(b) ** x if isinstance(x, int) and abs(x) > 64 else b ** x
    if e.func in _CMATH:
        return _CMATH[e.func](complex(vals[0]))
    if isinstance(e, sympy.Abs):
        return abs(vals[0])
    if isinstance(e, sympy.sign):
        r = _real(vals[0])
        return (r > 0) - (r < 0)
    if isinstance(e, sympy.Min):
        return min(_real(a) for a in vals)
    if isinstance(e, sympy.Max):
        return max(_real(a) for a in vals)
    if isinstance(e, sympy.atan2):
        return math.atan2(_real(vals[0]), _real(vals[1]))
    if type(e) in _RELATIONS:
        return 1 if _RELATIONS[type(e)](_real(vals[0]), _real(vals[1])) else 0
    if isinstance(e, sympy.And):
        return 1 if all(_real(a) != 0 for a in vals) else 0
    if isinstance(e, sympy.Or):
        return 1 if any(_real(a) != 0 for a in vals) else 0
    if isinstance(e, sympy.Not):
        return 0 if _real(vals[0]) != 0 else 1
    if isinstance(e, sympy.Piecewise):
        for expr, cond in e.args:
            c = _numeric(cond, values, memo)
            if c is None:
                return None
            if _real(c) != 0:
                return _numeric(expr, values, memo)
        return math.nan
    return None


def _short(expr: sympy.Basic) -> str:
    text = str(expr)
    return text if len(text) <= 60 else text[:57] + "..."


def _bits(x: sympy.Expr) -> int:
    """Size of a number in bits (numerator or denominator, or binary exponent)."""
    if isinstance(x, sympy.Rational):
        return max(int(x.p).bit_length(), int(x.q).bit_length())
    if isinstance(x, sympy.Float):
        _sign_, man, exp, bc = x._mpf_
        if not man:
            return 0
        return abs(int(exp) + int(bc))
    return 0


def _coeff(x: sympy.Expr) -> sympy.Expr:
    if isinstance(x, sympy.Number):
        return x
    if isinstance(x, sympy.Mul):
        return x.as_coeff_Mul()[0]
    return sympy.Integer(1)


class _Builder:
    def __init__(
        self, symbols: Mapping[str, sympy.Symbol | sympy.Expr], where: str, text: str
    ) -> None:
        self.symbols = symbols
        self.where = where
        self.text = text
        self.memo: dict[sympy.Basic, _Num | None] = {}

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
                if v.bit_length() > _MAX_BITS:
                    raise self.fail(f"integer constant of about {int(v.bit_length() * 0.30103)}"
                                    f" digits, more than the {MAX_CONSTANT_DIGITS} allowed")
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
                return self._bounded(-operand)
            if isinstance(node.op, ast.UAdd):
                return operand
            if isinstance(node.op, ast.Not):
                return sympy.Integer(1) - self._as_value(operand)
            raise self.fail(f"operator {type(node.op).__name__} is not allowed")
        if isinstance(node, ast.BinOp):
            a = self._as_value(self.build(node.left, d))
            b = self._as_value(self.build(node.right, d))
            return self._bounded(self._binop(node.op, a, b))
        if isinstance(node, ast.Compare):
            if len(node.ops) != 1:
                raise self.fail("chained comparisons are not allowed; use two comparisons")
            op = type(node.ops[0])
            if op not in _CMP:
                raise self.fail(f"comparison {op.__name__} is not allowed (use <, <=, >, >=)")
            a = self.build(node.left, d)
            b = self.build(node.comparators[0], d)
            return _CMP[op](self._as_value(a), self._as_value(b))
        if isinstance(node, ast.BoolOp):
            vals = [self._as_bool(self.build(v, d)) for v in node.values]
            if isinstance(node.op, ast.And):
                return sympy.And(*vals)
            return sympy.Or(*vals)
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
            return self._bounded(func(*[self._as_value(a) for a in args]))
        raise self.fail(f"{type(node).__name__} is not allowed in expressions")

    def _binop(self, op: ast.operator, a: sympy.Expr, b: sympy.Expr) -> sympy.Expr:
        if isinstance(op, ast.Add):
            return a + b
        if isinstance(op, ast.Sub):
            return a - b
        if isinstance(op, ast.Mult):
            return a * b
        if isinstance(op, ast.Div):
            if b == 0:
                raise self.fail(f"division by zero in {self.text!r}")
            return a / b
        if isinstance(op, ast.Pow):
            if isinstance(b, sympy.Number) and abs(float(b)) > 64:
                raise self.fail(f"exponent {_short(b)} is larger than 64 in absolute value")
            if isinstance(b, sympy.Number):
                if a == 0 and b < 0:
                    raise self.fail(f"division by zero (0 to a negative power) in {self.text!r}")
                # Bound the size of the number before sympy computes it exactly: nested
                # powers of constants grow without limit ((9**64)**64)**64 ...
                grow = _bits(_coeff(a)) * abs(float(b))
                if grow > _MAX_BITS:
                    raise self.fail(f"a constant larger than 1e{MAX_CONSTANT_DIGITS} in "
                                    f"{self._shown()} (powers of constants nest too far)")
            return a**b
        raise self.fail(f"operator {type(op).__name__} is not allowed")

    def _bounded(self, x: sympy.Expr) -> sympy.Expr:
        if _bits(_coeff(x)) > _MAX_BITS:
            raise self.fail(f"a constant larger than 1e{MAX_CONSTANT_DIGITS} or smaller than "
                            f"1e-{MAX_CONSTANT_DIGITS} in {self._shown()}")
        if isinstance(x, sympy.Basic) and not isinstance(x, sympy.Number) \
                and not x.free_symbols:
            # A constant subexpression: bound its value in floating point before sympy
            # compares it or feeds it to a function (exp(exp(exp(100))) > 1 never ends).
            v = _numeric(x, {}, self.memo)
            if v is not None:
                size = abs(v)
                if math.isnan(size) or size > 10.0**MAX_CONSTANT_DIGITS:
                    what = "that is undefined (nan)" if math.isnan(size) else \
                        "beyond the floating-point range" if math.isinf(size) else \
                        f"larger than 1e{MAX_CONSTANT_DIGITS}"
                    raise self.fail(f"a constant {what} ({_short(x)}) in {self._shown()}")
        return x

    def _shown(self) -> str:
        return repr(self.text) if len(self.text) <= 60 else repr(self.text[:57] + "...")

    @staticmethod
    def _as_value(x: sympy.Basic) -> sympy.Expr:
        if isinstance(x, sympy.logic.boolalg.Boolean) and not isinstance(x, sympy.Expr):
            return sympy.Piecewise((1, x), (0, True))
        return x

    def _as_bool(self, x: sympy.Basic) -> sympy.Basic:
        if isinstance(x, sympy.logic.boolalg.Boolean):
            return x
        return sympy.Ne(x, 0)
