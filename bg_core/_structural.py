"""Structural analysis of a relation model: over-determined part, redundancy, MSO sets.

The relations of a :class:`~bg_core._relations.RelationModel` as a bipartite graph of
relations and unknowns: the Dulmage-Mendelsohn over-determined part (M+), and the minimal
structurally over-determined sets (MSOs) of Krysander, Aslund and Nyberg (2008) from which
the extended residual set is built, all of them or an isolating selection.  The functions
on a diagnostic bond graph (:func:`~bg_core.dbg.overdetermined_part`,
:func:`~bg_core.dbg.structural_redundancy`,
:func:`~bg_core.dbg.minimal_overdetermined_sets`) are in :mod:`bg_core.dbg`.

References
----------
.. [1] A. L. Dulmage, N. S. Mendelsohn, "Coverings of bipartite graphs", *Canadian J.
   Math.* 10 (1958) 517-534.
.. [2] M. Krysander, J. Aslund, M. Nyberg, "An efficient algorithm for finding minimal
   overconstrained subsystems for model-based diagnosis", *IEEE Trans. SMC-A* 38(1)
   (2008) 197-206.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from bg_core._relations import RelationModel
from bg_core.exceptions import StructuralError

__all__ = ["incidence", "mplus", "mso_sets", "isolating_mso_sets"]


def incidence(m: RelationModel, subset: Iterable[int]) -> dict[int, tuple[str, ...]]:
    """The structure of some relations: each relation's unknown variables.

    Parameters
    ----------
    m : RelationModel
        The relation model.
    subset : iterable of int
        Positions of the relations.

    Returns
    -------
    dict
        Relation position to its unknowns, in the order of ``subset``.
    """
    return {ri: m.relations[ri].unknowns for ri in subset}


def mplus(inc: Mapping[int, Sequence[str]]) -> tuple[frozenset[int], frozenset[str]]:
    """Over-determined part (M+) of a structure: relations and their variables.

    A maximum matching (scipy's Hopcroft-Karp) followed by the alternating-path search
    from the unmatched relations (Dulmage-Mendelsohn).

    Parameters
    ----------
    inc : mapping of int to sequence of str
        Relation position to its unknowns (see :func:`incidence`).

    Returns
    -------
    tuple
        The relations of M+ and the variables they contain; their difference in size is
        the structural redundancy.

    References
    ----------
    .. [1] Dulmage, Mendelsohn, *Canadian J. Math.* 10 (1958) 517-534.

    Examples
    --------
    >>> rel, var = mplus({0: ("x",), 1: ("x",), 2: ("y",)})
    >>> sorted(rel), sorted(var)
    ([0, 1], ['x'])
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



def _mso_containing(m: RelationModel, pso: frozenset[int], target: int,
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
            child, _ = mplus(incidence(m, s - {ri}))
            if target in child:
                s = child
                break
        else:  # pragma: no cover - a PSO set always has a removable relation
            return None


def isolating_mso_sets(m: RelationModel, faults: Mapping[str, Sequence[int]],
                    realizable: Any = None, tries: int = 6) -> list[frozenset[int]]:
    """MSO sets that together reach the structural single-fault isolability.

    For every fault ``j`` and every fault ``i`` detectable once ``j``'s relations are
    removed, one MSO set without ``j``'s relations and with one of ``i``'s is kept,
    unless an MSO set already kept does that.  With ``realizable`` (a predicate on an
    MSO set), sets it rejects are not kept and other removal orders are tried.

    Parameters
    ----------
    m : RelationModel
        The relation model.
    faults : mapping of str to sequence of int
        Fault to the positions of the relations it appears in.
    realizable : callable, optional
        Predicate on an MSO set (a frozenset of relation positions).
    tries : int
        Removal orders tried per fault pair when ``realizable`` rejects a set.

    Returns
    -------
    list of frozenset of int
        The MSO sets kept, in the order found (deterministic: the random removal orders
        come from a fixed seed).

    References
    ----------
    .. [1] Krysander, Aslund, Nyberg, *IEEE Trans. SMC-A* 38(1) (2008) 197-206.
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
        pso, _ = mplus(incidence(m, base))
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


def mso_sets(m: RelationModel, max_sets: int) -> list[frozenset[int]]:
    """Every minimal structurally over-determined (MSO) set of a relation model.

    Parameters
    ----------
    m : RelationModel
        The relation model.
    max_sets : int
        Largest number of MSO sets to enumerate.

    Returns
    -------
    list of frozenset of int
        The MSO sets as relation positions, in the order found.

    Raises
    ------
    StructuralError
        If there are more than ``max_sets`` MSO sets.

    References
    ----------
    .. [1] Krysander, Aslund, Nyberg, *IEEE Trans. SMC-A* 38(1) (2008) 197-206.
    """
    start, _ = mplus(incidence(m, range(len(m.relations))))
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
            child, _ = mplus(incidence(m, s - {ri}))
            done |= s - child
            if child and child not in seen:
                stack.append(child)
    return found
