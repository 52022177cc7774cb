"""Set-of-Mark images: a legible numeric mark per object at its label point.

A mark is a dark disc with a light rim and the id in white with a black
outline, so it reads on any background (white bins, black objects, glare).
Its size follows the image size, so marks look alike at 640x480 and 1200x1200.
"""

from __future__ import annotations

from collections.abc import Mapping

import cv2
import numpy as np

_FONT = cv2.FONT_HERSHEY_SIMPLEX


def mark_scale(shape: tuple[int, int]) -> float:
    """Font scale for an image of shape (H, W): 0.5 at 480 px on the short side."""
    return max(0.35, min(shape[:2]) / 960.0)


def draw_marks(rgb: np.ndarray, points: Mapping[int, tuple[int, int]], scale: float | None = None) -> np.ndarray:
    """Return a copy of `rgb` with mark `id` drawn centred at each `points[id]`.

    Args:
        rgb: H x W x 3 uint8 image.
        points: {id: (x, y)}.
        scale: font scale; default from the image size.
    """
    out = np.ascontiguousarray(rgb, dtype=np.uint8).copy()
    scale = mark_scale(out.shape) if scale is None else scale
    thick = max(1, int(round(2 * scale)))
    for oid, (x, y) in sorted(points.items()):
        text = str(oid)
        (tw, th), _ = cv2.getTextSize(text, _FONT, scale, thick)
        radius = int(max(tw, th) * 0.5 + 5 * scale + 2)
        cv2.circle(out, (int(x), int(y)), radius, (20, 20, 20), -1, cv2.LINE_AA)
        cv2.circle(out, (int(x), int(y)), radius, (235, 235, 235), max(1, thick // 2), cv2.LINE_AA)
        org = (int(x - tw / 2), int(y + th / 2))
        cv2.putText(out, text, org, _FONT, scale, (0, 0, 0), thick + 2, cv2.LINE_AA)
        cv2.putText(out, text, org, _FONT, scale, (255, 255, 255), thick, cv2.LINE_AA)
    return out
