"""Where ``unograsp plan`` takes its view from: a native scene folder, a built bench, or three files.

``plan --scene DIR --view V`` reads the scene folder of docs/SCENE_FORMAT.md:
its RGB, its instance map, its depth in the format's own unit
(``depth_scale_m`` of scene.json, 0.1 mm), and names the objects from the
words scene.json gives them (category, colour, shape) as the benchmark
builder does, so ``--query "grasp the red can"`` works as written.
``plan --bench B --image-id N`` reads a built bench: its images, depth (mm),
instance map and ``meta_data/name_for_all.json``.

Whatever the source, the depth is checked for its unit before any reasoner
sees it (:func:`check_depth_units`): a median depth over the objects outside
0.1–3 m is refused with the unit that would fit, since a bin read at 5.6 m
(0.1 mm read as mm) makes every answer a guess. The title band of ``--image``
(query, target, answer with names, reasoner, confidence, whether it would ask)
is :func:`draw_with_title`.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from unograsp.errors import UsageError

# A bin seen by a robot's camera lies between these (metres): a median outside is a wrong unit.
DEPTH_RANGE_M = (0.1, 3.0)
# Units a depth image is commonly stored in, as metres per unit, with their names.
FONT = 0.4  # title band font scale per 400 pixels of image side
UNITS = ((1.0, "metres"), (0.01, "centimetres"), (0.001, "millimetres"), (0.0001, "units of 0.1 mm"))


@dataclass
class PlanView:
    """One view to plan in: images, metric depth, instance map, names and where it came from."""

    rgb: np.ndarray
    depth: np.ndarray
    masks: np.ndarray
    names: dict[int, str] = field(default_factory=dict)
    where: str = ""
    depth_scale: float | None = None  # metres per stored depth unit, when the depth was an integer image


def check_depth_units(depth: np.ndarray, masks: np.ndarray, scale: float | None, flag: str) -> None:
    """Refuse a depth whose median over the objects lies outside :data:`DEPTH_RANGE_M`, naming the likely unit.

    Args:
        depth: metric depth (metres, 0 = invalid) as read with ``scale``.
        masks: the instance map (the median is taken over object pixels: the floor can be far).
        scale: metres per stored unit the depth was read with (None: it was metres already).
        flag: the option named in the message.

    Raises:
        UsageError: the median is outside the range; the message says which unit would put it inside.
    """
    valid = (depth > 0) & (masks > 0)
    if not valid.any():
        return  # no depth over any object: the per-target check of unograsp.plan says so
    median = float(np.median(depth[valid]))
    lo, hi = DEPTH_RANGE_M
    if lo <= median <= hi:
        return
    stored = median / (scale or 1.0)  # the median in the file's own units
    fits = [(s, name) for s, name in UNITS if lo <= stored * s <= hi and s != scale]
    how = (f"metres per unit {scale:g}" if scale else "metres")
    if fits:
        s, name = fits[0]
        hint = (f"it looks like {name} ({stored * s:.2f} m): pass --depth-scale {s:g}" if scale
                else f"it looks like {name} ({stored * s:.2f} m): convert the .npy to metres")
    else:
        hint = "no common unit puts it in range; check the depth file"
    raise UsageError(f"{flag}: the median depth over the objects is {median:.3g} m read as {how}, outside "
                     f"{lo}–{hi} m; {hint}")


def scene_view(scene_dir: str | Path, view_id: int) -> PlanView:
    """A view of a native scene folder, its depth in scene.json's ``depth_scale_m`` and names from its words."""
    from unograsp.builder.naming import assign_names
    from unograsp.scene import DEPTH_SCALE_M, SceneFormatError, load_scene
    from unograsp.unobench.marks import label_points

    d = Path(scene_dir)
    if not (d / "scene.json").is_file():
        raise UsageError(f"--scene {d}: no scene.json (a scene folder of `unograsp generate`, docs/SCENE_FORMAT.md)")
    try:
        scene = load_scene(d)
        scale = float(json.loads((d / "scene.json").read_text()).get("depth_scale_m", DEPTH_SCALE_M))
    except SceneFormatError as exc:
        raise UsageError(f"--scene {d}: {exc}") from None
    except (ValueError, TypeError, AttributeError) as exc:
        raise UsageError(f"--scene {d}: scene.json depth_scale_m is not a number ({exc})") from None
    views = {v.view_id: v for v in scene.views}
    if view_id not in views:
        raise UsageError(f"--view {view_id}: {d} has views {sorted(views)}")
    v = views[view_id]
    if v.rgb is None or v.depth is None:
        raise UsageError(f"--scene {d}: view {view_id} has no {'RGB' if v.rgb is None else 'depth'} image")
    # load_scene reads with the format's constant; the folder's own scale is the one it was written with.
    depth = (v.depth.astype(np.float64) * (scale / DEPTH_SCALE_M)).astype(np.float32)
    points = label_points(v.instance_map, v.object_ids)
    words = {i: (o.category, o.colour, o.shape) for i, o in v.objects.items()}
    names = assign_names(words, points) if any(any(w) for w in words.values()) else {}
    return PlanView(v.rgb, depth, v.instance_map.astype(np.int32), names, f"{d} view {view_id}", scale)


