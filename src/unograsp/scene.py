"""The view and object data model, and the native on-disk scene format.

A :class:`View` is what one camera sees of a bin: RGB, metric depth,
intrinsics, the visible instance-id map, and per object its amodal mask
(the whole silhouette as if nothing were in front) and optionally its own
depth rendered alone. Amodal masks and object depths are kept as crops over
the object's bounding box, because most objects cover a small part of the
image and the obstruction computations only ever need the overlap of two
boxes.

Native format (one folder per scene, written by :func:`save_scene`)::

    SCENE_DIR/
      scene.json                  metadata: objects, contacts, supports, views
      view_{v}_rgb.png            RGB, uint8
      view_{v}_depth.png          metric depth, uint16, DEPTH_SCALE_M metres per unit, 0 = invalid
      view_{v}_instances.png      visible instance ids, uint16, 0 = background
      view_{v}_objects.npz        compressed: ids, bboxes, bit-packed amodal crops,
                                  object depth crops (uint16, same scale, 0 = outside)
      view_{v}_observed_depth.png      only with a sensor or segmenter model: what the camera
      view_{v}_observed_instances.png  and segmenter returned (same encodings); the view's meta
                                  then names the ``perception`` and, unless every segment is
                                  its own object, the ``segments`` (segment id -> object ids)
      DONE                        written last; a folder without it is unfinished

Conventions: pixel points are (x, y); bounding boxes are (x0, y0, x1, y1)
with x1, y1 exclusive; camera poses are 4x4 camera-to-world matrices in the
OpenCV camera convention (x right, y down, z forward).
"""

from __future__ import annotations

import json
import os
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from unograsp.runs import load_json, png_ok, write_bytes_atomic, write_text_atomic

FORMAT_VERSION = "unograsp-scene/1"
DEPTH_SCALE_M = 1e-4  # 0.1 mm per unit: a uint16 PNG then spans 0..6.55 m
DONE_MARKER = "DONE"


class SceneFormatError(ValueError):
    """A scene folder or file is missing or malformed."""


class SceneFileOutside(SceneFormatError):
    """A view's file list names a path outside its scene folder (refused before any work, never counted)."""


@dataclass
class Intrinsics:
    """Pinhole intrinsics in pixels."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    def to_dict(self) -> dict[str, float]:
        return {"fx": self.fx, "fy": self.fy, "cx": self.cx, "cy": self.cy,
                "width": self.width, "height": self.height}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "Intrinsics":
        w, h = int(d["width"]), int(d["height"])
        return cls(float(d["fx"]), float(d.get("fy", d["fx"])), float(d.get("cx", w / 2.0)),
                   float(d.get("cy", h / 2.0)), w, h)

    @property
    def matrix(self) -> np.ndarray:
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1]], dtype=np.float64)


@dataclass
class ObjectInstance:
    """One object in one view.

    Attributes:
        id: instance id, 1..N (0 is background).
        bbox: (x0, y0, x1, y1) of the amodal crop, or None without an amodal mask.
        amodal_crop: bool array over bbox, the object's whole silhouette.
        depth_crop: float32 metres over bbox, the object's own depth rendered
            alone; np.inf outside the silhouette. None when not available.
        category, colour, shape: words used for naming in the NLP setting.
        name: the unique name within the image (set by the benchmark builder).
        label_point: (x, y) pixel well inside the visible mask (SoM mark, NLP point).
        meta: anything else (asset, pose, source ids).
    """

    id: int
    bbox: tuple[int, int, int, int] | None = None
    amodal_crop: np.ndarray | None = None
    depth_crop: np.ndarray | None = None
    category: str | None = None
    colour: str | None = None
    shape: str | None = None
    name: str | None = None
    label_point: tuple[int, int] | None = None
    meta: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def from_full(cls, obj_id: int, mask: np.ndarray, depth: np.ndarray | None = None,
                  **kwargs: Any) -> "ObjectInstance":
        """Build from a full-image amodal mask (and full-image object depth)."""
        mask = np.asarray(mask, dtype=bool)
        ys, xs = np.nonzero(mask)
        if len(xs) == 0:
            return cls(obj_id, bbox=None, amodal_crop=None, depth_crop=None, **kwargs)
        x0, x1, y0, y1 = int(xs.min()), int(xs.max()) + 1, int(ys.min()), int(ys.max()) + 1
        crop = mask[y0:y1, x0:x1].copy()
        dcrop = None
        if depth is not None:
            dcrop = np.where(crop, np.asarray(depth, dtype=np.float32)[y0:y1, x0:x1], np.inf).astype(np.float32)
        return cls(obj_id, bbox=(x0, y0, x1, y1), amodal_crop=crop, depth_crop=dcrop, **kwargs)

    @property
    def has_amodal(self) -> bool:
        return self.amodal_crop is not None and self.bbox is not None

    @property
    def amodal_area(self) -> int:
        return int(self.amodal_crop.sum()) if self.amodal_crop is not None else 0

    def amodal_mask(self, shape: tuple[int, int]) -> np.ndarray:
        """The amodal mask as a full (H, W) bool image."""
        out = np.zeros(shape, dtype=bool)
        if self.has_amodal:
            x0, y0, x1, y1 = self.bbox
            out[y0:y1, x0:x1] = self.amodal_crop
        return out

    def object_depth(self, shape: tuple[int, int]) -> np.ndarray | None:
        """The object's own depth as a full (H, W) float32 image, inf outside."""
        if self.depth_crop is None or self.bbox is None:
            return None
        out = np.full(shape, np.inf, dtype=np.float32)
        x0, y0, x1, y1 = self.bbox
        out[y0:y1, x0:x1] = self.depth_crop
        return out


