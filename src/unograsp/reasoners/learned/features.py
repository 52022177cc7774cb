"""Per-pair features of one view, from depth and the visible instance map only.

A candidate is an ordered pair ``(b, a)``: "is B obstructed by A?". Pairs
whose visible masks touch (boundary crossings 2 px apart, the geometric
reasoner's votes), come within 6 px (a thin object between them), or where
one shows inside the other's convex hull (a third object may cover their
shared boundary) are candidates in both directions; every other pair is
taken as "no edge". The features describe the depth step across the shared
boundary (vote shares at several gaps, gap quantiles, the same 6 px out and
how depth bends on each side), how much of A lies inside B's hull and how
near it is there, how much of a small window each object fills on its
side of the boundary (an occluder's outline is convex there), the sizes and heights of both objects, how much of
each one's outline the other takes, and how the view was seen (where depth is missing at the pair's boundary,
on which side, and how much of the view's depth is missing and how ragged its masks are). All of them are ratios or logs, so
they carry over between image sizes and camera heights. docs/LEARNED.md
says which were measured to help.

Depth a camera could not measure (0, NaN, inf) is missing, never a distance:
the mask features count every crossing of two masks, the depth features only
those with valid depth on both sides, read at the nearest valid pixel of
each end's own object (:mod:`unograsp.reasoners.boundary_depth`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from unograsp.reasoners.boundary_depth import clean_depth, side_depths
from unograsp.reasoners.geometric import object_boxes

#: Crossing step (pixels) and the gaps (metres) at which "A is nearer" is counted.
STEP = 2
FAR_STEP = 6
# Both axes and both diagonals, at either step (axes only at the wide step: val NLL 0.090 instead of 0.087).
_DIRECTIONS = ((0, 1), (1, 0), (1, 1), (1, -1))
GAPS = (0.002, 0.004, 0.01, 0.02)
_CLIP = 0.1  # metres: a gap beyond this is "far behind", whatever the distance
#: Metres: valid depths on both sides of a crossing closer than this leave no room for an occlusion shadow.
SHADOW_MIN_STEP = 0.004

FEATURES = (
    "log_crossings", "near_2mm", "near_4mm", "near_10mm", "near_20mm", "far_4mm", "far_10mm", "consistency",
    "gap_p25", "gap_median", "gap_p75", "gap_mean",
    "a_in_hull_b", "log_a_in_hull_b", "b_in_hull_a", "log_b_in_hull_a", "hull_gap", "has_hull_gap",
    "log_area_a", "log_area_b", "log_area_ratio", "median_depth_gap", "top_gap", "height_a", "height_b",
    "share_of_b_contacts", "share_of_a_contacts", "crossings_per_side_b", "neighbours_b", "neighbours_a",
    "centroid_distance", "est_ratio", "a_edge_rise", "b_edge_rise",
    "log_far_crossings", "far_near_4mm", "far_far_4mm", "bend_a", "bend_b",
    "a_fill_3px", "b_fill_3px", "a_fill_8px", "b_fill_8px", "fill_3px_b_minus_a", "fill_8px_b_minus_a",
    "valid_share", "a_shadow_share", "b_shadow_share", "view_invalid_share", "view_raggedness",
)
#: Half-widths (pixels) of the windows in which each boundary pixel's own object share is measured.
FILL_RADII = (3, 8)


@dataclass
class PairFeatures:
    """The candidates of one view and their feature rows.

    Attributes:
        nodes: the visible ids, ascending.
        pairs: ``(k, 2)`` int array of ``(b, a)`` (B obstructed by A?).
        x: ``(k, len(FEATURES))`` float32 feature rows, one per pair.
        area: per id its visible pixel count.
        hidden: per pair the estimated pixels of B hidden by A (the ratio the traces print starts here).
        instance_map: the map (not copied), for the points of the edges an answer prints.
    """

    nodes: list[int]
    pairs: np.ndarray
    x: np.ndarray
    area: dict[int, int]
    hidden: np.ndarray
    instance_map: np.ndarray | None = field(default=None, repr=False)
    boxes: dict[int, tuple[int, int, int, int]] = field(default_factory=dict, repr=False)
    missed: int = 0  # training only: the bench's edges between visible objects that are no candidate


def _crossings(lab: np.ndarray, depth: np.ndarray, step: int, directions) -> tuple[np.ndarray, ...]:
    """Pixel pairs ``step`` apart that join two different objects, with the depth on each side.

    Every crossing of the masks is returned, whatever the depth says; the depth of each end is read
    from the nearest valid pixel of its own object walking away from the boundary
    (:func:`~unograsp.reasoners.boundary_depth.side_depths`), and is 0 where none was found.

    Returns (first labels, second labels, depth first, depth second, flat index of first, of second).
    ``lab`` is the instance map as uint8 (a quarter of the memory traffic of int32).
    """
    h, w = lab.shape
    flat_d, flat_l = depth.ravel(), lab.ravel()
    parts = []
    for dy, dx in directions:
        oy, ox = dy * step, dx * step
        fx0, fx1 = (0, w - ox) if ox >= 0 else (-ox, w)
        a = lab[0:h - oy, fx0:fx1]
        b = lab[oy:h, fx0 + ox:fx1 + ox]
        m = a != b
        m &= a > 0
        m &= b > 0
        flat = np.flatnonzero(m)  # one index array: about twice as fast as 2-D nonzero on a full image
        if not len(flat):
            continue
        ys, xs = np.divmod(flat, m.shape[1])
        xs += fx0
        i1 = ys * w + xs
        i2 = i1 + (oy * w + ox)
        d1 = side_depths(flat_d, flat_l, i1, ys, xs, -dy, -dx, (h, w))
        d2 = side_depths(flat_d, flat_l, i2, ys + oy, xs + ox, dy, dx, (h, w))
        parts.append((flat_l[i1].astype(np.int64), flat_l[i2].astype(np.int64), d1, d2, i1, i2))
    if not parts:
        e = np.zeros(0, dtype=np.int64)
        z = np.zeros(0, dtype=np.float32)
        return e, e, z, z, e, e
    return tuple(np.concatenate(p) for p in zip(*parts))


def _group_stats(code: np.ndarray, gap: np.ndarray, n_codes: int) -> dict[str, np.ndarray]:
    """Per code: count, counts at each gap threshold, and gap quantiles (one sort over all crossings)."""
    # One float sort orders by code, then gap: the clipped gap is scaled into [0, 1) and added to the code.
    key = np.sort(code + (np.clip(gap, -_CLIP, _CLIP) + _CLIP) / (2 * _CLIP + 1e-9))
    code = key.astype(np.int64)
    gap = (key - code) * (2 * _CLIP + 1e-9) - _CLIP
    count = np.bincount(code, minlength=n_codes)
    out = {"count": count}
    for g in GAPS:
        out[f"near_{g}"] = np.bincount(code[gap >= g], minlength=n_codes)
    for g in (0.004, 0.01):
        out[f"far_{g}"] = np.bincount(code[gap <= -g], minlength=n_codes)
    clipped = np.clip(gap, -_CLIP, _CLIP)
    out["sum"] = np.bincount(code, weights=clipped, minlength=n_codes)
    start = np.concatenate([[0], np.cumsum(count)[:-1]])
    for name, q in (("p25", 0.25), ("p50", 0.5), ("p75", 0.75)):
        idx = np.minimum(start + (count * q).astype(np.int64), max(len(gap) - 1, 0))
        out[name] = np.where(count > 0, clipped[idx] if len(gap) else 0.0, 0.0)
    return out


def _own_fill(inst: np.ndarray, boxes: dict, r: int) -> np.ndarray:
    """Per pixel, the share of the (2r+1)^2 window around it that its own object fills (0 on the background).

    Where two masks meet, an occluder's outline is convex (its share falls under one half) while the
    surface it covers wraps around it (above one half); two objects that only stand side by side
    give about one half each. Box filters over each object's box, so the cost follows the objects' sizes.
    """
    h, w = inst.shape
    out = np.zeros(inst.shape, np.float32)
    k = 2 * r + 1
    for lab, (x0, y0, x1, y1) in boxes.items():
        x0, y0, x1, y1 = max(x0 - r, 0), max(y0 - r, 0), min(x1 + r, w), min(y1 + r, h)
        m = inst[y0:y1, x0:x1] == lab
        share = cv2.boxFilter(m.astype(np.float32), -1, (k, k), normalize=True, borderType=cv2.BORDER_CONSTANT)
        out[y0:y1, x0:x1][m] = share[m]
    return out


def _median_and_p5(d: np.ndarray) -> tuple[float, float]:
    """``np.median(d)`` and ``np.percentile(d, 5)`` (linear) of float32 values, from one sort.

    The same numbers to the last bit (numpy's two calls cost a tenth of a millisecond per object in
    overhead; ``tests/reasoners/test_learned.py`` compares them on random and real arrays).
    """
    s = np.sort(d)
    n = len(s)
    m = n // 2
    median = s[m] if n % 2 else (s[m - 1] + s[m]) / np.float32(2)
    v = (n - 1) * 0.05
    lo = int(v)
    g = v - lo
    a, b = s[lo], s[min(lo + 1, n - 1)]
    step = np.float32(b - a)
    p5 = b - step * (1 - g) if g >= 0.5 else a + step * g  # numpy's own interpolation, both branches
    return float(median), float(p5)


def _object_depths(inst: np.ndarray, depth: np.ndarray, boxes: dict) -> dict[int, tuple[float, float]]:
    """Per id the median and 5th-percentile (nearest part) of its valid depth (every other row and column)."""
    out = {}
    for k, (x0, y0, x1, y1) in boxes.items():
        d = depth[y0:y1:2, x0:x1:2][(inst[y0:y1:2, x0:x1:2] == k)]
        d = d[d > 0]
        if not d.size:  # a sliver the half grid misses
            d = depth[y0:y1, x0:x1][(inst[y0:y1, x0:x1] == k)]
            d = d[d > 0]
        out[k] = _median_and_p5(d) if d.size else (0.0, 0.0)
    return out


def _outlines(inst, boxes, nodes) -> dict[int, np.ndarray]:
    """Per id the convex hull of its visible mask, as points in image coordinates."""
    out = {}
    for b in nodes:
        x0, y0, x1, y1 = boxes[b]
        mb = (inst[y0:y1, x0:x1] == b).astype(np.uint8)
        contours, _ = cv2.findContours(mb, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        out[b] = cv2.convexHull(np.concatenate(contours)).reshape(-1, 2) + np.int32([x0, y0])
    return out


def _inside(inst, depth, poly: np.ndarray, n: int, want_depth: bool):
    """Pixel counts per id inside a convex polygon, and (optionally) per id its mean depth there."""
    h, w = inst.shape
    x0, y0 = np.maximum(np.floor(poly.min(axis=0)).astype(int), 0)
    x1, y1 = np.minimum(np.ceil(poly.max(axis=0)).astype(int) + 1, (w, h))
    mask = np.zeros((y1 - y0, x1 - x0), np.uint8)
    cv2.fillConvexPoly(mask, np.round(poly - np.float32([x0, y0])).astype(np.int32), 1)
    mask = mask.view(bool)
    labels = inst[y0:y1, x0:x1][mask]
    counts = np.bincount(labels, minlength=n)
    med: dict[int, float] = {}
    if want_depth:
        d = depth[y0:y1, x0:x1][mask]
        ok = d > 0
        valid = np.bincount(labels[ok], minlength=n)
        total = np.bincount(labels[ok], weights=d[ok], minlength=n)
        med = {int(i): float(total[i] / valid[i]) for i in np.nonzero(valid)[0] if i > 0}
    return counts, med


def _hull_contents(inst, depth, boxes, nodes, n):
    """Per B: pixels of each id inside B's convex hull, and per (B, A) the mean depth of A there."""
    inside: dict[int, np.ndarray] = {}
    inside_depth: dict[tuple[int, int], float] = {}
    for b, hull in _outlines(inst, boxes, nodes).items():
        inside[b], med = _inside(inst, depth, hull.astype(np.float32), n, True)
        inside_depth.update({(b, a): v for a, v in med.items() if a != b})
        inside[b][0] = inside[b][b] = 0  # only the other objects count
    return inside, inside_depth


