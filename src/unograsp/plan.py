"""Plan which objects to remove, in order, to grasp a target in one RGB-D image.

Reads one RGB image, its depth and its visible instance map, asks a reasoner
(default the embedded geometric one) for the target's obstruction paths, and
prints the plan as JSON: the target, the objects to remove next (with a
pixel point each), the paths and the trace. ``--image OUT`` draws it in
the one colour scheme of :mod:`unograsp.drawing` (the report and the robot
images share it), with a legend: the next objects outlined in green, the
target in yellow, blue arrows from each object to the one lying on it.

Inputs are checked before they are decoded: an image (or ``.npy``) that
declares more than ``unograsp.scene.MAX_IMAGE_PIXELS`` (40 million) pixels
is refused from its header, and a view under 16 pixels a side or a target
with fewer than 16 visible pixels is too small to judge.

From a reasoner that knows how sure it is (``learned``, ``geometric``) the plan
also gives the answer's confidence and whether it would rather ask a person
(confidence under ``--ask-below``, default the reasoner's own). The command is
:mod:`unograsp.commands.plan`.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import numpy as np

from unograsp.errors import UsageError, check_file

# Share of the target's visible pixels (and of the ring of neighbour pixels around it) with valid
# depth under which the plan warns that the depth there is mostly invalid (and would rather ask).
MIN_VALID_DEPTH = 0.5
# Depth beyond this many metres over the target is a wrong --depth-scale, not a bin on a table.
MAX_PLAUSIBLE_DEPTH = 50.0
# Smallest view (pixels a side) and smallest visible target (pixels) a plan can be judged from:
# below them nothing can be seen to lie on the target, and "unobstructed" would be a guess.
MIN_VIEW_SIDE = 16
MIN_TARGET_PIXELS = 16
# Reasoners that need a benchmark's ground truth cannot plan for a new image.
BENCH_ONLY_REASONERS = ("oracle",)


# ------------------------------------------------------------------ inputs

def _read_array(path: str, what: str, color: bool = False) -> np.ndarray:
    import cv2

    from unograsp.scene import MAX_IMAGE_PIXELS, SceneFormatError, check_image_size

    p = check_file(path, f"--{what}")
    if p.suffix.lower() == ".npy":
        try:
            with open(p, "rb") as fh:  # the declared shape first: a huge array is refused unread
                fmt = np.lib.format
                version = fmt.read_magic(fh)
                shape = (fmt.read_array_header_1_0 if version == (1, 0) else fmt.read_array_header_2_0)(fh)[0]
        except Exception:  # noqa: BLE001 - np.load below names what is wrong
            shape = ()
        if len(shape) >= 2 and int(np.prod(shape[:2], dtype=np.float64)) > MAX_IMAGE_PIXELS:
            raise UsageError(f"--{what} {path}: declares {shape[1]}x{shape[0]} pixels, more than the "
                             f"{MAX_IMAGE_PIXELS:,} an image may have here; not read")
        try:
            arr = np.load(p, allow_pickle=False)
        except Exception as exc:  # noqa: BLE001 - any malformed file is the user's input, not our bug
            raise UsageError(f"--{what} {path}: not a readable .npy ({type(exc).__name__})") from None
        if not isinstance(arr, np.ndarray) or arr.dtype.kind not in "biuf":
            raise UsageError(f"--{what} {path}: expected a numeric array")
        return arr
    try:
        check_image_size(p, f"--{what} {path}")
    except SceneFormatError as exc:
        raise UsageError(str(exc)) from None
    try:
        arr = cv2.imread(str(p), cv2.IMREAD_COLOR if color else cv2.IMREAD_UNCHANGED)
    except cv2.error:
        arr = None
    if arr is None:
        raise UsageError(f"--{what} {path}: not a readable image")
    return arr[:, :, ::-1].copy() if color else arr


def load_inputs(rgb_path: str, depth_path: str, masks_path: str,
                depth_scale: float = 0.001) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(rgb uint8 HxWx3, depth float32 metres, instance map int32), checked for shape and type.

    Args:
        rgb_path, depth_path, masks_path: the files of ``--rgb``, ``--depth`` and ``--masks``.
        depth_scale: metres per PNG depth unit (a ``.npy`` depth is in metres already).
    """
    rgb = _read_array(rgb_path, "rgb", color=True)
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise UsageError(f"--rgb {rgb_path}: expected a colour image, got shape {rgb.shape}")
    depth = _read_array(depth_path, "depth")
    if depth.ndim != 2:
        raise UsageError(f"--depth {depth_path}: expected a 2-D depth map, got shape {depth.shape}")
    if Path(depth_path).suffix.lower() != ".npy":
        # 8-bit depth has lost the depth (255 levels over the whole range): answers from it are guesses.
        if depth.dtype != np.uint16:
            raise UsageError(f"--depth {depth_path}: expected a 16-bit depth PNG, got {depth.dtype} "
                             "(an 8-bit image is not depth)")
        depth = depth.astype(np.float32) * np.float32(depth_scale)
    with np.errstate(invalid="ignore", over="ignore"):
        depth = depth.astype(np.float32)
        # Invalid depth is 0 for the reasoners: NaN, infinities and non-positive values alike.
        depth = np.where(np.isfinite(depth) & (depth > 0), depth, 0).astype(np.float32)
    masks = _read_array(masks_path, "masks")
    if masks.ndim == 3:  # a colour PNG of ids: only the first channel carries them
        masks = masks[:, :, 0]
    if masks.ndim != 2 or not np.issubdtype(masks.dtype, np.integer):
        raise UsageError(f"--masks {masks_path}: expected a 2-D integer id map, got {masks.dtype} {masks.shape}")
    if masks.size and (masks.min() < 0 or masks.max() > np.iinfo(np.int32).max):
        raise UsageError(f"--masks {masks_path}: ids must be 0 (background) or positive 32-bit integers")
    if rgb.dtype != np.uint8:
        raise UsageError(f"--rgb {rgb_path}: expected 8-bit colour, got {rgb.dtype}")
    if not (rgb.shape[:2] == depth.shape == masks.shape):
        raise UsageError(f"shapes differ: rgb {rgb.shape[:2]}, depth {depth.shape}, masks {masks.shape}")
    if min(rgb.shape[:2]) < MIN_VIEW_SIDE:
        raise UsageError(f"--rgb {rgb_path}: {rgb.shape[1]}x{rgb.shape[0]} pixels is too small to judge what "
                         f"lies on an object (at least {MIN_VIEW_SIDE} a side)")
    return rgb, depth, masks.astype(np.int32)