@dataclass
class View:
    """One camera view of a scene."""

    scene_id: str
    view_id: int
    instance_map: np.ndarray
    rgb: np.ndarray | None = None
    depth: np.ndarray | None = None
    intrinsics: Intrinsics | None = None
    camera_pose: np.ndarray | None = None
    objects: dict[int, ObjectInstance] = field(default_factory=dict)
    meta: dict[str, Any] = field(default_factory=dict)
    # What a modelled camera and segmenter observed (unograsp.sim.perception); None: the ideal
    # depth and instance_map above are the observation. Labels never read these.
    observed_depth: np.ndarray | None = None
    observed_instances: np.ndarray | None = None

    @property
    def observation(self) -> tuple[np.ndarray | None, np.ndarray]:
        """(depth, instance map) as a reasoner sees them: the observed ones where stored, else the ideal ones."""
        depth = self.observed_depth if self.observed_depth is not None else self.depth
        inst = self.observed_instances if self.observed_instances is not None else self.instance_map
        return depth, inst

    @property
    def shape(self) -> tuple[int, int]:
        return tuple(self.instance_map.shape[:2])  # type: ignore[return-value]

    @property
    def object_ids(self) -> list[int]:
        return sorted(self.objects)

    @property
    def has_object_depth(self) -> bool:
        return bool(self.objects) and all(o.depth_crop is not None for o in self.objects.values())

    def visible_mask(self, obj_id: int) -> np.ndarray:
        return self.instance_map == obj_id

    def visible_areas(self) -> dict[int, int]:
        """Visible pixel count per object id (0 for objects not in the map)."""
        counts = np.bincount(self.instance_map.ravel().astype(np.int64),
                             minlength=max(self.objects, default=0) + 1)
        return {i: int(counts[i]) if i < len(counts) else 0 for i in self.objects}

    def visible_fraction(self, obj_id: int) -> float:
        """|V| / |M|; 1.0 when the amodal mask is unknown, 0.0 for an empty amodal mask."""
        obj = self.objects[obj_id]
        if not obj.has_amodal:
            return 1.0
        area = obj.amodal_area
        if area == 0:
            return 0.0
        return float(np.count_nonzero(self.instance_map == obj_id)) / area


