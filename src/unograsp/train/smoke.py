"""A tiny offline set-up for smoke runs of the training recipes on a CPU.

``python -m unograsp.train.smoke DIR`` writes a tiny Qwen2.5-VL
(:mod:`unograsp.testing.tiny_qwen`) to ``DIR/tiny_qwen`` and a three-image
benchmark in the spec §4 layout to ``DIR/bench`` (two train images, one val
image, SoM and NLP records with reasoning traces, GT rows and instance maps),
then prints the ``unograsp train`` commands that run on them. The tests use
the same bench, so what the docs tell a newcomer to run is what CI runs.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

H, W = 84, 112  # small images: a handful of vision tokens after the 28-pixel resize
# (image_id, split, {object: (x0, y0, x1, y1) visible rectangle}, queries as (target, paths top first))
SCENES = [
    (1, "train", {1: (10, 10, 50, 40), 2: (40, 30, 90, 70), 3: (90, 5, 110, 25)},
     [(2, [[1, 2]]), (3, [[3]])]),
    (2, "train", {1: (5, 5, 40, 40), 2: (60, 5, 100, 40), 3: (20, 35, 80, 80)},
     [(3, [[1, 3], [2, 3]]), (1, [[1]])]),
    (3, "val", {1: (10, 10, 50, 40), 2: (40, 30, 90, 70), 3: (90, 5, 110, 25)},
     [(2, [[1, 2]]), (3, [[3]])]),
]
NAMES = {1: "red box", 2: "blue can", 3: "green bowl"}


def _centre(box):
    x0, y0, x1, y1 = box
    return ((x0 + x1) // 2, (y0 + y1) // 2)


def _difficulty(paths):
    k_min = min(len(p) - 1 for p in paths)
    return "No-Occ" if k_min == 0 else ("Easy" if len(paths) == 1 else "Medium")


def write_tiny_bench(root: str | Path) -> Path:
    """Images, SoM images, instance maps, GT and VQA JSONL of :data:`SCENES` (spec §4 layout)."""
    from PIL import Image

    from unograsp import traces

    root = Path(root)
    for sub in ("images", "images_som", "annotations"):
        (root / sub).mkdir(parents=True, exist_ok=True)
    records: dict[str, dict[str, list]] = {}
    gts: dict[str, list] = {}
    rng = np.random.default_rng(0)
    for image_id, split, boxes, queries in SCENES:
        imap = np.zeros((H, W), np.int32)
        for oid, (x0, y0, x1, y1) in boxes.items():
            imap[y0:y1, x0:x1] = oid
        rgb = (rng.integers(0, 255, (H, W, 3))).astype(np.uint8)
        name = f"image_{image_id:06d}.png"
        Image.fromarray(rgb).save(root / "images" / name)
        Image.fromarray(rgb).save(root / "images_som" / name)
        np.save(root / "annotations" / f"image_{image_id:06d}.npy", imap)
        names = {oid: (NAMES[oid], _centre(box)) for oid, box in boxes.items()}
        for k, (target, paths) in enumerate(queries):
            tops = sorted({p[0] for p in paths})
            gts.setdefault(split, []).append({
                "image_id": image_id, "scene_id": f"scene{image_id}", "view_id": 0, "query_object": target,
                "occlusion_paths": paths, "top_objects": tops,
                "depends_on": sorted({p[-2] for p in paths if len(p) > 1}),
                "k_min": min(len(p) - 1 for p in paths), "k_max": max(len(p) - 1 for p in paths),
                "num_paths": len(paths), "new_difficulty": _difficulty(paths)})
            for setting, system, target_text, gpt, image in (
                ("som", traces.som_system_prompt("none"), f"object {target}", traces.write_som(paths),
                 f"images_som/{name}"),
                ("nlp", traces.NLP_SYSTEM_PROMPT, NAMES[target], traces.write_nlp(paths, None, names),
                 f"images/{name}"),
            ):
                conv = [{"from": "system", "value": system},
                        {"from": "human", "value": traces.human_turn(target_text, k)},
                        {"from": "gpt", "value": gpt}]
                rec = {"image": [image], "image_id": image_id, "query_object": target, "conversations": conv}
                records.setdefault(split, {}).setdefault(setting, []).append(rec)
    for split, by_setting in records.items():
        for setting, recs in by_setting.items():
            (root / f"{split}_{setting}.jsonl").write_text("".join(json.dumps(r) + "\n" for r in recs))
        (root / f"{split}_GT.json").write_text(json.dumps(gts[split]))
    return root


def commands(model: Path, bench: Path, out: Path) -> list[str]:
    """The smoke-run command lines of the tiny set-up."""
    common = f"--model_name_or_path {model} --bench {bench}"
    return [f"unograsp train sft --config sft_tiny.yaml {common} --output_dir {out / 'sft'}",
            f"unograsp train grpo --config grpo_tiny.yaml {common} --output_dir {out / 'grpo'}"]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m unograsp.train.smoke", description=__doc__.splitlines()[0])
    parser.add_argument("out", help="folder to write tiny_qwen/ and bench/ into")
    args = parser.parse_args(argv)
    from unograsp.testing.tiny_qwen import build_tiny_qwen

    out = Path(args.out)
    model = build_tiny_qwen(out / "tiny_qwen")
    bench = write_tiny_bench(out / "bench")
    print("\n".join(commands(model, bench, out / "runs")))
    return 0


if __name__ == "__main__":
    sys.exit(main())
