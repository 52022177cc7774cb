"""Colour words for naming objects ("red can"), and the palette primitives draw from."""

from __future__ import annotations

import colorsys

import numpy as np

# Word -> sRGB 0..1 used to paint primitives and pybullet objects. The words are
# the ones :func:`colour_word` can return, so a painted object is named by its paint.
PALETTE: dict[str, tuple[float, float, float]] = {
    "red": (0.80, 0.10, 0.10),
    "orange": (0.95, 0.50, 0.08),
    "yellow": (0.92, 0.82, 0.10),
    "green": (0.15, 0.62, 0.20),
    "cyan": (0.10, 0.75, 0.80),
    "blue": (0.12, 0.25, 0.85),
    "purple": (0.50, 0.20, 0.70),
    "pink": (0.95, 0.45, 0.70),
    "brown": (0.45, 0.28, 0.12),
    "white": (0.93, 0.93, 0.93),
    "grey": (0.50, 0.50, 0.50),
    "black": (0.08, 0.08, 0.08),
}
COLOUR_WORDS = tuple(PALETTE)

# Hue sectors (degrees, upper bound exclusive) for saturated colours.
_HUES = ((15, "red"), (40, "orange"), (70, "yellow"), (160, "green"), (200, "cyan"),
         (255, "blue"), (290, "purple"), (335, "pink"), (361, "red"))


def colour_word(rgb: tuple[float, float, float] | np.ndarray) -> str:
    """The colour word of one sRGB colour with components in 0..1.

    Dark and unsaturated colours are named by lightness (black, grey, white);
    dark oranges and reds are brown, as people call them.
    """
    r, g, b = (float(np.clip(c, 0.0, 1.0)) for c in rgb)
    h, s, v = colorsys.rgb_to_hsv(r, g, b)
    if v < 0.18:
        return "black"
    if s < 0.22 or (s < 0.35 and v < 0.45):
        return "white" if v > 0.75 else ("grey" if v > 0.3 else "black")
    hue = h * 360.0
    if hue < 45 and v < 0.45:
        return "brown"
    return next(word for bound, word in _HUES if hue < bound)


_ACHROMATIC = ("white", "grey", "black")


def dominant_colour_word(pixels: np.ndarray, chromatic_share: float = 0.25) -> str:
    """The colour word people would use for an object showing these (K, 3) sRGB pixels in 0..1.

    The most frequent word wins, except that a colour covering at least
    ``chromatic_share`` of the pixels beats white, grey and black: a red bottle
    with a white label is "red". Ties go to palette order.
    """
    pixels = np.asarray(pixels, dtype=np.float64).reshape(-1, 3)
    if len(pixels) == 0:
        return "grey"
    # Quantise first: thousands of texels collapse to a few hundred distinct colours.
    q, counts = np.unique(np.round(pixels * 15).astype(np.int64), axis=0, return_counts=True)
    votes = dict.fromkeys(COLOUR_WORDS, 0)
    for colour, n in zip(q / 15.0, counts):
        votes[colour_word(colour)] += int(n)
    total = sum(votes.values())
    chromatic = max((w for w in COLOUR_WORDS if w not in _ACHROMATIC), key=lambda w: votes[w])
    if votes[chromatic] >= chromatic_share * total:
        return chromatic
    return max(COLOUR_WORDS, key=lambda w: votes[w])
