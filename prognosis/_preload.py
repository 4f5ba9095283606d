"""Warm start of campaign worker processes.

A forkserver imports this module once (see :func:`prognosis.campaign.run_campaign`):
it sets up every model named in the ``BG_PROGNOSIS_PRELOAD`` environment variable
(paths separated by ``os.pathsep``) as :mod:`prognosis.evaluator` does, so the workers
forked from the server start with the state equations, the ARRs, the compiled residuals
and the simulation kernel ready.  A model that fails here is simply not preloaded: the
worker sets it up again and reports the error the usual way.
"""

from __future__ import annotations

import os

__all__: list[str] = []


def _warm() -> None:
    from prognosis.campaign import PRELOAD_ENV

    for path in (p for p in os.environ.get(PRELOAD_ENV, "").split(os.pathsep) if p):
        try:
            from prognosis._model_setup import model_setup

            model_setup(path)
        except Exception:  # noqa: BLE001,S110 - the worker repeats it and reports
            pass


_warm()
