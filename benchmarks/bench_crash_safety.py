"""Crash safety of ``prognosis campaign``: SIGKILLs and Ctrl-Cs at random moments.

Run: ``python benchmarks/bench_crash_safety.py [--kills 20] [--interrupts 20]
[--scenarios 300] [--workers 2] [--seed 0]``.

First an uninterrupted run of the CLI on the DC motor gives the reference rows and the
run time T.  Then ``--kills`` runs into one directory are each SIGKILLed (the campaign
process only, as the out-of-memory killer does) at a moment drawn uniformly in
``[0, T]``, each resuming what the previous ones stored, and a last run completes the
campaign.  Then ``--interrupts`` runs into fresh directories get SIGINT on their whole
process group (a terminal's Ctrl-C) at such a moment.  The script prints the counts:
rows lost, rows stored twice, rows that differ from the reference, processes left alive
(every process started by a run carries a token in its environment), tracebacks and
stderr that is not one line, exit codes, and the times.
"""

from __future__ import annotations

import argparse
import collections
import os
import random
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import textwrap
import time
import uuid
from pathlib import Path

import pandas as pd
import psutil
import pyarrow.parquet as pq

ROOT = Path(__file__).resolve().parents[1]

FAULTS = textwrap.dedent("""
    [catalogue]
    name = "dc_motor"
    horizon_hours = 8760

    [faults.armature_resistance]
    component = "armature"
    parameter = "Ra"
    kind = "multiplicative"
    severity = [0.5, 1.5]
    failure_rate = 20.0

    [faults.bearing_friction]
    component = "bearing"
    parameter = "b"
    kind = "additive"
    severity = [2e-3, 6e-3]
    failure_rate = 30.0

    [faults.speed_sensor]
    sensor = "w"
    kind = "drift"
    severity = [20.0, 60.0]
    failure_rate = 10.0
""")


def start(args: argparse.Namespace, faults: Path, out: Path, token: str, *,
          session: bool = False) -> subprocess.Popen[str]:
    env = dict(os.environ, BG_CRASH_TEST=token)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), *filter(None, [env.get("PYTHONPATH")])])
    env.setdefault("BG_PROGNOSIS_DATA", str(ROOT / "data"))
    cmd = [sys.executable, "-m", "prognosis", "campaign", "dc_motor", "--faults", str(faults),
           "--out", str(out), "--scenarios", str(args.scenarios), "--workers",
           str(args.workers), "--seed", str(args.seed), "--no-progress", "--format", "json"]
    return subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=session)


def leftovers(token: str, wait_s: float = 10.0) -> int:
    """Processes of a run still alive ``wait_s`` after it ended (then killed)."""
    deadline = time.monotonic() + wait_s
    while True:
        alive = []
        for p in psutil.process_iter():
            try:
                if p.environ().get("BG_CRASH_TEST") == token and \
                        p.status() != psutil.STATUS_ZOMBIE:
                    alive.append(p)
            except psutil.Error:
                continue
        if not alive or time.monotonic() > deadline:
            break
        time.sleep(0.1)
    for p in alive:
        try:
            p.kill()
        except psutil.Error:
            pass
    return len(alive)


def stored_rows(out: Path) -> pd.DataFrame:
    """Every row of every part (either layout), duplicates included."""
    parts = sorted(out.glob("part-*.parquet")) + sorted(out.glob("parts/part-*.parquet"))
    if not parts:
        return pd.DataFrame()
    return pd.concat([pq.read_table(p).to_pandas() for p in parts], ignore_index=True)


