"""Campaign execution backends: local worker processes, Dask, or this process.

Each backend submits chunks to :func:`run_chunk` (which turns an evaluator's output into
the rows of one part, recording a failure instead of raising) and hands back finished
tables; :func:`prognosis.campaign.run_campaign` drives them and writes the parts.  Local
workers start from a forkserver warmed up with the evaluator's models; the server and
its workers die with the campaign process (see :mod:`prognosis._campaign_lifeline`).
"""

from __future__ import annotations

import collections
import concurrent.futures as cf
import contextlib
import multiprocessing
import os
import threading
import uuid
from collections.abc import Callable, Sequence
from typing import Any

import pandas as pd
import pyarrow as pa

from prognosis._campaign_lifeline import (
    PARENT_ENV,
    interrupts_deferred,
    worker_initializer,
)
from prognosis._campaign_rows import (
    RESERVED_COLUMNS,
    STATUS_FAILED,
    STATUS_OK,
    failed_table,
    label_table,
    one_line,
    with_status,
)
from prognosis._campaign_values import FaultScenario
from prognosis.exceptions import CampaignError

__all__ = [
    "PRELOAD_ENV",
    "LostChunk",
    "LocalBackend",
    "DaskBackend",
    "SerialBackend",
    "run_chunk",
    "start_method",
    "warm_up_workers",
]


def _check_output(out: Any, scenarios: Sequence[FaultScenario]) -> str | None:
    if not isinstance(out, pd.DataFrame):
        return f"evaluate_chunk returned {type(out).__name__}, expected a pandas DataFrame"
    if "scenario_id" not in out.columns:
        return "evaluate_chunk returned no 'scenario_id' column"
    clash = sorted(RESERVED_COLUMNS.intersection(out.columns))
    if clash:
        return f"evaluate_chunk returned column {clash[0]!r}, which is a scenario label column"
    if out.columns.duplicated().any():
        return (
            f"evaluate_chunk returned duplicate column {out.columns[out.columns.duplicated()][0]!r}"
        )
    expected = [s.id for s in scenarios]
    got = list(out["scenario_id"])
    if len(got) != len(set(got)):
        dup = next(i for i, k in collections.Counter(got).items() if k > 1)
        return f"evaluate_chunk returned scenario_id {dup!r} more than once"
    missing = sorted(set(expected) - set(got))
    if missing:
        return (
            f"evaluate_chunk returned {len(got)} rows for {len(expected)} scenarios "
            f"(scenario_id {missing[0]} missing)"
        )
    extra = sorted(set(got) - set(expected), key=repr)
    if extra:
        return f"evaluate_chunk returned scenario_id {extra[0]!r}, which is not in the chunk"
    return None


def run_chunk(
    evaluate_chunk: Callable[[list[FaultScenario]], pd.DataFrame],
    scenarios: Sequence[FaultScenario],
) -> pa.Table:
    """Evaluate one chunk where it runs (worker or caller) into the rows of its part.

    Never raises an Exception: a failure becomes rows with status "failed".

    Parameters
    ----------
    evaluate_chunk : callable
        The evaluator (see :func:`prognosis.campaign.run_campaign`).
    scenarios : sequence of FaultScenario
        The chunk.

    Returns
    -------
    pyarrow.Table
        Labels, status, message, then the evaluator's columns, in scenario order.
    """
    chunk = list(scenarios)
    try:
        out = evaluate_chunk(chunk)
    except (Exception, SystemExit) as err:  # the campaign goes on; the chunk is recorded
        return failed_table(chunk, f"{type(err).__name__}: {err}")
    problem = _check_output(out, chunk)
    if problem is not None:
        return failed_table(chunk, problem)
    out = out.set_index("scenario_id").loc[[s.id for s in chunk]].reset_index(drop=True)
    status: list[str] | str = STATUS_OK
    message: list[str] | str = ""
    if "status" in out.columns:
        status = [STATUS_FAILED if pd.isna(v) else str(v) for v in out.pop("status")]
    if "message" in out.columns:
        message = ["" if pd.isna(v) else str(v) for v in out.pop("message")]
    try:
        results = pa.Table.from_pandas(out, preserve_index=False)
    except (pa.ArrowException, ValueError, TypeError) as err:
        return failed_table(chunk, f"results cannot be stored as Parquet: {err}")
    table = with_status(label_table(chunk), status, message)
    for name in results.column_names:
        table = table.append_column(name, results.column(name))
    return table


# --------------------------------------------------------------------------- execution


class LostChunk(CampaignError):
    """The infrastructure lost a chunk (a worker died); the run stops after storing the rest."""


#: Environment variable through which a forkserver learns the models to set up before it
#: forks workers (read by :mod:`prognosis._preload`).
PRELOAD_ENV = "BG_PROGNOSIS_PRELOAD"


