"""Helpers shared by the subcommands: model loading, output rendering."""

from __future__ import annotations

import argparse
import csv
import io
import json
import os
import stat
import sys
import tempfile
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from bg_core import fileio
from bg_core.exceptions import BondGraphError, DataError, ModelFileError, OutputError
from bg_core.fileio import temporary_path
from prognosis import DEFAULT_MODEL

__all__ = ["add_format", "emit", "emit_table", "load_model_arg", "default_model",
           "check_out_path", "check_output_path", "write_output", "say"]


def say(text: str = "") -> None:
    """Print one line of human output to stdout.

    Parameters
    ----------
    text : str
        The line.
    """
    print(text)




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

    Raises
    ------
    DataError
        If the suffix is not one of ``suffixes``.
    OutputError
        As :func:`check_output_path`.
    """
    p = Path(path)
    if p.suffix.lower() not in suffixes:
        raise DataError(f"{what} {path}: expected a file ending in {' or '.join(suffixes)}")
    return check_output_path(path, what)


def check_output_path(path: str | os.PathLike[str], what: str = "--out") -> Path:
    """Check, before the work starts, that a result file can be written at ``path``.

    Every subcommand that writes a file (``--out``, ``--plot``, ...) calls this while it
    parses its arguments, so that a bad destination fails in a second, not after the
    computation.  The folder is created if missing (as :func:`check_out_path` always
    did); then a probe file is created and removed in it, which also catches read-only
    file systems and permission rules that :func:`os.access` misses.  Write the result
    with :func:`write_output`.

    Parameters
    ----------
    path : path-like
        The result file.
    what : str
        The option, for messages (``"--out"``).

    Returns
    -------
    Path
        The path.

    Raises
    ------
    OutputError
        If the target is a directory or another non-regular file (a device, FIFO), its
        folder cannot be created, or the folder is not writable; exit code 2.

    Examples
    --------
    >>> import tempfile
    >>> check_output_path(tempfile.gettempdir(), "--out")
    Traceback (most recent call last):
    ...
    bg_core.exceptions.OutputError: --out /tmp: is a directory, expected a file name
    """
    p = Path(path)
    if not p.name or p.name in (".", ".."):
        raise OutputError(f"{what} {path}: expected a file name, found a folder")
    try:
        st = os.stat(p)
    except FileNotFoundError:
        st = None
    except NotADirectoryError:
        raise OutputError(f"{what} {path}: its folder {str(p.parent)!r} is not a folder") \
            from None
    except OSError as err:
        raise OutputError(f"{what} {path}: cannot use it ({err.strerror})") from None
    if st is not None and stat.S_ISDIR(st.st_mode):
        raise OutputError(f"{what} {path}: is a directory, expected a file name")
    if st is not None and not stat.S_ISREG(st.st_mode):
        raise OutputError(f"{what} {path}: is not a regular file (a device, FIFO or socket), "
                          "expected a file name")
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise OutputError(f"{what} {path}: its folder {str(p.parent)!r} is a file") from None
    except OSError as err:
        raise OutputError(f"{what} {path}: cannot create its folder ({err.strerror})") \
            from None
    probe = temporary_path(p)
    try:
        fd = os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        os.close(fd)
        os.unlink(probe)
    except OSError as err:
        raise OutputError(f"{what} {path}: its folder {str(p.parent) or '.'!r} is not writable "
                          f"({err.strerror})") from None
    return p


def write_output(path: Path, write: Callable[[Path], Any], what: str = "--out") -> Path:
    """Write a computed result, keeping it in a fallback file if the destination fails.

    ``write(target)`` must write the whole result to ``target`` atomically (through
    :func:`bg_core.fileio.atomic_write`, or a writer that renames into place).  If it
    raises :class:`OSError` (disk full, folder removed or made read-only during the
    work), the result is written once more into the system's temporary folder and the
    error names that file, so that a long computation is not lost.

    Parameters
    ----------
    path : Path
        The destination, checked beforehand with :func:`check_output_path`.
    write : callable
        ``write(target: Path)``.
    what : str
        The option, for messages.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    OutputError
        If the destination cannot be written; the message names the fallback file that
        holds the result, or says it is lost when the temporary folder failed too.
    """
    try:
        write(path)
        return path
    except OSError as err:
        reason = err.strerror or str(err)
    fd, name = tempfile.mkstemp(prefix=f"prognosis-{path.stem}-", suffix=path.suffix)
    os.close(fd)
    fallback = Path(name)
    try:
        write(fallback)
    except OSError as err2:
        fallback.unlink(missing_ok=True)
        raise OutputError(f"{what} {path}: cannot write it ({reason}); the result is lost "
                          f"(the temporary folder failed too: {err2.strerror or err2})") \
            from None
    raise OutputError(f"{what} {path}: cannot write it ({reason}); the result was kept in "
                      f"{fallback}")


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
    fileio.atomic_write_text(path, text)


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
