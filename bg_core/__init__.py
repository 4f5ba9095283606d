"""bg_core: bond-graph modelling, causality, state equations and simulation."""

import logging

from bg_core._version import __version__

logging.getLogger(__name__).addHandler(logging.NullHandler())

__all__ = ["__version__"]
