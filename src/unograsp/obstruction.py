"""Obstruction graph of one view: who hides whom, by how much, and where (spec §1).

Pixel p of B is hidden by A when p lies in both amodal masks and A's own
depth is nearer there (with per-object depth), or when p lies in B's amodal
mask and is visible as A (without). ``ratio(A over B)`` is the hidden count
over |M_B|; the edge B -> A ("B is obstructed by A") exists from
``min_edge_ratio`` on. With per-object depth A hides B even where a third
object is in front of both, which visible masks cannot tell.

All pixel work happens on crops: an object's amodal and depth crops cover
only its bounding box, and a pair is looked at only over the intersection of
the two boxes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Iterable, Mapping

import cv2
import numpy as np

from unograsp.scene import View
from unograsp.degrees import degree_word  # the one definition, offered here too

DEFAULT_MIN_EDGE_RATIO = 0.01

#: (obstructed, obstructor) -> (ratio, contact point (x, y)), as pairwise_ratios returns.
Ratios = dict[tuple[int, int], tuple[float, tuple[int, int]]]

@dataclass(frozen=True)
class Edge:
    """B is obstructed by A: ``ratio`` of B's amodal mask is hidden by A around ``point`` (x, y)."""

    obstructed: int
    obstructor: int
    ratio: float
    point: tuple[int, int]

    @property
    def degree(self) -> str:
        return degree_word(self.ratio)


@dataclass
class ObstructionGraph:
    """Obstructed-by graph of one view.

    Attributes:
        nodes: object ids, sorted.
        edges: keyed (obstructed, obstructor).
        visible_fraction: |V|/|M| per node (1.0 without an amodal mask, 0.0
            for an empty one); empty for a graph read from edge rows.
    """

    nodes: list[int]
    edges: dict[tuple[int, int], Edge] = field(default_factory=dict)
    visible_fraction: dict[int, float] = field(default_factory=dict)

    def obstructors(self, b: int) -> list[int]:
        """The objects that directly obstruct b, sorted."""
        return sorted(a for (o, a) in self.edges if o == b)

    def obstructed_by_map(self) -> dict[int, list[int]]:
        """Every node (and every id in an edge) -> its sorted direct obstructors."""
        out: dict[int, list[int]] = {n: [] for n in self.nodes}
        for b, a in self.edges:
            out.setdefault(b, []).append(a)
            out.setdefault(a, [])
        return {n: sorted(v) for n, v in sorted(out.items())}

    def find_cycle(self) -> list[int] | None:
        """One directed cycle as its nodes in edge order (first not repeated), or None.

        A 2-cycle (each hides the other) comes back as [a, b]; a self-loop as [a].
        Deterministic: nodes and neighbours are visited in ascending order.
        """
        return find_cycle(self.obstructed_by_map())

    @property
    def has_cycle(self) -> bool:
        return self.find_cycle() is not None

    def filtered(self, min_edge_ratio: float) -> "ObstructionGraph":
        """The same nodes with only the edges whose ratio is at least min_edge_ratio."""
        return ObstructionGraph(list(self.nodes),
                                {k: e for k, e in self.edges.items() if e.ratio >= min_edge_ratio},
                                dict(self.visible_fraction))

    def to_rows(self, scene_id: str, view_id: int) -> list[dict]:
        """Spec §4 edge rows (the one writer), sorted by (obstructed, obstructor).

        Edges from MetaGraspNet order files carry no ratio or point: those are null.
        """
        return [{"scene_id": scene_id, "view_id": view_id, "obj1": a, "obj2": b,
                 "mask_ratio": None if e.ratio is None else float(e.ratio),
                 "point": None if e.point is None else {"x": int(e.point[0]), "y": int(e.point[1])}}
                for (b, a), e in sorted(self.edges.items())]

    @classmethod
    def from_edge_rows(cls, rows: Iterable[Mapping],
                       nodes: Iterable[int] | None = None) -> "ObstructionGraph":
        """Rebuild a graph from spec §4 edge rows (of one view).

        Args:
            rows: dicts with obj1 (obstructor), obj2 (obstructed), mask_ratio
                and point {"x", "y"}; scene_id/view_id are not checked.
            nodes: the view's object ids; default the ids the rows name.
        """
        edges = {}
        for r in rows:
            a, b = int(r["obj1"]), int(r["obj2"])
            p = r.get("point") or {}
            ratio = r.get("mask_ratio")
            edges[(b, a)] = Edge(b, a, None if ratio is None else float(ratio),  # type: ignore[arg-type]
                                 (int(p.get("x", 0)), int(p.get("y", 0))))
        ids = set(nodes) if nodes is not None else set()
        if nodes is None:
            for b, a in edges:
                ids.update((a, b))
        return cls(sorted(int(i) for i in ids), edges, {})


