"""A robot made of drawn shapes: the loop's logic tested without a simulator (and a template for a real arm).

Objects are flat shapes seen from above (:mod:`unograsp.testing.drawn`);
executing a removal takes the shape away, always successfully unless the
object is listed in ``fail``; the operator's reset brings it back.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

from unograsp.robot.interface import Observation, Outcome

MOVED_MM = 50.0  # how far taking an object out moves each object listed in ``moves``


class FakeRobot:
    """Drawn shapes as a bin.

    Args:
        shapes: :class:`unograsp.testing.drawn.Shape` objects or dicts of their fields.
        shape_hw: image (height, width).
        fail: ids whose grasp always fails (to test the failure rules).
        no_candidate: ids for which no grasp is found (closed mode then tries the next named object).
        throws: {id: [ids]}: executing id (successfully) throws those out of the bin.
        moves: {id: [ids]} or {id: {other: mm}}: taking id out moves those (by :data:`MOVED_MM` each, or by
            the mm given) and reports it (``Outcome.displaced_mm``): the extraction truth reads it.
        refuses_pinned: the loop asks the validating truth before each execution (as for a lift).
    """

    reports_displacement = True

    def __init__(self, shapes: Iterable[Mapping[str, Any]], shape_hw: tuple[int, int] = (80, 100),
                 fail: Iterable[int] = (), no_candidate: Iterable[int] = (),
                 throws: Mapping[int, Iterable[int]] | None = None,
                 moves: Mapping[int, Iterable[int]] | None = None, refuses_pinned: bool = False):
        self.shapes = [dict(s) for s in shapes]
        self.hw = shape_hw
        self.fail = set(fail)
        self.no_candidate = set(no_candidate)
        self.throws = {int(k): [int(i) for i in v] for k, v in (throws or {}).items()}
        self.moves = {int(k): {int(i): float(v[i]) if isinstance(v, Mapping) else MOVED_MM for i in v}
                      for k, v in (moves or {}).items()}
        self.refuses_pinned = refuses_pinned
        self._present = {int(s["id"]) for s in self.shapes}
        self.executed: list[int] = []

    def observe(self) -> Observation:
        from unograsp.testing.drawn import view_from_shapes

        view = view_from_shapes(self.hw, [s for s in self.shapes if s["id"] in self._present], scene_id="fake")
        return Observation(rgb=view.rgb, depth=view.depth, instance_map=view.instance_map,
                           intrinsics=view.intrinsics.to_dict(),
                           words={i: (o.category, o.colour, o.shape) for i, o in view.objects.items()}, view=view)

    def execute(self, object_id: int, observation: Observation, key: tuple = ()) -> Outcome:
        self.executed.append(object_id)
        if object_id in self.no_candidate:
            return Outcome(False, object_id, reason="no grasp candidate (fake)", attempts=0, stage="no_candidate")
        if object_id in self.fail:
            return Outcome(False, object_id, reason="slipped (fake)", stage="slipped")
        moved = {i: mm for i, mm in self.moves.get(object_id, {}).items() if i in self._present}
        self._present.discard(object_id)
        thrown = [i for i in self.throws.get(object_id, []) if i in self._present]
        self._present -= set(thrown)
        return Outcome(True, object_id, removed=[object_id, *thrown], dropped=thrown, displaced_mm=moved,
                       disturbance_max_mm=max(moved.values(), default=0.0))

    def extract(self, object_id: int, observation: Observation, key: tuple = ()) -> Outcome:
        """The extraction truth's probe: what taking it out would do (the caller restores the bin); not counted
        in ``executed``."""
        executed = list(self.executed)
        out = self.execute(object_id, observation, key)
        self.executed = executed
        return out

    def save(self) -> frozenset[int]:
        return frozenset(self._present)

    def restore(self, state: frozenset[int]) -> None:
        self._present = set(state)

    def remove(self, object_id: int) -> None:
        self._present.discard(object_id)

    def present(self) -> list[int]:
        return sorted(self._present)
