"""The oracle: the ground-truth answer rendered as a trace.

It READS THE ANSWER (the benchmark's GT rows and edge table), so its scores
are an upper bound and a check that the writer, parser and evaluator agree,
never a result of a method. Every output is what the benchmark's own data
would say for the query.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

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


@register("oracle")
class OracleReasoner(BaseReasoner):
    """Ground truth as a trace (reads the answer: an upper bound, not a method).

    Args:
        **settings: fields of :class:`OracleSettings` (``unograsp infer`` passes its bench and split).
    """

    name = "oracle"
    inputs = frozenset({"names"})
    reads_answer = True
    Settings = OracleSettings

    def __init__(self, **settings: Any) -> None:
        from unograsp.unobench import UnoBench

        c = self.configure({k: str(v) if k == "bench" else v for k, v in settings.items()})
        self._data = UnoBench(c.bench)
        self._gt = self._data.gt_index(c.split)

    def recorded(self) -> dict[str, Any]:
        return {"reads_answer": True}

    def _relations(self, image_id: int) -> dict:
        from unograsp.obstruction import ObstructionGraph

        return ObstructionGraph.from_edge_rows(self._data.edges(image_id)).edges

    def _one(self, req: Request) -> str:
        from unograsp.traces import write_nlp, write_som

        row = self._gt.get((int(req.image_id), int(req.query_object or -1)))
        if row is None:
            return FailedOutput(f"no GT row for image {req.image_id} object {req.query_object}")
        paths = [list(p) for p in row["occlusion_paths"]]
        relations = self._relations(int(req.image_id))
        if req.setting == "som":
            style = style_from_prompt(req.system_prompt) if self.config.style == "auto" else self.config.style
            return write_som(paths, relations, style=style, answer=sorted(row["top_objects"]))
        if not req.names:
            return FailedOutput(f"no names for image {req.image_id}")
        return write_nlp(paths, relations, req.names, answer=sorted(row["top_objects"]))

    def reason(self, requests: list[Request]) -> list[str]:
        return [self._one(r) for r in requests]
