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
#: occlusion shadow of a stereo camera at bin distances is a few pixels wide; further than this the
#: pixel found describes another part of the object, not the boundary.
REACH = 4


def clean_depth(depth: np.ndarray) -> np.ndarray:
    """Depth as float32 metres with every invalid value (NaN, inf, 0 or negative) set to 0."""
    d = np.asarray(depth, dtype=np.float32)
    bad = ~np.isfinite(d) | (d < 0)
    if bad.any():
        d = np.where(bad, np.float32(0), d)
    return d


def side_depths(flat_d: np.ndarray, flat_lab: np.ndarray, idx: np.ndarray, ys: np.ndarray, xs: np.ndarray,
                dy: int, dx: int, shape: tuple[int, int], reach: int = REACH) -> tuple[np.ndarray, np.ndarray]:
    """Depth at crossing ends, or at the first valid pixel of the same object up to ``reach`` px further.

    Args:
        flat_d: the cleaned depth, raveled (0 = missing).
        flat_lab: the instance map, raveled.
        idx, ys, xs: flat index, row and column of each crossing end.
        dy, dx: the direction that leads away from the boundary, one pixel per step.
        shape: the image's (height, width).
        reach: the most pixels walked.

    Returns:
        (depth per end, 0 where no valid pixel of its object was found; flat index of the pixel read).
    """
    h, w = shape
    d = flat_d[idx].copy()
    at = idx.copy()
    todo = np.nonzero(d <= 0)[0]
    if not len(todo):
        return d, at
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
        d[todo[found]], at[todo[found]] = val[found], j[found]
        keep = same & ~found  # stop where the walk leaves the object
        todo, lab = todo[keep], lab[keep]
    return d, at
