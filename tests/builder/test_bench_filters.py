"""Build filters (cycles, light edges, hidden targets, No-Occ sampling), MetaGraspNet builds and CLI errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from unograsp.builder.build import BuildConfig, build
from unograsp.cli import main
from unograsp.scene import ObjectInstance, Scene, View, save_scene

from support import shared_data_dir


DATA = shared_data_dir()


def _cyclic_scene(scene_id: str) -> Scene:
    """View 0: 1 and 2 each show over the other (a 2-cycle), and 4 lies under the free 3.

    Without per-object depth a pixel of B is hidden by A where it shows as A,
    so splitting the overlap of 1 and 2 between them gives both edges.
    """
    h, w = 60, 100
    m = {i: np.zeros((h, w), bool) for i in (1, 2, 3, 4)}
    m[1][10:30, 5:45] = True
    m[2][10:30, 25:65] = True
    m[3][40:55, 70:95] = True
    m[4][35:50, 60:90] = True
    inst = np.zeros((h, w), np.int32)
    for i in (4, 3, 1, 2):
        inst[m[i]] = i
    inst[10:30, 25:35] = 1  # left half of the 1/2 overlap shows 1, the right half 2
    objs = {i: ObjectInstance.from_full(i, m[i], category="box", colour=c)
            for i, c in zip((1, 2, 3, 4), ("red", "blue", "green", "pink"))}
    rgb = np.full((h, w, 3), 90, np.uint8)
    return Scene(scene_id, [View(scene_id, 0, inst, rgb=rgb, depth=np.full((h, w), 0.9, np.float32), objects=objs)])


@pytest.fixture()
def cyclic_scenes(tmp_path):
    for k in range(3):
        save_scene(_cyclic_scene(f"cyc{k}"), tmp_path / "scenes" / f"cyc{k}")
    return tmp_path


@pytest.mark.parametrize("keep_cycles,views_out,skipped_cycle,queries", [
    # default: a cyclic view is dropped whole, as in the paper
    (False, 0, 0, 0),
    # --keep-cycles: the view stays, only the targets that reach the cycle are skipped (1 and 2 of each view)
    (True, 3, 6, 6),
])
def test_cycles_dropped_or_kept(cyclic_scenes, keep_cycles, views_out, skipped_cycle, queries):
    done = build(BuildConfig(scenes=str(cyclic_scenes / "scenes"), out=str(cyclic_scenes / "b"),
                             keep_cycles=keep_cycles))
    s = done["summary"]
    assert s["views_in"] == 3 and s["views_out"] == views_out
    assert s.get("views_dropped_cycle", 0) == 3 - views_out
    assert s.get("targets_skipped_cycle", 0) == skipped_cycle
    assert sum(s["queries_per_difficulty"].values()) == queries
    # every cyclic view is flagged by name with its cycle, dropped or not
    assert s["views_cyclic"] == 3
    assert [(c["scene_id"], c["view_id"], sorted(c["cycle"])) for c in s["cyclic_views"]] == \
        [(f"cyc{k}", 0, [1, 2]) for k in range(3)]


@pytest.mark.parametrize("min_edge_ratio,min_visible", [
    (0.0, 0.0),    # nothing filtered
    (0.2, 0.0),    # light edges dropped
    (0.01, 0.6),   # hidden targets skipped
])
def test_filters_are_counted(tmp_path, min_edge_ratio, min_visible):
    from unograsp.obstruction import pairwise_ratios
    from unograsp.testing.drawn import random_scene

    scenes = [random_scene(s, n_objects=(4, 8), shape_hw=(120, 160)) for s in range(4)]
    for sc in scenes:
        save_scene(sc, tmp_path / "scenes" / sc.scene_id)
    s = build(BuildConfig(scenes=str(tmp_path / "scenes"), out=str(tmp_path / "b"), min_edge_ratio=min_edge_ratio,
                          min_visible=min_visible, images=False))["summary"]
    views = [v for sc in scenes for v in sc.views]
    ratios = [r for v in views for r, _ in pairwise_ratios(v).values()]
    assert s["edges_dropped"] == sum(r < min_edge_ratio for r in ratios)
    assert s["edges_kept"] == sum(r >= min_edge_ratio for r in ratios)
    hidden = sum(1 for v in views for i in v.objects
                 if (v.instance_map == i).any() and v.visible_fraction(i) < min_visible)
    assert s.get("targets_skipped_too_hidden", 0) == hidden
    assert not any((tmp_path / "b" / "images").iterdir())  # images=False writes text only


@pytest.mark.parametrize("limit", [0, 3, 10_000])  # none kept, a sample, more than there are
def test_no_occ_test_sampling(tmp_path, limit):
    from unograsp.testing.drawn import random_scene

    for s in range(10):
        save_scene(random_scene(s, n_objects=(3, 6), shape_hw=(120, 160)), tmp_path / "scenes" / f"d{s}")
    full = build(BuildConfig(scenes=str(tmp_path / "scenes"), out=str(tmp_path / "all"), images=False))
    cut = build(BuildConfig(scenes=str(tmp_path / "scenes"), out=str(tmp_path / "cut"), images=False,
                            no_occ_test=limit))
    available = full["stats"]["test"]["som"]["No-Occ"]
    assert available > 0
    assert cut["stats"]["test"]["som"]["No-Occ"] == min(limit, available)
    for level in ("Easy", "Medium", "Hard"):
        assert cut["stats"]["test"]["som"][level] == full["stats"]["test"]["som"][level]
    assert cut["stats"]["train"] == full["stats"]["train"]  # only the test split is sampled


@pytest.mark.skipif(not DATA.is_dir(),
                    reason=f"no MetaGraspNet annotation files at {DATA} (set UNOGRASP_SHARED_DATA)")
def test_metagraspnet_annotation_build(tmp_path):
    from unograsp.unobench import UnoBench

    done = build(BuildConfig(scenes=str(DATA), out=str(tmp_path / "b"), source="metagraspnet", split=(0, 0, 1)))
    ub = UnoBench(tmp_path / "b")
    mapping = {v: k for k, v in ub.mapping.items()}
    rows = {(r["scene_id"], r["view_id"], r["query_object"]): r for r in ub.gt("test")}
    # scene418 view 3, object 10: under 6, 7 and 9; 9 under 8 (read off 3_order.csv by hand).
    r = rows[("scene418", 3, 10)]
    assert r["occlusion_paths"] == [[6, 10], [7, 10], [8, 9, 10]] and r["top_objects"] == [6, 7, 8]
    assert r["image_id"] == mapping[("scene418", 3)]
    assert rows[("scene83", 4, 1)]["occlusion_paths"] == [[3, 1], [3, 2, 1]]
    edges = ub.edges(mapping[("scene418", 3)])
    assert {(e["obj1"], e["obj2"]) for e in edges} >= {(6, 10), (7, 10), (9, 10), (8, 9)}
    assert all(e["mask_ratio"] is None and e["point"] is None for e in edges)  # order files carry no ratios
    assert done["summary"]["views_in"] == 6 and not ub.records("test", "nlp")  # no masks: no names
    som = ub.records("test", "som", "ratio_point")
    assert som and all("%" not in c["value"] for rec in som for c in rec["conversations"][1:])


@pytest.mark.parametrize("argv,needle", [
    (["build", "--scenes", "/nonexistent", "--out", "OUT"], "no such folder"),   # missing scenes folder
    (["build", "--scenes", "SCENES", "--out", "OUT", "--split", "7:1"], "--split"),  # two parts
    (["build", "--scenes", "SCENES", "--out", "OUT", "--min-edge-ratio", "2"], "--min-edge-ratio"),  # > 1
    (["build", "--scenes", "SCENES", "--out", "OUT", "--workers", "0"], "--workers"),  # no workers
    (["build", "--scenes", "SCENES", "--out", "OUT", "--no-occ-test", "-1"], "--no-occ-test"),  # negative
    (["build", "--scenes", "EMPTY", "--out", "OUT"], "no complete native scene"),  # no scenes in it
    (["build", "--scenes", "SCENES", "--out", "FULL"], "not empty"),  # would mix with unrelated files
    (["build", "--scenes", "SCENES", "--out", "OUT", "--style", "bogus"], "invalid choice"),  # argparse
])
def test_cli_bad_input_is_one_line_exit_2(cyclic_scenes, capsys, argv, needle):
    (cyclic_scenes / "EMPTY").mkdir()
    (cyclic_scenes / "FULL").mkdir()
    (cyclic_scenes / "FULL" / "notes.txt").write_text("keep me")
    subs = {"SCENES": str(cyclic_scenes / "scenes"), "OUT": str(cyclic_scenes / "out"),
            "EMPTY": str(cyclic_scenes / "EMPTY"), "FULL": str(cyclic_scenes / "FULL")}
    code = _exit_code([subs.get(a, a) for a in argv])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and needle in err, err
    assert (cyclic_scenes / "FULL" / "notes.txt").read_text() == "keep me"


def _exit_code(argv: list[str]) -> int:
    """main()'s return code, or the code argparse exits with."""
    try:
        return main(argv)
    except SystemExit as exc:
        return int(exc.code)


