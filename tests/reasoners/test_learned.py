"""The learned reasoner: pair features, the JSON model file, graphs and confidences, training, and the CLIs."""

from __future__ import annotations

import importlib.util
import json

import numpy as np
import pytest

from unograsp import cli
from unograsp.evaluation.confidence import brier, confidence_report, coverage_curve, ece, format_report, nll
from unograsp.reasoners.confidence import GraphSampler, ScoredOutput, acyclic_graph, parse_edge_key
from unograsp.reasoners.learned.features import FEATURES, pair_features
from unograsp.reasoners.learned.model import ModelFileError, load_model
from unograsp.testing.drawn import Shape, stack_two, view_from_shapes

from support import drawn_bench, gl_ok, robot_scenes, run_cli

HAS_SKLEARN = importlib.util.find_spec("sklearn") is not None
needs_sklearn = pytest.mark.skipif(not HAS_SKLEARN, reason="scikit-learn (the learned extra) is not installed")


# ------------------------------------------------------------------ features

def test_features_of_a_stack():
    view = stack_two()
    f = pair_features(view.depth, view.instance_map)
    pairs = {tuple(p): row for p, row in zip(f.pairs.tolist(), f.x)}
    # both orders of the touching pair are candidates, one row each, every feature finite
    assert set(pairs) == {(1, 2), (2, 1)}
    assert f.x.shape == (2, len(FEATURES)) and np.isfinite(f.x).all()
    near = FEATURES.index("near_4mm")
    # object 2 is 10 cm nearer along the whole shared boundary: every crossing votes "2 in front of 1"
    assert pairs[(1, 2)][near] == pytest.approx(1.0)
    assert pairs[(2, 1)][near] == pytest.approx(0.0)


@pytest.mark.parametrize("shapes,expected", [
    # one object: nothing to pair
    ([Shape(1, (5, 5, 30, 30), depth=0.9)], set()),
    # two objects 20 px apart: neither touching nor in each other's hull
    ([Shape(1, (2, 2, 15, 30), depth=0.9), Shape(2, (35, 2, 55, 30), depth=0.9)], set()),
    # a third object bridges them: two touching pairs, both orders
    ([Shape(1, (2, 2, 15, 30), depth=0.9), Shape(2, (35, 2, 55, 30), depth=0.9),
      Shape(3, (12, 10, 38, 20), depth=0.8)], {(1, 3), (3, 1), (2, 3), (3, 2)}),
])
def test_candidates(shapes, expected):
    view = view_from_shapes((40, 60), shapes)
    f = pair_features(view.depth, view.instance_map)
    assert {tuple(p) for p in f.pairs.tolist()} == expected


@pytest.mark.parametrize("shapes,wraps", [
    # a small disc lying inside a large box: the box's visible part wraps around the disc's convex outline
    ([Shape(1, (5, 5, 75, 55), depth=0.9), Shape(2, (30, 20, 50, 40), kind="ellipse", depth=0.8)], True),
    # two boxes side by side along a straight edge: neither wraps the other (both fill about half a window)
    ([Shape(1, (5, 5, 40, 55), depth=0.9), Shape(2, (40, 5, 75, 55), depth=0.8)], False),
])
def test_fill_features_tell_a_wrapped_outline(shapes, wraps):
    view = view_from_shapes((60, 80), shapes)
    f = pair_features(view.depth, view.instance_map)
    row = {tuple(p): r for p, r in zip(f.pairs.tolist(), f.x)}[(1, 2)]  # "is 1 obstructed by 2?"
    a_fill, b_fill = row[FEATURES.index("a_fill_8px")], row[FEATURES.index("b_fill_8px")]
    assert row[FEATURES.index("fill_8px_b_minus_a")] == pytest.approx(b_fill - a_fill)
    if wraps:  # the disc (A) fills well under half of a window at its rim, the box (B) well over half
        assert a_fill < 0.45 < 0.55 < b_fill
    else:
        assert a_fill == pytest.approx(0.5, abs=0.06) and b_fill == pytest.approx(0.5, abs=0.06)


