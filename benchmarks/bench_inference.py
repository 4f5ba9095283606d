"""Time of a full component posterior, pgmpy VariableElimination vs pyAgrum LazyPropagation.

Run: ``python benchmarks/bench_inference.py [--repeats N] [--rows N] [--quick]``
(``--quick``: 50 repeats and 2,000 rows, about a quarter of the time).

Two diagnosis-shaped networks are built here (no campaign, no bond graph): one traction
drive (supply, stator, rotor, bearing, gearbox; three deviation variables: current,
torque, speed; seven residuals) and a train of 16 such drives sharing one supply (65
components, 48 variables, 120 residuals: seven per drive plus eight on the supply).
CPDs are noisy-OR-like.  For one alarm pattern (a stator-fault signature on drive 0,
every other residual quiet) the script times ``diagnose(..., explanation="none")``, the
posterior of every component, with each engine; the pyAgrum figure alternates two
alarm patterns so that every query really propagates (a repeated pattern would be
answered from the engine's cache); ``pyagrum-ss`` is the same with pyAgrum's
Shafer-Shenoy propagation instead of LazyPropagation.  It also times the MPE
(max-product), the ranked propagation paths, and learning every CPD from a sampled
campaign table of ``--rows`` rows.  Targets: drive under 2 ms, train under 50 ms per
full posterior.  The machine has two cores shared with other jobs, so medians are
reported; the whole run takes about half a minute.
"""

from __future__ import annotations

import argparse
import itertools
import statistics
import time
from collections.abc import Callable

import networkx as nx
import numpy as np
import pandas as pd

from prognosis.inference import diagnose, propagation_paths
from prognosis.learning import learn_network
from prognosis.network import (
    NOMINAL_STATES,
    PrognosisNetwork,
    TableCPD,
    build_prognosis_network,
    validate_structure,
)

DRIVE_COMPONENTS = ("stator", "rotor", "bearing", "gearbox")
# residual -> parents (drive-local names; "supply" is shared)
DRIVE_RESIDUALS = {
    "R1": ("current",),
    "R2": ("current", "supply"),
    "R3": ("torque",),
    "R4": ("speed",),
    "R5": ("speed", "gearbox"),
    "R6": ("bearing",),
    "R7": ("rotor", "speed"),
}
DRIVE_VARIABLES = {
    "current": ("supply", "stator", "rotor"),
    "torque": ("stator", "rotor"),
    "speed": ("torque", "bearing", "gearbox"),
}


def train_structure(n_drives: int, supply_residuals: int) -> nx.DiGraph:
    """Layered structure of ``n_drives`` drives sharing one supply."""
    g = nx.DiGraph()
    g.add_node("supply", layer="component")
    for i in range(supply_residuals):
        g.add_node(f"RS{i + 1}", layer="residual")
        g.add_edge("supply", f"RS{i + 1}")
    for d in range(n_drives):

        def name(local: str, d: int = d) -> str:
            return local if local == "supply" else f"d{d:02d}_{local}"

        for c in DRIVE_COMPONENTS:
            g.add_node(name(c), layer="component")
        for v, parents in DRIVE_VARIABLES.items():
            g.add_node(name(v), layer="variable")
            g.add_edges_from((name(p), name(v)) for p in parents)
        for r, parents in DRIVE_RESIDUALS.items():
            g.add_node(name(r), layer="residual")
            g.add_edges_from((name(p), name(r)) for p in parents)
    return g


def noisy_cpds(structure: nx.DiGraph, seed: int) -> dict[str, TableCPD]:
    """Priors 0.5-3 %, noisy-OR residuals, variables that deviate when a parent does."""
    rng = np.random.default_rng(seed)
    s = validate_structure(structure)
    cpds: dict[str, TableCPD] = {}
    for node in s.nodes:
        layer = s.nodes[node]["layer"]
        states = s.nodes[node]["states"]
        parents = tuple(sorted(s.predecessors(node)))
        pstates = tuple(s.nodes[p]["states"] for p in parents)
        if layer == "component":
            q = float(rng.uniform(0.005, 0.03))
            cpds[node] = TableCPD(node, states, [1 - q, q])
            continue
        links = {p: float(rng.uniform(0.6, 0.95)) for p in parents}
        leak = float(rng.uniform(0.002, 0.02))
        columns = []
        for config in itertools.product(*pstates):
            quiet = 1 - leak
            for p, state in zip(parents, config, strict=True):
                if state != NOMINAL_STATES[s.nodes[p]["layer"]]:
                    quiet *= 1 - links[p]
            if layer == "residual":
                columns.append([quiet, 1 - quiet])
            else:
                low = float(rng.uniform(0.3, 0.7)) * (1 - quiet)
                columns.append([low, quiet, 1 - quiet - low])
        cpds[node] = TableCPD(
            node, states, np.array(columns).T, parents=parents, parent_states=pstates
        )
    return cpds


def build(n_drives: int, supply_residuals: int) -> tuple[nx.DiGraph, PrognosisNetwork]:
    structure = train_structure(n_drives, supply_residuals)
    return structure, build_prognosis_network(structure, noisy_cpds(structure, seed=n_drives))


