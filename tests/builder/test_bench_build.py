"""`unograsp build` on drawn scenes: the layout agrees with the core, parses back, adds up, reads back."""

from __future__ import annotations

import importlib.util
import json
from collections import Counter
from pathlib import Path

import cv2
import numpy as np
import pytest

from unograsp.builder import naming
from unograsp.builder.build import BuildConfig, build
from unograsp.obstruction import compute_graph
from unograsp.query import DIFFICULTIES, target_query
from unograsp.scene import load_scene, save_scene
from unograsp.traces import STYLES, parse_nlp, parse_som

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
                    official_blind = protocol == "official" and "degree_only" in name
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
    assert all(set(m) == {"image_id", "scene_id", "view_id"} for m in mapping)  # the released keys only
    per_split = json.loads((bench / "meta_data/splits.json").read_text())
    scene_split = {sid: split for split, sids in per_split.items() for sid in sids}
    assert sum(len(v) for v in per_split.values()) == len(scene_split)  # no scene in two splits
    assert set(scene_split) == {m["scene_id"] for m in mapping}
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
    from unograsp.unobench import UnoBench

    bench, scenes, _ = built
    ub = UnoBench(bench)
    views = _views(bench, scenes)
    assert ub.splits == list(SPLITS)
    for split in SPLITS:
        assert ub.gt(split) == json.loads((bench / f"{split}_GT.json").read_text())
        assert ub.records(split, "nlp") == _jsonl(bench / f"{split}_nlp.jsonl")
        assert ub.records(split, "som", "degree_only") == _jsonl(bench / f"{split}_som_degree_only.jsonl")
    mapping = json.loads((bench / "meta_data/image_id_scene_view_id_mapping.json").read_text())["mapping"]
    assert ub.mapping == {m["image_id"]: (m["scene_id"], m["view_id"]) for m in mapping}
    edges = json.loads((bench / "meta_data/obs_information.json").read_text())
    assert [e for iid in ub.image_ids for e in ub.edges(iid)] == edges  # written in image-id order
    table = json.loads((bench / "meta_data/name_for_all.json").read_text())
    for iid, view in list(views.items())[:6]:
        assert np.array_equal(ub.image(iid), view.rgb)
        assert ub.image(iid, som=True).shape == view.rgb.shape
        assert np.array_equal(ub.instance_map(iid), view.instance_map)
        assert np.allclose(ub.depth(iid), view.depth, atol=0.0006)  # millimetre rounding
        assert ub.camera(iid) == view.intrinsics
        entry = table[f"{view.scene_id}/{view.view_id}_rgb.png"]
        assert ub.names(iid) == {int(k): (v["name"], (v["som_x"], v["som_y"])) for k, v in entry.items()}


@pytest.mark.parametrize("setting, keys", [
    ("som", ["image", "image_id", "query_object", "conversations"]),   # the released SoM files' order
    ("nlp", ["image", "conversations", "image_id", "query_object"]),   # the released NLP files put the turns second
])
def test_records_keep_the_released_key_order(built, setting, keys):
    bench, _, _ = built
    for path in sorted(bench.glob(f"*_{setting}*.jsonl")):
        assert {tuple(json.loads(line)) for line in path.read_text().splitlines()} == {tuple(keys)}, path.name


def test_hf_export_of_a_gt_without_scene_ids(built, tmp_path):
    # the released small-test GT (1,800 rows) has no scene_id: the export writes nulls, not a bare KeyError
    import shutil

    from unograsp.builder import export

    bench, _, _ = built
    copy = tmp_path / "bench"
    shutil.copytree(bench, copy, ignore=shutil.ignore_patterns("hf"))
    rows = json.loads((copy / "test_GT.json").read_text())
    for r in rows:
        r.pop("scene_id")
    (copy / "test_GT.json").write_text(json.dumps(rows))
    out = export.export(copy, tmp_path / "hf")
    gt = export.load(out, "gt", cache_dir=str(tmp_path / "cache"))
    assert [r["scene_id"] for r in gt["test"]] == [None] * len(rows)
    assert [r["image_id"] for r in gt["test"]] == [r["image_id"] for r in rows]


