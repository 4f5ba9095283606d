"""The report folder on disk: a builder that stages figures and tables, and the swap-in.

Every figure and table of a report goes into a hidden staging folder inside the report
folder first (:class:`ReportBuilder`); only when all of them exist are ``figures/``
and ``tables/`` swapped in and ``README.md`` and, last, ``index.html`` renamed into
place (:func:`commit_report`), so a failed run leaves the previous report as it was.
"""

from __future__ import annotations

import contextlib
import logging
import os
import shutil
import tempfile
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pandas as pd

from bg_core.fileio import atomic_write_text
from prognosis.report_render import MAX_ROWS, Figure, Section, Table, Text

__all__ = ["ReportBuilder", "remove_stale_stages", "commit_report", "collect_warnings"]

logger = logging.getLogger("prognosis.report")


class ReportBuilder:
    """Collects sections and writes figures and tables into the staging folder.

    Parameters
    ----------
    stage : pathlib.Path
        The hidden staging folder (``figures/`` and ``tables/`` are made in it).
    progress : callable or None
        Called with each step's message.

    Attributes
    ----------
    figures, tables : pathlib.Path
        Where figures and tables go.
    sections : list of Section
        The content, in order.
    notes : list of str
        Warnings raised while building, shown at the end.
    """

    def __init__(self, stage: Path, progress: Callable[[str], None] | None) -> None:
        self.stage = stage
        self.figures = stage / "figures"
        self.tables = stage / "tables"
        self.figures.mkdir()
        self.tables.mkdir()
        self.sections: list[Section] = []
        self.notes: list[str] = []
        self._progress = progress

    def step(self, message: str) -> None:
        """Log a progress message (and pass it to the progress callback)."""
        logger.info("report: %s", message)
        if self._progress is not None:
            self._progress(message)

    def section(self, anchor: str, title: str, level: int = 2) -> Section:
        """Open a new section of the report and return it."""
        sec = Section(anchor, title, level=level)
        self.sections.append(sec)
        return sec

    def table(self, sec: Section, frame: pd.DataFrame, csv: str, caption: str,
              max_rows: int = MAX_ROWS, shown: pd.DataFrame | None = None) -> None:
        """Write ``frame`` as ``tables/<csv>`` and show it (or ``shown``) in ``sec``."""
        frame.to_csv(self.tables / csv, index=False)
        sec.items.append(Table(frame, csv, caption, max_rows, shown))

    def figure(self, sec: Section, file: str, caption: str) -> None:
        """Show ``figures/<file>`` in ``sec``, or say that it was not produced."""
        if (self.figures / file).is_file():
            sec.items.append(Figure(file, caption))
        else:  # a drawing function that silently wrote nothing
            sec.items.append(Text(f"(figure {file} was not produced)"))


def remove_stale_stages(out: Path) -> None:
    """Remove staging folders that a killed run left behind.

    Parameters
    ----------
    out : pathlib.Path
        The report folder.
    """
    for path in out.glob(".report-*"):
        if path.is_dir():
            shutil.rmtree(path, ignore_errors=True)


def commit_report(out: Path, stage: Path, page: str, markdown: str) -> None:
    """Swap the staged figures and tables in, then README.md, then index.html.

    Parameters
    ----------
    out : pathlib.Path
        The report folder.
    stage : pathlib.Path
        The staging folder holding ``figures/`` and ``tables/``.
    page : str
        ``index.html``.
    markdown : str
        ``README.md``.
    """
    trash = Path(tempfile.mkdtemp(prefix=".report-old-", dir=out))
    try:
        for sub in ("figures", "tables"):
            target = out / sub
            if target.exists() or target.is_symlink():
                os.replace(target, trash / sub)
            os.replace(stage / sub, target)
        atomic_write_text(out / "README.md", markdown)
        atomic_write_text(out / "index.html", page)
    finally:
        shutil.rmtree(trash, ignore_errors=True)


@contextlib.contextmanager
def collect_warnings(builder: ReportBuilder) -> Any:
    """Record the warnings raised while building as notes of the report.

    Parameters
    ----------
    builder : ReportBuilder
        Receives the notes.

    Yields
    ------
    None
        While the report is built.
    """
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        yield
    seen = set()
    for w in caught:
        text = f"{w.category.__name__}: {w.message}"
        if text not in seen:
            seen.add(text)
            builder.notes.append(text)