@dataclass
class Scene:
    """A scene: its views plus simulator facts shared by all views."""

    scene_id: str
    views: list[View]
    objects: list[dict[str, Any]] = field(default_factory=list)
    contacts: list[tuple[int, int]] = field(default_factory=list)
    supports: list[tuple[int, int]] = field(default_factory=list)  # (upper, lower): upper rests on lower
    meta: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class SceneObject:
    """One row of scene.json's ``objects``: what rebuilds the object in the simulator, and its words.

    The generator writes one per object (:mod:`unograsp.sources.synthetic.generate`);
    :mod:`unograsp.sim.world` rebuilds the bin from them and the robot names
    objects by their words.

    Attributes:
        id: the instance id (1..N).
        asset: the asset key; source: its asset source (primitives, household, pybullet).
        mass: kilograms.
        position: the settled position (x, y, z) in metres.
        quaternion: the settled orientation (w, x, y, z).
        colour, category, shape: the object's words (None where not known).
        size: the MuJoCo geom size of a primitive, as stored (None for meshes).
        rests_on_bin: whether it rests on the bin's floor or walls.
    """

    id: int
    asset: str
    source: str
    mass: float
    position: tuple[float, float, float]
    quaternion: tuple[float, float, float, float]
    colour: str | None = None
    category: str | None = None
    shape: str | None = None
    size: tuple[float, ...] | None = None
    rests_on_bin: bool = False

    @classmethod
    def from_row(cls, row: Any, where: str) -> "SceneObject":
        """The object of one stored row.

        Raises:
            SceneFormatError: a field is missing or of the wrong type (``where`` names the row).
        """
        def numbers(key: str, n: int | None) -> tuple:
            value = row.get(key)
            if (not isinstance(value, list) or (n is not None and len(value) != n)
                    or not all(_is_number(x) for x in value)):
                raise SceneFormatError(f"{where}: {key} is not {'a list' if n is None else n} of numbers")
            return tuple(value)

        if not isinstance(row, dict):
            raise SceneFormatError(f"{where}: not an object")
        oid = row.get("id")
        if not isinstance(oid, int) or isinstance(oid, bool):
            raise SceneFormatError(f"{where}: id is not an integer")
        for key in ("asset", "source"):
            if not isinstance(row.get(key), str):
                raise SceneFormatError(f"{where}: {key} is not a text")
        for key in ("colour", "category", "shape"):
            if row.get(key) is not None and not isinstance(row[key], str):
                raise SceneFormatError(f"{where}: {key} is not a text")
        if not _is_number(row.get("mass")):
            raise SceneFormatError(f"{where}: mass is not a number")
        return cls(id=oid, asset=row["asset"], source=row["source"], mass=float(row["mass"]),
                   position=tuple(float(x) for x in numbers("position", 3)),
                   quaternion=tuple(float(q) for q in numbers("quaternion", 4)),
                   colour=row.get("colour"), category=row.get("category"), shape=row.get("shape"),
                   size=None if row.get("size") is None else numbers("size", None),
                   rests_on_bin=bool(row.get("rests_on_bin", False)))


def _is_number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


@dataclass(frozen=True)
class SceneInfo:
    """What a scene folder's scene.json says, without its images: :func:`read_scene_info`.

    Attributes:
        scene_id: the folder's scene id.
        objects: the simulator's objects (empty for scenes of other sources), in stored order.
        views: the stored view rows (``view_id``, ``width``, ``height``, ``intrinsics``,
            ``camera_pose``, ``files``, ``objects``, ``meta``).
        meta: the scene's ``meta`` (the generator's ``config``, ``bin``, seeds).
    """

    scene_id: str
    objects: tuple[SceneObject, ...]
    views: list[dict[str, Any]]
    meta: dict[str, Any]

    @property
    def config(self) -> dict[str, Any] | None:
        """The generator configuration the scene was made with (``meta.config``), or None."""
        return self.meta.get("config")


