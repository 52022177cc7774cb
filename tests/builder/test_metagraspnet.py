"""MetaGraspNet reader: real annotation files (hand-checked) and synthetic npz views."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from unograsp.scene import SceneFormatError
from unograsp.sources import metagraspnet as mgn

from support import shared_data_dir


DATA = shared_data_dir()
needs_data = pytest.mark.skipif(not DATA.is_dir(),
                                reason=f"no MetaGraspNet annotation files at {DATA} (set UNOGRASP_SHARED_DATA)")

# (scene folder, view, target, direct occluders, paths top first, k_min, difficulty), read off the CSVs by hand.
HAND_CHECKED = [
    # scene418 v3: row 10 has -1 in columns 6, 7, 9; row 9 has -1 in column 8; 6, 7, 8 are free.
    ("dataset_real/scene418", 3, 10, [6, 7, 9], [[6, 10], [7, 10], [8, 9, 10]], 1, "Medium"),
    # scene418 v3: 9 is occluded only by the free 8.
    ("dataset_real/scene418", 3, 9, [8], [[8, 9]], 1, "Easy"),
    # scene418 v3: 5 under 3 under 1, a two-step chain with one path.
    ("dataset_real/scene418", 3, 5, [3], [[1, 3, 5]], 2, "Medium"),
    # scene418 v3: 1 lies on top (row 1 holds only +1 entries).
    ("dataset_real/scene418", 3, 1, [], [[1]], 0, "No-Occ"),
    # scene46 v3: an all-zero matrix, nothing occluded.
    ("dataset_real/scene46", 3, 2, [], [[2]], 0, "No-Occ"),
    # sim scene20 v2: 1 under 6 under 3.
    ("dataset_sim/scene20", 2, 1, [6], [[3, 6, 1]], 2, "Medium"),
    # sim scene20 v7: 4 under the free 1 and 5.
    ("dataset_sim/scene20", 7, 4, [1, 5], [[1, 4], [5, 4]], 1, "Medium"),
    # sim scene83 v4: 1 under 2 and 3, 2 under 3: two paths, one top.
    ("dataset_sim/scene83", 4, 1, [2, 3], [[3, 1], [3, 2, 1]], 1, "Medium"),
    # sim scene83 v7: 1 under the free 2.
    ("dataset_sim/scene83", 7, 1, [2], [[2, 1]], 1, "Easy"),
]


@needs_data
@pytest.mark.parametrize("folder,view,target,occluders,paths,k_min,level", HAND_CHECKED)
def test_order_files_give_hand_checked_paths(folder, view, target, occluders, paths, k_min, level):
    from unograsp.query import target_query

    mv = mgn.load_view(DATA / folder, view)
    assert mv.view is None and mv.needs_order_graph  # annotation files only
    graph = mv.order_graph()
    assert graph.obstructors(target) == occluders
    assert all(e.ratio is None and e.point is None for e in graph.edges.values())
    q = target_query(graph, target)
    assert [list(p) for p in q.paths] == paths
    assert (q.k_min, q.difficulty) == (k_min, level)


@needs_data
@pytest.mark.parametrize("folder,view", [
    ("dataset_sim/scene20", 2),  # three single-parent chains
    ("dataset_sim/scene20", 7),  # one object with two parents
    ("dataset_sim/scene83", 4),  # a triangle 1<-2<-3 plus 1<-3
    ("dataset_sim/scene83", 7),  # a shared parent
])
def test_csv_and_json_order_agree(folder, view, tmp_path):
    src = DATA / folder
    from_csv = mgn.read_order(src, view)
    only_json = tmp_path / "scene1"
    only_json.mkdir()
    (only_json / f"{view}_order.json").write_bytes((src / f"{view}_order.json").read_bytes())
    assert mgn.read_order(only_json, view) == from_csv


@needs_data
def test_scene_discovery_and_kinds():
    dirs = mgn.scene_dirs(DATA)
    assert [d.name for d in dirs] == ["scene46", "scene418", "scene20", "scene83"]
    assert [mgn.is_real(d) for d in dirs] == [True, True, False, False]
    assert mgn.view_ids(DATA / "dataset_sim/scene20") == [2, 7]


def _write_real_npz(d: Path) -> None:
    """A 1944x1200 real view: two boxes, 2 on 1, no amodal masks; depth in cm with NaN holes."""
    h, w = 1200, 1944
    inst = np.zeros((h, w), np.int32)
    inst[100:400, 400:800] = 1
    inst[300:600, 700:1000] = 2
    depth = np.full((h, w), 60.0, np.float32)
    depth[0:10, :] = np.nan
    np.savez(d / "3.npz", depth=depth, instances_objects=inst, instances_semantic=(inst > 0) * 47)
    (d / "3_order.csv").write_text("00,-1\n01,00\n")  # 1 occluded by 2, with the real files' mirrored +1
    (d / "scene_gt.json").write_text(json.dumps({"3": [{"obj_id": 47}, {"obj_id": 47}]}))
    (d / "3_camera_params.json").write_text(json.dumps({"fx": 1784.5, "fy": 1786.5, "cx": 975.0, "cy": 598.6,
                                                         "width": 1944, "height": 1200}))


def test_real_npz_is_cropped_and_converted(tmp_path):
    d = tmp_path / "dataset_real" / "scene7"
    d.mkdir(parents=True)
    _write_real_npz(d)
    mv = mgn.load_view(d, 3)
    v = mv.view
    assert mv.kind == "real" and mv.x_offset == 372
    assert v.instance_map.shape == (1200, 1200)
    # Object 1 spanned x 400..799 before the crop, so 28..427 after.
    xs = np.nonzero((v.instance_map == 1).any(axis=0))[0]
    assert (xs.min(), xs.max()) == (28, 427)
    assert v.depth[0, 0] == 0.0 and v.depth[500, 500] == pytest.approx(0.60)  # NaN -> 0, cm -> m
    assert v.intrinsics.cx == pytest.approx(975.0 - 372) and v.intrinsics.width == 1200
    # No amodal masks: the graph must come from the order file (1 occluded by 2).
    assert mv.needs_order_graph and mv.order_graph().obstructors(1) == [2]


def test_sim_npz_amodal_masks_give_ratios(tmp_path):
    from unograsp.obstruction import compute_graph

    d = tmp_path / "scene5"
    d.mkdir()
    h, w = 60, 80
    amodal = np.zeros((2, h, w), bool)
    amodal[0, 10:30, 10:50] = True  # id 1, 800 px
    amodal[1, 20:40, 30:70] = True  # id 2, on top of 1 over 10 x 20 = 200 px
    inst = np.zeros((h, w), np.int32)
    inst[amodal[0]] = 1
    inst[amodal[1]] = 2
    np.savez_compressed(d / "0.npz", depth=np.full((h, w), 80.0), instances_objects=inst,
                        seg_masks_single=amodal)
    mv = mgn.load_view(d, 0)
    assert mv.kind == "sim" and mv.x_offset == 0 and not mv.needs_order_graph
    g = compute_graph(mv.view)
    assert list(g.edges) == [(1, 2)]
    assert g.edges[(1, 2)].ratio == pytest.approx(200 / 800)


@pytest.mark.parametrize("name,content", [
    ("0.npz", b"not an npz"),              # a truncated download
    ("0_order.csv", b"1,2,3\n4,5,6\n"),    # a non-square order matrix
    ("0_order.json", b"{broken"),           # invalid JSON
])
def test_corrupt_files_raise_scene_format_error(tmp_path, name, content):
    d = tmp_path / "scene1"
    d.mkdir()
    (d / name).write_bytes(content)
    with pytest.raises(SceneFormatError):
        mgn.load_view(d, 0)
