"""`unograsp infer`: records, resume after kill -9 and torn lines, failures, config."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from unograsp import cli
from unograsp.evaluation.evaluate import evaluate
from unograsp.evaluation.readers import load_gt, load_predictions
from unograsp.reasoners import register
from unograsp.reasoners.base import BaseReasoner
from unograsp.unobench import UnoBench

from support import drawn_bench

REC_KEYS = {"index", "image", "image_id", "query_object", "human", "model_output"}


@pytest.fixture(scope="module")
def bench(tmp_path_factory):
    return drawn_bench(tmp_path_factory.mktemp("inferbench"), 16, (3, 8), (120, 160))


def _infer(bench, out, *extra):
    return cli.main(["infer", "--bench", str(bench), "--split", "test", "--no-progress", "--out", str(out), *extra])


def _lines(path):
    return [json.loads(x) for x in Path(path).read_text().splitlines()]


@pytest.mark.parametrize("setting", ["som", "nlp"])
def test_oracle_round_trip_scores_perfectly(bench, tmp_path, setting):
    # the oracle's traces, parsed and scored by the evaluator, reproduce the GT exactly
    out = tmp_path / "oracle.jsonl"
    assert _infer(bench, out, "--setting", setting, "--reasoner", "oracle") == 0
    recs = _lines(out)
    n = len(UnoBench(bench).records("test", setting))
    assert len(recs) == n and [r["index"] for r in recs] == list(range(n))
    assert all(set(r) == REC_KEYS for r in recs)
    report = evaluate(load_gt(bench / "test_GT.json"), load_predictions(out).records, setting, "official",
                      instance_map_loader=UnoBench(bench).instance_map)
    groups = [g for g in report["groups"].values() if g["n"]]
    assert groups and all(g["SR-F1"] == pytest.approx(1.0, abs=1e-6) and g["MP_NED"] == 0 for g in groups)
    cfg = json.loads((tmp_path / "oracle.config.json").read_text())
    assert cfg["reads_answer"] is True and cfg["versions"]["unograsp"] and cfg["identity"]["setting"] == setting


@pytest.mark.parametrize("setting", ["som", "nlp"])
def test_geometric_answers_every_query_and_parses(bench, tmp_path, setting):
    from unograsp.traces import parse_nlp, parse_som

    out = tmp_path / "geo.jsonl"
    assert _infer(bench, out, "--setting", setting, "--batch-size", "4") == 0
    ub = UnoBench(bench)
    for r in _lines(out):
        assert "error" not in r
        p = (parse_som(r["model_output"], r["query_object"]) if setting == "som" else
             parse_nlp(r["model_output"], r["query_object"], ub.instance_map(r["image_id"]), protocol="strict"))
        assert p.ok and p.answer, r


@register("test_flaky")
class FlakyReasoner(BaseReasoner):
    """Answers like the oracle's format but raises on every third query of a batch."""

    name = "test_flaky"

    def reason(self, requests):
        if any(r.query_object is not None and r.image_id % 3 == 0 for r in requests):
            raise RuntimeError("boom")
        return ["<think>x</think>\n<answer>[1]</answer>"] * len(requests)


def test_a_failing_request_is_a_counted_failure_not_a_crash(bench, tmp_path, capsys):
    out = tmp_path / "p.jsonl"
    assert _infer(bench, out, "--setting", "som", "--reasoner", "test_flaky", "--batch-size", "4") == 0
    recs = _lines(out)
    bad = [r for r in recs if r["image_id"] % 3 == 0]
    good = [r for r in recs if r["image_id"] % 3 != 0]
    assert bad and good
    # only the failing requests fail: their batch was retried one request at a time
    assert all(r["model_output"] == "" and "boom" in r["error"] for r in bad)
    assert all("error" not in r and r["model_output"] for r in good)
    assert f"{len(bad)} failed" in capsys.readouterr().err


def test_torn_last_line_is_dropped_and_redone_once(bench, tmp_path):
    out = tmp_path / "p.jsonl"
    assert _infer(bench, out, "--setting", "som", "--limit", "6") == 0
    full = out.read_bytes()
    lines = full.splitlines(keepends=True)
    out.write_bytes(b"".join(lines[:3]) + lines[3][:17])  # a write cut mid-record
    assert _infer(bench, out, "--setting", "som", "--limit", "6") == 0
    assert out.read_bytes() == full


def test_resume_after_sigkill_gives_exactly_one_record_per_query(bench, tmp_path):
    out = tmp_path / "p.jsonl"
    n = len(UnoBench(bench).records("test", "som"))
    # A slow reasoner in a child process, killed with SIGKILL once some records are on disk.
    code = (
        "import time, sys\n"
        "from unograsp import cli\n"
        "from unograsp.reasoners import register\n"
        "from unograsp.reasoners.geometric import GeometricReasoner\n"
        "@register('slow')\n"
        "class Slow(GeometricReasoner):\n"
        "    def reason(self, rs):\n"
        "        time.sleep(0.15)\n"
        "        return super().reason(rs)\n"
        f"sys.exit(cli.main(['infer', '--bench', {str(bench)!r}, '--split', 'test', '--setting', 'som',"
        f" '--reasoner', 'slow', '--batch-size', '1', '--no-progress', '--out', {str(out)!r}]))\n"
    )
    env = dict(os.environ, OMP_NUM_THREADS="1")
    proc = subprocess.Popen([sys.executable, "-c", code], env=env, stderr=subprocess.DEVNULL)
    deadline = time.time() + 60
    while time.time() < deadline:
        if out.exists() and out.read_text().count("\n") >= 3:
            break
        time.sleep(0.02)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    partial = _lines(out) if out.read_text().endswith("\n") else None
    assert partial is None or 3 <= len(partial) < n
    # the restart (same reasoner, same flags) finishes the job
    proc = subprocess.run([sys.executable, "-c", code], env=env, stderr=subprocess.DEVNULL, timeout=120)
    assert proc.returncode == 0
    idx = [r["index"] for r in _lines(out)]
    assert sorted(idx) == list(range(n)) and len(idx) == n


def test_resume_refuses_predictions_of_another_run(bench, tmp_path, capsys):
    out = tmp_path / "p.jsonl"
    assert _infer(bench, out, "--setting", "som", "--limit", "2") == 0
    # same file, another setting: refused with one line, the file untouched
    before = out.read_bytes()
    assert _infer(bench, out, "--setting", "nlp", "--limit", "2") == 2
    assert out.read_bytes() == before and "another run" in capsys.readouterr().err
    # --restart starts over
    assert _infer(bench, out, "--setting", "nlp", "--limit", "2", "--restart") == 0
    assert all("at (" in r["model_output"] or "not occluded" in r["model_output"] for r in _lines(out))


@pytest.mark.parametrize("argv, word", [
    (["--setting", "som", "--bench", "/no/such/bench"], "no such folder"),        # missing bench
    (["--setting", "som", "--reasoner", "nope"], "unknown reasoner"),               # unknown reasoner
    (["--setting", "som", "--model", "m"], "does not apply"),                       # flag the reasoner lacks
    (["--setting", "som", "--split", "nosplit"], "nosplit"),                         # missing split
    (["--setting", "som", "--batch-size", "0"], "batch-size"),                      # bad batch size
])
def test_bad_input_is_one_line_exit_2(bench, tmp_path, capsys, argv, word):
    base = ["infer", "--bench", str(bench), "--out", str(tmp_path / "p.jsonl"), "--no-progress"]
    assert cli.main(base + argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and word in err
