"""A perception choice (sensor model + segmenter model) and how it degrades a view.

``Perception`` names what a run's reasoner sees: ``ideal`` (the renderer's own
depth and instance map), a sensor model from :mod:`.sensor`, a segmenter model
from :mod:`.segmenter`, or both (``stereo+ragged``). The labels of a view never
change: :func:`degrade_view` replaces only the observation (depth and visible
instance map) and keeps the objects' amodal masks, depths and words.

Seeds come from :func:`perception_seed`, a SHA-256 of the keys (scene id, view,
step), so the same scene and view degrade to the same bytes on every machine
and in every process. Nothing here imports MuJoCo.
"""

from __future__ import annotations

import dataclasses
import hashlib
from dataclasses import dataclass

import numpy as np

from unograsp.sim.segmenter import SEGMENTERS, degrade_instances
from unograsp.sim.sensor import SENSORS, degrade_depth


@dataclass(frozen=True)
class Perception:
    """A sensor model and a segmenter model, by name.

    Attributes:
        sensor: a key of :data:`unograsp.sim.sensor.SENSORS`.
        segmenter: one of :data:`unograsp.sim.segmenter.SEGMENTERS`.
    """

    sensor: str = "ideal"
    segmenter: str = "ideal"

    def __post_init__(self) -> None:
        if self.sensor not in SENSORS:
            raise ValueError(f"unknown sensor {self.sensor!r} (known: {', '.join(SENSORS)})")
        if self.segmenter not in SEGMENTERS:
            raise ValueError(f"unknown segmenter {self.segmenter!r} (known: {', '.join(SEGMENTERS)})")

    @property
    def is_ideal(self) -> bool:
        return self.sensor == "ideal" and self.segmenter == "ideal"

    @property
    def name(self) -> str:
        """``ideal``, ``stereo``, ``ragged`` or ``stereo+ragged``: the parts that are not ideal."""
        parts = [p for p in (self.sensor, self.segmenter) if p != "ideal"]
        return "+".join(parts) or "ideal"

    def to_dict(self) -> dict[str, str]:
        return {"sensor": self.sensor, "segmenter": self.segmenter}


IDEAL = Perception()


def parse_perception(text: str) -> Perception:
    """The perception a name such as ``ideal``, ``stereo``, ``ragged`` or ``stereo+ragged`` stands for.

    Raises:
        ValueError: a part names neither a sensor nor a segmenter, or two parts name the same kind.
    """
    sensor = segmenter = None
    for part in (p.strip() for p in str(text).split("+")):
        if part == "ideal":
            continue
        if part in SENSORS and sensor is None:
            sensor = part
        elif part in SEGMENTERS and segmenter is None:
            segmenter = part
        else:
            known = sorted(set(SENSORS) | set(SEGMENTERS))
            raise ValueError(f"perception {text!r}: {part!r} is not a sensor or segmenter here, or comes twice "
                             f"(known: {', '.join(known)}; join a sensor and a segmenter with '+')")
    return Perception(sensor or "ideal", segmenter or "ideal")


def perception_seed(*keys: object) -> int:
    """A 64-bit seed from the keys (e.g. scene id, view id, step): stable across machines and processes.

    Each key is written as its ``str``, separated by a unit separator, and
    hashed with SHA-256 (never Python's ``hash()``, which changes per process).
    """
    text = "\x1f".join(str(k) for k in keys)
    return int.from_bytes(hashlib.sha256(text.encode("utf-8")).digest()[:8], "big")