def load_names(path: str | None, ids: list[int]) -> dict[int, str]:
    """{id: name} from --names, or empty."""
    if not path:
        return {}
    p = check_file(path, "--names")
    try:
        raw = json.loads(p.read_text(encoding="utf-8"))
        names = {int(k): str(v["name"] if isinstance(v, dict) else v) for k, v in raw.items()}
    except OSError as exc:
        raise UsageError(f"--names {path}: cannot read ({exc.strerror or exc})") from None
    except (json.JSONDecodeError, AttributeError, ValueError, TypeError, KeyError, RecursionError) as exc:
        why = "not UTF-8" if isinstance(exc, UnicodeDecodeError) else str(exc)[:120]
        raise UsageError(f"--names {path}: expected a JSON object {{id: name}} ({why})") from None
    return {k: v for k, v in names.items() if k in ids}


def load_camera(path: str | None, shape: tuple[int, int]) -> dict[str, float] | None:
    """The intrinsics of ``--camera`` (a camera JSON: fx, and fy, cx, cy, width, height where known), or None.

    The layout of MetaGraspNet's ``N_camera_params.json``: a missing fy is fx,
    a missing principal point the image centre, a missing size the image's.

    Raises:
        UsageError: unreadable, not such an object, or for an image of another size than ``shape`` (H, W).
    """
    if not path:
        return None
    from unograsp.scene import Intrinsics

    p = check_file(path, "--camera")
    h, w = int(shape[0]), int(shape[1])
    try:
        raw = json.loads(p.read_text(encoding="utf-8"))
        if not isinstance(raw, dict):
            raise TypeError("not an object")
        intr = Intrinsics.from_dict({"width": w, "height": h, **raw})
        values = (intr.fx, intr.fy, intr.cx, intr.cy)
        if not all(np.isfinite(v) for v in values) or intr.fx <= 0 or intr.fy <= 0:
            raise ValueError("focal lengths must be positive numbers")
    except OSError as exc:
        raise UsageError(f"--camera {path}: cannot read ({exc.strerror or exc})") from None
    except (json.JSONDecodeError, ValueError, TypeError, KeyError, RecursionError) as exc:
        why = "not UTF-8" if isinstance(exc, UnicodeDecodeError) else str(exc)[:120]
        raise UsageError(f"--camera {path}: expected a JSON object with fx (and fy, cx, cy, width, height) "
                         f"({why})") from None
    if (intr.width, intr.height) != (w, h):
        raise UsageError(f"--camera {path}: for a {intr.width}x{intr.height} image, the images are {w}x{h} "
                         "(crop the intrinsics with the image)")
    return intr.to_dict()


