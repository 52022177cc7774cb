"""From an observation to its truth, and from a reasoner's answer back to object ids.

What a reasoner sees is made in memory by the builder's own functions
(:mod:`unograsp.robot.step`). The truth the simulated operator gives
(:class:`unograsp.robot.operators.SimOperator`) is the current obstruction
graph under the builder's rules (:func:`unograsp.obstruction.compute_graph`,
edges of at least 1 %), and the target's top set from :mod:`unograsp.query`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from unograsp.obstruction import compute_graph
from unograsp.query import ViewQueries
from unograsp.scene import ObjectInstance, View

MIN_EDGE_RATIO = 0.01


@dataclass(frozen=True)
class Truth:
    """The target's situation in the current state.

    Attributes:
        tops: the objects that may be removed now (the target itself when it is free).
        ancestors: everything the target transitively depends on.
        k_min, k_max: shortest and longest removal chains. difficulty: spec §2 level.
        cyclic: the view's graph had a cycle, broken at its lightest edge (:func:`current_graph`).
    """

    tops: tuple[int, ...]
    ancestors: tuple[int, ...]
    k_min: int
    k_max: int
    difficulty: str
    cyclic: bool = False

    @property
    def free(self) -> bool:
        return not self.ancestors


def view_of(obs, scene_id: str = "robot", view_id: int = 0) -> View:
    """The observation as a :class:`View` (its own full view when the operator has one)."""
    if obs.view is not None:
        return obs.view
    from unograsp.scene import Intrinsics

    objects = {i: ObjectInstance(i, category=c, colour=col, shape=s) for i, (c, col, s) in obs.words.items()}
    return View(scene_id=scene_id, view_id=view_id, instance_map=obs.instance_map, rgb=obs.rgb, depth=obs.depth,
                intrinsics=Intrinsics.from_dict(obs.intrinsics), objects=objects)


def current_graph(view: View):
    """The obstruction graph under the builder's rules, made acyclic; (graph, edges cut).

    The builder drops a view with a cycle; a robot cannot drop the bin in front
    of it. A cycle (two objects each hiding a little of the other) is broken
    at its lightest edge, again until none is left, so that the truth, the
    oracle's GT and the validation always agree on one answer.
    """
    graph = compute_graph(view, min_edge_ratio=MIN_EDGE_RATIO)
    cut = 0
    while (cycle := graph.find_cycle()) is not None:
        keys = [(cycle[k], cycle[(k + 1) % len(cycle)]) for k in range(len(cycle))]
        del graph.edges[min(keys, key=lambda k: (graph.edges[k].ratio, k))]
        cut += 1
    return graph, cut


def truth(graph, target: int, cut: int = 0) -> Truth:
    """The target's top set and chain lengths in an acyclic graph (from :func:`current_graph`)."""
    q = ViewQueries(graph.obstructed_by_map()).query(target)
    return Truth(tuple(q.tops), tuple(q.ancestors), q.k_min, q.k_max, q.difficulty, cyclic=cut > 0)


def predicted_ids(text: str, setting: str, target: int, instance_map: np.ndarray) -> list[int]:
    """The object ids an answer names (NLP points read on the instance map; 0 = bin or a miss)."""
    from unograsp.traces import parse_nlp, parse_som, point_id

    out = parse_som(text, target) if setting == "som" else parse_nlp(text, target, instance_map)
    if not out.ok:
        return []
    if setting == "nlp" and any(point_id(instance_map, x, y) == 0 for x, y in out.answer_points):
        return [0] + list(out.answer)  # a point on the bin: the parser drops it, the operator must not
    return list(dict.fromkeys(int(i) for i in out.answer))
