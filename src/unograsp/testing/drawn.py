"""Tiny scenes from drawn shapes, for fast tests without a simulator.

A scene here is a list of flat shapes (rectangles and ellipses) seen from
above, each at its own depth. :func:`view_from_shapes` z-buffers them into a
complete :class:`~unograsp.scene.View` (instance map, scene depth, RGB,
amodal and depth crops, label points), so every later stage can be tested on
hand-checkable pixels. :func:`random_scene` drops random objects into a pile
for property tests; :func:`stack_two` and :func:`staircase` give the
simplest known graphs.

Example::

    view = view_from_shapes((40, 60), [
        {"id": 1, "box": (5, 5, 30, 25), "depth": 0.9},               # lower
        {"id": 2, "box": (20, 10, 45, 30), "depth": 0.8, "colour": "blue"},
    ])
    # object 1 is obstructed by object 2 over the box (20, 10, 30, 25)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from unograsp.unobench.marks import label_points
from unograsp.scene import Intrinsics, ObjectInstance, Scene, View

#: Colour words and the RGB they are drawn with (no grey: that is the floor).
COLOURS: dict[str, tuple[int, int, int]] = {
    "red": (200, 40, 40), "blue": (40, 70, 200), "green": (40, 160, 60),
    "yellow": (230, 210, 50), "orange": (240, 140, 30), "purple": (130, 60, 170),
    "brown": (130, 85, 45), "white": (235, 235, 235), "black": (30, 30, 30),
    "pink": (240, 150, 190),
}

#: category -> (kind, shape word, aspect ratio range w/h) used by random_scene.
CATEGORIES: dict[str, tuple[str, str, tuple[float, float]]] = {
    "box": ("rect", "rectangular", (0.6, 1.6)),
    "book": ("rect", "flat", (1.2, 1.6)),
    "sponge": ("rect", "rectangular", (1.4, 2.0)),
    "can": ("ellipse", "cylindrical", (1.0, 1.0)),
    "bottle": ("ellipse", "cylindrical", (2.2, 3.0)),
    "ball": ("ellipse", "round", (1.0, 1.0)),
    "cup": ("ellipse", "round", (0.9, 1.1)),
}

BACKGROUND_RGB = (128, 128, 128)
FLOOR_DEPTH_M = 1.0  # random_scene's bin floor, metres from the camera

_SHAPE_WORDS = {"rect": "rectangular", "ellipse": "round"}


@dataclass
class Shape:
    """One drawn object.

    Attributes:
        id: instance id (1..N).
        box: (x0, y0, x1, y1) in pixels, x1/y1 exclusive; may extend past the
            image (it is clipped). An ellipse is inscribed in its box.
        kind: "rect" or "ellipse".
        depth: metres from the camera; a float for a flat, camera-facing top,
            or a plane (d0, gx, gy): d0 at the box centre plus gx metres per
            pixel to the right and gy per pixel down.
        colour: colour word (a key of COLOURS unless rgb is given).
        rgb: fill colour; defaults to COLOURS[colour].
        category: category word, e.g. "box".
        shape: shape word; defaults to "rectangular" / "round" from kind.
    """

    id: int
    box: tuple[int, int, int, int]
    kind: str = "rect"
    depth: float | tuple[float, float, float] = 1.0
    colour: str = "red"
    rgb: tuple[int, int, int] | None = None
    category: str = "box"
    shape: str | None = None

    def __post_init__(self) -> None:
        if self.kind not in _SHAPE_WORDS:
            raise ValueError(f"shape {self.id}: kind must be 'rect' or 'ellipse', not {self.kind!r}")
        if self.rgb is None:
            if self.colour not in COLOURS:
                raise ValueError(f"shape {self.id}: unknown colour {self.colour!r}; give rgb")
            self.rgb = COLOURS[self.colour]
        if self.shape is None:
            self.shape = _SHAPE_WORDS[self.kind]
        self.box = tuple(int(v) for v in self.box)  # type: ignore[assignment]


def _as_shape(s: Shape | Mapping[str, Any]) -> Shape:
    return s if isinstance(s, Shape) else Shape(**dict(s))


def _rasterise(shape: Shape, hw: tuple[int, int]):
    """Clipped box, mask crop and depth crop (inf outside) of one shape, or None when off-image."""
    h, w = hw
    bx0, by0, bx1, by1 = shape.box
    x0, y0, x1, y1 = max(bx0, 0), max(by0, 0), min(bx1, w), min(by1, h)
    if x1 <= x0 or y1 <= y0:
        return None
    # Pixel centres, so that a shape and its mirror image rasterise alike.
    xs = np.arange(x0, x1, dtype=np.float64)[None, :] + 0.5
    ys = np.arange(y0, y1, dtype=np.float64)[:, None] + 0.5
    cx, cy = (bx0 + bx1) / 2.0, (by0 + by1) / 2.0
    if shape.kind == "ellipse":
        rx, ry = max((bx1 - bx0) / 2.0, 0.5), max((by1 - by0) / 2.0, 0.5)
        mask = ((xs - cx) / rx) ** 2 + ((ys - cy) / ry) ** 2 <= 1.0
    else:
        mask = np.ones((y1 - y0, x1 - x0), dtype=bool)
    if not mask.any():
        return None
    if np.ndim(shape.depth) == 0:
        d = np.full(mask.shape, float(shape.depth))
    else:
        d0, gx, gy = (float(v) for v in shape.depth)  # type: ignore[union-attr]
        d = d0 + gx * (xs - cx) + gy * (ys - cy)
    depth = np.where(mask, d, np.inf).astype(np.float32)
    return (x0, y0, x1, y1), mask, depth


def _shade(mask: np.ndarray, rgb: Sequence[int]) -> np.ndarray:
    """Fill colour darkening slightly towards the crop's edge, so shapes look lit from above."""
    h, w = mask.shape
    yy = (np.arange(h)[:, None] + 0.5) / h - 0.5
    xx = (np.arange(w)[None, :] + 0.5) / w - 0.5
    factor = 1.0 - 0.35 * (xx ** 2 + yy ** 2)
    return np.clip(np.asarray(rgb, dtype=np.float64)[None, None, :] * factor[:, :, None], 0, 255)


