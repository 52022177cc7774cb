"""`unograsp plan`: the JSON plan, name and id targets, the drawn image, bad input."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from unograsp import cli
from unograsp.errors import UsageError
from unograsp.plan import resolve_target
from unograsp.plan_inputs import check_depth_units, title_band, title_lines
from unograsp.testing.drawn import Shape, view_from_shapes


def _pile():
    """Two red cans side by side; a blue box lies on the left one; the right one is free."""
    return view_from_shapes((60, 100), [
        Shape(1, (5, 10, 40, 50), kind="ellipse", depth=0.9, colour="red", category="can"),
        Shape(2, (60, 10, 95, 50), kind="ellipse", depth=0.9, colour="red", category="can"),
        Shape(3, (25, 5, 50, 30), depth=0.85, colour="blue", category="box"),
    ])


NAMES = {"1": "left red can", "2": "right red can", "3": {"name": "blue box"}}


@pytest.fixture()
def files(tmp_path):
    view = _pile()
    cv2.imwrite(str(tmp_path / "rgb.png"), view.rgb[:, :, ::-1])
    cv2.imwrite(str(tmp_path / "depth.png"), np.round(view.depth * 1000).astype(np.uint16))
    np.save(tmp_path / "depth.npy", view.depth)
    np.save(tmp_path / "masks.npy", view.instance_map)
    cv2.imwrite(str(tmp_path / "masks.png"), view.instance_map.astype(np.uint8))
    (tmp_path / "names.json").write_text(json.dumps(NAMES))
    return tmp_path


def _plan(files, capsys, *argv, depth="depth.png", masks="masks.npy"):
    code = cli.main(["plan", "--rgb", str(files / "rgb.png"), "--depth", str(files / depth),
                     "--masks", str(files / masks), *argv])
    out = capsys.readouterr()
    return code, (json.loads(out.out) if code == 0 else None), out.err


@pytest.mark.parametrize("argv,target,remove,paths", [
    # an id target under the box
    (["--target", "1"], 1, [3], [[3, 1]]),
    # a free target: nothing to remove
    (["--target", "2"], 2, [], [[2]]),
    # "object N" in the query, no names
    (["--query", "grasp object 1"], 1, [3], [[3, 1]]),
    # a name with a spatial word picks the left of two red cans
    (["--query", "grasp the left red can", "--names", "NAMES"], 1, [3], [[3, 1]]),
    # ... and the right one
    (["--query", "Grasp the RIGHT red can.", "--names", "NAMES"], 2, [], [[2]]),
    # a misspelt name still matches by similarity
    (["--query", "the bleu box", "--names", "NAMES"], 3, [], [[3]]),
])
def test_plan_json(files, capsys, argv, target, remove, paths):
    argv = [str(files / "names.json") if a == "NAMES" else a for a in argv]
    code, plan, _ = _plan(files, capsys, *argv)
    assert code == 0
    assert plan["target"]["id"] == target and plan["paths"] == paths and plan["parse_ok"]
    assert [o["id"] for o in plan["remove_next"]] == remove
    assert plan["grasp_now"] == (remove or [target]) and plan["unobstructed"] == (not remove)
    assert plan["trace"].startswith("<think>") and "<answer>" in plan["trace"]
    for obj in plan["remove_next"] + [plan["target"]]:  # every point lies on its object
        x, y = obj["point"]
        assert _pile().instance_map[y, x] == obj["id"]


def test_names_reach_the_plan(files, capsys):
    # with --names the plan speaks names (the NLP setting) and the trace uses them
    _, plan, _ = _plan(files, capsys, "--target", "1", "--names", str(files / "names.json"))
    assert plan["target"]["name"] == "left red can" and plan["remove_next"][0]["name"] == "blue box"
    assert "blue box" in plan["trace"]


def test_shared_name_falls_back_to_ids(files, capsys):
    # two objects called "red can": the plan asks by id (SoM) so the right one is planned
    (files / "same.json").write_text(json.dumps({"1": "red can", "2": "red can", "3": "blue box"}))
    _, plan, _ = _plan(files, capsys, "--target", "1", "--names", str(files / "same.json"))
    assert plan["setting"] == "som" and plan["paths"] == [[3, 1]]
    _, plan, _ = _plan(files, capsys, "--target", "3", "--names", str(files / "same.json"))
    assert plan["setting"] == "nlp" and plan["paths"] == [[3]]


@pytest.mark.parametrize("depth,masks", [
    ("depth.npy", "masks.npy"),  # depth in metres as .npy
    ("depth.png", "masks.png"),  # the id map as an 8-bit PNG
])
def test_input_formats_agree(files, capsys, depth, masks):
    _, plan, _ = _plan(files, capsys, "--target", "1", depth=depth, masks=masks)
    assert plan["paths"] == [[3, 1]]


def test_image_is_drawn(files, capsys):
    # --image writes the RGB with the plan over it, a legend strip below: changed pixels, path recorded
    out = files / "sub" / "plan.png"
    code, plan, _ = _plan(files, capsys, "--target", "1", "--image", str(out))
    assert code == 0 and plan["image"] == str(out)
    drawn, rgb = cv2.imread(str(out)), cv2.imread(str(files / "rgb.png"))
    assert drawn.shape[1:] == rgb.shape[1:] and drawn.shape[0] > rgb.shape[0]
    top = title_band(title_lines(plan, None), rgb.shape[1], 1).shape[0]  # the title band comes first
    assert not drawn[:top].any(axis=2).all()  # text on black
    drawn = drawn[top:top + rgb.shape[0]]
    assert (drawn != rgb).any()
    # the object to remove (3) is outlined in green: some of its boundary pixels are pure-ish green
    assert ((drawn[:, :, 1] > 200) & (drawn[:, :, 0] < 50) & (drawn[:, :, 2] < 50)).any()


def _bad_names(files):
    (files / "bad.json").write_text("[1, 2")
    return str(files / "bad.json")


@pytest.mark.parametrize("make_argv,needle", [
    # a missing RGB file
    (lambda f: ["--rgb", str(f / "nope.png"), "--depth", str(f / "depth.png"), "--masks", str(f / "masks.npy"),
                "--target", "1"], "no such file"),
    # an id that is not in the map
    (lambda f: ["--rgb", str(f / "rgb.png"), "--depth", str(f / "depth.png"), "--masks", str(f / "masks.npy"),
                "--target", "9"], "not in --masks"),
    # a query that names nothing and no names to match
    (lambda f: ["--rgb", str(f / "rgb.png"), "--depth", str(f / "depth.png"), "--masks", str(f / "masks.npy"),
                "--query", "the thing"], "no 'object N'"),
    # a query matching none of the names
    (lambda f: ["--rgb", str(f / "rgb.png"), "--depth", str(f / "depth.png"), "--masks", str(f / "masks.npy"),
                "--query", "a purple elephant", "--names", str(f / "names.json")], "matches none"),
    # a names file that is not JSON
    (lambda f: ["--rgb", str(f / "rgb.png"), "--depth", str(f / "depth.png"), "--masks", str(f / "masks.npy"),
                "--target", "1", "--names", _bad_names(f)], "--names"),
    # depth and masks of different sizes
    (lambda f: ["--rgb", str(f / "rgb.png"), "--depth", str(_save(f / "small.npy", np.ones((5, 5), np.float32))),
                "--masks", str(f / "masks.npy"), "--target", "1"], "shapes differ"),
    # a map with no object at all
    (lambda f: ["--rgb", str(f / "rgb.png"), "--depth", str(f / "depth.png"),
                "--masks", str(_save(f / "empty.npy", np.zeros((60, 100), np.int32))), "--target", "1"], "no objects"),
    # a float id map
    (lambda f: ["--rgb", str(f / "rgb.png"), "--depth", str(f / "depth.png"),
                "--masks", str(_save(f / "float.npy", np.ones((60, 100), np.float32))), "--target", "1"], "integer"),
    # a model reasoner that is not registered
    (lambda f: ["--rgb", str(f / "rgb.png"), "--depth", str(f / "depth.png"), "--masks", str(f / "masks.npy"),
                "--target", "1", "--reasoner", "nosuch"], "nosuch"),
    # an image path that cannot be written
    (lambda f: ["--rgb", str(f / "rgb.png"), "--depth", str(f / "depth.png"), "--masks", str(f / "masks.npy"),
                "--target", "1", "--image", str(f / "plan.unknownext")], "--image"),
])
def test_bad_input_is_one_line_exit_2(files, capsys, make_argv, needle):
    code = cli.main(["plan", *make_argv(files)])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and needle in err, err


def test_target_and_query_are_exclusive(files, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["plan", "--rgb", "a", "--depth", "b", "--masks", "c", "--target", "1", "--query", "object 1"])
    assert exc.value.code == 2


@pytest.mark.parametrize("query,names,expected", [
    # the longest contained name wins over a shorter one inside it
    ("grasp the left red can", {1: "red can", 2: "left red can"}, 2),
    # a bare number is an id
    ("3", {}, 3),
    # an id in words beats nothing
    ("pick object 2 please", {}, 2),
])
def test_resolve_target(query, names, expected):
    assert resolve_target(query, None, names, [1, 2, 3]) == expected


def _save(path, arr):
    np.save(path, arr)
    return path


def test_plan_and_report_marks_sit_on_the_som_marks(tmp_path):
    """Every id a plan or report image draws sits exactly where the bench's SoM image marks it."""
    from support import drawn_bench

    from unograsp.plan import id_points, make_plan
    from unograsp.unobench import UnoBench

    bench = UnoBench(drawn_bench(tmp_path, 4, (4, 9), (120, 160)))
    checked = 0
    for iid in bench.image_ids:
        masks = np.asarray(bench.instance_map(iid))
        # the bench's name table holds the points its SoM marks were drawn at
        marks = {oid: point for oid, (_, point) in bench.names(iid).items()}
        assert id_points(masks) == marks
        target = min(marks)
        plan = make_plan(bench.image(iid), bench.depth(iid), masks, target, {})
        assert tuple(plan["target"]["point"]) == marks[target]
        checked += len(marks)
    assert checked > 20  # enough objects to have caught the old, different rule


