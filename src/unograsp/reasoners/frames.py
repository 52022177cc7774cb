"""Coordinate frames a model may speak in, and the rewriting of a trace's points between them.

Traces carry pixel points of the original image (spec §3). Models speak in
their own frames: ``pixels`` (original-image pixels, no change), ``qwen``
(absolute pixels of the Qwen2.5-VL processor-resized image) or ``yx1000``
(Gemini's ``(y, x)`` normalised to 0..1000). :func:`map_points` rewrites
every point of a trace text from one frame to another, so ICL examples go in
and answers come out through the same two maps (:func:`frame_maps`).
"""

from __future__ import annotations

import math
import re
from typing import Callable

from unograsp.errors import UsageError

Point = tuple[float, float]

# "(12, 34)" in reasoning steps and "<points 12 34>" in NLP answers.
_PAREN = re.compile(r"\((\s*)(-?\d+(?:\.\d+)?)(\s*),(\s*)(-?\d+(?:\.\d+)?)(\s*)\)")
_POINTS = re.compile(r"<points(\s+)(-?\d+(?:\.\d+)?)(\s+)(-?\d+(?:\.\d+)?)(\s*)>")

QWEN_FACTOR = 28  # Qwen2.5-VL: 14-pixel patches merged 2x2
QWEN_MIN_PIXELS = 4 * 28 * 28
QWEN_MAX_PIXELS = 1280 * 28 * 28

GEMINI_NOTE = ("Coordinates: every point is written as (y, x), normalised to 0-1000 "
               "(0,0 is the top-left corner, 1000,1000 the bottom-right); in <points> write y then x.")


def _fmt(v: float) -> str:
    return str(int(round(v)))


def map_points(text: str, fn: Callable[[float, float], Point]) -> str:
    """Rewrite every ``(a, b)`` and ``<points a b>`` in ``text`` with ``fn(a, b)``.

    Mapped values are rounded to integers, the form the traces use.
    """

    def paren(m: re.Match) -> str:
        a, b = fn(float(m.group(2)), float(m.group(5)))
        return f"({m.group(1)}{_fmt(a)}{m.group(3)},{m.group(4)}{_fmt(b)}{m.group(6)})"

    def points(m: re.Match) -> str:
        a, b = fn(float(m.group(2)), float(m.group(4)))
        return f"<points{m.group(1)}{_fmt(a)}{m.group(3)}{_fmt(b)}{m.group(5)}>"

    return _POINTS.sub(points, _PAREN.sub(paren, text))


def qwen_resized_size(height: int, width: int, min_pixels: int = QWEN_MIN_PIXELS,
                      max_pixels: int = QWEN_MAX_PIXELS, factor: int = QWEN_FACTOR) -> tuple[int, int]:
    """(h, w) the Qwen2.5-VL processor resizes an image to (its ``smart_resize`` rule)."""
    h = max(factor, round(height / factor) * factor)
    w = max(factor, round(width / factor) * factor)
    if h * w > max_pixels:
        beta = math.sqrt(height * width / max_pixels)
        h = max(factor, math.floor(height / beta / factor) * factor)
        w = max(factor, math.floor(width / beta / factor) * factor)
    elif h * w < min_pixels:
        beta = math.sqrt(min_pixels / (height * width))
        h = math.ceil(height * beta / factor) * factor
        w = math.ceil(width * beta / factor) * factor
    return h, w


def to_resized(size: tuple[int, int], resized: tuple[int, int]) -> Callable[[float, float], Point]:
    """Original (x, y) -> resized-image (x, y); sizes are (h, w)."""
    (h, w), (rh, rw) = size, resized
    return lambda x, y: (x * rw / w, y * rh / h)


def from_resized(size: tuple[int, int], resized: tuple[int, int]) -> Callable[[float, float], Point]:
    """Resized-image (x, y) -> original (x, y): ``x * W / w_resized``."""
    (h, w), (rh, rw) = size, resized
    return lambda x, y: (x * w / rw, y * h / rh)


def to_yx1000(size: tuple[int, int]) -> Callable[[float, float], Point]:
    """Original (x, y) -> Gemini's normalised (y, x) in 0..1000."""
    h, w = size
    return lambda x, y: (y * 1000.0 / h, x * 1000.0 / w)


def from_yx1000(size: tuple[int, int]) -> Callable[[float, float], Point]:
    """Gemini's normalised (y, x) -> original (x, y), clipped inside the image."""
    h, w = size

    def fn(a: float, b: float) -> Point:
        return (min(max(b * w / 1000.0, 0.0), w - 1.0), min(max(a * h / 1000.0, 0.0), h - 1.0))

    return fn


FRAMES = ("pixels", "qwen", "yx1000")
Map = Callable[[float, float], tuple[float, float]]


def _identity(x: float, y: float) -> tuple[float, float]:
    return x, y


def frame_maps(frame: str, size: tuple[int, int], min_pixels: int = QWEN_MIN_PIXELS,
               max_pixels: int = QWEN_MAX_PIXELS) -> tuple[Map, Map]:
    """(original -> model, model -> original) for an image of ``size`` = (h, w)."""
    if frame == "pixels":
        return _identity, _identity
    if frame == "qwen":
        resized = qwen_resized_size(size[0], size[1], min_pixels, max_pixels)
        return to_resized(size, resized), from_resized(size, resized)
    if frame == "yx1000":
        return to_yx1000(size), from_yx1000(size)
    raise UsageError(f"unknown point frame {frame!r}; choose one of {', '.join(FRAMES)}")


def check_frame(frame: str) -> str:
    if frame not in FRAMES:
        raise UsageError(f"unknown point frame {frame!r}; choose one of {', '.join(FRAMES)}")
    return frame
