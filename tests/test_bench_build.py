"""`unograsp build` on drawn scenes: the layout agrees with the core, parses back, adds up, reads back."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from unograsp.bench import naming
from unograsp.bench.build import BuildConfig, build
from unograsp.obstruction import compute_graph
from unograsp.query import DIFFICULTIES, target_query
from unograsp.scene import load_scene, save_scene
from unograsp.traces import MAX_THINK_CHARS, STYLES, parse_nlp, parse_som

SPLITS = ("train", "val", "test")


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """Ten drawn scenes of two views each, built with the default filters."""
    from unograsp.testing.drawn import random_scene

    root = tmp_path_factory.mktemp("bench")
    for seed in range(10):
        save_scene(random_scene(seed, n_objects=(4, 10), shape_hw=(240, 320), n_views=2),
                   root / "scenes" / f"drawn_{seed:02d}")
    done = build(BuildConfig(scenes=str(root / "scenes"), out=str(root / "bench"), seed=3))
    scenes = {p.name: load_scene(p) for p in sorted((root / "scenes").iterdir())}
    return root / "bench", scenes, done


def _jsonl(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()]


def _views(bench: Path, scenes) -> dict[int, object]:
    mapping = json.loads((bench / "meta_data/image_id_scene_view_id_mapping.json").read_text())["mapping"]
    by_key = {(v.scene_id, v.view_id): v for s in scenes.values() for v in s.views}
    return {m["image_id"]: by_key[(m["scene_id"], m["view_id"])] for m in mapping}


def _gpt(rec: dict) -> str:
    return next(c["value"] for c in rec["conversations"] if c["from"] == "gpt")


def test_gt_rows_agree_with_the_core(built):
    bench, scenes, _ = built
    views = _views(bench, scenes)
    n = 0
    for split in SPLITS:
        for row in json.loads((bench / f"{split}_GT.json").read_text()):
            view = views[row["image_id"]]
            q = target_query(compute_graph(view, min_edge_ratio=0.01), row["query_object"])
            assert row == q.to_gt_row(row["image_id"], view.scene_id, view.view_id)
            n += 1
    assert n > 20  # the fixture is not trivially empty


def test_every_target_text_parses_back_to_its_gt(built):
    bench, scenes, _ = built
    views = _views(bench, scenes)
    for split in ("train", "val"):
        gt = {(r["image_id"], r["query_object"]): r for r in json.loads((bench / f"{split}_GT.json").read_text())}
        files = [f"{split}_som.jsonl", f"{split}_som_answer_only.jsonl"] + [f"{split}_som_{s}.jsonl" for s in STYLES]
        for name in files + [f"{split}_nlp.jsonl", f"{split}_nlp_answer_only.jsonl"]:
            for rec in _jsonl(bench / name):
                row = gt[(rec["image_id"], rec["query_object"])]
                for protocol in ("official", "strict"):
                    if "_nlp" in name:
                        out = parse_nlp(_gpt(rec), row["query_object"], views[rec["image_id"]].instance_map,
                                        protocol=protocol)
                    else:
                        out = parse_som(_gpt(rec), row["query_object"], protocol=protocol)
                    assert sorted(out.answer) == row["top_objects"], (name, protocol)
                    # The released parser cannot read degree words ("is mostly occluded by"), by spec §5.
                    # It also reads at most MAX_THINK_CHARS of think text (a guard of our parser).
                    official_blind = protocol == "official" and ("degree_only" in name
                                                                 or len(_gpt(rec)) > MAX_THINK_CHARS)
                    if "answer_only" not in name and not official_blind:
                        assert sorted(out.paths) == sorted(row["occlusion_paths"]), (name, protocol)


def test_test_records_hold_no_answer_and_train_records_do(built):
    bench, _, _ = built
    for split, has_gpt in (("train", True), ("val", True), ("test", False)):
        for rec in _jsonl(bench / f"{split}_som.jsonl") + _jsonl(bench / f"{split}_nlp.jsonl"):
            assert [c["from"] for c in rec["conversations"]] == ["system", "human"] + (["gpt"] if has_gpt else [])
            assert rec["conversations"][1]["value"].startswith("<image>\n")


def test_names_unique_and_spatial_words_true(built):
    bench, scenes, _ = built
    views = _views(bench, scenes)
    table = json.loads((bench / "meta_data/name_for_all.json").read_text())
    assert len(table) == len(views)
    for iid, view in views.items():
        entry = table[f"{view.scene_id}/{view.view_id}_rgb.png"]
        names = {int(k): v["name"] for k, v in entry.items()}
        points = {int(k): (v["som_x"], v["som_y"]) for k, v in entry.items()}
        naming.check_unique(names)
        words = {i: (o.category, o.colour, o.shape) for i, o in view.objects.items()}
        assert naming.spatial_words_hold(names, words, points)
        assert all(view.instance_map[y, x] == i for i, (x, y) in points.items())


def test_splits_by_scene_and_unique_image_ids(built):
    bench, _, done = built
    mapping = json.loads((bench / "meta_data/image_id_scene_view_id_mapping.json").read_text())["mapping"]
    ids = [m["image_id"] for m in mapping]
    assert len(ids) == len(set(ids))
    scene_split = {}
    for m in mapping:
        assert scene_split.setdefault(m["scene_id"], m["split"]) == m["split"]  # one split per scene
    assert Counter(scene_split.values()) == {"train": 7, "val": 1, "test": 2}  # 7:1:2 of 10 scenes
    for split in SPLITS:
        rows = json.loads((bench / f"{split}_GT.json").read_text())
        assert {scene_split[r["scene_id"]] for r in rows} <= {split}
    for iid in ids:
        for folder, ext in (("images", "png"), ("images_som", "png"), ("annotations", "npy"), ("depth", "png")):
            assert (bench / folder / f"image_{iid:06d}.{ext}").is_file()


def test_statistics_add_up_to_the_records_written(built):
    bench, _, done = built
    st = json.loads((bench / "stats.json").read_text())
    total = Counter()
    for split in SPLITS:
        level = {(r["image_id"], r["query_object"]): r["new_difficulty"]
                 for r in json.loads((bench / f"{split}_GT.json").read_text())}
        for setting in ("som", "nlp"):
            recs = _jsonl(bench / f"{split}_{setting}.jsonl")
            row = st[split][setting]
            assert row["objects"] == len(recs) == sum(row[d] for d in DIFFICULTIES)
            assert row["images"] == len({r["image_id"] for r in recs})
            assert Counter(level[(r["image_id"], r["query_object"])] for r in recs) == \
                {d: row[d] for d in DIFFICULTIES if row[d]}
            if setting == "som":
                total.update({d: row[d] for d in DIFFICULTIES})
    assert dict(total) == done["summary"]["queries_per_difficulty"]
    md = (bench / "stats.md").read_text()
    assert "| train | som |" in md and "| all | nlp |" in md


def test_summary_counts_every_filter(built):
    bench, scenes, done = built
    s = done["summary"]
    views = [v for sc in scenes.values() for v in sc.views]
    light = sum(1 for v in views for r, _ in __import__("unograsp.obstruction", fromlist=["x"])
                .pairwise_ratios(v).values() if r < 0.01)
    assert s["views_in"] == len(views) and s["views_out"] == len(views)  # drawn piles are acyclic
    assert s["edges_dropped"] == light
    hidden = sum(1 for v in views for i in v.objects if v.visible_fraction(i) < 0.05 and (v.instance_map == i).any())
    assert s.get("targets_skipped_too_hidden", 0) == hidden
    cfg = json.loads((bench / "build_config.json").read_text())
    assert cfg["config"]["seed"] == 3 and "numpy" in cfg["versions"] and cfg["command"][:2] == ["unograsp", "build"]


def test_benchmark_reads_back_unchanged(built):
    from unograsp.sources.unobench import UnoBench

    bench, scenes, _ = built
    ub = UnoBench(bench)
    views = _views(bench, scenes)
    assert ub.splits == list(SPLITS)
    for split in SPLITS:
        assert ub.gt(split) == json.loads((bench / f"{split}_GT.json").read_text())
        assert ub.records(split, "nlp") == _jsonl(bench / f"{split}_nlp.jsonl")
        assert ub.records(split, "som", "degree_only") == _jsonl(bench / f"{split}_som_degree_only.jsonl")
    table = json.loads((bench / "meta_data/name_for_all.json").read_text())
    for iid, view in list(views.items())[:6]:
        assert np.array_equal(ub.image(iid), view.rgb)
        assert ub.image(iid, som=True).shape == view.rgb.shape
        assert np.array_equal(ub.instance_map(iid), view.instance_map)
        assert np.allclose(ub.depth(iid), view.depth, atol=0.0006)  # millimetre rounding
        assert ub.camera(iid) == view.intrinsics
        entry = table[f"{view.scene_id}/{view.view_id}_rgb.png"]
        assert ub.names(iid) == {int(k): (v["name"], (v["som_x"], v["som_y"])) for k, v in entry.items()}


def test_hf_export_round_trips(built, tmp_path):
    from unograsp.bench import export

    bench, _, _ = built
    out = export.export(bench, tmp_path / "hf")
    som = export.load(out, "som", cache_dir=str(tmp_path / "cache"))
    assert set(som) == set(SPLITS)
    for split in SPLITS:
        assert export.to_records(som[split]) == _jsonl(bench / f"{split}_som.jsonl")
    gt = export.load(out, "gt", cache_dir=str(tmp_path / "cache"))
    assert [dict(r) for r in gt["test"]] == json.loads((bench / "test_GT.json").read_text())
    first = som["train"][0]
    import cv2

    png = cv2.imread(str(bench / first["image_path"]))[:, :, ::-1]
    assert np.array_equal(np.asarray(first["image"].convert("RGB")), png)


def test_same_seed_same_bytes(built, tmp_path):
    bench, _, _ = built
    scenes = Path(json.loads((bench / "build_config.json").read_text())["config"]["scenes"])
    build(BuildConfig(scenes=str(scenes), out=str(tmp_path / "again"), seed=3, workers=2))
    for name in ("train_som.jsonl", "test_nlp.jsonl", "val_GT.json", "meta_data/obs_information.json",
                 "meta_data/name_for_all.json", "stats.json", "images_som/image_000000.png"):
        assert (bench / name).read_bytes() == (tmp_path / "again" / name).read_bytes(), name