def start_method(mp_context: str, preload: Sequence[str]) -> Any:
    """The multiprocessing context of local workers, warmed up when the evaluator can be.

    With ``"auto"``: the forkserver where the platform has one, else spawn.  A forkserver
    imports :mod:`prognosis._preload` once, which sets up the evaluator's models (sympy
    derivation, residual compilation, kernel) in the server; every worker then forks
    from it with the setup done instead of repeating it (about 3 s per worker for the
    EMU drive).  The server lives as long as this process and serves later campaigns
    too; a model it did not preload is set up by each worker as before.  The server
    first imports :mod:`prognosis._campaign_forkserver`, so that it ignores Ctrl-C and
    dies with this process.

    Parameters
    ----------
    mp_context : {"auto", "spawn", "forkserver"}
        The start method asked for.
    preload : sequence of str
        Model paths for the forkserver to set up.

    Returns
    -------
    multiprocessing.context.BaseContext
        The context.
    """
    methods = multiprocessing.get_all_start_methods()
    method = mp_context
    if mp_context == "auto":
        method = "forkserver" if "forkserver" in methods else "spawn"
    ctx = multiprocessing.get_context(method)
    if method == "forkserver":
        # The kernel's parent-death signal follows the thread that starts the server: ask
        # for it only from the main thread, which lives as long as this process.
        main = threading.current_thread() is threading.main_thread()
        os.environ[PARENT_ENV] = str(os.getpid()) if main else ""
        modules = ["prognosis._campaign_forkserver"]
        if preload:
            known = [p for p in os.environ.get(PRELOAD_ENV, "").split(os.pathsep) if p]
            os.environ[PRELOAD_ENV] = os.pathsep.join([*known, *(p for p in preload
                                                                 if p not in known)])
        if os.environ.get(PRELOAD_ENV):
            modules.append("prognosis._preload")
        ctx.set_forkserver_preload(modules)
    return ctx


def warm_up_workers(models: Sequence[str], *, mp_context: str = "auto") -> bool:
    """Start the workers' forkserver now and let it set the models up in the background.

    :func:`run_campaign` does this on its first local run anyway; calling it early (before
    a long single-core step such as a calibration) lets the server's setup run on another
    core in the meantime.

    Parameters
    ----------
    models : sequence of str
        Model file paths to set up in the server (:mod:`prognosis._preload`).
    mp_context : {"auto", "spawn", "forkserver"}
        As in :func:`run_campaign`; nothing happens with ``"spawn"``.

    Returns
    -------
    bool
        True if a forkserver is running (or was started) with the models to preload.

    Examples
    --------
    >>> warm_up_workers([], mp_context="spawn")
    False
    """
    ctx = start_method(mp_context, tuple(models))
    if ctx.get_start_method() != "forkserver" or not models:
        return False
    from multiprocessing import forkserver

    _start_resource_tracker()
    with interrupts_deferred():
        forkserver.ensure_running()
    return True


def _start_resource_tracker() -> None:
    """Start multiprocessing's resource tracker now, outside :func:`interrupts_deferred`.

    Starting it unblocks SIGINT in the calling thread (CPython 3.11), which would undo the
    deferral for the forkserver or worker started right after it.
    """
    if os.name == "posix":
        from multiprocessing import resource_tracker

        resource_tracker.ensure_running()


class LocalBackend:
    """Chunks evaluated in local worker processes (a ``ProcessPoolExecutor``).

    Workers ignore Ctrl-C and die with this process (:mod:`prognosis._campaign_lifeline`).

    Parameters
    ----------
    workers : int
        Worker processes.
    mp_context : {"auto", "spawn", "forkserver"}
        Start method, see :func:`start_method`.
    preload : sequence of str
        Model paths for the forkserver to set up.
    """

    def __init__(self, workers: int, mp_context: str, preload: Sequence[str] = ()) -> None:
        _start_resource_tracker()
        self.pool = cf.ProcessPoolExecutor(
            max_workers=workers, mp_context=start_method(mp_context, preload),
            initializer=worker_initializer, initargs=(os.getpid(),),
        )
        self.slots = 2 * workers

    def submit(self, fn: Callable[..., Any], *args: Any) -> Any:
        """Submit ``fn(*args)``; the future of its result."""
        with interrupts_deferred():  # a worker may start here
            return self.pool.submit(fn, *args)

    def wait(self, futures: Sequence[Any], *, every: bool = False) -> set[Any]:
        """The finished futures: at least one, or all of them with ``every``."""
        done, _ = cf.wait(futures, return_when=cf.ALL_COMPLETED if every else cf.FIRST_COMPLETED)
        return set(done)

    def result(self, future: Any) -> pa.Table | str:
        """A chunk's table, or why the infrastructure failed it; LostChunk if it was lost."""
        try:
            return future.result()  # type: ignore[no-any-return]
        except cf.process.BrokenProcessPool as err:
            raise LostChunk(
                f"a local worker process died ({one_line(str(err))}; is the module of "
                f"evaluate_chunk importable, does it crash?); finished chunks are stored, "
                f"run the campaign again to resume"
            ) from err
        except Exception as err:
            raise LostChunk(
                f"a local worker failed ({type(err).__name__}: {one_line(str(err))}); "
                f"finished chunks are stored, run the campaign again to resume"
            ) from err

    def close(self, *, abort: bool = False) -> None:
        """Shut the workers down: after their chunks, or at once with ``abort``."""
        if not abort:
            self.pool.shutdown(wait=True, cancel_futures=True)
            return
        # The executor has no public way to stop busy workers (before Python 3.14).  Kill
        # them before the shutdown releases the pool's queues and semaphores: a worker
        # still starting would fail to attach to them and print a traceback.
        processes = list((getattr(self.pool, "_processes", None) or {}).values())
        for p in processes:
            with contextlib.suppress(Exception):
                p.kill()
        for p in processes:
            with contextlib.suppress(Exception):
                p.join(5.0)
        self.pool.shutdown(wait=False, cancel_futures=True)


