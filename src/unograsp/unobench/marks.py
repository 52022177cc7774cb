"""Where an object's SoM mark and NLP coordinate go: its label point (spec §3, ``som_x``/``som_y``).

Every visible object gets one label point, the maximum of the distance
transform of its visible mask: the pixel farthest from the mask's border, so
a SoM mark or an NLP coordinate drawn there lands well inside the object.
The builder writes these points into the benchmark, the generator into
scene files, and the reasoners and plans use them so that ids sit where the
images put them: one rule, kept here beside the format that stores it.
"""

from __future__ import annotations

import cv2
import numpy as np
from scipy import ndimage

Point = tuple[int, int]


# Ids from here on are renumbered before ndimage.find_objects, whose list is as long as the largest id.
_COMPACT_IDS_FROM = 65536

def label_points(instance_map: np.ndarray, ids: list[int] | None = None) -> dict[int, Point]:
    """The distance-transform maximum of each object's visible mask.

    One distance transform serves the whole image: a pixel that differs from a
    4-neighbour (or lies on the image border) is a mask border, so each
    object's distances are measured to its own border. A long rectangle has a
    ridge of maxima; its pixel nearest the ridge's centroid is taken, so marks
    sit mid-object.

    Args:
        instance_map: H x W visible instance ids, 0 = background.
        ids: objects to place; default every id in the map. Ids without visible
            pixels are left out.

    Returns:
        {id: (x, y)}; the point always lies on a pixel of the object's mask.
    """
    inst = np.asarray(instance_map)
    if inst.size == 0 or int(inst.max()) <= 0:
        return {}
    inside = inst > 0
    inside[0, :] = inside[-1, :] = False
    inside[:, 0] = inside[:, -1] = False
    same = inst[1:, :] == inst[:-1, :]  # each neighbour comparison once, applied to both pixels
    inside[1:, :] &= same
    inside[:-1, :] &= same
    same = inst[:, 1:] == inst[:, :-1]
    inside[:, 1:] &= same
    inside[:, :-1] &= same
    dist = cv2.distanceTransform(inside.view(np.uint8), cv2.DIST_L2, 5)
    wanted = None if ids is None else set(int(i) for i in ids)
    out: dict[int, Point] = {}
    # Each object is searched only inside its bounding box: a whole-image labelled
    # maximum sorts every pixel and was most of the builder's time per view.
    lab = inst if inst.dtype in (np.int32, np.int64) and int(inst.min()) >= 0 else np.maximum(inst, 0).astype(np.int64)
    back = None
    if int(lab.max()) >= _COMPACT_IDS_FROM:  # find_objects lists every id up to the largest: renumber 1..k
        back, compact = np.unique(lab, return_inverse=True)
        if back[0] != 0:
            back, compact = np.concatenate([[0], back]), compact + 1
        lab = compact.reshape(inst.shape).astype(np.int32)
    for k, box in enumerate(ndimage.find_objects(lab), 1):
        oid = k if back is None else int(back[k])
        if box is None or (wanted is not None and oid not in wanted):
            continue
        d = np.where(inst[box] == oid, dist[box], np.float32(-1.0))
        ys, xs = np.nonzero(d >= d.max() - 1e-3)  # the ridge; background (-1) never reaches it
        cx, cy = xs.sum() / xs.size, ys.sum() / ys.size
        k = int(np.argmin((xs - cx) ** 2 + (ys - cy) ** 2))  # first in reading order on a tie
        out[oid] = (int(xs[k]) + box[1].start, int(ys[k]) + box[0].start)
    return out