def resolve_target(query: str | None, target: int | None, names: dict[int, str], ids: list[int]) -> int:
    """The target id: --target, ``object N`` in the query, or the longest name the query contains."""
    if target is None:
        text = (query or "").lower()
        hits = [(len(n), i) for i, n in names.items() if n.lower() in text]
        if hits:
            target = max(hits)[1]
        elif (m := re.search(r"\bobject\s+(\d+)\b", text)) or (m := re.fullmatch(r"\s*(\d+)\s*", text)):
            target = int(m.group(1))
        elif names:
            from rapidfuzz import fuzz, process

            best = process.extractOne(text, {i: n.lower() for i, n in names.items()}, scorer=fuzz.partial_ratio)
            if best is None or best[1] < 70:
                raise UsageError(f"--query {query!r}: matches none of the names {sorted(names.values())}")
            target = int(best[2])
        else:
            raise UsageError(f"--query {query!r}: no 'object N' in it and no --names to match")
    if target not in ids:
        raise UsageError(f"target {target} is not in --masks (ids {ids})")
    return target


def depth_coverage(depth: np.ndarray, masks: np.ndarray, target: int) -> dict[str, Any]:
    """How much of the target and of the neighbour ring around it (7x7 dilation, other objects) has valid depth.

    Returns:
        ``{"target_pixels", "target_share", "ring_pixels", "ring_share"}``; a share is None where there
        are no pixels (no neighbours touch the target).
    """
    import cv2

    on_target = masks == target
    valid = np.isfinite(depth) & (depth > 0)
    ring = cv2.dilate(on_target.astype(np.uint8), np.ones((7, 7), np.uint8)).astype(bool) & ~on_target & (masks > 0)
    n_target, n_ring = int(on_target.sum()), int(ring.sum())
    return {"target_pixels": n_target, "target_share": float(valid[on_target].mean()) if n_target else None,
            "ring_pixels": n_ring, "ring_share": float(valid[ring].mean()) if n_ring else None}


def depth_warning(coverage: dict[str, Any], target: int) -> str | None:
    """One line saying the depth around ``target`` is mostly invalid (under :data:`MIN_VALID_DEPTH`), else None.

    A real camera loses depth at edges and on dark or shiny surfaces; the reasoners then read the
    valid pixels near each boundary, and an answer resting on a few of them is given, but never as a
    confident one.
    """
    parts = [f"{100 * share:.0f}% of {what}" for what, share in
             ((f"target {target}'s pixels", coverage["target_share"]), ("the neighbour pixels", coverage["ring_share"]))
             if share is not None and share < MIN_VALID_DEPTH]
    if not parts:
        return None
    return (f"the depth around target {target} is mostly invalid (valid: {' and '.join(parts)}); "
            "the answer rests on the few valid pixels, so it would rather ask")