@pytest.mark.parametrize("n", [1, 2, 3, 4, 19, 20, 21, 40, 41, 1000, 2001])
def test_object_depths_order_statistics_equal_numpys(n):
    from unograsp.reasoners.learned.features import _median_and_p5

    rng = np.random.default_rng(n)
    arrays = [(0.3 + rng.random(n)).astype(np.float32), np.round(0.8 + rng.random(n) / 10, 3).astype(np.float32),
              np.full(n, 0.75, np.float32)]
    for d in arrays:
        assert _median_and_p5(d) == (float(np.median(d)), float(np.percentile(d, 5)))


def test_features_refuse_negative_ids():
    with pytest.raises(ValueError, match=">= 0"):
        pair_features(np.ones((4, 4), np.float32), -np.ones((4, 4), np.int32))


# ------------------------------------------------------------------ graphs and confidences

@pytest.mark.parametrize("probs,threshold,expected", [
    # below the threshold: dropped
    ({(1, 2): 0.4, (2, 3): 0.9}, 0.5, {(2, 3)}),
    # a 2-cycle keeps its more probable edge
    ({(1, 2): 0.7, (2, 1): 0.9}, 0.5, {(2, 1)}),
    # a 3-cycle loses its least probable edge only
    ({(1, 2): 0.9, (2, 3): 0.6, (3, 1): 0.8}, 0.5, {(1, 2), (3, 1)}),
    # a self-loop never enters
    ({(1, 1): 0.99}, 0.5, set()),
])
def test_acyclic_graph(probs, threshold, expected):
    assert set(acyclic_graph(probs, threshold)) == expected


@pytest.mark.parametrize("probs,target,tops,expected", [
    # certain edges: the one top set agrees always
    ({(1, 2): 1.0, (2, 3): 1.0}, 1, [3], 1.0),
    # impossible edges: the target stays free
    ({(1, 2): 0.0}, 1, [1], 1.0),
    # an answer naming an unknown id never agrees
    ({(1, 2): 1.0}, 1, [9], 0.0),
])
def test_sampler_agreement_exact(probs, target, tops, expected):
    assert GraphSampler([1, 2, 3], probs, samples=64).agreement(target, tops) == expected


def test_sampler_agreement_tracks_probability():
    # 1 is under 2 with p = 0.3: the answer "1 is free" holds in about 70 % of draws, the same every time
    s = GraphSampler([1, 2], {(1, 2): 0.3}, samples=4000, seed=5)
    assert s.agreement(1, [1]) == pytest.approx(0.7, abs=0.03)
    assert s.agreement(1, [1]) == GraphSampler([1, 2], {(1, 2): 0.3}, samples=4000, seed=5).agreement(1, [1])


def test_scored_output_fields():
    out = ScoredOutput("text", 0.91234, {(3, 1): 0.25, (1, 2): 0.5}, other=0.001)
    assert str(out) == "text" and isinstance(out, str)
    assert out.fields() == {"edge_probs": {"2 over 1": 0.5, "1 over 3": 0.25}, "edge_prob_other": 0.001,
                            "confidence": 0.9123}
    # keys written are keys read back; anything else is ignored
    # "A over B" -> (B, A); the older "B>A" keys read the same; anything else is no edge
    assert [parse_edge_key(k) for k in ("2 over 1", "3 over 12", "1>2", "12>3", "x>1", "1-2", "x over 1")] == [
        (1, 2), (12, 3), (1, 2), (12, 3), None, None, None]


# ------------------------------------------------------------------ calibration metrics