def view_from_shapes(
    shape_hw: tuple[int, int],
    shapes: Iterable[Shape | Mapping[str, Any]],
    scene_id: str = "drawn",
    view_id: int = 0,
    with_object_depth: bool = True,
    with_rgb: bool = True,
    background_depth: float | None = None,
) -> View:
    """Z-buffer drawn shapes into a complete view.

    The nearest shape owns each pixel; on equal depth the shape listed first
    wins. Scene depth is the nearest surface, the floor (``background_depth``)
    where no shape is.

    Args:
        shape_hw: (height, width) of the image.
        shapes: :class:`Shape` objects or dicts of its fields.
        scene_id, view_id: copied onto the view.
        with_object_depth: give each object its depth crop (else None, which
            makes the obstruction graph fall back to visible masks).
        with_rgb: draw the RGB image (else ``rgb`` is None).
        background_depth: floor depth in metres; default 1.0 m, or 5 cm behind
            the farthest shape when that is deeper.

    Returns:
        The view; objects keyed by id with bbox, amodal and depth crops,
        category/colour/shape words, label point (None when fully hidden)
        and ``meta={"kind", "rgb"}``. A shape entirely off the image gets an
        object without an amodal mask.
    """
    h, w = int(shape_hw[0]), int(shape_hw[1])
    shapes = [_as_shape(s) for s in shapes]
    ids = [s.id for s in shapes]
    if len(set(ids)) != len(ids) or any(i <= 0 for i in ids):
        raise ValueError(f"shape ids must be unique and positive, got {ids}")
    zbuf = np.full((h, w), np.inf, dtype=np.float32)
    inst = np.zeros((h, w), dtype=np.int32)
    rasters = {}
    for s in shapes:
        r = _rasterise(s, (h, w))
        rasters[s.id] = r
        if r is None:
            continue
        (x0, y0, x1, y1), mask, depth = r
        zsub, isub = zbuf[y0:y1, x0:x1], inst[y0:y1, x0:x1]
        nearer = depth < zsub  # strict: the earlier shape keeps a tie
        zsub[nearer] = depth[nearer]
        isub[nearer] = s.id
    finite = np.isfinite(zbuf)
    if background_depth is None:
        farthest = float(zbuf[finite].max()) if finite.any() else 0.0
        background_depth = max(FLOOR_DEPTH_M, farthest + 0.05)
    scene_depth = np.where(finite, zbuf, np.float32(background_depth)).astype(np.float32)

    rgb = None
    if with_rgb:
        ramp = np.linspace(1.0, 0.9, h)[:, None, None]  # a faint vertical light gradient on the floor
        rgb_f = np.broadcast_to(np.asarray(BACKGROUND_RGB, dtype=np.float64) * ramp, (h, w, 3)).copy()
        for s in shapes:
            r = rasters[s.id]
            if r is None:
                continue
            (x0, y0, x1, y1), mask, _ = r
            own = inst[y0:y1, x0:x1] == s.id
            sub = rgb_f[y0:y1, x0:x1]
            sub[own] = _shade(mask, s.rgb)[own]
        rgb = np.rint(rgb_f).astype(np.uint8)

    objects = {}
    points = label_points(inst)  # the builder's SoM mark rule
    for s in shapes:
        words = dict(category=s.category, colour=s.colour, shape=s.shape,
                     meta={"kind": s.kind, "rgb": list(s.rgb)})
        r = rasters[s.id]
        if r is None:
            objects[s.id] = ObjectInstance(s.id, **words)
            continue
        (x0, y0, x1, y1), mask, depth = r
        objects[s.id] = ObjectInstance(
            s.id, bbox=(x0, y0, x1, y1), amodal_crop=mask,
            depth_crop=depth if with_object_depth else None,
            label_point=points.get(s.id), **words,
        )
    f = float(max(h, w))
    return View(scene_id=scene_id, view_id=view_id, instance_map=inst, rgb=rgb, depth=scene_depth,
                intrinsics=Intrinsics(f, f, w / 2.0, h / 2.0, w, h), objects=objects)


