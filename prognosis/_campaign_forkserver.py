"""Forkserver set-up of campaign workers: ignore Ctrl-C, die with the campaign process.

The forkserver of local campaign workers imports this module first (before
:mod:`prognosis._preload`), see :func:`prognosis.campaign.run_campaign`.  Workers forked
from the server inherit its SIGINT disposition (ignored) and set their own parent-death
signal (:mod:`prognosis._campaign_lifeline`).  Imported anywhere else (a test that
imports every module, say) it does nothing: the set-up runs only in a process started as
``python -c 'from multiprocessing.forkserver import main; ...'``.
"""

from __future__ import annotations

import sys

from prognosis._campaign_lifeline import forkserver_setup

__all__: list[str] = []

if sys.argv[:1] == ["-c"] and "multiprocessing.forkserver" in sys.modules:
    forkserver_setup()