def test_hf_export_round_trips(built, tmp_path):
    from unograsp.builder import export

    bench, _, _ = built
    out = export.export(bench, tmp_path / "hf")
    som = export.load(out, "som", cache_dir=str(tmp_path / "cache"))
    assert set(som) == set(SPLITS)
    nlp = export.load(out, "nlp", cache_dir=str(tmp_path / "cache"))
    for split in SPLITS:
        for setting, ds in (("som", som), ("nlp", nlp)):
            back = export.to_records(ds[split])
            want = _jsonl(bench / f"{split}_{setting}.jsonl")
            assert [list(r.items()) for r in back] == [list(r.items()) for r in want]  # the key order too
    gt = export.load(out, "gt", cache_dir=str(tmp_path / "cache"))
    assert [dict(r) for r in gt["test"]] == json.loads((bench / "test_GT.json").read_text())
    first = som["train"][0]
    import cv2

    png = cv2.imread(str(bench / first["image_path"]))[:, :, ::-1]
    assert np.array_equal(np.asarray(first["image"].convert("RGB")), png)


@pytest.mark.parametrize("backend", [
    "local",  # two worker processes instead of the fixture's one
    pytest.param("ray", marks=pytest.mark.skipif(importlib.util.find_spec("ray") is None,
                                                 reason="ray is not installed")),  # the cluster backend
])
def test_same_seed_same_bytes(built, tmp_path, backend):
    """Two builds on this machine, compared with each other: exact bytes hold on any processor (nothing golden)."""
    bench, _, _ = built
    scenes = Path(json.loads((bench / "build_config.json").read_text())["config"]["scenes"])
    build(BuildConfig(scenes=str(scenes), out=str(tmp_path / "again"), seed=3, workers=2, backend=backend))
    for name in ("train_som.jsonl", "test_nlp.jsonl", "val_GT.json", "meta_data/obs_information.json",
                 "meta_data/name_for_all.json", "stats.json", "images_som/image_000000.png"):
        assert (bench / name).read_bytes() == (tmp_path / "again" / name).read_bytes(), name


# Spec §3, byte-exact: the SoM base prompt and the sentence each style inserts into it.
SOM_BASE = (
    "You are an assistant for robotic grasp planning. When asked which object must be removed first to grasp a "
    "specific object:\n\n- If the target object is not occluded, return the target object's ID itself.\n- If the "
    "object has one occlusion path, reason step-by-step along that path and end with the top-most object that must "
    "be removed first.\n- If the object has multiple occlusion paths, reason step-by-step for each path separately. "
    "In the <answer>...</answer> tag, output ALL distinct top-most objects as a JSON list.\n\nUse <think>...</think> "
    "tags for your reasoning, and put ONLY the final object IDs in <answer>...</answer>.")
RATIO_POINT = ("include the occlusion ratio and contact point using (x,y) coordinates for each occlusion relation "
               "when available")
INSERTS = {
    "none": None,
    "ratio_only": "include the occlusion ratio for each occlusion relation when available",
    "degree_only": ("describe each occlusion using natural-language severity terms such as slightly, partially, "
                    "mostly, or heavily"),
    "point_only": "include the contact point using (x,y) coordinates for each occlusion relation when available",
    "ratio_point": RATIO_POINT,
    "ratio_point_short": RATIO_POINT,
}
NLP_PROMPT = (
    "You are an assistant specialized in robotic grasp planning based on occlusion reasoning. When asked which "
    "object must be removed first to grasp a specific target object in a single image:\n\n- If the target object is "
    "not occluded, return the target object's name/description and its coordinates.\n- If the target object has one "
    "occlusion path, reason step-by-step along that path, include the occlusion ratio for each occlusion relation "
    "when available, and end with the top-most object that must be removed first. Each reasoning step must "
    "reference objects with explicit (x,y) coordinates.\n- If the target object has multiple occlusion paths, reason "
    "step by step for each path separately, and include all distinct top-most occluding objects in the final "
    "answer.\n- All reasoning must be enclosed within a single pair of <think>...</think> tags.\n- The final answer "
    "must be enclosed in <answer>...</answer> tags and formatted strictly as:\n  <answer>[<points x y>object "
    "name</points>, ...]</answer>\n")
