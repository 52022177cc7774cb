"""Real camera files as they come: uint16 millimetre depth (0 = invalid), a uint16 instance PNG, an intrinsics JSON.

Made here from drawn views in MetaGraspNet's real-capture layout
(``N_rgb.png``, ``N_depth.png``, ``N_instances.png``, ``N_camera_params.json``,
``N_order.csv``), then read by ``build --source metagraspnet`` and by ``plan``.
"""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from unograsp import cli
from unograsp.testing.drawn import Shape, view_from_shapes
from unograsp.unobench.reader import UnoBench


def _capture(folder, width, height, invalid_rows=(0, 1), view_id=3, camera=None):
    """A box (2) lying on another (1), a free box (3); depth with two invalid rows; returns (depth_mm, instances)."""
    x = width // 2 - 60
    view = view_from_shapes((height, width), [
        Shape(1, (x, 40, x + 60, 100), depth=0.9, colour="red", category="box"),
        Shape(2, (x + 40, 50, x + 90, 110), depth=0.85, colour="blue", category="box"),
        Shape(3, (x + 100, 30, x + 140, 80), depth=0.9, colour="green", category="box"),
    ])
    folder.mkdir(parents=True)
    mm = np.rint(view.depth * 1000).astype(np.uint16)
    mm[list(invalid_rows)] = 0  # a camera's invalid pixels
    inst = view.instance_map.astype(np.uint16)
    cv2.imwrite(str(folder / f"{view_id}_rgb.png"), view.rgb[:, :, ::-1])
    cv2.imwrite(str(folder / f"{view_id}_depth.png"), mm)
    cv2.imwrite(str(folder / f"{view_id}_instances.png"), inst)
    cam = camera or {"fx": 900.0, "fy": 901.0, "cx": width / 2 + 3, "cy": height / 2 - 2, "width": width,
                     "height": height}
    (folder / f"{view_id}_camera_params.json").write_text(json.dumps(cam))
    order = np.zeros((3, 3))
    order[0, 1] = -1  # object 2 occludes object 1
    np.savetxt(folder / f"{view_id}_order.csv", order, delimiter=",")
    return mm, inst, cam


@pytest.mark.parametrize("kind,width,height,x_offset", [
    ("sim", 320, 200, 0),       # a capture of its own size: read as it is
    ("real", 1944, 1200, 372),  # MetaGraspNet's real camera: centre-cropped to 1200 x 1200, as the paper did
])
def test_build_reads_a_real_capture(tmp_path, kind, width, height, x_offset):
    scene = tmp_path / "mgn" / f"dataset_{kind}" / "scene7"
    mm, inst, cam = _capture(scene, width, height)
    out = tmp_path / "bench"
    assert cli.main(["build", "--scenes", str(tmp_path / "mgn"), "--source", "metagraspnet", "--out", str(out),
                     "--split", "0:0:1"]) == 0
    bench = UnoBench(out)
    (iid,) = bench.image_ids
    cut = slice(x_offset, x_offset + (1200 if x_offset else width))
    # Millimetres in, metres out; the invalid rows stay 0 (never a distance).
    assert np.array_equal(np.rint(bench.depth(iid) * 1000).astype(np.uint16), mm[:, cut])
    assert (bench.depth(iid)[:2] == 0).all()
    assert np.array_equal(bench.instance_map(iid), inst[:, cut])
    c = bench.camera(iid)
    assert (c.fx, c.fy, c.cy) == (cam["fx"], cam["fy"], cam["cy"]) and c.cx == pytest.approx(cam["cx"] - x_offset)
    gt = json.loads((out / "test_GT.json").read_text())
    tops = {row["query_object"]: row["top_objects"] for row in gt}
    assert tops[1] == [2] and tops[2] == [2]  # the order file's edge: 2 lies on 1 (and 2 is free)


@pytest.mark.parametrize("bad,why", [
    ("depth8", "uint16"),      # an 8-bit depth PNG is not depth
    ("inst_rgb", "uint16"),    # a colour instance image
])
def test_build_refuses_capture_files_of_another_type(tmp_path, bad, why):
    scene = tmp_path / "mgn" / "dataset_sim" / "scene1"
    _capture(scene, 200, 150)
    if bad == "depth8":
        cv2.imwrite(str(scene / "3_depth.png"), np.full((150, 200), 90, np.uint8))
    else:
        cv2.imwrite(str(scene / "3_instances.png"), np.zeros((150, 200, 3), np.uint8))
    from unograsp.scene import SceneFormatError
    from unograsp.sources.metagraspnet import read_capture

    with pytest.raises(SceneFormatError, match=why):
        read_capture(scene, 3)


@pytest.mark.parametrize("camera,ok", [
    ({"fx": 900.0, "fy": 901.0, "cx": 163.0, "cy": 98.0, "width": 320, "height": 200}, True),  # real layout
    ({"fx": 900.0}, True),                                   # sim layout: fx only, centre and size implied
    ({"fx": 900.0, "width": 1944, "height": 1200}, False),   # for another image size
    ({"fy": 900.0}, False),                                  # no fx
])
def test_plan_reads_a_real_capture_with_its_camera(tmp_path, capsys, camera, ok):
    scene = tmp_path / "cap"
    _capture(scene, 320, 200, camera=camera)
    code = cli.main(["plan", "--rgb", str(scene / "3_rgb.png"), "--depth", str(scene / "3_depth.png"),
                     "--masks", str(scene / "3_instances.png"), "--camera", str(scene / "3_camera_params.json"),
                     "--target", "1"])
    out = capsys.readouterr()
    if ok:
        assert code == 0, out.err
        assert [o["id"] for o in json.loads(out.out)["remove_next"]] == [2]
    else:
        assert code == 2 and len(out.err.strip().splitlines()) == 1 and "--camera" in out.err
