"""The official protocol against the released evaluators' rules, on hand-made cases and a generated messy case.

The hand-made tables hold expectations derived by reading the released
``evaluate_som.py`` / ``evaluate_nlp.py``; they always run. The differential
tests run the released scripts themselves as the reference on a seeded
messy case; they need those scripts (a local mirror of tev-fbk/UnoGrasp or
``$UNOGRASP_RELEASED_EVAL``) and editdistance, and are skipped without them.
"""

from __future__ import annotations

import contextlib
import io
import json

import numpy as np
import pytest

from unograsp import traces
from unograsp.evaluation.evaluate import GROUPS, METRICS, evaluate
from unograsp.evaluation.readers import MaskLoader, load_gt, load_predictions
from unograsp.testing import messy, released


def _gt(image_id, target, paths, difficulty="Easy", **extra):
    return {"image_id": image_id, "query_object": target, "occlusion_paths": paths,
            "top_objects": sorted({p[0] for p in paths}), "new_difficulty": difficulty, **extra}


def _maps(tmp_path):
    """image 1: a 4 x 12 strip, object k at column k (1..10); image 2 has no map."""
    imap = np.zeros((4, 12), dtype=np.int32)
    imap[:, 1:11] = np.arange(1, 11)
    (tmp_path / "annotations").mkdir(exist_ok=True)
    np.save(tmp_path / "annotations" / "image_000001.npy", imap)
    return MaskLoader(tmp_path / "annotations")


# (setting, GT rows, prediction records, expected per-query (image_id, target) -> (answer, paths), extra checks)
RECORD_RULES = [
    # SoM: a record without model_output is the empty output: answer [], paths [[target]] (no think)
    ("som", [_gt(1, 2, [[4, 2]])], [{"image_id": 1, "query_object": 2}], {(1, 2): ([], [[2]])}),
    # the image id may come from the image path alone; extra fields are ignored
    ("som", [_gt(1, 2, [[4, 2]])],
     [{"image": "images_som/image_000001.png", "query_object": 2, "model_output": "<answer>[4]</answer>",
       "latency_s": 3.2, "reasoner": {"name": "x"}}], {(1, 2): ([4], [[2]])}),
    # a GT row without image_id is keyed by its image path too
    ("som", [{"image": "images/image_000001.png", "query_object": 2, "occlusion_paths": [[4, 2]]}],
     [{"image_id": 1, "query_object": 2, "model_output": "<answer>[4]</answer>"}], {(1, 2): ([4], [[2]])}),
    # duplicates: the last prediction of a key is used
    ("som", [_gt(1, 2, [[4, 2]])],
     [{"image_id": 1, "query_object": 2, "model_output": "<answer>[4]</answer>"},
      {"image_id": 1, "query_object": 2, "model_output": "<answer>[5]</answer>"}], {(1, 2): ([5], [[2]])}),
    # string ids in the prediction are int()ed as the released tools do
    ("som", [_gt(1, 2, [[4, 2]])], [{"image_id": "1", "query_object": "2", "model_output": "<answer>[4]</answer>"}],
     {(1, 2): ([4], [[2]])}),
    # NLP: a missing map makes every point a miss: answer [], a relation path of misses [0]
    ("nlp", [_gt(2, 2, [[4, 2]])],
     [{"image_id": 2, "query_object": 2,
       "model_output": "<think>a at (2, 0) is occluded by b at (4, 0).</think><answer>[<points 4 0>b</points>]</answer>"}],
     {(2, 2): ([], [[0]])}),
    # NLP: no think gives no paths (SoM would give [[target]])
    ("nlp", [_gt(1, 2, [[4, 2]])], [{"image_id": 1, "query_object": 2,
                                     "model_output": "<answer>[<points 4 0>b</points>]</answer>"}],
     {(1, 2): ([4], [])}),
]


@pytest.mark.parametrize("setting, gt, preds, expected", RECORD_RULES)
def test_record_rules(tmp_path, setting, gt, preds, expected):
    loader = _maps(tmp_path) if setting == "nlp" else None
    res = evaluate(gt, preds, setting, "official", instance_map_loader=loader)
    got = {(q["image_id"], q["query_object"]): (q["answer"], q["paths"]) for q in res["queries"]}
    assert got == expected


def test_nlp_groups_single_step_paths_as_no_occ_and_counts_every_point(tmp_path):
    # GT paths all of length 1 make No-Occ whatever the label (NLP only); points are counted over every
    # record with an image id, also one that joins no GT query and a superseded duplicate
    gt = [_gt(1, 3, [[3]], "Hard"), _gt(1, 2, [[4, 2]], "Medium")]
    preds = [{"image_id": 1, "query_object": 3, "model_output": "<answer>[<points 3 0>c</points>]</answer>"},
             {"image_id": 1, "query_object": 3, "model_output": "<answer>[<points 3 0>c</points>]</answer>"},
             {"image_id": 1, "query_object": 9, "model_output": "<answer>[<points 0 0>c</points>]</answer>"},
             {"image_id": 1, "model_output": "<answer>[<points 11 0>c</points>]</answer>"}]
    off = evaluate(gt, preds, "nlp", "official", instance_map_loader=_maps(tmp_path))
    assert [off["groups"][g]["n"] for g in GROUPS] == [1, 0, 0, 0]
    assert off["points"] == {"parsed": 4, "hits": 2, "misses": 2}
    som = evaluate(gt, [{**p, "model_output": "<answer>[3]</answer>"} for p in preds[:1]], "som", "official")
    assert som["groups"]["Hard"]["n"] == 1  # SoM keeps the label


