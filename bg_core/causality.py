"""Causality assignment by the Sequential Causality Assignment Procedure (SCAP).

References
----------
.. [1] D. C. Karnopp, D. L. Margolis, R. C. Rosenberg, *System Dynamics: Modeling,
   Simulation and Control of Mechatronic Systems*, 5th ed., Wiley, 2012, ch. 5.
.. [2] W. Borutzky, *Bond Graph Methodology*, Springer, 2010, sec. 2.7.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

from bg_core.exceptions import CausalityConflictError
from bg_core.graph import Bond, BondGraph
from bg_core.types import (
    FIELD_KINDS,
    Causality,
    ElementKind,
    Preference,
    StorageForm,
)

__all__ = ["CausalAssignment", "assign_causality", "effort_giver"]

_EFFORT_SOURCES = (ElementKind.SE, ElementKind.MSE)
_FLOW_SOURCES = (ElementKind.SF, ElementKind.MSF)


@dataclass(frozen=True, slots=True)
class CausalAssignment:
    """The result of SCAP.

    Parameters
    ----------
    causality : mapping of str to Causality
        Bond name to stroke position.
    storage : mapping of str to StorageForm
        Form of every storage element and field.
    preference : Preference
        The storage preference the assignment was made with.
    derivative : tuple of str
        Storage elements whose form is not the preferred one (with integral preference:
        the dependent storage elements, in derivative causality).
    arbitrary : tuple of str
        Resistors and bonds whose causality SCAP had to choose (steps 3 and 4): the
        places where algebraic loops can arise.
    """

    causality: Mapping[str, Causality]
    storage: Mapping[str, StorageForm]
    preference: Preference
    derivative: tuple[str, ...]
    arbitrary: tuple[str, ...]

    def __hash__(self) -> int:  # noqa: D105
        return hash((tuple(self.causality.items()), tuple(self.storage.items()),
                     self.preference, self.derivative, self.arbitrary))

    def __eq__(self, other: object) -> bool:  # noqa: D105
        if not isinstance(other, CausalAssignment):
            return NotImplemented
        return (dict(self.causality) == dict(other.causality)
                and dict(self.storage) == dict(other.storage)
                and self.preference == other.preference
                and self.derivative == other.derivative and self.arbitrary == other.arbitrary)

    def gives_effort(self, bond: Bond, element: str) -> bool:
        """Whether ``element`` imposes the effort on ``bond``.

        Parameters
        ----------
        bond : Bond
            A bond of the model.
        element : str
            One of its two elements.

        Returns
        -------
        bool
            True if the element at that end computes the bond's effort.
        """
        return effort_giver(bond, self.causality[bond.name]) == element

    @property
    def states_count(self) -> int:
        """Number of storage elements in integral causality (fields count once)."""
        return sum(1 for f in self.storage.values() if f is StorageForm.INTEGRAL)


def effort_giver(bond: Bond, causality: Causality) -> str:
    """The element that imposes the effort on a bond.

    Parameters
    ----------
    bond : Bond
        The bond.
    causality : Causality
        Its stroke position.

    Returns
    -------
    str
        Tail element for ``Causality.HEAD`` (stroke at the head), head element otherwise.
    """
    return bond.tail.element if causality is Causality.HEAD else bond.head.element


class _Scap:
    def __init__(self, bg: BondGraph, preference: Preference) -> None:
        self.bg = bg
        self.pref = preference
        self.giver: dict[str, str] = {}
        self.bonds = {b.name: b for b in bg.bonds}
        self.of = {name: bg.bonds_of(name) for name in bg.elements}
        self.kind = {name: el.kind for name, el in bg.elements.items()}
        self.queue: deque[str] = deque()
        self.step = "sources"

    # -- primitive ----------------------------------------------------------------
    def set(self, bond: Bond, giver: str, why: str) -> None:
        cur = self.giver.get(bond.name)
        if cur is None:
            self.giver[bond.name] = giver
            self.queue.append(bond.tail.element)
            self.queue.append(bond.head.element)
        elif cur != giver:
            raise CausalityConflictError(
                f"causal conflict on bond {bond.name!r} ({bond.tail} -> {bond.head}): "
                f"{why} requires {giver!r} to impose the effort, but {cur!r} already does"
                f" (during SCAP step '{self.step}')",
                bonds=(bond.name,), elements=(bond.tail.element, bond.head.element),
            )

    def propagate(self) -> None:
        while self.queue:
            self._apply(self.queue.popleft())

    def _apply(self, name: str) -> None:
        k = self.kind[name]
        bonds = self.of[name]
        g = self.giver
        if k is ElementKind.ZERO:
            into = [b for b in bonds if b.name in g and g[b.name] != name]
            if len(into) > 1:
                raise CausalityConflictError(
                    f"causal conflict at 0-junction {name!r}: bonds "
                    f"{', '.join(repr(b.name) for b in into)} both impose the effort "
                    f"(from {', '.join(repr(b.other(name)) for b in into)}); "
                    "a 0-junction takes its effort from exactly one bond",
                    bonds=[b.name for b in into], elements=[name, *[b.other(name) for b in into]],
                )
            free = [b for b in bonds if b.name not in g]
            if into:
                for b in free:
                    self.set(b, name, f"0-junction {name!r} (effort set by {into[0].name!r})")
            elif len(free) == 1:
                b = free[0]
                self.set(b, b.other(name), f"0-junction {name!r} (its last free bond)")
            elif not free:
                raise CausalityConflictError(
                    f"causal conflict at 0-junction {name!r}: no bond imposes its effort "
                    f"(bonds {', '.join(b.name for b in bonds)} all take effort from it)",
                    bonds=[b.name for b in bonds], elements=[name],
                )
        elif k is ElementKind.ONE:
            out = [b for b in bonds if g.get(b.name) == name]
            if len(out) > 1:
                raise CausalityConflictError(
                    f"causal conflict at 1-junction {name!r}: bonds "
                    f"{', '.join(repr(b.name) for b in out)} both impose the flow "
                    f"(from {', '.join(repr(b.other(name)) for b in out)}); "
                    "a 1-junction takes its flow from exactly one bond",
                    bonds=[b.name for b in out], elements=[name, *[b.other(name) for b in out]],
                )
            free = [b for b in bonds if b.name not in g]
            if out:
                for b in free:
                    self.set(b, b.other(name), f"1-junction {name!r} (flow set by {out[0].name!r})")
            elif len(free) == 1:
                self.set(free[0], name, f"1-junction {name!r} (its last free bond)")
            elif not free:
                raise CausalityConflictError(
                    f"causal conflict at 1-junction {name!r}: no bond imposes its flow",
                    bonds=[b.name for b in bonds], elements=[name],
                )
        elif k in (ElementKind.TF, ElementKind.MTF, ElementKind.GY, ElementKind.MGY):
            b1, b2 = bonds
            gyr = k in (ElementKind.GY, ElementKind.MGY)
            for a, c in ((b1, b2), (b2, b1)):
                if a.name in g and c.name not in g:
                    gives_a = g[a.name] == name
                    gives_c = gives_a if gyr else not gives_a
                    self.set(c, name if gives_c else c.other(name),
                             f"{k.value} {name!r} ({'inverts' if gyr else 'passes'} causality)")
            if b1.name in g and b2.name in g:
                ga, gc = g[b1.name] == name, g[b2.name] == name
                if (ga == gc) != gyr:
                    raise CausalityConflictError(
                        f"causal conflict at {k.value} {name!r}: bonds {b1.name!r} and "
                        f"{b2.name!r} {'must both or neither' if gyr else 'must not both'}"
                        " take their effort from it",
                        bonds=(b1.name, b2.name), elements=(name,),
                    )
        elif k in _EFFORT_SOURCES or k in _FLOW_SOURCES:
            (b,) = bonds
            want = name if k in _EFFORT_SOURCES else b.other(name)
            if b.name in g and g[b.name] != want:
                raise CausalityConflictError(
                    f"causal conflict on bond {b.name!r}: {k.value} {name!r} must impose the "
                    f"{'effort' if k in _EFFORT_SOURCES else 'flow'}, but "
                    f"{b.other(name)!r} already imposes it",
                    bonds=(b.name,), elements=(name, b.other(name)),
                )

    # -- steps --------------------------------------------------------------------
    def storage_giver(self, name: str, bond: Bond, form: StorageForm) -> str:
        k = self.kind[name]
        integral = form is StorageForm.INTEGRAL
        gives = {ElementKind.C: integral, ElementKind.I: not integral,
                 ElementKind.CF: integral, ElementKind.IF: not integral}[k]
        return name if gives else bond.other(name)

    def run(self) -> CausalAssignment:
        bg = self.bg
        els = bg.elements
        arbitrary: list[str] = []
        self.step = "sources"
        # Fixed causalities first, all of them, so that two sources fighting over one
        # junction are reported by that junction's rule, naming both bonds.
        for name, el in els.items():
            if el.kind in _EFFORT_SOURCES or el.kind in _FLOW_SOURCES:
                (b,) = self.of[name]
                want = name if el.kind in _EFFORT_SOURCES else b.other(name)
                self.set(b, want, f"{el.kind.value} {name!r}")
        self.propagate()
        self.step = "storage"
        pref_form = (StorageForm.INTEGRAL if self.pref is Preference.INTEGRAL
                     else StorageForm.DERIVATIVE)
        for name, el in els.items():
            if el.kind in (ElementKind.C, ElementKind.I) or el.kind in FIELD_KINDS:
                for b in self.of[name]:
                    if b.name not in self.giver:
                        self.set(b, self.storage_giver(name, b, pref_form),
                                 f"preferred causality of {el.kind.value} {name!r}")
                self.propagate()
        self.step = "resistors"
        for name, el in els.items():
            if el.kind is ElementKind.R:
                (b,) = self.of[name]
                if b.name not in self.giver:
                    conductance = el.law is not None and el.law.output == "f"
                    self.set(b, b.other(name) if conductance else name,
                             f"chosen causality of R {name!r}")
                    arbitrary.append(name)
                    self.propagate()
        self.step = "junction bonds"
        for b in bg.bonds:
            if b.name not in self.giver:
                self.set(b, b.tail.element, f"chosen causality of bond {b.name!r}")
                arbitrary.append(b.name)
                self.propagate()
        # Final check of every junction/two-port rule (propagation is complete).
        for name in els:
            self._apply(name)
        storage: dict[str, StorageForm] = {}
        derivative: list[str] = []
        for name, el in els.items():
            if el.kind in (ElementKind.C, ElementKind.I) or el.kind in FIELD_KINDS:
                forms = set()
                for b in self.of[name]:
                    gives = self.giver[b.name] == name
                    integral = gives if el.kind in (ElementKind.C, ElementKind.CF) else not gives
                    forms.add(StorageForm.INTEGRAL if integral else StorageForm.DERIVATIVE)
                if len(forms) > 1:
                    raise CausalityConflictError(
                        f"field {name!r}: its ports ended in mixed integral and derivative "
                        "causality, which is not supported; split the field",
                        bonds=[b.name for b in self.of[name]], elements=(name,),
                    )
                (form,) = forms
                storage[name] = form
                if form is not pref_form:
                    derivative.append(name)
        causality = {
            b.name: (Causality.HEAD if self.giver[b.name] == b.tail.element else Causality.TAIL)
            for b in bg.bonds
        }
        return CausalAssignment(
            MappingProxyType(causality), MappingProxyType(storage), self.pref,
            tuple(derivative), tuple(arbitrary),
        )


def assign_causality(
    bg: BondGraph, preference: Preference | str = Preference.INTEGRAL
) -> CausalAssignment:
    """Assign causality to every bond by SCAP.

    The steps are those of Karnopp and Rosenberg: (1) sources, each followed by
    propagation through junctions, transformers and gyrators; (2) storage elements in
    their preferred causality (integral for simulation, derivative for diagnosis),
    recording those forced into the other form; (3) resistors, whose need signals an
    algebraic loop; (4) remaining junction bonds.

    Parameters
    ----------
    bg : BondGraph
        A validated bond graph (see :meth:`BondGraph.validate`).
    preference : Preference or str
        ``"integral"`` (default) or ``"derivative"``.

    Returns
    -------
    CausalAssignment
        The causality of every bond and the form of every storage element.

    Raises
    ------
    CausalityConflictError
        If the sources (or fixed-causality laws) contradict each other, for example two
        effort sources on one 0-junction.  The error carries the bonds and elements.

    References
    ----------
    .. [1] Karnopp, Margolis, Rosenberg, *System Dynamics*, 5th ed., Wiley 2012, sec. 5.2.

    Examples
    --------
    >>> from bg_core.examples import load_example
    >>> ca = assign_causality(load_example("series_rlc"))
    >>> ca.states_count, ca.derivative
    (2, ())
    """
    pref = Preference(preference)
    bg.validate()
    return _Scap(bg, pref).run()
