"""Campaign directories on disk: atomic files, Parquet parts, the run lock.

The storage half of :mod:`prognosis.campaign`: every file is written to a hidden
temporary name in the campaign directory and renamed into place (``os.replace``, with
the directory fsynced where the platform allows), so a killed run never leaves half a
file; a lock file (process id and host) keeps two runs out of one directory, and a stale
lock of a dead process is taken over.  The layout is described in
:mod:`prognosis.campaign`.
"""

from __future__ import annotations

import json
import logging
import os
import socket
import uuid
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from prognosis.exceptions import CampaignError

__all__: list[str] = []

logger = logging.getLogger("prognosis.campaign")

SPEC_FORMAT = "bg-prognosis campaign"
SPEC_VERSION = 1
_SPEC_FILE = "campaign.json"
_LOCK_FILE = ".campaign.lock"
_PART_GLOB = "part-*.parquet"
_TMP_PREFIX = ".tmp-"


def _fsync_dir(directory: Path) -> None:
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:  # platforms that cannot open directories (Windows)
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _tmp_path(final: Path) -> Path:
    return final.with_name(f"{_TMP_PREFIX}{final.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}")


def _replace_into(tmp: Path, final: Path, *, durable_rename: bool) -> None:
    # The data reach the disk before the rename, so even a power cut cannot leave a
    # renamed but empty file.  A part's rename is not fsynced (it costs as much again per
    # chunk): after a power cut the part may be missing, and resuming recomputes it.
    with open(tmp, "rb") as fh:
        os.fsync(fh.fileno())
    os.replace(tmp, final)
    if durable_rename:
        _fsync_dir(final.parent)


def _atomic_write_text(path: Path, text: str) -> None:
    tmp = _tmp_path(path)
    try:
        tmp.write_text(text, encoding="utf-8")
        _replace_into(tmp, path, durable_rename=True)
    finally:
        tmp.unlink(missing_ok=True)


def _write_part(path: Path, table: pa.Table) -> None:
    tmp = _tmp_path(path)
    try:
        pq.write_table(table, tmp)
        _replace_into(tmp, path, durable_rename=False)
    finally:
        tmp.unlink(missing_ok=True)


def _part_number(path: Path) -> int:
    return int(path.name[len("part-") : -len(".parquet")])


def _part_files(out: Path) -> list[Path]:
    parts = []
    for p in out.glob(_PART_GLOB):
        try:
            _part_number(p)
        except ValueError:
            continue
        parts.append(p)
    return sorted(parts, key=_part_number)


def _read_spec_file(out: Path) -> dict[str, Any]:
    path = out / _SPEC_FILE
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


class _Lock:
    """An exclusive lock file in the campaign directory (stale locks are taken over)."""

    def __init__(self, out: Path) -> None:
        self.path = out / _LOCK_FILE
        self.held = False

    def __enter__(self) -> _Lock:
        me: dict[str, Any] = {"pid": os.getpid(), "host": socket.gethostname()}
        for _attempt in range(2):
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                try:
                    other = json.loads(self.path.read_text(encoding="utf-8"))
                    pid, host = int(other["pid"]), str(other["host"])
                except (OSError, ValueError, KeyError, TypeError):
                    pid, host = -1, me["host"]  # unreadable: a writer died mid-write
                if host != me["host"] or _alive(pid):
                    raise CampaignError(
                        f"{self.path}: campaign directory in use by process {pid} on {host}; "
                        f"wait for it, or delete the lock file if that process is gone"
                    ) from None
                logger.info("%s: taking over the stale lock of process %d", self.path, pid)
                self.path.unlink(missing_ok=True)
                continue
            with os.fdopen(fd, "w", encoding="utf-8") as fh:
                json.dump(me, fh)
            self.held = True
            return self
        raise CampaignError(f"{self.path}: could not take the campaign lock")

    def __exit__(self, *exc: object) -> None:
        if self.held:
            self.path.unlink(missing_ok=True)
            self.held = False


def _alive(pid: int) -> bool:
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    except OSError:
        return False
    return True


def _prepare_directory(out: Path, record: dict[str, Any], *, overwrite: bool) -> None:
    """Make ``out`` hold ``record``'s campaign; called with the lock held."""
    for tmp in out.glob(f"{_TMP_PREFIX}*"):
        logger.info("%s: removing a temporary file left by an interrupted run", tmp)
        tmp.unlink(missing_ok=True)
    spec_path = out / _SPEC_FILE
    if spec_path.exists():
        old = _read_spec_file(out)
        same = old.get("spec") == record["spec"] and old.get("evaluator") == record["evaluator"]
        if same:  # the same campaign: resume it (overwrite only replaces a different one)
            return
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
        ours = {_LOCK_FILE, *(p.name for p in _part_files(out))}
        foreign = sorted(p.name for p in out.iterdir() if p.name not in ours)
        if foreign:
            raise CampaignError(
                f"{out}: directory holds {foreign[0]!r} but no {_SPEC_FILE}; expected a new or "
                f"empty directory, or a campaign directory"
            )
        if _part_files(out) and not overwrite:
            raise CampaignError(
                f"{out}: directory holds Parquet parts but no {_SPEC_FILE}; use overwrite=True "
                f"to discard them"
            )
    for part in _part_files(out):
        logger.info("%s: removed (overwrite=True)", part)
        part.unlink()
    _atomic_write_text(spec_path, json.dumps(record, sort_keys=True, indent=2, allow_nan=False))


def _read_parts(
    out: Path, n_scenarios: int, *, columns: list[str] | None = None
) -> tuple[list[pa.Table], dict[int, Path]]:
    """Read the finished parts; map each stored scenario id to its part.

    Raises CampaignError on an unreadable part, a duplicated id or an id outside the
    campaign.
    """
    tables: list[pa.Table] = []
    owner: dict[int, Path] = {}
    for part in _part_files(out):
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