def stack_two(
    shape_hw: tuple[int, int] = (40, 60),
    lower_box: tuple[int, int, int, int] = (5, 5, 35, 30),
    upper_box: tuple[int, int, int, int] = (25, 10, 55, 35),
    lower_depth: float = 0.9,
    upper_depth: float = 0.8,
    lower_id: int = 1,
    upper_id: int = 2,
    **kwargs: Any,
) -> View:
    """The simplest case: a red lower box partly under a blue upper box.

    With the defaults the overlap is the box (25, 10, 35, 30): 200 of the
    lower box's 750 pixels, so object 1 is obstructed by object 2 with
    ratio 4/15. Extra keyword arguments go to :func:`view_from_shapes`.
    """
    return view_from_shapes(shape_hw, [
        Shape(lower_id, lower_box, depth=lower_depth, colour="red"),
        Shape(upper_id, upper_box, depth=upper_depth, colour="blue", category="book"),
    ], **kwargs)


def staircase(n_objects: int = 3, width: int = 20, step: int = 12, height: int = 20, **kwargs: Any) -> View:
    """A chain: object i+1 overlaps only object i and lies in front of it.

    Object 1 is at the bottom, so its one path is [n, ..., 2, 1] and
    k_min = n - 1. Needs step < width < 2 * step (only neighbours overlap).
    """
    if not step < width < 2 * step:
        raise ValueError("staircase needs step < width < 2 * step")
    shapes = [Shape(i, (2 + step * (i - 1), 2, 2 + step * (i - 1) + width, 2 + height),
                    depth=0.9 - 0.02 * i, colour=list(COLOURS)[(i - 1) % len(COLOURS)])
              for i in range(1, n_objects + 1)]
    return view_from_shapes((height + 4, 4 + step * (n_objects - 1) + width), shapes, **kwargs)


