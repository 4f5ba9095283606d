"""Network builders and a brute-force oracle shared by the Bayesian-network tests.

The tests build their own networks (pgmpy's example models download at run time).
The oracle enumerates the full joint distribution, so it is independent of both
inference engines; it is only meant for networks of a handful of nodes.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import networkx as nx
import numpy as np
import pytest

from prognosis.network import NOMINAL_STATES, PrognosisNetwork, TableCPD, build_prognosis_network


class Oracle:
    """Exact answers by enumerating every configuration of the network."""

    def __init__(self, net: PrognosisNetwork) -> None:
        self.net = net
        self.nodes = list(net.nodes)
        cards = [len(net.states[n]) for n in self.nodes]
        self.configs = np.array(list(itertools.product(*[range(c) for c in cards])), dtype=int)
        col = {n: i for i, n in enumerate(self.nodes)}
        self.col = col
        p = np.ones(len(self.configs))
        for node in self.nodes:
            cpd = net.cpd(node)
            if cpd.parents:
                shape = tuple(len(s) for s in cpd.parent_states)
                j = np.ravel_multi_index(tuple(self.configs[:, col[q]] for q in cpd.parents), shape)
            else:
                j = np.zeros(len(self.configs), dtype=int)
            p *= cpd.values[self.configs[:, col[node]], j]
        self.p = p

    def weights(
        self, hard: Mapping[str, str], soft: Mapping[str, Sequence[float]] | None = None
    ) -> np.ndarray:
        w = self.p.copy()
        for node, state in hard.items():
            w *= self.configs[:, self.col[node]] == self.net.states[node].index(str(state))
        for node, likelihood in (soft or {}).items():
            w *= np.asarray(likelihood, dtype=float)[self.configs[:, self.col[node]]]
        return w

    def evidence_probability(self, hard, soft=None) -> float:
        return float(self.weights(hard, soft).sum())

    def posterior(self, node, hard, soft=None) -> np.ndarray:
        w = self.weights(hard, soft)
        out = np.bincount(
            self.configs[:, self.col[node]], weights=w, minlength=len(self.net.states[node])
        )
        return out / w.sum()

    def joint(self, nodes, hard, soft=None) -> np.ndarray:
        w = self.weights(hard, soft)
        shape = tuple(len(self.net.states[n]) for n in nodes)
        flat = np.ravel_multi_index(tuple(self.configs[:, self.col[n]] for n in nodes), shape)
        return (np.bincount(flat, weights=w, minlength=int(np.prod(shape))) / w.sum()).reshape(
            shape
        )

    def probability_of(self, assignment: Mapping[str, str], hard, soft=None) -> float:
        w = self.weights({**hard, **assignment}, soft)
        return float(w.sum() / self.weights(hard, soft).sum())

    def mpe_probability(self, hard, soft=None) -> float:
        w = self.weights(hard, soft)
        return float(w.max() / w.sum())

    def map_probability(self, nodes, hard, soft=None) -> float:
        return float(self.joint(nodes, hard, soft).max())

    def path_score(self, nodes, hard, soft=None) -> float:
        """max over abnormal states of P(path nodes | e); observed nodes must be abnormal."""
        free = []
        for n in nodes:
            nominal = self.net.nominal_state(n)
            if n in hard:
                if hard[n] == nominal:
                    return 0.0
            else:
                free.append(n)
        if not free:
            return 1.0
        table = self.joint(free, hard, soft)
        for axis, n in enumerate(free):
            keep = [i for i, s in enumerate(self.net.states[n]) if s != self.net.nominal_state(n)]
            table = np.take(table, keep, axis=axis)
        return float(table.max())


@dataclass(frozen=True)
class Builders:
    """Factory functions handed to the tests through the ``builders`` fixture."""

    @staticmethod
    def network(
        structure: nx.DiGraph, cpds: Mapping[str, TableCPD], name: str = "test"
    ) -> PrognosisNetwork:
        return build_prognosis_network(structure, cpds, name=name)

    @staticmethod
    def random_layered(
        rng: np.random.Generator,
        n_nodes: int,
        *,
        zero_fraction: float = 0.0,
        three_state_components: bool = True,
    ) -> PrognosisNetwork:
        """A random layered network: components, variables, residuals, random CPDs."""
        n_comp = int(rng.integers(1, max(2, n_nodes - 1)))
        n_res = int(rng.integers(1, n_nodes - n_comp + 1))
        n_var = n_nodes - n_comp - n_res
        g = nx.DiGraph()
        comps = [f"c{i}" for i in range(n_comp)]
        vars_ = [f"v{i}" for i in range(n_var)]
        ress = [f"r{i}" for i in range(n_res)]
        for c in comps:
            states = ("ok", "faulty")
            if three_state_components and rng.random() < 0.25:
                states = ("ok", "worn", "broken")
            g.add_node(c, layer="component", states=states)
        for i, v in enumerate(vars_):
            g.add_node(v, layer="variable")
            pool = comps + vars_[:i]
            k = int(rng.integers(1, min(3, len(pool)) + 1))
            for p in rng.choice(pool, size=k, replace=False):
                g.add_edge(str(p), v)
        for r in ress:
            g.add_node(r, layer="residual")
            pool = comps + vars_
            k = int(rng.integers(0, min(3, len(pool)) + 1))
            for p in rng.choice(pool, size=k, replace=False):
                g.add_edge(str(p), r)
        return Builders.network(g, Builders.random_cpds(rng, g, zero_fraction=zero_fraction))

    @staticmethod
    def random_cpds(
        rng: np.random.Generator, g: nx.DiGraph, *, zero_fraction: float = 0.0
    ) -> dict[str, TableCPD]:
        cpds = {}
        for node in g.nodes:
            states = g.nodes[node].get("states") or _default_states(g.nodes[node]["layer"])
            parents = [str(p) for p in rng.permutation(sorted(g.predecessors(node)))]
            pstates = [
                g.nodes[p].get("states") or _default_states(g.nodes[p]["layer"]) for p in parents
            ]
            n_cols = int(np.prod([len(s) for s in pstates])) if parents else 1
            values = rng.dirichlet(np.ones(len(states)), size=n_cols).T
            if zero_fraction:
                mask = rng.random(values.shape) < zero_fraction
                mask[rng.integers(0, len(states), size=n_cols), np.arange(n_cols)] = False
                values = np.where(mask, 0.0, values)
                values /= values.sum(axis=0, keepdims=True)
            cpds[node] = TableCPD(
                node,
                tuple(states),
                values,
                parents=tuple(parents),
                parent_states=tuple(tuple(s) for s in pstates),
            )
        return cpds

    @staticmethod
    def diagnosis_shaped(
        n_components: int,
        n_residuals: int,
        n_variables: int = 0,
        *,
        seed: int = 0,
        max_parents: int = 4,
        window: int = 6,
    ) -> PrognosisNetwork:
        """Components -> (variables) -> residuals with noisy-OR-like CPDs.

        Parents come from a band of ``window`` neighbouring components (a residual sees
        the components of one sub-system), which keeps the treewidth bounded: parents
        drawn from all components make exact inference exponential once every residual
        is observed.
        """
        rng = np.random.default_rng(seed)
        g = nx.DiGraph()
        comps = [f"C{i:02d}" for i in range(n_components)]
        vars_ = [f"V{i:02d}" for i in range(n_variables)]
        ress = [f"R{i:02d}" for i in range(n_residuals)]

        def band(position: float) -> list[str]:
            lo = min(max(0, round(position) - window // 2), max(0, n_components - window))
            return comps[lo : lo + window]

        def var_position(j: int) -> float:
            return j * n_components / max(1, n_variables)

        for c in comps:
            g.add_node(c, layer="component")
        for j, v in enumerate(vars_):
            g.add_node(v, layer="variable")
            pool = band(var_position(j))
            k = min(int(rng.integers(1, 3)), len(pool))
            for p in rng.choice(pool, size=k, replace=False):
                g.add_edge(str(p), v)
        for i, r in enumerate(ress):
            g.add_node(r, layer="residual")
            position = i * n_components / n_residuals
            near = [v for j, v in enumerate(vars_) if abs(var_position(j) - position) <= window / 2]
            pool = band(position) + near
            k = min(int(rng.integers(1, max_parents + 1)), len(pool))
            for p in rng.choice(pool, size=k, replace=False):
                g.add_edge(str(p), r)
        cpds: dict[str, TableCPD] = {}
        for c in comps:
            q = float(rng.uniform(0.005, 0.05))
            cpds[c] = TableCPD(c, ("ok", "faulty"), [1 - q, q])
        for v in vars_:
            parents = tuple(sorted(g.predecessors(v)))
            cols = []
            for config in itertools.product(*[("ok", "faulty")] * len(parents)):
                n_bad = sum(s == "faulty" for s in config)
                normal = 0.97 * 0.15**n_bad
                low = float(rng.uniform(0.2, 0.8)) * (1 - normal)
                cols.append([low, normal, 1 - normal - low])
            cpds[v] = TableCPD(
                v,
                ("low", "normal", "high"),
                np.array(cols).T,
                parents=parents,
                parent_states=tuple(("ok", "faulty") for _ in parents),
            )
        for r in ress:
            parents = tuple(sorted(g.predecessors(r)))
            leak = float(rng.uniform(0.001, 0.02))
            links = {p: float(rng.uniform(0.6, 0.99)) for p in parents}
            pstates = tuple(
                g.nodes[p].get("states") or _default_states(g.nodes[p]["layer"]) for p in parents
            )
            cols = []
            for config in itertools.product(*pstates):
                quiet = 1 - leak
                for p, s in zip(parents, config, strict=True):
                    if s != NOMINAL_STATES[g.nodes[p]["layer"]]:
                        quiet *= 1 - links[p]
                cols.append([quiet, 1 - quiet])
            cpds[r] = TableCPD(
                r, ("0", "1"), np.array(cols).T, parents=parents, parent_states=pstates
            )
        return Builders.network(g, cpds, name="diag")

    @staticmethod
    def sample(net: PrognosisNetwork, n: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
        """Forward (ancestral) sampling, vectorised; returns state indices per node."""
        out: dict[str, np.ndarray] = {}
        for node in net.nodes:
            cpd = net.cpd(node)
            if cpd.parents:
                shape = tuple(len(s) for s in cpd.parent_states)
                j = np.ravel_multi_index(tuple(out[p] for p in cpd.parents), shape)
            else:
                j = np.zeros(n, dtype=int)
            cum = np.cumsum(cpd.values[:, j], axis=0)
            u = rng.random(n)
            out[node] = np.minimum((u[None, :] > cum).sum(axis=0), len(cpd.states) - 1)
        return out


def _default_states(layer: str) -> tuple[str, ...]:
    from prognosis.network import DEFAULT_STATES

    return DEFAULT_STATES[layer]


@pytest.fixture(scope="session")
def builders() -> type[Builders]:
    return Builders


@pytest.fixture(scope="session")
def oracle() -> type[Oracle]:
    return Oracle
