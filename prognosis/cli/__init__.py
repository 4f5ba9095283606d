"""The ``prognosis`` command line.

Each subcommand module registers its parser and a ``run(args) -> int`` function; every
subcommand parses its arguments, calls library functions and renders the result.  This
package is the only place that prints or exits.  Exit codes: 0 success, 2 bad input (one
line on stderr naming the culprit), 1 internal error.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from bg_core.exceptions import BondGraphError

__all__ = ["main", "build_parser"]

_MODULES = ("_model", "_diagnosis", "_query", "_campaign", "_prognosis", "_rul")


class _ArgumentError(Exception):
    pass


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        raise _ArgumentError(f"{self.prog}: {message}")


def build_parser() -> argparse.ArgumentParser:
    """Build the argument parser with every available subcommand.

    Returns
    -------
    argparse.ArgumentParser
        The parser.
    """
    import importlib

    from bg_core._version import __version__

    parser = _Parser(prog="prognosis", description=(
        "Bond-graph modelling, diagnosis and Bayesian fault prognosis "
        "(EMU traction chains first)."))
    parser.add_argument("--version", action="version", version=f"bg-prognosis {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name in _MODULES:
        try:
            mod = importlib.import_module(f"prognosis.cli.{name}")
        except ModuleNotFoundError as err:
            if err.name == f"prognosis.cli.{name}":
                continue
            raise
        mod.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line.

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments (``sys.argv[1:]`` by default).

    Returns
    -------
    int
        The exit code (also passed to ``sys.exit`` when run as a script).
    """
    args_list = list(sys.argv[1:] if argv is None else argv)
    try:
        parser = build_parser()
        args = parser.parse_args(args_list)
        if not getattr(args, "command", None):
            parser.print_help()
            return 2
        code = int(args.func(args) or 0)
    except _ArgumentError as err:
        print(f"error: {err}", file=sys.stderr)
        return _exit(2, argv)
    except BondGraphError as err:
        print(f"error: {_one_line(str(err))}", file=sys.stderr)
        return _exit(2, argv)
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        _forget_interrupt()
        return _exit(130, argv)
    except BrokenPipeError:
        return _exit(0, argv)
    return _exit(code, argv)


def _forget_interrupt() -> None:
    """Keep exit code 130 after a Ctrl-C that was handled.

    CPython 3.11 marks a KeyboardInterrupt that escapes code run from a string by
    ``exec``/``eval`` (sympy's lambdify, dataclass and namedtuple creation) as unhandled,
    even when a caller catches it, and ``python -m`` then ends the process by SIGINT
    instead of with its exit code.  Clear that mark where the interpreter exports it;
    elsewhere the process ends by SIGINT, which a shell reports as 130 too.
    """
    try:
        import ctypes

        ctypes.c_int.in_dll(ctypes.pythonapi, "_Py_UnhandledKeyboardInterrupt").value = 0
    except (ImportError, ValueError, AttributeError, OSError):
        pass


def _one_line(msg: str) -> str:
    return " ".join(msg.split())


def _exit(code: int, argv: Sequence[str] | None) -> int:
    if argv is None:
        sys.exit(code)
    return code
