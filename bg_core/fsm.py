"""Fault signature matrices: which residuals each fault candidate moves.

Rows are fault candidates: the parameters that appear in the model's relations, the
known inputs (sources and modulating signals), and the sensors.  Columns are residuals.
``S[i, j] = 1`` iff candidate ``i`` belongs to a relation used to derive ARR ``j``
(structural signature; a two-port modulus counts in every ARR that used either of its
laws).  ``Mb`` (monitorability, or detectability) is 1 iff the row has a 1; ``Ib``
(isolability, single fault) is 1 iff ``Mb`` is 1 and the row differs from every other
row.  The component-level matrix groups parameters by their ``component`` tag.

References
----------
.. [1] B. Ould Bouamama, A. K. Samantaray, K. Medjaher, M. Staroswiecki,
   G. Dauphin-Tanguy, "Model builder using functional and bond graph tools for FDI design",
   *Control Engineering Practice* 13 (2005) 875-891.
.. [2] A. K. Samantaray, B. Ould Bouamama, *Model-based Process Supervision: A Bond Graph
   Approach*, Springer 2008, ch. 5 (fault signature matrix, Mb, Ib, coherence vector).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

import numpy as np

from bg_core.arr import ARRSet
from bg_core.exceptions import StructuralError
from bg_core.fileio import readonly

__all__ = [
    "FaultSignatureMatrix",
    "fault_signature_matrix",
    "fault_components",
    "plot_fsm",
]


def _ro(a: np.ndarray) -> np.ndarray:
    return readonly(np.ascontiguousarray(a), copy=False)


@dataclass(frozen=True, eq=False)
class FaultSignatureMatrix:
    """A fault signature matrix with its Mb and Ib columns.

    Build it with :func:`fault_signature_matrix`.

    Parameters
    ----------
    model : str
        Model name.
    faults : tuple of str
        Row names (fault candidates, or components at component level).
    residuals : tuple of str
        Column names (ARR names).
    matrix : numpy.ndarray
        Boolean ``(faults, residuals)`` signature matrix (read-only).
    kinds : tuple of str
        Kind of each row: ``parameter``, ``input``, ``sensor`` or ``component``.
    components : tuple of str
        The component of each row (itself at component level).
    level : str
        ``"fault"`` or ``"component"``.
    members : mapping of str to tuple of str
        At component level, the fault candidates of each component; at fault level,
        each fault to itself.
    mb, ib : numpy.ndarray
        Detectability and isolability of each row (booleans, read-only).
    """

    model: str
    faults: tuple[str, ...]
    residuals: tuple[str, ...]
    matrix: np.ndarray
    kinds: tuple[str, ...]
    components: tuple[str, ...]
    level: str
    members: Mapping[str, tuple[str, ...]]
    mb: np.ndarray
    ib: np.ndarray

    def row(self, fault: str) -> tuple[int, ...]:
        """The signature of one row.

        Parameters
        ----------
        fault : str
            Row name.

        Returns
        -------
        tuple of int
            0/1 per residual.

        Raises
        ------
        KeyError
            If there is no such row.
        """
        if fault not in self.faults:
            raise KeyError(f"no fault {fault!r} in the signature matrix of {self.model!r}")
        return tuple(int(x) for x in self.matrix[self.faults.index(fault)])

    def detectable(self) -> tuple[str, ...]:
        """Rows with Mb = 1.

        Returns
        -------
        tuple of str
            Detectable faults (or components).
        """
        return tuple(f for f, m in zip(self.faults, self.mb, strict=True) if m)

    def isolable(self) -> tuple[str, ...]:
        """Rows with Ib = 1.

        Returns
        -------
        tuple of str
            Isolable faults (or components).
        """
        return tuple(f for f, m in zip(self.faults, self.ib, strict=True) if m)

    def classes(self) -> tuple[tuple[str, ...], ...]:
        """Groups of rows with identical signatures (detectable rows only).

        Returns
        -------
        tuple of tuple of str
            The signature classes, in row order; each isolable row is a class of one.
        """
        groups: dict[bytes, list[str]] = {}
        for i, f in enumerate(self.faults):
            if self.mb[i]:
                groups.setdefault(self.matrix[i].tobytes(), []).append(f)
        return tuple(tuple(g) for g in groups.values())

    def isolability_matrix(self) -> np.ndarray:
        """Structural single-fault isolability matrix (Fault Diagnosis Toolbox convention).

        Returns
        -------
        numpy.ndarray
            ``im[i, j] = 1`` if fault ``i`` cannot be isolated from fault ``j`` (no residual
            is sensitive to ``i`` and not to ``j``), 0 otherwise.
        """
        s = self.matrix.astype(bool)
        n = len(self.faults)
        im = np.ones((n, n), dtype=np.int64)
        for r in range(s.shape[1]):
            col = s[:, r]
            im[np.ix_(col, ~col)] = 0
        return im

    def isolable_pairs(self) -> tuple[tuple[str, str], ...]:
        """Pairs of rows that some residual tells apart, in both directions.

        Returns
        -------
        tuple of (str, str)
            Pairs ``(a, b)`` with ``a`` before ``b`` in row order whose signatures differ
            and are both detectable.
        """
        out = []
        for i, a in enumerate(self.faults):
            for j in range(i + 1, len(self.faults)):
                if self.mb[i] and self.mb[j] and not np.array_equal(self.matrix[i],
                                                                    self.matrix[j]):
                    out.append((a, self.faults[j]))
        return tuple(out)

    def by_component(self) -> FaultSignatureMatrix:
        """The component-level matrix (rows OR-ed within each component).

        Returns
        -------
        FaultSignatureMatrix
            ``level="component"``; rows in order of first appearance.
        """
        if self.level == "component":
            return self
        positions: dict[str, list[int]] = {}  # component -> its rows, first seen first
        for i, c in enumerate(self.components):
            positions.setdefault(c, []).append(i)
        order = list(positions)
        rows = []
        members = {}
        for c in order:
            idx = positions[c]
            rows.append(self.matrix[idx].any(axis=0))
            members[c] = tuple(self.faults[i] for i in idx)
        mat = np.array(rows, dtype=bool).reshape(len(order), len(self.residuals))
        return _make(self.model, tuple(order), self.residuals, mat,
                     tuple("component" for _ in order), tuple(order), "component", members)

    def to_dict(self) -> dict[str, Any]:
        """The JSON document of ``prognosis fsm --format json``.

        Returns
        -------
        dict
            ``residuals``, ``faults``, ``signature`` (row per fault), ``Mb``, ``Ib``,
            plus ``level`` and ``components``.
        """
        return {
            "model": self.model, "level": self.level,
            "residuals": list(self.residuals), "faults": list(self.faults),
            "signature": {f: [int(x) for x in self.matrix[i]]
                          for i, f in enumerate(self.faults)},
            "Mb": {f: int(self.mb[i]) for i, f in enumerate(self.faults)},
            "Ib": {f: int(self.ib[i]) for i, f in enumerate(self.faults)},
            "components": {f: self.components[i] for i, f in enumerate(self.faults)},
        }

    def to_frame(self) -> Any:
        """The matrix as a pandas DataFrame: one row per fault, residual columns, Mb, Ib.

        Returns
        -------
        pandas.DataFrame
            Index named ``fault`` (or ``component``); integer 0/1 columns, plus ``kind``
            and ``component``.
        """
        import pandas as pd

        df = pd.DataFrame(self.matrix.astype(int), index=list(self.faults),
                          columns=list(self.residuals))
        df["Mb"] = self.mb.astype(int)
        df["Ib"] = self.ib.astype(int)
        df["kind"] = list(self.kinds)
        df["component"] = list(self.components)
        df.index.name = "fault" if self.level == "fault" else "component"
        df.attrs["model"] = self.model
        return df


def _make(model: str, faults: tuple[str, ...], residuals: tuple[str, ...], mat: np.ndarray,
          kinds: tuple[str, ...], comps: tuple[str, ...], level: str,
          members: Mapping[str, tuple[str, ...]]) -> FaultSignatureMatrix:
    mat = mat.astype(bool).reshape(len(faults), len(residuals))
    mb: np.ndarray = np.asarray(mat.any(axis=1), dtype=bool)
    # a detectable fault is isolable when no other row has its signature: count the
    # rows of each signature once instead of comparing every row with every other
    keys = [np.packbits(r).tobytes() for r in mat]
    count: dict[bytes, int] = {}
    for k in keys:
        count[k] = count.get(k, 0) + 1
    ib = np.array([bool(mb[i]) and count[keys[i]] == 1 for i in range(len(faults))],
                  dtype=bool)
    return FaultSignatureMatrix(model, faults, residuals, _ro(mat), kinds, comps, level,
                                MappingProxyType(dict(members)), _ro(mb), _ro(ib))


def fault_components(arrs: ARRSet) -> dict[str, str]:
    """The component of every fault candidate of an ARR set's model.

    A parameter belongs to its ``component`` tag (or is its own component when
    untagged); a known input to the component of the parameters in its expression when
    they agree (``input:<name>`` otherwise); a sensor to ``sensor:<name>``.

    Parameters
    ----------
    arrs : ARRSet
        The ARRs (their model gives the tags).

    Returns
    -------
    dict
        Fault name to component.
    """
    dbg = arrs.dbg
    bg = dbg.bg
    out: dict[str, str] = {}
    for p in dbg.parameters:
        tag = bg.parameters[p].component
        out[p] = tag if tag else p
    for u in dbg.known_inputs:
        tags = {c for s in bg.inputs[u].expr.free_symbols if s.name in bg.parameters
                for c in (bg.parameters[s.name].component,) if c}
        out[u] = tags.pop() if len(tags) == 1 else f"input:{u}"
    for s in dbg.sensors:
        out[s.name] = f"sensor:{s.name}"
    return out


def fault_signature_matrix(
    arrs: ARRSet,
    *,
    faults: Sequence[str] | None = None,
    by: str = "fault",
    signature: str = "analytical",
) -> FaultSignatureMatrix:
    """The fault signature matrix of a set of ARRs.

    Parameters
    ----------
    arrs : ARRSet
        Base or extended ARRs (:func:`~bg_core.arr.derive_arrs`,
        :func:`~bg_core.arr.extended_arrs`).
    faults : sequence of str, optional
        Rows to keep, in this order (default: every fault candidate: parameters in the
        relations, then known inputs, then sensors, in model order).
    by : str
        ``"fault"`` (default) or ``"component"``.
    signature : str
        ``"analytical"`` (default): a fault marks an ARR when it appears in the ARR after
        elimination (Samantaray & Ould Bouamama, *Model-based Process Supervision*,
        2008).  ``"structural"``: when it belongs to a relation used to derive it (the
        view of structural analysis; equal unless a parameter cancels out).

    Returns
    -------
    FaultSignatureMatrix
        The matrix with Mb and Ib.

    Raises
    ------
    StructuralError
        If ``faults`` names something that is not a fault candidate, or ``by`` is not
        ``"fault"`` or ``"component"``.

    References
    ----------
    .. [1] Ould Bouamama et al., *Control Engineering Practice* 13 (2005) 875-891.

    Examples
    --------
    >>> from bg_core.examples import load_example
    >>> from bg_core.arr import derive_arrs
    >>> fsm = fault_signature_matrix(derive_arrs(load_example("two_tank")))
    >>> fsm.row("R12"), fsm.classes()
    ((1, 1), (('C1', 'Qp'), ('C2', 'R2'), ('R12', 'p1', 'p2')))
    """
    if by not in ("fault", "component"):
        raise StructuralError(f"by must be 'fault' or 'component', found {by!r}")
    if signature not in ("analytical", "structural"):
        raise StructuralError(
            f"signature must be 'analytical' or 'structural', found {signature!r}")
    dbg = arrs.dbg
    comps = fault_components(arrs)
    kind_of = {**{p: "parameter" for p in dbg.parameters},
               **{u: "input" for u in dbg.known_inputs},
               **{s.name: "sensor" for s in dbg.sensors}}
    present = set(dbg.fault_relations())
    all_rows = [f for f in (*dbg.parameters, *dbg.known_inputs, *(s.name for s in dbg.sensors))
                if f in present]
    if faults is None:
        rows = all_rows
    else:
        bad = [f for f in faults if f not in kind_of]
        if bad:
            raise StructuralError(
                f"{bad[0]!r} is not a fault candidate of {dbg.name!r} (candidates: "
                f"{', '.join(all_rows)})")
        rows = list(faults)
    cols = arrs.names
    mat = np.zeros((len(rows), len(cols)), dtype=bool)
    row_of: dict[str, list[int]] = {}
    for i, f in enumerate(rows):
        row_of.setdefault(f, []).append(i)
    for j, a in enumerate(arrs):
        for f in set(a.faults if signature == "analytical" else a.structural_faults):
            for i in row_of.get(f, ()):
                mat[i, j] = True
    fsm = _make(dbg.name, tuple(rows), tuple(cols), mat, tuple(kind_of[f] for f in rows),
                tuple(comps[f] for f in rows), "fault", {f: (f,) for f in rows})
    return fsm.by_component() if by == "component" else fsm


def plot_fsm(fsm: FaultSignatureMatrix, path: str | os.PathLike[str], *,
             title: str | None = None) -> None:
    """Draw the signature matrix as a heat map, with Mb and Ib columns.

    Parameters
    ----------
    fsm : FaultSignatureMatrix
        The matrix.
    path : str or path-like
        Figure file (``.png``, ``.svg``, ``.pdf``).
    title : str, optional
        Figure title (default: model name and level).

    Raises
    ------
    ImportError
        If matplotlib is not installed.
    """
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.colors import ListedColormap
        from matplotlib.figure import Figure
    except ImportError as err:  # pragma: no cover
        raise ImportError("plot_fsm needs matplotlib (pip install matplotlib)") from err
    nf, nr = len(fsm.faults), len(fsm.residuals)
    data = np.zeros((nf, nr + 2))
    data[:, :nr] = fsm.matrix
    data[:, nr] = np.where(fsm.mb, 2, 0)
    data[:, nr + 1] = np.where(fsm.ib, 3, 0)
    fig = Figure(figsize=(max(4.0, 0.55 * (nr + 2) + 2.5), max(3.0, 0.32 * nf + 1.5)))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    cmap = ListedColormap(["#f4f4f4", "#2b6cb0", "#2f855a", "#c05621"])
    ax.imshow(data, cmap=cmap, vmin=0, vmax=3, aspect="auto", interpolation="nearest")
    ax.set_xticks(range(nr + 2))
    ax.set_xticklabels([*fsm.residuals, "Mb", "Ib"], rotation=60, ha="right", fontsize=8)
    ax.set_yticks(range(nf))
    ax.set_yticklabels(list(fsm.faults), fontsize=8)
    ax.axvline(nr - 0.5, color="black", linewidth=1.0)
    ax.set_xticks(np.arange(-0.5, nr + 2, 1), minor=True)
    ax.set_yticks(np.arange(-0.5, nf, 1), minor=True)
    ax.grid(which="minor", color="white", linewidth=0.8)
    ax.tick_params(which="minor", length=0)
    ax.set_title(title or f"Fault signature matrix of {fsm.model!r} ({fsm.level} level)",
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(os.fspath(path), dpi=120)