def degrade_view(view, perception: Perception, seed: int, relabel: bool = False):
    """The view as ``perception`` observes it, and the segment -> object ids mapping.

    The returned view is a copy whose ``depth`` and ``instance_map`` are the
    degraded observation; objects (amodal masks, object depths, words), RGB,
    intrinsics and pose are the same objects as in ``view``. Its ``meta``
    gains ``perception`` (the name). The sensor and the segmenter draw from
    separate seeds derived from ``seed``.

    Args:
        view: a :class:`unograsp.scene.View`.
        perception: the models to apply.
        seed: e.g. ``perception_seed(scene_id, view_id)``.
        relabel: the segments get the segmenter's own ids (:func:`unograsp.sim.segmenter.degrade_instances`).

    Returns:
        (view, {segment id: true object ids}) with the identity mapping for an ideal segmenter.
    """
    depth = view.depth
    if perception.sensor != "ideal" and depth is not None:
        intr = view.intrinsics
        if intr is None:
            raise ValueError(f"scene {view.scene_id} view {view.view_id}: a sensor model needs intrinsics")
        depth = degrade_depth(perception.sensor, depth, view.rgb, intr.fx, intr.fy, intr.cx, intr.cy,
                              perception_seed(seed, "sensor"))
    visible = None
    if view.objects:
        visible = {oid: view.visible_fraction(oid) for oid in view.objects}
    seg, mapping = degrade_instances(perception.segmenter, view.instance_map, view.rgb, view.depth,
                                     perception_seed(seed, "segmenter"), visible, relabel=relabel)
    meta = dict(view.meta)
    if not perception.is_ideal:
        meta["perception"] = perception.name
    out = dataclasses.replace(view, depth=depth, instance_map=seg.astype(np.int32), meta=meta)
    return out, mapping


def is_identity(mapping: dict[int, tuple[int, ...]]) -> bool:
    """Whether every segment covers exactly the object of its own id."""
    return all(ids == (seg,) for seg, ids in mapping.items())


def view_seed(scene_id: str, view_id: int) -> int:
    """The seed of a stored view's observation: the scene id and view id alone.

    The same key in ``generate`` and in an offline degradation of a built
    bench (which knows its views by scene and view id only) gives the same
    noise for the same view.
    """
    return perception_seed(scene_id, int(view_id))


def segments_to_json(mapping: dict[int, tuple[int, ...]]) -> dict[str, list[int]]:
    """A segment mapping as stored in JSON (string keys, lists)."""
    return {str(s): list(ids) for s, ids in sorted(mapping.items())}


def segments_from_json(data: object, where: str) -> dict[int, tuple[int, ...]]:
    """A stored segment mapping back as ``{segment id: object ids}``.

    Raises:
        ValueError: ``data`` is not an object of integer keys to lists of integers (``where`` names it).
    """
    if not isinstance(data, dict):
        raise ValueError(f"{where}: segments is not an object")
    out: dict[int, tuple[int, ...]] = {}
    for key, ids in data.items():
        if (not str(key).isdigit() or not isinstance(ids, list)
                or not all(isinstance(i, int) and not isinstance(i, bool) for i in ids)):
            raise ValueError(f"{where}: segments[{key!r}] is not a list of object ids")
        out[int(key)] = tuple(ids)
    return out


def with_observation(view, perception: Perception, seed: int | None = None):
    """The view with ``observed_depth`` / ``observed_instances`` set from ``perception`` (labels untouched).

    An ideal perception returns ``view`` itself. Otherwise the view's meta gains
    ``perception`` and, when some segment is not its own object, ``segments``.

    Args:
        view: a :class:`unograsp.scene.View` with its ideal depth and instance map.
        perception: the models.
        seed: default :func:`view_seed` of the view.
    """
    if perception.is_ideal:
        return view
    seed = view_seed(view.scene_id, view.view_id) if seed is None else seed
    seen, mapping = degrade_view(view, perception, seed)
    meta = dict(view.meta)
    meta["perception"] = perception.name
    if not is_identity(mapping):
        meta["segments"] = segments_to_json(mapping)
    return dataclasses.replace(
        view, meta=meta,
        observed_depth=seen.depth if perception.sensor != "ideal" else None,
        observed_instances=seen.instance_map if perception.segmenter != "ideal" else None)
