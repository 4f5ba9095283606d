"""Fleet alarm logs: streamed batch diagnosis throughput and peak memory against the rows.

Run: ``python benchmarks/bench_fleet.py [--rows N] [--quick]``.

Two networks: a DC-motor-shaped one (armature, magnet, rotor and bearing components, two
residuals, as the DC motor model's two ARRs) and the 16-drive train network of
``bench_inference.py`` (65 components, 48 variables, 120 residuals), with the same
noisy-OR-like CPDs.  For each, a synthetic fleet log is written as Parquet chunk by chunk:
id columns train, drive and timestamp, then one int8 alarm column per residual; sparse, as
real logs are: 99 % of the rows all-zero, the others one of 48 fault signatures on one
drive (1 to 3 of its residuals), and 0.2 % of the rows with an empty cell (an invalid
residual sample) on one of four flaky residuals, so the log holds a few hundred distinct
patterns scattered over the whole file.  The cost is about (reading, coding and writing
per row) x rows + (one exact query) x distinct patterns: the script prints the pattern
count so that the figure can be scaled to another log.

1. Throughput (rows per minute, one process): ``diagnose_log_file`` (Parquet in, Parquet
   out, chunked) against the baseline, ``diagnose_batch`` on the same log already read into
   a pandas frame (no file output), in the same run; the ratio is streamed / baseline.
   Both answer each distinct pattern once, so the figure includes those queries.
2. Peak memory: each size of log (1e5, 1e6, 3e6 rows) is diagnosed in a fresh subprocess
   that reports the growth of its resident set size over the run (peak of a 5 ms sampler
   minus the size just before); for
   comparison the baseline's growth (reading the whole log into memory, then
   ``diagnose_batch``) at the smaller sizes.

The machine has two cores shared with other jobs: compare figures of one run only.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import networkx as nx
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent))

from bench_inference import build, noisy_cpds  # noqa: E402

from prognosis.batch import diagnose_batch  # noqa: E402
from prognosis.fleet import diagnose_log_file  # noqa: E402
from prognosis.network import PrognosisNetwork, build_prognosis_network  # noqa: E402

DC_RESIDUALS = {"R1": ("armature", "magnet"), "R2": ("magnet", "rotor", "bearing")}


def dc_motor_network() -> PrognosisNetwork:
    """Components of the DC motor model, its two residuals, noisy-OR-like CPDs."""
    g = nx.DiGraph()
    for c in ("armature", "magnet", "rotor", "bearing"):
        g.add_node(c, layer="component")
    for r, parents in DC_RESIDUALS.items():
        g.add_node(r, layer="residual")
        g.add_edges_from((p, r) for p in parents)
    return build_prognosis_network(g, noisy_cpds(g, seed=1))


def network(name: str) -> PrognosisNetwork:
    """``"dc"`` or ``"train"``."""
    return dc_motor_network() if name == "dc" else build(16, 8)[1]


def signatures(net: PrognosisNetwork, rng: np.random.Generator) -> np.ndarray:
    """A few dozen fault signatures: each a handful of one drive's residuals alarmed."""
    residuals = list(net.residuals)
    k = len(residuals)
    if k <= 8:
        return np.array([[int(b) for b in np.binary_repr(i, k)] for i in range(1, 2**k)],
                        dtype=np.int8)
    drives = sorted({r.split("_")[0] for r in residuals if "_" in r})
    out = []
    for _ in range(48):
        drive = drives[int(rng.integers(len(drives)))]
        mine = [j for j, r in enumerate(residuals) if r.startswith(drive + "_")]
        row = np.zeros(k, dtype=np.int8)
        row[rng.choice(mine, size=int(rng.integers(1, 4)), replace=False)] = 1
        out.append(row)
    return np.array(out)


