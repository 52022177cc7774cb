"""The benchmark as a Hugging Face `datasets` dataset (Parquet, images embedded), and its loader.

``unograsp build --hf-export`` (or :func:`export`) writes
``BENCH/hf/{bench name}-{content hash}/``: the name is unique per content
because ``datasets.load_dataset(folder, config)`` keys its cache on the
folder's name and the config, so two exports sharing a name would load the
first one's rows for the second. Inside:

- ``som/`` and ``nlp/``: the VQA records of ``{split}_{setting}.jsonl``, one
  row each, with the image, the depth (16-bit PNG in millimetres, as in
  ``depth/``), the instance map (16-bit PNG of ids) and the intrinsics: what
  a reasoner may read (spec §4);
- ``gt/``: the GT rows, kept apart so a reasoner reading records never reads
  the answer;
- ``amodal/``: per image its object ids and amodal masks (1-bit PNGs), read
  from the scene folders the bench was built from (left out when they are
  not there), also kept apart: they are ground truth;
- ``README.md``: the dataset card (sizes per split and config, the exact
  ``load_dataset`` call, the licence line) whose YAML names only the splits
  that have rows (an empty split listed there makes ``load_dataset`` fail).

The card is written by :mod:`unograsp.builder.card`.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

from unograsp.errors import UsageError, require
from unograsp.unobench import UnoBench, layout

CONFIGS = ("som", "nlp", "gt", "amodal")
_SPLIT_FILES = ("GT.json", "som.jsonl", "nlp.jsonl")


def _features(datasets, config: str):
    f, seq = datasets.Features, datasets.Sequence
    i64, s, f64 = datasets.Value("int64"), datasets.Value("string"), datasets.Value("float64")
    if config == "gt":
        return f({"image_id": i64, "scene_id": s, "view_id": i64, "query_object": i64,
                  "occlusion_paths": seq(seq(i64)), "top_objects": seq(i64), "depends_on": seq(i64),
                  "k_min": i64, "k_max": i64, "num_paths": i64, "new_difficulty": s})
    if config == "amodal":
        return f({"image_id": i64, "scene_id": s, "view_id": i64, "object_ids": seq(i64),
                  "amodal_masks": seq(datasets.Image())})
    return f({"image": datasets.Image(), "image_path": s, "image_id": i64, "query_object": i64,
              "conversations": [{"from": s, "value": s}],
              "depth_mm": datasets.Image(), "instance_map": datasets.Image(),
              "intrinsics": {"fx": f64, "fy": f64, "cx": f64, "cy": f64, "width": i64, "height": i64}})


def _png(array) -> bytes:
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(array).save(buf, format="PNG")
    return buf.getvalue()


class _ViewColumns:
    """The per-image columns of som/nlp rows (depth, instance map, intrinsics), encoded once per image."""

    def __init__(self, bench: UnoBench) -> None:
        self.bench = bench
        self.cache: dict[int, tuple] = {}

    def __call__(self, image_id: int) -> tuple:
        if image_id not in self.cache:
            self.cache[image_id] = (self._depth(image_id), self._instances(image_id), self._camera(image_id))
        return self.cache[image_id]

    def _depth(self, image_id: int) -> dict | None:
        import numpy as np

        path = self.bench.path(layout.DEPTH, image_id)
        if path.is_file():  # the bench's own 16-bit millimetre PNG, byte for byte
            return {"bytes": path.read_bytes(), "path": None}
        metres = self.bench.depth(image_id)  # the released data's npz fallback, or None
        if metres is None:
            return None
        mm = np.clip(np.rint(np.nan_to_num(metres) * 1000.0), 0, 65535).astype(np.uint16)
        return {"bytes": _png(mm), "path": None}

    def _instances(self, image_id: int) -> dict:
        import numpy as np

        ids = np.asarray(self.bench.instance_map(image_id))
        if ids.size and (ids.min() < 0 or ids.max() > 65535):
            raise UsageError(f"HF export: instance map of image {image_id} has ids outside 0..65535")
        return {"bytes": _png(ids.astype(np.uint16)), "path": None}

    def _camera(self, image_id: int) -> dict | None:
        cam = self.bench.camera(image_id)
        return None if cam is None else cam.to_dict()


def _record_columns(bench: UnoBench, config: str, split: str, views: _ViewColumns) -> dict[str, list] | None:
    if not (bench.root / layout.records_name(split, config)).is_file():
        return None
    from unograsp.runs import inside

    recs = bench.records(split, config)
    cache: dict[str, bytes] = {}
    images, depth, maps, cams = [], [], [], []
    for n, r in enumerate(recs, 1):
        rel = r["image"][0]
        if rel not in cache:
            # its bytes enter the exported dataset: a file outside the bench is refused, naming its record
            f = inside(bench.root, rel, f"HF export: {layout.records_name(split, config)}, record {n}: image")
            if not f.is_file():
                raise UsageError(f"HF export: missing image {f} (built with --no-images?)")
            cache[rel] = f.read_bytes()
        images.append({"bytes": cache[rel], "path": rel})
        d, m, c = views(int(r["image_id"]))
        depth.append(d)
        maps.append(m)
        cams.append(c)
    return {"image": images, "image_path": [r["image"][0] for r in recs],
            "image_id": [r["image_id"] for r in recs], "query_object": [r["query_object"] for r in recs],
            "conversations": [r["conversations"] for r in recs],
            "depth_mm": depth, "instance_map": maps, "intrinsics": cams}


def _gt_columns(bench: UnoBench, split: str, keys: list[str]) -> dict[str, list] | None:
    if not (bench.root / layout.gt_name(split)).is_file():
        return None
    rows = bench.gt(split)
    # The released small-test GT has no scene_id (nor view_id): a missing field is exported as null.
    return {k: [r.get(k) for r in rows] for k in keys}


def source_scenes(bench: UnoBench) -> Path | None:
    """The native scene folder the bench was built from (its build_config.json), when it is still there."""
    import json

    cfg_file = bench.root / "build_config.json"
    try:
        cfg = json.loads(cfg_file.read_text())["config"]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    scenes = cfg.get("scenes") if isinstance(cfg, dict) else None
    if cfg.get("source") != "native" or not isinstance(scenes, str) or not Path(scenes).is_dir():
        return None
    return Path(scenes)


def _scene_folders(scenes: Path) -> dict[str, Path]:
    """Scene id -> its folder under ``scenes`` (a folder's name need not be its scene id)."""
    import json

    from unograsp.scene import iter_scene_dirs

    out = {}
    for d in iter_scene_dirs(scenes):
        try:
            scene_id = json.loads((d / "scene.json").read_text())["scene_id"]
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise UsageError(f"HF export: amodal masks: {d / 'scene.json'}: unreadable ({exc})") from None
        out[str(scene_id)] = d
    return out


def _amodal_columns(bench: UnoBench, split: str, scenes: Path) -> dict[str, list] | None:
    if not (bench.root / layout.gt_name(split)).is_file():
        return None
    from unograsp.scene import SceneFormatError, load_scene

    folders = _scene_folders(scenes)
    ids = sorted({int(r["image_id"]) for r in bench.gt(split)})
    cols: dict[str, list] = {"image_id": [], "scene_id": [], "view_id": [], "object_ids": [], "amodal_masks": []}
    loaded: dict[str, Any] = {}
    for iid in ids:
        if iid not in bench.mapping:
            raise UsageError(f"HF export: image {iid} of {layout.gt_name(split)} is not in the id mapping")
        scene_id, view_id = bench.mapping[iid]
        if scene_id not in loaded:
            folder = folders.get(scene_id)
            if folder is None:
                raise UsageError(f"HF export: no scene {scene_id!r} (image {iid}) under {scenes}")
            try:
                loaded[scene_id] = load_scene(folder, with_rgb=False)
            except SceneFormatError as exc:
                raise UsageError(f"HF export: amodal masks: {exc}") from None
        view = next((v for v in loaded[scene_id].views if v.view_id == view_id), None)
        if view is None:
            raise UsageError(f"HF export: {scenes / scene_id} has no view {view_id} (image {iid})")
        objs = sorted(view.objects)
        cols["image_id"].append(iid)
        cols["scene_id"].append(scene_id)
        cols["view_id"].append(view_id)
        cols["object_ids"].append(objs)
        cols["amodal_masks"].append([{"bytes": _png(view.objects[k].amodal_mask(view.shape)), "path": None}
                                     for k in objs])
    return cols


def content_digest(bench: UnoBench, scenes: Path | None) -> str:
    """A SHA-256 over every file the export reads (names and bytes), so another content gets another name."""
    import hashlib

    from unograsp.runs import file_digest

    root = bench.root
    files = [p for p in sorted(root.iterdir()) if p.is_file() and p.name.endswith(_SPLIT_FILES)]
    for folder in (*layout.IMAGE_FOLDERS, layout.META):
        if (root / folder).is_dir():
            files += sorted(p for p in (root / folder).iterdir() if p.is_file())
    h = hashlib.sha256()
    for p in files:
        h.update(f"{p.relative_to(root).as_posix()}\0{file_digest(p)}\n".encode("utf-8", "surrogateescape"))
    if scenes is not None:  # the amodal masks come from the scenes' npz files
        folders = _scene_folders(scenes)
        for scene_id, view_id in sorted(set(bench.mapping.values())):
            npz = folders[scene_id] / f"view_{view_id}_objects.npz" if scene_id in folders else None
            if npz is not None and npz.is_file():
                h.update(f"scenes/{scene_id}/{npz.name}\0{file_digest(npz)}\n".encode())
    return h.hexdigest()


def export_name(bench: UnoBench, digest: str) -> str:
    """``{bench folder name}-{first 10 hex digits of the content hash}``, safe as a folder and dataset name."""
    import re

    slug = re.sub(r"[^A-Za-z0-9_.-]+", "-", bench.root.resolve().name).strip("-.") or "unobench"
    return f"{slug}-{digest[:10]}"


def export(bench: str | Path, out: str | Path | None = None) -> Path:
    """Write the Parquet copy of a built benchmark; returns its folder.

    Args:
        bench: the benchmark folder.
        out: the export folder (default ``BENCH/hf/{name}-{hash}``, see :func:`export_name`).

    Raises:
        MissingExtraError: `datasets` is not installed.
        UsageError: the benchmark lacks an image its records name, or a file is damaged.
    """
    datasets = require("datasets", "datasets")
    datasets.disable_progress_bars()  # the build shows its own progress
    from unograsp.builder.card import card_text
    from unograsp.runs import write_bytes_atomic, write_text_atomic

    bench = UnoBench(bench)
    scenes = source_scenes(bench)
    name = export_name(bench, content_digest(bench, scenes))
    out = Path(out) if out is not None else bench.root / "hf" / name
    views = _ViewColumns(bench)
    sizes: dict[str, dict[str, int]] = {}
    for config in CONFIGS:
        if config == "amodal" and scenes is None:
            continue
        features = _features(datasets, config)
        for split in layout.SPLITS:
            if config == "gt":
                cols = _gt_columns(bench, split, list(features))
            elif config == "amodal":
                cols = _amodal_columns(bench, split, scenes)
            else:
                cols = _record_columns(bench, config, split, views)
            if not cols or not cols["image_id"]:  # no file, or no rows: no Parquet, nothing in the card
                continue
            buf = io.BytesIO()
            (out / config).mkdir(parents=True, exist_ok=True)
            datasets.Dataset.from_dict(cols, features=features).to_parquet(buf)
            write_bytes_atomic(out / config / f"{split}.parquet", buf.getvalue())
            sizes.setdefault(config, {})[split] = len(cols["image_id"])
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / "README.md", card_text(name, out, sizes, scenes))
    return out


