"""The one reader of a released UNOBench folder (spec §4), also what `unograsp build` writes.

Everything is read lazily and cached per file, so opening a benchmark is
instant and a reasoner touching one image reads one image. Optional folders
(depth/, meta_data/cameras.json, annotations_meta/) may be missing; a file
that is there but corrupt raises :class:`UnoBenchError` naming the file.
"""

from __future__ import annotations

import json
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from unograsp.scene import Intrinsics, depth_cm_to_m
from unograsp.unobench import layout
from unograsp.unobench.gt import read_gt  # noqa: F401 - the one GT reader, also offered here
from unograsp.unobench.layout import UnoBenchError
from unograsp.unobench.masks import MaskLoader
from unograsp.unobench.records import Record


def _check_size(path: Path) -> None:
    """An image that declares more pixels than an image may have is refused from its header (not decoded)."""
    from unograsp.scene import SceneFormatError, check_image_size

    try:
        check_image_size(path, str(path))
    except SceneFormatError as exc:
        raise UnoBenchError(str(exc)) from None


def read_json(path: Path) -> Any:
    """A JSON file; missing or corrupt raises :class:`UnoBenchError` naming it."""
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise UnoBenchError(f"missing file {path}") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise UnoBenchError(f"{path}: corrupt JSON ({exc})") from None
    except RecursionError:  # name_for_all.json of 50,000 nested objects
        raise UnoBenchError(f"{path}: corrupt JSON (nested too deeply)") from None
    except OSError as exc:
        raise UnoBenchError(f"{path}: cannot read ({exc.strerror or exc})") from None


def depth_from_mm(mm: np.ndarray) -> np.ndarray:
    """uint16 millimetres (the depth/ PNGs) -> float32 metres, 0 staying 0: what a bench's depth reads as."""
    return mm.astype(np.float32) / np.float32(1000.0)


