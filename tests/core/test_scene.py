"""The scene data model and the native on-disk format."""

import json

import numpy as np
import pytest

from unograsp.scene import (
    DEPTH_SCALE_M, Intrinsics, ObjectInstance, Scene, SceneFormatError, SceneObject, View,
    depth_to_uint16, is_complete, iter_scene_dirs, load_scene, read_scene_info, save_scene,
)


def _two_object_view() -> View:
    h, w = 40, 60
    inst = np.zeros((h, w), np.int32)
    m1 = np.zeros((h, w), bool); m1[5:25, 5:30] = True       # object 1 lies below
    m2 = np.zeros((h, w), bool); m2[15:35, 20:50] = True      # object 2 lies on top
    inst[m1] = 1; inst[m2] = 2
    d1 = np.full((h, w), 0.80, np.float32); d2 = np.full((h, w), 0.75, np.float32)
    depth = np.zeros((h, w), np.float32); depth[m1] = 0.80; depth[m2] = 0.75
    rgb = np.zeros((h, w, 3), np.uint8); rgb[m1] = (200, 30, 30); rgb[m2] = (30, 30, 200)
    objs = {
        1: ObjectInstance.from_full(1, m1, d1, category="can", colour="red", shape="cylinder", label_point=(10, 10)),
        2: ObjectInstance.from_full(2, m2, d2, category="box", colour="blue", shape="box", label_point=(35, 25)),
    }
    return View("scene_000001", 0, inst, rgb=rgb, depth=depth,
                intrinsics=Intrinsics(50.0, 50.0, 30.0, 20.0, w, h), camera_pose=np.eye(4), objects=objs)


def test_from_full_crops_to_the_bounding_box():
    view = _two_object_view()
    o1 = view.objects[1]
    assert o1.bbox == (5, 5, 30, 25)           # x0, y0, x1, y1 with exclusive ends
    assert o1.amodal_crop.shape == (20, 25)
    assert o1.amodal_area == 500
    full = o1.amodal_mask(view.shape)
    assert full.sum() == 500 and full[5, 5] and not full[4, 5]
    d = o1.object_depth(view.shape)
    assert np.isinf(d[0, 0]) and d[10, 10] == pytest.approx(0.80)


def test_from_full_with_an_empty_mask_has_no_amodal():
    obj = ObjectInstance.from_full(3, np.zeros((4, 4), bool))
    assert not obj.has_amodal and obj.amodal_area == 0
    assert obj.object_depth((4, 4)) is None


def test_visible_fraction():
    view = _two_object_view()
    # object 1: 500 amodal pixels, the overlap [15:25, 20:30] (100 px) is covered by object 2
    assert view.visible_fraction(1) == pytest.approx(400 / 500)
    assert view.visible_fraction(2) == pytest.approx(1.0)
    assert view.visible_areas() == {1: 400, 2: 600}


@pytest.mark.parametrize("metres, units", [
    (0.0, 0),            # invalid stays 0
    (np.nan, 0),         # NaN is invalid
    (np.inf, 0),         # background at infinity is invalid
    (1.23456, 12346),    # 0.1 mm units, rounded
    (7.0, 0),            # beyond the uint16 range is invalid, not wrapped
])
def test_depth_quantisation(metres, units):
    assert int(depth_to_uint16(np.array([metres]))[0]) == units


