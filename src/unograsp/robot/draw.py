"""Per-step pictures: the observation with the truth (green outlines) and the prediction (red marks)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np


def step_image(obs, predicted: list[int], tr, target: int, title: str) -> np.ndarray:
    """RGB image: true tops outlined green, the target outlined yellow, predicted objects marked red."""
    from unograsp.bench.naming import label_points

    img = np.ascontiguousarray(obs.rgb, dtype=np.uint8).copy()
    inst = obs.instance_map
    for ids, colour in ((tr.tops, (40, 220, 40)), ((target,), (240, 220, 30))):
        for i in ids:
            mask = (inst == i).astype(np.uint8)
            contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
            cv2.drawContours(img, contours, -1, colour, 2)
    points = label_points(inst, [i for i in predicted if i > 0])
    for i, (x, y) in points.items():
        cv2.drawMarker(img, (int(x), int(y)), (230, 30, 30), cv2.MARKER_TILTED_CROSS, 18, 3)
        cv2.putText(img, str(i), (int(x) + 8, int(y) - 8), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (230, 30, 30), 2)
    cv2.putText(img, title, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 2)
    return img


def save_step_image(path: Path, obs, predicted: list[int], tr, target: int, title: str) -> None:
    from unograsp.scene import encode_png

    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(encode_png(step_image(obs, predicted, tr, target, title)))


def save_animation(frames: list[Path], out: Path, fps: float = 1.0) -> bool:
    """A GIF or MP4 of an episode's step images with imageio, when installed; False otherwise."""
    try:
        import imageio.v2 as imageio
    except ImportError:
        return False
    images = [imageio.imread(f) for f in frames]
    if not images:
        return False
    if out.suffix == ".gif":
        # imageio's GIF writer (pillow) reads duration in milliseconds: 1.0 / fps would store 0 ms frames.
        imageio.mimsave(out, images, duration=1000.0 / fps, loop=0)
    else:
        imageio.mimsave(out, images, fps=fps)
    return True