class DaskBackend:
    """Chunks evaluated on a Dask cluster.

    Parameters
    ----------
    scheduler : str or distributed.Client
        A scheduler address (the client opened here is closed by :meth:`close`) or a
        connected client (left open).

    Raises
    ------
    CampaignError
        If the scheduler cannot be reached or ``scheduler`` is neither.
    """

    def __init__(self, scheduler: Any) -> None:
        try:
            import distributed
        except ImportError as err:  # pragma: no cover - dask is a test dependency
            raise ImportError(
                "run_campaign(scheduler=...) needs dask.distributed: "
                "pip install 'bg-prognosis[dask]'"
            ) from err
        self.distributed = distributed
        if isinstance(scheduler, str):
            try:
                self.client = distributed.Client(scheduler, set_as_default=False)
            except (OSError, TimeoutError) as err:
                raise CampaignError(
                    f"run_campaign: cannot connect to the Dask scheduler {scheduler!r} "
                    f"({one_line(str(err))})"
                ) from err
            self.owned = True
        elif isinstance(scheduler, distributed.Client):
            self.client, self.owned = scheduler, False
        else:
            raise CampaignError(
                f"run_campaign: scheduler must be an address 'tcp://host:port' or a "
                f"distributed.Client, found {scheduler!r}"
            )
        self.slots = 2 * max(1, len(self.client.scheduler_info().get("workers", {})))

        # distributed.wait() needs a default client; as_completed takes the client's loop.
        self.finished = distributed.as_completed(loop=self.client.loop)
        self.futures: set[Any] = set()

    def submit(self, fn: Callable[..., Any], *args: Any) -> Any:
        """Submit ``fn(*args)``; the future of its result."""
        future = self.client.submit(fn, *args, pure=False, key=f"campaign-chunk-{uuid.uuid4().hex}")
        self.finished.add(future)
        self.futures.add(future)
        return future

    def wait(self, futures: Sequence[Any], *, every: bool = False) -> set[Any]:
        """The finished futures: at least one, or all of them with ``every``."""
        done = {next(self.finished)}
        done.update(self.finished.next_batch(block=False))
        while every and not self.finished.is_empty():
            done.add(next(self.finished))
        return done

    def result(self, future: Any) -> pa.Table | str:
        """A chunk's table, or why the infrastructure failed it; LostChunk if it was lost."""
        try:
            return future.result()  # type: ignore[no-any-return]
        except self.distributed.KilledWorker as err:
            return f"the chunk killed every Dask worker that ran it ({one_line(str(err))})"
        except Exception as err:
            raise LostChunk(
                f"a Dask task failed ({type(err).__name__}: {one_line(str(err))}; is the "
                f"module of evaluate_chunk importable on the workers?); finished chunks are "
                f"stored, run the campaign again to resume"
            ) from err

    def close(self, *, abort: bool = False) -> None:
        """Close the client if this backend opened it; cancel the chunks on ``abort``."""
        if abort:
            with contextlib.suppress(Exception):
                self.client.cancel(list(self.futures))
        if self.owned:
            self.client.close()


class SerialBackend:
    """Chunks evaluated in this process, one at a time, as they are submitted."""

    slots = 1

    def submit(self, fn: Callable[..., Any], *args: Any) -> Any:
        """Run ``fn(*args)`` now; a finished future of its result."""
        fut: cf.Future[Any] = cf.Future()
        fut.set_result(fn(*args))
        return fut

    def wait(self, futures: Sequence[Any], *, every: bool = False) -> set[Any]:
        """The finished futures: at least one, or all of them with ``every``."""
        return set(futures)

    def result(self, future: Any) -> pa.Table | str:
        """A chunk's table, or why the infrastructure failed it; LostChunk if it was lost."""
        return future.result()  # type: ignore[no-any-return]

    def close(self, *, abort: bool = False) -> None:
        """Nothing to shut down."""