def temper_for_depth(plan: dict[str, Any], warning: str | None) -> dict[str, Any]:
    """The plan with ``depth_warning`` set and, when warned, ``would_rather_ask`` true: no confident answer
    from missing depth."""
    if warning:
        plan["depth_warning"] = warning
        if "confidence" in plan:
            plan["would_rather_ask"] = True
    return plan


def check_depth(depth: np.ndarray, masks: np.ndarray, target: int, depth_flag: str = "--depth") -> None:
    """Refuse depth that cannot support an answer about ``target``.

    Which object lies on the target is read from depth over the target and
    over the neighbour pixels around it; with no valid depth at all there
    (all NaN, zeros) every neighbour looks unobstructing and the plan would
    say "grasp it now" with nothing behind it. Depth that is only partly
    missing, as a real camera's is at edges, is no reason to refuse
    (:func:`depth_warning` says so instead); a wrong scale is.

    Raises:
        UsageError: no valid pixel over the target or over its neighbour ring, or an implausible depth
            over the target.
    """
    cov = depth_coverage(depth, masks, target)
    n_target, share = cov["target_pixels"], cov["target_share"] or 0.0
    if share <= 0:
        raise UsageError(f"{depth_flag}: none of target {target}'s {n_target} pixels has valid depth; "
                         "no plan from this depth")
    if cov["ring_share"] is not None and cov["ring_share"] <= 0:
        raise UsageError(f"{depth_flag}: none of the {cov['ring_pixels']} neighbour pixels around target "
                         f"{target} has valid depth; no plan from this depth")
    on_target = masks == target
    median = float(np.median(depth[on_target & np.isfinite(depth) & (depth > 0)]))
    if median > MAX_PLAUSIBLE_DEPTH:
        raise UsageError(f"{depth_flag}: the target lies {median:.0f} m away; check --depth-scale "
                         "(metres per PNG unit, 0.001 for millimetres)")


# -------------------------------------------------------------------- plan

def id_points(masks: np.ndarray) -> dict[int, tuple[int, int]]:
    """Where each visible id is drawn and pointed at: its SoM mark, exactly where ``images_som`` puts it."""
    from unograsp.unobench.marks import label_points

    return label_points(masks)


def make_plan(rgb: np.ndarray, depth: np.ndarray, masks: np.ndarray, target: int, names: dict[int, str],
              reasoner: str = "geometric", model: str | None = None, rgb_path: str | None = None,
              ask_below: float | None = None, intrinsics: dict[str, float] | None = None) -> dict[str, Any]:
    """The plan as a JSON-ready dict (``intrinsics``: the camera of ``--camera``, for reasoners that ask)."""
    from unograsp.reasoners import make
    from unograsp.reasoners.base import Request
    from unograsp.traces import NLP_SYSTEM_PROMPT, parse_nlp, parse_som, question, som_system_prompt

    ids = [int(i) for i in np.unique(masks) if i > 0]
    points = id_points(masks)
    table = {i: (names.get(i, f"object {i}"), points[i]) for i in ids}
    # A name the target shares with another object cannot say which one is meant: ask by id then.
    shared = [i for i in ids if i != target and table[i][0].lower() == table[target][0].lower()]
    setting = "nlp" if names and not shared else "som"
    target_text = table[target][0] if setting == "nlp" else f"object {target}"
    settings = {"model": model} if model else {}
    r = make(reasoner, **settings)
    req = Request(image_id=0, image_path=str(rgb_path or ""), question=question(target_text, 0),
                  target_text=target_text, setting=setting,
                  system_prompt=NLP_SYSTEM_PROMPT if setting == "nlp" else som_system_prompt("ratio_point"),
                  rgb=rgb, depth=depth, instance_map=masks, names=table, query_object=target, intrinsics=intrinsics)
    if ask_below is None:
        ask_below = getattr(r, "ask_below", None)
    try:
        trace = r.reason([req])[0]
    except UsageError:
        raise
    except Exception as exc:  # noqa: BLE001 - a reasoner that breaks gives no plan, said as one line
        from unograsp.reasoners.failures import FailedOutput

        trace = FailedOutput(f"{type(exc).__name__}: {exc}")
    finally:
        if hasattr(r, "close"):
            r.close()
    error = getattr(trace, "error", None)
    parsed = parse_nlp(trace, target, masks) if setting == "nlp" else parse_som(trace, target)
    paths = [[int(n) for n in p] for p in parsed.paths] or [[target]]
    tops = sorted(int(t) for t in parsed.answer if t in table)
    nxt = [t for t in tops if t != target]
    confidence = getattr(trace, "confidence", None)
    sure = {} if confidence is None else {
        "confidence": round(float(confidence), 4),
        "would_rather_ask": bool(ask_below is not None and confidence < ask_below),
        "ask_below": ask_below}
    return {
        "target": {"id": target, "name": table[target][0], "point": list(table[target][1])},
        "unobstructed": not nxt,
        "remove_next": [{"id": t, "name": table[t][0], "point": list(table[t][1])} for t in nxt],
        "grasp_now": nxt or [target],
        "paths": paths,
        "trace": str(trace),
        "reasoner": reasoner,
        "setting": setting,
        **({"error": error} if error else {}),
        "parse_ok": bool(parsed.ok),
        **sure,
    }


