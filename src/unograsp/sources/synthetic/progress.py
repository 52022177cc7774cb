"""A rich progress bar that degrades to nothing (quiet runs, tests, no rich)."""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Callable, Iterator


@contextlib.contextmanager
def progress_bar(total: int, disable: bool = False, label: str = "scenes") -> Iterator[Callable[[], None]]:
    """Yield ``advance()``; shows a bar on a terminal unless disabled."""
    if disable or total == 0 or not sys.stderr.isatty():
        yield lambda: None
        return
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn, TimeRemainingColumn

    with Progress("[progress.description]{task.description}", BarColumn(), MofNCompleteColumn(),
                  TimeElapsedColumn(), TimeRemainingColumn(), transient=False) as prog:
        task = prog.add_task(label, total=total)
        yield lambda: prog.advance(task)
