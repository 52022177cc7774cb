"""Instance segmenter models: what a learned segmenter returns for a rendered instance map.

The renderer's instance map is exact. A segmentation model's is not: its
boundaries are ragged and bleed into neighbours, touching objects of similar
colour come out as one segment, long thin objects break in two, and small or
mostly hidden objects are missed. The models here turn an ideal visible
instance map into such an observation and say which true objects each
segment covers, so an answer given in segment ids can be judged in object
ids (spec §8).

Models (``SEGMENTERS``):

- ``ideal``: the map unchanged.
- ``ragged``: each boundary pixel (one with a 4-neighbour of another id,
  background included) takes a neighbour's id with probability 0.25 and
  becomes background with probability 0.25.
- ``realistic``: in this order, misses (an object under ``SMALL_PX`` visible
  pixels or under ``HIDDEN_FRACTION`` visible becomes background with
  probability ``MISS_P``), merges (two objects that touch in the map, with mean
  colours closer than ``MERGE_RGB_DISTANCE``, become one with probability
  ``MERGE_P``: the larger one's id), splits (an object thinner than
  ``THIN_RATIO`` along its main axis is cut in two across it with probability
  ``SPLIT_P``: the far half takes a fresh id above every object id), bleeding
  (with probability ``BLEED_P`` an object's segment grows by one pixel over its
  neighbours and the background), then the ``ragged`` boundary.

The returned mapping has one entry per segment id in the degraded map: the
true object ids it covers (a merged segment lists both, a split part lists
its object). Every model is a pure function of its inputs and ``seed``.

``relabel=True`` gives the segments ids of the segmenter's own, as a model
run on each new frame does: every segment gets a fresh id above every object
id (distinct ids drawn from ``seed`` out of ``RELABEL_SPAN`` times as many), so an id says nothing about which
object it is and a new frame (another seed) numbers the same objects
differently. The robot relabels the ``realistic`` segmenter's frames
(:data:`RELABELLED`). The mapping then lists first the object a segment
stands for (:func:`stands_for`).
"""

from __future__ import annotations

import numpy as np

RAGGED_TAKE_NEIGHBOUR_P = 0.25
RAGGED_BACKGROUND_P = 0.25
SMALL_PX = 150           # visible pixels; about a 12x12 px patch, under what a segmenter proposes
HIDDEN_FRACTION = 0.2    # visible share of the amodal mask under which an object is "mostly hidden"
MISS_P = 0.5
MERGE_RGB_DISTANCE = 40.0  # Euclidean distance of mean RGB (0..255)
MERGE_P = 0.5
MERGE_MIN_CONTACT_PX = 5   # boundary pixels two segments must share to count as touching
THIN_RATIO = 0.25          # minor / major axis of the visible mask
SPLIT_MIN_PX = 200         # a split needs two halves a segmenter could propose
SPLIT_P = 0.5
BLEED_P = 0.3

SEGMENTERS = ("ideal", "ragged", "realistic")
# Segmenters whose ids the robot draws afresh at every frame (a model's instance ids carry no identity from one
# frame to the next); ``ragged`` keeps the object ids so that its boundary effect is measured alone.
RELABELLED = ("realistic",)
RELABEL_SPAN = 4  # relabelled ids are drawn from 4x as many ids as there are segments: frames rarely agree

_SHIFTS = ((0, 1), (0, -1), (1, 0), (-1, 0))


