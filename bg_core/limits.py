"""Input limits, checked before any work is done on what a user hands the toolkit.

Model files, capsules and parameter tables are data from outside.  Before they are
parsed, this module checks that they are regular files of a bounded size (a device such
as ``/dev/zero`` or a FIFO is refused before it is read), and that their TOML text nests
arrays and tables no deeper than :data:`MAX_TOML_DEPTH` and holds no integer longer than
:data:`MAX_INTEGER_DIGITS` digits (the parser would otherwise recurse or convert without
bound).  Each limit is a named constant and each refusal names the limit it hit.

This module imports only :mod:`bg_core.exceptions`.
"""

from __future__ import annotations

import csv
import io
import math
import os
import re
import stat
from collections.abc import Iterable, Sequence
from typing import Any

from bg_core.exceptions import BondGraphError, DataError, ModelFileError

__all__ = [
    "MAX_MODEL_FILE_BYTES",
    "MAX_TABLE_FILE_BYTES",
    "MAX_TOML_DEPTH",
    "MAX_INTEGER_DIGITS",
    "MAX_POINTS",
    "MAX_RHS_EVALUATIONS",
    "MIN_TIME_SPAN",
    "read_text_file",
    "check_toml_text",
    "check_toml_data",
    "check_time_span",
    "check_tolerance",
    "check_csv_table",
]

#: Largest model or capsule file read, in bytes (the shipped ones are under 10 kB).
MAX_MODEL_FILE_BYTES = 4 * 1024 * 1024
#: Largest parameter or data table read as text, in bytes.
MAX_TABLE_FILE_BYTES = 64 * 1024 * 1024
#: Deepest nesting of TOML arrays and inline tables.
MAX_TOML_DEPTH = 32
#: Most digits in one TOML integer.
MAX_INTEGER_DIGITS = 100
#: Most output samples of one simulation.
MAX_POINTS = 1_000_000
#: Most right-hand-side evaluations of one reference simulation before it is stopped.
MAX_RHS_EVALUATIONS = 5_000_000
#: Shortest simulated time span, s (spans near the smallest floating-point numbers never
#: finish: the solver's steps underflow).
MIN_TIME_SPAN = 1e-100

_INT_BOUND = 10**MAX_INTEGER_DIGITS


def read_text_file(path: str | os.PathLike[str], where: str, *,
                   max_bytes: int = MAX_MODEL_FILE_BYTES, what: str = "model file",
                   error: type[BondGraphError] = ModelFileError) -> str:
    """Read a UTF-8 text file, refusing anything but a regular file of bounded size.

    The file is checked with :func:`os.stat` before it is opened (a directory, device,
    FIFO or socket is refused without being opened), opened non-blocking, checked again
    on the open descriptor, and read no further than ``max_bytes + 1`` bytes.

    Parameters
    ----------
    path : path-like
        The file.
    where : str
        Prefix of error messages (usually the file name itself).
    max_bytes : int
        Largest size accepted.
    what : str
        What the file should be, for messages (``"model file"``).
    error : type
        The :class:`~bg_core.exceptions.BondGraphError` subclass raised.

    Returns
    -------
    str
        The text.

    Raises
    ------
    ModelFileError
        (or ``error``) If the file is missing, not a regular file, too large, unreadable
        or not UTF-8.

    Examples
    --------
    >>> read_text_file("/dev/null", "/dev/null")
    Traceback (most recent call last):
    ...
    bg_core.exceptions.ModelFileError: /dev/null: '/dev/null' is not a regular file \
(a device, FIFO or socket), expected a model file
    """
    name = str(path)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise error(f"{where}: file {name!r} not found") from None
    except (OSError, ValueError) as err:
        raise error(f"{where}: cannot read {name!r}: {_reason(err)}") from None
    _check_stat(st, name, where, max_bytes, what, error)
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0)
    try:
        fd = os.open(path, flags)
    except OSError as err:
        raise error(f"{where}: cannot read {name!r}: {_reason(err)}") from None
    try:
        _check_stat(os.fstat(fd), name, where, max_bytes, what, error)
        chunks: list[bytes] = []
        size = 0
        while size <= max_bytes:
            chunk = os.read(fd, min(1 << 20, max_bytes + 1 - size))
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
    except OSError as err:
        raise error(f"{where}: cannot read {name!r}: {_reason(err)}") from None
    finally:
        os.close(fd)
    if size > max_bytes:
        raise error(f"{where}: the file is larger than the {max_bytes} bytes allowed "
                    f"for a {what}")
    data = b"".join(chunks)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as err:
        raise error(f"{where}: cannot read {name!r}: not UTF-8 text (byte {err.start})") \
            from None


