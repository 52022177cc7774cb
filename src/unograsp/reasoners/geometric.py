"""The embedded perception reasoner: who lies on whom, from depth at mask boundaries.

It sees what a robot sees: depth and the *visible* instance map (plus the
names the user speaks, in NLP); never amodal masks or the ground truth.
Where two visible masks touch, the object nearer the camera along their
shared boundary is in front: its silhouette edge is that boundary, so the
other one continues behind it. Per touching pair we count boundary
crossings (pixel pairs a few pixels apart, one in each mask) that say "A is
nearer by at least ``min_gap``", and keep ``B -> A`` (B obstructed by A)
when enough crossings agree and A also shows inside B's convex hull (an
object lying on B cuts into B's outline; a taller neighbour beside B does
not). Pairs whose shared boundary a third object covers get a second
chance: A visible inside B's hull and clearly nearer than B. The hidden
part of B is estimated from B's convex hull overlapping A, with a floor
from the boundary length, and gives the ratio the traces print (a lower
bound: the hull sees only part of what is hidden). Weak relations are
dropped, cycles are broken at their weakest edge, and the target's graph is
written with :mod:`unograsp.traces`, the writer the data uses.

Missing depth (a real camera's 0, NaN or inf) is never a distance: each
crossing end reads its own object's nearest valid pixel, and an end in the
other object's occlusion shadow the depth beyond the shadow
(:mod:`unograsp.reasoners.geometric_seen`).

Thresholds were tuned on the train split of a generated bench with
``benchmarks/bench_geometric.py --tune`` (``min_ratio`` again, with the
boundary read from the masks, on two development benches under ideal and
stereo + ragged perception); quality and latency figures are in
``benchmarks/RESULTS.md``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

from unograsp.unobench.marks import label_points  # the SoM mark rule: plans put ids where the images do
from unograsp.obstruction import find_cycle
from unograsp.reasoners import register
from unograsp.reasoners.base import BaseReasoner, Request, ViewCache
from unograsp.reasoners.failures import FailedOutput
from unograsp.reasoners.questions import request_target, style_from_prompt

# Offsets between the two compared pixels: both axes and both diagonals.
_DIRECTIONS = ((0, 1), (1, 0), (1, 1), (1, -1))


@dataclass(frozen=True)
class GeometricParams:
    """Decision thresholds (tuned on generated train scenes, see benchmarks/bench_geometric.py).

    Attributes:
        step: pixels between the two compared pixels of a crossing.
        min_gap: metres A must be nearer than B at a crossing to vote "A in front".
        min_votes: voting crossings needed for an edge (about boundary pixels x 4).
        min_consistency: share of the decided crossings (|gap| >= min_gap) of A|B
            that must vote "A in front" rather than "B in front".
        min_share: share of all A|B crossings that must vote "A in front" (the
            rest are too close in depth to say).
        min_ratio: estimated hidden ratio under which an edge is dropped.
        boundary_band: pixels of hidden depth assumed per boundary pixel (the
            floor of the hidden-area estimate when the hull sees nothing).
        min_hull_pixels: pixels of A inside B's convex hull an edge needs: a
            B that A lies on is cut by A, a B beside a taller A is not.
        hull_min_frac: for pairs without a telling shared boundary (a third
            object covers it), A visible inside B's convex hull over at least
            this share of B's visible area (0 turns the rule off) ...
        hull_min_pixels: ... and at least this many pixels ...
        hull_min_gap: ... with A's median depth there nearer than B's median
            visible depth by this many metres makes ``B -> A``.
        side_average: valid pixels of its own object averaged for the depth of each crossing end
            (walking away from the boundary; 1 reads the nearest only). Averaging 3 was measured
            under the stereo model and gave nothing (its noise is not what costs the votes).
        shadow_side: where a nearer object's occlusion shadow lies (``left``, as the stereo and
            structured-light cameras modelled here and the usual ones put it; ``right``; ``none``
            reads no shadows): a crossing end without depth in the other end's shadow reads the
            depth beyond it (:func:`~unograsp.reasoners.geometric_seen.shadow_depths`). Depth with
            no missing pixel gives the same analysis whatever this is.
        boundary_from_masks: measure a pair's shared boundary (the hidden-area floor and the edge's
            strength) by the crossings the masks give, not only by those whose depth decided a vote:
            missing depth and a ragged segmenter's ties shorten the latter and drop thin real edges
            under ``min_ratio``. With it, ``min_ratio`` 0.008 was best on the development benches.
    """

    step: int = 2
    min_gap: float = 0.004
    min_votes: int = 4
    min_consistency: float = 0.5
    min_share: float = 0.3
    min_ratio: float = 0.008
    boundary_band: float = 2.0
    min_hull_pixels: int = 5
    hull_min_frac: float = 0.05
    hull_min_pixels: int = 30
    hull_min_gap: float = 0.01
    side_average: int = 1
    shadow_side: str = "left"
    boundary_from_masks: bool = True


@dataclass
class Relation:
    """One inferred edge ``obstructed -> obstructor``; ``share`` is the share of its votes that agree (its
    raw, uncalibrated probability: decided crossings, or hull pixels clearly nearer)."""

    obstructed: int
    obstructor: int
    ratio: float
    point: tuple[int, int]
    strength: float
    share: float = 1.0


@dataclass
class ImageAnalysis:
    """Everything inferred from one image, reused by every query on it.

    ``instance_map`` is kept (not copied: callers must not change it) so the
    label points are computed only when an answer needs one: SoM answers and
    NLP answers about named objects never do.
    """

    nodes: list[int]
    relations: dict[tuple[int, int], Relation] = field(default_factory=dict)
    dropped_for_cycles: list[tuple[int, int]] = field(default_factory=list)
    instance_map: np.ndarray | None = field(default=None, repr=False)
    _points: dict[int, tuple[int, int]] | None = field(default=None, repr=False)
    _sampler: Any = field(default=None, repr=False)

    def sampler(self):
        """Graphs drawn from the kept edges' vote shares (:class:`~unograsp.reasoners.confidence.GraphSampler`)."""
        if self._sampler is None:
            from unograsp.reasoners.confidence import GraphSampler

            self._sampler = GraphSampler(self.nodes, {k: r.share for k, r in self.relations.items()})
        return self._sampler

    @property
    def label_points(self) -> dict[int, tuple[int, int]]:
        """Per visible object its SoM mark (:func:`unograsp.unobench.marks.label_points`); empty without a map."""
        if self._points is None:
            self._points = label_points(self.instance_map) if self.instance_map is not None else {}
        return self._points

    def obstructed_by(self) -> dict[int, list[int]]:
        out: dict[int, list[int]] = {n: [] for n in self.nodes}
        for b, a in self.relations:
            out[b].append(a)
        return {k: sorted(v) for k, v in out.items()}


