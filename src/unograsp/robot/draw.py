"""Per-step pictures: the observation with the truth (green outlines) and the prediction (red marks)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from unograsp import drawing  # the one colour scheme of drawn plans (imports numpy only)


def step_image(obs, predicted: list[int], tr, target: int, title: str) -> np.ndarray:
    """RGB image: true tops outlined green, the target outlined yellow, predicted objects marked red."""
    from unograsp.robot.perceived import in_object_ids
    from unograsp.unobench.marks import label_points

    # In unograsp.drawing's scheme, with its legend; outlines over a dark band, the crosses too.
    img = np.ascontiguousarray(obs.rgb, dtype=np.uint8).copy()
    inst = in_object_ids(obs).instance_map  # the ids drawn are objects' (a segmenter's own ids mapped back)
    for ids, rgb in ((tr.tops, drawing.REMOVE), ((target,), drawing.TARGET)):
        for i in ids:
            drawing.outline(img, inst == i, rgb, 2, bgr=False)
    points = label_points(inst, [i for i in predicted if i > 0])
    for i, (x, y) in points.items():
        cv2.drawMarker(img, (int(x), int(y)), drawing.HALO, cv2.MARKER_TILTED_CROSS, 20, 6)
        cv2.drawMarker(img, (int(x), int(y)), drawing.PREDICTED, cv2.MARKER_TILTED_CROSS, 18, 3)
        cv2.putText(img, str(i), (int(x) + 8, int(y) - 8), cv2.FONT_HERSHEY_SIMPLEX, 0.5, drawing.PREDICTED, 2)
    cv2.putText(img, title, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 4)
    cv2.putText(img, title, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 2)
    return drawing.with_legend(img, ["target", "remove next", "predicted"], bgr=False)


def save_step_image(path: Path, obs, predicted: list[int], tr, target: int, title: str) -> None:
    from unograsp.runs import write_bytes_atomic
    from unograsp.scene import encode_png

    path.parent.mkdir(parents=True, exist_ok=True)
    write_bytes_atomic(path, encode_png(step_image(obs, predicted, tr, target, title)))  # never a cut-short PNG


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
