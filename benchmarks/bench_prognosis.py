"""Prognosis on the EMU traction drive: campaign, naive baseline, learning, posteriors.

Run: ``python benchmarks/bench_prognosis.py [--scenarios N] [--naive N] [--repeats N]``.

Everything runs on ``data/models/emu_traction.toml`` with the catalogue
``data/faults/emu_traction.toml``, in one process, so that every ratio compares figures
taken under the same load (the machine has two cores shared with other jobs: medians
are reported, with the load average before and after).

1. **Campaign throughput.**  :func:`prognosis.evaluator.default_campaign` builds about
   ``--scenarios`` scenarios and calibrates the evaluator (model setup, batch kernel
   from the disk cache, nominal Monte Carlo runs for the thresholds: a one-time cost,
   reported apart, like a kernel compile).  :func:`prognosis.campaign.run_campaign`
   then runs it into a temporary directory with ``workers=0`` (in this process, already
   warm) and ``workers=2`` (spawned processes): scenarios per second including the batch
   simulation, the ARR residuals, the summaries and the Parquet parts.  Each spawned
   worker loads, derives and compiles the model first (seconds): the wall rate includes
   that start-up; the *steady-state* rate leaves it out (the
   evaluator is wrapped to log each chunk's wall-clock span per worker; see
   :func:`steady_rate`).  Both figures are printed.  One chunk
   (``--chunk`` scenarios) is also timed through ``ScenarioEvaluator.__call__`` with
   :func:`bg_core.batch.simulate_batch` wrapped by a timer, then ``simulate_batch``
   alone is re-run on the very arguments it received, which splits the evaluator's
   time into simulation and the rest (sensor corruption, residuals, statistics).
2. **Naive baseline.**  ``--naive`` scenarios of the same campaign (one per fault kind,
   spread over the operating points) are run the naive way:
   :func:`bg_core.simulate.compile_numeric` (``sympy.lambdify`` of the state equations)
   and :func:`bg_core.simulate.simulate` with ``method="RK45"`` (``solve_ivp``), one
   scenario at a time from the same start state and with the same parameters, split at
   each parameter change, the same sensor corruption and noise, then
   :func:`bg_core.residuals.evaluate_residuals` on the resulting frame and the same
   peak/alarm statistics.  The alarms and peaks are compared with the campaign's rows
   for those scenarios (a sanity check that the two paths compute the same thing).
3. **Learning.**  :func:`prognosis.pipeline.system_from_campaign` on the campaign
   directory of step 1 (model rebuild, ARRs, FSM, propagation DAG, every CPD learned).
4. **Posterior latency.**  ``diagnose(..., explanation="none")``, the posterior of every
   component, for two alternating alarm patterns (so no engine answers from its cache),
   with ``pyagrum`` (LazyPropagation), ``pyagrum-ss`` (Shafer-Shenoy) and ``pgmpy``
   (VariableElimination, the reference), on (a) the learned drive network and (b) a
   train of 16 such drives sharing one supply.  The 16-drive network is built as
   follows: every node of the learned network is copied once per drive with the prefix
   ``dNN.`` (``d00.stator``, ``d00.ARR_motor.j_rb``, ...), with its CPD unchanged (parents
   renamed); one component node ``supply`` (states ok/faulty, prior ``--supply-prior``)
   is added and becomes an extra parent of each drive's supply ARRs
   (``dNN.ARR_supply.Se_a/b/c``) through a noisy-OR extension of the learned table:
   ``P(alarm | parents, supply=ok)`` is the learned column and
   ``P(alarm | parents, supply=faulty) = 1 - (1 - P(alarm | parents)) * (1 - link)``
   with ``link = --supply-link``.  The alarm patterns are alarms seen in the campaign
   for a stator and a bearing fault, on drive 0, every other residual quiet.  The
   largest absolute difference between the engines' posteriors is printed (it should
   be at the 1e-12 level: all three are exact).

Targets: at least 500 scenarios/s on 2 cores including residual evaluation
(a reference campaign on this machine found about 1,350/s as the simulation limit), a full
posterior under 2 ms on the drive network and under 50 ms on the 16-drive network.
With the defaults the run takes about two to four minutes.  No figure is asserted.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import networkx as nx
import numpy as np

import bg_core.batch
from bg_core.causality import assign_causality
from bg_core.equations import derive_state_equations
from bg_core.io import MODEL_DIR, load_model
from bg_core.residuals import compile_residuals, evaluate_residuals
from bg_core.simulate import compile_numeric, simulate
from prognosis.campaign import FaultScenario, run_campaign, warm_up_workers
from prognosis.evaluator import ScenarioEvaluator, default_campaign
from prognosis.inference import diagnose
from prognosis.network import PrognosisNetwork, TableCPD, build_prognosis_network
from prognosis.pipeline import system_from_campaign

ROOT = Path(__file__).resolve().parents[1]
MODEL = MODEL_DIR / "emu_traction.toml"
CATALOGUE = ROOT / "data" / "faults" / "emu_traction.toml"
SUPPLY_ARRS = ("ARR_supply.Se_a", "ARR_supply.Se_b", "ARR_supply.Se_c")
ENGINES = ("pyagrum", "pyagrum-ss", "pgmpy")


def load() -> str:
    one, five, _ = os.getloadavg()
    return f"{one:.2f} (1 min) / {five:.2f} (5 min)"


def median_time(call: Callable[[int], object], repeats: int) -> float:
    times = []
    for i in range(repeats):
        start = time.perf_counter()
        call(i)
        times.append(time.perf_counter() - start)
    return statistics.median(times)


# --------------------------------------------------------------------------- step 1


def timed_run(campaign, ev: ScenarioEvaluator, workers: int, chunk: int) -> tuple[float, object]:
    with tempfile.TemporaryDirectory(prefix="bench_prognosis_") as tmp:
        out = Path(tmp) / "campaign"
        start = time.perf_counter()
        result = run_campaign(campaign, ev, out, workers=workers, progress=False,
                              chunk_size=chunk, evaluator=ev.record())
        return time.perf_counter() - start, result


def split_chunk(ev: ScenarioEvaluator, chunk: list[FaultScenario], repeats: int
                ) -> tuple[float, float]:
    """Median time of ``ev(chunk)`` and of ``simulate_batch`` alone on the same arguments."""
    calls: list[tuple[tuple, dict]] = []
    original = bg_core.batch.simulate_batch

    def recording(*args, **kwargs):
        calls.append((args, kwargs))
        return original(*args, **kwargs)

    bg_core.batch.simulate_batch = recording  # the evaluator imports it at call time
    try:
        ev(chunk)  # warm-up and recording
    finally:
        bg_core.batch.simulate_batch = original
    t_call = median_time(lambda i: ev(chunk), repeats)

    def simulate_only(i: int) -> None:
        for args, kwargs in calls:
            original(*args, **kwargs)

    t_sim = median_time(simulate_only, repeats)
    return t_call, t_sim


class ChunkLogger:
    """Picklable wrapper: evaluates a chunk and appends its wall-clock span to a log."""

    def __init__(self, ev: ScenarioEvaluator, log_dir: str) -> None:
        self.ev, self.log_dir = ev, log_dir

    @property
    def preload_models(self) -> tuple[str, ...]:
        """The wrapped evaluator's models, so that workers fork warm from the forkserver."""
        return self.ev.preload_models

    def __call__(self, chunk: list[FaultScenario]):
        begin = time.time()
        out = self.ev(chunk)
        end = time.time()
        with open(Path(self.log_dir) / f"{os.getpid()}.log", "a") as fh:
            fh.write(f"{begin!r} {end!r} {len(chunk)}\n")
        return out


