"""A built benchmark seen through a sensor and a segmenter model, offline.

:class:`PerceivedBench` reads a benchmark folder and returns, for each image,
the depth and visible instance map a perception model
(:mod:`unograsp.sim.perception`) would have observed, while everything the
labels rest on (the GT rows, the edge tables, names, cameras) stays as
built. The learned reasoner is trained on such copies
(``unograsp train learned --perception ideal,stereo+ragged,...``), and the
robustness figures of ``benchmarks/`` are measured on them.

Seeds are those of :func:`unograsp.sim.perception.degrade_view` for the
image's scene and view, so a copy is the same on every machine and in every
process. A segment of a merging or splitting segmenter is mapped back to
the true object ids it covers (:meth:`PerceivedBench.segments`).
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
        """The image's perception seed: its scene and view (what ``degrade_view`` is given there)."""
        from unograsp.sim.perception import perception_seed

        scene, view = self._bench.mapping[int(image_id)]
        return perception_seed(scene, view)

    def _arrays(self, image_id: int):
        i = int(image_id)
        if i in self._memo:
            return self._memo[i]
        from unograsp.sim.perception import perception_seed
        from unograsp.sim.segmenter import degrade_instances
        from unograsp.sim.sensor import degrade_depth

        depth = self._bench.depth(i)
        inst = np.asarray(self._bench.instance_map(i))
        p = self.perception
        if p.is_ideal:
            out = (depth, inst, {int(k): (int(k),) for k in np.unique(inst) if k != 0})
        else:
            seed = self.seed(i)
            rgb = self._bench.image(i)
            seen = depth
            if p.sensor != "ideal" and depth is not None:
                cam = self._bench.camera(i)
                if cam is None:
                    raise ValueError(f"image {i}: the {p.sensor} sensor model needs the camera's intrinsics")
                seen = degrade_depth(p.sensor, depth, rgb, cam.fx, cam.fy, cam.cx, cam.cy,
                                     perception_seed(seed, "sensor"))
            seg, covers = degrade_instances(p.segmenter, inst, rgb, depth, perception_seed(seed, "segmenter"))
            out = (seen, seg, covers)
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