@pytest.mark.parametrize("p,y,e,b", [
    # perfect and certain
    ([1.0, 0.0], [1, 0], 0.0, 0.0),
    # always 0.5 on a balanced set: calibrated, Brier 0.25
    ([0.5, 0.5, 0.5, 0.5], [1, 0, 1, 0], 0.0, 0.25),
    # 0.9 for events that never happen: off by 0.9
    ([0.9, 0.9], [0, 0], 0.9, 0.81),
])
def test_ece_and_brier(p, y, e, b):
    assert ece(p, y) == pytest.approx(e)
    assert brier(p, y) == pytest.approx(b)


def test_nll_is_clipped():
    # a certain wrong answer costs -log(1e-6), not infinity
    assert nll([0.0], [1]) == pytest.approx(-np.log(1e-6))
    assert nll([0.5], [1]) == pytest.approx(np.log(2))


def test_coverage_curve_answers_the_surest_first():
    curve = coverage_curve([0.9, 0.1, 0.8, 0.2], [1, 0, 1, 1], coverages=(0.5, 1.0))
    assert [(c["answered"], c["accuracy"]) for c in curve] == [(2, 1.0), (4, 0.75)]


def test_confidence_report_judges_edges_where_the_gt_knows():
    gt = [{"image_id": 0, "query_object": 1, "occlusion_paths": [[3, 2, 1]], "top_objects": [3]}]
    pred = [{"image_id": 0, "query_object": 1, "confidence": 0.8,
             "edge_probs": {"1>2": 0.9, "2>3": 0.2, "5>4": 0.7}, "edge_prob_other": 0.01}]
    per_query = [{"image_id": 0, "query_object": 1, "answer": [3], "SR-F1": 1.0}]
    rep = confidence_report(gt, pred, per_query)
    # 1>2 true, 2>3 true (listed); 5>4 not judged (5 is outside the target's graph)
    assert rep["edges"]["n"] == 2 and rep["edges"]["positives"] == 2
    assert rep["edges"]["brier"] == pytest.approx(((0.9 - 1) ** 2 + (0.2 - 1) ** 2) / 2)
    assert rep["answer"]["accuracy"] == 1.0 and rep["answer"]["n"] == 1
    # an unlisted GT edge counts at the record's probability for unlisted pairs
    pred[0]["edge_probs"] = {"1>2": 0.9}
    rep = confidence_report(gt, pred, per_query)
    assert rep["edges"]["n"] == 2 and rep["edges"]["brier"] == pytest.approx(((0.9 - 1) ** 2 + (0.01 - 1) ** 2) / 2)
    # records without confidences: no report
    assert confidence_report(gt, [{"image_id": 0, "query_object": 1}], per_query) is None


_GT1 = [{"image_id": 0, "query_object": 1, "occlusion_paths": [[3, 2, 1]], "top_objects": [3]}]
_PQ1 = [{"image_id": 0, "query_object": 1, "answer": [3], "SR-F1": 1.0}]


@pytest.mark.parametrize("fields, answers, edges, unusable", [
    # a confidence above 1 or below 0 is not clipped and scored: counted
    ({"confidence": 7.5}, 0, 0, {"confidence": 1}),
    ({"confidence": -2}, 0, 0, {"confidence": 1}),
    # NaN, a string and a bool are no probabilities either
    ({"confidence": float("nan")}, 0, 0, {"confidence": 1}),
    ({"confidence": "0.9"}, 0, 0, {"confidence": 1}),
    ({"confidence": True}, 0, 0, {"confidence": 1}),
    # an edge probability of 3.0 is counted, the good one beside it scored (and the unlisted GT edge 2>3 at 0.0)
    ({"confidence": 0.5, "edge_probs": {"1>2": 3.0, "2>3": 0.4}}, 1, 2, {"edge_prob": 1}),
    # a self-edge, a key that is no pair of ids, an id beyond int32, non-ASCII digits: counted, never edges
    ({"confidence": 0.5, "edge_probs": {"1>1": 0.9, "x>y": 0.9, "99999999999999999999>1": 0.9, "١>٢": 0.5}},
     1, 2, {"edge_key": 4}),
    # edge_prob_other out of range: the record's edges are not scored with it
    ({"confidence": 0.5, "edge_probs": {"1>2": 0.9}, "edge_prob_other": 7}, 1, 0, {"edge_prob_other": 1}),
])
def test_confidence_report_scores_only_probabilities(fields, answers, edges, unusable):
    rep = confidence_report(_GT1, [{"image_id": 0, "query_object": 1, **fields}], _PQ1)
    assert (rep.get("answer") or {}).get("n", 0) == answers and (rep.get("edges") or {}).get("n", 0) == edges
    assert {k: v for k, v in rep["unusable"].items() if v} == unusable
    assert "not scored" in format_report(rep)


