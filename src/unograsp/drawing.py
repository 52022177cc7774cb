"""One colour scheme for every drawn plan (``plan --image``, report examples, robot step images), and its legend.

The same thing has the same colour everywhere: the target yellow, the
objects to remove green, the arrows blue (each points from an object to
the one over it: for "A over B" the arrow runs from B to A), a predicted
object a red cross. Every outline is drawn over a wider dark band, so it stays
visible on an object of its own colour; every image carries a legend strip
that names the colours it uses.
"""

from __future__ import annotations

import numpy as np

# RGB; drawing on a BGR image (OpenCV's order) reverses them.
TARGET = (250, 220, 20)
REMOVE = (40, 220, 40)
ARROW = (30, 150, 255)
PREDICTED = (230, 30, 30)
HALO = (0, 0, 0)

LEGEND = {"target": TARGET, "remove next": REMOVE, "arrow: to the object over": ARROW, "predicted": PREDICTED}


def colour(rgb: tuple[int, int, int], bgr: bool) -> tuple[int, int, int]:
    """A scheme colour in the image's channel order."""
    return tuple(reversed(rgb)) if bgr else rgb


def outline(img: np.ndarray, mask: np.ndarray, rgb: tuple[int, int, int], thick: int, bgr: bool) -> None:
    """Outline ``mask`` in ``rgb`` over a dark band twice as wide: visible on any object colour, its own too."""
    import cv2

    cs, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    cv2.drawContours(img, cs, -1, colour(HALO, bgr), 2 * thick + 2)
    cv2.drawContours(img, cs, -1, colour(rgb, bgr), thick)


def with_legend(img: np.ndarray, names: list[str], bgr: bool, scale: int = 1) -> np.ndarray:
    """``img`` with a strip below it naming the scheme colours ``names`` (keys of :data:`LEGEND`).

    Items go left to right and wrap onto another row where the image is too narrow.
    """
    import cv2

    font, size = cv2.FONT_HERSHEY_SIMPLEX, 0.4 * scale
    row_h, pad = 18 * scale, 4 * scale
    items = [(n, 16 * scale + int(cv2.getTextSize(n, font, size, 1)[0][0]) + 10 * scale) for n in names]
    rows: list[list[tuple[str, int]]] = [[]]
    used = pad
    for name, width in items:
        if rows[-1] and used + width > img.shape[1]:
            rows.append([])
            used = pad
        rows[-1].append((name, width))
        used += width
    strip = np.full((row_h * len(rows), img.shape[1], 3), 255, dtype=np.uint8)
    for r, row in enumerate(rows):
        x, y0 = pad, r * row_h
        for name, width in row:
            box = (x, y0 + pad), (x + 12 * scale, y0 + row_h - pad)
            cv2.rectangle(strip, *box, colour(LEGEND[name], bgr), -1)
            cv2.rectangle(strip, *box, colour(HALO, bgr), 1)
            cv2.putText(strip, name, (x + 16 * scale, y0 + row_h - 5 * scale), font, size, (0, 0, 0), 1, cv2.LINE_AA)
            x += width
    return np.vstack([img, strip])
