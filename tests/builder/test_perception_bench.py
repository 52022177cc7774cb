"""Observed views through the data flow: scene folder, `build`, `infer`'s requests, and the offline degraded copy.

Drawn scenes with an observation made by the perception models: labels (GT,
marks, annotations/) must stay those of the ideal view, while every
reasoner input comes from the observation.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from unograsp.builder.build import BuildConfig, build
from unograsp.errors import UsageError
from unograsp import infer
from unograsp.infer import build_request, run_identity
from unograsp.scene import load_scene, save_scene
from unograsp.sim.perception import parse_perception, view_seed, with_observation
from unograsp.testing.drawn import random_scene
from unograsp.unobench import layout
from unograsp.unobench.perceive import degrade_bench, is_current
from unograsp.unobench.reader import UnoBench


def _scenes(root, perception):
    p = parse_perception(perception)
    for seed in range(4):
        sc = random_scene(seed, n_objects=(5, 9), shape_hw=(120, 160))
        sc.views = [with_observation(v, p) for v in sc.views]
        save_scene(sc, root / f"drawn_{seed}")
    return root


@pytest.fixture(scope="module")
def benches(tmp_path_factory):
    root = tmp_path_factory.mktemp("perceived")
    out = {}
    for name in ("ideal", "stereo+realistic"):
        scenes = _scenes(root / f"scenes_{name}", name)
        build(BuildConfig(scenes=str(scenes), out=str(root / f"bench_{name}"), seed=1))
        out[name] = (scenes, root / f"bench_{name}")
    return out


def test_the_scene_folder_keeps_the_ideal_view_and_the_observation(benches):
    scenes, _ = benches["stereo+realistic"]
    view = load_scene(scenes / "drawn_0").views[0]
    ideal = random_scene(0, n_objects=(5, 9), shape_hw=(120, 160)).views[0]
    assert np.array_equal(view.instance_map, ideal.instance_map)          # labels: the ideal map
    assert view.observed_depth is not None and view.observed_instances is not None
    assert (view.observed_depth == 0).any()
    assert view.meta["perception"] == "stereo+realistic"
    meta = json.loads((scenes / "drawn_0" / "scene.json").read_text())["views"][0]
    assert meta["files"]["observed_depth"] == "view_0_observed_depth.png"
    # The stored observation is the one the seed of (scene, view) gives.
    again = with_observation(ideal, parse_perception("stereo+realistic"), view_seed(ideal.scene_id, 0))
    assert np.array_equal(again.observed_instances, view.observed_instances)


def test_build_writes_labels_from_the_ideal_view_and_the_observation_beside_them(benches):
    _, ideal_bench = benches["ideal"]
    _, bench = benches["stereo+realistic"]
    # Same GT, records and annotations as the ideal bench: perception never touches labels.
    for name in ("test_GT.json", "train_GT.json", "train_som.jsonl", f"{layout.META}/{layout.NAMES_FILE}"):
        assert (bench / name).read_bytes() == (ideal_bench / name).read_bytes(), name
    for p in sorted((ideal_bench / layout.ANNOTATIONS).iterdir()):
        assert (bench / layout.ANNOTATIONS / p.name).read_bytes() == p.read_bytes()
    assert not (ideal_bench / layout.OBSERVED_DEPTH).exists()
    assert not (ideal_bench / layout.META / layout.PERCEPTION_FILE).exists()
    meta = json.loads((bench / layout.META / layout.PERCEPTION_FILE).read_text())
    assert meta["perception"] == ["stereo+realistic"]
    ub = UnoBench(bench)
    for iid in ub.image_ids:
        assert ub.observed_instance_map(iid).shape == ub.instance_map(iid).shape
        assert (ub.observed_depth(iid) == 0).any() and not (ub.depth(iid) == 0).any()


def test_infer_requests_carry_the_observation_and_its_identity_differs(benches):
    _, ideal_bench = benches["ideal"]
    _, bench = benches["stereo+realistic"]
    ub = UnoBench(bench)
    rec = json.loads((bench / "train_som.jsonl").read_text().splitlines()[0])
    req = build_request(ub, rec, "som", frozenset({"depth", "instance_map"}))
    iid = int(rec["image_id"])
    assert np.array_equal(req.depth, ub.observed_depth(iid))
    assert np.array_equal(req.instance_map, ub.observed_instance_map(iid))
    ideal_req = build_request(UnoBench(ideal_bench), rec, "som", frozenset({"depth"}))
    assert np.array_equal(ideal_req.depth, UnoBench(ideal_bench).depth(iid))
    a = run_identity(ideal_bench, "train", "som", "geometric", {})
    b = run_identity(bench, "train", "som", "geometric", {})
    assert a != b and "observed files" in b["bench_files"] and "observed files" not in a["bench_files"]
    # how a merged-away target is asked is part of a degraded bench's identity (an older file is not resumed
    # into a newer run), and an ideal bench's identity has no such key (its old files still resume)
    assert b["segment_questions"] == infer.TARGET_SEGMENT_RULE and "segment_questions" not in a


@pytest.mark.parametrize("perception,folders", [
    ("stereo", {layout.OBSERVED_DEPTH}),                               # depth only
    ("ragged", {layout.OBSERVED_ANNOTATIONS}),                         # instance map only
    ("structured_light+realistic", set(layout.OBSERVED_FOLDERS)),      # both
])
def test_degrading_a_built_bench_offline(benches, tmp_path, perception, folders):
    _, ideal_bench = benches["ideal"]
    out = tmp_path / "copy"
    result = degrade_bench(ideal_bench, out, perception)
    assert result["images"] == len(UnoBench(ideal_bench).image_ids)
    assert {f for f in layout.OBSERVED_FOLDERS if (out / f).is_dir()} == folders
    assert (out / "test_GT.json").read_bytes() == (ideal_bench / "test_GT.json").read_bytes()
    assert is_current(out, ideal_bench.resolve(), parse_perception(perception).name)
    first = {p.name: p.read_bytes() for f in folders for p in (out / f).iterdir()}
    degrade_bench(ideal_bench, out, perception)  # an earlier copy is replaced, with the same bytes
    assert first == {p.name: p.read_bytes() for f in folders for p in (out / f).iterdir()}
    assert not is_current(out, ideal_bench.resolve(), "stereo+ragged")


@pytest.mark.parametrize("where", [
    "inside",      # the copy would sit inside the source
    "same",        # the copy would overwrite the source
    "foreign",     # a folder with other files in it
])
def test_degrade_refuses_folders_it_must_not_write(benches, tmp_path, where):
    _, ideal_bench = benches["ideal"]
    out = {"inside": ideal_bench / "copy", "same": ideal_bench, "foreign": tmp_path / "other"}[where]
    if where == "foreign":
        out.mkdir()
        (out / "notes.txt").write_text("mine")
    with pytest.raises(UsageError):
        degrade_bench(ideal_bench, out, "stereo")
    if where == "foreign":
        assert (out / "notes.txt").read_text() == "mine"
