"""`unograsp generate --sensor --segmenter`: the observation beside unchanged labels, and the run's identity.

Two-scene MuJoCo runs at 160x120 in a fresh `unograsp` process (see
test_generate.py for why rendering never enters the pytest process).
"""

import json

import numpy as np
import pytest

from unograsp.scene import iter_scene_dirs, load_scene
from unograsp.sim.sensor import SENSORS, axial_noise_m

from support import gl_problem, run_cli

SMALL = ["--size", "160x120", "--objects", "3-6", "--seed", "11", "--quiet", "--assets", "primitives"]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    if gl_problem() is not None:
        pytest.skip(f"needs MuJoCo and a working headless GL ({gl_problem()})")
    root = tmp_path_factory.mktemp("gen")
    out = {}
    for name, extra in (("ideal", []), ("seen", ["--sensor", "stereo", "--segmenter", "ragged"])):
        proc = run_cli("generate", "--out", str(root / name), "--scenes", "2", *SMALL, *extra)
        assert proc.returncode == 0, proc.stderr
        out[name] = root / name
    return out


@pytest.mark.sim
def test_labels_stay_ideal_and_the_observation_is_stored(runs):
    ideal, seen = runs["ideal"], runs["seen"]
    for d_ideal, d_seen in zip(iter_scene_dirs(ideal), iter_scene_dirs(seen)):
        # Every file of the ideal run is there, byte for byte, except scene.json (which names the perception).
        for p in sorted(d_ideal.iterdir()):
            if p.name != "scene.json":
                assert (d_seen / p.name).read_bytes() == p.read_bytes(), p.name
        meta = json.loads((d_seen / "scene.json").read_text())
        assert meta["meta"]["config"]["sensor"] == "stereo" and meta["meta"]["config"]["segmenter"] == "ragged"
        for v in load_scene(d_seen).views:
            assert v.meta["perception"] == "stereo+ragged"
            assert (v.observed_depth == 0).mean() > 0.005          # invalid pixels at least along the edges
            assert (v.observed_instances != v.instance_map).any()  # ragged boundaries
            valid = v.observed_depth > 0
            # The error is the model's noise: at 160x120 (f about 150 px) stereo σ_z reaches centimetres.
            sigma = axial_noise_m(SENSORS["stereo"], v.depth[valid].astype(np.float64), v.intrinsics.fx)
            z_score = (v.observed_depth[valid] - v.depth[valid]) / sigma
            assert 0.7 < z_score.std() < 1.3 and abs(z_score.mean()) < 0.3


@pytest.mark.sim
@pytest.mark.parametrize("extra,same", [
    (["--sensor", "stereo", "--segmenter", "ragged"], True),   # the same perception: a resume keeps the scenes
    (["--sensor", "structured_light", "--segmenter", "ragged"], False),  # another sensor: refused
    ([], False),                                               # ideal: refused too
])
def test_the_perception_is_part_of_the_runs_identity(runs, extra, same):
    proc = run_cli("generate", "--out", str(runs["seen"]), "--scenes", "2", *SMALL, *extra, "--resume")
    if same:
        assert proc.returncode == 0, proc.stderr
    else:
        assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
        assert "another configuration" in proc.stderr


@pytest.mark.parametrize("flag,value", [("--sensor", "lidar"), ("--segmenter", "sam")])
def test_an_unknown_model_is_one_line_and_exit_2(tmp_path, flag, value):
    proc = run_cli("generate", "--out", str(tmp_path / "g"), "--scenes", "1", *SMALL, flag, value)
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1 and value in proc.stderr
