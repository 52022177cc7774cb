"""Answers given in a segmenter's ids are judged in object ids, on a bench as in the robot.

A bench built from degraded observations gives the reasoners a segmenter's
map: a merged segment, a split part or a segmenter's own numbering is not an
object id. ``eval`` maps SoM answers back through the bench's segments
(``meta_data/perception.json``) with the robot's rule
(:func:`unograsp.sim.segmenter.object_ids`), and ``infer`` asks a reasoner
that reads the map about the target's segment.
"""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from unograsp import cli
from unograsp.evaluation.evaluate import OFFICIAL, evaluate
from unograsp.runs import write_json_atomic
from unograsp.sim.perception import segments_to_json
from unograsp.sim.segmenter import degrade_instances

# One image: target 1 is under 2 and 3 (both tops); 4 stands apart.
GT = [{"image_id": 0, "scene_id": "s", "view_id": 0, "query_object": 1, "occlusion_paths": [[2, 1], [3, 1]],
       "top_objects": [2, 3], "depends_on": [2, 3], "k_min": 1, "k_max": 1, "num_paths": 2,
       "new_difficulty": "Easy"}]


def _answer(ids, paths):
    think = " ".join(f"Object {p[0]} occludes object {p[1]}." for p in paths)
    return f"<think>{think}</think><answer>[{', '.join(map(str, ids))}]</answer>"


@pytest.mark.parametrize("segments,ids,paths,expect", [
    (None, [2, 3], [[2, 1], [3, 1]], 1.0),                       # no mapping: object ids as they are
    ({1: (1,), 2: (2,), 3: (3,), 9: (2,)}, [9, 3], [[9, 1], [3, 1]], 1.0),   # 9 is a split part of 2
    ({11: (1,), 12: (2,), 13: (3,)}, [12, 13], [[12, 11], [13, 11]], 1.0),  # relabelled: 11 is the target
    ({11: (1,), 12: (2,), 13: (3,)}, [2, 3], [[2, 1], [3, 1]], 1.0),  # ids of no segment stay (read off the marks)
    ({11: (1,), 12: (2,), 13: (3,)}, [11], [], 0.0),               # the target's own segment: the target, wrong
    ({1: (1,), 3: (3, 2)}, [3], [[3, 1]], 2 / 3),                # 2 merged into 3: only 3 can be named
    ({1: (1,), 2: (2,), 3: (3,), 9: (2,)}, [9, 2], [[9, 1]], 2 / 3),         # both parts of 2: named once
])
def test_som_answers_in_segment_ids_are_scored_as_object_ids(segments, ids, paths, expect):
    pred = [{"image_id": 0, "query_object": 1, "model_output": _answer(ids, paths)}]
    res = evaluate(GT, pred, "som", OFFICIAL, per_query=True,
                   segments=None if segments is None else {0: segments}.get)
    assert res["queries"][0]["SR-F1"] == pytest.approx(expect, abs=1e-6)


@pytest.fixture(scope="module")
def benches(tmp_path_factory):
    """An ideal drawn bench and a copy whose observed map is the same map under a segmenter's own ids."""
    from support import drawn_bench

    root = tmp_path_factory.mktemp("segment_ids")
    ideal = drawn_bench(root, 6, (5, 9), (120, 160))
    relabelled = root / "relabelled"
    shutil.copytree(ideal, relabelled)
    (relabelled / "observed_annotations").mkdir()
    images = {}
    for f in sorted((ideal / "annotations").glob("image_*.npy")):
        i = int(f.stem.split("_")[1])
        seg, mapping = degrade_instances("ideal", np.load(f), None, None, seed=i, relabel=True)
        np.save(relabelled / "observed_annotations" / f.name, seg)
        images[str(i)] = {"perception": "ideal", "segments": segments_to_json(mapping)}
    write_json_atomic(relabelled / "meta_data" / "perception.json", {"perception": ["ideal"], "images": images})
    return ideal, relabelled


def _balanced(bench, split, reasoner, out):
    pred, res = out / f"{bench.name}_{reasoner}.jsonl", out / f"{bench.name}_{reasoner}.json"
    assert cli.main(["infer", "--bench", str(bench), "--split", split, "--setting", "som", "--reasoner", reasoner,
                     "--out", str(pred), "--quiet"]) == 0
    assert cli.main(["eval", "--pred", str(pred), "--gt", str(bench / f"{split}_GT.json"), "--json", str(res),
                     "--quiet"]) == 0
    return json.loads(res.read_text())["balanced_sr_f1"], [json.loads(x) for x in pred.read_text().splitlines()]


@pytest.mark.parametrize("reasoner", [
    "geometric",  # reads the segmenter's map: asked about the target's segment, answers in segments
    "oracle",     # answers from the GT in object ids: no segment id to map
])
def test_a_segmenters_own_ids_change_nothing_in_infer_and_eval(benches, tmp_path, reasoner):
    ideal, relabelled = benches
    split = "train" if (ideal / "train_GT.json").read_text().strip() not in ("", "[]") else "test"
    a, _ = _balanced(ideal, split, reasoner, tmp_path)
    b, preds = _balanced(relabelled, split, reasoner, tmp_path)
    assert b == pytest.approx(a, abs=1e-9) and a > 0.5
    if reasoner == "geometric":  # its answers really are in the segmenter's ids (every one above the objects')
        shown = [int(t) for p in preds for t in p["model_output"].split("<answer>[")[1].split("]")[0].split(",")
                 if t.strip()]
        objects = {int(k) for row in json.loads((ideal / f"{split}_GT.json").read_text()) for k in
                   [row["query_object"]]}
        assert shown and min(shown) > max(objects)


@pytest.mark.parametrize("content", [
    "{not json",                                                        # not JSON at all
    json.dumps({"images": {"0": {"segments": {"x": [1]}}}}),            # a segment id that is no integer
    json.dumps({"images": {"0": {"segments": {"3": "one"}}}}),          # object ids that are no list
])
def test_a_damaged_perception_file_beside_the_gt_is_one_line_and_exit_2(benches, tmp_path, capsys, content):
    _, relabelled = benches
    bench = tmp_path / "bench"
    shutil.copytree(relabelled, bench)
    (bench / "meta_data" / "perception.json").write_text(content)
    pred = tmp_path / "p.jsonl"
    pred.write_text(json.dumps({"image_id": 0, "query_object": 1, "model_output": "<answer>[2]</answer>"}) + "\n")
    split = "train" if (bench / "train_GT.json").read_text().strip() not in ("", "[]") else "test"
    capsys.readouterr()
    assert cli.main(["eval", "--pred", str(pred), "--gt", str(bench / f"{split}_GT.json"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "perception.json" in err[0]
