"""`unograsp eval` in-process: tables, --json schema, settings, protocols, malformed input, exit codes."""

from __future__ import annotations

import json

import numpy as np
import pytest

from unograsp import cli
from unograsp.traces import write_nlp, write_som
from unograsp.unobench.layout import ANNOTATIONS
from unograsp.unobench.writer import BenchWriter, encode_instance_map


def _row(image_id, target, paths, difficulty):
    return {"image_id": image_id, "scene_id": "s", "view_id": 0, "query_object": target,
            "occlusion_paths": paths, "top_objects": sorted({p[0] for p in paths}), "depends_on": [],
            "k_min": min(map(len, paths)) - 1, "k_max": max(map(len, paths)) - 1, "num_paths": len(paths),
            "new_difficulty": difficulty}


def _pred(image_id, target, text):
    return {"index": 0, "image": f"images/image_{image_id:06d}.png", "image_id": image_id,
            "query_object": target, "human": "<image>\nq", "model_output": text}


GT = [_row(1, 1, [[1]], "No-Occ"), _row(1, 2, [[3, 2]], "Easy"), _row(2, 4, [[3, 4], [5, 4]], "Medium"),
      _row(2, 6, [[7, 8, 9, 6]], "Hard")]


@pytest.fixture
def bench(tmp_path):
    """A GT file, SoM predictions with every kind of bad line, and an NLP folder with one map."""
    writer = BenchWriter(tmp_path, all_folders=False)
    writer.gt("test", GT)
    lines = [json.dumps(_pred(r["image_id"], r["query_object"], write_som(r["occlusion_paths"]))) for r in GT[:3]]
    lines += [
        "{not json",                                                    # a broken line
        json.dumps({"image_id": 1, "model_output": "<answer>[1]</answer>"}),  # a missing field
        json.dumps(_pred(77, 1, write_som([[1]]))),                     # an unknown image id
        json.dumps(_pred(2, 6, "\x00garbage" * 110_000)),              # about 1 MB of garbage output
    ]
    (tmp_path / "test_som_pred.jsonl").write_text("\n".join(lines) + "\n")
    imap = np.zeros((20, 20), dtype=np.int32)
    imap[:, :10], imap[:, 10:] = 1, 3
    writer.image_file(ANNOTATIONS, 1, encode_instance_map(imap))
    names = {1: ("red box", (2, 5)), 3: ("blue can", (15, 5)), 2: ("cup", (2, 6))}
    nlp = [_pred(1, 1, write_nlp([[1]], None, names)), _pred(1, 2, write_nlp([[3, 2]], None, names)),
           _pred(2, 4, write_nlp([[3, 4]], None, {3: names[3], 4: ("mug", (1, 1))}))]  # image 2: no map
    (tmp_path / "test_nlp_pred.jsonl").write_text("\n".join(json.dumps(p) for p in nlp) + "\n")
    return tmp_path


def _eval(bench, *extra):
    return cli.main(["eval", "--gt", str(bench / "test_GT.json"), *extra])


def test_som_table_and_json_with_malformed_input(bench, capsys):
    out_json = bench / "res.json"
    code = _eval(bench, "--pred", str(bench / "test_som_pred.jsonl"), "--json", str(out_json))
    assert code == 0  # malformed lines are counted, not fatal
    text = capsys.readouterr().out
    for word in ("No-Occ", "Easy", "Medium", "Hard", "SR-F1", "MP_NED", "Balanced SR-F1", "coverage"):
        assert word in text
    res = json.loads(out_json.read_text())
    assert res["protocol"] == "official" and res["setting"] == "som"
    # the garbage output is the Hard query's prediction: scored (official) and a parse failure
    assert res["coverage"] == {"gt": 4, "predicted": 4, "scored": 4}
    assert res["parse_failures"] == 1
    assert (res["malformed_lines"], res["invalid_records"], res["unknown_predictions"]) == (1, 1, 1)
    assert res["groups"]["Hard"]["SR-F1"] == 0.0


def test_both_protocols_in_one_json(bench, capsys):
    out_json = bench / "both.json"
    assert _eval(bench, "--pred", str(bench / "test_som_pred.jsonl"), "--protocol", "both",
                 "--json", str(out_json)) == 0
    res = json.loads(out_json.read_text())
    # official at the top level, strict under its extra key
    assert res["protocol"] == "official" and res["strict"]["protocol"] == "strict"
    assert "strict protocol" in capsys.readouterr().out


def test_nlp_setting_from_the_file_name_and_default_masks(bench, capsys):
    out_json = bench / "nlp.json"
    assert _eval(bench, "--pred", str(bench / "test_nlp_pred.jsonl"), "--protocol", "strict",
                 "--json", str(out_json)) == 0
    res = json.loads(out_json.read_text())
    assert res["setting"] == "nlp"
    # the two image-1 queries hit their objects; image 2's map is missing: reported once, scored 0
    assert res["groups"]["No-Occ"]["SR-F1"] == 1.0 and res["groups"]["Easy"]["SR-F1"] == 1.0
    assert res["groups"]["Medium"]["SR-F1"] == 0.0
    assert res["mask_failures"] == 1 and len(res["missing_masks"]) == 1
    assert "image_000002.npy" in capsys.readouterr().out


