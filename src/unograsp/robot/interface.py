"""What a robot offers the step-wise loop, and what its operator does.

A real set-up implements :class:`Robot` with a camera, a segmenter (the
instance map) and a grasp planner (docs/ROBOT.md sketches a ROS 2 adapter);
:mod:`unograsp.robot.robots` finds it by name (``--robot``). The simulated
bin (:mod:`unograsp.robot.sim`), a recorded episode
(:mod:`unograsp.robot.replay`) and the test fake (:mod:`unograsp.robot.fake`)
are the implementations here; they can also reset their bin in software
(:class:`SoftwareBin`). The loop also needs an :class:`Operator`, who knows
the truth, judges each prediction, puts the bin back after a try (paper
mode) and removes the correct obstructor: :mod:`unograsp.robot.operators`
has the simulated one and the person at the terminal.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np


@dataclass
class Observation:
    """One RGB-D frame of the bin with its visible instance map.

    Attributes:
        rgb: HxWx3 uint8. depth: HxW float32 metres (0 = invalid).
        instance_map: HxW int32 visible ids (0 = background or bin), the segmenter's output.
        intrinsics: fx, fy, cx, cy, width, height. camera_pose: 4x4 camera-to-world (OpenCV).
        words: {id: (category, colour, shape)} of the segmented objects, for naming.
        view: a full :class:`unograsp.scene.View` with amodal masks when the
            operator knows them (simulation); the loop computes the truth from it.
    """

    rgb: np.ndarray
    depth: np.ndarray
    instance_map: np.ndarray
    intrinsics: dict[str, float]
    camera_pose: np.ndarray | None = None
    words: dict[int, tuple[str | None, str | None, str | None]] = field(default_factory=dict)
    view: Any = None


STILL = ("pinned", "no_candidate", "unplannable")  # the stages of an execution in which the hand never moved


@dataclass
class Outcome:
    """What one execution did.

    Attributes:
        success: the object ended lifted (lift: welded up; grasp: >= 10 cm up, held between the jaws).
        object_id: what was taken. removed: ids that left the bin (the object, and anything dragged out).
        disturbance_max_mm: the largest displacement of any other object during the motion.
        disturbance_settled_mm: the largest displacement of any other object after settling.
        attempts: grasp attempts made (1 for lift). reason: why it failed, when it did.
        stage: what failed, when it did: ``no_candidate`` (no grasp found), ``slipped`` (tried, not held),
            ``pinned`` (others rest on it or move with it, lift), ``unplannable`` (the arm cannot execute).
        dropped: objects that left the bin without being held (thrown or dragged out), the object itself
            included when a failed grasp threw it out: they are no longer present.
        seconds: wall time of the execution.
        displaced_mm: {id: mm} the peak displacement of each other object that moved more than 1 mm (against
            a do-nothing run of the bin), what the maxima above reduce; the extraction truth reads it
            (:mod:`unograsp.robot.truths`).
    """

    success: bool
    object_id: int
    removed: list[int] = field(default_factory=list)
    disturbance_max_mm: float = 0.0
    disturbance_settled_mm: float = 0.0
    attempts: int = 1
    reason: str | None = None
    seconds: float = 0.0
    stage: str | None = None
    dropped: list[int] = field(default_factory=list)
    displaced_mm: dict[int, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        # A logged outcome comes back from JSON with string keys.
        self.displaced_mm = {int(k): float(v) for k, v in (self.displaced_mm or {}).items()}

    @property
    def hand_moved(self) -> bool:
        """Whether the hand (or the lift) moved at all: not for a refused lift (``pinned``), a grasp with no
        candidate, or one the arm could not plan (the disturbance is averaged over the others alone)."""
        return self.success or (self.attempts > 0 and self.stage not in STILL)

    def to_dict(self) -> dict[str, Any]:
        return {"success": self.success, "object_id": self.object_id, "removed": list(self.removed),
                "disturbance_max_mm": round(self.disturbance_max_mm, 3),
                "disturbance_settled_mm": round(self.disturbance_settled_mm, 3),
                "attempts": self.attempts, "reason": self.reason, "stage": self.stage, "dropped": list(self.dropped),
                "displaced_mm": {str(k): round(v, 2) for k, v in sorted(self.displaced_mm.items())}}


@runtime_checkable
class Robot(Protocol):
    """The narrow interface a real arm implements."""

    def observe(self) -> Observation:
        """One frame of the bin as it is now (arm out of view)."""
        ...

    def execute(self, object_id: int, observation: Observation, key: tuple = ()) -> Outcome:
        """Take the object out of the bin (grasp or lift), using the observation it was chosen on.

        ``key`` names the execution independently of who asked for it (suite seed, scenario, episode kind,
        step, object id): a simulated robot seeds its randomness from it (and the attempt number), so the
        same execution from the same state gives the same outcome whatever reasoners run; a real one may
        ignore it.
        """
        ...


@runtime_checkable
class SoftwareBin(Protocol):
    """What a robot whose bin can be reset by software adds (a simulator, a replay)."""

    def save(self) -> Any:
        """A handle for the bin as it is now."""
        ...

    def restore(self, state: Any) -> None:
        """Put everything back as it was at ``state``."""
        ...

    def remove(self, object_id: int) -> None:
        """Take one object out of the bin (the operator's hand) and let the rest settle."""
        ...

    def present(self) -> list[int]:
        """The ids still in the bin."""
        ...


@runtime_checkable
class Operator(SoftwareBin, Protocol):
    """The person (or simulator) who knows the truth, judges, resets the bin and removes the right object."""

    #: Whether a person answers (the loop then never asks twice about a logged step).
    asks_person: bool

    def look(self, obs: Observation, view: Any, target: int) -> tuple[Any, Any]:
        """The target's :class:`~unograsp.robot.observe.Truth` now, and the obstruction graph (None if unknown)."""
        ...

    def judge(self, ids: list[int], truth: Any, present: list[int], target: int, who: str = "") -> str | None:
        """Why a prediction is not a valid next removal (None when it is)."""
        ...
