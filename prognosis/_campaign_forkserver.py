"""Forkserver set-up of campaign workers: ignore Ctrl-C, die with the campaign process.

The forkserver of local campaign workers imports this module first (before
:mod:`prognosis._preload`), see :func:`prognosis.campaign.run_campaign`; importing it
anywhere else changes the importing process's signal handling, so nothing else does.
Workers forked from the server inherit its SIGINT disposition (ignored) and set their
own parent-death signal (:mod:`prognosis._campaign_lifeline`).
"""

from __future__ import annotations

from prognosis._campaign_lifeline import forkserver_setup

__all__: list[str] = []

forkserver_setup()
