"""Rendering of a report's content: the item types and their HTML and Markdown forms.

Pure formatting: :mod:`prognosis.report` fills :class:`Section` objects with
:class:`Text`, :class:`KeyValues`, :class:`Table` and :class:`Figure` items, and
:func:`render_html` and :func:`render_markdown` turn them into ``index.html`` and
``README.md``.
"""

from __future__ import annotations

import html
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

__all__ = [
    "MAX_ROWS",
    "Text",
    "KeyValues",
    "Table",
    "Figure",
    "Section",
    "render_html",
    "render_markdown",
    "format_number",
    "plain_value",
    "shorten",
    "wrap_text",
    "error_line",
]

#: Rows of a table shown in the page; the CSV always holds all of them.
MAX_ROWS = 60


@dataclass(frozen=True)
class Text:
    """A paragraph."""

    text: str


@dataclass(frozen=True)
class KeyValues:
    """A list of (key, value) lines."""

    items: tuple[tuple[str, str], ...]


@dataclass(frozen=True)
class Table:
    """A table: shown in the page (``max_rows`` rows; 0: caption only), in full in the CSV."""

    frame: pd.DataFrame
    csv: str  # file name under tables/
    caption: str
    max_rows: int = MAX_ROWS
    shown: pd.DataFrame | None = None  # what the page shows, when not ``frame`` itself


@dataclass(frozen=True)
class Figure:
    """A figure ``figures/<file>`` with its caption."""

    file: str  # file name under figures/
    caption: str


@dataclass
class Section:
    """A titled section (level 2) or subsection (level 3) of report items."""

    anchor: str
    title: str
    items: list[Any] = field(default_factory=list)
    level: int = 2


_CSS = """
body { font-family: -apple-system, "Segoe UI", Helvetica, Arial, sans-serif; margin: 0;
       color: #1a202c; background: #fafafa; }
main { max-width: 1200px; margin: 0 auto; padding: 1.5em 2em 4em; background: white; }
h1 { font-size: 1.7em; border-bottom: 2px solid #2b6cb0; padding-bottom: 0.3em; }
h2 { font-size: 1.35em; margin-top: 2em; border-bottom: 1px solid #cbd5e0;
     padding-bottom: 0.2em; }
h3 { font-size: 1.1em; margin-top: 1.6em; }
nav { background: #edf2f7; padding: 0.6em 1em; border-radius: 4px; font-size: 0.92em; }
nav a { display: inline-block; margin: 0.1em 1.1em 0.1em 0; color: #2b6cb0;
        text-decoration: none; white-space: nowrap; }
figure { margin: 1em 0; }
figure img { max-width: 100%; height: auto; border: 1px solid #e2e8f0; }
figcaption, .caption { color: #4a5568; font-size: 0.9em; margin: 0.3em 0; }
table { border-collapse: collapse; font-size: 0.85em; margin: 0.4em 0 1em; }
th, td { border: 1px solid #e2e8f0; padding: 0.25em 0.6em; text-align: left;
         vertical-align: top; }
th { background: #edf2f7; }
tr:nth-child(even) td { background: #f7fafc; }
td { max-width: 40em; overflow-wrap: anywhere; }
td:first-child { white-space: nowrap; }
div.table { overflow-x: auto; max-width: 100%; }
dl.kv { display: grid; grid-template-columns: max-content auto; gap: 0.2em 1.2em; }
dl.kv dt { font-weight: 600; }
dl.kv dd { margin: 0; }
.more { font-size: 0.85em; color: #4a5568; }
"""


def render_html(heading: str, sections: Sequence[Section]) -> str:
    """The report page: a self-contained HTML document with a navigation bar.

    Parameters
    ----------
    heading : str
        Title.
    sections : sequence of Section
        The content.

    Returns
    -------
    str
        ``index.html``.

    Examples
    --------
    >>> "<h1>T</h1>" in render_html("T", [Section("a", "A", [Text("x")])])
    True
    """
    out = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>{html.escape(heading)}</title>",
        f"<style>{_CSS}</style></head><body><main>",
        f"<h1>{html.escape(heading)}</h1>",
        "<nav>"
        + "".join(
            f'<a href="#{s.anchor}">{html.escape(s.title)}</a> '
            for s in sections
            if s.level == 2
        )
        + "</nav>",
    ]
    for sec in sections:
        tag = f"h{sec.level}"
        out.append(f'<section id="{sec.anchor}"><{tag}>{html.escape(sec.title)}</{tag}>')
        for item in sec.items:
            out.append(_html_item(item))
        out.append("</section>")
    out.append("</main></body></html>")
    return "\n".join(out) + "\n"


def _html_item(item: Any) -> str:
    if isinstance(item, Text):
        return f"<p>{html.escape(item.text)}</p>"
    if isinstance(item, KeyValues):
        body = "".join(
            f"<dt>{html.escape(k)}</dt><dd>{html.escape(v)}</dd>" for k, v in item.items
        )
        return f'<dl class="kv">{body}</dl>'
    if isinstance(item, Figure):
        src = f"figures/{item.file}"
        return (
            f'<figure><a href="{html.escape(src)}"><img src="{html.escape(src)}" '
            f'alt="{html.escape(item.caption)}" loading="lazy"></a>'
            f"<figcaption>{html.escape(item.caption)}</figcaption></figure>"
        )
    if isinstance(item, Table):
        link = f'<a href="tables/{html.escape(item.csv)}">{html.escape(item.csv)}</a>'
        caption = f'<p class="caption"><strong>{html.escape(item.caption)}</strong> ({link})</p>'
        if item.max_rows == 0:
            return caption
        shown = _display(_shown(item).head(item.max_rows))
        table = shown.to_html(index=False, border=0, escape=True, na_rep="")
        more = ""
        if len(item.frame) > item.max_rows:
            more = (f'<p class="more">First {item.max_rows} of {len(item.frame)} rows; '
                    f"all in {link}.</p>")
        return f'{caption}<div class="table">{table}</div>{more}'
    raise TypeError(f"unknown report item {item!r}")  # pragma: no cover


