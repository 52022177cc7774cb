"""A per-request failure that travels as an (empty) output text.

Reasoners return ``list[str]``; a request that could not be answered gets a
:class:`FailedOutput` in its slot, so one bad request never loses the others'
results. The runner records it as an empty ``model_output`` plus ``error``.
"""

from __future__ import annotations


class FailedOutput(str):
    """An empty output that carries why it failed."""

    error: str

    def __new__(cls, error: str) -> "FailedOutput":
        obj = super().__new__(cls, "")
        obj.error = str(error)
        return obj

    def __repr__(self) -> str:
        return f"FailedOutput({self.error!r})"


class RunAborted(Exception):
    """A reasoner cannot go on at all (e.g. its server stopped answering): the run stops, keeping what is done.

    Raised from ``reason``; the runner writes no record for the batch it
    interrupts, so a rerun of the same command picks those queries up.
    """