def _view_quality(inst: np.ndarray, depth: np.ndarray, area: dict[int, int]) -> tuple[float, float]:
    """How the whole view was seen: the share of object pixels without depth, and how ragged the masks are.

    The second is label changes between neighbouring pixels over the objects' summed sqrt(area) (about 4
    for clean convex masks, higher where a segmenter frays the boundaries). Both let the trees tell a
    clean rendered view from a real camera's and a segmenter's, so one model serves both.
    """
    fg = inst > 0
    n_fg = int(np.count_nonzero(fg))
    lost = float(np.count_nonzero(depth[fg] <= 0) / n_fg) if n_fg else 0.0
    changes = np.count_nonzero(inst[:, 1:] != inst[:, :-1]) + np.count_nonzero(inst[1:] != inst[:-1])
    scale = float(sum(np.sqrt(v) for v in area.values()))
    return lost, float(changes / scale) if scale else 0.0


#: From this id on, a view is renumbered 1..k first: the pair arrays are indexed by id (n x n of them).
COMPACT_IDS_FROM = 1024


def _compacted(depth: np.ndarray, inst: np.ndarray, min_hull_pixels: int) -> PairFeatures:
    """:func:`pair_features` on the map renumbered 1..k (order kept), every id of the result mapped back."""
    uniq, compact = np.unique(inst, return_inverse=True)
    if uniq[0] != 0:  # no background pixel: 0 stays the background all the same
        uniq, compact = np.concatenate([[0], uniq]), compact + 1
    res = pair_features(depth, compact.reshape(inst.shape).astype(np.int32), min_hull_pixels)
    back = np.asarray(uniq, dtype=np.int64)
    return PairFeatures([int(back[k]) for k in res.nodes], back[res.pairs].reshape(res.pairs.shape), res.x,
                        {int(back[k]): v for k, v in res.area.items()}, res.hidden, inst,
                        {int(back[k]): b for k, b in res.boxes.items()}, res.missed)


