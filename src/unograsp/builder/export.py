"""The benchmark as a Hugging Face `datasets` dataset (Parquet, images embedded), and its loader.

Layout under ``BENCH/hf/``: one config per setting (``som``, ``nlp``: the VQA
records of ``{split}_{setting}.jsonl`` with the image bytes) and a ``gt``
config (the GT rows, kept apart so a reasoner reading records never reads the
answer), one Parquet file per split, and a README whose YAML header lets
``datasets.load_dataset(BENCH/hf, "som")`` find them.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from unograsp.errors import UsageError, require
from unograsp.unobench import UnoBench, layout

CONFIGS = ("som", "nlp", "gt")


def _features(datasets, config: str):
    f, seq = datasets.Features, datasets.Sequence
    i64, s = datasets.Value("int64"), datasets.Value("string")
    if config == "gt":
        return f({"image_id": i64, "scene_id": s, "view_id": i64, "query_object": i64,
                  "occlusion_paths": seq(seq(i64)), "top_objects": seq(i64), "depends_on": seq(i64),
                  "k_min": i64, "k_max": i64, "num_paths": i64, "new_difficulty": s})
    return f({"image": datasets.Image(), "image_path": s, "image_id": i64, "query_object": i64,
              "conversations": [{"from": s, "value": s}]})


def _columns(bench: UnoBench, config: str, split: str, keys: list[str]) -> dict[str, list] | None:
    if config == "gt":
        if not (bench.root / layout.gt_name(split)).is_file():
            return None
        rows = bench.gt(split)
        # The released small-test GT has no scene_id (nor view_id): a missing field is exported as null.
        return {k: [r.get(k) for r in rows] for k in keys}
    if not (bench.root / layout.records_name(split, config)).is_file():
        return None
    recs = bench.records(split, config)
    cache: dict[str, bytes] = {}
    images = []
    from unograsp.runs import inside

    for n, r in enumerate(recs, 1):
        rel = r["image"][0]
        if rel not in cache:
            # its bytes enter the exported dataset: a file outside the bench is refused, naming its record
            f = inside(bench.root, rel, f"HF export: {layout.records_name(split, config)}, record {n}: image")
            if not f.is_file():
                raise UsageError(f"HF export: missing image {f} (built with --no-images?)")
            cache[rel] = f.read_bytes()
        images.append({"bytes": cache[rel], "path": rel})
    return {"image": images, "image_path": [r["image"][0] for r in recs],
            "image_id": [r["image_id"] for r in recs], "query_object": [r["query_object"] for r in recs],
            "conversations": [r["conversations"] for r in recs]}


def export(bench: str | Path, out: str | Path | None = None) -> Path:
    """Write the Parquet copy of a built benchmark; returns its folder.

    Raises:
        MissingExtraError: `datasets` is not installed.
        UsageError: the benchmark lacks an image its records name.
    """
    datasets = require("datasets", "datasets")
    datasets.disable_progress_bars()  # the build shows its own progress

    bench = UnoBench(bench)
    out = Path(out) if out is not None else bench.root / "hf"
    card = ["---", "configs:"]
    for config in CONFIGS:
        parts = []
        keys = list(_features(datasets, config))
        for split in layout.SPLITS:
            cols = _columns(bench, config, split, keys)
            if cols is None:
                continue
            (out / config).mkdir(parents=True, exist_ok=True)
            ds = datasets.Dataset.from_dict(cols, features=_features(datasets, config))
            ds.to_parquet(str(out / config / f"{split}.parquet"))
            parts.append(f"  - split: {split}\n    path: {config}/{split}.parquet")
        if parts:
            card += [f"- config_name: {config}", "  data_files:", *parts]
    card += ["---", "", "UNOBench built by unograsp (`unograsp build --hf-export`).", ""]
    from unograsp.runs import write_text_atomic

    write_text_atomic(out / "README.md", "\n".join(card))
    return out


def load(path: str | Path, config: str = "som", cache_dir: str | None = None):
    """The exported dataset as a `datasets.DatasetDict` keyed by split.

    Args:
        path: the ``hf/`` folder written by :func:`export` (or the benchmark holding it).
        config: 'som', 'nlp' or 'gt'.
    """
    datasets = require("datasets", "datasets")
    path = Path(path)
    if (path / "hf" / "README.md").is_file():
        path = path / "hf"
    if config not in CONFIGS:
        raise UsageError(f"config {config!r}: expected one of {', '.join(CONFIGS)}")
    files = {p.stem: str(p) for p in sorted((path / config).glob("*.parquet"))}
    if not files:
        raise UsageError(f"{path}: no exported {config} Parquet files")
    return datasets.load_dataset("parquet", data_files=files, features=_features(datasets, config),
                                 cache_dir=cache_dir)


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