def steady_rate(log_dir: Path, start: float) -> tuple[float, float]:
    """Summed per-worker rate over the chunks after each worker's first one.

    A worker's first chunk carries its start-up (the model is set up lazily on the first
    call), so per worker the rate is the scenarios of its later chunks over the time
    from the end of its first chunk to the end of its last one (the gaps between
    chunks, pickling and the parent's Parquet writes on the shared cores, count).
    Returns the summed rate and the latest end of a first chunk, seconds after
    ``start``.
    """
    rate, first = 0.0, 0.0
    for log in sorted(log_dir.glob("*.log")):
        spans = sorted(tuple(map(float, line.split())) for line in log.read_text().splitlines())
        first = max(first, spans[0][1] - start)
        if len(spans) > 1:
            rate += sum(s[2] for s in spans[1:]) / (spans[-1][1] - spans[0][1])
    return rate, first


# --------------------------------------------------------------------------- step 2


class NaivePath:
    """One scenario at a time: lambdify + solve_ivp RK45, evaluate_residuals on the frame."""

    def __init__(self, ev: ScenarioEvaluator) -> None:
        start = time.perf_counter()
        bg = load_model(MODEL)
        self.eqs = derive_state_equations(bg, assign_causality(bg))
        self.nm = compile_numeric(self.eqs)
        from bg_core.arr import derive_arrs

        self.rev = compile_residuals(derive_arrs(bg))
        self.setup_seconds = time.perf_counter() - start
        self.ev = ev
        self.cal = ev.calibration
        self.names = [p.name for p in self.eqs.params]
        self.nominal = dict(zip(self.names, map(float, self.eqs.param_values), strict=True))
        # the inverter's command keeps its nominal values (as in the evaluator)
        self.command = {s.name for e in self.eqs.input_exprs for s in e.free_symbols
                        if s.name in self.nominal}
        self.outputs = list(self.eqs.outputs)

    def reference(self, s: FaultScenario):
        op = s.operating_point
        for ref in self.cal.references.values():
            if ref.profile == op.profile and math.isclose(ref.load_factor, op.load_factor):
                return ref
        raise LookupError(f"no reference for operating point {op.name!r}")

    def run(self, s: FaultScenario) -> dict[str, tuple[bool, float]]:
        cal, op = self.cal, s.operating_point
        lp = cal.load_parameter
        t0 = cal.profiles[op.profile]
        te = np.linspace(t0, t0 + cal.duration, cal.n_points)
        ref = self.reference(s)
        p = dict(self.nominal)
        if lp:
            p[lp] *= op.load_factor
        for name, value in s.overrides.items():
            if name in p and name not in self.command:
                p[name] = float(value) * (op.load_factor if name == lp else 1.0)
        changes: list[tuple[float, str, float]] = []
        for f in s.faults:
            if f.parameter is None:
                continue
            base = p[f.parameter]
            if f.kind == "drift":
                k, step = 0, cal.drift_step
                while f.onset + k * step < cal.duration:
                    changes.append((t0 + f.onset + k * step, f.parameter,
                                    float(f.apply(base, f.onset + (k + 0.5) * step))))
                    k += 1
            else:
                changes.append((t0 + f.onset, f.parameter, float(f.apply(base, f.onset))))
        changes.sort()
        # integrate segment by segment, restarting at each parameter change
        x = np.asarray(ref.x0, dtype=float)
        a, ys = t0, []
        for tc, *_ in [*changes, (te[-1] + 1.0, None, None)]:
            tb = min(tc, te[-1])
            inside = te[(te >= a) & ((te < tb) if tb < te[-1] else (te <= tb))]
            pts = np.unique(np.concatenate([inside, [tb]]))
            if tb > a:
                res = simulate(self.nm, tb, t_start=a, t_eval=pts, x0=x, params=p,
                               method="RK45", rtol=self.ev.rtol, atol=self.ev.atol)
                if not res.success:
                    raise RuntimeError(f"scenario {s.id}: {res.message}")
                keep = np.isin(res.t, inside)
                ys.append(res.y[keep])
                x = res.x[-1]
            a = tb
            for tcc, name, value in changes:
                if tcc == tc:
                    p[name] = value
        y = np.concatenate(ys)
        assert y.shape[0] == te.size, (y.shape, te.size)
        # sensor readings: faults, then white noise (sensors in sorted order)
        sensors = list(cal.sensors)
        Y = np.stack([y[:, self.outputs.index(n)] for n in sensors])
        for f in s.faults:
            if f.sensor is not None:
                i = sensors.index(f.sensor)
                Y[i] = f.apply(Y[i], te - t0)
        std = np.array([float(s.sensor_noise.get(n, 0.0)) for n in sensors])
        if np.any(std > 0):
            Y += std[:, None] * np.random.default_rng(s.seed).standard_normal(Y.shape)
        frame = {"t": te, **{n: Y[i] for i, n in enumerate(sensors)}}
        initial = dict(zip((x.name for x in self.eqs.states), ref.x0, strict=True))
        params = {lp: self.nominal[lp] * op.load_factor} if lp else None
        rr = evaluate_residuals(self.rev, frame, params=params, initial=initial)
        k0 = int(np.searchsorted(te, te[0] + cal.settle - 1e-12))
        out = {}
        for j, name in enumerate(rr.names):
            a_r = np.abs(rr.values[k0:, j]) / cal.thresholds[op.profile][name]
            m = a_r[: a_r.size - cal.persistence + 1].copy()
            for q in range(1, cal.persistence):
                np.minimum(m, a_r[q : a_r.size - cal.persistence + 1 + q], out=m)
            out[name] = (bool((m > 1.0).any()), float(a_r.max()))
        return out


