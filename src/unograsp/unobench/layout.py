"""Names of everything in a released UNOBench folder (spec §4), formatted here and nowhere else.

A benchmark folder holds per-image files ``FOLDER/image_{id:06d}.EXT`` in
:data:`IMAGE_FOLDERS`, per-split files ``{split}_GT.json`` and
``{split}_{setting}[_{style}].jsonl``, and ``meta_data/``. Every module that
names one of these files asks this module, so the layout has one definition.
"""

from __future__ import annotations

import re
from pathlib import Path

from unograsp.errors import UsageError

SPLITS = ("train", "val", "test")
SETTINGS = ("som", "nlp")
ANSWER_ONLY = "answer_only"

IMAGES, IMAGES_SOM, ANNOTATIONS, DEPTH, META = "images", "images_som", "annotations", "depth", "meta_data"
#: Per-image folder -> file extension.
IMAGE_FOLDERS = {IMAGES: "png", IMAGES_SOM: "png", ANNOTATIONS: "npy", DEPTH: "png"}
#: What a modelled camera and segmenter observed (a bench built from scenes generated with
#: ``--sensor``/``--segmenter``, or degraded by benchmarks/bench_robustness.py): the reasoner's
#: depth and instance map where present; annotations/ and depth/ stay the ideal ones, for labels.
OBSERVED_ANNOTATIONS, OBSERVED_DEPTH = "observed_annotations", "observed_depth"
OBSERVED_FOLDERS = {OBSERVED_ANNOTATIONS: "npy", OBSERVED_DEPTH: "png"}
#: meta_data/ files.
PERCEPTION_FILE = "perception.json"  # per image: the perception's name and a non-identity segment mapping
MAPPING_FILE = "image_id_scene_view_id_mapping.json"
NAMES_FILE = "name_for_all.json"
EDGES_FILE = "obs_information.json"
CAMERAS_FILE = "cameras.json"
SPLITS_FILE = "splits.json"
#: The released MetaGraspNet fallback for instance maps and depth.
NPZ_FOLDER = "annotations_meta/ALL_NPZ"



class UnoBenchError(UsageError):
    """A benchmark file is missing or corrupt."""


# A split file's name: GT, the plain record files and the per-style ones.
_SPLIT_FILE = re.compile(r"^(\w+?)_(?:GT\.json|som\.jsonl|nlp\.jsonl)$")
_ORDER = {s: k for k, s in enumerate(SPLITS)}


def image_stem(image_id: int) -> str:
    """'image_000123'."""
    return f"image_{int(image_id):06d}"


def image_file(folder: str, image_id: int) -> str:
    """The path of one per-image file relative to the benchmark root: 'images_som/image_000123.png'."""
    ext = IMAGE_FOLDERS[folder] if folder in IMAGE_FOLDERS else OBSERVED_FOLDERS[folder]
    return f"{folder}/{image_stem(image_id)}.{ext}"


def image_path(root: str | Path, folder: str, image_id: int) -> Path:
    """``root / image_file(folder, image_id)``."""
    return Path(root) / image_file(folder, image_id)


def record_folder(setting: str) -> str:
    """The image folder a setting's records point at: SoM records show the marked image."""
    return IMAGES_SOM if setting == "som" else IMAGES


def gt_name(split: str) -> str:
    """'test_GT.json'."""
    return f"{split}_GT.json"


def records_name(split: str, setting: str, style: str | None = None) -> str:
    """'test_som.jsonl', or with a style (a reasoning style or 'answer_only') 'test_som_ratio_point.jsonl'."""
    return f"{split}_{setting}.jsonl" if style is None else f"{split}_{setting}_{style}.jsonl"


def record_names(split: str, styles: tuple[str, ...]) -> list[str]:
    """Every VQA file of one split the builder writes, in writing order."""
    return ([records_name(split, "som")] + [records_name(split, "som", s) for s in styles]
            + [records_name(split, "som", ANSWER_ONLY), records_name(split, "nlp"),
               records_name(split, "nlp", ANSWER_ONLY)])


def npz_name(scene_id: str, view_id: int) -> str:
    """The released per-view npz: 'scene12_view3.npz'."""
    scene = scene_id if scene_id.startswith("scene") else f"scene{scene_id}"
    return f"{scene}_view{int(view_id)}.npz"


def names_key(scene_id: str, view_id: int) -> str:
    """The key of one view in name_for_all.json: '12/3_rgb.png'."""
    return f"{scene_id}/{int(view_id)}_rgb.png"


def splits_in(root: str | Path) -> list[str]:
    """Splits with a GT or plain record file in ``root``, train/val/test first."""
    found = {m.group(1) for p in Path(root).iterdir() if (m := _SPLIT_FILE.match(p.name))}
    return sorted(found, key=lambda s: (_ORDER.get(s, len(SPLITS)), s))
