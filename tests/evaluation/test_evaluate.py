"""Grouping, protocols, joins and malformed input of unograsp.evaluation.evaluate."""

from __future__ import annotations

import json

import numpy as np
import pytest

from unograsp.evaluation.evaluate import OFFICIAL, STRICT, evaluate
from unograsp.evaluation.metrics import set_prf
from unograsp.evaluation.readers import MaskLoader, load_gt, load_predictions
from unograsp.unobench.layout import ANNOTATIONS
from unograsp.unobench.writer import BenchWriter, encode_instance_map
from unograsp.traces import write_nlp, write_som

PERFECT = set_prf([1], [1])[2]  # the epsilon F1 of a perfect match, 0.999999985...


def gt_row(image_id, target, paths, difficulty):
    return {"image_id": image_id, "scene_id": "s", "view_id": 0, "query_object": target,
            "occlusion_paths": paths, "top_objects": sorted({p[0] for p in paths}),
            "depends_on": [], "k_min": min(len(p) for p in paths) - 1, "k_max": max(len(p) for p in paths) - 1,
            "num_paths": len(paths), "new_difficulty": difficulty}


def pred(image_id, target, text):
    return {"index": 0, "image": f"images_som/image_{image_id:06d}.png", "image_id": image_id,
            "query_object": target, "human": "<image>\nq", "model_output": text}


# Three groups filled, Hard empty.
GT = [
    gt_row(1, 1, [[1]], "No-Occ"),
    gt_row(1, 2, [[5, 4, 2]], "Medium"),
    gt_row(2, 3, [[6, 3], [7, 3]], "Medium"),
    gt_row(2, 4, [[6, 4]], "Easy"),
]


def perfect(row):
    return pred(row["image_id"], row["query_object"], write_som(row["occlusion_paths"]))


def test_balanced_sr_f1_counts_an_empty_group_as_zero():
    res = evaluate(GT, [perfect(r) for r in GT], "som", STRICT)
    assert res["groups"]["Hard"] == {"n": 0, "SR-P": None, "SR-R": None, "SR-F1": None,
                                     "OP": None, "OR": None, "F1_rel": None, "MP_NED": None, "ci95": None}
    assert res["groups"]["Medium"]["n"] == 2 and res["groups"]["Medium"]["SR-F1"] == 1.0
    # three perfect groups and one empty one: always divided by 4
    assert res["balanced_sr_f1"] == 0.75
    # official: the same, each group's F1 is the epsilon F1 of a perfect match
    off = evaluate(GT, [perfect(r) for r in GT], "som", OFFICIAL)
    two_tops = set_prf([6, 7], [6, 7])[2]  # the epsilon F1 depends on the set size
    assert off["balanced_sr_f1"] == pytest.approx(0.25 * (PERFECT + PERFECT + (PERFECT + two_tops) / 2), abs=1e-15)


def test_schema_keys_and_fractions():
    res = evaluate(GT, [perfect(r) for r in GT], "som", "official")
    assert {"protocol", "setting", "groups", "balanced_sr_f1", "coverage", "parse_failures"} <= set(res)
    assert set(res["groups"]) == {"No-Occ", "Easy", "Medium", "Hard"}
    assert set(res["coverage"]) == {"gt", "predicted", "scored"}
    for g in res["groups"].values():
        # exactly the per-group keys of the --json schema (docs/INTERFACES.md)
        assert set(g) == {"n", "SR-P", "SR-R", "SR-F1", "OP", "OR", "F1_rel", "MP_NED", "ci95"}
        assert all(v is None or 0.0 <= v <= 1.0 for k, v in g.items() if k not in ("n", "ci95"))
        # the SR-F1 interval holds the group's SR-F1
        assert g["ci95"] is None or g["ci95"][0] <= g["SR-F1"] <= g["ci95"][1]
    lo, hi = res["balanced_sr_f1_ci95"]
    assert lo <= res["balanced_sr_f1"] <= hi
    assert res["protocol"] == "official" and res["setting"] == "som"
    assert isinstance(res["parse_failures"], int) and 0.0 <= res["balanced_sr_f1"] <= 1.0
    json.dumps(res)  # plain JSON types only


def test_official_skips_missing_prediction_strict_scores_zero():
    preds = [perfect(r) for r in GT[:3]]  # the Easy query (image 2, object 4) has no prediction
    off = evaluate(GT, preds, "som", OFFICIAL)
    strict = evaluate(GT, preds, "som", STRICT)
    # official: skipped, the Easy group is empty
    assert off["coverage"] == {"gt": 4, "predicted": 3, "scored": 3}
    assert off["groups"]["Easy"]["n"] == 0
    # strict: scored as an empty prediction: SR 0 and MP_NED 1
    assert strict["coverage"] == {"gt": 4, "predicted": 3, "scored": 4}
    assert strict["groups"]["Easy"] == {"n": 1, "SR-P": 0.0, "SR-R": 0.0, "SR-F1": 0.0,
                                        "OP": 0.0, "OR": 0.0, "F1_rel": 0.0, "MP_NED": 1.0, "ci95": [0.0, 0.0]}
    assert strict["balanced_sr_f1"] == 0.5