def alarm_patterns(net: PrognosisNetwork) -> tuple[dict[str, str], dict[str, str]]:
    quiet = {r: "0" for r in net.residuals}
    stator = quiet | {
        r: "1"
        for r in net.residuals
        if r.split("_")[-1] in ("R1", "R3", "R4") and r.startswith(("d00_", "R"))
    }
    bearing = quiet | {
        r: "1"
        for r in net.residuals
        if r.split("_")[-1] in ("R4", "R6") and r.startswith(("d00_", "R"))
    }
    return stator, bearing


def median_time(call: Callable[[int], object], repeats: int) -> float:
    times = []
    for i in range(repeats):
        start = time.perf_counter()
        call(i)
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def sample_campaign(net: PrognosisNetwork, rows: int, seed: int) -> pd.DataFrame:
    """A campaign-like table: each component faulty in 10 % of the rows, the rest sampled."""
    rng = np.random.default_rng(seed)
    index: dict[str, np.ndarray] = {}
    for node in net.nodes:
        cpd = net.cpd(node)
        if not cpd.parents:
            index[node] = (rng.random(rows) < 0.1).astype(int)
            continue
        shape = tuple(len(s) for s in cpd.parent_states)
        column = np.ravel_multi_index(tuple(index[p] for p in cpd.parents), shape)
        cumulative = np.cumsum(cpd.values[:, column], axis=0)
        draws = (rng.random(rows)[None, :] > cumulative).sum(axis=0)
        index[node] = np.minimum(draws, len(cpd.states) - 1)
    return pd.DataFrame({n: np.asarray(net.states[n], dtype=object)[index[n]] for n in net.nodes})


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=200, help="pyAgrum repeats")
    parser.add_argument("--rows", type=int, default=10_000, help="campaign rows to learn from")
    parser.add_argument("--quick", action="store_true", help="50 repeats, 2,000 rows")
    args = parser.parse_args()
    if args.quick:
        args.repeats, args.rows = 50, 2_000

    # label, drives, supply residuals, target per full posterior, pgmpy repeats
    cases = [("drive (1 drive)", 1, 0, 0.002, 5), ("train (16 drives)", 16, 8, 0.050, 2)]
    lines = []
    learning = []
    for label, n_drives, supply_residuals, target, pgmpy_repeats in cases:
        structure, net = build(n_drives, supply_residuals)
        patterns = alarm_patterns(net)

        def query(i: int, net=net, patterns=patterns, **kwargs: object) -> object:
            return diagnose(net, patterns[i % 2], explanation="none", **kwargs)

        start = time.perf_counter()
        fast = query(0)
        cold = time.perf_counter() - start
        t_fast = median_time(query, args.repeats)
        query(0, engine="pyagrum-ss")
        t_ss = median_time(lambda i, q=query: q(i, engine="pyagrum-ss"), args.repeats)
        slow_results: list[object] = []
        t_slow = median_time(
            lambda i, q=query, out=slow_results: out.append(q(0, engine="pgmpy")),
            pgmpy_repeats,
        )
        fast = query(0)
        error = float(
            np.max(np.abs(fast.posterior["probability"] - slow_results[0].posterior["probability"]))
        )
        t_mpe = median_time(
            lambda i, net=net, p=patterns: diagnose(net, p[i % 2]), max(5, args.repeats // 10)
        )
        t_paths = median_time(
            lambda i, net=net, p=patterns: propagation_paths(net, p[i % 2], top=10),
            max(3, args.repeats // 20),
        )
        lines.append(
            (
                label,
                len(net.components),
                len(net.variables),
                len(net.residuals),
                t_slow,
                t_fast,
                t_ss,
                cold,
                t_mpe,
                t_paths,
                error,
                target,
            )
        )

        data = sample_campaign(net, args.rows, seed=1)
        rates = dict.fromkeys(net.components, 2.0)
        for model in ("table", "noisy-or"):
            start = time.perf_counter()
            learn_network(
                structure, data, failure_rates=rates, horizon_hours=8760.0, residual_model=model
            )
            learning.append((label, model, time.perf_counter() - start))

    print("Full posterior of every component, one alarm pattern (median wall time)")
    print()
    header = (
        "| network | C / V / R | pgmpy VE | pyAgrum LP | ratio | pyAgrum SS | ratio | "
        "LP first call | LP with MPE | top-10 paths | max abs diff | LP target |"
    )
    print(header)
    print("|---" * (header.count("|") - 1) + "|")
    for label, c, v, r, t_slow, t_fast, t_ss, cold, t_mpe, t_paths, error, target in lines:
        verdict = "met" if t_fast < target else "MISSED"
        print(
            f"| {label} | {c} / {v} / {r} | {t_slow * 1e3:.1f} ms | {t_fast * 1e3:.2f} ms | "
            f"{t_slow / t_fast:.0f}x | {t_ss * 1e3:.2f} ms | {t_slow / t_ss:.0f}x | "
            f"{cold * 1e3:.1f} ms | {t_mpe * 1e3:.2f} ms | "
            f"{t_paths * 1e3:.1f} ms | {error:.1e} | < {target * 1e3:.0f} ms: {verdict} |"
        )
    print()
    print(f"Learning every CPD from {args.rows:,} campaign rows (BDeu tables or noisy-OR by EM)")
    print()
    print("| network | residual model | time |")
    print("|---|---|---|")
    for label, model, seconds in learning:
        print(f"| {label} | {model} | {seconds:.2f} s |")


if __name__ == "__main__":
    main()
