"""The extraction truth of a stored scene, for a bench's labels (``build --truth extraction``).

The builder labels each view of a robot-ready scene by the very truth
``robot run --truth extraction`` validates its steps by
(:class:`unograsp.robot.truths.ExtractionState`): the scene's stored state
rebuilt in the simulator (:class:`~unograsp.robot.sim.SimRobot`, exactly as
a run's first step sees it) and each object extracted from a scratch copy
of it as the ``lift`` executor would. The builder is handed this class by
its command (it imports nothing of the robot), and makes one per scene:
the views of a scene share its state, so each object is probed once.
"""

from __future__ import annotations

import time
from pathlib import Path


class SceneTruth:
    """The extraction truth of one scene's stored state, probed when asked and kept for all its views.

    Args:
        scene_dir: a robot-ready native scene folder.

    Attributes:
        present: the scene's object ids. probes: extractions made so far. seconds: the time they took
        (building the world included). executor, move_mm: how an object is extracted, and the
        displacement that makes a moved neighbour one of its obstructors.
    """

    executor = "lift"

    def __init__(self, scene_dir: str | Path):
        from unograsp.robot import truths
        from unograsp.robot.sim import SimRobot

        t = time.perf_counter()
        self.move_mm = truths.MOVE_MM
        self.robot = SimRobot(scene_dir, executor=self.executor)
        self.present = set(self.robot.present())
        self.state = truths.ExtractionState(truths.Context(operator=None, obs=None, view=None, target=0,
                                                           probe=self._probe))
        self.probes = 0
        self.seconds = time.perf_counter() - t

    def _probe(self, oid: int):
        """Extract ``oid`` as the lift executor would and put the bin back exactly (the truth's probe)."""
        saved = self.robot.save()
        self.probes += 1
        try:
            return self.robot.extract(oid, None, key=("build", oid))
        finally:
            self.robot.restore(saved)

    def adjacency(self, oid: int) -> dict[int, list[int]]:
        """Object -> its direct obstructors, over ``oid`` and everything above it (acyclic)."""
        t = time.perf_counter()
        try:
            return self.state.adjacency(int(oid))
        finally:
            self.seconds += time.perf_counter() - t

    @property
    def mutual(self) -> list[int]:
        """The objects the mutual-obstruction rule made removable, in the order it chose them."""
        return list(self.state.mutual)
