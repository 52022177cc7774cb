"""The one way to run units of work: in this process, on a local process pool, or as Ray tasks.

:func:`run_units` is what ``generate``, ``build`` and ``robot run`` call
(one scene, one scene's views, one scenario a unit): the same function per unit whatever the
backend (``--backend local|ray``), at most ``workers`` units in flight on a
pool, results handed over in the order they complete, and a worker process
that dies costs only the unit that killed it (its siblings in flight are
rerun alone on a fresh pool, and the one that kills that one too is
reported as crashed).

Pools stop at once on Ctrl-C and leave no process behind. A terminal sends
Ctrl-C (SIGINT) to every process of the foreground group, workers included:
each would print its own KeyboardInterrupt traceback, and a pool whose workers died that way can hang the parent's exit join. So
workers are started with SIGINT blocked (the signal mask survives fork and
exec), only the parent handles it, and on any exception the parent
terminates its workers instead of waiting for their running tasks.

A parent that cannot clean up (``kill -9``, the OOM killer) leaves no worker
either: each worker asks the kernel for SIGKILL when its parent dies
(Linux ``PR_SET_PDEATHSIG``; elsewhere a thread watches the parent's pid), and
the resource tracker ends when the last worker holding its pipe is gone.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from typing import Any

# Seconds a terminated worker gets to exit before it is killed.
_TERMINATE_GRACE_S = 3.0
BACKENDS = ("local", "ray")
RAY_CONNECT_TRIES = 5  # one a second: how long a --ray-address that does not answer as Ray is tried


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


_PR_SET_PDEATHSIG = 1  # linux/prctl.h


def _die_with_parent(parent: int) -> None:
    """Make this worker end when process ``parent`` does: a parent-death signal, or a watching thread."""
    import sys

    armed = False
    if sys.platform.startswith("linux"):
        import ctypes

        try:
            libc = ctypes.CDLL(None, use_errno=True)
            armed = libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) == 0
        except (OSError, AttributeError):
            armed = False
    if not armed:
        import time

        def watch() -> None:
            while os.getppid() == parent:
                time.sleep(1.0)
            os._exit(1)

        threading.Thread(target=watch, name="unograsp-parent-watch", daemon=True).start()
    if os.getppid() != parent:  # it died before the signal was armed
        os._exit(1)


def _start_worker(parent: int, initializer: Any, initargs: tuple) -> None:
    """The pool's initializer: tie the worker to its parent, then run the caller's own initializer."""
    _die_with_parent(parent)
    if initializer is not None:
        initializer(*initargs)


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
                                             initializer=_start_worker, initargs=(os.getpid(), initializer, initargs))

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


# ---------------------------------------------------------------- run_units


class WorkerCrashed(RuntimeError):
    """A unit whose worker process died, also when it ran alone; ``unit`` names it."""

    def __init__(self, unit: Any) -> None:
        super().__init__(f"the worker process crashed on unit {unit!r} (also when run alone)")
        self.unit = unit


def run_units(fn: Callable[[Any], Any], units: Iterable[Any], *, backend: str = "local", workers: int = 1,
              on_result: Callable[[Any, Any], None], ray_address: str | None = None,
              on_error: Callable[[Any, BaseException], Any] | None = None,
              on_crash: Callable[[Any], Any] | None = None, initializer: Callable[[], None] | None = None,
              cleanup: Callable[[], None] | None = None, ray_retries: int = 0) -> None:
    """Run ``fn(unit)`` for every unit and hand each ``(unit, result)`` to ``on_result`` as it completes.

    Args:
        fn: a picklable function of one unit (a module-level function or a
            ``functools.partial`` of one); on a pool or Ray it runs elsewhere.
        units: the units, picklable.
        backend: ``"local"`` (this process when ``workers`` is 1, else a pool of
            ``workers`` spawned processes) or ``"ray"`` (tasks of one CPU each,
            on a local Ray with ``workers`` CPUs or the cluster at ``ray_address``).
        on_result: called in this process with each unit and its result, in
            completion order.
        on_error: ``(unit, exception) -> result`` for a unit whose ``fn`` raised
            or whose result could not come back; None lets the exception end the run.
        on_crash: ``unit -> result`` for a unit that killed its worker process
            also when run alone; None raises :class:`WorkerCrashed`.
        initializer: run once in every pool worker (not in this process), picklable.
        cleanup: run in this process after the units ran here (``workers`` 1),
            e.g. to close a renderer that ``fn`` keeps between units.
        ray_retries: times Ray reruns a task whose worker died.

    Raises:
        UsageError: Ray is not installed, or no Ray cluster answers at ``ray_address``.
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    units = list(units)
    if backend == "ray":
        _run_ray(fn, units, workers, ray_address, on_result, on_error, ray_retries)
    elif workers <= 1:
        try:
            for unit in units:
                on_result(unit, _call(fn, unit, on_error))
        finally:
            if cleanup is not None:
                cleanup()
    else:
        queue = deque(units)
        while queue:
            for unit in _run_pool(fn, queue, workers, on_result, on_error, initializer):
                # Each suspect alone on a fresh pool: an innocent one succeeds, the culprit dies again.
                if _run_pool(fn, deque([unit]), 1, on_result, on_error, initializer):
                    if on_crash is None:
                        raise WorkerCrashed(unit)
                    on_result(unit, on_crash(unit))