# ------------------------------------------------------------------ the model file

def test_shipped_model_loads_and_records_how_it_was_made():
    m = load_model()
    prov = m.provenance
    assert prov["command"].startswith("unograsp train learned") and prov["data_seed"] is not None
    assert m.features == list(FEATURES) and 0 < m.edge_threshold < 1


@pytest.mark.parametrize("edit,needle", [
    # any change to the content breaks the hash
    (lambda d: d.update(edge_threshold=0.01), "hash"),
    # another format
    (lambda d: d.update(format="something/2"), "not a"),
])
def test_damaged_model_is_refused(tmp_path, edit, needle):
    d = json.loads(json.dumps(load_model().to_json()))
    edit(d)
    p = tmp_path / "m.json"
    p.write_text(json.dumps(d))
    with pytest.raises(ModelFileError, match=needle):
        load_model(p)


def test_unreadable_model_is_refused(tmp_path):
    p = tmp_path / "m.json"
    p.write_bytes(b"\x80not json")
    with pytest.raises(ModelFileError, match="cannot read"):
        load_model(p)


@needs_sklearn
def test_exported_trees_predict_as_sklearn():
    from sklearn.ensemble import GradientBoostingClassifier

    from unograsp.reasoners.learned.model import Trees

    rng = np.random.default_rng(0)
    x = rng.normal(size=(400, 5)).astype(np.float32)
    y = (x[:, 0] + 0.5 * x[:, 1] ** 2 + rng.normal(scale=0.5, size=400) > 0.3).astype(int)
    gb = GradientBoostingClassifier(n_estimators=25, max_depth=3, subsample=0.8, random_state=0).fit(x, y)
    trees = Trees.from_sklearn(gb)
    again = Trees.from_json(json.loads(json.dumps(trees.to_json())))
    np.testing.assert_allclose(again.raw(x), gb.decision_function(x), rtol=0, atol=1e-6)


@needs_sklearn
def test_exported_hist_trees_predict_as_sklearn():
    from sklearn.ensemble import HistGradientBoostingClassifier

    from unograsp.reasoners.learned.model import Trees

    rng = np.random.default_rng(1)
    x = rng.normal(size=(3000, 6)).astype(np.float32)
    x[:, 2] = np.round(x[:, 2])  # few distinct values: samples that sit exactly on a threshold
    y = (x[:, 0] + 0.5 * x[:, 1] ** 2 + x[:, 2] + rng.normal(scale=0.5, size=len(x)) > 0.3).astype(int)
    gb = HistGradientBoostingClassifier(max_iter=25, max_depth=4, max_leaf_nodes=None, early_stopping=False,
                                        random_state=0).fit(x, y)
    trees = Trees.from_json(json.loads(json.dumps(Trees.from_sklearn(gb).to_json())), x.shape[1])
    assert trees.depth == 4 and trees.rate == 1.0
    fresh = rng.normal(size=(2000, 6)).astype(np.float32)
    fresh[:, 2] = np.round(fresh[:, 2])
    for rows in (x, fresh):
        np.testing.assert_allclose(trees.raw(rows), gb.decision_function(rows), rtol=0, atol=1e-6)