def _random_shapes(rng: np.random.Generator, n: int, hw: tuple[int, int]):
    """Drop n objects one by one; each lands on the highest object under it."""
    h, w = hw
    s = min(h, w)
    margin = int(0.04 * s)
    shapes: list[Shape] = []
    masks: list[np.ndarray] = []
    levels: list[int] = []
    supports: list[tuple[int, int]] = []
    names = list(CATEGORIES)
    for oid in range(1, n + 1):
        category = names[int(rng.integers(len(names)))]
        kind, shape_word, (alo, ahi) = CATEGORIES[category]
        size = rng.uniform(0.12, 0.32) * s
        aspect = rng.uniform(alo, ahi)
        bw, bh = size * np.sqrt(aspect), size / np.sqrt(aspect)
        if rng.random() < 0.5:
            bw, bh = bh, bw
        bw, bh = int(min(max(bw, 6), w - 2 * margin)), int(min(max(bh, 6), h - 2 * margin))
        if shapes and rng.random() < 0.8:
            # Aim at an existing object, favouring high ones, so stacks grow into chains.
            weights = np.asarray(levels, dtype=np.float64) + 1.0
            target = shapes[int(rng.choice(len(shapes), p=weights / weights.sum()))]
            tx0, ty0, tx1, ty1 = target.box
            cx = rng.uniform(tx0, tx1) + rng.normal(0, 0.15 * bw)
            cy = rng.uniform(ty0, ty1) + rng.normal(0, 0.15 * bh)
        else:
            cx = rng.uniform(margin + bw / 2, w - margin - bw / 2)
            cy = rng.uniform(margin + bh / 2, h - margin - bh / 2)
        x0 = int(np.clip(cx - bw / 2, margin, w - margin - bw))
        y0 = int(np.clip(cy - bh / 2, margin, h - margin - bh))
        box = (x0, y0, x0 + bw, y0 + bh)
        colour = list(COLOURS)[int(rng.integers(len(COLOURS)))]
        probe = Shape(oid, box, kind=kind, colour=colour, category=category, shape=shape_word)
        mask = np.zeros((h, w), dtype=bool)
        (cx0, cy0, cx1, cy1), crop, _ = _rasterise(probe, hw)
        mask[cy0:cy1, cx0:cx1] = crop
        under = [k for k, m in enumerate(masks) if np.logical_and(m[cy0:cy1, cx0:cx1], crop).any()]
        thickness = rng.uniform(0.02, 0.06)
        if under:
            top = min(under, key=lambda k: float(shapes[k].depth))  # nearest the camera = highest
            probe.depth = float(shapes[top].depth) - thickness
            supports.append((oid, shapes[top].id))
            levels.append(levels[top] + 1)
        else:
            probe.depth = FLOOR_DEPTH_M - thickness
            levels.append(0)
        shapes.append(probe)
        masks.append(mask)
    return shapes, supports, levels


def random_scene(
    seed: int,
    n_objects: int | tuple[int, int] = (3, 12),
    shape_hw: tuple[int, int] = (480, 640),
    n_views: int = 1,
    with_object_depth: bool = True,
    with_rgb: bool = True,
) -> Scene:
    """A random pile of drawn objects, the same for the same seed.

    Objects are dropped one at a time, mostly aimed at an existing (often
    high) object, and each lands on the highest object its silhouette
    overlaps, or on the floor at 1 m. Stacks therefore grow into multi-level
    obstruction chains (Hard queries occur within a few dozen seeds), depth
    orders are consistent and the graphs acyclic.

    Args:
        seed: random seed.
        n_objects: a count, or an inclusive (low, high) range to draw it from.
        shape_hw: (height, width) of every view.
        n_views: views of the same pile; view v > 0 is the pile shifted by a
            few percent of the image (as a slightly moved camera would see it).
        with_object_depth, with_rgb: as in :func:`view_from_shapes`.

    Returns:
        A scene with id ``f"drawn_{seed}"``; ``supports`` holds
        (upper, lower) for every object resting on another, ``contacts`` the
        same pairs sorted, ``objects`` one dict per object (id, category,
        colour, shape, kind, rgb, level: 0 on the floor).
    """
    rng = np.random.default_rng(seed)
    if isinstance(n_objects, tuple):
        n = int(rng.integers(n_objects[0], n_objects[1] + 1))
    else:
        n = int(n_objects)
    hw = (int(shape_hw[0]), int(shape_hw[1]))
    shapes, supports, levels = _random_shapes(rng, n, hw)
    scene_id = f"drawn_{seed}"
    views = []
    for v in range(n_views):
        dx, dy = (0, 0) if v == 0 else (int(rng.integers(-hw[1] // 25, hw[1] // 25 + 1)),
                                        int(rng.integers(-hw[0] // 25, hw[0] // 25 + 1)))
        moved = [Shape(s.id, (s.box[0] + dx, s.box[1] + dy, s.box[2] + dx, s.box[3] + dy), s.kind,
                       s.depth, s.colour, s.rgb, s.category, s.shape) for s in shapes]
        views.append(view_from_shapes(hw, moved, scene_id=scene_id, view_id=v,
                                      with_object_depth=with_object_depth, with_rgb=with_rgb,
                                      background_depth=FLOOR_DEPTH_M))
    objects = [{"id": s.id, "category": s.category, "colour": s.colour, "shape": s.shape,
                "kind": s.kind, "rgb": list(s.rgb), "level": lvl} for s, lvl in zip(shapes, levels)]
    return Scene(scene_id=scene_id, views=views, objects=objects,
                 contacts=sorted(tuple(sorted(p)) for p in supports), supports=supports,
                 meta={"generator": "unograsp.testing.drawn.random_scene", "seed": seed})