def test_real_split_offset(tmp_path):
    # the released --dataset_type real adds 372 to x before the lookup: (0, 0) reads column 372
    imap = np.zeros((2, 400), dtype=np.int32)
    imap[:, 372] = 5
    (tmp_path / "annotations").mkdir()
    np.save(tmp_path / "annotations" / "image_000001.npy", imap)
    gt = [_gt(1, 2, [[5, 2]])]
    preds = [{"image_id": 1, "query_object": 2, "model_output": "<answer>[<points 0.4 0>x</points>]</answer>"}]
    for real, answer in ((True, [5]), (False, [])):
        res = evaluate(gt, preds, "nlp", "official", instance_map_loader=MaskLoader(tmp_path / "annotations"),
                       real_crop=real)
        assert res["queries"][0]["answer"] == answer


@pytest.mark.parametrize("protocol", ["official", "strict"])
@pytest.mark.parametrize("setting", ["som", "nlp"])
def test_per_query_records_average_to_the_table(tmp_path, setting, protocol):
    # on the messy case, each group's mean of each metric over the records is the table's figure
    case = messy.make_case(3, 30, safe=False)
    case.write(tmp_path)
    gt = load_gt(tmp_path / "GT.json")
    loaded = load_predictions(tmp_path / f"{setting}.jsonl")
    res = evaluate(gt, loaded.records, setting, protocol,
                   instance_map_loader=MaskLoader(tmp_path / "annotations") if setting == "nlp" else None)
    assert len(res["queries"]) == res["coverage"]["scored"]
    for g in GROUPS:
        rows = [q for q in res["queries"] if q["group"] == g]
        assert len(rows) == res["groups"][g]["n"]
        for m in METRICS:
            want = res["groups"][g][m]
            assert (want is None and not rows) or float(np.mean([q[m] for q in rows])) == want
    json.dumps(res["queries"])  # plain JSON types only


# ---------------------------------------------------------------- the released scripts as the reference

_FOLDER = None


def _released(tmp_path_factory):
    global _FOLDER
    why = released.why_not_runnable()
    if why:
        pytest.skip(why)
    if _FOLDER is None:
        _FOLDER = released.find_scripts(tmp_path_factory.mktemp("released")) or False
    if not _FOLDER:
        pytest.skip("the released evaluators are not available (no mirror, no $UNOGRASP_RELEASED_EVAL)")
    return _FOLDER


def _has_reference() -> bool:
    import os
    from pathlib import Path

    given = os.environ.get("UNOGRASP_RELEASED_EVAL")
    return bool(given) or Path(os.environ.get("UNOGRASP_RELEASED_MIRROR", released._MIRROR)).exists()


needs_reference = pytest.mark.skipif(not _has_reference() or released.why_not_runnable() is not None,
                                     reason="the released evaluators or their dependencies are not available")


@needs_reference
@pytest.mark.parametrize("real", [False, True])
def test_messy_case_figures_equal_the_released_tools(tmp_path, tmp_path_factory, real):
    # ~2,000 queries (250 images x 8 objects), every printed figure of both tools equal
    folder = _released(tmp_path_factory)
    case = messy.make_case(11 + real, 250 if not real else 40, size=(420, 48) if real else (64, 48))
    case.write(tmp_path)
    gt = load_gt(tmp_path / "GT.json")
    for setting in ("som", "nlp"):
        loaded = load_predictions(tmp_path / f"{setting}.jsonl")
        ours = released.our_figures(evaluate(
            gt, loaded.records, setting, "official", real_crop=real,
            instance_map_loader=MaskLoader(tmp_path / "annotations") if setting == "nlp" else None))
        theirs = released.run(folder, setting, tmp_path / f"{setting}.jsonl", tmp_path / "GT.json",
                              tmp_path / "annotations", real)
        assert len(theirs) >= (26 if setting == "som" else 30)
        assert released.differences(ours, theirs) == []


@needs_reference
def test_messy_outputs_parse_as_the_released_tools(tmp_path, tmp_path_factory):
    # output by output: the same answer set, paths and point counts as the released parsing functions
    folder = _released(tmp_path_factory)
    som, nlp = released.load_module(folder, "som"), released.load_module(folder, "nlp")
    case = messy.make_case(5, 150)
    case.write(tmp_path)
    zero = np.zeros((1, 1), np.int32)
    n = 0
    for rec_som, rec_nlp in zip(case.som, case.nlp):
        if "model_output" not in rec_som or "image_id" not in rec_nlp or rec_nlp["image_id"] not in case.maps:
            continue
        text, target = rec_som["model_output"], rec_som["query_object"]
        ours = traces.parse_som(text, target)
        assert (set(ours.answer), ours.paths) == (set(som.extract_answer_list(text)),
                                                  som.parse_think_paths(text, target)), text
        text, iid = rec_nlp["model_output"], rec_nlp["image_id"]
        imap = zero if iid in case.missing_maps else case.maps[iid]
        ours = traces.parse_nlp(text, target, imap)
        with contextlib.redirect_stdout(io.StringIO()):  # their warnings about missing maps
            ans, h1, m1 = nlp.extract_answer_object_ids(text, iid, str(tmp_path / "annotations"))
            paths, h2, m2 = nlp.parse_think_paths_with_coords(text, iid, str(tmp_path / "annotations"))
        assert (set(ours.answer), ours.paths, ours.points, ours.hits) == (set(ans), paths, h1 + h2 + m1 + m2,
                                                                          h1 + h2), text
        n += 1
    assert n > 1000
