"""`unograsp demo`: the whole flow on a small generated bench, end to end (a real MuJoCo run)."""

from __future__ import annotations

import json

import pytest

from unograsp import cli

from support import gl_ok, run_cli


def _demo(argv):
    """The demo as a user runs it: its own process (it renders with MuJoCo)."""
    return run_cli(*argv, timeout=900)


pytestmark = [pytest.mark.slow, pytest.mark.sim,
              pytest.mark.skipif(not gl_ok(), reason="needs MuJoCo and a working headless GL")]


def test_demo_runs_end_to_end_and_resumes(tmp_path):
    out = tmp_path / "demo"
    argv = ["demo", "--out", str(out), "--scenes", "10", "--objects", "5-10", "--assets", "primitives"]
    run = _demo(argv)
    assert run.returncode == 0, run.stderr[-2000:]
    printed = run.stdout
    assert "Summary" in printed and "geometric" in printed and "oracle" in printed and str(out) in printed
    report = out / "report"
    for name in ("summary.md", "html/index.html", "html/tables.md", "html/report.json"):
        assert (report / name).is_file(), name
    assert list(report.glob("plan_*.png")) and list((report / "html" / "examples").glob("*.png"))
    runs = json.loads((report / "html" / "report.json").read_text())["runs"]
    assert sorted((r["label"], r["setting"]) for r in runs) == [
        ("geometric", "nlp"), ("geometric", "som"), ("oracle", "nlp"), ("oracle", "som")]
    for r in runs:
        for proto in ("official", "strict"):
            res = r[proto]
            assert res["coverage"]["scored"] == res["coverage"]["gt"] > 0  # every query answered
            if r["label"] == "oracle":  # the oracle reproduces the GT: the format round-trips
                assert all(g["SR-F1"] == pytest.approx(1.0, abs=1e-6) for g in res["groups"].values() if g["n"])
    # the same command again resumes: no scene is regenerated (the run summary is rewritten)
    # and the numbers are the same
    before = (report / "summary.md").read_text()
    scenes_mtime = sorted(p.stat().st_mtime for p in (out / "scenes").glob("scene_*/*"))
    assert _demo(argv).returncode == 0
    assert (report / "summary.md").read_text() == before
    assert sorted(p.stat().st_mtime for p in (out / "scenes").glob("scene_*/*")) == scenes_mtime


def test_demo_refuses_too_few_scenes(tmp_path, capsys):
    # fewer than three scenes cannot fill train, val and test
    assert cli.main(["demo", "--out", str(tmp_path), "--scenes", "2"]) == 2
    assert "--scenes" in capsys.readouterr().err