# (prediction text for GT[2] (tops {6, 7}, paths [[6,3],[7,3]]), strict SR-P, SR-R, OP, OR, MP_NED)
PARTIAL_CASES = [
    # right answer set, one path only: pairs 1 of 2, one GT path padded
    (write_som([[6, 3]], answer=[6, 7]), 1.0, 1.0, 1.0, 0.5, 0.5),
    # one right top and one wrong top, both paths written
    (write_som([[6, 3], [9, 3]]), 0.5, 0.5, 0.5, 0.5, 0.25),
    # answer only, no think: strict reads no paths (official would use [[target]])
    (write_som([[6, 3], [7, 3]], think=False), 1.0, 1.0, 0.0, 0.0, 1.0),
]


@pytest.mark.parametrize("text, sp, sr, op, orr, mp", PARTIAL_CASES)
def test_partial_predictions_hand_computed(text, sp, sr, op, orr, mp):
    g = evaluate([GT[2]], [pred(2, 3, text)], "som", STRICT)["groups"]["Medium"]
    assert (g["SR-P"], g["SR-R"], g["OP"], g["OR"]) == (sp, sr, op, orr)
    assert g["MP_NED"] == pytest.approx(mp, abs=1e-15)


def test_duplicates_official_last_wins_strict_first_wins():
    good, bad = perfect(GT[3]), pred(2, 4, write_som([[9, 4]]))
    for protocol, order, expected in [
        (OFFICIAL, [bad, good], PERFECT),  # released tool: a dict, the later record replaces
        (STRICT, [good, bad], 1.0),        # strict keeps the first and counts the rest
    ]:
        res = evaluate([GT[3]], order, "som", protocol)
        assert res["groups"]["Easy"]["SR-F1"] == pytest.approx(expected, abs=1e-15)
        assert res["duplicates"] == 1


def test_unknown_and_invalid_records_are_counted():
    preds = [
        perfect(GT[0]),
        pred(99, 1, write_som([[1]])),                       # unknown image id
        pred(1, 42, write_som([[42]])),                      # unknown query object on a known image
        {"image_id": 1, "model_output": "<answer>[2]</answer>"},  # no query_object
        {"query_object": 2, "model_output": "x"},            # no image id and no image path
        {"image_id": 2, "query_object": 3},                  # no model_output: official reads "", strict: invalid
        {"image_id": float("inf"), "query_object": 3, "model_output": "x"},  # JSON Infinity as an id
        {"image": ["images_som/image_000002.png"], "query_object": "4",
         "model_output": write_som([[6, 4]])},               # id from the image path, string target: usable
    ]
    for protocol, invalid, predicted in ((OFFICIAL, 3, 3), (STRICT, 4, 2)):
        res = evaluate(GT, preds, "som", protocol)
        assert res["unknown_predictions"] == 2
        assert res["invalid_records"] == invalid
        assert res["coverage"]["predicted"] == predicted


def test_garbage_output_is_a_parse_failure_not_a_crash():
    garbage = "<think>" + "Object 1 is occluded by " * 40_000 + "\x00]]}{" * 10_000  # about 1 MB
    preds = [pred(2, 4, garbage), perfect(GT[0])]
    for protocol in (OFFICIAL, STRICT):
        res = evaluate(GT, preds, "som", protocol)
        assert res["parse_failures"] == 1
        assert res["groups"]["Easy"]["SR-F1"] == 0.0


def test_readers_count_broken_lines(tmp_path):
    path = tmp_path / "pred.jsonl"
    lines = [json.dumps(perfect(GT[0])), "{broken json", "[1, 2]", "", json.dumps(perfect(GT[1]))]
    path.write_text("\n".join(lines) + "\n")
    loaded = load_predictions(path)
    # a broken line and a non-object line; the blank line is not counted
    assert (len(loaded.records), loaded.malformed) == (2, 2)
    (tmp_path / "gt.json").write_text(json.dumps(GT))
    assert load_gt(tmp_path / "gt.json") == GT


