"""The literature and benchmark models shipped in ``data/models``, shared by tests and docs."""

from __future__ import annotations

from bg_core.graph import BondGraph
from bg_core.io import MODEL_DIR, load_model, loads_model
from bg_core.resources import shipped_models

__all__ = ["EXAMPLES", "load_example", "example_path", "rlc_ladder", "rlc_ladder_toml"]

#: Shipped example models, by name, with the case they stand for.
EXAMPLES = {
    "dc_motor": "Separately excited DC motor (Isermann 2011, sec. 6.1)",
    "two_tank": "Two-tank system (Ould Bouamama et al., ICBGM'03, 2003)",
    "series_rlc": "Series RLC circuit (Karnopp, Margolis, Rosenberg 2012, sec. 5.2)",
    "two_inertias": "Two rigidly coupled inertias, derivative causality (Borutzky 2010, sec. 4.3)",
    "parallel_resistors": "Source on parallel resistors, no state (textbook SCAP case)",
    "series_resistors": "Series resistors, algebraic loop (SCAP step 3)",
    "three_tank": ("Three tanks in series (Frisk et al. 2012, the Fault Diagnosis Toolbox's "
                   "example); derive its ARRs with unknown_inputs=['q0']"),
}


def example_path(name: str) -> str:
    """Path of a shipped model file.

    Parameters
    ----------
    name : str
        Model name (a key of :data:`EXAMPLES`, or any file stem in the data folder's
        ``models``).

    Returns
    -------
    str
        The file path.

    Raises
    ------
    KeyError
        If no such model is shipped.

    Examples
    --------
    >>> example_path("series_rlc").endswith("series_rlc.toml")
    True
    """
    if name not in shipped_models():
        raise KeyError(f"no shipped model {name!r} in {MODEL_DIR} "
                       f"(have: {', '.join(shipped_models()) or 'none'})")
    return str(MODEL_DIR / f"{name}.toml")


def load_example(name: str) -> BondGraph:
    """Load a shipped model by name.

    Parameters
    ----------
    name : str
        Model name, e.g. ``"dc_motor"``.

    Returns
    -------
    BondGraph
        The validated model.

    Raises
    ------
    KeyError
        If no such model is shipped.

    Examples
    --------
    >>> load_example("dc_motor").name
    'dc_motor'
    >>> tanks = load_example("three_tank")
    >>> sorted(tanks.sensors), list(tanks.inputs)
    (['y1', 'y2', 'y3'], ['q0'])
    >>> from bg_core.arr import derive_arrs
    >>> [a.source for a in derive_arrs(tanks, unknown_inputs=["q0"])]
    ['T2', 'T3']
    """
    return load_model(example_path(name))


def rlc_ladder_toml(n: int) -> str:
    """The model text of an RLC ladder of ``n`` cells (2n states).

    Each cell is a series resistor and inductor on a 1-junction followed by a shunt
    capacitor on a 0-junction; a voltage step drives the first cell and a resistor
    loads the last.

    Parameters
    ----------
    n : int
        Number of cells (at least 1).

    Returns
    -------
    str
        TOML text in the modelling language.

    Raises
    ------
    ValueError
        If ``n < 1``.
    """
    if n < 1:
        raise ValueError(f"rlc_ladder: n must be at least 1, found {n}")
    bonds = []
    elements = ['E = { type = "Se", effort = "E" }']
    prev = "E"
    for k in range(1, n + 1):
        s, p = f"s{k}", f"p{k}"
        bonds += [f'"{prev} -> {s}"', f'"{s} -> R{k}"', f'"{s} -> L{k}"', f'"{s} -> {p}"',
                  f'"{p} -> C{k}"']
        elements += [f'{s} = {{ type = "1" }}', f'{p} = {{ type = "0" }}',
                     f'R{k} = {{ type = "R", r = "R" }}', f'L{k} = {{ type = "I", i = "L" }}',
                     f'C{k} = {{ type = "C", c = "C" }}']
        prev = p
    bonds.append(f'"{prev} -> RL"')
    elements.append('RL = { type = "R", r = "RL" }')
    return "\n".join([
        "bonds = [" + ", ".join(bonds) + "]",
        "[model]", f'name = "rlc_ladder_{n}"',
        "[parameters]",
        'R = { value = 0.1, unit = "ohm" }', 'L = { value = 1e-3, unit = "H" }',
        'C = { value = 1e-3, unit = "F" }', 'RL = { value = 10.0, unit = "ohm" }',
        "[inputs]", 'E = { expr = "1", unit = "V" }',
        "[elements]", *elements,
        "[outputs]", 'v_out = { type = "De", at = "RL", unit = "V" }',
    ])


def rlc_ladder(n: int) -> BondGraph:
    """An RLC ladder of ``n`` cells, 2n states (for benchmarks).

    Parameters
    ----------
    n : int
        Number of cells.

    Returns
    -------
    BondGraph
        The validated model.

    Examples
    --------
    >>> bg = rlc_ladder(3)
    >>> len(bg.elements)   # a source, five elements per cell, the load
    17
    """
    return loads_model(rlc_ladder_toml(n), name=f"rlc_ladder_{n}")