def test_challenge_submission(bench):
    sub = bench / "sub.json"
    sub.write_text(json.dumps([{"test_index": 0, "output": [1]}, {"test_index": 1, "output": [3]},
                               {"test_index": 2, "output": [3, 5]}, {"test_index": 3, "output": [7]}]))
    out_json = bench / "ch.json"
    assert _eval(bench, "--pred", str(sub), "--challenge", "--setting", "som", "--protocol", "strict",
                 "--json", str(out_json)) == 0
    res = json.loads(out_json.read_text())
    assert res["balanced_sr_f1"] == 1.0
    assert res["groups"]["Hard"]["MP_NED"] is None and res["path_metrics"] is False


def test_real_crop_flag(bench):
    # the same NLP points, shifted by the crop offset, now miss everything in a 20-pixel-wide map
    out_json = bench / "crop.json"
    assert _eval(bench, "--pred", str(bench / "test_nlp_pred.jsonl"), "--real-crop", "--protocol", "strict",
                 "--masks", str(bench / "annotations"), "--json", str(out_json)) == 0
    res = json.loads(out_json.read_text())
    assert res["real_crop"] is True and res["groups"]["Easy"]["SR-F1"] == 0.0


BAD_PATHS = [
    # missing prediction file
    (["--pred", "{d}/nope.jsonl"], "not found"),
    # missing GT file
    (["--pred", "{d}/test_som_pred.jsonl", "--gt", "{d}/nope.json"], "not found"),
    # GT that is not a JSON array
    (["--pred", "{d}/test_som_pred.jsonl", "--gt", "{d}/test_som_pred.jsonl"], "GT file"),
    # a directory given as the prediction file
    (["--pred", "{d}"], "directory"),
    # nlp with a --masks folder that does not exist
    (["--pred", "{d}/test_nlp_pred.jsonl", "--masks", "{d}/no_masks"], "instance-map folder"),
    # --json into a folder that does not exist
    (["--pred", "{d}/test_som_pred.jsonl", "--json", "{d}/no/dir/out.json"], "cannot write"),
]