def _reason(err: BaseException) -> str:
    return str(getattr(err, "strerror", None) or err)


def _check_stat(st: os.stat_result, name: str, where: str, max_bytes: int, what: str,
                error: type[BondGraphError]) -> None:
    if stat.S_ISDIR(st.st_mode):
        raise error(f"{where}: {name!r} is a directory, expected a {what}")
    if not stat.S_ISREG(st.st_mode):
        raise error(f"{where}: {name!r} is not a regular file (a device, FIFO or socket), "
                    f"expected a {what}")
    if st.st_size > max_bytes:
        raise error(f"{where}: the file is {st.st_size} bytes, more than the {max_bytes} "
                    f"allowed for a {what}")


_TOKEN = re.compile(r'"""|\'\'\'|"|\'|#|[\[\]{}]|[0-9][0-9_]{' + str(MAX_INTEGER_DIGITS) + ",}")
_BASIC_ML_END = re.compile(r'(?s)(?:\\.|[^\\])*?"""')
_BASIC_END = re.compile(r'(?:\\.|[^"\\\n])*"')


def check_toml_text(text: str, where: str) -> None:
    """Refuse TOML text that nests too deeply or holds too long an integer, before parsing.

    A scan over the text (strings and comments skipped) bounds the nesting of arrays and
    inline tables by :data:`MAX_TOML_DEPTH` (the TOML parser recurses once per level) and
    digit runs by :data:`MAX_INTEGER_DIGITS`.  Malformed text that passes is left for
    the parser to report.

    Parameters
    ----------
    text : str
        The TOML text.
    where : str
        Prefix of error messages.

    Raises
    ------
    ModelFileError
        On nesting deeper than :data:`MAX_TOML_DEPTH` or a digit run longer than
        :data:`MAX_INTEGER_DIGITS`, naming the line.

    Examples
    --------
    >>> check_toml_text("a = " + "[" * 40 + "]" * 40, "m.toml")
    Traceback (most recent call last):
    ...
    bg_core.exceptions.ModelFileError: m.toml: line 1: arrays and tables nested deeper \
than 32 levels
    """
    depth = 0
    pos = 0
    n = len(text)
    while pos < n:
        m = _TOKEN.search(text, pos)
        if m is None:
            return
        tok = m.group()
        pos = m.end()
        if tok == "#":
            nl = text.find("\n", pos)
            if nl < 0:
                return
            pos = nl + 1
        elif tok == '"""':
            end = _BASIC_ML_END.match(text, pos)
            if end is None:
                return
            pos = end.end()
        elif tok == "'''":
            end_i = text.find("'''", pos)
            if end_i < 0:
                return
            pos = end_i + 3
        elif tok == '"':
            end = _BASIC_END.match(text, pos)
            if end is not None:
                pos = end.end()
        elif tok == "'":
            end_i = text.find("'", pos)
            nl = text.find("\n", pos)
            if end_i >= 0 and (nl < 0 or end_i < nl):
                pos = end_i + 1
        elif tok in "[{":
            depth += 1
            if depth > MAX_TOML_DEPTH:
                raise ModelFileError(f"{where}: line {_line(text, m.start())}: arrays and "
                                     f"tables nested deeper than {MAX_TOML_DEPTH} levels")
        elif tok in "]}":
            depth = max(0, depth - 1)
        else:
            digits = len(tok.replace("_", ""))
            if digits > MAX_INTEGER_DIGITS:
                raise ModelFileError(f"{where}: line {_line(text, m.start())}: a number of "
                                     f"{digits} digits, more than the {MAX_INTEGER_DIGITS} "
                                     "allowed")


