"""Fuzzing the command line with 10,000 mutated model files.

The mutation corpus of ``tests/test_fuzz_cli.py`` (seeded), over every shipped model and
capsule, goes through ``prognosis check`` and ``prognosis equations`` in-process through
the command line's ``main()`` (the same exit codes and stderr as the real program), and a
sample through real ``python -m prognosis`` processes (plus a few ``simulate --t-end 0.01``
on mutated files that load).  Prints the counts of tracebacks, exit codes other than 0
and 2, messages on more than one line or not naming the file, runs over the time limit,
exit 0 on files that cannot be valid, and the slowest case.

An in-process run is interrupted after three times the limit and counted as a hang.

Run: python benchmarks/bench_fuzz.py [--cases 10000] [--subprocess 30] [--seed 1]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from tests.test_fuzz_cli import (  # noqa: E402 - after the path is set
    DATA,
    Case,
    make_corpus,
    problems,
    run_in_process,
    run_subprocess,
)

LIMIT = 20.0


def _kind(problem: str) -> str:
    for key in ("traceback", "exit code 0 on", "exit code", "one line", "does not name",
                "took"):
        if key in problem:
            return key
    return "other"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cases", type=int, default=10_000)
    ap.add_argument("--subprocess", type=int, default=30)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    corpus = tuple(sorted(str(p.relative_to(DATA)) for sub in ("models", "capsules")
                          for p in (DATA / sub).glob("*.toml")))
    with tempfile.TemporaryDirectory(prefix="bench-fuzz-") as tmp:
        cases = make_corpus(args.cases, args.seed, Path(tmp), corpus)
        print(f"{len(cases)} mutated files from {len(corpus)} shipped models and capsules "
              f"(seed {args.seed}); {sum(c.invalid for c in cases)} certainly invalid")
        codes: Counter[int] = Counter()
        kinds: Counter[str] = Counter()
        findings: list[str] = []
        slowest = (0.0, "")
        t0 = time.perf_counter()
        loads: list[Case] = []
        for k, case in enumerate(cases):
            res = run_in_process([case.command, str(case.path)], timeout=3 * LIMIT)
            codes[res.code] += 1
            if res.code == 0 and len(loads) < 5:
                loads.append(case)
            found = problems(case, res, LIMIT)
            kinds.update(_kind(p) for p in found)
            findings += found
            if res.seconds > slowest[0]:
                slowest = (res.seconds, f"{case.path.name} (seed {case.seed}, from "
                                        f"{case.base}, {case.command})")
            if (k + 1) % 1000 == 0:
                print(f"  {k + 1} cases, {time.perf_counter() - t0:.0f} s; findings so far "
                      f"{dict(kinds)}; slowest {slowest[0]:.1f} s ({slowest[1]})", flush=True)
        wall = time.perf_counter() - t0
        print(f"in-process: {len(cases)} runs in {wall:.0f} s "
              f"({wall / len(cases) * 1e3:.1f} ms each); exit codes "
              f"{dict(sorted(codes.items()))}")
        print(f"  tracebacks {kinds['traceback']}, other exit codes {kinds['exit code']}, "
              f"runs over {LIMIT:.0f} s {kinds['took']}, exit 0 on invalid input "
              f"{kinds['exit code 0 on']}, messages not one line {kinds['one line']}, "
              f"not naming the file {kinds['does not name']}")
        print(f"  slowest: {slowest[0]:.2f} s, {slowest[1]}")

        step = max(1, len(cases) // max(1, args.subprocess))
        sample = cases[::step][: args.subprocess]
        sub_kinds: Counter[str] = Counter()
        sub_slow = (0.0, "")
        t0 = time.perf_counter()
        for case in sample:
            res = run_subprocess([case.command, str(case.path)], 120.0)
            found = problems(case, res, LIMIT)
            sub_kinds.update(_kind(p) for p in found)
            findings += found
            if res.seconds > sub_slow[0]:
                sub_slow = (res.seconds, case.path.name)
        for case in loads:
            sim = Case(case.seed, case.base, case.path, "simulate", case.invalid)
            res = run_subprocess(["simulate", str(case.path), "--t-end", "0.01"], 120.0)
            found = problems(sim, res, LIMIT)
            sub_kinds.update(_kind(p) for p in found)
            findings += found
            if res.seconds > sub_slow[0]:
                sub_slow = (res.seconds, f"{case.path.name} simulate")
        n_sub = len(sample) + len(loads)
        print(f"subprocess: {n_sub} runs ({len(loads)} simulate --t-end 0.01) in "
              f"{time.perf_counter() - t0:.0f} s; tracebacks {sub_kinds['traceback']}, "
              f"other exit codes {sub_kinds['exit code']}, runs over {LIMIT:.0f} s "
              f"{sub_kinds['took']}, exit 0 on invalid input {sub_kinds['exit code 0 on']}, "
              f"slowest {sub_slow[0]:.2f} s ({sub_slow[1]})")
        for f in findings[:30]:
            print(f"  finding: {f}")
    sys.exit(1 if findings else 0)


if __name__ == "__main__":
    main()
