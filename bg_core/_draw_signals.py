"""Plots of simulated signals: one panel per unit, capsules kept together, styled lines.

The axis of each panel is labelled with the quantity its unit names and the unit in
print form (``m/s^2`` as ``m/s²``); the signals of one capsule share a panel where they
fit, with a line style per capsule.  Re-exported by :mod:`bg_core.draw`.
"""

from __future__ import annotations

import os
import re
from collections.abc import Mapping, Sequence
from typing import Any

from bg_core._draw_canvas import new_figure, save_figure
from bg_core._draw_geometry import group_of, local
from bg_core.exceptions import DataError

__all__ = ["plot_signals"]

#: Quantity named by a unit, for axis labels.
_QUANTITY = {
    "A": "current", "mA": "current", "kA": "current",
    "V": "voltage", "kV": "voltage", "mV": "voltage",
    "rad/s": "angular speed", "rpm": "speed", "1/min": "speed", "m/s": "speed",
    "km/h": "speed", "N*m": "torque", "kN*m": "torque", "N": "force", "kN": "force",
    "Pa": "pressure", "kPa": "pressure", "bar": "pressure", "m^3": "volume",
    "m^3/s": "volume flow", "kg/s": "mass flow", "Wb": "flux linkage", "V*s": "flux linkage",
    "N*m*s": "angular momentum", "kg*m/s": "momentum", "N*s": "momentum", "W": "power",
    "kW": "power", "MW": "power", "J": "energy", "kJ": "energy", "K": "temperature",
    "degC": "temperature", "m": "position", "rad": "angle", "C": "charge", "A*s": "charge",
    "s": "time", "Hz": "frequency", "ohm": "resistance", "m/s^2": "acceleration",
}
_SUPERSCRIPT = str.maketrans("0123456789-", "⁰¹²³⁴⁵⁶⁷⁸⁹⁻")


_STYLES = ("-", (0, (5, 2)), (0, (1.5, 1.5)), (0, (6, 2, 1.5, 2)))


def _pack(cols: list[str], cap: int) -> list[list[str]]:
    """Split one unit's signals into panels of at most ``cap``, keeping capsules together."""
    if len(cols) <= cap:
        return [cols]
    by: dict[str | None, list[str]] = {}
    for c in cols:
        by.setdefault(group_of(c), []).append(c)
    panels: list[list[str]] = []
    cur: list[str] = []
    for members in by.values():
        for i in range(0, len(members), cap):
            part = members[i:i + cap]
            if cur and len(cur) + len(part) > cap:
                panels.append(cur)
                cur = []
            cur = cur + part
    if cur:
        panels.append(cur)
    return panels


def _pretty_unit(unit: str) -> str:
    u = unit.replace("degC", "°C").replace("ohm", "Ω")
    u = re.sub(r"\^(-?\d+)", lambda m: m.group(1).translate(_SUPERSCRIPT), u)
    return u.replace("*", "·")


def _axis_label(unit: str) -> str:
    if not unit:
        return "value"
    return f"{_QUANTITY.get(unit.replace(' ', ''), 'signal')} [{_pretty_unit(unit)}]"


