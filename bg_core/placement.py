"""Sensor placement for detectability and isolability of named components.

Candidate positions are one effort detector (De) per 0-junction and one flow detector (Df)
per 1-junction that no sensor measures yet, or a user list with costs.  For a budget of
``k`` sensors, every candidate set (exhaustive search while the number of sets is small,
greedy forward selection beyond) is scored on the structural fault signature matrix that
its diagnostic bond graph gives: first the number of target components whose every fault
is detectable, then the number of isolable target components, then the number of fault
pairs of different components that some residual tells apart, then the counts of
detectable and isolable single faults, then the cost.  Only the causal propagation
(:func:`bg_core._ranking.rank_relations`) runs per set (no symbolic ARR is built), on one
relation model shared by all sets, so the signatures are the structural ones
(``signature="structural"`` of :func:`~bg_core.fsm.fault_signature_matrix`).

References
----------
.. [1] M. Khemliche, B. Ould Bouamama, H. Haffaf, "Sensor placement for component
   diagnosability using bond-graph", *Sensors and Actuators A* 132 (2006) 547-556.
.. [2] R. Sarrate, F. Nejjari, A. Rosich, "Sensor placement for fault diagnosis
   performance maximization in distribution networks", MED 2012 (budgeted placement).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from bg_core._ranking import rank_relations, residual_support
from bg_core._relations import RelationModel, build_relation_model, select_sensors
from bg_core._structural import incidence, mplus
from bg_core.elements import Sensor
from bg_core.exceptions import ElementError, StructuralError
from bg_core.graph import BondGraph
from bg_core.types import ElementKind

__all__ = ["SensorSet", "PlacementResult", "sensor_candidates", "place_sensors",
           "structural_signatures"]


@dataclass(frozen=True, slots=True)
class SensorSet:
    """One scored set of added sensors.

    Parameters
    ----------
    sensors : tuple of str
        Names of the added sensors.
    cost : float
        Their total cost.
    n_arrs : int
        ARRs with the existing and added sensors.
    detectable : tuple of str
        Target components whose every fault is detectable.
    isolable : tuple of str
        Target components that are detectable and whose faults share no signature with a
        fault of another component.
    detectable_faults, isolable_faults : int
        Counts over the target components' single faults.
    separated : int
        Ordered pairs ``(f, g)`` of a target component's fault ``f`` and a fault ``g`` of
        another component such that some residual reacts to ``f`` and not to ``g``.
    score : tuple of float
        The lexicographic score (larger is better).
    """

    sensors: tuple[str, ...]
    cost: float
    n_arrs: int
    detectable: tuple[str, ...]
    isolable: tuple[str, ...]
    detectable_faults: int
    isolable_faults: int
    separated: int
    score: tuple[float, ...]


@dataclass(frozen=True, eq=False)
class PlacementResult:
    """Ranked sensor sets for a budget.

    Parameters
    ----------
    model : str
        Model name.
    budget : int
        Number of sensors added.
    method : str
        ``"exhaustive"`` or ``"greedy"``.
    components : tuple of str
        Target components.
    existing : tuple of str
        Sensors already in place (kept).
    baseline : SensorSet
        The score with the existing sensors only.
    ranked : tuple of SensorSet
        The best sets, best first.
    evaluated : int
        Candidate sets scored.
    candidates : tuple of Sensor
        The candidate positions considered.
    """

    model: str
    budget: int
    method: str
    components: tuple[str, ...]
    existing: tuple[str, ...]
    baseline: SensorSet
    ranked: tuple[SensorSet, ...]
    evaluated: int
    candidates: tuple[Sensor, ...]

    def to_frame(self) -> Any:
        """The ranked sets as a pandas DataFrame.

        Returns
        -------
        pandas.DataFrame
            One row per set: ``rank``, ``sensors``, ``cost``, ``n_arrs``, the detectable and
            isolable components and fault counts.
        """
        import pandas as pd

        return pd.DataFrame([{
            "rank": i + 1, "sensors": ", ".join(s.sensors), "cost": s.cost,
            "n_arrs": s.n_arrs, "detectable": ", ".join(s.detectable),
            "isolable": ", ".join(s.isolable), "detectable_faults": s.detectable_faults,
            "isolable_faults": s.isolable_faults, "separated": s.separated}
            for i, s in enumerate(self.ranked)])

    def to_dict(self) -> dict[str, Any]:
        """The JSON document of ``prognosis sensors --format json``.

        Returns
        -------
        dict
            Budget, method, targets, baseline and ranked sets.
        """
        def one(s: SensorSet) -> dict[str, Any]:
            return {"sensors": list(s.sensors), "cost": s.cost, "n_arrs": s.n_arrs,
                    "detectable": list(s.detectable), "isolable": list(s.isolable),
                    "detectable_faults": s.detectable_faults,
                    "isolable_faults": s.isolable_faults, "separated": s.separated}

        return {"model": self.model, "budget": self.budget, "method": self.method,
                "score": ["detectable components", "isolable components",
                          "separated fault pairs", "detectable faults", "isolable faults",
                          "-cost", "-sensors"],
                "components": list(self.components), "existing": list(self.existing),
                "evaluated": self.evaluated, "baseline": one(self.baseline),
                "ranked": [one(s) for s in self.ranked],
                "candidates": [{"name": c.name, "type": c.kind.value, "at": c.at}
                               for c in self.candidates]}


def sensor_candidates(bg: BondGraph, *, include_measured: bool = False) -> tuple[Sensor, ...]:
    """Candidate detector positions: a De per 0-junction, a Df per 1-junction.

    Parameters
    ----------
    bg : BondGraph
        The model.
    include_measured : bool
        Also propose junctions that a sensor of the model already measures.

    Returns
    -------
    tuple of Sensor
        Candidates named ``De:<junction>`` and ``Df:<junction>``, in model order.

    Examples
    --------
    >>> from bg_core.examples import load_example
    >>> [c.name for c in sensor_candidates(load_example("two_tank"))]
    ['Df:v_12', 'Df:v_2']
    """
    measured = {(s.kind, s.at) for s in bg.sensors.values()}
    out = []
    for name, el in bg.elements.items():
        if el.kind is ElementKind.ZERO:
            kind = ElementKind.DE
        elif el.kind is ElementKind.ONE:
            kind = ElementKind.DF
        else:
            continue
        if (kind, name) in measured and not include_measured:
            continue
        out.append(Sensor(f"{kind.value}:{name}", kind, name, None, True))
    return tuple(out)


def _component_of(bg: BondGraph, p: str) -> str:
    tag = bg.parameters[p].component
    return tag if tag else p


class _Scorer:
    def __init__(self, bg: BondGraph, m: RelationModel, existing: Sequence[str],
                 components: Sequence[str], costs: Mapping[str, float],
                 isolability: str = "base") -> None:
        self.isolability = isolability
        self.bg = bg
        self.m = m
        self.existing = tuple(existing)
        self.components = tuple(components)
        self.costs = costs
        self.sensor_rel = {r.owner: i for i, r in enumerate(m.relations) if r.role == "sensor"}
        self.base_rel = [i for i, r in enumerate(m.relations) if r.role != "sensor"]
        self.fault_rel: dict[str, list[int]] = {}
        for i, r in enumerate(m.relations):
            for f in r.faults:
                self.fault_rel.setdefault(f, []).append(i)
        self.targets = {c: [p for p in m.parameters if _component_of(bg, p) == c]
                        for c in self.components}
        self.evaluated = 0

    def signatures(self, added: Sequence[str]) -> tuple[int, dict[str, frozenset[int]]]:
        sensors = [*self.existing, *added]
        subset = [*self.base_rel, *(self.sensor_rel[s] for s in sensors)]
        ranking = rank_relations(self.m, subset=subset)
        sig: dict[str, set[int]] = {}
        for k, ri in enumerate(ranking.residuals):
            support, _ = residual_support(self.m, ranking, ri)
            for rj in support:
                for f in self.m.relations[rj].faults:
                    sig.setdefault(f, set()).add(k)
        active = set(sensors)
        faults = [f for f in self.fault_rel
                  if f not in self.sensor_rel or f in active]
        return len(ranking.residuals), {f: frozenset(sig.get(f, ())) for f in faults}

    def structural(self, added: Sequence[str]) -> tuple[int, dict[str, set[str]]]:
        """Mixed-causality structural isolability: fault -> faults it is isolable from.

        ``f`` is isolable from ``g`` if ``f``'s relations meet the over-determined part of
        the model without ``g``'s relations (Frisk et al. 2012), which is what the whole
        extended residual set achieves.
        """
        sensors = [*self.existing, *added]
        subset = set(self.base_rel) | {self.sensor_rel[s] for s in sensors}
        active = set(sensors)
        faults = [f for f in self.fault_rel if f not in self.sensor_rel or f in active]
        rel = {f: set(self.fault_rel[f]) & subset for f in faults}
        full, var = mplus(incidence(self.m, subset))
        out: dict[str, set[str]] = {f: set() for f in faults}
        det = {f for f in faults if rel[f] & full}
        for g in [None, *faults]:
            part = full if g is None else mplus(incidence(self.m, subset - rel[g]))[0]
            for f in det:
                if f != g and rel[f] & part:
                    out[f].add("" if g is None else g)
        return len(full) - len(var), out

    def score(self, added: Sequence[str]) -> SensorSet:
        self.evaluated += 1
        if self.isolability == "structural":
            return self._score_structural(added)
        n_arrs, sig = self.signatures(added)
        comp_of = {f: (_component_of(self.bg, f) if f in self.bg.parameters else f)
                   for f in sig}
        by_sig: dict[frozenset[int], set[str]] = {}
        for f, s in sig.items():
            by_sig.setdefault(s, set()).add(comp_of[f])
        det_c, iso_c = [], []
        n_det = n_iso = 0
        for c in self.components:
            fs = self.targets[c]
            det = [f for f in fs if sig.get(f)]
            iso = [f for f in det if by_sig[sig[f]] == {c}]
            n_det += len(det)
            n_iso += sum(1 for f in det if sum(1 for g in sig if sig[g] == sig[f]) == 1)
            if fs and len(det) == len(fs):
                det_c.append(c)
                if len(iso) == len(fs):
                    iso_c.append(c)
        sep = 0
        for c in self.components:
            for f in self.targets[c]:
                sf = sig.get(f, frozenset())
                sep += sum(1 for g, sg in sig.items() if comp_of[g] != c and sf - sg)
        cost = float(sum(self.costs.get(s, 1.0) for s in added))
        score = (float(len(det_c)), float(len(iso_c)), float(sep), float(n_det),
                 float(n_iso), -cost, -float(len(added)))
        return SensorSet(tuple(added), cost, n_arrs, tuple(det_c), tuple(iso_c), n_det,
                         n_iso, sep, score)

    def _score_structural(self, added: Sequence[str]) -> SensorSet:
        n_arrs, iso_from = self.structural(added)
        comp_of = {f: (_component_of(self.bg, f) if f in self.bg.parameters else f)
                   for f in iso_from}
        det_c, iso_c = [], []
        n_det = n_iso = 0
        for c in self.components:
            fs = self.targets[c]
            det = [f for f in fs if "" in iso_from.get(f, set())]
            n_det += len(det)
            others = [g for g in iso_from if g != ""]
            for f in det:
                if all(g in iso_from[f] for g in others if g != f):
                    n_iso += 1
            outside = [g for g in others if comp_of[g] != c]
            iso = [f for f in det if all(g in iso_from[f] for g in outside)]
            if fs and len(det) == len(fs):
                det_c.append(c)
                if len(iso) == len(fs):
                    iso_c.append(c)
        sep = sum(1 for c in self.components for f in self.targets[c]
                  for g in iso_from.get(f, set()) if g and comp_of[g] != c)
        cost = float(sum(self.costs.get(s, 1.0) for s in added))
        score = (float(len(det_c)), float(len(iso_c)), float(sep), float(n_det), float(n_iso),
                 -cost, -float(len(added)))
        return SensorSet(tuple(added), cost, n_arrs, tuple(det_c), tuple(iso_c), n_det, n_iso,
                         sep, score)


def structural_signatures(bg: BondGraph, *, sensors: Sequence[str | Sensor] | None = None,
                          unknown_inputs: Sequence[str] = ()) -> dict[str, frozenset[int]]:
    """Structural signatures of the base ARRs without deriving them symbolically.

    Parameters
    ----------
    bg : BondGraph
        The model.
    sensors : sequence of str or Sensor, optional
        Sensors (default: the model's diagnostic sensors).
    unknown_inputs : sequence of str
        Inputs unknown to the diagnoser.

    Returns
    -------
    dict
        Fault candidate to the set of ARR positions (model order) it appears in.
    """
    chosen = select_sensors(bg, sensors)
    m = build_relation_model(bg, chosen, unknown_inputs)
    sc = _Scorer(bg, m, [s.name for s in chosen], (), {})
    return sc.signatures(())[1]


def place_sensors(
    bg: BondGraph,
    budget: int,
    *,
    candidates: Sequence[Sensor] | None = None,
    costs: Mapping[str, float] | None = None,
    components: Sequence[str] | None = None,
    keep_existing: bool = True,
    unknown_inputs: Sequence[str] = (),
    isolability: str = "base",
    exhaustive_limit: int = 3000,
    top: int = 10,
) -> PlacementResult:
    """Choose ``budget`` sensors that best diagnose the named components.

    Parameters
    ----------
    bg : BondGraph
        The model.
    budget : int
        Number of sensors to add (at least 1).
    candidates : sequence of Sensor, optional
        Candidate sensors (default :func:`sensor_candidates`).
    costs : mapping of str to float, optional
        Cost per candidate name (default 1 each).
    components : sequence of str, optional
        Target components (default: every component tag of the parameters).
    keep_existing : bool
        Keep the model's diagnostic sensors (default) or start from none.
    unknown_inputs : sequence of str
        Inputs unknown to the diagnoser.
    isolability : str
        ``"base"`` (default): the signatures of the base ARR set (one ARR per residual
        sink; a fault is isolable when its signature is unique).  ``"structural"``: the
        mixed-causality structural isolability that the extended residual set reaches (a
        component is isolable when each of its faults is isolable from every fault
        outside it).
    exhaustive_limit : int
        Largest number of candidate sets searched exhaustively; greedy selection beyond.
    top : int
        Number of ranked sets returned.

    Returns
    -------
    PlacementResult
        The ranked sets, with the baseline score.

    Raises
    ------
    StructuralError
        On a budget below 1 or above the number of candidates.
    ElementError
        On an unknown target component or a duplicate candidate name.

    References
    ----------
    .. [1] Khemliche, Ould Bouamama, Haffaf, *Sensors and Actuators A* 132 (2006) 547-556.

    Examples
    --------
    >>> from bg_core.examples import load_example
    >>> res = place_sensors(load_example("two_tank"), 1)
    >>> res.ranked[0].sensors, res.ranked[0].isolable
    (('Df:v_2',), ('tank2', 'outlet'))
    """
    cands = tuple(candidates) if candidates is not None else sensor_candidates(bg)
    names = [c.name for c in cands]
    if len(set(names)) != len(names):
        dup = next(n for n in names if names.count(n) > 1)
        raise ElementError(f"place_sensors: candidate {dup!r} is given twice")
    if budget < 1 or budget > len(cands):
        raise StructuralError(f"place_sensors: budget must be between 1 and the number of "
                              f"candidates ({len(cands)}), found {budget}")
    existing = [s for s in bg.sensors.values() if s.diagnostic] if keep_existing else []
    clash = [c.name for c in cands if c.name in {s.name for s in existing}]
    if clash:
        raise ElementError(f"place_sensors: candidate {clash[0]!r} has the name of an "
                           "existing sensor")
    all_comps: list[str] = []
    for p in bg.parameters:
        c = _component_of(bg, p)
        if c not in all_comps:
            all_comps.append(c)
    m = build_relation_model(bg, [*existing, *cands], unknown_inputs)
    present = {_component_of(bg, p) for p in m.parameters}
    targets = [c for c in (components if components is not None else all_comps)
               if components is not None or c in present]
    bad = [c for c in targets if c not in all_comps]
    if bad:
        raise ElementError(f"place_sensors: unknown component {bad[0]!r} (components: "
                           f"{', '.join(all_comps)})")
    if isolability not in ("base", "structural"):
        raise StructuralError(f"isolability must be 'base' or 'structural', found "
                              f"{isolability!r}")
    sc = _Scorer(bg, m, [s.name for s in existing], targets, dict(costs or {}), isolability)
    baseline = sc.score(())
    n_sets = math.comb(len(cands), budget)
    if n_sets <= exhaustive_limit:
        method = "exhaustive"
        scored = [sc.score(combo) for combo in itertools.combinations(names, budget)]
    else:
        method = "greedy"
        chosen: list[str] = []
        scored = []
        for _ in range(budget):
            step = [sc.score((*chosen, n)) for n in names if n not in chosen]
            step.sort(key=lambda s: s.score, reverse=True)
            chosen = list(step[0].sensors)
            scored = step
    scored.sort(key=lambda s: s.score, reverse=True)
    return PlacementResult(bg.name, budget, method, tuple(targets),
                           tuple(s.name for s in existing), baseline, tuple(scored[:top]),
                           sc.evaluated, cands)
