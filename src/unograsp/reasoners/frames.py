"""Coordinate frames a model may speak in, as pairs of point maps per image.

``pixels``: original-image pixels (no change); ``qwen``: absolute pixels of
the Qwen2.5-VL processor-resized image; ``yx1000``: Gemini's ``(y, x)``
normalised to 0..1000.
"""

from __future__ import annotations

from typing import Callable

from unograsp.errors import UsageError
from unograsp.reasoners import prompts

FRAMES = ("pixels", "qwen", "yx1000")
Map = Callable[[float, float], tuple[float, float]]


def _identity(x: float, y: float) -> tuple[float, float]:
    return x, y


def frame_maps(frame: str, size: tuple[int, int], min_pixels: int = prompts.QWEN_MIN_PIXELS,
               max_pixels: int = prompts.QWEN_MAX_PIXELS) -> tuple[Map, Map]:
    """(original -> model, model -> original) for an image of ``size`` = (h, w)."""
    if frame == "pixels":
        return _identity, _identity
    if frame == "qwen":
        resized = prompts.qwen_resized_size(size[0], size[1], min_pixels, max_pixels)
        return prompts.to_resized(size, resized), prompts.from_resized(size, resized)
    if frame == "yx1000":
        return prompts.to_yx1000(size), prompts.from_yx1000(size)
    raise UsageError(f"unknown point frame {frame!r}; choose one of {', '.join(FRAMES)}")


def check_frame(frame: str) -> str:
    if frame not in FRAMES:
        raise UsageError(f"unknown point frame {frame!r}; choose one of {', '.join(FRAMES)}")
    return frame
