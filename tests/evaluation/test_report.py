"""`unograsp report`: tables from both protocols, drawn examples, worst failures, bad input."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import pytest

from unograsp import cli
from unograsp.evaluation.evaluate import evaluate
from unograsp.evaluation.readers import load_gt, load_predictions
from unograsp.evaluation.report import pick_examples, worst
from unograsp.unobench import UnoBench

from support import drawn_bench


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """A small drawn bench with oracle and geometric predictions in both settings."""
    root = tmp_path_factory.mktemp("reportbench")
    bench = drawn_bench(root, 12, (3, 8), (120, 160))
    preds = {}
    for reasoner in ("oracle", "geometric"):
        for setting in ("som", "nlp"):
            out = root / f"{reasoner}_{setting}.jsonl"
            assert cli.main(["infer", "--bench", str(bench), "--split", "test", "--setting", setting,
                             "--reasoner", reasoner, "--out", str(out), "--no-progress"]) == 0
            preds[(reasoner, setting)] = out
    return bench, preds


def _report(bench, out, *preds, extra=()):
    argv = ["report", "--bench", str(bench), "--out", str(out)]
    for p in preds:
        argv += ["--pred", str(p)]
    return cli.main(argv + list(extra))


def test_report_numbers_are_the_evaluators(runs, tmp_path):
    # every protocol x setting row of report.json equals what `unograsp eval` computes
    bench, preds = runs
    order = [preds[("geometric", "som")], preds[("geometric", "nlp")], preds[("oracle", "som")]]
    assert _report(bench, tmp_path / "rep", *order) == 0
    data = json.loads((tmp_path / "rep" / "report.json").read_text())
    gt = load_gt(bench / "test_GT.json")
    ub = UnoBench(bench)
    assert [r["setting"] for r in data["runs"]] == ["som", "nlp", "som"]
    assert [r["label"] for r in data["runs"]] == ["geometric", "geometric", "oracle"]
    for run, path in zip(data["runs"], order):
        for proto in ("official", "strict"):
            want = evaluate(gt, load_predictions(path).records, run["setting"], proto,
                            instance_map_loader=ub.instance_map)
            assert run[proto]["balanced_sr_f1"] == pytest.approx(want["balanced_sr_f1"])
            assert run[proto]["groups"] == want["groups"]
    assert data["runs"][2]["reads_answer"] is True


def test_report_files_tables_and_images(runs, tmp_path):
    # the folder holds tables for both protocols, an HTML page whose images exist, and GT|pred panels
    bench, preds = runs
    out = tmp_path / "rep"
    assert _report(bench, out, preds[("geometric", "nlp")], extra=["--examples", "2"]) == 0
    md = (out / "tables.md").read_text()
    for word in ("official", "strict", "No-Occ", "Easy", "Medium", "Hard", "Balanced SR-F1"):
        assert word in md
    page = (out / "index.html").read_text()
    every = [s.split("'")[0] for s in page.split("<img src='")[1:]]
    assert all((out / s).is_file() for s in every)
    srcs = [s for s in every if s.startswith("examples/")]
    assert len(srcs) == 2
    # the charts: SR-F1 per difficulty for every report; reliability and coverage as the geometric
    # reasoner's records carry confidences; each as PNG and SVG, linked from the page and the tables
    charts = sorted(s for s in every if s.startswith("plots/"))
    assert charts == ["plots/coverage.png", "plots/difficulty.png", "plots/reliability.png"]
    for c in charts:
        assert cv2.imread(str(out / c)) is not None and (out / c).with_suffix(".svg").is_file()
        assert c in md and c.replace(".png", ".svg") in page
    h, w = UnoBench(bench).instance_map(int(srcs[0].split("image_")[1][:6])).shape
    img = cv2.imread(str(out / srcs[0]))
    # GT panel, a 6-pixel gap, predicted panel, each with its legend strip below the image
    assert img.shape[1:] == (2 * w + 6, 3) and img.shape[0] > h


def test_worst_failures_rank_a_wrong_answer_first(runs, tmp_path):
    # one oracle record replaced by a wrong answer: it is the only, and so the first, failure listed
    bench, preds = runs
    recs = [json.loads(x) for x in preds[("oracle", "som")].read_text().splitlines()]
    bad = next(r for r in recs if "occluded by" in r["model_output"])  # an obstructed target
    bad["model_output"] = "<think>Object 99 is not occluded.</think>\n<answer>[99]</answer>"
    broken = tmp_path / "edited_som.jsonl"  # no config beside it: the setting comes from the name
    broken.write_text("".join(json.dumps(r) + "\n" for r in recs))
    assert _report(bench, tmp_path / "rep", broken) == 0
    fails = [json.loads(x) for x in (tmp_path / "rep" / "failures.jsonl").read_text().splitlines()]
    assert [(f["image_id"], f["query_object"]) for f in fails] == [(bad["image_id"], bad["query_object"])]
    assert fails[0]["SR-F1"] == 0 and fails[0]["answer"] == [99]


@pytest.mark.parametrize("queries,n,expected", [
    # no query failed: nothing is a failure
    ([{"SR-F1": 1.0, "MP_NED": 0.0, "group": "Easy", "image_id": 1, "query_object": 1}], 5, []),
    # lower SR-F1 first, then the larger path error
    ([{"SR-F1": 0.5, "MP_NED": 0.1, "group": "Easy", "image_id": 1, "query_object": 1},
      {"SR-F1": 0.0, "MP_NED": 0.2, "group": "Easy", "image_id": 2, "query_object": 1},
      {"SR-F1": 0.5, "MP_NED": 0.9, "group": "Hard", "image_id": 3, "query_object": 1}], 2, [2, 3]),
    # a right answer with a wrong path is still a failure
    ([{"SR-F1": 1.0, "MP_NED": 0.5, "group": "Hard", "image_id": 4, "query_object": 1}], 3, [4]),
])
def test_worst_order(queries, n, expected):
    assert [q["image_id"] for q in worst(queries, n)] == expected


def test_examples_cover_each_difficulty_first():
    # one example per difficulty, hardest first, each group shown by its worst query (Easy by 9, not 1)
    qs = [{"SR-F1": 1.0, "MP_NED": 0.0, "group": g, "image_id": i, "query_object": 1}
          for i, g in enumerate(("No-Occ", "Easy", "Medium", "Hard"))]
    qs.append({"SR-F1": 0.0, "MP_NED": 1.0, "group": "Easy", "image_id": 9, "query_object": 1})
    assert [q["image_id"] for q in pick_examples(qs, 5)] == [3, 2, 9, 0]


@pytest.mark.parametrize("make_argv,needle", [
    # a prediction file that is not there
    (lambda b, t: ["--pred", str(t / "missing_som.jsonl")], "no such file"),
    # no config beside it and no setting in the name
    (lambda b, t: ["--pred", str(_touch(t / "preds.jsonl"))], "--setting"),
    # a split the bench does not have
    (lambda b, t: ["--pred", str(_touch(t / "p_som.jsonl")), "--split", "nosuch"], "nosuch"),
])
def test_bad_input_is_one_line_exit_2(runs, tmp_path, capsys, make_argv, needle):
    bench, _ = runs
    code = cli.main(["report", "--bench", str(bench), "--out", str(tmp_path / "rep"), *make_argv(bench, tmp_path)])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and needle in err


def test_missing_bench_is_exit_2(tmp_path, capsys):
    # the bench folder itself is missing
    code = cli.main(["report", "--bench", str(tmp_path / "nobench"), "--pred", str(_touch(tmp_path / "a_som.jsonl")),
                     "--out", str(tmp_path / "rep")])
    assert code == 2 and "nobench" in capsys.readouterr().err


def _touch(path: Path) -> Path:
    path.write_text("")
    return path


# ---------------------------------------------------------------- --out handling and long outputs (issue 12 item 10)

def _edited(preds, tmp_path, name, edit):
    recs = [json.loads(x) for x in preds[("oracle", "som")].read_text().splitlines()]
    edit(recs)
    path = tmp_path / name
    path.write_text("".join(json.dumps(r) + "\n" for r in recs))
    return path


def test_an_earlier_report_is_replaced_not_mixed(runs, tmp_path):
    # a second report into the same folder keeps none of the first one's example images
    bench, preds = runs
    out = tmp_path / "rep"
    assert _report(bench, out, preds[("geometric", "som")], preds[("geometric", "nlp")], extra=["--examples", "3"]) == 0
    assert len(list((out / "examples").iterdir())) == 6
    assert _report(bench, out, preds[("geometric", "som")], extra=["--examples", "1"]) == 0
    assert len(list((out / "examples").iterdir())) == 1
    assert json.loads((out / "report.json").read_text())["runs"][0]["pred"].endswith("geometric_som.jsonl")


@pytest.mark.parametrize("make_out, needle", [
    # the bench folder itself
    (lambda b, t: b, "is --bench"),
    # a folder holding the bench
    (lambda b, t: b.parent, "holds --bench"),
    # a non-empty folder that holds no report
    (lambda b, t: _touch_in(t / "busy", "notes.txt"), "not empty"),
    # a file where the folder belongs
    (lambda b, t: _touch(t / "afile"), "is a file"),
])
def test_bad_out_is_refused(runs, tmp_path, capsys, make_out, needle):
    bench, preds = runs
    out = make_out(bench, tmp_path)
    before = sorted(p.name for p in out.iterdir()) if out.is_dir() else None
    assert _report(bench, out, preds[("geometric", "som")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err
    assert before is None or sorted(p.name for p in out.iterdir()) == before  # nothing written or removed


def test_long_output_is_cut_in_the_page_with_a_link(runs, tmp_path):
    # a 2 MB wrong output: the page shows its start and links to the whole text
    bench, preds = runs
    huge = "<think>" + "Object 99 is not occluded. " * 80_000 + "</think><answer>[99]</answer>"

    def edit(recs):
        next(r for r in recs if "occluded by" in r["model_output"])["model_output"] = huge

    path = _edited(preds, tmp_path, "long_som.jsonl", edit)
    out = tmp_path / "rep"
    assert _report(bench, out, path) == 0
    page = (out / "index.html").read_text()
    assert len(page) < 200_000 and "the whole output" in page
    links = [s.split("'")[0] for s in page.split("<a href='")[1:] if s.startswith("outputs/")]
    assert len(links) == 1 and (out / links[0]).read_text() == huge


def test_a_report_against_the_wrong_bench_is_exit_2(runs, tmp_path, capsys):
    # predictions whose image ids the bench does not have score nothing
    bench, preds = runs

    def edit(recs):
        for r in recs:
            r["image_id"] += 10_000
            r.pop("image", None)

    path = _edited(preds, tmp_path, "other_som.jsonl", edit)
    assert _report(bench, tmp_path / "rep", path) == 2
    assert "matches" in capsys.readouterr().err


def _touch_in(folder: Path, name: str) -> Path:
    folder.mkdir()
    _touch(folder / name)
    return folder


# What a report stopped half-way leaves, and a report with a robot section: the same command replaces each.
@pytest.mark.parametrize("left", [
    # the mark, the folders and one example of a report that never reached report.json
    {".unograsp-report-partial": "x", "examples/run0_a.png": "x", "outputs/a.txt": "x"},
    # a whole report and its robot/ section (from --robot)
    {"report.json": "{}", "index.html": "x", "robot/robot.md": "x"},
])
def test_a_stopped_or_robot_report_is_replaced_on_rerun(runs, tmp_path, left):
    bench, preds = runs
    out = tmp_path / "rep"
    for name, text in left.items():
        (out / name).parent.mkdir(parents=True, exist_ok=True)
        (out / name).write_text(text)
    assert _report(bench, out, preds[("geometric", "som")]) == 0
    assert (out / "index.html").read_text() != "x" and not (out / ".unograsp-report-partial").exists()