def render_plan(rgb: np.ndarray, masks: np.ndarray, target: int, remove_next: list[int],
                paths: list[list[int]], title: str | None = None) -> np.ndarray:
    """The plan drawn over the image, as a BGR array (what ``cv2.imwrite`` takes).

    Colours are :mod:`unograsp.drawing`'s scheme, named in a legend strip
    below the image: the target outlined yellow, the objects to remove next
    green (each outline over a dark band, visible on an object of its own
    colour), and a blue arrow from each object to the one lying on it along
    every path; every object carries its id at its label point.
    """
    import cv2

    from unograsp import drawing

    img = np.ascontiguousarray(rgb[:, :, ::-1]).copy()
    pts = id_points(masks)
    scale = max(1, round(max(masks.shape) / 400))
    for p in paths:
        for upper, lower in zip(p[:-1], p[1:]):  # paths run top first: arrow from lower up to upper
            if upper in pts and lower in pts:
                cv2.arrowedLine(img, pts[lower], pts[upper], drawing.colour(drawing.ARROW, True), 2 * scale,
                                tipLength=0.15)
    drawing.outline(img, masks == target, drawing.TARGET, 2 * scale, bgr=True)
    for oid in remove_next:
        drawing.outline(img, masks == oid, drawing.REMOVE, 2 * scale, bgr=True)
    for oid, (x, y) in pts.items():
        cv2.putText(img, str(oid), (x - 6 * scale, y + 5 * scale), cv2.FONT_HERSHEY_SIMPLEX,
                    0.5 * scale, (0, 0, 0), scale + 3, cv2.LINE_AA)  # a dark rim: ids read on light objects too
        cv2.putText(img, str(oid), (x - 6 * scale, y + 5 * scale), cv2.FONT_HERSHEY_SIMPLEX,
                    0.5 * scale, (255, 255, 255), scale + 1, cv2.LINE_AA)
    if title:
        cv2.rectangle(img, (0, 0), (img.shape[1], 18 * scale), (0, 0, 0), -1)
        cv2.putText(img, title, (4, 13 * scale), cv2.FONT_HERSHEY_SIMPLEX, 0.45 * scale, (255, 255, 255),
                    scale, cv2.LINE_AA)
    return drawing.with_legend(img, ["target", "remove next", "arrow: to the object over"], bgr=True, scale=scale)


def draw_plan(rgb: np.ndarray, masks: np.ndarray, plan: dict[str, Any], out: str) -> None:
    """Write the plan drawn over the image (see :func:`render_plan`) to ``out``."""
    from unograsp.runs import write_image_atomic

    img = render_plan(rgb, masks, plan["target"]["id"], [o["id"] for o in plan["remove_next"]], plan["paths"])
    try:
        ok = write_image_atomic(out, img)
    except OSError:
        ok = False
    if not ok:
        raise UsageError(f"--image {out}: could not write (use a .png or .jpg name in a writable folder)")
