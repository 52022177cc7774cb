"""A tiny offline set-up for smoke runs of the training recipes on a CPU.

``python -m unograsp.train.smoke DIR`` writes a tiny Qwen2.5-VL
(:mod:`unograsp.train.tiny_qwen`) to ``DIR/tiny_qwen`` and a three-image
benchmark in the spec §4 layout to ``DIR/bench`` (two train images, one val
image, SoM and NLP records with reasoning traces, GT rows and instance maps),
then prints the ``unograsp train`` commands that run on them. The tests use
the same bench, so what the docs tell a newcomer to run is what CI runs.
"""

from __future__ import annotations

import argparse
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


def write_tiny_bench(root: str | Path) -> Path:
    """Images, SoM images, instance maps, GT and VQA JSONL of :data:`SCENES` (spec §4 layout).

    Written through the benchmark's own writer, record type and GT rows, so the
    tiny bench has exactly the layout `unograsp build` writes.
    """
    from unograsp import traces
    from unograsp.query import target_query
    from unograsp.scene import encode_png
    from unograsp.unobench import layout
    from unograsp.unobench.records import Record
    from unograsp.unobench.writer import BenchWriter, encode_instance_map

    writer = BenchWriter(root, all_folders=False)
    records: dict[str, dict[str, list]] = {}
    gts: dict[str, list] = {}
    rng = np.random.default_rng(0)
    for image_id, split, boxes, queries in SCENES:
        imap = np.zeros((H, W), np.int32)
        for oid, (x0, y0, x1, y1) in boxes.items():
            imap[y0:y1, x0:x1] = oid
        rgb = (rng.integers(0, 255, (H, W, 3))).astype(np.uint8)
        png = encode_png(rgb)
        writer.image_file(layout.IMAGES, image_id, png)
        writer.image_file(layout.IMAGES_SOM, image_id, png)
        writer.image_file(layout.ANNOTATIONS, image_id, encode_instance_map(imap))
        names = {oid: (NAMES[oid], _centre(box)) for oid, box in boxes.items()}
        for k, (target, paths) in enumerate(queries):
            # The graph the paths (top first) walk down; the query then gives paths, tops and difficulty.
            obstructed_by: dict[int, set[int]] = {}
            for p in paths:
                for upper, lower in zip(p, p[1:]):
                    obstructed_by.setdefault(lower, set()).add(upper)
            q = target_query(obstructed_by, target)
            gts.setdefault(split, []).append(q.to_gt_row(image_id, f"scene{image_id}", 0))
            for setting, system, target_text, gpt in (
                ("som", traces.som_system_prompt("none"), f"object {target}", traces.write_som(q.paths)),
                ("nlp", traces.NLP_SYSTEM_PROMPT, NAMES[target], traces.write_nlp(q.paths, None, names)),
            ):
                rec = Record(layout.image_file(layout.record_folder(setting), image_id), image_id, target, system,
                             traces.question(target_text, k), gpt)
                records.setdefault(split, {}).setdefault(setting, []).append(rec.to_dict(setting))
    for split, by_setting in records.items():
        for setting, recs in by_setting.items():
            writer.records(layout.records_name(split, setting), recs)
        writer.gt(split, gts[split])
    return writer.root


def commands(model: Path, bench: Path, out: Path) -> list[str]:
    """The smoke-run command lines of the tiny set-up."""
    common = f"--model_name_or_path {model} --bench {bench}"
    return [f"unograsp train sft --config sft_tiny.yaml {common} --output_dir {out / 'sft'}",
            f"unograsp train grpo --config grpo_tiny.yaml {common} --output_dir {out / 'grpo'}"]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m unograsp.train.smoke", description=__doc__.splitlines()[0])
    parser.add_argument("out", help="folder to write tiny_qwen/ and bench/ into")
    args = parser.parse_args(argv)
    from unograsp.errors import UsageError
    from unograsp.train.tiny_qwen import build_tiny_qwen

    out = Path(args.out)
    try:
        model = build_tiny_qwen(out / "tiny_qwen")
        bench = write_tiny_bench(out / "bench")
    except UsageError as exc:  # a missing extra (torch, transformers) or a bad folder: one line, exit 2
        sys.stderr.write(f"{parser.prog}: error: {exc}\n")
        return 2
    print("\n".join(commands(model, bench, out / "runs")))
    return 0


if __name__ == "__main__":
    sys.exit(main())