@needs_sklearn
def test_trees_without_a_split_export_and_load():
    from sklearn.ensemble import HistGradientBoostingClassifier

    from unograsp.reasoners.learned.model import Trees

    x = np.zeros((30, 3), np.float32)  # nothing to split on: every tree is one leaf
    y = np.array([0, 1] * 15)
    gb = HistGradientBoostingClassifier(max_iter=3, min_samples_leaf=20, early_stopping=False).fit(x, y)
    trees = Trees.from_json(json.loads(json.dumps(Trees.from_sklearn(gb).to_json())), 3)
    np.testing.assert_allclose(trees.raw(x), gb.decision_function(x), rtol=0, atol=1e-6)


@needs_sklearn
def test_an_export_that_scores_otherwise_is_refused():
    from sklearn.ensemble import HistGradientBoostingClassifier

    from unograsp.errors import UsageError
    from unograsp.train.learned import exported

    rng = np.random.default_rng(2)
    x = rng.normal(size=(500, 3)).astype(np.float32)
    y = (x[:, 0] > 0).astype(int)
    gb = HistGradientBoostingClassifier(max_iter=5, max_depth=3, early_stopping=False).fit(x, y)
    np.testing.assert_allclose(exported(gb, x).raw(x), gb.decision_function(x), rtol=0, atol=1e-6)

    class Drifted(HistGradientBoostingClassifier):  # a scikit-learn whose private trees mean something else
        def decision_function(self, rows):
            return super().decision_function(rows) + 0.01

    drifted = Drifted(max_iter=5, max_depth=3, early_stopping=False).fit(x, y)
    with pytest.raises(UsageError, match="--booster exact"):
        exported(drifted, x)
    del drifted._predictors
    with pytest.raises(UsageError, match="cannot export"):
        exported(drifted, x)


# ------------------------------------------------------------------ training on a tiny bench

@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    root = tmp_path_factory.mktemp("learned")
    return drawn_bench(root, 40, (4, 9), (120, 160))


@pytest.fixture(scope="module")
def noisy(tmp_path_factory):
    """Drawn piles seen through a noisy depth camera (6 cm noise: boundary votes disagree), split 4:4:2."""
    from unograsp.scene import save_scene
    from unograsp.testing.drawn import random_scene

    root = tmp_path_factory.mktemp("noisy")
    rng = np.random.default_rng(0)
    for seed in range(60):
        scene = random_scene(seed, n_objects=(4, 9), shape_hw=(120, 160))
        for view in scene.views:
            view.depth = (view.depth + rng.normal(scale=0.06, size=view.depth.shape)).astype(np.float32)
        save_scene(scene, root / "scenes" / f"s{seed}")
    assert cli.main(["build", "--scenes", str(root / "scenes"), "--out", str(root / "bench"), "--split", "4:4:2"]) == 0
    return root / "bench"


@needs_sklearn
@pytest.mark.parametrize("booster", ["exact", "hist"])
def test_tiny_model_beats_a_constant_and_calibration_helps(noisy, tmp_path, booster):
    from unograsp.evaluation.confidence import scores
    from unograsp.train import learned
    from unograsp.unobench import UnoBench

    out = tmp_path / "m.json"
    # few, deep, fast-learning trees: sharp raw scores whose probabilities need the calibration
    assert cli.main(["train", "learned", "--bench", str(noisy), "--out", str(out), "--trees", "30", "--depth", "4",
                     "--rate", "0.8", "--booster", booster, "--quiet"]) == 0
    model = load_model(out)
    assert model.provenance["booster"] == booster
    bench = UnoBench(noisy)
    ids, _ = learned.split_views(bench, "test")
    x, y = learned._stack(learned.view_data(bench, ids))
    assert len(y) > 20 and 0 < y.mean() < 1
    raw = model.trees.raw(x)
    p = model.edge_probability(x)
    const = np.full(len(y), np.clip(y.mean(), 1e-3, 1 - 1e-3))  # the best constant, even knowing the test rate
    assert scores(p, y)["brier"] < scores(const, y)["brier"]
    assert scores(p, y)["nll"] < scores(const, y)["nll"]
    uncalibrated = 1 / (1 + np.exp(-raw))
    assert ece(p, y) < ece(uncalibrated, y)
    # the same command gives the same model
    again = tmp_path / "again.json"
    assert cli.main(["train", "learned", "--bench", str(noisy), "--out", str(again), "--trees", "30", "--depth", "4",
                     "--rate", "0.8", "--booster", booster, "--quiet"]) == 0
    assert json.loads(out.read_text())["trees"] == json.loads(again.read_text())["trees"]


