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

Segmenters of :data:`unograsp.sim.segmenter.RELABELLED` (``realistic``)
number the segments afresh at every frame, as a model does: the ids of one
step say nothing about the next. The frame's mapping (``segments``) is what
the operator keeps: the truth, the judging and the executor work in object
ids, and the oracle answers in the step's segment ids like any reasoner.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from unograsp.robot.interface import Observation
from unograsp.robot.step import IMAGE_ID, StepBench
from unograsp.scene import Intrinsics, ObjectInstance, View
from unograsp.sim import segmenter
from unograsp.sim.segmenter import segment_of, stands_for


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
        from unograsp.sim.segmenter import RELABELLED

        obs = self.robot.observe()
        ideal = View(scene_id=self.key, view_id=0, instance_map=np.asarray(obs.instance_map), rgb=obs.rgb,
                     depth=obs.depth, intrinsics=Intrinsics.from_dict(obs.intrinsics),
                     objects=obs.view.objects if obs.view is not None else {})
        seed = perception_seed(self.key, frame_digest(obs))
        seen, mapping = degrade_view(ideal, self.perception, seed,
                                     relabel=self.perception.segmenter in RELABELLED)
        words = {s: obs.words[stands_for(s, mapping)] for s in mapping if stands_for(s, mapping) in obs.words}
        return PerceivedObservation(rgb=obs.rgb, depth=seen.depth, instance_map=seen.instance_map,
                                    intrinsics=dict(obs.intrinsics), camera_pose=obs.camera_pose, words=words,
                                    view=obs.view, segments=mapping, perception=self.perception.name)

    def execute(self, object_id: int, observation: Observation, key: tuple = ()) -> Any:
        """The wrapped robot's execution of an object, its grasp sampler reading the frame in object ids."""
        return self.robot.execute(object_id, in_object_ids(observation), key=key)

    def extract(self, object_id: int, observation: Observation, key: tuple = ()) -> Any:
        """The wrapped robot's extraction probe (its execution when it has none), in object ids."""
        extract = getattr(self.robot, "extract", None) or self.robot.execute
        return extract(object_id, in_object_ids(observation), key=key)