def write_log(net: PrognosisNetwork, rows: int, path: Path, seed: int = 0,
              chunk: int = 250_000) -> None:
    """A sparse synthetic fleet log, written chunk by chunk."""
    rng = np.random.default_rng(seed)
    sig = signatures(net, rng)
    residuals = list(net.residuals)
    flaky = rng.choice(len(residuals), size=min(4, len(residuals)), replace=False)
    schema = pa.schema([("train", pa.string()), ("drive", pa.int8()),
                        ("timestamp", pa.int64())]
                       + [(r, pa.int8()) for r in residuals])
    trains = np.array([f"T{i:03d}" for i in range(100)], dtype=object)
    with pq.ParquetWriter(path, schema) as writer:
        for start in range(0, rows, chunk):
            n = min(chunk, rows - start)
            alarms = np.zeros((n, len(residuals)), dtype=np.int8)
            hit = np.flatnonzero(rng.random(n) < 0.01)
            alarms[hit] = sig[rng.integers(len(sig), size=len(hit))]
            mask = np.zeros((n, len(residuals)), dtype=bool)
            drop = np.flatnonzero(rng.random(n) < 0.002)
            mask[drop, flaky[rng.integers(len(flaky), size=len(drop))]] = True
            index = np.arange(start, start + n)
            arrays = [pa.array(trains[index % 100]), pa.array((index // 100) % 16, pa.int8()),
                      pa.array(index * 60, pa.int64())]
            arrays += [pa.array(alarms[:, j], pa.int8(), mask=mask[:, j])
                       for j in range(len(residuals))]
            writer.write_table(pa.table(arrays, schema=schema))


def throughput(name: str, rows: int, baseline_rows: int, folder: Path) -> dict[str, object]:
    net = network(name)
    log = folder / f"{name}_{rows}.parquet"
    write_log(net, rows, log)
    t0 = time.perf_counter()
    result = diagnose_log_file(net, log, folder / "post.parquet")
    streamed = time.perf_counter() - t0
    import pandas as pd

    frame = pd.read_parquet(log).iloc[:baseline_rows]
    t0 = time.perf_counter()
    diagnose_batch(net, frame, id_columns=("train", "drive", "timestamp"))
    base = time.perf_counter() - t0
    fast, slow = rows / streamed * 60, len(frame) / base * 60
    return {"network": name, "rows": rows, "patterns": result.patterns,
            "streamed_rows_per_min": fast, "baseline_rows": len(frame),
            "baseline_rows_per_min": slow, "ratio": fast / slow}


def _rss_mib() -> float:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def child(name: str, log: str, mode: str) -> None:
    """Run one diagnosis and print the growth of the RSS (in MiB) over the run as JSON.

    A thread samples the resident set size every 5 ms; the growth is its peak during the
    run minus its value just before (``ru_maxrss`` would hide a run that stays below the
    peak of the imports).
    """
    import threading

    import pandas as pd

    net = network(name)
    before = _rss_mib()
    peak = [before]
    done = threading.Event()

    def sample() -> None:
        while not done.wait(0.005):
            peak[0] = max(peak[0], _rss_mib())

    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    t0 = time.perf_counter()
    if mode == "stream":
        diagnose_log_file(net, log, Path(log).with_suffix(".post.parquet"))
    else:
        diagnose_batch(net, pd.read_parquet(log), id_columns=("train", "drive", "timestamp"))
    seconds = time.perf_counter() - t0
    done.set()
    sampler.join()
    peak[0] = max(peak[0], _rss_mib())
    print(json.dumps({"growth_mib": peak[0] - before, "seconds": seconds}))


def memory(name: str, sizes: list[int], baseline_sizes: list[int], folder: Path) -> list[dict]:
    net = network(name)
    out = []
    for rows in sizes:
        log = folder / f"mem_{name}_{rows}.parquet"
        write_log(net, rows, log, seed=rows)
        row: dict[str, object] = {"network": name, "rows": rows}
        for mode in ("stream", "baseline"):
            if mode == "baseline" and rows not in baseline_sizes:
                row["baseline_growth_mib"] = None
                continue
            done = subprocess.run([sys.executable, __file__, "--child", name, str(log), mode],
                                  capture_output=True, text=True, check=True,
                                  env=os.environ | {"PYTHONPATH": str(HERE.parent)})
            doc = json.loads(done.stdout.strip().splitlines()[-1])
            row[f"{mode}_growth_mib"] = doc["growth_mib"]
            row[f"{mode}_seconds"] = doc["seconds"]
        log.unlink()
        out.append(row)
    return out


def _table(rows: list[dict], columns: list[str]) -> str:
    def cell(v: object) -> str:
        if v is None:
            return "-"
        if isinstance(v, float):
            return f"{v:,.1f}" if abs(v) < 1e4 else f"{v:,.0f}"
        return f"{v:,}" if isinstance(v, int) else str(v)

    cells = [columns] + [[cell(r.get(c)) for c in columns] for r in rows]
    widths = [max(len(row[i]) for row in cells) for i in range(len(columns))]
    return "\n".join("  ".join(v.rjust(w) for v, w in zip(row, widths, strict=True))
                     for row in cells)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rows", type=int, default=1_000_000, help="throughput log rows")
    p.add_argument("--quick", action="store_true", help="smaller logs (about a minute)")
    p.add_argument("--child", nargs=3, metavar=("NET", "LOG", "MODE"), help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.child:
        child(*args.child)
        return 0
    rows = 200_000 if args.quick else args.rows
    sizes = [100_000, 300_000] if args.quick else [100_000, 1_000_000, 3_000_000]
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        print(f"1. throughput, {rows:,} log rows (baseline: diagnose_batch in memory)")
        results = [throughput("dc", rows, rows, folder),
                   throughput("train", rows, min(rows, 200_000), folder)]
        print(_table(results, ["network", "rows", "patterns", "streamed_rows_per_min",
                               "baseline_rows", "baseline_rows_per_min", "ratio"]))
        print("\n2. peak RSS growth over the run (MiB), fresh process per log")
        mem = memory("dc", sizes, sizes[:2], folder) + memory("train", sizes, sizes[:1], folder)
        print(_table(mem, ["network", "rows", "stream_growth_mib", "stream_seconds",
                           "baseline_growth_mib", "baseline_seconds"]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