def not_robot_ready(dirs: list[Path], skip_malformed: bool = False) -> list[str]:
    """The names of the scene folders in ``dirs`` not made with ``generate --robot-ready`` (the simulator
    rebuilds only those as a robot bin).

    Args:
        skip_malformed: leave a folder whose scene.json cannot be read out (its own load reports it) instead
            of raising.

    Raises:
        SceneFormatError: a scene.json that cannot be read, unless ``skip_malformed``.
    """
    out = []
    for d in dirs:
        try:
            config = read_scene_info(d).config or {}
        except SceneFormatError:
            if skip_malformed:
                continue
            raise
        if not (isinstance(config, dict) and config.get("robot_ready")):
            out.append(Path(d).name)
    return out


def read_scene_info(directory: str | os.PathLike) -> SceneInfo:
    """Read a scene folder's scene.json: its objects as :class:`SceneObject`, its views and meta.

    The same checks as :func:`load_scene`: the file exists, is JSON of this
    format, and every view's files lie inside the folder.

    Raises:
        SceneFormatError: the file is missing, unreadable, of another format or malformed.
    """
    d = Path(directory)
    meta = _read_scene_json(d)
    where = d / "scene.json"
    try:
        views = meta["views"]
        if not isinstance(views, list) or not all(isinstance(v, dict) for v in views):
            raise SceneFormatError(f"{where}: views is not a list of objects")
        for vm in views:
            _scene_files(d, vm["files"])
        rows = meta.get("objects", [])
        if not isinstance(rows, list):
            raise SceneFormatError(f"{where}: objects is not a list")
        objects = tuple(SceneObject.from_row(r, f"{where}: objects[{k}]") for k, r in enumerate(rows))
        info = meta.get("meta", {})
        if not isinstance(info, dict):
            raise SceneFormatError(f"{where}: meta is not an object")
        return SceneInfo(scene_id=str(meta["scene_id"]), objects=objects, views=views, meta=info)
    except (KeyError, TypeError) as exc:
        raise SceneFormatError(f"{where}: malformed metadata ({type(exc).__name__}: {exc})") from None


# ---------------------------------------------------------------- native I/O

def encode_png(array: np.ndarray, compression: int = 3) -> bytes:
    """PNG bytes of an image (an RGB image is stored as OpenCV's BGR), compression 3 unless given."""
    import cv2

    arr = array
    if arr.ndim == 3:
        arr = arr[:, :, ::-1]  # RGB -> BGR for OpenCV
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(arr), [cv2.IMWRITE_PNG_COMPRESSION, int(compression)])
    if not ok:
        raise OSError("PNG encoding failed")
    return buf.tobytes()


def _write_png(path: Path, array: np.ndarray, compression: int = 3) -> None:
    data = encode_png(array, compression)
    try:
        write_bytes_atomic(path, data, durable=False)  # a killed run leaves no part of an image
    except OSError as exc:
        err = OSError(f"could not write {path}")
        err.errno, err.filename = exc.errno, str(path)  # a full disk stays recognisable as one
        raise err from None


# The most pixels an image file may declare before it is decoded (8K UHD is 33 M): a small file that
# declares 20000x20000 (a decompression bomb) would take gigabytes and many seconds to decode.
MAX_IMAGE_PIXELS = 40_000_000

# Least spread of depth (metres, 1st to 99th percentile) over the objects and the pixels just around
# them: objects stand above what they rest on, so a map flatter than this (a constant 0.7 m) holds no
# relief, and every reasoner reading it would call every object free.
MIN_RELIEF_M = 0.001


