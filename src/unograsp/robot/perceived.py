"""The one seam between what the robot's camera gives and what the reasoner sees (``--sensor``, ``--segmenter``).

:class:`PerceivedRobot` wraps any robot: every :meth:`~PerceivedRobot.observe`
degrades the frame's depth and instance map with a sensor and a segmenter
model (:mod:`unograsp.sim.perception`), seeded from the frame itself (a
SHA-256 of the scenario id and the ideal frame's bytes: the same bin state
gives the same observation whoever asks, in any order, on any machine).
The operator keeps the ideal view (``obs.view``) for the truth.

The reasoner's request is built only from the observation
(:func:`reasoner_view`, never ``obs.view``); its target is the segment
that holds the target object (:func:`target_segment`), and the segment ids
of its answer are mapped back to object ids (:func:`object_ids`) before the
operator judges it.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from unograsp.robot.interface import Observation
from unograsp.scene import Intrinsics, ObjectInstance, View


@dataclass
class PerceivedObservation(Observation):
    """An observation degraded by a perception model.

    Attributes:
        segments: {segment id: the true object ids it covers} of ``instance_map``.
        perception: the perception's name.
    """

    segments: dict[int, tuple[int, ...]] | None = None
    perception: str = "ideal"


class PerceivedRobot:
    """A robot whose observations pass through a sensor and a segmenter model.

    Everything but :meth:`observe` (execute, save, restore, remove, present,
    and any attribute) is the wrapped robot's own.

    Args:
        robot: the robot to wrap.
        perception: a :class:`~unograsp.sim.perception.Perception` or its name.
        key: what names the run's frames (the scenario id); the frame's bytes are added.
    """

    def __init__(self, robot: Any, perception: Any, key: str = ""):
        from unograsp.sim.perception import Perception, parse_perception

        self.robot = robot
        self.perception = perception if isinstance(perception, Perception) else parse_perception(perception)
        self.key = str(key)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.robot, name)

    def __setattr__(self, name: str, value: Any) -> None:
        if name in ("robot", "perception", "key"):
            object.__setattr__(self, name, value)
        else:  # settings such as ``films`` or ``render_rgb`` belong to the wrapped robot
            setattr(self.robot, name, value)

    def observe(self) -> PerceivedObservation:
        """The wrapped robot's frame, as the modelled camera and segmenter give it."""
        from unograsp.sim.perception import degrade_view, perception_seed

        obs = self.robot.observe()
        ideal = View(scene_id=self.key, view_id=0, instance_map=np.asarray(obs.instance_map), rgb=obs.rgb,
                     depth=obs.depth, intrinsics=Intrinsics.from_dict(obs.intrinsics),
                     objects=obs.view.objects if obs.view is not None else {})
        seed = perception_seed(self.key, frame_digest(obs))
        seen, mapping = degrade_view(ideal, self.perception, seed)
        words = {s: obs.words[_own(s, mapping)] for s in mapping if _own(s, mapping) in obs.words}
        return PerceivedObservation(rgb=obs.rgb, depth=seen.depth, instance_map=seen.instance_map,
                                    intrinsics=dict(obs.intrinsics), camera_pose=obs.camera_pose, words=words,
                                    view=obs.view, segments=mapping, perception=self.perception.name)


def frame_digest(obs: Observation) -> str:
    """SHA-256 of a frame's depth and instance map bytes: the key of the bin state it shows."""
    h = hashlib.sha256()
    for arr in (obs.depth, obs.instance_map):
        a = np.ascontiguousarray(arr)
        h.update(str((a.dtype.str, a.shape)).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def wrap(robot: Any, perception: str, key: str) -> Any:
    """``robot`` itself under ideal perception, else a :class:`PerceivedRobot`."""
    from unograsp.sim.perception import parse_perception

    p = parse_perception(perception)
    return robot if p.is_ideal else PerceivedRobot(robot, p, key)


def _own(segment: int, mapping: dict[int, tuple[int, ...]]) -> int:
    """The object a segment stands for: its own id when it covers that object, else its one object."""
    ids = mapping.get(segment, (segment,))
    return segment if segment in ids else ids[0]


def reasoner_view(obs: Observation, scene_id: str = "robot", view_id: int = 0) -> View:
    """The view a reasoner may see: the observation's pixels and words only (never ``obs.view``).

    The objects are the observation's segments, with the words the segmenter
    would report; no amodal mask or object depth reaches the request.
    """
    objects = {int(i): ObjectInstance(int(i), category=c, colour=col, shape=s) for i, (c, col, s) in obs.words.items()}
    # Segments without words (a real segmenter names nothing) still get a mark.
    for i in np.unique(obs.instance_map).tolist():
        if i != 0 and int(i) not in objects:
            objects[int(i)] = ObjectInstance(int(i))
    return View(scene_id=scene_id, view_id=view_id, instance_map=np.asarray(obs.instance_map), rgb=obs.rgb,
                depth=obs.depth, intrinsics=Intrinsics.from_dict(obs.intrinsics), objects=objects)


def target_segment(obs: Observation, target: int) -> int:
    """The segment a user points at for ``target``: its own id, else the largest segment that covers it.

    A missed target has no segment: ``target`` itself is returned (it has no
    mark, so the step has no request, as for a target out of view).
    """
    segments = getattr(obs, "segments", None)
    if not segments or target in segments:
        return target
    holders = [s for s, ids in segments.items() if target in ids]
    if not holders:
        return target
    areas = {s: int(np.count_nonzero(np.asarray(obs.instance_map) == s)) for s in holders}
    return max(holders, key=lambda s: (areas[s], -s))


def object_ids(ids: list[int], obs: Observation) -> list[int]:
    """An answer's segment ids as object ids (a split part as its object; 0 and unknown ids stay)."""
    segments = getattr(obs, "segments", None)
    if not segments:
        return list(ids)
    return list(dict.fromkeys(_own(int(i), segments) if int(i) in segments else int(i) for i in ids))


def step_bench(obs: Observation, graph: Any, root: Path, scenario_id: str, seed: int = 0,
               style: str = "ratio_only") -> Any:
    """The step's in-memory benchmark, built from what the reasoner may see (:func:`reasoner_view`).

    Under a perception model its requests name the target's segment
    (:func:`target_segment`); the operator's graph stays in object ids.
    """
    from unograsp.robot.step import StepBench

    class _Perceived(StepBench):
        def request(self, target: int, setting: str, reasoner: Any):
            return super().request(target_segment(obs, int(target)), setting, reasoner)

    cls = _Perceived if getattr(obs, "segments", None) else StepBench
    return cls(reasoner_view(obs), graph, root, scenario_id, seed, style)