@needs_sklearn
def test_train_infer_eval_cli(tiny, tmp_path):
    model = tmp_path / "m.json"
    proc = run_cli("train", "learned", "--bench", str(tiny), "--out", str(model), "--trees", "20", "--quiet")
    assert proc.returncode == 0, proc.stderr
    assert load_model(model).provenance["command"].startswith("unograsp train learned --bench")
    pred = tmp_path / "p_som.jsonl"
    assert cli.main(["infer", "--bench", str(tiny), "--split", "test", "--setting", "som", "--reasoner", "learned",
                     "--model", str(model), "--out", str(pred), "--no-progress"]) == 0
    recs = [json.loads(line) for line in pred.read_text().splitlines()]
    assert recs and all(0 <= r["confidence"] <= 1 and isinstance(r["edge_probs"], dict) for r in recs)
    proc = run_cli("eval", "--pred", str(pred), "--gt", str(tiny / "test_GT.json"), "--json", str(tmp_path / "e.json"))
    assert proc.returncode == 0, proc.stderr
    assert "confidence of answers" in proc.stdout and "coverage" in proc.stdout
    rep = json.loads((tmp_path / "e.json").read_text())["confidence"]
    assert rep["answer"]["n"] == len(recs) and len(rep["answer"]["curve"]) == 10


@needs_sklearn
def test_pooled_benches_train_on_the_views_of_both(tiny, noisy, tmp_path):
    """Two --bench folders: every view of each is used once (image ids collide across benches, keys do not)."""
    def trained(*benches):
        out = tmp_path / f"m{len(list(tmp_path.iterdir()))}.json"
        argv = ["train", "learned", "--out", str(out), "--trees", "5", "--quiet"]
        for b in benches:
            argv += ["--bench", str(b)]
        assert cli.main(argv) == 0
        return load_model(out)

    a, b, both = trained(tiny), trained(noisy), trained(tiny, noisy)
    pa, pb, pab = a.provenance, b.provenance, both.provenance
    for k in ("train_views", "train_pairs", "train_edges", "val_views", "val_pairs", "val_queries"):
        assert pab[k] == pa[k] + pb[k], k
    assert pab["views_per_bench"] == [pa["train_views"] + pa["val_views"], pb["train_views"] + pb["val_views"]]
    assert [e["bench"] for e in pab["benches"]] == [pa["bench"], pb["bench"]] and pab["bench"] == pa["bench"]
    assert "benches" not in pa and both.to_json()["trees"] != a.to_json()["trees"]


def test_the_same_bench_twice_is_refused(tiny, tmp_path):
    proc = run_cli("train", "learned", "--bench", str(tiny), "--bench", str(tiny) + "/", "--out", str(tmp_path / "m.json"))
    assert proc.returncode == 2 and "twice" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


