"""Campaign runs: :func:`run_campaign` evaluates the missing scenarios and stores the parts.

Re-exported by :mod:`prognosis.campaign`, whose docstring describes the directory layout.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import pickle
from collections.abc import Callable, Mapping
from os import PathLike
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pandas as pd
from tqdm import tqdm

from prognosis._campaign_read import load_campaign_results
from prognosis._campaign_rows import failed_table, one_line
from prognosis._campaign_store import (
    SPEC_FORMAT,
    SPEC_VERSION,
    CampaignLock,
    PartSchema,
    part_files,
    part_number,
    part_path,
    prepare_directory,
    read_parts,
)
from prognosis._campaign_values import Campaign, CampaignResult, FaultScenario, thaw
from prognosis._campaign_workers import (
    DaskBackend,
    LocalBackend,
    LostChunk,
    SerialBackend,
    run_chunk,
)
from prognosis.exceptions import CampaignError

if TYPE_CHECKING:
    from distributed import Client

__all__ = ["run_campaign"]

logger = logging.getLogger("prognosis.campaign")


def run_campaign(
    campaign: Campaign,
    evaluate_chunk: Callable[[list[FaultScenario]], pd.DataFrame],
    out_dir: str | PathLike[str],
    *,
    chunk_size: int = 64,
    workers: int | None = None,
    scheduler: str | Client | None = None,
    progress: bool = True,
    overwrite: bool = False,
    evaluator: Mapping[str, Any] | None = None,
    mp_context: str = "auto",
) -> CampaignResult:
    """Evaluate a campaign's scenarios and store one Parquet part per finished chunk.

    The scenarios not yet stored in ``out_dir`` are cut, in id order, into chunks of
    ``chunk_size`` and handed to ``evaluate_chunk``: in ``workers`` local processes, in
    this process (``workers=0``), or on a Dask cluster (``scheduler``).  The caller's
    process writes every part (workers need no access to ``out_dir``).

    A chunk whose ``evaluate_chunk`` raises, or returns a malformed frame, is stored
    with every scenario ``status="failed"`` and the reason in ``message``; the campaign
    goes on.  If a local worker process dies (a crash in compiled code, ``os._exit``),
    the finished chunks are kept and :class:`CampaignError` is raised; running again
    resumes.

    Parameters
    ----------
    campaign : Campaign
        From :func:`build_campaign`.
    evaluate_chunk : callable
        Picklable (a module-level function or an instance of a module-level class with
        ``__call__``), importable by the workers; takes a list of
        :class:`FaultScenario` and returns a DataFrame with one row per scenario: a
        ``scenario_id`` column, optional ``status`` (``"ok"`` or a failure status) and
        ``message`` columns, and any result columns not in :data:`LABEL_COLUMNS`.  It is
        pickled with every chunk: keep it light (compile lazily, cache per process).
    out_dir : str or path-like
        Campaign directory; created if needed.
    chunk_size : int
        Scenarios per chunk (and per part).
    workers : int or None
        Local worker processes; None for one per available core; 0 to evaluate in this
        process.  Must be None when ``scheduler`` is given.
    scheduler : str, distributed.Client or None
        A Dask scheduler address (``"tcp://host:port"``; the client is closed at the
        end) or a connected client (left open).
    progress : bool
        Show a tqdm progress bar (on stderr).
    overwrite : bool
        Replace a different campaign already stored in ``out_dir`` (only the campaign's
        own files are deleted).
    evaluator : mapping or None
        JSON-able description of the simulator settings (version, solver, thresholds),
        stored in ``campaign.json`` and required to match on resume.
    mp_context : {"auto", "spawn", "forkserver"}
        Start method of local workers ("fork" is refused: unsafe with threads).
        ``"auto"`` (default): a forkserver where the platform has one, else spawn.  An
        ``evaluate_chunk`` with a ``preload_models`` attribute (model paths) has them
        set up once in the forkserver, so that workers start warm.

    Returns
    -------
    CampaignResult
        Everything ``out_dir`` holds, as from :func:`load_campaign_results`.

    Raises
    ------
    CampaignError
        On bad options, a different campaign in ``out_dir`` (without ``overwrite``), a
        directory in use by another run or holding foreign files, or a worker process
        that died (after storing the finished chunks).

    Examples
    --------
    >>> import tempfile
    >>> from prognosis.campaign import build_campaign
    >>> from bg_core.types import Parameter
    >>> from prognosis.catalogue import FaultCatalogue, FaultMode
    >>> cat = FaultCatalogue((FaultMode("rb", "rotor", "multiplicative", (0.1, 0.5), 1.0,
    ...                                 parameter="Rr"),))
    >>> c = build_campaign({"Rr": Parameter("Rr", 0.2, tolerance=0.05)}, ["w"], cat,
    ...                    n_monte_carlo=2, severities_per_fault=2, seed=1)
    >>> def evaluate(chunk):
    ...     return pd.DataFrame({"scenario_id": [s.id for s in chunk],
    ...                          "rms": [s.severity or 0.0 for s in chunk]})
    >>> with tempfile.TemporaryDirectory() as d:
    ...     r = run_campaign(c, evaluate, d, chunk_size=4, workers=0, progress=False)
    ...     parts = sorted(p.name for p in Path(d, "parts").glob("part-*"))
    >>> r.n_ok, r.n_failed, parts
    (6, 0, ['part-00000.parquet', 'part-00001.parquet'])
    """
    if not isinstance(chunk_size, int) or isinstance(chunk_size, bool) or chunk_size < 1:
        raise CampaignError(
            f"run_campaign: chunk_size must be a positive integer, found {chunk_size!r}"
        )
    if workers is not None and (
        not isinstance(workers, int) or isinstance(workers, bool) or workers < 0
    ):
        raise CampaignError(
            f"run_campaign: workers must be None or an integer >= 0, found {workers!r}"
        )
    if scheduler is not None and workers is not None:
        raise CampaignError(
            f"run_campaign: give workers ({workers!r}) or scheduler ({scheduler!r}), not both"
        )
    if mp_context not in ("auto", "spawn", "forkserver"):
        raise CampaignError(
            f"run_campaign: mp_context must be 'auto', 'spawn' or 'forkserver', found "
            f"{mp_context!r}"
        )
    if not callable(evaluate_chunk):
        raise CampaignError(
            f"run_campaign: evaluate_chunk must be callable, found {evaluate_chunk!r}"
        )
    if scheduler is None and workers != 0:
        try:
            pickle.dumps(evaluate_chunk)
        except Exception as err:
            raise CampaignError(
                f"run_campaign: evaluate_chunk {evaluate_chunk!r} cannot be pickled for worker "
                f"processes ({one_line(str(err))}); use a module-level function or class"
            ) from err
    record = {
        "format": SPEC_FORMAT,
        "format_version": SPEC_VERSION,
        "spec": thaw(campaign.spec),
        "evaluator": thaw(evaluator or {}),
        "spec_sha256": hashlib.sha256(campaign.spec_json().encode()).hexdigest(),
    }
    try:
        record = json.loads(json.dumps(record, allow_nan=False))
    except (TypeError, ValueError) as err:
        raise CampaignError(f"run_campaign: evaluator must be JSON-able ({err})") from err
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise CampaignError(
            f"{out}: cannot create the campaign directory ({err.strerror or err})"
        ) from err
    n = len(campaign.scenarios)
    with CampaignLock(out):
        prepare_directory(out, record, overwrite=overwrite)
        _, stored = read_parts(out, n, columns=["scenario_id"])
        todo = [s for s in campaign.scenarios if s.id not in stored]
        parts = part_files(out)
        first_part = part_number(parts[-1]) + 1 if parts else 0
        chunks = [todo[i : i + chunk_size] for i in range(0, len(todo), chunk_size)]
        if stored:
            logger.info("%s: resuming, %d of %d scenarios already stored", out, len(stored), n)
        if chunks:
            _execute(
                chunks,
                first_part,
                evaluate_chunk,
                out,
                n,
                len(stored),
                workers=workers,
                scheduler=scheduler,
                progress=progress,
                mp_context=mp_context,
            )
    return load_campaign_results(out)


def _execute(
    chunks: list[list[FaultScenario]],
    first_part: int,
    evaluate_chunk: Callable[[list[FaultScenario]], pd.DataFrame],
    out: Path,
    n_total: int,
    n_done: int,
    *,
    workers: int | None,
    scheduler: Any,
    progress: bool,
    mp_context: str,
) -> None:
    backend: LocalBackend | DaskBackend | SerialBackend
    if scheduler is not None:
        backend = DaskBackend(scheduler)
    elif workers == 0:
        backend = SerialBackend()
    else:
        cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
        preload = tuple(str(p) for p in getattr(evaluate_chunk, "preload_models", ()) or ())
        backend = LocalBackend(min(workers or cores or 1, len(chunks)), mp_context, preload)
    bar = tqdm(
        total=n_total,
        initial=n_done,
        unit="scenario",
        desc="campaign",
        disable=not progress,
        dynamic_ncols=True,
    )
    schema = PartSchema(out)
    queue = iter(enumerate(chunks, start=first_part))
    pending: dict[Any, tuple[int, list[FaultScenario]]] = {}
    lost: LostChunk | None = None
    interrupted = True  # until the loop ends normally: Ctrl-C, or a failed write
    try:
        while True:
            while lost is None and len(pending) < backend.slots:
                item = next(queue, None)
                if item is None:
                    break
                pending[backend.submit(run_chunk, evaluate_chunk, item[1])] = item
            if not pending:
                break
            # Once a chunk is lost, drain: store every chunk that still finishes.
            done = backend.wait(list(pending), every=lost is not None)
            for fut in sorted(done, key=lambda f: pending[f][0]):
                number, chunk = pending.pop(fut)
                try:
                    table = backend.result(fut)
                except LostChunk as err:
                    lost = lost or err
                    continue
                if isinstance(table, str):
                    table = failed_table(chunk, table)
                schema.write(part_path(out, number), table)
                bar.update(len(chunk))
        interrupted = False
    finally:
        bar.close()
        backend.close(abort=interrupted)
    if lost is not None:
        raise CampaignError(f"{out}: {lost}") from lost
