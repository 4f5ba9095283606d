"""What the campaign machinery costs per scenario, next to evaluating the chunks directly.

Run: ``python benchmarks/bench_campaign_overhead.py [--scenarios N] [--cost-ms C]``.

The evaluator does no simulation: it spends ``--cost-ms`` of CPU per scenario (a busy
loop), standing in for the compiled batch engine (0.74 ms per scenario at the limit
measured in REFERENCES.md I).  The baseline calls it on the same chunks in one process,
with no storage.  Printed: milliseconds per scenario and the ratio to the baseline for
building the campaign, serial runs (``workers=0``) at several chunk sizes, and local
process runs.  The overhead is the difference: chunk pickling, result checks, labels,
Parquet writes, process start-up.
"""

from __future__ import annotations

import argparse
import tempfile
import time

import numpy as np
import pandas as pd

from bg_core.types import Parameter
from prognosis.campaign import build_campaign, run_campaign
from prognosis.catalogue import catalogue_from_dict

COST_S = 0.0


def busy_evaluate(chunk):
    """Spend COST_S of CPU per scenario; return a few result columns."""
    rows = []
    for s in chunk:
        end = time.perf_counter() + COST_S
        while time.perf_counter() < end:
            pass
        rng = np.random.default_rng(s.seed)
        rows.append((s.id, bool(rng.random() < 0.5), float(rng.normal()), float(rng.normal())))
    return pd.DataFrame(rows, columns=["scenario_id", "r1_alarm", "r1_peak", "r1_rms"])


class BusyEvaluator:
    """Picklable wrapper carrying the per-scenario cost to worker processes."""

    def __init__(self, cost_s: float) -> None:
        self.cost_s = cost_s

    def __call__(self, chunk):
        global COST_S
        COST_S = self.cost_s
        return busy_evaluate(chunk)


def make_campaign(n_scenarios: int):
    params = {
        f"d{d}.p{k}": Parameter(f"d{d}.p{k}", 1.0 + k, tolerance=0.05 if k % 2 else None)
        for d in range(16)
        for k in range(32)
    }  # a whole train: 16 drives x 32 parameters, half of them with a tolerance
    faults = {
        f"f{d}_{k}": {
            "component": f"c{d}_{k % 4}",
            "parameter": f"d{d}.p{k}",
            "kind": "multiplicative",
            "severity": [0.1, 0.5],
            "failure_rate": 1.0,
        }
        for d in range(16)
        for k in range(0, 32, 8)
    }
    cat = catalogue_from_dict({"faults": faults})
    n_mc = max(1, n_scenarios // (len(faults) * 2 + 1))
    return build_campaign(params, [], cat, n_monte_carlo=n_mc, severities_per_fault=2, seed=1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenarios", type=int, default=4000)
    parser.add_argument("--cost-ms", type=float, default=0.74)
    args = parser.parse_args()
    evaluator = BusyEvaluator(args.cost_ms / 1000.0)

    t = time.perf_counter()
    campaign = make_campaign(args.scenarios)
    build_s = time.perf_counter() - t
    scenarios = list(campaign.scenarios)
    n = len(scenarios)

    t = time.perf_counter()
    for i in range(0, n, 256):
        evaluator(scenarios[i : i + 256])
    base = (time.perf_counter() - t) / n

    print(
        f"{n} scenarios, {len(campaign.spec['parameters'])} parameters, "
        f"evaluator cost {args.cost_ms:.2f} ms/scenario"
    )
    print(f"{'step':<34}{'ms/scenario':>12}{'x baseline':>12}")
    print(f"{'baseline: direct, chunks of 256':<34}{base * 1e3:>12.3f}{1.0:>12.2f}")
    print(f"{'build_campaign':<34}{build_s / n * 1e3:>12.3f}{build_s / n / base:>12.2f}")
    runs = [(0, 16), (0, 64), (0, 256), (1, 256), (2, 256)]
    for workers, chunk in runs:
        with tempfile.TemporaryDirectory() as d:
            t = time.perf_counter()
            result = run_campaign(
                campaign, evaluator, d, chunk_size=chunk, workers=workers, progress=False
            )
            per = (time.perf_counter() - t) / n
        assert result.complete and result.n_ok == n
        label = f"run_campaign workers={workers} chunk={chunk}"
        print(f"{label:<34}{per * 1e3:>12.3f}{per / base:>12.2f}")


if __name__ == "__main__":
    main()