def bench_view(bench_dir: str | Path, image_id: int) -> PlanView:
    """An image of a built bench: its RGB, depth (mm), instance map and names (meta_data/name_for_all.json)."""
    from unograsp.unobench import UnoBench

    bench = UnoBench(bench_dir)
    if image_id not in bench.mapping:
        raise UsageError(f"--image-id {image_id}: not in {bench_dir} (its ids run {min(bench.mapping, default=0)}–"
                         f"{max(bench.mapping, default=0)})")
    depth = bench.depth(image_id)
    if depth is None:
        raise UsageError(f"--bench {bench_dir}: image {image_id} has no depth")
    names = {int(k): v[0] for k, v in bench.names(image_id).items()}
    return PlanView(bench.image(image_id), depth.astype(np.float32), np.asarray(bench.instance_map(image_id),
                    dtype=np.int32), names, f"{bench_dir} image {image_id}", 0.001)


def title_lines(plan: dict[str, Any], query: str | None) -> list[str]:
    """What the title band of ``--image`` says: query, target, answer with names, reasoner, confidence."""
    t = plan["target"]
    nxt = ", ".join(f"{o['id']} {o['name']}" for o in plan["remove_next"])
    answer = f"remove first: {nxt}" if nxt else "unobstructed: grasp it now"
    lines = [f"query: {query}" if query else f"target given by id: {t['id']}",
             f"target: {t['id']} {t['name']}", f"answer: {answer}"]
    conf = plan.get("confidence")
    sure = "" if conf is None else f", confidence {conf:.2f}" + (
        f": would rather ask (below {plan['ask_below']:.2f})" if plan.get("would_rather_ask") else ": would act")
    lines.append(f"reasoner: {plan['reasoner']} ({plan['setting']})" + sure)
    return lines


def draw_with_title(rgb: np.ndarray, masks: np.ndarray, plan: dict[str, Any], query: str | None, out: str) -> None:
    """Write the plan drawing of :func:`unograsp.plan.render_plan` under a band of :func:`title_lines`."""
    import cv2

    from unograsp.plan import render_plan
    from unograsp.runs import write_bytes_atomic

    img = render_plan(rgb, masks, plan["target"]["id"], [o["id"] for o in plan["remove_next"]], plan["paths"])
    band = title_band(title_lines(plan, query), img.shape[1], max(1, round(max(masks.shape) / 400)))
    ext = Path(out).suffix.lower()
    if ext not in (".png", ".jpg", ".jpeg"):
        raise UsageError(f"--image {out}: use a .png or .jpg name")
    ok, data = cv2.imencode(ext, np.vstack([band, img]))
    if not ok:
        raise UsageError(f"--image {out}: could not encode the image")
    try:
        write_bytes_atomic(out, data.tobytes())
    except OSError as exc:
        raise UsageError(f"--image {out}: could not write ({exc.strerror or exc})") from None


def title_band(lines: list[str], width: int, scale: int) -> np.ndarray:
    """A black BGR band ``width`` pixels wide with one white line of text per entry of ``lines``."""
    import cv2

    line_h = 16 * scale
    rows = [row for text in lines for row in _wrap(text, width - 12 * scale, scale)]
    band = np.zeros((line_h * len(rows) + 8 * scale, width, 3), np.uint8)
    for k, text in enumerate(rows):
        cv2.putText(band, text, (6 * scale, line_h * (k + 1) - 2 * scale),
                    cv2.FONT_HERSHEY_SIMPLEX, FONT * scale, (255, 255, 255), 1, cv2.LINE_AA)
    return band


def _wrap(text: str, width: int, scale: int) -> list[str]:
    """``text`` broken at spaces into rows that fit ``width`` pixels (continuations indented); a word longer
    than a row is cut with an ellipsis."""
    import cv2

    def fits(s: str) -> bool:
        return cv2.getTextSize(s, cv2.FONT_HERSHEY_SIMPLEX, FONT * scale, 1)[0][0] <= width

    rows, row = [], ""
    for word in text.split(" "):
        trial = f"{row} {word}" if row else word
        if fits(trial) or not row:
            row = trial
        else:
            rows.append(row)
            row = "    " + word
    rows.append(row)
    out = []
    for r in rows:
        while len(r) > 4 and not fits(r):
            r = r[:-4] + "..."
        out.append(r)
    return out
