"""Where the shipped data live: models, capsules, fault catalogues and campaign specs.

The data travel inside the installed package: the wheel carries the repository's
``data/`` folder as ``bg_core/_data``, read through :mod:`importlib.resources`, so an
installed ``prognosis`` works from any folder.  The data folder is the first of:

1. the folder named by the environment variable ``BG_PROGNOSIS_DATA`` (when set and not
   empty);
2. ``_data`` inside the imported ``bg_core`` package (an installed wheel);
3. ``data`` beside the ``bg_core`` folder (a checkout on ``sys.path``, or an editable
   install).

The folders are fixed when :mod:`bg_core.resources` is first imported and are plain
:class:`pathlib.Path` objects.
"""

from __future__ import annotations

import importlib.resources
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

from bg_core.exceptions import DataError

__all__ = [
    "DATA_ENV",
    "DATA_DIR",
    "MODEL_DIR",
    "CAPSULE_DIR",
    "FAULT_DIR",
    "CAMPAIGN_DIR",
    "find_data_dir",
    "shipped_names",
    "shipped_models",
    "resolve_inside",
]

#: The environment variable that overrides the data folder.
DATA_ENV = "BG_PROGNOSIS_DATA"

#: Name of the data folder inside an installed ``bg_core`` package.
_PACKAGED = "_data"


def find_data_dir(environ: Mapping[str, str] | None = None) -> Path:
    """The folder holding the shipped models, capsules, fault catalogues and campaign specs.

    Parameters
    ----------
    environ : mapping, optional
        The environment to read ``BG_PROGNOSIS_DATA`` from (default :data:`os.environ`).

    Returns
    -------
    Path
        ``$BG_PROGNOSIS_DATA`` if set and not empty; else the data shipped inside the
        installed package; else the ``data`` folder of the checkout that holds
        ``bg_core``.

    Raises
    ------
    DataError
        If ``bg_core`` is imported from something other than a folder (a zip archive),
        so that its shipped data are no files, and ``BG_PROGNOSIS_DATA`` is not set.

    Examples
    --------
    >>> find_data_dir({"BG_PROGNOSIS_DATA": "/srv/models"})
    PosixPath('/srv/models')
    >>> (find_data_dir() / "models" / "dc_motor.toml").is_file()
    True
    """
    env = (os.environ if environ is None else environ).get(DATA_ENV)
    if env:
        return Path(env)
    package = importlib.resources.files(__package__ or "bg_core")
    if not isinstance(package, Path):
        raise DataError(f"bg_core at {package}: the package is not a folder (a zip archive?), "
                        f"so its shipped data cannot be read as files; set {DATA_ENV} to a "
                        "folder holding models/, capsules/ and faults/")
    shipped = package / _PACKAGED
    if shipped.is_dir():
        return shipped
    return Path(__file__).resolve().parent.parent / "data"


DATA_DIR = find_data_dir()
#: Shipped model files, ``<name>.toml``.
MODEL_DIR = DATA_DIR / "models"
#: The capsule library, searched for capsule names after the model's own folder.
CAPSULE_DIR = DATA_DIR / "capsules"
#: Fault catalogues, ``<model name>.toml``.
FAULT_DIR = DATA_DIR / "faults"
#: Campaign specs.
CAMPAIGN_DIR = DATA_DIR / "campaigns"


def shipped_names(folder: str | os.PathLike[str]) -> tuple[str, ...]:
    """The names (file stems) of the ``.toml`` files in a data folder, sorted.

    Parameters
    ----------
    folder : path-like
        A folder such as :data:`MODEL_DIR`.

    Returns
    -------
    tuple of str
        The names; empty if the folder does not exist.

    Examples
    --------
    >>> "bogie" in shipped_names(CAPSULE_DIR)
    True
    """
    try:
        return tuple(sorted(p.stem for p in Path(folder).glob("*.toml") if p.is_file()))
    except OSError:
        return ()


def shipped_models() -> tuple[str, ...]:
    """The names of the shipped models, as the command line accepts them.

    Returns
    -------
    tuple of str
        The stems of the files in :data:`MODEL_DIR`, sorted.

    Examples
    --------
    >>> "dc_motor" in shipped_models()
    True
    """
    return shipped_names(MODEL_DIR)


def resolve_inside(path: str | os.PathLike[str],
                   roots: Sequence[str | os.PathLike[str]]) -> Path | None:
    """A path with ``..`` and symbolic links resolved, if it lies inside one of ``roots``.

    Parameters
    ----------
    path : path-like
        The path (it need not exist).
    roots : sequence of path-like
        The folders allowed, each with its subfolders.

    Returns
    -------
    Path or None
        The resolved path, or None if it lies outside every root.

    Raises
    ------
    RuntimeError
        On a loop of symbolic links.

    Examples
    --------
    >>> resolve_inside("/srv/models/../../etc/passwd", ["/srv/models"]) is None
    True
    >>> resolve_inside("/srv/models/sub/../a.toml", ["/srv/models"])
    PosixPath('/srv/models/a.toml')
    """
    real = Path(path).resolve()
    for root in roots:
        if real.is_relative_to(Path(root).resolve()):
            return real
    return None