QUESTIONS = (
    "Which object must be removed first to grasp {target}?", "I want to grasp {target}. What should I remove first?",
    "To pick up {target}, which object is blocking it?", "What is the first object I need to grasp to reach {target}?",
    "To grasp {target}, which object is on top of it?", "What is the top object that occludes {target}?",
    "What object should be removed before grasping {target}?",
    "Tell me the top-most object that blocks access to {target}.", "Before I grasp {target}, what must be removed?",
    "Identify the object occluding {target}.")


def _som_prompt(style: str) -> str:
    if INSERTS[style] is None:
        return SOM_BASE
    old = "reason step-by-step along that path and end with the "
    return SOM_BASE.replace(old, f"reason step-by-step along that path, {INSERTS[style]}, and end with the ")


def _record_files(split: str) -> dict[str, tuple[str, str]]:
    """file -> (image folder, expected system prompt); the fixture builds with the default style."""
    out = {f"{split}_som.jsonl": ("images_som", _som_prompt("ratio_only")),
           f"{split}_som_answer_only.jsonl": ("images_som", _som_prompt("ratio_only")),
           f"{split}_nlp.jsonl": ("images", NLP_PROMPT), f"{split}_nlp_answer_only.jsonl": ("images", NLP_PROMPT)}
    out.update({f"{split}_som_{s}.jsonl": ("images_som", _som_prompt(s)) for s in STYLES})
    return out


GT_KEYS = ["image_id", "scene_id", "view_id", "query_object", "occlusion_paths", "top_objects", "depends_on",
           "k_min", "k_max", "num_paths", "new_difficulty"]


def test_layout_matches_spec_field_for_field(built):
    bench, scenes, _ = built
    views = _views(bench, scenes)
    expected = {"images", "images_som", "annotations", "depth", "meta_data", "build_config.json", "stats.json",
                "stats.md"} | {f"{s}_GT.json" for s in SPLITS} | {n for s in SPLITS for n in _record_files(s)}
    assert {p.name for p in bench.iterdir()} == expected
    assert {p.name for p in (bench / "meta_data").iterdir()} == {
        "cameras.json", "obs_information.json", "name_for_all.json", "image_id_scene_view_id_mapping.json",
        "splits.json"}
    for iid, view in views.items():
        # the four per-image files: RGB, RGB with marks (same size), int ids, uint16 millimetres
        rgb = cv2.imread(str(bench / "images" / f"image_{iid:06d}.png"), cv2.IMREAD_UNCHANGED)
        som = cv2.imread(str(bench / "images_som" / f"image_{iid:06d}.png"), cv2.IMREAD_UNCHANGED)
        assert rgb.dtype == som.dtype == np.uint8 and rgb.shape == som.shape == view.rgb.shape
        ann = np.load(bench / "annotations" / f"image_{iid:06d}.npy", allow_pickle=False)
        assert np.issubdtype(ann.dtype, np.integer) and np.array_equal(ann, view.instance_map)
        mm = cv2.imread(str(bench / "depth" / f"image_{iid:06d}.png"), cv2.IMREAD_UNCHANGED)
        assert mm.dtype == np.uint16 and np.array_equal(mm, np.rint(view.depth.astype(np.float64) * 1000))
    cams = json.loads((bench / "meta_data/cameras.json").read_text())
    assert set(cams) == {str(i) for i in views}
    for iid, c in cams.items():
        assert list(c) == ["fx", "fy", "cx", "cy", "width", "height"]
        assert (c["width"], c["height"]) == (views[int(iid)].rgb.shape[1], views[int(iid)].rgb.shape[0])
    graphs = {(v.scene_id, v.view_id): compute_graph(v, min_edge_ratio=0.01) for v in views.values()}
    edges = json.loads((bench / "meta_data/obs_information.json").read_text())
    assert len(edges) == sum(len(g.edges) for g in graphs.values())
    for e in edges:
        assert list(e) == ["scene_id", "view_id", "obj1", "obj2", "mask_ratio", "point"]
        assert list(e["point"]) == ["x", "y"]
        core = graphs[(e["scene_id"], e["view_id"])].edges[(e["obj2"], e["obj1"])]  # obj1 obstructs obj2
        assert e["mask_ratio"] == core.ratio and (e["point"]["x"], e["point"]["y"]) == core.point
    names = json.loads((bench / "meta_data/name_for_all.json").read_text())
    for entry in names.values():
        assert all(list(v) == ["name", "som_x", "som_y"] and isinstance(v["som_x"], int) for v in entry.values())
    for split in SPLITS:
        rows = json.loads((bench / f"{split}_GT.json").read_text())
        assert rows and all(list(r) == GT_KEYS for r in rows)
        queries = [(r["image_id"], r["query_object"]) for r in rows]
        for name, (folder, system) in _record_files(split).items():
            recs = _jsonl(bench / name)
            assert [(r["image_id"], r["query_object"]) for r in recs] == queries, name  # one record per GT row
            for rec in recs:
                # the released key order: NLP records put the turns second
                assert list(rec) == (["image", "image_id", "query_object", "conversations"] if folder == "images_som"
                                     else ["image", "conversations", "image_id", "query_object"]), name
                assert rec["image"] == [f"{folder}/image_{rec['image_id']:06d}.png"]
                turns = rec["conversations"]
                assert [c["from"] for c in turns] == ["system", "human"] + ([] if split == "test" else ["gpt"])
                assert turns[0]["value"] == system, name
                target = (f"object {rec['query_object']}" if folder == "images_som"
                          else names[f"{views[rec['image_id']].scene_id}/{views[rec['image_id']].view_id}_rgb.png"]
                          [str(rec["query_object"])]["name"])
                assert turns[1]["value"] in {"<image>\n" + q.format(target=target) for q in QUESTIONS}
                if split != "test":
                    has_think = "answer_only" not in name
                    assert turns[2]["value"].startswith("<think>" if has_think else "<answer>"), name


