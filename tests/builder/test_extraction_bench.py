"""``build --truth extraction``: a bench labelled by the lift executor's extraction truth.

Two generated robot-ready scenes are built twice (image and extraction truth); the extraction bench's GT
must be what the robot's own truth (``robot.truths.ExtractionState`` over a ``SimRobot``) says for every
query, its agreement counts must match the image graph of the same views, and eval, infer and
``train learned`` must run on it unchanged. MuJoCo runs in child processes only (tests/conftest.py).
"""

from __future__ import annotations

import json
import shutil
import textwrap

import pytest

from support import gl_problem, robot_scenes, run_cli

pytestmark = [pytest.mark.slow, pytest.mark.sim,
              pytest.mark.skipif(gl_problem() is not None, reason="needs MuJoCo and a headless GL")]


@pytest.fixture(scope="module")
def benches(tmp_path_factory):
    """(scenes, image bench, extraction bench, the extraction build's stderr) of two robot-ready scenes."""
    root = tmp_path_factory.mktemp("extraction")
    scenes = robot_scenes(root, n=2, seed=4, objects="14-18")  # piles dense enough for edges in both splits
    out = {}
    for truth in ("image", "extraction"):
        proc = run_cli("build", "--scenes", str(scenes), "--out", str(root / truth), "--split", "1:0:1",
                       "--truth", truth, timeout=600)
        assert proc.returncode == 0, proc.stderr
        out[truth] = proc.stderr
    return scenes, root / "image", root / "extraction", out["extraction"]


def _gt(bench):
    return [r for s in ("train", "val", "test") for r in json.loads((bench / f"{s}_GT.json").read_text())]


def test_gt_is_the_robots_extraction_truth(benches):
    scenes, _, ext, _ = benches
    rows = _gt(ext)
    assert rows
    # The robot's truth, computed here without the builder: the same SimRobot and ExtractionState the
    # loop uses, each object's probe from a scratch copy of the stored state.
    script = textwrap.dedent("""
        import json, sys
        from unograsp.robot import truths
        from unograsp.robot.sim import SimRobot
        out = {}
        for scene, targets in json.loads(sys.argv[1]).items():
            robot = SimRobot(sys.argv[2] + "/" + scene, executor="lift")
            def probe(oid):
                saved = robot.save()
                try:
                    return robot.extract(oid, None)
                finally:
                    robot.restore(saved)
            state = truths.ExtractionState(truths.Context(None, None, None, 0, probe=probe))
            for t in targets:
                tr = state.of(t)
                out[f"{scene}/{t}"] = [sorted(tr.tops), sorted(tr.ancestors), tr.difficulty, tr.k_min, tr.k_max]
        print(json.dumps(out))
    """)
    targets: dict[str, list[int]] = {}
    for r in rows:
        targets.setdefault(r["scene_id"], []).append(int(r["query_object"]))
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-c", script, json.dumps(targets), str(scenes)], capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    robot = json.loads(proc.stdout)
    for r in rows:
        t = int(r["query_object"])
        ancestors = sorted({n for p in r["occlusion_paths"] for n in p} - {t})
        got = [sorted(r["top_objects"]), ancestors, r["new_difficulty"], r["k_min"], r["k_max"]]
        assert got == robot[f"{r['scene_id']}/{t}"], (r["scene_id"], t)


def test_agreement_is_printed_written_and_matches_the_image_graph(benches):
    from unograsp.obstruction import compute_graph
    from unograsp.query import ViewQueries
    from unograsp.scene import load_scene

    scenes, img, ext, stderr = benches
    truth = json.loads((ext / "meta_data" / "truth.json").read_text())
    a = truth["agreement"]
    assert truth["truth"] == "extraction" and truth["executor"] == "lift"
    assert "image vs extraction truth:" in stderr and f"level differs on {a['levels_differ']} of" in stderr
    config = json.loads((ext / "build_config.json").read_text())
    assert config["config"]["truth"] == "extraction" and config["summary"]["truth_agreement"] == a
    assert "--truth" in config["command"] and "mujoco" in config["versions"]
    # Recount the levels from the masks: every query of the bench, against its view's image graph.
    image_level = {}
    for d in sorted(scenes.iterdir()):
        if not (d / "DONE").is_file():
            continue
        for v in load_scene(d, with_rgb=False).views:
            q = ViewQueries(compute_graph(v, min_edge_ratio=0.01))
            for t in v.object_ids:
                try:
                    image_level[(d.name, t)] = q.query(t).difficulty
                except ValueError:
                    image_level[(d.name, t)] = "cyclic"
    rows = _gt(ext)
    differ = sum(image_level[(r["scene_id"], r["query_object"])] != r["new_difficulty"] for r in rows)
    assert a["queries_compared"] == len(rows) and a["levels_differ"] == differ
    assert sum(a["level_changes"].values()) == differ
    # The image edges of the compared objects split into confirmed and not confirmed.
    def edges(bench):
        return {(r["scene_id"], r["obj2"], r["obj1"]) for r in
                json.loads((bench / "meta_data" / "obs_information.json").read_text())}

    image_edges, ext_edges = edges(img), edges(ext)
    image_config = json.loads((img / "build_config.json").read_text())
    image_summary = image_config["summary"]
    assert image_summary["views_out"] == config["summary"]["views_out"], "these scenes have no image cycle"
    assert a["edges_confirmed"] == len(image_edges & ext_edges)
    assert a["edges_confirmed"] + a["extraction_edges_image_misses"] == len(ext_edges)
    # The pictures are the image bench's: only the labels differ.
    for folder in ("images", "images_som", "annotations", "depth"):
        files = sorted(p.name for p in (img / folder).iterdir())
        assert files and sorted(p.name for p in (ext / folder).iterdir()) == files
        assert all((ext / folder / f).read_bytes() == (img / folder / f).read_bytes() for f in files)
    # the image bench (the default) names no truth: its files are those of a build before the choice
    assert not (img / "meta_data" / "truth.json").exists() and "truth" not in image_config["config"]