def find_cycle(adj: Mapping[int, Iterable[int]]) -> list[int] | None:
    """One directed cycle of ``node -> successors`` as its nodes in edge order, or None (the one cycle finder).

    Iterative three-colour DFS; nodes and successors are visited in ascending
    order, so the cycle returned (the first back edge's) is deterministic.
    """
    state: dict[int, int] = {}  # absent: unseen, 1: on the stack, 2: done
    for start in sorted(adj):
        if start in state:
            continue
        stack = [(start, iter(sorted(adj.get(start, ()))))]
        path = [start]
        state[start] = 1
        while stack:
            node, it = stack[-1]
            nxt = next(it, None)
            if nxt is None:
                state[node] = 2
                stack.pop()
                path.pop()
            elif state.get(nxt) == 1:
                return path[path.index(nxt):]
            elif nxt not in state:
                state[nxt] = 1
                path.append(nxt)
                stack.append((nxt, iter(sorted(adj.get(nxt, ())))))
    return None


_COORDS = np.arange(4096, dtype=np.float64)  # sliced, to spare an arange per contact point


def _coords(n: int) -> np.ndarray:
    return _COORDS[:n] if n <= _COORDS.size else np.arange(n, dtype=np.float64)


def _contact_point(hidden: np.ndarray, n: int, x0: int, y0: int) -> tuple[int, int]:
    """The hidden pixel nearest the hidden region's centroid, in full-image (x, y).

    ``n`` is the region's pixel count (the caller has it already). Ties go
    to the first pixel in row-major order.
    """
    # OpenCV's float32 row and column sums are the cheapest centroid on offer
    # (measured against numpy, int32 and float64 variants); the sums are
    # small integers, exact in float32, and weighted in float64.
    u8 = hidden.view(np.uint8)
    h, w = u8.shape
    cols = cv2.reduce(u8, 0, cv2.REDUCE_SUM, dtype=cv2.CV_32F).reshape(w).astype(np.float64)
    rows = cv2.reduce(u8, 1, cv2.REDUCE_SUM, dtype=cv2.CV_32F).reshape(h).astype(np.float64)
    cx = float(cols.dot(_coords(w))) / n
    cy = float(rows.dot(_coords(h))) / n
    # The grid pixel nearest the centroid (halves rounded down, as row-major
    # ties are) is the answer whenever it is hidden, as for any convex region.
    px, py = math.ceil(cx - 0.5), math.ceil(cy - 0.5)
    if hidden[py, px]:
        return x0 + px, y0 + py
    ys, xs = np.nonzero(hidden)
    k = int(np.argmin((xs - cx) ** 2 + (ys - cy) ** 2))
    return int(x0 + xs[k]), int(y0 + ys[k])


def _overlap(b1, b2):
    x0, y0 = max(b1[0], b2[0]), max(b1[1], b2[1])
    x1, y1 = min(b1[2], b2[2]), min(b1[3], b2[3])
    return (x0, y0, x1, y1) if x1 > x0 and y1 > y0 else None