def _crossings(inst: np.ndarray, depth: np.ndarray, step: int, average: int = 1, shadow_side: str = "none",
               shadow_gap: float = 0.0):
    """All pixel pairs ``step`` apart in the four directions that join two different objects, with depth.

    The depth of each end is read at the nearest valid pixel of its own object walking away from the
    boundary (:func:`~unograsp.reasoners.boundary_depth.side_depths`). An end without any is read, when
    ``shadow_side`` says where shadows fall, beyond the other end's occlusion shadow if it lies in one
    (:func:`~unograsp.reasoners.geometric_seen.shadow_depths`, with ``shadow_gap`` the least depth a
    surface other than its own must lie behind the other end). A crossing without depth on both sides
    is left out: missing depth is no evidence either way.

    Returns (first labels, second labels, depth second - depth first, flat index of first, flat
    index of second, labels of every crossing as ``(first, second)`` before depth was read),
    concatenated over directions.
    """
    from unograsp.reasoners.boundary_depth import side_depths
    from unograsp.reasoners.geometric_seen import RowDepth, shadow_depths

    h, w = inst.shape
    flat_d, flat_l = depth.ravel(), inst.ravel()
    parts, raw = [], []
    rows = None  # built on the first end that needs it: depth without holes never pays for it
    for dy, dx in _DIRECTIONS:
        oy, ox = dy * step, dx * step
        # Window of first pixels whose partner (y + oy, x + ox) is inside the image.
        fy0, fy1 = 0, h - oy
        fx0, fx1 = (0, w - ox) if ox >= 0 else (-ox, w)
        a = inst[fy0:fy1, fx0:fx1]
        b = inst[fy0 + oy:fy1 + oy, fx0 + ox:fx1 + ox]
        ys, xs = np.nonzero((a != b) & (a > 0) & (b > 0))
        if len(ys) == 0:
            continue
        y1, x1 = ys + fy0, xs + fx0
        y2, x2 = y1 + oy, x1 + ox
        l1, l2 = inst[y1, x1].astype(np.int64), inst[y2, x2].astype(np.int64)
        raw.append((l1, l2))
        da = side_depths(flat_d, flat_l, y1 * w + x1, y1, x1, -dy, -dx, (h, w), average=average)
        db = side_depths(flat_d, flat_l, y2 * w + x2, y2, x2, dy, dx, (h, w), average=average)
        if shadow_side != "none":  # an end without depth nearby may have it beyond the other's shadow
            k1, k2 = np.nonzero((da <= 0) & (db > 0))[0], np.nonzero((db <= 0) & (da > 0))[0]
            if len(k1) or len(k2):
                rows = rows or RowDepth(depth)
                got = shadow_depths(rows, flat_d, flat_l, np.concatenate([y1[k1], y2[k2]]),
                                    np.concatenate([x1[k1], x2[k2]]), np.concatenate([l1[k1], l2[k2]]),
                                    np.concatenate([l2[k1], l1[k2]]), np.concatenate([db[k1], da[k2]]),
                                    shadow_side, shadow_gap)
                da[k1], db[k2] = got[:len(k1)], got[len(k1):]
        ok = (da > 0) & (db > 0)
        parts.append((l1[ok], l2[ok], (db - da)[ok], (y1 * w + x1)[ok], (y2 * w + x2)[ok]))
    e = np.zeros(0, dtype=np.int64)
    if not parts:
        return e, e, np.zeros(0, dtype=np.float32), e, e, (e, e)
    raw_l = (np.concatenate([r[0] for r in raw]), np.concatenate([r[1] for r in raw]))
    return (*(np.concatenate(p) for p in zip(*parts)), raw_l)