def depth_problem(depth: Any, masks: Any, shape: tuple[int, int] | None = None) -> str | None:
    """Why a depth map cannot support an answer about the objects of ``masks``, or None when it can.

    Refused: depth that is not a 2-D map of the masks' shape (and of ``shape``,
    the RGB image's height and width, when given); no valid depth at all
    (valid: finite and above 0); no valid depth where the masks show objects;
    no relief (:data:`MIN_RELIEF_M`) over the objects and the ring of pixels
    around them. Invalid pixels among valid ones are left to the reasoners.
    """
    import cv2

    d, m = np.asarray(depth), np.asarray(masks)
    want = tuple(shape) if shape is not None else m.shape
    if d.ndim != 2 or d.shape != m.shape or d.shape != want:
        return (f"depth of shape {d.shape} does not match the view (masks {m.shape}"
                + (f", rgb {tuple(shape)}" if shape is not None else "") + ")")
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(d) & (d > 0)
    if not valid.any():
        return "no valid depth at all (every pixel is 0, negative or not a number)"
    objects = m > 0
    if not objects.any():
        return None
    near = cv2.dilate(objects.astype(np.uint8), np.ones((7, 7), np.uint8)).astype(bool)
    values = d[near & valid].astype(np.float64)
    if not (objects & valid).any():
        return "no valid depth where the masks show objects"
    lo, hi = np.percentile(values, [1, 99])
    if hi - lo < MIN_RELIEF_M:
        return (f"no relief where the masks show objects (depth {lo:.4f} to {hi:.4f} m there): "
                "a flat map cannot tell what lies on what")
    return None


def image_header_size(path: str | os.PathLike) -> tuple[int, int] | None:
    """(width, height) an image file declares, read from its header without decoding; None if unknown.

    PNG is read by hand (its IHDR chunk comes first); other formats through
    Pillow, which also reads only the header on open.
    """
    try:
        with open(path, "rb") as fh:
            head = fh.read(24)
        if head[:8] == b"\x89PNG\r\n\x1a\n" and head[12:16] == b"IHDR":
            return int.from_bytes(head[16:20], "big"), int.from_bytes(head[20:24], "big")
        from PIL import Image

        Image.MAX_IMAGE_PIXELS = None  # the limit is ours, checked by the caller; no warning for big files
        with Image.open(path) as im:
            return im.size
    except Exception:  # noqa: BLE001 - an unknown or unreadable format: the decoder says what is wrong
        return None


def check_image_size(path: str | os.PathLike, what: str, limit: int = MAX_IMAGE_PIXELS) -> None:
    """Refuse an image that declares more than ``limit`` pixels, before decoding it.

    Raises:
        SceneFormatError: naming the file, its declared size and the limit.
    """
    size = image_header_size(path)
    if size is not None and size[0] * size[1] > limit:
        raise SceneFormatError(f"{what}: declares {size[0]}x{size[1]} pixels, more than the {limit:,} "
                               "an image may have here (unograsp.scene.MAX_IMAGE_PIXELS); not decoded")


def _read_png(path: Path, color: bool) -> np.ndarray:
    import cv2

    if not path.is_file():
        raise SceneFormatError(f"missing file {path}")
    if path.suffix.lower() == ".png" and not png_ok(path):  # before libpng, which would print its own line
        raise SceneFormatError(f"unreadable image {path} (not a whole PNG: cut short or damaged)")
    check_image_size(path, str(path))
    arr = cv2.imread(str(path), cv2.IMREAD_COLOR if color else cv2.IMREAD_UNCHANGED)
    if arr is None:
        raise SceneFormatError(f"unreadable image {path}")
    return arr[:, :, ::-1].copy() if color else arr


def depth_to_uint16(depth_m: np.ndarray) -> np.ndarray:
    """Metres -> uint16 units of DEPTH_SCALE_M; invalid, non-finite or out-of-range -> 0."""
    d = np.asarray(depth_m, dtype=np.float64)
    units = np.where(np.isfinite(d) & (d > 0), np.rint(d / DEPTH_SCALE_M), 0)
    units[units > 65535] = 0
    return units.astype(np.uint16)