# ---------------------------------------------------------------- --scene, --bench, depth units, the title band

@pytest.fixture()
def scene(tmp_path):
    """The pile as a native scene folder (depth stored in 0.1 mm units, names from its words)."""
    from unograsp.scene import Scene, save_scene

    view = _pile()
    save_scene(Scene(scene_id="pile", views=[view]), tmp_path / "scene")
    return tmp_path / "scene"


@pytest.mark.parametrize("query,target,remove", [
    # the names come from the scene's words: "left red can" / "right red can" / "blue box"
    ("grasp the left red can", 1, [3]),
    ("grasp the blue box", 3, []),
])
def test_plan_from_a_scene_folder(scene, capsys, query, target, remove):
    assert cli.main(["plan", "--scene", str(scene), "--view", "0", "--query", query]) == 0
    plan = json.loads(capsys.readouterr().out)
    assert plan["target"]["id"] == target and [o["id"] for o in plan["remove_next"]] == remove
    assert plan["setting"] == "nlp"  # named objects: asked by name


def test_plan_from_a_bench(tmp_path, capsys):
    from support import drawn_bench
    from unograsp.unobench import UnoBench

    bench = drawn_bench(tmp_path, 3, (3, 5), (80, 100))
    ub = UnoBench(bench)
    iid = ub.image_ids[0]
    names = ub.names(iid)
    oid, (name, _) = next(iter(sorted(names.items())))
    assert cli.main(["plan", "--bench", str(bench), "--image-id", str(iid), "--query", f"grasp the {name}"]) == 0
    assert json.loads(capsys.readouterr().out)["target"] == {"id": oid, "name": name, "point": list(names[oid][1])}