def _call(fn, unit, on_error):
    if on_error is None:
        return fn(unit)
    try:
        return fn(unit)
    except Exception as exc:  # noqa: BLE001 - the caller turns it into this unit's result
        return on_error(unit, exc)


def _run_pool(fn, queue: deque, workers: int, on_result, on_error, initializer) -> list:
    """Run queued units on a fresh pool until the queue is empty or a worker dies.

    At most ``workers`` units are in flight, so when a worker dies only those
    few are suspects. Returns the suspects (units lost to the dead pool);
    every other unit has gone to ``on_result``.
    """
    import multiprocessing as mp
    from concurrent.futures import ALL_COMPLETED, FIRST_COMPLETED, wait
    from concurrent.futures.process import BrokenProcessPool

    lost: list = []
    # Ctrl-C reaches the parent only; it then ends the workers at once (what is done stays done).
    with WorkerPool(max_workers=workers, mp_context=mp.get_context("spawn"), initializer=initializer) as pool:
        running: dict = {}
        while queue or running:
            while queue and len(running) < workers and not lost:
                unit = queue.popleft()
                running[pool.submit(fn, unit)] = unit
            if not running:
                break
            done, _ = wait(running, return_when=ALL_COMPLETED if lost else FIRST_COMPLETED)
            for fut in done:
                unit = running.pop(fut)
                try:
                    result = fut.result()
                except BrokenProcessPool:
                    lost.append(unit)
                    continue
                except Exception as exc:  # noqa: BLE001 - fn raised, or its result cannot be unpickled
                    if on_error is None:
                        raise
                    result = on_error(unit, exc)
                on_result(unit, result)
            if lost and not running:
                break
    return lost


def _run_ray(fn, units: list, workers: int, address: str | None, on_result, on_error, retries: int) -> None:
    from unograsp.errors import UsageError, require

    ray = require("ray", "ray")
    # Join a Ray someone else started; one started here is stopped here, so no global state outlives the run.
    started = not ray.is_initialized()
    if started:
        kwargs = {"address": address} if address else {"num_cpus": workers}
        if address:
            # Ray retries a cluster that does not answer for ~20 s (once a second); a few tries tell.
            os.environ.setdefault("RAY_gcs_server_port_wait_time_s", str(RAY_CONNECT_TRIES))
        try:
            ray.init(include_dashboard=False, log_to_driver=False, **kwargs)
        except (ConnectionError, RuntimeError, TimeoutError, ValueError) as exc:
            where = f"the Ray cluster at {address}" if address else "a local Ray instance"
            first = (str(exc).strip().splitlines() or [type(exc).__name__])[0][:200]
            raise UsageError(f"--ray-address: cannot connect to {where} ({first})" if address
                             else f"cannot start {where} ({first})") from None
    try:
        task = ray.remote(num_cpus=1, max_retries=retries)(_apply)  # ray.remote takes functions, not partials
        refs = {task.remote(fn, unit): k for k, unit in enumerate(units)}
        remaining = list(refs)
        while remaining:
            done, remaining = ray.wait(remaining, num_returns=1)
            unit = units[refs[done[0]]]
            try:
                result = ray.get(done[0])
            except Exception as exc:  # noqa: BLE001 - a failed task or lost worker costs this unit only
                if on_error is None:
                    raise
                result = on_error(unit, exc)
            on_result(unit, result)
    finally:
        if started:
            ray.shutdown()


def _apply(fn, unit):
    return fn(unit)