def degrade_instances(name: str, instance_map: np.ndarray, rgb: np.ndarray | None, depth_m: np.ndarray | None,
                      seed: int, visible_fraction: dict[int, float] | None = None, relabel: bool = False,
                      ) -> tuple[np.ndarray, dict[int, tuple[int, ...]]]:
    """The instance map segmenter ``name`` would return for the ideal ``instance_map``.

    Args:
        name: one of ``SEGMENTERS``.
        instance_map: (H, W) int visible object ids, 0 = background.
        rgb: (H, W, 3) uint8 colour (merges join objects of similar colour); None: no merges.
        depth_m: (H, W) metres; unused by the current models, kept so a model may read it.
        seed: the random seed (see :func:`unograsp.sim.perception.perception_seed`).
        visible_fraction: {object id: visible share of its amodal mask}; None judges
            "mostly hidden" unknown (only small objects are missed).
        relabel: give the segments fresh ids above every object id, in an order drawn from ``seed``
            (the object each stands for first in the mapping).

    Returns:
        (the degraded (H, W) int32 map, {segment id: the true object ids it covers}).

    Raises:
        ValueError: an unknown segmenter name or mismatched shapes.
    """
    del depth_m
    if name not in SEGMENTERS:
        raise ValueError(f"unknown segmenter {name!r} (known: {', '.join(SEGMENTERS)})")
    inst = np.asarray(instance_map)
    if inst.ndim != 2:
        raise ValueError(f"instance map must be (H, W), got shape {inst.shape}")
    if rgb is not None and np.asarray(rgb).shape[:2] != inst.shape:
        raise ValueError(f"rgb shape {np.asarray(rgb).shape} does not match the instance map {inst.shape}")
    seg = inst.astype(np.int32).copy()
    if seg.size and seg.min() < 0:
        raise ValueError("instance ids must be 0 (background) or positive")
    covers = {i: (i,) for i in _areas(seg)}
    top = max([*covers, *(visible_fraction or {})], default=0)  # the largest object id known
    if name == "ideal":
        return _relabelled(seg, covers, top, seed) if relabel else (seg, covers)
    rngs = [np.random.default_rng([int(seed) & (2**64 - 1), k]) for k in range(5)]
    if name == "realistic":
        fresh = top + 1  # above every object id
        seg, covers = _miss(seg, covers, visible_fraction, rngs[0])
        seg, covers = _merge(seg, covers, rgb, rngs[1])
        seg, covers = _split(seg, covers, fresh, rngs[2])
        seg = _bleed(seg, rngs[3])
    seg = ragged(seg, rngs[4])
    covers = {s: covers[s] for s in sorted(_areas(seg))}
    return _relabelled(seg, covers, top, seed) if relabel else (seg, covers)


def stands_for(segment: int, mapping: dict[int, tuple[int, ...]]) -> int:
    """The object a segment stands for: its own id when it covers that object, else the first it lists.

    An unrelabelled merge keeps its largest object's id; a split part and a
    relabelled segment (whose id is no object's) list that object first.
    Raises KeyError for an id that is no segment of ``mapping``.
    """
    ids = mapping[segment]
    return segment if segment in ids else ids[0]


def object_ids(ids, mapping: dict[int, tuple[int, ...]] | None) -> list[int]:
    """An answer's segment ids as object ids, each once (a split part as its object, a merged segment as the
    object it stands for; 0 and ids that are no segment stay as named). No mapping: ``ids`` as they are.

    The one rule by which an answer in a segmenter's ids is judged, in the robot and on a bench.
    """
    if not mapping:
        return [int(i) for i in ids]
    return list(dict.fromkeys(stands_for(int(i), mapping) if int(i) in mapping else int(i) for i in ids))


def segment_of(target: int, mapping: dict[int, tuple[int, ...]] | None, instance_map: np.ndarray | None = None) -> int:
    """The segment a user points at for object ``target``: its own, else the largest that covers it.

    Segments that stand for the target (its own, its split parts, a relabelled
    one) come before a merged segment that stands for another object; among
    those, the one of the most pixels in ``instance_map`` (without it, the
    lowest id). A missed target has no segment: ``target`` itself is returned.
    """
    if not mapping or (target in mapping and stands_for(target, mapping) == target):
        return int(target)
    holders = [s for s, ids in mapping.items() if target in ids]
    if not holders:
        return int(target)
    seg = None if instance_map is None else np.asarray(instance_map)
    areas = {s: 0 if seg is None else int(np.count_nonzero(seg == s)) for s in holders}
    return max(holders, key=lambda s: (stands_for(s, mapping) == target, areas[s], -s))


