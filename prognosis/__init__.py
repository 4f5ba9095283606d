"""bg-prognosis: Bayesian fault diagnosis and prognosis on top of bond-graph models."""

import logging

from bg_core._version import __version__

logging.getLogger(__name__).addHandler(logging.NullHandler())

#: The shipped model that ``prognosis run`` takes when none is named: the EMU traction
#: drive, the product's embedded default.
DEFAULT_MODEL: str = "emu_traction"

__all__ = ["__version__", "DEFAULT_MODEL"]
