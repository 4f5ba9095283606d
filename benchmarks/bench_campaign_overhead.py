"""What the campaign machinery costs per scenario, next to the evaluator's own time.

Run: ``python benchmarks/bench_campaign_overhead.py [--scenarios N] [--cost-ms C]``.

The evaluator does no simulation: it spends ``--cost-ms`` per scenario in a busy loop,
standing in for the compiled batch engine (0.74 ms per scenario, the engine's measured
limit on this class of machine: generated C, 16 scenarios as SIMD lanes, one process per
core), and reports the time it spent in a ``evaluator_s`` column.  For each
run the script prints the wall time per scenario, the evaluator's own time per scenario
(summed over workers) and, for runs in this process (``workers=0``), the overhead: wall
minus evaluator time, i.e. result checks, labels, Arrow conversion and Parquet writes,
plus reading the results back.  Measuring the evaluator inside the same run keeps the
overhead figure honest on a machine shared with other jobs.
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
    """Spend COST_S per scenario; return a few result columns and the time spent."""
    rows = []
    for s in chunk:
        start = time.perf_counter()
        while time.perf_counter() < start + COST_S:
            pass
        rng = np.random.default_rng(s.seed)
        rows.append(
            (
                s.id,
                bool(rng.random() < 0.5),
                float(rng.normal()),
                float(rng.normal()),
                time.perf_counter() - start,
            )
        )
    columns = ["scenario_id", "r1_alarm", "r1_peak", "r1_rms", "evaluator_s"]
    return pd.DataFrame(rows, columns=columns)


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
    n = len(campaign.scenarios)

    print(
        f"{n} scenarios, {len(campaign.spec['parameters'])} parameters, "
        f"evaluator cost {args.cost_ms:.2f} ms/scenario; times in ms per scenario"
    )
    print(f"build_campaign: {build_s / n * 1e3:.3f}")
    print(f"{'run':<30}{'wall':>9}{'evaluator':>11}{'overhead':>10}{'overhead %':>12}")
    runs = [(0, 16), (0, 64), (0, 256), (1, 256), (2, 256)]
    for workers, chunk in runs:
        with tempfile.TemporaryDirectory() as d:
            t = time.perf_counter()
            result = run_campaign(
                campaign, evaluator, d, chunk_size=chunk, workers=workers, progress=False
            )
            wall = (time.perf_counter() - t) / n
        assert result.complete and result.n_ok == n
        inside = float(result.frame["evaluator_s"].sum()) / n
        label = f"workers={workers} chunk_size={chunk}"
        if workers == 0:
            over = wall - inside
            print(
                f"{label:<30}{wall * 1e3:>9.3f}{inside * 1e3:>11.3f}{over * 1e3:>10.3f}"
                f"{over / inside * 100:>11.1f}%"
            )
        else:
            print(f"{label:<30}{wall * 1e3:>9.3f}{inside * 1e3:>11.3f}{'':>10}{'':>12}")


if __name__ == "__main__":
    main()