def test_eval_infer_and_train_learned_run_on_it(benches, tmp_path):
    _, _, ext, _ = benches
    gt = ext / "test_GT.json"
    assert json.loads(gt.read_text()), "the test split has queries"
    # the oracle reads this bench's answers: it scores 100 under its own truth
    pred = tmp_path / "oracle_som.jsonl"
    proc = run_cli("infer", "--bench", str(ext), "--split", "test", "--setting", "som", "--reasoner", "oracle",
                   "--out", str(pred), "--quiet")
    assert proc.returncode == 0, proc.stderr
    report = tmp_path / "oracle.json"
    proc = run_cli("eval", "--pred", str(pred), "--gt", str(gt), "--json", str(report), "--quiet")
    assert proc.returncode == 0, proc.stderr
    scores = json.loads(report.read_text())
    assert scores["coverage"]["scored"] == len(json.loads(gt.read_text()))
    assert all(g["SR-F1"] == pytest.approx(1.0) for g in scores["groups"].values() if g["n"])
    # a small learned model trained on the extraction labels, then read back by infer and eval
    model = tmp_path / "m.json"
    proc = run_cli("train", "learned", "--bench", str(ext), "--out", str(model), "--trees", "10", "--quiet")
    assert proc.returncode == 0, proc.stderr
    pred = tmp_path / "learned_som.jsonl"
    proc = run_cli("infer", "--bench", str(ext), "--split", "test", "--setting", "som", "--reasoner", "learned",
                   "--model", str(model), "--out", str(pred), "--quiet")
    assert proc.returncode == 0, proc.stderr
    proc = run_cli("eval", "--pred", str(pred), "--gt", str(gt), "--quiet")
    assert proc.returncode == 0, proc.stderr


def _not_ready(scenes, tmp_path):
    """A copy of the scenes whose first scene says it was not made --robot-ready."""
    copy = tmp_path / "not_ready"
    shutil.copytree(scenes, copy)
    first = sorted(p for p in copy.iterdir() if (p / "DONE").is_file())[0]
    doc = json.loads((first / "scene.json").read_text())
    doc["meta"]["config"]["robot_ready"] = False
    (first / "scene.json").write_text(json.dumps(doc))
    return copy, first.name


@pytest.mark.parametrize("case", [
    # scenes not made --robot-ready: the first one is named
    "not_ready",
    # an image bench rebuilt under the extraction truth: refused, naming the truth it holds
    "other_truth",
    # an extraction bench rebuilt under the image truth (the default): refused the same way
    "other_truth_back",
    # a stopped extraction build (its partial mark only) restarted under the image truth
    "stopped_other_truth",
    # MetaGraspNet scenes cannot be rebuilt in a simulator
    "metagraspnet",
])
def test_refusals_are_one_line_and_exit_2(benches, tmp_path, case):
    scenes, img, ext, _ = benches
    before = None
    if case == "not_ready":
        copy, name = _not_ready(scenes, tmp_path)
        argv, expect = ["--scenes", str(copy), "--out", str(tmp_path / "b"), "--truth", "extraction"], name
    elif case == "other_truth":
        out = tmp_path / "b"
        shutil.copytree(img, out)
        before = (out / "test_GT.json").read_bytes()
        argv, expect = ["--scenes", str(scenes), "--out", str(out), "--truth", "extraction"], "the image truth"
    elif case == "other_truth_back":
        out = tmp_path / "b"
        shutil.copytree(ext, out)
        before = (out / "test_GT.json").read_bytes()
        argv, expect = ["--scenes", str(scenes), "--out", str(out)], "the extraction truth"
    elif case == "stopped_other_truth":
        from unograsp.builder.build import PARTIAL_MARK

        out = tmp_path / "b"
        out.mkdir()
        (out / PARTIAL_MARK).write_text(json.dumps({"format": "unograsp-bench/1", "command": [],
                                                    "truth": "extraction"}))
        argv, expect = ["--scenes", str(scenes), "--out", str(out)], "the extraction truth"
    else:
        argv, expect = ["--scenes", str(scenes), "--out", str(tmp_path / "b"), "--source", "metagraspnet",
                        "--truth", "extraction"], "MetaGraspNet"
    proc = run_cli("build", *argv, "--quiet")
    err = proc.stderr.strip()
    assert proc.returncode == 2 and len(err.splitlines()) == 1 and expect in err and "Traceback" not in err, err
    if before is not None:  # the earlier bench is left whole
        assert (tmp_path / "b" / "test_GT.json").read_bytes() == before