@pytest.mark.parametrize("metres,scale,needle", [
    # the scene's 0.1 mm units read as mm: a bin at 9 m; 0.0001 puts it at 0.9 m
    (9.0, 0.001, "--depth-scale 0.0001"),
    # millimetres read as metres: 900 m; millimetres fit
    (900.0, 1.0, "--depth-scale 0.001"),
    # a .npy in millimetres (no scale: it should be metres)
    (900.0, None, "convert the .npy to metres"),
    # 5 cm away: centimetres read as millimetres (0.5 m with 0.01)
    (0.05, 0.001, "--depth-scale 0.01"),
])
def test_depth_units_are_named(metres, scale, needle):
    masks = np.ones((4, 4), np.int32)
    with pytest.raises(UsageError, match=needle.replace(".", r"\.")):
        check_depth_units(np.full((4, 4), metres, np.float32), masks, scale, "--depth")


@pytest.mark.parametrize("metres", [0.1, 0.9, 3.0])  # the range's ends and the middle pass
def test_plausible_depth_passes(metres):
    check_depth_units(np.full((4, 4), metres, np.float32), np.ones((4, 4), np.int32), 0.001, "--depth")


def test_a_scene_depth_read_in_the_wrong_unit_is_refused(scene, capsys):
    # the scene's own depth PNG (0.1 mm units) given as --depth with the default millimetres
    code = cli.main(["plan", "--rgb", str(scene / "view_0_rgb.png"), "--depth", str(scene / "view_0_depth.png"),
                     "--masks", str(scene / "view_0_instances.png"), "--target", "1"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "units of 0.1 mm" in err and "--depth-scale 0.0001" in err


def test_title_band_says_query_answer_and_confidence(scene, capsys, tmp_path):
    out = tmp_path / "plan.png"
    assert cli.main(["plan", "--scene", str(scene), "--query", "grasp the left red can", "--image", str(out)]) == 0
    plan = json.loads(capsys.readouterr().out)
    lines = title_lines(plan, "grasp the left red can")
    assert lines[0] == "query: grasp the left red can" and lines[1] == "target: 1 left red can"
    assert lines[2] == "answer: remove first: 3 blue box"
    assert lines[3].startswith("reasoner: geometric (nlp), confidence ") and "would" in lines[3]
    drawn, band = cv2.imread(str(out)), title_band(lines, 100, 1)
    # the band (white text on black) sits above the 60-row image and its legend
    assert drawn.shape[0] > band.shape[0] + 60 and np.array_equal(drawn[:band.shape[0]], band)


@pytest.mark.parametrize("argv,needle", [
    (["--target", "1"], "give one view"),                                            # no view at all
    (["--scene", "S", "--bench", "B", "--target", "1"], "--scene and --bench"),      # two views
    (["--bench", "B", "--target", "1"], "--image-id"),                               # a bench without an image
    (["--rgb", "a", "--target", "1"], "--depth, --masks missing"),                   # an incomplete file set
    (["--scene", "S", "--depth-scale", "0.001", "--target", "1"], "--depth-scale is for --depth"),
])
def test_one_source_of_the_view(capsys, argv, needle):
    assert cli.main(["plan", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err, err