def object_boxes(inst: np.ndarray) -> dict[int, tuple[int, int, int, int]]:
    """Per visible id its bounding box ``(x0, y0, x1, y1)`` (exclusive ends), in one pass over the map."""
    from scipy import ndimage

    out = {}
    for k, sl in enumerate(ndimage.find_objects(inst), 1):
        if sl is not None:
            out[k] = (sl[1].start, sl[0].start, sl[1].stop, sl[0].stop)
    return out


def _hull_mask(inst: np.ndarray, b: int, box: tuple[int, int, int, int]) -> np.ndarray:
    """The convex hull of B's visible mask, as a bool crop over ``box``."""
    x0, y0, x1, y1 = box
    mb = (inst[y0:y1, x0:x1] == b).astype(np.uint8)
    contours, _ = cv2.findContours(mb, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    hmask = np.zeros_like(mb)
    if contours:
        cv2.fillConvexPoly(hmask, cv2.convexHull(np.concatenate(contours)), 1)
    return hmask.astype(bool)


def _hull_overlap(inst: np.ndarray, hull: np.ndarray, a: int, box: tuple[int, int, int, int]) -> np.ndarray:
    """Pixels of A inside B's hull crop, as (ys, xs) in full-image coords."""
    x0, y0, x1, y1 = box
    ys, xs = np.nonzero(hull & (inst[y0:y1, x0:x1] == a))
    return np.stack([ys + y0, xs + x0])


def _nearest_to_centroid(ys: np.ndarray, xs: np.ndarray) -> tuple[int, int]:
    cy, cx = ys.mean(), xs.mean()
    k = int(np.argmin((ys - cy) ** 2 + (xs - cx) ** 2))
    return int(xs[k]), int(ys[k])


# Ids at or above this are renumbered 1..k first: the pair tables are (max id + 1)^2 long, so an id of
# 60001 would ask for 27 GiB. Renumbering keeps their order, so every result is the same.
COMPACT_IDS_FROM = 1024


def _analyze_compacted(depth: np.ndarray, inst: np.ndarray, params: "GeometricParams",
                       with_points: bool) -> "ImageAnalysis":
    """:func:`analyze` on the map renumbered 1..k (order kept), with every id of the result mapped back."""
    uniq, compact = np.unique(inst, return_inverse=True)
    if uniq[0] != 0:  # no background pixel: 0 stays the background all the same
        uniq, compact = np.concatenate([[0], uniq]), compact + 1
    compact = compact.reshape(inst.shape).astype(np.int32)
    res = analyze(depth, compact, params, with_points)
    back = [int(x) for x in uniq]
    relations = {}
    for (b, a), r in res.relations.items():
        r.obstructed, r.obstructor = back[r.obstructed], back[r.obstructor]
        relations[(back[b], back[a])] = r
    out = ImageAnalysis(nodes=[back[n] for n in res.nodes], relations=relations,
                        dropped_for_cycles=[(back[b], back[a]) for b, a in res.dropped_for_cycles])
    if with_points:  # from the compact map: a find_objects over the raw ids would be as long as the largest id
        out._points = {back[k]: p for k, p in res.label_points.items()}
    return out


def analyze(depth: np.ndarray, inst: np.ndarray, params: GeometricParams = GeometricParams(),
            with_points: bool = True) -> ImageAnalysis:
    """Infer the obstruction relations of one image from depth and the visible instance map.

    Args:
        depth: HxW metres, 0 (or non-finite) invalid.
        inst: HxW visible instance ids, 0 background.
        params: thresholds.
        with_points: also compute label points (needed for NLP answers and plans).
    """
    inst = np.ascontiguousarray(inst, dtype=np.int32)  # find_objects and bincount want native ints
    if inst.size and inst.min() < 0:
        raise ValueError("instance ids must be >= 0 (0 = background)")
    from unograsp.reasoners.geometric_seen import SHADOW_SIDES

    if params.shadow_side not in SHADOW_SIDES:
        raise ValueError(f"shadow_side must be one of {', '.join(SHADOW_SIDES)}, got {params.shadow_side!r}")
    if inst.size and int(inst.max()) >= COMPACT_IDS_FROM:
        return _analyze_compacted(depth, inst, params, with_points)
    from unograsp.reasoners.boundary_depth import clean_depth

    depth = clean_depth(depth)  # NaN, inf and negative values are missing, like 0
    counts = np.bincount(inst.ravel())
    nodes = [int(i) for i in np.nonzero(counts)[0] if i > 0]
    result = ImageAnalysis(nodes=nodes, instance_map=inst if with_points else None)
    boxes = object_boxes(inst)
    if len(nodes) < 2:
        return result
    n = len(counts)
    la, lb, diff, ia, ib, (ra, rb) = _crossings(inst, depth, params.step, params.side_average, params.shadow_side,
                                                params.min_gap)
    lo, hi = np.minimum(la, lb), np.maximum(la, lb)
    total = np.bincount(lo * n + hi, minlength=n * n)
    # The boundary a pair shares, in crossings: those the masks give, or those with decided depth.
    seen = None
    if params.boundary_from_masks:
        seen = np.bincount(np.minimum(ra, rb) * n + np.maximum(ra, rb), minlength=n * n)
    strong = np.abs(diff) >= params.min_gap
    near = np.where(diff > 0, la, lb)[strong]
    far = np.where(diff > 0, lb, la)[strong]
    near_idx = np.where(diff > 0, ia, ib)[strong]
    code = near * n + far
    votes = np.bincount(code, minlength=n * n)
    cand = np.nonzero(votes >= params.min_votes)[0]
    h, w = inst.shape
    edges: dict[tuple[int, int], Relation] = {}
    order = np.argsort(code, kind="stable")
    sorted_code = code[order]
    hulls: dict[int, np.ndarray] = {}

    def hull(b: int) -> np.ndarray:
        if b not in hulls:
            hulls[b] = _hull_mask(inst, b, boxes[b])
        return hulls[b]

    for c in cand.tolist():
        a, b = divmod(c, n)  # a nearer: b is obstructed by a
        v_ab, v_ba = votes[c], votes[b * n + a]
        if v_ab <= v_ba:
            continue
        t = total[min(a, b) * n + max(a, b)]
        consistency = v_ab / (v_ab + v_ba)
        if consistency < params.min_consistency or v_ab / max(t, 1) < params.min_share:
            continue
        hidden = _hull_overlap(inst, hull(b), a, boxes[b])
        if hidden.shape[1] < params.min_hull_pixels:
            continue
        if seen is None:
            boundary_len = v_ab / len(_DIRECTIONS)
        else:
            boundary_len = consistency * seen[min(a, b) * n + max(a, b)] / len(_DIRECTIONS)
        hidden_area = max(hidden.shape[1], params.boundary_band * boundary_len)
        lo_i, hi_i = np.searchsorted(sorted_code, [c, c + 1])
        idx = near_idx[order[lo_i:hi_i]]
        edges[(b, a)] = Relation(b, a, float(hidden_area), (0, 0), float(consistency * boundary_len),
                                 float(consistency))
        if with_points:
            if hidden.shape[1] >= 1:
                pt = _nearest_to_centroid(hidden[0], hidden[1])
            else:
                pt = _nearest_to_centroid(idx // w, idx % w)
            edges[(b, a)].point = pt
    if params.hull_min_frac > 0:
        _hull_relations(inst, depth, counts, boxes, hull, edges, params, with_points)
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
        cyc = find_cycle(adj)
        if cyc is None:
            break
        ring = [(cyc[i], cyc[(i + 1) % len(cyc)]) for i in range(len(cyc))]
        weakest = min(ring, key=lambda k: edges[k].strength)
        del edges[weakest]
        result.dropped_for_cycles.append(weakest)
    result.relations = edges
    return result


def _hull_relations(inst, depth, counts, boxes, hull, edges, params: GeometricParams, with_points: bool) -> None:
    """Add ``B -> A`` where A shows inside B's convex hull and lies clearly nearer than B.

    A pixel of A inside B's hull is either a part of B hidden by A or a gap in
    a non-convex B; the depth test tells them apart (a gap shows something
    at B's depth or deeper). This finds relations whose shared boundary a
    third object covers, which the boundary vote cannot see.
    """
    n = len(counts)
    for b in [int(i) for i in np.nonzero(counts)[0] if i > 0]:
        if counts[b] < params.hull_min_pixels:
            continue
        x0, y0, x1, y1 = boxes[b]
        crop, dcrop, hmask = inst[y0:y1, x0:x1], depth[y0:y1, x0:x1], hull(b)
        inside = np.bincount(crop[hmask], minlength=n)
        need = max(params.hull_min_pixels, params.hull_min_frac * counts[b])
        cands = [int(a) for a in np.nonzero(inside >= need)[0] if a > 0 and a != b
                 and (b, int(a)) not in edges and (int(a), b) not in edges]
        if not cands:
            continue
        own = dcrop[(crop == b) & (dcrop > 0)]
        if own.size == 0:
            continue
        d_b = float(np.median(own))
        for a in cands:
            sel = hmask & (crop == a) & (dcrop > 0)
            if sel.sum() < params.hull_min_pixels or float(np.median(dcrop[sel])) > d_b - params.hull_min_gap:
                continue
            ys, xs = np.nonzero(sel)
            nearer = float(np.mean(dcrop[sel] <= d_b - params.hull_min_gap))
            rel = Relation(b, a, float(len(ys)), (0, 0), 0.05 * float(len(ys)) ** 0.5, nearer)
            if with_points:
                rel.point = _nearest_to_centroid(ys + y0, xs + x0)
            edges[(b, a)] = rel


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


@dataclass(frozen=True)
class GeometricSettings(GeometricParams):
    """The geometric reasoner's settings: the thresholds, then how it answers.

    Attributes:
        style: SoM reasoning style; ``auto`` reads it off the system prompt.
        cache_size: analysed images kept for later queries on the same image.
    """

    style: str = "auto"
    cache_size: int = 64


@register("geometric")
class GeometricReasoner(BaseReasoner):
    """Perception-only reasoner on RGB-D and visible masks; CPU, milliseconds per image.

    Args:
        **settings: fields of :class:`GeometricSettings` (the thresholds of :class:`GeometricParams`,
            ``style``, ``cache_size``).
    """

    name = "geometric"
    inputs = frozenset({"depth", "instance_map", "names"})
    reads_image_file = False  # image_path only keys its cache
    Settings = GeometricSettings

    def __init__(self, **settings: Any) -> None:
        self.params = self.configure(settings)  # the settings are the analysis thresholds too
        from unograsp.reasoners.geometric_seen import SHADOW_SIDES

        if self.params.shadow_side not in SHADOW_SIDES:
            raise ValueError(f"geometric: shadow_side must be one of {', '.join(SHADOW_SIDES)}, "
                             f"got {self.params.shadow_side!r}")
        self._cache = ViewCache(self.config.cache_size)

    def analysis(self, req: Request) -> ImageAnalysis:
        if req.depth is None or req.instance_map is None:
            raise ValueError("geometric needs depth and the instance map in the request")
        return self._cache.get(req, lambda: analyze(req.depth, req.instance_map, self.params))

    def _one(self, req: Request) -> str:
        analysis = self.analysis(req)
        target = request_target(req)
        if isinstance(target, FailedOutput):
            return target
        if req.setting == "som":
            style = style_from_prompt(req.system_prompt) if self.config.style == "auto" else self.config.style
            return _scored(analysis, target, answer(analysis, target, "som", style=style))
        return _scored(analysis, target, answer(analysis, target, "nlp", names=req.names or {}))

    def reason(self, requests: list[Request]) -> list[str]:
        return [self._one(r) for r in requests]


def _scored(analysis: ImageAnalysis, target: int, text: str) -> str:
    """The text with raw confidences: each kept edge's vote share, and the share of graphs drawn from
    those that give the same objects to remove (uncalibrated: the learned reasoner calibrates its own)."""
    from unograsp.query import target_query
    from unograsp.reasoners.confidence import ScoredOutput

    by = analysis.obstructed_by()
    by.setdefault(target, [])
    tops = target_query(by, target, max_paths=1).tops
    probs = {k: r.share for k, r in analysis.relations.items()}
    return ScoredOutput(text, analysis.sampler().agreement(target, tops), probs)