def test_round_trip_is_exact(tmp_path):
    view = _two_object_view()
    scene = Scene("scene_000001", [view], objects=[{"id": 1}, {"id": 2}], contacts=[(1, 2)], supports=[(2, 1)],
                  meta={"seed": 7})
    save_scene(scene, tmp_path / "s")
    assert is_complete(tmp_path / "s")
    back = load_scene(tmp_path / "s")
    v = back.views[0]
    assert np.array_equal(v.instance_map, view.instance_map)
    assert np.array_equal(v.rgb, view.rgb)
    assert np.allclose(v.depth, view.depth, atol=DEPTH_SCALE_M)
    assert v.intrinsics == view.intrinsics
    for oid, obj in view.objects.items():
        got = v.objects[oid]
        assert got.bbox == obj.bbox
        assert np.array_equal(got.amodal_crop, obj.amodal_crop)
        assert np.allclose(np.where(obj.amodal_crop, got.depth_crop, 0), np.where(obj.amodal_crop, obj.depth_crop, 0),
                           atol=DEPTH_SCALE_M)
        assert np.isinf(got.depth_crop[~obj.amodal_crop]).all()
        assert (got.category, got.colour, got.label_point) == (obj.category, obj.colour, obj.label_point)
    assert back.supports == [(2, 1)] and back.meta == {"seed": 7}
    assert iter_scene_dirs(tmp_path) == [tmp_path / "s"]


def test_same_scene_same_bytes(tmp_path):
    """Two saves of one scene on this machine, compared with each other: exact on any processor."""
    scene = Scene("scene_000001", [_two_object_view()])
    save_scene(scene, tmp_path / "a"); save_scene(scene, tmp_path / "b")
    for f in sorted((tmp_path / "a").iterdir()):
        assert f.read_bytes() == (tmp_path / "b" / f.name).read_bytes(), f.name


def _edit_json(d, change):
    meta = json.loads((d / "scene.json").read_text())
    change(meta)
    (d / "scene.json").write_text(json.dumps(meta))


def _truncate(path):
    path.write_bytes(path.read_bytes()[:100])


def _edit_npz(path, **arrays):
    with np.load(path) as data:
        content = {k: data[k] for k in data.files}
    content.update(arrays)
    np.savez_compressed(path, **content)


def test_npz_entries_carry_a_fixed_date(tmp_path):
    import zipfile

    save_scene(Scene("scene_000001", [_two_object_view()]), tmp_path / "s")
    with zipfile.ZipFile(tmp_path / "s" / "view_0_objects.npz") as zf:
        # the date of writing would make two same-seed runs differ
        assert {i.date_time for i in zf.infolist()} == {(1980, 1, 1, 0, 0, 0)}


@pytest.mark.parametrize("damage, message", [
    (lambda d: (d / "scene.json").unlink(), "no scene.json"),                     # not a scene folder
    (lambda d: (d / "scene.json").write_text("{oops"), "invalid JSON"),           # corrupt metadata
    (lambda d: (d / "view_0_objects.npz").unlink(), "missing file"),              # a missing mask file
    (lambda d: (d / "view_0_objects.npz").write_bytes(b"junk"), "unreadable"),    # a corrupt mask file
    (lambda d: (d / "view_0_instances.png").write_bytes(b"junk"), "unreadable"),  # a corrupt image
    (lambda d: _edit_json(d, lambda m: m.pop("views")), "malformed metadata"),     # a key missing
    (lambda d: _edit_json(d, lambda m: m["views"][0].update(width=61)), "scene.json says"),  # sizes disagree
    (lambda d: _truncate(d / "view_0_objects.npz"), "unreadable"),                # a half-written npz
    (lambda d: _edit_npz(d / "view_0_objects.npz", bboxes=np.array([[5, 5, 30, 25], [40, 15, 70, 35]])),
     "outside the image"),                                                        # a box past the border
    (lambda d: _edit_npz(d / "view_0_objects.npz", amodal_bits=np.zeros(3, np.uint8)),
     "bits"),                                                                     # a truncated mask
])
def test_damaged_scene_gives_one_clear_error(tmp_path, damage, message):
    save_scene(Scene("scene_000001", [_two_object_view()]), tmp_path / "s")
    damage(tmp_path / "s")
    with pytest.raises(SceneFormatError, match=message):
        load_scene(tmp_path / "s")


def test_unfinished_scene_is_not_complete(tmp_path):
    save_scene(Scene("scene_000001", [_two_object_view()]), tmp_path / "s")
    (tmp_path / "s" / "DONE").unlink()
    assert not is_complete(tmp_path / "s")
    assert iter_scene_dirs(tmp_path) == []
    meta = json.loads((tmp_path / "s" / "scene.json").read_text())
    assert meta["depth_scale_m"] == DEPTH_SCALE_M