def test_cli_builds_and_prints_the_table(cyclic_scenes, capsys):
    code = main(["build", "--scenes", str(cyclic_scenes / "scenes"), "--out", str(cyclic_scenes / "o"),
                 "--keep-cycles", "--split", "1:0:0"])
    err = capsys.readouterr().err
    assert code == 0 and "UNOBench statistics" in err and "cycles dropped 0" in err
    rows = json.loads((cyclic_scenes / "o" / "train_GT.json").read_text())
    assert {r["query_object"] for r in rows} == {3, 4}


def _mgn_npz_tree(root: Path) -> None:
    """A MetaGraspNet-shaped tree: a sim view with amodal masks, a real 1944x1200 view with only order files."""
    import cv2

    (root / "models").mkdir(parents=True)
    (root / "models" / "ifl_categories.json").write_text(json.dumps({"1": "sugar_box", "47": "mustard_bottle"}))
    sim = root / "dataset_sim" / "scene5"
    sim.mkdir(parents=True)
    h, w = 60, 80
    amodal = np.zeros((2, h, w), bool)
    amodal[0, 10:30, 10:50] = True  # id 1, 800 px, a quarter of it under 2
    amodal[1, 20:40, 30:70] = True  # id 2 on top
    inst = np.zeros((h, w), np.int32)
    inst[amodal[0]] = 1
    inst[amodal[1]] = 2
    np.savez_compressed(sim / "0.npz", depth=np.full((h, w), 80.0), instances_objects=inst,
                        instances_semantic=inst.astype(np.int64), seg_masks_single=amodal)
    cv2.imwrite(str(sim / "0_rgb.png"), np.full((h, w, 3), 128, np.uint8))
    # Only view 1's camera file, as in the sample scene83: view 0 shares it.
    (sim / "1_camera_params.json").write_text(json.dumps({"fx": 100.0, "fy": 100.0,
                                                          "resolution": {"height": h, "width": w}}))
    real = root / "dataset_real" / "scene7"
    real.mkdir(parents=True)
    h, w = 1200, 1944
    inst = np.zeros((h, w), np.int32)
    inst[100:400, 400:800] = 1
    inst[300:600, 700:1000] = 2
    np.savez(real / "3.npz", depth=np.full((h, w), 60.0, np.float32), instances_objects=inst)
    cv2.imwrite(str(real / "3_rgb.png"), np.full((h, w, 3), 200, np.uint8))
    (real / "3_order.csv").write_text("00,-1\n01,00\n")  # 1 occluded by 2
    (real / "scene_gt.json").write_text(json.dumps({"3": [{"obj_id": 47}, {"obj_id": 47}]}))


