"""A built benchmark seen through a sensor and a segmenter model, offline.

:func:`observe_image` is the one per-image step: it degrades one image of a
built benchmark under a perception (:func:`unograsp.sim.perception.degrade_view`
with the seed of the image's scene and view,
:func:`unograsp.sim.perception.view_seed`, the rule ``generate
--sensor/--segmenter`` uses too) and returns the depth as a bench stores it
(whole millimetres). Both ways of seeing a bench through a perception call
it, so they give the same bytes:

* :class:`PerceivedBench` degrades in memory, image by image; the learned
  reasoner is trained on it (``unograsp train learned --perception
  ideal,stereo+ragged,...``) and ``benchmarks/bench_perception.py`` measures
  on it;
* :func:`unograsp.unobench.perceive.degrade_bench` writes a degraded copy
  (``benchmarks/bench_robustness.py degrade``) that ``unograsp infer`` reads.

Everything the labels rest on (the GT rows, the edge tables, names, cameras)
stays as built. A segment of a merging or splitting segmenter is mapped back
to the true object ids it covers (:meth:`PerceivedBench.segments`).
"""

from __future__ import annotations

from typing import Any

import numpy as np


class PerceivedBench:
    """A :class:`~unograsp.unobench.UnoBench` whose depth and instance maps pass through one perception.

    Args:
        bench: the benchmark as built.
        perception: a :class:`~unograsp.sim.perception.Perception`, or its name (``stereo+ragged``).
        cache: images whose degraded arrays are kept (queries share images).
    """

    def __init__(self, bench: Any, perception: Any, cache: int = 64) -> None:
        from unograsp.sim.perception import Perception, parse_perception

        self._bench = bench
        self.perception = perception if isinstance(perception, Perception) else parse_perception(perception)
        self.root = bench.root
        self._memo: dict[int, tuple[np.ndarray | None, np.ndarray, dict[int, tuple[int, ...]]]] = {}
        self._cache = max(int(cache), 1)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._bench, name)  # GT, records, names, cameras, images: as built

    def seed(self, image_id: int) -> int:
        """The image's perception seed: :func:`unograsp.sim.perception.view_seed` of its scene and view."""
        from unograsp.sim.perception import view_seed

        scene, view = self._bench.mapping[int(image_id)]
        return view_seed(scene, view)

    def _arrays(self, image_id: int):
        i = int(image_id)
        if i in self._memo:
            return self._memo[i]
        out = observe_image(self._bench, i, self.perception)
        if len(self._memo) >= self._cache:
            self._memo.pop(next(iter(self._memo)))
        self._memo[i] = out
        return out

    def depth(self, image_id: int) -> np.ndarray | None:
        """The observed depth in metres (0 = invalid), or None when the bench has none."""
        return self._arrays(image_id)[0]

    def instance_map(self, image_id: int) -> np.ndarray:
        """The observed (segmented) instance map: segment ids, 0 background."""
        return self._arrays(image_id)[1]

    # What the reasoners' requests read (unograsp.infer asks a bench for its observation first).
    observed_depth = depth
    observed_instance_map = instance_map

    def segments(self, image_id: int) -> dict[int, tuple[int, ...]]:
        """Per segment id of :meth:`instance_map`, the true object ids it covers (a merged one keeps its larger)."""
        return self._arrays(image_id)[2]


def observe_image(bench: Any, image_id: int, perception: Any):
    """One image of a built bench as ``perception`` observes it: (depth, instance map, segment -> object ids).

    The view is rebuilt from the bench (ideal depth and instance map, RGB,
    intrinsics; no amodal masks, so the segmenter's "mostly hidden" misses
    cannot apply) and degraded by :func:`unograsp.sim.perception.degrade_view`
    with :func:`unograsp.sim.perception.view_seed` of its scene and view. The
    depth comes back as the bench stores it, in whole millimetres read as
    metres (:func:`unograsp.unobench.reader.depth_from_mm`), so an in-memory
    observation and a degraded copy read back are the same bytes.

    Args:
        bench: a :class:`~unograsp.unobench.UnoBench` (its ideal files are read).
        image_id: the image.
        perception: a :class:`~unograsp.sim.perception.Perception`.

    Returns:
        (depth in metres with 0 invalid, or None when the bench has no depth; the segmented instance
        map; {segment id: object ids it covers}, the identity for an ideal segmenter).

    Raises:
        ValueError: a sensor model on an image without intrinsics.
    """
    from unograsp.scene import View
    from unograsp.sim.perception import degrade_view, view_seed
    from unograsp.unobench.reader import depth_from_mm
    from unograsp.unobench.writer import depth_mm

    i = int(image_id)
    depth = bench.depth(i)
    inst = np.asarray(bench.instance_map(i))
    if perception.is_ideal:
        return depth, inst, {int(k): (int(k),) for k in np.unique(inst) if k != 0}
    scene_id, view_id = bench.mapping[i]
    intr = bench.camera(i) if perception.sensor != "ideal" else None
    if perception.sensor != "ideal" and depth is not None and intr is None:
        raise ValueError(f"image {i}: the {perception.sensor} sensor model needs the camera's intrinsics")
    view = View(scene_id=scene_id, view_id=int(view_id), instance_map=inst, rgb=bench.image(i), depth=depth,
                intrinsics=intr)
    seen, covers = degrade_view(view, perception, view_seed(scene_id, view_id))
    seen_depth = None if seen.depth is None else depth_from_mm(depth_mm(seen.depth))
    return seen_depth, seen.instance_map, covers


def segment_edges(edges: set[tuple[int, int]], covers: dict[int, tuple[int, ...]]) -> set[tuple[int, int]]:
    """The bench's object edges ``(obstructed, obstructor)`` as edges between segments.

    Segment B is obstructed by segment A when some object B covers is obstructed by some object A covers
    (a merged segment inherits the edges of what it merged; both parts of a split object inherit its own).
    """
    owners: dict[int, list[int]] = {}
    for s, objs in covers.items():
        for o in objs:
            owners.setdefault(int(o), []).append(int(s))
    out = set()
    for b, a in edges:
        for sb in owners.get(int(b), ()):
            for sa in owners.get(int(a), ()):
                if sb != sa:
                    out.add((sb, sa))
    return out
