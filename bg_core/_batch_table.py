"""Parameter tables from CSV files and result files, for ``prognosis simulate --batch``."""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

from bg_core._batch_inputs import ID_COLUMNS
from bg_core.equations import StateEquations
from bg_core.exceptions import DataError
from bg_core.fileio import atomic_write

__all__ = ["CLI_METHODS", "read_batch_csv", "write_frame"]


#: The ``--method`` names of the CLI (solve_ivp's too) and the batch method each maps to.
CLI_METHODS = {"auto": "auto", "lsoda": "auto", "rk45": "dopri5", "dop853": "dopri5",
               "dopri5": "dopri5", "radau": "rodas4", "bdf": "rodas4", "rodas4": "rodas4"}


def read_batch_csv(path: str, eqs: StateEquations) -> Any:
    """Read a parameter table for ``--batch``: one set per row, columns named by parameter.

    Parameters
    ----------
    path : str
        The CSV file.
    eqs : StateEquations
        The model's equations (for the parameter names).

    Returns
    -------
    pandas.DataFrame
        Float columns per parameter, and the ``scenario`` or ``id`` column if present.

    Raises
    ------
    DataError
        If the file is missing, empty, unreadable, has a duplicate or unknown column, or
        holds a value that is not a finite number; the message names line and column.
    """
    import pandas as pd

    p = Path(path)
    if not p.is_file():
        raise DataError(f"--batch {path}: file not found")
    try:
        df = pd.read_csv(p, dtype=str, skipinitialspace=True, keep_default_na=False)
    except pd.errors.EmptyDataError:
        raise DataError(f"--batch {path}: the file is empty, expected a header row of "
                        "parameter names and one row per parameter set") from None
    except (pd.errors.ParserError, UnicodeDecodeError, OSError) as err:
        msg = " ".join(str(err).split())
        raise DataError(f"--batch {path}: cannot read it as CSV ({msg})") from None
    df.columns = [str(c).strip() for c in df.columns]
    if len(df) == 0:
        raise DataError(f"--batch {path}: no parameter sets (the file has a header but no rows)")
    names = [q.name for q in eqs.params]
    seen: set[str] = set()
    for c in df.columns:
        if c in seen:
            raise DataError(f"--batch {path}: column {c!r} appears twice")
        seen.add(c)
        if c in ID_COLUMNS and c not in names:
            continue
        if c not in names:
            raise DataError(f"--batch {path}: column {c!r} is not a parameter of model "
                            f"{eqs.name!r} (parameters: {', '.join(names) or 'none'})")
    out: dict[str, Any] = {}
    for c in df.columns:
        if c in ID_COLUMNS and c not in names:
            vals = [v.strip() for v in df[c]]
            out[c] = [int(v) if re.fullmatch(r"[+-]?\d+", v) else v for v in vals]
            continue
        col = []
        for r, v in enumerate(df[c], start=2):
            try:
                fv = float(v)
            except ValueError:
                raise DataError(f"--batch {path}: line {r}, column {c!r}: {v!r} is not a "
                                "number") from None
            if not math.isfinite(fv):
                raise DataError(f"--batch {path}: line {r}, column {c!r}: {v!r} is not a "
                                "finite number")
            col.append(fv)
        out[c] = col
    return pd.DataFrame(out)


def write_frame(df: Any, out: Path) -> None:
    """Write a results frame to ``.csv`` or ``.parquet`` atomically (attrs are dropped).

    Parameters
    ----------
    df : pandas.DataFrame
        The frame (its ``attrs`` are cleared: Parquet cannot hold every value).
    out : pathlib.Path
        The file; its suffix chooses the format (``.csv``, else Parquet).
    """
    df.attrs = {}
    if out.suffix.lower() == ".csv":
        with atomic_write(out, "w") as fh:
            df.to_csv(fh, index=False)
    else:
        with atomic_write(out, "wb") as fh:
            df.to_parquet(fh, index=False)
