"""bg-prognosis: Bayesian fault diagnosis and prognosis on top of bond-graph models."""

import logging

from bg_core._version import __version__

logging.getLogger(__name__).addHandler(logging.NullHandler())

__all__ = ["__version__"]