def _nlp_bench(tmp_path):
    """Image 1: a 30 x 412 map whose objects 1 and 2 lie right of x = 372; image 2's map is missing.

    The names' points are in the coordinates of a crop starting at x = 372,
    so they hit only with the real-crop offset.
    """
    imap = np.zeros((30, 412), dtype=np.int32)
    imap[:, 372:392], imap[:, 392:] = 1, 2
    BenchWriter(tmp_path, all_folders=False).image_file(ANNOTATIONS, 1, encode_instance_map(imap))
    names = {1: ("red box", (5, 10)), 2: ("blue can", (30, 10))}
    gt = [gt_row(1, 1, [[2, 1]], "Easy"), gt_row(1, 2, [[2]], "Easy"), gt_row(2, 1, [[1]], "No-Occ")]
    return gt, names


def test_nlp_instance_maps_real_crop_and_missing_mask(tmp_path):
    gt, names = _nlp_bench(tmp_path)
    preds = [pred(1, 1, write_nlp([[2, 1]], None, names)), pred(1, 2, write_nlp([[2]], None, names)),
             pred(2, 1, write_nlp([[1]], None, names))]
    for real_crop, expected in [(True, 1.0), (False, 0.0)]:  # without the offset every point is off the map
        loader = MaskLoader(tmp_path / "annotations")
        res = evaluate(gt, preds, "nlp", STRICT, instance_map_loader=loader, real_crop=real_crop)
        assert res["groups"]["Easy"]["SR-F1"] == expected
        # the second query's GT path has length 1: Easy in strict (its new_difficulty) ...
        assert res["groups"]["Easy"]["n"] == 2
        # ... and the missing map of image 2 is reported once and scores 0
        assert res["mask_failures"] == 1 and len(res["missing_masks"]) == 1
        assert res["groups"]["No-Occ"]["SR-F1"] == 0.0
        assert loader.loads == 1  # image 1's map was read once for its two queries
    off = evaluate(gt, preds, "nlp", OFFICIAL, instance_map_loader=MaskLoader(tmp_path / "annotations"),
                   real_crop=True)
    # official NLP: a query whose GT paths all have length 1 is No-Occ whatever its label
    assert (off["groups"]["Easy"]["n"], off["groups"]["No-Occ"]["n"]) == (1, 2)


CHALLENGE_CASES = [
    # SoM: right answer for row 0, half right for row 1, row 2 missing
    ("som", [{"test_index": 0, "output": [1]}, {"test_index": 1, "output": [5, 9]}], 2, (1.0, 2 / 3)),
    # SoM: malformed outputs are parse failures scored as empty, an out-of-range index is unknown
    ("som", [{"test_index": 0, "output": "one"}, {"test_index": 1, "output": [5, "x"]},
             {"test_index": 7, "output": [1]}], 2, (0.0, 0.0)),
]


@pytest.mark.parametrize("setting, records, predicted, f1s", CHALLENGE_CASES)
def test_challenge_som(setting, records, predicted, f1s):
    gt = [gt_row(1, 1, [[1]], "No-Occ"), gt_row(1, 2, [[5, 2]], "Easy"), gt_row(1, 3, [[4, 3]], "Hard")]
    res = evaluate(gt, records, setting, STRICT, challenge=True)
    assert res["coverage"]["predicted"] == predicted
    assert (res["groups"]["No-Occ"]["SR-F1"], res["groups"]["Easy"]["SR-F1"]) == f1s
    # answers only: no path metrics, and the missing Hard row scores 0 under strict
    assert res["groups"]["Easy"]["MP_NED"] is None and res["path_metrics"] is False
    assert res["groups"]["Hard"]["SR-F1"] == 0.0


def test_challenge_nl_points(tmp_path):
    gt, _ = _nlp_bench(tmp_path)
    loader = MaskLoader(tmp_path / "annotations")
    records = [{"test_index": 0, "output": [[402, 10]]},                # object 2: right
               {"test_index": 1, "output": [[377.5, 10], [900, 900]]}]  # object 1 (wrong) and a miss
    res = evaluate(gt, records, "nlp", OFFICIAL, instance_map_loader=loader, challenge=True)
    assert res["groups"]["Easy"]["SR-P"] == pytest.approx(1 / (1 + 1e-8), abs=1e-15)
    # row 1's GT path has length 1: No-Occ under official NLP; row 2 has no prediction: skipped
    assert (res["groups"]["No-Occ"]["n"], res["groups"]["No-Occ"]["SR-P"]) == (1, 0.0)
    assert res["groups"]["Easy"]["OP"] is None


@pytest.mark.parametrize("enabled", [True, False])
def test_evaluate_leaves_the_collector_as_it_found_it(enabled):
    # evaluate() pauses the cyclic collector while it runs; the caller's setting comes back
    import gc

    was = gc.isenabled()
    try:
        (gc.enable if enabled else gc.disable)()
        evaluate(GT, [perfect(r) for r in GT], "som", OFFICIAL)
        assert gc.isenabled() is enabled
    finally:
        (gc.enable if was else gc.disable)()
