"""Exception classes of :mod:`prognosis`, rooted in :class:`bg_core.BondGraphError`."""

from __future__ import annotations

from bg_core.exceptions import BondGraphError

__all__ = [
    "PrognosisError",
    "NetworkSpecificationError",
    "InferenceError",
    "CatalogueError",
    "CampaignError",
]


class PrognosisError(BondGraphError):
    """Root of every error raised on purpose by :mod:`prognosis`."""


class NetworkSpecificationError(PrognosisError, ValueError):
    """A Bayesian network or its evidence is ill-specified (unknown node or state, bad CPD)."""


class InferenceError(PrognosisError, RuntimeError):
    """An inference query failed (for example, evidence of probability zero)."""


class CatalogueError(PrognosisError, ValueError):
    """A fault catalogue is malformed or names parameters the model does not have."""


class CampaignError(PrognosisError, ValueError):
    """A campaign directory or specification is inconsistent."""