def naive_sample(scenarios: list[FaultScenario], n: int) -> list[FaultScenario]:
    """One scenario per fault kind (nominal first), cycling over operating points."""
    kinds, ops, picked = {}, [], []
    for s in scenarios:
        kinds.setdefault(s.kind, []).append(s)
        if s.operating_point.name not in ops:
            ops.append(s.operating_point.name)
    order = [None, "multiplicative", "additive", "gain", "drift"]
    order += [k for k in kinds if k not in order]
    for i, kind in enumerate(k for k in order if k in kinds):
        want = ops[i % len(ops)]
        pool = [s for s in kinds[kind] if s.operating_point.name == want] or kinds[kind]
        picked.append(pool[len(pool) // 2])
    return picked[:n]


# --------------------------------------------------------------------------- step 4


def train_network(drive: PrognosisNetwork, n_drives: int, prior: float, link: float
                  ) -> PrognosisNetwork:
    """``n_drives`` prefixed copies of ``drive`` plus a shared ``supply`` component."""
    g = nx.DiGraph()
    cpds: dict[str, TableCPD] = {}
    g.add_node("supply", layer="component")
    cpds["supply"] = TableCPD("supply", ("ok", "faulty"), [1.0 - prior, prior])
    for d in range(n_drives):

        def name(node: str, d: int = d) -> str:
            return f"d{d:02d}.{node}"

        for node in drive.nodes:
            g.add_node(name(node), layer=drive.layers[node])
        for node in drive.nodes:
            cpd = drive.cpd(node)
            parents = tuple(name(p) for p in cpd.parents)
            g.add_edges_from((p, name(node)) for p in parents)
            values = np.asarray(cpd.values, dtype=float)
            pstates = cpd.parent_states
            if node in SUPPLY_ARRS:
                # noisy-OR extension; supply is the last parent (changes fastest)
                alarm = cpd.states.index("1")
                faulty = values.copy()
                faulty[alarm] = 1.0 - (1.0 - values[alarm]) * (1.0 - link)
                faulty[1 - alarm] = 1.0 - faulty[alarm]
                values = np.stack([values, faulty], axis=-1).reshape(values.shape[0], -1)
                parents = (*parents, "supply")
                pstates = (*pstates, ("ok", "faulty"))
                g.add_edge("supply", name(node))
            cpds[name(node)] = TableCPD(name(node), cpd.states, values, parents=parents,
                                        parent_states=pstates)
    return build_prognosis_network(g, cpds, name=f"train_{n_drives}_drives")


def patterns_from_campaign(frame, residuals: tuple[str, ...]) -> list[dict[str, str]]:
    """The most frequent alarm pattern of stator and of bearing faults in the campaign."""
    out = []
    ok = frame[frame["status"] == "ok"]
    for component in ("stator", "bearing"):
        rows = ok[ok["component"] == component]
        alarms = rows[[f"{r}:alarm" for r in residuals]].astype(int).astype(str)
        alarms = alarms[(alarms == "1").any(axis=1)]
        key = alarms.agg("".join, axis=1).value_counts().index[0]
        out.append({r: c for r, c in zip(residuals, key, strict=True)})
    return out


def latency(net: PrognosisNetwork, patterns: list[dict[str, str]], repeats: dict[str, int]
            ) -> tuple[dict[str, float], float]:
    """Median time per full posterior (alternating patterns) and max diff vs pgmpy.

    The first call (which builds a pyAgrum engine) is left out of the median when there
    are more than two calls; the first two calls give the posteriors compared.
    """
    times, posts = {}, {}
    for engine in ENGINES:
        calls, results = [], []
        for i in range(max(2, repeats[engine])):
            start = time.perf_counter()
            d = diagnose(net, patterns[i % 2], engine=engine, explanation="none")
            calls.append(time.perf_counter() - start)
            if i < 2:
                results.append(d.posterior["probability"].to_numpy())
        times[engine] = statistics.median(calls[1:] if len(calls) > 2 else calls)
        posts[engine] = results
    diff = max(float(np.max(np.abs(posts[e][k] - posts["pgmpy"][k])))
               for e in ENGINES[:2] for k in range(2))
    return times, diff


def size(net: PrognosisNetwork) -> str:
    edges = sum(len(p) for p in net.parents.values())
    params = sum(net.cpd(n).values.size for n in net.nodes)
    return (f"{len(net.components)} C / {len(net.variables)} V / {len(net.residuals)} R, "
            f"{edges} edges, {params:,} CPD entries")


# --------------------------------------------------------------------------- main


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenarios", type=int, default=2000, help="approximate campaign size")
    parser.add_argument("--chunk", type=int, default=64, help="scenarios per chunk")
    parser.add_argument("--naive", type=int, default=5, help="scenarios run the naive way")
    parser.add_argument("--repeats", type=int, default=200, help="pyAgrum query repeats")
    parser.add_argument("--drives", type=int, default=16, help="drives of the train network")
    parser.add_argument("--supply-prior", type=float, default=0.02, help="P(supply faulty)")
    parser.add_argument("--supply-link", type=float, default=0.9,
                        help="noisy-OR link supply -> supply ARRs")
    args = parser.parse_args()
    load_start = load()
    summary: list[tuple[str, str, str, str]] = []
    print(f"# bench_prognosis: EMU traction drive (load average at start {load_start}, "
          f"{os.cpu_count()} CPUs)\n")

    # 1. campaign -------------------------------------------------------------------
    start = time.perf_counter()
    # as prognosis run and prognosis campaign do: the workers' forkserver sets the model
    # up on the other core while this one calibrates
    warm_up_workers([str(Path(MODEL).resolve())])
    campaign, ev = default_campaign(MODEL, CATALOGUE, scenarios=args.scenarios, seed=0)
    t_prep = time.perf_counter() - start
    scenarios = list(campaign.scenarios)
    n = len(scenarios)
    t0_run, _ = timed_run(campaign, ev, 0, args.chunk)
    with tempfile.TemporaryDirectory(prefix="bench_prognosis_") as tmp:
        out, logs = Path(tmp) / "campaign", Path(tmp) / "logs"
        logs.mkdir()
        start_wall, start = time.time(), time.perf_counter()
        result = run_campaign(campaign, ChunkLogger(ev, str(logs)), out, workers=2,
                              progress=False, chunk_size=args.chunk, evaluator=ev.record())
        t2_run = time.perf_counter() - start
        rate2m, t_startup = steady_rate(logs, start_wall)
        frame = result.frame
        chunk = scenarios[: args.chunk]
        t_call, t_sim = split_chunk(ev, chunk, repeats=7)
        start = time.perf_counter()
        system = system_from_campaign(out)
        t_learn = time.perf_counter() - start
    n_ok = int((frame["status"] == "ok").sum())
    rate0, rate2 = n / t0_run, n / t2_run
    print("## 1. Campaign throughput (run_campaign, Parquet parts in a temporary directory)\n")
    print(f"{n} scenarios ({n_ok} ok), chunks of {args.chunk}, "
          f"{ev.calibration.duration:g} s windows of {ev.calibration.n_points} samples, "
          f"{len(ev.calibration.residuals)} ARRs\n")
    print("| run | wall | scenarios/s | ms per scenario |")
    print("|---|---|---|---|")
    print(f"| one-time: default_campaign (setup, kernel, calibration) | {t_prep:.1f} s | | |")
    print(f"| workers=0 (this process, warm) | {t0_run:.2f} s | {rate0:,.0f} | "
          f"{1e3 / rate0:.2f} |")
    print(f"| workers=2, {n} scenarios (worker start-up included) | {t2_run:.2f} s | "
          f"{rate2:,.0f} | {1e3 / rate2:.2f} |")
    print(f"| workers=2, steady state (chunks after each worker's first) | | "
          f"{rate2m:,.0f} | {1e3 / rate2m:.2f} |")
    print(f"\nworker start-up (spawn, import, model setup) and first chunk: "
          f"{t_startup:.2f} s after the call")
    print(f"\nscaling, workers=2 steady / workers=0: {rate2m / rate0:.2f}x; "
          f"with start-up: {rate2 / rate0:.2f}x\n")
    per = 1e3 / len(chunk)
    print(f"One chunk of {len(chunk)} scenarios through ScenarioEvaluator.__call__ "
          "(median of 7):\n")
    print("| part | ms per scenario | share |")
    print("|---|---|---|")
    print(f"| simulate_batch alone (same arguments) | {t_sim * per:.3f} | "
          f"{t_sim / t_call:.0%} |")
    print(f"| rest: sensor corruption, residuals, statistics | {(t_call - t_sim) * per:.3f} | "
          f"{1 - t_sim / t_call:.0%} |")
    print(f"| ScenarioEvaluator.__call__ | {t_call * per:.3f} | 100% |\n")
    summary += [
        ("campaign throughput, workers=2, steady", f"{rate2m:,.0f} scenarios/s", ">= 500/s",
         f"{'met' if rate2m >= 500 else 'MISSED'}; {rate2m / 1350:.2f}x the 1,350/s limit"),
        (f"campaign throughput, workers=2, {n} incl. start-up", f"{rate2:,.0f} scenarios/s",
         ">= 500/s",
         f"{'met' if rate2 >= 500 else 'MISSED'}; first chunks done {t_startup:.1f} s in"),
        ("campaign throughput, workers=0", f"{rate0:,.0f} scenarios/s", "",
         f"workers=2 steady is {rate2m / rate0:.2f}x"),
        ("evaluator per scenario (sim / rest)",
         f"{t_call * per:.3f} ms ({t_sim * per:.3f} / {(t_call - t_sim) * per:.3f})", "",
         f"simulation {t_sim / t_call:.0%}"),
        ("one-time campaign preparation", f"{t_prep:.1f} s", "", ""),
    ]

    # 2. naive ----------------------------------------------------------------------
    naive = NaivePath(ev)
    sample = naive_sample(scenarios, args.naive)
    by_id = frame.set_index("scenario_id")
    print("## 2. Naive path on the same scenarios (lambdify + solve_ivp RK45 + "
          "evaluate_residuals)\n")
    print(f"one-time: equations, lambdify, residual compile {naive.setup_seconds:.2f} s\n")
    print("| scenario | fault | operating point | naive time | alarms agree | "
          "max abs peak diff |")
    print("|---|---|---|---|---|---|")
    naive_times = []
    for s in sample:
        start = time.perf_counter()
        stats = naive.run(s)
        dt = time.perf_counter() - start
        naive_times.append(dt)
        row = by_id.loc[s.id]
        agree = sum(stats[r][0] == bool(row[f"{r}:alarm"]) for r in stats)
        peak = max(abs(stats[r][1] - float(row[f"{r}:peak"])) for r in stats)
        print(f"| {s.id} | {s.fault or 'nominal'} | {s.operating_point.name} | {dt:.2f} s | "
              f"{agree}/{len(stats)} | {peak:.2g} |")
    t_naive = statistics.median(naive_times)
    print(f"\nmedian naive {t_naive:.2f} s per scenario (one core).  Speed-up of the fast "
          f"path: {t_naive * rate0:,.0f}x on one core (campaign workers=0, "
          f"{1e3 / rate0:.2f} ms), {t_naive * rate2m:,.0f}x with 2 workers (steady state), "
          f"{t_naive * rate2:,.0f}x with 2 workers including their start-up\n")
    summary += [
        ("naive path per scenario", f"{t_naive:.2f} s", "",
         f"fast is {t_naive * rate0:,.0f}x (1 core), {t_naive * rate2m:,.0f}x (2 workers)"),
    ]

    # 3. learning -------------------------------------------------------------------
    net = system.network
    print("## 3. Learning (system_from_campaign on the campaign directory)\n")
    print(f"{t_learn:.2f} s for {n_ok} scenarios; network {size(net)}\n")
    summary.append(("learning (system_from_campaign)", f"{t_learn:.2f} s", "", size(net)))

    # 4. posteriors -----------------------------------------------------------------
    patterns = patterns_from_campaign(frame, net.residuals)
    train = train_network(net, args.drives, args.supply_prior, args.supply_link)
    quiet = {r: "0" for r in train.residuals}
    train_patterns = [quiet | {f"d00.{r}": v for r, v in p.items()} for p in patterns]
    print("## 4. Full posterior of every component (diagnose, explanation='none'; "
          "two alternating alarm patterns)\n")
    print("patterns: " + "; ".join(
        ", ".join(r for r, v in p.items() if v == "1") for p in patterns) + "\n")
    print("| network | size | pgmpy VE | pyAgrum LP | ratio | pyAgrum SS | ratio | "
          "max abs diff | default (SS) vs target |")
    print("|---|---|---|---|---|---|---|---|---|")
    cases = [("drive", net, patterns, 0.002, 21),
             (f"{args.drives} drives + supply", train, train_patterns, 0.050, 2)]
    for label, network, pats, target, pg_repeats in cases:
        times, diff = latency(network, pats, {"pyagrum": args.repeats,
                                              "pyagrum-ss": args.repeats,
                                              "pgmpy": pg_repeats})
        lp, ss, ve = times["pyagrum"], times["pyagrum-ss"], times["pgmpy"]
        verdict = "met" if ss < target else "MISSED"  # the default engine is pyagrum-ss
        print(f"| {label} | {size(network)} | {ve * 1e3:.1f} ms | {lp * 1e3:.2f} ms | "
              f"{ve / lp:.0f}x | {ss * 1e3:.2f} ms | {ve / ss:.0f}x | {diff:.1e} | "
              f"< {target * 1e3:.0f} ms: {verdict} |")
        best = min(lp, ss)
        summary.append((f"posterior, {label} (LP / SS / pgmpy)",
                        f"{lp * 1e3:.2f} / {ss * 1e3:.2f} / {ve * 1e3:.1f} ms",
                        f"< {target * 1e3:.0f} ms",
                        f"SS (default) {verdict}; {ve / best:.0f}x faster than pgmpy; "
                        f"max diff {diff:.0e}"))
    print()

    print("## Summary\n")
    print(f"load average at start {load_start}, at end {load()}\n")
    print("| figure | value | target | verdict / ratio |")
    print("|---|---|---|---|")
    for row in summary:
        print("| " + " | ".join(row) + " |")


if __name__ == "__main__":
    main()
