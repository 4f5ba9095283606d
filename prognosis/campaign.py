"""Simulation campaigns: fault scenarios x severities x Monte Carlo, run locally or on Dask.

:func:`build_campaign` turns a model's parameters and sensors and a fault catalogue into a
:class:`Campaign`, a tuple of :class:`FaultScenario` plus a JSON-able spec from which the
same scenarios can be rebuilt (:func:`campaign_from_spec`).  :func:`run_campaign` evaluates
the scenarios in chunks with a simulator-supplied ``evaluate_chunk`` callable, in local
worker processes or on a Dask cluster, and stores one Parquet part per finished chunk;
:func:`load_campaign_results` reads them back as one tidy DataFrame.

Seeds
-----
One integer seed makes a campaign reproducible.  Scenario ``i`` (its ``id``, its index in
the campaign) owns the stream ``SeedSequence(seed, spawn_key=(i,))``, which is the ``i``-th
child of ``SeedSequence(seed).spawn(...)``.  Its child ``(i, 0)`` draws the Monte Carlo
parameter values, in parameter-name order; its child ``(i, 1)`` gives
``FaultScenario.seed``, a 63-bit integer for the simulator's own randomness (sensor
noise): ``numpy.random.default_rng(scenario.seed)``.  A scenario's draws therefore depend
on the campaign seed and its index only, never on chunking, workers or the machine.

On disk
-------
::

    out_dir/
      campaign.json          {"format", "format_version", "spec", "evaluator", "spec_sha256"}
      parts/
        part-00000.parquet   one finished chunk, one row per scenario: LABEL_COLUMNS,
        part-00001.parquet   status, message, then the evaluator's columns
        ...
      .campaign.lock         while a run is in progress (process id and host)

The parts share one schema, so ``out_dir/parts`` reads as one dataset:
``pandas.read_parquet(out_dir / "parts")``, ``pyarrow.dataset.dataset(out_dir / "parts")``
or DuckDB's ``read_parquet('out_dir/parts/*.parquet')``; :func:`load_campaign_results`
adds the spec, the counts and the missing ids.  Every file is written to a hidden
temporary name and renamed into place (``os.replace``) once complete, so a killed
campaign never holds half a chunk; stale temporary files are removed by the next run.  A
run in a directory that already holds the same spec skips the scenarios already stored
(resume) and numbers new parts after the existing ones.  A directory of the first layout
(parts beside ``campaign.json``) still reads, and a run moves its parts into ``parts/``.

The lock is an ``flock`` held for the run's life, released by the operating system when
the run ends or is killed; a second run into the same directory stops with "campaign DIR
is being written by pid N on HOST".  Local worker processes and their forkserver ignore
Ctrl-C and die with the campaign process, even after ``kill -9``.
"""

from __future__ import annotations

from prognosis._campaign_build import build_campaign, campaign_from_spec
from prognosis._campaign_read import load_campaign, load_campaign_results
from prognosis._campaign_rows import LABEL_COLUMNS, STATUS_FAILED, STATUS_OK, scenarios_frame
from prognosis._campaign_run import run_campaign
from prognosis._campaign_values import (
    Campaign,
    CampaignResult,
    FaultInjection,
    FaultScenario,
    OperatingPoint,
    freeze,
    thaw,
)
from prognosis._campaign_workers import PRELOAD_ENV, warm_up_workers

__all__ = [
    "STATUS_OK",
    "STATUS_FAILED",
    "LABEL_COLUMNS",
    "PRELOAD_ENV",
    "warm_up_workers",
    "OperatingPoint",
    "FaultInjection",
    "FaultScenario",
    "Campaign",
    "CampaignResult",
    "build_campaign",
    "campaign_from_spec",
    "load_campaign",
    "scenarios_frame",
    "run_campaign",
    "load_campaign_results",
    "freeze",
    "thaw",
]