def _relabelled(seg: np.ndarray, covers: dict[int, tuple[int, ...]], top: int, seed: int,
                ) -> tuple[np.ndarray, dict[int, tuple[int, ...]]]:
    """The segments renumbered with distinct ids drawn from top+1 .. top+RELABEL_SPAN·n (seeded), the object
    each stands for first."""
    old = sorted(covers)
    span = max(RELABEL_SPAN * len(old), 1)
    fresh = top + 1 + np.random.default_rng([int(seed) & (2**64 - 1), 5]).choice(span, size=len(old), replace=False)
    lut = np.zeros(max(old, default=0) + 1, dtype=np.int64)
    out: dict[int, tuple[int, ...]] = {}
    for s, new in zip(old, fresh.tolist()):
        lut[s] = new
        own = stands_for(s, covers)
        out[int(new)] = (own, *sorted(i for i in covers[s] if i != own))
    relabelled = np.where(seg > 0, lut[np.minimum(seg, lut.size - 1)], 0).astype(np.int32)
    return relabelled, dict(sorted(out.items()))


def _neighbours(seg: np.ndarray) -> np.ndarray:
    """(4, H, W): each pixel's 4-neighbour ids (the image edge repeats itself)."""
    h, w = seg.shape
    padded = np.pad(seg, 1, mode="edge")
    return np.stack([padded[1 + dy:1 + dy + h, 1 + dx:1 + dx + w] for dy, dx in _SHIFTS])


