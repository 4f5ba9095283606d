"""Helpers shared by the subcommands: model loading, output rendering."""

from __future__ import annotations

import argparse
import csv
import io
import json
import os
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from bg_core.exceptions import BondGraphError, DataError, ModelFileError

__all__ = ["add_format", "emit", "emit_table", "load_model_arg", "default_model",
           "check_out_path", "say"]


def say(text: str = "") -> None:
    """Print one line of human output to stdout.

    Parameters
    ----------
    text : str
        The line.
    """
    print(text)


#: The shipped model taken when none is named (the EMU traction drive).
DEFAULT_MODEL = "emu_traction"
__all__.append("DEFAULT_MODEL")


def default_model() -> str:
    """Path of the embedded default model, :data:`DEFAULT_MODEL` in the data folder.

    Returns
    -------
    str
        A model file path.

    Raises
    ------
    ModelFileError
        If the data folder does not hold it.
    """
    from bg_core.resources import MODEL_DIR, shipped_models

    if DEFAULT_MODEL in shipped_models():
        return str(MODEL_DIR / f"{DEFAULT_MODEL}.toml")
    raise ModelFileError(f"{MODEL_DIR}: no default model {DEFAULT_MODEL}.toml there "
                         f"({_shipped_text()})")


def _shipped_text() -> str:
    """The shipped model names, for messages."""
    from bg_core.resources import MODEL_DIR, shipped_models

    names = shipped_models()
    return f"shipped models: {', '.join(names)}" if names else f"no models in {MODEL_DIR}"


def load_model_arg(path: str) -> Any:
    """Load a model file named on the command line (shipped names are accepted too).

    Parameters
    ----------
    path : str
        A file path, or the name of a shipped model (``dc_motor``).

    Returns
    -------
    BondGraph
        The validated model.
    """
    from bg_core.io import load_model

    return load_model(_resolve_model(path))


def _resolve_model(path: str) -> Path:
    """A model file path, or a shipped model's, for a name given on the command line.

    A name that is no existing file is looked up among the files of the data folder's
    ``models`` (never as a path below it).
    """
    from bg_core.resources import MODEL_DIR, shipped_models

    p = Path(path)
    if not p.exists() and path in shipped_models():
        p = MODEL_DIR / f"{path}.toml"
    if p.is_dir():
        raise ModelFileError(f"{path}: is a directory, expected a model file (.toml)")
    if not p.exists() and p.suffix != ".toml":
        raise ModelFileError(f"{path}: no such model file, nor a shipped model name "
                             f"({_shipped_text()})")
    return p


def check_out_path(path: str, suffixes: Sequence[str], what: str = "--out") -> Path:
    """Check an output path's suffix and that its folder can be created.

    Parameters
    ----------
    path : str
        The path.
    suffixes : sequence of str
        Allowed suffixes (``.png``, ``.svg``).
    what : str
        The option name, for messages.

    Returns
    -------
    Path
        The path, its parent created.
    """
    p = Path(path)
    if p.suffix.lower() not in suffixes:
        raise DataError(f"{what} {path}: expected a file ending in {' or '.join(suffixes)}")
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise DataError(f"{what} {path}: cannot create its folder ({err.strerror})") from None
    return p


def add_format(p: argparse.ArgumentParser, choices: Sequence[str] = ("table", "json", "csv"),
               default: str = "table") -> None:
    """Add the ``--format`` option.

    Parameters
    ----------
    p : argparse.ArgumentParser
        The subcommand parser.
    choices : sequence of str
        Allowed formats.
    default : str
        Default format.
    """
    p.add_argument("--format", choices=list(choices), default=default,
                   help=f"output format (default {default})")


def emit(obj: Any) -> None:
    """Write a JSON document to stdout.

    Parameters
    ----------
    obj : Any
        A JSON-able object.
    """
    sys.stdout.write(json.dumps(obj, indent=2, default=_default) + "\n")


def _default(o: Any) -> Any:
    try:
        import numpy as np

        if isinstance(o, np.generic):
            return o.item()
        if isinstance(o, np.ndarray):
            return o.tolist()
    except ImportError:  # pragma: no cover
        pass
    return str(o)


def emit_table(rows: Sequence[Mapping[str, Any]], columns: Sequence[str], fmt: str) -> None:
    """Write rows as an aligned text table or CSV.

    Parameters
    ----------
    rows : sequence of mapping
        The rows.
    columns : sequence of str
        Column names, in order.
    fmt : str
        ``"table"`` or ``"csv"``.
    """
    if fmt == "csv":
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=list(columns), extrasaction="ignore",
                           lineterminator="\n")
        w.writeheader()
        for r in rows:
            w.writerow({c: r.get(c, "") for c in columns})
        sys.stdout.write(buf.getvalue())
        return
    cells = [[str(c) for c in columns]] + [[_fmt(r.get(c, "")) for c in columns] for r in rows]
    widths = [max(len(row[i]) for row in cells) for i in range(len(columns))]
    for k, row in enumerate(cells):
        print("  ".join(v.ljust(widths[i]) for i, v in enumerate(row)).rstrip())
        if k == 0:
            print("  ".join("-" * w for w in widths))


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, list | tuple):
        return ", ".join(str(x) for x in v)
    return str(v)


def atomic_write_text(path: Path, text: str) -> None:
    """Write text to a file atomically (temporary name, then rename).

    Parameters
    ----------
    path : Path
        Target.
    text : str
        Content.
    """
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


__all__.append("atomic_write_text")
_ = BondGraphError


def model_path_arg(path: str) -> Path:
    """Resolve a model named on the command line to its file path.

    Parameters
    ----------
    path : str
        A file path, or the name of a shipped model (``emu_traction``).

    Returns
    -------
    Path
        The model file (absolute).

    Examples
    --------
    >>> model_path_arg("dc_motor").name
    'dc_motor.toml'
    """
    p = _resolve_model(path)
    if not p.is_file():
        raise ModelFileError(f"{path}: no such model file; expected a .toml model or the name "
                             f"of a shipped model ({_shipped_text()})")
    return p.resolve()


__all__.append("model_path_arg")