@pytest.mark.parametrize("argv, words", BAD_PATHS)
def test_unreadable_paths_exit_2_with_one_line(bench, capsys, argv, words):
    argv = [a.format(d=bench) for a in argv]
    if "--gt" not in argv:
        argv = ["--gt", str(bench / "test_GT.json"), *argv]
    assert cli.main(["eval", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and words in err


@pytest.mark.parametrize("argv", [
    ["--pred", "p.jsonl", "--gt", "g.json", "--protocol", "lenient"],  # a choice that does not exist
    ["--pred", "p.jsonl", "--gt", "g.json", "--wrong-flag"],           # an unknown flag
    ["--gt", "g.json"],                                                 # a required option missing
])
def test_wrong_flags_exit_2_with_one_line(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["eval", *argv])
    assert exc.value.code == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


def test_help_documents_every_option(capsys):
    with pytest.raises(SystemExit):
        cli.main(["eval", "--help"])
    out = capsys.readouterr().out
    for flag in ("--pred", "--gt", "--setting", "--masks", "--protocol", "--real-crop", "--challenge", "--json"):
        assert flag in out


# ---------------------------------------------------------------- GT rows validated by type (issue 12 item 5)

def _bad_gt(row_change):
    rows = [dict(r) for r in GT]
    row_change(rows[1])
    return rows


BAD_GT_ROWS = [
    # a string where a list of ids belongs: it was read as {"3"} or {3, 6} before
    (lambda r: r.update(top_objects="36"), "GT row 2: top_objects"),
    # null paths: they silently became [[target]] before
    (lambda r: r.update(occlusion_paths=None), "GT row 2: occlusion_paths"),
    # a non-integer image id: it became 10 before
    (lambda r: r.update(image_id=10.7), "GT row 2: image_id"),
    # a bool is no id
    (lambda r: r.update(query_object=True), "GT row 2: query_object"),
    # an empty path inside the paths
    (lambda r: r.update(occlusion_paths=[[3, 2], []]), "GT row 2: occlusion_paths"),
    # ids that are strings inside a path
    (lambda r: r.update(occlusion_paths=[["3", "2"]]), "GT row 2: occlusion_paths"),
    # a difficulty that is no string
    (lambda r: r.update(new_difficulty=2), "GT row 2: new_difficulty"),
    # no image id and no image path
    (lambda r: r.pop("image_id"), "GT row 2: no image_id"),
]


@pytest.mark.parametrize("change, words", BAD_GT_ROWS)
def test_wrong_typed_gt_row_is_exit_2_with_its_number(bench, capsys, change, words):
    (bench / "bad_GT.json").write_text(json.dumps(_bad_gt(change)))
    code = cli.main(["eval", "--gt", str(bench / "bad_GT.json"), "--pred", str(bench / "test_som_pred.jsonl")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and words in err


def test_released_gt_defaults_are_kept(bench, capsys):
    # kept quirks: an id as a digit string, no top_objects (the paths' first ids), no new_difficulty (Easy),
    # empty occlusion_paths ([[target]]), the image id from the image path
    rows = [dict(r) for r in GT]
    rows[0].update(image_id="1", occlusion_paths=[])
    del rows[1]["top_objects"], rows[1]["new_difficulty"]
    del rows[2]["image_id"]
    rows[2]["image"] = "images/image_000002.png"
    (bench / "quirk_GT.json").write_text(json.dumps(rows))
    a, b = bench / "a.json", bench / "b.json"
    assert _eval(bench, "--pred", str(bench / "test_som_pred.jsonl"), "--json", str(a)) == 0
    assert cli.main(["eval", "--gt", str(bench / "quirk_GT.json"), "--pred", str(bench / "test_som_pred.jsonl"),
                     "--json", str(b)]) == 0
    assert json.loads(a.read_text())["groups"] == json.loads(b.read_text())["groups"]


# ---------------------------------------------------------------- scoring nothing (issue 12 item 6)

NOTHING_SCORED = [
    # an empty prediction file
    (lambda d: _write(d / "empty.jsonl", ""), "no prediction records"),
    # every id unknown
    (lambda d: _write(d / "other.jsonl", json.dumps(_pred(99, 1, "<answer>[1]</answer>")) + "\n"), "matches"),
    # arguments swapped: the GT file given as --pred
    (lambda d: d / "test_GT.json", "swapped"),
]


def _write(path, text):
    path.write_text(text)
    return path


@pytest.mark.parametrize("make_pred, words", NOTHING_SCORED)
def test_scoring_nothing_is_exit_2(bench, capsys, make_pred, words):
    pred = make_pred(bench)
    assert _eval(bench, "--pred", str(pred), "--setting", "som") == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and words in err


def test_an_empty_group_is_said_to_count_as_zero(bench, capsys):
    # the SoM predictions leave Hard with nothing scored (its one prediction is garbage... and official
    # still scores it), so drop that record: Hard then has no queries
    lines = [x for x in (bench / "test_som_pred.jsonl").read_text().splitlines() if '"query_object": 6' not in x]
    pred = _write(bench / "nohard_som.jsonl", "\n".join(lines) + "\n")
    assert _eval(bench, "--pred", str(pred)) == 0
    assert "Hard: no queries, counted as 0 in Balanced SR-F1" in capsys.readouterr().out


# ---------------------------------------------------------------- per-query records

def test_per_query_records_file(bench, capsys):
    out, js = bench / "pq.jsonl", bench / "res.json"
    assert _eval(bench, "--pred", str(bench / "test_som_pred.jsonl"), "--protocol", "both",
                 "--per-query", str(out), "--json", str(js)) == 0
    recs = [json.loads(x) for x in out.read_text().splitlines()]
    res = json.loads(js.read_text())
    need = {"image_id", "query_object", "group", "answer", "paths", "SR-P", "SR-R", "SR-F1", "OP", "OR", "F1_rel",
            "MP_NED", "error"}
    assert all(need <= set(r) for r in recs)
    for proto, table in (("official", res), ("strict", res["strict"])):
        mine = [r for r in recs if r["protocol"] == proto]
        assert len(mine) == table["coverage"]["scored"]
        for g, row in table["groups"].items():
            vals = [r["SR-F1"] for r in mine if r["group"] == g]
            assert (not vals and row["n"] == 0) or float(np.mean(vals)) == row["SR-F1"]
    # the garbage output of query (2, 6) carries its parse error in both protocols
    assert all(r["error"] for r in recs if (r["image_id"], r["query_object"]) == (2, 6))
    assert "queries" not in res  # the records go to --per-query, not into --json


def test_dataset_type_real_is_the_real_crop(bench, capsys):
    a, b = bench / "a.json", bench / "b.json"
    base = ["--pred", str(bench / "test_nlp_pred.jsonl")]
    assert _eval(bench, *base, "--real-crop", "--json", str(a)) == 0
    assert _eval(bench, *base, "--dataset_type", "real", "--json", str(b)) == 0
    assert json.loads(a.read_text()) == json.loads(b.read_text())
    assert json.loads(a.read_text())["real_crop"] is True


def test_help_imports_nothing_heavy():
    # `unograsp eval --help` must not load numpy or scipy (it took 0.7 s with scipy.optimize)
    import subprocess
    import sys

    code = ("import sys\nfrom unograsp import cli\ntry:\n    cli.main(['eval', '--help'])\nexcept SystemExit:\n    pass\n"
            "print(sorted(m for m in ('numpy', 'scipy', 'scipy.optimize', 'rich') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip().splitlines()[-1] == "[]"
