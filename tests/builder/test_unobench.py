"""UnoBench folder reader: optional folders, the released npz fallback, and clear errors on corrupt files."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from unograsp.builder.build import BuildConfig, build
from unograsp.scene import save_scene
from unograsp.unobench import Record, UnoBench, UnoBenchError, layout


@pytest.fixture(scope="module")
def small_bench(tmp_path_factory):
    from unograsp.testing.drawn import random_scene

    root = tmp_path_factory.mktemp("ub")
    for s in range(3):
        save_scene(random_scene(s, n_objects=(3, 6), shape_hw=(96, 128)), root / "scenes" / f"d{s}")
    build(BuildConfig(scenes=str(root / "scenes"), out=str(root / "bench"), split=(1, 1, 1)))
    return root / "bench"


@pytest.fixture()
def bench(small_bench, tmp_path):
    """A private copy to damage."""
    return shutil.copytree(small_bench, tmp_path / "b")


def test_reads_every_part(bench):
    ub = UnoBench(bench)
    assert ub.splits == ["train", "val", "test"]
    iid = ub.image_ids[0]
    assert ub.image(iid).dtype == np.uint8 and ub.image(iid).shape == (96, 128, 3)
    assert ub.instance_map(iid).shape == (96, 128)
    assert 0.5 < float(ub.depth(iid).max()) <= 1.0  # drawn floor at 1 m, in metres
    assert ub.camera(iid).width == 128
    names = ub.names(iid)
    assert names and all(isinstance(n, str) and len(p) == 2 for n, p in names.values())
    assert ub.records("train", "som", "answer_only")[0]["conversations"][-1]["value"].startswith("<answer>")


def test_optional_folders_may_be_missing(bench):
    shutil.rmtree(bench / "depth")
    (bench / "meta_data" / "cameras.json").unlink()
    ub = UnoBench(bench)
    iid = ub.image_ids[0]
    assert ub.depth(iid) is None and ub.camera(iid) is None


def test_released_npz_fallback_for_instance_maps(bench):
    ub = UnoBench(bench)
    iid = ub.image_ids[0]
    expected = ub.instance_map(iid)
    scene, view = ub.mapping[iid]
    shutil.rmtree(bench / "annotations")
    (bench / "annotations_meta" / "ALL_NPZ").mkdir(parents=True)
    np.savez(bench / "annotations_meta" / "ALL_NPZ" / f"scene{scene}_view{view}.npz", instances_objects=expected)
    assert np.array_equal(UnoBench(bench).instance_map(iid), expected)


def _corrupt(bench, rel: str, data: bytes):
    (bench / rel).write_bytes(data)


@pytest.mark.parametrize("rel,data,call,needle", [
    # a GT file cut short
    ("train_GT.json", b"[{\"image_id\": 1", lambda ub: ub.gt("train"), "train_GT.json: corrupt JSON"),
    # a GT file that is an object, not an array
    ("val_GT.json", b"{}", lambda ub: ub.gt("val"), "expected a JSON array"),
    # one broken line in a record file names its line
    ("test_som.jsonl", b"{\"conversations\": []}\n{oops\n", lambda ub: ub.records("test", "som"), "line 2"),
    # a record that is not a VQA record
    ("test_nlp.jsonl", b"[1, 2]\n", lambda ub: ub.records("test", "nlp"), "not a VQA record"),
    # an instance map that is not a .npy file
    ("annotations/image_000000.npy", b"garbage", lambda ub: ub.instance_map(0), "corrupt instance map"),
    # an image that is not a PNG
    ("images/image_000000.png", b"garbage", lambda ub: ub.image(0), "corrupt image"),
    # an RGB picture where uint16 millimetres belong
    ("depth/image_000000.png", None, lambda ub: ub.depth(0), "corrupt depth"),
    # the id mapping cut short
    ("meta_data/image_id_scene_view_id_mapping.json", b"{\"mapping\": [", lambda ub: ub.names(0), "corrupt JSON"),
])
def test_corrupt_files_give_clear_errors(bench, rel, data, call, needle):
    if data is None:
        data = (bench / "images" / "image_000000.png").read_bytes()
    _corrupt(bench, rel, data)
    with pytest.raises(UnoBenchError, match=needle):
        call(UnoBench(bench))


@pytest.mark.parametrize("setup,needle", [
    (lambda p: None, "not a benchmark folder"),        # nothing there
    (lambda p: p.mkdir(), "no split files"),             # an empty folder
])
def test_not_a_benchmark(tmp_path, setup, needle):
    setup(tmp_path / "x")
    with pytest.raises(UnoBenchError, match=needle):
        UnoBench(tmp_path / "x")


def test_unknown_split_and_setting(bench):
    ub = UnoBench(bench)
    with pytest.raises(UnoBenchError, match="no split 'dev'"):
        ub.gt("dev")
    with pytest.raises(UnoBenchError, match="expected som or nlp"):
        ub.records("train", "vqa")
    json.loads((bench / "meta_data" / "name_for_all.json").read_text())  # untouched


def test_released_npz_fallback_for_depth(bench):
    ub = UnoBench(bench)
    iid = ub.image_ids[0]
    scene, view = ub.mapping[iid]
    shutil.rmtree(bench / "depth")
    cm = np.full(ub.instance_map(iid).shape, 55.5, np.float32)
    cm[0, 0], cm[0, 1] = np.nan, -3.0  # the released files mark invalid depth with NaN
    (bench / "annotations_meta" / "ALL_NPZ").mkdir(parents=True)
    np.savez(bench / "annotations_meta" / "ALL_NPZ" / f"scene{scene}_view{view}.npz", depth=cm)
    d = UnoBench(bench).depth(iid)
    assert d.dtype == np.float32 and d[0, 0] == 0.0 and d[0, 1] == 0.0  # invalid -> 0
    assert d[5, 5] == pytest.approx(0.555)  # centimetres -> metres
    assert UnoBench(bench).depth(ub.image_ids[1]) is None  # no file for that view: no depth


# (call, expected): every released file name comes from unograsp.unobench.layout.
LAYOUT_NAMES = [
    (lambda: layout.image_stem(123), "image_000123"),                                # six-digit ids
    (lambda: layout.image_file(layout.IMAGES_SOM, 7), "images_som/image_000007.png"),  # a SoM image
    (lambda: layout.image_file(layout.ANNOTATIONS, 7), "annotations/image_000007.npy"),  # an instance map
    (lambda: layout.gt_name("val"), "val_GT.json"),                                   # GT of a split
    (lambda: layout.records_name("test", "nlp"), "test_nlp.jsonl"),                   # the plain records
    (lambda: layout.records_name("train", "som", "answer_only"), "train_som_answer_only.jsonl"),  # a variant
    (lambda: layout.npz_name("12", 3), "scene12_view3.npz"),                          # released npz fallback
    (lambda: layout.names_key("scene_000001", 1), "scene_000001/1_rgb.png"),          # name_for_all key
]


@pytest.mark.parametrize("call,expected", LAYOUT_NAMES)
def test_layout_names(call, expected):
    assert call() == expected


# (human turn as stored, question): the one <image> rule.
IMAGE_TOKEN_CASES = [
    ("<image>\nWhich object?", "Which object?"),     # the released form
    ("<image>\n\nWhich object?", "Which object?"),   # extra newlines after the token
    ("Which object?", "Which object?"),             # no token: unchanged
]


@pytest.mark.parametrize("human,question", IMAGE_TOKEN_CASES)
def test_image_token_rule(human, question):
    from unograsp.traces import add_image_token, strip_image_token

    assert strip_image_token(human) == question
    assert strip_image_token(add_image_token(question)) == question


def test_writer_record_and_reader_round_trip(tmp_path):
    from unograsp.unobench.writer import BenchWriter, encode_instance_map

    imap = np.arange(12, dtype=np.int32).reshape(3, 4) % 3
    rec = Record(layout.image_file(layout.IMAGES_SOM, 5), 5, 2, "sys", "Which object?", "<answer>[1]</answer>")
    gt = [{"image_id": 5, "scene_id": "s", "view_id": 0, "query_object": 2, "top_objects": [1]}]
    writer = BenchWriter(tmp_path, all_folders=False)
    writer.image_file(layout.ANNOTATIONS, 5, encode_instance_map(imap))
    writer.records(layout.records_name("train", "som"), [rec.to_dict()])
    writer.gt("train", gt)
    ub = UnoBench(tmp_path)
    assert ub.records("train", "som")[0]["conversations"][1]["value"] == "<image>\nWhich object?"
    assert ub.examples("train", "som") == [rec] and ub.gt_index("train") == {(5, 2): gt[0]}
    assert np.array_equal(ub.instance_map(5), imap) and not ub.instance_map(5).flags.writeable  # memory-mapped
    assert not (tmp_path / layout.DEPTH).exists()  # no empty depth/ that would promise depth files


def test_mask_loader_by_path_reports_missing_once(tmp_path):
    from unograsp.unobench import MaskLoader

    np.save(tmp_path / "m.npy", np.ones((2, 2), np.int32))
    loader = MaskLoader(max_cached=1)
    assert loader.load(tmp_path / "m.npy").sum() == 4 and loader.load(tmp_path / "m.npy") is not None
    assert loader.loads == 1  # the second lookup came from the cache
    assert loader.load(tmp_path / "gone.npy") is None and "missing" in loader.missing[str(tmp_path / "gone.npy")]


def test_versions_name_missing_packages():
    from unograsp.versions import versions

    got = versions(["numpy", "no-such-package-unograsp"])
    assert got["python"] and got["numpy"] == np.__version__ and got["no-such-package-unograsp"] is None
    assert "no-such-package-unograsp" not in versions(["no-such-package-unograsp"], with_missing=False)


_RNG = np.random.default_rng(7)
_MAP = _RNG.integers(-3, 40, size=(5, 7))


@pytest.mark.parametrize("array", [
    _MAP.astype(np.uint8),  # the common map
    _MAP.astype(">i4"),  # big-endian, signed: negative ids read as numpy reads them
    _MAP.astype("<i2"),
    np.asfortranarray(_MAP.astype(np.int64)),  # Fortran order: element (y, x) sits elsewhere in the file
    _MAP > 20,  # a boolean map reads as 0/1, as the arrays do
])
def test_pixel_maps_read_what_the_arrays_hold(tmp_path, array):
    from unograsp.unobench import MaskLoader

    np.save(tmp_path / "m.npy", array)
    whole = MaskLoader().load(tmp_path / "m.npy")
    view = MaskLoader(by_pixel=True).load(tmp_path / "m.npy")
    assert type(view).__name__ == "PixelMap" and view.shape == whole.shape and view.dtype == whole.dtype
    got = [[view.item(y, x) for x in range(7)] for y in range(5)]
    assert got == whole.tolist() and view[2, 3] == whole[2, 3]
    assert np.array_equal(np.asarray(view), whole) and np.array_equal(view[1:3], whole[1:3])
    with pytest.raises(IndexError):
        view.item(5, 0)


@pytest.mark.parametrize("make", [
    lambda p: p.write_bytes(np.lib.format.magic(1, 0) + b"\x10\x00{'descr': '|u1'"),  # header cut short
    lambda p: p.write_bytes(open_npy(np.ones((40, 40), np.uint8))[:-100]),  # data cut short
    lambda p: p.write_bytes(b""),  # empty file
    lambda p: np.save(p, np.ones((2, 2, 2), np.uint8)),  # not 2-D
    lambda p: np.save(p, np.ones((2, 2), np.float32)),  # not integers
    lambda p: np.save(p, np.ones((0, 4), np.uint8)),  # no pixels: the array path returns it
    lambda p: p.mkdir(),  # a folder
])
def test_pixel_maps_refuse_what_the_arrays_refuse(tmp_path, make):
    from unograsp.unobench import MaskLoader

    make(tmp_path / "m.npy")
    whole, by_pixel = MaskLoader(), MaskLoader(by_pixel=True)
    a, b = whole.load(tmp_path / "m.npy"), by_pixel.load(tmp_path / "m.npy")
    assert whole.missing == by_pixel.missing  # the same words for the same fault
    assert (a is None) == (b is None) and (a is None or np.array_equal(np.asarray(b), a))


def open_npy(array) -> bytes:
    import io

    buf = io.BytesIO()
    np.save(buf, array)
    return buf.getvalue()
