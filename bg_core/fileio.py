"""Small shared utilities for files and arrays: atomic writes and read-only arrays.

Every file the toolkit writes (simulation frames, figures, reports, campaign parts,
networks, compiled kernels) goes through :func:`atomic_write` or one of its two
shorthands, so that a killed process or a full disk never leaves a half-written file
under the final name.  Every array a frozen result holds goes through
:func:`readonly`.

This module is a leaf: it imports nothing from the rest of the package.
"""

from __future__ import annotations

import contextlib
import os
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

import numpy as np

__all__ = ["atomic_write", "atomic_write_bytes", "atomic_write_text", "fsync_directory",
           "readonly", "temporary_path"]

_TMP_PREFIX = "."


def temporary_path(final: str | os.PathLike[str]) -> Path:
    """A unique hidden name beside ``final`` for a file that is renamed into place.

    Parameters
    ----------
    final : path-like
        The file that will eventually be written.

    Returns
    -------
    Path
        ``.<name>.<pid>.<random>.tmp`` in the same folder (same file system, so the
        rename is atomic).

    Examples
    --------
    >>> temporary_path("/tmp/out.csv").name.startswith(".out.csv.")
    True
    """
    final = Path(final)
    return final.with_name(f"{_TMP_PREFIX}{final.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp")


def fsync_directory(directory: str | os.PathLike[str]) -> None:
    """Flush a folder's entries to disk, so that a rename into it survives a power cut.

    Does nothing on platforms that cannot open folders (Windows).

    Parameters
    ----------
    directory : path-like
        The folder.
    """
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike[str], mode: str = "w", *, durable: bool = False,
                 encoding: str | None = "utf-8") -> Iterator[IO[Any]]:
    """Open a temporary file beside ``path`` and rename it onto ``path`` when the block ends.

    If the block raises, the temporary file is removed and ``path`` is untouched.

    Parameters
    ----------
    path : path-like
        The final file.
    mode : {'w', 'wb'}
        Text or binary.
    durable : bool
        Also ``fsync`` the data before the rename and the folder after it (for files
        whose loss after a power cut would matter, such as a campaign's spec).
    encoding : str or None
        Text encoding (ignored in binary mode).

    Yields
    ------
    file object
        The open temporary file.

    Raises
    ------
    ValueError
        If ``mode`` is neither ``'w'`` nor ``'wb'``.
    OSError
        If the folder is not writable or the disk is full; ``path`` is then untouched.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "a.txt"
    >>> with atomic_write(p) as fh:
    ...     _ = fh.write("hello")
    >>> p.read_text()
    'hello'
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"atomic_write: mode must be 'w' or 'wb', got {mode!r}")
    final = Path(path)
    tmp = temporary_path(final)
    fh: IO[Any]
    if mode == "wb":
        fh = open(tmp, "wb")  # noqa: SIM115 - closed below
    else:
        fh = open(tmp, "w", encoding=encoding)  # noqa: SIM115 - closed below
    try:
        with fh:
            yield fh
            if durable:
                fh.flush()
                os.fsync(fh.fileno())
        os.replace(tmp, final)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    if durable:
        fsync_directory(final.parent)


def atomic_write_text(path: str | os.PathLike[str], text: str, *, durable: bool = False) -> None:
    """Write ``text`` to ``path`` atomically (UTF-8); see :func:`atomic_write`.

    Parameters
    ----------
    path : path-like
        The final file.
    text : str
        Its content.
    durable : bool
        ``fsync`` before and after the rename.
    """
    with atomic_write(path, "w", durable=durable) as fh:
        fh.write(text)


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes, *,
                       durable: bool = False) -> None:
    """Write ``data`` to ``path`` atomically; see :func:`atomic_write`.

    Parameters
    ----------
    path : path-like
        The final file.
    data : bytes
        Its content.
    durable : bool
        ``fsync`` before and after the rename.
    """
    with atomic_write(path, "wb", durable=durable) as fh:
        fh.write(data)


def readonly(array: Any, dtype: Any = None, *, copy: bool = True) -> np.ndarray:
    """A read-only numpy array of ``array``.

    Frozen result objects hold their arrays through this, so that a caller cannot change
    a result in place.

    Parameters
    ----------
    array : array_like
        The values.
    dtype : numpy dtype, optional
        Convert to this type.
    copy : bool
        Copy the values first (default).  ``copy=False`` marks the array itself read-only
        (converting only where ``dtype`` or the input type requires): for arrays the
        caller has just made and owns.

    Returns
    -------
    numpy.ndarray
        With ``flags.writeable`` False.

    Examples
    --------
    >>> a = readonly([1.0, 2.0])
    >>> a.flags.writeable
    False
    """
    a = np.array(array, dtype=dtype) if copy else np.asarray(array, dtype=dtype)
    a.flags.writeable = False
    return a