def pair_features(depth: np.ndarray, inst: np.ndarray, min_hull_pixels: int = 5) -> PairFeatures:
    """Candidates and their features for one view.

    Args:
        depth: HxW metres, 0 (or non-finite) invalid.
        inst: HxW visible instance ids, 0 background.
        min_hull_pixels: pixels of one object inside the other's hull that make a non-touching pair a candidate.
    """
    inst = np.asarray(inst)
    if inst.dtype.kind not in "ui" or (inst.size and inst.min() < 0):
        raise ValueError("instance ids must be integers >= 0 (0 = background)")
    if inst.size and int(inst.max()) >= COMPACT_IDS_FROM:
        return _compacted(depth, inst, min_hull_pixels)
    # uint8 when the ids allow: a quarter of the memory traffic of int32 in every full-image pass.
    inst = inst.astype(np.uint8 if inst.size == 0 or inst.max() < 256 else np.int32, copy=False)
    depth = clean_depth(depth)
    counts = np.bincount(inst.ravel())
    nodes = [int(i) for i in np.nonzero(counts)[0] if i > 0]
    area = {k: int(counts[k]) for k in nodes}
    empty = PairFeatures(nodes, np.zeros((0, 2), np.int64), np.zeros((0, len(FEATURES)), np.float32), area,
                         np.zeros(0), inst, {})
    if len(nodes) < 2:
        return empty
    n = len(counts)
    boxes = object_boxes(inst)
    lab = inst
    # Every mask crossing counts for what the masks say (contact, candidates, window fills); only those
    # with valid depth on both sides count for what depth says (the shares, quantiles and sides below).
    la, lb, d1, d2, ia, ib = _crossings(lab, depth, STEP, _DIRECTIONS)
    ok = (d1 > 0) & (d2 > 0)
    step_all = d2 - d1
    diff = step_all[ok]
    # Where the camera lost depth right at the boundary, per side: a stereo pair's occlusion shadow falls
    # on the farther surface beside the nearer one's edge, so a missing band on B's side says A is nearer.
    # A shadow needs a step: where the nearest valid depth on both sides agrees, the loss is a dark seam
    # or a hole, not a shadow, and is not counted (else two boxes of one height get an edge).
    shadow_possible = ~ok | (np.abs(step_all) >= SHADOW_MIN_STEP)
    lost1 = ((depth.ravel()[ia] <= 0) & shadow_possible).astype(np.float64)
    lost2 = ((depth.ravel()[ib] <= 0) & shadow_possible).astype(np.float64)
    # Each crossing says something about (b=lb, a=la) with gap diff (a nearer when > 0), and the reverse.
    code_all = np.concatenate([lb * n + la, la * n + lb])
    code = np.concatenate([lb[ok] * n + la[ok], la[ok] * n + lb[ok]])
    gap = np.concatenate([diff, -diff]).astype(np.float64)
    st = _group_stats(code, gap, n * n)
    mask_count = np.bincount(code_all, minlength=n * n)
    # Depth on each side of the shared boundary, to compare with each object's median (a raised or sunk rim).
    a_side = np.bincount(code, weights=np.concatenate([d1[ok], d2[ok]]).astype(np.float64), minlength=n * n)
    b_side = np.bincount(code, weights=np.concatenate([d2[ok], d1[ok]]).astype(np.float64), minlength=n * n)
    # The same at a wider step: how depth bends on each side a few pixels from the boundary.
    la6, lb6, e1, e2, _, _ = _crossings(lab, depth, FAR_STEP, _DIRECTIONS)
    ok6 = (e1 > 0) & (e2 > 0)
    code6_all = np.concatenate([lb6 * n + la6, la6 * n + lb6])
    code6 = np.concatenate([lb6[ok6] * n + la6[ok6], la6[ok6] * n + lb6[ok6]])
    diff6 = (e2 - e1)[ok6]
    gap6 = np.concatenate([diff6, -diff6])
    count6 = np.bincount(code6, minlength=n * n)
    mask_count6 = np.bincount(code6_all, minlength=n * n)
    near6 = np.bincount(code6[gap6 >= 0.004], minlength=n * n)
    far6 = np.bincount(code6[gap6 <= -0.004], minlength=n * n)
    a_side6 = np.bincount(code6, weights=np.concatenate([e1[ok6], e2[ok6]]).astype(np.float64), minlength=n * n)
    b_side6 = np.bincount(code6, weights=np.concatenate([e2[ok6], e1[ok6]]).astype(np.float64), minlength=n * n)
    inside, inside_depth = _hull_contents(inst, depth, boxes, nodes, n)
    fills = []  # per radius: mean own share on A's side and on B's side of each code's mask crossings
    for r in FILL_RADII:
        own = _own_fill(inst, boxes, r).ravel()
        fills.append((np.bincount(code_all, weights=np.concatenate([own[ia], own[ib]]).astype(np.float64), minlength=n * n),
                      np.bincount(code_all, weights=np.concatenate([own[ib], own[ia]]).astype(np.float64), minlength=n * n)))

    a_lost = np.bincount(code_all, weights=np.concatenate([lost1, lost2]), minlength=n * n)
    b_lost = np.bincount(code_all, weights=np.concatenate([lost2, lost1]), minlength=n * n)
    view_lost, view_ragged = _view_quality(inst, depth, area)

    touching = mask_count.reshape(n, n)
    cand = (touching > 0) | (mask_count6.reshape(n, n) > 0)
    for b in nodes:
        hits = np.nonzero(inside[b] >= min_hull_pixels)[0]
        cand[b, hits] = True
        cand[hits, b] = True
    np.fill_diagonal(cand, False)
    bs, as_ = np.nonzero(cand)
    if len(bs) == 0:
        return empty
    codes = bs * n + as_
    depths = _object_depths(inst, depth, boxes)
    bg = depth[::4, ::4][(inst[::4, ::4] == 0) & (depth[::4, ::4] > 0)]
    floor = float(np.median(bg)) if bg.size else max(d[0] for d in depths.values())
    contacts = touching.sum(axis=1)  # crossings of each id with any other id (both orders counted once each)
    neighbours = cand.sum(axis=1)
    cy = {k: (boxes[k][1] + boxes[k][3]) / 2 for k in nodes}
    cx = {k: (boxes[k][0] + boxes[k][2]) / 2 for k in nodes}

    t = st["count"][codes].astype(np.float64)  # crossings with valid depth on both sides
    safe_t = np.maximum(t, 1)
    tm = mask_count[codes].astype(np.float64)  # every crossing of the two masks
    safe_tm = np.maximum(tm, 1)
    near = {g: st[f"near_{g}"][codes] / safe_t for g in GAPS}
    far4, far10 = st["far_0.004"][codes] / safe_t, st["far_0.01"][codes] / safe_t
    n4, f4 = st["near_0.004"][codes], st["far_0.004"][codes]
    consistency = np.where(n4 + f4 > 0, n4 / np.maximum(n4 + f4, 1), 0.5)
    a_in_b = np.array([inside[b][a] for b, a in zip(bs.tolist(), as_.tolist())], dtype=np.float64)
    b_in_a = np.array([inside[a][b] for b, a in zip(bs.tolist(), as_.tolist())], dtype=np.float64)
    area_b = np.array([area[b] for b in bs.tolist()], dtype=np.float64)
    area_a = np.array([area[a] for a in as_.tolist()], dtype=np.float64)
    med_b = np.array([depths[b][0] for b in bs.tolist()])
    med_a = np.array([depths[a][0] for a in as_.tolist()])
    top_b = np.array([depths[b][1] for b in bs.tolist()])
    top_a = np.array([depths[a][1] for a in as_.tolist()])
    # An object without any valid depth has no distance: its depth comparisons say nothing (0), not "far".
    seen_b, seen_a = med_b > 0, med_a > 0
    seen = seen_b & seen_a
    hull_d = np.array([inside_depth.get((b, a), np.nan) for b, a in zip(bs.tolist(), as_.tolist())])
    has_hull = np.isfinite(hull_d)
    has_hull &= seen_b
    hull_gap = np.where(has_hull, np.clip(med_b - np.nan_to_num(hull_d), -_CLIP, _CLIP), 0.0)
    cdist = np.array([np.hypot(cy[b] - cy[a], cx[b] - cx[a]) for b, a in zip(bs.tolist(), as_.tolist())])
    boundary = tm / 4
    a_rise = np.where(t > 0, np.clip(med_a - a_side[codes] / safe_t, -_CLIP, _CLIP), 0.0)
    t6 = count6[codes].astype(np.float64)
    tm6 = mask_count6[codes].astype(np.float64)
    both = (t > 0) & (t6 > 0)
    bend_a = np.where(both, np.clip(a_side6[codes] / np.maximum(t6, 1) - a_side[codes] / safe_t, -_CLIP, _CLIP), 0.0)
    bend_b = np.where(both, np.clip(b_side6[codes] / np.maximum(t6, 1) - b_side[codes] / safe_t, -_CLIP, _CLIP), 0.0)
    b_rise = np.where(t > 0, np.clip(med_b - b_side[codes] / safe_t, -_CLIP, _CLIP), 0.0)
    hidden = np.maximum(a_in_b, 2.0 * boundary * near[0.004])
    fill = [np.where(tm > 0, side[codes] / safe_tm, 0.5) for pair in fills for side in pair]  # a3, b3, a8, b8
    cols = [
        np.log1p(boundary), near[0.002], near[0.004], near[0.01], near[0.02], far4, far10, consistency,
        st["p25"][codes], st["p50"][codes], st["p75"][codes], st["sum"][codes] / safe_t,
        a_in_b / area_b, np.log1p(a_in_b), b_in_a / area_a, np.log1p(b_in_a), hull_gap, has_hull.astype(float),
        np.log(area_a), np.log(area_b), np.log(area_a / area_b),
        np.where(seen, np.clip(med_b - med_a, -_CLIP, _CLIP), 0.0), np.where(seen, np.clip(top_b - top_a, -_CLIP, _CLIP), 0.0),
        np.where(seen_a, np.clip(floor - top_a, -1, 1), 0.0), np.where(seen_b, np.clip(floor - top_b, -1, 1), 0.0),
        tm / np.maximum(contacts[bs], 1), tm / np.maximum(contacts[as_], 1), boundary / np.sqrt(area_b),
        neighbours[bs].astype(float), neighbours[as_].astype(float),
        cdist / np.sqrt(area_b + area_a), hidden / (area_b + hidden),
        a_rise, b_rise,
        np.log1p(tm6 / 4), near6[codes] / np.maximum(t6, 1), far6[codes] / np.maximum(t6, 1), bend_a, bend_b,
        *fill, fill[1] - fill[0], fill[3] - fill[2],
        np.where(tm > 0, t / safe_tm, 0.0), a_lost[codes] / safe_tm, b_lost[codes] / safe_tm,
        np.full(len(codes), view_lost), np.full(len(codes), view_ragged),
    ]
    x = np.stack(cols, axis=1).astype(np.float32)
    pairs = np.stack([bs, as_], axis=1).astype(np.int64)
    return PairFeatures(nodes, pairs, x, area, hidden, inst, boxes)