def render_markdown(heading: str, sections: Sequence[Section]) -> str:
    """The report as Markdown (README.md of the report folder).

    Parameters
    ----------
    heading : str
        Title.
    sections : sequence of Section
        The content.

    Returns
    -------
    str
        The Markdown text.

    Examples
    --------
    >>> print(render_markdown("T", [Section("a", "A", [Text("x")])]))
    # T
    <BLANKLINE>
    [A](#a)
    <BLANKLINE>
    ## A <a id="a"></a>
    <BLANKLINE>
    x
    <BLANKLINE>
    """
    out = [f"# {heading}", ""]
    out.append(" | ".join(f"[{s.title}](#{s.anchor})" for s in sections if s.level == 2))
    out.append("")
    for sec in sections:
        out.append(f'{"#" * sec.level} {sec.title} <a id="{sec.anchor}"></a>')
        out.append("")
        for item in sec.items:
            out.extend(_markdown_item(item))
            out.append("")
    return "\n".join(out).rstrip() + "\n"


def _markdown_item(item: Any) -> list[str]:
    if isinstance(item, Text):
        return [_md_escape(item.text)]
    if isinstance(item, KeyValues):
        return [f"- **{_md_escape(k)}**: {_md_escape(v)}" for k, v in item.items]
    if isinstance(item, Figure):
        return [f"![{_md_escape(item.caption)}](figures/{item.file})", "",
                f"*{_md_escape(item.caption)}*"]
    if isinstance(item, Table):
        lines = [f"**{_md_escape(item.caption)}** ([{item.csv}](tables/{item.csv}))"]
        if item.max_rows == 0:
            return lines
        lines += ["", *_md_table(_display(_shown(item).head(item.max_rows)))]
        if len(item.frame) > item.max_rows:
            lines += ["", f"First {item.max_rows} of {len(item.frame)} rows; all in "
                          f"[{item.csv}](tables/{item.csv})."]
        return lines
    raise TypeError(f"unknown report item {item!r}")  # pragma: no cover


def _shown(item: Table) -> pd.DataFrame:
    return item.frame if item.shown is None else item.shown


def _md_table(frame: pd.DataFrame) -> list[str]:
    if frame.columns.empty:
        return ["(empty table)"]
    header = "| " + " | ".join(_md_cell(c) for c in frame.columns) + " |"
    rule = "| " + " | ".join("---" for _ in frame.columns) + " |"
    rows = ["| " + " | ".join(_md_cell(v) for v in row) + " |"
            for row in frame.itertuples(index=False, name=None)]
    return [header, rule, *rows] if rows else [header, rule]


def _md_cell(value: Any) -> str:
    text = "" if value is None or (isinstance(value, float) and math.isnan(value)) else str(value)
    return text.replace("|", "\\|").replace("\n", " ")


def _md_escape(text: str) -> str:
    return text.replace("*", "\\*").replace("_", "\\_")


def _display(frame: pd.DataFrame) -> pd.DataFrame:
    """Round floats to four significant digits for the page (the CSV keeps them all)."""
    shown = frame.copy()
    for column in shown.columns:
        if pd.api.types.is_float_dtype(shown[column]):
            shown[column] = shown[column].map(lambda v: "" if pd.isna(v) else f"{v:.4g}")
    return shown


def format_number(value: Any) -> str:
    """A summary value as text (floats with four significant digits).

    Parameters
    ----------
    value : object
        The value.

    Returns
    -------
    str
        Its text.
    """
    if isinstance(value, float | np.floating):
        return f"{float(value):.4g}"
    return str(value)


def plain_value(value: Any) -> Any:
    """A table cell as a plain Python value (numpy scalars unwrapped, sequences joined).

    Parameters
    ----------
    value : object
        The cell.

    Returns
    -------
    object
        The value to write.
    """
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, list | tuple | set | frozenset):
        return ", ".join(str(v) for v in value)
    return value


def shorten(text: str, width: int) -> str:
    """Cut ``text`` to ``width`` characters with an ellipsis.

    Parameters
    ----------
    text : str
        The text.
    width : int
        Most characters.

    Returns
    -------
    str
        The text, shortened if needed.
    """
    return text if len(text) <= width else text[: width - 1].rstrip() + " \u2026"


def wrap_text(text: str, width: int) -> str:
    """Wrap ``text`` into lines of at most ``width`` characters (for figure titles).

    Parameters
    ----------
    text : str
        The text.
    width : int
        Line width.

    Returns
    -------
    str
        The wrapped lines joined by newlines.
    """
    import textwrap

    return "\n".join(textwrap.wrap(text, width)) or text


def error_line(err: BaseException) -> str:
    """An exception as ``Type: first line`` for a note in the report.

    Parameters
    ----------
    err : BaseException
        The exception.

    Returns
    -------
    str
        Its type name and first line.
    """
    text = str(err).strip().splitlines()
    return f"{type(err).__name__}: {text[0] if text else ''}"
