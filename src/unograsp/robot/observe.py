"""From an observation to its truth, and from a reasoner's answer back to object ids.

What a reasoner sees is made in memory by the builder's own functions
(:mod:`unograsp.robot.step`). The image truth the simulated operator gives
(:class:`unograsp.robot.operators.SimOperator`) is the current obstruction
graph under the builder's rules (:func:`unograsp.obstruction.compute_graph`,
edges of at least ``--min-overlap``, 1 % by default), and the target's top
set from :mod:`unograsp.query`; the physics truth (:func:`physics_truth`)
reads the simulator's support graph (:mod:`unograsp.robot.physical`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from unograsp.difficulty import LEVELS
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


def removal_level(removals: int) -> str:
    """The level of a target by the removals it actually needs: 0 No-Occ, 1 Easy, 2 Medium, 3 or more Hard.

    The builder's level (spec §2) reads k_min and the number of paths; a robot
    pays for every obstructor it must take out, so the robot tables group
    episodes by this count under the truth that validates.
    """
    return LEVELS[min(removals, 3)]  # No-Occ, Easy, Medium, Hard


def current_graph(view: View, min_overlap: float = MIN_EDGE_RATIO):
    """The obstruction graph under the builder's rules, made acyclic; (graph, edges cut).

    The builder drops a view with a cycle; a robot cannot drop the bin in front
    of it. A cycle (two objects each hiding a little of the other) is broken
    at its lightest edge, again until none is left, so that the truth, the
    oracle's GT and the validation always agree on one answer.
    """
    graph = compute_graph(view, min_edge_ratio=min_overlap)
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


def physics_graph(obstructions: dict[int, dict[int, dict]]) -> tuple[dict[int, list[int]], int]:
    """The simulator's graph (B -> {A: why}, :mod:`unograsp.robot.physical`) made acyclic: (B -> [A], edges cut).

    A cycle (two objects pressing on each other) is broken at its weakest edge, as for the image graph.
    """
    from unograsp.obstruction import find_cycle
    from unograsp.robot.physical import weight

    adj = {b: dict(w) for b, w in obstructions.items()}
    cut = 0
    while (cycle := find_cycle({b: list(w) for b, w in adj.items()})) is not None:
        keys = [(cycle[k], cycle[(k + 1) % len(cycle)]) for k in range(len(cycle))]
        # find_cycle walks node -> successors, here B -> its obstructors: the edge (b, a) is adj[b][a].
        b, a = min(keys, key=lambda k: (weight(adj[k[0]][k[1]]), k))
        del adj[b][a]
        cut += 1
    return {b: sorted(w) for b, w in adj.items()}, cut


def physics_truth(obstructions: dict[int, dict[int, dict]], target: int) -> Truth:
    """The target's truth from the simulator's graph (B -> {A: why}, :mod:`unograsp.robot.physical`)."""
    adj, cut = physics_graph(obstructions)
    q = ViewQueries(adj).query(target)
    return Truth(tuple(q.tops), tuple(q.ancestors), q.k_min, q.k_max, q.difficulty, cyclic=cut > 0)


def truth_dict(tr: Truth) -> dict:
    """A truth as logged in a step row."""
    return {"tops": list(tr.tops), "ancestors": list(tr.ancestors), "free": tr.free, "cyclic": tr.cyclic,
            "removals": len(tr.ancestors), "level": removal_level(len(tr.ancestors))}


def predicted_ids(text: str, setting: str, target: int, instance_map: np.ndarray) -> list[int]:
    """The object ids an answer names (NLP points read on the instance map; 0 = bin or a miss)."""
    from unograsp.traces import parse_nlp, parse_som, point_id

    out = parse_som(text, target) if setting == "som" else parse_nlp(text, target, instance_map)
    if not out.ok:
        return []
    if setting == "nlp" and any(point_id(instance_map, x, y) == 0 for x, y in out.answer_points):
        return [0] + list(out.answer)  # a point on the bin: the parser drops it, the operator must not
    return list(dict.fromkeys(int(i) for i in out.answer))