def compare(rows: pd.DataFrame, reference: pd.DataFrame) -> tuple[int, int, int]:
    """Lost, duplicated and differing rows of ``rows`` against ``reference``."""
    if rows.empty:
        return len(reference), 0, 0
    ids = collections.Counter(rows["scenario_id"])
    lost = sum(1 for i in reference["scenario_id"] if i not in ids)
    duplicated = sum(k - 1 for k in ids.values() if k > 1)
    unique = rows.drop_duplicates("scenario_id").set_index("scenario_id").sort_index()
    ref = reference.set_index("scenario_id").sort_index()
    common = ref.index.intersection(unique.index)
    a = unique.loc[common, ref.columns]
    b = ref.loc[common]
    same = (a == b) | (a.isna() & b.isna())
    differing = int((~same).any(axis=1).sum())
    return lost, duplicated, differing


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--kills", type=int, default=20)
    parser.add_argument("--interrupts", type=int, default=20)
    parser.add_argument("--scenarios", type=int, default=300)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    rng = random.Random(args.seed)
    tmp = Path(tempfile.mkdtemp(prefix="bench-crash-"))
    faults = tmp / "faults.toml"
    faults.write_text(FAULTS)
    try:
        token = uuid.uuid4().hex
        t = time.perf_counter()
        proc = start(args, faults, tmp / "reference", token)
        _, err = proc.communicate()
        t_ref = time.perf_counter() - t
        if proc.returncode != 0:
            raise SystemExit(f"reference run failed ({proc.returncode}): {err.strip()}")
        reference = stored_rows(tmp / "reference")
        print(f"reference run: {len(reference)} rows in {t_ref:.1f} s, "
              f"{leftovers(token)} processes left")

        out = tmp / "killed"
        left = finished = 0
        t = time.perf_counter()
        for _ in range(args.kills):
            token = uuid.uuid4().hex
            proc = start(args, faults, out, token)
            try:
                proc.communicate(timeout=rng.uniform(0.0, t_ref))
                finished += 1
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.communicate()
            left += leftovers(token)
        t_kills = time.perf_counter() - t
        token = uuid.uuid4().hex
        t = time.perf_counter()
        proc = start(args, faults, out, token)
        _, err = proc.communicate()
        t_resume = time.perf_counter() - t
        left += leftovers(token)
        lost, duplicated, differing = compare(stored_rows(out), reference)
        print(f"SIGKILL x{args.kills}: {finished} runs ended before their kill; lost rows "
              f"{lost}, duplicated rows {duplicated}, differing rows {differing}, leftover "
              f"processes {left}; resume exit {proc.returncode}; {t_kills:.1f} s killed "
              f"runs, {t_resume:.1f} s last run")

        codes: collections.Counter[int] = collections.Counter()
        tracebacks = not_one_line = left = late = 0
        latencies = []
        for k in range(args.interrupts):
            token = uuid.uuid4().hex
            run_dir = tmp / f"interrupted-{k}"
            proc = start(args, faults, run_dir, token, session=True)
            try:
                proc.communicate(timeout=rng.uniform(0.0, t_ref))
                codes[proc.returncode] += 1
                left += leftovers(token)
                continue
            except subprocess.TimeoutExpired:
                pass
            t = time.perf_counter()
            os.killpg(proc.pid, signal.SIGINT)
            try:
                doc, err = proc.communicate(timeout=120)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                doc, err = proc.communicate()
            latencies.append(time.perf_counter() - t)
            codes[proc.returncode] += 1
            if proc.returncode == -signal.SIGINT and '"missing": 0' in doc and not err:
                late += 1  # the run had finished: the signal hit the interpreter's exit
            else:
                tracebacks += "Traceback" in err
                not_one_line += err.count("\n") != 1
                if (proc.returncode, err) != (130, "error: interrupted\n"):
                    tail = " | ".join(err.strip().splitlines()[-6:])
                    print(f"  run {k}: exit {proc.returncode}, stderr ends: {tail}",
                          flush=True)
            left += leftovers(token)
            shutil.rmtree(run_dir, ignore_errors=True)
        lat = (f"exit {statistics.median(latencies):.2f} s after the signal (median), "
               f"{max(latencies):.2f} s (max)") if latencies else "no run interrupted"
        print(f"Ctrl-C x{args.interrupts}: exit codes {dict(sorted(codes.items()))}, "
              f"tracebacks {tracebacks}, stderr not one line {not_one_line}, leftover "
              f"processes {left}; {late} signals came after the run had finished (during "
              f"the interpreter's exit, which ends by SIGINT); {lat}")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
