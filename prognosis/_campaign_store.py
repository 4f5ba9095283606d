"""Campaign directories on disk: the spec file, the Parquet parts, the run lock.

The storage half of :mod:`prognosis.campaign` (whose docstring shows the layout).  Every
file is written to a hidden temporary name and renamed into place
(:func:`bg_core.fileio.atomic_write`), so a killed run never leaves half a file.  The
parts live in their own folder, ``parts/``, and share one schema, so that pandas,
pyarrow or DuckDB read that folder as one dataset.  A :class:`CampaignLock` keeps two
runs out of one directory: an ``fcntl.flock`` on a lock file held open for the whole
run, which the operating system releases when its holder dies.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import socket
import time
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from bg_core.fileio import atomic_write, atomic_write_text
from prognosis.exceptions import CampaignError

try:  # POSIX
    import fcntl
except ImportError:  # pragma: no cover - Windows
    fcntl = None  # type: ignore[assignment]

__all__ = [
    "SPEC_FORMAT",
    "SPEC_VERSION",
    "SPEC_FILE",
    "PARTS_DIR",
    "LOCK_FILE",
    "CampaignLock",
    "part_path",
    "part_number",
    "part_files",
    "read_spec_file",
    "prepare_directory",
    "read_parts",
    "write_part",
    "PartSchema",
]

logger = logging.getLogger("prognosis.campaign")

#: ``format`` entry of ``campaign.json`` (and of a campaign spec).
SPEC_FORMAT = "bg-prognosis campaign"
#: ``format_version`` entry of ``campaign.json``.
SPEC_VERSION = 1
#: The spec file of a campaign directory.
SPEC_FILE = "campaign.json"
#: The folder of a campaign directory that holds the Parquet parts.
PARTS_DIR = "parts"
#: The lock file of a campaign directory (present while a run holds it).
LOCK_FILE = ".campaign.lock"
_PART_GLOB = "part-*.parquet"
_LEGACY_TMP_PREFIX = ".tmp-"


def part_path(out: Path, number: int) -> Path:
    """The file of part ``number`` of the campaign directory ``out``.

    Parameters
    ----------
    out : pathlib.Path
        The campaign directory.
    number : int
        The part number.

    Returns
    -------
    pathlib.Path
        ``out / "parts" / "part-NNNNN.parquet"``.

    Examples
    --------
    >>> part_path(Path("c"), 7).as_posix()
    'c/parts/part-00007.parquet'
    """
    return out / PARTS_DIR / f"part-{number:05d}.parquet"


def part_number(path: Path) -> int:
    """The number of a part file.

    Parameters
    ----------
    path : pathlib.Path
        A file named ``part-NNNNN.parquet``.

    Returns
    -------
    int
        ``NNNNN``.

    Raises
    ------
    ValueError
        If the name holds no number.

    Examples
    --------
    >>> part_number(Path("parts/part-00012.parquet"))
    12
    """
    return int(path.name[len("part-") : -len(".parquet")])


def part_files(out: Path) -> list[Path]:
    """The finished parts of a campaign directory, in part-number order.

    Parts of the first layout (beside ``campaign.json`` rather than in ``parts/``) are
    listed too, so that such a directory still reads; a run moves them into ``parts/``.

    Parameters
    ----------
    out : pathlib.Path
        The campaign directory.

    Returns
    -------
    list of pathlib.Path
        The part files (temporary files of interrupted writes are not listed).
    """
    parts = []
    for folder in (out / PARTS_DIR, out):
        for p in folder.glob(_PART_GLOB):
            try:
                part_number(p)
            except ValueError:
                continue
            parts.append(p)
    return sorted(parts, key=lambda p: (part_number(p), p.parent != out / PARTS_DIR))


def read_spec_file(out: Path) -> dict[str, Any]:
    """Read and check the ``campaign.json`` of a campaign directory.

    Parameters
    ----------
    out : pathlib.Path
        The campaign directory.

    Returns
    -------
    dict
        Its content: ``format``, ``format_version``, ``spec``, ``evaluator``, ...

    Raises
    ------
    CampaignError
        If the file is missing, is not JSON, or is not a campaign file.
    """
    path = out / SPEC_FILE
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError as err:
        raise CampaignError(
            f"{path}: not found; expected a campaign directory written by run_campaign"
        ) from err
    except (OSError, ValueError) as err:
        raise CampaignError(f"{path}: cannot be read as JSON ({err})") from err
    if not isinstance(data, dict) or data.get("format") != SPEC_FORMAT or "spec" not in data:
        raise CampaignError(f"{path}: expected a {SPEC_FORMAT!r} file with a 'spec' entry")
    return data


_ABSENT = object()


def _first_difference(old: Any, new: Any) -> tuple[tuple[str, ...], Any, Any] | None:
    """The first key path (sorted order) where two JSON structures differ, and both values."""
    if isinstance(old, dict) and isinstance(new, dict):
        for key in sorted(set(old) | set(new)):
            if key not in old or key not in new:
                return (key,), old.get(key, _ABSENT), new.get(key, _ABSENT)
            found = _first_difference(old[key], new[key])
            if found is not None:
                return (key, *found[0]), found[1], found[2]
        return None
    return None if old == new else ((), old, new)


def _short(value: Any) -> str:
    if value is _ABSENT:
        return "<absent>"
    text = json.dumps(value, sort_keys=True) if not isinstance(value, str) else repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


class CampaignLock:
    """The exclusive right to write a campaign directory, for as long as the block runs.

    An ``fcntl.flock`` on ``out/.campaign.lock``, held through a file descriptor kept
    open until the block ends.  The operating system releases it when the holder exits
    or is killed, so a lock is stale exactly when no live process holds it, whatever
    the file says; the holder writes its process id and host into the file after taking
    the lock, for the message of a run that finds it taken.  The file is removed when
    the block ends; a taker checks that the file it locked is still the one at the path
    (and tries again otherwise), so that removal never lets two runs in.

    Parameters
    ----------
    out : pathlib.Path
        The campaign directory (must exist).

    Raises
    ------
    CampaignError
        On entering, if another live process holds the lock:
        ``"campaign DIR is being written by pid N on HOST"``.

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as d, CampaignLock(Path(d)) as lock:
    ...     lock.held
    True
    """

    def __init__(self, out: Path) -> None:
        self.out = out
        self.path = out / LOCK_FILE
        self.held = False
        self._fd: int | None = None

    def __enter__(self) -> CampaignLock:
        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                _lock_fd(fd)
            except BlockingIOError:
                holder = _holder(fd)
                os.close(fd)
                raise CampaignError(
                    f"campaign {self.out} is being written by {holder}; wait for it to end "
                    f"or stop it"
                ) from None
            except BaseException:
                os.close(fd)
                raise
            try:
                same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
            except FileNotFoundError:
                same = False
            if not same:  # the previous holder removed the file as we opened it: again
                os.close(fd)
                continue
            me = json.dumps({"pid": os.getpid(), "host": socket.gethostname()}).encode()
            os.ftruncate(fd, 0)
            os.pwrite(fd, me, 0)
            self._fd, self.held = fd, True
            return self

    def __exit__(self, *exc: object) -> None:
        if self._fd is not None:
            with contextlib.suppress(OSError):
                self.path.unlink()  # while still holding the lock (see the class docstring)
            os.close(self._fd)
            self._fd, self.held = None, False


def _lock_fd(fd: int) -> None:
    """Take the exclusive lock on ``fd`` or raise BlockingIOError at once."""
    if fcntl is not None:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        return
    import msvcrt  # pragma: no cover - Windows

    try:  # pragma: no cover
        msvcrt.locking(fd, msvcrt.LK_NBLCK, 1)
    except OSError as err:  # pragma: no cover
        raise BlockingIOError(str(err)) from err


def _holder(fd: int) -> str:
    """'pid N on HOST' from a held lock file.

    The holder writes the file just after taking the lock, so for a moment the file may
    be empty or still name the dead run before it: wait for a live pid (on this host).
    """
    here = socket.gethostname()
    for _attempt in range(100):
        try:
            data = json.loads(os.pread(fd, 4096, 0).decode("utf-8"))
            pid, host = int(data["pid"]), str(data["host"])
        except (OSError, ValueError, KeyError, TypeError):
            pid, host = -1, here
        if host != here or _alive(pid):
            return f"pid {pid} on {host}"
        time.sleep(0.01)
    return "another process"


def _alive(pid: int) -> bool:
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # exists, another user's
        return True
    return True


def prepare_directory(out: Path, record: dict[str, Any], *, overwrite: bool) -> None:
    """Make ``out`` hold ``record``'s campaign, to be resumed or started.

    Called with the :class:`CampaignLock` held.  Removes temporary files of
    interrupted writes, moves parts of the first layout into ``parts/``, and writes
    ``campaign.json`` for a new campaign (after deleting the parts of a different one
    when ``overwrite``).

    Parameters
    ----------
    out : pathlib.Path
        The campaign directory.
    record : dict
        The content of ``campaign.json``.
    overwrite : bool
        Replace a different campaign.

    Raises
    ------
    CampaignError
        If ``out`` holds a different campaign (without ``overwrite``), or files that are
        not a campaign's.
    """
    parts_dir = out / PARTS_DIR
    for folder in (out, parts_dir):
        for tmp in [*folder.glob(f"{_LEGACY_TMP_PREFIX}*"), *folder.glob(".*.tmp")]:
            logger.info("%s: removing a temporary file left by an interrupted run", tmp)
            tmp.unlink(missing_ok=True)
    spec_path = out / SPEC_FILE
    if spec_path.exists():
        old = read_spec_file(out)
        same = old.get("spec") == record["spec"] and old.get("evaluator") == record["evaluator"]
        if not same and not overwrite:
            keys, there, here = _first_difference(
                {"spec": old.get("spec"), "evaluator": old.get("evaluator", {})},
                {"spec": record["spec"], "evaluator": record["evaluator"]},
            ) or ((), None, None)
            raise CampaignError(
                f"{spec_path}: holds a different campaign ({'.'.join(keys)} is "
                f"{_short(there)} there, {_short(here)} here); "
                f"use another out_dir or overwrite=True"
            )
    else:
        same = False
        ours = {LOCK_FILE, PARTS_DIR, *(p.name for p in part_files(out))}
        foreign = sorted(p.name for p in out.iterdir() if p.name not in ours)
        if parts_dir.is_dir():
            foreign += sorted(f"{PARTS_DIR}/{p.name}" for p in parts_dir.iterdir()
                              if p not in part_files(out))
        if foreign:
            raise CampaignError(
                f"{out}: directory holds {foreign[0]!r} but no {SPEC_FILE}; expected a new or "
                f"empty directory, or a campaign directory"
            )
        if part_files(out) and not overwrite:
            raise CampaignError(
                f"{out}: directory holds Parquet parts but no {SPEC_FILE}; use overwrite=True "
                f"to discard them"
            )
    if same:  # the same campaign: resume it (overwrite only replaces a different one)
        _move_legacy_parts(out)
        return
    for part in part_files(out):
        logger.info("%s: removed (overwrite=True)", part)
        part.unlink()
    parts_dir.mkdir(exist_ok=True)
    atomic_write_text(spec_path, json.dumps(record, sort_keys=True, indent=2, allow_nan=False),
                      durable=True)


def _move_legacy_parts(out: Path) -> None:
    """Move parts of the first layout (beside ``campaign.json``) into ``parts/``."""
    parts_dir = out / PARTS_DIR
    parts_dir.mkdir(exist_ok=True)
    for part in out.glob(_PART_GLOB):
        target = parts_dir / part.name
        if target.exists():
            raise CampaignError(
                f"{part}: also stored as {PARTS_DIR}/{part.name}; remove one of them"
            )
        logger.info("%s: moved into %s/ (the campaign directory layout)", part, PARTS_DIR)
        os.replace(part, target)


def read_parts(
    out: Path, n_scenarios: int, *, columns: list[str] | None = None
) -> tuple[list[pa.Table], dict[int, Path]]:
    """Read the finished parts; map each stored scenario id to its part.

    Parameters
    ----------
    out : pathlib.Path
        The campaign directory.
    n_scenarios : int
        Scenarios in the campaign (ids ``0 .. n_scenarios - 1``).
    columns : list of str or None
        Read only these columns.

    Returns
    -------
    tables : list of pyarrow.Table
        One per part, in part order.
    owner : dict of int to pathlib.Path
        The part holding each stored scenario id.

    Raises
    ------
    CampaignError
        On an unreadable part, a duplicated id or an id outside the campaign.
    """
    tables: list[pa.Table] = []
    owner: dict[int, Path] = {}
    for part in part_files(out):
        try:
            table = pq.read_table(part, columns=columns)
            ids = table.column("scenario_id").to_pylist()
        except (OSError, pa.ArrowException, KeyError) as err:
            raise CampaignError(f"{part}: cannot be read as a campaign part ({err})") from err
        for i in ids:
            if not isinstance(i, int) or not 0 <= i < n_scenarios:
                raise CampaignError(
                    f"{part}: scenario_id {i!r} is not in the campaign (0..{n_scenarios - 1})"
                )
            if i in owner:
                raise CampaignError(f"{part}: scenario_id {i} is also stored in {owner[i].name}")
            owner[i] = part
        tables.append(table)
    return tables, owner


def write_part(path: Path, table: pa.Table) -> None:
    """Write one part atomically, its data on disk before the rename.

    The rename itself is not fsynced (that would cost as much again per chunk): after a
    power cut the part may be missing, and resuming recomputes it, but it is never
    present and empty.

    Parameters
    ----------
    path : pathlib.Path
        The part file.
    table : pyarrow.Table
        Its rows.
    """
    with atomic_write(path, "wb") as fh:
        # Arrow writes the temporary file natively (through a Python file object it is
        # slower for small parts); fsync of the open handle flushes that inode's data.
        pq.write_table(table, fh.name)
        os.fsync(fh.fileno())


class PartSchema:
    """The one schema every part of a campaign directory is written with.

    Parts are conformed to it (missing columns added as nulls, types widened where Arrow
    can), so that a dataset reader that takes the schema from any one part sees every
    column: a failed chunk holds only the label and status columns, a chunk whose
    evaluator returned an all-missing column holds it with Arrow's null type.  When a new
    part brings a column or a wider type, the parts already written are rewritten (same
    rows, more null columns), which happens only while the first chunks come in.

    Parameters
    ----------
    out : pathlib.Path
        The campaign directory; the schema starts as the union of its parts' schemas,
        and parts that differ from it are rewritten.
    """

    def __init__(self, out: Path) -> None:
        self.out = out
        self.schema: pa.Schema | None = None
        schemas = {p: pq.read_schema(p) for p in part_files(out)}
        if schemas:
            self.schema = _unify([*schemas.values()])
            for part, schema in schemas.items():
                if self.schema is not None and not schema.equals(self.schema):
                    self._rewrite(part)

    def write(self, path: Path, table: pa.Table) -> None:
        """Write ``table`` as the part ``path``, conformed to the campaign's schema.

        Parameters
        ----------
        path : pathlib.Path
            The part file.
        table : pyarrow.Table
            Its rows.
        """
        if self.schema is None:
            self.schema = _unify([table.schema])
        elif not table.schema.equals(self.schema):
            wider = _unify([self.schema, table.schema])
            if wider is not None and not wider.equals(self.schema):
                self.schema = wider
                for part in part_files(self.out):
                    self._rewrite(part)
        write_part(path, _conform(table, self.schema))

    def _rewrite(self, part: Path) -> None:
        assert self.schema is not None
        table = pq.read_table(part)
        conformed = _conform(table, self.schema)
        if conformed is not table:
            logger.info("%s: rewritten with the campaign's schema", part)
            write_part(part, conformed)


def _unify(schemas: list[pa.Schema]) -> pa.Schema | None:
    """The union of part schemas, null columns typed by another part; None if they clash."""
    try:
        schema = pa.unify_schemas(schemas, promote_options="permissive")
    except (pa.ArrowException, TypeError, ValueError):
        return None
    return schema.remove_metadata()


def _conform(table: pa.Table, schema: pa.Schema | None) -> pa.Table:
    """``table`` with ``schema``'s columns, order and types, if it can be cast."""
    if schema is None or table.schema.equals(schema):
        return table
    n = table.num_rows
    arrays = []
    for field in schema:
        if field.name in table.column_names:
            column = table.column(field.name)
            if not column.type.equals(field.type):
                try:
                    column = column.cast(field.type)
                except (pa.ArrowException, TypeError, ValueError):
                    return table  # evaluator types that do not mix: store as they are
            arrays.append(column)
        else:
            arrays.append(pa.nulls(n, type=field.type))
    extra = [c for c in table.column_names if c not in schema.names]
    if extra:
        return table
    return pa.table(arrays, schema=schema)