def find_export(path: str | Path) -> Path:
    """The export folder: ``path`` itself when it holds a card, else the one export under ``path/hf/``."""
    path = Path(path)
    if (path / "README.md").is_file() and any((path / c).is_dir() for c in CONFIGS):
        return path
    found = sorted(p.parent for p in (path / "hf").glob("*/README.md"))
    if len(found) != 1:
        what = "no export" if not found else f"{len(found)} exports ({', '.join(p.name for p in found)})"
        raise UsageError(f"{path}: {what} under hf/; pass the export folder itself")
    return found[0]


def load(path: str | Path, config: str = "som", cache_dir: str | None = None):
    """The exported dataset as a `datasets.DatasetDict` keyed by split (only the splits with rows).

    Args:
        path: the export folder written by :func:`export`, or the benchmark holding one under ``hf/``.
        config: 'som', 'nlp', 'gt' or 'amodal'.
        cache_dir: the `datasets` cache folder (default: its own).
    """
    datasets = require("datasets", "datasets")
    if config not in CONFIGS:
        raise UsageError(f"config {config!r}: expected one of {', '.join(CONFIGS)}")
    folder = find_export(path)
    if not any((folder / config).glob("*.parquet")):
        raise UsageError(f"{folder}: no exported {config} Parquet files")
    return datasets.load_dataset(str(folder), config, cache_dir=cache_dir)


def to_records(rows, setting: str | None = None) -> list[dict[str, Any]]:
    """Rows of a loaded som/nlp split -> the VQA records exactly as in the jsonl files (their key order too).

    ``setting`` picks the key order; by default it follows each image's folder (``images_som/`` is SoM).
    """
    from unograsp.unobench.records import KEY_ORDER

    out = []
    for r in rows.select_columns(["image_path", "image_id", "query_object", "conversations"]):
        d = {"image": [r["image_path"]], "image_id": r["image_id"], "query_object": r["query_object"],
             "conversations": [{"from": c["from"], "value": c["value"]} for c in r["conversations"]]}
        s = setting or ("som" if r["image_path"].startswith(layout.IMAGES_SOM + "/") else "nlp")
        out.append({k: d[k] for k in KEY_ORDER[s]})
    return out
