"""Time of one RUL update, 11 components x 10,000 particles: batched against a per-component loop.

Run: ``python benchmarks/bench_rul.py [--particles N] [--components B] [--repeats R]``.

One update is what a monitor does when a new health estimate arrives for every component:
propagate the particle cloud of ``[theta, rate]`` to the new time, weight it by the
estimates, resample systematically and move it (Liu-West), then carry every particle to the
failure threshold (:func:`prognosis.rul.rul_from_particles`). Two cases: resampling forced
at every update (``ess_fraction=1``, the worst case) and the filter's default (only when the
effective sample size falls below half the particles; on the update timed here, one new
estimate on a cloud that matches it, it does not). The summary (median, 90 % interval and
three ``p_fail`` values per component) is timed apart. The batched form keeps the components
on the leading axis of one array; the baseline loops over the components with the same
functions on ``(1, N)`` clouds. Both run in the same process on the same data, for the
linear and the random-walk law. The machine has two cores shared with other jobs, so the
best and the median of ``--repeats`` are printed, of wall time and of the thread's CPU time
(which leaves out the time the process waits for a core). Target: batched update under 5 ms.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import numpy as np

from prognosis.degradation import DegradationLaw, NormalRate
from prognosis.rul import ParticleCloud, particle_step, rul_from_particles


def _timed(fn: Callable[[], object], repeats: int) -> tuple[float, float, float, float]:
    """Best and median wall time, best and median thread CPU time, in ms."""
    fn()
    wall, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.thread_time()
        fn()
        cpu.append(time.thread_time() - c0)
        wall.append(time.perf_counter() - t0)
    return (min(wall) * 1e3, statistics.median(wall) * 1e3, min(cpu) * 1e3,
            statistics.median(cpu) * 1e3)


def _show(name: str, x: tuple[float, float, float, float]) -> str:
    return (f"{name} wall {x[0]:6.2f} / {x[1]:6.2f}  cpu {x[2]:6.2f} / {x[3]:6.2f} ms")


def _cloud(law: DegradationLaw, b: int, n: int, rng: np.random.Generator) -> ParticleCloud:
    theta = 1.0 + 0.003 * rng.standard_normal((b, n))
    return ParticleCloud(10.0, theta, law.rate.sample((b, n), rng), np.full((b, n), 1.0 / n))


def main() -> None:
    """Print the batched and per-component timings and their ratio."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--particles", type=int, default=10_000)
    ap.add_argument("--components", type=int, default=11)
    ap.add_argument("--repeats", type=int, default=30)
    args = ap.parse_args()
    n, b = args.particles, args.components
    print(f"RUL update: {b} components x {n:,} particles; best / median of {args.repeats}")
    for law in (DegradationLaw("linear", NormalRate(0.01, 0.002), "hour", 2.0, "assumption"),
                DegradationLaw("random-walk", NormalRate(0.01, 0.002), "hour", 2.0,
                               "assumption", diffusion=0.003)):
        _bench_law(law, b, n, args.repeats)


def _bench_law(law: DegradationLaw, b: int, n: int, repeats: int) -> None:
    """Print the timings of one law."""
    rng = np.random.default_rng(0)
    cloud = _cloud(law, b, n, rng)
    value = 1.0 + 0.01 * 1.0 + 0.003 * rng.standard_normal(b)
    sigma = np.full(b, 0.003)
    parts = [ParticleCloud(cloud.t, cloud.theta[i:i + 1], cloud.rate[i:i + 1],
                           cloud.weights[i:i + 1]) for i in range(b)]
    for label, ess in (("resample every update", 1.0), ("default (ESS < N/2)", 0.5)):

        def batched(ess: float = ess) -> object:
            new = particle_step(cloud, law, 11.0, value, sigma, rng, ess_fraction=ess)
            return rul_from_particles(new, law, "rising", rng)

        def looped(ess: float = ess) -> list[object]:
            out = []
            for i, c in enumerate(parts):
                new = particle_step(c, law, 11.0, value[i:i + 1], sigma[i:i + 1], rng,
                                    ess_fraction=ess)
                out.append(rul_from_particles(new, law, "rising", rng))
            return out

        tb, tl = _timed(batched, repeats), _timed(looped, repeats)
        verdict = "met" if tb[2] < 5.0 else "missed"
        print(f"  {law.law}, {label}:")
        print(f"    {_show('batched           ', tb)}   target 5 ms (best CPU): {verdict}")
        print(f"    {_show('per-component loop', tl)}")
        print(f"    loop / batched: {tl[0] / tb[0]:.2f}x wall, {tl[2] / tb[2]:.2f}x CPU (best)")
    dist = rul_from_particles(cloud, law, "rising", rng)

    def summary() -> object:
        lo, hi = dist.interval(0.9)
        return dist.median(), lo, hi, dist.p_fail(np.array([50.0, 80.0, 100.0]))

    print(f"    {_show('summary (median, 90 % interval, 3 p_fail)', _timed(summary, repeats))}")


if __name__ == "__main__":
    main()
