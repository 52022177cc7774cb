"""Check a built benchmark against the core on the scenes it was built from, and print its distribution.

Usage:
    python scripts/check_bench.py BENCH SCENES

For every GT row: equal to the core's target query on the view's graph. For
every train/val SoM and NLP record: the target text parses back (official and
strict) to the row's tops and paths. For every image: unique names, true
spatial words, label points on their objects. Then the k_min, path-count and
per-view-kind distributions. Prints "problems: none" when everything holds.
"""

from __future__ import annotations

import json
import sys
from collections import Counter
from pathlib import Path


def _views(bench: Path, scenes: str) -> dict:
    from unograsp.scene import iter_scene_dirs, load_scene

    views = {(v.scene_id, v.view_id): v for d in iter_scene_dirs(scenes) for v in load_scene(d, with_rgb=False).views}
    mapping = json.loads((bench / "meta_data/image_id_scene_view_id_mapping.json").read_text())["mapping"]
    return {m["image_id"]: views[(m["scene_id"], m["view_id"])] for m in mapping}


def _check_records(bench: Path, split: str, rows: dict, by_id: dict, bad: Counter) -> None:
    from unograsp.traces import parse_nlp, parse_som

    for setting in ("som", "nlp"):
        for line in (bench / f"{split}_{setting}.jsonl").read_text().splitlines():
            rec = json.loads(line)
            row = rows[(rec["image_id"], rec["query_object"])]
            text = rec["conversations"][2]["value"]
            for protocol in ("official", "strict"):
                if setting == "som":
                    out = parse_som(text, row["query_object"], protocol=protocol)
                else:
                    out = parse_nlp(text, row["query_object"], by_id[rec["image_id"]].instance_map, protocol=protocol)
                if sorted(out.answer) != row["top_objects"] or sorted(out.paths) != sorted(row["occlusion_paths"]):
                    bad[f"parse_{setting}_{protocol}"] += 1


def _check_names(bench: Path, by_id: dict, bad: Counter) -> None:
    from unograsp.builder import naming

    table = json.loads((bench / "meta_data/name_for_all.json").read_text())
    for view in by_id.values():
        entry = table[f"{view.scene_id}/{view.view_id}_rgb.png"]
        names = {int(k): e["name"] for k, e in entry.items()}
        points = {int(k): (e["som_x"], e["som_y"]) for k, e in entry.items()}
        bad["names_not_unique"] += len(set(names.values())) != len(names)
        words = {i: (o.category, o.colour, o.shape) for i, o in view.objects.items()}
        bad["spatial_word_false"] += not naming.spatial_words_hold(names, words, points)
        bad["point_off_object"] += any(view.instance_map[y, x] != i for i, (x, y) in points.items())


def main(bench_dir: str, scenes: str) -> int:
    from unograsp.obstruction import compute_graph
    from unograsp.query import target_query

    bench = Path(bench_dir)
    by_id = _views(bench, scenes)
    bad: Counter = Counter()
    k_min, n_paths, per_kind = Counter(), Counter(), Counter()
    graphs: dict = {}
    for split in ("train", "val", "test"):
        gt = json.loads((bench / f"{split}_GT.json").read_text())
        for r in gt:
            view = by_id[r["image_id"]]
            graph = graphs.setdefault(r["image_id"], compute_graph(view, 0.01))
            core = target_query(graph, r["query_object"]).to_gt_row(r["image_id"], view.scene_id, view.view_id)
            bad["gt_differs_from_core"] += r != core
            k_min[r["k_min"]] += 1
            n_paths[min(r["num_paths"], 5)] += 1
            per_kind[(view.view_id, r["new_difficulty"])] += 1
        if split != "test":  # test records carry no answer to parse
            _check_records(bench, split, {(r["image_id"], r["query_object"]): r for r in gt}, by_id, bad)
    _check_names(bench, by_id, bad)
    problems = {k: v for k, v in bad.items() if v}
    print(f"checked {sum(k_min.values())} GT rows, {len(by_id)} images; problems: {problems or 'none'}")
    print("k_min:", dict(sorted(k_min.items())), " num_paths (5 = 5 or more):", dict(sorted(n_paths.items())))
    print("queries per (view id, level):", dict(sorted(per_kind.items())))
    objects = [len(v.object_ids) for v in by_id.values()]
    print(f"objects per kept view: mean {sum(objects) / len(objects):.1f}, min {min(objects)}, max {max(objects)}")
    return 1 if problems else 0


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    sys.exit(main(sys.argv[1], sys.argv[2]))