def _line(text: str, pos: int) -> int:
    return text.count("\n", 0, pos) + 1


def check_toml_data(data: Any, where: str) -> None:
    """Refuse parsed TOML that nests too deeply, holds a huge integer or a nan or inf.

    Parameters
    ----------
    data : Any
        What :func:`tomllib.loads` returned.
    where : str
        Prefix of error messages.

    Raises
    ------
    ModelFileError
        Naming the key path (``parameters.Ra.value``) and what was expected.

    Examples
    --------
    >>> check_toml_data({"parameters": {"Ra": {"value": float("nan")}}}, "m.toml")
    Traceback (most recent call last):
    ...
    bg_core.exceptions.ModelFileError: m.toml: key 'parameters.Ra.value': expected a \
finite number, found nan
    """
    stack: list[tuple[Any, str, int]] = [(data, "", 0)]
    while stack:
        obj, key, depth = stack.pop()
        if depth > MAX_TOML_DEPTH:
            raise ModelFileError(f"{where}: key {key!r}: arrays and tables nested deeper "
                                 f"than {MAX_TOML_DEPTH} levels")
        if isinstance(obj, dict):
            items: Iterable[tuple[str, Any]] = ((f"{key}.{k}" if key else str(k), v)
                                                for k, v in obj.items())
        elif isinstance(obj, list):
            items = ((f"{key}[{i}]", v) for i, v in enumerate(obj))
        else:
            if isinstance(obj, bool):
                continue
            if isinstance(obj, int) and abs(obj) >= _INT_BOUND:
                raise ModelFileError(f"{where}: key {key!r}: an integer of more than "
                                     f"{MAX_INTEGER_DIGITS} digits")
            if isinstance(obj, float) and not math.isfinite(obj):
                raise ModelFileError(f"{where}: key {key!r}: expected a finite number, "
                                     f"found {obj}")
            continue
        stack.extend((v, k, depth + 1) for k, v in items)


def check_time_span(t_start: float, t_end: float, n_points: int, where: str, *,
                    error: type[BondGraphError] = DataError) -> None:
    """Refuse a time span or sample count a simulation cannot honour in bounded work.

    Parameters
    ----------
    t_start, t_end : float
        The span, s.
    n_points : int
        Number of samples.
    where : str
        Prefix of error messages.
    error : type
        The error class raised.

    Raises
    ------
    DataError
        (or ``error``) If the span is not finite and increasing, shorter than
        :data:`MIN_TIME_SPAN` or than a thousand floating-point steps per sample, or
        ``n_points`` is outside 2 .. :data:`MAX_POINTS`.

    Examples
    --------
    >>> check_time_span(0.0, 1e-300, 501, "simulate")
    Traceback (most recent call last):
    ...
    bg_core.exceptions.DataError: simulate: the time span 1e-300 s is shorter than the \
1e-100 s allowed
    """
    if isinstance(n_points, bool) or not isinstance(n_points, int) or n_points < 2 \
            or n_points > MAX_POINTS:
        raise error(f"{where}: expected between 2 and {MAX_POINTS} samples (MAX_POINTS), "
                    f"found {n_points}")
    if not (math.isfinite(t_start) and math.isfinite(t_end)) or t_end <= t_start:
        raise error(f"{where}: t_end must be a finite number greater than t_start "
                    f"({t_start}), found {t_end}")
    span = t_end - t_start
    if not math.isfinite(span):
        raise error(f"{where}: the time span from {t_start} to {t_end} is not finite")
    if span < MIN_TIME_SPAN:
        raise error(f"{where}: the time span {span:g} s is shorter than the "
                    f"{MIN_TIME_SPAN:g} s allowed")
    ulp = math.ulp(max(abs(t_start), abs(t_end)))
    if span / (n_points - 1) < 1000 * ulp:
        raise error(f"{where}: the time span {span:g} s is too short for {n_points} "
                    f"samples at t = {t_end:g} s (less than 1000 floating-point steps each)")


