"""Structural analysis of a diagnostic bond graph: overdetermined part, redundancy, MSOs.

The relations of a :class:`~bg_core.dbg.DiagnosticBondGraph` as a bipartite graph of
relations and unknowns: the Dulmage-Mendelsohn overdetermined part (M+), the structural
redundancy (the number of independent ARRs), and the minimal structurally overdetermined
sets (MSOs) of Krysander, Aslund and Nyberg (2008) from which the extended residual set
is built.  Public names are re-exported by :mod:`bg_core.dbg`.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

from bg_core.exceptions import StructuralError

if TYPE_CHECKING:
    from bg_core.dbg import DiagnosticBondGraph, _Model

__all__ = ["overdetermined_part", "structural_redundancy", "minimal_overdetermined_sets"]


def _incidence(m: _Model, subset: Iterable[int]) -> dict[int, tuple[str, ...]]:
    return {ri: m.relations[ri].unknowns for ri in subset}


def _mplus(inc: Mapping[int, Sequence[str]]) -> tuple[frozenset[int], frozenset[str]]:
    """Over-determined part (M+) of a structure: relations and their variables.

    A maximum matching (scipy's Hopcroft-Karp) followed by the alternating-path search
    from the unmatched relations (Dulmage-Mendelsohn).
    """
    if not inc:
        return frozenset(), frozenset()
    import numpy as np
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import maximum_bipartite_matching

    rows = list(inc)
    var_index: dict[str, int] = {}
    indptr = [0]
    indices: list[int] = []
    for ri in rows:
        for u in inc[ri]:
            indices.append(var_index.setdefault(u, len(var_index)))
        indptr.append(len(indices))
    if not var_index:
        return frozenset(rows), frozenset()
    a = csr_matrix((np.ones(len(indices), dtype=np.int8), np.asarray(indices, dtype=np.int32),
                    np.asarray(indptr, dtype=np.int32)), shape=(len(rows), len(var_index)))
    match = maximum_bipartite_matching(a, perm_type="column")
    col_row = np.full(len(var_index), -1, dtype=np.int64)
    matched = np.flatnonzero(match >= 0)
    col_row[match[matched]] = matched
    start = [i for i in range(len(rows)) if match[i] < 0]
    seen_r = set(start)
    seen_c: set[int] = set()
    stack = list(start)
    while stack:
        i = stack.pop()
        for j in indices[indptr[i]:indptr[i + 1]]:
            if j in seen_c:
                continue
            seen_c.add(j)
            r2 = int(col_row[j])
            if r2 >= 0 and r2 not in seen_r:
                seen_r.add(r2)
                stack.append(r2)
    names = list(var_index)
    return frozenset(rows[i] for i in seen_r), frozenset(names[j] for j in seen_c)


def overdetermined_part(dbg: DiagnosticBondGraph) -> tuple[str, ...]:
    """The relations of the structurally over-determined part M+ (mixed causality).

    Parameters
    ----------
    dbg : DiagnosticBondGraph
        The diagnostic bond graph.

    Returns
    -------
    tuple of str
        Relation identifiers, in model order.

    References
    ----------
    .. [1] A. L. Dulmage, N. S. Mendelsohn, "Coverings of bipartite graphs", *Canadian J.
       Math.* 10 (1958) 517-534.

    Examples
    --------
    >>> from bg_core.dbg import diagnostic_bond_graph
    >>> from bg_core.examples import load_example
    >>> len(overdetermined_part(diagnostic_bond_graph(load_example("dc_motor"))))
    14
    """
    m = dbg._model
    rel, _ = _mplus(_incidence(m, range(len(m.relations))))
    return tuple(m.relations[ri].id for ri in sorted(rel))


def structural_redundancy(dbg: DiagnosticBondGraph) -> int:
    """Structural redundancy: relations minus variables of the over-determined part.

    Parameters
    ----------
    dbg : DiagnosticBondGraph
        The diagnostic bond graph.

    Returns
    -------
    int
        The redundancy (the number of independent ARRs when every unknown of the
        over-determined part can be eliminated).

    Examples
    --------
    >>> from bg_core.dbg import diagnostic_bond_graph
    >>> from bg_core.examples import load_example
    >>> structural_redundancy(diagnostic_bond_graph(load_example("two_tank")))
    2
    """
    return dbg.structural_redundancy


def _redundancy(m: _Model, subset: Iterable[int]) -> int:
    rel, var = _mplus(_incidence(m, subset))
    return len(rel) - len(var)


def minimal_overdetermined_sets(
    dbg: DiagnosticBondGraph, *, max_sets: int = 2000
) -> tuple[tuple[str, ...], ...]:
    """The minimal structurally over-determined (MSO) relation sets.

    Each MSO set has redundancy one and gives one residual; together they make the
    *extended* residual set.  The search removes one equivalence class of relations at a
    time from a proper over-determined set and keeps its over-determined part, visiting
    each set once (the lumping of Krysander et al. 2008, with memoisation).

    Parameters
    ----------
    dbg : DiagnosticBondGraph
        The diagnostic bond graph.
    max_sets : int
        Stop after this many MSO sets (a :class:`~bg_core.exceptions.StructuralError`
        is raised if the limit is hit, so a truncated set is never mistaken for all).

    Returns
    -------
    tuple of tuple of str
        Each MSO as relation identifiers in model order; the sets sorted by their
        smallest model index.

    Raises
    ------
    StructuralError
        If there are more than ``max_sets`` MSO sets.

    References
    ----------
    .. [1] M. Krysander, J. Aslund, M. Nyberg, *IEEE Trans. SMC-A* 38(1) (2008) 197-206.

    Examples
    --------
    >>> from bg_core.dbg import diagnostic_bond_graph
    >>> from bg_core.examples import load_example
    >>> len(minimal_overdetermined_sets(diagnostic_bond_graph(load_example("dc_motor"))))
    4
    """
    m = dbg._model
    found = _msos(m, max_sets)
    out = [tuple(m.relations[ri].id for ri in sorted(s)) for s in found]
    return tuple(sorted(out, key=lambda s: sorted(m.index[r] for r in s)))


def _mso_containing(m: _Model, pso: frozenset[int], target: int,
                    order: Sequence[int] | None = None) -> frozenset[int] | None:
    """One MSO set inside the PSO set ``pso`` that contains relation ``target``.

    Relations are tried for removal in ``order`` (default: last model position first).
    """
    s = pso
    if target not in s:
        return None
    unknowns = [set(r.unknowns) for r in m.relations]
    while True:
        phi = len(s) - len(set().union(*(unknowns[ri] for ri in s)))
        if phi <= 1:
            return s if phi == 1 else None
        seq = sorted(s, reverse=True) if order is None else [ri for ri in order if ri in s]
        for ri in seq:
            if ri == target:
                continue
            child, _ = _mplus(_incidence(m, s - {ri}))
            if target in child:
                s = child
                break
        else:  # pragma: no cover - a PSO set always has a removable relation
            return None


def _isolating_msos(m: _Model, faults: Mapping[str, Sequence[int]],
                    realizable: Any = None, tries: int = 6) -> list[frozenset[int]]:
    """MSO sets that together reach the structural single-fault isolability.

    For every fault ``j`` and every fault ``i`` detectable once ``j``'s relations are
    removed, one MSO set without ``j``'s relations and with one of ``i``'s is kept,
    unless an MSO set already kept does that.  With ``realizable`` (a predicate on an
    MSO set), sets it rejects are not kept and other removal orders are tried.
    """
    import random

    rng = random.Random(20240611)
    rejected: set[frozenset[int]] = set()
    allrel = frozenset(range(len(m.relations)))
    chosen: list[frozenset[int]] = []
    fsets = {f: frozenset(r) for f, r in faults.items()}

    def covers(s: frozenset[int], fi: str, fj: str | None) -> bool:
        return bool(s & fsets[fi]) and (fj is None or not (s & fsets[fj]))

    for fj in [None, *faults]:
        base = allrel if fj is None else allrel - fsets[fj]
        pso, _ = _mplus(_incidence(m, base))
        if not pso:
            continue
        for fi in faults:
            if fi == fj or not (pso & fsets[fi]):
                continue
            if any(covers(s, fi, fj) for s in chosen):
                continue
            done = False
            for attempt in range(tries if realizable is not None else 1):
                order = None
                if attempt:
                    order = sorted(pso)
                    rng.shuffle(order)
                for target in sorted(pso & fsets[fi]):
                    mso = _mso_containing(m, pso, target, order)
                    if mso is None or mso in rejected:
                        continue
                    if realizable is not None and mso not in chosen and not realizable(mso):
                        rejected.add(mso)
                        continue
                    if mso not in chosen:
                        chosen.append(mso)
                    done = True
                    break
                if done:
                    break
    return chosen


def _msos(m: _Model, max_sets: int) -> list[frozenset[int]]:
    start, _ = _mplus(_incidence(m, range(len(m.relations))))
    if not start:
        return []
    found: list[frozenset[int]] = []
    seen: set[frozenset[int]] = set()
    stack = [start]
    unknowns = [set(r.unknowns) for r in m.relations]
    while stack:
        s = stack.pop()
        if s in seen:
            continue
        seen.add(s)
        nvars = len(set().union(*(unknowns[ri] for ri in s)))
        phi = len(s) - nvars
        if phi == 1:
            found.append(s)
            if len(found) > max_sets:
                raise StructuralError(
                    f"more than {max_sets} minimal over-determined sets; raise max_sets "
                    "or analyse a smaller sensor set")
            continue
        remaining = sorted(s)
        done: set[int] = set()
        for ri in remaining:
            if ri in done:
                continue
            child, _ = _mplus(_incidence(m, s - {ri}))
            done |= s - child
            if child and child not in seen:
                stack.append(child)
    return found
