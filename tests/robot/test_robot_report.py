"""``unograsp report --robot RUN``: success charts with intervals and one page per scenario (a real 2-scenario run).

The run renders in child processes (tests/support.run_cli); the report is written in-process.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from unograsp.robot.pages import removals_bucket, success_counts

from support import drawn_bench, gl_problem, robot_scenes, robot_suite, run_cli


@pytest.mark.parametrize("n, want", [
    (0, "0"), (3, "3"),   # counted as they are
    (4, "4+"), (9, "4+"),  # the long tail in one bar
    (None, "?"), (True, "?"), (-1, "?"),  # unknown or nonsense: its own bar, not a crash
])
def test_removals_bucket(n, want):
    assert removals_bucket(n) == want


def test_success_counts_by_level_and_removals():
    rows = [{"reasoner": "a", "difficulty": "Easy", "result": {"level": "Easy", "success": True, "removals_needed": 1}},
            {"reasoner": "a", "difficulty": "Easy", "result": {"level": "Easy", "success": False, "removals_needed": 1}},
            {"reasoner": "a", "difficulty": "Hard", "result": {"level": "Hard", "success": True, "removals_needed": 5}},
            {"reasoner": "b", "difficulty": "Hard", "result": {"level": "Hard", "success": False, "removals_needed": 5}}]
    # two Easy episodes of a, one right; Hard counted apart, per reasoner
    assert success_counts(rows, "level") == {"a": {"Easy": (1, 2), "Hard": (1, 1)}, "b": {"Hard": (0, 1)}}
    assert success_counts(rows, "removals") == {"a": {"1": (1, 2), "4+": (1, 1)}, "b": {"4+": (0, 1)}}


@pytest.fixture(scope="module")
def robot_run(tmp_path_factory):
    pytest.importorskip("imageio")
    pytest.importorskip("matplotlib")
    root = tmp_path_factory.mktemp("robotreport")
    suite = robot_suite(robot_scenes(root, n=6, seed=0, objects="12-16"), n=2, at_least=2)
    out = root / "run"
    proc = run_cli("robot", "run", "--suite", str(suite), "--reasoner", "geometric", "--reasoner", "oracle",
                   "--mode", "paper", "--executor", "lift", "--animate", "--quiet", "--out", str(out), timeout=600)
    assert proc.returncode == 0, proc.stderr
    bench = drawn_bench(root / "b", 6, (3, 6), (120, 160))
    pred = root / "oracle_som.jsonl"
    assert run_cli("infer", "--bench", str(bench), "--split", "test", "--setting", "som", "--reasoner", "oracle",
                   "--out", str(pred), "--no-progress").returncode == 0
    return out, bench, pred


@pytest.mark.slow
@pytest.mark.sim
@pytest.mark.skipif(gl_problem() is not None, reason="needs MuJoCo and a headless GL")
def test_report_pages_every_scenario_with_its_steps_and_films(robot_run, tmp_path):
    from unograsp import cli

    run, bench, pred = robot_run
    # a model output with markup: the page shows it as text
    steps = sorted((run / "steps").glob("*.jsonl"))
    rows = [json.loads(x) for x in steps[0].read_text().splitlines()]
    rows[0]["output"] = "<script>alert(1)</script><answer>[1]</answer>"
    steps[0].write_text("".join(json.dumps(r) + "\n" for r in rows))
    out = tmp_path / "rep"
    assert cli.main(["report", "--bench", str(bench), "--pred", str(pred), "--out", str(out),
                     "--robot", str(run)]) == 0
    index = (out / "index.html").read_text()
    scenarios = sorted({json.loads(x)["scenario"] for x in (run / "episodes.jsonl").read_text().splitlines()})
    assert len(scenarios) == 2
    for key in ("level", "removals"):  # the success charts, PNG and SVG, linked from the page
        assert f"robot/run0_success_by_{key}.png" in index and (out / "robot" / f"run0_success_by_{key}.svg").is_file()
    for sid in scenarios:  # every scenario has its page, linked from the index
        page_name = f"run0_{sid}.html"
        assert f"robot/{page_name}" in index
        page = (out / "robot" / page_name).read_text()
        srcs = re.findall(r"<img src='([^']+)'", page)
        n_steps = sum("step" in json.loads(x) for f in steps if f.stem == sid  # not the episode_done rows
                      for x in f.read_text().splitlines())
        # one full-size step image per logged step, each copied beside the page
        assert sum(s.endswith(".png") for s in srcs) == n_steps
        assert all((out / "robot" / s).is_file() for s in srcs)
        # every executed removal's film is shown inline
        assert any(s.endswith(".gif") for s in srcs)
        for word in ("truth: remove now", "prediction", "validity", "executed", "outcome"):
            assert word in page
    first = (out / "robot" / f"run0_{steps[0].stem}.html").read_text()
    assert "<script>" not in first and "&lt;script&gt;alert(1)&lt;/script&gt;" in first


def test_a_step_file_naming_a_path_is_refused(tmp_path):
    # an episode name from the step file that leads out of the run folder: one UsageError, nothing read
    from unograsp.errors import UsageError
    from unograsp.robot.pages import scenario_page

    run = tmp_path / "run"
    (run / "steps").mkdir(parents=True)
    (run / "steps" / "s1.jsonl").write_text(json.dumps({"reasoner": "oracle", "episode": "../../../etc/passwd",
                                                        "step": 0}) + "\n")
    eps = [{"scenario": "s1", "reasoner": "oracle", "result": {"success": True}}]
    with pytest.raises(UsageError, match="episode"):
        scenario_page(run, "s1", eps, tmp_path / "out", "run0_s1", "<html><body>")