def test_metagraspnet_npz_build(tmp_path):
    from unograsp.unobench import UnoBench

    _mgn_npz_tree(tmp_path / "mgn")
    build(BuildConfig(scenes=str(tmp_path / "mgn"), out=str(tmp_path / "b"), source="metagraspnet",
                      split=(0, 0, 1)))
    ub = UnoBench(tmp_path / "b")
    iid = {v: k for k, v in ub.mapping.items()}
    sim, real = iid[("scene5", 0)], iid[("scene7", 3)]
    # sim: the graph comes from the amodal masks, so the edge has its ratio (200 of 800 px) and a point
    (edge,) = ub.edges(sim)
    assert (edge["obj1"], edge["obj2"]) == (2, 1) and edge["mask_ratio"] == pytest.approx(0.25)
    assert edge["point"] is not None and ub.instance_map(sim)[edge["point"]["y"], edge["point"]["x"]] == 2
    assert ub.camera(sim).cx == pytest.approx(40.0)  # the scene's one camera file, image centre
    # real: centre-cropped to 1200x1200; without amodal masks the order file gives the edge, ratio unknown
    assert ub.image(real).shape == (1200, 1200, 3) and ub.instance_map(real).shape == (1200, 1200)
    (edge,) = ub.edges(real)
    assert (edge["obj1"], edge["obj2"], edge["mask_ratio"]) == (2, 1, None)
    # names come from the category table; both real objects are mustard bottles, told apart by position
    assert {n for n, _ in ub.names(real).values()} == {"left mustard bottle", "right mustard bottle"}
    gt = {(r["image_id"], r["query_object"]): r for r in ub.gt("test")}
    assert gt[(real, 1)]["occlusion_paths"] == [[2, 1]] and gt[(sim, 1)]["top_objects"] == [2]
    nlp = {(r["image_id"], r["query_object"]) for r in ub.records("test", "nlp")}
    assert nlp == set(gt)  # both views have masks, so both get NLP records