@needs_sklearn
@pytest.mark.skipif(not gl_ok(), reason="MuJoCo cannot render headless here")
def test_a_model_records_its_scenes_seed_from_a_bench_built_with_a_relative_scenes_folder(tiny, tmp_path,
                                                                                           monkeypatch):
    """The build reads how its scenes were made, so training elsewhere still knows their seed (the drawn
    bench beside it has no generated scenes: its seed stays unknown)."""
    robot_scenes(tmp_path / "data", n=4, seed=7, objects="4-6", size="160x120")
    monkeypatch.chdir(tmp_path / "data")
    assert cli.main(["build", "--scenes", "scenes", "--out", "bench", "--split", "1:1:0", "--quiet"]) == 0
    made = json.loads((tmp_path / "data" / "bench" / "build_config.json").read_text())["scenes_generation"]
    assert made["seed"] == 7 and made["robot_ready"] is True and made["scenes"] == 4
    monkeypatch.chdir(tmp_path)  # where "scenes" means nothing
    assert cli.main(["train", "learned", "--bench", "data/bench", "--bench", str(tiny), "--out", "m.json",
                     "--trees", "3", "--quiet"]) == 0
    prov = load_model(tmp_path / "m.json").provenance
    robot, drawn = prov["benches"]
    assert prov["data_seed"] == robot["data_seed"] == 7 and robot["scenes_generation"]["robot_ready"] is True
    assert drawn["data_seed"] is None and "scenes_generation" not in drawn


@pytest.mark.parametrize("argv,needle", [
    # no such bench
    (["train", "learned", "--bench", "/nonexistent/bench", "--out", "m.json"], "--bench"),
    # a number of trees that cannot be
    (["train", "learned", "--bench", ".", "--out", "m.json", "--trees", "0"], "--trees"),
    # a required option missing, and one that does not exist
    (["train", "learned", "--bench", "."], "--out"),
    (["train", "learned", "--bench", ".", "--out", "m.json", "--bogus", "1"], "--bogus"),
    (["train", "learned", "--bench", ".", "--out", "m.json", "--booster", "xgboost"], "--booster"),
])
def test_train_bad_input_is_one_line_exit_2(argv, needle, tmp_path):
    proc = run_cli(*argv)
    assert proc.returncode == 2
    assert needle in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


def test_bad_model_file_is_a_usage_error(tiny, tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text("{}")
    proc = run_cli("infer", "--bench", str(tiny), "--split", "test", "--setting", "som", "--reasoner", "learned",
                   "--model", str(bad), "--out", str(tmp_path / "p.jsonl"), "--no-progress")
    assert proc.returncode == 2 and "not a" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


def test_plan_prints_the_confidence(tmp_path, capsys):
    view = stack_two()
    np.save(tmp_path / "d.npy", view.depth)
    np.save(tmp_path / "m.npy", view.instance_map)
    import cv2

    cv2.imwrite(str(tmp_path / "rgb.png"), view.rgb[:, :, ::-1])
    for ask, rather in ((0.0, False), (1.0, True)):  # never ask / always ask
        code = cli.main(["plan", "--rgb", str(tmp_path / "rgb.png"), "--depth", str(tmp_path / "d.npy"),
                         "--masks", str(tmp_path / "m.npy"), "--target", "1", "--reasoner", "learned",
                         "--ask-below", str(ask)])
        out = capsys.readouterr()
        plan = json.loads(out.out)
        assert code == 0 and 0 <= plan["confidence"] <= 1 and plan["would_rather_ask"] is rather
        assert "confidence" in out.err and ("rather ask" in out.err) is rather


def test_geometric_gives_raw_confidences():
    from unograsp.reasoners.base import Request
    from unograsp.reasoners.geometric import GeometricReasoner

    view = stack_two()
    req = Request(image_id=0, image_path="", question="", target_text="object 1", setting="som", system_prompt="",
                  depth=view.depth, instance_map=view.instance_map)
    (out,) = GeometricReasoner().reason([req])
    # every crossing agrees that 2 lies on 1: the edge's vote share is 1, and so is the answer's agreement
    assert out.edges == {"2 over 1": 1.0} and out.confidence == 1.0