def frame_digest(obs: Observation) -> str:
    """SHA-256 of a frame's depth and instance map bytes: the key of the bin state it shows."""
    h = hashlib.sha256()
    for arr in (obs.depth, obs.instance_map):
        a = np.ascontiguousarray(arr)
        h.update(str((a.dtype.str, a.shape)).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def frame_key(scenario_id: str, seed: int = 0) -> str:
    """What names a run's frames: the scenario id, and the run's seed when it is not 0.

    So ``robot run --seeds K`` draws K observations of each bin state (the
    perception's own noise enters the interval), while every reasoner of one
    run, and a resumed run, sees the same one. Seed 0 keys by the scenario id
    alone, as runs did before the seed was part of the key.
    """
    return str(scenario_id) if int(seed) == 0 else f"{scenario_id}#seed{int(seed)}"


def wrap(robot: Any, perception: str, key: str) -> Any:
    """``robot`` itself under ideal perception, else a :class:`PerceivedRobot`."""
    from unograsp.sim.perception import parse_perception

    p = parse_perception(perception)
    return robot if p.is_ideal else PerceivedRobot(robot, p, key)


def in_object_ids(obs: Observation) -> Observation:
    """The frame with each segment's pixels under the id of the object it stands for (what an executor
    handed an object id reads: the segmenter's mask of that object); a frame without a mapping as it is."""
    import dataclasses

    segments = getattr(obs, "segments", None)
    if not segments or all(stands_for(s, segments) == s for s in segments):
        return obs
    seg = np.asarray(obs.instance_map)
    lut = np.zeros(max(segments) + 1, dtype=np.int64)
    for s in segments:
        lut[s] = stands_for(s, segments)
    inst = np.where((seg > 0) & (seg < lut.size), lut[np.clip(seg, 0, lut.size - 1)], 0).astype(np.int32)
    words = {stands_for(s, segments): w for s, w in obs.words.items() if s in segments}
    return dataclasses.replace(obs, instance_map=inst, words=words)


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
    """The segment a user points at for ``target``: its own segment, else the largest that covers it.

    Segments that stand for the target (its own, its split parts, a relabelled
    one) come before a merged segment that stands for another object. A
    missed target has no segment: ``target`` itself is returned (it has no
    mark, so the step has no request, as for a target out of view).
    """
    return segment_of(target, getattr(obs, "segments", None), obs.instance_map)


def object_ids(ids: list[int], obs: Observation) -> list[int]:
    """An answer's segment ids as object ids (:func:`unograsp.sim.segmenter.object_ids`, the rule a bench's
    evaluation uses too)."""
    return segmenter.object_ids(ids, getattr(obs, "segments", None))


def step_bench(obs: Observation, graph: Any, root: Path, scenario_id: str, seed: int = 0,
               style: str = "ratio_only", image_graph: Any = None) -> Any:
    """The step's in-memory benchmark, built from what the reasoner may see (:func:`reasoner_view`).

    ``graph`` is the validating truth's graph, ``image_graph`` the image truth's (what ``oracle-image``
    answers from).

    Under a perception model its requests name the target's segment
    (:func:`target_segment`); the operator's graph stays in object ids.
    """
    if not getattr(obs, "segments", None):
        return StepBench(reasoner_view(obs), graph, root, scenario_id, seed, style, image_graph=image_graph)
    return PerceivedStep(obs, graph, root, scenario_id, seed, style, image_graph=image_graph)


class PerceivedStep(StepBench):
    """A step under a perception model: the question names the target's segment (:func:`target_segment`),
    and what the oracle reads (the operator's GT row and edges, in object ids) comes in the step's segment
    ids, as any reasoner answers; the loop maps every answer back (:func:`object_ids`).

    Args:
        obs: the degraded observation (its ``segments`` mapping); the rest as :class:`StepBench`.
    """

    def __init__(self, obs: Observation, graph, root: Path, scenario_id: str, seed: int = 0,
                 style: str = "ratio_only", image_graph=None):
        super().__init__(reasoner_view(obs), graph, root, scenario_id, seed, style, image_graph=image_graph)
        self.obs = obs
        self.asked: dict[int, int] = {}  # segment named in a question -> the object the operator asked about

    def request(self, target: int, setting: str, reasoner: Any):
        seg = target_segment(self.obs, int(target))
        self.asked[seg] = int(target)
        return super().request(seg, setting, reasoner)

    def gt_row(self, image_id: int, query_object: int, source: str = "truth") -> dict | None:
        if int(image_id) != IMAGE_ID or int(query_object) not in self._names:
            return None
        segments = self.obs.segments
        target = self.asked.get(int(query_object))
        if target is None:  # asked directly (not through request): the object the segment stands for
            target = stands_for(int(query_object), segments) if int(query_object) in segments else int(query_object)
        row = self.row_of(target, source)
        if row is None:
            return None
        row["query_object"] = int(query_object)
        row["occlusion_paths"] = [self._segments(p) for p in row["occlusion_paths"]]
        row["top_objects"] = self._segments(row["top_objects"])
        row["depends_on"] = self._segments(row["depends_on"])
        return row

    def relations(self, image_id: int, source: str = "truth") -> dict:
        out: dict = {}
        for (b, a), edge in super().relations(image_id, source).items():
            sb, sa = target_segment(self.obs, int(b)), target_segment(self.obs, int(a))
            if sb != sa:  # two objects of one merged segment: no edge between segments
                out.setdefault((sb, sa), edge)
        return out

    def _segments(self, ids) -> list[int]:
        """Object ids as the segments a user points at (each once, in order)."""
        return list(dict.fromkeys(target_segment(self.obs, int(i)) for i in ids))
