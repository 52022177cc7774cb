"""The oracle: the ground-truth answer rendered as a trace.

It READS THE ANSWER (the benchmark's GT rows and edge table), so its scores
are an upper bound and a check that the writer, parser and evaluator agree,
never a result of a method. Every output is what the benchmark's own data
would say for the query. The answers come from an :class:`Answers` source:
a benchmark folder's files (:class:`BenchAnswers`, what ``infer`` gives), or
one held in memory by the caller (the robot loop's current step).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

from unograsp.reasoners import register
from unograsp.reasoners.base import BaseReasoner, Request
from unograsp.reasoners.failures import FailedOutput
from unograsp.reasoners.questions import style_from_prompt


@dataclass(frozen=True)
class OracleSettings:
    """The oracle's settings.

    Attributes:
        bench: the benchmark folder whose GT is used.
        split: the split whose ``{split}_GT.json`` holds the queries.
        style: SoM style; ``auto`` reads it off the request's system prompt.
    """

    bench: str = ""
    split: str = "test"
    style: str = "auto"


class Answers(Protocol):
    """Where the oracle reads the answer: GT rows and the edge relations of an image."""

    def gt_row(self, image_id: int, query_object: int) -> dict | None:
        """The spec §4 GT row of one query (None when there is none)."""
        ...

    def relations(self, image_id: int) -> dict:
        """The image's edges, {(obstructed, obstructor): Edge}."""
        ...


class BenchAnswers:
    """The answers of one split of a benchmark folder (its ``{split}_GT.json`` and edge table)."""

    def __init__(self, bench: str, split: str) -> None:
        from unograsp.unobench import UnoBench

        self._data = UnoBench(bench)
        self._gt = self._data.gt_index(split)

    def gt_row(self, image_id: int, query_object: int) -> dict | None:
        return self._gt.get((int(image_id), int(query_object)))

    def relations(self, image_id: int) -> dict:
        from unograsp.obstruction import ObstructionGraph

        return ObstructionGraph.from_edge_rows(self._data.edges(image_id)).edges


@register("oracle")
class OracleReasoner(BaseReasoner):
    """Ground truth as a trace (reads the answer: an upper bound, not a method).

    Args:
        answers: an in-memory :class:`Answers` source (the robot loop's); without it the bench's files are read.
        **settings: fields of :class:`OracleSettings` (``unograsp infer`` passes its bench and split).
    """

    name = "oracle"
    inputs = frozenset({"names"})
    reads_answer = True
    reads_image_file = False  # its image_path is never opened
    Settings = OracleSettings

    def __init__(self, answers: Answers | None = None, **settings: Any) -> None:
        c = self.configure({k: str(v) if k == "bench" else v for k, v in settings.items()})
        self._answers = answers if answers is not None else BenchAnswers(c.bench, c.split)

    def recorded(self) -> dict[str, Any]:
        return {"reads_answer": True}

    def _one(self, req: Request) -> str:
        from unograsp.traces import write_nlp, write_som

        row = self._answers.gt_row(int(req.image_id), int(req.query_object or -1))
        if row is None:
            return FailedOutput(f"no GT row for image {req.image_id} object {req.query_object}")
        paths = [list(p) for p in row["occlusion_paths"]]
        relations = self._answers.relations(int(req.image_id))
        if req.setting == "som":
            style = style_from_prompt(req.system_prompt) if self.config.style == "auto" else self.config.style
            return write_som(paths, relations, style=style, answer=sorted(row["top_objects"]))
        if not req.names:
            return FailedOutput(f"no names for image {req.image_id}")
        return write_nlp(paths, relations, req.names, answer=sorted(row["top_objects"]))

    def reason(self, requests: list[Request]) -> list[str]:
        return [self._one(r) for r in requests]


@register("oracle-image")
class ImageOracleReasoner(OracleReasoner):
    """The oracle of the image truth (reads the answer).

    On a benchmark folder it is ``oracle``. In the robot loop (``robot run``)
    ``oracle`` answers from the truth that validates the run, and this one
    from the image truth (the paper's GT) whatever validates, for comparison.
    """

    name = "oracle-image"
    answers_from = "image"
