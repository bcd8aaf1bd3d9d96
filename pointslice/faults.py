"""Faults from outside the work: signals, a parent that dies, workers that must not outlive it.

A print service stops pointslice with ``timeout``, ``docker stop`` (SIGTERM, then SIGKILL) and
Ctrl-C. Whatever the signal, the pool's workers must go with the run (on Linux the kernel
kills them when the parent dies, by ``PR_SET_PDEATHSIG``; elsewhere they notice the parent's
pid change), and every temporary file must be removed (the signal becomes an exception, so the
``finally`` and ``except BaseException`` blocks that clean up run).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import enum
import os
import signal
import sys
import threading

#: prctl option: the signal this process gets when its parent thread dies (linux/prctl.h).
PR_SET_PDEATHSIG = 1

#: How often (s) a worker without PR_SET_PDEATHSIG checks that its parent is alive.
PARENT_POLL_S = 1.0


class ExitCode(enum.IntEnum):
    """Exit statuses of the command line."""

    OK = 0
    INTERNAL = 1  # a bug: one line, and the traceback with POINTSLICE_TRACEBACK=1
    BAD_INPUT = 2
    INTERRUPTED = 130  # 128 + SIGINT, as a shell reports it
    TERMINATED = 143  # 128 + SIGTERM


class Terminated(BaseException):
    """SIGTERM or SIGHUP arrived: stop, clean up, exit. A BaseException so that no
    ``except Exception`` in the library swallows it."""

    def __init__(self, signum):
        super().__init__(signum)
        self.signum = signum

    def __str__(self):
        return f"terminated by {signal.Signals(self.signum).name}"


#: The signal that stopped the run, once one has (a Ctrl-C that lands inside a compiled kernel
#: comes out as a SystemError; this tells it from a real one).
_received: list[int] = []


def signal_received():
    """The number of the signal (SIGINT, SIGTERM, SIGHUP) that stopped this run, or None."""
    return _received[-1] if _received else None


def _on_terminate(signum, frame):
    _received.append(signum)
    raise Terminated(signum)


def _on_interrupt(signum, frame):
    _received.append(signum)
    raise KeyboardInterrupt


def install_handlers():
    """SIGTERM/SIGHUP raise :class:`Terminated`, SIGINT KeyboardInterrupt (and both are recorded).

    Returns the previous handlers, for :func:`restore_handlers`; an empty dict off the main
    thread, where Python cannot install handlers.
    """
    _received.clear()
    if threading.current_thread() is not threading.main_thread():
        return {}
    previous = {}
    for sig, handler in ((signal.SIGTERM, _on_terminate), (signal.SIGINT, _on_interrupt),
                         (getattr(signal, "SIGHUP", None), _on_terminate)):
        if sig is not None:
            previous[sig] = signal.signal(sig, handler)
    return previous


def restore_handlers(previous):
    for sig, handler in previous.items():
        signal.signal(sig, handler)


def _set_parent_death_signal():
    """Ask the kernel to SIGKILL this process when its parent dies; False where it cannot."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        return libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def _watch_parent(parent_pid):
    while True:
        if os.getppid() != parent_pid:
            os._exit(ExitCode.TERMINATED)
        threading.Event().wait(PARENT_POLL_S)


def worker_setup(parent_pid):
    """Run first in every pool worker: die with the parent, leave signals to the parent.

    The parent turns Ctrl-C and SIGTERM into a clean stop and kills the workers itself; a
    worker that caught Ctrl-C too (it is in the same process group) would print its own
    traceback, and the parent's SIGTERM handler, inherited by fork, would make the worker
    raise instead of dying.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    if hasattr(signal, "SIGHUP"):
        signal.signal(signal.SIGHUP, signal.SIG_DFL)
    if not _set_parent_death_signal():
        threading.Thread(target=_watch_parent, args=(parent_pid,), daemon=True).start()
    # the parent may have died before the death signal was set: then no signal will come
    check_parent(parent_pid)


def check_parent(parent_pid):
    """Exit at once if the parent is gone (the worker was re-parented)."""
    if os.getppid() != parent_pid:
        os._exit(ExitCode.TERMINATED)


def kill_pool(pool):
    """Kill a ProcessPoolExecutor's workers now (running chunks are not waited for)."""
    procs = list((getattr(pool, "_processes", None) or {}).values())
    for p in procs:
        try:
            p.kill()
        except (OSError, ValueError):
            pass
    for p in procs:
        try:
            p.join(5)
        except (OSError, ValueError, AssertionError):
            pass