@pytest.mark.parametrize("broken,code", [
    (["cyc1"], 0),                  # one unreadable scene: skipped, counted, the others built
    (["cyc0", "cyc1", "cyc2"], 2),  # nothing readable: one line, exit 2
])
def test_unreadable_scenes_are_counted_not_fatal(cyclic_scenes, capsys, broken, code):
    for name in broken:
        (cyclic_scenes / "scenes" / name / "view_0_objects.npz").write_bytes(b"truncated")
    out = cyclic_scenes / "o"
    assert _exit_code(["build", "--scenes", str(cyclic_scenes / "scenes"), "--out", str(out), "--keep-cycles"]) == code
    err = capsys.readouterr().err
    if code == 2:
        errors = [line for line in err.strip().splitlines() if not line.startswith("building ")]  # progress lines
        assert len(errors) == 1 and "no readable scene" in errors[0]
        assert not out.exists()  # nothing half-written
        return
    summary = json.loads((out / "build_config.json").read_text())["summary"]
    assert summary["units_unreadable"] == 1 and summary["views_in"] == 2
    assert len(summary["unreadable"]) == 1 and "cyc1" in summary["unreadable"][0] and "unreadable" in err
    mapping = json.loads((out / "meta_data/image_id_scene_view_id_mapping.json").read_text())["mapping"]
    assert sorted(m["scene_id"] for m in mapping) == ["cyc0", "cyc2"]


def test_failed_rebuild_keeps_the_earlier_build(cyclic_scenes):
    out = cyclic_scenes / "o"
    assert _exit_code(["build", "--scenes", str(cyclic_scenes / "scenes"), "--out", str(out), "--keep-cycles"]) == 0
    before = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    for k in range(3):  # every scene breaks before the rebuild
        (cyclic_scenes / "scenes" / f"cyc{k}" / "view_0_objects.npz").write_bytes(b"truncated")
    assert _exit_code(["build", "--scenes", str(cyclic_scenes / "scenes"), "--out", str(out)]) == 2
    assert {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()} == before
