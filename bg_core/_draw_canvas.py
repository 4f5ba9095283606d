"""Figure plumbing of the drawings: Agg figures, font metrics and atomic saving.

matplotlib is imported inside the functions only, on an Agg canvas and without pyplot,
so importing :mod:`bg_core.draw` never imports it and no global figure state is touched.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from bg_core.exceptions import DataError
from bg_core.fileio import atomic_write

__all__ = ["new_figure", "measure", "save_figure", "figure_dpi"]


def new_figure(width: float, height: float) -> Any:
    """A matplotlib figure on its own Agg canvas (not registered with pyplot).

    Parameters
    ----------
    width, height : float
        Size in inches.

    Returns
    -------
    matplotlib.figure.Figure
        The figure.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height))
    FigureCanvasAgg(fig)
    return fig


def measure(fig: Any) -> Callable[[str, float, str], tuple[float, float]]:
    """A function that measures label texts with the figure's renderer.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure (its renderer and dpi).

    Returns
    -------
    callable
        ``size(text, pt, weight="normal") -> (width, height)`` in inches; the height is
        at least that of ``"Ag:0"`` in that font, so labels of one font align.
    """
    from matplotlib.font_manager import FontProperties

    renderer = fig.canvas.get_renderer()
    dpi = fig.dpi
    cache: dict[tuple[str, float, str], tuple[float, float]] = {}
    ref: dict[tuple[float, str], float] = {}

    def size(text: str, pt: float, weight: str = "normal") -> tuple[float, float]:
        key = (text, pt, weight)
        if key not in cache:
            prop = FontProperties(size=pt, weight=weight)
            w, h, _ = renderer.get_text_width_height_descent(text, prop, ismath=False)
            if (pt, weight) not in ref:
                ref[(pt, weight)] = renderer.get_text_width_height_descent(
                    "Ag:0", prop, ismath=False)[1]
            cache[key] = (w / dpi, max(h, ref[(pt, weight)]) / dpi)
        return cache[key]

    return size


def save_figure(fig: Any, path: str | os.PathLike[str], kinds: Sequence[str]) -> Path:
    """Save a figure atomically in the format its file suffix names.

    SVG keeps text as text and PDF and SVG carry no date, so the same figure always gives
    the same file.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure.
    path : str or path-like
        The file to write.
    kinds : sequence of str
        The suffixes allowed (``"png"``, ``"svg"``, ``"pdf"``).

    Returns
    -------
    Path
        The file written.

    Raises
    ------
    DataError
        If the suffix of ``path`` is not one of ``kinds``.
    """
    import matplotlib

    out = Path(path)
    fmt = out.suffix.lower().lstrip(".")
    if fmt not in kinds:
        raise DataError(f"figure file {str(out)!r}: expected a "
                        f"{' or '.join('.' + k for k in kinds)} suffix, found {out.suffix!r}")
    meta = {"Date": None} if fmt in ("svg", "pdf") else {}
    with atomic_write(out, "wb") as fh, matplotlib.rc_context(
            {"svg.fonttype": "none", "svg.hashsalt": "bg-prognosis"}):
        fig.savefig(fh, format=fmt, metadata=meta, dpi=figure_dpi(fig))
    return out


def figure_dpi(fig: Any) -> float:
    """The resolution a figure is saved at: 72 to 150 dpi, lower for large figures.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure.

    Returns
    -------
    float
        Dots per inch.
    """
    w, h = fig.get_size_inches()
    return float(max(72.0, min(150.0, 9000.0 / max(w, h))))