def _ratios_with_depth(view: View) -> dict:
    objs = [o for _, o in sorted(view.objects.items()) if o.has_amodal]
    missing = [o.id for o in objs if o.depth_crop is None]
    if missing:
        raise ValueError(f"use_object_depth=True but objects {missing} have no depth crop")
    masks = {o.id: o.amodal_crop.astype(bool, copy=False) for o in objs}
    areas = {o.id: int(np.count_nonzero(masks[o.id])) for o in objs}
    objs = [o for o in objs if areas[o.id]]
    # Depth ranges let most pairs skip the per-pixel comparison: when one
    # object is nearer than the other everywhere, the hidden region is the
    # plain mask overlap. Ranges are over the silhouette only.
    near, far = {}, {}
    for o in objs:
        inside = o.depth_crop[masks[o.id]]
        near[o.id], far[o.id] = float(inside.min()), float(inside.max())
    out = {}
    for i, a in enumerate(objs):
        ax0, ay0 = a.bbox[0], a.bbox[1]
        for b in objs[i + 1:]:
            box = _overlap(a.bbox, b.bbox)
            if box is None:
                continue
            x0, y0, x1, y1 = box
            bx0, by0 = b.bbox[0], b.bbox[1]
            sa = (slice(y0 - ay0, y1 - ay0), slice(x0 - ax0, x1 - ax0))
            sb = (slice(y0 - by0, y1 - by0), slice(x0 - bx0, x1 - bx0))
            both = masks[a.id][sa] & masks[b.id][sb]
            if far[a.id] < near[b.id]:
                pairs = ((a, b, both),)
            elif far[b.id] < near[a.id]:
                pairs = ((b, a, both),)
            else:
                da, db = a.depth_crop[sa], b.depth_crop[sb]
                pairs = ((a, b, (da < db) & both), (b, a, (db < da) & both))
            for hider, under, hidden in pairs:
                n = int(np.count_nonzero(hidden))
                if n:
                    out[(under.id, hider.id)] = (n / areas[under.id], _contact_point(hidden, n, x0, y0))
    return out


def _ratios_from_visible(view: View) -> dict:
    inst = view.instance_map
    known = set(view.objects)
    out = {}
    for bid, b in sorted(view.objects.items()):
        if not b.has_amodal:
            continue
        x0, y0, x1, y1 = b.bbox
        mask = b.amodal_crop.astype(bool, copy=False)
        area = int(np.count_nonzero(mask))
        if area == 0:
            continue
        # One pass over B's silhouette counts every visible obstructor at once.
        ids = np.where(mask, inst[y0:y1, x0:x1], 0)
        counts = np.bincount(ids.ravel().astype(np.int64, copy=False))
        for aid in np.flatnonzero(counts).tolist():
            if aid == 0 or aid == bid or aid not in known:
                continue
            n = int(counts[aid])
            out[(bid, aid)] = (n / area, _contact_point(ids == aid, n, x0, y0))
    return out


def pairwise_ratios(view: View, use_object_depth: bool | None = None) -> Ratios:
    """Every positive obstruction ratio of the view.

    Args:
        view: the view; objects without an amodal mask (or with an empty one)
            are never obstructed, and obstruct only through visible pixels
            when per-object depth is not used.
        use_object_depth: True: compare the objects' own depths (raises
            ValueError when an object with an amodal mask lacks a depth crop);
            False: use the instance map; None: True when every object has a
            depth crop (``view.has_object_depth``).

    Returns:
        (obstructed, obstructor) -> (ratio, contact point (x, y)), pairs with
        ratio > 0 only.
    """
    if use_object_depth is None:
        use_object_depth = view.has_object_depth
    return _ratios_with_depth(view) if use_object_depth else _ratios_from_visible(view)


def _id_counts(instance_map: np.ndarray, max_id: int) -> np.ndarray:
    """Pixel count per id 0..max_id of an instance map."""
    if 0 < max_id < 65535 and instance_map.min() >= 0 and instance_map.max() <= max_id:
        # A uint16 histogram is about three times faster than np.bincount here;
        # unit-wide bins over integers are exact.
        hist = cv2.calcHist([instance_map.astype(np.uint16)], [0], None, [max_id + 1], [0, max_id + 1])
        return hist.ravel().astype(np.int64)
    return np.bincount(instance_map.ravel().astype(np.int64), minlength=max_id + 1)


def compute_graph(view: View, min_edge_ratio: float = DEFAULT_MIN_EDGE_RATIO,
                  use_object_depth: bool | None = None) -> ObstructionGraph:
    """The view's obstruction graph: edges with ratio >= min_edge_ratio, and visible fractions."""
    edges = {key: Edge(key[0], key[1], ratio, point)
             for key, (ratio, point) in sorted(pairwise_ratios(view, use_object_depth).items())
             if ratio >= min_edge_ratio}
    counts = _id_counts(view.instance_map, max(view.objects, default=0))
    visible = {}
    for oid, o in view.objects.items():
        if not o.has_amodal:
            visible[oid] = 1.0
        else:
            area = o.amodal_area
            visible[oid] = float(counts[oid]) / area if area else 0.0
    return ObstructionGraph(view.object_ids, edges, dict(sorted(visible.items())))
