"""The geometric reasoner's reading of a real camera's occlusion shadow.

A stereo pair (or a projector beside the camera) cannot see the surface
just beside a nearer object, on the side away from the second camera: those
pixels come back without depth, in a band as wide as the disparity step
``f·b·(1/z_near − 1/z_far)``. Behind a tall object the band is wider than
any walk to valid pixels of the far object may go (about 33 px behind an
18 cm step at 0.7 m with a 12 cm baseline), so the far object has no depth
near the boundary at all, and the boundary gives no vote. But the band
itself says who is in front: missing depth bounded, on the camera's shadow
side, by the other object's depth and, on the other side, by a surface
behind it is that object's shadow. :func:`shadow_depths` reads the far
end's depth beyond the band.

Only missing pixels are read here: on depth without any (a renderer's) the
geometric reasoner gives the same analysis with or without it. The learned
reasoner's features do not use it.
"""

from __future__ import annotations

import numpy as np

#: Pixels a shadow search runs along the row: the widest band the models give at bin distances
#: (f·b ≈ 72 px·m: a 20 cm step in front of a surface at 0.7 m casts about 41 px).
SHADOW_REACH = 48

#: Which side of a nearer object its shadow lies on, and so which way to look for that object:
#: the second camera (or projector) to the right (+x) of the reference one puts the shadow on the
#: left (the ZED 2, RealSense D4xx and the models in :mod:`unograsp.sim.sensor` all do).
SHADOW_SIDES = {"left": 1, "right": -1, "none": 0}


class RowDepth:
    """The pixels with depth of one image, to find the nearest one left or right of a pixel in its row.

    Their flat indices, sorted, are found once per image; following many rows across missing depth
    is then one binary search per end, not a step per pixel.

    Args:
        depth: (H, W) cleaned depth (0 = missing).
    """

    def __init__(self, depth: np.ndarray) -> None:
        self.valid = np.flatnonzero(depth.ravel() > 0)
        self.width = depth.shape[1]

    def first(self, ys: np.ndarray, xs: np.ndarray, step: int, reach: int) -> tuple[np.ndarray, np.ndarray]:
        """The flat index of the first pixel with depth from (ys, xs) going ``step`` (+1 right, -1 left)
        along the row, and whether there is one within ``reach`` pixels."""
        at = ys.astype(np.int64) * self.width + xs
        n = len(self.valid)
        if n == 0:
            return at, np.zeros(len(at), dtype=bool)
        pos = np.searchsorted(self.valid, at, side="right") if step > 0 else np.searchsorted(self.valid, at) - 1
        ok = (pos < n) & (pos >= 0)
        hit = self.valid[np.clip(pos, 0, n - 1)]
        ok &= (hit // self.width == ys) & ((hit - at) * step <= reach)
        return hit, ok


def shadow_depths(rows: RowDepth, flat_d: np.ndarray, flat_lab: np.ndarray, ys: np.ndarray, xs: np.ndarray,
                  own: np.ndarray, other: np.ndarray, other_depth: np.ndarray, side: str, gap: float,
                  reach: int = SHADOW_REACH) -> np.ndarray:
    """Depth for crossing ends without any nearby, where they lie in the other end's occlusion shadow.

    An end is in the other object's shadow when its row, followed towards where the casting object
    would be (right of a shadow on the ``left``) across pixels without depth, first meets depth on the
    other object, and followed the other way across pixels without depth meets the surface the
    shadow fell on: its own object's depth, which is then the end's, or another surface at least
    ``gap`` behind the other end, which then stands for it (what is in a shadow lies behind the
    object casting it). A hole on a dark or shiny object wider than ``reach`` is not closed that
    way, and one in front of the other end is not a shadow: neither gives a depth.

    Args:
        rows: the image's :class:`RowDepth`.
        flat_d: the cleaned depth, raveled (0 = missing).
        flat_lab: the instance map, raveled.
        ys, xs: row and column of each end without depth.
        own, other: the end's object id and the other end's, per end.
        other_depth: the other end's depth, per end.
        side: a key of :data:`SHADOW_SIDES` (``none``: no end is in a shadow).
        gap: metres a surface other than the end's own must lie behind the other end.
        reach: the most pixels followed each way.

    Returns:
        Depth per end, 0 where the end is not in a shadow.
    """
    step = SHADOW_SIDES[side]
    out = np.zeros(len(ys), dtype=np.float32)
    if step == 0 or not len(ys):
        return out
    hit, found = rows.first(ys, xs, step, reach)
    j = np.nonzero(found)[0]
    j = j[flat_lab[hit[j]] == other[j]]
    if len(j):
        at, found = rows.first(ys[j], xs[j], -step, reach)
        k = j[found]
        depth, lab = flat_d[at[found]], flat_lab[at[found]]
        behind = (lab == own[k]) | (depth >= other_depth[k] + np.float32(gap))
        out[k] = np.where(behind, depth, 0)
    return out