class UnoBench:
    """A UnoBench folder.

    Args:
        root: the folder holding images/, annotations/, meta_data/ and the split files.

    Raises:
        UnoBenchError: root is not a folder or holds no split file.
    """

    def __init__(self, root: str | Path):
        self.root = Path(root)
        if not self.root.is_dir():
            raise UnoBenchError(f"{self.root}: not a benchmark folder")
        if not self.splits:
            raise UnoBenchError(f"{self.root}: no split files ({{split}}_GT.json / {{split}}_som.jsonl)")
        self._cache: dict[str, Any] = {}
        self._maps = MaskLoader(self.root / layout.ANNOTATIONS)

    @cached_property
    def splits(self) -> list[str]:
        """Splits with a GT or record file, train/val/test first."""
        return layout.splits_in(self.root)

    def _check_split(self, split: str) -> None:
        if split not in self.splits:
            raise UnoBenchError(f"{self.root}: no split {split!r} (have {', '.join(self.splits)})")

    def gt(self, split: str) -> list[dict[str, Any]]:
        """The GT rows of a split (spec §4), in file order."""
        self._check_split(split)
        key = f"gt:{split}"
        if key not in self._cache:
            self._cache[key] = read_gt(self.root / layout.gt_name(split))
        return self._cache[key]

    def gt_index(self, split: str) -> dict[tuple[int, int], dict[str, Any]]:
        """The GT rows of a split keyed by (image_id, query_object)."""
        return {(int(r["image_id"]), int(r["query_object"])): r for r in self.gt(split)}

    def records(self, split: str, setting: str, style: str | None = None) -> list[dict[str, Any]]:
        """VQA records of ``{split}_{setting}.jsonl`` or, with a style, ``{split}_{setting}_{style}.jsonl``.

        Args:
            setting: 'som' or 'nlp'.
            style: a reasoning style ('ratio_point', ...) or 'answer_only'.

        Returns:
            The records as stored (dicts); :meth:`examples` gives them as :class:`Record`.
        """
        self._check_split(split)
        if setting not in layout.SETTINGS:
            raise UnoBenchError(f"setting {setting!r}: expected som or nlp")
        path = self.root / layout.records_name(split, setting, style)
        key = f"rec:{path.name}"
        if key not in self._cache:
            if not path.is_file():
                raise UnoBenchError(f"missing file {path}")
            rows = []
            with path.open("rb") as fh:
                for n, raw in enumerate(fh, 1):
                    if not raw.strip():
                        continue
                    try:
                        rec = json.loads(raw.decode("utf-8"))
                    except UnicodeDecodeError:
                        raise UnoBenchError(f"{path}, line {n}: not UTF-8 text") from None
                    except (json.JSONDecodeError, RecursionError) as exc:
                        raise UnoBenchError(f"{path}, line {n}: corrupt JSON ({getattr(exc, 'msg', exc)})") from None
                    if not isinstance(rec, dict) or "conversations" not in rec:
                        raise UnoBenchError(f"{path}, line {n}: not a VQA record (no conversations)")
                    rows.append(rec)
            self._cache[key] = rows
        return self._cache[key]

    def examples(self, split: str, setting: str, style: str | None = None) -> list[Record]:
        """The records of :meth:`records` as :class:`Record` values (question without ``<image>``)."""
        path = self.root / layout.records_name(split, setting, style)
        out = []
        for n, rec in enumerate(self.records(split, setting, style), 1):
            try:
                out.append(Record.from_dict(rec))
            except (KeyError, TypeError, ValueError, IndexError, AttributeError) as exc:
                raise UnoBenchError(f"{path}, record {n}: not a VQA record ({exc!r})") from None
        return out

    def path(self, folder: str, image_id: int) -> Path:
        """The file of one image in a per-image folder ('images', 'images_som', 'annotations', 'depth')."""
        return layout.image_path(self.root, folder, image_id)

    # ------------------------------------------------------------ per image

    @cached_property
    def mapping(self) -> dict[int, tuple[str, int]]:
        """image_id -> (scene_id, view_id)."""
        path = self.root / layout.META / layout.MAPPING_FILE
        data = read_json(path)
        rows = data.get("mapping") if isinstance(data, dict) else None
        if not isinstance(rows, list):
            raise UnoBenchError(f"{path}: no mapping list")
        return {int(r["image_id"]): (str(r["scene_id"]), int(r["view_id"])) for r in rows}

    @property
    def image_ids(self) -> list[int]:
        return sorted(self.mapping)

    def image(self, image_id: int, som: bool = False) -> np.ndarray:
        """RGB uint8 H x W x 3 (the SoM-marked image with som=True)."""
        import cv2

        path = self.path(layout.IMAGES_SOM if som else layout.IMAGES, image_id)
        if not path.is_file():
            raise UnoBenchError(f"missing file {path}")
        _check_size(path)
        bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if bgr is None:
            raise UnoBenchError(f"{path}: corrupt image")
        return bgr[:, :, ::-1].copy()

    def _npz(self, image_id: int) -> Path | None:
        if image_id not in self.mapping:
            return None
        p = self.root / layout.NPZ_FOLDER / layout.npz_name(*self.mapping[image_id])
        return p if p.is_file() else None

    def instance_map(self, image_id: int) -> np.ndarray:
        """H x W int instance ids, 0 = background (annotations/, else annotations_meta/ALL_NPZ).

        Read-only (memory-mapped where the file allows it) and cached.
        """
        path = self.path(layout.ANNOTATIONS, image_id)
        arr = self._maps(int(image_id))
        if arr is not None:
            return arr
        if path.is_file() or (npz := self._npz(image_id)) is None:
            reason = self._maps.missing[int(image_id)]
            if reason.endswith("(missing)"):
                raise UnoBenchError(f"missing file {path}")
            raise UnoBenchError(f"{path}: corrupt instance map ({reason})")
        try:
            with np.load(npz) as data:
                arr = data["instances_objects"]
        except (OSError, ValueError, KeyError) as exc:
            raise UnoBenchError(f"{npz}: corrupt instance map ({exc})") from None
        if arr.ndim != 2 or not np.issubdtype(arr.dtype, np.integer):
            raise UnoBenchError(f"{npz}: expected a 2-D integer array, got {arr.dtype} {arr.shape}")
        return arr

    def depth(self, image_id: int) -> np.ndarray | None:
        """Metric depth in metres (float32, 0 = invalid), or None when the benchmark has none.

        Read from depth/ (uint16 millimetres); without that folder from the released
        annotations_meta/ALL_NPZ file (centimetres, NaN = invalid), when it is there.
        """
        import cv2

        path = self.path(layout.DEPTH, image_id)
        if not path.is_file():
            if (self.root / layout.DEPTH).is_dir():
                raise UnoBenchError(f"missing file {path}")
            npz = self._npz(int(image_id))
            if npz is None:
                return None
            try:
                with np.load(npz) as data:
                    if "depth" not in data.files:
                        return None
                    cm = data["depth"].astype(np.float32)
            except (OSError, ValueError) as exc:
                raise UnoBenchError(f"{npz}: corrupt depth ({exc})") from None
            return depth_cm_to_m(cm)
        _check_size(path)
        mm = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if mm is None or mm.dtype != np.uint16 or mm.ndim != 2:
            raise UnoBenchError(f"{path}: corrupt depth image (expected uint16 millimetres)")
        return depth_from_mm(mm)

    def observed_depth(self, image_id: int) -> np.ndarray | None:
        """The depth a reasoner sees: observed_depth/ where the bench has that folder, else :meth:`depth`."""
        if not (self.root / layout.OBSERVED_DEPTH).is_dir():
            return self.depth(image_id)
        import cv2

        path = self.path(layout.OBSERVED_DEPTH, image_id)
        if not path.is_file():
            raise UnoBenchError(f"missing file {path}")
        _check_size(path)
        mm = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if mm is None or mm.dtype != np.uint16 or mm.ndim != 2:
            raise UnoBenchError(f"{path}: corrupt depth image (expected uint16 millimetres)")
        return depth_from_mm(mm)

    def observed_instance_map(self, image_id: int) -> np.ndarray:
        """The instance map a reasoner sees: observed_annotations/ where present, else :meth:`instance_map`.

        Its ids are segments: :meth:`segments` says which objects each covers.
        """
        if not (self.root / layout.OBSERVED_ANNOTATIONS).is_dir():
            return self.instance_map(image_id)
        if "observed_maps" not in self._cache:
            self._cache["observed_maps"] = MaskLoader(self.root / layout.OBSERVED_ANNOTATIONS)
        loader = self._cache["observed_maps"]
        arr = loader(int(image_id))
        if arr is None:
            path = self.path(layout.OBSERVED_ANNOTATIONS, image_id)
            reason = loader.missing[int(image_id)]
            if reason.endswith("(missing)"):
                raise UnoBenchError(f"missing file {path}")
            raise UnoBenchError(f"{path}: corrupt instance map ({reason})")
        return arr

    @cached_property
    def perception(self) -> dict[str, Any]:
        """meta_data/perception.json (``{"perception": [names], "images": {id: {...}}}``), or {} for an ideal bench."""
        p = self.root / layout.META / layout.PERCEPTION_FILE
        return read_json(p) if p.is_file() else {}

    def segments(self, image_id: int) -> dict[int, tuple[int, ...]] | None:
        """{segment id: object ids} of an image's observed map, or None where every segment is its own object."""
        row = self.perception.get("images", {}).get(str(int(image_id)), {})
        if "segments" not in row:
            return None
        from unograsp.sim.perception import segments_from_json

        try:
            return segments_from_json(row["segments"], str(self.root / layout.META / layout.PERCEPTION_FILE))
        except ValueError as exc:
            raise UnoBenchError(str(exc)) from None

    @cached_property
    def _cameras(self) -> dict[str, Any]:
        p = self.root / layout.META / layout.CAMERAS_FILE
        return read_json(p) if p.is_file() else {}

    def camera(self, image_id: int) -> Intrinsics | None:
        """The image's intrinsics, or None when cameras.json (or its entry) is missing."""
        c = self._cameras.get(str(int(image_id)))
        try:
            return Intrinsics.from_dict(c) if c else None
        except (KeyError, TypeError, ValueError) as exc:
            raise UnoBenchError(f"{self.root / layout.META / layout.CAMERAS_FILE}: bad entry {image_id} ({exc})") from None

    @cached_property
    def _names(self) -> dict[str, Any]:
        p = self.root / layout.META / layout.NAMES_FILE
        return read_json(p) if p.is_file() else {}

    def names(self, image_id: int) -> dict[int, tuple[str, tuple[int, int]]]:
        """{obj_id: (name, (x, y))} of one image; empty when the image has no names."""
        if int(image_id) not in self.mapping:
            raise UnoBenchError(f"{self.root}: unknown image id {image_id}")
        scene, view = self.mapping[int(image_id)]
        table = self._names.get(layout.names_key(scene, view), {})
        try:
            return {int(k): (v["name"], (int(v["som_x"]), int(v["som_y"]))) for k, v in table.items()}
        except (KeyError, TypeError, ValueError) as exc:
            raise UnoBenchError(f"{self.root / layout.META / layout.NAMES_FILE}: bad entry for {scene}/{view} ({exc})") from None

    @cached_property
    def _edges(self) -> dict[tuple[str, int], list[dict]]:
        p = self.root / layout.META / layout.EDGES_FILE
        out: dict[tuple[str, int], list[dict]] = {}
        for r in (read_json(p) if p.is_file() else []):
            out.setdefault((str(r["scene_id"]), int(r["view_id"])), []).append(r)
        return out

    def edges(self, image_id: int) -> list[dict]:
        """The edge rows of one image (spec §4); ground truth, never for a reasoner."""
        return list(self._edges.get(self.mapping[int(image_id)], []))
