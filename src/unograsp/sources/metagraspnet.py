"""Reader for MetaGraspNetV2 scene folders (sim and real), as UNOBench's sources.

Per view ``N`` a scene folder may hold (see the data NOTICE):

- ``N_order.csv`` / ``N_order.json``: the occlusion order. In the CSV,
  ``M[i, j] == -1`` exactly when object ``j+1`` occludes object ``i+1``; the
  JSON lists the same occluders as ``parents`` (id 0 is a placeholder).
- ``N.npz``: ``depth`` (cm, NaN invalid), ``instances_objects`` (visible ids),
  ``instances_semantic`` (category ids) and, in sim, the amodal masks
  ``seg_masks_single`` or ``occlusion_objects`` (N x H x W, index i = id i+1);
  real amodal masks are in ``N_amodal.npz`` when present.
- ``N_rgb.png``, ``N_camera_params.json``, and (real) ``scene_gt.json``.
- A camera's own files instead of ``N.npz`` (what a real capture gives before
  any conversion): ``N_depth.png`` (uint16 millimetres, 0 = invalid) and
  ``N_instances.png`` (uint16 visible ids, 0 = background), beside
  ``N_rgb.png`` and the intrinsics in ``N_camera_params.json``.

With masks, the builder computes the graph from them (ratios and points);
without amodal masks the graph comes from the order files, edges then carry
``ratio=None`` and ``point=None``. Real images (1944 x 1200) are centre-cropped
to 1200 x 1200 as the paper did (x offset 372).
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from unograsp.scene import Intrinsics, ObjectInstance, SceneFormatError, View, depth_cm_to_m

REAL_WIDTH = 1944
CROP_SIZE = 1200
REAL_X_OFFSET = (REAL_WIDTH - CROP_SIZE) // 2  # 372
_VIEW_FILE = re.compile(r"^(\d+)(?:_order\.json|_order\.csv|\.npz|_instances\.png)$")


@dataclass
class MGNView:
    """One MetaGraspNet view.

    Attributes:
        scene_id, view_id: 'scene418', 3.
        kind: 'real' or 'sim'.
        view: the pixels and masks, or None when only order files exist.
        order: {object id: sorted occluder ids} from the order files, or None.
        x_offset: pixels cropped from the left (372 for real, else 0).
    """

    scene_id: str
    view_id: int
    kind: str
    view: View | None
    order: dict[int, list[int]] | None
    x_offset: int = 0

    @property
    def needs_order_graph(self) -> bool:
        """True when masks cannot give the graph (no amodal masks) and the order files must."""
        return self.view is None or not any(o.has_amodal for o in self.view.objects.values())

    def order_graph(self):
        """The graph of the order files: edges without ratios or points."""
        from unograsp.obstruction import Edge, ObstructionGraph

        if self.order is None:
            raise SceneFormatError(f"{self.scene_id} view {self.view_id}: no order file")
        edges = {(b, a): Edge(b, a, None, None) for b, occ in self.order.items() for a in occ}
        nodes = sorted(set(self.order) | {a for occ in self.order.values() for a in occ})
        vis = {i: (self.view.visible_fraction(i) if self.view is not None and i in self.view.objects else 1.0)
               for i in nodes}
        return ObstructionGraph(nodes=nodes, edges=edges, visible_fraction=vis)


def scene_dirs(root: str | Path) -> list[Path]:
    """Scene folders under root: root itself, its scene* children, or dataset_*/scene* below it."""
    root = Path(root)
    if not root.is_dir():
        raise SceneFormatError(f"{root}: not a folder")
    if view_ids(root):
        return [root]
    found = [p for p in sorted(root.glob("scene*")) if p.is_dir()]
    found += [p for p in sorted(root.glob("dataset_*/scene*")) if p.is_dir()]
    return sorted({p for p in found if view_ids(p)}, key=lambda p: (str(p.parent), _scene_key(p.name)))


def _scene_key(name: str) -> tuple:
    m = re.search(r"(\d+)$", name)
    return (int(m.group(1)) if m else -1, name)


def view_ids(scene_dir: Path) -> list[int]:
    """View numbers with an order file or an npz in the folder."""
    return sorted({int(m.group(1)) for p in scene_dir.iterdir() if (m := _VIEW_FILE.match(p.name))})


def is_real(scene_dir: Path) -> bool:
    """Real scenes have BOP poses (scene_gt.json) or a 1944-wide camera."""
    if (scene_dir / "scene_gt.json").is_file() or "dataset_real" in scene_dir.parts:
        return True
    for p in scene_dir.glob("*_camera_params.json"):
        if _read_json(p).get("width") == REAL_WIDTH:
            return True
    return False


def _read_json(path: Path):
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise SceneFormatError(f"{path}: unreadable JSON ({exc})") from None


def read_order(scene_dir: Path, view_id: int) -> dict[int, list[int]] | None:
    """{object: sorted occluders} for one view; the CSV is preferred, the JSON parents otherwise."""
    csv, js = scene_dir / f"{view_id}_order.csv", scene_dir / f"{view_id}_order.json"
    if csv.is_file():
        try:
            m = np.loadtxt(csv, delimiter=",", ndmin=2)
        except ValueError as exc:
            raise SceneFormatError(f"{csv}: not a numeric matrix ({exc})") from None
        if m.shape[0] != m.shape[1]:
            raise SceneFormatError(f"{csv}: order matrix is {m.shape[0]}x{m.shape[1]}, not square")
        return {i + 1: [int(j) + 1 for j in np.flatnonzero(m[i] == -1)] for i in range(m.shape[0])}
    if js.is_file():
        data = _read_json(js)
        try:
            return {int(k): sorted({int(p["id"]) for p in v.get("parents", []) if int(p["id"]) != 0})
                    for k, v in data.items()}
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise SceneFormatError(f"{js}: unexpected layout ({exc})") from None
    return None


def _categories_table(scene_dir: Path) -> dict[int, str]:
    for parent in [scene_dir, *scene_dir.parents][:4]:
        p = parent / "models" / "ifl_categories.json"
        if p.is_file():
            return {int(k): v for k, v in _read_json(p).items() if k.isdigit()}
    return {}


def _category_ids(scene_dir: Path, view_id: int, sem: np.ndarray | None, inst: np.ndarray | None) -> dict[int, int]:
    """Category id per instance: from scene_gt.json (real) or the semantic map."""
    gt = scene_dir / "scene_gt.json"
    if gt.is_file():
        rows = _read_json(gt).get(str(view_id))
        if rows:
            return {k + 1: int(r["obj_id"]) for k, r in enumerate(rows)}
    if sem is None or inst is None:
        return {}
    out = {}
    for oid in np.unique(inst):
        if oid > 0:
            vals = sem[inst == oid]
            vals = vals[vals > 0]
            if vals.size:
                out[int(oid)] = int(np.bincount(vals.astype(np.int64)).argmax())
    return out


def _intrinsics(scene_dir: Path, view_id: int, width: int, height: int, x_offset: int) -> Intrinsics | None:
    p = scene_dir / f"{view_id}_camera_params.json"
    if not p.is_file():
        # The samples keep one camera file per scene (sim scene83 has only 1_camera_params.json
        # for views 4 and 7); the intrinsics do not change between a scene's views.
        others = sorted(scene_dir.glob("*_camera_params.json"), key=lambda q: _scene_key(q.name.split("_")[0]))
        if not others:
            return None
        p = others[0]
    c = _read_json(p)
    res = c.get("resolution", {})
    w0, h0 = int(c.get("width", res.get("width", width + x_offset * 2))), int(c.get("height", res.get("height", height)))
    fx = float(c["fx"])
    return Intrinsics(fx, float(c.get("fy", fx)), float(c.get("cx", w0 / 2.0)) - x_offset,
                      float(c.get("cy", h0 / 2.0)), width, height)


def load_view(scene_dir: str | Path, view_id: int, crop: bool = True) -> MGNView:
    """Read one view; pixels only when ``{view_id}.npz`` is there.

    Raises:
        SceneFormatError: a file is unreadable or inconsistent.
    """
    import cv2

    scene_dir = Path(scene_dir)
    real = is_real(scene_dir)
    order = read_order(scene_dir, view_id)
    npz = scene_dir / f"{view_id}.npz"
    kind = "real" if real else "sim"
    capture = scene_dir / f"{view_id}_instances.png"
    if not npz.is_file() and not capture.is_file():
        return MGNView(scene_dir.name, view_id, kind, None, order, REAL_X_OFFSET if real and crop else 0)
    if npz.is_file():
        try:
            with np.load(npz) as data:
                arrays = {k: data[k] for k in data.files}
        except (OSError, ValueError) as exc:
            raise SceneFormatError(f"{npz}: unreadable ({exc})") from None
    else:
        arrays = read_capture(scene_dir, view_id)
    if "instances_objects" not in arrays:
        raise SceneFormatError(f"{npz}: no instances_objects array")
    inst = arrays["instances_objects"].astype(np.int32)
    h, w = inst.shape
    amodal = arrays.get("seg_masks_single", arrays.get("occlusion_objects"))
    amodal_npz = scene_dir / f"{view_id}_amodal.npz"
    if amodal is None and amodal_npz.is_file():
        with np.load(amodal_npz) as data:
            if "amodal_bitmaps_full_size_instances" in data.files:
                both = data["amodal_bitmaps_full_size_instances"]  # N x 2 (visible, hidden) x H x W
                amodal = both[:, 0].astype(bool) | both[:, 1].astype(bool)
    depth = None
    if "depth" in arrays:
        depth = depth_cm_to_m(arrays["depth"])
    rgb_path = scene_dir / f"{view_id}_rgb.png"
    rgb = None
    if rgb_path.is_file():
        bgr = cv2.imread(str(rgb_path), cv2.IMREAD_COLOR)
        if bgr is None:
            raise SceneFormatError(f"{rgb_path}: unreadable image")
        rgb = bgr[:, :, ::-1].copy()
    x0 = (w - CROP_SIZE) // 2 if real and crop and w > CROP_SIZE else 0
    cut = slice(x0, x0 + CROP_SIZE) if x0 else slice(None)
    inst = inst[:, cut]
    depth = depth[:, cut] if depth is not None else None
    rgb = rgb[:, cut] if rgb is not None else None
    cats = _category_ids(scene_dir, view_id, arrays.get("instances_semantic"), arrays["instances_objects"])
    names = _categories_table(scene_dir)
    ids = set(int(i) for i in np.unique(inst) if i > 0) | set(order or {})
    if amodal is not None:
        if amodal.ndim != 3 or amodal.shape[1:] != (h, w):
            raise SceneFormatError(f"{npz}: amodal masks of shape {amodal.shape}, expected N x {h} x {w}")
        ids |= {i + 1 for i in range(amodal.shape[0]) if amodal[i].any()}
    objects = {}
    for oid in sorted(ids):
        cat = names.get(cats.get(oid, -1)) if oid in cats else None
        words = {"category": cat or (f"category {cats[oid]}" if oid in cats else None),
                 "meta": {"category_id": cats[oid]} if oid in cats else {}}
        if amodal is not None and oid - 1 < amodal.shape[0]:
            objects[oid] = ObjectInstance.from_full(oid, amodal[oid - 1][:, cut].astype(bool), **words)
        else:
            objects[oid] = ObjectInstance(oid, **words)
    h2, w2 = inst.shape
    view = View(scene_id=scene_dir.name, view_id=view_id, instance_map=inst, rgb=rgb, depth=depth,
                intrinsics=_intrinsics(scene_dir, view_id, w2, h2, x0), objects=objects,
                meta={"source": "metagraspnet", "kind": kind, "x_offset": x0})
    return MGNView(scene_dir.name, view_id, kind, view, order, x0)


def read_capture(scene_dir: str | Path, view_id: int) -> dict[str, np.ndarray]:
    """A view's camera files as the arrays of an ``N.npz``: ``instances_objects`` and ``depth`` (cm, 0 invalid).

    Reads ``N_instances.png`` (uint16 ids) and, when present, ``N_depth.png``
    (uint16 millimetres, 0 = invalid).

    Raises:
        SceneFormatError: a file is unreadable, of another type or size.
    """
    import cv2

    from unograsp.scene import check_image_size

    scene_dir = Path(scene_dir)
    out: dict[str, np.ndarray] = {}
    for key, name, unit in (("instances_objects", f"{view_id}_instances.png", "ids"),
                            ("depth", f"{view_id}_depth.png", "millimetres")):
        path = scene_dir / name
        if not path.is_file():
            if key == "depth":
                continue
            raise SceneFormatError(f"missing file {path}")
        check_image_size(path, str(path))
        arr = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if arr is None or arr.ndim != 2 or arr.dtype != np.uint16:
            found = "unreadable" if arr is None else f"{arr.dtype} {arr.shape}"
            raise SceneFormatError(f"{path}: expected a one-channel uint16 PNG of {unit}, got {found}")
        # Millimetres to the npz's centimetres; 0 (invalid) stays 0, which depth_cm_to_m reads as invalid.
        out[key] = arr.astype(np.int32) if key == "instances_objects" else arr.astype(np.float32) / np.float32(10.0)
    if "depth" in out and out["depth"].shape != out["instances_objects"].shape:
        raise SceneFormatError(f"{scene_dir / f'{view_id}_depth.png'}: size {out['depth'].shape[::-1]} differs from "
                               f"the instance map's {out['instances_objects'].shape[::-1]}")
    return out
