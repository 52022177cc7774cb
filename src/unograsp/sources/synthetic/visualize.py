"""Save example views of generated scenes as PNG (``unograsp visualize``).

For the first ``--n`` complete scenes under ``--scenes`` and each of their
views, three images go to ``--out`` so that a person can check the data by
eye:

- ``{scene}_view{v}_rgb.png``: the RGB image;
- ``{scene}_view{v}_instances.png``: the instance-id map, one colour per id
  (background black);
- ``{scene}_view{v}_amodal_o{id}.png``: one object's amodal mask over the
  dimmed image: its visible part green, its hidden part magenta, the whole
  silhouette outlined. The object is the most hidden one that still shows
  (or ``--object``), so the amodal mask shows more than the visible one.

Only the native scene format, numpy and OpenCV are needed (no MuJoCo). The
command is :mod:`unograsp.commands.visualize`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from unograsp.errors import UsageError
from unograsp.scene import SceneFormatError, View, load_scene

VISIBLE_RGB = (40, 220, 60)
HIDDEN_RGB = (230, 40, 220)
OUTLINE_RGB = (255, 255, 255)


def id_colours(n: int) -> np.ndarray:
    """(n + 1, 3) uint8 colours for ids 0..n: black for 0, then well-spread hues.

    Hues step by the golden angle, so neighbouring ids (often neighbouring
    objects) get clearly different colours; fixed, so images compare across runs.
    """
    import cv2

    ids = np.arange(1, n + 1)
    hsv = np.zeros((n, 1, 3), np.uint8)
    hsv[:, 0, 0] = ((ids * 137.508) % 180).astype(np.uint8)  # OpenCV hue is 0..179
    hsv[:, 0, 1] = 200 + (ids % 3) * 25
    hsv[:, 0, 2] = 255 - (ids % 2) * 60
    rgb = cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)[:, 0]
    return np.vstack([np.zeros((1, 3), np.uint8), rgb])


def instance_image(instance_map: np.ndarray) -> np.ndarray:
    """The instance-id map in colours (HxWx3 uint8)."""
    inst = np.asarray(instance_map, dtype=np.int64)
    return id_colours(int(inst.max(initial=0)))[inst]


def pick_object(view: View) -> int | None:
    """The object with the smallest visible fraction that still has visible pixels."""
    areas = view.visible_areas()
    shown = [i for i in view.object_ids if view.objects[i].has_amodal and areas.get(i, 0) > 0]
    if not shown:
        return None
    return min(shown, key=lambda i: (view.visible_fraction(i), i))


def amodal_overlay(view: View, obj_id: int) -> np.ndarray:
    """One object's amodal mask over the dimmed RGB image (HxWx3 uint8)."""
    import cv2

    h, w = view.shape
    base = view.rgb if view.rgb is not None else instance_image(view.instance_map)
    out = (base.astype(np.float32) * 0.45).astype(np.uint8)
    amodal = view.objects[obj_id].amodal_mask((h, w))
    visible = view.instance_map == obj_id
    for mask, colour in ((amodal & visible, VISIBLE_RGB), (amodal & ~visible, HIDDEN_RGB)):
        out[mask] = (0.35 * out[mask] + 0.65 * np.array(colour)).astype(np.uint8)
    contours, _ = cv2.findContours(amodal.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    cv2.drawContours(out, contours, -1, OUTLINE_RGB, 1)
    return out


def _write(path: Path, rgb: np.ndarray) -> None:
    from unograsp.runs import write_image_atomic

    if not write_image_atomic(path, rgb[:, :, ::-1], durable=False):
        raise UsageError(f"--out: could not write {path}")


def save_examples(scene_dirs: list[Path], out: Path, object_id: int | None = None) -> tuple[list[Path], list[str]]:
    """Write the example images of these scenes; return (files written, problems)."""
    out.mkdir(parents=True, exist_ok=True)
    written, problems = [], []
    for d in scene_dirs:
        try:
            scene = load_scene(d)
        except SceneFormatError as exc:
            problems.append(f"{d.name}: {exc}")
            continue
        for view in scene.views:
            stem = f"{scene.scene_id}_view{view.view_id}"
            images = {}
            if view.rgb is not None:
                images[f"{stem}_rgb.png"] = view.rgb
            images[f"{stem}_instances.png"] = instance_image(view.instance_map)
            oid = object_id if object_id is not None else pick_object(view)
            if oid is None or oid not in view.objects or not view.objects[oid].has_amodal:
                problems.append(f"{stem}: no amodal mask for object {oid}")
            else:
                images[f"{stem}_amodal_o{oid}.png"] = amodal_overlay(view, oid)
            for name, img in images.items():
                _write(out / name, img)
                written.append(out / name)
    return written, problems
