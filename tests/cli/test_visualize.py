"""`unograsp visualize`: example PNGs of scenes (drawn rectangles, no MuJoCo needed)."""

import cv2
import numpy as np
import pytest

from unograsp import cli
from unograsp.scene import ObjectInstance, Scene, View, save_scene
from unograsp.sources.synthetic.visualize import (
    HIDDEN_RGB, VISIBLE_RGB, amodal_overlay, id_colours, instance_image, pick_object,
)


def _view(scene_id: str = "scene_000000") -> View:
    h, w = 40, 60
    m1 = np.zeros((h, w), bool); m1[5:25, 5:30] = True     # object 1, half under object 2
    m2 = np.zeros((h, w), bool); m2[15:35, 15:50] = True    # object 2 on top
    inst = np.zeros((h, w), np.int32); inst[m1] = 1; inst[m2] = 2
    rgb = np.full((h, w, 3), 90, np.uint8)
    objs = {1: ObjectInstance.from_full(1, m1, category="box", colour="red", shape="box"),
            2: ObjectInstance.from_full(2, m2, category="can", colour="blue", shape="cylinder")}
    return View(scene_id, 0, inst, rgb=rgb, depth=np.full((h, w), 0.5, np.float32), objects=objs)


def _read(path):
    return cv2.imread(str(path))[:, :, ::-1]


def test_id_colours_are_distinct_and_background_black():
    c = id_colours(60)
    assert c.shape == (61, 3) and c.dtype == np.uint8
    assert (c[0] == 0).all()
    assert len({tuple(x) for x in c[1:]}) == 60  # one colour per id


def test_instance_image_paints_each_id_its_colour():
    v = _view()
    img = instance_image(v.instance_map)
    colours = id_colours(2)
    for oid in (0, 1, 2):
        assert (img[v.instance_map == oid] == colours[oid]).all()


def test_the_most_hidden_object_is_picked_and_overlaid():
    v = _view()
    assert pick_object(v) == 1  # object 1 shows 400 of 500 pixels, object 2 all of its own
    img = amodal_overlay(v, 1)
    hidden = v.objects[1].amodal_mask(v.shape) & (v.instance_map != 1)
    visible = v.instance_map == 1
    dim = int(90 * 0.45)  # the grey image, dimmed
    # away from the outline: hidden pixels blend to magenta, visible ones to green, the rest is dimmed
    for (y, x), inside, colour in (((20, 22), hidden, HIDDEN_RGB), ((8, 8), visible, VISIBLE_RGB)):
        assert inside[y, x]
        assert np.abs(img[y, x].astype(float) - (0.35 * dim + 0.65 * np.array(colour))).max() <= 1
    assert (img[38, 55] == dim).all()
    assert (img[4, 5] == dim).all() and (img[5, 5] == 255).all()  # outline on the silhouette's edge


def test_visualize_writes_three_images_per_view(tmp_path, capsys):
    for k in range(4):
        save_scene(Scene(f"scene_{k:06d}", [_view(f"scene_{k:06d}")]), tmp_path / "s" / f"scene_{k:06d}")
    code = cli.main(["visualize", "--scenes", str(tmp_path / "s"), "--out", str(tmp_path / "png"), "--n", "2"])
    assert code == 0
    names = sorted(p.name for p in (tmp_path / "png").iterdir())
    assert names == [f"scene_{k:06d}_view0_{kind}.png" for k in range(2) for kind in ("amodal_o1", "instances", "rgb")]
    assert _read(tmp_path / "png" / "scene_000000_view0_rgb.png").shape == (40, 60, 3)
    assert "wrote 6 images of 2 scenes" in capsys.readouterr().out


def test_visualize_takes_an_object_id(tmp_path):
    save_scene(Scene("scene_000000", [_view()]), tmp_path / "s" / "scene_000000")
    assert cli.main(["visualize", "--scenes", str(tmp_path / "s"), "--out", str(tmp_path / "png"),
                     "--object", "2"]) == 0
    assert (tmp_path / "png" / "scene_000000_view0_amodal_o2.png").is_file()


def test_a_damaged_scene_is_skipped_and_reported(tmp_path, capsys):
    for k in range(2):
        save_scene(Scene(f"scene_{k:06d}", [_view()]), tmp_path / "s" / f"scene_{k:06d}")
    (tmp_path / "s" / "scene_000000" / "view_0_objects.npz").write_bytes(b"junk")
    assert cli.main(["visualize", "--scenes", str(tmp_path / "s"), "--out", str(tmp_path / "png")]) == 1
    assert "skipped: scene_000000" in capsys.readouterr().err
    assert (tmp_path / "png" / "scene_000001_view0_rgb.png").is_file()  # the good scene is still shown


@pytest.mark.parametrize("make, flags, message", [
    (lambda d: None, [], "no such folder"),                      # --scenes does not exist
    (lambda d: d.mkdir(), [], "no complete scene folders"),      # an empty folder
    (lambda d: d.mkdir(), ["--n", "0"], "--n"),                  # nothing to show
])
def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys, make, flags, message):
    make(tmp_path / "s")
    code = cli.main(["visualize", "--scenes", str(tmp_path / "s"), "--out", str(tmp_path / "png"), *flags])
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err