def plot_signals(
    result: Any,
    path: str | os.PathLike[str] | None = None,
    *,
    columns: Sequence[str] | None = None,
    title: str | None = None,
    max_lines: int = 6,
) -> Any:
    """Plot simulated signals in stacked panels, one panel per unit, on a shared time axis.

    Signals of the same unit share a panel (the three phase currents, the speeds in
    rad/s); each panel is labelled with its quantity and unit (``current [A]``), has a
    legend and a grid.  A panel holds at most ``max_lines`` signals; more of one unit are
    spread over several panels.

    Parameters
    ----------
    result : SimulationResult or pandas.DataFrame
        A simulation result, or a frame with a ``t`` column and units in
        ``attrs["units"]`` (as from ``SimulationResult.to_frame()``).
    path : str or path-like, optional
        File to write, ``.png``, ``.svg`` or ``.pdf``.
    columns : sequence of str, optional
        Signals to plot, in order.  By default the outputs (sensors) of a result, or its
        states if it has no outputs; every column but ``t`` of a frame.
    title : str, optional
        Figure title; the model name by default.
    max_lines : int
        Most signals in one panel.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (Agg canvas, not registered with pyplot).

    Raises
    ------
    DataError
        If a column is unknown, there is nothing to plot, the frame has no ``t`` column,
        or ``path`` has another suffix.

    Examples
    --------
    >>> from bg_core.causality import assign_causality
    >>> from bg_core.equations import derive_state_equations
    >>> from bg_core.examples import load_example
    >>> from bg_core.simulate import simulate
    >>> bg = load_example("dc_motor")
    >>> res = simulate(derive_state_equations(bg, assign_causality(bg)), 1.0)
    >>> fig = plot_signals(res)
    >>> [ax.get_ylabel() for ax in fig.axes]
    ['current [A]', 'angular speed [rad/s]']
    """
    if max_lines < 1:
        raise DataError(f"max_lines {max_lines}: expected at least 1")
    if hasattr(result, "to_frame") and hasattr(result, "states"):
        df = result.to_frame()
        default = list(result.outputs) or list(result.states)
        name = result.name
        status, message = int(result.status), str(result.message)
    else:
        df = result
        if "t" not in getattr(df, "columns", ()):
            raise DataError(f"signals: expected a SimulationResult or a DataFrame with a 't' "
                            f"column, found {type(result).__name__}")
        default = [c for c in df.columns if c != "t"]
        name = str(df.attrs.get("model", ""))
        status, message = int(df.attrs.get("status", 0)), str(df.attrs.get("message", ""))
    cols = list(columns) if columns is not None else default
    unknown = [c for c in cols if c not in df.columns or c == "t"]
    if unknown:
        have = ", ".join(c for c in df.columns if c != "t")
        raise DataError(f"signals of {name or 'the result'!r}: no signal {unknown[0]!r} "
                        f"(have: {have or 'none'})")
    if not cols:
        raise DataError(f"signals of {name or 'the result'!r}: nothing to plot "
                        "(no outputs and no states)")
    units: Mapping[str, str] = df.attrs.get("units", {}) or {}
    groups: dict[str, list[str]] = {}
    for c in cols:
        groups.setdefault(str(units.get(c) or ""), []).append(c)
    panels = [(u, chunk) for u, cs in groups.items() for chunk in _pack(cs, max_lines)]

    import matplotlib

    t = df["t"].to_numpy()
    with matplotlib.rc_context({"font.size": 9.5, "axes.titlesize": 10,
                                "axes.labelsize": 9.5, "legend.fontsize": 8.5,
                                "axes.spines.top": False, "axes.spines.right": False}):
        fig = new_figure(7.5, 0.9 + 1.85 * len(panels))
        fig.set_layout_engine("constrained")
        axes = fig.subplots(len(panels), 1, sharex=True, squeeze=False)[:, 0]
        colours = [f"C{k}" for k in range(10)]  # the tab10 cycle
        for ax, (unit, cs) in zip(axes, panels, strict=True):
            prefixes = list(dict.fromkeys(group_of(c) for c in cs))
            locals_ = list(dict.fromkeys(local(c) for c in cs))
            styled = len(prefixes) > 1 and len(locals_) < len(cs)  # repeated capsules
            for k, c in enumerate(cs):
                if styled:
                    colour = colours[locals_.index(local(c)) % len(colours)]
                    style = _STYLES[prefixes.index(group_of(c)) % len(_STYLES)]
                else:
                    colour, style = colours[k % len(colours)], "-"
                ax.plot(t, df[c].to_numpy(), label=c, linewidth=1.4, color=colour,
                        linestyle=style)
            ax.set_ylabel(_axis_label(unit))
            ax.grid(True, which="major", alpha=0.35, linewidth=0.6)
            ax.legend(loc="center left", bbox_to_anchor=(1.01, 0.5), frameon=False,
                      handlelength=1.6)
            ax.margins(x=0)
        t_unit = str(units.get("t") or "s")
        axes[-1].set_xlabel(f"time [{_pretty_unit(t_unit)}]")
        head = title if title is not None else name
        if status < 0:
            stop = f" at t = {t[-1]:.4g} s" if len(t) else ""
            head = f"{head}: solver stopped{stop} ({message})" if head else message
        if head:
            fig.suptitle(head, fontweight="bold", x=0.02, ha="left")
        if path is not None:
            save_figure(fig, path, ("png", "svg", "pdf"))
    return fig

