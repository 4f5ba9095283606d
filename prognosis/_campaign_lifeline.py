"""Campaign worker lifeline: local workers and their forkserver die with the campaign.

A campaign killed with ``kill -9`` (or by the out-of-memory killer) cannot shut its
worker processes down; without help they would live on, idle, each holding the models
it set up, and pile up over retries.  So every worker process, and the forkserver the
workers fork from, asks the kernel for a parent-death signal (Linux ``prctl``
``PR_SET_PDEATHSIG``, SIGKILL), and a worker also runs a watchdog thread that ends it
once its parent or the campaign process is gone (all platforms).  The multiprocessing
resource tracker ends by itself when the last of them has closed its pipe.

Ctrl-C is the campaign process's to handle: the terminal sends SIGINT to the whole
process group, so workers and the forkserver ignore it (the campaign stops them), and
the campaign process holds SIGINT blocked while it starts a child
(:func:`interrupts_deferred`), so that a child never starts with Python's
KeyboardInterrupt handler armed: a Ctrl-C at any moment prints no traceback from a
child.

References
----------
Linux manual page prctl(2), ``PR_SET_PDEATHSIG``; signal(7) on signal masks and
dispositions across fork(2) and execve(2).
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import os
import signal
import sys
import threading
import time
from collections.abc import Iterator

__all__ = [
    "PARENT_ENV",
    "die_with_parent",
    "forkserver_setup",
    "ignore_interrupts",
    "interrupts_deferred",
    "worker_initializer",
]

#: Environment variable holding the campaign process id, read by the forkserver.
PARENT_ENV = "BG_PROGNOSIS_CAMPAIGN_PID"
_PR_SET_PDEATHSIG = 1
_WATCH_EVERY_S = 0.25


def die_with_parent(parent: int | None = None) -> bool:
    """Have the kernel SIGKILL this process when its parent process ends (Linux).

    Parameters
    ----------
    parent : int or None
        The expected parent process id; if the parent has already changed (it died
        before the request took effect), the process exits at once.

    Returns
    -------
    bool
        True if the parent-death signal is set (False on other platforms).
    """
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        ok = libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False
    if parent is not None and os.getppid() != parent:
        os._exit(1)
    return bool(ok)


def ignore_interrupts() -> None:
    """Ignore SIGINT in this process, then unblock it (a pending one is discarded)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


@contextlib.contextmanager
def interrupts_deferred() -> Iterator[None]:
    """Hold Ctrl-C back while the calling (main) thread starts child processes.

    SIGINT is blocked in the thread, so a child, which inherits the signal mask through
    fork and exec, starts with it blocked until it ignores it
    (:func:`ignore_interrupts`); and a SIGINT that reaches the process meanwhile (through
    another thread) is noted instead of raising KeyboardInterrupt half-way through a
    child's start (which would leave a child the pool does not know, failing to attach
    to its queues).  The KeyboardInterrupt is raised when the block ends.

    Yields
    ------
    None
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    noted: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda signum, _frame: noted.append(signum))
    mask = None
    if hasattr(signal, "pthread_sigmask"):
        mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        if mask is not None:
            signal.pthread_sigmask(signal.SIG_SETMASK, mask)  # a pending SIGINT is noted
        signal.signal(signal.SIGINT, previous)
        if noted and callable(previous):
            previous(signal.SIGINT, None)  # Python's default handler: KeyboardInterrupt
        elif noted and previous == signal.SIG_DFL:
            raise KeyboardInterrupt


def _watch(parent: int, campaign: int) -> None:
    while True:
        time.sleep(_WATCH_EVERY_S)
        if os.getppid() != parent or not _alive(campaign):
            os._exit(1)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:
        return True
    return True


def worker_initializer(campaign: int) -> None:
    """Set a local worker up to ignore Ctrl-C and to die with the campaign process.

    Runs first in every worker (``ProcessPoolExecutor(initializer=...)``).

    Parameters
    ----------
    campaign : int
        Process id of the campaign process (the worker's parent, or the parent of its
        forkserver).
    """
    ignore_interrupts()
    parent = os.getppid()
    die_with_parent(parent)
    if not _alive(campaign):
        os._exit(1)
    threading.Thread(target=_watch, args=(parent, campaign), name="campaign-watchdog",
                     daemon=True).start()


def forkserver_setup() -> None:
    """Set the forkserver up: ignore Ctrl-C, die with the campaign process.

    Called by :mod:`prognosis._campaign_forkserver`, which the forkserver imports before
    anything else.  The parent-death signal is asked for only when the server was started
    from the campaign process's main thread (:data:`PARENT_ENV` holds its pid): the kernel
    sends it when the starting *thread* ends.  Either way the server also exits once the
    campaign process is gone and its pipe to it closes (``multiprocessing.forkserver``).
    """
    ignore_interrupts()
    try:
        parent = int(os.environ.get(PARENT_ENV, ""))
    except ValueError:  # started from another thread: the server ends when its pipe closes
        return
    die_with_parent(parent)
