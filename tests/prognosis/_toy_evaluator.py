"""A toy, deterministic stand-in for the simulator, for the campaign tests.

Module-level so worker processes (spawned locally or by Dask) can import it by name
(``tests.prognosis._toy_evaluator``): pytest puts the repository root on ``sys.path``
and spawned children inherit the parent's ``sys.path``.
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

__all__ = ["toy_evaluate", "ToyEvaluator", "FAILING_EVERY"]

#: Scenarios with ``id % FAILING_EVERY == 3`` return status "diverged" (a simulator failure).
FAILING_EVERY = 7


def _row(s) -> dict:
    rng = np.random.default_rng(s.seed)
    draw = sum(s.overrides[k] for k in sorted(s.overrides))
    severity = 0.0 if s.severity is None else s.severity
    peak = draw * (1.0 + severity) * s.operating_point.load_factor + 0.01 * rng.normal()
    failed = s.id % FAILING_EVERY == 3
    return {
        "scenario_id": s.id,
        "r1_alarm": bool(severity > 0.2),
        "r1_peak": float("nan") if failed else peak,
        "r1_rms": float("nan") if failed else abs(peak) / np.sqrt(2.0),
        "noise_draw": float(rng.normal()),
        "status": "diverged" if failed else "ok",
        "message": f"toy: step size underflow at t={s.id * 0.1:.1f}" if failed else "",
    }


def toy_evaluate(scenarios: Sequence) -> pd.DataFrame:
    """Evaluate a chunk deterministically from each scenario's seed and overrides.

    Parameters
    ----------
    scenarios : sequence of FaultScenario
        The chunk.

    Returns
    -------
    pandas.DataFrame
        One row per scenario, rows in reverse order (the campaign must not rely on it).

    Examples
    --------
    >>> toy_evaluate([]).shape[0]
    0
    """
    rows = [_row(s) for s in reversed(list(scenarios))]
    columns = ["scenario_id", "r1_alarm", "r1_peak", "r1_rms", "noise_draw", "status", "message"]
    return pd.DataFrame(rows, columns=columns)


@dataclass(frozen=True)
class ToyEvaluator:
    """A configurable toy evaluator (picklable: a module-level class).

    Parameters
    ----------
    raise_on : frozenset of int
        A chunk holding one of these scenario ids raises ``RuntimeError``.
    exit_on : frozenset of int
        A chunk holding one of these ids kills its process with ``os._exit(3)``.
    sleep : float
        Seconds to sleep per chunk (to kill a run in the middle).
    log : str or None
        A directory; each call creates a file named after its first scenario id.
    bad_output : str or None
        ``"missing"``, ``"extra"``, ``"list"`` or ``"reserved"``: return a malformed frame.

    Examples
    --------
    >>> ToyEvaluator()([]).shape[0]
    0
    """

    raise_on: frozenset = field(default_factory=frozenset)
    exit_on: frozenset = field(default_factory=frozenset)
    sleep: float = 0.0
    log: str | None = None
    bad_output: str | None = None

    def __call__(self, scenarios):
        ids = [s.id for s in scenarios]
        if self.log is not None and ids:
            (Path(self.log) / f"call-{ids[0]:05d}-{len(ids)}").touch()
        if self.sleep:
            time.sleep(self.sleep)
        if self.exit_on.intersection(ids):
            os._exit(3)
        if self.raise_on.intersection(ids):
            raise RuntimeError(f"toy solver blew up in chunk starting at {ids[0]}\nsecond line")
        out = toy_evaluate(scenarios)
        if self.bad_output == "missing":
            return out.iloc[1:]
        if self.bad_output == "extra":
            return pd.concat([out, out.iloc[:1].assign(scenario_id=10_000)])
        if self.bad_output == "list":
            return out.to_dict("records")
        if self.bad_output == "reserved":
            return out.assign(fault="x")
        return out