# ------------------------------------------------------------------ scene.json's objects, read once

# A row as the generator writes it (sources/synthetic/generate.py).
_ROW = {"id": 2, "asset": "prim:box", "source": "primitives", "category": "box", "colour": "red", "shape": "box",
        "mass": 0.25, "size": [0.03, 0.02, 0.01], "position": [0.01, -0.02, 0.05],
        "quaternion": [1, 0, 0, 0], "rests_on_bin": True}


def _with_objects(tmp_path, rows, meta=None):
    save_scene(Scene("scene_000001", [_two_object_view()], objects=rows, meta=meta or {}), tmp_path / "s")
    return tmp_path / "s"


def test_scene_info_reads_the_objects_views_and_config(tmp_path):
    d = _with_objects(tmp_path, [_ROW, {**_ROW, "id": 1, "size": None, "category": None}],
                      meta={"config": {"seed": 3}, "bin": {"wall_height": 0.1}})
    info = read_scene_info(d)
    assert info.scene_id == "scene_000001" and info.config == {"seed": 3} and info.meta["bin"] == {"wall_height": 0.1}
    assert [o.id for o in info.objects] == [2, 1]  # stored order: the world sorts by id itself
    assert info.objects[0] == SceneObject(id=2, asset="prim:box", source="primitives", mass=0.25,
                                          position=(0.01, -0.02, 0.05), quaternion=(1.0, 0.0, 0.0, 0.0),
                                          colour="red", category="box", shape="box", size=(0.03, 0.02, 0.01),
                                          rests_on_bin=True)
    assert info.objects[1].size is None and info.objects[1].category is None
    assert [v["view_id"] for v in info.views] == [0]
    assert load_scene(d).objects[0] == _ROW  # the full scene keeps the stored rows as they are


@pytest.mark.parametrize("row, message", [
    ({**_ROW, "id": "2"}, "id is not an integer"),                 # an id as text
    ({**_ROW, "id": True}, "id is not an integer"),                # a bool is no id
    ({k: v for k, v in _ROW.items() if k != "asset"}, "asset"),    # the asset missing
    ({**_ROW, "mass": "heavy"}, "mass is not a number"),           # a mass that is no number
    ({**_ROW, "position": [0.0, 0.0]}, "position is not 3"),       # a position of two coordinates
    ({**_ROW, "quaternion": [1, 0, 0, "x"]}, "quaternion is not 4"),  # a quaternion with a word in it
    ({**_ROW, "size": "big"}, "size is not a list"),               # a size that is no list
    ({**_ROW, "colour": 7}, "colour is not a text"),               # a colour that is a number
    ("box", "not an object"),                                      # a row that is no object
])
def test_a_malformed_object_row_is_one_clear_error(tmp_path, row, message):
    d = _with_objects(tmp_path, [row])
    with pytest.raises(SceneFormatError, match=rf"objects\[0\]: {message}"):
        read_scene_info(d)


@pytest.mark.parametrize("damage, message", [
    (lambda d: (d / "scene.json").unlink(), "no scene.json"),                                 # not a scene folder
    (lambda d: (d / "scene.json").write_text("{oops"), "invalid JSON"),                       # corrupt metadata
    (lambda d: _edit_json(d, lambda m: m.update(format="other/1")), "unknown format"),        # another format
    (lambda d: _edit_json(d, lambda m: m.pop("views")), "malformed metadata"),                # a key missing
    (lambda d: _edit_json(d, lambda m: m["views"][0]["files"].update(rgb="../x.png")), "leads outside"),  # out
])
def test_scene_info_has_the_checks_of_load_scene(tmp_path, damage, message):
    d = _with_objects(tmp_path, [_ROW])
    damage(d)
    with pytest.raises(SceneFormatError, match=message):
        read_scene_info(d)