def check_tolerance(value: Any, name: str, where: str, *,
                    error: type[BondGraphError] = DataError) -> float:
    """A solver tolerance as a positive finite float.

    Parameters
    ----------
    value : Any
        The tolerance.
    name : str
        Its name (``"atol"``), for messages.
    where : str
        Prefix of error messages.
    error : type
        The error class raised.

    Returns
    -------
    float
        The tolerance.

    Raises
    ------
    DataError
        (or ``error``) If it is not a positive finite number.

    Examples
    --------
    >>> check_tolerance(1e-9, "atol", "simulate")
    1e-09
    """
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise error(f"{where}: {name} must be a positive number, found {value!r}") from None
    if isinstance(value, bool) or not math.isfinite(v) or v <= 0:
        raise error(f"{where}: {name} must be a positive finite number, found {value!r}")
    return v


def check_csv_table(path: str | os.PathLike[str], where: str, *,
                    id_columns: Sequence[str] = ("scenario", "id"),
                    max_bytes: int = MAX_TABLE_FILE_BYTES) -> None:
    r"""Refuse a CSV table whose rows do not line up with its header.

    Checked before the table is used: a regular file of bounded size, UTF-8, a header,
    every row with exactly as many fields as the header (a longer row would shift its
    values into the wrong columns), no empty field, and no value of an id column
    (``scenario``, ``id``) twice.

    Parameters
    ----------
    path : path-like
        The CSV file.
    where : str
        Prefix of error messages (``"--batch params.csv"``).
    id_columns : sequence of str
        Columns whose values must be unique.
    max_bytes : int
        Largest size accepted.

    Raises
    ------
    DataError
        Naming the row (line number in the file) and what was expected.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "b.csv"
    >>> _ = p.write_text("scenario,J\na,1e-3,5\n")
    >>> check_csv_table(p, "--batch b.csv")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    bg_core.exceptions.DataError: --batch b.csv: line 2 has 3 fields, expected 2 ...
    """
    text = read_text_file(path, where, max_bytes=max_bytes, what="CSV table",
                          error=DataError)
    try:
        rows = csv.reader(io.StringIO(text, newline=""), skipinitialspace=True)
        header: list[str] | None = None
        seen: dict[int, dict[str, int]] = {}
        for row in rows:
            line = rows.line_num
            if header is None:
                if not row or all(not c.strip() for c in row):
                    continue
                header = [c.strip() for c in row]
                seen = {i: {} for i, c in enumerate(header) if c in id_columns}
                continue
            if not row:
                continue
            if len(row) != len(header):
                raise DataError(f"{where}: line {line} has {len(row)} fields, expected "
                                f"{len(header)} (as the header: {', '.join(header)})")
            for i, cell in enumerate(row):
                value = cell.strip()
                if not value:
                    raise DataError(f"{where}: line {line}, column {header[i]!r}: the value "
                                    "is empty, expected a number")
                if i in seen:
                    first = seen[i].get(value)
                    if first is not None:
                        raise DataError(f"{where}: line {line}, column {header[i]!r}: "
                                        f"{value!r} appears twice (first on line {first})")
                    seen[i][value] = line
    except csv.Error as err:
        raise DataError(f"{where}: cannot read it as CSV ({err})") from None

