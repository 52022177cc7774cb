"""Progress of long runs: a rich bar on a terminal, a plain line every N items in a log file."""

from __future__ import annotations

import contextlib
import sys
import time
from collections.abc import Callable, Iterator

# A log gets about this many progress lines per run (and one per item when there are fewer items).
LOG_LINES = 20


def log_every(total: int) -> int:
    """Items between two progress lines of a log: about :data:`LOG_LINES` lines per run."""
    return max(1, -(-total // LOG_LINES))


@contextlib.contextmanager
def progress_bar(total: int, disable: bool = False, label: str = "scenes",
                 stream=None, completed: int = 0) -> Iterator[Callable[..., None]]:
    """Yield ``advance(n=1, note="")``; ``note`` says what the last item did (shown beside the bar).

    On a terminal it moves a rich bar; otherwise (output to a log file or a
    pipe) it writes ``label done/total (pct), elapsed, left`` every
    :func:`log_every` items and at the end, so a log shows that a run is alive.
    ``completed`` items are done already (a resumed run): the bar starts
    there, and the time left is judged from the items done in this run.
    """
    stream = stream or sys.stderr
    if disable or total == 0:
        yield lambda n=1, note="": None
        return
    if not stream.isatty():
        every, state, t0 = log_every(total), {"done": completed, "shown": completed}, time.perf_counter()

        def advance(n: int = 1, note: str = "") -> None:
            state["done"] += n
            done = state["done"]
            if done - state["shown"] >= every or done >= total:
                state["shown"] = done
                spent = time.perf_counter() - t0
                left = spent / (done - completed) * (total - done) if done > completed else 0.0
                stream.write(f"{label} {done}/{total} ({100 * done / total:.0f}%), {spent:.1f} s elapsed, "
                             f"~{left:.0f} s left" + (f"; {note}" if note else "") + "\n")
                stream.flush()

        yield advance
        return
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, \
        TimeRemainingColumn

    with Progress("[progress.description]{task.description}", BarColumn(), MofNCompleteColumn(),
                  TimeElapsedColumn(), TimeRemainingColumn(), TextColumn("{task.fields[note]}"),
                  transient=False) as prog:
        task = prog.add_task(label, total=total, completed=completed, note="")
        yield lambda n=1, note="": prog.update(task, advance=n, note=note)
