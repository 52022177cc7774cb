"""The generator's progress bar: :func:`unograsp.progress.progress_bar` (kept here for imports of this path)."""

from unograsp.progress import progress_bar

__all__ = ["progress_bar"]