def depth_cm_to_m(depth_cm: np.ndarray) -> np.ndarray:
    """Centimetres (MetaGraspNet's and UNOBench's ``.npz``, NaN = invalid) as float32 metres, 0 where invalid."""
    m = depth_cm.astype(np.float32) / np.float32(100.0)
    return np.where(np.isfinite(m) & (m > 0), m, np.float32(0.0)).astype(np.float32)


def depth_from_uint16(units: np.ndarray) -> np.ndarray:
    return units.astype(np.float32) * np.float32(DEPTH_SCALE_M)


def _pack_objects(view: View) -> dict[str, np.ndarray]:
    ids, bboxes, bits, depth_parts, has_depth = [], [], [], [], []
    for oid in view.object_ids:
        obj = view.objects[oid]
        ids.append(oid)
        if obj.has_amodal:
            bboxes.append(obj.bbox)
            bits.append(np.packbits(obj.amodal_crop.ravel()))
            if obj.depth_crop is not None:
                depth_parts.append(depth_to_uint16(obj.depth_crop).ravel())
                has_depth.append(True)
            else:
                depth_parts.append(np.zeros(obj.amodal_crop.size, dtype=np.uint16))
                has_depth.append(False)
        else:
            bboxes.append((0, 0, 0, 0))
            bits.append(np.zeros(0, dtype=np.uint8))
            depth_parts.append(np.zeros(0, dtype=np.uint16))
            has_depth.append(False)
    bit_off = np.cumsum([0] + [len(b) for b in bits]).astype(np.int64)
    dep_off = np.cumsum([0] + [len(d) for d in depth_parts]).astype(np.int64)
    return {
        "ids": np.asarray(ids, dtype=np.int32),
        "bboxes": np.asarray(bboxes, dtype=np.int32).reshape(-1, 4),
        "amodal_bits": np.concatenate(bits) if bits else np.zeros(0, np.uint8),
        "amodal_offsets": bit_off,
        "depth": np.concatenate(depth_parts) if depth_parts else np.zeros(0, np.uint16),
        "depth_offsets": dep_off,
        "has_depth": np.asarray(has_depth, dtype=bool),
    }