@pytest.mark.parametrize("metres,mm", [
    (1.2344, 1234),        # rounds to the nearest millimetre
    (0.0015, 2),           # a half millimetre rounds to even
    (0.0, 0),              # already invalid
    (-0.5, 0),             # negative depth is invalid
    (float("nan"), 0),     # a NaN hole (MetaGraspNet) is invalid
    (float("inf"), 0),     # no surface hit
    (65.535, 65535),       # the largest depth uint16 holds
    (70.0, 0),             # beyond uint16 millimetres: invalid rather than wrapped
])
def test_depth_millimetres(metres, mm):
    from unograsp.unobench.writer import depth_mm

    out = depth_mm(np.array([[metres]], np.float32))
    assert out.dtype == np.uint16 and int(out[0, 0]) == mm


def _smaller_copy(bench: Path, dest: Path, keep_val: bool) -> Path:
    """A second, different bench: half the train queries, and val emptied unless ``keep_val``."""
    import shutil

    shutil.copytree(bench, dest, ignore=shutil.ignore_patterns("hf"))
    for setting in ("som", "nlp"):
        path = dest / f"train_{setting}.jsonl"
        lines = path.read_text().splitlines(keepends=True)
        path.write_text("".join(lines[: len(lines) // 2]))
        if not keep_val:
            (dest / f"val_{setting}.jsonl").write_text("")
    rows = json.loads((dest / "train_GT.json").read_text())
    (dest / "train_GT.json").write_text(json.dumps(rows[: len(rows) // 2]))
    if not keep_val:
        (dest / "val_GT.json").write_text("[]")
    return dest


def test_two_exports_load_apart_in_one_cache(built, tmp_path):
    import datasets

    from unograsp.builder import export

    bench, scenes, _ = built
    # two benches with the same folder name ("bench") but other contents; the second's val is empty
    a = _smaller_copy(bench, tmp_path / "a" / "bench", keep_val=True)
    b = _smaller_copy(bench, tmp_path / "b" / "bench", keep_val=False)
    (b / "train_som.jsonl").write_text("".join((b / "train_som.jsonl").read_text().splitlines(True)[:3]))
    out_a, out_b = export.export(a), export.export(b)
    # each export is named by its bench and content: the folders (and so the cache keys) differ
    assert out_a.parent == a / "hf" and out_a.name.startswith("bench-") and out_a.name != out_b.name
    cache = str(tmp_path / "cache")
    for bench_dir, out in ((a, out_a), (b, out_b)):
        som = datasets.load_dataset(str(out), "som", cache_dir=cache)
        want = {s: len(_jsonl(bench_dir / f"{s}_som.jsonl")) for s in SPLITS}
        # each bench loads its own rows; an empty split is left out, not an error
        assert {s: som[s].num_rows for s in som} == {s: n for s, n in want.items() if n}
        card = (out / "README.md").read_text()
        assert out.name in card and f"datasets.load_dataset({str(out.resolve())!r}, 'som')" in card
        assert "license:" in card
    assert "val" not in datasets.load_dataset(str(out_b), "gt", cache_dir=cache)
    assert "split: val" not in (out_b / "README.md").read_text()
    # depth, instance map and intrinsics come back equal to the bench's
    som = datasets.load_dataset(str(out_a), "som", cache_dir=cache)
    from unograsp.unobench import UnoBench

    ub = UnoBench(a)
    for row in som["test"].select(range(min(4, som["test"].num_rows))):
        iid = row["image_id"]
        depth = cv2.imread(str(a / "depth" / f"image_{iid:06d}.png"), cv2.IMREAD_UNCHANGED)
        assert np.array_equal(np.asarray(row["depth_mm"]), depth)
        assert np.array_equal(np.asarray(row["instance_map"]), ub.instance_map(iid))
        cam = ub.camera(iid)
        assert row["intrinsics"] == (None if cam is None else cam.to_dict())
    # the amodal masks come back equal to the scenes' own
    amodal = datasets.load_dataset(str(out_a), "amodal", cache_dir=cache)["test"]
    views = _views(a, scenes)
    for row in amodal:
        view = views[row["image_id"]]
        assert row["object_ids"] == view.object_ids
        for k, mask in zip(row["object_ids"], row["amodal_masks"]):
            assert np.array_equal(np.asarray(mask), view.objects[k].amodal_mask(view.shape))


# A build stopped half-way says "rerun the same command": that rerun must work, not find a foreign folder.
# stopped by a full disk (a file size limit: the first instance map does not fit); a part left by an
# earlier stopped build
@pytest.mark.parametrize("how", ["full disk", "left part"])
def test_a_stopped_build_reruns_with_the_same_command(built, tmp_path, how):
    import os
    import resource
    import subprocess
    import sys

    from unograsp.builder.build import PARTIAL_MARK

    src = Path(__file__).resolve().parents[2] / "src"
    scenes = built[0].parent / "scenes"
    argv = [sys.executable, "-m", "unograsp.cli", "build", "--scenes", str(scenes), "--out", str(tmp_path / "b"),
            "--seed", "3"]
    env = dict(os.environ, PYTHONPATH=str(src), OMP_NUM_THREADS="1")
    if how == "full disk":
        def limit():
            resource.setrlimit(resource.RLIMIT_FSIZE, (4096, 4096))

        first = subprocess.run(argv, capture_output=True, text=True, env=env, preexec_fn=limit)
        assert first.returncode == 1 and "rerun the same command" in first.stderr, first.stderr
    else:
        (tmp_path / "b" / "images").mkdir(parents=True)
        (tmp_path / "b" / "images" / "image_000000.png").write_bytes(b"\x89PNG half")
        (tmp_path / "b" / PARTIAL_MARK).write_text("{}\n")
    assert (tmp_path / "b" / PARTIAL_MARK).is_file() and not (tmp_path / "b" / "build_config.json").exists()
    again = subprocess.run(argv, capture_output=True, text=True, env=env)
    assert again.returncode == 0, again.stderr
    assert (tmp_path / "b" / "build_config.json").is_file() and not (tmp_path / "b" / PARTIAL_MARK).exists()
    # the same bench as a build that was never stopped
    for name in ("test_GT.json", "test_som.jsonl", "images/image_000000.png"):
        assert (tmp_path / "b" / name).read_bytes() == (built[0] / name).read_bytes(), name
