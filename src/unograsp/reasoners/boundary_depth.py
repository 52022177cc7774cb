"""Depth on each side of a mask boundary, read from valid pixels only.

A real RGB-D camera leaves pixels without depth (0, NaN or inf) exactly
where two objects meet: the occlusion shadow of a stereo pair, the flying
pixels a structured-light camera removes. The reasoners compare depth
across boundaries, so a missing pixel there must never be read as a
distance, and the evidence it would have given should come from the
nearest valid pixel of the same object a few pixels further from the
boundary. :func:`clean_depth` turns every invalid value into 0 (the one
"missing" value the reasoners test for), and :func:`side_depths` finds, for
each end of a crossing, the first valid pixel of the same object walking
away from the boundary.
"""

from __future__ import annotations

import numpy as np

#: Pixels a crossing end walks away from the boundary to find valid depth of its own object. The
#: occlusion shadow of a stereo pair is f·b·(1/z_near − 1/z_far) wide: with f ≈ 600 px and a 12 cm
#: baseline at 0.8 m, 6 px behind a 5 cm step and 10 px behind an 8 cm one. Measured on a generated
#: bench under the stereo model with ragged masks (geometric Balanced SR-F1): 4 px 81.9, 10 px 85.0,
#: 16 px 85.2, while the learned reasoner moved by under half a point; further out the pixel found
#: describes another part of the object, not the boundary.
REACH = 10


def clean_depth(depth: np.ndarray) -> np.ndarray:
    """Depth as float32 metres with every invalid value (NaN, inf, 0 or negative) set to 0."""
    d = np.asarray(depth, dtype=np.float32)
    bad = ~np.isfinite(d) | (d < 0)
    if bad.any():
        d = np.where(bad, np.float32(0), d)
    return d


def side_depths(flat_d: np.ndarray, flat_lab: np.ndarray, idx: np.ndarray, ys: np.ndarray, xs: np.ndarray,
                dy: int, dx: int, shape: tuple[int, int], reach: int | None = None, average: int = 1) -> np.ndarray:
    """Depth at crossing ends: the mean of the first ``average`` valid pixels of the same object walking away.

    The walk starts at the end itself and goes at most ``reach`` pixels further, and stops where it
    leaves the end's object, so a missing pixel is replaced by its object's nearest valid depth and
    never by another object's.

    Args:
        flat_d: the cleaned depth, raveled (0 = missing).
        flat_lab: the instance map, raveled.
        idx, ys, xs: flat index, row and column of each crossing end.
        dy, dx: the direction that leads away from the boundary, one pixel per step.
        shape: the image's (height, width).
        reach: the most pixels walked beyond the end (None: :data:`REACH`).
        average: valid pixels averaged (1: the nearest one only; more damps a noisy sensor's depth).

    Returns:
        Depth per end, 0 where no valid pixel of its object was found.
    """
    h, w = shape
    reach = REACH if reach is None else reach
    d = flat_d[idx].astype(np.float32)
    if average <= 1 and (d > 0).all():
        return d
    if average <= 1:
        return _nearest_valid(d, flat_d, flat_lab, idx, ys, xs, dy, dx, shape, reach)
    total = np.where(d > 0, d, 0).astype(np.float64)
    count = (d > 0).astype(np.int32)
    todo = np.nonzero(count < average)[0]
    lab = flat_lab[idx[todo]]
    for k in range(1, reach + 1):
        if not len(todo):
            break
        y, x = ys[todo] + k * dy, xs[todo] + k * dx
        inside = (y >= 0) & (y < h) & (x >= 0) & (x < w)
        j = np.where(inside, y * w + x, 0)
        same = inside & (flat_lab[j] == lab)
        val = np.where(same, flat_d[j], 0)
        found = val > 0
        total[todo[found]] += val[found]
        count[todo[found]] += 1
        keep = same & (count[todo] < average)  # stop where the walk leaves the object, or has enough
        todo, lab = todo[keep], lab[keep]
    return np.where(count > 0, total / np.maximum(count, 1), 0).astype(np.float32)


def _nearest_valid(d: np.ndarray, flat_d: np.ndarray, flat_lab: np.ndarray, idx: np.ndarray, ys: np.ndarray,
                   xs: np.ndarray, dy: int, dx: int, shape: tuple[int, int], reach: int) -> np.ndarray:
    """:func:`side_depths` with ``average`` 1: every missing end's whole walk in one pass.

    The same answer as walking step by step (the first valid pixel before the walk leaves the end's
    object), from one ``(ends, reach)`` grid of the pixels walked instead of ``reach`` rounds of a
    dozen small array operations each: a stereo view has thousands of missing ends per direction,
    and the rounds' fixed costs were most of its time.
    """
    h, w = shape
    out = d.copy()
    todo = np.nonzero(d <= 0)[0]
    if not len(todo) or reach < 1:
        return out
    # Steps each end may take before the image's edge (only the edges the direction walks towards).
    room = np.full(len(todo), reach, np.int64)
    if dy:
        room = np.minimum(room, (h - 1 - ys[todo]) if dy > 0 else ys[todo])
    if dx:
        room = np.minimum(room, (w - 1 - xs[todo]) if dx > 0 else xs[todo])
    k = np.arange(1, reach + 1, dtype=np.int64)
    inside = k <= room[:, None]
    j = idx[todo].astype(np.int64)[:, None] + k * (dy * w + dx)
    j = np.where(inside, j, 0)
    same = flat_lab[j] == flat_lab[idx[todo]][:, None]
    same &= inside
    same = np.logical_and.accumulate(same, axis=1)  # the walk stops where it first leaves the object
    val = flat_d[j]
    found = (val > 0) & same
    first = found.argmax(axis=1)
    rows = np.nonzero(found[np.arange(len(todo)), first])[0]
    out[todo[rows]] = val[rows, first[rows]].astype(np.float32)
    return out
