"""The embedded perception reasoner: who lies on whom, from depth at mask boundaries.

It sees what a robot sees: depth and the *visible* instance map (plus the
names the user speaks, in NLP). Where two visible masks touch, the object
nearer the camera along their shared boundary is in front: its silhouette
edge is that boundary, so the other one continues behind it. Per touching
pair we count boundary crossings (pixel pairs a few pixels apart, one in
each mask) that say "A is nearer by at least ``min_gap``", and keep
``B -> A`` (B obstructed by A) when enough crossings agree. The hidden part
of B is estimated from B's convex hull overlapping A, with a floor from the
boundary length, and gives the ratio the traces print. Weak relations are
dropped, cycles are broken at their weakest edge, and the target's graph is
written with :mod:`unograsp.traces`, the writer the data uses.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import asdict, dataclass, field
from typing import Any

import cv2
import numpy as np

from unograsp.reasoners import register
from unograsp.reasoners.base import BaseReasoner, Request
from unograsp.reasoners.failures import FailedOutput
from unograsp.reasoners.prompts import som_target_id, style_from_prompt

# Offsets between the two compared pixels: both axes and both diagonals.
_DIRECTIONS = ((0, 1), (1, 0), (1, 1), (1, -1))


@dataclass(frozen=True)
class GeometricParams:
    """Decision thresholds (tuned on generated train scenes, see benchmarks/bench_geometric.py).

    Attributes:
        step: pixels between the two compared pixels of a crossing.
        min_gap: metres A must be nearer than B at a crossing to vote "A in front".
        min_votes: voting crossings needed for an edge (about boundary pixels x 4).
        min_consistency: share of all A|B crossings that must vote "A in front".
        min_ratio: estimated hidden ratio under which an edge is dropped.
        boundary_band: pixels of hidden depth assumed per boundary pixel (the
            floor of the hidden-area estimate when the hull sees nothing).
    """

    step: int = 2
    min_gap: float = 0.004
    min_votes: int = 8
    min_consistency: float = 0.6
    min_ratio: float = 0.01
    boundary_band: float = 2.0


@dataclass
class Relation:
    """One inferred edge ``obstructed -> obstructor``."""

    obstructed: int
    obstructor: int
    ratio: float
    point: tuple[int, int]
    strength: float


@dataclass
class ImageAnalysis:
    """Everything inferred from one image, reused by every query on it."""

    nodes: list[int]
    relations: dict[tuple[int, int], Relation] = field(default_factory=dict)
    label_points: dict[int, tuple[int, int]] = field(default_factory=dict)
    dropped_for_cycles: list[tuple[int, int]] = field(default_factory=list)

    def obstructed_by(self) -> dict[int, list[int]]:
        out: dict[int, list[int]] = {n: [] for n in self.nodes}
        for b, a in self.relations:
            out[b].append(a)
        return {k: sorted(v) for k, v in out.items()}


def _crossings(inst: np.ndarray, depth: np.ndarray, step: int):
    """All pixel pairs ``step`` apart in the four directions that join two different objects.

    Returns (first labels, second labels, depth second - depth first, flat index of first, flat
    index of second), concatenated over directions.
    """
    h, w = inst.shape
    parts = []
    flat = np.arange(h * w, dtype=np.int64).reshape(h, w)
    for dy, dx in _DIRECTIONS:
        oy, ox = dy * step, dx * step
        ys1, ys2 = slice(0, h - oy), slice(oy, h)
        xs1, xs2 = (slice(0, w - ox), slice(ox, w)) if ox >= 0 else (slice(-ox, w), slice(0, w + ox))
        a, b = inst[ys1, xs1], inst[ys2, xs2]
        m = (a != b) & (a > 0) & (b > 0)
        if not m.any():
            continue
        da, db = depth[ys1, xs1][m], depth[ys2, xs2][m]
        ok = (da > 0) & (db > 0)
        parts.append((a[m][ok], b[m][ok], (db - da)[ok], flat[ys1, xs1][m][ok], flat[ys2, xs2][m][ok]))
    if not parts:
        e = np.zeros(0, dtype=np.int64)
        return e, e, np.zeros(0, dtype=np.float32), e, e
    return tuple(np.concatenate(p) for p in zip(*parts))


def _hull_overlap(inst: np.ndarray, b: int, a: int, box: tuple[int, int, int, int]) -> np.ndarray:
    """Pixels of A inside the convex hull of B's visible mask, as (ys, xs) in full-image coords."""
    x0, y0, x1, y1 = box
    crop = inst[y0:y1, x0:x1]
    mb = (crop == b).astype(np.uint8)
    contours, _ = cv2.findContours(mb, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    if not contours:
        return np.zeros((2, 0), dtype=np.int64)
    hull = cv2.convexHull(np.concatenate(contours))
    hmask = np.zeros_like(mb)
    cv2.fillConvexPoly(hmask, hull, 1)
    ys, xs = np.nonzero(hmask.astype(bool) & (crop == a))
    return np.stack([ys + y0, xs + x0])


def _nearest_to_centroid(ys: np.ndarray, xs: np.ndarray) -> tuple[int, int]:
    cy, cx = ys.mean(), xs.mean()
    k = int(np.argmin((ys - cy) ** 2 + (xs - cx) ** 2))
    return int(xs[k]), int(ys[k])


def label_points(inst: np.ndarray, ids: list[int]) -> dict[int, tuple[int, int]]:
    """Per object the visible pixel farthest from its mask border (the SoM mark rule)."""
    out = {}
    for oid in ids:
        ys, xs = np.nonzero(inst == oid)
        if len(xs) == 0:
            continue
        x0, y0, x1, y1 = xs.min(), ys.min(), xs.max() + 1, ys.max() + 1
        crop = np.pad((inst[y0:y1, x0:x1] == oid).astype(np.uint8), 1)
        dist = cv2.distanceTransform(crop, cv2.DIST_L2, 5)[1:-1, 1:-1]
        y, x = np.unravel_index(int(np.argmax(dist)), dist.shape)
        out[oid] = (int(x0 + x), int(y0 + y))
    return out


def _find_cycle(adj: dict[int, list[int]]) -> list[int] | None:
    """A directed cycle as a node list (first node not repeated), or None."""
    colour: dict[int, int] = {}
    stack_pos: dict[int, int] = {}
    path: list[int] = []
    for start in sorted(adj):
        if colour.get(start):
            continue
        work = [(start, iter(adj.get(start, ())))]
        colour[start] = 1
        stack_pos[start] = 0
        path = [start]
        while work:
            node, it = work[-1]
            nxt = next(it, None)
            if nxt is None:
                work.pop()
                colour[node] = 2
                path.pop()
                stack_pos.pop(node, None)
                continue
            c = colour.get(nxt, 0)
            if c == 1:
                return path[stack_pos[nxt]:]
            if c == 0:
                colour[nxt] = 1
                stack_pos[nxt] = len(path)
                path.append(nxt)
                work.append((nxt, iter(adj.get(nxt, ()))))
    return None


def analyze(depth: np.ndarray, inst: np.ndarray, params: GeometricParams = GeometricParams(),
            with_points: bool = True) -> ImageAnalysis:
    """Infer the obstruction relations of one image from depth and the visible instance map.

    Args:
        depth: HxW metres, 0 (or non-finite) invalid.
        inst: HxW visible instance ids, 0 background.
        params: thresholds.
        with_points: also compute label points (needed for NLP answers and plans).
    """
    inst = np.ascontiguousarray(inst).astype(np.int64, copy=False)
    depth = np.where(np.isfinite(depth), depth, 0).astype(np.float32, copy=False)
    counts = np.bincount(inst.ravel())
    nodes = [int(i) for i in np.nonzero(counts)[0] if i > 0]
    result = ImageAnalysis(nodes=nodes)
    if with_points:
        result.label_points = label_points(inst, nodes)
    if len(nodes) < 2:
        return result
    n = int(inst.max()) + 1
    la, lb, diff, ia, ib = _crossings(inst, depth, params.step)
    lo, hi = np.minimum(la, lb), np.maximum(la, lb)
    total = np.bincount(lo * n + hi, minlength=n * n)
    strong = np.abs(diff) >= params.min_gap
    near = np.where(diff > 0, la, lb)[strong]
    far = np.where(diff > 0, lb, la)[strong]
    near_idx = np.where(diff > 0, ia, ib)[strong]
    code = near * n + far
    votes = np.bincount(code, minlength=n * n)
    cand = np.nonzero(votes >= params.min_votes)[0]
    boxes = {}
    h, w = inst.shape
    edges: dict[tuple[int, int], Relation] = {}
    order = np.argsort(code, kind="stable")
    sorted_code = code[order]
    for c in cand.tolist():
        a, b = divmod(c, n)  # a nearer: b is obstructed by a
        v_ab, v_ba = votes[c], votes[b * n + a]
        if v_ab <= v_ba:
            continue
        t = total[min(a, b) * n + max(a, b)]
        consistency = v_ab / max(t, 1)
        if consistency < params.min_consistency:
            continue
        if b not in boxes:
            ys, xs = np.nonzero(inst == b)
            boxes[b] = (int(xs.min()), int(ys.min()), int(xs.max()) + 1, int(ys.max()) + 1)
        hidden = _hull_overlap(inst, b, a, boxes[b])
        boundary_len = v_ab / len(_DIRECTIONS)
        hidden_area = max(hidden.shape[1], params.boundary_band * boundary_len)
        lo_i, hi_i = np.searchsorted(sorted_code, [c, c + 1])
        idx = near_idx[order[lo_i:hi_i]]
        edges[(b, a)] = Relation(b, a, float(hidden_area), (0, 0), float(consistency * boundary_len))
        if with_points:
            if hidden.shape[1] >= 1:
                pt = _nearest_to_centroid(hidden[0], hidden[1])
            else:
                pt = _nearest_to_centroid(idx // w, idx % w)
            edges[(b, a)].point = pt
    # Ratio = hidden by A / estimated amodal area (visible + everything estimated hidden).
    hidden_total: dict[int, float] = {}
    for (b, _), r in edges.items():
        hidden_total[b] = hidden_total.get(b, 0.0) + r.ratio
    for (b, a), r in list(edges.items()):
        r.ratio = r.ratio / (counts[b] + hidden_total[b])
        if r.ratio < params.min_ratio:
            del edges[(b, a)]
    # Break cycles at their weakest edge: a pile has no cycles, so one is a mistake.
    while True:
        adj: dict[int, list[int]] = {}
        for b, a in edges:
            adj.setdefault(b, []).append(a)
        cyc = _find_cycle(adj)
        if cyc is None:
            break
        ring = [(cyc[i], cyc[(i + 1) % len(cyc)]) for i in range(len(cyc))]
        weakest = min(ring, key=lambda k: edges[k].strength)
        del edges[weakest]
        result.dropped_for_cycles.append(weakest)
    result.relations = edges
    return result


def _resolve_name(target_text: str, names: dict[int, tuple[str, tuple[int, int]]]) -> int | None:
    """The id whose name the question uses: exact (case-insensitive), else the closest name."""
    t = target_text.strip().lower()
    for oid, (name, _) in names.items():
        if name.strip().lower() == t:
            return oid
    for oid, (name, _) in names.items():
        if name.strip().lower() in t or t in name.strip().lower():
            return oid
    try:
        from rapidfuzz import fuzz, process
    except ImportError:
        return None
    best = process.extractOne(t, {oid: n.lower() for oid, (n, _) in names.items()}, scorer=fuzz.ratio)
    return int(best[2]) if best and best[1] >= 60 else None


def answer(analysis: ImageAnalysis, target: int, setting: str, style: str = "none",
           names: dict[int, tuple[str, tuple[int, int]]] | None = None, max_paths: int = 10_000) -> str:
    """Write the trace for ``target`` from an analysis, with the data's own writer."""
    from unograsp.query import target_query
    from unograsp.traces import write_nlp, write_som

    obstructed_by = analysis.obstructed_by()
    obstructed_by.setdefault(target, [])
    q = target_query(obstructed_by, target, max_paths=max_paths)
    rel = {k: (r.ratio, r.point) for k, r in analysis.relations.items()}
    if setting == "som":
        return write_som(q.paths, rel, style=style)
    table = dict(names or {})
    for node in {n for p in q.paths for n in p}:
        if node not in table:  # unnamed in the table: still give a usable point
            table[node] = (f"object {node}", analysis.label_points.get(node, (0, 0)))
    return write_nlp(q.paths, rel, table)


@register("geometric")
class GeometricReasoner(BaseReasoner):
    """Perception-only reasoner on RGB-D and visible masks; CPU, milliseconds per image.

    Args:
        style: SoM reasoning style; ``auto`` reads it off the system prompt.
        cache_size: analysed images kept for later queries on the same image.
        **params: overrides of :class:`GeometricParams`.
    """

    name = "geometric"
    inputs = frozenset({"depth", "instance_map", "names"})

    def __init__(self, style: str = "auto", cache_size: int = 64, **params: Any) -> None:
        fields = set(GeometricParams.__dataclass_fields__)
        unknown = set(params) - fields
        if unknown:
            from unograsp.errors import UsageError

            raise UsageError(f"{', '.join(sorted(unknown))} does not apply to the geometric reasoner "
                             f"(its settings: style, cache_size, {', '.join(sorted(fields))})")
        self.params = GeometricParams(**params)
        self.style = style
        self.cache_size = cache_size
        self._cache: OrderedDict[Any, ImageAnalysis] = OrderedDict()

    def settings(self) -> dict[str, Any]:
        return {"style": self.style, "cache_size": self.cache_size, **asdict(self.params)}

    def analysis(self, req: Request) -> ImageAnalysis:
        key = (req.image_id, req.image_path)
        hit = self._cache.get(key)
        if hit is not None:
            self._cache.move_to_end(key)
            return hit
        if req.depth is None or req.instance_map is None:
            raise ValueError("geometric needs depth and the instance map in the request")
        result = analyze(req.depth, req.instance_map, self.params)
        self._cache[key] = result
        while len(self._cache) > self.cache_size:
            self._cache.popitem(last=False)
        return result

    def _one(self, req: Request) -> str:
        analysis = self.analysis(req)
        if req.setting == "som":
            target = som_target_id(req.target_text)
            if target is None:
                return FailedOutput(f"no 'object N' in the target {req.target_text!r}")
            style = style_from_prompt(req.system_prompt) if self.style == "auto" else self.style
            return answer(analysis, target, "som", style=style)
        names = req.names or {}
        target = _resolve_name(req.target_text, names)
        if target is None:
            return FailedOutput(f"target {req.target_text!r} matches no name of image {req.image_id}")
        return answer(analysis, target, "nlp", names=names)

    def reason(self, requests: list[Request]) -> list[str]:
        return [self._one(r) for r in requests]
