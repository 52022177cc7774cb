"""Worker process pools that stop at once on Ctrl-C and leave no process behind.

A terminal sends Ctrl-C (SIGINT) to every process of the foreground group,
workers included: each would print its own KeyboardInterrupt traceback,
and a pool whose workers died that way can hang the parent's exit join. So
workers are started with SIGINT blocked (the signal mask survives fork and
exec), only the parent handles it, and on any exception the parent
terminates its workers instead of waiting for their running tasks.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator
from typing import Any

# Seconds a terminated worker gets to exit before it is killed.
_TERMINATE_GRACE_S = 3.0


@contextlib.contextmanager
def sigint_blocked() -> Iterator[None]:
    """Block SIGINT in this thread; processes started meanwhile keep it blocked (they never see Ctrl-C).

    A SIGINT that arrives meanwhile stays pending and is raised as
    KeyboardInterrupt when the block ends, so no Ctrl-C is lost.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    # SIGHUP too: a closed terminal hangs up the whole group, and the parent alone stops the run (exit 129).
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGHUP})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


class WorkerPool:
    """A ``ProcessPoolExecutor`` whose workers ignore Ctrl-C and which an exception tears down at once.

    Use as a context manager: a normal exit waits for the tasks, an exception
    (KeyboardInterrupt included) cancels the queued tasks and terminates the
    workers, so the caller's exit is immediate and no worker is orphaned.
    """

    def __init__(self, max_workers: int, mp_context: Any = None, initializer: Any = None,
                 initargs: tuple = ()) -> None:
        from concurrent.futures import ProcessPoolExecutor
        from multiprocessing import resource_tracker

        # The pool's locks start multiprocessing's resource tracker: it must not die of a hang-up either.
        with sigint_blocked():
            resource_tracker.ensure_running()
            self._pool = ProcessPoolExecutor(max_workers=max_workers, mp_context=mp_context,
                                             initializer=initializer, initargs=initargs)

    def submit(self, fn, *args, **kwargs):
        # Workers start inside submit (all at once with fork, one by one with spawn).
        with sigint_blocked():
            return self._pool.submit(fn, *args, **kwargs)

    def map(self, fn, *iterables, chunksize: int = 1):
        with sigint_blocked():
            return self._pool.map(fn, *iterables, chunksize=chunksize)

    def __enter__(self) -> "WorkerPool":
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        if exc_type is None:
            self._pool.shutdown(wait=True)
        else:
            self.terminate()
        return False

    def terminate(self) -> None:
        """Cancel queued tasks and end every worker now (terminate, then kill after a grace period)."""
        # CPython keeps the pool's processes in ``_processes``; nothing public lists them.
        procs = list((getattr(self._pool, "_processes", None) or {}).values())
        _quiet_cancelled_race()
        self._pool.shutdown(wait=False, cancel_futures=True)
        stop_processes(procs)


def _quiet_cancelled_race() -> None:
    """Keep the pool's manager thread from printing a traceback when workers end while futures are cancelled.

    CPython 3.11's ``terminate_broken`` sets BrokenProcessPool on every
    pending future, also one that ``shutdown(cancel_futures=True)`` has just
    cancelled: that raises InvalidStateError in the manager thread, whose
    traceback would land on the user's terminal after a clean stop.
    """
    from concurrent.futures import InvalidStateError

    if getattr(threading.excepthook, "_unograsp", False):
        return
    previous = threading.excepthook

    def hook(args) -> None:
        if isinstance(args.exc_value, InvalidStateError):
            return
        previous(args)

    hook._unograsp = True
    threading.excepthook = hook


def stop_processes(procs: list) -> None:
    """Terminate ``multiprocessing`` processes, kill those still alive after a grace period, reap them all."""
    import time

    for p in procs:
        with contextlib.suppress(Exception):
            p.terminate()
    deadline = time.monotonic() + _TERMINATE_GRACE_S
    for p in procs:
        with contextlib.suppress(Exception):
            p.join(max(0.0, deadline - time.monotonic()))
    for p in procs:
        with contextlib.suppress(Exception):
            if p.is_alive():
                p.kill()
                p.join(1.0)


def stop_all_children() -> None:
    """End every ``multiprocessing`` child of this process (used on a second Ctrl-C, before exiting)."""
    import multiprocessing

    stop_processes(multiprocessing.active_children())