def boundary_neighbour(seg: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """For each pixel, the id of a 4-neighbour that differs from it (a random one); -1 where none does."""
    neigh = _neighbours(seg)
    differs = neigh != seg[None]
    ys, xs = np.nonzero(differs.any(axis=0))
    out = np.full(seg.shape, -1, dtype=np.int64)
    if ys.size == 0:
        return out
    # Look at the neighbours in a random cyclic order; the first that differs wins.
    order = (rng.integers(0, 4, size=ys.size)[None, :] + np.arange(4)[:, None]) % 4
    first = np.take_along_axis(differs[:, ys, xs], order, axis=0).argmax(axis=0)
    direction = order[first, np.arange(ys.size)]
    out[ys, xs] = neigh[direction, ys, xs]
    return out


def ragged(seg: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Boundary pixels of objects take a neighbour's id (25 %) or background (25 %)."""
    neighbour = boundary_neighbour(seg, rng)
    ys, xs = np.nonzero((neighbour >= 0) & (seg != 0))
    u = rng.random(ys.size)
    out = seg.copy()
    take = u < RAGGED_TAKE_NEIGHBOUR_P
    out[ys[take], xs[take]] = neighbour[ys[take], xs[take]]
    gone = (u >= RAGGED_TAKE_NEIGHBOUR_P) & (u < RAGGED_TAKE_NEIGHBOUR_P + RAGGED_BACKGROUND_P)
    out[ys[gone], xs[gone]] = 0
    return out


def touching_pairs(seg: np.ndarray) -> dict[tuple[int, int], int]:
    """{(a, b) with a < b: the number of 4-adjacent pixel pairs between objects a and b} (background left out)."""
    counts: dict[tuple[int, int], int] = {}
    for a, b in ((seg[:, 1:], seg[:, :-1]), (seg[1:, :], seg[:-1, :])):
        m = (a != b) & (a != 0) & (b != 0)
        lo, hi = np.minimum(a[m], b[m]).astype(np.int64), np.maximum(a[m], b[m]).astype(np.int64)
        if lo.size == 0:
            continue
        keys, n = np.unique(lo * (1 << 32) + hi, return_counts=True)
        for key, c in zip(keys.tolist(), n.tolist()):
            pair = (key >> 32, key & 0xFFFFFFFF)
            counts[pair] = counts.get(pair, 0) + c
    return counts


def _areas(seg: np.ndarray) -> dict[int, int]:
    n = np.bincount(seg.ravel())
    return {int(i): int(n[i]) for i in np.flatnonzero(n) if i != 0}


def _miss(seg, covers, visible_fraction, rng):
    areas = _areas(seg)
    out = seg.copy()
    for oid in sorted(areas):
        u = rng.random()  # drawn for every object so one object's fate does not shift another's
        small = areas[oid] < SMALL_PX
        hidden = visible_fraction is not None and visible_fraction.get(oid, 1.0) < HIDDEN_FRACTION
        if (small or hidden) and u < MISS_P:
            out[out == oid] = 0
    return out, covers


def _merge(seg, covers, rgb, rng):
    if rgb is None:
        return seg, covers
    import cv2

    areas = _areas(seg)
    pairs = touching_pairs(seg)
    rgb_c = np.ascontiguousarray(rgb, dtype=np.uint8)
    # Mean colours of the objects that touch another (the only ones a merge can join).
    mean = {oid: np.array(cv2.mean(rgb_c, mask=(seg == oid).astype(np.uint8))[:3])
            for oid in sorted({i for pair in pairs for i in pair})}
    parent = {oid: oid for oid in areas}

    def root(i: int) -> int:
        while parent[i] != i:
            i = parent[i]
        return i

    for (a, b), contact in sorted(pairs.items()):
        u = rng.random()
        if contact < MERGE_MIN_CONTACT_PX or np.linalg.norm(mean[a] - mean[b]) >= MERGE_RGB_DISTANCE:
            continue
        if u < MERGE_P:
            ra, rb = root(a), root(b)
            if ra != rb:
                parent[rb] = ra
    groups: dict[int, list[int]] = {}
    for oid in areas:
        groups.setdefault(root(oid), []).append(oid)
    out = seg.copy()
    new_covers = dict(covers)
    for members in groups.values():
        if len(members) < 2:
            continue
        # The merged segment keeps the id of its largest object (ties: the lower id).
        keep = max(members, key=lambda i: (areas[i], -i))
        for m in members:
            out[seg == m] = keep
            new_covers.pop(m, None)
        new_covers[keep] = tuple(sorted(i for m in members for i in covers[m]))
    return out, new_covers


def _split(seg, covers, next_id, rng):
    out = seg.copy()
    new_covers = dict(covers)
    import cv2

    for oid, area in sorted(_areas(seg).items()):
        u = rng.random()
        if area < SPLIT_MIN_PX or u >= SPLIT_P:
            continue
        mask = (seg == oid).astype(np.uint8)
        mo = cv2.moments(mask, binaryImage=True)
        mx, my = mo["m10"] / mo["m00"], mo["m01"] / mo["m00"]
        cov = np.array([[mo["mu20"], mo["mu11"]], [mo["mu11"], mo["mu02"]]]) / mo["m00"]
        evals, evecs = np.linalg.eigh(cov)
        if evals[1] <= 0 or np.sqrt(max(evals[0], 0.0) / evals[1]) >= THIN_RATIO:
            continue
        ys, xs = np.nonzero(seg == oid)
        pts = np.stack([xs, ys], axis=1).astype(np.float64)
        far = (pts - np.array([mx, my])) @ evecs[:, 1] > 0
        out[ys[far], xs[far]] = next_id
        new_covers[next_id] = covers[oid]
        next_id += 1
    return out, new_covers


def _bleed(seg, rng):
    """Segments drawn to bleed grow by one pixel (4-neighbourhood) over whatever lies next to them."""
    areas = _areas(seg)
    bleeds = np.zeros(max(areas, default=0) + 1, dtype=bool)
    for oid in sorted(areas):
        bleeds[oid] = rng.random() < BLEED_P
    out = seg.copy()
    if not bleeds.any():
        return out
    taken = np.zeros(seg.shape, dtype=bool)
    # Neighbours in a fixed order; a pixel next to two bleeding segments takes the first.
    for nb in _neighbours(seg):
        grow = bleeds[nb] & (nb != seg) & ~taken
        out[grow] = nb[grow]
        taken |= grow
    return out
