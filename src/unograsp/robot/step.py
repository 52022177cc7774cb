"""One robot step as a one-image benchmark held in memory: what a reasoner sees, and what the oracle reads.

:class:`StepBench` makes, with the builder's own functions and nothing
written, what ``unograsp build`` would write for the observed view (spec
§1-4): the SoM marks at the builder's label points
(:func:`unograsp.unobench.marks.label_points`, :func:`unograsp.builder.som.draw_marks`),
the builder's names (:func:`~unograsp.builder.naming.assign_names`), the VQA
records of the target (:func:`unograsp.unobench.records.som_record` /
:func:`~unograsp.unobench.records.nlp_record`, the template drawn by
:func:`~unograsp.unobench.records.template_index` for the scenario), and the
arrays as the reader would return them (depth through its uint16 millimetres).
It offers the reader's methods that :func:`unograsp.infer.build_request`
uses, so a step's request is built by ``infer``'s own code, and it is the
oracle's :class:`~unograsp.reasoners.oracle.Answers` (GT row and edges from
the operator's graph). The one file a step may write is the image a model
reasoner opens (``reads_image_file``), byte-identical to the builder's.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from unograsp.scene import View

IMAGE_ID = 0  # a step is a one-image test split: its image is image 0, as in the folder the builder would write
MAX_PATHS = 10_000  # BuildConfig.max_paths


@dataclass(frozen=True)
class _Target:
    """The one field of a query a record without an answer reads (test records carry no answer)."""

    target: int


class StepBench:
    """The observed view of one step as the builder would make it, in memory.

    Args:
        view: the observed view (its objects name the bin's contents; amodal masks are not needed).
        graph: the validating truth's acyclic obstruction graph (what the oracle answers from), or None when
            the operator knows none (a human).
        image_graph: the image truth's graph (what ``oracle-image`` answers from); default ``graph``.
        root: where the step's image file goes if a reasoner opens one (not created otherwise).
        scenario_id, seed, style: the scene id, build seed and SoM style the builder would be given.
    """

    def __init__(self, view: View, graph, root: Path, scenario_id: str, seed: int = 0, style: str = "ratio_only",
                 image_graph=None):
        from unograsp.builder import naming
        from unograsp.unobench.marks import label_points

        self.view, self.graph, self.root = view, graph, Path(root)
        self.graphs = {"truth": graph, "image": graph if image_graph is None else image_graph}
        self.seconds_written = 0.0  # writing the image file a model reasoner opens (once per step)
        self.scenario_id, self.seed, self.style = scenario_id, seed, style
        self.points = label_points(view.instance_map, view.object_ids)
        words = {i: (o.category, o.colour, o.shape) for i, o in view.objects.items()}
        names = naming.assign_names(words, self.points)
        self._names = {int(i): (names[i], (int(self.points[i][0]), int(self.points[i][1]))) for i in sorted(names)}

    # ------------------------------------------------------------ records
    def record(self, target: int, setting: str) -> dict | None:
        """The target's test record in ``setting`` as the builder writes it (None: the builder would have none).

        The builder gives a query to every named object, so the target has a
        record exactly when it has a visible pixel (a label point and a name).
        """
        from unograsp.unobench import records

        if int(target) not in self._names:
            return None
        t = records.template_index(self.seed, self.scenario_id, 0, int(target))
        q = _Target(int(target))
        if setting == "som":
            return records.som_record(IMAGE_ID, q, t, {}, self.style, False)
        return records.nlp_record(IMAGE_ID, q, t, {}, self._names, False)

    def write_image(self, record: dict) -> Path:
        """The record's image file under ``root`` (the builder's PNG bytes), written once."""
        from unograsp.scene import encode_png

        import time

        rel = record["image"][0]
        path = self.root / rel
        if not path.is_file():
            t = time.perf_counter()
            path.parent.mkdir(parents=True, exist_ok=True)
            som = rel.startswith("images_som")
            from unograsp.runs import write_bytes_atomic

            write_bytes_atomic(path, encode_png(self.image(IMAGE_ID, som=som)), durable=False)
            self.seconds_written += time.perf_counter() - t  # the loop counts it as observing, not reasoning
        return path

    # ------------------------------------------------------------ what UnoBench offers build_request
    def names(self, image_id: int) -> dict[int, tuple[str, tuple[int, int]]]:
        return dict(self._names)

    def image(self, image_id: int, som: bool = False) -> np.ndarray:
        """RGB uint8 (with the builder's SoM marks when ``som``)."""
        return self._som if som else self.view.rgb

    @cached_property
    def _som(self) -> np.ndarray:
        from unograsp.builder.som import draw_marks

        return draw_marks(self.view.rgb, self.points)

    def depth(self, image_id: int) -> np.ndarray | None:
        """Metres as the bench reader returns them: the builder's uint16 millimetres, back to float32."""
        if self.view.depth is None:
            return None
        from unograsp.unobench.writer import depth_mm

        return depth_mm(self.view.depth).astype(np.float32) / np.float32(1000.0)

    def instance_map(self, image_id: int) -> np.ndarray:
        return np.asarray(self.view.instance_map).astype(np.int32, copy=False)  # the annotations/ .npy dtype

    def camera(self, image_id: int):
        from unograsp.scene import Intrinsics

        return Intrinsics.from_dict(self.view.intrinsics.to_dict()) if self.view.intrinsics is not None else None

    # ------------------------------------------------------------ what the oracle reads (Answers)
    def gt_row(self, image_id: int, query_object: int, source: str = "truth") -> dict | None:
        """The spec §4 GT row of the target in the ``source`` graph (``truth``: the validating one; ``image``)
        (None without a graph or a name)."""
        if int(image_id) != IMAGE_ID or int(query_object) not in self._names:
            return None
        return self.row_of(int(query_object), source)

    def row_of(self, target: int, source: str = "truth") -> dict | None:
        """The GT row of object ``target`` in the ``source`` graph, whether it has a name or not (None: no graph
        or no such node)."""
        graph = self.graphs[source]
        if graph is None:
            return None
        from unograsp.query import ViewQueries

        try:
            q = ViewQueries(graph.obstructed_by_map(), max_paths=MAX_PATHS).query(int(target))
        except ValueError:  # not a node of the graph
            return None
        return json.loads(json.dumps(q.to_gt_row(IMAGE_ID, self.scenario_id, 0)))  # as read back from the file

    def relations(self, image_id: int, source: str = "truth") -> dict:
        """The ``source`` graph's edges as the oracle reads them from the edge table."""
        from unograsp.obstruction import ObstructionGraph

        graph = self.graphs[source]
        if graph is None:
            return {}
        return ObstructionGraph.from_edge_rows(json.loads(json.dumps(graph.to_rows(self.scenario_id, 0)))).edges

    def request(self, target: int, setting: str, reasoner: Any):
        """The ``infer`` request of the target for ``reasoner`` (None when the builder would have no record)."""
        from unograsp.infer import build_request

        rec = self.record(target, setting)
        if rec is None:
            return None
        if getattr(reasoner, "reads_image_file", True):
            self.write_image(rec)
        return build_request(self, rec, setting, frozenset(getattr(reasoner, "inputs", frozenset())))


class StepAnswers:
    """The oracle's answers for whatever step is current: the loop points it at each :class:`StepBench`.

    Args:
        source: ``truth`` (the truth that validates the run: the oracle) or ``image`` (the image truth,
            whatever validates: ``oracle-image``, the paper's GT oracle, for comparison).
    """

    def __init__(self, source: str = "truth") -> None:
        self.step: StepBench | None = None
        self.source = source

    def gt_row(self, image_id: int, query_object: int) -> dict | None:
        return None if self.step is None else self.step.gt_row(image_id, query_object, self.source)

    def relations(self, image_id: int) -> dict:
        return {} if self.step is None else self.step.relations(image_id, self.source)