def _write_npz(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """A compressed .npz that ``np.load`` reads, with fixed zip timestamps.

    ``np.savez_compressed`` leaves the entries' dates to the zipfile module,
    which may stamp the current time; fixing them keeps same-seed runs
    byte-identical on every Python version.
    """
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for name, arr in arrays.items():
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            with zf.open(info, "w", force_zip64=True) as f:
                np.lib.format.write_array(f, np.asanyarray(arr), allow_pickle=False)


def _unpack_objects(data: Any, path: Path) -> dict[int, tuple]:
    try:
        ids, bboxes = data["ids"], data["bboxes"]
        bits, boff = data["amodal_bits"], data["amodal_offsets"]
        dep, doff, has_depth = data["depth"], data["depth_offsets"], data["has_depth"]
    except KeyError as exc:
        raise SceneFormatError(f"{path}: missing array {exc}") from None
    out: dict[int, tuple] = {}
    for k, oid in enumerate(ids.tolist()):
        x0, y0, x1, y1 = (int(v) for v in bboxes[k])
        w, h = x1 - x0, y1 - y0
        if w <= 0 or h <= 0:
            out[oid] = (None, None, None)
            continue
        packed_bits = bits[boff[k]:boff[k + 1]]
        if 8 * len(packed_bits) < w * h:
            raise SceneFormatError(f"{path}: object {oid} mask has {8 * len(packed_bits)} bits for a {w}x{h} box")
        crop = np.unpackbits(packed_bits, count=w * h).astype(bool).reshape(h, w)
        dcrop = None
        if has_depth[k]:
            d = dep[doff[k]:doff[k + 1]].reshape(h, w)
            dcrop = np.where(crop & (d > 0), depth_from_uint16(d), np.inf).astype(np.float32)
        out[oid] = ((x0, y0, x1, y1), crop, dcrop)
    return out


_OBJECT_WORDS = ("category", "colour", "shape", "name", "label_point")


def save_scene(scene: Scene, directory: str | os.PathLike) -> Path:
    """Write a scene in the native format; the DONE marker is written last."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    (d / DONE_MARKER).unlink(missing_ok=True)
    views_meta = []
    for view in scene.views:
        v = view.view_id
        files = {"instances": f"view_{v}_instances.png", "objects": f"view_{v}_objects.npz"}
        _write_png(d / files["instances"], view.instance_map.astype(np.uint16))
        if view.rgb is not None:
            files["rgb"] = f"view_{v}_rgb.png"
            _write_png(d / files["rgb"], view.rgb.astype(np.uint8))
        if view.depth is not None:
            files["depth"] = f"view_{v}_depth.png"
            _write_png(d / files["depth"], depth_to_uint16(view.depth))
        if view.observed_depth is not None:
            files["observed_depth"] = f"view_{v}_observed_depth.png"
            # Noisy depth compresses poorly: level 1 costs half the time of 3 for a tenth more bytes.
            _write_png(d / files["observed_depth"], depth_to_uint16(view.observed_depth), compression=1)
        if view.observed_instances is not None:
            files["observed_instances"] = f"view_{v}_observed_instances.png"
            _write_png(d / files["observed_instances"], view.observed_instances.astype(np.uint16))
        _write_npz(d / files["objects"], _pack_objects(view))
        per_object = {
            str(oid): {k: getattr(o, k) for k in _OBJECT_WORDS if getattr(o, k) is not None}
            | ({"meta": o.meta} if o.meta else {})
            for oid, o in sorted(view.objects.items())
        }
        views_meta.append({
            "view_id": v,
            "width": int(view.shape[1]),
            "height": int(view.shape[0]),
            "intrinsics": view.intrinsics.to_dict() if view.intrinsics else None,
            "camera_pose": view.camera_pose.tolist() if view.camera_pose is not None else None,
            "files": files,
            "objects": per_object,
            "meta": view.meta,
        })
    meta = {
        "format": FORMAT_VERSION,
        "depth_scale_m": DEPTH_SCALE_M,
        "scene_id": scene.scene_id,
        "objects": scene.objects,
        "contacts": [list(c) for c in scene.contacts],
        "supports": [list(s) for s in scene.supports],
        "meta": scene.meta,
        "views": views_meta,
    }
    write_text_atomic(d / "scene.json", json.dumps(meta, indent=1, sort_keys=True, default=_json_default))
    write_text_atomic(d / DONE_MARKER, "")
    return d


def _json_default(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, tuple):
        return list(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def is_complete(directory: str | os.PathLike) -> bool:
    """True when the folder holds a fully written scene (for --resume)."""
    return (Path(directory) / DONE_MARKER).is_file()


def load_scene(directory: str | os.PathLike, with_rgb: bool = True) -> Scene:
    """Read a scene written by :func:`save_scene`.

    Raises:
        SceneFormatError: a file is missing, unreadable or inconsistent.
    """
    d = Path(directory)
    meta = _read_scene_json(d)
    try:
        return _load_views(d, meta, with_rgb)
    except (KeyError, TypeError, IndexError) as exc:
        raise SceneFormatError(f"{d / 'scene.json'}: malformed metadata ({type(exc).__name__}: {exc})") from None


def _read_scene_json(d: Path) -> dict[str, Any]:
    """The parsed scene.json of folder ``d``, checked to be JSON of this format."""
    meta_path = d / "scene.json"
    if not meta_path.is_file():
        raise SceneFormatError(f"{d}: no scene.json (not a native scene folder)")
    meta = load_json(meta_path, error=SceneFormatError)  # deep nesting, bad bytes: one line, never a traceback
    if not isinstance(meta, dict) or meta.get("format") != FORMAT_VERSION:
        found = meta.get("format") if isinstance(meta, dict) else None
        raise SceneFormatError(f"{meta_path}: unknown format {found!r}")
    return meta


def _scene_files(d: Path, files: Any) -> dict[str, Path]:
    """A view's ``files`` as paths, each of which must lie inside the scene folder (no ``..``, no absolute path)."""
    from unograsp.errors import UsageError
    from unograsp.runs import inside

    if not isinstance(files, dict):
        raise SceneFormatError(f"{d / 'scene.json'}: a view's files is not an object")
    try:
        return {k: inside(d, v, f"{d / 'scene.json'}: files.{k}") for k, v in files.items()}
    except UsageError as exc:
        raise SceneFileOutside(str(exc)) from None


def _load_views(d: Path, meta: dict, with_rgb: bool) -> Scene:
    views = []
    for vm in meta["views"]:
        files = _scene_files(d, vm["files"])
        inst = _read_png(files["instances"], color=False).astype(np.int32)
        rgb = _read_png(files["rgb"], color=True) if with_rgb and "rgb" in files else None
        depth = depth_from_uint16(_read_png(files["depth"], color=False)) if "depth" in files else None
        obs_depth = (depth_from_uint16(_read_png(files["observed_depth"], color=False))
                     if "observed_depth" in files else None)
        obs_inst = (_read_png(files["observed_instances"], color=False).astype(np.int32)
                    if "observed_instances" in files else None)
        npz_path = files["objects"]
        if not npz_path.is_file():
            raise SceneFormatError(f"missing file {npz_path}")
        try:
            with np.load(npz_path, allow_pickle=False) as data:
                packed = _unpack_objects(data, npz_path)
        except (OSError, ValueError, IndexError, EOFError, zipfile.BadZipFile) as exc:
            raise SceneFormatError(f"{npz_path}: unreadable ({exc})") from None
        shape = (int(vm["height"]), int(vm["width"]))
        for name, arr in (("instances", inst), ("rgb", rgb), ("depth", depth), ("observed_depth", obs_depth),
                          ("observed_instances", obs_inst)):
            if arr is not None and arr.shape[:2] != shape:
                raise SceneFormatError(f"{files[name]}: size {arr.shape[1]}x{arr.shape[0]}, "
                                       f"scene.json says {shape[1]}x{shape[0]}")
        for oid, (bbox, _, _) in packed.items():
            if bbox is not None and not (0 <= bbox[0] < bbox[2] <= shape[1] and 0 <= bbox[1] < bbox[3] <= shape[0]):
                raise SceneFormatError(f"{npz_path}: object {oid} box {bbox} outside the image")
        objects = {}
        for key, words in vm.get("objects", {}).items():
            oid = int(key)
            bbox, crop, dcrop = packed.get(oid, (None, None, None))
            lp = words.get("label_point")
            objects[oid] = ObjectInstance(
                oid, bbox=bbox, amodal_crop=crop, depth_crop=dcrop,
                category=words.get("category"), colour=words.get("colour"), shape=words.get("shape"),
                name=words.get("name"), label_point=tuple(lp) if lp is not None else None,
                meta=words.get("meta", {}),
            )
        views.append(View(
            scene_id=meta["scene_id"], view_id=int(vm["view_id"]), instance_map=inst, rgb=rgb, depth=depth,
            intrinsics=Intrinsics.from_dict(vm["intrinsics"]) if vm.get("intrinsics") else None,
            camera_pose=np.asarray(vm["camera_pose"], dtype=np.float64) if vm.get("camera_pose") else None,
            objects=objects, meta=vm.get("meta", {}), observed_depth=obs_depth, observed_instances=obs_inst,
        ))
    return Scene(
        scene_id=meta["scene_id"], views=views, objects=meta.get("objects", []),
        contacts=[tuple(c) for c in meta.get("contacts", [])],
        supports=[tuple(s) for s in meta.get("supports", [])], meta=meta.get("meta", {}),
    )


def iter_scene_dirs(root: str | os.PathLike) -> list[Path]:
    """Complete native scene folders under root, sorted by name."""
    root = Path(root)
    return sorted(p for p in root.iterdir() if p.is_dir() and is_complete(p))
